//! Loading the 2006 XML configuration format (`config.xsd`).
//!
//! The file is read into a small element tree with quick-xml and then walked. Geometry, masses,
//! constants and the task are taken as they are; two things are translated: the mouth's
//! bounding box (lower-left corner plus size) becomes a centre and semi-axes, and the `buoyancy`
//! constant, which the 2006 program reads but never uses, is accepted and dropped. A missing
//! `timeLimit` or `stepReward` defaults to 1000 and 0.
//!
//! Every error names the line, the element and the offending value (`line 12: <upper>
//! attribute mass = "heavy" is not a number`); a value the scene validation refuses is named by
//! its scene field and, where it has one, its XML element (`<nodePair> 4, <upper> attribute
//! mass`).

use quick_xml::events::Event;
use quick_xml::Reader;

use crate::constants::Constants;
use crate::error::SceneError;
use crate::laws::{LawOverrides, Variant};

use super::types::*;

/// The 2006 names of the constants (`<constants>` children) and the scene's names for them.
/// `buoyancy` is read by the 2006 program but never used, so it has no scene name.
pub const XML_CONSTANT_NAMES: &[(&str, &str)] = &[
    ("frictionTangential", "friction_tangential"),
    ("frictionPerpendicular", "friction_perpendicular"),
    ("pressure", "pressure"),
    ("gravity", "gravity"),
    ("surfaceLevel", "surface_level"),
    ("muscleActive", "muscle_active"),
    ("musclePassive", "muscle_passive"),
    ("muscleNormalizedMinLength", "muscle_min_length"),
    ("muscleDamping", "muscle_damping"),
    ("repulsionConstant", "repulsion_constant"),
    ("repulsionPower", "repulsion_power"),
    ("repulsionThreshold", "repulsion_threshold"),
];

/// An XML element with its attributes, child elements and text.
#[derive(Debug, Default)]
struct Element {
    name: String,
    /// Line of its start tag, from 1.
    line: usize,
    attrs: Vec<(String, String)>,
    children: Vec<Element>,
    text: String,
}

impl Element {
    fn attr(&self, name: &str) -> Option<&str> {
        self.attrs
            .iter()
            .find(|(k, _)| k == name)
            .map(|(_, v)| v.as_str())
    }

    fn child(&self, name: &str) -> Result<&Element, SceneError> {
        self.children
            .iter()
            .find(|c| c.name == name)
            .ok_or_else(|| self.error(format!("<{}> has no <{name}> element", self.name)))
    }

    /// An error at this element's line.
    fn error(&self, message: impl std::fmt::Display) -> SceneError {
        err(format!("line {}: {message}", self.line))
    }

    /// The attribute `attr` as a number.
    fn number(&self, attr: &str) -> Result<f64, SceneError> {
        let v = self.required(attr)?;
        parse_number(v).ok_or_else(|| {
            self.error(format!(
                "<{}> attribute {attr} = {v:?} is not a number",
                self.name
            ))
        })
    }

    /// The attribute `attr` as two numbers (`"x y"`), or `None` when it is absent.
    fn duple(&self, attr: &str) -> Result<Option<[f64; 2]>, SceneError> {
        let Some(v) = self.attr(attr) else {
            return Ok(None);
        };
        if let [x, y] = v.split_whitespace().collect::<Vec<_>>().as_slice() {
            if let (Some(x), Some(y)) = (parse_number(x), parse_number(y)) {
                return Ok(Some([x, y]));
            }
        }
        Err(self.error(format!(
            "<{}> attribute {attr} = {v:?} is not two numbers",
            self.name
        )))
    }

    fn required(&self, attr: &str) -> Result<&str, SceneError> {
        self.attr(attr)
            .ok_or_else(|| self.error(format!("<{}> lacks the attribute {attr}", self.name)))
    }
}

/// A number as `xsd:double` writes it, surrounding whitespace allowed.
fn parse_number(s: &str) -> Option<f64> {
    s.trim().parse::<f64>().ok()
}

fn err(message: impl Into<String>) -> SceneError {
    SceneError::Parse {
        format: "xml",
        message: message.into(),
    }
}

fn parse_tree(s: &str) -> Result<Element, SceneError> {
    let mut reader = Reader::from_str(s);
    let mut stack: Vec<Element> = vec![Element::default()];
    let lines = LineIndex::new(s);
    loop {
        let pos = reader.buffer_position() as usize;
        let event = reader
            .read_event()
            .map_err(|e| err(format!("line {}: {e}", lines.line(pos))))?;
        // The event's first byte, past any whitespace before its tag.
        let at = pos + s.get(pos..).map_or(0, |r| r.len() - r.trim_start().len());
        let line = lines.line(at);
        match event {
            Event::Start(e) => stack.push(element(&e, line)?),
            Event::Empty(e) => {
                let el = element(&e, line)?;
                stack.last_mut().expect("root").children.push(el);
            }
            Event::End(_) => {
                let el = stack.pop().expect("start before end");
                let parent = stack.last_mut().ok_or_else(|| err("unbalanced end tag"))?;
                parent.children.push(el);
            }
            Event::Text(t) => {
                let text = t.unescape().map_err(|e| err(e.to_string()))?;
                if let Some(top) = stack.last_mut() {
                    top.text.push_str(&text);
                }
            }
            Event::Eof => break,
            _ => {}
        }
    }
    if stack.len() != 1 {
        return Err(err("unexpected end of file inside an element"));
    }
    let mut root = stack.pop().expect("root");
    root.children
        .pop()
        .filter(|_| root.children.is_empty())
        .ok_or_else(|| err("expected exactly one root element"))
}

fn element(e: &quick_xml::events::BytesStart<'_>, line: usize) -> Result<Element, SceneError> {
    let name = String::from_utf8_lossy(e.name().as_ref()).into_owned();
    let at = |e: &dyn std::fmt::Display| err(format!("line {line}: <{name}>: {e}"));
    let mut attrs = Vec::new();
    for a in e.attributes() {
        let a = a.map_err(|e| at(&e))?;
        let key = String::from_utf8_lossy(a.key.as_ref()).into_owned();
        let value = a.unescape_value().map_err(|e| at(&e))?.into_owned();
        attrs.push((key, value));
    }
    Ok(Element {
        name,
        line,
        attrs,
        ..Default::default()
    })
}

/// Line numbers of byte offsets.
struct LineIndex {
    /// Byte offset of every line start after the first.
    starts: Vec<usize>,
}

impl LineIndex {
    fn new(s: &str) -> LineIndex {
        LineIndex {
            starts: s.match_indices('\n').map(|(i, _)| i + 1).collect(),
        }
    }

    /// The line (from 1) holding byte `pos`.
    fn line(&self, pos: usize) -> usize {
        self.starts.partition_point(|&start| start <= pos) + 1
    }
}

fn constants(el: &Element) -> Result<Constants, SceneError> {
    let mut c = Constants::default();
    for child in &el.children {
        // NOTE: read but never used by the 2006 program; buoyancy uses the gravity constant.
        if child.name == "buoyancy" {
            continue;
        }
        let Some(&(_, name)) = XML_CONSTANT_NAMES.iter().find(|(x, _)| *x == child.name) else {
            let known: Vec<&str> = XML_CONSTANT_NAMES.iter().map(|(x, _)| *x).collect();
            return Err(child.error(format!(
                "unknown constant <{}> (known: {}, buoyancy)",
                child.name,
                known.join(", ")
            )));
        };
        let value = parse_number(&child.text).ok_or_else(|| {
            child.error(format!(
                "<{}> = {:?} is not a number",
                child.name,
                child.text.trim()
            ))
        })?;
        *c.get_mut(name).expect("mapped names exist") = value;
    }
    Ok(c)
}

fn node(el: &Element) -> Result<Node, SceneError> {
    Ok(Node {
        mass: el.number("mass")?,
        position: el
            .duple("position")?
            .ok_or_else(|| el.error(format!("<{}> lacks the attribute position", el.name)))?,
        velocity: el.duple("velocity")?.unwrap_or([0.0, 0.0]),
    })
}

fn arm(el: &Element) -> Result<Arm, SceneError> {
    let mut pairs = Vec::new();
    for p in &el.children {
        if p.name != "nodePair" {
            return Err(p.error(format!("unexpected <{}> in <arm>", p.name)));
        }
        pairs.push(NodePair {
            upper: node(p.child("upper")?)?,
            lower: node(p.child("lower")?)?,
        });
    }
    Ok(Arm { pairs })
}

fn limits(el: &Element) -> Result<(u64, f64), SceneError> {
    let time_limit = match el.attr("timeLimit") {
        Some(t) => t.trim().parse::<u64>().map_err(|_| {
            el.error(format!(
                "<{}> attribute timeLimit = {t:?} is not a positive integer",
                el.name
            ))
        })?,
        None => 1000,
    };
    let step_reward = match el.attr("stepReward") {
        Some(_) => el.number("stepReward")?,
        None => 0.0,
    };
    Ok((time_limit, step_reward))
}

fn food_task(el: &Element) -> Result<TaskSpec, SceneError> {
    let (time_limit, step_reward) = limits(el)?;
    let m = el.child("mouth")?;
    let (x, y, w, h) = (
        m.number("x")?,
        m.number("y")?,
        m.number("width")?,
        m.number("height")?,
    );
    let mut food = Vec::new();
    for f in &el.children {
        match f.name.as_str() {
            "food" => {}
            "mouth" => continue,
            other => return Err(f.error(format!("unexpected <{other}> in <foodTask>"))),
        }
        let n = node(f)?;
        food.push(Food {
            mass: n.mass,
            position: n.position,
            velocity: n.velocity,
            reward: f.number("reward")?,
        });
    }
    Ok(TaskSpec::Food(FoodTask {
        time_limit,
        step_reward,
        mouth: Mouth {
            center: [x + 0.5 * w, y + 0.5 * h],
            radii: [0.5 * w, 0.5 * h],
        },
        food,
    }))
}

fn objective(el: &Element) -> Result<Objective, SceneError> {
    match el.name.as_str() {
        "target" => Ok(Objective::Target(Target {
            position: el
                .duple("position")?
                .ok_or_else(|| el.error("<target> lacks the attribute position"))?,
            reward: el.number("reward")?,
        })),
        "sequence" | "choice" => {
            let children = el
                .children
                .iter()
                .map(objective)
                .collect::<Result<Vec<_>, _>>()?;
            Ok(if el.name == "sequence" {
                Objective::Sequence(children)
            } else {
                Objective::Choice(children)
            })
        }
        other => Err(el.error(format!(
            "unexpected objective <{other}>: expected <target>, <sequence> or <choice>"
        ))),
    }
}

fn target_task(el: &Element) -> Result<TaskSpec, SceneError> {
    let (time_limit, step_reward) = limits(el)?;
    let root = match el.children.as_slice() {
        [one] => one,
        _ => {
            return Err(el.error(format!(
                "<targetTask> must hold exactly one objective, it holds {}",
                el.children.len()
            )))
        }
    };
    Ok(TaskSpec::Target(TargetTask {
        time_limit,
        step_reward,
        objective: objective(root)?,
        observe_targets: false,
    }))
}

impl Scene {
    /// Parses and validates a scene in the 2006 XML format. The result uses the described
    /// variant; set [`Scene::variant`] to [`Variant::Legacy`] to reproduce the 2006 program.
    pub fn from_xml_str(s: &str) -> Result<Scene, SceneError> {
        let root = parse_tree(s)?;
        if root.name != "config" {
            return Err(root.error(format!(
                "root element is <{}>, expected <config>",
                root.name
            )));
        }
        let env = root.child("environment")?;
        let mut task = None;
        for child in &env.children {
            match child.name.as_str() {
                "foodTask" => task = Some(food_task(child)?),
                "targetTask" => task = Some(target_task(child)?),
                "arm" => {}
                other => return Err(child.error(format!("unexpected <{other}> in <environment>"))),
            }
        }
        let scene = Scene {
            name: "xml".to_string(),
            variant: Variant::Described,
            divergence_bound: 1e6,
            laws: LawOverrides::default(),
            constants: constants(root.child("constants")?)?,
            integrator: IntegratorSpec::default(),
            randomize: Randomization::default(),
            task: task
                .ok_or_else(|| env.error("<environment> has no <foodTask> or <targetTask>"))?,
            arm: arm(env.child("arm")?)?,
        };
        scene.validate().map_err(in_xml_terms)?;
        Ok(scene)
    }
}

/// Adds the XML element to a validation error's scene field, so that the author of a 2006
/// file finds the value: `arm.pairs[3].upper.mass` is `<nodePair> 4, <upper> attribute mass`.
fn in_xml_terms(e: SceneError) -> SceneError {
    let SceneError::Invalid {
        field,
        value,
        reason,
    } = e
    else {
        return e;
    };
    let xml = xml_location(&field);
    SceneError::Invalid {
        field: match xml {
            Some(xml) => format!("{field} ({xml})"),
            None => field,
        },
        value,
        reason,
    }
}

/// The XML element and attribute of a scene field, where the 2006 format has one.
fn xml_location(field: &str) -> Option<String> {
    // `name[i]` → (name, Some(i)).
    fn indexed(part: &str) -> (&str, Option<usize>) {
        match part.split_once('[') {
            Some((name, rest)) => (name, rest.trim_end_matches(']').parse().ok()),
            None => (part, None),
        }
    }
    let parts: Vec<&str> = field.split('.').collect();
    match parts.as_slice() {
        ["constants", name] => XML_CONSTANT_NAMES
            .iter()
            .find(|(_, ours)| ours == name)
            .map(|(xml, _)| format!("<constants> <{xml}>")),
        ["arm", pairs, side, attr] => {
            let (_, j) = indexed(pairs);
            let (attr, _) = indexed(attr);
            Some(format!("<nodePair> {}, <{side}> attribute {attr}", j? + 1))
        }
        ["arm", pairs, ..] => indexed(pairs).1.map(|j| format!("<nodePair> {}", j + 1)),
        ["task", "time_limit"] => Some("attribute timeLimit of the task".into()),
        ["task", "step_reward"] => Some("attribute stepReward of the task".into()),
        ["task", "mouth", ..] => Some("<mouth> (x, y, width, height)".into()),
        ["task", "objective", ..] => Some("the objective of <targetTask>".into()),
        ["task", food, attr] if food.starts_with("food[") => {
            let (_, k) = indexed(food);
            let (attr, _) = indexed(attr);
            Some(format!("<food> {}, attribute {attr}", k? + 1))
        }
        _ => None,
    }
}

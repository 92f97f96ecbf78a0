//! Loading the 2006 XML configuration format (`config.xsd`).
//!
//! The file is read into a small element tree with quick-xml and then walked. Geometry, masses,
//! constants and the task are taken as they are; two things are translated: the mouth's
//! bounding box (lower-left corner plus size) becomes a centre and semi-axes, and the `buoyancy`
//! constant, which the 2006 program reads but never uses, is accepted and dropped. A missing
//! `timeLimit` or `stepReward` defaults to 1000 and 0.

use quick_xml::events::Event;
use quick_xml::Reader;

use crate::constants::Constants;
use crate::error::SceneError;
use crate::laws::{LawOverrides, Variant};

use super::types::*;

/// An XML element with its attributes, child elements and text.
#[derive(Debug, Default)]
struct Element {
    name: String,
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
            .ok_or_else(|| err(format!("<{}> has no <{name}> element", self.name)))
    }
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
    loop {
        let pos = reader.buffer_position();
        let event = reader
            .read_event()
            .map_err(|e| err(format!("at byte {pos}: {e}")))?;
        match event {
            Event::Start(e) => stack.push(element(&e)?),
            Event::Empty(e) => {
                let el = element(&e)?;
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

fn element(e: &quick_xml::events::BytesStart<'_>) -> Result<Element, SceneError> {
    let name = String::from_utf8_lossy(e.name().as_ref()).into_owned();
    let mut attrs = Vec::new();
    for a in e.attributes() {
        let a = a.map_err(|e| err(e.to_string()))?;
        let key = String::from_utf8_lossy(a.key.as_ref()).into_owned();
        let value = a
            .unescape_value()
            .map_err(|e| err(e.to_string()))?
            .into_owned();
        attrs.push((key, value));
    }
    Ok(Element {
        name,
        attrs,
        ..Default::default()
    })
}

fn number(what: &str, s: &str) -> Result<f64, SceneError> {
    s.trim()
        .parse::<f64>()
        .map_err(|_| err(format!("{what}: {s:?} is not a number")))
}

fn duple(what: &str, s: &str) -> Result<[f64; 2], SceneError> {
    let parts: Vec<&str> = s.split_whitespace().collect();
    match parts.as_slice() {
        [x, y] => Ok([number(what, x)?, number(what, y)?]),
        _ => Err(err(format!("{what}: {s:?} is not two numbers"))),
    }
}

fn required<'a>(el: &'a Element, attr: &str) -> Result<&'a str, SceneError> {
    el.attr(attr)
        .ok_or_else(|| err(format!("<{}> lacks the attribute {attr}", el.name)))
}

fn constants(el: &Element) -> Result<Constants, SceneError> {
    let mut c = Constants::default();
    for child in &el.children {
        let name = match child.name.as_str() {
            "frictionTangential" => "friction_tangential",
            "frictionPerpendicular" => "friction_perpendicular",
            "pressure" => "pressure",
            "gravity" => "gravity",
            "surfaceLevel" => "surface_level",
            "muscleActive" => "muscle_active",
            "musclePassive" => "muscle_passive",
            "muscleNormalizedMinLength" => "muscle_min_length",
            "muscleDamping" => "muscle_damping",
            "repulsionConstant" => "repulsion_constant",
            "repulsionPower" => "repulsion_power",
            "repulsionThreshold" => "repulsion_threshold",
            // NOTE: read but never used by the 2006 program; buoyancy uses the gravity constant.
            "buoyancy" => continue,
            other => return Err(err(format!("unknown constant <{other}>"))),
        };
        let value = number(&child.name, &child.text)?;
        *c.get_mut(name).expect("mapped names exist") = value;
    }
    Ok(c)
}

fn node(el: &Element) -> Result<Node, SceneError> {
    Ok(Node {
        mass: number("mass", required(el, "mass")?)?,
        position: duple("position", required(el, "position")?)?,
        velocity: el
            .attr("velocity")
            .map(|v| duple("velocity", v))
            .transpose()?
            .unwrap_or([0.0, 0.0]),
    })
}

fn arm(el: &Element) -> Result<Arm, SceneError> {
    let mut pairs = Vec::new();
    for p in &el.children {
        if p.name != "nodePair" {
            return Err(err(format!("unexpected <{}> in <arm>", p.name)));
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
        Some(t) => t
            .trim()
            .parse::<u64>()
            .map_err(|_| err(format!("timeLimit: {t:?} is not a positive integer")))?,
        None => 1000,
    };
    let step_reward = el
        .attr("stepReward")
        .map(|r| number("stepReward", r))
        .transpose()?
        .unwrap_or(0.0);
    Ok((time_limit, step_reward))
}

fn food_task(el: &Element) -> Result<TaskSpec, SceneError> {
    let (time_limit, step_reward) = limits(el)?;
    let m = el.child("mouth")?;
    let get = |a: &str| number(a, required(m, a)?);
    let (x, y, w, h) = (get("x")?, get("y")?, get("width")?, get("height")?);
    let mut food = Vec::new();
    for f in el.children.iter().filter(|c| c.name == "food") {
        let n = node(f)?;
        food.push(Food {
            mass: n.mass,
            position: n.position,
            velocity: n.velocity,
            reward: number("reward", required(f, "reward")?)?,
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
            position: duple("position", required(el, "position")?)?,
            reward: number("reward", required(el, "reward")?)?,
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
        other => Err(err(format!("unexpected objective <{other}>"))),
    }
}

fn target_task(el: &Element) -> Result<TaskSpec, SceneError> {
    let (time_limit, step_reward) = limits(el)?;
    let root = match el.children.as_slice() {
        [one] => one,
        _ => return Err(err("<targetTask> must hold exactly one objective")),
    };
    Ok(TaskSpec::Target(TargetTask {
        time_limit,
        step_reward,
        objective: objective(root)?,
    }))
}

impl Scene {
    /// Parses and validates a scene in the 2006 XML format. The result uses the described
    /// variant; set [`Scene::variant`] to [`Variant::Legacy`] to reproduce the 2006 program.
    pub fn from_xml_str(s: &str) -> Result<Scene, SceneError> {
        let root = parse_tree(s)?;
        if root.name != "config" {
            return Err(err(format!(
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
                other => return Err(err(format!("unexpected <{other}> in <environment>"))),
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
            task: task.ok_or_else(|| err("<environment> has no foodTask or targetTask"))?,
            arm: arm(env.child("arm")?)?,
        };
        scene.validate()?;
        Ok(scene)
    }
}

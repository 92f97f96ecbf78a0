//! `protocol/schema/scene.schema.json` against the Rust scene type, and
//! `protocol/SCENE.md` against the simulation: the schema names exactly the
//! fields the type has, accepts every scene the type writes, and agrees with
//! the type on shape mistakes; the document's example works and its constant
//! table is the type's.

mod common;

use common::{assert_valid, load_schema};
use octopus_sim::scene::{Objective, OffsetBox, TaskSpec, XML_CONSTANT_NAMES};
use octopus_sim::LawOverrides;
use octopus_sim::{Constants, Env, Scene};
use serde_json::{json, Value};

/// A scene with every optional field set, so that its JSON has every key.
fn full_scenes() -> Vec<Scene> {
    let mut target = Scene::builtin("target").unwrap();
    target.laws = LawOverrides {
        pressure: Some(octopus_sim::PressureLaw::SquareRoot),
        friction: Some(octopus_sim::FrictionLaw::Isotropic),
        muscle: Some(octopus_sim::MuscleLaw::ScaledDamped),
        base: Some(octopus_sim::BaseLaw::Atan2),
    };
    target.integrator.rtol = Some(1e-5);
    target.integrator.atol = Some(1e-8);
    target.randomize.base_angle = Some([-0.1, 0.1]);
    target.randomize.food_offset = Some(OffsetBox {
        x: [0.0, 0.1],
        y: [0.0, 0.1],
    });
    target.randomize.target_offset = target.randomize.food_offset;
    if let TaskSpec::Target(t) = &mut target.task {
        let leaf = t.objective.clone();
        t.objective = Objective::Choice(vec![Objective::Sequence(vec![leaf.clone()]), leaf]);
        t.observe_targets = true;
    }
    let mut food = Scene::builtin("legacy-food").unwrap();
    food.randomize = target.randomize;
    food.laws = target.laws;
    food.integrator = target.integrator;
    vec![target, food]
}

fn resolve<'a>(root: &'a Value, node: &'a Value) -> &'a Value {
    match node.get("$ref").and_then(Value::as_str) {
        Some(r) => {
            let path = r.trim_start_matches("#/");
            let mut at = root;
            for part in path.split('/') {
                at = &at[part];
            }
            resolve(root, at)
        }
        None => node,
    }
}

/// Walks `value` and the schema node together and fails where an object's
/// keys differ from the schema's `properties` (both ways).
fn same_keys(root: &Value, node: &Value, value: &Value, path: &str, checked: &mut usize) {
    let node = resolve(root, node);
    for key in ["oneOf", "anyOf"] {
        if let Some(branches) = node.get(key).and_then(Value::as_array) {
            let schema_of = |b: &Value| {
                let mut s = b.clone();
                if let Value::Object(m) = &mut s {
                    m.insert("$defs".into(), root["$defs"].clone());
                }
                jsonschema::validator_for(&s).unwrap()
            };
            let branch = branches
                .iter()
                .find(|b| schema_of(b).is_valid(value))
                .unwrap_or_else(|| panic!("{path}: no branch fits {value}"));
            return same_keys(root, branch, value, path, checked);
        }
    }
    match value {
        Value::Object(map) => {
            let props = node["properties"]
                .as_object()
                .unwrap_or_else(|| panic!("{path}: the schema has no properties"));
            let mut want: Vec<&String> = props.keys().collect();
            let mut got: Vec<&String> = map.keys().collect();
            want.sort();
            got.sort();
            assert_eq!(
                got, want,
                "{path}: the type's fields and the schema's properties"
            );
            *checked += 1;
            for (k, v) in map {
                same_keys(root, &props[k], v, &format!("{path}.{k}"), checked);
            }
        }
        Value::Array(items) => {
            if let Some(item) = node.get("items") {
                for (i, v) in items.iter().enumerate() {
                    same_keys(root, item, v, &format!("{path}[{i}]"), checked);
                }
            }
        }
        _ => {}
    }
}

fn schema_json() -> Value {
    let path = common::protocol_dir().join("schema/scene.schema.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn every_scene_the_type_writes_is_valid_and_names_the_same_fields() {
    let schema = load_schema("scene.schema.json");
    let root = schema_json();
    let mut names: Vec<String> = octopus_sim::BUILTIN_SCENES
        .iter()
        .map(|s| s.to_string())
        .collect();
    names.push("arm-5".into());
    for name in names {
        let v: Value =
            serde_json::from_str(&Scene::builtin(&name).unwrap().to_json_string()).unwrap();
        assert_valid(&schema, &v, &name);
    }
    let mut checked = 0;
    for scene in full_scenes() {
        let v: Value = serde_json::from_str(&scene.to_json_string()).unwrap();
        assert_valid(&schema, &v, &scene.name);
        same_keys(&root, &root, &v, "scene", &mut checked);
        assert_eq!(Scene::from_json_value(v).unwrap(), scene);
    }
    // Scene, laws, constants, integrator, randomize, offsets, task, mouth, food,
    // arm, pairs, nodes, objectives and targets were all compared.
    assert!(checked > 40, "{checked} objects compared");
}

#[test]
fn the_schema_and_the_type_agree_on_shape_mistakes() {
    let schema = load_schema("scene.schema.json");
    let base: Value = serde_json::from_str(&full_scenes()[0].to_json_string()).unwrap();
    let food: Value = serde_json::from_str(&full_scenes()[1].to_json_string()).unwrap();
    type Edit = fn(&mut Value);
    let cases: Vec<(&str, Value, Edit)> = vec![
        ("unknown top-level field", base.clone(), |v| {
            v["colour"] = json!("red")
        }),
        ("unknown constant", base.clone(), |v| {
            v["constants"]["buoyancy"] = json!(0.1)
        }),
        ("unknown node field", base.clone(), |v| {
            v["arm"]["pairs"][0]["upper"]["size"] = json!(1)
        }),
        ("an unknown null member", base.clone(), |v| {
            v["arm"]["pairs"][0]["upper"]["size"] = Value::Null
        }),
        ("null variant", base.clone(), |v| v["variant"] = Value::Null),
        ("null laws entry", base.clone(), |v| {
            v["laws"]["pressure"] = Value::Null
        }),
        ("null name", base.clone(), |v| v["name"] = Value::Null),
        ("no arm", base.clone(), |v| {
            v.as_object_mut().unwrap().remove("arm");
        }),
        ("one node pair", base.clone(), |v| {
            v["arm"]["pairs"].as_array_mut().unwrap().truncate(1);
        }),
        ("unknown variant", base.clone(), |v| {
            v["variant"] = json!("quantum")
        }),
        ("unknown method", base.clone(), |v| {
            v["integrator"]["method"] = json!("euler")
        }),
        ("a schedule's name for the integrator", base.clone(), |v| {
            v["integrator"] = json!("symplectic_euler_75")
        }),
        ("an unknown schedule name", base.clone(), |v| {
            v["integrator"] = json!("symplectic_euler")
        }),
        ("a number for the integrator", base.clone(), |v| {
            v["integrator"] = json!(75)
        }),
        ("integral float time limit", base.clone(), |v| {
            v["task"]["time_limit"] = json!(50.0)
        }),
        ("fractional time limit", base.clone(), |v| {
            v["task"]["time_limit"] = json!(50.5)
        }),
        ("zero time limit", base.clone(), |v| {
            v["task"]["time_limit"] = json!(0)
        }),
        ("zero steps per action", base.clone(), |v| {
            v["integrator"]["steps_per_action"] = json!(0)
        }),
        ("negative step", base.clone(), |v| {
            v["integrator"]["step"] = json!(-0.1)
        }),
        ("negative mass", base.clone(), |v| {
            v["arm"]["pairs"][2]["lower"]["mass"] = json!(-1.0)
        }),
        ("point of three", base.clone(), |v| {
            v["arm"]["pairs"][2]["lower"]["position"] = json!([1.0, 2.0, 3.0])
        }),
        ("null in a point", base.clone(), |v| {
            v["arm"]["pairs"][2]["lower"]["position"] = json!([1.0, null])
        }),
        ("string for a number", base.clone(), |v| {
            v["constants"]["pressure"] = json!("10")
        }),
        ("negative pressure", base.clone(), |v| {
            v["constants"]["pressure"] = json!(-1.0)
        }),
        ("zero threshold", base.clone(), |v| {
            v["constants"]["repulsion_threshold"] = json!(0.0)
        }),
        ("empty choice", base.clone(), |v| {
            v["task"]["objective"] = json!({"choice": []})
        }),
        ("two objectives in one", base.clone(), |v| {
            v["task"]["objective"]["sequence"] = json!([]);
        }),
        ("unknown task kind", base.clone(), |v| {
            v["task"]["kind"] = json!("dance")
        }),
        ("food field in a target task", base.clone(), |v| {
            v["task"]["food"] = json!([])
        }),
        ("no food", food.clone(), |v| v["task"]["food"] = json!([])),
        ("zero mouth radius", food.clone(), |v| {
            v["task"]["mouth"]["radii"] = json!([0.0, 1.0])
        }),
        ("food without reward", food.clone(), |v| {
            v["task"]["food"][0]
                .as_object_mut()
                .unwrap()
                .remove("reward");
        }),
        ("null food velocity", food.clone(), |v| {
            v["task"]["food"][0]["velocity"] = Value::Null
        }),
        ("offset box without y", food, |v| {
            v["randomize"]["food_offset"]
                .as_object_mut()
                .unwrap()
                .remove("y");
        }),
    ];
    let mut wrong = Vec::new();
    for (why, mut v, edit) in cases {
        edit(&mut v);
        let by_type = Scene::from_json_value(v.clone());
        let by_schema = schema.is_valid(&v);
        if by_type.is_ok() != by_schema {
            wrong.push(format!(
                "{why}: type {by_type:?}, schema valid = {by_schema}"
            ));
        }
    }
    assert!(wrong.is_empty(), "{wrong:#?}");
}

fn scene_md() -> String {
    std::fs::read_to_string(common::protocol_dir().join("SCENE.md")).unwrap()
}

#[test]
fn the_example_of_scene_md_makes_an_environment() {
    let md = scene_md();
    let start = md.find("```json\n").expect("a json block") + 8;
    let end = start + md[start..].find("```").unwrap();
    let request: Value = serde_json::from_str(&md[start..end]).expect("the example is JSON");
    let scene = request["data"]["scene"].clone();
    assert_valid(
        &load_schema("scene.schema.json"),
        &scene,
        "SCENE.md example",
    );
    let env = Env::new(Scene::from_json_value(scene).unwrap()).unwrap();
    assert_eq!(env.spec().action_space.len(), 3);
    assert_eq!(env.spec().observation_space.len(), 14);
}

#[test]
fn scene_md_lists_every_constant_with_its_default_and_2006_name() {
    let md = scene_md();
    let defaults = Constants::default();
    for (name, value) in defaults.entries() {
        let row = md
            .lines()
            .find(|l| l.starts_with(&format!("| `{name}` |")))
            .unwrap_or_else(|| panic!("SCENE.md has no row for {name}"));
        let cells: Vec<&str> = row.split('|').map(str::trim).collect();
        // | name | unit | default | 2006 name | range | law |
        assert_eq!(cells[3], format!("`{value}`"), "default of {name}");
        match XML_CONSTANT_NAMES.iter().find(|(_, ours)| *ours == name) {
            Some((xml, _)) => assert_eq!(cells[4], format!("`{xml}`"), "2006 name of {name}"),
            None => assert!(
                cells[4].starts_with("(none"),
                "{name} has no 2006 name: {row}"
            ),
        }
    }
}

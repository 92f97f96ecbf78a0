//! Scenes: the 2006 XML files, built-ins, round trips, strict parsing and validation.

mod common;

use std::collections::BTreeMap;

use octopus_sim::{Env, Scene, SceneError, Variant, BUILTIN_SCENES};

#[test]
fn the_2006_xml_files_load_with_their_sizes() {
    let Some(dir) = common::reference_dir() else {
        eprintln!("SKIPPED: ../shared/reference not found");
        return;
    };
    for (file, obs, act) in [("settings.xml", 106, 36), ("target-example.xml", 82, 30)] {
        let text = std::fs::read_to_string(dir.join(file)).unwrap();
        let env = Env::new(Scene::from_xml_str(&text).unwrap()).unwrap();
        assert_eq!(env.spec().observation_space.len(), obs, "{file}");
        assert_eq!(env.spec().action_space.len(), act, "{file}");
        assert_eq!(env.observation().len(), obs);
    }
}

#[test]
fn the_builtin_scenes_are_exactly_the_2006_files() {
    let Some(dir) = common::reference_dir() else {
        eprintln!("SKIPPED: ../shared/reference not found");
        return;
    };
    for (file, name) in [("settings.xml", "food"), ("target-example.xml", "target")] {
        let mut from_xml =
            Scene::from_xml_str(&std::fs::read_to_string(dir.join(file)).unwrap()).unwrap();
        from_xml.name = name.to_string();
        assert_eq!(from_xml, Scene::builtin(name).unwrap(), "{file}");
        let mut legacy = from_xml.clone();
        legacy.variant = Variant::Legacy;
        legacy.name = format!("legacy-{name}");
        assert_eq!(legacy, Scene::builtin(&format!("legacy-{name}")).unwrap());
    }
}

#[test]
fn the_xml_mouth_box_becomes_a_centred_ellipse() {
    let scene = Scene::builtin("food").unwrap();
    let octopus_sim::scene::TaskSpec::Food(f) = &scene.task else {
        panic!("food scene has a food task")
    };
    assert_eq!(
        f.mouth.center,
        [6.0, 4.5],
        "LEGACY-MODEL.md §10: centre is (x + w/2, y + h/2)"
    );
    assert_eq!(f.mouth.radii, [1.0, 1.0]);
}

#[test]
fn every_builtin_round_trips_through_toml_and_json_unchanged() {
    let mut names: Vec<String> = BUILTIN_SCENES.iter().map(|s| s.to_string()).collect();
    names.push("arm-7".into());
    for name in names {
        let scene = Scene::builtin(&name).unwrap();
        let toml = scene.to_toml_string().unwrap();
        assert_eq!(
            Scene::from_toml_str(&toml).unwrap(),
            scene,
            "{name} via TOML"
        );
        let json = scene.to_json_string();
        assert_eq!(
            Scene::from_json_str(&json).unwrap(),
            scene,
            "{name} via JSON"
        );
    }
}

#[test]
fn nested_objectives_and_randomisation_round_trip() {
    let toml = r#"
name = "choice"
[randomize]
base_angle = [-0.1, 0.1]
target_offset = { x = [-0.5, 0.5], y = [0.0, 0.25] }
[task]
kind = "target"
time_limit = 50
step_reward = 0.0
[task.objective]
choice = [
  { sequence = [ { target = { position = [9.0, 1.5], reward = 2.0 } },
                 { target = { position = [10.5, 1.5], reward = 1.0 } } ] },
  { target = { position = [10.0, -0.5], reward = 3.0 } },
]
[arm]
pairs = [
  { upper = { mass = 1.0, position = [0.0, 1.0] }, lower = { mass = 1.0, position = [0.0, 0.0] } },
  { upper = { mass = 1.0, position = [1.0, 1.0] }, lower = { mass = 1.0, position = [1.0, 0.0] } },
]
"#;
    let scene = Scene::from_toml_str(toml).unwrap();
    assert_eq!(scene.target_count(), 3);
    assert_eq!(
        Scene::from_toml_str(&scene.to_toml_string().unwrap()).unwrap(),
        scene
    );
    assert_eq!(
        Scene::from_json_str(&scene.to_json_string()).unwrap(),
        scene
    );
}

#[test]
fn unknown_fields_are_rejected_at_every_level() {
    let good = Scene::builtin("food").unwrap().to_json_string();
    let mut v: serde_json::Value = serde_json::from_str(&good).unwrap();
    type Mutation = Box<dyn Fn(&mut serde_json::Value)>;
    let cases: Vec<(&str, Mutation)> = vec![
        ("colour", Box::new(|v| v["colour"] = "red".into())),
        (
            "buoyancy",
            Box::new(|v| v["constants"]["buoyancy"] = 0.08.into()),
        ),
        ("wings", Box::new(|v| v["task"]["wings"] = 2.into())),
        (
            "spin",
            Box::new(|v| v["arm"]["pairs"][0]["upper"]["spin"] = 1.into()),
        ),
        ("order", Box::new(|v| v["integrator"]["order"] = 5.into())),
    ];
    for (field, mutate) in cases {
        let mut bad = v.clone();
        mutate(&mut bad);
        let err = Scene::from_json_value(bad).unwrap_err();
        assert!(
            matches!(&err, SceneError::Parse { message, .. } if message.contains(field)),
            "{field}: {err}"
        );
    }
    v["variant"] = "legacy".into();
    assert_eq!(Scene::from_json_value(v).unwrap().variant, Variant::Legacy);
}

/// Applies `mutate` to the food scene (as JSON) and expects a refusal naming `field` and `value`.
fn refused(scene: &str, mutate: impl Fn(&mut serde_json::Value), field: &str, value: &str) {
    let mut v: serde_json::Value =
        serde_json::from_str(&Scene::builtin(scene).unwrap().to_json_string()).unwrap();
    mutate(&mut v);
    let err = Scene::from_json_value(v).unwrap_err();
    match &err {
        SceneError::Invalid {
            field: f,
            value: got,
            ..
        } => {
            assert_eq!(f, field, "{err}");
            assert!(got.contains(value), "{err} should show {value}");
        }
        other => panic!("expected Invalid for {field}, got {other}"),
    }
    assert!(err.to_string().contains(field));
}

#[test]
fn invalid_scenes_are_refused_naming_field_and_value() {
    use serde_json::json;
    refused(
        "food",
        |v| v["arm"]["pairs"][3]["upper"]["mass"] = json!(0.0),
        "arm.pairs[3].upper.mass",
        "0",
    );
    refused(
        "food",
        |v| v["arm"]["pairs"][2]["lower"]["mass"] = json!(-1.5),
        "arm.pairs[2].lower.mass",
        "-1.5",
    );
    refused(
        "food",
        |v| v["arm"]["pairs"] = json!([v["arm"]["pairs"][0].clone()]),
        "arm.pairs",
        "1 node pairs",
    );
    refused(
        "food",
        |v| v["task"]["food"][1]["mass"] = json!(-2.0),
        "task.food[1].mass",
        "-2",
    );
    refused(
        "food",
        |v| v["constants"]["repulsion_threshold"] = json!(0.0),
        "constants.repulsion_threshold",
        "0",
    );
    refused(
        "food",
        |v| v["constants"]["friction_tangential"] = json!(-0.2),
        "constants.friction_tangential",
        "-0.2",
    );
    refused(
        "food",
        |v| v["constants"]["fluid_friction"] = json!(-1.0),
        "constants.fluid_friction",
        "-1",
    );
    refused(
        "food",
        |v| v["integrator"]["step"] = json!(0.0),
        "integrator.step",
        "0",
    );
    refused(
        "food",
        |v| v["integrator"]["step"] = json!(-0.1),
        "integrator.step",
        "-0.1",
    );
    refused(
        "food",
        |v| v["integrator"]["steps_per_action"] = json!(0),
        "integrator.steps_per_action",
        "0",
    );
    refused("food", |v| v["task"]["food"] = json!([]), "task.food", "[]");
    refused(
        "food",
        |v| v["task"]["time_limit"] = json!(0),
        "task.time_limit",
        "0",
    );
    refused(
        "target",
        |v| v["task"]["objective"] = json!({"sequence": []}),
        "task.objective.sequence",
        "[]",
    );
    refused(
        "food",
        |v| v["task"]["mouth"]["radii"][1] = json!(0.0),
        "task.mouth.radii[1]",
        "0",
    );
    refused(
        "food",
        |v| v["randomize"] = json!({"base_angle": [0.2, 0.1]}),
        "randomize.base_angle",
        "0.2",
    );
    // A degenerate compartment: pair 5 moved onto pair 4.
    refused(
        "food",
        |v| {
            v["arm"]["pairs"][5]["upper"]["position"] = json!([4.0, 1.0 + 1e-12]);
            v["arm"]["pairs"][5]["lower"]["position"] = json!([4.0, 1e-12]);
        },
        "arm compartment 5 (pairs 4 and 5)",
        "area",
    );
}

#[test]
fn non_finite_numbers_are_refused_wherever_they_appear() {
    // JSON has no infinities, but TOML does, and so do scenes built in code.
    let mut scene = Scene::builtin("food").unwrap();
    scene.arm.pairs[4].lower.position[1] = f64::NAN;
    let err = scene.validate().unwrap_err();
    assert!(
        err.to_string()
            .contains("arm.pairs[4].lower.position[1] = NaN"),
        "{err}"
    );
    let mut scene = Scene::builtin("food").unwrap();
    scene.constants.pressure = f64::INFINITY;
    assert!(scene
        .validate()
        .unwrap_err()
        .to_string()
        .contains("constants.pressure = inf"));
    let toml = Scene::builtin("target")
        .unwrap()
        .to_toml_string()
        .unwrap()
        .replace("reward = 10.0", "reward = inf");
    let err = Scene::from_toml_str(&toml).unwrap_err();
    assert!(
        err.to_string()
            .contains("task.objective.target.reward = inf"),
        "{err}"
    );
}

#[test]
fn constant_overrides_apply_and_unknown_names_are_refused() {
    let mut scene = Scene::builtin("food").unwrap();
    let mut o = BTreeMap::new();
    o.insert("pressure".to_string(), 12.5);
    scene.apply_overrides(&o).unwrap();
    assert_eq!(scene.constants.pressure, 12.5);
    o.insert("buoyancy".to_string(), 1.0);
    let err = scene.apply_overrides(&o).unwrap_err();
    assert!(matches!(err, SceneError::UnknownConstant { ref name, .. } if name == "buoyancy"));
    let mut o = BTreeMap::new();
    o.insert("repulsion_threshold".to_string(), -1.0);
    assert!(scene.apply_overrides(&o).is_err());
    assert_eq!(
        scene.constants.repulsion_threshold, 0.7,
        "a refused override changes nothing"
    );
}

#[test]
fn generated_arms_have_the_requested_size() {
    for n in [1, 10, 400] {
        let env = Env::new(Scene::builtin(&format!("arm-{n}")).unwrap()).unwrap();
        assert_eq!(env.spec().action_space.len(), 3 * n);
        assert_eq!(env.spec().observation_space.len(), 2 + 8 * n);
    }
    assert!(matches!(
        Scene::builtin("arm-0"),
        Err(SceneError::UnknownBuiltin { .. })
    ));
    assert!(matches!(
        Scene::builtin("../etc/passwd"),
        Err(SceneError::UnknownBuiltin { .. })
    ));
}

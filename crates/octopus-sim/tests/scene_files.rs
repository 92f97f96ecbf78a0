//! Scene files: the 2006 XML scenes kept in `scenes/2006`, the catalogue that names them, the
//! errors a bad file gets, and the JSON reading rules of inline scenes.

use std::path::{Path, PathBuf};

use octopus_sim::scene::{SceneCatalogue, SceneOrigin, TaskSpec};
use octopus_sim::{CatalogueError, Env, Scene, SceneError, Variant};

fn xml_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/2006")
}

fn read(name: &str) -> String {
    std::fs::read_to_string(xml_dir().join(name)).unwrap()
}

#[test]
fn every_xml_scene_of_the_directory_registers_twice_and_builds() {
    let mut files: Vec<PathBuf> = std::fs::read_dir(xml_dir())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "xml"))
        .collect();
    files.sort();
    assert!(files.len() >= 12, "{files:?}");
    let mut catalogue = SceneCatalogue::new();
    for path in &files {
        let names = catalogue
            .add_file(path, &std::fs::read_to_string(path).unwrap())
            .unwrap_or_else(|e| panic!("{e}"));
        let stem = path.file_stem().unwrap().to_str().unwrap();
        assert_eq!(names, [stem.to_string(), format!("legacy-{stem}")]);
        let described = catalogue.get(stem).unwrap();
        let legacy = catalogue.get(&format!("legacy-{stem}")).unwrap();
        assert_eq!(
            (described.variant, legacy.variant),
            (Variant::Described, Variant::Legacy)
        );
        assert_eq!(described.name, stem);
        assert_eq!(catalogue.legacy_name(stem), format!("legacy-{stem}"));
        let env = Env::new(legacy).unwrap();
        assert!(!env.observation().is_empty());
    }
    assert_eq!(catalogue.files().count(), 2 * files.len());
    let entry = catalogue.files().next().unwrap();
    assert!(matches!(&entry.origin, SceneOrigin::File { path, .. } if path.ends_with(".xml")));
}

#[test]
fn the_start_angles_differ_and_settings_xml_is_the_food_scene() {
    let base_angle = |name: &str| {
        let mut env = Env::new(Scene::from_xml_str(&read(name)).unwrap()).unwrap();
        env.reset(Some(0), &Default::default()).unwrap();
        env.observation()[0]
    };
    let (a, b) = (base_angle("reach-m50.xml"), base_angle("reach-p50.xml"));
    // 100 degrees apart, to the rounding of the written coordinates.
    assert!(((b - a) - 100f64.to_radians()).abs() < 1e-3, "{a} {b}");
    let mut settings = Scene::from_xml_str(&read("settings.xml")).unwrap();
    settings.name = "food".into();
    assert_eq!(settings, Scene::builtin("food").unwrap());
}

#[test]
fn xml_errors_name_the_line_the_element_and_the_value() {
    let good = read("reach-p00.xml");
    let cases: Vec<(String, &[&str])> = vec![
        (
            good.replacen("mass='1'", "mass='heavy'", 1),
            &["line 30", "<upper>", "mass", "\"heavy\"", "not a number"],
        ),
        (
            good.replacen("position='0.08 1'", "position='0.08'", 1),
            &["<upper>", "position", "\"0.08\"", "two numbers"],
        ),
        (
            good.replacen("<pressure>10</pressure>", "<pressure>ten</pressure>", 1),
            &["line 9", "<pressure>", "\"ten\""],
        ),
        (
            good.replacen("<pressure>", "<pressur>", 1)
                .replacen("</pressure>", "</pressur>", 1),
            &["line 9", "unknown constant <pressur>", "pressure"],
        ),
        (
            good.replacen("timeLimit=\"1000\"", "timeLimit=\"soon\"", 1),
            &["<targetTask>", "timeLimit", "\"soon\""],
        ),
        (
            good.replacen("mass='1'", "mass='-1'", 1),
            &[
                "arm.pairs[0].upper.mass",
                "<nodePair> 1, <upper> attribute mass",
                "-1",
                "positive",
            ],
        ),
        (good.replacen("</arm>", "", 1), &["line"]),
    ];
    for (text, needles) in cases {
        let e = Scene::from_xml_str(&text).unwrap_err().to_string();
        for n in needles {
            assert!(e.contains(n), "{n:?} missing from: {e}");
        }
    }
    // Through the catalogue the message starts with the file.
    let mut c = SceneCatalogue::new();
    let bad = good.replacen("mass='1'", "mass='heavy'", 1);
    let e = c.add_file(Path::new("sets/a.xml"), &bad).unwrap_err();
    assert!(matches!(e, CatalogueError::File { .. }));
    assert!(e.to_string().starts_with("sets/a.xml: "), "{e}");
}

#[test]
fn inline_json_reads_null_as_absent_and_integral_floats_as_integers() {
    let mut v: serde_json::Value =
        serde_json::from_str(&Scene::builtin("target").unwrap().to_json_string()).unwrap();
    v["variant"] = serde_json::Value::Null;
    v["randomize"] = serde_json::Value::Null;
    v["integrator"]["rtol"] = serde_json::Value::Null;
    v["arm"]["pairs"][1]["upper"]["velocity"] = serde_json::Value::Null;
    v["task"]["time_limit"] = serde_json::json!(1000.0);
    v["integrator"]["steps_per_action"] = serde_json::json!(2.5e1);
    let scene = Scene::from_json_value(v.clone()).unwrap();
    assert_eq!(scene, Scene::builtin("target").unwrap());
    // The same text from a file.
    assert_eq!(Scene::from_json_str(&v.to_string()).unwrap(), scene);
    // -0.0 keeps its sign in a float field.
    let mut w = v.clone();
    w["arm"]["pairs"][3]["upper"]["velocity"] = serde_json::json!([-0.0, 0.0]);
    let s = Scene::from_json_value(w).unwrap();
    assert!(s.arm.pairs[3].upper.velocity[0].is_sign_negative());
    // A null for a required field is a missing field; a null in an array is refused.
    for (path, reason) in [
        ("name", "missing field `name`"),
        ("task", "missing field `task`"),
    ] {
        let mut w = v.clone();
        w[path] = serde_json::Value::Null;
        let e = Scene::from_json_value(w).unwrap_err().to_string();
        assert!(e.contains(reason), "{e}");
    }
    let mut w = v.clone();
    w["arm"]["pairs"][0]["upper"]["position"] = serde_json::json!([0.0, null]);
    assert!(matches!(
        Scene::from_json_value(w),
        Err(SceneError::Parse { .. })
    ));
    let mut w = v;
    w["task"]["time_limit"] = serde_json::json!(1000.5);
    assert!(Scene::from_json_value(w).is_err());
}

#[test]
fn xml_food_files_keep_their_task() {
    let scene = Scene::from_xml_str(&read("settings.xml")).unwrap();
    let TaskSpec::Food(f) = &scene.task else {
        panic!("settings.xml is a food task")
    };
    assert_eq!(f.food.len(), 2);
}

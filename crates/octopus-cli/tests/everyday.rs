//! The everyday jobs of the `octopus` binary: scene files (validate, convert, scenes, serve),
//! playing episodes (run), the benchmark and summary commands.

use serde_json::{json, Value};
use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Duration;

use octopus_sim::Scene;

mod common;
use common::Served;

fn octopus(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_octopus"))
        .args(args)
        .output()
        .expect("run octopus")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// The 2006-format scenes kept in the repository.
fn xml_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../octopus-sim/scenes/2006")
}

fn xml(name: &str) -> String {
    xml_dir().join(name).display().to_string()
}

#[test]
fn every_xml_scene_of_the_directory_validates() {
    let out = octopus(&["validate", &xml_dir().display().to_string()]);
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", text(&out.stderr));
    let files = std::fs::read_dir(xml_dir()).unwrap().count();
    let ok: Vec<&str> = stdout.lines().filter(|l| l.contains(": ok: ")).collect();
    assert_eq!(ok.len(), files, "{stdout}");
    // Both readings of a 2006 file are named, with their sizes.
    assert!(
        ok.iter()
            .any(|l| l.contains("reach-m20 (") && l.contains("legacy-reach-m20 (")),
        "{stdout}"
    );
    assert!(stdout.contains("10 compartments (30 actions)"), "{stdout}");
}

#[test]
fn validate_reports_the_first_error_of_each_bad_file_and_exits_1() {
    let dir = tempfile::tempdir().unwrap();
    let good = std::fs::read_to_string(xml("reach-p00.xml")).unwrap();
    let bad_value = dir.path().join("bad-mass.xml");
    std::fs::write(&bad_value, good.replacen("mass='1'", "mass='one'", 1)).unwrap();
    let bad_toml = dir.path().join("typo.toml");
    let toml = Scene::builtin("food").unwrap().to_toml_string().unwrap();
    std::fs::write(&bad_toml, toml.replacen("pressure", "presure", 1)).unwrap();
    let fine = dir.path().join("fine.xml");
    std::fs::write(&fine, &good).unwrap();
    let out = octopus(&[
        "validate",
        bad_value.to_str().unwrap(),
        bad_toml.to_str().unwrap(),
        fine.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let stdout = text(&out.stdout);
    // One line per file (a multi-line message continues indented).
    let lines: Vec<&str> = stdout.lines().filter(|l| !l.starts_with(' ')).collect();
    assert_eq!(lines.len(), 3, "{stdout}");
    assert!(
        lines[0].starts_with(bad_value.to_str().unwrap()),
        "{stdout}"
    );
    for needle in ["error", "line 30", "<upper>", "mass", "\"one\""] {
        assert!(lines[0].contains(needle), "{needle}: {}", lines[0]);
    }
    assert!(lines[1].contains("error"), "{}", lines[1]);
    assert!(stdout.contains("unknown field `presure`"), "{stdout}");
    assert!(lines[2].contains(": ok: "), "{}", lines[2]);
    // A name two files of a directory would share is an error of the second.
    std::fs::write(dir.path().join("fine.toml"), &toml).unwrap();
    let out = octopus(&["validate", dir.path().to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        text(&out.stdout).contains("is taken"),
        "{}",
        text(&out.stdout)
    );
}

#[test]
fn convert_round_trips_between_the_formats() {
    let dir = tempfile::tempdir().unwrap();
    let path = |n: &str| dir.path().join(n).display().to_string();
    let original =
        Scene::from_xml_str(&std::fs::read_to_string(xml("reach-m30.xml")).unwrap()).unwrap();
    // XML -> TOML -> JSON -> TOML, each read back with the library.
    let toml = octopus(&["convert", &xml("reach-m30.xml")]);
    assert!(toml.status.success(), "{}", text(&toml.stderr));
    std::fs::write(path("a.toml"), &toml.stdout).unwrap();
    let out = octopus(&[
        "convert",
        &path("a.toml"),
        "--to",
        "json",
        "-o",
        &path("b.json"),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let out = octopus(&[
        "convert",
        &path("b.json"),
        "--to",
        "toml",
        "--name",
        "reach-m30",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let mut expected = original.clone();
    expected.name = "reach-m30".into();
    assert_eq!(Scene::from_toml_str(&text(&toml.stdout)).unwrap(), expected);
    assert_eq!(Scene::from_toml_str(&text(&out.stdout)).unwrap(), expected);
    let mut b = expected.clone();
    b.name = "a".into();
    let json = std::fs::read_to_string(path("b.json")).unwrap();
    assert_eq!(Scene::from_json_str(&json).unwrap(), b);
    // The variant of a 2006 file: described unless asked.
    assert!(text(&toml.stdout).contains("variant = \"described\""));
    let legacy = octopus(&["convert", &xml("reach-m30.xml"), "--variant", "legacy"]);
    let mut want = expected;
    want.variant = octopus_sim::Variant::Legacy;
    assert_eq!(Scene::from_toml_str(&text(&legacy.stdout)).unwrap(), want);
    // A bad file is an error naming it.
    let out = octopus(&["convert", "/nonexistent/x.xml"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("/nonexistent/x.xml"));
}

#[test]
fn run_plays_episodes_prints_returns_and_records() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("run.jsonl");
    let out = octopus(&[
        "run",
        "target",
        "--episodes",
        "2",
        "--seed",
        "5",
        "--policy",
        "constant:0.5",
        "--max-steps",
        "4",
        "--record",
        rec.to_str().unwrap(),
    ]);
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", text(&out.stderr));
    let episodes: Vec<&str> = stdout
        .lines()
        .filter(|l| l.starts_with("episode "))
        .collect();
    assert_eq!(episodes.len(), 2, "{stdout}");
    // Four actions of step reward -0.01 each, and the second episode of seed 5.
    assert!(episodes[0].contains("return -0.040000") && episodes[0].contains("seed 5 episode 0"));
    assert!(episodes[1].contains("seed 5 episode 1"), "{stdout}");
    assert!(stdout.contains("mean return -0.040000"), "{stdout}");
    // The recording replays bit for bit.
    let replay = octopus(&["replay", rec.to_str().unwrap()]);
    assert!(replay.status.success(), "{}", text(&replay.stdout));
    assert!(text(&replay.stdout).contains("2 episode(s), 8 steps"));
    // A 2006 file runs too, under the variant asked for; a bad policy is a usage error.
    let out = octopus(&[
        "run",
        &xml("settings.xml"),
        "--variant",
        "legacy",
        "--max-steps",
        "2",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("scene settings (legacy model)"));
    assert_eq!(
        octopus(&["run", "food", "--policy", "greedy"])
            .status
            .code(),
        Some(2)
    );
    let out = octopus(&["run", "kraken"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("unknown scene \"kraken\""));
}

#[test]
fn scenes_lists_the_family_and_the_files() {
    let out = octopus(&["scenes", "--scenes", &xml_dir().display().to_string()]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    let names: Vec<&str> = stdout
        .lines()
        .map(|l| l.split('\t').next().unwrap())
        .collect();
    for n in octopus_sim::BUILTIN_SCENES {
        assert!(names.contains(n), "{n}: {stdout}");
    }
    for n in [
        "arm-N",
        "settings",
        "legacy-settings",
        "reach-p50",
        "legacy-reach-m50",
    ] {
        assert!(names.contains(&n), "{n}: {stdout}");
    }
    assert!(stdout.contains("food task (2 pieces), 12 compartments (36 actions)"));
}

#[test]
fn bench_speed_quick_writes_a_non_empty_svg() {
    let dir = tempfile::tempdir().unwrap();
    // The cap every processor can meet, so that the machine line names it everywhere.
    let out = Command::new(env!("CARGO_BIN_EXE_octopus"))
        .args(["bench", "speed", "--quick", "--out"])
        .arg(dir.path())
        .env("OCTOPUS_SIMD", "portable")
        .output()
        .expect("run octopus");
    assert!(
        out.status.success(),
        "{}{}",
        text(&out.stdout),
        text(&out.stderr)
    );
    let svg = std::fs::read_to_string(dir.path().join("speed.svg")).unwrap();
    assert!(
        svg.len() > 1000 && svg.contains("<svg") && svg.contains("<text"),
        "{svg}"
    );
    assert!(!text(&out.stderr).contains("FontUnavailable"));
    assert!(text(&out.stdout).contains(&format!("results (CSV, SVG) in {}", dir.path().display())));
    assert!(
        text(&out.stdout).contains("release, portable kernels")
            || text(&out.stdout).contains("debug, portable kernels"),
        "the machine line names the kernels that ran: {}",
        text(&out.stdout)
    );
}

#[test]
fn evaluate_summary_of_a_log_without_results_fails() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("results.jsonl");
    std::fs::write(&log, "not json\n{\"also\": \"not a results line\"}\n").unwrap();
    let out = octopus(&["evaluate-summary", log.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let err = text(&out.stderr);
    assert!(
        err.contains("no results lines") && err.contains("2 unreadable"),
        "{err}"
    );
    std::fs::write(&log, "").unwrap();
    assert_eq!(
        octopus(&["evaluate-summary", log.to_str().unwrap()])
            .status
            .code(),
        Some(1)
    );
}

#[test]
fn render_frames_prints_one_line_for_all_frames() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("r.jsonl");
    let out = octopus(&[
        "run",
        "arm-2",
        "--max-steps",
        "6",
        "--policy",
        "wave",
        "--record",
        rec.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let out_dir = dir.path().join("render");
    let out = octopus(&[
        "render",
        rec.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
        "--frames",
        "--width",
        "240",
    ]);
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", text(&out.stderr));
    assert_eq!(
        std::fs::read_dir(&out_dir).unwrap().count(),
        5 + 7,
        "{stdout}"
    );
    assert!(stdout.contains("wrote 7 frames"), "{stdout}");
    assert!(stdout.lines().count() <= 6, "{stdout}");
}

impl Served {
    fn request(&self, lines: &[Value]) -> Vec<Value> {
        let s = TcpStream::connect(&self.addr).expect("connect");
        s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
        let mut r = BufReader::new(s.try_clone().unwrap());
        let mut w = s;
        lines
            .iter()
            .map(|v| {
                writeln!(w, "{v}").unwrap();
                let mut line = String::new();
                r.read_line(&mut line).unwrap();
                serde_json::from_str(&line).unwrap()
            })
            .collect()
    }
}

#[test]
fn serve_registers_scene_files_by_name() {
    let served = Served::start(&[
        "--log-level",
        "warn",
        "--scenes",
        &xml_dir().display().to_string(),
        "--scene",
        &xml("reach-p20.xml"),
        "--legacy-port",
        "0",
        "--legacy-scene",
        &xml("settings.xml"),
    ]);
    let replies = served.request(&[
        json!({"type": "hello", "data": {"protocol": 1}}),
        json!({"type": "make"}),
        json!({"type": "make", "data": {"scene": "legacy-reach-m40"}}),
        json!({"type": "make", "data": {"scene": "reach-m41"}}),
    ]);
    let hello = &replies[0]["data"];
    assert_eq!(hello["default_scene"], "reach-p20");
    let scenes: Vec<&str> = hello["scenes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_str().unwrap())
        .collect();
    assert_eq!(&scenes[..4], octopus_sim::BUILTIN_SCENES);
    assert!(scenes.contains(&"settings") && scenes.contains(&"legacy-reach-p50"));
    assert_eq!(scenes.len(), 4 + 2 * 12, "{scenes:?}");
    assert_eq!(replies[1]["data"]["spec"]["scene"], "reach-p20");
    assert_eq!(replies[1]["data"]["spec"]["variant"], "described");
    assert_eq!(replies[2]["data"]["spec"]["variant"], "legacy");
    assert_eq!(replies[3]["error"]["code"], "unknown_scene");
    let msg = replies[3]["error"]["message"].as_str().unwrap();
    assert!(msg.contains("reach-m40") && msg.contains("arm-N"), "{msg}");
    // The legacy port serves the 2006 file under the legacy model: the food task's sizes.
    let legacy = TcpStream::connect(served.legacy.as_deref().unwrap()).unwrap();
    legacy
        .set_read_timeout(Some(Duration::from_secs(60)))
        .unwrap();
    let mut r = BufReader::new(legacy.try_clone().unwrap());
    (&legacy).write_all(b"GET_TASK\n").unwrap();
    let mut sizes = String::new();
    r.read_line(&mut sizes).unwrap();
    r.read_line(&mut sizes).unwrap();
    assert_eq!(sizes, "106\n36\n");
}

#[test]
fn a_bad_scene_file_stops_serve_at_startup_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let good = std::fs::read_to_string(xml("reach-p00.xml")).unwrap();
    std::fs::write(dir.path().join("ok.xml"), &good).unwrap();
    std::fs::write(
        dir.path().join("broken.xml"),
        good.replacen("<pressure>10</pressure>", "<pressure>x</pressure>", 1),
    )
    .unwrap();
    let out = octopus(&[
        "serve",
        "--port",
        "0",
        "--scenes",
        dir.path().to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(out.stdout.is_empty(), "it never listened");
    let err = text(&out.stderr);
    assert!(
        err.contains("broken.xml") && err.contains("<pressure>"),
        "{err}"
    );
    let out = octopus(&["serve", "--port", "0", "--scene", "/nonexistent/s.toml"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("/nonexistent/s.toml"));
}

/// A deterministic action of `n` values in [0, 1] for step `t`.
fn wave_action(t: usize, n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| ((i * 7 + t * 3) % 17) as f64 / 16.0)
        .collect()
}

/// The 2006 text protocol over one connection: each token on its own line.
struct Legacy {
    r: BufReader<TcpStream>,
    w: TcpStream,
}

impl Legacy {
    fn connect(addr: &str) -> Legacy {
        let s = TcpStream::connect(addr).expect("connect to the legacy port");
        s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
        Legacy {
            r: BufReader::new(s.try_clone().unwrap()),
            w: s,
        }
    }

    fn send(&mut self, tokens: &[String]) {
        let text: String = tokens.iter().map(|t| format!("{t}\n")).collect();
        self.w.write_all(text.as_bytes()).unwrap();
    }

    fn token(&mut self) -> String {
        let mut line = String::new();
        self.r.read_line(&mut line).unwrap();
        assert!(
            line.ends_with('\n'),
            "the legacy port closed the connection"
        );
        line.trim_end().to_string()
    }

    fn number(&mut self) -> f64 {
        let t = self.token();
        t.parse()
            .unwrap_or_else(|_| panic!("number expected, got {t:?}"))
    }

    /// A terminal flag and a state, as START and the end of STEP send them.
    fn terminal_and_state(&mut self) -> (bool, Vec<f64>) {
        let terminal = self.token() == "1";
        let n: usize = self.token().parse().unwrap();
        (terminal, (0..n).map(|_| self.number()).collect())
    }
}

/// The bits of a JSON array of numbers (bit for bit, -0.0 apart from 0.0).
fn bits(v: &Value) -> Vec<u64> {
    v.as_array()
        .expect("an array")
        .iter()
        .map(|x| x.as_f64().expect("a number").to_bits())
        .collect()
}

#[test]
fn a_2006_file_steps_identically_by_name_inline_and_on_the_legacy_port() {
    // A file no built-in matches (the target arm turned by -30 degrees), served as the
    // default scene and on the legacy port; clients name it, never its path.
    let file = xml("reach-m30.xml");
    let served = Served::start(&[
        "--log-level",
        "warn",
        "--scene",
        &file,
        "--legacy-port",
        "0",
        "--legacy-scene",
        &file,
    ]);
    let inline = octopus(&["convert", &file, "--to", "json", "--variant", "legacy"]);
    assert!(inline.status.success(), "{}", text(&inline.stderr));
    let inline: Value = serde_json::from_slice(&inline.stdout).unwrap();
    const STEPS: usize = 40;
    let n_action = 30;

    let episode = |scene: Value| -> Vec<(Vec<u64>, f64, bool)> {
        let mut lines = vec![
            json!({"type": "make", "data": {"scene": scene}}),
            json!({"type": "reset", "data": {"seed": 0}}),
        ];
        lines.extend(
            (0..STEPS)
                .map(|t| json!({"type": "step", "data": {"action": wave_action(t, n_action)}})),
        );
        let replies = served.request(&lines);
        for r in &replies {
            assert!(r.get("error").is_none(), "{r}");
        }
        assert_eq!(replies[0]["data"]["spec"]["variant"], "legacy");
        let mut out = vec![(bits(&replies[1]["data"]["observation"]), 0.0, false)];
        out.extend(replies[2..].iter().map(|r| {
            let d = &r["data"];
            (
                bits(&d["observation"]),
                d["reward"].as_f64().unwrap(),
                d["terminated"].as_bool().unwrap() || d["truncated"].as_bool().unwrap(),
            )
        }));
        out
    };
    let by_name = episode(json!("legacy-reach-m30"));
    let made_inline = episode(inline);
    assert_eq!(by_name, made_inline);
    // The arm moves, so the comparison compares something.
    assert_ne!(by_name[0].0, by_name[STEPS].0);

    let mut legacy = Legacy::connect(served.legacy.as_deref().unwrap());
    legacy.send(&["GET_TASK".into()]);
    assert_eq!(
        (legacy.token(), legacy.token()),
        ("82".to_string(), n_action.to_string())
    );
    legacy.send(&["START".into()]);
    let (terminal, state) = legacy.terminal_and_state();
    assert!(!terminal);
    let mut on_legacy = vec![(state.iter().map(|x| x.to_bits()).collect(), 0.0, false)];
    for t in 0..STEPS {
        let mut tokens = vec!["STEP".to_string(), n_action.to_string()];
        tokens.extend(wave_action(t, n_action).iter().map(|a| format!("{a:?}")));
        legacy.send(&tokens);
        let reward = legacy.number();
        let (terminal, state) = legacy.terminal_and_state();
        on_legacy.push((
            state.iter().map(|x| x.to_bits()).collect(),
            reward,
            terminal,
        ));
    }
    assert_eq!(on_legacy, by_name);
}

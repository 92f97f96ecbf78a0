//! `octopus replay` and `octopus render` end to end on recordings written by the library.

use octopus_record::{Header, Recorder};
use octopus_sim::{Env, ResetOptions, Scene};
use serde_json::Value;
use std::path::PathBuf;
use std::process::{Command, Output};

fn octopus(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_octopus"))
        .args(args)
        .output()
        .expect("run octopus")
}

/// A six-step `target` episode as text.
fn recording() -> String {
    let mut env = Env::new(Scene::builtin("target").unwrap()).unwrap();
    let n = env.spec().action_space.len();
    let mut rec = Recorder::new(Vec::new(), &Header::new(&env, false)).unwrap();
    rec.reset_env(&mut env, Some(9), &ResetOptions::default())
        .unwrap();
    for k in 0..6 {
        let a: Vec<f64> = (0..n).map(|i| ((i + k) % 4) as f64 / 3.0).collect();
        rec.step_env(&mut env, &a).unwrap();
    }
    String::from_utf8(rec.into_inner()).unwrap()
}

fn write(name: &str, text: &str) -> PathBuf {
    let path =
        std::env::temp_dir().join(format!("octopus-cli-{name}-{}.jsonl", std::process::id()));
    std::fs::write(&path, text).unwrap();
    path
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn a_recording_replays_ok() {
    let path = write("ok", &recording());
    let out = octopus(&["replay", path.to_str().unwrap()]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(
        stdout.contains(": OK, 1 environment(s), 1 episode(s), 6 steps replayed bit for bit"),
        "{stdout}"
    );
    let _ = std::fs::remove_file(path);
}

#[test]
fn one_ulp_off_fails_at_that_step_and_index() {
    let rec = recording();
    let mut lines: Vec<String> = rec.lines().map(str::to_string).collect();
    // Line 6 is step 4.
    let mut v: Value = serde_json::from_str(&lines[5]).unwrap();
    let x = v["observation"][10].as_f64().unwrap();
    v["observation"][10] = Value::from(f64::from_bits(x.to_bits() - 1));
    lines[5] = v.to_string();
    let path = write("ulp", &(lines.join("\n") + "\n"));
    let out = octopus(&["replay", path.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let stdout = text(&out.stdout);
    assert!(
        stdout.contains(
            "MISMATCH after 3 identical steps: line 6, episode 1, step 4: observation[10] differs"
        ),
        "{stdout}"
    );
    let bits = format!("{:#018x}", x.to_bits());
    assert!(stdout.contains(&bits), "{stdout} lacks {bits}");
    let _ = std::fs::remove_file(path);
}

#[test]
fn a_cut_or_missing_file_is_a_clear_error() {
    let rec = recording();
    let path = write("cut", &rec[..rec.len() / 2]);
    let out = octopus(&["replay", path.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = text(&out.stderr);
    assert!(
        stderr.contains("not a recording line (truncated or garbled?)"),
        "{stderr}"
    );
    let _ = std::fs::remove_file(path);

    let out = octopus(&["replay", "/nonexistent/rec.jsonl"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("cannot open /nonexistent/rec.jsonl"));
}

#[test]
fn render_writes_the_animation_the_still_and_the_plot() {
    let path = write("render", &recording());
    let out_dir = std::env::temp_dir().join(format!("octopus-cli-render-{}", std::process::id()));
    let out = octopus(&[
        "render",
        path.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
        "--width",
        "320",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    for f in [
        "episode.gif",
        "still.svg",
        "still.png",
        "reward.png",
        "reward.svg",
    ] {
        let p = out_dir.join(f);
        assert!(
            std::fs::metadata(&p).is_ok_and(|m| m.len() > 100),
            "{}",
            p.display()
        );
        assert!(text(&out.stdout).contains(&format!("wrote {}", p.display())));
    }
    let out = octopus(&["render", path.to_str().unwrap(), "--episode", "3"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("episode 3 was asked for, the recording has 1"));
    let _ = std::fs::remove_dir_all(out_dir);
    let _ = std::fs::remove_file(path);
}

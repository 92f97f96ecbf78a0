//! Recording an episode and replaying it: identical replays pass, a one-ulp change is found
//! at its exact place, broken files give clear errors.

use octopus_record::{replay, Field, Header, RecordError, Recorder, Verdict};
use octopus_sim::{Env, ResetOptions, Scene};
use serde_json::Value;

/// A deterministic, varied action (no RNG crate needed): a travelling wave of activation.
fn action(step: usize, n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| 0.5 + 0.5 * ((step as f64) * 0.3 + (i as f64) * 0.7).sin())
        .collect()
}

/// Two episodes of `food`: 12 steps with seed 5, then 8 steps of the next episode with a
/// reset option, so the episode index and the options both matter on replay.
fn recording() -> String {
    let mut env = Env::new(Scene::builtin("food").unwrap()).unwrap();
    let n = env.spec().action_space.len();
    let mut rec = Recorder::new(Vec::new(), &Header::new(&env, false)).unwrap();
    rec.reset_env(&mut env, Some(5), &ResetOptions::default())
        .unwrap();
    for k in 0..12 {
        rec.step_env(&mut env, &action(k, n)).unwrap();
    }
    let opts = ResetOptions {
        base_angle: Some(0.05),
        ..ResetOptions::default()
    };
    rec.reset_env(&mut env, None, &opts).unwrap();
    for k in 0..8 {
        rec.step_env(&mut env, &action(k + 100, n)).unwrap();
    }
    String::from_utf8(rec.into_inner()).unwrap()
}

/// Applies `edit` to the JSON of line `index` (0-based).
fn edit_line(text: &str, index: usize, edit: impl FnOnce(&mut Value)) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let mut v: Value = serde_json::from_str(&lines[index]).unwrap();
    edit(&mut v);
    lines[index] = serde_json::to_string(&v).unwrap();
    lines.join("\n") + "\n"
}

#[test]
fn a_recording_replays_identically() {
    let text = recording();
    assert_eq!(text.lines().count(), 1 + 1 + 12 + 1 + 8);
    let mut seen = 0;
    let verdict = replay(text.as_bytes(), |_, _| seen += 1).unwrap();
    let Verdict::Identical(s) = verdict else {
        panic!("expected identical, got {verdict:?}")
    };
    assert_eq!((s.environments, s.episodes, s.steps), (1, 2, 20));
    assert_eq!(seen, 23, "the observer sees every line");
}

#[test]
fn one_ulp_in_one_observation_is_found_at_its_step_and_index() {
    let text = recording();
    // Line 9 (0-based 8) is step 7 of episode 1.
    let changed = edit_line(&text, 8, |v| {
        let x = v["observation"][42].as_f64().unwrap();
        v["observation"][42] = Value::from(f64::from_bits(x.to_bits() + 1));
    });
    let verdict = replay(changed.as_bytes(), |_, _| {}).unwrap();
    let Verdict::Mismatch(summary, m) = verdict else {
        panic!("expected a mismatch, got {verdict:?}")
    };
    assert_eq!((m.line, m.episode, m.step), (9, 1, 7));
    assert_eq!((m.field, m.index), (Field::Observation, Some(42)));
    assert_eq!(summary.steps, 6, "steps verified before the mismatch");
    let msg = m.to_string();
    assert!(
        msg.starts_with("line 9, episode 1, step 7: observation[42] differs"),
        "{msg}"
    );
    assert!(msg.contains("0x"), "bits in hex: {msg}");
}

#[test]
fn a_changed_reset_observation_or_reward_is_found() {
    let text = recording();
    // The second episode's reset is line 15 (0-based 14).
    let changed = edit_line(&text, 14, |v| v["observation"][0] = Value::from(1.0));
    let Verdict::Mismatch(_, m) = replay(changed.as_bytes(), |_, _| {}).unwrap() else {
        panic!("expected a mismatch")
    };
    assert_eq!((m.episode, m.step, m.index), (2, 0, Some(0)));
    let changed = edit_line(&text, 3, |v| v["reward"] = Value::from(-0.02));
    let Verdict::Mismatch(_, m) = replay(changed.as_bytes(), |_, _| {}).unwrap() else {
        panic!("expected a mismatch")
    };
    assert_eq!((m.step, m.field), (2, Field::Reward));
}

#[test]
fn a_file_cut_mid_line_is_a_parse_error_at_that_line() {
    let text = recording();
    let cut = &text[..text.len() - 40];
    let err = replay(cut.as_bytes(), |_, _| {}).unwrap_err();
    assert!(
        matches!(err, RecordError::Parse { line: 23, .. }),
        "{err:?}"
    );
    assert!(err.to_string().contains("truncated or garbled"), "{err}");
}

#[test]
fn lines_out_of_order_or_foreign_are_refused() {
    let text = recording();
    let no_header: String = text.lines().skip(1).map(|l| format!("{l}\n")).collect();
    let err = replay(no_header.as_bytes(), |_, _| {}).unwrap_err();
    assert_eq!(err.to_string(), "line 1: a reset before any header");

    let mut lines: Vec<&str> = text.lines().collect();
    lines.remove(1);
    let err = replay(lines.join("\n").as_bytes(), |_, _| {}).unwrap_err();
    assert_eq!(err.to_string(), "line 2: a step before any reset");

    let err = replay(&b"{\"kind\":\"teleport\"}\n"[..], |_, _| {}).unwrap_err();
    assert!(matches!(err, RecordError::Parse { line: 1, .. }), "{err:?}");

    let changed = edit_line(&text, 0, |v| v["version"] = Value::from(7));
    let err = replay(changed.as_bytes(), |_, _| {}).unwrap_err();
    assert!(
        err.to_string()
            .contains("format version 7 is not supported"),
        "{err}"
    );
}

#[test]
fn an_action_the_env_refuses_is_an_error_naming_the_line() {
    let text = recording();
    let changed = edit_line(&text, 2, |v| v["action"][0] = Value::from(2.0));
    let err = replay(changed.as_bytes(), |_, _| {}).unwrap_err();
    assert!(
        matches!(
            err,
            RecordError::Env {
                line: 3,
                what: "action",
                ..
            }
        ),
        "{err:?}"
    );
}

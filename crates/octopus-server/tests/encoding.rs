//! The protocol additions of PROTOCOL.md 4.10 and 4.12: the compact base64
//! encoding is bit-exact with JSON arrays, `same_step` autoreset equals a
//! client's own step-then-reset loop, and a masked reset touches exactly the
//! chosen environments. Replies are checked against the reply schema too.

mod common;

use base64::engine::general_purpose::STANDARD;
use base64::Engine;
use common::{action_len, assert_valid, err_code, load_schema, ok_data, Client, TestServer};
use octopus_sim::Scene;
use serde_json::{json, Value};

/// Deterministic actions in [0, 1] that differ per env and step.
fn action(n: usize, env: u64, step: u64) -> Vec<f64> {
    let mut x =
        (env + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ step.wrapping_mul(0xD1B5_4A32_D192_ED03);
    (0..n)
        .map(|_| {
            x = x
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (x >> 11) as f64 / (1u64 << 53) as f64
        })
        .collect()
}

/// Base64 of little-endian binary64, written independently of the server.
fn b64_f64(values: &[f64]) -> String {
    STANDARD.encode(
        values
            .iter()
            .flat_map(|x| x.to_le_bytes())
            .collect::<Vec<u8>>(),
    )
}

/// Binary64 values out of a base64 reply string.
fn unb64_f64(v: &Value) -> Vec<f64> {
    let bytes = STANDARD
        .decode(
            v.as_str()
                .unwrap_or_else(|| panic!("expected a base64 string, got {v}")),
        )
        .expect("valid base64");
    assert_eq!(bytes.len() % 8, 0);
    bytes
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
        .collect()
}

/// Binary32 values (widened) out of a base64 reply string.
fn unb64_f32(v: &Value) -> Vec<f64> {
    let bytes = STANDARD
        .decode(v.as_str().expect("string"))
        .expect("base64");
    bytes
        .chunks_exact(4)
        .map(|c| f64::from(f32::from_le_bytes(c.try_into().expect("4 bytes"))))
        .collect()
}

/// The values of a JSON array, as parsed.
fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("expected an array, got {v}"))
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// The `food` scene with a short time limit, as an inline scene object.
fn short_food(time_limit: u64) -> Value {
    let mut scene: Value =
        serde_json::from_str(&Scene::builtin("food").expect("food").to_json_string())
            .expect("scene JSON");
    scene["task"]["time_limit"] = json!(time_limit);
    scene
}

async fn ok(c: &mut Client, req: Value, ty: &str) -> Value {
    let r = c.request(req).await;
    let schema = load_schema("reply.schema.json");
    assert_valid(&schema, &r, ty);
    ok_data(&r, ty).clone()
}

#[tokio::test]
async fn f64_is_bit_identical_to_json_arrays_single_and_batch() {
    const N: usize = 3;
    let server = TestServer::default().await;
    let mut json_c = server.connect().await;
    let mut b64_c = server.connect().await;
    let mut f32_c = server.connect().await;
    let made = ok(
        &mut json_c,
        json!({"type": "make", "data": {"scene": "food"}}),
        "make",
    )
    .await;
    assert!(made.get("encoding").is_none(), "echoed only when asked");
    let made = ok(
        &mut b64_c,
        json!({"type": "make", "data": {"scene": "food", "encoding": "f64"}}),
        "make",
    )
    .await;
    assert_eq!(made["encoding"], "f64");
    let n = action_len(&made["spec"]);
    ok(
        &mut f32_c,
        json!({"type": "make", "data": {"scene": "food", "encoding": "f32"}}),
        "make",
    )
    .await;

    let reset = json!({"type": "reset", "data": {"seed": 11}});
    let a = ok(&mut json_c, reset.clone(), "reset").await;
    let b = ok(&mut b64_c, reset.clone(), "reset").await;
    let f = ok(&mut f32_c, reset, "reset").await;
    assert_eq!(
        bits(&floats(&a["observation"])),
        bits(&unb64_f64(&b["observation"]))
    );
    assert_eq!(a["info"], b["info"]);
    let rounded: Vec<f64> = floats(&a["observation"])
        .iter()
        .map(|x| f64::from(*x as f32))
        .collect();
    assert_eq!(bits(&rounded), bits(&unb64_f32(&f["observation"])));

    for k in 0..5 {
        let act = action(n, 0, k);
        let a = ok(
            &mut json_c,
            json!({"type": "step", "data": {"action": act}}),
            "step",
        )
        .await;
        // The base64 session also sends its action as base64.
        let b = ok(
            &mut b64_c,
            json!({"type": "step", "data": {"action": b64_f64(&act)}}),
            "step",
        )
        .await;
        assert_eq!(
            bits(&floats(&a["observation"])),
            bits(&unb64_f64(&b["observation"])),
            "step {k}"
        );
        assert_eq!(a["reward"], b["reward"]);
        assert_eq!(a["info"], b["info"]);
    }
    let a = ok(&mut json_c, json!({"type": "observe"}), "observe").await;
    let b = ok(&mut b64_c, json!({"type": "observe"}), "observe").await;
    assert_eq!(
        bits(&floats(&a["observation"])),
        bits(&unb64_f64(&b["observation"]))
    );

    // Batches: one string of N×L values, row-major.
    let batch = |enc: Option<&str>| {
        let mut data = json!({"scene": "food", "count": N});
        if let Some(enc) = enc {
            data["encoding"] = json!(enc);
        }
        json!({"type": "make", "data": data})
    };
    ok(&mut json_c, batch(None), "make").await;
    let made = ok(&mut b64_c, batch(Some("f64")), "make").await;
    assert_eq!(made["encoding"], "f64");
    let reset = json!({"type": "reset", "data": {"seed": 3}});
    let a = ok(&mut json_c, reset.clone(), "reset").await;
    let b = ok(&mut b64_c, reset, "reset").await;
    let rows = |v: &Value| -> Vec<f64> {
        v.as_array()
            .expect("rows")
            .iter()
            .flat_map(floats)
            .collect()
    };
    assert_eq!(
        bits(&rows(&a["observations"])),
        bits(&unb64_f64(&b["observations"]))
    );
    let l = floats(&a["observations"][0]).len();
    assert_eq!(unb64_f64(&b["observations"]).len(), N * l);
    for k in 0..4 {
        let acts: Vec<Vec<f64>> = (0..N as u64).map(|i| action(n, i, k)).collect();
        let a = ok(
            &mut json_c,
            json!({"type": "step", "data": {"actions": acts}}),
            "step",
        )
        .await;
        let flat: Vec<f64> = acts.concat();
        let b = ok(
            &mut b64_c,
            json!({"type": "step", "data": {"actions": b64_f64(&flat)}}),
            "step",
        )
        .await;
        assert_eq!(
            bits(&rows(&a["observations"])),
            bits(&unb64_f64(&b["observations"])),
            "step {k}"
        );
        assert_eq!(a["rewards"], b["rewards"]);
        assert_eq!(a["infos"], b["infos"]);
        // The envs really differ, so row order matters.
        assert_ne!(a["observations"][0], a["observations"][1]);
    }
    let a = ok(&mut json_c, json!({"type": "observe"}), "observe").await;
    let b = ok(&mut b64_c, json!({"type": "observe"}), "observe").await;
    assert_eq!(
        bits(&rows(&a["observations"])),
        bits(&unb64_f64(&b["observations"]))
    );
    server.shutdown().await;
}

#[tokio::test]
async fn base64_actions_are_refused_naming_the_defect_and_nothing_steps() {
    let server = TestServer::default().await;
    let mut c = server.connect().await;
    let made = ok(
        &mut c,
        json!({"type": "make", "data": {"scene": "food", "count": 2}}),
        "make",
    )
    .await;
    let n = action_len(&made["spec"]);
    ok(
        &mut c,
        json!({"type": "reset", "data": {"seed": 1}}),
        "reset",
    )
    .await;
    let before = ok(&mut c, json!({"type": "observe"}), "observe").await;

    let short = b64_f64(&vec![0.5; 2 * n - 1]);
    let r = c
        .request(json!({"type": "step", "data": {"actions": short}}))
        .await;
    let msg = err_code(&r, "bad_action");
    assert!(
        msg.contains(&format!(
            "expected {} (2 environments × {n} float64",
            16 * n
        )),
        "{msg}"
    );
    let mut values = vec![0.5; 2 * n];
    values[n + 4] = f64::NAN;
    let r = c
        .request(json!({"type": "step", "data": {"actions": b64_f64(&values)}}))
        .await;
    let msg = err_code(&r, "bad_action");
    assert!(msg.starts_with("actions[1][4] is NaN"), "{msg}");
    values[n + 4] = 2.0;
    let r = c
        .request(json!({"type": "step", "data": {"actions": b64_f64(&values)}}))
        .await;
    assert!(err_code(&r, "bad_action").starts_with("actions[1][4] = 2 is outside [0, 1]"));
    let r = c
        .request(json!({"type": "step", "data": {"actions": "not base64"}}))
        .await;
    assert!(err_code(&r, "bad_action").contains("not valid base64"));
    let r = c
        .request(json!({"type": "step", "data": {"actions": 7}}))
        .await;
    assert!(err_code(&r, "bad_request")
        .contains("`actions` must be an array of actions or a base64 string"));
    assert_eq!(
        ok(&mut c, json!({"type": "observe"}), "observe").await,
        before,
        "nothing stepped"
    );

    // A single environment: the same rules for `action`.
    ok(
        &mut c,
        json!({"type": "make", "data": {"scene": "food"}}),
        "make",
    )
    .await;
    ok(&mut c, json!({"type": "reset"}), "reset").await;
    let mut values = vec![0.25; n];
    values[7] = f64::INFINITY;
    let r = c
        .request(json!({"type": "step", "data": {"action": b64_f64(&values)}}))
        .await;
    assert!(err_code(&r, "bad_action").starts_with("action[7] is inf"));
    let r = c
        .request(json!({"type": "step", "data": {"action": b64_f64(&values[..3])}}))
        .await;
    assert!(
        err_code(&r, "bad_action").contains(&format!("decodes to 24 bytes, expected {}", 8 * n))
    );
    // clamp_actions clamps finite base64 values as it clamps numbers.
    ok(
        &mut c,
        json!({"type": "make", "data": {"scene": "food", "clamp_actions": true}}),
        "make",
    )
    .await;
    ok(&mut c, json!({"type": "reset"}), "reset").await;
    let step = ok(
        &mut c,
        json!({"type": "step", "data": {"action": b64_f64(&vec![3.0; n])}}),
        "step",
    )
    .await;
    let mut d = server.connect().await;
    ok(
        &mut d,
        json!({"type": "make", "data": {"scene": "food"}}),
        "make",
    )
    .await;
    ok(&mut d, json!({"type": "reset"}), "reset").await;
    let ones = ok(
        &mut d,
        json!({"type": "step", "data": {"action": vec![1.0; n]}}),
        "step",
    )
    .await;
    assert_eq!(step["observation"], ones["observation"]);
    // An f32 session's base64 actions are 4 bytes per value.
    ok(
        &mut c,
        json!({"type": "make", "data": {"scene": "food", "encoding": "f32"}}),
        "make",
    )
    .await;
    ok(&mut c, json!({"type": "reset"}), "reset").await;
    let r = c
        .request(json!({"type": "step", "data": {"action": b64_f64(&vec![0.5; n])}}))
        .await;
    assert!(err_code(&r, "bad_action").contains(&format!(
        "decodes to {} bytes, expected {}",
        8 * n,
        4 * n
    )));
    let half: Vec<u8> = (0..n).flat_map(|_| 0.5f32.to_le_bytes()).collect();
    ok(
        &mut c,
        json!({"type": "step", "data": {"action": STANDARD.encode(half)}}),
        "step",
    )
    .await;
    let r = c
        .request(json!({"type": "make", "data": {"encoding": "f16"}}))
        .await;
    err_code(&r, "bad_request");
    server.shutdown().await;
}

/// `same_step` is exactly a client that steps each environment and resets it
/// (seed in force, no options) as soon as its episode ends.
#[tokio::test]
async fn same_step_autoreset_equals_a_manual_loop() {
    const LIMIT: u64 = 3;
    const STEPS: u64 = 8;
    for encoding in ["json", "f64"] {
        let server = TestServer::default().await;
        let mut batch = server.connect().await;
        let made = ok(
            &mut batch,
            json!({"type": "make", "data": {"scene": short_food(LIMIT), "count": 2,
                   "autoreset": "same_step", "encoding": encoding}}),
            "make",
        )
        .await;
        assert_eq!(made["autoreset"], "same_step");
        let n = action_len(&made["spec"]);
        let obs = |v: &Value| {
            if encoding == "f64" {
                unb64_f64(v)
            } else {
                floats(v)
            }
        };
        let row = |v: &Value, i: usize, l: usize| -> Vec<f64> {
            if encoding == "f64" {
                unb64_f64(v)[i * l..(i + 1) * l].to_vec()
            } else {
                floats(&v[i])
            }
        };
        let mut singles = Vec::new();
        for seed in [5u64, 6] {
            let mut c = server.connect().await;
            ok(
                &mut c,
                json!({"type": "make", "data": {"scene": short_food(LIMIT)}}),
                "make",
            )
            .await;
            ok(
                &mut c,
                json!({"type": "reset", "data": {"seed": seed}}),
                "reset",
            )
            .await;
            singles.push(c);
        }
        ok(
            &mut batch,
            json!({"type": "reset", "data": {"seeds": [5, 6]}}),
            "reset",
        )
        .await;
        let mut ended = 0;
        for k in 1..=STEPS {
            let acts: Vec<Vec<f64>> = (0..2).map(|i| action(n, i, k)).collect();
            let got = ok(
                &mut batch,
                json!({"type": "step", "data": {"actions": acts}}),
                "step",
            )
            .await;
            for (i, c) in singles.iter_mut().enumerate() {
                let want = ok(
                    c,
                    json!({"type": "step", "data": {"action": acts[i]}}),
                    "step",
                )
                .await;
                let l = floats(&want["observation"]).len();
                assert_eq!(
                    got["rewards"][i], want["reward"],
                    "{encoding} step {k} env {i}"
                );
                assert_eq!(got["terminated"][i], want["terminated"]);
                assert_eq!(got["truncated"][i], want["truncated"]);
                let info = &got["infos"][i];
                for key in ["elapsed_steps", "eaten", "targets_hit", "reason"] {
                    assert_eq!(info[key], want["info"][key], "{key}");
                }
                let over = want["terminated"] == true || want["truncated"] == true;
                assert_eq!(over, k % LIMIT == 0);
                if over {
                    ended += 1;
                    let reset = ok(c, json!({"type": "reset"}), "reset").await;
                    assert_eq!(
                        bits(&obs(&info["final_observation"])),
                        bits(&floats(&want["observation"])),
                        "the ending observation"
                    );
                    assert_eq!(
                        bits(&row(&got["observations"], i, l)),
                        bits(&floats(&reset["observation"]))
                    );
                    assert_eq!(info["autoreset"], reset["info"]);
                } else {
                    assert!(info.get("final_observation").is_none(), "{info}");
                    assert_eq!(info["autoreset"], Value::Null);
                    assert_eq!(
                        bits(&row(&got["observations"], i, l)),
                        bits(&floats(&want["observation"]))
                    );
                }
            }
        }
        assert_eq!(ended, 2 * (STEPS / LIMIT), "episodes ended and restarted");
        server.shutdown().await;
    }
}

#[tokio::test]
async fn a_masked_reset_resets_exactly_the_chosen_environments() {
    let server = TestServer::default().await;
    let mut c = server.connect().await;
    let made = ok(
        &mut c,
        json!({"type": "make", "data": {"scene": "food", "count": 3}}),
        "make",
    )
    .await;
    let n = action_len(&made["spec"]);
    ok(
        &mut c,
        json!({"type": "reset", "data": {"seeds": [1, 2, 3]}}),
        "reset",
    )
    .await;
    let step = |k: u64| json!({"type": "step", "data": {"actions": (0..3).map(|i| action(n, i, k)).collect::<Vec<_>>()}});
    for k in 0..2 {
        ok(&mut c, step(k), "step").await;
    }
    let before = ok(&mut c, json!({"type": "observe"}), "observe").await;

    // Refusals change nothing.
    for (data, what) in [
        (
            json!({"seeds": [null, 9, null], "mask": [false, true]}),
            "mask has 2 entries, expected 3",
        ),
        (
            json!({"seeds": [4, 9, null], "mask": [false, true, false]}),
            "seeds[0] is 4 but mask[0] is false",
        ),
        (
            json!({"mask": [false, true, false], "options": {"food_positions": [[0.0, 0.0]]}}),
            "",
        ),
    ] {
        let r = c.request(json!({"type": "reset", "data": data})).await;
        let msg = err_code(&r, "bad_request");
        assert!(msg.contains(what), "{msg}");
    }
    assert_eq!(
        ok(&mut c, json!({"type": "observe"}), "observe").await,
        before
    );

    let r = ok(
        &mut c,
        json!({"type": "reset", "data": {"seeds": [null, 9, null], "mask": [false, true, false]}}),
        "reset",
    )
    .await;
    assert_eq!(r["infos"], json!([null, {"seed": 9, "episode": 0}, null]));
    assert_eq!(r["observations"][0], before["observations"][0]);
    assert_eq!(r["observations"][2], before["observations"][2]);
    let mut single = server.connect().await;
    ok(
        &mut single,
        json!({"type": "make", "data": {"scene": "food"}}),
        "make",
    )
    .await;
    let fresh = ok(
        &mut single,
        json!({"type": "reset", "data": {"seed": 9}}),
        "reset",
    )
    .await;
    assert_eq!(r["observations"][1], fresh["observation"]);
    // The others kept their episodes going.
    let s = ok(&mut c, step(2), "step").await;
    let elapsed: Vec<Value> = (0..3)
        .map(|i| s["infos"][i]["elapsed_steps"].clone())
        .collect();
    assert_eq!(elapsed, [json!(3), json!(1), json!(3)]);

    // With a base seed, the reset environments get seed + i.
    let r = ok(
        &mut c,
        json!({"type": "reset", "data": {"seed": 10, "mask": [true, false, true]}}),
        "reset",
    )
    .await;
    assert_eq!(
        r["infos"],
        json!([{"seed": 10, "episode": 0}, null, {"seed": 12, "episode": 0}])
    );
    let r = ok(
        &mut c,
        json!({"type": "reset", "data": {"mask": [false, false, false]}}),
        "reset",
    )
    .await;
    assert_eq!(r["infos"], json!([null, null, null]));

    // A single environment has no mask.
    let r = single
        .request(json!({"type": "reset", "data": {"mask": [true]}}))
        .await;
    assert!(err_code(&r, "bad_request").contains("`mask` is for batches"));
    server.shutdown().await;
}

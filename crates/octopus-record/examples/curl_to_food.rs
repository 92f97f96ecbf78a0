//! Records one `food` episode of a scripted policy that curls the arm up under the food and
//! lifts both pieces into the mouth: the recording behind the pictures in `docs/render/`.
//!
//! ```text
//! cargo run -p octopus-record --example curl_to_food -- docs/render/food-episode.jsonl
//! cargo run -p octopus-cli -- render docs/render/food-episode.jsonl --out docs/render
//! ```
//!
//! The policy is constant: the dorsal muscles of the four compartments nearest the base at
//! 0.3 bend the arm upwards, the ventral muscles of the other eight at 0.5 curl the rest of
//! it back under the food. It was picked from a small grid (which compartments, dorsal and
//! ventral levels, transverse on or off) as the one with the best return; it eats both
//! pieces in under a hundred actions.

use std::fs::File;
use std::io::BufWriter;

use octopus_record::{Header, Recorder};
use octopus_sim::{Env, ResetOptions, Scene};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "food-episode.jsonl".to_string());
    let mut env = Env::new(Scene::builtin("food")?)?;
    let mut action = vec![0.0; env.spec().action_space.len()];
    for (j, muscles) in action.chunks_exact_mut(3).enumerate() {
        if j < 4 {
            muscles[0] = 0.3;
        } else {
            muscles[2] = 0.5;
        }
    }
    let mut header = Header::new(&env, false);
    header.source = Some("example curl_to_food".into());
    let mut rec = Recorder::new(BufWriter::new(File::create(&path)?), &header)?;
    rec.reset_env(&mut env, Some(0), &ResetOptions::default())?;
    let mut ret = 0.0;
    loop {
        let out = rec.step_env(&mut env, &action)?;
        ret += out.reward;
        for k in &out.info.eaten {
            println!("step {}: ate food {}", out.info.elapsed_steps, k + 1);
        }
        if out.terminated || out.truncated {
            println!(
                "{} steps, return {ret:.2}, ended by {:?}",
                out.info.elapsed_steps, out.info.reason
            );
            break;
        }
    }
    rec.flush()?;
    println!("wrote {path}");
    Ok(())
}

//! Converts a scene between formats and prints it as TOML (or JSON with `--json`).
//!
//! Run: `cargo run -p octopus-sim --example convert -- path/to/settings.xml [--json] [--name NAME]`
//! The input format follows the file extension (`.xml`, `.toml`, `.json`).

use octopus_sim::Scene;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args
        .first()
        .ok_or("usage: convert FILE [--json] [--name NAME]")?;
    let text = std::fs::read_to_string(path)?;
    let mut scene = if path.ends_with(".xml") {
        Scene::from_xml_str(&text)?
    } else if path.ends_with(".json") {
        Scene::from_json_str(&text)?
    } else {
        Scene::from_toml_str(&text)?
    };
    if let Some(i) = args.iter().position(|a| a == "--name") {
        scene.name = args.get(i + 1).cloned().ok_or("--name needs a value")?;
    }
    if args.iter().any(|a| a == "--json") {
        println!("{}", scene.to_json_string());
    } else {
        print!("{}", scene.to_toml_string()?);
    }
    Ok(())
}

//! `octopus convert`: a scene file in another format.

use std::io::Write;

use anyhow::Context as _;

use crate::args::{ConvertArgs, OutputFormat};

/// Converts one scene file and writes it to stdout or `--out`.
pub fn convert(args: &ConvertArgs) -> anyhow::Result<()> {
    let mut scene = crate::scene_files::read_scene(&args.file, args.variant.map(Into::into))?;
    if let Some(name) = &args.name {
        scene.name = name.clone();
    }
    let mut text = match args.to {
        OutputFormat::Toml => scene.to_toml_string()?,
        OutputFormat::Json => scene.to_json_string(),
    };
    if !text.ends_with('\n') {
        text.push('\n');
    }
    match &args.out {
        Some(path) => std::fs::write(path, text)
            .with_context(|| format!("cannot write {}", path.display()))?,
        None => std::io::stdout().lock().write_all(text.as_bytes())?,
    }
    Ok(())
}

//! `octopus validate`: scene files checked as a server would load them.

use std::io::Write;
use std::path::Path;

use octopus_sim::Env;

use crate::args::ValidateArgs;
use crate::scene_files::{scene_files_in, Loader};

/// Checks every file (a directory: each scene file in it, together, so that two files that
/// would get the same name are caught). Prints one line per file; `Ok(false)` when any failed.
pub fn validate(args: &ValidateArgs) -> anyhow::Result<bool> {
    let mut out = std::io::stdout().lock();
    let mut all_ok = true;
    for path in &args.paths {
        let mut loader = Loader::default();
        let files = if path.is_dir() {
            let files = scene_files_in(path)?;
            if files.is_empty() {
                writeln!(
                    out,
                    "{}: no scene files (.toml, .json, .xml)",
                    path.display()
                )?;
                all_ok = false;
            }
            files
        } else {
            vec![path.clone()]
        };
        for file in files {
            let verdict = check(&mut loader, &file);
            all_ok &= verdict.is_ok();
            match verdict {
                Ok(line) => writeln!(out, "{}: ok: {line}", file.display())?,
                Err(e) => {
                    // Most messages start with the file already.
                    let msg = format!("{e:#}");
                    let prefix = format!("{}: ", file.display());
                    let msg = msg.strip_prefix(&prefix).unwrap_or(&msg);
                    // A multi-line message (TOML's quotes the line) stays under its file.
                    let msg = msg.trim_end().replace('\n', "\n    ");
                    writeln!(out, "{}: error: {msg}", file.display())?
                }
            }
        }
    }
    Ok(all_ok)
}

/// Registers `file` and builds an environment of each of its scenes.
fn check(loader: &mut Loader, file: &Path) -> anyhow::Result<String> {
    let names = loader.add_file(file)?;
    let mut parts = Vec::new();
    for name in &names {
        let scene = loader.catalogue().get(name)?;
        let env = Env::new(scene.clone())?;
        parts.push(format!(
            "{name} ({}, {} observations)",
            crate::scenes::summary(&scene),
            env.spec().observation_space.len()
        ));
    }
    Ok(parts.join("; "))
}

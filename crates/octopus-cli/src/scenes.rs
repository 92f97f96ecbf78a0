//! `octopus scenes`: every scene name, one per line, with what it is.

use std::io::Write;

use octopus_sim::scene::{SceneCatalogue, MAX_GENERATED_COMPARTMENTS};
use octopus_sim::{Scene, Variant};

use crate::args::ScenesArgs;
use crate::scene_files::Loader;

/// The wire name of a variant (`described`, `legacy`).
pub fn variant_name(v: Variant) -> &'static str {
    match v {
        Variant::Described => "described",
        Variant::Legacy => "legacy",
    }
}

/// One line about a scene: task, size, model.
pub fn summary(scene: &Scene) -> String {
    let task = scene.task.summary();
    let c = scene.compartments();
    format!(
        "{task}, {c} compartments ({} actions), {} model, time limit {}",
        3 * c,
        variant_name(scene.variant),
        scene.task.time_limit()
    )
}

/// Lists the catalogue: built-ins, the `arm-N` family, then the files of `--scenes`.
pub fn list(args: &ScenesArgs) -> anyhow::Result<()> {
    let mut files = Loader::default();
    for dir in &args.scenes {
        files.add_dir(dir)?;
    }
    let catalogue: &SceneCatalogue = files.catalogue();
    let mut text = String::new();
    for name in octopus_sim::BUILTIN_SCENES {
        let scene = catalogue.get(name)?;
        text.push_str(&format!("{name}\tbuilt-in: {}\n", summary(&scene)));
    }
    text.push_str(&format!(
        "arm-N\tgenerated for N = 1 to {MAX_GENERATED_COMPARTMENTS} (a server allows up to its \
         --max-compartments): target task (1 target), N compartments (3N actions), described \
         model, time limit 1000\n"
    ));
    for entry in catalogue.files() {
        text.push_str(&format!(
            "{}\t{}: {}\n",
            entry.name,
            entry.origin,
            summary(&entry.scene)
        ));
    }
    std::io::stdout().lock().write_all(text.as_bytes())?;
    Ok(())
}

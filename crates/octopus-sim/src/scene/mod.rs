//! Scenes: everything an environment is built from, as one serde type.

mod builtin;
mod catalogue;
mod generate;
mod io;
mod schedule;
mod types;
mod validate;
mod xml;

pub use builtin::{generated_size, BUILTIN_SCENES, DEFAULT_SCENE, MAX_GENERATED_COMPARTMENTS};
pub use catalogue::{
    CatalogueEntry, SceneCatalogue, SceneOrigin, LEGACY_PREFIX, MAX_SCENE_NAME_BYTES,
};
pub use generate::{ArmGenerator, MassProfile};
pub use io::SceneFormat;
pub use schedule::Schedule;
pub use types::*;
pub use xml::XML_CONSTANT_NAMES;

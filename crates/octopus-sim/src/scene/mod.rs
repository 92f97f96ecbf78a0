//! Scenes: everything an environment is built from, as one serde type.

mod builtin;
mod generate;
mod io;
mod types;
mod validate;
mod xml;

pub use builtin::{BUILTIN_SCENES, DEFAULT_SCENE};
pub use generate::{ArmGenerator, MassProfile};
pub use types::*;

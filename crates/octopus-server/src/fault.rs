//! Fault injection for the panic-containment tests (feature `fault-injection`).
//!
//! Compiled only with the feature, which is off by default, never enabled by
//! the `octopus` binary, and refused in optimised builds (see `lib.rs`): a
//! release server has no way to be made to panic on purpose. With the
//! feature, `make` with one of the scene names below panics at a chosen
//! place, so the tests can check that the panic stays inside its session.

use octopus_protocol::Command;
use octopus_protocol::SceneRef;

/// Panics on the session's simulation thread (inside `make`'s job).
pub const PANIC_IN_SIMULATION: &str = "!fault:panic-in-simulation";

/// Panics on the connection's async task while the command runs, where the
/// handler catches it like a simulation panic.
pub const PANIC_IN_COMMAND: &str = "!fault:panic-in-command";

/// Panics on the connection's async task outside any command, so nothing
/// but tokio's task boundary catches it: the connection just drops.
pub const PANIC_IN_TASK: &str = "!fault:panic-in-task";

/// The scene name of a `make`, if the command is one with a name.
fn scene_name(command: &Command) -> Option<&str> {
    match command {
        Command::Make(m) => match &m.scene {
            Some(SceneRef::Name(name)) => Some(name),
            _ => None,
        },
        _ => None,
    }
}

/// Called by `make` on the simulation thread with the scene name.
pub(crate) fn in_simulation(name: &str) {
    if name == PANIC_IN_SIMULATION {
        panic!("fault injection: {PANIC_IN_SIMULATION}");
    }
}

/// Called by the handler just before a command runs, inside the scope whose
/// panics it contains.
pub(crate) fn in_command(command: &Command) {
    if scene_name(command) == Some(PANIC_IN_COMMAND) {
        panic!("fault injection: {PANIC_IN_COMMAND}");
    }
}

/// Called by the handler's read loop, outside any containment scope.
pub(crate) fn in_task(command: &Command) {
    if scene_name(command) == Some(PANIC_IN_TASK) {
        panic!("fault injection: {PANIC_IN_TASK}");
    }
}

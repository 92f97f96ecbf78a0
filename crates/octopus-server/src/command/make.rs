//! `make`: build the session's environment.
//!
//! # Format
//!
//! ```text
//! {"id":2,"type":"make","data":{"scene":"food","overrides":{"pressure":12.0},"clamp_actions":true}}
//! {"id":2,"type":"make","data":{"spec":{"scene":"food","variant":"described",..}}}
//! {"id":3,"type":"make","data":{"scene":"food","count":8,"autoreset":"next_step"}}
//! {"id":3,"type":"make","data":{"spec":{..},"count":8,"autoreset":"next_step"}}
//! ```

use super::Context;
use crate::batch::Batch;
use crate::error::{ErrorCode, ProtoError};
use crate::limits::{Config, MAX_STEPS_PER_ACTION};
use crate::protocol::{BatchSpecReply, MakeRequest, ReplyBody, SceneRef, SpecReply};
use octopus_sim::scene::generated_size;
use octopus_sim::{Env, Scene};
use serde_json::Value;

impl MakeRequest {
    /// Builds the scene and the environment on the simulation thread (both
    /// can be costly for big scenes) and swaps it in only on success, so a
    /// failed `make` leaves the previous environment untouched.
    pub(crate) async fn apply(self, ctx: &Context<'_>) -> Result<ReplyBody, ProtoError> {
        let count = batch_count(self.count, self.autoreset.is_some(), ctx.config)?;
        ctx.sim
            .call(move |session| {
                let record_dir = record_dir(self.record, &session.config)?;
                let scene = build_scene(self.scene, self.overrides.as_ref(), &session.config)?;
                tracing::info!(
                    scene = %scene.name,
                    compartments = scene.compartments(),
                    count = count.unwrap_or(1),
                    "make"
                );
                let clamp = self.clamp_actions.unwrap_or(false);
                if let Some(count) = count {
                    if self.record == Some(true) {
                        return Err(ProtoError::bad_request(
                            "invalid `make` data: batched sessions are not recorded: \
                             drop \"record\" or \"count\"",
                        ));
                    }
                    let autoreset = self.autoreset.unwrap_or_default();
                    let pool =
                        crate::sim_pool::shared(session.config.sim_threads).map_err(|e| {
                            ProtoError::internal(format!(
                                "cannot start the simulation threads: {e}"
                            ))
                        })?;
                    let batch = Batch::new(scene, count, autoreset, pool).map_err(|e| {
                        ProtoError::new(ErrorCode::InvalidScene, format!("invalid scene: {e}"))
                    })?;
                    let spec = batch.spec().clone();
                    session.env = None;
                    session.recorder = None;
                    session.batch = Some(batch);
                    session.clamp_actions = clamp;
                    return Ok(ReplyBody::BatchMake(BatchSpecReply {
                        spec,
                        count,
                        autoreset,
                    }));
                }
                let env = Env::new(scene).map_err(|e| {
                    ProtoError::new(ErrorCode::InvalidScene, format!("invalid scene: {e}"))
                })?;
                let spec = env.spec().clone();
                session.recorder = record_dir
                    .map(|dir| crate::record::SessionRecorder::new(dir, session.id, &env, clamp));
                session.env = Some(env);
                session.batch = None;
                session.clamp_actions = clamp;
                Ok(ReplyBody::Make(SpecReply { spec }))
            })
            .await
    }
}

/// Checks a batch's `count` against the limit before anything is built;
/// `None` means one environment without batching.
fn batch_count(
    count: Option<u64>,
    autoreset: bool,
    config: &Config,
) -> Result<Option<usize>, ProtoError> {
    let Some(count) = count else {
        if autoreset {
            return Err(ProtoError::bad_request(
                "invalid `make` data: `autoreset` applies to batches only: give `count` too",
            ));
        }
        return Ok(None);
    };
    if count == 0 {
        return Err(ProtoError::bad_request(format!(
            "invalid `make` data: count must be from 1 to {}, got 0",
            config.max_batch
        )));
    }
    match usize::try_from(count) {
        Ok(n) if n <= config.max_batch => Ok(Some(n)),
        _ => Err(ProtoError::new(
            ErrorCode::TooLarge,
            format!(
                "a batch of {count} environments is more than this server allows ({})",
                config.max_batch
            ),
        )),
    }
}

/// Where this environment is recorded: the operator's directory unless the
/// client opted out; asking for a recording on a server that has no record
/// directory is refused (the client cannot name one).
fn record_dir(
    record: Option<bool>,
    config: &Config,
) -> Result<Option<&std::path::Path>, ProtoError> {
    match (record, config.record_dir.as_deref()) {
        (Some(false), _) | (None, None) => Ok(None),
        (_, Some(dir)) => Ok(Some(dir)),
        (Some(true), None) => Err(ProtoError::bad_request(
            "this server does not record: \"record\": true needs a server started with --record-dir",
        )),
    }
}

/// Resolves the requested scene, applies overrides and checks the limits.
fn build_scene(
    scene: Option<SceneRef>,
    overrides: Option<&std::collections::BTreeMap<String, f64>>,
    config: &Config,
) -> Result<Scene, ProtoError> {
    let mut scene = match scene {
        None => config.scenes.get(&config.default_scene).map_err(|e| {
            ProtoError::internal(format!("the server's default scene is unusable: {e}"))
        })?,
        Some(SceneRef::Name(name)) => builtin(&name, config)?,
        Some(SceneRef::Inline(map)) => Scene::from_json_value(Value::Object(map)).map_err(|e| {
            ProtoError::new(
                ErrorCode::InvalidScene,
                format!("invalid inline scene: {e}"),
            )
        })?,
    };
    if let Some(overrides) = overrides {
        scene.apply_overrides(overrides).map_err(|e| {
            ProtoError::new(ErrorCode::InvalidScene, format!("invalid override: {e}"))
        })?;
    }
    check_limits(&scene, config)?;
    Ok(scene)
}

/// Looks a name up in the server's scene catalogue only (the built-ins, the
/// operator's scene files read at startup, and `arm-N`): no name ever
/// reaches the file system, and path-like names are refused explicitly so
/// the message says why. For `arm-N` (an arm of N compartments with a target
/// task) N is checked against the limit before anything is built.
fn builtin(name: &str, config: &Config) -> Result<Scene, ProtoError> {
    #[cfg(feature = "fault-injection")]
    crate::fault::in_simulation(name);
    crate::limits::check_name("the scene name", name)?;
    let known = config.scenes.known();
    if name.contains(['/', '\\', '\0']) || name.contains("..") {
        return Err(ProtoError::new(
            ErrorCode::UnknownScene,
            format!(
                "scene names may not contain path separators or '..': got {name:?}; \
                 known scenes: {known}"
            ),
        ));
    }
    // Saturated: a number too big for usize is certainly over the limit.
    if let Some(n) = generated_size(name) {
        if n > config.max_compartments {
            return Err(ProtoError::new(
                ErrorCode::TooLarge,
                format!(
                    "scene has {n} compartments, this server allows at most {}",
                    config.max_compartments
                ),
            ));
        }
    } else if !config.scenes.contains(name) {
        return Err(ProtoError::new(
            ErrorCode::UnknownScene,
            format!("unknown scene {name:?}: expected one of {known}"),
        ));
    }
    config
        .scenes
        .get(name)
        .map_err(|e| ProtoError::new(ErrorCode::UnknownScene, e.to_string()))
}

/// Refuses scenes over the configured sizes before `Env::new` allocates
/// for them.
fn check_limits(scene: &Scene, config: &Config) -> Result<(), ProtoError> {
    crate::limits::check_name("the scene name", &scene.name)?;
    let checks = [
        (
            "compartments",
            scene.compartments(),
            config.max_compartments,
        ),
        ("food items", scene.food_count(), config.max_food),
        ("targets", scene.target_count(), config.max_targets),
        (
            "integrator steps per action",
            scene.integrator.steps_per_action as usize,
            MAX_STEPS_PER_ACTION as usize,
        ),
    ];
    for (what, count, max) in checks {
        if count > max {
            return Err(ProtoError::new(
                ErrorCode::TooLarge,
                format!("scene has {count} {what}, this server allows at most {max}"),
            ));
        }
    }
    Ok(())
}

//! `make`: build the session's environment.
//!
//! # Format
//!
//! ```text
//! {"id":2,"type":"make","data":{"scene":"food","overrides":{"pressure":12.0},"clamp_actions":true}}
//! {"id":2,"type":"make","data":{"spec":{"scene":"food","variant":"described",..}}}
//! ```

use super::Context;
use crate::error::{ErrorCode, ProtoError};
use crate::limits::Config;
use crate::protocol::{MakeRequest, ReplyBody, SceneRef, SpecReply};
use octopus_sim::{Env, Scene, BUILTIN_SCENES};
use serde_json::Value;

impl MakeRequest {
    /// Builds the scene and the environment on the simulation thread (both
    /// can be costly for big scenes) and swaps it in only on success, so a
    /// failed `make` leaves the previous environment untouched.
    pub(crate) async fn apply(self, ctx: &Context<'_>) -> Result<ReplyBody, ProtoError> {
        ctx.sim
            .call(move |session| {
                let record_dir = record_dir(self.record, &session.config)?;
                let scene = build_scene(self.scene, self.overrides.as_ref(), &session.config)?;
                tracing::info!(
                    scene = %scene.name,
                    compartments = scene.compartments(),
                    "make"
                );
                let env = Env::new(scene).map_err(|e| {
                    ProtoError::new(ErrorCode::InvalidScene, format!("invalid scene: {e}"))
                })?;
                let spec = env.spec().clone();
                let clamp = self.clamp_actions.unwrap_or(false);
                session.recorder = record_dir
                    .map(|dir| crate::record::SessionRecorder::new(dir, session.id, &env, clamp));
                session.env = Some(env);
                session.clamp_actions = clamp;
                Ok(ReplyBody::Make(SpecReply { spec }))
            })
            .await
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
        None => Scene::builtin(&config.default_scene).map_err(|e| {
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

/// Looks a name up among the built-in scenes only: no name ever reaches
/// the file system, and path-like names are refused explicitly so the
/// message says why. Besides the catalogue, the simulation generates
/// `arm-N` (an arm of N compartments with a target task); N is checked
/// against the limit before anything is built.
fn builtin(name: &str, config: &Config) -> Result<Scene, ProtoError> {
    let known = format!("{}, arm-N (N compartments)", BUILTIN_SCENES.join(", "));
    if name.contains(['/', '\\', '\0']) || name.contains("..") {
        return Err(ProtoError::new(
            ErrorCode::UnknownScene,
            format!(
                "scene names may not contain path separators or '..': got {name:?}; \
                 known scenes: {known}"
            ),
        ));
    }
    let generated = name
        .strip_prefix("arm-")
        .filter(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()));
    if let Some(digits) = generated {
        // Saturate: a number too big for usize is certainly over the limit.
        let n = digits.parse::<usize>().unwrap_or(usize::MAX);
        if n > config.max_compartments {
            return Err(ProtoError::new(
                ErrorCode::TooLarge,
                format!(
                    "scene has {n} compartments, this server allows at most {}",
                    config.max_compartments
                ),
            ));
        }
    } else if !BUILTIN_SCENES.contains(&name) {
        return Err(ProtoError::new(
            ErrorCode::UnknownScene,
            format!("unknown scene {name:?}: expected one of {known}"),
        ));
    }
    Scene::builtin(name).map_err(|e| ProtoError::new(ErrorCode::UnknownScene, e.to_string()))
}

/// Refuses scenes over the configured sizes before `Env::new` allocates
/// for them.
fn check_limits(scene: &Scene, config: &Config) -> Result<(), ProtoError> {
    let checks = [
        (
            "compartments",
            scene.compartments(),
            config.max_compartments,
        ),
        ("food items", scene.food_count(), config.max_food),
        ("targets", scene.target_count(), config.max_targets),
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

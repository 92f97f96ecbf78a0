//! `make`: build the session's environment.
//!
//! # Format
//!
//! ```text
//! {"id":2,"type":"make","data":{"scene":"food","overrides":{"pressure":12.0},"clamp_actions":true}}
//! {"id":2,"type":"make","data":{"spec":{"scene":"food","variant":"described",..}}}
//! {"id":3,"type":"make","data":{"scene":"food","count":8,"autoreset":"next_step"}}
//! {"id":3,"type":"make","data":{"spec":{..},"count":8,"autoreset":"next_step"}}
//! {"id":4,"type":"make","data":{"scene":"food","count":8,"autoreset":"same_step","encoding":"f64"}}
//! {"id":4,"type":"make","data":{"spec":{..},"count":8,"autoreset":"same_step","encoding":"f64"}}
//! ```

use super::{Apply, Context};
use crate::batch::{self, Batch};
use crate::budget::{Account, Reservation};
use crate::escape::Escaped;
use crate::exec::Units;
use crate::limits::{
    Config, MAX_BATCH_LINE_BYTES, MAX_INDIVISIBLE_SECONDS, MAX_LINE_BYTES, MAX_STEPS_PER_ACTION,
};
use crate::session::{Mode, Session, SessionWork, Single};
use octopus_protocol::encoding::Encoding;
use octopus_protocol::{
    AutoresetMode, BatchSpecReply, MakeRequest, ReplyBody, SceneRef, SpecReply,
};
use octopus_protocol::{ErrorCode, ProtoError};
use octopus_sim::scene::generated_size;
use octopus_sim::{Env, EnvBatch, EnvBatchBuilder, EnvCost, Scene};
use serde_json::Value;
use std::sync::Arc;
use std::time::Instant;

/// Bytes one number takes in a JSON request or reply, at most, as the budget counts it
/// (`0.30000000000000004` and a comma).
const JSON_NUMBER_BYTES: u64 = 24;

/// Bytes one JSON number of a request costs once parsed: the text and the parsed value.
const PARSED_NUMBER_BYTES: u64 = JSON_NUMBER_BYTES + 32 + 8;

impl Apply for MakeRequest {
    /// Builds the scene and the environment (or batch) on the executor, after checking its
    /// estimated cost against the session's and the server's budgets, and swaps it in only
    /// on success, so a failed `make` leaves the previous environment untouched.
    async fn apply(self, ctx: &Context<'_>) -> Result<ReplyBody, ProtoError> {
        let count = batch_count(self.count, self.autoreset.is_some(), ctx.config)?;
        ctx.sim
            .run(MakeWork {
                compartments: compartments_hint(self.scene.as_ref()),
                request: Some(self),
                count,
                account: ctx.sim.account().clone(),
                slots: ctx.sim.executor().slots(),
                batch: None,
            })
            .await
    }
}

/// What a `make` is estimated to cost, and what it reserved for that.
struct Admitted {
    reservation: Reservation,
    max_line: usize,
    step_ns: f64,
    unit_ns: f64,
}

/// A batch being built a piece at a time (a batch of big arms is hundreds of megabytes): the
/// blocks of [`batch::plan`] in order, each a lane group at a time; the first block's model
/// was built (and the scene checked) by `make` itself.
struct PartialBatch {
    scene: Scene,
    /// The block sizes of [`batch::plan`].
    plan: Vec<usize>,
    /// The blocks built.
    blocks: Vec<EnvBatch>,
    /// The block being built.
    building: Option<EnvBatchBuilder>,
    count: usize,
    autoreset: AutoresetMode,
    clamp: bool,
    /// The encoding the request named (echoed), if any.
    encoding: Option<Encoding>,
    admitted: Admitted,
}

/// Arms of more compartments than this take `make` a long unit of work
/// ([`Units::Long`]): building a 1,000-compartment arm's environment took tens of
/// milliseconds, 100 compartments well under one.
const LONG_MAKE_COMPARTMENTS: usize = 200;

/// `make` as sliced work on the session.
struct MakeWork {
    request: Option<MakeRequest>,
    /// The arm's compartments, as far as the request tells before anything is built.
    compartments: usize,
    count: Option<usize>,
    account: Arc<Account>,
    /// The executor's CPU slots (a batch is planned with a block per slot).
    slots: usize,
    batch: Option<PartialBatch>,
}

impl SessionWork for MakeWork {
    type Output = ReplyBody;

    fn slice(
        &mut self,
        session: &mut Session,
        until: Instant,
    ) -> Option<Result<ReplyBody, ProtoError>> {
        if let Some(request) = self.request.take() {
            match self.start(request, session) {
                Ok(Some(reply)) => return Some(Ok(reply)),
                Ok(None) => {}
                Err(e) => return Some(Err(e)),
            }
        }
        let partial = self.batch.as_mut()?;
        // One piece at a time: a block's model (a fresh environment), or a group of four.
        while partial.blocks.len() < partial.plan.len() {
            match partial.building.as_mut() {
                None => {
                    let size = partial.plan[partial.blocks.len()];
                    match EnvBatchBuilder::new(partial.scene.clone(), size) {
                        Ok(builder) => partial.building = Some(builder),
                        // The same scene built the first block.
                        Err(e) => {
                            return Some(Err(ProtoError::internal(format!(
                                "a batch's scene built its first block and then refused: {e}"
                            ))))
                        }
                    }
                }
                Some(builder) => {
                    if builder.build_group() {
                        let builder = partial.building.take()?;
                        partial.blocks.push(builder.finish());
                    }
                }
            }
            if Instant::now() >= until && partial.blocks.len() < partial.plan.len() {
                return None;
            }
        }
        let partial = self.batch.take()?;
        Some(Ok(install_batch(session, partial)))
    }

    /// Building an environment is one unit (reading and checking the scene, the kernels,
    /// the first environment) that grows with the arm: never on the connection's task,
    /// and a long unit for big arms (see [`LONG_MAKE_COMPARTMENTS`]).
    fn units(&self, _session: &Session) -> Units {
        if self.compartments > LONG_MAKE_COMPARTMENTS {
            Units::Long
        } else {
            Units::Worker
        }
    }
}

impl MakeWork {
    /// Resolves and admits the scene and builds the first environment: the reply of a
    /// single-environment `make`, or `None` when a batch's copies are still to be made.
    fn start(
        &mut self,
        request: MakeRequest,
        session: &mut Session,
    ) -> Result<Option<ReplyBody>, ProtoError> {
        let record_dir = record_dir(request.record, &session.config)?;
        let scene = build_scene(
            request.scene,
            request.overrides.as_ref(),
            request.schedule,
            &session.config,
        )?;
        let count = self.count;
        if count.is_some() && request.record == Some(true) {
            return Err(ProtoError::bad_request(
                "invalid `make` data: batched sessions are not recorded: \
                 drop \"record\" or \"count\"",
            ));
        }
        let recorded = count.is_none() && record_dir.is_some();
        let admitted = admit(
            &scene,
            count,
            self.slots,
            recorded,
            &self.account,
            &session.config,
        )?;
        tracing::info!(
            scene = %Escaped(&scene.name),
            compartments = scene.compartments(),
            count = count.unwrap_or(1),
            reserved = admitted.reservation.bytes(),
            "make"
        );
        let clamp = request.clamp_actions.unwrap_or(false);
        let invalid = |e| ProtoError::new(ErrorCode::InvalidScene, format!("invalid scene: {e}"));
        if let Some(count) = count {
            let plan = batch::plan(count, self.slots, &EnvCost::of(&scene));
            let first = EnvBatchBuilder::new(scene.clone(), plan[0]).map_err(invalid)?;
            self.batch = Some(PartialBatch {
                scene,
                plan,
                blocks: Vec::new(),
                building: Some(first),
                count,
                autoreset: request.autoreset.unwrap_or_default(),
                clamp,
                encoding: request.encoding,
                admitted,
            });
            return Ok(None);
        }
        let env = Env::new(scene).map_err(invalid)?;
        let spec = env.spec().clone();
        let recorder = record_dir.map(|dir| {
            let share = session.disk.clone();
            crate::record::SessionRecorder::new(dir, session.id, share, &env, clamp)
        });
        session.mode = Mode::Single(Box::new(Single { env, recorder }));
        session.clamp_actions = clamp;
        session.encoding = request.encoding.unwrap_or_default();
        install_budget(session, admitted);
        Ok(Some(ReplyBody::Make(SpecReply {
            spec,
            encoding: request.encoding,
        })))
    }
}

fn install_batch(session: &mut Session, partial: PartialBatch) -> ReplyBody {
    let PartialBatch {
        blocks,
        count,
        autoreset,
        clamp,
        encoding,
        admitted,
        ..
    } = partial;
    let batch = Batch::from_blocks(blocks, autoreset, encoding.unwrap_or_default());
    let spec = batch.spec().clone();
    session.mode = Mode::Batch(batch);
    session.clamp_actions = clamp;
    session.encoding = encoding.unwrap_or_default();
    install_budget(session, admitted);
    ReplyBody::BatchMake(BatchSpecReply {
        spec,
        count,
        autoreset,
        encoding,
    })
}

/// The new environment's reservation replaces the old one (whose memory was just freed).
fn install_budget(session: &mut Session, admitted: Admitted) {
    session.step_ns = admitted.step_ns;
    session.unit_ns = admitted.unit_ns;
    session.max_line = admitted.max_line;
    session.reservation = Some(admitted.reservation);
}

/// Estimates what the environment of `scene` (or a batch of `count`, as the blocks of
/// [`batch::plan`] for `slots` CPU slots) costs and reserves it, or refuses with `over_budget`
/// (compute) or the budget's refusal (memory) before anything is built.
fn admit(
    scene: &Scene,
    batch: Option<usize>,
    slots: usize,
    recorded: bool,
    account: &Arc<Account>,
    config: &Config,
) -> Result<Admitted, ProtoError> {
    let cost = EnvCost::of(scene);
    let count = batch.unwrap_or(1);
    let n = count as u64;
    let what = if count == 1 {
        format!(
            "an environment of scene {:?}",
            Escaped(&scene.name).to_string()
        )
    } else {
        format!(
            "a batch of {count} environments of scene {:?}",
            Escaped(&scene.name).to_string()
        )
    };
    // Compute: one integrator step (of a batch's group of environments) is the smallest
    // piece work can be divided into, and one step request must fit the per-request budget.
    let piece = batch.map_or(1, |n| n.min(EnvBatch::GROUP));
    let unit_s = cost.ns_per_integrator_step * piece as f64 * 1e-9;
    if unit_s > MAX_INDIVISIBLE_SECONDS {
        let of = match piece {
            1 => String::new(),
            n => format!(" of {n} environments stepped together"),
        };
        return Err(ProtoError::new(
            ErrorCode::OverBudget,
            format!(
                "{what} needs an estimated {unit_s:.2} s of CPU for one integrator step{of}, which \
                 cannot be divided, and this server allows at most {MAX_INDIVISIBLE_SECONDS} s: \
                 use fewer compartments or another integrator"
            ),
        ));
    }
    let step_ns = cost.ns_per_action() * count as f64;
    let budget_s = config.max_step_time.as_secs_f64();
    if step_ns * 1e-9 > budget_s {
        return Err(ProtoError::new(
            ErrorCode::OverBudget,
            format!(
                "one step of {what} needs an estimated {:.1} s of CPU and this server allows \
                 {budget_s} s per request (--max-step-seconds): ask for fewer environments, \
                 compartments or integrator steps",
                step_ns * 1e-9
            ),
        ));
    }
    // Memory: the environments, the replies and the request lines they imply.
    let step_line = n * (cost.action_len as u64 * JSON_NUMBER_BYTES + 64) + 1024;
    if step_line > MAX_BATCH_LINE_BYTES as u64 {
        return Err(ProtoError::new(
            ErrorCode::OverBudget,
            format!(
                "the step requests of {what} would be lines of about {} bytes, over the limit \
                 of {MAX_BATCH_LINE_BYTES}: ask for fewer environments",
                step_line
            ),
        ));
    }
    let max_line = (step_line as usize).max(MAX_LINE_BYTES);
    // The connection's base reservation covers a request of the default line length.
    let line_extra = (max_line - MAX_LINE_BYTES) as u64 * PARSED_NUMBER_BYTES / JSON_NUMBER_BYTES;
    let reply = n * (cost.observation_len as u64 * (JSON_NUMBER_BYTES + 8) + 512);
    let recorder = if recorded { 64 * 1024 } else { 0 };
    let envs = match batch {
        None => cost.fresh_bytes,
        Some(count) => batch::bytes(count, slots, &cost),
    };
    let bytes = envs + reply + line_extra + recorder;
    let reservation = account.reserve(bytes, &what)?;
    Ok(Admitted {
        reservation,
        max_line,
        step_ns,
        unit_ns: cost.ns_per_integrator_step,
    })
}

/// The compartments of the arm a `make` asks for, as far as the request says before the
/// scene is read (0 when only the scene can tell, e.g. an operator's scene file).
fn compartments_hint(scene: Option<&SceneRef>) -> usize {
    match scene {
        Some(SceneRef::Name(name)) => generated_size(name).unwrap_or(0),
        Some(SceneRef::Inline(map)) => map
            .get("arm")
            .and_then(|arm| arm.get("pairs"))
            .and_then(Value::as_array)
            .map_or(0, |pairs| pairs.len().saturating_sub(1)),
        None => 0,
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

/// Resolves the requested scene, applies overrides and the schedule, and checks the limits
/// (the schedule before them: it sets the steps per action the compute budget is of).
fn build_scene(
    scene: Option<SceneRef>,
    overrides: Option<&std::collections::BTreeMap<String, f64>>,
    schedule: Option<octopus_sim::Schedule>,
    config: &Config,
) -> Result<Scene, ProtoError> {
    let mut scene = match scene {
        None => config.scenes.get(&config.default_scene).map_err(|e| {
            ProtoError::internal(format!("the server's default scene is unusable: {e}"))
        })?,
        Some(SceneRef::Name(name)) => builtin(&name, config)?,
        Some(SceneRef::Inline(map)) => inline_scene(map)?,
    };
    if let Some(overrides) = overrides {
        scene.apply_overrides(overrides).map_err(|e| {
            ProtoError::new(ErrorCode::InvalidScene, format!("invalid override: {e}"))
        })?;
    }
    if let Some(schedule) = schedule {
        scene.apply_schedule(schedule).map_err(|e| {
            ProtoError::new(
                ErrorCode::InvalidScene,
                format!("invalid with schedule {schedule}: {e}"),
            )
        })?;
    }
    check_limits(&scene, config)?;
    Ok(scene)
}

/// Parses and validates an inline scene. Read through [`octopus_protocol::strict`], as
/// the rest of the request was (the scene's objects must be objects), after
/// the normalisation every scene reader applies (`null` members are omitted,
/// `1000.0` is the integer 1000; PROTOCOL.md §3.4).
fn inline_scene(map: serde_json::Map<String, Value>) -> Result<Scene, ProtoError> {
    let value = Scene::normalize_json(Value::Object(map));
    let scene = octopus_protocol::strict::from_value::<Scene>(&value)
        .map_err(|e| octopus_sim::SceneError::Parse {
            format: "json",
            message: e.to_string(),
        })
        .and_then(|scene| scene.validate().map(|()| scene));
    scene.map_err(|e| {
        ProtoError::new(
            ErrorCode::InvalidScene,
            format!("invalid inline scene: {e}"),
        )
    })
}

/// Looks a name up in the server's scene catalogue only (the built-ins, the
/// operator's scene files read at startup, and `arm-N`): no name ever
/// reaches the file system, and path-like names are refused explicitly so
/// the message says why. For `arm-N` (an arm of N compartments with a target
/// task) N is checked against the limit before anything is built.
fn builtin(name: &str, config: &Config) -> Result<Scene, ProtoError> {
    #[cfg(all(feature = "fault-injection", debug_assertions))]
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

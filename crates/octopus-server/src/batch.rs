//! A batch: several environments of one scene in one session, reset and
//! stepped together (PROTOCOL.md 4.10).
//!
//! Every operation is all or nothing: the commands validate the whole
//! request first, and [`Batch`] checks every environment's episode before
//! touching any, so an error reply leaves every environment as it was.
//!
//! The environments live in *blocks*, [`EnvBatch`]es of consecutive environments that step
//! four at a time as the SIMD lanes of one evaluation (the simulation's batch layout, same
//! bits as stepping each alone; a partial last group, and every group of a scene whose
//! integrator does not run in lanes, steps its environments one after another). The blocks
//! are planned at `make` ([`plan`]): at least one per CPU slot (so a step can keep every slot
//! busy) and each within [`BLOCK_BYTES`]; `make` builds them a lane group at a time. A step moves the blocks into [`StepPart`]s, one
//! per slot, that the executor runs in parallel and in slices of one lane group, so a big
//! batch neither holds a worker for long nor keeps other sessions waiting; each part also
//! writes its environments' observations as JSON, so serialising the bulk of the reply is not
//! left to one thread.

use crate::exec::{CpuBudget, Work};
use octopus_protocol::encoding::{Encoding, Observations};
use octopus_protocol::{encode_observation, AutoresetMode, BatchStepInfo, BatchStepReply};
use octopus_protocol::{ErrorCode, ProtoError};
use octopus_sim::{
    BatchError, EnvBatch, EnvCost, EnvSpec, EpisodeStatus, ResetInfo, ResetOptions, Scene, StepInfo,
};
use serde_json::value::RawValue;
use std::time::Instant;

/// The most bytes one block is planned to hold (by [`EnvCost::env_batch_bytes`]). Each
/// block holds its own fresh environment (the scene's compiled model, for its partial
/// group), so blocks are few and big: with 64 MiB a batch of 256 `arm-1000` arms was 16
/// blocks and 11 % over the estimate of one model and clones (2.4 % with 256 MiB). `make`
/// builds a block a lane group at a time, so its size does not lengthen a piece of work.
pub const BLOCK_BYTES: u64 = 256 << 20;

/// The block sizes of a batch of `count` environments of a scene that costs `cost`, on an
/// executor of `slots` CPU slots: whole lane groups, at least one block per slot while there
/// are groups to share (a multiple of `slots` blocks, so parts get equal shares), each within
/// [`BLOCK_BYTES`].
pub fn plan(count: usize, slots: usize, cost: &EnvCost) -> Vec<usize> {
    let count = count.max(1);
    let slots = slots.max(1);
    let group = cost.batch_group.max(1);
    let groups = count.div_ceil(group);
    // Each block holds a fresh environment besides its lane groups.
    let per_group = cost.env_batch_bytes(group) - cost.fresh_bytes;
    let fit = BLOCK_BYTES.saturating_sub(cost.fresh_bytes) / per_group.max(1);
    let fit = usize::try_from(fit).unwrap_or(usize::MAX).max(1);
    let by_bytes = groups.div_ceil(fit);
    let blocks = by_bytes
        .max(slots)
        .div_ceil(slots)
        .saturating_mul(slots)
        .clamp(1, groups);
    // Shares of groups that differ by at most one; the last block has the partial group.
    let mut sizes: Vec<usize> = (0..blocks)
        .map(|j| (groups / blocks + usize::from(j < groups % blocks)) * group)
        .collect();
    let shortfall = groups * group - count;
    *sizes.last_mut().expect("at least one block") -= shortfall;
    sizes
}

/// The heap bytes of the blocks of [`plan`]`(count, slots, cost)`.
pub fn bytes(count: usize, slots: usize, cost: &EnvCost) -> u64 {
    plan(count, slots, cost)
        .into_iter()
        .map(|n| cost.env_batch_bytes(n))
        .sum()
}

/// The environments of a batched session.
#[derive(Debug)]
pub struct Batch {
    /// Consecutive runs of environments, in index order (none while a step has them).
    blocks: Vec<EnvBatch>,
    len: usize,
    /// The blocks' spec (kept here, as the blocks leave while a step runs).
    spec: Box<EnvSpec>,
    autoreset: AutoresetMode,
    encoding: Encoding,
}

/// Why one environment's part of a step failed (a bug: see [`Batch::run`]).
#[derive(Debug, thiserror::Error)]
enum StepError {
    #[error("{0}")]
    Batch(#[from] BatchError),
    #[error("{}", .0.message)]
    Encode(ProtoError),
    #[error("environment {0} ran but has no outcome")]
    NoOutcome(usize),
}

impl Batch {
    /// `count` (at least 1) fresh environments of `scene` in the blocks of [`plan`] for
    /// `slots` CPU slots, whose replies use `encoding` (built at once: `make` builds the
    /// blocks in slices and gives them to [`Batch::from_blocks`]).
    pub fn new(
        scene: Scene,
        count: usize,
        slots: usize,
        autoreset: AutoresetMode,
        encoding: Encoding,
    ) -> Result<Batch, octopus_sim::SceneError> {
        let blocks = plan(count, slots, &EnvCost::of(&scene))
            .into_iter()
            .map(|n| EnvBatch::new(scene.clone(), n))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Batch::from_blocks(blocks, autoreset, encoding))
    }

    /// A batch of `blocks` (at least one, all of one scene, none stepped yet), in index
    /// order.
    pub fn from_blocks(
        blocks: Vec<EnvBatch>,
        autoreset: AutoresetMode,
        encoding: Encoding,
    ) -> Batch {
        assert!(!blocks.is_empty(), "a batch has at least one environment");
        Batch {
            len: blocks.iter().map(EnvBatch::len).sum(),
            spec: Box::new(blocks[0].spec().clone()),
            blocks,
            autoreset,
            encoding,
        }
    }

    /// The number of environments.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the batch is empty (never, for a batch made by `make`).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The spec shared by every environment.
    pub fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    /// The autoreset mode.
    pub fn autoreset(&self) -> AutoresetMode {
        self.autoreset
    }

    /// The encoding of the batch's replies.
    pub fn encoding(&self) -> Encoding {
        self.encoding
    }

    /// The blocks the environments live in, in index order.
    pub fn blocks(&self) -> &[EnvBatch] {
        &self.blocks
    }

    /// How many parts a step on `slots` CPU slots runs in (and so keeps busy).
    pub fn parts(&self, slots: usize) -> usize {
        self.blocks.len().clamp(1, slots.max(1))
    }

    /// Every environment's observation, in index order.
    fn rows(&self) -> Vec<&[f64]> {
        self.blocks
            .iter()
            .flat_map(|b| (0..b.len()).map(move |i| b.observation(i)))
            .collect()
    }

    /// Every environment's current observation, in the batch's encoding.
    pub fn observations(&self) -> Result<Observations, ProtoError> {
        self.encoding.observations(self.rows().into_iter())
    }

    /// The block of environment `i` and its index there.
    fn locate(&self, mut i: usize) -> (usize, usize) {
        for (b, block) in self.blocks.iter().enumerate() {
            if i < block.len() {
                return (b, i);
            }
            i -= block.len();
        }
        unreachable!("environment index past the batch's end")
    }

    /// Environment `i`'s episode status.
    fn status(&self, i: usize) -> EpisodeStatus {
        let (b, k) = self.locate(i);
        self.blocks[b].status(k)
    }

    /// Resets environment `i` with `seeds[i]` (`None` = keep its seed in
    /// force), all with the same `options`; with a `mask`, only the
    /// environments whose entry is `true` (the others' infos are `None`).
    pub fn reset(
        &mut self,
        seeds: &[Option<u64>],
        mask: Option<&[bool]>,
        options: &ResetOptions,
    ) -> Result<Vec<Option<ResetInfo>>, ProtoError> {
        let n = self.len;
        if seeds.len() != n {
            return Err(ProtoError::bad_request(format!(
                "seeds has {} entries, expected {n} (one per environment)",
                seeds.len(),
            )));
        }
        if let Some(mask) = mask {
            check_mask(mask, seeds)?;
        }
        let chosen = |i: usize| mask.is_none_or(|m| m[i]);
        let Some(first) = (0..n).find(|&i| chosen(i)) else {
            return Ok(vec![None; n]);
        };
        // Whether options fit depends only on the scene, which all share, and a refused
        // reset changes nothing: the first chosen environment's answer is everyone's.
        let (b, k) = self.locate(first);
        let first_info = self.blocks[b]
            .reset(k, seeds[first], options)
            .map_err(|e| match e {
                BatchError::Env { source, .. } => ProtoError::from(source),
                e => ProtoError::internal(format!("resetting environment {first}: {e}")),
            })?;
        let mut infos = vec![None; first];
        infos.push(Some(first_info));
        let mut i = 0;
        for block in &mut self.blocks {
            for k in 0..block.len() {
                if i > first {
                    let info = chosen(i)
                        .then(|| block.reset(k, seeds[i], options))
                        .transpose()
                        .map_err(|e| {
                            ProtoError::internal(format!(
                                "environment {i} refused a reset that was checked                                  beforehand: {e}"
                            ))
                        })?;
                    infos.push(info);
                }
                i += 1;
            }
        }
        Ok(infos)
    }

    /// Checks that every environment can take a step (the refusals of a batched `step`
    /// that depend on the episodes), before anything steps.
    pub fn check_step(&self) -> Result<(), ProtoError> {
        for i in 0..self.len {
            match (self.status(i), self.autoreset) {
                // NOTE: a `same_step` environment is never over between
                // steps; should one be, it is reset as in `next_step`.
                (EpisodeStatus::Running, _)
                | (EpisodeStatus::Over, AutoresetMode::NextStep | AutoresetMode::SameStep) => {}
                (EpisodeStatus::NotStarted, _) => {
                    return Err(ProtoError::new(
                        ErrorCode::NoEpisode,
                        "no episode has started in this batch: send reset before step",
                    ))
                }
                (EpisodeStatus::Over, AutoresetMode::Disabled) => {
                    return Err(ProtoError::new(
                        ErrorCode::EpisodeOver,
                        format!(
                            "the episode of environment {i} is over (terminated or truncated)                              and autoreset is disabled: send reset to start new episodes"
                        ),
                    ))
                }
            }
        }
        Ok(())
    }

    /// Moves the blocks out into at most `parts` parts (see [`Batch::parts`]) that step them
    /// with `actions` (checked, `A` values per environment), within `budget`, advancing
    /// `per_call` integrator steps of one environment (shared among a lane group's
    /// environments) between looks at the clock. Give the parts' outputs, in order, to
    /// [`Batch::join_step`].
    ///
    /// With `next_step` autoreset an environment whose episode ended is reset instead and
    /// its action ignored; with `same_step` an environment whose episode this step ends is
    /// reset right after it.
    pub fn split_for_step(
        &mut self,
        actions: &[f64],
        parts: usize,
        budget: &CpuBudget,
        per_call: u32,
    ) -> Vec<StepPart> {
        let a = actions.len() / self.len.max(1);
        let parts = self.parts(parts);
        let mut blocks = std::mem::take(&mut self.blocks);
        let mut out = Vec::with_capacity(parts);
        // Contiguous runs of blocks, as many per part as can be (block sizes differ by at
        // most the last one's shortfall), taken from the back.
        let mut end = self.len;
        for p in (0..parts).rev() {
            let count = blocks.len() / (p + 1);
            let mine = blocks.split_off(blocks.len() - count);
            let size: usize = mine.iter().map(EnvBatch::len).sum();
            let start = end - size;
            out.push(StepPart {
                blocks: mine,
                actions: actions[start * a..end * a].to_vec(),
                a,
                autoreset: self.autoreset,
                encoding: self.encoding,
                budget: budget.clone(),
                per_call,
                block: 0,
                chunk: 0,
                offset: 0,
                begun: false,
                was_over: Vec::new(),
                steps: Vec::with_capacity(size),
                error: None,
            });
            end = start;
        }
        out.reverse();
        out
    }

    /// Puts the blocks back from the parts' outputs (in the order
    /// [`Batch::split_for_step`] gave the parts) and builds the reply.
    pub fn join_step(&mut self, outputs: Vec<PartOutput>) -> Result<BatchStepReply, StepFailure> {
        let mut cut = false;
        let mut failure = None;
        let mut steps = Vec::new();
        for out in outputs {
            self.blocks.extend(out.blocks);
            cut |= out.cut;
            if let Some(e) = out.error {
                failure.get_or_insert(e);
            }
            steps.extend(out.steps);
        }
        if let Some(e) = failure {
            return Err(StepFailure::Failed(e));
        }
        if cut {
            return Err(StepFailure::Cut);
        }
        let encoding = self.encoding;
        let n = steps.len();
        let mut rows = Vec::with_capacity(if encoding.is_packed() { 0 } else { n });
        let mut reply = BatchStepReply {
            observations: Observations::Rows(Vec::new()),
            rewards: Vec::with_capacity(n),
            terminated: Vec::with_capacity(n),
            truncated: Vec::with_capacity(n),
            infos: Vec::with_capacity(n),
        };
        for (obs, reward, terminated, truncated, info) in steps {
            rows.extend(obs);
            reply.rewards.push(reward);
            reply.terminated.push(terminated);
            reply.truncated.push(truncated);
            reply.infos.push(info);
        }
        reply.observations = if encoding.is_packed() {
            self.observations().map_err(StepFailure::Failed)?
        } else {
            Observations::Rows(rows)
        };
        Ok(reply)
    }

    /// Ends every environment's episode (after a step cut off part-way, when some have
    /// stepped and others not).
    pub fn end_episodes(&mut self) {
        for block in &mut self.blocks {
            block.end_episodes();
        }
    }
}

/// Refuses a reset `mask` of the wrong length, and a seed for an
/// environment the mask leaves alone (it would be silently ignored).
fn check_mask(mask: &[bool], seeds: &[Option<u64>]) -> Result<(), ProtoError> {
    if mask.len() != seeds.len() {
        return Err(ProtoError::bad_request(format!(
            "mask has {} entries, expected {} (one per environment)",
            mask.len(),
            seeds.len()
        )));
    }
    match mask.iter().zip(seeds).position(|(m, s)| !m && s.is_some()) {
        Some(i) => Err(ProtoError::bad_request(format!(
            "seeds[{i}] is {} but mask[{i}] is false: only the environments being reset \
             take a seed (send null)",
            seeds[i].unwrap_or_default()
        ))),
        None => Ok(()),
    }
}

/// What one environment contributes to a batched `step` reply: its observation as JSON
/// (`None` in a packed encoding, which is written for all environments at once), reward,
/// terminated, truncated and info.
type EnvStep = (Option<Box<RawValue>>, f64, bool, bool, BatchStepInfo);

/// Why a batched step gave no reply.
#[derive(Debug)]
pub enum StepFailure {
    /// It used up its CPU budget part-way.
    Cut,
    /// An environment refused what was checked beforehand (a bug).
    Failed(ProtoError),
}

/// A contiguous run of a batch's blocks, stepped as sliced work a lane group at a time.
#[derive(Debug)]
pub struct StepPart {
    blocks: Vec<EnvBatch>,
    /// The part's environments' actions.
    actions: Vec<f64>,
    a: usize,
    autoreset: AutoresetMode,
    encoding: Encoding,
    budget: CpuBudget,
    per_call: u32,
    /// The block being stepped.
    block: usize,
    /// Its lane group being stepped (a chunk of [`EnvBatch::chunks_mut`]`(1)`).
    chunk: usize,
    /// The part's environments before that block.
    offset: usize,
    /// Whether the group's step has begun.
    begun: bool,
    /// Which of the group's environments were over when its step began (they are reset
    /// instead of stepped).
    was_over: Vec<bool>,
    steps: Vec<EnvStep>,
    error: Option<ProtoError>,
}

/// What a [`StepPart`] gives back: its blocks and what each environment's step produced.
#[derive(Debug)]
pub struct PartOutput {
    blocks: Vec<EnvBatch>,
    steps: Vec<EnvStep>,
    cut: bool,
    error: Option<ProtoError>,
}

impl StepPart {
    fn output(&mut self, cut: bool) -> PartOutput {
        PartOutput {
            blocks: std::mem::take(&mut self.blocks),
            steps: std::mem::take(&mut self.steps),
            cut,
            error: self.error.take(),
        }
    }

    /// Gives up the lane group's step under way, if any.
    fn abandon(&mut self) {
        if self.begun {
            if let Some(mut chunk) = self.blocks[self.block].chunks_mut(1).nth(self.chunk) {
                chunk.abandon_step();
            }
            self.begun = false;
        }
    }

    /// Works through the lane groups until done or `until`; true when done.
    fn advance(&mut self, until: Instant) -> Result<bool, StepError> {
        while let Some(block) = self.blocks.get_mut(self.block) {
            let Some(mut chunk) = block.chunks_mut(1).nth(self.chunk) else {
                self.offset += block.len();
                self.block += 1;
                self.chunk = 0;
                continue;
            };
            let envs = chunk.envs();
            if !self.begun {
                self.was_over.clear();
                self.was_over
                    .extend(envs.clone().map(|i| chunk.status(i) == EpisodeStatus::Over));
                let at = (self.offset + envs.start) * self.a;
                chunk.begin_step(&self.actions[at..at + envs.len() * self.a])?;
                self.begun = true;
            }
            let per_call = (self.per_call / envs.len() as u32).max(1);
            if chunk.continue_step(per_call)? {
                self.begun = false;
                self.chunk += 1;
                for (i, &was_over) in envs.zip(&self.was_over) {
                    let step = if was_over {
                        autoreset_instead(block, i, self.encoding)?
                    } else {
                        finish(block, i, self.autoreset, self.encoding)?
                    };
                    self.steps.push(step);
                }
            }
            if Instant::now() >= until {
                return Ok(self.block == self.blocks.len());
            }
        }
        Ok(true)
    }
}

impl Work for StepPart {
    type Output = PartOutput;

    fn budget(&self) -> Option<&CpuBudget> {
        Some(&self.budget)
    }

    fn slice(&mut self, until: Instant) -> Option<PartOutput> {
        if self.budget.spent() {
            // This part's slices so far, or another part's, used up the request's budget
            // (the executor charges it after every slice).
            self.abandon();
            return Some(self.output(true));
        }
        match self.advance(until) {
            Ok(true) => Some(self.output(false)),
            Ok(false) => None,
            Err(e) => {
                self.abandon();
                self.error = Some(ProtoError::internal(format!(
                    "an environment of the batch refused a step that was checked beforehand: {e}"
                )));
                Some(self.output(false))
            }
        }
    }
}

/// Environment `i` of `block` after its step: its outcome, and with `same_step` autoreset,
/// the reset that follows an episode's end.
fn finish(
    block: &mut EnvBatch,
    i: usize,
    autoreset: AutoresetMode,
    encoding: Encoding,
) -> Result<EnvStep, StepError> {
    let out = block.outcome(i).ok_or(StepError::NoOutcome(i))?;
    let (reward, terminated, truncated) = (out.reward, out.terminated, out.truncated);
    let mut info = BatchStepInfo {
        step: out.info.clone(),
        autoreset: None,
        final_observation: None,
    };
    if autoreset == AutoresetMode::SameStep && (terminated || truncated) {
        info.final_observation = Some(encoding.observation_of(block.observation(i)));
        info.autoreset = Some(block.reset(i, None, &ResetOptions::default())?);
    }
    Ok((
        observation(block.observation(i), encoding)?,
        reward,
        terminated,
        truncated,
        info,
    ))
}

/// What `next_step` autoreset does instead of a step for environment `i` of `block`, whose
/// episode had ended (Gymnasium: reward 0, not terminated, not truncated, the reset's
/// observation). The environment sat the step out (an `EnvBatch` skips an ended episode).
fn autoreset_instead(
    block: &mut EnvBatch,
    i: usize,
    encoding: Encoding,
) -> Result<EnvStep, StepError> {
    let reset = block.reset(i, None, &ResetOptions::default())?;
    let info = BatchStepInfo {
        step: StepInfo {
            elapsed_steps: 0,
            eaten: Vec::new(),
            targets_hit: Vec::new(),
            reason: None,
        },
        autoreset: Some(reset),
        final_observation: None,
    };
    Ok((
        observation(block.observation(i), encoding)?,
        0.0,
        false,
        false,
        info,
    ))
}

/// An observation written as JSON on the worker that stepped it; `None` in a packed
/// encoding.
fn observation(obs: &[f64], encoding: Encoding) -> Result<Option<Box<RawValue>>, StepError> {
    if encoding.is_packed() {
        return Ok(None);
    }
    encode_observation(obs).map(Some).map_err(StepError::Encode)
}

#[cfg(test)]
mod tests {
    use super::*;
    use octopus_sim::scene::IntegratorKind;

    fn cost(name: &str, method: IntegratorKind) -> EnvCost {
        let mut scene = Scene::builtin(name).unwrap();
        scene.integrator.method = method;
        EnvCost::of(&scene)
    }

    #[test]
    fn a_plan_gives_each_slot_whole_lane_groups() {
        let food = cost("food", IntegratorKind::Rk4);
        assert_eq!(food.batch_group, 4);
        assert_eq!(plan(64, 2, &food), [32, 32]);
        assert_eq!(plan(9, 2, &food), [8, 1]);
        assert_eq!(plan(6, 2, &food), [4, 2]);
        assert_eq!(plan(3, 2, &food), [3], "one lane group is not divided");
        assert_eq!(plan(1, 2, &food), [1]);
        assert_eq!(plan(64, 1, &food), [64]);
        assert_eq!(plan(256, 3, &food), [88, 84, 84]);
        // Stepped one after another: single environments are the pieces.
        let dopri5 = cost("food", IntegratorKind::Dopri5);
        assert_eq!(dopri5.batch_group, 1);
        assert_eq!(plan(3, 2, &dopri5), [2, 1]);
    }

    #[test]
    fn a_plan_keeps_blocks_within_their_bytes() {
        let big = cost("arm-400", IntegratorKind::Rk4);
        for (count, slots) in [(100, 2), (1000, 2), (37, 1), (5, 4)] {
            let sizes = plan(count, slots, &big);
            assert_eq!(sizes.iter().sum::<usize>(), count, "{count} on {slots}");
            for &n in &sizes[..sizes.len() - 1] {
                assert_eq!(n % big.batch_group, 0, "{sizes:?}");
            }
            let (most, least) = (sizes.iter().max().unwrap(), sizes.iter().min().unwrap());
            assert!(most - least <= 2 * big.batch_group, "{sizes:?}");
            for &n in &sizes {
                assert!(
                    n <= big.batch_group || big.env_batch_bytes(n) <= BLOCK_BYTES,
                    "{count} on {slots}: a block of {n} ({sizes:?})"
                );
            }
            assert_eq!(
                bytes(count, slots, &big),
                sizes.iter().map(|&n| big.env_batch_bytes(n)).sum::<u64>()
            );
            let groups = count.div_ceil(big.batch_group);
            if groups >= slots {
                assert_eq!(sizes.len() % slots, 0, "{count} on {slots}: {sizes:?}");
            }
        }
    }

    #[test]
    fn a_step_runs_one_part_per_slot_over_whole_blocks() {
        let scene = Scene::builtin("food").unwrap();
        let mut batch =
            Batch::new(scene, 9, 2, AutoresetMode::NextStep, Encoding::default()).unwrap();
        assert_eq!(batch.blocks().len(), 2);
        assert!(batch.blocks().iter().all(EnvBatch::in_lanes));
        assert_eq!((batch.parts(1), batch.parts(2), batch.parts(8)), (1, 2, 2));
        batch
            .reset(&[Some(1); 9], None, &ResetOptions::default())
            .unwrap();
        let a = batch.spec().action_space.len();
        let budget = CpuBudget::new(std::time::Duration::from_secs(60));
        let parts = batch.split_for_step(&vec![0.5; 9 * a], 2, &budget, 1000);
        assert_eq!(parts.len(), 2);
        assert!(batch.blocks().is_empty(), "the parts hold the blocks");
        let far = Instant::now() + std::time::Duration::from_secs(60);
        let outputs: Vec<PartOutput> = parts
            .into_iter()
            .map(|mut p| loop {
                if let Some(out) = p.slice(far) {
                    break out;
                }
            })
            .collect();
        let reply = batch.join_step(outputs).unwrap();
        assert_eq!(batch.blocks().len(), 2);
        assert_eq!(reply.rewards.len(), 9);
        // Same seed, same action: the nine environments agree.
        let Observations::Rows(rows) = &reply.observations else {
            panic!("JSON rows")
        };
        assert!(rows.iter().all(|r| r.get() == rows[0].get()));
        assert!(reply.infos.iter().all(|i| i.step.elapsed_steps == 1));
    }
}

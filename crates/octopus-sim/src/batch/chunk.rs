//! A run of whole lane groups of a batch, stepped on its own.

use std::ops::Range;

use super::group::Group;
use super::Shared;
use crate::error::BatchError;
use crate::kernel::envs::LANES;
use crate::{EnvState, EpisodeStatus, ResetInfo, ResetOptions, StepOutcome};

/// Consecutive environments of an [`EnvBatch`](super::EnvBatch) (whole lane groups), from
/// [`EnvBatch::chunks_mut`](super::EnvBatch::chunks_mut). Chunks are independent: each can be
/// stepped on its own thread, in slices, interleaved with other work. Indices into a chunk are
/// the batch's (`envs().start` is its first environment).
#[derive(Debug)]
pub struct BatchChunk<'a> {
    shared: &'a Shared,
    groups: &'a mut [Group],
    /// The chunk's observations, `D` values per environment.
    obs: &'a mut [f64],
    first: usize,
    len: usize,
}

/// The iterator of [`EnvBatch::chunks_mut`](super::EnvBatch::chunks_mut).
#[derive(Debug)]
pub struct ChunksMut<'a> {
    shared: &'a Shared,
    groups: &'a mut [Group],
    obs: &'a mut [f64],
    /// The next chunk's first environment.
    first: usize,
    /// Environments left.
    left: usize,
    /// Groups per chunk.
    per: usize,
}

impl<'a> ChunksMut<'a> {
    pub(crate) fn new(
        shared: &'a Shared,
        groups: &'a mut [Group],
        obs: &'a mut [f64],
        len: usize,
        per: usize,
    ) -> Self {
        ChunksMut {
            shared,
            groups,
            obs,
            first: 0,
            left: len,
            per: per.max(1),
        }
    }
}

impl<'a> Iterator for ChunksMut<'a> {
    type Item = BatchChunk<'a>;

    fn next(&mut self) -> Option<BatchChunk<'a>> {
        if self.left == 0 {
            return None;
        }
        let g = self.per.min(self.groups.len());
        let len = (g * LANES).min(self.left);
        let d = self.shared.obs_len;
        let (groups, rest) = std::mem::take(&mut self.groups).split_at_mut(g);
        let (obs, orest) = std::mem::take(&mut self.obs).split_at_mut(len * d);
        self.groups = rest;
        self.obs = orest;
        let chunk = BatchChunk::new(self.shared, groups, obs, self.first, len);
        self.first += len;
        self.left -= len;
        Some(chunk)
    }

    /// Skips `n` chunks at once (a scheduler that steps chunk `k` of a batch in slices
    /// asks for it anew each slice).
    fn nth(&mut self, n: usize) -> Option<BatchChunk<'a>> {
        let skip = n.saturating_mul(self.per).min(self.groups.len());
        let len = (skip * LANES).min(self.left);
        let d = self.shared.obs_len;
        self.groups = &mut std::mem::take(&mut self.groups)[skip..];
        self.obs = &mut std::mem::take(&mut self.obs)[len * d..];
        self.first += len;
        self.left -= len;
        self.next()
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let n = self.groups.len().div_ceil(self.per);
        (n, Some(n))
    }
}

impl ExactSizeIterator for ChunksMut<'_> {}

/// Checks the actions of `len` environments from `first` in `groups`.
pub(crate) fn check(
    shared: &Shared,
    groups: &[Group],
    first: usize,
    len: usize,
    actions: &[f64],
) -> Result<(), BatchError> {
    let a = shared.action_len;
    if actions.len() != len * a {
        return Err(BatchError::ActionLength {
            got: actions.len(),
            expected: len * a,
        });
    }
    for (k, action) in actions.chunks_exact(a).enumerate() {
        let g = &groups[k / LANES];
        g.check(shared, k % LANES, action)
            .map_err(|source| BatchError::Env {
                index: first + k,
                source,
            })?;
    }
    Ok(())
}

impl<'a> BatchChunk<'a> {
    pub(crate) fn new(
        shared: &'a Shared,
        groups: &'a mut [Group],
        obs: &'a mut [f64],
        first: usize,
        len: usize,
    ) -> Self {
        BatchChunk {
            shared,
            groups,
            obs,
            first,
            len,
        }
    }

    /// The batch indices of the chunk's environments.
    pub fn envs(&self) -> Range<usize> {
        self.first..self.first + self.len
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Never true.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The group and lane of batch index `i`, if it is in the chunk.
    fn locate(&self, i: usize) -> Result<(usize, usize), BatchError> {
        let k =
            i.checked_sub(self.first)
                .filter(|&k| k < self.len)
                .ok_or(BatchError::NoSuchEnv {
                    index: i,
                    len: self.len,
                })?;
        Ok((k / LANES, k % LANES))
    }

    /// Environment `i`'s observation.
    pub fn observation(&self, i: usize) -> &[f64] {
        let d = self.shared.obs_len;
        let k = i - self.first;
        &self.obs[k * d..(k + 1) * d]
    }

    /// The chunk's observations, `[len × D]`.
    pub fn observations(&self) -> &[f64] {
        self.obs
    }

    /// Environment `i`'s episode status.
    pub fn status(&self, i: usize) -> EpisodeStatus {
        let k = i - self.first;
        self.groups[k / LANES].status(k % LANES)
    }

    /// Environment `i`'s outcome of the last step (see
    /// [`EnvBatch::outcome`](super::EnvBatch::outcome)).
    pub fn outcome(&self, i: usize) -> Option<&StepOutcome> {
        let k = i - self.first;
        let r = self.groups[k / LANES].report(k % LANES);
        r.stepped.then_some(&r.outcome)
    }

    fn stepping(&self) -> bool {
        self.groups.iter().any(Group::stepping)
    }

    /// Resets environment `i` (as [`Env::reset`](crate::Env::reset)).
    pub fn reset(
        &mut self,
        i: usize,
        seed: Option<u64>,
        options: &ResetOptions,
    ) -> Result<ResetInfo, BatchError> {
        let (g, l) = self.locate(i)?;
        let d = self.shared.obs_len;
        let at = (g * LANES + l) * d;
        self.groups[g]
            .reset(self.shared, l, seed, options, &mut self.obs[at..at + d])
            .map_err(|e| reindex(e, i))
    }

    /// Restores environment `i`'s state (as [`Env::set_state`](crate::Env::set_state)).
    pub fn set_state(&mut self, i: usize, s: &EnvState) -> Result<(), BatchError> {
        let (g, l) = self.locate(i)?;
        let d = self.shared.obs_len;
        let at = (g * LANES + l) * d;
        self.groups[g]
            .set_state(self.shared, l, s, &mut self.obs[at..at + d])
            .map_err(|e| reindex(e, i))
    }

    /// Steps every running environment of the chunk with its action from `actions`
    /// (`[len × A]`, the chunk's environments only); the others are skipped. All or nothing.
    pub fn step(&mut self, actions: &[f64]) -> Result<(), BatchError> {
        self.begin_step(actions)?;
        while !self.continue_step(u32::MAX)? {}
        Ok(())
    }

    /// Starts a step (see [`step`](Self::step)) that [`continue_step`](Self::continue_step)
    /// advances in slices. On a refused action nothing changes.
    pub fn begin_step(&mut self, actions: &[f64]) -> Result<(), BatchError> {
        if self.stepping() {
            return Err(BatchError::StepUnderWay);
        }
        check(self.shared, self.groups, self.first, self.len, actions)?;
        let a = self.shared.action_len;
        for (g, actions) in self.groups.iter_mut().zip(actions.chunks(LANES * a)) {
            g.begin(self.shared, actions);
        }
        Ok(())
    }

    /// Advances the step under way by at most `budget` integrator steps (at least one) of
    /// every environment; true once it is complete and the outcomes are in (at once when no
    /// step is under way).
    pub fn continue_step(&mut self, budget: u32) -> Result<bool, BatchError> {
        let d = self.shared.obs_len;
        let mut done = true;
        for (g, obs) in self.groups.iter_mut().zip(self.obs.chunks_mut(LANES * d)) {
            done &= g.advance(self.shared, obs, budget);
        }
        Ok(done)
    }

    /// Gives up the step under way: the environments that were stepping are back at their
    /// states before it and their episodes are over (see
    /// [`Env::abandon_step`](crate::Env::abandon_step)). False when no step was under way.
    pub fn abandon_step(&mut self) -> bool {
        let d = self.shared.obs_len;
        let mut any = false;
        for (g, obs) in self.groups.iter_mut().zip(self.obs.chunks(LANES * d)) {
            any |= g.abandon(self.shared, obs);
        }
        any
    }
}

/// `e` with a group-relative index replaced by the batch index `i`.
fn reindex(e: BatchError, i: usize) -> BatchError {
    match e {
        BatchError::Env { source, .. } => BatchError::Env { index: i, source },
        e => e,
    }
}

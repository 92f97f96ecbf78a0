//! `reset`: start an episode (in a batch: one per environment).
//!
//! # Format
//!
//! ```text
//! {"id":3,"type":"reset","data":{"seed":42,"options":{"base_angle":0.1}}}
//! {"id":3,"type":"reset","data":{"observation":[..],"info":{"seed":42,"episode":0}}}
//! {"id":4,"type":"reset","data":{"seeds":[7,null,9]}}
//! {"id":4,"type":"reset","data":{"observations":[[..],[..],[..]],"infos":[{"seed":7,"episode":0},..]}}
//! {"id":5,"type":"reset","data":{"seeds":[null,11,null],"mask":[false,true,false]}}
//! {"id":5,"type":"reset","data":{"observations":[[..],[..],[..]],"infos":[null,{"seed":11,"episode":0},null]}}
//! ```

use super::{Apply, Context};
use crate::batch::Batch;
use crate::session::{Mode, Session};
use octopus_protocol::ProtoError;
use octopus_protocol::{BatchResetReply, BatchResetRequest, ReplyBody, ResetReply, ResetRequest};
use octopus_sim::ResetOptions;

impl Apply for ResetRequest {
    /// Resets the environment on the simulation thread. In a batch, `seed`
    /// is the base seed: environment `i` gets `seed + i` (Gymnasium's
    /// vector envs do the same); with a `mask`, only the chosen
    /// environments are reset (each still with `seed + i`).
    async fn apply(self, ctx: &Context<'_>) -> Result<ReplyBody, ProtoError> {
        ctx.sim
            .call(move |session| {
                let options = self.options.unwrap_or_default();
                if let Mode::Batch(batch) = &mut session.mode {
                    let mut seeds = derive_seeds(self.seed.map(|s| s.0), batch.len())?;
                    if let Some(mask) = &self.mask {
                        // The base seed reaches only the environments reset.
                        for (seed, reset) in seeds.iter_mut().zip(mask) {
                            if !reset {
                                *seed = None;
                            }
                        }
                    }
                    return reset_batch(batch, &seeds, self.mask.as_deref(), &options);
                }
                if self.mask.is_some() {
                    return Err(ProtoError::bad_request(
                        "`mask` is for batches and this session has a single environment: \
                         drop it, or make with `count`",
                    ));
                }
                let encoding = session.encoding;
                let env = session.env()?;
                let seed = self.seed.map(|s| s.0);
                let info = env.reset(seed, &options)?;
                let observation = env.observation().to_vec();
                let (recording, recording_error) =
                    session.record_reset(seed, &options, info, &observation);
                Ok(ReplyBody::Reset(ResetReply {
                    observation: encoding.observation(observation),
                    info,
                    recording,
                    recording_error,
                }))
            })
            .await
    }
}

impl Apply for BatchResetRequest {
    /// Resets each environment of the batch with its own seed.
    async fn apply(self, ctx: &Context<'_>) -> Result<ReplyBody, ProtoError> {
        ctx.sim
            .call(move |session: &mut Session| {
                let batch = batch_of(session)?;
                let seeds: Vec<Option<u64>> = self.seeds.iter().map(|s| s.map(|s| s.0)).collect();
                reset_batch(
                    batch,
                    &seeds,
                    self.mask.as_deref(),
                    &self.options.unwrap_or_default(),
                )
            })
            .await
    }
}

/// The batch, or why this session has none (a list of seeds needs one).
fn batch_of(session: &mut Session) -> Result<&mut Batch, ProtoError> {
    match &mut session.mode {
        Mode::Batch(batch) => Ok(batch),
        Mode::Single(_) => Err(ProtoError::bad_request(
            "`seeds` is for batches and this session has a single environment: send `seed`, \
             or make with `count`",
        )),
        Mode::Idle => Err(ProtoError::no_env()),
    }
}

/// `seed + i` for environment `i`, or no seeds at all (each environment
/// keeps the seed in force and starts its next episode).
fn derive_seeds(base: Option<u64>, count: usize) -> Result<Vec<Option<u64>>, ProtoError> {
    let Some(base) = base else {
        return Ok(vec![None; count]);
    };
    (0..count as u64)
        .map(|i| {
            base.checked_add(i).map(Some).ok_or_else(|| {
                ProtoError::bad_request(format!(
                    "invalid `reset` data: seed {base} is too large for a batch of {count}: \
                     environment i gets seed + i, which must not exceed {}",
                    u64::MAX
                ))
            })
        })
        .collect()
}

fn reset_batch(
    batch: &mut Batch,
    seeds: &[Option<u64>],
    mask: Option<&[bool]>,
    options: &ResetOptions,
) -> Result<ReplyBody, ProtoError> {
    let infos = batch.reset(seeds, mask, options)?;
    Ok(ReplyBody::BatchReset(BatchResetReply {
        observations: batch.observations()?,
        infos,
    }))
}

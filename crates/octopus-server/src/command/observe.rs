//! `observe`: the current observation.
//!
//! # Format
//!
//! ```text
//! {"id":5,"type":"observe"}
//! {"id":5,"type":"observe","data":{"observation":[..]}}
//! {"id":6,"type":"observe","data":{"observations":[[..],[..]]}}   (a batch)
//! {"id":7,"type":"observe","data":{"observations":"AAAAAAAA8D8.."}}   (a batch, encoding f64)
//! ```

use super::Context;
use crate::session::Mode;
use octopus_protocol::ProtoError;
use octopus_protocol::{BatchObserveReply, ObserveReply, ReplyBody};

/// Reads the observation on the simulation thread (the env lives there).
pub(crate) async fn apply(ctx: &Context<'_>) -> Result<ReplyBody, ProtoError> {
    ctx.sim
        .call(|session| {
            if let Mode::Batch(batch) = &session.mode {
                return Ok(ReplyBody::BatchObserve(BatchObserveReply {
                    observations: batch.observations()?,
                }));
            }
            let encoding = session.encoding;
            let env = session.env()?;
            Ok(ReplyBody::Observe(ObserveReply {
                observation: encoding.observation_of(env.observation()),
            }))
        })
        .await
}

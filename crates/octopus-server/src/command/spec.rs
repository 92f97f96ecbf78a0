//! `spec`: the environment's spec again.
//!
//! # Format
//!
//! ```text
//! {"id":6,"type":"spec"}
//! {"id":6,"type":"spec","data":{"spec":{"scene":"food",..}}}
//! {"id":7,"type":"spec","data":{"spec":{..},"count":8,"autoreset":"next_step"}}   (a batch)
//! ```

use super::Context;
use crate::session::Mode;
use octopus_protocol::ProtoError;
use octopus_protocol::{BatchSpecReply, ReplyBody, SpecReply};

/// Copies the spec off the simulation thread.
pub(crate) async fn apply(ctx: &Context<'_>) -> Result<ReplyBody, ProtoError> {
    ctx.sim
        .call(|session| {
            if let Mode::Batch(batch) = &session.mode {
                return Ok(ReplyBody::BatchSpec(BatchSpecReply {
                    spec: batch.spec().clone(),
                    count: batch.len(),
                    autoreset: batch.autoreset(),
                    encoding: None,
                }));
            }
            let env = session.env()?;
            Ok(ReplyBody::Spec(SpecReply {
                spec: env.spec().clone(),
                encoding: None,
            }))
        })
        .await
}

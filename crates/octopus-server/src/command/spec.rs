//! `spec`: the environment's spec again.
//!
//! # Format
//!
//! ```text
//! {"id":6,"type":"spec"}
//! {"id":6,"type":"spec","data":{"spec":{"scene":"food",..}}}
//! ```

use super::Context;
use crate::error::ProtoError;
use crate::protocol::{ReplyBody, SpecReply};

/// Copies the spec off the simulation thread.
pub(crate) async fn apply(ctx: &Context<'_>) -> Result<ReplyBody, ProtoError> {
    ctx.sim
        .call(|session| {
            let env = session.env()?;
            Ok(ReplyBody::Spec(SpecReply {
                spec: env.spec().clone(),
            }))
        })
        .await
}

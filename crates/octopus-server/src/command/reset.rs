//! `reset`: start an episode.
//!
//! # Format
//!
//! ```text
//! {"id":3,"type":"reset","data":{"seed":42,"options":{"base_angle":0.1}}}
//! {"id":3,"type":"reset","data":{"observation":[..],"info":{"seed":42,"episode":0}}}
//! ```

use super::Context;
use crate::error::ProtoError;
use crate::protocol::{ReplyBody, ResetReply, ResetRequest};

impl ResetRequest {
    /// Resets the environment on the simulation thread.
    pub(crate) async fn apply(self, ctx: &Context<'_>) -> Result<ReplyBody, ProtoError> {
        ctx.sim
            .call(move |session| {
                let env = session.env()?;
                let options = self.options.unwrap_or_default();
                let info = env.reset(self.seed.map(|s| s.0), &options)?;
                Ok(ReplyBody::Reset(ResetReply {
                    observation: env.observation().to_vec(),
                    info,
                }))
            })
            .await
    }
}

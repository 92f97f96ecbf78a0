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
                let seed = self.seed.map(|s| s.0);
                let info = env.reset(seed, &options)?;
                let observation = env.observation().to_vec();
                let (recording, recording_error) =
                    session.record_reset(seed, &options, info, &observation);
                Ok(ReplyBody::Reset(ResetReply {
                    observation,
                    info,
                    recording,
                    recording_error,
                }))
            })
            .await
    }
}

//! `get_state` and `set_state`: save and restore the simulation state.
//!
//! # Format
//!
//! ```text
//! {"id":7,"type":"get_state"}
//! {"id":7,"type":"get_state","data":{"state":{..}}}
//! {"id":8,"type":"set_state","data":{"state":{..}}}
//! {"id":8,"type":"set_state","data":{}}
//! ```

use super::{Apply, Context};
use octopus_protocol::{Empty, ReplyBody, SetStateRequest, StateReply};
use octopus_protocol::{ErrorCode, ProtoError};

/// Snapshots the state on the simulation thread.
pub(crate) async fn get(ctx: &Context<'_>) -> Result<ReplyBody, ProtoError> {
    ctx.sim
        .call(|session| {
            let env = session.env()?;
            Ok(ReplyBody::GetState(StateReply { state: env.state() }))
        })
        .await
}

impl Apply for SetStateRequest {
    /// Restores the state; the env refuses states that do not fit it.
    async fn apply(self, ctx: &Context<'_>) -> Result<ReplyBody, ProtoError> {
        ctx.sim
            .call(move |session| {
                let env = session.env()?;
                env.set_state(&self.state).map_err(|e| {
                    // Every refusal of a state is a bad request; the sim's
                    // message already starts with "invalid state:".
                    ProtoError::new(ErrorCode::BadRequest, ProtoError::from(e).message)
                })?;
                Ok(ReplyBody::SetState(Empty {}))
            })
            .await
    }
}

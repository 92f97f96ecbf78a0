//! `hello`: optional handshake.
//!
//! # Format
//!
//! ```text
//! {"id":1,"type":"hello","data":{"protocol":1,"client":"demo"}}
//! {"id":1,"type":"hello","data":{"server":"octopus-arm","version":"0.1.0","protocol":1,"session":1,"scenes":[..],"default_scene":"food","capabilities":[..],"limits":{..}}}
//! ```

use super::{Apply, Context};
use crate::limits::MAX_LINE_BYTES;
use octopus_protocol::{ErrorCode, ProtoError};
use octopus_protocol::{
    HelloReply, HelloRequest, LimitsInfo, ReplyBody, CAPABILITIES, PROTOCOL_VERSION,
    RECORD_CAPABILITY, SERVER_NAME, SERVER_VERSION,
};

impl Apply for HelloRequest {
    async fn apply(self, ctx: &Context<'_>) -> Result<ReplyBody, ProtoError> {
        reply(&self, ctx)
    }
}

/// Checks the version and describes the server. Needs no simulation, so it runs on the
/// handler task; an evaluation server adds its own fields to this reply.
pub(crate) fn reply(hello: &HelloRequest, ctx: &Context<'_>) -> Result<ReplyBody, ProtoError> {
    {
        if hello.protocol != PROTOCOL_VERSION {
            return Err(ProtoError::new(
                ErrorCode::VersionMismatch,
                format!(
                    "client speaks protocol {}, this server speaks protocol {PROTOCOL_VERSION}",
                    hello.protocol
                ),
            ));
        }
        crate::limits::check_name("`client`", hello.client.as_deref().unwrap_or(""))?;
        tracing::info!(client = hello.client.as_deref().unwrap_or(""), "hello");
        let config = ctx.config;
        let mut capabilities: Vec<String> = CAPABILITIES.iter().map(|s| s.to_string()).collect();
        // Only a server with a record directory can record, so only it says so: a client
        // that wants recordings learns before `make` whether `"record": true` will work.
        if config.record_dir.is_some() {
            capabilities.push(RECORD_CAPABILITY.to_string());
        }
        Ok(ReplyBody::Hello(HelloReply {
            server: SERVER_NAME.to_string(),
            version: SERVER_VERSION.to_string(),
            protocol: PROTOCOL_VERSION,
            session: ctx.session_id,
            scenes: config.scenes.names(),
            default_scene: config.default_scene.clone(),
            capabilities,
            limits: LimitsInfo {
                max_line_bytes: MAX_LINE_BYTES,
                max_compartments: config.max_compartments,
                max_food: config.max_food,
                max_targets: config.max_targets,
                max_connections: config.max_connections,
                idle_timeout_s: config.idle_timeout_s(),
                max_batch: config.max_batch,
            },
        }))
    }
}

//! The `session` target: request lines fed in order through the real command dispatch
//! (`command::apply`) and a real simulation thread, as the connection handler does.

use crate::reply;
use octopus_protocol::{Reply, ReplyBody, Request, SpecReply};
use octopus_server::command::Context;
use octopus_server::session::SimHandle;
use octopus_server::{Config, ErrorCode};
use std::sync::{Arc, OnceLock};
use tokio::runtime::Runtime;

/// Most request lines run per case; the rest of a longer input is ignored, so one case costs
/// at most this many simulation calls.
pub const MAX_REQUESTS: usize = 48;

/// Most integrator steps per action a case goes on with. After a `make` of a scene that asks
/// for more, the case ends: one `step` of such a scene can take seconds (the server's own cap is
/// the business of the limits work of issue 6), and a slow execution would be reported as a
/// timeout instead of finding bugs.
pub const MAX_STEPS_PER_ACTION: u32 = 1000;

/// The limits the fuzzed sessions run under. Small scenes keep executions fast while the
/// built-in `food` (12 compartments) and `target` (10) still fit, and `arm-N` and inline
/// scenes can cross the limits cheaply.
pub fn config() -> Config {
    Config {
        max_compartments: 16,
        max_food: 4,
        max_targets: 4,
        ..Config::default()
    }
}

fn runtime() -> &'static Runtime {
    static RUNTIME: OnceLock<Runtime> = OnceLock::new();
    RUNTIME.get_or_init(|| {
        tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .expect("tokio runtime")
    })
}

/// What must not change when a command is refused: the environment's scene and full state,
/// and the clamping setting. States are compared as JSON, where every non-finite value reads
/// the same (`null`), so a diverged state still equals itself.
#[derive(Debug, PartialEq)]
struct Snapshot {
    env: Option<(String, String)>,
    clamp_actions: bool,
}

async fn snapshot(sim: &SimHandle) -> Snapshot {
    sim.call(|session| {
        // `None` without a single environment (nothing made yet, or a batch).
        let env = session.env().ok().map(|env| {
            let state = serde_json::to_string(&env.state()).expect("state serializes");
            (env.spec().scene.clone(), state)
        });
        Ok(Snapshot {
            env,
            clamp_actions: session.clamp_actions,
        })
    })
    .await
    .expect("snapshot of the session")
}

/// Runs one case: every line of `data` (up to [`MAX_REQUESTS`]) is a request to one fresh
/// session.
pub fn run(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        // The framing refuses non-UTF-8 lines before any command runs (the `frame` target).
        return;
    };
    let config = Arc::new(config());
    runtime().block_on(async {
        let sim = SimHandle::spawn(1, config.clone()).expect("simulation thread");
        let ctx = Context {
            session_id: 1,
            config: &config,
            sim: &sim,
        };
        for line in text.split('\n').take(MAX_REQUESTS) {
            let line = line.strip_suffix('\r').unwrap_or(line);
            if !request(&ctx, line).await {
                break;
            }
        }
    });
}

/// Runs one line as the handler does and checks its reply. Returns false when the case
/// ends: after `close`, or after a `make` of a scene over [`MAX_STEPS_PER_ACTION`].
async fn request(ctx: &Context<'_>, line: &str) -> bool {
    let expected_id = reply::expected_id(line);
    let (out, kind, keep_open) = match Request::parse(line) {
        Err(e) => (Reply::error(e.id, e.error), None, true),
        Ok(Request { id, command }) => {
            let kind = command.name();
            let mut keep_open = !command.closes_connection();
            let before = snapshot(ctx.sim).await;
            let out = match octopus_server::command::apply(command, ctx).await {
                Ok(body) => {
                    if let ReplyBody::Make(SpecReply { spec, .. }) = &body {
                        keep_open &= spec.steps_per_action <= MAX_STEPS_PER_ACTION;
                    }
                    Reply::ok(id, body)
                }
                Err(e) => {
                    assert_ne!(e.code, ErrorCode::Internal, "{line:?} -> {e:?}");
                    let after = snapshot(ctx.sim).await;
                    assert_eq!(
                        before, after,
                        "a refused {kind} changed the session: {line:?}"
                    );
                    Reply::error(id, e)
                }
            };
            (out, Some(kind), keep_open)
        }
    };
    let obj = reply::check_line(&out.to_line());
    reply::check_id(&obj, expected_id.as_ref(), line);
    assert_ne!(
        reply::error_code(&obj),
        Some("internal"),
        "{line:?} -> {obj:?}"
    );
    if let (Some(kind), Some(ty)) = (kind, obj.get("type")) {
        assert_eq!(
            ty.as_str(),
            Some(kind),
            "reply type differs from the request's"
        );
    }
    keep_open
}

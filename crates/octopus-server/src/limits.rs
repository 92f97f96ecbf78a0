//! Limits and server configuration.
//!
//! Every limit is a documented constant so the protocol document, `hello`'s
//! `limits` object and the code cannot drift apart silently.

use std::fmt;
use std::time::Duration;

use subtle::ConstantTimeEq;

use octopus_protocol::{ErrorCode, ProtoError};

/// Longest request line in bytes, not counting the terminating `\n` (a `\r`
/// counts). A longer line is a broken frame: `too_large`, then the connection
/// closes. 1 MiB is far above any sane request (an inline scene of
/// `DEFAULT_MAX_COMPARTMENTS` compartments fits easily) while bounding the
/// memory a single client can make the server buffer.
pub const MAX_LINE_BYTES: usize = 1024 * 1024;

/// Longest request line before a connection has authenticated, on a server with an access
/// token: a `hello` fits easily, and a client without the token cannot make the server
/// buffer a megabyte.
pub const PREAUTH_MAX_LINE_BYTES: usize = 16 * 1024;

/// Request lines longer than this are parsed on the executor (charged to their session, in
/// fair order) instead of on the connection's task: parsing a batch's megabyte of actions
/// takes milliseconds that would otherwise stall other connections.
pub const PARSE_INLINE_MAX_BYTES: usize = 64 * 1024;

/// The longest request line a batched session may be allowed (its `step` carries an action
/// per environment). A batch whose `step` line would need more is refused at `make`.
pub const MAX_BATCH_LINE_BYTES: usize = 64 * 1024 * 1024;

/// Longest string `id` in bytes: a rule of the envelope, so the protocol crate defines it.
pub use octopus_protocol::MAX_ID_BYTES;

/// Longest name in bytes: a scene name in `make` (built-in or the `name` of an
/// inline scene) and `hello`'s `client`. Names are logged and quoted in
/// error messages, so they are kept short.
pub const MAX_NAME_BYTES: usize = 256;

/// Most integrator steps per action a scene may ask for (built-ins use 25).
/// One `step` request costs this many force evaluations (times the stages
/// of the integrator), so without a cap a four-byte field could make one
/// request run for hours.
pub const MAX_STEPS_PER_ACTION: u32 = 100_000;

/// Deepest nesting of arrays and objects in a request. This is serde_json's
/// recursion limit (fixed, not configurable): a deeper line is `bad_json`,
/// refused before it can exhaust the parser's stack.
pub const MAX_JSON_DEPTH: usize = 128;

/// Default CPU time one request may use, in seconds, summed over the threads that work on it
/// (`--max-step-seconds`). A request estimated to need more is refused up front with
/// `over_budget`; one that turns out to need more is cut off with `deadline_exceeded`.
/// Generous for every built-in scene (a batch of 256 `arm-1000` arms steps in about a
/// second) while no single request can hold a worker for minutes.
pub const DEFAULT_MAX_STEP_SECONDS: f64 = 10.0;

/// The largest unit of work that cannot be divided, as estimated in reference time: one
/// integrator step of one environment. Work is interleaved between sessions at these
/// boundaries, so a scene whose single integrator step would take longer is refused with
/// `over_budget` at `make`. Steps are linear in the arm (ROS2's Jacobian is banded), so only
/// arms far past [`DEFAULT_MAX_COMPARTMENTS`] meet it: a ROS2 step of ~120,000 compartments.
pub const MAX_INDIVISIBLE_SECONDS: f64 = 0.25;

/// Default grace period at shutdown, in seconds (`--shutdown-grace`): requests in flight may
/// finish and replies be delivered for this long, then everything left is cancelled and the
/// connections closed.
pub const DEFAULT_SHUTDOWN_GRACE_S: u64 = 10;

/// Default time a reply may take to be written, in seconds (`--write-timeout`): a client that
/// stops reading is dropped after this long, whatever the idle timeout.
pub const DEFAULT_WRITE_TIMEOUT_S: u64 = 30;

/// Default time a connection has to authenticate, in seconds (`--auth-timeout`), on a server
/// with an access token: without an accepted `hello` by then it is closed.
pub const DEFAULT_AUTH_TIMEOUT_S: u64 = 10;

/// Default number of connections that may wait to authenticate at once
/// (`--max-unauthenticated`), on a server with an access token. They do not count against
/// `max_connections`; when they are all taken, the oldest is closed to make room, so a flood
/// of connections that never authenticate delays a real client by at most its own
/// round trip.
pub const DEFAULT_MAX_UNAUTHENTICATED: usize = 16;

/// Default TCP port of `octopus serve`.
pub const DEFAULT_PORT: u16 = 7350;

/// Default bind address of `octopus serve`: loopback only. Binding any other
/// address requires an [`AccessToken`].
pub const DEFAULT_BIND: &str = "127.0.0.1";

/// Default maximum number of concurrent sessions. Each holds a memory account (its buffers
/// and a small-environment allowance, kept for it in the budget even before it connects:
/// see [`crate::budget::MemoryBudget`]).
pub const DEFAULT_MAX_CONNECTIONS: usize = 64;

/// Default idle timeout in seconds: a session without a complete request for
/// this long gets `timeout` and is closed.
pub const DEFAULT_IDLE_TIMEOUT_S: u64 = 300;

/// Default maximum number of arm compartments in a scene accepted by `make`.
pub const DEFAULT_MAX_COMPARTMENTS: usize = 1000;

/// Default maximum number of food items in a scene accepted by `make`.
pub const DEFAULT_MAX_FOOD: usize = 100;

/// Default maximum number of targets in a scene accepted by `make`.
pub const DEFAULT_MAX_TARGETS: usize = 100;

/// Default maximum number of environments one batched `make` (`count`) may
/// create. Every environment of a batch is stepped by every `step`, so this
/// bounds the work and the reply size of one request (64 `food` arms reply
/// with about 150 KB); a batch's actions must also fit in
/// [`MAX_LINE_BYTES`], which at 36 actions each allows about 1,500 arms.
pub const DEFAULT_MAX_BATCH: usize = 256;

/// The number of simulation worker threads the server uses by default for
/// batched sessions: one per core the process may run on (1 if unknown).
pub fn default_sim_threads() -> usize {
    cores()
}

/// The number of cores the process may run on (1 if unknown), read once.
pub fn cores() -> usize {
    static CORES: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *CORES.get_or_init(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// How long the server tries to deliver an unsolicited error line (`busy`,
/// `timeout`, `shutting_down`) before giving up on a client that does not
/// read: these lines are a courtesy and must never hold up the server.
pub const UNSOLICITED_WRITE_TIMEOUT: Duration = Duration::from_secs(1);

/// How long a request may still run after its client sent end of file. TCP does not tell
/// a client that left from one that only shut down its sending side and still reads
/// (`printf '...' | nc -N`, `socket.shutdown(SHUT_WR)`), so the server finishes what such a
/// client sent if it takes no longer than this, and otherwise cancels it and frees the slot.
pub const HALF_CLOSE_GRACE: Duration = Duration::from_millis(500);

/// How long the reply to a request refused for its cost (`over_budget`: a `make` whose
/// estimate does not fit the memory or compute budget) is held back. A client that retries
/// such a request in a loop, or halves it until it fits, would otherwise make the server
/// estimate and refuse as fast as it can ask (measured: 86,000 refused `make`s of
/// `arm-1000` batches in 8 s from 8 clients, each scheduled on the simulation workers); held
/// back, each connection can be refused at most 50 times a second, and an honest client
/// loses 20 ms on a request that did not fit anyway.
pub const REFUSAL_DELAY: Duration = Duration::from_millis(20);

/// Environment variable that `octopus serve` reads the access token from when
/// `--token` is not given.
pub const TOKEN_ENV: &str = "OCTOPUS_TOKEN";

/// A shared secret that clients must send in `hello` before anything else.
///
/// Its `Debug` output hides the value, so the token never reaches a log.
#[derive(Clone, PartialEq, Eq)]
pub struct AccessToken(String);

impl AccessToken {
    /// Wraps a token; it must not be empty.
    pub fn new(token: impl Into<String>) -> Result<AccessToken, String> {
        let token = token.into();
        if token.is_empty() {
            return Err("the access token must not be empty".to_string());
        }
        Ok(AccessToken(token))
    }

    /// True when `candidate` is the token. The comparison takes the same time
    /// wherever the first differing byte is, so timing tells an attacker
    /// nothing about how much of a guess was right.
    pub fn matches(&self, candidate: &str) -> bool {
        self.0.as_bytes().ct_eq(candidate.as_bytes()).into()
    }
}

impl fmt::Debug for AccessToken {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("AccessToken(<hidden>)")
    }
}

/// Server configuration; [`Default`] gives the documented defaults.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Config {
    /// Scene `make` uses when the request names none, a name in [`scenes`](Self::scenes)
    /// (default: `"food"`).
    pub default_scene: String,
    /// The scenes `make` and the legacy port find by name: the built-ins, `arm-N` and the
    /// operator's scene files (`octopus serve --scene FILE`, `--scenes DIR`). Clients only
    /// ever name a scene; the files were read before the server started (default: the
    /// built-ins and `arm-N`).
    pub scenes: std::sync::Arc<octopus_sim::SceneCatalogue>,
    /// Maximum concurrent sessions (default: [`DEFAULT_MAX_CONNECTIONS`]).
    pub max_connections: usize,
    /// Idle timeout; `None` disables it (default: [`DEFAULT_IDLE_TIMEOUT_S`] s).
    pub idle_timeout: Option<Duration>,
    /// Maximum compartments per scene (default: [`DEFAULT_MAX_COMPARTMENTS`]).
    pub max_compartments: usize,
    /// Maximum food items per scene (default: [`DEFAULT_MAX_FOOD`]).
    pub max_food: usize,
    /// Maximum targets per scene (default: [`DEFAULT_MAX_TARGETS`]).
    pub max_targets: usize,
    /// Access token every session must present in `hello` before any other
    /// request (default: none, for loopback use).
    pub token: Option<AccessToken>,
    /// Maximum environments per batched `make` (default: [`DEFAULT_MAX_BATCH`]).
    pub max_batch: usize,
    /// Worker threads that step the environments of batched sessions, shared
    /// by all sessions (default: [`default_sim_threads`]). With 1, a batch is
    /// stepped on its session's own thread, one environment after another.
    pub sim_threads: usize,
    /// What those workers yield to (default: [`WorkerPriority::Low`](crate::thread_priority::WorkerPriority)).
    pub worker_priority: crate::thread_priority::WorkerPriority,
    /// How long after a reply a connection whose client answers fast polls for the next
    /// request before it sleeps; zero never polls (default:
    /// [`DEFAULT_REPLY_SPIN`](crate::reply_spin::DEFAULT_REPLY_SPIN), at most
    /// [`MAX_REPLY_SPIN`](crate::reply_spin::MAX_REPLY_SPIN); see [`crate::reply_spin`]).
    pub reply_spin: Duration,
    /// Directory where every episode of every session is recorded (default:
    /// none, nothing is recorded). Sessions may opt out with `make`'s
    /// `"record": false`.
    pub record_dir: Option<std::path::PathBuf>,
    /// Memory all sessions together may reserve, in bytes (default:
    /// [`crate::budget::default_max_memory`], half of the machine's).
    pub max_memory: u64,
    /// Memory one session may reserve, in bytes (default: a quarter of `max_memory`).
    pub max_session_memory: u64,
    /// CPU time one request may use (default: [`DEFAULT_MAX_STEP_SECONDS`]).
    pub max_step_time: Duration,
    /// How long shutdown waits for requests in flight (default:
    /// [`DEFAULT_SHUTDOWN_GRACE_S`] s).
    pub shutdown_grace: Duration,
    /// How long a reply may take to be written (default: [`DEFAULT_WRITE_TIMEOUT_S`] s).
    pub write_timeout: Duration,
    /// How long a connection has to authenticate when there is a token (default:
    /// [`DEFAULT_AUTH_TIMEOUT_S`] s).
    pub auth_timeout: Duration,
    /// Connections that may wait to authenticate at once (default:
    /// [`DEFAULT_MAX_UNAUTHENTICATED`]).
    pub max_unauthenticated: usize,
    /// The budget of bytes and files that recordings and the legacy reward
    /// logs share (default: [`DiskLimits::default`](crate::disk_quota::DiskLimits),
    /// 4 GiB and 50,000 files, a session an eighth of each). Clones of the
    /// configuration share one budget, so the whole server draws on it.
    pub disk_quota: crate::disk_quota::DiskQuota,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            default_scene: octopus_sim::DEFAULT_SCENE.to_string(),
            scenes: std::sync::Arc::default(),
            max_connections: DEFAULT_MAX_CONNECTIONS,
            idle_timeout: Some(Duration::from_secs(DEFAULT_IDLE_TIMEOUT_S)),
            max_compartments: DEFAULT_MAX_COMPARTMENTS,
            max_food: DEFAULT_MAX_FOOD,
            max_targets: DEFAULT_MAX_TARGETS,
            token: None,
            max_batch: DEFAULT_MAX_BATCH,
            sim_threads: default_sim_threads(),
            worker_priority: crate::thread_priority::WorkerPriority::default(),
            reply_spin: crate::reply_spin::DEFAULT_REPLY_SPIN,
            record_dir: None,
            max_memory: crate::budget::default_max_memory(),
            max_session_memory: crate::budget::default_max_session_memory(
                crate::budget::default_max_memory(),
            ),
            max_step_time: Duration::from_secs_f64(DEFAULT_MAX_STEP_SECONDS),
            shutdown_grace: Duration::from_secs(DEFAULT_SHUTDOWN_GRACE_S),
            write_timeout: Duration::from_secs(DEFAULT_WRITE_TIMEOUT_S),
            auth_timeout: Duration::from_secs(DEFAULT_AUTH_TIMEOUT_S),
            max_unauthenticated: DEFAULT_MAX_UNAUTHENTICATED,
            disk_quota: crate::disk_quota::DiskQuota::default(),
        }
    }
}

impl Config {
    /// Checks the configuration before the server starts, so that a typo in
    /// `--scene` fails at startup instead of on every `make`.
    pub fn validate(&self) -> Result<(), String> {
        if let Err(e) = self.scenes.get(&self.default_scene) {
            return Err(format!(
                "default scene {:?} is not available: {e}",
                self.default_scene
            ));
        }
        if let Some(dir) = &self.record_dir {
            if !dir.is_dir() {
                return Err(format!(
                    "record directory {} does not exist or is not a directory",
                    dir.display()
                ));
            }
        }
        self.disk_quota.limits().validate()?;
        if self.max_connections == 0 {
            return Err("max_connections must be at least 1".to_string());
        }
        if self.max_batch == 0 {
            return Err("max_batch must be at least 1".to_string());
        }
        if self.reply_spin > crate::reply_spin::MAX_REPLY_SPIN {
            return Err(format!(
                "reply_spin must be at most {} µs, got {} µs",
                crate::reply_spin::MAX_REPLY_SPIN.as_micros(),
                self.reply_spin.as_micros()
            ));
        }
        if self.sim_threads == 0 {
            return Err("sim_threads must be at least 1".to_string());
        }
        if self.max_session_memory > self.max_memory {
            return Err(format!(
                "max_session_memory ({}) is more than max_memory ({})",
                self.max_session_memory, self.max_memory
            ));
        }
        if self.max_step_time.is_zero() {
            return Err("max_step_time must be more than zero".to_string());
        }
        if self.max_unauthenticated == 0 {
            return Err("max_unauthenticated must be at least 1".to_string());
        }
        Ok(())
    }

    /// The idle timeout in whole seconds as reported by `hello` (`0` = none).
    pub fn idle_timeout_s(&self) -> u64 {
        self.idle_timeout.map_or(0, |d| d.as_secs())
    }
}

/// Refuses a name longer than [`MAX_NAME_BYTES`] with `too_large`; `what`
/// says which field it was.
pub fn check_name(what: &str, name: &str) -> Result<(), ProtoError> {
    if name.len() > MAX_NAME_BYTES {
        return Err(ProtoError::new(
            ErrorCode::TooLarge,
            format!(
                "{what} is {} bytes long, at most {MAX_NAME_BYTES} are allowed",
                name.len()
            ),
        ));
    }
    Ok(())
}
/// Largest `n` a legacy `STEP` may announce, as in 2006 (where a bigger one
/// left the client hanging; here it closes the connection).
pub const LEGACY_MAX_VALUES: usize = 10_000;

/// Longest line of the legacy text protocol in bytes. Its lines are a
/// command, a count, one number or an agent's label: 4 KiB is far above any
/// of them and bounds what a client can make the server buffer.
pub const LEGACY_MAX_LINE_BYTES: usize = 4096;

/// Built-in scene of every legacy connection unless `--legacy-scene` says
/// otherwise: the 2006 food task under the legacy model.
pub const DEFAULT_LEGACY_SCENE: &str = "legacy-food";

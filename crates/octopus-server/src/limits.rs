//! Limits and server configuration.
//!
//! Every limit is a documented constant so the protocol document, `hello`'s
//! `limits` object and the code cannot drift apart silently.

use std::fmt;
use std::time::Duration;

use subtle::ConstantTimeEq;

/// Longest request line in bytes, not counting the terminating `\n` (a `\r`
/// counts). A longer line is a broken frame: `too_large`, then the connection
/// closes. 1 MiB is far above any sane request (an inline scene of
/// `DEFAULT_MAX_COMPARTMENTS` compartments fits easily) while bounding the
/// memory a single client can make the server buffer.
pub const MAX_LINE_BYTES: usize = 1024 * 1024;

/// Default TCP port of `octopus serve`.
pub const DEFAULT_PORT: u16 = 7350;

/// Default bind address of `octopus serve`: loopback only. Binding any other
/// address requires an [`AccessToken`].
pub const DEFAULT_BIND: &str = "127.0.0.1";

/// Default maximum number of concurrent sessions. Each session owns a thread,
/// so this also bounds the number of simulation threads.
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

/// How long the server tries to deliver an unsolicited error line (`busy`,
/// `timeout`, `shutting_down`) before giving up on a client that does not
/// read: these lines are a courtesy and must never hold up the server.
pub const UNSOLICITED_WRITE_TIMEOUT: Duration = Duration::from_secs(1);

/// Longest pause between accept retries after accept errors (doubling from
/// one second, as in mini-redis); after that the listener gives up.
pub const MAX_ACCEPT_BACKOFF: Duration = Duration::from_secs(64);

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
    /// Built-in scene `make` uses when the request names none (default: `"food"`).
    pub default_scene: String,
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
    /// Directory where every episode of every session is recorded (default:
    /// none, nothing is recorded). Sessions may opt out with `make`'s
    /// `"record": false`.
    pub record_dir: Option<std::path::PathBuf>,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            default_scene: octopus_sim::DEFAULT_SCENE.to_string(),
            max_connections: DEFAULT_MAX_CONNECTIONS,
            idle_timeout: Some(Duration::from_secs(DEFAULT_IDLE_TIMEOUT_S)),
            max_compartments: DEFAULT_MAX_COMPARTMENTS,
            max_food: DEFAULT_MAX_FOOD,
            max_targets: DEFAULT_MAX_TARGETS,
            token: None,
            record_dir: None,
        }
    }
}

impl Config {
    /// Checks the configuration before the server starts, so that a typo in
    /// `--scene` fails at startup instead of on every `make`.
    pub fn validate(&self) -> Result<(), String> {
        if let Err(e) = octopus_sim::Scene::builtin(&self.default_scene) {
            return Err(format!(
                "default scene {:?} is not available: {e}; built-in scenes: {}",
                self.default_scene,
                octopus_sim::BUILTIN_SCENES.join(", ")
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
        if self.max_connections == 0 {
            return Err("max_connections must be at least 1".to_string());
        }
        Ok(())
    }

    /// The idle timeout in whole seconds as reported by `hello` (`0` = none).
    pub fn idle_timeout_s(&self) -> u64 {
        self.idle_timeout.map_or(0, |d| d.as_secs())
    }
}

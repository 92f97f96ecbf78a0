//! Command-line arguments of `octopus` (clap derive).

use clap::{Args, Parser, Subcommand};
use octopus_server::limits::{
    DEFAULT_BIND, DEFAULT_IDLE_TIMEOUT_S, DEFAULT_MAX_COMPARTMENTS, DEFAULT_MAX_CONNECTIONS,
    DEFAULT_MAX_FOOD, DEFAULT_MAX_TARGETS, DEFAULT_PORT,
};
use octopus_server::Config;
use std::time::Duration;

/// The octopus arm: a networked 2-D arm simulation for reinforcement learning.
#[derive(Debug, Parser)]
#[command(name = "octopus", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Serve the simulation over TCP (line-delimited JSON, protocol v1).
    Serve(ServeArgs),
    /// List the built-in scene names, one per line.
    Scenes,
}

/// Flags of `octopus serve`.
#[derive(Debug, Args)]
pub struct ServeArgs {
    /// Address to bind.
    #[arg(long, default_value = DEFAULT_BIND)]
    pub bind: String,

    /// TCP port; 0 picks a free port. The bound address is always the first
    /// line of stdout: `listening on ADDR`.
    #[arg(long, default_value_t = DEFAULT_PORT)]
    pub port: u16,

    /// Built-in scene used by `make` when the request names none.
    #[arg(long, default_value = octopus_sim::DEFAULT_SCENE)]
    pub scene: String,

    /// Log filter for stderr, e.g. `info` or `octopus_server=debug`.
    /// Overrides RUST_LOG; without either, `info`.
    #[arg(long)]
    pub log_level: Option<String>,

    /// Maximum concurrent sessions; more connections get `busy` and are closed.
    #[arg(long, default_value_t = DEFAULT_MAX_CONNECTIONS, value_parser = at_least_one)]
    pub max_connections: usize,

    /// Seconds without a complete request before a session gets `timeout`
    /// and is closed; 0 disables the timeout.
    #[arg(long, default_value_t = DEFAULT_IDLE_TIMEOUT_S)]
    pub idle_timeout: u64,

    /// Maximum arm compartments per scene.
    #[arg(long, default_value_t = DEFAULT_MAX_COMPARTMENTS)]
    pub max_compartments: usize,

    /// Maximum food items per scene.
    #[arg(long, default_value_t = DEFAULT_MAX_FOOD)]
    pub max_food: usize,

    /// Maximum targets per scene.
    #[arg(long, default_value_t = DEFAULT_MAX_TARGETS)]
    pub max_targets: usize,
}

impl ServeArgs {
    /// The server configuration these flags describe.
    pub fn config(&self) -> Config {
        Config {
            default_scene: self.scene.clone(),
            max_connections: self.max_connections,
            idle_timeout: (self.idle_timeout > 0).then(|| Duration::from_secs(self.idle_timeout)),
            max_compartments: self.max_compartments,
            max_food: self.max_food,
            max_targets: self.max_targets,
        }
    }
}

/// Parses a count that must be at least 1.
fn at_least_one(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(0) => Err("must be at least 1".to_string()),
        Ok(n) => Ok(n),
        Err(e) => Err(e.to_string()),
    }
}

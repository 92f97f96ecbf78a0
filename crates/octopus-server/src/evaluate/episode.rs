//! One episode in play: its counters, its think-time clock and the result
//! and log record it ends with.

use super::log::{EpisodeRecord, ThinkStats};
use super::score::aborted_score;
use octopus_protocol::{EpisodeResult, EpisodeStart};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// Why an episode was aborted (the log's `abort_reason`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Abort {
    /// No step within the think-time limit.
    ThinkTime,
    /// The connection ended mid-episode.
    Disconnect,
    /// The connection ended before the episode was shown to the agent.
    NotPlayed,
}

impl Abort {
    fn as_str(self) -> &'static str {
        match self {
            Abort::ThinkTime => "think_time",
            Abort::Disconnect => "disconnect",
            Abort::NotPlayed => "not_played",
        }
    }
}

/// Running min/mean/max of think times.
#[derive(Debug, Default, Clone, Copy)]
struct Think {
    n: u64,
    sum: f64,
    min: f64,
    max: f64,
}

impl Think {
    fn add(&mut self, ms: f64) {
        if self.n == 0 {
            self.min = ms;
            self.max = ms;
        } else {
            self.min = self.min.min(ms);
            self.max = self.max.max(ms);
        }
        self.n += 1;
        self.sum += ms;
    }

    fn stats(&self) -> Option<ThinkStats> {
        (self.n > 0).then(|| ThinkStats {
            min: self.min,
            mean: self.sum / self.n as f64,
            max: self.max,
        })
    }
}

/// The episode the agent is playing (or is about to be shown).
#[derive(Debug)]
pub(crate) struct Live {
    pub scene_index: usize,
    pub scene: String,
    pub episode: u32,
    pub seed_hash: String,
    pub time_limit: u64,
    /// The scene's lowest step reward, for the score of an abort.
    pub floor: f64,
    pub return_: f64,
    pub steps: u64,
    think: Think,
    /// The first observation and spec, until a reply has carried them.
    pub start: Option<EpisodeStart>,
    /// When the reply carrying `start` was written.
    pub delivered: Option<Instant>,
    /// When the agent last received an observation of this episode: the
    /// think-time clock runs from here to the next executed step.
    pub clock: Option<Instant>,
}

impl Live {
    /// Episode `episode` of scene `scene_index` (labelled `scene`), not yet
    /// shown to the agent; `start` is set once it is prepared.
    pub fn new(
        scene_index: usize,
        scene: String,
        episode: u32,
        seed_hash: String,
        time_limit: u64,
        floor: f64,
    ) -> Live {
        Live {
            scene_index,
            scene,
            episode,
            seed_hash,
            time_limit,
            floor,
            return_: 0.0,
            steps: 0,
            think: Think::default(),
            start: None,
            delivered: None,
            clock: None,
        }
    }

    /// When the agent's time for the next step runs out.
    pub fn deadline(&self, limit: Duration) -> Option<Instant> {
        self.clock.map(|c| c + limit)
    }

    /// Counts one executed step that arrived `think` after the observation.
    pub fn record_step(&mut self, think: Duration, reward: f64) {
        self.think.add(think.as_secs_f64() * 1e3);
        self.steps += 1;
        // A valid scene never gives a non-finite reward; should one come,
        // it must not turn every later score into NaN.
        if reward.is_finite() {
            self.return_ += reward;
        }
    }

    /// The result of an episode that ended normally.
    pub fn finished(&self, terminated: bool, truncated: bool) -> EpisodeResult {
        EpisodeResult {
            scene_index: self.scene_index,
            scene: self.scene.clone(),
            episode: self.episode,
            return_: self.return_,
            score: self.return_,
            steps: self.steps,
            terminated,
            truncated,
            aborted: false,
            abort_reason: None,
        }
    }

    /// The result of an aborted episode.
    pub fn aborted(&self, why: Abort) -> EpisodeResult {
        EpisodeResult {
            score: aborted_score(self.return_, self.steps, self.time_limit, self.floor),
            aborted: true,
            abort_reason: Some(why.as_str().to_string()),
            ..self.finished(false, false)
        }
    }

    /// The log line of this episode with its `result`.
    pub fn record(
        &self,
        result: EpisodeResult,
        suite: &str,
        agent: &str,
        run: &str,
        scene_name: &str,
    ) -> EpisodeRecord {
        EpisodeRecord {
            suite: suite.to_string(),
            agent: agent.to_string(),
            run: run.to_string(),
            scene_name: scene_name.to_string(),
            seed_hash: self.seed_hash.clone(),
            result,
            think_ms: self.think.stats(),
            wall_ms: self
                .delivered
                .map_or(0.0, |d| d.elapsed().as_secs_f64() * 1e3),
            finished_at: unix_now(),
        }
    }
}

/// Seconds since the Unix epoch (0 if the clock is before it).
pub(crate) fn unix_now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn think_stats_track_min_mean_max() {
        let mut t = Think::default();
        assert!(t.stats().is_none());
        for ms in [3.0, 1.0, 2.0] {
            t.add(ms);
        }
        let s = t.stats().unwrap();
        assert_eq!((s.min, s.mean, s.max), (1.0, 2.0, 3.0));
    }
}

//! After a competition: recompute every episode's seed from the revealed
//! secret and check a results log against it.
//!
//! The log carries only `seed_hash` for each episode, so an organiser who
//! publishes the secret lets anyone confirm that every agent met exactly the
//! episodes the suite file implies (and nobody swapped one in afterwards).

use super::log::LogLine;
use super::seeds::{episode_seed, seed_hash};
use super::suite::Suite;
use std::collections::HashMap;
use std::fmt;

/// One episode of a suite with its seed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SeedRow {
    /// Scene label.
    pub scene: String,
    /// Episode index within the scene.
    pub episode: u32,
    /// The seed the server resets that episode with.
    pub seed: u64,
    /// Its public hash, as in the log.
    pub seed_hash: String,
}

/// Every episode's seed, in playing order.
pub fn seed_table(suite: &Suite) -> Vec<SeedRow> {
    let mut rows = Vec::new();
    for scene in &suite.scenes {
        for episode in 0..scene.episodes {
            let seed = episode_seed(&suite.secret, &suite.name, &scene.label, episode);
            rows.push(SeedRow {
                scene: scene.label.clone(),
                episode,
                seed,
                seed_hash: seed_hash(seed),
            });
        }
    }
    rows
}

/// A log line that does not match the suite.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogMismatch {
    /// 0-based index among the log's readable lines.
    pub line: usize,
    /// What is wrong.
    pub reason: String,
}

impl fmt::Display for LogMismatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "record {}: {}", self.line + 1, self.reason)
    }
}

/// The outcome of [`check_log`].
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LogCheck {
    /// Episode records whose seed hash matched.
    pub matched: usize,
    /// Records of other suites, skipped.
    pub other_suites: usize,
    /// Every episode record that does not fit the suite.
    pub mismatches: Vec<LogMismatch>,
}

/// Checks every episode record of `lines` that belongs to `suite`: its
/// scene and episode exist in the suite and its `seed_hash` is the hash of
/// the seed recomputed from the secret.
pub fn check_log(suite: &Suite, lines: &[LogLine]) -> LogCheck {
    let expected: HashMap<(&str, u32), String> = seed_table(suite)
        .into_iter()
        .map(|r| ((scene_key(suite, &r.scene), r.episode), r.seed_hash))
        .collect();
    let mut check = LogCheck::default();
    for (i, line) in lines.iter().enumerate() {
        let LogLine::Episode(record) = line else {
            continue;
        };
        if record.suite != suite.name {
            check.other_suites += 1;
            continue;
        }
        let key = (record.result.scene.as_str(), record.result.episode);
        match expected.get(&key) {
            None => check.mismatches.push(LogMismatch {
                line: i,
                reason: format!(
                    "scene {:?} episode {} is not in suite {:?}",
                    key.0, key.1, suite.name
                ),
            }),
            Some(hash) if *hash != record.seed_hash => check.mismatches.push(LogMismatch {
                line: i,
                reason: format!(
                    "scene {:?} episode {}: seed_hash {} is not the hash of the seed the \
                     secret gives ({hash})",
                    key.0, key.1, record.seed_hash
                ),
            }),
            Some(_) => check.matched += 1,
        }
    }
    check
}

/// The suite's own `&str` for a label, so the map borrows from the suite.
fn scene_key<'a>(suite: &'a Suite, label: &str) -> &'a str {
    suite
        .scenes
        .iter()
        .find(|s| s.label == label)
        .map_or("", |s| s.label.as_str())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluate::log::EpisodeRecord;
    use crate::evaluate::suite::{Secret, SuiteFile};
    use octopus_protocol::EpisodeResult;

    fn suite(secret: &str) -> Suite {
        let file: SuiteFile = toml::from_str(
            "name = \"t\"\nepisodes = 2\nthink_time_ms = 100\n\
             [[scenes]]\nscene = \"food\"\n[[scenes]]\nscene = \"target\"\nepisodes = 1\n",
        )
        .expect("suite toml");
        Suite::from_file(file, Secret::new(secret).expect("secret")).expect("suite")
    }

    fn record(scene: &str, episode: u32, seed_hash: String) -> LogLine {
        LogLine::Episode(EpisodeRecord {
            suite: "t".into(),
            agent: "a".into(),
            run: "r".into(),
            scene_name: scene.into(),
            seed_hash,
            result: EpisodeResult {
                scene_index: 0,
                scene: scene.into(),
                episode,
                return_: 0.0,
                score: 0.0,
                steps: 1,
                terminated: true,
                truncated: false,
                aborted: false,
                abort_reason: None,
            },
            think_ms: None,
            wall_ms: 1.0,
            finished_at: 0.0,
        })
    }

    #[test]
    fn the_table_lists_every_episode_with_distinct_seeds() {
        let rows = seed_table(&suite("s3cret"));
        let keys: Vec<(&str, u32)> = rows.iter().map(|r| (r.scene.as_str(), r.episode)).collect();
        assert_eq!(keys, [("food", 0), ("food", 1), ("target", 0)]);
        assert_ne!(rows[0].seed, rows[1].seed);
        assert_eq!(rows[2].seed_hash, seed_hash(rows[2].seed));
        // Another secret, other seeds: the secret is what makes them unpredictable.
        assert_ne!(seed_table(&suite("other"))[0].seed, rows[0].seed);
    }

    #[test]
    fn a_log_of_the_suite_checks_and_a_swapped_episode_does_not() {
        let s = suite("s3cret");
        let rows = seed_table(&s);
        let good = vec![
            record("food", 0, rows[0].seed_hash.clone()),
            record("target", 0, rows[2].seed_hash.clone()),
        ];
        let check = check_log(&s, &good);
        assert_eq!(check.matched, 2);
        assert!(check.mismatches.is_empty(), "{:?}", check.mismatches);

        // Episode 1's hash logged as episode 0, an episode the suite lacks, and
        // the right log checked against the wrong secret: all caught.
        let bad = vec![
            record("food", 0, rows[1].seed_hash.clone()),
            record("food", 7, rows[0].seed_hash.clone()),
        ];
        let check = check_log(&s, &bad);
        assert_eq!(check.matched, 0);
        assert_eq!(check.mismatches.len(), 2);
        assert!(
            check.mismatches[0].reason.contains("seed_hash"),
            "{:?}",
            check.mismatches
        );
        assert!(
            check.mismatches[1].reason.contains("not in suite"),
            "{:?}",
            check.mismatches
        );
        assert_eq!(check_log(&suite("wrong"), &good).mismatches.len(), 2);
    }
}

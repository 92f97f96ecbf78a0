//! Scores: per episode, per scene and per run, and the printed table.
//!
//! An episode's score is its return. An aborted episode (think time,
//! disconnect, never played) scores its return plus the scene's lowest
//! step reward for every action it did not play, i.e. as if the agent had
//! achieved nothing for the rest of it; so quitting a bad episode never pays.
//! A scene's score is the mean over its episodes and the total is the sum of
//! the scene means, so every scene weighs the same whatever its episode count.

use super::log::{LogLine, SummaryRecord};
use octopus_protocol::{AgentScore, EpisodeResult, SceneScore};
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// The score of an aborted episode that took `steps` of `time_limit` actions
/// and received `return_`; `floor` is the scene's lowest step reward (its
/// `reward_range[0]`; a non-finite floor counts as 0).
pub fn aborted_score(return_: f64, steps: u64, time_limit: u64, floor: f64) -> f64 {
    let floor = if floor.is_finite() {
        floor.min(0.0)
    } else {
        0.0
    };
    return_ + time_limit.saturating_sub(steps) as f64 * floor
}

/// Scores episode results, grouped by scene label in `order` (labels not in
/// `order` follow, in order of first appearance).
pub fn score(results: &[EpisodeResult], order: &[String]) -> AgentScore {
    let mut labels: Vec<String> = order.to_vec();
    for r in results {
        if !labels.contains(&r.scene) {
            labels.push(r.scene.clone());
        }
    }
    let scenes: Vec<SceneScore> = labels
        .into_iter()
        .filter_map(|label| {
            let of: Vec<&EpisodeResult> = results.iter().filter(|r| r.scene == label).collect();
            if of.is_empty() {
                return None;
            }
            let n = of.len() as f64;
            let mean = of.iter().map(|r| r.score).sum::<f64>() / n;
            let var = of.iter().map(|r| (r.score - mean).powi(2)).sum::<f64>() / n;
            Some(SceneScore {
                scene: label,
                episodes: of.len() as u64,
                aborted: of.iter().filter(|r| r.aborted).count() as u64,
                mean,
                std: var.sqrt(),
                mean_return: of.iter().map(|r| r.return_).sum::<f64>() / n,
            })
        })
        .collect();
    let total = scenes.iter().map(|s| s.mean).sum();
    AgentScore { scenes, total }
}

/// The score table of one run, as printed on the server's stdout and by
/// `octopus evaluate-summary`.
pub fn table(suite: &str, agent: &str, run: &str, status: &str, score: &AgentScore) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "suite {suite}  agent {agent}  run {run}  ({status})");
    let _ = writeln!(
        out,
        "{:<20} {:>8} {:>8} {:>12} {:>10} {:>12}",
        "scene", "episodes", "aborted", "mean score", "std", "mean return"
    );
    for s in &score.scenes {
        let _ = writeln!(
            out,
            "{:<20} {:>8} {:>8} {:>12.4} {:>10.4} {:>12.4}",
            s.scene, s.episodes, s.aborted, s.mean, s.std, s.mean_return
        );
    }
    let episodes: u64 = score.scenes.iter().map(|s| s.episodes).sum();
    let aborted: u64 = score.scenes.iter().map(|s| s.aborted).sum();
    let _ = writeln!(
        out,
        "{:<20} {:>8} {:>8} {:>12.4}",
        "total", episodes, aborted, score.total
    );
    out
}

/// Tables for every run in a log, in order of first appearance. A run with
/// a summary line is `complete` or `incomplete` as the line says; a run
/// without one (the server was killed) is scored from its episode lines and
/// marked `unfinished`.
pub fn summarize(lines: &[LogLine]) -> String {
    // (suite, agent, run) -> (episodes, summary)
    let mut runs: BTreeMap<(String, String, String), (usize, Vec<EpisodeResult>)> = BTreeMap::new();
    let mut summaries: BTreeMap<(String, String, String), &SummaryRecord> = BTreeMap::new();
    for (i, line) in lines.iter().enumerate() {
        match line {
            LogLine::Episode(e) => {
                runs.entry((e.suite.clone(), e.agent.clone(), e.run.clone()))
                    .or_insert((i, Vec::new()))
                    .1
                    .push(e.result.clone());
            }
            LogLine::Summary(s) => {
                let key = (s.suite.clone(), s.agent.clone(), s.run.clone());
                runs.entry(key.clone()).or_insert((i, Vec::new()));
                summaries.insert(key, s);
            }
        }
    }
    let mut ordered: Vec<_> = runs.into_iter().collect();
    ordered.sort_by_key(|(_, (first, _))| *first);
    let mut out = String::new();
    for ((suite, agent, run), (_, results)) in ordered {
        let key = (suite.clone(), agent.clone(), run.clone());
        let status = match summaries.get(&key) {
            Some(s) if s.complete => "complete",
            Some(_) => "incomplete",
            None => "unfinished: no summary line",
        };
        let order: Vec<String> = summaries
            .get(&key)
            .map(|s| s.score.scenes.iter().map(|c| c.scene.clone()).collect())
            .unwrap_or_default();
        let score = score(&results, &order);
        out.push_str(&table(&suite, &agent, &run, status, &score));
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn result(scene: &str, score: f64, aborted: bool) -> EpisodeResult {
        EpisodeResult {
            scene_index: 0,
            scene: scene.into(),
            episode: 0,
            return_: score + 1.0,
            score,
            steps: 1,
            terminated: !aborted,
            truncated: false,
            aborted,
            abort_reason: aborted.then(|| "disconnect".into()),
        }
    }

    #[test]
    fn scenes_are_scored_by_mean_and_std() {
        let rs = [
            result("b", 1.0, false),
            result("a", 2.0, false),
            result("a", 4.0, true),
        ];
        let s = score(&rs, &["a".into(), "b".into(), "c".into()]);
        assert_eq!(s.scenes.len(), 2, "scene c has no episodes");
        assert_eq!(s.scenes[0].scene, "a");
        assert_eq!(s.scenes[0].episodes, 2);
        assert_eq!(s.scenes[0].aborted, 1);
        assert_eq!(s.scenes[0].mean, 3.0);
        assert_eq!(s.scenes[0].std, 1.0);
        assert_eq!(s.scenes[0].mean_return, 4.0);
        assert_eq!(s.scenes[1].mean, 1.0);
        assert_eq!(s.total, 4.0);
        let t = table("s", "ag", "r", "complete", &s);
        assert!(t.contains("total"), "{t}");
        assert!(t.lines().nth(2).unwrap().starts_with("a "), "{t}");
    }

    #[test]
    fn aborting_never_beats_playing_on() {
        // 10 of 100 actions played, at the floor of -0.01 each.
        let s = aborted_score(-0.1, 10, 100, -0.01);
        assert!((s - -1.0).abs() < 1e-12, "{s}");
        assert_eq!(aborted_score(2.0, 100, 100, -0.01), 2.0);
        assert_eq!(aborted_score(2.0, 0, 100, f64::NEG_INFINITY), 2.0);
        // A positive floor is no bonus for quitting.
        assert_eq!(aborted_score(0.0, 0, 100, 0.5), 0.0);
    }
}

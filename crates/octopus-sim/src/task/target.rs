//! The target task: an objective tree of targets, sequences and choices.
//!
//! Rules (LEGACY-MODEL.md §10): a target is hit when it lies inside any compartment; a miss
//! clears its accomplished flag. A sequence checks only its current child and moves on when that
//! child is accomplished; each intermediate target pays its value. A choice checks its children
//! in file order until one is hit; that child becomes the choice for good. The episode ends when
//! the root is accomplished.

use serde::{Deserialize, Serialize};

use super::{
    invalid_state, outside_bounds, Achieved, Bounds, Draw, EndReason, ResetOptions, SavedLengths,
    StepInfo, StepView, Task, TaskState,
};
use crate::checks::{finite, finite2};
use crate::error::{EnvError, SceneError};
use crate::randomization::Randomization;

/// Target task: touch immaterial target points in the order an objective tree prescribes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetTask {
    /// Actions per episode before truncation.
    pub time_limit: u64,
    /// Reward of a step in which no target is hit.
    pub step_reward: f64,
    /// The objective tree.
    pub objective: Objective,
    /// Appends this episode's target positions (after randomisation) to the observation,
    /// `x, y` per target in depth-first file order, so that an agent can see randomised
    /// targets (default: false, the 2006 observation).
    #[serde(default, skip_serializing_if = "is_false")]
    pub observe_targets: bool,
}

fn is_false(b: &bool) -> bool {
    !*b
}

/// An objective: a target, or a sequence or choice of objectives (nesting allowed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Objective {
    /// A target point, hit when it lies inside any compartment.
    Target(Target),
    /// Children in order; each pays its value when hit; done when the last is done.
    Sequence(Vec<Objective>),
    /// The first child hit becomes the choice; done when it is done.
    Choice(Vec<Objective>),
}

impl Objective {
    /// Number of targets in the tree.
    pub fn target_count(&self) -> usize {
        match self {
            Objective::Target(_) => 1,
            Objective::Sequence(c) | Objective::Choice(c) => {
                c.iter().map(Objective::target_count).sum()
            }
        }
    }

    /// Every target of the tree, depth first in file order (the order of target indices).
    pub fn targets(&self) -> Vec<&Target> {
        let mut out = Vec::new();
        fn walk<'a>(o: &'a Objective, out: &mut Vec<&'a Target>) {
            match o {
                Objective::Target(t) => out.push(t),
                Objective::Sequence(c) | Objective::Choice(c) => {
                    c.iter().for_each(|ch| walk(ch, out))
                }
            }
        }
        walk(self, &mut out);
        out
    }
}

/// A target point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Target {
    /// Position.
    pub position: [f64; 2],
    /// Reward paid when hit.
    pub reward: f64,
}

impl Task for TargetTask {
    type Tracker = TargetTracker;
    const COMPLETE: EndReason = EndReason::ObjectiveAccomplished;

    fn summary(&self) -> String {
        format!("target task ({} targets)", self.objective.target_count())
    }

    fn validate(&self) -> Result<(), SceneError> {
        objective("task.objective", &self.objective)
    }

    fn validate_bounds(&self, r: &Randomization, b: &Bounds) -> Result<(), SceneError> {
        let mut targets = Vec::new();
        target_positions("task.objective", &self.objective, &mut targets);
        for (at, p) in targets {
            b.holds_box(&format!("{at}.position"), p, r.target_offset)?;
        }
        Ok(())
    }

    fn target_count(&self) -> usize {
        self.objective.target_count()
    }

    /// A step hits at most one target (the check stops at the first).
    fn achievement_range(&self) -> [f64; 2] {
        let r: Vec<f64> = self.objective.targets().iter().map(|t| t.reward).collect();
        [
            r.iter().copied().fold(f64::INFINITY, f64::min),
            r.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        ]
    }

    fn make_endless(&mut self) {
        self.objective = Objective::Target(Target {
            position: [1e6, 1e6],
            reward: 0.0,
        });
    }

    fn observation_names(&self) -> Vec<String> {
        if !self.observe_targets {
            return Vec::new();
        }
        (0..self.objective.target_count())
            .flat_map(|k| ["x", "y"].map(|c| format!("target[{k}].{c}")))
            .collect()
    }

    fn observe(&self, t: &TargetTracker, out: &mut [f64]) {
        if self.observe_targets {
            for (o, p) in out.chunks_exact_mut(2).zip(&t.positions) {
                o.copy_from_slice(p);
            }
        }
    }

    fn tracker(&self) -> TargetTracker {
        TargetTracker::new(self)
    }

    fn reset(&self, t: &mut TargetTracker, d: &mut Draw<'_>) {
        let offset = d.randomize.target_offset;
        let drawn: Vec<[f64; 2]> = t.nominal.iter().map(|p| d.offset(offset, *p)).collect();
        match &d.options.target_positions {
            Some(given) => t.reset(given),
            None => t.reset(&drawn),
        }
    }

    fn check_reset(
        &self,
        t: &TargetTracker,
        options: &ResetOptions,
        bound: f64,
    ) -> Result<(), EnvError> {
        let outside = |v: f64| !v.is_finite() || v.abs() > bound;
        let Some(k) = t
            .positions
            .iter()
            .position(|p| outside(p[0]) || outside(p[1]))
        else {
            return Ok(());
        };
        let field = if options.target_positions.is_some() {
            "target_positions"
        } else {
            "(scene)"
        };
        let p = t.positions[k];
        Err(outside_bounds(
            field,
            format!("position {k} = [{:?}, {:?}]", p[0], p[1]),
            bound,
        ))
    }

    fn check(&self, t: &mut TargetTracker, s: &mut StepView<'_>, info: &mut StepInfo) -> Achieved {
        let arm = s.arm();
        let hit = t.check(&|p| arm.contains(p));
        let reward = hit.map(|i| {
            info.targets_hit.push(i);
            t.rewards[i]
        });
        Achieved {
            reward,
            complete: t.done(),
        }
    }

    fn save(&self, t: &TargetTracker) -> TaskState {
        TaskState {
            progress: t.progress.clone(),
            accomplished: t.accomplished.clone(),
            targets: t.positions.clone(),
            ..TaskState::default()
        }
    }

    fn saved_lengths(&self, t: &TargetTracker) -> SavedLengths {
        SavedLengths {
            progress: t.node_count(),
            accomplished: t.node_count(),
            targets: t.positions.len(),
            ..SavedLengths::default()
        }
    }

    fn check_saved(&self, g: &TargetTracker, s: &TaskState, bound: f64) -> Result<(), EnvError> {
        if s.targets.iter().flatten().any(|x| !x.is_finite()) {
            return Err(invalid_state(
                "task.targets",
                "positions must be finite".into(),
            ));
        }
        // Held to the observation bounds like the state: targets may be part of the
        // observation.
        if let Some(k) = s
            .targets
            .iter()
            .position(|p| p.iter().any(|x| x.abs() > bound))
        {
            return Err(invalid_state(
                "task.targets",
                format!(
                    "position {k} = {:?} exceeds the divergence bound {bound:?}",
                    s.targets[k]
                ),
            ));
        }
        if let Some(i) = (0..g.node_count()).find(|&i| s.progress[i] > g.max_progress(i)) {
            return Err(invalid_state(
                "task.progress",
                format!("value {i} = {} is out of range", s.progress[i]),
            ));
        }
        Ok(())
    }

    fn restore(&self, t: &mut TargetTracker, s: &TaskState, _bodies_active: &mut [bool]) {
        t.progress.copy_from_slice(&s.progress);
        t.accomplished.copy_from_slice(&s.accomplished);
        t.positions.copy_from_slice(&s.targets);
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Kind {
    Target(usize),
    Sequence,
    Choice,
}

#[derive(Debug, Clone, PartialEq)]
struct Node {
    kind: Kind,
    children: Vec<usize>,
}

/// Tracks progress through the objective tree.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetTracker {
    nodes: Vec<Node>,
    /// Reward of each target (depth-first file order).
    pub rewards: Vec<f64>,
    /// Nominal target positions from the scene.
    pub nominal: Vec<[f64; 2]>,
    /// This episode's target positions.
    pub positions: Vec<[f64; 2]>,
    /// Per node: sequence position, or chosen child + 1 for a choice.
    pub progress: Vec<u32>,
    /// Per node: accomplished flag.
    pub accomplished: Vec<bool>,
}

impl TargetTracker {
    /// A tracker at the start of an episode.
    pub fn new(task: &TargetTask) -> Self {
        let mut t = TargetTracker {
            nodes: Vec::new(),
            rewards: Vec::new(),
            nominal: Vec::new(),
            positions: Vec::new(),
            progress: Vec::new(),
            accomplished: Vec::new(),
        };
        t.add(&task.objective);
        t.positions = t.nominal.clone();
        t.progress = vec![0; t.nodes.len()];
        t.accomplished = vec![false; t.nodes.len()];
        t
    }

    fn add(&mut self, o: &Objective) -> usize {
        let id = self.nodes.len();
        let (kind, children) = match o {
            Objective::Target(t) => {
                self.rewards.push(t.reward);
                self.nominal.push(t.position);
                (Kind::Target(self.rewards.len() - 1), &[][..])
            }
            Objective::Sequence(c) => (Kind::Sequence, &c[..]),
            Objective::Choice(c) => (Kind::Choice, &c[..]),
        };
        self.nodes.push(Node {
            kind,
            children: Vec::new(),
        });
        let ids = children.iter().map(|c| self.add(c)).collect();
        self.nodes[id].children = ids;
        id
    }

    /// Number of objective nodes.
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Largest valid progress value of node `n` (its number of children).
    pub fn max_progress(&self, n: usize) -> u32 {
        self.nodes[n].children.len() as u32
    }

    /// Starts a new episode with the given target positions.
    pub fn reset(&mut self, positions: &[[f64; 2]]) {
        self.positions.copy_from_slice(positions);
        self.progress.fill(0);
        self.accomplished.fill(false);
    }

    /// True when the root objective is accomplished.
    pub fn done(&self) -> bool {
        self.accomplished[0]
    }

    /// Checks the tree once; `inside(p)` tells whether a point lies inside the arm. Returns the
    /// index of the target hit in this check, if any.
    pub fn check(&mut self, inside: &impl Fn([f64; 2]) -> bool) -> Option<usize> {
        let mut hit = None;
        self.check_node(0, inside, &mut hit);
        hit
    }

    fn check_node(
        &mut self,
        n: usize,
        inside: &impl Fn([f64; 2]) -> bool,
        hit: &mut Option<usize>,
    ) -> bool {
        match self.nodes[n].kind {
            Kind::Target(t) => {
                let ok = inside(self.positions[t]);
                self.accomplished[n] = ok;
                if ok {
                    *hit = Some(t);
                }
                ok
            }
            Kind::Sequence => {
                let len = self.nodes[n].children.len() as u32;
                if self.progress[n] >= len {
                    return false;
                }
                let child = self.nodes[n].children[self.progress[n] as usize];
                let ok = self.check_node(child, inside, hit);
                if ok && self.accomplished[child] {
                    self.progress[n] += 1;
                    if self.progress[n] == len {
                        self.accomplished[n] = true;
                    }
                }
                ok
            }
            Kind::Choice => {
                if self.progress[n] == 0 {
                    for i in 0..self.nodes[n].children.len() {
                        let child = self.nodes[n].children[i];
                        if self.check_node(child, inside, hit) {
                            self.progress[n] = i as u32 + 1;
                            self.accomplished[n] = self.accomplished[child];
                            return true;
                        }
                    }
                    false
                } else {
                    let child = self.nodes[n].children[self.progress[n] as usize - 1];
                    let ok = self.check_node(child, inside, hit);
                    self.accomplished[n] = self.accomplished[child];
                    ok
                }
            }
        }
    }
}

/// Every target of an objective tree with its path.
fn target_positions(at: &str, o: &Objective, out: &mut Vec<(String, [f64; 2])>) {
    match o {
        Objective::Target(t) => out.push((format!("{at}.target"), t.position)),
        Objective::Sequence(children) | Objective::Choice(children) => {
            let kind = if matches!(o, Objective::Sequence(_)) {
                "sequence"
            } else {
                "choice"
            };
            for (i, ch) in children.iter().enumerate() {
                target_positions(&format!("{at}.{kind}[{i}]"), ch, out);
            }
        }
    }
}

fn objective(at: &str, o: &Objective) -> Result<(), SceneError> {
    match o {
        Objective::Target(t) => {
            finite2(&format!("{at}.target.position"), t.position)?;
            finite(&format!("{at}.target.reward"), t.reward)
        }
        Objective::Sequence(children) | Objective::Choice(children) => {
            let kind = if matches!(o, Objective::Sequence(_)) {
                "sequence"
            } else {
                "choice"
            };
            if children.is_empty() {
                return Err(SceneError::invalid(
                    format!("{at}.{kind}"),
                    "[]",
                    "needs at least one objective (a target task needs targets)",
                ));
            }
            for (i, ch) in children.iter().enumerate() {
                objective(&format!("{at}.{kind}[{i}]"), ch)?;
            }
            Ok(())
        }
    }
}

/// Non-zero winding test of point `p` against the closed quadrilateral `q` (a ray towards +x;
/// an edge counts when `min(y0, y1) <= p.y < max(y0, y1)` and `p` lies strictly left of it).
pub fn quad_contains(q: [[f64; 2]; 4], p: [f64; 2]) -> bool {
    let mut winding = 0i32;
    for i in 0..4 {
        let [x0, y0] = q[i];
        let [x1, y1] = q[(i + 1) % 4];
        if y0 == y1 {
            continue;
        }
        let (lo, hi) = if y0 < y1 { (y0, y1) } else { (y1, y0) };
        if p[1] < lo || p[1] >= hi {
            continue;
        }
        let x_at = x0 + (p[1] - y0) * (x1 - x0) / (y1 - y0);
        if p[0] < x_at {
            winding += if y1 > y0 { 1 } else { -1 };
        }
    }
    winding != 0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn target(x: f64, reward: f64) -> Objective {
        Objective::Target(Target {
            position: [x, 0.0],
            reward,
        })
    }

    fn tracker(o: Objective) -> TargetTracker {
        TargetTracker::new(&TargetTask {
            time_limit: 100,
            step_reward: -0.01,
            objective: o,
            observe_targets: false,
        })
    }

    #[test]
    fn winding_test_of_the_unit_square() {
        let q = [[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]];
        assert!(quad_contains(q, [0.5, 0.5]));
        assert!(quad_contains(q, [0.0, 0.0]), "lower-left corner is inside");
        assert!(!quad_contains(q, [1.0, 0.5]), "right edge is outside");
        assert!(!quad_contains(q, [0.5, 1.0]), "top edge is outside");
        assert!(!quad_contains(q, [1.5, 0.5]));
    }

    #[test]
    fn sequence_pays_each_target_in_order() {
        let mut t = tracker(Objective::Sequence(vec![
            target(1.0, 2.0),
            target(2.0, 4.0),
        ]));
        let at = |x: f64| move |p: [f64; 2]| p[0] == x;
        assert_eq!(t.check(&at(2.0)), None, "only the current child is checked");
        assert_eq!(t.check(&at(1.0)), Some(0));
        assert!(!t.done());
        assert_eq!(t.check(&at(1.0)), None, "the sequence moved on");
        assert_eq!(t.check(&at(2.0)), Some(1));
        assert!(t.done());
    }

    #[test]
    fn choice_sticks_to_the_first_child_hit() {
        let mut t = tracker(Objective::Choice(vec![
            Objective::Sequence(vec![target(1.0, 2.0), target(2.0, 1.0)]),
            target(3.0, 3.0),
        ]));
        let at = |x: f64| move |p: [f64; 2]| p[0] == x;
        assert_eq!(
            t.check(&at(1.0)),
            Some(0),
            "the sequence's first target selects it"
        );
        assert!(!t.done());
        assert_eq!(t.check(&at(3.0)), None, "the other branch is closed now");
        assert_eq!(t.check(&at(2.0)), Some(1));
        assert!(t.done());
    }

    #[test]
    fn a_single_target_accomplishes_the_root() {
        let mut t = tracker(target(9.0, 10.0));
        assert_eq!(t.check(&|_| false), None);
        assert_eq!(t.check(&|_| true), Some(0));
        assert!(t.done());
        t.reset(&[[9.0, -1.0]]);
        assert!(!t.done());
    }
}

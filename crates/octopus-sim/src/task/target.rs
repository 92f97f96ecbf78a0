//! The target task: an objective tree of targets, sequences and choices.
//!
//! Rules (LEGACY-MODEL.md §10): a target is hit when it lies inside any compartment; a miss
//! clears its accomplished flag. A sequence checks only its current child and moves on when that
//! child is accomplished; each intermediate target pays its value. A choice checks its children
//! in file order until one is hit; that child becomes the choice for good. The episode ends when
//! the root is accomplished.

use crate::scene::{Objective, TargetTask};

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
    use crate::scene::Target;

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

//! The food task: food lying inside the mouth at the end of an action is eaten.

use serde::{Deserialize, Serialize};

use super::{Achieved, Bounds, Draw, EndReason, SavedLengths, StepInfo, StepView, Task, TaskState};
use crate::checks::{finite, finite2, positive};
use crate::error::SceneError;
use crate::randomization::Randomization;

/// Food task: each piece pays its reward when it lies inside the mouth at the end of an action.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FoodTask {
    /// Actions per episode before truncation.
    pub time_limit: u64,
    /// Reward of a step in which nothing is eaten.
    pub step_reward: f64,
    /// The mouth: an immaterial elliptic region.
    pub mouth: Mouth,
    /// Food pieces, in observation order.
    pub food: Vec<Food>,
}

/// An axis-aligned open ellipse.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mouth {
    /// Centre.
    pub center: [f64; 2],
    /// Semi-axes along x and y, positive.
    pub radii: [f64; 2],
}

impl Mouth {
    /// True when `p` lies strictly inside the ellipse.
    pub fn contains(&self, p: [f64; 2]) -> bool {
        let dx = (p[0] - self.center[0]) / self.radii[0];
        let dy = (p[1] - self.center[1]) / self.radii[1];
        dx * dx + dy * dy < 1.0
    }
}

/// A piece of food: a point mass under every environment force.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Food {
    /// Mass, positive.
    pub mass: f64,
    /// Initial position.
    pub position: [f64; 2],
    /// Initial velocity (default: at rest).
    #[serde(default)]
    pub velocity: [f64; 2],
    /// Reward paid when eaten.
    pub reward: f64,
}

impl Task for FoodTask {
    type Tracker = FoodTracker;
    const COMPLETE: EndReason = EndReason::AllFoodEaten;

    fn summary(&self) -> String {
        format!("food task ({} pieces)", self.food.len())
    }

    fn validate(&self) -> Result<(), SceneError> {
        if self.food.is_empty() {
            return Err(SceneError::invalid(
                "task.food",
                "[]",
                "a food task needs at least one piece of food",
            ));
        }
        finite2("task.mouth.center", self.mouth.center)?;
        finite2("task.mouth.radii", self.mouth.radii)?;
        for (i, r) in self.mouth.radii.iter().enumerate() {
            positive(&format!("task.mouth.radii[{i}]"), *r)?;
        }
        for (k, food) in self.food.iter().enumerate() {
            let at = format!("task.food[{k}]");
            finite(&format!("{at}.mass"), food.mass)?;
            positive(&format!("{at}.mass"), food.mass)?;
            finite2(&format!("{at}.position"), food.position)?;
            finite2(&format!("{at}.velocity"), food.velocity)?;
            finite(&format!("{at}.reward"), food.reward)?;
        }
        Ok(())
    }

    fn validate_bounds(&self, r: &Randomization, b: &Bounds) -> Result<(), SceneError> {
        for (k, food) in self.food.iter().enumerate() {
            let at = format!("task.food[{k}]");
            b.holds_box(&format!("{at}.position"), food.position, r.food_offset)?;
            for i in 0..2 {
                b.holds(|| format!("{at}.velocity[{i}]"), food.velocity[i])?;
            }
        }
        Ok(())
    }

    fn bodies(&self) -> &[Food] {
        &self.food
    }

    /// Pieces eaten together pay the sum of their rewards.
    fn achievement_range(&self) -> [f64; 2] {
        let rewards = || self.food.iter().map(|x| x.reward);
        let neg: f64 = rewards().map(|r| r.min(0.0)).sum();
        let pos: f64 = rewards().map(|r| r.max(0.0)).sum();
        let min_one = rewards().fold(f64::INFINITY, f64::min);
        let max_one = rewards().fold(f64::NEG_INFINITY, f64::max);
        [neg.min(min_one), pos.max(max_one)]
    }

    fn region(&self) -> Option<Mouth> {
        Some(self.mouth)
    }

    fn make_endless(&mut self) {
        self.mouth.center = [1e6, 1e6];
    }

    fn tracker(&self) -> FoodTracker {
        FoodTracker::new(self)
    }

    fn reset(&self, t: &mut FoodTracker, d: &mut Draw<'_>) {
        let offset = d.randomize.food_offset;
        for (k, food) in self.food.iter().enumerate() {
            let drawn = d.offset(offset, food.position);
            let p = d.options.food_positions.as_ref().map_or(drawn, |ps| ps[k]);
            d.place_body(k, p);
        }
        t.reset();
    }

    fn check(&self, t: &mut FoodTracker, s: &mut StepView<'_>, info: &mut StepInfo) -> Achieved {
        let reward = t.check(|k| s.body_position(k), &mut info.eaten);
        for &k in &info.eaten {
            s.remove_body(k);
        }
        Achieved {
            reward,
            complete: t.all_eaten(),
        }
    }

    fn save(&self, t: &FoodTracker) -> TaskState {
        TaskState {
            eaten: t.eaten.clone(),
            ..TaskState::default()
        }
    }

    fn saved_lengths(&self, t: &FoodTracker) -> SavedLengths {
        SavedLengths {
            eaten: t.eaten.len(),
            ..SavedLengths::default()
        }
    }

    fn restore(&self, t: &mut FoodTracker, s: &TaskState, bodies_active: &mut [bool]) {
        t.eaten.copy_from_slice(&s.eaten);
        for (k, &e) in t.eaten.iter().enumerate() {
            bodies_active[k] = !e;
        }
    }
}

/// Tracks which food has been eaten.
#[derive(Debug, Clone, PartialEq)]
pub struct FoodTracker {
    /// The mouth region.
    pub mouth: Mouth,
    /// Reward of each piece.
    pub rewards: Vec<f64>,
    /// Whether each piece has been eaten.
    pub eaten: Vec<bool>,
}

impl FoodTracker {
    /// A tracker with nothing eaten.
    pub fn new(task: &FoodTask) -> Self {
        FoodTracker {
            mouth: task.mouth,
            rewards: task.food.iter().map(|f| f.reward).collect(),
            eaten: vec![false; task.food.len()],
        }
    }

    /// Starts a new episode.
    pub fn reset(&mut self) {
        self.eaten.fill(false);
    }

    /// Eats every uneaten piece inside the mouth. Returns the summed reward of the pieces
    /// eaten now (if any) and pushes their indices to `eaten_now`.
    pub fn check(
        &mut self,
        position: impl Fn(usize) -> [f64; 2],
        eaten_now: &mut Vec<usize>,
    ) -> Option<f64> {
        let mut reward = None;
        for k in 0..self.eaten.len() {
            if !self.eaten[k] && self.mouth.contains(position(k)) {
                self.eaten[k] = true;
                eaten_now.push(k);
                *reward.get_or_insert(0.0) += self.rewards[k];
            }
        }
        reward
    }

    /// True when every piece has been eaten.
    pub fn all_eaten(&self) -> bool {
        self.eaten.iter().all(|&e| e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn task() -> FoodTask {
        let food = |x: f64, reward: f64| Food {
            mass: 1.0,
            position: [x, 0.0],
            velocity: [0.0, 0.0],
            reward,
        };
        FoodTask {
            time_limit: 10,
            step_reward: -0.01,
            mouth: Mouth {
                center: [6.0, 4.5],
                radii: [1.0, 1.0],
            },
            food: vec![food(0.0, 5.0), food(0.0, 7.0)],
        }
    }

    #[test]
    fn food_in_the_open_disc_is_eaten_once_and_rewards_add_up() {
        let mut t = FoodTracker::new(&task());
        let mut now = Vec::new();
        assert_eq!(
            t.check(|_| [6.0, 5.5], &mut now),
            None,
            "boundary is outside"
        );
        assert_eq!(t.check(|_| [6.5, 4.0], &mut now), Some(12.0));
        assert_eq!(now, vec![0, 1]);
        assert!(t.all_eaten());
        now.clear();
        assert_eq!(
            t.check(|_| [6.5, 4.0], &mut now),
            None,
            "eaten food stays eaten"
        );
        t.reset();
        assert!(!t.all_eaten());
    }
}

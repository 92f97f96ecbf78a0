//! The food task: food lying inside the mouth at the end of an action is eaten.

use crate::scene::{FoodTask, Mouth};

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
    use crate::scene::Food;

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

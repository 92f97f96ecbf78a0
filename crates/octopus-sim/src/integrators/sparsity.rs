//! The structure of a system's Jacobian `∂f/∂y`, as a system declares it to the implicit
//! integrators ([`OdeSystem::jacobian_sparsity`](super::OdeSystem::jacobian_sparsity)).

/// Which entries of the state the derivative of each entry may depend on, and an order of the
/// entries that keeps coupled ones close together.
///
/// With it, [`Ros2`](super::Ros2) builds its Jacobian from a few evaluations (entries that
/// share no derivative are perturbed together) and factors a band instead of a dense matrix,
/// so its memory and work grow linearly with the state rather than with its square and cube.
///
/// What to declare:
/// - every coupling that can be stiff or strong, wherever the state is;
/// - rows of coordinates whose rate is a velocity ([`OdeSystem::velocity_of`]) may be left
///   out: that dependence is known;
/// - weak or rare couplings (contacts between parts far apart in the order) may be left out
///   too. A Rosenbrock-W method keeps its order with any matrix in place of the Jacobian, so
///   such a coupling is then integrated explicitly, which costs stability only if it is stiff.
///   Its finite difference is not lost but lands on an entry of the same evaluation (see
///   [`Ros2`](super::Ros2)).
///
/// [`OdeSystem::velocity_of`]: super::OdeSystem::velocity_of
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Sparsity {
    order: Vec<u32>,
    /// `(row, col)`: the derivative of entry `row` may depend on entry `col`.
    couplings: Vec<(u32, u32)>,
}

impl Sparsity {
    /// No couplings yet, with `order` (a permutation of `0..dim`) as the order of the entries
    /// in which coupled entries lie close together.
    ///
    /// # Panics
    /// If `order` has more than `u32::MAX` entries.
    pub fn new(order: impl IntoIterator<Item = usize>) -> Self {
        Sparsity {
            order: order.into_iter().map(index).collect(),
            couplings: Vec::new(),
        }
    }

    /// Declares that the derivative of entry `row` may depend on entry `col`.
    pub fn couple(&mut self, row: usize, col: usize) {
        self.couplings.push((index(row), index(col)));
    }

    /// Declares that the derivative of every entry of `rows` may depend on every entry of
    /// `cols`.
    pub fn couple_all(&mut self, rows: &[usize], cols: &[usize]) {
        for &r in rows {
            for &c in cols {
                self.couple(r, c);
            }
        }
    }

    /// The order of the entries (a permutation of `0..dim`).
    pub fn order(&self) -> impl ExactSizeIterator<Item = usize> + '_ {
        self.order.iter().map(|&i| i as usize)
    }

    /// Every declared `(row, col)` coupling, in the order declared (with any repetitions).
    pub fn couplings(&self) -> impl ExactSizeIterator<Item = (usize, usize)> + '_ {
        self.couplings
            .iter()
            .map(|&(r, c)| (r as usize, c as usize))
    }

    /// True when `order` is a permutation of `0..dim` and every coupling is inside `0..dim`.
    pub fn is_valid(&self, dim: usize) -> bool {
        if self.order.len() != dim {
            return false;
        }
        let mut seen = vec![false; dim];
        for &i in &self.order {
            match seen.get_mut(i as usize) {
                Some(s) if !*s => *s = true,
                _ => return false,
            }
        }
        self.couplings
            .iter()
            .all(|&(r, c)| (r as usize) < dim && (c as usize) < dim)
    }
}

fn index(i: usize) -> u32 {
    u32::try_from(i).expect("a state of more than u32::MAX entries")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validity_needs_a_permutation_and_couplings_in_range() {
        let mut s = Sparsity::new([1, 0, 2]);
        s.couple_all(&[0, 1], &[2]);
        assert!(s.is_valid(3));
        assert_eq!(s.couplings().collect::<Vec<_>>(), [(0, 2), (1, 2)]);
        assert!(!s.is_valid(4), "order too short");
        assert!(!Sparsity::new([0, 0, 2]).is_valid(3), "a repeated entry");
        s.couple(3, 0);
        assert!(!s.is_valid(3), "a coupling out of range");
    }
}

//! What the banded ROS2 works out once from a system's declared structure: which entries are
//! solved for, in what band order, the band's width, and which columns of the Jacobian can be
//! estimated by one evaluation together.

use crate::integrators::{OdeSystem, Sparsity};

/// No coordinate in [`Plan::coordinate`].
pub(super) const NONE: u32 = u32::MAX;

/// The structure the banded ROS2 solves with, shared (it never changes) by every clone.
///
/// The state splits into *coordinates* `x` (entries whose rate is a velocity, `x' = v`) and
/// the rest, the *solved* entries `v`; only the solved entries' rows of the Jacobian are
/// estimated and factored, in the declared order restricted to them (positions `0..len`).
#[derive(Debug)]
pub(super) struct Plan {
    /// Number of solved entries.
    pub len: usize,
    /// Sub- and superdiagonals of the reduced matrix.
    pub lower: usize,
    pub upper: usize,
    /// The state index of the solved entry at each band position.
    pub entry: Vec<u32>,
    /// The coordinate whose velocity is the entry at each band position, or [`NONE`].
    pub coordinate: Vec<u32>,
    /// Rows (band positions) of each column: column `c`'s are
    /// `rows[row_start[c]..row_start[c + 1]]`, the rows that depend on its entry or on its
    /// coordinate.
    pub row_start: Vec<u32>,
    pub rows: Vec<u32>,
    /// Columns perturbed by one evaluation: group `g`'s are
    /// `columns[group_start[g]..group_start[g + 1]]`; no row depends on two of them.
    pub group_start: Vec<u32>,
    pub columns: Vec<u32>,
}

impl Plan {
    /// The plan for `sys` from its declared `sparsity`.
    ///
    /// # Panics
    /// If `sparsity` does not describe a state of `sys.dim()` entries.
    pub fn new<S: OdeSystem + ?Sized>(sys: &S, sparsity: &Sparsity) -> Plan {
        let n = sys.dim();
        assert!(
            sparsity.is_valid(n),
            "a sparsity that is not of this system"
        );
        let velocity = coordinates(sys);
        let solved = |i: usize| velocity[i] == NONE;
        let entry: Vec<u32> = sparsity
            .order()
            .filter(|&i| solved(i))
            .map(|i| i as u32)
            .collect();
        let len = entry.len();
        let mut position = vec![NONE; n];
        for (p, &i) in entry.iter().enumerate() {
            position[i as usize] = p as u32;
        }
        let mut coordinate = vec![NONE; len];
        for (x, &v) in velocity.iter().enumerate() {
            if v != NONE {
                coordinate[position[v as usize] as usize] = x as u32;
            }
        }
        // The reduced pattern: a solved row depends on column c when it depends on c's entry
        // or on c's coordinate. Rows of coordinates are known (`x' = v`).
        let mut pattern: Vec<(u32, u32)> = sparsity
            .couplings()
            .filter(|&(r, _)| solved(r))
            .map(|(r, c)| {
                let c = if solved(c) { c } else { velocity[c] as usize };
                (position[c], position[r])
            })
            .collect();
        pattern.sort_unstable();
        pattern.dedup();
        let (mut lower, mut upper) = (0, 0);
        for &(c, r) in &pattern {
            lower = lower.max(r.saturating_sub(c) as usize);
            upper = upper.max(c.saturating_sub(r) as usize);
        }
        let row_start = starts(pattern.iter().map(|&(c, _)| c), len);
        let rows: Vec<u32> = pattern.iter().map(|&(_, r)| r).collect();
        let (group_start, mut columns) = groups(&row_start, &rows, &pattern, len);
        // The plan's size is what the cost model counts (`BandShape::shared_bytes`).
        columns.shrink_to_fit();
        let mut entry = entry;
        entry.shrink_to_fit();
        Plan {
            len,
            lower,
            upper,
            entry,
            coordinate,
            row_start,
            rows,
            group_start,
            columns,
        }
    }

    /// Number of column groups (evaluations per Jacobian, for each of the two parts).
    pub fn groups(&self) -> usize {
        self.group_start.len() - 1
    }

    /// The rows of column `c`.
    #[inline]
    pub fn rows(&self, c: usize) -> &[u32] {
        &self.rows[self.row_start[c] as usize..self.row_start[c + 1] as usize]
    }

    /// The columns of group `g`.
    #[inline]
    pub fn group(&self, g: usize) -> &[u32] {
        &self.columns[self.group_start[g] as usize..self.group_start[g + 1] as usize]
    }

    /// Heap bytes of the plan.
    #[cfg(test)]
    pub fn bytes(&self) -> u64 {
        4 * (self.entry.len()
            + self.coordinate.len()
            + self.row_start.len()
            + self.rows.len()
            + self.group_start.len()
            + self.columns.len()) as u64
    }
}

/// For each entry, the velocity entry whose value is its rate, or [`NONE`]. A coordinate is
/// reduced only when its velocity is solved for and is the velocity of no other coordinate;
/// otherwise every entry is solved for (and the plan is a plain banded Jacobian).
fn coordinates<S: OdeSystem + ?Sized>(sys: &S) -> Vec<u32> {
    let n = sys.dim();
    let velocity: Vec<u32> = (0..n)
        .map(|i| match sys.velocity_of(i) {
            Some(j) if j < n && j != i => j as u32,
            _ => NONE,
        })
        .collect();
    let mut taken = vec![false; n];
    for &v in &velocity {
        if v != NONE {
            let v = v as usize;
            if velocity[v] != NONE || taken[v] {
                return vec![NONE; n];
            }
            taken[v] = true;
        }
    }
    velocity
}

/// Start offsets of the runs of equal keys in a sorted list of keys `0..len`.
fn starts(sorted: impl Iterator<Item = u32>, len: usize) -> Vec<u32> {
    let mut start = vec![0u32; len + 1];
    for k in sorted {
        start[k as usize + 1] += 1;
    }
    for i in 0..len {
        start[i + 1] += start[i];
    }
    start
}

/// Greedy colouring of the columns in band order (Curtis, Powell and Reid): each column joins
/// the first group with no column that shares a row with it. For a band of half-width `b` it
/// needs at most `2b + 1` groups, and for a chain of blocks, three blocks' worth.
fn groups(
    row_start: &[u32],
    rows: &[u32],
    pattern: &[(u32, u32)],
    len: usize,
) -> (Vec<u32>, Vec<u32>) {
    // The columns of each row, to find a column's neighbours.
    let mut by_row: Vec<(u32, u32)> = pattern.iter().map(|&(c, r)| (r, c)).collect();
    by_row.sort_unstable();
    let col_start = starts(by_row.iter().map(|&(r, _)| r), len);
    let mut group = vec![NONE; len];
    // `seen[g] == c` when group g is taken by a neighbour of column c.
    let mut seen: Vec<u32> = Vec::new();
    let mut count = 0;
    for c in 0..len {
        for &r in &rows[row_start[c] as usize..row_start[c + 1] as usize] {
            let r = r as usize;
            for &(_, other) in &by_row[col_start[r] as usize..col_start[r + 1] as usize] {
                let g = group[other as usize];
                if g != NONE {
                    seen[g as usize] = c as u32;
                }
            }
        }
        let g = (0..count)
            .find(|&g| seen[g] != c as u32)
            .unwrap_or_else(|| {
                seen.push(NONE);
                count += 1;
                count - 1
            });
        group[c] = g as u32;
    }
    let mut members: Vec<(u32, u32)> = group
        .iter()
        .enumerate()
        .map(|(c, &g)| (g, c as u32))
        .collect();
    members.sort_unstable();
    let start = starts(members.iter().map(|&(g, _)| g), count);
    (start, members.into_iter().map(|(_, c)| c).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A chain of `n` masses, `[x_0, v_0, x_1, v_1, …]`, each pulled by its neighbours.
    struct Chain(usize);
    impl OdeSystem for Chain {
        fn dim(&self) -> usize {
            2 * self.0
        }
        fn derivative(&mut self, _: &[f64], _: &mut [f64]) {}
        fn velocity_of(&self, i: usize) -> Option<usize> {
            i.is_multiple_of(2).then_some(i + 1)
        }
    }

    fn chain_sparsity(n: usize) -> Sparsity {
        let mut s = Sparsity::new(0..2 * n);
        for k in 0..n {
            for m in k.saturating_sub(1)..=(k + 1).min(n - 1) {
                s.couple_all(&[2 * k + 1], &[2 * m, 2 * m + 1]);
            }
        }
        s
    }

    #[test]
    fn a_chain_reduces_to_its_velocities_as_a_tridiagonal_band_in_three_groups() {
        let plan = Plan::new(&Chain(10), &chain_sparsity(10));
        assert_eq!(plan.len, 10);
        assert_eq!((plan.lower, plan.upper), (1, 1));
        assert_eq!(plan.entry, (0..10).map(|k| 2 * k + 1).collect::<Vec<_>>());
        assert_eq!(plan.coordinate, (0..10).map(|k| 2 * k).collect::<Vec<_>>());
        assert_eq!(plan.groups(), 3);
        assert_eq!(plan.group(1), [1, 4, 7]);
        assert_eq!(plan.rows(0), [0, 1]);
        assert_eq!(plan.rows(5), [4, 5, 6]);
    }

    #[test]
    fn without_velocities_every_entry_is_solved_for() {
        struct First(Chain);
        impl OdeSystem for First {
            fn dim(&self) -> usize {
                self.0.dim()
            }
            fn derivative(&mut self, _: &[f64], _: &mut [f64]) {}
        }
        let plan = Plan::new(&First(Chain(4)), &chain_sparsity(4));
        assert_eq!(plan.len, 8);
        assert!(plan.coordinate.iter().all(|&x| x == NONE));
        // Only what is declared: the velocity rows of masses 0, 1 and 2 depend on x_1.
        assert_eq!(plan.rows(2), [1, 3, 5]);
        assert_eq!((plan.lower, plan.upper), (3, 2));
        // Masses k and k + 2 share a row (that of k + 1): three masses' columns conflict.
        assert_eq!(plan.groups(), 6);
    }

    #[test]
    fn the_groups_share_no_row() {
        let plan = Plan::new(&Chain(23), &chain_sparsity(23));
        for g in 0..plan.groups() {
            let mut hit = vec![false; plan.len];
            for &c in plan.group(g) {
                for &r in plan.rows(c as usize) {
                    assert!(!hit[r as usize], "group {g} row {r}");
                    hit[r as usize] = true;
                }
            }
        }
        let total: usize = (0..plan.groups()).map(|g| plan.group(g).len()).sum();
        assert_eq!(total, plan.len);
    }
}

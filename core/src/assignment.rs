//! One-to-one minimum-cost assignment (paper A eq. 10–11, the bipartite matching step).
//!
//! The Hungarian method in its shortest-augmenting-path form with dual potentials (Kuhn–Munkres
//! as refined by Jonker and Volgenant): for an `n × m` cost matrix with `n ≤ m` it assigns every
//! row to a distinct column minimising the total cost, in `O(n² m)` time; a matrix with more rows
//! than columns is solved transposed, so every column is assigned instead. The result agrees with
//! `scipy.optimize.linear_sum_assignment` (checked against fixtures made by
//! `tools/fixtures_assignment.py`).
//!
//! Costs must be finite: a forbidden pair is expressed by the caller as a large finite cost and
//! the pair dropped after solving if it was used. Everything lives in an [`AssignmentWorkspace`];
//! no allocation, and every loop is bounded by the matrix size.

use crate::config::MAX_ASSIGNMENT;
use crate::flag::Flag;
use core::fmt;

const N1: usize = MAX_ASSIGNMENT + 1;
/// Marks an unassigned row or column in the workspace's result arrays.
const NONE: u32 = u32::MAX;

/// Why an assignment problem was rejected.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum AssignmentError {
    /// A side is larger than [`MAX_ASSIGNMENT`].
    CapacityExceeded,
    /// A cost is NaN or infinite.
    NonFinite,
    /// The potentials overflowed (costs too large in magnitude to be compared reliably).
    Numerical,
}

impl fmt::Display for AssignmentError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::CapacityExceeded => "assignment problem larger than its capacity",
            Self::NonFinite => "non-finite assignment cost",
            Self::Numerical => "assignment costs too large to solve reliably",
        })
    }
}

impl core::error::Error for AssignmentError {}

/// Cost matrix and scratch of the assignment solver; sides up to [`MAX_ASSIGNMENT`].
///
/// Usage: [`AssignmentWorkspace::reset`] to the problem size, fill costs with
/// [`AssignmentWorkspace::set`] or [`AssignmentWorkspace::cost_row_mut`], then
/// [`AssignmentWorkspace::solve`] and read [`AssignmentWorkspace::col_of_row`]. The all-zero
/// value is a valid, empty workspace.
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct AssignmentWorkspace {
    // Ordered by alignment, so the layout has no padding on any target.
    cost: [[f64; MAX_ASSIGNMENT]; MAX_ASSIGNMENT],
    u: [f64; N1],
    v: [f64; N1],
    minv: [f64; N1],
    rows: u32,
    cols: u32,
    p: [u32; N1],
    way: [u32; N1],
    col_of_row: [u32; MAX_ASSIGNMENT],
    row_of_col: [u32; MAX_ASSIGNMENT],
    used: [Flag; N1],
    solved: Flag,
    _pad: [u8; 6],
}

impl Default for AssignmentWorkspace {
    fn default() -> Self {
        Self::new()
    }
}

impl AssignmentWorkspace {
    /// An empty workspace (usable in a `static`).
    pub const fn new() -> Self {
        Self {
            cost: [[0.0; MAX_ASSIGNMENT]; MAX_ASSIGNMENT],
            rows: 0,
            cols: 0,
            u: [0.0; N1],
            v: [0.0; N1],
            minv: [0.0; N1],
            p: [0; N1],
            way: [0; N1],
            used: [Flag::NO; N1],
            col_of_row: [0; MAX_ASSIGNMENT],
            row_of_col: [0; MAX_ASSIGNMENT],
            solved: Flag::NO,
            _pad: [0; 6],
        }
    }

    /// Starts a `rows × cols` problem with every cost 0.
    pub fn reset(&mut self, rows: usize, cols: usize) -> Result<(), AssignmentError> {
        self.solved = Flag::NO;
        if rows > MAX_ASSIGNMENT || cols > MAX_ASSIGNMENT {
            self.rows = 0;
            self.cols = 0;
            return Err(AssignmentError::CapacityExceeded);
        }
        self.rows = rows as u32;
        self.cols = cols as u32;
        for r in self.cost.iter_mut().take(rows) {
            r[..cols].fill(0.0);
        }
        Ok(())
    }

    /// Number of rows of the current problem.
    pub fn rows(&self) -> usize {
        self.rows as usize
    }

    /// Number of columns of the current problem.
    pub fn cols(&self) -> usize {
        self.cols as usize
    }

    /// Sets the cost of assigning row `r` to column `c`; ignored outside the problem.
    pub fn set(&mut self, r: usize, c: usize, cost: f64) {
        if r < self.rows() && c < self.cols() {
            self.cost[r][c] = cost;
            self.solved = Flag::NO;
        }
    }

    /// The cost of row `r`, column `c` (0 outside the problem).
    pub fn cost(&self, r: usize, c: usize) -> f64 {
        if r < self.rows() && c < self.cols() {
            self.cost[r][c]
        } else {
            0.0
        }
    }

    /// The costs of row `r` (`cols` values; empty outside the problem).
    pub fn cost_row_mut(&mut self, r: usize) -> &mut [f64] {
        self.solved = Flag::NO;
        let c = self.cols();
        if r >= self.rows() {
            return &mut [];
        }
        &mut self.cost[r][..c]
    }

    /// The column assigned to row `r` by the last successful [`AssignmentWorkspace::solve`].
    pub fn col_of_row(&self, r: usize) -> Option<usize> {
        if !self.solved.get() || r >= self.rows() || self.col_of_row[r] == NONE {
            return None;
        }
        Some(self.col_of_row[r] as usize)
    }

    /// The row assigned to column `c` by the last successful [`AssignmentWorkspace::solve`].
    pub fn row_of_col(&self, c: usize) -> Option<usize> {
        if !self.solved.get() || c >= self.cols() || self.row_of_col[c] == NONE {
            return None;
        }
        Some(self.row_of_col[c] as usize)
    }

    /// Solves the current problem and returns the minimum total cost. `min(rows, cols)` pairs are
    /// assigned. Work: at most `min·(max + 1)` augmenting-path steps of `max` operations each.
    pub fn solve(&mut self) -> Result<f64, AssignmentError> {
        self.solved = Flag::NO;
        let (rows, cols) = (self.rows(), self.cols());
        for r in 0..rows {
            if !self.cost[r][..cols].iter().all(|c| c.is_finite()) {
                return Err(AssignmentError::NonFinite);
            }
        }
        self.col_of_row[..rows].fill(NONE);
        self.row_of_col[..cols].fill(NONE);
        if rows == 0 || cols == 0 {
            self.solved = Flag::YES;
            return Ok(0.0);
        }
        let transposed = rows > cols;
        let (n, m) = if transposed {
            (cols, rows)
        } else {
            (rows, cols)
        };
        self.u[..=n].fill(0.0);
        self.v[..=m].fill(0.0);
        self.p[..=m].fill(0);
        self.way[..=m].fill(0);
        for i in 1..=n {
            self.p[0] = i as u32;
            let mut j0 = 0usize;
            self.minv[..=m].fill(f64::INFINITY);
            self.used[..=m].fill(Flag::NO);
            // Each step marks one more column as used, so at most m + 1 steps find a free column.
            let mut found = false;
            for _ in 0..=m {
                self.used[j0] = Flag::YES;
                let i0 = self.p[j0] as usize;
                let mut delta = f64::INFINITY;
                let mut j1 = 0usize;
                for j in 1..=m {
                    if self.used[j].get() {
                        continue;
                    }
                    let a = if transposed {
                        self.cost[j - 1][i0 - 1]
                    } else {
                        self.cost[i0 - 1][j - 1]
                    };
                    let cur = a - self.u[i0] - self.v[j];
                    if cur < self.minv[j] {
                        self.minv[j] = cur;
                        self.way[j] = j0 as u32;
                    }
                    if self.minv[j] < delta {
                        delta = self.minv[j];
                        j1 = j;
                    }
                }
                if j1 == 0 || !delta.is_finite() {
                    return Err(AssignmentError::Numerical);
                }
                for j in 0..=m {
                    if self.used[j].get() {
                        let pj = self.p[j] as usize;
                        self.u[pj] += delta;
                        self.v[j] -= delta;
                    } else {
                        self.minv[j] -= delta;
                    }
                }
                j0 = j1;
                if self.p[j0] == 0 {
                    found = true;
                    break;
                }
            }
            if !found {
                return Err(AssignmentError::Numerical);
            }
            // Augment along the alternating path; it visits each column at most once.
            for _ in 0..=m {
                let j1 = self.way[j0] as usize;
                self.p[j0] = self.p[j1];
                j0 = j1;
                if j0 == 0 {
                    break;
                }
            }
        }
        let mut total = 0.0;
        for j in 1..=m {
            let i = self.p[j] as usize;
            if i == 0 {
                continue;
            }
            let (r, c) = if transposed {
                (j - 1, i - 1)
            } else {
                (i - 1, j - 1)
            };
            self.col_of_row[r] = c as u32;
            self.row_of_col[c] = r as u32;
            total += self.cost[r][c];
        }
        if !total.is_finite() {
            return Err(AssignmentError::Numerical);
        }
        self.solved = Flag::YES;
        Ok(total)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Minimum total cost over every injective map of the smaller side into the larger.
    fn brute_force(c: &[Vec<f64>]) -> f64 {
        let (n, m) = (c.len(), c[0].len());
        fn rec(c: &[Vec<f64>], r: usize, used: &mut [bool], t: bool, acc: f64, best: &mut f64) {
            let (n, m) = if t {
                (c[0].len(), c.len())
            } else {
                (c.len(), c[0].len())
            };
            if r == n {
                *best = best.min(acc);
                return;
            }
            for j in 0..m {
                if !used[j] {
                    used[j] = true;
                    let v = if t { c[j][r] } else { c[r][j] };
                    rec(c, r + 1, used, t, acc + v, best);
                    used[j] = false;
                }
            }
        }
        let t = n > m;
        let mut used = vec![false; n.max(m)];
        let mut best = f64::INFINITY;
        rec(c, 0, &mut used, t, 0.0, &mut best);
        best
    }

    fn load(ws: &mut AssignmentWorkspace, c: &[Vec<f64>]) {
        ws.reset(c.len(), c[0].len()).unwrap();
        for (r, row) in c.iter().enumerate() {
            ws.cost_row_mut(r).copy_from_slice(row);
        }
    }

    proptest! {
        #[test]
        fn optimal_like_brute_force(
            n in 1usize..6, m in 1usize..6, seed in proptest::collection::vec(-50.0f64..50.0, 36)
        ) {
            let c: Vec<Vec<f64>> = (0..n).map(|i| (0..m).map(|j| seed[i * 6 + j]).collect()).collect();
            let mut ws = Box::new(AssignmentWorkspace::new());
            load(&mut ws, &c);
            let total = ws.solve().unwrap();
            prop_assert!((total - brute_force(&c)).abs() < 1e-9);
            // One-to-one and complete on the smaller side; the reported total is the sum.
            let mut seen = vec![false; m];
            let mut sum = 0.0;
            let mut assigned = 0;
            for (r, row) in c.iter().enumerate().take(n) {
                if let Some(col) = ws.col_of_row(r) {
                    prop_assert!(!seen[col]);
                    seen[col] = true;
                    prop_assert_eq!(ws.row_of_col(col), Some(r));
                    sum += row[col];
                    assigned += 1;
                }
            }
            prop_assert_eq!(assigned, n.min(m));
            prop_assert!((sum - total).abs() < 1e-9);
        }
    }

    #[test]
    fn small_known_problem() {
        let c = vec![
            vec![4.0, 1.0, 3.0],
            vec![2.0, 0.0, 5.0],
            vec![3.0, 2.0, 2.0],
        ];
        let mut ws = Box::new(AssignmentWorkspace::new());
        load(&mut ws, &c);
        assert_eq!(ws.solve().unwrap(), 5.0);
        assert_eq!(ws.col_of_row(0), Some(1));
        assert_eq!(ws.col_of_row(1), Some(0));
        assert_eq!(ws.col_of_row(2), Some(2));
    }

    #[test]
    fn bad_input() {
        let mut ws = Box::new(AssignmentWorkspace::new());
        assert_eq!(
            ws.reset(MAX_ASSIGNMENT + 1, 2),
            Err(AssignmentError::CapacityExceeded)
        );
        ws.reset(2, 2).unwrap();
        ws.set(1, 1, f64::NAN);
        assert_eq!(ws.solve(), Err(AssignmentError::NonFinite));
        ws.set(1, 1, f64::INFINITY);
        assert_eq!(ws.solve(), Err(AssignmentError::NonFinite));
        assert_eq!(ws.col_of_row(0), None);
        ws.reset(0, 3).unwrap();
        assert_eq!(ws.solve(), Ok(0.0));
        ws.reset(2, 2).unwrap();
        ws.set(0, 0, 1e308);
        ws.set(1, 1, 1e308);
        ws.set(0, 1, -1e308);
        ws.set(1, 0, -1e308);
        assert!(ws.solve().is_ok() || ws.solve() == Err(AssignmentError::Numerical));
    }
}

//! The direct strategy: sparse Cholesky, with an earlier factor reused as
//! CG's preconditioner while it pays.
//!
//! A changes little from one Picard iteration to the next, so the Cholesky
//! factor of an earlier A is an excellent preconditioner for the current
//! one: each solve runs conjugate gradients on the current A (all columns
//! in lockstep, [`pcg_columns`]) from the caller's warm start,
//! preconditioned by the last factor, to [`CG_RTOL`]. It refactorises when
//! the renewal rule of [`refactorise_next`] says the factor no longer pays,
//! or when CG fails to converge in [`MAX_CG_ITERATIONS`] (then it solves
//! directly). The first solve is always a direct one.

use rayon::prelude::*;

use super::super::sparse::Csr;
use super::cholesky::{Cholesky, lower_triangle};
use super::error::LinearError;
use super::pcg::{CgWork, pcg_columns};
use super::system::LinearStats;

/// Conjugate-gradient iterations allowed with a stale factor before the
/// system is refactorised and solved directly.
pub(crate) const MAX_CG_ITERATIONS: usize = 40;
/// Relative residual ‖r‖ ≤ CG_RTOL ‖b‖ ends the CG iteration on a stale
/// factor. CG works on the Picard update alone (the warm start is near the
/// solution), so the solve need only be accurate relative to it; a tighter
/// tolerance costs refactorisations and changes the adapted mesh by far
/// less than the adaptation's own tolerance.
pub(crate) const CG_RTOL: f64 = 1e-10;

/// A system solved by sparse Cholesky: its symbolic factorisation, made
/// once, and the renewal state of the factor.
pub(crate) struct Direct {
    chol: Box<Cholesky>,
    /// Where each entry of the factorised lower triangle (by columns) is in
    /// A's values, and its values gathered from there.
    lower: Vec<u32>,
    lower_values: Vec<f64>,
    /// The factor is of the current A or recent enough to precondition it.
    usable_factor: bool,
    /// What a factorisation costs in CG iterations on this system (see
    /// [`refactorise_next`]), and the cost of the solves since the last
    /// factorisation in the same unit, with their count.
    refactor_cost: f64,
    cycle_cost: f64,
    cycle_solves: usize,
}

impl std::fmt::Debug for Direct {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.chol.fmt(f)
    }
}

impl Direct {
    /// The direct strategy for A's pattern: the symbolic Cholesky
    /// factorisation of its lower triangle.
    pub(crate) fn new(a: &Csr, par: faer::Par) -> Result<Self, LinearError> {
        let (pattern, lower) = lower_triangle(a);
        let chol = Cholesky::analyse(pattern, par)?;
        // one CG iteration: a solve with L Lᵀ and a multiply by A
        let solve = 2.0 * chol.factor_nnz() as f64;
        let refactor_cost = chol.factorisation_in_solves() * solve / (solve + a.nnz() as f64);
        Ok(Direct {
            chol: Box::new(chol),
            lower_values: vec![0.0; lower.len()],
            lower,
            usable_factor: false,
            refactor_cost,
            cycle_cost: 0.0,
            cycle_solves: 0,
        })
    }

    /// Stored entries of the Cholesky factor.
    pub(crate) fn factor_nnz(&self) -> usize {
        self.chol.factor_nnz()
    }

    /// Solves A X = B for every column of `b` into `x` (the warm start on
    /// entry): CG on a stale factor, else refactorise and solve. `r0` is
    /// the start's residual when the caller formed it.
    pub(crate) fn solve(
        &mut self,
        (a, b): (&Csr, &[f64]),
        x: &mut [f64],
        r0: Option<&[f64]>,
        cg: &mut CgWork,
        stats: &mut LinearStats,
    ) -> Result<(), LinearError> {
        let columns = b.len() / a.rows;
        let stale = (CG_RTOL, MAX_CG_ITERATIONS);
        if self.usable_factor
            && let Some(used) = pcg_columns(a, (b, r0), x, stale, cg, |z| {
                self.chol.precondition_in_place(z, columns)
            })
        {
            stats.cg_solves += 1;
            stats.cg_iterations += used;
            if refactorise_next(used, self.cycle_cost, self.cycle_solves) {
                self.usable_factor = false;
            }
            self.cycle_cost += used as f64;
            self.cycle_solves += 1;
            return Ok(());
        }
        let full = &a.val;
        self.lower_values
            .par_iter_mut()
            .zip(self.lower.par_iter())
            .with_min_len(4096)
            .for_each(|(v, &p)| *v = full[p as usize]);
        self.chol.factorize(&self.lower_values)?;
        stats.factorisations += 1;
        self.usable_factor = true;
        // this solve: the factorisation and about one iteration's worth of solve
        self.cycle_cost = self.refactor_cost + 1.0;
        self.cycle_solves = 1;
        x.copy_from_slice(b);
        self.chol.solve_in_place(x, columns);
        Ok(())
    }
}

/// Whether the direct path refactorises before the next solve, given the CG
/// iterations `used` by the solve just done on the stale factor and the cost
/// of the current cycle (the factorisation and every solve since, in CG
/// iterations; `solves` of them).
///
/// Each cycle pays one factorisation, then solves whose CG counts grow as A
/// drifts from the factored one. The average cost per solve of a cycle falls
/// while a solve costs less than the average so far and rises after, so the
/// cycle ends (the next solve refactorises) when the last solve cost more
/// than the cycle's average before it: the optimal rule for a renewal cycle
/// with rising costs. With a cheap factorisation (small meshes) a factor is
/// kept while CG stays near its count; with an expensive one (large meshes
/// of triangles) CG may take many more iterations before refactorising pays.
fn refactorise_next(used: usize, cycle_cost: f64, solves: usize) -> bool {
    solves > 0 && used as f64 > cycle_cost / solves as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The renewal rule: a cycle that paid a factorisation of 20 iterations
    /// (and its solve, 1) keeps the factor while a solve costs less than
    /// the average so far, and ends after one that costs more.
    #[test]
    fn a_factor_is_kept_while_a_solve_costs_less_than_the_average() {
        let mut cost = 21.0;
        let mut solves = 1;
        for used in [4, 4, 5, 5, 6] {
            assert!(
                !refactorise_next(used, cost, solves),
                "{used} of {cost}/{solves}"
            );
            cost += used as f64;
            solves += 1;
        }
        // average now 45 / 6 = 7.5
        assert!(!refactorise_next(7, cost, solves));
        assert!(refactorise_next(8, cost, solves));
        // nothing to compare with before the cycle's first solve
        assert!(!refactorise_next(100, 0.0, 0));
    }
}

//! Smoothed-aggregation algebraic multigrid (SA-AMG), used as the
//! preconditioner of conjugate gradients on the large reduced systems.
//!
//! The method is the classical one of Vaněk, Mandel & Brezina ("Algebraic
//! multigrid by smoothed aggregation for second and fourth order elliptic
//! problems", Computing 56, 1996), in the variant that pyamg calls
//! `smoothed_aggregation_solver` with a Chebyshev smoother:
//!
//! 1. **Strength of connection** (symmetric): j is a strong neighbour of i when
//!    |a_ij| ≥ θ_l √(|a_ii a_jj|), with θ_l = 0.08 · 2^{−l} on level l (Vaněk's
//!    ε). Positive off-diagonals (distorted target elements) count by modulus.
//! 2. **Aggregation**, three greedy passes in node order (hence deterministic):
//!    (1) a node whose strong neighbours are all unaggregated starts an
//!    aggregate with them; (2) every remaining node joins the pass-1 aggregate
//!    of its strongest aggregated neighbour; (3) what is left forms aggregates
//!    of itself and its unaggregated strong neighbours.
//! 3. **Tentative prolongator** P̂: the near-null space of a scalar diffusion
//!    operator is the constant vector, so column J of P̂ is the indicator of
//!    aggregate J scaled to unit norm (the QR of the constants per aggregate).
//! 4. **Smoothed prolongator** P = (I − ω D⁻¹A) P̂ with ω = 4/(3ρ), ρ the
//!    smoother's estimate of ρ(D⁻¹A): the largest Ritz value of a few Lanczos
//!    steps in the D inner product, with a safety factor, and never above the
//!    Gershgorin bound; a `safe` hierarchy has D_ℓ1 = diag(Σ_j |a_ij|) for D
//!    and ρ = 1, a true bound (the ℓ1 smoother of [`l1_into`]); R = Pᵀ.
//!    On the finest level of a system that is K on a set of free nodes, the
//!    estimate is K's, made once for all such systems ([`lanczos_estimate`]).
//! 5. **Galerkin coarse operator** A_c = R A P (row by row through R A), down to
//!    at most [`COARSE_SIZE`] unknowns, where a sparse Cholesky factor of A_c
//!    (see [`super::linear`]) solves exactly.
//!
//! One application is a symmetric V(1,1) cycle: a Chebyshev polynomial
//! smoother of degree [`CHEBYSHEV_DEGREE`] in D⁻¹A on [ρ/5, ρ]
//! ([`CHEBYSHEV_LOWER`]) before and after the coarse correction. A polynomial in D⁻¹A times
//! D⁻¹ is symmetric, so the cycle is a symmetric positive definite operator
//! and a valid CG preconditioner. On the finest level of a `safe` hierarchy
//! the few rows that an off-diagonal outweighs (beside nearly flat
//! triangles) are relaxed in small blocks by an exact solve, the block ℓ1
//! smoother of [`Blocks`], with the same bound. Every kernel (products,
//! smoothing, transfer) computes each output row from its own inputs in a fixed order, and rayon
//! only splits rows between threads: the result is bit-for-bit the same for
//! any number of threads. Dot products are in [`dot`], summed by fixed chunks.
//!
//! **Reuse across Picard iterations.** K changes little from one iteration to
//! the next, so the hierarchy is kept: the smoother of the finest level always
//! uses the current matrix (its diagonal and bound are recomputed, O(nnz));
//! [`Hierarchy::refresh`] keeps the aggregates and prolongators and recomputes
//! only the Galerkin products and the coarse factor; [`Hierarchy::build`]
//! starts again. [`super::boundary`] decides which from the CG iteration counts.

mod aggregate;
mod cycle;
mod smoother;
mod spectral;
#[cfg(test)]
mod test_matrices;

use super::super::sparse::{Csr, galerkin};
use super::cholesky::{Cholesky, LowerPattern, lower_triangle};
use super::error::LinearError;
use aggregate::{STRENGTH_THETA, aggregate, prolongator};
use smoother::{Blocks, Smoother, jacobi_bound};

pub(crate) use cycle::{CycleWork, VCycle};
pub(crate) use smoother::{bound_verdict, merge_bounds};
pub(crate) use spectral::lanczos_estimate;
#[cfg(test)]
pub(crate) use spectral::{RHO_SAFETY, lanczos_largest};

/// Unknowns at or below which a level is solved directly (sparse Cholesky).
pub(crate) const COARSE_SIZE: usize = 1000;
/// Levels at most (including the finest and the coarsest).
pub(crate) const MAX_LEVELS: usize = 25;

/// The lower triangle of the symmetric `a` for its Cholesky factor: the
/// pattern and the values.
fn lower_values(a: &Csr) -> (LowerPattern, Vec<f64>) {
    let (pattern, at) = lower_triangle(a);
    let values = at.iter().map(|&p| a.val[p as usize]).collect();
    (pattern, values)
}

/// One level below the finest: its operator and how to reach it.
struct Level {
    /// Prolongator from the next coarser level to this one, and its transpose.
    p: Csr,
    r: Csr,
    /// The operator of the next coarser level, R A P.
    coarse: Csr,
}

/// The multigrid hierarchy of one reduced system.
pub(crate) struct Hierarchy {
    levels: Vec<Level>,
    /// Smoothers of level 0 (for the current matrix) and of every coarse
    /// operator except the coarsest.
    smoothers: Vec<Smoother>,
    coarse: Cholesky,
    /// Smoothers are ℓ1-Jacobi ([`l1_into`]), with the true bound
    /// ρ(D_ℓ1⁻¹A) ≤ 1, rather than Jacobi with the Lanczos estimate of
    /// ρ(D⁻¹A): then every smoother is convergent and the V-cycle is SPD for
    /// any SPD matrix. The prolongators are smoothed with D_ℓ1 as well. The
    /// finest smoother relaxes its flagged rows in [`Blocks`].
    pub(crate) safe: bool,
}

impl std::fmt::Debug for Hierarchy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let blocks = self.smoothers.first().map(|s| &s.blocks);
        f.debug_struct("Hierarchy")
            .field("sizes", &self.sizes())
            .field("blocks", &blocks.map_or(0, Blocks::len))
            .field("block_rows", &blocks.map_or(0, Blocks::rows))
            .finish()
    }
}

impl Hierarchy {
    /// Full setup for `a` (symmetric positive definite): strength,
    /// aggregation, prolongators, Galerkin products, coarse factor.
    ///
    /// `safe` takes ℓ1 smoothers, with a true bound of their ρ, instead of
    /// Jacobi with the Lanczos estimate (see [`Hierarchy::safe`]).
    #[cfg(test)]
    pub(crate) fn build(a: &Csr, safe: bool) -> Result<Self, LinearError> {
        Self::build_with(a, safe, || None)
    }

    /// [`Hierarchy::build`], with the finest level's estimate of ρ(D⁻¹A)
    /// from `finest` when it gives one: the raw Lanczos estimate of a matrix
    /// of which `a` is a principal submatrix (see [`lanczos_estimate`]).
    /// `finest` is called beside the finest level's aggregation, so an
    /// estimate it makes then costs no more time than `a`'s own.
    pub(crate) fn build_with(
        a: &Csr,
        safe: bool,
        finest: impl FnOnce() -> Option<f64> + Send,
    ) -> Result<Self, LinearError> {
        let mut levels: Vec<Level> = vec![];
        let mut smoothers = vec![];
        let mut finest = Some(finest);
        loop {
            let op = levels.last().map_or(a, |l| &l.coarse);
            if op.rows <= COARSE_SIZE || levels.len() + 1 >= MAX_LEVELS {
                break;
            }
            let theta = STRENGTH_THETA * 0.5f64.powi(levels.len() as i32);
            // the aggregation is sequential and the estimate of ρ parallel:
            // side by side, the one runs while the other's chunks fill the
            // other threads (the finest level at 10⁶ nodes, 2 cores: the two
            // and a second Gershgorin pass took 214 ms, one after the other;
            // side by side, the bound from the first pass, 185 ms, with the
            // power iteration that the Lanczos steps replaced)
            let given = finest.take().filter(|_| !safe);
            let ((agg, count), smoother) = rayon::join(
                || aggregate(op, theta),
                || jacobi_bound(op, safe, given.and_then(|f| f()), levels.is_empty()),
            );
            // coarsening stalled: solve this level directly (and a smoother
            // it then does not need decides nothing)
            if count * 10 > op.rows * 9 || count == 0 {
                break;
            }
            let smoother = smoother?;
            let p = prolongator(op, &agg, count, &smoother.dinv, smoother.rho);
            let r = p.transpose();
            let coarse = galerkin(&r, op, &p);
            smoothers.push(smoother);
            levels.push(Level { p, r, coarse });
        }
        let last = levels.last().map_or(a, |l| &l.coarse);
        let (pattern, values) = lower_values(last);
        let mut chol = Cholesky::analyse(pattern, faer::Par::Seq)?;
        chol.factorize(&values)?;
        Ok(Hierarchy {
            levels,
            smoothers,
            coarse: chol,
            safe,
        })
    }

    /// Stored entries of the coarsest level's Cholesky factor.
    pub(crate) fn coarse_factor_nnz(&self) -> usize {
        self.coarse.factor_nnz()
    }

    /// Unknowns on each level, finest first.
    pub(crate) fn sizes(&self) -> Vec<usize> {
        let mut s: Vec<usize> = self.levels.iter().map(|l| l.p.rows).collect();
        s.push(self.coarse.dim());
        s
    }

    /// Keeps the aggregates and prolongators; recomputes the Galerkin
    /// products R A P, the smoothers and the coarse factor for the new `a`
    /// (same pattern as at [`Hierarchy::build`]).
    #[cfg(test)]
    pub(crate) fn refresh(&mut self, a: &Csr) -> Result<(), LinearError> {
        self.refresh_with(a, None)
    }

    /// [`Hierarchy::refresh`], with the finest level's estimate `finest` as
    /// in [`Hierarchy::build_with`].
    pub(crate) fn refresh_with(&mut self, a: &Csr, finest: Option<f64>) -> Result<(), LinearError> {
        for l in 0..self.levels.len() {
            let (done, rest) = self.levels.split_at_mut(l);
            let op = done.last().map_or(a, |d| &d.coarse);
            let given = if l == 0 { finest } else { None };
            self.smoothers[l] = jacobi_bound(op, self.safe, given, l == 0)?;
            let level = &mut rest[0];
            level.coarse = galerkin(&level.r, op, &level.p);
        }
        let op = self.levels.last().map_or(a, |l| &l.coarse);
        let (_, values) = lower_values(op);
        self.coarse.factorize(&values)
    }

    /// Recomputes the finest smoother for the current matrix (cheap: one
    /// pass over a), so that only the coarse levels lag behind K: the
    /// diagonal anew, and ρ scaled by the change of the Gershgorin bound;
    /// on a safe hierarchy the ℓ1 diagonal and the [`Blocks`] of the rows
    /// flagged now.
    pub(crate) fn update_finest(&mut self, a: &Csr) -> Result<(), LinearError> {
        match self.smoothers.first_mut() {
            Some(s) => s.update(a, self.safe),
            None => Ok(()),
        }
    }

    /// The finest smoother's 1/a_ii, for a caller that writes the current
    /// matrix's in the pass that refills it (then
    /// [`Hierarchy::set_finest_bound`]; together they are
    /// [`Hierarchy::update_finest`]). None without coarse levels, and for a
    /// `safe` hierarchy, whose ℓ1 smoother takes [`Hierarchy::update_finest`].
    pub(crate) fn finest_dinv_mut(&mut self) -> Option<&mut [f64]> {
        if self.safe {
            return None;
        }
        self.smoothers.first_mut().map(|s| &mut s.dinv[..])
    }

    /// The Gershgorin bound max_i Σ_j |a_ij| / a_ii of the current matrix,
    /// whose diagonal went to [`Hierarchy::finest_dinv_mut`]: ρ follows it.
    pub(crate) fn set_finest_bound(&mut self, bound: f64) {
        if let Some(s) = self.smoothers.first_mut() {
            s.set_bound(bound);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::super::sparse::dot;
    use super::super::pcg::{CgFailure, CgStop, CgWork, Start, pcg};
    use super::test_matrices::*;
    use super::*;

    /// The product row by row through R A agrees with the two sparse
    /// products (R A) P to rounding, entry for entry.
    #[test]
    fn galerkin_product_agrees_with_two_sparse_products() {
        let a = laplacian(40, 0.3);
        let h = Hierarchy::build(&a, false).unwrap();
        let (r, p) = (&h.levels[0].r, &h.levels[0].p);
        let c = galerkin(r, &a, p);
        let two = r.multiply(&a).multiply(p);
        assert_eq!((c.rows, c.cols), (p.cols, p.cols));
        assert_eq!(c.ptr, two.ptr);
        assert_eq!(c.idx, two.idx);
        let scale = two.val.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (x, y) in c.val.iter().zip(&two.val) {
            assert!((x - y).abs() <= 1e-13 * scale, "{x} against {y}");
        }
    }

    #[test]
    fn galerkin_operator_is_symmetric_and_coarsens() {
        let a = laplacian(60, 1.0);
        let h = Hierarchy::build(&a, false).unwrap();
        let sizes = h.sizes();
        assert!(sizes.len() >= 2, "{sizes:?}");
        assert!(sizes.windows(2).all(|w| w[1] * 2 < w[0]), "{sizes:?}");
        let c = &h.levels[0].coarse;
        let t = c.transpose();
        for (x, y) in c.val.iter().zip(&t.val) {
            assert!((x - y).abs() <= 1e-12 * x.abs().max(1.0));
        }
        assert_eq!(c.idx, t.idx);
    }

    /// CG with the V-cycle converges in few iterations, and their number
    /// hardly grows with the grid (the point of a multilevel method). With
    /// the smoother's interval [ρ/5, ρ] it takes 11 – 13 iterations here;
    /// with pyamg's [ρ/30, ρ], whose damping leaves the top of the spectrum
    /// nearly undamped, it took 22 – 25.
    #[test]
    fn preconditioned_cg_converges_independently_of_size() {
        let mut counts = vec![];
        for n in [40, 160] {
            for eps in [1.0, 0.05] {
                let a = laplacian(n, eps);
                let mut h = Hierarchy::build(&a, false).unwrap();
                let (used, err) = solve_known(&a, &mut h);
                assert!(err < 1e-6, "n={n} eps={eps}: error {err}");
                counts.push(used);
            }
        }
        assert!(counts.iter().all(|&c| c <= 16), "{counts:?}");
        assert!(counts[2] <= 2 * counts[0] + 4, "{counts:?}");
    }

    #[test]
    fn warm_start_at_the_solution_takes_no_iteration() {
        let a = laplacian(50, 1.0);
        let mut h = Hierarchy::build(&a, false).unwrap();
        let xs: Vec<f64> = (0..2500).map(|k| k as f64 / 2500.0).collect();
        let mut b = vec![0.0; 2500];
        a.spmv(&xs, &mut b);
        let mut x = xs.clone();
        let target = 1e-10 * dot(&b, &b).sqrt();
        assert_eq!(pcg_fresh(&a, &mut h, &b, &mut x, target, 10), Ok(0));
        assert_eq!(x, xs);
    }

    /// With a forcing term CG stops at the first iteration whose residual is
    /// within `forcing` of the start's, however small `absolute` is.
    #[test]
    fn forcing_term_ends_cg_at_its_fraction_of_the_start() {
        let a = laplacian(60, 0.5);
        let mut h = Hierarchy::build(&a, false).unwrap();
        let xs: Vec<f64> = (0..3600).map(|k| ((k * 13 % 47) as f64).cos()).collect();
        let mut b = vec![0.0; 3600];
        a.spmv(&xs, &mut b);
        let r0 = dot(&b, &b).sqrt();
        let mut solve = |forcing: f64, max_iterations: usize| {
            let mut x = vec![0.0; 3600];
            let stop = CgStop {
                absolute: 1e-14 * r0,
                forcing,
                max_iterations,
            };
            let mut work = CycleWork::default();
            let used = pcg(
                &a,
                &mut VCycle::new(&mut h, &mut work),
                &mut CgWork::default(),
                (&b, None),
                (&mut x, Start::AsGiven),
                stop,
            );
            let mut r = vec![0.0; 3600];
            a.residual(&b, &x, &mut r);
            (used, dot(&r, &r).sqrt())
        };
        let (exact, _) = solve(0.0, 200);
        let (used, norm) = solve(1e-4, 200);
        let used = used.unwrap();
        assert!(norm <= 1e-4 * r0 * (1.0 + 1e-9), "residual {norm} of {r0}");
        assert!(used < exact.unwrap(), "{used} against {exact:?}");
        // one iteration fewer does not reach it
        assert!(matches!(
            solve(1e-4, used - 1).0,
            Err(CgFailure::NotConverged { .. })
        ));
    }

    #[test]
    fn refresh_keeps_the_pattern_and_tracks_new_values() {
        let a = laplacian(50, 1.0);
        let mut h = Hierarchy::build(&a, false).unwrap();
        let b2 = laplacian(50, 0.3);
        h.refresh(&b2).unwrap();
        let fresh = Hierarchy::build(&b2, false).unwrap();
        // same aggregates ⇒ same pattern; values follow the new matrix
        assert_eq!(h.levels[0].coarse.idx.len(), h.levels[0].coarse.val.len());
        assert!(
            h.levels[0].coarse.val != Hierarchy::build(&a, false).unwrap().levels[0].coarse.val
        );
        assert!(!fresh.levels.is_empty());
    }

    #[test]
    fn result_does_not_depend_on_thread_count() {
        let a = laplacian(90, 0.2);
        let b: Vec<f64> = (0..a.rows).map(|k| ((k * 13 % 7) as f64) - 3.0).collect();
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| {
                    let mut h = Hierarchy::build(&a, false).unwrap();
                    let mut x = vec![0.0; a.rows];
                    let used = pcg_fresh(&a, &mut h, &b, &mut x, 1e-9, 100).unwrap();
                    (used, x.iter().map(|v| v.to_bits()).collect::<Vec<_>>())
                })
        };
        assert_eq!(run(1), run(3));
    }

    #[test]
    fn non_positive_diagonal_is_reported() {
        let mut a = laplacian(40, 1.0);
        let d = a.ptr[5] + a.idx[a.ptr[5]..a.ptr[6]].binary_search(&5).unwrap();
        a.val[d] = -1.0;
        assert!(matches!(
            Hierarchy::build(&a, false),
            Err(LinearError::NotPositiveDefinite { pivot: 5 })
        ));
    }
}

//! The multigrid strategy: CG preconditioned by one V-cycle of a
//! smoothed-aggregation hierarchy ([`super::amg`]), kept across solves.
//!
//! Each solve runs CG on the current A from the caller's warm start, to
//! [`MG_RTOL`] or the forcing term [`MG_FORCING`], whichever comes first.
//! The hierarchy is set up on the first solve and kept; when a solve needs
//! clearly more iterations than the first one after the last setup (more
//! than baseline + max(2, baseline/2)), the next solve first refreshes the
//! Galerkin products, and if that does not bring the count back, sets the
//! hierarchy up anew. A solve that fails is retried once with a fresh
//! hierarchy (with the safe smoother bounds of [`Hierarchy::safe`] after a
//! breakdown, or when the failed one was fresh) before the error is
//! returned; the safe bounds then stay for the rest of the run.

use super::super::sparse::dot;
use super::amg::{CycleWork, Hierarchy, VCycle};
use super::error::LinearError;
use super::pcg::{CgFailure, CgStop, CgWork, Start, pcg};
use super::system::{LinearStats, System};

/// Relative residual ‖r‖ ≤ MG_RTOL ‖b‖ ends multigrid-preconditioned CG
/// (as does the forcing term [`MG_FORCING`], whichever comes first).
///
/// The solve need only be accurate relative to the Picard update: each
/// iteration starts near the solution, so CG works on the update alone. A
/// mesh that is already a fixed point has a residual at rounding level and
/// takes no CG iteration at all.
pub(crate) const MG_RTOL: f64 = 1e-10;
/// Multigrid-preconditioned CG also ends once the residual has fallen to
/// MG_FORCING times that of its start, the forcing term of an inexact Picard
/// step (the inexact Newton methods of Dembo, Eisenstat & Steihaug 1982):
/// ‖r‖ ≤ max(MG_RTOL ‖b‖, MG_FORCING ‖r₀‖).
///
/// CG starts from the extrapolated next iterate, so r₀ measures how far that
/// guess is from this iteration's solution: the residual left in the new
/// nodes is 10⁻⁶ of the guess's, and their error a small part of the
/// Picard step. Where the guess is good (structured quads) [`MG_RTOL`]
/// decides; where each step moves the nodes far (random Delaunay meshes)
/// the solve stops at a reduction of 10⁶ instead of 10⁹ or more, and the
/// iterates stay within a few ten-thousandths of an edge of the exact
/// solves' ones. The direct strategy's CG, on a stale factor from a start
/// as good as the quads', has nothing to gain from it and keeps its
/// relative tolerance alone.
pub(crate) const MG_FORCING: f64 = 1e-6;
/// Multigrid-preconditioned CG iterations allowed before a solve fails.
pub(crate) const MG_MAX_ITERATIONS: usize = 200;

/// Upkeep of a multigrid hierarchy between solves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Upkeep {
    /// Use it as it is.
    Keep,
    /// Recompute the Galerkin products (aggregates and prolongators kept).
    Refresh,
    /// Full setup.
    Rebuild,
}

/// A system solved by multigrid-preconditioned CG: its hierarchy and the
/// state of its upkeep.
#[derive(Debug)]
pub(crate) struct Multigrid {
    hierarchy: Option<Box<Hierarchy>>,
    /// What to do to the hierarchy before the next solve.
    pending: Upkeep,
    /// How the hierarchy was last prepared, and the CG iterations of the
    /// first solve after the last full setup.
    last: Upkeep,
    baseline: usize,
    /// The hierarchy uses the safe smoother bounds: from the start, or
    /// since a solve broke down with the estimated ones.
    safe: bool,
}

impl Multigrid {
    /// The strategy before its first solve, which sets the hierarchy up.
    pub(crate) fn new() -> Self {
        Multigrid {
            hierarchy: None,
            pending: Upkeep::Rebuild,
            last: Upkeep::Rebuild,
            baseline: 0,
            safe: false,
        }
    }

    /// Sets the hierarchies up safe from the start ([`Hierarchy::safe`]:
    /// ℓ1 smoothers, no estimate) instead of after a first CG breakdown.
    pub(crate) fn start_safe(&mut self) {
        self.safe = true;
    }

    /// Whether the hierarchies are safe.
    #[cfg(test)]
    pub(crate) fn is_safe(&self) -> bool {
        self.safe
    }

    /// Stored entries of the coarsest level's Cholesky factor.
    pub(crate) fn factor_nnz(&self) -> usize {
        self.hierarchy.as_ref().map_or(0, |h| h.coarse_factor_nnz())
    }

    /// The finest smoother's 1/a_ii, when the next solve keeps the hierarchy
    /// as it is and its smoother takes the diagonal (see
    /// [`Hierarchy::finest_dinv_mut`]).
    pub(crate) fn finest_dinv_mut(&mut self) -> Option<&mut [f64]> {
        match (&mut self.hierarchy, self.pending) {
            (Some(h), Upkeep::Keep) => h.finest_dinv_mut(),
            _ => None,
        }
    }

    /// Solves A X = B for every column of `sys.b` into `x` (the warm start
    /// on entry), with `max_iterations` CG iterations a column at most.
    /// `start` keeps the warm start for a retry; `stats` counts the run's
    /// solves of this system (its first may take the nested start).
    pub(crate) fn solve(
        &mut self,
        sys: System<'_>,
        x: &mut [f64],
        (start, cg, cycle): (&mut Vec<f64>, &mut CgWork, &mut CycleWork),
        stats: &mut LinearStats,
        max_iterations: usize,
    ) -> Result<(), LinearError> {
        let System {
            a: matrix,
            b: rhs,
            residual: mut r0,
            mut finest_bound,
            mut estimate,
        } = sys;
        let m = matrix.rows;
        let Multigrid {
            hierarchy,
            pending,
            last,
            baseline,
            safe,
        } = self;
        start.clear();
        start.extend_from_slice(x);
        let mut retried = false;
        loop {
            let upkeep = if hierarchy.is_none() {
                Upkeep::Rebuild
            } else {
                *pending
            };
            match upkeep {
                Upkeep::Rebuild => {
                    // the estimate beside the finest aggregation, if it is
                    // not made yet
                    let finest = || estimate.as_mut().and_then(|e| e());
                    *hierarchy = Some(Box::new(Hierarchy::build_with(matrix, *safe, finest)?));
                    stats.multigrid_setups += 1;
                }
                Upkeep::Refresh => {
                    let h = hierarchy.as_mut().expect("built");
                    let finest = match &mut estimate {
                        Some(e) if !h.safe => e(),
                        _ => None,
                    };
                    h.refresh_with(matrix, finest)?;
                    stats.multigrid_refreshes += 1;
                }
                Upkeep::Keep => {}
            }
            let h = hierarchy.as_mut().expect("built");
            // the refill's pass already wrote the diagonal of a kept hierarchy;
            // one set up or refreshed now has the current matrix's
            match (upkeep, finest_bound.take()) {
                (Upkeep::Keep, Some(bound)) => h.set_finest_bound(bound?),
                (Upkeep::Keep, None) => h.update_finest(matrix)?,
                _ => {}
            }
            let mut used = 0;
            let mut failure = None;
            // the warm start's residual holds for the first attempt only
            let residuals = r0.take();
            // the run's first solve starts from the input mesh, not from a
            // prediction: its error is the whole first step, smooth
            let cg_start = if stats.cg_solves == 0 {
                Start::MayNest
            } else {
                Start::AsGiven
            };
            for k in 0..rhs.len() / m {
                let cols = k * m..(k + 1) * m;
                let b = &rhs[cols.clone()];
                let bnorm = dot(b, b).sqrt();
                if bnorm == 0.0 {
                    x[cols].iter_mut().for_each(|v| *v = 0.0);
                    continue;
                }
                let r0 = residuals.map(|r| &r[cols.clone()]);
                let stop = CgStop {
                    absolute: MG_RTOL * bnorm,
                    forcing: MG_FORCING,
                    max_iterations,
                };
                let mut vcycle = VCycle::new(h, cycle);
                match pcg(
                    matrix,
                    &mut vcycle,
                    cg,
                    (b, r0),
                    (&mut x[cols], cg_start),
                    stop,
                ) {
                    Ok(u) => {
                        used = used.max(u);
                        stats.cg_solves += 1;
                        stats.cg_iterations += u;
                    }
                    Err(f) => {
                        failure = Some(f);
                        break;
                    }
                }
            }
            match failure {
                None => {
                    let limit = |b: usize| b + (b / 2).max(2);
                    *pending = match upkeep {
                        Upkeep::Rebuild => {
                            *baseline = used;
                            Upkeep::Keep
                        }
                        _ if used <= limit(*baseline) => Upkeep::Keep,
                        Upkeep::Refresh => Upkeep::Rebuild,
                        Upkeep::Keep if *last == Upkeep::Refresh => Upkeep::Rebuild,
                        Upkeep::Keep => Upkeep::Refresh,
                    };
                    if upkeep != Upkeep::Keep {
                        *last = upkeep;
                    }
                    return Ok(());
                }
                Some(f) if !retried => {
                    // a kept hierarchy may have aged; a breakdown with fresh
                    // estimated bounds means the estimate missed local modes
                    retried = true;
                    if upkeep == Upkeep::Rebuild || matches!(f, CgFailure::Breakdown { .. }) {
                        *safe = true;
                    }
                    *pending = Upkeep::Rebuild;
                    x.copy_from_slice(start);
                }
                Some(CgFailure::Breakdown { iteration }) => {
                    return Err(LinearError::Breakdown { iteration });
                }
                Some(CgFailure::NotConverged {
                    iterations,
                    residual,
                }) => {
                    return Err(LinearError::NotConverged {
                        iterations,
                        residual,
                    });
                }
            }
        }
    }
}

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

use rayon::prelude::*;

use faer::linalg::solvers::DenseSolveCore;

use super::linear::{Cholesky, LinearError, LowerPattern, lower_triangle};
use super::sparse::{CHUNK, Csr, RowDot, add_into, dot, from_short_rows, galerkin, split_by};

/// Unknowns at or below which a level is solved directly (sparse Cholesky).
pub const COARSE_SIZE: usize = 1000;
/// Levels at most (including the finest and the coarsest).
pub const MAX_LEVELS: usize = 25;
/// Degree of the Chebyshev smoother (matrix–vector products per sweep).
///
/// Degree 1 is damped Jacobi with ω = 2 / (ρ (1 + [`CHEBYSHEV_LOWER`])).
/// Measured at 10⁶ nodes (table surface, 2 cores, on the interval
/// [ρ/30, ρ] of then): degree 1 needs 7 CG iterations per solve in 0.5 s,
/// degree 2 also 7 in 0.77 s, degree 3 8 in 1.2 s; the finest level's
/// matrix passes dominate, so the cheapest smoother wins.
pub const CHEBYSHEV_DEGREE: usize = 1;
/// The lower end of the smoother's interval [ρ · `CHEBYSHEV_LOWER`, ρ] of
/// D⁻¹A's spectrum, as a fraction of ρ: the modes it damps. At degree 1
/// the interval only sets the damping, ω = 2 / (ρ (1 + 1/5)) = 1.67 / ρ, and
/// pyamg's [ρ/30, ρ] (for higher degrees) gave ω = 1.94 / ρ: with ρ a
/// slight overestimate, the top of the spectrum was hardly damped
/// (1 − ω λ_max ≈ −0.8). Measured with `adapt --stop iterations`, CG
/// iterations in all for ρ/30, ρ/8, ρ/6, ρ/5, ρ/4 and ρ/3 (docs/PERFORMANCE.md,
/// "The smoother's damping"): the table 317², 10 iterations, 70, 56, 54,
/// **52**, 54, 58; with fixed edges, 30 iterations, 136, 118, 116,
/// **116**, 118, 120; the corrugated 317² on multigrid, 30 iterations, 240,
/// 179, 169, **162**, 160, 164; the corkscrew 1001 × 501, 4 iterations, 44,
/// 34, 30, **30**, 30, 31.
pub const CHEBYSHEV_LOWER: f64 = 0.2;
/// A [`pcg`] solve that may take the nested-iteration start
/// (`Hierarchy::nested_start`) takes it when its start's residual is more
/// than NESTED_START_ABOVE times CG's target (CG would need some four
/// iterations or more) and the absolute target decides, not the forcing
/// term. The start costs about half a CG iteration (the restrictions, the
/// coarse levels' F-cycle, one interpolation and one product with A) and
/// saves CG most where the start's error is smooth: the first iteration
/// from the input mesh (CG iterations of both systems, `adapt --stop
/// iterations --max-iterations 1`): the table 317² 12 → 10, 633² 12 → 10,
/// 1001² 12 → 8, the corkscrew 1001 × 501 15 → 13. Where the forcing term
/// decides (the random Delaunay meshes) it saved nothing (30 → 30 at 10⁵
/// nodes). The later iterations start from an extrapolation, whose error is
/// not the smooth first step: there an F-cycle (the finest level's V-cycle
/// too) before each solve whose residual passed the threshold cost more
/// than it saved (the corrugated 317², 30 iterations: 162 → 148 CG
/// iterations, with 26 F-cycles of about 1.6 CG iterations' work each), so
/// [`Start::MayNest`] is for the run's first solve only
/// (docs/PERFORMANCE.md, "The first solve: a nested-iteration start").
pub const NESTED_START_ABOVE: f64 = 100.0;
/// Strength threshold on the finest level (halved on every coarser level).
pub const STRENGTH_THETA: f64 = 0.08;
/// 1/a_ii and a Gershgorin bound max_i Σ_j |a_ij| / a_ii of ρ(D⁻¹A).
/// A non-positive or non-finite diagonal means K is not SPD.
fn gershgorin(a: &Csr) -> Result<(Vec<f64>, f64), LinearError> {
    let mut dinv = vec![0.0; a.rows];
    let rho = gershgorin_into(a, &mut dinv)?;
    Ok((dinv, rho))
}

/// [`gershgorin`] into `dinv` (length `a.rows`): one parallel pass over the
/// rows that finds each diagonal, its reciprocal and the row's bound, so a
/// Picard iteration's refreshed smoother reads the matrix once and allocates
/// nothing.
fn gershgorin_into(a: &Csr, dinv: &mut [f64]) -> Result<f64, LinearError> {
    debug_assert_eq!(dinv.len(), a.rows);
    // per chunk: the largest row bound, or the first row whose diagonal is
    // not positive and finite (the lowest such row over all chunks is named)
    let (rho, bad) = dinv
        .par_chunks_mut(CHUNK)
        .enumerate()
        .map(|(c, ds)| {
            let mut rho = 0.0f64;
            for (k, di) in ds.iter_mut().enumerate() {
                let i = c * CHUNK + k;
                let d = a.diagonal_entry(i);
                let sum = a.row(i).1.iter().map(|v| v.abs()).sum::<f64>();
                if !(d.is_finite() && d > 0.0) {
                    return (rho, Some(i));
                }
                *di = 1.0 / d;
                rho = rho.max(sum / d);
            }
            (rho, None)
        })
        .reduce(|| (0.0, None), merge_bounds);
    bound_verdict(rho, bad)
}

/// The ℓ1 smoother's diagonal (Baker, Falgout, Kolev & Yang, "Multigrid
/// smoothers for ultraparallel computing", SIAM J. Sci. Comput. 33, 2011):
/// 1/d_i with d_i = Σ_j |a_ij| into `dinv`, in one parallel pass, or the
/// first row whose diagonal is not positive and finite (K is then not SPD).
///
/// Every row of D_ℓ1⁻¹A has Σ_j |a_ij| / d_i = 1, so by Gershgorin's
/// theorem ρ(D_ℓ1⁻¹A) ≤ 1 for any matrix, with no estimate: the smoother of
/// a `safe` hierarchy takes ρ = 1, and a Chebyshev smoother on [1/5, 1] is
/// convergent. Unlike the global Gershgorin bound max_i d_i / a_ii, which a
/// single badly shaped cell sets for every row, each row is damped by its
/// own d_i / a_ii: near such a cell only.
///
/// Returns, in ascending order, the rows that an off-diagonal entry
/// outweighs, max_{j≠i} |a_ij| > a_ii (see [`Blocks`]).
fn l1_into(a: &Csr, dinv: &mut [f64]) -> Result<Vec<u32>, LinearError> {
    debug_assert_eq!(dinv.len(), a.rows);
    let parts: Vec<Result<Vec<u32>, usize>> = dinv
        .par_chunks_mut(CHUNK)
        .enumerate()
        .map(|(c, ds)| {
            let mut flagged = vec![];
            for (k, di) in ds.iter_mut().enumerate() {
                let i = c * CHUNK + k;
                let (idx, val) = a.row(i);
                let (mut d, mut sum, mut off) = (0.0, 0.0, 0.0f64);
                for (&j, &v) in idx.iter().zip(val) {
                    sum += v.abs();
                    if j as usize == i {
                        d = v;
                    } else {
                        off = off.max(v.abs());
                    }
                }
                if !(d.is_finite() && d > 0.0 && sum.is_finite()) {
                    return Err(i);
                }
                *di = 1.0 / sum;
                if off > d {
                    flagged.push(i as u32);
                }
            }
            Ok(flagged)
        })
        .collect();
    let mut flagged = vec![];
    for part in parts {
        match part {
            Ok(rows) => flagged.extend(rows),
            Err(pivot) => return Err(LinearError::NotPositiveDefinite { pivot }),
        }
    }
    Ok(flagged)
}

/// Rows in one block of [`Blocks`] at most (the flagged row and its
/// strongest neighbours).
pub const BLOCK_MAX: usize = 16;

/// The blocks of the block ℓ1 smoother on a safe hierarchy's finest level:
/// small groups of rows that the ℓ1 smoother's point relaxation damps too
/// much, relaxed together by an exact solve.
///
/// A nearly flat triangle (an angle near π, as Delaunay meshes of random
/// points have a few) puts an off-diagonal entry into K that outweighs the
/// diagonal, max_{j≠i} |a_ij| > a_ii: there d_ℓ1 / a_ii is large, and the
/// error that lives on the cell's nodes (its Rayleigh quotient
/// xᵀAx / xᵀD_ℓ1x near 10⁻³) is neither smoothed away nor represented by the
/// constants of an aggregate. CG then plateaus: the first solve of a
/// corkscrew `delaunay:10⁶:1` mesh took 68 iterations, where the later ones
/// take 15 – 23 (with the blocks, 21). Each such row (see [`l1_into`])
/// starts a block with its unassigned strong neighbours,
/// |a_ij| ≥ θ √(a_ii a_jj) (θ of the aggregation), at most [`BLOCK_MAX`]
/// rows, strongest first, in row order.
///
/// On a block b the smoother solves with M_bb = A_bb + diag(Σ_{j∉b} |a_ij|)
/// (the block ℓ1 smoother of Baker, Falgout, Kolev & Yang 2011; a block of
/// one row is the point one): M − A is the off-block part of A with its row
/// sums of moduli on the diagonal, diagonally dominant and so positive
/// semidefinite, hence A ≤ M and ρ(M⁻¹A) ≤ 1, the bound the point ℓ1
/// smoother has; the V-cycle stays SPD with the same damping.
#[derive(Clone, Debug, Default)]
struct Blocks {
    /// Block k has the rows `rows[start[k]..start[k + 1]]`, ascending.
    start: Vec<usize>,
    rows: Vec<u32>,
    /// M_bb⁻¹ of block k, row-major, from `inverse[square[k]]`.
    square: Vec<usize>,
    inverse: Vec<f64>,
}

impl Blocks {
    /// The blocks of `a` for its `flagged` rows (ascending, from
    /// [`l1_into`]), with the strength threshold `theta`; an error names a
    /// row whose block M_bb is not positive definite (then neither is A).
    fn find(a: &Csr, flagged: &[u32], theta: f64) -> Result<Blocks, LinearError> {
        let mut blocks = Blocks {
            start: vec![0],
            ..Blocks::default()
        };
        if flagged.is_empty() {
            return Ok(blocks);
        }
        let mut taken = std::collections::HashSet::new();
        let mut members: Vec<(f64, u32)> = vec![];
        for &f in flagged {
            if taken.contains(&f) {
                continue;
            }
            let i = f as usize;
            let dii = a.diagonal_entry(i);
            members.clear();
            let (idx, val) = a.row(i);
            for (&j, &v) in idx.iter().zip(val) {
                if j == f || taken.contains(&j) {
                    continue;
                }
                let scale = (dii * a.diagonal_entry(j as usize)).abs().sqrt();
                if v.abs() >= theta * scale {
                    members.push((v.abs() / scale, j));
                }
            }
            if members.is_empty() {
                continue;
            }
            // strongest first, ties by row: deterministic
            members.sort_by(|p, q| q.0.total_cmp(&p.0).then(p.1.cmp(&q.1)));
            members.truncate(BLOCK_MAX - 1);
            let first = blocks.rows.len();
            blocks.rows.push(f);
            blocks.rows.extend(members.iter().map(|m| m.1));
            blocks.rows[first..].sort_unstable();
            taken.extend(blocks.rows[first..].iter().copied());
            blocks.start.push(blocks.rows.len());
        }
        blocks.square = Vec::with_capacity(blocks.start.len());
        for k in 0..blocks.start.len() - 1 {
            blocks.square.push(blocks.inverse.len());
            let rows = &blocks.rows[blocks.start[k]..blocks.start[k + 1]];
            let inverse = block_inverse(a, rows)?;
            blocks.inverse.extend(inverse);
        }
        Ok(blocks)
    }

    /// Blocks, none without flagged rows.
    fn len(&self) -> usize {
        self.start.len().saturating_sub(1)
    }

    /// Rows in all blocks.
    fn rows(&self) -> usize {
        self.rows.len()
    }

    /// Turns the point ℓ1 step `out` += c2 D_ℓ1⁻¹ r on the block rows into
    /// the block one, out_b += c2 M_bb⁻¹ r_b, with r = b − A x (r = b
    /// without `x`): adds c2 (M_bb⁻¹ r_b − D_ℓ1⁻¹ r_b) on every block b,
    /// after the parallel pass. The blocks are few (hundreds at 10⁶ nodes):
    /// up to [`CHUNK`] block rows in order on one thread; above, each block's
    /// terms in parallel and then added in order (the same sums either way).
    fn correct(
        &self,
        a: &Csr,
        dinv: &[f64],
        b: &[f64],
        x: Option<&[f64]>,
        c2: f64,
        out: &mut [f64],
    ) {
        let terms = |k: usize, delta: &mut [f64]| {
            let rows = &self.rows[self.start[k]..self.start[k + 1]];
            let m = rows.len();
            let mut r = [0.0; BLOCK_MAX];
            for (rp, &i) in r.iter_mut().zip(rows) {
                let i = i as usize;
                *rp = b[i] - x.map_or(0.0, |x| a.row_dot(i, x));
            }
            let inverse = &self.inverse[self.square[k]..self.square[k] + m * m];
            for (p, (&i, dp)) in rows.iter().zip(delta.iter_mut()).enumerate() {
                let solved: f64 = inverse[p * m..(p + 1) * m]
                    .iter()
                    .zip(&r[..m])
                    .map(|(v, rq)| v * rq)
                    .sum();
                *dp = c2 * (solved - dinv[i as usize] * r[p]);
            }
        };
        if self.rows.len() <= CHUNK {
            let mut delta = [0.0; BLOCK_MAX];
            for k in 0..self.len() {
                let rows = &self.rows[self.start[k]..self.start[k + 1]];
                terms(k, &mut delta[..rows.len()]);
                for (&i, d) in rows.iter().zip(&delta) {
                    out[i as usize] += d;
                }
            }
            return;
        }
        let mut delta = vec![0.0; self.rows.len()];
        split_by(&mut delta, &self.start)
            .into_par_iter()
            .with_min_len(64)
            .enumerate()
            .for_each(|(k, (_, d))| terms(k, d));
        for (&i, d) in self.rows.iter().zip(&delta) {
            out[i as usize] += d;
        }
    }
}

/// M_bb⁻¹ (row-major) for the block of `rows` (ascending) of `a`, with
/// M_bb = A_bb + diag(Σ_{j∉b} |a_ij|) (see [`Blocks`]), from its Cholesky
/// factor (faer's dense one); an error names the block's row where a pivot
/// is not positive.
fn block_inverse(a: &Csr, rows: &[u32]) -> Result<Vec<f64>, LinearError> {
    let m = rows.len();
    let mut mb = faer::Mat::<f64>::zeros(m, m);
    for (p, &i) in rows.iter().enumerate() {
        let (idx, val) = a.row(i as usize);
        for (&j, &v) in idx.iter().zip(val) {
            match rows.binary_search(&j) {
                Ok(q) => mb[(p, q)] += v,
                Err(_) => mb[(p, p)] += v.abs(),
            }
        }
    }
    let llt = mb.llt(faer::Side::Lower).map_err(|e| {
        let faer::linalg::cholesky::llt::factor::LltError::NonPositivePivot { index } = e;
        LinearError::NotPositiveDefinite {
            pivot: rows[index.min(m - 1)] as usize,
        }
    })?;
    let inverse = llt.inverse();
    Ok((0..m * m).map(|k| inverse[(k / m, k % m)]).collect())
}

/// Two parts of a Gershgorin pass, each (largest row bound, first row whose
/// diagonal is not positive and finite), as one: the larger bound, the
/// lower row. Associative, so a parallel reduction is deterministic.
pub(super) fn merge_bounds(
    (r1, b1): (f64, Option<usize>),
    (r2, b2): (f64, Option<usize>),
) -> (f64, Option<usize>) {
    (r1.max(r2), b1.into_iter().chain(b2).min())
}

/// The bound of a whole Gershgorin pass, or why the matrix is not SPD.
pub(super) fn bound_verdict(rho: f64, bad: Option<usize>) -> Result<f64, LinearError> {
    match bad {
        Some(pivot) => Err(LinearError::NotPositiveDefinite { pivot }),
        None if !rho.is_finite() => Err(LinearError::NotPositiveDefinite { pivot: 0 }),
        None => Ok(rho),
    }
}

/// Lanczos steps on D⁻¹A for its spectral radius.
pub const LANCZOS_STEPS: usize = 10;
/// Safety factor on the Lanczos estimate (a lower bound).
pub const RHO_SAFETY: f64 = 1.1;

/// 1/a_ii and an estimate of ρ(D⁻¹A): the largest Ritz value of
/// [`LANCZOS_STEPS`] Lanczos steps from a fixed start vector, times
/// [`RHO_SAFETY`], and never above the Gershgorin bound. D⁻¹A is
/// self-adjoint in the D inner product ⟨x, y⟩_D = xᵀDy, so the Lanczos
/// recurrence w = D⁻¹A v_k − α_k v_k − β_{k−1} v_{k−1}, α_k = v_kᵀ A v_k,
/// β_k = ‖w‖_D, v_{k+1} = w / β_k builds a D-orthonormal basis of the
/// Krylov space, and the largest eigenvalue of the tridiagonal matrix of the
/// α and β (see [`tridiagonal_largest`]) is the largest Rayleigh quotient
/// xᵀAx / xᵀDx over that space: never above ρ, and never below the Rayleigh
/// quotient of the power iteration's iterate with as many products.
///
/// On the finest level at 10⁶ nodes (table surface) 10 steps give 1.478,
/// where 15 power iterations gave 1.457 (15 Lanczos steps 1.481); on the
/// level below 1.479 against 1.426 (1.555). So a third fewer passes over the
/// matrix for an estimate nearer ρ; the Gershgorin bound alone overestimates
/// ρ by up to a third on bilinear elements (2 vs 1.5 on a uniform grid),
/// which costs about two CG iterations in three (measured at 10⁶ nodes:
/// 9 vs 7).
///
/// With `safe`, the ℓ1 smoother of [`l1_into`] instead: a true bound, for
/// meshes whose largest eigenvectors are local (a few badly shaped cells of
/// an unstructured mesh) and escape the Krylov space; on the `finest`
/// level, with the [`Blocks`] of the rows that an off-diagonal outweighs.
///
/// The Gershgorin bound comes back too, as the smoother's [`Smoother::bound`].
///
/// `given` is a Lanczos estimate already made for a matrix of which `a` is
/// a principal submatrix, after the symmetric scaling by D^{−1/2} (see
/// [`lanczos_estimate`]): then no steps are taken on `a`.
fn jacobi_bound(
    a: &Csr,
    safe: bool,
    given: Option<f64>,
    finest: bool,
) -> Result<Smoother, LinearError> {
    if safe {
        let mut dinv = vec![0.0; a.rows];
        let flagged = l1_into(a, &mut dinv)?;
        let blocks = if finest {
            Blocks::find(a, &flagged, STRENGTH_THETA)?
        } else {
            Blocks::default()
        };
        return Ok(Smoother {
            dinv,
            rho: 1.0,
            bound: 1.0,
            blocks,
        });
    }
    let (dinv, bound) = gershgorin(a)?;
    let estimate = given.unwrap_or_else(|| lanczos_largest(a, &dinv, LANCZOS_STEPS));
    let rho = if estimate.is_finite() && estimate > 0.0 {
        (RHO_SAFETY * estimate).min(bound)
    } else {
        bound
    };
    Ok(Smoother {
        dinv,
        rho,
        bound,
        blocks: Blocks::default(),
    })
}

/// The Lanczos estimate of ρ(D⁻¹M) that the smoothers' setup makes
/// ([`LANCZOS_STEPS`] steps, no safety factor), for a symmetric matrix `m`
/// with `dinv` = 1/m_ii > 0; NaN if it fails.
///
/// It serves every principal submatrix A = M[S, S] as well. D_A^{−1/2} A
/// D_A^{−1/2} is the principal submatrix on S of D^{−1/2} M D^{−1/2}, whose
/// eigenvalues are those of D⁻¹M, so by Cauchy's interlacing theorem
/// ρ(D_A⁻¹A) ≤ ρ(D⁻¹M): an estimate near ρ(D⁻¹M), made once, bounds the
/// reduced systems of K on each coordinate's free nodes (which differ from K
/// only in the rows and columns of their fixed nodes, so their ρ is nearly
/// K's), and their setups take no steps of their own (see
/// [`Hierarchy::build_with`]).
pub fn lanczos_estimate(m: &impl RowDot, dinv: &[f64]) -> f64 {
    lanczos_largest(m, dinv, LANCZOS_STEPS)
}

/// The largest Ritz value of `steps` Lanczos steps on D⁻¹A in the D inner
/// product (`dinv` = D⁻¹), from a fixed start vector (see [`jacobi_bound`]).
///
/// The basis vectors are kept unnormalised, s_k = β_{k−1} v_k, so that a
/// step is two passes: [`lanczos_product`] (y = D⁻¹A s_k and s_kᵀ A s_k,
/// one pass over the matrix) and [`lanczos_update`] (the next s and its
/// D-norm, over the vectors). Sums go by the chunks of [`dot`], so the
/// estimate is the same for any number of threads.
pub(super) fn lanczos_largest(a: &impl RowDot, dinv: &[f64], steps: usize) -> f64 {
    let n = a.rows();
    let mut s: Vec<f64> = (0..n)
        .map(|i| 1.0 + ((i.wrapping_mul(7919) % 1009) as f64) / 1009.0)
        .collect();
    let mut prev = vec![0.0; n];
    let mut y = vec![0.0; n];
    let (mut alpha, mut beta) = (Vec::with_capacity(steps), Vec::with_capacity(steps));
    // ‖s_k‖_D, the last two: s_1's norm normalises the start
    let norm: f64 = s.iter().zip(dinv).map(|(x, d)| x * x / d).sum();
    let (mut b, mut b_prev) = (norm.sqrt(), 1.0);
    for k in 0..steps {
        if !(b.is_finite() && b > 0.0) {
            // the Krylov space is invariant (or the start was lost): its
            // Ritz values are eigenvalues already
            break;
        }
        if k > 0 {
            beta.push(b);
        }
        let sas = lanczos_product(a, &s, dinv, &mut y);
        let a_k = sas / (b * b);
        alpha.push(a_k);
        // w = y / b − α_k s / b − (b / b_prev) s_{k−1}, into prev's place
        let c_prev = if k == 0 { 0.0 } else { b / b_prev };
        let w_norm = lanczos_update(&y, &s, &mut prev, dinv, [1.0 / b, a_k / b, c_prev]);
        std::mem::swap(&mut s, &mut prev);
        (b_prev, b) = (b, w_norm.sqrt());
    }
    if alpha.is_empty() {
        return f64::NAN;
    }
    tridiagonal_largest(&alpha, &beta)
}

/// One Lanczos pass over the matrix for [`lanczos_largest`]: y = D⁻¹A s,
/// and sᵀAs summed by the chunks of [`dot`].
fn lanczos_product(a: &impl RowDot, s: &[f64], dinv: &[f64], y: &mut [f64]) -> f64 {
    let sums: Vec<f64> = y
        .par_chunks_mut(CHUNK)
        .zip(s.par_chunks(CHUNK).zip(dinv.par_chunks(CHUNK)))
        .enumerate()
        .map(|(c, (ys, (ss, ds)))| {
            let mut sum = -0.0;
            for (k, (yi, (&si, &di))) in ys.iter_mut().zip(ss.iter().zip(ds)).enumerate() {
                let as_i = a.row_dot(c * CHUNK + k, s);
                sum += si * as_i;
                *yi = as_i * di;
            }
            sum
        })
        .collect();
    sums.iter().sum()
}

/// The Lanczos update of [`lanczos_largest`]: w = c₀ y − c₁ s − c₂ prev
/// written over `prev`, and wᵀDw summed by the chunks of [`dot`].
fn lanczos_update(y: &[f64], s: &[f64], prev: &mut [f64], dinv: &[f64], c: [f64; 3]) -> f64 {
    let sums: Vec<f64> = prev
        .par_chunks_mut(CHUNK)
        .zip(y.par_chunks(CHUNK).zip(s.par_chunks(CHUNK)))
        .zip(dinv.par_chunks(CHUNK))
        .map(|((ps, (ys, ss)), ds)| {
            let mut sum = -0.0;
            for (pi, ((&yi, &si), &di)) in ps.iter_mut().zip(ys.iter().zip(ss).zip(ds)) {
                let w = c[0] * yi - c[1] * si - c[2] * *pi;
                *pi = w;
                sum += w * w / di;
            }
            sum
        })
        .collect();
    sums.iter().sum()
}

/// The largest eigenvalue of the symmetric tridiagonal matrix with diagonal
/// `alpha` and off-diagonal `beta` (one shorter), from faer's self-adjoint
/// eigenvalue solver (the matrix is as small as the Lanczos steps); NaN when
/// an entry is not finite or the solver does not converge.
fn tridiagonal_largest(alpha: &[f64], beta: &[f64]) -> f64 {
    debug_assert_eq!(beta.len() + 1, alpha.len());
    if !alpha.iter().chain(beta).all(|v| v.is_finite()) {
        return f64::NAN;
    }
    let t = faer::Mat::from_fn(alpha.len(), alpha.len(), |i, j| match i.abs_diff(j) {
        0 => alpha[i],
        1 => beta[i.min(j)],
        _ => 0.0,
    });
    t.self_adjoint_eigenvalues(faer::Side::Lower)
        .ok()
        .and_then(|e| e.last().copied())
        .unwrap_or(f64::NAN)
}

/// Aggregates of the strong-connection graph (see the module doc); returns
/// each node's aggregate and the number of aggregates.
fn aggregate(a: &Csr, theta: f64) -> (Vec<u32>, usize) {
    const NONE: u32 = u32::MAX;
    let n = a.rows;
    let diag = a.diagonal();
    let strong = |i: usize, j: u32, v: f64| {
        j as usize != i && v != 0.0 && v.abs() >= theta * (diag[i] * diag[j as usize]).abs().sqrt()
    };
    let mut agg = vec![NONE; n];
    let mut count = 0u32;
    // pass 1: aggregates of a node and all its (free) strong neighbours
    for i in 0..n {
        if agg[i] != NONE {
            continue;
        }
        let (ri, rv) = a.row(i);
        let free = ri
            .iter()
            .zip(rv)
            .all(|(&j, &v)| !strong(i, j, v) || agg[j as usize] == NONE);
        if !free {
            continue;
        }
        let has_neighbour = ri.iter().zip(rv).any(|(&j, &v)| strong(i, j, v));
        if !has_neighbour {
            continue;
        }
        agg[i] = count;
        for (&j, &v) in ri.iter().zip(rv) {
            if strong(i, j, v) {
                agg[j as usize] = count;
            }
        }
        count += 1;
    }
    // pass 2: join the strongest neighbouring pass-1 aggregate
    let first = agg.clone();
    for i in 0..n {
        if agg[i] != NONE {
            continue;
        }
        let (ri, rv) = a.row(i);
        let mut best: Option<(f64, u32)> = None;
        for (&j, &v) in ri.iter().zip(rv) {
            if strong(i, j, v) && first[j as usize] != NONE && best.is_none_or(|b| v.abs() > b.0) {
                best = Some((v.abs(), first[j as usize]));
            }
        }
        if let Some((_, g)) = best {
            agg[i] = g;
        }
    }
    // pass 3: what is left, with its unaggregated strong neighbours
    for i in 0..n {
        if agg[i] != NONE {
            continue;
        }
        agg[i] = count;
        let (ri, rv) = a.row(i);
        for (&j, &v) in ri.iter().zip(rv) {
            if strong(i, j, v) && agg[j as usize] == NONE {
                agg[j as usize] = count;
            }
        }
        count += 1;
    }
    (agg, count as usize)
}

/// The smoothed prolongator P = (I − ω D⁻¹A) P̂ for the aggregates `agg`,
/// row by row: P_iJ = Σ_j (δ_ij − ω a_ij / a_ii) P̂_jJ, where P̂ has one entry
/// per row (1/√|aggregate| in the column of j's aggregate).
fn prolongator(a: &Csr, agg: &[u32], count: usize, dinv: &[f64], rho: f64) -> Csr {
    let mut size = vec![0usize; count];
    for &g in agg {
        size[g as usize] += 1;
    }
    let scale: Vec<f64> = size.iter().map(|&s| 1.0 / (s as f64).sqrt()).collect();
    let omega = 4.0 / (3.0 * rho);
    from_short_rows(a.rows, count, |i, acc| {
        let (ai, av) = a.row(i);
        let w = omega * dinv[i];
        for (&j, &v) in ai.iter().zip(av) {
            let delta = if j as usize == i { 1.0 } else { 0.0 };
            let g = agg[j as usize];
            acc.add(g, (delta - w * v) * scale[g as usize]);
        }
    })
}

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

/// Work vectors of one level l above the coarsest: the smoothed iterate, the
/// residual and the Chebyshev direction (empty at degree 1, which needs none)
/// on level l, and the right-hand side and correction of level l + 1.
#[derive(Default)]
struct Work {
    x: Vec<f64>,
    r: Vec<f64>,
    d: Vec<f64>,
    coarse_b: Vec<f64>,
    coarse_x: Vec<f64>,
}

/// The residual, preconditioned residual, direction and A × direction of
/// [`pcg`].
#[derive(Default)]
struct CgWork {
    r: Vec<f64>,
    z: Vec<f64>,
    p: Vec<f64>,
    q: Vec<f64>,
}

/// The vectors of [`pcg`] and of the V-cycle's levels. Their contents do not
/// outlive a solve, so one workspace serves every system of a run in turn:
/// at 10⁶ unknowns a set is about 50 MB, which two systems need not hold twice,
/// and kept from one solve to the next it costs no fresh pages.
#[derive(Default)]
pub struct Workspace {
    cg: CgWork,
    levels: Vec<Work>,
    nested: NestedWork,
}

/// The vectors of [`Hierarchy::nested_start`] on each level below the
/// finest: the restricted residual (then the V-cycle's correction), the
/// correction so far and its residual. Sized on first use, so runs that
/// never take the nested start never hold them (at 10⁶ unknowns on the
/// table they are 3 × 0.125 × 10⁶ numbers).
#[derive(Default)]
struct NestedWork {
    rhs: Vec<Vec<f64>>,
    e: Vec<Vec<f64>>,
    res: Vec<Vec<f64>>,
}

impl NestedWork {
    fn fit(&mut self, coarse_sizes: &[usize]) {
        for v in [&mut self.rhs, &mut self.e, &mut self.res] {
            v.resize_with(coarse_sizes.len(), Vec::new);
            for (x, &n) in v.iter_mut().zip(coarse_sizes) {
                x.resize(n, 0.0);
            }
        }
    }
}

impl Workspace {
    /// Sizes the vectors for a hierarchy with `sizes` unknowns per level
    /// (finest first); capacity only grows.
    fn fit(&mut self, sizes: &[usize]) {
        let n = sizes[0];
        for v in [
            &mut self.cg.r,
            &mut self.cg.z,
            &mut self.cg.p,
            &mut self.cg.q,
        ] {
            v.resize(n, 0.0);
        }
        self.levels.resize_with(sizes.len() - 1, Work::default);
        for (w, pair) in self.levels.iter_mut().zip(sizes.windows(2)) {
            let (n, nc) = (pair[0], pair[1]);
            w.x.resize(n, 0.0);
            w.r.resize(n, 0.0);
            w.d.resize(if CHEBYSHEV_DEGREE > 1 { n } else { 0 }, 0.0);
            w.coarse_b.resize(nc, 0.0);
            w.coarse_x.resize(nc, 0.0);
        }
    }
}

/// Smoother data of one level's operator.
struct Smoother {
    /// 1/a_ii, or 1/d_ℓ1 on a safe hierarchy (on every row, the block rows
    /// too: the prolongator's smoothing takes the point ℓ1 smoother).
    dinv: Vec<f64>,
    rho: f64,
    /// The Gershgorin bound when ρ was estimated.
    bound: f64,
    /// Rows relaxed together (the finest level of a safe hierarchy only).
    blocks: Blocks,
}

/// The multigrid hierarchy of one reduced system.
pub struct Hierarchy {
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
    pub safe: bool,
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
    pub fn build(a: &Csr, safe: bool) -> Result<Self, LinearError> {
        Self::build_with(a, safe, || None)
    }

    /// [`Hierarchy::build`], with the finest level's estimate of ρ(D⁻¹A)
    /// from `finest` when it gives one: the raw Lanczos estimate of a matrix
    /// of which `a` is a principal submatrix (see [`lanczos_estimate`]).
    /// `finest` is called beside the finest level's aggregation, so an
    /// estimate it makes then costs no more time than `a`'s own.
    pub fn build_with(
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
    pub fn coarse_factor_nnz(&self) -> usize {
        self.coarse.factor_nnz()
    }

    /// Unknowns on each level, finest first.
    pub fn sizes(&self) -> Vec<usize> {
        let mut s: Vec<usize> = self.levels.iter().map(|l| l.p.rows).collect();
        s.push(self.coarse.dim());
        s
    }

    /// Keeps the aggregates and prolongators; recomputes the Galerkin
    /// products R A P, the smoothers and the coarse factor for the new `a`
    /// (same pattern as at [`Hierarchy::build`]).
    #[cfg(test)]
    pub fn refresh(&mut self, a: &Csr) -> Result<(), LinearError> {
        self.refresh_with(a, None)
    }

    /// [`Hierarchy::refresh`], with the finest level's estimate `finest` as
    /// in [`Hierarchy::build_with`].
    pub fn refresh_with(&mut self, a: &Csr, finest: Option<f64>) -> Result<(), LinearError> {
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
    pub fn update_finest(&mut self, a: &Csr) -> Result<(), LinearError> {
        if let Some(s) = self.smoothers.first_mut() {
            if self.safe {
                let flagged = l1_into(a, &mut s.dinv)?;
                s.blocks = Blocks::find(a, &flagged, STRENGTH_THETA)?;
                return Ok(());
            }
            let bound = gershgorin_into(a, &mut s.dinv)?;
            self.set_finest_bound(bound);
        }
        Ok(())
    }

    /// The finest smoother's 1/a_ii, for a caller that writes the current
    /// matrix's in the pass that refills it (then
    /// [`Hierarchy::set_finest_bound`]; together they are
    /// [`Hierarchy::update_finest`]). None without coarse levels, and for a
    /// `safe` hierarchy, whose ℓ1 smoother takes [`Hierarchy::update_finest`].
    pub fn finest_dinv_mut(&mut self) -> Option<&mut [f64]> {
        if self.safe {
            return None;
        }
        self.smoothers.first_mut().map(|s| &mut s.dinv[..])
    }

    /// The Gershgorin bound max_i Σ_j |a_ij| / a_ii of the current matrix,
    /// whose diagonal went to [`Hierarchy::finest_dinv_mut`]: ρ follows it.
    pub fn set_finest_bound(&mut self, bound: f64) {
        if let Some(s) = self.smoothers.first_mut() {
            s.rho = (s.rho * bound / s.bound).min(bound);
            s.bound = bound;
        }
    }

    /// z = B r, one V-cycle from zero, with `a` the finest operator and
    /// `work` sized by [`Workspace::fit`] for this hierarchy.
    fn apply(&mut self, a: &Csr, work: &mut [Work], r: &[f64], z: &mut [f64]) {
        cycle(
            0,
            a,
            &self.levels,
            &self.smoothers,
            &mut self.coarse,
            r,
            z,
            work,
        );
    }

    /// e ≈ A⁻¹ r by nested iteration: r restricted to every coarser level,
    /// one full-multigrid cycle (F-cycle; Trottenberg, Oosterlee & Schüller,
    /// *Multigrid*, 2001, § 2.6) on the levels below the finest (the
    /// coarsest solved, then on each level upwards the coarser correction
    /// interpolated and improved by one V-cycle), and its correction on the
    /// first coarse level interpolated to the finest. The finest level's
    /// own V-cycle is left to CG, whose first iteration runs one: the
    /// smooth part of the error, which a V-cycle from zero leaves to one
    /// pass of the coarse levels, is solved level by level. `a` is the
    /// finest operator (read by no level below it); `work` as for
    /// [`Hierarchy::apply`]. Without coarse levels, the coarsest solve.
    fn nested_start(
        &mut self,
        a: &Csr,
        (work, nw): (&mut [Work], &mut NestedWork),
        r: &[f64],
        e: &mut [f64],
    ) {
        let depth = self.levels.len();
        if depth == 0 {
            e.copy_from_slice(r);
            self.coarse.precondition_in_place(e, 1);
            return;
        }
        let sizes = self.sizes();
        nw.fit(&sizes[1..]);
        // nw.*[k − 1] belongs to level k
        self.levels[0].r.spmv(r, &mut nw.rhs[0]);
        for k in 1..depth {
            let (done, rest) = nw.rhs.split_at_mut(k);
            self.levels[k].r.spmv(&done[k - 1], &mut rest[0]);
        }
        let coarsest = &mut nw.e[depth - 1];
        coarsest.copy_from_slice(&nw.rhs[depth - 1]);
        self.coarse.precondition_in_place(coarsest, 1);
        // each coarse level k upwards: e_k = P e_(k+1), e_k += V(rhs_k − A_k e_k)
        for k in (1..depth).rev() {
            let (above, below) = nw.e.split_at_mut(k);
            let e_k = &mut above[k - 1];
            self.levels[k].p.spmv(&below[0], e_k);
            let (rhs_k, res_k) = (&mut nw.rhs[k - 1], &mut nw.res[k - 1]);
            self.levels[k - 1].coarse.residual(rhs_k, e_k, res_k);
            // rhs_k is read no more: the V-cycle's correction goes there
            cycle(
                k,
                a,
                &self.levels,
                &self.smoothers,
                &mut self.coarse,
                res_k,
                rhs_k,
                &mut work[k..],
            );
            add_into(e_k, rhs_k);
        }
        self.levels[0].p.spmv(&nw.e[0], e);
    }
}

/// The V-cycle from level `l` down, for the right-hand side `b` of level l
/// into `out`. `work` holds the work sets of levels l, l + 1, …: level
/// l + 1's right-hand side and correction are in `work[0]`, so each level
/// reads and writes its own vectors and its caller's only.
#[allow(clippy::too_many_arguments)]
fn cycle(
    l: usize,
    a_fine: &Csr,
    levels: &[Level],
    smoothers: &[Smoother],
    coarse: &mut Cholesky,
    b: &[f64],
    out: &mut [f64],
    work: &mut [Work],
) {
    if l == levels.len() {
        out.copy_from_slice(b);
        coarse.precondition_in_place(out, 1);
        return;
    }
    let a = if l == 0 {
        a_fine
    } else {
        &levels[l - 1].coarse
    };
    let (w, below) = work
        .split_first_mut()
        .expect("a work set per level above the coarsest");
    pre_smooth(a, &smoothers[l], b, &mut w.x, &mut w.d);
    a.residual(b, &w.x, &mut w.r);
    levels[l].r.spmv(&w.r, &mut w.coarse_b);
    cycle(
        l + 1,
        a_fine,
        levels,
        smoothers,
        coarse,
        &w.coarse_b,
        &mut w.coarse_x,
        below,
    );
    // x += P x_c
    let (p, xc) = (&levels[l].p, &w.coarse_x);
    w.x.par_chunks_mut(CHUNK).enumerate().for_each(|(c, xs)| {
        for (k, xi) in xs.iter_mut().enumerate() {
            *xi += p.row_dot(c * CHUNK + k, xc);
        }
    });
    post_smooth(a, &smoothers[l], b, &mut w.x, &mut w.d, out);
}

/// The coefficients (c1, c2) of Chebyshev step k (Saad, *Iterative Methods
/// for Sparse Linear Systems*, Alg. 12.1) for A x = b preconditioned by D⁻¹
/// on the interval [ρ · [`CHEBYSHEV_LOWER`], ρ] of D⁻¹A's spectrum:
/// d ← c1 d + c2 D⁻¹(b − A x), x ← x + d. `rho_old` carries the recurrence
/// from step to step.
fn chebyshev_step(s: &Smoother, k: usize, rho_old: &mut f64) -> (f64, f64) {
    let (lo, hi) = (s.rho * CHEBYSHEV_LOWER, s.rho);
    let theta = 0.5 * (hi + lo);
    let delta = 0.5 * (hi - lo);
    let sigma = theta / delta;
    if k == 0 {
        *rho_old = 1.0 / sigma;
        return (0.0, 1.0 / theta);
    }
    let rho = 1.0 / (2.0 * sigma - *rho_old);
    let c = (rho * *rho_old, 2.0 * rho / delta);
    *rho_old = rho;
    c
}

/// The pre-smoother: [`CHEBYSHEV_DEGREE`] Chebyshev steps from x = 0 into
/// `x`. The first needs no product with A (x = D⁻¹ b / θ).
fn pre_smooth(a: &Csr, s: &Smoother, b: &[f64], x: &mut [f64], d: &mut [f64]) {
    let mut rho_old = 0.0;
    let (_, c2) = chebyshev_step(s, 0, &mut rho_old);
    x.par_iter_mut()
        .zip(b.par_iter().zip(s.dinv.par_iter()))
        .with_min_len(CHUNK)
        .for_each(|(xi, (bi, di))| *xi = c2 * di * bi);
    s.blocks.correct(a, &s.dinv, b, None, c2, x);
    if CHEBYSHEV_DEGREE > 1 {
        d.copy_from_slice(x);
    }
    // empty at degree 1 (damped Jacobi)
    #[allow(clippy::reversed_empty_ranges)]
    for k in 1..CHEBYSHEV_DEGREE {
        let (c1, c2) = chebyshev_step(s, k, &mut rho_old);
        smooth_step(a, s, b, x, d, c1, c2);
        add_into(x, d);
    }
}

/// The post-smoother: [`CHEBYSHEV_DEGREE`] Chebyshev steps from `x`, the
/// last one written to `out` (out = x + d in the pass that forms d, so at
/// degree 1 it is one pass over A and no direction is stored).
fn post_smooth(a: &Csr, s: &Smoother, b: &[f64], x: &mut [f64], d: &mut [f64], out: &mut [f64]) {
    let mut rho_old = 0.0;
    // empty at degree 1 (damped Jacobi)
    #[allow(clippy::reversed_empty_ranges)]
    for k in 0..CHEBYSHEV_DEGREE - 1 {
        let (c1, c2) = chebyshev_step(s, k, &mut rho_old);
        smooth_step(a, s, b, x, d, c1, c2);
        add_into(x, d);
    }
    let (c1, c2) = chebyshev_step(s, CHEBYSHEV_DEGREE - 1, &mut rho_old);
    let (x, d, dinv) = (&*x, &*d, &s.dinv);
    out.par_chunks_mut(CHUNK).enumerate().for_each(|(c, os)| {
        for (k, oi) in os.iter_mut().enumerate() {
            let i = c * CHUNK + k;
            // d is empty at degree 1, where c1 = 0 and it is not read
            let d_i = if c1 == 0.0 { 0.0 } else { d[i] };
            *oi = x[i] + direction(a, dinv, b, x, i, d_i, c1, c2);
        }
    });
    s.blocks.correct(a, dinv, b, Some(x), c2, out);
}

/// Row i of a Chebyshev step's new direction, c1 d_i + c2 (D⁻¹ (b − A x))_i,
/// with `d_i` the old one (not read when c1 = 0, the first step).
#[inline]
#[allow(clippy::too_many_arguments)]
fn direction(
    a: &Csr,
    dinv: &[f64],
    b: &[f64],
    x: &[f64],
    i: usize,
    d_i: f64,
    c1: f64,
    c2: f64,
) -> f64 {
    let r = dinv[i] * (b[i] - a.row_dot(i, x));
    if c1 == 0.0 { c2 * r } else { c1 * d_i + c2 * r }
}

/// d = c1 d + c2 M⁻¹ (b − A x), one pass over A (M = D, or D_ℓ1 with its
/// blocks).
fn smooth_step(a: &Csr, s: &Smoother, b: &[f64], x: &[f64], d: &mut [f64], c1: f64, c2: f64) {
    let dinv = &s.dinv;
    d.par_chunks_mut(CHUNK).enumerate().for_each(|(c, ds)| {
        for (k, di) in ds.iter_mut().enumerate() {
            *di = direction(a, dinv, b, x, c * CHUNK + k, *di, c1, c2);
        }
    });
    s.blocks.correct(a, dinv, b, Some(x), c2, d);
}

/// Why a preconditioned CG solve stopped without a solution.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CgFailure {
    /// pᵀAp ≤ 0 or not finite: K or the preconditioner is not SPD.
    Breakdown { iteration: usize },
    /// The residual did not reach the target in the allowed iterations.
    NotConverged { iterations: usize, residual: f64 },
}

/// How [`pcg`] treats its start x.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Start {
    /// CG from x as it is: a prediction of the solution (the extrapolated
    /// next iterate), whose error need not be smooth.
    AsGiven,
    /// x is the current iterate, not a prediction (the run's first solve, from the
    /// input mesh): CG starts from x plus the nested-iteration correction
    /// of `Hierarchy::nested_start` when [`NESTED_START_ABOVE`] says so.
    MayNest,
}

/// When [`pcg`] stops: at ‖r‖ ≤ max(`absolute`, `forcing` ‖r₀‖), with r₀
/// the residual of the start, or after `max_iterations` without a solution.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CgStop {
    pub absolute: f64,
    /// 0 for a solve to `absolute` alone; else the forcing term of an
    /// inexact Picard step (see [`super::boundary::MG_FORCING`]).
    pub forcing: f64,
    pub max_iterations: usize,
}

/// Conjugate gradients on A x = b preconditioned by one V-cycle of `h`, from
/// the warm start `x`, until `stop` says. Returns the iterations used (the
/// nested-iteration start, when `start` allows it and it is taken, is not
/// one of them). `(b, r0)`: the right-hand side and, when the caller formed
/// it in a pass of its own, the start's residual b − A x (else it is formed
/// here); `stop`'s forcing term is relative to that residual.
pub fn pcg(
    a: &Csr,
    h: &mut Hierarchy,
    ws: &mut Workspace,
    (b, r0): (&[f64], Option<&[f64]>),
    (x, start): (&mut [f64], Start),
    stop: CgStop,
) -> Result<usize, CgFailure> {
    ws.fit(&h.sizes());
    let Workspace { cg, levels, nested } = ws;
    let CgWork { r, z, p, q } = cg;
    match r0 {
        Some(r0) => r.copy_from_slice(r0),
        None => a.residual(b, x, r),
    }
    let mut norm = dot(r, r).sqrt();
    let target = stop.absolute.max(stop.forcing * norm);
    let max_iterations = stop.max_iterations;
    if norm <= target {
        return Ok(0);
    }
    if start == Start::MayNest
        && norm > NESTED_START_ABOVE * target
        && stop.absolute >= stop.forcing * norm
    {
        // x += e, r −= A e
        h.nested_start(a, (levels, nested), r, z);
        a.spmv(z, q);
        norm = cg_update(x, r, (z, q), 1.0);
        if norm <= target {
            return Ok(0);
        }
    }
    h.apply(a, levels, r, z);
    p.copy_from_slice(z);
    let mut rz = dot(r, z);
    for it in 1..=max_iterations {
        let pq = a.spmv_dot(p, q);
        if !(pq.is_finite() && pq > 0.0 && rz.is_finite() && rz > 0.0) {
            return Err(CgFailure::Breakdown { iteration: it });
        }
        norm = cg_update(x, r, (p, q), rz / pq);
        if norm <= target {
            return Ok(it);
        }
        h.apply(a, levels, r, z);
        let rz_new = dot(r, z);
        let beta = rz_new / rz;
        rz = rz_new;
        p.par_iter_mut()
            .zip(z.par_iter())
            .with_min_len(CHUNK)
            .for_each(|(pi, zi)| *pi = zi + beta * *pi);
    }
    Err(CgFailure::NotConverged {
        iterations: max_iterations,
        residual: norm,
    })
}

/// x += α p and r −= α q (q = A p) in one pass; returns ‖r‖, summed by
/// fixed chunks (the same sum on any number of threads).
fn cg_update(x: &mut [f64], r: &mut [f64], (p, q): (&[f64], &[f64]), alpha: f64) -> f64 {
    x.par_chunks_mut(CHUNK)
        .zip(r.par_chunks_mut(CHUNK))
        .zip(p.par_chunks(CHUNK).zip(q.par_chunks(CHUNK)))
        .map(|((xs, rs), (ps, qs))| {
            let mut sum = 0.0;
            for (((xi, ri), pi), qi) in xs.iter_mut().zip(rs.iter_mut()).zip(ps).zip(qs) {
                *xi += alpha * pi;
                *ri -= alpha * qi;
                sum += *ri * *ri;
            }
            sum
        })
        .collect::<Vec<f64>>()
        .iter()
        .sum::<f64>()
        .sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// [`pcg`] with a workspace of its own.
    fn pcg_fresh(
        a: &Csr,
        h: &mut Hierarchy,
        b: &[f64],
        x: &mut [f64],
        target: f64,
        max_iterations: usize,
    ) -> Result<usize, CgFailure> {
        let stop = CgStop {
            absolute: target,
            forcing: 0.0,
            max_iterations,
        };
        pcg(
            a,
            h,
            &mut Workspace::default(),
            (b, None),
            (x, Start::AsGiven),
            stop,
        )
    }

    /// CG to 1e-10 ‖b‖ from zero on A x = A x*, for a fixed x* of every
    /// frequency: the iterations used and the largest error against x*.
    fn solve_known(a: &Csr, h: &mut Hierarchy) -> (usize, f64) {
        let xs: Vec<f64> = (0..a.rows).map(|k| ((k * 37 % 101) as f64).sin()).collect();
        let mut b = vec![0.0; a.rows];
        a.spmv(&xs, &mut b);
        let mut x = vec![0.0; a.rows];
        let used = pcg_fresh(a, h, &b, &mut x, 1e-10 * dot(&b, &b).sqrt(), 200).unwrap();
        let err = xs
            .iter()
            .zip(&x)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
        (used, err)
    }

    /// The 5-point Laplacian on an n × n interior grid (Dirichlet around),
    /// with a smooth anisotropy `eps` in y.
    fn laplacian(n: usize, eps: f64) -> Csr {
        let id = |i: usize, j: usize| (i * n + j) as u32;
        let mut ptr = vec![0];
        let mut idx = vec![];
        let mut val = vec![];
        for i in 0..n {
            for j in 0..n {
                let mut row = vec![(id(i, j), 2.0 + 2.0 * eps)];
                if i > 0 {
                    row.push((id(i - 1, j), -1.0));
                }
                if i + 1 < n {
                    row.push((id(i + 1, j), -1.0));
                }
                if j > 0 {
                    row.push((id(i, j - 1), -eps));
                }
                if j + 1 < n {
                    row.push((id(i, j + 1), -eps));
                }
                row.sort_by_key(|e| e.0);
                for (c, v) in row {
                    idx.push(c);
                    val.push(v);
                }
                ptr.push(idx.len());
            }
        }
        Csr {
            rows: n * n,
            cols: n * n,
            ptr,
            idx,
            val,
        }
    }

    /// The tridiagonal matrix of 2 on the diagonal and −1 beside it has the
    /// eigenvalues 2 − 2 cos(jπ / (n + 1)).
    #[test]
    fn largest_eigenvalue_of_a_tridiagonal_matrix() {
        for n in [1, 2, 3, 10, 40] {
            let largest = tridiagonal_largest(&vec![2.0; n], &vec![-1.0; n - 1]);
            let exact = 2.0 + 2.0 * (std::f64::consts::PI / (n + 1) as f64).cos();
            assert!(
                (largest - exact).abs() < 1e-12,
                "n = {n}: {largest} against {exact}"
            );
        }
        // a diagonal matrix: its largest entry, wherever it is
        assert_eq!(tridiagonal_largest(&[1.0, 7.5, -3.0], &[0.0, 0.0]), 7.5);
    }

    /// On the 5-point grid operator of [`laplacian`], whose diagonal is
    /// constant, ρ(D⁻¹A) = 1 + cos(π / (n + 1)) for any anisotropy: the
    /// Lanczos estimate is a Rayleigh quotient (never above ρ) and within
    /// the safety factor of it, so the smoother's ρ is never below.
    #[test]
    fn lanczos_estimate_brackets_the_spectral_radius() {
        for (n, eps) in [(30, 1.0), (60, 1.0), (60, 0.05)] {
            let a = laplacian(n, eps);
            let exact = 1.0 + (std::f64::consts::PI / (n + 1) as f64).cos();
            let (dinv, _) = gershgorin(&a).unwrap();
            let estimate = lanczos_largest(&a, &dinv, LANCZOS_STEPS);
            assert!(
                estimate <= exact * (1.0 + 1e-12),
                "{estimate} above {exact}"
            );
            assert!(
                RHO_SAFETY * estimate >= exact,
                "{estimate} far below {exact}"
            );
            let rho = jacobi_bound(&a, false, None, true).unwrap().rho;
            assert!(
                rho >= exact && rho <= RHO_SAFETY * exact,
                "{rho} against {exact}"
            );
        }
    }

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
            let used = pcg(
                &a,
                &mut h,
                &mut Workspace::default(),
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

    /// The 5-point Laplacian of [`laplacian`] (n × n) plus s u uᵀ for each
    /// (nodes, u) of `terms`, u given on its nodes: SPD still.
    fn laplacian_plus_rank_ones(n: usize, terms: &[(Vec<usize>, Vec<f64>)], s: f64) -> Csr {
        let a = laplacian(n, 1.0);
        let mut rows: Vec<std::collections::BTreeMap<u32, f64>> = (0..a.rows)
            .map(|i| {
                let (idx, val) = a.row(i);
                idx.iter().copied().zip(val.iter().copied()).collect()
            })
            .collect();
        for (nodes, u) in terms {
            for (&i, up) in nodes.iter().zip(u) {
                for (&j, uq) in nodes.iter().zip(u) {
                    *rows[i].entry(j as u32).or_insert(0.0) += s * up * uq;
                }
            }
        }
        let mut ptr = vec![0];
        let (mut idx, mut val) = (vec![], vec![]);
        for r in rows {
            for (j, v) in r {
                idx.push(j);
                val.push(v);
            }
            ptr.push(idx.len());
        }
        Csr {
            rows: a.rows,
            cols: a.cols,
            ptr,
            idx,
            val,
        }
    }

    /// The 5-point Laplacian of [`laplacian`] plus s v vᵀ, v = ±1 on `nodes`
    /// (SPD still): rows whose off-diagonals of both signs far outweigh their
    /// diagonal, as beside the badly shaped cells of a random mesh.
    fn with_bad_rows(n: usize, nodes: &[usize], s: f64) -> Csr {
        let signs = (0..nodes.len())
            .map(|k| if k.is_multiple_of(2) { 1.0 } else { -1.0 })
            .collect();
        laplacian_plus_rank_ones(n, &[(nodes.to_vec(), signs)], s)
    }

    /// ρ(D_ℓ1⁻¹A) ≤ 1 with no estimate, where the global Gershgorin bound is
    /// set by a few bad rows (a patch of 3 × 3 nodes); every other row keeps
    /// the damping of a good one, and CG with the safe V-cycle converges.
    #[test]
    fn l1_smoother_is_bounded_and_damps_bad_rows_only() {
        let n = 40;
        let bad: Vec<usize> = (0..9).map(|k| (17 + k / 3) * n + 22 + k % 3).collect();
        let a = with_bad_rows(n, &bad, 50.0);
        let (dinv, global) = gershgorin(&a).unwrap();
        assert!(global > 6.0, "{global}");
        let mut l1 = vec![0.0; a.rows];
        l1_into(&a, &mut l1).unwrap();
        // 300 Lanczos steps on D_ℓ1⁻¹A converge to its ρ (from below)
        let rho_l1 = lanczos_largest(&a, &l1, 300);
        assert!(rho_l1 <= 1.0 + 1e-12 && rho_l1 > 0.9, "{rho_l1}");
        // a row far from the bad ones: d_ℓ1 = 2 a_ii, as Gershgorin's bound of 2
        let good = 5 * n + 5;
        assert!((l1[good] * 2.0 - dinv[good]).abs() < 1e-15 * dinv[good]);
        for &i in &bad {
            assert!(l1[i] < dinv[i] / 6.0, "row {i}");
        }
        let solve = |h: &mut Hierarchy| {
            let (used, err) = solve_known(&a, h);
            assert!(err < 1e-6, "error {err}");
            used
        };
        let mut h = Hierarchy::build(&a, true).unwrap();
        assert!(h.smoothers.iter().all(|s| s.rho == 1.0));
        let used = solve(&mut h);
        assert!(used <= 60, "{used} iterations");
    }

    /// The 5-point Laplacian of [`laplacian`] plus, on each triple
    /// (o, p, q) of `slivers`, s u uᵀ with u = 2 e_o − e_p − e_q: the
    /// stiffness of a sliver triangle with its obtuse angle at o (SPD still).
    /// Rows p and q then have the off-diagonal 2s against the diagonal
    /// s + 4, as beside the near-degenerate cells of a random mesh.
    fn with_slivers(n: usize, slivers: &[[usize; 3]], s: f64) -> Csr {
        let terms: Vec<(Vec<usize>, Vec<f64>)> = slivers
            .iter()
            .map(|t| (t.to_vec(), vec![2.0, -1.0, -1.0]))
            .collect();
        laplacian_plus_rank_ones(n, &terms, s)
    }

    /// z = M⁻¹ r for the smoother `s` (point rows by 1/d, blocks exactly).
    fn smoother_solve(a: &Csr, s: &Smoother, r: &[f64]) -> Vec<f64> {
        let mut z: Vec<f64> = r.iter().zip(&s.dinv).map(|(ri, di)| ri * di).collect();
        s.blocks.correct(a, &s.dinv, r, None, 1.0, &mut z);
        z
    }

    /// M_bb (row-major) of the block of `rows`, from its definition: A_bb
    /// with the off-block row sums of moduli added to its diagonal.
    fn block_matrix(a: &Csr, rows: &[u32]) -> Vec<f64> {
        let m = rows.len();
        let mut mb = vec![0.0; m * m];
        for (p, &i) in rows.iter().enumerate() {
            let (idx, val) = a.row(i as usize);
            for (j, v) in idx.iter().zip(val) {
                match rows.iter().position(|r| r == j) {
                    Some(q) => mb[p * m + q] += v,
                    None => mb[p * m + p] += v.abs(),
                }
            }
        }
        mb
    }

    /// The rows beside slivers are flagged and relaxed in blocks of the
    /// sliver's nodes; each block's inverse is M_bb's, formed here from its
    /// definition; ρ(M⁻¹A) ≤ 1 still (300 power steps on M⁻¹A, whose
    /// Rayleigh quotients xᵀAx / xᵀMx approach it from below); and CG with the
    /// safe V-cycle needs fewer iterations with the blocks than without.
    #[test]
    fn block_l1_smoother_is_bounded_and_relaxes_slivers() {
        let n = 60;
        let slivers: Vec<[usize; 3]> = (0..16)
            .map(|k| {
                let o = (6 + 3 * k) * n + 8 + (k * 13) % 44;
                [o, o - 1, o + 1]
            })
            .collect();
        let a = with_slivers(n, &slivers, 50.0);
        let mut dinv = vec![0.0; a.rows];
        let flagged = l1_into(&a, &mut dinv).unwrap();
        let mut acute: Vec<u32> = slivers
            .iter()
            .flat_map(|t| [t[1] as u32, t[2] as u32])
            .collect();
        acute.sort_unstable();
        assert_eq!(flagged, acute);
        let blocks = Blocks::find(&a, &flagged, STRENGTH_THETA).unwrap();
        assert_eq!(blocks.len(), slivers.len());
        assert_eq!(blocks.rows(), 3 * slivers.len());
        for k in 0..blocks.len() {
            let rows = &blocks.rows[blocks.start[k]..blocks.start[k + 1]];
            let mut t = slivers[k].map(|i| i as u32);
            t.sort_unstable();
            assert_eq!(rows, t);
            let mb = block_matrix(&a, rows);
            let inverse = &blocks.inverse[blocks.square[k]..blocks.square[k] + 9];
            for p in 0..3 {
                for q in 0..3 {
                    let product: f64 = (0..3).map(|r| mb[p * 3 + r] * inverse[r * 3 + q]).sum();
                    let unit = if p == q { 1.0 } else { 0.0 };
                    assert!(
                        (product - unit).abs() < 1e-12,
                        "block {k}: ({p}, {q}) {product}"
                    );
                }
            }
        }
        // the bound: power steps y = M⁻¹A x from a vector of every
        // frequency; (Ax)ᵀy / xᵀAx is a Rayleigh quotient of the matrix
        // A^{1/2} M⁻¹ A^{1/2}, similar to M⁻¹A, so it rises to ρ(M⁻¹A)
        let mut h = Hierarchy::build(&a, true).unwrap();
        assert_eq!(h.smoothers[0].blocks.len(), slivers.len());
        assert!(h.smoothers[1..].iter().all(|s| s.blocks.len() == 0));
        let mut x: Vec<f64> = (0..a.rows).map(|k| ((k * 37 % 101) as f64).sin()).collect();
        let mut ax = vec![0.0; a.rows];
        let mut quotient = 0.0;
        for _ in 0..300 {
            a.spmv(&x, &mut ax);
            let y = smoother_solve(&a, &h.smoothers[0], &ax);
            quotient = dot(&y, &ax) / dot(&x, &ax);
            let norm = dot(&y, &y).sqrt();
            x = y.iter().map(|v| v / norm).collect();
        }
        assert!(quotient <= 1.0 + 1e-12 && quotient > 0.9, "{quotient}");
        let (with, err) = solve_known(&a, &mut h);
        assert!(err < 1e-6, "error {err}");
        // the same hierarchy with the point ℓ1 smoother on the sliver rows
        h.smoothers[0].blocks = Blocks::default();
        let (without, err) = solve_known(&a, &mut h);
        assert!(err < 1e-6, "error {err}");
        assert!(
            with < without,
            "{with} iterations with blocks, {without} without"
        );
    }

    /// With more block rows than a chunk the blocks are solved in
    /// parallel: on each block M_bb z_b = r_b still, and z is the same
    /// on 1 and 3 threads.
    #[test]
    fn many_blocks_are_solved_exactly_in_parallel() {
        let n = 150;
        let slivers: Vec<[usize; 3]> = (1..n - 1)
            .flat_map(|i| (2..n - 2).step_by(4).map(move |j| i * n + j))
            .map(|o| [o, o - 1, o + 1])
            .collect();
        let a = with_slivers(n, &slivers, 50.0);
        let h = Hierarchy::build(&a, true).unwrap();
        let blocks = &h.smoothers[0].blocks;
        assert_eq!(blocks.len(), slivers.len());
        assert!(blocks.rows() > CHUNK);
        let r: Vec<f64> = (0..a.rows).map(|k| ((k * 37 % 101) as f64).sin()).collect();
        let on = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| smoother_solve(&a, &h.smoothers[0], &r))
        };
        let z = on(3);
        assert_eq!(on(1), z);
        for k in 0..blocks.len() {
            let rows = &blocks.rows[blocks.start[k]..blocks.start[k + 1]];
            let mb = block_matrix(&a, rows);
            let m = rows.len();
            for (p, &i) in rows.iter().enumerate() {
                let mz: f64 = (0..m).map(|q| mb[p * m + q] * z[rows[q] as usize]).sum();
                let want = r[i as usize];
                assert!(
                    (mz - want).abs() < 1e-12 * (1.0 + want.abs()),
                    "row {i}: {mz} against {want}"
                );
            }
        }
        // a row outside every block keeps the point ℓ1 step
        let free = (0..a.rows)
            .find(|i| !blocks.rows.contains(&(*i as u32)))
            .unwrap();
        assert_eq!(z[free], r[free] * h.smoothers[0].dinv[free]);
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

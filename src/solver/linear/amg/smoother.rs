//! The smoothers of the V-cycle: Chebyshev polynomials in D⁻¹A (damped
//! Jacobi at degree 1) with ρ estimated, or the ℓ1 smoother with its true
//! bound and, on the finest level, the block ℓ1 smoother of [`Blocks`].

use faer::linalg::solvers::DenseSolveCore;
use rayon::prelude::*;

use super::super::super::sparse::{CHUNK, Csr, add_into, split_by};
use super::super::error::LinearError;
use super::aggregate::STRENGTH_THETA;
use super::spectral::{LANCZOS_STEPS, RHO_SAFETY, lanczos_largest};

/// Degree of the Chebyshev smoother (matrix–vector products per sweep).
///
/// Degree 1 is damped Jacobi with ω = 2 / (ρ (1 + [`CHEBYSHEV_LOWER`])).
/// Measured at 10⁶ nodes (table surface, 2 cores, on the interval
/// [ρ/30, ρ] of then): degree 1 needs 7 CG iterations per solve in 0.5 s,
/// degree 2 also 7 in 0.77 s, degree 3 8 in 1.2 s; the finest level's
/// matrix passes dominate, so the cheapest smoother wins.
pub(crate) const CHEBYSHEV_DEGREE: usize = 1;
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
pub(crate) const CHEBYSHEV_LOWER: f64 = 0.2;

/// Smoother data of one level's operator.
pub(super) struct Smoother {
    /// 1/a_ii, or 1/d_ℓ1 on a safe hierarchy (on every row, the block rows
    /// too: the prolongator's smoothing takes the point ℓ1 smoother).
    pub(super) dinv: Vec<f64>,
    pub(super) rho: f64,
    /// The Gershgorin bound when ρ was estimated.
    bound: f64,
    /// Rows relaxed together (the finest level of a safe hierarchy only).
    pub(super) blocks: Blocks,
}

impl Smoother {
    /// This smoother for the current matrix `a` of its level, in one pass
    /// over it: the diagonal anew and ρ scaled by the change of the
    /// Gershgorin bound, or with `safe` the ℓ1 diagonal and the [`Blocks`]
    /// of the rows flagged now.
    pub(super) fn update(&mut self, a: &Csr, safe: bool) -> Result<(), LinearError> {
        if safe {
            let flagged = l1_into(a, &mut self.dinv)?;
            self.blocks = Blocks::find(a, &flagged, STRENGTH_THETA)?;
            return Ok(());
        }
        let bound = gershgorin_into(a, &mut self.dinv)?;
        self.set_bound(bound);
        Ok(())
    }

    /// The Gershgorin bound of the current matrix, whose diagonal is in
    /// `dinv`: ρ follows it.
    pub(super) fn set_bound(&mut self, bound: f64) {
        self.rho = (self.rho * bound / self.bound).min(bound);
        self.bound = bound;
    }
}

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
pub(super) fn jacobi_bound(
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

/// 1/a_ii and a Gershgorin bound max_i Σ_j |a_ij| / a_ii of ρ(D⁻¹A).
/// A non-positive or non-finite diagonal means K is not SPD.
pub(super) fn gershgorin(a: &Csr) -> Result<(Vec<f64>, f64), LinearError> {
    let mut dinv = vec![0.0; a.rows];
    let rho = gershgorin_into(a, &mut dinv)?;
    Ok((dinv, rho))
}

/// [`gershgorin`] into `dinv` (length `a.rows`): one parallel pass over the
/// rows that finds each diagonal, its reciprocal and the row's bound, so a
/// Picard iteration's refreshed smoother reads the matrix once and allocates
/// nothing.
pub(super) fn gershgorin_into(a: &Csr, dinv: &mut [f64]) -> Result<f64, LinearError> {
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
pub(super) fn l1_into(a: &Csr, dinv: &mut [f64]) -> Result<Vec<u32>, LinearError> {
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
pub(crate) const BLOCK_MAX: usize = 16;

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
pub(super) struct Blocks {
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
    pub(super) fn find(a: &Csr, flagged: &[u32], theta: f64) -> Result<Blocks, LinearError> {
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
    pub(super) fn len(&self) -> usize {
        self.start.len().saturating_sub(1)
    }

    /// Rows in all blocks.
    pub(super) fn rows(&self) -> usize {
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
pub(crate) fn merge_bounds(
    (r1, b1): (f64, Option<usize>),
    (r2, b2): (f64, Option<usize>),
) -> (f64, Option<usize>) {
    (r1.max(r2), b1.into_iter().chain(b2).min())
}

/// The bound of a whole Gershgorin pass, or why the matrix is not SPD.
pub(crate) fn bound_verdict(rho: f64, bad: Option<usize>) -> Result<f64, LinearError> {
    match bad {
        Some(pivot) => Err(LinearError::NotPositiveDefinite { pivot }),
        None if !rho.is_finite() => Err(LinearError::NotPositiveDefinite { pivot: 0 }),
        None => Ok(rho),
    }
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
pub(super) fn pre_smooth(a: &Csr, s: &Smoother, b: &[f64], x: &mut [f64], d: &mut [f64]) {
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
pub(super) fn post_smooth(
    a: &Csr,
    s: &Smoother,
    b: &[f64],
    x: &mut [f64],
    d: &mut [f64],
    out: &mut [f64],
) {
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

#[cfg(test)]
mod tests {
    use super::super::super::super::sparse::dot;
    use super::super::Hierarchy;
    use super::super::test_matrices::*;
    use super::*;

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
}

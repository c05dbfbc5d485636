//! Preconditioned conjugate gradients on an SPD system: one column with a
//! preconditioner of [`Preconditioner`] (the multigrid V-cycle), or several
//! columns in lockstep (a Cholesky factor of an earlier matrix).

use rayon::prelude::*;

use super::super::sparse::{CHUNK, Csr, dot};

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
pub(crate) const NESTED_START_ABOVE: f64 = 100.0;

/// z ≈ A⁻¹ r for CG: a symmetric positive definite operator.
pub(crate) trait Preconditioner {
    /// z = B r.
    fn apply(&mut self, a: &Csr, r: &[f64], z: &mut [f64]);
    /// e ≈ A⁻¹ r for a residual whose error is smooth (a start of CG's own
    /// better than zero, taken as [`Start::MayNest`] allows).
    fn nested_start(&mut self, a: &Csr, r: &[f64], e: &mut [f64]);
}

/// The residual, preconditioned residual, direction and A × direction of
/// [`pcg`] and [`pcg_columns`]. Their contents do not outlive a solve, so
/// one set serves every system of a run in turn.
#[derive(Default)]
pub(crate) struct CgWork {
    r: Vec<f64>,
    z: Vec<f64>,
    p: Vec<f64>,
    q: Vec<f64>,
}

impl CgWork {
    /// Sizes the vectors for `n` unknowns.
    fn fit(&mut self, n: usize) {
        for v in [&mut self.r, &mut self.z, &mut self.p, &mut self.q] {
            v.resize(n, 0.0);
        }
    }
}

/// Why a preconditioned CG solve stopped without a solution.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum CgFailure {
    /// pᵀAp ≤ 0 or not finite: K or the preconditioner is not SPD.
    Breakdown { iteration: usize },
    /// The residual did not reach the target in the allowed iterations.
    NotConverged { iterations: usize, residual: f64 },
}

/// How [`pcg`] treats its start x.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Start {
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
pub(crate) struct CgStop {
    pub(crate) absolute: f64,
    /// 0 for a solve to `absolute` alone; else the forcing term of an
    /// inexact Picard step (see [`super::multigrid::MG_FORCING`]).
    pub(crate) forcing: f64,
    pub(crate) max_iterations: usize,
}

/// Conjugate gradients on A x = b preconditioned by one V-cycle of `h`, from
/// the warm start `x`, until `stop` says. Returns the iterations used (the
/// nested-iteration start, when `start` allows it and it is taken, is not
/// one of them). `(b, r0)`: the right-hand side and, when the caller formed
/// it in a pass of its own, the start's residual b − A x (else it is formed
/// here); `stop`'s forcing term is relative to that residual.
pub(crate) fn pcg(
    a: &Csr,
    m: &mut impl Preconditioner,
    work: &mut CgWork,
    (b, r0): (&[f64], Option<&[f64]>),
    (x, start): (&mut [f64], Start),
    stop: CgStop,
) -> Result<usize, CgFailure> {
    work.fit(a.rows);
    let CgWork { r, z, p, q } = work;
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
        m.nested_start(a, r, z);
        a.spmv(z, q);
        norm = cg_update(x, r, (z, q), 1.0);
        if norm <= target {
            return Ok(0);
        }
    }
    m.apply(a, r, z);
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
        m.apply(a, r, z);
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

/// Conjugate gradients on the columns of A X = B in lockstep (one product
/// with A and one preconditioner application for all columns an
/// iteration), preconditioned by `precondition` (applied in place to every
/// column of its argument), from `x` (in/out, column-major). `(b, r0)`: the
/// right-hand sides and, when the caller formed it, the start's residual
/// B − A X. A column ends at ‖r‖ ≤ `rtol` ‖b‖. Returns the iterations used,
/// or None when a column broke down (pᵀAp ≤ 0 or NaN) or `max_iterations`
/// did not suffice.
pub(crate) fn pcg_columns(
    a: &Csr,
    (b, r0): (&[f64], Option<&[f64]>),
    x: &mut [f64],
    (rtol, max_iterations): (f64, usize),
    work: &mut CgWork,
    mut precondition: impl FnMut(&mut [f64]),
) -> Option<usize> {
    let m = a.rows;
    let k = b.len() / m;
    let CgWork { r, z, p, q } = work;
    let col = |c: usize| c * m..(c + 1) * m;
    // every vector is written whole before it is read
    r.resize(m * k, 0.0);
    match r0 {
        Some(r0) => r.copy_from_slice(r0),
        None => {
            for c in 0..k {
                a.residual(&b[col(c)], &x[col(c)], &mut r[col(c)]);
            }
        }
    }
    let target: Vec<f64> = (0..k)
        .map(|c| rtol * dot(&b[col(c)], &b[col(c)]).sqrt())
        .collect();
    let mut done: Vec<bool> = (0..k)
        .map(|c| dot(&r[col(c)], &r[col(c)]).sqrt() <= target[c])
        .collect();
    if done.iter().all(|d| *d) {
        return Some(0);
    }
    z.clear();
    z.extend_from_slice(r);
    precondition(z);
    p.clear();
    p.extend_from_slice(z);
    let mut rz: Vec<f64> = (0..k).map(|c| dot(&r[col(c)], &z[col(c)])).collect();
    q.resize(m * k, 0.0);
    let mut used = 0;
    loop {
        if used == max_iterations {
            return None;
        }
        used += 1;
        for (pk, qk) in p.chunks_exact(m).zip(q.chunks_exact_mut(m)) {
            a.spmv(pk, qk);
        }
        for c in 0..k {
            if done[c] {
                continue;
            }
            let pq = dot(&p[col(c)], &q[col(c)]);
            if pq.is_nan() || pq <= 0.0 {
                return None;
            }
            let alpha = rz[c] / pq;
            x[col(c)]
                .par_iter_mut()
                .zip(&p[col(c)])
                .for_each(|(xi, pi)| *xi += alpha * pi);
            r[col(c)]
                .par_iter_mut()
                .zip(&q[col(c)])
                .for_each(|(ri, qi)| *ri -= alpha * qi);
            if dot(&r[col(c)], &r[col(c)]).sqrt() <= target[c] {
                done[c] = true;
            }
        }
        if done.iter().all(|d| *d) {
            // converged: no preconditioner application for a next direction
            return Some(used);
        }
        z.copy_from_slice(r);
        precondition(z);
        for c in 0..k {
            if done[c] {
                continue;
            }
            let rz_new = dot(&r[col(c)], &z[col(c)]);
            let beta = rz_new / rz[c];
            rz[c] = rz_new;
            p[col(c)]
                .par_iter_mut()
                .zip(&z[col(c)])
                .for_each(|(pi, zi)| *pi = zi + beta * *pi);
        }
    }
}

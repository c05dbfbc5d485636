//! Estimates of the spectral radius ρ(D⁻¹A) that the smoothers are set up
//! with: a few Lanczos steps in the D inner product.

use rayon::prelude::*;

use super::super::super::sparse::{CHUNK, RowDot};

/// Lanczos steps on D⁻¹A for its spectral radius.
pub(crate) const LANCZOS_STEPS: usize = 10;
/// Safety factor on the Lanczos estimate (a lower bound).
pub(crate) const RHO_SAFETY: f64 = 1.1;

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
pub(crate) fn lanczos_estimate(m: &impl RowDot, dinv: &[f64]) -> f64 {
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
pub(crate) fn lanczos_largest(a: &impl RowDot, dinv: &[f64], steps: usize) -> f64 {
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
pub(super) fn tridiagonal_largest(alpha: &[f64], beta: &[f64]) -> f64 {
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

#[cfg(test)]
mod tests {
    use super::*;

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
}

//! Test matrices with known spectra and CG on them, for the hierarchy's tests.

use super::super::super::sparse::{Csr, dot};
use super::super::pcg::{CgFailure, CgStop, CgWork, Start, pcg};
use super::{CycleWork, Hierarchy, VCycle};

/// [`pcg`] with a workspace of its own.
pub(super) fn pcg_fresh(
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
    let mut work = CycleWork::default();
    pcg(
        a,
        &mut VCycle::new(h, &mut work),
        &mut CgWork::default(),
        (b, None),
        (x, Start::AsGiven),
        stop,
    )
}

/// CG to 1e-10 ‖b‖ from zero on A x = A x*, for a fixed x* of every
/// frequency: the iterations used and the largest error against x*.
pub(super) fn solve_known(a: &Csr, h: &mut Hierarchy) -> (usize, f64) {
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
pub(super) fn laplacian(n: usize, eps: f64) -> Csr {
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

/// The 5-point Laplacian of [`laplacian`] (n × n) plus s u uᵀ for each
/// (nodes, u) of `terms`, u given on its nodes: SPD still.
pub(super) fn laplacian_plus_rank_ones(n: usize, terms: &[(Vec<usize>, Vec<f64>)], s: f64) -> Csr {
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
pub(super) fn with_bad_rows(n: usize, nodes: &[usize], s: f64) -> Csr {
    let signs = (0..nodes.len())
        .map(|k| if k.is_multiple_of(2) { 1.0 } else { -1.0 })
        .collect();
    laplacian_plus_rank_ones(n, &[(nodes.to_vec(), signs)], s)
}

/// The 5-point Laplacian of [`laplacian`] plus, on each triple
/// (o, p, q) of `slivers`, s u uᵀ with u = 2 e_o − e_p − e_q: the
/// stiffness of a sliver triangle with its obtuse angle at o (SPD still).
/// Rows p and q then have the off-diagonal 2s against the diagonal
/// s + 4, as beside the near-degenerate cells of a random mesh.
pub(super) fn with_slivers(n: usize, slivers: &[[usize; 3]], s: f64) -> Csr {
    let terms: Vec<(Vec<usize>, Vec<f64>)> = slivers
        .iter()
        .map(|t| (t.to_vec(), vec![2.0, -1.0, -1.0]))
        .collect();
    laplacian_plus_rank_ones(n, &terms, s)
}

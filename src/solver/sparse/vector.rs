//! Kernels on dense vectors, split into fixed chunks: a sum over chunks
//! added in order is the same for any number of threads.

use rayon::prelude::*;

/// Rows per parallel task: large enough that rayon's overhead vanishes,
/// fixed so that chunked sums do not depend on the thread count.
pub(crate) const CHUNK: usize = 4096;

/// Σ x_i y_i over fixed-size chunks added in order: the same result for any
/// number of threads.
pub(crate) fn dot(x: &[f64], y: &[f64]) -> f64 {
    x.par_chunks(CHUNK)
        .zip(y.par_chunks(CHUNK))
        .map(|(a, b)| a.iter().zip(b).map(|(p, q)| p * q).sum::<f64>())
        .collect::<Vec<f64>>()
        .iter()
        .sum()
}

/// x += d.
pub(crate) fn add_into(x: &mut [f64], d: &[f64]) {
    x.par_iter_mut()
        .zip(d.par_iter())
        .with_min_len(CHUNK)
        .for_each(|(xi, di)| *xi += di);
}

/// `v` cut at the offsets `at` (from `at[0]` to the last, increasing), each
/// piece with the offset it starts at.
pub(crate) fn split_by<'a, T>(mut v: &'a mut [T], at: &[usize]) -> Vec<(usize, &'a mut [T])> {
    let mut pieces = Vec::with_capacity(at.len().saturating_sub(1));
    v = &mut v[at[0]..];
    for w in at.windows(2) {
        let (piece, rest) = v.split_at_mut(w[1] - w[0]);
        pieces.push((w[0], piece));
        v = rest;
    }
    pieces
}

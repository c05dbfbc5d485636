//! The compressed-row matrix and its row kernels.

use rayon::prelude::*;

use super::vector::CHUNK;

/// A sparse matrix in compressed rows, columns sorted within each row.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct Csr {
    pub(crate) rows: usize,
    pub(crate) cols: usize,
    /// Row starts: the entries of row i are `ptr[i]..ptr[i + 1]`.
    pub(crate) ptr: Vec<usize>,
    pub(crate) idx: Vec<u32>,
    pub(crate) val: Vec<f64>,
}

impl Csr {
    pub(crate) fn nnz(&self) -> usize {
        self.idx.len()
    }

    #[inline]
    pub(crate) fn row(&self, i: usize) -> (&[u32], &[f64]) {
        let r = self.ptr[i]..self.ptr[i + 1];
        (&self.idx[r.clone()], &self.val[r])
    }

    /// Row i of A times x.
    #[inline]
    pub(crate) fn row_dot(&self, i: usize, x: &[f64]) -> f64 {
        let (idx, val) = self.row(i);
        idx.iter().zip(val).map(|(&j, &a)| a * x[j as usize]).sum()
    }

    /// y = A x.
    pub(crate) fn spmv(&self, x: &[f64], y: &mut [f64]) {
        y.par_chunks_mut(CHUNK).enumerate().for_each(|(c, ys)| {
            for (k, yi) in ys.iter_mut().enumerate() {
                *yi = self.row_dot(c * CHUNK + k, x);
            }
        });
    }

    /// y = A x, and returns xᵀy summed by the chunks of [`dot`] (so the
    /// same to the bit as `dot(x, y)` after [`Csr::spmv`]), in one pass.
    pub(crate) fn spmv_dot(&self, x: &[f64], y: &mut [f64]) -> f64 {
        y.par_chunks_mut(CHUNK)
            .enumerate()
            .map(|(c, ys)| {
                let mut sum = 0.0;
                for (k, yi) in ys.iter_mut().enumerate() {
                    let i = c * CHUNK + k;
                    *yi = self.row_dot(i, x);
                    sum += x[i] * *yi;
                }
                sum
            })
            .collect::<Vec<f64>>()
            .iter()
            .sum()
    }

    /// r = b − A x.
    pub(crate) fn residual(&self, b: &[f64], x: &[f64], r: &mut [f64]) {
        r.par_chunks_mut(CHUNK).enumerate().for_each(|(c, rs)| {
            for (k, ri) in rs.iter_mut().enumerate() {
                let i = c * CHUNK + k;
                *ri = b[i] - self.row_dot(i, x);
            }
        });
    }

    /// a_ii (zero where row i has no diagonal entry).
    pub(crate) fn diagonal_entry(&self, i: usize) -> f64 {
        let (idx, val) = self.row(i);
        idx.binary_search(&(i as u32)).map_or(0.0, |p| val[p])
    }

    /// The diagonal (zero where a row has no diagonal entry).
    pub(crate) fn diagonal(&self) -> Vec<f64> {
        (0..self.rows)
            .into_par_iter()
            .with_min_len(CHUNK)
            .map(|i| self.diagonal_entry(i))
            .collect()
    }
}

/// The rows of a symmetric matrix, as the Lanczos estimate of ρ(D⁻¹A) reads them: a
/// [`Csr`], or K in the assembly's own storage.
pub(crate) trait RowDot: Sync {
    /// Rows (and columns).
    fn rows(&self) -> usize;
    /// Row i times x, its terms summed in column order.
    fn row_dot(&self, i: usize, x: &[f64]) -> f64;
}

impl RowDot for Csr {
    fn rows(&self) -> usize {
        self.rows
    }

    #[inline]
    fn row_dot(&self, i: usize, x: &[f64]) -> f64 {
        Csr::row_dot(self, i, x)
    }
}

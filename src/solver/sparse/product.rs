//! Products of compressed-row matrices: the transpose, A B, and the
//! Galerkin product R A P of the multigrid hierarchy. Each output row is
//! summed from its own terms in an order that depends on the row alone, and
//! rows are built in parallel by fixed chunks: the result is the same for
//! any number of threads.

use rayon::prelude::*;

use super::csr::Csr;
use super::vector::{CHUNK, split_by};

impl Csr {
    /// The transpose, columns sorted.
    ///
    /// In parallel by ranges of the output's rows (this matrix's columns),
    /// one range a thread: each reads every entry and keeps those of its
    /// range, so it alone writes its part of the output, and the result is
    /// the same for any number of threads. The reads are sequential and
    /// cheap beside the scattered writes, which the ranges share out.
    pub(crate) fn transpose(&self) -> Csr {
        let parts = rayon::current_num_threads()
            .min(self.cols.div_ceil(CHUNK))
            .max(1);
        let bounds: Vec<usize> = (0..=parts).map(|k| k * self.cols / parts).collect();
        // each range's row lengths, ptr[j + 1] = the entries of column j
        let mut ptr = vec![0usize; self.cols + 1];
        split_by(&mut ptr[1..], &bounds)
            .into_par_iter()
            .for_each(|(lo, counts)| {
                let hi = lo + counts.len();
                for &j in &self.idx {
                    let j = j as usize;
                    if (lo..hi).contains(&j) {
                        counts[j - lo] += 1;
                    }
                }
            });
        for j in 0..self.cols {
            ptr[j + 1] += ptr[j];
        }
        let mut idx = vec![0u32; self.nnz()];
        let mut val = vec![0.0; self.nnz()];
        let starts: Vec<usize> = bounds.iter().map(|&b| ptr[b]).collect();
        split_by(&mut idx, &starts)
            .into_par_iter()
            .zip(split_by(&mut val, &starts))
            .zip(bounds.par_windows(2))
            .for_each(|(((base, idx), (_, val)), range)| {
                let (lo, hi) = (range[0], range[1]);
                let mut fill: Vec<usize> = ptr[lo..hi].iter().map(|&p| p - base).collect();
                for i in 0..self.rows {
                    let (ri, rv) = self.row(i);
                    for (&j, &a) in ri.iter().zip(rv) {
                        let j = j as usize;
                        if (lo..hi).contains(&j) {
                            let p = &mut fill[j - lo];
                            idx[*p] = i as u32;
                            val[*p] = a;
                            *p += 1;
                        }
                    }
                }
            });
        Csr {
            rows: self.cols,
            cols: self.rows,
            ptr,
            idx,
            val,
        }
    }

    /// C = A B (Gustavson's row-by-row product, rows in parallel): the
    /// Galerkin product's test oracle.
    #[cfg(test)]
    pub(crate) fn multiply(&self, b: &Csr) -> Csr {
        assert_eq!(self.cols, b.rows);
        build_rows(
            self.rows,
            b.cols,
            || RowAcc::new(b.cols),
            |i, acc| {
                let (ai, av) = self.row(i);
                for (&k, &a) in ai.iter().zip(av) {
                    let (bi, bv) = b.row(k as usize);
                    for (&j, &bb) in bi.iter().zip(bv) {
                        acc.add(j, a * bb);
                    }
                }
            },
        )
    }
}

/// Where the terms of one row of a sparse product are summed (each
/// accumulator's `add` adds a column's terms in the order they come,
/// starting from +0, so the same bits whichever accumulator sums them):
/// [`RowSum::finish`] hands the row's entries over in increasing column
/// order and starts the next row.
trait RowSum {
    /// Appends the row's entries to `idx` and `val`; returns how many.
    fn finish(&mut self, idx: &mut Vec<u32>, val: &mut Vec<f64>) -> usize;
}

/// A dense accumulator for one row of a sparse product: the columns touched
/// in order of first touch, and each column's sum beside whether it is
/// touched (one cache line for both: the Galerkin product at 10⁶ nodes,
/// 242 → 223 ms, medians of 8, against two vectors). For rows of many
/// terms in few columns.
struct RowAcc {
    slot: Vec<(f64, bool)>,
    cols: Vec<u32>,
}

impl RowAcc {
    fn new(cols: usize) -> Self {
        RowAcc {
            slot: vec![(0.0, false); cols],
            cols: Vec::new(),
        }
    }
}

impl RowAcc {
    #[inline]
    fn add(&mut self, j: u32, v: f64) {
        let s = &mut self.slot[j as usize];
        if !s.1 {
            s.1 = true;
            self.cols.push(j);
        }
        s.0 += v;
    }
}

impl RowSum for RowAcc {
    fn finish(&mut self, idx: &mut Vec<u32>, val: &mut Vec<f64>) -> usize {
        self.cols.sort_unstable();
        for &j in &self.cols {
            idx.push(j);
            let s = &mut self.slot[j as usize];
            val.push(s.0);
            *s = (0.0, false);
        }
        let len = self.cols.len();
        self.cols.clear();
        len
    }
}

/// The entries of one short row in order of first touch, found by a linear
/// search: for rows of few terms (the prolongator's, one term per entry of
/// A's row), where a dense accumulator as wide as the product costs a cache
/// miss a term and a sort of its columns.
#[derive(Default)]
pub(crate) struct ShortRow(Vec<(u32, f64)>);

impl ShortRow {
    /// Adds v to column j's sum.
    #[inline]
    pub(crate) fn add(&mut self, j: u32, v: f64) {
        match self.0.iter_mut().find(|e| e.0 == j) {
            Some(e) => e.1 += v,
            None => self.0.push((j, 0.0 + v)),
        }
    }
}

impl RowSum for ShortRow {
    fn finish(&mut self, idx: &mut Vec<u32>, val: &mut Vec<f64>) -> usize {
        // few entries, nearly in order: an insertion sort
        let e = &mut self.0;
        for k in 1..e.len() {
            let mut m = k;
            while m > 0 && e[m - 1].0 > e[m].0 {
                e.swap(m - 1, m);
                m -= 1;
            }
        }
        idx.extend(e.iter().map(|e| e.0));
        val.extend(e.iter().map(|e| e.1));
        let len = e.len();
        e.clear();
        len
    }
}

/// A sparse matrix built row by row: `row(i, acc)` adds the terms of row i
/// into `acc` (in an order that depends on i alone). Rows are built in
/// parallel by fixed chunks, each with its own accumulator made by
/// `make_acc`, then joined in order, so the result is the same for any
/// number of threads; columns are sorted within each row.
fn build_rows<A, F>(rows: usize, cols: usize, make_acc: impl Fn() -> A + Sync + Send, row: F) -> Csr
where
    A: RowSum,
    F: Fn(usize, &mut A) + Sync,
{
    let chunks: Vec<(Vec<usize>, Vec<u32>, Vec<f64>)> = (0..rows.div_ceil(CHUNK))
        .into_par_iter()
        // one accumulator a task, not a chunk: a dense one is as wide as the
        // product (at 10⁶ nodes the Galerkin product's is 1.8 MB, which was
        // zeroed for each of 245 chunks), and every row leaves it empty again
        .map_init(make_acc, |acc, c| {
            let range = c * CHUNK..((c + 1) * CHUNK).min(rows);
            let mut lens = Vec::with_capacity(range.len());
            let (mut idx, mut val) = (Vec::new(), Vec::new());
            for i in range {
                row(i, acc);
                lens.push(acc.finish(&mut idx, &mut val));
            }
            (lens, idx, val)
        })
        .collect();
    let mut ptr = Vec::with_capacity(rows + 1);
    ptr.push(0);
    for (lens, ..) in &chunks {
        for l in lens {
            ptr.push(ptr.last().unwrap() + l);
        }
    }
    // the chunks' entries copied to their places in parallel (at 10⁶ nodes
    // the prolongator's are 30 MB, which one thread copied, and faulted in)
    let nnz = ptr[rows];
    let starts: Vec<usize> = (0..=chunks.len())
        .map(|c| ptr[(c * CHUNK).min(rows)])
        .collect();
    let (mut idx, mut val) = (vec![0u32; nnz], vec![0.0; nnz]);
    split_by(&mut idx, &starts)
        .into_par_iter()
        .zip(split_by(&mut val, &starts))
        .zip(&chunks)
        .for_each(|(((_, idx), (_, val)), (_, ci, cv))| {
            idx.copy_from_slice(ci);
            val.copy_from_slice(cv);
        });
    Csr {
        rows,
        cols,
        ptr,
        idx,
        val,
    }
}

/// A sparse matrix of short rows (a few terms each, as the prolongator's),
/// built row by row as by [`build_rows`] with a [`ShortRow`] accumulator.
pub(crate) fn from_short_rows<F>(rows: usize, cols: usize, row: F) -> Csr
where
    F: Fn(usize, &mut ShortRow) + Sync,
{
    build_rows(rows, cols, ShortRow::default, row)
}

/// Row I of R A, a sparse vector over the fine unknowns: its entries in
/// order of first touch, and where each one is in that list (`NONE` for
/// the columns not touched).
struct SparseRow {
    at: Vec<u32>,
    entries: Vec<(u32, f64)>,
}

impl SparseRow {
    const NONE: u32 = u32::MAX;

    fn new(cols: usize) -> Self {
        SparseRow {
            at: vec![Self::NONE; cols],
            entries: Vec::new(),
        }
    }

    #[inline]
    fn add(&mut self, j: u32, v: f64) {
        let k = &mut self.at[j as usize];
        if *k == Self::NONE {
            *k = self.entries.len() as u32;
            self.entries.push((j, 0.0 + v));
        } else {
            self.entries[*k as usize].1 += v;
        }
    }
}

/// The two accumulators of a [`galerkin`] row: R A's, then R A P's.
struct GalerkinAcc {
    ra: SparseRow,
    rap: RowAcc,
}

impl RowSum for GalerkinAcc {
    fn finish(&mut self, idx: &mut Vec<u32>, val: &mut Vec<f64>) -> usize {
        self.rap.finish(idx, val)
    }
}

/// The Galerkin product R A P, row by row without forming A P: row I of
/// R A first, t_j = Σ_i R_Ii a_ij over the fine rows i of R's row I, then
/// Σ_j t_j P_jJ. Each fine j is reached from several i of the aggregate's
/// neighbourhood, so this reads P's row j once a coarse row instead of once
/// an (i, j) pair: on the finest level at 10⁶ nodes (table surface),
/// 2.5 × 10⁷ terms into R A and 1.3 × 10⁷ into R A P, against 6.9 × 10⁷
/// into R A P, and 140 ms against 200 ms on 2 cores (3 runs each, side by
/// side in one process).
pub(crate) fn galerkin(r: &Csr, a: &Csr, p: &Csr) -> Csr {
    build_rows(
        r.rows,
        p.cols,
        || GalerkinAcc {
            ra: SparseRow::new(a.cols),
            rap: RowAcc::new(p.cols),
        },
        |ci, acc| {
            let (ri, rv) = r.row(ci);
            for (&i, &w) in ri.iter().zip(rv) {
                let (ai, av) = a.row(i as usize);
                for (&j, &v) in ai.iter().zip(av) {
                    acc.ra.add(j, w * v);
                }
            }
            let GalerkinAcc { ra, rap } = acc;
            for &(j, t) in &ra.entries {
                ra.at[j as usize] = SparseRow::NONE;
                let (pi, pv) = p.row(j as usize);
                for (&cj, &q) in pi.iter().zip(pv) {
                    rap.add(cj, t * q);
                }
            }
            ra.entries.clear();
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The transpose by ranges of columns is the entry-by-entry one, the
    /// same for any number of threads (and so of ranges), and undoes itself.
    #[test]
    fn transpose_moves_every_entry_and_undoes_itself() {
        // 3000 × 10 000, about 7 entries a row, some rows and columns empty
        let (rows, cols) = (3000usize, 10_000usize);
        let mut ptr = vec![0];
        let (mut idx, mut val) = (vec![], vec![]);
        for i in 0..rows {
            let mut row: Vec<u32> = (0..(i * 7 % 15))
                .map(|k| ((i * 7919 + k * 104_729) % cols) as u32)
                .collect();
            row.sort_unstable();
            row.dedup();
            for &j in &row {
                idx.push(j);
                val.push(i as f64 + j as f64 / 16_384.0);
            }
            ptr.push(idx.len());
        }
        let a = Csr {
            rows,
            cols,
            ptr,
            idx,
            val,
        };
        let on = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| a.transpose())
        };
        let t = on(3);
        assert_eq!((t.rows, t.cols, t.nnz()), (cols, rows, a.nnz()));
        for i in 0..rows {
            let (ri, rv) = a.row(i);
            for (&j, &v) in ri.iter().zip(rv) {
                let (ti, tv) = t.row(j as usize);
                let p = ti.binary_search(&(i as u32)).expect("entry moved");
                assert_eq!(tv[p], v);
            }
        }
        assert!((0..cols).all(|j| t.row(j).0.windows(2).all(|w| w[0] < w[1])));
        assert_eq!(on(1), t);
        assert_eq!(on(2), t);
        assert_eq!(on(3).transpose(), a);
    }
}

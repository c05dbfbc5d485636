//! Aggregation of the strong-connection graph and the smoothed prolongator
//! (steps 1 to 4 of the method in [`super`]).

use super::super::super::sparse::{Csr, from_short_rows};

/// Strength threshold on the finest level (halved on every coarser level).
pub(crate) const STRENGTH_THETA: f64 = 0.08;

/// Aggregates of the strong-connection graph (see the module doc); returns
/// each node's aggregate and the number of aggregates.
pub(super) fn aggregate(a: &Csr, theta: f64) -> (Vec<u32>, usize) {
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
pub(super) fn prolongator(a: &Csr, agg: &[u32], count: usize, dinv: &[f64], rho: f64) -> Csr {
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

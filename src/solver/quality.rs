//! Mesh quality on the surface.
//!
//! The paper's metric (Tables 1 and 2, METHOD.md "Quality metric"): for every
//! corner of every cell, the angle between the two straight 3-D edges
//! x(neighbour) − x(corner) meeting there; a quad corner deviates by
//! |θ − 90°|, a triangle corner by |θ − 60°|; mean and (population) standard
//! deviation over all corners. Alongside: min and max corner angle, aspect
//! ratio (longest over shortest 3-D edge of a cell), scaled Jacobian (the
//! smallest signed sine of a corner angle, divided by sin 60° for triangles,
//! so that the ideal cell scores 1 and a folded one ≤ 0), and the folded-cell
//! count in (u, v).
//!
//! Sums run over fixed-size chunks added in order, so results do not depend on
//! the number of threads.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::mesh::{Cell, signed_area};
use super::surface::Surface;
use super::trig::acos_lanes;
use super::vec3::{dot, norm, sub};

/// Cells per chunk of the deterministic parallel sums.
const CHUNK: usize = 4096;

/// Summary of a mesh's quality.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct QualitySummary {
    /// Mean deviation from orthogonality (quads vs 90°, triangles vs 60°), degrees.
    pub mean_deviation_deg: f64,
    /// Population standard deviation of the same, degrees.
    pub std_deviation_deg: f64,
    pub max_deviation_deg: f64,
    pub min_angle_deg: f64,
    pub max_angle_deg: f64,
    /// Cells with a non-positive corner triangle in (u, v).
    pub folded_cells: usize,
    /// Corners with a zero-length edge (left out of the angle statistics).
    pub degenerate_corners: usize,
    pub corners: usize,
    pub aspect_ratio_max: f64,
    pub aspect_ratio_mean: f64,
    pub scaled_jacobian_min: f64,
    pub scaled_jacobian_mean: f64,
    pub nodes: usize,
    pub triangles: usize,
    pub quads: usize,
}

/// Quality of one cell, for colouring and inspection.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CellQuality {
    pub mean_deviation_deg: f64,
    pub max_deviation_deg: f64,
    pub min_angle_deg: f64,
    pub max_angle_deg: f64,
    pub aspect_ratio: f64,
    pub scaled_jacobian: f64,
    pub folded: bool,
}

/// x(u, v) of every node.
pub fn positions(surface: &dyn Surface, uv: &[[f64; 2]]) -> Vec<[f64; 3]> {
    let mut out = Vec::new();
    positions_into(surface, uv, &mut out);
    out
}

/// x(u, v) of every node into a reused buffer.
pub fn positions_into(surface: &dyn Surface, uv: &[[f64; 2]], out: &mut Vec<[f64; 3]>) {
    out.resize(uv.len(), [0.0; 3]);
    out.par_chunks_mut(CHUNK)
        .zip(uv.par_chunks(CHUNK))
        .for_each(|(o, p)| surface.positions(p, o));
}

/// The arc cosine of every corner angle: musl's (the `libm` crate), within
/// 1 ulp like glibc's but about a fifth faster on these arguments (no
/// rounding-mode save and restore). The per-iteration quality takes one a
/// corner, 20 000 an iteration at 101 × 51, a cell's corners at once
/// through [`acos_lanes`], the same bits without the branches.
#[inline]
fn acos(x: f64) -> f64 {
    libm::acos(x)
}

/// Angle at corner p between the straight edges to q and r, degrees; `None`
/// for a zero-length edge.
#[inline]
pub fn corner_angle_deg(p: [f64; 3], q: [f64; 3], r: [f64; 3]) -> Option<f64> {
    let (e1, e2) = (sub(q, p), sub(r, p));
    let (n1, n2) = (norm(e1), norm(e2));
    if n1 == 0.0 || n2 == 0.0 {
        return None;
    }
    let c = (e1[0] * e2[0] + e1[1] * e2[1] + e1[2] * e2[2]) / (n1 * n2);
    Some(acos(c.clamp(-1.0, 1.0)).to_degrees())
}

/// The corner angles of a cell in degrees, in the order of
/// [`Cell::for_each_corner`], and how many there are (`None` at a corner
/// with a zero-length edge). The values of [`corner_angle_deg`], bit for
/// bit, with each edge formed and measured once rather than once for each
/// of the two corners it bounds: corner k sees edge k (to the next node) and
/// edge k − 1 reversed, and reversing an edge only flips signs. The arc
/// cosines of a cell's corners are taken together (`trig::acos_lanes`).
#[inline]
pub fn corner_angles_deg(cell: &Cell, xyz: &[[f64; 3]]) -> ([Option<f64>; 4], usize) {
    match cell {
        Cell::Tri(n) => {
            let [a, b, c] = angles_of(n, xyz);
            ([a, b, c, None], 3)
        }
        Cell::Quad(n) => (angles_of(n, xyz), 4),
    }
}

#[inline]
fn angles_of<const K: usize>(nodes: &[usize; K], xyz: &[[f64; 3]]) -> [Option<f64>; K] {
    let x: [[f64; 3]; K] = std::array::from_fn(|k| xyz[nodes[k]]);
    let edge: [[f64; 3]; K] = std::array::from_fn(|k| sub(x[(k + 1) % K], x[k]));
    let len: [f64; K] = std::array::from_fn(|k| norm(edge[k]));
    let prev = |k: usize| (k + K - 1) % K;
    let cosine: [f64; K] = std::array::from_fn(|k| {
        let c = -dot(edge[k], edge[prev(k)]) / (len[k] * len[prev(k)]);
        c.clamp(-1.0, 1.0)
    });
    let angle = acos_lanes(&cosine);
    std::array::from_fn(|k| (len[k] != 0.0 && len[prev(k)] != 0.0).then(|| angle[k].to_degrees()))
}

/// The ideal corner angle of a cell: 90° for quads, 60° for triangles.
pub fn ideal_angle_deg(cell: &Cell) -> f64 {
    if cell.is_quad() { 90.0 } else { 60.0 }
}

/// Per-corner statistics of one cell.
#[derive(Clone, Copy, Debug, Default)]
struct Corners {
    sum: f64,
    count: usize,
    degenerate: usize,
    min_angle: f64,
    max_angle: f64,
    max_dev: f64,
}

fn corners(cell: &Cell, xyz: &[[f64; 3]]) -> Corners {
    let (angles, k) = corner_angles_deg(cell, xyz);
    corner_stats(cell, &angles[..k])
}

/// The statistics of a cell's corner angles (see [`corner_angles_deg`]).
fn corner_stats(cell: &Cell, angles: &[Option<f64>]) -> Corners {
    let ideal = ideal_angle_deg(cell);
    let mut c = Corners {
        min_angle: f64::INFINITY,
        max_angle: f64::NEG_INFINITY,
        ..Default::default()
    };
    for angle in angles {
        match *angle {
            Some(a) => {
                let d = (a - ideal).abs();
                c.sum += d;
                c.count += 1;
                c.min_angle = c.min_angle.min(a);
                c.max_angle = c.max_angle.max(a);
                c.max_dev = c.max_dev.max(d);
            }
            None => c.degenerate += 1,
        }
    }
    c
}

/// Full quality of one cell.
pub fn cell_quality(cell: &Cell, uv: &[[f64; 2]], xyz: &[[f64; 3]]) -> CellQuality {
    // each angle once, for the statistics and for the scaled Jacobian
    let (angles, k) = corner_angles_deg(cell, xyz);
    let c = corner_stats(cell, &angles[..k]);
    quality_with(cell, uv, xyz, &angles, &c)
}

/// [`cell_quality`] from the cell's corner angles ([`corner_angles_deg`])
/// and their statistics ([`corner_stats`]).
fn quality_with(
    cell: &Cell,
    uv: &[[f64; 2]],
    xyz: &[[f64; 3]],
    angles: &[Option<f64>; 4],
    c: &Corners,
) -> CellQuality {
    let mut corner = 0;
    let mut longest: f64 = 0.0;
    let mut shortest = f64::INFINITY;
    let mut sj = f64::INFINITY;
    let mut folded = false;
    let tri_scale = if cell.is_quad() {
        1.0
    } else {
        1.0 / 60f64.to_radians().sin()
    };
    cell.for_each_corner(|p, q, r| {
        let len = norm(sub(xyz[q], xyz[p]));
        longest = longest.max(len);
        shortest = shortest.min(len);
        let area = signed_area(uv[p], uv[q], uv[r]);
        if area <= 0.0 {
            folded = true;
        }
        let s = angles[corner].map_or(0.0, |a| a.to_radians().sin());
        corner += 1;
        sj = sj.min(area.signum() * s * tri_scale);
    });
    let count = c.count.max(1) as f64;
    CellQuality {
        mean_deviation_deg: c.sum / count,
        max_deviation_deg: c.max_dev,
        min_angle_deg: c.min_angle,
        max_angle_deg: c.max_angle,
        aspect_ratio: if shortest > 0.0 {
            longest / shortest
        } else {
            f64::INFINITY
        },
        scaled_jacobian: sj,
        folded,
    }
}

/// Mean deviation from orthogonality (degrees): what the Picard loop
/// watches every iteration (the folded cells it counts in its fold guard).
pub fn mean_deviation(cells: &[Cell], xyz: &[[f64; 3]]) -> f64 {
    let parts: Vec<(f64, usize)> = cells
        .par_chunks(CHUNK)
        .map(|chunk| {
            chunk.iter().fold((0.0, 0), |(s, n), cell| {
                let c = corners(cell, xyz);
                (s + c.sum, n + c.count)
            })
        })
        .collect();
    let (s, n) = parts.iter().fold((0.0, 0), |(s, n), p| (s + p.0, n + p.1));
    if n > 0 { s / n as f64 } else { 0.0 }
}

/// The quality summary and per-cell values of a mesh on a surface.
pub fn evaluate(
    cells: &[Cell],
    uv: &[[f64; 2]],
    xyz: &[[f64; 3]],
) -> (QualitySummary, Vec<CellQuality>) {
    let mut per_cell = vec![CellQuality::default(); cells.len()];
    let summary = measure(cells, uv, xyz, Some(&mut per_cell));
    (summary, per_cell)
}

/// The quality summary of a mesh on a surface (that of [`evaluate`]),
/// without keeping the per-cell values.
pub fn summarize(cells: &[Cell], uv: &[[f64; 2]], xyz: &[[f64; 3]]) -> QualitySummary {
    measure(cells, uv, xyz, None)
}

/// What one chunk of cells adds to a [`QualitySummary`] in
/// [`measure`]'s first pass.
#[derive(Clone, Copy)]
struct Part {
    corners: Corners,
    folded: usize,
    triangles: usize,
    aspect_max: f64,
    aspect_sum: f64,
    jacobian_min: f64,
    jacobian_sum: f64,
}

/// The summary of [`evaluate`], and the per-cell values into `per_cell`
/// when given. The first pass forms each cell's angles once, for its own
/// values and for the corner statistics (it used to form them twice, and to
/// go over the per-cell values seven more times one by one): the sums run
/// over the same chunks in the same order, so the bits are the same.
fn measure(
    cells: &[Cell],
    uv: &[[f64; 2]],
    xyz: &[[f64; 3]],
    per_cell: Option<&mut [CellQuality]>,
) -> QualitySummary {
    let no_corners = Corners {
        min_angle: f64::INFINITY,
        max_angle: f64::NEG_INFINITY,
        ..Default::default()
    };
    let part = |chunk: &[Cell], mut out: Option<&mut [CellQuality]>| {
        // −0, as `Iterator::sum` starts
        let mut p = Part {
            corners: no_corners,
            folded: 0,
            triangles: 0,
            aspect_max: 0.0,
            aspect_sum: -0.0,
            jacobian_min: f64::INFINITY,
            jacobian_sum: -0.0,
        };
        for (k, cell) in chunk.iter().enumerate() {
            let (angles, n) = corner_angles_deg(cell, xyz);
            let c = corner_stats(cell, &angles[..n]);
            let q = quality_with(cell, uv, xyz, &angles, &c);
            p.corners = merge(p.corners, c);
            p.folded += usize::from(q.folded);
            p.triangles += usize::from(!cell.is_quad());
            p.aspect_max = p.aspect_max.max(q.aspect_ratio);
            p.aspect_sum += q.aspect_ratio;
            p.jacobian_min = p.jacobian_min.min(q.scaled_jacobian);
            p.jacobian_sum += q.scaled_jacobian;
            if let Some(out) = out.as_deref_mut() {
                out[k] = q;
            }
        }
        p
    };
    let parts: Vec<Part> = match per_cell {
        Some(out) => cells
            .par_chunks(CHUNK)
            .zip(out.par_chunks_mut(CHUNK))
            .map(|(chunk, out)| part(chunk, Some(out)))
            .collect(),
        None => cells
            .par_chunks(CHUNK)
            .map(|chunk| part(chunk, None))
            .collect(),
    };
    let all = parts.iter().map(|p| p.corners).fold(no_corners, merge);
    let count = all.count.max(1) as f64;
    let mean = all.sum / count;
    // a second pass for the standard deviation, as the checker does, to avoid cancellation
    let dev_sq: f64 = cells
        .par_chunks(CHUNK)
        .map(|chunk| {
            chunk
                .iter()
                .map(|cell| {
                    let ideal = ideal_angle_deg(cell);
                    let (angles, k) = corner_angles_deg(cell, xyz);
                    angles[..k]
                        .iter()
                        .flatten()
                        .fold(0.0, |s, a| s + ((a - ideal).abs() - mean).powi(2))
                })
                .sum::<f64>()
        })
        .collect::<Vec<f64>>()
        .into_iter()
        .sum();
    let std = (dev_sq / count).sqrt();
    let ncell = cells.len().max(1) as f64;
    let triangles: usize = parts.iter().map(|p| p.triangles).sum();
    QualitySummary {
        mean_deviation_deg: mean,
        std_deviation_deg: std,
        max_deviation_deg: all.max_dev,
        min_angle_deg: all.min_angle,
        max_angle_deg: all.max_angle,
        folded_cells: parts.iter().map(|p| p.folded).sum(),
        degenerate_corners: all.degenerate,
        corners: all.count + all.degenerate,
        aspect_ratio_max: parts.iter().map(|p| p.aspect_max).fold(0.0, f64::max),
        aspect_ratio_mean: parts.iter().map(|p| p.aspect_sum).sum::<f64>() / ncell,
        scaled_jacobian_min: parts
            .iter()
            .map(|p| p.jacobian_min)
            .fold(f64::INFINITY, f64::min),
        scaled_jacobian_mean: parts.iter().map(|p| p.jacobian_sum).sum::<f64>() / ncell,
        nodes: uv.len(),
        triangles,
        quads: cells.len() - triangles,
    }
}

fn merge(a: Corners, b: Corners) -> Corners {
    Corners {
        sum: a.sum + b.sum,
        count: a.count + b.count,
        degenerate: a.degenerate + b.degenerate,
        min_angle: a.min_angle.min(b.min_angle),
        max_angle: a.max_angle.max(b.max_angle),
        max_dev: a.max_dev.max(b.max_dev),
    }
}

/// The quality report of a mesh on a surface, as `beltrami quality` prints it
/// and `POST /v1/quality` returns it.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct QualityReport {
    pub surface: super::surface::SurfaceInfo,
    pub cells: usize,
    /// The mesh was clockwise as a whole and was read reversed.
    pub reoriented: bool,
    #[serde(flatten)]
    pub quality: QualitySummary,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub per_cell: Option<Vec<CellQuality>>,
}

impl QualityReport {
    /// Validates `mesh` for `surface` (reorienting a clockwise mesh) and
    /// measures it.
    pub fn of(
        mesh: &mut super::mesh::Mesh,
        surface: &dyn Surface,
        per_cell: bool,
    ) -> Result<QualityReport, super::mesh::MeshError> {
        let check = mesh.validate(&surface.domain())?;
        let (summary, cells) = assess(&mesh.cells, &mesh.uv, surface);
        Ok(QualityReport {
            surface: surface.info(),
            cells: mesh.cells.len(),
            reoriented: check.reoriented,
            quality: summary,
            per_cell: per_cell.then_some(cells),
        })
    }
}

/// Quality of a mesh on a surface: positions from x(u, v), then [`evaluate`].
pub fn assess(
    cells: &[Cell],
    uv: &[[f64; 2]],
    surface: &dyn Surface,
) -> (QualitySummary, Vec<CellQuality>) {
    let xyz = positions(surface, uv);
    evaluate(cells, uv, &xyz)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::surface::Builtin;

    #[test]
    fn square_and_equilateral_are_ideal() {
        let uv = vec![
            [0.0, 0.0],
            [1.0, 0.0],
            [1.0, 1.0],
            [0.0, 1.0],
            [0.5, 3f64.sqrt() / 2.0],
        ];
        let xyz: Vec<[f64; 3]> = uv.iter().map(|p| [p[0], p[1], 0.0]).collect();
        let cells = vec![Cell::Quad([0, 1, 2, 3])];
        let (s, per) = evaluate(&cells, &uv, &xyz);
        assert!(s.mean_deviation_deg.abs() < 1e-12);
        assert_eq!(s.min_angle_deg.round(), 90.0);
        assert!((per[0].scaled_jacobian - 1.0).abs() < 1e-12);
        assert!((per[0].aspect_ratio - 1.0).abs() < 1e-12);
        let tri = vec![Cell::Tri([0, 1, 4])];
        let (s, per) = evaluate(&tri, &uv, &xyz);
        assert!(s.mean_deviation_deg < 1e-6);
        assert!((per[0].scaled_jacobian - 1.0).abs() < 1e-12);
    }

    #[test]
    fn right_triangle_deviation() {
        // angles 90, 45, 45: deviations 30, 15, 15 → mean 20, std √50
        let uv = vec![[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
        let xyz: Vec<[f64; 3]> = uv.iter().map(|p| [p[0], p[1], 0.0]).collect();
        let (s, per) = evaluate(&[Cell::Tri([0, 1, 2])], &uv, &xyz);
        assert!((s.mean_deviation_deg - 20.0).abs() < 1e-9);
        assert!((s.std_deviation_deg - 50f64.sqrt()).abs() < 1e-9);
        assert!(
            (per[0].scaled_jacobian - 45f64.to_radians().sin() / 60f64.to_radians().sin()).abs()
                < 1e-12
        );
        assert_eq!(s.folded_cells, 0);
    }

    #[test]
    fn folded_cell_scores_non_positive() {
        let uv = vec![[0.0, 0.0], [1.0, 0.0], [0.2, 0.2], [0.0, 1.0]];
        let xyz: Vec<[f64; 3]> = uv.iter().map(|p| [p[0], p[1], 0.0]).collect();
        let (s, per) = evaluate(&[Cell::Quad([0, 1, 2, 3])], &uv, &xyz);
        assert_eq!(s.folded_cells, 1);
        assert!(per[0].scaled_jacobian <= 0.0);
    }

    /// The edge-once corner angles are corner_angle_deg's, bit for bit, on
    /// skewed cells of a curved surface, in a folded quad and beside a
    /// zero-length edge.
    #[test]
    fn corner_angles_are_the_per_corner_angles_bit_for_bit() {
        let uv: Vec<[f64; 2]> = (0..40)
            .map(|k| {
                let t = k as f64;
                [
                    0.37 * t + 0.11 * (1.3 * t).sin(),
                    -1.2 + 0.06 * t + 0.2 * (0.7 * t).cos(),
                ]
            })
            .collect();
        let mut xyz = positions(&Builtin::Corkscrew, &uv);
        xyz[7] = xyz[6]; // a zero-length edge
        let mut cells = vec![];
        for k in 0..36 {
            cells.push(Cell::Quad([k, k + 1, k + 3, k + 2]));
            cells.push(Cell::Quad([k, k + 2, k + 1, k + 3])); // folded
            cells.push(Cell::Tri([k, k + 1, k + 2]));
        }
        for cell in &cells {
            let (angles, k) = corner_angles_deg(cell, &xyz);
            let mut expect = vec![];
            cell.for_each_corner(|p, q, r| expect.push(corner_angle_deg(xyz[p], xyz[q], xyz[r])));
            assert_eq!(k, expect.len());
            for (a, e) in angles[..k].iter().zip(&expect) {
                assert_eq!(a.map(f64::to_bits), e.map(f64::to_bits), "{cell:?}");
            }
        }
        assert!(
            cells
                .iter()
                .any(|c| corner_angles_deg(c, &xyz).0.contains(&None))
        );
    }

    /// The one-pass summary is the reduction of the per-cell values as it
    /// was written before (each cell's values alone, then the statistics
    /// pass by pass over them), to the bit: on more than two chunks of
    /// jittered quads and triangles of the corkscrew, with folded cells and
    /// a zero-length edge; and `summarize` is `evaluate`'s summary.
    #[test]
    fn summary_is_the_reduction_of_the_cells_bit_for_bit() {
        let (nu, nv) = (160, 50);
        let uv: Vec<[f64; 2]> = (0..nu * nv)
            .map(|k| {
                let (i, j) = ((k / nv) as f64, (k % nv) as f64);
                let jitter = 0.3 * (1.7 * i + 2.9 * j).sin();
                [0.05 * (i + jitter), -1.5 + 0.06 * (j + 0.5 * jitter.cos())]
            })
            .collect();
        let mut xyz = positions(&Builtin::Corkscrew, &uv);
        xyz[nv + 1] = xyz[nv];
        let mut cells = vec![];
        for i in 0..nu - 1 {
            for j in 0..nv - 1 {
                let (a, b, c, d) = (
                    i * nv + j,
                    (i + 1) * nv + j,
                    (i + 1) * nv + j + 1,
                    i * nv + j + 1,
                );
                if (i + j) % 3 == 0 {
                    cells.push(Cell::Tri([a, b, d]));
                    cells.push(Cell::Tri([b, c, d]));
                } else if (i * j) % 97 == 5 {
                    cells.push(Cell::Quad([a, c, b, d])); // folded
                } else {
                    cells.push(Cell::Quad([a, b, c, d]));
                }
            }
        }
        assert!(cells.len() > 2 * CHUNK);
        let (got, per) = evaluate(&cells, &uv, &xyz);
        assert!(got.folded_cells > 0 && got.degenerate_corners > 0 && got.triangles > 0);
        let want_cells: Vec<CellQuality> =
            cells.iter().map(|c| cell_quality(c, &uv, &xyz)).collect();
        assert_eq!(per, want_cells);
        let none = Corners {
            min_angle: f64::INFINITY,
            max_angle: f64::NEG_INFINITY,
            ..Default::default()
        };
        let all = cells
            .chunks(CHUNK)
            .map(|ch| ch.iter().fold(none, |a, c| merge(a, corners(c, &xyz))))
            .fold(none, merge);
        let ordered = |f: fn(&CellQuality) -> f64| -> f64 {
            per.chunks(CHUNK)
                .map(|c| c.iter().map(f).sum::<f64>())
                .sum::<f64>()
        };
        let n = cells.len() as f64;
        let bits = |x: f64| x.to_bits();
        assert_eq!(
            bits(got.mean_deviation_deg),
            bits(all.sum / all.count as f64)
        );
        assert_eq!(bits(got.max_deviation_deg), bits(all.max_dev));
        assert_eq!(bits(got.min_angle_deg), bits(all.min_angle));
        assert_eq!(bits(got.max_angle_deg), bits(all.max_angle));
        assert_eq!(got.degenerate_corners, all.degenerate);
        assert_eq!(got.corners, all.count + all.degenerate);
        assert_eq!(got.folded_cells, per.iter().filter(|c| c.folded).count());
        let aspect_max = per.iter().map(|c| c.aspect_ratio).fold(0.0, f64::max);
        assert_eq!(bits(got.aspect_ratio_max), bits(aspect_max));
        assert_eq!(
            bits(got.aspect_ratio_mean),
            bits(ordered(|c| c.aspect_ratio) / n)
        );
        let sj_min = per
            .iter()
            .map(|c| c.scaled_jacobian)
            .fold(f64::INFINITY, f64::min);
        assert_eq!(bits(got.scaled_jacobian_min), bits(sj_min));
        assert_eq!(
            bits(got.scaled_jacobian_mean),
            bits(ordered(|c| c.scaled_jacobian) / n)
        );
        assert_eq!(got.triangles + got.quads, cells.len());
        assert_eq!(got.triangles, cells.iter().filter(|c| !c.is_quad()).count());
        assert_eq!(summarize(&cells, &uv, &xyz), got);
    }

    /// METHOD.md: the 21 × 21 uniform corkscrew grid gives 31.0 / 13.8.
    #[test]
    fn corkscrew_grid_matches_measured_values() {
        let d = Builtin::Corkscrew.domain();
        let (nu, nv) = (21, 21);
        let mut uv = vec![];
        for i in 0..nu {
            for j in 0..nv {
                uv.push([
                    d.u0 + d.width() * i as f64 / 20.0,
                    d.v0 + d.height() * j as f64 / 20.0,
                ]);
            }
        }
        let mut cells = vec![];
        for i in 0..nu - 1 {
            for j in 0..nv - 1 {
                cells.push(Cell::Quad([
                    i * nv + j,
                    (i + 1) * nv + j,
                    (i + 1) * nv + j + 1,
                    i * nv + j + 1,
                ]));
            }
        }
        let (s, _) = assess(&cells, &uv, &Builtin::Corkscrew);
        assert!(
            (s.mean_deviation_deg - 31.0).abs() < 0.05,
            "{}",
            s.mean_deviation_deg
        );
        assert!(
            (s.std_deviation_deg - 13.8).abs() < 0.05,
            "{}",
            s.std_deviation_deg
        );
        let xyz = positions(&Builtin::Corkscrew, &uv);
        let m = mean_deviation(&cells, &xyz);
        assert!((m - s.mean_deviation_deg).abs() < 1e-9);
    }
}

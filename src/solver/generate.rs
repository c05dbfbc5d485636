//! Initial meshes of the (u, v) parameter rectangle: structured quadrilateral
//! grids, the same grids split into triangles, and Delaunay triangulations of
//! seeded random points.
//!
//! The structured grids reproduce the independent checker's `grid` and
//! `trigrid` (`mesh_quality.py`) node for node and cell for cell: node
//! `i * nv + j` sits at `(u0 + i du, v0 + j dv)`, and the cell of grid square
//! (i, j) is `[idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)]`,
//! squares in the order `for i { for j { … } }`. The one deliberate difference:
//! the last row and column are put exactly on `u1` and `v1` (the checker's
//! `u0 + (nu - 1) du` may miss `u1` by a rounding error), so that boundary
//! classification is exact.
//!
//! Every mesh made here is counter-clockwise, has no folded or degenerate cell
//! and covers the whole domain.

use std::collections::HashMap;
use std::fmt;
use std::str::FromStr;

use spade::{DelaunayTriangulation, Point2, Triangulation};

use super::mesh::{Cell, Mesh, signed_area};
use super::surface::Domain;

/// Why a mesh could not be generated or a mesh spec could not be read.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum GenerateError {
    #[error("structured grid needs at least 2 × 2 nodes, got {nu} × {nv}")]
    GridTooSmall { nu: usize, nv: usize },
    #[error("delaunay needs at least 4 points, got {n}")]
    TooFewPoints { n: usize },
    #[error("a {nu} × {nv} grid is too large to represent")]
    GridTooLarge { nu: usize, nv: usize },
    #[error("delaunay with {n} points is too large to represent")]
    TooManyPoints { n: usize },
    #[error(
        "cannot mesh the domain [{u0}, {u1}] × [{v0}, {v1}]: bounds must be finite with u0 < u1 and v0 < v1"
    )]
    BadDomain { u0: f64, u1: f64, v0: f64, v1: f64 },
    #[error("Delaunay triangulation failed: {0}")]
    Triangulation(String),
    #[error(
        "mesh spec `{spec}`: {problem} (expected structured:NUxNV, triangles:NUxNV, delaunay:N or delaunay:N:SEED)"
    )]
    Spec { spec: String, problem: String },
}

/// How [`split_triangles`] cuts each grid square in two.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Diagonal {
    /// Along (i + 1, j)–(i, j + 1): triangles `[a, b, d]`, `[b, c, d]`, the
    /// checker's `trigrid`.
    #[default]
    AntiDiagonal,
    /// Along (i, j)–(i + 1, j + 1): triangles `[a, b, c]`, `[a, c, d]`.
    MainDiagonal,
}

fn check_domain(d: &Domain) -> Result<(), GenerateError> {
    let ok = [d.u0, d.u1, d.v0, d.v1].iter().all(|x| x.is_finite())
        && d.u0 < d.u1
        && d.v0 < d.v1
        && d.width().is_finite()
        && d.height().is_finite();
    if ok {
        Ok(())
    } else {
        Err(GenerateError::BadDomain {
            u0: d.u0,
            u1: d.u1,
            v0: d.v0,
            v1: d.v1,
        })
    }
}

/// Largest element count we agree to allocate: keeps `count * size_of` of
/// every array we build (at most 32 bytes per element) below `isize::MAX`.
const MAX_ELEMENTS: usize = (isize::MAX as usize) / 32;

/// Checks the grid size and returns the node count.
fn check_grid(nu: usize, nv: usize) -> Result<usize, GenerateError> {
    if nu < 2 || nv < 2 {
        return Err(GenerateError::GridTooSmall { nu, nv });
    }
    // Two triangles per square is the largest cell count we make.
    let cells = (nu - 1).checked_mul(nv - 1).and_then(|c| c.checked_mul(2));
    match (nu.checked_mul(nv), cells) {
        (Some(n), Some(c)) if n <= MAX_ELEMENTS && c <= MAX_ELEMENTS => Ok(n),
        _ => Err(GenerateError::GridTooLarge { nu, nv }),
    }
}

fn check_points(n: usize) -> Result<(), GenerateError> {
    if n < 4 {
        return Err(GenerateError::TooFewPoints { n });
    }
    // A triangulation of n points has fewer than 2n triangles.
    if n > MAX_ELEMENTS / 2 {
        return Err(GenerateError::TooManyPoints { n });
    }
    Ok(())
}

/// `count` uniformly spaced coordinates from `a` to `b`, the last exactly `b`.
fn ticks(a: f64, b: f64, count: usize) -> Vec<f64> {
    let step = (b - a) / (count - 1) as f64;
    (0..count)
        .map(|i| {
            if i == count - 1 {
                b
            } else {
                a + i as f64 * step
            }
        })
        .collect()
}

/// The uniform grid nodes, node `i * nv + j` at `(u_i, v_j)`.
fn grid_nodes(domain: &Domain, nu: usize, nv: usize) -> Vec<[f64; 2]> {
    let us = ticks(domain.u0, domain.u1, nu);
    let vs = ticks(domain.v0, domain.v1, nv);
    let mut uv = Vec::with_capacity(nu * nv);
    for &u in &us {
        for &v in &vs {
            uv.push([u, v]);
        }
    }
    uv
}

/// The corners `[a, b, c, d]` (counter-clockwise) of every grid square, in the
/// checker's order.
fn grid_squares(nu: usize, nv: usize) -> impl Iterator<Item = [usize; 4]> {
    let idx = move |i: usize, j: usize| i * nv + j;
    (0..nu - 1).flat_map(move |i| {
        (0..nv - 1).map(move |j| [idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)])
    })
}

/// A uniform `nu × nv` grid of quadrilaterals over the domain, exactly the
/// checker's `grid` (see the module documentation).
pub fn structured(domain: &Domain, nu: usize, nv: usize) -> Result<Mesh, GenerateError> {
    check_domain(domain)?;
    check_grid(nu, nv)?;
    let cells = grid_squares(nu, nv).map(Cell::Quad).collect();
    Ok(Mesh::new(grid_nodes(domain, nu, nv), cells))
}

/// The `nu × nv` grid with every square split into two triangles; with
/// [`Diagonal::AntiDiagonal`] exactly the checker's `trigrid`.
pub fn split_triangles(
    domain: &Domain,
    nu: usize,
    nv: usize,
    diagonal: Diagonal,
) -> Result<Mesh, GenerateError> {
    check_domain(domain)?;
    check_grid(nu, nv)?;
    let mut cells = Vec::with_capacity(2 * (nu - 1) * (nv - 1));
    for [a, b, c, d] in grid_squares(nu, nv) {
        match diagonal {
            Diagonal::AntiDiagonal => cells.extend([Cell::Tri([a, b, d]), Cell::Tri([b, c, d])]),
            Diagonal::MainDiagonal => cells.extend([Cell::Tri([a, b, c]), Cell::Tri([a, c, d])]),
        }
    }
    Ok(Mesh::new(grid_nodes(domain, nu, nv), cells))
}

/// SplitMix64 (Steele, Lea & Flood, "Fast splittable pseudorandom number
/// generators", OOPSLA 2014; constants as in Vigna's reference `splitmix64.c`).
///
/// Written out here rather than taken from a crate so that a seed names one
/// mesh, bit for bit, across releases of this crate and of its dependencies:
/// a seeded Delaunay mesh is part of a reproducible run.
#[derive(Clone, Debug)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1): the top 53 bits as a fraction.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

/// Segment counts along u and v for boundary nodes at spacing close to `h`,
/// at most `n` boundary nodes in all (`2 (mu + mv)`).
fn boundary_segments(domain: &Domain, h: f64, n: usize) -> (usize, usize) {
    let count = |len: f64| ((len / h).round() as usize).max(1);
    let (mut mu, mut mv) = (count(domain.width()), count(domain.height()));
    while 2 * (mu + mv) > n {
        // n >= 4, so this stops at mu = mv = 1 at the latest.
        if mu >= mv && mu > 1 {
            mu -= 1;
        } else {
            mv -= 1;
        }
    }
    (mu, mv)
}

/// The boundary nodes counter-clockwise from (u0, v0), every corner once, each
/// node exactly on its edge's coordinate.
fn boundary_nodes(domain: &Domain, mu: usize, mv: usize) -> Vec<[f64; 2]> {
    let us = ticks(domain.u0, domain.u1, mu + 1);
    let vs = ticks(domain.v0, domain.v1, mv + 1);
    let mut out = Vec::with_capacity(2 * (mu + mv));
    out.extend(us[..mu].iter().map(|&u| [u, domain.v0]));
    out.extend(vs[..mv].iter().map(|&v| [domain.u1, v]));
    out.extend(us[1..].iter().rev().map(|&u| [u, domain.v1]));
    out.extend(vs[1..].iter().rev().map(|&v| [domain.u0, v]));
    out
}

/// A Delaunay triangulation of about `n` nodes over the domain.
///
/// The mean spacing is `h = sqrt(area / n)`. Nodes are placed on all four
/// edges at a spacing close to `h` (corners included, each exactly on its
/// edge), and the rest are random points uniform in the rectangle drawn from
/// [`SplitMix64`] seeded with `seed`, rejected when closer than `0.3 h` to the
/// boundary or to an earlier point. The same seed always gives the same mesh.
/// Nodes are numbered boundary first (counter-clockwise from (u0, v0)), then
/// the interior points in the order drawn; triangles are counter-clockwise.
///
/// On very elongated domains, where few points fit `0.3 h` away from the
/// boundary, the mesh may have fewer than `n` nodes.
pub fn delaunay(domain: &Domain, n: usize, seed: u64) -> Result<Mesh, GenerateError> {
    check_domain(domain)?;
    check_points(n)?;
    let h = (domain.width() * domain.height() / n as f64).sqrt();
    if !(h > 0.0 && h.is_finite()) {
        return Err(GenerateError::BadDomain {
            u0: domain.u0,
            u1: domain.u1,
            v0: domain.v0,
            v1: domain.v1,
        });
    }
    let (mu, mv) = boundary_segments(domain, h, n);
    let mut points = boundary_nodes(domain, mu, mv);
    let wanted = n - points.len();
    points.reserve(wanted);

    let gap = 0.3 * h;
    let (gap_u, gap_v) = (domain.u0 + gap, domain.v0 + gap);
    let (gap_u1, gap_v1) = (domain.u1 - gap, domain.v1 - gap);
    // Buckets of side h >= gap: a point closer than `gap` lies in one of the
    // 3 × 3 buckets around. A map, not an array, so that the memory follows
    // the point count even on extremely elongated domains.
    let bucket = |p: [f64; 2]| {
        (
            ((p[0] - domain.u0) / h).floor() as i64,
            ((p[1] - domain.v0) / h).floor() as i64,
        )
    };
    let mut buckets: HashMap<(i64, i64), Vec<usize>> = HashMap::with_capacity(wanted);
    let mut rng = SplitMix64::new(seed);
    let first_interior = points.len();
    let max_draws = wanted.saturating_mul(50).saturating_add(1000);
    let mut draws = 0usize;
    while points.len() - first_interior < wanted && draws < max_draws {
        draws += 1;
        let p = [
            domain.u0 + domain.width() * rng.next_f64(),
            domain.v0 + domain.height() * rng.next_f64(),
        ];
        if !(p[0] >= gap_u && p[0] <= gap_u1 && p[1] >= gap_v && p[1] <= gap_v1) {
            continue;
        }
        let (bi, bj) = bucket(p);
        let crowded = (-1..=1).any(|di| {
            (-1..=1).any(|dj| {
                buckets.get(&(bi + di, bj + dj)).is_some_and(|near| {
                    near.iter().any(|&k| {
                        let q = points[k];
                        (p[0] - q[0]).hypot(p[1] - q[1]) < gap
                    })
                })
            })
        });
        if crowded {
            continue;
        }
        buckets.entry((bi, bj)).or_default().push(points.len());
        points.push(p);
    }
    triangulate(points)
}

/// The Delaunay triangulation of distinct points, nodes in the input order.
fn triangulate(points: Vec<[f64; 2]>) -> Result<Mesh, GenerateError> {
    let vertices: Vec<Point2<f64>> = points.iter().map(|p| Point2::new(p[0], p[1])).collect();
    let tri = DelaunayTriangulation::<Point2<f64>>::bulk_load_stable(vertices)
        .map_err(|e| GenerateError::Triangulation(format!("{e:?}")))?;
    if tri.num_vertices() != points.len() {
        return Err(GenerateError::Triangulation(format!(
            "{} of {} points are duplicates",
            points.len() - tri.num_vertices(),
            points.len()
        )));
    }
    // bulk_load_stable keeps the input order, so vertex k is points[k].
    let mut cells = Vec::with_capacity(tri.num_inner_faces());
    for face in tri.inner_faces() {
        let [a, b, c] = face.vertices().map(|v| v.fix().index());
        let area = signed_area(points[a], points[b], points[c]);
        if area > 0.0 {
            cells.push(Cell::Tri([a, b, c]));
        } else if area < 0.0 {
            cells.push(Cell::Tri([a, c, b]));
        } else {
            return Err(GenerateError::Triangulation(format!(
                "degenerate triangle ({a}, {b}, {c})"
            )));
        }
    }
    Ok(Mesh::new(points, cells))
}

/// A mesh to generate, as named on a command line or in a request:
/// `structured:101x51`, `triangles:101x51`, `delaunay:4000` or
/// `delaunay:4000:7` (the last number is the seed, 0 when left out).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GenerateSpec {
    /// [`structured`] quadrilaterals, `nu × nv` nodes.
    Structured { nu: usize, nv: usize },
    /// [`split_triangles`] with [`Diagonal::AntiDiagonal`], `nu × nv` nodes.
    Triangles { nu: usize, nv: usize },
    /// [`delaunay`] with about `n` nodes.
    Delaunay { n: usize, seed: u64 },
}

impl GenerateSpec {
    /// Reads a spec; the sizes are checked as [`GenerateSpec::generate`] would.
    pub fn parse(s: &str) -> Result<Self, GenerateError> {
        let fail = |problem: String| GenerateError::Spec {
            spec: s.to_string(),
            problem,
        };
        let count = |what: &str, text: &str| {
            text.parse::<usize>()
                .map_err(|_| fail(format!("{what} `{text}` is not a whole number")))
        };
        let (kind, rest) = s
            .split_once(':')
            .ok_or_else(|| fail("missing `:` after the mesh kind".to_string()))?;
        let spec = match kind {
            "structured" | "triangles" => {
                let (nu, nv) = rest
                    .split_once('x')
                    .ok_or_else(|| fail(format!("size `{rest}` must be NUxNV, e.g. 101x51")))?;
                let (nu, nv) = (count("NU", nu)?, count("NV", nv)?);
                if kind == "structured" {
                    GenerateSpec::Structured { nu, nv }
                } else {
                    GenerateSpec::Triangles { nu, nv }
                }
            }
            "delaunay" => {
                let (n, seed) = match rest.split_once(':') {
                    Some((n, seed)) => {
                        let seed = seed.parse::<u64>().map_err(|_| {
                            fail(format!("seed `{seed}` is not a whole number 0..2^64"))
                        })?;
                        (n, seed)
                    }
                    None => (rest, 0),
                };
                GenerateSpec::Delaunay {
                    n: count("point count", n)?,
                    seed,
                }
            }
            other => return Err(fail(format!("unknown mesh kind `{other}`"))),
        };
        spec.check()?;
        Ok(spec)
    }

    fn check(&self) -> Result<(), GenerateError> {
        match *self {
            GenerateSpec::Structured { nu, nv } | GenerateSpec::Triangles { nu, nv } => {
                check_grid(nu, nv).map(|_| ())
            }
            GenerateSpec::Delaunay { n, .. } => check_points(n),
        }
    }

    /// The number of nodes the mesh will have (for Delaunay, the target; the
    /// mesh may have slightly fewer). Saturates instead of overflowing, so it
    /// can be checked against a limit before anything is allocated.
    pub fn node_count(&self) -> usize {
        match *self {
            GenerateSpec::Structured { nu, nv } | GenerateSpec::Triangles { nu, nv } => {
                nu.saturating_mul(nv)
            }
            GenerateSpec::Delaunay { n, .. } => n,
        }
    }

    pub fn generate(&self, domain: &Domain) -> Result<Mesh, GenerateError> {
        match *self {
            GenerateSpec::Structured { nu, nv } => structured(domain, nu, nv),
            GenerateSpec::Triangles { nu, nv } => {
                split_triangles(domain, nu, nv, Diagonal::AntiDiagonal)
            }
            GenerateSpec::Delaunay { n, seed } => delaunay(domain, n, seed),
        }
    }
}

impl FromStr for GenerateSpec {
    type Err = GenerateError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::parse(s)
    }
}

/// The canonical spec string, which [`GenerateSpec::parse`] reads back to the
/// same value; a seed of 0 is left out (`delaunay:4000`).
impl fmt::Display for GenerateSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            GenerateSpec::Structured { nu, nv } => write!(f, "structured:{nu}x{nv}"),
            GenerateSpec::Triangles { nu, nv } => write!(f, "triangles:{nu}x{nv}"),
            GenerateSpec::Delaunay { n, seed: 0 } => write!(f, "delaunay:{n}"),
            GenerateSpec::Delaunay { n, seed } => write!(f, "delaunay:{n}:{seed}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::mesh::Topology;
    use crate::solver::surface::Builtin;
    use std::f64::consts::PI;

    fn corkscrew() -> Domain {
        Builtin::Corkscrew.domain()
    }

    fn valid(mut m: Mesh, d: &Domain) -> Mesh {
        let check = m.validate(d).expect("generated mesh validates");
        assert!(!check.reoriented);
        assert_eq!(check.folded_cells, 0);
        let area = m.signed_area();
        let want = d.width() * d.height();
        assert!(
            ((area - want) / want).abs() < 1e-9,
            "mesh area {area} vs domain area {want}"
        );
        m
    }

    #[test]
    fn structured_matches_the_checkers_grid() {
        // mesh_quality.py grid on the corkscrew, NU = 3, NV = 2:
        // du = 2π / 2, dv = π / 1, u0 = 0, v0 = -π/2.
        let m = valid(structured(&corkscrew(), 3, 2).unwrap(), &corkscrew());
        let want_uv = [
            [0.0, -PI / 2.0],
            [0.0, PI / 2.0],
            [PI, -PI / 2.0],
            [PI, PI / 2.0],
            [2.0 * PI, -PI / 2.0],
            [2.0 * PI, PI / 2.0],
        ];
        assert_eq!(m.uv.len(), want_uv.len());
        for (got, want) in m.uv.iter().zip(want_uv) {
            assert!((got[0] - want[0]).abs() < 1e-12 && (got[1] - want[1]).abs() < 1e-12);
        }
        assert_eq!(
            m.cells,
            vec![Cell::Quad([0, 2, 3, 1]), Cell::Quad([2, 4, 5, 3])]
        );
    }

    #[test]
    fn structured_indexing_and_exact_far_edges() {
        // A domain whose step does not add up exactly to u1 in floating point.
        let d = Domain::new(0.1, 0.7, -0.3, 0.9);
        let (nu, nv) = (7, 5);
        let m = valid(structured(&d, nu, nv).unwrap(), &d);
        assert_eq!(m.uv.len(), nu * nv);
        assert_eq!(m.cells.len(), (nu - 1) * (nv - 1));
        let (du, dv) = (d.width() / 6.0, d.height() / 4.0);
        for i in 0..nu {
            for j in 0..nv {
                let p = m.uv[i * nv + j];
                assert!((p[0] - (d.u0 + i as f64 * du)).abs() < 1e-12);
                assert!((p[1] - (d.v0 + j as f64 * dv)).abs() < 1e-12);
            }
        }
        for j in 0..nv {
            assert_eq!(m.uv[(nu - 1) * nv + j][0], d.u1);
            assert_eq!(m.uv[j][0], d.u0);
        }
        for i in 0..nu {
            assert_eq!(m.uv[i * nv + nv - 1][1], d.v1);
            assert_eq!(m.uv[i * nv][1], d.v0);
        }
        // square (i, j) = (1, 2) is cell 1 * (nv - 1) + 2
        let idx = |i: usize, j: usize| i * nv + j;
        assert_eq!(
            m.cells[(nv - 1) + 2],
            Cell::Quad([idx(1, 2), idx(2, 2), idx(2, 3), idx(1, 3)])
        );
        let t = Topology::build(&m).unwrap();
        let boundary = t.on_boundary.iter().filter(|b| **b).count();
        assert_eq!(boundary, 2 * (nu + nv) - 4);
        for (p, &b) in m.uv.iter().zip(&t.on_boundary) {
            assert_eq!(d.edges_of(*p).any(), b);
        }
    }

    #[test]
    fn split_triangles_follow_the_checkers_trigrid() {
        let d = corkscrew();
        let m = valid(
            split_triangles(&d, 3, 2, Diagonal::AntiDiagonal).unwrap(),
            &d,
        );
        assert_eq!(
            m.cells,
            vec![
                Cell::Tri([0, 2, 1]),
                Cell::Tri([2, 3, 1]),
                Cell::Tri([2, 4, 3]),
                Cell::Tri([4, 5, 3]),
            ]
        );
        assert_eq!(m.uv, structured(&d, 3, 2).unwrap().uv);
        let m = valid(
            split_triangles(&d, 3, 2, Diagonal::MainDiagonal).unwrap(),
            &d,
        );
        assert_eq!(
            m.cells,
            vec![
                Cell::Tri([0, 2, 3]),
                Cell::Tri([0, 3, 1]),
                Cell::Tri([2, 4, 5]),
                Cell::Tri([2, 5, 3]),
            ]
        );
        for diagonal in [Diagonal::AntiDiagonal, Diagonal::MainDiagonal] {
            let m = split_triangles(&d, 9, 6, diagonal).unwrap();
            assert_eq!(m.cells.len(), 2 * 8 * 5);
            valid(m, &d);
        }
    }

    #[test]
    fn grid_size_errors() {
        let d = corkscrew();
        let e = structured(&d, 1, 5).unwrap_err();
        assert_eq!(e, GenerateError::GridTooSmall { nu: 1, nv: 5 });
        assert_eq!(
            e.to_string(),
            "structured grid needs at least 2 × 2 nodes, got 1 × 5"
        );
        assert_eq!(
            split_triangles(&d, 4, 0, Diagonal::MainDiagonal).unwrap_err(),
            GenerateError::GridTooSmall { nu: 4, nv: 0 }
        );
        assert_eq!(
            structured(&d, usize::MAX, 3).unwrap_err(),
            GenerateError::GridTooLarge {
                nu: usize::MAX,
                nv: 3
            }
        );
        assert_eq!(
            structured(&d, 1 << 40, 1 << 30).unwrap_err(),
            GenerateError::GridTooLarge {
                nu: 1 << 40,
                nv: 1 << 30
            }
        );
        assert!(matches!(
            structured(&Domain::new(1.0, 0.0, 0.0, 1.0), 3, 3),
            Err(GenerateError::BadDomain { .. })
        ));
        assert!(matches!(
            delaunay(&Domain::new(0.0, f64::INFINITY, 0.0, 1.0), 10, 0),
            Err(GenerateError::BadDomain { .. })
        ));
        let e = delaunay(&d, 3, 0).unwrap_err();
        assert_eq!(e.to_string(), "delaunay needs at least 4 points, got 3");
        assert_eq!(
            delaunay(&d, usize::MAX, 0).unwrap_err(),
            GenerateError::TooManyPoints { n: usize::MAX }
        );
    }

    #[test]
    fn splitmix64_matches_the_reference_sequence() {
        // splitmix64.c with x = 0
        let mut r = SplitMix64::new(0);
        assert_eq!(r.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(r.next_u64(), 0x6E78_9E6A_A1B9_65F4);
        assert_eq!(r.next_u64(), 0x06C4_5D18_8009_454F);
        let mut r = SplitMix64::new(12345);
        for _ in 0..1000 {
            let x = r.next_f64();
            assert!((0.0..1.0).contains(&x));
        }
    }

    fn check_delaunay(d: &Domain, n: usize, seed: u64) -> Mesh {
        let m = valid(delaunay(d, n, seed).unwrap(), d);
        let got = m.uv.len() as f64;
        assert!(
            (got - n as f64).abs() <= 0.1 * n as f64,
            "{got} nodes for n = {n}"
        );
        for p in &m.uv {
            assert!(
                p[0] >= d.u0 && p[0] <= d.u1 && p[1] >= d.v0 && p[1] <= d.v1,
                "{p:?} outside"
            );
        }
        for c in &m.cells {
            let [a, b, c] = match *c {
                Cell::Tri(t) => t,
                Cell::Quad(_) => panic!("delaunay made a quad"),
            };
            assert!(signed_area(m.uv[a], m.uv[b], m.uv[c]) > 0.0);
        }
        let t = Topology::build(&m).unwrap();
        assert!(t.unused.iter().all(|u| !u), "every node is in a triangle");
        let edges = t.domain_edges(&m, d);
        let corners = edges.iter().filter(|e| e.count() == 2).count();
        assert_eq!(corners, 4);
        for side in [
            |e: &crate::solver::surface::DomainEdges| e.u_min,
            |e: &crate::solver::surface::DomainEdges| e.u_max,
            |e: &crate::solver::surface::DomainEdges| e.v_min,
            |e: &crate::solver::surface::DomainEdges| e.v_max,
        ] {
            assert!(edges.iter().filter(|e| side(e)).count() >= 2);
        }
        // Boundary nodes of the mesh are exactly the nodes on the domain's edges.
        for (p, &b) in m.uv.iter().zip(&t.on_boundary) {
            assert_eq!(d.edges_of(*p).any(), b, "{p:?}");
        }
        m
    }

    #[test]
    fn delaunay_covers_the_domain() {
        check_delaunay(&corkscrew(), 500, 0);
        check_delaunay(&Domain::new(0.0, 1.0, 0.0, 1.0), 2000, 3);
        check_delaunay(&Domain::new(-1.0, 1.0, -1.0, 1.0), 50, 9);
        // elongated
        check_delaunay(&Domain::new(0.0, 10.0, 0.0, 0.5), 400, 1);
    }

    #[test]
    fn delaunay_boundary_spacing_follows_the_interior() {
        let d = Domain::new(0.0, 2.0, 0.0, 1.0);
        let n = 800;
        let m = check_delaunay(&d, n, 5);
        let h = (2.0f64 / n as f64).sqrt();
        let on_bottom: Vec<f64> = m.uv.iter().filter(|p| p[1] == d.v0).map(|p| p[0]).collect();
        let spacing = d.width() / (on_bottom.len() - 1) as f64;
        assert!((spacing / h - 1.0).abs() < 0.1, "{spacing} vs {h}");
    }

    #[test]
    fn delaunay_is_deterministic_per_seed() {
        let d = corkscrew();
        let a = delaunay(&d, 300, 7).unwrap();
        let b = delaunay(&d, 300, 7).unwrap();
        assert_eq!(a, b);
        let c = delaunay(&d, 300, 8).unwrap();
        assert_ne!(a.uv, c.uv);
    }

    #[test]
    fn delaunay_smallest() {
        let d = Domain::new(0.0, 1.0, 0.0, 1.0);
        let m = valid(delaunay(&d, 4, 0).unwrap(), &d);
        assert_eq!(m.uv, vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]);
        assert_eq!(m.cells.len(), 2);
        for n in 5..12 {
            check_delaunay(&d, n, n as u64);
        }
    }

    #[test]
    fn spec_parses_and_prints_back() {
        for s in [
            "structured:101x51",
            "triangles:101x51",
            "delaunay:4000",
            "delaunay:4000:1",
        ] {
            let spec = GenerateSpec::parse(s).unwrap();
            assert_eq!(spec.to_string(), s);
            assert_eq!(s.parse::<GenerateSpec>().unwrap(), spec);
        }
        assert_eq!(
            GenerateSpec::parse("structured:101x51").unwrap(),
            GenerateSpec::Structured { nu: 101, nv: 51 }
        );
        assert_eq!(
            GenerateSpec::parse("delaunay:4000").unwrap(),
            GenerateSpec::Delaunay { n: 4000, seed: 0 }
        );
        assert_eq!(
            GenerateSpec::parse("delaunay:4000:0").unwrap().to_string(),
            "delaunay:4000"
        );
        assert_eq!(
            GenerateSpec::parse("triangles:101x51")
                .unwrap()
                .node_count(),
            5151
        );
        assert_eq!(
            GenerateSpec::parse("delaunay:4000:1").unwrap().node_count(),
            4000
        );
        let huge = GenerateSpec::Structured {
            nu: usize::MAX,
            nv: 2,
        };
        assert_eq!(huge.node_count(), usize::MAX);
    }

    #[test]
    fn spec_errors_name_the_bad_part() {
        let problem = |s: &str| match GenerateSpec::parse(s).unwrap_err() {
            GenerateError::Spec { spec, problem } => {
                assert_eq!(spec, s);
                problem
            }
            other => panic!("{s}: {other}"),
        };
        assert_eq!(problem("hexagons:10x10"), "unknown mesh kind `hexagons`");
        assert_eq!(problem("structured"), "missing `:` after the mesh kind");
        assert_eq!(
            problem("structured:101"),
            "size `101` must be NUxNV, e.g. 101x51"
        );
        assert_eq!(problem("structured:10xq"), "NV `q` is not a whole number");
        assert_eq!(problem("triangles:-3x4"), "NU `-3` is not a whole number");
        assert_eq!(
            problem("delaunay:many"),
            "point count `many` is not a whole number"
        );
        assert_eq!(
            problem("delaunay:100:x"),
            "seed `x` is not a whole number 0..2^64"
        );
        let e = GenerateSpec::parse("delaunay:100:1:2").unwrap_err();
        assert!(e.to_string().contains("seed `1:2`"), "{e}");
        assert_eq!(
            GenerateSpec::parse("structured:1x5").unwrap_err(),
            GenerateError::GridTooSmall { nu: 1, nv: 5 }
        );
        assert_eq!(
            GenerateSpec::parse("delaunay:2").unwrap_err(),
            GenerateError::TooFewPoints { n: 2 }
        );
        assert!(
            GenerateSpec::parse("structured:99999999999999999999x2")
                .unwrap_err()
                .to_string()
                .contains("NU `99999999999999999999`")
        );
    }

    #[test]
    fn spec_generates_its_mesh() {
        let d = corkscrew();
        for s in ["structured:5x4", "triangles:5x4", "delaunay:60:2"] {
            let spec = GenerateSpec::parse(s).unwrap();
            let m = valid(spec.generate(&d).unwrap(), &d);
            assert_eq!(m.uv.len(), spec.node_count(), "{s}");
        }
        assert_eq!(
            GenerateSpec::parse("triangles:5x4")
                .unwrap()
                .generate(&d)
                .unwrap(),
            split_triangles(&d, 5, 4, Diagonal::AntiDiagonal).unwrap()
        );
    }
}

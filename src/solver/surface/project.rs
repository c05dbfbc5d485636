//! The projection of a point in space onto a surface: the (u, v) whose
//! x(u, v) is nearest, by Gauss–Newton on |x(u, v) − p|² from the best
//! points of a coarse grid over the domain, kept inside the domain.

use super::{Domain, Surface};
use crate::solver::vec3::{dist2, dot, sub};

/// Samples per side of the coarse grid that starts the projection.
const GRID: usize = 64;
/// Grid samples the Gauss–Newton iteration is started from, nearest first.
const STARTS: usize = 3;
const MAX_ITERATIONS: usize = 100;

/// Finds the (u, v) of the surface point nearest to a point in space.
pub(crate) struct Projector<'a> {
    surface: &'a dyn Surface,
    domain: Domain,
    /// (u, v) and x(u, v) of the coarse grid (non-finite samples left out).
    samples: Vec<([f64; 2], [f64; 3])>,
}

impl<'a> Projector<'a> {
    pub(crate) fn new(surface: &'a dyn Surface) -> Self {
        let d = surface.domain();
        let at = |k: usize, lo: f64, hi: f64| {
            if k == GRID - 1 {
                hi
            } else {
                lo + (hi - lo) * k as f64 / (GRID - 1) as f64
            }
        };
        let samples = (0..GRID * GRID)
            .map(|k| [at(k / GRID, d.u0, d.u1), at(k % GRID, d.v0, d.v1)])
            .map(|uv| (uv, surface.position(uv[0], uv[1])))
            .filter(|(_, x)| x.iter().all(|c| c.is_finite()))
            .collect();
        Self {
            surface,
            domain: d,
            samples,
        }
    }

    /// The (u, v) in the domain whose x(u, v) is nearest to `p`, and the distance.
    pub(crate) fn project(&self, p: [f64; 3]) -> ([f64; 2], f64) {
        let mut best = [(f64::INFINITY, usize::MAX); STARTS];
        for (k, (_, x)) in self.samples.iter().enumerate() {
            let d = dist2(*x, p);
            if d < best[STARTS - 1].0 {
                best[STARTS - 1] = (d, k);
                best.sort_by(|a, b| a.0.total_cmp(&b.0));
            }
        }
        let exact = 1e-14 * (1.0 + dot(p, p).sqrt());
        let mut found = ([f64::NAN; 2], f64::INFINITY);
        for &(_, k) in best.iter().filter(|(_, k)| *k != usize::MAX) {
            let (uv, distance) = self.refine(self.samples[k].0, p);
            if distance < found.1 {
                found = (uv, distance);
            }
            if found.1 <= exact {
                break;
            }
        }
        found
    }

    /// A projected (u, v) near a domain edge, `distance` from `p`, put onto
    /// the edge when the surface point there is at most `slack` farther from
    /// `p`: where `p` is known only to within `slack` (a position stored in
    /// `f32`), that point is as good an answer, and a node meant to lie on
    /// the boundary stays on it.
    pub(crate) fn snap_to_edges(
        &self,
        mut uv: [f64; 2],
        p: [f64; 3],
        distance: f64,
        slack: f64,
    ) -> [f64; 2] {
        let d = &self.domain;
        let near = 1e-4 * d.width().max(d.height());
        for (axis, edges) in [(0, [d.u0, d.u1]), (1, [d.v0, d.v1])] {
            for edge in edges {
                if uv[axis] != edge && (uv[axis] - edge).abs() <= near {
                    let mut on = uv;
                    on[axis] = edge;
                    if dist2(self.surface.position(on[0], on[1]), p).sqrt() <= distance + slack {
                        uv = on;
                    }
                }
            }
        }
        uv
    }

    /// Gauss–Newton on |x(u, v) − p|² with the exact x_u, x_v, kept inside the
    /// domain: a coordinate on a domain edge whose step points outward is held
    /// there and the other is solved alone; steps are halved until the
    /// distance does not grow.
    fn refine(&self, start: [f64; 2], p: [f64; 3]) -> ([f64; 2], f64) {
        let d = &self.domain;
        let lo = [d.u0, d.v0];
        let hi = [d.u1, d.v1];
        let clamp = |w: [f64; 2]| [w[0].clamp(d.u0, d.u1), w[1].clamp(d.v0, d.v1)];
        let settled = 1e-15 * d.diameter().max(1.0);
        let mut uv = start;
        let mut jet = self.surface.jet(uv[0], uv[1]);
        let mut f = dist2(jet.x, p);
        for _ in 0..MAX_ITERATIONS {
            let r = sub(jet.x, p);
            let (a11, a12, a22) = (
                dot(jet.xu, jet.xu),
                dot(jet.xu, jet.xv),
                dot(jet.xv, jet.xv),
            );
            let g = [dot(jet.xu, r), dot(jet.xv, r)];
            let det = a11 * a22 - a12 * a12;
            let mut step = if det > 0.0 {
                [
                    (a12 * g[1] - a22 * g[0]) / det,
                    (a12 * g[0] - a11 * g[1]) / det,
                ]
            } else {
                [0.0, 0.0]
            };
            let outward = |s: [f64; 2], i: usize| {
                (uv[i] <= lo[i] && s[i] < 0.0) || (uv[i] >= hi[i] && s[i] > 0.0)
            };
            if outward(step, 0) {
                step = [0.0, if a22 > 0.0 { -g[1] / a22 } else { 0.0 }];
                if outward(step, 1) {
                    step[1] = 0.0;
                }
            } else if outward(step, 1) {
                step = [if a11 > 0.0 { -g[0] / a11 } else { 0.0 }, 0.0];
                if outward(step, 0) {
                    step[0] = 0.0;
                }
            }
            if !(step[0].is_finite() && step[1].is_finite()) || step == [0.0, 0.0] {
                break;
            }
            let mut t = 1.0;
            let mut accepted = None;
            for _ in 0..40 {
                let trial = clamp([uv[0] + t * step[0], uv[1] + t * step[1]]);
                let ft = dist2(self.surface.position(trial[0], trial[1]), p);
                if ft <= f {
                    accepted = Some((trial, ft));
                    break;
                }
                t *= 0.5;
            }
            let Some((next, fnext)) = accepted else { break };
            let moved = (next[0] - uv[0]).hypot(next[1] - uv[1]);
            uv = next;
            f = fnext;
            jet = self.surface.jet(uv[0], uv[1]);
            if moved <= settled {
                break;
            }
        }
        (uv, f.sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::generate::SplitMix64;
    use crate::solver::surface::Builtin;

    #[test]
    fn projection_inverts_the_corkscrew() {
        let s = Builtin::Corkscrew;
        let d = s.domain();
        let proj = Projector::new(&s);
        let mut rng = SplitMix64::new(3);
        let mut points: Vec<[f64; 2]> = (0..200)
            .map(|_| {
                [
                    d.u0 + d.width() * rng.next_f64(),
                    -1.3 + 2.6 * rng.next_f64(),
                ]
            })
            .collect();
        // on the domain's u edges and near the corners of the sample grid
        points.extend([[0.0, 0.3], [d.u1, -0.7], [d.u1, 1.3], [1e-3, -1.3]]);
        for uv in points {
            let (got, distance) = proj.project(s.position(uv[0], uv[1]));
            assert!(
                (got[0] - uv[0]).abs() < 1e-9 && (got[1] - uv[1]).abs() < 1e-9,
                "{uv:?} -> {got:?}"
            );
            assert!(distance < 1e-12, "{distance}");
        }
    }
}

//! B-spline basis functions of one knot vector and their derivatives
//! (Piegl & Tiller, The NURBS Book, 2nd ed., A2.1–A2.3), on the stack: a
//! degree of at most [`MAX_DEGREE`] needs [`MAX_ORDER`] values a row, so the
//! evaluators never allocate.

use super::MAX_DEGREE;

/// Basis functions non-zero on one knot span: degree + 1 of them.
pub(crate) const MAX_ORDER: usize = MAX_DEGREE + 1;

/// One knot vector with its degree and control-point count `n`: the basis
/// N_{0,p} … N_{n−1,p} over the domain `[knots[p], knots[n]]`.
///
/// Built only from a checked knot vector (`knots.len() == n + p + 1`,
/// non-decreasing, finite, `knots[p] < knots[n]`, `p ≤ MAX_DEGREE`): every
/// knot difference the recurrences divide by is then at least the width of a
/// non-empty span, so no division is by zero.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Basis {
    degree: usize,
    count: usize,
    knots: Vec<f64>,
}

/// The non-zero basis functions at one parameter and their first and second
/// derivatives: `values[k][r]` is the k-th derivative of N_{span−p+r, p}.
#[derive(Clone, Copy, Debug)]
pub(crate) struct BasisJet {
    pub span: usize,
    pub values: [[f64; MAX_ORDER]; 3],
}

impl Basis {
    /// The basis of a checked knot vector (see [`Basis`]).
    pub(crate) fn new(degree: usize, count: usize, knots: Vec<f64>) -> Basis {
        debug_assert!((1..=MAX_DEGREE).contains(&degree));
        debug_assert_eq!(knots.len(), count + degree + 1);
        debug_assert!(knots[degree] < knots[count]);
        Basis {
            degree,
            count,
            knots,
        }
    }

    pub(crate) fn degree(&self) -> usize {
        self.degree
    }

    /// The parameter interval `[knots[p], knots[n]]`.
    pub(crate) fn bounds(&self) -> (f64, f64) {
        (self.knots[self.degree], self.knots[self.count])
    }

    /// The knot span s with `knots[s] ≤ t < knots[s + 1]`, `p ≤ s < n`, found
    /// by binary search (A2.1). Always a non-empty span: at the upper end of
    /// the domain the last non-empty one; a parameter outside the domain (or
    /// NaN) takes the span at the nearer end, whose polynomial piece then
    /// extends past it.
    pub(crate) fn span(&self, t: f64) -> usize {
        let (a, b) = self.bounds();
        let inner = &self.knots[self.degree..self.count];
        // `inner[0] = a ≤ t` (after the max) and `a < b`: at least one knot counts.
        let below = if t < b {
            let t = t.max(a);
            inner.partition_point(|&k| k <= t)
        } else {
            inner.partition_point(|&k| k < b)
        };
        self.degree + below - 1
    }

    /// The p + 1 basis functions non-zero on `span` at t (A2.2, BasisFuns).
    pub(crate) fn values(&self, span: usize, t: f64) -> [f64; MAX_ORDER] {
        let p = self.degree;
        let u = &self.knots;
        let mut n = [0.0; MAX_ORDER];
        let mut left = [0.0; MAX_ORDER];
        let mut right = [0.0; MAX_ORDER];
        n[0] = 1.0;
        for j in 1..=p {
            left[j] = t - u[span + 1 - j];
            right[j] = u[span + j] - t;
            let mut saved = 0.0;
            for r in 0..j {
                let temp = n[r] / (right[r + 1] + left[j - r]);
                n[r] = saved + right[r + 1] * temp;
                saved = left[j - r] * temp;
            }
            n[j] = saved;
        }
        n
    }

    /// The non-zero basis functions at t and their first and second
    /// derivatives (A2.3, DersBasisFuns, with n = 2 derivatives; those of
    /// order above p are zero).
    pub(crate) fn jet(&self, t: f64) -> BasisJet {
        const ORDERS: usize = 2;
        let p = self.degree;
        let span = self.span(t);
        let u = &self.knots;
        // ndu[j][r], r ≤ j: the knot differences; r > j… read as ndu[r][j]:
        // the basis functions of degree j (upper triangle).
        let mut ndu = [[0.0; MAX_ORDER]; MAX_ORDER];
        let mut left = [0.0; MAX_ORDER];
        let mut right = [0.0; MAX_ORDER];
        ndu[0][0] = 1.0;
        for j in 1..=p {
            left[j] = t - u[span + 1 - j];
            right[j] = u[span + j] - t;
            let mut saved = 0.0;
            for r in 0..j {
                ndu[j][r] = right[r + 1] + left[j - r];
                let temp = ndu[r][j - 1] / ndu[j][r];
                ndu[r][j] = saved + right[r + 1] * temp;
                saved = left[j - r] * temp;
            }
            ndu[j][j] = saved;
        }
        let mut ders = [[0.0; MAX_ORDER]; 3];
        for (j, d) in ders[0].iter_mut().enumerate().take(p + 1) {
            *d = ndu[j][p];
        }
        let top = ORDERS.min(p);
        let mut a = [[0.0; MAX_ORDER]; 2];
        for r in 0..=p {
            let (mut s1, mut s2) = (0, 1);
            a[0][0] = 1.0;
            for k in 1..=top {
                let mut d = 0.0;
                let rk = r as isize - k as isize;
                let pk = p - k;
                if rk >= 0 {
                    let rk = rk as usize;
                    a[s2][0] = a[s1][0] / ndu[pk + 1][rk];
                    d = a[s2][0] * ndu[rk][pk];
                }
                let j1 = if rk >= -1 { 1 } else { (-rk) as usize };
                let j2 = if r <= pk + 1 { k - 1 } else { p - r };
                for j in j1..=j2 {
                    let c = (rk + j as isize) as usize;
                    a[s2][j] = (a[s1][j] - a[s1][j - 1]) / ndu[pk + 1][c];
                    d += a[s2][j] * ndu[c][pk];
                }
                if r <= pk {
                    a[s2][k] = -a[s1][k - 1] / ndu[pk + 1][r];
                    d += a[s2][k] * ndu[r][pk];
                }
                ders[k][r] = d;
                std::mem::swap(&mut s1, &mut s2);
            }
        }
        // multiply by p! / (p − k)!
        let mut factor = p as f64;
        for (k, row) in ders.iter_mut().enumerate().take(top + 1).skip(1) {
            for d in row.iter_mut().take(p + 1) {
                *d *= factor;
            }
            factor *= (p - k) as f64;
        }
        BasisJet { span, values: ders }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn basis(p: usize, knots: &[f64]) -> Basis {
        Basis::new(p, knots.len() - p - 1, knots.to_vec())
    }

    /// N_{i,p}(t) by the Cox–de Boor recursion itself (with 0/0 = 0), over
    /// the whole knot vector: the definition the span-local algorithms
    /// compute. Right-continuous, so t must not be the domain's upper end.
    fn cox_de_boor(knots: &[f64], i: usize, p: usize, t: f64) -> f64 {
        if p == 0 {
            return if knots[i] <= t && t < knots[i + 1] {
                1.0
            } else {
                0.0
            };
        }
        let ratio = |num: f64, den: f64| if den == 0.0 { 0.0 } else { num / den };
        ratio(t - knots[i], knots[i + p] - knots[i]) * cox_de_boor(knots, i, p - 1, t)
            + ratio(knots[i + p + 1] - t, knots[i + p + 1] - knots[i + 1])
                * cox_de_boor(knots, i + 1, p - 1, t)
    }

    /// dN_{i,p}/dt = p [N_{i,p−1}/(t_{i+p} − t_i) − N_{i+1,p−1}/(t_{i+p+1} − t_{i+1})]
    /// (P&T Eq. 2.7), recursively for the k-th derivative.
    fn cox_de_boor_derivative(knots: &[f64], i: usize, p: usize, k: usize, t: f64) -> f64 {
        if k == 0 {
            return cox_de_boor(knots, i, p, t);
        }
        if p == 0 {
            return 0.0;
        }
        let ratio = |num: f64, den: f64| if den == 0.0 { 0.0 } else { num / den };
        p as f64
            * (ratio(
                cox_de_boor_derivative(knots, i, p - 1, k - 1, t),
                knots[i + p] - knots[i],
            ) - ratio(
                cox_de_boor_derivative(knots, i + 1, p - 1, k - 1, t),
                knots[i + p + 1] - knots[i + 1],
            ))
    }

    #[test]
    fn the_span_is_the_non_empty_one_holding_the_parameter() {
        let b = basis(2, &[0.0, 0.0, 0.0, 1.0, 1.0, 2.0, 3.0, 3.0, 3.0]);
        assert_eq!(b.bounds(), (0.0, 3.0));
        assert_eq!(b.span(0.0), 2);
        assert_eq!(b.span(0.5), 2);
        // the double knot 1: span 3 = [1, 1) is empty
        assert_eq!(b.span(1.0), 4);
        assert_eq!(b.span(1.5), 4);
        assert_eq!(b.span(2.0), 5);
        assert_eq!(b.span(3.0), 5);
        // outside: the end spans; NaN: a span, no panic
        assert_eq!(b.span(-1.0), 2);
        assert_eq!(b.span(7.0), 5);
        assert!((2..=5).contains(&b.span(f64::NAN)));
        // an unclamped vector whose domain end is a double knot
        let b = basis(2, &[0.0, 1.0, 2.0, 3.0, 4.0, 4.0, 5.0, 6.0]);
        assert_eq!(b.bounds(), (2.0, 4.0));
        assert_eq!(b.span(4.0), 3);
        assert_eq!(b.span(2.0), 2);
    }

    #[test]
    fn values_and_derivatives_match_the_cox_de_boor_recursion() {
        let vectors: [(usize, &[f64]); 4] = [
            (1, &[0.0, 0.0, 0.5, 2.0, 2.0]),
            (2, &[0.0, 0.0, 0.0, 1.0, 1.0, 2.5, 3.0, 3.0, 3.0]),
            (
                3,
                &[-1.0, -0.5, 0.0, 0.0, 0.3, 0.9, 0.9, 1.7, 2.0, 2.4, 3.0],
            ),
            (
                5,
                &[
                    0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.4, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0,
                ],
            ),
        ];
        for (p, knots) in vectors {
            let b = basis(p, knots);
            let (a, z) = b.bounds();
            for step in 0..200 {
                let t = a + (z - a) * step as f64 / 200.0;
                let jet = b.jet(t);
                let plain = b.values(b.span(t), t);
                assert_eq!(jet.span, b.span(t));
                for r in 0..=p {
                    let i = jet.span - p + r;
                    for k in 0..3 {
                        let want = cox_de_boor_derivative(knots, i, p, k, t);
                        let got = jet.values[k][r];
                        assert!(
                            (got - want).abs() <= 1e-11 * want.abs().max(1.0),
                            "p = {p}, N_{i} derivative {k} at {t}: {got} vs {want}"
                        );
                    }
                    assert!((plain[r] - jet.values[0][r]).abs() <= 1e-15);
                }
                // the partition of unity, and its derivatives vanish
                let sum = |k: usize| jet.values[k][..=p].iter().sum::<f64>();
                assert!((sum(0) - 1.0).abs() <= 1e-14, "{}", sum(0));
                assert!(sum(1).abs() <= 1e-11 && sum(2).abs() <= 1e-9);
            }
        }
    }

    #[test]
    fn derivatives_above_the_degree_are_zero() {
        let b = basis(1, &[0.0, 0.0, 0.4, 1.0, 1.0]);
        let jet = b.jet(0.7);
        assert_eq!(jet.values[2], [0.0; MAX_ORDER]);
        assert!((jet.values[1][0] + 1.0 / 0.6).abs() <= 1e-15);
        assert!((jet.values[1][1] - 1.0 / 0.6).abs() <= 1e-15);
    }

    #[test]
    fn the_highest_degree_evaluates() {
        let p = MAX_DEGREE;
        let mut knots = vec![0.0; p + 1];
        knots.extend([0.5]);
        knots.extend(vec![1.0; p + 1]);
        let b = basis(p, &knots);
        for t in [0.0, 0.25, 0.5, 0.75, 0.99] {
            let jet = b.jet(t);
            let sum: f64 = jet.values[0][..=p].iter().sum();
            assert!((sum - 1.0).abs() <= 1e-14);
            for (r, d) in jet.values[1][..=p].iter().enumerate() {
                let want = cox_de_boor_derivative(&knots, jet.span - p + r, p, 1, t);
                assert!(
                    (d - want).abs() <= 1e-9 * want.abs().max(1.0),
                    "{d} vs {want}"
                );
            }
        }
    }
}

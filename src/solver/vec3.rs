//! Small helpers on 3-vectors `[f64; 3]`: the surface geometry, the quality
//! metric, the projection onto a surface and the renderer all use them.
//!
//! Each is the plain formula, evaluated left to right, so results are the same
//! to the bit wherever it is used.

/// a · b.
#[inline]
pub fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// a − b.
#[inline]
pub fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// a × b.
#[inline]
pub fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// |a|.
#[inline]
pub fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

/// |a − b|².
#[inline]
pub fn dist2(a: [f64; 3], b: [f64; 3]) -> f64 {
    let d = sub(a, b);
    dot(d, d)
}

/// a / |a|, or `None` where |a| is 0 or not finite.
#[inline]
pub fn normalised(a: [f64; 3]) -> Option<[f64; 3]> {
    let len = norm(a);
    (len > 0.0 && len.is_finite()).then(|| a.map(|c| c / len))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn products_of_the_unit_vectors() {
        let (x, y, z) = ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]);
        assert_eq!(cross(x, y), z);
        assert_eq!(cross(y, z), x);
        assert_eq!(dot(x, y), 0.0);
        assert_eq!(norm([3.0, 4.0, 12.0]), 13.0);
        assert_eq!(dist2([1.0, 2.0, 3.0], [1.0, 0.0, 3.0]), 4.0);
        assert_eq!(normalised([0.0, 0.0, 2.0]), Some(z));
        assert_eq!(normalised([0.0; 3]), None);
        assert_eq!(normalised([f64::INFINITY, 0.0, 0.0]), None);
    }
}

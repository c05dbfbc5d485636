//! Sines and cosines, and arc cosines, of several arguments at once, bit
//! for bit those of musl's `sincos` and `acos` (the `libm` crate, from
//! FreeBSD's msun): for the surfaces whose (F, G) of Eq. 14 are
//! trigonometric in v, and for the corner angles of the quality.
//!
//! The assembly asks for (F, G) at the four quadrature points of every quad
//! in every iteration, and one call of `libm::sincos` costs about 85
//! instructions, most of them branches on the argument's range and the
//! call itself. Here the four arguments go through the same operations
//! side by side, with the range branches turned into selects, which the
//! compiler pairs into SIMD arithmetic:
//! - |x| ≲ π/4: no reduction, the kernels on (x, 0);
//! - π/4 ≲ |x| ≲ 3π/4: one subtraction of the 33-bit and the tail parts of
//!   π/2 (msun's `__rem_pio2` for n = ±1), the kernels on the head and tail
//!   of the remainder and the quadrant's swap;
//! - |x| < 2⁻²⁷ √2: (x, 1).
//!
//! An argument outside these (beyond 3π/4, close enough to ±π/2 that msun
//! takes its careful path, or not finite) is handed to `libm::sincos` on
//! its own, so every lane is the same bits as `libm::sincos` for every
//! argument; the tests compare them over the whole range and its edges.

/// msun's `e_acos.c`: π/2 in two parts, and its rational R(z)'s coefficients.
const PIO2_HI: f64 = f64::from_bits(0x3ff9_21fb_5444_2d18);
const PIO2_LO: f64 = f64::from_bits(0x3c91_a626_3314_5c07);
const PS0: f64 = f64::from_bits(0x3fc5_5555_5555_5555);
const PS1: f64 = f64::from_bits(0xbfd4_d612_03eb_6f7d);
const PS2: f64 = f64::from_bits(0x3fc9_c155_0e88_4455);
const PS3: f64 = f64::from_bits(0xbfa4_8228_b568_8f3b);
const PS4: f64 = f64::from_bits(0x3f49_efe0_7501_b288);
const PS5: f64 = f64::from_bits(0x3f02_3de1_0dfd_f709);
const QS1: f64 = f64::from_bits(0xc003_3a27_1c8a_2d4b);
const QS2: f64 = f64::from_bits(0x4000_2ae5_9c59_8ac8);
const QS3: f64 = f64::from_bits(0xbfe6_066c_1b8d_0159);
const QS4: f64 = f64::from_bits(0x3fb3_b8c5_b12e_9282);
/// |x| < 2⁻⁵⁷ (high word at most 0x3c600000), where acos x is π/2.
const ACOS_TINY: f64 = f64::from_bits(0x3c60_0001_0000_0000);

/// msun's `__kernel_sin` coefficients, as its hex words give them.
const S1: f64 = f64::from_bits(0xbfc5_5555_5555_5549);
const S2: f64 = f64::from_bits(0x3f81_1111_1110_f8a6);
const S3: f64 = f64::from_bits(0xbf2a_01a0_19c1_61d5);
const S4: f64 = f64::from_bits(0x3ec7_1de3_57b1_fe7d);
const S5: f64 = f64::from_bits(0xbe5a_e5e6_8a2b_9ceb);
const S6: f64 = f64::from_bits(0x3de5_d93a_5acf_d57c);
/// msun's `__kernel_cos` coefficients.
const C1: f64 = f64::from_bits(0x3fa5_5555_5555_554c);
const C2: f64 = f64::from_bits(0xbf56_c16c_16c1_5177);
const C3: f64 = f64::from_bits(0x3efa_01a0_19cb_1590);
const C4: f64 = f64::from_bits(0xbe92_7e4f_809c_52ad);
const C5: f64 = f64::from_bits(0x3e21_ee9e_bdb4_b1c4);
const C6: f64 = f64::from_bits(0xbda8_fae9_be88_38d4);
/// The first 33 bits of π/2, and π/2 minus them.
const PIO2_1: f64 = f64::from_bits(0x3ff9_21fb_5440_0000);
const PIO2_1T: f64 = f64::from_bits(0x3dd0_b461_1a62_6331);

/// The ranges of msun's high-word tests as bounds on |x| (the high word of
/// |x| is at most H exactly when |x| < the double whose high word is H + 1
/// and low word 0), so that the lanes compare doubles, which pair.
const NEAR: f64 = f64::from_bits(0x3fe9_21fc_0000_0000); // ix <= 0x3fe921fb, |x| ≲ π/4
const ONE_QUADRANT: f64 = f64::from_bits(0x4002_d97d_0000_0000); // ix <= 0x4002d97c, ≲ 3π/4
const CAREFUL_LO: f64 = f64::from_bits(0x3ff9_21fb_0000_0000); // ix == 0x3ff921fb, ≈ π/2:
const CAREFUL_HI: f64 = f64::from_bits(0x3ff9_21fc_0000_0000); // msun's careful path
const TINY: f64 = f64::from_bits(0x3e46_a09e_0000_0000); // ix < 0x3e46a09e, 2⁻²⁷ √2

/// Whether msun's `sincos` takes a path the lanes follow (no reduction, or
/// the n = ±1 one): false beyond 3π/4, in the careful band about ±π/2, and
/// for infinities and NaN.
#[inline]
fn in_lane_range(a: f64) -> bool {
    a < NEAR || (a < ONE_QUADRANT && !(CAREFUL_LO..CAREFUL_HI).contains(&a))
}

/// `if m { a } else { b }` on the bits, with an all-ones or all-zeros mask,
/// so that the lanes stay branch-free.
#[inline]
fn select(m: u64, a: f64, b: f64) -> f64 {
    f64::from_bits((a.to_bits() & m) | (b.to_bits() & !m))
}

/// The all-ones mask when `c`.
#[inline]
fn mask(c: bool) -> u64 {
    (c as u64).wrapping_neg()
}

/// (sin x, cos x) of every lane, the bits of `libm::sincos`.
#[inline]
pub fn sincos_lanes<const N: usize>(x: &[f64; N]) -> ([f64; N], [f64; N]) {
    let mut s = [0.0; N];
    let mut c = [0.0; N];
    let mut other = false;
    for k in 0..N {
        let xk = x[k];
        let a = xk.abs();
        other |= !in_lane_range(a);
        let near = mask(a < NEAR);
        let tiny = mask(a < TINY);
        // the quadrant of a reduced lane: +1 or −1 with the sign of x
        let n = f64::from_bits(1.0_f64.to_bits() | (xk.to_bits() & (1 << 63)));
        // msun's __rem_pio2 for n = ±1: z = x − π/2₁, y0 = z − π/2₁ₜ,
        // y1 = (z − y0) − π/2₁ₜ (added for x < 0; negating a constant is exact)
        let z = xk - n * PIO2_1;
        let y0 = z - n * PIO2_1T;
        let y1 = (z - y0) - n * PIO2_1T;
        let x0 = select(near, xk, y0);
        let y = select(near, 0.0, y1);
        // __kernel_sin(x0, y, iy), iy = 0 without reduction; __kernel_cos
        let (sin_plain, sin_reduced, cos) = kernels(x0, y);
        // quadrant 1: (c, −s); quadrant −1 (3 mod 4): (−c, s); a product
        // with ±1 is exact, signed zeros included
        let sk = select(near, sin_plain, n * cos);
        let ck = select(near, cos, -(n * sin_reduced));
        s[k] = select(tiny, xk, sk);
        c[k] = select(tiny, 1.0, ck);
    }
    if other {
        for k in 0..N {
            if !in_lane_range(x[k].abs()) {
                (s[k], c[k]) = libm::sincos(x[k]);
            }
        }
    }
    (s, c)
}

/// msun's range limits for a reduction by n π/2, n = 1 … 4, as bounds on |x|
/// (`ix` above 0x3fe921fb, 0x4002d97c, 0x400f6a7a, 0x4015fdbc), and the end
/// of the n = ±4 range (`ix <= 0x401c463b`, |x| ≲ 9π/4).
const WIDE: [f64; 4] = [
    NEAR,
    ONE_QUADRANT,
    f64::from_bits(0x400f_6a7b_0000_0000),
    f64::from_bits(0x4015_fdbd_0000_0000),
];
const WIDE_END: f64 = f64::from_bits(0x401c_463c_0000_0000);
/// msun's careful bands about π/2, π, 3π/2 and 2π (high words 0x3ff921fb,
/// 0x400921fb, 0x4012d97c, 0x401921fb), as [lo, hi) of |x|.
const BANDS: [(f64, f64); 4] = [
    (CAREFUL_LO, CAREFUL_HI),
    (
        f64::from_bits(0x4009_21fb_0000_0000),
        f64::from_bits(0x4009_21fc_0000_0000),
    ),
    (
        f64::from_bits(0x4012_d97c_0000_0000),
        f64::from_bits(0x4012_d97d_0000_0000),
    ),
    (
        f64::from_bits(0x4019_21fb_0000_0000),
        f64::from_bits(0x4019_21fc_0000_0000),
    ),
];

/// Whether msun's `sincos` takes a path [`sincos_wide_lanes`] follows: no
/// reduction, or one by n π/2 with |n| ≤ 4, out of the careful bands. The
/// tests are `&`, not `&&`, so that the lanes compare side by side.
#[inline]
fn in_wide_range(a: f64) -> bool {
    let mut ok = a < WIDE_END;
    for (lo, hi) in BANDS {
        ok &= !((a >= lo) & (a < hi));
    }
    ok
}

/// [`sincos_lanes`] for arguments up to |x| ≲ 9π/4 (an angle over a whole
/// turn, such as u on [0, 2π]): msun's reductions by n π/2 for |n| ≤ 4, each
/// one subtraction of n times the head and the tail of π/2, and the
/// quadrant n mod 4's swap and signs as selects. The bits of `libm::sincos`;
/// what lies beyond goes to it.
#[inline]
pub fn sincos_wide_lanes<const N: usize>(x: &[f64; N]) -> ([f64; N], [f64; N]) {
    let mut s = [0.0; N];
    let mut c = [0.0; N];
    let mut other = false;
    for k in 0..N {
        let xk = x[k];
        let a = xk.abs();
        other |= !in_wide_range(a);
        let near = mask(a < NEAR);
        let tiny = mask(a < TINY);
        // |n|: how many of msun's limits |x| passes; n has the sign of x
        let mut m = 0.0;
        for limit in WIDE {
            m += select(mask(a >= limit), 1.0, 0.0);
        }
        let negative = mask(xk.is_sign_negative());
        let n = f64::from_bits(m.to_bits() | (xk.to_bits() & (1 << 63)));
        // z = x − n π/2₁ (exact), y0 = z − n π/2₁ₜ, y1 = (z − y0) − n π/2₁ₜ
        let z = xk - n * PIO2_1;
        let y0 = z - n * PIO2_1T;
        let y1 = (z - y0) - n * PIO2_1T;
        let x0 = select(near, xk, y0);
        let y = select(near, 0.0, y1);
        let (sin_plain, sin_reduced, cos) = kernels(x0, y);
        let sin = select(near, sin_plain, sin_reduced);
        // q = n mod 4: (s, c), (c, −s), (−s, −c), (−c, s); a product with
        // ±1 is exact, signed zeros included
        let q = select(negative, 4.0 - m, m);
        let q = select(mask(q == 4.0), 0.0, q);
        let odd = mask((q == 1.0) | (q == 3.0));
        let sin_sign = select(mask(q >= 2.0), -1.0, 1.0);
        let cos_sign = select(mask((q == 1.0) | (q == 2.0)), -1.0, 1.0);
        let sk = sin_sign * select(odd, cos, sin);
        let ck = cos_sign * select(odd, sin, cos);
        s[k] = select(tiny, xk, sk);
        c[k] = select(tiny, 1.0, ck);
    }
    if other {
        for k in 0..N {
            if !in_wide_range(x[k].abs()) {
                (s[k], c[k]) = libm::sincos(x[k]);
            }
        }
    }
    (s, c)
}

/// msun's `__kernel_sin(x0, y, 0)`, `__kernel_sin(x0, y, 1)` and
/// `__kernel_cos(x0, y)` on the reduced argument x0 + y.
#[inline(always)]
fn kernels(x0: f64, y: f64) -> (f64, f64, f64) {
    let z = x0 * x0;
    let w = z * z;
    let r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    let v = z * x0;
    let sin_plain = x0 + v * (S1 + z * r);
    let sin_reduced = x0 - ((z * (0.5 * y - v * r) - y) - v * S1);
    let r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    let cos = w + (((1.0 - w) - hz) + (z * r - x0 * y));
    (sin_plain, sin_reduced, cos)
}

/// Whether |x| = `a` is below 1, where msun's `acos` takes a path the lanes
/// follow (false at ±1, beyond, and for NaN).
#[inline]
fn acos_in_lane_range(a: f64) -> bool {
    a < 1.0
}

/// arccos of every lane, the bits of `libm::acos`.
///
/// msun's three ranges side by side, the branches turned into selects:
/// |x| < ½: π/2 − (x + x R(x²)) in two parts; x ≤ −½: π − 2 asin √((1 + x)/2);
/// x ≥ ½: 2 asin √((1 − x)/2) with √ split into a 32-bit head and a
/// correction. R is evaluated once a lane, on x² or on (1 ∓ x)/2 as the
/// range wants. |x| < 2⁻⁵⁷ gives π/2; |x| ≥ 1 and NaN go to `libm::acos`.
#[inline]
pub fn acos_lanes<const N: usize>(x: &[f64; N]) -> [f64; N] {
    let mut out = [0.0; N];
    let mut other = false;
    for k in 0..N {
        let xk = x[k];
        let a = xk.abs();
        other |= !acos_in_lane_range(a);
        let inner = mask(a < 0.5);
        let negative = mask(xk.is_sign_negative());
        let z_outer = select(negative, (1.0 + xk) * 0.5, (1.0 - xk) * 0.5);
        let z = select(inner, xk * xk, z_outer);
        let p = z * (PS0 + z * (PS1 + z * (PS2 + z * (PS3 + z * (PS4 + z * PS5)))));
        let q = 1.0 + z * (QS1 + z * (QS2 + z * (QS3 + z * QS4)));
        let r = p / q;
        let s = z_outer.sqrt();
        let from_inner = PIO2_HI - (xk - (PIO2_LO - xk * r));
        let from_negative = 2.0 * (PIO2_HI - (s + (r * s - PIO2_LO)));
        let df = f64::from_bits(s.to_bits() & 0xffff_ffff_0000_0000);
        let c = (z - df * df) / (s + df);
        let from_positive = 2.0 * (df + (r * s + c));
        let outer = select(negative, from_negative, from_positive);
        let value = select(inner, from_inner, outer);
        out[k] = select(
            mask(a < ACOS_TINY),
            PIO2_HI + f64::from_bits(0x3870_0000_0000_0000),
            value,
        );
    }
    if other {
        for k in 0..N {
            if !acos_in_lane_range(x[k].abs()) {
                out[k] = libm::acos(x[k]);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn assert_same_wide(x: f64) {
        let (s, c) = sincos_wide_lanes(&[x]);
        let (es, ec) = libm::sincos(x);
        assert_eq!(
            (s[0].to_bits(), c[0].to_bits()),
            (es.to_bits(), ec.to_bits()),
            "wide sincos({x:e}) = ({}, {}), libm ({es}, {ec})",
            s[0],
            c[0]
        );
    }

    /// The wide lanes are libm's bits: a dense sweep over [−8, 8], every
    /// range limit and careful band a few ulps either side and the bands
    /// densely, and mixed lanes in one call.
    #[test]
    fn wide_lanes_are_libm_sincos_to_the_bit() {
        let n = 800_000;
        for i in 0..=n {
            assert_same_wide(-8.0 + 16.0 * i as f64 / n as f64);
        }
        let mut edges = vec![0.0, 5e-324, TINY, WIDE_END, 1e300, f64::INFINITY];
        edges.extend(WIDE);
        for (lo, hi) in BANDS {
            edges.extend([lo, hi]);
            let (lo, hi) = (lo.to_bits() - (1 << 28), hi.to_bits() + (1 << 28));
            for b in (lo..hi).step_by(((hi - lo) / 20_000) as usize) {
                assert_same_wide(f64::from_bits(b));
                assert_same_wide(-f64::from_bits(b));
            }
        }
        for e in edges {
            for d in -4_i64..=4 {
                let x = f64::from_bits((e.to_bits() as i64 + d).max(0) as u64);
                assert_same_wide(x);
                assert_same_wide(-x);
            }
        }
        let mixed = [0.3, 2.0, -1.2, 1e-9, 6.0, -4.0, 3.1, -5.5];
        let (s, c) = sincos_wide_lanes(&mixed);
        for k in 0..mixed.len() {
            let (es, ec) = libm::sincos(mixed[k]);
            assert_eq!(
                (s[k].to_bits(), c[k].to_bits()),
                (es.to_bits(), ec.to_bits())
            );
        }
        let (s, c) = sincos_wide_lanes(&[f64::NAN]);
        assert!(s[0].is_nan() && c[0].is_nan());
    }

    fn assert_same_acos(x: f64) {
        let got = acos_lanes(&[x])[0];
        let want = libm::acos(x);
        assert!(
            got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
            "acos({x:e}) = {got}, libm {want}"
        );
    }

    /// Every lane is libm's acos to the bit: a dense sweep over [−1.1, 1.1]
    /// and the edges of msun's ranges (±½, ±1, 2⁻⁵⁷, zeros), a few ulps
    /// either side, with NaN and infinities.
    #[test]
    fn lanes_are_libm_acos_to_the_bit() {
        let n = 400_000;
        for i in 0..=n {
            assert_same_acos(-1.1 + 2.2 * i as f64 / n as f64);
        }
        for e in [
            0.0,
            5e-324,
            0.5,
            1.0,
            f64::from_bits(0x3c60_0000_0000_0000),
            ACOS_TINY,
            1e-300,
        ] {
            for d in -4_i64..=4 {
                let x = f64::from_bits((e.to_bits() as i64 + d).max(0) as u64);
                assert_same_acos(x);
                assert_same_acos(-x);
            }
        }
        for x in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 2.0] {
            assert_same_acos(x);
        }
        let mixed = [0.3, -0.7, 0.9, -1.0];
        let got = acos_lanes(&mixed);
        for k in 0..4 {
            assert_eq!(got[k].to_bits(), libm::acos(mixed[k]).to_bits());
        }
    }

    fn assert_same_bits(x: f64) {
        let (s, c) = sincos_lanes(&[x]);
        let (es, ec) = libm::sincos(x);
        assert_eq!(
            (s[0].to_bits(), c[0].to_bits()),
            (es.to_bits(), ec.to_bits()),
            "sincos({x:e}) = ({}, {}), libm ({es}, {ec})",
            s[0],
            c[0]
        );
    }

    /// Every lane is libm's bits: a dense sweep over [−3, 3] (both sides of
    /// π/4, 3π/4 and the careful band around π/2), and beyond it, where
    /// lanes go to libm itself.
    #[test]
    fn lanes_are_libm_sincos_to_the_bit() {
        let n = 400_000;
        for i in 0..=n {
            let x = -3.5 + 7.0 * i as f64 / n as f64;
            assert_same_bits(x);
        }
        // four lanes at once, mixed ranges in one call
        let mixed = [0.3, 2.0, -1.2, 1e-9];
        let (s, c) = sincos_lanes(&mixed);
        for k in 0..4 {
            let (es, ec) = libm::sincos(mixed[k]);
            assert_eq!(
                (s[k].to_bits(), c[k].to_bits()),
                (es.to_bits(), ec.to_bits())
            );
        }
    }

    /// The edges of every branch, a few ulps either side: the range limits
    /// of msun's high-word tests, ±π/2 (the careful band), zeros, the tiny
    /// limit, subnormals, infinities and NaN.
    #[test]
    fn lanes_are_libm_sincos_at_the_edges() {
        let edges = [
            0.0,
            f64::MIN_POSITIVE,
            5e-324,
            f64::from_bits(0x3e46_a09e_0000_0000),
            std::f64::consts::FRAC_PI_4,
            f64::from_bits(0x3fe9_21fb_ffff_ffff),
            f64::from_bits(0x3fe9_21fc_0000_0000),
            std::f64::consts::FRAC_PI_2,
            f64::from_bits(0x3ff9_21fb_0000_0000),
            f64::from_bits(0x3ff9_21fc_0000_0000),
            3.0 * std::f64::consts::FRAC_PI_4,
            f64::from_bits(0x4002_d97c_ffff_ffff),
            f64::from_bits(0x4002_d97d_0000_0000),
            std::f64::consts::PI,
            1e300,
            f64::INFINITY,
        ];
        for e in edges {
            for d in -4_i64..=4 {
                let x = f64::from_bits((e.to_bits() as i64 + d).max(0) as u64);
                assert_same_bits(x);
                assert_same_bits(-x);
            }
        }
        // msun's careful band about π/2 (high word 0x3ff921fb), densely
        let (lo, hi) = (0x3ff9_21fa_f000_0000_u64, 0x3ff9_21fc_1000_0000_u64);
        for b in (lo..hi).step_by(((hi - lo) / 20_000) as usize) {
            assert_same_bits(f64::from_bits(b));
        }
        let (s, c) = sincos_lanes(&[f64::NAN]);
        assert!(s[0].is_nan() && c[0].is_nan());
    }
}

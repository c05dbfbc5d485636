//! Sines and cosines, arc cosines and exponentials of several arguments at
//! once, bit for bit those of musl's `sincos`, `acos` and `exp` (the `libm`
//! crate, from FreeBSD's msun): for the surfaces whose (F, G) of Eq. 14 are
//! trigonometric in v, for the table's tanh and sech², for the catalog's
//! positions, and for the corner angles of the quality.
//!
//! The assembly asks for (F, G) at the four quadrature points of every quad
//! in every iteration, and one call of `libm::sincos` costs about 85
//! instructions, most of them branches on the argument's range and the
//! call itself. Here the arguments go through the same operations side by
//! side, with the range branches turned into selects, which the compiler
//! pairs into SIMD arithmetic:
//! - |x| ≲ π/4: no reduction, the kernels on (x, 0);
//! - beyond, up to 3π/4 ([`sincos_lanes`]) or 9π/4 ([`sincos_wide_lanes`]):
//!   one subtraction of n times the 33-bit head and the tail of π/2
//!   (msun's `__rem_pio2` for |n| ≤ 1 or 4), the kernels on the head and
//!   tail of the remainder, and the quadrant's swap and signs;
//! - |x| < 2⁻²⁷ √2: (x, 1).
//!
//! An argument outside these (beyond the range, close enough to a multiple
//! of π/2 that msun takes its careful path, or not finite) is handed to
//! `libm::sincos` on its own, so every lane is the same bits as
//! `libm::sincos` for every argument; the tests compare them over the
//! whole range and its edges. [`acos_lanes`] and [`exp_lanes`] do the
//! same for `acos` and `exp`.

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

/// Whether msun's `sincos` takes a path the lanes follow: no reduction, or
/// one by n π/2 with |n| ≤ `STEPS`, out of the careful bands. The tests are
/// `&`, not `&&`, so that the lanes compare side by side.
#[inline]
fn in_lane_range<const STEPS: usize>(a: f64) -> bool {
    let end = if STEPS == 1 { ONE_QUADRANT } else { WIDE_END };
    let mut ok = a < end;
    for &(lo, hi) in &BANDS[..STEPS] {
        ok &= !((a >= lo) & (a < hi));
    }
    ok
}

/// (sin x, cos x) of every lane, the bits of `libm::sincos`, for |x| ≲ 3π/4
/// in the lanes (msun's reduction by ±π/2 at most), beyond by `libm`.
#[inline]
pub fn sincos_lanes<const N: usize>(x: &[f64; N]) -> ([f64; N], [f64; N]) {
    sincos_reduced::<N, 1>(x)
}

/// [`sincos_lanes`] for arguments up to |x| ≲ 9π/4 in the lanes (an angle
/// over a whole turn, such as u on [0, 2π]): msun's reductions by n π/2 for
/// |n| ≤ 4.
#[inline]
pub fn sincos_wide_lanes<const N: usize>(x: &[f64; N]) -> ([f64; N], [f64; N]) {
    sincos_reduced::<N, 4>(x)
}

/// msun's `sincos` on N lanes with its reductions by n π/2 for |n| ≤ `STEPS`,
/// each one subtraction of n times the head and the tail of π/2, and the
/// quadrant n mod 4's swap and signs as selects; what lies beyond goes to
/// `libm::sincos`.
#[inline(always)]
fn sincos_reduced<const N: usize, const STEPS: usize>(x: &[f64; N]) -> ([f64; N], [f64; N]) {
    let mut s = [0.0; N];
    let mut c = [0.0; N];
    let mut other = false;
    for k in 0..N {
        let xk = x[k];
        let a = xk.abs();
        other |= !in_lane_range::<STEPS>(a);
        let near = mask(a < NEAR);
        let tiny = mask(a < TINY);
        // |n|: how many of msun's limits |x| passes; n has the sign of x
        let mut m = 0.0;
        for &limit in &WIDE[..STEPS] {
            m += select(mask(a >= limit), 1.0, 0.0);
        }
        let negative = mask(xk.is_sign_negative());
        let n = f64::from_bits(m.to_bits() | (xk.to_bits() & (1 << 63)));
        // z = x − n π/2₁ (exact), y0 = z − n π/2₁ₜ, y1 = (z − y0) − n π/2₁ₜ
        // (msun's products; for x < 0 their negations, which are exact)
        let z = xk - n * PIO2_1;
        let y0 = z - n * PIO2_1T;
        let y1 = (z - y0) - n * PIO2_1T;
        let x0 = select(near, xk, y0);
        let y = select(near, 0.0, y1);
        // __kernel_sin(x0, y, iy), iy = 0 without reduction; __kernel_cos
        let (sin_plain, sin_reduced, cos) = kernels(x0, y);
        // q = n mod 4: (s, c), (c, −s), (−s, −c), (−c, s); a product with
        // ±1 is exact, signed zeros included
        let (sk, ck) = if STEPS == 1 {
            // a reduced lane has n = ±1: (c, −s) or (−c, s)
            (
                select(near, sin_plain, n * cos),
                select(near, cos, -(n * sin_reduced)),
            )
        } else {
            let sin = select(near, sin_plain, sin_reduced);
            let q = select(negative, 4.0 - m, m);
            let q = select(mask(q == 4.0), 0.0, q);
            let odd = mask((q == 1.0) | (q == 3.0));
            let sin_sign = select(mask(q >= 2.0), -1.0, 1.0);
            let cos_sign = select(mask((q == 1.0) | (q == 2.0)), -1.0, 1.0);
            (
                sin_sign * select(odd, cos, sin),
                cos_sign * select(odd, sin, cos),
            )
        };
        s[k] = select(tiny, xk, sk);
        c[k] = select(tiny, 1.0, ck);
    }
    if other {
        for k in 0..N {
            if !in_lane_range::<STEPS>(x[k].abs()) {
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
///
/// When every lane is in the inner range (a quad's corners between 60° and
/// 120°, as in nearly every cell of a quad mesh), only that range's formula
/// is evaluated: the outer ranges' square root and divisions are skipped,
/// and the bits are the ones the selects would have picked.
#[inline]
pub fn acos_lanes<const N: usize>(x: &[f64; N]) -> [f64; N] {
    if x.iter().fold(true, |all, xk| all & (xk.abs() < 0.5)) {
        return std::array::from_fn(|k| {
            let xk = x[k];
            acos_tiny_or(xk, acos_inner(xk, acos_ratio(xk * xk)))
        });
    }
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
        let r = acos_ratio(z);
        let s = z_outer.sqrt();
        let from_inner = acos_inner(xk, r);
        let from_negative = 2.0 * (PIO2_HI - (s + (r * s - PIO2_LO)));
        let df = f64::from_bits(s.to_bits() & 0xffff_ffff_0000_0000);
        let c = (z - df * df) / (s + df);
        let from_positive = 2.0 * (df + (r * s + c));
        let outer = select(negative, from_negative, from_positive);
        let value = select(inner, from_inner, outer);
        out[k] = acos_tiny_or(xk, value);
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

/// msun's rational approximation R(z) = p(z) / q(z) of `e_acos.c`.
#[inline(always)]
fn acos_ratio(z: f64) -> f64 {
    let p = z * (PS0 + z * (PS1 + z * (PS2 + z * (PS3 + z * (PS4 + z * PS5)))));
    let q = 1.0 + z * (QS1 + z * (QS2 + z * (QS3 + z * QS4)));
    p / q
}

/// π/2 (msun's rounding of it) for |x| < 2⁻⁵⁷, else `value`.
#[inline(always)]
fn acos_tiny_or(x: f64, value: f64) -> f64 {
    select(
        mask(x.abs() < ACOS_TINY),
        PIO2_HI + f64::from_bits(0x3870_0000_0000_0000),
        value,
    )
}

/// acos x for |x| < ½ from R(x²): π/2 − (x + x R(x²)) in two parts.
#[inline(always)]
fn acos_inner(x: f64, r: f64) -> f64 {
    PIO2_HI - (x - (PIO2_LO - x * r))
}

/// msun's `e_exp.c`: ln 2 in two parts, 1/ln 2, and the coefficients of
/// its rational approximation R(r²) on [0, ½ ln 2].
const LN2HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
const LN2LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
const INVLN2: f64 = f64::from_bits(0x3ff7_1547_652b_82fe);
const P1: f64 = f64::from_bits(0x3fc5_5555_5555_553e);
const P2: f64 = f64::from_bits(0xbf66_c16c_16be_bd93);
const P3: f64 = f64::from_bits(0x3f11_566a_af25_de2c);
const P4: f64 = f64::from_bits(0xbebb_bd41_c5d2_6bf1);
const P5: f64 = f64::from_bits(0x3e66_3769_72be_a4d0);
/// msun's `exp` ranges as bounds on |x| (high words above 0x3e300000,
/// 0x3fd62e42, at least 0x3ff0a2b2, below 0x4086232b): 2⁻²⁸, ½ ln 2,
/// 1.5 ln 2, and 708.39, beyond which it over- or underflows.
const EXP_TINY: f64 = f64::from_bits(0x3e30_0001_0000_0000);
const EXP_HALF_LN2: f64 = f64::from_bits(0x3fd6_2e43_0000_0000);
const EXP_ONE_AND_HALF_LN2: f64 = f64::from_bits(0x3ff0_a2b2_0000_0000);
const EXP_END: f64 = f64::from_bits(0x4086_232b_0000_0000);

/// Whether |x| = `a` is inside msun's `exp` ranges that the lanes follow
/// (false from 708.39 on, where it over- or underflows, and for NaN).
#[inline]
fn exp_in_lane_range(a: f64) -> bool {
    a < EXP_END
}

/// eˣ of every lane, the bits of `libm::exp`.
///
/// msun's reduction x = k ln 2 + r with |r| ≤ ½ ln 2 (k = 0 for
/// |x| ≤ ½ ln 2, ±1 up to 1.5 ln 2, else the truncation of x/ln 2 ± ½), the
/// rational approximation on r, and the scale 2ᵏ, which for |x| < 708.39
/// is a normal number, so msun's `scalbn` is the one product y · 2ᵏ (and
/// y itself at k = 0). |x| ≤ 2⁻²⁸ gives 1 + x; from 708.39 on, and NaN,
/// go to `libm::exp`.
#[inline]
pub fn exp_lanes<const N: usize>(x: &[f64; N]) -> [f64; N] {
    let mut out = [0.0; N];
    let mut other = false;
    for k in 0..N {
        // a lane outside the range (or NaN) is computed at 0 and replaced
        // below, so the conversion to an integer sees the range only
        let inside = exp_in_lane_range(x[k].abs());
        other |= !inside;
        let xk = select(mask(inside), x[k], 0.0);
        let a = xk.abs();
        let half = f64::from_bits(0.5f64.to_bits() | (xk.to_bits() & (1 << 63)));
        let one = f64::from_bits(1.0f64.to_bits() | (xk.to_bits() & (1 << 63)));
        // SAFETY: |x| < 708.39, so |x/ln 2 ± ½| < 1023, an i32; the
        // conversion truncates as C's, and without the saturating cast's
        // clamps it pairs lanes (cvttpd2dq)
        let truncated = f64::from(unsafe { (INVLN2 * xk + half).to_int_unchecked::<i32>() });
        let n = select(
            mask(a >= EXP_ONE_AND_HALF_LN2),
            truncated,
            select(mask(a >= EXP_HALF_LN2), one, 0.0),
        );
        // n ln2hi is exact; at n = 0, hi = x and lo = +0 as in msun
        let hi = xk - n * LN2HI;
        let lo = n * LN2LO;
        let r = hi - lo;
        let rr = r * r;
        let c = r - rr * (P1 + rr * (P2 + rr * (P3 + rr * (P4 + rr * P5))));
        let y = 1.0 + (r * c / (2.0 - c) - lo + hi);
        // 2ⁿ from its exponent bits (n is an integer in [−1022, 1022] here)
        let scale = f64::from_bits((((n as i64) + 0x3ff) as u64 & 0x7ff) << 52);
        out[k] = select(mask(a < EXP_TINY), 1.0 + xk, y * scale);
    }
    if other {
        for k in 0..N {
            if !exp_in_lane_range(x[k].abs()) {
                out[k] = libm::exp(x[k]);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A lanes function of sines and cosines, on N lanes.
    type SinCos<const N: usize> = fn(&[f64; N]) -> ([f64; N], [f64; N]);

    /// `f` gives libm's bits at x (NaN for NaN).
    fn assert_sincos_is_libm(f: SinCos<1>, x: f64) {
        let (s, c) = f(&[x]);
        let (es, ec) = libm::sincos(x);
        let same = |a: f64, b: f64| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
        assert!(
            same(s[0], es) && same(c[0], ec),
            "sincos({x:e}) = ({}, {}), libm ({es}, {ec})",
            s[0],
            c[0]
        );
    }

    /// A dense sweep over [−to, to]; the `edges` and the careful `bands`'
    /// ends a few ulps either side, both signs; the bands themselves densely.
    fn sweep(check: impl Fn(f64), to: f64, edges: &[f64], bands: &[(f64, f64)]) {
        let n = 800_000;
        for i in 0..=n {
            check(-to + 2.0 * to * i as f64 / n as f64);
        }
        let mut edges = edges.to_vec();
        for &(lo, hi) in bands {
            edges.extend([lo, hi]);
            let (lo, hi) = (lo.to_bits() - (1 << 28), hi.to_bits() + (1 << 28));
            for b in (lo..hi).step_by(((hi - lo) / 20_000) as usize) {
                check(f64::from_bits(b));
                check(-f64::from_bits(b));
            }
        }
        for e in edges {
            for d in -4_i64..=4 {
                let x = f64::from_bits((e.to_bits() as i64 + d).max(0) as u64);
                check(x);
                check(-x);
            }
        }
        check(f64::NAN);
    }

    /// One lane of `lanes` gives libm's `f` to the bit at x (NaN for NaN).
    fn assert_one_lane_is_libm(
        name: &str,
        lanes: fn(&[f64; 1]) -> [f64; 1],
        f: fn(f64) -> f64,
        x: f64,
    ) {
        let (got, want) = (lanes(&[x])[0], f(x));
        assert!(
            got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
            "{name}({x:e}) = {got:e}, libm {want:e}"
        );
    }

    /// Several lanes at once, of mixed ranges, are each libm's bits.
    fn assert_mixed_lanes_are_libm<const N: usize>(f: SinCos<N>) {
        let mixed: [f64; N] = std::array::from_fn(|k| (k as f64 * 1.37 - 2.9) * 1.9);
        let (s, c) = f(&mixed);
        for k in 0..N {
            let (es, ec) = libm::sincos(mixed[k]);
            assert_eq!(
                (s[k].to_bits(), c[k].to_bits()),
                (es.to_bits(), ec.to_bits())
            );
        }
    }

    const SINCOS_EDGES: [f64; 7] = [
        0.0,
        5e-324,
        f64::MIN_POSITIVE,
        TINY,
        WIDE_END,
        1e300,
        f64::INFINITY,
    ];

    /// [`sincos_lanes`] is libm's bits everywhere: π/4, 3π/4 and the band
    /// about π/2 inside its range, and beyond it, where lanes go to libm.
    #[test]
    fn lanes_are_libm_sincos_to_the_bit() {
        let check = |x| assert_sincos_is_libm(sincos_lanes, x);
        sweep(check, 8.0, &[&SINCOS_EDGES[..], &WIDE[..]].concat(), &BANDS);
        assert_mixed_lanes_are_libm::<8>(sincos_lanes);
    }

    /// [`sincos_wide_lanes`] likewise, over its reductions up to 9π/4 and
    /// all four careful bands.
    #[test]
    fn wide_lanes_are_libm_sincos_to_the_bit() {
        let check = |x| assert_sincos_is_libm(sincos_wide_lanes, x);
        sweep(check, 8.0, &[&SINCOS_EDGES[..], &WIDE[..]].concat(), &BANDS);
        assert_mixed_lanes_are_libm::<8>(sincos_wide_lanes);
    }

    /// [`acos_lanes`] is libm's acos to the bit: over [−1.1, 1.1], msun's
    /// range edges (±½, ±1, 2⁻⁵⁷, zeros), NaN and infinities.
    #[test]
    fn lanes_are_libm_acos_to_the_bit() {
        let check = |x| assert_one_lane_is_libm("acos", acos_lanes, libm::acos, x);
        let edges = [
            0.0,
            5e-324,
            0.5,
            1.0,
            f64::from_bits(0x3c60_0000_0000_0000),
            ACOS_TINY,
            1e-300,
            2.0,
            f64::INFINITY,
        ];
        sweep(check, 1.1, &edges, &[]);
        // the same sweep with a second lane outside the inner range, so that
        // inner lanes also go through the selects of the general path
        let beside_outer = |x: f64| {
            let (got, want) = (acos_lanes(&[x, 0.75])[0], libm::acos(x));
            assert!(
                got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
                "acos({x:e}) beside 0.75 = {got:e}, libm {want:e}"
            );
        };
        sweep(beside_outer, 1.1, &edges, &[]);
        let inner = [0.3, -0.2, 1e-20, -0.499_999_999_999_999_9];
        let got = acos_lanes(&inner);
        for k in 0..4 {
            assert_eq!(got[k].to_bits(), libm::acos(inner[k]).to_bits());
        }
        let mixed = [0.3, -0.7, 0.9, -1.0];
        let got = acos_lanes(&mixed);
        for k in 0..4 {
            assert_eq!(got[k].to_bits(), libm::acos(mixed[k]).to_bits());
        }
    }

    /// [`exp_lanes`] is libm's exp to the bit: over [−40, 40] (the table's
    /// arguments are in [−70, 0]), the far ends up to ±750, msun's range
    /// edges (2⁻²⁸, ½ ln 2, 1.5 ln 2, 708.39, overflow and underflow), zeros,
    /// NaN and infinities.
    #[test]
    fn lanes_are_libm_exp_to_the_bit() {
        let check = |x| assert_one_lane_is_libm("exp", exp_lanes, libm::exp, x);
        let edges = [
            0.0,
            5e-324,
            f64::MIN_POSITIVE,
            f64::from_bits(0x3e30_0000_ffff_ffff),
            EXP_TINY,
            f64::from_bits(0x3fd6_2e42_ffff_ffff),
            EXP_HALF_LN2,
            0.5 * std::f64::consts::LN_2,
            1.5 * std::f64::consts::LN_2,
            EXP_ONE_AND_HALF_LN2,
            std::f64::consts::LN_2,
            1.0,
            700.0,
            708.0,
            f64::from_bits(0x4086_232a_ffff_ffff),
            EXP_END,
            709.782_712_893_384,
            745.133_219_101_941_1,
            f64::INFINITY,
        ];
        sweep(check, 40.0, &edges, &[]);
        sweep(check, 750.0, &[], &[]);
        let mixed = [-35.0, -0.2, 1e-9, 3.0, -708.0, 0.4, -1.2, 12.5];
        let got = exp_lanes(&mixed);
        for k in 0..8 {
            assert_eq!(got[k].to_bits(), libm::exp(mixed[k]).to_bits());
        }
    }
}

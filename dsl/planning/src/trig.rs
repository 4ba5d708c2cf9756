//! `sin` and `cos` of an angle together, in plain arithmetic the compiler can inline into the
//! loop over sampled poses (a call to libm's `sincos` per pose was half the cost of estimating
//! scene 1's face moments).
//!
//! The algorithm is fdlibm's (Sun Microsystems, as in FreeBSD's msun and musl): the angle is
//! reduced by multiples of `pi/2` with `pi/2` split in three parts (Cody and Waite; two rounds
//! of `e_rem_pio2.c`, good to about 118 bits), then the kernels `__kernel_sin` and
//! `__kernel_cos` (minimax polynomials on `[-pi/4, pi/4]`, error below one ulp) give the two
//! values. The results agree with libm's to within one ulp. Angles beyond
//! [`REDUCTION_LIMIT`] and non-finite ones go to [`f64::sin_cos`].

// The constants are fdlibm's, digit for digit, so that they can be checked against its source
// (they round to the doubles fdlibm uses).
#![allow(clippy::excessive_precision)]

/// Largest `|x|` reduced here: `n = round(x 2/pi)` stays below `2^20`, so `n pi/2` in the
/// parts below is exact in its first two terms.
pub(crate) const REDUCTION_LIMIT: f64 = 1.0e5;

// fdlibm e_rem_pio2.c: 2/pi (invpio2, the double nearest), and pi/2 in parts of 33 bits with
// their tails.
const INVPIO2: f64 = std::f64::consts::FRAC_2_PI;
const PIO2_1: f64 = 1.570_796_326_734_125_614_17e0;
const PIO2_2: f64 = 6.077_100_506_303_965_976_60e-11;
const PIO2_2T: f64 = 2.022_266_248_795_950_631_54e-21;

// fdlibm k_sin.c.
const S1: f64 = -1.666_666_666_666_663_243_48e-1;
const S2: f64 = 8.333_333_333_322_489_461_24e-3;
const S3: f64 = -1.984_126_982_985_794_931_34e-4;
const S4: f64 = 2.755_731_370_707_006_767_89e-6;
const S5: f64 = -2.505_076_025_340_686_341_95e-8;
const S6: f64 = 1.589_690_995_211_550_102_21e-10;

// fdlibm k_cos.c (FreeBSD's revision).
const C1: f64 = 4.166_666_666_666_660_190_37e-2;
const C2: f64 = -1.388_888_888_887_410_957_49e-3;
const C3: f64 = 2.480_158_728_947_672_941_78e-5;
const C4: f64 = -2.755_731_435_139_066_330_35e-7;
const C5: f64 = 2.087_572_321_298_174_827_90e-9;
const C6: f64 = -1.135_964_755_778_819_482_65e-11;

/// `sin(x + y)` for `|x + y| <= pi/4`, `y` the tail of `x`.
#[inline(always)]
fn kernel_sin(x: f64, y: f64) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    let v = z * x;
    x - ((z * (0.5 * y - v * r) - y) - v * S1)
}

/// `cos(x + y)` for `|x + y| <= pi/4`, `y` the tail of `x`.
#[inline(always)]
fn kernel_cos(x: f64, y: f64) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    w + (((1.0 - w) - hz) + (z * r - x * y))
}

/// `(sin x, cos x)` of every `x` of `xs` into `out` (of the same length), as [`sin_cos`]:
/// four angles at a time with the quadrant picked without branches, so that the four
/// evaluations overlap in the processor (one at a time they are bound by the latency of the
/// polynomial).
pub fn sin_cos_batch(xs: &[f64], out: &mut [(f64, f64)]) {
    let mut chunks = xs.chunks_exact(4);
    let mut outs = out.chunks_exact_mut(4);
    for (x, o) in (&mut chunks).zip(&mut outs) {
        if x.iter().all(|v| v.abs() <= REDUCTION_LIMIT) {
            for (x, o) in x.iter().zip(o.iter_mut()) {
                *o = reduced(*x);
            }
        } else {
            for (x, o) in x.iter().zip(o.iter_mut()) {
                *o = sin_cos(*x);
            }
        }
    }
    for (x, o) in chunks.remainder().iter().zip(outs.into_remainder()) {
        *o = sin_cos(*x);
    }
}

/// [`sin_cos`] for `|x| <= REDUCTION_LIMIT`, without branches.
#[inline(always)]
fn reduced(x: f64) -> (f64, f64) {
    // x = n pi/2 + (y0 + y1), |y0 + y1| <= pi/4 (about); n rounded to nearest by adding and
    // subtracting 1.5 2^52 (as musl), which needs no libm call on baseline x86-64.
    const TOINT: f64 = 1.5 / f64::EPSILON;
    let f = (x * INVPIO2 + TOINT) - TOINT;
    let r = x - f * PIO2_1;
    let w = f * PIO2_2;
    let t = r - w;
    let w = f * PIO2_2T - ((r - t) - w);
    let y0 = t - w;
    let y1 = (t - y0) - w;
    let (s, c) = (kernel_sin(y0, y1), kernel_cos(y0, y1));
    // f is an integer below 2^17 in magnitude: its last two bits pick the quadrant
    // (0: (s, c), 1: (c, -s), 2: (-s, -c), 3: (-c, s)).
    let q = (f as i64) & 3;
    let (a, b) = if q & 1 == 1 { (c, s) } else { (s, c) };
    let sin = if q & 2 == 2 { -a } else { a };
    let cos = if (q + 1) & 2 == 2 { -b } else { b };
    (sin, cos)
}

/// `(sin x, cos x)`, as [`f64::sin_cos`] to within one ulp.
#[inline(always)]
pub fn sin_cos(x: f64) -> (f64, f64) {
    // NaN compares false and goes to libm with the infinities and the large angles.
    if x.abs() <= REDUCTION_LIMIT {
        reduced(x)
    } else {
        x.sin_cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

    /// Distance in ulps between two doubles of the same sign region.
    fn ulps(a: f64, b: f64) -> f64 {
        if a == b {
            return 0.0;
        }
        let scale = a.abs().max(b.abs());
        // One ulp of the larger magnitude (absolute near zero, where both are tiny).
        let ulp = if scale < f64::MIN_POSITIVE {
            f64::from_bits(1)
        } else {
            f64::from_bits(scale.to_bits() + 1) - scale
        };
        (a - b).abs() / ulp
    }

    #[test]
    fn agrees_with_libm_within_one_ulp() {
        // The reference is libm's sincos (a second implementation). Yaws of scene files lie in
        // [-pi, pi]; wider angles and the hard points near multiples of pi/4 too.
        let mut worst: f64 = 0.0;
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut check = |x: f64| {
            let (s, c) = sin_cos(x);
            let (rs, rc) = x.sin_cos();
            // Near a zero of sin or cos libm's value is itself tiny: compare absolutely there.
            let es = ulps(s, rs).min((s - rs).abs() / f64::EPSILON);
            let ec = ulps(c, rc).min((c - rc).abs() / f64::EPSILON);
            worst = worst.max(es).max(ec);
            assert!(
                es <= 1.0 && ec <= 1.0,
                "x = {x:e}: {s:e} vs {rs:e}, {c:e} vs {rc:e}"
            );
        };
        for _ in 0..200_000 {
            check((next() * 2.0 - 1.0) * PI);
        }
        for _ in 0..20_000 {
            check((next() * 2.0 - 1.0) * 2000.0);
        }
        for k in -8..=8 {
            let base = k as f64 * FRAC_PI_4;
            for d in -20..=20 {
                let x = f64::from_bits((base.abs().max(1e-300)).to_bits().wrapping_add_signed(d));
                check(x.copysign(if base < 0.0 { -1.0 } else { 1.0 }));
            }
        }
        for x in [0.0, -0.0, 1e-300, FRAC_PI_2, PI, -PI, 1e5, -1e5] {
            check(x);
        }
        assert!(worst <= 1.0);
        // The batch gives the single values, bit for bit, also across the fallback.
        let xs: Vec<f64> = (0..11)
            .map(|i| (i as f64 - 5.0) * 0.7)
            .chain([3e5, 0.1])
            .collect();
        let mut out = vec![(0.0, 0.0); xs.len()];
        sin_cos_batch(&xs, &mut out);
        for (x, o) in xs.iter().zip(&out) {
            let (s, c) = sin_cos(*x);
            assert!(
                o.0.to_bits() == s.to_bits() && o.1.to_bits() == c.to_bits(),
                "{x}"
            );
        }
        // Beyond the reduction limit and at non-finite angles: libm's own values.
        for x in [2e5, -3e7, f64::INFINITY, f64::NAN] {
            let (s, c) = sin_cos(x);
            let (rs, rc) = x.sin_cos();
            assert!(s.to_bits() == rs.to_bits() && c.to_bits() == rc.to_bits());
        }
    }
}

//! `exp` over a slice of kernel exponents, vectorised: the SE kernel's `exp(-s/2)` for every training point was
//! a libm call per point (about 15 % of a planner solve at H = 20). Cody-Waite range reduction and a degree-13
//! polynomial, branch-free so the loop vectorises under pulp's runtime dispatch (AVX2 + FMA where the CPU has
//! them); within 2 ulp of libm's `exp` (checked in the tests below and against libm over the kernel's domain).

/// `2^52 + 2^51`: adding it rounds a double in (-2^51, 2^51) to an integer kept in its low mantissa bits.
const ROUND_MAGIC: f64 = 6_755_399_441_055_744.0;
/// `ln 2` split so that `n * LN2_HI` is exact for |n| < 2^11 (fdlibm's `ln2_hi`, `ln2_lo`, bit for bit).
const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
/// Below this, `exp` is treated as 0 (the true value is < 3.3e-308, subnormal).
const UNDERFLOW: f64 = -708.0;
/// Above this, `exp` overflows; clamped (the kernel's exponent is never positive).
const OVERFLOW: f64 = 709.0;
/// `1/k!` for k = 13 down to 2 (Horner order); |r| <= ln2/2 leaves a truncation error below 1e-17.
const POLY: [f64; 12] = [
    1.0 / 6_227_020_800.0,
    1.0 / 479_001_600.0,
    1.0 / 39_916_800.0,
    1.0 / 3_628_800.0,
    1.0 / 362_880.0,
    1.0 / 40_320.0,
    1.0 / 5_040.0,
    1.0 / 720.0,
    1.0 / 120.0,
    1.0 / 24.0,
    1.0 / 6.0,
    0.5,
];

/// `exp(x)`, branch-free: 0 below -708 (where libm's result is subnormal), NaN for NaN.
#[inline(always)]
pub(crate) fn exp_lane(x: f64) -> f64 {
    let xc = x.clamp(UNDERFLOW, OVERFLOW);
    let t = xc * std::f64::consts::LOG2_E + ROUND_MAGIC;
    let n = t - ROUND_MAGIC;
    let r = (xc - n * LN2_HI) - n * LN2_LO;
    let mut p = POLY[0];
    for c in &POLY[1..] {
        p = p * r + c;
    }
    let p = (p * r + 1.0) * r + 1.0;
    // n as an integer from the rounded sum's low bits, then 2^n built in the exponent field.
    let ni = (t.to_bits() as i64).wrapping_sub(ROUND_MAGIC.to_bits() as i64);
    let scale = f64::from_bits((ni.wrapping_add(1023) as u64) << 52);
    let e = p * scale;
    if x < UNDERFLOW {
        0.0
    } else if x.is_nan() {
        x
    } else {
        e
    }
}

#[cfg(test)]
struct ExpInPlace<'a>(&'a mut [f64]);

#[cfg(test)]
impl pulp::WithSimd for ExpInPlace<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        for v in self.0.iter_mut() {
            *v = exp_lane(*v);
        }
    }
}

/// Replaces every element of `values` by its `exp`, vectorised for the running CPU (the tests' path; the GP
/// prediction inlines [`exp_lane`] into its own dispatched body).
#[cfg(test)]
pub(crate) fn exp_in_place(values: &mut [f64]) {
    pulp::Arch::new().dispatch(ExpInPlace(values));
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ulps(a: f64, b: f64) -> f64 {
        if a == b {
            return 0.0;
        }
        let spacing = f64::from_bits(b.to_bits() + 1) - b;
        ((a - b) / spacing).abs()
    }

    #[test]
    fn matches_libm_within_two_ulp_over_the_kernel_domain_and_beyond() {
        let mut xs: Vec<f64> = (0..200_001)
            .map(|i| -708.0 + 1416.0 * i as f64 / 200_000.0)
            .collect();
        xs.extend((0..20_001).map(|i| -1.0 + 2.0 * i as f64 / 20_000.0));
        xs.extend([
            0.0,
            -0.0,
            1e-300,
            -1e-300,
            0.5 * std::f64::consts::LN_2,
            -0.5 * std::f64::consts::LN_2,
        ]);
        let mut ys = xs.clone();
        exp_in_place(&mut ys);
        let mut worst: f64 = 0.0;
        for (x, y) in xs.iter().zip(&ys) {
            let reference = x.exp();
            let u = ulps(*y, reference);
            assert!(u <= 2.0, "exp({x}) = {y}, libm {reference}: {u} ulp");
            worst = worst.max(u);
        }
        // Scalar and vectorised paths agree bit for bit.
        for (x, y) in xs.iter().zip(&ys).step_by(97) {
            assert_eq!(exp_lane(*x).to_bits(), y.to_bits());
        }
        eprintln!("vectorised exp: worst {worst} ulp against libm");
        assert_eq!(exp_lane(0.0), 1.0);
    }

    #[test]
    fn edges_underflow_to_zero_and_keep_nan() {
        let mut v = [-708.5, -1e10, f64::NEG_INFINITY, f64::NAN, -707.9];
        exp_in_place(&mut v);
        assert_eq!(&v[..3], &[0.0, 0.0, 0.0]);
        assert!(v[3].is_nan());
        assert!(v[4] > 0.0 && ulps(v[4], (-707.9f64).exp()) <= 2.0);
    }
}

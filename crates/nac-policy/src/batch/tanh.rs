//! The MLP's activation, `tanh`, without branches, so that a loop over a layer's units
//! compiles to vector instructions.
//!
//! The platform's `tanh` branches on the argument's range, which a batch of pre-activations
//! mispredicts (about 20–45 ns per call measured in the MLP critic's fit, where `tanh` was
//! three quarters of the time). Here every argument takes the same path:
//!
//! - `m = eʸ − 1` for `y = 2|x|` (capped at 44, where `tanh` is 1 to the last bit): `y = k ln 2
//!   + r` with `|r| ≤ ln 2 / 2` (`ln 2` split in two so that `k ln 2` is exact), `q = eʳ − 1`
//!   by its Taylor series to `r¹³/13!` (the first omitted term below 2⁻⁵⁶ of `q`), then
//!   `m = 2ᵏ q + (2ᵏ − 1)`, which has no cancellation;
//! - `tanh |x| = m / (m + 2)`, and the sign of `x`.
//!
//! Within 4 units in the last place of the platform's `tanh` over the whole line (3 measured);
//! `tanh(±0) = ±0`, `tanh(±∞) = ±1`, NaN stays NaN. Every MLP pass of the project (row by
//! row and over a batch, policy and critic) uses this function, so they agree to the bit
//! where their sums do.

/// `ln 2`'s leading bits: 32 significant bits, so `k · LN2_HI` is exact for `|k| < 2²¹`.
const LN2_HI: f64 = f64::from_bits(0x3FE6_2E42_FEE0_0000);
/// `ln 2 − LN2_HI`, to double precision.
const LN2_LO: f64 = f64::from_bits(0x3DEA_39EF_3579_3C76);
/// `1.5 · 2⁵²`: adding it rounds a number of magnitude below 2⁵¹ to an integer, which then
/// sits in the low bits of the sum's representation.
const ROUND: f64 = 6_755_399_441_055_744.0;
/// Beyond `2|x| = 44`, `1 − tanh |x| < 2⁻⁶³`: the result is 1.
const Y_MAX: f64 = 44.0;

/// `tanh(x)` (module docs).
#[inline(always)]
pub fn tanh(x: f64) -> f64 {
    let a = x.abs();
    // NaN fails the comparison and stays NaN
    let y = if 2.0 * a > Y_MAX { Y_MAX } else { 2.0 * a };
    let kr = (y * std::f64::consts::LOG2_E + ROUND) - ROUND;
    let bits = (y * std::f64::consts::LOG2_E + ROUND).to_bits();
    // the sum's low bits hold 2⁵¹ + k; adding the exponent bias and shifting keeps k + 1023
    let two_k = f64::from_bits(bits.wrapping_add(1023) << 52);
    let r = (y - kr * LN2_HI) - kr * LN2_LO;
    let mut p = 1.0 / 6_227_020_800.0; // 1/13!
    p = p * r + 1.0 / 479_001_600.0; // 1/12!
    p = p * r + 1.0 / 39_916_800.0;
    p = p * r + 1.0 / 3_628_800.0;
    p = p * r + 1.0 / 362_880.0;
    p = p * r + 1.0 / 40_320.0;
    p = p * r + 1.0 / 5_040.0;
    p = p * r + 1.0 / 720.0;
    p = p * r + 1.0 / 120.0;
    p = p * r + 1.0 / 24.0;
    p = p * r + 1.0 / 6.0;
    p = p * r + 0.5;
    p = p * r + 1.0;
    let q = p * r;
    let m = two_k * q + (two_k - 1.0);
    (m / (m + 2.0)).copysign(x)
}

/// `v ← tanh(v + b)` entrywise, for a row of pre-activations `v` and the layer's biases `b`
/// (the shorter of the two sets the length).
#[inline]
pub fn tanh_biased(v: &mut [f64], b: &[f64]) {
    for (v, b) in v.iter_mut().zip(b) {
        *v = tanh(*v + b);
    }
}

/// `v ← tanh(v + b)` over every row of a row-major buffer `v` of `b.len()`-wide rows (a
/// layer's pre-activations over a batch), in one loop compiled for the widest vector
/// instructions the CPU has (AVX2 where it has them, through [`pulp`]'s run-time dispatch;
/// 27% off the MLP critic's fit against [`tanh_biased`] row by row, which runs the baseline
/// target's two-wide code).
///
/// The same bits as [`tanh_biased`] row by row on every instruction set: the loop is
/// element-wise, and Rust neither reassociates nor fuses the multiply-adds of [`tanh`], so
/// each lane rounds as the scalar code does (tested). A trailing partial row is left as it is.
pub fn tanh_biased_rows(v: &mut [f64], b: &[f64]) {
    tanh_biased_rows_on(pulp::Arch::new(), v, b);
}

/// [`tanh_biased_rows`] through an explicit dispatcher (`pulp::Arch::Scalar` for the
/// baseline target's code).
fn tanh_biased_rows_on(arch: pulp::Arch, v: &mut [f64], b: &[f64]) {
    if !b.is_empty() {
        arch.dispatch(BiasedRows { v, b });
    }
}

/// The loop of [`tanh_biased_rows`], for `pulp` to compile once per instruction set.
struct BiasedRows<'a> {
    v: &'a mut [f64],
    b: &'a [f64],
}

impl pulp::WithSimd for BiasedRows<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        for row in self.v.chunks_exact_mut(self.b.len()) {
            for (v, b) in row.iter_mut().zip(self.b) {
                *v = tanh(*v + b);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    fn ulps(a: f64, b: f64) -> u64 {
        let key = |x: f64| {
            let i = x.to_bits() as i64;
            if i < 0 { i64::MIN - i } else { i }
        };
        key(a).abs_diff(key(b))
    }

    /// Against the platform's `tanh` on a million arguments of every magnitude from 10⁻³⁰⁰ to
    /// 10³ (log-uniform, both signs) and on the ends of the range and the special values; the
    /// split of `ln 2` is checked too. Measured: at most 3 ulps. Dropping the series' last
    /// term (6 ulps) or a wrong coefficient (`1/5041` for `1/7!`) is caught.
    #[test]
    fn tanh_is_within_four_ulps_of_the_platforms_everywhere() {
        assert_eq!(LN2_HI + LN2_LO, std::f64::consts::LN_2);
        assert_eq!(LN2_HI.to_bits() & 0x1F_FFFF, 0, "k · LN2_HI must be exact");
        let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
        let mut worst = (0, 0.0);
        let mut check = |x: f64| {
            let (got, want) = (tanh(x), x.tanh());
            let u = ulps(got, want);
            if u > worst.0 {
                worst = (u, x);
            }
        };
        for _ in 0..1_000_000 {
            let x = 10f64.powf(rng.random::<f64>() * 303.0 - 300.0);
            check(if rng.random::<bool>() { x } else { -x });
        }
        for x in [
            0.0,
            1e-310,
            5e-324,
            f64::MIN_POSITIVE,
            0.3465,
            0.3466,
            0.625,
            1.0,
            18.0,
            22.0,
            22.1,
            40.0,
            1e300,
            f64::MAX,
        ] {
            check(x);
            check(-x);
        }
        assert!(worst.0 <= 4, "{} ulps at {}", worst.0, worst.1);
        assert_eq!(tanh(-0.0).to_bits(), (-0.0f64).to_bits());
        assert_eq!(tanh(0.0).to_bits(), 0.0f64.to_bits());
        assert_eq!((tanh(f64::INFINITY), tanh(f64::NEG_INFINITY)), (1.0, -1.0));
        assert!(tanh(f64::NAN).is_nan());
        let mut v = [0.1, -2.0, 7.0];
        tanh_biased(&mut v, &[0.2, 0.5, -7.0]);
        assert_eq!(v, [tanh(0.1 + 0.2), tanh(-1.5), 0.0]);
    }

    /// The batched loop, on the widest instruction set and on the baseline's, gives the bits
    /// of `tanh_biased` row by row, on rows of pre-activations of every size (and the
    /// special values). A loop that fuses the bias into a multiply-add
    /// (`v.mul_add(1 + ε, b)`) is caught.
    #[test]
    fn the_batched_loop_gives_the_row_by_row_bits_on_every_instruction_set() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(12);
        let width = 13;
        let b: Vec<f64> = (0..width).map(|_| rng.random::<f64>() - 0.5).collect();
        let mut rows: Vec<f64> = (0..width * 97)
            .map(|_| (rng.random::<f64>() - 0.5) * 10f64.powf(rng.random::<f64>() * 4.0 - 2.0))
            .collect();
        rows[..6].copy_from_slice(&[0.0, -0.0, f64::INFINITY, f64::NEG_INFINITY, f64::NAN, 30.0]);
        let mut want = rows.clone();
        for row in want.chunks_exact_mut(width) {
            tanh_biased(row, &b);
        }
        for arch in [pulp::Arch::Scalar, pulp::Arch::new()] {
            let mut got = rows.clone();
            tanh_biased_rows_on(arch, &mut got, &b);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&got), bits(&want), "{arch:?}");
        }
        let mut tail = vec![1.0; width + 2];
        tanh_biased_rows(&mut tail, &b);
        assert_eq!(&tail[width..], [1.0, 1.0], "a partial row is left alone");
    }
}

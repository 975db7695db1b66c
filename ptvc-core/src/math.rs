//! Single-precision sine, cosine and square root for the tick, computed in `f32` throughout.
//!
//! `libm::sincosf` (what `f32::sin_cos` becomes without std) evaluates its kernels in double
//! precision; on a Cortex-M4F, whose FPU is single precision only, that is soft float and costs
//! ≈ 2 100 instructions a call. [`sin_cos`] reduces the argument by Cody–Waite in three `f32`
//! parts of π/2 and evaluates minimax polynomials on [−π/4, π/4] (the coefficients of Cephes'
//! `sinf`/`cosf`, Moshier 1989): a few dozen FPU instructions. [`sqrt`] is the FPU's
//! `vsqrt.f32` on hard-float ARM and `libm::sqrtf` elsewhere; both are correctly rounded
//! (IEEE 754), so they agree to the bit and the host computes what the target computes.
//!
//! The same kernel runs on every target, so host and firmware agree to the bit here too.
//! Its error against the exact sine and cosine is at most [`SIN_COS_MAX_ERROR`] in absolute
//! value for |x| ≤ [`REDUCTION_LIMIT`] (`tests` checks it against the double-precision libm
//! over that range); beyond it (never a joint angle) the arguments go to `libm` unchanged.

// The constants are written as published (Cephes) or as the exact binary values they are;
// the compiler rounds each to the nearest f32, which is the value meant.
#![allow(clippy::excessive_precision)]

/// |x| up to which the three-part reduction is exact enough: k = round(2x/π) < 2¹³, so that
/// k times each of the parts below is exact in `f32`.
pub const REDUCTION_LIMIT: f32 = 8192.0;

/// Largest absolute error of [`sin_cos`] for |x| ≤ [`REDUCTION_LIMIT`]: one f32 spacing at
/// 1.0 (2⁻²³ ≈ 1.19e-7), the granularity of cos x itself near its peak.
///
/// The test grid (4 million points over [−8π, 8π], the 16 neighbours of every multiple of π/4
/// up to ±15 708, a million points over the whole range) finds at most 0.77 · 2⁻²³. libm's routine is
/// within 1 ulp of the exact value, so the two differ by at most 2 · 2⁻²³: f32 rounding of
/// quantities the tick then multiplies by lengths and masses.
pub const SIN_COS_MAX_ERROR: f32 = f32::EPSILON;

// π/2 = P1 + P2 + P3 with P1 and P2 short enough that k · P1 and k · P2 are exact for
// |k| < 2¹³ (P1 = 201/128 has 8 significant bits, P2 11).
const P1: f32 = 1.570_312_5;
const P2: f32 = 4.837_512_969_970_703_1e-4;
const P3: f32 = 7.549_789_954_891_882e-8;
const TWO_OVER_PI: f32 = core::f32::consts::FRAC_2_PI;
/// 1.5 · 2²³: adding it rounds any |y| < 2²² to an integer (nearest, ties to even).
const ROUNDING_SHIFT: f32 = 12_582_912.0;

/// sin x and cos x in single precision (see the module documentation for the error bound).
#[inline]
pub fn sin_cos(x: f32) -> (f32, f32) {
    if !(x.abs() <= REDUCTION_LIMIT) {
        return sin_cos_far(x);
    }
    // k = x · 2/π rounded to the nearest integer by the 1.5 · 2²³ shift: the sum's last
    // mantissa bits are k (|k| ≤ 5 216 ≪ 2²²), so k mod 4 is read from them.
    let shifted = x * TWO_OVER_PI + ROUNDING_SHIFT;
    let kf = shifted - ROUNDING_SHIFT;
    let quadrant = shifted.to_bits() & 3;
    let r = ((x - kf * P1) - kf * P2) - kf * P3;
    let z = r * r;
    let s = r + r * z * (-1.666_665_461_1e-1 + z * (8.332_160_873_6e-3 + z * -1.951_529_589_1e-4));
    let c = 1.0 - 0.5 * z
        + z * z * (4.166_664_568_298_827e-2 + z * (-1.388_731_625_493_765e-3 + z * 2.443_315_711_809_948e-5));
    match quadrant {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// Huge or not finite arguments: libm's full reduction (NaN in, NaN out). Out of line, so
/// that the kernel's callers do not pay its register saves.
#[cold]
#[inline(never)]
fn sin_cos_far(x: f32) -> (f32, f32) {
    (libm::sinf(x), libm::cosf(x))
}

/// √x, correctly rounded: the FPU's `vsqrt.f32` on hard-float ARM.
#[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
#[inline]
#[allow(unsafe_code)]
pub fn sqrt(x: f32) -> f32 {
    // SAFETY: `ptvc_vsqrt_f32` (below) reads s0 and writes s0, touches no memory, and
    // follows the hard-float AAPCS, which is what `extern "C"` means on eabihf.
    unsafe { ptvc_vsqrt_f32(x) }
}

// Stable Rust cannot name the single-precision VFP registers in `asm!` on this target (the
// `sreg` class asks for a `vfp2` feature the target spells differently), so the instruction
// is a two-instruction leaf function: argument and result in s0 (hard-float AAPCS).
#[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
#[allow(unsafe_code)]
mod vsqrt {
    core::arch::global_asm!(
        ".section .text.ptvc_vsqrt_f32,\"ax\",%progbits",
        ".globl ptvc_vsqrt_f32",
        ".type ptvc_vsqrt_f32,%function",
        ".fpu fpv4-sp-d16",
        ".thumb_func",
        "ptvc_vsqrt_f32:",
        "vsqrt.f32 s0, s0",
        "bx lr",
        ".size ptvc_vsqrt_f32, . - ptvc_vsqrt_f32",
    );
}

#[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
#[allow(unsafe_code)]
unsafe extern "C" {
    fn ptvc_vsqrt_f32(x: f32) -> f32;
}

/// √x, correctly rounded (`libm::sqrtf`, the host's hardware instruction where it has one).
#[cfg(not(all(target_arch = "arm", target_abi = "eabihf")))]
#[inline]
pub fn sqrt(x: f32) -> f32 {
    libm::sqrtf(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Error against the double-precision sine and cosine of the same f32 argument.
    fn error_at(x: f32) -> f64 {
        let (s, c) = sin_cos(x);
        let (es, ec) = (x as f64).sin_cos();
        (s as f64 - es).abs().max((c as f64 - ec).abs())
    }

    #[test]
    fn sin_cos_is_within_its_bound_over_the_joint_range_and_the_whole_reduction_range() {
        // A dense grid over the joint range, the 16 neighbours of every multiple of π/4 (where
        // the quadrant changes and the reduced argument is largest), and a grid over the whole
        // reduction range.
        let mut worst = 0.0f64;
        let n = 4_000_000;
        for i in 0..=n {
            let x =
                -8.0 * core::f32::consts::PI + (16.0 * core::f64::consts::PI * i as f64 / n as f64) as f32;
            worst = worst.max(error_at(x));
        }
        for k in -20_000..=20_000 {
            let centre = (k as f64 * core::f64::consts::FRAC_PI_4) as f32;
            let mut x = centre;
            let mut y = centre;
            for _ in 0..8 {
                worst = worst.max(error_at(x)).max(error_at(y));
                x = f32::from_bits(x.to_bits().wrapping_add(1));
                y = f32::from_bits(y.to_bits().wrapping_sub(1));
            }
        }
        for i in 0..=1_000_000 {
            let x = REDUCTION_LIMIT * (2.0 * i as f32 / 1e6 - 1.0);
            worst = worst.max(error_at(x));
        }
        assert!(worst <= SIN_COS_MAX_ERROR as f64, "worst error {worst:e}");
    }

    #[test]
    fn sin_cos_agrees_with_libm_to_f32_rounding() {
        // libm's sinf/cosf are within 1 ulp; the two may differ by the sum of both bounds.
        for i in 0..=200_000 {
            let x = -20.0 + 40.0 * i as f32 / 200_000.0;
            let (s, c) = sin_cos(x);
            let bound = SIN_COS_MAX_ERROR + f32::EPSILON;
            assert!((s - libm::sinf(x)).abs() <= bound && (c - libm::cosf(x)).abs() <= bound, "x = {x}");
        }
    }

    #[test]
    fn sin_cos_passes_non_finite_and_huge_arguments_to_libm() {
        assert!(sin_cos(f32::NAN).0.is_nan() && sin_cos(f32::INFINITY).1.is_nan());
        assert_eq!(sin_cos(1e6), (libm::sinf(1e6), libm::cosf(1e6)));
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
    }

    #[test]
    fn sqrt_is_correctly_rounded() {
        for i in 0..100_000u32 {
            let x = f32::from_bits(0x3000_0000 + i * 9_973);
            let r = sqrt(x);
            let exact = (x as f64).sqrt();
            let below = f32::from_bits(r.to_bits() - 1) as f64;
            let above = f32::from_bits(r.to_bits() + 1) as f64;
            assert!((r as f64 - exact).abs() <= (below - exact).abs().min((above - exact).abs()), "x = {x}");
        }
        assert!(sqrt(-1.0).is_nan());
    }
}

//! The element types the engine runs in: `f32` for training, `f64` for reference checks.
//!
//! Elementwise kernels (activations) are specialised per type: `f32` gets a vectorizable
//! `expm1` compiled for AVX-512 and AVX2 with runtime dispatch; `f64` uses libm.

use super::activation::Activation;
use num_traits::Float;
use std::fmt::Debug;
use std::iter::Sum;

/// A floating-point element type of the engine.
pub trait Scalar: Float + Default + Debug + Sum + Send + Sync + 'static {
    /// The safetensors dtype of this type.
    const DTYPE: safetensors::Dtype;
    /// Convert from `f64` (rounding to nearest for `f32`).
    fn of(v: f64) -> Self;
    /// Widen to `f64`.
    fn f64(self) -> f64;
    /// Apply `act` in place.
    fn activate(act: Activation, xs: &mut [Self]);
    /// Multiply `grad` in place by the activation's derivative, computed from its output `ys`.
    fn activation_backward(act: Activation, ys: &[Self], grad: &mut [Self]);
    /// Little-endian bytes of a slice (for safetensors).
    fn to_le_bytes(xs: &[Self]) -> Vec<u8>;
    /// Parse little-endian bytes (length already checked to be a multiple of the size).
    fn from_le_bytes(bytes: &[u8]) -> Vec<Self>;
}

/// PyTorch's SELU constants (also in `conformance/nn/activations.json`).
pub const SELU_ALPHA: f64 = 1.673_263_242_354_377_284_817_042_991_671_7;
/// PyTorch's SELU scale.
pub const SELU_SCALE: f64 = 1.050_700_987_355_480_493_419_334_985_294_6;
/// ELU's α (PyTorch's default).
pub const ELU_ALPHA: f64 = 1.0;

/// `e^x − 1` for `f32` and x ≤ 0 (what SELU, ELU and our Tanh need), branch-free so that
/// loops over it vectorize; NaN propagates.
///
/// With `x = n·ln2 + r`, |r| ≤ ln2/2 (`n` rounded with the 1.5·2²³ trick, so no float→int
/// conversion), `e^x − 1 = 2ⁿ·(e^r − 1) + (2ⁿ − 1)`, and `e^r − 1` is a degree-7 Taylor
/// polynomial (truncation below 2e-8 relative). For |x| < ln2/2, n = 0 and the result is the
/// polynomial itself, so small arguments keep full relative precision.
///
/// With `FMA` the polynomial uses fused multiply-adds (only where the compiled target has
/// them: elsewhere `mul_add` would be a slow library call).
#[inline(always)]
pub fn expm1_f32<const FMA: bool>(x: f32) -> f32 {
    let fma = |a: f32, b: f32, c: f32| if FMA { a.mul_add(b, c) } else { a * b + c };
    const MAGIC: f32 = 12_582_912.0;
    const LN2_HI: f32 = 0.693_145_75;
    const LN2_LO: f32 = 1.428_606_8e-6;
    // Below −87, e^x underflows f32's normal range; the result is −1 either way.
    let x = if x < -87.0 { -87.0 } else { x };
    let shifted = x * std::f32::consts::LOG2_E + MAGIC;
    let n = shifted - MAGIC;
    let r = fma(-n, LN2_LO, fma(-n, LN2_HI, x));
    let mut q = 1.0 / 5040.0;
    for c in [1.0 / 720.0, 1.0 / 120.0, 1.0 / 24.0, 1.0 / 6.0, 0.5, 1.0] {
        q = fma(q, r, c);
    }
    let q = q * r;
    let two_n = f32::from_bits(shifted.to_bits().wrapping_sub(0x4B40_0000 - 127) << 23);
    fma(two_n, q, two_n - 1.0)
}

/// Apply `act` to `f32`s with the widest vectors the CPU has.
///
/// The `multiversion` crate compiles an AVX-512 clone only for Ice Lake's feature set
/// (VBMI, GFNI, ...: it avoids Skylake's AVX-512 clock penalty), so on Skylake-class Xeons
/// like our CI machines its dispatch picks AVX2; for this elementwise kernel AVX-512 is
/// 2× faster there, so it is dispatched by hand first.
fn activate_f32(act: Activation, xs: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx512vl")
        && std::arch::is_x86_feature_detected!("avx512dq")
        && std::arch::is_x86_feature_detected!("avx512bw")
        && std::arch::is_x86_feature_detected!("fma")
    {
        // SAFETY: the CPU has every feature `activate_f32_avx512` is compiled for (checked
        // just above), which is all that calling a `#[target_feature]` function requires.
        #[allow(unsafe_code)]
        unsafe {
            activate_f32_avx512(act, xs)
        };
        return;
    }
    activate_f32_avx2(act, xs);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx512bw,avx2,fma")]
fn activate_f32_avx512(act: Activation, xs: &mut [f32]) {
    activate_f32_with::<true>(act, xs);
}

#[multiversion::multiversion(targets("x86_64+avx2+fma"))]
fn activate_f32_avx2(act: Activation, xs: &mut [f32]) {
    #[multiversion::target::target_cfg(target_feature = "fma")]
    const FMA: bool = true;
    #[multiversion::target::target_cfg(not(target_feature = "fma"))]
    const FMA: bool = false;
    activate_f32_with::<FMA>(act, xs);
}

/// The elementwise loops, inlined into each target's clone.
#[inline(always)]
fn activate_f32_with<const FMA: bool>(act: Activation, xs: &mut [f32]) {
    let expm1_f32 = expm1_f32::<FMA>;
    let (sa, s) = ((SELU_SCALE * SELU_ALPHA) as f32, SELU_SCALE as f32);
    match act {
        Activation::Identity => {}
        Activation::Selu => xs.iter_mut().for_each(|x| {
            let v = *x;
            *x = if v > 0.0 { s * v } else { sa * expm1_f32(v) };
        }),
        Activation::Elu => xs.iter_mut().for_each(|x| {
            let v = *x;
            *x = if v > 0.0 { v } else { expm1_f32(v) };
        }),
        // `x < 0` rather than `x > 0` so that NaN propagates, as torch.relu does.
        Activation::Relu => xs
            .iter_mut()
            .for_each(|x| *x = if *x < 0.0 { 0.0 } else { *x }),
        Activation::Tanh => xs.iter_mut().for_each(|x| {
            // tanh(x) = (e^{2x} − 1)/(e^{2x} + 1) = expm1(2x)/(expm1(2x) + 2), for x ≤ 0 by symmetry.
            let v = *x;
            let e = expm1_f32(-2.0 * v.abs());
            let t = -e / (e + 2.0);
            *x = if v < 0.0 { -t } else { t };
        }),
    }
}

#[multiversion::multiversion(targets(
    "x86_64+avx512f+avx512vl+avx512dq+avx512bw+avx2+fma",
    "x86_64+avx2+fma"
))]
fn backward_f32(act: Activation, ys: &[f32], grad: &mut [f32]) {
    let (sa, s) = ((SELU_SCALE * SELU_ALPHA) as f32, SELU_SCALE as f32);
    let it = grad.iter_mut().zip(ys);
    match act {
        Activation::Identity => {}
        // For x ≤ 0, y = sa·(e^x − 1), so y' = sa·e^x = y + sa (and the kink takes this branch).
        Activation::Selu => it.for_each(|(g, &y)| *g *= if y > 0.0 { s } else { y + sa }),
        Activation::Elu => it.for_each(|(g, &y)| *g *= if y > 0.0 { 1.0 } else { y + 1.0 }),
        Activation::Relu => it.for_each(|(g, &y)| *g = if y > 0.0 { *g } else { 0.0 }),
        Activation::Tanh => it.for_each(|(g, &y)| *g *= 1.0 - y * y),
    }
}

impl Scalar for f32 {
    const DTYPE: safetensors::Dtype = safetensors::Dtype::F32;
    fn of(v: f64) -> Self {
        v as f32
    }
    fn f64(self) -> f64 {
        f64::from(self)
    }
    fn activate(act: Activation, xs: &mut [Self]) {
        activate_f32(act, xs);
    }
    fn activation_backward(act: Activation, ys: &[Self], grad: &mut [Self]) {
        backward_f32(act, ys, grad);
    }
    fn to_le_bytes(xs: &[Self]) -> Vec<u8> {
        xs.iter().flat_map(|x| x.to_le_bytes()).collect()
    }
    fn from_le_bytes(bytes: &[u8]) -> Vec<Self> {
        bytes
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect()
    }
}

impl Scalar for f64 {
    const DTYPE: safetensors::Dtype = safetensors::Dtype::F64;
    fn of(v: f64) -> Self {
        v
    }
    fn f64(self) -> f64 {
        self
    }
    fn activate(act: Activation, xs: &mut [Self]) {
        xs.iter_mut().for_each(|x| *x = act.value(*x));
    }
    fn activation_backward(act: Activation, ys: &[Self], grad: &mut [Self]) {
        let (sa, s) = (SELU_SCALE * SELU_ALPHA, SELU_SCALE);
        let it = grad.iter_mut().zip(ys);
        match act {
            Activation::Identity => {}
            Activation::Selu => it.for_each(|(g, &y)| *g *= if y > 0.0 { s } else { y + sa }),
            Activation::Elu => it.for_each(|(g, &y)| *g *= if y > 0.0 { 1.0 } else { y + 1.0 }),
            Activation::Relu => it.for_each(|(g, &y)| *g = if y > 0.0 { *g } else { 0.0 }),
            Activation::Tanh => it.for_each(|(g, &y)| *g *= 1.0 - y * y),
        }
    }
    fn to_le_bytes(xs: &[Self]) -> Vec<u8> {
        xs.iter().flat_map(|x| x.to_le_bytes()).collect()
    }
    fn from_le_bytes(bytes: &[u8]) -> Vec<Self> {
        bytes
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().expect("8-byte chunk")))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_expm1<const FMA: bool>() {
        // Dense sweep of [-90, 0] plus the tiny arguments where e^x − 1 would cancel.
        let mut xs: Vec<f32> = (0..=200_000)
            .map(|i| -90.0 * i as f32 / 200_000.0)
            .collect();
        xs.extend([-1e-30, -1e-8, -1e-6, -3e-4, -0.0, 0.0]);
        for x in xs {
            let got = f64::from(expm1_f32::<FMA>(x));
            let want = f64::from(x).exp_m1();
            let err = (got - want).abs();
            assert!(
                err <= 4.0 * f64::from(f32::EPSILON) * want.abs().max(f64::from(f32::MIN_POSITIVE)),
                "expm1({x:e}) = {got:e}, want {want:e}"
            );
        }
        assert!(expm1_f32::<FMA>(f32::NAN).is_nan(), "NaN must propagate");
        assert_eq!(expm1_f32::<FMA>(f32::NEG_INFINITY), -1.0);
    }

    #[test]
    fn every_dispatched_clone_computes_the_same_bits() {
        let xs: Vec<f32> = (0..4099)
            .map(|i| (i as f32 - 2049.0) * 0.013)
            .chain([f32::NAN, -1e4, 1e4, 0.0, -0.0])
            .collect();
        for act in [
            Activation::Selu,
            Activation::Elu,
            Activation::Tanh,
            Activation::Relu,
        ] {
            let (mut a, mut b) = (xs.clone(), xs.clone());
            activate_f32(act, &mut a);
            activate_f32_avx2(act, &mut b);
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&a), bits(&b), "{act:?}");
        }
    }

    #[test]
    fn fast_expm1_is_within_4_ulp_and_propagates_nan() {
        check_expm1::<false>();
        check_expm1::<true>();
    }

    #[test]
    fn f32_kernels_propagate_nan() {
        for act in [
            Activation::Selu,
            Activation::Elu,
            Activation::Tanh,
            Activation::Relu,
        ] {
            let mut xs = [f32::NAN, -1.0, 1.0];
            <f32 as Scalar>::activate(act, &mut xs);
            assert!(xs[0].is_nan(), "{act:?}");
            assert!(xs[1].is_finite() && xs[2].is_finite());
        }
    }
}

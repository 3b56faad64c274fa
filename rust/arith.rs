//! The arithmetic the closed-loop step (`step.rs`) is written over: one `f64`
//! (the single-trajectory path, `sim.rs`) or one or more SIMD registers of
//! independent trajectories (`lanes.rs`). Writing the step once over this trait
//! is what makes a trajectory bit-identical in every path: each method is one
//! IEEE operation with one rounding (`mul_add` is a fused multiply-add, one
//! rounding in every implementation, hardware or libm).
//!
//! All methods are `unsafe fn`: the SIMD implementations use `std::arch`
//! intrinsics and must only be called from functions compiled with the
//! matching target feature (`lanes.rs` dispatches on `Kernel`). The `f64`
//! implementation is safe to call anywhere.
//!
//! # Safety
//!
//! One contract for every `unsafe fn` here and in the code written over this
//! trait (`step.rs`, `slave.rs`, `iso2631::biquad_step`): with `S` = `F4` the
//! caller runs with AVX2 and FMA enabled, with `F8` with AVX-512F, and with
//! `Pair<S>` as for `S`; `load`/`store` are given slices of at least `W`
//! elements (checked). With `S` = f64 there is nothing to uphold.
#![allow(clippy::missing_safety_doc)] // the contract above, once for the module

/// W f64 lanes with the operations of one closed-loop step.
pub trait Arith: Copy {
    const W: usize;
    unsafe fn splat(v: f64) -> Self;
    /// a[0..W] (the caller guarantees a.len() >= W).
    unsafe fn load(a: &[f64]) -> Self;
    unsafe fn store(self, a: &mut [f64]);
    unsafe fn add(self, o: Self) -> Self;
    unsafe fn sub(self, o: Self) -> Self;
    unsafe fn mul(self, o: Self) -> Self;
    /// self * a + b with one rounding.
    unsafe fn mul_add(self, a: Self, b: Self) -> Self;
    unsafe fn div(self, o: Self) -> Self;
    unsafe fn sqrt(self) -> Self;
    unsafe fn abs(self) -> Self;
    /// `if self > o { self } else { o }`: x86 `maxpd` semantics, so `o` (a
    /// non-NaN floor or running maximum) is returned when `self` is NaN.
    unsafe fn max_onto(self, o: Self) -> Self;
    /// if self < o { x } else { y } (ordered: false on NaN).
    unsafe fn lt_sel(self, o: Self, x: Self, y: Self) -> Self;
    /// if self > o { x } else { y }.
    unsafe fn gt_sel(self, o: Self, x: Self, y: Self) -> Self;
    /// if self != 0 { x } else { y } (mask vectors of 0.0 / 1.0).
    unsafe fn nz_sel(self, x: Self, y: Self) -> Self;
    /// if self is not NaN { x } else { y }.
    unsafe fn ord_sel(self, x: Self, y: Self) -> Self;
    /// Bit l set where self[l] < o[l].
    unsafe fn lt_bits(self, o: Self) -> u32;
}

/// sgn with sgn(0) = 0 (seed eq. 3), branch-free: (x > 0) - (x < 0).
#[inline(always)]
pub unsafe fn sgn<S: Arith>(x: S) -> S {
    let (z, o) = (S::splat(0.0), S::splat(1.0));
    x.gt_sel(z, o, z).sub(x.lt_sel(z, o, z))
}

impl Arith for f64 {
    const W: usize = 1;
    #[inline(always)]
    unsafe fn splat(v: f64) -> Self {
        v
    }
    #[inline(always)]
    unsafe fn load(a: &[f64]) -> Self {
        a[0]
    }
    #[inline(always)]
    unsafe fn store(self, a: &mut [f64]) {
        a[0] = self
    }
    #[inline(always)]
    unsafe fn add(self, o: Self) -> Self {
        self + o
    }
    #[inline(always)]
    unsafe fn sub(self, o: Self) -> Self {
        self - o
    }
    #[inline(always)]
    unsafe fn mul(self, o: Self) -> Self {
        self * o
    }
    #[inline(always)]
    unsafe fn mul_add(self, a: Self, b: Self) -> Self {
        f64::mul_add(self, a, b)
    }
    #[inline(always)]
    unsafe fn div(self, o: Self) -> Self {
        self / o
    }
    #[inline(always)]
    unsafe fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    unsafe fn abs(self) -> Self {
        f64::abs(self)
    }
    #[inline(always)]
    unsafe fn max_onto(self, o: Self) -> Self {
        if self > o {
            self
        } else {
            o
        }
    }
    #[inline(always)]
    unsafe fn lt_sel(self, o: Self, x: Self, y: Self) -> Self {
        if self < o {
            x
        } else {
            y
        }
    }
    #[inline(always)]
    unsafe fn gt_sel(self, o: Self, x: Self, y: Self) -> Self {
        if self > o {
            x
        } else {
            y
        }
    }
    #[inline(always)]
    unsafe fn nz_sel(self, x: Self, y: Self) -> Self {
        if self != 0.0 {
            x
        } else {
            y
        }
    }
    #[inline(always)]
    unsafe fn ord_sel(self, x: Self, y: Self) -> Self {
        if self.is_nan() {
            y
        } else {
            x
        }
    }
    #[inline(always)]
    unsafe fn lt_bits(self, o: Self) -> u32 {
        (self < o) as u32
    }
}

/// Two registers side by side (W = 2 S::W): independent dependency chains
/// interleaved instruction by instruction, to hide sqrt/div latency.
#[derive(Clone, Copy)]
pub struct Pair<S>(pub S, pub S);

impl<S: Arith> Arith for Pair<S> {
    const W: usize = 2 * S::W;
    #[inline(always)]
    unsafe fn splat(v: f64) -> Self {
        Pair(S::splat(v), S::splat(v))
    }
    #[inline(always)]
    unsafe fn load(a: &[f64]) -> Self {
        Pair(S::load(a), S::load(&a[S::W..]))
    }
    #[inline(always)]
    unsafe fn store(self, a: &mut [f64]) {
        self.0.store(a);
        self.1.store(&mut a[S::W..])
    }
    #[inline(always)]
    unsafe fn add(self, o: Self) -> Self {
        Pair(self.0.add(o.0), self.1.add(o.1))
    }
    #[inline(always)]
    unsafe fn sub(self, o: Self) -> Self {
        Pair(self.0.sub(o.0), self.1.sub(o.1))
    }
    #[inline(always)]
    unsafe fn mul(self, o: Self) -> Self {
        Pair(self.0.mul(o.0), self.1.mul(o.1))
    }
    #[inline(always)]
    unsafe fn mul_add(self, a: Self, b: Self) -> Self {
        Pair(self.0.mul_add(a.0, b.0), self.1.mul_add(a.1, b.1))
    }
    #[inline(always)]
    unsafe fn div(self, o: Self) -> Self {
        Pair(self.0.div(o.0), self.1.div(o.1))
    }
    #[inline(always)]
    unsafe fn sqrt(self) -> Self {
        Pair(self.0.sqrt(), self.1.sqrt())
    }
    #[inline(always)]
    unsafe fn abs(self) -> Self {
        Pair(self.0.abs(), self.1.abs())
    }
    #[inline(always)]
    unsafe fn max_onto(self, o: Self) -> Self {
        Pair(self.0.max_onto(o.0), self.1.max_onto(o.1))
    }
    #[inline(always)]
    unsafe fn lt_sel(self, o: Self, x: Self, y: Self) -> Self {
        Pair(self.0.lt_sel(o.0, x.0, y.0), self.1.lt_sel(o.1, x.1, y.1))
    }
    #[inline(always)]
    unsafe fn gt_sel(self, o: Self, x: Self, y: Self) -> Self {
        Pair(self.0.gt_sel(o.0, x.0, y.0), self.1.gt_sel(o.1, x.1, y.1))
    }
    #[inline(always)]
    unsafe fn nz_sel(self, x: Self, y: Self) -> Self {
        Pair(self.0.nz_sel(x.0, y.0), self.1.nz_sel(x.1, y.1))
    }
    #[inline(always)]
    unsafe fn ord_sel(self, x: Self, y: Self) -> Self {
        Pair(self.0.ord_sel(x.0, y.0), self.1.ord_sel(x.1, y.1))
    }
    #[inline(always)]
    unsafe fn lt_bits(self, o: Self) -> u32 {
        self.0.lt_bits(o.0) | (self.1.lt_bits(o.1) << S::W)
    }
}

#[cfg(target_arch = "x86_64")]
pub use x86::{F4, F8};

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::Arith;
    use std::arch::x86_64::*;

    /// One AVX2 register (needs target features avx2 and fma).
    #[derive(Clone, Copy)]
    pub struct F4(__m256d);
    /// One AVX-512 register (needs target feature avx512f).
    #[derive(Clone, Copy)]
    pub struct F8(__m512d);

    impl Arith for F4 {
        const W: usize = 4;
        #[inline(always)]
        unsafe fn splat(v: f64) -> Self {
            F4(_mm256_set1_pd(v))
        }
        #[inline(always)]
        unsafe fn load(a: &[f64]) -> Self {
            assert!(a.len() >= 4);
            F4(_mm256_loadu_pd(a.as_ptr()))
        }
        #[inline(always)]
        unsafe fn store(self, a: &mut [f64]) {
            assert!(a.len() >= 4);
            _mm256_storeu_pd(a.as_mut_ptr(), self.0)
        }
        #[inline(always)]
        unsafe fn add(self, o: Self) -> Self {
            F4(_mm256_add_pd(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn sub(self, o: Self) -> Self {
            F4(_mm256_sub_pd(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn mul(self, o: Self) -> Self {
            F4(_mm256_mul_pd(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn mul_add(self, a: Self, b: Self) -> Self {
            F4(_mm256_fmadd_pd(self.0, a.0, b.0))
        }
        #[inline(always)]
        unsafe fn div(self, o: Self) -> Self {
            F4(_mm256_div_pd(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn sqrt(self) -> Self {
            F4(_mm256_sqrt_pd(self.0))
        }
        #[inline(always)]
        unsafe fn abs(self) -> Self {
            F4(_mm256_andnot_pd(_mm256_set1_pd(-0.0), self.0))
        }
        #[inline(always)]
        unsafe fn max_onto(self, o: Self) -> Self {
            F4(_mm256_max_pd(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn lt_sel(self, o: Self, x: Self, y: Self) -> Self {
            F4(_mm256_blendv_pd(y.0, x.0, _mm256_cmp_pd::<_CMP_LT_OQ>(self.0, o.0)))
        }
        #[inline(always)]
        unsafe fn gt_sel(self, o: Self, x: Self, y: Self) -> Self {
            F4(_mm256_blendv_pd(y.0, x.0, _mm256_cmp_pd::<_CMP_GT_OQ>(self.0, o.0)))
        }
        #[inline(always)]
        unsafe fn nz_sel(self, x: Self, y: Self) -> Self {
            F4(_mm256_blendv_pd(y.0, x.0, _mm256_cmp_pd::<_CMP_NEQ_UQ>(self.0, _mm256_setzero_pd())))
        }
        #[inline(always)]
        unsafe fn ord_sel(self, x: Self, y: Self) -> Self {
            F4(_mm256_blendv_pd(y.0, x.0, _mm256_cmp_pd::<_CMP_ORD_Q>(self.0, self.0)))
        }
        #[inline(always)]
        unsafe fn lt_bits(self, o: Self) -> u32 {
            _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(self.0, o.0)) as u32
        }
    }

    impl Arith for F8 {
        const W: usize = 8;
        #[inline(always)]
        unsafe fn splat(v: f64) -> Self {
            F8(_mm512_set1_pd(v))
        }
        #[inline(always)]
        unsafe fn load(a: &[f64]) -> Self {
            assert!(a.len() >= 8);
            F8(_mm512_loadu_pd(a.as_ptr()))
        }
        #[inline(always)]
        unsafe fn store(self, a: &mut [f64]) {
            assert!(a.len() >= 8);
            _mm512_storeu_pd(a.as_mut_ptr(), self.0)
        }
        #[inline(always)]
        unsafe fn add(self, o: Self) -> Self {
            F8(_mm512_add_pd(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn sub(self, o: Self) -> Self {
            F8(_mm512_sub_pd(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn mul(self, o: Self) -> Self {
            F8(_mm512_mul_pd(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn mul_add(self, a: Self, b: Self) -> Self {
            F8(_mm512_fmadd_pd(self.0, a.0, b.0))
        }
        #[inline(always)]
        unsafe fn div(self, o: Self) -> Self {
            F8(_mm512_div_pd(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn sqrt(self) -> Self {
            F8(_mm512_sqrt_pd(self.0))
        }
        #[inline(always)]
        unsafe fn abs(self) -> Self {
            F8(_mm512_abs_pd(self.0))
        }
        #[inline(always)]
        unsafe fn max_onto(self, o: Self) -> Self {
            F8(_mm512_max_pd(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn lt_sel(self, o: Self, x: Self, y: Self) -> Self {
            F8(_mm512_mask_blend_pd(_mm512_cmp_pd_mask::<_CMP_LT_OQ>(self.0, o.0), y.0, x.0))
        }
        #[inline(always)]
        unsafe fn gt_sel(self, o: Self, x: Self, y: Self) -> Self {
            F8(_mm512_mask_blend_pd(_mm512_cmp_pd_mask::<_CMP_GT_OQ>(self.0, o.0), y.0, x.0))
        }
        #[inline(always)]
        unsafe fn nz_sel(self, x: Self, y: Self) -> Self {
            F8(_mm512_mask_blend_pd(_mm512_cmp_pd_mask::<_CMP_NEQ_UQ>(self.0, _mm512_setzero_pd()), y.0, x.0))
        }
        #[inline(always)]
        unsafe fn ord_sel(self, x: Self, y: Self) -> Self {
            F8(_mm512_mask_blend_pd(_mm512_cmp_pd_mask::<_CMP_ORD_Q>(self.0, self.0), y.0, x.0))
        }
        #[inline(always)]
        unsafe fn lt_bits(self, o: Self) -> u32 {
            _mm512_cmp_pd_mask::<_CMP_LT_OQ>(self.0, o.0) as u32
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The f64 implementation has the SIMD semantics the kernel relies on.
    #[test]
    fn f64_semantics() {
        unsafe {
            assert_eq!(f64::NAN.max_onto(2.0), 2.0);
            assert_eq!(3.0f64.max_onto(2.0), 3.0);
            assert_eq!(sgn(-0.0f64), 0.0);
            assert_eq!(sgn(-1e-300f64), -1.0);
            assert_eq!(sgn(f64::NAN), 0.0);
            // One rounding: (1 + 2^-52)(1 - 2^-52) - 1 = -2^-104 exactly.
            let e = f64::EPSILON;
            assert_eq!((1.0 + e).mul_add(1.0 - e, -1.0), -e * e);
        }
    }
}

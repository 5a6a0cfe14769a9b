//! Lanes: the number type of the stencil kernels, one stencil in `f64` or two at once in
//! [`F2`] (SIMD), bit-identical lane by lane.

use std::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign};

/// The number type of the stencil Hessian: `f64` for one stencil, [`F2`] for two at once.
///
/// The kernel is written once, generic over the lane type; every operation of `F2` is the
/// same IEEE operation of `f64` on each lane, so each lane of a two-stencil evaluation is
/// bit-identical to the one-stencil evaluation (Rust never contracts `a * b + c` into a fused
/// multiply-add, and nalgebra's `dot` and `cross` are the same generic code for both).
pub(crate) trait Lane:
    nalgebra::Scalar
    + Copy
    + Default
    + num_traits::Zero
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + DivAssign
{
    /// The constant `v` in every lane.
    fn splat(v: f64) -> Self;

    /// Lane `k`.
    fn lane(self, k: usize) -> f64;
}

impl Lane for f64 {
    #[inline(always)]
    fn splat(v: f64) -> f64 {
        v
    }

    #[inline(always)]
    fn lane(self, k: usize) -> f64 {
        debug_assert_eq!(k, 0);
        self
    }
}

/// Two `f64` lanes, operated on elementwise (one lane per stencil): `wide`'s `f64x2`, which
/// is an SSE2 register on x86_64 (`addpd`, `mulpd`, ...), a NEON one on aarch64, and a plain
/// array elsewhere. LLVM does not pack a plain `[f64; 2]` well enough in a kernel this long.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct F2(wide::f64x2);

impl F2 {
    /// The lanes `[a, b]`.
    #[inline(always)]
    pub(super) fn new(a: f64, b: f64) -> F2 {
        F2(wide::f64x2::new([a, b]))
    }
}

impl PartialEq for F2 {
    fn eq(&self, o: &F2) -> bool {
        self.0.as_array() == o.0.as_array()
    }
}

impl Lane for F2 {
    #[inline(always)]
    fn splat(v: f64) -> F2 {
        F2(wide::f64x2::splat(v))
    }

    #[inline(always)]
    fn lane(self, k: usize) -> f64 {
        self.0.as_array()[k]
    }
}

/// The elementwise binary operator `$op` (and its assigning form) on the lanes of `F2`.
macro_rules! f2_binary_op {
    ($Op:ident, $op:ident, $OpAssign:ident, $op_assign:ident, $sym:tt) => {
        impl $Op for F2 {
            type Output = F2;
            #[inline(always)]
            fn $op(self, o: F2) -> F2 {
                F2(self.0 $sym o.0)
            }
        }
        impl $OpAssign for F2 {
            #[inline(always)]
            fn $op_assign(&mut self, o: F2) {
                *self = *self $sym o;
            }
        }
    };
}

f2_binary_op!(Add, add, AddAssign, add_assign, +);
f2_binary_op!(Sub, sub, SubAssign, sub_assign, -);
f2_binary_op!(Mul, mul, MulAssign, mul_assign, *);
f2_binary_op!(Div, div, DivAssign, div_assign, /);

impl Neg for F2 {
    type Output = F2;
    /// The sign flipped (as `f64`'s `-`, not `0 - x`).
    #[inline(always)]
    fn neg(self) -> F2 {
        F2(-self.0)
    }
}

impl num_traits::Zero for F2 {
    #[inline(always)]
    fn zero() -> F2 {
        F2::splat(0.0)
    }
    fn is_zero(&self) -> bool {
        *self.0.as_array() == [0.0; 2]
    }
}

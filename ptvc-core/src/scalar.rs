//! The scalar the core computes in: `f32` (firmware-typical) or `f64`.

use nalgebra::RealField;

/// A real scalar the core can compute in and read from / write to a table.
///
/// Implemented for `f32` and `f64` only. Everything the control law needs comes from
/// [`RealField`] (with nalgebra's `libm` feature, so it works without `std`); this trait only
/// adds the little-endian byte encoding of the table and lossless-enough conversions.
pub trait Real: RealField + Copy {
    /// Scalar code in the table header: the size of one scalar in bytes (4 or 8).
    const TABLE_CODE: u8;
    /// Size of one encoded scalar in bytes.
    const BYTES: usize;
    /// Tolerance for "unit" and "orthogonal" checks on table frames.
    const FRAME_TOLERANCE: f64;

    /// Decodes a little-endian scalar from the first `BYTES` bytes; `None` if too short.
    fn read_le(bytes: &[u8]) -> Option<Self>;
    /// Encodes into the first `BYTES` bytes of `out`; `None` if too short.
    fn write_le(self, out: &mut [u8]) -> Option<()>;
    /// Converts from `f64` (rounding for `f32`).
    fn of(x: f64) -> Self;
    /// Converts to `f64`.
    fn to_f64(self) -> f64;
    /// True when neither NaN nor infinite.
    fn finite(self) -> bool;
    /// max(self, other) with `f32::max`'s rule for NaN (a NaN gives the other), written as a
    /// comparison so that it inlines: without ARMv8's `vmaxnm`, as on a Cortex-M4F,
    /// `f32::max` is a call to `fmaxf`. The tick calls only this.
    #[inline(always)]
    #[allow(clippy::eq_op)]
    fn larger(self, other: Self) -> Self {
        if self >= other || other != other {
            self
        } else {
            other
        }
    }
    /// min(self, other), as [`Real::larger`].
    #[inline(always)]
    #[allow(clippy::eq_op)]
    fn smaller(self, other: Self) -> Self {
        if self <= other || other != other {
            self
        } else {
            other
        }
    }
    /// (sin x, cos x): [`crate::math::sin_cos`] for `f32` (single precision throughout, so
    /// the FPU of a Cortex-M4F computes it), libm for `f64`. The tick calls only this.
    fn sincos(self) -> (Self, Self);
    /// √x, correctly rounded: [`crate::math::sqrt`] for `f32` (`vsqrt.f32` on hard-float
    /// ARM), libm for `f64`. The tick calls only this.
    fn square_root(self) -> Self;
}

impl Real for f32 {
    const TABLE_CODE: u8 = 4;
    const BYTES: usize = 4;
    const FRAME_TOLERANCE: f64 = 1e-4;

    fn read_le(bytes: &[u8]) -> Option<Self> {
        Some(f32::from_le_bytes(bytes.get(..4)?.try_into().ok()?))
    }
    fn write_le(self, out: &mut [u8]) -> Option<()> {
        out.get_mut(..4)?.copy_from_slice(&self.to_le_bytes());
        Some(())
    }
    fn of(x: f64) -> Self {
        x as f32
    }
    fn to_f64(self) -> f64 {
        self as f64
    }
    fn finite(self) -> bool {
        self.is_finite()
    }
    fn sincos(self) -> (Self, Self) {
        crate::math::sin_cos(self)
    }
    fn square_root(self) -> Self {
        crate::math::sqrt(self)
    }
}

impl Real for f64 {
    const TABLE_CODE: u8 = 8;
    const BYTES: usize = 8;
    const FRAME_TOLERANCE: f64 = 1e-9;

    fn read_le(bytes: &[u8]) -> Option<Self> {
        Some(f64::from_le_bytes(bytes.get(..8)?.try_into().ok()?))
    }
    fn write_le(self, out: &mut [u8]) -> Option<()> {
        out.get_mut(..8)?.copy_from_slice(&self.to_le_bytes());
        Some(())
    }
    fn of(x: f64) -> Self {
        x
    }
    fn to_f64(self) -> f64 {
        self
    }
    fn finite(self) -> bool {
        self.is_finite()
    }
    fn sincos(self) -> (Self, Self) {
        nalgebra::ComplexField::sin_cos(self)
    }
    fn square_root(self) -> Self {
        nalgebra::ComplexField::sqrt(self)
    }
}

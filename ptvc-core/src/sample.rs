//! Sampling the table at a path parameter σ between two rows.
//!
//! q_r = f(σ), f′(σ), f″(σ) come from one Hermite interpolant per interval, built from f at
//! the first row and f′, f″ at both ([`Quintic::from_derivatives`]), so the sampled f′ is
//! exactly d/dσ of the sampled f (the reference (37)–(39) is self-consistent). The nominal b = ṡ² is linear on the interval and s̈ = a_k
//! constant, as the planner's discretisation of (34) assumes.

use crate::frame::NaturalFrame;
use crate::robot::JointVector;
use crate::scalar::Real;
use crate::table::{Row, Table};
use nalgebra::Vector3;

/// The path and its nominal timing at one σ.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathSample<T: Real, const N: usize> {
    /// f(σ) = q_r,∥ (37).
    pub f: JointVector<T, N>,
    /// f′(σ).
    pub df: JointVector<T, N>,
    /// f″(σ).
    pub ddf: JointVector<T, N>,
    /// Nominal path velocity ṡ(σ) = √b(σ).
    pub s_dot: T,
    /// Nominal path acceleration s̈(σ) (piecewise constant).
    pub s_ddot: T,
    /// Natural frame of the interval.
    pub frame: NaturalFrame<T>,
    /// Path point of the interval's first row (with `frame`, gives the center of curvature).
    pub anchor: Vector3<T>,
    /// Index of the interval's first row.
    pub interval: usize,
    /// σ − s_k: how far along the path σ lies from the interval's first row (m, ≥ 0), where
    /// `anchor` and `frame` were taken ([`NaturalFrame::point_ahead`]).
    pub offset: T,
}

/// Value, first and second derivative of a function at one knot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Knot<T: Real, const N: usize> {
    /// Knot position s.
    pub s: T,
    /// f(s).
    pub f: JointVector<T, N>,
    /// f′(s).
    pub df: JointVector<T, N>,
    /// f″(s).
    pub ddf: JointVector<T, N>,
}

/// The quintic Hermite interpolant through two knots (f, f′, f″ at both ends), at σ: its
/// value, first and second derivative. It reproduces polynomials up to degree 5 exactly.
pub fn hermite5_knots<T: Real, const N: usize>(
    r0: &Knot<T, N>,
    r1: &Knot<T, N>,
    sigma: T,
) -> (JointVector<T, N>, JointVector<T, N>, JointVector<T, N>) {
    Quintic::new(r0, r1).eval(sigma)
}

/// The quintic Hermite interpolant of one interval as monomial coefficients in
/// t = (σ − s0)/h ∈ [0, 1]: p(t) = f0 + v0 t + c2 t² + c3 t³ + c4 t⁴ + c5 t⁵. Built once per
/// interval, evaluated by Horner's rule.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quintic<T: Real, const N: usize> {
    s0: T,
    inv_h: T,
    f0: JointVector<T, N>,
    v0: JointVector<T, N>,
    c2: JointVector<T, N>,
    c3: JointVector<T, N>,
    c4: JointVector<T, N>,
    c5: JointVector<T, N>,
}

impl<T: Real, const N: usize> Quintic<T, N> {
    /// The interpolant through `k0` and `k1` (k1.s > k0.s).
    pub fn new(k0: &Knot<T, N>, k1: &Knot<T, N>) -> Self {
        let h = k1.s - k0.s;
        let c = |x: f64| T::of(x);
        let h2 = h * h;
        let d = k1.f - k0.f;
        let (v0, v1) = (k0.df * h, k1.df * h);
        let (w0, w1) = (k0.ddf * h2, k1.ddf * h2);
        Quintic {
            s0: k0.s,
            inv_h: T::one() / h,
            f0: k0.f,
            v0,
            c2: w0 * c(0.5),
            c3: d * c(10.0) - v0 * c(6.0) - v1 * c(4.0) - w0 * c(1.5) + w1 * c(0.5),
            c4: d * c(-15.0) + v0 * c(8.0) + v1 * c(7.0) + w0 * c(1.5) - w1,
            c5: d * c(6.0) - v0 * c(3.0) - v1 * c(3.0) - w0 * c(0.5) + w1 * c(0.5),
        }
    }

    /// The interpolant from f at `k0` and f′, f″ at both knots: the increment f(s1) − f(s0) is
    /// taken from the derivatives, h(f′0 + f′1)/2 + h²(f″0 − f″1)/12 (exact to O(h⁵ f⁽⁵⁾)),
    /// not from the two stored values, which makes it a quartic (c5 = 0).
    ///
    /// Why: the stored f carry the table's rounding, ε|f| each (1.2e-7 rad at |f| = 2 in
    /// `f32`). The quintic through both values turns an error δ in their difference into
    /// f″ errors up to 5.8 δ/h²: 0.4 rad/m² at the paper's grid (h ≈ 1.9 mm), which σ̇² makes
    /// a few rad/s² of noise in q̈_r, sampled at random phase each tick (on s3 in `f32` it
    /// doubled the error of every controller against `f64`). From the derivatives the
    /// rounding enters f″ as ≤ 3ε|f′|/h instead, and f at the next knot differs from its
    /// stored value by that rounding and the O(h⁵) term only.
    pub fn from_derivatives(k0: &Knot<T, N>, k1: &Knot<T, N>) -> Self {
        let h = k1.s - k0.s;
        let c = |x: f64| T::of(x);
        let (v0, v1) = (k0.df * h, k1.df * h);
        let (w0, w1) = (k0.ddf * (h * h), k1.ddf * (h * h));
        // p′(1) = v1 and p″(1) = w1 with p = f0 + v0 t + w0 t²/2 + c3 t³ + c4 t⁴.
        let dv = v1 - v0;
        let c4 = (w0 + w1) * c(0.25) - dv * c(0.5);
        let c3 = (dv - w0 - c4 * c(4.0)) * c(1.0 / 3.0);
        Quintic {
            s0: k0.s,
            inv_h: T::one() / h,
            f0: k0.f,
            v0,
            c2: w0 * c(0.5),
            c3,
            c4,
            c5: JointVector::zeros(),
        }
    }

    /// f, f′, f″ at σ.
    pub fn eval(&self, sigma: T) -> (JointVector<T, N>, JointVector<T, N>, JointVector<T, N>) {
        let c = |x: f64| T::of(x);
        let t = (sigma - self.s0) * self.inv_h;
        let (c2, c3, c4, c5) = (&self.c2, &self.c3, &self.c4, &self.c5);
        let f = self.f0 + (self.v0 + (c2 + (c3 + (c4 + c5 * t) * t) * t) * t) * t;
        let df = (self.v0 + (c2 * c(2.0) + (c3 * c(3.0) + (c4 * c(4.0) + c5 * (c(5.0) * t)) * t) * t) * t)
            * self.inv_h;
        let ddf = (c2 * c(2.0) + (c3 * c(6.0) + (c4 * c(12.0) + c5 * (c(20.0) * t)) * t) * t)
            * (self.inv_h * self.inv_h);
        (f, df, ddf)
    }
}

/// One interval of the table ready to sample: its quintic and the row data the tick needs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment<T: Real, const N: usize> {
    /// Index of the interval's first row.
    pub interval: usize,
    s0: T,
    s1: T,
    b0: T,
    a0: T,
    quintic: Quintic<T, N>,
    frame: NaturalFrame<T>,
    anchor: Vector3<T>,
}

impl<T: Real, const N: usize> Segment<T, N> {
    /// The interval [r0.s, r1.s] (rows `interval` and `interval + 1`).
    pub fn new(r0: &Row<T, N>, r1: &Row<T, N>, interval: usize) -> Self {
        Segment {
            interval,
            s0: r0.s,
            s1: r1.s,
            b0: r0.b,
            a0: r0.a,
            quintic: Quintic::from_derivatives(&r0.knot(), &r1.knot()),
            frame: r0.frame,
            anchor: r0.p,
        }
    }

    /// The sample at σ, clamped into the interval. Fixed work.
    pub fn at(&self, sigma: T) -> PathSample<T, N> {
        let sigma = sigma.larger(self.s0).smaller(self.s1);
        let (f, df, ddf) = self.quintic.eval(sigma);
        // b(σ) = b_k + 2 a_k (σ − s_k), linear on the interval (35).
        let b = (self.b0 + T::of(2.0) * self.a0 * (sigma - self.s0)).larger(T::zero());
        PathSample {
            f,
            df,
            ddf,
            s_dot: b.square_root(),
            s_ddot: self.a0,
            frame: self.frame,
            anchor: self.anchor,
            interval: self.interval,
            offset: sigma - self.s0,
        }
    }
}

/// Finds the interval of σ, starting from the previous one, and keeps that interval decoded.
///
/// σ moves by ṡ·dt per tick, a fraction of an interval at the paper's grids, so the search
/// walks at most [`WALK_STEPS`] rows from the last interval; a larger jump (a reset, a
/// corrupted σ) falls back to a bisection of ⌈log₂ rows⌉ steps. Either way the work is
/// bounded. While σ stays in one interval, sampling only evaluates the cached quintic; the
/// two rows are decoded and the quintic built once per interval.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Cursor<T: Real, const N: usize> {
    interval: usize,
    segment: Option<Segment<T, N>>,
}

/// Rows walked before the cursor switches to bisection.
pub const WALK_STEPS: usize = 4;

impl<T: Real, const N: usize> Cursor<T, N> {
    /// A cursor at the first interval.
    pub const fn new() -> Self {
        Cursor { interval: 0, segment: None }
    }

    /// Index k of the interval [s_k, s_k+1) containing σ (σ clamped to the table's range).
    pub fn locate(&mut self, table: &Table<'_, T, N>, sigma: T) -> usize {
        let last = table.rows() - 2;
        let s = |k: usize| table.s(k).unwrap_or(T::zero());
        let mut k = self.interval.min(last);
        let mut steps = 0;
        while steps < WALK_STEPS {
            if k < last && sigma >= s(k + 1) {
                k += 1;
            } else if k > 0 && sigma < s(k) {
                k -= 1;
            } else {
                self.interval = k;
                return k;
            }
            steps += 1;
        }
        // Bisection: the largest k with s_k ≤ σ.
        let (mut lo, mut hi) = (0usize, last);
        while lo < hi {
            let mid = hi - (hi - lo) / 2;
            if s(mid) <= sigma {
                lo = mid;
            } else {
                hi = mid - 1;
            }
        }
        self.interval = lo;
        lo
    }

    /// The path sample at σ; `None` only if the table cannot be read (never for a table that
    /// passed [`Table::from_bytes`]).
    pub fn sample(&mut self, table: &Table<'_, T, N>, sigma: T) -> Option<PathSample<T, N>> {
        let k = self.locate(table, sigma);
        if !matches!(&self.segment, Some(segment) if segment.interval == k) {
            self.segment = Some(Segment::new(&table.row(k)?, &table.row(k + 1)?, k));
        }
        self.segment.as_ref().map(|segment| segment.at(sigma))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::table::{table_bytes, write_table};
    use nalgebra::Vector2;
    use proptest::prelude::*;

    fn hermite5(
        r0: &Row<f64, 2>,
        r1: &Row<f64, 2>,
        sigma: f64,
    ) -> (JointVector<f64, 2>, JointVector<f64, 2>, JointVector<f64, 2>) {
        hermite5_knots(&r0.knot(), &r1.knot(), sigma)
    }

    fn sample_interval(
        r0: &Row<f64, 2>,
        r1: &Row<f64, 2>,
        sigma: f64,
        interval: usize,
    ) -> PathSample<f64, 2> {
        Segment::new(r0, r1, interval).at(sigma)
    }

    fn row(s: f64, b: f64, a: f64, k: f64) -> Row<f64, 2> {
        // f(s) = (sin ks, cos 2s)
        Row {
            s,
            b,
            a,
            f: Vector2::new((k * s).sin(), (2.0 * s).cos()),
            df: Vector2::new(k * (k * s).cos(), -2.0 * (2.0 * s).sin()),
            ddf: Vector2::new(-k * k * (k * s).sin(), -4.0 * (2.0 * s).cos()),
            p: Vector3::zeros(),
            frame: NaturalFrame {
                tangent: Vector3::x(),
                normal: Vector3::y(),
                binormal: Vector3::z(),
                curvature: 0.0,
            },
        }
    }

    #[test]
    fn hermite_matches_the_ends_and_is_self_consistent() {
        let (r0, r1) = (row(0.3, 0.0, 0.0, 3.0), row(0.45, 0.0, 0.0, 3.0));
        for (r, s) in [(&r0, r0.s), (&r1, r1.s)] {
            let (f, df, ddf) = hermite5(&r0, &r1, s);
            assert!((f - r.f).amax() < 1e-12 && (df - r.df).amax() < 1e-10 && (ddf - r.ddf).amax() < 1e-8);
        }
        let h = 1e-6;
        for i in 1..20 {
            let s = 0.3 + 0.15 * i as f64 / 20.0;
            let (f_plus, df_plus, _) = hermite5(&r0, &r1, s + h);
            let (f_minus, df_minus, _) = hermite5(&r0, &r1, s - h);
            let (f, df, ddf) = hermite5(&r0, &r1, s);
            assert!(((f_plus - f_minus) / (2.0 * h) - df).amax() < 1e-7, "d/dσ f = f′ at {s}");
            assert!(((df_plus - df_minus) / (2.0 * h) - ddf).amax() < 1e-5, "d/dσ f′ = f″ at {s}");
            // and within the quintic Hermite error bound max|f⁽⁶⁾|/6! · h⁶ (t(1−t))³ ≤ 3⁶/720 · h⁶/64.
            let bound = 729.0 / 720.0 * 0.15f64.powi(6) / 64.0;
            assert!((f - Vector2::new((3.0 * s).sin(), (2.0 * s).cos())).amax() <= bound);
        }
    }

    /// A table stored in `f32`: the sampled f″ carries the rounding of the stored f′ only
    /// (bound 3ε|f′|/h of [`Quintic::from_derivatives`], with as much again for f″'s own
    /// rounding and the evaluation's), not that of the stored f (5.8 · 2ε|f|/h² ≈ 0.7 rad/m²
    /// here with the quintic through both values); f itself stays within the rounding.
    #[test]
    fn an_f32_interval_samples_f2_within_the_rounding_of_its_derivatives() {
        // f(s) = 2 + sin 3s (|f| ≈ 2, as a joint angle), h = 2 mm as at the paper's grid.
        let exact = |s: f64| (2.0 + (3.0 * s).sin(), 3.0 * (3.0 * s).cos(), -9.0 * (3.0 * s).sin());
        let knot = |s: f64| {
            // The values at the knot's own (rounded) position.
            let s = s as f32 as f64;
            let (f, df, ddf) = exact(s);
            let v = |x: f64| nalgebra::Vector1::new(x as f32);
            Knot { s: s as f32, f: v(f), df: v(df), ddf: v(ddf) }
        };
        let eps = f32::EPSILON as f64;
        let h = 0.002;
        for k in 0..200 {
            let s0 = 0.5 + k as f64 * h;
            let (k0, k1) = (knot(s0), knot(s0 + h));
            let h32 = (k1.s - k0.s) as f64;
            let q = Quintic::from_derivatives(&k0, &k1);
            for i in 0..=10 {
                let s = k0.s as f64 + h32 * i as f64 / 10.0;
                let (f, _, ddf) = q.eval(s as f32);
                let (fe, dfe, ddfe) = exact(s);
                let f2_bound = 2.0 * (3.0 * eps * dfe.abs() / h32 + 4.0 * eps * 9.0);
                assert!((ddf[0] as f64 - ddfe).abs() <= f2_bound, "f″ at {s}: {} against {ddfe}", ddf[0]);
                assert!((f[0] as f64 - fe).abs() <= 4.0 * eps * 3.0, "f at {s}");
            }
        }
    }

    #[test]
    fn speed_profile_is_linear_in_b() {
        let (r0, r1) = (row(0.0, 0.0, 2.0, 1.0), row(0.5, 2.0, 0.0, 1.0));
        let p = sample_interval(&r0, &r1, 0.125, 0);
        assert!((p.s_dot - 0.5f64.sqrt()).abs() < 1e-12);
        assert_eq!(p.s_ddot, 2.0);
        // σ outside the interval is clamped into it.
        assert_eq!(sample_interval(&r0, &r1, -1.0, 0).s_dot, 0.0);
    }

    fn table_bytes_for(n: usize) -> std::vec::Vec<u8> {
        let rows: std::vec::Vec<Row<f64, 2>> = (0..n).map(|k| row(k as f64 * 0.01, 0.0, 0.0, 1.0)).collect();
        let mut out = std::vec![0u8; table_bytes(n, 2, 8)];
        write_table(&mut out, 0, &rows).unwrap();
        out
    }

    proptest! {
        #[test]
        fn cursor_finds_the_interval(sigmas in prop::collection::vec(-0.1..1.1f64, 1..60)) {
            let bytes = table_bytes_for(101);
            let t = Table::<f64, 2>::from_bytes(&bytes).unwrap();
            let mut c = Cursor::new();
            for sigma in sigmas {
                let k = c.locate(&t, sigma);
                let expected = (0..100).rev().find(|&k| t.s(k).unwrap() <= sigma).unwrap_or(0);
                prop_assert_eq!(k, expected, "σ = {}", sigma);
            }
        }
    }

    #[test]
    fn cursor_walks_forward_in_constant_steps() {
        let bytes = table_bytes_for(101);
        let t = Table::<f64, 2>::from_bytes(&bytes).unwrap();
        let mut c = Cursor::new();
        for i in 0..1000 {
            let sigma = i as f64 * 0.001;
            let k = c.locate(&t, sigma);
            assert!(t.s(k).unwrap() <= sigma + 1e-15 && (k == 99 || sigma < t.s(k + 1).unwrap()));
        }
        assert!(c.sample(&t, 0.5).is_some());
    }
}

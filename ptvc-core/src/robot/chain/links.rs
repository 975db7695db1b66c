//! The chain as the tick evaluates it: every link in its own frame, turned once (when the
//! chain is built) so that its joint axis is z.
//!
//! With the axis on z a joint's rotation Rz(q) costs a handful of products, the links'
//! inertias about their own origins are constants, and the fixed rotation between two link
//! frames is often none at all (parallel axes) or a right-angle permutation of the axes (the
//! ±90° twists of DH tables and URDF origins). Dynamics by Featherstone's forms ("Rigid Body
//! Dynamics Algorithms", 2008, chapters 5 and 6):
//! - recursive Newton–Euler, the base accelerating at −g (the paper's (24) with q̈ given), and
//!   M(q) by composite rigid bodies, both in base axes, each link's body turned into them
//!   once;
//! - the same in link frames for a chain whose axes are all parallel, where both reduce to
//!   the plane of motion ([`parallel`]);
//!
//! and the tool pose and Jacobian from the link frames' poses in the base frame. The
//! base-frame forms in `chain.rs` compute the same (checked to 1e-12 in its tests) and serve
//! what this does not (C(q, q̇), the parameter regressor).

use crate::robot::{JointMatrix, JointVector, PositionJacobian};
use crate::scalar::Real;
use nalgebra::{Matrix3, SMatrix, Vector3};

/// A symmetric 3 × 3 matrix (an inertia tensor) by its six entries.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Sym3<T> {
    xx: T,
    yy: T,
    zz: T,
    xy: T,
    xz: T,
    yz: T,
}

impl<T: Real> Sym3<T> {
    /// The symmetric part of `m`.
    pub(super) fn of(m: &Matrix3<T>) -> Self {
        let half = T::of(0.5);
        Sym3 {
            xx: m[(0, 0)],
            yy: m[(1, 1)],
            zz: m[(2, 2)],
            xy: (m[(0, 1)] + m[(1, 0)]) * half,
            xz: (m[(0, 2)] + m[(2, 0)]) * half,
            yz: (m[(1, 2)] + m[(2, 1)]) * half,
        }
    }

    /// S v.
    fn times(&self, v: &Vector3<T>) -> Vector3<T> {
        Vector3::new(
            self.xx * v.x + self.xy * v.y + self.xz * v.z,
            self.xy * v.x + self.yy * v.y + self.yz * v.z,
            self.xz * v.x + self.yz * v.y + self.zz * v.z,
        )
    }

    /// R S Rᵀ.
    fn turned(&self, r: &Matrix3<T>) -> Self {
        // The rows of R, of B = R S, then the upper triangle of B Rᵀ.
        let r0 = Vector3::new(r[(0, 0)], r[(0, 1)], r[(0, 2)]);
        let r1 = Vector3::new(r[(1, 0)], r[(1, 1)], r[(1, 2)]);
        let r2 = Vector3::new(r[(2, 0)], r[(2, 1)], r[(2, 2)]);
        let (b0, b1, b2) = (self.times(&r0), self.times(&r1), self.times(&r2));
        Sym3 {
            xx: b0.dot(&r0),
            yy: b1.dot(&r1),
            zz: b2.dot(&r2),
            xy: b0.dot(&r1),
            xz: b0.dot(&r2),
            yz: b1.dot(&r2),
        }
    }

    /// The inertia about a point at −`t` from the origin (so that the origin is at `t` from
    /// it) of a body with this inertia about the origin, mass `m` and first moment `h`:
    /// I + 2 (t · g) 1 − (t gᵀ + g tᵀ) with g = h + m t / 2 (parallel axes, both terms).
    fn moved(&self, t: &Vector3<T>, m: T, h: &Vector3<T>) -> Self {
        let g = h + t * (m * T::of(0.5));
        let tg = t.dot(&g);
        let two = T::of(2.0);
        Sym3 {
            xx: self.xx + two * (tg - t.x * g.x),
            yy: self.yy + two * (tg - t.y * g.y),
            zz: self.zz + two * (tg - t.z * g.z),
            xy: self.xy - (t.x * g.y + g.x * t.y),
            xz: self.xz - (t.x * g.z + g.x * t.z),
            yz: self.yz - (t.y * g.z + g.y * t.z),
        }
    }

    fn add(&self, o: &Self) -> Self {
        Sym3 {
            xx: self.xx + o.xx,
            yy: self.yy + o.yy,
            zz: self.zz + o.zz,
            xy: self.xy + o.xy,
            xz: self.xz + o.xz,
            yz: self.yz + o.yz,
        }
    }
}

/// The fixed rotation F from a link's frame to its parent's at q = 0 (both with their joint
/// axes on z).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Turn<T> {
    /// F = 1: the axes parallel, the frames' x and y lined up.
    Straight,
    /// F permutes the axes with signs: (F x)_r = `sign`[r] x[`to`[r]], (Fᵀ x)_c =
    /// `back_sign`[c] x[`from`[c]].
    Axes { to: [u8; 3], sign: [T; 3], from: [u8; 3], back_sign: [T; 3] },
    /// Any other rotation.
    General(Matrix3<T>),
}

impl<T: Real> Turn<T> {
    /// F, recognised as one of the cheap kinds when its entries are those of the identity or
    /// of a signed permutation to a few units of rounding (which is all that tells them apart
    /// in this scalar).
    pub(super) fn of(f: &Matrix3<T>) -> Self {
        let close = T::default_epsilon() * T::of(4.0);
        let near = |x: T, y: T| (x - y).abs() <= close;
        if (f - Matrix3::identity()).iter().all(|&x| x.abs() <= close) {
            return Turn::Straight;
        }
        let mut to = [0; 3];
        let mut sign = [T::one(); 3];
        let mut from = [0; 3];
        let mut back_sign = [T::one(); 3];
        let mut used = [false; 3];
        for r in 0..3 {
            let mut found = None;
            for c in 0..3 {
                let x = f[(r, c)];
                if near(x.abs(), T::one()) {
                    found = Some((c, if x > T::zero() { T::one() } else { -T::one() }));
                } else if !near(x, T::zero()) {
                    return Turn::General(*f);
                }
            }
            let Some((c, s)) = found else { return Turn::General(*f) };
            let Some(seen) = used.get_mut(c) else { return Turn::General(*f) };
            if *seen {
                return Turn::General(*f);
            }
            *seen = true;
            (to[r], sign[r], from[c], back_sign[c]) = (c as u8, s, r as u8, s);
        }
        Turn::Axes { to, sign, from, back_sign }
    }

    /// F x.
    #[inline(always)]
    fn apply(&self, x: &Vector3<T>) -> Vector3<T> {
        match self {
            Turn::Straight => *x,
            Turn::Axes { to, sign, .. } => {
                Vector3::new(sign[0] * x[axis(to[0])], sign[1] * x[axis(to[1])], sign[2] * x[axis(to[2])])
            }
            Turn::General(f) => f * x,
        }
    }

    /// F as a matrix.
    pub(super) fn matrix(&self) -> Matrix3<T> {
        self.after(&Matrix3::identity())
    }

    /// P F.
    fn after(&self, p: &Matrix3<T>) -> Matrix3<T> {
        match self {
            Turn::Straight => *p,
            Turn::Axes { from, back_sign, .. } => {
                let (a, b, c) = (axis(from[0]), axis(from[1]), axis(from[2]));
                let [u, v, w] = *back_sign;
                Matrix3::new(
                    p[(0, a)] * u,
                    p[(0, b)] * v,
                    p[(0, c)] * w,
                    p[(1, a)] * u,
                    p[(1, b)] * v,
                    p[(1, c)] * w,
                    p[(2, a)] * u,
                    p[(2, b)] * v,
                    p[(2, c)] * w,
                )
            }
            Turn::General(f) => p * f,
        }
    }
}

/// An axis index as stored in [`Turn::Axes`] (always < 3; clamped so that indexing cannot
/// fail).
#[inline(always)]
fn axis(i: u8) -> usize {
    usize::from(i.min(2))
}

/// Column `k` (< 3) of a frame's rotation.
#[inline(always)]
fn column<T: Real>(p: &Matrix3<T>, k: usize) -> Vector3<T> {
    Vector3::new(p[(0, k)], p[(1, k)], p[(2, k)])
}

/// A link frame's z: its joint's axis.
#[inline(always)]
fn axis_of<T: Real>(p: &Matrix3<T>) -> Vector3<T> {
    column(p, 2)
}

/// M_ij = M_ji = `v` (indices out of range are left alone, which the callers' loops never give).
#[inline(always)]
fn set_symmetric<T: Real, const N: usize>(m: &mut JointMatrix<T, N>, i: usize, j: usize, v: T) {
    if let Some(upper) = m.get_mut((i, j)) {
        *upper = v;
    }
    if let Some(lower) = m.get_mut((j, i)) {
        *lower = v;
    }
}

/// Rz(q) x for Rz with cosine `c`, sine `s`.
#[inline(always)]
fn spin<T: Real>(c: T, s: T, x: &Vector3<T>) -> Vector3<T> {
    Vector3::new(c * x.x - s * x.y, s * x.x + c * x.y, x.z)
}

/// One link, its frame turned so that its joint axis is z.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Link<T> {
    /// The fixed rotation from this frame to the parent's at q = 0.
    pub(super) turn: Turn<T>,
    /// This frame's origin (the joint's) in the parent's frame.
    pub(super) offset: Vector3<T>,
    /// Mass (kg).
    pub(super) mass: T,
    /// First moment m c about the origin (kg m).
    pub(super) moment: Vector3<T>,
    /// Inertia about the origin (kg m²).
    pub(super) inertia: Sym3<T>,
}

/// The rotation that takes z onto the unit `axis`, a signed permutation when the axis is
/// one of the frame's own (so that it keeps the turns between links cheap).
pub(super) fn align<T: Real>(axis: &Vector3<T>) -> Matrix3<T> {
    let (one, zero) = (T::one(), T::zero());
    // Turn the axis into the upper half space by Rot_x(π) = diag(1, −1, −1) first.
    let (flip, a) =
        if axis.z < zero { (true, Vector3::new(axis.x, -axis.y, -axis.z)) } else { (false, *axis) };
    // The rotation about z × a taking z onto a: columns (e_x, e_y rotated) and a itself.
    let k = one / (one + a.z);
    let r = Matrix3::new(
        one - a.x * a.x * k,
        -a.x * a.y * k,
        a.x,
        -a.x * a.y * k,
        one - a.y * a.y * k,
        a.y,
        -a.x,
        -a.y,
        a.z,
    );
    if flip {
        Matrix3::new(one, zero, zero, zero, -one, zero, zero, zero, -one) * r
    } else {
        r
    }
}

/// The link frames' poses in the base frame at one q: each frame's rotation P_i (its z the
/// joint's axis) and origin p_i, and the joints' cosines and sines.
pub(super) struct Pose<T: Real, const N: usize> {
    pub(super) frame: [Matrix3<T>; N],
    pub(super) origin: [Vector3<T>; N],
    pub(super) cos: [T; N],
    pub(super) sin: [T; N],
}

impl<T: Real, const N: usize> Pose<T, N> {
    /// The last frame's rotation (the base's if there is no joint).
    pub(super) fn last(&self) -> Matrix3<T> {
        self.frame.last().copied().unwrap_or_else(Matrix3::identity)
    }
}

/// The joints' cosines and sines.
pub(super) fn angles<T: Real, const N: usize>(q: &JointVector<T, N>) -> ([T; N], [T; N]) {
    let mut cos = [T::zero(); N];
    let mut sin = [T::zero(); N];
    for i in 0..N {
        (sin[i], cos[i]) = q[i].sincos();
    }
    (cos, sin)
}

/// The forward pass: P_i = P_{i−1} F_i Rz(q_i), p_i = p_{i−1} + P_{i−1} t_i, from the base
/// (P = 1 at the origin).
pub(super) fn pose<T: Real, const N: usize>(links: &[Link<T>; N], q: &JointVector<T, N>) -> Pose<T, N> {
    let (cos, sin) = angles(q);
    let mut frame = [Matrix3::identity(); N];
    let mut origin = [Vector3::zeros(); N];
    let (mut rotation, mut at) = (Matrix3::<T>::identity(), Vector3::<T>::zeros());
    let slots = frame.iter_mut().zip(origin.iter_mut()).zip(cos.iter().zip(&sin));
    for (i, (link, ((p, o), (&c, &s)))) in links.iter().zip(slots).enumerate() {
        let fixed = if i == 0 {
            at = link.offset;
            link.turn.matrix()
        } else {
            at += rotation * link.offset;
            link.turn.after(&rotation)
        };
        let (x, y) = (fixed.column(0), fixed.column(1));
        rotation = Matrix3::from_columns(&[x * c + y * s, y * c - x * s, fixed.column(2).into_owned()]);
        (*p, *o) = (rotation, at);
    }
    Pose { frame, origin, cos, sin }
}

/// The forward pass of a chain whose axes are all parallel ([`parallel`]): with F_i = 1 past
/// the first link, P_i = F_0 Rz(θ_i) for θ_i = q_0 + … + q_i, whose cosine and sine follow by
/// the sum formulas, and p_i = p_{i−1} + F_0 Rz(θ_{i−1}) t_i.
pub(super) fn pose_parallel<T: Real, const N: usize>(
    links: &[Link<T>; N],
    q: &JointVector<T, N>,
) -> Pose<T, N> {
    let (cos, sin) = angles(q);
    let mut frame = [Matrix3::identity(); N];
    let mut origin = [Vector3::zeros(); N];
    let Some(first) = links.first() else { return Pose { frame, origin, cos, sin } };
    let turn = &first.turn;
    let z = turn.apply(&Vector3::z());
    // The origin from p_0 in link 0's turned axes at q = 0, and the angle θ so far.
    let mut local = Vector3::<T>::zeros();
    let (mut c, mut s) = (T::one(), T::zero());
    let slots = frame.iter_mut().zip(origin.iter_mut()).zip(cos.iter().zip(&sin));
    for (i, (link, ((p, o), (&ci, &si)))) in links.iter().zip(slots).enumerate() {
        if i > 0 {
            local += spin(c, s, &link.offset);
        }
        (c, s) = (c * ci - s * si, s * ci + c * si);
        let x = turn.apply(&Vector3::new(c, s, T::zero()));
        let y = turn.apply(&Vector3::new(-s, c, T::zero()));
        *p = Matrix3::from_columns(&[x, y, z]);
        *o = first.offset + turn.apply(&local);
    }
    Pose { frame, origin, cos, sin }
}

/// Every link after the first turns about an axis parallel to its parent's, the frames lined
/// up ([`Turn::Straight`]; a planar arm, a SCARA's arm): every link's ω and α are then along z,
/// and the planar forms below give the same M and τ as the general ones.
pub(super) fn parallel<T: Real>(links: &[Link<T>]) -> bool {
    links.iter().skip(1).all(|l| l.turn == Turn::Straight)
}

/// τ = M q̈ + C q̇ + G by recursive Newton–Euler in link frames for a [`parallel`] chain, the
/// base accelerating at −g (`lift`: −g in link 0's turned frame at q = 0). With ω = ω z and
/// α = α z, a joint's torque z · n needs only the x–y parts of the links' accelerations and
/// forces and the z part of their moments, in which ω × (I ω) has no part: each link enters by
/// its mass, the x–y parts of its first moment h and of its offset t, and I_zz.
pub(super) fn rnea_parallel<T: Real, const N: usize>(
    links: &[Link<T>; N],
    cos: &[T; N],
    sin: &[T; N],
    qd: &JointVector<T, N>,
    qdd: &JointVector<T, N>,
    lift: &Vector3<T>,
) -> JointVector<T, N> {
    // Each link's force (x, y) and moment z about its origin, in its axes.
    let mut force = [(T::zero(), T::zero()); N];
    let mut moment = [T::zero(); N];
    // The parent's ω, α and its origin's acceleration (x, y), in its axes.
    let (mut w, mut dw) = (T::zero(), T::zero());
    let (mut ax, mut ay) = (lift.x, lift.y);
    for (i, link) in links.iter().enumerate() {
        if i > 0 {
            // The joint's origin is a point of the parent: a + α × t + ω × (ω × t).
            let (t, w2) = (&link.offset, w * w);
            (ax, ay) = (ax - dw * t.y - w2 * t.x, ay + dw * t.x - w2 * t.y);
        }
        let (c, s) = (cos[i], sin[i]);
        (ax, ay) = (c * ax + s * ay, c * ay - s * ax);
        w += qd[i];
        dw += qdd[i];
        // f = m a + α × h + ω × (ω × h), n_z = I_zz α + (h × a)_z.
        let (h, w2) = (&link.moment, w * w);
        force[i] = (link.mass * ax - dw * h.y - w2 * h.x, link.mass * ay + dw * h.x - w2 * h.y);
        moment[i] = link.inertia.zz * dw + h.x * ay - h.y * ax;
    }
    let mut tau = JointVector::<T, N>::zeros();
    let (mut fx, mut fy, mut n) = (T::zero(), T::zero(), T::zero());
    for i in (0..N).rev() {
        // The outer links' wrench is at this origin in these axes; add this link's.
        fx += force[i].0;
        fy += force[i].1;
        n += moment[i];
        tau[i] = n;
        if i > 0 {
            // Into the parent's axes by Rz(q_i), then about its origin: n + (t × f)_z.
            let (c, s, t) = (cos[i], sin[i], &links[i].offset);
            (fx, fy) = (c * fx - s * fy, s * fx + c * fy);
            n += t.x * fy - t.y * fx;
        }
    }
    tau
}

/// M(q) by composite rigid bodies for a [`parallel`] chain: the composite of links j…N in
/// frame j by its mass, first moment (x, y) and I_zz gives M_jj = I_zz; its momentum turning
/// at unit rate about joint j, f = z × h and n_z = I_zz, carried frame by frame towards the
/// base, gives M_ij = n_z at each joint i < j.
pub(super) fn mass_matrix_parallel<T: Real, const N: usize>(
    links: &[Link<T>; N],
    cos: &[T; N],
    sin: &[T; N],
) -> JointMatrix<T, N> {
    let mut m = JointMatrix::<T, N>::zeros();
    let (mut mass, mut hx, mut hy, mut izz) = (T::zero(), T::zero(), T::zero(), T::zero());
    for j in (0..N).rev() {
        let link = &links[j];
        mass += link.mass;
        hx += link.moment.x;
        hy += link.moment.y;
        izz += link.inertia.zz;
        set_symmetric(&mut m, j, j, izz);
        let (mut fx, mut fy, mut n) = (-hy, hx, izz);
        for i in (0..j).rev() {
            // From frame i + 1 into frame i, about its origin.
            let (c, s, t) = (cos[i + 1], sin[i + 1], &links[i + 1].offset);
            (fx, fy) = (c * fx - s * fy, s * fx + c * fy);
            n += t.x * fy - t.y * fx;
            set_symmetric(&mut m, i, j, n);
        }
        if j > 0 {
            // The composite into the parent's frame: h turned, then both moved by t
            // (parallel axes about z: I_zz + 2 (t · h) + m |t|², in x–y).
            let (c, s, t) = (cos[j], sin[j], &link.offset);
            let (rx, ry) = (c * hx - s * hy, s * hx + c * hy);
            izz += (t.x * rx + t.y * ry) * T::of(2.0) + mass * (t.x * t.x + t.y * t.y);
            (hx, hy) = (rx + mass * t.x, ry + mass * t.y);
        }
    }
    m
}

/// The links' bodies in base axes at a pose: mass, first moment and inertia about the joint's
/// origin p_i (P h, P I Pᵀ).
pub(super) struct Bodies<T: Real, const N: usize> {
    moment: [Vector3<T>; N],
    inertia: [Sym3<T>; N],
}

/// Every link's body turned into base axes (independent of one another).
pub(super) fn bodies<T: Real, const N: usize>(links: &[Link<T>; N], pose: &Pose<T, N>) -> Bodies<T, N> {
    let mut out = Bodies { moment: [Vector3::zeros(); N], inertia: [Sym3::of(&Matrix3::zeros()); N] };
    let slots = out.moment.iter_mut().zip(out.inertia.iter_mut());
    for ((h, i), (link, p)) in slots.zip(links.iter().zip(&pose.frame)) {
        *h = p * link.moment;
        *i = link.inertia.turned(p);
    }
    out
}

/// τ = M q̈ + C q̇ + G by recursive Newton–Euler in base axes (the bodies from [`bodies`]),
/// the base accelerating at −`gravity`: only the joints' accelerations are carried from link
/// to link; each body's terms depend on its own link alone.
pub(super) fn rnea_base<T: Real, const N: usize>(
    links: &[Link<T>; N],
    pose: &Pose<T, N>,
    bodies: &Bodies<T, N>,
    qd: &JointVector<T, N>,
    qdd: &JointVector<T, N>,
    gravity: &Vector3<T>,
) -> JointVector<T, N> {
    let mut force = [Vector3::zeros(); N];
    let mut moment = [Vector3::zeros(); N];
    let (mut omega, mut alpha, mut accel) = (Vector3::<T>::zeros(), Vector3::<T>::zeros(), -gravity);
    let mut previous = Vector3::<T>::zeros();
    let parts =
        links.iter().zip(&pose.frame).zip(&pose.origin).zip(bodies.moment.iter().zip(&bodies.inertia));
    let rates = qd.iter().zip(qdd.iter());
    for (((((link, p), o), (h, inertia)), (f, n)), (&rate, &acceleration)) in
        parts.zip(force.iter_mut().zip(moment.iter_mut())).zip(rates)
    {
        // p_i is a point of the parent body.
        let r = o - previous;
        accel += alpha.cross(&r) + omega.cross(&omega.cross(&r));
        let z = axis_of(p);
        let spin = z * rate;
        alpha += omega.cross(&spin) + z * acceleration;
        omega += spin;
        *f = accel * link.mass + alpha.cross(h) + omega.cross(&omega.cross(h));
        *n = inertia.times(&alpha) + omega.cross(&inertia.times(&omega)) + h.cross(&accel);
        previous = *o;
    }
    let mut tau = JointVector::<T, N>::zeros();
    let (mut f_out, mut n_out, mut p_out) =
        (Vector3::<T>::zeros(), Vector3::<T>::zeros(), Vector3::<T>::zeros());
    for i in (0..N).rev() {
        let (Some(t), Some(p), Some(o), Some(f), Some(n)) =
            (tau.get_mut(i), pose.frame.get(i), pose.origin.get(i), force.get(i), moment.get(i))
        else {
            continue;
        };
        // The outer links' wrench, moved from p_{i+1} to p_i.
        n_out = n + n_out + (p_out - o).cross(&f_out);
        f_out += f;
        p_out = *o;
        *t = axis_of(p).dot(&n_out);
    }
    tau
}

/// Cᵀ(q, q̇) q̇ for the Christoffel C of M, in O(N): Ṁ = C + Cᵀ, so Cᵀq̇ = Ṁq̇ − Cq̇, which
/// Lagrange's equations give as ∂T/∂q. Turning joint i by δ turns links i…N about its axis;
/// their kinetic energy then changes only through their velocity relative to the parent's
/// motion at joint i, which gives ∂T/∂q_i = −(S_i × v_{i−1}) · H_i: at the joint's origin
/// p_i, where S_i = (z_i, 0) and the parent's point moves as link i's origin does,
/// −(z_i × ω_{i−1}) · A_i − (z_i × v_i) · L_i, with (A_i, L_i) the angular momentum about
/// p_i and the linear momentum of links i…N.
pub(super) fn kinetic_gradient<T: Real, const N: usize>(
    links: &[Link<T>; N],
    pose: &Pose<T, N>,
    bodies: &Bodies<T, N>,
    qd: &JointVector<T, N>,
) -> JointVector<T, N> {
    // Per link: its momentum (angular about its origin, linear), and z_i × ω_{i−1}, z_i × v_i.
    let mut angular = [Vector3::zeros(); N];
    let mut linear = [Vector3::zeros(); N];
    let mut turn_omega = [Vector3::zeros(); N];
    let mut turn_velocity = [Vector3::zeros(); N];
    let (mut omega, mut velocity, mut previous) =
        (Vector3::<T>::zeros(), Vector3::<T>::zeros(), Vector3::zeros());
    for i in 0..N {
        let (Some(link), Some(p), Some(o), Some(h), Some(inertia)) = (
            links.get(i),
            pose.frame.get(i),
            pose.origin.get(i),
            bodies.moment.get(i),
            bodies.inertia.get(i),
        ) else {
            continue;
        };
        velocity += omega.cross(&(o - previous));
        let z = axis_of(p);
        turn_omega[i] = z.cross(&omega);
        turn_velocity[i] = z.cross(&velocity);
        omega += z * qd[i];
        linear[i] = velocity * link.mass + omega.cross(h);
        angular[i] = inertia.times(&omega) + h.cross(&velocity);
        previous = *o;
    }
    let mut out = JointVector::<T, N>::zeros();
    let (mut a, mut l, mut outer) = (Vector3::<T>::zeros(), Vector3::<T>::zeros(), Vector3::<T>::zeros());
    for i in (0..N).rev() {
        let Some(o) = pose.origin.get(i) else { continue };
        // Links i + 1 … N's momentum moved from p_{i+1} to p_i, then link i's added.
        a = angular[i] + a + (outer - o).cross(&l);
        l += linear[i];
        outer = *o;
        out[i] = -(turn_omega[i].dot(&a) + turn_velocity[i].dot(&l));
    }
    out
}

/// M(q) by composite rigid bodies in base axes about the base origin: M_ij = S_i · (I^c_j S_j)
/// for the unit twists S_i = (z_i, p_i × z_i).
pub(super) fn mass_matrix_base<T: Real, const N: usize>(
    links: &[Link<T>; N],
    pose: &Pose<T, N>,
    bodies: &Bodies<T, N>,
) -> JointMatrix<T, N> {
    let mut m = JointMatrix::<T, N>::zeros();
    let mut lever = [Vector3::zeros(); N];
    for ((l, f), o) in lever.iter_mut().zip(&pose.frame).zip(&pose.origin) {
        *l = o.cross(&axis_of(f));
    }
    let (mut mass, mut moment, mut inertia) = (T::zero(), Vector3::<T>::zeros(), Sym3::of(&Matrix3::zeros()));
    let parts =
        links.iter().zip(&pose.frame).zip(&pose.origin).zip(bodies.moment.iter().zip(&bodies.inertia));
    for (j, ((((link, p), o), (h, body)), u)) in parts.zip(&lever).enumerate().rev() {
        // The body about the base origin, added to the composite of the links beyond.
        inertia = inertia.add(&body.moved(o, link.mass, h));
        moment += h + o * link.mass;
        mass += link.mass;
        let z = axis_of(p);
        // The composite's momentum turning about joint j at unit rate: f = m u + z × h,
        // n = I z + h × u.
        let f = u * mass + z.cross(&moment);
        let n = inertia.times(&z) + moment.cross(u);
        for (i, (fi, l)) in pose.frame.iter().zip(&lever).enumerate().take(j + 1) {
            let v = axis_of(fi).dot(&n) + l.dot(&f);
            set_symmetric(&mut m, i, j, v);
        }
    }
    m
}

/// The tool point (`tool`: its origin in the last link's turned frame).
pub(super) fn tool_point<T: Real, const N: usize>(pose: &Pose<T, N>, tool: &Vector3<T>) -> Vector3<T> {
    let last = pose.origin.last().copied().unwrap_or_else(Vector3::zeros);
    last + pose.last() * tool
}

/// The 3 × N position Jacobian of the point `x`: column i is z_i × (x − p_i).
pub(super) fn position_jacobian<T: Real, const N: usize>(
    pose: &Pose<T, N>,
    x: &Vector3<T>,
) -> PositionJacobian<T, N> {
    let mut jac = PositionJacobian::<T, N>::zeros();
    for (i, (f, p)) in pose.frame.iter().zip(&pose.origin).enumerate() {
        jac.set_column(i, &f.column(2).cross(&(x - p)));
    }
    jac
}

/// The 6 × N geometric Jacobian of the frame at `x`: the linear rows of
/// [`position_jacobian`], the angular rows z_i.
pub(super) fn jacobian<T: Real, const N: usize>(pose: &Pose<T, N>, x: &Vector3<T>) -> SMatrix<T, 6, N> {
    let mut jac = SMatrix::<T, 6, N>::zeros();
    for (i, (f, p)) in pose.frame.iter().zip(&pose.origin).enumerate() {
        let z = f.column(2);
        let mut column = jac.column_mut(i);
        column.fixed_rows_mut::<3>(0).copy_from(&z.cross(&(x - p)));
        column.fixed_rows_mut::<3>(3).copy_from(&z);
    }
    jac
}

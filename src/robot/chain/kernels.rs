//! The rigid-body algorithms on a [`KinematicChain`] of any length up to
//! [`MAX_JOINTS`]: forward kinematics, recursive Newton–Euler, the
//! composite-rigid-body M(q), g(q), N(q, q̇) and the forward dynamics.
//!
//! All recursions run in *joint frames* (see [`super`]): joint i moves about
//! or along its own z axis, so its motion subspace is `e_z` and its torque
//! (force) is the z component of the moment (force) its body transmits; the
//! bodies' inertial parameters are constant in those frames. The
//! parent-to-child step at q is the joint's placement followed by `Rz(q)`
//! (revolute) or `Tz(q)` (prismatic). Joint vectors are slices of length n;
//! M(q) is written row-major into a slice of n² (it is symmetric, so the
//! order does not matter). Scratch lives in fixed-size stack arrays: nothing
//! allocates.

use nalgebra::{Matrix3, Matrix4, Vector3};

use super::{JointKind, KinematicChain, MAX_JOINTS};
use crate::robot::dynamics::{coulomb_exact, parallel_axis, DynamicsOptions, Friction};

/// Parent-to-child geometry at one q: `rot[i]` maps joint frame i to its
/// parent's, `trans[i]` is the origin of frame i in the parent.
struct Frames {
    rot: [Matrix3<f64>; MAX_JOINTS],
    trans: [Vector3<f64>; MAX_JOINTS],
}

impl Frames {
    #[inline]
    fn new(chain: &KinematicChain, q: &[f64]) -> Self {
        let mut rot = [Matrix3::zeros(); MAX_JOINTS];
        let mut trans = [Vector3::zeros(); MAX_JOINTS];
        for (i, j) in chain.joints.iter().enumerate() {
            match j.kind {
                JointKind::Revolute => {
                    // rotation · Rz(q), column by column.
                    let (s, c) = q[i].sin_cos();
                    let p = &j.rotation;
                    let (c0, c1) = (p.column(0), p.column(1));
                    let mut r = *p;
                    r.set_column(0, &(c0 * c + c1 * s));
                    r.set_column(1, &(c1 * c - c0 * s));
                    rot[i] = r;
                    trans[i] = j.translation;
                }
                JointKind::Prismatic => {
                    rot[i] = j.rotation;
                    trans[i] = j.translation + j.rotation.column(2) * q[i];
                }
            }
        }
        Frames { rot, trans }
    }
}

#[inline]
fn check_len(name: &str, v: &[f64], n: usize) {
    assert_eq!(v.len(), n, "{name} has {} entries for {n} joints", v.len());
}

impl KinematicChain {
    /// Gravity in the root frame, or zero when switched off.
    #[inline]
    fn gravity_on(&self, on: bool) -> Vector3<f64> {
        if on {
            self.gravity
        } else {
            Vector3::zeros()
        }
    }

    /// Rigid-body RNE (no armature, no friction) into `tau`; `qdd = None`
    /// is q̈ = 0.
    fn rne_rigid(
        &self,
        fr: &Frames,
        gravity: &Vector3<f64>,
        qd: &[f64],
        qdd: Option<&[f64]>,
        tau: &mut [f64],
    ) {
        let n = self.joints.len();
        let mut force = [Vector3::zeros(); MAX_JOINTS];
        let mut moment = [Vector3::zeros(); MAX_JOINTS];
        // The base is fixed; gravity enters as an upward acceleration of it.
        let mut w = Vector3::zeros();
        let mut wd = Vector3::zeros();
        let mut acc = -gravity;
        for (i, j) in self.joints.iter().enumerate() {
            let (r, t) = (&fr.rot[i], &fr.trans[i]);
            let (rate, accel) = (qd[i], qdd.map_or(0.0, |a| a[i]));
            acc = r.tr_mul(&(acc + wd.cross(t) + w.cross(&w.cross(t))));
            let w_in = r.tr_mul(&w);
            // w × (rate e_z), the term both joint kinds share.
            let w_x_ez = Vector3::new(w_in.y * rate, -w_in.x * rate, 0.0);
            wd = r.tr_mul(&wd);
            match j.kind {
                JointKind::Revolute => {
                    wd += w_x_ez + Vector3::new(0.0, 0.0, accel);
                    w = Vector3::new(w_in.x, w_in.y, w_in.z + rate);
                }
                JointKind::Prismatic => {
                    w = w_in;
                    acc += w_x_ez * 2.0 + Vector3::new(0.0, 0.0, accel);
                }
            }
            let acc_c = acc + wd.cross(&j.com) + w.cross(&w.cross(&j.com));
            force[i] = acc_c * j.mass;
            moment[i] = j.inertia * wd + w.cross(&(j.inertia * w));
        }
        let mut f = Vector3::zeros();
        let mut m = Vector3::zeros();
        for i in (0..n).rev() {
            let j = &self.joints[i];
            let (fc, mc) = if i + 1 < n {
                let rf = fr.rot[i + 1] * f;
                (rf, fr.rot[i + 1] * m + fr.trans[i + 1].cross(&rf))
            } else {
                (Vector3::zeros(), Vector3::zeros())
            };
            m = moment[i] + j.com.cross(&force[i]) + mc;
            f = force[i] + fc;
            tau[i] = match j.kind {
                JointKind::Revolute => m.z,
                JointKind::Prismatic => f.z,
            };
        }
    }

    /// Composite-rigid-body M(q), rigid body only, into `m` (n², row-major).
    fn crba(&self, fr: &Frames, out: &mut [f64]) {
        let n = self.joints.len();
        // Composite body i..n about the origin of frame i, in its axes:
        // mass, first moment h = m c, rotational inertia about the origin.
        let mut mass = [0.0; MAX_JOINTS];
        let mut h = [Vector3::zeros(); MAX_JOINTS];
        let mut rot_o = [Matrix3::zeros(); MAX_JOINTS];
        for (i, j) in self.joints.iter().enumerate() {
            mass[i] = j.mass;
            h[i] = j.com * j.mass;
            rot_o[i] = j.inertia + parallel_axis(j.mass, &j.com);
        }
        for i in (1..n).rev() {
            let (r, t) = (&fr.rot[i], &fr.trans[i]);
            let hr = r * h[i];
            let m = mass[i];
            // Ī′ = R Ī Rᵀ − [h]×[t]× − [t]×[h]× − m [t]×², with
            // [a]×[b]× = b aᵀ − (a·b) 1.
            let ht = hr * t.transpose();
            let shift = Matrix3::from_diagonal_element(2.0 * hr.dot(t)) - ht - ht.transpose()
                + parallel_axis(m, t);
            let moved = r * rot_o[i] * r.transpose() + shift;
            mass[i - 1] += m;
            h[i - 1] += hr + t * m;
            rot_o[i - 1] += moved;
        }
        let along = |kind: JointKind, mom: &Vector3<f64>, f: &Vector3<f64>| match kind {
            JointKind::Revolute => mom.z,
            JointKind::Prismatic => f.z,
        };
        for i in 0..n {
            // Spatial momentum of composite body i moving at unit joint rate.
            let (mut mom, mut f) = match self.joints[i].kind {
                JointKind::Revolute => (
                    Vector3::from(rot_o[i].column(2)),
                    Vector3::new(-h[i].y, h[i].x, 0.0),
                ),
                JointKind::Prismatic => (
                    Vector3::new(h[i].y, -h[i].x, 0.0),
                    Vector3::new(0.0, 0.0, mass[i]),
                ),
            };
            out[i * n + i] = along(self.joints[i].kind, &mom, &f);
            let mut k = i;
            while k > 0 {
                let rf = fr.rot[k] * f;
                mom = fr.rot[k] * mom + fr.trans[k].cross(&rf);
                f = rf;
                k -= 1;
                let v = along(self.joints[k].kind, &mom, &f);
                out[i * n + k] = v;
                out[k * n + i] = v;
            }
        }
    }

    /// Adds the friction torque of the chosen terms at q̇ to `tau`.
    pub(crate) fn add_friction(&self, qd: &[f64], friction: Friction, tau: &mut [f64]) {
        if friction == Friction::None {
            return;
        }
        for (i, j) in self.joints.iter().enumerate() {
            tau[i] += j.viscous * qd[i];
            if friction == Friction::Full {
                tau[i] += coulomb_exact((j.coulomb_pos, j.coulomb_neg), qd[i]);
            }
        }
    }

    /// Tip pose in the root frame at q (homogeneous 4×4).
    pub fn fkine(&self, q: &[f64]) -> Matrix4<f64> {
        check_len("q", q, self.dof());
        let fr = Frames::new(self, q);
        let mut rot = Matrix3::identity();
        let mut pos = Vector3::zeros();
        for i in 0..self.dof() {
            pos += rot * fr.trans[i];
            rot *= fr.rot[i];
        }
        let mut joint = Matrix4::identity();
        joint.fixed_view_mut::<3, 3>(0, 0).copy_from(&rot);
        joint.fixed_view_mut::<3, 1>(0, 3).copy_from(&pos);
        joint * self.tool
    }

    /// Origins of the joint frames and of the tip in the root frame at q:
    /// `out[i]` for joint i, `out[n]` for the tip (n + 1 points).
    pub fn joint_origins(&self, q: &[f64], out: &mut [Vector3<f64>]) {
        let n = self.dof();
        check_len("q", q, n);
        assert_eq!(out.len(), n + 1, "joint_origins needs n + 1 points");
        let fr = Frames::new(self, q);
        let mut rot = Matrix3::identity();
        let mut pos = Vector3::zeros();
        for ((point, r), t) in out.iter_mut().zip(&fr.rot).zip(&fr.trans).take(n) {
            pos += rot * t;
            rot *= r;
            *point = pos;
        }
        out[n] = pos + rot * Vector3::from(self.tool.fixed_view::<3, 1>(0, 3));
    }

    /// Inverse dynamics by recursive Newton–Euler into `tau`:
    /// `τ = M(q) q̈ + C(q, q̇) q̇ + g(q) [+ armature q̈] [+ friction(q̇)]`,
    /// each bracket per `opts`.
    pub fn rne_into(
        &self,
        q: &[f64],
        qd: &[f64],
        qdd: &[f64],
        opts: &DynamicsOptions,
        tau: &mut [f64],
    ) {
        let n = self.dof();
        for (name, v) in [("q", q), ("qd", qd), ("qdd", qdd), ("tau", &*tau)] {
            check_len(name, v, n);
        }
        let fr = Frames::new(self, q);
        self.rne_rigid(&fr, &self.gravity_on(opts.gravity), qd, Some(qdd), tau);
        if opts.armature {
            for (i, j) in self.joints.iter().enumerate() {
                tau[i] += j.armature * qdd[i];
            }
        }
        self.add_friction(qd, opts.friction, tau);
    }

    /// M(q) into `m` (n² entries, row-major), plus the armature on the
    /// diagonal when `armature` is set.
    pub fn inertia_into(&self, q: &[f64], armature: bool, m: &mut [f64]) {
        let n = self.dof();
        check_len("q", q, n);
        assert_eq!(m.len(), n * n, "M needs n² entries");
        self.crba(&Frames::new(self, q), m);
        if armature {
            for (i, j) in self.joints.iter().enumerate() {
                m[i * n + i] += j.armature;
            }
        }
    }

    /// Gravity load g(q) into `g`: the torques that hold the arm still.
    pub fn gravity_into(&self, q: &[f64], g: &mut [f64]) {
        let n = self.dof();
        check_len("q", q, n);
        check_len("g", g, n);
        let zeros = [0.0; MAX_JOINTS];
        self.rne_rigid(&Frames::new(self, q), &self.gravity, &zeros[..n], None, g);
    }

    /// `N(q, q̇) = C(q, q̇) q̇ + g(q) + friction(q̇)` into `out` (gravity and
    /// friction per `opts`).
    pub fn nonlinear_into(&self, q: &[f64], qd: &[f64], opts: &DynamicsOptions, out: &mut [f64]) {
        let n = self.dof();
        for (name, v) in [("q", q), ("qd", qd), ("out", &*out)] {
            check_len(name, v, n);
        }
        let fr = Frames::new(self, q);
        self.rne_rigid(&fr, &self.gravity_on(opts.gravity), qd, None, out);
        self.add_friction(qd, opts.friction, out);
    }

    /// M(q) (armature per `opts`) and N(q, q̇) together, sharing the
    /// kinematics.
    pub fn inertia_and_nonlinear_into(
        &self,
        q: &[f64],
        qd: &[f64],
        opts: &DynamicsOptions,
        m: &mut [f64],
        nl: &mut [f64],
    ) {
        let n = self.dof();
        for (name, v) in [("q", q), ("qd", qd), ("N", &*nl)] {
            check_len(name, v, n);
        }
        assert_eq!(m.len(), n * n, "M needs n² entries");
        let fr = Frames::new(self, q);
        self.crba(&fr, m);
        if opts.armature {
            for (i, j) in self.joints.iter().enumerate() {
                m[i * n + i] += j.armature;
            }
        }
        self.rne_rigid(&fr, &self.gravity_on(opts.gravity), qd, None, nl);
        self.add_friction(qd, opts.friction, nl);
    }

    /// Forward dynamics `q̈ = M(q)⁻¹ (τ − N(q, q̇))` into `qdd`, by a
    /// Cholesky factorisation of M on the stack. NaN (not a panic) when M is
    /// not positive definite.
    pub fn forward_dynamics_into(
        &self,
        q: &[f64],
        qd: &[f64],
        tau: &[f64],
        opts: &DynamicsOptions,
        qdd: &mut [f64],
    ) {
        let n = self.dof();
        check_len("tau", tau, n);
        check_len("qdd", qdd, n);
        let mut m = [0.0; MAX_JOINTS * MAX_JOINTS];
        let m = &mut m[..n * n];
        self.inertia_and_nonlinear_into(q, qd, opts, m, qdd);
        for (b, t) in qdd.iter_mut().zip(tau) {
            *b = t - *b;
        }
        solve_spd_in_place(m, n, qdd);
    }
}

/// Solves `M x = b` in place for symmetric positive definite n×n M
/// (row-major, overwritten by its Cholesky factor); `b` becomes x, or NaN
/// when M is not positive definite.
pub(crate) fn solve_spd_in_place(m: &mut [f64], n: usize, b: &mut [f64]) {
    for j in 0..n {
        let mut d = m[j * n + j];
        for k in 0..j {
            d -= m[j * n + k] * m[j * n + k];
        }
        if d.is_nan() || d <= 0.0 {
            b.iter_mut().for_each(|v| *v = f64::NAN);
            return;
        }
        let d = d.sqrt();
        m[j * n + j] = d;
        for i in j + 1..n {
            let mut s = m[i * n + j];
            for k in 0..j {
                s -= m[i * n + k] * m[j * n + k];
            }
            m[i * n + j] = s / d;
        }
    }
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= m[i * n + k] * b[k];
        }
        b[i] = s / m[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= m[k * n + i] * b[k];
        }
        b[i] = s / m[i * n + i];
    }
}

//! Forward kinematics, recursive Newton–Euler, the composite-rigid-body
//! inertia matrix, g(q), N(q, q̇) and the forward dynamics.
//!
//! All recursions run in *joint frames*: frame i′ of link i has its origin on
//! joint i's axis (the origin of DH frame i−1) and its z-axis along that axis,
//! rotated with the joint (frame i−1 followed by `Rz(q_i + offset_i)`). DH
//! frame i is then reached by the constant `Tz(d_i) Tx(a_i) Rx(α_i)`, so the
//! link's inertial parameters move into i′ once per call, the joint's motion
//! subspace is simply `e_z`, and joint torque is the z-component of the moment
//! about the origin. The parent-to-child step is
//! `R_i = Rx(α_{i−1}) Rz(q_i)`, `t_i = (a_{i−1}, 0, d_{i−1})` (modified-DH form
//! of the same chain; for link 1 the parent is the base frame).
//!
//! Everything works on fixed-size nalgebra types and never allocates.

use nalgebra::{Matrix3, Matrix4, Matrix6, Vector3, Vector6};

use super::arm::SerialArm;

/// Which friction terms an evaluation includes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Friction {
    /// Viscous `G² B q̇` and Coulomb `|G| Tc±` (Tc⁺ for q̇ > 0, Tc⁻ for
    /// q̇ < 0, none at exactly q̇ = 0, as the Robotics Toolbox does).
    #[default]
    Full,
    /// Viscous `G² B q̇` only.
    Viscous,
    /// No friction.
    None,
}

/// Which terms of the model an evaluation includes. The controller's model
/// and the plant usually differ, so every term is switchable.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DynamicsOptions {
    /// Friction terms.
    pub friction: Friction,
    /// Motor armature `G² Jm` on the diagonal of M(q).
    pub armature: bool,
    /// Gravity load.
    pub gravity: bool,
}

impl DynamicsOptions {
    /// Everything: full friction, armature, gravity (the toolbox's `rne`).
    pub const fn full() -> Self {
        DynamicsOptions {
            friction: Friction::Full,
            armature: true,
            gravity: true,
        }
    }

    /// Rigid body and gravity only: no armature, no friction.
    pub const fn rigid_body() -> Self {
        DynamicsOptions {
            friction: Friction::None,
            armature: false,
            gravity: true,
        }
    }
}

impl Default for DynamicsOptions {
    fn default() -> Self {
        Self::full()
    }
}

/// Coulomb friction of one joint, joint side: `|G| Tc⁺` for q̇ > 0,
/// `|G| Tc⁻` for q̇ < 0, 0 at exactly q̇ = 0.
#[inline]
pub(crate) fn coulomb_exact(coulomb: (f64, f64), qd: f64) -> f64 {
    if qd > 0.0 {
        coulomb.0
    } else if qd < 0.0 {
        coulomb.1
    } else {
        0.0
    }
}

/// `(sin α, cos α)` of a DH twist. The twists of almost every arm are 0 or
/// ±π/2; their values are returned from a table (bit-identical to
/// `sin_cos`), which saves a third of a call's trigonometry.
#[inline]
pub(crate) fn twist_sin_cos(alpha: f64) -> (f64, f64) {
    use std::f64::consts::FRAC_PI_2;
    // cos(±π/2) as libm returns it for the f64 nearest π/2.
    const COS_HALF_PI: f64 = 6.123233995736766e-17;
    if alpha == 0.0 {
        (0.0, 1.0)
    } else if alpha == FRAC_PI_2 {
        (1.0, COS_HALF_PI)
    } else if alpha == -FRAC_PI_2 {
        (-1.0, COS_HALF_PI)
    } else {
        alpha.sin_cos()
    }
}

/// `(c, s)` of `q + offset` for every joint.
#[inline]
fn joint_sincos(arm: &SerialArm, q: &Vector6<f64>) -> [(f64, f64); 6] {
    let mut cs = [(1.0, 0.0); 6];
    for (j, l) in arm.links.iter().enumerate() {
        let (s, c) = (q[j] + l.offset).sin_cos();
        cs[j] = (c, s);
    }
    cs
}

/// Parent-to-child geometry at one q: `rot[i]` maps joint frame i′ to its
/// parent's joint frame, `trans[i]` is the origin of i′ in the parent.
struct JointFrames {
    rot: [Matrix3<f64>; 6],
    trans: [Vector3<f64>; 6],
}

impl JointFrames {
    #[inline]
    fn new(arm: &SerialArm, q: &Vector6<f64>) -> Self {
        let cs = joint_sincos(arm, q);
        let mut rot = [Matrix3::identity(); 6];
        let mut trans = [Vector3::zeros(); 6];
        for i in 0..6 {
            let (c, s) = cs[i];
            let (ca, sa) = if i == 0 {
                (1.0, 0.0)
            } else {
                let p = &arm.links[i - 1];
                trans[i] = Vector3::new(p.a, 0.0, p.d);
                let (sa, ca) = twist_sin_cos(p.alpha);
                (ca, sa)
            };
            // Rx(α_{i−1}) · Rz(q_i)
            rot[i] = Matrix3::new(c, -s, 0.0, ca * s, ca * c, -sa, sa * s, sa * c, ca);
        }
        JointFrames { rot, trans }
    }
}

/// Inertial parameters of each link in its joint frame.
struct JointInertials {
    mass: [f64; 6],
    /// Centre of mass in i′.
    com: [Vector3<f64>; 6],
    /// Inertia about the centre of mass, i′ axes.
    inertia_c: [Matrix3<f64>; 6],
}

impl JointInertials {
    #[inline]
    fn new(arm: &SerialArm) -> Self {
        let mut out = JointInertials {
            mass: [0.0; 6],
            com: [Vector3::zeros(); 6],
            inertia_c: [Matrix3::zeros(); 6],
        };
        for (i, l) in arm.links.iter().enumerate() {
            let (sa, ca) = twist_sin_cos(l.alpha);
            let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, ca, -sa, 0.0, sa, ca);
            out.mass[i] = l.mass;
            out.com[i] = rx * l.com + Vector3::new(l.a, 0.0, l.d);
            out.inertia_c[i] = rx * l.inertia * rx.transpose();
        }
        out
    }
}

/// Gravity acceleration expressed in the base frame (zero if switched off).
#[inline]
fn base_gravity(arm: &SerialArm, on: bool) -> Vector3<f64> {
    if on {
        arm.base.fixed_view::<3, 3>(0, 0).transpose() * arm.gravity
    } else {
        Vector3::zeros()
    }
}

/// Rigid-body RNE in joint frames: τ = M q̈ + C q̇ + g (no armature, no
/// friction); `gravity` is in the base frame.
#[inline]
fn rne_rigid(
    frames: &JointFrames,
    inert: &JointInertials,
    gravity: &Vector3<f64>,
    qd: &Vector6<f64>,
    qdd: &Vector6<f64>,
) -> Vector6<f64> {
    let mut force = [Vector3::zeros(); 6];
    let mut moment = [Vector3::zeros(); 6];
    // The base is fixed; gravity enters as an upward acceleration of the base.
    let mut w = Vector3::zeros();
    let mut wd = Vector3::zeros();
    let mut acc = -gravity;
    for i in 0..6 {
        let r = &frames.rot[i];
        let t = &frames.trans[i];
        acc = r.tr_mul(&(acc + wd.cross(t) + w.cross(&w.cross(t))));
        let w_in = r.tr_mul(&w);
        wd = r.tr_mul(&wd) + Vector3::new(w_in.y * qd[i], -w_in.x * qd[i], qdd[i]);
        w = Vector3::new(w_in.x, w_in.y, w_in.z + qd[i]);
        let c = &inert.com[i];
        let acc_c = acc + wd.cross(c) + w.cross(&w.cross(c));
        force[i] = acc_c * inert.mass[i];
        let iw = inert.inertia_c[i] * w;
        moment[i] = inert.inertia_c[i] * wd + w.cross(&iw);
    }
    let mut tau = Vector6::zeros();
    let mut f = Vector3::zeros();
    let mut n = Vector3::zeros();
    for i in (0..6).rev() {
        let (fc, nc) = if i < 5 {
            let rf = frames.rot[i + 1] * f;
            (rf, frames.rot[i + 1] * n + frames.trans[i + 1].cross(&rf))
        } else {
            (Vector3::zeros(), Vector3::zeros())
        };
        n = moment[i] + inert.com[i].cross(&force[i]) + nc;
        f = force[i] + fc;
        tau[i] = n.z;
    }
    tau
}

/// Joint-space inertia by the composite-rigid-body algorithm (no armature).
#[inline]
fn crba(frames: &JointFrames, inert: &JointInertials) -> Matrix6<f64> {
    // Composite inertia of links i..6 about the origin of i′, in i′ axes:
    // mass, first moment h = m c, rotational inertia about the origin.
    let mut mass = inert.mass;
    let mut h = [Vector3::zeros(); 6];
    let mut rot_o = [Matrix3::zeros(); 6];
    for i in 0..6 {
        let c = inert.com[i];
        h[i] = c * mass[i];
        rot_o[i] = inert.inertia_c[i] + parallel_axis(mass[i], &c);
    }
    for i in (1..6).rev() {
        let r = &frames.rot[i];
        let t = &frames.trans[i];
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
    let mut out = Matrix6::zeros();
    for i in 0..6 {
        // Spatial force of the composite body moving with unit joint rate.
        let mut n: Vector3<f64> = rot_o[i].column(2).into();
        let mut f = Vector3::new(-h[i].y, h[i].x, 0.0);
        out[(i, i)] = n.z;
        let mut j = i;
        while j > 0 {
            let rf = frames.rot[j] * f;
            n = frames.rot[j] * n + frames.trans[j].cross(&rf);
            f = rf;
            j -= 1;
            out[(i, j)] = n.z;
            out[(j, i)] = n.z;
        }
    }
    out
}

/// `m (|c|² 1 − c cᵀ)`: the inertia of a point mass m at c about the origin.
#[inline]
pub(crate) fn parallel_axis(m: f64, c: &Vector3<f64>) -> Matrix3<f64> {
    (Matrix3::from_diagonal_element(c.dot(c)) - c * c.transpose()) * m
}

impl SerialArm {
    /// End-effector pose `base · A_1(q_1) ⋯ A_6(q_6) · tool` (homogeneous 4×4).
    pub fn fkine(&self, q: &Vector6<f64>) -> Matrix4<f64> {
        let cs = joint_sincos(self, q);
        let mut rot: Matrix3<f64> = self.base.fixed_view::<3, 3>(0, 0).into();
        let mut pos: Vector3<f64> = self.base.fixed_view::<3, 1>(0, 3).into();
        for (l, &(c, s)) in self.links.iter().zip(cs.iter()) {
            let (sa, ca) = twist_sin_cos(l.alpha);
            let a = Matrix3::new(c, -s * ca, s * sa, s, c * ca, -c * sa, 0.0, sa, ca);
            pos += rot * Vector3::new(l.a * c, l.a * s, l.d);
            rot *= a;
        }
        let tool_rot = self.tool.fixed_view::<3, 3>(0, 0);
        let tool_pos = self.tool.fixed_view::<3, 1>(0, 3);
        let mut out = Matrix4::identity();
        out.fixed_view_mut::<3, 1>(0, 3)
            .copy_from(&(pos + rot * tool_pos));
        out.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(rot * tool_rot));
        out
    }

    /// Inverse dynamics by recursive Newton–Euler: the joint torques that
    /// produce q̈ at (q, q̇),
    /// `τ = M(q) q̈ + C(q, q̇) q̇ + g(q) [+ G² Jm q̈] [+ G² B q̇] [+ |G| Tc±]`,
    /// with each bracket switched by `opts`.
    pub fn rne(
        &self,
        q: &Vector6<f64>,
        qd: &Vector6<f64>,
        qdd: &Vector6<f64>,
        opts: &DynamicsOptions,
    ) -> Vector6<f64> {
        let frames = JointFrames::new(self, q);
        let inert = JointInertials::new(self);
        let g = base_gravity(self, opts.gravity);
        let mut tau = rne_rigid(&frames, &inert, &g, qd, qdd);
        if opts.armature {
            tau += self.armature().component_mul(qdd);
        }
        tau += self.friction_torque(qd, opts.friction);
        tau
    }

    /// Joint-side friction torque at q̇ for the chosen terms (Coulomb with
    /// the sign convention of [`Friction::Full`]).
    pub fn friction_torque(&self, qd: &Vector6<f64>, friction: Friction) -> Vector6<f64> {
        match friction {
            Friction::None => Vector6::zeros(),
            Friction::Viscous => Vector6::from_fn(|j, _| self.links[j].joint_viscous() * qd[j]),
            Friction::Full => Vector6::from_fn(|j, _| {
                let l = &self.links[j];
                l.joint_viscous() * qd[j] + coulomb_exact(l.joint_coulomb(), qd[j])
            }),
        }
    }

    /// Joint-space inertia matrix M(q) by the composite-rigid-body
    /// algorithm, plus `diag(G² Jm)` when `armature` is set.
    pub fn inertia(&self, q: &Vector6<f64>, armature: bool) -> Matrix6<f64> {
        let frames = JointFrames::new(self, q);
        let inert = JointInertials::new(self);
        let mut m = crba(&frames, &inert);
        if armature {
            m.set_diagonal(&(m.diagonal() + self.armature()));
        }
        m
    }

    /// Gravity load g(q): the torques that hold the arm still at q (no
    /// friction, no armature).
    pub fn gravity_load(&self, q: &Vector6<f64>) -> Vector6<f64> {
        let frames = JointFrames::new(self, q);
        let inert = JointInertials::new(self);
        // At rest only the base acceleration −g propagates.
        let mut acc = -base_gravity(self, true);
        let mut force = [Vector3::zeros(); 6];
        for (i, f) in force.iter_mut().enumerate() {
            acc = frames.rot[i].tr_mul(&acc);
            *f = acc * inert.mass[i];
        }
        let mut tau = Vector6::zeros();
        let mut f = Vector3::zeros();
        let mut n = Vector3::zeros();
        for i in (0..6).rev() {
            let (fc, nc) = if i < 5 {
                let rf = frames.rot[i + 1] * f;
                (rf, frames.rot[i + 1] * n + frames.trans[i + 1].cross(&rf))
            } else {
                (Vector3::zeros(), Vector3::zeros())
            };
            n = inert.com[i].cross(&force[i]) + nc;
            f = force[i] + fc;
            tau[i] = n.z;
        }
        tau
    }

    /// The velocity-dependent and static torques the computed-torque law
    /// cancels: `N(q, q̇) = C(q, q̇) q̇ + g(q) + friction(q̇)` (gravity and
    /// friction per `opts`; armature does not enter).
    pub fn nonlinear_torque(
        &self,
        q: &Vector6<f64>,
        qd: &Vector6<f64>,
        opts: &DynamicsOptions,
    ) -> Vector6<f64> {
        let frames = JointFrames::new(self, q);
        let inert = JointInertials::new(self);
        let g = base_gravity(self, opts.gravity);
        rne_rigid(&frames, &inert, &g, qd, &Vector6::zeros())
            + self.friction_torque(qd, opts.friction)
    }

    /// M(q) and N(q, q̇) together, sharing the kinematics (what the
    /// computed-torque law and the forward dynamics need).
    pub fn inertia_and_nonlinear(
        &self,
        q: &Vector6<f64>,
        qd: &Vector6<f64>,
        opts: &DynamicsOptions,
    ) -> (Matrix6<f64>, Vector6<f64>) {
        let frames = JointFrames::new(self, q);
        let inert = JointInertials::new(self);
        let g = base_gravity(self, opts.gravity);
        let mut m = crba(&frames, &inert);
        if opts.armature {
            m.set_diagonal(&(m.diagonal() + self.armature()));
        }
        let n = rne_rigid(&frames, &inert, &g, qd, &Vector6::zeros())
            + self.friction_torque(qd, opts.friction);
        (m, n)
    }

    /// Forward dynamics `q̈ = M(q)⁻¹ (τ − N(q, q̇))` by a Cholesky
    /// factorisation of M (armature per `opts`). A disturbance torque τ_d
    /// acting against the motors is passed as `τ − τ_d`.
    ///
    /// M is positive definite for any physical arm; for a degenerate table
    /// (e.g. all inertias zero) the result is NaN rather than a panic.
    pub fn forward_dynamics(
        &self,
        q: &Vector6<f64>,
        qd: &Vector6<f64>,
        tau: &Vector6<f64>,
        opts: &DynamicsOptions,
    ) -> Vector6<f64> {
        let (m, n) = self.inertia_and_nonlinear(q, qd, opts);
        solve_spd(m, tau - n)
    }
}

/// Solves `M x = b` for symmetric positive definite 6×6 M by an in-place
/// Cholesky factorisation (NaN if M is not positive definite).
#[inline]
pub(crate) fn solve_spd(mut m: Matrix6<f64>, mut b: Vector6<f64>) -> Vector6<f64> {
    // Lower factor L overwrites the lower triangle of m.
    for j in 0..6 {
        let mut d = m[(j, j)];
        for k in 0..j {
            d -= m[(j, k)] * m[(j, k)];
        }
        if d.is_nan() || d <= 0.0 {
            return Vector6::repeat(f64::NAN);
        }
        let d = d.sqrt();
        m[(j, j)] = d;
        for i in j + 1..6 {
            let mut s = m[(i, j)];
            for k in 0..j {
                s -= m[(i, k)] * m[(j, k)];
            }
            m[(i, j)] = s / d;
        }
    }
    for i in 0..6 {
        let mut s = b[i];
        for k in 0..i {
            s -= m[(i, k)] * b[k];
        }
        b[i] = s / m[(i, i)];
    }
    for i in (0..6).rev() {
        let mut s = b[i];
        for k in i + 1..6 {
            s -= m[(k, i)] * b[k];
        }
        b[i] = s / m[(i, i)];
    }
    b
}

/// `[a]×`, the cross-product matrix.
#[inline]
fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// Spatial vector `[angular; linear]` from two halves.
#[inline]
fn spatial(top: Vector3<f64>, bottom: Vector3<f64>) -> Vector6<f64> {
    Vector6::new(top.x, top.y, top.z, bottom.x, bottom.y, bottom.z)
}

impl SerialArm {
    /// Forward dynamics by Featherstone's articulated-body algorithm, the
    /// same result as [`SerialArm::forward_dynamics`] (which factors M by
    /// Cholesky). Kept for comparison: on this 6-joint arm the Cholesky path
    /// is the faster one (see the `dynamics` bench, `forward_dynamics_aba`).
    pub fn forward_dynamics_aba(
        &self,
        q: &Vector6<f64>,
        qd: &Vector6<f64>,
        tau: &Vector6<f64>,
        opts: &DynamicsOptions,
    ) -> Vector6<f64> {
        let frames = JointFrames::new(self, q);
        let inert = JointInertials::new(self);
        let tau = tau - self.friction_torque(qd, opts.friction);
        let armature = if opts.armature {
            self.armature()
        } else {
            Vector6::zeros()
        };
        // Spatial transform parent → i′ (motion vectors) for each link.
        let mut xform = [Matrix6::zeros(); 6];
        let mut inertia = [Matrix6::zeros(); 6];
        let mut bias = [Vector6::zeros(); 6];
        let mut coriolis = [Vector6::zeros(); 6];
        let mut v = Vector6::zeros();
        for i in 0..6 {
            let e = frames.rot[i].transpose();
            let mut x = Matrix6::zeros();
            x.fixed_view_mut::<3, 3>(0, 0).copy_from(&e);
            x.fixed_view_mut::<3, 3>(3, 3).copy_from(&e);
            x.fixed_view_mut::<3, 3>(3, 0)
                .copy_from(&(-e * skew(&frames.trans[i])));
            xform[i] = x;
            let vj = Vector6::new(0.0, 0.0, qd[i], 0.0, 0.0, 0.0);
            v = x * v + vj;
            let (w, u) = (
                v.fixed_rows::<3>(0).into_owned(),
                v.fixed_rows::<3>(3).into_owned(),
            );
            let ez = Vector3::new(0.0, 0.0, qd[i]);
            coriolis[i] = spatial(w.cross(&ez), u.cross(&ez));
            let m = inert.mass[i];
            let c = inert.com[i];
            let cx = skew(&c) * m;
            let mut rb = Matrix6::zeros();
            rb.fixed_view_mut::<3, 3>(0, 0)
                .copy_from(&(inert.inertia_c[i] + parallel_axis(m, &c)));
            rb.fixed_view_mut::<3, 3>(0, 3).copy_from(&cx);
            rb.fixed_view_mut::<3, 3>(3, 0).copy_from(&cx.transpose());
            rb.fixed_view_mut::<3, 3>(3, 3)
                .copy_from(&Matrix3::from_diagonal_element(m));
            let h = rb * v;
            let (ha, hl) = (
                h.fixed_rows::<3>(0).into_owned(),
                h.fixed_rows::<3>(3).into_owned(),
            );
            bias[i] = spatial(w.cross(&ha) + u.cross(&hl), w.cross(&hl));
            inertia[i] = rb;
        }
        let mut u_col = [Vector6::zeros(); 6];
        let mut d = [0.0; 6];
        let mut u_tau = [0.0; 6];
        for i in (0..6).rev() {
            let uc: Vector6<f64> = inertia[i].column(2).into();
            d[i] = uc[2] + armature[i];
            u_tau[i] = tau[i] - bias[i][2];
            u_col[i] = uc;
            if i > 0 {
                let ia = inertia[i] - uc * uc.transpose() / d[i];
                let pa = bias[i] + ia * coriolis[i] + uc * (u_tau[i] / d[i]);
                let x = &xform[i];
                inertia[i - 1] += x.transpose() * ia * x;
                bias[i - 1] += x.transpose() * pa;
            }
        }
        let g = base_gravity(self, opts.gravity);
        let mut a = spatial(Vector3::zeros(), -g);
        let mut qdd = Vector6::zeros();
        for i in 0..6 {
            let a_in = xform[i] * a + coriolis[i];
            qdd[i] = (u_tau[i] - u_col[i].dot(&a_in)) / d[i];
            a = a_in;
            a[2] += qdd[i];
        }
        qdd
    }
}

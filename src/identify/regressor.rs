//! The identification regressor: inverse dynamics written linear in the
//! parameters, `τ = Y(q, q̇, q̈) π`.
//!
//! Per link i (the body joint i moves, in joint frame i, see
//! [`crate::robot::chain`]) the ten inertial parameters
//! `m, m cx, m cy, m cz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz` with the inertia about
//! the joint-frame origin (Pinocchio's order); then per joint the armature,
//! and the friction terms chosen by [`FrictionTerms`]: viscous (q̇), Coulomb
//! as two levels (`coulomb_pos` for q̇ > 0, `coulomb_neg` for q̇ < 0, the
//! `[robot]` table's asymmetric law) and a constant torque offset.
//!
//! The rows come from the same Newton–Euler recursion as the chain kernels
//! (velocities and accelerations outward, wrenches inward), with each body's
//! wrench kept as a 6×10 matrix acting on its parameters instead of a
//! vector, so `Y π` equals [`KinematicChain::rne_into`] up to rounding.

use nalgebra::{Matrix3, SMatrix, Vector3};

use crate::robot::chain::{JointKind, KinematicChain, MAX_JOINTS};
use crate::robot::dynamics::parallel_axis;

/// Inertial parameters per link.
pub const INERTIAL_PER_LINK: usize = 10;

/// The names of a link's ten inertial parameters (suffixed with the
/// 1-based joint number in [`Regressor::names`]).
pub const INERTIAL_NAMES: [&str; INERTIAL_PER_LINK] = [
    "m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz",
];

/// Which joint friction terms the regressor carries (the armature is always
/// there: it is what a URDF never has).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrictionTerms {
    /// Viscous friction `Fv q̇`.
    pub viscous: bool,
    /// Coulomb friction: `Fc+` for q̇ > 0, `Fc-` (≤ 0) for q̇ < 0.
    pub coulomb: bool,
    /// A constant torque offset per joint.
    pub offset: bool,
}

impl Default for FrictionTerms {
    /// Viscous and Coulomb, no offset.
    fn default() -> Self {
        FrictionTerms {
            viscous: true,
            coulomb: true,
            offset: false,
        }
    }
}

impl FrictionTerms {
    /// Parses a comma-separated list of `viscous`, `coulomb`, `offset`
    /// (`none` or an empty list for none), as `--friction` takes it.
    pub fn parse(list: &str) -> Result<Self, String> {
        let mut t = FrictionTerms {
            viscous: false,
            coulomb: false,
            offset: false,
        };
        for word in list.split(',').map(str::trim).filter(|w| !w.is_empty()) {
            match word {
                "viscous" => t.viscous = true,
                "coulomb" => t.coulomb = true,
                "offset" => t.offset = true,
                "none" => {}
                other => {
                    return Err(format!(
                        "unknown friction term {other:?}: expected a list of viscous, coulomb, offset (or none)"
                    ))
                }
            }
        }
        Ok(t)
    }

    /// The per-joint parameter names in column order (armature first).
    fn joint_names(&self) -> Vec<&'static str> {
        let mut v = vec!["Ia"];
        if self.viscous {
            v.push("Fv");
        }
        if self.coulomb {
            v.push("Fc+");
            v.push("Fc-");
        }
        if self.offset {
            v.push("off");
        }
        v
    }
}

/// The regressor of one chain: its geometry (the inertial and friction
/// values of the chain it was built from are not used) and the column
/// layout.
#[derive(Clone, Debug)]
pub struct Regressor {
    chain: KinematicChain,
    friction: FrictionTerms,
    names: Vec<String>,
    per_joint: usize,
}

/// Parent-to-child geometry at one q (as in the chain kernels).
struct Frames {
    rot: [Matrix3<f64>; MAX_JOINTS],
    trans: [Vector3<f64>; MAX_JOINTS],
}

impl Frames {
    fn new(chain: &KinematicChain, q: &[f64]) -> Self {
        let mut rot = [Matrix3::zeros(); MAX_JOINTS];
        let mut trans = [Vector3::zeros(); MAX_JOINTS];
        for (i, j) in chain.joints.iter().enumerate() {
            match j.kind {
                JointKind::Revolute => {
                    let (s, c) = q[i].sin_cos();
                    let rz = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
                    rot[i] = j.rotation * rz;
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

/// `[v]×`, the cross-product matrix.
fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// `L(v)` with `I v = L(v) [Ixx, Ixy, Iyy, Ixz, Iyz, Izz]`.
fn inertia_action(v: &Vector3<f64>) -> SMatrix<f64, 3, 6> {
    SMatrix::<f64, 3, 6>::from_columns(&[
        Vector3::new(v.x, 0.0, 0.0),
        Vector3::new(v.y, v.x, 0.0),
        Vector3::new(0.0, v.y, 0.0),
        Vector3::new(v.z, 0.0, v.x),
        Vector3::new(0.0, v.z, v.y),
        Vector3::new(0.0, 0.0, v.z),
    ])
}

impl Regressor {
    /// The regressor of `chain`'s geometry with the given friction terms.
    pub fn new(chain: &KinematicChain, friction: FrictionTerms) -> Self {
        let per_joint = friction.joint_names().len();
        let mut names = Vec::new();
        for i in 1..=chain.dof() {
            names.extend(INERTIAL_NAMES.iter().map(|p| format!("{p}{i}")));
        }
        for i in 1..=chain.dof() {
            names.extend(friction.joint_names().iter().map(|p| format!("{p}{i}")));
        }
        Regressor {
            chain: chain.clone(),
            friction,
            names,
            per_joint,
        }
    }

    /// Number of joints n (rows per sample).
    pub fn dof(&self) -> usize {
        self.chain.dof()
    }

    /// Number of parameters (columns): `10 n + n × (per-joint terms)`.
    pub fn columns(&self) -> usize {
        self.names.len()
    }

    /// The columns of the rigid-body part (`10 n`, first in the layout).
    pub fn inertial_columns(&self) -> usize {
        INERTIAL_PER_LINK * self.dof()
    }

    /// Per-joint terms (armature plus the chosen friction terms).
    pub fn per_joint_columns(&self) -> usize {
        self.per_joint
    }

    /// The friction terms in the layout.
    pub fn friction(&self) -> FrictionTerms {
        self.friction
    }

    /// The geometry the regressor is built on.
    pub fn chain(&self) -> &KinematicChain {
        &self.chain
    }

    /// Parameter names in column order, e.g. `m1, mx1, …, Izz6, Ia1, Fv1,
    /// Fc+1, Fc-1, …`.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Column of joint `j`'s (0-based) per-joint term `term` ("Ia", "Fv",
    /// "Fc+", "Fc-", "off"), if the layout has it.
    pub fn joint_column(&self, j: usize, term: &str) -> Option<usize> {
        let k = self
            .friction
            .joint_names()
            .iter()
            .position(|t| *t == term)?;
        Some(self.inertial_columns() + j * self.per_joint + k)
    }

    /// The standard parameters of `chain` (same geometry as this
    /// regressor's) in column order; a torque offset is 0.
    pub fn standard_parameters(&self, chain: &KinematicChain) -> Vec<f64> {
        assert_eq!(
            chain.dof(),
            self.dof(),
            "chain and regressor differ in joints"
        );
        let mut pi = vec![0.0; self.columns()];
        for (i, j) in chain.joints.iter().enumerate() {
            let p = &mut pi[i * INERTIAL_PER_LINK..(i + 1) * INERTIAL_PER_LINK];
            let io = j.inertia + parallel_axis(j.mass, &j.com);
            let h = j.com * j.mass;
            p.copy_from_slice(&[
                j.mass,
                h.x,
                h.y,
                h.z,
                io[(0, 0)],
                io[(0, 1)],
                io[(1, 1)],
                io[(0, 2)],
                io[(1, 2)],
                io[(2, 2)],
            ]);
        }
        for (i, j) in chain.joints.iter().enumerate() {
            for (term, value) in [
                ("Ia", j.armature),
                ("Fv", j.viscous),
                ("Fc+", j.coulomb_pos),
                ("Fc-", j.coulomb_neg),
            ] {
                if let Some(c) = self.joint_column(i, term) {
                    pi[c] = value;
                }
            }
        }
        pi
    }

    /// A copy of the regressor's chain carrying the parameters `pi`
    /// (column order): mass, centre of mass and inertia about it per link,
    /// armature and friction per joint. The torque offset has no place in a
    /// chain and is dropped; a massless link keeps its first moment out (c
    /// = 0). The result is not validated: an unconstrained estimate may be
    /// no physical body.
    pub fn chain_with_parameters(&self, pi: &[f64]) -> KinematicChain {
        assert_eq!(pi.len(), self.columns(), "parameter vector length");
        let mut chain = self.chain.clone();
        for (i, j) in chain.joints.iter_mut().enumerate() {
            let p = &pi[i * INERTIAL_PER_LINK..(i + 1) * INERTIAL_PER_LINK];
            let m = p[0];
            let h = Vector3::new(p[1], p[2], p[3]);
            let io = Matrix3::new(p[4], p[5], p[7], p[5], p[6], p[8], p[7], p[8], p[9]);
            let c = if m != 0.0 { h / m } else { Vector3::zeros() };
            j.mass = m;
            j.com = c;
            j.inertia = io - parallel_axis(m, &c);
            j.armature = self.joint_column(i, "Ia").map_or(0.0, |k| pi[k]);
            j.viscous = self.joint_column(i, "Fv").map_or(0.0, |k| pi[k]);
            j.coulomb_pos = self.joint_column(i, "Fc+").map_or(0.0, |k| pi[k]);
            j.coulomb_neg = self.joint_column(i, "Fc-").map_or(0.0, |k| pi[k]);
        }
        chain
    }

    /// The n rows of Y at one state into `out` (n × [`Self::columns`],
    /// row-major; overwritten).
    pub fn rows_into(&self, q: &[f64], qd: &[f64], qdd: &[f64], out: &mut [f64]) {
        let n = self.dof();
        let p = self.columns();
        for (name, v) in [("q", q), ("qd", qd), ("qdd", qdd)] {
            assert_eq!(v.len(), n, "{name} has {} entries for {n} joints", v.len());
        }
        assert_eq!(out.len(), n * p, "Y needs n × columns entries");
        out.iter_mut().for_each(|v| *v = 0.0);
        let fr = Frames::new(&self.chain, q);
        // Outward: angular velocity, angular acceleration and the linear
        // acceleration of each frame origin (gravity as a base acceleration).
        let mut w = Vector3::zeros();
        let mut wd = Vector3::zeros();
        let mut acc = -self.chain.gravity;
        let mut body = [SMatrix::<f64, 6, 10>::zeros(); MAX_JOINTS];
        for (i, j) in self.chain.joints.iter().enumerate() {
            let (r, t) = (&fr.rot[i], &fr.trans[i]);
            acc = r.tr_mul(&(acc + wd.cross(t) + w.cross(&w.cross(t))));
            let w_in = r.tr_mul(&w);
            let w_x_ez = Vector3::new(w_in.y * qd[i], -w_in.x * qd[i], 0.0);
            wd = r.tr_mul(&wd);
            match j.kind {
                JointKind::Revolute => {
                    wd += w_x_ez + Vector3::new(0.0, 0.0, qdd[i]);
                    w = Vector3::new(w_in.x, w_in.y, w_in.z + qd[i]);
                }
                JointKind::Prismatic => {
                    w = w_in;
                    acc += w_x_ez * 2.0 + Vector3::new(0.0, 0.0, qdd[i]);
                }
            }
            // Wrench about the frame origin, linear in the parameters:
            // f = m a + ([ω̇]× + [ω]×²) h, n = I ω̇ + ω × I ω + h × a.
            let b = &mut body[i];
            let sw = skew(&w);
            let k = skew(&wd) + sw * sw;
            b.fixed_view_mut::<3, 1>(0, 0).copy_from(&acc);
            b.fixed_view_mut::<3, 3>(0, 1).copy_from(&k);
            b.fixed_view_mut::<3, 3>(3, 1).copy_from(&(-skew(&acc)));
            let li = inertia_action(&wd) + sw * inertia_action(&w);
            b.fixed_view_mut::<3, 6>(3, 4).copy_from(&li);
        }
        // Inward: body i's wrench reaches joints i, i−1, …, 0; each joint
        // takes the component along its axis.
        for (i, b) in body.iter().enumerate().take(n) {
            let mut wr = *b;
            let mut k = i;
            loop {
                let row = match self.chain.joints[k].kind {
                    JointKind::Revolute => 5,
                    JointKind::Prismatic => 2,
                };
                let dst =
                    &mut out[k * p + i * INERTIAL_PER_LINK..k * p + (i + 1) * INERTIAL_PER_LINK];
                for (c, d) in dst.iter_mut().enumerate() {
                    *d = wr[(row, c)];
                }
                if k == 0 {
                    break;
                }
                // To the parent frame: f′ = R f, n′ = R n + t × f′.
                let (r, t) = (&fr.rot[k], &fr.trans[k]);
                let f = r * wr.fixed_view::<3, 10>(0, 0);
                let m = r * wr.fixed_view::<3, 10>(3, 0) + skew(t) * f;
                wr.fixed_view_mut::<3, 10>(0, 0).copy_from(&f);
                wr.fixed_view_mut::<3, 10>(3, 0).copy_from(&m);
                k -= 1;
            }
        }
        let base = self.inertial_columns();
        for j in 0..n {
            let row = &mut out
                [j * p + base + j * self.per_joint..j * p + base + (j + 1) * self.per_joint];
            let mut c = 0;
            row[c] = qdd[j];
            c += 1;
            if self.friction.viscous {
                row[c] = qd[j];
                c += 1;
            }
            if self.friction.coulomb {
                row[c] = if qd[j] > 0.0 { 1.0 } else { 0.0 };
                row[c + 1] = if qd[j] < 0.0 { 1.0 } else { 0.0 };
                c += 2;
            }
            if self.friction.offset {
                row[c] = 1.0;
            }
        }
    }

    /// Y stacked over samples (sample-major: the n rows of sample 0, then
    /// of sample 1, …) into a new row-major vector of `samples·n × columns`.
    pub fn stacked(&self, q: &[Vec<f64>], qd: &[Vec<f64>], qdd: &[Vec<f64>]) -> Vec<f64> {
        let (n, p) = (self.dof(), self.columns());
        let mut y = vec![0.0; q.len() * n * p];
        for (s, block) in y.chunks_exact_mut(n * p).enumerate() {
            self.rows_into(&q[s], &qd[s], &qdd[s], block);
        }
        y
    }
}

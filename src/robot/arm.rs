//! A standard-DH parameter table as data: [`Link`], [`SerialArm`], the PUMA
//! 560 instance as the Robotics Toolbox defines it (with its motor
//! parameters G, Jm, B, Tc) and its named poses. A table has no algorithms
//! of its own: `KinematicChain::from_serial_arm` (in `robot/chain/`) turns
//! it into the chain every kernel runs on, as the toolbox turns a DH robot
//! into an elementary-transform one, and `Arm::puma560` is that chain for
//! this table.
//!
//! This module is below the chain: it uses nothing else in `robot/` (and
//! names the modules above it only in prose, not as paths).

use std::fmt;

use nalgebra::{Matrix3, Matrix4, Vector3};

/// One revolute link of a serial arm: standard (distal) Denavit–Hartenberg
/// geometry, rigid-body inertia, and the motor/transmission behind the joint.
///
/// Link transform `A = Rz(q + offset) · Tz(d) · Tx(a) · Rx(alpha)`. The centre
/// of mass and the inertia are expressed in the link's own (distal) frame,
/// the one reached after `A`. Motor-side quantities (`motor_inertia`,
/// `viscous`, `coulomb_*`) are referred to the joint side by the gear ratio:
/// armature `G² Jm`, viscous `G² B`, Coulomb `|G| Tc`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Link {
    /// DH link length a [m].
    pub a: f64,
    /// DH link offset d [m].
    pub d: f64,
    /// DH link twist α [rad].
    pub alpha: f64,
    /// Joint angle offset added to q [rad].
    pub offset: f64,
    /// Joint limits `[min, max]` [rad].
    pub qlim: [f64; 2],
    /// Link mass [kg].
    pub mass: f64,
    /// Centre of mass in the link frame [m].
    pub com: Vector3<f64>,
    /// Inertia about the centre of mass, link-frame axes [kg·m²].
    pub inertia: Matrix3<f64>,
    /// Motor (armature) inertia Jm, motor side [kg·m²].
    pub motor_inertia: f64,
    /// Gear ratio G (signed; motor angle = G · joint angle).
    pub gear_ratio: f64,
    /// Viscous friction B, motor side [N·m·s/rad].
    pub viscous: f64,
    /// Coulomb friction Tc⁺ (> 0) applied when q̇ > 0, motor side [N·m].
    pub coulomb_pos: f64,
    /// Coulomb friction Tc⁻ (< 0, stored negative) applied when q̇ < 0,
    /// motor side [N·m].
    pub coulomb_neg: f64,
}

impl Link {
    /// Armature inertia referred to the joint side, `G² Jm` [kg·m²].
    pub fn armature(&self) -> f64 {
        self.gear_ratio * self.gear_ratio * self.motor_inertia
    }

    /// Viscous friction coefficient referred to the joint side, `G² B`.
    pub fn joint_viscous(&self) -> f64 {
        self.gear_ratio * self.gear_ratio * self.viscous
    }

    /// Coulomb friction levels referred to the joint side,
    /// `(|G| Tc⁺, |G| Tc⁻)`; the second is negative.
    pub fn joint_coulomb(&self) -> (f64, f64) {
        let g = self.gear_ratio.abs();
        (g * self.coulomb_pos, g * self.coulomb_neg)
    }
}

/// A six-joint serial arm with revolute joints, as plain data.
///
/// `KinematicChain::from_serial_arm` converts it for the kernels;
/// [`SerialArm::puma560`] is one instance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SerialArm {
    /// The links, base to tip.
    pub links: [Link; 6],
    /// Gravity acceleration in the world frame [m/s²], e.g. `[0, 0, -9.81]`.
    pub gravity: Vector3<f64>,
    /// Pose of the base (frame 0) in the world (homogeneous 4×4).
    pub base: Matrix4<f64>,
    /// Pose of the tool in the flange frame (frame 6) (homogeneous 4×4).
    pub tool: Matrix4<f64>,
}

/// Zero angles, the "L" shape [rad].
pub const QZ: [f64; 6] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
/// Vertical "READY" pose [rad].
pub const QR: [f64; 6] = [
    0.0,
    std::f64::consts::FRAC_PI_2,
    -std::f64::consts::FRAC_PI_2,
    0.0,
    0.0,
    0.0,
];
/// Arm stretched out along x [rad].
pub const QS: [f64; 6] = [0.0, 0.0, -std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0];
/// Nominal non-singular table-top pose, with q3 = −π (inside q3's limits;
/// +π gives the same pose and dynamics but violates them) [rad].
pub const QN: [f64; 6] = [
    0.0,
    std::f64::consts::FRAC_PI_4,
    -std::f64::consts::PI,
    0.0,
    std::f64::consts::FRAC_PI_4,
    0.0,
];

/// Why a [`SerialArm`] is not physically meaningful (see
/// [`SerialArm::validate`]).
#[derive(Clone, Debug, PartialEq)]
pub struct ArmError {
    /// Link number, 1-based; 0 for arm-level fields.
    pub link: usize,
    /// What is wrong.
    pub reason: String,
}

impl fmt::Display for ArmError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.link == 0 {
            write!(f, "arm: {}", self.reason)
        } else {
            write!(f, "link {}: {}", self.link, self.reason)
        }
    }
}

impl std::error::Error for ArmError {}

#[allow(clippy::too_many_arguments)]
fn puma_link(
    a: f64,
    d: f64,
    alpha: f64,
    qlim: [f64; 2],
    mass: f64,
    com: [f64; 3],
    diag_inertia: [f64; 3],
    motor: [f64; 5],
) -> Link {
    Link {
        a,
        d,
        alpha,
        offset: 0.0,
        qlim,
        mass,
        com: Vector3::from(com),
        inertia: Matrix3::from_diagonal(&Vector3::from(diag_inertia)),
        motor_inertia: motor[0],
        gear_ratio: motor[1],
        viscous: motor[2],
        coulomb_pos: motor[3],
        coulomb_neg: motor[4],
    }
}

impl SerialArm {
    /// The PUMA 560 with the parameters of Corke & Armstrong-Hélouvry (1994)
    /// as held by `roboticstoolbox.models.DH.Puma560()`
    /// (roboticstoolbox-python 1.5.0, including the 26.45-inch pedestal in
    /// d1); every value exactly as in the reference parameter table
    /// (tests/fixtures/dynamics/PARAMS.md).
    pub fn puma560() -> SerialArm {
        use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};
        // Joint limits from Wang & Chen 1991, exactly as the toolbox stores them.
        let links = [
            puma_link(
                0.0,
                0.6718299999999999,
                FRAC_PI_2,
                [-2.792526803190927, 2.792526803190927],
                0.0,
                [0.0, 0.0, 0.0],
                [0.0, 0.35, 0.0],
                [0.0002, -62.6111, 0.00148, 0.395, -0.435],
            ),
            puma_link(
                0.4318,
                0.0,
                0.0,
                [-FRAC_PI_4, 3.9269908169872414],
                17.4,
                [-0.3638, 0.006, 0.2275],
                [0.13, 0.524, 0.539],
                [0.0002, 107.815, 0.000817, 0.126, -0.071],
            ),
            puma_link(
                0.0203,
                0.15005,
                -FRAC_PI_2,
                [-3.9269908169872414, FRAC_PI_4],
                4.8,
                [-0.0203, -0.0141, 0.07],
                [0.066, 0.086, 0.0125],
                [0.0002, -53.7063, 0.00138, 0.132, -0.105],
            ),
            puma_link(
                0.0,
                0.4318,
                FRAC_PI_2,
                [-1.9198621771937625, 2.9670597283903604],
                0.82,
                [0.0, 0.019, 0.0],
                [0.0018, 0.0013, 0.0018],
                [3.3e-05, 76.0364, 7.12e-05, 0.0112, -0.0169],
            ),
            puma_link(
                0.0,
                0.0,
                -FRAC_PI_2,
                [-1.7453292519943295, 1.7453292519943295],
                0.34,
                [0.0, 0.0, 0.0],
                [0.0003, 0.0004, 0.0003],
                [3.3e-05, 71.923, 8.26e-05, 0.00926, -0.0145],
            ),
            puma_link(
                0.0,
                0.0,
                0.0,
                [-4.642575810304916, 4.642575810304916],
                0.09,
                [0.0, 0.0, 0.032],
                [0.00015, 0.00015, 4e-05],
                [3.3e-05, 76.686, 3.67e-05, 0.00396, -0.0105],
            ),
        ];
        SerialArm {
            links,
            gravity: Vector3::new(0.0, 0.0, -9.81),
            base: Matrix4::identity(),
            tool: Matrix4::identity(),
        }
    }

    /// Checks that every parameter is finite and physically possible:
    /// masses and motor inertias ≥ 0, friction coefficients of the right
    /// sign, link inertias symmetric with non-negative principal moments,
    /// joint limits ordered, base and tool rigid transforms.
    pub fn validate(&self) -> Result<(), ArmError> {
        let err = |link: usize, reason: String| Err(ArmError { link, reason });
        for (i, l) in self.links.iter().enumerate() {
            let n = i + 1;
            let scalars = [
                ("a", l.a),
                ("d", l.d),
                ("alpha", l.alpha),
                ("offset", l.offset),
                ("qlim min", l.qlim[0]),
                ("qlim max", l.qlim[1]),
                ("mass", l.mass),
                ("Jm", l.motor_inertia),
                ("G", l.gear_ratio),
                ("B", l.viscous),
                ("Tc+", l.coulomb_pos),
                ("Tc-", l.coulomb_neg),
            ];
            for (name, v) in scalars {
                if !v.is_finite() {
                    return err(n, format!("{name} is not finite ({v})"));
                }
            }
            if l.com.iter().chain(l.inertia.iter()).any(|v| !v.is_finite()) {
                return err(n, "centre of mass or inertia is not finite".into());
            }
            if l.qlim[0] > l.qlim[1] {
                return err(n, format!("qlim min {} > max {}", l.qlim[0], l.qlim[1]));
            }
            if l.mass < 0.0 {
                return err(n, format!("negative mass {}", l.mass));
            }
            if l.motor_inertia < 0.0 || l.viscous < 0.0 {
                return err(n, "negative motor inertia or viscous friction".into());
            }
            if l.coulomb_pos < 0.0 || l.coulomb_neg > 0.0 {
                return err(n, "Coulomb friction needs Tc+ >= 0 and Tc- <= 0".into());
            }
            let scale = l.inertia.amax().max(f64::MIN_POSITIVE);
            if (l.inertia - l.inertia.transpose()).amax() > 1e-12 * scale {
                return err(n, "inertia is not symmetric".into());
            }
            // No triangle inequality: published PUMA 560 inertias break it
            // (link 1 carries only Iyy, link 3 has Iyy > Ixx + Izz) because
            // they are identified lumped values, not a rigid body's.
            let eig = l.inertia.symmetric_eigenvalues();
            if eig.min() < -1e-12 * scale {
                return err(n, "inertia has a negative principal moment".into());
            }
        }
        if self.gravity.iter().any(|v| !v.is_finite()) {
            return err(0, "gravity is not finite".into());
        }
        for (name, t) in [("base", &self.base), ("tool", &self.tool)] {
            let r = t.fixed_view::<3, 3>(0, 0);
            let rigid = (r.transpose() * r - Matrix3::identity()).amax() < 1e-9
                && (r.determinant() - 1.0).abs() < 1e-9
                && t[(3, 0)] == 0.0
                && t[(3, 1)] == 0.0
                && t[(3, 2)] == 0.0
                && t[(3, 3)] == 1.0
                && t.iter().all(|v| v.is_finite());
            if !rigid {
                return err(0, format!("{name} is not a rigid transform"));
            }
        }
        Ok(())
    }
}

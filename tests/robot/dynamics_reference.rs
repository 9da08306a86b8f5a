//! The PUMA 560 model, the chain built from its DH table
//! ([`puma560`], [`KinematicChain::from_serial_arm`]), against the Robotics
//! Toolbox / Pinocchio reference values of the DH robot in
//! tests/fixtures/dynamics (provenance in its README): the conversion and
//! the chain kernels together reproduce the toolbox's DH model.
//!
//! Tolerances: the references are printed with 17 significant digits and
//! agree with Pinocchio to 1e-13, so any disagreement beyond round-off is a
//! modelling error. Torques range over 1e-15..1e2 N·m: entries are compared
//! with `|x − ref| ≤ 1e-9 · max(1, |ref|)` (absolute 1e-9 N·m for small
//! entries, where only round-off of the large terms they cancel remains;
//! relative 1e-9 for large ones). Inertias (≤ 6 kg·m²) use the same rule.
//! Poses (unit rotations, positions < 1.5 m) are compared at 1e-12 absolute.

use std::path::{Path, PathBuf};

use nalgebra::{Matrix4, Vector3};
use puma_mpc::io::{read_numeric_table, NumericTable, TableSpec};
use puma_mpc::robot::{
    puma560, Arm, DynamicsOptions, Friction, JointState, JointVector, KinematicChain,
    Rk4Integrator, SerialArm, QN,
};

fn fixture(name: &str) -> PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .join("tests/fixtures/dynamics")
        .join(name)
}

fn names(prefix: &str, n: usize) -> Vec<String> {
    (1..=n).map(|j| format!("{prefix}{j}")).collect()
}

fn matrix_names(prefix: &str, n: usize) -> Vec<String> {
    (1..=n)
        .flat_map(|i| (1..=n).map(move |j| format!("{prefix}{i}{j}")))
        .collect()
}

fn read(name: &str, columns: &[Vec<String>]) -> NumericTable {
    let spec = TableSpec::new().required(columns.iter().flatten().cloned());
    let table = read_numeric_table(&fixture(name), &spec).expect("fixture readable");
    assert!(table.n_rows() >= 10, "{name}: too few rows");
    table
}

fn block(row: &[f64], k: usize) -> JointVector {
    JointVector::from_slice(&row[6 * k..6 * k + 6])
}

fn assert_close(what: &str, got: &[f64], want: &[f64], tol: f64, relative: bool) {
    assert_eq!(got.len(), want.len());
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        let scale = if relative { w.abs().max(1.0) } else { 1.0 };
        assert!(
            (g - w).abs() <= tol * scale,
            "{what}[{i}]: got {g:e}, want {w:e}, diff {:e}",
            (g - w).abs()
        );
    }
}

fn check_rne(file: &str, opts: DynamicsOptions) {
    let arm = puma560();
    let table = read(
        file,
        &[
            names("q", 6),
            names("qd", 6),
            names("qdd", 6),
            names("tau", 6),
        ],
    );
    for r in 0..table.n_rows() {
        let row = table.row(r);
        let tau = arm.rne(&block(row, 0), &block(row, 1), &block(row, 2), &opts);
        assert_close(
            &format!("{file} row {r}"),
            tau.as_slice(),
            &row[18..24],
            1e-9,
            true,
        );
    }
}

#[test]
fn rne_full_model() {
    check_rne("rne_reference.csv", DynamicsOptions::full());
}

#[test]
fn rne_without_coulomb() {
    check_rne(
        "rne_nocoulomb.csv",
        DynamicsOptions {
            friction: Friction::Viscous,
            ..DynamicsOptions::full()
        },
    );
}

#[test]
fn rne_without_friction() {
    check_rne(
        "rne_nofriction.csv",
        DynamicsOptions {
            friction: Friction::None,
            ..DynamicsOptions::full()
        },
    );
}

#[test]
fn rne_without_gravity_or_friction() {
    check_rne(
        "rne_nogravity_nofriction.csv",
        DynamicsOptions {
            friction: Friction::None,
            armature: true,
            gravity: false,
        },
    );
}

#[test]
fn rne_rigid_body() {
    check_rne("rne_rigidbody.csv", DynamicsOptions::rigid_body());
}

fn check_inertia(file: &str, armature: bool) {
    let arm = puma560();
    let table = read(file, &[names("q", 6), matrix_names("M", 6)]);
    for r in 0..table.n_rows() {
        let row = table.row(r);
        let m = arm.inertia(&block(row, 0), armature);
        // Fixture and JointMatrix are both row-major.
        assert_close(
            &format!("{file} row {r}"),
            m.as_slice(),
            &row[6..42],
            1e-9,
            true,
        );
    }
}

#[test]
fn inertia_with_armature() {
    check_inertia("inertia_reference.csv", true);
}

#[test]
fn inertia_without_armature() {
    check_inertia("inertia_noarmature.csv", false);
}

#[test]
fn gravity_load() {
    let arm = puma560();
    let table = read("gravity_reference.csv", &[names("q", 6), names("g", 6)]);
    for r in 0..table.n_rows() {
        let row = table.row(r);
        let g = arm.gravity_load(&block(row, 0));
        assert_close(
            &format!("gravity row {r}"),
            g.as_slice(),
            &row[6..12],
            1e-9,
            true,
        );
    }
}

#[test]
fn nonlinear_torque_at_rest_is_gravity() {
    let arm = puma560();
    let table = read("gravity_reference.csv", &[names("q", 6), names("g", 6)]);
    for r in 0..table.n_rows() {
        let row = table.row(r);
        let n = arm.nonlinear_torque(
            &block(row, 0),
            &JointVector::zeros(6),
            &DynamicsOptions::full(),
        );
        assert_close(
            &format!("N(q, 0) row {r}"),
            n.as_slice(),
            &row[6..12],
            1e-9,
            true,
        );
    }
}

#[test]
fn nonlinear_torque_is_rne_without_acceleration() {
    // rne_nocoulomb rows minus M q̈ (M with armature) give N with viscous
    // friction: two references combined, independently of rne's own q̈ path.
    let arm = puma560();
    let table = read(
        "rne_nocoulomb.csv",
        &[
            names("q", 6),
            names("qd", 6),
            names("qdd", 6),
            names("tau", 6),
        ],
    );
    let opts = DynamicsOptions {
        friction: Friction::Viscous,
        ..DynamicsOptions::full()
    };
    for r in 0..table.n_rows() {
        let row = table.row(r);
        let (q, qd, qdd) = (block(row, 0), block(row, 1), block(row, 2));
        let want = block(row, 3) - arm.inertia(&q, true) * qdd;
        let n = arm.nonlinear_torque(&q, &qd, &opts);
        assert_close(
            &format!("N row {r}"),
            n.as_slice(),
            want.as_slice(),
            1e-9,
            true,
        );
    }
}

#[test]
fn forward_kinematics() {
    let arm = puma560();
    let table = read(
        "fkine_reference.csv",
        &[names("q", 6), matrix_names("T", 4)],
    );
    for r in 0..table.n_rows() {
        let row = table.row(r);
        let t = arm.fkine(&block(row, 0));
        assert_close(
            &format!("fkine row {r}"),
            t.transpose().as_slice(),
            &row[6..22],
            1e-12,
            false,
        );
    }
}

#[test]
fn forward_kinematics_applies_base_and_tool() {
    // A DH table's base and tool go into the chain's first placement and
    // tool frame (the PUMA's are identity, so the fixtures do not see them).
    let mut table = SerialArm::puma560();
    let q = [0.3, -0.2, 0.5, 1.0, -0.7, 2.0];
    let plain = puma560().fkine(&q);
    let base = Matrix4::new_translation(&Vector3::new(0.1, -0.2, 0.3))
        * Matrix4::from_euler_angles(0.1, 0.2, 0.3);
    let tool = Matrix4::new_translation(&Vector3::new(0.0, 0.0, 0.15))
        * Matrix4::from_euler_angles(-0.3, 0.0, 0.4);
    table.base = base;
    table.tool = tool;
    let got = KinematicChain::from_serial_arm(&table, "moved").fkine(&q);
    assert!((got - base * plain * tool).amax() < 1e-14);
}

fn check_fdyn(file: &str, opts: DynamicsOptions) {
    let arm = Arm::puma560();
    let table = read(
        file,
        &[
            vec!["t".to_string()],
            names("q", 6),
            names("qd", 6),
            names("tau", 6),
        ],
    );
    let first = table.row(0);
    assert_eq!(block(&first[1..], 0), JointVector::from(QN));
    let tau = block(&first[1..], 2);
    let mut state = JointState {
        q: JointVector::from(QN),
        qd: JointVector::zeros(6),
    };
    let mut rk4 = Rk4Integrator::new(1e-4);
    for r in 1..table.n_rows() {
        let row = table.row(r);
        let period = row[0] - table.row(r - 1)[0];
        assert!((period - 0.01).abs() < 1e-12);
        assert_eq!(rk4.steps_for(period), 100);
        rk4.advance(
            &arm,
            &opts,
            &mut state,
            &tau,
            &JointVector::zeros(6),
            period,
        );
        // The reference's accumulated RK4 round-off is ~1e-13; 1e-9 as for torques.
        assert_close(
            &format!("{file} q at row {r}"),
            state.q.as_slice(),
            &row[1..7],
            1e-9,
            false,
        );
        assert_close(
            &format!("{file} qd at row {r}"),
            state.qd.as_slice(),
            &row[7..13],
            1e-9,
            false,
        );
    }
    // The run must have moved the arm well beyond the tolerance.
    assert!((state.q - JointVector::from(QN)).amax() > 1e-2);
}

#[test]
fn forward_dynamics_rk4_without_friction() {
    check_fdyn(
        "fdyn_reference.csv",
        DynamicsOptions {
            friction: Friction::None,
            ..DynamicsOptions::full()
        },
    );
}

#[test]
fn forward_dynamics_rk4_with_viscous_friction() {
    check_fdyn(
        "fdyn_viscous.csv",
        DynamicsOptions {
            friction: Friction::Viscous,
            ..DynamicsOptions::full()
        },
    );
}

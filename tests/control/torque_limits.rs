//! The torque-aware controller on the shipped aggressive reference, at the
//! library level: its coupled QPs solved by the warm-started active-set
//! solver (whose rows change every sample) against Clarabel set up afresh
//! on the same QP and by its own KKT conditions (see the tolerance note
//! there); soft torque rows with the default penalty against hard rows.

use std::path::Path;

use puma_mpc::assembly::{load_reference, run_closed_loop, Assembly};
use puma_mpc::config::{self, Config, ConstraintHardness, EffectiveConfig};
use puma_mpc::control::{ControlInput, OuterLoop};
use puma_mpc::qp::{kkt_residuals, ClarabelSettings, ClarabelSolver, DenseRhs, QpSolver, QpStatus};
use puma_mpc::robot::{CoulombModel, Friction, JointVector};
use puma_mpc::sim::plant::Plant;

fn base() -> Config {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let mut c = config::load(&Path::new(root).join("experiments/torque_limits.toml")).unwrap();
    c.reference.file = format!("{root}/{}", c.reference.file);
    c
}

#[test]
fn warm_started_active_set_solves_every_torque_aware_qp_as_clarabel_does() {
    let c = base();
    let reference = load_reference(&c).unwrap();
    let eff = EffectiveConfig::new(c.clone(), reference.end_time(), "test").unwrap();
    let n = eff.n_samples();
    let sampled = reference.sample(c.run.h, n);
    let mut control = Assembly::of_validated(&c).control_loop().unwrap();
    let mut plant = Plant::new(
        Assembly::of_validated(&c).plant_arm(),
        Friction::Full,
        CoulombModel::Ramp {
            velocity_band: c.plant.coulomb_band,
        },
        c.run.plant_step,
        reference.start(),
    );
    let (mut compared, mut with_torque_rows) = (0, 0);
    for k in 0..n {
        let q = plant.state().q;
        let input = ControlInput {
            q: &q,
            qd: None,
            reference: sampled.at(k),
        };
        let ahead = &sampled.points()[k..(k + c.mpc.m).min(n)];
        let tau = control.step_with_preview(&input, ahead).unwrap().tau;
        let OuterLoop::Mpc(mpc) = control.outer() else {
            panic!("the MPC outer loop")
        };
        let rec = mpc.last_record();
        assert_eq!(rec.status, QpStatus::Optimal, "sample {k}");
        assert_eq!(rec.torque_slack_max, 0.0, "sample {k}: slack used");
        // Every 7th sample, and every sample where a torque row binds.
        if k % 7 == 0 || rec.n_active_torque > 0 {
            let data = mpc.qp_data();
            let mut omega = vec![0.0; data.n_rows()];
            mpc.last_rhs(&mut omega);
            let q_lin = mpc.last_linear_term();
            let theta = mpc.last_solution();
            let mut reference_solver =
                ClarabelSolver::new(data, &ClarabelSettings::default()).unwrap();
            let mut want = vec![0.0; theta.len()];
            let info = reference_solver.solve(q_lin, &DenseRhs(&omega), false, &mut want);
            assert_eq!(info.status, QpStatus::Optimal);
            // Clarabel stops at a relative duality gap of 1e-10, which on
            // these QPs (|f| up to ~5e6 from the large linear terms) allows a
            // suboptimality of ~5e-4, i.e. moves off by ~1e-4 along the weakly
            // weighted directions (uwt = 0.3). So the active-set solution is
            // checked by its own KKT conditions (below), and against Clarabel
            // to Clarabel's accuracy: objective no worse than 1e-9 relative,
            // moves within 1e-3 relative.
            let obj = |x: &[f64]| {
                let mut f = 0.0;
                for i in 0..x.len() {
                    f += q_lin[i] * x[i];
                    for j in 0..x.len() {
                        f += 0.5 * x[i] * data.hessian[(i, j)] * x[j];
                    }
                }
                f
            };
            let (f_as, f_cl) = (obj(theta), obj(&want));
            assert!(
                f_as <= f_cl + 1e-9 * f_cl.abs().max(1.0),
                "sample {k}: objective {f_as} vs Clarabel's {f_cl}"
            );
            let scale = want.iter().fold(1.0_f64, |m, v| m.max(v.abs()));
            let diff = theta
                .iter()
                .zip(&want)
                .fold(0.0_f64, |m, (a, b)| m.max((a - b).abs()));
            assert!(diff <= 1e-3 * scale, "sample {k}: differs by {diff}");
            // KKT: stationarity relative to the size of the linear term,
            // feasibility to the solver's primal tolerance 1e-9 (in each
            // row's units: N·m for the torque rows), λ ≥ 0, complementarity.
            let (rows, lambda) = mpc.last_active_set();
            let kkt = kkt_residuals(data, q_lin, &DenseRhs(&omega), theta, rows, lambda);
            let q_scale = q_lin.iter().fold(1.0_f64, |m, v| m.max(v.abs()));
            assert!(kkt.stationarity <= 1e-9 * q_scale, "sample {k}: {kkt:?}");
            assert!(kkt.primal <= 1e-9 && kkt.dual == 0.0, "sample {k}: {kkt:?}");
            assert!(kkt.complementarity <= 1e-6, "sample {k}: {kkt:?}");
            compared += 1;
            with_torque_rows += usize::from(rec.n_active_torque > 0);
        }
        plant.advance(&tau, &JointVector::zeros(6), c.run.h);
    }
    assert!(compared > 100, "{compared}");
    assert!(
        with_torque_rows > 20,
        "{with_torque_rows} binding samples compared"
    );
}

#[test]
fn soft_torque_rows_with_the_default_penalty_act_as_hard_rows() {
    // With u, Δu and z unbounded every torque is reachable by some u, so
    // the hard problem is always feasible and the exact penalty must leave
    // the slack at zero: the same moves as the hard rows, to rounding.
    let soft = base();
    let mut hard = base();
    hard.torque.hardness = ConstraintHardness::Hard;
    let reference = load_reference(&soft).unwrap();
    let run = |c: &Config| {
        let eff = EffectiveConfig::new(c.clone(), reference.end_time(), "test").unwrap();
        run_closed_loop(&eff, &reference).unwrap()
    };
    let (rs, rh) = (run(&soft), run(&hard));
    assert!(rs.samples.iter().any(|s| s.torque_active > 0));
    let mut worst: f64 = 0.0;
    for (a, b) in rs.samples.iter().zip(&rh.samples) {
        for j in 0..6 {
            worst = worst
                .max((a.q[j] - b.q[j]).abs())
                .max((a.u[j] - b.u[j]).abs() * 1e-3);
        }
    }
    assert!(worst <= 1e-9, "soft and hard differ by {worst}");
}

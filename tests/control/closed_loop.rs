//! The closed-loop engine through the library: determinism, the soft output
//! constraint's slack (used only when the hard problem is infeasible),
//! torque saturation, disturbances, and the default reference filter against
//! the PUMA 560's peak torques on the shipped steps.

use std::path::PathBuf;

use puma_mpc::assembly::{load_reference, run_closed_loop, Assembly};
use puma_mpc::config::{
    self, Config, ConstraintHardness, EffectiveConfig, OuterKind, PUMA560_PEAK_TORQUE,
};
use puma_mpc::control::{
    ConstraintSpec, ControlInput, MpcConstraints, OuterLoop, OutputConstraints, ReferencePreview,
};
use puma_mpc::qp::{build_solver, QpSettings, QpStatus, SolverKind};
use puma_mpc::reference::Reference;
use puma_mpc::robot::{puma560, DynamicsOptions, JointVector};
use puma_mpc::sim::plant::Plant;
use puma_mpc::sim::{summarise, RunRecord};

fn repo(file: &str) -> String {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .join(file)
        .display()
        .to_string()
}

fn effective(mut c: Config) -> (EffectiveConfig, Reference) {
    c.reference.file = repo("data/steps.csv");
    let r = load_reference(&c).unwrap();
    let e = EffectiveConfig::new(c, r.end_time(), "test").unwrap();
    (e, r)
}

/// Everything but the wall-clock fields.
fn deterministic_part(r: &RunRecord) -> Vec<u64> {
    r.samples
        .iter()
        .flat_map(|s| {
            let mut v: Vec<u64> = [s.t, s.slack]
                .iter()
                .chain(s.q_ref.iter())
                .chain(s.q.iter())
                .chain(s.e.iter())
                .chain(s.u.iter())
                .chain(s.tau.iter())
                .map(|x| x.to_bits())
                .collect();
            v.extend([
                u64::from(s.qp_iters),
                u64::from(s.qp_active),
                u64::from(s.saturated),
            ]);
            v
        })
        .collect()
}

#[test]
fn runs_are_deterministic_and_the_seed_matters() {
    let mut c = Config::default();
    c.controller.outer = OuterKind::Lqr;
    c.noise.position_std = JointVector::repeat(6, 2e-4);
    c.run.duration = Some(3.0);
    let (e, r) = effective(c.clone());
    let a = run_closed_loop(&e, &r).unwrap();
    let b = run_closed_loop(&e, &r).unwrap();
    assert_eq!(deterministic_part(&a), deterministic_part(&b));
    c.noise.seed = 1;
    let (e2, _) = effective(c);
    let d = run_closed_loop(&e2, &r).unwrap();
    assert_ne!(deterministic_part(&a), deterministic_part(&d));
    // The summary of the record is the summary of the record (no hidden state).
    assert_eq!(summarise(&a).rms_error, summarise(&b).rms_error);
}

#[test]
fn soft_output_slack_appears_only_when_needed() {
    // A tight output bound and an unknown payload: the error must cross the
    // bound at times. Whenever the QP used slack, the same QP with hard
    // output bounds must be infeasible; whenever it did not, feasible.
    let mut c = Config::default();
    c.mpc.p = 30;
    c.constraints.z_min = JointVector::repeat(6, -0.004);
    c.constraints.z_max = JointVector::repeat(6, 0.004);
    c.plant.payload_mass = 2.0;
    c.run.duration = Some(3.0);
    c.controller.solver = SolverKind::Clarabel;
    // The former default ρ₁ = 1000·max(ywt)·p, below this run's multipliers
    // at times: the slack then appears although the hard QP is feasible,
    // which exercises the `Σλ ≥ ρ₁` branch below. With today's default the
    // run never needs slack (the hard QP stays feasible throughout); the
    // infeasible branch is tested from 0.5 rad in mpc_closed_loop.rs.
    c.constraints.slack_linear = Some(1000.0 * 50.0 * 30.0);
    c.constraints.slack_quadratic = Some(50.0 * 30.0);
    let (e, r) = effective(c.clone());
    let cfg = e.config();
    let sampled = r.sample(cfg.run.h, e.n_samples());
    let mut control = Assembly::of_validated(cfg).control_loop().unwrap();
    let mut plant = Plant::new(
        Assembly::of_validated(cfg).plant_arm(),
        puma_mpc::robot::Friction::Full,
        puma_mpc::robot::CoulombModel::DEFAULT,
        cfg.run.plant_step,
        r.start(),
    );
    // The hard twin of the controller's QP.
    let (hard, mut hard_solver) = {
        let OuterLoop::Mpc(mpc) = control.outer() else {
            panic!("mpc expected")
        };
        let spec = ConstraintSpec {
            output: OutputConstraints::Hard,
            ..mpc.constraints().spec().clone()
        };
        let hard = MpcConstraints::new(mpc.prediction(), &spec).unwrap();
        let solver =
            build_solver(SolverKind::Clarabel, hard.qp_data(), &QpSettings::default()).unwrap();
        (hard, solver)
    };
    let rho1 = {
        let OuterLoop::Mpc(mpc) = control.outer() else {
            unreachable!()
        };
        mpc.constraints()
            .penalty()
            .expect("soft output bounds")
            .linear
    };
    let (mut with_slack, mut without) = (0, 0);
    let mut u_prev = JointVector::zeros(6);
    for k in 0..e.n_samples() {
        let q = plant.state().q;
        let out = *control
            .step(&ControlInput {
                q: &q,
                qd: None,
                reference: sampled.at(k),
            })
            .unwrap();
        let OuterLoop::Mpc(mpc) = control.outer() else {
            unreachable!()
        };
        let info = out.qp.unwrap();
        assert_eq!(info.status, QpStatus::Optimal);
        // Check every sample with slack and every fifth without (Clarabel
        // is slow); the hard QP has the same Hessian block and linear term.
        if info.slack_max > 1e-7 || k % 5 == 0 {
            let x = *mpc.state_estimate();
            let mut q_lin = vec![0.0; hard.n_var()];
            mpc.prediction()
                .vartheta_into(&x, &ReferencePreview::Zero, &mut q_lin);
            for v in &mut q_lin {
                *v = -*v;
            }
            let mut theta = vec![0.0; hard.n_var()];
            let hard_info = hard_solver.solve(&q_lin, &hard.rhs(&x, &u_prev), false, &mut theta);
            // Exact-penalty theory: the soft QP equals the hard one iff the
            // hard one is feasible and ρ₁ exceeds the multipliers that a
            // slack would relax; slack is "needed" otherwise.
            let lambda_sum: f64 = hard_solver.active_multipliers().iter().sum();
            if info.slack_max > 1e-7 {
                with_slack += 1;
                assert!(
                    hard_info.status == QpStatus::Infeasible || lambda_sum >= rho1,
                    "k = {k}: slack {} used, but the hard QP is feasible with multipliers {lambda_sum} < ρ₁ = {rho1}",
                    info.slack_max
                );
            } else {
                without += 1;
                assert_eq!(
                    hard_info.status,
                    QpStatus::Optimal,
                    "k = {k}: no slack, yet the hard QP is infeasible"
                );
            }
        }
        u_prev = out.u;
        plant.advance(&out.tau, &JointVector::zeros(6), cfg.run.h);
    }
    assert!(with_slack > 0, "the bound was reached");
    eprintln!("{with_slack} samples with slack, {without} checked without");
    assert!(without > 10);
}

#[test]
fn matched_runs_use_no_slack() {
    let mut c = Config::default();
    c.mpc.p = 50;
    c.run.duration = Some(4.0);
    let (e, r) = effective(c);
    let rec = run_closed_loop(&e, &r).unwrap();
    // Interior-point slack is zero up to rounding.
    assert!(rec.samples.iter().all(|s| s.slack < 1e-12));
}

#[test]
fn saturation_clips_the_applied_torque_and_records_it() {
    let mut c = Config::default();
    c.controller.outer = OuterKind::Pd;
    c.saturation.enabled = true;
    c.saturation.tau_max = JointVector::from([30.0, 60.0, 20.0, 5.0, 5.0, 5.0]);
    c.run.duration = Some(4.0);
    let (e, r) = effective(c.clone());
    let rec = run_closed_loop(&e, &r).unwrap();
    let clipped = rec.samples.iter().filter(|s| s.saturated != 0).count();
    assert!(clipped > 0);
    for s in &rec.samples {
        for j in 0..6 {
            assert!(s.tau[j].abs() <= c.saturation.tau_max[j]);
            if s.saturated & (1 << j) != 0 {
                assert_eq!(s.tau[j].abs(), c.saturation.tau_max[j]);
            }
        }
    }
    // Unclipped, the same loop asks for more than those limits.
    c.saturation.enabled = false;
    let (e, _) = effective(c);
    let free = summarise(&run_closed_loop(&e, &r).unwrap());
    assert!(free.max_abs_tau[0] > 30.0 || free.max_abs_tau[1] > 60.0);
}

#[test]
fn a_disturbance_step_is_rejected_by_the_pid_but_not_the_pd() {
    let mut c = Config::default();
    c.disturbance.kind = config::DisturbanceKind::Step;
    c.disturbance.torque = JointVector::from([0.0, 10.0, 0.0, 0.0, 0.0, 0.0]);
    c.disturbance.start = 9.0;
    c.run.duration = Some(14.0);
    let last_e2 = |outer| {
        let mut c = c.clone();
        c.controller.outer = outer;
        let (e, r) = effective(c);
        let rec = run_closed_loop(&e, &r).unwrap();
        rec.samples.last().unwrap().e[1]
    };
    let (pd, pid) = (last_e2(OuterKind::Pd), last_e2(OuterKind::Pid));
    // τ_d opposes the motors: the arm sags, e2 = q_d − q > 0. PD leaves
    // e = w/Kp with w = M⁻¹τ_d; PID removes it.
    assert!(pd > 1e-3, "{pd}");
    assert!(pid.abs() < 1e-4, "{pid}");
}

#[test]
fn the_default_filter_on_the_shipped_steps_stays_within_the_peak_torques() {
    // The feed-forward torque M q̈_d + N(q_d, q̇_d) of the filtered reference
    // (τ = 0.2 s) at every 1 ms, with the full model.
    let c = Config::default();
    let (e, r) = effective(c);
    let arm = puma560();
    let mut peak = [0.0f64; 6];
    for k in 0..=(e.duration() / 1e-3) as usize {
        let p = r.eval(k as f64 * 1e-3);
        let tau = arm.rne(&p.q, &p.qd, &p.qdd, &DynamicsOptions::full());
        for j in 0..6 {
            peak[j] = peak[j].max(tau[j].abs());
        }
    }
    for j in 0..6 {
        assert!(
            peak[j] < PUMA560_PEAK_TORQUE[j],
            "joint {}: {} N·m",
            j + 1,
            peak[j]
        );
    }
    // The hard constraint setting is honoured by the record bounds too.
    let mut c = Config::default();
    c.constraints.z_hardness = ConstraintHardness::Hard;
    let b = puma_mpc::assembly::record_bounds(&c);
    assert_eq!(b.z_max.as_slice(), &[0.05; 6]);
}

#[test]
fn every_mismatch_setting_changes_the_run_and_the_loop_stays_stable() {
    let mut base = Config::default();
    base.run.duration = Some(6.0);
    let (e, r) = effective(base.clone());
    let matched = run_closed_loop(&e, &r).unwrap();
    let matched_rms = summarise(&matched).rms_error;
    type Change = fn(&mut Config);
    let changes: [(&str, Change); 6] = [
        ("model friction none", |c| {
            c.model.friction = config::FrictionSetting::None
        }),
        ("model friction viscous", |c| {
            c.model.friction = config::FrictionSetting::Viscous
        }),
        ("model inertia ×1.2", |c| c.model.inertia_scale = 1.2),
        ("model believes a 1 kg payload", |c| {
            c.model.payload_mass = 1.0
        }),
        ("perfect state", |c| {
            c.controller.estimator = config::EstimatorKind::Perfect
        }),
        ("encoder quantisation", |c| {
            c.noise.encoder_resolution = JointVector::repeat(6, 1e-4)
        }),
    ];
    for (name, change) in changes {
        let mut c = base.clone();
        change(&mut c);
        let (e, r) = effective(c);
        let rec = run_closed_loop(&e, &r).unwrap();
        assert_eq!(rec.diverged_at, None, "{name}");
        assert_eq!(rec.samples.len(), matched.samples.len());
        let s = summarise(&rec);
        assert_ne!(s.rms_error, matched_rms, "{name} changed nothing");
        // Bounded: near the soft output bound of 0.05 rad at worst (with the
        // friction left uncompensated the error rides on it).
        assert!(
            s.max_abs_error.iter().all(|&m| m < 0.06),
            "{name}: {:?}",
            s.max_abs_error
        );
        assert_eq!(s.non_optimal_steps, 0, "{name}");
    }
    // Friction the controller ignores is the largest of these errors.
    let mut c = base.clone();
    c.model.friction = config::FrictionSetting::None;
    let (e, r) = effective(c);
    let no_friction = summarise(&run_closed_loop(&e, &r).unwrap()).rms_error;
    for j in 0..6 {
        assert!(no_friction[j] > matched_rms[j], "joint {}", j + 1);
    }
}

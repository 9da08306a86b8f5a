//! The unit tests of `puma_mpc::experiments::bench_qp::replay`, moved out of
//! `src/experiments/bench_qp/replay.rs` so that `cargo test` compiles the library once.

use puma_mpc::control::MpcController;
use puma_mpc::control::MpcSettings;
use puma_mpc::control::MpcTuning;
use puma_mpc::control::ReferencePreview;
use puma_mpc::experiments::bench_qp::replay::*;
use puma_mpc::experiments::bench_qp::sequence::QpSample;
use puma_mpc::experiments::bench_qp::sequence::QpSequence;
use puma_mpc::experiments::bench_qp::sequence::RecordedPreview;
use puma_mpc::qp::QpStatus;
use puma_mpc::qp::SolverKind;
use puma_mpc::robot::JointVector;

/// The QPs of a linear loop (a double integrator per joint from e = 0.3,
/// ė = 0) over the first `steps` samples of a 2 s run, each recorded as the
/// controller held it before and solved it in the step: the library's
/// recorder's job, through the controller's public state (this helper was
/// the library's `cfg(test)` `record_linear_loop`).
fn record_linear_loop(
    settings: &MpcSettings,
    steps: usize,
) -> Result<QpSequence, puma_mpc::control::MpcError> {
    let h = settings.tuning.h;
    let n = (2.0 / h).round() as usize;
    let mut mpc = MpcController::new(settings)?;
    let (mut e, mut e_dot) = (JointVector::repeat(6, 0.3), JointVector::zeros(6));
    let mut samples = Vec::with_capacity(steps.min(n));
    let (mut loop_theta, mut loop_non_optimal) = (Vec::new(), 0);
    for _ in 0..steps.min(n) {
        let u_prev = *mpc.u_prev();
        let u = mpc.step(&e, ReferencePreview::Zero)?;
        samples.push(QpSample {
            x: *mpc.state_estimate(),
            u_prev,
            preview: RecordedPreview::Zero,
        });
        loop_theta.extend_from_slice(mpc.last_solution());
        if mpc.last_record().status != QpStatus::Optimal {
            loop_non_optimal += 1;
        }
        e += e_dot * h + u * (h * h / 2.0);
        e_dot += u * h;
    }
    Ok(QpSequence {
        settings: settings.clone(),
        run_samples: n,
        first_sample: 0,
        samples,
        loop_theta,
        loop_non_optimal,
    })
}

fn settings() -> MpcSettings {
    MpcSettings {
        tuning: MpcTuning {
            p: 20,
            m: 3,
            ..MpcTuning::paper()
        },
        solver: SolverKind::Clarabel,
        ..MpcSettings::default()
    }
}

#[test]
fn a_replayed_step_is_the_controllers_step_bit_for_bit() {
    // The loop's own controller solved these QPs with the same solver
    // from the same (x̂, u(k−1)); the replay must form the same q and ω
    // and so get the same θ, to the bit.
    let seq = record_linear_loop(&settings(), 25).unwrap();
    assert_eq!(seq.samples.len(), 25);
    let mut ctl = ReplayController::new(&seq.settings, SolverKind::Clarabel).unwrap();
    let n = ctl.constraints().n_var();
    let mut some_active = false;
    for (k, s) in seq.samples.iter().enumerate() {
        let out = ctl.step(s);
        assert_eq!(out.status, QpStatus::Optimal);
        some_active |= out.n_active > 0;
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(
            bits(ctl.solution()),
            bits(&seq.loop_theta[n * k..n * (k + 1)]),
            "step {k}"
        );
        // u(k) is the next sample's u(k−1).
        if let Some(next) = seq.samples.get(k + 1) {
            assert_eq!(bits(&out.u), bits(&next.u_prev), "step {k}");
        }
    }
    assert!(some_active, "the sequence should exercise the constraints");
}

#[test]
fn a_slow_solver_is_skipped_with_its_reason_and_the_reference_never() {
    let seq = record_linear_loop(&settings(), 12).unwrap();
    // A skip factor of 0 makes every solver "too slow".
    let strict = ReplaySettings {
        warmup_steps: 3,
        skip_factor: 0.0,
        ..ReplaySettings::default()
    };
    let mut calls = 0;
    let run = replay(&seq, SolverKind::Clarabel, false, &strict, &mut |k| {
        calls += k
    })
    .unwrap();
    let why = run.skipped.as_deref().unwrap();
    assert!(why.contains("on the first 3 steps > 0·h"), "{why}");
    assert_eq!(run.steps(), 3);
    assert_eq!(calls, 3 + 12);
    let reference = replay(&seq, SolverKind::Clarabel, true, &strict, &mut |_| {}).unwrap();
    assert!(reference.skipped.is_none());
    assert_eq!(reference.steps(), 12);
    assert!(reference.status.iter().all(|s| *s == QpStatus::Optimal));
    assert!(reference.passes == 1 && reference.max_single >= reference.step_times[0]);
    assert!(reference.loop_times.is_empty());
}

#[test]
fn every_solver_gets_the_same_passes_and_one_loop_like_pass() {
    // Clarabel (slow) and active-set (fast) alike: max_passes timed
    // passes, no time cap, then one loop-like pass over every sample.
    let seq = record_linear_loop(&settings(), 6).unwrap();
    let few = ReplaySettings {
        warmup_steps: 2,
        max_passes: 2,
        disturb_bytes: 1 << 16,
        ..ReplaySettings::default()
    };
    for kind in [SolverKind::Clarabel, SolverKind::ActiveSet] {
        let run = replay(&seq, kind, false, &few, &mut |_| {}).unwrap();
        assert!(run.skipped.is_none());
        assert_eq!((run.passes, run.steps()), (2, 6), "{kind}");
        assert_eq!(run.loop_times.len(), 6, "{kind}");
        assert_eq!(run.name(), kind.as_str());
    }
    // The dense replay too.
    let dense = replay_dense(&seq, &few, &mut |_| {}).unwrap();
    assert!(dense.skipped.is_none() && dense.dense);
    assert_eq!((dense.passes, dense.steps()), (2, 6));
    assert_eq!(dense.loop_times.len(), 6);
    assert_eq!(dense.name(), DENSE_NAME);
}

#[test]
fn the_dense_replay_solves_the_exported_qp_to_the_structured_answer() {
    // The active-set solver on the dense QP (no row groups, ω a vector
    // formed before the step) is the same solver on the same problem:
    // it must reach the structured step's solution on every sample,
    // with the same active rows.
    let seq = record_linear_loop(&settings(), 25).unwrap();
    let mut structured = ReplayController::new(&seq.settings, SolverKind::ActiveSet).unwrap();
    let mut dense = ReplayController::new_dense(&seq.settings).unwrap();
    assert!(dense.is_dense() && !structured.is_dense());
    let mut some_active = false;
    for (k, s) in seq.samples.iter().enumerate() {
        structured.prepare(s);
        let a = structured.step(s);
        dense.prepare(s);
        let b = dense.step(s);
        assert_eq!((a.status, b.status), (QpStatus::Optimal, QpStatus::Optimal));
        let dev = max_deviation(dense.solution(), structured.solution());
        // 1e-8 of |θ|∞: the two differ only in the order of their
        // floating-point operations (Ω one block against per-joint
        // groups and lazily evaluated rows), which this sequence's
        // QPs amplify to 5.5e-10 relative at its step 19 (4.1e-9 at
        // |θ|∞ = 7.4); the QP acceptance tolerance is 1e-6.
        let scale = structured
            .solution()
            .iter()
            .fold(1.0f64, |a, v| a.max(v.abs()));
        assert!(dev <= 1e-8 * scale, "step {k}: {dev} (|θ|∞ {scale})");
        assert_eq!(
            dense.active_bound_rows(),
            structured.active_bound_rows(),
            "step {k}"
        );
        assert_eq!(dense.linear_term(), structured.linear_term(), "step {k}");
        some_active |= a.n_active > 0;
    }
    assert!(some_active, "the sequence should exercise the constraints");
}

//! The MPC's input-delay predictor (`controller.input_delay`) and its
//! torque-rate-aware move bound (`constraints.torque_rate_share`): the
//! predicted state is the plant's state d samples later under the moves
//! already sent, the Kalman filter stays exact on a delayed plant, the move
//! box keeps M(q)·Δu inside the rate on every corner and on every sample of
//! a closed-loop run, and both are refused where they cannot act.

use std::path::PathBuf;

use puma_mpc::assembly::{load_reference, Assembly};
use puma_mpc::config::{Config, EffectiveConfig, OuterKind};
use puma_mpc::control::discretise::tracking_error_model;
use puma_mpc::control::{
    move_bound_for_torque_step, AugState, ConstraintSpec, KalmanSettings, MpcController,
    MpcSettings, MpcTuning, OutputConstraints, ReferencePreview, StateEstimation,
};
use puma_mpc::robot::{JointMatrix, JointVector};
use puma_mpc::sim::RunRecord;

const N: usize = 6;

/// The true tracking error x_d = [e; ė] of n decoupled double integrators
/// whose input acts `delay` samples late: x_d(k+1) = A_d x_d(k) + B_d u(k−d).
struct DelayedPlant {
    a: nalgebra::DMatrix<f64>,
    b: nalgebra::DMatrix<f64>,
    x: Vec<f64>,
    x_prev: Vec<f64>,
    /// u(k−d) … u(k−1), oldest first.
    queue: std::collections::VecDeque<JointVector>,
}

impl DelayedPlant {
    fn new(h: f64, delay: usize, e0: &[f64]) -> Self {
        let d = tracking_error_model(h, N).unwrap();
        let mut x = vec![0.0; 2 * N];
        x[..N].copy_from_slice(e0);
        DelayedPlant {
            a: d.a,
            b: d.b,
            x_prev: x.clone(),
            x,
            queue: (0..delay).map(|_| JointVector::zeros(N)).collect(),
        }
    }

    fn e(&self) -> JointVector {
        JointVector::from_slice(&self.x[..N])
    }

    fn e_dot(&self) -> JointVector {
        JointVector::from_slice(&self.x[N..])
    }

    /// The augmented state [x_d(k) − x_d(k−1); e(k)] the MPC predicts.
    fn augmented(&self) -> AugState {
        let mut s = AugState::zeros(3 * N);
        for i in 0..2 * N {
            s[i] = self.x[i] - self.x_prev[i];
        }
        s[2 * N..].copy_from_slice(&self.x[..N]);
        s
    }

    /// One sample with the command u(k) sent now.
    fn step(&mut self, u: &JointVector) {
        self.queue.push_back(*u);
        let acting = self.queue.pop_front().unwrap();
        let mut next = vec![0.0; 2 * N];
        for (r, nx) in next.iter_mut().enumerate() {
            *nx = (0..2 * N).map(|c| self.a[(r, c)] * self.x[c]).sum::<f64>()
                + (0..N).map(|c| self.b[(r, c)] * acting[c]).sum::<f64>();
        }
        self.x_prev = std::mem::replace(&mut self.x, next);
    }
}

fn settings(delay: usize, estimation: StateEstimation) -> MpcSettings {
    MpcSettings {
        tuning: MpcTuning {
            h: 0.001,
            p: 100,
            m: 2,
            ywt: JointVector::repeat(N, 3000.0),
            uwt: JointVector::repeat(N, 0.3),
        },
        constraints: ConstraintSpec::reference(OutputConstraints::Soft(None)),
        estimation,
        input_delay: delay,
        ..MpcSettings::default()
    }
}

/// Runs an MPC with input delay `delay` against a plant with the same
/// delay from an initial error, and checks at every sample that the state
/// the QP planned from, x̂(k+d|k), is the plant's augmented state at k+d
/// (under the commands already sent at k), to 1e-12; and, with the Kalman
/// filter, that x̂(k|k) is the plant's state at k. Returns the largest
/// error seen.
fn check_prediction(delay: usize, estimation: StateEstimation) -> f64 {
    let e0 = [0.02, -0.01, 0.015, -0.03, 0.005, 0.01];
    let mut plant = DelayedPlant::new(0.001, delay, &e0);
    let mut mpc = MpcController::new(&settings(delay, estimation)).unwrap();
    let samples = 400;
    let mut predicted: Vec<AugState> = Vec::new();
    let mut actual: Vec<AugState> = Vec::new();
    let mut worst = 0f64;
    for k in 0..samples {
        actual.push(plant.augmented());
        let u = match estimation {
            StateEstimation::Measured => mpc
                .step_with_rate(&plant.e(), &plant.e_dot(), ReferencePreview::Zero)
                .unwrap(),
            StateEstimation::Kalman(_) => mpc.step(&plant.e(), ReferencePreview::Zero).unwrap(),
        };
        assert_eq!(mpc.pending_moves().count(), delay);
        if let StateEstimation::Kalman(_) = estimation {
            let x = mpc.filtered_estimate();
            for (a, b) in x.iter().zip(actual[k].iter()) {
                worst = worst.max((a - b).abs());
            }
        }
        predicted.push(*mpc.state_estimate());
        plant.step(&u);
    }
    for k in 0..samples - delay {
        for (i, (a, b)) in predicted[k]
            .iter()
            .zip(actual[k + delay].iter())
            .enumerate()
        {
            let err = (a - b).abs();
            assert!(
                err <= 1e-12,
                "delay {delay}, sample {k}, state {i}: predicted {a}, plant {b}"
            );
            worst = worst.max(err);
        }
    }
    // The run moved: the prediction was checked on a state that changed.
    let moved = (0..samples - delay).any(|k| {
        predicted[k]
            .iter()
            .zip(actual[k].iter())
            .any(|(a, b)| (a - b).abs() > 1e-6)
    });
    assert!(
        delay == 0 || moved,
        "the delay changed nothing to predict (delay {delay})"
    );
    worst
}

#[test]
fn the_delayed_prediction_is_the_plants_state_d_samples_later() {
    for delay in [0, 1, 2, 3, 7] {
        let worst = check_prediction(delay, StateEstimation::Measured);
        assert!(worst <= 1e-12, "delay {delay}: {worst}");
    }
}

#[test]
fn the_kalman_filter_driven_by_the_acting_move_stays_exact_on_a_delayed_plant() {
    // Noise-free plant, filter started at the true state: any move other
    // than the one acting now (Δu(k−d)) would show as an innovation.
    for delay in [1, 3] {
        let worst = check_prediction(delay, StateEstimation::Kalman(KalmanSettings::default()));
        assert!(worst <= 1e-12, "delay {delay}: {worst}");
    }
}

#[test]
fn without_delay_the_plan_starts_from_the_filtered_state_and_reset_empties_the_buffer() {
    let mut mpc = MpcController::new(&settings(0, StateEstimation::Measured)).unwrap();
    let e = JointVector::repeat(N, 0.01);
    let r = JointVector::zeros(N);
    mpc.step_with_rate(&e, &r, ReferencePreview::Zero).unwrap();
    assert_eq!(mpc.state_estimate(), mpc.filtered_estimate());

    let mut mpc = MpcController::new(&settings(3, StateEstimation::Measured)).unwrap();
    for _ in 0..5 {
        mpc.step_with_rate(&e, &r, ReferencePreview::Zero).unwrap();
    }
    assert!(mpc.pending_moves().any(|du| du.iter().any(|v| *v != 0.0)));
    mpc.reset();
    assert!(mpc.pending_moves().all(|du| du.iter().all(|v| *v == 0.0)));
    assert_eq!(mpc.pending_moves().count(), 3);
}

#[test]
fn an_input_delay_over_the_limit_is_refused() {
    let err = MpcController::new(&settings(101, StateEstimation::Measured))
        .err()
        .expect("refused");
    assert!(err.to_string().contains("input_delay = 101"), "{err}");
}

#[test]
fn a_move_bound_tightens_the_qp_and_the_fallback_and_never_loosens_du_max() {
    let mut mpc = MpcController::new(&settings(0, StateEstimation::Measured)).unwrap();
    let du_max = mpc.settings().constraints.du_max;
    mpc.set_move_bound(&JointVector::repeat(N, 1e9));
    assert_eq!(*mpc.move_bound(), du_max);
    mpc.set_move_bound(&JointVector::from([0.01, 0.02, 0.0, f64::NAN, 0.5, 100.0]));
    let b = *mpc.move_bound();
    assert_eq!(
        b.as_slice(),
        &[0.01, 0.02, du_max[2], du_max[3], 0.5, du_max[5]]
    );
    // A large error asks for large moves: the first move stays in the box.
    let e = JointVector::repeat(N, 0.04);
    mpc.step_with_rate(&e, &JointVector::zeros(N), ReferencePreview::Zero)
        .unwrap();
    let du = mpc.last_record().du;
    for j in 0..N {
        assert!(
            du[j].abs() <= b[j] * (1.0 + 1e-9),
            "joint {j}: {} > {}",
            du[j],
            b[j]
        );
    }
    assert!(
        (du[0].abs() - 0.01).abs() < 1e-9,
        "the bound binds: {}",
        du[0]
    );
}

fn spd(n: usize, seed: u64) -> JointMatrix {
    // A = L Lᵀ + diag, L with entries from a small LCG.
    let mut s = seed;
    let mut next = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    let l: Vec<f64> = (0..n * n).map(|_| next()).collect();
    let mut m = JointMatrix::zeros(n);
    for i in 0..n {
        for j in 0..n {
            let v: f64 = (0..n).map(|k| l[i * n + k] * l[j * n + k]).sum();
            m[(i, j)] = v + if i == j { 0.05 + 0.2 * (i as f64) } else { 0.0 };
        }
    }
    m
}

#[test]
fn every_corner_of_the_move_box_keeps_the_torque_change_within_the_rate() {
    for seed in 0..50u64 {
        for n in [2usize, 6, 7] {
            let m = spd(n, seed * 31 + n as u64);
            let r = JointVector::from_fn(n, |j| 0.5 + 0.1 * j as f64);
            let d = move_bound_for_torque_step(&m, &r);
            let mut tight = 0f64;
            for corner in 0..(1u32 << n) {
                let du =
                    JointVector::from_fn(n, |j| if corner & (1 << j) != 0 { d[j] } else { -d[j] });
                let t = m.mul_vec(&du);
                for i in 0..n {
                    assert!(
                        t[i].abs() <= r[i] * (1.0 + 1e-12),
                        "seed {seed}, n {n}, joint {i}: {} > {}",
                        t[i],
                        r[i]
                    );
                    tight = tight.max(t[i].abs() / r[i]);
                }
            }
            // Not needlessly small: some corner reaches the rate on some joint.
            assert!(
                tight > 1.0 - 1e-9,
                "seed {seed}, n {n}: at most {tight} of the rate"
            );
        }
    }
    // Diagonal M: each joint gets its whole rate.
    let mut m = JointMatrix::identity(3);
    m[(1, 1)] = 4.0;
    let d = move_bound_for_torque_step(&m, &JointVector::from_slice(&[1.0, 2.0, 3.0]));
    assert_eq!(d.as_slice(), &[1.0, 0.5, 3.0]);
    // A joint with no usable rate has no bound and takes no part.
    let d = move_bound_for_torque_step(&m, &JointVector::from_slice(&[1.0, 0.0, f64::NAN]));
    assert_eq!(d[0], 1.0);
    assert!(d[1].is_infinite() && d[2].is_infinite());
}

fn repo(file: &str) -> String {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .join(file)
        .display()
        .to_string()
}

/// The PUMA 560 on data/steps.csv at h = 1 ms under a fast MPC, with the
/// plant's commands `plant_delay` late and the controller told `delay`.
fn puma_config(share: Option<f64>, delay: usize, plant_delay: f64) -> Config {
    let mut c = Config::default();
    c.reference.file = repo("data/steps.csv");
    c.run.h = 0.001;
    c.run.duration = Some(4.0);
    c.mpc.p = 100;
    c.mpc.m = 2;
    c.mpc.uwt = JointVector::repeat(6, 0.3);
    c.mpc.ywt = JointVector::repeat(6, 3000.0);
    c.constraints.torque_rate_share = share;
    c.controller.input_delay = delay;
    c.plant.input_delay = plant_delay;
    c
}

fn run(c: Config) -> (Assembly, RunRecord) {
    let r = load_reference(&c).unwrap();
    let e = EffectiveConfig::new(c, r.end_time(), "test").unwrap();
    let a = Assembly::of(&e);
    let rec = a.run(&e, &r).unwrap();
    assert!(rec.diverged_at.is_none());
    (a, rec)
}

/// The largest |M(q(k))·(u(k) − u(k−1))|_i over the run, as a share of
/// `step`.
fn worst_torque_change(a: &Assembly, rec: &RunRecord, step: f64) -> f64 {
    let arm = a.model_arm();
    let mut worst = 0f64;
    let mut u_prev = rec.u_initial;
    for s in &rec.samples {
        let m = arm.inertia(&s.q, true);
        let t = m.mul_vec(&(s.u - u_prev));
        worst = worst.max(t.iter().fold(0f64, |w, v| w.max(v.abs())) / step);
        u_prev = s.u;
    }
    worst
}

#[test]
fn the_rate_aware_bound_holds_on_every_sample_of_a_closed_loop_run() {
    // The run without the bound: the largest torque change its moves
    // caused, in N·m per sample.
    let (a, free) = run(puma_config(None, 3, 0.003));
    let free_peak = worst_torque_change(&a, &free, 1.0);
    // A share of the 1000 N·m/s default × 1 ms (1 N·m per sample) that
    // allows 30 % of that peak, so that the bound must act.
    let share = 0.3 * free_peak;
    assert!(
        share > 0.0 && share <= 1.0,
        "peak {free_peak} N·m per sample"
    );
    let (a, bounded) = run(puma_config(Some(share), 3, 0.003));
    let worst = worst_torque_change(&a, &bounded, share);
    assert!(worst <= 1.0 + 1e-9, "M·Δu reached {worst} of the bound");
    assert!(worst > 0.3, "the bound never came near: {worst}");
}

fn worst_rms(rec: &RunRecord) -> f64 {
    let n = rec.samples.len() as f64;
    (0..6)
        .map(|j| (rec.samples.iter().map(|s| s.e[j] * s.e[j]).sum::<f64>() / n).sqrt())
        .fold(0f64, f64::max)
}

#[test]
fn compensating_the_plants_delay_tracks_better_than_ignoring_it() {
    let (_, ignored) = run(puma_config(None, 0, 0.003));
    let (_, compensated) = run(puma_config(None, 3, 0.003));
    let (_, none) = run(puma_config(None, 0, 0.0));
    let (i, c, z) = (
        worst_rms(&ignored),
        worst_rms(&compensated),
        worst_rms(&none),
    );
    assert!(c < 0.5 * i, "compensated {c} rad RMS, ignored {i}");
    // Compensated, the delayed plant tracks about as the undelayed one.
    assert!(c < 2.0 * z + 1e-5, "compensated {c}, no delay at all {z}");
}

#[test]
fn the_new_keys_are_refused_where_they_cannot_act() {
    let check = |c: Config, field: &str| {
        let r = load_reference(&c).unwrap();
        let Err(err) = EffectiveConfig::new(c, r.end_time(), "test") else {
            panic!("{field}: accepted");
        };
        assert!(err.to_string().contains(field), "{err}");
    };
    let mut c = puma_config(Some(0.5), 0, 0.0);
    c.controller.outer = OuterKind::Pid;
    check(c, "constraints.torque_rate_share");
    let mut c = puma_config(None, 2, 0.0);
    c.controller.outer = OuterKind::Pid;
    check(c, "controller.input_delay");
    check(
        puma_config(Some(1.5), 0, 0.0),
        "constraints.torque_rate_share",
    );
    let mut c = puma_config(Some(0.5), 0, 0.0);
    c.constraints.du_max = JointVector::repeat(6, f64::INFINITY);
    check(c, "constraints.du_max[1]");
    let mut c = puma_config(Some(0.5), 0, 0.0);
    c.safety.torque_rate_limit = Some(0.0);
    check(c, "constraints.torque_rate_share");
    check(puma_config(None, 101, 0.0), "controller.input_delay");
}

#[test]
fn a_run_without_the_new_keys_records_the_configuration_it_did_before() {
    // A run's config.toml names neither key when they are off, so the
    // recorded configuration of every existing run is unchanged...
    let text = puma_mpc::config::to_toml(&Config::default());
    let controller = text
        .split("\n[")
        .find(|t| t.starts_with("controller]"))
        .expect("a [controller] table");
    assert!(!controller.contains("input_delay"), "{controller}");
    assert!(!text.contains("torque_rate_share"), "{text}");
    // ...and when on, they are recorded and read back.
    let c = puma_config(Some(0.5), 2, 0.0);
    let back = puma_mpc::config::parse(&puma_mpc::config::to_toml(&c), "back").unwrap();
    assert_eq!(back.controller.input_delay, 2);
    assert_eq!(back.constraints.torque_rate_share, Some(0.5));
}

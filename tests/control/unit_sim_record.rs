//! The unit tests of `puma_mpc::sim::record`, moved out of
//! `src/sim/record.rs` so that `cargo test` compiles the library once.

use puma_mpc::qp::QpStatus;
use puma_mpc::robot::JointVector;
use puma_mpc::sim::record::*;

fn record(errors: &[f64], us: &[f64]) -> RunRecord {
    RunRecord {
        h: 0.01,
        bounds: RecordBounds {
            u_min: JointVector::from([-1.0; 6]),
            u_max: JointVector::from([1.0; 6]),
            du_max: JointVector::from([0.5; 6]),
            z_min: JointVector::from([f64::NEG_INFINITY; 6]),
            z_max: JointVector::from([f64::INFINITY; 6]),
            judged: JudgedLimits {
                u: true,
                du: true,
                z: false,
            },
        },
        u_initial: JointVector::from([0.0; 6]),
        diverged_at: None,
        divergence: None,
        samples: errors
            .iter()
            .zip(us)
            .enumerate()
            .map(|(k, (&e, &u))| SampleRecord {
                t: k as f64 * 0.01,
                e: JointVector::from([e; 6]),
                u: JointVector::from([u; 6]),
                tau: JointVector::from([-2.0 * u; 6]),
                qp_status: Some(if k == 1 {
                    QpStatus::IterationLimit
                } else {
                    QpStatus::Optimal
                }),
                qp_us: k as f64,
                step_us: if k == 2 { 20_000.0 } else { 10.0 },
                ..Default::default()
            })
            .collect(),
    }
}

#[test]
fn metrics_match_hand_computed_values() {
    let r = record(&[0.3, -0.4, 0.0, 0.0], &[0.2, 0.9, 1.25, 0.0]);
    let s = summarise(&r);
    // RMS = sqrt((0.09 + 0.16) / 4) = 0.25.
    assert!((s.rms_error[0] - 0.25).abs() < 1e-15);
    assert_eq!(s.max_abs_error[3], 0.4);
    assert!((s.iae[5] - 0.7 * 0.01).abs() < 1e-15);
    assert_eq!(s.max_abs_u[0], 1.25);
    assert_eq!(s.max_abs_tau[0], 2.5);
    // u = 1.25 exceeds 1 by 0.25; Δu: 0.7 − 0.5 = 0.2 and |0 − 1.25| − 0.5 = 0.75.
    assert!((s.constraint_violation_max.u - 0.25).abs() < 1e-15);
    assert!((s.constraint_violation_max.du - 0.75).abs() < 1e-15);
    assert_eq!(s.constraint_violation_max.z, 0.0);
    // Samples 1 (Δu 0.7), 2 (u 1.25) and 3 (Δu 1.25) exceed a bound.
    assert_eq!(s.constraint_violation_samples, 3);
    assert_eq!(s.judged_limits.names(), ["u", "du"]);
    assert_eq!(s.non_optimal_steps, 1);
    assert_eq!(s.deadline_misses, 1);
    assert_eq!(s.qp_time_us.max, 3.0);
    assert_eq!(s.qp_time_us.median, 1.5);
}

#[test]
fn no_violation_is_exactly_zero() {
    let r = record(&[0.0, 0.0], &[0.1, 0.2]);
    let s = summarise(&r);
    assert_eq!(s.constraint_violation_max, ViolationMax::default());
}

/// An excess of the solver's rounding is measured but is no violation;
/// one just past the tolerance is, on the bound's scale (a bound of 50
/// allows 50 times more than a bound of 1).
#[test]
fn a_violation_is_an_excess_beyond_the_tolerance_of_the_bound() {
    let count = |u: f64, u_max: f64| {
        let mut r = record(&[0.0], &[u]);
        r.bounds.u_max = JointVector::from([u_max; 6]);
        r.bounds.du_max = JointVector::from([f64::INFINITY; 6]);
        let s = summarise(&r);
        (s.constraint_violation_max.u, s.constraint_violation_samples)
    };
    let (v, n) = count(1.0 + 2.2e-16, 1.0);
    assert!(v > 0.0 && n == 0, "{v} {n}");
    assert_eq!(count(1.0 + 0.9e-6, 1.0).1, 0);
    assert_eq!(count(1.0 + 1.1e-6, 1.0).1, 1);
    assert_eq!(count(50.0 + 40e-6, 50.0).1, 0);
    assert_eq!(count(50.0 + 60e-6, 50.0).1, 1);
    // Unjudged (infinite) bounds are never exceeded.
    assert_eq!(count(1e300, f64::INFINITY), (0.0, 0));
}

#[test]
fn percentiles_use_nearest_rank() {
    let v: Vec<f64> = (1..=200).map(f64::from).collect();
    let t = TimeStats::of(&v);
    assert_eq!(t.median, 100.5);
    assert_eq!(t.p99, 198.0);
    assert_eq!(t.max, 200.0);
    assert_eq!(TimeStats::of(&[]), TimeStats::default());
}

#[test]
fn qp_times_are_exact_while_small_and_within_the_bin_width_beyond() {
    // Exact: the same statistics as TimeStats::of.
    let small: Vec<f64> = (0..1001)
        .map(|k| 3.0 + (k * 37 % 1001) as f64 * 0.01)
        .collect();
    let mut t = QpTimes::default();
    small.iter().for_each(|&v| t.push(v));
    assert!(!t.is_binned());
    assert_eq!(t.stats(), TimeStats::of(&small));
    // Past EXACT_QP_TIMES: a deterministic spread of 1.5 M times from
    // 1 µs to ~1 ms; median and p99 within 0.12 % (half a bin is
    // 0.115 %), max exact.
    let n = EXACT_QP_TIMES + EXACT_QP_TIMES / 2;
    let v: Vec<f64> = (0..n)
        .map(|k| 10f64.powf(3.0 * ((k as u64 * 7919) % n as u64) as f64 / n as f64))
        .collect();
    let mut t = QpTimes::default();
    v.iter().for_each(|&x| t.push(x));
    assert!(t.is_binned());
    let (got, want) = (t.stats(), TimeStats::of(&v));
    assert_eq!(got.max, want.max);
    for (g, w) in [(got.median, want.median), (got.p99, want.p99)] {
        assert!(((g - w) / w).abs() < 1.2e-3, "{g} vs {w}");
    }
}

#[test]
fn the_accumulator_is_summarise_and_counts_saturation() {
    let mut r = record(&[0.3, -0.4, 0.0, 0.0], &[0.2, 0.9, 1.25, 0.0]);
    r.samples[2].saturated = 0b100;
    let mut a = SummaryAccumulator::new(r.h, r.bounds, r.u_initial);
    for s in &r.samples {
        a.push(s).unwrap();
    }
    assert_eq!(a.summary(), summarise(&r));
    assert_eq!(a.samples(), 4);
    assert_eq!(a.saturated_samples(), 1);
    let empty = SummaryAccumulator::new(0.01, RecordBounds::none(6), JointVector::from([0.0; 6]));
    // No sample: every metric 0, still one per joint.
    let z = JointVector::zeros(6);
    let want = Summary {
        rms_error: z,
        max_abs_error: z,
        iae: z,
        max_abs_u: z,
        max_abs_tau: z,
        ..Summary::default()
    };
    assert_eq!(empty.summary(), want);
}

#[test]
fn the_decimated_copy_is_whole_when_small_and_bounded_beyond() {
    let sample = |k: usize| SampleRecord {
        t: k as f64 * 0.001,
        ..Default::default()
    };
    let mut d = DecimatedRecord::new(0.001, RecordBounds::none(6), 8);
    (0..8).for_each(|k| d.add(&sample(k)));
    let whole = d.finish(&RunEnd::completed(0));
    assert_eq!(whole.samples, (0..8).map(sample).collect::<Vec<_>>());
    // 1001 samples into 8: stride 128 (0, 128, …, 896), then the last.
    let mut d = DecimatedRecord::new(0.001, RecordBounds::none(6), 8);
    (0..1001).for_each(|k| d.add(&sample(k)));
    let r = d.finish(&RunEnd {
        samples: 0,
        diverged_at: Some(1.0),
        cause: Some(DivergenceCause::NonFiniteState),
        plant: Default::default(),
    });
    let ks: Vec<usize> = r
        .samples
        .iter()
        .map(|s| (s.t / 0.001).round() as usize)
        .collect();
    assert_eq!(ks, [0, 128, 256, 384, 512, 640, 768, 896, 1000]);
    assert_eq!(r.diverged_at, Some(1.0));
}

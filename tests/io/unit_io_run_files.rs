//! The unit tests of `puma_mpc::io::run_files`, moved out of
//! `src/io/run_files.rs` so that `cargo test` compiles the library once.

use puma_mpc::config::Config;
use puma_mpc::config::EffectiveConfig;
use puma_mpc::io::run_files::*;
use puma_mpc::qp::QpStatus;
use puma_mpc::robot::JointVector;
use puma_mpc::sim::record::summarise;
use puma_mpc::sim::record::RecordBounds;
use puma_mpc::sim::record::RunRecord;
use puma_mpc::sim::record::SampleRecord;

fn record() -> RunRecord {
    RunRecord {
        h: 0.01,
        bounds: RecordBounds::none(6),
        u_initial: JointVector::from([0.0; 6]),
        diverged_at: None,
        divergence: None,
        samples: (0..3)
            .map(|k| SampleRecord {
                t: k as f64 * 0.01,
                q_ref: JointVector::from([0.1 + 0.2; 6]),
                q: JointVector::from([1.0 / 3.0; 6]),
                e: JointVector::from([-1e-300; 6]),
                u: JointVector::from([k as f64; 6]),
                tau: JointVector::from([-0.0; 6]),
                qp_us: 12.5,
                qp_iters: 3,
                qp_active: 1,
                qp_status: if k == 2 {
                    None
                } else {
                    Some(QpStatus::Optimal)
                },
                ..Default::default()
            })
            .collect(),
    }
}

#[test]
fn trajectory_csv_has_the_contract_columns_and_round_trips() {
    let cols = trajectory_columns(6);
    assert_eq!(cols.len(), 1 + 5 * 6 + 4);
    assert_eq!(cols[1], "qref1");
    assert_eq!(cols[30], "tau6");
    assert_eq!(&cols[31..], ["qp_us", "qp_iters", "qp_active", "qp_status"]);
    let mut buf = Vec::new();
    let rec = record();
    write_trajectory_csv(&mut buf, &rec).unwrap();
    let text = String::from_utf8(buf).unwrap();
    let mut rows = csv::Reader::from_reader(text.as_bytes());
    assert_eq!(rows.headers().unwrap().iter().collect::<Vec<_>>(), cols);
    let rows: Vec<csv::StringRecord> = rows.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), 3);
    let q_ref: f64 = rows[0][1].parse().unwrap();
    assert_eq!(q_ref.to_bits(), (0.1f64 + 0.2).to_bits());
    let q: f64 = rows[1][7].parse().unwrap();
    assert_eq!(q.to_bits(), (1.0f64 / 3.0).to_bits());
    let e: f64 = rows[1][13].parse().unwrap();
    assert_eq!(e, -1e-300);
    assert_eq!(&rows[0][34], "optimal");
    assert_eq!(&rows[2][34], "none");
}

#[test]
fn summary_json_has_exactly_the_contract_keys() {
    let rec = record();
    let cfg = EffectiveConfig::new(Config::default(), 1.0, "t").unwrap();
    let v = summary_json(&summarise(&rec), &cfg);
    let mut keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
    keys.sort();
    assert_eq!(
        keys,
        [
            "config",
            "constraint_violation_max",
            "constraint_violation_samples",
            "deadline_misses",
            "iae",
            "judged_limits",
            "lugre_split_capped",
            "max_abs_error",
            "max_abs_tau",
            "max_abs_u",
            "non_optimal_steps",
            "qp_time_us",
            "rms_error",
            "stick_slip_fallbacks",
        ]
    );
    let qp: Vec<&str> = v["qp_time_us"]
        .as_object()
        .unwrap()
        .keys()
        .map(String::as_str)
        .collect();
    assert_eq!(qp, ["max", "median", "p99"]);
    assert_eq!(v["rms_error"].as_array().unwrap().len(), 6);
    assert_eq!(v["config"]["mpc"]["p"], 150);
}

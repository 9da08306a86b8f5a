//! The files of a run directory: `trajectory.csv`, `summary.json` and
//! `config.toml`.
//!
//! Numbers are written in Rust's shortest round-trip form, so reading them
//! back gives the recorded `f64` bit for bit.

use std::io::Write;
use std::path::Path;

use crate::config::EffectiveConfig;
use crate::sim::record::{RunRecord, Summary};

/// The column names of `trajectory.csv`, in order.
pub fn trajectory_columns() -> Vec<String> {
    let mut c = vec!["t".to_string()];
    for name in ["qref", "q", "e", "u", "tau"] {
        c.extend((1..=6).map(|j| format!("{name}{j}")));
    }
    c.extend(["qp_us", "qp_iters", "qp_active", "qp_status"].map(String::from));
    c
}

/// Writes the per-sample record as CSV (columns [`trajectory_columns`];
/// `qp_status` is `none` for outer loops without a QP).
pub fn write_trajectory_csv<W: Write>(out: W, record: &RunRecord) -> std::io::Result<()> {
    let mut w = std::io::BufWriter::new(out);
    writeln!(w, "{}", trajectory_columns().join(","))?;
    for s in &record.samples {
        write!(w, "{}", s.t)?;
        for block in [&s.q_ref, &s.q, &s.e, &s.u, &s.tau] {
            for v in block {
                write!(w, ",{v}")?;
            }
        }
        writeln!(
            w,
            ",{},{},{},{}",
            s.qp_us,
            s.qp_iters,
            s.qp_active,
            s.qp_status.map_or("none", |st| st.as_str())
        )?;
    }
    w.flush()
}

/// `summary.json`: the metrics and, under `config`, the effective
/// configuration (non-finite numbers, such as absent bounds written as inf,
/// become `null`, as JSON has no infinity).
pub fn summary_json(summary: &Summary, config: &EffectiveConfig) -> serde_json::Value {
    let mut v = serde_json::to_value(summary).unwrap_or(serde_json::Value::Null);
    if let serde_json::Value::Object(map) = &mut v {
        map.insert(
            "config".to_string(),
            serde_json::to_value(config.config()).unwrap_or(serde_json::Value::Null),
        );
    }
    v
}

/// Writes `trajectory.csv`, `summary.json` and `config.toml` into `dir`.
pub fn write_run_files(
    dir: &Path,
    record: &RunRecord,
    summary: &Summary,
    config: &EffectiveConfig,
) -> std::io::Result<()> {
    write_trajectory_csv(std::fs::File::create(dir.join("trajectory.csv"))?, record)?;
    let json = serde_json::to_string_pretty(&summary_json(summary, config))
        .map_err(std::io::Error::other)?;
    std::fs::write(dir.join("summary.json"), json + "\n")?;
    std::fs::write(dir.join("config.toml"), config.to_toml())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::qp::QpStatus;
    use crate::sim::record::{summarise, RecordBounds, SampleRecord};

    fn record() -> RunRecord {
        RunRecord {
            h: 0.01,
            bounds: RecordBounds::none(),
            u_initial: [0.0; 6],
            diverged_at: None,
            samples: (0..3)
                .map(|k| SampleRecord {
                    t: k as f64 * 0.01,
                    q_ref: [0.1 + 0.2; 6],
                    q: [1.0 / 3.0; 6],
                    e: [-1e-300; 6],
                    u: [k as f64; 6],
                    tau: [-0.0; 6],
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
        let cols = trajectory_columns();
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
                "deadline_misses",
                "iae",
                "max_abs_error",
                "max_abs_tau",
                "max_abs_u",
                "non_optimal_steps",
                "qp_time_us",
                "rms_error",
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
}

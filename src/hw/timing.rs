//! What `run-hw` writes about time: `timing.csv` (one row per answered
//! State) and the deadline statistics that go into `summary.json`.

use std::io;
use std::path::Path;

use serde::Serialize;

use super::link::LinkCounters;
use super::realtime::{LoopOutcome, TimingRow};

/// Median, 99th percentile (nearest rank) and maximum, µs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Percentiles {
    /// Median.
    pub median: f64,
    /// 99th percentile, nearest rank.
    pub p99: f64,
    /// Largest.
    pub max: f64,
}

impl Percentiles {
    /// Of `values` (all 0 when empty).
    pub fn of(values: &[f64]) -> Self {
        if values.is_empty() {
            return Percentiles::default();
        }
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let median = if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        };
        let rank = ((0.99 * n as f64).ceil() as usize).clamp(1, n);
        Percentiles {
            median,
            p99: v[rank - 1],
            max: v[n - 1],
        }
    }
}

/// The deadline statistics of a run, as the controller saw them.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DeadlineStats {
    /// The period h, s.
    pub period: f64,
    /// Periods answered.
    pub periods: u64,
    /// Controller step (State received → Command sent), µs.
    pub compute_us: Percentiles,
    /// Smallest estimated slack to the robot's deadline, µs.
    pub min_slack_us: f64,
    /// Answers that left after the (estimated) deadline.
    pub late_answers: u64,
    /// Steps over the deadline budget.
    pub budget_overruns: u64,
    /// Seqs never received (lost States), each a period the robot had no answer.
    pub states_missing: u64,
    /// Datagrams received and ignored, by kind.
    pub ignored: LinkCounters,
}

impl DeadlineStats {
    /// The statistics of a finished loop.
    pub fn of(outcome: &LoopOutcome, h: f64) -> Self {
        let compute: Vec<f64> = outcome.timing.iter().map(|r| r.compute_us).collect();
        DeadlineStats {
            period: h,
            periods: outcome.timing.len() as u64,
            compute_us: Percentiles::of(&compute),
            min_slack_us: outcome
                .timing
                .iter()
                .map(|r| r.slack_us)
                .fold(f64::INFINITY, f64::min)
                .min(f64::MAX),
            late_answers: outcome.late_answers(),
            budget_overruns: outcome.budget_overruns,
            states_missing: outcome.link.missing,
            ignored: outcome.link.clone(),
        }
    }
}

/// Writes `timing.csv`: `seq,t_robot,recv_s,compute_us,send_s,slack_us`.
pub fn write_timing_csv(path: &Path, rows: &[TimingRow]) -> io::Result<()> {
    let mut w = csv::Writer::from_path(path)?;
    w.write_record([
        "seq",
        "t_robot",
        "recv_s",
        "compute_us",
        "send_s",
        "slack_us",
    ])?;
    for r in rows {
        w.write_record([
            r.seq.to_string(),
            format!("{}", r.t_robot),
            format!("{:.9}", r.recv_s),
            format!("{:.3}", r.compute_us),
            format!("{:.9}", r.send_s),
            format!("{:.3}", r.slack_us),
        ])?;
    }
    w.flush()
}

//! What `run-hw` writes about time: `timing.csv` (one row per answered
//! State) and the deadline statistics that go into `summary.json`, with the
//! robot's own verdict (its STATUS bits) beside the controller's estimate.

use std::io;
use std::path::Path;

use serde::Serialize;

use super::link::LinkCounters;
use super::period::TimingRow;
use super::protocol::{
    State, STATUS_ENABLED, STATUS_LIMIT_TRIPPED, STATUS_STOPPED, STATUS_WATCHDOG_TRIPPED,
};
use super::realtime::LoopOutcome;
use crate::sim::record::TimeStats;

/// What the robot's STATUS bits said during the enabled loop (docs/protocol.md:
/// `ENABLED` while it applies the controller's torques, a watchdog trip after
/// its limit of consecutive misses). They prove an answer on time or missed
/// only while the robot is not yet applying torques; once it is, a miss
/// holds the last torque and shows only in the robot's own counters.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct RobotVerdict {
    /// States after the first enabled answer, without trip bits, that
    /// reported `ENABLED`.
    pub enabled_states: u64,
    /// Such States that did not (the robot was not applying the torques).
    pub not_enabled_states: u64,
    /// Answers the bits show the robot missed.
    pub missed: u64,
    /// Answers the bits show arrived on time.
    pub on_time: u64,
    /// Whether a State reported `WATCHDOG_TRIPPED`.
    pub watchdog_tripped: bool,
    /// Whether a State reported `LIMIT_TRIPPED`.
    pub limit_tripped: bool,
    /// Whether a State reported `STOPPED`.
    pub stopped: bool,
}

impl RobotVerdict {
    /// The verdict of a finished loop.
    pub fn of(outcome: &LoopOutcome) -> Self {
        let mut v = RobotVerdict {
            missed: outcome.late.robot_missed,
            on_time: outcome.late.robot_on_time,
            ..RobotVerdict::default()
        };
        let last_row = outcome.timing.last().map_or(0, |r| r.seq);
        let after_first = outcome.timing.iter().skip(1).map(|r| r.status);
        let later: Option<&State> = Some(&outcome.last_received).filter(|s| s.seq > last_row);
        let ended = later
            .into_iter()
            .chain(&outcome.last_state)
            .map(|s| s.status);
        let trip = STATUS_WATCHDOG_TRIPPED | STATUS_LIMIT_TRIPPED | STATUS_STOPPED;
        for status in after_first.clone().chain(later.map(|s| s.status)) {
            if status & trip == 0 {
                if status & STATUS_ENABLED != 0 {
                    v.enabled_states += 1;
                } else {
                    v.not_enabled_states += 1;
                }
            }
        }
        for status in after_first.chain(ended) {
            v.watchdog_tripped |= status & STATUS_WATCHDOG_TRIPPED != 0;
            v.limit_tripped |= status & STATUS_LIMIT_TRIPPED != 0;
            v.stopped |= status & STATUS_STOPPED != 0;
        }
        v
    }

    /// One phrase for the run's report line.
    pub fn describe(&self) -> String {
        let mut s = format!(
            "ENABLED in {} of {} States",
            self.enabled_states,
            self.enabled_states + self.not_enabled_states
        );
        if self.missed + self.on_time > 0 {
            s += &format!(
                ", proving {} answers on time and {} missed",
                self.on_time, self.missed
            );
        }
        s += if self.watchdog_tripped {
            ", watchdog tripped"
        } else {
            ", watchdog not tripped"
        };
        if self.limit_tripped {
            s += ", joint-limit trip";
        }
        s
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
    pub compute_us: TimeStats,
    /// Of `compute_us`, the controller's step (`PeriodController::step`), µs.
    pub control_us: TimeStats,
    /// Of `compute_us`, sending the Command (the send call), µs.
    pub send_us: TimeStats,
    /// The controller's own step time as it measured it (`run-hw`: the
    /// `ControlLoop` step, the QP included), µs; 0 when the loop's
    /// controller reports none. `control_us` less this is the recording
    /// around it.
    pub controller_step_us: TimeStats,
    /// Smallest estimated slack to the robot's deadline, µs.
    pub min_slack_us: f64,
    /// Answers judged late (see `hw::deadline`: the robot's STATUS bits
    /// where they tell, otherwise the controller's estimate).
    pub late_answers: u64,
    /// Of those, answers that left more than 0.9·h after their State
    /// arrived (late whatever the clocks did).
    pub late_answers_certain: u64,
    /// Answers the estimate would have called late that the robot's STATUS
    /// bits show were on time (not counted).
    pub late_estimates_contradicted: u64,
    /// Whether the run was long enough for the clock-offset estimate.
    pub clock_estimate_supported: bool,
    /// How far the estimated offset between the robot's clock and the
    /// controller's moved over the run (drift and re-bases), µs.
    pub clock_offset_span_us: f64,
    /// The robot's own verdict, from the STATUS bits it sent.
    pub robot_verdict: RobotVerdict,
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
        let stats = |f: fn(&TimingRow) -> f64| {
            TimeStats::of(&outcome.timing.iter().map(f).collect::<Vec<f64>>())
        };
        DeadlineStats {
            period: h,
            periods: outcome.timing.len() as u64,
            compute_us: stats(|r| r.compute_us),
            control_us: stats(|r| r.control_us),
            send_us: stats(|r| r.send_us),
            controller_step_us: TimeStats::default(),
            min_slack_us: outcome
                .timing
                .iter()
                .map(|r| r.slack_us)
                .fold(f64::INFINITY, f64::min)
                .min(f64::MAX),
            late_answers: outcome.late_answers(),
            late_answers_certain: outcome.late.certain,
            late_estimates_contradicted: outcome.late.contradicted,
            clock_estimate_supported: outcome.late.estimate_supported,
            clock_offset_span_us: outcome.late.clock_offset_span_us,
            robot_verdict: RobotVerdict::of(outcome),
            budget_overruns: outcome.budget_overruns,
            states_missing: outcome.link.missing,
            ignored: outcome.link.clone(),
        }
    }
}

/// Writes `timing.csv`: `seq,t_robot,recv_s,compute_us,send_s,slack_us`,
/// then `late` (0/1, as judged), `robot_status` (the State's STATUS bits),
/// `control_us` and `send_us` (the parts of `compute_us`).
pub fn write_timing_csv(path: &Path, rows: &[TimingRow]) -> io::Result<()> {
    let mut w = csv::Writer::from_path(path)?;
    w.write_record([
        "seq",
        "t_robot",
        "recv_s",
        "compute_us",
        "send_s",
        "slack_us",
        "late",
        "robot_status",
        "control_us",
        "send_us",
    ])?;
    for r in rows {
        w.write_record([
            r.seq.to_string(),
            format!("{}", r.t_robot),
            format!("{:.9}", r.recv_s),
            format!("{:.3}", r.compute_us),
            format!("{:.9}", r.send_s),
            format!("{:.3}", r.slack_us),
            u8::from(r.late).to_string(),
            r.status.to_string(),
            format!("{:.3}", r.control_us),
            format!("{:.3}", r.send_us),
        ])?;
    }
    w.flush()
}

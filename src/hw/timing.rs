//! What `run-hw` writes about time: `timing.csv` (one row per answered
//! State) and the deadline statistics that go into `summary.json`, with the
//! robot's own verdict (its STATUS bits) beside the controller's estimate.

use std::io::{self, Write};
use std::path::Path;

use serde::Serialize;

use super::link::LinkCounters;
use super::period::TimingRow;
use super::protocol::{
    STATUS_ENABLED, STATUS_LIMIT_TRIPPED, STATUS_STOPPED, STATUS_WATCHDOG_TRIPPED,
};
use super::realtime::LoopOutcome;
use crate::io::run_files::Landed;
use crate::sim::record::{QpTimes, TimeStats};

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
    /// The verdict of a finished loop whose rows are in
    /// [`LoopOutcome::timing`].
    pub fn of(outcome: &LoopOutcome) -> Self {
        let mut acc = DeadlineAccumulator::new();
        for r in &outcome.timing {
            acc.add(r);
        }
        acc.verdict(outcome)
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
    /// The statistics of a finished loop whose rows are in
    /// [`LoopOutcome::timing`] (judged: see [`LoopOutcome::finish_timing`]).
    pub fn of(outcome: &LoopOutcome, h: f64) -> Self {
        let mut acc = DeadlineAccumulator::new();
        for r in &outcome.timing {
            acc.add(r);
        }
        acc.finish(outcome, h)
    }
}

/// Times of each kind kept exactly up to this many rows, then binned
/// ([`QpTimes`]: median and p99 within 0.12 %): 16 384 rows, 128 kB a kind,
/// so that a long session's statistics take no more memory than a short
/// one's.
pub const EXACT_TIMES: usize = 1 << 14;

/// [`DeadlineStats`] accumulated one judged row at a time, in memory that
/// does not grow with the run (what `run-hw` keeps while it streams
/// `timing.csv`); [`DeadlineStats::of`] is this over a run's rows.
#[derive(Clone, Debug)]
pub struct DeadlineAccumulator {
    periods: u64,
    compute: QpTimes,
    control: QpTimes,
    send: QpTimes,
    min_slack_us: f64,
    last_seq: u64,
    verdict: RobotVerdict,
}

const TRIP_BITS: u32 = STATUS_WATCHDOG_TRIPPED | STATUS_LIMIT_TRIPPED | STATUS_STOPPED;

impl RobotVerdict {
    /// Counts one State's STATUS bits (`counted`: whether its ENABLED bit
    /// counts, as it does for every State after the first answered one).
    fn add_status(&mut self, status: u32, counted: bool) {
        if counted && status & TRIP_BITS == 0 {
            if status & STATUS_ENABLED != 0 {
                self.enabled_states += 1;
            } else {
                self.not_enabled_states += 1;
            }
        }
        self.watchdog_tripped |= status & STATUS_WATCHDOG_TRIPPED != 0;
        self.limit_tripped |= status & STATUS_LIMIT_TRIPPED != 0;
        self.stopped |= status & STATUS_STOPPED != 0;
    }
}

impl Default for DeadlineAccumulator {
    fn default() -> Self {
        Self::new()
    }
}

impl DeadlineAccumulator {
    /// Nothing seen yet.
    pub fn new() -> Self {
        DeadlineAccumulator {
            periods: 0,
            compute: QpTimes::with_exact_limit(EXACT_TIMES),
            control: QpTimes::with_exact_limit(EXACT_TIMES),
            send: QpTimes::with_exact_limit(EXACT_TIMES),
            min_slack_us: f64::INFINITY,
            last_seq: 0,
            verdict: RobotVerdict::default(),
        }
    }

    /// Takes the next judged row.
    pub fn add(&mut self, r: &TimingRow) {
        if self.periods > 0 {
            self.verdict.add_status(r.status, true);
        }
        self.periods += 1;
        self.compute.push(r.compute_us);
        self.control.push(r.control_us);
        self.send.push(r.send_us);
        self.min_slack_us = self.min_slack_us.min(r.slack_us);
        self.last_seq = r.seq;
    }

    /// The robot's verdict, its STATUS bits after the rows added included:
    /// the State that ended the loop (if not answered) and the last one,
    /// after STOP.
    fn verdict(&self, outcome: &LoopOutcome) -> RobotVerdict {
        let mut v = self.verdict.clone();
        v.missed = outcome.late.robot_missed;
        v.on_time = outcome.late.robot_on_time;
        let later = Some(&outcome.last_received).filter(|s| s.seq > self.last_seq);
        if let Some(s) = later {
            v.add_status(s.status, true);
        }
        if let Some(s) = &outcome.last_state {
            v.add_status(s.status, false);
        }
        v
    }

    /// The statistics of the run whose rows were added, `outcome` (with its
    /// `late` counts filled in) giving what came after them.
    pub fn finish(&self, outcome: &LoopOutcome, h: f64) -> DeadlineStats {
        DeadlineStats {
            period: h,
            periods: self.periods,
            compute_us: self.compute.stats(),
            control_us: self.control.stats(),
            send_us: self.send.stats(),
            controller_step_us: TimeStats::default(),
            min_slack_us: self.min_slack_us.min(f64::MAX),
            late_answers: outcome.late_answers(),
            late_answers_certain: outcome.late.certain,
            late_estimates_contradicted: outcome.late.contradicted,
            clock_estimate_supported: outcome.late.estimate_supported,
            clock_offset_span_us: outcome.late.clock_offset_span_us,
            robot_verdict: self.verdict(outcome),
            budget_overruns: outcome.budget_overruns,
            states_missing: outcome.link.missing,
            ignored: outcome.link.clone(),
        }
    }
}

/// The column names of `timing.csv`: `seq,t_robot,recv_s,compute_us,send_s,slack_us`,
/// then `late` (0/1, as judged), `robot_status` (the State's STATUS bits),
/// `control_us` and `send_us` (the parts of `compute_us`).
pub const TIMING_COLUMNS: [&str; 10] = [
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
];

/// Bytes assumed per `timing.csv` row of a session of `samples` periods of
/// `h` s, when checking the free space before it: each column at its
/// widest for that length. seq: the digits of twice the periods (the hold
/// phase and lost States included); t_robot in shortest round-trip form:
/// 20; recv_s and send_s at 9 decimals: the digits of twice the duration
/// in seconds, and 10; compute_us, control_us and send_us at 3 decimals:
/// 10 each (up to 100 s); slack_us, signed: 12; late: 1; robot_status: 2;
/// the 9 commas and the newline. 110 B for an hour at 1 kHz, where 68 B a
/// row was measured.
pub fn timing_row_bytes(samples: u64, h: f64) -> u64 {
    let digits = |x: f64| (x.max(1.0).log10().floor() as u64) + 1;
    let seq = digits(2.0 * samples as f64);
    let secs = digits(2.0 * samples as f64 * h) + 10;
    seq + 20 + 2 * secs + 3 * 10 + 12 + 1 + 2 + 10
}

/// `timing.csv` written as a run goes: the header at once, then one row per
/// [`Self::push`] through a buffer, as [`write_timing_csv`] writes it.
#[derive(Debug)]
pub struct TimingCsv<W: Write> {
    out: io::BufWriter<Landed<W>>,
    rows: u64,
}

impl<W: Write> TimingCsv<W> {
    /// Starts the file: writes the header.
    pub fn new(out: W) -> io::Result<Self> {
        let mut out = io::BufWriter::with_capacity(1 << 16, Landed::new(out));
        writeln!(out, "{}", TIMING_COLUMNS.join(","))?;
        Ok(TimingCsv { out, rows: 0 })
    }

    /// Writes one row.
    pub fn push(&mut self, r: &TimingRow) -> io::Result<()> {
        self.rows += 1;
        writeln!(
            self.out,
            "{},{},{:.9},{:.3},{:.9},{:.3},{},{},{:.3},{:.3}",
            r.seq,
            r.t_robot,
            r.recv_s,
            r.compute_us,
            r.send_s,
            r.slack_us,
            u8::from(r.late),
            r.status,
            r.control_us,
            r.send_us
        )
    }

    /// Rows handed to the file so far (some may still be in its buffer).
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Whole rows the underlying writer has taken (the header not
    /// counted): on a file, the rows on the disk, whatever failed after.
    pub fn rows_landed(&self) -> u64 {
        self.out.get_ref().lines().saturating_sub(1)
    }

    /// Flushes the buffer to the underlying writer.
    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }

    /// Flushes the buffer; gives the writer back.
    pub fn finish(self) -> io::Result<W> {
        self.out
            .into_inner()
            .map(Landed::into_inner)
            .map_err(|e| e.into_error())
    }
}

/// Writes `timing.csv` (columns [`TIMING_COLUMNS`]) of a run's rows.
pub fn write_timing_csv(path: &Path, rows: &[TimingRow]) -> io::Result<()> {
    let mut w = TimingCsv::new(std::fs::File::create(path)?)?;
    for r in rows {
        w.push(r)?;
    }
    w.finish()?.sync_all()
}

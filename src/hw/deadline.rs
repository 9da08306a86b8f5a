//! Which answers were late, judged after the run from what the controller saw
//! of each answered State (its robot time `t`, when it arrived, when the
//! answer left) and from the STATUS bits the robot sent.
//!
//! The controller does not see the robot's ticks, only when States arrive.
//! State k arrives `d_k = recv_k − t_k` after its robot time, which is the
//! offset between the two clocks plus that State's latency (the robot's own
//! delay in sending it, the network, the controller's wake-up). Latency is
//! never negative, so the offset at k is at most `d_k`. The two clocks need
//! not keep one offset for a whole run: a robot whose clock drifts (runs
//! 0.1 % slow, say) moves `d` by 1 µs every millisecond. But only so fast:
//! the offset may move by at most [`MAX_CLOCK_DRIFT`] of the time between
//! two States, so it is at most `d_j + MAX_CLOCK_DRIFT·|t_k − t_j|` for
//! every j near k, and the estimate is the least of those bounds (over the
//! rows before k and the [`LOOK_AHEAD`] after it). A rise of `d`
//! faster than that drift, however long it lasts, is latency: States that
//! come late, whose answers may well be late, are counted so (a loaded host
//! or a slow network is not taken for the robot's clock). The offset may
//! jump only where the robot's own time shows it moved on without us:
//! across lost States (a seq gap; the link checks that t agrees with seq),
//! where a robot that stalled and re-based its schedule resumes, and by
//! less than a period (a re-base moves the schedule by the stall modulo h;
//! a gap the controller made, skipping States for newer ones, moves it not
//! at all). A robot that re-bases without skipping its seqs is, from this side, a sustained
//! delay, and its answers are counted late. The estimate errs, as any
//! one-sided estimate must, by the smallest latency (µs on loopback) on the
//! side of calling an answer on time.
//!
//! Answer k is then judged, in this order:
//! 1. by the robot, where its STATUS bits tell: the answer to a State that
//!    did not report `ENABLED` was on time if the next State (seq k + 1, no
//!    trip bits) reports `ENABLED`, and missed if it does not (an on-time
//!    ENABLE command makes the robot apply the torques over the period, see
//!    docs/protocol.md). Once the robot is applying torques, a miss holds
//!    the last torque and the bits no longer tell;
//! 2. otherwise, late if it left more than 0.9·h after its own State
//!    arrived (a certainty: no State arrives before its tick), or after the
//!    estimated deadline `t_k + offset_k + 0.9·h`.
//!
//! A run shorter than [`CLOCK_WINDOW`] answers has no supported estimate:
//! only the certain lateness of step 2 and the robot's verdicts count.

use serde::Serialize;

use super::period::TimingRow;
use super::protocol::{
    STATUS_ENABLED, STATUS_LIMIT_TRIPPED, STATUS_STOPPED, STATUS_WATCHDOG_TRIPPED,
};

/// The fastest the clock offset may move: 1.5e-3 s a second. Quartz clocks
/// keep to 1e-4 and less; a robot's clock that runs 0.1 % slow or fast
/// moves `recv − t_robot` by 1e-3, which this keeps with a margin. A faster
/// rise is latency, and the answers behind it are judged against the
/// offset before it.
pub const MAX_CLOCK_DRIFT: f64 = 1.5e-3;

/// The answers a run needs for an estimate of the clock offset.
pub const CLOCK_WINDOW: usize = 5;

/// The answers the estimate reads after each one, which it is judged that
/// many rows behind the session: a later, smaller `recv − t_robot` lowers
/// the offset over the rows before it, so a delay is bounded from both
/// sides. 100 (0.1 s at 1 kHz): a burst of late answers shorter than twice
/// that gains at most half its length of drift allowance (50 periods ×
/// 1.5 µs = 75 µs for 100 answers at 1 kHz), not its whole length.
pub const LOOK_AHEAD: usize = 100;

/// The lateness counts of a run (see the module documentation for how each
/// answer is judged).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct LateCounts {
    /// Answers judged late (all reasons; what `late_answers` reports).
    pub late: u64,
    /// Of those, answers that left more than 0.9·h after their State
    /// arrived (late whatever the clocks did).
    pub certain: u64,
    /// Answers the robot's STATUS bits show it missed.
    pub robot_missed: u64,
    /// Answers the robot's STATUS bits show were on time.
    pub robot_on_time: u64,
    /// Answers the estimate alone would have called late that the robot's
    /// STATUS bits show were on time (not counted as late).
    pub contradicted: u64,
    /// Whether the run was long enough for the clock-offset estimate
    /// (at least [`CLOCK_WINDOW`] answers).
    pub estimate_supported: bool,
    /// How far the estimated clock offset moved over the run (drift and
    /// re-bases together), µs: what a single offset for the whole run would
    /// have got wrong.
    pub clock_offset_span_us: f64,
}

/// The robot's verdict on one answer, from the STATUS bits of the State
/// after it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum RobotSays {
    OnTime,
    Missed,
    Nothing,
}

const TRIP_BITS: u32 = STATUS_WATCHDOG_TRIPPED | STATUS_LIMIT_TRIPPED | STATUS_STOPPED;

fn robot_says(row_status: u32, next: Option<(u64, u32)>, seq: u64) -> RobotSays {
    match next {
        Some((s, status))
            if s == seq + 1 && status & TRIP_BITS == 0 && row_status & STATUS_ENABLED == 0 =>
        {
            if status & STATUS_ENABLED != 0 {
                RobotSays::OnTime
            } else {
                RobotSays::Missed
            }
        }
        _ => RobotSays::Nothing,
    }
}

/// The judge of a run's answers one row at a time, in memory that does not
/// grow with the run: a row is judged once the [`LOOK_AHEAD`] rows after it
/// are known (what the estimate reads ahead, and the next row's STATUS,
/// which gives the robot's verdict), and those rows are all it keeps. Rows come out in order, judged exactly as [`judge`] judges the
/// whole run at once ([`judge`] is this over a slice).
#[derive(Clone, Debug)]
pub struct Judge {
    h: f64,
    /// Rows from index `judged` on, not yet judged, each with the bound on
    /// the offset that the rows before it give (itself included).
    rows: std::collections::VecDeque<(TimingRow, f64)>,
    /// Rows pushed, and rows judged.
    pushed: usize,
    judged: usize,
    counts: LateCounts,
    lo: f64,
    hi: f64,
}

/// Whether the robot's time moved on without us between two answered
/// States: States were lost (or skipped) between them. Only there may the
/// offset jump, and by less than a period.
fn robot_moved_on(before: &TimingRow, row: &TimingRow) -> bool {
    row.seq > before.seq + 1
}

fn d(r: &TimingRow) -> f64 {
    r.recv_s - r.t_robot
}

impl Judge {
    /// A judge for a run of period `h` (s).
    pub fn new(h: f64) -> Self {
        Judge {
            h,
            rows: std::collections::VecDeque::with_capacity(LOOK_AHEAD + 2),
            pushed: 0,
            judged: 0,
            counts: LateCounts::default(),
            lo: f64::INFINITY,
            hi: f64::NEG_INFINITY,
        }
    }

    /// The least bound on the offset at the oldest row held: the rows before
    /// it (carried in its own bound) and those after it, up to a jump.
    fn offset_of_oldest(&self) -> f64 {
        let (first, mut bound) = self.rows[0];
        let mut before = first;
        let mut jumps = 0.0;
        for (row, _) in self.rows.iter().skip(1) {
            if robot_moved_on(&before, row) {
                jumps += self.h;
            }
            bound =
                bound.min(d(row) + jumps + MAX_CLOCK_DRIFT * (row.t_robot - first.t_robot).abs());
            before = *row;
        }
        bound
    }

    /// Takes the next row of the run; `out` gets every row that can now be
    /// judged, in order, with `slack_us` and `late` filled in.
    pub fn push(&mut self, row: &TimingRow, out: &mut impl FnMut(&TimingRow)) {
        // The rows before this one bound its offset through the last of
        // them (held: an answer is judged only LOOK_AHEAD rows later).
        let bound = match self.rows.back().copied() {
            Some((before, b)) => {
                // A re-base moves the robot's schedule by its stall modulo
                // h: less than a period. A gap the controller made itself
                // (States it skipped for newer ones) moves nothing.
                let jump = if robot_moved_on(&before, row) {
                    self.h
                } else {
                    0.0
                };
                d(row).min(b + jump + MAX_CLOCK_DRIFT * (row.t_robot - before.t_robot).abs())
            }
            None => d(row),
        };
        self.rows.push_back((*row, bound));
        self.pushed += 1;
        while self.judged + LOOK_AHEAD < self.pushed {
            let off = self.offset_of_oldest();
            let after = self.rows[1].0;
            self.judge_oldest(off, Some((after.seq, after.status)), out);
        }
    }

    /// Judges the rows still held: the run has ended, `next` being the seq
    /// and status of the first State received after its last row, if one
    /// came. Returns the run's counts.
    pub fn finish(
        mut self,
        next: Option<(u64, u32)>,
        out: &mut impl FnMut(&TimingRow),
    ) -> LateCounts {
        let supported = self.pushed >= CLOCK_WINDOW;
        while !self.rows.is_empty() {
            let off = if supported {
                self.offset_of_oldest()
            } else {
                // No estimate: the tick at the State's arrival, the latest it can be.
                d(&self.rows[0].0)
            };
            let after = match self.rows.get(1) {
                Some((r, _)) => Some((r.seq, r.status)),
                None => next,
            };
            self.judge_oldest(off, after, out);
        }
        self.counts.estimate_supported = supported;
        if self.pushed > 0 && supported {
            self.counts.clock_offset_span_us = (self.hi - self.lo) * 1e6;
        }
        self.counts
    }

    fn judge_oldest(
        &mut self,
        offset: f64,
        after: Option<(u64, u32)>,
        out: &mut impl FnMut(&TimingRow),
    ) {
        let (mut r, _) = self.rows.pop_front().expect("a row to judge");
        // Never a tick after the State's own arrival.
        let off = offset.min(d(&r));
        self.lo = self.lo.min(off);
        self.hi = self.hi.max(off);
        let h = self.h;
        let deadline = r.t_robot + off + 0.9 * h;
        r.slack_us = (deadline - r.send_s) * 1e6;
        let certain = r.send_s - r.recv_s > 0.9 * h;
        let estimated = r.slack_us < 0.0;
        let counts = &mut self.counts;
        r.late = match robot_says(r.status, after, r.seq) {
            RobotSays::OnTime => {
                counts.robot_on_time += 1;
                if estimated || certain {
                    counts.contradicted += 1;
                }
                false
            }
            RobotSays::Missed => {
                counts.robot_missed += 1;
                true
            }
            RobotSays::Nothing => estimated || certain,
        };
        if r.late {
            counts.late += 1;
            if certain {
                counts.certain += 1;
            }
        }
        out(&r);
        self.judged += 1;
    }
}

/// Judges every answer of a run with period `h` (s): fills in each row's
/// `slack_us` (to the estimated deadline) and `late`, and returns the
/// counts. `next` is the seq and status of the first State received after
/// the last row, if one came (the robot's verdict on the last answer).
/// The whole run at once through a [`Judge`].
pub fn judge(rows: &mut [TimingRow], next: Option<(u64, u32)>, h: f64) -> LateCounts {
    let mut judge = Judge::new(h);
    let mut judged = Vec::with_capacity(rows.len());
    for r in rows.iter() {
        judge.push(r, &mut |r| judged.push(*r));
    }
    let counts = judge.finish(next, &mut |r| judged.push(*r));
    rows.copy_from_slice(&judged);
    counts
}

//! Which answers were late, judged after the run from what the controller saw
//! of each answered State (its robot time `t`, when it arrived, when the
//! answer left) and from the STATUS bits the robot sent.
//!
//! The controller does not see the robot's ticks, only when States arrive.
//! State k arrives `d_k = recv_k − t_k` after its robot time, which is the
//! offset between the two clocks plus that State's latency (the robot's own
//! delay in sending it, the network, the controller's wake-up). Latency is
//! never negative, so the offset near k is bounded by the smallest `d` near
//! k. The two clocks do not keep one offset for a whole run: a robot whose
//! clock drifts (runs 0.1 % slow, say) moves `d` by 1 µs every millisecond,
//! and a robot that stalls and re-bases its schedule moves it by the stall,
//! for good. The offset is therefore estimated locally, as the
//! morphological *opening* of `d` over windows of [`CLOCK_SHIFT_ANSWERS`]
//! consecutive answers: the largest of the minima of the windows that
//! contain k. A rise of `d` shorter than the window is latency (the State
//! came late, and its answer may well be late); a rise that lasts the whole
//! window or longer, and every slow drift, is a move of the robot's clock,
//! and the deadline moves with it. Near a State that came late the estimate
//! rests on its neighbours; it never puts a tick after its own State's
//! arrival. It errs, as any one-sided estimate must, by the smallest
//! latency (µs on loopback) on the side of calling an answer on time; the
//! only error the other way is at the two ends of the run, where fewer
//! windows cover an answer: a drift moves the estimate of the last (or
//! first) `CLOCK_SHIFT_ANSWERS − 1` answers by up to that many periods of
//! drift (4 µs for a 0.1 % drift at h = 1 ms).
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
//! A run shorter than the window has no supported estimate: only the
//! certain lateness of step 2 and the robot's verdicts count.

use serde::Serialize;

use super::period::TimingRow;
use super::protocol::{
    STATUS_ENABLED, STATUS_LIMIT_TRIPPED, STATUS_STOPPED, STATUS_WATCHDOG_TRIPPED,
};

/// How many consecutive answers a rise of `recv − t_robot` must last to be
/// taken as a move of the robot's clock rather than as latency: 5, the
/// protocol's default watchdog. Lateness lasting that many answers would
/// have tripped such a robot's watchdog (and stopped the run), so a rise
/// that long with the robot still applying torques is its clock moving.
pub const CLOCK_SHIFT_ANSWERS: usize = 5;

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
    /// (at least [`CLOCK_SHIFT_ANSWERS`] answers).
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

/// The opening of `d` over windows of `w` consecutive values, into `out`
/// (`out[k]` = the largest minimum of a window of `w` containing k). `d`
/// must hold at least `w ≥ 1` values.
#[cfg(test)]
fn opening(d: &[f64], w: usize, out: &mut Vec<f64>) {
    out.clear();
    out.extend((0..d.len()).map(|k| opening_at(|i| d[i], k, d.len(), w)));
}

/// The opening of `d` at k over windows of `w` among the first `n` values
/// (`n ≥ w`), `d(i)` reading value i: the largest of the minima of the
/// windows of `w` that contain k and lie within those `n`. It reads values
/// k − w + 1 ..= k + w − 1 only, so it can be taken as soon as k + w − 1
/// is known.
fn opening_at(d: impl Fn(usize) -> f64, k: usize, n: usize, w: usize) -> f64 {
    let first = k.saturating_sub(w - 1);
    let last = k.min(n - w);
    (first..=last)
        .map(|i| (i..i + w).map(&d).fold(f64::INFINITY, f64::min))
        .fold(f64::NEG_INFINITY, f64::max)
}

/// The judge of a run's answers one row at a time, in memory that does not
/// grow with the run: a row is judged once the [`CLOCK_SHIFT_ANSWERS`] − 1
/// rows after it are known (all the opening reads, and the next row's
/// STATUS, which gives the robot's verdict), and the rows still needed are
/// all it keeps. Rows come out in order, judged exactly as [`judge`] judges
/// the whole run at once ([`judge`] is this over a slice).
#[derive(Clone, Debug)]
pub struct Judge {
    h: f64,
    /// Rows from index `base` on, not yet judged or still read by the opening.
    rows: std::collections::VecDeque<TimingRow>,
    base: usize,
    /// Rows pushed, and rows judged.
    pushed: usize,
    judged: usize,
    counts: LateCounts,
    lo: f64,
    hi: f64,
}

impl Judge {
    /// A judge for a run of period `h` (s).
    pub fn new(h: f64) -> Self {
        Judge {
            h,
            rows: std::collections::VecDeque::with_capacity(2 * CLOCK_SHIFT_ANSWERS + 1),
            base: 0,
            pushed: 0,
            judged: 0,
            counts: LateCounts::default(),
            lo: f64::INFINITY,
            hi: f64::NEG_INFINITY,
        }
    }

    fn d(&self, i: usize) -> f64 {
        let r = &self.rows[i - self.base];
        r.recv_s - r.t_robot
    }

    /// Takes the next row of the run; `out` gets every row that can now be
    /// judged, in order, with `slack_us` and `late` filled in.
    pub fn push(&mut self, row: &TimingRow, out: &mut impl FnMut(&TimingRow)) {
        self.rows.push_back(*row);
        self.pushed += 1;
        let w = CLOCK_SHIFT_ANSWERS;
        let delay = (w - 1).max(1);
        while self.judged + delay < self.pushed {
            let k = self.judged;
            let off = opening_at(|i| self.d(i), k, self.pushed, w);
            let after = self.rows[k + 1 - self.base];
            self.judge_row(k, off, Some((after.seq, after.status)), out);
            // Keep what the opening of the rows after k still reads.
            while self.base + (w - 1) < self.judged {
                self.rows.pop_front();
                self.base += 1;
            }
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
        let n = self.pushed;
        let w = CLOCK_SHIFT_ANSWERS;
        let supported = n >= w;
        while self.judged < n {
            let k = self.judged;
            let off = if supported {
                opening_at(|i| self.d(i), k, n, w)
            } else {
                // No estimate: the tick at the State's arrival, the latest it can be.
                self.d(k)
            };
            let after = if k + 1 < n {
                let r = self.rows[k + 1 - self.base];
                Some((r.seq, r.status))
            } else {
                next
            };
            self.judge_row(k, off, after, out);
        }
        self.counts.estimate_supported = supported;
        if n > 0 && supported {
            self.counts.clock_offset_span_us = (self.hi - self.lo) * 1e6;
        }
        self.counts
    }

    fn judge_row(
        &mut self,
        k: usize,
        offset: f64,
        after: Option<(u64, u32)>,
        out: &mut impl FnMut(&TimingRow),
    ) {
        // Never a tick after the State's own arrival.
        let d = self.d(k);
        let off = offset.min(d);
        self.lo = self.lo.min(off);
        self.hi = self.hi.max(off);
        let h = self.h;
        let r = &mut self.rows[k - self.base];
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
        out(r);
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

#[cfg(test)]
mod tests {
    use super::*;

    const H: f64 = 1e-3;

    /// Rows answered `compute` s after arrival, State k arriving at
    /// `tick(k) + latency(k)`.
    fn rows(n: usize, tick: impl Fn(usize) -> f64, compute: f64) -> Vec<TimingRow> {
        (0..n)
            .map(|k| {
                let latency = 20e-6 + (k * 7919 % 13) as f64 * 1e-6;
                let recv = tick(k) + latency;
                TimingRow {
                    seq: k as u64 + 10,
                    t_robot: (k + 9) as f64 * H,
                    recv_s: recv,
                    send_s: recv + compute,
                    compute_us: compute * 1e6,
                    status: STATUS_ENABLED,
                    ..TimingRow::default()
                }
            })
            .collect()
    }

    fn late_seqs(rows: &[TimingRow]) -> Vec<u64> {
        rows.iter().filter(|r| r.late).map(|r| r.seq).collect()
    }

    #[test]
    fn the_opening_keeps_steps_and_ramps_and_removes_short_peaks() {
        let mut out = Vec::new();
        let d = [0.0, 0.0, 5.0, 5.0, 0.0, 0.0, 0.0, 9.0, 9.0, 9.0, 9.0];
        opening(&d, 3, &mut out);
        assert_eq!(out, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 9.0, 9.0, 9.0, 9.0]);
        // A ramp is kept but for its last w − 1 values (only one window
        // covers them).
        let ramp: Vec<f64> = (0..10).map(|k| k as f64).collect();
        opening(&ramp, 3, &mut out);
        assert_eq!(out, [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 7.0, 7.0]);
        let down: Vec<f64> = ramp.iter().rev().copied().collect();
        opening(&down, 3, &mut out);
        assert_eq!(out, [7.0, 7.0, 7.0, 6.0, 5.0, 4.0, 3.0, 2.0, 1.0, 0.0]);
    }

    #[test]
    fn a_clock_drifting_0_1_percent_gives_no_late_answer_and_a_late_state_is_still_late() {
        // 5000 periods; the robot's tick k at 1.001·k·h of our clock: by the
        // end its States arrive 5 ms later than the first offset says.
        let mut r = rows(5000, |k| 0.3 + 1.001 * k as f64 * H, 300e-6);
        // State 3000 left the robot 0.7·h late: its answer, 0.3·h later, is too.
        r[3000].recv_s += 0.7 * H;
        r[3000].send_s += 0.7 * H;
        let c = judge(&mut r, None, H);
        assert_eq!(late_seqs(&r), [3010]);
        assert_eq!((c.late, c.certain), (1, 0));
        assert!((c.clock_offset_span_us - 5000.0).abs() < 20.0, "{c:?}");
        // One offset for the run (its smallest d) calls most answers late.
        let min = r
            .iter()
            .map(|r| r.recv_s - r.t_robot)
            .fold(f64::INFINITY, f64::min);
        let old = r
            .iter()
            .filter(|r| r.t_robot + min + 0.9 * H < r.send_s)
            .count();
        assert!(old > 4000, "{old}");
    }

    #[test]
    fn a_stall_that_re_bases_the_robot_gives_no_late_answer_and_a_slow_step_is_late() {
        let mut r = rows(
            3000,
            |k| 0.3 + k as f64 * H + if k >= 1000 { 20e-3 } else { 0.0 },
            200e-6,
        );
        // After the stall, one answer took 0.95·h itself.
        r[1500].send_s = r[1500].recv_s + 0.95 * H;
        // Three States in a row came 0.8·h late: shorter than the window, latency.
        for row in &mut r[2000..2003] {
            row.recv_s += 0.8 * H;
            row.send_s += 0.8 * H;
        }
        let c = judge(&mut r, None, H);
        assert_eq!(late_seqs(&r), [1510, 2010, 2011, 2012]);
        assert_eq!((c.late, c.certain), (4, 1));
        // The first answers after the stall have their full slack.
        assert!(r[1000].slack_us > 650.0, "{}", r[1000].slack_us);
    }

    #[test]
    fn the_robots_status_decides_where_it_tells() {
        // The first answer's State did not report ENABLED; the next did: on
        // time, whatever the (here absurd) timing says.
        let mut r = rows(20, |k| k as f64 * H, 100e-6);
        r[0].status = 0;
        r[0].send_s += 5e-3;
        let c = judge(&mut r, None, H);
        assert!(!r[0].late);
        assert_eq!((c.late, c.robot_on_time, c.contradicted), (0, 1, 1));
        // The next State did not report ENABLED either: missed, though the
        // timing looks fine.
        // (The second answer then enabled it: on time.)
        let mut r = rows(20, |k| k as f64 * H, 100e-6);
        r[0].status = 0;
        r[1].status = 0;
        let c = judge(&mut r, None, H);
        assert_eq!(late_seqs(&r), [10]);
        assert_eq!((c.robot_missed, c.robot_on_time, c.late), (1, 1, 1));
        // A lost State after the first: the bits say nothing about its answer.
        let mut r = rows(20, |k| k as f64 * H, 100e-6);
        r[0].status = 0;
        for row in &mut r[1..] {
            row.seq += 1;
        }
        r[1].status = 0;
        let c = judge(&mut r, Some((31, STATUS_ENABLED)), H);
        assert_eq!((c.robot_missed, c.robot_on_time), (0, 1));
        // The State after the last row is used too; a STOPPED one is not.
        let mut r = rows(20, |k| k as f64 * H, 100e-6);
        r[19].status = 0;
        assert_eq!(judge(&mut r, Some((30, 0)), H).robot_missed, 1);
        assert_eq!(judge(&mut r, Some((30, STATUS_STOPPED)), H).robot_missed, 0);
    }

    #[test]
    fn a_run_shorter_than_the_window_counts_only_certain_lateness() {
        let mut r = rows(4, |k| k as f64 * H, 100e-6);
        r[2].recv_s += 0.95 * H;
        r[2].send_s += 0.95 * H;
        r[3].send_s = r[3].recv_s + 0.91 * H;
        let c = judge(&mut r, None, H);
        assert!(!c.estimate_supported);
        assert_eq!(late_seqs(&r), [13]);
        assert_eq!((c.late, c.certain, c.clock_offset_span_us), (1, 1, 0.0));
        assert_eq!(judge(&mut [], None, H), LateCounts::default());
    }
}

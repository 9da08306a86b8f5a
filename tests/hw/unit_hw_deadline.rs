//! The unit tests of `puma_mpc::hw::deadline`, moved out of
//! `src/hw/deadline.rs` so that `cargo test` compiles the library once.

use puma_mpc::hw::deadline::*;
use puma_mpc::hw::period::TimingRow;
use puma_mpc::hw::protocol::STATUS_ENABLED;
use puma_mpc::hw::protocol::STATUS_STOPPED;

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

/// Issue 29: a rise of `recv − t_robot` that lasted five answers or
/// more was taken for the robot's clock, at any slope, and the answers
/// behind it were counted on time. 50 answers in a row, each leaving
/// 0.95·h after its tick (a loaded host: the States came 0.9·h late),
/// are 50 late answers, however long the robot's watchdog.
#[test]
fn a_rise_faster_than_any_drift_is_latency_however_long_it_lasts() {
    let mut r = rows(400, |k| 0.3 + k as f64 * H, 100e-6);
    for row in &mut r[100..150] {
        row.recv_s += 0.9 * H;
        row.send_s = row.recv_s + 0.05 * H;
    }
    let c = judge(&mut r, None, H);
    assert_eq!(late_seqs(&r), (110..160).collect::<Vec<u64>>());
    assert_eq!((c.late, c.certain), (50, 0));
    // The rows around keep their slack: the offset did not move.
    assert!(r[99].slack_us > 700.0 && r[150].slack_us > 700.0);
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

/// Review: seq gaps the controller made (it answered the newest of a
/// burst of States that came late) were taken for re-bases, and the
/// offset jumped to the late State's own arrival: an answer 2 ms after
/// its tick at h = 1 ms was on time. A gap lets the offset move by less
/// than a period, as a re-base can.
#[test]
fn a_gap_lets_the_offset_move_by_less_than_a_period() {
    let skips = |k: usize| usize::from(k >= 200) + usize::from(k >= 201);
    let mut r = rows(400, |k| 0.3 + (k + skips(k)) as f64 * H, 100e-6);
    for (k, row) in r.iter_mut().enumerate() {
        row.seq += skips(k) as u64;
        row.t_robot += skips(k) as f64 * H;
    }
    // The State after the first gap came 1.9·h late.
    r[200].recv_s += 1.9 * H;
    r[200].send_s += 1.9 * H;
    let c = judge(&mut r, None, H);
    assert_eq!(late_seqs(&r), [211]);
    assert_eq!((c.late, c.certain), (1, 0));
    assert!(r[201].slack_us > 700.0, "{}", r[201].slack_us);
}

/// A robot that stalls 20.4 ms and re-bases: its seq (and t, which
/// the link holds to seq) skip the 20 periods it did not send, and its
/// schedule moves 0.4 ms more. The offset may jump there, and only
/// there.
#[test]
fn a_stall_that_re_bases_the_robot_gives_no_late_answer_and_a_slow_step_is_late() {
    let stall = |k: usize| if k >= 1000 { 20.4e-3 } else { 0.0 };
    let mut r = rows(3000, |k| 0.3 + k as f64 * H + stall(k), 200e-6);
    for row in &mut r[1000..] {
        row.seq += 20;
        row.t_robot += 20.0 * H;
    }
    // After the stall, one answer took 0.95·h itself.
    r[1500].send_s = r[1500].recv_s + 0.95 * H;
    // Three States in a row came 0.8·h late: latency.
    for row in &mut r[2000..2003] {
        row.recv_s += 0.8 * H;
        row.send_s += 0.8 * H;
    }
    let c = judge(&mut r, None, H);
    assert_eq!(late_seqs(&r), [1530, 2030, 2031, 2032]);
    assert_eq!((c.late, c.certain), (4, 1));
    // The first answers after the stall have their full slack.
    assert!(r[1000].slack_us > 650.0, "{}", r[1000].slack_us);

    // The same move of 1 ms without a skip in seq is a delay the robot's
    // time does not show: its answers are late until the drift bound
    // (1.5 µs a period) has absorbed it, 200 periods on.
    let mut r = rows(
        3000,
        |k| 0.3 + k as f64 * H + if k >= 1000 { 1e-3 } else { 0.0 },
        200e-6,
    );
    let c = judge(&mut r, None, H);
    let late = late_seqs(&r);
    assert!(late.iter().all(|&s| (1010..1300).contains(&s)), "{late:?}");
    assert!(c.late >= 150, "{c:?}");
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

//! The session layer's defences (issue 30), each against the robot that
//! showed the defect: a hand-written fake robot speaking protocol v1 on
//! loopback, whose States follow a script (so a bogus seq or a NaN velocity
//! is exactly where the test puts it), or the in-process robot.

use std::net::UdpSocket;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use puma_mpc::hw::link::{MAX_SEQ_JUMP, SEQ_JUMPS_TO_STOP};
use puma_mpc::hw::period::{TimingRow, TimingSink};
use puma_mpc::hw::protocol::*;
use puma_mpc::hw::realtime::*;
use puma_mpc::hw::safety::*;
use puma_mpc::hw::*;
use puma_mpc::robot::JointVector;

const H: f64 = 0.01;

fn limits() -> SafetyLimits {
    SafetyLimits {
        joint_limits: vec![(-3.0, 3.0); 6],
        joint_limit_margin: 0.05,
        velocity_limit: JointVector::repeat(6, 2.0),
        torque_limit: JointVector::repeat(6, 500.0),
        tracking_error_limit: JointVector::repeat(6, 5.0),
        // Generous: a busy machine must not look like a silent robot.
        state_timeout_periods: 50,
        not_enabled_periods: 10,
        deadline_budget: 0.8,
        budget_policy: BudgetPolicy::Count,
        lost_periods_limit: 20,
    }
}

fn settings(samples: u64) -> LoopSettings {
    LoopSettings {
        period: H,
        samples,
        handshake_timeout: Duration::from_secs(2),
        realtime: false,
        limits: limits(),
    }
}

/// The State a well-behaved robot sends at tick `seq`: ENABLED from the
/// fourth on, still at 0.1 rad.
fn state(seq: u64) -> State {
    State {
        status: if seq > 3 { STATUS_ENABLED } else { 0 },
        seq,
        t: (seq - 1) as f64 * H,
        q: JointVector::repeat(6, 0.1),
        qd: JointVector::zeros(6),
    }
}

/// What the fake robot saw.
struct FakeReport {
    /// Whether a STOP came.
    stopped: bool,
}

/// A fake robot on a free loopback port: after the hello, at tick k = 1, 2,
/// … `ticks` it sends the States `script(k)`, one period apart, then waits
/// up to 2 s for STOP. Its URL and its report.
fn fake_robot(
    ticks: u64,
    script: impl Fn(u64) -> Vec<State> + Send + 'static,
) -> (String, JoinHandle<FakeReport>) {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let url = format!("udp://{}", socket.local_addr().unwrap());
    let handle = std::thread::spawn(move || {
        let mut buf = [0u8; 256];
        let (_, ctrl) = socket.recv_from(&mut buf).unwrap();
        socket.set_nonblocking(true).unwrap();
        let mut stopped = false;
        let mut drain = |socket: &UdpSocket, stopped: &mut bool| {
            while let Ok((n, _)) = socket.recv_from(&mut buf) {
                if Command::decode_frame(&buf[..n]).is_ok_and(|c| c.stop_requested()) {
                    *stopped = true;
                }
            }
        };
        let t0 = Instant::now();
        for k in 1..=ticks {
            let due = Duration::from_secs_f64((k - 1) as f64 * H);
            std::thread::sleep(due.saturating_sub(t0.elapsed()));
            drain(&socket, &mut stopped);
            if stopped {
                return FakeReport { stopped };
            }
            for s in script(k) {
                socket.send_to(&s.encode(Version::V1), ctrl).unwrap();
            }
        }
        let until = Instant::now() + Duration::from_secs(2);
        while !stopped && Instant::now() < until {
            std::thread::sleep(Duration::from_millis(1));
            drain(&socket, &mut stopped);
        }
        FakeReport { stopped }
    });
    (url, handle)
}

/// Holds every joint at 0.1 rad (what the fake robot reports), its velocity
/// estimate a finite difference of the measured angles.
#[derive(Default)]
struct Hold {
    last_q: Option<JointVector>,
    ks: Vec<u64>,
}

impl PeriodController for Hold {
    fn step(&mut self, k: u64, m: &Measurement) -> Result<StepOutput, &'static str> {
        self.ks.push(k);
        let est = match self.last_q {
            Some(q0) => JointVector::from_fn(6, |j| (m.q[j] - q0[j]) / H),
            None => JointVector::zeros(6),
        };
        self.last_q = Some(m.q);
        Ok(StepOutput {
            tau: JointVector::zeros(6),
            q_ref: JointVector::repeat(6, 0.1),
            qd_estimate: est,
        })
    }
}

fn run_hold(url: &str, samples: u64) -> (LoopOutcome, Hold) {
    let mut robot = UdpRobot::open(url, 6, Version::V1).unwrap();
    let mut c = Hold::default();
    let out = run_session(
        &mut robot,
        &settings(samples),
        &mut c,
        |_| Ok(()),
        |_, ()| {},
    )
    .unwrap();
    (out, c)
}

/// Issue 30, item 1: one State with seq 10¹² at seq 50 (and one 30 ahead at
/// seq 60) ended a 20 s run after 48 periods as "completed". Now each is
/// counted as a seq jump and ignored; the run completes every sample, k
/// advancing one per State.
#[test]
fn a_state_with_a_bogus_seq_is_ignored_and_the_run_completes() {
    let (url, fake) = fake_robot(400, |k| {
        let mut v = vec![state(k)];
        if k == 50 {
            v.push(state(1_000_000_000_000));
        }
        if k == 60 {
            v.push(state(60 + 3 * MAX_SEQ_JUMP));
        }
        v
    });
    let (out, c) = run_hold(&url, 150);
    assert!(fake.join().unwrap().stopped, "STOP reached the robot");
    assert_eq!(out.end, LoopEnd::Completed, "{}", out.end.describe());
    assert_eq!(out.timing.len(), 150);
    assert!(out.timing.windows(2).all(|w| w[1].seq == w[0].seq + 1));
    assert!(c.ks.windows(2).all(|w| w[1] == w[0] + 1), "k never jumped");
    assert_eq!(out.link.seq_jumps, 2);
    assert_eq!(out.link.missing, 0);
}

/// A jump of up to MAX_SEQ_JUMP is States lost: they are counted, and k
/// (with it the reference) does not move with the seq: a period the robot
/// had no answer for is not a sample run. (It jumped by the seq: review of
/// issue 30, a single +8 moved k and the reference forward by 8.)
#[test]
fn a_jump_within_the_bound_counts_the_states_between_as_lost() {
    let jump = MAX_SEQ_JUMP - 2;
    // States 41 ..= 40 + jump − 1 never sent.
    let (url, fake) = fake_robot(400, move |k| {
        if k <= 40 || k >= 40 + jump {
            vec![state(k)]
        } else {
            vec![]
        }
    });
    let (out, c) = run_hold(&url, 150);
    assert!(fake.join().unwrap().stopped);
    assert_eq!(out.end, LoopEnd::Completed, "{}", out.end.describe());
    assert_eq!(out.link.seq_jumps, 0);
    assert_eq!(out.link.missing, jump - 1);
    assert_eq!(out.unanswered, jump - 1);
    assert_eq!(out.answered, 150, "every sample run, none skipped");
    assert_eq!(c.ks, (0..150).collect::<Vec<u64>>(), "k never jumped");
}

/// Review of issue 30: a robot whose seq advanced by two each period (each
/// jump well inside MAX_SEQ_JUMP) made a 401-period run "complete" with
/// exit 0 after 201 periods: k followed the seq. Now every other period is
/// counted unanswered, and past `lost_periods_limit` of the last 100 the
/// run stops with the reason; it never completes short.
#[test]
fn a_robot_whose_seq_advances_two_a_period_is_stopped_not_completed() {
    let (url, fake) = fake_robot(400, |k| {
        vec![if k <= 10 {
            state(k)
        } else {
            state(10 + 2 * (k - 10))
        }]
    });
    let (out, c) = run_hold(&url, 300);
    assert!(fake.join().unwrap().stopped, "STOP reached the robot");
    match out.end {
        LoopEnd::Tripped {
            reason:
                TripReason::LostPeriods {
                    lost,
                    window,
                    limit,
                },
        } => assert_eq!((lost, window, limit), (21, LOST_PERIODS_WINDOW, 20)),
        e => panic!("expected a lost-periods trip, got {}", e.describe()),
    }
    assert!(out.end.describe().contains("periods went unanswered"));
    assert!(out.answered < 300);
    assert_eq!(out.unanswered, 21);
    assert!(c.ks.windows(2).all(|w| w[1] == w[0] + 1), "k never jumped");
    assert_eq!(out.timing.len() as u64, out.answered);
}

/// Review of issue 30: one State with a finite but wrong t (10⁹ s) put its
/// `recv − t` into the clock-offset estimate, and
/// `deadline.clock_offset_span_us` read 10¹⁵ µs. The State's t disagrees
/// with its seq: the link counts it (`bad_time`) and ignores it, as a
/// malformed State; the span stays that of the real clocks, which cannot
/// exceed the session's length.
#[test]
fn one_state_with_a_wrong_time_is_ignored_and_does_not_poison_the_clock_offset() {
    let (url, fake) = fake_robot(400, |k| {
        let mut s = state(k);
        if k == 50 {
            s.t = 1e9;
        }
        vec![s]
    });
    let (out, c) = run_hold(&url, 150);
    assert!(fake.join().unwrap().stopped);
    assert_eq!(out.end, LoopEnd::Completed, "{}", out.end.describe());
    assert_eq!(out.link.bad_time, 1);
    assert_eq!(out.link.missing, 1, "its period went unanswered");
    assert!(out.late.estimate_supported);
    // The session lasted 1.6 s; a believed t of 10⁹ s moves it by 10¹⁵ µs.
    let span = out.late.clock_offset_span_us;
    assert!(span < 1.6e6, "clock offset span {span} µs");
    assert_eq!(c.ks.len(), 150);
}

/// A robot whose every t disagrees with its seq (here a clock in ms where
/// the protocol says s) is stopped with the reason after
/// BAD_TIMES_TO_STOP States, none answered.
#[test]
fn states_whose_time_keeps_disagreeing_stop_the_run_with_the_reason() {
    let (url, fake) = fake_robot(400, |k| {
        let mut s = state(k);
        if k >= 50 {
            s.t *= 1e3;
        }
        vec![s]
    });
    let (out, c) = run_hold(&url, 300);
    assert!(fake.join().unwrap().stopped, "STOP reached the robot");
    match out.end {
        LoopEnd::Tripped {
            reason: TripReason::BadTimes { seq, in_a_row, .. },
        } => {
            assert_eq!(in_a_row, puma_mpc::hw::link::BAD_TIMES_TO_STOP);
            assert_eq!(seq, 49 + u64::from(in_a_row));
        }
        e => panic!("expected a bad-time trip, got {}", e.describe()),
    }
    assert!(out.end.describe().contains("disagrees with their seq"));
    assert!(c.ks.len() < 50);
}

/// Past the bound, persistently: the run stops with the reason, STOP sent.
#[test]
fn states_that_keep_jumping_stop_the_run_with_the_reason() {
    let (url, fake) = fake_robot(400, |k| {
        if k < 50 {
            vec![state(k)]
        } else {
            vec![state(k + 1_000_000)]
        }
    });
    let (out, c) = run_hold(&url, 300);
    assert!(fake.join().unwrap().stopped, "STOP reached the robot");
    match out.end {
        LoopEnd::Tripped {
            reason: TripReason::SeqJumps {
                last_seq, in_a_row, ..
            },
        } => {
            assert_eq!(last_seq, 49);
            assert_eq!(in_a_row, SEQ_JUMPS_TO_STOP);
        }
        e => panic!("expected a seq-jump trip, got {}", e.describe()),
    }
    assert!(out.end.describe().contains("seq too far past"));
    assert!(c.ks.iter().all(|&k| k < 50));
}

/// Issue 30, item 5: a robot moved q3 at −5 rad/s while reporting
/// q̇ = [0, 0, NaN, 0, 0, 0]; the NaN passed the velocity check and the
/// estimate was used only when every q̇ was NaN, so it stopped only at the
/// joint-limit margin, 137 periods later. Now joint 3's check takes the
/// controller's estimate, and trips within two periods of the move.
#[test]
fn a_nan_velocity_on_one_joint_is_checked_with_the_estimate() {
    const MOVE_FROM: u64 = 30;
    let (url, fake) = fake_robot(400, |k| {
        let mut s = state(k);
        s.qd[2] = f64::NAN;
        if k > MOVE_FROM {
            s.q[2] = 0.1 - 5.0 * (k - MOVE_FROM) as f64 * H;
        }
        vec![s]
    });
    let (out, _) = run_hold(&url, 300);
    assert!(fake.join().unwrap().stopped, "STOP reached the robot");
    match out.end {
        LoopEnd::Tripped {
            reason: TripReason::Velocity { joint: 3, qd, .. },
        } => assert!((qd + 5.0).abs() < 1e-9, "the estimate, -5 rad/s: {qd}"),
        e => panic!("expected joint 3's velocity trip, got {}", e.describe()),
    }
    assert!(
        out.last_received.seq <= MOVE_FROM + 2,
        "tripped at seq {}",
        out.last_received.seq
    );
}

/// A NaN never passes a limit: with no estimate either, it trips.
#[test]
fn a_nan_velocity_with_no_estimate_trips() {
    let m = SafetyMonitor::new(limits());
    let nan = JointVector::from([0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0]);
    assert!(matches!(
        m.check_velocity(&nan),
        Err(TripReason::Velocity { joint: 3, .. })
    ));
    let est = JointVector::from([9.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
    // Measured joint 1 is 0 and wins over the estimate; joint 3 takes it.
    assert_eq!(m.check_velocity_or_estimate(Some(&nan[..]), &est), Ok(()));
    let est = JointVector::from([0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0]);
    assert!(matches!(
        m.check_velocity_or_estimate(Some(&nan[..]), &est),
        Err(TripReason::Velocity { joint: 3, .. })
    ));
    assert!(matches!(
        m.check_velocity_or_estimate(None, &est),
        Err(TripReason::Velocity { joint: 3, .. })
    ));
}

fn sim_robot() -> SimRobot<DoubleIntegratorPlant> {
    SimRobot::new(
        DoubleIntegratorPlant::new(JointVector::repeat(6, 0.1), &[(-3.0, 3.0); 6]),
        SessionSettings {
            period: H,
            watchdog_periods: 5,
            encoder_only: false,
            noise_std: 0.0,
            seed: 0,
        },
    )
}

/// Holds still; panics at sample `at`.
struct PanicAt(u64);

impl PeriodController for PanicAt {
    fn step(&mut self, k: u64, m: &Measurement) -> Result<StepOutput, &'static str> {
        if k == self.0 {
            panic!("injected panic at sample {k}");
        }
        Ok(StepOutput {
            tau: JointVector::zeros(6),
            q_ref: m.q,
            qd_estimate: JointVector::zeros(6),
        })
    }
}

/// Issue 30, item 3: a panic in the controller step unwound past
/// `robot.stop`. Now it is a trip with its reason, and STOP goes out.
#[test]
fn a_panic_in_the_controller_step_is_a_trip_and_stop_goes_out() {
    let mut robot = sim_robot();
    let mut c = PanicAt(40);
    let out = run_session(&mut robot, &settings(100), &mut c, |_| Ok(()), |_, ()| {}).unwrap();
    assert_eq!(
        out.end,
        LoopEnd::Tripped {
            reason: TripReason::Controller {
                what: "its step panicked"
            }
        }
    );
    assert_eq!(out.timing.len(), 40, "every sample before the panic logged");
    assert!(robot.session().is_stopped(), "STOP reached the robot");
    assert!(out.last_state.is_some_and(|s| s.stopped()));
}

/// Issue 26: how fast a run stops is measured against the moment the loop
/// ended (STOP sent right after), not the process's exit after its logs
/// and figures. That moment is on the wall clock (UNIX seconds, so another
/// process can compare it with its own): between the session's start and
/// its return, by the clock the test reads (not the monotonic one, not 0).
#[test]
fn the_loop_records_when_it_stopped_on_the_wall_clock() {
    let unix = || {
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_secs_f64()
    };
    let mut robot = sim_robot();
    let mut c = PanicAt(u64::MAX);
    let before = unix();
    let out = run_session(&mut robot, &settings(50), &mut c, |_| Ok(()), |_, ()| {}).unwrap();
    let after = unix();
    assert_eq!(out.end, LoopEnd::Completed);
    assert!(
        before <= out.stopped_unix_s && out.stopped_unix_s <= after,
        "{before} <= {} <= {after}",
        out.stopped_unix_s
    );
}

/// A panic the session does not catch (here in `install`, after the hold
/// phase) unwinds through the STOP guard: the robot is stopped all the same.
#[test]
fn a_panic_escaping_the_session_still_sends_stop() {
    let mut robot = sim_robot();
    let mut c = PanicAt(u64::MAX);
    let unwound = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        run_session(
            &mut robot,
            &settings(100),
            &mut c,
            |_| Ok(()),
            |_, ()| panic!("injected panic in install"),
        )
    }));
    assert!(unwound.is_err(), "the panic came through");
    assert!(robot.session().is_stopped(), "STOP reached the robot");
}

/// Keeps `room` rows, then refuses: a log writer that fell behind.
struct Refusing {
    room: usize,
    rows: usize,
}

impl TimingSink for Refusing {
    fn record(&mut self, _: &TimingRow) -> Result<(), &'static str> {
        if self.rows == self.room {
            return Err("the log writer fell behind");
        }
        self.rows += 1;
        Ok(())
    }
}

/// Issue 30, items 2 and 4: the records stream out during the session; if
/// they cannot be kept, the session is not run on unrecorded: a trip, with
/// STOP sent.
#[test]
fn records_that_cannot_be_kept_stop_the_session() {
    let mut robot = sim_robot();
    let mut c = PanicAt(u64::MAX);
    let mut sink = Refusing { room: 30, rows: 0 };
    let out = run_session_into(
        &mut robot,
        &settings(100),
        &mut c,
        |_| Ok(()),
        |_, ()| {},
        &mut sink,
    )
    .unwrap();
    assert_eq!(
        out.end,
        LoopEnd::Tripped {
            reason: TripReason::LogWriter {
                what: "the log writer fell behind"
            }
        }
    );
    assert!(out.end.describe().contains("could not be kept"));
    assert!(out.timing.is_empty(), "the sink had the rows");
    assert!(robot.session().is_stopped(), "STOP reached the robot");
}

/// The in-process robot whose link fails on the `at`-th enabled Command.
struct FailingSend {
    robot: SimRobot<DoubleIntegratorPlant>,
    sends: u64,
    at: u64,
}

impl Robot for FailingSend {
    fn connect(&mut self, timeout: Duration) -> Result<State, LinkError> {
        self.robot.connect(timeout)
    }
    fn next_state(&mut self, timeout: Duration) -> Result<Wait, LinkError> {
        self.robot.next_state(timeout)
    }
    fn send(&mut self, cmd: &Command) -> Result<(), LinkError> {
        self.sends += u64::from(cmd.flags & FLAG_ENABLE != 0);
        if self.sends == self.at {
            return Err(std::io::Error::from_raw_os_error(libc::ENETUNREACH).into());
        }
        self.robot.send(cmd)
    }
    fn stop(&mut self, timeout: Duration) -> Result<Option<State>, LinkError> {
        self.robot.stop(timeout)
    }
    fn counters(&self) -> &LinkCounters {
        self.robot.counters()
    }
    fn lock_step(&self) -> bool {
        true
    }
}

/// Issue 30, item 7: a failed send was reported as "no State for 0
/// periods". It is named as what it was, with the OS error, and STOP goes
/// out.
#[test]
fn a_failed_send_is_named_as_such() {
    let mut robot = FailingSend {
        robot: sim_robot(),
        sends: 0,
        at: 30,
    };
    let mut c = PanicAt(u64::MAX);
    let out = run_session(&mut robot, &settings(100), &mut c, |_| Ok(()), |_, ()| {}).unwrap();
    assert_eq!(
        out.end,
        LoopEnd::Tripped {
            reason: TripReason::LinkFailed {
                during: "sending a Command",
                errno: libc::ENETUNREACH
            }
        }
    );
    let said = out.end.describe();
    assert!(
        said.contains("the robot link failed while sending a Command: Network is unreachable"),
        "{said}"
    );
    assert!(!said.contains("no State"), "{said}");
    assert!(out.stop_sent && robot.robot.session().is_stopped());
}

/// Issue 30, item 7: `--rt` kept the loop's thread at SCHED_FIFO 80 while
/// the logs and figures were written after the session. The session hands
/// the thread back to the normal scheduler and its cores before it
/// returns. (Where SCHED_FIFO is not permitted there is nothing to hand
/// back, and the test says so.)
#[test]
fn rt_returns_the_thread_to_the_normal_scheduler_after_the_session() {
    let mut robot = sim_robot();
    let mut c = PanicAt(u64::MAX);
    let mut s = settings(50);
    s.realtime = true;
    let cores = || {
        // SAFETY: a zeroed cpu_set_t filled by the syscall for this thread.
        unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set);
            (0..libc::CPU_SETSIZE as usize)
                .filter(|&i| libc::CPU_ISSET(i, &set))
                .count()
        }
    };
    let before = cores();
    let out = run_session(&mut robot, &s, &mut c, |_| Ok(()), |_, ()| {}).unwrap();
    // SAFETY: plain queries and the undoing of mlockall for this process.
    let (policy, after) = unsafe {
        let p = libc::sched_getscheduler(0);
        libc::munlockall();
        (p, cores())
    };
    assert_eq!(out.end, LoopEnd::Completed);
    let rt = out.realtime.expect("--rt ran");
    if rt.fifo_priority.is_none() {
        eprintln!(
            "SCHED_FIFO not permitted here ({:?}): nothing to hand back",
            rt.warnings
        );
    } else {
        assert_eq!(rt.fifo_priority, Some(RT_PRIORITY));
    }
    assert_eq!(
        policy,
        libc::SCHED_OTHER,
        "the normal scheduler after the session"
    );
    assert_eq!(after, before, "the thread's cores given back");
}

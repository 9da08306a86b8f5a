//! The real-time loop allocates nothing per period: a counting global
//! allocator (per thread) watches the loop's thread between the first and
//! the last controller step, over every robot implementation: in process,
//! UDP, and the Franka link (against a fake FCI).

use std::net::UdpSocket;
use std::path::Path;
use std::time::Duration;

use puma_mpc::hw::franka::{FrankaRobot, FrankaSettings};
use puma_mpc::robot::{load_urdf, Arm, UrdfOptions};

use puma_mpc::hw::realtime::*;
use puma_mpc::hw::safety::*;
use puma_mpc::hw::serve_sim::{serve_sim, FaultSettings, ServeSimSettings};
use puma_mpc::hw::*;
use puma_mpc::robot::JointVector;

/// Runs a session with a ready controller and nothing to prepare.
fn run<C: PeriodController>(
    robot: &mut impl Robot,
    s: &LoopSettings,
    mut c: C,
) -> Result<(LoopOutcome, C), LoopError> {
    run_session(robot, s, &mut c, |_| Ok(()), |_, ()| {}).map(|o| (o, c))
}

fn allocs() -> u64 {
    crate::allocations() as u64
}

/// Records the allocation count at its first step and at each step up to
/// the `samples`-th.
struct Watch {
    first: Option<u64>,
    last: u64,
    n: u64,
    samples: u64,
    joints: usize,
}

impl PeriodController for Watch {
    fn step(&mut self, _k: u64, m: &Measurement) -> Result<StepOutput, &'static str> {
        self.n += 1;
        if self.first.is_none() {
            self.first = Some(allocs());
        }
        if self.n <= self.samples {
            self.last = allocs();
        }
        let n = self.joints;
        Ok(StepOutput {
            tau: JointVector::from_fn(n, |j| 50.0 * (0.2 - m.q[j])),
            q_ref: JointVector::repeat(n, 0.2),
            qd_estimate: JointVector::zeros(n),
        })
    }
}

fn settings(samples: u64) -> LoopSettings {
    joint_settings(samples, 6)
}

fn joint_settings(samples: u64, n: usize) -> LoopSettings {
    LoopSettings {
        period: 0.002,
        samples,
        handshake_timeout: Duration::from_secs(2),
        realtime: false,
        limits: SafetyLimits {
            joint_limits: vec![(-3.0, 3.0); n],
            joint_limit_margin: 0.05,
            velocity_limit: JointVector::repeat(n, 10.0),
            torque_limit: JointVector::repeat(n, 500.0),
            tracking_error_limit: JointVector::repeat(n, 1.0),
            state_timeout_periods: 50,
            not_enabled_periods: 50,
            deadline_budget: 0.9,
            budget_policy: BudgetPolicy::Count,
            lost_periods_limit: 20,
        },
    }
}

fn session() -> SessionSettings {
    SessionSettings {
        period: 0.002,
        // A busy machine must not trip it: this test is about allocation.
        watchdog_periods: 100_000,
        encoder_only: false,
        noise_std: 1e-4,
        seed: 0,
    }
}

fn watch(samples: u64) -> Watch {
    joint_watch(samples, 6)
}

fn joint_watch(samples: u64, joints: usize) -> Watch {
    Watch {
        first: None,
        last: 0,
        n: 0,
        samples,
        joints,
    }
}

#[test]
fn the_loop_does_not_allocate_over_either_robot() {
    let plant = DoubleIntegratorPlant::new(JointVector::repeat(6, 0.1), &[(-3.0, 3.0); 6]);
    let mut robot = SimRobot::new(plant, session());
    let (out, w) = run(&mut robot, &settings(500), watch(500)).unwrap();
    assert_eq!(out.end, LoopEnd::Completed);
    assert_eq!(
        w.last - w.first.unwrap(),
        0,
        "allocations in the in-process loop"
    );

    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let url = format!("udp://{}", socket.local_addr().unwrap());
    let robot_thread = std::thread::spawn(move || {
        let plant = DoubleIntegratorPlant::new(JointVector::repeat(6, 0.1), &[(-3.0, 3.0); 6]);
        let s = ServeSimSettings {
            session: session(),
            max_seconds: Some(20.0),
            faults: FaultSettings {
                drop_state: 0.02,
                dup_state: 0.02,
                garbage_every: 7,
                ..Default::default()
            },
            log: None,
        };
        serve_sim(socket, plant, &s).unwrap()
    });
    let mut robot = UdpRobot::open(&url, 6, protocol::Version::V1).unwrap();
    let (out, w) = run(&mut robot, &settings(500), watch(480)).unwrap();
    robot_thread.join().unwrap();
    assert_eq!(out.end, LoopEnd::Completed);
    assert!(
        out.link.ignored() > 0,
        "the faults exercised the ignore paths"
    );
    assert_eq!(w.last - w.first.unwrap(), 0, "allocations in the UDP loop");
}

/// The Franka link's cycle (a RobotState decoded, τ − g(q) from the
/// Panda's model, the rate limiter and clamp, a RobotCommand encoded and
/// sent) at 1 kHz against the fake FCI: no allocation either.
#[test]
fn the_loop_does_not_allocate_over_the_franka_link() {
    let fake = crate::fake_fci::start(crate::fake_fci::Script::default());
    let settings = FrankaSettings {
        torque_rate_limit: 1000.0,
        effort_limit: [87.0; 7],
    };
    let (mut robot, _urdf) = FrankaRobot::open(&fake.url, false, settings).unwrap();
    let opts = UrdfOptions {
        tip: Some("panda_hand".into()),
        ..Default::default()
    };
    let panda =
        Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).join("data/robots/panda.urdf");
    robot.set_model(Arm::from(load_urdf(&panda, &opts).unwrap().chain));
    let mut s = joint_settings(500, 7);
    s.period = 0.001;
    let (out, w) = run(&mut robot, &s, joint_watch(480, 7)).unwrap();
    assert_eq!(out.end, LoopEnd::Completed, "{out:?}");
    assert!(w.n >= 480, "the loop ran {} steps", w.n);
    assert_eq!(
        w.last - w.first.unwrap(),
        0,
        "allocations in the Franka loop"
    );
}

#[test]
fn the_counter_does_see_an_allocation_in_the_loop() {
    // Each Box is one allocation, which is the point.
    #[allow(clippy::vec_box)]
    struct Leaky(Watch, Vec<Box<u8>>);
    impl PeriodController for Leaky {
        fn step(&mut self, k: u64, m: &Measurement) -> Result<StepOutput, &'static str> {
            self.1.push(Box::new(1));
            self.0.step(k, m)
        }
    }
    let plant = DoubleIntegratorPlant::new(JointVector::repeat(6, 0.1), &[(-3.0, 3.0); 6]);
    let mut robot = SimRobot::new(plant, session());
    let (_, l) = run(
        &mut robot,
        &settings(50),
        Leaky(watch(50), Vec::with_capacity(64)),
    )
    .unwrap();
    assert_eq!(l.0.last - l.0.first.unwrap(), 49);
}

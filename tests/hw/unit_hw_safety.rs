//! The unit tests of `puma_mpc::hw::safety`, moved out of
//! `src/hw/safety.rs` so that `cargo test` compiles the library once.

use puma_mpc::hw::protocol::STATUS_ENABLED;
use puma_mpc::hw::protocol::STATUS_STOPPED;
use puma_mpc::hw::safety::*;
use puma_mpc::robot::JointVector;

fn limits() -> SafetyLimits {
    SafetyLimits {
        joint_limits: vec![(-1.0, 1.0); 6],
        joint_limit_margin: 0.05,
        velocity_limit: JointVector::from([3.0; 6]),
        torque_limit: JointVector::from([97.6, 186.4, 89.4, 24.2, 20.1, 21.3]),
        tracking_error_limit: JointVector::from([0.2; 6]),
        state_timeout_periods: 5,
        not_enabled_periods: 3,
        deadline_budget: 0.8,
        budget_policy: BudgetPolicy::StopAfter(2),
        lost_periods_limit: 20,
    }
}

#[test]
fn unanswered_periods_are_bounded_over_the_window_however_spread() {
    // One period in two lost: the 21st loss within 100 periods trips.
    let mut m = SafetyMonitor::new(limits());
    let mut tripped = None;
    for i in 0..100 {
        if let Err(r) = m.check_unanswered(1) {
            tripped = Some((i, r));
            break;
        }
    }
    assert_eq!(
        tripped,
        Some((
            20,
            TripReason::LostPeriods {
                lost: 21,
                window: 100,
                limit: 20
            }
        ))
    );
    assert_eq!(m.unanswered(), 21);
    // Five lost every 100 periods (5 %) never trips, whatever the run's
    // length; 20 at once passes, 21 at once does not.
    let mut m = SafetyMonitor::new(limits());
    for i in 0..10_000u64 {
        let skipped = u64::from(i % 95 == 0) * 5;
        assert_eq!(m.check_unanswered(skipped), Ok(()), "period {i}");
    }
    let mut m = SafetyMonitor::new(limits());
    assert_eq!(m.check_unanswered(20), Ok(()));
    let mut m = SafetyMonitor::new(limits());
    assert!(m.check_unanswered(21).is_err());
    // A jump beyond the window fills it, but for the period answered.
    let mut m = SafetyMonitor::new(limits());
    assert!(matches!(
        m.check_unanswered(1_000_000),
        Err(TripReason::LostPeriods { lost: 99, .. })
    ));
}

#[test]
fn a_torque_over_its_joints_limit_or_not_finite_trips_and_names_the_joint() {
    let m = SafetyMonitor::new(limits());
    assert_eq!(m.check_torque(&[97.6, -186.4, 0.0, 24.2, 0.0, 0.0]), Ok(()));
    let over = m.check_torque(&[0.0, 0.0, -89.5, 0.0, 0.0, 0.0]);
    assert_eq!(
        over,
        Err(TripReason::Torque {
            joint: 3,
            tau: -89.5,
            limit: 89.4
        })
    );
    assert!(over
        .unwrap_err()
        .to_string()
        .contains("joint 3 torque command -89.50"));
    assert_eq!(
        m.check_torque(&[0.0, 0.0, 0.0, 0.0, f64::NAN, 0.0]),
        Err(TripReason::NonFiniteTorque { joint: 5 })
    );
}

#[test]
fn the_joint_limit_trips_at_the_margin_not_at_the_limit() {
    let m = SafetyMonitor::new(limits());
    assert_eq!(m.check_position(&[0.94; 6]), Ok(()));
    let mut q = [0.0; 6];
    q[1] = 0.96;
    assert!(matches!(
        m.check_position(&q),
        Err(TripReason::JointLimit { joint: 2, .. })
    ));
    q[1] = -0.96;
    assert!(matches!(
        m.check_position(&q),
        Err(TripReason::JointLimit { joint: 2, limit, .. }) if limit == -1.0
    ));
}

#[test]
fn velocity_and_tracking_error_trip_above_their_limits_and_a_nan_error_trips() {
    let m = SafetyMonitor::new(limits());
    assert_eq!(m.check_velocity(&[3.0, -3.0, 0.0, 0.0, 0.0, 0.0]), Ok(()));
    assert!(matches!(
        m.check_velocity(&[0.0, 0.0, 0.0, -3.1, 0.0, 0.0]),
        Err(TripReason::Velocity { joint: 4, .. })
    ));
    let q = [0.0; 6];
    assert_eq!(m.check_tracking(&[0.2; 6], &q), Ok(()));
    let mut r = [0.0; 6];
    r[5] = f64::NAN;
    assert!(matches!(
        m.check_tracking(&r, &q),
        Err(TripReason::TrackingError { joint: 6, .. })
    ));
}

#[test]
fn overruns_stop_only_when_consecutive_and_a_missing_enable_is_counted() {
    let mut m = SafetyMonitor::new(limits());
    // Budget 0.8 · 1 ms = 800 µs; two in a row stop.
    assert_eq!(m.check_budget(900.0, 1e-3), Ok(()));
    assert_eq!(m.check_budget(100.0, 1e-3), Ok(()));
    assert_eq!(m.check_budget(900.0, 1e-3), Ok(()));
    assert!(matches!(
        m.check_budget(900.0, 1e-3),
        Err(TripReason::DeadlineBudget { in_a_row: 2, .. })
    ));
    assert_eq!(m.overruns(), 3);

    let mut m = SafetyMonitor::new(limits());
    assert_eq!(m.check_status(1, 0, true), Ok(()));
    assert_eq!(m.check_status(2, 0, true), Ok(()));
    assert_eq!(m.check_status(3, STATUS_ENABLED, true), Ok(()));
    assert_eq!(m.check_status(4, 0, true), Ok(()));
    assert_eq!(m.check_status(5, 0, true), Ok(()));
    assert_eq!(
        m.check_status(6, 0, true),
        Err(TripReason::RobotNotEnabled { periods: 3 })
    );
    assert_eq!(
        m.check_status(7, STATUS_STOPPED, false),
        Err(TripReason::RobotStopped { seq: 7 })
    );
}

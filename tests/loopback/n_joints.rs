//! The controller, the plant and the robot link in n joints (issue 15):
//! - the condensed prediction of n decoupled joints is n copies of the
//!   one-joint prediction, interleaved (an independent structural check of
//!   the n-joint Ψ, Θ, H);
//! - the Panda (7 joints) tracks its reference through `simulate` with
//!   RMS ≤ 5 mrad per joint at h = 10 ms, its run writes seven columns per
//!   quantity, and its `config.toml` reproduces the run;
//! - `run-hw` against `serve-sim` with the Panda over protocol v2 tracks as
//!   `simulate` does;
//! - protocol v2: lengths, header, round trips for n = 1, 7, 12, and the
//!   errors of a bad joint count; a session speaks its hello's version and
//!   refuses a hello for another number of joints;
//! - the one-line errors of an n-joint run that does not fit its arm.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use puma_mpc::control::discretise::tracking_error_model;
use puma_mpc::control::{AugmentedModel, CondensedPrediction};
use puma_mpc::hw::plant::DoubleIntegratorPlant;
use puma_mpc::hw::protocol::{Command as Cmd, DecodeError, State, Version, MAX_COMMAND_LEN};
use puma_mpc::hw::session::{RobotSession, SessionSettings};
use puma_mpc::robot::JointVector;
use serde_json::Value;

use crate::served;
use served::Served;

const EXE: &str = env!("CARGO_BIN_EXE_puma-mpc");

fn root(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

fn puma(args: &[&str]) -> Output {
    Command::new(EXE)
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("binary runs")
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn rms(summary: &Value) -> Vec<f64> {
    summary["rms_error"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect()
}

/// With decoupled joints, H of n joints with weights (ywt_j, uwt_j) is the
/// one-joint H of (ywt_j, uwt_j) on the rows and columns of joint j
/// (moves interleaved, `θ[n·i + j]`) and zero across joints; the same holds
/// for Θ. The one-joint matrices come from a separate n = 1 model, so this
/// checks the n-joint indexing against an independent construction.
#[test]
fn the_prediction_of_n_joints_is_n_interleaved_one_joint_predictions() {
    let (h, p, m) = (0.01, 40, 4);
    for n in [2, 7, 12] {
        let ywt: Vec<f64> = (0..n).map(|j| 20.0 + 7.0 * j as f64).collect();
        let uwt: Vec<f64> = (0..n).map(|j| 60.0 - 3.0 * j as f64).collect();
        let model = AugmentedModel::from_discrete(&tracking_error_model(h, n).unwrap());
        assert_eq!(model.states(), 3 * n);
        let pred = CondensedPrediction::new(&model, p, m, &ywt, &uwt).unwrap();
        let one = AugmentedModel::from_discrete(&tracking_error_model(h, 1).unwrap());
        let hess = pred.hessian();
        let theta = pred.theta();
        assert_eq!((hess.nrows(), hess.ncols()), (n * m, n * m));
        for j in 0..n {
            let single = CondensedPrediction::new(&one, p, m, &ywt[j..=j], &uwt[j..=j]).unwrap();
            let (h1, t1) = (single.hessian(), single.theta());
            for i in 0..m {
                for k in 0..m {
                    for l in 0..n {
                        let got = hess[(n * i + j, n * k + l)];
                        let want = if l == j { h1[(i, k)] } else { 0.0 };
                        // The same sums up to the blocking of the products:
                        // a few ulps of entries ~1e2.
                        assert!(
                            (got - want).abs() <= 1e-12 * want.abs().max(1.0),
                            "n = {n}: H[{}, {}] = {got}, want {want}",
                            n * i + j,
                            n * k + l
                        );
                    }
                }
            }
            for r in 0..p {
                for i in 0..m {
                    // The Markov parameters come from products of 3n × 3n
                    // matrices, blocked differently for each n: ulps.
                    let (got, want) = (theta[(n * r + j, n * i + j)], t1[(r, i)]);
                    assert!(
                        (got - want).abs() <= 1e-12 * want.abs().max(1e-3),
                        "n = {n}: Θ[{r}, {i}] = {got}, want {want}"
                    );
                    for l in (0..n).filter(|&l| l != j) {
                        assert_eq!(theta[(n * r + j, n * i + l)], 0.0, "n = {n}: coupled Θ");
                    }
                }
            }
        }
    }
}

/// The acceptance run: `simulate --config experiments/panda.toml`.
#[test]
fn the_panda_tracks_its_reference_and_its_config_reproduces_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("panda");
    let o = puma(&[
        "simulate",
        "--config",
        "experiments/panda.toml",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary = json(&out.join("summary.json"));
    let e = rms(&summary);
    assert_eq!(e.len(), 7);
    for (j, v) in e.iter().enumerate() {
        assert!(*v > 1e-5 && *v <= 5e-3, "joint {}: rms {v} rad", j + 1);
    }
    let header = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let header = header.lines().next().unwrap();
    for col in ["qref7", "q7", "e7", "u7", "tau7"] {
        assert!(header.split(',').any(|c| c == col), "{col} in {header}");
    }
    assert!(!header.split(',').any(|c| c == "q8"));
    for fig in ["tracking.png", "errors.png", "effort.png"] {
        assert!(out.join(fig).is_file(), "{fig}");
    }
    // The written configuration (with the URDF's hash) runs the same loop.
    let again = dir.path().join("again");
    let o = puma(&[
        "simulate",
        "--config",
        out.join("config.toml").to_str().unwrap(),
        "--out",
        again.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(rms(&json(&again.join("summary.json"))), e);
}

/// `run-hw` against `serve-sim` simulating the Panda, over UDP: the hello
/// and the States are version 2 (seven joints), and the loop tracks as in
/// `simulate` (the same bound; the exact numbers depend on which commands
/// the machine's scheduler let arrive in time).
#[test]
fn run_hw_drives_a_served_panda_over_protocol_v2() {
    let q0 = "0,-0.785,0,-2.356,0,1.571,0.785";
    let served = Served::start(
        "60",
        &[
            "--robot",
            "data/robots/panda.urdf",
            "--tip",
            "panda_hand",
            &format!("--q0={q0}"),
        ],
    );
    let addr = served.addr.clone();

    let dir = tempfile::tempdir().unwrap();
    // A busy machine must not look like a silent robot or a slow controller.
    let cfg = dir.path().join("panda.toml");
    let text = std::fs::read_to_string(root("experiments/panda.toml")).unwrap();
    std::fs::write(
        &cfg,
        text.replace("data/", &format!("{}/data/", env!("CARGO_MANIFEST_DIR")))
            + "\n[safety]\nstate_timeout_periods = 100\noverruns_to_stop = 0\n",
    )
    .unwrap();
    let out = dir.path().join("hw");
    let o = Command::new(EXE)
        .args(["run-hw", "--robot", &format!("udp://{addr}"), "--config"])
        .arg(&cfg)
        .args(["--duration", "4", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary = json(&out.join("summary.json"));
    let e = rms(&summary);
    assert_eq!(e.len(), 7);
    for (j, v) in e.iter().enumerate() {
        assert!(*v > 1e-5 && *v <= 5e-3, "joint {}: rms {v} rad", j + 1);
    }
    let (_, robot) = served.finish();
    assert_eq!(robot["malformed"], 0, "{robot}");
    assert!(robot["commands_on_time"].as_u64().unwrap() > 300, "{robot}");
}

fn vector(n: usize, scale: f64) -> JointVector {
    JointVector::from_fn(n, |j| scale * (j as f64 + 0.25).sin())
}

#[test]
fn protocol_v2_frames_carry_n_joints_with_the_count_in_the_header() {
    for n in [1, 6, 7, 12] {
        let cmd = Cmd {
            flags: 0b11,
            seq: 0x0102_0304_0506_0708,
            tau: vector(n, 40.0),
        };
        let f = cmd.encode(Version::V2);
        assert_eq!(f.len(), 24 + 8 * n);
        assert_eq!(&f[0..4], b"PMC2");
        assert_eq!(u32::from_le_bytes(f[16..20].try_into().unwrap()), n as u32);
        assert_eq!(&f[20..24], &[0; 4], "reserved");
        assert_eq!(
            f64::from_le_bytes(f[24..32].try_into().unwrap()),
            cmd.tau[0]
        );
        assert_eq!(Cmd::decode(&f).unwrap(), cmd);
        assert_eq!(Version::of_command(&f), Some(Version::V2));

        let state = State {
            status: 5,
            seq: 42,
            t: 0.41,
            q: vector(n, 1.0),
            qd: vector(n, -2.0),
        };
        let f = state.encode(Version::V2);
        assert_eq!(f.len(), 32 + 16 * n);
        assert_eq!(&f[0..4], b"PMS2");
        assert_eq!(u32::from_le_bytes(f[24..28].try_into().unwrap()), n as u32);
        let qd0 = 32 + 8 * n;
        assert_eq!(
            f64::from_le_bytes(f[qd0..qd0 + 8].try_into().unwrap()),
            state.qd[0]
        );
        assert_eq!(State::decode(&f).unwrap(), state);
    }
    // Version 1 is the six-joint frame it always was.
    let six = Cmd {
        flags: 1,
        seq: 3,
        tau: vector(6, 1.0),
    };
    assert_eq!(six.encode(Version::V1).len(), 64);
    assert_eq!(&six.encode(Version::V1)[0..4], b"PMC1");
    assert_eq!(Cmd::decode(&six.encode(Version::V1)).unwrap(), six);
}

#[test]
fn a_bad_joint_count_or_a_size_that_does_not_match_it_is_malformed() {
    let mut f = [0u8; MAX_COMMAND_LEN];
    f[0..4].copy_from_slice(b"PMC2");
    for bad in [0u32, 13, u32::MAX] {
        f[16..20].copy_from_slice(&bad.to_le_bytes());
        assert_eq!(
            Cmd::decode(&f[..24 + 8 * 7]),
            Err(DecodeError::BadJointCount { got: bad })
        );
    }
    let seven = Cmd {
        flags: 0,
        seq: 1,
        tau: vector(7, 1.0),
    }
    .encode(Version::V2);
    assert_eq!(
        Cmd::decode(&seven[..seven.len() - 8]),
        Err(DecodeError::WrongSize {
            expected: 80,
            got: 72
        })
    );
    // Too short to hold the count.
    assert!(matches!(
        Cmd::decode(&seven[..18]),
        Err(DecodeError::WrongSize { .. })
    ));
}

#[test]
#[should_panic(expected = "cannot carry 7 joints")]
fn version_1_cannot_be_asked_to_carry_seven_joints() {
    let _ = Cmd::hello(7).encode(Version::V1);
}

fn session(n: usize) -> RobotSession<DoubleIntegratorPlant> {
    let plant = DoubleIntegratorPlant::new(JointVector::zeros(n), &vec![(-3.0, 3.0); n]);
    RobotSession::new(
        plant,
        SessionSettings {
            period: 0.01,
            watchdog_periods: 5,
            encoder_only: false,
            noise_std: 0.0,
            seed: 0,
        },
    )
}

#[test]
fn a_session_speaks_its_hellos_version_and_refuses_another_joint_count() {
    // A seven-joint robot: a v1 (six-joint) hello is refused by name.
    let mut s = session(7);
    assert_eq!(
        s.register(&Cmd::hello(6).encode(Version::V1)),
        Err(DecodeError::JointMismatch {
            expected: 7,
            got: 6
        })
    );
    assert_eq!(
        s.register(&Cmd::hello(8).encode(Version::V2)),
        Err(DecodeError::JointMismatch {
            expected: 7,
            got: 8
        })
    );
    s.register(&Cmd::hello(7).encode(Version::V2)).unwrap();
    assert_eq!(s.version(), Version::V2);
    let state = s.begin_period();
    assert_eq!(state.q.len(), 7);
    let answer = Cmd {
        flags: 1,
        seq: state.seq,
        tau: vector(7, 0.5),
    };
    assert_eq!(
        s.on_controller_datagram(&answer.encode(Version::V2)),
        puma_mpc::hw::session::CommandOutcome::OnTime
    );

    // A six-joint robot takes either version and answers in the hello's.
    for v in [Version::V1, Version::V2] {
        let mut s = session(6);
        s.register(&Cmd::hello(6).encode(v)).unwrap();
        assert_eq!(s.version(), v);
    }
}

fn user_error(args: &[&str]) -> String {
    let out = puma(args);
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(2), "stderr: {err}");
    assert_eq!(err.lines().count(), 1, "not one line: {err:?}");
    err
}

#[test]
fn an_n_joint_run_that_does_not_fit_its_arm_is_a_one_line_error() {
    let dir = tempfile::tempdir().unwrap();
    // A seven-joint reference for the six-joint PUMA 560.
    let e = user_error(&[
        "simulate",
        "--ref",
        "data/panda_steps.csv",
        "--out",
        dir.path().join("a").to_str().unwrap(),
    ]);
    assert!(e.contains("q7") && e.contains("6 joints"), "{e}");
    // Per-joint values for another number of joints, named by field.
    let cfg = dir.path().join("c.toml");
    std::fs::write(
        &cfg,
        format!(
            "[reference]\nfile = \"{}\"\n[constraints]\nu_max = [1, 2, 3]\n",
            root("data/steps.csv").display()
        ),
    )
    .unwrap();
    let e = user_error(&[
        "simulate",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        dir.path().join("b").to_str().unwrap(),
    ]);
    assert!(e.contains("constraints.u_max") && e.contains("3"), "{e}");
    // Protocol v1 cannot carry the Panda.
    let e = user_error(&[
        "run-hw",
        "--robot",
        "udp://127.0.0.1:9",
        "--config",
        "experiments/panda.toml",
        "--protocol",
        "v1",
        "--out",
        dir.path().join("c").to_str().unwrap(),
    ]);
    assert!(e.contains("v1") && e.contains("7"), "{e}");
    assert!(!dir.path().join("c").exists(), "nothing written");
}

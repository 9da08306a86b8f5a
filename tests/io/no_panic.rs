//! No input makes the parsers panic, and every rejection is one line that
//! names its place: property tests of the reference CSV reader, the TOML
//! configuration, the tune grid file, the scenario file, the URDF loader
//! and the UDP decoder, each on 10 000
//! generated inputs: random bytes, random text, and mutations of valid
//! inputs (the shipped `data/steps.csv`, `experiments/paper.toml`,
//! `experiments/tune-paper.toml`, `data/robots/panda.urdf`, encoded packets).
//!
//! A panic inside a case is caught by proptest and reported as a failure
//! with the (shrunk) input. Every accepted input is also used the way the
//! program uses it next (the reference evaluated and sampled, the
//! configuration checked and written back, the grid's points prepared as
//! `tune` prepares them, the packet re-encoded), so a panic further on
//! counts too.

use std::path::{Path, PathBuf};

use proptest::prelude::*;
use proptest::test_runner::Config as ProptestConfig;
use puma_mpc::config::{self, EffectiveConfig, ReferenceConfig};
use puma_mpc::experiments::grid::Grid;
use puma_mpc::experiments::scenarios::ScenarioSet;
use puma_mpc::experiments::tune::{PointError, PointEvaluator};
use puma_mpc::experiments::tune_points::SimulationPoints;
use puma_mpc::hw::protocol::{Command, State, Version};
use puma_mpc::reference::Reference;
use puma_mpc::robot::{urdf_from_str, Arm, JointVector, UrdfOptions};

/// Generated cases per parser.
const CASES: u32 = 10_000;

fn repo(path: &str) -> PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).join(path)
}

fn shipped(path: &str) -> Vec<u8> {
    std::fs::read(repo(path)).unwrap()
}

/// Pieces that parsers treat specially: separators, quotes, numbers at and
/// beyond the edges of f64 and the integers, non-finite spellings, control
/// characters, and the keys and headers of the files being mutated.
const TOKENS: &[&str] = &[
    "",
    ",",
    "\n",
    "\r\n",
    "\r",
    "\"",
    "'",
    "\"\"\"",
    "=",
    "[",
    "]",
    "[[",
    "{",
    "}",
    "#",
    ".",
    "-",
    "+",
    " ",
    "\t",
    "\0",
    "\u{feff}",
    "é",
    "\\",
    "\\n",
    "\"a\nb\"",
    "0",
    "1",
    "-1",
    "0.0",
    "-0.0",
    "1e308",
    "1e309",
    "-1e309",
    "1e-320",
    "1e-300",
    "nan",
    "NaN",
    "inf",
    "-inf",
    "+inf",
    "18446744073709551616",
    "9223372036854775807",
    "-9223372036854775808",
    "4294967296",
    "1000000000000",
    "t",
    "q1",
    "q6",
    "qd1",
    "qdd6",
    "note",
    "true",
    "false",
    "[run]",
    "[mpc]",
    "[constraints]",
    "[torque]",
    "[noise]",
    "[kalman]",
    "[disturbance]",
    "[saturation]",
    "[base]",
    "[objective]",
    "[[axis]]",
    "h = ",
    "p = ",
    "m = ",
    "duration = ",
    "plant_step = ",
    "enabled = true",
    "base = ",
    "field = ",
    "values = ",
    "linspace = ",
    "logspace = ",
    "metric = ",
    "weights = { rms_error = 1.0 }",
    "mpc.p",
    "mpc.uwt",
    "run.h",
    "\"a\\nb\"",
    "[1, 2, 3]",
    "[0, 1, 1000000000000]",
    "[1e-300, 1e300, 3]",
    "[]",
];

/// Values that keep a `key = value` line valid TOML but sit at or beyond
/// the edges of what a field takes (zero, negative, huge, tiny, too many
/// samples, integers past u32/u64, other variants).
const VALUES: &[&str] = &[
    "0",
    "-1",
    "1",
    "0.0",
    "-0.5",
    "1e-300",
    "1e300",
    "1e20",
    "100000000",
    "4294967295",
    "18446744073709551615",
    "9223372036854775807",
    "nan",
    "inf",
    "-inf",
    "true",
    "\"\"",
    "\"hard\"",
    "\"held-state\"",
    "\"none\"",
    "\"mpc.p\"",
    "\"../data/steps.csv\"",
    "[]",
    "[0, 0, 0, 0, 0, 0]",
    "[-1, -1, -1, -1, -1, -1]",
    "[1e300, 1e300, 1e300, 1e300, 1e300, 1e300]",
    "[1e-300, 1e-300, 1e-300, 1e-300, 1e-300, 1e-300]",
    "[1, 2]",
    "[1, 1, 0]",
    "[1e-300, 1e300, 1000000]",
    "[0, 1, 100000000000]",
    "{}",
];

/// One edit: where (any position, taken modulo the length), what (insert,
/// delete, replace, or set a value), which token, how many bytes.
type Edit = (usize, u8, usize, u8);

fn edits() -> impl Strategy<Value = Vec<Edit>> {
    prop::collection::vec((any::<usize>(), 0u8..4, any::<usize>(), 1u8..16), 1..8)
}

/// `base` with `edits` applied in order: insert a token, delete up to `n`
/// bytes, replace up to `n` bytes by a token, or replace the value of the
/// next `key = value` line by one of [`VALUES`].
fn mutate(base: &[u8], edits: &[Edit]) -> Vec<u8> {
    let mut v = base.to_vec();
    for &(pos, kind, pick, n) in edits {
        let at = pos % (v.len() + 1);
        let end = (at + n as usize).min(v.len());
        let token = TOKENS[pick % TOKENS.len()].as_bytes();
        match kind {
            0 => {
                v.splice(at..at, token.iter().copied());
            }
            1 => {
                v.drain(at..end);
            }
            2 => {
                v.splice(at..end, token.iter().copied());
            }
            _ => {
                let Some(eq) = v[at..].iter().position(|&b| b == b'=').map(|i| at + i + 1) else {
                    continue;
                };
                let eol = v[eq..]
                    .iter()
                    .position(|&b| b == b'\n')
                    .map_or(v.len(), |i| eq + i);
                let value = format!(" {}", VALUES[pick % VALUES.len()]);
                v.splice(eq..eol, value.bytes());
            }
        }
    }
    v
}

/// Random bytes, random text, or a mutation of `base` (twice as likely).
fn inputs(base: Vec<u8>) -> impl Strategy<Value = Vec<u8>> {
    prop_oneof![
        1 => prop::collection::vec(any::<u8>(), 0..512),
        1 => any::<String>().prop_map(String::into_bytes),
        2 => edits().prop_map(move |e| mutate(&base, &e)),
    ]
}

/// A datagram's rejection names what failed: its size, its magic, its
/// joint count (version 2) or a field.
fn assert_decode_error(message: &str) -> Result<(), TestCaseError> {
    assert_one_line(message, "")?;
    prop_assert!(
        ["datagram of ", "bad magic ", "non-finite ", "joint count "]
            .iter()
            .any(|p| message.starts_with(p)),
        "{message:?}"
    );
    Ok(())
}

/// A rejection as the user sees it: one line, starting with `place`.
fn assert_one_line(message: &str, place: &str) -> Result<(), TestCaseError> {
    prop_assert!(
        !message.contains('\n') && !message.contains('\r'),
        "multi-line error: {message:?}"
    );
    prop_assert!(
        message.starts_with(place),
        "error does not name {place}: {message:?}"
    );
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: CASES,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn the_reference_reader_never_panics_and_rejects_in_one_line(
        bytes in inputs(shipped("data/steps.csv"))
    ) {
        let limits = Arm::puma560().joint_limits();
        match Reference::from_csv_bytes(&bytes, "r.csv", &limits, &ReferenceConfig::default()) {
            Err(e) => assert_one_line(&e.to_string(), "r.csv")?,
            Ok(r) => {
                // What a run does next: evaluate and sample it.
                let end = r.end_time();
                prop_assert!(end.is_finite() && end > 0.0);
                for t in [0.0, 0.5 * end, end, 2.0 * end + 1.0] {
                    let p = r.eval(t);
                    prop_assert!(p.q.iter().all(|v| v.is_finite()), "q_d({t}) = {:?}", p.q);
                }
                let s = r.sample(0.01, 64);
                if let Err(e) = s.check_limits(&limits, "r.csv") {
                    assert_one_line(&e.to_string(), "r.csv")?;
                }
            }
        }
    }

    #[test]
    fn the_configuration_never_panics_and_rejects_in_one_line(
        bytes in inputs(shipped("experiments/paper.toml"))
    ) {
        let text = String::from_utf8_lossy(&bytes);
        match config::parse(&text, "c.toml") {
            Err(e) => assert_one_line(&e.to_string(), "c.toml")?,
            Ok(c) => match EffectiveConfig::new(c, 10.0, "c.toml") {
                Err(e) => assert_one_line(&e.to_string(), "c.toml")?,
                Ok(effective) => {
                    prop_assert!(effective.n_samples() >= 1);
                    // The written-back configuration reads back as itself.
                    let back = config::parse(&effective.to_toml(), "back.toml");
                    prop_assert!(back.as_ref().is_ok_and(|b| b == effective.config()),
                        "{back:?}");
                }
            },
        }
    }

    #[test]
    fn the_tune_grid_never_panics_and_rejects_in_one_line(
        bytes in inputs(shipped("experiments/tune-paper.toml"))
    ) {
        let text = String::from_utf8_lossy(&bytes);
        // Relative `base` paths resolve in experiments/ (paper.toml).
        match Grid::from_str(&text, Path::new("g.toml"), &repo("experiments")) {
            Err(e) => {
                let msg = e.to_string();
                prop_assert!(!msg.contains('\n') && !msg.contains('\r'), "multi-line: {msg:?}");
                // The grid file, or the base file it names.
                prop_assert!(msg.starts_with("g.toml") || msg.contains("experiments"), "{msg:?}");
            }
            Ok(grid) => {
                // The first and last points, prepared as `tune` prepares
                // them (on the shipped reference, whatever the file says).
                let eval = SimulationPoints {
                    reference_file: Some(repo("data/steps.csv")),
                    ref_extra_columns: None,
                    origin: "g.toml".into(),
                    scenarios: None,
                };
                let n = grid.len();
                for index in [0, n.saturating_sub(1)].into_iter().filter(|&i| i < n) {
                    match grid.point(index) {
                        Err(e) => assert_one_line(&e, "`")?,
                        Ok(point) => {
                            if let Err(PointError::Invalid(msg) | PointError::Fatal(msg)) =
                                eval.prepare(&point.config)
                            {
                                prop_assert!(!msg.contains('\n'), "multi-line: {msg:?}");
                                prop_assert!(msg.starts_with("g.toml"), "{msg:?}");
                            }
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn the_scenario_file_never_panics_and_rejects_in_one_line(
        bytes in inputs(shipped("experiments/scenarios/lab.toml"))
    ) {
        let text = String::from_utf8_lossy(&bytes);
        // Parsing applies and validates every scenario on the defaults
        // already, as a run does before it starts.
        if let Err(e) = ScenarioSet::parse(&text, "s.toml") {
            assert_one_line(&e.to_string(), "s.toml")?;
        }
    }

    #[test]
    fn the_urdf_loader_never_panics_and_rejects_in_one_line(
        bytes in inputs(shipped("data/robots/panda.urdf"))
    ) {
        let text = String::from_utf8_lossy(&bytes);
        let opts = UrdfOptions {
            tip: Some("panda_hand".into()),
            ..UrdfOptions::default()
        };
        match urdf_from_str(&text, "arm.urdf", &opts) {
            // An accepted arm is used: its dynamics at rest.
            Ok(loaded) => {
                let n = loaded.chain.dof();
                let mut g = vec![0.0; n];
                loaded.chain.gravity_into(&vec![0.0; n], &mut g);
            }
            Err(e) => assert_one_line(&e.to_string(), "arm.urdf: ")?,
        }
    }

    #[test]
    fn the_udp_decoder_never_panics_and_rejects_in_one_line(
        bytes in prop_oneof![
            1 => prop::collection::vec(any::<u8>(), 0..256),
            1 => (any::<u64>(), any::<u32>(), prop::array::uniform6(any::<f64>()))
                .prop_map(|(seq, flags, tau)| {
                    Command { flags, seq, tau: tau.into() }.encode(Version::V1).to_vec()
                }),
            1 => (any::<u64>(), any::<u32>(), any::<f64>(),
                  prop::array::uniform6(any::<f64>()), prop::array::uniform6(any::<f64>()))
                .prop_map(|(seq, status, t, q, qd)| {
                    State { status, seq, t, q: q.into(), qd: qd.into() }.encode(Version::V1).to_vec()
                }),
            2 => (prop::bool::ANY, edits(), prop::collection::vec((any::<usize>(), any::<u8>()), 0..4))
                .prop_map(|(command, e, flips)| {
                    let valid = if command {
                        Command { flags: 1, seq: 7, tau: JointVector::repeat(6, 1.5) }
                            .encode(Version::V1)
                            .to_vec()
                    } else {
                        State {
                            status: 1,
                            seq: 7,
                            t: 0.07,
                            q: JointVector::repeat(6, 0.1),
                            qd: JointVector::repeat(6, f64::NAN),
                        }
                        .encode(Version::V1)
                        .to_vec()
                    };
                    // Byte flips keep the size; token edits change it.
                    let mut v = if e.len() % 2 == 0 { valid } else { mutate(&valid, &e) };
                    let len = v.len();
                    for (at, b) in flips {
                        if len > 0 {
                            v[at % len] ^= b;
                        }
                    }
                    v
                }),
        ]
    ) {
        match Command::decode(&bytes) {
            Err(e) => assert_decode_error(&e.to_string())?,
            Ok(c) => {
                // The datagram's own version (its magic), and its length.
                let v = Version::of_command(&bytes).unwrap();
                prop_assert_eq!(bytes.len(), v.command_len(c.tau.len()));
                prop_assert!(c.tau.iter().all(|v| v.is_finite()));
                prop_assert_eq!(c.encode(v).to_vec(), bytes.clone());
            }
        }
        if let Ok(c) = Command::decode_frame(&bytes) {
            let v = Version::of_command(&bytes).unwrap();
            prop_assert_eq!(c.encode(v).to_vec(), bytes.clone());
        }
        match State::decode(&bytes) {
            Err(e) => assert_decode_error(&e.to_string())?,
            Ok(s) => {
                let v = Version::of_state(&bytes).unwrap();
                prop_assert_eq!(bytes.len(), v.state_len(s.q.len()));
                prop_assert!(s.t.is_finite() && s.q.iter().all(|v| v.is_finite()));
                prop_assert!(s.qd.iter().all(|v| !v.is_infinite()));
                prop_assert_eq!(s.encode(v).to_vec(), bytes);
            }
        }
    }
}

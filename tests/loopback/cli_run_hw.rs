//! `run-hw` against `serve-sim`, both as processes started here on a free
//! loopback port, every one bounded (`--duration`, `--max-seconds`, killed
//! on drop): the acceptance runs at h = 10 ms (paper tuning) and h = 1 ms
//! (p = 1500), and the fault tests with the counts checked on both sides.
//!
//! Wall-clock tests on a machine that may be busy: they assert counts and
//! correctness. Tracking is held to 2× the RMS error of `simulate` (same
//! configuration, same plant) when neither side missed a deadline — the
//! idle-machine claim — and otherwise only to staying on track, with a note.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

use serde_json::Value;

use crate::served;
use served::Served;

const EXE: &str = env!("CARGO_BIN_EXE_puma-mpc");

/// Best effort: SCHED_FIFO for a child (as `--rt` does for run-hw); a
/// machine that does not permit it runs the test on the normal scheduler.
fn raise_priority(pid: i32) {
    let p = libc::sched_param { sched_priority: 70 };
    // SAFETY: a syscall on our own child's pid with a valid parameter.
    unsafe { libc::sched_setscheduler(pid, libc::SCHED_FIFO, &p) };
}

/// serve-sim on a free port, at real-time priority where permitted: the
/// process and its address.
fn serve(extra: &[&str]) -> (Served, String) {
    let served = Served::start("40", extra);
    raise_priority(served.pid());
    let addr = served.addr.clone();
    (served, addr)
}

/// A configuration: a shipped tuning plus test-friendly safety settings
/// (a busy machine must not look like a silent robot or a slow controller).
fn config(dir: &Path, base: &str, safety: &str) -> PathBuf {
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(base)).unwrap();
    let path = dir.join("config.toml");
    let safety = format!("\n[safety]\nstate_timeout_periods = 100\noverruns_to_stop = 0\n{safety}");
    std::fs::write(&path, text + &safety).unwrap();
    path
}

fn data(p: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(p)
        .display()
        .to_string()
}

fn run_hw_cmd(addr: &str, cfg: &Path, reference: &str, duration: &str, out: &Path) -> Command {
    let mut c = Command::new(EXE);
    c.args([
        "run-hw",
        "--robot",
        &format!("udp://{addr}"),
        "--ref",
        reference,
        "--config",
    ])
    .arg(cfg)
    .args(["--duration", duration, "--out"])
    .arg(out);
    c
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn u(v: &Value, k: &str) -> u64 {
    v[k].as_u64().unwrap_or_else(|| panic!("{k} in {v}"))
}

fn csv_rows(path: &Path) -> usize {
    std::fs::read_to_string(path).unwrap().lines().count() - 1
}

/// The accounting that must hold for every session, faults or not.
fn check_books(robot: &Value, summary: &Value) {
    let link = &summary["deadline"]["ignored"];
    let f = &robot["faults"];
    // Every command reached the robot: on time or stale (hellos after the first too).
    assert_eq!(
        u(robot, "commands_on_time") + u(robot, "stale"),
        u(link, "commands_sent") + u(link, "hellos_sent") - 1,
        "{robot}\n{link}"
    );
    assert_eq!(u(robot, "malformed"), 0);
    assert_eq!(
        u(link, "missing"),
        u(f, "dropped_states") + u(f, "unsent_at_end")
    );
    assert_eq!(u(link, "wrong_size"), u(f, "garbage_wrong_size"));
    assert_eq!(u(link, "bad_magic"), u(f, "garbage_bad_magic"));
    assert_eq!(u(link, "non_finite"), u(f, "garbage_non_finite"));
    assert_eq!(u(link, "foreign"), u(f, "garbage_spoofed"));
    assert_eq!(robot["end"], "stop", "the robot got STOP");
    assert_eq!(summary["hw"]["last_state_stopped"], true);
}

/// The complete logs of a run: one trajectory row and one timing row per
/// answered State.
fn check_logs(out: &Path) -> Value {
    for f in [
        "trajectory.csv",
        "timing.csv",
        "summary.json",
        "config.toml",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let s = json(&out.join("summary.json"));
    let periods = u(&s["deadline"], "periods") as usize;
    assert_eq!(csv_rows(&out.join("trajectory.csv")), periods);
    assert_eq!(csv_rows(&out.join("timing.csv")), periods);
    let header = std::fs::read_to_string(out.join("timing.csv")).unwrap();
    // The original columns, then the added ones.
    assert!(header.starts_with(
        "seq,t_robot,recv_s,compute_us,send_s,slack_us,late,robot_status,control_us,send_us\n"
    ));
    s
}

fn acceptance(base: &str, period: &str, duration: &str) {
    let dir = tempfile::tempdir().unwrap();
    // A stall of the machine (this VM loses its CPUs for up to ~20 ms, see
    // examples/scheduling_gaps.rs) lets the robot run on a held torque for
    // many periods; the correction that follows can exceed the peak torque
    // and trip the torque check, which would end the run before the
    // accounting below is exercised. The torque check has its own test.
    // For the same reason the lost-period trip is off here (a limit of the
    // whole 100-period window): a 22 ms stall under CI's load once lost 22
    // of 100 periods at h = 1 ms and stopped the run. That trip has its own
    // tests (tests/hw/hw_session_safety.rs).
    let cfg = config(
        dir.path(),
        base,
        "torque_limit = [1000.0, 1000.0, 1000.0, 1000.0, 1000.0, 1000.0]\nlost_periods_limit = 100\n",
    );
    let reference = data("data/steps.csv");
    // simulate, same configuration and plant.
    let sim_out = dir.path().join("sim");
    let sim = Command::new(EXE)
        .args(["simulate", "--ref", &reference, "--config"])
        .arg(&cfg)
        .args(["--duration", duration, "--out"])
        .arg(&sim_out)
        .output()
        .unwrap();
    assert!(
        sim.status.success(),
        "{}",
        String::from_utf8_lossy(&sim.stderr)
    );
    let sim_rms: Vec<f64> = json(&sim_out.join("summary.json"))["rms_error"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();

    let (robot, addr) = serve(&["--period", period, "--q0", "qz", "--watchdog", "100000"]);
    let out = dir.path().join("hw");
    let hw = run_hw_cmd(&addr, &cfg, &reference, duration, &out)
        .arg("--rt")
        .output()
        .unwrap();
    let (code, robot) = robot.finish();
    let stderr = String::from_utf8_lossy(&hw.stderr);
    assert_eq!(hw.status.code(), Some(0), "{stderr}");
    assert_eq!(code, 0);
    let s = check_logs(&out);
    check_books(&robot, &s);
    assert_eq!(s["hw"]["end"]["end"], "completed");
    let d = &s["deadline"];
    let n_expected =
        (duration.parse::<f64>().unwrap() / period.parse::<f64>().unwrap()).round() as u64 + 1;
    // Every sample was answered but those whose State was lost or superseded.
    let skipped = u(&d["ignored"], "superseded") + u(&d["ignored"], "missing");
    assert!(
        u(d, "periods") <= n_expected && u(d, "periods") + skipped >= n_expected,
        "{d}"
    );
    let hw_rms: Vec<f64> = s["rms_error"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let misses =
        u(&robot, "deadline_misses") + u(d, "late_answers") + u(&d["ignored"], "superseded");
    eprintln!(
        "{base} h={period}: compute µs median {} p99 {} max {}; robot misses {}, late {}, superseded {}; rms hw {:?} sim {:?}",
        d["compute_us"]["median"], d["compute_us"]["p99"], d["compute_us"]["max"],
        robot["deadline_misses"], d["late_answers"], d["ignored"]["superseded"], hw_rms, sim_rms
    );
    for j in 0..6 {
        if misses == 0 {
            assert!(
                hw_rms[j] <= 2.0 * sim_rms[j],
                "joint {}: {} vs simulate {}",
                j + 1,
                hw_rms[j],
                sim_rms[j]
            );
        } else {
            // A busy machine: periods without a fresh torque degrade tracking;
            // it must still be on track (well inside the 0.2 rad safety limit).
            assert!(
                hw_rms[j] <= 0.05,
                "joint {}: {} (with {misses} missed periods)",
                j + 1,
                hw_rms[j]
            );
        }
    }
}

#[test]
fn acceptance_10_s_at_10_ms_with_the_paper_tuning() {
    acceptance("experiments/paper.toml", "0.01", "10");
}

#[test]
fn acceptance_5_s_at_1_ms_with_p_1500() {
    acceptance("experiments/fast.toml", "0.001", "5");
}

/// A short faulty session at h = 10 ms: (robot JSON, summary, run-hw output).
fn faulty(faults: &[&str], duration: &str) -> (Value, Value, Output) {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), "experiments/paper.toml", "");
    let mut args = vec!["--period", "0.01", "--q0", "qz", "--watchdog", "100000"];
    args.extend_from_slice(faults);
    let (robot, addr) = serve(&args);
    let out = dir.path().join("hw");
    let hw = run_hw_cmd(&addr, &cfg, &data("data/steps.csv"), duration, &out)
        .output()
        .unwrap();
    let (_, robot) = robot.finish();
    let s = check_logs(&out);
    check_books(&robot, &s);
    (robot, s, hw)
}

#[test]
fn five_percent_of_states_dropped_the_loop_goes_on() {
    let (robot, s, hw) = faulty(&["--drop-state", "0.05"], "3");
    assert!(
        hw.status.success(),
        "{}",
        String::from_utf8_lossy(&hw.stderr)
    );
    let dropped = u(&robot["faults"], "dropped_states");
    assert!(dropped >= 5, "{dropped}");
    assert_eq!(u(&s["deadline"], "states_missing"), dropped);
    assert!(u(&robot, "deadline_misses") >= dropped);
}

#[test]
fn duplicated_and_delayed_states_are_ignored_and_counted() {
    let (robot, s, hw) = faulty(&["--dup-state", "0.1", "--delay-state-ms", "2"], "3");
    assert!(
        hw.status.success(),
        "{}",
        String::from_utf8_lossy(&hw.stderr)
    );
    let f = &robot["faults"];
    assert!(u(f, "duplicated_states") >= 10);
    assert_eq!(
        u(&s["deadline"]["ignored"], "stale"),
        u(f, "duplicated_states")
    );
    // Every State but the last STOPPED one left late (copies not counted twice).
    assert_eq!(
        u(f, "delayed_states"),
        u(&robot, "states_sent") - 1 - u(f, "duplicated_states")
    );
}

#[test]
fn garbage_and_a_spoofing_sender_are_ignored_and_counted() {
    let (robot, s, hw) = faulty(&["--garbage-every", "3"], "3");
    assert!(
        hw.status.success(),
        "{}",
        String::from_utf8_lossy(&hw.stderr)
    );
    let f = &robot["faults"];
    assert!(
        u(f, "garbage_spoofed") >= 20 && u(f, "garbage_wrong_size") >= 20,
        "{f}"
    );
    assert!(u(&s["deadline"]["ignored"], "foreign") >= 20);
}

#[test]
fn a_robot_gone_silent_stops_the_run_with_its_reason() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), "experiments/paper.toml", "");
    // Ten periods of silence at h = 10 ms.
    std::fs::write(
        &cfg,
        std::fs::read_to_string(&cfg)
            .unwrap()
            .replace("state_timeout_periods = 100", "state_timeout_periods = 10"),
    )
    .unwrap();
    let (robot, addr) = serve(&["--period", "0.01", "--q0", "qz"]);
    let out = dir.path().join("hw");
    let child = run_hw_cmd(&addr, &cfg, &data("data/steps.csv"), "20", &out)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    // SAFETY: killing our own child.
    unsafe { libc::kill(robot.pid(), libc::SIGKILL) };
    let hw = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&hw.stderr);
    assert_eq!(hw.status.code(), Some(1), "{stderr}");
    let errors: Vec<&str> = stderr.lines().filter(|l| l.starts_with("error")).collect();
    assert_eq!(errors.len(), 1, "{stderr}");
    assert!(
        errors[0].contains("no State from the robot for 10 periods"),
        "{stderr}"
    );
    let s = check_logs(&out);
    assert_eq!(s["hw"]["end"]["reason"]["kind"], "no-state");
    assert!(u(&s["deadline"], "periods") > 50);
}

#[test]
fn a_joint_approaching_its_limit_is_stopped_before_the_robot_trips() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), "experiments/paper.toml", "");
    // Joint 5 from 1.5 towards 1.72 rad: inside its 1.7453 rad limit, inside
    // the 0.05 rad margin.
    let reference = dir.path().join("limit.csv");
    std::fs::write(
        &reference,
        "t,q1,q2,q3,q4,q5,q6\n0,0,0,0,0,1.5,0\n0.2,0,0,0,0,1.72,0\n",
    )
    .unwrap();
    let (robot, addr) = serve(&[
        "--period",
        "0.01",
        "--q0",
        "0,0,0,0,1.5,0",
        "--watchdog",
        "100000",
    ]);
    let out = dir.path().join("hw");
    let hw = run_hw_cmd(&addr, &cfg, reference.to_str().unwrap(), "4", &out)
        .output()
        .unwrap();
    let (_, robot) = robot.finish();
    let stderr = String::from_utf8_lossy(&hw.stderr);
    assert_eq!(hw.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("joint 5 at") && stderr.contains("of its limit 1.7453 rad"),
        "{stderr}"
    );
    assert_eq!(u(&robot, "limit_trips"), 0, "STOP came first");
    let s = check_logs(&out);
    check_books(&robot, &s);
}

#[test]
fn sigterm_mid_run_sends_stop_and_leaves_complete_logs() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), "experiments/paper.toml", "");
    let (robot, addr) = serve(&["--period", "0.01", "--q0", "qz", "--watchdog", "100000"]);
    let out = dir.path().join("hw");
    let child = run_hw_cmd(&addr, &cfg, &data("data/steps.csv"), "20", &out)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(2000));
    // SAFETY: signalling our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let hw = child.wait_with_output().unwrap();
    let (_, robot) = robot.finish();
    let stderr = String::from_utf8_lossy(&hw.stderr);
    assert_eq!(hw.status.code(), Some(143), "{stderr}");
    assert!(stderr.contains("stopped by SIGTERM"), "{stderr}");
    let s = check_logs(&out);
    check_books(&robot, &s);
    assert_eq!(s["hw"]["exit_code"], 143);
    assert!(u(&s["deadline"], "periods") > 50);
}

/// Issue 30, item 3: SIGHUP (an ssh terminal closed) killed run-hw with
/// exit 129 and no STOP; serve-sim held the last torque until its watchdog
/// tripped. Now it is caught like SIGTERM: STOP, complete logs, exit 129.
#[test]
fn sighup_mid_run_sends_stop_and_leaves_complete_logs() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), "experiments/paper.toml", "");
    let (robot, addr) = serve(&["--period", "0.01", "--q0", "qz", "--watchdog", "100000"]);
    let out = dir.path().join("hw");
    let child = run_hw_cmd(&addr, &cfg, &data("data/steps.csv"), "20", &out)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(2000));
    // SAFETY: signalling our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGHUP) };
    let hw = child.wait_with_output().unwrap();
    let (_, robot) = robot.finish();
    let stderr = String::from_utf8_lossy(&hw.stderr);
    assert_eq!(hw.status.code(), Some(129), "{stderr}");
    assert!(stderr.contains("stopped by SIGHUP"), "{stderr}");
    let s = check_logs(&out);
    check_books(&robot, &s);
    assert_eq!(s["hw"]["exit_code"], 129);
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .filter(|n| n.to_string_lossy().starts_with('.'))
        .collect();
    assert!(left.is_empty(), "hidden leftovers: {left:?}");
}

/// Issue 30, item 7: SIGINT before anything was enabled exited 1 ("during
/// the handshake"); it is 130, as during the run, in one line.
#[test]
fn sigint_during_the_handshake_exits_130() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(
        dir.path(),
        "experiments/paper.toml",
        "handshake_timeout = 20\n",
    );
    // A robot that never answers.
    let silent = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = silent.local_addr().unwrap().to_string();
    let out = dir.path().join("hw");
    let child = run_hw_cmd(&addr, &cfg, &data("data/steps.csv"), "5", &out)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1000));
    // SAFETY: signalling our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let hw = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&hw.stderr);
    assert_eq!(hw.status.code(), Some(130), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    assert!(stderr.contains("interrupted by SIGINT"), "{stderr}");
}

/// `run-hw --robot sim://` of `duration` s (paper tuning, `config` added
/// to its file) into `DIR/hw` with every file limited to `limit` bytes
/// (RLIMIT_FSIZE, SIGXFSZ ignored: a write past it fails with EFBIG, as on
/// a full disk): the output, the run directory, and the scratch directory
/// holding it.
fn sim_run_limited(
    limit: u64,
    duration: &str,
    config: &str,
) -> (Output, PathBuf, tempfile::TempDir) {
    use std::os::unix::process::CommandExt;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("hw");
    let cfg = dir.path().join("paper.toml");
    let text = std::fs::read_to_string(data("experiments/paper.toml")).unwrap();
    std::fs::write(&cfg, text + "\n" + config).unwrap();
    let mut cmd = Command::new(EXE);
    cmd.args([
        "run-hw",
        "--robot",
        "sim://",
        "--ref",
        &data("data/steps.csv"),
        "--duration",
        duration,
        "--config",
    ])
    .arg(&cfg)
    .arg("--out")
    .arg(&out);
    // SAFETY: only async-signal-safe calls (signal, setrlimit) between fork
    // and exec.
    unsafe {
        cmd.pre_exec(move || {
            libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
            let lim = libc::rlimit {
                rlim_cur: limit,
                rlim_max: limit,
            };
            if libc::setrlimit(libc::RLIMIT_FSIZE, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    (cmd.output().unwrap(), out, dir)
}

/// The names in a directory, sorted.
fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// Issue 30, item 2, reproduction 1: an error after the session (there, the
/// plot on a full disk) dropped the run directory with everything in it.
/// Here every file may hold 30 kB: the CSVs of a 0.5 s session fit, the
/// first figure does not. Every record is kept, and the one-line error says
/// what failed, in words, and what is missing. And (review of issue 30)
/// summary.json, written last, says so: exit code 1, not "0, completed";
/// no truncated figure or temporary is left.
#[test]
fn a_failure_after_the_session_keeps_the_records_and_says_what_is_missing() {
    let (hw, out, _dir) = sim_run_limited(30_000, "0.5", "");
    let stderr = String::from_utf8_lossy(&hw.stderr);
    assert_eq!(hw.status.code(), Some(1), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    for needle in [
        "the session completed",
        "File too large",
        "kept config.toml, trajectory.csv, timing.csv, summary.json;",
        "missing tracking.png, tracking.svg, errors.png, errors.svg, effort.png, effort.svg",
    ] {
        assert!(stderr.contains(needle), "`{needle}` not in: {stderr}");
    }
    assert!(
        !stderr.contains("Os {") && !stderr.contains("kind:"),
        "a Debug dump: {stderr}"
    );
    let s = json(&out.join("summary.json"));
    let periods = u(&s["deadline"], "periods") as usize;
    assert_eq!(periods, 51);
    assert_eq!(csv_rows(&out.join("trajectory.csv")), periods);
    assert_eq!(csv_rows(&out.join("timing.csv")), periods);
    assert_eq!(s["hw"]["end"]["end"], "completed");
    assert_eq!(s["hw"]["exit_code"], 1, "{}", s["hw"]);
    assert_eq!(s["hw"]["outputs"]["complete"], false);
    assert_eq!(s["hw"]["outputs"]["missing"].as_array().unwrap().len(), 6);
    assert!(s["hw"]["reason"]
        .as_str()
        .unwrap()
        .contains("drawing the figures failed"));
    assert_eq!(
        names(&out),
        [
            "config.toml",
            "summary.json",
            "timing.csv",
            "trajectory.csv"
        ],
        "no truncated figure, no temporary"
    );
}

/// Review of issue 30: after a figure failed, every figure was listed as
/// missing, whole ones included, and the one being drawn was left
/// truncated. With 60 kB a file the tracking and error figures fit and the
/// effort figure's PNG (67 kB) does not: exactly it and its SVG are
/// missing; the figures written are whole (drawn aside, renamed in).
#[test]
fn a_figure_that_fails_is_the_only_one_listed_missing() {
    let (hw, out, _dir) = sim_run_limited(60_000, "0.5", "");
    let stderr = String::from_utf8_lossy(&hw.stderr);
    assert_eq!(hw.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("; missing effort.png, effort.svg\n")
            && stderr.contains("kept config.toml, trajectory.csv, timing.csv, summary.json, tracking.png, tracking.svg, errors.png, errors.svg;"),
        "{stderr}"
    );
    assert!(
        !names(&out)
            .iter()
            .any(|n| n.starts_with('.') || n.starts_with("effort")),
        "{:?}",
        names(&out)
    );
    let svg = std::fs::read_to_string(out.join("errors.svg")).unwrap();
    assert!(svg.trim_end().ends_with("</svg>"), "a whole SVG");
    let s = json(&out.join("summary.json"));
    assert_eq!(s["hw"]["exit_code"], 1);
    assert_eq!(
        s["hw"]["outputs"]["missing"],
        serde_json::json!(["effort.png", "effort.svg"])
    );
}

/// Review of issue 30: on a full disk the message counted the rows handed
/// to the file's buffer, not the rows on the disk, and a timing.csv cut
/// short was listed as kept. With 20 kB a file, a 2 s session's
/// trajectory.csv fills mid-session: the session stops (its records are
/// being lost), the message and summary.json give the whole rows the file
/// really holds and list it as truncated, not kept; timing.csv, which the
/// writer went on filling, holds every period answered and is kept.
#[test]
fn a_record_cut_short_by_a_full_disk_is_reported_with_the_rows_on_the_disk() {
    let (hw, out, _dir) = sim_run_limited(20_000, "2", "");
    let stderr = String::from_utf8_lossy(&hw.stderr);
    assert_eq!(hw.status.code(), Some(1), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    let s = json(&out.join("summary.json"));
    let answered = u(&s["hw"], "answered") as usize;
    assert!(answered > 5 && answered < 201, "{answered}");
    assert_eq!(s["hw"]["end"]["reason"]["kind"], "log-writer");
    let text = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    assert_eq!(text.len(), 20_000, "cut at the limit");
    let whole = text.matches('\n').count() - 1;
    assert!(whole > 5 && whole < answered, "{whole}");
    for needle in [
        format!(
            "writing trajectory.csv failed with {whole} of its {answered} rows on the disk: File too large"
        ),
        format!("truncated trajectory.csv ({whole} of {answered} rows)"),
        "kept config.toml, timing.csv, summary.json;".to_string(),
    ] {
        assert!(stderr.contains(&needle), "`{needle}` not in: {stderr}");
    }
    assert_eq!(csv_rows(&out.join("timing.csv")), answered);
    assert_eq!(s["hw"]["exit_code"], 1);
    assert_eq!(
        s["hw"]["outputs"]["truncated"],
        serde_json::json!([format!("trajectory.csv ({whole} of {answered} rows)")])
    );
}

/// Review of issue 30 (older than the branch): a torque refused as over its
/// limit was logged in trajectory.csv as if applied. Joint 1 (no gravity
/// load) may have 1 N·m: the run trips when the first step starts, and
/// trajectory.csv holds exactly the answered samples, as timing.csv does,
/// every logged torque within the limit. STOP was sent, and said.
#[test]
fn a_refused_torque_is_not_logged_as_applied() {
    let (hw, out, _dir) = sim_run_limited(
        1 << 30,
        "3",
        "[safety]\ntorque_limit = [1.0, 200.0, 100.0, 30.0, 30.0, 30.0]\n",
    );
    let stderr = String::from_utf8_lossy(&hw.stderr);
    assert_eq!(hw.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("joint 1 torque command")
            && stderr.contains("(not sent)")
            && stderr.contains("STOP sent"),
        "{stderr}"
    );
    let s = check_logs(&out);
    let periods = u(&s["deadline"], "periods") as usize;
    assert!(periods > 5 && periods < 300, "{periods}");
    assert_eq!(u(&s["hw"], "answered") as usize, periods);
    let text = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let tau1 = header.iter().position(|c| *c == "tau1").unwrap();
    for line in text.lines().skip(1) {
        let v: f64 = line.split(',').nth(tau1).unwrap().parse().unwrap();
        assert!(v.abs() <= 1.0, "a logged torque over the limit: {v}");
    }
    assert_eq!(s["hw"]["stop_sent"], true);
}

/// Review of issue 30: the free space asked for before a session was the
/// rows at a guessed size plus a fixed 20 MB for the figures, 77 times
/// what a 0.5 s session writes. The estimate now follows the rows' real
/// widths and the figures' size with the run's length: never below what
/// a run writes, and within 8 times it for short and longer runs alike.
#[test]
fn the_free_space_asked_for_follows_what_a_session_writes() {
    use puma_mpc::hw::run_hw::estimated_session_bytes;
    for (duration, rows) in [("0.5", 51usize), ("20", 2001)] {
        let (hw, out, _dir) = sim_run_limited(1 << 30, duration, "");
        assert!(
            hw.status.success(),
            "{}",
            String::from_utf8_lossy(&hw.stderr)
        );
        let written: u64 = std::fs::read_dir(&out)
            .unwrap()
            .map(|e| e.unwrap().metadata().unwrap().len())
            .sum();
        let estimate = estimated_session_bytes(rows, 6, 0.01);
        eprintln!("{duration} s: wrote {written} B, estimated {estimate:.0} B");
        assert!(
            estimate >= written as f64,
            "{duration} s: {estimate} < {written}"
        );
        assert!(
            estimate <= 8.0 * written as f64,
            "{duration} s: {estimate} vs {written}"
        );
    }
    // The 1-hour session at 1 kHz: 3 600 001 rows of 1124 + 68 B measured.
    let hour = estimated_session_bytes(3_600_001, 6, 0.001);
    assert!(hour >= 3_600_001.0 * (1124.0 + 68.0), "{hour}");
}

/// Review of issue 30 (older than the branch): "STOP sent" was printed when
/// the robot itself had ended the session. serve-sim ending after 1.5 s
/// stops a 10 s run; the message says no STOP was needed.
#[test]
fn a_session_the_robot_ended_is_not_said_to_have_been_stopped() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), "experiments/paper.toml", "");
    let robot = Served::start(
        "1.5",
        &["--period", "0.01", "--q0", "qz", "--watchdog", "100000"],
    );
    let out = dir.path().join("hw");
    let hw = run_hw_cmd(&robot.addr, &cfg, &data("data/steps.csv"), "10", &out)
        .output()
        .unwrap();
    let (_, served) = robot.finish();
    let stderr = String::from_utf8_lossy(&hw.stderr);
    assert_eq!(hw.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("the robot ended the session"), "{stderr}");
    assert!(
        stderr.contains("no STOP needed") && !stderr.contains("STOP sent"),
        "{stderr}"
    );
    assert_eq!(served["end"], "max-seconds", "{served}");
    let s = check_logs(&out);
    assert_eq!(s["hw"]["stop_sent"], false);
}

/// Issue 30, item 2, reproduction 2: run-hw without --out and a simulate in
/// the same second were given the same runs/<timestamp>; after the session
/// run-hw refused the name and deleted its logs. Now the directory is
/// claimed, under its final name, before the session, and the records grow
/// in it while the session runs: another command cannot take the name.
#[test]
fn the_run_directory_is_claimed_before_the_session_and_fills_while_it_runs() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), "experiments/paper.toml", "");
    let (robot, addr) = serve(&["--period", "0.01", "--q0", "qz", "--watchdog", "100000"]);
    let mut child = Command::new(EXE)
        .args([
            "run-hw",
            "--robot",
            &format!("udp://{addr}"),
            "--ref",
            &data("data/steps.csv"),
            "--config",
        ])
        .arg(&cfg)
        .args(["--duration", "4"])
        .current_dir(dir.path())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(2000));
    let runs: Vec<PathBuf> = std::fs::read_dir(dir.path().join("runs"))
        .expect("runs/ exists during the session")
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(runs.len(), 1, "{runs:?}");
    let run = &runs[0];
    assert!(!run.file_name().unwrap().to_string_lossy().starts_with('.'));
    let rows = csv_rows(&run.join("trajectory.csv"));
    assert!(rows > 20, "trajectory.csv has {rows} rows after 2 s");
    // A simulate aimed at the same name is refused; run-hw's run goes on.
    let sim = Command::new(EXE)
        .args([
            "simulate",
            "--ref",
            &data("data/steps.csv"),
            "--duration",
            "0.1",
            "--out",
        ])
        .arg(run)
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert_eq!(
        sim.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&sim.stderr)
    );
    let status = child.wait().unwrap();
    let (_, robot) = robot.finish();
    assert!(status.success());
    let s = check_logs(run);
    check_books(&robot, &s);
}

#[test]
fn a_robot_that_never_answers_is_an_error_after_the_handshake_timeout() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(
        dir.path(),
        "experiments/paper.toml",
        "handshake_timeout = 0.5\n",
    );
    let silent = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = silent.local_addr().unwrap().to_string();
    let out = dir.path().join("hw");
    let t = std::time::Instant::now();
    let hw = run_hw_cmd(&addr, &cfg, &data("data/steps.csv"), "2", &out)
        .output()
        .unwrap();
    assert!(t.elapsed() < Duration::from_secs(20));
    let stderr = String::from_utf8_lossy(&hw.stderr);
    assert_eq!(hw.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("no State from the robot") && stderr.contains("hellos sent"),
        "{stderr}"
    );
    assert!(
        !out.exists(),
        "nothing written for a run that never started"
    );
}

#[test]
fn a_robot_with_another_period_is_refused_before_enabling() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), "experiments/paper.toml", "");
    let (robot, addr) = serve(&["--period", "0.005", "--q0", "qz"]);
    let out = dir.path().join("hw");
    let hw = run_hw_cmd(&addr, &cfg, &data("data/steps.csv"), "2", &out)
        .output()
        .unwrap();
    let (_, robot) = robot.finish();
    let stderr = String::from_utf8_lossy(&hw.stderr);
    assert_eq!(hw.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("period is 0.005") && stderr.contains("nothing was enabled"),
        "{stderr}"
    );
    assert_eq!(robot["end"], "stop");
    assert!(!out.exists());
}

#[test]
fn bad_arguments_are_one_line_errors_with_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), "experiments/paper.toml", "");
    let cfg = cfg.to_str().unwrap();
    let typo = dir.path().join("typo.toml");
    std::fs::write(&typo, "[safety]\njoint_limit_margn = 0.1\n").unwrap();
    let negative = dir.path().join("negative.toml");
    std::fs::write(&negative, "[safety]\ntorque_limit = [1, 1, 1, 1, 1, -1]\n").unwrap();
    let steps = data("data/steps.csv");
    for (args, needle) in [
        (
            vec!["--robot", "tcp://127.0.0.1:5", "--config", cfg],
            "udp://",
        ),
        (
            vec![
                "--robot",
                "udp://127.0.0.1:5",
                "--config",
                cfg,
                "--ref",
                "/nonexistent.csv",
            ],
            "nonexistent.csv",
        ),
        (
            vec![
                "--robot",
                "udp://127.0.0.1:5",
                "--config",
                typo.to_str().unwrap(),
                "--ref",
                &steps,
            ],
            "joint_limit_margn",
        ),
        (
            vec![
                "--robot",
                "udp://127.0.0.1:5",
                "--config",
                negative.to_str().unwrap(),
                "--ref",
                &steps,
            ],
            "safety.torque_limit[6]",
        ),
        (
            vec![
                "--robot",
                "udp://127.0.0.1:5",
                "--config",
                cfg,
                "--ref",
                &steps,
                "--duration",
                "-1",
            ],
            "duration",
        ),
    ] {
        let out = Command::new(EXE)
            .arg("run-hw")
            .args(&args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error")).collect();
        assert_eq!(lines.len(), 1, "{args:?}: {err}");
        assert!(lines[0].contains(needle), "{args:?}: {err}");
    }
}

#[test]
fn a_dry_run_on_the_in_process_robot_reproduces_simulate() {
    // Lock-step, the same plant and the same ControlLoop: the only
    // difference is one period held still before enabling, during which a
    // resting arm under its own gravity compensation does not move (to
    // rounding). So the two trajectories agree to 1e-9 rad.
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), "experiments/paper.toml", "");
    let reference = data("data/steps.csv");
    let sim_out = dir.path().join("sim");
    let sim = Command::new(EXE)
        .args(["simulate", "--ref", &reference, "--config"])
        .arg(&cfg)
        .args(["--duration", "3", "--out"])
        .arg(&sim_out)
        .output()
        .unwrap();
    assert!(sim.status.success());
    let out = dir.path().join("hw");
    let hw = Command::new(EXE)
        .args([
            "run-hw", "--robot", "sim://", "--ref", &reference, "--config",
        ])
        .arg(&cfg)
        .args(["--duration", "3", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        hw.status.success(),
        "{}",
        String::from_utf8_lossy(&hw.stderr)
    );
    let read = |p: &Path| -> Vec<Vec<f64>> {
        std::fs::read_to_string(p)
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| l.split(',').take(19).map(|v| v.parse().unwrap()).collect())
            .collect()
    };
    let a = read(&sim_out.join("trajectory.csv"));
    let b = read(&out.join("trajectory.csv"));
    assert_eq!(a.len(), b.len());
    for (ra, rb) in a.iter().zip(&b) {
        for (x, y) in ra.iter().zip(rb) {
            assert!((x - y).abs() < 1e-9, "t = {}: {x} vs {y}", ra[0]);
        }
    }
}

/// Issue 30, item 4: `--duration 1e7` aborted on a 568 GB allocation
/// (exit 134) and left a temporary directory. Memory no longer grows with
/// the duration, and a session whose records would not fit on the disk
/// is refused in one line before the robot is contacted, nothing written.
#[test]
fn a_session_whose_records_would_not_fit_is_refused_before_it_starts() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("hw");
    let hw = Command::new(EXE)
        .args([
            "run-hw",
            "--robot",
            "sim://",
            "--ref",
            &data("data/steps.csv"),
            "--duration",
            "1e7",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&hw.stderr);
    assert_eq!(hw.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    for needle in ["a session of 10000000 s", "would need about", "free at"] {
        assert!(stderr.contains(needle), "`{needle}` not in: {stderr}");
    }
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        0,
        "nothing written"
    );
}

/// Review: a stop signal among the figures was looked for only once,
/// before all of them, and the summary's exit code fixed before it: the
/// process exited 129 while summary.json said `exit_code: 0`, complete,
/// and every figure was drawn. Now the figures after the signal are
/// skipped, and summary.json states the code the process exits with.
#[test]
fn a_signal_among_the_figures_skips_the_rest_and_the_summary_has_the_exit_code() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("hw");
    // In lock-step with the in-process robot: the session takes seconds,
    // each figure of its 10 000 samples a good part of one.
    let mut child = Command::new(EXE)
        .args([
            "run-hw",
            "--robot",
            "sim://",
            "--ref",
            &data("data/steps.csv"),
            "--duration",
            "100",
            "--out",
        ])
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t = std::time::Instant::now();
    while !out.join("tracking.png").exists() {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("run-hw ended ({status}) before tracking.png");
        }
        assert!(t.elapsed() < Duration::from_secs(300), "no tracking.png");
        std::thread::sleep(Duration::from_millis(2));
    }
    // SAFETY: signalling our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGHUP) };
    let hw = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&hw.stderr);
    let s = json(&out.join("summary.json"));
    assert_eq!(hw.status.code(), Some(129), "{stderr}");
    assert_eq!(s["hw"]["exit_code"], 129, "{stderr}");
    assert_eq!(s["hw"]["outputs"]["complete"], false);
    let failed = s["hw"]["outputs"]["failed"].to_string();
    assert!(failed.contains("SIGHUP came after the session"), "{failed}");
    // tracking.png was there before the signal; effort.png, the last, is
    // drawn only after a check that sees it.
    assert!(out.join("tracking.png").is_file());
    assert!(!out.join("effort.png").exists());
    let missing = s["hw"]["outputs"]["missing"].to_string();
    assert!(missing.contains("effort.png"), "{missing}");
    assert_eq!(
        stderr.lines().filter(|l| !l.trim().is_empty()).count(),
        1,
        "{stderr}"
    );
}

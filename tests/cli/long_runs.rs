//! Runs whose length is a user's number: `simulate` streams `trajectory.csv`
//! and keeps its memory bounded (the peak RSS of a 60 s and a 600 s run at
//! h = 1 ms, streamed into nothing, differ by less than 5 MB; the 1-hour run
//! through the binary, which writes 3.4 GB, is an ignored test), refuses a run whose output would not fit on the disk before
//! it starts, and the streamed run writes what the in-memory engine
//! records, bit for bit (wall-clock columns aside). `run-hw` the same:
//! a 60 s and a 600 s lock-step session at 1 kHz, streamed into nothing,
//! peak within 5 MB of each other; the 1-hour session under 100 MB is an
//! ignored test.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::Command;

use puma_mpc::assembly::{load_reference, run_closed_loop};
use puma_mpc::config::{EffectiveConfig, Overrides};
use puma_mpc::experiments::simulate::{simulate, stream_run_into, SimulateRequest};
use puma_mpc::hw::realtime::LoopEnd;
use puma_mpc::hw::run_hw::{run_hw_session_into, RunHwRequest};
use puma_mpc::io::run_files::write_trajectory_csv;
use puma_mpc::sim::summarise;

const BIN: &str = env!("CARGO_BIN_EXE_puma-mpc");

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Runs `cmd` to its end and gives its exit status and its own peak
/// resident set [kB]: `wait4` on that one child, whose `ru_maxrss` is its
/// own (`RUSAGE_CHILDREN` would be the largest of every child this test
/// binary ever waited for).
// wait4 reaps the child, so std's wait would find nothing to wait for.
#[allow(clippy::zombie_processes)]
fn run_measuring_peak_rss(cmd: &mut Command) -> (std::process::ExitStatus, String, i64) {
    use std::os::unix::process::ExitStatusExt;
    let child = cmd
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id() as libc::pid_t;
    // stderr is small (one line a run); read it to its end before waiting.
    let mut stderr = String::new();
    std::io::Read::read_to_string(&mut child.stderr.unwrap(), &mut stderr).unwrap();
    let mut status = 0;
    let mut u = std::mem::MaybeUninit::<libc::rusage>::zeroed();
    // SAFETY: `pid` is our child, not yet waited for; `status` and `u` are
    // writable.
    let rc = unsafe { libc::wait4(pid, &mut status, 0, u.as_mut_ptr()) };
    assert_eq!(rc, pid);
    // SAFETY: wait4 returned the child, so it filled `u`.
    let rss = unsafe { u.assume_init() }.ru_maxrss;
    (std::process::ExitStatus::from_raw(status), stderr, rss)
}

/// This process's own peak resident set [kB]: `VmHWM` of its address space
/// (not `getrusage`'s `ru_maxrss`, which Linux carries over an `exec` from
/// the process that spawned it).
fn own_peak_rss_kb() -> i64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let line = status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .expect("VmHWM in /proc/self/status");
    line.trim().trim_end_matches("kB").trim().parse().unwrap()
}

fn data_rows(path: &Path) -> usize {
    let mut r = BufReader::with_capacity(1 << 20, std::fs::File::open(path).unwrap());
    let mut lines = 0usize;
    loop {
        let buf = r.fill_buf().unwrap();
        if buf.is_empty() {
            break;
        }
        lines += buf.iter().filter(|&&b| b == b'\n').count();
        let n = buf.len();
        r.consume(n);
    }
    lines - 1
}

/// The configuration of the long runs: h = 1 ms, the PD outer loop and one
/// RK4 step per sample, the cheapest loop there is (about 20 µs of CPU a
/// sample here, half of it formatting the row).
fn long_run_toml(duration: f64) -> String {
    format!(
        "[run]\nh = 0.001\nduration = {duration:?}\nplant_step = 0.001\n\
         [controller]\nouter = \"pd\"\n"
    )
}

/// Counts the bytes written to it and keeps none.
#[derive(Debug, Default)]
struct CountingSink(u64);

impl std::io::Write for CountingSink {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0 += buf.len() as u64;
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// The environment variable that makes [`streamed_run_memory_probe`] the
/// child of [`memory_does_not_grow_with_the_duration`], with its duration.
const PROBE_SECONDS: &str = "PUMA_MPC_MEMORY_PROBE_SECONDS";

/// One streamed run, as `simulate` streams it (every row formatted, the
/// metrics and the figures' copy accumulated), into a sink that keeps
/// nothing; prints its process's peak RSS. Run by itself in a child process
/// of this test binary, so that no other test shares its address space;
/// alone (`--ignored`) it runs 60 s.
#[test]
#[ignore = "the child process of memory_does_not_grow_with_the_duration"]
fn streamed_run_memory_probe() {
    let seconds: f64 = std::env::var(PROBE_SECONDS)
        .map(|s| s.parse().unwrap())
        .unwrap_or(60.0);
    let mut c = puma_mpc::config::parse(&long_run_toml(seconds), "long run").unwrap();
    c.reference.file = repo().join("data/steps.csv").display().to_string();
    let reference = load_reference(&c).unwrap();
    let effective = EffectiveConfig::new(c, reference.end_time(), "probe").unwrap();
    let (run, sink) = stream_run_into(
        &effective,
        &reference,
        CountingSink::default(),
        f64::INFINITY,
        &mut |_, _| {},
    )
    .unwrap();
    let samples = (seconds * 1000.0).round() as usize + 1;
    assert_eq!(run.samples, samples);
    assert_eq!(run.figures.samples.last().unwrap().t, seconds);
    // Every row went through the formatter: at least 20 bytes each.
    assert!(sink.0 > 20 * samples as u64, "{} bytes", sink.0);
    println!("peak_rss_kb={}", own_peak_rss_kb());
}

/// The peak RSS [kB] that the probe test `probe` (a test of this binary)
/// prints when run alone in a child process, given `seconds` through the
/// environment variable `env`.
fn child_probe_peak_rss_kb(probe: &str, env: &str, seconds: f64) -> i64 {
    let o = Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            probe,
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(env, seconds.to_string())
        .current_dir(repo())
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let line = out
        .lines()
        .find_map(|l| l.split_once("peak_rss_kb=").map(|(_, v)| v))
        .unwrap_or_else(|| panic!("no peak_rss_kb in: {out}"));
    line.trim().parse().unwrap()
}

/// The peak RSS of the simulate probe run for `seconds` [kB].
fn probe_peak_rss_kb(seconds: f64) -> i64 {
    child_probe_peak_rss_kb(
        "long_runs::streamed_run_memory_probe",
        PROBE_SECONDS,
        seconds,
    )
}

/// Memory bounded whatever the duration: a 600 s run at h = 1 ms (600 001
/// samples; 180 MB of records if they were kept, 570 MB of CSV if written)
/// peaks within 5 MB of a 60 s one, whose figures' copy is already full
/// (32 768 samples, 10 MB), streamed through the same sinks as `simulate`'s
/// into nothing, so the test writes no file.
#[test]
#[cfg_attr(debug_assertions, ignore = "600 s at 1 kHz: release only")]
fn memory_does_not_grow_with_the_duration() {
    let short = probe_peak_rss_kb(60.0);
    let long = probe_peak_rss_kb(600.0);
    eprintln!("peak RSS: 60 s {short} kB, 600 s {long} kB");
    assert!(
        long - short < 5 * 1024,
        "peak RSS grew by {} kB from 60 s to 600 s",
        long - short
    );
}

/// One hour of simulated time at h = 1 ms through the binary (3 600 001
/// samples: 1 GB of record in memory before streaming, and 3.4 GB of CSV on
/// disk). Its peak RSS must stay under 200 MB. Ignored: it writes gigabytes
/// and takes minutes (`cargo test --release --test cli -- --ignored
/// a_one_hour_run`); [`memory_does_not_grow_with_the_duration`] is the
/// check CI runs.
#[test]
#[ignore = "writes 3.4 GB and takes about 90 s: run with --ignored"]
fn a_one_hour_run_at_1_ms_stays_within_200_mb() {
    let tmp = tempfile::tempdir().unwrap();
    let config = tmp.path().join("hour.toml");
    std::fs::write(&config, long_run_toml(3600.0)).unwrap();
    let out = tmp.path().join("run");
    let started = std::time::Instant::now();
    let (status, stderr, rss_kb) = run_measuring_peak_rss(
        Command::new(BIN)
            .args(["simulate", "--ref", "data/steps.csv", "--config"])
            .arg(&config)
            .arg("--out")
            .arg(&out)
            .current_dir(repo()),
    );
    let elapsed = started.elapsed().as_secs_f64();
    assert!(status.success(), "{stderr}");
    eprintln!("1-hour run at 1 ms: {elapsed:.1} s wall, peak RSS {rss_kb} kB");
    assert!(rss_kb < 200 * 1024, "peak RSS {rss_kb} kB ≥ 200 MB");
    assert_eq!(data_rows(&out.join("trajectory.csv")), 3_600_001);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["config"]["run"]["duration"], 3600.0);
    for f in [
        "tracking.png",
        "tracking.svg",
        "errors.png",
        "effort.png",
        "config.toml",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
}

/// The environment variable that makes [`run_hw_memory_probe`] the child
/// of [`run_hw_memory_does_not_grow_with_the_duration`], with its duration.
const HW_PROBE_SECONDS: &str = "PUMA_MPC_HW_MEMORY_PROBE_SECONDS";

/// One `run-hw` session on the in-process robot (lock-step, so it runs as
/// fast as it can) at h = 1 ms with the PD outer loop, its records streamed
/// exactly as into a run directory (both CSVs formatted row by row, the
/// lateness judged, the metrics and the figures' copy accumulated) into
/// writers that keep nothing; prints the process's peak RSS. Run by itself
/// in a child process of this test binary; alone (`--ignored`) it runs 60 s.
#[test]
#[ignore = "the child process of run_hw_memory_does_not_grow_with_the_duration"]
fn run_hw_memory_probe() {
    let seconds: f64 = std::env::var(HW_PROBE_SECONDS)
        .map(|s| s.parse().unwrap())
        .unwrap_or(60.0);
    let tmp = tempfile::tempdir().unwrap();
    let config = tmp.path().join("pd.toml");
    std::fs::write(&config, long_run_toml(seconds)).unwrap();
    let request = RunHwRequest {
        robot: "sim://".into(),
        config_files: vec![config],
        overrides: Overrides {
            reference_file: Some(repo().join("data/steps.csv").display().to_string()),
            ..Default::default()
        },
        ..Default::default()
    };
    let s =
        run_hw_session_into(&request, CountingSink::default(), CountingSink::default()).unwrap();
    assert_eq!(
        s.outcome.end,
        LoopEnd::Completed,
        "{}",
        s.outcome.end.describe()
    );
    let samples = (seconds * 1000.0).round() as usize + 1;
    assert_eq!(s.records.samples, samples);
    assert_eq!(s.records.deadline.periods, samples as u64);
    let (trajectory, timing) = s.records.files.unwrap();
    // Every row went through the formatters.
    assert!(trajectory.0 > 20 * samples as u64, "{} bytes", trajectory.0);
    assert!(timing.0 > 20 * samples as u64, "{} bytes", timing.0);
    println!("peak_rss_kb={}", own_peak_rss_kb());
}

/// The peak RSS of the run-hw probe for `seconds` [kB].
fn hw_probe_peak_rss_kb(seconds: f64) -> i64 {
    child_probe_peak_rss_kb("long_runs::run_hw_memory_probe", HW_PROBE_SECONDS, seconds)
}

/// Issue 30, item 4: the record, the reference and the timing buffer were
/// reserved per sample (about 950 B a sample: 1.1 GB resident for 10 h at
/// h = 10 ms). Now a 600 s session at 1 kHz (600 001 periods; 570 MB of
/// records if they were kept) peaks within 5 MB of a 60 s one, streamed
/// into nothing, so the test writes no file.
#[test]
#[cfg_attr(debug_assertions, ignore = "600 s at 1 kHz: release only")]
fn run_hw_memory_does_not_grow_with_the_duration() {
    let short = hw_probe_peak_rss_kb(60.0);
    let long = hw_probe_peak_rss_kb(600.0);
    eprintln!("run-hw peak RSS: 60 s {short} kB, 600 s {long} kB");
    assert!(
        long - short < 5 * 1024,
        "peak RSS grew by {} kB from 60 s to 600 s",
        long - short
    );
}

/// One hour at 1 kHz against the lock-step robot (3 600 001 periods) stays
/// under 100 MB resident. Ignored: it takes about two minutes
/// (`cargo test --release --test cli -- --ignored a_one_hour_session`);
/// [`run_hw_memory_does_not_grow_with_the_duration`] is the check CI runs.
#[test]
#[ignore = "takes about two minutes: run with --ignored"]
fn a_one_hour_session_at_1_khz_stays_under_100_mb() {
    let rss_kb = hw_probe_peak_rss_kb(3600.0);
    eprintln!("run-hw 1-hour session at 1 kHz: peak RSS {rss_kb} kB");
    assert!(rss_kb < 100 * 1024, "peak RSS {rss_kb} kB ≥ 100 MB");
}

#[test]
fn a_run_that_would_not_fit_on_the_disk_is_refused_before_it_starts() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("never");
    let started = std::time::Instant::now();
    let o = Command::new(BIN)
        .args([
            "simulate",
            "--ref",
            "data/steps.csv",
            "--duration",
            "9e6",
            "--out",
        ])
        .arg(&out)
        .current_dir(repo())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    for needle in ["9000000 s", "would need about", "trajectory.csv", "free at"] {
        assert!(err.contains(needle), "`{needle}` not in: {err}");
    }
    assert!(
        !err.contains("panicked") && !err.contains("backtrace"),
        "{err}"
    );
    assert!(!out.exists());
    // Refused at once, not after simulating.
    assert!(started.elapsed().as_secs_f64() < 10.0);
}

#[test]
fn a_duration_beyond_countable_samples_is_a_one_line_error() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("never");
    let o = Command::new(BIN)
        .args([
            "simulate",
            "--ref",
            "data/steps.csv",
            "--duration",
            "1e300",
            "--out",
        ])
        .arg(&out)
        .current_dir(repo())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(
        err.contains("run.duration") && err.contains("samples"),
        "{err}"
    );
    assert!(!out.exists());
}

/// `simulate`'s streamed run against the in-memory engine on the same
/// effective configuration: `trajectory.csv` byte for byte once the
/// wall-clock `qp_us` column is blanked, and `summary.json`'s deterministic
/// metrics equal to `summarise` of the record bit for bit.
#[test]
fn the_streamed_run_writes_what_the_engine_records() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let config = repo().join("experiments/paper.toml");
    let request = SimulateRequest {
        config_files: vec![config.clone()],
        overrides: Overrides {
            reference_file: Some(repo().join("data/steps.csv").display().to_string()),
            ..Default::default()
        },
        out: Some(out.clone()),
        force: false,
    };
    let outcome = simulate(&request, &mut |_, _| {}).unwrap();
    let c = puma_mpc::config::parse(
        &std::fs::read_to_string(out.join("config.toml")).unwrap(),
        "config.toml",
    )
    .unwrap();
    let reference = load_reference(&c).unwrap();
    let effective = EffectiveConfig::new(c, reference.end_time(), "t").unwrap();
    assert_eq!(&effective, &outcome.config);
    let record = run_closed_loop(&effective, &reference).unwrap();
    assert_eq!(outcome.samples, record.samples.len());
    assert_eq!(outcome.figures.samples.len(), record.samples.len());

    let blank_qp_us = |text: &str| -> String {
        text.lines()
            .map(|l| {
                let mut f: Vec<&str> = l.split(',').collect();
                f[31] = "";
                f.join(",")
            })
            .collect::<Vec<_>>()
            .join("\n")
    };
    let mut want = Vec::new();
    write_trajectory_csv(&mut want, &record).unwrap();
    let got = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    assert_eq!(
        blank_qp_us(&got),
        blank_qp_us(&String::from_utf8(want).unwrap())
    );

    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let want = serde_json::to_value(summarise(&record)).unwrap();
    for key in [
        "rms_error",
        "max_abs_error",
        "iae",
        "max_abs_u",
        "max_abs_tau",
        "constraint_violation_max",
        "non_optimal_steps",
    ] {
        assert_eq!(json[key], want[key], "{key}");
    }
    // The same numbers the outcome reports, read back exactly.
    let rms: Vec<f64> = json["rms_error"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(rms, outcome.summary.rms_error.to_vec());
}

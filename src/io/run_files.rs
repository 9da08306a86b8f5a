//! The files of a run directory: `trajectory.csv`, `summary.json` and
//! `config.toml`.
//!
//! Numbers are written in Rust's shortest round-trip form, so reading them
//! back gives the recorded `f64` bit for bit. [`TrajectoryCsv`] writes
//! `trajectory.csv` row by row as a run goes (`simulate`), and
//! [`check_free_space`] refuses a run whose file would not fit on the disk.

use std::io::Write;
use std::path::Path;

use crate::config::EffectiveConfig;
use crate::sim::record::{RunEnd, RunRecord, SampleRecord, SampleSink, Summary, PLOT_SAMPLES};

/// The column names of `trajectory.csv` of an arm of `n` joints, in order.
pub fn trajectory_columns(n: usize) -> Vec<String> {
    let mut c = vec!["t".to_string()];
    for name in ["qref", "q", "e", "u", "tau"] {
        c.extend((1..=n).map(|j| format!("{name}{j}")));
    }
    c.extend(["qp_us", "qp_iters", "qp_active", "qp_status"].map(String::from));
    c
}

/// The columns `run-hw` appends to `trajectory.csv` for a robot that
/// measures its joint torques (a Franka's τ_J): `tau_J1..tau_Jn`, after
/// [`trajectory_columns`], which keep their places.
pub fn measured_torque_columns(n: usize) -> Vec<String> {
    (1..=n).map(|j| format!("tau_J{j}")).collect()
}

/// Writes one `trajectory.csv` row (columns [`trajectory_columns`], then
/// [`measured_torque_columns`] when `measured`: NaN where the sample has
/// none).
fn write_row<W: Write>(w: &mut W, s: &SampleRecord, measured: bool) -> std::io::Result<()> {
    write!(w, "{}", s.t)?;
    for block in [&s.q_ref, &s.q, &s.e, &s.u, &s.tau] {
        for v in block {
            write!(w, ",{v}")?;
        }
    }
    write!(
        w,
        ",{},{},{},{}",
        s.qp_us,
        s.qp_iters,
        s.qp_active,
        s.qp_status.map_or("none", |st| st.as_str())
    )?;
    if measured {
        let n = s.tau.len();
        for j in 0..n {
            let v = s.tau_measured.map_or(f64::NAN, |t| t[j]);
            write!(w, ",{v}")?;
        }
    }
    writeln!(w)
}

/// Writes the per-sample record as CSV (columns [`trajectory_columns`];
/// `qp_status` is `none` for outer loops without a QP).
pub fn write_trajectory_csv<W: Write>(out: W, record: &RunRecord) -> std::io::Result<()> {
    let mut w = TrajectoryCsv::new(out, record.bounds.joints())?;
    for s in &record.samples {
        w.push(s)?;
    }
    w.finish().map(|_| ())
}

/// `trajectory.csv` written as a run goes: the header at once, then one
/// row per [`SampleSink::push`] through a buffer, in the same format as
/// [`write_trajectory_csv`] (byte for byte).
#[derive(Debug)]
pub struct TrajectoryCsv<W: Write> {
    out: std::io::BufWriter<Landed<W>>,
    rows: usize,
    /// Whether the measured-torque columns follow.
    measured: bool,
}

impl<W: Write> TrajectoryCsv<W> {
    /// Starts the file of an arm of `n` joints: writes the header.
    pub fn new(out: W, n: usize) -> std::io::Result<Self> {
        Self::with_columns(out, n, false)
    }

    /// Starts the file of an arm of `n` joints with, when `measured`, the
    /// [`measured_torque_columns`] after the others.
    pub fn with_columns(out: W, n: usize, measured: bool) -> std::io::Result<Self> {
        let mut out = std::io::BufWriter::with_capacity(1 << 16, Landed::new(out));
        let mut columns = trajectory_columns(n);
        if measured {
            columns.extend(measured_torque_columns(n));
        }
        writeln!(out, "{}", columns.join(","))?;
        Ok(TrajectoryCsv {
            out,
            rows: 0,
            measured,
        })
    }

    /// Rows handed to the file so far (some may still be in its buffer).
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Whole rows the underlying writer has taken (the header not
    /// counted): on a file, the rows on the disk, whatever failed after.
    pub fn rows_landed(&self) -> u64 {
        self.out.get_ref().lines().saturating_sub(1)
    }

    /// Flushes the buffer to the underlying writer.
    pub fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }

    /// Flushes the buffer; gives the writer back.
    pub fn finish(self) -> std::io::Result<W> {
        self.out
            .into_inner()
            .map(Landed::into_inner)
            .map_err(|e| e.into_error())
    }
}

/// A writer that counts the bytes and the lines (newlines) its inner
/// writer has taken: behind a `BufWriter`, what has really reached the
/// file, as opposed to what was handed to the buffer. A write that fails
/// part-way (a full disk) counts exactly the part the file took.
#[derive(Debug)]
pub struct Landed<W> {
    inner: W,
    bytes: u64,
    lines: u64,
}

impl<W> Landed<W> {
    /// Counts what `inner` takes from now on.
    pub fn new(inner: W) -> Self {
        Landed {
            inner,
            bytes: 0,
            lines: 0,
        }
    }

    /// Bytes taken.
    pub fn bytes(&self) -> u64 {
        self.bytes
    }

    /// Newlines taken: whole lines.
    pub fn lines(&self) -> u64 {
        self.lines
    }

    /// The inner writer.
    pub fn into_inner(self) -> W {
        self.inner
    }
}

impl<W: Write> Write for Landed<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.bytes += n as u64;
        self.lines += buf[..n].iter().filter(|&&b| b == b'\n').count() as u64;
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

impl<W: Write> SampleSink for TrajectoryCsv<W> {
    fn push(&mut self, sample: &SampleRecord) -> std::io::Result<()> {
        write_row(&mut self.out, sample, self.measured)?;
        self.rows += 1;
        Ok(())
    }
}

/// Bytes per `trajectory.csv` column (its comma included) assumed when
/// checking the free space before a run ([`trajectory_row_bytes`]): 40.
/// Numbers are written in Rust's shortest round-trip decimal form, which
/// writes small numbers in full (1e-20 is 22 characters), so the width
/// follows the values. Measured means (six joints, 35 columns): 31.0 B
/// (1084 B a row) for `experiments/paper.toml` on `data/steps.csv` over
/// 60 s; 32.1 B (1124 B) over a 1-hour PD session on the lock-step robot;
/// 38.7 B (1354 B) for the paper's tuning over 330 s, errors settled to
/// 1e-22, the widest seen. 40 B is a full 17-digit value down to 1e-20
/// with its sign and comma. A robot's measured angles carry noise far
/// above that, so a hardware run writes narrower rows; a noise-free
/// simulation that settles further writes wider ones (rows of 2.9 kB were
/// seen at the end of the 330 s run).
pub const TRAJECTORY_COLUMN_BYTES: u64 = 40;

/// Bytes assumed per `trajectory.csv` row of an arm of `joints` joints:
/// its `5·joints + 5` columns ([`trajectory_columns`]) at
/// [`TRAJECTORY_COLUMN_BYTES`] each (1400 B for six joints).
pub fn trajectory_row_bytes(joints: usize) -> u64 {
    (5 * joints as u64 + 5) * TRAJECTORY_COLUMN_BYTES
}

/// Bytes assumed for a run directory's figures (`tracking`, `errors`,
/// `effort`, PNG and SVG) of a run of `samples` samples on `joints`
/// joints, with `summary.json` and `config.toml`. The SVGs carry one
/// point per plotted sample (at most [`PLOT_SAMPLES`]) on each of the
/// `3·joints + 4` curves: measured for six joints, 8.6 B a point over 60 s
/// at h = 10 ms (6001 samples, 1.14 MB for the three) and 4.1 B over
/// 330 s (32 768 plotted, 2.99 MB), taken as 12 B, beside 80 kB of axes
/// and text each; a PNG is bounded by its pixels, at most 85 kB measured
/// for six joints, taken as 300 kB per figure for each six joints. So
/// 1.2 MB assumed for a 0.5 s run (0.24 MB measured), 2.8 MB for 60 s
/// (1.35 MB) and 9.9 MB from 32 768 samples on (3.2 MB at 330 s), where a
/// fixed 20 MB was assumed before.
pub fn figures_bytes(samples: usize, joints: usize) -> u64 {
    let curves = 3 * joints as u64 + 4;
    let points = samples.min(PLOT_SAMPLES) as u64;
    let png = 3 * 300_000 * (joints as u64).div_ceil(6).max(1);
    let svg = 3 * 80_000 + 12 * curves * points;
    let small = 64_000;
    png + svg + small
}

/// Free space (bytes available to this user) on the file system holding
/// `path` (or its nearest existing ancestor), from `statvfs`; `None` when
/// it cannot be read.
pub fn free_space(path: &Path) -> Option<u64> {
    use std::os::unix::ffi::OsStrExt;
    let mut p = path;
    while !p.exists() {
        match p.parent() {
            Some(q) if !q.as_os_str().is_empty() => p = q,
            _ => {
                p = Path::new(".");
                break;
            }
        }
    }
    let c = std::ffi::CString::new(p.as_os_str().as_bytes()).ok()?;
    let mut st = std::mem::MaybeUninit::<libc::statvfs>::zeroed();
    // SAFETY: `c` is a NUL-terminated path and `st` a writable statvfs.
    let rc = unsafe { libc::statvfs(c.as_ptr(), st.as_mut_ptr()) };
    if rc != 0 {
        return None;
    }
    // SAFETY: statvfs returned 0, so it filled `st`.
    let st = unsafe { st.assume_init() };
    // The field types differ between platforms (u32 or u64).
    #[allow(clippy::unnecessary_cast)]
    let (blocks, size) = (st.f_bavail as u64, st.f_frsize as u64);
    Some(blocks.saturating_mul(size))
}

/// A size in bytes for a person: B, kB, MB, GB, TB, PB, EB (powers of
/// 1000), one decimal.
pub fn human_bytes(bytes: f64) -> String {
    let units = ["B", "kB", "MB", "GB", "TB", "PB", "EB"];
    let mut v = bytes;
    let mut i = 0;
    while v >= 1000.0 && i + 1 < units.len() {
        v /= 1000.0;
        i += 1;
    }
    if i == 0 {
        format!("{v:.0} B")
    } else {
        format!("{v:.1} {}", units[i])
    }
}

/// The estimated size of a run directory of `rows` samples on `joints`
/// joints: `trajectory.csv` ([`trajectory_row_bytes`]) and the figures
/// ([`figures_bytes`]), bytes.
pub fn estimated_run_bytes(rows: usize, joints: usize) -> f64 {
    rows as f64 * trajectory_row_bytes(joints) as f64 + figures_bytes(rows, joints) as f64
}

/// Refuses, in one line, a run of `rows` samples on `joints` joints
/// (`what` names it, e.g. `--duration 1e9 s at h = 0.01 s`) whose files
/// would not fit in the free space at `dir` ([`estimated_run_bytes`]);
/// passes when the free space cannot be read.
pub fn check_free_space(dir: &Path, rows: usize, joints: usize, what: &str) -> Result<(), String> {
    let need = estimated_run_bytes(rows, joints);
    match free_space(dir) {
        Some(free) if need > free as f64 => Err(format!(
            "{what}: its files would need about {} (trajectory.csv, {rows} rows at about {} bytes each, and the figures), \
             more than the {} free at {}; shorten the duration or write elsewhere with --out",
            human_bytes(need),
            trajectory_row_bytes(joints),
            human_bytes(free as f64),
            dir.display()
        )),
        _ => Ok(()),
    }
}

/// `summary.json`: the metrics and, under `config`, the effective
/// configuration (non-finite numbers, such as absent bounds written as inf,
/// become `null`, as JSON has no infinity).
pub fn summary_json(summary: &Summary, config: &EffectiveConfig) -> serde_json::Value {
    let mut v = serde_json::to_value(summary).unwrap_or(serde_json::Value::Null);
    if let serde_json::Value::Object(map) = &mut v {
        map.insert(
            "config".to_string(),
            serde_json::to_value(config.config()).unwrap_or(serde_json::Value::Null),
        );
    }
    v
}

/// `summary.json`'s `end`: how the run ended, against the samples its
/// configuration asked for: `status` (`completed` or `diverged`),
/// `samples`, `samples_planned`, and for a diverged run `diverged_at` (s)
/// and `reason` (one line; `cause` holds the same as data).
pub fn end_json(end: &RunEnd, samples_planned: usize) -> serde_json::Value {
    let diverged = end.diverged_at.is_some();
    serde_json::json!({
        "status": if diverged { "diverged" } else { "completed" },
        "samples": end.samples,
        "samples_planned": samples_planned,
        "diverged_at": end.diverged_at,
        "reason": end.cause.map(|c| c.to_string()),
        "cause": end.cause,
    })
}

/// Writes `trajectory.csv`, `summary.json` and `config.toml` into `dir`.
pub fn write_run_files(
    dir: &Path,
    record: &RunRecord,
    summary: &Summary,
    config: &EffectiveConfig,
) -> std::io::Result<()> {
    write_trajectory_csv(std::fs::File::create(dir.join("trajectory.csv"))?, record)?;
    write_summary_files(dir, summary, &RunEnd::of_record(record), config)
}

/// Writes `summary.json` (with how the run ended, [`end_json`]) and
/// `config.toml` into `dir` (a streamed run's `trajectory.csv` is already
/// there).
pub fn write_summary_files(
    dir: &Path,
    summary: &Summary,
    end: &RunEnd,
    config: &EffectiveConfig,
) -> std::io::Result<()> {
    let mut v = summary_json(summary, config);
    if let serde_json::Value::Object(map) = &mut v {
        map.insert("end".to_string(), end_json(end, config.n_samples()));
    }
    let json = serde_json::to_string_pretty(&v).map_err(std::io::Error::other)?;
    std::fs::write(dir.join("summary.json"), json + "\n")?;
    std::fs::write(dir.join("config.toml"), config.to_toml())?;
    Ok(())
}

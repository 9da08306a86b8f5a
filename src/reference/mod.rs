//! Joint reference trajectories: setpoint tables through a reference filter, and given trajectories interpolated to the sample times.
//!
//! A reference CSV (with header, columns found by name) is one of two forms,
//! told apart by the columns present:
//! - setpoints `t,q1..q6`: each row is a new set of joint targets from time t
//!   on, the first row (t = 0) the start pose; they pass through the
//!   critically damped filter of [`filter`] (time constant
//!   `reference.time_constant`, default 0.2 s; why that value is explained
//!   on [`ReferenceConfig::time_constant`]);
//! - trajectory `t,q1..q6,qd1..qd6,qdd1..qdd6`: used as given, interpolated
//!   as [`trajectory`] says (cubic Hermite by default).
//!
//! Every value is checked (finite, times strictly increasing from 0,
//! positions inside the joint limits, at least two rows), and errors name the
//! file, line and column in one line. A run reads the reference at its
//! sample times through a [`ReferenceWindow`], refilled a few thousand
//! samples at a time, so the controller's per-sample reads (current point
//! and horizon preview) are slices, nothing is allocated in the loop, and
//! memory does not grow with the duration; [`SampledReference`] holds a
//! whole run's samples at once (for `run-hw` and `bench-qp`).

pub mod filter;
pub mod settings;
pub mod trajectory;

use std::path::Path;

use crate::io::{read_numeric_table_from, InputError, TableSpec};
use crate::robot::JointVector;
pub use filter::SetpointFilter;
pub use settings::{ExtraColumns, Interpolation, ReferenceConfig};
pub use trajectory::TrajectoryTable;

/// Joint limits: (lower, upper) per joint (rad).
/// Their length is the arm's number of joints n.
pub type JointLimits = (JointVector, JointVector);

/// The reference at one instant: q_d, q̇_d, q̈_d.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RefPoint {
    /// Joint angles q_d (rad).
    pub q: JointVector,
    /// Joint velocities q̇_d (rad/s).
    pub qd: JointVector,
    /// Joint accelerations q̈_d (rad/s²).
    pub qdd: JointVector,
}

impl RefPoint {
    /// At rest at q = 0, for n joints.
    pub fn zeros(n: usize) -> Self {
        let z = JointVector::zeros(n);
        RefPoint {
            q: z,
            qd: z,
            qdd: z,
        }
    }

    /// At rest at `q`.
    pub fn at_rest(q: JointVector) -> Self {
        let z = JointVector::zeros(q.len());
        RefPoint { q, qd: z, qdd: z }
    }
}

/// A bad reference file: the shared one-line input error
/// (`file:line: column `name`: reason`).
pub type ReferenceError = InputError;

/// Which of the two file forms a reference came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReferenceForm {
    /// `t,q1..qn` through the setpoint filter.
    Setpoints,
    /// `t,q1..qn,qd1..qdn,qdd1..qddn` interpolated.
    Trajectory,
}

#[derive(Clone, Debug)]
enum Source {
    Setpoints(SetpointFilter),
    Trajectory(TrajectoryTable),
}

/// A joint reference defined at every time.
#[derive(Clone, Debug)]
pub struct Reference {
    source: Source,
    sha256: String,
}

/// Fewest data rows a reference file may have: a start pose and one more.
pub const MIN_ROWS: usize = 2;

impl Reference {
    /// Reads and checks a reference CSV (either form).
    pub fn from_csv(
        path: &Path,
        limits: &JointLimits,
        config: &ReferenceConfig,
    ) -> Result<Self, ReferenceError> {
        let file = path.display().to_string();
        let text = std::fs::read(path)
            .map_err(|e| InputError::in_file(&file, format!("cannot open: {e}")))?;
        Self::from_csv_bytes(&text, &file, limits, config)
    }

    /// As [`Reference::from_csv`], from text; `file` names it in errors.
    pub fn from_csv_text(
        text: &str,
        file: &str,
        limits: &JointLimits,
        config: &ReferenceConfig,
    ) -> Result<Self, ReferenceError> {
        Self::from_csv_bytes(text.as_bytes(), file, limits, config)
    }

    /// As [`Reference::from_csv`], from the file's bytes (not necessarily
    /// UTF-8: invalid text is an error); `file` names it in errors.
    pub fn from_csv_bytes(
        bytes: &[u8],
        file: &str,
        limits: &JointLimits,
        config: &ReferenceConfig,
    ) -> Result<Self, ReferenceError> {
        let table = read_table(bytes, file, limits, config.extra_columns)?;
        let source = match table.form {
            ReferenceForm::Setpoints => Source::Setpoints(SetpointFilter::new(
                table.times,
                table.points.iter().map(|p| p.q).collect(),
                config.time_constant,
            )),
            ReferenceForm::Trajectory => Source::Trajectory(TrajectoryTable::new(
                table.times,
                table.points,
                config.interpolation,
            )),
        };
        Ok(Reference {
            source,
            sha256: crate::io::sha256_hex(bytes),
        })
    }

    /// A setpoint reference from rows given in code.
    pub fn from_setpoints(times: Vec<f64>, targets: Vec<JointVector>, time_constant: f64) -> Self {
        Reference {
            source: Source::Setpoints(SetpointFilter::new(times, targets, time_constant)),
            sha256: String::new(),
        }
    }

    /// The SHA-256 of the file's bytes, hex (empty for a reference built in
    /// code).
    pub fn sha256(&self) -> &str {
        &self.sha256
    }

    /// The file form.
    pub fn form(&self) -> ReferenceForm {
        match self.source {
            Source::Setpoints(_) => ReferenceForm::Setpoints,
            Source::Trajectory(_) => ReferenceForm::Trajectory,
        }
    }

    /// The time of the last row (s).
    pub fn end_time(&self) -> f64 {
        let times = match &self.source {
            Source::Setpoints(f) => f.times(),
            Source::Trajectory(t) => t.times(),
        };
        times[times.len() - 1]
    }

    /// The same reference started from `q0` (`run-hw`: the robot's first
    /// State is the start pose). Setpoints: the filter starts at rest at
    /// `q0` and moves, through the filter, to the first row's target and
    /// on. A trajectory is used as given, so it must start within
    /// `tolerance` [rad] of `q0` on every joint; otherwise the error says
    /// by how much it does not.
    pub fn starting_at(&self, q0: &JointVector, tolerance: f64) -> Result<Reference, String> {
        match &self.source {
            Source::Setpoints(f) => Ok(Reference {
                source: Source::Setpoints(f.starting_at(q0)),
                sha256: self.sha256.clone(),
            }),
            Source::Trajectory(_) => {
                let d = self.start() - q0;
                match (0..d.len()).find(|&j| d[j].is_nan() || d[j].abs() > tolerance) {
                    None => Ok(self.clone()),
                    Some(j) => Err(format!(
                        "the trajectory starts with q{} = {} rad, {:.4} rad from the robot's {} rad \
                         (more than {tolerance} rad); a trajectory is used as given: start the robot \
                         at its first row, or give setpoints, which are moved to the robot's pose",
                        j + 1,
                        self.start()[j],
                        d[j].abs(),
                        q0[j]
                    )),
                }
            }
        }
    }

    /// Half of each joint's range of motion, (max q_d − min q_d) / 2, over
    /// 2001 instants spread evenly from 0 to the last row (what the
    /// `joint-pd` loop's default gains scale with).
    pub fn half_range(&self) -> JointVector {
        let start = self.start();
        let (mut lo, mut hi) = (start, start);
        let end = self.end_time();
        for k in 1..=2000 {
            let q = self.eval(end * k as f64 / 2000.0).q;
            for j in 0..q.len() {
                lo[j] = lo[j].min(q[j]);
                hi[j] = hi[j].max(q[j]);
            }
        }
        (hi - lo) * 0.5
    }

    /// The start pose q_d(0).
    pub fn start(&self) -> JointVector {
        self.eval(0.0).q
    }

    /// q_d, q̇_d, q̈_d at time t.
    pub fn eval(&self, t: f64) -> RefPoint {
        match &self.source {
            Source::Setpoints(f) => f.eval(t),
            Source::Trajectory(tr) => tr.eval(t),
        }
    }

    /// Checks that q_d at t = k h, k = 0..n, stays inside `limits`, as
    /// [`SampledReference::check_limits`] of [`Reference::sample`] but
    /// without holding the samples.
    pub fn check_sampled_limits(
        &self,
        h: f64,
        n: usize,
        limits: &JointLimits,
        file: &str,
    ) -> Result<(), ReferenceError> {
        (0..n).try_for_each(|k| check_point(k, &self.eval(k as f64 * h), h, limits, file))
    }

    /// The samples t = k h, k = 0..n, read through a window of `chunk` +
    /// `lookahead` samples refilled as a run goes (what the closed loop
    /// reads: memory independent of n).
    pub fn window(&self, h: f64, n: usize, chunk: usize, lookahead: usize) -> ReferenceWindow<'_> {
        let lookahead = lookahead.max(1);
        ReferenceWindow {
            reference: self,
            h,
            n,
            lookahead,
            size: chunk.max(1) + lookahead,
            start: 0,
            points: Vec::with_capacity((chunk.max(1) + lookahead).min(n)),
        }
    }

    /// The reference at t = k h for k = 0..n (sample times computed as k·h,
    /// never accumulated).
    pub fn sample(&self, h: f64, n: usize) -> SampledReference {
        SampledReference {
            h,
            points: (0..n).map(|k| self.eval(k as f64 * h)).collect(),
        }
    }
}

/// The reference at the sample times t = k h, k = 0..n, computed a window
/// at a time ([`Reference::window`]): the same values as
/// [`Reference::sample`], in memory that does not grow with n.
#[derive(Debug)]
pub struct ReferenceWindow<'a> {
    reference: &'a Reference,
    h: f64,
    n: usize,
    lookahead: usize,
    size: usize,
    start: usize,
    points: Vec<RefPoint>,
}

impl ReferenceWindow<'_> {
    /// Samples k .. min(k + lookahead, n) (k < n): the point at k first.
    /// Calls should come with k non-decreasing (a step back refills the
    /// window); the window is refilled in place, without allocating.
    pub fn ahead(&mut self, k: usize) -> &[RefPoint] {
        let k = k.min(self.n.saturating_sub(1));
        let want = (k + self.lookahead).min(self.n);
        if k < self.start || want > self.start + self.points.len() || self.points.is_empty() {
            self.start = k;
            self.points.clear();
            let end = (k + self.size).min(self.n);
            let (r, h) = (self.reference, self.h);
            self.points.extend((k..end).map(|i| r.eval(i as f64 * h)));
        }
        &self.points[k - self.start..want - self.start]
    }
}

fn check_point(
    k: usize,
    p: &RefPoint,
    h: f64,
    limits: &JointLimits,
    file: &str,
) -> Result<(), ReferenceError> {
    for j in 0..p.q.len() {
        if p.q[j] < limits.0[j] || p.q[j] > limits.1[j] {
            return Err(InputError::in_file(
                file,
                format!(
                    "the filtered reference of joint {} leaves its limits [{}, {}] at t = {} s (q = {}); \
                     move the targets away from the limits or lengthen reference.time_constant",
                    j + 1,
                    limits.0[j],
                    limits.1[j],
                    k as f64 * h,
                    p.q[j]
                ),
            ));
        }
    }
    Ok(())
}

/// The reference at the sample times, computed once before a run.
#[derive(Clone, Debug)]
pub struct SampledReference {
    h: f64,
    points: Vec<RefPoint>,
}

impl SampledReference {
    /// The sample period.
    pub fn h(&self) -> f64 {
        self.h
    }

    /// Number of samples held.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether no sample is held.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The reference at sample k (the last one held for k past the end).
    pub fn at(&self, k: usize) -> &RefPoint {
        &self.points[k.min(self.points.len() - 1)]
    }

    /// The samples k+1 ..= k+len, as far as they are held (shorter near the
    /// end of the table; sample with a horizon's margin to avoid that).
    pub fn preview(&self, k: usize, len: usize) -> &[RefPoint] {
        let start = (k + 1).min(self.points.len());
        let end = (k + 1 + len).min(self.points.len());
        &self.points[start..end]
    }

    /// Every sample.
    pub fn points(&self) -> &[RefPoint] {
        &self.points
    }

    /// Checks that the sampled q_d stays inside `limits`; the filter can
    /// overshoot a target at a limit when a new row arrives while moving.
    pub fn check_limits(&self, limits: &JointLimits, file: &str) -> Result<(), ReferenceError> {
        self.points
            .iter()
            .enumerate()
            .try_for_each(|(k, p)| check_point(k, p, self.h, limits, file))
    }
}

struct Table {
    form: ReferenceForm,
    times: Vec<f64>,
    points: Vec<RefPoint>,
}

fn read_table(
    bytes: &[u8],
    file: &str,
    limits: &JointLimits,
    extra_columns: ExtraColumns,
) -> Result<Table, ReferenceError> {
    let n = limits.0.len();
    let positions: Vec<String> = std::iter::once("t".to_string())
        .chain((1..=n).map(|j| format!("q{j}")))
        .collect();
    let rates: Vec<String> = (1..=n)
        .map(|j| format!("qd{j}"))
        .chain((1..=n).map(|j| format!("qdd{j}")))
        .collect();
    // A column of a joint the arm does not have means the file was written
    // for another arm: refuse it rather than drop the joint.
    let extra = format!("q{}", n + 1);
    let spec = TableSpec::new().required(positions.clone()).optional(
        rates
            .iter()
            .cloned()
            .chain([extra.clone()])
            .collect::<Vec<_>>(),
    );
    let table = read_numeric_table_from(bytes, file, &spec)?;
    if table.has_column(&extra) {
        return Err(InputError::at(
            file,
            1,
            &extra,
            format!("the arm has {n} joints; this reference is for an arm with more"),
        ));
    }
    if extra_columns == ExtraColumns::Error {
        if let Some(unknown) = table.passthrough_names().first() {
            return Err(InputError::at(
                file,
                1,
                unknown,
                format!(
                    "unknown column (a reference has t, q1..q{n} and optionally qd1..qd{n}, qdd1..qdd{n}; --ref-extra-columns ignore or \
                     reference.extra_columns = \"ignore\" reads past it)"
                ),
            ));
        }
    }
    // Any rate column makes it a trajectory, which then needs all of them.
    let form = if rates.iter().any(|c| table.has_column(c)) {
        if let Some(missing) = rates.iter().find(|c| !table.has_column(c)) {
            return Err(InputError::at(
                file,
                1,
                missing,
                format!("missing column (a trajectory needs qd1..qd{n} and qdd1..qdd{n})"),
            ));
        }
        ReferenceForm::Trajectory
    } else {
        ReferenceForm::Setpoints
    };
    let index = |name: &str| table.column_index(name).unwrap_or(0);
    let t_col = index("t");
    let q_cols: Vec<usize> = (1..=n).map(|j| index(&format!("q{j}"))).collect();
    let qd_cols: Vec<usize> = (1..=n).map(|j| index(&format!("qd{j}"))).collect();
    let qdd_cols: Vec<usize> = (1..=n).map(|j| index(&format!("qdd{j}"))).collect();

    let mut times = Vec::with_capacity(table.n_rows());
    let mut points = Vec::with_capacity(table.n_rows());
    for r in 0..table.n_rows() {
        let row = table.row(r);
        let line = table.line(r);
        let t = row[t_col];
        match times.last() {
            None if t != 0.0 => {
                return Err(InputError::at(
                    file,
                    line,
                    "t",
                    format!("the first row must be at t = 0 (it is the start pose), not {t}"),
                ))
            }
            Some(&prev) if t <= prev => {
                return Err(InputError::at(
                    file,
                    line,
                    "t",
                    format!("{t} does not increase on the previous row's {prev} (times must strictly increase)"),
                ))
            }
            _ => {}
        }
        let mut p = RefPoint::zeros(n);
        for j in 0..n {
            let q = row[q_cols[j]];
            if q < limits.0[j] || q > limits.1[j] {
                return Err(InputError::at(
                    file,
                    line,
                    &positions[1 + j],
                    format!(
                        "{q} rad is outside joint {}'s limits [{}, {}]",
                        j + 1,
                        limits.0[j],
                        limits.1[j]
                    ),
                ));
            }
            p.q[j] = q;
            if form == ReferenceForm::Trajectory {
                p.qd[j] = row[qd_cols[j]];
                p.qdd[j] = row[qdd_cols[j]];
            }
        }
        times.push(t);
        points.push(p);
    }
    if times.len() < MIN_ROWS {
        return Err(InputError::in_file(
            file,
            format!(
                "too few rows: {} data row(s), at least {MIN_ROWS} needed (the start pose at t = 0 and one more)",
                times.len()
            ),
        ));
    }
    Ok(Table {
        form,
        times,
        points,
    })
}

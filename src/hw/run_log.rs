//! The records of a `run-hw` session, streamed to their files while it runs:
//! `trajectory.csv` (one row per sample) and `timing.csv` (one row per
//! answered State, judged by [`Judge`] a few rows behind), with the metrics,
//! the figures' bounded copy and the deadline statistics accumulated as the
//! rows pass. A hardware run cannot be repeated, so its records go to their
//! final place as they are made, and memory does not grow with the
//! session's length.
//!
//! The loop must neither allocate nor wait on a disk, so it hands each
//! record to a bounded queue ([`LOG_QUEUE`] entries, allocated before the
//! session) with a `try_send` that never blocks; a writer thread formats
//! and writes. A full queue (the disk stalled for seconds) or a failed
//! write makes the hand-over fail, and the loop stops the robot with the
//! reason: a session whose records are being lost is not run on.

use std::io::{self, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;

use super::deadline::Judge;
use super::period::{TimingRow, TimingSink};
use super::realtime::LoopOutcome;
use super::timing::{DeadlineAccumulator, DeadlineStats, TimingCsv, EXACT_TIMES};
use crate::io::run_files::TrajectoryCsv;
use crate::robot::JointVector;
use crate::sim::record::{
    DecimatedRecord, QpTimes, RecordBounds, RunRecord, SampleRecord, SampleSink, Summary,
    SummaryAccumulator, PLOT_SAMPLES,
};

/// How many records may wait for the writer: 16 384, eight seconds of a
/// 1 kHz session (two records a period), about 10 MB allocated once.
pub const LOG_QUEUE: usize = 1 << 14;

/// One record for the writer.
#[derive(Clone, Copy, Debug)]
// The queue holds them by value: boxing would allocate in the loop.
#[allow(clippy::large_enum_variant)]
enum Entry {
    Sample(SampleRecord),
    Timing(TimingRow),
}

/// Why a record could not be handed to the writer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LogRefused {
    /// The queue is full: the writer is [`LOG_QUEUE`] records behind.
    Behind,
    /// The writer has stopped (a write failed).
    WriterStopped,
}

impl LogRefused {
    /// The reason as a static phrase (for a trip reason: nothing allocated).
    pub fn what(self) -> &'static str {
        match self {
            LogRefused::Behind => "the log writer fell behind, the disk too slow",
            LogRefused::WriterStopped => "writing the logs failed",
        }
    }
}

/// The loop's end of the log: never allocates, and never blocks but
/// behind a lock-step robot, which waits for every answer: there the loop
/// has no deadline and waits for the writer rather than stop.
#[derive(Clone, Debug)]
pub struct LogSender {
    queue: SyncSender<Entry>,
    wait_when_full: bool,
    /// Set by the writer when a file has failed.
    failed: Arc<AtomicBool>,
}

impl LogSender {
    /// Queues the record; refuses it when the queue is full, and, the
    /// record queued all the same, once a file has failed: the writer goes
    /// on writing the other file, so that it holds every record up to the
    /// loop's stop.
    fn send(&self, e: Entry) -> Result<(), LogRefused> {
        let queued = if self.wait_when_full {
            self.queue.send(e).map_err(|_| LogRefused::WriterStopped)
        } else {
            self.queue.try_send(e).map_err(|e| match e {
                TrySendError::Full(_) => LogRefused::Behind,
                TrySendError::Disconnected(_) => LogRefused::WriterStopped,
            })
        };
        queued?;
        if self.failed.load(Ordering::Relaxed) {
            return Err(LogRefused::WriterStopped);
        }
        Ok(())
    }

    /// Hands one `trajectory.csv` sample to the writer.
    pub fn sample(&self, s: &SampleRecord) -> Result<(), LogRefused> {
        self.send(Entry::Sample(*s))
    }
}

impl TimingSink for LogSender {
    fn record(&mut self, row: &TimingRow) -> Result<(), &'static str> {
        self.send(Entry::Timing(*row)).map_err(LogRefused::what)
    }
}

/// What the writer keeps while the session runs.
struct RunLog<T: Write, U: Write> {
    trajectory: TrajectoryCsv<T>,
    summary: SummaryAccumulator,
    figures: DecimatedRecord,
    step_us: QpTimes,
    timing: TimingCsv<U>,
    judge: Option<Judge>,
    deadline: DeadlineAccumulator,
    last_seq: u64,
    /// The first failure of each file.
    trajectory_error: Option<io::Error>,
    timing_error: Option<io::Error>,
}

impl<T: Write, U: Write> RunLog<T, U> {
    fn failed(&self) -> bool {
        self.trajectory_error.is_some() || self.timing_error.is_some()
    }

    /// Takes one record: into the statistics always, into its file unless
    /// that file has failed (the other goes on).
    fn take(&mut self, e: &Entry) {
        match e {
            Entry::Sample(s) => {
                self.summary.add(s);
                self.figures.add(s);
                self.step_us.push(s.step_us);
                if self.trajectory_error.is_none() {
                    if let Err(error) = self.trajectory.push(s) {
                        self.trajectory_error = Some(error);
                    }
                }
            }
            Entry::Timing(r) => {
                self.last_seq = r.seq;
                let (timing, deadline, error) =
                    (&mut self.timing, &mut self.deadline, &mut self.timing_error);
                let mut write = |r: &TimingRow| write_timing(timing, deadline, error, r);
                match &mut self.judge {
                    Some(j) => j.push(r, &mut write),
                    None => write(r),
                }
            }
        }
    }
}

/// Counts a judged row into the statistics and writes it, unless the file
/// has failed already (its first error is kept).
fn write_timing<U: Write>(
    timing: &mut TimingCsv<U>,
    deadline: &mut DeadlineAccumulator,
    error: &mut Option<io::Error>,
    r: &TimingRow,
) {
    deadline.add(r);
    if error.is_none() {
        if let Err(e) = timing.push(r) {
            *error = Some(e);
        }
    }
}

/// What became of one of the session's files.
#[derive(Debug)]
pub struct FileRecord {
    /// `trajectory.csv` or `timing.csv`.
    pub file: &'static str,
    /// Whole rows the file took (on a disk: the rows on it), the header
    /// not counted. A failed write leaves the rows before it, and at most
    /// a torn last line.
    pub rows_landed: u64,
    /// The first write or flush of this file that failed, if one did.
    pub error: Option<io::Error>,
}

impl FileRecord {
    /// Whether every row handed to it reached it.
    pub fn whole(&self) -> bool {
        self.error.is_none()
    }
}

/// The session's records once it has ended.
#[derive(Debug)]
pub struct SessionRecords<T, U> {
    /// The metrics of `trajectory.csv` (as `simulate`'s `summary.json`).
    pub summary: Summary,
    /// The bounded copy of the samples the figures are drawn from.
    pub figures: RunRecord,
    /// Samples handed to `trajectory.csv` (see [`Self::trajectory`] for
    /// how many reached it).
    pub samples: usize,
    /// The deadline statistics (`summary.json`'s `deadline`).
    pub deadline: DeadlineStats,
    /// What became of `trajectory.csv`.
    pub trajectory: FileRecord,
    /// What became of `timing.csv`.
    pub timing: FileRecord,
    /// The writers, flushed (None after a failure).
    pub files: Option<(T, U)>,
}

impl<T, U> SessionRecords<T, U> {
    /// The first failure of either file, if one failed.
    pub fn failure(&self) -> Option<&FileRecord> {
        [&self.trajectory, &self.timing]
            .into_iter()
            .find(|f| f.error.is_some())
    }
}

/// The writer thread of a session's records.
pub struct LogWriter<T: Write, U: Write> {
    handle: JoinHandle<RunLog<T, U>>,
    h: f64,
}

/// Starts the writer of a session of period `h` (s) on an arm of `joints`
/// joints: `trajectory` and `timing` get the two CSV files (their headers
/// at once), `bounds` are the controller's for the summary's
/// constraint-violation metric, and `lock_step` says the robot waits for
/// every answer, so that no answer is judged late (see
/// [`LoopOutcome::finish_timing`]) and that the loop may wait for the
/// writer when the queue is full; `measured_torque` adds the robot's
/// measured torques to `trajectory.csv`. Returns the loop's end and the writer.
pub fn start<T, U>(
    trajectory: T,
    timing: U,
    h: f64,
    joints: usize,
    bounds: RecordBounds,
    lock_step: bool,
    measured_torque: bool,
) -> io::Result<(LogSender, LogWriter<T, U>)>
where
    T: Write + Send + 'static,
    U: Write + Send + 'static,
{
    let log = RunLog {
        trajectory: TrajectoryCsv::with_columns(trajectory, joints, measured_torque)?,
        summary: SummaryAccumulator::new(h, bounds, JointVector::zeros(joints)),
        figures: DecimatedRecord::new(h, bounds, PLOT_SAMPLES),
        step_us: QpTimes::with_exact_limit(EXACT_TIMES),
        timing: TimingCsv::new(timing)?,
        judge: (!lock_step).then(|| Judge::new(h)),
        deadline: DeadlineAccumulator::new(),
        last_seq: 0,
        trajectory_error: None,
        timing_error: None,
    };
    let (tx, rx) = sync_channel(LOG_QUEUE);
    let failed = Arc::new(AtomicBool::new(false));
    let flag = failed.clone();
    let handle = std::thread::Builder::new()
        .name("run-hw log".into())
        .spawn(move || write_all(log, rx, &flag))?;
    let sender = LogSender {
        queue: tx,
        wait_when_full: lock_step,
        failed,
    };
    Ok((sender, LogWriter { handle, h }))
}

fn write_all<T: Write, U: Write>(
    mut log: RunLog<T, U>,
    rx: Receiver<Entry>,
    failed: &AtomicBool,
) -> RunLog<T, U> {
    for e in rx.iter() {
        log.take(&e);
        if log.failed() {
            // Every later hand-over fails, and the loop stops; what is
            // queued still goes into the file that works.
            failed.store(true, Ordering::Relaxed);
        }
    }
    log
}

impl<T: Write, U: Write> LogWriter<T, U> {
    /// Waits for the writer and drops what it wrote (a session that never
    /// started: its files are discarded).
    pub fn abandon(self) {
        let _ = self.handle.join();
    }

    /// Waits for the writer to take every record (every [`LogSender`]
    /// must have been dropped), judges the last rows, fills in
    /// `outcome.late`, flushes the files and returns the records.
    pub fn finish(self, outcome: &mut LoopOutcome) -> SessionRecords<T, U> {
        let mut log = match self.handle.join() {
            Ok(log) => log,
            Err(panic) => std::panic::resume_unwind(panic),
        };
        if let Some(judge) = log.judge.take() {
            let next = (outcome.last_received.seq > log.last_seq)
                .then_some((outcome.last_received.seq, outcome.last_received.status));
            let (timing, deadline, error) =
                (&mut log.timing, &mut log.deadline, &mut log.timing_error);
            outcome.late = judge.finish(next, &mut |r| write_timing(timing, deadline, error, r));
        }
        let mut deadline = log.deadline.finish(outcome, self.h);
        deadline.controller_step_us = log.step_us.stats();
        let samples = log.trajectory.rows();
        // Each file flushed, its own error kept: what reached it is counted
        // after the flush, whatever failed.
        let mut trajectory_error = log.trajectory_error;
        if let Err(e) = log.trajectory.flush() {
            trajectory_error.get_or_insert(e);
        }
        let mut timing_error = log.timing_error;
        if let Err(e) = log.timing.flush() {
            timing_error.get_or_insert(e);
        }
        let trajectory = FileRecord {
            file: "trajectory.csv",
            rows_landed: log.trajectory.rows_landed(),
            error: trajectory_error,
        };
        let timing = FileRecord {
            file: "timing.csv",
            rows_landed: log.timing.rows_landed(),
            error: timing_error,
        };
        let files = if trajectory.whole() && timing.whole() {
            match (log.trajectory.finish(), log.timing.finish()) {
                (Ok(t), Ok(u)) => Some((t, u)),
                _ => None,
            }
        } else {
            None
        };
        SessionRecords {
            summary: log.summary.summary(),
            figures: log
                .figures
                .finish(&crate::sim::record::RunEnd::completed(0)),
            samples,
            deadline,
            trajectory,
            timing,
            files,
        }
    }
}

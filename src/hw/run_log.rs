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
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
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
}

impl LogSender {
    fn send(&self, e: Entry) -> Result<(), LogRefused> {
        if self.wait_when_full {
            return self.queue.send(e).map_err(|_| LogRefused::WriterStopped);
        }
        self.queue.try_send(e).map_err(|e| match e {
            TrySendError::Full(_) => LogRefused::Behind,
            TrySendError::Disconnected(_) => LogRefused::WriterStopped,
        })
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

/// A file's writer failed: which file, and how.
#[derive(Debug)]
pub struct LogFailure {
    /// `trajectory.csv` or `timing.csv`.
    pub file: &'static str,
    /// The error.
    pub error: io::Error,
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
    failure: Option<LogFailure>,
}

impl<T: Write, U: Write> RunLog<T, U> {
    fn take(&mut self, e: &Entry) {
        if self.failure.is_some() {
            return;
        }
        match e {
            Entry::Sample(s) => {
                self.summary.add(s);
                self.figures.add(s);
                self.step_us.push(s.step_us);
                if let Err(error) = self.trajectory.push(s) {
                    self.failure = Some(LogFailure {
                        file: "trajectory.csv",
                        error,
                    });
                }
            }
            Entry::Timing(r) => {
                self.last_seq = r.seq;
                let (timing, deadline, failure) =
                    (&mut self.timing, &mut self.deadline, &mut self.failure);
                let mut write = |r: &TimingRow| {
                    deadline.add(r);
                    if failure.is_none() {
                        if let Err(error) = timing.push(r) {
                            *failure = Some(LogFailure {
                                file: "timing.csv",
                                error,
                            });
                        }
                    }
                };
                match &mut self.judge {
                    Some(j) => j.push(r, &mut write),
                    None => write(r),
                }
            }
        }
    }
}

/// The session's records once it has ended.
#[derive(Debug)]
pub struct SessionRecords<T, U> {
    /// The metrics of `trajectory.csv` (as `simulate`'s `summary.json`).
    pub summary: Summary,
    /// The bounded copy of the samples the figures are drawn from.
    pub figures: RunRecord,
    /// Samples written to `trajectory.csv`.
    pub samples: usize,
    /// The deadline statistics (`summary.json`'s `deadline`).
    pub deadline: DeadlineStats,
    /// The writers, flushed (None after a failure).
    pub files: Option<(T, U)>,
    /// The first write that failed, if one did: the records after it are
    /// missing from its file.
    pub failure: Option<LogFailure>,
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
/// writer when the queue is full. Returns the loop's end and the writer.
pub fn start<T, U>(
    trajectory: T,
    timing: U,
    h: f64,
    joints: usize,
    bounds: RecordBounds,
    lock_step: bool,
) -> io::Result<(LogSender, LogWriter<T, U>)>
where
    T: Write + Send + 'static,
    U: Write + Send + 'static,
{
    let log = RunLog {
        trajectory: TrajectoryCsv::new(trajectory, joints)?,
        summary: SummaryAccumulator::new(h, bounds, JointVector::zeros(joints)),
        figures: DecimatedRecord::new(h, bounds, PLOT_SAMPLES),
        step_us: QpTimes::with_exact_limit(EXACT_TIMES),
        timing: TimingCsv::new(timing)?,
        judge: (!lock_step).then(|| Judge::new(h)),
        deadline: DeadlineAccumulator::new(),
        last_seq: 0,
        failure: None,
    };
    let (tx, rx) = sync_channel(LOG_QUEUE);
    let handle = std::thread::Builder::new()
        .name("run-hw log".into())
        .spawn(move || write_all(log, rx))?;
    let sender = LogSender {
        queue: tx,
        wait_when_full: lock_step,
    };
    Ok((sender, LogWriter { handle, h }))
}

fn write_all<T: Write, U: Write>(mut log: RunLog<T, U>, rx: Receiver<Entry>) -> RunLog<T, U> {
    for e in rx.iter() {
        log.take(&e);
        if log.failure.is_some() {
            // Dropping the receiver makes every later hand-over fail, and
            // the loop stop.
            break;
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
            let (timing, deadline, failure) =
                (&mut log.timing, &mut log.deadline, &mut log.failure);
            outcome.late = judge.finish(next, &mut |r| {
                deadline.add(r);
                if failure.is_none() {
                    if let Err(error) = timing.push(r) {
                        *failure = Some(LogFailure {
                            file: "timing.csv",
                            error,
                        });
                    }
                }
            });
        }
        let mut deadline = log.deadline.finish(outcome, self.h);
        deadline.controller_step_us = log.step_us.stats();
        let samples = log.trajectory.rows();
        let mut failure = log.failure;
        let files = match (log.trajectory.finish(), log.timing.finish()) {
            (Ok(t), Ok(u)) if failure.is_none() => Some((t, u)),
            (Err(error), _) => {
                failure.get_or_insert(LogFailure {
                    file: "trajectory.csv",
                    error,
                });
                None
            }
            (_, Err(error)) => {
                failure.get_or_insert(LogFailure {
                    file: "timing.csv",
                    error,
                });
                None
            }
            _ => None,
        };
        SessionRecords {
            summary: log.summary.summary(),
            figures: log
                .figures
                .finish(&crate::sim::record::RunEnd::completed(0)),
            samples,
            deadline,
            files,
            failure,
        }
    }
}

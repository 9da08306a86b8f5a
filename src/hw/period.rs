//! What one answered period leaves behind: [`TimingRow`], written by the
//! real-time loop ([`super::realtime`]) into a [`TimingSink`] and judged by
//! [`super::deadline`]. It sits below both so that neither needs the other's
//! module for it.

use serde::Serialize;

/// One period as the controller saw it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct TimingRow {
    /// The State's seq.
    pub seq: u64,
    /// Robot time of the State, s.
    pub t_robot: f64,
    /// When the State was handed to the loop, s since the first State.
    pub recv_s: f64,
    /// When the Command left, s since the first State.
    pub send_s: f64,
    /// Controller step (State received → Command sent), µs.
    pub compute_us: f64,
    /// Estimated time left to the robot's deadline when the Command left, µs
    /// (see [`super::deadline`]).
    pub slack_us: f64,
    /// The STATUS bits of the State.
    pub status: u32,
    /// Whether the answer was judged late (see [`super::deadline`]).
    pub late: bool,
    /// Of `compute_us`, the controller's step (`PeriodController::step` (`super::realtime`)), µs.
    pub control_us: f64,
    /// Of `compute_us`, sending the Command (`Robot::send` (`super::link`)), µs.
    pub send_us: f64,
}

/// Where the loop puts each [`TimingRow`] as it is made. `record` runs in
/// the real-time loop: it must neither allocate nor block. An error (a
/// static description) means the row could not be kept, and the loop stops
/// the robot: a session whose records are being lost is not run on.
pub trait TimingSink {
    /// Takes one row.
    fn record(&mut self, row: &TimingRow) -> Result<(), &'static str>;
}

/// Every row kept in memory (`run_session`; tests). Pushing past the
/// capacity reserved beforehand allocates.
impl TimingSink for Vec<TimingRow> {
    fn record(&mut self, row: &TimingRow) -> Result<(), &'static str> {
        self.push(*row);
        Ok(())
    }
}

//! The closed-loop simulation: the plant (the nonlinear arm integrated inside each sample), noise and disturbances, and the per-sample record of a run.
//!
//! [`run_closed_loop_into`] is the engine of `simulate` and of every `tune`
//! point: an [`crate::config::EffectiveConfig`] and a
//! [`crate::reference::Reference`] in, each sample given to a
//! [`SampleSink`] as it is made. [`run_closed_loop`] keeps them in a
//! [`RunRecord`], and [`summarise`] turns the record into the metrics of
//! `summary.json`; [`SummaryAccumulator`] computes the same metrics without
//! keeping the samples ([`run_closed_loop_summary`]). [`build_control_loop`]
//! builds the [`crate::control::ControlLoop`] of a configuration (what
//! `run-hw` drives).

pub mod closed_loop;
pub mod friction;
pub mod plant;
pub mod record;

pub use closed_loop::{
    build_control_loop, load_reference, run_closed_loop, run_closed_loop_into,
    run_closed_loop_summary, run_closed_loop_with_progress, RunEnd, SimError,
};
pub use record::{summarise, RunRecord, SampleRecord, SampleSink, Summary, SummaryAccumulator};

//! The closed-loop simulation: the plant (the nonlinear arm integrated inside each sample), noise and disturbances, and the per-sample record of a run.
//!
//! [`run_loop`] is the engine of `simulate` and of every `tune` point: the
//! built parts of a run ([`ClosedLoop`], from [`crate::assembly::Assembly`])
//! in, each sample given to a [`SampleSink`] as it is made. A [`RunRecord`]
//! keeps them, and [`summarise`] turns the record into the metrics of
//! `summary.json`; [`SummaryAccumulator`] computes the same metrics without
//! keeping the samples.

pub mod closed_loop;
pub mod friction;
pub mod plant;
pub mod record;

pub use closed_loop::{run_loop, ClosedLoop, SimError};
pub use plant::PlantEvents;
pub use record::{
    summarise, DivergenceCause, RunEnd, RunRecord, SampleRecord, SampleSink, Summary,
    SummaryAccumulator,
};

//! The closed-loop simulation: the plant (the nonlinear arm integrated inside each sample), noise and disturbances, and the per-sample record of a run.

pub mod closed_loop;
pub mod plant;
pub mod record;

pub use closed_loop::{run_closed_loop, SimError};
pub use record::{summarise, RunRecord, SampleRecord, Summary};

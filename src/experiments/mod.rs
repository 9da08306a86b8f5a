//! The experiment drivers behind the subcommands: `simulate` runs, tuning grids (sharding, resuming, ranking), `bench-qp` cases, and the machine description benchmarks carry.

pub mod grid;
pub mod machine;
pub mod simulate;
pub mod tune;
pub mod tune_points;

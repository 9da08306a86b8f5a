//! The experiment drivers behind the subcommands: `simulate` runs, tuning grids (sharding, resuming, ranking), `bench-qp` cases, scenario sets, the studies of `experiments/README.md`, and the machine description benchmarks carry.

pub mod bench_qp;
pub mod grid;
pub mod identify;
pub mod in_memory;
pub mod machine;
pub mod scenarios;
pub mod simulate;
pub mod study;
pub mod tune;
pub mod tune_points;

//! The experiment drivers behind the subcommands: tuning grids, sharding and ranking; `bench-qp` cases.

pub mod bench_qp;
pub mod grid;
pub mod machine;
pub mod tune;

//! Through the binary: every subcommand end to end, its files and its one-line errors.
//!
//! One test binary per area, so that CI links a few binaries rather than
//! one per file; each module is the file that used to be its own binary.

mod animate;
mod cli_bench_qp;
mod cli_dynamics;
mod cli_study;
mod cli_tune;
mod identify_cli;
mod long_runs;
mod robustness_cli;
mod shipped_data;
mod simulate_cli;
mod study_figure;
mod urdf_cli;
mod verdicts;

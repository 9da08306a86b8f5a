//! Readers, writers and figures: CSV tables, the plotting style, and parsers that never panic.
//!
//! One test binary per area, so that CI links a few binaries rather than
//! one per file; each module is the file that used to be its own binary.

#[path = "../common/run_from_root.rs"]
mod run_from_root;

mod io_csv_table;
mod no_panic;
mod plot_style;
mod svg;

// The unit tests of the library, one module per source file (moved out of
// src/ so that `cargo test` compiles the crate once).
mod unit_config;
mod unit_config_robot;
mod unit_io;
mod unit_io_npy;
mod unit_io_run_dir;
mod unit_io_run_files;
mod unit_plot_animate;
mod unit_plot_feasibility;
mod unit_plot_run_plots;
mod unit_plot_study_plots;
mod unit_plot_style;
mod unit_plot_tune_plots;

//! Readers, writers and figures: CSV tables, the plotting style, and parsers that never panic.
//!
//! One test binary per area, so that CI links a few binaries rather than
//! one per file; each module is the file that used to be its own binary.

mod io_csv_table;
mod no_panic;
mod plot_style;

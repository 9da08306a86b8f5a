//! Checks of the repository itself: the library's module graph has no
//! import cycles, no test sits in src/ (where no harness runs it), and the
//! documentation's shell blocks run and its links
//! resolve.
//!
//! One test binary per area, so that CI links a few binaries rather than
//! one per file.

#[path = "../common/parallel.rs"]
mod parallel;

mod docs_check;
mod library_tests_root;
mod module_graph;
mod no_unit_tests_in_src;

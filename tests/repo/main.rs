//! Checks of the repository itself: the library's module graph has no
//! import cycles.
//!
//! One test binary per area, so that CI links a few binaries rather than
//! one per file.

mod module_graph;

//! Every figure the tool draws, made from recorded data, with a bundled font so no system font library is needed.
//!
//! The font is DejaVu Sans (`assets/fonts/DejaVuSans.ttf`), compiled in and
//! registered with plotters' pure-Rust `ab_glyph` renderer under the family
//! name `sans-serif` before the first figure is drawn.

pub mod feasibility;
pub mod run_plots;
pub mod study_plots;
pub mod tune_plots;

pub use run_plots::write_run_plots;

use std::sync::OnceLock;

/// The font family every figure uses.
pub(crate) const FONT: &str = "sans-serif";

static FONT_BYTES: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// A figure could not be drawn or written.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
#[error("plot: {0}")]
pub struct PlotError(pub String);

/// Registers the bundled font (once per process).
pub fn register_bundled_font() -> Result<(), PlotError> {
    static REGISTERED: OnceLock<Result<(), PlotError>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            plotters::style::register_font(FONT, plotters::style::FontStyle::Normal, FONT_BYTES)
                .map_err(|_| PlotError("the bundled font could not be loaded".to_string()))
        })
        .clone()
}

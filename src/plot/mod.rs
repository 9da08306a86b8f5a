//! Every figure the tool draws, made from recorded data, with a bundled font so no system font library is needed.
//!
//! The font is DejaVu Sans (`assets/fonts/DejaVuSans.ttf`), compiled in and
//! registered with plotters' pure-Rust `ab_glyph` renderer under the family
//! name `sans-serif` before the first figure is drawn.

pub mod animate;
pub mod feasibility;
pub mod identify_plots;
pub mod run_plots;
pub mod scenario_plots;
pub mod study_plots;
pub mod style;
pub mod tune_plots;

pub use run_plots::{write_run_plots, write_run_plots_while};

use std::sync::OnceLock;

/// The font family every figure uses.
pub(crate) const FONT: &str = "sans-serif";

static FONT_BYTES: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// The (min, max) of the finite values with a 5 % margin, never empty: an
/// axis range.
pub(crate) fn padded_range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return -1.0..1.0;
    }
    let pad = if hi > lo {
        0.05 * (hi - lo)
    } else {
        0.5 * lo.abs().max(1e-3)
    };
    (lo - pad)..(hi + pad)
}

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

//! The one plotting style of every figure in `src/plot/` (issue 19):
//!
//! - a log axis has decade ticks (1e-3, 1e-2, …) with minor ticks at 2…9
//!   between them, and its label ends in "(log)" ([`log_ticks`]);
//! - a linear axis has 1-2-5 steps with minor ticks, labels without
//!   trailing zeros or "-0" ([`linear_ticks`]);
//! - a categorical axis names its groups under the axis; curves over it are
//!   drawn as points side by side in each group, never as a line;
//! - legends go in the emptiest corner of the plot when that corner holds no
//!   data, else outside the plot area ([`Legend`]);
//! - joint (and series) colours come from one colour-blind-safe palette of
//!   twelve ([`PALETTE`]), markers differ by series too;
//! - every figure is written as PNG and SVG side by side
//!   ([`write_png_and_svg!`](crate::write_png_and_svg)).
//!
//! Everything is drawn on linear `f64` coordinates: a log axis plots
//! log10(value) with its own ticks, a categorical axis plots the group
//! index. That keeps a single chart type for every kind of axis.

use std::ops::Range;
use std::path::{Path, PathBuf};

use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
use plotters::coord::Shift;
use plotters::prelude::*;

use super::{PlotError, FONT};

/// Series colours, by index: the first six are Okabe and Ito's
/// colour-blind-safe set (blue, vermillion, bluish green, reddish purple,
/// orange, sky blue; without its yellow, too faint on white), the next six
/// Paul Tol's muted indigo, olive, wine, teal and his dark yellow and grey.
/// Joint j is always `PALETTE[j]`, in every figure. Curves also differ by
/// marker or dash where several share a panel, so colour is never the only
/// cue.
pub const PALETTE: [RGBColor; 12] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(51, 34, 136),
    RGBColor(153, 153, 51),
    RGBColor(136, 34, 85),
    RGBColor(68, 170, 153),
    RGBColor(153, 119, 0),
    RGBColor(119, 119, 119),
];

/// The colour of series (or joint, 0-based) `i`.
pub fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// Font sizes [px].
pub(crate) const TITLE: u32 = 20;
pub(crate) const AXIS_DESC: u32 = 16;
pub(crate) const TICK_LABEL: u32 = 14;
pub(crate) const LEGEND: u32 = 14;
pub(crate) const NOTE: u32 = 13;

/// Grid line colours: at major and at minor ticks.
pub(crate) const MAJOR_GRID: RGBColor = RGBColor(205, 205, 205);
pub(crate) const MINOR_GRID: RGBColor = RGBColor(238, 238, 238);

/// Ticks of an axis, in data units.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Ticks {
    /// Labelled ticks.
    pub major: Vec<f64>,
    /// Unlabelled ticks between them.
    pub minor: Vec<f64>,
}

/// Relative slack when deciding whether a tick lies on the range's edge.
const EDGE: f64 = 1e-9;

/// The ticks of a log axis over `[lo, hi]` (both > 0): a major tick at each
/// power of ten in the range, a minor one at 2…9 times each power of ten.
pub fn log_ticks(lo: f64, hi: f64) -> Ticks {
    let mut t = Ticks::default();
    if !(lo > 0.0 && hi >= lo && hi.is_finite()) {
        return t;
    }
    let inside = |v: f64| v >= lo * (1.0 - EDGE) && v <= hi * (1.0 + EDGE);
    let (first, last) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    for d in first..=last {
        let decade = 10f64.powi(d);
        if inside(decade) {
            t.major.push(decade);
        }
        for m in 2..=9 {
            let v = m as f64 * decade;
            if inside(v) {
                t.minor.push(v);
            }
        }
    }
    t
}

/// A step of 1, 2 or 5 times a power of ten near `raw`.
pub fn nice_step(raw: f64) -> f64 {
    if !(raw.is_finite() && raw > 0.0) {
        return 1.0;
    }
    let decade = 10f64.powf(raw.log10().floor());
    let m = raw / decade;
    let m = if m < 1.5 {
        1.0
    } else if m < 3.5 {
        2.0
    } else if m < 7.5 {
        5.0
    } else {
        10.0
    };
    m * decade
}

/// The ticks of a linear axis over `[lo, hi]`: about `target` major ticks
/// at a 1-2-5 step, minor ticks at a fifth (or, for a step of 2, half) of
/// it.
pub fn linear_ticks(lo: f64, hi: f64, target: usize) -> Ticks {
    let mut t = Ticks::default();
    if !(lo.is_finite() && hi.is_finite() && hi > lo) {
        return t;
    }
    let step = nice_step((hi - lo) / target.max(1) as f64);
    let minor = if (step / 10f64.powf(step.log10().floor()) - 2.0).abs() < 1e-9 {
        step / 4.0
    } else {
        step / 5.0
    };
    let tol = step * EDGE;
    let mut k = (lo / minor).ceil() as i64;
    loop {
        let v = k as f64 * minor;
        if v > hi + tol {
            break;
        }
        let r = v / step;
        if (r - r.round()).abs() < 1e-6 {
            // Exact multiples, never 0.30000000000000004 or -0.
            let v = r.round() * step;
            t.major.push(if v == 0.0 { 0.0 } else { v });
        } else {
            t.minor.push(v);
        }
        k += 1;
        if t.major.len() + t.minor.len() > 1000 {
            break;
        }
    }
    t
}

/// `v` with as many decimals as `step` needs, never "-0".
pub fn format_linear(v: f64, step: f64) -> String {
    let decimals = if step > 0.0 && step.is_finite() {
        (-step.log10().floor()).max(0.0) as usize
    } else {
        2
    };
    let s = format!("{v:.decimals$}");
    if s.trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        s.trim_start_matches('-').to_string()
    } else {
        s
    }
}

/// A decade's label: plain when every decade of the axis lies in
/// [0.01, 10 000] ("0.01", "1", "1000"), else "1e-3".
pub fn format_decade(v: f64, plain: bool) -> String {
    let e = v.log10().round() as i32;
    if plain {
        if e < 0 {
            format!("{:.*}", (-e) as usize, 10f64.powi(e))
        } else {
            format!("{}", 10f64.powi(e))
        }
    } else {
        format!("1e{e}")
    }
}

/// A number with `sig` significant digits, without trailing zeros.
pub fn format_sig(v: f64, sig: usize) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let mag = v.abs().log10().floor() as i32;
    if !(-3..=5).contains(&mag) {
        let s = format!("{:.*e}", sig.saturating_sub(1), v);
        // 1.50e-4 -> 1.5e-4
        if let Some((m, e)) = s.split_once('e') {
            let m = if m.contains('.') {
                m.trim_end_matches('0').trim_end_matches('.')
            } else {
                m
            };
            return format!("{m}e{e}");
        }
        return s;
    }
    let decimals = (sig as i32 - 1 - mag).max(0) as usize;
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// A number in scientific notation with `sig` significant digits, without
/// trailing zeros ("7.75e-3", "8.2e-4", "1e-2").
pub fn format_sci(v: f64, sig: usize) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let s = format!("{:.*e}", sig.saturating_sub(1), v);
    match s.split_once('e') {
        Some((m, e)) if m.contains('.') => {
            format!("{}e{e}", m.trim_end_matches('0').trim_end_matches('.'))
        }
        _ => s,
    }
}

/// A per-joint vector shown compactly: "6" when every element is 6,
/// "6 (6.5 on q4)" when one or two differ from the most common value,
/// otherwise every element, "[1, 2, 3, 4, 5, 6]". Elements are separated by
/// `;` (a grid's CSV form) or `,`; a label that is not a list of numbers is
/// returned as it is.
pub fn compact_vector(label: &str) -> String {
    let parts: Vec<&str> = label
        .trim_matches(|c| c == '[' || c == ']')
        .split([';', ','])
        .map(str::trim)
        .collect();
    if parts.len() < 2 {
        return label.to_string();
    }
    let Ok(values) = parts
        .iter()
        .map(|p| p.parse::<f64>())
        .collect::<Result<Vec<f64>, _>>()
    else {
        return label.to_string();
    };
    let show = |v: f64| format_sig(v, 6);
    // The most common value (the first of the most common on a tie).
    let mode = values
        .iter()
        .copied()
        .max_by_key(|v| {
            (
                values.iter().filter(|w| *w == v).count(),
                usize::MAX - values.iter().position(|w| w == v).unwrap_or(0),
            )
        })
        .unwrap_or(values[0]);
    let odd: Vec<(usize, f64)> = values
        .iter()
        .copied()
        .enumerate()
        .filter(|(_, v)| *v != mode)
        .collect();
    match odd.len() {
        0 => show(mode),
        1 | 2 if odd.len() < values.len() / 2 => format!(
            "{} ({})",
            show(mode),
            odd.iter()
                .map(|(j, v)| format!("{} on q{}", show(*v), j + 1))
                .collect::<Vec<_>>()
                .join(", ")
        ),
        _ => format!(
            "[{}]",
            values
                .iter()
                .map(|v| show(*v))
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// How an axis maps its values.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum Scale {
    /// Log when every value is positive and they span a decade or more
    /// (largest ≥ 10 × smallest), else linear.
    #[default]
    Auto,
    /// Linear.
    Linear,
    /// Logarithmic (non-positive values are not drawn).
    Log,
    /// Named groups: the values are 0-based group indices.
    Categories(Vec<String>),
}

/// The kind an axis resolved to.
#[derive(Debug, Clone, PartialEq)]
// `pub` only for its tests, outside the crate in tests/ (so that
// `cargo test` compiles the library once): not part of the API.
#[doc(hidden)]
pub enum Kind {
    Linear { step: f64 },
    Log { plain: bool },
    Categories(Vec<String>),
}

/// An axis ready to draw: its kind, range and ticks in plot coordinates
/// (log10 of the value on a log axis) and its description.
#[derive(Debug, Clone, PartialEq)]
// `pub` only for its tests, outside the crate in tests/ (so that
// `cargo test` compiles the library once): not part of the API.
#[doc(hidden)]
pub struct Axis {
    pub kind: Kind,
    pub range: Range<f64>,
    pub major: Vec<f64>,
    pub minor: Vec<f64>,
    pub desc: String,
}

/// The label of a log axis: `desc` with " (log)" unless it says so.
pub fn log_desc(desc: &str) -> String {
    if desc.contains("(log)") {
        desc.to_string()
    } else {
        format!("{desc} (log)")
    }
}

impl Axis {
    /// The axis for `values` (data units) under `scale`, labelled `desc`.
    /// `pad`: leave 5 % of the span free at each end.
    pub fn new(scale: &Scale, values: &[f64], desc: &str, pad: bool) -> Axis {
        let finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
        let (lo, hi) = finite
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        let log = match scale {
            Scale::Log => true,
            Scale::Linear => false,
            Scale::Auto => lo > 0.0 && hi.is_finite() && hi >= 10.0 * lo,
            Scale::Categories(names) => {
                let n = names.len().max(1);
                return Axis {
                    kind: Kind::Categories(names.clone()),
                    range: -0.5..(n as f64 - 0.5),
                    major: (0..n).map(|i| i as f64).collect(),
                    minor: (1..n).map(|i| i as f64 - 0.5).collect(),
                    desc: desc.to_string(),
                };
            }
        };
        if log {
            Self::log(&finite, desc, pad)
        } else {
            Self::linear(lo, hi, desc, pad)
        }
    }

    fn linear(lo: f64, hi: f64, desc: &str, pad: bool) -> Axis {
        let (lo, hi) = if !lo.is_finite() {
            (-1.0, 1.0)
        } else if hi > lo {
            let p = if pad { 0.05 * (hi - lo) } else { 0.0 };
            (lo - p, hi + p)
        } else {
            let p = 0.5 * lo.abs().max(1e-3);
            (lo - p, hi + p)
        };
        let ticks = linear_ticks(lo, hi, 6);
        let step = match ticks.major.as_slice() {
            [a, b, ..] => b - a,
            _ => nice_step((hi - lo) / 6.0),
        };
        Axis {
            kind: Kind::Linear { step },
            range: lo..hi,
            major: ticks.major,
            minor: ticks.minor,
            desc: desc.to_string(),
        }
    }

    fn log(values: &[f64], desc: &str, pad: bool) -> Axis {
        let pos: Vec<f64> = values.iter().copied().filter(|v| *v > 0.0).collect();
        let (lo, hi) = pos
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v.log10()), b.max(v.log10()))
            });
        let (mut lo, mut hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) };
        if pad {
            let p = (0.05 * (hi - lo)).max(0.03);
            lo -= p;
            hi += p;
        }
        // At least two decades labelled: widen towards the nearer ones.
        while hi.floor() - lo.ceil() < 1.0 {
            let up = if hi.ceil() > hi { hi.ceil() - hi } else { 1.0 };
            let down = if lo.floor() < lo {
                lo - lo.floor()
            } else {
                1.0
            };
            if up <= down {
                hi += up;
            } else {
                lo -= down;
            }
        }
        let ticks = log_ticks(10f64.powf(lo), 10f64.powf(hi));
        let plain = ticks.major.iter().all(|v| (0.01..=1e4).contains(v));
        Axis {
            kind: Kind::Log { plain },
            range: lo..hi,
            major: ticks.major.iter().map(|v| v.log10()).collect(),
            minor: ticks.minor.iter().map(|v| v.log10()).collect(),
            desc: log_desc(desc),
        }
    }

    /// A value's plot coordinate (`None`: not drawable on this axis).
    pub fn to_plot(&self, v: f64) -> Option<f64> {
        if !v.is_finite() {
            return None;
        }
        match self.kind {
            Kind::Log { .. } => (v > 0.0).then(|| v.log10()),
            _ => Some(v),
        }
    }

    /// The tick label at plot coordinate `p`.
    pub fn label(&self, p: f64) -> String {
        match &self.kind {
            Kind::Linear { step } => format_linear(p, *step),
            Kind::Log { plain } => format_decade(10f64.powf(p), *plain),
            Kind::Categories(names) => {
                let k = p.round();
                if (p - k).abs() < 1e-9 && k >= 0.0 {
                    names.get(k as usize).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            }
        }
    }

    /// The ranged coordinate plotters draws with.
    pub fn coord(&self) -> Ticked {
        Ticked {
            range: self.range.clone(),
            major: self.major.clone(),
            minor: self.minor.clone(),
        }
    }
}

/// A linear `f64` coordinate with the ticks an [`Axis`] chose: major ones
/// (labelled, bold grid) and minor ones (light grid).
#[derive(Debug, Clone)]
// `pub` only for its tests, outside the crate in tests/ (so that
// `cargo test` compiles the library once): not part of the API.
#[doc(hidden)]
pub struct Ticked {
    range: Range<f64>,
    major: Vec<f64>,
    minor: Vec<f64>,
}

impl Ranged for Ticked {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        let span = self.range.end - self.range.start;
        let t = if span != 0.0 {
            (value - self.range.start) / span
        } else {
            0.5
        };
        let pixels = (limit.1 - limit.0) as f64;
        limit.0 + (pixels * t + 1e-3 * pixels.signum()).round() as i32
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.minor.clone()
        } else {
            self.major.clone()
        }
    }

    fn range(&self) -> Range<f64> {
        self.range.clone()
    }
}

/// The chart type of every figure.
pub(crate) type Coord = Cartesian2d<Ticked, Ticked>;

/// Maps a plotters error into a [`PlotError`] naming the figure, in words
/// (its `Display`: a full disk is "No space left on device", not a Debug
/// dump of the error's nesting).
pub(crate) fn err<E: std::fmt::Display>(what: &str) -> impl Fn(E) -> PlotError + '_ {
    move |e| PlotError(format!("{what}: {}", in_words(&e.to_string())))
}

/// A plotters error's text, with the operating-system error inside it in
/// words: plotters' bitmap backend shows its I/O error as a Debug dump
/// (`ImageError(IoError(Custom { … "No space left on device (os error 28)" }))`),
/// of which only the last part says anything to a person.
// `pub` only for its tests, outside the crate in tests/ (so that
// `cargo test` compiles the library once): not part of the API.
#[doc(hidden)]
pub fn in_words(text: &str) -> String {
    let errno = text.rfind("(os error ").and_then(|i| {
        let digits: String = text[i + 10..]
            .chars()
            .take_while(char::is_ascii_digit)
            .collect();
        digits.parse::<i32>().ok()
    });
    match errno {
        Some(n) => std::io::Error::from_raw_os_error(n).to_string(),
        None => text.to_string(),
    }
}

/// The pixel sizes around a chart.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Frame {
    pub margin: u32,
    pub x_label_area: u32,
    pub y_label_area: u32,
}

impl Default for Frame {
    fn default() -> Self {
        Frame {
            margin: 12,
            x_label_area: 46,
            y_label_area: 78,
        }
    }
}

/// Height of a panel's title strip [px].
pub(crate) const TITLE_STRIP: u32 = TITLE + 14;

/// The part of `area` below its title strip (none without a title); draws
/// nothing.
pub(crate) fn below_title<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
) -> DrawingArea<DB, Shift> {
    if title.is_empty() {
        area.clone()
    } else {
        area.split_vertically(TITLE_STRIP).1
    }
}

/// Draws `title` centred in the strip at the top of `area` and returns the
/// rest ([`below_title`]).
pub(crate) fn titled<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
) -> Result<DrawingArea<DB, Shift>, PlotError>
where
    DB::ErrorType: 'static,
{
    if !title.is_empty() {
        let (w, _) = area.dim_in_pixel();
        let style = TextStyle::from((FONT, TITLE).into_font())
            .color(&BLACK)
            .pos(plotters::style::text_anchor::Pos::new(
                plotters::style::text_anchor::HPos::Center,
                plotters::style::text_anchor::VPos::Top,
            ));
        area.draw(&Text::new(title.to_string(), (w as i32 / 2, 6), style))
            .map_err(err("title"))?;
    }
    Ok(below_title(area, title))
}

/// Builds the chart on `area` (nothing drawn yet).
pub(crate) fn build<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    x: &Axis,
    y: &Axis,
    frame: Frame,
) -> Result<ChartContext<'a, DB, Coord>, PlotError>
where
    DB::ErrorType: 'static,
{
    ChartBuilder::on(area)
        .margin(frame.margin)
        .margin_left(frame.margin.min(6))
        .x_label_area_size(frame.x_label_area)
        .y_label_area_size(frame.y_label_area)
        .build_cartesian_2d(x.coord(), y.coord())
        .map_err(err("chart"))
}

/// Draws the grid, the axes, their ticks (minor ones too) and labels.
pub(crate) fn draw_axes<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    chart: &mut ChartContext<'_, DB, Coord>,
    x: &Axis,
    y: &Axis,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    // Group names under an x axis are drawn by `draw_category_labels`.
    let x_groups = matches!(x.kind, Kind::Categories(_));
    let xf = |v: &f64| {
        if x_groups {
            String::new()
        } else {
            x.label(*v)
        }
    };
    let yf = |v: &f64| y.label(*v);
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(x.desc.as_str())
        .y_desc(y.desc.as_str())
        .x_label_formatter(&xf)
        .y_label_formatter(&yf)
        .label_style((FONT, TICK_LABEL))
        .axis_desc_style((FONT, AXIS_DESC))
        .bold_line_style(MAJOR_GRID)
        .light_line_style(MINOR_GRID)
        .set_all_tick_mark_size(6);
    if matches!(x.kind, Kind::Categories(_)) {
        // Group names are drawn below; the major grid would cut the groups.
        mesh.disable_x_mesh();
    }
    mesh.draw().map_err(err("axes"))?;
    // Minor tick marks, outside the plot area as the major ones.
    let base = area.get_base_pixel();
    let rel = |(px, py): (i32, i32)| (px - base.0, py - base.1);
    let (xr, yr) = chart.plotting_area().get_pixel_range();
    let style = ShapeStyle::from(&BLACK).stroke_width(1);
    if !matches!(x.kind, Kind::Categories(_)) {
        for &v in &x.minor {
            let (px, _) = chart.backend_coord(&(v, y.range.start));
            area.draw(&PathElement::new(
                vec![rel((px, yr.end)), rel((px, yr.end + 3))],
                style,
            ))
            .map_err(err("ticks"))?;
        }
    }
    for &v in &y.minor {
        let (_, py) = chart.backend_coord(&(x.range.start, v));
        area.draw(&PathElement::new(
            vec![rel((xr.start - 4, py)), rel((xr.start - 1, py))],
            style,
        ))
        .map_err(err("ticks"))?;
    }
    if let Kind::Categories(names) = &x.kind {
        draw_category_labels(area, chart, names, y)?;
    }
    Ok(())
}

/// The width of `text` at `size` px in the bundled font.
pub(crate) fn text_width<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    text: &str,
    size: u32,
) -> u32 {
    area.estimate_text_size(text, &TextStyle::from((FONT, size).into_font()))
        .map(|(w, _)| w)
        .unwrap_or((text.chars().count() as u32 * size * 3) / 5)
}

/// Whether the group names of an x axis with `names` need two staggered
/// rows at a slot width of `slot` px.
pub(crate) fn categories_staggered<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    names: &[String],
    slot: f64,
) -> bool {
    names
        .iter()
        .any(|n| text_width(area, n, TICK_LABEL) as f64 + 8.0 > slot)
}

fn draw_category_labels<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    chart: &ChartContext<'_, DB, Coord>,
    names: &[String],
    y: &Axis,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let base = area.get_base_pixel();
    let (xr, yr) = chart.plotting_area().get_pixel_range();
    let slot = (xr.end - xr.start) as f64 / names.len().max(1) as f64;
    let stagger = categories_staggered(area, names, slot);
    let style = TextStyle::from((FONT, TICK_LABEL).into_font())
        .color(&BLACK)
        .pos(plotters::style::text_anchor::Pos::new(
            plotters::style::text_anchor::HPos::Center,
            plotters::style::text_anchor::VPos::Top,
        ));
    for (i, name) in names.iter().enumerate() {
        let (px, _) = chart.backend_coord(&(i as f64, y.range.start));
        let row = if stagger { (i % 2) as i32 } else { 0 };
        let top = yr.end + 8 + row * (TICK_LABEL as i32 + 4);
        area.draw(&PathElement::new(
            vec![
                (px - base.0, yr.end - base.1),
                (px - base.0, top - 3 - base.1),
            ],
            ShapeStyle::from(&RGBColor(120, 120, 120)).stroke_width(1),
        ))
        .map_err(err("categories"))?;
        area.draw(&Text::new(
            name.clone(),
            (px - base.0, top - base.1),
            style.clone(),
        ))
        .map_err(err("categories"))?;
    }
    Ok(())
}

/// A marker shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Marker {
    /// A disc.
    Circle,
    /// A triangle pointing up.
    Triangle,
    /// A square.
    Square,
    /// A diamond.
    Diamond,
    /// An ×.
    Cross,
    /// A triangle pointing down.
    TriangleDown,
    /// A five-pointed star (marks a point the reader looks for).
    Star,
}

impl Marker {
    /// The marker of series `i` (so series differ by shape as well as by
    /// colour).
    pub fn nth(i: usize) -> Marker {
        const ORDER: [Marker; 6] = [
            Marker::Circle,
            Marker::Triangle,
            Marker::Square,
            Marker::Diamond,
            Marker::TriangleDown,
            Marker::Cross,
        ];
        ORDER[i % ORDER.len()]
    }
}

/// How one series (and its legend entry) is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeriesStyle {
    /// Colour.
    pub colour: RGBColor,
    /// Line width [px]; 0: no line.
    pub width: u32,
    /// A dashed line.
    pub dashed: bool,
    /// Markers at the points.
    pub marker: Option<Marker>,
    /// Filled markers (else outlined).
    pub filled: bool,
    /// Marker radius [px].
    pub size: u32,
}

impl SeriesStyle {
    /// A solid line.
    pub fn line(colour: RGBColor, width: u32) -> Self {
        SeriesStyle {
            colour,
            width,
            dashed: false,
            marker: None,
            filled: true,
            size: 4,
        }
    }

    /// Markers only.
    pub fn points(colour: RGBColor, marker: Marker) -> Self {
        SeriesStyle {
            colour,
            width: 0,
            dashed: false,
            marker: Some(marker),
            filled: true,
            size: 4,
        }
    }
}

/// Draws a marker centred at pixel `c` (relative to `area`).
pub(crate) fn draw_marker<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    c: (i32, i32),
    marker: Marker,
    size: u32,
    colour: RGBColor,
    filled: bool,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let r = size as i32;
    let style = if filled {
        colour.filled()
    } else {
        ShapeStyle::from(&colour).stroke_width(2)
    };
    let (x, y) = c;
    let poly = |pts: Vec<(i32, i32)>| -> Result<(), PlotError> {
        if filled {
            area.draw(&Polygon::new(pts, style)).map_err(err("marker"))
        } else {
            let mut closed = pts.clone();
            closed.push(pts[0]);
            area.draw(&PathElement::new(closed, style))
                .map_err(err("marker"))
        }
    };
    match marker {
        Marker::Circle => area
            .draw(&Circle::new((x, y), r, style))
            .map_err(err("marker")),
        Marker::Square => poly(vec![
            (x - r, y - r),
            (x + r, y - r),
            (x + r, y + r),
            (x - r, y + r),
        ]),
        Marker::Diamond => poly(vec![
            (x, y - r - 1),
            (x + r + 1, y),
            (x, y + r + 1),
            (x - r - 1, y),
        ]),
        Marker::Triangle => poly(vec![(x, y - r - 1), (x + r + 1, y + r), (x - r - 1, y + r)]),
        Marker::TriangleDown => poly(vec![(x, y + r + 1), (x + r + 1, y - r), (x - r - 1, y - r)]),
        Marker::Cross => {
            let s = ShapeStyle::from(&colour).stroke_width(2);
            area.draw(&PathElement::new(vec![(x - r, y - r), (x + r, y + r)], s))
                .map_err(err("marker"))?;
            area.draw(&PathElement::new(vec![(x - r, y + r), (x + r, y - r)], s))
                .map_err(err("marker"))
        }
        Marker::Star => {
            let pts: Vec<(i32, i32)> = (0..10)
                .map(|k| {
                    let a = std::f64::consts::PI * (k as f64 / 5.0 - 0.5);
                    let rr = if k % 2 == 0 {
                        r as f64 * 1.6
                    } else {
                        r as f64 * 0.7
                    };
                    (
                        x + (rr * a.cos()).round() as i32,
                        y + (rr * a.sin()).round() as i32,
                    )
                })
                .collect();
            poly(pts)
        }
    }
}

/// Draws one series given in plot coordinates: its line (split where a
/// point is missing) and its markers.
pub(crate) fn draw_series<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    chart: &mut ChartContext<'_, DB, Coord>,
    points: &[Option<(f64, f64)>],
    style: &SeriesStyle,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let line = ShapeStyle::from(&style.colour).stroke_width(style.width);
    if style.width > 0 {
        for run in points.split(|p| p.is_none()) {
            let run: Vec<(f64, f64)> = run.iter().flatten().copied().collect();
            if run.len() < 2 {
                continue;
            }
            if style.dashed {
                chart
                    .draw_series(DashedLineSeries::new(run, 8, 5, line))
                    .map_err(err("series"))?;
            } else {
                chart
                    .draw_series(LineSeries::new(run, line))
                    .map_err(err("series"))?;
            }
        }
    }
    if let Some(m) = style.marker {
        let base = area.get_base_pixel();
        for p in points.iter().flatten() {
            let (px, py) = chart.backend_coord(p);
            draw_marker(
                area,
                (px - base.0, py - base.1),
                m,
                style.size,
                style.colour,
                style.filled,
            )?;
        }
    }
    Ok(())
}

/// Marks where [`draw_series`] draws (or would draw) a series.
pub(crate) fn mark_series<DB: DrawingBackend>(
    chart: &ChartContext<'_, DB, Coord>,
    points: &[Option<(f64, f64)>],
    style: &SeriesStyle,
    occupancy: &mut Occupancy,
) {
    // Each point's pixel once (a run's curve has thousands of points).
    let px: Vec<Option<(i32, i32)>> = points
        .iter()
        .map(|p| p.as_ref().map(|p| chart.backend_coord(p)))
        .collect();
    let r = if style.marker.is_some() {
        style.size as i32 + 2
    } else {
        2
    };
    if style.width > 0 {
        for w in px.windows(2) {
            if let [Some(a), Some(b)] = *w {
                // A segment within one pixel marks what its end's own disc
                // below marks (both of radius 2 without markers): skipped,
                // the map is the same. Thousands of samples across a
                // thousand pixels make most of a run's segments so.
                if a != b || r != 2 {
                    occupancy.mark_segment(a, b);
                }
            }
        }
    }
    for p in px.iter().flatten() {
        occupancy.mark_disc(*p, r);
    }
}

/// Which parts of a plot area hold data, on a grid of 4 px cells, so that
/// a legend or a note can go where there is none.
#[derive(Debug, Clone)]
// `pub` only for its tests, outside the crate in tests/ (so that
// `cargo test` compiles the library once): not part of the API.
#[doc(hidden)]
pub struct Occupancy {
    x0: i32,
    y0: i32,
    cols: usize,
    rows: usize,
    cells: Vec<bool>,
}

const CELL: i32 = 4;

impl Occupancy {
    /// An empty map of the pixel rectangle `(xr, yr)` (absolute).
    pub fn new((xr, yr): (Range<i32>, Range<i32>)) -> Self {
        let cols = ((xr.end - xr.start).max(1) / CELL + 1) as usize;
        let rows = ((yr.end - yr.start).max(1) / CELL + 1) as usize;
        Occupancy {
            x0: xr.start,
            y0: yr.start,
            cols,
            rows,
            cells: vec![false; cols * rows],
        }
    }

    /// The map of a chart's plot area.
    pub fn of<DB: DrawingBackend>(chart: &ChartContext<'_, DB, Coord>) -> Self {
        Self::new(chart.plotting_area().get_pixel_range())
    }

    fn mark(&mut self, (x, y): (i32, i32)) {
        let (c, r) = ((x - self.x0) / CELL, (y - self.y0) / CELL);
        if c >= 0 && r >= 0 && (c as usize) < self.cols && (r as usize) < self.rows {
            self.cells[r as usize * self.cols + c as usize] = true;
        }
    }

    /// Marks a data point and `r` px around it.
    pub fn mark_disc(&mut self, (x, y): (i32, i32), r: i32) {
        let mut dy = -r;
        while dy <= r {
            let mut dx = -r;
            while dx <= r {
                self.mark((x + dx, y + dy));
                dx += CELL;
            }
            dy += CELL;
        }
    }

    /// Marks a line segment between two pixels.
    pub fn mark_segment(&mut self, a: (i32, i32), b: (i32, i32)) {
        let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()) / 2).max(1);
        for k in 0..=n {
            let t = k as f64 / n as f64;
            let p = (
                a.0 + ((b.0 - a.0) as f64 * t).round() as i32,
                a.1 + ((b.1 - a.1) as f64 * t).round() as i32,
            );
            self.mark_disc(p, 2);
        }
    }

    /// Marks every cell of a pixel rectangle (a legend or a note placed).
    pub fn mark_rect(&mut self, (x, y, w, h): (i32, i32, i32, i32)) {
        let mut yy = y;
        while yy <= y + h {
            let mut xx = x;
            while xx <= x + w {
                self.mark((xx, yy));
                xx += CELL;
            }
            yy += CELL;
        }
    }

    /// How many occupied cells the pixel rectangle `(x, y, w, h)` covers;
    /// `usize::MAX` if it leaves the area.
    pub fn count(&self, (x, y, w, h): (i32, i32, i32, i32)) -> usize {
        let (x1, y1) = (
            self.x0 + self.cols as i32 * CELL,
            self.y0 + self.rows as i32 * CELL,
        );
        if x < self.x0 || y < self.y0 || x + w > x1 || y + h > y1 {
            return usize::MAX;
        }
        let (c0, c1) = ((x - self.x0) / CELL, (x + w - self.x0) / CELL);
        let (r0, r1) = ((y - self.y0) / CELL, (y + h - self.y0) / CELL);
        let mut n = 0;
        for r in r0.max(0)..=r1.min(self.rows as i32 - 1) {
            for c in c0.max(0)..=c1.min(self.cols as i32 - 1) {
                n += self.cells[r as usize * self.cols + c as usize] as usize;
            }
        }
        n
    }

    /// The absolute pixel rectangle of the area.
    pub fn bounds(&self) -> (i32, i32, i32, i32) {
        (
            self.x0,
            self.y0,
            self.cols as i32 * CELL - CELL,
            self.rows as i32 * CELL - CELL,
        )
    }
}

/// A legend: entries drawn as their series are.
#[derive(Debug, Clone, Default)]
// `pub` only for its tests, outside the crate in tests/ (so that
// `cargo test` compiles the library once): not part of the API.
#[doc(hidden)]
pub struct Legend {
    pub entries: Vec<(String, SeriesStyle)>,
}

const LEGEND_PAD: i32 = 6;
const LEGEND_GLYPH: i32 = 28;

impl Legend {
    /// Adds an entry.
    pub fn push(&mut self, label: impl Into<String>, style: SeriesStyle) {
        self.entries.push((label.into(), style));
    }

    /// Its size in pixels.
    pub fn size<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> (i32, i32) {
        if self.entries.is_empty() {
            return (0, 0);
        }
        let w = self
            .entries
            .iter()
            .map(|(l, _)| text_width(area, l, LEGEND) as i32)
            .max()
            .unwrap_or(0);
        let h = self.entries.len() as i32 * (LEGEND as i32 + 6);
        (w + LEGEND_GLYPH + 3 * LEGEND_PAD, h + 2 * LEGEND_PAD)
    }

    /// The emptiest corner of the plot area that holds no data, as the
    /// absolute top-left pixel of the legend; `None` when every corner
    /// (and the middle of the top and bottom edges) would cover data.
    pub fn free_spot<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        occupancy: &Occupancy,
    ) -> Option<(i32, i32)> {
        let (w, h) = self.size(area);
        let (x0, y0, aw, ah) = occupancy.bounds();
        let inset = 6;
        let (l, r) = (x0 + inset, x0 + aw - inset - w);
        let (t, b) = (y0 + inset, y0 + ah - inset - h);
        let c = x0 + (aw - w) / 2;
        let m = y0 + (ah - h) / 2;
        // Upper right first, as a reader expects.
        [
            (r, t),
            (l, t),
            (r, b),
            (l, b),
            (c, t),
            (c, b),
            (r, m),
            (l, m),
        ]
        .into_iter()
        .find(|&(x, y)| occupancy.count((x - 3, y - 3, w + 6, h + 6)) == 0)
    }

    /// Draws the legend with its top-left corner at absolute pixel `at`.
    pub fn draw<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        at: (i32, i32),
    ) -> Result<(), PlotError>
    where
        DB::ErrorType: 'static,
    {
        if self.entries.is_empty() {
            return Ok(());
        }
        let base = area.get_base_pixel();
        let (x, y) = (at.0 - base.0, at.1 - base.1);
        let (w, h) = self.size(area);
        area.draw(&Rectangle::new(
            [(x, y), (x + w, y + h)],
            WHITE.mix(0.9).filled(),
        ))
        .map_err(err("legend"))?;
        area.draw(&Rectangle::new(
            [(x, y), (x + w, y + h)],
            ShapeStyle::from(&RGBColor(150, 150, 150)).stroke_width(1),
        ))
        .map_err(err("legend"))?;
        let text = TextStyle::from((FONT, LEGEND).into_font()).color(&BLACK);
        for (k, (label, s)) in self.entries.iter().enumerate() {
            let cy = y + LEGEND_PAD + k as i32 * (LEGEND as i32 + 6) + (LEGEND as i32 + 6) / 2;
            let (gx0, gx1) = (x + LEGEND_PAD, x + LEGEND_PAD + LEGEND_GLYPH);
            if s.width > 0 {
                let line = ShapeStyle::from(&s.colour).stroke_width(s.width.max(2));
                if s.dashed {
                    for (a, b) in [(0, 8), (11, 17), (20, 28)] {
                        area.draw(&PathElement::new(vec![(gx0 + a, cy), (gx0 + b, cy)], line))
                            .map_err(err("legend"))?;
                    }
                } else {
                    area.draw(&PathElement::new(vec![(gx0, cy), (gx1, cy)], line))
                        .map_err(err("legend"))?;
                }
            }
            if let Some(m) = s.marker {
                draw_marker(area, ((gx0 + gx1) / 2, cy), m, s.size, s.colour, s.filled)?;
            }
            area.draw(&Text::new(
                label.clone(),
                (gx1 + LEGEND_PAD, cy - LEGEND as i32 / 2 - 1),
                text.clone(),
            ))
            .map_err(err("legend"))?;
        }
        Ok(())
    }
}

/// Draws a short note (one line of text on a white box) near the absolute
/// pixel `at`, at the first of eight spots around it that covers no data
/// and stays in the plot area (else the least covered one), with a thin
/// leader line to the point; marks the box as occupied.
pub(crate) fn draw_note<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    at: (i32, i32),
    text: &str,
    occupancy: &mut Occupancy,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let w = text_width(area, text, NOTE) as i32 + 8;
    let h = NOTE as i32 + 6;
    let mut best: Option<((i32, i32), usize)> = None;
    for dist in [14, 34, 64] {
        for (dx, dy) in [
            (1, -1),
            (-1, -1),
            (1, 1),
            (-1, 1),
            (0, -1),
            (0, 1),
            (1, 0),
            (-1, 0),
        ] {
            let x = match dx {
                1 => at.0 + dist,
                -1 => at.0 - dist - w,
                _ => at.0 - w / 2,
            };
            let y = match dy {
                1 => at.1 + dist,
                -1 => at.1 - dist - h,
                _ => at.1 - h / 2,
            };
            let n = occupancy.count((x, y, w, h));
            if best.is_none_or(|(_, b)| n < b) {
                best = Some(((x, y), n));
            }
            if n == 0 {
                break;
            }
        }
        if best.is_some_and(|(_, n)| n == 0) {
            break;
        }
    }
    let ((x, y), _) = best.unwrap_or(((at.0 + 10, at.1 - 10 - h), 0));
    occupancy.mark_rect((x, y, w, h));
    let base = area.get_base_pixel();
    let (rx, ry) = (x - base.0, y - base.1);
    // Leader from the point to the nearest edge of the box.
    let ex = (at.0 - base.0).clamp(rx, rx + w);
    let ey = (at.1 - base.1).clamp(ry, ry + h);
    area.draw(&PathElement::new(
        vec![(at.0 - base.0, at.1 - base.1), (ex, ey)],
        ShapeStyle::from(&RGBColor(90, 90, 90)).stroke_width(1),
    ))
    .map_err(err("note"))?;
    area.draw(&Rectangle::new(
        [(rx, ry), (rx + w, ry + h)],
        WHITE.mix(0.9).filled(),
    ))
    .map_err(err("note"))?;
    area.draw(&Rectangle::new(
        [(rx, ry), (rx + w, ry + h)],
        ShapeStyle::from(&RGBColor(150, 150, 150)).stroke_width(1),
    ))
    .map_err(err("note"))?;
    area.draw(&Text::new(
        text.to_string(),
        (rx + 4, ry + 2),
        TextStyle::from((FONT, NOTE).into_font()).color(&BLACK),
    ))
    .map_err(err("note"))
}

/// Writes a figure as PNG at `$png` and as SVG beside it (same stem,
/// `.svg`): `$draw` is called once per backend with `&DrawingArea`. Each
/// is drawn into a temporary sibling (`.STEM.tmp-PID.png`, `.svg`) and
/// renamed into place only when both are whole, so a failure (a full
/// disk) leaves neither a truncated figure nor a stale temporary, and a
/// figure present is a figure complete.
#[macro_export]
#[doc(hidden)]
macro_rules! write_png_and_svg {
    ($png:expr, $size:expr, $draw:expr) => {{
        let png: &std::path::Path = $png;
        let size: (u32, u32) = $size;
        let svg = png.with_extension("svg");
        let (png_tmp, svg_tmp) = $crate::plot::style::figure_temporaries(png);
        let r: Result<(), $crate::plot::PlotError> = (|| {
            // The SVG beside the PNG, on a second thread: independent
            // drawings of the same data, and after a run-hw session the
            // figures are what the process's exit waits on.
            let (png_drawn, svg_drawn) = std::thread::scope(|s| {
                let svg_drawn = s.spawn(|| -> Result<(), $crate::plot::PlotError> {
                    let root = plotters::prelude::IntoDrawingArea::into_drawing_area(
                        plotters::prelude::SVGBackend::new(&svg_tmp, size),
                    );
                    ($draw)(&root)
                });
                let png_drawn = (|| -> Result<(), $crate::plot::PlotError> {
                    let mut rgb = vec![0u8; size.0 as usize * size.1 as usize * 3];
                    {
                        let root = plotters::prelude::IntoDrawingArea::into_drawing_area(
                            plotters::prelude::BitMapBackend::with_buffer(&mut rgb, size),
                        );
                        ($draw)(&root)?;
                    }
                    $crate::plot::style::save_png(&png_tmp, png, &rgb, size)
                })();
                let svg_drawn = svg_drawn
                    .join()
                    .unwrap_or_else(|p| std::panic::resume_unwind(p));
                (png_drawn, svg_drawn)
            });
            png_drawn?;
            svg_drawn?;
            $crate::plot::style::rename_figure(&png_tmp, png)?;
            $crate::plot::style::rename_figure(&svg_tmp, &svg)
        })();
        if r.is_err() {
            let _ = std::fs::remove_file(&png_tmp);
            let _ = std::fs::remove_file(&svg_tmp);
        }
        r
    }};
}

/// The temporary siblings a figure at `png` is drawn into before it is
/// renamed into place ([`write_png_and_svg!`]): `.STEM.tmp-PID.png` and
/// `.svg` (the extension tells the PNG backend its format).
#[doc(hidden)]
pub fn figure_temporaries(png: &Path) -> (PathBuf, PathBuf) {
    let stem = png
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "figure".into());
    let tmp = |ext: &str| png.with_file_name(format!(".{stem}.tmp-{}.{ext}", std::process::id()));
    (tmp("png"), tmp("svg"))
}

/// Encodes an RGB image (8 bits a channel, rows top to bottom, as plotters'
/// bitmap backend draws into a buffer) as a PNG at `path`; errors name
/// `shown` (the figure a temporary `path` becomes).
///
/// The `png` crate directly, not plotters' `bitmap_encoder` (which goes
/// through the `image` crate and its decoders, none of which the suite
/// needs): a fifth less to compile for the same file.
#[doc(hidden)]
pub fn save_png(
    path: &Path,
    shown: &Path,
    rgb: &[u8],
    (width, height): (u32, u32),
) -> Result<(), PlotError> {
    let fail = |e: &dyn std::fmt::Display| {
        PlotError(format!("{}: {}", shown.display(), in_words(&e.to_string())))
    };
    let file = std::fs::File::create(path).map_err(|e| fail(&e))?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    // Adaptive filtering, as the `image` crate encoded them before: figures
    // of flat colour compress to less than half the size of the default.
    encoder.set_filter(png::FilterType::Paeth);
    encoder.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
    let mut writer = encoder.write_header().map_err(|e| fail(&e))?;
    writer.write_image_data(rgb).map_err(|e| fail(&e))?;
    writer.finish().map_err(|e| fail(&e))
}

/// Renames a drawn figure into place.
#[doc(hidden)]
pub fn rename_figure(from: &Path, to: &Path) -> Result<(), PlotError> {
    std::fs::rename(from, to).map_err(|e| PlotError(format!("{}: {e}", to.display())))
}

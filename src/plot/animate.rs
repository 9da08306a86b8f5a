//! An animated GIF of a run: the arm in 3D from forward kinematics, the
//! reference pose as a light ghost, a fading trail of the tool point, a
//! floor grid and the base axes, the time, worst-joint |e| and QP time as
//! text, and below it a strip chart of e(t) per joint with a moving cursor.
//!
//! Works for any arm the suite loads ([`Arm::chain`] and
//! [`KinematicChain::joint_origins`]; nothing here knows the PUMA 560).
//! Rendering and encoding are separate: [`Animation::render`] draws one
//! frame into an RGB [`Frame`] (what the tests inspect), and [`GifWriter`]
//! maps frames onto one fixed 256-colour palette through a lookup table
//! and writes only the pixels that changed since the previous frame (the
//! rest transparent), which keeps both the encoder and the file fast and
//! small; no per-frame colour quantiser runs. The projection is
//! orthographic, seen from azimuth/elevation `view` (degrees, z up).
//!
//! The static parts (floor, axes, strip chart) are drawn once into a
//! background that each frame starts from.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use nalgebra::Vector3;
use plotters::prelude::*;

use super::style::{nice_step, PALETTE};
use super::{padded_range, register_bundled_font, PlotError, FONT};
use crate::io::{read_numeric_table, TableSpec};
use crate::robot::chain::KinematicChain;
use crate::robot::Arm;

/// The colour of the joint markers (and the tip's), used by nothing else.
pub const JOINT_MARKER: [u8; 3] = [255, 196, 0];
// `pub` only for its tests, outside the crate in tests/ (so that
// `cargo test` compiles the library once): not part of the API.
#[doc(hidden)]
pub const BACKGROUND: [u8; 3] = [255, 255, 255];
#[doc(hidden)]
pub const LINK: [u8; 3] = [52, 84, 130];
#[doc(hidden)]
pub const PEDESTAL: [u8; 3] = [120, 120, 120];
#[doc(hidden)]
pub const GHOST: [u8; 3] = [200, 208, 222];
#[doc(hidden)]
pub const MARKER_RING: [u8; 3] = [30, 30, 30];
#[doc(hidden)]
pub const GRID: [u8; 3] = [222, 222, 222];
#[doc(hidden)]
pub const CURSOR: [u8; 3] = [60, 60, 60];
const TRAIL: [u8; 3] = [148, 103, 189];
/// Fading levels of the trail (oldest lightest).
// `pub` only for its tests, outside the crate in tests/ (so that
// `cargo test` compiles the library once): not part of the API.
#[doc(hidden)]
pub const TRAIL_LEVELS: usize = 6;
/// Seconds of tool-point history in the trail.
const TRAIL_SECONDS: f64 = 1.5;
/// The most frames one animation may have.
pub const MAX_FRAMES: usize = 20_000;
/// The largest frame side (pixels).
pub const MAX_SIDE: u32 = 4096;
/// The smallest frame side (pixels).
pub const MIN_SIDE: u32 = 160;
/// The highest frame rate: GIF delays are in centiseconds and viewers
/// slow down delays under 2 cs.
pub const MAX_FPS: f64 = 50.0;

/// A failed animation.
#[derive(Debug, thiserror::Error)]
pub enum AnimateError {
    /// The run directory or an option is unusable (the user's to fix).
    #[error("{0}")]
    Input(String),
    /// The output could not be written.
    #[error("{0}")]
    Output(String),
    /// Drawing failed (a bug).
    #[error(transparent)]
    Plot(#[from] PlotError),
}

impl AnimateError {
    /// Whether the user can fix it (exit code 2).
    pub fn is_user_error(&self) -> bool {
        !matches!(self, AnimateError::Plot(_))
    }
}

fn input(what: impl std::fmt::Display) -> AnimateError {
    AnimateError::Input(what.to_string())
}

/// How to animate a run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AnimateOptions {
    /// Frames per second of the GIF.
    pub fps: f64,
    /// Run seconds per second of playback.
    pub speed: f64,
    /// Azimuth and elevation of the viewer (degrees; z up, azimuth from +x
    /// towards +y).
    pub view: [f64; 2],
    /// Width and height (pixels).
    pub size: [u32; 2],
    /// First run time shown (s) [default: the run's start].
    pub from: Option<f64>,
    /// Last run time shown (s) [default: the run's end].
    pub to: Option<f64>,
}

impl Default for AnimateOptions {
    fn default() -> Self {
        AnimateOptions {
            fps: 25.0,
            speed: 1.0,
            view: [-60.0, 25.0],
            size: [800, 600],
            from: None,
            to: None,
        }
    }
}

impl AnimateOptions {
    /// `Err` with a one-line reason unless every option is in range.
    pub fn validate(&self) -> Result<(), AnimateError> {
        if !(self.fps.is_finite() && self.fps > 0.0 && self.fps <= MAX_FPS) {
            return Err(input(format!(
                "--fps {}: must be above 0 and at most {MAX_FPS}",
                self.fps
            )));
        }
        if !(self.speed.is_finite() && self.speed > 0.0 && self.speed <= 1000.0) {
            return Err(input(format!(
                "--speed {}: must be above 0 and at most 1000",
                self.speed
            )));
        }
        let [az, el] = self.view;
        if !(az.is_finite() && el.is_finite() && (-90.0..=90.0).contains(&el)) {
            return Err(input(format!(
                "--view {az},{el}: the azimuth must be finite and the elevation within [-90, 90]"
            )));
        }
        let [w, h] = self.size;
        if !(MIN_SIDE..=MAX_SIDE).contains(&w) || !(MIN_SIDE..=MAX_SIDE).contains(&h) {
            return Err(input(format!(
                "--size {w}x{h}: each side must be within {MIN_SIDE}..={MAX_SIDE} pixels"
            )));
        }
        for (flag, v) in [("--from", self.from), ("--to", self.to)] {
            if let Some(v) = v {
                if !v.is_finite() {
                    return Err(input(format!("{flag} {v}: not a finite time")));
                }
            }
        }
        if let (Some(a), Some(b)) = (self.from, self.to) {
            if a >= b {
                return Err(input(format!("--from {a} must be before --to {b}")));
            }
        }
        Ok(())
    }
}

/// Parses `WxH` (e.g. `800x600`).
pub fn parse_size(s: &str) -> Result<[u32; 2], String> {
    let bad = || {
        format!(
            "`{}`: expected WIDTHxHEIGHT, e.g. 800x600",
            crate::io::printable(s)
        )
    };
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let w = w.trim().parse::<u32>().map_err(|_| bad())?;
    let h = h.trim().parse::<u32>().map_err(|_| bad())?;
    Ok([w, h])
}

/// Parses `AZ,EL` (degrees, e.g. `-60,25`).
pub fn parse_view(s: &str) -> Result<[f64; 2], String> {
    let bad = || {
        format!(
            "`{}`: expected AZ,EL in degrees, e.g. -60,25",
            crate::io::printable(s)
        )
    };
    let (a, e) = s.split_once(',').ok_or_else(bad)?;
    let a = crate::io::parse_finite(a.trim()).map_err(|_| bad())?;
    let e = crate::io::parse_finite(e.trim()).map_err(|_| bad())?;
    Ok([a, e])
}

/// The options as the command line gives them (text, `None` for the
/// default), parsed and checked: each error is one line naming its flag.
#[derive(Clone, Copy, Debug, Default)]
pub struct AnimateFlags<'a> {
    /// `--fps`.
    pub fps: Option<&'a str>,
    /// `--speed`.
    pub speed: Option<&'a str>,
    /// `--view AZ,EL`.
    pub view: Option<&'a str>,
    /// `--size WxH`.
    pub size: Option<&'a str>,
    /// `--from`.
    pub from: Option<&'a str>,
    /// `--to`.
    pub to: Option<&'a str>,
}

impl AnimateFlags<'_> {
    /// The options, or a one-line error naming the flag.
    pub fn options(&self) -> Result<AnimateOptions, AnimateError> {
        let number = |flag: &str, text: &str| {
            crate::io::parse_finite(text.trim()).map_err(|_| {
                input(format!(
                    "{flag}: `{}` is not a finite number",
                    crate::io::printable(text)
                ))
            })
        };
        let mut o = AnimateOptions::default();
        if let Some(s) = self.fps {
            o.fps = number("--fps", s)?;
        }
        if let Some(s) = self.speed {
            o.speed = number("--speed", s)?;
        }
        if let Some(s) = self.view {
            o.view = parse_view(s).map_err(|e| input(format!("--view: {e}")))?;
        }
        if let Some(s) = self.size {
            o.size = parse_size(s).map_err(|e| input(format!("--size: {e}")))?;
        }
        if let Some(s) = self.from {
            o.from = Some(number("--from", s)?);
        }
        if let Some(s) = self.to {
            o.to = Some(number("--to", s)?);
        }
        o.validate()?;
        Ok(o)
    }
}

/// The signals of a run that an animation shows, one row per sample.
#[derive(Clone, Debug, PartialEq)]
pub struct RunData {
    /// Joints per row.
    pub n: usize,
    /// Sample times (s), strictly increasing.
    pub t: Vec<f64>,
    /// Joint angles, `n` per row (rad).
    pub q: Vec<f64>,
    /// The reference, `n` per row (rad).
    pub q_ref: Vec<f64>,
    /// Tracking errors e = q_ref − q, `n` per row (rad).
    pub e: Vec<f64>,
    /// QP solve time per row (µs), when the run has one.
    pub qp_us: Option<Vec<f64>>,
}

impl RunData {
    /// A run holding pose `q` (reference `q_ref`) from 0 to `duration`, in
    /// two samples: for drawing a known pose.
    pub fn still(q: &[f64], q_ref: &[f64], duration: f64) -> RunData {
        let e: Vec<f64> = q_ref.iter().zip(q).map(|(r, q)| r - q).collect();
        RunData {
            n: q.len(),
            t: vec![0.0, duration],
            q: [q, q].concat(),
            q_ref: [q_ref, q_ref].concat(),
            e: [e.as_slice(), e.as_slice()].concat(),
            qp_us: None,
        }
    }

    fn rows(&self) -> usize {
        self.t.len()
    }

    fn row<'a>(&self, v: &'a [f64], r: usize) -> &'a [f64] {
        &v[r * self.n..(r + 1) * self.n]
    }

    /// The last row at or before `t` (0 before the start).
    fn row_at(&self, t: f64) -> usize {
        self.t.partition_point(|&s| s <= t).saturating_sub(1)
    }

    /// Linear interpolation of `v` (`q` or `q_ref`) at `t` into `out`.
    fn interpolate(&self, v: &[f64], t: f64, out: &mut [f64]) {
        let r = self.row_at(t);
        let a = self.row(v, r);
        if r + 1 >= self.rows() || t <= self.t[r] {
            out.copy_from_slice(a);
            return;
        }
        let b = self.row(v, r + 1);
        let w = (t - self.t[r]) / (self.t[r + 1] - self.t[r]);
        for ((o, a), b) in out.iter_mut().zip(a).zip(b) {
            *o = a + w * (b - a);
        }
    }
}

/// Reads a run directory: its arm from `config.toml` and its signals from
/// `trajectory.csv` (columns by name: `t`, `q1..qn`, `qref1..qn`, and
/// `e1..en`, `qp_us` when present).
pub fn read_run(dir: &Path) -> Result<(Arm, RunData), AnimateError> {
    let shown = dir.display();
    if !dir.is_dir() {
        return Err(input(format!(
            "{shown}: not a run directory (no such directory)"
        )));
    }
    let config_path = dir.join("config.toml");
    let traj_path = dir.join("trajectory.csv");
    for p in [&config_path, &traj_path] {
        if !p.is_file() {
            return Err(input(format!(
                "{shown}: not a run directory (no {})",
                p.file_name().map_or("?".into(), |n| n.to_string_lossy())
            )));
        }
    }
    let config = crate::config::load(&config_path).map_err(input)?;
    let arm = crate::config::robot(&config, &config_path.display().to_string()).map_err(input)?;
    let n = arm.dof();
    let names = |p: &'static str| (1..=n).map(move |j| format!("{p}{j}"));
    let spec = TableSpec::new()
        .required(["t".to_string()])
        .required(names("q"))
        .required(names("qref"))
        .optional(names("e"))
        .optional(["qp_us"]);
    let table = read_numeric_table(&traj_path, &spec).map_err(input)?;
    let source = table.source().to_string();
    if table.n_rows() < 2 {
        return Err(input(format!("{source}: fewer than two samples")));
    }
    let idx = |name: &str| table.column_index(name);
    let qi: Vec<usize> = names("q").filter_map(|c| idx(&c)).collect();
    let ri: Vec<usize> = names("qref").filter_map(|c| idx(&c)).collect();
    let ei: Option<Vec<usize>> = names("e").map(|c| idx(&c)).collect();
    let pi = idx("qp_us");
    let rows = table.n_rows();
    let mut run = RunData {
        n,
        t: Vec::with_capacity(rows),
        q: Vec::with_capacity(rows * n),
        q_ref: Vec::with_capacity(rows * n),
        e: Vec::with_capacity(rows * n),
        qp_us: pi.map(|_| Vec::with_capacity(rows)),
    };
    for r in 0..rows {
        let row = table.row(r);
        let t = row[0];
        if let Some(&last) = run.t.last() {
            if t <= last {
                return Err(input(format!(
                    "{source}:{}: column `t`: not after the previous sample",
                    table.line(r)
                )));
            }
        }
        run.t.push(t);
        run.q.extend(qi.iter().map(|&c| row[c]));
        run.q_ref.extend(ri.iter().map(|&c| row[c]));
        match &ei {
            Some(ei) => run.e.extend(ei.iter().map(|&c| row[c])),
            None => run
                .e
                .extend(qi.iter().zip(&ri).map(|(&a, &b)| row[b] - row[a])),
        }
        if let (Some(p), Some(v)) = (pi, run.qp_us.as_mut()) {
            v.push(row[p]);
        }
    }
    Ok((arm, run))
}

/// One rendered frame: `width × height` RGB pixels, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Width (pixels).
    pub width: u32,
    /// Height (pixels).
    pub height: u32,
    /// `3 · width · height` bytes, R G B per pixel.
    pub rgb: Vec<u8>,
}

impl Frame {
    /// A white frame.
    pub fn new(width: u32, height: u32) -> Frame {
        Frame {
            width,
            height,
            rgb: vec![255; 3 * width as usize * height as usize],
        }
    }

    /// The colour at (x, y).
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = 3 * (y as usize * self.width as usize + x as usize);
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// The frame as RGBA (opaque), e.g. for writing a PNG.
    pub fn to_rgba(&self) -> Vec<u8> {
        self.rgb
            .chunks_exact(3)
            .flat_map(|p| [p[0], p[1], p[2], 255])
            .collect()
    }

    /// Writes the frame as a PNG.
    pub fn write_png(&self, path: &Path) -> Result<(), AnimateError> {
        super::style::save_png(path, path, &self.rgb, (self.width, self.height))
            .map_err(|e| AnimateError::Output(e.0))
    }
}

/// Orthographic projection onto the frame.
#[derive(Clone, Copy, Debug)]
struct Projection {
    right: Vector3<f64>,
    up: Vector3<f64>,
    scale: f64,
    cx: f64,
    cy: f64,
}

impl Projection {
    fn axes(view: [f64; 2]) -> (Vector3<f64>, Vector3<f64>) {
        let (az, el) = (view[0].to_radians(), view[1].to_radians());
        let right = Vector3::new(-az.sin(), az.cos(), 0.0);
        let up = Vector3::new(-el.sin() * az.cos(), -el.sin() * az.sin(), el.cos());
        (right, up)
    }

    fn apply(&self, p: &Vector3<f64>) -> [f64; 2] {
        [
            self.cx + self.scale * p.dot(&self.right),
            self.cy - self.scale * p.dot(&self.up),
        ]
    }
}

/// A run ready to be drawn frame by frame.
pub struct Animation {
    chain: KinematicChain,
    name: String,
    run: RunData,
    width: u32,
    height: u32,
    fps: f64,
    speed: f64,
    t0: f64,
    frames: usize,
    proj: Projection,
    floor_z: f64,
    background: Vec<u8>,
    /// Pixel x of the chart's start and end times, and its y span.
    chart_x: [f64; 2],
    chart_y: [i32; 2],
    chart_t: [f64; 2],
    /// The tool point per run row, projected.
    tool_px: Vec<[f64; 2]>,
    font_px: f64,
    link_r: f64,
    marker_r: f64,
}

/// Where the arm's points are, for fitting the view: every joint origin of
/// a subsample of the rows, measured and reference.
fn fit_points(chain: &KinematicChain, run: &RunData) -> Vec<Vector3<f64>> {
    let n = chain.dof();
    let stride = (run.rows() / 400).max(1);
    let mut pts = vec![Vector3::zeros(); n + 1];
    let mut all = vec![Vector3::zeros()];
    let mut r = 0;
    while r < run.rows() {
        for v in [&run.q, &run.q_ref] {
            chain.joint_origins(run.row(v, r), &mut pts);
            all.extend_from_slice(&pts);
        }
        r = if r + 1 == run.rows() {
            r + 1
        } else {
            (r + stride).min(run.rows() - 1)
        };
    }
    all
}

impl Animation {
    /// Prepares the animation of `run` (of `arm`) with `opts`: checks the
    /// options and the time window, fits the view to the run's motion and
    /// draws the static background.
    pub fn new(arm: &Arm, run: RunData, opts: &AnimateOptions) -> Result<Animation, AnimateError> {
        opts.validate()?;
        register_bundled_font()?;
        let chain = arm.chain().clone();
        let n = chain.dof();
        if run.n != n || run.rows() < 2 {
            return Err(input(format!(
                "the run has {} joints in {} samples; the arm '{}' has {n}",
                run.n,
                run.rows(),
                arm.name()
            )));
        }
        let (start, end) = (run.t[0], run.t[run.rows() - 1]);
        let t0 = opts.from.unwrap_or(start).max(start);
        let t1 = opts.to.unwrap_or(end).min(end);
        if t0 >= t1 {
            return Err(input(format!(
                "--from {t0} must be before --to {t1} (the run spans {start} to {end} s)"
            )));
        }
        // Frame k shows t0 + k·speed/fps for 1/fps seconds: the window
        // plays in (t1 − t0)/speed seconds.
        let count = ((t1 - t0) * opts.fps / opts.speed - 1e-6).ceil().max(1.0);
        if count > MAX_FRAMES as f64 {
            return Err(input(format!(
                "{count} frames is more than {MAX_FRAMES}: shorten --from/--to, raise --speed or lower --fps"
            )));
        }
        let [width, height] = opts.size;
        let (w, h) = (width as f64, height as f64);
        let font_px = (h / 40.0).clamp(11.0, 28.0);
        let chart_h = (0.3 * h).round();
        let band = (1.8 * font_px).round();

        // Fit the motion, the floor and the axes into the arm's viewport.
        let pts = fit_points(&chain, &run);
        let reach = pts.iter().map(|p| p.norm()).fold(0.0, f64::max).max(1e-3);
        let min_z = pts.iter().map(|p| p.z).fold(0.0, f64::min);
        let floor_z = if min_z < 0.0 {
            min_z - 0.05 * reach
        } else {
            0.0
        };
        // The floor: a grid a little wider than the motion's horizontal reach.
        let wide = pts.iter().map(|p| p.x.hypot(p.y)).fold(0.0, f64::max);
        let step = nice_step(wide.max(0.3 * reach) / 3.0);
        let half = (1.1 * wide.max(0.3 * reach) / step).ceil() * step;
        let (right, up) = Projection::axes(opts.view);
        let mut fit: Vec<Vector3<f64>> = pts;
        for (x, y) in [(-half, -half), (-half, half), (half, -half), (half, half)] {
            fit.push(Vector3::new(x, y, floor_z));
        }
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for p in &fit {
            let (x, y) = (p.dot(&right), p.dot(&up));
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        let (vw, vh) = (w * 0.94, (h - chart_h - band) * 0.92);
        let scale = (vw / (x1 - x0).max(1e-9)).min(vh / (y1 - y0).max(1e-9));
        let proj = Projection {
            right,
            up,
            scale,
            cx: w / 2.0 - scale * (x0 + x1) / 2.0,
            cy: band + (h - chart_h - band) / 2.0 + scale * (y0 + y1) / 2.0,
        };
        let mut pts = vec![Vector3::zeros(); n + 1];
        let tool_px = (0..run.rows())
            .map(|r| {
                chain.joint_origins(run.row(&run.q, r), &mut pts);
                proj.apply(&pts[n])
            })
            .collect();
        let mut anim = Animation {
            name: arm.name().to_string(),
            chain,
            run,
            width,
            height,
            fps: opts.fps,
            speed: opts.speed,
            t0,
            frames: count as usize,
            proj,
            floor_z,
            background: Vec::new(),
            chart_x: [0.0, 1.0],
            chart_y: [0, 1],
            chart_t: [t0, t1],
            tool_px,
            font_px,
            link_r: (h / 100.0).clamp(2.0, 12.0),
            marker_r: (h / 110.0).clamp(2.5, 10.0),
        };
        anim.draw_background(half, step, chart_h as u32)?;
        Ok(anim)
    }

    /// Frames in the animation: the window's duration · fps / speed,
    /// rounded up.
    pub fn frame_count(&self) -> usize {
        self.frames
    }

    /// The run time shown by frame `k`.
    pub fn frame_time(&self, k: usize) -> f64 {
        self.t0 + k as f64 * self.speed / self.fps
    }

    /// Frame size (pixels).
    pub fn size(&self) -> [u32; 2] {
        [self.width, self.height]
    }

    /// Frames per second.
    pub fn fps(&self) -> f64 {
        self.fps
    }

    /// Where a point of the world frame lands on the frame (pixel x, y;
    /// pixel (i, j) covers [i, i + 1) × [j, j + 1)).
    pub fn project(&self, p: &Vector3<f64>) -> [f64; 2] {
        self.proj.apply(p)
    }

    /// The joint origins and the tip at `q` (world frame), as drawn.
    pub fn joint_origins(&self, q: &[f64]) -> Vec<Vector3<f64>> {
        let mut pts = vec![Vector3::zeros(); self.chain.dof() + 1];
        self.chain.joint_origins(q, &mut pts);
        pts
    }

    fn draw_background(&mut self, half: f64, step: f64, chart_h: u32) -> Result<(), AnimateError> {
        let (w, h) = (self.width, self.height);
        let mut frame = Frame::new(w, h);
        // Floor grid.
        let lines = (2.0 * half / step).round() as i32;
        for i in 0..=lines {
            let c = -half + i as f64 * step;
            let z = self.floor_z;
            for (a, b) in [
                (Vector3::new(c, -half, z), Vector3::new(c, half, z)),
                (Vector3::new(-half, c, z), Vector3::new(half, c, z)),
            ] {
                fill_capsule(&mut frame, self.project(&a), self.project(&b), 0.6, GRID);
            }
        }
        // Pedestal from the floor to the base, and the base axes.
        let origin = Vector3::zeros();
        let o = self.project(&origin);
        if self.floor_z < 0.0 {
            let f = self.project(&Vector3::new(0.0, 0.0, self.floor_z));
            fill_capsule(&mut frame, f, o, self.link_r * 1.4, PEDESTAL);
        }
        let len = 0.6 * step;
        let axes = [
            (Vector3::new(len, 0.0, 0.0), [214, 39, 40], "x"),
            (Vector3::new(0.0, len, 0.0), [44, 160, 44], "y"),
            (Vector3::new(0.0, 0.0, len), [31, 119, 180], "z"),
        ];
        for (tip, c, _) in &axes {
            fill_capsule(&mut frame, o, self.project(tip), 1.2, *c);
        }
        let (cx0, cx1, cy0, cy1) = {
            let root = BitMapBackend::with_buffer(&mut frame.rgb, (w, h)).into_drawing_area();
            let small = (FONT, self.font_px * 0.85).into_font();
            for (tip, c, label) in &axes {
                let p = self.project(&(tip * 1.18));
                let style = small.color(&RGBColor(c[0], c[1], c[2]));
                root.draw_text(label, &style, (p[0] as i32 - 4, p[1] as i32 - 8))
                    .map_err(plot_err)?;
            }
            let (_, bottom) = root.split_vertically(h - chart_h);
            let run = &self.run;
            let (r0, r1) = (run.row_at(self.chart_t[0]), run.row_at(self.chart_t[1]));
            let stride = ((r1 - r0) / (2 * w as usize)).max(1);
            let rows: Vec<usize> = (r0..=r1).step_by(stride).collect();
            let n = run.n;
            let mrad = |r: usize, j: usize| 1e3 * run.e[r * n + j];
            let yr = padded_range(rows.iter().flat_map(|&r| (0..n).map(move |j| mrad(r, j))));
            let label = (FONT, self.font_px * 0.8);
            let mut chart = ChartBuilder::on(&bottom)
                .margin_left(6)
                .margin_right((self.font_px * 2.4) as u32)
                .margin_top(4)
                .margin_bottom(4)
                .x_label_area_size((self.font_px * 1.6) as u32)
                .y_label_area_size((self.font_px * 4.2) as u32)
                .build_cartesian_2d(self.chart_t[0]..self.chart_t[1], yr)
                .map_err(plot_err)?;
            chart
                .configure_mesh()
                .y_desc("e [mrad]")
                .x_labels(8)
                .y_labels(4)
                .x_label_formatter(&|t| format!("{t} s"))
                .label_style(label)
                .axis_desc_style(label)
                .light_line_style(RGBColor(240, 240, 240))
                .bold_line_style(RGBColor(228, 228, 228))
                .draw()
                .map_err(plot_err)?;
            for j in 0..n {
                let c = PALETTE[j % PALETTE.len()];
                chart
                    .draw_series(LineSeries::new(
                        rows.iter().map(|&r| (run.t[r], mrad(r, j))),
                        ShapeStyle::from(&c).stroke_width(1),
                    ))
                    .map_err(plot_err)?;
            }
            let a = chart.backend_coord(&(self.chart_t[0], 0.0));
            let b = chart.backend_coord(&(self.chart_t[1], 0.0));
            let (_, ys) = chart.plotting_area().get_pixel_range();
            // The joints' names in their colours, in the right margin.
            let step = ((ys.end - ys.start) as f64 / n.max(1) as f64).min(1.3 * self.font_px);
            for j in 0..n {
                let c = PALETTE[j % PALETTE.len()];
                let style = (FONT, self.font_px * 0.8).into_font().color(&c);
                let y = ys.start + (j as f64 * step) as i32;
                root.draw_text(&format!("e{}", j + 1), &style, (b.0 + 6, y))
                    .map_err(plot_err)?;
            }
            (a.0 as f64, b.0 as f64, ys.start, ys.end)
        };
        self.chart_x = [cx0, cx1];
        self.chart_y = [cy0, cy1];
        self.background = frame.rgb;
        Ok(())
    }

    /// Draws frame `k` into `frame` (which must have this animation's size).
    pub fn render(&self, k: usize, frame: &mut Frame) -> Result<(), AnimateError> {
        let t = self.frame_time(k);
        let n = self.run.n;
        let mut q = vec![0.0; n];
        let mut q_ref = vec![0.0; n];
        self.run.interpolate(&self.run.q, t, &mut q);
        self.run.interpolate(&self.run.q_ref, t, &mut q_ref);
        self.render_pose(t, &q, &q_ref, frame)
    }

    /// Draws the arm at `q` with the reference at `q_ref`, and the run's
    /// signals at time `t`, into `frame`.
    pub fn render_pose(
        &self,
        t: f64,
        q: &[f64],
        q_ref: &[f64],
        frame: &mut Frame,
    ) -> Result<(), AnimateError> {
        assert_eq!(
            [frame.width, frame.height],
            [self.width, self.height],
            "frame size"
        );
        frame.rgb.copy_from_slice(&self.background);
        let base = self.project(&Vector3::zeros());
        let ghost: Vec<[f64; 2]> = self
            .joint_origins(q_ref)
            .iter()
            .map(|p| self.project(p))
            .collect();
        let arm: Vec<[f64; 2]> = self
            .joint_origins(q)
            .iter()
            .map(|p| self.project(p))
            .collect();
        // Ghost (reference) beneath, slightly wider.
        let mut prev = base;
        for p in &ghost {
            fill_capsule(frame, prev, *p, self.link_r + 2.5, GHOST);
            prev = *p;
        }
        // Trail of the tool point over the last seconds.
        let r_now = self.run.row_at(t);
        let r_old = self.run.row_at(t - TRAIL_SECONDS);
        let stride = ((r_now - r_old) / 150).max(1);
        let mut r = r_old;
        while r + stride <= r_now {
            let age = (t - self.run.t[r]) / TRAIL_SECONDS;
            let level = ((1.0 - age.clamp(0.0, 1.0)) * TRAIL_LEVELS as f64).ceil() as usize;
            let c = trail_colour(level.clamp(1, TRAIL_LEVELS));
            fill_capsule(frame, self.tool_px[r], self.tool_px[r + stride], 1.6, c);
            r += stride;
        }
        if r < r_now || r_now == r_old {
            fill_capsule(frame, self.tool_px[r], arm[arm.len() - 1], 1.6, TRAIL);
        }
        // The arm, then its joints on top.
        let mut prev = base;
        for p in &arm {
            fill_capsule(frame, prev, *p, self.link_r, LINK);
            prev = *p;
        }
        for p in &arm {
            fill_disc(frame, *p, self.marker_r + 1.5, MARKER_RING);
        }
        for p in &arm {
            fill_disc(frame, *p, self.marker_r, JOINT_MARKER);
        }
        // Cursor on the strip chart.
        let [x0, x1] = self.chart_x;
        let [c0, c1] = self.chart_t;
        let x = x0 + (t - c0) / (c1 - c0) * (x1 - x0);
        let [y0, y1] = self.chart_y;
        fill_capsule(frame, [x, y0 as f64], [x, y1 as f64], 1.0, CURSOR);
        // Text.
        let r = self.run.row_at(t);
        let e = self.run.row(&self.run.e, r);
        let (worst, j) = e
            .iter()
            .enumerate()
            .map(|(j, v)| (v.abs(), j))
            .fold((0.0, 0), |a, b| if b.0 > a.0 { b } else { a });
        let mut text = format!(
            "t = {t:.2} s    worst |e| = {:.2} mrad (joint {})",
            1e3 * worst,
            j + 1
        );
        if let Some(qp) = &self.run.qp_us {
            text.push_str(&format!("    QP {:.1} µs", qp[r]));
        }
        let (w, h) = (self.width, self.height);
        let root = BitMapBackend::with_buffer(&mut frame.rgb, (w, h)).into_drawing_area();
        let style = (FONT, self.font_px).into_font().color(&BLACK);
        let pad = (self.font_px * 0.5) as i32;
        root.draw_text(&text, &style, (pad, pad))
            .map_err(plot_err)?;
        let right = format!("{}  ×{}", self.name, self.speed);
        let grey = (FONT, self.font_px * 0.85)
            .into_font()
            .color(&RGBColor(110, 110, 110));
        let (tw, _) = root.estimate_text_size(&right, &grey).map_err(plot_err)?;
        root.draw_text(&right, &grey, (w as i32 - tw as i32 - pad, pad))
            .map_err(plot_err)?;
        Ok(())
    }
}

fn plot_err<E: std::fmt::Display>(e: E) -> AnimateError {
    AnimateError::Plot(PlotError(format!(
        "animation: {}",
        super::style::in_words(&e.to_string())
    )))
}

fn blend(c: [u8; 3], a: f64) -> [u8; 3] {
    let m = |x: u8| (255.0 + a * (x as f64 - 255.0)).round() as u8;
    [m(c[0]), m(c[1]), m(c[2])]
}

/// The trail colour at fading level 1 (lightest) ..= TRAIL_LEVELS (full).
// `pub` only for its tests, outside the crate in tests/ (so that
// `cargo test` compiles the library once): not part of the API.
#[doc(hidden)]
pub fn trail_colour(level: usize) -> [u8; 3] {
    blend(TRAIL, level as f64 / TRAIL_LEVELS as f64)
}

#[inline]
fn put(frame: &mut Frame, x: i64, y: i64, c: [u8; 3]) {
    let i = 3 * (y as usize * frame.width as usize + x as usize);
    frame.rgb[i..i + 3].copy_from_slice(&c);
}

/// Fills every pixel whose centre lies within `r` of the segment a–b.
fn fill_capsule(frame: &mut Frame, a: [f64; 2], b: [f64; 2], r: f64, c: [u8; 3]) {
    let (w, h) = (frame.width as i64, frame.height as i64);
    let xa = ((a[0].min(b[0]) - r).floor() as i64).max(0);
    let xb = ((a[0].max(b[0]) + r).ceil() as i64).min(w - 1);
    let ya = ((a[1].min(b[1]) - r).floor() as i64).max(0);
    let yb = ((a[1].max(b[1]) + r).ceil() as i64).min(h - 1);
    let d = [b[0] - a[0], b[1] - a[1]];
    let dd = d[0] * d[0] + d[1] * d[1];
    let r2 = r * r;
    for y in ya..=yb {
        let py = y as f64 + 0.5 - a[1];
        // Only the pixels within r of the segment's line (so that long
        // diagonal lines do not scan their whole bounding box).
        let (mut lo, mut hi) = (xa, xb);
        if d[1].abs() > 1e-9 {
            let rl = r * dd.sqrt();
            let (u, v) = ((py * d[0] - rl) / d[1], (py * d[0] + rl) / d[1]);
            lo = lo.max((u.min(v) + a[0] - 0.5).floor() as i64);
            hi = hi.min((u.max(v) + a[0] - 0.5).ceil() as i64);
        }
        for x in lo..=hi {
            let px = x as f64 + 0.5 - a[0];
            let s = if dd > 0.0 {
                ((px * d[0] + py * d[1]) / dd).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let (ex, ey) = (px - s * d[0], py - s * d[1]);
            if ex * ex + ey * ey <= r2 {
                put(frame, x, y, c);
            }
        }
    }
}

/// Fills every pixel whose centre lies within `r` of `p`.
fn fill_disc(frame: &mut Frame, p: [f64; 2], r: f64, c: [u8; 3]) {
    fill_capsule(frame, p, p, r, c);
}

// ---- encoding ---------------------------------------------------------------

/// The transparent palette index ("unchanged since the last frame").
// `pub` only for its tests, outside the crate in tests/ (so that
// `cargo test` compiles the library once): not part of the API.
#[doc(hidden)]
pub const TRANSPARENT: u8 = 255;

/// The fixed palette: the drawing colours exactly, the chart's curve
/// colours, grey levels for text, and a colour cube for the rest.
// `pub` only for its tests, outside the crate in tests/ (so that
// `cargo test` compiles the library once): not part of the API.
#[doc(hidden)]
pub fn palette() -> &'static (Vec<[u8; 3]>, Vec<u8>) {
    static P: OnceLock<(Vec<[u8; 3]>, Vec<u8>)> = OnceLock::new();
    P.get_or_init(|| {
        let mut p: Vec<[u8; 3]> = vec![
            BACKGROUND,
            [0, 0, 0],
            JOINT_MARKER,
            LINK,
            PEDESTAL,
            GHOST,
            MARKER_RING,
            GRID,
            CURSOR,
            [214, 39, 40],
            [44, 160, 44],
            [31, 119, 180],
            [110, 110, 110],
            [240, 240, 240],
            [228, 228, 228],
            [200, 200, 200],
        ];
        // The joint colours of every figure (`style::PALETTE`), each with
        // its half-way blend into the background: the anti-aliased edges
        // of the error curves and the joints' names in the chart.
        for c in PALETTE {
            let c = [c.0, c.1, c.2];
            p.push(c);
            p.push(std::array::from_fn(|m| {
                ((u16::from(c[m]) + u16::from(BACKGROUND[m])) / 2) as u8
            }));
        }
        for l in 1..=TRAIL_LEVELS {
            p.push(trail_colour(l));
        }
        for g in (4..252).step_by(4) {
            p.push([g as u8; 3]);
        }
        let levels = [0u8, 64, 128, 192, 255];
        'cube: for r in levels {
            for g in levels {
                for b in levels {
                    if p.len() >= TRANSPARENT as usize {
                        break 'cube;
                    }
                    if !p.contains(&[r, g, b]) {
                        p.push([r, g, b]);
                    }
                }
            }
        }
        p.truncate(TRANSPARENT as usize);
        // A 6-bit-per-channel table: the nearest entry to each cell's
        // centre, or an exact palette colour inside the cell.
        let mut lut = vec![0u8; 1 << 18];
        for (i, slot) in lut.iter_mut().enumerate() {
            let c = [(i >> 12) as i32, ((i >> 6) & 63) as i32, (i & 63) as i32];
            let centre = c.map(|v| v * 4 + 2);
            let mut best = (i32::MAX, 0usize);
            for (k, e) in p.iter().enumerate() {
                let inside = (0..3).all(|m| (e[m] as i32) >> 2 == c[m]);
                if inside {
                    best = (-1, k);
                    break;
                }
                let d: i32 = (0..3).map(|m| (e[m] as i32 - centre[m]).pow(2)).sum();
                if d < best.0 {
                    best = (d, k);
                }
            }
            *slot = best.1 as u8;
        }
        (p, lut)
    })
}

#[inline]
// `pub` only for its tests, outside the crate in tests/ (so that
// `cargo test` compiles the library once): not part of the API.
#[doc(hidden)]
pub fn lut_index(c: &[u8]) -> usize {
    ((c[0] as usize >> 2) << 12) | ((c[1] as usize >> 2) << 6) | (c[2] as usize >> 2)
}

/// Writes frames to a GIF with the fixed palette, each frame after the
/// first as the rectangle of pixels that changed (the rest transparent).
pub struct GifWriter<W: Write> {
    encoder: gif::Encoder<W>,
    width: u32,
    height: u32,
    fps: f64,
    frames: usize,
    previous: Vec<u8>,
    current: Vec<u8>,
    patch: Vec<u8>,
}

fn gif_err(e: gif::EncodingError) -> AnimateError {
    AnimateError::Output(format!("writing the GIF: {e}"))
}

impl<W: Write> GifWriter<W> {
    /// Starts a looping GIF of `width × height` at `fps`.
    pub fn new(out: W, width: u32, height: u32, fps: f64) -> Result<Self, AnimateError> {
        let (p, _) = palette();
        let mut flat: Vec<u8> = p.iter().flatten().copied().collect();
        flat.resize(3 * 256, 255);
        let mut encoder =
            gif::Encoder::new(out, width as u16, height as u16, &flat).map_err(gif_err)?;
        encoder.set_repeat(gif::Repeat::Infinite).map_err(gif_err)?;
        let size = width as usize * height as usize;
        Ok(GifWriter {
            encoder,
            width,
            height,
            fps,
            frames: 0,
            previous: vec![0; size],
            current: vec![0; size],
            patch: Vec::with_capacity(size),
        })
    }

    /// Appends a frame.
    pub fn push(&mut self, frame: &Frame) -> Result<(), AnimateError> {
        assert_eq!([frame.width, frame.height], [self.width, self.height]);
        let (_, lut) = palette();
        for (i, px) in self.current.iter_mut().zip(frame.rgb.chunks_exact(3)) {
            *i = lut[lut_index(px)];
        }
        let w = self.width as usize;
        let k = self.frames;
        // Delays that add up to k/fps seconds in centiseconds.
        let cs = |k: usize| (100.0 * k as f64 / self.fps).round() as i64;
        let delay = (cs(k + 1) - cs(k)).clamp(1, u16::MAX as i64) as u16;
        let (mut x0, mut x1, mut y0, mut y1) = (0, w, 0, self.height as usize);
        if k > 0 {
            (x0, x1, y0, y1) = (usize::MAX, 0, usize::MAX, 0);
            for (y, (c, p)) in self
                .current
                .chunks_exact(w)
                .zip(self.previous.chunks_exact(w))
                .enumerate()
            {
                if c == p {
                    continue;
                }
                let first = c.iter().zip(p).position(|(a, b)| a != b).unwrap_or(0);
                let last = w - c.iter().zip(p).rev().position(|(a, b)| a != b).unwrap_or(0);
                x0 = x0.min(first);
                x1 = x1.max(last);
                y0 = y0.min(y);
                y1 = y + 1;
            }
            if x1 == 0 {
                (x0, x1, y0, y1) = (0, 1, 0, 1);
            }
        }
        self.patch.clear();
        for y in y0..y1 {
            let row = y * w;
            if k == 0 {
                self.patch
                    .extend_from_slice(&self.current[row + x0..row + x1]);
            } else {
                self.patch.extend(
                    self.current[row + x0..row + x1]
                        .iter()
                        .zip(&self.previous[row + x0..row + x1])
                        .map(|(&c, &p)| if c == p { TRANSPARENT } else { c }),
                );
            }
        }
        let gif_frame = gif::Frame {
            delay,
            dispose: gif::DisposalMethod::Keep,
            transparent: (k > 0).then_some(TRANSPARENT),
            left: x0 as u16,
            top: y0 as u16,
            width: (x1 - x0) as u16,
            height: (y1 - y0) as u16,
            buffer: std::borrow::Cow::Borrowed(&self.patch),
            ..gif::Frame::default()
        };
        self.encoder.write_frame(&gif_frame).map_err(gif_err)?;
        std::mem::swap(&mut self.previous, &mut self.current);
        self.frames += 1;
        Ok(())
    }

    /// Writes the trailer and gives back the writer.
    pub fn finish(self) -> Result<W, AnimateError> {
        self.encoder.into_inner().map_err(gif_err)
    }
}

/// Renders every frame of `anim` and writes the GIF to `out`; returns the
/// number of frames.
pub fn write_gif<W: Write>(anim: &Animation, out: W) -> Result<usize, AnimateError> {
    let [w, h] = anim.size();
    let mut writer = GifWriter::new(out, w, h, anim.fps())?;
    let mut frame = Frame::new(w, h);
    for k in 0..anim.frame_count() {
        anim.render(k, &mut frame)?;
        writer.push(&frame)?;
    }
    writer.finish()?;
    Ok(anim.frame_count())
}

/// What [`animate_run`] wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct AnimateOutcome {
    /// The GIF.
    pub path: PathBuf,
    /// Its frames.
    pub frames: usize,
    /// Its size in bytes.
    pub bytes: u64,
}

/// Animates the run in `dir` into `out` (default `dir/animation.gif`),
/// written atomically: nothing is written unless the whole GIF is.
pub fn animate_run(
    dir: &Path,
    out: Option<&Path>,
    opts: &AnimateOptions,
) -> Result<AnimateOutcome, AnimateError> {
    opts.validate()?;
    let (arm, run) = read_run(dir)?;
    let anim = Animation::new(&arm, run, opts)?;
    let path = out.map_or_else(|| dir.join("animation.gif"), Path::to_path_buf);
    let mut failure = None;
    let written = crate::io::write_atomically(&path, |w| {
        write_gif(&anim, w).map_err(|e| {
            let io = std::io::Error::other(e.to_string());
            failure = Some(e);
            io
        })
    });
    let frames = match (written, failure) {
        (Ok(frames), _) => frames,
        (Err(_), Some(e)) => return Err(e),
        (Err(e), None) => return Err(AnimateError::Output(e.to_string())),
    };
    let bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    Ok(AnimateOutcome {
        path,
        frames,
        bytes,
    })
}

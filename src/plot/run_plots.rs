//! The figures of a closed-loop run, drawn from its [`RunRecord`]:
//! - `tracking.png` / `tracking.svg`: q1 and q2 with their references over
//!   time, in the style of the paper's Fig. 3;
//! - `errors.png`: e1..e6 (mrad);
//! - `effort.png`: the outer loop's u (rad/s²) above the torque τ (N·m).

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{padded_range, register_bundled_font, PlotError, FONT, PALETTE};
use crate::sim::RunRecord;

fn err<E: std::fmt::Debug>(what: &str) -> impl FnOnce(E) -> PlotError + '_ {
    move |e| PlotError(format!("{what}: {e:?}"))
}

fn time_range(record: &RunRecord) -> std::ops::Range<f64> {
    let t_end = record.samples.last().map_or(1.0, |s| s.t);
    0.0..t_end.max(record.h)
}

fn draw_tracking<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    record: &RunRecord,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(err("tracking"))?;
    let panels = root.split_evenly((2, 1));
    for (joint, area) in panels.iter().enumerate() {
        let r = padded_range(
            record
                .samples
                .iter()
                .flat_map(|s| [s.q[joint], s.q_ref[joint]]),
        );
        let mut chart = ChartBuilder::on(area)
            .caption(format!("joint {}", joint + 1), (FONT, 22))
            .margin(12)
            .x_label_area_size(42)
            .y_label_area_size(64)
            .build_cartesian_2d(time_range(record), r)
            .map_err(err("tracking"))?;
        chart
            .configure_mesh()
            .x_desc("time [s]")
            .y_desc(format!("q{} [rad]", joint + 1))
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 17))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(err("tracking"))?;
        chart
            .draw_series(LineSeries::new(
                record.samples.iter().map(|s| (s.t, s.q_ref[joint])),
                ShapeStyle::from(&BLACK).stroke_width(2),
            ))
            .map_err(err("tracking"))?
            .label(format!("reference q{}ref", joint + 1))
            .legend(|(x, y)| {
                PathElement::new(
                    vec![(x, y), (x + 20, y)],
                    ShapeStyle::from(&BLACK).stroke_width(2),
                )
            });
        let c = PALETTE[joint];
        chart
            .draw_series(LineSeries::new(
                record.samples.iter().map(|s| (s.t, s.q[joint])),
                ShapeStyle::from(&c).stroke_width(2),
            ))
            .map_err(err("tracking"))?
            .label(format!("q{} (plant)", joint + 1))
            .legend(move |(x, y)| {
                PathElement::new(
                    vec![(x, y), (x + 20, y)],
                    ShapeStyle::from(&c).stroke_width(2),
                )
            });
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font((FONT, 15))
            .draw()
            .map_err(err("tracking"))?;
    }
    root.present().map_err(err("tracking"))
}

/// One panel of six joint series.
fn draw_joint_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    record: &RunRecord,
    title: &str,
    y_desc: &str,
    name: &str,
    value: impl Fn(&crate::sim::SampleRecord, usize) -> f64,
) -> Result<(), PlotError>
where
    DB::ErrorType: 'static,
{
    let r = padded_range(
        record
            .samples
            .iter()
            .flat_map(|s| (0..6).map(|j| value(s, j)).collect::<Vec<_>>()),
    );
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 22))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(64)
        .build_cartesian_2d(time_range(record), r)
        .map_err(err(title))?;
    chart
        .configure_mesh()
        .x_desc("time [s]")
        .y_desc(y_desc)
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err(title))?;
    for (j, &c) in PALETTE.iter().take(6).enumerate() {
        chart
            .draw_series(LineSeries::new(
                record.samples.iter().map(|s| (s.t, value(s, j))),
                ShapeStyle::from(&c).stroke_width(1),
            ))
            .map_err(err(title))?
            .label(format!("{name}{}", j + 1))
            .legend(move |(x, y)| {
                PathElement::new(
                    vec![(x, y), (x + 20, y)],
                    ShapeStyle::from(&c).stroke_width(2),
                )
            });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 14))
        .draw()
        .map_err(err(title))?;
    Ok(())
}

/// Writes `tracking.png` (1000 × 700) and `tracking.svg`.
pub fn tracking(png: &Path, svg: &Path, record: &RunRecord) -> Result<(), PlotError> {
    register_bundled_font()?;
    draw_tracking(
        &BitMapBackend::new(png, (1000, 700)).into_drawing_area(),
        record,
    )?;
    draw_tracking(
        &SVGBackend::new(svg, (1000, 700)).into_drawing_area(),
        record,
    )
}

/// Writes `errors.png`: e1..e6 in mrad.
pub fn errors(png: &Path, record: &RunRecord) -> Result<(), PlotError> {
    register_bundled_font()?;
    let root = BitMapBackend::new(png, (1000, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(err("errors"))?;
    draw_joint_panel(
        &root,
        record,
        "tracking error e = qref − q",
        "e [mrad]",
        "e",
        |s, j| 1e3 * s.e[j],
    )?;
    root.present().map_err(err("errors"))
}

/// Writes `effort.png`: u above τ.
pub fn effort(png: &Path, record: &RunRecord) -> Result<(), PlotError> {
    register_bundled_font()?;
    let root = BitMapBackend::new(png, (1000, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(err("effort"))?;
    let panels = root.split_evenly((2, 1));
    draw_joint_panel(
        &panels[0],
        record,
        "outer-loop output u",
        "u [rad/s²]",
        "u",
        |s, j| s.u[j],
    )?;
    draw_joint_panel(
        &panels[1],
        record,
        "joint torque τ",
        "τ [N·m]",
        "tau",
        |s, j| s.tau[j],
    )?;
    root.present().map_err(err("effort"))
}

/// Writes every figure of a run into `dir`.
pub fn write_run_plots(dir: &Path, record: &RunRecord) -> Result<(), PlotError> {
    tracking(&dir.join("tracking.png"), &dir.join("tracking.svg"), record)?;
    errors(&dir.join("errors.png"), record)?;
    effort(&dir.join("effort.png"), record)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::JointVector;
    use crate::sim::record::{RecordBounds, SampleRecord};

    fn synthetic() -> RunRecord {
        RunRecord {
            h: 0.01,
            bounds: RecordBounds::none(6),
            u_initial: JointVector::from([0.0; 6]),
            diverged_at: None,
            samples: (0..500)
                .map(|k| {
                    let t = k as f64 * 0.01;
                    let mut s = SampleRecord {
                        t,
                        ..SampleRecord::zeros(6)
                    };
                    for j in 0..6 {
                        s.q_ref[j] = (t + j as f64).sin();
                        s.q[j] = (t + j as f64 - 0.05).sin();
                        s.e[j] = s.q_ref[j] - s.q[j];
                        s.u[j] = (3.0 * t).cos() * j as f64;
                        s.tau[j] = 10.0 * (2.0 * t).sin();
                    }
                    s
                })
                .collect(),
        }
    }

    /// Draws the tracking figure into an RGB buffer.
    fn tracking_pixels(rec: &RunRecord) -> Vec<u8> {
        register_bundled_font().unwrap();
        let mut buf = vec![0u8; 1000 * 700 * 3];
        draw_tracking(
            &BitMapBackend::with_buffer(&mut buf, (1000, 700)).into_drawing_area(),
            rec,
        )
        .unwrap();
        buf
    }

    fn count(buf: &[u8], pred: impl Fn(&[u8]) -> bool) -> usize {
        buf.chunks_exact(3).filter(|p| pred(p)).count()
    }

    #[test]
    fn tracking_draws_q1_and_q2_with_references_and_text() {
        let rec = synthetic();
        let buf = tracking_pixels(&rec);
        let n = (buf.len() / 3) as f64;
        let ink = count(&buf, |p| p != [255, 255, 255]) as f64 / n;
        // Axes, grid, text and curves: some ink, but mostly white.
        assert!(ink > 0.01 && ink < 0.5, "{ink}");
        let colour = |c: RGBColor| count(&buf, |p| p == [c.0, c.1, c.2]);
        assert!(colour(PALETTE[0]) > 500);
        assert!(colour(PALETTE[1]) > 500);
        assert_eq!(colour(PALETTE[2]), 0, "only q1 and q2 are shown");
        assert!(
            count(&buf, |p| p == [0, 0, 0]) > 1000,
            "black references, axes and text"
        );
    }

    #[test]
    fn figures_are_written_as_png_and_svg_with_labels_and_legends() {
        let dir = tempfile::tempdir().unwrap();
        write_run_plots(dir.path(), &synthetic()).unwrap();
        for name in ["tracking.png", "errors.png", "effort.png"] {
            let bytes = std::fs::read(dir.path().join(name)).unwrap();
            assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{name}");
            assert!(bytes.len() > 10_000, "{name}");
        }
        let svg = std::fs::read_to_string(dir.path().join("tracking.svg")).unwrap();
        for text in [
            "time [s]",
            "q1 [rad]",
            "q2 [rad]",
            "reference q1ref",
            "q2 (plant)",
        ] {
            assert!(svg.contains(text), "svg lacks {text}");
        }
    }

    #[test]
    fn an_empty_record_still_draws() {
        let dir = tempfile::tempdir().unwrap();
        let mut rec = synthetic();
        rec.samples.truncate(1);
        write_run_plots(dir.path(), &rec).unwrap();
        assert!(dir.path().join("effort.png").exists());
        rec.samples.clear();
        write_run_plots(dir.path(), &rec).unwrap();
    }
}

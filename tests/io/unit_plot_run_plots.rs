//! The unit tests of `puma_mpc::plot::run_plots`, moved out of
//! `src/plot/run_plots.rs` so that `cargo test` compiles the library once.

use plotters::prelude::*;
use puma_mpc::plot::register_bundled_font;
use puma_mpc::plot::run_plots::*;
use puma_mpc::plot::study_plots::draw_grid;
use puma_mpc::plot::study_plots::Panel;
use puma_mpc::plot::style::colour;
use puma_mpc::robot::JointVector;
use puma_mpc::sim::record::RecordBounds;
use puma_mpc::sim::RunRecord;
use puma_mpc::sim::SampleRecord;

fn synthetic() -> RunRecord {
    RunRecord {
        h: 0.01,
        bounds: RecordBounds::none(6),
        u_initial: JointVector::from([0.0; 6]),
        diverged_at: None,
        divergence: None,
        samples: (0..500)
            .map(|k| {
                let t = k as f64 * 0.01;
                let mut s = SampleRecord {
                    t,
                    ..SampleRecord::zeros(6)
                };
                for j in 0..s.q.len() {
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

/// Draws panels into an RGB buffer.
fn pixels(panels: &[Panel], cols: usize, (w, h): (u32, u32)) -> Vec<u8> {
    register_bundled_font().unwrap();
    let mut buf = vec![0u8; (w * h * 3) as usize];
    draw_grid(
        &BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area(),
        panels,
        cols,
    )
    .unwrap();
    buf
}

fn count(buf: &[u8], pred: impl Fn(&[u8]) -> bool) -> usize {
    buf.chunks_exact(3).filter(|p| pred(p)).count()
}

fn has(buf: &[u8], c: RGBColor) -> usize {
    count(buf, |p| p == [c.0, c.1, c.2])
}

#[test]
fn tracking_draws_q1_and_q2_with_references_and_text() {
    let panels = tracking_panels(&synthetic());
    assert_eq!(panels.len(), 2);
    let buf = pixels(&panels, 1, (1000, 700));
    let n = (buf.len() / 3) as f64;
    let ink = count(&buf, |p| p != [255, 255, 255]) as f64 / n;
    // Axes, grid, text and curves: some ink, but mostly white.
    assert!(ink > 0.01 && ink < 0.5, "{ink}");
    assert!(has(&buf, colour(0)) > 500);
    assert!(has(&buf, colour(1)) > 500);
    assert_eq!(has(&buf, colour(2)), 0, "only q1 and q2 are shown");
    assert!(
        count(&buf, |p| p == [0, 0, 0]) > 1000,
        "black references, axes and text"
    );
}

#[test]
fn figures_are_written_as_png_and_svg_with_labels_and_legends() {
    let dir = tempfile::tempdir().unwrap();
    write_run_plots(dir.path(), &synthetic()).unwrap();
    for name in ["tracking", "errors", "effort"] {
        let bytes = std::fs::read(dir.path().join(format!("{name}.png"))).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{name}");
        assert!(bytes.len() > 10_000, "{name}");
        let svg = std::fs::read_to_string(dir.path().join(format!("{name}.svg"))).unwrap();
        assert!(svg.contains("time [s]"), "{name}.svg lacks its time axis");
    }
    let svg = std::fs::read_to_string(dir.path().join("tracking.svg")).unwrap();
    for text in ["q1 [rad]", "q2 [rad]", "reference q1ref", "q2 (plant)"] {
        assert!(svg.contains(text), "svg lacks {text}");
    }
    let svg = std::fs::read_to_string(dir.path().join("errors.svg")).unwrap();
    let texts = crate::svg::svg_texts(&svg);
    for text in ["e1…e6 [mrad]", "e1", "e6"] {
        assert!(texts.iter().any(|t| t == text), "errors.svg lacks {text}");
    }
}

/// `n` joints of sines, joint j at frequency j + 1.
fn series(n: usize) -> JointSeries {
    let t: Vec<f64> = (0..300).map(|k| k as f64 * 0.01).collect();
    JointSeries {
        values: (0..n)
            .map(|j| t.iter().map(|t| (t * (j + 1) as f64).sin()).collect())
            .collect(),
        t,
    }
}

#[test]
fn any_number_of_joints_gets_every_joint_in_its_own_colour() {
    for n in [1, 2, 6, 7, 12] {
        let (panels, cols) = errors_panels(&series(n));
        let drawn: usize = panels.iter().map(|p| p.curves.len()).sum();
        assert_eq!(drawn, n, "n = {n}: one curve per joint");
        if n <= 6 {
            assert_eq!((panels.len(), cols), (1, 1), "n = {n}");
        } else {
            // One panel per joint, whole rows.
            assert!(cols >= 3 && panels.len() % cols == 0, "n = {n}");
            assert!(panels.iter().filter(|p| !p.curves.is_empty()).count() == n);
        }
        let size = size(panels.len(), cols, 500);
        let buf = pixels(&panels, cols, size);
        for j in 0..n {
            assert!(
                has(&buf, colour(j)) > 50,
                "n = {n}: joint {} not drawn",
                j + 1
            );
        }
        let (u, tau) = (series(n), series(n));
        let (panels, _) = effort_panels(&u, &tau);
        let drawn: usize = panels.iter().map(|p| p.curves.len()).sum();
        assert_eq!(drawn, 2 * n, "n = {n}: u and τ of every joint");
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

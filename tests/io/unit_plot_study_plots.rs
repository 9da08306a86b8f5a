//! The unit tests of `puma_mpc::plot::study_plots`, moved out of
//! `src/plot/study_plots.rs` so that `cargo test` compiles the library once.

use puma_mpc::plot::study_plots::*;

fn panel() -> Panel {
    Panel {
        title: "test".into(),
        x_label: "x [s]".into(),
        y_label: "y [rad]".into(),
        curves: vec![
            Curve {
                label: "a".into(),
                points: (0..50).map(|i| (i as f64, (i as f64).sin())).collect(),
                colour: 0,
                style: CurveStyle::Line,
            },
            Curve {
                label: String::new(),
                points: vec![(0.0, 1.0), (49.0, 1.0)],
                colour: 0,
                style: CurveStyle::Limit,
            },
            Curve {
                label: "b".into(),
                points: vec![(1.0, 0.5), (10.0, -0.5)],
                colour: 1,
                style: CurveStyle::Markers,
            },
            Curve {
                label: "c".into(),
                points: vec![(1.0, 0.2), (40.0, -0.2)],
                colour: 2,
                style: CurveStyle::Dashed,
            },
        ],
        ..Panel::default()
    }
}

#[test]
fn a_figure_is_written_as_png_and_svg() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("f.png");
    write_panels(&png, &[panel(), panel()], 300).unwrap();
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    let text = std::fs::read_to_string(dir.path().join("f.svg")).unwrap();
    assert!(text.contains("<svg") && text.contains("y [rad]"));
}

#[test]
fn crossings_are_found_by_interpolation() {
    // y = x and y = 1 - x cross at 0.5.
    let a = [(0.0, 0.0), (1.0, 1.0)];
    let b = [(0.0, 1.0), (1.0, 0.0)];
    let (x, y) = crossing(&a, &b).unwrap();
    assert!((x - 0.5).abs() < 1e-12 && (y - 0.5).abs() < 1e-12);
    assert_eq!(crossing(&a, &[(0.0, 2.0), (1.0, 3.0)]), None);
}

#[test]
fn a_log_axis_is_labelled_log_with_decade_labels() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("f.png");
    let p = Panel {
        x_label: "h [ms]".into(),
        y_label: "RMS e [mrad]".into(),
        curves: vec![Curve {
            label: "mpc".into(),
            points: vec![(1.0, 0.0175), (2.0, 0.0524), (5.0, 0.273), (10.0, 1.75)],
            colour: 0,
            style: CurveStyle::Markers,
        }],
        ..Panel::default()
    };
    write_panels(&png, &[p], 400).unwrap();
    let svg = std::fs::read_to_string(dir.path().join("f.svg")).unwrap();
    let texts = crate::svg::svg_texts(&svg);
    let has = |s: &str| texts.iter().any(|t| t == s);
    assert!(has("h [ms] (log)"), "x axis not log");
    assert!(has("RMS e [mrad] (log)"), "y axis not log");
    // x over 1…10 ms, y over 0.0175…1.75 mrad.
    for decade in ["0.1", "1", "10"] {
        assert!(has(decade), "no tick {decade}");
    }
}

//! The unit tests of `puma_mpc::plot::tune_plots`, moved out of
//! `src/plot/tune_plots.rs` so that `cargo test` compiles the library once.

use puma_mpc::plot::tune_plots::*;

fn axis(f: &str) -> TuneAxis {
    TuneAxis {
        field: f.into(),
        labels: vec!["1".into(), "2;2;2;2.5;2;2".into(), "3".into()],
        paper: Some(1),
    }
}

fn points() -> Vec<TunePoint> {
    (0..9)
        .map(|i| TunePoint {
            position: vec![i / 3, i % 3],
            objective: 1e-3 * (1.0 + i as f64),
            ok: i != 4,
        })
        .collect()
}

#[test]
fn draws_a_heatmap_for_two_axes_and_a_scatter_otherwise() {
    let dir = tempfile::tempdir().unwrap();
    let points = points();
    let f = write_tune_plot(dir.path(), &[axis("a"), axis("b")], &points, "rms_error").unwrap();
    assert_eq!(f, Some(dir.path().join("heatmap.png")));
    let png = std::fs::read(dir.path().join("heatmap.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let svg = std::fs::read_to_string(dir.path().join("heatmap.svg")).unwrap();
    // Compact vector labels, the marked points, decade ticks.
    let texts = crate::svg::svg_texts(&svg);
    for text in ["2 (2.5 on q4)", "best", "paper's tuning", "1e-3", "1e-2"] {
        assert!(texts.iter().any(|t| t == text), "heatmap.svg lacks {text}");
    }
    assert!(texts.iter().any(|t| t.ends_with("(log)")), "no log axis");
    assert!(!svg.contains('…'), "no label is cut");
    let three: Vec<TunePoint> = points
        .iter()
        .map(|p| TunePoint {
            position: vec![p.position[0], p.position[1], 0],
            ..p.clone()
        })
        .collect();
    let mut c = axis("c");
    c.paper = Some(0);
    let f = write_tune_plot(dir.path(), &[axis("a"), axis("b"), c], &three, "rms_error").unwrap();
    assert_eq!(f, Some(dir.path().join("scatter.png")));
    let svg = std::fs::read_to_string(dir.path().join("scatter.svg")).unwrap();
    let texts = crate::svg::svg_texts(&svg);
    for text in [
        "best: 1e-3",
        "paper's tuning: 5e-3",
        "2 (2.5 on q4)",
        "1e-3",
    ] {
        assert!(texts.iter().any(|t| t == text), "scatter.svg lacks {text}");
    }
    assert!(texts.iter().any(|t| t.ends_with("(log)")), "no log axis");
    assert!(write_tune_plot(dir.path(), &[], &points, "rms_error")
        .unwrap()
        .is_none());
}

#[test]
fn the_best_point_ignores_points_ranked_last_and_the_paper_needs_every_axis() {
    let mut pts = points();
    pts[0].ok = false;
    let (best, paper) = marked(&[axis("a"), axis("b")], &pts);
    assert_eq!(best, Some(1));
    assert_eq!(paper, Some(4), "position [1, 1]");
    let mut b = axis("b");
    b.paper = None;
    assert_eq!(marked(&[axis("a"), b], &pts).1, None);
}

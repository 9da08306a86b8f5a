//! The unit tests of `puma_mpc::plot::feasibility`, moved out of
//! `src/plot/feasibility.rs` so that `cargo test` compiles the library once.

use puma_mpc::plot::feasibility::*;

#[test]
fn the_deadline_is_drawn_and_labelled_on_decade_axes() {
    let dir = tempfile::tempdir().unwrap();
    let line = |label: &str, h: f64, us: f64| FeasibilityLine {
        label: label.into(),
        h,
        points: [10, 50, 150, 500, 1500]
            .iter()
            .map(|&p| FeasibilityPoint {
                p,
                median_us: us * p as f64,
                max_us: 2.0 * us * p as f64,
            })
            .collect(),
    };
    let lines = [
        line("active-set", 0.01, 0.005),
        line("clarabel", 0.01, 100.0),
        line("active-set", 0.001, 0.005),
    ];
    write_feasibility_plots(dir.path(), &lines).unwrap();
    let svg = std::fs::read_to_string(dir.path().join("feasibility.svg")).unwrap();
    for text in [
        "deadline h = 10 ms",
        "deadline h = 1 ms",
        "prediction horizon p [samples] (log)",
        "controller step [µs] (log)",
        "100",
        "1000",
        "clarabel loop max",
        "deadline h",
    ] {
        assert!(
            crate::svg::svg_texts(&svg).iter().any(|t| t == text),
            "feasibility.svg lacks {text}"
        );
    }
}

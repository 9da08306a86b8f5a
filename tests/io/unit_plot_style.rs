//! The unit tests of `puma_mpc::plot::style`, moved out of
//! `src/plot/style.rs` so that `cargo test` compiles the library once.

use plotters::prelude::*;
use puma_mpc::plot::style::*;

#[test]
fn an_os_error_inside_a_plotters_error_is_said_in_words() {
    let dump = r#"Drawing backend error: ImageError(IoError(Custom { kind: Other, error: "No space left on device (os error 28)" }))"#;
    assert_eq!(in_words(dump), "No space left on device (os error 28)");
    assert_eq!(in_words("the font is missing"), "the font is missing");
}

fn close(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .all(|(x, y)| (x - y).abs() <= 1e-12 * y.abs())
}

#[test]
fn a_log_axis_from_9e_4_to_0_2_has_exactly_three_decades_as_major_ticks() {
    let t = log_ticks(9e-4, 0.2);
    assert!(close(&t.major, &[1e-3, 1e-2, 1e-1]), "{:?}", t.major);
    // Minor ticks: 9e-4, 2e-3…9e-3, 2e-2…9e-2, 0.2.
    assert_eq!(t.minor.len(), 1 + 8 + 8 + 1, "{:?}", t.minor);
    assert!(t
        .minor
        .iter()
        .all(|v| *v >= 9e-4 * (1.0 - 1e-9) && *v <= 0.2 * (1.0 + 1e-9)));
    for d in [1e-3, 1e-2, 1e-1] {
        assert!(!t.minor.iter().any(|v| (v - d).abs() < 1e-15), "{d} twice");
    }
}

#[test]
fn linear_ticks_are_round_and_never_minus_zero() {
    let t = linear_ticks(-0.21, 0.42, 6);
    assert!(
        close(&t.major, &[-0.2, -0.1, 0.0, 0.1, 0.2, 0.3, 0.4]),
        "{:?}",
        t.major
    );
    assert_eq!(format_linear(-0.0, 0.1), "0.0");
    assert_eq!(format_linear(-1e-17, 0.1), "0.0");
    assert_eq!(format_linear(20.0, 10.0), "20");
    assert_eq!(format_linear(0.25, 0.05), "0.25");
}

#[test]
fn decade_labels_are_plain_or_exponents_for_a_whole_axis() {
    assert_eq!(format_decade(1e-3, false), "1e-3");
    assert_eq!(format_decade(1e2, false), "1e2");
    assert_eq!(format_decade(0.01, true), "0.01");
    assert_eq!(format_decade(1000.0, true), "1000");
}

#[test]
fn vectors_are_shown_compactly_and_whole() {
    assert_eq!(compact_vector("6;6;6;6.5;6;6"), "6 (6.5 on q4)");
    assert_eq!(compact_vector("60;60;60;65;60;60"), "60 (65 on q4)");
    assert_eq!(compact_vector("50;50;50;50;50;50"), "50");
    assert_eq!(compact_vector("1;2;3;4;5;6"), "[1, 2, 3, 4, 5, 6]");
    assert_eq!(compact_vector("estimated"), "estimated");
    assert_eq!(compact_vector("0.3"), "0.3");
}

#[test]
fn auto_scale_is_log_over_a_decade_of_positive_values() {
    let a = Axis::new(&Scale::Auto, &[1.0, 2.0, 5.0, 10.0], "h [ms]", true);
    assert!(matches!(a.kind, Kind::Log { .. }));
    assert!(a.desc.ends_with("(log)"));
    // Ticks at 1 and 10 (plot coordinates 0 and 1).
    assert!(close(&a.major, &[0.0, 1.0]), "{:?}", a.major);
    let a = Axis::new(&Scale::Auto, &[0.0, 5.0], "payload [kg]", true);
    assert!(matches!(a.kind, Kind::Linear { .. }));
    let a = Axis::new(&Scale::Auto, &[9.0, 30.0], "t [µs]", true);
    assert!(matches!(a.kind, Kind::Linear { .. }));
    // A log axis over less than a decade still gets two decades.
    let a = Axis::new(&Scale::Log, &[9.0, 30.0], "t [µs]", true);
    assert!(a.major.len() >= 2, "{:?}", a.major);
}

#[test]
fn the_palette_has_twelve_distinct_colours() {
    for (i, a) in PALETTE.iter().enumerate() {
        for b in &PALETTE[i + 1..] {
            assert_ne!(a, b);
        }
    }
    assert_eq!(colour(12), colour(0));
}

#[test]
fn a_legend_goes_to_a_corner_without_data() {
    let mut occ = Occupancy::new((0..400, 0..300));
    // Data along the top edge: the legend must go to the bottom.
    occ.mark_segment((0, 10), (399, 10));
    let mut rgb = vec![0u8; 400 * 300 * 3];
    let root = BitMapBackend::with_buffer(&mut rgb, (400, 300)).into_drawing_area();
    puma_mpc::plot::register_bundled_font().unwrap();
    let mut l = Legend::default();
    l.push("series", SeriesStyle::line(colour(0), 2));
    let (x, y) = l.free_spot(&root, &occ).expect("a free corner");
    assert!(y > 150, "{x}, {y}");
    // Data everywhere: no corner is free.
    occ.mark_rect((0, 0, 400, 300));
    assert_eq!(l.free_spot(&root, &occ), None);
}

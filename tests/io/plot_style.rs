//! Issue 19's acceptance checks of the plotting style: the tick generator
//! of log axes (the mismatch study's figure, through the CLI, is
//! tests/cli/study_figure.rs).

use puma_mpc::plot::style::log_ticks;

fn main_ticks_are(lo: f64, hi: f64, want: &[f64]) {
    let t = log_ticks(lo, hi);
    assert_eq!(t.major.len(), want.len(), "[{lo}, {hi}]: {:?}", t.major);
    for (got, want) in t.major.iter().zip(want) {
        // Powers of ten computed as 10^k: equal to the literal within
        // one rounding of the last bit.
        assert!((got - want).abs() <= 1e-15 * want, "{got} vs {want}");
    }
}

#[test]
fn a_log_axis_over_9e_4_to_0_2_has_major_ticks_at_1e_3_1e_2_1e_1_only() {
    main_ticks_are(9e-4, 0.2, &[1e-3, 1e-2, 1e-1]);
    let t = log_ticks(9e-4, 0.2);
    // Minor ticks between them, none at a decade.
    assert!(t.minor.contains(&0.2) && t.minor.iter().any(|v| (v - 2e-3).abs() < 1e-18));
    for v in &t.minor {
        let e = v.log10();
        assert!((e - e.round()).abs() > 1e-6, "minor tick {v} on a decade");
    }
    // A range starting on a decade includes it; one inside a decade has
    // none.
    main_ticks_are(1e-3, 0.02, &[1e-3, 1e-2]);
    main_ticks_are(2.0, 9.0, &[]);
}

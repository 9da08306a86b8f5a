//! The unit tests of `puma_mpc::identify::signal`, moved out of
//! `src/identify/signal.rs` so that `cargo test` compiles the library once.

use puma_mpc::identify::signal::*;
use std::f64::consts::PI;

/// The −3 dB point is where it was asked for: a sine at the cut-off
/// comes out of one forward-backward run at |H|² = 1/2 (the run squares
/// the magnitude), one a decade below passes (1 − 1e-6), one a decade
/// above is gone (order 4: 1e-8). Tolerances: the steady-state middle of
/// a 20 s record, where the edges do not reach.
#[test]
fn magnitude_at_and_around_the_cut_off() {
    let rate = 1000.0;
    let f = Butterworth::low_pass(4, 10.0, rate).unwrap();
    let gain = |freq: f64| {
        let x: Vec<f64> = (0..20000)
            .map(|k| (2.0 * PI * freq * k as f64 / rate).sin())
            .collect();
        let y = f.filtfilt(&x);
        let mid = 5000..15000;
        let num: f64 = mid.clone().map(|k| y[k] * x[k]).sum();
        let den: f64 = mid.map(|k| x[k] * x[k]).sum();
        num / den
    };
    assert!((gain(10.0) - 0.5).abs() < 1e-3, "{}", gain(10.0));
    assert!((gain(1.0) - 1.0).abs() < 1e-6, "{}", gain(1.0));
    assert!(gain(100.0).abs() < 1e-6, "{}", gain(100.0));
}

/// A ramp passes unchanged: its odd extension is the same ramp, so only
/// the start-up of each pass (at rest on a constant, not on a ramp)
/// disturbs it, and that has decayed by the end of the extension.
/// Measured: 2.7e-8 anywhere, 1.7e-11 beyond the edges; bounds a decade
/// above.
#[test]
fn a_ramp_passes_unchanged() {
    let f = Butterworth::low_pass(4, 5.0, 200.0).unwrap();
    let x: Vec<f64> = (0..1000).map(|k| 0.3 + 0.01 * k as f64).collect();
    let y = f.filtfilt(&x);
    let edge = f.edge_samples();
    let err = |r: std::ops::Range<usize>| r.map(|k| (y[k] - x[k]).abs()).fold(0.0, f64::max);
    let (all, inner) = (err(0..1000), err(edge..1000 - edge));
    assert!(all < 3e-7, "{all}");
    assert!(inner < 2e-10, "{inner}");
}

#[test]
fn bad_cut_offs_are_refused() {
    assert!(Butterworth::low_pass(4, 600.0, 1000.0).is_err());
    assert!(Butterworth::low_pass(4, f64::NAN, 1000.0).is_err());
    assert!(Butterworth::low_pass(3, 10.0, 1000.0).is_err());
}

/// Central differences of a quadratic are exact (to rounding).
#[test]
fn central_differences_of_a_parabola() {
    let h = 0.01;
    let x: Vec<f64> = (0..50).map(|k| 2.0 * (k as f64 * h).powi(2)).collect();
    let (d, dd) = central_differences(&x, h);
    for k in 1..49 {
        assert!((d[k] - 4.0 * k as f64 * h).abs() < 1e-10);
        assert!((dd[k] - 4.0).abs() < 1e-8);
    }
}

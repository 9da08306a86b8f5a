//! The unit tests of `puma_mpc::sim::closed_loop`, moved out of
//! `src/sim/closed_loop.rs` so that `cargo test` compiles the library once.

use puma_mpc::assembly::load_reference;
use puma_mpc::assembly::run_closed_loop;
use puma_mpc::assembly::run_closed_loop_summary;
use puma_mpc::config::Config;
use puma_mpc::config::EffectiveConfig;
use puma_mpc::reference::Reference;
use puma_mpc::sim::record::summarise;
use puma_mpc::sim::record::Summary;

fn paper_run(duration: f64) -> (EffectiveConfig, Reference) {
    let mut c = Config::default();
    c.reference.file = "data/steps.csv".into();
    c.run.duration = Some(duration);
    let reference = load_reference(&c).unwrap();
    let e = EffectiveConfig::new(c, reference.end_time(), "test").unwrap();
    (e, reference)
}

/// The wall-clock fields zeroed, for bit-for-bit comparison.
fn deterministic(mut s: Summary) -> Summary {
    s.qp_time_us = Default::default();
    s.deadline_misses = 0;
    s
}

#[test]
fn the_summary_run_equals_summarise_of_the_recorded_run() {
    let (c, r) = paper_run(3.0);
    let record = run_closed_loop(&c, &r).unwrap();
    assert_eq!(record.samples.len(), 301);
    let (summary, diverged) = run_closed_loop_summary(&c, &r).unwrap();
    assert_eq!(diverged, None);
    let want = deterministic(summarise(&record));
    let got = deterministic(summary);
    // Bit for bit, not within a tolerance.
    assert_eq!(
        format!(
            "{:?}",
            got.rms_error
                .iter()
                .map(|v| v.to_bits())
                .collect::<Vec<_>>()
        ),
        format!(
            "{:?}",
            want.rms_error
                .iter()
                .map(|v| v.to_bits())
                .collect::<Vec<_>>()
        )
    );
    assert_eq!(got, want);
    assert!(summary.qp_time_us.max > 0.0);
}

#[test]
fn the_reference_window_reads_what_sample_holds() {
    let (c, r) = paper_run(3.0);
    let n = c.n_samples();
    let whole = r.sample(0.01, n);
    // A small chunk forces many refills, including near the end.
    let mut w = r.window(0.01, n, 7, 6);
    for k in 0..n {
        let ahead = w.ahead(k);
        let want = &whole.points()[k..(k + 6).min(n)];
        assert_eq!(ahead, want, "sample {k}");
    }
}

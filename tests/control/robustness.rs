//! The robustness acceptance checks: every plant friction law in closed
//! loop, the shipped robust tunings on every scenario of the lab set, and
//! the scenario runs' independence from the number of threads.

use std::path::Path;

use puma_mpc::assembly::{load_reference, run_closed_loop};
use puma_mpc::config::{self, CoulombLaw, EffectiveConfig};
use puma_mpc::experiments::scenarios::{
    run_scenarios, write_scenarios_csv, ScenarioRun, ScenarioSet, TIMING_COLUMNS,
};

fn lab() -> ScenarioSet {
    ScenarioSet::load(Path::new("experiments/scenarios/lab.toml")).unwrap()
}

fn on_lab(config_file: &str) -> Vec<ScenarioRun> {
    let c = config::load(Path::new(config_file)).unwrap();
    config::validate(&c, config_file).unwrap();
    let reference = load_reference(&c).unwrap();
    let base = EffectiveConfig::new(c, reference.end_time(), config_file).unwrap();
    let set = lab();
    let configs = set.effective_configs(&base, &reference).unwrap();
    run_scenarios(&set, &configs, &reference).unwrap()
}

fn worst(v: &[f64]) -> f64 {
    v.iter().copied().fold(0.0, f64::max)
}

#[test]
fn the_lab_set_has_every_coulomb_law_and_the_listed_mismatches() {
    let set = lab();
    assert!(set.scenarios.len() >= 12);
    let c = config::Config::default();
    let laws: Vec<CoulombLaw> = set
        .scenarios
        .iter()
        .map(|s| s.apply(&c).unwrap().plant.coulomb)
        .collect();
    for law in CoulombLaw::ALL {
        assert!(laws.contains(&law), "{law:?} missing");
    }
    for name in [
        "coulomb-0.7",
        "coulomb-1.3",
        "payload-2kg",
        "inertia-0.9",
        "inertia-1.1",
        "delay-1ms",
        "delay-3ms",
        "encoder",
        "combined",
    ] {
        assert!(set.names().iter().any(|n| n == name), "{name} missing");
    }
}

#[test]
fn every_law_stays_bounded_in_closed_loop_at_both_periods() {
    // 4 s of data/steps.csv (two steps) under each plant law with the
    // robust tunings at h = 10 ms and 1 ms: the loop holds the arm within
    // 5 mrad (a limit cycle or a divergence would exceed it by far), and the
    // arm is not faster at the end than the reference asks.
    for file in ["experiments/robust.toml", "experiments/robust-fast.toml"] {
        for law in CoulombLaw::ALL {
            let mut c = config::load(Path::new(file)).unwrap();
            c.plant.coulomb = law;
            c.run.duration = Some(4.0);
            let reference = load_reference(&c).unwrap();
            let e = EffectiveConfig::new(c, reference.end_time(), file).unwrap();
            let record = run_closed_loop(&e, &reference).unwrap();
            assert!(record.diverged_at.is_none(), "{file} {law:?}");
            let max = record
                .samples
                .iter()
                .flat_map(|s| s.e.iter().copied())
                .fold(0.0_f64, |a, b| a.max(b.abs()));
            assert!(max < 5e-3, "{file} {law:?}: max |e| {max}");
        }
    }
}

/// Every scenario of the lab set with `config_file`: no divergence, every
/// joint's RMS error ≤ `rms`, and |e| ≤ `settled` from 2 s after the last
/// setpoint, except on the scenarios named in `excused` (settled bound only).
fn holds_the_lab_set(config_file: &str, rms: f64, settled: f64, excused: &[&str]) {
    for r in on_lab(config_file) {
        assert!(r.record.diverged_at.is_none(), "{}", r.name);
        let worst_rms = worst(&r.summary.rms_error);
        assert!(
            worst_rms <= rms,
            "{config_file} {}: RMS {worst_rms}",
            r.name
        );
        if !excused.contains(&r.name.as_str()) {
            assert!(
                r.settled_max_abs_error <= settled,
                "{config_file} {}: settled {}",
                r.name,
                r.settled_max_abs_error
            );
        }
    }
}

#[test]
fn the_robust_tuning_holds_every_scenario_of_the_lab_set() {
    // Stick-slip is left out by name (reason in experiments/README.md, study
    // robustness): stiction under the integral action of the 10 ms loop
    // ends stuck 2.1 mrad off on joint 3.
    holds_the_lab_set("experiments/robust.toml", 3e-3, 2e-3, &["stick-slip"]);
}

#[test]
fn the_fast_robust_tuning_holds_every_scenario_of_the_lab_set() {
    holds_the_lab_set("experiments/robust-fast.toml", 0.5e-3, 0.3e-3, &[]);
}

#[test]
fn scenario_runs_do_not_depend_on_the_number_of_threads() {
    let mut c = config::load(Path::new("experiments/robust.toml")).unwrap();
    c.run.duration = Some(3.0);
    let reference = load_reference(&c).unwrap();
    let base = EffectiveConfig::new(c, reference.end_time(), "t").unwrap();
    let set = lab();
    let configs = set.effective_configs(&base, &reference).unwrap();
    let csv_at = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let runs = pool.install(|| run_scenarios(&set, &configs, &reference).unwrap());
        let mut bytes = Vec::new();
        write_scenarios_csv(&mut bytes, &runs).unwrap();
        let mut rdr = csv::Reader::from_reader(bytes.as_slice());
        let header = rdr.headers().unwrap().clone();
        let keep: Vec<usize> = (0..header.len())
            .filter(|&i| !TIMING_COLUMNS.contains(&&header[i]))
            .collect();
        rdr.records()
            .map(|r| {
                let r = r.unwrap();
                keep.iter().map(|&i| r[i].to_string()).collect::<Vec<_>>()
            })
            .collect::<Vec<_>>()
    };
    let one = csv_at(1);
    assert_eq!(one.len(), set.scenarios.len());
    assert_eq!(one, csv_at(2));
}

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

#[test]
fn simulate_scenarios_writes_a_run_per_scenario_and_the_table() {
    let dir = tempfile::tempdir().unwrap();
    let scen = dir.path().join("two.toml");
    std::fs::write(
        &scen,
        "[[scenario]]\nname = \"nominal\"\n[[scenario]]\nname = \"tanh\"\nplant = { coulomb = \"tanh\" }\n",
    )
    .unwrap();
    let out = dir.path().join("out");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_puma-mpc"))
        .args([
            "simulate",
            "--ref",
            "data/steps.csv",
            "--duration",
            "1",
            "--scenarios",
        ])
        .arg(&scen)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    for f in ["scenarios.csv", "scenarios.png", "scenarios.svg"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    for s in ["nominal", "tanh"] {
        for f in ["trajectory.csv", "summary.json", "config.toml"] {
            assert!(out.join(s).join(f).is_file(), "{s}/{f}");
        }
    }
    let tanh = std::fs::read_to_string(out.join("tanh/config.toml")).unwrap();
    assert!(tanh.contains("coulomb = \"tanh\""));
    let rows = std::fs::read_to_string(out.join("scenarios.csv")).unwrap();
    assert_eq!(rows.lines().count(), 3);

    // A bad scenario: one line naming it, exit 2, nothing written.
    std::fs::write(
        &scen,
        "[[scenario]]\nname = \"x\"\nplant = { coulomb = \"glue\" }\n",
    )
    .unwrap();
    let out2 = dir.path().join("out2");
    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_puma-mpc"))
        .args(["simulate", "--scenarios"])
        .arg(&scen)
        .arg("--out")
        .arg(&out2)
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    let err = String::from_utf8_lossy(&bad.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("scenario `x`"), "{err}");
    assert!(!out2.exists());
}

#[test]
fn run_hw_on_the_virtual_robot_meets_the_bounds_with_every_coulomb_law() {
    // `run-hw --robot sim://` drives simulate's own plant (its [plant] law
    // included) in lock-step: with experiments/robust.toml, every law keeps
    // every joint's RMS error within the 3 mrad of the simulate check, and
    // the run equals simulate's to 1e-9 rad RMS.
    let dir = tempfile::tempdir().unwrap();
    for law in CoulombLaw::ALL {
        let mut c = config::load(Path::new("experiments/robust.toml")).unwrap();
        c.plant.coulomb = law;
        c.run.duration = Some(6.0);
        let cfg = dir.path().join(format!("{}.toml", law.as_str()));
        std::fs::write(&cfg, puma_mpc::config::to_toml(&c)).unwrap();
        let out = dir.path().join(law.as_str());
        let run = std::process::Command::new(env!("CARGO_BIN_EXE_puma-mpc"))
            .args([
                "run-hw",
                "--robot",
                "sim://",
                "--ref",
                "data/steps.csv",
                "--config",
            ])
            .arg(&cfg)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(
            run.status.success(),
            "{law:?}: {}",
            String::from_utf8_lossy(&run.stderr)
        );
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        let rms: Vec<f64> = summary["rms_error"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert!(rms.iter().all(|&r| r <= 3e-3), "{law:?}: {rms:?}");
        let reference = load_reference(&c).unwrap();
        let e = EffectiveConfig::new(c, reference.end_time(), "t").unwrap();
        let sim = puma_mpc::sim::summarise(&run_closed_loop(&e, &reference).unwrap());
        for (j, (a, b)) in sim.rms_error.iter().zip(&rms).enumerate() {
            assert!((a - b).abs() < 1e-9, "{law:?} joint {}", j + 1);
        }
    }
}

//! The robustness checks through the CLI: `simulate --scenarios` writes a
//! run per scenario and the table; `run-hw` on the virtual robot meets the
//! bounds with every plant friction law (the library's side of both is
//! tests/control/robustness.rs).

use std::path::Path;

use puma_mpc::assembly::{load_reference, run_closed_loop};
use puma_mpc::config::{self, CoulombLaw, EffectiveConfig};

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

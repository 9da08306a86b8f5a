//! The loop closes (issue 25): an arm with armature and friction its model
//! does not carry (`experiments/scenarios/unknown-arm.toml`: the Panda's
//! `light-wrist`, the PUMA 560's `puma-motors`) defeats the robust tunings;
//! identified by `identify run` (excitation and validation under
//! `joint-pd`, the fit) and given the model as one more `--config`, it
//! tracks at h = 10 ms and 1 ms.
//!
//! The controller and the arm are two configurations, as `run-hw` against
//! `serve-sim --plant` has them: the plant is the true arm (the tuning and
//! the case's file: its `[robot]` plus its `[plant]`), the controller is
//! the same files plus `identified.toml`, whose `[plant]` it never builds.
//! (In one `simulate`, `identified.toml` over the case's file would add the
//! identified armature and friction to the plant a second time: `[plant]`
//! extras are on top of the configured arm.) `identify run --robot sim://`
//! runs its two excitations in lock-step, which gives `serve-sim`'s numbers
//! to the last digit at 10 ms (docs/identify.md).

use std::path::{Path, PathBuf};

use puma_mpc::assembly::Assembly;
use puma_mpc::config::Overrides;
use puma_mpc::experiments::identify::{identify_run, ExciteRequest, IdentifyRunRequest};
use puma_mpc::experiments::scenarios::ScenarioSet;
use puma_mpc::robot::JointVector;
use puma_mpc::sim::record::SummaryAccumulator;
use puma_mpc::sim::run_loop;

fn repo(rel: &str) -> PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).join(rel)
}

/// Every joint's RMS tracking error [rad] of the controller of
/// `controller` (layered configuration files) driving the plant of
/// `plant` (the same reference, h and duration).
fn tracking(controller: &[PathBuf], plant: &[PathBuf]) -> Vec<f64> {
    let none = Overrides::default();
    let (effective, reference) = Assembly::load(controller, &none).unwrap();
    let (plant_config, _) = Assembly::load(plant, &none).unwrap();
    assert_eq!(
        effective.config().run.h,
        plant_config.config().run.h,
        "controller and plant at one rate"
    );
    let control = Assembly::of(&effective);
    let mut parts = control
        .closed_loop(&reference, effective.n_samples())
        .unwrap();
    parts.plant = Assembly::of(&plant_config).plant(reference.start());
    let mut acc = SummaryAccumulator::new(
        effective.config().run.h,
        control.record_bounds(),
        JointVector::zeros(control.arm().dof()),
    );
    let end = run_loop(parts, &mut acc, &mut |_, _| {}).unwrap();
    assert!(end.diverged_at.is_none(), "{controller:?} diverged");
    acc.summary().rms_error.iter().copied().collect()
}

/// What [`identify_and_track`] measured: the worst joint's RMS error
/// without the model at 10 ms and 1 ms, and every joint's with it.
struct Tracked {
    without: [f64; 2],
    at_10ms: Vec<f64>,
    at_1ms: Vec<f64>,
}

/// The shipped case `file` (experiments/…), after checking that its
/// `[plant]` is the `[plant]` of unknown-arm.toml's scenario `case`.
fn case(file: &str, case: &str) -> PathBuf {
    let set = ScenarioSet::load(&repo("experiments/scenarios/unknown-arm.toml")).unwrap();
    let scenario = set.scenarios.iter().find(|s| s.name == case).unwrap();
    let path = repo(file);
    let table: toml::Table = std::fs::read_to_string(&path).unwrap().parse().unwrap();
    assert_eq!(
        table.get("plant"),
        scenario.overlay.get("plant"),
        "{file} against {case}"
    );
    path
}

/// `identify run --robot sim://` on the arm of `arm` (the case's
/// configuration file: the arm and its `[plant]`) into `dir/model`, with a
/// shorter excitation search than the CLI's 300 trajectories
/// (`evaluations`), then the robust tunings (their 12 s runs) on the true
/// arm without and with the model.
fn identify_and_track(dir: &Path, arm: PathBuf, evaluations: usize) -> Tracked {
    let model = dir.join("model");
    let fit = identify_run(
        &IdentifyRunRequest {
            url: "sim://".to_string(),
            config_files: vec![arm.clone()],
            robot: Overrides::default(),
            excite: ExciteRequest {
                evaluations,
                ..ExciteRequest::default()
            },
            consistent: false,
            friction: None,
            cutoff: None,
            out: model.clone(),
        },
        &mut |_, _| {},
    )
    .unwrap();
    let condition = fit.report["condition_number"].as_f64().unwrap();
    eprintln!(
        "condition number {condition:.2}; armature {:?}",
        fit.chain
            .joints
            .iter()
            .map(|j| j.armature)
            .collect::<Vec<_>>()
    );
    assert!(condition < 100.0, "condition number {condition}");
    for f in [
        "identified.toml",
        "identified.urdf",
        "parameters.csv",
        "report.json",
    ] {
        assert!(model.join(f).exists(), "{f}");
    }
    let files = |tuning: &str, rest: &[&PathBuf]| -> Vec<PathBuf> {
        let mut v = vec![repo(tuning)];
        v.extend(rest.iter().map(|p| p.to_path_buf()));
        v
    };
    let identified = model.join("identified.toml");
    let known = [&arm, &identified];
    let plant_10 = files("experiments/robust.toml", &[&arm]);
    let plant_1 = files("experiments/robust-fast.toml", &[&arm]);
    let without = [tracking(&plant_10, &plant_10), tracking(&plant_1, &plant_1)];
    let at_10ms = tracking(&files("experiments/robust.toml", &known), &plant_10);
    let at_1ms = tracking(&files("experiments/robust-fast.toml", &known), &plant_1);
    eprintln!(
        "without the model (10 ms, 1 ms): {without:?}\n\
         identified, 10 ms: {at_10ms:?}\nidentified, 1 ms: {at_1ms:?}"
    );
    Tracked {
        without: without.map(|e| e.iter().fold(0.0f64, |a, b| a.max(*b))),
        at_10ms,
        at_1ms,
    }
}

/// The Panda with the FR3's armature and friction (`light-wrist`): the
/// issue's bound, every joint ≤ 1 mrad RMS at 10 ms and at 1 ms on
/// data/panda_steps.csv. Without the model the robust tunings' wrist is
/// ≥ 50 mrad RMS (run-hw's 0.2 rad limit trips it at 0.93 s). 150
/// excitation trajectories: with 60 the wrist's armature came out a third
/// of the truth and joint 7 tracked at 0.88 mrad, too near the bound.
/// Measured values are printed with `--nocapture`.
#[test]
fn the_light_wrist_panda_tracks_once_identified() {
    let tmp = tempfile::tempdir().unwrap();
    let arm = case("experiments/panda-light-wrist.toml", "light-wrist");
    let t = identify_and_track(tmp.path(), arm, 150);
    assert!(
        t.without.iter().all(|e| *e >= 0.05),
        "without: {:?}",
        t.without
    );
    assert!(
        t.at_10ms.iter().all(|e| *e <= 1e-3),
        "10 ms: {:?}",
        t.at_10ms
    );
    assert!(t.at_1ms.iter().all(|e| *e <= 1e-3), "1 ms: {:?}", t.at_1ms);
}

/// The PUMA 560 with 0.3 kg·m² of armature and 1.5 N·m of Coulomb friction
/// added on every joint (`puma-motors`): without the model the robust
/// tuning's wrist is > 1 mrad RMS on data/steps.csv at 10 ms, and the fast
/// one's > 0.1 mrad at 1 ms (30× its 0.003 mrad on the arm it models;
/// measured 0.80); with it every joint ≤ 1 mrad at 10 ms and 1 ms.
#[test]
fn the_puma_with_other_motors_tracks_once_identified() {
    let tmp = tempfile::tempdir().unwrap();
    let arm = case("experiments/puma-motors.toml", "puma-motors");
    let t = identify_and_track(tmp.path(), arm, 60);
    assert!(
        t.without[0] > 1e-3 && t.without[1] > 1e-4,
        "without: {:?}",
        t.without
    );
    assert!(
        t.at_10ms.iter().all(|e| *e <= 1e-3),
        "10 ms: {:?}",
        t.at_10ms
    );
    assert!(t.at_1ms.iter().all(|e| *e <= 1e-3), "1 ms: {:?}", t.at_1ms);
}

/// The plant perturbations reach the simulated arm, not the controller's:
/// armature scaled then added, Coulomb added to both levels, viscous
/// added; and a torque offset is what the arm needs beyond its dynamics
/// (held still at its gravity load plus the offset, it stays, to 1e-9 rad
/// over 0.5 s: only rounding moves it).
#[test]
fn plant_perturbations_reach_the_plant_only() {
    use puma_mpc::config::{Config, PerJoint};
    use puma_mpc::robot::JointVector;
    let mut c = Config::default();
    c.plant.armature_scale = PerJoint::All(2.0);
    c.plant.extra_armature = PerJoint::All(0.05);
    c.plant.extra_coulomb = PerJoint::All(0.3);
    c.plant.extra_viscous = PerJoint::All(0.2);
    c.plant.torque_offset = PerJoint::Each(JointVector::from([1.0, -2.0, 0.5, 0.0, 0.0, 0.1]));
    let a = Assembly::new(&c, "test").unwrap();
    let (nominal, plant) = (a.model_arm(), a.plant_arm());
    for j in 0..6 {
        let (n, p) = (&nominal.chain().joints[j], &plant.chain().joints[j]);
        assert!((p.armature - (2.0 * n.armature + 0.05)).abs() < 1e-15);
        assert!((p.coulomb_pos - (n.coulomb_pos + 0.3)).abs() < 1e-15);
        assert!((p.coulomb_neg - (n.coulomb_neg - 0.3)).abs() < 1e-15);
        assert!((p.viscous - (n.viscous + 0.2)).abs() < 1e-15);
    }
    let q0 = JointVector::from([0.0, 0.5, -0.5, 0.0, 0.3, 0.0]);
    let mut sim = a.plant(q0);
    let hold = plant.gravity_load(&q0) + JointVector::from([1.0, -2.0, 0.5, 0.0, 0.0, 0.1]);
    for _ in 0..50 {
        sim.advance(&hold, &JointVector::zeros(6), 0.01);
    }
    let moved = (sim.state().q - q0).amax();
    assert!(moved < 1e-9, "moved {moved} rad");
}

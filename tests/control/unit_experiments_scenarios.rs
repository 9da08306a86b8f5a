//! The unit tests of `puma_mpc::experiments::scenarios`, moved out of
//! `src/experiments/scenarios.rs` so that `cargo test` compiles the library once.

use puma_mpc::config::Config;
use puma_mpc::config::CoulombLaw;
use puma_mpc::experiments::scenarios::*;
use puma_mpc::robot::JointVector;

const TWO: &str = r#"
[[scenario]]
name = "nominal"

[[scenario]]
name = "tanh-heavy"
description = "tanh friction, 30 % more Coulomb, 2 kg"
plant = { coulomb = "tanh", coulomb_scale = 1.3, payload_mass = 2.0 }
noise = { position_std = [1e-5, 1e-5, 1e-5, 1e-5, 1e-5, 1e-5] }
"#;

#[test]
fn a_scenario_replaces_only_its_fields() {
    let set = ScenarioSet::parse(TWO, "two.toml").unwrap();
    assert_eq!(set.names(), ["nominal", "tanh-heavy"]);
    let mut base = Config::default();
    base.mpc.p = 77;
    base.plant.input_delay = 0.002;
    let nominal = set.scenarios[0].apply(&base).unwrap();
    assert_eq!(nominal, base);
    let c = set.scenarios[1].apply(&base).unwrap();
    assert_eq!(c.plant.coulomb, CoulombLaw::Tanh);
    assert_eq!(c.plant.coulomb_scale.values(6), JointVector::from([1.3; 6]));
    assert_eq!(c.plant.payload_mass, 2.0);
    assert_eq!(c.plant.input_delay, 0.002, "unnamed plant fields stay");
    assert_eq!(c.noise.position_std, JointVector::from([1e-5; 6]));
    assert_eq!(c.mpc.p, 77, "the controller is the run's");
}

#[test]
fn bad_scenarios_are_one_line_errors_naming_the_scenario() {
    let cases = [
        (
            "[[scenario]]\nname = \"a\"\nplant = { colomb = \"tanh\" }\n",
            "scenario `a`",
            "colomb",
        ),
        (
            "[[scenario]]\nname = \"a\"\nmpc = { p = 3 }\n",
            "bad.toml:3",
            "mpc",
        ),
        (
            "[[scenario]]\nname = \"a\"\nplant = { coulomb = \"glue\" }\n",
            "scenario `a`",
            "glue",
        ),
        (
            "[[scenario]]\nname = \"a\"\nplant = { input_delay = -1.0 }\n",
            "scenario `a`",
            "plant.input_delay",
        ),
        (
            "[[scenario]]\nname = \"a\"\n[[scenario]]\nname = \"a\"\n",
            "scenario `a`",
            "twice",
        ),
        ("[[scenario]]\nname = \"../x\"\n", "scenario `#1`", "name"),
        ("scenario = []\n", "bad.toml", "no entries"),
    ];
    for (text, place, word) in cases {
        // Schema errors at parse, range errors on the arm it runs on.
        let e = ScenarioSet::parse(text, "bad.toml")
            .and_then(|set| set.check_against(&Config::default()))
            .unwrap_err()
            .to_string();
        assert!(!e.contains('\n'), "{e}");
        assert!(e.contains(place), "{e} should name {place}");
        assert!(e.contains(word), "{e} should mention {word}");
    }
}

#[test]
fn the_nominal_scenario_is_found_by_name() {
    let set = ScenarioSet::parse(TWO, "two.toml").unwrap();
    assert_eq!(set.nominal(), 0);
    let text = "[[scenario]]\nname = \"x\"\n[[scenario]]\nname = \"nominal\"\n";
    assert_eq!(ScenarioSet::parse(text, "t").unwrap().nominal(), 1);
}

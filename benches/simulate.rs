//! Wall time of a 10 s closed-loop simulation (the engine of `simulate`,
//! without files or plots) on `data/steps.csv`:
//! - the paper's tuning (experiments/paper.toml: h = 10 ms, p = 150, m = 6);
//! - h = 1 ms, p = 1500, m = 6 (experiments/fast.toml);
//! - the same on the LuGre plant (`[plant] coulomb = "lugre"`), whose
//!   bristle states split the plant's RK4 steps while the arm moves.
//!
//! Real time is 10 s; the goal for the second is ≥ 10× faster (≤ 1 s), for
//! the third ≥ 20× (≤ 0.5 s).
//!
//!     cargo bench --bench simulate -- --warm-up-time 1 --measurement-time 20

use std::path::Path;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use puma_mpc::assembly::{load_reference, run_closed_loop};
use puma_mpc::config::{self, EffectiveConfig};

fn setup(
    file: &str,
    law: Option<config::CoulombLaw>,
) -> (EffectiveConfig, puma_mpc::reference::Reference) {
    let root = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    let mut c = config::load(&root.join(file)).expect("config");
    if let Some(law) = law {
        c.plant.coulomb = law;
    }
    c.reference.file = root.join("data/steps.csv").display().to_string();
    c.run.duration = Some(10.0);
    let reference = load_reference(&c).expect("reference");
    let e = EffectiveConfig::new(c, reference.end_time(), file).expect("valid");
    (e, reference)
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("simulate_10s");
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(20));
    for (name, file, law) in [
        ("paper_h10ms_p150", "experiments/paper.toml", None),
        ("fast_h1ms_p1500", "experiments/fast.toml", None),
        (
            "fast_h1ms_p1500_lugre",
            "experiments/fast.toml",
            Some(config::CoulombLaw::Lugre),
        ),
    ] {
        let (cfg, reference) = setup(file, law);
        g.bench_function(name, |b| {
            b.iter(|| run_closed_loop(&cfg, &reference).expect("run"))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

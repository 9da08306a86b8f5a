//! Wall time of `puma-mpc animate` without the file: rendering and encoding
//! the GIF of a 10 s run at 25 fps and 800×600 (250 frames), from the
//! paper-tuning run on `data/steps.csv` (simulated once, before timing).
//! The goal is ≤ 5 s on the 2-core reference machine.
//!
//!     cargo bench --bench animate

use std::path::Path;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use puma_mpc::config::Overrides;
use puma_mpc::experiments::simulate::{simulate, SimulateRequest};
use puma_mpc::plot::animate::{read_run, write_gif, AnimateOptions, Animation};

fn bench(c: &mut Criterion) {
    let root = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path().join("run");
    let request = SimulateRequest {
        config_files: vec![root.join("experiments/paper.toml")],
        overrides: Overrides {
            reference_file: Some(root.join("data/steps.csv").display().to_string()),
            duration: Some(10.0),
            ..Overrides::default()
        },
        out: Some(dir.clone()),
        force: false,
    };
    simulate(&request, &mut |_, _| {}).expect("simulate");
    let (arm, run) = read_run(&dir).expect("run");
    let opts = AnimateOptions::default();
    let mut g = c.benchmark_group("animate_10s_25fps_800x600");
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(30));
    g.bench_function("render_and_encode", |b| {
        b.iter(|| {
            let anim = Animation::new(&arm, run.clone(), &opts).expect("animation");
            let mut out = Vec::with_capacity(4 << 20);
            let frames = write_gif(&anim, &mut out).expect("gif");
            assert_eq!(frames, 250);
            out.len()
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

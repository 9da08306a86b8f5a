//! The unit tests of `puma_mpc::experiments::in_memory`, moved out of
//! `src/experiments/in_memory.rs` so that `cargo test` compiles the library once.

use puma_mpc::assembly::ReferenceText;
use puma_mpc::config::Config;
use puma_mpc::config::Overrides;
use puma_mpc::experiments::in_memory::*;
use puma_mpc::io::run_files::write_trajectory_csv;

fn three_seconds() -> Config {
    let mut c = Config::default();
    c.reference.file = "data/steps.csv".into();
    c.run.duration = Some(3.0);
    c
}

#[test]
fn an_in_memory_run_equals_the_streamed_simulate_run() {
    let dir = tempfile::tempdir().unwrap();
    let cli = dir.path().join("cli");
    let request = puma_mpc::experiments::simulate::SimulateRequest {
        config_files: Vec::new(),
        overrides: Overrides {
            reference_file: Some("data/steps.csv".into()),
            duration: Some(3.0),
            ..Overrides::default()
        },
        out: Some(cli.clone()),
        force: false,
    };
    let streamed = puma_mpc::experiments::simulate::simulate(&request, &mut |_, _| {}).unwrap();
    let (config, reference) = resolve(
        Config::default(),
        "defaults".into(),
        &request.overrides,
        None,
    )
    .unwrap();
    assert_eq!(config, streamed.config);
    let run = run_in_memory(&config, &reference, &mut |_| Ok(())).unwrap();
    assert_eq!(run.record.samples.len(), streamed.samples);
    let mut wall = run.summary;
    wall.qp_time_us = streamed.summary.qp_time_us;
    wall.deadline_misses = streamed.summary.deadline_misses;
    assert_eq!(wall, streamed.summary);
    // trajectory.csv equal but for the QP times (column 32).
    let mut ours = Vec::new();
    write_trajectory_csv(&mut ours, &run.record).unwrap();
    let theirs = std::fs::read_to_string(cli.join("trajectory.csv")).unwrap();
    let strip = |text: &str| -> Vec<String> {
        text.lines()
            .map(|l| {
                let mut f: Vec<&str> = l.split(',').collect();
                f.remove(31);
                f.join(",")
            })
            .collect()
    };
    assert_eq!(strip(std::str::from_utf8(&ours).unwrap()), strip(&theirs));

    let saved = save_run(&run, &dir.path().join("saved"), false).unwrap();
    let mut names: Vec<_> = std::fs::read_dir(&saved)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    let mut want: Vec<_> = std::fs::read_dir(&cli)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    names.sort();
    want.sort();
    assert_eq!(names, want);
    assert_eq!(
        std::fs::read(saved.join("config.toml")).unwrap(),
        std::fs::read(cli.join("config.toml")).unwrap()
    );
    // An existing directory needs force.
    assert!(save_run(&run, &saved, false).is_err());
    save_run(&run, &saved, true).unwrap();
}

#[test]
fn a_reference_given_as_text_is_named_by_its_label() {
    let csv = "t,q1,q2,q3,q4,q5,q6\n0,0,0,0,0,0,0\n1,0.1,0,0,0,0,nan\n";
    let e = resolve(
        three_seconds(),
        "defaults".into(),
        &Overrides::default(),
        Some(ReferenceText {
            csv: csv.as_bytes(),
            label: "ref array",
        }),
    )
    .unwrap_err()
    .to_string();
    assert!(e.starts_with("ref array:3:"), "{e}");
    let ok = "t,q1,q2,q3,q4,q5,q6\n0,0,0,0,0,0,0\n1,0.1,0,0,0,0,0\n";
    let (c, r) = resolve(
        three_seconds(),
        "defaults".into(),
        &Overrides::default(),
        Some(ReferenceText {
            csv: ok.as_bytes(),
            label: "ref array",
        }),
    )
    .unwrap();
    assert_eq!(c.config().reference.file, "ref array");
    assert_eq!(r.end_time(), 1.0);
}

#[test]
fn a_hook_error_stops_the_run() {
    let (c, r) = resolve(
        three_seconds(),
        "defaults".into(),
        &Overrides::default(),
        None,
    )
    .unwrap();
    let mut seen = 0;
    let e = run_in_memory(&c, &r, &mut |_| {
        seen += 1;
        if seen == 5 {
            Err(std::io::Error::other("stop"))
        } else {
            Ok(())
        }
    })
    .unwrap_err();
    assert!(stopped_by_hook(&e, "stop"), "{e}");
    assert_eq!(seen, 5);
}

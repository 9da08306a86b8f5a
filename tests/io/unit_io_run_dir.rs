//! The unit tests of `puma_mpc::io::run_dir`, moved out of
//! `src/io/run_dir.rs` so that `cargo test` compiles the library once.

use puma_mpc::io::run_dir::*;

#[test]
fn commit_publishes_and_drop_cleans_up() {
    let root = tempfile::tempdir().unwrap();
    let target = root.path().join("a/b/run");
    {
        let dir = RunDir::create(&target, false).unwrap();
        std::fs::write(dir.path().join("x.txt"), "1").unwrap();
        assert!(!target.exists());
        // Dropped without commit.
    }
    assert!(!target.exists());
    assert!(
        !root.path().join("a").exists(),
        "created parents are removed"
    );
    let dir = RunDir::create(&target, false).unwrap();
    std::fs::write(dir.path().join("x.txt"), "1").unwrap();
    assert_eq!(dir.commit().unwrap(), target);
    assert_eq!(std::fs::read_to_string(target.join("x.txt")).unwrap(), "1");
    let leftovers: Vec<_> = std::fs::read_dir(target.parent().unwrap())
        .unwrap()
        .collect();
    assert_eq!(leftovers.len(), 1, "only the run itself remains");
}

#[test]
fn never_overwrites_without_force() {
    let root = tempfile::tempdir().unwrap();
    let target = root.path().join("run");
    std::fs::create_dir(&target).unwrap();
    std::fs::write(target.join("old.txt"), "old").unwrap();
    let e = RunDir::create(&target, false).unwrap_err();
    assert!(e.to_string().contains("already exists (use --force"), "{e}");
    assert_eq!(
        std::fs::read_to_string(target.join("old.txt")).unwrap(),
        "old"
    );

    let dir = RunDir::create(&target, true).unwrap();
    std::fs::write(dir.path().join("new.txt"), "new").unwrap();
    dir.commit().unwrap();
    assert!(!target.join("old.txt").exists());
    assert_eq!(
        std::fs::read_to_string(target.join("new.txt")).unwrap(),
        "new"
    );
    assert_eq!(std::fs::read_dir(root.path()).unwrap().count(), 1);
}

#[test]
fn a_target_appearing_meanwhile_is_not_overwritten() {
    let root = tempfile::tempdir().unwrap();
    let target = root.path().join("run");
    let dir = RunDir::create(&target, false).unwrap();
    std::fs::create_dir(&target).unwrap();
    assert!(matches!(dir.commit(), Err(RunDirError::Exists(_))));
    assert_eq!(std::fs::read_dir(root.path()).unwrap().count(), 1);
}

#[test]
fn force_replaces_only_a_directory_and_no_leftover_aside_blocks_it() {
    let root = tempfile::tempdir().unwrap();
    let file = root.path().join("file");
    std::fs::write(&file, "x").unwrap();
    let e = RunDir::create(&file, true).unwrap_err();
    assert!(matches!(e, RunDirError::NotADirectory(_)), "{e}");
    assert!(e.is_user_error());
    // The aside of an earlier, interrupted --force (the old fixed name).
    let target = root.path().join("run");
    std::fs::create_dir(&target).unwrap();
    let stale = root.path().join(".run.old");
    std::fs::create_dir(&stale).unwrap();
    std::fs::write(stale.join("keep.txt"), "stale").unwrap();
    for round in 0..2 {
        let dir = RunDir::create(&target, true).unwrap();
        std::fs::write(dir.path().join("new.txt"), round.to_string()).unwrap();
        dir.commit().unwrap();
        assert_eq!(
            std::fs::read_to_string(target.join("new.txt")).unwrap(),
            round.to_string()
        );
    }
    let mut names: Vec<String> = std::fs::read_dir(root.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, [".run.old", "file", "run"]);
}

#[test]
fn a_new_run_dir_claims_its_name_and_the_default_takes_the_next_suffix() {
    let root = tempfile::tempdir().unwrap();
    let target = root.path().join("a/run");
    let d = NewRunDir::create(&target).unwrap();
    assert!(target.is_dir());
    assert!(matches!(
        NewRunDir::create(&target),
        Err(RunDirError::Exists(_))
    ));
    std::fs::write(d.path().join("x"), "1").unwrap();
    d.sync().unwrap();
    d.discard();
    assert!(!root.path().join("a").exists(), "created parents removed");
    let runs = root.path().join("runs");
    let first = NewRunDir::create_default(&runs).unwrap();
    let second = NewRunDir::create_default(&runs).unwrap();
    assert_ne!(first.path(), second.path());
    assert!(first.path().is_dir() && second.path().is_dir());
    // (Two calls may straddle a second: then both are bare timestamps.)
    let name = second
        .path()
        .file_name()
        .unwrap()
        .to_string_lossy()
        .into_owned();
    assert!(name.len() == 15 || name.ends_with("-2"), "{name}");
}

/// `simulate`'s default directory is claimed when the run starts, not
/// when it ends: a `run-hw` (or another `simulate`) starting meanwhile
/// in the same second takes the next suffix, and neither loses its run.
#[test]
fn a_default_run_dir_claims_its_name_before_the_run_and_commits_over_it() {
    let root = tempfile::tempdir().unwrap();
    let runs = root.path().join("runs");
    let sim = RunDir::create_default(&runs).unwrap();
    assert!(sim.target().is_dir(), "the name is claimed at once");
    let hw = NewRunDir::create_default(&runs).unwrap();
    assert_ne!(hw.path(), sim.target());
    std::fs::write(hw.path().join("timing.csv"), "hw").unwrap();
    std::fs::write(sim.path().join("trajectory.csv"), "sim").unwrap();
    let target = sim.target().to_path_buf();
    assert_eq!(sim.commit().unwrap(), target);
    assert_eq!(
        std::fs::read_to_string(target.join("trajectory.csv")).unwrap(),
        "sim"
    );
    assert_eq!(
        std::fs::read_to_string(hw.path().join("timing.csv")).unwrap(),
        "hw"
    );
    // Dropped uncommitted: the claim and the temporary go, nothing else.
    let dropped = RunDir::create_default(&runs).unwrap();
    let claim = dropped.target().to_path_buf();
    drop(dropped);
    assert!(!claim.exists());
    let mut names: Vec<String> = std::fs::read_dir(&runs)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names.len(), 2, "{names:?}");
    assert!(names.iter().all(|n| !n.starts_with('.')), "{names:?}");
}

#[test]
fn timestamps_match_known_dates() {
    assert_eq!(utc_timestamp(0), "19700101-000000");
    // 2000-02-29 12:34:56 UTC.
    assert_eq!(utc_timestamp(951_827_696), "20000229-123456");
    // 2024-12-31 23:59:59 UTC.
    assert_eq!(utc_timestamp(1_735_689_599), "20241231-235959");
}

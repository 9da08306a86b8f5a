//! The unit tests of `puma_mpc::experiments::tune`, moved out of
//! `src/experiments/tune.rs` so that `cargo test` compiles the library once.

use puma_mpc::experiments::grid::Grid;
use puma_mpc::experiments::tune::*;
use puma_mpc::robot::JointVector;
use puma_mpc::sim::Summary;
use std::fs;
use std::fs::OpenOptions;
use std::io::Write;
use std::path::Path;
use toml::Table;
use toml::Value;

/// A stand-in engine: metrics are a deterministic function of the point,
/// and `x < 0` is an invalid configuration.
struct Quadratic;

impl PointEvaluator for Quadratic {
    type Config = (f64, f64);

    fn prepare(&self, tree: &Table) -> Result<((f64, f64), String), PointError> {
        let get = |k: &str| tree.get(k).and_then(Value::as_float).unwrap_or(0.0);
        let (x, y) = (get("x"), get("y"));
        if x < 0.0 {
            return Err(PointError::Invalid(format!("x = {x} < 0")));
        }
        if tree.contains_key("typo") {
            return Err(PointError::Fatal("g.toml: unknown field `typo`".into()));
        }
        Ok(((x, y), toml::to_string(tree).unwrap()))
    }

    fn evaluate(&self, &(x, y): &(f64, f64)) -> Result<PointMetrics, String> {
        let e = (x - 2.0).powi(2) + (y - 1.0).powi(2) + 0.1;
        Ok(PointMetrics {
            summary: Summary {
                rms_error: JointVector::from([e / 6.0; 6]),
                max_abs_error: JointVector::from([e; 6]),
                iae: JointVector::from([x; 6]),
                max_abs_u: JointVector::from([y; 6]),
                max_abs_tau: JointVector::from([x + y; 6]),
                ..Summary::default()
            },
            diverged: false,
            scenarios: Vec::new(),
            deadline: DeadlineEstimate {
                worst_step_us: 1.0,
                feasible: x < 3.0,
            },
        })
    }
}

const GRID: &str = r#"
    [objective]
    metric = "rms_error"
    [[axis]]
    field = "x"
    values = [-1.0, 0.0, 1.0, 2.0, 3.0]
    [[axis]]
    field = "y"
    linspace = [0.0, 2.0, 3]
"#;

fn grid() -> Grid {
    Grid::from_str(GRID, Path::new("g.toml"), Path::new(".")).unwrap()
}

fn opts(out: &Path, jobs: usize, shard: Shard) -> TuneOptions {
    TuneOptions {
        out: out.to_path_buf(),
        jobs,
        shard,
        resume: false,
        max_points: None,
        progress: false,
    }
}

/// Counts the prepared points alive at once (a prepared point is a
/// guard that counts itself until it is dropped).
#[derive(Default)]
struct Counting {
    live: std::sync::Arc<std::sync::atomic::AtomicUsize>,
    peak: std::sync::Arc<std::sync::atomic::AtomicUsize>,
}

struct Live(std::sync::Arc<std::sync::atomic::AtomicUsize>);

impl Drop for Live {
    fn drop(&mut self) {
        self.0.fetch_sub(1, std::sync::atomic::Ordering::SeqCst);
    }
}

impl PointEvaluator for Counting {
    type Config = (Live, (f64, f64));

    fn prepare(&self, tree: &Table) -> Result<(Self::Config, String), PointError> {
        use std::sync::atomic::Ordering::SeqCst;
        let (xy, text) = Quadratic.prepare(tree)?;
        let now = self.live.fetch_add(1, SeqCst) + 1;
        self.peak.fetch_max(now, SeqCst);
        Ok(((Live(self.live.clone()), xy), text))
    }

    fn evaluate(&self, (_, xy): &Self::Config) -> Result<PointMetrics, String> {
        Quadratic.evaluate(xy)
    }
}

#[test]
fn a_failed_row_has_the_fields_of_a_finished_one_on_any_arm() {
    let g = grid();
    let values = [Value::Float(1.0), Value::Float(2.0)];
    for n in [1, 6, 7, 12] {
        let mut ok = Quadratic.evaluate(&(1.0, 2.0)).unwrap();
        let s = &mut ok.summary;
        for v in [
            &mut s.rms_error,
            &mut s.max_abs_error,
            &mut s.iae,
            &mut s.max_abs_u,
            &mut s.max_abs_tau,
        ] {
            *v = JointVector::repeat(n, v[0]);
        }
        let finished = result_row(3, "k", &values, &Ok(ok), &g.objective, n, 0);
        let failed = result_row(3, "k", &values, &Err("nan".into()), &g.objective, n, 0);
        assert_eq!(failed.len(), finished.len(), "{n} joints");
        let status = failed.len() - 2;
        assert_eq!(failed[status], "failed", "{n} joints: {failed:?}");
    }
    // Six joints: the header's own count.
    let ok = Quadratic.evaluate(&(1.0, 2.0)).unwrap();
    let row = result_row(0, "k", &values, &Ok(ok), &g.objective, 6, 0);
    assert_eq!(row.len(), results_header(&g).unwrap().len());
}

#[test]
fn only_a_torn_last_line_is_cut_and_a_bad_line_before_it_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("results.csv");
    // A row of the wrong width in the middle (a failed point written
    // with another arm's columns): an error naming line 3, file intact.
    let text = "a,b,c\n1,2,3\n4,5\n6,7,8\n";
    std::fs::write(&path, text).unwrap();
    let e = read_rows(&path, 3).unwrap_err().to_string();
    assert!(
        e.contains("results.csv:3: 2 fields") && e.contains("has 3"),
        "{e}"
    );
    assert_eq!(std::fs::read_to_string(&path).unwrap(), text);
    // A header of another width, rows after it: an error, nothing cut.
    std::fs::write(&path, "a,b\n1,2,3\n").unwrap();
    assert!(read_rows(&path, 3).is_err());
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "a,b\n1,2,3\n");
    // A torn last line (no newline: cut mid-row) is cut off.
    for torn in ["9,9", "9,9,9"] {
        std::fs::write(&path, format!("a,b,c\n1,2,3\n{torn}")).unwrap();
        assert_eq!(read_rows(&path, 3).unwrap(), vec![vec!["1", "2", "3"]]);
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "a,b,c\n1,2,3\n");
    }
    // A whole last line of the wrong width was written so: an error,
    // kept.
    std::fs::write(&path, "a,b,c\n1,2,3\n9,9\n").unwrap();
    assert!(read_rows(&path, 3).unwrap_err().to_string().contains(":3:"));
    assert_eq!(
        std::fs::read_to_string(&path).unwrap(),
        "a,b,c\n1,2,3\n9,9\n"
    );
    // Another grid's header alone is refused too, not rewritten.
    std::fs::write(&path, "a,b\n").unwrap();
    assert!(read_rows(&path, 3).is_err());
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "a,b\n");
}

#[test]
fn points_are_prepared_lazily_not_all_at_once() {
    // 40 × 50 = 2000 points (1200 valid), two workers: only the points
    // in flight exist at once.
    let grid = Grid::from_str(
        "[objective]\nmetric = \"rms_error\"\n\
         [[axis]]\nfield = \"x\"\nlinspace = [-3.0, 5.0, 40]\n\
         [[axis]]\nfield = \"y\"\nlinspace = [0.0, 2.0, 50]\n",
        Path::new("g.toml"),
        Path::new("."),
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let eval = Counting::default();
    let r = run_tune(&grid, &eval, &opts(dir.path(), 2, Shard::ALL)).unwrap();
    assert!(r.complete);
    assert_eq!(r.ran + r.invalid, 2000);
    let peak = eval.peak.load(std::sync::atomic::Ordering::SeqCst);
    assert!(peak <= 4, "{peak} prepared points alive at once");
    assert_eq!(eval.live.load(std::sync::atomic::Ordering::SeqCst), 0);
}

#[test]
fn jobs_do_not_change_the_results_file() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let ra = run_tune(&grid(), &Quadratic, &opts(&a, 1, Shard::ALL)).unwrap();
    run_tune(&grid(), &Quadratic, &opts(&b, 2, Shard::ALL)).unwrap();
    assert_eq!(ra.invalid, 3);
    assert_eq!(ra.ran, 12);
    assert!(ra.complete);
    let fa = fs::read(a.join("results.csv")).unwrap();
    assert_eq!(fa, fs::read(b.join("results.csv")).unwrap());
    assert_eq!(String::from_utf8(fa).unwrap().lines().count(), 13);
}

#[test]
fn shards_merged_equal_the_single_run_and_rank_the_minimum_first() {
    let dir = tempfile::tempdir().unwrap();
    let single = dir.path().join("single");
    run_tune(&grid(), &Quadratic, &opts(&single, 1, Shard::ALL)).unwrap();
    let s0 = dir.path().join("s0");
    let s1 = dir.path().join("s1");
    run_tune(
        &grid(),
        &Quadratic,
        &opts(&s0, 1, Shard { index: 0, count: 2 }),
    )
    .unwrap();
    let merged = dir.path().join("merged");
    let err = merge(std::slice::from_ref(&s0), &merged, 3, &Quadratic, false).unwrap_err();
    assert!(err.to_string().contains("points missing"), "{err}");
    run_tune(
        &grid(),
        &Quadratic,
        &opts(&s1, 1, Shard { index: 1, count: 2 }),
    )
    .unwrap();
    let report = merge(&[s0.clone(), s1], &merged, 3, &Quadratic, false).unwrap();
    assert_eq!(
        fs::read(merged.join("results.csv")).unwrap(),
        fs::read(single.join("results.csv")).unwrap()
    );
    assert_eq!(report.invalid, 3);
    assert_eq!(report.figure, Some(merged.join("heatmap.png")));
    // The minimum of (x−2)² + (y−1)² on the grid is x = 2, y = 1: index 3·3 + 1.
    assert_eq!(report.ranked[0].row[0], "10");
    let best = fs::read_to_string(merged.join("best.toml")).unwrap();
    let best: Table = toml::from_str(&best).unwrap();
    assert_eq!(best["x"].as_float(), Some(2.0));
    assert_eq!(
        fs::read_to_string(merged.join("best.csv"))
            .unwrap()
            .lines()
            .count(),
        4
    );
    let dup = merge(&[s0.clone(), s0], &merged, 3, &Quadratic, false).unwrap_err();
    assert!(dup.to_string().contains("in both"), "{dup}");
}

#[test]
fn a_stopped_run_resumes_with_every_point_once_and_a_torn_row_cut() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r");
    let mut o = opts(&out, 2, Shard::ALL);
    o.max_points = Some(5);
    let first = run_tune(&grid(), &Quadratic, &o).unwrap();
    assert_eq!((first.ran, first.complete), (5, false));
    // Simulate a kill in the middle of writing a row.
    let mut f = OpenOptions::new()
        .append(true)
        .open(out.join("results.csv"))
        .unwrap();
    f.write_all(b"7,abc,1.0,").unwrap();
    drop(f);
    let again = run_tune(&grid(), &Quadratic, &o).unwrap_err();
    assert!(again.to_string().contains("--resume"), "{again}");
    o.resume = true;
    o.max_points = None;
    let second = run_tune(&grid(), &Quadratic, &o).unwrap();
    assert_eq!((second.resumed, second.ran, second.complete), (5, 7, true));
    let text = fs::read_to_string(out.join("results.csv")).unwrap();
    let indices: Vec<&str> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    let mut expect: Vec<String> = (0..15)
        .filter(|i| i / 3 != 0)
        .map(|i| i.to_string())
        .collect();
    expect.sort_by_key(|s| s.parse::<usize>().unwrap());
    assert_eq!(indices, expect);
}

#[test]
fn a_fatal_point_error_stops_the_grid_with_its_message() {
    let dir = tempfile::tempdir().unwrap();
    let g = Grid::from_str(
        "[[axis]]\nfield = \"typo\"\nvalues = [1]\n",
        Path::new("g.toml"),
        Path::new("."),
    )
    .unwrap();
    let err = run_tune(&g, &Quadratic, &opts(&dir.path().join("t"), 1, Shard::ALL)).unwrap_err();
    assert!(err.to_string().contains("unknown field `typo`"), "{err}");
}

#[test]
fn the_deadline_estimate_is_the_fastest_step_per_iteration_times_the_most_iterations() {
    // Steps of 10 µs / 1 iteration, 30 µs / 9, 100 µs / 2 (a preempted
    // sample): per iteration (+1) 5, 3 and 33 µs; the fastest, 3 µs,
    // times the most iterations + 1, 10: 30 µs, whatever the slow sample.
    let sample = |step_us: f64, qp_iters: u32| puma_mpc::sim::SampleRecord {
        step_us,
        qp_iters,
        ..Default::default()
    };
    for (h, feasible) in [(0.01, true), (1e-5, false)] {
        let mut t = DeadlineTracker::new(h);
        for (us, it) in [(10.0, 1), (30.0, 9), (100.0, 2)] {
            t.observe(&sample(us, it));
        }
        let e = t.estimate();
        assert!((e.worst_step_us - 30.0).abs() < 1e-12, "{e:?}");
        assert_eq!(e.feasible, feasible);
    }
    assert!(DeadlineTracker::new(0.01).estimate().feasible, "no samples");
}

#[test]
fn shard_parsing_rejects_nonsense() {
    assert_eq!(Shard::parse("1/3"), Ok(Shard { index: 1, count: 3 }));
    for bad in ["3/3", "1", "a/2", "0/0"] {
        assert!(Shard::parse(bad).is_err(), "{bad}");
    }
}

//! The unit tests of `puma_mpc::experiments::bench_qp::plan`, moved out of
//! `src/experiments/bench_qp/plan.rs` so that `cargo test` compiles the library once.

use puma_mpc::experiments::bench_qp::plan::*;
use puma_mpc::qp::SolverKind;

fn flags(f: impl FnOnce(&mut BenchFlags)) -> Result<BenchPlan, FlagError> {
    let mut fl = BenchFlags::default();
    f(&mut fl);
    BenchPlan::from_flags(&fl)
}

#[test]
fn defaults_are_the_papers_question() {
    let plan = flags(|_| {}).unwrap();
    let cases = plan.cases();
    assert_eq!(cases.len(), 10);
    assert_eq!(
        cases[2],
        BenchCase {
            h: 0.01,
            p: 150,
            m: 6
        }
    );
    assert_eq!(
        cases[9],
        BenchCase {
            h: 0.001,
            p: 1500,
            m: 6
        }
    );
    assert_eq!(plan.solvers, SolverKind::bench_defaults());
    assert_eq!(cases[9].dir_name(), "h0.001_p1500_m6");
}

#[test]
fn a_budget_under_the_shortest_period_is_taken_and_dense_is_off_by_default() {
    let plan = flags(|f| f.budget_us = Some("999.5".into())).unwrap();
    assert_eq!((plan.budget_us, plan.dense), (999.5, false));
    let plan = flags(|f| {
        f.h = Some("0.01".into());
        f.budget_us = Some("9999".into());
        f.dense = true;
    })
    .unwrap();
    assert_eq!((plan.budget_us, plan.dense), (9999.0, true));
    assert_eq!(flags(|_| {}).unwrap().budget_us, DEFAULT_BUDGET_US);
    let zero = flags(|f| f.budget_us = Some("-0".into()))
        .unwrap()
        .budget_us;
    assert!(zero == 0.0 && zero.is_sign_positive(), "{zero:?}");
}

#[test]
fn lookahead_sets_one_horizon_per_period() {
    let plan = flags(|f| f.lookahead = Some("1.5".into())).unwrap();
    let ps: Vec<usize> = plan.cases().iter().map(|c| c.p).collect();
    assert_eq!(ps, vec![150, 1500]);
}

#[test]
fn every_bad_value_names_its_flag_in_one_line() {
    let cases: Vec<(BenchFlags, &str)> = vec![
        (
            BenchFlags {
                budget_us: Some("-1".into()),
                ..Default::default()
            },
            "--budget-us: `-1` must be a number of microseconds, at least 0",
        ),
        (
            BenchFlags {
                budget_us: Some("NaN".into()),
                ..Default::default()
            },
            "--budget-us: `NaN` must be a number of microseconds",
        ),
        (
            BenchFlags {
                budget_us: Some("inf".into()),
                ..Default::default()
            },
            "--budget-us: `inf` must be a number of microseconds",
        ),
        (
            BenchFlags {
                budget_us: Some("1000".into()),
                ..Default::default()
            },
            "--budget-us: `1000` µs leaves nothing of h = 1000 µs for the QP",
        ),
        (
            BenchFlags {
                h: Some("0.01".into()),
                budget_us: Some("10000".into()),
                ..Default::default()
            },
            "--budget-us: `10000` µs leaves nothing of h = 10000 µs",
        ),
        // The default budget is bounded by h as a given one is.
        (
            BenchFlags {
                h: Some("0.0001".into()),
                ..Default::default()
            },
            "--budget-us: the default 200 µs leaves nothing of h = 100",
        ),
        (
            BenchFlags {
                h: Some("0.01,0".into()),
                ..Default::default()
            },
            "--h: `0` must be a positive",
        ),
        (
            BenchFlags {
                h: Some("abc".into()),
                ..Default::default()
            },
            "--h: `abc`",
        ),
        (
            BenchFlags {
                h: Some("-1".into()),
                ..Default::default()
            },
            "--h: `-1`",
        ),
        (
            BenchFlags {
                h: Some("nan".into()),
                ..Default::default()
            },
            "--h: `nan`",
        ),
        (
            BenchFlags {
                h: Some("0.01,,0.1".into()),
                ..Default::default()
            },
            "--h: empty item",
        ),
        (
            BenchFlags {
                h: Some("0.01,1e-2".into()),
                ..Default::default()
            },
            "--h: 0.01 is given twice",
        ),
        (
            BenchFlags {
                p: Some("10,0".into()),
                ..Default::default()
            },
            "--p: `0` must be a whole number",
        ),
        (
            BenchFlags {
                p: Some("1.5".into()),
                ..Default::default()
            },
            "--p: `1.5`",
        ),
        (
            BenchFlags {
                p: Some("4".into()),
                ..Default::default()
            },
            "--p: p = 4 is shorter than m = 6",
        ),
        (
            BenchFlags {
                m: Some("0".into()),
                ..Default::default()
            },
            "--m: `0`",
        ),
        (
            BenchFlags {
                m: Some("2,200".into()),
                ..Default::default()
            },
            "--p: p = 10 is shorter than m = 200",
        ),
        (
            BenchFlags {
                solver: Some("active-set,qpoases".into()),
                ..Default::default()
            },
            "--solver: unknown QP solver `qpoases` (valid: active-set, clarabel, osqp)",
        ),
        (
            BenchFlags {
                steps: Some("0".into()),
                ..Default::default()
            },
            "--steps: `0`",
        ),
        (
            BenchFlags {
                steps: Some("1000000000000".into()),
                ..Default::default()
            },
            "--steps: `1000000000000` is more than 10000 samples",
        ),
        (
            BenchFlags {
                lookahead: Some("0.02".into()),
                ..Default::default()
            },
            "--lookahead: 0.02 s at h = 0.01 s gives p = 2",
        ),
        (
            BenchFlags {
                lookahead: Some("1.5".into()),
                p: Some("10".into()),
                ..Default::default()
            },
            "--lookahead: sets p from h",
        ),
    ];
    for (f, needle) in cases {
        let e = BenchPlan::from_flags(&f).unwrap_err().to_string();
        assert!(e.starts_with(needle), "{e:?} should start with {needle:?}");
        assert!(!e.contains('\n'));
    }
    if !SolverKind::Osqp.is_built() {
        let e = flags(|f| f.solver = Some("osqp".into())).unwrap_err();
        assert!(e.to_string().contains("not built in"), "{e}");
    }
}

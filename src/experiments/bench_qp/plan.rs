//! What `bench-qp` is asked to measure: the (h, p, m) cases and the solvers,
//! parsed from the comma-separated flag values with one-line errors that
//! name the flag.

use crate::qp::{SolverKind, UnknownSolver};

/// A bad flag value (`--h: `0` must be a positive number of seconds`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("--{flag}: {reason}")]
pub struct FlagError {
    /// The flag, without the dashes.
    pub flag: &'static str,
    /// What is wrong with its value.
    pub reason: String,
}

fn flag_error(flag: &'static str, reason: impl Into<String>) -> FlagError {
    FlagError {
        flag,
        reason: reason.into(),
    }
}

/// The flag values as typed (`None`: the flag was not given).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BenchFlags {
    /// `--h`: sample periods [s].
    pub h: Option<String>,
    /// `--p`: prediction horizons [samples].
    pub p: Option<String>,
    /// `--m`: control horizons [moves].
    pub m: Option<String>,
    /// `--lookahead`: p = lookahead / h for each h [s].
    pub lookahead: Option<String>,
    /// `--solver`: solver names.
    pub solver: Option<String>,
    /// `--steps`: the cap on the replayed samples per case.
    pub steps: Option<String>,
    /// `--budget-us`: the time left for the rest of the loop [µs].
    pub budget_us: Option<String>,
    /// `--dense`: also replay the active-set solver on the dense QP.
    pub dense: bool,
}

/// How the prediction horizons are given.
#[derive(Clone, Debug, PartialEq)]
pub enum Horizons {
    /// The same list of p for every h.
    Steps(Vec<usize>),
    /// One p per h: the look-ahead time [s] over h, rounded.
    Lookahead(f64),
}

/// One (h, p, m) of the benchmark.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BenchCase {
    /// Sample period [s].
    pub h: f64,
    /// Prediction horizon [samples].
    pub p: usize,
    /// Control horizon [moves].
    pub m: usize,
}

impl BenchCase {
    /// The case's directory name under `--export`: `h{h}_p{p}_m{m}`.
    pub fn dir_name(&self) -> String {
        format!("h{}_p{}_m{}", self.h, self.p, self.m)
    }
}

/// Default sample periods: the paper's 10 ms and the 1 ms it could not meet.
pub const DEFAULT_PERIODS: [f64; 2] = [0.01, 0.001];
/// Default prediction horizons.
pub const DEFAULT_HORIZONS: [usize; 5] = [10, 50, 150, 500, 1500];
/// Default control horizon (the paper's).
pub const DEFAULT_MOVES: usize = 6;
/// Default cap on the replayed samples of a case: with it the default run
/// (2 periods × 5 horizons, every solver of a default build) takes a few
/// minutes on 2 cores, the reference solver at p = 1500 being most of it.
pub const DEFAULT_STEPS: usize = 200;
/// Default time left for the rest of the loop (state estimate, computed
/// torque, I/O) when judging "meets h" [µs]: `run-hw`'s whole per-period
/// compute time (State received → Command sent, the QP included) had a p99
/// of 101–208 µs in the 2026-12-17 runs of `docs/timing.md` on this shared
/// 2-vCPU machine, its median 30–78 µs; 200 µs covers that p99 with the QP
/// in it, so it is generous for the rest alone, and still only 2 % of
/// 10 ms (20 % of 1 ms).
pub const DEFAULT_BUDGET_US: f64 = 200.0;

/// The validated cases, solvers and step cap.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchPlan {
    /// Sample periods [s], as given.
    pub periods: Vec<f64>,
    /// Prediction horizons.
    pub horizons: Horizons,
    /// Control horizons.
    pub moves: Vec<usize>,
    /// Solvers, in the order they are reported.
    pub solvers: Vec<SolverKind>,
    /// Cap on the replayed samples per case.
    pub steps: usize,
    /// Time left for the rest of the loop [µs]: a solver meets h when its
    /// loop-like worst case is under h minus this.
    pub budget_us: f64,
    /// `--dense`: one more row per case, the active-set solver on the
    /// dense QP of `--export` (Ω unstructured, the whole ω given), timed on
    /// the solve alone as an external solver on the export would be.
    pub dense: bool,
}

/// Most samples `--steps` may ask for: a case's replay holds each
/// sample's QP data (the estimate, the solutions of every solver, the
/// per-pass times; with torque rows, the rows themselves: 27 kB a sample
/// at m = 6), so memory grows with it.
pub const MAX_STEPS: usize = 10_000;

impl Default for BenchPlan {
    /// The paper's question: h ∈ {10 ms, 1 ms} × p ∈ {10, 50, 150, 500,
    /// 1500} × m = 6 × the default solvers ([`SolverKind::bench_defaults`]).
    fn default() -> Self {
        BenchPlan {
            periods: DEFAULT_PERIODS.to_vec(),
            horizons: Horizons::Steps(DEFAULT_HORIZONS.to_vec()),
            moves: vec![DEFAULT_MOVES],
            solvers: SolverKind::bench_defaults(),
            steps: DEFAULT_STEPS,
            budget_us: DEFAULT_BUDGET_US,
            dense: false,
        }
    }
}

/// The items of a comma-separated list, trimmed; empty items and repeated
/// items are errors.
fn items<'a>(flag: &'static str, text: &'a str) -> Result<Vec<&'a str>, FlagError> {
    let mut out: Vec<&str> = Vec::new();
    for item in text.split(',').map(str::trim) {
        if item.is_empty() {
            return Err(flag_error(flag, format!("empty item in `{text}`")));
        }
        if out.contains(&item) {
            return Err(flag_error(flag, format!("`{item}` is given twice")));
        }
        out.push(item);
    }
    Ok(out)
}

fn positive_seconds(flag: &'static str, item: &str) -> Result<f64, FlagError> {
    match item.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(flag_error(
            flag,
            format!("`{item}` must be a positive number of seconds"),
        )),
    }
}

fn whole(flag: &'static str, item: &str, what: &str) -> Result<usize, FlagError> {
    match item.parse::<usize>() {
        Ok(v) if v >= 1 => Ok(v),
        _ => Err(flag_error(
            flag,
            format!("`{item}` must be a whole number of {what}, at least 1"),
        )),
    }
}

/// `--h`: sample periods, each positive and finite [s].
pub fn parse_periods(text: &str) -> Result<Vec<f64>, FlagError> {
    let periods = items("h", text)?
        .into_iter()
        .map(|s| positive_seconds("h", s))
        .collect::<Result<Vec<_>, _>>()?;
    for (i, a) in periods.iter().enumerate() {
        if periods[..i].contains(a) {
            return Err(flag_error("h", format!("{a} is given twice")));
        }
    }
    Ok(periods)
}

/// `--p` or `--m`: whole numbers ≥ 1.
pub fn parse_counts(flag: &'static str, text: &str, what: &str) -> Result<Vec<usize>, FlagError> {
    let counts = items(flag, text)?
        .into_iter()
        .map(|s| whole(flag, s, what))
        .collect::<Result<Vec<_>, _>>()?;
    for (i, a) in counts.iter().enumerate() {
        if counts[..i].contains(a) {
            return Err(flag_error(flag, format!("{a} is given twice")));
        }
    }
    Ok(counts)
}

/// `--solver`: known names of solvers this build has.
pub fn parse_solvers(text: &str) -> Result<Vec<SolverKind>, FlagError> {
    items("solver", text)?
        .into_iter()
        .map(|s| {
            let kind: SolverKind = s
                .parse()
                .map_err(|e: UnknownSolver| flag_error("solver", e.to_string()))?;
            if !kind.is_built() {
                return Err(flag_error(
                    "solver",
                    format!("`{s}` is not built in (rebuild with its cargo feature `{s}`, on by default)"),
                ));
            }
            Ok(kind)
        })
        .collect()
}

impl BenchPlan {
    /// Parses and checks the flags; what is not given takes the default.
    /// Every (p, m) pair must have p ≥ m; with `--lookahead`, p = round(S/h)
    /// per h, and `--p` must not be given too.
    pub fn from_flags(flags: &BenchFlags) -> Result<BenchPlan, FlagError> {
        let mut plan = BenchPlan::default();
        if let Some(text) = &flags.h {
            plan.periods = parse_periods(text)?;
        }
        if let Some(text) = &flags.m {
            plan.moves = parse_counts("m", text, "moves")?;
        }
        match (&flags.p, &flags.lookahead) {
            (Some(_), Some(_)) => {
                return Err(flag_error(
                    "lookahead",
                    "sets p from h; give either --lookahead or --p",
                ))
            }
            (Some(text), None) => {
                plan.horizons = Horizons::Steps(parse_counts("p", text, "samples")?)
            }
            (None, Some(text)) => {
                let s = text.trim();
                plan.horizons = Horizons::Lookahead(positive_seconds("lookahead", s)?);
            }
            (None, None) => {}
        }
        if let Some(text) = &flags.solver {
            plan.solvers = parse_solvers(text)?;
        }
        if let Some(text) = &flags.steps {
            let item = text.trim();
            plan.steps = whole("steps", item, "samples")?;
            if plan.steps > MAX_STEPS {
                return Err(flag_error(
                    "steps",
                    format!(
                        "`{item}` is more than {MAX_STEPS} samples: bench-qp holds every replayed \
                         sample's QP data of a case in memory (and --export writes it), so it cannot \
                         take more; {MAX_STEPS} samples already give p99 to 100 samples' resolution"
                    ),
                ));
            }
        }
        let budget_text = match &flags.budget_us {
            Some(text) => {
                let item = text.trim();
                plan.budget_us = match item.parse::<f64>() {
                    // -0 is 0 (printed as "h − 0 µs", not "h − -0 µs").
                    Ok(v) if v.is_finite() && v >= 0.0 => v + 0.0,
                    _ => {
                        return Err(flag_error(
                            "budget-us",
                            format!("`{item}` must be a number of microseconds, at least 0"),
                        ))
                    }
                };
                format!("`{item}` µs")
            }
            None => format!("the default {} µs", plan.budget_us),
        };
        // The shortest period bounds it, given or the default: h − budget
        // is the QP's share.
        let h_min = plan.periods.iter().copied().fold(f64::INFINITY, f64::min);
        if plan.budget_us >= h_min * 1e6 {
            return Err(flag_error(
                "budget-us",
                format!(
                    "{budget_text} leaves nothing of h = {} µs for the QP: it must be less \
                     than the shortest period",
                    h_min * 1e6
                ),
            ));
        }
        plan.dense = flags.dense;
        plan.check_horizons()?;
        Ok(plan)
    }

    fn check_horizons(&self) -> Result<(), FlagError> {
        let m_max = self.moves.iter().copied().max().unwrap_or(1);
        for &h in &self.periods {
            for p in self.horizons_for(h) {
                if p < m_max {
                    return Err(match &self.horizons {
                        Horizons::Steps(_) => flag_error(
                            "p",
                            format!("p = {p} is shorter than m = {m_max}: p must be at least m"),
                        ),
                        Horizons::Lookahead(s) => flag_error(
                            "lookahead",
                            format!(
                                "{s} s at h = {h} s gives p = {p}, shorter than m = {m_max}: \
                                 p must be at least m"
                            ),
                        ),
                    });
                }
            }
        }
        Ok(())
    }

    /// The prediction horizons used at period h.
    pub fn horizons_for(&self, h: f64) -> Vec<usize> {
        match &self.horizons {
            Horizons::Steps(ps) => ps.clone(),
            Horizons::Lookahead(s) => vec![(s / h).round() as usize],
        }
    }

    /// Every case, h outermost, then p, then m, in the order given.
    pub fn cases(&self) -> Vec<BenchCase> {
        let mut out = Vec::new();
        for &h in &self.periods {
            for p in self.horizons_for(h) {
                for &m in &self.moves {
                    out.push(BenchCase { h, p, m });
                }
            }
        }
        out
    }
}

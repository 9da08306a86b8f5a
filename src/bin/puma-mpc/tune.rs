//! `puma-mpc tune` and `puma-mpc tune merge`: arguments and glue for
//! `experiments::tune`.

use std::path::{Path, PathBuf};

use anyhow::anyhow;
use clap::{Args, Subcommand};
use puma_mpc::experiments::grid::{Aggregate, Grid};
use puma_mpc::experiments::scenarios::ScenarioSet;
use puma_mpc::experiments::tune::{
    column, merge, run_tune, MergeReport, Shard, TuneError, TuneOptions,
};
use puma_mpc::experiments::tune_points::SimulationPoints;
use puma_mpc::io::run_dir::default_dir_named;

use crate::CliError;

#[derive(Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct TuneArgs {
    #[command(subcommand)]
    command: Option<TuneCommand>,
    /// Grid file (TOML): a base configuration and axes.
    #[arg(long, value_name = "FILE", required = true)]
    grid: Option<PathBuf>,
    /// Configuration TOML layered over the grid's base (the axes still vary
    /// what they name). Repeatable: later files override earlier ones field
    /// by field, as for simulate (`--config DIR/identified.toml` tunes on
    /// the identified arm). A resume must be given the same files with the
    /// same content: they are part of the grid.toml it checks.
    #[arg(long = "config", value_name = "FILE")]
    config: Vec<PathBuf>,
    /// Reference CSV for every point [default: the base configuration's
    /// reference.file].
    #[arg(long = "ref", value_name = "FILE")]
    reference: Option<PathBuf>,
    /// A reference column that is none of t, q1..qn, qd1..qdn, qdd1..qdn:
    /// `error` (refuse the file, naming it) or `ignore` [default: the
    /// base's reference.extra_columns, error].
    #[arg(long, value_name = "error|ignore")]
    ref_extra_columns: Option<puma_mpc::reference::ExtraColumns>,
    /// Output directory [default: runs/tune-<UTC timestamp>].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Points run in parallel [default: all cores].
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    jobs: Option<u64>,
    /// Run only the points with index ≡ I (mod N).
    #[arg(long, value_name = "I/N", value_parser = Shard::parse)]
    shard: Option<Shard>,
    /// Continue the run in --out, skipping points already in results.csv.
    #[arg(long)]
    resume: bool,
    /// How many of the best points to list and keep in best.csv.
    #[arg(long, value_name = "K", default_value_t = 10)]
    top: usize,
    /// Scenario file: run every point on every scenario and rank by the
    /// aggregate of their objectives (results.csv gains objective_<name>
    /// columns).
    #[arg(long, value_name = "FILE")]
    scenarios: Option<PathBuf>,
    /// How the scenarios' objectives combine: worst (default) or mean.
    #[arg(long, value_name = "HOW", value_parser = Aggregate::parse)]
    aggregate: Option<Aggregate>,
    /// Rank points estimated to miss the sample deadline after the others
    /// (the estimate: results.csv's worst_step_estimate_us and
    /// deadline_feasible). Without it the ranking is by the simulation
    /// alone, the same on any machine.
    #[arg(long)]
    rank_deadline: bool,
    /// Stop after this many points (the rest can be resumed).
    #[arg(long, value_name = "N", hide = true)]
    max_points: Option<usize>,
    #[command(flatten)]
    robot: crate::RobotArgs,
}

#[derive(Subcommand)]
enum TuneCommand {
    /// Join shard directories, check every point is there exactly once, and
    /// rank them: results.csv, best.csv, best.toml and the figure.
    Merge(MergeArgs),
}

#[derive(Args)]
struct MergeArgs {
    /// Shard directories written by `tune --shard`.
    #[arg(required = true, value_name = "DIR")]
    dirs: Vec<PathBuf>,
    /// Where to write the merged results [default: runs/tune-<UTC timestamp>].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// How many of the best points to list and keep in best.csv.
    #[arg(long, value_name = "K", default_value_t = 10)]
    top: usize,
    /// Rank points estimated to miss the deadline after the others.
    #[arg(long)]
    rank_deadline: bool,
}

fn default_out() -> PathBuf {
    default_dir_named(Path::new("runs"), "tune-")
}

fn classify(e: TuneError) -> CliError {
    match e {
        TuneError::Io { .. } => CliError::Internal(anyhow!(e)),
        other => CliError::User(anyhow!(other)),
    }
}

pub fn run(args: TuneArgs) -> Result<(), CliError> {
    if let Some(TuneCommand::Merge(m)) = args.command {
        let out = m.out.unwrap_or_else(default_out);
        let report = merge(
            &m.dirs,
            &out,
            m.top,
            &SimulationPoints::default(),
            m.rank_deadline,
        )
        .map_err(classify)?;
        print_ranking(&report, m.top, &out);
        return Ok(());
    }
    let grid_path = args
        .grid
        .ok_or_else(|| CliError::User(anyhow!("--grid is required")))?;
    let mut grid = Grid::from_file(&grid_path).map_err(|e| classify(e.into()))?;
    for file in &args.config {
        puma_mpc::config::layer_file(&mut grid.base, file)
            .map_err(|e| CliError::User(anyhow!(e)))?;
    }
    apply_robot(&mut grid.base, &args.robot);
    if let Some(file) = &args.scenarios {
        let set = ScenarioSet::load(file).map_err(|e| CliError::User(anyhow!(e)))?;
        grid.scenarios = Some(set);
    }
    if let Some(a) = args.aggregate {
        if grid.scenarios.is_none() {
            return Err(CliError::User(anyhow!("--aggregate needs --scenarios")));
        }
        grid.objective.aggregate = a;
    }
    let out = args.out.unwrap_or_else(default_out);
    let jobs = match args.jobs {
        Some(n) => n as usize,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let shard = args.shard.unwrap_or(Shard::ALL);
    let eval = SimulationPoints {
        reference_file: args.reference,
        ref_extra_columns: args.ref_extra_columns,
        origin: grid_path.display().to_string(),
        scenarios: grid
            .scenarios
            .clone()
            .map(|s| (s, grid.objective.aggregate)),
    };
    let opts = TuneOptions {
        out: out.clone(),
        jobs,
        shard,
        resume: args.resume,
        max_points: args.max_points,
        progress: true,
    };
    let report = run_tune(&grid, &eval, &opts).map_err(classify)?;
    println!(
        "{}: {} points in this shard; ran {}, already done {}, invalid {}",
        out.display(),
        report.shard_points,
        report.ran,
        report.resumed,
        report.invalid
    );
    if !report.complete {
        println!("incomplete: run again with --resume to finish");
    } else if shard == Shard::ALL {
        let ranking = merge(
            std::slice::from_ref(&out),
            &out,
            args.top,
            &eval,
            args.rank_deadline,
        )
        .map_err(classify)?;
        print_ranking(&ranking, args.top, &out);
    } else {
        println!("shard complete: join the shards with `puma-mpc tune merge DIR...`");
    }
    Ok(())
}

fn print_ranking(report: &MergeReport, top: usize, out: &std::path::Path) {
    let h = &report.header;
    let first_metric = column(h, "rms_error1").unwrap_or(2);
    let axes = &h[2..first_metric];
    let joints = h[first_metric..]
        .iter()
        .take_while(|c| c.starts_with("rms_error"))
        .count();
    println!(
        "{} points: {} finished, {} invalid; best {} of them:",
        report.grid_points,
        report.results,
        report.invalid,
        top.min(report.ranked.len())
    );
    let mut line = format!("{:>4} {:>6}", "rank", "index");
    for a in axes {
        line.push_str(&format!(" {a:>16}"));
    }
    line.push_str(&format!(
        " {:>14} {:>14} status",
        "objective", "mean rms [rad]"
    ));
    println!("{line}");
    for (r, p) in report.ranked.iter().take(top).enumerate() {
        let mut line = format!("{:>4} {:>6}", r + 1, p.row[0]);
        for v in &p.row[2..first_metric] {
            let first = v.split(';').next().unwrap_or(v);
            let shown = if v.contains(';') {
                format!("{first};…")
            } else {
                first.to_string()
            };
            line.push_str(&format!(" {shown:>16}"));
        }
        // The mean over the arm's joints (one rms_error column each).
        let rms: f64 = p.row[first_metric..first_metric + joints]
            .iter()
            .filter_map(|s| s.parse::<f64>().ok())
            .sum::<f64>()
            / joints.max(1) as f64;
        line.push_str(&format!(
            " {:>14.6e} {:>14.6e} {}",
            p.objective, rms, p.status
        ));
        println!("{line}");
    }
    // best.toml is the winner's configuration: none when no point finished.
    let best_toml = if report.ranked.is_empty() {
        " (no point finished, so no best.toml)"
    } else {
        ", best.toml"
    };
    println!(
        "wrote {}/results.csv, best.csv{best_toml}{}",
        out.display(),
        report
            .figure
            .as_ref()
            .and_then(|f| f.file_name())
            .map(|f| format!(", {}", f.to_string_lossy()))
            .unwrap_or_default()
    );
}

/// `--robot`/`--tip` written into the grid's base configuration, as
/// `Overrides` does for a whole configuration (another arm drops what the
/// base said about the old one).
fn apply_robot(base: &mut toml::Table, args: &crate::RobotArgs) {
    let current = base
        .get("robot")
        .and_then(|t| t.get("urdf"))
        .and_then(|u| u.as_str())
        .map(str::to_string);
    // The same file by another spelling is the same arm (as for every
    // other subcommand, `config::same_arm`).
    if let Some(r) = args
        .robot
        .as_ref()
        .filter(|r| !puma_mpc::config::same_arm(r, current.as_deref()))
    {
        let mut table = toml::Table::new();
        if r != "puma560" {
            table.insert("urdf".into(), toml::Value::String(r.clone()));
        }
        base.insert("robot".into(), toml::Value::Table(table));
    }
    if let Some(t) = &args.tip {
        let robot = base
            .entry("robot")
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if let Some(table) = robot.as_table_mut() {
            table.insert("tip".into(), toml::Value::String(t.clone()));
        }
    }
}

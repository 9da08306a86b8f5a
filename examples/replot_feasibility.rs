//! Redraws `bench-qp`'s `feasibility.png`/`.svg` from a run's `bench.csv`
//! (for instance after the figure's style changed), leaving the
//! measurements as they are.
//!
//!     cargo run --release --example replot_feasibility -- runs/bench-qp-<time> [OUT_DIR]
//!
//! Writes into OUT_DIR (default: the run directory). A solver whose verdict
//! is neither `ok` nor `reference` on some case is labelled "(wrong)", as
//! bench-qp labels it; skipped cases are left out. The worst step drawn is
//! `loop_max_us` (a `bench.csv` from before that column: `max_us`).

use std::path::PathBuf;

use puma_mpc::plot::feasibility::{write_feasibility_plots, FeasibilityLine, FeasibilityPoint};

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let dir = PathBuf::from(
        args.next()
            .ok_or_else(|| anyhow::anyhow!("usage: RUN_DIR [OUT_DIR]"))?,
    );
    let out = args
        .next()
        .map(PathBuf::from)
        .unwrap_or_else(|| dir.clone());
    let mut reader = csv::Reader::from_path(dir.join("bench.csv"))?;
    let header = reader.headers()?.clone();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| anyhow::anyhow!("bench.csv has no column `{name}`"))
    };
    let (solver, h, p, m, median, max, skipped, verdict) = (
        col("solver")?,
        col("h")?,
        col("p")?,
        col("m")?,
        col("median_us")?,
        col("loop_max_us").or_else(|_| col("max_us"))?,
        col("skipped")?,
        col("verdict")?,
    );
    let rows: Vec<csv::StringRecord> = reader.records().collect::<Result<_, _>>()?;
    let several_m = rows.iter().any(|r| r[m] != rows[0][m]);
    let mut lines: Vec<FeasibilityLine> = Vec::new();
    for r in rows.iter().filter(|r| r[skipped].is_empty()) {
        let name = if several_m {
            format!("{} m={}", &r[solver], &r[m])
        } else {
            r[solver].to_string()
        };
        let hv: f64 = r[h].parse()?;
        let bad = !matches!(&r[verdict], "ok" | "reference");
        let point = FeasibilityPoint {
            p: r[p].parse()?,
            median_us: r[median].parse()?,
            max_us: r[max].parse()?,
        };
        match lines
            .iter_mut()
            .find(|l| l.label.starts_with(&name) && l.h == hv)
        {
            Some(l) => {
                l.points.push(point);
                if bad && !l.label.ends_with("(wrong)") {
                    l.label.push_str(" (wrong)");
                }
            }
            None => lines.push(FeasibilityLine {
                label: if bad { format!("{name} (wrong)") } else { name },
                h: hv,
                points: vec![point],
            }),
        }
    }
    write_feasibility_plots(&out, &lines)?;
    println!("wrote {}", out.join("feasibility.png").display());
    Ok(())
}

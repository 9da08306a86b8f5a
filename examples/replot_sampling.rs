//! Redraws `study sampling`'s figure from a committed `sampling.csv`,
//! leaving the data as it is: the study's timing columns are wall-clock
//! measurements of the run that made them, so re-running the study would
//! replace them.
//!
//!     cargo run --release --example replot_sampling -- experiments/results/sampling
//!
//! Writes `sampling.png` and `sampling.svg` into that directory.

use std::path::PathBuf;

use puma_mpc::experiments::study::sampling::{panels, SamplingPoint};
use puma_mpc::plot::study_plots::write_panels;

fn main() -> anyhow::Result<()> {
    let dir = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "experiments/results/sampling".to_string()),
    );
    let mut reader = csv::Reader::from_path(dir.join("sampling.csv"))?;
    let header = reader.headers()?.clone();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| anyhow::anyhow!("sampling.csv has no column `{name}`"))
    };
    let (h, rms, step) = (
        col("h [ms]")?,
        col("RMS e [mrad]")?,
        col("step median / max [µs]")?,
    );
    let mut points = Vec::new();
    for row in reader.records() {
        let row = row?;
        let (median, max) = row[step]
            .split_once(" / ")
            .ok_or_else(|| anyhow::anyhow!("step column `{}`", &row[step]))?;
        points.push(SamplingPoint {
            h_ms: row[h].parse()?,
            rms_mrad: row[rms].parse()?,
            step_median_us: median.parse()?,
            step_max_us: max.parse()?,
        });
    }
    write_panels(&dir.join("sampling.png"), &panels(&points), 320)?;
    println!("wrote {}", dir.join("sampling.png").display());
    Ok(())
}

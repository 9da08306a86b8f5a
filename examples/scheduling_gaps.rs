//! Is this machine fit for a 1 kHz control loop? Measures what no controller
//! can fix: how long the CPU disappears from a busy thread (preemption, a
//! hypervisor taking the virtual CPU) and how late a 1 ms sleep wakes up.
//!
//! `cargo run --release --example scheduling_gaps -- [SECONDS]` (default 5)
//!
//! A run-hw deadline miss on an otherwise idle machine is explained when the
//! largest gap here exceeds the period's slack (`safety.deadline_budget`
//! minus the compute time). On the shared 2-vCPU VM this project was
//! developed on, both stay above 1 ms: see the README's run-hw section.

use std::time::{Duration, Instant};

/// Gap thresholds reported, in microseconds.
const THRESHOLDS_US: [u64; 4] = [100, 500, 1_000, 10_000];

fn report(what: &str, gaps_us: &[f64], seconds: f64) {
    let max = gaps_us.iter().copied().fold(0.0, f64::max);
    let counts: Vec<String> = THRESHOLDS_US
        .iter()
        .map(|&t| {
            let n = gaps_us.iter().filter(|&&g| g > t as f64).count();
            format!("> {} µs: {:.1}/s", t, n as f64 / seconds)
        })
        .collect();
    println!("{what}: max {max:.0} µs; {}", counts.join(", "));
}

fn main() {
    let seconds: f64 = match std::env::args().nth(1) {
        None => 5.0,
        Some(text) => match text.parse::<f64>() {
            Ok(s) if s > 0.0 && s.is_finite() => s,
            _ => {
                eprintln!("error: SECONDS: expected a positive number, got `{text}`");
                std::process::exit(2);
            }
        },
    };
    let span = Duration::from_secs_f64(seconds);

    // A busy thread: any gap between two clock reads is time it did not run.
    let mut gaps = Vec::new();
    let start = Instant::now();
    let mut last = start;
    while last - start < span {
        let now = Instant::now();
        let gap = (now - last).as_secs_f64() * 1e6;
        if gap > THRESHOLDS_US[0] as f64 {
            gaps.push(gap);
        }
        last = now;
    }
    report("busy thread, gaps between clock reads", &gaps, seconds);

    // A sleeping thread: how late each 1 ms sleep returns.
    let mut late = Vec::new();
    let start = Instant::now();
    while start.elapsed() < span {
        let t = Instant::now();
        std::thread::sleep(Duration::from_millis(1));
        late.push((t.elapsed().as_secs_f64() - 1e-3) * 1e6);
    }
    report("1 ms sleep, lateness of the wake-up", &late, seconds);
}

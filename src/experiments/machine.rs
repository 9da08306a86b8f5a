//! What a benchmark ran on: CPU, cores, OS, compiler and the project's commit.

use serde::Serialize;

/// The machine and build a measurement was taken on.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct MachineInfo {
    /// CPU model name (from /proc/cpuinfo where available).
    pub cpu: String,
    /// Logical cores available to this process.
    pub logical_cores: usize,
    /// Operating system and kernel.
    pub os: String,
    /// `rustc -V` of the compiler that built this binary.
    pub rustc: String,
    /// The git commit HEAD pointed at when this binary was built.
    pub git_commit: String,
}

impl MachineInfo {
    /// Reads the current machine's description.
    pub fn current() -> MachineInfo {
        let cpu = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|s| {
                s.lines()
                    .find(|l| l.starts_with("model name"))
                    .and_then(|l| l.split_once(':'))
                    .map(|(_, v)| v.trim().to_string())
            })
            .unwrap_or_else(|| std::env::consts::ARCH.to_string());
        let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease")
            .map(|s| format!(" {}", s.trim()))
            .unwrap_or_default();
        let distro = std::fs::read_to_string("/etc/os-release")
            .ok()
            .and_then(|s| {
                s.lines()
                    .find_map(|l| l.strip_prefix("PRETTY_NAME="))
                    .map(|v| format!(" ({})", v.trim_matches('"')))
            })
            .unwrap_or_default();
        MachineInfo {
            cpu,
            logical_cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
            os: format!("{}{kernel}{distro}", std::env::consts::OS),
            rustc: env!("PUMA_MPC_RUSTC_VERSION").to_string(),
            git_commit: env!("PUMA_MPC_GIT_COMMIT").to_string(),
        }
    }
}

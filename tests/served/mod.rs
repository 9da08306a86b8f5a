//! A `puma-mpc serve-sim` process for the tests that talk to it over UDP
//! (`tests/loopback/`: `cli_run_hw`, `cli_serve_sim`, `n_joints`): started on a free loopback
//! port, its address read from the first line it prints, its stderr
//! drained so that it never writes into a full pipe, and killed on drop.
#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};

use serde_json::Value;

/// A running serve-sim.
pub struct Served {
    child: Option<Child>,
    /// Its `host:port`.
    pub addr: String,
}

impl Drop for Served {
    fn drop(&mut self) {
        if let Some(c) = &mut self.child {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

impl Served {
    /// `serve-sim --bind 127.0.0.1:0 --max-seconds SECONDS ARGS`, run in
    /// the repository (so relative paths such as `data/robots/…` resolve).
    pub fn start(max_seconds: &str, args: &[&str]) -> Served {
        let mut child = Command::new(env!("CARGO_BIN_EXE_puma-mpc"))
            .current_dir(Path::new(env!("CARGO_MANIFEST_DIR")))
            .args([
                "serve-sim",
                "--bind",
                "127.0.0.1:0",
                "--max-seconds",
                max_seconds,
            ])
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut err = BufReader::new(child.stderr.take().unwrap());
        let mut line = String::new();
        err.read_line(&mut line).unwrap();
        std::thread::spawn(move || for _ in err.lines() {});
        let addr = line
            .split("listening on ")
            .nth(1)
            .and_then(|r| r.split_whitespace().next())
            .unwrap_or_else(|| panic!("no address in {line:?}"))
            .to_string();
        Served {
            child: Some(child),
            addr,
        }
    }

    /// The process id.
    pub fn pid(&self) -> i32 {
        self.child.as_ref().unwrap().id() as i32
    }

    /// Waits for the process: its exit code and its last stdout line (the
    /// session's JSON summary).
    pub fn finish(mut self) -> (i32, Value) {
        let out = self.child.take().unwrap().wait_with_output().unwrap();
        let text = String::from_utf8(out.stdout).unwrap();
        let line = text
            .lines()
            .last()
            .unwrap_or_else(|| panic!("no JSON line: {text:?}"));
        (
            out.status.code().unwrap_or(-1),
            serde_json::from_str(line).unwrap(),
        )
    }
}

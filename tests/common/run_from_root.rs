//! Runs the test binary from the repository's root.
//!
//! cargo runs a test binary in its package's directory, tests/ for the
//! library's tests (tests/Cargo.toml). The tests, and the shipped
//! configurations they load, name files from the repository's root
//! (`data/steps.csv`, a configuration's `urdf = "data/robots/panda.urdf"`),
//! as a user runs the CLI there; so, before any test starts, the working
//! directory is that root.

// Only for the tests package's binaries (tests/Cargo.toml), whose manifest
// is one level below the root: not for the root package's tests (cli,
// loopback, repo, franka), which cargo already runs there.
#[ctor::ctor(unsafe)]
fn run_from_the_repository_root() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    if let Err(e) = std::env::set_current_dir(root) {
        // No panic before main: every test would then fail on its paths,
        // this line saying why.
        eprintln!("tests: cannot run from the repository's root {root}: {e}");
    }
}

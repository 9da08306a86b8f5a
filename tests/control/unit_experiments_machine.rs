//! The unit tests of `puma_mpc::experiments::machine`, moved out of
//! `src/experiments/machine.rs` so that `cargo test` compiles the library once.

use puma_mpc::experiments::machine::*;

#[test]
fn describes_this_build() {
    let m = MachineInfo::current();
    assert!(m.rustc.starts_with("rustc "), "{}", m.rustc);
    assert!(m.logical_cores >= 1);
    assert!(!m.cpu.is_empty() && !m.os.is_empty());
}

//! Any serial arm from a URDF, in one test binary (one link step in CI):
//! - `reference`: UR5 and Panda against Pinocchio (tests/fixtures/urdf);
//! - `puma560`: the PUMA 560 through its URDF against the built-in arm and
//!   the toolbox reference rows;
//! - `errors`: one-line errors for every URDF the suite cannot use;
//! - `reload`: a URDF edited in a running process is loaded anew.

mod errors;
mod puma560;
mod reference;
mod reload;

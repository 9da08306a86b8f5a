//! The Python extension `puma_mpc._puma_mpc`, re-exported by the package
//! `puma_mpc` (python/puma_mpc/__init__.py): the simulator
//! ([`simulate::simulate`], [`simulate::Run`]), the controller
//! ([`controller::Controller`]), the dynamics ([`robot::Robot`]) and the QP
//! solver ([`qp::QpSolver`], [`qp::solve_qp`]).
//!
//! Python values and NumPy arrays become the library's types in one place,
//! [`convert`]. Bad input is a `ValueError` with the CLI's one-line
//! message ([`errors`]); long calls release the interpreter.

mod bench;
mod config;
mod controller;
mod convert;
mod errors;
mod qp;
mod robot;
mod simulate;

use pyo3::prelude::*;

#[pymodule]
fn _puma_mpc(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(simulate::simulate, m)?)?;
    m.add_class::<simulate::Run>()?;
    m.add_class::<robot::Robot>()?;
    m.add_class::<controller::Controller>()?;
    m.add_class::<qp::QpSolver>()?;
    m.add_class::<qp::QpInfo>()?;
    m.add_function(wrap_pyfunction!(qp::solve_qp, m)?)?;
    m.add_function(wrap_pyfunction!(bench::_rust_controller_loop, m)?)?;
    m.add_function(wrap_pyfunction!(bench::_rust_qp_replay, m)?)?;
    Ok(())
}

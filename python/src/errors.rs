//! Library errors as Python exceptions: what the CLI reports as the user's
//! fault (exit code 2) is a `ValueError` with the CLI's one-line message
//! (without its `error: ` prefix); failures to write files are `OSError`;
//! anything else `RuntimeError`.

use pyo3::exceptions::{PyOSError, PyRuntimeError, PyValueError};
use pyo3::PyErr;

use puma_mpc::config::ConfigError;
use puma_mpc::experiments::simulate::SimulateError;
use puma_mpc::io::InputError;
use puma_mpc::sim::SimError;

/// `simulate`'s errors.
pub fn simulate_error(e: SimulateError) -> PyErr {
    if e.is_user_error() {
        return PyValueError::new_err(e.to_string());
    }
    match e {
        SimulateError::Output { .. } | SimulateError::RunDir(_) => {
            PyOSError::new_err(e.to_string())
        }
        other => PyRuntimeError::new_err(other.to_string()),
    }
}

/// A configuration error.
pub fn config_error(e: ConfigError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// The reference error inside `e`, if it is one.
pub fn reference_error(e: &mut SimulateError) -> Option<&mut InputError> {
    match e {
        SimulateError::Reference(r) | SimulateError::Sim(SimError::Reference(r)) => Some(r),
        _ => None,
    }
}

//! Identification (issue 25): the regressor against the chain kernels and
//! Pinocchio, the base parameters, and the estimates from simulated data.
//!
//! One test binary for the area; each module is one concern.

mod arms;
mod base;
mod closed_loop;
mod consistent;
mod estimate;
mod fit;
mod regressor;

//! Identification of an arm's dynamics from its own logs: the regressor
//! linear in the inertial and friction parameters ([`regressor`]), the base
//! parameters it can identify ([`base`]), excitation trajectories
//! ([`excite`]), the signal processing of measured angles ([`signal`]) and
//! the weighted least-squares estimate ([`estimate`]), and the fit of run
//! directories ([`fit`]).
//!
//! Method and sources: Atkeson, An & Hollerbach (1986); Gautier (1990) for
//! the base parameters; Swevers et al. (1997) for the excitation; Khalil &
//! Dombre (2002), ch. 12, for the weighted least squares. See
//! `IDENTIFICATION.md` in the design notes.

pub mod base;
pub mod consistent;
pub mod estimate;
pub mod excite;
pub mod fit;
pub mod regressor;
pub mod signal;

pub use base::{unexcited, BaseParameters};
pub use consistent::{consistent_estimate, pseudo_inertia, Consistent};
pub use estimate::{weighted_least_squares, Estimate, Observations, Processing};
pub use excite::{
    design, write_trajectory_csv, Criterion, Excitation, ExcitationLimits, ExcitationRequest,
    FourierTrajectory,
};
pub use fit::{
    fit, read_run, report_json, write_parameters_csv, Fit, FitOptions, RunData, Validation,
};
pub use regressor::{FrictionTerms, Regressor, INERTIAL_NAMES, INERTIAL_PER_LINK};
pub use signal::{central_differences, Butterworth};

/// Why an identification cannot go on: one line for the user.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum IdentifyError {
    /// Bad or insufficient input, said in full.
    #[error("{0}")]
    Input(String),
    /// The data leave base parameters unidentifiable.
    #[error(
        "too little excitation: the data identify {identified} of {total} base parameters; \
         not identifiable: {}{} (move every joint, in both directions, with varied \
         accelerations: `puma-mpc excite` designs such a trajectory)",
        names.iter().take(12).cloned().collect::<Vec<_>>().join(", "),
        if names.len() > 12 { format!(" and {} more", names.len() - 12) } else { String::new() }
    )]
    Unexcited {
        /// Base parameters the data do identify.
        identified: usize,
        /// Base parameters in all.
        total: usize,
        /// The ones they do not, by name.
        names: Vec<String>,
    },
}

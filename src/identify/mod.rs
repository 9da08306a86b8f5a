//! Identification of an arm's dynamics from its own logs: the regressor
//! linear in the inertial and friction parameters ([`regressor`]), the base
//! parameters it can identify ([`base`]), and their estimate by weighted
//! least squares ([`estimate`]) from filtered and differentiated signals
//! ([`signal`]).
//!
//! Method and sources: Atkeson, An & Hollerbach (1986); Gautier (1990) for
//! the base parameters; Khalil & Dombre (2002), ch. 12, for the weighted
//! least squares.

pub mod base;
pub mod regressor;

pub use base::{unexcited, BaseParameters};
pub use regressor::{FrictionTerms, Regressor, INERTIAL_NAMES, INERTIAL_PER_LINK};

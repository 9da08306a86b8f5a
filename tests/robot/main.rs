//! The arm models: dynamics against the toolbox and Pinocchio fixtures, their properties, and URDF arms.
//!
//! One test binary per area, so that CI links a few binaries rather than
//! one per file; each module is the file that used to be its own binary.

mod dynamics_properties;
mod dynamics_reference;
mod urdf;

//! The controller: ZOH discretisation, the augmented incremental model, the condensed prediction (Ψ, Θ, H), constraints, the Kalman filter, the MPC step (optionally with actuator torque limits), the PD/PID/LQR outer loops and the computed-torque inner loop.

pub mod computed_torque;
pub mod constraints;
pub mod control_loop;
pub mod discretise;
mod error;
// `pub` (hidden) only for its tests in tests/control/, outside the crate (so
// that `cargo test` compiles the library once); not part of the API.
#[doc(hidden)]
pub mod joint_search;
pub mod kalman;
pub mod model;
pub mod mpc;
pub mod outer_loops;
pub mod prediction;
pub mod riccati;
pub mod torque;

pub use computed_torque::ComputedTorque;
pub use constraints::{
    ConstraintBlock, ConstraintSpec, GroupInfo, MpcConstraints, MpcRhs, OutputConstraints,
    SoftPenalty,
};
pub use control_loop::{
    move_bound_for_torque_step, ControlError, ControlInput, ControlLoop, ControlLoopSettings,
    ControlOutput, Estimation, QpStepInfo,
};
pub use error::MpcError;
pub use kalman::{KalmanFilter, KalmanSettings, SteadyStateKalman};
pub use model::{AugState, AugmentedModel, TrackingErrorModel, MAX_AUG};
pub use mpc::{
    error_rate, FallbackPolicy, MpcController, MpcSettings, MpcTuning, StateEstimation, StepRecord,
    MAX_INPUT_DELAY,
};
pub use outer_loops::{ErrorState, LqrLoop, OuterLoop, OuterLoopSettings, PdLoop, PidLoop};
pub use prediction::{CondensedPrediction, ReferencePreview, UnconstrainedMove};
pub use riccati::{solve_dare, DareSolution, RiccatiError};
pub use torque::{
    ArmTorqueModel, TorqueAwareRhs, TorqueBlock, TorqueConstraintKind, TorqueConstraints,
    TorqueGroupInfo, TorqueInput, TorqueLimits, TorqueLinearisation, TorqueModel,
    PUMA560_MAX_TORQUE,
};

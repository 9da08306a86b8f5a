//! The steady-state Kalman filter (9) of the augmented model.
//!
//! Noise model (the paper gives no numbers; these are this crate's
//! documented defaults, [`KalmanSettings::default`]):
//! - process: the acceleration disturbance w of (6) changes by a white
//!   increment of standard deviation σ_w per sample, entering the augmented
//!   model like Δu, so `W = σ_w² B Bᵀ` (a random-walk disturbance: the
//!   incremental model's integral action). Default σ_w = 1 rad/s².
//! - measurement: white noise of σ_v on each joint's error, `V = σ_v² I`.
//!   Default σ_v = 1e-4 rad (about an encoder count of a PUMA joint).
//!
//! The prior covariance X solves the filter DARE
//! `X = AXAᵀ − AXCᵀ(CXCᵀ + V)⁻¹CXAᵀ + W` (by [`solve_dare`] on the dual
//! data), computed once; per sample one corrector
//! `x̂(k|k) = x̂(k|k−1) + K(y − Cx̂(k|k−1))`, `K = XCᵀ(CXCᵀ + V)⁻¹`, and one
//! predictor `x̂(k+1|k) = Ax̂(k|k) + BΔu(k)`. Together they are (9) with the
//! predictor gain `L = AK`.

use nalgebra::DMatrix;

use super::error::MpcError;
use super::model::{mul_add, AugState, AugmentedModel};
use super::riccati::{solve_dare, spectral_radius};
use crate::robot::JointVector;

/// Noise levels of the filter's model.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KalmanSettings {
    /// σ_w: per-sample change of the acceleration disturbance (rad/s²).
    pub process_std: f64,
    /// σ_v: measurement noise of each joint error (rad).
    pub measurement_std: f64,
}

impl Default for KalmanSettings {
    fn default() -> Self {
        Self {
            process_std: 1.0,
            measurement_std: 1e-4,
        }
    }
}

/// The gains of the steady-state filter and what they were computed from.
#[derive(Clone, Debug)]
pub struct SteadyStateKalman {
    /// Corrector gain K (3n × n).
    pub corrector_gain: DMatrix<f64>,
    /// Predictor gain L = AK (3n × n) of (9).
    pub predictor_gain: DMatrix<f64>,
    /// The prior covariance X (3n × 3n).
    pub covariance: DMatrix<f64>,
    /// DARE residual ‖·‖_F / ‖X‖_F of X.
    pub relative_residual: f64,
    /// Spectral radius of A − LC (< 1: the estimate error decays).
    pub spectral_radius: f64,
}

impl SteadyStateKalman {
    /// Solves the filter DARE for `model` and the noise levels.
    pub fn new(model: &AugmentedModel, settings: &KalmanSettings) -> Result<Self, MpcError> {
        let (sw, sv) = (settings.process_std, settings.measurement_std);
        if !(sw.is_finite() && sw > 0.0) {
            return Err(MpcError::Tuning(format!(
                "kalman process_std = {sw} must be positive and finite"
            )));
        }
        if !(sv.is_finite() && sv > 0.0) {
            return Err(MpcError::Tuning(format!(
                "kalman measurement_std = {sv} must be positive and finite"
            )));
        }
        let (a, b, c) = (&model.a, &model.b, &model.c);
        let n = model.joints();
        let w = b * b.transpose() * (sw * sw);
        let v = DMatrix::<f64>::identity(n, n) * (sv * sv);
        let sol = solve_dare(&a.transpose(), &c.transpose(), &w, &v)?;
        let x = &sol.x;
        let s = c * x * c.transpose() + &v;
        let k = (s
            .cholesky()
            .ok_or_else(|| MpcError::Tuning("kalman: CXCᵀ + V is not positive definite".into()))?
            .solve(&(c * x)))
        .transpose();
        let l = a * &k;
        let rho = spectral_radius(&(a - &l * c));
        Ok(Self {
            corrector_gain: k,
            predictor_gain: l,
            covariance: sol.x.clone(),
            relative_residual: sol.relative_residual,
            spectral_radius: rho,
        })
    }
}

/// The running filter: gains plus the predicted state x̂(k|k−1).
#[derive(Clone, Debug)]
pub struct KalmanFilter {
    gains: SteadyStateKalman,
    model: AugmentedModel,
    predicted: AugState,
}

impl KalmanFilter {
    /// A filter for `model` starting from x̂(0|−1) = `x0`.
    pub fn new(gains: SteadyStateKalman, model: AugmentedModel, x0: AugState) -> Self {
        Self {
            gains,
            model,
            predicted: x0,
        }
    }

    /// The gains.
    pub fn gains(&self) -> &SteadyStateKalman {
        &self.gains
    }

    /// Restarts from x̂(k|k−1) = `x0`.
    pub fn reset(&mut self, x0: AugState) {
        self.predicted = x0;
    }

    /// x̂(k|k−1).
    pub fn predicted(&self) -> &AugState {
        &self.predicted
    }

    /// Corrector: x̂(k|k) from the measurement y(k).
    pub fn correct(&self, y: &JointVector) -> AugState {
        let innovation = y - self.model.output(&self.predicted);
        let mut x = self.predicted;
        mul_add(&self.gains.corrector_gain, &innovation, &mut x);
        x
    }

    /// Predictor: x̂(k+1|k) = A x̂(k|k) + B Δu(k), kept for the next sample.
    pub fn predict(&mut self, filtered: &AugState, du: &JointVector) {
        self.predicted = self.model.step(filtered, du);
    }
}

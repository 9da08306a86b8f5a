//! Estimation of the base parameters: the observations (the stacked base
//! regressor and the torques, from exact states or from measured angles
//! through [`super::signal`]), and weighted least squares with a weight
//! per joint from its residual variance, giving each estimate's standard
//! deviation (Khalil & Dombre 2002, §12.4; Gautier 1990).
//!
//! From measurements the regressor is *parallel filtered*: the angles are
//! low-passed and differentiated, Y is formed at every sample, and then
//! each of its columns and the torque go through the same zero-phase
//! low-pass before decimation. Because τ = Y π is linear, the filtered
//! torque equals the filtered regressor times π, so what the filter does to
//! the Coulomb steps or to the torque noise is the same on both sides
//! (Gautier 1997, "Dynamic identification of robots with power model").

use faer::linalg::solvers::SolveLstsq;
use faer::Mat;

use super::base::{unexcited, BaseParameters};
use super::regressor::Regressor;
use super::signal::{central_differences, Butterworth};
use super::IdentifyError;

/// The stacked base regressor and the torques it should reproduce: sample
/// by sample, n rows each (row k belongs to joint k mod n).
#[derive(Clone, Debug, PartialEq)]
pub struct Observations {
    n: usize,
    rank: usize,
    /// `rows × rank`, row-major.
    yb: Vec<f64>,
    /// `rows`.
    tau: Vec<f64>,
}

/// How measured angles become observations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Processing {
    /// Cut-off of the low-pass on q and of the parallel filter [Hz].
    pub cutoff: f64,
    /// Butterworth order (even).
    pub order: usize,
    /// Keep every `decimation`-th filtered sample.
    pub decimation: usize,
    /// Leave out (zero) joint j's row of a sample where its filtered |q̇_j|
    /// is below this fraction of its largest: near a reversal a joint
    /// dwells where friction is anything between its two levels (stiction,
    /// or a Coulomb law's band), which no sign(q̇) column describes. 0
    /// keeps every row (what a validation uses: it judges every sample).
    pub slow_fraction: f64,
}

impl Processing {
    /// Order 4 at `cutoff`, decimated to about 2.5 × the cut-off: above
    /// its Nyquist rate, and sparse enough that the filtered residuals of
    /// neighbouring samples are nearly uncorrelated (which the standard
    /// deviations assume).
    pub fn new(cutoff: f64, rate: f64) -> Self {
        Processing {
            cutoff,
            order: 4,
            decimation: ((rate / (2.5 * cutoff)).floor() as usize).max(1),
            slow_fraction: 0.0,
        }
    }
}

fn check_finite(what: &str, v: &[f64], n: usize) -> Result<(), IdentifyError> {
    match v.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(k) => Err(IdentifyError::Input(format!(
            "{what} of joint {} at sample {} is not a finite number",
            k % n + 1,
            k / n
        ))),
    }
}

impl Observations {
    /// Observations of an arm of `n` joints with `rank` base parameters,
    /// none yet.
    pub fn empty(n: usize, rank: usize) -> Self {
        Observations {
            n,
            rank,
            yb: Vec::new(),
            tau: Vec::new(),
        }
    }

    /// From exact states and torques (each `samples × n`, row-major).
    pub fn from_states(
        reg: &Regressor,
        base: &BaseParameters,
        q: &[f64],
        qd: &[f64],
        qdd: &[f64],
        tau: &[f64],
    ) -> Result<Self, IdentifyError> {
        let n = reg.dof();
        let samples = q.len() / n;
        for (what, v) in [("q", q), ("qd", qd), ("qdd", qdd), ("tau", tau)] {
            assert_eq!(v.len(), samples * n, "{what} length");
            check_finite(what, v, n)?;
        }
        let (p, r) = (reg.columns(), base.rank());
        let mut y = vec![0.0; n * p];
        let mut yb = vec![0.0; samples * n * r];
        for s in 0..samples {
            let at = s * n..(s + 1) * n;
            reg.rows_into(&q[at.clone()], &qd[at.clone()], &qdd[at], &mut y);
            base.select_columns(&y, n, &mut yb[s * n * r..(s + 1) * n * r]);
        }
        Ok(Observations {
            n,
            rank: r,
            yb,
            tau: tau.to_vec(),
        })
    }

    /// From measured angles `q` and applied torques `tau` (each `samples ×
    /// n`, row-major) at `rate` Hz: low-pass q, central differences, Y,
    /// the parallel filter on Y and τ, edges trimmed (twice the filter's
    /// edge, once per filtering), decimation.
    pub fn from_measurements(
        reg: &Regressor,
        base: &BaseParameters,
        rate: f64,
        q: &[f64],
        tau: &[f64],
        processing: &Processing,
    ) -> Result<Self, IdentifyError> {
        let n = reg.dof();
        let samples = q.len() / n;
        assert_eq!(q.len(), samples * n, "q length");
        assert_eq!(tau.len(), samples * n, "tau length");
        check_finite("q", q, n)?;
        check_finite("tau", tau, n)?;
        let filter = Butterworth::low_pass(processing.order, processing.cutoff, rate)
            .map_err(IdentifyError::Input)?;
        let edge = 2 * filter.edge_samples();
        if samples < 2 * edge + 10 * processing.decimation.max(1) {
            return Err(IdentifyError::Input(format!(
                "{samples} samples at {rate} Hz are too few for a {} Hz cut-off: its edges take \
                 {edge} samples at each end",
                processing.cutoff
            )));
        }
        let h = 1.0 / rate;
        let mut qf = vec![0.0; samples * n];
        let mut qd = vec![0.0; samples * n];
        let mut qdd = vec![0.0; samples * n];
        for j in 0..n {
            let x: Vec<f64> = (0..samples).map(|k| q[k * n + j]).collect();
            let xf = filter.filtfilt(&x);
            let (d, dd) = central_differences(&xf, h);
            for k in 0..samples {
                qf[k * n + j] = xf[k];
                qd[k * n + j] = d[k];
                qdd[k * n + j] = dd[k];
            }
        }
        // Each regressor entry (joint row j, column c) as its own contiguous
        // time series, so that filtering streams through memory.
        let (p, r) = (reg.columns(), base.rank());
        let mut y = vec![0.0; n * p];
        let mut row = vec![0.0; n * r];
        let mut series = vec![0.0; n * r * samples];
        for s in 0..samples {
            let at = s * n..(s + 1) * n;
            reg.rows_into(&qf[at.clone()], &qd[at.clone()], &qdd[at], &mut y);
            base.select_columns(&y, n, &mut row);
            for (e, v) in row.iter().enumerate() {
                series[e * samples + s] = *v;
            }
        }
        for chunk in series.chunks_exact_mut(samples) {
            let f = filter.filtfilt(chunk);
            chunk.copy_from_slice(&f);
        }
        let mut tau_f = tau.to_vec();
        for j in 0..n {
            filter.filtfilt_strided(&mut tau_f, j, n, samples);
        }
        let keep: Vec<usize> = (edge..samples - edge)
            .step_by(processing.decimation.max(1))
            .collect();
        let mut yb = Vec::with_capacity(keep.len() * n * r);
        let mut t = Vec::with_capacity(keep.len() * n);
        let fastest: Vec<f64> = (0..n)
            .map(|j| (0..samples).fold(0.0f64, |m, k| m.max(qd[k * n + j].abs())))
            .collect();
        for &k in &keep {
            yb.extend((0..n * r).map(|e| series[e * samples + k]));
            t.extend_from_slice(&tau_f[k * n..(k + 1) * n]);
            if processing.slow_fraction > 0.0 {
                let row0 = yb.len() / r - n;
                for j in 0..n {
                    if qd[k * n + j].abs() < processing.slow_fraction * fastest[j] {
                        yb[(row0 + j) * r..(row0 + j + 1) * r].fill(0.0);
                        let tl = t.len();
                        t[tl - n + j] = 0.0;
                    }
                }
            }
        }
        Ok(Observations {
            n,
            rank: r,
            yb,
            tau: t,
        })
    }

    /// Appends another run's observations (same arm and base set).
    pub fn append(&mut self, other: &Observations) {
        assert_eq!(
            (self.n, self.rank),
            (other.n, other.rank),
            "observations of another arm"
        );
        self.yb.extend_from_slice(&other.yb);
        self.tau.extend_from_slice(&other.tau);
    }

    /// Number of rows (samples × n).
    pub fn rows(&self) -> usize {
        self.tau.len()
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.n
    }

    /// The stacked base regressor (`rows × rank`, row-major).
    pub fn regressor(&self) -> &[f64] {
        &self.yb
    }

    /// The torques (`rows`; joint k mod n).
    pub fn torques(&self) -> &[f64] {
        &self.tau
    }

    /// `Y_b π_base` for every row.
    pub fn predict(&self, base: &[f64]) -> Vec<f64> {
        assert_eq!(base.len(), self.rank, "base parameter count");
        self.yb
            .chunks_exact(self.rank)
            .map(|row| row.iter().zip(base).map(|(a, b)| a * b).sum())
            .collect()
    }

    /// RMS of the torque per joint, and of `predict(base) − τ` per joint.
    pub fn rms_torque_and_error(&self, base: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let pred = self.predict(base);
        let n = self.n;
        let count = (self.rows() / n).max(1) as f64;
        let mut torque = vec![0.0; n];
        let mut error = vec![0.0; n];
        for (k, (p, t)) in pred.iter().zip(&self.tau).enumerate() {
            torque[k % n] += t * t;
            error[k % n] += (p - t).powi(2);
        }
        let root = |v: Vec<f64>| v.into_iter().map(|s| (s / count).sqrt()).collect();
        (root(torque), root(error))
    }
}

/// A weighted least-squares estimate of the base parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct Estimate {
    /// The base parameters' names.
    pub names: Vec<String>,
    /// The estimates.
    pub values: Vec<f64>,
    /// Their standard deviations.
    pub sigma: Vec<f64>,
    /// Residual standard deviation per joint of the first (ordinary) fit,
    /// whose inverses weight the second [N·m or N].
    pub joint_sigma: Vec<f64>,
    /// Residual RMS per joint of the weighted fit [N·m or N].
    pub residual_rms: Vec<f64>,
    /// Condition number of the weighted base regressor with unit-norm
    /// columns (so that it measures the excitation, not the units).
    pub condition: f64,
    /// Rows fitted.
    pub rows: usize,
    /// The information matrix's factor R/σ_w (rank × rank, row-major,
    /// upper triangular): ‖R/σ_w (b − values)‖² is the χ² of base
    /// parameters b against this estimate.
    pub sqrt_information: Vec<f64>,
}

impl Estimate {
    /// Relative standard deviations, 100 σ / |estimate| [%] (infinite for
    /// an estimate of exactly zero).
    pub fn sigma_percent(&self) -> Vec<f64> {
        self.values
            .iter()
            .zip(&self.sigma)
            .map(|(v, s)| {
                if *v == 0.0 {
                    f64::INFINITY
                } else {
                    100.0 * s / v.abs()
                }
            })
            .collect()
    }
}

/// Least squares `min ‖A x − b‖` for `A` rows × cols (row-major) by
/// Householder QR: the solution and the `cols × cols` factor R.
fn solve(a: &[f64], rows: usize, cols: usize, b: &[f64]) -> (Vec<f64>, Mat<f64>) {
    let m = Mat::<f64>::from_fn(rows, cols, |r, c| a[r * cols + c]);
    let rhs = Mat::<f64>::from_fn(rows, 1, |r, _| b[r]);
    let qr = m.qr();
    let x = qr.solve_lstsq(&rhs);
    let r = qr.thin_R().to_owned();
    ((0..cols).map(|k| x[(k, 0)]).collect(), r)
}

/// Diagonal of `(RᵀR)⁻¹ = R⁻¹ R⁻ᵀ` for upper-triangular R.
fn inverse_gram_diagonal(r: &Mat<f64>) -> Vec<f64> {
    let c = r.ncols();
    // R⁻¹ column by column by back substitution.
    let mut inv = vec![0.0; c * c];
    for col in 0..c {
        for i in (0..=col).rev() {
            let mut s = if i == col { 1.0 } else { 0.0 };
            for k in i + 1..=col {
                s -= r[(i, k)] * inv[k * c + col];
            }
            inv[i * c + col] = s / r[(i, i)];
        }
    }
    (0..c)
        .map(|i| (i..c).map(|k| inv[i * c + k].powi(2)).sum())
        .collect()
}

/// Weighted least squares on `obs` (Khalil & Dombre 2002, §12.4): an
/// ordinary fit gives each joint's residual variance `σ_j² = ‖ρ_j‖² /
/// (N − r/n)`; the rows of joint j are then weighted by `1/σ_j` and fitted
/// again, and the covariance of the estimate is `σ_w² (Y_wᵀ Y_w)⁻¹`.
///
/// Refuses, naming them, base parameters the data do not excite, and too
/// few rows.
pub fn weighted_least_squares(
    obs: &Observations,
    names: &[String],
) -> Result<Estimate, IdentifyError> {
    let (n, r, rows) = (obs.n, obs.rank, obs.rows());
    assert_eq!(names.len(), r, "one name per base parameter");
    if rows < r + n {
        return Err(IdentifyError::Input(format!(
            "{} samples of {n} joints cannot identify {r} base parameters: record longer runs",
            rows / n.max(1)
        )));
    }
    check_finite("regressor", &obs.yb, r * n)?;
    check_finite("tau", &obs.tau, n)?;
    let missing = unexcited(&obs.yb, rows, names);
    if !missing.is_empty() {
        return Err(IdentifyError::Unexcited {
            identified: r - missing.len(),
            total: r,
            names: missing,
        });
    }
    let per_joint = |x: &[f64], a: &[f64], b: &[f64]| {
        let mut ss = vec![0.0; n];
        for (k, (row, t)) in a.chunks_exact(r).zip(b).enumerate() {
            let p: f64 = row.iter().zip(x).map(|(u, v)| u * v).sum();
            ss[k % n] += (p - t).powi(2);
        }
        ss
    };
    let (x0, _) = solve(&obs.yb, rows, r, &obs.tau);
    let samples = (rows / n) as f64;
    let dof = (samples - r as f64 / n as f64).max(1.0);
    let (rms_tau, _) = obs.rms_torque_and_error(&x0);
    let joint_sigma: Vec<f64> = per_joint(&x0, &obs.yb, &obs.tau)
        .iter()
        .zip(&rms_tau)
        // A floor for noise-free data: rounding, not a weight of infinity.
        .map(|(s, t)| (s / dof).sqrt().max(1e-14 * t.max(1.0)))
        .collect();
    let mut yw = obs.yb.clone();
    let mut tw = obs.tau.clone();
    for (k, (row, t)) in yw.chunks_exact_mut(r).zip(tw.iter_mut()).enumerate() {
        let w = 1.0 / joint_sigma[k % n];
        row.iter_mut().for_each(|v| *v *= w);
        *t *= w;
    }
    let (x, rf) = solve(&yw, rows, r, &tw);
    let weighted_ss: f64 = per_joint(&x, &yw, &tw).iter().sum();
    let sigma_w2 = weighted_ss / (rows - r) as f64;
    let sigma = inverse_gram_diagonal(&rf)
        .into_iter()
        .map(|d| (sigma_w2 * d).sqrt())
        .collect();
    let sigma_w = sigma_w2.sqrt().max(f64::MIN_POSITIVE);
    let mut sqrt_information = vec![0.0; r * r];
    for i in 0..r {
        for c in i..r {
            sqrt_information[i * r + c] = rf[(i, c)] / sigma_w;
        }
    }
    let (_, residual_rms) = obs.rms_torque_and_error(&x);
    // The condition number from R with unit-norm columns: R D⁻¹ has the
    // singular values of Y_w D⁻¹.
    let col_norms: Vec<f64> = (0..r)
        .map(|c| (0..=c).map(|i| rf[(i, c)].powi(2)).sum::<f64>().sqrt())
        .collect();
    let scaled = nalgebra::DMatrix::from_fn(r, r, |i, c| rf[(i, c)] / col_norms[c]);
    let sv = scaled.singular_values();
    let condition = sv.max() / sv.min();
    // A joint whose few rows its own terms fit exactly gets the rounding
    // floor as its σ, a weight of 1e14 that swamps the others: the weighted
    // solve is then singular, and NaN must not go out as a model.
    if x.iter().any(|v| !v.is_finite()) || !condition.is_finite() {
        let exact: Vec<String> = joint_sigma
            .iter()
            .zip(&rms_tau)
            .enumerate()
            .filter(|(_, (s, t))| **s <= 1e-14 * t.max(1.0))
            .map(|(k, _)| format!("joint {}", k + 1))
            .collect();
        return Err(IdentifyError::Input(format!(
            "too little excitation: the weighted fit is singular ({} fitted exactly by \
             its own terms, residual at rounding); move every joint, in both directions, \
             with varied accelerations (`puma-mpc excite`), or fit fewer friction terms \
             (--friction)",
            if exact.is_empty() {
                "a joint".to_string()
            } else {
                exact.join(", ")
            }
        )));
    }
    Ok(Estimate {
        names: names.to_vec(),
        values: x,
        sigma,
        joint_sigma,
        residual_rms,
        condition,
        rows,
        sqrt_information,
    })
}

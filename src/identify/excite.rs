//! Excitation trajectories: periodic finite Fourier series per joint
//! (Swevers, Ganseman, Tükel, De Schutter & Van Brussel, 1997),
//!
//! `q_j(t) = q0_j + Σ_l a_jl/(ω l) sin(ω l t) − b_jl/(ω l) cos(ω l t)`,
//!
//! with `ω = 2π f0` and l = 1..L harmonics. A trajectory that starts and
//! ends at rest at a pose has `Σ_l a_jl = 0` (q̇ = 0), `Σ_l l b_jl = 0`
//! (q̈ = 0) and `q0_j` set so that q(0) is the pose; the first harmonic's
//! coefficients are solved from the others so that every choice of the
//! free ones satisfies this.
//!
//! [`design`] optimises the free coefficients for the condition number of
//! the stacked base regressor (or its log-determinant, D-optimal) under
//! joint position, velocity, acceleration and nominal-model torque limits,
//! and [`write_trajectory_csv`] writes the result as the trajectory CSV
//! (`t, q, qd, qdd`) that `simulate` and `run-hw` take as `--ref`.

use std::f64::consts::PI;
use std::io::Write;
use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::base::BaseParameters;
use super::regressor::{FrictionTerms, Regressor};
use super::IdentifyError;
use crate::io::write_atomically;
use crate::robot::{DynamicsOptions, KinematicChain};

/// A periodic Fourier-series trajectory of n joints.
#[derive(Clone, Debug, PartialEq)]
pub struct FourierTrajectory {
    /// Base frequency f0 [Hz]; the period is 1/f0.
    pub base_frequency: f64,
    /// Sine coefficients `a[j][l]` (velocity amplitudes, rad/s).
    pub a: Vec<Vec<f64>>,
    /// Cosine coefficients `b[j][l]`.
    pub b: Vec<Vec<f64>>,
    /// Offsets `q0[j]` [rad].
    pub q0: Vec<f64>,
}

impl FourierTrajectory {
    /// The trajectory at rest at `start` at t = 0 (and every period) with
    /// the free coefficients `free[j] = (a_j2.., b_j2..)` (2(L−1) per
    /// joint); the first harmonic and the offsets are solved.
    pub fn at_rest(
        base_frequency: f64,
        harmonics: usize,
        start: &[f64],
        free: &[Vec<f64>],
    ) -> Self {
        assert!(harmonics >= 2, "at least two harmonics");
        let w = 2.0 * PI * base_frequency;
        let mut a = Vec::with_capacity(start.len());
        let mut b = Vec::with_capacity(start.len());
        let mut q0 = Vec::with_capacity(start.len());
        for (j, &s) in start.iter().enumerate() {
            let f = &free[j];
            assert_eq!(
                f.len(),
                2 * (harmonics - 1),
                "free coefficients of joint {j}"
            );
            let mut aj = vec![0.0; harmonics];
            let mut bj = vec![0.0; harmonics];
            aj[1..].copy_from_slice(&f[..harmonics - 1]);
            bj[1..].copy_from_slice(&f[harmonics - 1..]);
            aj[0] = -aj[1..].iter().sum::<f64>();
            bj[0] = -(1..harmonics).map(|l| (l + 1) as f64 * bj[l]).sum::<f64>();
            let cos_sum: f64 = (0..harmonics).map(|l| bj[l] / (w * (l + 1) as f64)).sum();
            q0.push(s + cos_sum);
            a.push(aj);
            b.push(bj);
        }
        FourierTrajectory {
            base_frequency,
            a,
            b,
            q0,
        }
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.q0.len()
    }

    /// The period 1/f0 [s].
    pub fn period(&self) -> f64 {
        1.0 / self.base_frequency
    }

    /// q, q̇, q̈ at time t into the three slices.
    pub fn eval(&self, t: f64, q: &mut [f64], qd: &mut [f64], qdd: &mut [f64]) {
        let w = 2.0 * PI * self.base_frequency;
        for j in 0..self.dof() {
            let (mut p, mut v, mut acc) = (self.q0[j], 0.0, 0.0);
            for (l, (&a, &b)) in self.a[j].iter().zip(&self.b[j]).enumerate() {
                let wl = w * (l + 1) as f64;
                let (s, c) = (wl * t).sin_cos();
                p += a / wl * s - b / wl * c;
                v += a * c + b * s;
                acc += -a * wl * s + b * wl * c;
            }
            q[j] = p;
            qd[j] = v;
            qdd[j] = acc;
        }
    }
}

impl FourierTrajectory {
    /// The same trajectory with every harmonic coefficient times `s` (so
    /// q − start, q̇ and q̈ scale by `s`; the start pose stays).
    pub fn scaled(&self, s: f64, start: &[f64]) -> Self {
        let mut t = self.clone();
        for (j, &origin) in start.iter().enumerate().take(t.dof()) {
            t.a[j].iter_mut().for_each(|v| *v *= s);
            t.b[j].iter_mut().for_each(|v| *v *= s);
            t.q0[j] = origin + s * (self.q0[j] - origin);
        }
        t
    }
}

/// What the excitation must stay within, per joint (`n` entries each).
#[derive(Clone, Debug, PartialEq)]
pub struct ExcitationLimits {
    /// Lowest angle [rad or m].
    pub q_min: Vec<f64>,
    /// Highest angle.
    pub q_max: Vec<f64>,
    /// Largest |q̇| [rad/s].
    pub qd_max: Vec<f64>,
    /// Largest |q̈| [rad/s²].
    pub qdd_max: Vec<f64>,
    /// Largest |τ| the nominal model predicts [N·m] (infinite: none).
    pub tau_max: Vec<f64>,
}

/// What the optimisation maximises.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Criterion {
    /// Minimise the condition number of the column-normalised stacked base
    /// regressor (the default).
    #[default]
    Condition,
    /// Maximise log det(YᵀY) of the column-normalised stacked base
    /// regressor (D-optimal).
    LogDet,
}

/// An excitation to design.
#[derive(Clone, Debug, PartialEq)]
pub struct ExcitationRequest {
    /// Base frequency f0 [Hz].
    pub base_frequency: f64,
    /// Harmonics L (≥ 2).
    pub harmonics: usize,
    /// Start (and end) pose, at rest.
    pub start: Vec<f64>,
    /// Limits.
    pub limits: ExcitationLimits,
    /// Seed of the random search.
    pub seed: u64,
    /// Trajectories tried (each at its largest feasible amplitude).
    pub evaluations: usize,
    /// The objective.
    pub criterion: Criterion,
    /// Friction terms of the regressor the excitation is designed for.
    pub friction: FrictionTerms,
}

/// A designed excitation.
#[derive(Clone, Debug, PartialEq)]
pub struct Excitation {
    /// The trajectory, at its largest feasible amplitude.
    pub trajectory: FourierTrajectory,
    /// Condition number of the column-normalised stacked base regressor
    /// over one period.
    pub condition: f64,
    /// log det(YᵀY) of the same matrix.
    pub log_det: f64,
    /// The condition number of the first (random, not optimised) candidate,
    /// for comparison.
    pub initial_condition: f64,
    /// Base parameters of the arm.
    pub rank: usize,
    /// Which limit bounds the amplitude: `position`, `velocity`,
    /// `acceleration` or `torque` (joint, 1-based).
    pub binding: (String, usize),
}

/// Samples per period the objective and the limits are checked at.
const SAMPLES_PER_PERIOD: usize = 200;

struct Designer<'a> {
    chain: &'a KinematicChain,
    reg: Regressor,
    base: BaseParameters,
    req: &'a ExcitationRequest,
}

/// (cond, log det) of the column-normalised `rows × r` matrix.
fn conditioning(y: &[f64], rows: usize, r: usize) -> (f64, f64) {
    let norms: Vec<f64> = (0..r)
        .map(|c| (0..rows).map(|k| y[k * r + c].powi(2)).sum::<f64>().sqrt())
        .collect();
    if norms
        .iter()
        .any(|v| v.is_nan() || *v <= 0.0 || !v.is_finite())
    {
        return (f64::INFINITY, f64::NEG_INFINITY);
    }
    let a = faer::Mat::<f64>::from_fn(rows, r, |k, c| y[k * r + c] / norms[c]);
    let rf = a.qr().thin_R().to_owned();
    let m = nalgebra::DMatrix::from_fn(r, r, |i, c| rf[(i, c)]);
    let sv = m.singular_values();
    let (max, min) = (sv.max(), sv.min());
    let log_det = sv.iter().map(|s| 2.0 * s.max(1e-300).ln()).sum();
    (if min > 0.0 { max / min } else { f64::INFINITY }, log_det)
}

impl Designer<'_> {
    fn n(&self) -> usize {
        self.chain.dof()
    }

    /// Samples of one period: (q, q̇, q̈) each samples × n.
    fn sample(&self, tr: &FourierTrajectory) -> [Vec<f64>; 3] {
        let n = self.n();
        let mut out = [
            vec![0.0; SAMPLES_PER_PERIOD * n],
            vec![0.0; SAMPLES_PER_PERIOD * n],
            vec![0.0; SAMPLES_PER_PERIOD * n],
        ];
        let [q, qd, qdd] = &mut out;
        for k in 0..SAMPLES_PER_PERIOD {
            let t = tr.period() * k as f64 / SAMPLES_PER_PERIOD as f64;
            let at = k * n..(k + 1) * n;
            tr.eval(
                t,
                &mut q[at.clone()],
                &mut qd[at.clone()],
                &mut qdd[at.clone()],
            );
        }
        out
    }

    /// The largest scale (≤ 1 of the unit shape's kinematic bound) the
    /// limits allow, and which limit binds.
    fn largest_scale(&self, shape: &FourierTrajectory) -> (f64, (String, usize)) {
        let n = self.n();
        let lim = &self.req.limits;
        let start = &self.req.start;
        let [q, qd, qdd] = self.sample(shape);
        let mut best = (f64::INFINITY, ("position".to_string(), 1));
        let mut bound = |s: f64, what: &str, j: usize| {
            if s < best.0 {
                best = (s, (what.to_string(), j + 1));
            }
        };
        for k in 0..SAMPLES_PER_PERIOD {
            for j in 0..n {
                let d = q[k * n + j] - start[j];
                if d > 0.0 {
                    bound((lim.q_max[j] - start[j]) / d, "position", j);
                } else if d < 0.0 {
                    bound((lim.q_min[j] - start[j]) / d, "position", j);
                }
                let v = qd[k * n + j].abs();
                if v > 0.0 {
                    bound(lim.qd_max[j] / v, "velocity", j);
                }
                let a = qdd[k * n + j].abs();
                if a > 0.0 {
                    bound(lim.qdd_max[j] / a, "acceleration", j);
                }
            }
        }
        let kinematic = best.0;
        // The torque is not linear in the scale (gravity moves with q):
        // bisection on the largest scale whose torques are all within.
        let torque_ok = |s: f64| -> Result<(), usize> {
            let tr = shape.scaled(s, start);
            let [q, qd, qdd] = self.sample(&tr);
            let mut tau = vec![0.0; n];
            for k in 0..SAMPLES_PER_PERIOD {
                let at = k * n..(k + 1) * n;
                self.chain.rne_into(
                    &q[at.clone()],
                    &qd[at.clone()],
                    &qdd[at],
                    &DynamicsOptions::full(),
                    &mut tau,
                );
                if let Some(j) = (0..n).find(|&j| tau[j].abs() > lim.tau_max[j]) {
                    return Err(j);
                }
            }
            Ok(())
        };
        match torque_ok(kinematic) {
            Ok(()) => best,
            Err(j) => {
                let (mut lo, mut hi) = (0.0, kinematic);
                for _ in 0..30 {
                    let mid = 0.5 * (lo + hi);
                    if torque_ok(mid).is_ok() {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                (lo, ("torque".to_string(), j + 1))
            }
        }
    }

    /// The objective (smaller is better) of the free coefficients, at
    /// their largest feasible scale, with that trajectory.
    fn evaluate(&self, free: &[Vec<f64>]) -> (f64, f64, f64, FourierTrajectory, (String, usize)) {
        let req = self.req;
        let shape = FourierTrajectory::at_rest(req.base_frequency, req.harmonics, &req.start, free);
        let (s, binding) = self.largest_scale(&shape);
        let tr = shape.scaled(s, &req.start);
        if s.is_nan() || s <= 0.0 || !s.is_finite() {
            return (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, tr, binding);
        }
        let [q, qd, qdd] = self.sample(&tr);
        let (n, p, r) = (self.n(), self.reg.columns(), self.base.rank());
        let mut y = vec![0.0; n * p];
        let mut yb = vec![0.0; SAMPLES_PER_PERIOD * n * r];
        for k in 0..SAMPLES_PER_PERIOD {
            let at = k * n..(k + 1) * n;
            self.reg
                .rows_into(&q[at.clone()], &qd[at.clone()], &qdd[at], &mut y);
            self.base
                .select_columns(&y, n, &mut yb[k * n * r..(k + 1) * n * r]);
        }
        let (cond, log_det) = conditioning(&yb, SAMPLES_PER_PERIOD * n, r);
        let cost = match req.criterion {
            Criterion::Condition => cond,
            Criterion::LogDet => -log_det,
        };
        (cost, cond, log_det, tr, binding)
    }
}

fn check_request(chain: &KinematicChain, req: &ExcitationRequest) -> Result<(), IdentifyError> {
    let n = chain.dof();
    let bad = |m: String| Err(IdentifyError::Input(m));
    if !(req.base_frequency.is_finite() && req.base_frequency > 0.0) {
        return bad(format!(
            "--base-frequency {}: must be a positive number of Hz",
            req.base_frequency
        ));
    }
    if req.harmonics < 2 {
        return bad(format!(
            "--harmonics {}: at least 2 (the first harmonic is solved from the others so that              the trajectory starts and ends at rest)",
            req.harmonics
        ));
    }
    if req.start.len() != n {
        return bad(format!(
            "--start has {} angles; the arm ({}) has {n} joints",
            req.start.len(),
            chain.name
        ));
    }
    let l = &req.limits;
    for j in 0..n {
        let s = req.start[j];
        if !s.is_finite() || s < l.q_min[j] || s > l.q_max[j] {
            return bad(format!(
                "infeasible excitation: the start pose's joint {} at {s} is outside its excitation                  range [{}, {}] (the joint limits less a margin): choose another --start",
                j + 1,
                l.q_min[j],
                l.q_max[j]
            ));
        }
        for (what, v) in [("velocity", l.qd_max[j]), ("acceleration", l.qdd_max[j])] {
            if v.is_nan() || v <= 0.0 {
                return bad(format!(
                    "infeasible excitation: joint {}'s {what} limit is {v}: it must be > 0",
                    j + 1
                ));
            }
        }
    }
    let mut g = vec![0.0; n];
    chain.gravity_into(&req.start, &mut g);
    if let Some(j) = (0..n).find(|&j| g[j].abs() > l.tau_max[j]) {
        return bad(format!(
            "infeasible excitation: holding the start pose takes {:.4} N·m on joint {}, above its              torque limit {:.4} N·m: choose another --start",
            g[j].abs(),
            j + 1,
            l.tau_max[j]
        ));
    }
    Ok(())
}

/// Designs an excitation of `chain` (its nominal model predicts the
/// torques): a seeded random search of the free Fourier coefficients,
/// then a local (1+1) evolution strategy from the best, each candidate
/// taken at the largest amplitude the limits allow. Refuses, in one line,
/// a request no trajectory can meet (a start outside the limits, a start
/// that cannot even be held, non-positive limits).
pub fn design(
    chain: &KinematicChain,
    req: &ExcitationRequest,
) -> Result<Excitation, IdentifyError> {
    check_request(chain, req)?;
    let reg = Regressor::new(chain, req.friction);
    let base = BaseParameters::of_regressor(&reg, 40 * reg.columns() / reg.dof() + 20, 25);
    let d = Designer {
        chain,
        reg,
        base,
        req,
    };
    let n = chain.dof();
    let free_len = 2 * (req.harmonics - 1);
    let mut rng = ChaCha8Rng::seed_from_u64(req.seed);
    let random = |rng: &mut ChaCha8Rng| -> Vec<Vec<f64>> {
        (0..n)
            .map(|_| (0..free_len).map(|_| rng.gen_range(-1.0..1.0)).collect())
            .collect()
    };
    let budget = req.evaluations.max(2);
    let global = budget / 3;
    let mut best_free = random(&mut rng);
    let mut best = d.evaluate(&best_free);
    let initial_condition = best.1;
    // A stop signal ends the search (the caller says so and exits): a large
    // --evaluations runs for minutes.
    let interrupted = || {
        crate::signals::pending_signal().map(|sig| {
            IdentifyError::Input(format!(
                "interrupted by {}",
                crate::signals::signal_name(sig)
            ))
        })
    };
    for _ in 1..global.max(1) {
        if let Some(e) = interrupted() {
            return Err(e);
        }
        let cand = random(&mut rng);
        let e = d.evaluate(&cand);
        if e.0 < best.0 {
            best = e;
            best_free = cand;
        }
    }
    // (1+1)-ES with the 1/5 success rule on the direction (the amplitude
    // is set by the limits, so only the shape matters).
    let mut sigma = 0.3;
    for _ in global.max(1)..budget {
        if let Some(e) = interrupted() {
            return Err(e);
        }
        let cand: Vec<Vec<f64>> = best_free
            .iter()
            .map(|row| {
                row.iter()
                    .map(|v| v + sigma * rng.sample::<f64, _>(rand_distr::StandardNormal))
                    .collect()
            })
            .collect();
        let e = d.evaluate(&cand);
        if e.0 < best.0 {
            best = e;
            best_free = cand;
            sigma *= 1.5;
        } else {
            sigma *= 0.9;
        }
        sigma = sigma.clamp(1e-3, 1.0);
    }
    let (cost, condition, log_det, trajectory, binding) = best;
    if !cost.is_finite() {
        return Err(IdentifyError::Input(
            "infeasible excitation: no trajectory tried moves the arm within its limits and              excites every base parameter (widen the limits, or choose another --start)"
                .into(),
        ));
    }
    Ok(Excitation {
        trajectory,
        condition,
        log_det,
        initial_condition,
        rank: d.base.rank(),
        binding,
    })
}

/// Writes `tr` from t = 0 to `duration` every `step` seconds as a
/// trajectory CSV: `t,q1..qn,qd1..qdn,qdd1..qddn` (what `simulate --ref`
/// and `run-hw --ref` read), floats in shortest round-trip form.
pub fn write_trajectory_csv(
    path: &Path,
    tr: &FourierTrajectory,
    duration: f64,
    step: f64,
) -> Result<(), IdentifyError> {
    let n = tr.dof();
    let rows = (duration / step + 1e-9).floor() as usize + 1;
    let mut header = vec!["t".to_string()];
    for p in ["q", "qd", "qdd"] {
        header.extend((1..=n).map(|j| format!("{p}{j}")));
    }
    let (mut q, mut qd, mut qdd) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    write_atomically(path, |w| {
        writeln!(w, "{}", header.join(","))?;
        for k in 0..rows {
            if crate::signals::pending_signal().is_some() {
                // Ends the writing; write_atomically removes the temporary.
                return Err(std::io::ErrorKind::Interrupted.into());
            }
            let t = k as f64 * step;
            tr.eval(t, &mut q, &mut qd, &mut qdd);
            write!(w, "{t}")?;
            for v in q.iter().chain(&qd).chain(&qdd) {
                // Rounding below 1e-15 rad at rest is noise: write zeros.
                let v = if v.abs() < 1e-15 { 0.0 } else { *v };
                write!(w, ",{v}")?;
            }
            writeln!(w)?;
        }
        Ok(())
    })
    .map_err(|e| IdentifyError::Input(e.to_string()))
}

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

use std::f64::consts::PI;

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

#[cfg(test)]
mod tests {
    use super::*;

    /// At rest at the start pose at t = 0 and after a period, and q̇, q̈
    /// are q's derivatives (central differences at 1e-5 s agree to 1e-6).
    #[test]
    fn starts_and_ends_at_rest_and_differentiates() {
        let free = vec![
            vec![0.3, -0.2, 0.1, 0.4, -0.1, 0.2],
            vec![-0.5, 0.1, 0.2, 0.0, 0.3, -0.2],
        ];
        let tr = FourierTrajectory::at_rest(0.2, 4, &[0.1, -0.7], &free);
        let (mut q, mut qd, mut qdd) = ([0.0; 2], [0.0; 2], [0.0; 2]);
        for t in [0.0, tr.period()] {
            tr.eval(t, &mut q, &mut qd, &mut qdd);
            assert!((q[0] - 0.1).abs() < 1e-12 && (q[1] + 0.7).abs() < 1e-12);
            assert!(qd.iter().chain(&qdd).all(|v| v.abs() < 1e-12));
        }
        let h = 1e-5;
        let (mut qm, mut qp) = ([0.0; 2], [0.0; 2]);
        let (mut d, mut dd) = ([0.0; 2], [0.0; 2]);
        tr.eval(1.3 - h, &mut qm, &mut d, &mut dd);
        tr.eval(1.3 + h, &mut qp, &mut d, &mut dd);
        tr.eval(1.3, &mut q, &mut qd, &mut qdd);
        for j in 0..2 {
            assert!(((qp[j] - qm[j]) / (2.0 * h) - qd[j]).abs() < 1e-6);
            assert!(((qp[j] - 2.0 * q[j] + qm[j]) / (h * h) - qdd[j]).abs() < 1e-3);
        }
    }
}

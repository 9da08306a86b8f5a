//! A given joint trajectory (q, q̇, q̈ at knot times), interpolated to any time.
//!
//! Cubic (the default): on each interval q is the cubic Hermite polynomial of
//! (q, q̇) at both knots, q̇ the cubic Hermite polynomial of (q̇, q̈), and q̈ is
//! linear. This reproduces any cubic q(t) exactly and uses the file's own
//! derivatives rather than differentiating positions. Linear: each column
//! separately. Before the first knot the first row holds; after the last the
//! last position holds at rest.

use super::settings::Interpolation;
use super::RefPoint;
use crate::robot::JointVector;

/// Knots of a given trajectory.
#[derive(Clone, Debug)]
pub struct TrajectoryTable {
    times: Vec<f64>,
    points: Vec<RefPoint>,
    interpolation: Interpolation,
}

impl TrajectoryTable {
    /// `times` strictly increasing, at least two knots (the CSV reader checks).
    pub fn new(times: Vec<f64>, points: Vec<RefPoint>, interpolation: Interpolation) -> Self {
        TrajectoryTable {
            times,
            points,
            interpolation,
        }
    }

    /// The knot times.
    pub fn times(&self) -> &[f64] {
        &self.times
    }

    /// The reference at time t.
    pub fn eval(&self, t: f64) -> RefPoint {
        let n = self.times.len();
        if t <= self.times[0] {
            return self.points[0];
        }
        if t >= self.times[n - 1] {
            // Held at rest after the end.
            let last = &self.points[n - 1];
            return RefPoint {
                q: last.q,
                qd: if t == self.times[n - 1] {
                    last.qd
                } else {
                    JointVector::zeros(last.q.len())
                },
                qdd: if t == self.times[n - 1] {
                    last.qdd
                } else {
                    JointVector::zeros(last.q.len())
                },
            };
        }
        let i = self.times.partition_point(|&ti| ti <= t) - 1;
        let (t0, t1) = (self.times[i], self.times[i + 1]);
        let (a, b) = (&self.points[i], &self.points[i + 1]);
        let dt = t1 - t0;
        let s = (t - t0) / dt;
        match self.interpolation {
            Interpolation::Linear => RefPoint {
                q: a.q + (b.q - a.q) * s,
                qd: a.qd + (b.qd - a.qd) * s,
                qdd: a.qdd + (b.qdd - a.qdd) * s,
            },
            Interpolation::Cubic => {
                let (s2, s3) = (s * s, s * s * s);
                let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
                let h10 = s3 - 2.0 * s2 + s;
                let h01 = -2.0 * s3 + 3.0 * s2;
                let h11 = s3 - s2;
                RefPoint {
                    q: a.q * h00 + a.qd * (h10 * dt) + b.q * h01 + b.qd * (h11 * dt),
                    qd: a.qd * h00 + a.qdd * (h10 * dt) + b.qd * h01 + b.qdd * (h11 * dt),
                    qdd: a.qdd + (b.qdd - a.qdd) * s,
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::JointVector;

    /// q(t) = c0 + c1 t + c2 t² + c3 t³ per joint.
    fn cubic(t: f64, j: usize) -> (f64, f64, f64) {
        let c = [0.1 * j as f64, -0.3, 0.7, 0.05 * (j as f64 - 2.0)];
        (
            c[0] + c[1] * t + c[2] * t * t + c[3] * t * t * t,
            c[1] + 2.0 * c[2] * t + 3.0 * c[3] * t * t,
            2.0 * c[2] + 6.0 * c[3] * t,
        )
    }

    fn table(times: &[f64], interpolation: Interpolation) -> TrajectoryTable {
        let points = times
            .iter()
            .map(|&t| {
                let mut p = RefPoint::zeros(6);
                for j in 0..6 {
                    let (q, qd, qdd) = cubic(t, j);
                    p.q[j] = q;
                    p.qd[j] = qd;
                    p.qdd[j] = qdd;
                }
                p
            })
            .collect();
        TrajectoryTable::new(times.to_vec(), points, interpolation)
    }

    #[test]
    fn cubic_hermite_reproduces_a_cubic_exactly() {
        let tab = table(&[0.0, 0.3, 1.0, 1.7, 2.0], Interpolation::Cubic);
        for i in 0..=200 {
            let t = i as f64 * 0.01;
            let p = tab.eval(t);
            for j in 0..6 {
                let (q, qd, qdd) = cubic(t, j);
                // Exact in exact arithmetic; rounding of O(10) operations on
                // O(1) numbers.
                assert!((p.q[j] - q).abs() < 1e-13, "t={t}");
                assert!((p.qd[j] - qd).abs() < 1e-13);
                assert!((p.qdd[j] - qdd).abs() < 1e-13);
            }
        }
    }

    #[test]
    fn linear_interpolates_midpoints_and_hits_knots() {
        let tab = table(&[0.0, 1.0, 2.0], Interpolation::Linear);
        let p = tab.eval(0.5);
        let (q0, _, _) = cubic(0.0, 1);
        let (q1, _, _) = cubic(1.0, 1);
        assert!((p.q[1] - 0.5 * (q0 + q1)).abs() < 1e-15);
        let p = tab.eval(1.0);
        assert_eq!(p.q[1], q1);
    }

    #[test]
    fn holds_at_rest_after_the_end() {
        let tab = table(&[0.0, 1.0], Interpolation::Cubic);
        let p = tab.eval(3.0);
        assert_eq!(p.q[2], cubic(1.0, 2).0);
        assert_eq!(p.qd, JointVector::zeros(6));
        assert_eq!(p.qdd, JointVector::zeros(6));
    }
}

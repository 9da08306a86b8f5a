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

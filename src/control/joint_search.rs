//! The exact most-violated-row search of the MPC's row groups, joint by
//! joint, behind [`MpcRhs`](super::MpcRhs)'s
//! [`ConstraintRhs::most_violated`](crate::qp::ConstraintRhs::most_violated).
//!
//! The two groups of a block and joint bound one sequence from both sides:
//! the u groups bound the running sum of the joint's moves, the Δu groups the
//! moves themselves, the z groups the predicted error `z_j(k+i)` (a soft
//! bound's slack enters every row of its group alike). So the most violated
//! row of the upper group is where the sequence is largest, that of the lower
//! group where it is smallest, and one pass finds both ([`Extremes`]). The
//! solver asks for all groups of a part in one call
//! ([`ConstraintRhs::most_violated_in`](crate::qp::ConstraintRhs::most_violated_in)),
//! during which θ is fixed, so a joint's six groups share two searches
//! ([`CallExtremes`]).
//!
//! The predicted error ([`PredictedErrorSearch`]): after the m-th move Δu = 0,
//! so `z_j(k+i) = (Ψx)_i + (Θθ)_i` is a quadratic polynomial in the step
//! index i for i ≥ m (a double integrator with held input). Rows i < m are
//! evaluated one by one. On the tail, the quadratic's Newton coefficients are
//! three dot products with coefficient rows formed at construction; its
//! largest and smallest values over the tail's integers are at an end or next
//! to the vertex ([`TailNodes::extreme_positions`]), and only the two rows
//! found are evaluated. A joint costs m + 4 row evaluations of m + 3
//! multiply-adds for both bounds, independent of p: at p = 1500 the 2·6·1500
//! output rows are never all evaluated.
//!
//! Nothing here assumes the model: the quadratic tail is checked on the built
//! rows at construction ([`is_quadratic_tail`]); a joint that fails the check
//! gets no search and the solver scans its output groups.

use crate::qp::row_search::{is_quadratic_tail, TailNodes};
use crate::robot::MAX_JOINTS;

/// Relative size of the third differences of the row coefficients below
/// which the tail counts as quadratic. Θ and Ψ come out of recursions whose
/// rounding is ~1e-16 relative per step; 1e-9 leaves room for p in the
/// thousands while any genuinely non-quadratic model (damping, say) is far
/// above it.
pub const QUADRATIC_TAIL_TOL: f64 = 1e-9;

/// Largest accepted deviation of the tail's rows from their fitted
/// quadratic, relative to the rows' size (`max_t ‖row_t − Q_t‖₁` against
/// `max_t ‖row_t‖₁`). The third-difference check bounds the rows' cubic
/// part only locally; over a tail of 1500 steps a cubic term too small for
/// it (5e-9 against a curvature of 1e-4) moves the maximum by 14 rows. The
/// fit is measured instead, as the active-set solver's tail scan measures
/// its own: with it at most 1e-10, the row the search picks is within
/// 2e-10·‖row‖₁·‖(θ, x)‖∞ of the most violated one, far inside the QP's
/// tolerance; a worse fit gets no search, and the solver scans.
const QUADRATIC_TAIL_MAX_DEVIATION: f64 = 1e-10;

/// The most columns of θ or x a searched joint's rows may touch (the gather
/// buffer lives on the stack); a joint touching more gets no search. The
/// MPC's output rows touch m columns of θ and 3 of x.
const MAX_GATHER: usize = 32;
const MAX_GATHER_X: usize = 8;
const MAX_WIDTH: usize = MAX_GATHER + MAX_GATHER_X;

/// The largest and the smallest value of a sequence, with their positions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Extremes {
    /// Position and value of the largest.
    pub max: (usize, f64),
    /// Position and value of the smallest.
    pub min: (usize, f64),
}

impl Extremes {
    fn first(t: usize, v: f64) -> Self {
        Extremes {
            max: (t, v),
            min: (t, v),
        }
    }

    /// Takes the value `v` at position `t`, positions in increasing order
    /// (ties keep the earlier). A NaN never compares, so it is not taken
    /// here: callers note it and finish with [`Extremes::poisoned`].
    #[inline(always)]
    fn consider(&mut self, t: usize, v: f64) {
        if v > self.max.1 {
            self.max = (t, v);
        }
        if v < self.min.1 {
            self.min = (t, v);
        }
    }

    /// The largest (`upper`) or the smallest.
    #[inline]
    pub fn end(&self, upper: bool) -> (usize, f64) {
        if upper {
            self.max
        } else {
            self.min
        }
    }

    /// Both ends at position `t` with value NaN: NaN data must not pass as
    /// a satisfied row.
    fn poisoned(t: usize) -> Self {
        Extremes::first(t, f64::NAN)
    }
}

/// The extremes of a joint's input sequences over its m moves
/// `θ[nt + joint]`: of the running sum `Σ_{l≤t} Δu_l` (the u rows) and of the
/// moves themselves (the Δu rows). `None` when m = 0.
fn input_extremes(m: usize, n: usize, joint: usize, theta: &[f64]) -> Option<(Extremes, Extremes)> {
    if m == 0 {
        return None;
    }
    let moves = &theta[..n * (m - 1) + joint + 1];
    let first = moves[joint];
    let (mut sum, mut sums, mut each) =
        (first, Extremes::first(0, first), Extremes::first(0, first));
    for t in 1..m {
        let mv = moves[n * t + joint];
        sum += mv;
        sums.consider(t, sum);
        each.consider(t, mv);
    }
    // A NaN move makes every later sum NaN: the sum's end tells for both.
    if sum.is_nan() {
        let t = (0..m)
            .position(|t| moves[n * t + joint].is_nan())
            .unwrap_or(0);
        return Some((Extremes::poisoned(t), Extremes::poisoned(t)));
    }
    Some((sums, each))
}

/// The exact search for the extremes of one joint's predicted error over the
/// horizon (see the module documentation).
#[derive(Clone, Debug)]
pub struct PredictedErrorSearch {
    /// Rows `0..direct` are evaluated one by one: the head before the
    /// quadratic tail, or every row when the tail is too short to search.
    direct: usize,
    nodes: Option<TailNodes>,
    theta_cols: Vec<usize>,
    x_cols: Vec<usize>,
    /// Row-major len × `width`: per row, Θ on `theta_cols`, then Ψ on
    /// `x_cols`, then zeros up to a multiple of 4, so that a row is one dot
    /// product in whole chunks of four.
    coef: Vec<f64>,
    width: usize,
    /// Three rows of `width`: their dot products with the gathered (θ, x)
    /// are the tail's Newton coefficients `(z(a), d1, d2)`.
    newton: Vec<f64>,
}

impl PredictedErrorSearch {
    /// The search for the `len` rows `z(t) = Σ_c theta(t, c) θ_c + Σ_c psi(t, c) x_c`
    /// whose tail from position `m − 1` (step m) is quadratic in t; `None`
    /// when it is not, or when the rows touch more columns than the gather
    /// buffer holds.
    pub fn new(
        len: usize,
        m: usize,
        n_theta: usize,
        theta: impl Fn(usize, usize) -> f64,
        n_x: usize,
        psi: impl Fn(usize, usize) -> f64,
    ) -> Option<Self> {
        let used = |n: usize, f: &dyn Fn(usize, usize) -> f64| -> Vec<usize> {
            (0..n)
                .filter(|&c| (0..len).any(|t| f(t, c) != 0.0))
                .collect()
        };
        let theta_cols = used(n_theta, &theta);
        let x_cols = used(n_x, &psi);
        if theta_cols.len() > MAX_GATHER || x_cols.len() > MAX_GATHER_X {
            return None;
        }
        let tail_start = m.saturating_sub(1).min(len);
        let quadratic =
            is_quadratic_tail(
                len,
                tail_start,
                theta_cols.len(),
                QUADRATIC_TAIL_TOL,
                |t, k| theta(t, theta_cols[k]),
            ) && is_quadratic_tail(len, tail_start, x_cols.len(), QUADRATIC_TAIL_TOL, |t, k| {
                psi(t, x_cols[k])
            });
        if !quadratic {
            return None;
        }
        let nt = theta_cols.len();
        let width = (nt + x_cols.len()).div_ceil(4) * 4;
        let mut coef = vec![0.0; len * width];
        for (t, row) in coef.chunks_exact_mut(width).enumerate() {
            for (k, &c) in theta_cols.iter().enumerate() {
                row[k] = theta(t, c);
            }
            for (k, &c) in x_cols.iter().enumerate() {
                row[nt + k] = psi(t, c);
            }
        }
        let nodes = TailNodes::of_tail(tail_start, len);
        let mut newton = vec![0.0; 3 * width];
        if let Some(n) = nodes {
            let row = |t: usize| &coef[t * width..(t + 1) * width];
            for k in 0..width {
                let (fa, d1, d2) = n.newton(row(n.a)[k], row(n.b)[k], row(n.c)[k]);
                newton[k] = fa;
                newton[width + k] = d1;
                newton[2 * width + k] = d2;
            }
            let (mut worst, mut size) = (0.0_f64, 0.0_f64);
            for t in n.a..=n.c {
                let (lin, quad) = ((t - n.a) as f64, (t - n.a) as f64 * (t as f64 - n.b as f64));
                let (mut off, mut norm) = (0.0, 0.0);
                for (k, &v) in row(t).iter().enumerate() {
                    let fitted = newton[k] + newton[width + k] * lin + newton[2 * width + k] * quad;
                    off += (v - fitted).abs();
                    norm += v.abs();
                }
                worst = worst.max(off);
                size = size.max(norm);
            }
            if worst.is_nan() || worst > QUADRATIC_TAIL_MAX_DEVIATION * size {
                return None;
            }
        }
        Some(Self {
            direct: if nodes.is_some() { tail_start } else { len },
            nodes,
            theta_cols,
            x_cols,
            coef,
            width,
            newton,
        })
    }

    /// The largest and smallest z over the rows, for θ and the state x.
    /// `None` when there are no rows.
    pub fn extremes(&self, theta: &[f64], x: &[f64]) -> Option<Extremes> {
        // Gather once, so that each row is one contiguous dot product.
        let mut gathered = [0.0; MAX_WIDTH];
        let nt = self.theta_cols.len();
        for (g, &c) in gathered.iter_mut().zip(&self.theta_cols) {
            *g = theta[c];
        }
        for (g, &c) in gathered[nt..].iter_mut().zip(&self.x_cols) {
            *g = x[c];
        }
        let g = &gathered[..self.width];
        let row = |t: usize| dot4(&self.coef[t * self.width..(t + 1) * self.width], g);
        let mut ext: Option<Extremes> = None;
        // Every value taken is a row's z, so a NaN anywhere in θ or x shows
        // in their sum.
        let mut all = 0.0;
        let mut take = |t: usize, z: f64| {
            all += z;
            match ext.as_mut() {
                Some(e) => e.consider(t, z),
                None => ext = Some(Extremes::first(t, z)),
            }
        };
        for t in 0..self.direct {
            take(t, row(t));
        }
        if let Some(nodes) = self.nodes {
            let w = self.width;
            let (fa, d1, d2) = (
                dot4(&self.newton[..w], g),
                dot4(&self.newton[w..2 * w], g),
                dot4(&self.newton[2 * w..], g),
            );
            let (t_max, t_min) = nodes.extreme_positions(fa, d1, d2);
            // Only evaluated rows are reported, in increasing position.
            take(t_max.min(t_min), row(t_max.min(t_min)));
            take(t_max.max(t_min), row(t_max.max(t_min)));
        }
        if all.is_nan() {
            return ext.map(|_| Extremes::poisoned(0));
        }
        ext
    }
}

/// `Σ a_i b_i` over whole chunks of four, with four partial sums: a single
/// running sum is bound by the add latency.
#[inline(always)]
fn dot4(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    for (x, y) in a.chunks_exact(4).zip(b.chunks_exact(4)) {
        acc[0] += x[0] * y[0];
        acc[1] += x[1] * y[1];
        acc[2] += x[2] * y[2];
        acc[3] += x[3] * y[3];
    }
    (acc[0] + acc[2]) + (acc[1] + acc[3])
}

/// The searches of one tuning, per joint: constant, built with the
/// constraints.
#[derive(Clone, Debug)]
pub(super) struct JointSearches {
    m: usize,
    /// Number of joints n (the stride of the moves in θ).
    n: usize,
    /// The predicted-error search of each joint with an output bound and a
    /// quadratic tail.
    output: Vec<Option<PredictedErrorSearch>>,
}

impl JointSearches {
    /// The searches for control horizon `m` and the given output searches,
    /// one per joint.
    pub fn new(m: usize, output: Vec<Option<PredictedErrorSearch>>) -> Self {
        JointSearches {
            m,
            n: output.len(),
            output,
        }
    }

    /// The joints whose output rows have a search (the others are scanned).
    pub fn output_searches(&self) -> usize {
        self.output.iter().filter(|s| s.is_some()).count()
    }

    /// `pick` of the extremes of joint `joint`'s running sum of moves and of
    /// its moves (see [`input_extremes`]), found once per call.
    pub fn input_extremes<R>(
        &self,
        call: &mut CallExtremes,
        joint: usize,
        theta: &[f64],
        pick: impl FnOnce(&(Extremes, Extremes)) -> R,
    ) -> Option<R> {
        let slot = call.inputs.get_mut(joint)?;
        if slot.is_none() {
            *slot = Some(input_extremes(self.m, self.n, joint, theta)?);
        }
        slot.as_ref().map(pick)
    }

    /// `pick` of the extremes of joint `joint`'s predicted error, found once
    /// per call; `None` when the joint has no output search (its groups are
    /// scanned).
    pub fn output_extremes<R>(
        &self,
        call: &mut CallExtremes,
        joint: usize,
        theta: &[f64],
        x: &[f64],
        pick: impl FnOnce(&Extremes) -> R,
    ) -> Option<R> {
        let search = self.output.get(joint)?.as_ref()?;
        let slot = call.output.get_mut(joint)?;
        if slot.is_none() {
            *slot = Some(search.extremes(theta, x)?);
        }
        slot.as_ref().map(pick)
    }
}

/// The extremes found during one search call, per joint: θ does not change
/// within a call, so all groups of a joint share one search of each of its
/// sequences, whichever order the solver asks for them in (a per-joint part
/// asks for one joint's groups, a coupled part block by block).
#[derive(Clone, Copy, Debug)]
pub(super) struct CallExtremes {
    inputs: [Option<(Extremes, Extremes)>; MAX_JOINTS],
    output: [Option<Extremes>; MAX_JOINTS],
}

impl CallExtremes {
    /// Nothing found yet.
    pub fn new() -> Self {
        CallExtremes {
            inputs: [None; MAX_JOINTS],
            output: [None; MAX_JOINTS],
        }
    }
}

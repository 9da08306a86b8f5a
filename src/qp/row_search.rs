//! Exact extreme-row search for row groups whose rows, as a function of the
//! row's position t in the group, are a quadratic polynomial in t from some
//! position on.
//!
//! That is the shape of a predictive controller's output rows once the moves
//! stop: with Δu = 0 after the m-th move, a double integrator's predicted
//! error is quadratic in the step index, so its largest and its smallest value
//! over the tail sit at one of the tail's ends or at an integer next to the
//! vertex. A search built on [`TailNodes`] and [`TailNodes::extreme_positions`]
//! finds them from three values (the quadratic's Newton coefficients) instead
//! of the group's whole length, and evaluates only the rows it names, so it
//! finds the rows a scan would (up to rounding and ties).

/// Three nodes `a < b < c` spanning a tail `a..=c`, spread out (ends and
/// middle) so that rounding in the values there is not amplified when the
/// vertex is located.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TailNodes {
    /// First position of the tail.
    pub a: usize,
    /// The middle node.
    pub b: usize,
    /// Last position of the tail.
    pub c: usize,
}

impl TailNodes {
    /// The nodes of the tail `tail_start..len`, or `None` when it has fewer
    /// than seven positions (evaluating them all is as cheap as a search).
    pub fn of_tail(tail_start: usize, len: usize) -> Option<Self> {
        if len < tail_start + 7 {
            return None;
        }
        let (a, c) = (tail_start, len - 1);
        Some(TailNodes {
            a,
            b: a + (c - a) / 2,
            c,
        })
    }

    /// The Newton coefficients `(f(a), d1, d2)` of the quadratic through the
    /// values at the three nodes: `f(t) = f(a) + d1 (t − a) + d2 (t − a)(t − b)`.
    /// Linear in the values, so the same formula turns three coefficient rows
    /// into the rows whose dot products are the coefficients.
    pub fn newton(&self, fa: f64, fb: f64, fc: f64) -> (f64, f64, f64) {
        let (a, b, c) = (self.a as f64, self.b as f64, self.c as f64);
        let d1 = (fb - fa) / (b - a);
        let d2 = ((fc - fb) / (c - b) - d1) / (c - a);
        (fa, d1, d2)
    }

    /// The positions of the largest and of the smallest value over
    /// `t ∈ a..=c` of `f(t) = fa + d1 (t − a) + d2 (t − a)(t − b)`: an end,
    /// or one of the two integers around the vertex when the quadratic bends
    /// that way. Ties go to the lowest position; NaN coefficients give `a`.
    pub fn extreme_positions(&self, fa: f64, d1: f64, d2: f64) -> (usize, usize) {
        let TailNodes { a, b, c } = *self;
        let (af, bf) = (a as f64, b as f64);
        let f = |t: usize| {
            let s = t as f64 - af;
            fa + s * (d1 + d2 * (t as f64 - bf))
        };
        // The ends (f(a) = fa); candidates replace only when strictly better,
        // and are taken in increasing position, so ties keep the lowest.
        let fc = f(c);
        let (mut max, mut max_v) = (a, fa);
        let (mut min, mut min_v) = (a, fa);
        if fc > max_v {
            (max, max_v) = (c, fc);
        }
        if fc < min_v {
            (min, min_v) = (c, fc);
        }
        // f'(t) = d1 + d2 (2t − a − b) = 0: the two integers around the
        // vertex compete on the side the quadratic bends to.
        let vertex = 0.5 * (af + bf) - d1 / (2.0 * d2);
        if vertex > af && vertex < c as f64 {
            let lo = vertex as usize;
            for t in [lo, (lo + 1).min(c)] {
                let v = f(t);
                if d2 < 0.0 && (v > max_v || (v == max_v && t < max)) {
                    (max, max_v) = (t, v);
                }
                if d2 > 0.0 && (v < min_v || (v == min_v && t < min)) {
                    (min, min_v) = (t, v);
                }
            }
        }
        (max, min)
    }
}

/// Whether the rows `coefficient(t, k)`, `k ∈ 0..width`, are quadratic in t
/// on `tail_start..len`: their third differences vanish to `rel_tol` of the
/// largest coefficient of column k. A group is given a quadratic-tail search
/// only after this check, so a model whose tail is not quadratic falls back to
/// scanning rather than to a wrong answer.
pub fn is_quadratic_tail(
    len: usize,
    tail_start: usize,
    width: usize,
    rel_tol: f64,
    coefficient: impl Fn(usize, usize) -> f64,
) -> bool {
    if len < tail_start + 4 {
        return true;
    }
    (0..width).all(|k| {
        let scale = (tail_start..len)
            .map(|t| coefficient(t, k).abs())
            .fold(0.0, f64::max);
        (tail_start..len - 3).all(|t| {
            let d3 = coefficient(t + 3, k) - 3.0 * coefficient(t + 2, k)
                + 3.0 * coefficient(t + 1, k)
                - coefficient(t, k);
            d3.abs() <= rel_tol * scale
        })
    })
}

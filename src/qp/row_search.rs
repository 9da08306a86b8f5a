//! Exact most-violated-row search for row groups whose violation, as a
//! function of the row's position t in the group, is a quadratic polynomial
//! from some position on.
//!
//! That is the shape of a predictive controller's output rows once the moves
//! stop: with Δu = 0 after the m-th move, a double integrator's predicted
//! error is quadratic in the step index, so the largest violation over the
//! tail sits at one of its ends or at the integers next to the vertex. A
//! [`ConstraintRhs::most_violated`](crate::qp::ConstraintRhs::most_violated)
//! built on [`argmax_quadratic_tail`] evaluates O(head + 7) rows instead of
//! the group's whole length, and finds the same row a scan would (up to
//! rounding and ties).

/// The position and value of the largest `violation(t)` over `t ∈ 0..len`,
/// where `violation` is a quadratic polynomial in t on `tail_start..len`
/// (positions before `tail_start` are evaluated one by one). `None` when
/// `len == 0`.
///
/// The quadratic is identified from its values at the tail's two ends and
/// middle (spread out, so rounding in them is not amplified when locating the
/// vertex); only actual evaluations are ever returned, and the integers on
/// both sides of the vertex (±1 more, against rounding in the location) are
/// evaluated, so the answer is exact whenever `violation` is. Ties go to the
/// lowest position.
pub fn argmax_quadratic_tail(
    len: usize,
    tail_start: usize,
    mut violation: impl FnMut(usize) -> f64,
) -> Option<(usize, f64)> {
    let mut best: Option<(usize, f64)> = None;
    // A NaN wins (and stays): NaN data must not pass as a satisfied row.
    let consider = |t: usize, v: f64, best: &mut Option<(usize, f64)>| match *best {
        Some((_, bv)) if bv.is_nan() => {}
        Some((bt, bv)) if !(v.is_nan() || v > bv || (v == bv && t < bt)) => {}
        _ => *best = Some((t, v)),
    };
    let tail_start = tail_start.min(len);
    for t in 0..tail_start {
        let v = violation(t);
        consider(t, v, &mut best);
    }
    if tail_start == len {
        return best;
    }
    let (a, c) = (tail_start, len - 1);
    if c - a < 6 {
        for t in a..=c {
            let v = violation(t);
            consider(t, v, &mut best);
        }
        return best;
    }
    let b = a + (c - a) / 2;
    let (fa, fb, fc) = (violation(a), violation(b), violation(c));
    consider(a, fa, &mut best);
    consider(b, fb, &mut best);
    consider(c, fc, &mut best);
    // Newton form through (a, fa), (b, fb), (c, fc): f(t) = fa + d1 (t − a)
    // + d2 (t − a)(t − b); a maximum inside needs d2 < 0, at
    // f'(t) = d1 + d2 (2t − a − b) = 0.
    let (af, bf, cf) = (a as f64, b as f64, c as f64);
    let d1 = (fb - fa) / (bf - af);
    let d2 = ((fc - fb) / (cf - bf) - d1) / (cf - af);
    if d2 < 0.0 {
        let vertex = 0.5 * (af + bf) - d1 / (2.0 * d2);
        if vertex.is_finite() && vertex > af - 2.0 && vertex < cf + 2.0 {
            let lo = (vertex.floor() as i64 - 1).max(a as i64) as usize;
            let hi = (vertex.ceil() as i64 + 1).min(c as i64) as usize;
            for t in lo..=hi {
                let v = violation(t);
                consider(t, v, &mut best);
            }
        }
    }
    best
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn brute_force(len: usize, f: &dyn Fn(usize) -> f64) -> Option<(usize, f64)> {
        (0..len).fold(None, |best, t| {
            let v = f(t);
            match best {
                Some((_, bv)) if v <= bv => best,
                _ => Some((t, v)),
            }
        })
    }

    #[test]
    fn finds_the_scanned_maximum_of_random_quadratic_tails() {
        let mut rng = ChaCha8Rng::seed_from_u64(42);
        for case in 0..5000 {
            let len = rng.gen_range(0..2000);
            let tail_start = rng.gen_range(0..=len.min(15));
            let head: Vec<f64> = (0..tail_start).map(|_| rng.gen_range(-1.0..1.0)).collect();
            // Vertex anywhere from well before to well after the tail.
            let vertex = rng.gen_range(-100.0..(len as f64 + 100.0));
            let curvature = rng.gen_range(-1e-4..1e-4);
            let offset = rng.gen_range(-1.0..1.0);
            let f = |t: usize| {
                if t < tail_start {
                    head[t]
                } else {
                    let s = t as f64 - vertex;
                    offset + curvature * s * s
                }
            };
            let mut evaluations = 0;
            let found = argmax_quadratic_tail(len, tail_start, |t| {
                evaluations += 1;
                f(t)
            });
            let expect = brute_force(len, &f);
            match (found, expect) {
                (None, None) => {}
                (Some((t, v)), Some((te, ve))) => {
                    assert_eq!(v, ve, "case {case}: value at {t} vs {te}");
                }
                other => panic!("case {case}: {other:?}"),
            }
            assert!(evaluations <= tail_start + 10, "case {case}: {evaluations}");
        }
    }

    #[test]
    fn a_prefix_maximum_and_a_linear_tail_are_found() {
        let f = |t: usize| if t == 2 { 5.0 } else { t as f64 * 1e-3 };
        assert_eq!(argmax_quadratic_tail(1000, 4, f), Some((2, 5.0)));
        let g = |t: usize| -(t as f64);
        assert_eq!(argmax_quadratic_tail(1000, 0, g), Some((0, 0.0)));
        assert_eq!(argmax_quadratic_tail(0, 0, g), None);
        let h = |t: usize| if t == 1 { f64::NAN } else { 1.0 };
        assert!(argmax_quadratic_tail(1000, 3, h).is_some_and(|(t, v)| t == 1 && v.is_nan()));
    }

    #[test]
    fn the_tail_check_accepts_quadratics_and_rejects_a_cubic() {
        let quad = |t: usize, k: usize| (t * t) as f64 * 0.5 + k as f64 * t as f64;
        assert!(is_quadratic_tail(200, 3, 2, 1e-12, quad));
        let cubic = |t: usize, _k: usize| (t * t * t) as f64;
        assert!(!is_quadratic_tail(200, 3, 1, 1e-9, cubic));
        // Only the tail matters.
        let head_cubic = |t: usize, _k: usize| if t < 3 { (t * t * t) as f64 } else { t as f64 };
        assert!(is_quadratic_tail(200, 3, 1, 1e-12, head_cubic));
    }
}

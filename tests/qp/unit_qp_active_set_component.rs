//! The unit tests of `puma_mpc::qp::active_set::component`, moved out of
//! `src/qp/active_set/component.rs` so that `cargo test` compiles the library once.

use puma_mpc::qp::active_set::component::*;
use puma_mpc::qp::active_set::dense::at;
use puma_mpc::qp::active_set::dense::dot;
use puma_mpc::qp::DenseRhs;
use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// One part of `n` variables with identity Hessian and one group of
/// `rows` (row-major, n wide), global rows `0..len`.
fn part(n: usize, rows: Vec<f64>) -> Part {
    let len = rows.len() / n;
    let mut hessian = vec![0.0; n * n];
    for i in 0..n {
        hessian[at(n, i, i)] = 1.0;
    }
    Part::new(
        (0..n).collect(),
        hessian,
        rows,
        (0..len).collect(),
        vec![(0, 0..len)],
    )
    .unwrap()
}

/// Rows of a double integrator's predicted output over `len` steps, as a
/// function of `m` moves (held from step i on) and a slack: piecewise
/// quadratic in t while the moves act, quadratic after the last one.
fn integrator_rows(len: usize, m: usize, noise: f64, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let n = m + 1;
    let mut rows = vec![0.0; len * n];
    for t in 0..len {
        for i in 0..m {
            let s = (t + 1).saturating_sub(i) as f64;
            rows[t * n + i] = 0.5 * 1e-4 * s * s * (1.0 + noise * rng.gen_range(-1.0..1.0));
        }
        rows[t * n + m] = -1.0;
    }
    rows
}

/// The inactive row with the largest exact violation above `tol`, by a
/// plain scan.
fn scanned(p: &Part, omega: &[f64], tol: f64) -> (Option<usize>, f64) {
    let n = p.n;
    let mut best = (None, tol);
    for (r, w) in omega.iter().enumerate() {
        let v = dot(p.data.row(n, r), &p.ws.x) - w;
        if v > best.1 && !p.ws.is_active[r] {
            best = (Some(r), v);
        }
    }
    best
}

#[test]
fn a_quadratic_tail_is_found_where_the_moves_stop_and_not_in_noisy_rows() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let p = part(7, integrator_rows(150, 6, 0.0, &mut rng));
    let tail = p.data.groups[0].tail.as_ref().expect("a tail");
    // Rows t ≥ 5 hold all six moves, so the third differences vanish
    // from the window starting at t = 5 on... the exact start depends
    // on (t + 1 − i)², which is quadratic once t + 1 ≥ m − 1.
    assert!(tail.first <= 6, "tail from {}", tail.first);
    assert!(tail.deviation < 1e-11, "deviation {}", tail.deviation);
    assert_eq!(p.n_quadratic_tails(), 1);
    // Relative noise of 1e-6 on every coefficient: no quadratic tail.
    let noisy = part(7, integrator_rows(150, 6, 1e-6, &mut rng));
    assert_eq!(noisy.n_quadratic_tails(), 0);
    // Short groups are scanned directly.
    let short = part(7, integrator_rows(MIN_TAIL_GROUP - 1, 6, 0.0, &mut rng));
    assert_eq!(short.n_quadratic_tails(), 0);
}

#[test]
fn the_tail_scan_decides_as_the_exact_scan() {
    // Random points and right-hand sides, many rows placed within 1e-10
    // of the tolerance (where the polynomial cannot decide alone) and
    // some rows active: the tail's choice must be a row the exact scan
    // calls violated, within 2·margin of the exact scan's best, and
    // none exactly when the exact scan finds none.
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let tol = 1e-9;
    let (len, m) = (150, 6);
    // Rows off their quadratic by up to 1e-12 relative (accepted as a
    // tail, deviation ~1e-11), so that the polynomial's estimates and
    // the rows' values disagree by ~1e-10 at |x| ~ 50.
    let mut p = part(m + 1, integrator_rows(len, m, 1e-12, &mut rng));
    let deviation = p.data.groups[0].tail.as_ref().unwrap().deviation;
    let row_global: Vec<u32> = (0..len as u32).collect();
    let mut found_some = 0;
    for case in 0..3000 {
        for x in p.ws.x.iter_mut() {
            *x = rng.gen_range(-50.0..50.0);
        }
        let n = p.n;
        let exact: Vec<f64> = (0..len).map(|r| dot(p.data.row(n, r), &p.ws.x)).collect();
        // Every other case without clearly violated rows, so that the
        // decision is left to the rows near the tolerance.
        let modes = if case % 2 == 0 { 0..4 } else { 2..4 };
        let omega: Vec<f64> = exact
            .iter()
            .map(|&v| match rng.gen_range(modes.clone()) {
                // Within the polynomial's error of the tolerance.
                2 => v - tol + rng.gen_range(-1e-10..1e-10),
                0 => v - tol * rng.gen_range(0.0..2.0),
                _ => v + rng.gen_range(0.0..1.0),
            })
            .collect();
        for r in 0..len {
            p.ws.is_active[r] = rng.gen_range(0..10) == 0;
        }
        p.ws.omega_cached.fill(false);
        let (want, want_v) = scanned(&p, &omega, tol);
        let theta = p.ws.x.clone();
        let ws = &mut p.ws;
        let got = ws.most_violated(&p.data, &DenseRhs(&omega), &theta, &row_global, tol);
        let x_max = theta.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        match (got, want) {
            (None, None) => {}
            (Some(c), Some(_)) => {
                found_some += 1;
                let v = exact[c.row] - omega[c.row];
                assert!(v > tol && !p.ws.is_active[c.row], "case {case}");
                assert!(
                    v >= want_v - 2.0 * deviation * x_max,
                    "case {case}: {v} vs {want_v}"
                );
                assert_eq!(c.omega, omega[c.row]);
            }
            (got, want) => panic!("case {case}: tail scan {got:?}, exact scan {want:?}"),
        }
    }
    assert!(found_some > 1000, "{found_some}");
}

//! The unit tests of `puma_mpc::qp::row_search`, moved out of
//! `src/qp/row_search.rs` so that `cargo test` compiles the library once.

use puma_mpc::qp::row_search::*;
use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The positions of the largest and smallest `f(t)` over `a..=c` by a
/// scan, ties to the lowest.
fn scanned(nodes: TailNodes, f: &dyn Fn(usize) -> f64) -> (usize, usize) {
    let (mut max, mut min) = (nodes.a, nodes.a);
    for t in nodes.a..=nodes.c {
        if f(t) > f(max) {
            max = t;
        }
        if f(t) < f(min) {
            min = t;
        }
    }
    (max, min)
}

#[test]
fn finds_the_scanned_extremes_of_random_quadratic_tails() {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    for case in 0..5000 {
        let tail_start = rng.gen_range(0..15);
        let len = rng.gen_range(tail_start..2000);
        let Some(nodes) = TailNodes::of_tail(tail_start, len) else {
            assert!(len < tail_start + 7);
            continue;
        };
        // Vertex anywhere from well before to well after the tail.
        let vertex = rng.gen_range(-100.0..(len as f64 + 100.0));
        let curvature = rng.gen_range(-1e-4..1e-4);
        let offset = rng.gen_range(-1.0..1.0);
        let g = |t: usize| {
            let s = t as f64 - vertex;
            offset + curvature * s * s
        };
        let (fa, d1, d2) = nodes.newton(g(nodes.a), g(nodes.b), g(nodes.c));
        let (max, min) = nodes.extreme_positions(fa, d1, d2);
        let (smax, smin) = scanned(nodes, &g);
        // The Newton form reproduces g to rounding (values up to ~5e2 here),
        // so the rows found attain the scanned extremes to 1e-12.
        assert!(
            (g(max) - g(smax)).abs() <= 1e-12,
            "case {case}: max at {max} vs {smax}"
        );
        assert!(
            (g(min) - g(smin)).abs() <= 1e-12,
            "case {case}: min at {min} vs {smin}"
        );
    }
}

#[test]
fn ends_vertices_ties_and_nan() {
    let nodes = TailNodes::of_tail(4, 1000).unwrap();
    assert_eq!(
        nodes,
        TailNodes {
            a: 4,
            b: 501,
            c: 999
        }
    );
    assert_eq!(TailNodes::of_tail(4, 10), None);
    // Increasing line: max at the end, min at the start.
    let (fa, d1, d2) = nodes.newton(4.0, 501.0, 999.0);
    assert_eq!((d1, d2), (1.0, 0.0));
    assert_eq!(nodes.extreme_positions(fa, d1, d2), (999, 4));
    // Concave with its vertex at 100.25: max at 100, min at the far end.
    let g = |t: usize| -((t as f64 - 100.25).powi(2));
    let (fa, d1, d2) = nodes.newton(g(4), g(501), g(999));
    assert_eq!(nodes.extreme_positions(fa, d1, d2), (100, 999));
    // Constant: both at the first position.
    assert_eq!(nodes.extreme_positions(3.0, 0.0, 0.0), (4, 4));
    assert_eq!(nodes.extreme_positions(f64::NAN, 0.0, 0.0), (4, 4));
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

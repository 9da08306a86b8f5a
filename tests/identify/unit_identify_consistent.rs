//! The unit tests of `puma_mpc::identify::consistent`, moved out of
//! `src/identify/consistent.rs` so that `cargo test` compiles the library once.

use puma_mpc::identify::consistent::*;

/// The projection moves an indefinite pseudo-inertia inside the cone
/// and leaves a body's as it is (to rounding).
#[test]
fn projection_gives_a_body() {
    let p = [2.0, 0.1, -0.05, 0.3, 0.2, 0.01, 0.25, -0.02, 0.03, 0.1];
    let back = projected(&p, 1e-9);
    for (a, b) in p.iter().zip(&back) {
        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
    }
    // Iyy > Ixx + Izz: no body.
    let q = [1.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.5, 0.0, 0.0, 0.1];
    assert!(pseudo_inertia(&q).symmetric_eigenvalues().min() < 0.0);
    let e = pseudo_inertia(&projected(&q, 1e-6)).symmetric_eigenvalues();
    assert!(e.min() > 0.0, "{e:?}");
}

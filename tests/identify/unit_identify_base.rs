//! The unit tests of `puma_mpc::identify::base`, moved out of
//! `src/identify/base.rs` so that `cargo test` compiles the library once.

use puma_mpc::identify::base::*;

#[test]
fn coefficients_read_as_numbers() {
    assert_eq!(coefficient(1.0), "1");
    assert_eq!(coefficient(-0.4318), "0.4318");
    assert_eq!(coefficient(0.1864573), "0.186457");
    assert_eq!(coefficient(1.5e-5), "1.5e-5");
    assert_eq!(coefficient(12345.678), "12345.7");
}

/// Two equal columns and a zero one: one base parameter combines the
/// pair, the zero column has no effect.
#[test]
fn a_repeated_column_folds_into_its_twin() {
    let names: Vec<String> = ["a", "b", "c", "z"].iter().map(|s| s.to_string()).collect();
    // Columns: a, b = 2a, c independent, z = 0.
    let rows = [
        [1.0, 2.0, 0.0, 0.0],
        [2.0, 4.0, 1.0, 0.0],
        [0.5, 1.0, -1.0, 0.0],
    ];
    let y: Vec<f64> = rows.iter().flatten().copied().collect();
    let base = BaseParameters::of_matrix(&y, 3, &names);
    assert_eq!(base.rank(), 2);
    assert_eq!(base.no_effect(), vec!["z"]);
    let pi = [1.0, 10.0, 3.0, 7.0];
    let b = base.from_standard(&pi);
    // Y π = Y_b π_base whichever of a, b leads.
    let yb = |r: &[f64; 4]| -> f64 {
        base.independent()
            .iter()
            .zip(&b)
            .map(|(&c, v)| r[c] * v)
            .sum()
    };
    for r in &rows {
        let full: f64 = r.iter().zip(&pi).map(|(a, b)| a * b).sum();
        assert!((yb(r) - full).abs() < 1e-12);
    }
    let combined = base.names().iter().find(|n| n.contains('a')).unwrap();
    assert!(
        combined == "a + 2 b" || combined == "b + 0.5 a",
        "{combined}"
    );
}

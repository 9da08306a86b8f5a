//! The unit tests of `puma_mpc::experiments::grid`, moved out of
//! `src/experiments/grid.rs` so that `cargo test` compiles the library once.

use puma_mpc::experiments::grid::*;
use std::path::Path;
use toml::Value;

fn grid(text: &str) -> Result<Grid, GridError> {
    Grid::from_str(text, Path::new("g.toml"), Path::new("."))
}

#[test]
fn cartesian_product_in_file_order_last_axis_fastest() {
    let g = grid(
        r#"
        [base.mpc]
        p = 150
        uwt = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
        [[axis]]
        field = "mpc.p"
        values = [50, 150]
        [[axis]]
        field = "mpc.uwt"
        linspace = [10.0, 30.0, 3]
        "#,
    )
    .unwrap();
    assert_eq!(g.len(), 6);
    let p = g.point(4).unwrap();
    // index 4 = (p index 1, uwt index 1)
    assert_eq!(p.values[0], Value::Integer(150));
    assert_eq!(p.values[1], Value::Float(20.0));
    let mpc = p.config["mpc"].as_table().unwrap();
    assert_eq!(mpc["uwt"], Value::Array(vec![Value::Float(20.0); 6]));
    assert_eq!(mpc["p"], Value::Integer(150));
}

#[test]
fn a_grid_without_an_axis_is_refused() {
    // It would otherwise run the base configuration once and call it a
    // search.
    for text in ["[base.mpc]\np = 150\n", ""] {
        let e = grid(text).unwrap_err().to_string();
        assert!(e.contains("no [[axis]] table"), "{e}");
        assert!(!e.contains('\n'), "{e}");
    }
}

#[test]
fn a_huge_axis_or_grid_is_an_error_not_an_allocation() {
    let e = grid("[[axis]]\nfield = \"a.b\"\nlinspace = [0.0, 1.0, 1000000000]\n")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("range of 1000000000 values") && e.contains("at most 100000"),
        "{e}"
    );
    // 10⁹ points from three small axes are fine: points are made one
    // at a time.
    let three = (0..3)
        .map(|i| format!("[[axis]]\nfield = \"a.x{i}\"\nlinspace = [0.0, 1.0, 1000]\n"))
        .collect::<String>();
    assert_eq!(grid(&three).unwrap().len(), 1_000_000_000);
    // More than usize::MAX points cannot be indexed.
    let many = (0..7)
        .map(|i| format!("[[axis]]\nfield = \"a.x{i}\"\nlinspace = [0.0, 1.0, 100000]\n"))
        .collect::<String>();
    let e = grid(&many).unwrap_err().to_string();
    assert!(e.contains("cannot be indexed"), "{e}");
}

#[test]
fn logspace_takes_values_not_exponents_and_hits_the_endpoints() {
    let g = grid("[[axis]]\nfield = \"a.b\"\nlogspace = [6.0, 600.0, 3]\n").unwrap();
    let v: Vec<f64> = g.axes[0]
        .values
        .iter()
        .map(|v| v.as_float().unwrap())
        .collect();
    assert_eq!(v[0], 6.0);
    assert!((v[1] - 60.0).abs() < 1e-12, "{}", v[1]);
    assert!((v[2] - 600.0).abs() < 1e-10);
}

#[test]
fn malformed_grids_name_the_problem() {
    let e = grid("[[axis]]\nfield = \"a\"\nvalues = [1]\nlinspace = [0.0, 1.0, 2]\n").unwrap_err();
    assert!(e.to_string().contains("axis `a`: give exactly one"), "{e}");
    let e = grid("[[axis]]\nfield = \"a\"\nlogspace = [0.0, 1.0, 2]\n").unwrap_err();
    assert!(e.to_string().contains("> 0"), "{e}");
    let e = grid("[objective]\nmetric = \"speed\"\n").unwrap_err();
    assert!(e.to_string().contains("unknown metric `speed`"), "{e}");
    let e = grid("[[axis]]\nfield = \"a\"\nvalues = [1]\ntypo = 3\n").unwrap_err();
    assert!(e.to_string().contains("typo"), "{e}");
    let e = grid("[[axis]]\nfield = \"a\"\nvalues = [1]\n[[axis]]\nfield = \"a\"\nvalues = [2]\n")
        .unwrap_err();
    assert!(e.to_string().contains("twice"), "{e}");
}

#[test]
fn config_key_is_stable_and_distinguishes_points() {
    let g = grid("[[axis]]\nfield = \"x.y\"\nvalues = [1, 2]\n").unwrap();
    let a = config_key(&g.point(0).unwrap().config);
    let b = config_key(&g.point(1).unwrap().config);
    assert_ne!(a, b);
    assert_eq!(a, config_key(&g.point(0).unwrap().config));
    assert_eq!(a.len(), 16);
}

#[test]
fn a_range_or_grid_too_large_for_memory_is_refused_in_one_line() {
    let huge = "[[axis]]\nfield = \"mpc.p\"\nlinspace = [1, 2, 100000000000]\n";
    let e = Grid::from_str(huge, Path::new("g.toml"), Path::new("."))
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        "g.toml: axis `mpc.p`: range of 100000000000 values; an axis takes at most 100000 \
         (it is held in memory and written to grid.toml): use fewer values or several axes"
    );
    // Four axes of 1e5 values: 1e20 points do not fit a usize.
    let axis = |f: &str| format!("[[axis]]\nfield = \"{f}\"\nlinspace = [1, 2, 100000]\n");
    let text: String = ["a.a", "a.b", "a.c", "a.d"]
        .iter()
        .map(|f| axis(f))
        .collect();
    let e = Grid::from_str(&text, Path::new("g.toml"), Path::new("."))
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("g.toml: the axes make more than"), "{e}");
    assert!(!e.contains('\n'));
}

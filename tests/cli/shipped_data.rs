//! The shipped example trajectory is exactly what the library's quintic move
//! produces (so `data/README.md`'s description and command stay true).

use std::path::Path;

use nalgebra::Vector6;
use puma_mpc::io::{read_numeric_table, TableSpec};
use puma_mpc::robot::{QuinticMove, QN, QZ};

#[test]
fn quintic_qz_qn_matches_its_generator() {
    let mut cols = vec!["t".to_string()];
    for p in ["q", "qd", "qdd"] {
        cols.extend((1..=6).map(|j| format!("{p}{j}")));
    }
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/quintic_qz_qn.csv");
    let table = read_numeric_table(&path, &TableSpec::new().required(cols)).unwrap();
    assert_eq!(table.n_rows(), 201);
    assert!(table.passthrough_names().is_empty());
    let motion = QuinticMove {
        start: Vector6::from(QZ),
        end: Vector6::from(QN),
        duration: 2.0,
    };
    for r in 0..table.n_rows() {
        let row = table.row(r);
        assert_eq!(row[0], r as f64 * 0.01);
        let (q, qd, qdd) = motion.sample(row[0]);
        let want: Vec<f64> = q
            .iter()
            .chain(qd.iter())
            .chain(qdd.iter())
            .map(|v| v + 0.0)
            .collect();
        // Written with 17 significant digits: bit-identical on reading back.
        assert_eq!(&row[1..], &want[..], "row {r}");
    }
}

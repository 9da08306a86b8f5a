//! The CSV table reader and writer on their own (the reader is shared by
//! every command that takes a CSV).

use puma_mpc::io::{format_f64, read_numeric_table_from, CsvTableWriter, InputError, TableSpec};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[test]
fn format_matches_c_percent_17g() {
    // Expected strings are C printf("%.17g") output.
    for (x, want) in [
        (3.9999999999999982, "3.9999999999999982"),
        (0.2, "0.20000000000000001"),
        (-1.232296099878163e-15, "-1.232296099878163e-15"),
        (1e-5, "1.0000000000000001e-05"),
        (1e-4, "0.0001"),
        (1e17, "1e+17"),
        (1e16, "10000000000000000"),
        (123456789012345678.0, "1.2345678901234568e+17"),
        (26.63988037835712, "26.63988037835712"),
        (-0.0, "-0"),
        (0.0, "0"),
        (2.0, "2"),
        (f64::MAX, "1.7976931348623157e+308"),
        (5e-324, "4.9406564584124654e-324"),
    ] {
        assert_eq!(format_f64(x), want, "{x:e}");
    }
}

#[test]
fn formatted_numbers_round_trip_bitwise() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for _ in 0..100_000 {
        let x = f64::from_bits(rng.gen::<u64>());
        if !x.is_finite() {
            continue;
        }
        let s = format_f64(x);
        assert_eq!(s.parse::<f64>().unwrap().to_bits(), x.to_bits(), "{s}");
    }
}

#[test]
fn writer_then_reader_round_trips_a_table() {
    let mut buf = Vec::new();
    let mut w = CsvTableWriter::new(&mut buf, &["name", "a", "b"]).unwrap();
    w.write_row(&["x,y"], &[0.1, -3e-300]).unwrap();
    w.write_row(&["plain"], &[1e300, 7.0]).unwrap();
    assert!(w.write_row(&["too", "many"], &[1.0, 2.0]).is_err());
    w.finish().unwrap();
    let spec = TableSpec::new().required(["b", "a"]);
    let t = read_numeric_table_from(buf.as_slice(), "mem", &spec).unwrap();
    assert_eq!(t.column_names(), &["b".to_string(), "a".to_string()]);
    assert_eq!(t.row(0), &[-3e-300, 0.1]);
    assert_eq!(t.row(1), &[7.0, 1e300]);
    assert_eq!(t.passthrough_row(0), &["x,y".to_string()]);
    assert_eq!(t.line(1), 3);
    assert_eq!(t.column("a").unwrap().collect::<Vec<_>>(), vec![0.1, 1e300]);
}

#[test]
fn optional_and_ignored_columns() {
    let spec = TableSpec::new()
        .required(["a"])
        .optional(["b", "c"])
        .ignored(["d"]);
    let t =
        read_numeric_table_from(" c , a ,d,e\n1, 2 ,zz,w\n".as_bytes(), "f.csv", &spec).unwrap();
    assert_eq!(t.column_names(), &["a".to_string(), "c".to_string()]);
    assert!(!t.has_column("b"));
    assert_eq!(t.row(0), &[2.0, 1.0]);
    assert_eq!(t.passthrough_names(), &["e".to_string()]);
    // Ignored columns are not parsed: "zz" is fine.
    assert_eq!(t.passthrough_row(0), &["w".to_string()]);
}

#[test]
fn errors_have_exact_positions_and_one_line_display() {
    let spec = TableSpec::new().required(["x", "y"]);
    let read =
        |text: &str| read_numeric_table_from(text.as_bytes(), "data/x.csv", &spec).unwrap_err();
    let e = read("x,y\n1,2\n\n\r\n3,1e400\n");
    assert_eq!(
        e,
        InputError::at("data/x.csv", 5, "y", "not a finite number")
    );
    assert_eq!(
        e.to_string(),
        "data/x.csv:5: column `y`: not a finite number"
    );
    assert_eq!(
        read("x,y\n1,2\n3\n").to_string(),
        "data/x.csv:3: expected 2 fields (as in the header), found 1"
    );
    assert_eq!(
        read("x\n1\n").to_string(),
        "data/x.csv:1: column `y`: missing column"
    );
    assert_eq!(
        read("x,y\n1,0x10\n").to_string(),
        "data/x.csv:2: column `y`: not a number: `0x10`"
    );
    let e = read_numeric_table_from(&b"x,y\n1,\xff\n"[..], "b.csv", &spec).unwrap_err();
    assert_eq!(e.to_string(), "b.csv:2: not valid UTF-8 text");
    assert_eq!(InputError::in_file("f", "gone").to_string(), "f: gone");
}

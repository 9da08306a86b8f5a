//! The unit tests of `puma_mpc::experiments::study::table`, moved out of
//! `src/experiments/study/table.rs` so that `cargo test` compiles the library once.

use puma_mpc::experiments::study::Table;

#[test]
fn markdown_and_csv_escape_their_separators() {
    let mut t = Table::new("t", "Caption", &["a", "b|c"]);
    t.push(vec!["1, 2".into(), "x|y".into()]);
    t.notes.push("A note.".into());
    assert_eq!(
        t.to_markdown(),
        "## Caption\n\n| a | b\\|c |\n|---|---|\n| 1, 2 | x\\|y |\n\nA note.\n"
    );
    assert_eq!(t.to_csv(), "a,b|c\n\"1, 2\",x|y\n");
}

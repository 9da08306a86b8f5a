//! The unit tests of `puma_mpc::io`, moved out of
//! `src/io/mod.rs` so that `cargo test` compiles the library once.

use puma_mpc::io::printable;

#[test]
fn control_characters_are_escaped_and_the_rest_kept() {
    assert_eq!(printable("q1"), "q1");
    assert_eq!(printable("a\nb\r\t\0é\"'"), "a\\nb\\r\\t\\0é\"'");
    assert!(!printable("x\u{85}y\u{2028}").contains('\n'));
}

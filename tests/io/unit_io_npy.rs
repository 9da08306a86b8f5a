//! The unit tests of `puma_mpc::io::npy`, moved out of
//! `src/io/npy.rs` so that `cargo test` compiles the library once.

use puma_mpc::io::npy::*;

#[test]
fn round_trips_bit_for_bit_and_rejects_a_wrong_shape() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("a.npy");
    let data = [1.0, -0.0, f64::MIN_POSITIVE, 1.0 / 3.0, 1e300, -2.5];
    write_f64(&p, &[2, 3], &data).unwrap();
    let back = read_f64(&p).unwrap();
    assert_eq!(back.shape, vec![2, 3]);
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&back.data), bits(&data));
    // numpy's magic and version 1.0 header
    let bytes = std::fs::read(&p).unwrap();
    assert_eq!(&bytes[..6], b"\x93NUMPY");
    assert!(write_f64(&p, &[4, 2], &data).is_err());
}

//! The unit tests of `puma_mpc::hw::franka::link`, moved out of
//! `src/hw/franka/link.rs` so that `cargo test` compiles the library once.

use puma_mpc::hw::franka::link::*;

#[test]
fn urls_parse_with_and_without_port() {
    let a = parse_franka_url("franka://127.0.0.1").unwrap();
    assert_eq!(a.addr.port(), 1337);
    let a = parse_franka_url("franka://127.0.0.1:1400").unwrap();
    assert_eq!(a.addr.port(), 1400);
    assert!(parse_franka_url("udp://127.0.0.1:1337").is_err());
    assert!(parse_franka_url("franka://").is_err());
    assert!(parse_franka_url("franka://127.0.0.1:0").is_err());
}

#[test]
fn only_loopback_without_the_stop_button_flag() {
    assert!(address_allowed("127.0.0.1".parse().unwrap(), false));
    assert!(address_allowed("127.0.0.2".parse().unwrap(), false));
    assert!(!address_allowed("172.16.0.2".parse().unwrap(), false));
    assert!(address_allowed("172.16.0.2".parse().unwrap(), true));
}

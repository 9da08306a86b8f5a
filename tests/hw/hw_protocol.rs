//! The UDP v1 codec against independent encodings (Python `struct`, see
//! tests/fixtures/protocol/README.md), round trips, and every malformed case.

// The fixture values are written as the Python generator writes them.
#![allow(clippy::approx_constant)]

use puma_mpc::hw::protocol::*;
use puma_mpc::robot::JointVector;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn fixture(name: &str) -> Vec<u8> {
    let text = include_str!("../fixtures/protocol/messages.txt");
    let line = text
        .lines()
        .find(|l| l.split(' ').next() == Some(name))
        .unwrap_or_else(|| panic!("fixture {name} missing"));
    let mut parts = line.split(' ');
    parts.next();
    let len: usize = parts.next().unwrap().parse().unwrap();
    let hex = parts.next().unwrap();
    let bytes: Vec<u8> = (0..hex.len() / 2)
        .map(|i| u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).unwrap())
        .collect();
    assert_eq!(bytes.len(), len);
    bytes
}

fn bits6(v: &[f64]) -> [u64; 6] {
    let v: [f64; 6] = v.try_into().expect("six joints");
    v.map(f64::to_bits)
}

#[test]
fn commands_match_the_independent_encoding() {
    let cases: [(&str, Command); 4] = [
        ("command_hello", Command::hello(6)),
        (
            "command_enable",
            Command {
                flags: FLAG_ENABLE,
                seq: 0x0102030405060708,
                tau: JointVector::from([1.0, -2.5, 3.25e-7, -0.0, 123456.789, -1e300]),
            },
        ),
        ("command_stop", Command::stop(42, 6)),
        (
            "command_enable_stop",
            Command {
                flags: FLAG_ENABLE | FLAG_STOP,
                seq: u64::MAX,
                tau: JointVector::from([0.1, 0.2, 0.3, 0.4, 0.5, 0.6]),
            },
        ),
    ];
    for (name, cmd) in cases {
        let bytes = fixture(name);
        assert_eq!(
            cmd.encode(Version::V1).as_bytes(),
            bytes.as_slice(),
            "{name}"
        );
        let back = Command::decode(&bytes).unwrap();
        assert_eq!(back.flags, cmd.flags, "{name}");
        assert_eq!(back.seq, cmd.seq, "{name}");
        // Bitwise, so -0.0 is told from 0.0.
        assert_eq!(bits6(&back.tau), bits6(&cmd.tau), "{name}");
    }
    let stop = Command::decode(&fixture("command_stop")).unwrap();
    assert!(stop.stop_requested() && !stop.enable());
    let both = Command::decode(&fixture("command_enable_stop")).unwrap();
    assert!(both.stop_requested() && both.enable());
}

#[test]
fn states_match_the_independent_encoding() {
    let nan = f64::NAN;
    let cases: [(&str, State); 4] = [
        (
            "state_first",
            State {
                status: 0,
                seq: 1,
                t: 0.0,
                q: JointVector::from([0.0, 1.5707963267948966, -1.5707963267948966, 0.0, 0.0, 0.0]),
                qd: JointVector::zeros(6),
            },
        ),
        (
            "state_enabled",
            State {
                status: STATUS_ENABLED,
                seq: 1001,
                t: 10.0,
                q: JointVector::from([0.1, -0.2, 0.3, -0.4, 0.5, -0.6]),
                qd: JointVector::from([1e-3, -2e-3, 3e-3, -4e-3, 5e-3, -6e-3]),
            },
        ),
        (
            "state_encoder_only_stopped",
            State {
                status: STATUS_STOPPED | STATUS_WATCHDOG_TRIPPED,
                seq: 7,
                t: 0.06,
                q: JointVector::from([
                    0.0,
                    0.7853981633974483,
                    -3.141592653589793,
                    0.0,
                    0.7853981633974483,
                    0.0,
                ]),
                qd: JointVector::repeat(6, nan),
            },
        ),
        (
            "state_limit_tripped",
            State {
                status: STATUS_LIMIT_TRIPPED,
                seq: 1 << 40,
                t: 1099511627.775,
                q: JointVector::from([2.792526803190927, 0.0, 0.0, 0.0, 0.0, 0.0]),
                qd: JointVector::zeros(6),
            },
        ),
    ];
    for (name, st) in cases {
        let bytes = fixture(name);
        assert_eq!(
            st.encode(Version::V1).as_bytes(),
            bytes.as_slice(),
            "{name}"
        );
        let back = State::decode(&bytes).unwrap();
        assert_eq!(back.status, st.status, "{name}");
        assert_eq!(back.seq, st.seq, "{name}");
        assert_eq!(back.t.to_bits(), st.t.to_bits(), "{name}");
        assert_eq!(bits6(&back.q), bits6(&st.q), "{name}");
        assert_eq!(bits6(&back.qd), bits6(&st.qd), "{name}");
    }
    let eo = State::decode(&fixture("state_encoder_only_stopped")).unwrap();
    assert!(eo.encoder_only() && eo.stopped() && eo.tripped() && !eo.enabled());
    let lim = State::decode(&fixture("state_limit_tripped")).unwrap();
    assert!(lim.tripped() && !lim.stopped() && !lim.encoder_only());
}

#[test]
fn random_messages_round_trip_bit_for_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    for _ in 0..2000 {
        // Random finite doubles over the whole exponent range, not just [0, 1).
        let mut f = || loop {
            let x = f64::from_bits(rng.gen::<u64>());
            if x.is_finite() {
                return x;
            }
        };
        let cmd = Command {
            flags: 0,
            seq: 0,
            tau: JointVector::from_fn(6, |_| f()),
        };
        let st = State {
            status: 0,
            seq: 0,
            t: f(),
            q: JointVector::from_fn(6, |_| f()),
            qd: JointVector::from_fn(6, |_| f()),
        };
        let cmd = Command {
            flags: rng.gen(),
            seq: rng.gen(),
            ..cmd
        };
        let st = State {
            status: rng.gen(),
            seq: rng.gen(),
            ..st
        };
        let c2 = Command::decode(&cmd.encode(Version::V1)).unwrap();
        assert_eq!(
            (c2.flags, c2.seq, bits6(&c2.tau)),
            (cmd.flags, cmd.seq, bits6(&cmd.tau))
        );
        let s2 = State::decode(&st.encode(Version::V1)).unwrap();
        assert_eq!(
            (
                s2.status,
                s2.seq,
                s2.t.to_bits(),
                bits6(&s2.q),
                bits6(&s2.qd)
            ),
            (
                st.status,
                st.seq,
                st.t.to_bits(),
                bits6(&st.q),
                bits6(&st.qd)
            )
        );
    }
}

#[test]
fn every_wrong_length_is_reported_as_such() {
    let cmd = fixture("command_enable");
    let st = fixture("state_enabled");
    for len in 0..=256 {
        let mut buf = vec![0u8; len];
        // Keep a right magic where it fits, so only the length is wrong
        // (the command's here, the state's in `sbuf`: the codec checks the
        // magic before the size, which depends on the version).
        for (i, b) in buf.iter_mut().take(4).enumerate() {
            *b = COMMAND_MAGIC[i];
        }
        let mut sbuf = vec![0u8; len];
        for (i, b) in sbuf.iter_mut().take(4).enumerate() {
            *b = STATE_MAGIC[i];
        }
        if len != COMMAND_LEN {
            assert_eq!(
                Command::decode(&buf),
                Err(DecodeError::WrongSize {
                    expected: 64,
                    got: len
                })
            );
            assert_eq!(
                Command::decode_frame(&buf),
                Err(DecodeError::WrongSize {
                    expected: 64,
                    got: len
                })
            );
        }
        if len != STATE_LEN {
            assert_eq!(
                State::decode(&sbuf),
                Err(DecodeError::WrongSize {
                    expected: 120,
                    got: len
                })
            );
        }
    }
    // A truncated or extended real message is still the wrong size.
    assert!(matches!(
        Command::decode(&cmd[..63]),
        Err(DecodeError::WrongSize { got: 63, .. })
    ));
    let mut long = st.clone();
    long.push(0);
    assert!(matches!(
        State::decode(&long),
        Err(DecodeError::WrongSize { got: 121, .. })
    ));
    // A State is not a Command and vice versa, even by size.
    assert!(matches!(
        Command::decode(&st),
        Err(DecodeError::WrongSize { got: 120, .. })
    ));
    assert!(matches!(
        State::decode(&cmd),
        Err(DecodeError::WrongSize { got: 64, .. })
    ));
}

#[test]
fn every_corrupted_magic_byte_is_reported() {
    let cmd = fixture("command_enable");
    let st = fixture("state_enabled");
    for i in 0..4 {
        for delta in [1u8, 0x20, 0x80] {
            let mut c = cmd.clone();
            c[i] ^= delta;
            let mut found = COMMAND_MAGIC;
            found[i] ^= delta;
            assert_eq!(
                Command::decode(&c),
                Err(DecodeError::BadMagic {
                    expected: COMMAND_MAGIC,
                    found
                })
            );
            assert!(Command::decode_frame(&c).is_err());
            let mut s = st.clone();
            s[i] ^= delta;
            let mut found = STATE_MAGIC;
            found[i] ^= delta;
            assert_eq!(
                State::decode(&s),
                Err(DecodeError::BadMagic {
                    expected: STATE_MAGIC,
                    found
                })
            );
        }
    }
    // The other message's magic at the right size.
    let mut c = cmd.clone();
    c[..4].copy_from_slice(&STATE_MAGIC);
    assert!(matches!(
        Command::decode(&c),
        Err(DecodeError::BadMagic { .. })
    ));
    let mut s = st.clone();
    s[..4].copy_from_slice(&COMMAND_MAGIC);
    assert!(matches!(
        State::decode(&s),
        Err(DecodeError::BadMagic { .. })
    ));
}

#[test]
fn non_finite_numbers_are_rejected_where_they_must_be() {
    let specials = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -f64::NAN];
    let good_cmd = Command {
        flags: FLAG_ENABLE,
        seq: 5,
        tau: JointVector::repeat(6, 1.0),
    };
    for j in 0..6 {
        for x in specials {
            let mut c = good_cmd;
            c.tau[j] = x;
            assert_eq!(
                Command::decode(&c.encode(Version::V1)),
                Err(DecodeError::NonFinite {
                    field: Field::Tau,
                    index: j
                })
            );
            // Size and magic are right, so a STOP must still be readable.
            let frame = Command::decode_frame(&c.encode(Version::V1)).unwrap();
            assert_eq!(frame.seq, 5);
        }
    }
    let good = State {
        status: 0,
        seq: 3,
        t: 0.02,
        q: JointVector::repeat(6, 0.5),
        qd: JointVector::repeat(6, 0.1),
    };
    for x in specials {
        let mut s = good;
        s.t = x;
        assert_eq!(
            State::decode(&s.encode(Version::V1)),
            Err(DecodeError::NonFinite {
                field: Field::Time,
                index: 0
            })
        );
    }
    for j in 0..6 {
        for x in specials {
            let mut s = good;
            s.q[j] = x;
            assert_eq!(
                State::decode(&s.encode(Version::V1)),
                Err(DecodeError::NonFinite {
                    field: Field::Q,
                    index: j
                })
            );
        }
        for x in [f64::INFINITY, f64::NEG_INFINITY] {
            let mut s = good;
            s.qd[j] = x;
            assert_eq!(
                State::decode(&s.encode(Version::V1)),
                Err(DecodeError::NonFinite {
                    field: Field::Qd,
                    index: j
                })
            );
        }
        // NaN velocity is the encoder-only marker, not an error.
        let mut s = good;
        s.qd[j] = f64::NAN;
        assert!(State::decode(&s.encode(Version::V1)).is_ok());
    }
    // The first failing element is the one reported.
    let mut s = good;
    s.q[4] = f64::NAN;
    s.q[2] = f64::INFINITY;
    assert_eq!(
        State::decode(&s.encode(Version::V1)),
        Err(DecodeError::NonFinite {
            field: Field::Q,
            index: 2
        })
    );
}

#[test]
fn unknown_flag_bits_are_carried_not_rejected() {
    let c = Command {
        flags: 0xffff_fff0 | FLAG_ENABLE,
        seq: 9,
        tau: JointVector::zeros(6),
    };
    let back = Command::decode(&c.encode(Version::V1)).unwrap();
    assert_eq!(back.flags, c.flags);
    assert!(back.enable() && !back.stop_requested());
}

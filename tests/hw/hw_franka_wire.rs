//! The FCI codec (src/hw/franka/wire.rs) against messages the official
//! client and franka-sim exchanged (`tests/fixtures/franka/messages.txt`,
//! written by `record_messages.py` through a recording proxy: pylibfranka
//! 0.21.3 as the client): each decodes, its fields are what libfranka
//! sent, and it encodes back byte for byte. No server needed.

use puma_mpc::hw::franka::wire::{
    Header, Request, Response, RobotCommand, RobotMode, RobotState, COMMAND_LEN, HEADER_LEN,
    STATE_LEN, VERSION,
};

struct Recorded {
    channel: String,
    direction: String,
    name: String,
    bytes: Vec<u8>,
}

fn hex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

fn recorded() -> Vec<Recorded> {
    let path = concat!(
        concat!(env!("CARGO_MANIFEST_DIR"), "/.."),
        "/tests/fixtures/franka/messages.txt"
    );
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            assert_eq!(f.len(), 4, "{l:.80}");
            Recorded {
                channel: f[0].into(),
                direction: f[1].into(),
                name: f[2].into(),
                bytes: hex(f[3]),
            }
        })
        .collect()
}

#[test]
fn every_recorded_message_decodes_and_encodes_back_byte_for_byte() {
    let messages = recorded();
    // The recording holds each kind the link sends or reads.
    for name in [
        "Connect",
        "GetRobotModel",
        "SetCollisionBehavior",
        "SetJointImpedance",
        "Move",
        "StopMove",
        "AutomaticErrorRecovery",
        "RobotState",
        "RobotCommand",
    ] {
        assert!(
            messages.iter().any(|m| m.name == name),
            "no {name} recorded"
        );
    }
    for m in &messages {
        let again = match (m.channel.as_str(), m.direction.as_str()) {
            ("tcp", "client") => {
                let (header, request) = Request::decode(&m.bytes).unwrap();
                assert_eq!(header.command.name(), m.name);
                request.encode(header.command_id)
            }
            ("tcp", "server") => {
                let header = Header::decode(&m.bytes).unwrap();
                let response = Response::decode(&header, &m.bytes[HEADER_LEN..]).unwrap();
                response.encode(header.command_id)
            }
            ("udp", "server") => {
                let state = RobotState::decode(&m.bytes).unwrap();
                let mut out = [0u8; STATE_LEN];
                state.encode(&mut out);
                out.to_vec()
            }
            ("udp", "client") => {
                let command = RobotCommand::decode(&m.bytes).unwrap();
                let mut out = [0u8; COMMAND_LEN];
                command.encode(&mut out);
                out.to_vec()
            }
            other => panic!("unknown channel/direction {other:?}"),
        };
        assert_eq!(again, m.bytes, "{} {} {}", m.channel, m.direction, m.name);
    }
}

#[test]
fn the_recorded_fields_are_libfrankas() {
    let messages = recorded();
    let first = |name: &str, direction: &str| {
        messages
            .iter()
            .find(|m| m.name == name && m.direction == direction)
            .unwrap()
    };
    // libfranka 0.21.3 speaks version 10, as does franka-sim.
    match Request::decode(&first("Connect", "client").bytes)
        .unwrap()
        .1
    {
        Request::Connect { version, .. } => assert_eq!(version, VERSION),
        other => panic!("{other:?}"),
    }
    let header = Header::decode(&first("Connect", "server").bytes).unwrap();
    match Response::decode(&header, &first("Connect", "server").bytes[HEADER_LEN..]).unwrap() {
        Response::Connect { status, version } => assert_eq!((status, version), (0, VERSION)),
        other => panic!("{other:?}"),
    }
    // startTorqueControl: external controller, no motion generator, and
    // the deviations libfranka sends.
    match Request::decode(&first("Move", "client").bytes).unwrap().1 {
        Request::Move {
            controller_mode,
            motion_generator_mode,
            maximum_path_deviation,
            use_async_motion_generator,
            ..
        } => {
            assert_eq!((controller_mode, motion_generator_mode), (2, 4));
            assert_eq!(maximum_path_deviation[0], 10.0);
            assert!(!use_async_motion_generator);
        }
        other => panic!("{other:?}"),
    }
    match Request::decode(&first("SetJointImpedance", "client").bytes)
        .unwrap()
        .1
    {
        Request::SetJointImpedance { k_theta } => assert_eq!(k_theta[0], 3000.0),
        other => panic!("{other:?}"),
    }
    // The served model is the FR3's URDF.
    let model = first("GetRobotModel", "server");
    let header = Header::decode(&model.bytes).unwrap();
    match Response::decode(&header, &model.bytes[HEADER_LEN..]).unwrap() {
        Response::RobotModel { status, urdf } => {
            assert_eq!(status, 0);
            assert!(urdf.contains("<robot") && urdf.contains("joint7"));
        }
        other => panic!("{other:?}"),
    }
    // franka-sim's home pose, idle, and no error.
    let state = RobotState::decode(&first("RobotState", "server").bytes).unwrap();
    assert_eq!(state.mode(), RobotMode::Idle);
    assert_eq!(state.errors, 0);
    let q = state.q();
    assert!(
        (q[3] + 1.57).abs() < 0.01 && (q[5] - 1.57).abs() < 0.01,
        "{q:?}"
    );
    // A state of the torque-control motion says so.
    assert!(messages
        .iter()
        .filter(|m| m.name == "RobotState")
        .any(|m| RobotState::decode(&m.bytes).unwrap().torque_controlled()));
    // The commands echo the state ids, zero torque, and the last one
    // finishes the motion.
    let commands: Vec<RobotCommand> = messages
        .iter()
        .filter(|m| m.name == "RobotCommand")
        .map(|m| RobotCommand::decode(&m.bytes).unwrap())
        .collect();
    assert!(commands.iter().all(|c| c.tau_j_d == [0.0; 7]));
    assert!(commands
        .windows(2)
        .all(|w| w[1].message_id > w[0].message_id));
    assert!(commands.last().unwrap().torque_command_finished);
    assert!(!commands[0].torque_command_finished);
}

#[test]
fn malformed_messages_are_refused_not_panicked_on() {
    assert!(RobotState::decode(&[0u8; STATE_LEN - 1]).is_err());
    assert!(RobotCommand::decode(&[0u8; COMMAND_LEN + 1]).is_err());
    assert!(Header::decode(&[0u8; 5]).is_err());
    // An unknown command, and a size below the header's own.
    let mut h = [0u8; HEADER_LEN];
    h[0] = 99;
    h[8] = 12;
    assert!(Header::decode(&h).is_err());
    h[0] = 0;
    h[8] = 3;
    assert!(Header::decode(&h).is_err());
    // A Connect response cut short.
    let header = Header::decode(&[0, 0, 0, 0, 0, 0, 0, 0, 13, 0, 0, 0]).unwrap();
    assert!(Response::decode(&header, &[0]).is_err());
}

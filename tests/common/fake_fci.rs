//! A fake FCI (the Franka Control Interface's robot side) for the link's
//! tests: a TCP command channel that answers the link's requests (or, per
//! test, answers wrongly or not at all), and a UDP stream of RobotStates,
//! one per millisecond while idle, one per Command answered during a
//! motion (so that a busy machine loses no cycles the test did not ask
//! for). The States say nothing of the arm (q = 0 throughout).

use std::io::Read;
use std::io::Write;
use std::net::{SocketAddr, TcpListener, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::Arc;
use std::time::Duration;

use puma_mpc::hw::franka::wire::{
    CommandKind, Request, Response, RobotState, HEADER_LEN, STATE_CONTROLLER_EXTERNAL, STATE_LEN,
    VERSION,
};

/// How the fake robot misbehaves.
#[derive(Clone, Copy)]
pub struct Script {
    /// Move is accepted, but the States never show torque control.
    pub never_torque: bool,
    /// Connect is answered with another request's id.
    pub connect_wrong_id: bool,
    /// StopMove is never answered.
    pub silent_stop: bool,
    /// The message_id of the n-th State sent (n = 1, 2, …).
    pub id: fn(u64) -> u64,
    /// A bogus State (n, message_id) sent just before the n-th.
    pub bogus: Option<(u64, u64)>,
}

impl Default for Script {
    fn default() -> Self {
        Script {
            never_torque: false,
            connect_wrong_id: false,
            silent_stop: false,
            id: |n| n,
            bogus: None,
        }
    }
}

#[derive(Default)]
pub struct Shared {
    pub stop_moves: AtomicU32,
    pub moving: AtomicBool,
    pub done: AtomicBool,
}

pub struct Fake {
    pub url: String,
    pub shared: Arc<Shared>,
}

impl Drop for Fake {
    fn drop(&mut self) {
        self.shared.done.store(true, Ordering::SeqCst);
    }
}

fn read_request(s: &mut std::net::TcpStream) -> Option<(u32, Request)> {
    let mut head = [0u8; HEADER_LEN];
    s.read_exact(&mut head).ok()?;
    let size = u32::from_le_bytes(head[8..12].try_into().unwrap()) as usize;
    let mut whole = head.to_vec();
    whole.resize(size, 0);
    s.read_exact(&mut whole[HEADER_LEN..]).ok()?;
    let (h, r) = Request::decode(&whole).expect("the link's request decodes");
    Some((h.command_id, r))
}

fn state(id: u64, moving: bool) -> [u8; STATE_LEN] {
    let mut s = RobotState::zeroed(id);
    if moving {
        s.robot_mode = 2; // kMove
        s.controller_mode = STATE_CONTROLLER_EXTERNAL;
    }
    let mut b = [0u8; STATE_LEN];
    s.encode(&mut b);
    b
}

/// The States: every millisecond while idle; during a motion the next one
/// once the last is answered (or after 5 ms).
fn stream(shared: Arc<Shared>, script: Script, to: SocketAddr) {
    let udp = UdpSocket::bind("127.0.0.1:0").unwrap();
    udp.set_read_timeout(Some(Duration::from_millis(5)))
        .unwrap();
    let mut buf = [0u8; 2048];
    let mut n = 0u64;
    while !shared.done.load(Ordering::SeqCst) {
        n += 1;
        let moving = shared.moving.load(Ordering::SeqCst);
        if let Some((at, id)) = script.bogus {
            if n == at {
                let _ = udp.send_to(&state(id, moving), to);
            }
        }
        let _ = udp.send_to(&state((script.id)(n), moving), to);
        if moving {
            let _ = udp.recv_from(&mut buf);
        } else {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}

pub fn start(script: Script) -> Fake {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("franka://{}", listener.local_addr().unwrap());
    let shared = Arc::new(Shared::default());
    let sh = shared.clone();
    std::thread::spawn(move || {
        let Ok((mut s, peer)) = listener.accept() else {
            return;
        };
        while let Some((id, req)) = read_request(&mut s) {
            let reply = match req {
                Request::Connect { udp_port, .. } => {
                    let to = SocketAddr::new(peer.ip(), udp_port);
                    let sh = sh.clone();
                    std::thread::spawn(move || stream(sh, script, to));
                    let id = if script.connect_wrong_id { id + 7 } else { id };
                    Response::Connect {
                        status: 0,
                        version: VERSION,
                    }
                    .encode(id)
                }
                Request::GetRobotModel => Response::RobotModel {
                    status: 0,
                    urdf: "<robot name=\"fake\"/>".into(),
                }
                .encode(id),
                Request::Move { .. } => {
                    if !script.never_torque {
                        sh.moving.store(true, Ordering::SeqCst);
                    }
                    // kMotionStarted.
                    Response::Status {
                        command: CommandKind::Move,
                        status: 1,
                        padding: 0,
                    }
                    .encode(id)
                }
                Request::StopMove => {
                    sh.stop_moves.fetch_add(1, Ordering::SeqCst);
                    sh.moving.store(false, Ordering::SeqCst);
                    if script.silent_stop {
                        continue;
                    }
                    Response::Status {
                        command: CommandKind::StopMove,
                        status: 0,
                        padding: 0,
                    }
                    .encode(id)
                }
                other => Response::Status {
                    command: other.kind(),
                    status: 0,
                    padding: 0,
                }
                .encode(id),
            };
            if s.write_all(&reply).is_err() {
                break;
            }
        }
        sh.done.store(true, Ordering::SeqCst);
    });
    Fake { url, shared }
}

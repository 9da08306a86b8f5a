//! The operating-system side of real time, through `libc` (Linux): a
//! monotonic nanosecond clock, waiting for a socket until a deadline,
//! datagrams with the kernel's arrival stamp, and the `--rt` set-up (lock
//! memory, pin to a core, SCHED_FIFO, and back after the session).
//! Everything here is a thin, documented wrapper; nothing allocates after
//! set-up. The stop signals are [`crate::signals`]'.

use std::io;
use std::net::SocketAddr;
use std::os::fd::AsRawFd;
use std::time::Duration;

/// Nanoseconds on CLOCK_MONOTONIC (the clock `std::time::Instant` uses on Linux).
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: valid pointer to a timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Seconds since the UNIX epoch on the wall clock (CLOCK_REALTIME, as
/// `std::time::SystemTime`), for times another process compares with its
/// own (0 if the clock is before 1970). Allocates nothing.
pub fn unix_now_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// Waits until `fd` is readable or `timeout` has passed. `Ok(true)` if
/// readable, `Ok(false)` on timeout; `EINTR` comes back as
/// `io::ErrorKind::Interrupted`.
pub fn wait_readable(fd: &impl AsRawFd, timeout: Duration) -> io::Result<bool> {
    let mut pfd = libc::pollfd {
        fd: fd.as_raw_fd(),
        events: libc::POLLIN,
        revents: 0,
    };
    let ts = libc::timespec {
        tv_sec: timeout.as_secs() as libc::time_t,
        tv_nsec: timeout.subsec_nanos() as libc::c_long,
    };
    // SAFETY: one valid pollfd, a valid timespec, no signal mask change.
    let r = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
    if r < 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(r > 0)
}

/// Asks the kernel to stamp each datagram `socket` receives with its
/// arrival time (SO_TIMESTAMPNS), for [`recv_stamped`].
pub fn enable_arrival_stamps(socket: &impl AsRawFd) -> io::Result<()> {
    let on: libc::c_int = 1;
    // SAFETY: a valid fd and a pointer to a c_int of the given size.
    let r = unsafe {
        libc::setsockopt(
            socket.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_TIMESTAMPNS,
            (&on as *const libc::c_int).cast(),
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        )
    };
    if r != 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(())
}

/// One datagram from [`recv_stamped`].
#[derive(Clone, Copy, Debug)]
pub struct Received {
    /// Its length (at most the buffer's).
    pub len: usize,
    /// Its sender.
    pub from: SocketAddr,
    /// When the kernel received it, ns on CLOCK_MONOTONIC ([`now_ns`]), if
    /// the socket has [`enable_arrival_stamps`].
    pub arrived_ns: Option<u64>,
}

/// Receives one datagram into `buf` (recvmsg; the socket's blocking mode
/// applies), with its sender and the kernel's arrival stamp converted to
/// CLOCK_MONOTONIC (the stamp is CLOCK_REALTIME; the two clocks' offset is
/// read at the call, so a clock step between arrival and call shifts it).
pub fn recv_stamped(socket: &impl AsRawFd, buf: &mut [u8]) -> io::Result<Received> {
    // SAFETY: zeroed sockaddr_storage / msghdr are valid; every pointer
    // handed to recvmsg points into a live local or `buf` with its length;
    // the control messages are walked with the CMSG_* macros within
    // `msg_controllen`, and a timespec is read unaligned from CMSG_DATA.
    unsafe {
        let mut addr: libc::sockaddr_storage = std::mem::zeroed();
        let mut iov = libc::iovec {
            iov_base: buf.as_mut_ptr().cast(),
            iov_len: buf.len(),
        };
        let mut control = [0u64; 16];
        let mut msg: libc::msghdr = std::mem::zeroed();
        msg.msg_name = (&mut addr as *mut libc::sockaddr_storage).cast();
        msg.msg_namelen = std::mem::size_of::<libc::sockaddr_storage>() as libc::socklen_t;
        msg.msg_iov = &mut iov;
        msg.msg_iovlen = 1;
        msg.msg_control = control.as_mut_ptr().cast();
        msg.msg_controllen = std::mem::size_of_val(&control) as _;
        let n = libc::recvmsg(socket.as_raw_fd(), &mut msg, 0);
        if n < 0 {
            return Err(io::Error::last_os_error());
        }
        let from = match addr.ss_family as libc::c_int {
            libc::AF_INET => {
                let a = &*(&addr as *const libc::sockaddr_storage).cast::<libc::sockaddr_in>();
                SocketAddr::from((
                    u32::from_be(a.sin_addr.s_addr).to_be_bytes(),
                    u16::from_be(a.sin_port),
                ))
            }
            libc::AF_INET6 => {
                let a = &*(&addr as *const libc::sockaddr_storage).cast::<libc::sockaddr_in6>();
                SocketAddr::from((a.sin6_addr.s6_addr, u16::from_be(a.sin6_port)))
            }
            _ => return Err(io::Error::other("datagram from an unknown address family")),
        };
        let mut arrived_ns = None;
        let mut c = libc::CMSG_FIRSTHDR(&msg);
        while !c.is_null() {
            if (*c).cmsg_level == libc::SOL_SOCKET && (*c).cmsg_type == libc::SCM_TIMESTAMPNS {
                let ts = std::ptr::read_unaligned(libc::CMSG_DATA(c).cast::<libc::timespec>());
                let stamp = ts.tv_sec as i128 * 1_000_000_000 + ts.tv_nsec as i128;
                let mut rt = libc::timespec {
                    tv_sec: 0,
                    tv_nsec: 0,
                };
                libc::clock_gettime(libc::CLOCK_REALTIME, &mut rt);
                let mono = now_ns() as i128;
                let rt = rt.tv_sec as i128 * 1_000_000_000 + rt.tv_nsec as i128;
                arrived_ns = u64::try_from(stamp - rt + mono).ok();
            }
            c = libc::CMSG_NXTHDR(&msg, c);
        }
        Ok(Received {
            len: n as usize,
            from,
            arrived_ns,
        })
    }
}

/// Sets this thread's timer slack to 1 µs (Linux default 50 µs), so that
/// timed waits wake close to their deadline: at h = 1 ms the default slack
/// alone would be 5 % of the period.
pub fn tighten_timer_slack() {
    // SAFETY: PR_SET_TIMERSLACK takes an unsigned long; no pointers.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1000 as libc::c_ulong, 0, 0, 0) };
}

/// What `--rt` managed to set up; each failure is a warning, not an error.
#[derive(Clone, Debug, Default)]
pub struct RtSetup {
    /// Memory locked (mlockall current and future).
    pub memory_locked: bool,
    /// The core the thread is pinned to.
    pub pinned_core: Option<usize>,
    /// SCHED_FIFO priority obtained.
    pub fifo_priority: Option<i32>,
    /// One line per step that was not permitted.
    pub warnings: Vec<String>,
    /// The cores the thread could run on before it was pinned (restored by
    /// [`release_realtime`]).
    pub previous_cores: Vec<usize>,
}

/// Locks the process's memory, current and future (`--rt`, first step). It
/// can take a while (every mapped page is faulted in), so it is done before
/// the session starts. Failure is a warning in `out`.
pub fn lock_memory(out: &mut RtSetup) {
    // SAFETY: a plain syscall with valid flags.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
        out.memory_locked = true;
    } else {
        out.warnings.push(format!(
            "--rt: cannot lock memory (mlockall: {}); continuing",
            io::Error::last_os_error()
        ));
    }
}

/// Pins the calling thread to the last online core (the one least used by
/// interrupts on most systems) and gives it SCHED_FIFO at `priority`
/// (`--rt`, second step, once the loop is about to run: threads spawned
/// before keep the normal scheduler). What is not permitted (no
/// CAP_SYS_NICE / RLIMIT_RTPRIO, a container) is a warning in `out`.
pub fn pin_and_prioritise(out: &mut RtSetup, priority: i32) {
    // SAFETY: plain syscalls with valid arguments.
    unsafe {
        let ncpu = libc::sysconf(libc::_SC_NPROCESSORS_ONLN);
        let mut before: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut before) == 0 {
            out.previous_cores = (0..libc::CPU_SETSIZE as usize)
                .filter(|&c| libc::CPU_ISSET(c, &before))
                .collect();
        }
        if ncpu >= 1 {
            let core = (ncpu - 1) as usize;
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(core, &mut set);
            if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0 {
                out.pinned_core = Some(core);
            } else {
                out.warnings.push(format!(
                    "--rt: cannot pin to core {core} (sched_setaffinity: {}); continuing",
                    io::Error::last_os_error()
                ));
            }
        }
        let param = libc::sched_param {
            sched_priority: priority,
        };
        if libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0 {
            out.fifo_priority = Some(priority);
        } else {
            out.warnings.push(format!(
                "--rt: cannot use SCHED_FIFO priority {priority} (sched_setscheduler: {}); continuing with the normal scheduler",
                io::Error::last_os_error()
            ));
        }
    }
}

/// Undoes [`pin_and_prioritise`] once the session is over: the normal
/// scheduler again and the cores the thread had before, so that writing the
/// logs and drawing the figures after STOP does not hold a core at
/// SCHED_FIFO. Best effort: there is nothing left to protect if it fails.
pub fn release_realtime(rt: &RtSetup) {
    // SAFETY: plain syscalls with valid arguments.
    unsafe {
        if rt.fifo_priority.is_some() {
            let param = libc::sched_param { sched_priority: 0 };
            libc::sched_setscheduler(0, libc::SCHED_OTHER, &param);
        }
        if rt.pinned_core.is_some() && !rt.previous_cores.is_empty() {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            for &c in &rt.previous_cores {
                libc::CPU_SET(c, &mut set);
            }
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
        }
    }
}

//! A simulated X-ray controller on the far end of a pseudo-terminal pair: real serial I/O through
//! the OS, the controller's side of `docs/protocol.md`.
//!
//! [`SimController::pair`] opens a pty pair and returns the controller (on the master side) and
//! the port VesselNav opens (the slave, `/dev/pts/N`, usable through `name()` or directly). The
//! controller configures, arms and collects what VesselNav sends, and checks it as a controller
//! team would:
//! - VesselNav's sequence numbers start at 0 and go up by one per packet (wrapping);
//! - after arming, each cycle starts with one `FrameDone` of the next cycle number (from 0);
//! - a cycle with outcome 0 is followed by its result chunks, numbered `0 .. chunks-1` in order
//!   and all with the same `chunks`, or by one `Error` 5 (reconstruction failed); a cycle with a
//!   fault outcome (1–6) by one `Error` 4 (acquisition fault) of that cycle;
//! - the final `Status` is idle and counts every cycle once (`ok + faults == cycles`).
//!
//! Any violation is a typed [`ControllerError`]. [`SimController::send_raw`] puts arbitrary bytes
//! on the line (serial byte errors); VesselNav must answer a damaged frame with `Error` 1 and go on.

use serialport::{SerialPort as _, TTYPort};
use std::fmt;
use std::time::Duration;
use vesselnav_drivers::link::{Link, LinkError, StdIo};
use vesselnav_drivers::protocol::{
    CenterlinePoint, Configure, ErrorReport, Message, Packet, Status,
};

/// `Error` code: a bad packet was received.
pub const ERROR_BAD_PACKET: u8 = 1;
/// `Error` code: bad configuration.
pub const ERROR_BAD_CONFIG: u8 = 2;
/// `Error` code: acquisition fault.
pub const ERROR_ACQUISITION: u8 = 4;
/// `Error` code: reconstruction failed.
pub const ERROR_RECONSTRUCTION: u8 = 5;
/// `Status` state: idle.
pub const STATE_IDLE: u8 = 0;

/// How long the controller waits for each message before it gives up. Default 10 s.
pub const DEFAULT_TIMEOUT: Duration = Duration::from_secs(10);

/// What the controller saw go wrong.
#[derive(Debug, Clone, PartialEq)]
pub enum ControllerError {
    /// The serial link failed, timed out or closed.
    Link(String),
    /// A packet carried the wrong sequence number.
    Sequence {
        /// The number expected.
        expected: u16,
        /// The number received.
        got: u16,
    },
    /// A message that the protocol does not allow at this point.
    Unexpected {
        /// What the controller was waiting for.
        waiting_for: &'static str,
        /// The message received.
        got: Box<Message>,
    },
    /// A final `Status` whose counts disagree with the cycles reported.
    Counts {
        /// The status received.
        status: Status,
        /// Cycles reported by `FrameDone`.
        cycles: u32,
        /// Cycles with a complete centerline.
        ok: u32,
    },
}

impl fmt::Display for ControllerError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Link(e) => write!(f, "controller link: {e}"),
            Self::Sequence { expected, got } => {
                write!(f, "sequence number {got}, expected {expected}")
            }
            Self::Unexpected { waiting_for, got } => {
                write!(f, "waiting for {waiting_for}, got {:?}", got.kind())
            }
            Self::Counts { status, cycles, ok } => write!(
                f,
                "final status {status:?} disagrees with {cycles} cycles reported, {ok} ok"
            ),
        }
    }
}

impl std::error::Error for ControllerError {}

impl From<LinkError<std::io::Error>> for ControllerError {
    fn from(e: LinkError<std::io::Error>) -> Self {
        Self::Link(e.to_string())
    }
}

/// One acquisition cycle as the controller saw it.
#[derive(Debug, Clone, PartialEq)]
pub struct Cycle {
    /// The cycle number.
    pub cycle: u32,
    /// The `FrameDone` outcome (0 ok, 1 dropped, 2 corrupt, 3 duplicated, 4 desynchronised,
    /// 5 late, 6 other).
    pub outcome: u8,
    /// The `FrameDone` latency, µs.
    pub latency_us: u32,
    /// The centerline, reassembled from its chunks (empty when none came).
    pub points: Vec<CenterlinePoint>,
    /// Result chunks received.
    pub chunks: u16,
    /// Chunks announced by the cycle's result chunks (0 before the first).
    pub total_chunks: u16,
    /// The `Error` code of the cycle, if one came.
    pub error: Option<u8>,
}

/// An armed run: the `Status` answering `Arm`, every cycle, and the final `Status`.
#[derive(Debug, Clone, PartialEq)]
pub struct Session {
    /// The answer to `Arm`.
    pub armed: Status,
    /// The cycles in order.
    pub cycles: Vec<Cycle>,
    /// The idle `Status` that ended the run.
    pub end: Status,
}

impl Session {
    /// Cycles with a complete centerline.
    pub fn ok(&self) -> u32 {
        self.cycles.iter().filter(|c| c.is_ok()).count() as u32
    }
}

impl Cycle {
    /// Whether the cycle delivered a complete centerline.
    pub fn is_ok(&self) -> bool {
        self.outcome == 0 && self.error.is_none() && self.chunks > 0
    }
}

/// The simulated controller: one end of the link, with the checks of the module documentation.
#[derive(Debug)]
pub struct SimController {
    link: Link<StdIo<TTYPort>>,
    next_seq: u16,
    /// `Error` 1 reports received while waiting for something else.
    pub bad_packet_reports: u32,
}

impl SimController {
    /// Opens a pseudo-terminal pair: the controller on the master side, and the slave for
    /// VesselNav (open it by `name()`, e.g. with `vesselnav_drivers::link::open_serial`, or use
    /// it directly).
    pub fn pair() -> Result<(Self, TTYPort), serialport::Error> {
        let (master, slave) = TTYPort::pair()?;
        Ok((Self::new(master)?, slave))
    }

    /// A controller on an open port; reads time out after [`DEFAULT_TIMEOUT`].
    pub fn new(mut port: TTYPort) -> Result<Self, serialport::Error> {
        port.set_timeout(DEFAULT_TIMEOUT)?;
        Ok(Self {
            link: Link::new(StdIo(port)),
            next_seq: 0,
            bad_packet_reports: 0,
        })
    }

    /// Sends `message`.
    pub fn send(&mut self, message: &Message) -> Result<(), ControllerError> {
        self.link.send(message)?;
        Ok(())
    }

    /// Puts raw bytes on the line (a damaged frame, noise).
    pub fn send_raw(&mut self, bytes: &[u8]) -> Result<(), ControllerError> {
        use std::io::Write as _;
        let port = &mut self.link.io_mut().0;
        port.write_all(bytes)
            .and_then(|()| port.flush())
            .map_err(|e| ControllerError::Link(e.to_string()))
    }

    /// Receives the next packet and checks its sequence number.
    pub fn recv(&mut self) -> Result<Message, ControllerError> {
        let Packet { seq, message } = self.link.recv()?;
        if seq != self.next_seq {
            return Err(ControllerError::Sequence {
                expected: self.next_seq,
                got: seq,
            });
        }
        self.next_seq = seq.wrapping_add(1);
        Ok(message)
    }

    /// The next message other than an `Error` 1 (those are counted in
    /// [`SimController::bad_packet_reports`]).
    fn recv_skipping_bad_packet_reports(&mut self) -> Result<Message, ControllerError> {
        loop {
            match self.recv()? {
                Message::Error(ErrorReport {
                    code: ERROR_BAD_PACKET,
                    ..
                }) => self.bad_packet_reports += 1,
                m => return Ok(m),
            }
        }
    }

    /// Waits for a `Status`.
    pub fn expect_status(&mut self) -> Result<Status, ControllerError> {
        match self.recv_skipping_bad_packet_reports()? {
            Message::Status(s) => Ok(s),
            got => Err(ControllerError::Unexpected {
                waiting_for: "Status",
                got: Box::new(got),
            }),
        }
    }

    /// Waits for an `Error` and returns it.
    pub fn expect_error(&mut self) -> Result<ErrorReport, ControllerError> {
        match self.recv()? {
            Message::Error(e) => Ok(e),
            got => Err(ControllerError::Unexpected {
                waiting_for: "Error",
                got: Box::new(got),
            }),
        }
    }

    /// Sends `Configure` and returns the `Status` answering it; a refused configuration comes
    /// back as `Err(Unexpected { got: Error(2) })`.
    pub fn configure(&mut self, c: Configure) -> Result<Status, ControllerError> {
        self.send(&Message::Configure(c))?;
        self.expect_status()
    }

    /// Sends `GetStatus` and returns the answer.
    pub fn status(&mut self) -> Result<Status, ControllerError> {
        self.send(&Message::GetStatus)?;
        self.expect_status()
    }

    /// Arms `frames` pairs and collects the run up to its final idle `Status`, checking it.
    pub fn run(&mut self, frames: u32) -> Result<Session, ControllerError> {
        self.send(&Message::Arm { frames })?;
        let armed = self.expect_status()?;
        let mut cycles: Vec<Cycle> = Vec::new();
        loop {
            let m = self.recv_skipping_bad_packet_reports()?;
            let expecting_chunks = cycles
                .last()
                .is_some_and(|c| c.outcome == 0 && c.error.is_none() && !c.complete());
            let expecting_error = cycles
                .last()
                .is_some_and(|c| c.outcome != 0 && c.error.is_none());
            match m {
                Message::Result(r) if expecting_chunks => {
                    let c = cycles.last_mut().expect("a cycle is open");
                    let total = if c.chunks == 0 {
                        r.chunks
                    } else {
                        c.total_chunks
                    };
                    if r.cycle != c.cycle || r.chunk != c.chunks || r.chunks != total {
                        return Err(ControllerError::Unexpected {
                            waiting_for: "the next result chunk of the open cycle",
                            got: Box::new(Message::Result(r)),
                        });
                    }
                    c.points.extend_from_slice(&r.points);
                    c.chunks += 1;
                    c.total_chunks = total;
                }
                Message::Error(e)
                    if (expecting_chunks
                        && e.code == ERROR_RECONSTRUCTION
                        && cycles.last().is_some_and(|c| c.chunks == 0))
                        || (expecting_error && e.code == ERROR_ACQUISITION) =>
                {
                    let c = cycles.last_mut().expect("a cycle is open");
                    if e.cycle != c.cycle {
                        return Err(ControllerError::Unexpected {
                            waiting_for: "the open cycle's error",
                            got: Box::new(Message::Error(e)),
                        });
                    }
                    c.error = Some(e.code);
                }
                Message::FrameDone(d)
                    if !expecting_chunks && !expecting_error && d.cycle == cycles.len() as u32 =>
                {
                    cycles.push(Cycle {
                        cycle: d.cycle,
                        outcome: d.outcome,
                        latency_us: d.latency_us,
                        points: Vec::new(),
                        chunks: 0,
                        total_chunks: 0,
                        error: None,
                    });
                }
                Message::Status(end)
                    if !expecting_chunks && !expecting_error && end.state == STATE_IDLE =>
                {
                    let session = Session { armed, cycles, end };
                    let (n, ok) = (session.cycles.len() as u32, session.ok());
                    if end.cycles != n || end.ok != ok || end.ok + end.faults != end.cycles {
                        return Err(ControllerError::Counts {
                            status: end,
                            cycles: n,
                            ok,
                        });
                    }
                    return Ok(session);
                }
                Message::Status(_) => {}
                got => {
                    return Err(ControllerError::Unexpected {
                        waiting_for: if expecting_chunks {
                            "a result chunk or Error 5"
                        } else if expecting_error {
                            "Error 4"
                        } else {
                            "the next FrameDone or the final Status"
                        },
                        got: Box::new(got),
                    })
                }
            }
        }
    }
}

impl Cycle {
    fn complete(&self) -> bool {
        self.chunks > 0 && self.chunks == self.total_chunks
    }
}

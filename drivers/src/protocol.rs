//! The controller link: a framed, versioned binary protocol between VesselNav and the X-ray
//! controller, over any embedded-io byte stream (a UART, a serial port, a pipe).
//!
//! A **packet** is, all integers little-endian:
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 1 | protocol version ([`VERSION`]) |
//! | 1 | 1 | message type ([`MessageType`]) |
//! | 2 | 2 | sequence number of the sender (wraps) |
//! | 4 | 2 | payload length `n` (at most [`MAX_PAYLOAD`]) |
//! | 6 | n | payload (per message type) |
//! | 6+n | 2 | CRC-16/CCITT-FALSE of bytes `0 .. 6+n` ([`crate::framing::crc16`]) |
//!
//! On the wire each packet is COBS-encoded and followed by one `0x00` ([`crate::framing`]). The
//! message table, with every payload layout, is `docs/protocol.md`. [`encode`] writes one frame;
//! a [`Decoder`] takes bytes one at a time, never panics on any input, and resynchronises at the
//! next delimiter after a bad frame.

use crate::framing::{cobs_decode, cobs_encode, cobs_max_encoded_len, crc16};
use core::fmt;
use heapless::Vec;

/// The protocol version this crate speaks; a packet of another version is rejected.
pub const VERSION: u8 = 1;
/// Largest payload of one packet, bytes.
pub const MAX_PAYLOAD: usize = 240;
/// Header bytes before the payload.
pub const HEADER_LEN: usize = 6;
/// Largest packet (header, payload, CRC).
pub const MAX_PACKET: usize = HEADER_LEN + MAX_PAYLOAD + 2;
/// Largest frame on the wire: the COBS encoding of a packet plus the delimiter.
pub const MAX_FRAME: usize = cobs_max_encoded_len(MAX_PACKET) + 1;
/// Bytes of one centerline point in a [`Message::Result`] chunk.
pub const POINT_BYTES: usize = 16;
/// Bytes of a result chunk before its points.
pub const RESULT_HEADER: usize = 9;
/// Centerline points carried by one [`Message::Result`] chunk.
pub const POINTS_PER_CHUNK: usize = (MAX_PAYLOAD - RESULT_HEADER) / POINT_BYTES;

/// Message type codes: `0x0_` controller → VesselNav, `0x8_` VesselNav → controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(u8)]
pub enum MessageType {
    /// [`Message::Configure`].
    Configure = 0x01,
    /// [`Message::Arm`].
    Arm = 0x02,
    /// [`Message::Disarm`].
    Disarm = 0x03,
    /// [`Message::GetStatus`].
    GetStatus = 0x04,
    /// [`Message::Status`].
    Status = 0x81,
    /// [`Message::FrameDone`].
    FrameDone = 0x82,
    /// [`Message::Result`].
    Result = 0x83,
    /// [`Message::Error`].
    Error = 0x8F,
}

impl MessageType {
    /// The type of code `c`, if it is one.
    pub const fn from_code(c: u8) -> Option<Self> {
        Some(match c {
            0x01 => Self::Configure,
            0x02 => Self::Arm,
            0x03 => Self::Disarm,
            0x04 => Self::GetStatus,
            0x81 => Self::Status,
            0x82 => Self::FrameDone,
            0x83 => Self::Result,
            0x8F => Self::Error,
            _ => return None,
        })
    }
}

/// Acquisition settings the controller sends ([`Message::Configure`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Configure {
    /// Trigger period, µs.
    pub frame_period_us: u32,
    /// Exposure pulse width, µs.
    pub pulse_width_us: u32,
    /// Frame timeout after the trigger, µs.
    pub timeout_us: u32,
    /// Largest accepted timestamp skew between the planes, µs.
    pub max_skew_us: u32,
}

/// VesselNav's state in a [`Message::Status`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Status {
    /// 0 idle, 1 armed, 2 running, 3 fault.
    pub state: u8,
    /// Cycles run since arming.
    pub cycles: u32,
    /// Cycles with a good pair.
    pub ok: u32,
    /// Cycles with a fault.
    pub faults: u32,
}

/// One cycle's outcome ([`Message::FrameDone`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct FrameDone {
    /// The cycle (trigger count from 0).
    pub cycle: u32,
    /// 0 ok, 1 dropped, 2 corrupt, 3 duplicated, 4 desynchronised, 5 late, 6 other error.
    pub outcome: u8,
    /// Trigger to both frames collected, µs.
    pub latency_us: u32,
}

/// One point of a 3D centerline, millimetres in the calibration's world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct CenterlinePoint {
    /// Branch id.
    pub branch: u16,
    /// Index along the branch, from 0.
    pub index: u16,
    /// Position `[x, y, z]`, mm.
    pub xyz_mm: [f32; 3],
}

/// One chunk of a cycle's 3D centerline ([`Message::Result`]).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ResultChunk {
    /// The cycle the centerline belongs to.
    pub cycle: u32,
    /// This chunk's number, from 0.
    pub chunk: u16,
    /// Chunks of this cycle's centerline (at least 1).
    pub chunks: u16,
    /// The points, at most [`POINTS_PER_CHUNK`].
    pub points: Vec<CenterlinePoint, POINTS_PER_CHUNK>,
}

/// An error VesselNav reports ([`Message::Error`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ErrorReport {
    /// 1 bad packet received, 2 bad configuration, 3 not armed, 4 acquisition fault,
    /// 5 reconstruction failed.
    pub code: u8,
    /// The cycle concerned (`u32::MAX` when none).
    pub cycle: u32,
}

/// A protocol message.
// Without an allocator a result chunk cannot be boxed; the largest message is 236 bytes.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Message {
    /// Controller → VesselNav: acquisition settings (answered by a status).
    Configure(Configure),
    /// Controller → VesselNav: start acquiring `frames` pairs (0: until disarmed).
    Arm {
        /// Pairs to acquire, 0 for no limit.
        frames: u32,
    },
    /// Controller → VesselNav: stop after the current cycle.
    Disarm,
    /// Controller → VesselNav: ask for a status.
    GetStatus,
    /// VesselNav → controller: the state.
    Status(Status),
    /// VesselNav → controller: a cycle finished.
    FrameDone(FrameDone),
    /// VesselNav → controller: a chunk of a centerline.
    Result(ResultChunk),
    /// VesselNav → controller: an error.
    Error(ErrorReport),
}

impl Message {
    /// The message's type code.
    pub fn kind(&self) -> MessageType {
        match self {
            Self::Configure(_) => MessageType::Configure,
            Self::Arm { .. } => MessageType::Arm,
            Self::Disarm => MessageType::Disarm,
            Self::GetStatus => MessageType::GetStatus,
            Self::Status(_) => MessageType::Status,
            Self::FrameDone(_) => MessageType::FrameDone,
            Self::Result(_) => MessageType::Result,
            Self::Error(_) => MessageType::Error,
        }
    }
}

/// A received packet: its sender's sequence number and the message.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Packet {
    /// The sender's sequence number.
    pub seq: u16,
    /// The message.
    pub message: Message,
}

/// Why a frame could not be encoded or decoded.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ProtocolError {
    /// A frame longer than [`MAX_FRAME`] (the rest up to the next delimiter is skipped).
    FrameTooLong,
    /// The frame is not valid COBS.
    Framing,
    /// Shorter than a header and a CRC, or the length field disagrees with the frame.
    Length,
    /// The CRC does not match.
    Crc,
    /// Another protocol version.
    Version(u8),
    /// An unknown message type.
    UnknownType(u8),
    /// The payload does not fit the message type's layout.
    Payload(MessageType),
    /// The output buffer is too small to encode into.
    BufferTooSmall,
}

impl fmt::Display for ProtocolError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::FrameTooLong => write!(f, "frame longer than {MAX_FRAME} bytes"),
            Self::Framing => f.write_str("malformed COBS frame"),
            Self::Length => f.write_str("packet length does not match its header"),
            Self::Crc => f.write_str("packet CRC mismatch"),
            Self::Version(v) => write!(f, "protocol version {v}, expected {VERSION}"),
            Self::UnknownType(t) => write!(f, "unknown message type 0x{t:02X}"),
            Self::Payload(t) => write!(f, "bad payload for message {t:?}"),
            Self::BufferTooSmall => f.write_str("output buffer too small"),
        }
    }
}

impl core::error::Error for ProtocolError {}

/// A bounded little-endian writer over a payload buffer.
struct Put<'a> {
    buf: &'a mut [u8],
    at: usize,
}

impl Put<'_> {
    fn bytes(&mut self, b: &[u8]) {
        // Payload layouts are at most MAX_PAYLOAD bytes by construction (checked in tests).
        self.buf[self.at..self.at + b.len()].copy_from_slice(b);
        self.at += b.len();
    }
    fn u8(&mut self, v: u8) {
        self.bytes(&[v]);
    }
    fn u16(&mut self, v: u16) {
        self.bytes(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
    }
    fn f32(&mut self, v: f32) {
        self.bytes(&v.to_le_bytes());
    }
}

/// A bounded little-endian reader over a payload.
struct Get<'a> {
    buf: &'a [u8],
    at: usize,
}

impl Get<'_> {
    fn take<const N: usize>(&mut self) -> Option<[u8; N]> {
        let b = self.buf.get(self.at..self.at + N)?;
        self.at += N;
        b.try_into().ok()
    }
    fn u8(&mut self) -> Option<u8> {
        self.take::<1>().map(|b| b[0])
    }
    fn u16(&mut self) -> Option<u16> {
        self.take().map(u16::from_le_bytes)
    }
    fn u32(&mut self) -> Option<u32> {
        self.take().map(u32::from_le_bytes)
    }
    fn f32(&mut self) -> Option<f32> {
        self.take().map(f32::from_le_bytes)
    }
    fn done(&self) -> bool {
        self.at == self.buf.len()
    }
}

fn put_payload(m: &Message, p: &mut Put<'_>) {
    match m {
        Message::Configure(c) => {
            p.u32(c.frame_period_us);
            p.u32(c.pulse_width_us);
            p.u32(c.timeout_us);
            p.u32(c.max_skew_us);
        }
        Message::Arm { frames } => p.u32(*frames),
        Message::Disarm | Message::GetStatus => {}
        Message::Status(s) => {
            p.u8(s.state);
            p.u32(s.cycles);
            p.u32(s.ok);
            p.u32(s.faults);
        }
        Message::FrameDone(d) => {
            p.u32(d.cycle);
            p.u8(d.outcome);
            p.u32(d.latency_us);
        }
        Message::Result(r) => {
            p.u32(r.cycle);
            p.u16(r.chunk);
            p.u16(r.chunks);
            p.u8(r.points.len() as u8);
            for q in &r.points {
                p.u16(q.branch);
                p.u16(q.index);
                for c in q.xyz_mm {
                    p.f32(c);
                }
            }
        }
        Message::Error(e) => {
            p.u8(e.code);
            p.u32(e.cycle);
        }
    }
}

fn get_payload(kind: MessageType, g: &mut Get<'_>) -> Option<Message> {
    Some(match kind {
        MessageType::Configure => Message::Configure(Configure {
            frame_period_us: g.u32()?,
            pulse_width_us: g.u32()?,
            timeout_us: g.u32()?,
            max_skew_us: g.u32()?,
        }),
        MessageType::Arm => Message::Arm { frames: g.u32()? },
        MessageType::Disarm => Message::Disarm,
        MessageType::GetStatus => Message::GetStatus,
        MessageType::Status => Message::Status(Status {
            state: g.u8()?,
            cycles: g.u32()?,
            ok: g.u32()?,
            faults: g.u32()?,
        }),
        MessageType::FrameDone => Message::FrameDone(FrameDone {
            cycle: g.u32()?,
            outcome: g.u8()?,
            latency_us: g.u32()?,
        }),
        MessageType::Result => {
            let cycle = g.u32()?;
            let chunk = g.u16()?;
            let chunks = g.u16()?;
            let n = usize::from(g.u8()?);
            if chunks == 0 || chunk >= chunks || n > POINTS_PER_CHUNK {
                return None;
            }
            let mut points = Vec::new();
            for _ in 0..n {
                let q = CenterlinePoint {
                    branch: g.u16()?,
                    index: g.u16()?,
                    xyz_mm: [g.f32()?, g.f32()?, g.f32()?],
                };
                points.push(q).ok()?;
            }
            Message::Result(ResultChunk {
                cycle,
                chunk,
                chunks,
                points,
            })
        }
        MessageType::Error => Message::Error(ErrorReport {
            code: g.u8()?,
            cycle: g.u32()?,
        }),
    })
}

/// Encodes `message` with sequence number `seq` as one wire frame (COBS, then `0x00`) into `out`;
/// returns the frame's length (at most [`MAX_FRAME`]).
pub fn encode(message: &Message, seq: u16, out: &mut [u8]) -> Result<usize, ProtocolError> {
    let mut packet = [0u8; MAX_PACKET];
    let mut p = Put {
        buf: &mut packet[HEADER_LEN..HEADER_LEN + MAX_PAYLOAD],
        at: 0,
    };
    put_payload(message, &mut p);
    let n = p.at;
    packet[0] = VERSION;
    packet[1] = message.kind() as u8;
    packet[2..4].copy_from_slice(&seq.to_le_bytes());
    packet[4..6].copy_from_slice(&(n as u16).to_le_bytes());
    let crc = crc16(&packet[..HEADER_LEN + n]);
    packet[HEADER_LEN + n..HEADER_LEN + n + 2].copy_from_slice(&crc.to_le_bytes());
    let len = HEADER_LEN + n + 2;
    let enc = cobs_encode(&packet[..len], out).map_err(|_| ProtocolError::BufferTooSmall)?;
    let delim = out.get_mut(enc).ok_or(ProtocolError::BufferTooSmall)?;
    *delim = 0;
    Ok(enc + 1)
}

/// Decodes one packet from its COBS encoding `frame` (without the delimiter).
pub fn decode_frame(frame: &[u8]) -> Result<Packet, ProtocolError> {
    if frame.len() > MAX_FRAME {
        return Err(ProtocolError::FrameTooLong);
    }
    let mut packet = [0u8; MAX_PACKET];
    let len = cobs_decode(frame, &mut packet).map_err(|_| ProtocolError::Framing)?;
    let packet = &packet[..len];
    if len < HEADER_LEN + 2 {
        return Err(ProtocolError::Length);
    }
    let n = usize::from(u16::from_le_bytes([packet[4], packet[5]]));
    if HEADER_LEN + n + 2 != len {
        return Err(ProtocolError::Length);
    }
    let crc = u16::from_le_bytes([packet[len - 2], packet[len - 1]]);
    if crc16(&packet[..len - 2]) != crc {
        return Err(ProtocolError::Crc);
    }
    if packet[0] != VERSION {
        return Err(ProtocolError::Version(packet[0]));
    }
    let kind = MessageType::from_code(packet[1]).ok_or(ProtocolError::UnknownType(packet[1]))?;
    let seq = u16::from_le_bytes([packet[2], packet[3]]);
    let mut g = Get {
        buf: &packet[HEADER_LEN..HEADER_LEN + n],
        at: 0,
    };
    let message = get_payload(kind, &mut g).ok_or(ProtocolError::Payload(kind))?;
    if !g.done() {
        return Err(ProtocolError::Payload(kind));
    }
    Ok(Packet { seq, message })
}

/// Splits a byte stream at delimiters and decodes each frame; holds at most [`MAX_FRAME`] bytes.
#[derive(Debug, Clone)]
pub struct Decoder {
    buf: [u8; MAX_FRAME],
    len: usize,
    overflowed: bool,
}

impl Default for Decoder {
    fn default() -> Self {
        Self::new()
    }
}

impl Decoder {
    /// An empty decoder.
    pub const fn new() -> Self {
        Self {
            buf: [0; MAX_FRAME],
            len: 0,
            overflowed: false,
        }
    }

    /// Takes one byte. Returns `Ok(Some(packet))` when it completes a good frame, `Err` when it
    /// completes a bad one (the decoder is ready for the next frame either way), `Ok(None)`
    /// otherwise. Empty frames (two delimiters in a row) are skipped silently.
    pub fn push(&mut self, byte: u8) -> Result<Option<Packet>, ProtocolError> {
        if byte != 0 {
            if self.len < MAX_FRAME {
                self.buf[self.len] = byte;
                self.len += 1;
            } else {
                self.overflowed = true;
            }
            return Ok(None);
        }
        let (len, overflowed) = (self.len, self.overflowed);
        self.len = 0;
        self.overflowed = false;
        if overflowed {
            return Err(ProtocolError::FrameTooLong);
        }
        if len == 0 {
            return Ok(None);
        }
        decode_frame(&self.buf[..len]).map(Some)
    }
}

#[cfg(test)]
#[path = "protocol_tests.rs"]
mod tests;

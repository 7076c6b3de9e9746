//! The controller link endpoint: [`crate::protocol`] messages over an embedded-io byte stream,
//! and (`std`) its adapter on a serial port.
//!
//! [`Link`] keeps its own sequence numbers, a receive buffer of [`RX_CHUNK`] bytes and a
//! [`Decoder`]; it never allocates. [`Link::send_centerline`] splits a centerline into
//! [`POINTS_PER_CHUNK`]-point [`Message::Result`] chunks.

use crate::protocol::{
    encode, CenterlinePoint, Decoder, Message, Packet, ProtocolError, ResultChunk, MAX_FRAME,
    POINTS_PER_CHUNK,
};
use core::fmt;
use embedded_io::{Read, ReadReady, Write};

/// Bytes read from the stream at a time.
pub const RX_CHUNK: usize = 64;

/// Why a link operation failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum LinkError<E> {
    /// The byte stream failed (a timeout included).
    Io(E),
    /// The stream ended.
    Closed,
    /// A bad frame arrived; the link is ready for the next one.
    Protocol(ProtocolError),
    /// A centerline needs more than `u16::MAX` chunks.
    TooManyPoints,
}

impl<E: fmt::Debug> fmt::Display for LinkError<E> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io(e) => write!(f, "serial I/O: {e:?}"),
            Self::Closed => f.write_str("serial link closed"),
            Self::Protocol(e) => write!(f, "controller link: {e}"),
            Self::TooManyPoints => f.write_str("centerline too long for one result"),
        }
    }
}

impl<E: fmt::Debug> core::error::Error for LinkError<E> {}

/// The I/O-free state of one link end, shared by [`Link`] and the async link: the sequence
/// number of the next packet, the receive buffer and the [`Decoder`].
#[derive(Debug)]
pub(crate) struct LinkCore {
    decoder: Decoder,
    seq: u16,
    rx: [u8; RX_CHUNK],
    rx_at: usize,
    rx_len: usize,
}

impl LinkCore {
    /// A fresh end: its first packet carries sequence number 0.
    pub(crate) const fn new() -> Self {
        Self {
            decoder: Decoder::new(),
            seq: 0,
            rx: [0; RX_CHUNK],
            rx_at: 0,
            rx_len: 0,
        }
    }

    /// Frames `message` with the next sequence number into `frame`; returns the frame's length
    /// and that number. Call [`Self::sent`] once the frame is written.
    pub(crate) fn encode(
        &self,
        message: &Message,
        frame: &mut [u8; MAX_FRAME],
    ) -> Result<(usize, u16), ProtocolError> {
        Ok((encode(message, self.seq, frame)?, self.seq))
    }

    /// The frame of [`Self::encode`] went out: the next packet takes the next number.
    pub(crate) fn sent(&mut self) {
        self.seq = self.seq.wrapping_add(1);
    }

    /// Feeds the buffered bytes to the decoder until a frame ends; `None` when the buffer ran
    /// out first (read more into [`Self::rx_buf`]).
    pub(crate) fn decode_buffered(&mut self) -> Option<Result<Packet, ProtocolError>> {
        while self.rx_at < self.rx_len {
            let b = self.rx[self.rx_at];
            self.rx_at += 1;
            match self.decoder.push(b) {
                Ok(Some(p)) => return Some(Ok(p)),
                Ok(None) => {}
                Err(e) => return Some(Err(e)),
            }
        }
        None
    }

    /// The buffer to read the next bytes into; then call [`Self::received`].
    pub(crate) fn rx_buf(&mut self) -> &mut [u8] {
        &mut self.rx
    }

    /// `n` bytes were read into [`Self::rx_buf`].
    pub(crate) fn received(&mut self, n: usize) {
        self.rx_at = 0;
        self.rx_len = n.min(RX_CHUNK);
    }
}

/// The [`Message::Result`] chunks of cycle `cycle`'s centerline: `ceil(len / POINTS_PER_CHUNK)`
/// of them (one empty chunk for an empty centerline), with their count; `None` when that count
/// exceeds `u16::MAX`.
pub(crate) fn result_chunks(
    cycle: u32,
    points: &[CenterlinePoint],
) -> Option<(u16, impl Iterator<Item = Message> + '_)> {
    let chunks = u16::try_from(points.len().div_ceil(POINTS_PER_CHUNK).max(1)).ok()?;
    let messages = (0..chunks).map(move |chunk| {
        let start = usize::from(chunk) * POINTS_PER_CHUNK;
        let end = (start + POINTS_PER_CHUNK).min(points.len());
        let mut part = heapless::Vec::new();
        // `end - start <= POINTS_PER_CHUNK`, so this never overflows.
        let _ = part.extend_from_slice(&points[start..end]);
        Message::Result(ResultChunk {
            cycle,
            chunk,
            chunks,
            points: part,
        })
    });
    Some((chunks, messages))
}

/// One end of the controller link.
#[derive(Debug)]
pub struct Link<IO> {
    io: IO,
    core: LinkCore,
}

impl<IO: Read + Write> Link<IO> {
    /// A link over `io`; its first packet carries sequence number 0.
    pub fn new(io: IO) -> Self {
        Self {
            io,
            core: LinkCore::new(),
        }
    }

    /// The byte stream.
    pub fn io_mut(&mut self) -> &mut IO {
        &mut self.io
    }

    /// Gives the byte stream back.
    pub fn into_inner(self) -> IO {
        self.io
    }

    /// Sends one message and flushes; returns the sequence number it carried.
    pub fn send(&mut self, message: &Message) -> Result<u16, LinkError<IO::Error>> {
        let mut frame = [0u8; MAX_FRAME];
        let (n, seq) = self
            .core
            .encode(message, &mut frame)
            .map_err(LinkError::Protocol)?;
        self.io.write_all(&frame[..n]).map_err(LinkError::Io)?;
        self.io.flush().map_err(LinkError::Io)?;
        self.core.sent();
        Ok(seq)
    }

    /// Sends `points` as cycle `cycle`'s centerline in `ceil(len / POINTS_PER_CHUNK)` chunks (one
    /// empty chunk for an empty centerline); returns the number of chunks.
    pub fn send_centerline(
        &mut self,
        cycle: u32,
        points: &[CenterlinePoint],
    ) -> Result<u16, LinkError<IO::Error>> {
        let (chunks, messages) = result_chunks(cycle, points).ok_or(LinkError::TooManyPoints)?;
        for message in messages {
            self.send(&message)?;
        }
        Ok(chunks)
    }

    /// Reads until one frame is complete. A bad frame is returned as [`LinkError::Protocol`]
    /// after it ends; call again for the next.
    pub fn recv(&mut self) -> Result<Packet, LinkError<IO::Error>> {
        loop {
            if let Some(r) = self.core.decode_buffered() {
                return r.map_err(LinkError::Protocol);
            }
            let n = self.io.read(self.core.rx_buf()).map_err(LinkError::Io)?;
            if n == 0 {
                return Err(LinkError::Closed);
            }
            self.core.received(n);
        }
    }
}

impl<IO: Read + ReadReady + Write> Link<IO> {
    /// Like [`Link::recv`], but never waits for bytes that have not arrived: returns `Ok(None)`
    /// when the bytes received so far complete no frame. Reads at most what the stream says is
    /// ready, so a controller can be polled between acquisition cycles.
    pub fn try_recv(&mut self) -> Result<Option<Packet>, LinkError<IO::Error>> {
        loop {
            if let Some(r) = self.core.decode_buffered() {
                return r.map(Some).map_err(LinkError::Protocol);
            }
            if !self.io.read_ready().map_err(LinkError::Io)? {
                return Ok(None);
            }
            let n = self.io.read(self.core.rx_buf()).map_err(LinkError::Io)?;
            if n == 0 {
                return Err(LinkError::Closed);
            }
            self.core.received(n);
        }
    }
}

#[cfg(feature = "std")]
pub use host::{open_serial, StdIo};

#[cfg(feature = "std")]
mod host {
    use std::time::Duration;

    /// An embedded-io stream over a `std::io` one (a serial port, a pipe, a socket).
    #[derive(Debug)]
    pub struct StdIo<T>(pub T);

    impl<T> embedded_io::ErrorType for StdIo<T> {
        type Error = std::io::Error;
    }

    impl<T: std::io::Read> embedded_io::Read for StdIo<T> {
        fn read(&mut self, buf: &mut [u8]) -> Result<usize, std::io::Error> {
            loop {
                match self.0.read(buf) {
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                    r => return r,
                }
            }
        }
    }

    impl<T: std::io::Write> embedded_io::Write for StdIo<T> {
        fn write(&mut self, buf: &[u8]) -> Result<usize, std::io::Error> {
            self.0.write(buf)
        }
        fn flush(&mut self) -> Result<(), std::io::Error> {
            self.0.flush()
        }
    }

    /// A serial port is ready when the OS holds received bytes for it.
    impl embedded_io::ReadReady for StdIo<serialport::TTYPort> {
        fn read_ready(&mut self) -> Result<bool, std::io::Error> {
            use serialport::SerialPort as _;
            self.0
                .bytes_to_read()
                .map(|n| n > 0)
                .map_err(std::io::Error::from)
        }
    }

    /// Opens serial port `path` at `baud` (8N1, no flow control) with a read timeout, as a link
    /// stream. Uses the `serialport` crate without libudev.
    pub fn open_serial(
        path: &str,
        baud: u32,
        timeout: Duration,
    ) -> Result<StdIo<serialport::TTYPort>, serialport::Error> {
        serialport::new(path, baud)
            .timeout(timeout)
            .open_native()
            .map(StdIo)
    }
}

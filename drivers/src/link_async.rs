//! The controller link on an async byte stream (`std`): the same packets as [`crate::link::Link`]
//! over any tokio `AsyncRead + AsyncWrite`, and the `tokio-serial` adapter for serial ports.
//!
//! [`AsyncLink`] shares the framing, the [`Decoder`] and the chunking rule of the blocking link,
//! so both ends interoperate byte for byte; only the waiting is done by the async runtime instead
//! of a read timeout.

use crate::link::{LinkError, RX_CHUNK};
use crate::protocol::{
    encode, CenterlinePoint, Decoder, Message, Packet, ResultChunk, MAX_FRAME, POINTS_PER_CHUNK,
};
use tokio::io::{AsyncRead, AsyncReadExt as _, AsyncWrite, AsyncWriteExt as _};

/// One end of the controller link on an async stream.
#[derive(Debug)]
pub struct AsyncLink<IO> {
    io: IO,
    decoder: Decoder,
    seq: u16,
    rx: [u8; RX_CHUNK],
    rx_at: usize,
    rx_len: usize,
}

impl<IO: AsyncRead + AsyncWrite + Unpin> AsyncLink<IO> {
    /// A link over `io`; its first packet carries sequence number 0.
    pub fn new(io: IO) -> Self {
        Self {
            io,
            decoder: Decoder::new(),
            seq: 0,
            rx: [0; RX_CHUNK],
            rx_at: 0,
            rx_len: 0,
        }
    }

    /// The byte stream.
    pub fn io_mut(&mut self) -> &mut IO {
        &mut self.io
    }

    /// Sends one message and flushes; returns the sequence number it carried.
    pub async fn send(&mut self, message: &Message) -> Result<u16, LinkError<std::io::Error>> {
        let mut frame = [0u8; MAX_FRAME];
        let seq = self.seq;
        let n = encode(message, seq, &mut frame).map_err(LinkError::Protocol)?;
        self.io
            .write_all(&frame[..n])
            .await
            .map_err(LinkError::Io)?;
        self.io.flush().await.map_err(LinkError::Io)?;
        self.seq = self.seq.wrapping_add(1);
        Ok(seq)
    }

    /// Sends a centerline in chunks, as [`crate::link::Link::send_centerline`] does.
    pub async fn send_centerline(
        &mut self,
        cycle: u32,
        points: &[CenterlinePoint],
    ) -> Result<u16, LinkError<std::io::Error>> {
        let chunks = points.len().div_ceil(POINTS_PER_CHUNK).max(1);
        let chunks = u16::try_from(chunks).map_err(|_| LinkError::TooManyPoints)?;
        for chunk in 0..chunks {
            let start = usize::from(chunk) * POINTS_PER_CHUNK;
            let end = (start + POINTS_PER_CHUNK).min(points.len());
            let mut part = heapless::Vec::new();
            // `end - start <= POINTS_PER_CHUNK`, so this never overflows.
            let _ = part.extend_from_slice(&points[start..end]);
            self.send(&Message::Result(ResultChunk {
                cycle,
                chunk,
                chunks,
                points: part,
            }))
            .await?;
        }
        Ok(chunks)
    }

    /// Waits until one frame is complete. A bad frame is returned as [`LinkError::Protocol`]
    /// after it ends; call again for the next.
    pub async fn recv(&mut self) -> Result<Packet, LinkError<std::io::Error>> {
        loop {
            while self.rx_at < self.rx_len {
                let b = self.rx[self.rx_at];
                self.rx_at += 1;
                match self.decoder.push(b) {
                    Ok(Some(p)) => return Ok(p),
                    Ok(None) => {}
                    Err(e) => return Err(LinkError::Protocol(e)),
                }
            }
            let n = self.io.read(&mut self.rx).await.map_err(LinkError::Io)?;
            if n == 0 {
                return Err(LinkError::Closed);
            }
            self.rx_at = 0;
            self.rx_len = n;
        }
    }
}

/// Opens serial port `path` at `baud` (8N1, no flow control) as an async stream, with
/// `tokio-serial` (no libudev). Call it inside a tokio runtime with I/O enabled.
pub fn open_serial_async(
    path: &str,
    baud: u32,
) -> Result<tokio_serial::SerialStream, tokio_serial::Error> {
    use tokio_serial::SerialPortBuilderExt as _;
    tokio_serial::new(path, baud).open_native_async()
}

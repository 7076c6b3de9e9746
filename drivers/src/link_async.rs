//! The controller link on an async byte stream (`std`): the same packets as [`crate::link::Link`]
//! over any tokio `AsyncRead + AsyncWrite`, and the `tokio-serial` adapter for serial ports.
//!
//! [`AsyncLink`] shares the framing, the decoder state and the chunking rule of the blocking link,
//! so both ends interoperate byte for byte; only the waiting is done by the async runtime instead
//! of a read timeout.

use crate::link::{result_chunks, LinkCore, LinkError};
use crate::protocol::{CenterlinePoint, Message, Packet, MAX_FRAME};
use tokio::io::{AsyncRead, AsyncReadExt as _, AsyncWrite, AsyncWriteExt as _};

/// One end of the controller link on an async stream.
#[derive(Debug)]
pub struct AsyncLink<IO> {
    io: IO,
    core: LinkCore,
}

impl<IO: AsyncRead + AsyncWrite + Unpin> AsyncLink<IO> {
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

    /// Sends one message and flushes; returns the sequence number it carried.
    pub async fn send(&mut self, message: &Message) -> Result<u16, LinkError<std::io::Error>> {
        let mut frame = [0u8; MAX_FRAME];
        let (n, seq) = self
            .core
            .encode(message, &mut frame)
            .map_err(LinkError::Protocol)?;
        self.io
            .write_all(&frame[..n])
            .await
            .map_err(LinkError::Io)?;
        self.io.flush().await.map_err(LinkError::Io)?;
        self.core.sent();
        Ok(seq)
    }

    /// Sends a centerline in chunks, as [`crate::link::Link::send_centerline`] does.
    pub async fn send_centerline(
        &mut self,
        cycle: u32,
        points: &[CenterlinePoint],
    ) -> Result<u16, LinkError<std::io::Error>> {
        let (chunks, messages) = result_chunks(cycle, points).ok_or(LinkError::TooManyPoints)?;
        for message in messages {
            self.send(&message).await?;
        }
        Ok(chunks)
    }

    /// Waits until one frame is complete. A bad frame is returned as [`LinkError::Protocol`]
    /// after it ends; call again for the next.
    pub async fn recv(&mut self) -> Result<Packet, LinkError<std::io::Error>> {
        loop {
            if let Some(r) = self.core.decode_buffered() {
                return r.map_err(LinkError::Protocol);
            }
            let n = self
                .io
                .read(self.core.rx_buf())
                .await
                .map_err(LinkError::Io)?;
            if n == 0 {
                return Err(LinkError::Closed);
            }
            self.core.received(n);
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

//! Frame grabbers: one per detector plane.
//!
//! A [`FrameGrabber`] is armed before each exposure and then polled: [`FrameGrabber::try_grab`]
//! copies a complete frame into a caller-owned buffer and returns its [`FrameMeta`], or returns
//! `Ok(None)` while no frame is ready. Polling (rather than blocking) lets
//! [`crate::acquisition::BiplaneAcquisition`] wait on both planes at once with one timeout.
//!
//! Sequence ids follow one rule that every implementation must keep: **a detector numbers its
//! exposures from 0 at start-up (or at its last reset), one per trigger pulse it sees**. The
//! acquisition compares them with its own trigger count to tell duplicated, stale and
//! desynchronised frames apart.

use core::fmt;
use vesselnav_core::image::ImageU16;

/// One of the two detector planes of the biplane system.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Plane {
    /// Plane A (frontal).
    A,
    /// Plane B (lateral).
    B,
}

impl Plane {
    /// Both planes, A then B.
    pub const BOTH: [Plane; 2] = [Plane::A, Plane::B];

    /// 0 for A, 1 for B (an index into per-plane arrays).
    pub const fn index(self) -> usize {
        match self {
            Plane::A => 0,
            Plane::B => 1,
        }
    }
}

impl fmt::Display for Plane {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Plane::A => "A",
            Plane::B => "B",
        })
    }
}

/// What a detector reports with each frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct FrameMeta {
    /// Exposure number counted by the detector from 0 (see the module documentation).
    pub sequence: u32,
    /// Start of exposure, microseconds, on the clock the acquisition uses.
    pub timestamp_us: u64,
    /// Exposure duration, microseconds.
    pub exposure_us: u32,
}

/// Why a grabber could not deliver a frame.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum GrabError {
    /// [`FrameGrabber::try_grab`] was called without a preceding [`FrameGrabber::arm`].
    NotArmed,
    /// A frame arrived but failed its link integrity check (CRC); it was discarded.
    Corrupt {
        /// The sequence id the corrupted frame carried (it may itself be damaged).
        sequence: u32,
    },
    /// Frames arrived faster than they were collected and at least one was overwritten.
    Overrun,
    /// The frame's size does not match the buffer (a misconfigured detector).
    SizeMismatch,
    /// The grabber hardware reported a fault.
    Hardware,
}

impl fmt::Display for GrabError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NotArmed => f.write_str("frame grabber polled before it was armed"),
            Self::Corrupt { sequence } => {
                write!(f, "frame {sequence} failed its integrity check")
            }
            Self::Overrun => f.write_str("frame grabber overrun: a frame was overwritten"),
            Self::SizeMismatch => f.write_str("frame size does not match the buffer"),
            Self::Hardware => f.write_str("frame grabber hardware fault"),
        }
    }
}

impl core::error::Error for GrabError {}

/// A detector plane's frame grabber, delivering `W × H` 16-bit frames.
pub trait FrameGrabber<const W: usize, const H: usize> {
    /// Prepares the grabber to receive the next exposure's frame. Called once per cycle, before
    /// the trigger pulse.
    fn arm(&mut self) -> Result<(), GrabError>;

    /// Copies a complete frame into `buf` and returns its metadata, or returns `Ok(None)` when no
    /// frame is ready yet. Never blocks. On `Err`, `buf` may hold a partial frame.
    fn try_grab(&mut self, buf: &mut ImageU16<W, H>) -> Result<Option<FrameMeta>, GrabError>;
}

impl<G: FrameGrabber<W, H> + ?Sized, const W: usize, const H: usize> FrameGrabber<W, H> for &mut G {
    fn arm(&mut self) -> Result<(), GrabError> {
        (**self).arm()
    }
    fn try_grab(&mut self, buf: &mut ImageU16<W, H>) -> Result<Option<FrameMeta>, GrabError> {
        (**self).try_grab(buf)
    }
}

/// The link integrity check of a frame: CRC-32 (ISO-HDLC, as zlib) of its pixels, each pixel as
/// two little-endian bytes, in row-major order.
///
/// A detector link that carries a checksum computes it this way; a grabber recomputes it on
/// receipt and returns [`GrabError::Corrupt`] on mismatch. Runs in `W · H` pixel visits.
pub fn pixel_crc32(pixels: &[u16]) -> u32 {
    let mut digest = FRAME_CRC.digest();
    for p in pixels {
        digest.update(&p.to_le_bytes());
    }
    digest.finalize()
}

const FRAME_CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_matches_zlib_check_value() {
        // zlib.crc32(bytes([0x31, 0x32])) == 0x4F5344CD ("12"); pixel 0x3231 is b"12" little-endian.
        assert_eq!(pixel_crc32(&[0x3231]), 0x4F53_44CD);
    }

    #[test]
    fn crc_detects_one_flipped_bit() {
        let mut px = [7u16; 64];
        let c = pixel_crc32(&px);
        px[33] ^= 0x0100;
        assert_ne!(c, pixel_crc32(&px));
    }
}

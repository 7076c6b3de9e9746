//! The endoscope feed: RGB video frames with timestamps, checked for dropped frames.
//!
//! An [`RgbFrameSource`] fills a caller-owned `W × H` RGB frame and returns its
//! [`VideoFrameMeta`]: the source's own frame number and the capture time. [`EndoscopeFeed`]
//! wraps any source and tells for each frame how many frames were lost before it, from either
//! clue ([`DropDetector`]):
//! - a gap in the frame numbers (a capture card counts every frame it digitises), or
//! - a gap in the timestamps longer than [`DropParams::gap_tolerance`] frame periods;
//!
//! and rejects frames whose number or timestamp does not move forward (a repeated or reordered
//! frame) with a typed [`FeedError`]. All of it is `no_std`, without allocation; the `std`
//! adapter [`FrameFolder`] reads a folder of PNG frames (the endoscopic scene contract's
//! `frames/000000.png ...`).

use core::fmt;
use vesselnav_core::endo::Rgb8;
use vesselnav_core::image::Image;

/// An RGB frame of the endoscope feed.
pub type RgbFrame<const W: usize, const H: usize> = Image<Rgb8, W, H>;

/// What a source reports with each frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct VideoFrameMeta {
    /// The source's frame number (consecutive frames differ by 1).
    pub number: u64,
    /// Capture time, µs.
    pub timestamp_us: u64,
}

/// A source of RGB video frames (a capture card, a frame folder, a decoder).
pub trait RgbFrameSource<const W: usize, const H: usize> {
    /// The source's error.
    type Error: fmt::Debug;

    /// The nominal frame period, µs (e.g. 33 333 at 30 fps).
    fn frame_period_us(&self) -> u32;

    /// Fills `buf` with the next frame and returns its metadata, or `Ok(None)` at the end of the
    /// stream.
    fn next_frame(
        &mut self,
        buf: &mut RgbFrame<W, H>,
    ) -> Result<Option<VideoFrameMeta>, Self::Error>;
}

/// How dropped frames are recognised.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct DropParams {
    /// A timestamp step longer than this many frame periods means frames were lost; the number
    /// lost is the step in periods, rounded, minus one. Default 1.5 (a half-period of jitter is
    /// tolerated).
    pub gap_tolerance: f32,
}

impl DropParams {
    /// The documented defaults.
    pub const DEFAULT: Self = Self { gap_tolerance: 1.5 };
}

impl Default for DropParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Why the feed produced no frame.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum FeedError<E> {
    /// The source failed.
    Source(E),
    /// The frame's number or timestamp is not after the previous frame's (repeated or
    /// reordered); the frame is skipped and the feed goes on from the previous one.
    NotAfter {
        /// The previous frame.
        previous: VideoFrameMeta,
        /// The rejected frame.
        frame: VideoFrameMeta,
    },
}

impl<E: fmt::Debug> fmt::Display for FeedError<E> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Source(e) => write!(f, "endoscope source: {e:?}"),
            Self::NotAfter { previous, frame } => write!(
                f,
                "frame {} at {} µs does not follow frame {} at {} µs",
                frame.number, frame.timestamp_us, previous.number, previous.timestamp_us
            ),
        }
    }
}

impl<E: fmt::Debug> core::error::Error for FeedError<E> {}

/// Counts since the feed began.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct FeedStats {
    /// Frames delivered.
    pub frames: u64,
    /// Frames lost before delivered ones.
    pub dropped: u64,
    /// Frames rejected as repeated or reordered.
    pub rejected: u64,
}

/// A delivered frame's metadata and what was lost before it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct FeedFrame {
    /// The source's metadata.
    pub meta: VideoFrameMeta,
    /// Frames lost between the previous delivered frame and this one.
    pub dropped_before: u64,
}

/// Dropped-frame detection on a stream of frame metadata (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DropDetector {
    params: DropParams,
    period_us: u32,
    last: Option<VideoFrameMeta>,
    stats: FeedStats,
}

impl DropDetector {
    /// A detector for a stream of nominal period `period_us` (at least 1).
    pub const fn new(period_us: u32, params: DropParams) -> Self {
        Self {
            params,
            period_us: if period_us == 0 { 1 } else { period_us },
            last: None,
            stats: FeedStats {
                frames: 0,
                dropped: 0,
                rejected: 0,
            },
        }
    }

    /// The counts so far.
    pub const fn stats(&self) -> FeedStats {
        self.stats
    }

    /// Checks the next frame: how many were lost before it, or why it is rejected.
    pub fn check(
        &mut self,
        meta: VideoFrameMeta,
    ) -> Result<u64, FeedError<core::convert::Infallible>> {
        let lost = match self.last {
            None => 0,
            Some(prev) => {
                if meta.number <= prev.number || meta.timestamp_us <= prev.timestamp_us {
                    self.stats.rejected += 1;
                    return Err(FeedError::NotAfter {
                        previous: prev,
                        frame: meta,
                    });
                }
                let by_number = meta.number - prev.number - 1;
                let periods =
                    (meta.timestamp_us - prev.timestamp_us) as f64 / f64::from(self.period_us);
                let by_time = if periods > f64::from(self.params.gap_tolerance) {
                    // Rounded to the nearest whole number of periods (no float intrinsics in no_std).
                    ((periods + 0.5) as u64).saturating_sub(1)
                } else {
                    0
                };
                by_number.max(by_time)
            }
        };
        self.last = Some(meta);
        self.stats.frames += 1;
        self.stats.dropped += lost;
        Ok(lost)
    }
}

/// A source with dropped-frame detection.
#[derive(Debug)]
pub struct EndoscopeFeed<S> {
    source: S,
    detector: DropDetector,
}

impl<S> EndoscopeFeed<S> {
    /// Wraps `source` with `params`, for the source's own frame period.
    pub fn new<const W: usize, const H: usize>(source: S, params: DropParams) -> Self
    where
        S: RgbFrameSource<W, H>,
    {
        let detector = DropDetector::new(source.frame_period_us(), params);
        Self { source, detector }
    }

    /// The counts so far.
    pub fn stats(&self) -> FeedStats {
        self.detector.stats()
    }

    /// The source.
    pub fn source(&self) -> &S {
        &self.source
    }

    /// The next frame into `buf` with what was lost before it; `Ok(None)` at the end. A rejected
    /// frame leaves `buf` holding it, and the next call goes on.
    pub fn next<const W: usize, const H: usize>(
        &mut self,
        buf: &mut RgbFrame<W, H>,
    ) -> Result<Option<FeedFrame>, FeedError<S::Error>>
    where
        S: RgbFrameSource<W, H>,
    {
        let Some(meta) = self.source.next_frame(buf).map_err(FeedError::Source)? else {
            return Ok(None);
        };
        match self.detector.check(meta) {
            Ok(dropped_before) => Ok(Some(FeedFrame {
                meta,
                dropped_before,
            })),
            Err(FeedError::NotAfter { previous, frame }) => {
                Err(FeedError::NotAfter { previous, frame })
            }
            Err(FeedError::Source(never)) => match never {},
        }
    }
}

#[cfg(feature = "std")]
pub use folder::{FolderError, FrameFolder};

#[cfg(feature = "std")]
#[path = "endoscope_folder.rs"]
mod folder;

#[cfg(test)]
#[path = "endoscope_tests.rs"]
mod tests;

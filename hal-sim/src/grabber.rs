//! Replay grabbers: simulated detector planes that serve a recording's frames on trigger.
//!
//! A [`ReplayGrabber`] watches its plane's exposure line through a [`PinProbe`]. The `k`-th rising
//! edge it sees (from 0) exposes recording frame `k`: the frame becomes ready
//! [`ReplayParams::readout_us`] after the edge and carries the detector's metadata, sequence id `k`
//! (the rule of `vesselnav_drivers::grabber`), an exposure timestamp and
//! [`ReplayParams::exposure_us`]. Plane A's timestamp is the edge's time; plane B's adds the
//! recording's own B-minus-A offset of that frame (biplane systems often expose the planes
//! alternately, see [`crate::phantom::sequence`]), and its frame is ready that much later too. Gaps in the recording's own sequence ids are not replayed: a
//! recording is a list of good pairs, and faults are added by [`crate::faults`]. After the
//! recording's last frame a trigger exposes nothing (the grabber stays silent).
//!
//! Both planes of a recording share one [`ReplayDeck`], which decodes each frame pair once.

use crate::pins::PinProbe;
use crate::recording::{Recording, RecordingError};
use std::sync::{Arc, Mutex};
use vesselnav_core::clock::Clock;
use vesselnav_core::image::ImageU16;
use vesselnav_drivers::grabber::{FrameGrabber, FrameMeta, GrabError, Plane};

/// Timing of a simulated detector.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReplayParams {
    /// Time from the trigger's rising edge until the frame is ready in the grabber. Default
    /// 5 000 µs (exposure plus readout of a flat panel at cine rates).
    pub readout_us: u64,
    /// Exposure duration reported in the metadata. Default 4 000 µs.
    pub exposure_us: u32,
}

impl ReplayParams {
    /// The documented defaults.
    pub const DEFAULT: Self = Self {
        readout_us: 5_000,
        exposure_us: 4_000,
    };
}

impl Default for ReplayParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

#[derive(Debug, Default)]
struct Cached {
    index: Option<usize>,
    a: Vec<u16>,
    b: Vec<u16>,
    decodes: usize,
    failed: Option<usize>,
    failed_frames: usize,
    first_failure: Option<String>,
}

/// A recording shared by the two planes' grabbers; decodes the last requested pair once.
#[derive(Debug)]
pub struct ReplayDeck {
    recording: Recording,
    cache: Mutex<Cached>,
}

impl ReplayDeck {
    /// Wraps an opened recording.
    pub fn new(recording: Recording) -> Arc<Self> {
        Arc::new(Self {
            recording,
            cache: Mutex::new(Cached::default()),
        })
    }

    /// The recording.
    pub fn recording(&self) -> &Recording {
        &self.recording
    }

    /// Frame pairs decoded so far (each pair once when both planes ask for the same frame).
    pub fn decodes(&self) -> usize {
        self.cache.lock().unwrap_or_else(|e| e.into_inner()).decodes
    }

    /// Frames of the recording that could not be decoded so far, and the first one's error: a
    /// broken recording, as opposed to an injected fault.
    pub fn decode_failures(&self) -> (usize, Option<String>) {
        let c = self.cache.lock().unwrap_or_else(|e| e.into_inner());
        (c.failed_frames, c.first_failure.clone())
    }

    /// The recording's timestamp of `plane` minus that of plane A in frame `index` (0 for A), or
    /// `None` past the end.
    pub fn plane_offset_us(&self, index: usize, plane: Plane) -> Option<i64> {
        let m = self.recording.frame_meta(index)?;
        Some(match plane {
            Plane::A => 0,
            Plane::B => m.b.timestamp_us as i64 - m.a.timestamp_us as i64,
        })
    }

    /// Copies plane `plane` of frame `index` into `out`.
    pub fn copy_plane(
        &self,
        index: usize,
        plane: Plane,
        out: &mut [u16],
    ) -> Result<(), RecordingError> {
        let mut c = self.cache.lock().unwrap_or_else(|e| e.into_inner());
        if c.index != Some(index) {
            let (a, b) = match self.recording.load_frame_vec(index) {
                Ok(pair) => pair,
                Err(e) => {
                    c.index = None;
                    // Both planes ask for the same frame: count it once.
                    if c.failed != Some(index) {
                        c.failed = Some(index);
                        c.failed_frames += 1;
                        c.first_failure
                            .get_or_insert_with(|| format!("frame {index}: {e}"));
                    }
                    return Err(e);
                }
            };
            c.a = a;
            c.b = b;
            c.index = Some(index);
            c.decodes += 1;
        }
        let src = match plane {
            Plane::A => &c.a,
            Plane::B => &c.b,
        };
        if src.len() != out.len() {
            let (w, h) = self.recording.size();
            return Err(RecordingError::SizeMismatch {
                what: "buffer".into(),
                expected: (w, h),
                got: (out.len() as u32, 1),
            });
        }
        out.copy_from_slice(src);
        Ok(())
    }
}

#[derive(Debug, Clone, Copy)]
struct Exposure {
    index: u64,
    at_us: u64,
}

/// One plane of a replayed recording; see the module documentation.
#[derive(Debug)]
pub struct ReplayGrabber<C> {
    deck: Arc<ReplayDeck>,
    plane: Plane,
    exposure_line: PinProbe,
    clock: C,
    params: ReplayParams,
    seen_rises: u64,
    pending: Option<Exposure>,
    armed: bool,
}

impl<C: Clock> ReplayGrabber<C> {
    /// Plane `plane` of `deck`, exposed by rising edges on `exposure_line`, timed by `clock`.
    pub fn new(
        deck: Arc<ReplayDeck>,
        plane: Plane,
        exposure_line: PinProbe,
        clock: C,
        params: ReplayParams,
    ) -> Self {
        let seen_rises = exposure_line.rises().0;
        Self {
            deck,
            plane,
            exposure_line,
            clock,
            params,
            seen_rises,
            pending: None,
            armed: false,
        }
    }

    /// Latches a new rising edge of the exposure line. A second edge before the first frame was
    /// collected overwrites it (the overrun is reported at the next grab).
    fn watch(&mut self) -> Result<(), GrabError> {
        let (rises, last) = self.exposure_line.rises();
        if rises == self.seen_rises {
            return Ok(());
        }
        let overrun = rises - self.seen_rises > 1 || self.pending.is_some();
        self.seen_rises = rises;
        self.pending = Some(Exposure {
            index: rises - 1,
            at_us: last.unwrap_or(0),
        });
        if overrun {
            return Err(GrabError::Overrun);
        }
        Ok(())
    }
}

impl<C: Clock, const W: usize, const H: usize> FrameGrabber<W, H> for ReplayGrabber<C> {
    fn arm(&mut self) -> Result<(), GrabError> {
        self.armed = true;
        Ok(())
    }

    fn try_grab(&mut self, buf: &mut ImageU16<W, H>) -> Result<Option<FrameMeta>, GrabError> {
        if !self.armed {
            return Err(GrabError::NotArmed);
        }
        self.watch()?;
        let Some(exp) = self.pending else {
            return Ok(None);
        };
        let index = usize::try_from(exp.index).unwrap_or(usize::MAX);
        let Some(offset_us) = self.deck.plane_offset_us(index, self.plane) else {
            // Past the recording's end: nothing is exposed.
            self.pending = None;
            return Ok(None);
        };
        let exposed_us = exp.at_us.saturating_add_signed(offset_us);
        if self.clock.now_us() < exposed_us.saturating_add(self.params.readout_us) {
            return Ok(None);
        }
        self.pending = None;
        self.deck
            .copy_plane(index, self.plane, buf.as_mut_slice())
            .map_err(|e| match e {
                RecordingError::SizeMismatch { .. } => GrabError::SizeMismatch,
                _ => GrabError::Hardware,
            })?;
        Ok(Some(FrameMeta {
            sequence: exp.index as u32,
            timestamp_us: exposed_us,
            exposure_us: self.params.exposure_us,
        }))
    }
}

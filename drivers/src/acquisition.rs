//! Synchronised biplane acquisition: one trigger, two frames, one verdict.
//!
//! [`BiplaneAcquisition::acquire`] runs one cycle:
//! 1. arms both grabbers;
//! 2. fires both exposure lines together ([`BiplaneTrigger::fire`]);
//! 3. polls both planes (frame-valid line, then [`FrameGrabber::try_grab`]) every
//!    [`AcquisitionParams::poll_interval_us`] until both frames are in or
//!    [`AcquisitionParams::timeout_us`] has passed since the trigger;
//! 4. checks the pair and returns either a [`BiplanePair`] or one [`AcquireError`].
//!
//! Cycle `n` (counted from 0 since construction or [`BiplaneAcquisition::reset`]) expects
//! detector sequence id `n` on each plane (see [`crate::grabber`]). With that rule every frame is
//! classified once:
//! - sequence `n`: this cycle's frame;
//! - lower and equal to the plane's last accepted id: a **duplicated** frame (the detector sent
//!   its previous buffer again);
//! - lower otherwise: a **stale** frame (it missed its own cycle's timeout, which was already
//!   reported as dropped); discarded, counted in [`AcquisitionStats::stale_discarded`], and the
//!   wait goes on;
//! - higher: the detector counted a trigger the acquisition did not send: **desynchronised**; the
//!   plane's expected ids are re-based so the next cycle recovers.
//!
//! Each cycle yields exactly one outcome, so `ok + dropped + corrupt + duplicated + desync + late +
//! errors == cycles` in [`AcquisitionStats`]. When several faults hit one cycle the first in that
//! list wins. Nothing persists from a failed cycle except the re-basing, so the next trigger
//! starts clean.
//!
//! Work per cycle: at most `timeout_us / poll_interval_us + 1` polls of two planes, plus two frame
//! copies done by the grabbers. No allocation.

use crate::grabber::{FrameGrabber, FrameMeta, GrabError, Plane};
use crate::trigger::{BiplaneTrigger, TriggerError};
use core::fmt;
use embedded_hal::delay::DelayNs;
use vesselnav_core::clock::Clock;
use vesselnav_core::image::ImageU16;

/// Timing parameters of an acquisition cycle, in microseconds.
///
/// Defaults suit biplane cine at up to 15 frames per second (a 66.7 ms period): a frame must
/// arrive within one period, is late after half of it, and the two planes' exposure timestamps
/// may differ from their expected offset by at most 0.5 ms (both lines are fired by consecutive
/// pin writes, so a larger error means a detector latched a different trigger).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct AcquisitionParams {
    /// Width of the exposure trigger pulse. Default 100 µs.
    pub pulse_width_us: u32,
    /// How long to wait for both frames after the trigger before declaring a drop. Default 66 666 µs.
    pub timeout_us: u32,
    /// Frames arriving later than this after the trigger are reported late. Default 33 333 µs.
    pub late_after_us: u32,
    /// Largest accepted deviation of the planes' timestamp difference (B minus A) from
    /// `expected_skew_us`. Default 500 µs.
    pub max_skew_us: u32,
    /// Expected timestamp of B minus timestamp of A, µs: 0 when one pulse exposes both planes,
    /// the plane-B delay on systems that expose the planes alternately. Default 0.
    pub expected_skew_us: i32,
    /// Pause between two polls of the grabbers. Default 100 µs. Must be at least 1.
    pub poll_interval_us: u32,
}

impl AcquisitionParams {
    /// The documented defaults.
    pub const DEFAULT: Self = Self {
        pulse_width_us: 100,
        timeout_us: 66_666,
        late_after_us: 33_333,
        max_skew_us: 500,
        expected_skew_us: 0,
        poll_interval_us: 100,
    };

    /// The largest number of polls one cycle makes.
    pub const fn max_polls(&self) -> u32 {
        self.timeout_us / self.poll_interval_us + 1
    }
}

impl Default for AcquisitionParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Rejected [`AcquisitionParams`].
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ParamsError {
    /// `poll_interval_us` is 0.
    ZeroPollInterval,
    /// `late_after_us` exceeds `timeout_us`.
    LateAfterTimeout,
}

impl fmt::Display for ParamsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::ZeroPollInterval => "poll interval must be at least 1 µs",
            Self::LateAfterTimeout => "late threshold exceeds the timeout",
        })
    }
}

impl core::error::Error for ParamsError {}

/// Which planes a fault concerns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Planes {
    /// Plane A only.
    A,
    /// Plane B only.
    B,
    /// Both planes.
    Both,
}

impl Planes {
    fn from_flags(a: bool, b: bool) -> Option<Self> {
        match (a, b) {
            (true, true) => Some(Self::Both),
            (true, false) => Some(Self::A),
            (false, true) => Some(Self::B),
            (false, false) => None,
        }
    }
}

impl fmt::Display for Planes {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::A => "A",
            Self::B => "B",
            Self::Both => "A and B",
        })
    }
}

/// A good cycle: both frames are in the caller's buffers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct BiplanePair {
    /// Cycle number (trigger count from 0); equals the frame index when replaying a recording.
    pub cycle: u32,
    /// Plane A's frame metadata.
    pub a: FrameMeta,
    /// Plane B's frame metadata.
    pub b: FrameMeta,
    /// Clock time of the trigger, µs.
    pub triggered_at_us: u64,
    /// Time from the trigger until the later of the two frames was collected, µs.
    pub latency_us: u32,
}

/// Why a cycle produced no pair. Every variant carries the cycle it belongs to.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum AcquireError {
    /// No frame arrived within the timeout.
    Dropped {
        /// The cycle.
        cycle: u32,
        /// The planes whose frame is missing.
        planes: Planes,
    },
    /// A frame failed its integrity check.
    Corrupt {
        /// The cycle.
        cycle: u32,
        /// The plane.
        plane: Plane,
    },
    /// A plane delivered its previous frame again.
    Duplicated {
        /// The cycle.
        cycle: u32,
        /// The plane.
        plane: Plane,
        /// The repeated sequence id.
        sequence: u32,
    },
    /// The frames' sequence ids or timestamps disagree. Both buffers hold the frames received.
    Desynchronised {
        /// The cycle.
        cycle: u32,
        /// Plane A's sequence id.
        sequence_a: u32,
        /// Plane B's sequence id.
        sequence_b: u32,
        /// Timestamp of B minus timestamp of A, µs.
        skew_us: i64,
    },
    /// Both frames arrived and agree, but after [`AcquisitionParams::late_after_us`]. Both buffers
    /// hold a consistent pair the caller may still use.
    Late {
        /// The cycle.
        cycle: u32,
        /// The plane that arrived last.
        plane: Plane,
        /// Time from trigger to its arrival, µs.
        latency_us: u32,
    },
    /// A grabber failed (other than a corrupt frame).
    Grabber {
        /// The cycle.
        cycle: u32,
        /// The plane.
        plane: Plane,
        /// The grabber's error.
        error: GrabError,
    },
    /// A trigger line failed.
    Trigger {
        /// The cycle.
        cycle: u32,
        /// The line's error.
        error: TriggerError,
    },
}

impl AcquireError {
    /// The cycle this error belongs to.
    pub const fn cycle(&self) -> u32 {
        match *self {
            Self::Dropped { cycle, .. }
            | Self::Corrupt { cycle, .. }
            | Self::Duplicated { cycle, .. }
            | Self::Desynchronised { cycle, .. }
            | Self::Late { cycle, .. }
            | Self::Grabber { cycle, .. }
            | Self::Trigger { cycle, .. } => cycle,
        }
    }
}

impl fmt::Display for AcquireError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Dropped { cycle, planes } => write!(f, "cycle {cycle}: frame dropped ({planes})"),
            Self::Corrupt { cycle, plane } => write!(f, "cycle {cycle}: corrupt frame on {plane}"),
            Self::Duplicated {
                cycle,
                plane,
                sequence,
            } => write!(f, "cycle {cycle}: plane {plane} repeated frame {sequence}"),
            Self::Desynchronised {
                cycle,
                sequence_a,
                sequence_b,
                skew_us,
            } => write!(
                f,
                "cycle {cycle}: planes out of sync (sequence {sequence_a}/{sequence_b}, skew {skew_us} µs)"
            ),
            Self::Late {
                cycle,
                plane,
                latency_us,
            } => write!(f, "cycle {cycle}: plane {plane} late by {latency_us} µs"),
            Self::Grabber {
                cycle,
                plane,
                error,
            } => write!(f, "cycle {cycle}: plane {plane}: {error}"),
            Self::Trigger { cycle, error } => write!(f, "cycle {cycle}: {error}"),
        }
    }
}

impl core::error::Error for AcquireError {}

/// Counts of cycle outcomes since construction or [`BiplaneAcquisition::reset`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct AcquisitionStats {
    /// Cycles run.
    pub cycles: u32,
    /// Cycles that returned a pair.
    pub ok: u32,
    /// [`AcquireError::Dropped`] outcomes.
    pub dropped: u32,
    /// [`AcquireError::Corrupt`] outcomes.
    pub corrupt: u32,
    /// [`AcquireError::Duplicated`] outcomes.
    pub duplicated: u32,
    /// [`AcquireError::Desynchronised`] outcomes.
    pub desync: u32,
    /// [`AcquireError::Late`] outcomes.
    pub late: u32,
    /// [`AcquireError::Grabber`] and [`AcquireError::Trigger`] outcomes.
    pub errors: u32,
    /// Frames from earlier cycles received and discarded (not an outcome of their own).
    pub stale_discarded: u32,
}

#[derive(Clone, Copy)]
enum Slot {
    Pending,
    Got { meta: FrameMeta, arrival_us: u32 },
    Ahead { meta: FrameMeta, arrival_us: u32 },
    Duplicated(u32),
    Corrupt,
}

/// Drives two grabbers and the trigger lines in lock-step. See the module documentation.
///
/// ```ignore
/// let mut acq = BiplaneAcquisition::new(grab_a, grab_b, lines, delay, clock, AcquisitionParams::DEFAULT)?;
/// match acq.acquire(&mut frame_a, &mut frame_b) {
///     Ok(pair) => { /* run the pipeline on frame_a, frame_b */ }
///     Err(e) => { /* report e at e.cycle(); the next call starts a fresh cycle */ }
/// }
/// ```
#[derive(Debug)]
pub struct BiplaneAcquisition<GA, GB, T, D, C> {
    grab_a: GA,
    grab_b: GB,
    trigger: T,
    delay: D,
    clock: C,
    params: AcquisitionParams,
    cycle: u32,
    offset: [u32; 2],
    last_seq: [Option<u32>; 2],
    stats: AcquisitionStats,
}

impl<GA, GB, T, D, C> BiplaneAcquisition<GA, GB, T, D, C>
where
    T: BiplaneTrigger,
    D: DelayNs,
    C: Clock,
{
    /// Builds an acquisition from its parts; the first cycle is number 0.
    pub fn new(
        grab_a: GA,
        grab_b: GB,
        trigger: T,
        delay: D,
        clock: C,
        params: AcquisitionParams,
    ) -> Result<Self, ParamsError> {
        if params.poll_interval_us == 0 {
            return Err(ParamsError::ZeroPollInterval);
        }
        if params.late_after_us > params.timeout_us {
            return Err(ParamsError::LateAfterTimeout);
        }
        Ok(Self {
            grab_a,
            grab_b,
            trigger,
            delay,
            clock,
            params,
            cycle: 0,
            offset: [0; 2],
            last_seq: [None; 2],
            stats: AcquisitionStats::default(),
        })
    }

    /// The parameters in use.
    pub fn params(&self) -> &AcquisitionParams {
        &self.params
    }

    /// The number the next cycle will carry.
    pub fn next_cycle(&self) -> u32 {
        self.cycle
    }

    /// Outcome counts so far.
    pub fn stats(&self) -> &AcquisitionStats {
        &self.stats
    }

    /// The clock the acquisition timestamps with.
    pub fn clock(&self) -> &C {
        &self.clock
    }

    /// Restarts numbering at cycle 0 and clears the statistics; call it after resetting the
    /// detectors' sequence counters.
    pub fn reset(&mut self) {
        self.cycle = 0;
        self.offset = [0; 2];
        self.last_seq = [None; 2];
        self.stats = AcquisitionStats::default();
    }

    /// Gives the parts back.
    pub fn into_parts(self) -> (GA, GB, T, D, C) {
        (
            self.grab_a,
            self.grab_b,
            self.trigger,
            self.delay,
            self.clock,
        )
    }

    /// Runs one cycle, writing plane A's frame into `frame_a` and plane B's into `frame_b`.
    ///
    /// Returns the pair or the cycle's single fault; either way the cycle counter advances, so
    /// the next call fires the next trigger. Polls at most [`AcquisitionParams::max_polls`] times.
    pub fn acquire<const W: usize, const H: usize>(
        &mut self,
        frame_a: &mut ImageU16<W, H>,
        frame_b: &mut ImageU16<W, H>,
    ) -> Result<BiplanePair, AcquireError>
    where
        GA: FrameGrabber<W, H>,
        GB: FrameGrabber<W, H>,
    {
        let cycle = self.cycle;
        self.cycle = self.cycle.wrapping_add(1);
        self.stats.cycles = self.stats.cycles.wrapping_add(1);
        let result = self.run_cycle(cycle, frame_a, frame_b);
        let s = &mut self.stats;
        let counter = match &result {
            Ok(_) => &mut s.ok,
            Err(AcquireError::Dropped { .. }) => &mut s.dropped,
            Err(AcquireError::Corrupt { .. }) => &mut s.corrupt,
            Err(AcquireError::Duplicated { .. }) => &mut s.duplicated,
            Err(AcquireError::Desynchronised { .. }) => &mut s.desync,
            Err(AcquireError::Late { .. }) => &mut s.late,
            Err(_) => &mut s.errors,
        };
        *counter = counter.wrapping_add(1);
        result
    }

    fn run_cycle<const W: usize, const H: usize>(
        &mut self,
        cycle: u32,
        frame_a: &mut ImageU16<W, H>,
        frame_b: &mut ImageU16<W, H>,
    ) -> Result<BiplanePair, AcquireError>
    where
        GA: FrameGrabber<W, H>,
        GB: FrameGrabber<W, H>,
    {
        let grabber_err = |plane, error| AcquireError::Grabber {
            cycle,
            plane,
            error,
        };
        self.grab_a.arm().map_err(|e| grabber_err(Plane::A, e))?;
        self.grab_b.arm().map_err(|e| grabber_err(Plane::B, e))?;
        let t0 = self.clock.now_us();
        self.trigger
            .fire(&mut self.delay, self.params.pulse_width_us)
            .map_err(|error| AcquireError::Trigger { cycle, error })?;

        let mut slots = [Slot::Pending; 2];
        for _ in 0..self.params.max_polls() {
            for plane in Plane::BOTH {
                let i = plane.index();
                if !matches!(slots[i], Slot::Pending) {
                    continue;
                }
                let valid = self
                    .trigger
                    .frame_valid(plane)
                    .map_err(|error| AcquireError::Trigger { cycle, error })?;
                if !valid {
                    continue;
                }
                let grabbed = match plane {
                    Plane::A => self.grab_a.try_grab(frame_a),
                    Plane::B => self.grab_b.try_grab(frame_b),
                };
                let arrival_us = elapsed_us(t0, self.clock.now_us());
                slots[i] = match grabbed {
                    Ok(None) => Slot::Pending,
                    Ok(Some(meta)) => self.classify(cycle, plane, meta, arrival_us),
                    Err(GrabError::Corrupt { .. }) => Slot::Corrupt,
                    Err(error) => return Err(grabber_err(plane, error)),
                };
            }
            if !slots.iter().any(|s| matches!(s, Slot::Pending)) {
                break;
            }
            if elapsed_us(t0, self.clock.now_us()) >= self.params.timeout_us {
                break;
            }
            self.delay.delay_us(self.params.poll_interval_us);
        }
        self.verdict(cycle, t0, slots)
    }

    /// Sorts one received frame into its slot state (see the module documentation).
    fn classify(&mut self, cycle: u32, plane: Plane, meta: FrameMeta, arrival_us: u32) -> Slot {
        let i = plane.index();
        let expected = cycle.wrapping_add(self.offset[i]);
        // Wrapping distance: sequence ids are compared modulo 2^32.
        let ahead = meta.sequence.wrapping_sub(expected) as i32;
        if ahead == 0 {
            self.last_seq[i] = Some(meta.sequence);
            Slot::Got { meta, arrival_us }
        } else if ahead < 0 {
            if self.last_seq[i] == Some(meta.sequence) {
                Slot::Duplicated(meta.sequence)
            } else {
                self.stats.stale_discarded = self.stats.stale_discarded.wrapping_add(1);
                Slot::Pending
            }
        } else {
            // Re-base so that the next cycle expects the id after this one.
            self.offset[i] = self.offset[i].wrapping_add(ahead as u32);
            self.last_seq[i] = Some(meta.sequence);
            Slot::Ahead { meta, arrival_us }
        }
    }

    fn verdict(&self, cycle: u32, t0: u64, slots: [Slot; 2]) -> Result<BiplanePair, AcquireError> {
        let pending = |i: usize| matches!(slots[i], Slot::Pending);
        if let Some(planes) = Planes::from_flags(pending(0), pending(1)) {
            return Err(AcquireError::Dropped { cycle, planes });
        }
        for plane in Plane::BOTH {
            if matches!(slots[plane.index()], Slot::Corrupt) {
                return Err(AcquireError::Corrupt { cycle, plane });
            }
        }
        for plane in Plane::BOTH {
            if let Slot::Duplicated(sequence) = slots[plane.index()] {
                return Err(AcquireError::Duplicated {
                    cycle,
                    plane,
                    sequence,
                });
            }
        }
        let (a, arr_a, a_ahead) = received(slots[0]);
        let (b, arr_b, b_ahead) = received(slots[1]);
        let skew_us = b.timestamp_us as i64 - a.timestamp_us as i64;
        let skew_error = skew_us.saturating_sub(i64::from(self.params.expected_skew_us));
        if a_ahead || b_ahead || skew_error.unsigned_abs() > u64::from(self.params.max_skew_us) {
            return Err(AcquireError::Desynchronised {
                cycle,
                sequence_a: a.sequence,
                sequence_b: b.sequence,
                skew_us,
            });
        }
        let (plane, latency_us) = if arr_b > arr_a {
            (Plane::B, arr_b)
        } else {
            (Plane::A, arr_a)
        };
        if latency_us > self.params.late_after_us {
            return Err(AcquireError::Late {
                cycle,
                plane,
                latency_us,
            });
        }
        Ok(BiplanePair {
            cycle,
            a,
            b,
            triggered_at_us: t0,
            latency_us,
        })
    }
}

/// The metadata, arrival time and "ahead" flag of a resolved slot (only `Got`/`Ahead` reach here).
fn received(slot: Slot) -> (FrameMeta, u32, bool) {
    match slot {
        Slot::Got { meta, arrival_us } => (meta, arrival_us, false),
        Slot::Ahead { meta, arrival_us } => (meta, arrival_us, true),
        _ => (FrameMeta::default(), 0, true),
    }
}

fn elapsed_us(t0: u64, now: u64) -> u32 {
    u32::try_from(now.saturating_sub(t0)).unwrap_or(u32::MAX)
}

#[cfg(test)]
#[path = "acquisition_tests.rs"]
mod tests;

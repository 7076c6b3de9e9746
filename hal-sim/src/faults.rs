//! Seeded fault injection for frame grabbers: a wrapper that drops, delays, duplicates, corrupts
//! or desynchronises the frames of chosen cycles.
//!
//! A [`FaultSchedule`] says which cycle suffers which [`Fault`] on which plane: at most one fault
//! per cycle, so every faulty cycle has exactly one expected outcome ([`Fault::outcome`]) and a
//! report can count each fault once. Schedules are written out ([`FaultSchedule::from_list`], for
//! tests with faults at known frames) or drawn from [`FaultRates`] and a seed
//! ([`FaultSchedule::seeded`]; cycle `k`'s draw depends only on the seed and `k`). Both planes'
//! [`Faulty`] wrappers share one schedule and each applies the faults of its own plane; the cycle
//! number is the count of [`FrameGrabber::arm`] calls, which the acquisition makes once per cycle.

use crate::phantom::rng::Rng;
use std::collections::BTreeMap;
use std::fmt;
use std::sync::Arc;
use vesselnav_core::image::ImageU16;
use vesselnav_drivers::grabber::{pixel_crc32, FrameGrabber, FrameMeta, GrabError, Plane};

/// What goes wrong with one plane's frame in one cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Fault {
    /// The frame never arrives.
    Drop,
    /// The frame arrives [`FaultParams::late_us`] after it was ready.
    Late,
    /// The detector sends its previous frame again instead of this one.
    Duplicate,
    /// One bit of one pixel flips on the link; the integrity check fails.
    Corrupt,
    /// The frame's exposure timestamp is off by [`FaultParams::desync_skew_us`].
    Desync,
}

/// The acquisition outcome a fault leads to (the name of the `AcquireError` variant).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// `AcquireError::Dropped`.
    Dropped,
    /// `AcquireError::Late`.
    Late,
    /// `AcquireError::Duplicated`.
    Duplicated,
    /// `AcquireError::Corrupt`.
    Corrupt,
    /// `AcquireError::Desynchronised`.
    Desynchronised,
}

impl Fault {
    /// The acquisition outcome this fault produces when it hits a cycle alone.
    pub const fn outcome(self) -> Outcome {
        match self {
            Fault::Drop => Outcome::Dropped,
            Fault::Late => Outcome::Late,
            Fault::Duplicate => Outcome::Duplicated,
            Fault::Corrupt => Outcome::Corrupt,
            Fault::Desync => Outcome::Desynchronised,
        }
    }
}

/// Per-cycle probabilities of each fault; their sum must not exceed 1.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FaultRates {
    /// Probability of [`Fault::Drop`].
    pub drop: f64,
    /// Probability of [`Fault::Late`].
    pub late: f64,
    /// Probability of [`Fault::Duplicate`].
    pub duplicate: f64,
    /// Probability of [`Fault::Corrupt`].
    pub corrupt: f64,
    /// Probability of [`Fault::Desync`].
    pub desync: f64,
}

impl FaultRates {
    fn table(&self) -> [(Fault, f64); 5] {
        [
            (Fault::Drop, self.drop),
            (Fault::Late, self.late),
            (Fault::Duplicate, self.duplicate),
            (Fault::Corrupt, self.corrupt),
            (Fault::Desync, self.desync),
        ]
    }
}

/// Sizes of the injected faults.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FaultParams {
    /// Extra delay of a late frame. Default 40 000 µs: past the acquisition's default late
    /// threshold (33 333 µs) and, with the default 5 ms readout, within its timeout (66 666 µs).
    pub late_us: u64,
    /// Timestamp error of a desynchronised frame. Default 2 000 µs (4× the default skew bound).
    pub desync_skew_us: u64,
}

impl FaultParams {
    /// The documented defaults.
    pub const DEFAULT: Self = Self {
        late_us: 40_000,
        desync_skew_us: 2_000,
    };
}

impl Default for FaultParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// A schedule that cannot be built.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ScheduleError {
    /// A rate is negative or not finite, or the rates add up to more than 1.
    BadRates,
    /// Two faults were listed for one cycle.
    TwoFaults(u32),
    /// A duplicate was listed for cycle 0, which has no previous frame.
    DuplicateAtStart,
}

impl fmt::Display for ScheduleError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BadRates => f.write_str("fault rates must be in [0, 1] and add up to at most 1"),
            Self::TwoFaults(c) => write!(f, "two faults listed for cycle {c}"),
            Self::DuplicateAtStart => f.write_str("cycle 0 cannot repeat a previous frame"),
        }
    }
}

impl std::error::Error for ScheduleError {}

/// Which cycles get which fault on which plane; see the module documentation.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct FaultSchedule {
    by_cycle: BTreeMap<u32, (Fault, Plane)>,
}

impl FaultSchedule {
    /// No faults.
    pub fn none() -> Self {
        Self::default()
    }

    /// The listed faults, `(cycle, fault, plane)`.
    pub fn from_list(list: &[(u32, Fault, Plane)]) -> Result<Self, ScheduleError> {
        let mut by_cycle = BTreeMap::new();
        for &(cycle, fault, plane) in list {
            if fault == Fault::Duplicate && cycle == 0 {
                return Err(ScheduleError::DuplicateAtStart);
            }
            if by_cycle.insert(cycle, (fault, plane)).is_some() {
                return Err(ScheduleError::TwoFaults(cycle));
            }
        }
        Ok(Self { by_cycle })
    }

    /// Draws a fault (or none) for each of `cycles` cycles with the given rates; the plane is A or
    /// B with equal odds. Cycle `k`'s draw comes from its own stream of `seed`, so it does not
    /// depend on `cycles`. A duplicate drawn for cycle 0 becomes no fault.
    pub fn seeded(rates: &FaultRates, seed: u64, cycles: u32) -> Result<Self, ScheduleError> {
        let table = rates.table();
        let sum: f64 = table.iter().map(|t| t.1).sum();
        if table.iter().any(|t| !(t.1 >= 0.0 && t.1 <= 1.0)) || !(sum <= 1.0 + 1e-12) {
            return Err(ScheduleError::BadRates);
        }
        let mut by_cycle = BTreeMap::new();
        for cycle in 0..cycles {
            let mut rng = Rng::stream(seed, u64::from(cycle));
            let u = rng.uniform();
            let plane = if rng.uniform() < 0.5 {
                Plane::A
            } else {
                Plane::B
            };
            let mut acc = 0.0;
            for (fault, p) in table {
                acc += p;
                if u < acc {
                    if !(fault == Fault::Duplicate && cycle == 0) {
                        by_cycle.insert(cycle, (fault, plane));
                    }
                    break;
                }
            }
        }
        Ok(Self { by_cycle })
    }

    /// The fault of `cycle`, if any.
    pub fn get(&self, cycle: u32) -> Option<(Fault, Plane)> {
        self.by_cycle.get(&cycle).copied()
    }

    /// All faults in cycle order.
    pub fn iter(&self) -> impl Iterator<Item = (u32, Fault, Plane)> + '_ {
        self.by_cycle.iter().map(|(&c, &(f, p))| (c, f, p))
    }

    /// Number of faulty cycles.
    pub fn len(&self) -> usize {
        self.by_cycle.len()
    }

    /// `true` when no cycle is faulty.
    pub fn is_empty(&self) -> bool {
        self.by_cycle.is_empty()
    }
}

/// A grabber wrapper applying `schedule`'s faults for `plane`; see the module documentation.
///
/// Timing of late frames uses the clock `C`; the wrapper keeps a copy of the last good frame (for
/// duplicates) and of a held late frame, two frame-sized buffers allocated at their first use and
/// reused after (no allocation per frame).
#[derive(Debug)]
pub struct Faulty<G, C> {
    inner: G,
    plane: Plane,
    schedule: Arc<FaultSchedule>,
    params: FaultParams,
    clock: C,
    seed: u64,
    arms: u32,
    /// A late frame's metadata and release time; its pixels are in `held_px`.
    held: Option<(FrameMeta, u64)>,
    held_px: Vec<u16>,
    last: Option<(FrameMeta, Vec<u16>)>,
}

impl<G, C: vesselnav_core::clock::Clock> Faulty<G, C> {
    /// Wraps `inner`, the grabber of `plane`. `seed` chooses the corrupted pixel and bit.
    pub fn new(
        inner: G,
        plane: Plane,
        schedule: Arc<FaultSchedule>,
        params: FaultParams,
        clock: C,
        seed: u64,
    ) -> Self {
        Self {
            inner,
            plane,
            schedule,
            params,
            clock,
            seed,
            arms: 0,
            held: None,
            held_px: Vec::new(),
            last: None,
        }
    }

    /// The wrapped grabber.
    pub fn inner(&self) -> &G {
        &self.inner
    }

    fn fault_now(&self) -> Option<Fault> {
        let cycle = self.arms.checked_sub(1)?;
        match self.schedule.get(cycle) {
            Some((f, p)) if p == self.plane => Some(f),
            _ => None,
        }
    }

    fn remember(&mut self, meta: FrameMeta, px: &[u16]) {
        match &mut self.last {
            Some((m, buf)) => {
                *m = meta;
                buf.copy_from_slice(px);
            }
            None => self.last = Some((meta, px.to_vec())),
        }
    }
}

impl<G, C, const W: usize, const H: usize> FrameGrabber<W, H> for Faulty<G, C>
where
    G: FrameGrabber<W, H>,
    C: vesselnav_core::clock::Clock,
{
    fn arm(&mut self) -> Result<(), GrabError> {
        self.arms = self.arms.wrapping_add(1);
        self.inner.arm()
    }

    fn try_grab(&mut self, buf: &mut ImageU16<W, H>) -> Result<Option<FrameMeta>, GrabError> {
        if let Some((meta, release_us)) = self.held {
            if self.clock.now_us() < release_us {
                return Ok(None);
            }
            self.held = None;
            let px = std::mem::take(&mut self.held_px);
            buf.copy_from_slice(&px)
                .map_err(|_| GrabError::SizeMismatch)?;
            self.remember(meta, &px);
            self.held_px = px;
            return Ok(Some(meta));
        }
        let Some(mut meta) = self.inner.try_grab(buf)? else {
            return Ok(None);
        };
        match self.fault_now() {
            None => {}
            Some(Fault::Drop) => return Ok(None),
            Some(Fault::Late) => {
                self.held_px.clear();
                self.held_px.extend_from_slice(buf.as_slice());
                self.held = Some((
                    meta,
                    self.clock.now_us().saturating_add(self.params.late_us),
                ));
                return Ok(None);
            }
            Some(Fault::Duplicate) => {
                if let Some((m, px)) = &self.last {
                    buf.copy_from_slice(px)
                        .map_err(|_| GrabError::SizeMismatch)?;
                    return Ok(Some(*m));
                }
            }
            Some(Fault::Corrupt) => {
                let sent = pixel_crc32(buf.as_slice());
                let mut rng =
                    Rng::stream(self.seed ^ u64::from(self.arms), self.plane.index() as u64);
                let px = buf.as_mut_slice();
                let i = rng.int(0, px.len() - 1);
                px[i] ^= 1 << rng.int(0, 15);
                if pixel_crc32(px) != sent {
                    return Err(GrabError::Corrupt {
                        sequence: meta.sequence,
                    });
                }
            }
            Some(Fault::Desync) => {
                meta.timestamp_us = meta.timestamp_us.saturating_add(self.params.desync_skew_us);
            }
        }
        self.remember(meta, buf.as_slice());
        Ok(Some(meta))
    }
}

//! A complete simulated biplane rig: a recording replayed by two grabbers behind fault wrappers,
//! exposed by simulated trigger lines, driven by the real `BiplaneAcquisition`.
//!
//! This is the hardware-in-the-loop setup of the replay command and of the integration tests: the
//! acquisition code under test is the one a controller runs; only the pins, the grabbers and time
//! are simulated.

use crate::faults::{FaultParams, FaultSchedule, Faulty};
use crate::grabber::{ReplayDeck, ReplayGrabber, ReplayParams};
use crate::pins::{PinProbe, SimOutputPin};
use crate::recording::Recording;
use embedded_hal::delay::DelayNs;
use std::sync::Arc;
use vesselnav_core::clock::Clock;
use vesselnav_drivers::acquisition::{AcquisitionParams, BiplaneAcquisition, ParamsError};
use vesselnav_drivers::grabber::Plane;
use vesselnav_drivers::trigger::{NoFrameValid, TriggerError, TriggerLines};

/// One simulated plane: a replay grabber behind a fault wrapper.
pub type SimGrabber<C> = Faulty<ReplayGrabber<C>, C>;

/// The simulated trigger lines (no frame-valid inputs: the grabbers are polled).
pub type SimTrigger<C> = TriggerLines<SimOutputPin<C>, SimOutputPin<C>, NoFrameValid, NoFrameValid>;

/// The acquisition over the simulated rig.
pub type SimAcquisition<C, D> =
    BiplaneAcquisition<SimGrabber<C>, SimGrabber<C>, SimTrigger<C>, D, C>;

/// Everything a rig is built from, with defaults.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RigParams {
    /// The acquisition's timing.
    pub acquisition: AcquisitionParams,
    /// The simulated detectors' timing.
    pub replay: ReplayParams,
    /// The sizes of injected faults.
    pub faults: FaultParams,
    /// Seed of the fault wrappers' own choices (which pixel a corruption hits).
    pub seed: u64,
}

impl RigParams {
    /// Defaults, with the acquisition expecting the plane offset of `recording`'s first frame.
    pub fn for_recording(recording: &Recording) -> Self {
        let mut p = Self::default();
        p.acquisition.expected_skew_us = recording
            .frame_meta(0)
            .map(|m| m.b.timestamp_us as i64 - m.a.timestamp_us as i64)
            .and_then(|d| i32::try_from(d).ok())
            .unwrap_or(0);
        p
    }
}

/// Why a rig could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RigError {
    /// The acquisition parameters are invalid.
    Params(ParamsError),
    /// The trigger lines could not be set idle.
    Trigger(TriggerError),
}

impl std::fmt::Display for RigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Params(e) => write!(f, "acquisition parameters: {e}"),
            Self::Trigger(e) => write!(f, "trigger lines: {e}"),
        }
    }
}

impl std::error::Error for RigError {}

/// The built rig: the acquisition and the probes of its two exposure lines.
#[derive(Debug)]
pub struct Rig<C, D> {
    /// The acquisition to call `acquire` on.
    pub acquisition: SimAcquisition<C, D>,
    /// Exposure line of plane A, as the detector sees it.
    pub exposure_a: PinProbe,
    /// Exposure line of plane B.
    pub exposure_b: PinProbe,
}

/// Builds a rig replaying `deck` with `schedule`'s faults, on `clock` and `delay`.
pub fn build<C: Clock + Clone, D: DelayNs>(
    deck: Arc<ReplayDeck>,
    schedule: Arc<FaultSchedule>,
    clock: C,
    delay: D,
    params: &RigParams,
) -> Result<Rig<C, D>, RigError> {
    let ea = SimOutputPin::new(clock.clone());
    let eb = SimOutputPin::new(clock.clone());
    let (exposure_a, exposure_b) = (ea.probe(), eb.probe());
    let plane = |plane: Plane, probe: &PinProbe| {
        let g = ReplayGrabber::new(
            Arc::clone(&deck),
            plane,
            probe.clone(),
            clock.clone(),
            params.replay,
        );
        Faulty::new(
            g,
            plane,
            Arc::clone(&schedule),
            params.faults,
            clock.clone(),
            params.seed,
        )
    };
    let ga = plane(Plane::A, &exposure_a);
    let gb = plane(Plane::B, &exposure_b);
    let lines = TriggerLines::new(ea, eb, NoFrameValid, NoFrameValid).map_err(RigError::Trigger)?;
    let acquisition = BiplaneAcquisition::new(ga, gb, lines, delay, clock, params.acquisition)
        .map_err(RigError::Params)?;
    Ok(Rig {
        acquisition,
        exposure_a,
        exposure_b,
    })
}

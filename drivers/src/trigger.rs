//! The biplane trigger lines on embedded-hal 1.0.
//!
//! Each plane has an exposure output (an [`OutputPin`], active high: a pulse starts that plane's
//! exposure) and a frame-valid input (an [`InputPin`], high while the grabber holds a complete
//! frame). [`TriggerLines::fire`] raises both exposure lines together, holds them for the pulse
//! width with a [`DelayNs`] and lowers them, so the planes expose within one pin-write of each
//! other. Boards without frame-valid lines pass [`NoFrameValid`], which always reads high (the
//! acquisition then polls the grabber directly).

use crate::grabber::Plane;
use core::fmt;
use embedded_hal::delay::DelayNs;
use embedded_hal::digital::{InputPin, OutputPin};

/// Why a trigger line could not be driven or read.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum TriggerError {
    /// Writing a plane's exposure line failed.
    Exposure(Plane),
    /// Reading a plane's frame-valid line failed.
    FrameValid(Plane),
}

impl fmt::Display for TriggerError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Exposure(p) => write!(f, "cannot drive the exposure line of plane {p}"),
            Self::FrameValid(p) => write!(f, "cannot read the frame-valid line of plane {p}"),
        }
    }
}

impl core::error::Error for TriggerError {}

/// What the acquisition needs from the trigger hardware; implemented by [`TriggerLines`].
pub trait BiplaneTrigger {
    /// Fires one exposure pulse of `pulse_width_us` microseconds on both planes at once.
    fn fire(&mut self, delay: &mut impl DelayNs, pulse_width_us: u32) -> Result<(), TriggerError>;

    /// Whether `plane`'s frame-valid line is high (a complete frame is waiting in its grabber).
    fn frame_valid(&mut self, plane: Plane) -> Result<bool, TriggerError>;
}

/// The four trigger lines of a biplane system.
#[derive(Debug)]
pub struct TriggerLines<EA, EB, VA, VB> {
    /// Exposure output of plane A.
    pub expose_a: EA,
    /// Exposure output of plane B.
    pub expose_b: EB,
    /// Frame-valid input of plane A.
    pub valid_a: VA,
    /// Frame-valid input of plane B.
    pub valid_b: VB,
}

impl<EA, EB, VA, VB> TriggerLines<EA, EB, VA, VB>
where
    EA: OutputPin,
    EB: OutputPin,
    VA: InputPin,
    VB: InputPin,
{
    /// Takes the four pins and drives both exposure lines low (idle).
    pub fn new(
        mut expose_a: EA,
        mut expose_b: EB,
        valid_a: VA,
        valid_b: VB,
    ) -> Result<Self, TriggerError> {
        expose_a
            .set_low()
            .map_err(|_| TriggerError::Exposure(Plane::A))?;
        expose_b
            .set_low()
            .map_err(|_| TriggerError::Exposure(Plane::B))?;
        Ok(Self {
            expose_a,
            expose_b,
            valid_a,
            valid_b,
        })
    }

    /// Gives the pins back.
    pub fn release(self) -> (EA, EB, VA, VB) {
        (self.expose_a, self.expose_b, self.valid_a, self.valid_b)
    }
}

impl<EA, EB, VA, VB> BiplaneTrigger for TriggerLines<EA, EB, VA, VB>
where
    EA: OutputPin,
    EB: OutputPin,
    VA: InputPin,
    VB: InputPin,
{
    fn fire(&mut self, delay: &mut impl DelayNs, pulse_width_us: u32) -> Result<(), TriggerError> {
        let a = self.expose_a.set_high();
        let b = self.expose_b.set_high();
        // Both lines go low again even when one failed, so no plane is left exposing.
        delay.delay_us(pulse_width_us);
        let a_low = self.expose_a.set_low();
        let b_low = self.expose_b.set_low();
        if a.is_err() || a_low.is_err() {
            return Err(TriggerError::Exposure(Plane::A));
        }
        if b.is_err() || b_low.is_err() {
            return Err(TriggerError::Exposure(Plane::B));
        }
        Ok(())
    }

    fn frame_valid(&mut self, plane: Plane) -> Result<bool, TriggerError> {
        let high = match plane {
            Plane::A => self.valid_a.is_high().ok(),
            Plane::B => self.valid_b.is_high().ok(),
        };
        high.ok_or(TriggerError::FrameValid(plane))
    }
}

/// A frame-valid input for boards without one: always high, so the grabber is always polled.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct NoFrameValid;

impl embedded_hal::digital::ErrorType for NoFrameValid {
    type Error = core::convert::Infallible;
}

impl InputPin for NoFrameValid {
    fn is_high(&mut self) -> Result<bool, Self::Error> {
        Ok(true)
    }
    fn is_low(&mut self) -> Result<bool, Self::Error> {
        Ok(false)
    }
}

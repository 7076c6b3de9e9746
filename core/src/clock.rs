//! Time as an input. The core never reads a global clock: every entry point that reports timing
//! takes a [`Clock`], so a controller passes its hardware timer, the host passes a monotonic clock
//! and tests pass a simulated one.

/// A monotonic clock with microsecond resolution.
pub trait Clock {
    /// Microseconds since an arbitrary, fixed origin. Must never decrease.
    fn now_us(&self) -> u64;
}

/// A clock that always reads zero, for callers that do not want timings.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct NoClock;

impl Clock for NoClock {
    fn now_us(&self) -> u64 {
        0
    }
}

impl<C: Clock + ?Sized> Clock for &C {
    fn now_us(&self) -> u64 {
        (**self).now_us()
    }
}

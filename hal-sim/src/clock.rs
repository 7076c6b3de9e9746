//! Time for the simulated HAL: a shared simulated clock whose delays advance it, and the host's
//! monotonic clock for real-time replays.
//!
//! Every simulated device (pins, grabbers) reads the same [`SimClock`]; clones share one time
//! base. [`SimDelay`] implements embedded-hal's `DelayNs` by advancing that time base instead of
//! sleeping, so an acquisition that waits 66 ms for a dropped frame costs microseconds of host time
//! and every run sees the same times (deterministic). [`WallClock`] and [`WallDelay`] are the
//! same pair on the host's monotonic clock, for `--realtime` replays.

use embedded_hal::delay::DelayNs;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use vesselnav_core::clock::Clock;

/// A simulated monotonic clock in microseconds; clones share the same time.
#[derive(Debug, Clone, Default)]
pub struct SimClock {
    now_us: Arc<AtomicU64>,
}

impl SimClock {
    /// A clock reading `start_us`.
    pub fn new(start_us: u64) -> Self {
        Self {
            now_us: Arc::new(AtomicU64::new(start_us)),
        }
    }

    /// Moves time forward by `us` (saturating at `u64::MAX`).
    pub fn advance_us(&self, us: u64) {
        let _ = self
            .now_us
            .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |t| {
                Some(t.saturating_add(us))
            });
    }

    /// Moves time forward to `t_us`; a time in the past leaves the clock unchanged (it never
    /// runs backwards).
    pub fn advance_to_us(&self, t_us: u64) {
        self.now_us.fetch_max(t_us, Ordering::SeqCst);
    }

    /// A delay that advances this clock.
    pub fn delay(&self) -> SimDelay {
        SimDelay {
            clock: self.clone(),
        }
    }
}

impl Clock for SimClock {
    fn now_us(&self) -> u64 {
        self.now_us.load(Ordering::SeqCst)
    }
}

/// `DelayNs` on a [`SimClock`]: a delay of `ns` advances the clock by `ns` rounded up to whole
/// microseconds (so a non-zero delay always makes progress).
#[derive(Debug, Clone)]
pub struct SimDelay {
    clock: SimClock,
}

impl DelayNs for SimDelay {
    fn delay_ns(&mut self, ns: u32) {
        self.clock.advance_us(u64::from(ns.div_ceil(1000)));
    }
    fn delay_us(&mut self, us: u32) {
        self.clock.advance_us(u64::from(us));
    }
}

/// The host's monotonic clock, microseconds since the clock was made; clones share the origin.
#[derive(Debug, Clone, Copy)]
pub struct WallClock {
    origin: Instant,
}

impl WallClock {
    /// A clock reading 0 now.
    pub fn new() -> Self {
        Self {
            origin: Instant::now(),
        }
    }
}

impl Default for WallClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for WallClock {
    fn now_us(&self) -> u64 {
        u64::try_from(self.origin.elapsed().as_micros()).unwrap_or(u64::MAX)
    }
}

/// `DelayNs` that sleeps the calling thread (at least the asked time, as the OS allows).
#[derive(Debug, Clone, Copy, Default)]
pub struct WallDelay;

impl DelayNs for WallDelay {
    fn delay_ns(&mut self, ns: u32) {
        std::thread::sleep(Duration::from_nanos(u64::from(ns)));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clones_share_time_and_delays_advance_it() {
        let c = SimClock::new(10);
        let d = c.clone();
        let mut delay = c.delay();
        delay.delay_us(5);
        assert_eq!(d.now_us(), 15);
        delay.delay_ns(1);
        assert_eq!(c.now_us(), 16, "a sub-microsecond delay rounds up");
        delay.delay_ms(2);
        assert_eq!(c.now_us(), 2016);
    }

    #[test]
    fn the_clock_never_runs_backwards() {
        let c = SimClock::new(100);
        c.advance_to_us(50);
        assert_eq!(c.now_us(), 100);
        c.advance_to_us(150);
        assert_eq!(c.now_us(), 150);
    }

    #[test]
    fn the_wall_clock_is_monotonic_and_the_delay_waits() {
        let c = WallClock::new();
        let t0 = c.now_us();
        WallDelay.delay_us(2_000);
        assert!(c.now_us() >= t0 + 2_000);
    }
}

//! Simulated digital pins (embedded-hal 1.0) that record their edges with timestamps.
//!
//! A [`SimOutputPin`] keeps its level, counts its rising edges and logs every edge with the time
//! of its [`Clock`] in a bounded log ([`EDGE_LOG_CAPACITY`] edges; later edges are counted but not
//! kept, so a long run's memory stays flat). A [`PinProbe`] is the other end of the wire: a
//! simulated device (a replay grabber watching its exposure line) or a test reads the level, the
//! rising-edge count and the log through it. A [`SimInputPin`] reads a level that its
//! [`InputDriver`] sets. Any pin can be told to fail, to exercise the error paths of its users.

use embedded_hal::digital::{self, ErrorKind, ErrorType, InputPin, OutputPin, StatefulOutputPin};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use vesselnav_core::clock::Clock;

/// Edges kept in a pin's log (allocated when the pin is made, so driving a pin never allocates);
/// the rest are only counted.
pub const EDGE_LOG_CAPACITY: usize = 4096;

/// One level change of a pin.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Edge {
    /// Time of the change, µs, on the pin's clock.
    pub at_us: u64,
    /// `true` for low → high.
    pub rising: bool,
}

/// The error a failing simulated pin returns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SimPinError;

impl digital::Error for SimPinError {
    fn kind(&self) -> ErrorKind {
        ErrorKind::Other
    }
}

#[derive(Debug, Default)]
struct Wire {
    level: bool,
    rises: u64,
    last_rise_us: Option<u64>,
    edges: Vec<Edge>,
    edges_not_logged: u64,
    fail: bool,
}

fn lock(w: &Mutex<Wire>) -> MutexGuard<'_, Wire> {
    // A panic while holding the lock leaves a consistent `Wire`, so the poison flag is ignored.
    w.lock().unwrap_or_else(|e| e.into_inner())
}

/// A simulated push-pull output; starts low.
#[derive(Debug)]
pub struct SimOutputPin<C> {
    clock: C,
    wire: Arc<Mutex<Wire>>,
}

impl<C: Clock> SimOutputPin<C> {
    /// A low output timestamping its edges with `clock`.
    pub fn new(clock: C) -> Self {
        Self {
            clock,
            wire: Arc::new(Mutex::new(Wire {
                edges: Vec::with_capacity(EDGE_LOG_CAPACITY),
                ..Wire::default()
            })),
        }
    }

    /// The far end of this pin's wire.
    pub fn probe(&self) -> PinProbe {
        PinProbe {
            wire: Arc::clone(&self.wire),
        }
    }

    fn drive(&mut self, level: bool) -> Result<(), SimPinError> {
        let now = self.clock.now_us();
        let mut w = lock(&self.wire);
        if w.fail {
            return Err(SimPinError);
        }
        if w.level != level {
            w.level = level;
            if level {
                w.rises += 1;
                w.last_rise_us = Some(now);
            }
            if w.edges.len() < EDGE_LOG_CAPACITY {
                w.edges.push(Edge {
                    at_us: now,
                    rising: level,
                });
            } else {
                w.edges_not_logged += 1;
            }
        }
        Ok(())
    }
}

impl<C> ErrorType for SimOutputPin<C> {
    type Error = SimPinError;
}

impl<C: Clock> OutputPin for SimOutputPin<C> {
    fn set_low(&mut self) -> Result<(), SimPinError> {
        self.drive(false)
    }
    fn set_high(&mut self) -> Result<(), SimPinError> {
        self.drive(true)
    }
}

impl<C: Clock> StatefulOutputPin for SimOutputPin<C> {
    fn is_set_high(&mut self) -> Result<bool, SimPinError> {
        Ok(lock(&self.wire).level)
    }
    fn is_set_low(&mut self) -> Result<bool, SimPinError> {
        Ok(!lock(&self.wire).level)
    }
}

/// Reads what a [`SimOutputPin`] drives.
#[derive(Debug, Clone)]
pub struct PinProbe {
    wire: Arc<Mutex<Wire>>,
}

impl PinProbe {
    /// The current level.
    pub fn is_high(&self) -> bool {
        lock(&self.wire).level
    }

    /// Rising edges so far and the time of the last one.
    pub fn rises(&self) -> (u64, Option<u64>) {
        let w = lock(&self.wire);
        (w.rises, w.last_rise_us)
    }

    /// A copy of the edge log (at most [`EDGE_LOG_CAPACITY`] edges, oldest first).
    pub fn edges(&self) -> Vec<Edge> {
        lock(&self.wire).edges.clone()
    }

    /// Empties the edge log and returns what it held (the log keeps its capacity).
    pub fn take_edges(&self) -> Vec<Edge> {
        let mut w = lock(&self.wire);
        let out = w.edges.clone();
        w.edges.clear();
        out
    }

    /// Edges that happened while the log was full.
    pub fn edges_not_logged(&self) -> u64 {
        lock(&self.wire).edges_not_logged
    }

    /// Makes every later write to the pin fail (`true`) or succeed again (`false`).
    pub fn set_failing(&self, fail: bool) {
        lock(&self.wire).fail = fail;
    }
}

/// A simulated input whose level an [`InputDriver`] sets; starts low.
#[derive(Debug, Clone)]
pub struct SimInputPin {
    level: Arc<AtomicBool>,
    fail: Arc<AtomicBool>,
}

/// Sets the level a [`SimInputPin`] reads.
#[derive(Debug, Clone)]
pub struct InputDriver {
    level: Arc<AtomicBool>,
    fail: Arc<AtomicBool>,
}

impl SimInputPin {
    /// A low input and the handle that drives it.
    pub fn new() -> (Self, InputDriver) {
        let level = Arc::new(AtomicBool::new(false));
        let fail = Arc::new(AtomicBool::new(false));
        (
            Self {
                level: Arc::clone(&level),
                fail: Arc::clone(&fail),
            },
            InputDriver { level, fail },
        )
    }
}

impl InputDriver {
    /// Drives the input high or low.
    pub fn set(&self, high: bool) {
        self.level.store(high, Ordering::SeqCst);
    }
    /// Makes reads of the input fail (`true`) or succeed again (`false`).
    pub fn set_failing(&self, fail: bool) {
        self.fail.store(fail, Ordering::SeqCst);
    }
}

impl ErrorType for SimInputPin {
    type Error = SimPinError;
}

impl InputPin for SimInputPin {
    fn is_high(&mut self) -> Result<bool, SimPinError> {
        if self.fail.load(Ordering::SeqCst) {
            return Err(SimPinError);
        }
        Ok(self.level.load(Ordering::SeqCst))
    }
    fn is_low(&mut self) -> Result<bool, SimPinError> {
        self.is_high().map(|h| !h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::SimClock;
    use embedded_hal::delay::DelayNs;
    use vesselnav_drivers::grabber::Plane;
    use vesselnav_drivers::trigger::{BiplaneTrigger, TriggerError, TriggerLines};

    #[test]
    fn edges_are_logged_with_their_times_and_repeats_are_not_edges() {
        let clock = SimClock::new(0);
        let mut pin = SimOutputPin::new(clock.clone());
        let probe = pin.probe();
        pin.set_low().unwrap();
        clock.advance_us(7);
        pin.set_high().unwrap();
        pin.set_high().unwrap();
        clock.advance_us(3);
        pin.set_low().unwrap();
        assert_eq!(
            probe.edges(),
            vec![
                Edge {
                    at_us: 7,
                    rising: true
                },
                Edge {
                    at_us: 10,
                    rising: false
                }
            ]
        );
        assert_eq!(probe.rises(), (1, Some(7)));
        assert!(!probe.is_high());
    }

    #[test]
    fn trigger_lines_pulse_both_planes_together_for_the_pulse_width() {
        let clock = SimClock::new(1_000);
        let (ea, eb) = (
            SimOutputPin::new(clock.clone()),
            SimOutputPin::new(clock.clone()),
        );
        let (pa, pb) = (ea.probe(), eb.probe());
        let (va, drive_a) = SimInputPin::new();
        let (vb, _drive_b) = SimInputPin::new();
        let mut lines = TriggerLines::new(ea, eb, va, vb).unwrap();
        let mut delay = clock.delay();
        lines.fire(&mut delay, 100).unwrap();
        for p in [&pa, &pb] {
            let e = p.edges();
            assert_eq!(e.len(), 2);
            assert_eq!((e[0].at_us, e[0].rising), (1_000, true));
            assert_eq!((e[1].at_us, e[1].rising), (1_100, false));
        }
        assert!(!lines.frame_valid(Plane::A).unwrap());
        drive_a.set(true);
        assert!(lines.frame_valid(Plane::A).unwrap());
        drive_a.set_failing(true);
        assert_eq!(
            lines.frame_valid(Plane::A),
            Err(TriggerError::FrameValid(Plane::A))
        );
    }

    #[test]
    fn a_failing_exposure_line_is_reported_and_the_other_still_pulses() {
        let clock = SimClock::new(0);
        let (ea, eb) = (
            SimOutputPin::new(clock.clone()),
            SimOutputPin::new(clock.clone()),
        );
        let (pa, pb) = (ea.probe(), eb.probe());
        let (va, _) = SimInputPin::new();
        let (vb, _) = SimInputPin::new();
        let mut lines = TriggerLines::new(ea, eb, va, vb).unwrap();
        pb.set_failing(true);
        let mut delay = clock.delay();
        assert_eq!(
            lines.fire(&mut delay, 50),
            Err(TriggerError::Exposure(Plane::B))
        );
        assert_eq!(pa.edges().len(), 2);
        assert!(!pa.is_high());
        delay.delay_us(1);
    }

    #[test]
    fn the_log_is_bounded() {
        let clock = SimClock::new(0);
        let mut pin = SimOutputPin::new(clock.clone());
        let probe = pin.probe();
        for _ in 0..EDGE_LOG_CAPACITY / 2 + 10 {
            pin.set_high().unwrap();
            pin.set_low().unwrap();
        }
        assert_eq!(probe.edges().len(), EDGE_LOG_CAPACITY);
        assert_eq!(probe.edges_not_logged(), 20);
        assert_eq!(probe.take_edges().len(), EDGE_LOG_CAPACITY);
        assert!(probe.edges().is_empty());
    }
}

//! One biplane acquisition cycle makes no heap allocation once warmed up: the real
//! `BiplaneAcquisition`, simulated trigger pins and clock, in-memory detectors behind the fault
//! wrappers, with every kind of fault injected in the measured cycles.

use std::sync::Arc;
use vesselnav_core::clock::Clock;
use vesselnav_core::image::ImageU16;
use vesselnav_drivers::acquisition::{AcquireError, AcquisitionParams, BiplaneAcquisition};
use vesselnav_drivers::grabber::{FrameGrabber, FrameMeta, GrabError, Plane};
use vesselnav_drivers::heap::boxed_zeroed;
use vesselnav_drivers::trigger::{NoFrameValid, TriggerLines};
use vesselnav_hal_sim::clock::SimClock;
use vesselnav_hal_sim::faults::{Fault, FaultParams, FaultSchedule, Faulty};
use vesselnav_hal_sim::pins::{PinProbe, SimOutputPin};
use vesselnav_tests::alloc_count::{assert_no_alloc, CountingAllocator};

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

const N: usize = 32;

/// A detector whose every frame is pixel value `tag + exposure index`, ready 5 ms after its
/// trigger edge.
struct MemoryDetector {
    line: PinProbe,
    clock: SimClock,
    tag: u16,
    seen: u64,
    pending: Option<(u64, u64)>,
}

impl FrameGrabber<N, N> for MemoryDetector {
    fn arm(&mut self) -> Result<(), GrabError> {
        Ok(())
    }
    fn try_grab(&mut self, buf: &mut ImageU16<N, N>) -> Result<Option<FrameMeta>, GrabError> {
        let (rises, at) = self.line.rises();
        if rises > self.seen {
            self.seen = rises;
            self.pending = Some((rises - 1, at.unwrap_or(0)));
        }
        match self.pending {
            Some((k, at)) if self.clock.now_us() >= at + 5_000 => {
                self.pending = None;
                buf.fill(self.tag + k as u16);
                Ok(Some(FrameMeta {
                    sequence: k as u32,
                    timestamp_us: at,
                    exposure_us: 4_000,
                }))
            }
            _ => Ok(None),
        }
    }
}

#[test]
fn zero_alloc_acquisition_cycle_with_faults() {
    let clock = SimClock::new(0);
    let (ea, eb) = (
        SimOutputPin::new(clock.clone()),
        SimOutputPin::new(clock.clone()),
    );
    let schedule = Arc::new(
        FaultSchedule::from_list(&[
            (1, Fault::Late, Plane::A),
            (2, Fault::Late, Plane::B),
            (3, Fault::Duplicate, Plane::B),
            (5, Fault::Drop, Plane::A),
            (6, Fault::Corrupt, Plane::B),
            (7, Fault::Desync, Plane::A),
            (8, Fault::Late, Plane::B),
            (9, Fault::Duplicate, Plane::A),
        ])
        .unwrap(),
    );
    let detector = |line: PinProbe, tag, plane| {
        let g = MemoryDetector {
            line,
            clock: clock.clone(),
            tag,
            seen: 0,
            pending: None,
        };
        Faulty::new(
            g,
            plane,
            Arc::clone(&schedule),
            FaultParams::DEFAULT,
            clock.clone(),
            1,
        )
    };
    let ga = detector(ea.probe(), 0, Plane::A);
    let gb = detector(eb.probe(), 1_000, Plane::B);
    let lines = TriggerLines::new(ea, eb, NoFrameValid, NoFrameValid).unwrap();
    let mut acq = BiplaneAcquisition::new(
        ga,
        gb,
        lines,
        clock.delay(),
        clock.clone(),
        AcquisitionParams::DEFAULT,
    )
    .unwrap();
    let mut fa = boxed_zeroed::<ImageU16<N, N>>();
    let mut fb = boxed_zeroed::<ImageU16<N, N>>();
    let mut outcomes = Vec::with_capacity(12);
    let mut cycle = |k: u64, outcomes: &mut Vec<Result<u32, AcquireError>>| {
        clock.advance_to_us(k * 66_667);
        let r = acq.acquire(&mut fa, &mut fb).map(|p| p.cycle);
        outcomes.push(r);
    };
    // Warm-up: each plane's first frame and first late frame size its wrapper's two buffers.
    for k in 0..3 {
        cycle(k, &mut outcomes);
    }
    for k in 3..12 {
        assert_no_alloc("acquire", || cycle(k, &mut outcomes));
    }
    let faulty = [1, 2, 3, 5, 6, 7, 8, 9];
    for (k, r) in outcomes.iter().enumerate() {
        assert_eq!(r.is_err(), faulty.contains(&k), "cycle {k}: {r:?}");
    }
    assert_eq!(fa.as_slice()[0], 11);
    assert_eq!(fb.as_slice()[0], 1_011);
}

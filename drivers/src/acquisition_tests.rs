//! Behaviour of [`BiplaneAcquisition`] against scripted grabbers on a simulated time base.

extern crate std;

use super::*;
use core::cell::{Cell, RefCell};
use std::vec::Vec;

/// A time base the delay advances and the clock reads.
#[derive(Default)]
struct Time(Cell<u64>);

impl Clock for Time {
    fn now_us(&self) -> u64 {
        self.0.get()
    }
}

struct Delay<'a>(&'a Time);

impl DelayNs for Delay<'_> {
    fn delay_ns(&mut self, ns: u32) {
        let t = &self.0 .0;
        t.set(t.get() + u64::from(ns.div_ceil(1000)));
    }
}

/// One scripted delivery: the frame becomes ready `after_us` after the cycle's trigger.
#[derive(Clone, Copy)]
struct Delivery {
    cycle: u32,
    after_us: u64,
    sequence: u32,
    timestamp_us: u64,
    corrupt: bool,
}

/// A grabber that delivers the frames its script lists (in order), each once.
struct Scripted<'a> {
    time: &'a Time,
    triggers: &'a RefCell<Vec<u64>>,
    script: Vec<Delivery>,
    next: usize,
    armed: bool,
    grabs: u32,
}

impl<'a> Scripted<'a> {
    fn new(time: &'a Time, triggers: &'a RefCell<Vec<u64>>, script: Vec<Delivery>) -> Self {
        Self {
            time,
            triggers,
            script,
            next: 0,
            armed: false,
            grabs: 0,
        }
    }
}

impl<const W: usize, const H: usize> FrameGrabber<W, H> for Scripted<'_> {
    fn arm(&mut self) -> Result<(), GrabError> {
        self.armed = true;
        Ok(())
    }

    fn try_grab(&mut self, buf: &mut ImageU16<W, H>) -> Result<Option<FrameMeta>, GrabError> {
        if !self.armed {
            return Err(GrabError::NotArmed);
        }
        self.grabs += 1;
        let Some(d) = self.script.get(self.next).copied() else {
            return Ok(None);
        };
        let Some(&t) = self.triggers.borrow().get(d.cycle as usize) else {
            return Ok(None);
        };
        if self.time.now_us() < t + d.after_us {
            return Ok(None);
        }
        self.next += 1;
        buf.fill(d.sequence as u16);
        if d.corrupt {
            return Err(GrabError::Corrupt {
                sequence: d.sequence,
            });
        }
        Ok(Some(FrameMeta {
            sequence: d.sequence,
            timestamp_us: d.timestamp_us,
            exposure_us: 10_000,
        }))
    }
}

/// Records the time of each trigger; frame-valid is always high.
struct Trig<'a> {
    time: &'a Time,
    triggers: &'a RefCell<Vec<u64>>,
}

impl BiplaneTrigger for Trig<'_> {
    fn fire(&mut self, delay: &mut impl DelayNs, pulse_width_us: u32) -> Result<(), TriggerError> {
        self.triggers.borrow_mut().push(self.time.now_us());
        delay.delay_us(pulse_width_us);
        Ok(())
    }
    fn frame_valid(&mut self, _plane: Plane) -> Result<bool, TriggerError> {
        Ok(true)
    }
}

/// A good delivery of cycle `c` with sequence `c`, 5 ms after the trigger.
fn good(c: u32) -> Delivery {
    Delivery {
        cycle: c,
        after_us: 5_000,
        sequence: c,
        timestamp_us: 1_000 + u64::from(c) * 66_666,
        corrupt: false,
    }
}

fn goods(n: u32) -> Vec<Delivery> {
    (0..n).map(good).collect()
}

type Img = ImageU16<4, 3>;

/// Runs `n` cycles with the two scripts and returns each cycle's outcome and the final stats.
fn run(
    n: u32,
    a: Vec<Delivery>,
    b: Vec<Delivery>,
) -> (Vec<Result<BiplanePair, AcquireError>>, AcquisitionStats) {
    let time = Time::default();
    let triggers = RefCell::new(Vec::new());
    let mut acq = BiplaneAcquisition::new(
        Scripted::new(&time, &triggers, a),
        Scripted::new(&time, &triggers, b),
        Trig {
            time: &time,
            triggers: &triggers,
        },
        Delay(&time),
        &time,
        AcquisitionParams::DEFAULT,
    )
    .unwrap();
    let (mut fa, mut fb) = (Img::filled(0), Img::filled(0));
    let out = (0..n).map(|_| acq.acquire(&mut fa, &mut fb)).collect();
    (out, *acq.stats())
}

fn assert_ok_except(out: &[Result<BiplanePair, AcquireError>], bad: &[u32]) {
    for (i, r) in out.iter().enumerate() {
        let i = i as u32;
        if bad.contains(&i) {
            assert_eq!(r.unwrap_err().cycle(), i, "cycle {i}: {r:?}");
        } else {
            let p = r.as_ref().unwrap_or_else(|e| panic!("cycle {i}: {e}"));
            assert_eq!((p.cycle, p.a.sequence, p.b.sequence), (i, i, i));
        }
    }
}

#[test]
fn clean_cycles_give_pairs_with_latency() {
    let (out, stats) = run(5, goods(5), goods(5));
    assert_ok_except(&out, &[]);
    let p = out[2].unwrap();
    // Ready 5 ms after the trigger, seen at the first poll at or after that.
    assert!(
        p.latency_us >= 5_000 && p.latency_us < 5_000 + 2 * 100 + 100,
        "{p:?}"
    );
    assert_eq!(stats.ok, 5);
    assert_eq!(stats.cycles, 5);
}

#[test]
fn a_missing_frame_is_dropped_and_its_late_arrival_discarded() {
    let mut b = goods(6);
    // Plane B's frame of cycle 2 arrives only during cycle 3, before cycle 3's own frame.
    b[2].cycle = 3;
    b[2].after_us = 1_000;
    let (out, stats) = run(6, goods(6), b);
    assert_ok_except(&out, &[2]);
    assert_eq!(
        out[2].unwrap_err(),
        AcquireError::Dropped {
            cycle: 2,
            planes: Planes::B
        }
    );
    assert_eq!(stats.dropped, 1);
    assert_eq!(stats.stale_discarded, 1);
}

#[test]
fn both_planes_silent_is_one_drop_and_the_wait_is_bounded() {
    let a: Vec<_> = goods(4).into_iter().filter(|d| d.cycle != 1).collect();
    let b: Vec<_> = goods(4).into_iter().filter(|d| d.cycle != 1).collect();
    let (out, stats) = run(4, a, b);
    assert_ok_except(&out, &[1]);
    assert!(matches!(
        out[1],
        Err(AcquireError::Dropped {
            planes: Planes::Both,
            ..
        })
    ));
    assert_eq!(stats.dropped, 1);
}

#[test]
fn polls_stop_at_the_timeout() {
    let time = Time::default();
    let triggers = RefCell::new(Vec::new());
    let p = AcquisitionParams::DEFAULT;
    let mut acq = BiplaneAcquisition::new(
        Scripted::new(&time, &triggers, Vec::new()),
        Scripted::new(&time, &triggers, Vec::new()),
        Trig {
            time: &time,
            triggers: &triggers,
        },
        Delay(&time),
        &time,
        p,
    )
    .unwrap();
    let (mut fa, mut fb) = (Img::filled(0), Img::filled(0));
    assert!(acq.acquire(&mut fa, &mut fb).is_err());
    let (ga, _, _, _, _) = acq.into_parts();
    assert!(ga.grabs <= p.max_polls(), "{} polls", ga.grabs);
    assert!(time.now_us() >= u64::from(p.timeout_us));
}

#[test]
fn a_repeated_frame_is_duplicated_then_recovers() {
    let mut a = goods(5);
    a[3].sequence = 2;
    let (out, stats) = run(5, a, goods(5));
    assert_ok_except(&out, &[3]);
    assert_eq!(
        out[3].unwrap_err(),
        AcquireError::Duplicated {
            cycle: 3,
            plane: Plane::A,
            sequence: 2
        }
    );
    assert_eq!(stats.duplicated, 1);
}

#[test]
fn a_corrupt_frame_is_reported_then_recovers() {
    let mut b = goods(4);
    b[1].corrupt = true;
    let (out, stats) = run(4, goods(4), b);
    assert_ok_except(&out, &[1]);
    assert_eq!(
        out[1].unwrap_err(),
        AcquireError::Corrupt {
            cycle: 1,
            plane: Plane::B
        }
    );
    assert_eq!(stats.corrupt, 1);
}

#[test]
fn timestamp_skew_beyond_the_bound_is_desynchronised() {
    let mut b = goods(4);
    b[2].timestamp_us += 501;
    let (out, _) = run(4, goods(4), b.clone());
    assert_ok_except(&out, &[2]);
    assert!(matches!(
        out[2],
        Err(AcquireError::Desynchronised { skew_us: 501, .. })
    ));
    // At the bound it is accepted.
    b[2].timestamp_us -= 1;
    let (out, _) = run(4, goods(4), b);
    assert_ok_except(&out, &[]);
}

#[test]
fn the_skew_is_checked_against_the_expected_plane_offset() {
    let time = Time::default();
    let triggers = RefCell::new(Vec::new());
    let shifted = |d: Delivery, us: u64| Delivery {
        timestamp_us: d.timestamp_us + us,
        ..d
    };
    // Plane B exposes 2 ms after A; frame 2 at 2.6 ms is 0.6 ms off.
    let b: Vec<_> = goods(4)
        .into_iter()
        .map(|d| shifted(d, if d.cycle == 2 { 2_600 } else { 2_000 }))
        .collect();
    let mut p = AcquisitionParams::DEFAULT;
    p.expected_skew_us = 2_000;
    let mut acq = BiplaneAcquisition::new(
        Scripted::new(&time, &triggers, goods(4)),
        Scripted::new(&time, &triggers, b),
        Trig {
            time: &time,
            triggers: &triggers,
        },
        Delay(&time),
        &time,
        p,
    )
    .unwrap();
    let (mut fa, mut fb) = (Img::filled(0), Img::filled(0));
    let out: Vec<_> = (0..4).map(|_| acq.acquire(&mut fa, &mut fb)).collect();
    assert_ok_except(&out, &[2]);
    assert!(matches!(
        out[2],
        Err(AcquireError::Desynchronised { skew_us: 2_600, .. })
    ));
}

#[test]
fn a_detector_that_counted_an_extra_trigger_is_desynchronised_once() {
    // From cycle 2 on, plane B numbers its frames one ahead.
    let b: Vec<_> = goods(6)
        .into_iter()
        .map(|mut d| {
            if d.cycle >= 2 {
                d.sequence += 1;
            }
            d
        })
        .collect();
    let (out, stats) = run(6, goods(6), b);
    assert!(matches!(
        out[2],
        Err(AcquireError::Desynchronised {
            cycle: 2,
            sequence_a: 2,
            sequence_b: 3,
            ..
        })
    ));
    for (i, r) in out.iter().enumerate().skip(3) {
        let p = r.unwrap();
        assert_eq!((p.a.sequence, p.b.sequence), (i as u32, i as u32 + 1));
    }
    assert_eq!((stats.desync, stats.ok), (1, 5));
}

#[test]
fn a_slow_but_consistent_pair_is_late() {
    let mut a = goods(3);
    a[1].after_us = 40_000;
    let (out, stats) = run(3, a, goods(3));
    assert_ok_except(&out, &[1]);
    match out[1] {
        Err(AcquireError::Late {
            cycle: 1,
            plane: Plane::A,
            latency_us,
        }) => assert!(latency_us >= 40_000),
        other => panic!("{other:?}"),
    }
    assert_eq!(stats.late, 1);
}

#[test]
fn every_cycle_has_exactly_one_outcome() {
    let mut a = goods(10);
    let mut b = goods(10);
    a[1].corrupt = true;
    b[1].sequence = 0; // duplicated too: corrupt wins
    a[4].sequence = 3;
    b[6].timestamp_us += 10_000;
    b.remove(8);
    let (out, s) = run(10, a, b);
    assert_eq!(out.iter().filter(|r| r.is_ok()).count() as u32, s.ok);
    assert_eq!(
        s.ok + s.dropped + s.corrupt + s.duplicated + s.desync + s.late + s.errors,
        s.cycles
    );
    assert_eq!(s.cycles, 10);
    assert!(matches!(out[1], Err(AcquireError::Corrupt { .. })));
    assert_ok_except(&out, &[1, 4, 6, 8]);
}

#[test]
fn bad_params_are_rejected() {
    let time = Time::default();
    let triggers = RefCell::new(Vec::new());
    let build = |p| {
        BiplaneAcquisition::new(
            Scripted::new(&time, &triggers, Vec::new()),
            Scripted::new(&time, &triggers, Vec::new()),
            Trig {
                time: &time,
                triggers: &triggers,
            },
            Delay(&time),
            &time,
            p,
        )
        .map(|_| ())
    };
    let mut p = AcquisitionParams::DEFAULT;
    p.poll_interval_us = 0;
    assert_eq!(build(p), Err(ParamsError::ZeroPollInterval));
    let mut p = AcquisitionParams::DEFAULT;
    p.late_after_us = p.timeout_us + 1;
    assert_eq!(build(p), Err(ParamsError::LateAfterTimeout));
}

#[test]
fn errors_display_their_cycle() {
    let e = AcquireError::Dropped {
        cycle: 17,
        planes: Planes::Both,
    };
    assert_eq!(std::format!("{e}"), "cycle 17: frame dropped (A and B)");
}

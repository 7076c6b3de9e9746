//! Hardware in the loop over the simulated HAL: the real `BiplaneAcquisition` against replay
//! grabbers with faults at known frames.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use vesselnav_core::clock::Clock;
use vesselnav_core::image::ImageU16;
use vesselnav_drivers::acquisition::{AcquireError, AcquisitionStats};
use vesselnav_drivers::grabber::Plane;
use vesselnav_hal_sim::clock::SimClock;
use vesselnav_hal_sim::faults::{Fault, FaultRates, FaultSchedule, Outcome};
use vesselnav_hal_sim::grabber::ReplayDeck;
use vesselnav_hal_sim::phantom::carm::CArmParams;
use vesselnav_hal_sim::recording::{PlaneMeta, Recording, RecordingWriter};
use vesselnav_hal_sim::rig::{build, RigParams};

const N: usize = 16;
const PERIOD_US: u64 = 66_667;

/// A recording of `frames` pairs whose plane A pixels all equal the frame index and plane B's the
/// index plus 30 000, so every delivered frame says which frame it is; plane B is exposed 2 ms
/// after plane A.
fn tagged_recording(frames: usize) -> Recording {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("hil_rec2_{frames}"));
    if let Ok(r) = Recording::open(&dir) {
        if r.len() == frames {
            return r;
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    let calib = CArmParams::default().build(N).unwrap().calibration;
    let mut w = RecordingWriter::create(&dir, calib).unwrap();
    for i in 0..frames {
        let a = vec![i as u16; N * N];
        let b = vec![i as u16 + 30_000; N * N];
        let t = i as u64 * PERIOD_US;
        let m = (
            PlaneMeta {
                seq: i as u32,
                timestamp_us: t,
            },
            PlaneMeta {
                seq: i as u32,
                timestamp_us: t + 2_000,
            },
        );
        w.push_frame(m, (&a, &b), None).unwrap();
    }
    w.finish().unwrap()
}

type Outcomes = Vec<Result<u32, AcquireError>>;

/// Replays `rec` with `schedule`; returns each cycle's outcome (the frame index read from the
/// pixels of a good pair) and the acquisition's statistics.
fn replay(rec: &Recording, schedule: FaultSchedule) -> (Outcomes, AcquisitionStats) {
    let clock = SimClock::new(0);
    let deck = ReplayDeck::new(rec.clone());
    let mut rig = build(
        deck,
        Arc::new(schedule),
        clock.clone(),
        clock.delay(),
        &RigParams::for_recording(rec),
    )
    .unwrap();
    let mut fa = Box::new(ImageU16::<N, N>::filled(0));
    let mut fb = Box::new(ImageU16::<N, N>::filled(0));
    let mut out = Vec::new();
    for k in 0..rec.len() as u64 {
        clock.advance_to_us(k * PERIOD_US);
        let r = rig.acquisition.acquire(&mut fa, &mut fb).map(|p| {
            let ia = fa.as_slice()[0];
            let ib = fb.as_slice()[0] - 30_000;
            assert!(
                fa.as_slice().iter().all(|&p| p == ia),
                "plane A frame is whole"
            );
            assert_eq!(
                ia, ib,
                "cycle {}: planes A and B hold different frames",
                p.cycle
            );
            assert_eq!((p.a.sequence, p.b.sequence), (p.cycle, p.cycle));
            u32::from(ia)
        });
        out.push(r);
    }
    assert_eq!(
        rig.exposure_a.rises().0,
        rec.len() as u64,
        "one trigger per cycle"
    );
    assert!(clock.now_us() >= (rec.len() as u64 - 1) * PERIOD_US);
    (out, *rig.acquisition.stats())
}

fn outcome(e: &AcquireError) -> Outcome {
    match e {
        AcquireError::Dropped { .. } => Outcome::Dropped,
        AcquireError::Late { .. } => Outcome::Late,
        AcquireError::Duplicated { .. } => Outcome::Duplicated,
        AcquireError::Corrupt { .. } => Outcome::Corrupt,
        AcquireError::Desynchronised { .. } => Outcome::Desynchronised,
        other => panic!("unexpected fault {other}"),
    }
}

/// Each fault is reported at its cycle with its outcome; every other cycle yields its own frame,
/// once; the statistics add up.
fn check(out: &Outcomes, stats: &AcquisitionStats, schedule: &FaultSchedule) {
    let faults: BTreeMap<u32, (Fault, Plane)> =
        schedule.iter().map(|(c, f, p)| (c, (f, p))).collect();
    for (k, r) in out.iter().enumerate() {
        let k = k as u32;
        match (r, faults.get(&k)) {
            (Ok(frame), None) => assert_eq!(*frame, k, "cycle {k} returned frame {frame}"),
            (Err(e), Some((f, _))) => {
                assert_eq!(e.cycle(), k);
                assert_eq!(outcome(e), f.outcome(), "cycle {k}: {e}");
            }
            (r, f) => panic!("cycle {k}: got {r:?}, fault {f:?}"),
        }
    }
    let s = stats;
    assert_eq!(s.cycles as usize, out.len());
    assert_eq!(
        s.ok + s.dropped + s.late + s.duplicated + s.corrupt + s.desync + s.errors,
        s.cycles
    );
    assert_eq!(s.errors, 0);
    assert_eq!(s.ok as usize, out.len() - schedule.len());
}

#[test]
fn faults_at_known_frames_are_reported_at_those_frames() {
    let rec = tagged_recording(40);
    let schedule = FaultSchedule::from_list(&[
        (0, Fault::Drop, Plane::A),
        (3, Fault::Corrupt, Plane::B),
        (4, Fault::Duplicate, Plane::A),
        (5, Fault::Duplicate, Plane::B),
        (9, Fault::Desync, Plane::A),
        (10, Fault::Late, Plane::B),
        (11, Fault::Drop, Plane::B),
        (12, Fault::Corrupt, Plane::A),
        (20, Fault::Desync, Plane::B),
        (21, Fault::Drop, Plane::A),
        (22, Fault::Late, Plane::A),
        (39, Fault::Drop, Plane::B),
    ])
    .unwrap();
    let (out, stats) = replay(&rec, schedule.clone());
    check(&out, &stats, &schedule);
    assert_eq!(
        (
            stats.dropped,
            stats.corrupt,
            stats.duplicated,
            stats.desync,
            stats.late
        ),
        (4, 2, 2, 2, 2)
    );
}

#[test]
fn a_thousand_pairs_with_seeded_faults_lose_and_repeat_nothing() {
    let rec = tagged_recording(1000);
    let rates = FaultRates {
        drop: 0.02,
        late: 0.01,
        duplicate: 0.01,
        corrupt: 0.02,
        desync: 0.02,
    };
    let schedule = FaultSchedule::seeded(&rates, 7, 1000).unwrap();
    assert!(
        (40..=120).contains(&schedule.len()),
        "{} faults",
        schedule.len()
    );
    let (out, stats) = replay(&rec, schedule.clone());
    check(&out, &stats, &schedule);
    // The same seed gives the same run.
    let (again, _) = replay(&rec, FaultSchedule::seeded(&rates, 7, 1000).unwrap());
    assert_eq!(out, again);
}

#[test]
fn a_clean_replay_serves_every_frame_once_in_order() {
    let rec = tagged_recording(40);
    let (out, stats) = replay(&rec, FaultSchedule::none());
    check(&out, &stats, &FaultSchedule::none());
    assert_eq!(stats.ok, 40);
}

#[test]
fn schedules_reject_what_cannot_be_reported_once() {
    assert!(FaultSchedule::from_list(&[(0, Fault::Duplicate, Plane::A)]).is_err());
    assert!(
        FaultSchedule::from_list(&[(2, Fault::Drop, Plane::A), (2, Fault::Late, Plane::B)])
            .is_err()
    );
    let too_much = FaultRates {
        drop: 0.6,
        corrupt: 0.6,
        ..FaultRates::default()
    };
    assert!(FaultSchedule::seeded(&too_much, 0, 10).is_err());
    let neg = FaultRates {
        drop: -0.1,
        ..FaultRates::default()
    };
    assert!(FaultSchedule::seeded(&neg, 0, 10).is_err());
}

#[test]
fn seeded_draws_of_a_cycle_do_not_depend_on_the_length() {
    let rates = FaultRates {
        drop: 0.1,
        desync: 0.1,
        ..FaultRates::default()
    };
    let short: Vec<_> = FaultSchedule::seeded(&rates, 3, 100)
        .unwrap()
        .iter()
        .collect();
    let long: Vec<_> = FaultSchedule::seeded(&rates, 3, 200)
        .unwrap()
        .iter()
        .filter(|f| f.0 < 100)
        .collect();
    assert_eq!(short, long);
}

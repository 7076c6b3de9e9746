//! `serve` against the simulated X-ray controller through a pseudo-terminal pair: configure, arm,
//! every cycle's FrameDone, centerline chunks and errors checked by the controller, faults at
//! the cycles the seed chose, damaged frames answered and survived.

mod common;

use common::{tagged_recording, TagReader, N};
use serialport::SerialPort as _;
use std::time::Duration;
use vesselnav_drivers::link::{Link, StdIo};
use vesselnav_drivers::protocol::{Configure, Message, POINTS_PER_CHUNK};
use vesselnav_firmware_host::replay::parse_faults;
use vesselnav_firmware_host::serve::{serve, ServeOptions, ServeSummary};
use vesselnav_hal_sim::controller::{ControllerError, SimController, ERROR_BAD_CONFIG};
use vesselnav_hal_sim::faults::{Fault, FaultSchedule};

const CONFIG: Configure = Configure {
    frame_period_us: 66_667,
    pulse_width_us: 100,
    timeout_us: 66_666,
    max_skew_us: 500,
};

fn start(
    frames: usize,
    opts: ServeOptions,
    fail: Vec<u16>,
) -> (SimController, std::thread::JoinHandle<ServeSummary>) {
    let rec = tagged_recording(&format!("serve_rec_{frames}_{}", opts.seed), frames);
    let (ctl, mut port) = SimController::pair().expect("pseudo-terminal pair");
    port.set_timeout(Duration::from_millis(50)).unwrap();
    let vesselnav = std::thread::spawn(move || {
        let mut link = Link::new(StdIo(port));
        let mut recon = TagReader {
            fail,
            points: POINTS_PER_CHUNK + 3,
        };
        serve::<_, _, N, N>(&mut link, &rec, &opts, &mut recon).unwrap()
    });
    (ctl, vesselnav)
}

#[test]
fn the_controller_runs_vesselnav_through_a_pty() {
    let spec = "drop=0.1,desync=0.1,corrupt=0.05,late=0.05,dup=0.05";
    let opts = ServeOptions {
        rates: parse_faults(spec).unwrap(),
        seed: 3,
        ..ServeOptions::default()
    };
    let (mut ctl, vesselnav) = start(40, opts.clone(), vec![7]);

    // Line noise first: VesselNav reports a bad packet and keeps listening.
    ctl.send_raw(&[0x13, 0x37, 0xFF, 0x00]).unwrap();
    let e = ctl.expect_error().unwrap();
    assert_eq!((e.code, e.cycle), (1, u32::MAX));
    // A refused configuration, then a good one.
    let bad = Configure {
        pulse_width_us: 70_000,
        ..CONFIG
    };
    match ctl.configure(bad) {
        Err(ControllerError::Unexpected { got, .. }) => assert!(
            matches!(*got, Message::Error(e) if e.code == ERROR_BAD_CONFIG),
            "{got:?}"
        ),
        other => panic!("bad configuration accepted: {other:?}"),
    }
    assert_eq!(ctl.expect_status().unwrap().state, 0);
    assert_eq!(ctl.configure(CONFIG).unwrap().state, 0);

    let s = ctl.run(40).unwrap();
    assert_eq!(s.armed.state, 2);
    assert_eq!(s.cycles.len(), 40);
    let schedule = FaultSchedule::seeded(&opts.rates, opts.seed, 40).unwrap();
    assert!(schedule.len() >= 5, "{} faults", schedule.len());
    for c in &s.cycles {
        match schedule.get(c.cycle) {
            Some((fault, _)) => {
                let want = match fault {
                    Fault::Drop => 1,
                    Fault::Corrupt => 2,
                    Fault::Duplicate => 3,
                    Fault::Desync => 4,
                    Fault::Late => 5,
                };
                assert_eq!((c.outcome, c.error), (want, Some(4)), "cycle {}", c.cycle);
            }
            None if c.cycle == 7 => assert_eq!((c.outcome, c.error), (0, Some(5))),
            None => {
                assert!(c.is_ok(), "cycle {c:?}");
                assert_eq!(c.chunks, 2, "a {}-point centerline", c.points.len());
                assert_eq!(c.points.len(), POINTS_PER_CHUNK + 3);
                for (j, p) in c.points.iter().enumerate() {
                    assert_eq!((p.branch, p.index as usize), (0, j));
                    assert_eq!(p.xyz_mm, [c.cycle as f32, c.cycle as f32, j as f32]);
                }
                assert!(c.latency_us >= 5_000, "{c:?}");
            }
        }
    }
    let ok = 40 - schedule.len() as u32 - u32::from(schedule.get(7).is_none());
    assert_eq!((s.end.cycles, s.end.ok, s.end.faults), (40, ok, 40 - ok));
    assert_eq!(ctl.status().unwrap(), s.end);

    // A second run replays from the first frame: the same faults at the same cycles.
    let again = ctl.run(0).unwrap();
    assert_eq!(again.cycles, s.cycles);
    drop(ctl);
    let summary = vesselnav.join().unwrap();
    assert_eq!(
        summary,
        ServeSummary {
            runs: 2,
            cycles: 80,
            ok: 2 * ok,
            bad_packets: 1,
        }
    );
}

#[test]
fn disarm_stops_a_run_after_the_current_cycle() {
    let (mut ctl, vesselnav) = start(300, ServeOptions::default(), vec![]);
    ctl.configure(CONFIG).unwrap();
    ctl.send(&Message::Arm { frames: 0 }).unwrap();
    ctl.send(&Message::Disarm).unwrap();
    // The run ends early with an idle status that counts what ran.
    let mut cycles = 0;
    let end = loop {
        match ctl.recv().unwrap() {
            Message::Status(s) if s.state == 0 => break s,
            Message::FrameDone(_) => cycles += 1,
            _ => {}
        }
    };
    assert!((1..300).contains(&cycles), "{cycles} cycles");
    assert_eq!((end.cycles, end.ok), (cycles, cycles));
    drop(ctl);
    assert_eq!(vesselnav.join().unwrap().cycles, cycles);
}

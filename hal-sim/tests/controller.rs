//! The simulated controller's checks: a device that breaks the protocol's rules is caught.

use serialport::SerialPort as _;
use std::time::Duration;
use vesselnav_drivers::link::{Link, StdIo};
use vesselnav_drivers::protocol::{
    encode, CenterlinePoint, ErrorReport, FrameDone, Message, ResultChunk, Status, MAX_FRAME,
};
use vesselnav_hal_sim::controller::{ControllerError, SimController};

fn status(state: u8, cycles: u32, ok: u32) -> Message {
    Message::Status(Status {
        state,
        cycles,
        ok,
        faults: cycles - ok,
    })
}

fn done(cycle: u32, outcome: u8) -> Message {
    Message::FrameDone(FrameDone {
        cycle,
        outcome,
        latency_us: 5_000,
    })
}

/// Runs a device that answers `Arm` with `script` and returns what the controller made of it.
/// With `bad_seq`, the first message goes out with that sequence number instead of 0.
fn run_against(script: Vec<Message>, bad_seq: Option<u16>) -> Result<u32, ControllerError> {
    let (mut ctl, mut port) = SimController::pair().unwrap();
    port.set_timeout(Duration::from_secs(5)).unwrap();
    let device = std::thread::spawn(move || {
        let mut link = Link::new(StdIo(port));
        assert_eq!(link.recv().unwrap().message, Message::Arm { frames: 2 });
        for (i, m) in script.iter().enumerate() {
            match bad_seq {
                Some(seq) if i == 0 => {
                    use std::io::Write as _;
                    let mut f = [0u8; MAX_FRAME];
                    let n = encode(m, seq, &mut f).unwrap();
                    let _ = link.io_mut().0.write_all(&f[..n]);
                }
                // The controller may stop reading at a violation: later sends may fail.
                _ => {
                    let _ = link.send(m);
                }
            }
        }
        link
    });
    let r = ctl.run(2).map(|s| s.ok());
    drop(ctl);
    drop(device.join().unwrap());
    r
}

fn chunk(cycle: u32, chunk: u16, chunks: u16) -> Message {
    let mut points = heapless::Vec::new();
    points
        .push(CenterlinePoint {
            branch: 0,
            index: chunk,
            xyz_mm: [1.0, 2.0, 3.0],
        })
        .unwrap();
    Message::Result(ResultChunk {
        cycle,
        chunk,
        chunks,
        points,
    })
}

#[test]
fn a_well_behaved_run_passes() {
    let script = vec![
        status(2, 0, 0),
        done(0, 0),
        chunk(0, 0, 2),
        chunk(0, 1, 2),
        done(1, 1),
        Message::Error(ErrorReport { code: 4, cycle: 1 }),
        status(0, 2, 1),
    ];
    assert_eq!(run_against(script, None), Ok(1));
}

#[test]
fn broken_runs_are_caught() {
    let cases: Vec<(Vec<Message>, Option<u16>, &str)> = vec![
        // A result before its cycle's FrameDone.
        (vec![status(2, 0, 0), chunk(0, 0, 1)], None, "Unexpected"),
        // Chunks out of order.
        (
            vec![status(2, 0, 0), done(0, 0), chunk(0, 1, 2)],
            None,
            "Unexpected",
        ),
        // A cycle skipped.
        (vec![status(2, 0, 0), done(1, 0)], None, "Unexpected"),
        // A fault without its Error 4.
        (
            vec![status(2, 0, 0), done(0, 2), done(1, 0)],
            None,
            "Unexpected",
        ),
        // A final status that miscounts.
        (
            vec![
                status(2, 0, 0),
                done(0, 0),
                chunk(0, 0, 1),
                done(1, 0),
                chunk(1, 0, 1),
                status(0, 2, 1),
            ],
            None,
            "Counts",
        ),
        // A wrong sequence number.
        (vec![status(2, 0, 0)], Some(7), "Sequence"),
    ];
    for (i, (script, skip, want)) in cases.into_iter().enumerate() {
        let got = run_against(script, skip);
        let name = match &got {
            Err(ControllerError::Unexpected { .. }) => "Unexpected",
            Err(ControllerError::Counts { .. }) => "Counts",
            Err(ControllerError::Sequence { .. }) => "Sequence",
            _ => "other",
        };
        assert_eq!(name, want, "case {i}: {got:?}");
    }
}

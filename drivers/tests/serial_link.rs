//! The controller link through real serial I/O: a pseudo-terminal pair from the OS.

use serialport::SerialPort;
use std::time::Duration;
use vesselnav_drivers::link::{Link, StdIo};
use vesselnav_drivers::protocol::{
    CenterlinePoint, Configure, FrameDone, Message, Status, POINTS_PER_CHUNK,
};

#[test]
fn a_session_round_trips_through_a_pty_pair() {
    let (mut master, mut slave) = serialport::TTYPort::pair().expect("pseudo-terminal pair");
    for p in [&mut master, &mut slave] {
        p.set_timeout(Duration::from_secs(5)).unwrap();
    }
    let points: Vec<CenterlinePoint> = (0..POINTS_PER_CHUNK * 3 + 1)
        .map(|i| CenterlinePoint {
            branch: (i / 10) as u16,
            index: (i % 10) as u16,
            xyz_mm: [i as f32 * 0.25, 0.0, -(i as f32)],
        })
        .collect();
    let expected = points.clone();

    // The VesselNav end: answers configure and arm, then reports one cycle and its centerline.
    let device = std::thread::spawn(move || {
        let mut link = Link::new(StdIo(slave));
        let configure = link.recv().unwrap();
        assert!(matches!(configure.message, Message::Configure(_)));
        link.send(&Message::Status(Status {
            state: 0,
            cycles: 0,
            ok: 0,
            faults: 0,
        }))
        .unwrap();
        assert_eq!(link.recv().unwrap().message, Message::Arm { frames: 1 });
        link.send(&Message::FrameDone(FrameDone {
            cycle: 0,
            outcome: 0,
            latency_us: 5_100,
        }))
        .unwrap();
        let chunks = link.send_centerline(0, &points).unwrap();
        // The port is handed back, not closed: closing a pty's slave discards what the master
        // has not read yet.
        (chunks, link)
    });

    let mut ctl = Link::new(StdIo(master));
    let cfg = Configure {
        frame_period_us: 66_667,
        pulse_width_us: 100,
        timeout_us: 66_666,
        max_skew_us: 500,
    };
    ctl.send(&Message::Configure(cfg)).unwrap();
    assert!(matches!(ctl.recv().unwrap().message, Message::Status(_)));
    ctl.send(&Message::Arm { frames: 1 }).unwrap();
    let done = ctl.recv().unwrap();
    assert_eq!(done.seq, 1);
    assert!(matches!(
        done.message,
        Message::FrameDone(FrameDone { cycle: 0, .. })
    ));
    let mut got = Vec::new();
    let mut chunks = 0;
    loop {
        match ctl.recv().unwrap().message {
            Message::Result(r) => {
                assert_eq!(r.chunk, chunks);
                chunks += 1;
                got.extend_from_slice(&r.points);
                if r.chunk + 1 == r.chunks {
                    break;
                }
            }
            m => panic!("unexpected {m:?}"),
        }
    }
    assert_eq!(device.join().unwrap().0, chunks);
    assert_eq!(chunks, 4);
    assert_eq!(got, expected);
}

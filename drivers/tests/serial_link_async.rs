//! The async controller link through real serial I/O: `tokio_serial::SerialStream::pair()`
//! (a pseudo-terminal pair under the tokio reactor), both ends async.

use std::time::Duration;
use vesselnav_drivers::link::LinkError;
use vesselnav_drivers::link_async::AsyncLink;
use vesselnav_drivers::protocol::{
    CenterlinePoint, Configure, FrameDone, Message, ProtocolError, Status, POINTS_PER_CHUNK,
};

fn points(n: usize) -> Vec<CenterlinePoint> {
    (0..n)
        .map(|i| CenterlinePoint {
            branch: (i / 9) as u16,
            index: (i % 9) as u16,
            xyz_mm: [i as f32, -0.5 * i as f32, 250.0],
        })
        .collect()
}

#[tokio::test]
async fn a_session_round_trips_through_an_async_pty_pair() {
    let (a, b) = tokio_serial::SerialStream::pair().expect("pseudo-terminal pair");
    let (mut ctl, mut dev) = (AsyncLink::new(a), AsyncLink::new(b));
    let sent = points(POINTS_PER_CHUNK * 2 + 5);
    let device = async {
        // Line noise reaches the device first: a typed error, then the next frame decodes.
        assert!(matches!(
            dev.recv().await,
            Err(LinkError::Protocol(
                ProtocolError::Framing | ProtocolError::Length
            ))
        ));
        let c = dev.recv().await.unwrap();
        assert_eq!(c.seq, 0);
        assert!(matches!(c.message, Message::Configure(_)));
        let idle = Status {
            state: 0,
            cycles: 0,
            ok: 0,
            faults: 0,
        };
        dev.send(&Message::Status(idle)).await.unwrap();
        assert_eq!(
            dev.recv().await.unwrap().message,
            Message::Arm { frames: 1 }
        );
        dev.send(&Message::FrameDone(FrameDone {
            cycle: 0,
            outcome: 0,
            latency_us: 5_100,
        }))
        .await
        .unwrap();
        dev.send_centerline(0, &sent).await.unwrap()
    };
    let controller = async {
        use tokio::io::AsyncWriteExt as _;
        ctl.io_mut().write_all(&[0x05, 0xAA, 0x00]).await.unwrap();
        ctl.send(&Message::Configure(Configure {
            frame_period_us: 66_667,
            pulse_width_us: 100,
            timeout_us: 66_666,
            max_skew_us: 500,
        }))
        .await
        .unwrap();
        assert!(matches!(
            ctl.recv().await.unwrap().message,
            Message::Status(_)
        ));
        ctl.send(&Message::Arm { frames: 1 }).await.unwrap();
        let done = ctl.recv().await.unwrap();
        assert_eq!(done.seq, 1);
        let mut got = Vec::new();
        let mut chunks = 0;
        loop {
            match ctl.recv().await.unwrap().message {
                Message::Result(r) => {
                    assert_eq!((r.cycle, r.chunk), (0, chunks));
                    chunks += 1;
                    got.extend_from_slice(&r.points);
                    if r.chunk + 1 == r.chunks {
                        break;
                    }
                }
                m => panic!("unexpected {m:?}"),
            }
        }
        (chunks, got)
    };
    let (sent_chunks, (chunks, got)) = tokio::time::timeout(Duration::from_secs(10), async {
        tokio::join!(device, controller)
    })
    .await
    .expect("the session finishes");
    assert_eq!((sent_chunks, chunks), (3, 3));
    assert_eq!(got, points(POINTS_PER_CHUNK * 2 + 5));
}

//! Behaviour of the controller protocol: round trips, rejection of damaged frames, resync, and a
//! decoder that survives arbitrary bytes.

extern crate std;

use super::*;
use proptest::prelude::*;
use std::vec::Vec as StdVec;

fn frame(m: &Message, seq: u16) -> StdVec<u8> {
    let mut out = [0u8; MAX_FRAME];
    let n = encode(m, seq, &mut out).unwrap();
    out[..n].to_vec()
}

fn decode_all(bytes: &[u8]) -> StdVec<Result<Packet, ProtocolError>> {
    let mut d = Decoder::new();
    bytes
        .iter()
        .filter_map(|&b| d.push(b).transpose())
        .collect()
}

fn full_chunk() -> ResultChunk {
    let mut points = Vec::new();
    for i in 0..POINTS_PER_CHUNK {
        points
            .push(CenterlinePoint {
                branch: (i / 5) as u16,
                index: i as u16,
                xyz_mm: [i as f32 * 0.5, -1.25, 1e3],
            })
            .unwrap();
    }
    ResultChunk {
        cycle: 41,
        chunk: 2,
        chunks: 3,
        points,
    }
}

fn every_message() -> StdVec<Message> {
    std::vec![
        Message::Configure(Configure {
            frame_period_us: 66_667,
            pulse_width_us: 100,
            timeout_us: 66_666,
            max_skew_us: 500,
        }),
        Message::Arm { frames: 1000 },
        Message::Disarm,
        Message::GetStatus,
        Message::Status(Status {
            state: 2,
            cycles: 7,
            ok: 6,
            faults: 1,
        }),
        Message::FrameDone(FrameDone {
            cycle: 9,
            outcome: 4,
            latency_us: 5_100,
        }),
        Message::Result(full_chunk()),
        Message::Error(ErrorReport {
            code: 5,
            cycle: u32::MAX,
        }),
    ]
}

#[test]
fn every_message_round_trips_and_fits() {
    for (i, m) in every_message().into_iter().enumerate() {
        let f = frame(&m, i as u16);
        assert!(f.len() <= MAX_FRAME);
        assert_eq!(
            f.iter().filter(|&&b| b == 0).count(),
            1,
            "one delimiter, at the end"
        );
        assert_eq!(*f.last().unwrap(), 0);
        let got = decode_all(&f);
        assert_eq!(
            got,
            std::vec![Ok(Packet {
                seq: i as u16,
                message: m
            })]
        );
    }
}

#[test]
fn a_known_frame_byte_for_byte() {
    // GetStatus, seq 0x0102: packet 01 04 02 01 00 00 + CRC-16/CCITT-FALSE of those six bytes.
    let packet = [0x01, 0x04, 0x02, 0x01, 0x00, 0x00];
    // Python: hex(binascii.crc_hqx(bytes([1, 4, 2, 1, 0, 0]), 0xFFFF)) == '0x18ee'.
    assert_eq!(crate::framing::crc16(&packet), 0x18EE);
    let f = frame(&Message::GetStatus, 0x0102);
    // COBS: a run of 4 non-zero bytes, then the two zero length bytes, then the CRC. This is the
    // example of docs/protocol.md.
    assert_eq!(
        f,
        std::vec![0x05, 0x01, 0x04, 0x02, 0x01, 0x01, 0x03, 0xEE, 0x18, 0x00]
    );
}

#[test]
fn damaged_frames_are_rejected_and_the_next_one_decodes() {
    let good = frame(&Message::Arm { frames: 3 }, 5);
    let mut flipped = good.clone();
    flipped[3] ^= 0x10;
    let mut stream = flipped;
    stream.extend_from_slice(&good);
    let got = decode_all(&stream);
    assert_eq!(got.len(), 2);
    assert!(got[0].is_err());
    assert_eq!(got[1].as_ref().unwrap().message, Message::Arm { frames: 3 });
}

fn raw_frame(packet_without_crc: &[u8]) -> StdVec<u8> {
    let mut p = packet_without_crc.to_vec();
    p.extend_from_slice(&crate::framing::crc16(packet_without_crc).to_le_bytes());
    let mut out = std::vec![0u8; MAX_FRAME];
    let n = cobs_encode(&p, &mut out).unwrap();
    out.truncate(n);
    out
}

#[test]
fn wrong_version_type_and_payloads_are_typed_errors() {
    assert_eq!(
        decode_frame(&raw_frame(&[2, 0x04, 0, 0, 0, 0])),
        Err(ProtocolError::Version(2))
    );
    assert_eq!(
        decode_frame(&raw_frame(&[1, 0x55, 0, 0, 0, 0])),
        Err(ProtocolError::UnknownType(0x55))
    );
    // Arm with a 3-byte payload, and GetStatus with a stray byte.
    assert_eq!(
        decode_frame(&raw_frame(&[1, 0x02, 0, 0, 3, 0, 1, 2, 3])),
        Err(ProtocolError::Payload(MessageType::Arm))
    );
    assert_eq!(
        decode_frame(&raw_frame(&[1, 0x04, 0, 0, 1, 0, 9])),
        Err(ProtocolError::Payload(MessageType::GetStatus))
    );
    // A length field that disagrees with the frame.
    assert_eq!(
        decode_frame(&raw_frame(&[1, 0x04, 0, 0, 9, 0])),
        Err(ProtocolError::Length)
    );
    // A result chunk numbered past its count.
    assert_eq!(
        decode_frame(&raw_frame(&[
            1, 0x83, 0, 0, 9, 0, 0, 0, 0, 0, 3, 0, 3, 0, 0
        ])),
        Err(ProtocolError::Payload(MessageType::Result))
    );
}

#[test]
fn an_overlong_frame_is_skipped_up_to_its_delimiter() {
    let mut stream = std::vec![0x07u8; MAX_FRAME + 50];
    stream.push(0);
    stream.extend_from_slice(&frame(&Message::Disarm, 1));
    let got = decode_all(&stream);
    assert_eq!(got[0], Err(ProtocolError::FrameTooLong));
    assert_eq!(got[1].as_ref().unwrap().message, Message::Disarm);
}

/// A duplex stream over two byte buffers, for the link test without a port.
struct Loop {
    input: StdVec<u8>,
    at: usize,
    output: StdVec<u8>,
}

impl embedded_io::ErrorType for Loop {
    type Error = embedded_io::ErrorKind;
}

impl embedded_io::Read for Loop {
    fn read(&mut self, buf: &mut [u8]) -> Result<usize, Self::Error> {
        let n = buf.len().min(self.input.len() - self.at).min(7);
        buf[..n].copy_from_slice(&self.input[self.at..self.at + n]);
        self.at += n;
        Ok(n)
    }
}

impl embedded_io::Write for Loop {
    fn write(&mut self, buf: &[u8]) -> Result<usize, Self::Error> {
        self.output.extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> Result<(), Self::Error> {
        Ok(())
    }
}

#[test]
fn a_centerline_goes_out_in_chunks_and_comes_back_whole() {
    use crate::link::{Link, LinkError};
    let points: StdVec<CenterlinePoint> = (0..(2 * POINTS_PER_CHUNK + 3))
        .map(|i| CenterlinePoint {
            branch: (i % 3) as u16,
            index: i as u16,
            xyz_mm: [i as f32, 2.0 * i as f32, -0.5],
        })
        .collect();
    let mut tx = Link::new(Loop {
        input: StdVec::new(),
        at: 0,
        output: StdVec::new(),
    });
    assert_eq!(tx.send_centerline(12, &points).unwrap(), 3);
    let wire = tx.into_inner().output;
    let mut rx = Link::new(Loop {
        input: wire,
        at: 0,
        output: StdVec::new(),
    });
    let mut back = StdVec::new();
    for (k, seq) in (0..3).zip(0u16..) {
        let p = rx.recv().unwrap();
        assert_eq!(p.seq, seq);
        match p.message {
            Message::Result(r) => {
                assert_eq!((r.cycle, r.chunk, r.chunks), (12, k, 3));
                back.extend_from_slice(&r.points);
            }
            m => panic!("{m:?}"),
        }
    }
    assert_eq!(back, points);
    assert_eq!(rx.recv(), Err(LinkError::Closed));
}

fn arb_message() -> impl Strategy<Value = Message> {
    let point =
        (any::<u16>(), any::<u16>(), any::<[f32; 3]>()).prop_map(|(b, i, p)| CenterlinePoint {
            branch: b,
            index: i,
            xyz_mm: p,
        });
    prop_oneof![
        any::<[u32; 4]>().prop_map(|c| Message::Configure(Configure {
            frame_period_us: c[0],
            pulse_width_us: c[1],
            timeout_us: c[2],
            max_skew_us: c[3],
        })),
        any::<u32>().prop_map(|frames| Message::Arm { frames }),
        Just(Message::Disarm),
        Just(Message::GetStatus),
        (any::<u8>(), any::<[u32; 3]>()).prop_map(|(s, c)| Message::Status(Status {
            state: s,
            cycles: c[0],
            ok: c[1],
            faults: c[2],
        })),
        (any::<u32>(), any::<u8>(), any::<u32>()).prop_map(|(c, o, l)| Message::FrameDone(
            FrameDone {
                cycle: c,
                outcome: o,
                latency_us: l,
            }
        )),
        (
            any::<u32>(),
            1u16..,
            proptest::collection::vec(point, 0..=POINTS_PER_CHUNK)
        )
            .prop_map(|(cycle, chunks, pts)| Message::Result(ResultChunk {
                cycle,
                chunk: chunks - 1,
                chunks,
                points: Vec::from_slice(&pts).unwrap(),
            })),
        (any::<u8>(), any::<u32>())
            .prop_map(|(code, cycle)| Message::Error(ErrorReport { code, cycle })),
    ]
}

/// Bitwise equality, so that NaN coordinates compare equal to themselves.
fn same(a: &Message, b: &Message) -> bool {
    match (a, b) {
        (Message::Result(x), Message::Result(y)) => {
            (x.cycle, x.chunk, x.chunks) == (y.cycle, y.chunk, y.chunks)
                && x.points.len() == y.points.len()
                && x.points.iter().zip(&y.points).all(|(p, q)| {
                    (p.branch, p.index) == (q.branch, q.index)
                        && p.xyz_mm.map(f32::to_bits) == q.xyz_mm.map(f32::to_bits)
                })
        }
        _ => a == b,
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn the_decoder_survives_arbitrary_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..2000)) {
        let mut d = Decoder::new();
        for b in bytes {
            let _ = d.push(b);
        }
        let _ = decode_frame(&[]);
    }

    #[test]
    fn arbitrary_messages_round_trip(m in arb_message(), seq in any::<u16>()) {
        let got = decode_all(&frame(&m, seq));
        prop_assert_eq!(got.len(), 1);
        let p = got[0].clone().unwrap();
        prop_assert_eq!(p.seq, seq);
        prop_assert!(same(&p.message, &m));
    }

    /// A damaged data byte is a burst of at most 8 bits in the packet, which CRC-16 always
    /// detects (COBS code bytes are left alone: damaging one moves the zeros of the packet).
    #[test]
    fn any_damaged_data_byte_is_detected(m in arb_message(), pos in any::<prop::sample::Index>(), x in 1u8..) {
        let mut f = frame(&m, 3);
        let body = f.len() - 1;
        let mut codes = StdVec::new();
        let mut c = 0;
        while c < body {
            codes.push(c);
            c += usize::from(f[c]);
        }
        let data: StdVec<usize> = (0..body).filter(|i| !codes.contains(i)).collect();
        let i = data[pos.index(data.len())];
        f[i] ^= x;
        for p in decode_all(&f).into_iter().flatten() {
            prop_assert!(false, "a damaged frame decoded as {:?}", p);
        }
    }
}

/// Good frames, each after a run of arbitrary bytes and a delimiter, in a stream.
fn noisy_stream(parts: &[(StdVec<u8>, Message)]) -> StdVec<u8> {
    let mut s = StdVec::new();
    for (i, (noise, m)) in parts.iter().enumerate() {
        s.extend_from_slice(noise);
        s.push(0);
        s.extend_from_slice(&frame(m, i as u16));
    }
    s
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(500))]

    /// Whatever came before, the decoder resynchronises at the next delimiter: every good frame
    /// after noise is decoded, in order, and the noise yields errors, never a panic.
    #[test]
    fn the_decoder_resyncs_after_random_bytes(
        parts in proptest::collection::vec(
            (proptest::collection::vec(any::<u8>(), 0..600), arb_message()),
            1..6,
        )
    ) {
        let got: StdVec<Packet> = decode_all(&noisy_stream(&parts)).into_iter().flatten().collect();
        // Noise decoding as a valid packet (a CRC-16 collision with a valid header) is allowed;
        // the sent frames must come out as a subsequence, in order.
        let mut want = parts.iter().enumerate().peekable();
        for p in &got {
            if let Some((i, (_, m))) = want.peek() {
                if p.seq == *i as u16 && same(&p.message, m) {
                    want.next();
                }
            }
        }
        prop_assert!(want.peek().is_none(), "frame {:?} lost", want.peek().map(|w| w.0));
    }
}

//! The controller-link decoder on arbitrary bytes: it must never panic, and every packet it
//! accepts must encode back to a frame that decodes to the same packet.
#![no_main]

use libfuzzer_sys::fuzz_target;
use vesselnav_drivers::protocol::{decode_frame, encode, Decoder, Packet, MAX_FRAME};

fn round_trips(p: &Packet) {
    let mut out = [0u8; MAX_FRAME];
    let n = encode(&p.message, p.seq, &mut out).expect("an accepted packet re-encodes");
    let again = decode_frame(&out[..n - 1]).expect("a re-encoded packet decodes");
    // Compare through the encoding: NaN coordinates are not equal to themselves.
    let mut out2 = [0u8; MAX_FRAME];
    let m = encode(&again.message, again.seq, &mut out2).expect("re-encodes");
    assert_eq!(&out[..n], &out2[..m]);
}

fuzz_target!(|data: &[u8]| {
    let mut d = Decoder::new();
    for &b in data {
        if let Ok(Some(p)) = d.push(b) {
            round_trips(&p);
        }
    }
    if let Ok(p) = decode_frame(data) {
        round_trips(&p);
    }
});

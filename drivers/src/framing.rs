//! Byte framing of the controller link: COBS (consistent overhead byte stuffing) with a zero
//! delimiter, and the packets' CRC-16.
//!
//! A packet of `n` bytes is sent as its COBS encoding (no zero byte inside, at most
//! `n + n / 254 + 1` bytes) followed by one `0x00`. A receiver that starts mid-stream, or that
//! saw a damaged frame, resynchronises at the next `0x00`. All loops are bounded by the buffer
//! lengths.

use core::fmt;

/// CRC of every packet: CRC-16/CCITT-FALSE (`CRC-16/IBM-3740`: polynomial 0x1021, initial value
/// 0xFFFF, no reflection, no final XOR; Python's `binascii.crc_hqx(data, 0xFFFF)`).
pub const PACKET_CRC: crc::Crc<u16> = crc::Crc::<u16>::new(&crc::CRC_16_IBM_3740);

/// The CRC of `bytes` (see [`PACKET_CRC`]).
pub fn crc16(bytes: &[u8]) -> u16 {
    PACKET_CRC.checksum(bytes)
}

/// The longest COBS encoding of `n` bytes, without the delimiter.
pub const fn cobs_max_encoded_len(n: usize) -> usize {
    n + n / 254 + 1
}

/// COBS framing failures.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum CobsError {
    /// The output buffer is too small.
    Overflow,
    /// The input is not a valid COBS encoding (a zero byte inside, or a code past the end).
    Malformed,
}

impl fmt::Display for CobsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Overflow => "COBS buffer too small",
            Self::Malformed => "malformed COBS frame",
        })
    }
}

impl core::error::Error for CobsError {}

/// COBS-encodes `src` into `dst` (no delimiter) and returns the encoded length.
pub fn cobs_encode(src: &[u8], dst: &mut [u8]) -> Result<usize, CobsError> {
    if dst.len() < cobs_max_encoded_len(src.len()) {
        return Err(CobsError::Overflow);
    }
    let mut code_at = 0;
    let mut out = 1;
    let mut code: u8 = 1;
    for &b in src {
        if b == 0 {
            dst[code_at] = code;
            code_at = out;
            out += 1;
            code = 1;
        } else {
            dst[out] = b;
            out += 1;
            code += 1;
            if code == 0xFF {
                dst[code_at] = code;
                code_at = out;
                out += 1;
                code = 1;
            }
        }
    }
    dst[code_at] = code;
    Ok(out)
}

/// Decodes the COBS encoding `src` (no delimiter) into `dst` and returns the decoded length.
pub fn cobs_decode(src: &[u8], dst: &mut [u8]) -> Result<usize, CobsError> {
    let mut i = 0;
    let mut out = 0;
    while i < src.len() {
        let code = src[i] as usize;
        if code == 0 || i + code > src.len() {
            return Err(CobsError::Malformed);
        }
        let run = &src[i + 1..i + code];
        if run.contains(&0) {
            return Err(CobsError::Malformed);
        }
        let end = out + run.len();
        if end > dst.len() {
            return Err(CobsError::Overflow);
        }
        dst[out..end].copy_from_slice(run);
        out = end;
        i += code;
        // A code below 0xFF stands for a zero after its run, except at the very end.
        if code < 0xFF && i < src.len() {
            if out >= dst.len() {
                return Err(CobsError::Overflow);
            }
            dst[out] = 0;
            out += 1;
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn roundtrip(src: &[u8]) -> std::vec::Vec<u8> {
        let mut enc = std::vec![0u8; cobs_max_encoded_len(src.len())];
        let n = cobs_encode(src, &mut enc).unwrap();
        assert!(!enc[..n].contains(&0));
        let mut dec = std::vec![0u8; src.len() + 1];
        let m = cobs_decode(&enc[..n], &mut dec).unwrap();
        dec.truncate(m);
        dec
    }

    #[test]
    fn known_encodings() {
        // Examples of Cheshire & Baker's paper (and Wikipedia's table).
        let cases: [(&[u8], &[u8]); 4] = [
            (&[0x00], &[0x01, 0x01]),
            (&[0x00, 0x00], &[0x01, 0x01, 0x01]),
            (&[0x11, 0x22, 0x00, 0x33], &[0x03, 0x11, 0x22, 0x02, 0x33]),
            (&[0x11, 0x00, 0x00, 0x00], &[0x02, 0x11, 0x01, 0x01, 0x01]),
        ];
        for (src, want) in cases {
            let mut enc = [0u8; 16];
            let n = cobs_encode(src, &mut enc).unwrap();
            assert_eq!(&enc[..n], want);
            assert_eq!(roundtrip(src), src);
        }
    }

    #[test]
    fn runs_of_254_non_zero_bytes() {
        let src: std::vec::Vec<u8> = (0..600).map(|i| (i % 255 + 1) as u8).collect();
        assert_eq!(roundtrip(&src), src);
    }

    #[test]
    fn crc_check_value() {
        assert_eq!(crc16(b"123456789"), 0x29B1);
    }

    proptest! {
        #[test]
        fn encode_decode_roundtrip(src in proptest::collection::vec(any::<u8>(), 0..700)) {
            prop_assert_eq!(roundtrip(&src), src);
        }

        #[test]
        fn decode_never_panics(src in proptest::collection::vec(any::<u8>(), 0..600), cap in 0usize..700) {
            let mut dst = std::vec![0u8; cap];
            let _ = cobs_decode(&src, &mut dst);
        }
    }
}

//! The declared lengths of a DICOM file, checked against its size before it is parsed.
//!
//! The parser reserves (and zero-fills) the length an element header declares before it reads
//! the value, so a few hundred bytes that claim a 2 GB element touch 2 GB of memory before the
//! read fails. This scan walks the element headers (file meta group in explicit VR little endian,
//! the data set in its transfer syntax, into sequences and items, over encapsulated pixel
//! fragments) and refuses a file in which any defined length runs past the end of the file. It
//! only ever refuses for that reason: where it cannot follow the encoding (deflated data sets, an
//! undefined-length UN), it stops and leaves the verdict to the parser.

use dicom_core::dictionary::{DataDictionary, DataDictionaryEntry, VirtualVr};
use dicom_core::{Tag, VR};
use dicom_dictionary_std::StandardDataDictionary;

/// Undefined length (sequences, items, encapsulated pixel data).
const UNDEFINED: u32 = 0xFFFF_FFFF;
/// Explicit VRs whose header has two reserved bytes and a 32-bit length.
const LONG_VRS: [&[u8; 2]; 13] = [
    b"OB", b"OD", b"OF", b"OL", b"OV", b"OW", b"SQ", b"UC", b"UN", b"UR", b"UT", b"SV", b"UV",
];
/// Implicit VR little endian; explicit VR big endian (retired); deflated explicit VR.
const TS_IMPLICIT: &str = "1.2.840.10008.1.2";
const TS_BIG_ENDIAN: &str = "1.2.840.10008.1.2.2";
const TS_DEFLATED: &[&str] = &["1.2.840.10008.1.2.1.99", "1.2.840.10008.1.2.8.1"];

#[derive(Clone, Copy)]
struct Encoding {
    explicit: bool,
    big_endian: bool,
}

struct Scan<'a> {
    b: &'a [u8],
    pos: usize,
}

impl Scan<'_> {
    fn u16(&self, at: usize, big: bool) -> u16 {
        let v = [self.b[at], self.b[at + 1]];
        if big {
            u16::from_be_bytes(v)
        } else {
            u16::from_le_bytes(v)
        }
    }

    fn u32(&self, at: usize, big: bool) -> u32 {
        let v = [self.b[at], self.b[at + 1], self.b[at + 2], self.b[at + 3]];
        if big {
            u32::from_be_bytes(v)
        } else {
            u32::from_le_bytes(v)
        }
    }

    fn fits(&self, what: &str, len: u32) -> Result<(), String> {
        let left = self.b.len() - self.pos;
        if len as usize > left {
            return Err(format!(
                "truncated: {what} declares {len} bytes but the file has only {left} left"
            ));
        }
        Ok(())
    }
}

fn element(tag: (u16, u16)) -> String {
    format!("element ({:04X},{:04X})", tag.0, tag.1)
}

/// Where the file meta group starts: after the 128-byte preamble and `DICM`, or after a bare
/// `DICM`; `None` when neither is there (the parser then says what is wrong).
fn meta_start(b: &[u8]) -> Option<usize> {
    if b.len() >= 132 && &b[128..132] == b"DICM" {
        Some(132)
    } else if b.len() >= 4 && &b[..4] == b"DICM" {
        Some(4)
    } else {
        None
    }
}

/// Checks every defined length in `bytes` (a whole DICOM file) against the bytes that follow it.
pub fn check_lengths(bytes: &[u8]) -> Result<(), String> {
    let Some(start) = meta_start(bytes) else {
        return Ok(());
    };
    let mut s = Scan {
        b: bytes,
        pos: start,
    };
    let meta = Encoding {
        explicit: true,
        big_endian: false,
    };
    let mut ts = String::new();
    // The meta group: explicit VR little endian, group 0002 only.
    while s.pos + 8 <= bytes.len() && s.u16(s.pos, false) == 0x0002 {
        let tag = (0x0002, s.u16(s.pos + 2, false));
        let Some((len, header)) = element_header(&s, meta) else {
            return Ok(());
        };
        s.pos += header;
        if len == UNDEFINED {
            return Ok(());
        }
        s.fits(&element(tag), len)?;
        if tag.1 == 0x0010 {
            let v = &bytes[s.pos..s.pos + len as usize];
            ts = String::from_utf8_lossy(v)
                .trim_end_matches(['\0', ' '])
                .to_string();
        }
        s.pos += len as usize;
    }
    if TS_DEFLATED.contains(&ts.as_str()) {
        return Ok(());
    }
    let enc = Encoding {
        explicit: ts != TS_IMPLICIT,
        big_endian: ts == TS_BIG_ENDIAN,
    };
    data_set(&mut s, enc)
}

/// (length, header size) of the element header at the scan position, `None` when it cannot be
/// followed (too short).
fn element_header(s: &Scan, enc: Encoding) -> Option<(u32, usize)> {
    let b = s.b;
    let p = s.pos;
    if !enc.explicit {
        return (p + 8 <= b.len()).then(|| (s.u32(p + 4, enc.big_endian), 8));
    }
    if p + 8 > b.len() {
        return None;
    }
    let vr = [b[p + 4], b[p + 5]];
    if LONG_VRS.iter().any(|v| **v == vr) {
        (p + 12 <= b.len()).then(|| (s.u32(p + 8, enc.big_endian), 12))
    } else {
        Some((u32::from(s.u16(p + 6, enc.big_endian)), 8))
    }
}

/// Whether a defined-length element holds nested data sets (a sequence) to walk into.
fn is_sequence(s: &Scan, tag: (u16, u16), enc: Encoding) -> bool {
    if enc.explicit {
        &s.b[s.pos + 4..s.pos + 6] == b"SQ"
    } else {
        StandardDataDictionary
            .by_tag(Tag(tag.0, tag.1))
            .is_some_and(|e| e.vr() == VirtualVr::Exact(VR::SQ))
    }
}

fn data_set(s: &mut Scan, enc: Encoding) -> Result<(), String> {
    let b = s.b;
    let mut in_fragments = false;
    // Every step moves on by at least 8 bytes.
    for _ in 0..b.len() / 8 + 1 {
        if s.pos + 8 > b.len() {
            return Ok(());
        }
        let tag = (
            s.u16(s.pos, enc.big_endian),
            s.u16(s.pos + 2, enc.big_endian),
        );
        if tag.0 == 0xFFFE {
            // Items and delimiters: tag and a 32-bit length in every transfer syntax.
            let len = s.u32(s.pos + 4, enc.big_endian);
            s.pos += 8;
            match tag.1 {
                0xE000 if len != UNDEFINED => {
                    let what = if in_fragments {
                        "a fragment of the pixel data (7FE0,0010)"
                    } else {
                        "a sequence item"
                    };
                    s.fits(what, len)?;
                    if in_fragments {
                        s.pos += len as usize;
                    }
                }
                0xE0DD => in_fragments = false,
                _ => {}
            }
            continue;
        }
        let explicit_un = enc.explicit && &b[s.pos + 4..s.pos + 6] == b"UN";
        let Some((len, header)) = element_header(s, enc) else {
            return Ok(());
        };
        if len == UNDEFINED {
            if explicit_un {
                // Its content is implicit VR; leave that case to the parser.
                return Ok(());
            }
            in_fragments = tag == (0x7FE0, 0x0010);
            s.pos += header;
            continue;
        }
        let sequence = is_sequence(s, tag, enc);
        s.pos += header;
        s.fits(&element(tag), len)?;
        if !sequence {
            s.pos += len as usize;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(ts: &str, data: &[u8]) -> Vec<u8> {
        let mut ts = ts.as_bytes().to_vec();
        if ts.len() % 2 == 1 {
            ts.push(0);
        }
        let mut f = vec![0u8; 128];
        f.extend_from_slice(b"DICM");
        f.extend_from_slice(&[0x02, 0x00, 0x10, 0x00, b'U', b'I']);
        f.extend_from_slice(&(ts.len() as u16).to_le_bytes());
        f.extend_from_slice(&ts);
        f.extend_from_slice(data);
        f
    }

    /// (0010,0010) PN "AB", explicit VR little endian.
    const NAME: [u8; 10] = [0x10, 0x00, 0x10, 0x00, b'P', b'N', 2, 0, b'A', b'B'];

    #[test]
    fn well_formed_files_pass() {
        assert_eq!(check_lengths(&file("1.2.840.10008.1.2.1", &NAME)), Ok(()));
        // Encapsulated pixel data: undefined length, an empty offset table, one fragment.
        let mut px = vec![
            0xE0, 0x7F, 0x10, 0x00, b'O', b'B', 0, 0, 0xFF, 0xFF, 0xFF, 0xFF,
        ];
        px.extend_from_slice(&[0xFE, 0xFF, 0x00, 0xE0, 0, 0, 0, 0]);
        px.extend_from_slice(&[0xFE, 0xFF, 0x00, 0xE0, 4, 0, 0, 0, 0xFF, 0xD8, 0xFF, 0xD9]);
        px.extend_from_slice(&[0xFE, 0xFF, 0xDD, 0xE0, 0, 0, 0, 0]);
        assert_eq!(check_lengths(&file("1.2.840.10008.1.2.4.70", &px)), Ok(()));
        // Not DICOM at all: the parser's verdict, not ours.
        assert_eq!(check_lengths(b"garbage"), Ok(()));
    }

    #[test]
    fn a_length_past_the_end_is_refused() {
        // OB claiming 0x8000_0000 bytes after a valid element.
        let mut data = NAME.to_vec();
        data.extend_from_slice(&[0x09, 0x00, 0x10, 0x00, b'O', b'B', 0, 0, 0, 0, 0, 0x80]);
        let e = check_lengths(&file("1.2.840.10008.1.2.1", &data)).unwrap_err();
        assert!(
            e.contains("truncated: element (0009,0010) declares 2147483648 bytes"),
            "{e}"
        );
        // Inside a sequence item (implicit VR: the dictionary says which tags are sequences).
        let mut seq = vec![0x40, 0x00, 0x75, 0x02, 24, 0, 0, 0]; // (0040,0275) SQ, 24 bytes
        seq.extend_from_slice(&[0xFE, 0xFF, 0x00, 0xE0, 16, 0, 0, 0]);
        seq.extend_from_slice(&[0x10, 0x00, 0x20, 0x00, 0, 0, 0, 0x40]); // claims 1 GiB
        seq.extend_from_slice(&[0; 8]);
        let e = check_lengths(&file(TS_IMPLICIT, &seq)).unwrap_err();
        assert!(e.contains("(0010,0020)"), "{e}");
    }

    #[test]
    fn the_fuzzer_finding_is_refused() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../fuzz/regressions/dicom_input"
        );
        let Ok(dir) = std::fs::read_dir(path) else {
            panic!("{path} is missing");
        };
        let mut n = 0;
        for entry in dir {
            let bytes = std::fs::read(entry.unwrap().path()).unwrap();
            assert!(check_lengths(&bytes).is_err());
            n += 1;
        }
        assert!(n > 0);
    }
}

//! X-ray angiography (XA) DICOM input: one frame of a single- or multi-frame XA file, its C-arm
//! geometry and the calibration the contract describes it with.
//!
//! Reads DICOM Part 10 files (with the `DICM` preamble) through dicom-rs: 8- and 16-bit
//! grayscale, uncompressed (implicit or explicit VR, little or big endian), JPEG Lossless
//! (1.2.840.10008.1.2.4.57 and .70), JPEG baseline (.4.50) and RLE Lossless (1.2.840.10008.1.2.5).
//! Other transfer syntaxes (JPEG-LS, JPEG 2000, deflate, video) are refused with their UID.
//!
//! The frame is returned in the pinhole orientation of the calibration contract (see
//! [`geometry`] and `docs/dicom.md`): the stored image with the field-of-view rotation and flip
//! undone and, for the DICOM column order, its columns mirrored. Every problem is one
//! [`XaError`] line naming the file and the tag or transfer syntax at fault.

pub mod dump;
pub mod geometry;
pub mod pair;
mod prescan;
pub mod write;

use crate::imageio::GrayImage;
use dicom_dictionary_std::tags;
use dicom_object::mem::InMemElement;
use dicom_object::DefaultDicomObject;
use dicom_pixeldata::PixelDecoder;
use geometry::{tag_names, ColumnOrder, PixelMap, XaGeometry};
use std::fmt;
use std::path::Path;
use vesselnav_drivers::calib::{CalibrationFile, VIEW_NAMES};

/// Transfer syntaxes this reader decodes: `(UID, name)`.
pub const SUPPORTED_TRANSFER_SYNTAXES: [(&str, &str); 7] = [
    ("1.2.840.10008.1.2", "Implicit VR Little Endian"),
    ("1.2.840.10008.1.2.1", "Explicit VR Little Endian"),
    ("1.2.840.10008.1.2.2", "Explicit VR Big Endian"),
    ("1.2.840.10008.1.2.4.50", "JPEG Baseline"),
    ("1.2.840.10008.1.2.4.57", "JPEG Lossless, Non-Hierarchical"),
    (
        "1.2.840.10008.1.2.4.70",
        "JPEG Lossless, First-Order Prediction",
    ),
    ("1.2.840.10008.1.2.5", "RLE Lossless"),
];

/// SOP classes accepted besides any object whose Modality is XA: XA and Enhanced XA images.
pub const XA_SOP_CLASSES: [&str; 2] = [
    "1.2.840.10008.5.1.4.1.1.12.1",
    "1.2.840.10008.5.1.4.1.1.12.1.1",
];

/// Why an XA file could not be used: one line naming the file and the tag or transfer syntax.
#[non_exhaustive]
#[derive(Debug, Clone, PartialEq)]
pub enum XaError {
    /// Not a readable DICOM Part 10 file (no preamble, truncated, corrupt).
    NotDicom {
        /// File path.
        file: String,
        /// What the parser said.
        message: String,
    },
    /// A DICOM object, but not an X-ray angiography image.
    NotXa {
        /// File path.
        file: String,
        /// Modality and SOP class found.
        found: String,
    },
    /// A transfer syntax this reader does not decode.
    UnsupportedTransferSyntax {
        /// File path.
        file: String,
        /// The UID, with its name where known.
        uid: String,
    },
    /// A required attribute is absent or empty.
    MissingTag {
        /// File path.
        file: String,
        /// Tag and name, e.g. `(0018,1110) Distance Source to Detector`.
        tag: &'static str,
    },
    /// An attribute holds a value this reader cannot use.
    BadValue {
        /// File path.
        file: String,
        /// Tag and name.
        tag: &'static str,
        /// What is wrong.
        problem: String,
    },
    /// The pixel data could not be decoded.
    Decode {
        /// File path.
        file: String,
        /// The decoder's message.
        message: String,
    },
}

impl fmt::Display for XaError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NotDicom { file, message } => {
                write!(f, "{file}: not a readable DICOM file: {message}")
            }
            Self::NotXa { file, found } => {
                write!(f, "{file}: not an X-ray angiography image: {found}")
            }
            Self::UnsupportedTransferSyntax { file, uid } => write!(
                f,
                "{file}: unsupported transfer syntax {uid}; supported: uncompressed, JPEG Lossless \
                 (1.2.840.10008.1.2.4.57, .70), JPEG Baseline (.4.50), RLE Lossless (1.2.840.10008.1.2.5)"
            ),
            Self::MissingTag { file, tag } => write!(f, "{file}: missing {tag}"),
            Self::BadValue { file, tag, problem } => write!(f, "{file}: {tag}: {problem}"),
            Self::Decode { file, message } => {
                write!(f, "{file}: cannot decode (7FE0,0010) Pixel Data: {message}")
            }
        }
    }
}

impl std::error::Error for XaError {}

impl From<XaError> for crate::error::CliError {
    fn from(e: XaError) -> Self {
        crate::error::cli_err(e)
    }
}

/// One frame of an XA file in the pinhole orientation, with its geometry.
#[derive(Debug, Clone, PartialEq)]
pub struct XaFrame {
    /// The frame, pinhole orientation, vessels dark (MONOCHROME1 is inverted).
    pub image: GrayImage,
    /// The C-arm geometry from the header.
    pub geometry: XaGeometry,
    /// Frames in the file.
    pub frames: usize,
    /// The frame read (0-based).
    pub frame: usize,
    /// Transfer syntax UID.
    pub transfer_syntax: String,
    /// Bits stored per sample (0028,0101).
    pub bits_stored: u16,
}

fn one_line(s: impl fmt::Display) -> String {
    s.to_string().replace(['\n', '\r'], " ")
}

/// Reads header values of one object, naming the file in errors.
struct Header<'a> {
    file: &'a str,
    obj: &'a DefaultDicomObject,
}

impl Header<'_> {
    fn get(&self, tag: dicom_core::Tag) -> Option<&InMemElement> {
        self.obj
            .get(tag)
            .filter(|e| e.to_str().map(|s| !s.trim().is_empty()).unwrap_or(true))
    }

    fn text(&self, tag: dicom_core::Tag) -> Option<String> {
        self.get(tag)
            .and_then(|e| e.to_str().ok())
            .map(|s| s.trim().trim_end_matches('\0').trim().to_string())
    }

    fn bad(&self, tag: &'static str, problem: String) -> XaError {
        XaError::BadValue {
            file: self.file.into(),
            tag,
            problem,
        }
    }

    fn floats(&self, tag: dicom_core::Tag, name: &'static str) -> Result<Vec<f64>, XaError> {
        let e = self.get(tag).ok_or_else(|| XaError::MissingTag {
            file: self.file.into(),
            tag: name,
        })?;
        let v = e.to_multi_float64().map_err(|_| {
            let shown = e.to_str().map(|s| s.to_string()).unwrap_or_default();
            self.bad(name, format!("{shown:?} is not a number"))
        })?;
        if v.is_empty() {
            return Err(XaError::MissingTag {
                file: self.file.into(),
                tag: name,
            });
        }
        Ok(v)
    }

    fn float(&self, tag: dicom_core::Tag, name: &'static str) -> Result<f64, XaError> {
        Ok(self.floats(tag, name)?[0])
    }

    fn uint(&self, tag: dicom_core::Tag, name: &'static str) -> Result<u32, XaError> {
        let e = self.get(tag).ok_or_else(|| XaError::MissingTag {
            file: self.file.into(),
            tag: name,
        })?;
        e.to_int::<u32>()
            .map_err(|_| self.bad(name, "is not a non-negative integer".into()))
    }

    fn geometry(&self) -> Result<XaGeometry, XaError> {
        let spacing = self.floats(tags::IMAGER_PIXEL_SPACING, tag_names::SPACING)?;
        let spacing_mm = match spacing[..] {
            [s] => [s, s],
            [r, c, ..] => [r, c],
            _ => unreachable!("floats() returns at least one value"),
        };
        let fov_rotation_deg = match self.get(tags::FIELD_OF_VIEW_ROTATION) {
            None => 0,
            Some(e) => {
                let v = e
                    .to_float64()
                    .map_err(|_| self.bad(tag_names::FOV_ROTATION, "is not a number".into()))?;
                let r = v.rem_euclid(360.0);
                if (r / 90.0 - (r / 90.0).round()).abs() > 1e-9 {
                    return Err(self.bad(
                        tag_names::FOV_ROTATION,
                        format!("{v} degrees is not a multiple of 90"),
                    ));
                }
                ((r / 90.0).round() as u16 % 4) * 90
            }
        };
        let fov_flip = match self.text(tags::FIELD_OF_VIEW_HORIZONTAL_FLIP).as_deref() {
            None | Some("NO") => false,
            Some("YES") => true,
            Some(other) => {
                return Err(self.bad(
                    tag_names::FOV_FLIP,
                    format!("{other:?}, expected YES or NO"),
                ))
            }
        };
        let g = XaGeometry {
            sid_mm: self.float(tags::DISTANCE_SOURCE_TO_DETECTOR, tag_names::SID)?,
            sod_mm: self.float(tags::DISTANCE_SOURCE_TO_PATIENT, tag_names::SOD)?,
            primary_deg: self.float(tags::POSITIONER_PRIMARY_ANGLE, tag_names::PRIMARY)?,
            secondary_deg: self.float(tags::POSITIONER_SECONDARY_ANGLE, tag_names::SECONDARY)?,
            spacing_mm,
            fov_rotation_deg,
            fov_flip,
        };
        g.validate().map_err(|e| XaError::BadValue {
            file: self.file.into(),
            tag: "geometry",
            problem: e.to_string(),
        })?;
        Ok(g)
    }
}

/// Reads frame `frame` (0-based) of the XA file at `path` in the pinhole orientation for the
/// given column order, with its geometry.
pub fn read_frame(path: &Path, frame: usize, order: ColumnOrder) -> Result<XaFrame, XaError> {
    let file = path.display().to_string();
    // A file that cannot be read is the parser's to report, with its usual message.
    if let Ok(bytes) = std::fs::read(path) {
        prescan::check_lengths(&bytes).map_err(|message| XaError::NotDicom {
            file: file.clone(),
            message,
        })?;
    }
    let obj = dicom_object::open_file(path).map_err(|e| XaError::NotDicom {
        file: file.clone(),
        message: one_line(&e),
    })?;
    let h = Header {
        file: &file,
        obj: &obj,
    };
    let modality = h.text(tags::MODALITY).unwrap_or_default();
    let sop = h.text(tags::SOP_CLASS_UID).unwrap_or_default();
    if modality != "XA" && !XA_SOP_CLASSES.contains(&sop.as_str()) {
        let shown = |s: &str| {
            if s.is_empty() {
                "absent".to_string()
            } else {
                s.to_string()
            }
        };
        return Err(XaError::NotXa {
            file,
            found: format!(
                "(0008,0060) Modality is {}, (0008,0016) SOP Class UID is {}; expected XA",
                shown(&modality),
                shown(&sop)
            ),
        });
    }
    let ts = obj
        .meta()
        .transfer_syntax()
        .trim_end_matches('\0')
        .trim()
        .to_string();
    if !SUPPORTED_TRANSFER_SYNTAXES.iter().any(|(u, _)| *u == ts) {
        let name = dicom_transfer_syntax_name(&ts);
        return Err(XaError::UnsupportedTransferSyntax {
            file,
            uid: name.map_or(ts.clone(), |n| format!("{ts} ({n})")),
        });
    }
    let geometry = h.geometry()?;
    if let Some(pos) = h.text(tags::PATIENT_POSITION) {
        if pos != "HFS" {
            return Err(h.bad(
                "(0018,5100) Patient Position",
                format!("{pos:?} is not supported (head first supine, HFS, only)"),
            ));
        }
    }
    let samples = h.get(tags::SAMPLES_PER_PIXEL).map_or(Ok(1), |_| {
        h.uint(tags::SAMPLES_PER_PIXEL, "(0028,0002) Samples per Pixel")
    })?;
    if samples != 1 {
        return Err(h.bad(
            "(0028,0002) Samples per Pixel",
            format!("{samples}; only grayscale (1) images are read"),
        ));
    }
    let photometric = h.text(tags::PHOTOMETRIC_INTERPRETATION).unwrap_or_default();
    if photometric != "MONOCHROME2" && photometric != "MONOCHROME1" {
        return Err(h.bad(
            "(0028,0004) Photometric Interpretation",
            format!("{photometric:?}; MONOCHROME1 or MONOCHROME2 expected"),
        ));
    }
    let columns = h.uint(tags::COLUMNS, "(0028,0011) Columns")? as usize;
    let rows = h.uint(tags::ROWS, "(0028,0010) Rows")? as usize;
    if columns == 0 || rows == 0 {
        return Err(h.bad("(0028,0010) Rows", format!("image is {columns}x{rows}")));
    }
    let allocated = h.uint(tags::BITS_ALLOCATED, "(0028,0100) Bits Allocated")?;
    if allocated != 8 && allocated != 16 {
        return Err(h.bad(
            "(0028,0100) Bits Allocated",
            format!("{allocated}; 8 or 16 expected"),
        ));
    }
    let stored = h.get(tags::BITS_STORED).map_or(Ok(allocated), |_| {
        h.uint(tags::BITS_STORED, "(0028,0101) Bits Stored")
    })?;
    if stored == 0 || stored > allocated {
        return Err(h.bad(
            "(0028,0101) Bits Stored",
            format!("{stored} with {allocated} bits allocated"),
        ));
    }
    let signed = h.get(tags::PIXEL_REPRESENTATION).is_some()
        && h.uint(
            tags::PIXEL_REPRESENTATION,
            "(0028,0103) Pixel Representation",
        )? == 1;
    let frames = match h.get(tags::NUMBER_OF_FRAMES) {
        None => 1,
        Some(_) => h.uint(tags::NUMBER_OF_FRAMES, "(0028,0008) Number of Frames")? as usize,
    };
    if frame >= frames.max(1) {
        return Err(h.bad(
            "(0028,0008) Number of Frames",
            format!("frame {frame} asked for, the file has {frames} (frames are 0-based)"),
        ));
    }
    if frame > 0 && h.text(tags::POSITIONER_MOTION).as_deref() == Some("DYNAMIC") {
        return Err(h.bad(
            "(0018,1500) Positioner Motion",
            format!(
                "DYNAMIC: the angles are those of frame 0, frame {frame} of a rotational run is \
                 not supported"
            ),
        ));
    }
    if obj.get(tags::PIXEL_DATA).is_none() {
        return Err(XaError::MissingTag {
            file,
            tag: "(7FE0,0010) Pixel Data",
        });
    }
    check_complete(&obj, path, &ts, frames).map_err(|message| XaError::Decode {
        file: file.clone(),
        message,
    })?;
    let decoded = obj
        .decode_pixel_data_frame(frame as u32)
        .map_err(|e| XaError::Decode {
            file: file.clone(),
            message: one_line(&e),
        })?;
    let n = columns * rows;
    let raw: Vec<u16> = if allocated == 8 {
        decoded
            .frame_data(0)
            .map(|d| d.iter().map(|&v| u16::from(v)).collect())
    } else {
        decoded.frame_data_ow(0)
    }
    .map_err(|e| XaError::Decode {
        file: file.clone(),
        message: one_line(&e),
    })?;
    if raw.len() < n {
        return Err(XaError::Decode {
            file,
            message: format!("frame has {} samples, expected {n}", raw.len()),
        });
    }
    let pixels = to_full_range(&raw[..n], stored, signed, photometric == "MONOCHROME1");
    let map = PixelMap::new(&geometry, columns, rows, order);
    let (pw, ph) = map.pinhole;
    Ok(XaFrame {
        image: GrayImage {
            width: pw,
            height: ph,
            bits: if allocated == 8 { 8 } else { 16 },
            pixels: map.apply(&pixels),
        },
        geometry,
        frames,
        frame,
        transfer_syntax: ts,
        bits_stored: stored as u16,
    })
}

/// Encapsulated pixel data must hold a fragment per frame and, when it ends the data set, end
/// with the sequence delimiter: the parser accepts a file cut inside its last fragment.
fn check_complete(
    obj: &DefaultDicomObject,
    path: &Path,
    ts: &str,
    frames: usize,
) -> Result<(), String> {
    use dicom_core::value::Value;
    let Some(Value::PixelSequence(seq)) = obj.get(tags::PIXEL_DATA).map(|e| e.value()) else {
        return Ok(());
    };
    let truncated = "the file is truncated";
    if seq.fragments().len() < frames {
        return Err(format!(
            "{} fragments for {frames} frames: {truncated}",
            seq.fragments().len()
        ));
    }
    let last_is_pixels = obj.iter().last().map(|e| e.header().tag) == Some(tags::PIXEL_DATA);
    // The item and delimiter tags of encapsulated data are little endian in every syntax here.
    const DELIMITER: [u8; 8] = [0xFE, 0xFF, 0xDD, 0xE0, 0, 0, 0, 0];
    if last_is_pixels && ts != "1.2.840.10008.1.2.2" {
        use std::io::{Read, Seek, SeekFrom};
        let mut tail = [0u8; 8];
        let ok = std::fs::File::open(path)
            .and_then(|mut f| {
                f.seek(SeekFrom::End(-8))?;
                f.read_exact(&mut tail)
            })
            .is_ok();
        if !ok || tail != DELIMITER {
            return Err(format!(
                "no sequence delimiter after the last fragment: {truncated}"
            ));
        }
    }
    Ok(())
}

/// Scales `bits`-bit samples to the full 16-bit range (an 8-bit `v` becomes `257·v`), shifting
/// signed samples to unsigned and inverting MONOCHROME1 so that vessels stay dark.
pub fn to_full_range(raw: &[u16], bits: u32, signed: bool, invert: bool) -> Vec<u16> {
    let bits = bits.clamp(1, 16);
    let max = (1u32 << bits) - 1;
    raw.iter()
        .map(|&v| {
            let mut x = u32::from(v) & max;
            if signed {
                // Two's complement in `bits` bits, shifted by half the range.
                x ^= 1 << (bits - 1);
            }
            let full = (x * 65535 + max / 2) / max;
            let full = full.min(65535) as u16;
            if invert {
                u16::MAX - full
            } else {
                full
            }
        })
        .collect()
}

fn dicom_transfer_syntax_name(uid: &str) -> Option<&'static str> {
    Some(match uid {
        "1.2.840.10008.1.2.1.99" => "Deflated Explicit VR Little Endian",
        "1.2.840.10008.1.2.4.51" => "JPEG Extended",
        "1.2.840.10008.1.2.4.80" => "JPEG-LS Lossless",
        "1.2.840.10008.1.2.4.81" => "JPEG-LS Near-Lossless",
        "1.2.840.10008.1.2.4.90" => "JPEG 2000 Lossless Only",
        "1.2.840.10008.1.2.4.91" => "JPEG 2000",
        "1.2.840.10008.1.2.4.100" | "1.2.840.10008.1.2.4.101" => "MPEG-2",
        "1.2.840.10008.1.2.4.102" | "1.2.840.10008.1.2.4.103" => "MPEG-4 AVC/H.264",
        "1.2.840.10008.1.2.4.107" | "1.2.840.10008.1.2.4.108" => "HEVC/H.265",
        "1.2.840.10008.1.2.4.201" | "1.2.840.10008.1.2.4.202" | "1.2.840.10008.1.2.4.203" => {
            "High-Throughput JPEG 2000"
        }
        _ => return None,
    })
}

/// The calibration of two views (A then B) for their pinhole images.
pub fn calibration(a: &XaFrame, b: &XaFrame) -> Result<CalibrationFile, String> {
    if (a.image.width, a.image.height) != (b.image.width, b.image.height) {
        return Err(format!(
            "view A is {}x{} but view B is {}x{}; both views must have the same size",
            a.image.width, a.image.height, b.image.width, b.image.height
        ));
    }
    let (w, h) = (a.image.width, a.image.height);
    Ok(CalibrationFile {
        image_width: w as u32,
        image_height: h as u32,
        views: vec![
            a.geometry.view_calibration(VIEW_NAMES[0], w, h),
            b.geometry.view_calibration(VIEW_NAMES[1], w, h),
        ],
    })
}

#[cfg(test)]
mod tests;

//! Writes XA DICOM files from pixels and a geometry: uncompressed or RLE Lossless, 8 or 16 bits,
//! one or more frames. Used to make synthetic test files and to export simulated cases as
//! angiography systems write them; every header field can be left out to test the reader.

use super::geometry::XaGeometry;
use dicom_core::value::{PixelFragmentSequence, Value};
use dicom_core::{DataElement, PrimitiveValue, Tag, VR};
use dicom_dictionary_std::tags;
use dicom_object::{FileMetaTableBuilder, InMemDicomObject};
use std::path::Path;

/// The XA image storage SOP class.
pub const XA_SOP_CLASS: &str = "1.2.840.10008.5.1.4.1.1.12.1";
/// Explicit VR little endian (uncompressed).
pub const EXPLICIT_LE: &str = "1.2.840.10008.1.2.1";
/// Implicit VR little endian (uncompressed).
pub const IMPLICIT_LE: &str = "1.2.840.10008.1.2";
/// RLE Lossless.
pub const RLE_LOSSLESS: &str = "1.2.840.10008.1.2.5";

/// What to write.
#[derive(Debug, Clone, PartialEq)]
pub struct XaSpec {
    /// Columns.
    pub columns: usize,
    /// Rows.
    pub rows: usize,
    /// Bits allocated, 8 or 16 (samples above the range are masked).
    pub bits_allocated: u16,
    /// Bits stored.
    pub bits_stored: u16,
    /// Frames, row-major `columns × rows` samples each.
    pub frames: Vec<Vec<u16>>,
    /// The geometry; `None` writes no geometry tag.
    pub geometry: Option<XaGeometry>,
    /// Modality (0008,0060), normally `"XA"`.
    pub modality: String,
    /// Transfer syntax UID; [`RLE_LOSSLESS`] encodes the pixels, any other UID writes them
    /// native (so an unsupported UID makes a file the reader must refuse).
    pub transfer_syntax: String,
    /// Photometric interpretation, normally `"MONOCHROME2"`.
    pub photometric: String,
    /// Tags to leave out (to test the reader's messages).
    pub omit: Vec<Tag>,
}

impl XaSpec {
    /// An 8-bit MONOCHROME2 XA file, explicit VR little endian, with this geometry.
    pub fn new(columns: usize, rows: usize, frames: Vec<Vec<u16>>, geometry: XaGeometry) -> Self {
        Self {
            columns,
            rows,
            bits_allocated: 8,
            bits_stored: 8,
            frames,
            geometry: Some(geometry),
            modality: "XA".into(),
            transfer_syntax: EXPLICIT_LE.into(),
            photometric: "MONOCHROME2".into(),
            omit: Vec::new(),
        }
    }
}

fn ds(v: f64) -> PrimitiveValue {
    // DS values are at most 16 characters.
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    PrimitiveValue::from(s.chars().take(16).collect::<String>())
}

/// PackBits-encodes one byte plane (PS3.5 G.3.1): runs of 3 or more equal bytes as replicate
/// runs, the rest as literal runs, at most 128 bytes a run; padded to an even length.
pub fn packbits(data: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(data.len() + data.len() / 64 + 2);
    let mut i = 0;
    while i < data.len() {
        let mut run = 1;
        while i + run < data.len() && run < 128 && data[i + run] == data[i] {
            run += 1;
        }
        if run >= 3 {
            out.push((257 - run) as u8);
            out.push(data[i]);
            i += run;
            continue;
        }
        let start = i;
        let run_of_three =
            |i: usize| i + 2 < data.len() && data[i + 1] == data[i] && data[i + 2] == data[i];
        while i < data.len() && i - start < 128 && !run_of_three(i) {
            i += 1;
        }
        out.push((i - start - 1) as u8);
        out.extend_from_slice(&data[start..i]);
    }
    if out.len() % 2 == 1 {
        out.push(0x80); // a no-op header
    }
    out
}

/// One RLE Lossless fragment (PS3.5 G.5) of a frame: one segment per byte of a sample, most
/// significant byte first.
pub fn rle_frame(samples: &[u16], bits_allocated: u16) -> Vec<u8> {
    let planes: Vec<Vec<u8>> = if bits_allocated == 8 {
        vec![samples.iter().map(|&v| v as u8).collect()]
    } else {
        vec![
            samples.iter().map(|&v| (v >> 8) as u8).collect(),
            samples.iter().map(|&v| v as u8).collect(),
        ]
    };
    let segments: Vec<Vec<u8>> = planes.iter().map(|p| packbits(p)).collect();
    let mut header = [0u32; 16];
    header[0] = segments.len() as u32;
    let mut offset = 64u32;
    for (k, s) in segments.iter().enumerate() {
        header[k + 1] = offset;
        offset += s.len() as u32;
    }
    let mut out: Vec<u8> = header.iter().flat_map(|v| v.to_le_bytes()).collect();
    for s in segments {
        out.extend(s);
    }
    out
}

/// Writes the file `spec` describes.
pub fn write_xa(path: &Path, spec: &XaSpec) -> Result<(), String> {
    let mut obj = InMemDicomObject::new_empty();
    let mut put = |tag: Tag, vr: VR, v: PrimitiveValue| {
        if !spec.omit.contains(&tag) {
            obj.put(DataElement::new(tag, vr, v));
        }
    };
    let uid = "1.2.826.0.1.3680043.10.1341.1";
    put(tags::SOP_CLASS_UID, VR::UI, XA_SOP_CLASS.into());
    put(tags::SOP_INSTANCE_UID, VR::UI, uid.into());
    put(tags::MODALITY, VR::CS, spec.modality.as_str().into());
    put(tags::PATIENT_POSITION, VR::CS, "HFS".into());
    put(tags::POSITIONER_MOTION, VR::CS, "STATIC".into());
    if let Some(g) = &spec.geometry {
        put(tags::DISTANCE_SOURCE_TO_DETECTOR, VR::DS, ds(g.sid_mm));
        put(tags::DISTANCE_SOURCE_TO_PATIENT, VR::DS, ds(g.sod_mm));
        put(tags::POSITIONER_PRIMARY_ANGLE, VR::DS, ds(g.primary_deg));
        put(
            tags::POSITIONER_SECONDARY_ANGLE,
            VR::DS,
            ds(g.secondary_deg),
        );
        let sp = format!(
            "{}\\{}",
            ds(g.spacing_mm[0]).to_str(),
            ds(g.spacing_mm[1]).to_str()
        );
        put(tags::IMAGER_PIXEL_SPACING, VR::DS, sp.into());
        put(
            tags::FIELD_OF_VIEW_ROTATION,
            VR::DS,
            ds(f64::from(g.fov_rotation_deg)),
        );
        put(
            tags::FIELD_OF_VIEW_HORIZONTAL_FLIP,
            VR::CS,
            if g.fov_flip { "YES" } else { "NO" }.into(),
        );
    }
    put(tags::SAMPLES_PER_PIXEL, VR::US, PrimitiveValue::from(1u16));
    put(
        tags::PHOTOMETRIC_INTERPRETATION,
        VR::CS,
        spec.photometric.as_str().into(),
    );
    put(
        tags::NUMBER_OF_FRAMES,
        VR::IS,
        spec.frames.len().to_string().into(),
    );
    put(tags::ROWS, VR::US, PrimitiveValue::from(spec.rows as u16));
    put(
        tags::COLUMNS,
        VR::US,
        PrimitiveValue::from(spec.columns as u16),
    );
    put(tags::BITS_ALLOCATED, VR::US, spec.bits_allocated.into());
    put(tags::BITS_STORED, VR::US, spec.bits_stored.into());
    put(tags::HIGH_BIT, VR::US, (spec.bits_stored - 1).into());
    put(
        tags::PIXEL_REPRESENTATION,
        VR::US,
        PrimitiveValue::from(0u16),
    );
    let n = spec.columns * spec.rows;
    if spec.frames.iter().any(|f| f.len() != n) {
        return Err(format!("every frame must have {n} samples"));
    }
    if !spec.omit.contains(&tags::PIXEL_DATA) {
        let element = if spec.transfer_syntax == RLE_LOSSLESS {
            let fragments: Vec<Vec<u8>> = spec
                .frames
                .iter()
                .map(|f| rle_frame(f, spec.bits_allocated))
                .collect();
            DataElement::new(
                tags::PIXEL_DATA,
                VR::OB,
                Value::PixelSequence(PixelFragmentSequence::new(Vec::<u32>::new(), fragments)),
            )
        } else if spec.bits_allocated == 8 {
            let mut bytes: Vec<u8> = spec.frames.iter().flatten().map(|&v| v as u8).collect();
            if bytes.len() % 2 == 1 {
                bytes.push(0);
            }
            DataElement::new(tags::PIXEL_DATA, VR::OB, PrimitiveValue::from(bytes))
        } else {
            let words: Vec<u16> = spec.frames.iter().flatten().copied().collect();
            DataElement::new(tags::PIXEL_DATA, VR::OW, PrimitiveValue::U16(words.into()))
        };
        obj.put(element);
    }
    let meta = FileMetaTableBuilder::new()
        .transfer_syntax(spec.transfer_syntax.as_str())
        .media_storage_sop_class_uid(XA_SOP_CLASS)
        .media_storage_sop_instance_uid(uid);
    let file = obj.with_meta(meta).map_err(|e| e.to_string())?;
    file.write_to_file(path)
        .map_err(|e| format!("cannot write {}: {e}", path.display()))
}

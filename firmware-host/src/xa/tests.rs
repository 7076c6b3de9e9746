use super::geometry::{ColumnOrder, XaGeometry};
use super::write::{write_xa, XaSpec, IMPLICIT_LE, RLE_LOSSLESS};
use super::*;
use std::path::PathBuf;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vesselnav-xa-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn geo() -> XaGeometry {
    XaGeometry {
        sid_mm: 976.0,
        sod_mm: 720.0,
        primary_deg: -29.3,
        secondary_deg: 25.5,
        spacing_mm: [0.390625, 0.390625],
        fov_rotation_deg: 0,
        fov_flip: false,
    }
}

/// A `w × h` frame with distinct, structured samples below `2^bits`.
fn frame(w: usize, h: usize, seed: usize, bits: u32) -> Vec<u16> {
    let max = (1usize << bits) - 1;
    (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            // Flat runs (RLE replicate runs) and ramps (literal runs).
            let v = if y % 3 == 0 {
                7 * seed
            } else {
                x * 13 + y * 5 + seed * 31
            };
            (v % (max + 1)) as u16
        })
        .collect()
}

fn mirrored(px: &[u16], w: usize) -> Vec<u16> {
    px.chunks(w)
        .flat_map(|r| r.iter().rev().copied().collect::<Vec<_>>())
        .collect()
}

#[test]
fn single_frame_8_bit_round_trips_with_geometry() {
    let (w, h) = (9, 6);
    let f = frame(w, h, 1, 8);
    let p = tmp("single8.dcm");
    write_xa(&p, &XaSpec::new(w, h, vec![f.clone()], geo())).unwrap();
    let x = read_frame(&p, 0, ColumnOrder::Mirrored).unwrap();
    assert_eq!((x.image.width, x.image.height, x.image.bits), (w, h, 8));
    assert_eq!(
        x.image.to_u8(),
        f.iter().map(|&v| v as u8).collect::<Vec<_>>()
    );
    assert_eq!(x.geometry, geo());
    assert_eq!((x.frames, x.frame, x.bits_stored), (1, 0, 8));
    // The DICOM column order mirrors the columns into the pinhole image.
    let d = read_frame(&p, 0, ColumnOrder::Dicom).unwrap();
    let want: Vec<u16> = mirrored(&f, w).iter().map(|&v| v * 257).collect();
    assert_eq!(d.image.pixels, want);
}

#[test]
fn multi_frame_16_bit_12_stored_reads_the_asked_frame() {
    let (w, h) = (8, 5);
    let frames: Vec<Vec<u16>> = (0..4).map(|k| frame(w, h, k, 12)).collect();
    for ts in [EXPLICIT_LE_UID, IMPLICIT_LE, RLE_LOSSLESS] {
        let mut spec = XaSpec::new(w, h, frames.clone(), geo());
        spec.bits_allocated = 16;
        spec.bits_stored = 12;
        spec.transfer_syntax = ts.into();
        let p = tmp(&format!("multi16-{ts}.dcm"));
        write_xa(&p, &spec).unwrap();
        for k in [0, 2, 3] {
            let x = read_frame(&p, k, ColumnOrder::Mirrored).unwrap();
            assert_eq!((x.frames, x.image.bits, x.bits_stored), (4, 16, 12), "{ts}");
            let want = to_full_range(&frames[k], 12, false, false);
            assert_eq!(x.image.pixels, want, "{ts} frame {k}");
        }
        let e = read_frame(&p, 4, ColumnOrder::Mirrored).unwrap_err();
        assert!(e.to_string().contains("(0028,0008)"), "{e}");
    }
}

const EXPLICIT_LE_UID: &str = super::write::EXPLICIT_LE;

#[test]
fn rle_8_bit_multi_frame_decodes_exactly() {
    let (w, h) = (300, 7); // rows longer than one 128-byte run
    let frames: Vec<Vec<u16>> = (0..3).map(|k| frame(w, h, k + 2, 8)).collect();
    let mut spec = XaSpec::new(w, h, frames.clone(), geo());
    spec.transfer_syntax = RLE_LOSSLESS.into();
    let p = tmp("rle8.dcm");
    write_xa(&p, &spec).unwrap();
    let x = read_frame(&p, 1, ColumnOrder::Mirrored).unwrap();
    assert_eq!(x.transfer_syntax, RLE_LOSSLESS);
    let want: Vec<u16> = frames[1].iter().map(|&v| v * 257).collect();
    assert_eq!(x.image.pixels, want);
}

#[test]
fn full_range_scaling_signed_and_monochrome1() {
    assert_eq!(to_full_range(&[0, 255], 8, false, false), vec![0, 65535]);
    assert_eq!(to_full_range(&[128], 8, false, false), vec![128 * 257]);
    assert_eq!(to_full_range(&[4095, 0], 12, false, false), vec![65535, 0]);
    // Signed 8-bit: -128 (0x80) is the darkest, 127 the brightest.
    assert_eq!(to_full_range(&[0x80, 0x7f], 8, true, false), vec![0, 65535]);
    assert_eq!(to_full_range(&[0, 255], 8, false, true), vec![65535, 0]);
    let (w, h) = (4, 4);
    let f = frame(w, h, 3, 8);
    let mut spec = XaSpec::new(w, h, vec![f.clone()], geo());
    spec.photometric = "MONOCHROME1".into();
    let p = tmp("mono1.dcm");
    write_xa(&p, &spec).unwrap();
    let x = read_frame(&p, 0, ColumnOrder::Mirrored).unwrap();
    let want: Vec<u16> = f.iter().map(|&v| 65535 - v * 257).collect();
    assert_eq!(x.image.pixels, want);
}

fn err_of(spec: &XaSpec, name: &str) -> String {
    let p = tmp(name);
    write_xa(&p, spec).unwrap();
    let e = read_frame(&p, 0, ColumnOrder::Dicom)
        .unwrap_err()
        .to_string();
    assert!(!e.contains('\n'), "one line: {e}");
    assert!(
        e.starts_with(&p.display().to_string()),
        "names the file: {e}"
    );
    e
}

#[test]
fn bad_files_get_one_line_naming_the_tag_or_syntax() {
    let (w, h) = (8, 8);
    let base = XaSpec::new(w, h, vec![frame(w, h, 1, 8)], geo());
    for (tag, name) in [
        (tags::DISTANCE_SOURCE_TO_DETECTOR, "(0018,1110)"),
        (tags::DISTANCE_SOURCE_TO_PATIENT, "(0018,1111)"),
        (tags::POSITIONER_PRIMARY_ANGLE, "(0018,1510)"),
        (tags::POSITIONER_SECONDARY_ANGLE, "(0018,1511)"),
        (tags::IMAGER_PIXEL_SPACING, "(0018,1164)"),
        (tags::PIXEL_DATA, "(7FE0,0010)"),
    ] {
        let mut s = base.clone();
        s.omit.push(tag);
        let e = err_of(&s, &format!("omit-{}.dcm", tag.element()));
        assert!(e.contains(&format!("missing {name}")), "{e}");
    }
    let mut s = base.clone();
    s.modality = "CT".into();
    // Not XA by modality, but the SOP class says XA: accepted. A CT SOP class too is refused.
    assert!(read_frame(
        &{
            let p = tmp("ct-modality.dcm");
            write_xa(&p, &s).unwrap();
            p
        },
        0,
        ColumnOrder::Dicom
    )
    .is_ok());
    s.omit.push(tags::SOP_CLASS_UID);
    let e = err_of(&s, "ct.dcm");
    assert!(e.contains("(0008,0060) Modality is CT"), "{e}");

    let mut s = base.clone();
    s.transfer_syntax = "1.2.840.10008.1.2.4.90".into();
    let e = err_of(&s, "j2k.dcm");
    assert!(
        e.contains("unsupported transfer syntax 1.2.840.10008.1.2.4.90 (JPEG 2000"),
        "{e}"
    );
    s.transfer_syntax = "1.2.840.10008.1.2.4.80".into();
    let e = err_of(&s, "jls.dcm");
    assert!(
        e.contains("1.2.840.10008.1.2.4.80 (JPEG-LS Lossless)"),
        "{e}"
    );

    let mut s = base.clone();
    s.geometry.as_mut().unwrap().sod_mm = 2000.0;
    let e = err_of(&s, "sod.dcm");
    assert!(e.contains("(0018,1111)"), "{e}");

    let mut s = base.clone();
    s.photometric = "RGB".into();
    let e = err_of(&s, "rgb.dcm");
    assert!(e.contains("(0028,0004)"), "{e}");
}

#[test]
fn truncated_and_foreign_files_are_refused() {
    let (w, h) = (64, 64);
    let p = tmp("whole.dcm");
    write_xa(&p, &XaSpec::new(w, h, vec![frame(w, h, 1, 8)], geo())).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    for (name, cut) in [("head.dcm", 200), ("half.dcm", bytes.len() / 2)] {
        let t = tmp(name);
        std::fs::write(&t, &bytes[..cut]).unwrap();
        let e = read_frame(&t, 0, ColumnOrder::Dicom)
            .unwrap_err()
            .to_string();
        assert!(!e.contains('\n'), "{e}");
        assert!(
            e.contains("not a readable DICOM file") || e.contains("(7FE0,0010)"),
            "{name}: {e}"
        );
    }
    let t = tmp("text.dcm");
    std::fs::write(&t, b"hello, not a DICOM file").unwrap();
    let e = read_frame(&t, 0, ColumnOrder::Dicom)
        .unwrap_err()
        .to_string();
    assert!(e.contains("not a readable DICOM file"), "{e}");
    let e = read_frame(Path::new("/nonexistent/a.dcm"), 0, ColumnOrder::Dicom).unwrap_err();
    assert!(e.to_string().contains("/nonexistent/a.dcm"));
}

#[test]
fn calibration_of_two_frames_is_valid_and_sized() {
    let (w, h) = (16, 12);
    let a = tmp("cal-a.dcm");
    let b = tmp("cal-b.dcm");
    write_xa(&a, &XaSpec::new(w, h, vec![frame(w, h, 1, 8)], geo())).unwrap();
    let mut g = geo();
    g.primary_deg = 30.7;
    g.secondary_deg = 23.6;
    write_xa(&b, &XaSpec::new(w, h, vec![frame(w, h, 2, 8)], g)).unwrap();
    let fa = read_frame(&a, 0, ColumnOrder::Dicom).unwrap();
    let fb = read_frame(&b, 0, ColumnOrder::Dicom).unwrap();
    let c = calibration(&fa, &fb).unwrap();
    assert_eq!((c.image_width, c.image_height), (16, 12));
    c.to_geometry().unwrap();
    let back = CalibrationFile::from_json(&c.to_json()).unwrap();
    assert_eq!(back, c);
    assert_eq!(c.views[1].k[0][0], 976.0 / 0.390625);
}

/// The static phantom's IM7 (JPEG Lossless, 9 frames): frame 4 decodes to the same samples as
/// the PNG made from it independently.
#[test]
fn real_jpeg_lossless_frame_matches_its_png() {
    let root =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/real/vukicevic_xray_angio");
    let dcm = root.join("Dataset I    - static phantom/X-Ray Angio/XRA DICOMs/IM7");
    let png = root.join("derived/IM7_frame04.png");
    if !dcm.exists() || !png.exists() {
        eprintln!("skipped: real data absent ({})", dcm.display());
        return;
    }
    let x = read_frame(&dcm, 4, ColumnOrder::Mirrored).unwrap();
    assert_eq!(x.transfer_syntax, "1.2.840.10008.1.2.4.70");
    assert_eq!((x.frames, x.image.width, x.image.height), (9, 512, 512));
    let reference = GrayImage::read(&png).unwrap();
    assert_eq!(x.image.pixels, reference.pixels);
    assert_eq!(x.geometry.sid_mm, 976.0);
    assert_eq!(x.geometry.primary_deg, -29.3);
}

#[test]
fn truncated_encapsulated_pixel_data_is_refused() {
    // dicom-rs reads a cut-off last fragment without complaint; the reader checks the end.
    let (w, h) = (64, 64);
    let frames: Vec<Vec<u16>> = (0..2).map(|k| frame(w, h, k + 2, 8)).collect();
    let mut spec = XaSpec::new(w, h, frames, geo());
    spec.transfer_syntax = RLE_LOSSLESS.into();
    let p = tmp("rle-whole.dcm");
    write_xa(&p, &spec).unwrap();
    assert!(read_frame(&p, 1, ColumnOrder::Dicom).is_ok());
    let bytes = std::fs::read(&p).unwrap();
    for cut in [bytes.len() - 8, bytes.len() - 100, bytes.len() * 2 / 3] {
        let t = tmp("rle-cut.dcm");
        std::fs::write(&t, &bytes[..cut]).unwrap();
        for frame in [0, 1] {
            let e = read_frame(&t, frame, ColumnOrder::Dicom)
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("(7FE0,0010)") && e.contains("truncated"),
                "{cut}: {e}"
            );
        }
    }
}

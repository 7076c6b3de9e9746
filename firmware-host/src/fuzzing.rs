//! Entry points of the fuzz targets under `fuzz/fuzz_targets/`: each takes arbitrary bytes, must
//! never panic, and checks what must hold of what it accepts. The normal test suite replays the
//! committed seeds (`fuzz/seeds/<target>/`) and the inputs of past findings
//! (`fuzz/regressions/<target>/`) through the same functions (`tests/fuzz_corpus.rs`), so CI runs
//! every target without libFuzzer; [`seeds`] builds the seeds
//! (`cargo run -p vesselnav-firmware-host --example fuzz_seeds -- fuzz/seeds`).

use crate::imageio::GrayImage;
use crate::recon::scale_geometry;
use crate::xa::geometry::{ColumnOrder, XaGeometry};
use crate::xa::write::{write_xa, XaSpec, RLE_LOSSLESS};
use crate::xa::{calibration as xa_calibration, read_frame};
use nalgebra::{Matrix3, Point3, Rotation3, Vector3};
use std::path::Path;
use vesselnav_core::clock::Clock;
use vesselnav_core::config::{PIPELINE_HEIGHT as H, PIPELINE_WIDTH as W};
use vesselnav_core::geometry::{BiplaneGeometry, Camera};
use vesselnav_core::image::Image;
use vesselnav_core::pipeline::{
    BiplaneReconstructor, CompactWorkspace, ReconstructorParams, ReconstructorWorkspace,
};
use vesselnav_core::reconstruct::Reconstruction;
use vesselnav_core::triangulate::TriangulationMethod;
use vesselnav_drivers::calib::CalibrationFile;
use vesselnav_drivers::heap::boxed_zeroed;
use vesselnav_hal_sim::recording::{write_png_u16, Manifest, Recording};

/// The fuzz targets, by name (the file names under `fuzz/fuzz_targets/`, but for
/// `protocol_decoder`, whose harness lives in the fuzz crate: it needs only the drivers).
pub const TARGETS: [&str; 5] = [
    "calibration",
    "recording",
    "png_input",
    "dicom_input",
    "reconstructor",
];

/// Runs target `name` on `data`; `scratch` is a folder the target may write into (the recording
/// target's frames, the DICOM target's file). Unknown names do nothing.
pub fn run_target(name: &str, data: &[u8], scratch: &Path) {
    match name {
        "calibration" => calibration(data),
        "recording" => recording(data, scratch),
        "png_input" => png_input(data),
        "dicom_input" => dicom_input(data, scratch),
        "reconstructor" => reconstructor(data),
        _ => {}
    }
}

/// The calibration parser on arbitrary text: an accepted calibration is valid, writes back to
/// JSON that parses to the same calibration, and maps to the pipeline size like `reconstruct`
/// does (or says why not).
pub fn calibration(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(c) = CalibrationFile::from_json(text) else {
        return;
    };
    let g = c.to_geometry().expect("an accepted calibration is valid");
    let json = c.to_json();
    let again = CalibrationFile::from_json(&json).expect("a written calibration parses");
    assert_eq!(again.to_json(), json, "write, parse, write is stable");
    let _ = c.check_image_size(W as u32, H as u32);
    let from = (c.image_width as usize, c.image_height as usize);
    if let Ok(s) = scale_geometry(&g, from, (W, H)) {
        let _ = s.a.project(&Point3::origin());
        let _ = s.b.project(&Point3::origin());
    }
}

/// Frames of the recording target's folder: `frames/{a,b}_00000{0,1}.png`, 256 × 256 16-bit.
pub const RECORDING_FRAMES: [&str; 4] = [
    "frames/a_000000.png",
    "frames/b_000000.png",
    "frames/a_000001.png",
    "frames/b_000001.png",
];

/// Writes the recording target's frames into `dir` (once per folder).
pub fn recording_fixture(dir: &Path) {
    if dir.join(RECORDING_FRAMES[3]).is_file() {
        return;
    }
    std::fs::create_dir_all(dir.join("frames")).expect("create the fixture's frames folder");
    for (i, name) in RECORDING_FRAMES.iter().enumerate() {
        let px: Vec<u16> = (0..W * H)
            .map(|p| ((p * 7 + i * 911) % 65_536) as u16)
            .collect();
        write_png_u16(&dir.join(name), W as u32, H as u32, &px).expect("write a fixture frame");
    }
}

/// The recording parser on an arbitrary manifest whose files live in `dir` (see
/// [`recording_fixture`]): an accepted recording's frames decode at its size and its calibration
/// is valid.
pub fn recording(data: &[u8], dir: &Path) {
    recording_fixture(dir);
    let Ok(manifest) = serde_json::from_slice::<Manifest>(data) else {
        return;
    };
    let Ok(rec) = Recording::from_manifest(dir.to_path_buf(), manifest) else {
        return;
    };
    rec.calibration()
        .to_geometry()
        .expect("an accepted recording's calibration is valid");
    let (w, h) = rec.size();
    for i in 0..rec.len().min(2) {
        rec.frame_meta(i).expect("an accepted frame has metadata");
        if let Ok((a, b)) = rec.load_frame_vec(i) {
            assert_eq!(a.len(), w as usize * h as usize);
            assert_eq!(b.len(), a.len());
        }
    }
}

/// The image input path on arbitrary bytes: decoding (PNG or TIFF), the calibration size check
/// and the resampling to the pipeline size.
pub fn png_input(data: &[u8]) {
    let Ok(img) = GrayImage::decode(data) else {
        return;
    };
    assert_eq!(img.pixels.len(), img.width * img.height);
    let calib = CalibrationFile::from_geometry(W as u32, H as u32, &base_geometry());
    let _ = calib.check_image_size(img.width as u32, img.height as u32);
    let frame = img.to_pipeline_u16();
    assert_eq!(frame.as_slice().len(), W * H);
    let _ = img.to_u8();
}

/// The DICOM input path on arbitrary bytes (written to `dir/input.dcm`, as the reader takes a
/// file): frame 0 and 1 in both column orders, and the calibration of the frame with itself.
pub fn dicom_input(data: &[u8], dir: &Path) {
    std::fs::create_dir_all(dir).expect("create the DICOM scratch folder");
    let path = dir.join("input.dcm");
    std::fs::write(&path, data).expect("write the DICOM scratch file");
    for order in [ColumnOrder::Dicom, ColumnOrder::Mirrored] {
        for frame in 0..2 {
            let Ok(f) = read_frame(&path, frame, order) else {
                continue;
            };
            assert_eq!(f.image.pixels.len(), f.image.width * f.image.height);
            if let Ok(c) = xa_calibration(&f, &f) {
                let _ = c.to_geometry();
            }
            let _ = f.image.to_pipeline_u16();
        }
    }
}

/// A plausible biplane geometry for pipeline-size images: A frontal, B lateral, source 750 mm
/// from the isocentre, detector 1000 mm from the source, 1000 px focal length.
pub fn base_geometry() -> BiplaneGeometry {
    perturbed_geometry(&[0; 8]).expect("the base geometry is valid")
}

/// The base geometry moved by eight signed bytes: B's angle (±90°), A's tilt (±45°), the focal
/// length (×0.5..×1.5), both principal points (±64 px), both distances (±375 mm), a shift.
fn perturbed_geometry(p: &[u8; 8]) -> Option<BiplaneGeometry> {
    let s = |i: usize| f64::from(p[i] as i8) / 128.0;
    let f = 1000.0 * (1.0 + 0.5 * s(2));
    let (cx, cy) = (127.5 + 64.0 * s(3), 127.5 + 64.0 * s(4));
    let k = Matrix3::new(f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0);
    let ra = Rotation3::from_euler_angles(s(1) * std::f64::consts::FRAC_PI_4, 0.0, 0.0);
    let rb = Rotation3::from_euler_angles(0.0, std::f64::consts::FRAC_PI_2 * (1.0 + s(0)), 0.0);
    let ta = Vector3::new(2.0 * s(7), 0.0, 750.0 * (1.0 + 0.5 * s(5)));
    let tb = Vector3::new(0.0, 2.0 * s(7), 750.0 * (1.0 + 0.5 * s(6)));
    Some(BiplaneGeometry {
        a: Camera::from_matrices(k, *ra.matrix(), ta).ok()?,
        b: Camera::from_matrices(k, *rb.matrix(), tb).ok()?,
    })
}

/// Overwrites up to three numbers of a calibration with raw `f64` bits (NaN, infinities, huge
/// values): `[index, 8 bytes] × 3` picks among the 42 numbers of K, R and t of both views.
fn overwrite(c: &mut CalibrationFile, raw: &[u8]) {
    for chunk in raw.chunks_exact(9).take(3) {
        let v = f64::from_le_bytes(chunk[1..9].try_into().expect("eight bytes"));
        let i = usize::from(chunk[0]) % 42;
        let view = &mut c.views[i / 21];
        let j = i % 21;
        match j {
            0..=8 => view.k[j / 3][j % 3] = v,
            9..=17 => view.r[(j - 9) / 3][(j - 9) % 3] = v,
            _ => view.t[j - 18] = v,
        }
    }
}

/// A frame made from `data` by `kind`: 0 the bytes tiled as 16-bit samples, 1 noise seeded by
/// them, 2 a checkerboard (period and levels from them), 3 one level everywhere.
fn frame(kind: u8, data: &[u8], salt: u64, out: &mut Image<u16, W, H>) {
    let byte = |i: usize| data.get(i % data.len().max(1)).copied().unwrap_or(0);
    let px = out.as_mut_slice();
    match kind % 4 {
        0 => {
            for (i, p) in px.iter_mut().enumerate() {
                *p = u16::from_le_bytes([byte(2 * i), byte(2 * i + 1)]);
            }
        }
        1 => {
            let mut x = data.iter().fold(0x9E37_79B9_7F4A_7C15u64 ^ salt, |h, &b| {
                (h ^ u64::from(b)).wrapping_mul(0x1000_0000_01B3)
            }) | 1;
            for p in px.iter_mut() {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                *p = (x >> 48) as u16;
            }
        }
        2 => {
            let period = 1 + usize::from(byte(0)) % 32;
            let lo = u16::from_le_bytes([byte(1), byte(2)]);
            let hi = u16::from_le_bytes([byte(3), byte(4)]);
            for (i, p) in px.iter_mut().enumerate() {
                let (x, y) = (i % W / period, i / W / period);
                *p = if (x + y) % 2 == 0 { lo } else { hi };
            }
        }
        _ => px.fill(u16::from_le_bytes([byte(0), byte(1)])),
    }
}

/// A clock that never moves (the fuzzed runs' timings are of no interest).
struct Frozen;

impl Clock for Frozen {
    fn now_us(&self) -> u64 {
        0
    }
}

/// `BiplaneReconstructor` on arbitrary frames and calibrations. Byte 0: frame kinds of A (bits
/// 0-1) and B (bits 2-3) (see `frame`), raw numbers in the calibration (bit 4), the
/// similar-triangles method (bit 5); bytes 1-8 move the geometry (see `perturbed_geometry`);
/// with bit 4, 27 bytes of raw numbers follow (see `overwrite`); the rest feeds the frames. A
/// calibration the contract's validation refuses is not run (the command line stops there too).
/// What must hold: no panic, every point of an accepted reconstruction is finite, and the
/// compact workspace (`reconstruct_compact`) gives the same outcome, bit for bit.
pub fn reconstructor(data: &[u8]) {
    let Some((&flags, rest)) = data.split_first() else {
        return;
    };
    let mut p = [0u8; 8];
    for (d, s) in p.iter_mut().zip(rest) {
        *d = *s;
    }
    let rest = rest.get(8..).unwrap_or(&[]);
    let Some(mut geometry) = perturbed_geometry(&p) else {
        return;
    };
    let rest = if flags & 0x10 != 0 {
        let (raw, rest) = rest.split_at(rest.len().min(27));
        let mut c = CalibrationFile::from_geometry(W as u32, H as u32, &geometry);
        overwrite(&mut c, raw);
        let Ok(g) = c.to_geometry() else {
            return;
        };
        geometry = g;
        rest
    } else {
        rest
    };
    let mut params = ReconstructorParams::default();
    if flags & 0x20 != 0 {
        params.reconstruct.method = TriangulationMethod::SimilarTriangles;
    }
    let mut a: Box<Image<u16, W, H>> = boxed_zeroed();
    let mut b: Box<Image<u16, W, H>> = boxed_zeroed();
    frame(flags & 3, rest, 1, &mut a);
    frame((flags >> 2) & 3, rest, 2, &mut b);
    let mut ws: Box<ReconstructorWorkspace<W, H>> = boxed_zeroed();
    let mut out: Box<Reconstruction> = boxed_zeroed();
    let rec = BiplaneReconstructor::new(params);
    let full = rec.reconstruct(&a, &b, &geometry, &mut ws, &Frozen, &mut out);
    // The compact workspace (views one after the other, the matching in the filter's images)
    // gives the same result.
    let mut cws: Box<CompactWorkspace<W, H>> = boxed_zeroed();
    let mut cout: Box<Reconstruction> = boxed_zeroed();
    let compact = rec.reconstruct_compact(&a, &b, &geometry, &mut cws, &Frozen, &mut cout);
    assert_eq!(
        full.as_ref().err(),
        compact.as_ref().err(),
        "compact workspace: another outcome"
    );
    if full.is_ok() {
        assert_eq!(
            out.branches(),
            cout.branches(),
            "compact workspace: other branches"
        );
        assert_eq!(
            out.all_points(),
            cout.all_points(),
            "compact workspace: other points"
        );
        for i in 0..out.num_branches() {
            for q in out.branch_points(i) {
                assert!(
                    q.x_mm.iter().all(|v| v.is_finite()),
                    "branch {i}: non-finite point {:?}",
                    q.x_mm
                );
            }
        }
    }
}

/// The seeds of target `name` as `(file name, bytes)`: valid inputs of each kind the target
/// reads, for the fuzzer to start from and for the tests to replay.
pub fn seeds(name: &str, scratch: &Path) -> Vec<(String, Vec<u8>)> {
    std::fs::create_dir_all(scratch).expect("create the seeds' scratch folder");
    let calib = CalibrationFile::from_geometry(W as u32, H as u32, &base_geometry());
    match name {
        "calibration" => {
            let mut p = calib.to_json().into_bytes();
            let mut nan = String::from_utf8(p.clone()).expect("JSON is UTF-8");
            nan = nan.replacen("1000.0", "NaN", 1);
            p.truncate(p.len() / 2);
            vec![
                ("valid.json".into(), calib.to_json().into_bytes()),
                ("nan.json".into(), nan.into_bytes()),
                ("truncated.json".into(), p),
            ]
        }
        "recording" => {
            let frame = |k: usize| {
                serde_json::json!({
                    "a": {"seq": k + 1, "timestamp_us": k * 66_667, "file": RECORDING_FRAMES[2 * k]},
                    "b": {"seq": k + 1, "timestamp_us": k * 66_667 + 2000, "file": RECORDING_FRAMES[2 * k + 1]},
                })
            };
            let cal: serde_json::Value =
                serde_json::from_str(&calib.to_json()).expect("calibration JSON");
            let m = serde_json::json!({
                "format": "vesselnav-recording", "version": 1,
                "image_width": W, "image_height": H,
                "calibration": cal,
                "frames": [frame(0), frame(1)],
            });
            vec![("two_frames.json".into(), m.to_string().into_bytes())]
        }
        "png_input" => {
            let path = scratch.join("seed.png");
            let px: Vec<u16> = (0..24 * 16).map(|i| (i * 170) as u16).collect();
            write_png_u16(&path, 24, 16, &px).expect("write the PNG seed");
            let png = std::fs::read(&path).expect("read the PNG seed");
            let mut truncated = png.clone();
            truncated.truncate(png.len() / 2);
            vec![
                ("gray16_24x16.png".into(), png),
                ("truncated.png".into(), truncated),
            ]
        }
        "dicom_input" => {
            let g = XaGeometry {
                sid_mm: 1000.0,
                sod_mm: 750.0,
                primary_deg: 30.0,
                secondary_deg: -10.0,
                spacing_mm: [0.5; 2],
                fov_rotation_deg: 90,
                fov_flip: false,
            };
            let frames = vec![(0..256).map(|i| i as u16).collect(), vec![100; 256]];
            let mut out = Vec::new();
            for (name, spec) in [
                ("native_16x16.dcm", XaSpec::new(16, 16, frames.clone(), g)),
                ("rle_16x16.dcm", {
                    let mut s = XaSpec::new(16, 16, frames, g);
                    s.transfer_syntax = RLE_LOSSLESS.into();
                    s.bits_allocated = 16;
                    s.bits_stored = 12;
                    s
                }),
            ] {
                let path = scratch.join(name);
                write_xa(&path, &spec).expect("write the DICOM seed");
                out.push((
                    name.into(),
                    std::fs::read(&path).expect("read the DICOM seed"),
                ));
            }
            out
        }
        "reconstructor" => {
            let mut out = Vec::new();
            for flags in [0x00u8, 0x05, 0x0A, 0x0F, 0x21] {
                let mut d = vec![flags, 0, 0, 0, 0, 0, 0, 0, 0];
                d.extend((0..64u8).map(|i| i.wrapping_mul(37)));
                out.push((format!("flags_{flags:02x}.bin"), d));
            }
            // A NaN in view B's K through the raw numbers.
            let mut d = vec![0x10u8, 0, 0, 0, 0, 0, 0, 0, 0, 21];
            d.extend(f64::NAN.to_le_bytes());
            d.extend([0u8; 18]);
            out.push(("raw_nan.bin".into(), d));
            out
        }
        _ => Vec::new(),
    }
}

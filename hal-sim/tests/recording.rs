//! Recordings round-trip through the writer and reader; malformed ones are rejected clearly.

use std::path::{Path, PathBuf};
use vesselnav_core::image::ImageU16;
use vesselnav_hal_sim::phantom::case::CaseParams;
use vesselnav_hal_sim::phantom::sequence::{write_recording, SequenceParams};
use vesselnav_hal_sim::phantom::tree::Kind;
use vesselnav_hal_sim::recording::{
    PlaneMeta, Recording, RecordingError, RecordingWriter, MANIFEST_FILE,
};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vesselnav-rec-{}-{name}", std::process::id()));
    std::fs::remove_dir_all(&d).ok();
    d
}

fn simulated(dir: &Path, frames: usize) -> Recording {
    let seq = SequenceParams {
        frames,
        ..SequenceParams::default()
    };
    write_recording(&CaseParams::new(Kind::Phantom, 5, 64), &seq, dir).unwrap()
}

#[test]
fn a_written_recording_reads_back_exactly() {
    let dir = tmp("roundtrip");
    let calib = vesselnav_hal_sim::phantom::carm::CArmParams::default()
        .build(64)
        .unwrap()
        .calibration;
    let mut w = RecordingWriter::create(&dir, calib.clone()).unwrap();
    let frames: Vec<(Vec<u16>, Vec<u16>)> = (0..3u16)
        .map(|k| {
            let a = (0..64 * 64)
                .map(|i| (i as u16).wrapping_mul(7).wrapping_add(k * 1000))
                .collect();
            let b = (0..64 * 64)
                .map(|i| 65535 - (i as u16).wrapping_mul(3) - k)
                .collect();
            (a, b)
        })
        .collect();
    for (k, (a, b)) in frames.iter().enumerate() {
        let meta = (
            PlaneMeta {
                seq: 10 + 2 * k as u32,
                timestamp_us: 1000 * k as u64,
            },
            PlaneMeta {
                seq: 10 + 2 * k as u32,
                timestamp_us: 1000 * k as u64 + 300,
            },
        );
        w.push_frame(meta, (a, b), None).unwrap();
    }
    w.finish().unwrap();
    let rec = Recording::open(&dir).unwrap();
    assert_eq!(rec.len(), 3);
    assert_eq!(rec.calibration(), &calib);
    let mut ia = Box::new(ImageU16::<64, 64>::filled(0));
    let mut ib = Box::new(ImageU16::<64, 64>::filled(0));
    for (k, (a, b)) in frames.iter().enumerate() {
        let m = rec.frame_meta(k).unwrap();
        assert_eq!(
            (m.a.seq, m.a.timestamp_us, m.b.timestamp_us),
            (10 + 2 * k as u32, 1000 * k as u64, 1000 * k as u64 + 300)
        );
        rec.load_frame(k, &mut ia, &mut ib).unwrap();
        assert_eq!(ia.as_slice(), &a[..]);
        assert_eq!(ib.as_slice(), &b[..]);
    }
    assert!(rec.frame_meta(3).is_none());
    assert!(matches!(
        rec.load_frame(3, &mut ia, &mut ib),
        Err(RecordingError::OutOfRange { index: 3, len: 3 })
    ));
    let mut small = Box::new(ImageU16::<32, 32>::filled(0));
    let mut small_b = Box::new(ImageU16::<32, 32>::filled(0));
    assert!(matches!(
        rec.load_frame(0, &mut small, &mut small_b),
        Err(RecordingError::SizeMismatch { .. })
    ));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_simulated_sequence_replays_with_filling_contrast() {
    let dir = tmp("sequence");
    let rec = simulated(&dir, 4);
    assert_eq!(rec.len(), 4);
    let masks: Vec<usize> = (0..4)
        .map(|k| {
            rec.load_masks(k)
                .unwrap()
                .unwrap()
                .0
                .iter()
                .filter(|&&m| m)
                .count()
        })
        .collect();
    assert!(
        masks.windows(2).all(|w| w[0] <= w[1]) && masks[0] < masks[3],
        "{masks:?}"
    );
    for k in 0..4 {
        let (a, b) = rec.load_frame_vec(k).unwrap();
        assert_eq!((a.len(), b.len()), (64 * 64, 64 * 64));
        let m = rec.frame_meta(k).unwrap();
        assert!(m.b.timestamp_us > m.a.timestamp_us);
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// Writes a valid recording, applies `edit` to its manifest's JSON and reopens it.
fn reopen_after(name: &str, edit: impl FnOnce(&mut serde_json::Value)) -> RecordingError {
    let dir = tmp(name);
    simulated(&dir, 2);
    let path = dir.join(MANIFEST_FILE);
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    edit(&mut v);
    std::fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
    let e = Recording::open(&dir).unwrap_err();
    assert!(!e.to_string().is_empty());
    std::fs::remove_dir_all(&dir).ok();
    e
}

#[test]
fn malformed_manifests_are_rejected() {
    use serde_json::json;
    let e = reopen_after("format", |v| v["format"] = json!("something-else"));
    assert!(matches!(e, RecordingError::BadFormat(_)), "{e}");
    let e = reopen_after("version", |v| v["version"] = json!(99));
    assert!(matches!(e, RecordingError::BadVersion(99)), "{e}");
    let e = reopen_after("empty", |v| v["frames"] = json!([]));
    assert!(matches!(e, RecordingError::Empty), "{e}");
    let e = reopen_after("seq", |v| v["frames"][1]["a"]["seq"] = json!(1));
    assert!(
        matches!(
            e,
            RecordingError::NonMonotonic {
                plane: 'A',
                frame: 1,
                field: "seq"
            }
        ),
        "{e}"
    );
    let e = reopen_after("time", |v| v["frames"][1]["b"]["timestamp_us"] = json!(0));
    assert!(
        matches!(
            e,
            RecordingError::NonMonotonic {
                plane: 'B',
                field: "timestamp_us",
                ..
            }
        ),
        "{e}"
    );
    let e = reopen_after("escape", |v| {
        v["frames"][0]["a"]["file"] = json!("../outside.png")
    });
    assert!(matches!(e, RecordingError::BadPath { frame: 0, .. }), "{e}");
    let e = reopen_after("missing", |v| {
        v["frames"][1]["b"]["file"] = json!("frames/nope.png")
    });
    assert!(
        matches!(e, RecordingError::MissingFile { frame: 1, .. }),
        "{e}"
    );
    let e = reopen_after("rotation", |v| {
        v["calibration"]["views"][0]["R"][0][0] = json!(2.0)
    });
    assert!(matches!(e, RecordingError::BadCalibration(_)), "{e}");
    let e = reopen_after("views", |v| {
        v["calibration"]["views"]
            .as_array_mut()
            .unwrap()
            .truncate(1)
    });
    assert!(matches!(e, RecordingError::BadCalibration(_)), "{e}");
    let e = reopen_after("size", |v| v["image_width"] = json!(32));
    assert!(matches!(e, RecordingError::SizeMismatch { .. }), "{e}");
    let e = reopen_after("shape", |v| v["frames"][0]["a"] = json!({"seq": "one"}));
    assert!(matches!(e, RecordingError::Json { .. }), "{e}");
    // Not JSON at all, and no manifest.
    let dir = tmp("garbage");
    simulated(&dir, 1);
    std::fs::write(dir.join(MANIFEST_FILE), "{\"format\": \"vesselnav-rec").unwrap();
    assert!(matches!(
        Recording::open(&dir),
        Err(RecordingError::Json { .. })
    ));
    std::fs::remove_file(dir.join(MANIFEST_FILE)).unwrap();
    assert!(matches!(
        Recording::open(&dir),
        Err(RecordingError::Io { .. })
    ));
    std::fs::remove_dir_all(&dir).ok();
}

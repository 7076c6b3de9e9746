//! Shared by the loop tests: a tiny recording whose pixels tag their frame, and a reconstructor
//! that reads the tags back.
#![allow(dead_code)]

use std::path::PathBuf;
use vesselnav_core::image::ImageU16;
use vesselnav_firmware_host::centerline::Branch;
use vesselnav_firmware_host::replay::Reconstruct;
use vesselnav_hal_sim::phantom::carm::CArmParams;
use vesselnav_hal_sim::recording::{PlaneMeta, Recording, RecordingWriter};

/// Frame side of the tagged recordings.
pub const N: usize = 16;
/// Added to plane B's tag.
pub const B_TAG: u16 = 30_000;

/// A fresh folder under the test target dir.
pub fn tmp(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Plane A pixels equal the frame index, plane B's the index plus [`B_TAG`].
pub fn tagged_recording(name: &str, frames: usize) -> Recording {
    let dir = tmp(name);
    let calib = CArmParams::default().build(N).unwrap().calibration;
    let mut w = RecordingWriter::create(&dir, calib).unwrap();
    for i in 0..frames {
        let t = i as u64 * 66_667;
        w.push_frame(
            (
                PlaneMeta {
                    seq: i as u32 + 1,
                    timestamp_us: t,
                },
                PlaneMeta {
                    seq: i as u32 + 1,
                    timestamp_us: t + 2_000,
                },
            ),
            (&vec![i as u16; N * N], &vec![i as u16 + B_TAG; N * N]),
            None,
        )
        .unwrap();
    }
    w.finish().unwrap()
}

/// Reads the tags back as a centerline of `points` points `[tag A, tag B, j]` on one branch;
/// fails on the frames listed in `fail`.
pub struct TagReader {
    /// Frames whose reconstruction fails.
    pub fail: Vec<u16>,
    /// Points per centerline.
    pub points: usize,
}

impl Reconstruct<N, N> for TagReader {
    fn reconstruct(
        &mut self,
        a: &ImageU16<N, N>,
        b: &ImageU16<N, N>,
    ) -> Result<Vec<Branch>, String> {
        let (ta, tb) = (a.as_slice()[0], b.as_slice()[0]);
        if self.fail.contains(&ta) {
            // Quotes and a comma: `events.csv` must carry them through.
            return Err(format!("no vessel found in frame {ta}, \"tag\" {ta}"));
        }
        let p = |j: usize| [f64::from(ta), f64::from(tb - B_TAG), j as f64];
        Ok(vec![Branch {
            points: (0..self.points).map(p).collect(),
            radii: vec![],
        }])
    }
}

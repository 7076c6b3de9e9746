//! Dropped-frame detection on synthetic streams, and the frame-folder adapter on PNG files.

extern crate std;

use super::*;
use std::vec::Vec;

/// Frames of one constant colour each, with the given metadata.
struct Scripted {
    metas: Vec<VideoFrameMeta>,
    at: usize,
}

impl RgbFrameSource<4, 2> for Scripted {
    type Error = ();
    fn frame_period_us(&self) -> u32 {
        40_000
    }
    fn next_frame(&mut self, buf: &mut RgbFrame<4, 2>) -> Result<Option<VideoFrameMeta>, ()> {
        let Some(&m) = self.metas.get(self.at) else {
            return Ok(None);
        };
        self.at += 1;
        buf.as_mut_slice().fill([m.number as u8, 0, 0]);
        Ok(Some(m))
    }
}

fn meta(number: u64, timestamp_us: u64) -> VideoFrameMeta {
    VideoFrameMeta {
        number,
        timestamp_us,
    }
}

#[test]
fn gaps_in_numbers_or_time_are_dropped_frames_and_jitter_is_not() {
    let metas = std::vec![
        meta(0, 0),
        meta(1, 40_000 + 15_000), // jitter within 1.5 periods
        meta(2, 80_000),
        meta(5, 200_000), // numbers skip 3 and 4
        meta(6, 320_000), // the number follows but the time skips 2 periods
        meta(6, 330_000), // repeated number
        meta(7, 360_000),
    ];
    let mut feed = EndoscopeFeed::new::<4, 2>(Scripted { metas, at: 0 }, DropParams::DEFAULT);
    let mut buf = Image::<Rgb8, 4, 2>::filled([0; 3]);
    let mut got = Vec::new();
    loop {
        match feed.next(&mut buf) {
            Ok(Some(f)) => {
                assert_eq!(buf.as_slice()[0][0] as u64, f.meta.number);
                got.push((f.meta.number, f.dropped_before));
            }
            Ok(None) => break,
            Err(FeedError::NotAfter { previous, frame }) => {
                assert_eq!((previous.number, frame.number), (6, 6));
                got.push((frame.number, u64::MAX));
            }
            Err(e) => panic!("{e}"),
        }
    }
    assert_eq!(
        got,
        [
            (0, 0),
            (1, 0),
            (2, 0),
            (5, 2),
            (6, 2),
            (6, u64::MAX),
            (7, 0)
        ]
    );
    assert_eq!(
        feed.stats(),
        FeedStats {
            frames: 6,
            dropped: 4,
            rejected: 1,
        }
    );
}

#[test]
fn a_zero_period_does_not_divide_by_zero() {
    let mut d = DropDetector::new(0, DropParams::DEFAULT);
    assert_eq!(d.check(meta(0, 0)), Ok(0));
    assert_eq!(d.check(meta(1, 3)), Ok(2));
}

#[cfg(feature = "std")]
mod folder {
    use super::*;
    use std::path::PathBuf;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(std::format!("vesselnav_{name}_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn write(path: &std::path::Path, w: u32, h: u32, c: [u8; 3]) {
        let img = image::RgbImage::from_pixel(w, h, image::Rgb(c));
        img.save(path).unwrap();
    }

    #[test]
    fn a_png_folder_plays_in_order_and_a_missing_file_is_a_dropped_frame() {
        let d = dir("endo_folder");
        for n in [0u8, 1, 2, 4, 5] {
            write(&d.join(std::format!("{n:06}.png")), 8, 4, [n * 10, 7, 200]);
        }
        // Another size is resampled.
        write(&d.join("000006.png"), 16, 8, [60, 7, 200]);
        std::fs::write(d.join("notes.txt"), "not a frame").unwrap();
        let src = FrameFolder::open(&d, 25.0).unwrap();
        assert_eq!(src.len(), 6);
        let mut feed = EndoscopeFeed::new::<8, 4>(src, DropParams::DEFAULT);
        let mut buf = Image::<Rgb8, 8, 4>::filled([0; 3]);
        let mut got = Vec::new();
        while let Some(f) = feed.next(&mut buf).unwrap() {
            assert!(buf
                .as_slice()
                .iter()
                .all(|&p| p == [f.meta.number as u8 * 10, 7, 200]));
            assert_eq!(f.meta.timestamp_us, f.meta.number * 40_000);
            got.push((f.meta.number, f.dropped_before));
        }
        assert_eq!(got, [(0, 0), (1, 0), (2, 0), (4, 1), (5, 0), (6, 0)]);
        assert_eq!(feed.stats().dropped, 1);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn bad_folders_and_rates_are_typed_errors() {
        let d = dir("endo_empty");
        assert!(matches!(
            FrameFolder::open(&d, 30.0),
            Err(FolderError::Empty(_))
        ));
        assert!(matches!(
            FrameFolder::open(&d, 0.0),
            Err(FolderError::BadFps(_))
        ));
        assert!(matches!(
            FrameFolder::open(d.join("missing"), 30.0),
            Err(FolderError::List(..))
        ));
        std::fs::write(d.join("000000.png"), b"not a png").unwrap();
        let mut src = FrameFolder::open(&d, 30.0).unwrap();
        let mut buf = Image::<Rgb8, 2, 2>::filled([0; 3]);
        assert!(matches!(
            RgbFrameSource::<2, 2>::next_frame(&mut src, &mut buf),
            Err(FolderError::Decode(..))
        ));
        std::fs::remove_dir_all(&d).unwrap();
    }
}

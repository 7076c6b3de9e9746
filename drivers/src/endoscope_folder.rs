//! A folder of PNG frames as an endoscope source (`std`).
//!
//! Frames are the folder's `.png` files in name order. A file whose stem is a number (the scene
//! contract's `000000.png`, `000001.png`, ...) carries that frame number, so a missing file shows
//! up as a dropped frame; other names are numbered by position. Frame `n` is stamped
//! `n · frame_period_us`. Frames of another size are resampled to `W × H` (triangle filter), as
//! the image contract says; 16-bit and grayscale PNGs are converted to 8-bit RGB.

use super::{RgbFrame, RgbFrameSource, VideoFrameMeta};
use image::imageops::{resize, FilterType};
use std::fmt;
use std::path::{Path, PathBuf};

/// Why a frame folder could not be read.
#[derive(Debug)]
pub enum FolderError {
    /// The folder could not be listed.
    List(PathBuf, std::io::Error),
    /// The folder holds no PNG frame.
    Empty(PathBuf),
    /// A frame could not be decoded.
    Decode(PathBuf, image::ImageError),
    /// The frame rate is not positive and finite.
    BadFps(f64),
}

impl fmt::Display for FolderError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::List(p, e) => write!(f, "cannot list {}: {e}", p.display()),
            Self::Empty(p) => write!(f, "no PNG frames in {}", p.display()),
            Self::Decode(p, e) => write!(f, "cannot decode {}: {e}", p.display()),
            Self::BadFps(v) => write!(f, "frame rate {v} must be positive and finite"),
        }
    }
}

impl std::error::Error for FolderError {}

/// The frames of a folder, in name order.
#[derive(Debug, Clone)]
pub struct FrameFolder {
    frames: Vec<(u64, PathBuf)>,
    next: usize,
    period_us: u32,
}

impl FrameFolder {
    /// Lists the PNG frames of `dir`, played at `fps` frames per second.
    pub fn open(dir: impl AsRef<Path>, fps: f64) -> Result<Self, FolderError> {
        let dir = dir.as_ref();
        if !(fps.is_finite() && fps > 0.0) {
            return Err(FolderError::BadFps(fps));
        }
        let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|e| FolderError::List(dir.to_path_buf(), e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("png")))
            .collect();
        paths.sort();
        if paths.is_empty() {
            return Err(FolderError::Empty(dir.to_path_buf()));
        }
        let numbered = paths.iter().all(|p| stem_number(p).is_some());
        let frames = paths
            .into_iter()
            .enumerate()
            .map(|(i, p)| {
                let n = if numbered { stem_number(&p) } else { None };
                (n.unwrap_or(i as u64), p)
            })
            .collect();
        Ok(Self {
            frames,
            next: 0,
            period_us: (1e6 / fps).round().clamp(1.0, f64::from(u32::MAX)) as u32,
        })
    }

    /// Frames in the folder.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether the folder has no frame (never true for an opened folder).
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }
}

fn stem_number(p: &Path) -> Option<u64> {
    p.file_stem()?.to_str()?.parse().ok()
}

impl<const W: usize, const H: usize> RgbFrameSource<W, H> for FrameFolder {
    type Error = FolderError;

    fn frame_period_us(&self) -> u32 {
        self.period_us
    }

    fn next_frame(
        &mut self,
        buf: &mut RgbFrame<W, H>,
    ) -> Result<Option<VideoFrameMeta>, FolderError> {
        let Some((number, path)) = self.frames.get(self.next) else {
            return Ok(None);
        };
        self.next += 1;
        let img = image::open(path)
            .map_err(|e| FolderError::Decode(path.clone(), e))?
            .to_rgb8();
        let img = if img.dimensions() == (W as u32, H as u32) {
            img
        } else {
            resize(&img, W as u32, H as u32, FilterType::Triangle)
        };
        for (d, s) in buf.as_mut_slice().iter_mut().zip(img.pixels()) {
            *d = s.0;
        }
        Ok(Some(VideoFrameMeta {
            number: *number,
            timestamp_us: number * u64::from(self.period_us),
        }))
    }
}

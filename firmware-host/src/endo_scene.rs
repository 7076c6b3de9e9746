//! Reading an endoscopic scene folder (DESIGN.md, "Endoscopic scene folder"): intrinsics,
//! frames in name order, seed patches; frames resized to the pipeline's `W × H`.

use crate::error::{cli_err, CliResult};
use image::imageops::{resize, FilterType};
use serde::Deserialize;
use std::path::{Path, PathBuf};
use vesselnav_core::endo::Rgb8;
use vesselnav_core::image::Image;

/// `intrinsics.json`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
pub struct SceneIntrinsics {
    /// Frame width, pixels.
    pub width: usize,
    /// Frame height, pixels.
    pub height: usize,
    /// Frame rate, frames per second.
    pub fps: f32,
    /// Focal length along x, pixels.
    pub fx: f32,
    /// Focal length along y, pixels.
    pub fy: f32,
    /// Principal point column.
    pub cx: f32,
    /// Principal point row.
    pub cy: f32,
}

/// One seed patch of `seeds.json`.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
pub struct Seed {
    /// "kidney", "tumour" or "background".
    pub label: String,
    /// Frame index it was marked on.
    pub frame: usize,
    /// Left column (frame pixels).
    pub x: usize,
    /// Top row.
    pub y: usize,
    /// Width.
    pub w: usize,
    /// Height.
    pub h: usize,
}

impl Seed {
    /// The tissue class of the appearance cue: 0 background, 1 kidney, 2 tumour.
    pub fn class(&self) -> Option<u8> {
        match self.label.as_str() {
            "background" => Some(0),
            "kidney" => Some(1),
            "tumour" | "tumor" => Some(2),
            _ => None,
        }
    }
}

/// A scene folder opened for reading.
#[derive(Debug, Clone)]
pub struct SceneDir {
    /// The folder.
    pub dir: PathBuf,
    /// Its intrinsics.
    pub intrinsics: SceneIntrinsics,
    /// Its frames, in name order.
    pub frames: Vec<PathBuf>,
}

impl SceneDir {
    /// Opens `dir`: reads `intrinsics.json` and lists `frames/*.png`.
    pub fn open(dir: &Path) -> CliResult<Self> {
        let ip = dir.join("intrinsics.json");
        let text = std::fs::read_to_string(&ip)
            .map_err(|e| cli_err(format!("cannot read {}: {e}", ip.display())))?;
        let intrinsics: SceneIntrinsics =
            serde_json::from_str(&text).map_err(|e| cli_err(format!("{}: {e}", ip.display())))?;
        if !intrinsics.fps.is_finite()
            || intrinsics.fps <= 0.0
            || intrinsics.width == 0
            || intrinsics.height == 0
        {
            return Err(cli_err(format!(
                "{}: width, height and fps must be positive",
                ip.display()
            )));
        }
        let fd = dir.join("frames");
        let mut frames: Vec<PathBuf> = std::fs::read_dir(&fd)
            .map_err(|e| cli_err(format!("cannot read {}: {e}", fd.display())))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("png")))
            .collect();
        frames.sort();
        if frames.is_empty() {
            return Err(cli_err(format!("no PNG frames in {}", fd.display())));
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            intrinsics,
            frames,
        })
    }

    /// Reads `seeds.json`; refuses a missing file, unknown labels, patches outside the frames
    /// and a tissue without any patch (`need_tumour`: the tumour too).
    pub fn seeds(&self, need_tumour: bool) -> CliResult<Vec<Seed>> {
        let sp = self.dir.join("seeds.json");
        let text = std::fs::read_to_string(&sp).map_err(|e| {
            cli_err(format!(
                "missing seeds: cannot read {} ({e}); mark 20x20 patches of kidney, tumour and \
                 background",
                sp.display()
            ))
        })?;
        let seeds: Vec<Seed> =
            serde_json::from_str(&text).map_err(|e| cli_err(format!("{}: {e}", sp.display())))?;
        let k = &self.intrinsics;
        for s in &seeds {
            if s.class().is_none() {
                return Err(cli_err(format!(
                    "{}: unknown seed label {:?} (kidney, tumour or background)",
                    sp.display(),
                    s.label
                )));
            }
            if s.w == 0 || s.h == 0 || s.x + s.w > k.width || s.y + s.h > k.height {
                return Err(cli_err(format!(
                    "{}: seed patch at ({}, {}) size {}x{} leaves the {}x{} frame",
                    sp.display(),
                    s.x,
                    s.y,
                    s.w,
                    s.h,
                    k.width,
                    k.height
                )));
            }
            if s.frame >= self.frames.len() {
                return Err(cli_err(format!(
                    "{}: seed on frame {} but the clip has {} frames",
                    sp.display(),
                    s.frame,
                    self.frames.len()
                )));
            }
        }
        let mut need = vec![("kidney", 1u8), ("background", 0)];
        if need_tumour {
            need.push(("tumour", 2));
        }
        for (name, c) in need {
            if !seeds.iter().any(|s| s.class() == Some(c)) {
                return Err(cli_err(format!(
                    "missing seeds: {} has no {name} patch",
                    sp.display()
                )));
            }
        }
        Ok(seeds)
    }

    /// Reads frame `i` into `out`, resized to `W × H` when its size differs.
    pub fn read_frame<const W: usize, const H: usize>(
        &self,
        i: usize,
        out: &mut Image<Rgb8, W, H>,
    ) -> CliResult {
        let p = &self.frames[i];
        let img = image::open(p)
            .map_err(|e| cli_err(format!("cannot read {}: {e}", p.display())))?
            .to_rgb8();
        let img = if img.width() as usize == W && img.height() as usize == H {
            img
        } else {
            resize(&img, W as u32, H as u32, FilterType::Triangle)
        };
        for (d, s) in out.as_mut_slice().iter_mut().zip(img.pixels()) {
            *d = s.0;
        }
        Ok(())
    }
}

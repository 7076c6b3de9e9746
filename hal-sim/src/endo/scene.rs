//! A simulated partial-nephrectomy scene and its folder (DESIGN.md, "Endoscopic scene folder").
//!
//! ```text
//! SCENE/
//!   frames/000000.png ...   RGB frames
//!   intrinsics.json         {"width", "height", "fps", "fx", "fy", "cx", "cy"}
//!   seeds.json              20×20 seed patches of kidney, tumour and background on frame 0
//!   models/models.json      kidney, tumour, artery, vein meshes (PLY, mm, CT frame) and HU
//!   init_pose.json          a rough CT → camera pose (a few degrees and millimetres off)
//!   true_pose.json          the exact pose of the last frame (breathing included)
//!   labels_gt.png           labels of the last frame, visible or occluded alike
//!   visibility_gt.png       255 where the labelled structure is the visible surface
//!   surface_gt.png          visible surface class (0 other, 1 kidney, 2 tumour, 5 fat, 6 tool)
//!   scene.json              what the scene was made from (seed, heart rate, amplitudes, events)
//! ```

use super::anatomy::{label, rotation, Anatomy, V3};
use super::render::{ground_truth, render, Events, Frame, Intrinsics};
use crate::phantom::rng::Rng;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::Path;

/// Side of a seed patch, pixels (paper B: 20×20).
pub const SEED_PATCH: usize = 20;

/// A seed patch may hold specular highlights on at most 1/this of its pixels.
pub const SEED_MAX_GLARE_DIV: usize = 20;

/// Parameters of a scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EndoSceneParams {
    /// Seed of every random choice: the same parameters give the same bytes.
    pub seed: u64,
    /// Length of the clip, seconds.
    pub seconds: f32,
    /// Frame width, pixels (default 480, paper B).
    pub width: usize,
    /// Frame height, pixels (default 270).
    pub height: usize,
    /// Frame rate (default 30).
    pub fps: f32,
    /// Heart rate, beats per minute (`None`: drawn in 60–100).
    pub heart_bpm: Option<f32>,
    /// Peak sideways motion of the fat over the artery, pixels (default 0.4).
    pub artery_px: f32,
    /// Peak sideways motion of the fat over the vein, pixels (default 0.2).
    pub vein_px: f32,
    /// Camera noise, grey levels (default 2.0).
    pub noise_sigma: f32,
    /// A tool passes through the view (default true): in during `tool_window` (fractions of
    /// the clip).
    pub tool: bool,
    /// When the tool is in view, as fractions of the clip (default 0.05–0.3).
    pub tool_window: [f32; 2],
    /// Smoke rises from this fraction of the clip on (default 0.5; `None`: no smoke).
    pub smoke_from: Option<f32>,
}

impl EndoSceneParams {
    /// The defaults for `seed` and `seconds` (see each field).
    pub fn new(seed: u64, seconds: f32) -> Self {
        Self {
            seed,
            seconds,
            width: 480,
            height: 270,
            fps: 30.0,
            heart_bpm: None,
            artery_px: 0.4,
            vein_px: 0.2,
            noise_sigma: 2.0,
            tool: true,
            tool_window: [0.05, 0.3],
            smoke_from: Some(0.5),
        }
    }
}

/// Why a scene could not be made or written.
#[derive(Debug)]
pub enum SceneError {
    /// A parameter is out of range.
    BadParams(String),
    /// Writing a file failed.
    Io(String),
}

impl fmt::Display for SceneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BadParams(m) => write!(f, "bad scene parameters: {m}"),
            Self::Io(m) => write!(f, "{m}"),
        }
    }
}

impl std::error::Error for SceneError {}

/// A 20×20 seed patch (top-left corner), as `seeds.json` lists them.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SeedPatch {
    /// "kidney", "tumour" or "background".
    pub label: String,
    /// Frame index the patch was marked on.
    pub frame: usize,
    /// Left column.
    pub x: usize,
    /// Top row.
    pub y: usize,
    /// Width.
    pub w: usize,
    /// Height.
    pub h: usize,
}

/// `scene.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneInfo {
    /// Seed.
    pub seed: u64,
    /// Frames written.
    pub frames: usize,
    /// Heart rate, beats per minute.
    pub heart_bpm: f32,
    /// Breathing rate, breaths per minute.
    pub breathing_per_min: f32,
    /// Peak pulsation over the artery, pixels.
    pub artery_px: f32,
    /// Peak pulsation over the vein, pixels.
    pub vein_px: f32,
    /// Tool in view from, seconds (equal to `tool_out_s` when there is no tool).
    pub tool_in_s: f32,
    /// Tool in view until, seconds.
    pub tool_out_s: f32,
    /// Smoke from, seconds (null when none).
    pub smoke_s: Option<f32>,
    /// Camera noise, grey levels.
    pub noise_sigma: f32,
}

/// A scene: anatomy, camera and events.
pub struct EndoScene {
    /// Its parameters.
    pub params: EndoSceneParams,
    /// The anatomy.
    pub anatomy: Anatomy,
    /// Tool, smoke, noise.
    pub events: Events,
    /// The camera.
    pub intrinsics: Intrinsics,
}

impl EndoScene {
    /// Draws the scene of `p`.
    pub fn new(p: EndoSceneParams) -> Result<Self, SceneError> {
        if !(p.seconds > 0.0 && p.seconds <= 600.0 && p.fps > 0.0 && p.fps <= 240.0) {
            return Err(SceneError::BadParams(
                "seconds in (0, 600], fps in (0, 240]".into(),
            ));
        }
        if p.width < 64 || p.height < 36 || p.width > 4096 || p.height > 4096 {
            return Err(SceneError::BadParams(
                "frame size 64x36 to 4096x4096".into(),
            ));
        }
        if p.heart_bpm.is_some_and(|b| !(20.0..=240.0).contains(&b))
            || ![p.artery_px, p.vein_px, p.noise_sigma]
                .iter()
                .all(|v| (0.0..=20.0).contains(v))
        {
            return Err(SceneError::BadParams(
                "heart rate 20-240 bpm, amplitudes and noise 0-20".into(),
            ));
        }
        let anatomy = Anatomy::generate(p.seed, p.heart_bpm, p.artery_px, p.vein_px);
        let mut rng = Rng::stream(p.seed, 0x6576_656e);
        let (tool_in_s, tool_out_s) = if p.tool {
            (p.tool_window[0] * p.seconds, p.tool_window[1] * p.seconds)
        } else {
            (0.0, 0.0)
        };
        let events = Events {
            tool_in_s,
            tool_out_s,
            tool_entry: rng.uniform() as f32,
            smoke_s: p.smoke_from.map_or(f32::INFINITY, |f| f * p.seconds),
            smoke_alpha: rng.range(0.25, 0.4) as f32,
            smoke_at: [rng.range(0.3, 0.7) as f32, rng.range(0.2, 0.5) as f32],
            noise_sigma: p.noise_sigma,
            seed: (p.seed as u32) ^ 0x5eed_0000,
        };
        let intrinsics = Intrinsics::endoscope(p.width, p.height, p.fps);
        Ok(Self {
            params: p,
            anatomy,
            events,
            intrinsics,
        })
    }

    /// Frames in the clip: `round(seconds · fps)`, at least 1.
    pub fn frames(&self) -> usize {
        ((self.params.seconds * self.params.fps).round() as usize).max(1)
    }

    /// Renders frame `index`.
    pub fn frame(&self, index: usize) -> Frame {
        render(&self.anatomy, &self.events, &self.intrinsics, index)
    }

    /// Labels and visibility of frame `index` (see [`ground_truth`]).
    pub fn ground_truth(&self, index: usize) -> (Vec<u8>, Vec<bool>) {
        ground_truth(&self.anatomy, &self.events, &self.intrinsics, index)
    }

    /// `scene.json`'s content.
    pub fn info(&self) -> SceneInfo {
        SceneInfo {
            seed: self.params.seed,
            frames: self.frames(),
            heart_bpm: self.anatomy.heart_hz * 60.0,
            breathing_per_min: self.anatomy.breath_hz * 60.0,
            artery_px: self.params.artery_px,
            vein_px: self.params.vein_px,
            tool_in_s: self.events.tool_in_s,
            tool_out_s: self.events.tool_out_s,
            smoke_s: self
                .events
                .smoke_s
                .is_finite()
                .then_some(self.events.smoke_s),
            noise_sigma: self.params.noise_sigma,
        }
    }

    /// Seed patches on frame 0, as a surgeon would mark them: up to 3 kidney, 2 tumour and 4
    /// background (2 on other tissue, 2 on fat) patches, wholly inside the visible tissue, spread
    /// apart, out of the tool and (but for a few pixels) the specular highlights.
    pub fn seeds(&self, frame0: &Frame, labels0: &[u8]) -> Vec<SeedPatch> {
        let k = &self.intrinsics;
        let step = SEED_PATCH / 5;
        let mut out = Vec::new();
        // Background is marked on other tissue and on fat alike.
        let kinds = [
            ("kidney", label::KIDNEY, 3),
            ("tumour", label::TUMOUR, 2),
            ("background", label::BACKGROUND, 2),
            ("background", label::FAT, 2),
        ];
        for (name, want, count) in kinds {
            let mut cands = Vec::new();
            for y in (0..k.height.saturating_sub(SEED_PATCH)).step_by(step) {
                for x in (0..k.width.saturating_sub(SEED_PATCH)).step_by(step) {
                    let (mut right, mut glare) = (true, 0);
                    'patch: for yy in y..y + SEED_PATCH {
                        for xx in x..x + SEED_PATCH {
                            let i = yy * k.width + xx;
                            let s = frame0.surface[i];
                            glare += frame0.rgb[i].iter().all(|&v| v >= 235) as usize;
                            right = s == want
                                && match want {
                                    label::FAT => labels0[i] != label::TUMOUR,
                                    _ => labels0[i] == want,
                                };
                            if !right {
                                break 'patch;
                            }
                        }
                    }
                    let ok = right && glare * SEED_MAX_GLARE_DIV <= SEED_PATCH * SEED_PATCH;
                    if ok {
                        cands.push((x, y));
                    }
                }
            }
            // Farthest-point picks from the candidate nearest the centre of the candidates.
            let mut picks: Vec<(usize, usize)> = Vec::new();
            if let Some(first) = cands.get(cands.len() / 2) {
                picks.push(*first);
            }
            while picks.len() < count {
                let far = cands
                    .iter()
                    .map(|&c| {
                        let d = picks
                            .iter()
                            .map(|p| c.0.abs_diff(p.0).pow(2) + c.1.abs_diff(p.1).pow(2))
                            .min()
                            .unwrap_or(0);
                        (d, c)
                    })
                    .max();
                match far {
                    Some((d, c)) if d >= (2 * SEED_PATCH).pow(2) => picks.push(c),
                    _ => break,
                }
            }
            for (x, y) in picks {
                out.push(SeedPatch {
                    label: name.into(),
                    frame: 0,
                    x,
                    y,
                    w: SEED_PATCH,
                    h: SEED_PATCH,
                });
            }
        }
        out
    }

    /// Writes the scene folder (see the module docs); returns `scene.json`'s content.
    pub fn write(&self, dir: &Path) -> Result<SceneInfo, SceneError> {
        let io = |e: &dyn fmt::Display, p: &Path| SceneError::Io(format!("{}: {e}", p.display()));
        let frames_dir = dir.join("frames");
        std::fs::create_dir_all(&frames_dir).map_err(|e| io(&e, &frames_dir))?;
        let k = self.intrinsics;
        let n = self.frames();
        let mut seeds = Vec::new();
        let mut last_surface = Vec::new();
        for i in 0..n {
            let f = self.frame(i);
            if i == 0 {
                let (labels0, _) = self.ground_truth(0);
                seeds = self.seeds(&f, &labels0);
            }
            let path = frames_dir.join(format!("{i:06}.png"));
            let flat: Vec<u8> = f.rgb.iter().flatten().copied().collect();
            image::save_buffer(
                &path,
                &flat,
                k.width as u32,
                k.height as u32,
                image::ColorType::Rgb8,
            )
            .map_err(|e| io(&e, &path))?;
            if i + 1 == n {
                last_surface = f.surface;
            }
        }
        let (labels, visible) = self.ground_truth(n - 1);
        let gray = |name: &str, data: &[u8]| {
            let path = dir.join(name);
            image::save_buffer(
                &path,
                data,
                k.width as u32,
                k.height as u32,
                image::ColorType::L8,
            )
            .map_err(|e| io(&e, &path))
        };
        gray("labels_gt.png", &labels)?;
        let vis: Vec<u8> = visible.iter().map(|&v| if v { 255 } else { 0 }).collect();
        gray("visibility_gt.png", &vis)?;
        gray("surface_gt.png", &last_surface)?;
        let text = |name: &str, s: String| {
            let path = dir.join(name);
            std::fs::write(&path, s).map_err(|e| io(&e, &path))
        };
        text(
            "intrinsics.json",
            format!(
                "{{\"width\": {}, \"height\": {}, \"fps\": {}, \"fx\": {}, \"fy\": {}, \"cx\": {}, \"cy\": {}}}\n",
                k.width, k.height, k.fps, k.fx, k.fy, k.cx, k.cy
            ),
        )?;
        text("seeds.json", json(&seeds))?;
        let info = self.info();
        text("scene.json", json(&info))?;
        let a = &self.anatomy;
        let t_last = (n - 1) as f32 / k.fps;
        text("true_pose.json", pose_json(&a.rot, a.trans_at(t_last)))?;
        let mut rng = Rng::stream(self.params.seed, 0x706f_7365);
        let mut r = |s: f64| rng.range(-s, s) as f32;
        let d = rotation(r(0.06), r(0.06), r(0.08));
        let rough = mat_mul(&d, &a.rot);
        let t0 = a.trans;
        text(
            "init_pose.json",
            pose_json(&rough, [t0[0] + r(4.0), t0[1] + r(4.0), t0[2] + r(6.0)]),
        )?;
        super::models::write_models(a, &dir.join("models"))
            .map_err(|e| SceneError::Io(e.to_string()))?;
        Ok(info)
    }
}

fn mat_mul(a: &[[f32; 3]; 3], b: &[[f32; 3]; 3]) -> [[f32; 3]; 3] {
    let mut m = [[0.0; 3]; 3];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    m
}

fn pose_json(r: &[[f32; 3]; 3], t: V3) -> String {
    #[derive(Serialize)]
    struct Pose {
        #[serde(rename = "R")]
        r: [[f32; 3]; 3],
        t: V3,
    }
    json(&Pose { r: *r, t })
}

/// Pretty JSON of a serialisable value (serde_json cannot fail on these plain types).
fn json<T: Serialize>(v: &T) -> String {
    serde_json::to_string_pretty(v).unwrap_or_default() + "\n"
}

#[cfg(test)]
#[path = "scene_tests.rs"]
mod tests;

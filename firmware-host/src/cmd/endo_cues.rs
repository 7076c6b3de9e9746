//! `vesselnav endo-cues --scene DIR --out DIR`: the endoscopic cues of a scene folder (paper B,
//! part 1). The pulsation cue `P_v` streams every frame through the core (fixed memory, the
//! last 2 s count); the appearance cue trains a random forest on the seed patches (host) and
//! evaluates it in the core on the last frame, giving `P_k` and `P_t`. Writes `p_v.png`,
//! `l_normalised.png`, `p_k.png`, `p_t.png`, `tissue.png` (0 background, 1 kidney, 2 tumour:
//! the most probable class), `overlay.png` and `cues.json`.
//!
//! The overlay is what a surgeon would look at: the last frame, with likely hidden vessels
//! (`P_v > 0.5`) tinted red in proportion to `P_v`, the kidney outlined in green and the tumour
//! outlined and lightly tinted in yellow.

use crate::endo_scene::SceneDir;
use crate::error::{cli_err, CliResult};
use crate::imageio::{write_png_rgb, write_png_u8, write_png_unit_f32};
use std::path::{Path, PathBuf};
use vesselnav_core::config::{APPEARANCE_FEATURES, ENDO_HEIGHT, ENDO_WIDTH};
use vesselnav_core::endo::appearance::{
    features, tissue_probabilities, AppearanceParams, AppearanceWorkspace,
};
use vesselnav_core::endo::pulsation::{
    PulsationParams, PulsationState, PulsationSummary, PulsationWorkspace,
};
use vesselnav_core::endo::Rgb8;
use vesselnav_core::image::{Image, ImageF32};
use vesselnav_drivers::forest_train::{train, Sample, TrainParams};
use vesselnav_drivers::heap::boxed_zeroed;

/// Arguments of `endo-cues`.
#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// Scene folder (frames/, intrinsics.json, seeds.json).
    #[arg(long)]
    pub scene: PathBuf,
    /// Output folder (created if needed).
    #[arg(long)]
    pub out: PathBuf,
    /// Trees of the random forest (paper B: 70).
    #[arg(long, default_value_t = 70)]
    pub trees: usize,
    /// Radius of the appearance features' window, pixels (the window is (2r+1)²; 11, tuned on
    /// simulated scenes, gives steadier histograms than the core's default 7).
    #[arg(long, default_value_t = 11)]
    pub radius: usize,
    /// Seed of the forest's bootstrap and feature draws.
    #[arg(long, default_value_t = 1)]
    pub forest_seed: u64,
    /// Appearance only: no pulsation (a single frame, or a clip shorter than the window).
    #[arg(long)]
    pub no_pulsation: bool,
    /// Accept a scene without tumour seeds (P_t is then 0).
    #[arg(long)]
    pub no_tumour: bool,
    /// Pulsation parameters other than paper B's defaults.
    #[command(flatten)]
    pub pulse: PulseArgs,
}

/// Pulsation parameters that can be changed from the command line (see
/// `vesselnav_core::endo::pulsation::PulsationParams` for each; unset means the default).
#[derive(clap::Args, Debug, Clone, Default)]
pub struct PulseArgs {
    /// Low cut-off of the heart-rate band-pass, Hz (default 0.8).
    #[arg(long)]
    pub low_hz: Option<f32>,
    /// High cut-off, Hz (default 2.0).
    #[arg(long)]
    pub high_hz: Option<f32>,
    /// Pyramid scales combined (default 4).
    #[arg(long)]
    pub levels: Option<usize>,
    /// Finest pyramid level used (default 0).
    #[arg(long)]
    pub first_level: Option<usize>,
    /// Amplitude-weighted denoising, level pixels (default 4.0).
    #[arg(long)]
    pub denoise_sigma: Option<f32>,
    /// Spatial median radius, pixels (default 3).
    #[arg(long)]
    pub median_radius: Option<usize>,
    /// Motion gate, radians per frame (default 1.2).
    #[arg(long)]
    pub gate_rad: Option<f32>,
    /// Frames a gated pixel is held at zero (default 30).
    #[arg(long)]
    pub gate_hold: Option<u16>,
}

impl PulseArgs {
    /// The pulsation parameters at frame rate `fps`.
    pub fn params(&self, fps: f32) -> PulsationParams {
        let d = PulsationParams::paper();
        PulsationParams {
            fps,
            low_hz: self.low_hz.unwrap_or(d.low_hz),
            high_hz: self.high_hz.unwrap_or(d.high_hz),
            levels: self.levels.unwrap_or(d.levels),
            first_level: self.first_level.unwrap_or(d.first_level),
            denoise_sigma: self.denoise_sigma.unwrap_or(d.denoise_sigma),
            median_radius: self.median_radius.unwrap_or(d.median_radius),
            gate_rad: self.gate_rad.unwrap_or(d.gate_rad),
            gate_hold_frames: self.gate_hold.unwrap_or(d.gate_hold_frames),
            ..d
        }
    }
}

/// What the cues found in a scene (frame size `W × H`).
pub struct Cues<const W: usize, const H: usize> {
    /// `P_v` (absent with `--no-pulsation`).
    pub p_v: Option<Box<ImageF32<W, H>>>,
    /// Window-averaged, normalised `L` (absent with `--no-pulsation`).
    pub l_norm: Option<Box<ImageF32<W, H>>>,
    /// What the pulsation query measured.
    pub pulse: Option<PulsationSummary>,
    /// Mean time of one `push_frame`, milliseconds (frame decoding excluded).
    pub pulse_ms: f64,
    /// Time of the appearance cue (features and forest on the last frame), milliseconds.
    pub forest_ms: f64,
    /// `P_k`.
    pub p_k: Box<ImageF32<W, H>>,
    /// `P_t`.
    pub p_t: Box<ImageF32<W, H>>,
    /// The last frame.
    pub last: Box<Image<Rgb8, W, H>>,
    /// Training samples (seed pixels) and forest nodes.
    pub samples: usize,
    /// Nodes in the forest.
    pub nodes: usize,
}

impl<const W: usize, const H: usize> Cues<W, H> {
    /// The most probable tissue of pixel `i`: 0 background, 1 kidney, 2 tumour.
    pub fn tissue(&self, i: usize) -> u8 {
        let k = self.p_k.as_slice()[i];
        let t = self.p_t.as_slice()[i];
        let b = 1.0 - k - t;
        if k >= t && k >= b {
            1
        } else if t >= b {
            2
        } else {
            0
        }
    }
}

/// The pulsation window in frames for a frame rate: `round(2 s · fps)`.
fn window_frames(fps: f32) -> usize {
    (PulsationParams::paper().window_s * fps).round() as usize
}

/// Runs the cues on `scene` at `W × H` with a window of `N` frames.
pub fn compute<const W: usize, const H: usize, const N: usize>(
    scene: &SceneDir,
    args: &Args,
) -> CliResult<Cues<W, H>> {
    let k = scene.intrinsics;
    let seeds = scene.seeds(!args.no_tumour)?;
    let mut frame: Box<Image<Rgb8, W, H>> = boxed_zeroed();
    let (mut p_v, mut l_norm, mut pulse, mut pulse_ms) = (None, None, None, 0.0);
    if !args.no_pulsation {
        let params = args.pulse.params(k.fps);
        if scene.frames.len() < N {
            return Err(cli_err(format!(
                "clip shorter than the pulsation window: {} frames ({:.2} s at {} fps), the {} s \
                 window needs {N} (or use --no-pulsation)",
                scene.frames.len(),
                scene.frames.len() as f32 / k.fps,
                k.fps,
                params.window_s
            )));
        }
        let mut st: Box<PulsationState<W, H, N>> = boxed_zeroed();
        let mut ws: Box<PulsationWorkspace<W, H>> = boxed_zeroed();
        let mut spent = 0.0;
        for i in 0..scene.frames.len() {
            scene.read_frame(i, &mut frame)?;
            let t0 = std::time::Instant::now();
            st.push_frame(&frame, &params, &mut ws)
                .map_err(|e| cli_err(format!("{}: {e}", scene.frames[i].display())))?;
            spent += t0.elapsed().as_secs_f64();
        }
        pulse_ms = 1e3 * spent / scene.frames.len() as f64;
        let mut pv: Box<ImageF32<W, H>> = boxed_zeroed();
        pulse = Some(
            st.probability(&params, &mut ws, &mut pv)
                .map_err(|e| cli_err(e.to_string()))?,
        );
        let mut l: Box<ImageF32<W, H>> = boxed_zeroed();
        l.copy_from(ws.l_normalised());
        p_v = Some(pv);
        l_norm = Some(l);
    }

    // Appearance: features of every seed pixel, on the frame it was marked on.
    let ap = AppearanceParams {
        radius: args.radius,
        ..AppearanceParams::new()
    };
    let (sx, sy) = (W as f32 / k.width as f32, H as f32 / k.height as f32);
    let (mut xs, mut ys): (Vec<Sample>, Vec<u8>) = (Vec::new(), Vec::new());
    let mut marked: Box<Image<Rgb8, W, H>> = boxed_zeroed();
    let mut loaded = usize::MAX;
    for s in &seeds {
        if s.frame != loaded {
            scene.read_frame(s.frame, &mut marked)?;
            loaded = s.frame;
        }
        let (x0, y0) = ((s.x as f32 * sx) as usize, (s.y as f32 * sy) as usize);
        let (x1, y1) = (
            (((s.x + s.w) as f32 * sx) as usize).clamp(x0 + 1, W),
            (((s.y + s.h) as f32 * sy) as usize).clamp(y0 + 1, H),
        );
        for y in y0..y1 {
            for x in x0..x1 {
                let mut f = [0.0; APPEARANCE_FEATURES];
                features(&marked, x, y, ap.radius, &mut f);
                xs.push(f);
                ys.push(s.class().unwrap_or(0));
            }
        }
    }
    let tp = TrainParams {
        trees: args.trees,
        seed: args.forest_seed,
        ..TrainParams::default()
    };
    let flat = train(&xs, &ys, &tp).map_err(|e| cli_err(format!("forest: {e}")))?;
    let forest = flat
        .as_forest()
        .map_err(|e| cli_err(format!("forest: {e}")))?;
    let last_index = scene.frames.len() - 1;
    if args.no_pulsation || scene.frames.is_empty() {
        scene.read_frame(last_index, &mut frame)?;
    }
    let mut aws: Box<AppearanceWorkspace<W, H>> = boxed_zeroed();
    let mut p_k: Box<ImageF32<W, H>> = boxed_zeroed();
    let mut p_t: Box<ImageF32<W, H>> = boxed_zeroed();
    let t0 = std::time::Instant::now();
    tissue_probabilities(&frame, &forest, &ap, &mut aws, &mut p_k, &mut p_t)
        .map_err(|e| cli_err(format!("appearance: {e}")))?;
    let forest_ms = 1e3 * t0.elapsed().as_secs_f64();
    Ok(Cues {
        p_v,
        l_norm,
        pulse,
        pulse_ms,
        forest_ms,
        p_k,
        p_t,
        last: frame,
        samples: xs.len(),
        nodes: flat.feature.len(),
    })
}

/// The overlay (see the module docs), interleaved RGB.
pub fn overlay<const W: usize, const H: usize>(c: &Cues<W, H>) -> Vec<u8> {
    let tissue: Vec<u8> = (0..W * H).map(|i| c.tissue(i)).collect();
    let edge = |i: usize, want: u8| {
        let (x, y) = (i % W, i / W);
        tissue[i] == want
            && [(0i32, 1i32), (1, 0), (0, -1), (-1, 0)]
                .iter()
                .any(|&(dx, dy)| {
                    let (xx, yy) = (x as i32 + dx, y as i32 + dy);
                    xx >= 0
                        && yy >= 0
                        && (xx as usize) < W
                        && (yy as usize) < H
                        && tissue[yy as usize * W + xx as usize] != want
                })
    };
    let mut rgb = Vec::with_capacity(W * H * 3);
    for (i, px) in c.last.as_slice().iter().enumerate() {
        let mut v = px.map(|u| u as f32 * 0.85);
        if tissue[i] == 2 {
            v = [v[0] * 0.8 + 51.0, v[1] * 0.8 + 51.0, v[2] * 0.8];
        }
        if let Some(pv) = &c.p_v {
            let p = pv.as_slice()[i];
            if p > 0.5 {
                let a = 0.9 * (p - 0.5) / 0.5;
                v = [
                    v[0] * (1.0 - a) + 255.0 * a,
                    v[1] * (1.0 - a),
                    v[2] * (1.0 - a) + 40.0 * a,
                ];
            }
        }
        if edge(i, 1) {
            v = [40.0, 255.0, 80.0];
        }
        if edge(i, 2) {
            v = [255.0, 230.0, 0.0];
        }
        rgb.extend(v.map(|f| f.round().clamp(0.0, 255.0) as u8));
    }
    rgb
}

/// Writes the cue images, the overlay and `cues.json` into `out`.
pub fn write<const W: usize, const H: usize>(out: &Path, c: &Cues<W, H>) -> CliResult {
    std::fs::create_dir_all(out)
        .map_err(|e| cli_err(format!("cannot create {}: {e}", out.display())))?;
    let unit = |name: &str, img: &ImageF32<W, H>| {
        write_png_unit_f32(&out.join(name), W, H, img.as_slice()).map_err(cli_err)
    };
    if let (Some(pv), Some(l)) = (&c.p_v, &c.l_norm) {
        unit("p_v.png", pv)?;
        unit("l_normalised.png", l)?;
    }
    unit("p_k.png", &c.p_k)?;
    unit("p_t.png", &c.p_t)?;
    let tissue: Vec<u8> = (0..W * H).map(|i| c.tissue(i)).collect();
    write_png_u8(&out.join("tissue.png"), W, H, &tissue).map_err(cli_err)?;
    write_png_rgb(&out.join("overlay.png"), W, H, &overlay(c)).map_err(cli_err)?;
    let json = serde_json::json!({
        "width": W, "height": H,
        "pulsation_ms_per_frame": c.pulse.map(|_| c.pulse_ms),
        "norm_px": c.pulse.map(|p| p.norm_px),
        "max_l_px": c.pulse.map(|p| p.max_px),
        "frames": c.pulse.map(|p| p.frames),
        "seed_pixels": c.samples,
        "forest_nodes": c.nodes,
    });
    let p = out.join("cues.json");
    std::fs::write(&p, format!("{json:#}\n"))
        .map_err(|e| cli_err(format!("cannot write {}: {e}", p.display())))
}

/// Runs the cues at the pipeline's 480×270 for the scene's frame rate.
pub fn compute_endo(scene: &SceneDir, args: &Args) -> CliResult<Cues<ENDO_WIDTH, ENDO_HEIGHT>> {
    const W: usize = ENDO_WIDTH;
    const H: usize = ENDO_HEIGHT;
    match window_frames(scene.intrinsics.fps) {
        20 => compute::<W, H, 20>(scene, args),
        30 => compute::<W, H, 30>(scene, args),
        50 => compute::<W, H, 50>(scene, args),
        60 => compute::<W, H, 60>(scene, args),
        _ if args.no_pulsation => compute::<W, H, 60>(scene, args),
        _ => Err(cli_err(format!(
            "unsupported frame rate {} (10, 15, 25 or 30 fps)",
            scene.intrinsics.fps
        ))),
    }
}

/// Runs the command.
pub fn run(args: &Args) -> CliResult {
    let scene = SceneDir::open(&args.scene)?;
    let t0 = std::time::Instant::now();
    let c = compute_endo(&scene, args)?;
    write(&args.out, &c)?;
    let share = |f: &dyn Fn(usize) -> bool| {
        100.0 * (0..ENDO_WIDTH * ENDO_HEIGHT).filter(|&i| f(i)).count() as f64
            / (ENDO_WIDTH * ENDO_HEIGHT) as f64
    };
    let pv = c.p_v.as_ref().map(|p| share(&|i| p.as_slice()[i] > 0.5));
    println!(
        "{}: {} frames; pulsation {}; forest {} trees, {} nodes from {} seed pixels; kidney {:.1}%, \
         tumour {:.1}%, P_v > 0.5 on {} of the view ({:.1} s)",
        args.out.display(),
        scene.frames.len(),
        c.pulse.map_or("off".to_string(), |p| format!(
            "{:.1} ms/frame, C = {:.4} px",
            c.pulse_ms, p.norm_px
        )),
        args.trees,
        c.nodes,
        c.samples,
        share(&|i| c.tissue(i) == 1),
        share(&|i| c.tissue(i) == 2),
        pv.map_or("-".to_string(), |v| format!("{v:.1}%")),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

#[cfg(test)]
#[path = "endo_cues_tests.rs"]
mod tests;

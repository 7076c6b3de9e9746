//! `vesselnav endo-label --scene DIR --out DIR`: labels kidney, tumour, artery and vein, visible
//! and occluded, in the last frame of an endoscopic scene (paper B, part 2). The cues of part 1
//! (`P_v`, `P_k`, `P_t`, see `endo-cues`) drive the alignment of the pre-operative models
//! (`models/`, with `modes.json` or modes solved now) from the rough `init_pose.json`, in the core
//! on a half-resolution grid (240×135); the aligned models are then rendered at 480×270.
//!
//! Region terms: the kidney follows `P_k + P_t` (a renal tumour is part of the organ's
//! outline), the tumour `P_t`, artery and vein both `P_v`. With `SCENE/right/` (a second scene
//! folder of the same clip) and `SCENE/stereo.json` (`{"R", "t"}`: left camera → right camera),
//! `--stereo` sums the energy over both views.
//!
//! Writes `labels.png` (0 background, 1 kidney, 2 tumour, 3 artery, 4 vein), `overlay.png`
//! (visible structures filled, occluded ones hatched, each outlined: kidney green, tumour
//! yellow, artery red, vein blue) and `pose.json` (recovered pose, mode weights, convergence).
//! A run that did not converge, or whose kidney ends on pixels that do not look like kidney,
//! still writes its files but says so on stderr and in `pose.json`, and exits non-zero.

use super::endo_cues::{compute_endo, Args as CueArgs, Cues, PulseArgs};
use crate::endo_models::{read_models, Structure};
use crate::endo_modes::{all_modes, read_modes, ModeParams, StructureModes};
use crate::endo_scene::SceneDir;
use crate::error::{cli_err, CliResult};
use crate::imageio::{write_png_rgb, write_png_u8};
use serde::Deserialize;
use std::path::{Path, PathBuf};
use vesselnav_core::config::{
    ALIGN_MAX_LEVELS, ALIGN_MAX_STRUCTURES, ENDO_HEIGHT as H, ENDO_WIDTH as W,
};
use vesselnav_core::endo::alignment::{
    align, AlignParams, AlignReport, AlignState, AlignView, AlignWorkspace, RegionTerm,
};
use vesselnav_core::endo::labels::{render_labels, LabelWorkspace};
use vesselnav_core::endo::models::{AlignModels, Pose};
use vesselnav_core::endo::raster::Camera;
use vesselnav_core::image::{ImageF32, ImageU8};
use vesselnav_drivers::heap::boxed_zeroed;

/// Width of the alignment grid (half the working frame).
pub const GW: usize = W / 2;
/// Height of the alignment grid.
pub const GH: usize = H / 2;
/// Width of the coarse alignment grid (half the alignment grid), where every level but the
/// last runs.
pub const QW: usize = GW / 2;
/// Height of the coarse alignment grid.
pub const QH: usize = GH / 2;

/// The alignment options that `endo-label` and `eval-endo-label` share.
#[derive(clap::Args, Debug, Clone)]
pub struct AlignArgs {
    /// Keep the models rigid (no vibration modes).
    #[arg(long)]
    pub rigid: bool,
    /// Estimate the vessels' modes too (by default arteries and veins keep their
    /// pre-operative shape: the pulsation cue places them but does not outline them well
    /// enough to deform them).
    #[arg(long, conflicts_with = "rigid")]
    pub deform_vessels: bool,
    /// Paper B's region term 2(-ln P) - 1 instead of the log-odds.
    #[arg(long)]
    pub paper_region: bool,
    /// Sum the energy over the left view and SCENE/right/ (with SCENE/stereo.json).
    #[arg(long)]
    pub stereo: bool,
    /// Steps per coarse-to-fine level.
    #[arg(long, default_value_t = 60)]
    pub iterations: usize,
}

/// Arguments of `endo-label`.
#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// Scene folder (frames/, intrinsics.json, seeds.json, models/, init_pose.json).
    #[arg(long)]
    pub scene: PathBuf,
    /// Output folder (created if needed).
    #[arg(long)]
    pub out: PathBuf,
    /// How the models are aligned.
    #[command(flatten)]
    pub align: AlignArgs,
    /// Appearance only (no pulsation cue: vessels are then placed by the other structures).
    #[arg(long)]
    pub no_pulsation: bool,
}

/// `init_pose.json`, `true_pose.json`, `stereo.json`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
pub struct PoseFile {
    /// Rotation, row-major.
    #[serde(rename = "R")]
    pub r: [[f32; 3]; 3],
    /// Translation, mm.
    pub t: [f32; 3],
}

/// Reads a pose file.
pub fn read_pose(path: &Path) -> CliResult<Pose> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| cli_err(format!("cannot read {}: {e}", path.display())))?;
    let p: PoseFile =
        serde_json::from_str(&text).map_err(|e| cli_err(format!("{}: {e}", path.display())))?;
    let pose = Pose { r: p.r, t: p.t };
    if !pose.is_finite() {
        return Err(cli_err(format!("{}: pose not finite", path.display())));
    }
    Ok(pose)
}

/// A scene's models in the core's form, with their modes.
pub struct LoadedModels {
    /// The structures read.
    pub structures: Vec<Structure>,
    /// Their modes.
    pub modes: Vec<StructureModes>,
    /// The core's copy.
    pub models: Box<AlignModels>,
}

/// Reads `dir` (models.json, meshes, modes.json or modes solved now) into the core's form.
pub fn load_models(dir: &Path) -> CliResult<LoadedModels> {
    let structures = read_models(dir)?;
    let modes = match read_modes(dir, &structures)? {
        Some(m) => m,
        None => all_modes(&structures, &ModeParams::default())?,
    };
    let mut models: Box<AlignModels> = boxed_zeroed();
    for (s, m) in structures.iter().zip(&modes) {
        let slot = models.push().map_err(cli_err)?;
        slot.set_mesh(s.label, &s.mesh.vertices, &s.mesh.faces)
            .map_err(|e| cli_err(format!("{}: {e}", s.path.display())))?;
        slot.orientation = s.orientation;
        for (flat, &sigma) in m.modes.iter().zip(&m.sigma_mm) {
            slot.push_mode(flat, sigma)
                .map_err(|e| cli_err(format!("{}: {e}", s.path.display())))?;
        }
    }
    Ok(LoadedModels {
        structures,
        modes,
        models,
    })
}

/// The probability images one view's structures follow, on the alignment grid.
pub struct ViewCues {
    /// Kidney (`P_k + P_t`), tumour (`P_t`), vessels (`P_v`, absent without pulsation).
    pub kidney: Box<ImageF32<GW, GH>>,
    /// Tumour.
    pub tumour: Box<ImageF32<GW, GH>>,
    /// Vessels.
    pub vessels: Option<Box<ImageF32<GW, GH>>>,
    /// The view's camera on the alignment grid.
    pub camera: Camera,
    /// The view's camera at 480×270.
    pub camera_full: Camera,
}

/// The mean of each 2×2 block of `src` (`DW ≤ SW / 2`, `DH ≤ SH / 2`; an odd last row or
/// column is left out), through `f`.
fn half<const SW: usize, const SH: usize, const DW: usize, const DH: usize>(
    src: &ImageF32<SW, SH>,
    f: impl Fn(f32) -> f32,
) -> Box<ImageF32<DW, DH>> {
    let mut out: Box<ImageF32<DW, DH>> = boxed_zeroed();
    for y in 0..DH {
        for x in 0..DW {
            let s = src.row(2 * y)[2 * x]
                + src.row(2 * y)[2 * x + 1]
                + src.row(2 * y + 1)[2 * x]
                + src.row(2 * y + 1)[2 * x + 1];
            out.row_mut(y)[x] = f(0.25 * s);
        }
    }
    out
}

/// The alignment-grid cues of a view from its endoscopic cues.
pub fn view_cues(scene: &SceneDir, c: &Cues<W, H>, extrinsic: Option<Pose>) -> ViewCues {
    let k = scene.intrinsics;
    let (sx, sy) = (W as f32 / k.width as f32, H as f32 / k.height as f32);
    let mut full = Camera::reference(
        k.fx * sx,
        k.fy * sy,
        (k.cx + 0.5) * sx - 0.5,
        (k.cy + 0.5) * sy - 0.5,
    );
    if let Some(e) = extrinsic {
        full.r = e.r;
        full.t = e.t;
    }
    let mut kt: Box<ImageF32<W, H>> = boxed_zeroed();
    for ((d, &a), &b) in kt
        .as_mut_slice()
        .iter_mut()
        .zip(c.p_k.as_slice())
        .zip(c.p_t.as_slice())
    {
        *d = (a + b).min(1.0);
    }
    ViewCues {
        kidney: half(&kt, |v| v),
        tumour: half(&c.p_t, |v| v),
        vessels: c.p_v.as_ref().map(|p| half(p, |v| v)),
        camera: full.scaled(0.5),
        camera_full: full,
    }
}

/// The probability each structure follows in `v`.
fn probabilities<'a>(
    v: &'a ViewCues,
    structures: &[Structure],
) -> [Option<&'a ImageF32<GW, GH>>; 4] {
    let mut p = [None; 4];
    for (i, s) in structures.iter().enumerate().take(4) {
        p[i] = match s.label {
            1 => Some(&*v.kidney),
            2 => Some(&*v.tumour),
            _ => v.vessels.as_deref(),
        };
    }
    p
}

/// Arteries (label 3) and veins (4): the structures that follow the pulsation cue.
fn is_vessel(s: &Structure) -> bool {
    s.label >= 3
}

/// The alignment region of each structure: arteries and veins follow the one pulsation cue, so
/// they are scored as one region, the union of their silhouettes (scored apart, each vessel
/// could move onto the other's pixels and count them twice); kidney and tumour each alone.
fn regions(structures: &[Structure]) -> [u8; ALIGN_MAX_STRUCTURES] {
    let mut out = [0u8; ALIGN_MAX_STRUCTURES];
    for (i, (r, s)) in out.iter_mut().zip(structures).enumerate() {
        *r = if is_vessel(s) {
            ALIGN_MAX_STRUCTURES as u8
        } else {
            i as u8
        };
    }
    out
}

/// Structures kept rigid by default when the models deform: the vessels (see
/// [`AlignArgs::deform_vessels`]).
pub fn rigid_vessels(structures: &[Structure]) -> [bool; ALIGN_MAX_STRUCTURES] {
    let mut out = [false; ALIGN_MAX_STRUCTURES];
    for (r, s) in out.iter_mut().zip(structures) {
        *r = is_vessel(s);
    }
    out
}

/// Alignment parameters from the arguments, for `structures`.
pub fn params(a: &AlignArgs, structures: &[Structure]) -> AlignParams {
    AlignParams {
        deform: !a.rigid,
        rigid_structures: if a.deform_vessels {
            [false; ALIGN_MAX_STRUCTURES]
        } else {
            rigid_vessels(structures)
        },
        region: if a.paper_region {
            RegionTerm::PaperLog
        } else {
            RegionTerm::LogOdds
        },
        max_iterations: a.iterations,
        ..AlignParams::new()
    }
}

/// The alignment's memory on both grids, allocated once.
pub struct AlignWorkspaces {
    /// The alignment grid (the last level).
    pub fine: Box<AlignWorkspace<GW, GH>>,
    /// The coarse grid (the other levels).
    pub coarse: Box<AlignWorkspace<QW, QH>>,
}

impl AlignWorkspaces {
    /// Zeroed on the heap.
    pub fn new() -> Self {
        Self {
            fine: boxed_zeroed(),
            coarse: boxed_zeroed(),
        }
    }
}

impl Default for AlignWorkspaces {
    fn default() -> Self {
        Self::new()
    }
}

/// Aligns `models` to the views from `init`, every level but the last on the coarse grid;
/// returns the state, the last level's report and milliseconds.
pub fn run_alignment(
    models: &LoadedModels,
    views: &[&ViewCues],
    init: &Pose,
    p: &AlignParams,
    ws: &mut AlignWorkspaces,
) -> CliResult<(AlignState, AlignReport, f64)> {
    let av: Vec<AlignView<'_, GW, GH>> = views
        .iter()
        .map(|v| AlignView {
            region: regions(&models.structures),
            ..AlignView::new(v.camera, probabilities(v, &models.structures))
        })
        .collect();
    let t0 = std::time::Instant::now();
    let mut start = AlignState::rigid(*init);
    let mut p = *p;
    let levels = p.levels.clamp(1, ALIGN_MAX_LEVELS);
    let mut coarse_report = None;
    // Coarse to fine in resolution too: every level but the last on a grid of half the size
    // (cues averaged over 2×2, blur radii halved, rounded up), then the last level from there.
    // Measured on the held-out scenes: the same Dice, 1.6-1.8x faster, and the levels converge.
    if levels >= 2 {
        let coarse_p: Vec<[Option<Box<ImageF32<QW, QH>>>; 4]> = views
            .iter()
            .map(|v| probabilities(v, &models.structures).map(|o| o.map(|i| half(i, |q| q))))
            .collect();
        let coarse_views: Vec<AlignView<'_, QW, QH>> = views
            .iter()
            .zip(&coarse_p)
            .map(|(v, pr)| AlignView {
                region: regions(&models.structures),
                ..AlignView::new(v.camera.scaled(0.5), [0, 1, 2, 3].map(|i| pr[i].as_deref()))
            })
            .collect();
        let mut pc = p;
        pc.levels = levels - 1;
        for l in 0..pc.levels {
            pc.blur_px[l] = p.blur_px[l].div_ceil(2);
        }
        let (st, r) = align(&models.models, &coarse_views, &start, &pc, &mut ws.coarse)
            .map_err(|e| cli_err(format!("alignment: {e}")))?;
        start = st;
        coarse_report = Some(r);
        p.blur_px[0] = p.blur_px[levels - 1];
        p.levels = 1;
    }
    let (st, mut rep) = align(&models.models, &av, &start, &p, &mut ws.fine)
        .map_err(|e| cli_err(format!("alignment: {e}")))?;
    if let Some(c) = coarse_report {
        // One report for both grids: the steps of all levels, converged only if every level
        // did, and the initial energy of the starting pose itself on the last level's cost
        // maps (a run of no steps from it).
        rep.iterations += c.iterations;
        rep.evaluations += c.evaluations;
        rep.converged &= c.converged;
        let p0 = AlignParams {
            max_iterations: 0,
            ..p
        };
        rep.initial_energy = match align(
            &models.models,
            &av,
            &AlignState::rigid(*init),
            &p0,
            &mut ws.fine,
        ) {
            Ok((_, r0)) => {
                rep.evaluations += r0.evaluations;
                r0.initial_energy
            }
            Err(_) => f32::NAN,
        };
    }
    Ok((st, rep, 1e3 * t0.elapsed().as_secs_f64()))
}

/// Labels and front structure of the aligned models at 480×270.
pub fn labels_of(
    models: &AlignModels,
    st: &AlignState,
    camera: &Camera,
) -> CliResult<(Box<ImageU8<W, H>>, Box<ImageU8<W, H>>)> {
    let mut lw: Box<LabelWorkspace<W, H>> = boxed_zeroed();
    let mut labels: Box<ImageU8<W, H>> = boxed_zeroed();
    let mut front: Box<ImageU8<W, H>> = boxed_zeroed();
    render_labels(models, st, camera, &mut lw, &mut labels, &mut front)
        .map_err(|e| cli_err(format!("labels: {e}")))?;
    Ok((labels, front))
}

/// Colour of a label in the overlay.
fn colour(l: u8) -> [f32; 3] {
    match l {
        1 => [40.0, 220.0, 80.0],
        2 => [255.0, 225.0, 0.0],
        3 => [240.0, 30.0, 30.0],
        _ => [40.0, 110.0, 255.0],
    }
}

/// The overlay (see the module docs): a structure is drawn as visible where it is the nearest
/// model surface and, for kidney and tumour, where the appearance cue agrees; hatched otherwise.
pub fn overlay(c: &Cues<W, H>, labels: &ImageU8<W, H>, front: &ImageU8<W, H>) -> Vec<u8> {
    let lab = labels.as_slice();
    let mut rgb = Vec::with_capacity(W * H * 3);
    for (i, px) in c.last.as_slice().iter().enumerate() {
        let (x, y) = (i % W, i / W);
        let mut v = px.map(|u| u as f32 * 0.8);
        let l = lab[i];
        if l != 0 {
            let tissue = c.tissue(i);
            // Vessels are drawn hidden: the cue that finds them is the pulsation of the tissue over
            // them.
            let seen = front.as_slice()[i] == l && l <= 2 && tissue == l;
            let edge = [(1i32, 0i32), (-1, 0), (0, 1), (0, -1)]
                .iter()
                .any(|&(dx, dy)| {
                    let (xx, yy) = (x as i32 + dx, y as i32 + dy);
                    xx < 0
                        || yy < 0
                        || xx >= W as i32
                        || yy >= H as i32
                        || lab[yy as usize * W + xx as usize] != l
                });
            let col = colour(l);
            let a = if edge {
                1.0
            } else if seen {
                0.45
            } else if (x + y) % 8 < 3 {
                0.7
            } else {
                0.0
            };
            for k in 0..3 {
                v[k] = v[k] * (1.0 - a) + col[k] * a;
            }
        }
        rgb.extend(v.map(|f| f.round().clamp(0.0, 255.0) as u8));
    }
    rgb
}

/// Cue arguments for the labelling.
pub fn cue_args(scene: &Path, out: &Path, no_pulsation: bool) -> CueArgs {
    CueArgs {
        scene: scene.to_path_buf(),
        out: out.to_path_buf(),
        trees: 70,
        radius: 11,
        forest_seed: 1,
        no_pulsation,
        no_tumour: false,
        pulse: PulseArgs::default(),
    }
}

/// Refuses an initial pose that puts the kidney model behind the camera or outside the frame,
/// before any cue is computed.
pub fn check_in_view(scene: &SceneDir, models: &LoadedModels, init: &Pose) -> CliResult {
    let k = scene.intrinsics;
    let (sx, sy) = (W as f32 / k.width as f32, H as f32 / k.height as f32);
    let cam = Camera::reference(
        k.fx * sx,
        k.fy * sy,
        (k.cx + 0.5) * sx - 0.5,
        (k.cy + 0.5) * sy - 0.5,
    );
    let st = AlignState::rigid(*init);
    let seen = labels_of(&models.models, &st, &cam)
        .map(|(l, _)| l.as_slice().contains(&1))
        .unwrap_or(false);
    if !seen {
        return Err(cli_err(
            "init_pose.json puts the kidney model out of view (or behind the camera): give a \
             rough pose whose projection meets the kidney",
        ));
    }
    Ok(())
}

/// Runs the command.
pub fn run(args: &Args) -> CliResult {
    let t0 = std::time::Instant::now();
    let scene = SceneDir::open(&args.scene)?;
    let models = load_models(&args.scene.join("models"))?;
    let init = read_pose(&args.scene.join("init_pose.json"))?;
    check_in_view(&scene, &models, &init)?;
    let cues = compute_endo(&scene, &cue_args(&args.scene, &args.out, args.no_pulsation))?;
    let left = view_cues(&scene, &cues, None);
    let mut views = vec![&left];
    let right_cues;
    if args.align.stereo {
        let rdir = args.scene.join("right");
        let rscene = SceneDir::open(&rdir)?;
        let ext = read_pose(&args.scene.join("stereo.json"))?;
        let rc = compute_endo(&rscene, &cue_args(&rdir, &args.out, args.no_pulsation))?;
        right_cues = view_cues(&rscene, &rc, Some(ext));
        views.push(&right_cues);
    }
    let p = params(&args.align, &models.structures);
    let mut ws = AlignWorkspaces::new();
    let (st, rep, ms) = run_alignment(&models, &views, &init, &p, &mut ws)?;
    let (labels, front) = labels_of(&models.models, &st, &left.camera_full)?;
    std::fs::create_dir_all(&args.out)
        .map_err(|e| cli_err(format!("cannot create {}: {e}", args.out.display())))?;
    write_png_u8(&args.out.join("labels.png"), W, H, labels.as_slice()).map_err(cli_err)?;
    write_png_rgb(
        &args.out.join("overlay.png"),
        W,
        H,
        &overlay(&cues, &labels, &front),
    )
    .map_err(cli_err)?;
    let fit = rep.kidney_mean_cost < 0.0;
    let weights: Vec<Vec<f32>> = models
        .modes
        .iter()
        .enumerate()
        .map(|(s, m)| st.weights[s][..m.modes.len()].to_vec())
        .collect();
    let json = serde_json::json!({
        "R": st.pose.r, "t": st.pose.t, "mode_weights": weights,
        "converged": rep.converged, "kidney_fits": fit,
        "energy": rep.energy, "initial_energy": rep.initial_energy,
        "iterations": rep.iterations, "evaluations": rep.evaluations,
        "alignment_ms": ms, "pulsation_ms_per_frame": cues.pulse.map(|_| cues.pulse_ms),
        "views": views.len(),
    });
    let pp = args.out.join("pose.json");
    std::fs::write(&pp, format!("{json:#}\n"))
        .map_err(|e| cli_err(format!("cannot write {}: {e}", pp.display())))?;
    println!(
        "{}: {} frames, {} view(s); alignment {:.1} ms, {} steps, energy {:.0} -> {:.0}, {}; \
         total {:.2} s",
        args.out.display(),
        scene.frames.len(),
        views.len(),
        ms,
        rep.iterations,
        rep.initial_energy,
        rep.energy,
        if rep.converged {
            "converged"
        } else {
            "NOT converged"
        },
        t0.elapsed().as_secs_f64()
    );
    if !rep.converged || !fit {
        return Err(cli_err(format!(
            "alignment {}: labels written to {} may be wrong",
            if rep.converged {
                "ended with the kidney on pixels that do not look like kidney"
            } else {
                "did not converge within the iteration cap"
            },
            args.out.display()
        )));
    }
    Ok(())
}

#[cfg(test)]
#[path = "endo_label_tests.rs"]
mod tests;

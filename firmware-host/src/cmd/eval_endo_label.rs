//! `vesselnav eval-endo-label SCENES_DIR`: `endo-label` on every simulated scene folder under
//! `SCENES_DIR` (those with `labels_gt.png` and `true_pose.json`), against exact truth. For each
//! scene the cues are computed once, then the models are aligned from the scene's rough
//! `init_pose.json` and from `--starts` poses drawn off the true pose by exactly `--offset-deg`
//! (about a random axis through the kidney's centre) and `--offset-mm` (in a random direction).
//! Per start it reports the Dice of kidney, tumour, artery, vein and of the vessels together
//! (artery ∪ vein) against `labels_gt.png`, the rotation and translation error of the recovered
//! pose, whether the optimiser converged, and the alignment's milliseconds (one thread).
//! A start "reaches" the truth when its rotation error is under `--reach-deg` and its
//! translation error under `--reach-mm`.

use super::endo_label::{
    cue_args, labels_of, load_models, params, read_pose, run_alignment, view_cues, AlignArgs,
    AlignWorkspaces,
};
use crate::endo_scene::SceneDir;
use crate::error::{cli_err, CliResult};
use std::path::PathBuf;
use vesselnav_core::endo::models::{mat_mul, mat_vec, rotation_angle_between, rotation_exp, Pose};
use vesselnav_hal_sim::phantom::rng::Rng;

/// Arguments of `eval-endo-label`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Folder of scene folders (as `simulate-endo` writes them).
    pub scenes: PathBuf,
    /// Perturbed starts per scene (besides init_pose.json).
    #[arg(long, default_value_t = 3)]
    pub starts: usize,
    /// Rotation of the perturbed starts off the true pose, degrees.
    #[arg(long, default_value_t = 15.0)]
    pub offset_deg: f32,
    /// Translation of the perturbed starts off the true pose, mm.
    #[arg(long, default_value_t = 15.0)]
    pub offset_mm: f32,
    /// Seed of the perturbations.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// A start reaches the truth within this rotation error, degrees.
    #[arg(long, default_value_t = 5.0)]
    pub reach_deg: f32,
    /// ... and this translation error, mm.
    #[arg(long, default_value_t = 5.0)]
    pub reach_mm: f32,
    /// How the models are aligned (as in `endo-label`).
    #[command(flatten)]
    pub align: AlignArgs,
}

/// Dice of `want` labels between two label images.
fn dice(a: &[u8], b: &[u8], want: &[u8]) -> Option<f64> {
    let (mut both, mut na, mut nb) = (0usize, 0usize, 0usize);
    for (&x, &y) in a.iter().zip(b) {
        let (ia, ib) = (want.contains(&x), want.contains(&y));
        both += (ia && ib) as usize;
        na += ia as usize;
        nb += ib as usize;
    }
    (na + nb > 0).then(|| 2.0 * both as f64 / (na + nb) as f64)
}

/// A pose `deg` degrees and `mm` millimetres off `p`, in random directions; the rotation is
/// about the point `centre` (camera frame).
fn perturb(p: &Pose, centre: [f32; 3], deg: f32, mm: f32, rng: &mut Rng) -> Pose {
    let mut unit = || loop {
        let v = [
            rng.range(-1.0, 1.0) as f32,
            rng.range(-1.0, 1.0) as f32,
            rng.range(-1.0, 1.0) as f32,
        ];
        let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        if n > 0.1 && n <= 1.0 {
            return [v[0] / n, v[1] / n, v[2] / n];
        }
    };
    let axis = unit();
    let dir = unit();
    let a = deg.to_radians();
    let rot = rotation_exp([axis[0] * a, axis[1] * a, axis[2] * a]);
    let rel = mat_vec(
        &rot,
        [p.t[0] - centre[0], p.t[1] - centre[1], p.t[2] - centre[2]],
    );
    Pose {
        r: mat_mul(&rot, &p.r),
        t: [
            rel[0] + centre[0] + mm * dir[0],
            rel[1] + centre[1] + mm * dir[1],
            rel[2] + centre[2] + mm * dir[2],
        ],
    }
}

/// Runs the command.
pub fn run(args: &Args) -> CliResult {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(&args.scenes)
        .map_err(|e| cli_err(format!("cannot read {}: {e}", args.scenes.display())))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("labels_gt.png").exists() && p.join("true_pose.json").exists())
        .collect();
    dirs.sort();
    if dirs.is_empty() {
        return Err(cli_err(format!(
            "no simulated scenes (with labels_gt.png and true_pose.json) in {}",
            args.scenes.display()
        )));
    }
    let mut ws = AlignWorkspaces::new();
    let mut rng = Rng::stream(args.seed, 0x6576_616c);
    println!(
        "scene,start,kidney,tumour,artery,vein,vessels,rot_err_deg,trans_err_mm,converged,align_ms,\
         pulsation_ms_per_frame,total_s"
    );
    let mut rows: Vec<[f64; 9]> = Vec::new();
    for dir in &dirs {
        let t0 = std::time::Instant::now();
        let scene = SceneDir::open(dir)?;
        let models = load_models(&dir.join("models"))?;
        let p = params(&args.align, &models.structures);
        let truth = read_pose(&dir.join("true_pose.json"))?;
        let init = read_pose(&dir.join("init_pose.json"))?;
        let cues = super::endo_cues::compute_endo(&scene, &cue_args(dir, dir, false))?;
        let view = view_cues(&scene, &cues, None);
        let right = if args.align.stereo {
            let rdir = dir.join("right");
            let rscene = SceneDir::open(&rdir)?;
            let ext = read_pose(&dir.join("stereo.json"))?;
            let rc = super::endo_cues::compute_endo(&rscene, &cue_args(&rdir, &rdir, false))?;
            Some(view_cues(&rscene, &rc, Some(ext)))
        } else {
            None
        };
        let mut views = vec![&view];
        views.extend(right.as_ref());
        let gt = image::open(dir.join("labels_gt.png"))
            .map_err(|e| cli_err(format!("{}: {e}", dir.display())))?
            .to_luma8();
        let centre = truth.apply(models.models.structures[0].centroid());
        let mut starts = vec![("init".to_string(), init)];
        for k in 0..args.starts {
            starts.push((
                format!("off{k}"),
                perturb(&truth, centre, args.offset_deg, args.offset_mm, &mut rng),
            ));
        }
        let cue_s = t0.elapsed().as_secs_f64();
        for (name, start) in &starts {
            let t1 = std::time::Instant::now();
            let r = run_alignment(&models, &views, start, &p, &mut ws);
            let (st, rep, ms) = match r {
                Ok(v) => v,
                Err(e) => {
                    println!("{},{name},error: {e}", dir.display());
                    continue;
                }
            };
            let (labels, _) = labels_of(&models.models, &st, &view.camera_full)?;
            let l = labels.as_slice();
            let g = gt.as_raw();
            if g.len() != l.len() {
                return Err(cli_err(format!(
                    "{}: labels_gt.png is not 480x270",
                    dir.display()
                )));
            }
            let d = |w: &[u8]| dice(l, g, w).unwrap_or(f64::NAN);
            let rot_err = rotation_angle_between(&st.pose.r, &truth.r).to_degrees() as f64;
            let te = (0..3)
                .map(|i| (st.pose.t[i] - truth.t[i]).powi(2))
                .sum::<f32>()
                .sqrt() as f64;
            let row = [
                d(&[1]),
                d(&[2]),
                d(&[3]),
                d(&[4]),
                d(&[3, 4]),
                rot_err,
                te,
                rep.converged as u8 as f64,
                ms,
            ];
            println!(
                "{},{name},{:.3},{:.3},{:.3},{:.3},{:.3},{:.2},{:.2},{},{:.1},{:.2},{:.2}",
                dir.file_name().unwrap_or_default().to_string_lossy(),
                row[0],
                row[1],
                row[2],
                row[3],
                row[4],
                rot_err,
                te,
                rep.converged,
                ms,
                cues.pulse_ms,
                cue_s + t1.elapsed().as_secs_f64()
            );
            rows.push(row);
        }
    }
    let n = rows.len().max(1) as f64;
    let mean = |i: usize| {
        let v: Vec<f64> = rows
            .iter()
            .map(|r| r[i])
            .filter(|x| x.is_finite())
            .collect();
        v.iter().sum::<f64>() / v.len().max(1) as f64
    };
    let reached = rows
        .iter()
        .filter(|r| r[5] < args.reach_deg as f64 && r[6] < args.reach_mm as f64)
        .count();
    println!(
        "mean over {} runs: Dice kidney {:.3}, tumour {:.3}, artery {:.3}, vein {:.3}, vessels \
         {:.3}; rotation error {:.2} deg, translation error {:.2} mm; converged {:.0}%, reached \
         the truth (< {} deg, < {} mm) {}/{}; alignment {:.1} ms",
        rows.len(),
        mean(0),
        mean(1),
        mean(2),
        mean(3),
        mean(4),
        mean(5),
        mean(6),
        100.0 * mean(7),
        args.reach_deg,
        args.reach_mm,
        reached,
        n as usize,
        mean(8)
    );
    Ok(())
}

//! `vesselnav eval-endo SCENES_DIR`: the endoscopic cues on every simulated scene folder under
//! `SCENES_DIR` (those with `labels_gt.png`), against their ground truth:
//!
//! - **AUC of `P_v`** for the hidden vessels: pixels labelled artery or vein (3, 4) in
//!   `labels_gt.png` against every other pixel, the Mann–Whitney statistic with ties counted
//!   half;
//! - **forest pixel accuracy** for kidney, tumour and background: the most probable tissue
//!   against the visible surface of `surface_gt.png` (kidney 1, tumour 2, anything else
//!   background), over every pixel but the tool's; and the recall of each class;
//! - the mean time of one pulsation `push_frame` (frame decoding excluded) and the time of the
//!   appearance cue on one frame.

use super::endo_cues::{compute_endo, Args as CueArgs, Cues};
use crate::endo_scene::SceneDir;
use crate::error::{cli_err, CliResult};
use std::path::{Path, PathBuf};
use vesselnav_core::config::{ENDO_HEIGHT as H, ENDO_WIDTH as W};

/// Arguments of `eval-endo`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Folder of scene folders (as `simulate-endo` writes them).
    pub scenes: PathBuf,
    /// Trees of the random forest.
    #[arg(long, default_value_t = 70)]
    pub trees: usize,
    /// Radius of the appearance features' window, pixels (the window is (2r+1)²; 11, tuned on
    /// simulated scenes, gives steadier histograms than the core's default 7).
    #[arg(long, default_value_t = 11)]
    pub radius: usize,
    /// Pulsation parameters other than the defaults.
    #[command(flatten)]
    pub pulse: super::endo_cues::PulseArgs,
    /// Also write each scene's cue images under this folder (one subfolder per scene).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Figures of one scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneScore {
    /// AUC of `P_v` for the vessels.
    pub auc: f64,
    /// Pixel accuracy of the tissue classes.
    pub accuracy: f64,
    /// Recall of background, kidney, tumour.
    pub recall: [f64; 3],
    /// Pulsation, ms per frame.
    pub pulse_ms: f64,
    /// Appearance cue, ms per frame.
    pub forest_ms: f64,
}

/// Mann–Whitney AUC of `score` for `positive` (ties half); `None` without both classes.
pub fn auc(score: &[f32], positive: &[bool]) -> Option<f64> {
    let mut idx: Vec<usize> = (0..score.len()).collect();
    idx.sort_by(|&a, &b| score[a].total_cmp(&score[b]));
    let (mut rank_sum, mut npos) = (0.0f64, 0usize);
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && score[idx[j + 1]] == score[idx[i]] {
            j += 1;
        }
        let mid = 0.5 * (i + j) as f64 + 1.0;
        for &k in &idx[i..=j] {
            if positive[k] {
                rank_sum += mid;
                npos += 1;
            }
        }
        i = j + 1;
    }
    let nneg = score.len() - npos;
    if npos == 0 || nneg == 0 {
        return None;
    }
    let n = npos as f64;
    Some((rank_sum - n * (n + 1.0) / 2.0) / (n * nneg as f64))
}

fn read_gray(path: &Path) -> CliResult<Vec<u8>> {
    let img = image::open(path)
        .map_err(|e| cli_err(format!("cannot read {}: {e}", path.display())))?
        .to_luma8();
    if img.width() as usize != W || img.height() as usize != H {
        return Err(cli_err(format!(
            "{}: {}x{}, the evaluation needs {W}x{H} scenes",
            path.display(),
            img.width(),
            img.height()
        )));
    }
    Ok(img.into_raw())
}

/// Scores the cues of one scene against its ground truth.
pub fn score(dir: &Path, c: &Cues<W, H>) -> CliResult<SceneScore> {
    let labels = read_gray(&dir.join("labels_gt.png"))?;
    let surface = read_gray(&dir.join("surface_gt.png"))?;
    let pv = c
        .p_v
        .as_ref()
        .ok_or_else(|| cli_err("no pulsation cue to score"))?;
    let vessel: Vec<bool> = labels.iter().map(|&l| l == 3 || l == 4).collect();
    let auc = auc(pv.as_slice(), &vessel).ok_or_else(|| {
        cli_err(format!(
            "{}: no vessel pixel in labels_gt.png",
            dir.display()
        ))
    })?;
    let (mut right, mut total) = (0usize, 0usize);
    let mut per = [[0usize; 2]; 3];
    for (i, &s) in surface.iter().enumerate() {
        if s == 6 {
            continue;
        }
        let truth = if s == 1 || s == 2 { s } else { 0 } as usize;
        let ok = c.tissue(i) as usize == truth;
        right += ok as usize;
        total += 1;
        per[truth][0] += ok as usize;
        per[truth][1] += 1;
    }
    Ok(SceneScore {
        auc,
        accuracy: right as f64 / total.max(1) as f64,
        recall: per.map(|[r, n]| r as f64 / n.max(1) as f64),
        pulse_ms: c.pulse_ms,
        forest_ms: c.forest_ms,
    })
}

/// Runs the command.
pub fn run(args: &Args) -> CliResult {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(&args.scenes)
        .map_err(|e| cli_err(format!("cannot read {}: {e}", args.scenes.display())))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("labels_gt.png").exists())
        .collect();
    dirs.sort();
    if dirs.is_empty() {
        return Err(cli_err(format!(
            "no simulated scene (a folder with labels_gt.png) in {}",
            args.scenes.display()
        )));
    }
    println!(
        "scene                 AUC(P_v)  accuracy  recall bg/kidney/tumour  ms/frame pulsation  forest"
    );
    let mut all = Vec::new();
    for d in &dirs {
        let scene = SceneDir::open(d)?;
        let name = d
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
        let ca = CueArgs {
            scene: d.clone(),
            out: args
                .out
                .as_ref()
                .map_or_else(PathBuf::new, |o| o.join(&name)),
            trees: args.trees,
            forest_seed: 1,
            radius: args.radius,
            no_pulsation: false,
            no_tumour: false,
            pulse: args.pulse.clone(),
        };
        let c = compute_endo(&scene, &ca)?;
        if args.out.is_some() {
            super::endo_cues::write(&ca.out, &c)?;
        }
        let s = score(d, &c)?;
        println!(
            "{name:20}  {:8.3}  {:8.3}  {:.3} / {:.3} / {:.3}      {:6.1}  {:6.1}",
            s.auc, s.accuracy, s.recall[0], s.recall[1], s.recall[2], s.pulse_ms, s.forest_ms
        );
        all.push(s);
    }
    let n = all.len() as f64;
    let mean = |f: &dyn Fn(&SceneScore) -> f64| all.iter().map(f).sum::<f64>() / n;
    let min = |f: &dyn Fn(&SceneScore) -> f64| all.iter().map(f).fold(f64::INFINITY, f64::min);
    println!(
        "mean of {} scenes:    {:8.3}  {:8.3}  {:.3} / {:.3} / {:.3}      {:6.1}  {:6.1}",
        all.len(),
        mean(&|s| s.auc),
        mean(&|s| s.accuracy),
        mean(&|s| s.recall[0]),
        mean(&|s| s.recall[1]),
        mean(&|s| s.recall[2]),
        mean(&|s| s.pulse_ms),
        mean(&|s| s.forest_ms)
    );
    println!(
        "worst:                {:8.3}  {:8.3}",
        min(&|s| s.auc),
        min(&|s| s.accuracy)
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::auc;

    #[test]
    fn auc_of_perfect_reversed_and_tied_scores() {
        let pos = [false, false, true, true];
        assert_eq!(auc(&[0.1, 0.2, 0.8, 0.9], &pos), Some(1.0));
        assert_eq!(auc(&[0.9, 0.8, 0.2, 0.1], &pos), Some(0.0));
        assert_eq!(auc(&[0.5; 4], &pos), Some(0.5));
        assert_eq!(auc(&[0.1, 0.6, 0.5, 0.9], &pos), Some(0.75));
        assert_eq!(auc(&[0.1, 0.2], &[false, false]), None);
    }
}

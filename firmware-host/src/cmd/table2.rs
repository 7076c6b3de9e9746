//! `vesselnav table2 --models DIR [--cases DIR] [--real DIR]`: paper A's Table 2 on our data.
//! ACC, F1 (Dice), JS (Jaccard), AUC and network time per view for U-Net, MultiResUNet and the
//! lightweight MultiResUNet, each trained with and without de-haze
//! (`DIR/{unet,multiresunet,lightweight}_{dehaze,plain}.onnx`, from tools/train/train_all.sh,
//! and the bundled model trained longer, `DIR/lightweight.onnx`),
//! and the model-free vesselness segmenter for reference; on held-out simulator views and on the
//! real validation angiograms (31-40 of the 40; 1-30 are the networks' training split).
//!
//! Figures are means over views; ACC, F1 and JS of the thresholded mask, AUC of the vessel
//! probability (vesselness: of its normalised response), all at the input size and, for real
//! angiograms, inside the circular field of view. Time is the network's inference alone
//! (quantisation, ONNX Runtime on one thread, sigmoid), wall clock per 256×256 view.

use super::eval_seg::{masks_at_view_size, Confusion};
use super::segment::Chain2d;
use crate::error::{cli_err, CliResult};
use crate::imageio::{read_mask, resample, GrayImage};
use std::path::{Path, PathBuf};
use vesselnav_core::config::{PIPELINE_HEIGHT as PH, PIPELINE_WIDTH as PW};
use vesselnav_drivers::net_segment::NetParams;
use vesselnav_hal_sim::phantom::case::{generate, CaseParams};
use vesselnav_hal_sim::phantom::tree::Kind;

/// Held-out simulator seeds (training uses 1000 and up, see tools/train/make_dataset.sh).
pub const HELDOUT_SEEDS: std::ops::Range<u64> = 5000..5020;
/// The real angiograms of the validation split.
pub const REAL_VALIDATION: std::ops::RangeInclusive<u32> = 31..=40;
/// De-haze off: `omega` this small leaves the enhanced view the inverted equalised view.
pub const NO_DEHAZE_OMEGA: f32 = 1e-6;

/// Arguments of `table2`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Folder of the trained models (`{unet,multiresunet,lightweight}_{dehaze,plain}.onnx`;
    /// missing ones are left out).
    #[arg(long)]
    pub models: PathBuf,
    /// Held-out simulated case folders (default: generated now, seeds 5000-5019 of each kind,
    /// into a temporary folder).
    #[arg(long)]
    pub cases: Option<PathBuf>,
    /// Folder of the real angiograms `N.png`, `N_gt.png` (validation split 31-40).
    #[arg(long)]
    pub real: Option<PathBuf>,
    /// Also write the table as Markdown to this file.
    #[arg(long)]
    pub markdown: Option<PathBuf>,
    /// Views per set at most (0: all), for a quick look.
    #[arg(long, default_value_t = 0)]
    pub limit: usize,
}

/// One evaluated view: its confusion counts and the AUC of its scores.
struct ViewResult {
    c: Confusion,
    auc: f64,
}

/// Area under the ROC curve of `scores` against `truth` over the `valid` pixels (Mann-Whitney,
/// ties counted one half). 1 when one class is absent.
pub fn auc(scores: &[f32], truth: &[bool], valid: Option<&[bool]>) -> f64 {
    let mut v: Vec<(f32, bool)> = scores
        .iter()
        .zip(truth)
        .enumerate()
        .filter(|(i, _)| valid.is_none_or(|m| m[*i]))
        .map(|(_, (&s, &t))| (if s.is_finite() { s } else { 0.0 }, t))
        .collect();
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    let pos = v.iter().filter(|p| p.1).count() as f64;
    let neg = v.len() as f64 - pos;
    if pos == 0.0 || neg == 0.0 {
        return 1.0;
    }
    // Sum of the positives' ranks (1-based, ties at their mean rank).
    let mut rank_sum = 0.0;
    let mut i = 0;
    while i < v.len() {
        let mut j = i;
        while j < v.len() && v[j].0 == v[i].0 {
            j += 1;
        }
        let mean_rank = (i + 1 + j) as f64 / 2.0;
        rank_sum += mean_rank * v[i..j].iter().filter(|p| p.1).count() as f64;
        i = j;
    }
    (rank_sum - pos * (pos + 1.0) / 2.0) / (pos * neg)
}

/// One view through `chain`: confusion and AUC at the input size, inside the field of view when
/// `use_fov`; the network's time is added to `net_us`.
fn evaluate(
    chain: &mut Chain2d,
    view: &GrayImage,
    truth: &[bool],
    use_fov: bool,
    net_us: &mut u128,
) -> CliResult<ViewResult> {
    chain.run(view)?;
    if let Some(net) = &chain.net {
        *net_us += net.last_inference.as_micros();
    }
    let (w, h) = (view.width, view.height);
    let (result, valid) = masks_at_view_size(chain, view, use_fov);
    let scores = match &chain.net {
        Some(net) => net.probability.as_slice().to_vec(),
        None => chain.vesselness_response().as_slice().to_vec(),
    };
    let scores = resample(&scores, PW, PH, w, h);
    Ok(ViewResult {
        c: Confusion::count(&result, truth, valid.as_deref()),
        auc: auc(&scores, truth, valid.as_deref()),
    })
}

/// A labelled set of views: (view, truth mask, use the field of view).
type ViewSet = Vec<(GrayImage, Vec<bool>, bool)>;

fn read_pair(view: &Path, mask: &Path) -> CliResult<(GrayImage, Vec<bool>)> {
    let v = GrayImage::read(view)?;
    let (mw, mh, m) = read_mask(mask)?;
    if (mw, mh) != (v.width, v.height) {
        return Err(cli_err(format!("{}: mask size differs", mask.display())));
    }
    Ok((v, m))
}

fn heldout_set(cases: Option<&Path>, limit: usize) -> CliResult<ViewSet> {
    let dir = match cases {
        Some(d) => d.to_path_buf(),
        None => {
            let d = std::env::temp_dir().join("vesselnav-table2-heldout");
            for kind in [Kind::Phantom, Kind::Coronary, Kind::Thin] {
                for seed in HELDOUT_SEEDS {
                    let c = d.join(format!("{kind:?}-{seed}").to_lowercase());
                    if !c.join("mask_b.png").exists() {
                        generate(&CaseParams::new(kind, seed, PW))
                            .map_err(|e| cli_err(format!("simulate: {e}")))?
                            .write(&c)
                            .map_err(|e| cli_err(format!("simulate: {e}")))?;
                    }
                }
            }
            d
        }
    };
    let mut cases: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map_err(|e| cli_err(format!("cannot read {}: {e}", dir.display())))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("case.json").exists())
        .collect();
    cases.sort();
    let mut set = ViewSet::new();
    for c in cases {
        for v in ["a", "b"] {
            let (view, mask) = (
                c.join(format!("view_{v}.png")),
                c.join(format!("mask_{v}.png")),
            );
            if view.exists() && mask.exists() {
                let (img, m) = read_pair(&view, &mask)?;
                set.push((img, m, false));
            }
        }
    }
    if limit > 0 {
        set.truncate(limit);
    }
    Ok(set)
}

fn real_set(dir: &Path, limit: usize) -> CliResult<ViewSet> {
    let mut set = ViewSet::new();
    for n in REAL_VALIDATION {
        let (view, mask) = (
            dir.join(format!("{n}.png")),
            dir.join(format!("{n}_gt.png")),
        );
        if view.exists() && mask.exists() {
            let (img, m) = read_pair(&view, &mask)?;
            set.push((img, m, true));
        }
    }
    if set.is_empty() {
        return Err(cli_err(format!(
            "{}: no validation angiograms 31-40",
            dir.display()
        )));
    }
    if limit > 0 {
        set.truncate(limit);
    }
    Ok(set)
}

/// Means of one model on one set.
#[derive(Debug, Clone, Copy, Default)]
pub struct Row {
    /// Views.
    pub n: usize,
    /// Mean accuracy.
    pub acc: f64,
    /// Mean F1 (Dice).
    pub f1: f64,
    /// Mean Jaccard.
    pub js: f64,
    /// Mean AUC.
    pub auc: f64,
    /// Network milliseconds per view (`None`: no network).
    pub ms: Option<f64>,
}

fn run_set(chain: &mut Chain2d, set: &ViewSet) -> CliResult<Row> {
    let mut r = Row::default();
    let mut us = 0u128;
    for (view, truth, fov) in set {
        let v = evaluate(chain, view, truth, *fov, &mut us)?;
        r.n += 1;
        r.acc += v.c.accuracy();
        r.f1 += v.c.dice();
        r.js += v.c.jaccard();
        r.auc += v.auc;
    }
    if r.n > 0 {
        let n = r.n as f64;
        (r.acc, r.f1, r.js, r.auc) = (r.acc / n, r.f1 / n, r.js / n, r.auc / n);
        r.ms = chain.net.is_some().then(|| us as f64 / 1000.0 / n);
    }
    Ok(r)
}

/// The models of the table, in order: (name, file stem, de-haze). The first six have equal
/// short budgets per architecture; `lightweight.onnx` is the bundled model (longer training).
pub const MODELS: [(&str, &str, bool); 7] = [
    ("U-Net", "unet_plain", false),
    ("U-Net", "unet_dehaze", true),
    ("MultiResUNet", "multiresunet_plain", false),
    ("MultiResUNet", "multiresunet_dehaze", true),
    ("lightweight", "lightweight_plain", false),
    ("lightweight", "lightweight_dehaze", true),
    ("lightweight (bundled model)", "lightweight", true),
];

fn fmt_row(model: &str, dehaze: bool, sets: &[(&str, Row)]) -> String {
    let mut s = format!("| {model} | {} |", if dehaze { "yes" } else { "no" });
    for (_, r) in sets {
        s += &format!(" {:.4} | {:.4} | {:.4} | {:.4} |", r.acc, r.f1, r.js, r.auc);
    }
    let ms = sets.iter().find_map(|(_, r)| r.ms);
    s += &match ms {
        Some(ms) => format!(" {ms:.1} |"),
        None => " – |".to_owned(),
    };
    s
}

/// Runs `table2`.
pub fn run(args: &Args) -> CliResult {
    let mut sets: Vec<(&str, ViewSet)> = vec![(
        "held-out simulator",
        heldout_set(args.cases.as_deref(), args.limit)?,
    )];
    if let Some(dir) = &args.real {
        sets.push(("real validation", real_set(dir, args.limit)?));
    }
    let mut lines = Vec::new();
    let mut head = "| model | de-haze |".to_owned();
    let mut rule = "|---|---|".to_owned();
    for (name, set) in &sets {
        head += &format!(" {name} ACC | F1 | JS | AUC |");
        rule += "---|---|---|---|";
        eprintln!("{name}: {} views", set.len());
    }
    lines.push(head + " ms/view |");
    lines.push(rule + "---|");
    let mut rows: Vec<(String, bool, Vec<Row>)> = Vec::new();
    for (model, stem, dehaze) in MODELS {
        let path = args.models.join(format!("{stem}.onnx"));
        if !path.exists() {
            eprintln!("{}: absent, left out", path.display());
            continue;
        }
        let mut chain = Chain2d::with_net(Some(&path), NetParams::new())?;
        if !dehaze {
            chain.enhance.omega = NO_DEHAZE_OMEGA;
        }
        let r: Vec<Row> = sets
            .iter()
            .map(|(_, s)| run_set(&mut chain, s))
            .collect::<CliResult<_>>()?;
        rows.push((model.to_owned(), dehaze, r));
    }
    for dehaze in [false, true] {
        let mut chain = Chain2d::new();
        if !dehaze {
            chain.enhance.omega = NO_DEHAZE_OMEGA;
        }
        let r: Vec<Row> = sets
            .iter()
            .map(|(_, s)| run_set(&mut chain, s))
            .collect::<CliResult<_>>()?;
        rows.push(("vesselness (no network)".to_owned(), dehaze, r));
    }
    for (model, dehaze, r) in &rows {
        let named: Vec<(&str, Row)> = sets
            .iter()
            .map(|(n, _)| *n)
            .zip(r.iter().copied())
            .collect();
        lines.push(fmt_row(model, *dehaze, &named));
    }
    let text = lines.join("\n") + "\n";
    print!("{text}");
    if let Some(p) = &args.markdown {
        std::fs::write(p, &text)
            .map_err(|e| cli_err(format!("cannot write {}: {e}", p.display())))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auc_of_separated_mixed_and_tied_scores() {
        let t = [false, false, true, true];
        assert_eq!(auc(&[0.1, 0.2, 0.8, 0.9], &t, None), 1.0);
        assert_eq!(auc(&[0.9, 0.8, 0.2, 0.1], &t, None), 0.0);
        assert_eq!(auc(&[0.5; 4], &t, None), 0.5);
        // One positive below one negative: 3 of 4 pairs ordered.
        assert_eq!(auc(&[0.1, 0.6, 0.5, 0.9], &t, None), 0.75);
        // The invalid pixel (the misordered negative) is left out.
        let valid = [true, false, true, true];
        assert_eq!(auc(&[0.1, 0.6, 0.5, 0.9], &t, Some(&valid)), 1.0);
        assert_eq!(auc(&[0.3, 0.4], &[true, true], None), 1.0);
    }
}

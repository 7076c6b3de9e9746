//! `vesselnav eval-seg [--real DIR] [--cases DIR]`: Dice, accuracy and Jaccard of the vesselness
//! segmentation against real hand-drawn masks (inside the circular field of view) and against
//! simulated cases' exact masks, per kind.

use super::segment::Chain2d;
use crate::error::{cli_err, CliResult};
use crate::imageio::{mask_to_size, read_mask, GrayImage};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use vesselnav_core::config::PIPELINE_WIDTH as PW;
use vesselnav_hal_sim::phantom::tree::TreeParams;

/// Arguments of `eval-seg`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Folder of real angiograms `N.png` with masks `N_gt.png` (0/255).
    #[arg(long)]
    pub real: Option<PathBuf>,
    /// A simulated case folder (with `case.json`), or a folder of such folders. Each kind is
    /// segmented at its expected vessel widths, then again at the pipeline's widths (one
    /// summary each), unless `--min-width`/`--max-width` are given (one summary at those).
    #[arg(long)]
    pub cases: Option<PathBuf>,
    /// Print one line per image.
    #[arg(long)]
    pub verbose: bool,
    /// Parameter overrides (defaults: the library's).
    #[command(flatten)]
    pub tune: Tune,
}

/// Overrides of the chain's parameters, for tuning.
#[derive(clap::Args, Debug, Default)]
pub struct Tune {
    /// Narrowest expected vessel, pixels at the pipeline size.
    #[arg(long)]
    pub min_width: Option<f32>,
    /// Widest expected vessel, pixels at the pipeline size.
    #[arg(long)]
    pub max_width: Option<f32>,
    /// Vesselness scales.
    #[arg(long)]
    pub scales: Option<usize>,
    /// Frangi beta.
    #[arg(long)]
    pub beta: Option<f32>,
    /// Frangi c (0: half the largest Hessian norm per scale).
    #[arg(long)]
    pub c: Option<f32>,
    /// Frangi c relative to the view's median Hessian strength per scale (0: the fixed c).
    #[arg(long)]
    pub c_relative: Option<f32>,
    /// Lower bound of the relative c.
    #[arg(long)]
    pub c_min: Option<f32>,
    /// Off-centre penalty kappa (0: off).
    #[arg(long)]
    pub kappa: Option<f32>,
    /// Window radius of the local noise gain that scales c per pixel (0: off).
    #[arg(long)]
    pub noise_radius: Option<usize>,
    /// Largest local noise gain.
    #[arg(long)]
    pub noise_max_gain: Option<f32>,
    /// Otsu classes.
    #[arg(long)]
    pub classes: Option<usize>,
    /// Smallest kept component, pixels.
    #[arg(long)]
    pub min_component: Option<usize>,
    /// Smallest kept elongation of a component (bounding box diagonal squared over pixels).
    #[arg(long)]
    pub min_elongation: Option<f32>,
    /// Dark-channel patch radius.
    #[arg(long)]
    pub patch_radius: Option<usize>,
    /// Haze fraction removed (omega).
    #[arg(long)]
    pub omega: Option<f32>,
    /// Lower bound of the transmission.
    #[arg(long)]
    pub t_min: Option<f32>,
    /// Opening radius of the field-of-view surround.
    #[arg(long)]
    pub fov_radius: Option<usize>,
    /// Largest vessel fraction of the field of view before a mask counts as noise.
    #[arg(long)]
    pub max_vessel_fraction: Option<f32>,
    /// Strongest vesselness answer below which a view holds no vessel.
    #[arg(long)]
    pub min_peak: Option<f32>,
    /// Floor of the lower hysteresis threshold (a fraction of the view's strongest ridge).
    #[arg(long)]
    pub min_low: Option<f32>,
    /// Widening of the mask to the vessels' half-maximum edges, pixels (0: off).
    #[arg(long)]
    pub edge_grow: Option<usize>,
    /// Window radius of the half-maximum edges' local means.
    #[arg(long)]
    pub edge_radius: Option<usize>,
    /// Fraction between local background and vessel that counts as vessel at the edges.
    #[arg(long)]
    pub edge_fraction: Option<f32>,
}

impl Tune {
    /// Applies the overrides to `chain`.
    pub fn apply(&self, chain: &mut Chain2d) {
        let f = &mut chain.segment.frangi;
        f.min_width_px = self.min_width.unwrap_or(f.min_width_px);
        f.max_width_px = self.max_width.unwrap_or(f.max_width_px);
        f.scales = self.scales.unwrap_or(f.scales);
        f.beta = self.beta.unwrap_or(f.beta);
        f.c = self.c.unwrap_or(f.c);
        f.c_relative = self.c_relative.unwrap_or(f.c_relative);
        f.c_min = self.c_min.unwrap_or(f.c_min);
        f.kappa = self.kappa.unwrap_or(f.kappa);
        f.noise_radius = self.noise_radius.unwrap_or(f.noise_radius);
        f.noise_max_gain = self.noise_max_gain.unwrap_or(f.noise_max_gain);
        let s = &mut chain.segment;
        s.classes = self.classes.unwrap_or(s.classes);
        s.min_component_px = self.min_component.unwrap_or(s.min_component_px);
        s.min_elongation = self.min_elongation.unwrap_or(s.min_elongation);
        let e = &mut chain.enhance;
        e.patch_radius = self.patch_radius.unwrap_or(e.patch_radius);
        e.omega = self.omega.unwrap_or(e.omega);
        e.t_min = self.t_min.unwrap_or(e.t_min);
        chain.fov.min_radius_px = self.fov_radius.unwrap_or(chain.fov.min_radius_px);
        let s = &mut chain.segment;
        s.max_vessel_fraction = self.max_vessel_fraction.unwrap_or(s.max_vessel_fraction);
        s.min_peak_response = self.min_peak.unwrap_or(s.min_peak_response);
        s.min_low_threshold = self.min_low.unwrap_or(s.min_low_threshold);
        let e = &mut s.edges;
        e.grow_px = self.edge_grow.unwrap_or(e.grow_px);
        e.radius_px = self.edge_radius.unwrap_or(e.radius_px);
        e.fraction = self.edge_fraction.unwrap_or(e.fraction);
    }
}

/// Confusion counts of one mask against its reference.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Confusion {
    /// Vessel in both.
    pub tp: u64,
    /// Vessel in the result only.
    pub fp: u64,
    /// Vessel in the reference only.
    pub fn_: u64,
    /// Background in both.
    pub tn: u64,
}

impl Confusion {
    /// Counts over the pixels where `valid` is true (all when `None`).
    pub fn count(result: &[bool], truth: &[bool], valid: Option<&[bool]>) -> Self {
        let mut c = Self::default();
        for (i, (&r, &t)) in result.iter().zip(truth).enumerate() {
            if valid.is_some_and(|v| !v[i]) {
                continue;
            }
            match (r, t) {
                (true, true) => c.tp += 1,
                (true, false) => c.fp += 1,
                (false, true) => c.fn_ += 1,
                (false, false) => c.tn += 1,
            }
        }
        c
    }

    /// Dice coefficient (= F1): `2TP / (2TP + FP + FN)`; 1 when both are empty.
    pub fn dice(&self) -> f64 {
        let d = 2 * self.tp + self.fp + self.fn_;
        if d == 0 {
            1.0
        } else {
            2.0 * self.tp as f64 / d as f64
        }
    }

    /// Jaccard index: `TP / (TP + FP + FN)`; 1 when both are empty.
    pub fn jaccard(&self) -> f64 {
        let d = self.tp + self.fp + self.fn_;
        if d == 0 {
            1.0
        } else {
            self.tp as f64 / d as f64
        }
    }

    /// Pixel accuracy.
    pub fn accuracy(&self) -> f64 {
        let n = self.tp + self.fp + self.fn_ + self.tn;
        if n == 0 {
            1.0
        } else {
            (self.tp + self.tn) as f64 / n as f64
        }
    }
}

/// Mean figures of a set of images.
#[derive(Debug, Clone, Copy, Default)]
pub struct Summary {
    /// Images.
    pub n: usize,
    /// Mean Dice (F1).
    pub dice: f64,
    /// Mean accuracy.
    pub acc: f64,
    /// Mean Jaccard.
    pub js: f64,
}

impl Summary {
    fn add(&mut self, c: &Confusion) {
        self.n += 1;
        self.dice += c.dice();
        self.acc += c.accuracy();
        self.js += c.jaccard();
    }

    fn mean(mut self) -> Self {
        if self.n > 0 {
            let n = self.n as f64;
            self.dice /= n;
            self.acc /= n;
            self.js /= n;
        }
        self
    }
}

/// Segments one view and compares it with `truth` (input size), inside the field of view found
/// on the view when `use_fov` is set.
pub fn evaluate_view(
    chain: &mut Chain2d,
    view: &GrayImage,
    truth: &[bool],
    use_fov: bool,
) -> CliResult<Confusion> {
    chain.run(view)?;
    let (result, valid) = masks_at_view_size(chain, view, use_fov);
    Ok(Confusion::count(&result, truth, valid.as_deref()))
}

/// The last run's vessel mask at `view`'s size, and (when `use_fov`) the pixels inside the
/// field of view there.
pub fn masks_at_view_size(
    chain: &Chain2d,
    view: &GrayImage,
    use_fov: bool,
) -> (Vec<bool>, Option<Vec<bool>>) {
    let (w, h) = (view.width, view.height);
    let result: Vec<bool> = mask_to_size(&chain.mask, w, h)
        .iter()
        .map(|&v| v > 0)
        .collect();
    let valid: Option<Vec<bool>> = use_fov.then(|| {
        mask_to_size(chain.outside_fov(), w, h)
            .iter()
            .map(|&v| v == 0)
            .collect()
    });
    (result, valid)
}

fn read_truth(path: &Path, w: usize, h: usize) -> CliResult<Vec<bool>> {
    let (mw, mh, m) = read_mask(path)?;
    if (mw, mh) != (w, h) {
        return Err(cli_err(format!(
            "{}: mask is {mw}×{mh}, view is {w}×{h}",
            path.display()
        )));
    }
    Ok(m)
}

/// Evaluates the real angiograms of `dir` (`N.png` and `N_gt.png`).
pub fn evaluate_real(chain: &mut Chain2d, dir: &Path, verbose: bool) -> CliResult<Summary> {
    let mut names: Vec<(u32, PathBuf)> = std::fs::read_dir(dir)
        .map_err(|e| cli_err(format!("cannot read {}: {e}", dir.display())))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter_map(|p| {
            let stem = p.file_stem()?.to_str()?.to_owned();
            let n: u32 = stem.parse().ok()?;
            (p.extension()? == "png").then_some((n, p))
        })
        .collect();
    names.sort();
    let mut s = Summary::default();
    for (n, p) in names {
        let gt = p.with_file_name(format!("{n}_gt.png"));
        if !gt.exists() {
            continue;
        }
        let view = GrayImage::read(&p)?;
        let truth = read_truth(&gt, view.width, view.height)?;
        let c = evaluate_view(chain, &view, &truth, true)?;
        if verbose {
            println!(
                "real {n:>3}: Dice {:.3} ACC {:.4} JS {:.3}",
                c.dice(),
                c.accuracy(),
                c.jaccard()
            );
        }
        s.add(&c);
    }
    Ok(s.mean())
}

fn case_dirs(dir: &Path) -> CliResult<Vec<PathBuf>> {
    if dir.join("case.json").exists() {
        return Ok(vec![dir.to_path_buf()]);
    }
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| cli_err(format!("cannot read {}: {e}", dir.display())))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("case.json").exists())
        .collect();
    v.sort();
    Ok(v)
}

/// The expected vessel widths, pixels at the pipeline size, of a simulated case of `kind`: the
/// simulator's documented default sizes ([`TreeParams`]: tube and coronary diameters in mm at the
/// isocentre's pixel size from the case's calibration, the thin kind's widths in pixels), for an
/// image of `size` pixels. `None` for an unknown kind or a calibration without pixel sizes.
pub fn kind_widths_px(kind: &str, calib: &serde_json::Value, size: usize) -> Option<(f32, f32)> {
    let t = TreeParams::default();
    let scale = PW as f64 / size.max(1) as f64;
    let view = &calib["views"][0];
    let iso_mm_per_px = || -> Option<f64> {
        let px = view["pixel_spacing_mm"].as_f64()?;
        let (sod, sid) = (view["sod_mm"].as_f64()?, view["sid_mm"].as_f64()?);
        (px > 0.0 && sod > 0.0 && sid > 0.0).then_some(px * sod / sid)
    };
    let (lo, hi) = match kind {
        "thin" => (t.thin_width_px[0], t.thin_width_px[1]),
        "phantom" => {
            let m = iso_mm_per_px()?;
            let [main, branch] = t.phantom_radii_mm;
            (2.0 * main.min(branch) / m, 2.0 * main.max(branch) / m)
        }
        "coronary" => {
            let m = iso_mm_per_px()?;
            (2.0 * t.tip_radius_mm / m, 2.0 * t.root_radius_mm / m)
        }
        _ => return None,
    };
    Some(((lo * scale) as f32, (hi * scale) as f32))
}

/// Evaluates simulated cases (both views of each), per kind. Each is segmented at its kind's
/// expected widths ([`kind_widths_px`]) unless `fixed_widths` (the widths were given).
pub fn evaluate_cases(
    chain: &mut Chain2d,
    dir: &Path,
    verbose: bool,
    fixed_widths: bool,
) -> CliResult<BTreeMap<String, Summary>> {
    let mut by_kind: BTreeMap<String, Summary> = BTreeMap::new();
    let defaults = chain.segment.frangi;
    for case in case_dirs(dir)? {
        let meta = std::fs::read_to_string(case.join("case.json"))
            .map_err(|e| cli_err(format!("{}: {e}", case.display())))?;
        let meta: serde_json::Value = serde_json::from_str(&meta)
            .map_err(|e| cli_err(format!("{}/case.json: {e}", case.display())))?;
        let kind = meta["kind"].as_str().unwrap_or("unknown").to_owned();
        chain.segment.frangi = defaults;
        if !fixed_widths {
            let calib: serde_json::Value = std::fs::read_to_string(case.join("calib.json"))
                .ok()
                .and_then(|t| serde_json::from_str(&t).ok())
                .unwrap_or_default();
            let size = meta["size"].as_u64().unwrap_or(PW as u64) as usize;
            if let Some((lo, hi)) = kind_widths_px(&kind, &calib, size) {
                chain.segment.frangi.min_width_px = lo;
                chain.segment.frangi.max_width_px = hi;
            }
        }
        for v in ["a", "b"] {
            let view_path = case.join(format!("view_{v}.png"));
            let mask_path = case.join(format!("mask_{v}.png"));
            if !view_path.exists() || !mask_path.exists() {
                continue;
            }
            let view = GrayImage::read(&view_path)?;
            let truth = read_truth(&mask_path, view.width, view.height)?;
            let c = evaluate_view(chain, &view, &truth, false)?;
            if verbose {
                println!(
                    "{} view {v} ({kind}): Dice {:.3} ACC {:.4} JS {:.3}",
                    case.display(),
                    c.dice(),
                    c.accuracy(),
                    c.jaccard()
                );
            }
            by_kind.entry(kind.clone()).or_default().add(&c);
        }
    }
    chain.segment.frangi = defaults;
    Ok(by_kind.into_iter().map(|(k, s)| (k, s.mean())).collect())
}

fn print_summary(name: &str, s: &Summary) {
    println!(
        "{name:<12} n={:<3} Dice/F1 {:.3}  ACC {:.4}  JS {:.3}",
        s.n, s.dice, s.acc, s.js
    );
}

/// Runs `eval-seg`.
pub fn run(args: &Args) -> CliResult {
    if args.real.is_none() && args.cases.is_none() {
        return Err(cli_err("give --real DIR and/or --cases DIR"));
    }
    let mut chain = Chain2d::new();
    args.tune.apply(&mut chain);
    if let Some(dir) = &args.real {
        let s = evaluate_real(&mut chain, dir, args.verbose)?;
        if s.n == 0 {
            return Err(cli_err(format!(
                "no angiogram N.png with its mask N_gt.png in {}",
                dir.display()
            )));
        }
        print_summary("real", &s);
    }
    if let Some(dir) = &args.cases {
        let fixed = args.tune.min_width.is_some() || args.tune.max_width.is_some();
        let by_kind = evaluate_cases(&mut chain, dir, args.verbose, fixed)?;
        if by_kind.is_empty() {
            return Err(cli_err(format!(
                "no simulated case folders in {}",
                dir.display()
            )));
        }
        if fixed {
            for (kind, s) in by_kind {
                print_summary(&kind, &s);
            }
        } else {
            // The kinds' expected widths, then the pipeline's own (what `segment` and
            // `reconstruct` use, whatever the kind).
            println!("at each kind's expected vessel widths:");
            for (kind, s) in by_kind {
                print_summary(&kind, &s);
            }
            let f = &chain.segment.frangi;
            println!(
                "at the pipeline's widths ({}-{} px, {} scales):",
                f.min_width_px, f.max_width_px, f.scales
            );
            for (kind, s) in evaluate_cases(&mut chain, dir, false, true)? {
                print_summary(&kind, &s);
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kind_widths_from_the_simulator_sizes() {
        let calib = serde_json::json!({"views": [
            {"pixel_spacing_mm": 0.5, "sod_mm": 300.0, "sid_mm": 400.0}
        ]});
        // 0.375 mm per pixel at the isocentre; tubes of radius 2 and 3 mm.
        let (lo, hi) = kind_widths_px("phantom", &calib, PW).unwrap();
        assert!((lo - 4.0 / 0.375).abs() < 1e-4 && (hi - 6.0 / 0.375).abs() < 1e-4);
        let (lo, hi) = kind_widths_px("coronary", &calib, PW).unwrap();
        assert!((lo - 1.0 / 0.375).abs() < 1e-4 && (hi - 4.0 / 0.375).abs() < 1e-4);
        // Thin widths are pixels of the simulated image, rescaled to the pipeline size.
        let (lo, hi) = kind_widths_px("thin", &serde_json::Value::Null, 2 * PW).unwrap();
        assert!((lo - 0.6).abs() < 1e-6 && (hi - 1.5).abs() < 1e-6);
        assert_eq!(
            kind_widths_px("phantom", &serde_json::Value::Null, PW),
            None
        );
        assert_eq!(kind_widths_px("xcat", &calib, PW), None);
    }

    #[test]
    fn confusion_figures() {
        let r = [true, true, false, false, true];
        let t = [true, false, true, false, true];
        let c = Confusion::count(&r, &t, None);
        assert_eq!(
            c,
            Confusion {
                tp: 2,
                fp: 1,
                fn_: 1,
                tn: 1
            }
        );
        assert!((c.dice() - 4.0 / 6.0).abs() < 1e-12);
        assert!((c.jaccard() - 0.5).abs() < 1e-12);
        assert!((c.accuracy() - 0.6).abs() < 1e-12);
        let valid = [true, false, true, true, true];
        let c = Confusion::count(&r, &t, Some(&valid));
        assert_eq!(c.fp, 0);
    }
}

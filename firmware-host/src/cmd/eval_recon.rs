//! `vesselnav eval-recon CASES_DIR`: accuracy of the reconstruction on simulator case folders.

use crate::centerline::{self, Branch};
use crate::cmd::reconstruct::{
    self, branches, load_inputs, nets_for, params_for, parse_setting, set_match_param,
    to_centerline, Method, SegmenterChoice,
};
use crate::error::{cli_err, CliResult};
use crate::imageio::read_pipeline_mask;
use crate::recon::HostReconstructor;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Arguments of `eval-recon`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Folder of case folders (each with `calib.json`, `view_a.png`, `view_b.png`,
    /// `gt_centerline.csv`, `gt_proj_a.csv`, `gt_proj_b.csv`, `case.json`), or one case folder.
    pub cases: PathBuf,
    /// Triangulation method.
    #[arg(long, value_enum, default_value_t = Method::Dlt)]
    pub method: Method,
    /// Threads for the two views' 2D chains (1 or 2).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(1..=2))]
    pub threads: u8,
    /// Write overlays and reconstructed CSVs of each case into DIR/CASE/ (CASE: the case folder's name).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Write the per-case figures as JSON.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Also print each case's matching and triangulation statistics.
    #[arg(long)]
    pub verbose: bool,
    /// Diagnostic: evaluate every case a second time with its true vessel masks (`mask_a.png`,
    /// `mask_b.png`) in place of the segmentation, so the skeleton, matching and triangulation
    /// stages are measured apart from segmentation errors; both tables are printed.
    #[arg(long)]
    pub gt_masks: bool,
    /// Override the matching's overlap handling (`true` or `false`; default: the core's default,
    /// `MatchParams::reuse_overlaps`).
    #[arg(long, value_name = "BOOL")]
    pub reuse_overlaps: Option<bool>,
    /// Override the number of seed hypotheses the matching tries (default: the core's
    /// default, `MatchParams::seed_hypotheses`; 0 grows from the confident seeds alone).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u8).range(0..=8))]
    pub seed_hypotheses: Option<u8>,
    /// Override whether the matching runs its orphan round after the searches (`true` or
    /// `false`; default: the core's default, `MatchParams::orphans`).
    #[arg(long, value_name = "BOOL")]
    pub orphans: Option<bool>,
    /// Override whether paths continue through vessel crossings (`false`: one path per skeleton
    /// graph edge; default: the core's default, `CrossingParams::enabled`).
    #[arg(long, value_name = "BOOL")]
    pub crossings: Option<bool>,
    /// Override one of the matching's numeric parameters, `NAME=VALUE` with NAME a field of
    /// `MatchParams` (for example `max_cost=0.6`, `epipolar_tol_px=1.5`); repeatable. Out-of-range
    /// values are refused by the reconstruction, as in the core.
    #[arg(long = "set", value_name = "NAME=VALUE", value_parser = parse_setting)]
    pub settings: Vec<(String, f64)>,
    /// Segmenter of both views (default: vesselness, so that the figures do not depend on
    /// whether ONNX Runtime is installed; `reconstruct` uses the network when it is).
    #[arg(long, value_enum, default_value_t = SegmenterChoice::Vesselness)]
    pub segmenter: SegmenterChoice,
    /// ONNX model of `--segmenter net` (default: the bundled models/lightweight.onnx).
    #[arg(long, value_name = "PATH")]
    pub model: Option<PathBuf>,
}

/// Figures of one case.
#[derive(Debug, Clone, serde::Serialize)]
pub struct CaseResult {
    /// Case folder name.
    pub case: String,
    /// What the masks came from: `segmentation`, or `true_masks` (`--gt-masks`).
    pub masks: &'static str,
    /// Simulator kind from `case.json`.
    pub kind: String,
    /// Why the case failed (reconstruction error or empty result), if it did.
    pub error: Option<String>,
    /// Distances of reconstructed points to the true centerline, mm.
    #[serde(skip)]
    pub distances: Vec<f64>,
    /// Mean distance, mm.
    pub mean_mm: f64,
    /// 95th percentile distance, mm.
    pub p95_mm: f64,
    /// Share of the true centerline visible in both views within 1 mm of the reconstruction.
    pub coverage: f64,
    /// Mean re-projection error, px (pipeline pixels).
    pub reproj_px: f64,
    /// Wall-clock latency of the reconstruction, ms.
    pub latency_ms: f64,
    /// Time of the matching stage alone, ms.
    pub matching_ms: f64,
    /// Reconstructed points.
    pub points: usize,
    /// Per reconstructed branch: its matched pair and the branch's mean distance to the truth
    /// (for `--verbose`).
    #[serde(skip)]
    pub branch_errors: Vec<String>,
}

/// Reads the `visible` column of a `gt_proj_*.csv` (`branch,index,u_px,v_px,visible`) into
/// per-branch flags shaped like the true centerline.
pub fn read_visibility(path: &Path, truth: &[Branch]) -> CliResult<Vec<Vec<bool>>> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| cli_err(format!("cannot read {}: {e}", path.display())))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .unwrap_or("")
        .split(',')
        .map(str::trim)
        .collect();
    let col = |n: &str| {
        header
            .iter()
            .position(|c| *c == n)
            .ok_or_else(|| cli_err(format!("{}: no `{n}` column", path.display())))
    };
    let (cb, ci, cv) = (col("branch")?, col("index")?, col("visible")?);
    // Branch ids in order of first appearance, as centerline::parse_csv groups them.
    let mut order: Vec<String> = Vec::new();
    let mut vis: Vec<Vec<bool>> = truth.iter().map(|b| vec![false; b.points.len()]).collect();
    for (n, line) in lines.enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        let bad = || cli_err(format!("{}: line {}: malformed", path.display(), n + 2));
        let (b, i, v) = (
            f.get(cb).ok_or_else(bad)?,
            f.get(ci).ok_or_else(bad)?,
            f.get(cv).ok_or_else(bad)?,
        );
        let bi = match order.iter().position(|o| o == b) {
            Some(p) => p,
            None => {
                order.push(b.to_string());
                order.len() - 1
            }
        };
        let i: usize = i.parse().map_err(|_| bad())?;
        let on = matches!(*v, "1" | "true" | "True");
        if let Some(slot) = vis.get_mut(bi).and_then(|r| r.get_mut(i)) {
            *slot = on;
        }
    }
    Ok(vis)
}

fn kind_of(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("case.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v.get("kind").and_then(|k| k.as_str()).map(str::to_owned))
        .unwrap_or_else(|| "unknown".into())
}

/// Evaluates one case folder.
/// With `gt_masks`, the case's true masks replace the segmentation.
pub fn eval_case(
    dir: &Path,
    rec: &mut HostReconstructor,
    out: Option<&Path>,
    gt_masks: bool,
) -> CliResult<CaseResult> {
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let truth = centerline::read_csv(&dir.join("gt_centerline.csv"))?;
    let va = read_visibility(&dir.join("gt_proj_a.csv"), &truth)?;
    let vb = read_visibility(&dir.join("gt_proj_b.csv"), &truth)?;
    let both: Vec<Vec<bool>> = va
        .iter()
        .zip(&vb)
        .map(|(a, b)| a.iter().zip(b).map(|(x, y)| *x && *y).collect())
        .collect();
    let (inputs, images) = load_inputs(
        &dir.join("calib.json"),
        &dir.join("view_a.png"),
        &dir.join("view_b.png"),
    )?;
    let mut result = CaseResult {
        case: name.clone(),
        masks: if gt_masks {
            "true_masks"
        } else {
            "segmentation"
        },
        kind: kind_of(dir),
        error: None,
        distances: Vec::new(),
        mean_mm: f64::NAN,
        p95_mm: f64::NAN,
        coverage: 0.0,
        reproj_px: f64::NAN,
        latency_ms: f64::NAN,
        matching_ms: f64::NAN,
        points: 0,
        branch_errors: Vec::new(),
    };
    // Cases are independent: none is equalised onto the running target of the ones before.
    rec.reconstructor.reset_sequence(&mut rec.workspace);
    let run = if gt_masks {
        let (_, _, ma) = read_pipeline_mask(&dir.join("mask_a.png"))?;
        let (_, _, mb) = read_pipeline_mask(&dir.join("mask_b.png"))?;
        rec.run_with_masks(&inputs.a, &inputs.b, &inputs.geometry, [&ma, &mb])
    } else {
        rec.run(&inputs.a, &inputs.b, &inputs.geometry)
    };
    let report = match run {
        Ok(r) => r,
        Err(e) => {
            result.error = Some(e.to_string());
            return Ok(result);
        }
    };
    result.latency_ms = report.latency_us as f64 / 1000.0;
    result.matching_ms = report.timings.matching_us as f64 / 1000.0;
    let recon = branches(&rec.output);
    let cl = to_centerline(&recon);
    if let Some(o) = out {
        let d = if gt_masks {
            o.join(format!("{name}_true_masks"))
        } else {
            o.join(&name)
        };
        reconstruct::write_overlays(&d, rec, &inputs, &images, &recon, &truth)?;
        std::fs::write(d.join("centerline.csv"), centerline::to_csv(&cl))
            .map_err(|e| cli_err(format!("cannot write: {e}")))?;
    }
    if cl.iter().all(|b| b.points.is_empty()) {
        result.error = Some("empty reconstruction".into());
        return Ok(result);
    }
    result.distances = centerline::distances(&cl, &truth);
    let acc = centerline::accuracy_with_distances(&result.distances, &cl, &truth, &both, 1.0);
    for (view, ws) in ["A", "B"].iter().zip(&rec.workspace.views) {
        for i in 0..ws.paths.num_paths() {
            let pts = ws.paths.path(i);
            if let (Some(first), Some(last)) = (pts.first(), pts.last()) {
                result.branch_errors.push(format!(
                    "path {view}{i}: {} px, ({:.0}, {:.0}) to ({:.0}, {:.0})",
                    pts.len(),
                    first[0],
                    first[1],
                    last[0],
                    last[1]
                ));
            }
        }
    }
    let mut at = 0;
    for (bi, b) in cl.iter().enumerate() {
        let d = &result.distances[at..at + b.points.len()];
        at += b.points.len();
        let Some(rb) = rec.output.branches().get(bi) else {
            continue;
        };
        let Some(p) = rec.workspace.matches.pair(usize::from(rb.pair)) else {
            continue;
        };
        result.branch_errors.push(format!(
            "A{}-B{}{} round {} cost {:.2}: {} pts, mean {:.2} mm",
            p.path_a,
            p.path_b,
            if p.reversed { "r" } else { "" },
            p.round,
            p.cost,
            d.len(),
            d.iter().sum::<f64>() / d.len().max(1) as f64
        ));
    }
    result.mean_mm = acc.mean_mm;
    result.p95_mm = acc.p95_mm;
    result.coverage = acc.coverage;
    result.points = acc.points;
    let rp: Vec<f64> = recon
        .iter()
        .flat_map(|b| b.reproj_px.iter().copied())
        .collect();
    result.reproj_px = rp.iter().sum::<f64>() / rp.len().max(1) as f64;
    Ok(result)
}

/// Case folders under `dir` (or `dir` itself when it is one), sorted by name.
pub fn case_dirs(dir: &Path) -> CliResult<Vec<PathBuf>> {
    if dir.join("calib.json").is_file() {
        return Ok(vec![dir.to_path_buf()]);
    }
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| cli_err(format!("cannot read {}: {e}", dir.display())))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("calib.json").is_file())
        .collect();
    v.sort();
    if v.is_empty() {
        return Err(cli_err(format!("no case folders in {}", dir.display())));
    }
    Ok(v)
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    centerline::percentile(sorted, q).unwrap_or(f64::NAN)
}

/// Prints the per-kind table and returns it as text.
pub fn summarise(results: &[CaseResult]) -> String {
    let mut by_kind: BTreeMap<&str, Vec<&CaseResult>> = BTreeMap::new();
    for r in results {
        by_kind.entry(&r.kind).or_default().push(r);
    }
    let mut s = String::from(
        "kind        cases failed  mean_mm   p95_mm  coverage  reproj_px  latency_ms  matching_ms  (medians)\n",
    );
    for (kind, rs) in by_kind {
        let ok: Vec<&&CaseResult> = rs.iter().filter(|r| r.error.is_none()).collect();
        let mut d: Vec<f64> = ok
            .iter()
            .flat_map(|r| r.distances.iter().copied())
            .collect();
        d.sort_by(f64::total_cmp);
        // No point (every case failed): no mean, as no percentile (an empty sum is −0).
        let mean_of = |n: usize, sum: f64| if n == 0 { f64::NAN } else { sum / n as f64 };
        let mean = mean_of(d.len(), d.iter().sum::<f64>());
        // Coverage counts failed cases as zero: a missing centerline covers nothing.
        let cov = rs.iter().map(|r| r.coverage).sum::<f64>() / rs.len() as f64;
        let rp = mean_of(ok.len(), ok.iter().map(|r| r.reproj_px).sum::<f64>());
        let mut lat: Vec<f64> = ok.iter().map(|r| r.latency_ms).collect();
        lat.sort_by(f64::total_cmp);
        let mut mat: Vec<f64> = ok.iter().map(|r| r.matching_ms).collect();
        mat.sort_by(f64::total_cmp);
        s.push_str(&format!(
            "{kind:<10} {:>6} {:>6} {:>8.3} {:>8.3} {:>8.1}% {:>10.2} {:>11.2} {:>12.3}\n",
            rs.len(),
            rs.len() - ok.len(),
            mean,
            percentile(&d, 0.95),
            100.0 * cov,
            rp,
            percentile(&lat, 0.5),
            percentile(&mat, 0.5)
        ));
    }
    s
}

fn report_case(r: &CaseResult, rec: &HostReconstructor, verbose: bool) {
    let tag = if r.masks == "true_masks" {
        " (true masks)"
    } else {
        ""
    };
    if verbose {
        let ws = &rec.workspace;
        eprintln!(
            "{}{tag}: paths A {} B {}; {:?}; {:?}",
            r.case,
            ws.views[0].paths.num_paths(),
            ws.views[1].paths.num_paths(),
            ws.match_stats,
            ws.recon_stats
        );
        for l in &r.branch_errors {
            eprintln!("    {l}");
        }
    }
    match &r.error {
        Some(e) => eprintln!("{}{tag}: {} FAILED: {e}", r.case, r.kind),
        None => eprintln!(
            "{}{tag}: {} mean {:.3} mm, p95 {:.3} mm, coverage {:.1}%, reproj {:.2} px, {:.2} ms",
            r.case,
            r.kind,
            r.mean_mm,
            r.p95_mm,
            100.0 * r.coverage,
            r.reproj_px,
            r.latency_ms
        ),
    }
}

/// Runs `eval-recon`.
pub fn run(args: &Args) -> CliResult {
    let dirs = case_dirs(&args.cases)?;
    let mut params = params_for(args.method);
    if let Some(r) = args.reuse_overlaps {
        params.matching.reuse_overlaps = r;
    }
    if let Some(n) = args.seed_hypotheses {
        params.matching.seed_hypotheses = usize::from(n);
    }
    if let Some(o) = args.orphans {
        params.matching.orphans = o;
    }
    if let Some(c) = args.crossings {
        params.crossings.enabled = c;
    }
    for (name, value) in &args.settings {
        set_match_param(&mut params.matching, name, *value)?;
    }
    let mut rec = HostReconstructor::new(params, args.threads == 2);
    rec.nets = nets_for(Some(args.segmenter), args.model.as_deref())?;
    let mut results = Vec::new();
    let passes: &[bool] = if args.gt_masks {
        &[false, true]
    } else {
        &[false]
    };
    for &gt in passes {
        let first = results.len();
        for d in &dirs {
            let r = eval_case(d, &mut rec, args.out.as_deref(), gt)?;
            report_case(&r, &rec, args.verbose);
            results.push(r);
        }
        if args.gt_masks {
            println!(
                "masks: {}",
                if gt {
                    "true (mask_a.png, mask_b.png)"
                } else {
                    "segmentation"
                }
            );
        }
        print!("{}", summarise(&results[first..]));
    }
    if let Some(j) = &args.json {
        let text = serde_json::to_string_pretty(&results).map_err(cli_err)?;
        std::fs::write(j, text)
            .map_err(|e| cli_err(format!("cannot write {}: {e}", j.display())))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn result(kind: &str, error: Option<&str>, distances: Vec<f64>) -> CaseResult {
        CaseResult {
            case: format!("{kind}_1"),
            masks: "segmentation",
            kind: kind.to_string(),
            error: error.map(str::to_string),
            mean_mm: 0.0,
            p95_mm: 0.0,
            coverage: if error.is_some() { 0.0 } else { 0.5 },
            reproj_px: 0.25,
            latency_ms: 3.0,
            matching_ms: 1.0,
            points: distances.len(),
            distances,
            branch_errors: Vec::new(),
        }
    }

    #[test]
    fn a_kind_whose_cases_all_failed_has_no_mean_rather_than_minus_zero() {
        let table = summarise(&[
            result(
                "thin",
                Some("matching: a view has no skeleton path"),
                Vec::new(),
            ),
            result("phantom", None, vec![0.25, 0.75]),
        ]);
        let line = |kind: &str| {
            table
                .lines()
                .find(|l| l.starts_with(kind))
                .unwrap()
                .split_whitespace()
                .map(str::to_string)
                .collect::<Vec<_>>()
        };
        let thin = line("thin");
        assert_eq!(thin[1..4], ["1", "1", "NaN"], "{table}");
        assert_eq!(thin[6], "NaN", "re-projection: {table}");
        assert!(!table.contains("-0.0"), "{table}");
        let phantom = line("phantom");
        assert_eq!(phantom[1..4], ["1", "0", "0.500"], "{table}");
        assert_eq!(phantom[6], "0.25", "{table}");
    }
}

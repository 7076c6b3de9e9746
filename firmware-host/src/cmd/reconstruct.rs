//! `vesselnav reconstruct`: the 3D centerline from a calibrated biplane pair (the contract).

use crate::centerline::Branch;
use crate::error::{cli_err, CliResult};
use crate::export;
use crate::imageio::{self, GrayImage};
use crate::net::{self, NetSegmenter};
use crate::plot;
use crate::recon::{HostReconstructor, Inputs, RunReport};
use crate::reproj;
use crate::xa::geometry::ColumnOrder;
use crate::xa::pair::load_pair;
use image::RgbImage;
use nalgebra::Point3;
use std::path::{Path, PathBuf};
use vesselnav_core::config::{PIPELINE_HEIGHT, PIPELINE_WIDTH};
use vesselnav_core::matching::MatchParams;
use vesselnav_core::pipeline::ReconstructorParams;
use vesselnav_core::reconstruct::Reconstruction;
use vesselnav_core::triangulate::TriangulationMethod;
use vesselnav_drivers::calib::CalibrationFile;
use vesselnav_drivers::net_segment::NetParams;

/// Triangulation method on the command line.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// Linear triangulation (DLT), with re-projection error per point.
    Dlt,
    /// Paper A's similar-triangles formula (eq. 12-13), for comparison.
    SimilarTriangles,
}

/// Segmenter of the two views on the command line.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum SegmenterChoice {
    /// The trained lightweight MultiResUNet through ONNX Runtime (see models/MODEL.md).
    Net,
    /// Model-free multiscale Hessian vesselness.
    Vesselness,
}

/// Arguments of `reconstruct`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Calibration file (JSON contract).
    #[arg(long, required_unless_present = "dicom_a", conflicts_with_all = ["dicom_a", "dicom_b"])]
    pub calib: Option<PathBuf>,
    /// Plane A image (8/16-bit PNG or TIFF, vessels dark).
    #[arg(long, required_unless_present = "dicom_a")]
    pub view_a: Option<PathBuf>,
    /// Plane B image.
    #[arg(long, required_unless_present = "dicom_a")]
    pub view_b: Option<PathBuf>,
    /// Plane A as an X-ray angiography DICOM file (instead of --calib/--view-a/--view-b): the
    /// calibration is derived from its header (see docs/dicom.md).
    #[arg(long, requires = "dicom_b", conflicts_with_all = ["view_a", "view_b"])]
    pub dicom_a: Option<PathBuf>,
    /// Plane B as an X-ray angiography DICOM file.
    #[arg(long, requires = "dicom_a")]
    pub dicom_b: Option<PathBuf>,
    /// Frame of both DICOM files, 0-based.
    #[arg(long, default_value_t = 0, requires = "dicom_a")]
    pub frame: usize,
    /// Column order of the DICOM images: `dicom` (the standard: seen from the detector), or
    /// `mirrored` for exports that flipped them left-right.
    #[arg(long, value_enum, default_value_t = ColumnOrder::Dicom, requires = "dicom_a")]
    pub dicom_columns: ColumnOrder,
    /// Write the calibration derived from the DICOM headers (contract format).
    #[arg(long, value_name = "CALIB.json", requires = "dicom_a")]
    pub calib_out: Option<PathBuf>,
    /// Write the two DICOM frames as the calibration sees them (`view_a.png`, `view_b.png`,
    /// 16-bit) into DIR, so that `--calib CALIB --view-a/--view-b` reproduces the run.
    #[arg(long, value_name = "DIR", requires = "dicom_a")]
    pub frames_out: Option<PathBuf>,
    /// Output centerline; the extension picks the format: `.csv` (contract, the default for any
    /// other), `.vtk` (legacy VTK polydata), `.vtp` (VTK XML), `.mrk.json` (3D Slicer curves),
    /// `.ply` (point cloud). Radii estimated from the segmentations, each point's re-projection
    /// error (input pixels) and its matching confidence go to the non-CSV formats as point
    /// arrays.
    #[arg(long)]
    pub out: PathBuf,
    /// Write per-stage timings as JSON (`{"total_ms": .., "stages": {..}}`).
    #[arg(long)]
    pub timings: Option<PathBuf>,
    /// Write overlays of the re-projected centerline on both views and a 3D plot into DIR.
    #[arg(long, value_name = "DIR")]
    pub overlay: Option<PathBuf>,
    /// Triangulation method.
    #[arg(long, value_enum, default_value_t = Method::Dlt)]
    pub method: Method,
    /// Threads for the two views' 2D chains (1 or 2).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(1..=2))]
    pub threads: u8,
    /// Segmenter of both views. Default: the network when ONNX Runtime loads, else vesselness
    /// with a warning; `net` makes a missing runtime or model an error.
    #[arg(long, value_enum)]
    pub segmenter: Option<SegmenterChoice>,
    /// ONNX model of the network segmenter (default: the bundled models/lightweight.onnx).
    #[arg(long, value_name = "PATH")]
    pub model: Option<PathBuf>,
    /// Override one of the matching's numeric parameters, `NAME=VALUE` with NAME a field of
    /// `MatchParams` (for example `join_px=12`: fewer wrong branches, less of the tree;
    /// docs/tuning.md); repeatable. Out-of-range values are refused by the reconstruction.
    #[arg(long = "set", value_name = "NAME=VALUE", value_parser = parse_setting)]
    pub settings: Vec<(String, f64)>,
}

impl Args {
    /// The contract's run: calibration and two images, DLT on two threads, no extra output.
    pub fn from_files(calib: &Path, view_a: &Path, view_b: &Path, out: &Path) -> Self {
        Self {
            calib: Some(calib.to_path_buf()),
            view_a: Some(view_a.to_path_buf()),
            view_b: Some(view_b.to_path_buf()),
            ..Self::from_dicom(Path::new(""), Path::new(""), out)
        }
        .without_dicom()
    }

    /// A run on two XA DICOM files (frame 0, DICOM column order), DLT on two threads.
    pub fn from_dicom(a: &Path, b: &Path, out: &Path) -> Self {
        Self {
            calib: None,
            view_a: None,
            view_b: None,
            dicom_a: Some(a.to_path_buf()),
            dicom_b: Some(b.to_path_buf()),
            frame: 0,
            dicom_columns: ColumnOrder::Dicom,
            calib_out: None,
            frames_out: None,
            out: out.to_path_buf(),
            timings: None,
            overlay: None,
            method: Method::Dlt,
            threads: 2,
            segmenter: None,
            model: None,
            settings: Vec::new(),
        }
    }

    fn without_dicom(mut self) -> Self {
        self.dicom_a = None;
        self.dicom_b = None;
        self
    }
}

/// `NAME=VALUE` of `--set`.
pub fn parse_setting(s: &str) -> Result<(String, f64), String> {
    let (name, value) = s
        .split_once('=')
        .ok_or_else(|| format!("`{s}`: expected NAME=VALUE"))?;
    let value: f64 = value
        .trim()
        .parse()
        .map_err(|e| format!("`{s}`: the value is no number ({e})"))?;
    Ok((name.trim().to_owned(), value))
}

/// Sets the numeric field `name` of `p` (a count must be a whole number, at least 0).
pub fn set_match_param(p: &mut MatchParams, name: &str, value: f64) -> CliResult {
    let count = || -> CliResult<usize> {
        if value >= 0.0 && value.fract() == 0.0 && value <= usize::MAX as f64 {
            Ok(value as usize)
        } else {
            Err(cli_err(format!("--set {name}: {value} is no count")))
        }
    };
    let v = value as f32;
    match name {
        "smooth_radius" => p.smooth_radius = count()?,
        "epipolar_tol_px" => p.epipolar_tol_px = v,
        "max_reproj_px" => p.max_reproj_px = v,
        "gap_penalty" => p.gap_penalty = v,
        "min_match_points" => p.min_match_points = count()?,
        "min_coverage" => p.min_coverage = v,
        "seed_max_cost" => p.seed_max_cost = v,
        "seed_min_points" => p.seed_min_points = count()?,
        "seed_min_coverage" => p.seed_min_coverage = v,
        "seed_margin" => p.seed_margin = v,
        "max_cost" => p.max_cost = v,
        "join_mm" => p.join_mm = v,
        "join_px" => p.join_px = v,
        "max_rounds" => p.max_rounds = count()?,
        "ambiguity_sin" => p.ambiguity_sin = v,
        "anchor_tol_px" => p.anchor_tol_px = v,
        "tip_border_px" => p.tip_border_px = v,
        "anchor_bonus" => p.anchor_bonus = v,
        "width_weight" => p.width_weight = v,
        "share_width_weight" => p.share_width_weight = v,
        "overlap_unique_share" => p.overlap_unique_share = v,
        "overlap_passes" => p.overlap_passes = count()?,
        "hypothesis_margin" => p.hypothesis_margin = v,
        "orphan_max_cost" => p.orphan_max_cost = v,
        _ => {
            return Err(cli_err(format!(
                "--set: no numeric matching parameter `{name}`"
            )))
        }
    }
    Ok(())
}

/// Pipeline parameters for a method choice.
pub fn params_for(method: Method) -> ReconstructorParams {
    let mut p = ReconstructorParams::default();
    p.reconstruct.method = match method {
        Method::Dlt => TriangulationMethod::Dlt,
        Method::SimilarTriangles => TriangulationMethod::SimilarTriangles,
    };
    p
}

/// Reads the calibration and both views and maps them to the pipeline size.
pub fn load_inputs(
    calib: &Path,
    view_a: &Path,
    view_b: &Path,
) -> CliResult<(Inputs, [GrayImage; 2])> {
    let file = CalibrationFile::load(calib).map_err(cli_err)?;
    let geometry = file.to_geometry().map_err(cli_err)?;
    let a = GrayImage::read(view_a)?;
    let b = GrayImage::read(view_b)?;
    let inputs = Inputs::new(
        geometry,
        (file.image_width as usize, file.image_height as usize),
        &a,
        &b,
    )?;
    Ok((inputs, [a, b]))
}

/// One reconstructed 3D branch with its per-point quality.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReconBranch {
    /// Points in millimetres, ordered along the branch.
    pub points: Vec<[f64; 3]>,
    /// Re-projection error per point (the larger of the two views), in pipeline pixels.
    pub reproj_px: Vec<f64>,
    /// Confidence per point in `[0, 1]` from the matching (lower where the vessel runs along
    /// the epipolar lines, halved on bridges).
    pub confidence: Vec<f64>,
}

/// The core reconstruction as host-side branches.
pub fn branches(r: &Reconstruction) -> Vec<ReconBranch> {
    (0..r.num_branches())
        .map(|i| {
            let pts = r.branch_points(i);
            ReconBranch {
                points: pts.iter().map(|p| p.x_mm.map(f64::from)).collect(),
                reproj_px: pts.iter().map(|p| f64::from(p.reproj_px)).collect(),
                confidence: pts.iter().map(|p| f64::from(p.confidence)).collect(),
            }
        })
        .collect()
}

/// Converts to plain centerline branches (for CSV and accuracy).
pub fn to_centerline(b: &[ReconBranch]) -> Vec<Branch> {
    b.iter()
        .map(|r| Branch {
            points: r.points.clone(),
            radii: Vec::new(),
        })
        .collect()
}

/// Per-point figures of a reconstruction that the non-CSV formats carry beside the points.
pub struct PointQuality {
    /// Re-projection error (the larger of the two views), input pixels.
    pub reproj_px: Vec<Vec<f64>>,
    /// The matching's confidence, `[0, 1]`.
    pub confidence: Vec<Vec<f64>>,
}

impl PointQuality {
    /// The figures of `recon`, its re-projection errors scaled by `scale` (input pixels per
    /// pipeline pixel).
    pub fn of(recon: &[ReconBranch], scale: f64) -> Self {
        Self {
            reproj_px: recon
                .iter()
                .map(|b| b.reproj_px.iter().map(|e| e * scale).collect())
                .collect(),
            confidence: recon.iter().map(|b| b.confidence.clone()).collect(),
        }
    }

    /// As export point arrays (`ReprojectionError` in px, `Confidence`).
    pub fn arrays(&self) -> [export::PointArray<'_>; 2] {
        [
            export::PointArray {
                name: "ReprojectionError",
                ply_name: "reproj_px",
                units: "px",
                description: "re-projection error, the larger of the two views, input pixels",
                values: &self.reproj_px,
            },
            export::PointArray {
                name: "Confidence",
                ply_name: "confidence",
                units: "",
                description: "matching confidence in [0, 1]: lower where the vessel runs along \
                              the epipolar lines",
                values: &self.confidence,
            },
        ]
    }
}

/// The `--timings` JSON: total and per-stage milliseconds.
pub fn timings_json(report: &RunReport) -> serde_json::Value {
    let t = &report.timings;
    let ms = |us: u64| us as f64 / 1000.0;
    let mut stages = serde_json::Map::new();
    stages.insert("equalize".into(), ms(t.equalize_us).into());
    for (name, v) in [("a", &t.views[0]), ("b", &t.views[1])] {
        stages.insert(format!("enhance_{name}"), ms(v.enhance_us).into());
        stages.insert(format!("segment_{name}"), ms(v.segment_us).into());
        stages.insert(format!("skeleton_{name}"), ms(v.skeleton_us).into());
        stages.insert(format!("graph_{name}"), ms(v.graph_us).into());
        stages.insert(format!("refine_{name}"), ms(v.refine_us).into());
    }
    stages.insert("matching".into(), ms(t.matching_us).into());
    stages.insert("triangulate".into(), ms(t.reconstruct_us).into());
    serde_json::json!({
        "total_ms": ms(report.latency_us),
        "sequential_ms": ms(t.stages_sum_us()),
        "stages": stages,
    })
}

/// Draws one view's overlay at the input size: the image, the skeleton (gray-blue) and the
/// re-projected 3D centerline coloured by branch.
pub fn overlay(
    img: &GrayImage,
    cam: &vesselnav_core::geometry::Camera,
    skeleton: &vesselnav_core::image::Mask<PIPELINE_WIDTH, PIPELINE_HEIGHT>,
    recon: &[ReconBranch],
) -> RgbImage {
    let unit = img.to_unit_f32();
    let mut canvas = plot::gray_canvas(&unit, img.width as u32, img.height as u32);
    let sx = img.width as f64 / PIPELINE_WIDTH as f64;
    let sy = img.height as f64 / PIPELINE_HEIGHT as f64;
    for (y, row) in skeleton.rows().iter().enumerate() {
        for (x, &on) in row.iter().enumerate() {
            if on {
                let (u, v) = ((x as f64 + 0.5) * sx - 0.5, (y as f64 + 0.5) * sy - 0.5);
                plot::put(
                    &mut canvas,
                    u.round() as i64,
                    v.round() as i64,
                    image::Rgb([90, 140, 255]),
                );
            }
        }
    }
    for (i, br) in recon.iter().enumerate() {
        let pts: Vec<[f64; 2]> = br
            .points
            .iter()
            .filter_map(|p| cam.project(&Point3::new(p[0], p[1], p[2])).ok())
            .map(|q| [q.x, q.y])
            .collect();
        plot::polyline(&mut canvas, &pts, plot::branch_colour(i));
    }
    canvas
}

/// Writes `overlay_a.png`, `overlay_b.png` and `centerline_3d.png` into `dir`.
pub fn write_overlays(
    dir: &Path,
    rec: &HostReconstructor,
    inputs: &Inputs,
    images: &[GrayImage; 2],
    recon: &[ReconBranch],
    truth: &[Branch],
) -> CliResult {
    std::fs::create_dir_all(dir)
        .map_err(|e| cli_err(format!("cannot create {}: {e}", dir.display())))?;
    let cams = [&inputs.input_geometry.a, &inputs.input_geometry.b];
    for (k, name) in ["a", "b"].iter().enumerate() {
        let img = overlay(&images[k], cams[k], &rec.workspace.views[k].skeleton, recon);
        let path = dir.join(format!("overlay_{name}.png"));
        imageio::write_png_rgb(
            &path,
            img.width() as usize,
            img.height() as usize,
            img.as_raw(),
        )?;
    }
    let pts: Vec<Vec<[f64; 3]>> = recon.iter().map(|b| b.points.clone()).collect();
    let gt: Vec<Vec<[f64; 3]>> = truth.iter().map(|b| b.points.clone()).collect();
    let img = plot::plot_3d(&pts, &gt, 320);
    imageio::write_png_rgb(
        &dir.join("centerline_3d.png"),
        img.width() as usize,
        img.height() as usize,
        img.as_raw(),
    )?;
    Ok(())
}

/// The inputs of a run: from the calibration and images, or from two DICOM files.
fn inputs_of(args: &Args) -> CliResult<(Inputs, [GrayImage; 2])> {
    let (Some(a), Some(b)) = (&args.dicom_a, &args.dicom_b) else {
        let need = |p: &Option<PathBuf>, flag: &str| {
            p.clone()
                .ok_or_else(|| cli_err(format!("{flag} is required without --dicom-a")))
        };
        return load_inputs(
            &need(&args.calib, "--calib")?,
            &need(&args.view_a, "--view-a")?,
            &need(&args.view_b, "--view-b")?,
        );
    };
    let pair = load_pair(a, b, args.frame, args.dicom_columns)?;
    if let Some(p) = &args.calib_out {
        pair.calibration.save(p).map_err(cli_err)?;
    }
    if let Some(dir) = &args.frames_out {
        std::fs::create_dir_all(dir)
            .map_err(|e| cli_err(format!("cannot create {}: {e}", dir.display())))?;
        for (img, name) in pair.images.iter().zip(["view_a.png", "view_b.png"]) {
            imageio::write_png_u16(&dir.join(name), img.width, img.height, &img.pixels)?;
        }
    }
    let c = &pair.calibration;
    let inputs = Inputs::new(
        c.to_geometry().map_err(cli_err)?,
        (c.image_width as usize, c.image_height as usize),
        &pair.images[0],
        &pair.images[1],
    )?;
    Ok((inputs, pair.images))
}

/// The centerline with radii estimated from the last run's segmentations (see
/// [`reproj::radii`]).
pub fn with_radii(rec: &HostReconstructor, inputs: &Inputs, recon: &[ReconBranch]) -> Vec<Branch> {
    let cams = [&inputs.geometry.a, &inputs.geometry.b];
    let masks = [&rec.workspace.views[0].mask, &rec.workspace.views[1].mask];
    let mut out = to_centerline(recon);
    for b in &mut out {
        b.radii = reproj::radii(cams, masks, b);
    }
    out
}

/// Per-view re-projection errors of the last run, input pixels (see [`reproj::per_view`]).
pub fn reprojection(
    rec: &HostReconstructor,
    inputs: &Inputs,
    centerline: &[Branch],
) -> [reproj::ReprojStats; 2] {
    let cams = [&inputs.geometry.a, &inputs.geometry.b];
    let skel = [
        &rec.workspace.views[0].skeleton,
        &rec.workspace.views[1].skeleton,
    ];
    reproj::per_view(cams, skel, centerline, inputs.input_px_per_pipeline_px())
}

/// The network segmenters of both views for `choice` (see [`Args::segmenter`]); `None`:
/// vesselness. Without a choice a network that cannot be built is a warning on stderr.
pub fn nets_for(
    choice: Option<SegmenterChoice>,
    model: Option<&Path>,
) -> CliResult<Option<[Box<NetSegmenter>; 2]>> {
    let build = || -> CliResult<[Box<NetSegmenter>; 2]> {
        let p = NetParams::new();
        Ok([net::load(model, p)?, net::load(model, p)?])
    };
    match choice {
        Some(SegmenterChoice::Vesselness) => Ok(None),
        Some(SegmenterChoice::Net) => build().map(Some),
        None => match build() {
            Ok(n) => Ok(Some(n)),
            Err(e) => {
                eprintln!("warning: segmenting with vesselness, the network is unavailable: {e}");
                Ok(None)
            }
        },
    }
}

/// Runs `reconstruct`.
pub fn run(args: &Args) -> CliResult {
    let (inputs, images) = inputs_of(args)?;
    let mut params = params_for(args.method);
    for (name, value) in &args.settings {
        set_match_param(&mut params.matching, name, *value)?;
    }
    let mut rec = HostReconstructor::new(params, args.threads == 2);
    rec.nets = nets_for(args.segmenter, args.model.as_deref())?;
    let report = rec
        .run(&inputs.a, &inputs.b, &inputs.geometry)
        .map_err(|e| cli_err(format!("no centerline: {e}")))?;
    let recon = branches(&rec.output);
    if recon.is_empty() {
        return Err(cli_err("no centerline: nothing matched between the views"));
    }
    let centerline = with_radii(&rec, &inputs, &recon);
    let quality = PointQuality::of(&recon, inputs.input_px_per_pipeline_px());
    export::write_with(&args.out, &centerline, &quality.arrays())?;
    if let Some(t) = &args.timings {
        let text = serde_json::to_string_pretty(&timings_json(&report)).map_err(cli_err)?;
        std::fs::write(t, text)
            .map_err(|e| cli_err(format!("cannot write {}: {e}", t.display())))?;
    }
    if let Some(dir) = &args.overlay {
        write_overlays(dir, &rec, &inputs, &images, &recon, &[])?;
    }
    let n: usize = recon.iter().map(|b| b.points.len()).sum();
    eprintln!(
        "{} branches, {n} points, {:.2} ms",
        recon.len(),
        report.latency_us as f64 / 1000.0
    );
    let [a, b] = reprojection(&rec, &inputs, &centerline);
    eprintln!(
        "re-projection to the skeletons (input px): A mean {:.2} median {:.2} p95 {:.2}, \
         B mean {:.2} median {:.2} p95 {:.2}",
        a.mean_px, a.median_px, a.p95_px, b.mean_px, b.median_px, b.p95_px
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_overrides_the_named_matching_parameter_and_refuses_the_rest() {
        assert_eq!(
            parse_setting(" max_cost = 0.6").unwrap(),
            ("max_cost".to_string(), 0.6)
        );
        assert!(parse_setting("max_cost").is_err());
        assert!(parse_setting("max_cost=low").is_err());
        let mut p = MatchParams::default();
        set_match_param(&mut p, "max_cost", 0.6).unwrap();
        set_match_param(&mut p, "join_px", 12.0).unwrap();
        set_match_param(&mut p, "smooth_radius", 3.0).unwrap();
        let want = MatchParams {
            max_cost: 0.6,
            join_px: 12.0,
            smooth_radius: 3,
            ..MatchParams::default()
        };
        assert_eq!(p, want);
        // A count must be a whole number; an unknown name is an error, not ignored.
        assert!(set_match_param(&mut p, "smooth_radius", 2.5).is_err());
        assert!(set_match_param(&mut p, "min_match_points", -1.0).is_err());
        assert!(set_match_param(&mut p, "max_costs", 0.6).is_err());
        assert_eq!(p, want);
    }
}

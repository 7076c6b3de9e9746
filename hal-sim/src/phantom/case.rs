//! Simulated biplane cases: a vessel tree, a calibrated C-arm, two raw frames and their exact
//! ground truth, generated in-process ([`generate`]) or written as a case folder ([`Case::write`]).
//!
//! ```text
//! DIR/
//!   case.json            {"kind": "coronary", "seed": 7, "size": 256}
//!   calib.json           the calibration contract
//!   view_a.png view_b.png  16-bit raw frames, vessels dark
//!   mask_a.png mask_b.png  8-bit, 255 where the pixel centre's ray crosses contrast in a vessel
//!   gt_centerline.csv    branch,index,x_mm,y_mm,z_mm,radius_mm (points in order along each branch)
//!   gt_proj_a.csv gt_proj_b.csv  branch,index,u_px,v_px,visible (the centerline projected)
//! ```

use super::anatomy::{add_ellipsoid, body_field, distractors, AnatomyParams};
use super::carm::{CArm, CArmParams};
use super::rng::Rng;
use super::tree::{self, Kind, TreeParams, VesselTree};
use super::xray::{expose, DetectorParams, Exposure, RayCaster, Segment};
use crate::recording::{write_png_mask, write_png_u16, RecordingError};
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use vesselnav_core::geometry::{Camera, GeometryError};
use vesselnav_drivers::calib::CalibrationFile;

/// Why a case could not be generated or written.
#[non_exhaustive]
#[derive(Debug)]
pub enum CaseError {
    /// The C-arm parameters give an invalid camera.
    Geometry(GeometryError),
    /// The case's parameters are unusable (the message says which).
    BadParams(String),
    /// A file could not be written.
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// An image or recording could not be written.
    Recording(RecordingError),
}

impl fmt::Display for CaseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Geometry(e) => write!(f, "C-arm geometry: {e}"),
            Self::BadParams(m) => write!(f, "bad case parameters: {m}"),
            Self::Io { path, source } => write!(f, "{}: {source}", path.display()),
            Self::Recording(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for CaseError {}

impl From<RecordingError> for CaseError {
    fn from(e: RecordingError) -> Self {
        Self::Recording(e)
    }
}

impl From<GeometryError> for CaseError {
    fn from(e: GeometryError) -> Self {
        Self::Geometry(e)
    }
}

/// Everything that defines a case. [`CaseParams::new`] gives the defaults of a kind.
#[derive(Debug, Clone, PartialEq)]
pub struct CaseParams {
    /// The kind of tree (and of anatomy around it).
    pub kind: Kind,
    /// The seed of every random choice.
    pub seed: u64,
    /// Image side, pixels (square images; default 256).
    pub size: usize,
    /// The C-arm.
    pub carm: CArmParams,
    /// The random tree generators.
    pub tree: TreeParams,
    /// The anatomy around the vessels.
    pub anatomy: AnatomyParams,
    /// The detector chain.
    pub detector: DetectorParams,
    /// Excess attenuation of contrast-filled blood, per millimetre (defaults: 0.2 for phantom
    /// and coronary, 0.08 for thin).
    pub contrast_mu_per_mm: f64,
    /// Rays per pixel side for anti-aliasing vessels and catheter (default 4: 16 rays a pixel).
    pub supersample: usize,
    /// Per-case spread of contrast attenuation, dose and background amplitude, as patients and
    /// injections differ: each is scaled by a seeded factor in `1 ± variation` (default 0.3; 0
    /// uses the parameters exactly). See [`CaseParams::varied`].
    pub variation: f64,
    /// A tree to draw instead of a random one (kind [`Kind::File`]); the isocentre is moved to
    /// its bounding-box centre, so its coordinates are kept.
    pub custom_tree: Option<VesselTree>,
}

impl CaseParams {
    /// Defaults for `kind`, `seed` and a `size × size` detector.
    pub fn new(kind: Kind, seed: u64, size: usize) -> Self {
        let (anatomy, mu) = match kind {
            Kind::Phantom => (AnatomyParams::tank(), 0.2),
            Kind::Thin => (AnatomyParams::small_animal(), 0.08),
            Kind::Coronary | Kind::File => (AnatomyParams::default(), 0.2),
        };
        Self {
            kind,
            seed,
            size,
            carm: CArmParams::default(),
            tree: TreeParams::default(),
            anatomy,
            detector: DetectorParams::default(),
            contrast_mu_per_mm: mu,
            supersample: 4,
            variation: 0.3,
            custom_tree: None,
        }
    }

    /// These parameters with the per-case variation applied: contrast attenuation, dose and
    /// background amplitude each scaled by a seeded factor in `1 ± variation`.
    pub fn varied(&self) -> Self {
        let mut p = self.clone();
        let v = self.variation.clamp(0.0, 0.9);
        if v > 0.0 {
            let mut r = Rng::stream(self.seed, STREAM_VARIATION);
            p.contrast_mu_per_mm *= 1.0 + v * r.range(-1.0, 1.0);
            p.detector.photons_per_px *= 1.0 + v * r.range(-1.0, 1.0);
            p.anatomy.blob_amplitude *= 1.0 + v * r.range(-1.0, 1.0);
            p.anatomy.texture = p
                .anatomy
                .texture
                .map(|t| t * (1.0 + v * r.range(-1.0, 1.0)));
        }
        p.variation = 0.0;
        p
    }
}

/// One point of a centerline projected into a view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProjectedPoint {
    /// Branch index.
    pub branch: usize,
    /// Point index along the branch.
    pub index: usize,
    /// Column, pixels.
    pub u: f64,
    /// Row, pixels.
    pub v: f64,
    /// Inside the image, in front of the source and filled with contrast.
    pub visible: bool,
}

/// Both views of one exposure.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Raw frames of planes A and B, row-major 16-bit.
    pub views: [Vec<u16>; 2],
    /// Ground-truth masks of planes A and B (`true` = the pixel centre's ray crosses contrast).
    pub masks: [Vec<bool>; 2],
}

/// The static part of a case: geometry, anatomy and per-view settings, reused by every frame.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The parameters it was built from, with the per-case variation applied.
    pub params: CaseParams,
    /// The calibrated C-arm.
    pub carm: CArm,
    /// Bones (drawn without supersampling: they are wide and soft).
    bones: Vec<Segment>,
    /// The catheter.
    catheter: Vec<Segment>,
    /// Per-view low-frequency body fields.
    fields: [Vec<f32>; 2],
    /// Per-view gains.
    pub gains: [f64; 2],
}

/// Stream ids of the seeded generators, so each random choice has its own stream.
const STREAM_TREE: u64 = 1;
/// Relative sizes of the nested ellipsoids that draw the heart shadow.
const HEART_SHELLS: [f64; 3] = [0.85, 1.0, 1.15];
const STREAM_ANATOMY: u64 = 2;
const STREAM_FIELD: u64 = 10;
const STREAM_GAIN: u64 = 20;
const STREAM_NOISE: u64 = 1000;
const STREAM_VARIATION: u64 = 30;

/// The tree of a case: the custom one, or a random one of its kind, centred on the origin; and
/// the centre of the heart it lies on.
pub fn make_tree(p: &CaseParams) -> Result<(VesselTree, Vector3<f64>), CaseError> {
    let mut rng = Rng::stream(p.seed, STREAM_TREE);
    let mut t = match (p.kind, &p.custom_tree) {
        (_, Some(t)) => {
            // File trees are often sampled coarsely: split their segments to the GT spacing.
            let mut t = t.clone();
            t.resample(p.tree.step_mm);
            let c = t.bbox_centre();
            return Ok((t, c));
        }
        (Kind::Phantom, None) => tree::phantom(&mut rng, &p.tree),
        (Kind::Coronary, None) => tree::coronary(&mut rng, &p.tree),
        (Kind::Thin, None) => tree::thin(&mut rng, &p.tree, p.carm.mm_per_px_at_iso(256)),
        (Kind::File, None) => {
            return Err(CaseError::BadParams(
                "kind `file` needs a tree (--tree FILE.vtk)".into(),
            ))
        }
    };
    let c = t.bbox_centre();
    t.translate(-c);
    Ok((t, -c))
}

impl Scene {
    /// Builds the static scene for `p` around `tree`, whose heart is centred at `heart`.
    pub fn new(p: &CaseParams, tree: &VesselTree, heart: Vector3<f64>) -> Result<Self, CaseError> {
        let varied = p.varied();
        let p = &varied;
        if p.size < 16 || p.size > 4096 {
            return Err(CaseError::BadParams(format!(
                "size {} outside 16..=4096",
                p.size
            )));
        }
        if tree.point_count() == 0 {
            return Err(CaseError::BadParams("the vessel tree has no points".into()));
        }
        let mut carm_p = p.carm;
        if p.custom_tree.is_some() {
            let c = tree.bbox_centre();
            for (o, ci) in carm_p.iso_offset_mm.iter_mut().zip(c.iter()) {
                *o += ci;
            }
        }
        let carm = carm_p.build(p.size)?;
        let root = tree.branches[0].points[0];
        let mut rng = Rng::stream(p.seed, STREAM_ANATOMY);
        let iso = Vector3::from(carm_p.iso_offset_mm);
        let mut d = distractors(&mut rng, root - iso, p.contrast_mu_per_mm, &p.anatomy);
        for s in d.bones.iter_mut().chain(d.catheter.iter_mut()) {
            s.p0 += iso;
            s.p1 += iso;
        }
        let (bones, catheter) = (d.bones, d.catheter);
        let semi = Vector3::from(p.tree.heart_semi_axes_mm) * p.anatomy.heart_scale;
        let fields = [0, 1].map(|v| {
            let mut rng = Rng::stream(p.seed, STREAM_FIELD + v as u64);
            let mut f = body_field(&mut rng, p.size, p.size, &p.anatomy);
            if p.anatomy.heart_mu > 0.0 {
                let rc = RayCaster::new(&carm.cameras[v], p.size, p.size);
                // Nested shells soften the shadow's edge: the heart's outline blends into
                // pericardial fat rather than ending at a sharp surface.
                let mu = p.anatomy.heart_mu / HEART_SHELLS.len() as f64;
                for s in HEART_SHELLS {
                    add_ellipsoid(&rc, (p.size, p.size), heart, semi * s, mu, &mut f);
                }
            }
            f
        });
        let mut g = Rng::stream(p.seed, STREAM_GAIN);
        let [lo, hi] = p.detector.gain_range;
        let gains = [g.range(lo, hi), g.range(lo, hi)];
        Ok(Self {
            params: p.clone(),
            carm,
            bones,
            catheter,
            fields,
            gains,
        })
    }

    /// Vessel segments of `tree`, with each point's contrast concentration (0 to 1; `None` = all
    /// filled). Segments whose concentration is below one half are returned second: they
    /// attenuate but are not in the mask.
    fn vessel_segments(
        &self,
        tree: &VesselTree,
        conc: Option<&[Vec<f64>]>,
    ) -> (Vec<Segment>, Vec<Segment>) {
        let mu = self.params.contrast_mu_per_mm;
        let (mut filled, mut faint) = (Vec::new(), Vec::new());
        for (bi, b) in tree.branches.iter().enumerate() {
            for i in 1..b.points.len() {
                let c = conc.map_or(1.0, |c| 0.5 * (c[bi][i - 1] + c[bi][i]));
                if c <= 0.0 {
                    continue;
                }
                let s = Segment {
                    p0: b.points[i - 1],
                    p1: b.points[i],
                    radius: 0.5 * (b.radii[i - 1] + b.radii[i]),
                    mu: mu * c,
                };
                if c >= 0.5 {
                    filled.push(s);
                } else {
                    faint.push(s);
                }
            }
        }
        (filled, faint)
    }

    /// Renders both views of `tree` with contrast concentration `conc` per point (0 to 1; `None`
    /// = all filled; points below one half attenuate but are not in the masks), noise from stream
    /// `frame`, and every view's gain multiplied by `gain_factor`.
    pub fn render(
        &self,
        tree: &VesselTree,
        conc: Option<&[Vec<f64>]>,
        frame: u64,
        gain_factor: f64,
    ) -> Frame {
        let p = &self.params;
        let n = p.size * p.size;
        let (filled, faint) = self.vessel_segments(tree, conc);
        let mut views: [Vec<u16>; 2] = [Vec::new(), Vec::new()];
        let mut masks = [vec![false; n], vec![false; n]];
        for v in 0..2 {
            let rc = RayCaster::new(&self.carm.cameras[v], p.size, p.size);
            let mut li = self.fields[v].clone();
            rc.accumulate(&self.bones, 1, &mut li, None);
            rc.accumulate(&self.catheter, p.supersample, &mut li, None);
            rc.accumulate(&faint, p.supersample, &mut li, None);
            rc.accumulate(&filled, p.supersample, &mut li, Some(&mut masks[v]));
            let pitch = p.carm.pixel_pitch_mm(p.size);
            let side = 256.0 / p.size as f64;
            let x = Exposure {
                pitch_mm: pitch,
                size_scale: side * side,
                gain: self.gains[v] * gain_factor,
            };
            let mut rng = Rng::stream(p.seed, STREAM_NOISE + 2 * frame + v as u64);
            views[v] = expose(&li, (p.size, p.size), &p.detector, &x, &mut rng);
        }
        Frame { views, masks }
    }
}

/// A generated case: tree, geometry, frames and ground truth.
#[derive(Debug, Clone)]
pub struct Case {
    /// The static scene (parameters, C-arm, anatomy).
    pub scene: Scene,
    /// The vessel tree, the exact ground truth (world millimetres).
    pub tree: VesselTree,
    /// The two views and their masks.
    pub frame: Frame,
}

/// Generates the case `p` describes: a full contrast fill at rest.
pub fn generate(p: &CaseParams) -> Result<Case, CaseError> {
    let (tree, heart) = make_tree(p)?;
    let scene = Scene::new(p, &tree, heart)?;
    let frame = scene.render(&tree, None, 0, 1.0);
    Ok(Case { scene, tree, frame })
}

/// Projects every centerline point of `tree` into `cam`; a point is visible when it projects
/// inside the `w × h` image and its contrast (if given) is at least one half.
pub fn project_tree(
    tree: &VesselTree,
    cam: &Camera,
    (w, h): (usize, usize),
    conc: Option<&[Vec<f64>]>,
) -> Vec<ProjectedPoint> {
    let mut out = Vec::with_capacity(tree.point_count());
    for (bi, b) in tree.branches.iter().enumerate() {
        for (i, p) in b.points.iter().enumerate() {
            let filled = conc.is_none_or(|c| c[bi][i] >= 0.5);
            let (u, v, ok) = match cam.project(&Point3::from(*p)) {
                Ok(q) => (q.x, q.y, true),
                Err(_) => (f64::NAN, f64::NAN, false),
            };
            let inside = ok && u >= -0.5 && v >= -0.5 && u < w as f64 - 0.5 && v < h as f64 - 0.5;
            out.push(ProjectedPoint {
                branch: bi,
                index: i,
                u,
                v,
                visible: inside && filled,
            });
        }
    }
    out
}

/// `case.json`: what a case folder was generated from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaseInfo {
    /// Tree kind.
    pub kind: Kind,
    /// Seed.
    pub seed: u64,
    /// Image side, pixels.
    pub size: usize,
}

/// The ground-truth centerline as CSV: `branch,index,x_mm,y_mm,z_mm,radius_mm`.
pub fn centerline_csv(tree: &VesselTree) -> String {
    let mut s = String::from("branch,index,x_mm,y_mm,z_mm,radius_mm\n");
    for (bi, b) in tree.branches.iter().enumerate() {
        for (i, (p, r)) in b.points.iter().zip(&b.radii).enumerate() {
            let _ = writeln!(s, "{bi},{i},{:.4},{:.4},{:.4},{:.4}", p.x, p.y, p.z, r);
        }
    }
    s
}

/// Projected centerline as CSV: `branch,index,u_px,v_px,visible` (visible 1 or 0).
pub fn projection_csv(points: &[ProjectedPoint]) -> String {
    let mut s = String::from("branch,index,u_px,v_px,visible\n");
    for p in points {
        let _ = writeln!(
            s,
            "{},{},{:.4},{:.4},{}",
            p.branch,
            p.index,
            p.u,
            p.v,
            u8::from(p.visible)
        );
    }
    s
}

pub(crate) fn write_text(path: &Path, text: &str) -> Result<(), CaseError> {
    std::fs::write(path, text).map_err(|e| CaseError::Io {
        path: path.to_path_buf(),
        source: e,
    })
}

impl Case {
    /// The calibration of both views.
    pub fn calibration(&self) -> &CalibrationFile {
        &self.scene.carm.calibration
    }

    /// The cameras of planes A and B.
    pub fn cameras(&self) -> &[Camera; 2] {
        &self.scene.carm.cameras
    }

    /// Image side, pixels.
    pub fn size(&self) -> usize {
        self.scene.params.size
    }

    /// The centerline projected into both views with the case's own calibration.
    pub fn projections(&self) -> [Vec<ProjectedPoint>; 2] {
        let s = (self.size(), self.size());
        [0, 1].map(|v| project_tree(&self.tree, &self.cameras()[v], s, None))
    }

    /// Writes the case folder (see the module documentation), creating `dir` if needed.
    pub fn write(&self, dir: impl AsRef<Path>) -> Result<(), CaseError> {
        let dir = dir.as_ref();
        std::fs::create_dir_all(dir).map_err(|e| CaseError::Io {
            path: dir.to_path_buf(),
            source: e,
        })?;
        let p = &self.scene.params;
        let info = CaseInfo {
            kind: p.kind,
            seed: p.seed,
            size: p.size,
        };
        let json =
            serde_json::to_string_pretty(&info).map_err(|e| CaseError::BadParams(e.to_string()))?;
        write_text(&dir.join("case.json"), &json)?;
        write_text(&dir.join("calib.json"), &self.calibration().to_json())?;
        let n = self.size() as u32;
        for (v, name) in ["a", "b"].iter().enumerate() {
            write_png_u16(
                &dir.join(format!("view_{name}.png")),
                n,
                n,
                &self.frame.views[v],
            )?;
            write_png_mask(
                &dir.join(format!("mask_{name}.png")),
                n,
                n,
                &self.frame.masks[v],
            )?;
        }
        write_text(&dir.join("gt_centerline.csv"), &centerline_csv(&self.tree))?;
        let proj = self.projections();
        write_text(&dir.join("gt_proj_a.csv"), &projection_csv(&proj[0]))?;
        write_text(&dir.join("gt_proj_b.csv"), &projection_csv(&proj[1]))?;
        Ok(())
    }
}

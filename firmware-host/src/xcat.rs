//! The XCAT digital-phantom oracle of Vukicevic et al. (Sci Rep 8:1711, 2018): 19 views of one
//! vessel segment with 3×4 projection matrices, the 100-point 3D centerline and its exact 2D
//! projections. Triangulating the 2D points of a pair of views must give back the centerline.
//!
//! Layout (folder `XCAT XRA projections` of the data set):
//! - `centerlines/frame{N}_projMat.txt`: `P` (3 rows of 4), world millimetres to homogeneous
//!   **detector millimetres**: `K = [[1194, 0, 0], [0, 1194, 0], [0, 0, 1]]` up to rotation, the
//!   focal length being the source-to-detector distance (1194 mm) and the principal point the
//!   detector centre (0, 0).
//! - `centerlines/frame{N}_2d.txt`: 100 rows `u v`, detector millimetres (`P·[X; 1]`, 8 decimals).
//! - `centerlines/frame{N}_3d.txt`: 100 rows `x y z`, world millimetres (identical in every frame).
//! - `projections/Params{N}.txt`: detector size (960 × 960 pixels) and spacing (0.184 mm).
//!
//! # Units
//! Triangulation is exact in either unit as long as `P` and the points use the same one; the
//! contract's cameras are in pixels, so [`Units::Pixels`] maps detector millimetres to pixels by
//! `u_px = u_mm / spacing_x + (width − 1)/2`, `v_px = v_mm / spacing_y + (height − 1)/2` (pixel
//! centres at integers, the principal point at the detector centre), applied to both `P` and the
//! points. Checked against `proj{N}.jpg`: the centerline's `v` range (±84.28 mm) falls on rows
//! 21.5–937.5, where the dark vessel spans rows 22–937. The direction of each axis (whether `v`
//! grows down the rows) cannot be told from this symmetric, straight segment; it does not change
//! the 3D result. The "X-ray source in 3D" lines of the `Params` files are the same in all 19
//! files and disagree with the `P` matrices; they are not used.

use nalgebra::{Matrix3, Matrix3x4, Point2, Point3};
use std::path::{Path, PathBuf};
use vesselnav_core::epipolar::central_ray_angle;
use vesselnav_core::geometry::{Camera, GeometryError};
use vesselnav_core::projection::camera_from_projection;
use vesselnav_core::triangulate::{triangulate, TriangulationMethod};

/// The oracle's folder below the real-data root (`../shared/data/real` from the repository root).
pub const SUBDIR: &str = "vukicevic_xray_angio/Dataset II   - digital phantom/\
XCAT digital phantom (cross sections assessment)/XCAT XRA projections";
/// The real-data root, relative to the repository root.
pub const REAL_DATA: &str = "../shared/data/real";
/// Environment variable that replaces [`REAL_DATA`] (an absolute path to the real-data root).
pub const REAL_DATA_ENV: &str = "VESSELNAV_REAL_DATA";
/// Number of views of the oracle.
pub const VIEWS: usize = 19;
/// Number of centerline points.
pub const POINTS: usize = 100;

/// The oracle's folder for a repository root: `$VESSELNAV_REAL_DATA/<SUBDIR>` if that variable is
/// set, else `<repo_root>/../shared/data/real/<SUBDIR>`.
pub fn default_dir(repo_root: &Path) -> PathBuf {
    match std::env::var_os(REAL_DATA_ENV) {
        Some(root) => PathBuf::from(root).join(SUBDIR),
        None => repo_root.join(REAL_DATA).join(SUBDIR),
    }
}

/// The detector of one view (from `Params{N}.txt`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detector {
    /// Columns and rows, pixels.
    pub size_px: [u32; 2],
    /// Pixel spacing along columns (x) and rows (y), millimetres.
    pub spacing_mm: [f64; 2],
    /// Source-to-detector distance, millimetres.
    pub sid_mm: f64,
    /// Source-to-isocentre distance, millimetres.
    pub sod_mm: f64,
}

impl Detector {
    /// The affine map from detector millimetres to pixels (see the module documentation).
    pub fn mm_to_px(&self) -> Matrix3<f64> {
        let [w, h] = self.size_px.map(f64::from);
        Matrix3::new(
            1.0 / self.spacing_mm[0],
            0.0,
            0.5 * (w - 1.0),
            0.0,
            1.0 / self.spacing_mm[1],
            0.5 * (h - 1.0),
            0.0,
            0.0,
            1.0,
        )
    }
}

/// One view of the oracle.
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    /// Frame number, 1–19.
    pub frame: usize,
    /// Projection matrix to detector millimetres.
    pub p_mm: Matrix3x4<f64>,
    /// The centerline's projections, detector millimetres.
    pub points_mm: Vec<Point2<f64>>,
    /// The detector, when `Params{N}.txt` is present.
    pub detector: Option<Detector>,
}

/// Image units of a triangulation run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Units {
    /// Detector millimetres, as in the files.
    DetectorMm,
    /// Detector pixels (the calibration contract's unit).
    Pixels,
}

impl View {
    fn to_units(&self, units: Units) -> Result<Matrix3<f64>, String> {
        match units {
            Units::DetectorMm => Ok(Matrix3::identity()),
            Units::Pixels => self
                .detector
                .map(|d| d.mm_to_px())
                .ok_or_else(|| format!("frame {}: no Params file, no pixel size", self.frame)),
        }
    }

    /// The projection matrix in `units`.
    pub fn projection(&self, units: Units) -> Result<Matrix3x4<f64>, String> {
        Ok(self.to_units(units)? * self.p_mm)
    }

    /// The camera (decomposed from the projection matrix by RQ) in `units`.
    pub fn camera(&self, units: Units) -> Result<Camera, String> {
        camera_from_projection(&self.projection(units)?)
            .map_err(|e| format!("frame {}: P: {e}", self.frame))
    }

    /// The centerline's projections in `units`.
    pub fn points(&self, units: Units) -> Result<Vec<Point2<f64>>, String> {
        let a = self.to_units(units)?;
        Ok(self
            .points_mm
            .iter()
            .map(|p| Point2::from_homogeneous(a * p.to_homogeneous()).unwrap_or(*p))
            .collect())
    }
}

/// The whole oracle.
#[derive(Debug, Clone, PartialEq)]
pub struct Oracle {
    /// The views, frames 1 to 19 in order.
    pub views: Vec<View>,
    /// The 3D centerline, world millimetres.
    pub centerline: Vec<Point3<f64>>,
}

fn read_table<const N: usize>(path: &Path, rows: usize) -> Result<Vec<[f64; N]>, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let mut out = Vec::with_capacity(rows);
    for (i, line) in text.lines().filter(|l| !l.trim().is_empty()).enumerate() {
        let vals: Vec<f64> = line
            .split_whitespace()
            .map(str::parse)
            .collect::<Result<_, _>>()
            .map_err(|e| format!("{} line {}: {e}", path.display(), i + 1))?;
        let row: [f64; N] = vals.try_into().map_err(|v: Vec<f64>| {
            format!(
                "{} line {}: {} numbers, expected {N}",
                path.display(),
                i + 1,
                v.len()
            )
        })?;
        if !row.iter().all(|v| v.is_finite()) {
            return Err(format!(
                "{} line {}: non-finite value",
                path.display(),
                i + 1
            ));
        }
        out.push(row);
    }
    if out.len() != rows {
        return Err(format!(
            "{}: {} rows, expected {rows}",
            path.display(),
            out.len()
        ));
    }
    Ok(out)
}

/// Reads `Params{N}.txt` (label lines, each followed by its value line).
fn read_detector(path: &Path) -> Result<Detector, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let lines: Vec<&str> = text.lines().map(str::trim).collect();
    let value = |label: &str| -> Result<f64, String> {
        let i = lines
            .iter()
            .position(|l| l.starts_with(label))
            .ok_or_else(|| format!("{}: no {label:?}", path.display()))?;
        lines
            .get(i + 1)
            .and_then(|l| l.split_whitespace().next())
            .and_then(|v| v.parse::<f64>().ok())
            .filter(|v| v.is_finite() && *v > 0.0)
            .ok_or_else(|| format!("{}: bad value for {label:?}", path.display()))
    };
    let px = |label: &str| -> Result<u32, String> {
        let v = value(label)?;
        if v.fract() == 0.0 && v <= f64::from(u32::MAX) {
            Ok(v as u32)
        } else {
            Err(format!(
                "{}: {label:?} is not a pixel count",
                path.display()
            ))
        }
    };
    Ok(Detector {
        size_px: [px("Number of pixels in X")?, px("Number of pixels in Y")?],
        spacing_mm: [value("Spacing in X (mm)")?, value("Spacing in Y (mm)")?],
        sid_mm: value("Source to detector distance (mm)")?,
        sod_mm: value("Source to isocenter distance (mm)")?,
    })
}

impl Oracle {
    /// Reads the oracle from its folder (`XCAT XRA projections`). The 3D centerline must be the
    /// same in every frame's file.
    pub fn load(dir: &Path) -> Result<Self, String> {
        let cl = dir.join("centerlines");
        let mut views = Vec::with_capacity(VIEWS);
        let mut centerline: Option<Vec<[f64; 3]>> = None;
        for frame in 1..=VIEWS {
            let p = read_table::<4>(&cl.join(format!("frame{frame}_projMat.txt")), 3)?;
            let pts = read_table::<2>(&cl.join(format!("frame{frame}_2d.txt")), POINTS)?;
            let x3 = read_table::<3>(&cl.join(format!("frame{frame}_3d.txt")), POINTS)?;
            match &centerline {
                None => centerline = Some(x3),
                Some(c) if *c != x3 => {
                    return Err(format!("frame {frame}: 3D centerline differs from frame 1"))
                }
                Some(_) => {}
            }
            let params = dir.join("projections").join(format!("Params{frame}.txt"));
            let detector = if params.exists() {
                Some(read_detector(&params)?)
            } else {
                None
            };
            views.push(View {
                frame,
                p_mm: Matrix3x4::from_fn(|i, j| p[i][j]),
                points_mm: pts.iter().map(|r| Point2::new(r[0], r[1])).collect(),
                detector,
            });
        }
        let centerline = centerline
            .unwrap_or_default()
            .iter()
            .map(|r| Point3::new(r[0], r[1], r[2]))
            .collect();
        Ok(Self { views, centerline })
    }
}

/// Errors of one method on one pair of views.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MethodErrors {
    /// Points triangulated (the others failed with [`MethodErrors::first_failure`]).
    pub ok: usize,
    /// Mean 3D distance to the centerline, millimetres (NaN when no point succeeded).
    pub mean_mm: f64,
    /// Largest 3D distance to the centerline, millimetres.
    pub max_mm: f64,
    /// Largest re-projection error in either view, in the run's image units.
    pub max_reproj: f64,
    /// The first error, if any point failed.
    pub first_failure: Option<GeometryError>,
}

/// The errors of all methods on one pair of views.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairErrors {
    /// Frame numbers of views A and B.
    pub frames: [usize; 2],
    /// Angle between the central rays, degrees.
    pub angle_deg: f64,
    /// DLT, midpoint and paper A's similar triangles, in that order (see [`METHODS`]).
    pub methods: [MethodErrors; 3],
}

/// The methods compared, in the order of [`PairErrors::methods`].
pub const METHODS: [(TriangulationMethod, &str); 3] = [
    (TriangulationMethod::Dlt, "DLT"),
    (TriangulationMethod::Midpoint, "midpoint"),
    (
        TriangulationMethod::SimilarTriangles,
        "similar triangles (paper A eq. 12-13)",
    ),
];

/// Triangulates every centerline point from views `i` and `j` (indices into `oracle.views`).
pub fn evaluate_pair(
    oracle: &Oracle,
    i: usize,
    j: usize,
    units: Units,
) -> Result<PairErrors, String> {
    let (va, vb) = (&oracle.views[i], &oracle.views[j]);
    let (a, b) = (va.camera(units)?, vb.camera(units)?);
    let (pa, pb) = (va.points(units)?, vb.points(units)?);
    let methods = METHODS.map(|(method, _)| {
        let mut e = MethodErrors {
            ok: 0,
            mean_mm: 0.0,
            max_mm: 0.0,
            max_reproj: 0.0,
            first_failure: None,
        };
        for ((x, qa), qb) in oracle.centerline.iter().zip(&pa).zip(&pb) {
            match triangulate(method, &a, &b, qa, qb) {
                Ok(t) => {
                    let d = (t.point - x).norm();
                    e.ok += 1;
                    e.mean_mm += d;
                    e.max_mm = e.max_mm.max(d);
                    e.max_reproj = e.max_reproj.max(t.reproj_px[0]).max(t.reproj_px[1]);
                }
                Err(err) => {
                    e.first_failure.get_or_insert(err);
                }
            }
        }
        e.mean_mm = if e.ok > 0 {
            e.mean_mm / e.ok as f64
        } else {
            f64::NAN
        };
        e
    });
    Ok(PairErrors {
        frames: [va.frame, vb.frame],
        angle_deg: central_ray_angle(&a, &b).to_degrees(),
        methods,
    })
}

/// [`evaluate_pair`] for every pair `i < j` of views, in order.
pub fn evaluate_all(oracle: &Oracle, units: Units) -> Result<Vec<PairErrors>, String> {
    let n = oracle.views.len();
    let mut out = Vec::with_capacity(n * n.saturating_sub(1) / 2);
    for i in 0..n {
        for j in i + 1..n {
            out.push(evaluate_pair(oracle, i, j, units)?);
        }
    }
    Ok(out)
}

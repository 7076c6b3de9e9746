//! Centerline files that clinical tools open, chosen by the extension of the output path:
//!
//! | extension | format | opened by |
//! |---|---|---|
//! | `.csv` (and anything else) | the contract CSV `branch,index,x_mm,y_mm,z_mm` | everything |
//! | `.vtk` | legacy ASCII VTK polydata: one polyline per branch | ParaView, 3D Slicer, VMTK |
//! | `.vtp` | VTK XML polydata (ASCII arrays) | ParaView, 3D Slicer |
//! | `.mrk.json` | 3D Slicer markups: one `Curve` per branch | 3D Slicer |
//! | `.ply` | ASCII PLY point cloud (vertices only) | MeshLab, CloudCompare, ParaView |
//!
//! Coordinates are millimetres in the world frame of the calibration (for DICOM input the DICOM
//! patient frame, LPS, which is what the markups file declares). Radii, where known, go to a
//! point array `Radius` (VTK), a `Radius` measurement with one value per control point
//! (markups) and a vertex property `radius` (PLY); the branch index goes to a cell array
//! `BranchId` (VTK) and a vertex property `branch` (PLY). Further per-point values
//! ([`PointArray`]: `vesselnav reconstruct` writes each point's re-projection error and
//! confidence) go beside the radii the same way: point arrays (VTK), measurements (markups) and
//! vertex properties (PLY). The CSV stays exactly the contract's.

use crate::centerline::{self, Branch};
use crate::error::{cli_err, CliResult};
use std::fmt::Write as _;
use std::path::Path;

/// The markups schema the `.mrk.json` files declare.
pub const MARKUPS_SCHEMA: &str = "https://raw.githubusercontent.com/slicer/slicer/master/Modules/Loadable/Markups/Resources/Schema/markups-schema-v1.0.3.json#";

/// A centerline file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Contract CSV.
    Csv,
    /// Legacy VTK polydata.
    Vtk,
    /// VTK XML polydata.
    Vtp,
    /// 3D Slicer markups curves.
    Markups,
    /// PLY point cloud.
    Ply,
}

impl Format {
    /// The format for a path's extension (case-insensitive); CSV for any other.
    pub fn from_path(path: &Path) -> Self {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        if name.ends_with(".mrk.json") {
            Self::Markups
        } else if name.ends_with(".vtk") {
            Self::Vtk
        } else if name.ends_with(".vtp") {
            Self::Vtp
        } else if name.ends_with(".ply") {
            Self::Ply
        } else {
            Self::Csv
        }
    }
}

/// Values of every point, written beside the coordinates by the formats that carry point data
/// (not the CSV). An array whose shape does not match the branches' is not written.
#[derive(Debug, Clone, Copy)]
pub struct PointArray<'a> {
    /// Name of the VTK array and of the markups measurement (for example `Confidence`).
    pub name: &'static str,
    /// Name of the PLY vertex property (for example `confidence`).
    pub ply_name: &'static str,
    /// Units of the markups measurement (`px`, or empty).
    pub units: &'static str,
    /// Description of the markups measurement.
    pub description: &'static str,
    /// One value per point of each branch, the branches in order.
    pub values: &'a [Vec<f64>],
}

impl PointArray<'_> {
    fn fits(&self, branches: &[Branch]) -> bool {
        self.values.len() == branches.len()
            && self
                .values
                .iter()
                .zip(branches)
                .all(|(v, b)| v.len() == b.points.len())
    }

    fn flat(&self) -> impl Iterator<Item = f64> + '_ {
        self.values.iter().flatten().copied()
    }
}

/// Each branch's radii where every point has a finite one (see [`has_radii`]), else none: the
/// values of the `Radius` array.
fn radii_of(branches: &[Branch]) -> Vec<Vec<f64>> {
    if has_radii(branches) {
        branches.iter().map(|b| b.radii.clone()).collect()
    } else {
        Vec::new()
    }
}

/// The point arrays a format writes: the radii first (`radii`, from [`radii_of`]; none when it
/// is empty), then those of `arrays` that fit `branches` (one value per point).
fn point_data<'a>(
    branches: &[Branch],
    radii: &'a [Vec<f64>],
    arrays: &[PointArray<'a>],
) -> Vec<PointArray<'a>> {
    let radius = PointArray {
        name: "Radius",
        ply_name: "radius",
        units: "mm",
        description: "lumen radius at each control point",
        values: radii,
    };
    (!radii.is_empty())
        .then_some(radius)
        .into_iter()
        .chain(arrays.iter().copied().filter(|a| a.fits(branches)))
        .collect()
}

/// A value of a text point array: fixed six decimals; NaN and infinities as VTK and PLY readers
/// parse them.
fn number(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.6}")
    } else if v.is_nan() {
        "nan".into()
    } else if v > 0.0 {
        "inf".into()
    } else {
        "-inf".into()
    }
}

fn has_radii(branches: &[Branch]) -> bool {
    !branches.is_empty()
        && branches
            .iter()
            .all(|b| b.radii.len() == b.points.len() && b.radii.iter().all(|r| r.is_finite()))
}

/// The file text of `branches` in `format`.
pub fn to_text(branches: &[Branch], format: Format) -> String {
    to_text_with(branches, &[], format)
}

/// The file text of `branches` and their point arrays in `format` (the CSV has none).
pub fn to_text_with(branches: &[Branch], arrays: &[PointArray<'_>], format: Format) -> String {
    match format {
        Format::Csv => centerline::to_csv(branches),
        Format::Vtk => to_vtk_with(branches, arrays),
        Format::Vtp => to_vtp_with(branches, arrays),
        Format::Markups => to_markups_with(branches, arrays),
        Format::Ply => to_ply_with(branches, arrays),
    }
}

/// Writes `branches` to `path` in the format its extension names.
pub fn write(path: &Path, branches: &[Branch]) -> CliResult {
    write_with(path, branches, &[])
}

/// Writes `branches` and their point arrays to `path` in the format its extension names.
pub fn write_with(path: &Path, branches: &[Branch], arrays: &[PointArray<'_>]) -> CliResult {
    let text = to_text_with(branches, arrays, Format::from_path(path));
    std::fs::write(path, text).map_err(|e| cli_err(format!("cannot write {}: {e}", path.display())))
}

fn point_count(branches: &[Branch]) -> usize {
    branches.iter().map(|b| b.points.len()).sum()
}

/// Legacy ASCII VTK polydata.
pub fn to_vtk(branches: &[Branch]) -> String {
    to_vtk_with(branches, &[])
}

/// Legacy ASCII VTK polydata with point arrays.
pub fn to_vtk_with(branches: &[Branch], arrays: &[PointArray<'_>]) -> String {
    let radii = radii_of(branches);
    let arrays = point_data(branches, &radii, arrays);
    let n = point_count(branches);
    let mut s = String::from(
        "# vtk DataFile Version 3.0\nVesselNav centerline (mm)\nASCII\nDATASET POLYDATA\n",
    );
    let _ = writeln!(s, "POINTS {n} double");
    for p in branches.iter().flat_map(|b| &b.points) {
        let _ = writeln!(s, "{:.6} {:.6} {:.6}", p[0], p[1], p[2]);
    }
    let lines: Vec<&Branch> = branches.iter().filter(|b| !b.points.is_empty()).collect();
    let _ = writeln!(s, "LINES {} {}", lines.len(), lines.len() + n);
    let mut first = 0;
    for b in branches {
        if b.points.is_empty() {
            continue;
        }
        let ids: Vec<String> = (first..first + b.points.len())
            .map(|i| i.to_string())
            .collect();
        let _ = writeln!(s, "{} {}", b.points.len(), ids.join(" "));
        first += b.points.len();
    }
    let _ = writeln!(
        s,
        "CELL_DATA {}\nSCALARS BranchId int 1\nLOOKUP_TABLE default",
        lines.len()
    );
    for (i, b) in branches.iter().enumerate() {
        if !b.points.is_empty() {
            let _ = writeln!(s, "{i}");
        }
    }
    if !arrays.is_empty() {
        let _ = writeln!(s, "POINT_DATA {n}");
    }
    for a in &arrays {
        let _ = writeln!(s, "SCALARS {} double 1\nLOOKUP_TABLE default", a.name);
        for v in a.flat() {
            let _ = writeln!(s, "{}", number(v));
        }
    }
    s
}

fn data_array(s: &mut String, ty: &str, name: &str, comps: usize, values: &[String]) {
    let _ = writeln!(
        s,
        "        <DataArray type=\"{ty}\" Name=\"{name}\" NumberOfComponents=\"{comps}\" format=\"ascii\">"
    );
    for chunk in values.chunks(comps.max(1) * 4) {
        let _ = writeln!(s, "          {}", chunk.join(" "));
    }
    s.push_str("        </DataArray>\n");
}

/// VTK XML polydata with ASCII arrays.
pub fn to_vtp(branches: &[Branch]) -> String {
    to_vtp_with(branches, &[])
}

/// VTK XML polydata with ASCII arrays, and point arrays.
pub fn to_vtp_with(branches: &[Branch], arrays: &[PointArray<'_>]) -> String {
    let radii = radii_of(branches);
    let arrays = point_data(branches, &radii, arrays);
    let n = point_count(branches);
    let lines: Vec<(usize, &Branch)> = branches
        .iter()
        .enumerate()
        .filter(|(_, b)| !b.points.is_empty())
        .collect();
    let mut s = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"0.1\" byte_order=\"LittleEndian\">\n  <PolyData>\n",
    );
    let _ = writeln!(
        s,
        "    <Piece NumberOfPoints=\"{n}\" NumberOfVerts=\"0\" NumberOfLines=\"{}\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">",
        lines.len()
    );
    if let Some(first) = arrays.first() {
        let _ = writeln!(s, "      <PointData Scalars=\"{}\">", first.name);
        for a in &arrays {
            let v: Vec<String> = a.flat().map(number).collect();
            data_array(&mut s, "Float64", a.name, 1, &v);
        }
        s.push_str("      </PointData>\n");
    }
    s.push_str("      <CellData Scalars=\"BranchId\">\n");
    let ids: Vec<String> = lines.iter().map(|(i, _)| i.to_string()).collect();
    data_array(&mut s, "Int32", "BranchId", 1, &ids);
    s.push_str("      </CellData>\n      <Points>\n");
    let xyz: Vec<String> = branches
        .iter()
        .flat_map(|b| &b.points)
        .flat_map(|p| p.iter().map(|v| format!("{v:.6}")))
        .collect();
    data_array(&mut s, "Float64", "Points", 3, &xyz);
    s.push_str("      </Points>\n      <Lines>\n");
    let conn: Vec<String> = (0..n).map(|i| i.to_string()).collect();
    data_array(&mut s, "Int64", "connectivity", 1, &conn);
    let mut end = 0;
    let offsets: Vec<String> = lines
        .iter()
        .map(|(_, b)| {
            end += b.points.len();
            end.to_string()
        })
        .collect();
    data_array(&mut s, "Int64", "offsets", 1, &offsets);
    s.push_str("      </Lines>\n    </Piece>\n  </PolyData>\n</VTKFile>\n");
    s
}

/// 3D Slicer markups: one open `Curve` per branch, LPS millimetres, control points at the
/// centerline points (Slicer draws a spline through them).
pub fn to_markups(branches: &[Branch]) -> String {
    to_markups_with(branches, &[])
}

/// [`to_markups`] with point arrays, each a measurement with one value per control point
/// (JSON has no NaN: a value that is not finite is written as `null`).
pub fn to_markups_with(branches: &[Branch], arrays: &[PointArray<'_>]) -> String {
    let radii = radii_of(branches);
    let arrays = point_data(branches, &radii, arrays);
    let markups: Vec<serde_json::Value> = branches
        .iter()
        .enumerate()
        .filter(|(_, b)| !b.points.is_empty())
        .map(|(i, b)| {
            let name = format!("Branch{i}");
            let measured = |a: &PointArray<'_>| {
                serde_json::json!({
                    "name": a.name,
                    "enabled": false,
                    "units": a.units,
                    "description": a.description,
                    "printFormat": "%5.3f %s",
                    "controlPointValues": a.values[i],
                })
            };
            let points: Vec<serde_json::Value> = b
                .points
                .iter()
                .enumerate()
                .map(|(k, p)| {
                    serde_json::json!({
                        "id": (k + 1).to_string(),
                        "label": format!("{name}-{}", k + 1),
                        "description": "",
                        "associatedNodeID": "",
                        "position": [p[0], p[1], p[2]],
                        "orientation": [-1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0],
                        "selected": true,
                        "locked": true,
                        "visibility": true,
                        "positionStatus": "defined"
                    })
                })
                .collect();
            let measurements: Vec<serde_json::Value> = arrays.iter().map(measured).collect();
            serde_json::json!({
                "type": "Curve",
                "name": name,
                "coordinateSystem": "LPS",
                "coordinateUnits": "mm",
                "locked": true,
                "fixedNumberOfControlPoints": false,
                "labelFormat": "%N-%d",
                "lastUsedControlPointNumber": b.points.len(),
                "controlPoints": points,
                "measurements": measurements,
                "display": {
                    "visibility": true,
                    "opacity": 1.0,
                    "pointLabelsVisibility": false,
                    "glyphScale": 1.0,
                    "lineThickness": 0.2
                }
            })
        })
        .collect();
    let doc = serde_json::json!({ "@schema": MARKUPS_SCHEMA, "markups": markups });
    let mut s = serde_json::to_string_pretty(&doc).expect("JSON values serialise");
    s.push('\n');
    s
}

/// ASCII PLY point cloud: `x y z` (float64), `branch` (int) and, where known, `radius`.
pub fn to_ply(branches: &[Branch]) -> String {
    to_ply_with(branches, &[])
}

/// [`to_ply`] with point arrays, each a `double` vertex property after the radius.
pub fn to_ply_with(branches: &[Branch], arrays: &[PointArray<'_>]) -> String {
    let radii = radii_of(branches);
    let arrays = point_data(branches, &radii, arrays);
    let mut s = format!(
        "ply\nformat ascii 1.0\ncomment VesselNav centerline points, millimetres\nelement vertex {}\n\
         property double x\nproperty double y\nproperty double z\nproperty int branch\n",
        point_count(branches)
    );
    for a in &arrays {
        let _ = writeln!(s, "property double {}", a.ply_name);
    }
    s.push_str("end_header\n");
    for (i, b) in branches.iter().enumerate() {
        for (k, p) in b.points.iter().enumerate() {
            let _ = write!(s, "{:.6} {:.6} {:.6} {i}", p[0], p[1], p[2]);
            for a in &arrays {
                let _ = write!(s, " {}", number(a.values[i][k]));
            }
            s.push('\n');
        }
    }
    s
}

/// Reads a centerline in any of the formats (by extension): CSV, legacy VTK (polydata or
/// unstructured grid lines, radii optional), VTK XML polydata, markups curves, PLY (points of
/// one branch per `branch` value). Used to compare centerlines and to read outputs back.
pub fn read(path: &Path) -> CliResult<Vec<Branch>> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| cli_err(format!("cannot read {}: {e}", path.display())))?;
    parse(&text, Format::from_path(path)).map_err(|e| cli_err(format!("{}: {e}", path.display())))
}

/// Parses centerline text in `format`; see [`read`].
pub fn parse(text: &str, format: Format) -> Result<Vec<Branch>, String> {
    match format {
        Format::Csv => centerline::parse_csv(text),
        Format::Vtk => parse_vtk(text),
        Format::Vtp => crate::export_read::parse_vtp(text),
        Format::Markups => crate::export_read::parse_markups(text),
        Format::Ply => crate::export_read::parse_ply(text),
    }
}

fn parse_vtk(text: &str) -> Result<Vec<Branch>, String> {
    // Any positive radius serves as the default: it is dropped again below when the file has
    // no radius array (then every radius equals it and the file's own are absent).
    const NO_RADIUS: f64 = 1.0e-300;
    let tree = vesselnav_hal_sim::phantom::vtk::parse_with_radius(text, Some(NO_RADIUS))
        .map_err(|e| e.to_string())?;
    Ok(tree
        .branches
        .into_iter()
        .map(|b| {
            let radii: Vec<f64> = if b.radii.iter().all(|&r| r == NO_RADIUS) {
                Vec::new()
            } else {
                b.radii
            };
            Branch {
                points: b.points.iter().map(|p| [p.x, p.y, p.z]).collect(),
                radii,
            }
        })
        .collect())
}

#[cfg(test)]
#[path = "export_tests.rs"]
mod tests;

//! Vessel trees from legacy VTK centerline files (ASCII), as centerlines exported from CT come:
//! `DATASET POLYDATA` with `POINTS` and `LINES` (classic `n i0 i1 ..` cells or the 5.x
//! `OFFSETS`/`CONNECTIVITY` form), or `DATASET UNSTRUCTURED_GRID` with `CELLS`, and a per-point
//! radius array in `POINT_DATA` (a `SCALARS` or `FIELD` array named `radii`, `Radius`, `radius` or
//! VMTK's `MaximumInscribedSphereRadius`). Coordinates and radii are millimetres. Each line is a
//! branch; a branch whose first point lies within [`ATTACH_RADII`] radii of an earlier branch is
//! that branch's child.

use super::tree::{Branch, VesselTree};
use nalgebra::Vector3;
use std::fmt;
use std::path::Path;

/// Radius names accepted for the per-point radius array, in order of preference.
pub const RADIUS_NAMES: [&str; 4] = ["radii", "Radius", "radius", "MaximumInscribedSphereRadius"];
/// A branch starting within this many (parent) radii of an earlier branch is attached to it.
pub const ATTACH_RADII: f64 = 3.0;
/// Largest point or cell count accepted (a centerline has thousands, not millions).
pub const MAX_ITEMS: usize = 10_000_000;

/// Why a centerline file could not be read.
#[non_exhaustive]
#[derive(Debug, Clone, PartialEq)]
pub enum VtkError {
    /// The file could not be read.
    Io(String),
    /// Not a legacy ASCII VTK file (the message says what was found).
    NotVtk(String),
    /// A section is malformed (the message says which and where).
    Malformed(String),
    /// No per-point radius array.
    NoRadii,
    /// No line with at least two points.
    NoLines,
}

impl fmt::Display for VtkError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io(m) => write!(f, "cannot read centerline file: {m}"),
            Self::NotVtk(m) => write!(f, "not a legacy ASCII VTK file: {m}"),
            Self::Malformed(m) => write!(f, "malformed VTK file: {m}"),
            Self::NoRadii => write!(
                f,
                "VTK file has no per-point radius array in POINT_DATA (expected one named {})",
                RADIUS_NAMES.join(", ")
            ),
            Self::NoLines => f.write_str("VTK file has no line with at least two points"),
        }
    }
}

impl std::error::Error for VtkError {}

struct Tokens<'a> {
    it: std::iter::Peekable<std::str::SplitWhitespace<'a>>,
}

impl<'a> Tokens<'a> {
    fn next(&mut self, what: &str) -> Result<&'a str, VtkError> {
        self.it
            .next()
            .ok_or_else(|| VtkError::Malformed(format!("file ends inside {what}")))
    }
    fn usize(&mut self, what: &str) -> Result<usize, VtkError> {
        let t = self.next(what)?;
        let n: usize = t
            .parse()
            .map_err(|_| VtkError::Malformed(format!("{what}: {t:?} is not a count")))?;
        if n > MAX_ITEMS {
            return Err(VtkError::Malformed(format!(
                "{what}: count {n} is too large"
            )));
        }
        Ok(n)
    }
    fn f64(&mut self, what: &str) -> Result<f64, VtkError> {
        let t = self.next(what)?;
        let v: f64 = t
            .parse()
            .map_err(|_| VtkError::Malformed(format!("{what}: {t:?} is not a number")))?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(VtkError::Malformed(format!("{what}: non-finite value")))
        }
    }
    fn f64s(&mut self, n: usize, what: &str) -> Result<Vec<f64>, VtkError> {
        (0..n).map(|_| self.f64(what)).collect()
    }
    fn usizes(&mut self, n: usize, what: &str) -> Result<Vec<usize>, VtkError> {
        (0..n).map(|_| self.usize(what)).collect()
    }
}

/// Cells from the classic `n i0 .. i(n-1)` list of `size` integers.
fn classic_cells(
    t: &mut Tokens,
    count: usize,
    size: usize,
    what: &str,
) -> Result<Vec<Vec<usize>>, VtkError> {
    let flat = t.usizes(size, what)?;
    let mut cells = Vec::with_capacity(count);
    let mut i = 0;
    for _ in 0..count {
        let n = *flat
            .get(i)
            .ok_or_else(|| VtkError::Malformed(format!("{what}: list too short")))?;
        let c = flat
            .get(i + 1..i + 1 + n)
            .ok_or_else(|| VtkError::Malformed(format!("{what}: list too short")))?;
        cells.push(c.to_vec());
        i += 1 + n;
    }
    Ok(cells)
}

/// Cells from the 5.x `OFFSETS type .. CONNECTIVITY type ..` form (`count` offsets).
fn offset_cells(
    t: &mut Tokens,
    count: usize,
    size: usize,
    what: &str,
) -> Result<Vec<Vec<usize>>, VtkError> {
    t.next(what)?; // OFFSETS
    t.next(what)?; // its type
    let offsets = t.usizes(count, what)?;
    if t.next(what)? != "CONNECTIVITY" {
        return Err(VtkError::Malformed(format!(
            "{what}: CONNECTIVITY expected after OFFSETS"
        )));
    }
    t.next(what)?;
    let conn = t.usizes(size, what)?;
    offsets
        .windows(2)
        .map(|w| {
            conn.get(w[0]..w[1]).map(<[usize]>::to_vec).ok_or_else(|| {
                VtkError::Malformed(format!("{what}: offsets outside the connectivity"))
            })
        })
        .collect()
}

/// Parses the text of a legacy ASCII VTK centerline file.
pub fn parse(text: &str) -> Result<VesselTree, VtkError> {
    parse_with_radius(text, None)
}

/// As [`parse`], but a file without a radius array gets `default_radius_mm` at every point
/// (centerlines exported without radii, such as the XCAT phantom's). A file with radii keeps
/// them. `None` makes a missing radius array an error.
pub fn parse_with_radius(
    text: &str,
    default_radius_mm: Option<f64>,
) -> Result<VesselTree, VtkError> {
    let mut lines = text.lines();
    let header = lines.next().unwrap_or("");
    if !header.starts_with("# vtk DataFile") {
        return Err(VtkError::NotVtk(format!(
            "first line is {:?}",
            header.chars().take(40).collect::<String>()
        )));
    }
    lines.next(); // title
    let enc = lines.next().unwrap_or("").trim();
    if !enc.eq_ignore_ascii_case("ASCII") {
        return Err(VtkError::NotVtk(format!(
            "encoding {enc:?}; only ASCII is read"
        )));
    }
    let rest: Vec<&str> = lines.collect();
    let body = rest.join("\n");
    let mut t = Tokens {
        it: body.split_whitespace().peekable(),
    };
    let mut points: Vec<Vector3<f64>> = Vec::new();
    let mut cells: Vec<Vec<usize>> = Vec::new();
    let mut radii: Option<Vec<f64>> = None;
    let mut in_point_data = false;
    while let Some(key) = t.it.next() {
        match key.to_ascii_uppercase().as_str() {
            "DATASET" => {
                let kind = t.next("DATASET")?;
                if kind != "POLYDATA" && kind != "UNSTRUCTURED_GRID" {
                    return Err(VtkError::NotVtk(format!(
                        "dataset {kind}; POLYDATA or UNSTRUCTURED_GRID expected"
                    )));
                }
            }
            "POINTS" => {
                let n = t.usize("POINTS")?;
                t.next("POINTS")?;
                let v = t.f64s(3 * n, "POINTS")?;
                points = v
                    .chunks(3)
                    .map(|c| Vector3::new(c[0], c[1], c[2]))
                    .collect();
            }
            "LINES" | "CELLS" => {
                let what = if key == "LINES" { "LINES" } else { "CELLS" };
                let count = t.usize(what)?;
                let size = t.usize(what)?;
                cells = if t.it.peek() == Some(&"OFFSETS") {
                    offset_cells(&mut t, count, size, what)?
                } else {
                    classic_cells(&mut t, count, size, what)?
                };
            }
            "CELL_TYPES" => {
                let n = t.usize("CELL_TYPES")?;
                let types = t.usizes(n, "CELL_TYPES")?;
                // Keep line (3) and polyline (4) cells only.
                cells = cells
                    .into_iter()
                    .zip(types)
                    .filter(|(_, ty)| *ty == 3 || *ty == 4)
                    .map(|(c, _)| c)
                    .collect();
            }
            "VERTICES" | "POLYGONS" | "TRIANGLE_STRIPS" => {
                let count = t.usize(key)?;
                let size = t.usize(key)?;
                if t.it.peek() == Some(&"OFFSETS") {
                    offset_cells(&mut t, count, size, key)?;
                } else {
                    t.usizes(size, key)?;
                }
            }
            "POINT_DATA" => {
                t.usize("POINT_DATA")?;
                in_point_data = true;
            }
            "CELL_DATA" => {
                t.usize("CELL_DATA")?;
                in_point_data = false;
            }
            "SCALARS" => {
                let name = t.next("SCALARS")?;
                t.next("SCALARS")?;
                let ncomp = match t.it.peek() {
                    Some(s) if s.parse::<usize>().is_ok() => t.usize("SCALARS")?,
                    _ => 1,
                };
                if t.it.peek() == Some(&"LOOKUP_TABLE") {
                    t.next("SCALARS")?;
                    t.next("SCALARS")?;
                }
                let n = if in_point_data {
                    points.len()
                } else {
                    cells.len()
                };
                let v = t.f64s(n * ncomp, name)?;
                if in_point_data && ncomp == 1 && RADIUS_NAMES.contains(&name) && radii.is_none() {
                    radii = Some(v);
                }
            }
            "FIELD" => {
                t.next("FIELD")?;
                let arrays = t.usize("FIELD")?;
                for _ in 0..arrays {
                    let name = t.next("FIELD array")?;
                    let ncomp = t.usize(name)?;
                    let ntup = t.usize(name)?;
                    t.next(name)?;
                    let v = t.f64s(ncomp.saturating_mul(ntup), name)?;
                    let is_radius = in_point_data
                        && ncomp == 1
                        && ntup == points.len()
                        && RADIUS_NAMES.contains(&name);
                    if is_radius && radii.is_none() {
                        radii = Some(v);
                    }
                }
            }
            "METADATA" => {
                // VTK 5.x metadata blocks end at a blank line, which whitespace splitting loses;
                // they only carry INFORMATION/COMPONENT_NAMES, so skip tokens up to the next section.
                while let Some(s) = t.it.peek() {
                    if [
                        "POINT_DATA",
                        "CELL_DATA",
                        "SCALARS",
                        "FIELD",
                        "LINES",
                        "CELLS",
                        "POINTS",
                    ]
                    .contains(s)
                    {
                        break;
                    }
                    t.it.next();
                }
            }
            other => return Err(VtkError::Malformed(format!("unexpected keyword {other:?}"))),
        }
    }
    let radii = match (radii, default_radius_mm) {
        (Some(r), _) => r,
        (None, Some(d)) if d > 0.0 && d.is_finite() => vec![d; points.len()],
        (None, _) => return Err(VtkError::NoRadii),
    };
    if radii.len() != points.len() {
        return Err(VtkError::Malformed(format!(
            "{} radii for {} points",
            radii.len(),
            points.len()
        )));
    }
    let mut tree = VesselTree::default();
    for c in cells.iter().filter(|c| c.len() >= 2) {
        if let Some(&bad) = c.iter().find(|&&i| i >= points.len()) {
            return Err(VtkError::Malformed(format!(
                "line refers to point {bad} of {}",
                points.len()
            )));
        }
        let pts: Vec<Vector3<f64>> = c.iter().map(|&i| points[i]).collect();
        let rad: Vec<f64> = c.iter().map(|&i| radii[i].abs()).collect();
        let start = pts[0];
        let mut parent = None;
        let mut best = f64::INFINITY;
        for (bi, b) in tree.branches.iter().enumerate() {
            for (pi, (q, r)) in b.points.iter().zip(&b.radii).enumerate() {
                let d = (q - start).norm();
                if d < best && d <= ATTACH_RADII * r.max(1e-3) {
                    best = d;
                    parent = Some((bi, pi));
                }
            }
        }
        tree.branches.push(Branch {
            points: pts,
            radii: rad,
            parent,
        });
    }
    if tree.branches.is_empty() {
        return Err(VtkError::NoLines);
    }
    Ok(tree)
}

/// Reads a centerline file (see the module documentation).
pub fn read(path: impl AsRef<Path>) -> Result<VesselTree, VtkError> {
    read_with_radius(path, None)
}

/// Reads a centerline file, with a default radius for files without one (see
/// [`parse_with_radius`]).
pub fn read_with_radius(
    path: impl AsRef<Path>,
    default_radius_mm: Option<f64>,
) -> Result<VesselTree, VtkError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path)
        .map_err(|e| VtkError::Io(format!("{}: {e}", path.display())))?;
    parse_with_radius(&text, default_radius_mm)
}

#[cfg(test)]
mod tests {
    use super::*;

    const TWO_LINES: &str = "# vtk DataFile Version 3.0\ncenterlines\nASCII\nDATASET POLYDATA\n\
        POINTS 5 float\n0 0 0  0 10 0  0 20 0  1 10 0  8 14 0\n\
        LINES 2 7\n3 0 1 2\n2 3 4\n\
        POINT_DATA 5\nSCALARS radii float 1\nLOOKUP_TABLE default\n2 1.8 1.6 1.0 0.8\n";

    #[test]
    fn default_radius_fills_a_file_without_radii() {
        let text = "# vtk DataFile Version 2.0\nc\nASCII\nDATASET POLYDATA\nPOINTS 3 float\n0 0 0 1 0 0 2 0 0\nLINES 1 4\n3 0 1 2\n";
        assert!(matches!(parse(text), Err(VtkError::NoRadii)));
        assert!(matches!(
            parse_with_radius(text, Some(-1.0)),
            Err(VtkError::NoRadii)
        ));
        let t = parse_with_radius(text, Some(1.5)).unwrap();
        assert_eq!(t.branches.len(), 1);
        assert_eq!(t.branches[0].radii, vec![1.5; 3]);
    }

    #[test]
    fn reads_lines_radii_and_parents() {
        let t = parse(TWO_LINES).unwrap();
        assert_eq!(t.branches.len(), 2);
        assert_eq!(t.branches[0].points.len(), 3);
        assert_eq!(t.branches[1].radii, vec![1.0, 0.8]);
        assert_eq!(t.branches[1].parent, Some((0, 1)));
    }

    #[test]
    fn reads_field_arrays_and_offsets() {
        let text = "# vtk DataFile Version 5.1\nc\nASCII\nDATASET POLYDATA\nPOINTS 3 double\n0 0 0 0 1 0 0 2 0\n\
            LINES 2 3\nOFFSETS vtktypeint64\n0 3\nCONNECTIVITY vtktypeint64\n0 1 2\n\
            POINT_DATA 3\nFIELD FieldData 2\nOther 1 3 float\n9 9 9\nMaximumInscribedSphereRadius 1 3 double\n1 1 0.5\n";
        let t = parse(text).unwrap();
        assert_eq!(t.branches.len(), 1);
        assert_eq!(t.branches[0].radii, vec![1.0, 1.0, 0.5]);
    }

    #[test]
    fn rejects_bad_files_clearly() {
        assert!(matches!(parse("hello"), Err(VtkError::NotVtk(_))));
        let no_radii = TWO_LINES.split("POINT_DATA").next().unwrap();
        assert_eq!(parse(no_radii), Err(VtkError::NoRadii));
        let bad_index = TWO_LINES.replace("2 3 4", "2 3 9");
        assert!(matches!(parse(&bad_index), Err(VtkError::Malformed(_))));
        let truncated = &TWO_LINES[..TWO_LINES.len() - 10];
        assert!(matches!(parse(truncated), Err(VtkError::Malformed(_))));
        let binary = TWO_LINES.replace("ASCII", "BINARY");
        assert!(matches!(parse(&binary), Err(VtkError::NotVtk(_))));
    }
}

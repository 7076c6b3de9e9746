//! XA geometry from a text dump of a DICOM header, as MATLAB's `dicominfo` prints it
//! (`DistanceSourceToDetector: 1108`, `ImagerPixelSpacing: [2x1 double]  =  [ 0.3080, 0.3080]`),
//! for image pairs handed over as pictures with their header dumps instead of DICOM files.

use super::geometry::{tag_names, XaGeometry};
use std::collections::HashMap;

/// The geometry and image size (columns, rows) a header dump states.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DumpedView {
    /// The C-arm geometry (no field-of-view rotation or flip: dumps rarely carry them; when
    /// `FieldOfViewRotation` / `FieldOfViewHorizontalFlip` are present they are used).
    pub geometry: XaGeometry,
    /// Columns.
    pub columns: usize,
    /// Rows.
    pub rows: usize,
}

fn numbers(v: &str) -> Vec<f64> {
    // `[2x1 double]  =  [ 0.3080, 0.3080]` or `0.3080\0.3080` or `1108`.
    let v = v.rsplit('=').next().unwrap_or(v);
    v.split(|c: char| c == ',' || c == '\\' || c == '[' || c == ']' || c.is_whitespace())
        .filter(|s| !s.is_empty())
        .filter_map(|s| s.parse::<f64>().ok())
        .collect()
}

/// Parses a header dump; errors name the missing field and its tag.
pub fn parse(text: &str) -> Result<DumpedView, String> {
    let mut fields: HashMap<String, String> = HashMap::new();
    for line in text.lines() {
        if let Some((k, v)) = line.split_once(':') {
            fields
                .entry(k.trim().to_string())
                .or_insert_with(|| v.trim().trim_matches('\'').to_string());
        }
    }
    if let Some(m) = fields.get("Modality") {
        if m != "XA" {
            return Err(format!(
                "not an X-ray angiography header: Modality is {m}, expected XA"
            ));
        }
    }
    let first = |key: &str, tag: &'static str| -> Result<f64, String> {
        let v = fields
            .get(key)
            .ok_or_else(|| format!("missing {key} ({tag})"))?;
        numbers(v)
            .first()
            .copied()
            .ok_or_else(|| format!("{key} ({tag}): {v:?} is not a number"))
    };
    let spacing = {
        let v = fields
            .get("ImagerPixelSpacing")
            .ok_or_else(|| format!("missing ImagerPixelSpacing ({})", tag_names::SPACING))?;
        match numbers(v)[..] {
            [s] => [s, s],
            [r, c, ..] => [r, c],
            _ => {
                return Err(format!(
                    "ImagerPixelSpacing ({}): {v:?} is not a number",
                    tag_names::SPACING
                ))
            }
        }
    };
    let geometry = XaGeometry {
        sid_mm: first("DistanceSourceToDetector", tag_names::SID)?,
        sod_mm: first("DistanceSourceToPatient", tag_names::SOD)?,
        primary_deg: first("PositionerPrimaryAngle", tag_names::PRIMARY)?,
        secondary_deg: first("PositionerSecondaryAngle", tag_names::SECONDARY)?,
        spacing_mm: spacing,
        fov_rotation_deg: match fields.get("FieldOfViewRotation") {
            Some(_) => {
                first("FieldOfViewRotation", tag_names::FOV_ROTATION)?.rem_euclid(360.0) as u16
            }
            None => 0,
        },
        fov_flip: fields
            .get("FieldOfViewHorizontalFlip")
            .is_some_and(|v| v == "YES"),
    };
    geometry.validate().map_err(|e| e.to_string())?;
    let columns = first("Columns", "(0028,0011)")? as usize;
    let rows = first("Rows", "(0028,0010)")? as usize;
    Ok(DumpedView {
        geometry,
        columns,
        rows,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const DUMP: &str = "                                      Format: 'DICOM'
                                    Modality: 'XA'
                    DistanceSourceToDetector: 1108
                     DistanceSourceToPatient: 788.2679
                          ImagerPixelSpacing: [2x1 double]  =  [ 0.3080, 0.3080]
                      PositionerPrimaryAngle: 0
                    PositionerSecondaryAngle: -30
                              NumberOfFrames: 57
                                        Rows: 512
                                     Columns: 512
";

    #[test]
    fn reads_matlab_dicominfo_dumps() {
        let v = parse(DUMP).unwrap();
        assert_eq!((v.columns, v.rows), (512, 512));
        assert_eq!(v.geometry.sid_mm, 1108.0);
        assert_eq!(v.geometry.sod_mm, 788.2679);
        assert_eq!(v.geometry.spacing_mm, [0.308, 0.308]);
        assert_eq!(v.geometry.secondary_deg, -30.0);
    }

    #[test]
    fn missing_fields_are_named() {
        let e = parse(&DUMP.replace("DistanceSourceToPatient", "Other")).unwrap_err();
        assert!(
            e.contains("DistanceSourceToPatient") && e.contains("(0018,1111)"),
            "{e}"
        );
        let e = parse(&DUMP.replace("'XA'", "'CT'")).unwrap_err();
        assert!(e.contains("Modality is CT"), "{e}");
    }
}

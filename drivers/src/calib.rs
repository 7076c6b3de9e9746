//! The calibration file of the contract (JSON), read, validated and written on the host.
//!
//! ```json
//! {"image_width": 256, "image_height": 256,
//!  "views": [{"name": "A", "K": [[fx,0,cx],[0,fy,cy],[0,0,1]], "R": [[..],[..],[..]], "t": [tx,ty,tz],
//!             "sid_mm": 400.0, "sod_mm": 300.0, "pixel_spacing_mm": 0.3}, {"name": "B", ..}]}
//! ```
//!
//! World coordinates are millimetres; a view maps `X` to `x = R·X + t` and to pixels
//! `u = fx·x/z + cx`, `v = fy·y/z + cy` (pixel centres at integer coordinates), see
//! [`vesselnav_core::geometry`]. Views are listed A then B.
//!
//! Instead of `K`, `R`, `t` a view may give a 3×4 projection matrix `"P": [[..4..], [..4..], [..4..]]`
//! mapping homogeneous world millimetres to homogeneous pixels, as other systems hand out; it is
//! decomposed by RQ ([`vesselnav_core::projection::decompose_projection`]) on reading, and written
//! back as `K`, `R`, `t`.
//!
//! [`CalibrationFile::from_json`] and [`CalibrationFile::load`] validate everything the cameras
//! need (fields, shapes, finite values, `K` regular and well formed, `R` a rotation, two views A
//! and B) and report the first problem as one [`CalibError`] line naming the file and the view.
//! JSON's lack of NaN is no shield: the bare `NaN`, `Infinity` and `-Infinity` that some writers
//! emit, and numbers beyond the range of `f64`, are reported as non-finite values.

use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::path::Path;
use vesselnav_core::geometry::{BiplaneGeometry, Camera, GeometryError};
use vesselnav_core::projection::decompose_projection;

mod error;
pub use error::CalibError;

/// The label of calibration text that did not come from a file.
pub const TEXT_LABEL: &str = "calibration";
/// The view names, in the order the file lists them.
pub const VIEW_NAMES: [&str; 2] = ["A", "B"];

/// One view of the calibration file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ViewCalibration {
    /// View name, `"A"` or `"B"`.
    pub name: String,
    /// Intrinsic matrix, rows, pixels.
    #[serde(rename = "K")]
    pub k: [[f64; 3]; 3],
    /// Rotation world → camera, rows.
    #[serde(rename = "R")]
    pub r: [[f64; 3]; 3],
    /// Translation world → camera, millimetres.
    pub t: [f64; 3],
    /// Source-to-image distance (metadata), millimetres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sid_mm: Option<f64>,
    /// Source-to-object distance (metadata), millimetres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sod_mm: Option<f64>,
    /// Detector pixel spacing (metadata), millimetres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pixel_spacing_mm: Option<f64>,
}

/// The whole calibration file.
///
/// The serde derives are plain (`K`/`R`/`t` only, no validation) so that the file can be embedded
/// in other JSON documents; use [`CalibrationFile::from_json`] or [`CalibrationFile::load`] to read
/// a calibration with the contract's checks and the `P` alternative.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationFile {
    /// Image width in pixels; must match the images.
    pub image_width: u32,
    /// Image height in pixels; must match the images.
    pub image_height: u32,
    /// The views, A then B.
    pub views: Vec<ViewCalibration>,
}

/// Short description of a JSON value for error messages.
fn describe(v: &Value) -> String {
    match v {
        Value::Null => "null".into(),
        Value::Bool(b) => b.to_string(),
        Value::Number(n) => n.to_string(),
        Value::String(s) => format!("the string {s:?}"),
        Value::Array(a) => format!("an array of {} entries", a.len()),
        Value::Object(_) => "an object".into(),
    }
}

/// Replaces the bare tokens `NaN`, `Infinity`, `-Infinity` outside strings by strings, so that the
/// walker can name the entry that holds them instead of failing on a syntax error.
fn quote_non_finite_tokens(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut in_string = false;
    let mut escaped = false;
    let mut rest = text;
    while let Some(c) = rest.chars().next() {
        if in_string {
            if escaped {
                escaped = false;
            } else if c == '\\' {
                escaped = true;
            } else if c == '"' {
                in_string = false;
            }
        } else if c == '"' {
            in_string = true;
        } else if let Some(tok) = ["-Infinity", "Infinity", "NaN"]
            .into_iter()
            .find(|t| rest.starts_with(t))
        {
            out.push('"');
            out.push_str(tok);
            out.push('"');
            rest = &rest[tok.len()..];
            continue;
        }
        out.push(c);
        rest = &rest[c.len_utf8()..];
    }
    out
}

/// Reads fields of one JSON object, attributing errors to a file and a view.
struct Reader<'a> {
    file: &'a str,
    view: Option<String>,
}

impl Reader<'_> {
    fn missing(&self, field: &str) -> CalibError {
        CalibError::MissingField {
            file: self.file.into(),
            view: self.view.clone(),
            field: field.into(),
        }
    }

    fn shape(&self, field: &str, expected: &'static str, found: &Value) -> CalibError {
        CalibError::WrongShape {
            file: self.file.into(),
            view: self.view.clone(),
            field: field.into(),
            expected,
            found: describe(found),
        }
    }

    fn number(&self, field: &str, v: &Value) -> Result<f64, CalibError> {
        let non_finite = || CalibError::NonFinite {
            file: self.file.into(),
            view: self.view.clone(),
            field: field.into(),
        };
        match v {
            Value::Number(n) => n.as_f64().filter(|x| x.is_finite()).ok_or_else(non_finite),
            Value::String(s)
                if ["nan", "inf", "-inf", "infinity", "-infinity"]
                    .contains(&s.to_ascii_lowercase().as_str()) =>
            {
                Err(non_finite())
            }
            other => Err(self.shape(field, "a number", other)),
        }
    }

    fn matrix<const R: usize, const C: usize>(
        &self,
        field: &str,
        v: &Value,
        expected: &'static str,
    ) -> Result<[[f64; C]; R], CalibError> {
        let rows = v
            .as_array()
            .filter(|a| a.len() == R)
            .ok_or_else(|| self.shape(field, expected, v))?;
        let mut m = [[0.0; C]; R];
        for (i, row) in rows.iter().enumerate() {
            let entries = row
                .as_array()
                .filter(|a| a.len() == C)
                .ok_or_else(|| self.shape(&format!("{field}[{i}]"), expected, row))?;
            for (j, e) in entries.iter().enumerate() {
                m[i][j] = self.number(&format!("{field}[{i}][{j}]"), e)?;
            }
        }
        Ok(m)
    }

    fn vector3(&self, field: &str, v: &Value) -> Result<[f64; 3], CalibError> {
        let entries = v
            .as_array()
            .filter(|a| a.len() == 3)
            .ok_or_else(|| self.shape(field, "an array of 3 numbers", v))?;
        let mut out = [0.0; 3];
        for (j, e) in entries.iter().enumerate() {
            out[j] = self.number(&format!("{field}[{j}]"), e)?;
        }
        Ok(out)
    }

    fn optional_number(
        &self,
        obj: &serde_json::Map<String, Value>,
        field: &str,
    ) -> Result<Option<f64>, CalibError> {
        match obj.get(field) {
            None | Some(Value::Null) => Ok(None),
            Some(v) => self.number(field, v).map(Some),
        }
    }

    fn size(&self, obj: &serde_json::Map<String, Value>, field: &str) -> Result<u32, CalibError> {
        let v = obj.get(field).ok_or_else(|| self.missing(field))?;
        v.as_u64()
            .filter(|&n| n > 0)
            .and_then(|n| u32::try_from(n).ok())
            .ok_or_else(|| self.shape(field, "a positive integer (pixels)", v))
    }
}

fn parse_view(file: &str, index: usize, v: &Value) -> Result<ViewCalibration, CalibError> {
    let mut rd = Reader {
        file,
        view: Some(format!("views[{index}]")),
    };
    let obj = v
        .as_object()
        .ok_or_else(|| rd.shape(&format!("views[{index}]"), "an object", v))?;
    let name = match obj.get("name") {
        None => return Err(rd.missing("name")),
        Some(Value::String(s)) => s.clone(),
        Some(other) => return Err(rd.shape("name", "a string", other)),
    };
    rd.view = Some(name.clone());
    let view = name.clone();
    let (k, r, t) = match obj.get("P") {
        Some(p) => {
            if ["K", "R", "t"].iter().any(|f| obj.contains_key(*f)) {
                return Err(CalibError::Conflicting {
                    file: file.into(),
                    view,
                });
            }
            let p = rd.matrix::<3, 4>("P", p, "a 3x4 array of numbers (rows)")?;
            let p = nalgebra::Matrix3x4::from_fn(|i, j| p[i][j]);
            let krt = decompose_projection(&p).map_err(|reason| CalibError::BadCamera {
                file: file.into(),
                view: view.clone(),
                field: "P",
                reason,
            })?;
            let rows3 = |m: &nalgebra::Matrix3<f64>| {
                core::array::from_fn(|i| core::array::from_fn(|j| m[(i, j)]))
            };
            (rows3(&krt.k), rows3(&krt.r), [krt.t.x, krt.t.y, krt.t.z])
        }
        None => {
            let get = |f: &str| obj.get(f).ok_or_else(|| rd.missing(f));
            let k = rd.matrix::<3, 3>("K", get("K")?, "a 3x3 array of numbers (rows)")?;
            let r = rd.matrix::<3, 3>("R", get("R")?, "a 3x3 array of numbers (rows)")?;
            let t = rd.vector3("t", get("t")?)?;
            (k, r, t)
        }
    };
    Ok(ViewCalibration {
        name,
        k,
        r,
        t,
        sid_mm: rd.optional_number(obj, "sid_mm")?,
        sod_mm: rd.optional_number(obj, "sod_mm")?,
        pixel_spacing_mm: rd.optional_number(obj, "pixel_spacing_mm")?,
    })
}

fn parse(file: &str, text: &str) -> Result<CalibrationFile, CalibError> {
    let value: Value = serde_json::from_str(&quote_non_finite_tokens(text)).map_err(|e| {
        let message = e.to_string();
        if message.starts_with("number out of range") {
            CalibError::NonFinite {
                file: file.into(),
                view: None,
                field: format!("the number at line {} column {}", e.line(), e.column()),
            }
        } else {
            CalibError::Syntax {
                file: file.into(),
                message,
            }
        }
    })?;
    let rd = Reader { file, view: None };
    let obj = value
        .as_object()
        .ok_or_else(|| rd.shape("(top level)", "an object", &value))?;
    let image_width = rd.size(obj, "image_width")?;
    let image_height = rd.size(obj, "image_height")?;
    let views_v = obj.get("views").ok_or_else(|| rd.missing("views"))?;
    let list = views_v
        .as_array()
        .ok_or_else(|| rd.shape("views", "an array of 2 views (A, B)", views_v))?;
    let views = list
        .iter()
        .enumerate()
        .map(|(i, v)| parse_view(file, i, v))
        .collect::<Result<Vec<_>, _>>()?;
    let calib = CalibrationFile {
        image_width,
        image_height,
        views,
    };
    calib.to_geometry().map_err(|e| e.in_file(file))?;
    Ok(calib)
}

fn camera(file: &str, v: &ViewCalibration) -> Result<Camera, CalibError> {
    Camera::new(v.k, v.r, v.t).map_err(|reason| match reason {
        GeometryError::SingularIntrinsics => CalibError::SingularK {
            file: file.into(),
            view: v.name.clone(),
        },
        // Non-finite values in a file are caught while reading; here they were set in code.
        GeometryError::NonFinite => CalibError::NonFinite {
            file: file.into(),
            view: Some(v.name.clone()),
            field: "K, R or t".into(),
        },
        GeometryError::NotARotation => CalibError::BadCamera {
            file: file.into(),
            view: v.name.clone(),
            field: "R",
            reason,
        },
        reason => CalibError::BadCamera {
            file: file.into(),
            view: v.name.clone(),
            field: "K",
            reason,
        },
    })
}

fn rows<const N: usize>(m: &[[f64; N]]) -> String {
    let r: Vec<String> = m
        .iter()
        .map(|row| serde_json::to_string(&row[..]).expect("array of numbers serialises"))
        .collect();
    format!("[{}]", r.join(", "))
}

impl CalibrationFile {
    /// Parses and validates calibration JSON (see the module documentation); errors name
    /// [`TEXT_LABEL`] as the file (relabel with [`CalibError::in_file`]).
    pub fn from_json(text: &str) -> Result<Self, CalibError> {
        parse(TEXT_LABEL, text)
    }

    /// Reads and validates a calibration file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, CalibError> {
        let path = path.as_ref();
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| CalibError::Io {
            file: file.clone(),
            message: format!("cannot read: {e}"),
        })?;
        parse(&file, &text)
    }

    /// Serialises to JSON with the contract's field names, one matrix per line. Every number is
    /// written with enough digits to read back bit for bit. Only meaningful for a valid calibration
    /// (JSON has no NaN: [`CalibrationFile::save`] checks before it writes).
    pub fn to_json(&self) -> String {
        let mut s = format!(
            "{{\n  \"image_width\": {},\n  \"image_height\": {},\n  \"views\": [",
            self.image_width, self.image_height
        );
        for (i, v) in self.views.iter().enumerate() {
            s.push_str(if i == 0 { "\n" } else { ",\n" });
            let name = serde_json::to_string(&v.name).expect("string serialises");
            s.push_str(&format!(
                "    {{\n      \"name\": {name},\n      \"K\": {},\n      \"R\": {},\n      \"t\": {}",
                rows(&v.k),
                rows(&v.r),
                serde_json::to_string(&v.t).expect("array of numbers serialises")
            ));
            for (key, val) in [
                ("sid_mm", v.sid_mm),
                ("sod_mm", v.sod_mm),
                ("pixel_spacing_mm", v.pixel_spacing_mm),
            ] {
                if let Some(x) = val {
                    let x = serde_json::to_string(&x).expect("number serialises");
                    s.push_str(&format!(",\n      \"{key}\": {x}"));
                }
            }
            s.push_str("\n    }");
        }
        s.push_str("\n  ]\n}\n");
        s
    }

    /// Validates (as [`CalibrationFile::to_geometry`], and finite metadata) and writes the file.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), CalibError> {
        let path = path.as_ref();
        let file = path.display().to_string();
        self.to_geometry().map_err(|e| e.in_file(path))?;
        for v in &self.views {
            for (field, val) in [
                ("sid_mm", v.sid_mm),
                ("sod_mm", v.sod_mm),
                ("pixel_spacing_mm", v.pixel_spacing_mm),
            ] {
                if val.is_some_and(|x| !x.is_finite()) {
                    return Err(CalibError::NonFinite {
                        file,
                        view: Some(v.name.clone()),
                        field: field.into(),
                    });
                }
            }
        }
        std::fs::write(path, self.to_json()).map_err(|e| CalibError::Io {
            file,
            message: format!("cannot write: {e}"),
        })
    }

    /// The two cameras: exactly two views named A and B, in that order, each a valid camera.
    pub fn to_geometry(&self) -> Result<BiplaneGeometry, CalibError> {
        let file = TEXT_LABEL;
        if self.views.len() != 2 {
            return Err(CalibError::Views {
                file: file.into(),
                problem: format!("{} views, expected 2 (A then B)", self.views.len()),
            });
        }
        for (i, (v, want)) in self.views.iter().zip(VIEW_NAMES).enumerate() {
            if v.name != want {
                return Err(CalibError::Views {
                    file: file.into(),
                    problem: format!(
                        "views[{i}] is named {:?}, expected {want:?} (views are listed A then B)",
                        v.name
                    ),
                });
            }
        }
        Ok(BiplaneGeometry {
            a: camera(file, &self.views[0])?,
            b: camera(file, &self.views[1])?,
        })
    }

    /// The calibration of `geometry` for images of `width` × `height` pixels (no metadata).
    pub fn from_geometry(width: u32, height: u32, geometry: &BiplaneGeometry) -> Self {
        let view = |name: &str, c: &Camera| ViewCalibration {
            name: name.into(),
            k: core::array::from_fn(|i| core::array::from_fn(|j| c.k()[(i, j)])),
            r: core::array::from_fn(|i| core::array::from_fn(|j| c.r()[(i, j)])),
            t: [c.t().x, c.t().y, c.t().z],
            sid_mm: None,
            sod_mm: None,
            pixel_spacing_mm: None,
        };
        Self {
            image_width: width,
            image_height: height,
            views: vec![
                view(VIEW_NAMES[0], &geometry.a),
                view(VIEW_NAMES[1], &geometry.b),
            ],
        }
    }

    /// Checks that images of `width` × `height` pixels are the ones this calibration is for.
    pub fn check_image_size(&self, width: u32, height: u32) -> Result<(), CalibError> {
        if (self.image_width, self.image_height) == (width, height) {
            Ok(())
        } else {
            Err(CalibError::SizeMismatch {
                file: TEXT_LABEL.into(),
                calib: (self.image_width, self.image_height),
                images: (width, height),
            })
        }
    }
}

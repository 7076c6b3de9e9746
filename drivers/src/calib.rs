//! The calibration file of the contract (JSON), read and written on the host.
//!
//! ```json
//! {"image_width": 256, "image_height": 256,
//!  "views": [{"name": "A", "K": [[fx,0,cx],[0,fy,cy],[0,0,1]], "R": [[..],[..],[..]], "t": [tx,ty,tz],
//!             "sid_mm": 400.0, "sod_mm": 300.0, "pixel_spacing_mm": 0.3}, {"name": "B", ..}]}
//! ```

use serde::{Deserialize, Serialize};

/// One view of the calibration file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ViewCalibration {
    /// View name, `"A"` or `"B"`.
    pub name: String,
    /// Intrinsic matrix, rows.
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationFile {
    /// Image width in pixels; must match the images.
    pub image_width: u32,
    /// Image height in pixels; must match the images.
    pub image_height: u32,
    /// The views, A then B.
    pub views: Vec<ViewCalibration>,
}

impl CalibrationFile {
    /// Serialises to pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("calibration serialises")
    }

    /// Parses JSON text.
    pub fn from_json(text: &str) -> Result<Self, serde_json::Error> {
        serde_json::from_str(text)
    }
}

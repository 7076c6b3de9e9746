//! The C-arm geometry of an X-ray angiography (XA) image, from its DICOM header, and its
//! conversion to a pinhole camera of the calibration contract (`K`, `R`, `t`).
//!
//! See `docs/dicom.md` for the conventions. In short: the world is the DICOM patient frame
//! (LPS: `x` to the patient's left, `y` posterior, `z` to the head, millimetres) with its origin
//! at the isocentre. The positioner angles give the direction `d` from the isocentre to the
//! detector, `d = (sin α cos β, −cos α cos β, sin β)` for primary angle `α` (LAO positive) and
//! secondary angle `β` (cranial positive); the source sits at `−SOD·d`. The DICOM image is seen
//! from the detector towards the source, so the pinhole image (seen from the source) is the DICOM
//! image with its columns mirrored.

use nalgebra::{Matrix3, Rotation3, Vector3};
use std::fmt;
use vesselnav_drivers::calib::ViewCalibration;

/// Why a set of XA header values cannot describe a camera.
#[non_exhaustive]
#[derive(Debug, Clone, PartialEq)]
pub enum GeometryValueError {
    /// A value is outside the range the C-arm model accepts (the message names the tag).
    OutOfRange {
        /// The DICOM tag, e.g. `(0018,1110) Distance Source to Detector`.
        tag: &'static str,
        /// The value found.
        value: f64,
        /// The accepted range, in words.
        expected: &'static str,
    },
    /// The source-to-isocentre distance is not shorter than the source-to-detector distance.
    IsocentreBeyondDetector {
        /// SID, millimetres.
        sid_mm: f64,
        /// SOD, millimetres.
        sod_mm: f64,
    },
}

impl fmt::Display for GeometryValueError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::OutOfRange {
                tag,
                value,
                expected,
            } => write!(f, "{tag} is {value}, expected {expected}"),
            Self::IsocentreBeyondDetector { sid_mm, sod_mm } => write!(
                f,
                "(0018,1111) Distance Source to Patient ({sod_mm} mm) must be shorter than \
                 (0018,1110) Distance Source to Detector ({sid_mm} mm)"
            ),
        }
    }
}

impl std::error::Error for GeometryValueError {}

/// Tag names used in messages.
pub mod tag_names {
    /// (0018,1110).
    pub const SID: &str = "(0018,1110) Distance Source to Detector";
    /// (0018,1111).
    pub const SOD: &str = "(0018,1111) Distance Source to Patient";
    /// (0018,1510).
    pub const PRIMARY: &str = "(0018,1510) Positioner Primary Angle";
    /// (0018,1511).
    pub const SECONDARY: &str = "(0018,1511) Positioner Secondary Angle";
    /// (0018,1164).
    pub const SPACING: &str = "(0018,1164) Imager Pixel Spacing";
    /// (0018,7032).
    pub const FOV_ROTATION: &str = "(0018,7032) Field of View Rotation";
    /// (0018,7034).
    pub const FOV_FLIP: &str = "(0018,7034) Field of View Horizontal Flip";
}

/// The geometry of one XA view as the header states it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct XaGeometry {
    /// Distance source to detector (0018,1110), millimetres.
    pub sid_mm: f64,
    /// Distance source to patient (0018,1111), millimetres: taken as the source-to-isocentre
    /// distance, as angiography systems report it.
    pub sod_mm: f64,
    /// Positioner primary angle (0018,1510), degrees: LAO positive, RAO negative.
    pub primary_deg: f64,
    /// Positioner secondary angle (0018,1511), degrees: cranial positive, caudal negative.
    pub secondary_deg: f64,
    /// Imager pixel spacing (0018,1164) at the detector, millimetres: `[between rows, between
    /// columns]`, in the DICOM order.
    pub spacing_mm: [f64; 2],
    /// Field of view rotation (0018,7032), degrees clockwise as displayed: 0, 90, 180 or 270.
    pub fov_rotation_deg: u16,
    /// Field of view horizontal flip (0018,7034), applied after the rotation.
    pub fov_flip: bool,
}

/// How the stored image columns relate to the detector.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum ColumnOrder {
    /// The DICOM convention: the image as seen from the detector looking towards the source
    /// (after undoing the field-of-view rotation and flip).
    #[default]
    Dicom,
    /// Columns mirrored relative to the DICOM convention, as some exports write them.
    Mirrored,
}

impl XaGeometry {
    /// Checks the values: SID and SOD positive and finite with SOD < SID, spacings positive,
    /// primary angle within ±180°, secondary within ±90°, rotation a multiple of 90°.
    pub fn validate(&self) -> Result<(), GeometryValueError> {
        use tag_names::*;
        let check = |tag, v: f64, ok: bool, expected| {
            if ok && v.is_finite() {
                Ok(())
            } else {
                Err(GeometryValueError::OutOfRange {
                    tag,
                    value: v,
                    expected,
                })
            }
        };
        check(SID, self.sid_mm, self.sid_mm > 0.0, "a positive distance")?;
        check(SOD, self.sod_mm, self.sod_mm > 0.0, "a positive distance")?;
        check(
            PRIMARY,
            self.primary_deg,
            self.primary_deg.abs() <= 180.0,
            "-180 to 180 degrees",
        )?;
        check(
            SECONDARY,
            self.secondary_deg,
            self.secondary_deg.abs() <= 90.0,
            "-90 to 90 degrees",
        )?;
        for s in self.spacing_mm {
            check(SPACING, s, s > 0.0, "positive spacings")?;
        }
        check(
            FOV_ROTATION,
            f64::from(self.fov_rotation_deg),
            self.fov_rotation_deg.is_multiple_of(90) && self.fov_rotation_deg < 360,
            "0, 90, 180 or 270",
        )?;
        if self.sod_mm >= self.sid_mm {
            return Err(GeometryValueError::IsocentreBeyondDetector {
                sid_mm: self.sid_mm,
                sod_mm: self.sod_mm,
            });
        }
        Ok(())
    }

    /// Unit vector from the isocentre towards the detector (the central ray's direction), LPS.
    pub fn detector_direction(&self) -> Vector3<f64> {
        self.camera_to_world().column(2).into_owned()
    }

    /// Camera axes in world coordinates (columns: image columns, image rows, source to
    /// detector) of the pinhole image.
    pub fn camera_to_world(&self) -> Matrix3<f64> {
        // At 0°/0° (antero-posterior): the detector is anterior (−y), the pinhole image's columns
        // run to the patient's right (−x) and its rows to the feet (−z); x × y = z holds.
        let c0 = Matrix3::from_columns(&[-Vector3::x(), -Vector3::z(), -Vector3::y()]);
        let primary = Rotation3::from_axis_angle(&Vector3::z_axis(), self.primary_deg.to_radians());
        let secondary =
            Rotation3::from_axis_angle(&Vector3::x_axis(), -self.secondary_deg.to_radians());
        primary.matrix() * secondary.matrix() * c0
    }

    /// Pixel spacing of the pinhole image `[between columns (x), between rows (y)]`: the
    /// detector's, swapped when the field of view is turned by 90° or 270°.
    pub fn pinhole_spacing(&self) -> [f64; 2] {
        let [row, col] = self.spacing_mm;
        if self.fov_rotation_deg % 180 == 90 {
            [row, col]
        } else {
            [col, row]
        }
    }

    /// The pinhole camera for a `width × height` pinhole image (the size after undoing the
    /// field-of-view rotation), as a view of the calibration contract named `name`. The
    /// isocentre projects to the image centre.
    pub fn view_calibration(&self, name: &str, width: usize, height: usize) -> ViewCalibration {
        let [sx, sy] = self.pinhole_spacing();
        let r = self.camera_to_world().transpose();
        ViewCalibration {
            name: name.into(),
            k: [
                [self.sid_mm / sx, 0.0, (width as f64 - 1.0) / 2.0],
                [0.0, self.sid_mm / sy, (height as f64 - 1.0) / 2.0],
                [0.0, 0.0, 1.0],
            ],
            r: core::array::from_fn(|i| core::array::from_fn(|j| r[(i, j)])),
            // The source is at −SOD·d and R·d = e_z, so t = −R·source = (0, 0, SOD).
            t: [0.0, 0.0, self.sod_mm],
            sid_mm: Some(self.sid_mm),
            sod_mm: Some(self.sod_mm),
            pixel_spacing_mm: Some(sx),
        }
    }
}

/// Index map from pinhole pixels to stored pixels: for the pinhole image of `(pw, ph)` pixels,
/// `stored[map(x, y)]` is its pixel `(x, y)`.
pub struct PixelMap {
    /// Stored image size (columns, rows).
    pub stored: (usize, usize),
    /// Pinhole image size (columns, rows).
    pub pinhole: (usize, usize),
    rotation: u16,
    fov_flip: bool,
    mirror: bool,
}

impl PixelMap {
    /// The map for a stored image of `columns × rows` with this geometry's field of view and the
    /// given column order.
    pub fn new(g: &XaGeometry, columns: usize, rows: usize, order: ColumnOrder) -> Self {
        let pinhole = if g.fov_rotation_deg % 180 == 90 {
            (rows, columns)
        } else {
            (columns, rows)
        };
        Self {
            stored: (columns, rows),
            pinhole,
            rotation: g.fov_rotation_deg % 360,
            fov_flip: g.fov_flip,
            // The DICOM image is seen from the detector: the pinhole one is its mirror.
            mirror: order == ColumnOrder::Dicom,
        }
    }

    /// Stored pixel (column, row) of pinhole pixel `(x, y)`.
    pub fn stored_pixel(&self, x: usize, y: usize) -> (usize, usize) {
        let (pw, _) = self.pinhole;
        // Pinhole → detector view (seen from the detector): mirror the columns.
        let (dx, dy) = if self.mirror { (pw - 1 - x, y) } else { (x, y) };
        // Detector view → displayed: rotate clockwise, then flip (PS3.3 C.8.7.10 order).
        let (dw, dh) = self.pinhole;
        let (rx, ry, rw) = match self.rotation {
            90 => (dh - 1 - dy, dx, dh),
            180 => (dw - 1 - dx, dh - 1 - dy, dw),
            270 => (dy, dw - 1 - dx, dh),
            _ => (dx, dy, dw),
        };
        if self.fov_flip {
            (rw - 1 - rx, ry)
        } else {
            (rx, ry)
        }
    }

    /// The pinhole image from the stored samples (row-major `stored.0 × stored.1`).
    pub fn apply<T: Copy>(&self, stored: &[T]) -> Vec<T> {
        let (pw, ph) = self.pinhole;
        let mut out = Vec::with_capacity(pw * ph);
        for y in 0..ph {
            for x in 0..pw {
                let (sx, sy) = self.stored_pixel(x, y);
                out.push(stored[sy * self.stored.0 + sx]);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;
    use vesselnav_core::geometry::Camera;

    fn geo(primary: f64, secondary: f64) -> XaGeometry {
        XaGeometry {
            sid_mm: 1000.0,
            sod_mm: 750.0,
            primary_deg: primary,
            secondary_deg: secondary,
            spacing_mm: [0.2, 0.2],
            fov_rotation_deg: 0,
            fov_flip: false,
        }
    }

    fn camera(g: &XaGeometry) -> Camera {
        let v = g.view_calibration("A", 512, 512);
        Camera::new(v.k, v.r, v.t).unwrap()
    }

    #[test]
    fn detector_directions_follow_the_dicom_definition() {
        let close = |a: Vector3<f64>, b: Vector3<f64>| (a - b).norm() < 1e-12;
        // AP: the patient faces the detector (anterior is −y in LPS).
        assert!(close(geo(0.0, 0.0).detector_direction(), -Vector3::y()));
        // LAO 90: detector at the patient's left (+x); RAO 90 at the right.
        assert!(close(geo(90.0, 0.0).detector_direction(), Vector3::x()));
        assert!(close(geo(-90.0, 0.0).detector_direction(), -Vector3::x()));
        // Cranial 90: detector towards the head (+z).
        assert!(close(geo(0.0, 90.0).detector_direction(), Vector3::z()));
        let (a, b) = (30f64.to_radians(), 20f64.to_radians());
        let d = Vector3::new(a.sin() * b.cos(), -a.cos() * b.cos(), b.sin());
        assert!(close(geo(30.0, 20.0).detector_direction(), d));
    }

    #[test]
    fn source_sits_opposite_the_detector_and_isocentre_projects_to_the_centre() {
        for (p, s) in [(0.0, 0.0), (-29.3, 25.5), (30.7, 23.6), (120.0, -40.0)] {
            let g = geo(p, s);
            let cam = camera(&g);
            let src = cam.source().coords;
            assert!((src + g.sod_mm * g.detector_direction()).norm() < 1e-9);
            let q = cam.project(&Point3::origin()).unwrap();
            assert!((q.x - 255.5).abs() < 1e-9 && (q.y - 255.5).abs() < 1e-9);
        }
    }

    #[test]
    fn ap_view_shows_the_patients_left_on_the_right_of_the_dicom_image() {
        let g = geo(0.0, 0.0);
        let cam = camera(&g);
        // A point to the patient's left and one towards the head, in the pinhole image...
        let left = cam.project(&Point3::new(20.0, 0.0, 0.0)).unwrap();
        let head = cam.project(&Point3::new(0.0, 0.0, 20.0)).unwrap();
        // ...lie left of centre (the pinhole mirrors) and above the centre.
        assert!(left.x < 255.5 && head.y < 255.5);
        // In the stored DICOM image the patient's left is on the right, as a viewer facing the
        // patient sees it.
        let map = PixelMap::new(&g, 512, 512, ColumnOrder::Dicom);
        let (sx, _) = map.stored_pixel(left.x.round() as usize, 255);
        assert!(sx > 256);
        // The magnification at the isocentre is SID/SOD.
        let mm_px = 20.0 * (g.sid_mm / g.sod_mm) / 0.2;
        assert!((255.5 - left.x - mm_px).abs() < 1e-9);
    }

    #[test]
    fn pixel_maps_undo_rotation_and_flip() {
        // A 3×2 stored image with distinct samples.
        let stored: Vec<u8> = (0..6).collect();
        let mut g = geo(0.0, 0.0);
        let m = PixelMap::new(&g, 3, 2, ColumnOrder::Mirrored);
        assert_eq!(m.apply(&stored), stored);
        let m = PixelMap::new(&g, 3, 2, ColumnOrder::Dicom);
        assert_eq!(m.apply(&stored), vec![2, 1, 0, 5, 4, 3]);
        g.fov_flip = true;
        let m = PixelMap::new(&g, 3, 2, ColumnOrder::Dicom);
        assert_eq!(m.apply(&stored), stored);
        // Displayed = detector turned 90° clockwise: the detector image is the displayed one
        // turned back anticlockwise (2×3).
        g.fov_flip = false;
        g.fov_rotation_deg = 90;
        let m = PixelMap::new(&g, 3, 2, ColumnOrder::Mirrored);
        assert_eq!(m.pinhole, (2, 3));
        // Turning the detector image [[a b], [c d], [e f]] clockwise gives [[e c a], [f d b]];
        // displayed as [[0 1 2], [3 4 5]] it was a=2, b=5, c=1, d=4, e=0, f=3.
        assert_eq!(m.apply(&stored), vec![2, 5, 1, 4, 0, 3]);
        g.fov_rotation_deg = 180;
        let m = PixelMap::new(&g, 3, 2, ColumnOrder::Mirrored);
        assert_eq!(m.apply(&stored), vec![5, 4, 3, 2, 1, 0]);
    }

    #[test]
    fn bad_values_name_their_tag() {
        let mut g = geo(0.0, 0.0);
        assert!(g.validate().is_ok());
        g.sod_mm = 1200.0;
        assert!(g
            .validate()
            .unwrap_err()
            .to_string()
            .contains("(0018,1111)"));
        g = geo(0.0, 95.0);
        assert!(g
            .validate()
            .unwrap_err()
            .to_string()
            .contains("(0018,1511)"));
        g = geo(0.0, 0.0);
        g.spacing_mm = [0.0, 0.2];
        assert!(g
            .validate()
            .unwrap_err()
            .to_string()
            .contains("(0018,1164)"));
        g = geo(f64::NAN, 0.0);
        assert!(g
            .validate()
            .unwrap_err()
            .to_string()
            .contains("(0018,1510)"));
    }
}

//! C-arm geometry: two views at primary/secondary angles around an isocentre, written as the
//! calibration contract.
//!
//! World frame (millimetres): `x` towards the patient's left, `y` cranial (towards the head), `z`
//! anterior. At primary = secondary = 0 the view is antero-posterior: the source sits posterior of
//! the isocentre (`-z`), the detector anterior, image columns run along world `-x` and image rows
//! downward (towards the feet). A positive primary angle turns the source about `y` towards the
//! patient's right, so the detector moves to the patient's left (LAO); a positive secondary angle
//! tilts the detector towards the head (cranial). The default pair is the perpendicular biplane of
//! paper A: plane A antero-posterior, plane B lateral (primary 90 deg).

use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};
use vesselnav_core::geometry::{Camera, GeometryError};
use vesselnav_drivers::calib::{CalibrationFile, ViewCalibration};

/// Angles of one plane.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlaneAngles {
    /// Primary angle (LAO positive, RAO negative), degrees.
    pub primary_deg: f64,
    /// Secondary angle (cranial positive, caudal negative), degrees.
    pub secondary_deg: f64,
}

/// Parameters of the simulated biplane C-arm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CArmParams {
    /// Plane A angles (default 0, 0: antero-posterior).
    pub a: PlaneAngles,
    /// Plane B angles (default 90, 0: lateral, perpendicular to A as in paper A).
    pub b: PlaneAngles,
    /// Source-to-image distance, millimetres (default 400, paper A's system; clinical C-arms use
    /// 1000-1200).
    pub sid_mm: f64,
    /// Source-to-isocentre distance as a fraction of the SID (default 0.75: magnification 1.33,
    /// SOD 300 mm at SID 400).
    pub sod_fraction: f64,
    /// Detector side length, millimetres (default 140: a cardiac field of about 10 cm at the
    /// isocentre, as zoomed coronary runs use). The pixel pitch is this over the image
    /// size, so a case looks the same at every `--size`.
    pub detector_mm: f64,
    /// Where the isocentre sits in world coordinates, millimetres (default 0: on the tree's centre).
    pub iso_offset_mm: [f64; 3],
    /// Principal-point offset from the image centre, pixels at 256 px (scaled with the size),
    /// per plane (default A (3, -2), B (-2, 4): real detectors are never perfectly centred).
    pub principal_offset_px: [[f64; 2]; 2],
}

impl Default for CArmParams {
    fn default() -> Self {
        Self {
            a: PlaneAngles {
                primary_deg: 0.0,
                secondary_deg: 0.0,
            },
            b: PlaneAngles {
                primary_deg: 90.0,
                secondary_deg: 0.0,
            },
            sid_mm: 400.0,
            sod_fraction: 0.75,
            detector_mm: 140.0,
            iso_offset_mm: [0.0; 3],
            principal_offset_px: [[3.0, -2.0], [-2.0, 4.0]],
        }
    }
}

/// The calibrated C-arm: both cameras and the calibration file that describes them.
#[derive(Debug, Clone, PartialEq)]
pub struct CArm {
    /// Cameras of planes A and B.
    pub cameras: [Camera; 2],
    /// The same geometry as the calibration contract.
    pub calibration: CalibrationFile,
}

impl CArmParams {
    /// Detector pixel pitch at image size `size`, millimetres.
    pub fn pixel_pitch_mm(&self, size: usize) -> f64 {
        self.detector_mm / size.max(1) as f64
    }

    /// Size of a pixel back-projected to the isocentre, millimetres.
    pub fn mm_per_px_at_iso(&self, size: usize) -> f64 {
        self.pixel_pitch_mm(size) * self.sod_fraction
    }

    /// Rotation world → camera of a plane.
    pub fn rotation(angles: &PlaneAngles) -> Matrix3<f64> {
        // Camera axes in world at AP: z_cam = +z (source to detector, posterior to anterior),
        // y_cam = -y (rows run to the feet), and x_cam = y_cam × z_cam = -x for a right-handed frame.
        let c0 = Matrix3::from_columns(&[-Vector3::x(), -Vector3::y(), Vector3::z()]);
        let primary =
            Rotation3::from_axis_angle(&Vector3::y_axis(), -angles.primary_deg.to_radians());
        let secondary =
            Rotation3::from_axis_angle(&Vector3::x_axis(), -angles.secondary_deg.to_radians());
        let cam_to_world = primary.matrix() * secondary.matrix() * c0;
        cam_to_world.transpose()
    }

    /// Builds both views for square images of `size` pixels.
    pub fn build(&self, size: usize) -> Result<CArm, GeometryError> {
        let pitch = self.pixel_pitch_mm(size);
        let f = self.sid_mm / pitch;
        let sod = self.sid_mm * self.sod_fraction;
        let scale = size as f64 / 256.0;
        let iso = Vector3::from(self.iso_offset_mm);
        let centre = (size as f64 - 1.0) / 2.0;
        let mut views = Vec::with_capacity(2);
        let mut cameras = Vec::with_capacity(2);
        for (i, (name, ang)) in [("A", &self.a), ("B", &self.b)].into_iter().enumerate() {
            let r = Self::rotation(ang);
            // Source at the isocentre minus SOD along the viewing direction (camera z in world).
            let z_world = r.row(2).transpose();
            let source = iso - z_world * sod;
            let t = -(r * source);
            let off = self.principal_offset_px[i];
            let k = [
                [f, 0.0, centre + off[0] * scale],
                [0.0, f, centre + off[1] * scale],
                [0.0, 0.0, 1.0],
            ];
            let rr = [
                [r[(0, 0)], r[(0, 1)], r[(0, 2)]],
                [r[(1, 0)], r[(1, 1)], r[(1, 2)]],
                [r[(2, 0)], r[(2, 1)], r[(2, 2)]],
            ];
            let tt = [t.x, t.y, t.z];
            cameras.push(Camera::new(k, rr, tt)?);
            views.push(ViewCalibration {
                name: name.into(),
                k,
                r: rr,
                t: tt,
                sid_mm: Some(self.sid_mm),
                sod_mm: Some(sod),
                pixel_spacing_mm: Some(pitch),
            });
        }
        Ok(CArm {
            cameras: [cameras[0], cameras[1]],
            calibration: CalibrationFile {
                image_width: size as u32,
                image_height: size as u32,
                views,
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    #[test]
    fn isocentre_projects_to_principal_point_and_views_are_perpendicular() {
        let p = CArmParams::default();
        let c = p.build(256).unwrap();
        for (i, cam) in c.cameras.iter().enumerate() {
            let q = cam.project(&Point3::origin()).unwrap();
            let k = cam.k();
            assert!(
                (q.x - k[(0, 2)]).abs() < 1e-9 && (q.y - k[(1, 2)]).abs() < 1e-9,
                "view {i}"
            );
            assert!((cam.source().coords.norm() - 300.0).abs() < 1e-9);
        }
        let za = c.cameras[0].r().row(2);
        let zb = c.cameras[1].r().row(2);
        assert!(za.dot(&zb).abs() < 1e-12);
        // Cranial is up in the AP image: a point at +y projects above the centre.
        let up = c.cameras[0].project(&Point3::new(0.0, 10.0, 0.0)).unwrap();
        assert!(up.y < c.cameras[0].k()[(1, 2)]);
    }
}

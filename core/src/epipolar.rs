//! Epipolar geometry between two calibrated views: the fundamental matrix, epipolar lines and
//! epipoles.
//!
//! For homogeneous pixel coordinates `x_a = (u_a, v_a, 1)` in view A and `x_b` in view B of the same
//! world point, `x_bᵀ·F·x_a = 0`. Both views have general `K`, `R`, `t` (view A is not assumed to be
//! the identity). The matcher uses [`epipolar_line`] and [`distance_to_line`] to keep only
//! candidates within a few pixels of the epipolar line.

use crate::geometry::{Camera, GeometryError};
use nalgebra::{Matrix3, Point2, Vector3};

/// Sources closer than this (millimetres) are treated as coincident: the views then have no
/// baseline and no fundamental matrix. Far below any real biplane baseline (hundreds of mm).
pub const MIN_BASELINE_MM: f64 = 1e-6;

/// The relative pose of view B with respect to view A: `x_b = R·x_a + t` in camera coordinates.
fn relative_pose(a: &Camera, b: &Camera) -> (Matrix3<f64>, Vector3<f64>) {
    let r = b.r() * a.r().transpose();
    let t = b.t() - r * a.t();
    (r, t)
}

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The fundamental matrix `F` from view A to view B, with `x_bᵀ·F·x_a = 0` for homogeneous pixel
/// coordinates of the same world point.
///
/// `F = K_b⁻ᵀ·[t]ₓ·R·K_a⁻¹` with the relative pose `R = R_b·R_aᵀ`, `t = t_b − R·t_a`, scaled to unit
/// Frobenius norm (the scale of `F` carries no meaning; unit norm keeps residuals comparable).
///
/// # Errors
/// [`GeometryError::NonFinite`] if a camera holds non-finite values, [`GeometryError::Singular`] if
/// the two sources coincide (closer than [`MIN_BASELINE_MM`]).
pub fn fundamental_matrix(a: &Camera, b: &Camera) -> Result<Matrix3<f64>, GeometryError> {
    let (r, t) = relative_pose(a, b);
    if !r.iter().chain(t.iter()).all(|x| x.is_finite()) {
        return Err(GeometryError::NonFinite);
    }
    if t.norm() < MIN_BASELINE_MM {
        return Err(GeometryError::Singular);
    }
    let e = skew(&t) * r;
    let f = b.k_inv().transpose() * e * a.k_inv();
    let n = f.norm();
    if !n.is_finite() || n == 0.0 {
        return Err(GeometryError::Singular);
    }
    Ok(f / n)
}

/// Scales a line `(a, b, c)` so that `a² + b² = 1`; the zero vector when it has no direction.
fn normalise_line(l: Vector3<f64>) -> Vector3<f64> {
    let n = libm::hypot(l.x, l.y);
    if n > 0.0 && n.is_finite() && l.z.is_finite() {
        l / n
    } else {
        Vector3::zeros()
    }
}

/// The epipolar line in view B of pixel `pa` of view A: `l = F·(u_a, v_a, 1)`, scaled so that
/// `a² + b² = 1`, so that [`distance_to_line`] returns pixels.
///
/// Returns the zero vector when the line is undefined (`pa` is the epipole of view A, or a value
/// is not finite); [`distance_to_line`] reports an infinite distance to it, so a matcher rejects
/// every candidate rather than accepting all of them.
pub fn epipolar_line(f: &Matrix3<f64>, pa: &Point2<f64>) -> Vector3<f64> {
    normalise_line(f * Vector3::new(pa.x, pa.y, 1.0))
}

/// The epipolar line in view A of pixel `pb` of view B: `l = Fᵀ·(u_b, v_b, 1)`, scaled so that
/// `a² + b² = 1` (the transpose direction of [`epipolar_line`], same degenerate cases).
pub fn epipolar_line_in_a(f: &Matrix3<f64>, pb: &Point2<f64>) -> Vector3<f64> {
    normalise_line(f.transpose() * Vector3::new(pb.x, pb.y, 1.0))
}

/// Distance in pixels from pixel `p` to a line `(a, b, c)` (`a·u + b·v + c = 0`).
///
/// The line need not be normalised. Returns `f64::INFINITY` for the zero line or non-finite
/// input, so that a degenerate line never passes a distance threshold.
pub fn distance_to_line(line: &Vector3<f64>, p: &Point2<f64>) -> f64 {
    let n = libm::hypot(line.x, line.y);
    let d = (line.x * p.x + line.y * p.y + line.z).abs() / n;
    if n > 0.0 && d.is_finite() {
        d
    } else {
        f64::INFINITY
    }
}

/// The epipoles of a pair of views, homogeneous pixel coordinates: `e_a` is the image of source B in
/// view A, `e_b` the image of source A in view B (`F·e_a = 0`, `e_bᵀ·F = 0`).
///
/// Each is scaled to unit norm; its third coordinate is (near) zero when the epipole lies at
/// infinity (the other source lies in the plane of this view's source parallel to its detector),
/// so use [`epipole_pixel`] to get pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Epipoles {
    /// Image of source B in view A, homogeneous, unit norm.
    pub in_a: Vector3<f64>,
    /// Image of source A in view B, homogeneous, unit norm.
    pub in_b: Vector3<f64>,
}

/// The epipoles of views A and B (see [`Epipoles`]).
///
/// # Errors
/// [`GeometryError::NonFinite`] for non-finite cameras, [`GeometryError::Singular`] if the sources
/// coincide (closer than [`MIN_BASELINE_MM`]).
pub fn epipoles(a: &Camera, b: &Camera) -> Result<Epipoles, GeometryError> {
    let ca = a.source();
    let cb = b.source();
    if !ca.iter().chain(cb.iter()).all(|x| x.is_finite()) {
        return Err(GeometryError::NonFinite);
    }
    if (ca - cb).norm() < MIN_BASELINE_MM {
        return Err(GeometryError::Singular);
    }
    let in_a = (a.k() * a.to_camera(&cb)).normalize();
    let in_b = (b.k() * b.to_camera(&ca)).normalize();
    Ok(Epipoles { in_a, in_b })
}

/// Pixel coordinates of a homogeneous epipole, `None` when it lies at infinity (relative third
/// coordinate below `1e-12`).
pub fn epipole_pixel(e: &Vector3<f64>) -> Option<Point2<f64>> {
    let n = e.norm();
    if !n.is_finite() || n == 0.0 || e.z.abs() <= 1e-12 * n {
        return None;
    }
    Some(Point2::new(e.x / e.z, e.y / e.z))
}

/// Angle (radians, in `[0, π]`) between the central rays of two views: their optical axes, the
/// rays through the principal points. A perpendicular biplane system gives `π/2`.
pub fn central_ray_angle(a: &Camera, b: &Camera) -> f64 {
    // The optical axis in world coordinates is the third row of R (camera z axis).
    let za = a.r().row(2).transpose();
    let zb = b.r().row(2).transpose();
    let c = za.dot(&zb);
    let s = za.cross(&zb).norm();
    libm::atan2(s, c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Rotation3};

    fn cam(rx: f64, ry: f64, rz: f64, t: [f64; 3], f: f64, cx: f64, cy: f64) -> Camera {
        let r = Rotation3::from_euler_angles(rx, ry, rz).into_inner();
        let k = Matrix3::new(f, 0.5, cx, 0.0, f * 1.02, cy, 0.0, 0.0, 1.0);
        Camera::from_matrices(k, r, Vector3::from(t)).unwrap()
    }

    fn pair() -> (Camera, Camera) {
        (
            cam(0.2, -0.1, 0.05, [10.0, -5.0, 700.0], 1200.0, 130.0, 120.0),
            cam(0.1, 1.5, -0.2, [-20.0, 8.0, 650.0], 1100.0, 125.0, 133.0),
        )
    }

    #[test]
    fn constraint_and_lines_hold_for_general_views() {
        let (a, b) = pair();
        let f = fundamental_matrix(&a, &b).unwrap();
        for x in [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(30.0, -20.0, 15.0),
            Point3::new(-40.0, 10.0, -25.0),
        ] {
            let pa = a.project(&x).unwrap();
            let pb = b.project(&x).unwrap();
            let r = Vector3::new(pb.x, pb.y, 1.0).dot(&(f * Vector3::new(pa.x, pa.y, 1.0)));
            assert!(r.abs() < 1e-12, "residual {r}");
            let lb = epipolar_line(&f, &pa);
            assert!((lb.x * lb.x + lb.y * lb.y - 1.0).abs() < 1e-12);
            assert!(distance_to_line(&lb, &pb) < 1e-9);
            let la = epipolar_line_in_a(&f, &pb);
            assert!(distance_to_line(&la, &pa) < 1e-9);
            // A point 3 px off along the line normal is 3 px away.
            let off = Point2::new(pb.x + 3.0 * lb.x, pb.y + 3.0 * lb.y);
            assert!((distance_to_line(&lb, &off) - 3.0).abs() < 1e-9);
        }
    }

    #[test]
    fn epipoles_are_null_vectors_of_f() {
        let (a, b) = pair();
        let f = fundamental_matrix(&a, &b).unwrap();
        let e = epipoles(&a, &b).unwrap();
        assert!((f * e.in_a).norm() < 1e-12);
        assert!((f.transpose() * e.in_b).norm() < 1e-12);
        // Every epipolar line in B passes through the epipole of B.
        let lb = epipolar_line(&f, &Point2::new(10.0, 200.0));
        let eb = epipole_pixel(&e.in_b).unwrap();
        assert!(distance_to_line(&lb, &eb) < 1e-6);
    }

    #[test]
    fn perpendicular_views_meet_at_a_right_angle_with_finite_epipoles() {
        let k = [[1000.0, 0.0, 128.0], [0.0, 1000.0, 128.0], [0.0, 0.0, 1.0]];
        let a = Camera::new(
            k,
            [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            [0.0, 0.0, 700.0],
        )
        .unwrap();
        // B looks along +x from x = -700.
        let b = Camera::new(
            k,
            [[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]],
            [0.0, 0.0, 700.0],
        )
        .unwrap();
        assert!((central_ray_angle(&a, &b) - core::f64::consts::FRAC_PI_2).abs() < 1e-12);
        let e = epipoles(&a, &b).unwrap();
        // Source B at (-700, 0, 0) seen from A lies at depth 700: finite epipole.
        assert!(epipole_pixel(&e.in_a).is_some());
    }

    #[test]
    fn degenerate_inputs() {
        let (a, _) = pair();
        assert_eq!(fundamental_matrix(&a, &a), Err(GeometryError::Singular));
        assert_eq!(epipoles(&a, &a), Err(GeometryError::Singular));
        let zero = Vector3::zeros();
        assert_eq!(
            distance_to_line(&zero, &Point2::new(1.0, 2.0)),
            f64::INFINITY
        );
        let (a, b) = pair();
        let f = fundamental_matrix(&a, &b).unwrap();
        let l = epipolar_line(&f, &Point2::new(f64::NAN, 0.0));
        assert_eq!(l, Vector3::zeros());
        assert_eq!(epipole_pixel(&Vector3::new(1.0, 0.0, 0.0)), None);
    }
}

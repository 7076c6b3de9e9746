//! Triangulation of one world point from a pixel in each of two calibrated views.
//!
//! Three methods, selectable through [`TriangulationMethod`] for comparison:
//! - [`triangulate_dlt`]: linear triangulation (DLT, Hartley & Zisserman §12.2), conditioned by
//!   working in normalised camera coordinates (`K⁻¹·x`, which removes the pixel scale as Hartley's
//!   normalisation does) and in a world frame centred between the sources and scaled by the half
//!   baseline; solved by the SVD of the 4×4 system. The default.
//! - [`triangulate_midpoint`]: the midpoint of the shortest segment between the two back-projected
//!   rays.
//! - [`triangulate_similar_triangles`]: paper A's similar-triangles formula (eq. 12–13), kept for
//!   comparison; exact only in the geometry it assumes (see its documentation).
//!
//! Every method returns the point (millimetres, world frame) with its re-projection error in pixels
//! in each view, and rejects NaN/infinite input, (nearly) parallel rays and points behind a source.

use crate::geometry::{Camera, GeometryError};
use nalgebra::{Matrix4, Point2, Point3, Vector3, Vector4};

/// A triangulated world point.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Triangulated {
    /// The point in world coordinates, millimetres.
    pub point: Point3<f64>,
    /// Re-projection error in pixels in view A (`[0]`) and view B (`[1]`): distance between the
    /// given pixel and the projection of [`Triangulated::point`].
    pub reproj_px: [f64; 2],
}

/// Parameters of triangulation.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct TriangulateParams {
    /// Smallest accepted angle between the two rays, radians (default `1e-3`, about 0.06°).
    /// Below it the depth along the rays is ill-conditioned: a pixel error `e` (in units of the
    /// focal length) moves the point by about `e·depth/angle`. Both nearly parallel and nearly
    /// anti-parallel rays are rejected.
    pub min_ray_angle_rad: f64,
    /// Iteration cap of the 4×4 SVD of the DLT (default 256; a 4×4 system converges in a few tens).
    pub max_svd_iterations: usize,
}

impl TriangulateParams {
    /// The documented defaults.
    pub const DEFAULT: Self = Self {
        min_ray_angle_rad: 1e-3,
        max_svd_iterations: 256,
    };
}

impl Default for TriangulateParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Which triangulation method to run (for comparison; [`TriangulationMethod::Dlt`] is the default).
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum TriangulationMethod {
    /// Linear triangulation, [`triangulate_dlt`].
    #[default]
    Dlt,
    /// Midpoint of the common perpendicular of the rays, [`triangulate_midpoint`].
    Midpoint,
    /// Paper A's similar triangles (eq. 12–13), [`triangulate_similar_triangles`].
    SimilarTriangles,
}

/// Triangulates with the chosen method and default parameters.
///
/// # Errors
/// As the chosen method.
pub fn triangulate(
    method: TriangulationMethod,
    a: &Camera,
    b: &Camera,
    pa: &Point2<f64>,
    pb: &Point2<f64>,
) -> Result<Triangulated, GeometryError> {
    match method {
        TriangulationMethod::Dlt => triangulate_dlt(a, b, pa, pb),
        TriangulationMethod::Midpoint => triangulate_midpoint(a, b, pa, pb),
        TriangulationMethod::SimilarTriangles => triangulate_similar_triangles(a, b, pa, pb),
    }
}

fn finite_pixels(pa: &Point2<f64>, pb: &Point2<f64>) -> Result<(), GeometryError> {
    if pa.iter().chain(pb.iter()).all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(GeometryError::NonFinite)
    }
}

/// Rejects (anti-)parallel rays: `|d_a × d_b| < sin(min angle)` for unit directions.
fn check_ray_angle(
    da: &Vector3<f64>,
    db: &Vector3<f64>,
    params: &TriangulateParams,
) -> Result<(), GeometryError> {
    let s = da.cross(db).norm();
    if !s.is_finite() {
        return Err(GeometryError::NonFinite);
    }
    if s < libm::sin(params.min_ray_angle_rad) {
        return Err(GeometryError::ParallelRays);
    }
    Ok(())
}

/// Projects the result into both views; a point at or behind either source is an error.
fn finish(
    a: &Camera,
    b: &Camera,
    pa: &Point2<f64>,
    pb: &Point2<f64>,
    point: Point3<f64>,
) -> Result<Triangulated, GeometryError> {
    if !point.iter().all(|v| v.is_finite()) {
        return Err(GeometryError::NonFinite);
    }
    let qa = a.project(&point)?;
    let qb = b.project(&point)?;
    Ok(Triangulated {
        point,
        reproj_px: [(qa - pa).norm(), (qb - pb).norm()],
    })
}

/// Linear (DLT) triangulation with default parameters; see [`triangulate_dlt_with`].
///
/// # Errors
/// As [`triangulate_dlt_with`].
pub fn triangulate_dlt(
    a: &Camera,
    b: &Camera,
    pa: &Point2<f64>,
    pb: &Point2<f64>,
) -> Result<Triangulated, GeometryError> {
    triangulate_dlt_with(&TriangulateParams::DEFAULT, a, b, pa, pb)
}

/// Linear (DLT) triangulation of pixel `pa` in view A and `pb` in view B.
///
/// Builds the 4×4 system `[x·p₃ − p₁; y·p₃ − p₂]` of both views in normalised camera coordinates
/// and a world frame centred at the midpoint of the sources and scaled by the half baseline (so
/// every entry is of order one), scales each row to unit norm, and takes the right singular vector
/// of the smallest singular value. Work: one 4×4 SVD, at most `params.max_svd_iterations`
/// iterations.
///
/// # Errors
/// [`GeometryError::NonFinite`] for NaN/infinite pixels, [`GeometryError::ParallelRays`] when the
/// rays meet at less than `params.min_ray_angle_rad` (or the solution lies at infinity),
/// [`GeometryError::Singular`] when the sources coincide or the SVD hits its iteration cap,
/// [`GeometryError::BehindSource`] when the point lies at or behind a source.
pub fn triangulate_dlt_with(
    params: &TriangulateParams,
    a: &Camera,
    b: &Camera,
    pa: &Point2<f64>,
    pb: &Point2<f64>,
) -> Result<Triangulated, GeometryError> {
    finite_pixels(pa, pb)?;
    check_ray_angle(&a.ray_direction(pa), &b.ray_direction(pb), params)?;
    let ca = a.source();
    let cb = b.source();
    let centre = nalgebra::center(&ca, &cb);
    let scale = 0.5 * (ca - cb).norm();
    if !(scale > crate::epipolar::MIN_BASELINE_MM) {
        return Err(GeometryError::Singular);
    }
    let mut m = Matrix4::zeros();
    for (view, (cam, p)) in [(a, pa), (b, pb)].into_iter().enumerate() {
        let x = cam.k_inv() * Vector3::new(p.x, p.y, 1.0);
        let (xn, yn) = (x.x / x.z, x.y / x.z);
        // Normalised projection [σR | R·c + t] of the conditioned world frame X = c + σ·X̃.
        let r = cam.r() * scale;
        let t = cam.to_camera(&centre);
        let row = |i: usize| Vector4::new(r[(i, 0)], r[(i, 1)], r[(i, 2)], t[i]);
        let (p1, p2, p3) = (row(0), row(1), row(2));
        for (k, eq) in [p3 * xn - p1, p3 * yn - p2].into_iter().enumerate() {
            let n = eq.norm();
            if !(n > 0.0 && n.is_finite()) {
                return Err(GeometryError::Singular);
            }
            m.set_row(2 * view + k, &(eq / n).transpose());
        }
    }
    let svd = m
        .try_svd(false, true, f64::EPSILON, params.max_svd_iterations)
        .ok_or(GeometryError::Singular)?;
    let v_t = svd.v_t.ok_or(GeometryError::Singular)?;
    // Singular values are sorted in descending order: the null vector is the last row of Vᵀ.
    let h = v_t.row(3).transpose();
    let w = h[3];
    let xyz = Vector3::new(h[0], h[1], h[2]);
    // A homogeneous coordinate this small puts the point farther than ~1e12 half-baselines:
    // effectively at infinity, where the rays only meet if they are parallel.
    if !(w.abs() > 1e-12 * xyz.norm()) {
        return Err(GeometryError::ParallelRays);
    }
    let point = centre + xyz * (scale / w);
    finish(a, b, pa, pb, point)
}

/// Midpoint triangulation with default parameters; see [`triangulate_midpoint_with`].
///
/// # Errors
/// As [`triangulate_midpoint_with`].
pub fn triangulate_midpoint(
    a: &Camera,
    b: &Camera,
    pa: &Point2<f64>,
    pb: &Point2<f64>,
) -> Result<Triangulated, GeometryError> {
    triangulate_midpoint_with(&TriangulateParams::DEFAULT, a, b, pa, pb)
}

/// Midpoint triangulation: the middle of the shortest segment between the ray from source A
/// through `pa` and the ray from source B through `pb` (closed form, constant work).
///
/// # Errors
/// [`GeometryError::NonFinite`] for NaN/infinite pixels, [`GeometryError::ParallelRays`] when the
/// rays meet at less than `params.min_ray_angle_rad`, [`GeometryError::BehindSource`] when the
/// closest approach lies at or behind a source.
pub fn triangulate_midpoint_with(
    params: &TriangulateParams,
    a: &Camera,
    b: &Camera,
    pa: &Point2<f64>,
    pb: &Point2<f64>,
) -> Result<Triangulated, GeometryError> {
    finite_pixels(pa, pb)?;
    let da = a.ray_direction(pa);
    let db = b.ray_direction(pb);
    check_ray_angle(&da, &db, params)?;
    let ca = a.source();
    let cb = b.source();
    // Minimise |ca + s·da − cb − u·db|²: the 2×2 normal equations with unit directions.
    let w0 = ca - cb;
    let c = da.dot(&db);
    let (d, e) = (da.dot(&w0), db.dot(&w0));
    let den = 1.0 - c * c;
    if !(den > 0.0) {
        return Err(GeometryError::ParallelRays);
    }
    let s = (c * e - d) / den;
    let u = (e - c * d) / den;
    if !(s > 0.0 && u > 0.0) {
        return Err(GeometryError::BehindSource);
    }
    let point = nalgebra::center(&(ca + da * s), &(cb + db * u));
    finish(a, b, pa, pb, point)
}

/// Paper A's similar-triangles triangulation (its eq. 11–13), for comparison.
///
/// # The paper's formula
/// Eq. 11 maps each pixel to normalised coordinates `m = K⁻¹·(u, v, 1)`. Eq. 12 relates the
/// distance `s` between the two sources and the distance `d` between the two corresponding
/// detector points by similar triangles, `s/d = z/(SID − z)`, so the depth is `z = s·SID/(d + s)`;
/// eq. 13 places the point at `½(m_a + m_b)` with its third coordinate replaced by that depth.
///
/// # Assumptions (where the formula is exact)
/// The triangles of eq. 12 (sources and point; point and its two detector images) are similar only
/// when both views share one detector plane parallel to the baseline and the same orientation: a
/// parallel (rectified) pair whose sources are displaced along the detector, as in classic stereo.
/// The paper states it for its perpendicular biplane system, where those triangles do not exist;
/// there, and for any non-parallel pair, the result is only an approximation and can be far off
/// (our XCAT comparison quantifies it). Use [`triangulate_dlt`] for real geometry.
///
/// # How it is evaluated here
/// - Eq. 12 holds for any detector distance measured consistently (the SID cancels), so the
///   detector points are taken on each view's plane at unit distance (`D = C + Rᵀ·m`, which is
///   eq. 11's normalised plane) and `d` is the component of `D_a − D_b` along the baseline from
///   source A to source B, which equals the paper's distance when that plane lies beyond the point
///   and keeps its sign otherwise.
/// - Eq. 13 as printed leaves the first two coordinates in normalised units; they are scaled by the
///   depth `z`, the only reading that yields millimetres. The point is expressed in view A's
///   orientation (the paper's `[I|0]` view) centred at the midpoint of the sources, and mapped to
///   the world frame.
///
/// # Errors
/// [`GeometryError::NonFinite`] for NaN/infinite pixels, [`GeometryError::Singular`] when the
/// sources coincide, [`GeometryError::ParallelRays`] when `d + s` vanishes (parallel rays meet at
/// infinite depth), [`GeometryError::BehindSource`] for a non-positive depth or a result behind a
/// source.
pub fn triangulate_similar_triangles(
    a: &Camera,
    b: &Camera,
    pa: &Point2<f64>,
    pb: &Point2<f64>,
) -> Result<Triangulated, GeometryError> {
    finite_pixels(pa, pb)?;
    let ma = a.k_inv() * Vector3::new(pa.x, pa.y, 1.0);
    let mb = b.k_inv() * Vector3::new(pb.x, pb.y, 1.0);
    let ca = a.source();
    let cb = b.source();
    let baseline = cb - ca;
    let s = baseline.norm();
    if !(s > crate::epipolar::MIN_BASELINE_MM) {
        return Err(GeometryError::Singular);
    }
    let da = ca + a.r().transpose() * ma;
    let db = cb + b.r().transpose() * mb;
    let d = (da - db).dot(&baseline) / s;
    let den = d + s;
    // Relative to the baseline, a vanishing `d + s` means parallel rays (depth → ∞).
    if !(den.abs() > 1e-12 * s) {
        return Err(GeometryError::ParallelRays);
    }
    // Unit detector distance: z = s·SID/(d + s) with SID = 1.
    let z = s / den;
    if !(z > 0.0) {
        return Err(GeometryError::BehindSource);
    }
    let mid = (ma + mb) * 0.5;
    let local = Vector3::new(mid.x * z, mid.y * z, z);
    let point = nalgebra::center(&ca, &cb) + a.r().transpose() * local;
    finish(a, b, pa, pb, point)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Rotation3};

    fn k(f: f64) -> [[f64; 3]; 3] {
        [[f, 0.0, 128.0], [0.0, f, 128.0], [0.0, 0.0, 1.0]]
    }
    const ID: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

    /// Perpendicular biplane: A looks along +z from z = -700, B along +x from x = -650.
    fn biplane() -> (Camera, Camera) {
        let a = Camera::new(k(1000.0), ID, [0.0, 0.0, 700.0]).unwrap();
        let b = Camera::new(
            k(1100.0),
            [[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]],
            [0.0, 0.0, 650.0],
        )
        .unwrap();
        (a, b)
    }

    #[test]
    fn dlt_and_midpoint_recover_points_of_a_general_pair() {
        let ra = Rotation3::from_euler_angles(0.3, -0.2, 0.1).into_inner();
        let rb = Rotation3::from_euler_angles(-0.1, 1.2, 0.4).into_inner();
        let kk = Matrix3::new(1200.0, 0.3, 140.0, 0.0, 1180.0, 120.0, 0.0, 0.0, 1.0);
        let a = Camera::from_matrices(kk, ra, Vector3::new(5.0, -3.0, 800.0)).unwrap();
        let b = Camera::from_matrices(kk, rb, Vector3::new(-12.0, 7.0, 600.0)).unwrap();
        let x = Point3::new(12.5, -30.0, 44.0);
        let (pa, pb) = (a.project(&x).unwrap(), b.project(&x).unwrap());
        for m in [TriangulationMethod::Dlt, TriangulationMethod::Midpoint] {
            let r = triangulate(m, &a, &b, &pa, &pb).unwrap();
            assert!((r.point - x).norm() < 1e-9, "{m:?}: {:?}", r.point);
            assert!(r.reproj_px[0] < 1e-9 && r.reproj_px[1] < 1e-9);
        }
    }

    #[test]
    fn reprojection_error_reports_pixel_noise() {
        let (a, b) = biplane();
        let x = Point3::new(10.0, 20.0, -5.0);
        // A vertical shift leaves the epipolar line of this rig, so no 3D point explains it.
        let pa = a.project(&x).unwrap() + nalgebra::Vector2::new(0.0, 2.0);
        let pb = b.project(&x).unwrap();
        let r = triangulate_dlt(&a, &b, &pa, &pb).unwrap();
        assert!(r.reproj_px[0] > 0.5 && r.reproj_px[0] < 2.0 + 1e-9);
        assert!((r.point - x).norm() < 1.0);
    }

    #[test]
    fn errors() {
        let (a, b) = biplane();
        let p = Point2::new(128.0, 128.0);
        let nan = Point2::new(f64::NAN, 1.0);
        for m in [
            TriangulationMethod::Dlt,
            TriangulationMethod::Midpoint,
            TriangulationMethod::SimilarTriangles,
        ] {
            assert_eq!(
                triangulate(m, &a, &b, &nan, &p),
                Err(GeometryError::NonFinite)
            );
            assert_eq!(
                triangulate(m, &a, &b, &p, &Point2::new(1.0, f64::INFINITY)),
                Err(GeometryError::NonFinite)
            );
        }
        // Two views 0.01° apart around a common point: near-parallel rays.
        let r = Rotation3::from_euler_angles(0.0, 1.745e-4, 0.0).into_inner();
        let c = Camera::from_matrices(Matrix3::from_fn(|i, j| k(1000.0)[i][j]), r, {
            Vector3::new(0.0, 0.0, 700.0)
        })
        .unwrap();
        let x = Point3::new(1.0, 2.0, 3.0);
        let (pa, pc) = (a.project(&x).unwrap(), c.project(&x).unwrap());
        assert_eq!(
            triangulate_dlt(&a, &c, &pa, &pc),
            Err(GeometryError::ParallelRays)
        );
        assert_eq!(
            triangulate_midpoint(&a, &c, &pa, &pc),
            Err(GeometryError::ParallelRays)
        );
        // Opposite views (180° apart, as XCAT frames 1 and 19): the central rays are anti-parallel.
        let opposite = Camera::new(
            k(1000.0),
            [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]],
            [0.0, 0.0, 700.0],
        )
        .unwrap();
        for m in [TriangulationMethod::Dlt, TriangulationMethod::Midpoint] {
            assert_eq!(
                triangulate(m, &a, &opposite, &p, &p),
                Err(GeometryError::ParallelRays)
            );
        }
        // Rays that cross behind source A: A's ray through its centre (the z axis) and a ray of B
        // aimed at a point behind source A.
        let behind = Point3::new(0.0, 0.0, -900.0);
        let pb = b.project(&behind).unwrap();
        assert_eq!(
            triangulate_dlt(&a, &b, &p, &pb),
            Err(GeometryError::BehindSource)
        );
        assert_eq!(
            triangulate_midpoint(&a, &b, &p, &pb),
            Err(GeometryError::BehindSource)
        );
        // Coincident sources.
        assert_eq!(
            triangulate_similar_triangles(&a, &a, &p, &p),
            Err(GeometryError::Singular)
        );
    }

    #[test]
    fn similar_triangles_exact_for_a_parallel_pair() {
        // The geometry eq. 12 assumes: same orientation, sources 300 mm apart along x, both looking
        // along z at a common detector plane.
        let a = Camera::new(k(1000.0), ID, [150.0, 0.0, 700.0]).unwrap();
        let b = Camera::new(k(1000.0), ID, [-150.0, 0.0, 700.0]).unwrap();
        for x in [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(25.0, -40.0, 60.0),
            Point3::new(-70.0, 15.0, -120.0),
        ] {
            let (pa, pb) = (a.project(&x).unwrap(), b.project(&x).unwrap());
            let r = triangulate_similar_triangles(&a, &b, &pa, &pb).unwrap();
            assert!((r.point - x).norm() < 1e-9, "{:?} vs {x:?}", r.point);
        }
    }

    #[test]
    fn similar_triangles_is_only_approximate_for_perpendicular_planes() {
        // The paper applies the formula to perpendicular planes, where its triangles do not exist:
        // it must not be mistaken for an exact method there.
        let (a, b) = biplane();
        let x = Point3::new(20.0, -10.0, 30.0);
        let (pa, pb) = (a.project(&x).unwrap(), b.project(&x).unwrap());
        let exact = triangulate_dlt(&a, &b, &pa, &pb).unwrap();
        assert!((exact.point - x).norm() < 1e-9);
        match triangulate_similar_triangles(&a, &b, &pa, &pb) {
            Ok(r) => assert!((r.point - x).norm() > 1.0),
            Err(e) => assert_eq!(e, GeometryError::BehindSource),
        }
    }
}

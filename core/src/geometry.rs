//! The camera model of the calibration contract.
//!
//! A view maps a world point `X` (millimetres) to camera coordinates `x = R·X + t` (the X-ray
//! source at the origin, `z` towards the detector) and to pixels `u = fx·x/z + cx` (column),
//! `v = fy·y/z + cy` (row), with a general upper-triangular `K`. Pixel centres sit at integer
//! coordinates. Geometry is computed in `f64`: sub-micrometre accuracy matters more than speed here.

use core::fmt;
use nalgebra::{Matrix3, Matrix3x4, Point2, Point3, Vector3};

/// Why a camera or a geometric computation was rejected.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum GeometryError {
    /// A NaN or infinite value in the input.
    NonFinite,
    /// `K` is not of the form `[[fx, s, cx], [0, fy, cy], [0, 0, 1]]` with `fx, fy > 0`.
    BadIntrinsics,
    /// `K` is singular (a zero focal length) or too close to singular to invert in `f64`.
    SingularIntrinsics,
    /// `R` is not a rotation (orthonormal with determinant +1, within 1e-6).
    NotARotation,
    /// The point lies at or behind the X-ray source of a view.
    BehindSource,
    /// A linear system was singular (degenerate configuration).
    Singular,
    /// The two rays are (nearly) parallel: depth cannot be recovered.
    ParallelRays,
}

impl fmt::Display for GeometryError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::NonFinite => "non-finite value in geometry",
            Self::BadIntrinsics => {
                "intrinsic matrix K is not [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0"
            }
            Self::SingularIntrinsics => "intrinsic matrix K is singular",
            Self::NotARotation => "R is not a rotation matrix",
            Self::BehindSource => "point lies behind the X-ray source",
            Self::Singular => "singular linear system",
            Self::ParallelRays => "rays are nearly parallel",
        })
    }
}

impl core::error::Error for GeometryError {}

/// One calibrated view (pinhole model with the X-ray source at the centre of projection).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Camera {
    k: Matrix3<f64>,
    k_inv: Matrix3<f64>,
    r: Matrix3<f64>,
    t: Vector3<f64>,
}

fn all_finite<const N: usize>(v: &[f64; N]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl Camera {
    /// Builds a camera from `K`, `R` and `t` (rows of `K` and `R` as arrays), validating them.
    pub fn new(k: [[f64; 3]; 3], r: [[f64; 3]; 3], t: [f64; 3]) -> Result<Self, GeometryError> {
        if !k.iter().all(all_finite) || !r.iter().all(all_finite) || !all_finite(&t) {
            return Err(GeometryError::NonFinite);
        }
        let k = Matrix3::from_fn(|i, j| k[i][j]);
        let r = Matrix3::from_fn(|i, j| r[i][j]);
        let t = Vector3::new(t[0], t[1], t[2]);
        Self::from_matrices(k, r, t)
    }

    /// Builds a camera from nalgebra matrices, validating them.
    pub fn from_matrices(
        k: Matrix3<f64>,
        r: Matrix3<f64>,
        t: Vector3<f64>,
    ) -> Result<Self, GeometryError> {
        if !k
            .iter()
            .chain(r.iter())
            .chain(t.iter())
            .all(|x| x.is_finite())
        {
            return Err(GeometryError::NonFinite);
        }
        let tol = 1e-9 * k[(0, 0)].abs().max(1.0);
        if k[(1, 0)].abs() > tol
            || k[(2, 0)].abs() > tol
            || k[(2, 1)].abs() > tol
            || (k[(2, 2)] - 1.0).abs() > 1e-9
        {
            return Err(GeometryError::BadIntrinsics);
        }
        if k[(0, 0)] == 0.0 || k[(1, 1)] == 0.0 {
            return Err(GeometryError::SingularIntrinsics);
        }
        if k[(0, 0)] < 0.0 || k[(1, 1)] < 0.0 {
            return Err(GeometryError::BadIntrinsics);
        }
        // A focal length so small that K⁻¹ overflows is as useless as a zero one.
        let k_inv = k
            .try_inverse()
            .filter(|m| m.iter().all(|v| v.is_finite()))
            .ok_or(GeometryError::SingularIntrinsics)?;
        let ortho = (r.transpose() * r - Matrix3::identity()).abs().max();
        if ortho > 1e-6 || (r.determinant() - 1.0).abs() > 1e-6 {
            return Err(GeometryError::NotARotation);
        }
        Ok(Self { k, k_inv, r, t })
    }

    /// The intrinsic matrix `K`.
    pub fn k(&self) -> &Matrix3<f64> {
        &self.k
    }

    /// The inverse of `K`.
    pub fn k_inv(&self) -> &Matrix3<f64> {
        &self.k_inv
    }

    /// The rotation `R` (world to camera).
    pub fn r(&self) -> &Matrix3<f64> {
        &self.r
    }

    /// The translation `t` (world to camera), millimetres.
    pub fn t(&self) -> &Vector3<f64> {
        &self.t
    }

    /// The 3×4 projection matrix `P = K·[R | t]`.
    pub fn projection_matrix(&self) -> Matrix3x4<f64> {
        let mut rt = Matrix3x4::zeros();
        rt.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.r);
        rt.set_column(3, &self.t);
        self.k * rt
    }

    /// The X-ray source position in world coordinates, `−Rᵀ·t`, millimetres.
    pub fn source(&self) -> Point3<f64> {
        Point3::from(-(self.r.transpose() * self.t))
    }

    /// World point to camera coordinates `R·X + t`.
    pub fn to_camera(&self, x: &Point3<f64>) -> Vector3<f64> {
        self.r * x.coords + self.t
    }

    /// Projects a world point to pixel coordinates `(u, v)` (column, row).
    pub fn project(&self, x: &Point3<f64>) -> Result<Point2<f64>, GeometryError> {
        let c = self.to_camera(x);
        if !c.iter().all(|v| v.is_finite()) {
            return Err(GeometryError::NonFinite);
        }
        if c.z <= 0.0 {
            return Err(GeometryError::BehindSource);
        }
        let p = self.k * (c / c.z);
        // A point almost in the source plane projects beyond the range of f64.
        if !(p.x.is_finite() && p.y.is_finite()) {
            return Err(GeometryError::NonFinite);
        }
        Ok(Point2::new(p.x, p.y))
    }

    /// Unit direction (world coordinates) of the ray from the source through pixel `(u, v)`,
    /// pointing away from the source towards the detector. NaN for a non-finite pixel (callers
    /// validate pixels first, as the triangulation functions do).
    pub fn ray_direction(&self, pixel: &Point2<f64>) -> Vector3<f64> {
        let d_cam = self.k_inv * Vector3::new(pixel.x, pixel.y, 1.0);
        (self.r.transpose() * d_cam).normalize()
    }
}

/// The two calibrated views of a biplane system, planes A and B.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct BiplaneGeometry {
    /// Plane A.
    pub a: Camera,
    /// Plane B.
    pub b: Camera,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> Camera {
        Camera::new(
            [[1000.0, 0.0, 128.0], [0.0, 1000.0, 128.0], [0.0, 0.0, 1.0]],
            [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            [0.0, 0.0, 300.0],
        )
        .unwrap()
    }

    #[test]
    fn projects_by_contract() {
        let c = cam();
        let p = c.project(&Point3::new(3.0, -6.0, 0.0)).unwrap();
        assert!((p.x - (1000.0 * 3.0 / 300.0 + 128.0)).abs() < 1e-12);
        assert!((p.y - (1000.0 * -6.0 / 300.0 + 128.0)).abs() < 1e-12);
        assert_eq!(
            c.project(&Point3::new(0.0, 0.0, -400.0)),
            Err(GeometryError::BehindSource)
        );
        // Exactly in the source plane (z = 0 in camera coordinates).
        assert_eq!(
            c.project(&Point3::new(5.0, 0.0, -300.0)),
            Err(GeometryError::BehindSource)
        );
        assert_eq!(
            c.project(&Point3::new(f64::NAN, 0.0, 0.0)),
            Err(GeometryError::NonFinite)
        );
        // Just in front of the source plane, far off axis: the pixel overflows f64.
        assert_eq!(
            c.project(&Point3::new(1e300, 0.0, -300.0 + 1e-10)),
            Err(GeometryError::NonFinite)
        );
        assert_eq!(c.source(), Point3::new(0.0, 0.0, -300.0));
    }

    #[test]
    fn rejects_bad_input() {
        let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        let k = [[1000.0, 0.0, 128.0], [0.0, 1000.0, 128.0], [0.0, 0.0, 1.0]];
        assert_eq!(
            Camera::new(k, id, [f64::NAN, 0.0, 0.0]),
            Err(GeometryError::NonFinite)
        );
        assert_eq!(
            Camera::new([[0.0; 3], [0.0; 3], [0.0, 0.0, 1.0]], id, [0.0; 3]),
            Err(GeometryError::SingularIntrinsics)
        );
        // Singular K: zero fy.
        let zero_fy = [[1000.0, 0.0, 128.0], [0.0, 0.0, 128.0], [0.0, 0.0, 1.0]];
        assert_eq!(
            Camera::new(zero_fy, id, [0.0; 3]),
            Err(GeometryError::SingularIntrinsics)
        );
        // Invertible in exact arithmetic, but K⁻¹ overflows f64.
        let tiny = [[1e-200, 0.0, 1e200], [0.0, 1e-200, 0.0], [0.0, 0.0, 1.0]];
        assert_eq!(
            Camera::new(tiny, id, [0.0; 3]),
            Err(GeometryError::SingularIntrinsics)
        );
        // Malformed K: negative focal length, non-zero lower triangle, K[2][2] != 1.
        for bad in [
            [[-1000.0, 0.0, 128.0], [0.0, 1000.0, 128.0], [0.0, 0.0, 1.0]],
            [[1000.0, 0.0, 128.0], [3.0, 1000.0, 128.0], [0.0, 0.0, 1.0]],
            [[1000.0, 0.0, 128.0], [0.0, 1000.0, 128.0], [0.0, 0.0, 2.0]],
        ] {
            assert_eq!(
                Camera::new(bad, id, [0.0; 3]),
                Err(GeometryError::BadIntrinsics)
            );
        }
        for inf in [f64::INFINITY, f64::NEG_INFINITY, f64::NAN] {
            let mut kk = k;
            kk[0][2] = inf;
            assert_eq!(Camera::new(kk, id, [0.0; 3]), Err(GeometryError::NonFinite));
            let mut rr = id;
            rr[1][1] = inf;
            assert_eq!(Camera::new(k, rr, [0.0; 3]), Err(GeometryError::NonFinite));
        }
        let reflection = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]];
        assert_eq!(
            Camera::new(k, reflection, [0.0; 3]),
            Err(GeometryError::NotARotation)
        );
        let skewed = [[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        assert_eq!(
            Camera::new(k, skewed, [0.0; 3]),
            Err(GeometryError::NotARotation)
        );
    }
}

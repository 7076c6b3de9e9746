//! Decomposition of a 3×4 projection matrix `P = λ·K·[R | t]` into the calibration contract's
//! `K`, `R` and `t` (RQ decomposition), for systems that hand out projection matrices.
//!
//! The result has `K` upper triangular with a positive diagonal and `K[2][2] = 1`, `R` a rotation
//! (determinant +1) and `t` in the units of `P`'s world frame. `P` is only defined up to scale,
//! sign included; the sign is fixed so that `det(M) > 0` for `M = P[:, 0..3]`, which puts the
//! points a real camera sees in front of its source (positive depth, Hartley & Zisserman §6.2.3).

use crate::geometry::{Camera, GeometryError};
use nalgebra::{Matrix3, Matrix3x4, Vector3};

/// `K`, `R` and `t` of a decomposed projection matrix (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct KRt {
    /// Intrinsics: upper triangular, positive diagonal, `K[2][2] = 1`.
    pub k: Matrix3<f64>,
    /// Rotation world → camera, determinant +1.
    pub r: Matrix3<f64>,
    /// Translation world → camera, in the units of `P`'s world frame (millimetres by contract).
    pub t: Vector3<f64>,
}

/// Relative size of `det(M)` against `‖M‖³` below which `M` counts as singular.
const SINGULAR_REL_DET: f64 = 1e-12;

/// RQ decomposition of a 3×3 matrix, `m = U·Q` with `U` upper triangular and `Q` orthogonal,
/// via the QR decomposition of the row-reversed transpose (no iteration: three Householder steps).
pub fn rq3(m: &Matrix3<f64>) -> (Matrix3<f64>, Matrix3<f64>) {
    // J reverses rows: J·m flips rows, m·J flips columns, J² = I.
    let j = Matrix3::new(0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0);
    let qr = (j * m).transpose().qr();
    let (q, u) = (qr.q(), qr.r());
    // (J·m)ᵀ = Q·U ⇒ m = J·Uᵀ·Qᵀ = (J·Uᵀ·J)·(J·Qᵀ).
    (j * u.transpose() * j, j * q.transpose())
}

/// Decomposes `P = λ·K·[R | t]` into `K`, `R`, `t` (see [`KRt`]).
///
/// # Errors
/// [`GeometryError::NonFinite`] for NaN/infinite entries, [`GeometryError::Singular`] if the left
/// 3×3 block of `P` is singular (not a finite pinhole camera).
pub fn decompose_projection(p: &Matrix3x4<f64>) -> Result<KRt, GeometryError> {
    if !p.iter().all(|v| v.is_finite()) {
        return Err(GeometryError::NonFinite);
    }
    let mut p = *p;
    let m: Matrix3<f64> = p.fixed_view::<3, 3>(0, 0).into_owned();
    let det = m.determinant();
    let norm = m.norm();
    if !(det.abs() > SINGULAR_REL_DET * norm * norm * norm) {
        return Err(GeometryError::Singular);
    }
    if det < 0.0 {
        p = -p;
    }
    let m: Matrix3<f64> = p.fixed_view::<3, 3>(0, 0).into_owned();
    let (u, q) = rq3(&m);
    // D = diag(sign(U_ii)) makes the diagonal positive: m = (U·D)·(D·Q) since D² = I.
    let mut d = Matrix3::identity();
    for i in 0..3 {
        if u[(i, i)] < 0.0 {
            d[(i, i)] = -1.0;
        } else if u[(i, i)] == 0.0 {
            return Err(GeometryError::Singular);
        }
    }
    let k_raw = u * d;
    let r = d * q;
    let k_inv = k_raw.try_inverse().ok_or(GeometryError::Singular)?;
    let t = k_inv * p.column(3);
    let mut k = k_raw / k_raw[(2, 2)];
    // Structurally zero below the diagonal; drop the rounding residue so K matches the contract.
    k[(1, 0)] = 0.0;
    k[(2, 0)] = 0.0;
    k[(2, 1)] = 0.0;
    k[(2, 2)] = 1.0;
    Ok(KRt { k, r, t })
}

/// Builds a validated [`Camera`] from a 3×4 projection matrix (decomposed by
/// [`decompose_projection`]).
///
/// # Errors
/// As [`decompose_projection`] and [`Camera::from_matrices`].
pub fn camera_from_projection(p: &Matrix3x4<f64>) -> Result<Camera, GeometryError> {
    let krt = decompose_projection(p)?;
    Camera::from_matrices(krt.k, krt.r, krt.t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    #[test]
    fn rq_of_a_general_matrix() {
        let m = Matrix3::new(3.0, -1.0, 2.0, 0.5, 4.0, -2.0, 1.0, 1.0, 1.0);
        let (u, q) = rq3(&m);
        assert!((u * q - m).norm() < 1e-12);
        assert!((q * q.transpose() - Matrix3::identity()).norm() < 1e-12);
        assert!(u[(1, 0)].abs() < 1e-12 && u[(2, 0)].abs() < 1e-12 && u[(2, 1)].abs() < 1e-12);
    }

    #[test]
    fn recovers_k_r_t_for_any_scale_and_sign() {
        let k = Matrix3::new(1194.0, 0.7, 12.0, 0.0, 1180.0, -8.0, 0.0, 0.0, 1.0);
        let r = Rotation3::from_euler_angles(0.4, -1.1, 2.5).into_inner();
        let t = Vector3::new(3.0, -40.0, 765.0);
        let cam = Camera::from_matrices(k, r, t).unwrap();
        for lambda in [1.0, -1.0, 1e-3, -250.0] {
            let krt = decompose_projection(&(cam.projection_matrix() * lambda)).unwrap();
            assert!((krt.k - k).norm() < 1e-9, "{}", krt.k);
            assert!((krt.r - r).norm() < 1e-12);
            assert!((krt.t - t).norm() < 1e-9);
            assert!((krt.r.determinant() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn rejects_bad_matrices() {
        let mut p = Matrix3x4::identity();
        p[(0, 3)] = f64::NAN;
        assert_eq!(decompose_projection(&p), Err(GeometryError::NonFinite));
        let mut p = Matrix3x4::identity();
        p[(2, 2)] = 0.0;
        assert_eq!(decompose_projection(&p), Err(GeometryError::Singular));
        assert_eq!(
            decompose_projection(&Matrix3x4::zeros()),
            Err(GeometryError::Singular)
        );
    }
}

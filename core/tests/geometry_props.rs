//! Property tests of the geometry: random general biplane geometries (random rotations for both
//! views, random intrinsics with skew, sources 500–1200 mm from a random target), random points in
//! front of both sources.
//!
//! - projection then DLT or midpoint triangulation returns the point within 1e-6 mm;
//! - the fundamental matrix satisfies `x_bᵀ·F·x_a = 0` (and the epipolar distance is ~0 px);
//! - a 3×4 projection matrix, scaled by any non-zero factor, decomposes back into `K`, `R`, `t`.

use nalgebra::{Matrix3, Point3, UnitQuaternion, Vector3, Vector4};
use proptest::prelude::*;
use vesselnav_core::epipolar::{
    distance_to_line, epipolar_line, epipolar_line_in_a, epipole_pixel, epipoles,
    fundamental_matrix,
};
use vesselnav_core::geometry::{Camera, GeometryError};
use vesselnav_core::projection::decompose_projection;
use vesselnav_core::triangulate::{triangulate_dlt, triangulate_midpoint};

/// Accuracy the issue asks for, millimetres.
const TOL_MM: f64 = 1e-6;
/// Views whose optical axes are closer than this to parallel or anti-parallel are skipped: that
/// case is the `ParallelRays` error, tested on its own.
const MIN_AXIS_ANGLE_DEG: f64 = 10.0;

/// A random view: rotation from a random unit quaternion, the source `dist` mm from `target`
/// along the view's optical axis, random intrinsics.
#[derive(Debug, Clone)]
struct ViewSpec {
    q: [f64; 4],
    dist: f64,
    target: [f64; 3],
    f: f64,
    aspect: f64,
    skew: f64,
    c: [f64; 2],
}

fn view_spec() -> impl Strategy<Value = ViewSpec> {
    (
        prop::array::uniform4(-1.0f64..1.0),
        500.0f64..1200.0,
        prop::array::uniform3(-20.0f64..20.0),
        800.0f64..2500.0,
        0.9f64..1.1,
        -2.0f64..2.0,
        prop::array::uniform2(0.0f64..1024.0),
    )
        .prop_filter("quaternion away from zero", |v| {
            Vector4::from(v.0).norm() > 0.1
        })
        .prop_map(|(q, dist, target, f, aspect, skew, c)| ViewSpec {
            q,
            dist,
            target,
            f,
            aspect,
            skew,
            c,
        })
}

fn camera(v: &ViewSpec) -> Camera {
    let q =
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(v.q[0], v.q[1], v.q[2], v.q[3]));
    let r = q.to_rotation_matrix().into_inner();
    // The optical axis (camera z) in world coordinates is the third row of R.
    let axis = r.row(2).transpose();
    let source = Vector3::from(v.target) - axis * v.dist;
    let t = -(r * source);
    let k = Matrix3::new(
        v.f,
        v.skew,
        v.c[0],
        0.0,
        v.f * v.aspect,
        v.c[1],
        0.0,
        0.0,
        1.0,
    );
    Camera::from_matrices(k, r, t).expect("valid random camera")
}

fn axis_angle_deg(a: &Camera, b: &Camera) -> f64 {
    vesselnav_core::epipolar::central_ray_angle(a, b).to_degrees()
}

fn well_separated(a: &Camera, b: &Camera) -> bool {
    let ang = axis_angle_deg(a, b);
    ang > MIN_AXIS_ANGLE_DEG && ang < 180.0 - MIN_AXIS_ANGLE_DEG
}

fn points() -> impl Strategy<Value = Vec<[f64; 3]>> {
    prop::collection::vec(prop::array::uniform3(-60.0f64..60.0), 1..8)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn dlt_and_midpoint_invert_projection(va in view_spec(), vb in view_spec(), xs in points()) {
        let (a, b) = (camera(&va), camera(&vb));
        prop_assume!(well_separated(&a, &b));
        for x in xs {
            let x = Point3::from(x);
            let pa = a.project(&x).unwrap();
            let pb = b.project(&x).unwrap();
            let dlt = triangulate_dlt(&a, &b, &pa, &pb).unwrap();
            prop_assert!((dlt.point - x).norm() < TOL_MM, "DLT off by {} mm", (dlt.point - x).norm());
            prop_assert!(dlt.reproj_px[0] < 1e-6 && dlt.reproj_px[1] < 1e-6);
            let mid = triangulate_midpoint(&a, &b, &pa, &pb).unwrap();
            prop_assert!((mid.point - x).norm() < TOL_MM, "midpoint off by {} mm", (mid.point - x).norm());
        }
    }

    #[test]
    fn fundamental_matrix_constraint_holds(va in view_spec(), vb in view_spec(), xs in points()) {
        let (a, b) = (camera(&va), camera(&vb));
        prop_assume!(well_separated(&a, &b));
        let f = fundamental_matrix(&a, &b).unwrap();
        prop_assert!((f.norm() - 1.0).abs() < 1e-12);
        let e = epipoles(&a, &b).unwrap();
        prop_assert!((f * e.in_a).norm() < 1e-9);
        prop_assert!((f.transpose() * e.in_b).norm() < 1e-9);
        for x in xs {
            let x = Point3::from(x);
            let pa = a.project(&x).unwrap();
            let pb = b.project(&x).unwrap();
            let ha = Vector3::new(pa.x, pa.y, 1.0);
            let hb = Vector3::new(pb.x, pb.y, 1.0);
            let residual = hb.dot(&(f * ha));
            // Unit-norm F: the residual scales with the homogeneous pixel vectors.
            prop_assert!(residual.abs() <= 1e-12 * ha.norm() * hb.norm(), "x_b^T F x_a = {residual}");
            prop_assert!(distance_to_line(&epipolar_line(&f, &pa), &pb) < 1e-6);
            prop_assert!(distance_to_line(&epipolar_line_in_a(&f, &pb), &pa) < 1e-6);
            // Every epipolar line of B passes through B's epipole (when it is finite).
            if let Some(eb) = epipole_pixel(&e.in_b) {
                let l = epipolar_line(&f, &pa);
                let scale = 1.0 + eb.coords.norm();
                prop_assert!(distance_to_line(&l, &eb) < 1e-6 * scale);
            }
        }
    }

    #[test]
    fn projection_matrix_decomposes_back(v in view_spec(), lambda in prop_oneof![-1e3f64..-1e-3, 1e-3f64..1e3]) {
        let cam = camera(&v);
        let krt = decompose_projection(&(cam.projection_matrix() * lambda)).unwrap();
        prop_assert!((krt.k - cam.k()).norm() < 1e-9 * cam.k().norm());
        prop_assert!((krt.r - cam.r()).norm() < 1e-9);
        prop_assert!((krt.t - cam.t()).norm() < 1e-9 * (1.0 + cam.t().norm()));
    }

    #[test]
    fn points_behind_a_source_are_rejected(v in view_spec(), back in 1.0f64..2000.0) {
        let cam = camera(&v);
        // A point on the optical axis behind the source.
        let axis = cam.r().row(2).transpose();
        let x = cam.source() - axis * back;
        prop_assert_eq!(cam.project(&x), Err(GeometryError::BehindSource));
    }
}

//! The XCAT digital-phantom oracle (19 views with 3×4 projection matrices, a 100-point centerline
//! and its exact 2D projections in detector millimetres): decomposing the matrices and
//! triangulating pairs of views recovers the centerline. Skips, with a message, when the data
//! folder (`../shared/data/real/…` from the repository root, or `$VESSELNAV_REAL_DATA/…`) is absent.
//!
//! The bounds are measured (`vesselnav xcat-check`): the files carry 8 decimals, so the 2D points
//! are exact to ~1e-8 mm on the detector and the 3D points to ~5e-9 mm; the worst DLT and midpoint
//! error over the 169 pairs 10°–170° apart is 3.7e-8 mm (at 10°), and 1.6e-6 mm for the opposite
//! pair 1–19, whose rays meet at just above the 1e-3 rad limit near the axis.

use nalgebra::Point2;
use std::path::Path;
use vesselnav_core::geometry::{BiplaneGeometry, GeometryError};
use vesselnav_core::triangulate::{triangulate, TriangulationMethod};
use vesselnav_drivers::calib::CalibrationFile;
use vesselnav_firmware_host::xcat::{self, Oracle, Units};

/// `K` and the source distance from the rounded matrices: the 8-decimal rotation entries of `P`
/// put ~3e-9 relative error on them (measured worst: 3.9e-6 mm, on a 1194 mm focal length).
const MAX_K_MM: f64 = 1e-5;
/// DLT and midpoint, pairs 10°–170° apart (measured worst: 3.7e-8 mm).
const MAX_ERR_MM: f64 = 1e-7;
/// The opposite pair 1–19 (measured worst over its accepted points: 1.6e-6 mm).
const MAX_ERR_OPPOSITE_MM: f64 = 5e-6;
/// Re-projection of the centerline through the decomposed cameras (the files' rounding: 1.3e-8 mm).
const MAX_REPROJ_MM: f64 = 5e-8;

fn oracle() -> Option<Oracle> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let dir = xcat::default_dir(root);
    if !dir.is_dir() {
        println!(
            "skipping the XCAT oracle test: {} is absent (set {} to the real-data root)",
            dir.display(),
            xcat::REAL_DATA_ENV
        );
        return None;
    }
    Some(Oracle::load(&dir).expect("the XCAT oracle reads"))
}

#[test]
fn projection_matrices_decompose_into_the_xcat_c_arm() {
    let Some(o) = oracle() else { return };
    assert_eq!(
        (o.views.len(), o.centerline.len()),
        (xcat::VIEWS, xcat::POINTS)
    );
    for v in &o.views {
        let cam = v.camera(Units::DetectorMm).unwrap();
        // Detector millimetres: focal length = SID, principal point at the detector centre.
        let k = cam.k();
        let dk = [
            k[(0, 0)] - 1194.0,
            k[(1, 1)] - 1194.0,
            k[(0, 1)],
            k[(0, 2)],
            k[(1, 2)],
        ];
        assert!(
            dk.iter().all(|e| e.abs() < MAX_K_MM),
            "frame {}: {dk:?}",
            v.frame
        );
        // The source lies at the source-to-isocentre distance from the world origin.
        let d = v.detector.expect("Params file present");
        let ds = cam.source().coords.norm() - d.sod_mm;
        assert!(ds.abs() < MAX_K_MM, "frame {}: {ds:e}", v.frame);
        assert_eq!((d.size_px, d.spacing_mm), ([960, 960], [0.184, 0.184]));
        for (x, p) in o.centerline.iter().zip(&v.points_mm) {
            let q = cam.project(x).unwrap();
            assert!(
                (q - p).norm() < MAX_REPROJ_MM,
                "frame {}: {}",
                v.frame,
                (q - p).norm()
            );
        }
    }
}

#[test]
fn triangulating_pairs_recovers_the_centerline() {
    let Some(o) = oracle() else { return };
    let rows = xcat::evaluate_all(&o, Units::DetectorMm).unwrap();
    assert_eq!(rows.len(), xcat::VIEWS * (xcat::VIEWS - 1) / 2);
    let mut worst: f64 = 0.0;
    for r in &rows {
        let opposite = r.angle_deg > 179.0;
        for (m, e) in r.methods.iter().take(2).enumerate() {
            let tag = format!("{}-{} method {m}", r.frames[0], r.frames[1]);
            if opposite {
                // Sources 180° apart: the rays of points near the common axis are (anti-)parallel.
                assert_eq!(e.first_failure, Some(GeometryError::ParallelRays), "{tag}");
                assert!(e.ok >= 90 && e.ok < xcat::POINTS, "{tag}: {} ok", e.ok);
                assert!(e.max_mm < MAX_ERR_OPPOSITE_MM, "{tag}: {:e} mm", e.max_mm);
            } else {
                assert_eq!(e.ok, xcat::POINTS, "{tag}: {:?}", e.first_failure);
                assert!(e.max_mm < MAX_ERR_MM, "{tag}: {:e} mm", e.max_mm);
                worst = worst.max(e.max_mm);
            }
        }
        assert!(r.methods[0].max_reproj < MAX_REPROJ_MM);
        // Paper A's similar triangles assume a parallel pair; on this converging C-arm they are
        // off by tens to hundreds of millimetres (kept for comparison only).
        let st = &r.methods[2];
        assert!(
            st.ok == 0 || st.mean_mm > 10.0,
            "{}-{}",
            r.frames[0],
            r.frames[1]
        );
    }
    println!("XCAT: worst DLT/midpoint error over pairs 10-170 deg apart: {worst:.2e} mm");
}

#[test]
fn pixel_units_give_the_same_points() {
    let Some(o) = oracle() else { return };
    for (i, j) in [(0, 1), (0, 9), (4, 13), (17, 18)] {
        let mm = xcat::evaluate_pair(&o, i, j, Units::DetectorMm).unwrap();
        let px = xcat::evaluate_pair(&o, i, j, Units::Pixels).unwrap();
        assert!((mm.angle_deg - px.angle_deg).abs() < 1e-9);
        for (a, b) in mm.methods.iter().zip(&px.methods).take(2) {
            assert_eq!(b.ok, xcat::POINTS);
            assert!(b.max_mm < MAX_ERR_MM && (a.mean_mm - b.mean_mm).abs() < MAX_ERR_MM);
            // 1 px = 0.184 mm on the detector.
            assert!(b.max_reproj < MAX_REPROJ_MM / 0.184);
        }
    }
    // The mm → pixel map: the detector centre is pixel (479.5, 479.5).
    let a = o.views[0].detector.unwrap().mm_to_px();
    let c = Point2::from_homogeneous(a * Point2::new(0.0, 0.0).to_homogeneous()).unwrap();
    assert_eq!(c, Point2::new(479.5, 479.5));
}

#[test]
fn a_pair_through_a_calibration_file() {
    let Some(o) = oracle() else { return };
    let (va, vb) = (&o.views[2], &o.views[11]);
    let g = BiplaneGeometry {
        a: va.camera(Units::Pixels).unwrap(),
        b: vb.camera(Units::Pixels).unwrap(),
    };
    let path =
        std::env::temp_dir().join(format!("vesselnav-xcat-calib-{}.json", std::process::id()));
    CalibrationFile::from_geometry(960, 960, &g)
        .save(&path)
        .unwrap();
    let file = CalibrationFile::load(&path).unwrap();
    std::fs::remove_file(&path).unwrap();
    file.check_image_size(960, 960).unwrap();
    let g = file.to_geometry().unwrap();
    let (pa, pb) = (
        va.points(Units::Pixels).unwrap(),
        vb.points(Units::Pixels).unwrap(),
    );
    for ((x, qa), qb) in o.centerline.iter().zip(&pa).zip(&pb) {
        let t = triangulate(TriangulationMethod::Dlt, &g.a, &g.b, qa, qb).unwrap();
        assert!((t.point - x).norm() < MAX_ERR_MM);
    }
}

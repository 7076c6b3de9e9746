//! `core::triangulate` and `core::epipolar` on the MCU: the biplane scene of `scenes`.

use crate::scenes;
use core::hint::black_box;
use nalgebra::Point2;
use vesselnav_core::epipolar;
use vesselnav_core::geometry::Camera;
use vesselnav_core::triangulate;
use vesselnav_firmware_mcu::{ensure, require, Arena, Check, CheckResult, Failure, Meter};

pub const CHECKS: &[Check] = &[
    Check::new("triangulate::dlt", dlt),
    Check::new("triangulate::dlt_centerline", dlt_centerline),
    Check::new("epipolar::fundamental_matrix", fundamental),
];

/// The pixels of scene point `i` of `n` in both views.
fn pixels(a: &Camera, b: &Camera, i: usize, n: usize) -> Result<[Point2<f64>; 2], Failure> {
    let x = scenes::centerline_point(i, n);
    let pa = require(a.project(&x).ok(), "scene point not visible in view A")?;
    let pb = require(b.project(&x).ok(), "scene point not visible in view B")?;
    Ok([pa, pb])
}

fn dlt(m: &mut Meter, _: &Arena) -> CheckResult {
    let (a, b) = scenes::biplane();
    let [pa, pb] = pixels(&a, &b, 17, 100)?;
    let t = m.measure("triangulate_dlt", || {
        triangulate::triangulate_dlt(black_box(&a), black_box(&b), black_box(&pa), black_box(&pb))
    });
    let t = require(t.ok(), "triangulate_dlt failed")?;
    let x = scenes::centerline_point(17, 100);
    ensure!(
        (t.point - x).norm() < 1e-6,
        "point off by more than 1e-6 mm"
    );
    ensure!(t.reproj_px[0] < 1e-6 && t.reproj_px[1] < 1e-6);
    Ok(())
}

/// A whole 100-point centerline, as the reconstruction triangulates it.
fn dlt_centerline(m: &mut Meter, _: &Arena) -> CheckResult {
    const N: usize = 100;
    let (a, b) = scenes::biplane();
    let mut px = [[Point2::origin(); 2]; N];
    for (i, p) in px.iter_mut().enumerate() {
        *p = pixels(&a, &b, i, N)?;
    }
    let worst = m.measure("triangulate_dlt x100 (one centerline)", || {
        let mut worst = 0.0f64;
        for (i, p) in black_box(&px).iter().enumerate() {
            worst = worst.max(match triangulate::triangulate_dlt(&a, &b, &p[0], &p[1]) {
                Ok(t) => (t.point - scenes::centerline_point(i, N)).norm(),
                Err(_) => f64::INFINITY,
            });
        }
        worst
    });
    ensure!(
        worst < 1e-6,
        "a centerline point is off by more than 1e-6 mm"
    );
    Ok(())
}

fn fundamental(m: &mut Meter, _: &Arena) -> CheckResult {
    let (a, b) = scenes::biplane();
    let f = m.measure("fundamental_matrix", || {
        epipolar::fundamental_matrix(black_box(&a), black_box(&b))
    });
    let f = require(f.ok(), "fundamental_matrix failed")?;
    let [pa, pb] = pixels(&a, &b, 0, 10)?;
    let d = m.measure("epipolar_line + distance_to_line", || {
        let line = epipolar::epipolar_line(black_box(&f), black_box(&pa));
        epipolar::distance_to_line(&line, black_box(&pb))
    });
    ensure!(d < 1e-9, "a projected pair is off its epipolar line");
    for i in 1..10 {
        let [pa, pb] = pixels(&a, &b, i, 10)?;
        let line = epipolar::epipolar_line(&f, &pa);
        ensure!(
            epipolar::distance_to_line(&line, &pb) < 1e-9,
            "a pair is off its epipolar line"
        );
    }
    Ok(())
}

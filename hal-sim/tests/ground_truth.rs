//! The simulator's ground truth agrees with its own images and calibration.

use vesselnav_core::geometry::Camera;
use vesselnav_hal_sim::phantom::case::{generate, project_tree, CaseParams};
use vesselnav_hal_sim::phantom::tree::Kind;

const KINDS: [Kind; 3] = [Kind::Phantom, Kind::Coronary, Kind::Thin];

/// Fraction of visible projected points with a mask pixel within 1 px.
fn on_mask_fraction(mask: &[bool], size: usize, pts: &[(f64, f64)]) -> f64 {
    let hit = pts
        .iter()
        .filter(|(u, v)| {
            let (u0, v0) = (u.floor() as i64, v.floor() as i64);
            (v0 - 1..=v0 + 2).any(|y| {
                (u0 - 1..=u0 + 2).any(|x| {
                    let inside = x >= 0 && y >= 0 && (x as usize) < size && (y as usize) < size;
                    let near = (x as f64 - u).powi(2) + (y as f64 - v).powi(2) <= 1.0;
                    inside && near && mask[y as usize * size + x as usize]
                })
            })
        })
        .count();
    hit as f64 / pts.len().max(1) as f64
}

#[test]
fn projected_centerline_lies_on_the_masks_for_every_kind() {
    for kind in KINDS {
        for seed in [1, 2, 3] {
            let case = generate(&CaseParams::new(kind, seed, 256)).unwrap();
            let calib = case.calibration();
            for (v, view) in calib.views.iter().enumerate() {
                // Use the written calibration, not the simulator's own cameras.
                let cam = Camera::new(view.k, view.r, view.t).unwrap();
                let proj = project_tree(&case.tree, &cam, (256, 256), None);
                let pts: Vec<(f64, f64)> = proj
                    .iter()
                    .filter(|p| p.visible)
                    .map(|p| (p.u, p.v))
                    .collect();
                assert!(
                    pts.len() > 100,
                    "{kind:?} seed {seed} view {v}: {} visible",
                    pts.len()
                );
                let f = on_mask_fraction(&case.frame.masks[v], 256, &pts);
                assert!(
                    f >= 0.95,
                    "{kind:?} seed {seed} view {v}: {:.3} on the mask",
                    f
                );
            }
        }
    }
}

#[test]
fn vessels_are_darker_than_the_background_in_every_view() {
    for kind in KINDS {
        for seed in [4, 5] {
            let case = generate(&CaseParams::new(kind, seed, 256)).unwrap();
            for v in 0..2 {
                let (img, mask) = (&case.frame.views[v], &case.frame.masks[v]);
                // Compare each vessel pixel with the background ring 3-6 px away, so slow
                // background gradients do not decide the answer.
                let (mut vessel, mut bg, mut nv, mut nb) = (0.0, 0.0, 0usize, 0usize);
                let dil = |r: i64| -> Vec<bool> {
                    let mut out = vec![false; 256 * 256];
                    for y in 0..256i64 {
                        for x in 0..256i64 {
                            if mask[(y * 256 + x) as usize] {
                                for dy in -r..=r {
                                    for dx in -r..=r {
                                        let (xx, yy) = (x + dx, y + dy);
                                        if (0..256).contains(&xx) && (0..256).contains(&yy) {
                                            out[(yy * 256 + xx) as usize] = true;
                                        }
                                    }
                                }
                            }
                        }
                    }
                    out
                };
                let (d3, d6) = (dil(3), dil(6));
                for i in 0..256 * 256 {
                    if mask[i] {
                        vessel += img[i] as f64;
                        nv += 1;
                    } else if d6[i] && !d3[i] {
                        bg += img[i] as f64;
                        nb += 1;
                    }
                }
                let (vessel, bg) = (vessel / nv as f64, bg / nb as f64);
                assert!(
                    vessel < bg * 0.995,
                    "{kind:?} seed {seed} view {v}: vessel {vessel:.0} bg {bg:.0}"
                );
            }
        }
    }
}

#[test]
fn the_same_seed_gives_the_same_bytes() {
    let dir = std::env::temp_dir().join(format!("vesselnav-sim-det-{}", std::process::id()));
    let p = CaseParams::new(Kind::Coronary, 11, 128);
    generate(&p).unwrap().write(dir.join("x")).unwrap();
    generate(&p).unwrap().write(dir.join("y")).unwrap();
    for f in [
        "calib.json",
        "view_a.png",
        "view_b.png",
        "mask_a.png",
        "mask_b.png",
        "gt_centerline.csv",
        "gt_proj_a.csv",
        "gt_proj_b.csv",
        "case.json",
    ] {
        let a = std::fs::read(dir.join("x").join(f)).unwrap();
        let b = std::fs::read(dir.join("y").join(f)).unwrap();
        assert!(a == b, "{f} differs");
    }
    let other = generate(&CaseParams::new(Kind::Coronary, 12, 128)).unwrap();
    assert_ne!(other.frame.views[0], generate(&p).unwrap().frame.views[0]);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_file_tree_keeps_its_coordinates_and_lies_on_its_masks() {
    let mut text =
        String::from("# vtk DataFile Version 3.0\nt\nASCII\nDATASET POLYDATA\nPOINTS 40 float\n");
    for i in 0..40 {
        let t = i as f64 / 39.0;
        text += &format!(
            "{} {} {}\n",
            100.0 + 30.0 * (2.0 * t).cos(),
            -50.0 + 70.0 * t,
            20.0 * (2.0 * t).sin()
        );
    }
    text += "LINES 1 41\n40";
    for i in 0..40 {
        text += &format!(" {i}");
    }
    text += "\nPOINT_DATA 40\nSCALARS radii float 1\nLOOKUP_TABLE default\n";
    for i in 0..40 {
        text += &format!("{} ", 1.8 - i as f64 * 0.02);
    }
    let tree = vesselnav_hal_sim::phantom::vtk::parse(&text).unwrap();
    let mut p = CaseParams::new(Kind::File, 3, 256);
    p.custom_tree = Some(tree.clone());
    let case = generate(&p).unwrap();
    let first = case.tree.branches[0].points[0];
    assert!((first - tree.branches[0].points[0]).norm() < 1e-12);
    assert!(case.tree.branches[0]
        .points
        .windows(2)
        .all(|w| (w[1] - w[0]).norm() <= 0.5 + 1e-9));
    for (v, proj) in case.projections().iter().enumerate() {
        let pts: Vec<(f64, f64)> = proj
            .iter()
            .filter(|q| q.visible)
            .map(|q| (q.u, q.v))
            .collect();
        assert!(pts.len() > 100);
        assert!(
            on_mask_fraction(&case.frame.masks[v], 256, &pts) >= 0.95,
            "view {v}"
        );
    }
}

/// Median and 90th-percentile ridge width (pixels) and median contrast over both views of a
/// few cases of `kind`.
fn widths_and_contrast(kind: Kind) -> (f64, f64, f64) {
    use vesselnav_hal_sim::phantom::realism::{measure, median, quantile};
    let (mut w, mut c) = (Vec::new(), Vec::new());
    for seed in 0..3 {
        let case = generate(&CaseParams::new(kind, seed, 256)).unwrap();
        for v in 0..2 {
            let img: Vec<f64> = case.frame.views[v].iter().map(|&p| p as f64).collect();
            let s = measure(&img, &case.frame.masks[v], 256, 256);
            w.extend(s.widths);
            c.push(s.contrast);
        }
    }
    (median(&mut w), quantile(&mut w, 0.9), median(&mut c))
}

#[test]
fn thin_vessels_are_one_to_three_pixels_wide_and_fainter_than_coronaries() {
    let (w_thin, w90_thin, c_thin) = widths_and_contrast(Kind::Thin);
    let (w_cor, _, c_cor) = widths_and_contrast(Kind::Coronary);
    // The ridge width (2d - 1) reads an even width as one pixel less: 1 is a 1-2 px vessel.
    assert!(
        w_thin >= 1.0 && w90_thin <= 3.0,
        "thin widths {w_thin} (p90 {w90_thin})"
    );
    assert!(w_cor > w_thin, "coronary {w_cor} vs thin {w_thin}");
    assert!(
        c_thin > 0.0 && c_thin < c_cor,
        "contrast thin {c_thin} coronary {c_cor}"
    );
}

#[test]
fn clinical_geometry_with_oblique_angles_keeps_the_truth_on_the_masks() {
    let mut p = CaseParams::new(Kind::Coronary, 8, 256);
    p.carm.sid_mm = 1100.0;
    p.carm.a.primary_deg = -30.0;
    p.carm.a.secondary_deg = -20.0;
    p.carm.b.primary_deg = 60.0;
    p.carm.b.secondary_deg = 25.0;
    p.carm.iso_offset_mm = [4.0, -6.0, 3.0];
    let case = generate(&p).unwrap();
    assert_eq!(case.calibration().views[0].sid_mm, Some(1100.0));
    for (v, proj) in case.projections().iter().enumerate() {
        let pts: Vec<(f64, f64)> = proj
            .iter()
            .filter(|q| q.visible)
            .map(|q| (q.u, q.v))
            .collect();
        assert!(pts.len() > 100, "view {v}: {} visible", pts.len());
        assert!(
            on_mask_fraction(&case.frame.masks[v], 256, &pts) >= 0.95,
            "view {v}"
        );
    }
}

//! How well a 3D centerline agrees with each view on its own, and lumen radii estimated from the
//! segmentations: host-side measures of a reconstruction, in input pixels and millimetres.
//!
//! The per-view re-projection error of a 3D point is the distance from its projection to the
//! nearest skeleton pixel of that view (the pipeline's own skeleton, mapped to input pixels).
//! It is independent of how the pipeline matched the points, so a calibration whose views do not
//! fit each other (a mirrored view, wrong angles) shows as large errors in one or both views.

use crate::centerline::percentile;
use crate::centerline::Branch;
use nalgebra::Point3;
use vesselnav_core::geometry::Camera;
use vesselnav_core::image::Mask;

/// Distances are searched this far at most, pipeline pixels (a larger distance is reported as
/// this bound).
pub const MAX_SEARCH_PX: usize = 64;

/// Summary of one view's re-projection errors, input pixels.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ReprojStats {
    /// Points measured (those projecting inside the image).
    pub points: usize,
    /// Mean.
    pub mean_px: f64,
    /// Median.
    pub median_px: f64,
    /// 95th percentile (nearest rank).
    pub p95_px: f64,
    /// Largest.
    pub max_px: f64,
}

impl ReprojStats {
    /// Statistics of `d` (empty: all zero).
    pub fn of(mut d: Vec<f64>) -> Self {
        if d.is_empty() {
            return Self::default();
        }
        d.sort_by(f64::total_cmp);
        Self {
            points: d.len(),
            mean_px: d.iter().sum::<f64>() / d.len() as f64,
            median_px: percentile(&d, 0.5).unwrap_or(0.0),
            p95_px: percentile(&d, 0.95).unwrap_or(0.0),
            max_px: *d.last().unwrap_or(&0.0),
        }
    }
}

/// Distance from `(u, v)` (pipeline pixels) to the nearest set pixel of `mask` (`want = true`)
/// or unset pixel (`want = false`), searched in growing square rings up to [`MAX_SEARCH_PX`].
fn nearest<const W: usize, const H: usize>(mask: &Mask<W, H>, u: f64, v: f64, want: bool) -> f64 {
    let (cx, cy) = (u.round() as isize, v.round() as isize);
    let mut best = f64::INFINITY;
    for r in 0..=MAX_SEARCH_PX as isize {
        // Every pixel of ring r is at least r − 0.5 away from (u, v) along one axis.
        if best <= (r as f64 - 0.5).max(0.0) {
            break;
        }
        for dy in -r..=r {
            for dx in -r..=r {
                if dx.abs() != r && dy.abs() != r {
                    continue;
                }
                let (x, y) = (cx + dx, cy + dy);
                let inside = x >= 0 && y >= 0 && (x as usize) < W && (y as usize) < H;
                // Outside the image counts as background.
                let on = inside && mask.get(x as usize, y as usize) == Some(true);
                if on == want {
                    let d = ((x as f64 - u).powi(2) + (y as f64 - v).powi(2)).sqrt();
                    best = best.min(d);
                }
            }
        }
    }
    best.min(MAX_SEARCH_PX as f64)
}

/// Per-view re-projection errors of `branches` against the two skeletons, in input pixels
/// (`scale` = input pixels per pipeline pixel). `cams` are the pipeline-size cameras.
pub fn per_view<const W: usize, const H: usize>(
    cams: [&Camera; 2],
    skeletons: [&Mask<W, H>; 2],
    branches: &[Branch],
    scale: f64,
) -> [ReprojStats; 2] {
    core::array::from_fn(|k| {
        let d: Vec<f64> = branches
            .iter()
            .flat_map(|b| &b.points)
            .filter_map(|p| cams[k].project(&Point3::new(p[0], p[1], p[2])).ok())
            .filter(|q| q.x >= -0.5 && q.y >= -0.5 && q.x < W as f64 - 0.5 && q.y < H as f64 - 0.5)
            .map(|q| nearest(skeletons[k], q.x, q.y, true) * scale)
            .collect();
        ReprojStats::of(d)
    })
}

/// Lumen radius at each point, millimetres: the distance from the point's projection to the
/// nearest background pixel of each view's segmentation (less half a pixel), scaled to the
/// point's depth (`px · z / f`), averaged over the views where the projection falls on the
/// vessel. Points seen on the vessel in neither view get their branch's median; a branch with
/// no such point gets no radii.
pub fn radii<const W: usize, const H: usize>(
    cams: [&Camera; 2],
    masks: [&Mask<W, H>; 2],
    branch: &Branch,
) -> Vec<f64> {
    let est: Vec<Option<f64>> = branch
        .points
        .iter()
        .map(|p| {
            let x = Point3::new(p[0], p[1], p[2]);
            let mut sum = 0.0;
            let mut n = 0;
            for k in 0..2 {
                let Ok(q) = cams[k].project(&x) else { continue };
                let (u, v) = (q.x.round(), q.y.round());
                if u < 0.0 || v < 0.0 || u >= W as f64 || v >= H as f64 {
                    continue;
                }
                if masks[k].get(u as usize, v as usize) != Some(true) {
                    continue;
                }
                let half_px = (nearest(masks[k], q.x, q.y, false) - 0.5).max(0.5);
                let depth = (cams[k].r() * x.coords + cams[k].t()).z;
                let f = 0.5 * (cams[k].k()[(0, 0)] + cams[k].k()[(1, 1)]);
                sum += half_px * depth / f;
                n += 1;
            }
            (n > 0).then(|| sum / n as f64)
        })
        .collect();
    let mut known: Vec<f64> = est.iter().flatten().copied().collect();
    if known.is_empty() {
        return Vec::new();
    }
    known.sort_by(f64::total_cmp);
    let median = percentile(&known, 0.5).unwrap_or(known[0]);
    est.into_iter().map(|r| r.unwrap_or(median)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};

    fn cam() -> Camera {
        let k = Matrix3::new(100.0, 0.0, 16.0, 0.0, 100.0, 16.0, 0.0, 0.0, 1.0);
        Camera::from_matrices(k, Matrix3::identity(), Vector3::new(0.0, 0.0, 200.0)).unwrap()
    }

    #[test]
    fn nearest_pixel_distances() {
        let mut m = Mask::<32, 32>::filled(false);
        m.set(10, 10, true);
        assert_eq!(nearest(&m, 10.0, 10.0, true), 0.0);
        assert!((nearest(&m, 13.0, 14.0, true) - 5.0).abs() < 1e-12);
        // A 5-wide band: the background is 3 pixels from its centre row.
        let mut band = Mask::<32, 32>::filled(false);
        for y in 14..19 {
            for x in 0..32 {
                band.set(x, y, true);
            }
        }
        assert_eq!(nearest(&band, 16.0, 16.0, false), 3.0);
        let empty = Mask::<32, 32>::filled(false);
        assert_eq!(nearest(&empty, 5.0, 5.0, true), MAX_SEARCH_PX as f64);
    }

    #[test]
    fn reprojection_and_radius_of_a_band() {
        let c = cam();
        let mut band = Mask::<32, 32>::filled(false);
        let mut skel = Mask::<32, 32>::filled(false);
        for x in 0..32 {
            for y in 14..19 {
                band.set(x, y, true);
            }
            skel.set(x, 16, true);
        }
        // Points on pixels of the row v = 16 (y = 0) and one 2 px off it.
        let on = Branch {
            points: (0..5).map(|i| [2.0 * (i as f64 - 2.0), 0.0, 0.0]).collect(),
            radii: vec![],
        };
        let s = per_view([&c, &c], [&skel, &skel], std::slice::from_ref(&on), 2.0);
        assert_eq!(s[0].points, 5);
        assert!(s[0].max_px < 1e-9);
        let off = Branch {
            points: vec![[0.0, 4.0, 0.0]],
            radii: vec![],
        };
        let s = per_view([&c, &c], [&skel, &skel], &[off], 2.0);
        assert!((s[1].mean_px - 2.0 * 2.0).abs() < 1e-9);
        // The background is 3 px from the centre row, less half a pixel: 2.5 px, at depth 200
        // with f = 100: 5 mm.
        let r = radii([&c, &c], [&band, &band], &on);
        assert_eq!(r.len(), 5);
        for v in r {
            assert!((v - 2.5 * 200.0 / 100.0).abs() < 1e-9, "{v}");
        }
    }
}

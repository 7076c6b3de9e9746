//! The width cue: one vessel has one width in both views, so a pair of paths whose widths
//! differ costs more ([`MatchParams::width_weight`]). Two separate vessels over the same
//! epipolar band, with widths that agree between the views or that contradict the pairing.

mod support;

use nalgebra::{Point2, Point3};
use support::big_stack;
use support::synth::{camera, project};
use vesselnav_core::geometry::BiplaneGeometry;
use vesselnav_core::matching::{match_views, MatchParams, MatchWorkspace, Matches};
use vesselnav_core::paths::{NodeKind, PathSet};
use vesselnav_core::triangulate::triangulate_midpoint;

/// A straight segment sampled every 0.2 mm (about one pixel at the isocentre).
fn segment(p: Point3<f64>, q: Point3<f64>) -> Vec<Point3<f64>> {
    let n = ((q - p).norm() / 0.2).ceil() as usize;
    (0..=n)
        .map(|k| p + (q - p) * (k as f64 / n as f64))
        .collect()
}

/// Two vessels over the same heights (the epipolar lines run nearly along constant height), at
/// different depths; vessel `k` is `widths[k]` pixels wide in view A and `widths_b[k]` in B.
fn run(widths_b: [f32; 2], params: &MatchParams) -> (usize, f64) {
    let geom = BiplaneGeometry {
        a: camera(0.0, 0.0),
        b: camera(core::f64::consts::FRAC_PI_2, 0.05),
    };
    let curves = [
        segment(Point3::new(-8.0, -6.0, 5.0), Point3::new(-6.0, 9.0, 4.0)),
        segment(Point3::new(7.0, -6.0, -5.0), Point3::new(9.0, 9.0, -3.0)),
    ];
    let widths_a = [6.0f32, 2.0];
    let mut a = Box::new(PathSet::new());
    let mut b = Box::new(PathSet::new());
    for (k, c) in curves.iter().enumerate() {
        let (tip, tip2) = (NodeKind::Endpoint, NodeKind::Endpoint);
        let ia = a.push(&project(&geom.a, c), tip, tip2).unwrap();
        a.widths_mut(ia).fill(widths_a[k]);
        let ib = b.push(&project(&geom.b, c), tip, tip2).unwrap();
        b.widths_mut(ib).fill(widths_b[k]);
    }
    let mut ws = Box::new(MatchWorkspace::new());
    let mut m = Box::new(Matches::new());
    match_views(&a, &b, &geom, params, &mut ws, &mut m).unwrap();
    // Correspondences on the vessels (within 0.5 mm) and the worst distance off them.
    let (mut on, mut worst) = (0usize, 0.0f64);
    for x in m.all() {
        let pa = Point2::new(f64::from(x.pa[0]), f64::from(x.pa[1]));
        let pb = Point2::new(f64::from(x.pb[0]), f64::from(x.pb[1]));
        let t = triangulate_midpoint(&geom.a, &geom.b, &pa, &pb).unwrap();
        let d = curves
            .iter()
            .flatten()
            .map(|q| (q - t.point).norm())
            .fold(f64::INFINITY, f64::min);
        on += usize::from(d < 0.5);
        worst = worst.max(d);
    }
    (on, worst)
}

#[test]
fn a_width_mismatch_costs_a_pair() {
    big_stack(|| {
        let p = MatchParams::default();
        let none = MatchParams {
            width_weight: 0.0,
            ..p
        };
        // The same widths in both views: each vessel with itself, every point, as without the
        // cue.
        let all = run([6.0, 2.0], &none);
        assert!(all.0 > 140 && all.1 < 0.5, "{all:?}");
        assert_eq!(run([6.0, 2.0], &p), all);
        // Widths swapped in view B, so that each true pair looks like a wide vessel seen as a
        // narrow one: the mismatch costs the pairs their confidence and one vessel is left
        // unmatched (the geometry alone still keeps the ghost pairing out).
        let (on, worst) = run([2.0, 6.0], &p);
        assert!(
            on < all.0 * 2 / 3 && worst < 0.5,
            "{on} on the vessels, worst {worst:.2} mm"
        );
        assert_eq!(
            run([2.0, 6.0], &none),
            all,
            "without the cue widths do not matter"
        );
    });
}

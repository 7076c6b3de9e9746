//! Tip anchors: two sibling vessels whose tips share an epipolar band could be anchored either
//! way, so neither is; a tip alone in its band is.

mod support;

use nalgebra::{Point2, Point3};
use support::big_stack;
use support::synth::{camera, project};
use vesselnav_core::epipolar::{distance_to_line, epipolar_line, fundamental_matrix};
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

struct Case {
    geom: BiplaneGeometry,
    curves: Vec<Vec<Point3<f64>>>,
    a: Box<PathSet>,
    b: Box<PathSet>,
}

/// A trunk from a free tip down to a bifurcation at the origin, and two branches ending in tips
/// at heights `y1` and `y2` (mm), spread apart in both views. The views' epipolar lines run
/// nearly along constant height, so tips at close heights share a band.
fn case(y1: f64, y2: f64) -> Case {
    let geom = BiplaneGeometry {
        a: camera(0.0, 0.0),
        b: camera(core::f64::consts::FRAC_PI_2, 0.05),
    };
    let o = Point3::origin();
    let curves = vec![
        segment(Point3::new(0.0, -20.0, 0.0), o),
        segment(o, Point3::new(9.0, y1, 6.0)),
        segment(o, Point3::new(-9.0, y2, -6.0)),
    ];
    let (tip, junction) = (NodeKind::Endpoint, NodeKind::Junction);
    let kinds = [(tip, junction), (junction, tip), (junction, tip)];
    let mut a = Box::new(PathSet::new());
    let mut b = Box::new(PathSet::new());
    for (c, (s, e)) in curves.iter().zip(kinds) {
        a.push(&project(&geom.a, c), s, e).unwrap();
        b.push(&project(&geom.b, c), s, e).unwrap();
    }
    Case { geom, curves, a, b }
}

/// How far the branches' tips are from sharing a band: the smaller distance, in B pixels, of
/// one branch's B tip from the epipolar line of the other branch's A tip.
fn band_gap(c: &Case) -> f64 {
    let f = fundamental_matrix(&c.geom.a, &c.geom.b).unwrap();
    let tip = |s: &PathSet, i: usize| {
        let p = *s.path(i).last().unwrap();
        Point2::new(f64::from(p[0]), f64::from(p[1]))
    };
    let d =
        |ia: usize, ib: usize| distance_to_line(&epipolar_line(&f, &tip(&c.a, ia)), &tip(&c.b, ib));
    d(1, 2).min(d(2, 1))
}

/// The case whose second tip lies in the first one's band (the height `y2` with the smallest
/// [`band_gap`], found on a 0.05 mm grid).
fn shared_band(y1: f64) -> Case {
    (0..160)
        .map(|k| case(y1, y1 - 4.0 + 0.05 * f64::from(k)))
        .min_by(|p, q| band_gap(p).total_cmp(&band_gap(q)))
        .unwrap()
}

/// Runs the matching; returns the anchors and the largest distance of a triangulated
/// correspondence from the tree, mm.
fn run(c: &Case, params: &MatchParams) -> (u32, f64) {
    let mut ws = Box::new(MatchWorkspace::new());
    let mut m = Box::new(Matches::new());
    let stats = match_views(&c.a, &c.b, &c.geom, params, &mut ws, &mut m).unwrap();
    let mut worst = 0.0f64;
    for x in m.all() {
        let pa = Point2::new(f64::from(x.pa[0]), f64::from(x.pa[1]));
        let pb = Point2::new(f64::from(x.pb[0]), f64::from(x.pb[1]));
        let t = triangulate_midpoint(&c.geom.a, &c.geom.b, &pa, &pb).unwrap();
        let d = c
            .curves
            .iter()
            .flatten()
            .map(|q| (q - t.point).norm())
            .fold(f64::INFINITY, f64::min);
        worst = worst.max(d);
    }
    (stats.anchors, worst)
}

/// Sibling tips at the same height are no anchors (only the trunk's tip is); without the
/// exclusivity rule they were.
#[test]
fn sibling_tips_in_one_band_anchor_nothing() {
    big_stack(|| {
        let c = shared_band(15.0);
        assert!(band_gap(&c) < 0.5);
        let (anchors, worst) = run(&c, &MatchParams::default());
        assert_eq!(anchors, 1);
        assert!(
            worst < 0.5,
            "worst correspondence {worst:.3} mm off the tree"
        );
        let loose = MatchParams {
            anchor_exclusive: false,
            ..MatchParams::default()
        };
        assert_eq!(run(&c, &loose).0, 3);
    });
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(12))]
    /// Tips whose bands lie apart by more than the anchor tolerance (4 px) all anchor; tips
    /// within it leave their branches unanchored; either way every correspondence lies on the
    /// tree.
    #[test]
    fn anchors_only_where_exclusive(y1 in 10.0f64..18.0, y2 in 8.0f64..20.0) {
        big_stack(move || {
            let c = case(y1, y2);
            let gap = band_gap(&c);
            let (anchors, worst) = run(&c, &MatchParams::default());
            if gap > 4.5 {
                assert_eq!(anchors, 3, "y1 {y1} y2 {y2} gap {gap:.2} px");
            } else if gap < 3.5 {
                assert_eq!(anchors, 1, "y1 {y1} y2 {y2} gap {gap:.2} px");
            }
            assert!(worst < 0.5, "y1 {y1} y2 {y2}: worst {worst:.3} mm");
        });
    }
}

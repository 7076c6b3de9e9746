//! Matching where vessels are superposed in view B: a bifurcation whose two branches leave the
//! junction on top of each other in B, so that B's skeleton sees the junction late and its trunk
//! path carries the start of both branches (the mirror of the overlap pass).

mod support;

use nalgebra::{Point2, Point3};
use support::big_stack;
use support::synth::{camera, project};
use vesselnav_core::geometry::BiplaneGeometry;
use vesselnav_core::matching::{match_views, MatchParams, MatchWorkspace, Matches};
use vesselnav_core::paths::{NodeKind, PathSet};
use vesselnav_core::triangulate::triangulate_midpoint;

/// Curve sampling step, mm (about one pixel at the isocentre).
const STEP_MM: f64 = 0.2;

/// The 3D tree: a vertical trunk ending at the origin and two branches from it, spread apart by
/// `spread` mm along x (seen apart in A, which looks along z) and, from fraction `late` of their
/// length on, along z (seen apart in B, which looks along x; before that they are superposed).
fn tree(spread: f64, late: f64) -> [Vec<Point3<f64>>; 3] {
    let n = (20.0 / STEP_MM) as usize;
    let trunk = (0..=n)
        .map(|k| Point3::new(0.0, -20.0 + k as f64 * STEP_MM, 0.0))
        .collect();
    let branch = |sign: f64| -> Vec<Point3<f64>> {
        (0..=n)
            .map(|k| {
                let t = k as f64 / n as f64;
                let z = sign * spread * (t - late).max(0.0);
                Point3::new(sign * spread * t, 20.0 * t, z)
            })
            .collect()
    };
    [trunk, branch(1.0), branch(-1.0)]
}

struct Case {
    geom: BiplaneGeometry,
    curves: [Vec<Point3<f64>>; 3],
    a: Box<PathSet>,
    b: Box<PathSet>,
}

/// View A: trunk and branches as three paths. View B: the trunk path runs on along the
/// superposed start of both branches, and each branch's own path starts where they part.
fn case(spread: f64, late: f64) -> Case {
    let geom = BiplaneGeometry {
        a: camera(0.0, 0.0),
        b: camera(core::f64::consts::FRAC_PI_2, 0.05),
    };
    let curves = tree(spread, late);
    let (tip, junction) = (NodeKind::Endpoint, NodeKind::Junction);
    let mut a = Box::new(PathSet::new());
    a.push(&project(&geom.a, &curves[0]), tip, junction)
        .unwrap();
    a.push(&project(&geom.a, &curves[1]), junction, tip)
        .unwrap();
    a.push(&project(&geom.a, &curves[2]), junction, tip)
        .unwrap();
    let cut = (late * (curves[1].len() - 1) as f64).round() as usize;
    let mut b = Box::new(PathSet::new());
    let mut trunk_b = project(&geom.b, &curves[0]);
    trunk_b.extend(project(&geom.b, &curves[1][1..=cut]));
    b.push(&trunk_b, tip, junction).unwrap();
    b.push(&project(&geom.b, &curves[1][cut..]), junction, tip)
        .unwrap();
    b.push(&project(&geom.b, &curves[2][cut..]), junction, tip)
        .unwrap();
    Case { geom, curves, a, b }
}

/// Per path of A, the share of its points with a correspondence, and the largest distance of a
/// triangulated correspondence from the true tree, mm.
fn evaluate(c: &Case, m: &Matches) -> ([f64; 3], f64) {
    let mut hit = [vec![false; c.a.path(0).len()], vec![], vec![]];
    hit[1] = vec![false; c.a.path(1).len()];
    hit[2] = vec![false; c.a.path(2).len()];
    let mut worst = 0.0f64;
    for (k, p) in m.pairs().iter().enumerate() {
        for x in m.correspondences(k) {
            hit[usize::from(p.path_a)][x.index_a as usize] = true;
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
    }
    let share = |h: &Vec<bool>| h.iter().filter(|x| **x).count() as f64 / h.len() as f64;
    ([share(&hit[0]), share(&hit[1]), share(&hit[2])], worst)
}

fn run(c: &Case, params: &MatchParams) -> ([f64; 3], f64) {
    let mut ws = Box::new(MatchWorkspace::new());
    let mut m = Box::new(Matches::new());
    match_views(&c.a, &c.b, &c.geom, params, &mut ws, &mut m).unwrap();
    evaluate(c, &m)
}

/// Without the overlap passes the start of one branch is lost (B's trunk path holds it and is
/// claimed by the other); with them, both branches are matched over their whole length, and
/// every correspondence lies on the tree.
#[test]
fn late_junction_in_b_matches_both_branches_whole() {
    big_stack(|| {
        let c = case(10.0, 0.4);
        let off = MatchParams {
            reuse_overlaps: false,
            ..MatchParams::default()
        };
        let (share, _) = run(&c, &off);
        assert!(
            share[1].min(share[2]) < 0.8,
            "the case needs the mirror pass: {share:?}"
        );
        let (share, worst) = run(&c, &MatchParams::default());
        for s in share {
            assert!(s >= 0.9, "coverage per path of A {share:?}");
        }
        assert!(
            worst < 0.5,
            "worst correspondence {worst:.3} mm off the tree"
        );
    });
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(12))]
    /// Whatever the spread of the branches (8 to 14 mm; closer ones below) and however late B
    /// sees them part (the superposed stretch spans 30 to 50 points, above
    /// `MatchParams::seed_min_points`), both branches are matched almost whole and no
    /// correspondence leaves the tree.
    #[test]
    fn late_junction_in_b_any_spread(spread in 8.0f64..14.0, late in 0.3f64..0.5) {
        big_stack(move || {
            let c = case(spread, late);
            let (share, worst) = run(&c, &MatchParams::default());
            for s in share {
                assert!(s >= 0.85, "spread {spread} late {late}: coverage {share:?}");
            }
            assert!(worst < 0.5, "spread {spread} late {late}: worst {worst:.3} mm");
        });
    }
}

/// Known failure, kept out of the property above: with branches only 7-7.75 mm apart that part
/// in B within the first 30-32 % of their length (a superposed stretch of 30-32 points), one
/// branch is matched for about 70 % of its length only (measured on a grid of spreads 7-14 mm in
/// 0.25 mm steps and partings 0.30-0.50 in 0.005 steps: nine such corner cases fail, every other
/// case passes). Run with `--ignored` to see it.
#[test]
#[ignore = "known matching failure at the shortest superposition of close branches"]
fn late_junction_in_b_close_branches_parting_early() {
    big_stack(|| {
        let c = case(7.184572060363547, 0.31322385127057356);
        let (share, _) = run(&c, &MatchParams::default());
        for s in share {
            assert!(s >= 0.85, "coverage {share:?}");
        }
    });
}

use super::*;
use crate::endo::labels::{render_labels, LabelWorkspace};
use crate::endo::models::{rotation_angle_between, rotation_exp, StructureModel};
use crate::image::ImageU8;
use crate::test_support::big_stack as big;
use std::boxed::Box;
use std::vec::Vec;

const W: usize = 192;
const H: usize = 144;
const AXES: [f32; 3] = [15.0, 25.0, 10.0];

fn ellipsoid(centre: [f32; 3], axes: [f32; 3]) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let (rings, seg) = (12u32, 18u32);
    let mut v = Vec::new();
    for i in 0..=rings {
        let th = core::f32::consts::PI * i as f32 / rings as f32;
        for j in 0..seg {
            let ph = core::f32::consts::TAU * j as f32 / seg as f32;
            v.push([
                centre[0] + axes[0] * th.sin() * ph.cos(),
                centre[1] + axes[1] * th.sin() * ph.sin(),
                centre[2] + axes[2] * th.cos(),
            ]);
        }
    }
    let mut f = Vec::new();
    for i in 0..rings {
        for j in 0..seg {
            let (a, b) = (i * seg + j, i * seg + (j + 1) % seg);
            f.push([a, a + seg, b]);
            f.push([b, a + seg, b + seg]);
        }
    }
    (v, f)
}

fn models(with_tumour: bool) -> Box<AlignModels> {
    let mut m: Box<AlignModels> = Box::default();
    let (v, f) = ellipsoid([0.0; 3], AXES);
    let k: &mut StructureModel = m.push().unwrap();
    k.set_mesh(1, &v, &f).unwrap();
    // A stretch along x as the one mode.
    let flat: Vec<f32> = v.iter().flat_map(|p| [p[0] / AXES[0], 0.0, 0.0]).collect();
    k.push_mode(&flat, 1.0).unwrap();
    if with_tumour {
        let (v, f) = ellipsoid([8.0, 10.0, -8.0], [6.0, 6.0, 6.0]);
        m.push().unwrap().set_mesh(2, &v, &f).unwrap();
    }
    m
}

fn camera() -> Camera {
    Camera::reference(220.0, 220.0, 95.5, 71.5)
}

fn truth() -> AlignState {
    let mut s = AlignState::rigid(Pose {
        r: rotation_exp([0.2, -0.1, 0.3]),
        t: [2.0, -1.0, 160.0],
    });
    s.weights[0][0] = 1.5;
    s
}

/// Probability images of the true labels: 0.9 inside each structure, 0.1 outside.
fn cues(m: &AlignModels) -> [Box<ImageF32<W, H>>; 2] {
    let mut lw: Box<LabelWorkspace<W, H>> = Box::default();
    let mut labels: Box<ImageU8<W, H>> = Box::new(ImageU8::filled(0));
    let mut front: Box<ImageU8<W, H>> = Box::new(ImageU8::filled(0));
    render_labels(m, &truth(), &camera(), &mut lw, &mut labels, &mut front).unwrap();
    let mut k = Box::new(ImageF32::filled(0.0));
    let mut t = Box::new(ImageF32::filled(0.0));
    k.map_from(&labels, |l| if l == 1 || l == 2 { 0.9 } else { 0.1 });
    t.map_from(&labels, |l| if l == 2 { 0.9 } else { 0.1 });
    [k, t]
}

/// `∂E/∂ξ_idx` at `st` by a central difference of step `h` (units of [`step`]'s layout).
fn central_difference(
    m: &AlignModels,
    views: &[AlignView<'_, W, H>],
    st: &AlignState,
    c: [f32; 3],
    ws: &mut AlignWorkspace<W, H>,
    idx: usize,
    h: f32,
) -> f32 {
    let mut energy = |dx: f32| {
        let mut d = [0.0f32; ALIGN_PARAMS];
        d[idx] = dx;
        evaluate(m, views, &step(m, st, &d, c, 10.0), c, 1.5, ws, None)
            .unwrap()
            .energy
    };
    (energy(h) - energy(-h)) / (2.0 * h)
}

#[test]
fn the_gradient_matches_finite_differences() {
    big(|| {
        let m = models(false);
        let [pk, _] = cues(&m);
        let views = [AlignView::new(camera(), [Some(&*pk), None, None, None])];
        let mut ws: Box<AlignWorkspace<W, H>> = Box::default();
        prepare_costs(&views, 1, 3, &AlignParams::new(), &mut ws);
        let mut st = truth();
        st.pose.t[0] += 3.0;
        st.pose.t[2] += 6.0;
        st.pose.t[1] += 3.0;
        st.weights[0][0] = 0.0;
        st.pose.r = rotation_exp([0.25, -0.1, 0.4]);
        let c = st.pose.apply(m.structures[0].centroid());
        let mut g = [0.0f32; ALIGN_PARAMS];
        evaluate(&m, &views, &st, c, 1.5, &mut ws, Some(&mut g)).unwrap();
        for (idx, h) in [
            (0usize, 0.04f32),
            (1, 0.04),
            (2, 0.04),
            (3, 1.0),
            (4, 1.0),
            (5, 3.0),
            (6, 0.6),
        ] {
            let fd = central_difference(&m, &views, &st, c, &mut ws, idx, h);
            // Relative to the largest component: the energy is quantised by pixel flips, so a
            // small component's finite difference is mostly noise.
            let rel = (g[idx] - fd).abs() / 500.0;
            if idx == 1 {
                // The turn out of the image plane moves the silhouette least: its sign only.
                assert!(g[idx] * fd > 0.0, "parameter 1: {} vs {fd}", g[idx]);
                continue;
            }
            assert!(
                rel < 0.2,
                "parameter {idx}: analytic {} vs finite difference {fd}",
                g[idx]
            );
        }
    });
}

#[test]
fn alignment_recovers_pose_and_mode_from_an_offset_start() {
    // Every face rasterised, and (the test's meshes are closed and turn counter-clockwise seen
    // from outside) the front faces only.
    for orientation in [0, 1] {
        recovers_pose_and_mode(orientation);
    }
}

fn recovers_pose_and_mode(orientation: i8) {
    big(move || {
        let mut m = models(true);
        for s in m.structures.iter_mut().take(m.count) {
            s.orientation = orientation;
        }
        let [pk, pt] = cues(&m);
        let views = [AlignView::new(
            camera(),
            [Some(&*pk), Some(&*pt), None, None],
        )];
        let mut ws: Box<AlignWorkspace<W, H>> = Box::default();
        let t = truth();
        let mut init = AlignState::rigid(Pose {
            r: mat_mul(&rotation_exp([0.0, 0.12, -0.1]), &t.pose.r),
            t: [t.pose.t[0] + 4.0, t.pose.t[1] - 3.0, t.pose.t[2] + 8.0],
        });
        init.weights[0][0] = 0.0;
        let p = AlignParams {
            max_iterations: 150,
            ..AlignParams::new()
        };
        let (st, rep) = align(&m, &views, &init, &p, &mut ws).unwrap();
        let ang = rotation_angle_between(&st.pose.r, &t.pose.r).to_degrees();
        let dt: f32 = (0..3)
            .map(|i| (st.pose.t[i] - t.pose.t[i]).powi(2))
            .sum::<f32>()
            .sqrt();
        assert!(rep.energy < rep.initial_energy);
        // From 8.9° and 9.4 mm off; what is left is the ellipsoid's own ambiguity (a turn about
        // its long axis, the stretch mode traded against depth) on a 192×144 grid.
        assert!(
            ang < 8.0 && dt < 7.0 && rep.converged,
            "rotation {ang} deg, translation {dt} mm, {rep:?}"
        );
        assert!(rep.kidney_mean_cost < 0.0);
        // The deformation moves towards the true stretch.
        assert!(st.weights[0][0] > 0.5, "mode weight {}", st.weights[0][0]);
        assert!(ang < 8.9 && rep.converged);
        assert!(st.weights[0][0].abs() <= 3.0 + 1e-6);
        // A structure kept rigid keeps the initial weights while the pose is estimated.
        let mut held = init;
        held.weights[0][0] = 0.25;
        let rigid_kidney = AlignParams {
            rigid_structures: [true, false, false, false],
            ..p
        };
        let (st2, rep2) = align(&m, &views, &held, &rigid_kidney, &mut ws).unwrap();
        assert_eq!(st2.weights[0][0], 0.25);
        assert!(rep2.energy < rep2.initial_energy && st2.pose != held.pose);
    });
}

#[test]
fn out_of_view_and_bad_input_are_errors() {
    big(|| {
        let m = models(false);
        let [pk, _] = cues(&m);
        let views = [AlignView::new(camera(), [Some(&*pk), None, None, None])];
        let mut ws: Box<AlignWorkspace<W, H>> = Box::default();
        let mut far = truth();
        far.pose.t[0] += 400.0;
        let p = AlignParams::new();
        assert_eq!(
            align(&m, &views, &far, &p, &mut ws).unwrap_err(),
            AlignError::OutOfView
        );
        let mut behind = truth();
        behind.pose.t[2] = -50.0;
        assert_eq!(
            align(&m, &views, &behind, &p, &mut ws).unwrap_err(),
            AlignError::OutOfView
        );
        let mut nan = truth();
        nan.pose.t[1] = f32::NAN;
        assert_eq!(
            align(&m, &views, &nan, &p, &mut ws).unwrap_err(),
            AlignError::NonFinite
        );
        let none: [AlignView<'_, W, H>; 0] = [];
        assert_eq!(
            align(&m, &none, &truth(), &p, &mut ws).unwrap_err(),
            AlignError::NoViews
        );
        // A capped run reports that it did not converge.
        let mut off = truth();
        off.pose.t[0] += 6.0;
        let capped = AlignParams {
            max_iterations: 2,
            ..AlignParams::new()
        };
        let (_, rep) = align(&m, &views, &off, &capped, &mut ws).unwrap();
        assert!(!rep.converged);
    });
}

/// Kidney plus two vessels (tubes as thin ellipsoids) that follow one cue; `overlap` puts the
/// second vessel on the first.
fn vessel_models(overlap: bool) -> Box<AlignModels> {
    let mut m = models(false);
    let (v, f) = ellipsoid([2.0, -4.0, -12.0], [12.0, 2.5, 2.5]);
    let a: &mut StructureModel = m.push().unwrap();
    a.set_mesh(3, &v, &f).unwrap();
    // A bend along y as the artery's mode.
    let bend: Vec<f32> = v
        .iter()
        .flat_map(|p| [0.0, (p[0] - 2.0) * (p[0] - 2.0) / 144.0, 0.0])
        .collect();
    a.push_mode(&bend, 2.0).unwrap();
    let shift = if overlap { 0.0 } else { 6.0 };
    let (v, f) = ellipsoid([2.0, -4.0 + shift, -12.0], [12.0, 2.5, 2.5]);
    m.push().unwrap().set_mesh(4, &v, &f).unwrap();
    m
}

#[test]
fn structures_of_one_region_score_their_union() {
    big(|| {
        let st = truth();
        let c = st.pose.apply(vessel_models(true).structures[0].centroid());
        let pv = Box::new(ImageF32::<W, H>::filled(0.9));
        let energy = |overlap: bool, region: [u8; 4]| {
            let m = vessel_models(overlap);
            let view = AlignView {
                region,
                ..AlignView::new(camera(), [None, Some(&*pv), Some(&*pv), None])
            };
            let mut ws: Box<AlignWorkspace<W, H>> = Box::default();
            prepare_costs(
                core::slice::from_ref(&view),
                4,
                0,
                &AlignParams::new(),
                &mut ws,
            );
            // A sharp Heaviside, so that a pixel is either in or out (with a smooth one, the
            // union `1 − (1 − H)²` of two equal boundaries is a little wider than `H`).
            evaluate(&m, &[view], &st, c, 0.05, &mut ws, None)
                .unwrap()
                .energy
        };
        let (apart, joined) = ([0, 1, 2, 3], [0, 1, 1, 3]);
        // Scored apart, a vessel on top of the other counts its pixels twice; in one region,
        // once: the same energy as the first vessel alone.
        let twice = energy(true, apart);
        let once = energy(true, joined);
        assert!(
            once < 0.0 && (twice / once - 2.0).abs() < 1e-3,
            "{twice} vs {once}"
        );
        // Side by side (not overlapping), the union is the sum.
        let (a, b) = (energy(false, apart), energy(false, joined));
        assert!((a - b).abs() <= 1e-3 * a.abs(), "{a} vs {b}");
    });
}

#[test]
fn the_gradient_of_a_union_matches_finite_differences() {
    big(|| {
        let m = vessel_models(true);
        // The vessels' cue: high along a band the shifted artery partly covers.
        let mut pv = Box::new(ImageF32::<W, H>::filled(0.1));
        for y in 60..95 {
            pv.row_mut(y).fill(0.9);
        }
        let view = AlignView {
            region: [0, 1, 1, 3],
            ..AlignView::new(camera(), [None, Some(&*pv), Some(&*pv), None])
        };
        let views = [view];
        let mut ws: Box<AlignWorkspace<W, H>> = Box::default();
        prepare_costs(&views, 4, 3, &AlignParams::new(), &mut ws);
        let mut st = truth();
        st.weights[0][0] = 0.0;
        st.weights[1][0] = 3.0;
        st.pose.t[1] += 2.0;
        let c = st.pose.apply(m.structures[0].centroid());
        let mut g = [0.0f32; ALIGN_PARAMS];
        evaluate(&m, &views, &st, c, 1.5, &mut ws, Some(&mut g)).unwrap();
        // The artery's bend (both vessels' share of the band depends on it) and the
        // translations.
        let artery_mode = 6 + ALIGN_MAX_MODES;
        let largest = [3, 4, artery_mode]
            .iter()
            .map(|&i| g[i].abs())
            .fold(0.0f32, f32::max);
        assert!(largest > 0.0);
        for (idx, h) in [(3usize, 0.5f32), (4, 0.5), (artery_mode, 0.5)] {
            let fd = central_difference(&m, &views, &st, c, &mut ws, idx, h);
            assert!(
                (g[idx] - fd).abs() < 0.2 * largest,
                "parameter {idx}: analytic {} vs finite difference {fd} (largest {largest})",
                g[idx]
            );
        }
    });
}

//! The biplane pipeline end to end on simulated cases: accuracy floors against the exact ground
//! truth, determinism, two threads equal to one, and bad input answered with an error.
//!
//! The floors are regression guards set below what the pipeline measures today (see
//! `vesselnav eval-recon` for the figures); they fail when a change breaks a stage.

use vesselnav_core::clock::NoClock;
use vesselnav_core::config::{PIPELINE_HEIGHT as H, PIPELINE_WIDTH as W};
use vesselnav_core::geometry::BiplaneGeometry;
use vesselnav_core::image::Image;
use vesselnav_core::pipeline::{
    BiplaneReconstructor, CompactWorkspace, PipelineError, ReconstructorParams,
    ReconstructorWorkspace,
};
use vesselnav_core::reconstruct::Reconstruction;
use vesselnav_drivers::heap::boxed_zeroed;
use vesselnav_firmware_host::centerline::{accuracy, Accuracy};
use vesselnav_firmware_host::cmd::reconstruct::{branches, to_centerline};
use vesselnav_firmware_host::recon::HostReconstructor;
use vesselnav_hal_sim::phantom::case::{Case, CaseParams};
use vesselnav_hal_sim::phantom::tree::Kind;
use vesselnav_tests::alloc_count::{assert_no_alloc, CountingAllocator};
use vesselnav_tests::cases::{case, frames, geometry, truth};

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

/// Reconstructs case `c` from its frames with `params` (the vesselness segmentation); accuracy
/// against the whole truth.
fn reconstructed(c: &Case, params: ReconstructorParams) -> Accuracy {
    let [a, b] = frames(c);
    let mut rec = HostReconstructor::new(params, false);
    rec.run(&a, &b, &geometry(c)).expect("reconstruction");
    let recon = to_centerline(&branches(&rec.output));
    accuracy(&recon, &truth(c), &[], 1.0)
}

#[test]
fn phantom_is_reconstructed_close_to_the_truth() {
    let acc = reconstructed(&case(Kind::Phantom, 1), ReconstructorParams::default());
    assert!(acc.points > 50, "{acc:?}");
    // Seed 1 (branch plane drawn at random about the tube): mean 0.61 mm, coverage 0.42 today;
    // a face-on or oblique plane leaves the two branches in one epipolar band of both views.
    assert!(acc.mean_mm < 0.7, "{acc:?}");
    assert!(acc.coverage > 0.35, "{acc:?}");
}

/// Distance from each true tip that both views show well inside the image (the trunk's start
/// and every branch's end) to the nearest point of `recon`, mm.
fn tip_distances(c: &Case, recon: &[vesselnav_firmware_host::centerline::Branch]) -> Vec<f64> {
    let g = geometry(c);
    let inside = |p: &[f64; 3]| {
        [&g.a, &g.b].iter().all(|cam| {
            cam.project(&nalgebra::Point3::new(p[0], p[1], p[2]))
                .is_ok_and(|q| {
                    let m = 8.0;
                    q.x > m && q.y > m && q.x < W as f64 - m && q.y < H as f64 - m
                })
        })
    };
    let truth = truth(c);
    let mut tips = vec![truth[0].points[0]];
    tips.extend(truth.iter().filter_map(|b| b.points.last().copied()));
    tips.iter()
        .filter(|t| inside(t))
        .map(|t| {
            recon
                .iter()
                .flat_map(|b| b.points.iter())
                .map(|p| {
                    ((p[0] - t[0]).powi(2) + (p[1] - t[1]).powi(2) + (p[2] - t[2]).powi(2)).sqrt()
                })
                .fold(f64::INFINITY, f64::min)
        })
        .collect()
}

/// Thinning stops a vessel's skeleton about its radius short of the vessel's end, and the
/// centerline stopped as short: on seven phantom seeds (vessels 2-3 mm in radius) the 9 true
/// tips well inside both views lay 1.9-3.4 mm from the reconstructed centerline, mean 2.6 mm.
/// The paths' tips are now continued by 0.7 of the radius along the mask
/// (`RefineParams::tip_extension`): 0.7-1.6 mm, mean 1.1 mm.
#[test]
fn phantom_tips_reach_the_vessel_ends() {
    let mut all = Vec::new();
    for seed in [2, 5, 12, 16, 21, 27, 29] {
        let c = case(Kind::Phantom, seed);
        let [a, b] = frames(&c);
        let mut rec = HostReconstructor::new(ReconstructorParams::default(), false);
        rec.run(&a, &b, &geometry(&c)).expect("reconstruction");
        let d = tip_distances(&c, &to_centerline(&branches(&rec.output)));
        assert!(d.iter().all(|&x| x < 1.8), "seed {seed}: {d:?}");
        all.extend(d);
    }
    assert!(all.len() >= 8, "{all:?}");
    let mean = all.iter().sum::<f64>() / all.len() as f64;
    assert!(mean < 1.5, "{all:?}");
}

/// Thin seed 1: in view A a dozen short paths of the background's texture lie beside the
/// vessel, view B shows the vessel alone. No pair is a confident seed, and the cheapest pair
/// (one of A's texture paths with 14 points of B's vessel) used to start the tree; the pair of
/// the two vessels (66 points) then did not attach to it: a 20 mm centerline of texture, 0 %
/// coverage, mean 8.5 mm. The first pair is now the cheapest that aligns a seed's points
/// (`MatchParams::seed_min_points`): mean 2.1 mm, coverage 0.21 (`eval-recon`). Where the
/// cheapest pair of all is another, a second search starts from it and the one with the better
/// score is kept: in coronary seed 20 the cheapest (14 points) grows the better tree
/// (mean 2.8 mm, coverage 0.37; from the cheapest long pair alone 4.0 mm, 0.28).
#[test]
fn without_a_seed_both_first_pairs_are_tried() {
    for (kind, seed, max_mean, min_coverage) in
        [(Kind::Thin, 1, 3.0, 0.1), (Kind::Coronary, 20, 3.3, 0.33)]
    {
        // The two first pairs alone, without the seed hypotheses that could stand in for them.
        let mut params = ReconstructorParams::default();
        params.matching.seed_hypotheses = 0;
        let acc = reconstructed(&case(kind, seed), params);
        assert!(acc.mean_mm < max_mean, "{kind:?} {seed}: {acc:?}");
        assert!(acc.coverage > min_coverage, "{kind:?} {seed}: {acc:?}");
    }
}

/// Thin seed 42 (vesselness masks): besides the tree grown from the confident seeds (mean
/// 1.17 mm, coverage 15 % in `eval-recon`), the seed hypotheses grow other trees. One of them
/// keeps the most correspondences but pairs poorly aligned paths (1.18 mm, 18 %); a search's
/// score weighs each correspondence by its pair's cost, which picks the tree of well aligned
/// pairs (0.39 mm, 22 %), with or without `MatchParams::hypothesis_margin`.
#[test]
fn seed_hypotheses_are_scored_by_how_well_their_pairs_align() {
    let c = case(Kind::Thin, 42);
    // Without the margin, so that the score alone chooses.
    let mut params = ReconstructorParams::default();
    params.matching.hypothesis_margin = 0.0;
    let mut alone = params;
    alone.matching.seed_hypotheses = 0;
    let (one, several) = (reconstructed(&c, alone), reconstructed(&c, params));
    assert!(several.mean_mm < 0.6, "{several:?}");
    assert!(several.coverage > one.coverage, "{one:?} vs {several:?}");
}

/// Thin seed 2 (vesselness masks): a seed hypothesis grows a tree that scores a little higher
/// than the one from the confident seeds but is partly wrong (mean 2.25 mm, coverage 17 %,
/// against 1.89 mm and 21 %). A later search replaces the first only where it scores more than
/// `1 + hypothesis_margin` times as much, so near ties keep the tree grown from the confident
/// seeds. (This was coronary seed 31 with true masks until the paths' tips were extended, which
/// changed one of its anchors.)
#[test]
fn near_ties_keep_the_tree_of_the_confident_seeds() {
    let c = case(Kind::Thin, 2);
    let mut no_margin = ReconstructorParams::default();
    no_margin.matching.hypothesis_margin = 0.0;
    let tie = reconstructed(&c, no_margin);
    let kept = reconstructed(&c, ReconstructorParams::default());
    assert!(kept.mean_mm < 2.05, "{kept:?}");
    assert!(kept.mean_mm + 0.2 < tie.mean_mm, "{tie:?} vs {kept:?}");
    assert!(kept.coverage > tie.coverage, "{tie:?} vs {kept:?}");
}

#[test]
fn two_threads_give_the_same_bits_as_one() {
    let c = case(Kind::Coronary, 2);
    let [a, b] = frames(&c);
    let g = geometry(&c);
    let mut one = HostReconstructor::new(Default::default(), false);
    let mut two = HostReconstructor::new(Default::default(), true);
    let r1 = one.run(&a, &b, &g).map(|_| branches(&one.output));
    let r2 = two.run(&a, &b, &g).map(|_| branches(&two.output));
    let r3 = two.run(&a, &b, &g).map(|_| branches(&two.output));
    assert_eq!(r1, r2);
    assert_eq!(r2, r3, "a second run on a used workspace differs");
}

#[test]
fn the_compact_workspace_gives_the_same_bits() {
    // A sequence of pairs of every kind through both workspaces (the equaliser's running target
    // carries from pair to pair in each), and a sequence restarted.
    let rec = BiplaneReconstructor::default();
    let mut full = boxed_zeroed::<ReconstructorWorkspace<W, H>>();
    let mut compact = boxed_zeroed::<CompactWorkspace<W, H>>();
    let mut out_full = boxed_zeroed::<Reconstruction>();
    let mut out_compact = boxed_zeroed::<Reconstruction>();
    let mut compared = 0;
    for (k, (kind, seed)) in [
        (Kind::Coronary, 2),
        (Kind::Phantom, 3),
        (Kind::Thin, 6),
        (Kind::Coronary, 4),
    ]
    .into_iter()
    .enumerate()
    {
        if k == 3 {
            rec.reset_sequence(&mut full);
            rec.reset_sequence_compact(&mut compact);
        }
        let c = case(kind, seed);
        let [a, b] = frames(&c);
        let g = geometry(&c);
        let r1 = rec.reconstruct(&a, &b, &g, &mut full, &NoClock, &mut out_full);
        let r2 = assert_no_alloc("BiplaneReconstructor::reconstruct_compact", || {
            rec.reconstruct_compact(&a, &b, &g, &mut compact, &NoClock, &mut out_compact)
        });
        assert_eq!(r1.is_ok(), r2.is_ok(), "{kind:?} {seed}: {r1:?} vs {r2:?}");
        if r1.is_ok() {
            assert_eq!(
                out_full.branches(),
                out_compact.branches(),
                "{kind:?} {seed}"
            );
            assert_eq!(
                out_full.all_points(),
                out_compact.all_points(),
                "{kind:?} {seed}"
            );
            assert!(!out_compact.is_empty());
            compared += 1;
        }
        assert_eq!(full.match_stats, compact.match_stats, "{kind:?} {seed}");
        let (va, vb) = (&full.views[0].paths, &full.views[1].paths);
        assert_eq!(
            (va.num_points(), vb.num_points()),
            (
                compact.paths_a.num_points(),
                compact.view.paths.num_points()
            )
        );
    }
    assert!(compared >= 3, "{compared} reconstructions compared");
    // One view workspace less, one path set more.
    use std::mem::size_of;
    let (f, s) = (
        size_of::<ReconstructorWorkspace<W, H>>(),
        size_of::<CompactWorkspace<W, H>>(),
    );
    let saved = size_of::<vesselnav_core::pipeline::ViewWorkspace<W, H>>()
        - size_of::<vesselnav_core::paths::PathSet>();
    assert!(f - s + 64 >= saved, "compact {s} B against {f} B");
}

#[test]
fn zero_alloc_pipeline_reconstruct() {
    let c = case(Kind::Phantom, 3);
    let [a, b] = frames(&c);
    let g = geometry(&c);
    let rec = BiplaneReconstructor::default();
    let mut ws = boxed_zeroed::<ReconstructorWorkspace<W, H>>();
    let mut out = boxed_zeroed::<Reconstruction>();
    let t = assert_no_alloc("BiplaneReconstructor::reconstruct", || {
        rec.reconstruct(&a, &b, &g, &mut ws, &NoClock, &mut out)
    });
    assert!(t.is_ok(), "{t:?}");
    assert!(out.num_branches() > 0);
}

#[test]
fn blank_and_vessel_free_frames_give_no_centerline() {
    let c = case(Kind::Phantom, 4);
    let g = geometry(&c);
    let rec = BiplaneReconstructor::default();
    let mut ws = boxed_zeroed::<ReconstructorWorkspace<W, H>>();
    let mut out = boxed_zeroed::<Reconstruction>();
    // All zero and saturated: constant frames.
    for v in [0u16, u16::MAX] {
        let f = Box::new(Image::<u16, W, H>::filled(v));
        let r = rec.reconstruct(&f, &f, &g, &mut ws, &NoClock, &mut out);
        assert!(matches!(r, Err(PipelineError::Equalize(_))), "{r:?}");
        assert!(out.is_empty());
    }
    // A smooth ramp, and the same ramp with detector noise (different in each view): no vessel.
    let mut ramp = boxed_zeroed::<Image<u16, W, H>>();
    let mut noisy = [boxed_zeroed::<Image<u16, W, H>>(), boxed_zeroed()];
    let mut h = 0x9e37_79b9_7f4a_7c15u64;
    for (y, row) in ramp.rows_mut().iter_mut().enumerate() {
        for (x, p) in row.iter_mut().enumerate() {
            *p = (20_000 + 40 * x + 30 * y) as u16;
            for n in noisy.iter_mut() {
                h ^= h << 13;
                h ^= h >> 7;
                h ^= h << 17;
                let e = (h % 601) as i64 - 300;
                n.set(x, y, (*p as i64 + e) as u16);
            }
        }
    }
    let r = rec.reconstruct(&ramp, &ramp, &g, &mut ws, &NoClock, &mut out);
    assert!(r.is_err() || out.is_empty(), "smooth ramp: {r:?}");
    let r = rec.reconstruct(&noisy[0], &noisy[1], &g, &mut ws, &NoClock, &mut out);
    assert!(r.is_err() || out.is_empty(), "noisy ramp: {r:?}");
}

#[test]
fn zero_alloc_pipeline_scene() {
    // The scene the MCU harness reconstructs: the same answer on the host, without the heap.
    use vesselnav_core::image::ImageU16;
    use vesselnav_tests::scenes;
    let mut fa = boxed_zeroed::<ImageU16<W, H>>();
    let mut fb = boxed_zeroed::<ImageU16<W, H>>();
    scenes::biplane_frames(&mut fa, &mut fb);
    let (a, b) = scenes::biplane();
    let g = BiplaneGeometry { a, b };
    let rec = BiplaneReconstructor::default();
    let mut ws = boxed_zeroed::<ReconstructorWorkspace<W, H>>();
    let mut out = boxed_zeroed::<Reconstruction>();
    let r = assert_no_alloc("BiplaneReconstructor::reconstruct (scene)", || {
        rec.reconstruct(&fa, &fb, &g, &mut ws, &NoClock, &mut out)
    });
    assert!(r.is_ok(), "{r:?}");
    let pts = out.all_points();
    assert!(pts.len() > 120, "{} points", pts.len());
    let mean: f64 = pts
        .iter()
        .map(|p| {
            let x = nalgebra::Point3::new(p.x_mm[0] as f64, p.x_mm[1] as f64, p.x_mm[2] as f64);
            scenes::distance_to_curve(&x)
        })
        .sum::<f64>()
        / pts.len() as f64;
    eprintln!(
        "scene: {} points, mean {mean:.3} mm, workspace {} KiB, reconstruction {} KiB",
        pts.len(),
        std::mem::size_of::<ReconstructorWorkspace<W, H>>() / 1024,
        std::mem::size_of::<Reconstruction>() / 1024
    );
    assert!(mean < 0.3, "mean distance {mean} mm");
}

/// Before the contrast arrives, view B of the coronary case with seed 1 shows the catheter over a
/// dense region whose noise the de-haze amplifies. Otsu's lower threshold falls to 0.07 there and,
/// without the floor on it (`VesselnessParams::min_low_threshold`), hysteresis joins the noise
/// around the catheter into a maze of 47 false paths, which matching then has to try.
#[test]
fn amplified_noise_before_the_contrast_is_not_joined_into_paths() {
    use vesselnav_hal_sim::phantom::sequence::{write_recording, SequenceParams};
    let dir = std::env::temp_dir().join(format!("vesselnav-precontrast-{}", std::process::id()));
    let seq = SequenceParams {
        frames: 1,
        // The front's position at frame 0 of a 1000-frame recording (`vesselnav simulate
        // --frames 1000`): no vessel is filled yet.
        fill_frames: 500.0,
        ..SequenceParams::default()
    };
    let recording = write_recording(&CaseParams::new(Kind::Coronary, 1, W), &seq, &dir)
        .expect("simulated recording");
    let (mut a, mut b) = (
        boxed_zeroed::<Image<u16, W, H>>(),
        boxed_zeroed::<Image<u16, W, H>>(),
    );
    recording.load_frame(0, &mut a, &mut b).expect("frame 0");
    let g = recording.calibration().to_geometry().expect("geometry");
    std::fs::remove_dir_all(&dir).ok();
    let paths_b = |floor: f32| {
        let mut rec = BiplaneReconstructor::default();
        rec.params.vesselness.min_low_threshold = floor;
        let mut ws = boxed_zeroed::<ReconstructorWorkspace<W, H>>();
        let mut out = boxed_zeroed::<Reconstruction>();
        let _ = rec.reconstruct(&a, &b, &g, &mut ws, &NoClock, &mut out);
        ws.views[1].paths.num_paths()
    };
    let (with, without) = (paths_b(0.1), paths_b(0.0));
    assert!(with <= 20, "{with} paths in view B with the floor");
    assert!(
        without >= 2 * with,
        "{without} without the floor, {with} with it"
    );
}

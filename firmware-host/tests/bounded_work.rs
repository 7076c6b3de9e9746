//! Bounded work on adversarial inputs: white noise, checkerboards (periods 1, 2 and 8 px), a frame
//! that is all vessel (all dark, and an all-vessel mask given in place of the segmentation), and
//! 1-px grid masks (a junction every few pixels, holes too large to be filled) and 32 parallel
//! vessels per view (the most paths for matching). For each, the whole pipeline runs to an
//! answer (a reconstruction or an error, never a hang), and the iteration counts each
//! stage reports stay within the bounds `docs/timing.md` states at the default parameters:
//! thinning iterations (pixel words visited `2·it·H·⌈W/32⌉`), pruning rounds, skeleton graph
//! points and edges, paths, matching rounds, hypotheses and pair alignments, triangulated
//! correspondences and output points, and the pixel visits of the segmenter's hysteresis and
//! small-component removal (`10·W·H` and `11·W·H`). The figures are printed (`-- --nocapture`).

use vesselnav_core::config::{
    MAX_GRAPH_EDGES, MAX_GRAPH_POINTS, MAX_MATCHES, MAX_PATHS, MAX_RECON_POINTS,
    MAX_SEED_HYPOTHESES, PIPELINE_HEIGHT as H, PIPELINE_WIDTH as W,
};
use vesselnav_core::graph::{build, GraphWorkspace, SkeletonGraph};
use vesselnav_core::matching::MatchStats;
use vesselnav_core::skeleton::{skeletonize, SkeletonWorkspace};
use vesselnav_drivers::heap::boxed_zeroed;
use vesselnav_firmware_host::cmd::reconstruct::{params_for, Method};
use vesselnav_firmware_host::fuzzing::base_geometry;
use vesselnav_firmware_host::recon::{Frame, HostReconstructor, PipelineMask};

/// Thinning words visited at most, at the default 256 iterations (docs/timing.md).
const THIN_WORDS_BOUND: u64 = 2 * 256 * H as u64 * W.div_ceil(32) as u64;

enum Input {
    Frame(fn(usize, usize, &mut u64) -> u16),
    Mask(fn(usize, usize) -> bool),
}

fn noise(_: usize, _: usize, s: &mut u64) -> u16 {
    *s ^= *s << 13;
    *s ^= *s >> 7;
    *s ^= *s << 17;
    (*s >> 48) as u16
}

fn checker(x: usize, y: usize, p: usize) -> u16 {
    if (x / p + y / p).is_multiple_of(2) {
        8_000
    } else {
        56_000
    }
}

fn inputs() -> Vec<(&'static str, Input, Input)> {
    vec![
        ("noise", Input::Frame(noise), Input::Frame(noise)),
        (
            "checkerboard 1 px",
            Input::Frame(|x, y, _| checker(x, y, 1)),
            Input::Frame(|x, y, _| checker(x, y, 1)),
        ),
        (
            "checkerboard 2 px",
            Input::Frame(|x, y, _| checker(x, y, 2)),
            Input::Frame(|x, y, _| checker(y, x, 2)),
        ),
        (
            "checkerboard 8 px",
            Input::Frame(|x, y, _| checker(x, y, 8)),
            Input::Frame(|x, y, _| checker(x + 3, y, 8)),
        ),
        (
            // All dark but a one-pixel bright border, so the frame has two grey levels.
            "all-vessel frame",
            Input::Frame(|x, y, _| if x == 0 || y == 0 { 60_000 } else { 1_000 }),
            Input::Frame(|x, y, _| {
                if x == W - 1 || y == H - 1 {
                    60_000
                } else {
                    1_000
                }
            }),
        ),
        (
            "all-vessel mask",
            Input::Mask(|_, _| true),
            Input::Mask(|_, _| true),
        ),
        (
            "1-px grid masks (holes 4 and 6 px wide)",
            Input::Mask(|x, y| x.is_multiple_of(5) || y.is_multiple_of(5)),
            Input::Mask(|x, y| x.is_multiple_of(7) || y.is_multiple_of(7)),
        ),
        (
            // 32 parallel vessels of 60 px in each view (1920 path points, within the
            // path set's capacity), all in each other's epipolar bands: many paths to pair.
            "32 parallel lines",
            Input::Mask(|x, y| x % 8 == 1 && (90..150).contains(&y)),
            Input::Mask(|x, y| x % 8 == 4 && (90..150).contains(&y)),
        ),
    ]
}

fn fill_frame(f: fn(usize, usize, &mut u64) -> u16, seed: u64, out: &mut Frame) {
    let mut s = seed;
    for (y, row) in out.rows_mut().iter_mut().enumerate() {
        for (x, p) in row.iter_mut().enumerate() {
            *p = f(x, y, &mut s);
        }
    }
}

fn fill_mask(f: fn(usize, usize) -> bool, out: &mut PipelineMask) {
    for (y, row) in out.rows_mut().iter_mut().enumerate() {
        for (x, p) in row.iter_mut().enumerate() {
            *p = f(x, y);
        }
    }
}

#[test]
fn every_stage_stays_within_its_bound_on_adversarial_inputs() {
    let geometry = base_geometry();
    let params = params_for(Method::Dlt);
    let mut skel_ws: Box<SkeletonWorkspace<W, H>> = boxed_zeroed();
    let mut skel: Box<PipelineMask> = boxed_zeroed();
    let mut graph: Box<SkeletonGraph> = boxed_zeroed();
    let mut graph_ws: Box<GraphWorkspace<W, H>> = boxed_zeroed();
    for (name, a, b) in inputs() {
        let mut fa: Box<Frame> = boxed_zeroed();
        let mut fb: Box<Frame> = boxed_zeroed();
        let mut masks: [Box<PipelineMask>; 2] = [boxed_zeroed(), boxed_zeroed()];
        let mut given = false;
        for (k, input) in [a, b].into_iter().enumerate() {
            let frame = if k == 0 { &mut fa } else { &mut fb };
            match input {
                Input::Frame(f) => fill_frame(f, 0x9E37_79B9 + k as u64, frame),
                Input::Mask(f) => {
                    // A plain ramp for the frames: the masks decide what is vessel.
                    fill_frame(|x, y, _| (x * 200 + y * 50) as u16, 0, frame);
                    fill_mask(f, &mut masks[k]);
                    given = true;
                }
            }
        }
        // A fresh reconstructor per input: no statistic carries over from the last one.
        let mut rec = HostReconstructor::new(params, false);
        let result = if given {
            rec.run_with_masks(&fa, &fb, &geometry, [&masks[0], &masks[1]])
        } else {
            rec.run(&fa, &fb, &geometry)
        };
        let outcome = match &result {
            Ok(r) => format!("ok, {} ms", r.latency_us / 1000),
            Err(e) => format!("error: {e}"),
        };
        println!("{name}: {outcome}");
        // Per view: the skeleton and graph stages again, on the mask the run produced, for their
        // iteration counts.
        for (v, view) in rec.workspace.views.iter().enumerate() {
            let s = skeletonize(&view.mask, &mut skel, &params.skeleton, &mut skel_ws)
                .expect("skeletonize takes any mask");
            let words = 2 * u64::from(s.thin_iterations) * H as u64 * W.div_ceil(32) as u64;
            let g = build(&skel, &mut graph, &mut graph_ws);
            println!(
                "  view {v}: mask {} px; thinning {} iterations ({words} words), pruning {} rounds; \
                 graph {:?}; {} paths",
                view.mask.count(),
                s.thin_iterations,
                s.prune_rounds,
                g.map(|g| (g.points, g.edges)),
                view.paths.num_paths()
            );
            assert!(
                s.thin_iterations <= params.skeleton.max_thin_iterations,
                "{name}"
            );
            assert!(words <= THIN_WORDS_BOUND, "{name}");
            assert!(s.prune_rounds <= params.skeleton.max_prune_rounds, "{name}");
            if let Ok(g) = g {
                assert!(
                    g.points <= MAX_GRAPH_POINTS && g.edges <= MAX_GRAPH_EDGES,
                    "{name}"
                );
            }
            assert!(view.paths.num_paths() <= MAX_PATHS, "{name}");
            // Hysteresis and small-component removal of the segmenter (frames only; a given
            // mask skips them). A fresh reconstructor: zero when the segmenter stopped early.
            let (hyst, comps) = view.vesselness().visits();
            println!("  view {v}: hysteresis {hyst} visits, components {comps} visits");
            assert!(hyst <= 10 * W * H, "{name}: hysteresis {hyst}");
            assert!(comps <= 11 * W * H, "{name}: components {comps}");
        }
        let m = rec.workspace.match_stats;
        let r = rec.workspace.recon_stats;
        println!(
            "  matching: {} rounds, {} hypotheses, {} pair alignments; triangulated {}, {} points",
            m.rounds, m.hypotheses, m.pair_evaluations, r.triangulated, r.points
        );
        let rounds_bound = params.matching.max_rounds * MatchStats::passes_bound(&params.matching);
        assert!(m.rounds as usize <= rounds_bound, "{name}");
        assert!(m.hypotheses as usize <= 1 + MAX_SEED_HYPOTHESES, "{name}");
        let searches = (m.hypotheses as u64).max(1);
        let pair_bound = searches * rounds_bound as u64 * (MAX_PATHS * MAX_PATHS) as u64;
        assert!(u64::from(m.pair_evaluations) <= pair_bound, "{name}");
        assert!(r.triangulated as usize <= MAX_MATCHES, "{name}");
        assert!(r.points as usize <= MAX_RECON_POINTS, "{name}");
        if result.is_ok() {
            assert!(rec.output.num_branches() as u32 == r.branches, "{name}");
        }
    }
}

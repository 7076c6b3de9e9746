//! The matching's searches run step by step (`first_search_in`, `start_search_in`,
//! `finish_searches_in`), with their rounds' alignments split between two threads (`Fork`), and
//! on two threads give exactly what `match_views` gives on one: on simulated scenes where
//! several searches run, with their true masks and with the segmentation.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use vesselnav_core::config::{PIPELINE_HEIGHT as H, PIPELINE_WIDTH as W};
use vesselnav_core::geometry::BiplaneGeometry;
use vesselnav_core::image::{Image, Mask};
use vesselnav_core::matching::{
    finish_searches_in, first_search_in, match_views, start_search_in, start_search_until_in, Fork,
    Join, MatchError, MatchParams, MatchScratch, MatchStats, MatchWorkspace, Matches, SearchChoice,
    SearchPlan,
};
use vesselnav_core::paths::PathSet;
use vesselnav_drivers::heap::boxed_zeroed;
use vesselnav_firmware_host::cmd::reconstruct::branches;
use vesselnav_firmware_host::recon::HostReconstructor;
use vesselnav_hal_sim::phantom::tree::Kind;
use vesselnav_tests::cases::{case, frames, geometry, masks};

/// Scenes in which the first search lists further starts (2-4 searches each), and in most of
/// them (with the true masks or the segmentation) a later search's tree is kept; in coronary 33
/// (segmentation) the choice wants a start only after a later tree is kept. In coronary 23
/// (true masks) and thin 21 (segmentation) the orphan round adds pairs to a kept tree that is
/// not the last one searched, and gives another tree where it compares them with the last
/// search's 3D points instead of the kept tree's (`finish_searches_in`'s `points_current`).
const SCENES: [(Kind, u64); 10] = [
    (Kind::Coronary, 2),
    (Kind::Coronary, 4),
    (Kind::Coronary, 16),
    (Kind::Coronary, 23),
    (Kind::Coronary, 28),
    (Kind::Coronary, 33),
    (Kind::Thin, 2),
    (Kind::Thin, 21),
    (Kind::Thin, 42),
    (Kind::Phantom, 23),
];

struct Scene {
    frames: [Box<Image<u16, W, H>>; 2],
    masks: [Box<Mask<W, H>>; 2],
    geometry: BiplaneGeometry,
}

fn scene(kind: Kind, seed: u64) -> Scene {
    let c = case(kind, seed);
    Scene {
        frames: frames(&c),
        masks: masks(&c),
        geometry: geometry(&c),
    }
}

/// What a reconstructor matched and reconstructed (its matches, their statistics and the
/// centerline), after a run with the true masks or with the segmentation.
fn run(rec: &mut HostReconstructor, s: &Scene, true_masks: bool) -> (Vec<u8>, MatchStats, String) {
    let r = if true_masks {
        rec.run_with_masks(
            &s.frames[0],
            &s.frames[1],
            &s.geometry,
            [&s.masks[0], &s.masks[1]],
        )
    } else {
        rec.run(&s.frames[0], &s.frames[1], &s.geometry)
    };
    let ws = &rec.workspace;
    (
        matches_bytes(&ws.matches),
        ws.match_stats,
        format!("{:?} {:?}", r.err(), branches(&rec.output)),
    )
}

/// The matches as comparable bytes (pairs and correspondences, every field).
fn matches_bytes(m: &Matches) -> Vec<u8> {
    format!("{:?} {:?}", m.pairs(), m.all()).into_bytes()
}

#[test]
fn two_threads_match_as_one_where_several_searches_run() {
    let mut one = HostReconstructor::new(Default::default(), false);
    let mut two = HostReconstructor::new(Default::default(), true);
    let mut most_searches = 0;
    for (kind, seed) in SCENES {
        let s = scene(kind, seed);
        for true_masks in [true, false] {
            let (m1, st1, c1) = run(&mut one, &s, true_masks);
            let (m2, st2, c2) = run(&mut two, &s, true_masks);
            let what = format!("{kind:?} {seed} true masks {true_masks}");
            assert_eq!(st1, st2, "{what}");
            assert!(m1 == m2, "{what}: the matches differ");
            assert!(c1 == c2, "{what}: the centerlines differ");
            most_searches = most_searches.max(st1.hypotheses);
        }
    }
    // Two further searches at least in one scene: a batch shared by both threads.
    assert!(
        most_searches >= 3,
        "at most {most_searches} searches per pair"
    );
}

/// The paths of both views of a scene (true masks), from the reconstructor's workspace.
fn paths(s: &Scene) -> [Box<PathSet>; 2] {
    let mut rec = HostReconstructor::new(Default::default(), false);
    rec.run_with_masks(
        &s.frames[0],
        &s.frames[1],
        &s.geometry,
        [&s.masks[0], &s.masks[1]],
    )
    .expect("reconstruction");
    [0, 1].map(|v| {
        let mut p = boxed_zeroed::<PathSet>();
        p.copy_from(&rec.workspace.views[v].paths);
        p
    })
}

/// Two scoped threads (`b` on a new one), counting the joins.
#[derive(Default)]
struct Threads(AtomicUsize);

impl Join for Threads {
    fn join(&self, a: &mut (dyn FnMut() + Send), b: &mut (dyn FnMut() + Send)) {
        self.0.fetch_add(1, Ordering::Relaxed);
        std::thread::scope(|s| {
            s.spawn(b);
            a();
        });
    }
}

/// The fork of `threads` with `helper`'s scratch, if any.
fn fork<'a>(threads: Option<&'a Threads>, helper: &'a mut MatchScratch) -> Option<Fork<'a>> {
    threads.map(|join| Fork {
        join,
        scratch: helper,
    })
}

/// Every start searched in reverse order, each into its own tree, with the first round's
/// alignments reused or forgotten, and with every step's alignments split between two threads
/// where `threads` is given; the choice replayed in the plan's order; the orphan round.
fn stepwise(
    a: &PathSet,
    b: &PathSet,
    g: &BiplaneGeometry,
    params: &MatchParams,
    forget: bool,
    threads: Option<&Threads>,
) -> (Vec<u8>, MatchStats) {
    let mut ws = boxed_zeroed::<MatchWorkspace>();
    let mut plan = boxed_zeroed::<SearchPlan>();
    let mut out = boxed_zeroed::<Matches>();
    let mut helper = boxed_zeroed::<MatchWorkspace>();
    first_search_in(
        a,
        b,
        g,
        params,
        &mut ws.scratch,
        &mut ws.buffers,
        &mut plan,
        &mut out,
        fork(threads, &mut helper.scratch),
    )
    .expect("first search");
    if forget {
        plan.forget_first_round();
    }
    let n = plan.len();
    let mut trees: Vec<Box<Matches>> = (0..n).map(|_| boxed_zeroed()).collect();
    let mut stats = vec![MatchStats::default(); n];
    for k in (0..n).rev() {
        stats[k] = start_search_in(
            a,
            b,
            g,
            params,
            &plan,
            k,
            &mut ws.scratch,
            &mut ws.buffers,
            &mut trees[k],
            fork(threads, &mut helper.scratch),
        )
        .expect("search");
    }
    // A search whose caller stops it stops; one not stopped finds what the others found.
    if n > 0 {
        let mut tree = boxed_zeroed::<Matches>();
        for stop in [true, false] {
            let r = start_search_until_in(
                a,
                b,
                g,
                params,
                &plan,
                0,
                &mut ws.scratch,
                &mut ws.buffers,
                &mut tree,
                &AtomicBool::new(stop),
            );
            if stop {
                assert!(matches!(r, Err(MatchError::Stopped)), "{r:?}");
            } else {
                assert_eq!(r.expect("search"), stats[0]);
                assert!(matches_bytes(&tree) == matches_bytes(&trees[0]));
            }
        }
    }
    let mut choice = SearchChoice::new(&plan, &out);
    for k in 0..n {
        let kept = choice.kept().map_or(&*out, |j| &*trees[j]);
        if choice.wants(&plan, k, kept) {
            choice.offer(k, &trees[k], stats[k], params);
        }
    }
    if let Some(j) = choice.kept() {
        out.copy_from(&trees[j]);
    }
    let st = finish_searches_in(
        a,
        b,
        g,
        params,
        &plan,
        &choice,
        false,
        &mut ws.scratch,
        &mut ws.buffers,
        &mut out,
        fork(threads, &mut helper.scratch),
    )
    .expect("finish");
    (matches_bytes(&out), st)
}

#[test]
fn searches_in_any_order_from_the_first_rounds_alignments_and_split_match_as_match_views() {
    let params = MatchParams::default();
    let mut ws = boxed_zeroed::<MatchWorkspace>();
    let mut out = boxed_zeroed::<Matches>();
    let mut fewer = 0;
    let threads = Threads::default();
    for (kind, seed) in SCENES {
        let s = scene(kind, seed);
        let [a, b] = paths(&s);
        let g = &s.geometry;
        let st = match_views(&a, &b, g, &params, &mut ws, &mut out).expect("matching");
        let whole = matches_bytes(&out);
        let (reused, st_reused) = stepwise(&a, &b, g, &params, false, None);
        let (fresh, st_fresh) = stepwise(&a, &b, g, &params, true, None);
        let joins_before = threads.0.load(Ordering::Relaxed);
        let (split, st_split) = stepwise(&a, &b, g, &params, false, Some(&threads));
        let what = format!("{kind:?} {seed}");
        assert!(
            threads.0.load(Ordering::Relaxed) > joins_before,
            "{what}: no round split its alignments"
        );
        assert!(
            split == whole,
            "{what}: alignments split between two threads change the matches"
        );
        assert_eq!(st_split, st, "{what}");
        assert!(
            reused == whole,
            "{what}: reused alignments change the matches"
        );
        assert!(
            fresh == whole,
            "{what}: step by step differs from match_views"
        );
        // Only the count of alignments computed differs.
        assert_eq!(st_reused, st, "{what}");
        assert_eq!(
            MatchStats {
                pair_evaluations: st.pair_evaluations,
                ..st_fresh
            },
            st,
            "{what}"
        );
        assert!(st_fresh.pair_evaluations >= st.pair_evaluations, "{what}");
        fewer += usize::from(st_fresh.pair_evaluations > st.pair_evaluations);
    }
    assert!(
        fewer >= 4,
        "the first round's alignments saved work in {fewer} scenes"
    );
}

//! The matching on the two cores, with exactly the result of
//! [`vesselnav_core::matching::match_views_in`] on one core: a pair's further searches (the
//! seed hypotheses, the other first pair) run on the other thread while the first search
//! finishes and side by side after it, and a search that runs alone shares each of its rounds'
//! alignments with the other thread ([`vesselnav_core::matching::Fork`]).
//!
//! With the core's steps ([`vesselnav_core::matching::first_round_in`],
//! `rest_of_first_search_in`, `start_search_in`, `start_search_until_in`, `SearchChoice`,
//! `finish_searches_in`), everything runs on the pool (`install`), where handing work to the
//! other thread costs little:
//! 1. the first round of the first search on one thread, its alignments shared; it lists the
//!    further starts (all the seed hypotheses);
//! 2. the rest of the first search on that thread while the helper (with its own matching
//!    scratch, prepared for the pair) searches those starts, each into a tree of its own; once
//!    the first tree is known, a start it holds is not wanted (the helper's search of it stops
//!    at its next round) and both threads take the starts left;
//! 3. the choice replayed in the plan's order with those trees; a start that it wants only
//!    because a later tree was kept (rare), or that came after the first round (the other
//!    first pair), is searched then, with the later starts it may want too, in a batch shared
//!    by the two threads (a batch of one start shares its rounds instead);
//! 4. the kept tree to the pipeline's matches and the orphan round on it, its rounds shared.
//!
//! Every search starts from a fresh state, and each alignment depends only on what its round
//! starts from, so where they run does not change what they find (`tests/tests/searches.rs`
//! compares the two-thread reconstructor with the one-thread one, and the split rounds and the
//! stopped searches with `match_views`).
//!
//! Memory: a second matching workspace (1.6 MB; its scratch also holds the split rounds' second
//! half), a search plan (0.23 MB), and for each thread a tree for each search it may run (twice
//! the most starts, [`MAX_FURTHER_STARTS`]: 18 of 84 KB), allocated once: 4.9 MB.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use vesselnav_core::geometry::BiplaneGeometry;
use vesselnav_core::matching::{
    finish_searches_in, first_round_in, prepare_pair_in, rest_of_first_search_in, start_search_in,
    start_search_until_in, Fork, Join, MatchBuffers, MatchError, MatchParams, MatchScratch,
    MatchStats, MatchWorkspace, Matches, SearchChoice, SearchPlan, MAX_FURTHER_STARTS,
};
use vesselnav_core::paths::PathSet;
use vesselnav_drivers::heap::boxed_zeroed_resident;

/// The two threads' share of the further searches (side 0: the thread of the first search,
/// side 1: the helper).
const SIDES: usize = 2;

/// Most searches one side runs for a pair: each start once while the first search finishes,
/// and once more in the batches after it where the plan changed (a start after the first round
/// moves the others).
const TREES: usize = 2 * MAX_FURTHER_STARTS;

/// What one side's searches found: the statistics (or the error) of each, in its order.
type Results = [Option<Result<MatchStats, MatchError>>; TREES];

/// The memory of the matching on two cores, allocated once (see the module documentation).
pub struct TwoCoreMatching {
    helper: Box<MatchWorkspace>,
    plan: Box<SearchPlan>,
    /// Each side's trees, in the order of its searches.
    trees: [Vec<Box<Matches>>; SIDES],
}

impl Default for TwoCoreMatching {
    fn default() -> Self {
        Self::new()
    }
}

impl TwoCoreMatching {
    /// The memory, written now (not by page faults during the first frames).
    pub fn new() -> Self {
        let trees = |n: usize| (0..n).map(|_| boxed_zeroed_resident()).collect();
        Self {
            helper: boxed_zeroed_resident(),
            plan: boxed_zeroed_resident(),
            trees: [trees(TREES), trees(TREES)],
        }
    }

    /// Matches the paths of `a` and `b` as [`vesselnav_core::matching::match_views_in`] does,
    /// with the same arguments, its searches shared by the two threads of `pool`.
    ///
    /// # Errors
    /// As [`vesselnav_core::matching::match_views_in`].
    #[allow(clippy::too_many_arguments)]
    pub fn run(
        &mut self,
        pool: &rayon::ThreadPool,
        a: &PathSet,
        b: &PathSet,
        geom: &BiplaneGeometry,
        params: &MatchParams,
        scratch: &mut MatchScratch,
        buffers: &mut MatchBuffers,
        out: &mut Matches,
    ) -> Result<MatchStats, MatchError> {
        // On the pool's threads, where handing half of a round to the other one is cheap.
        pool.install(|| self.run_in_pool(pool, a, b, geom, params, scratch, buffers, out))
    }

    #[allow(clippy::too_many_arguments)]
    fn run_in_pool(
        &mut self,
        pool: &rayon::ThreadPool,
        a: &PathSet,
        b: &PathSet,
        geom: &BiplaneGeometry,
        params: &MatchParams,
        scratch: &mut MatchScratch,
        buffers: &mut MatchBuffers,
        out: &mut Matches,
    ) -> Result<MatchStats, MatchError> {
        let helper = &mut *self.helper;
        let plan = &mut *self.plan;
        let join = PoolJoin(pool);
        // The first round of the first search on this thread, its alignments shared with the
        // other one (the helper's scratch holds their half).
        let begun = first_round_in(
            a,
            b,
            geom,
            params,
            scratch,
            buffers,
            plan,
            out,
            fork(&join, &mut helper.scratch),
        )?;
        // The helper's scratch is prepared with its first search.
        let mut helper_prepared = false;
        // Whether a further search ran in the first search's scratch (its 3D points are then
        // another tree's).
        let mut first_scratch_reused = false;
        let mut slot: [Option<(usize, usize)>; MAX_FURTHER_STARTS] = [None; MAX_FURTHER_STARTS];
        let mut used = [0usize; SIDES];
        let mut results: [Results; SIDES] = [const { [const { None }; TREES] }; 2];
        let first = if plan.is_empty() {
            rest_of_first_search_in(
                a,
                b,
                geom,
                params,
                plan,
                begun,
                scratch,
                buffers,
                out,
                fork(&join, &mut helper.scratch),
            )?
        } else {
            // The starts listed by the first round, searched on the helper while this thread
            // finishes the first search; then by both threads, those the first tree does not
            // hold. A search of a start the first tree holds stops at its next round.
            let early = plan.len();
            let plan_now = &*plan;
            let next = AtomicUsize::new(0);
            let unwanted: [AtomicBool; MAX_FURTHER_STARTS] =
                [const { AtomicBool::new(false) }; MAX_FURTHER_STARTS];
            let [t0, t1] = &mut self.trees;
            let [r0, r1] = &mut results;
            let mut searched = [[0usize; TREES]; SIDES];
            let mut count = [0usize; SIDES];
            let [s0, s1] = &mut searched;
            let [c0, c1] = &mut count;
            let (first, helper_ok) = pool.join(
                || {
                    let first = rest_of_first_search_in(
                        a, b, geom, params, plan_now, begun, scratch, buffers, out, None,
                    );
                    let choice = SearchChoice::new(plan_now, out);
                    for (k, u) in unwanted.iter().enumerate().take(early) {
                        u.store(
                            first.is_err() || !choice.wants(plan_now, k, out),
                            Ordering::Relaxed,
                        );
                    }
                    if first.is_ok() {
                        while let Some(k) = take(&next, early, &unwanted, true) {
                            r0[*c0] = Some(start_search_in(
                                a,
                                b,
                                geom,
                                params,
                                plan_now,
                                k,
                                scratch,
                                buffers,
                                &mut t0[*c0],
                                None,
                            ));
                            s0[*c0] = k;
                            *c0 += 1;
                        }
                    }
                    first
                },
                || {
                    let ok = prepare_pair_in(
                        a,
                        b,
                        geom,
                        params,
                        &mut helper.scratch,
                        &mut helper.buffers,
                    )
                    .is_ok();
                    while let Some(k) = take(&next, early, &unwanted, ok) {
                        let r = start_search_until_in(
                            a,
                            b,
                            geom,
                            params,
                            plan_now,
                            k,
                            &mut helper.scratch,
                            &mut helper.buffers,
                            &mut t1[*c1],
                            &unwanted[k],
                        );
                        if !matches!(r, Err(MatchError::Stopped)) {
                            r1[*c1] = Some(r);
                            s1[*c1] = k;
                            *c1 += 1;
                        }
                    }
                    ok
                },
            );
            let first = first?;
            helper_prepared = helper_ok;
            first_scratch_reused = count[0] > 0;
            used = count;
            // The trees found belong to the final plan's starts of the same pairs (the other
            // first pair may have come after the first round, before the seed hypotheses).
            let finals = first.starts();
            for (side, list) in searched.iter().enumerate() {
                for (i, &k) in list[..count[side]].iter().enumerate() {
                    let pair = begun.starts()[k];
                    if let Some(f) =
                        (0..finals.len()).find(|&f| finals[f] == pair && slot[f].is_none())
                    {
                        slot[f] = Some((side, i));
                    }
                }
            }
            first
        };
        plan.conclude(first);
        let plan = &*plan;
        // Replays the choice with the trees found so far; where it wants a start not searched
        // yet, searches that start and every later one the tree kept then does not hold (which
        // are wanted unless an earlier of them is kept), shared by the two threads, and replays
        // again. Each batch holds the start the replay stopped at, so this ends.
        let choice = loop {
            let mut choice = SearchChoice::new(plan, out);
            let mut pending = None;
            for k in 0..plan.len() {
                if !choice.wants(plan, k, kept_tree(&choice, &slot, &self.trees, out)) {
                    continue;
                }
                let Some((s, i)) = slot[k] else {
                    pending = Some(k);
                    break;
                };
                let stats = results[s][i].expect("a slot's search has run")?;
                choice.offer(k, &self.trees[s][i], stats, params);
            }
            let Some(p) = pending else {
                break choice;
            };
            let mut lists = [[0usize; MAX_FURTHER_STARTS]; SIDES];
            let mut count = [0usize; SIDES];
            let kept = kept_tree(&choice, &slot, &self.trees, out);
            for (k, s) in slot.iter().enumerate().take(plan.len()).skip(p) {
                if s.is_none() && (k == p || choice.wants(plan, k, kept)) {
                    let side = (count[0] + count[1]) % SIDES;
                    lists[side][count[side]] = k;
                    count[side] += 1;
                }
            }
            for (side, list) in lists.iter().enumerate() {
                for (q, &k) in list[..count[side]].iter().enumerate() {
                    slot[k] = Some((side, used[side] + q));
                }
            }
            let [t0, t1] = &mut self.trees;
            let [r0, r1] = &mut results;
            let (f0, f1) = (used[0], used[1]);
            let search = |list: &[usize],
                          trees: &mut [Box<Matches>],
                          res: &mut [Option<Result<MatchStats, MatchError>>],
                          scratch: &mut MatchScratch,
                          buffers: &mut MatchBuffers,
                          mut other: Option<&mut MatchScratch>| {
                for (q, &k) in list.iter().enumerate() {
                    res[q] = Some(start_search_in(
                        a,
                        b,
                        geom,
                        params,
                        plan,
                        k,
                        scratch,
                        buffers,
                        &mut trees[q],
                        other.as_deref_mut().and_then(|h| fork(&join, h)),
                    ));
                }
            };
            let (l0, l1) = (&lists[0][..count[0]], &lists[1][..count[1]]);
            if l1.is_empty() {
                // One search: its rounds' alignments shared by the two threads. (This
                // overwrites the helper's pair costs, not its prepared views: every search
                // starts by resetting the costs.)
                search(
                    l0,
                    &mut t0[f0..],
                    &mut r0[f0..],
                    scratch,
                    buffers,
                    Some(&mut helper.scratch),
                );
            } else {
                let ((), helper_ok) = pool.join(
                    || search(l0, &mut t0[f0..], &mut r0[f0..], scratch, buffers, None),
                    || {
                        let ok = helper_prepared
                            || prepare_pair_in(
                                a,
                                b,
                                geom,
                                params,
                                &mut helper.scratch,
                                &mut helper.buffers,
                            )
                            .is_ok();
                        if ok {
                            search(
                                l1,
                                &mut t1[f1..],
                                &mut r1[f1..],
                                &mut helper.scratch,
                                &mut helper.buffers,
                                None,
                            );
                        }
                        ok
                    },
                );
                helper_prepared = helper_ok;
                if !helper_ok {
                    // The first search's checks are the helper's, so this does not happen;
                    // were it to, side 1's starts run in the first search's scratch.
                    search(l1, &mut t1[f1..], &mut r1[f1..], scratch, buffers, None);
                    first_scratch_reused = true;
                }
            }
            first_scratch_reused |= !l0.is_empty();
            used[0] += count[0];
            used[1] += count[1];
        };
        if let Some((s, i)) = choice.kept().and_then(|j| slot[j]) {
            out.copy_from(&self.trees[s][i]);
        }
        // The first search's points are still in `scratch` only where nothing ran after it.
        let points_current = choice.kept().is_none() && !first_scratch_reused;
        finish_searches_in(
            a,
            b,
            geom,
            params,
            plan,
            &choice,
            points_current,
            scratch,
            buffers,
            out,
            fork(&join, &mut helper.scratch),
        )
    }
}

/// The next start of the first `n` for a thread (none where `go` is false): the shared
/// counter's next one not known to be unwanted.
fn take(next: &AtomicUsize, n: usize, unwanted: &[AtomicBool], go: bool) -> Option<usize> {
    if !go {
        return None;
    }
    loop {
        let k = next.fetch_add(1, Ordering::Relaxed);
        if k >= n {
            return None;
        }
        if !unwanted[k].load(Ordering::Relaxed) {
            return Some(k);
        }
    }
}

/// The second core for a search: `join`, with `helper` for its half of the alignments.
fn fork<'a>(join: &'a PoolJoin<'_>, helper: &'a mut MatchScratch) -> Option<Fork<'a>> {
    Some(Fork {
        join,
        scratch: helper,
    })
}

/// The pool's two threads as the matching's [`Join`].
struct PoolJoin<'a>(&'a rayon::ThreadPool);

impl Join for PoolJoin<'_> {
    fn join(&self, a: &mut (dyn FnMut() + Send), b: &mut (dyn FnMut() + Send)) {
        self.0.join(a, b);
    }
}

/// The tree the choice keeps so far: a further search's (its `slot`'s tree) or the first one's.
fn kept_tree<'a>(
    choice: &SearchChoice,
    slot: &[Option<(usize, usize)>; MAX_FURTHER_STARTS],
    trees: &'a [Vec<Box<Matches>>; SIDES],
    first: &'a Matches,
) -> &'a Matches {
    match choice.kept().and_then(|j| slot[j]) {
        Some((s, i)) => &trees[s][i],
        None => first,
    }
}

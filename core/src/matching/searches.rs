//! The searches of one pair and the choice among them, step by step, so that a caller with
//! more than one core can run the further searches side by side and still get exactly what
//! [`super::match_views`] gives.
//!
//! [`super::match_views_in`] is these steps in order on one core:
//! 1. [`first_search_in`]: the checks, the preparation of both views' paths (their epipolar
//!    coordinates and the tip anchors), the first search (from the confident seeds) into `out`,
//!    and the [`SearchPlan`]: the further starts that search listed.
//! 2. For each start of the plan that [`SearchChoice::wants`] given the tree kept so far,
//!    [`start_search_in`] into some tree, offered to [`SearchChoice::offer`]. Every search starts
//!    from a fresh state, so a scratch prepared by [`prepare_pair_in`] for the same pair (another
//!    core's) gives the same tree as the first one's.
//! 3. [`finish_searches_in`] with the kept tree in `out`: the orphan round and the statistics.
//!
//! A caller that runs the starts speculatively (before knowing whether the choice wants them)
//! replays step 2 in the plan's order with the trees it has, and gets the same kept tree: which
//! starts are wanted depends only on the trees kept before them.
//!
//! Step 1 is itself two steps, [`first_round_in`] and [`rest_of_first_search_in`] (then
//! [`SearchPlan::conclude`]): after the first round the plan holds the first round's
//! alignments and the starts listed so far, so their searches can run on another core while
//! the first search finishes, each stopped ([`start_search_until_in`]) once the first tree
//! turns out to hold its start.

use super::{
    align, finish_stats, prepare, search, Correspondence, FirstRound, Fork, MatchBuffers,
    MatchError, MatchParams, MatchScratch, MatchStats, Matches, PairCache, PairCaches, Ws, NO_PATH,
};
use crate::config::{MAX_PATHS, MAX_PATH_POINTS, MAX_SEED_HYPOTHESES};
use crate::geometry::BiplaneGeometry;
use crate::paths::PathSet;
use core::sync::atomic::AtomicBool;

/// Most starts a plan holds after the first search: the other first pair and the seed
/// hypotheses.
pub const MAX_FURTHER_STARTS: usize = MAX_SEED_HYPOTHESES + 1;

/// What the first search of a pair found and what follows it: its statistics, the further
/// starts in the order in which the choice takes them, and the alignments of its first round,
/// which every further search starts from (the same pairs from the same state: nothing
/// claimed), so that their first round only recounts them. About 230 KB; all-zero is a valid
/// value; [`SearchPlan::new`] is `const`.
#[derive(Clone)]
pub struct SearchPlan {
    starts: [[u16; 2]; MAX_FURTHER_STARTS],
    n: usize,
    /// The statistics after the preparation (what every further search starts from).
    base: MatchStats,
    /// The first search's statistics.
    first: MatchStats,
    first_round: PairCaches,
}

impl Default for SearchPlan {
    fn default() -> Self {
        Self::new()
    }
}

impl SearchPlan {
    /// An empty plan (usable in a `static`).
    pub const fn new() -> Self {
        Self {
            starts: [[0; 2]; MAX_FURTHER_STARTS],
            n: 0,
            base: MatchStats::ZERO,
            first: MatchStats::ZERO,
            first_round: [[PairCache::EMPTY; MAX_PATHS]; MAX_PATHS],
        }
    }

    /// How many further starts there are.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether the first search is the only one.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Forgets the first round's alignments: the further searches and the orphan round then
    /// align every pair afresh, with the same result and more work (what the tests compare).
    pub fn forget_first_round(&mut self) {
        for row in self.first_round.iter_mut() {
            row.fill(PairCache::EMPTY);
        }
    }

    /// Completes the plan with what [`rest_of_first_search_in`] returned: the first search's
    /// statistics and every further start (the other first pair may have come after the
    /// first round).
    pub fn conclude(&mut self, first: FirstRoundDone) {
        self.first = first.stats;
        self.starts = first.starts;
        self.n = first.n;
    }
}

/// The choice among a pair's searches: the first one is kept until a later one beats the kept
/// one's score by [`MatchParams::hypothesis_margin`]; a start that the kept tree already matched
/// is not searched (it would grow the same tree again).
#[derive(Debug, Clone, Copy)]
pub struct SearchChoice {
    /// The start whose tree is kept; `None`: the first search's.
    kept: Option<usize>,
    score: f32,
    stats: MatchStats,
    evaluations: u32,
    tried: u32,
}

impl SearchChoice {
    /// The choice with the first search (`first`, the tree [`first_search_in`] wrote) kept.
    pub fn new(plan: &SearchPlan, first: &Matches) -> Self {
        Self {
            kept: None,
            score: search::score(first),
            stats: plan.first,
            evaluations: plan.first.pair_evaluations,
            tried: 0,
        }
    }

    /// Which start's tree is kept; `None`: the first search's.
    pub fn kept(&self) -> Option<usize> {
        self.kept
    }

    /// Whether start `k` of `plan` is to be searched, `kept` being the kept tree
    /// ([`Self::kept`]'s): not where that tree already holds the start's pair.
    pub fn wants(&self, plan: &SearchPlan, k: usize, kept: &Matches) -> bool {
        let [si, sj] = plan.starts[k];
        !kept
            .pairs()
            .iter()
            .any(|p| p.path_a == si && p.path_b == sj)
    }

    /// Offers the tree that start `k`'s search found, with its statistics; returns whether it
    /// is kept now. Offer the starts in the plan's order, each only where [`Self::wants`] said
    /// so.
    pub fn offer(
        &mut self,
        k: usize,
        tree: &Matches,
        stats: MatchStats,
        params: &MatchParams,
    ) -> bool {
        self.evaluations += stats.pair_evaluations;
        self.tried += 1;
        let score = search::score(tree);
        let keep = score > (1.0 + params.hypothesis_margin) * self.score;
        if keep {
            self.kept = Some(k);
            self.score = score;
            self.stats = stats;
        }
        keep
    }
}

/// One pair's refined correspondences before filtering (scratch of every search).
type Tmp = [Correspondence; MAX_PATH_POINTS];

/// The checks of every step and the pair's epipolar geometry.
pub(super) fn epipolar(
    a: &PathSet,
    b: &PathSet,
    geom: &BiplaneGeometry,
    params: &MatchParams,
) -> Result<prepare::Epipolar, MatchError> {
    if !params.valid() {
        return Err(MatchError::BadParams);
    }
    if a.is_empty() || b.is_empty() {
        return Err(MatchError::EmptyView);
    }
    prepare::Epipolar::new(geom).map_err(MatchError::Geometry)
}

/// The preparation shared by every search of the pair, into `scratch`; returns the statistics
/// every search starts from.
fn prepare_in(
    a: &PathSet,
    b: &PathSet,
    epi: &prepare::Epipolar,
    params: &MatchParams,
    scratch: &mut MatchScratch,
    tmp: &mut Tmp,
) -> MatchStats {
    let mut stats = MatchStats::default();
    scratch
        .view_a
        .fill(a, epi, prepare::Side::A, params.smooth_radius);
    scratch
        .view_b
        .fill(b, epi, prepare::Side::B, params.smooth_radius);
    let ws = &mut Ws {
        s: scratch,
        tmp,
        first_round: FirstRound::Ignore,
        fork: None,
        stop: None,
    };
    stats.anchors = prepare::anchors(a, b, epi, params, ws);
    stats
}

/// The search over the prepared views (the epipolar tolerance in φ units from `epi`).
fn searcher<'a>(
    a: &'a PathSet,
    b: &'a PathSet,
    epi: &'a prepare::Epipolar,
    params: &'a MatchParams,
) -> search::Search<'a> {
    search::Search {
        a,
        b,
        epi,
        params,
        margin: f64::from(params.epipolar_tol_px) * epi.rad_per_px_b,
    }
}

/// Prepares `scratch` for the further searches of the pair (the same preparation as
/// [`first_search_in`]'s, for a scratch of another core). `buffers` is scratch too.
///
/// # Errors
/// As [`super::match_views`].
pub fn prepare_pair_in(
    a: &PathSet,
    b: &PathSet,
    geom: &BiplaneGeometry,
    params: &MatchParams,
    scratch: &mut MatchScratch,
    buffers: &mut MatchBuffers,
) -> Result<(), MatchError> {
    let epi = epipolar(a, b, geom, params)?;
    prepare_in(a, b, &epi, params, scratch, &mut buffers.tmp);
    Ok(())
}

/// The checks, the preparation and the first search of the pair (into `out`, cleared first);
/// writes the plan of the further searches into `plan`. `buffers` is scratch.
///
/// # Errors
/// As [`super::match_views`].
#[allow(clippy::too_many_arguments)]
pub fn first_search_in(
    a: &PathSet,
    b: &PathSet,
    geom: &BiplaneGeometry,
    params: &MatchParams,
    scratch: &mut MatchScratch,
    buffers: &mut MatchBuffers,
    plan: &mut SearchPlan,
    out: &mut Matches,
    fork: Option<Fork<'_>>,
) -> Result<(), MatchError> {
    out.clear();
    let epi = epipolar(a, b, geom, params)?;
    first_search(
        a,
        b,
        &epi,
        params,
        scratch,
        &mut buffers.tmp,
        plan,
        out,
        fork,
    )
}

#[allow(clippy::too_many_arguments)]
pub(super) fn first_search(
    a: &PathSet,
    b: &PathSet,
    epi: &prepare::Epipolar,
    params: &MatchParams,
    scratch: &mut MatchScratch,
    tmp: &mut Tmp,
    plan: &mut SearchPlan,
    out: &mut Matches,
    mut fork: Option<Fork<'_>>,
) -> Result<(), MatchError> {
    let begun = first_round(a, b, epi, params, scratch, tmp, plan, out, fork.as_mut())?;
    let first = rest_of_first_search(a, b, epi, params, plan, begun, scratch, tmp, out, fork)?;
    plan.conclude(first);
    Ok(())
}

/// Where the first search stands after its first round ([`first_round_in`]), for
/// [`rest_of_first_search_in`].
#[derive(Debug, Clone, Copy)]
pub struct FirstRoundDone {
    stats: MatchStats,
    ended: bool,
    /// The further starts listed so far (all of them after the rest of the search).
    starts: [[u16; 2]; MAX_FURTHER_STARTS],
    n: usize,
}

impl FirstRoundDone {
    /// The further starts listed so far (of A, of B): after [`first_round_in`] those its round
    /// listed, after [`rest_of_first_search_in`] all of them, in the plan's order.
    pub fn starts(&self) -> &[[u16; 2]] {
        &self.starts[..self.n]
    }
}

/// The further starts as `scratch` lists them: the other first pair when no pair was a
/// confident seed, then the seed hypotheses.
fn listed_starts(
    scratch: &MatchScratch,
    params: &MatchParams,
) -> ([[u16; 2]; MAX_FURTHER_STARTS], usize) {
    let mut starts = [[0u16; 2]; MAX_FURTHER_STARTS];
    let mut n = 0;
    if scratch.alt_start != [NO_PATH; 2] {
        starts[0] = scratch.alt_start;
        n = 1;
    }
    for h in 0..(scratch.seed_count as usize).min(params.seed_hypotheses) {
        starts[n] = scratch.seed_pairs[h];
        n += 1;
    }
    (starts, n)
}

/// The checks, the preparation and the first round of the first search of the pair (into
/// `out`, cleared first); writes into `plan` the first round's alignments and the further
/// starts known after it ([`SearchPlan::len`]; the seed hypotheses are all known then, the
/// other first pair only where the first round chose the first pair). Further searches of
/// these starts may run ([`start_search_in`], [`start_search_until_in`]) while
/// [`rest_of_first_search_in`] finishes the first search, and give what they give after it.
/// `buffers` is scratch.
///
/// # Errors
/// As [`super::match_views`].
#[allow(clippy::too_many_arguments)]
pub fn first_round_in(
    a: &PathSet,
    b: &PathSet,
    geom: &BiplaneGeometry,
    params: &MatchParams,
    scratch: &mut MatchScratch,
    buffers: &mut MatchBuffers,
    plan: &mut SearchPlan,
    out: &mut Matches,
    mut fork: Option<Fork<'_>>,
) -> Result<FirstRoundDone, MatchError> {
    out.clear();
    let epi = epipolar(a, b, geom, params)?;
    first_round(
        a,
        b,
        &epi,
        params,
        scratch,
        &mut buffers.tmp,
        plan,
        out,
        fork.as_mut(),
    )
}

/// The rest of the first search after [`first_round_in`] (`begun`: what it returned), on the
/// same scratch and tree; then [`SearchPlan::conclude`] with what it returns. `buffers` is
/// scratch.
///
/// # Errors
/// As [`super::match_views`].
#[allow(clippy::too_many_arguments)]
pub fn rest_of_first_search_in(
    a: &PathSet,
    b: &PathSet,
    geom: &BiplaneGeometry,
    params: &MatchParams,
    plan: &SearchPlan,
    begun: FirstRoundDone,
    scratch: &mut MatchScratch,
    buffers: &mut MatchBuffers,
    out: &mut Matches,
    fork: Option<Fork<'_>>,
) -> Result<FirstRoundDone, MatchError> {
    let epi = epipolar(a, b, geom, params)?;
    rest_of_first_search(
        a,
        b,
        &epi,
        params,
        plan,
        begun,
        scratch,
        &mut buffers.tmp,
        out,
        fork,
    )
}

/// A fork borrowed again for one step.
fn again<'s>(fork: Option<&'s mut Fork<'_>>) -> Option<Fork<'s>> {
    fork.map(|f| Fork {
        join: f.join,
        scratch: &mut *f.scratch,
    })
}

#[allow(clippy::too_many_arguments)]
fn first_round(
    a: &PathSet,
    b: &PathSet,
    epi: &prepare::Epipolar,
    params: &MatchParams,
    scratch: &mut MatchScratch,
    tmp: &mut Tmp,
    plan: &mut SearchPlan,
    out: &mut Matches,
    fork: Option<&mut Fork<'_>>,
) -> Result<FirstRoundDone, MatchError> {
    plan.n = 0;
    let base = prepare_in(a, b, epi, params, scratch, tmp);
    let ws = &mut Ws {
        s: scratch,
        tmp,
        first_round: FirstRound::Record(&mut plan.first_round),
        fork: again(fork),
        stop: None,
    };
    // The first search grows from the confident seeds (or one first pair); its first round
    // also lists the cheapest long pairs, each of which then seeds a search of its own.
    let mut stats = base;
    let ended = searcher(a, b, epi, params).run_first_round(ws, out, &mut stats)?;
    plan.base = base;
    let (starts, n) = listed_starts(scratch, params);
    (plan.starts, plan.n) = (starts, n);
    Ok(FirstRoundDone {
        stats,
        ended,
        starts,
        n,
    })
}

#[allow(clippy::too_many_arguments)]
fn rest_of_first_search(
    a: &PathSet,
    b: &PathSet,
    epi: &prepare::Epipolar,
    params: &MatchParams,
    plan: &SearchPlan,
    begun: FirstRoundDone,
    scratch: &mut MatchScratch,
    tmp: &mut Tmp,
    out: &mut Matches,
    fork: Option<Fork<'_>>,
) -> Result<FirstRoundDone, MatchError> {
    // The later rounds read the first round's alignments where the tree's claims leave them
    // (the overlap passes), as the recording search does.
    let ws = &mut Ws {
        s: scratch,
        tmp,
        first_round: FirstRound::Reuse(&plan.first_round),
        fork,
        stop: None,
    };
    let mut stats = begun.stats;
    searcher(a, b, epi, params).run_on(begun.ended, ws, out, &mut stats)?;
    let (starts, n) = listed_starts(scratch, params);
    Ok(FirstRoundDone {
        stats,
        ended: true,
        starts,
        n,
    })
}

/// The search from start `k` of `plan` into `out` (cleared first), in a `scratch` prepared for
/// this pair ([`first_search_in`] or [`prepare_pair_in`] with the same arguments); returns its
/// statistics. `buffers` is scratch.
///
/// # Errors
/// As [`super::match_views`].
#[allow(clippy::too_many_arguments)]
pub fn start_search_in(
    a: &PathSet,
    b: &PathSet,
    geom: &BiplaneGeometry,
    params: &MatchParams,
    plan: &SearchPlan,
    k: usize,
    scratch: &mut MatchScratch,
    buffers: &mut MatchBuffers,
    out: &mut Matches,
    fork: Option<Fork<'_>>,
) -> Result<MatchStats, MatchError> {
    let epi = epipolar(a, b, geom, params)?;
    start_search(
        a,
        b,
        &epi,
        params,
        plan,
        k,
        scratch,
        &mut buffers.tmp,
        out,
        fork,
    )
}

/// [`start_search_in`] that stops at the start of a round where `stop` is set
/// ([`MatchError::Stopped`]; `out` then holds nothing useful): for a search run before the
/// caller knows whether it is wanted. Where it does not stop, the same as
/// [`start_search_in`].
///
/// # Errors
/// As [`super::match_views`], and [`MatchError::Stopped`].
#[allow(clippy::too_many_arguments)]
pub fn start_search_until_in(
    a: &PathSet,
    b: &PathSet,
    geom: &BiplaneGeometry,
    params: &MatchParams,
    plan: &SearchPlan,
    k: usize,
    scratch: &mut MatchScratch,
    buffers: &mut MatchBuffers,
    out: &mut Matches,
    stop: &AtomicBool,
) -> Result<MatchStats, MatchError> {
    let epi = epipolar(a, b, geom, params)?;
    let ws = &mut Ws {
        s: scratch,
        tmp: &mut buffers.tmp,
        first_round: FirstRound::Reuse(&plan.first_round),
        fork: None,
        stop: Some(stop),
    };
    start_search_ws(a, b, &epi, params, plan, k, ws, out)
}

#[allow(clippy::too_many_arguments)]
pub(super) fn start_search(
    a: &PathSet,
    b: &PathSet,
    epi: &prepare::Epipolar,
    params: &MatchParams,
    plan: &SearchPlan,
    k: usize,
    scratch: &mut MatchScratch,
    tmp: &mut Tmp,
    out: &mut Matches,
    fork: Option<Fork<'_>>,
) -> Result<MatchStats, MatchError> {
    let ws = &mut Ws {
        s: scratch,
        tmp,
        first_round: FirstRound::Reuse(&plan.first_round),
        fork,
        stop: None,
    };
    start_search_ws(a, b, epi, params, plan, k, ws, out)
}

#[allow(clippy::too_many_arguments)]
fn start_search_ws(
    a: &PathSet,
    b: &PathSet,
    epi: &prepare::Epipolar,
    params: &MatchParams,
    plan: &SearchPlan,
    k: usize,
    ws: &mut Ws<'_>,
    out: &mut Matches,
) -> Result<MatchStats, MatchError> {
    let [si, sj] = plan.starts[k];
    let mut stats = plan.base;
    searcher(a, b, epi, params).run(Some((si, sj)), ws, out, &mut stats)?;
    Ok(stats)
}

/// The last step, with the kept tree ([`SearchChoice::kept`]'s) in `out`: the orphan round
/// ([`MatchParams::orphans`]) on it in `scratch` (prepared for this pair; it starts from the
/// alignments of `plan`'s first round) and the statistics.
/// `points_current`: `scratch` still holds the kept tree's 3D points (the last search run in
/// it is the kept one); otherwise they are computed again. `buffers` is scratch.
///
/// # Errors
/// As [`super::match_views`].
#[allow(clippy::too_many_arguments)]
pub fn finish_searches_in(
    a: &PathSet,
    b: &PathSet,
    geom: &BiplaneGeometry,
    params: &MatchParams,
    plan: &SearchPlan,
    choice: &SearchChoice,
    points_current: bool,
    scratch: &mut MatchScratch,
    buffers: &mut MatchBuffers,
    out: &mut Matches,
    fork: Option<Fork<'_>>,
) -> Result<MatchStats, MatchError> {
    let epi = epipolar(a, b, geom, params)?;
    finish_searches(
        a,
        b,
        &epi,
        params,
        plan,
        choice,
        points_current,
        scratch,
        &mut buffers.tmp,
        out,
        fork,
    )
}

#[allow(clippy::too_many_arguments)]
pub(super) fn finish_searches(
    a: &PathSet,
    b: &PathSet,
    epi: &prepare::Epipolar,
    params: &MatchParams,
    plan: &SearchPlan,
    choice: &SearchChoice,
    points_current: bool,
    scratch: &mut MatchScratch,
    tmp: &mut Tmp,
    out: &mut Matches,
    fork: Option<Fork<'_>>,
) -> Result<MatchStats, MatchError> {
    let ws = &mut Ws {
        s: scratch,
        tmp,
        first_round: FirstRound::Reuse(&plan.first_round),
        fork,
        stop: None,
    };
    let mut stats = choice.stats;
    stats.pair_evaluations = choice.evaluations;
    stats.hypotheses = 1 + choice.tried;
    if params.orphans && !out.is_empty() {
        if !points_current {
            // The orphan round compares against the kept tree's points.
            align::retriangulate(epi, params, ws, out);
        }
        stats.orphan_pairs = searcher(a, b, epi, params).orphans(ws, out, &mut stats)? as u32;
    }
    finish_stats(a, b, out, &mut stats);
    Ok(stats)
}

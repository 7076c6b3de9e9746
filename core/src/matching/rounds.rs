//! The rounds of path-pair assignment: cached pair costs, seeds, attachment.

use super::{align, prepare, MatchError, MatchParams, MatchScratch, MatchStats, Matches, Ws};
use crate::config::MAX_PATHS;
use crate::flag::Flag;
use crate::paths::PathSet;

/// Which view's points an overlap pass shares (see [`evaluate_dirty`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Share {
    /// None: the rounds that grow the tree.
    None,
    /// View A's (the overlap pass).
    A,
    /// View B's (the mirror overlap pass).
    B,
}

/// Re-evaluates the cached cost of every candidate pair whose paths changed.
///
/// With `share_b` (the mirror overlap pass, where B's points are shared) a pair is scored by
/// its coverage of A alone and needs no least coverage: its B path is explained by other pairs
/// already, and its A path may continue into another B path that attaches only after it.
///
/// A pair whose cached alignment no new claim touches is recounted; the others are aligned
/// afresh, every second one on the second core where `ws.fork` gives one and there are at
/// least [`super::MIN_FORK_ALIGNMENTS`] of them. Each pair's result depends only on what the
/// round starts from, so the order and the split do not change it.
pub(super) fn evaluate_dirty(
    a: &PathSet,
    b: &PathSet,
    params: &MatchParams,
    margin: f64,
    share: Share,
    ws: &mut Ws<'_>,
    stats: &mut MatchStats,
) {
    let (na, nb) = (a.num_paths(), b.num_paths());
    let mut n_align = 0usize;
    for i in 0..na {
        for j in 0..nb {
            if !ws.s.pair_candidate[i][j].get() || !(ws.s.dirty_a[i].get() || ws.s.dirty_b[j].get())
            {
                continue;
            }
            // An alignment that no new claim touches is still optimal (claims only remove
            // options); only the coverage denominators change.
            let c = ws.s.pair_cache[i][j];
            if !(c.present.get() && untouched(ws, &c)) {
                ws.s.pair_align[i][j] = Flag::YES;
                n_align += 1;
                continue;
            }
            let (avail_a, avail_b) = align::recount(i, j, margin, ws);
            let best =
                (avail_a >= params.min_match_points && avail_b > 0).then(|| align::Alignment {
                    matched: usize::from(c.matched),
                    cov_a: f32::from(c.matched) / avail_a as f32,
                    cov_b: (f32::from(c.span) / avail_b as f32).min(1.0),
                    reversed: c.reversed.get(),
                    span: usize::from(c.span),
                    a_range: [u32::from(c.a[0]), u32::from(c.a[1])],
                    b_range: [u32::from(c.b[0]), u32::from(c.b[1])],
                });
            let (views, mut slots, _) = split(ws.s, na, nb);
            let e = views.score(best, i, j, params, share);
            slots.store(i, j, &e);
        }
    }
    stats.pair_evaluations += n_align as u32;
    if n_align > 0 {
        align_marked(na, nb, params, margin, share, n_align, ws);
    }
    ws.s.dirty_a.fill(Flag::NO);
    ws.s.dirty_b.fill(Flag::NO);
}

/// Aligns the `n` pairs marked in `pair_align` (and clears the marks): every second one in the
/// fork's scratch where there is a fork and `n` reaches [`super::MIN_FORK_ALIGNMENTS`].
fn align_marked(
    na: usize,
    nb: usize,
    params: &MatchParams,
    margin: f64,
    share: Share,
    n: usize,
    ws: &mut Ws<'_>,
) {
    let (views, mut mine, align) = split(ws.s, na, nb);
    match ws.fork.as_mut() {
        Some(fork) if n >= super::MIN_FORK_ALIGNMENTS => {
            let (_, mut theirs, helper_align) = split(fork.scratch, na, nb);
            fork.join.join(
                &mut || views.align_side(Some(0), params, margin, share, align, &mut mine),
                &mut || views.align_side(Some(1), params, margin, share, helper_align, &mut theirs),
            );
            let mut k = 0usize;
            for i in 0..na {
                for j in 0..nb {
                    if views.marks[i][j].get() {
                        if k % 2 == 1 {
                            mine.copy_from(&theirs, i, j);
                        }
                        k += 1;
                    }
                }
            }
        }
        _ => views.align_side(None, params, margin, share, align, &mut mine),
    }
    for row in ws.s.pair_align[..na].iter_mut() {
        row[..nb].fill(Flag::NO);
    }
}

/// A scratch seen as what a round's alignments read (`na` × `nb` pairs), the arrays they
/// write and the alignment scratch they work in.
fn split<'a>(
    s: &'a mut MatchScratch,
    na: usize,
    nb: usize,
) -> (Views<'a>, Slots<'a>, &'a mut align::AlignScratch) {
    let MatchScratch {
        view_a,
        view_b,
        align,
        anchor_of_a,
        pair_align,
        pair_cache,
        pair_valid,
        pair_deferred,
        pair_cost,
        pair_cov_a,
        pair_cov_b,
        pair_matched,
        ..
    } = s;
    let views = Views {
        view_a,
        view_b,
        anchor_of_a,
        marks: pair_align,
        na,
        nb,
    };
    let slots = Slots {
        cache: pair_cache,
        valid: pair_valid,
        deferred: pair_deferred,
        cost: pair_cost,
        cov_a: pair_cov_a,
        cov_b: pair_cov_b,
        matched: pair_matched,
    };
    (views, slots, align)
}

/// What the alignments of a round read: the prepared views, the anchors and the marked pairs.
struct Views<'a> {
    view_a: &'a prepare::ViewData,
    view_b: &'a prepare::ViewData,
    anchor_of_a: &'a [[u16; 2]; MAX_PATHS],
    marks: &'a [[Flag; MAX_PATHS]; MAX_PATHS],
    na: usize,
    nb: usize,
}

impl Views<'_> {
    /// Aligns the marked pairs of `side` (0: the even ones in scan order, 1: the odd ones;
    /// `None`: all) in `align`, into `slots`.
    fn align_side(
        &self,
        side: Option<usize>,
        params: &MatchParams,
        margin: f64,
        share: Share,
        align: &mut align::AlignScratch,
        slots: &mut Slots<'_>,
    ) {
        let mut k = 0usize;
        for i in 0..self.na {
            for j in 0..self.nb {
                if !self.marks[i][j].get() {
                    continue;
                }
                let mine = side.is_none_or(|s| k % 2 == s);
                k += 1;
                if !mine {
                    continue;
                }
                let best =
                    align::best_alignment_in(i, j, params, margin, self.view_a, self.view_b, align);
                let e = self.score(best, i, j, params, share);
                slots.store(i, j, &e);
            }
        }
    }

    /// The evaluation of pair `(i, j)` from its alignment `best` (`None`: nothing aligns).
    fn score(
        &self,
        best: Option<align::Alignment>,
        i: usize,
        j: usize,
        params: &MatchParams,
        share: Share,
    ) -> PairEval {
        let Some(r) = best else {
            return PairEval {
                cache: PairCache::EMPTY,
                scored: None,
            };
        };
        let cache = PairCache {
            a: [r.a_range[0] as u16, r.a_range[1] as u16],
            b: [r.b_range[0] as u16, r.b_range[1] as u16],
            matched: r.matched as u16,
            span: r.span as u16,
            reversed: Flag::from(r.reversed),
            present: Flag::YES,
        };
        let anchors = consistent_anchors(self.anchor_of_a, i, j, r.reversed);
        // A partial share of A's points (less than `seed_min_coverage` of its B path) is
        // provisional: its A path is explained already and the rest of its B path must be by a
        // continuation (`Search::drop_unfinished_shares`), so it is scored by its B coverage
        // alone.
        let coverage = match share {
            Share::A if r.cov_b < params.seed_min_coverage => r.cov_b,
            Share::B => r.cov_a,
            _ => 0.5 * (r.cov_a + r.cov_b),
        };
        let width_weight = match share {
            Share::None => params.width_weight,
            Share::A | Share::B => params.share_width_weight,
        };
        let cost = 1.0 - coverage - params.anchor_bonus * anchors as f32
            + width_weight * width_mismatch(self.view_a, self.view_b, r.a_range, r.b_range);
        let ok = r.matched >= params.min_match_points
            && (share != Share::None || r.cov_a.max(r.cov_b) >= params.min_coverage);
        PairEval {
            cache,
            scored: ok.then_some(Scored {
                cost,
                cov_a: r.cov_a,
                cov_b: r.cov_b,
                matched: r.matched as u16,
            }),
        }
    }
}

/// What a pair's evaluation writes: its cached alignment and, where it is valid, its cost.
struct PairEval {
    cache: PairCache,
    scored: Option<Scored>,
}

/// The cost of a valid pair and what the rounds test besides it.
struct Scored {
    cost: f32,
    cov_a: f32,
    cov_b: f32,
    matched: u16,
}

/// The per-pair arrays a round's evaluation writes (of one scratch).
struct Slots<'a> {
    cache: &'a mut [[PairCache; MAX_PATHS]; MAX_PATHS],
    valid: &'a mut [[Flag; MAX_PATHS]; MAX_PATHS],
    deferred: &'a mut [[Flag; MAX_PATHS]; MAX_PATHS],
    cost: &'a mut [[f32; MAX_PATHS]; MAX_PATHS],
    cov_a: &'a mut [[f32; MAX_PATHS]; MAX_PATHS],
    cov_b: &'a mut [[f32; MAX_PATHS]; MAX_PATHS],
    matched: &'a mut [[u16; MAX_PATHS]; MAX_PATHS],
}

impl Slots<'_> {
    fn store(&mut self, i: usize, j: usize, e: &PairEval) {
        self.cache[i][j] = e.cache;
        self.valid[i][j] = Flag::from(e.scored.is_some());
        self.deferred[i][j] = Flag::NO;
        if let Some(v) = &e.scored {
            self.cost[i][j] = v.cost;
            self.cov_a[i][j] = v.cov_a;
            self.cov_b[i][j] = v.cov_b;
            self.matched[i][j] = v.matched;
        }
    }

    /// Pair `(i, j)` as `from` evaluated it.
    fn copy_from(&mut self, from: &Slots<'_>, i: usize, j: usize) {
        self.cache[i][j] = from.cache[i][j];
        self.valid[i][j] = from.valid[i][j];
        self.deferred[i][j] = Flag::NO;
        if from.valid[i][j].get() {
            self.cost[i][j] = from.cost[i][j];
            self.cov_a[i][j] = from.cov_a[i][j];
            self.cov_b[i][j] = from.cov_b[i][j];
            self.matched[i][j] = from.matched[i][j];
        }
    }
}

/// `|ln(w_A / w_B)|` (at most 1) of the two paths' mean vessel widths over the aligned points
/// (`a`: points of A, `b`: vertices of B, absolute indices), 0 where a width is unknown.
fn width_mismatch(
    view_a: &prepare::ViewData,
    view_b: &prepare::ViewData,
    a: [u32; 2],
    b: [u32; 2],
) -> f32 {
    let mean = |w: &[f32]| {
        let (mut s, mut n) = (0.0f32, 0usize);
        for &x in w {
            if x > 0.0 {
                s += x;
                n += 1;
            }
        }
        if n > 0 {
            s / n as f32
        } else {
            0.0
        }
    };
    let (a0, a1) = (a[0].min(a[1]) as usize, a[0].max(a[1]) as usize);
    let (b0, b1) = (b[0].min(b[1]) as usize, b[0].max(b[1]) as usize);
    let wa = mean(&view_a.width[a0..=a1]);
    let wb = mean(&view_b.width[b0..=b1]);
    if wa > 0.0 && wb > 0.0 {
        libm::fabsf(libm::logf(wa / wb)).min(1.0)
    } else {
        0.0
    }
}

/// `true` when no point of A or segment of B that the cached alignment uses has been claimed.
fn untouched(ws: &Ws<'_>, c: &PairCache) -> bool {
    let (a0, a1) = (usize::from(c.a[0]), usize::from(c.a[1]));
    let (b0, b1) = (usize::from(c.b[0]), usize::from(c.b[1]));
    !ws.s.view_a.used[a0..=a1].iter().any(|u| (*u).get())
        && !ws.s.view_b.used[b0..b1].iter().any(|u| (*u).get())
}

/// First and last vertex of B (absolute indices) of pair `(i, j)`'s cached alignment.
pub(super) fn cached_b_range(ws: &Ws<'_>, i: usize, j: usize) -> Option<[usize; 2]> {
    let c = &ws.s.pair_cache[i][j];
    c.present
        .get()
        .then(|| [usize::from(c.b[0]), usize::from(c.b[1])])
}

/// First and last point of A (absolute indices) of pair `(i, j)`'s cached alignment.
pub(super) fn cached_a_range(ws: &Ws<'_>, i: usize, j: usize) -> Option<[usize; 2]> {
    let c = &ws.s.pair_cache[i][j];
    c.present
        .get()
        .then(|| [usize::from(c.a[0]), usize::from(c.a[1])])
}

/// The last alignment of a pair of paths, kept between rounds.
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub(crate) struct PairCache {
    a: [u16; 2],
    b: [u16; 2],
    matched: u16,
    span: u16,
    reversed: Flag,
    present: Flag,
}

impl PairCache {
    pub(super) const EMPTY: Self = Self {
        a: [0; 2],
        b: [0; 2],
        matched: 0,
        span: 0,
        reversed: Flag::NO,
        present: Flag::NO,
    };
}

/// Number of ends of A path `i` whose anchor partner is the matching end of B path `j`.
fn consistent_anchors(
    anchor_of_a: &[[u16; 2]; MAX_PATHS],
    i: usize,
    j: usize,
    reversed: bool,
) -> u32 {
    let mut n = 0;
    for (end, &code) in anchor_of_a[i].iter().enumerate() {
        if code == 0 {
            continue;
        }
        let (pb, eb) = (usize::from((code - 1) / 2), usize::from((code - 1) % 2));
        let want = if reversed { 1 - end } else { end };
        if pb == j && eb == want {
            n += 1;
        }
    }
    n
}

/// What one round of acceptance works on.
pub(crate) struct Ctx<'a> {
    pub a: &'a PathSet,
    pub nb: usize,
    pub epi: &'a prepare::Epipolar,
    pub params: &'a MatchParams,
    /// Epipolar tolerance in φ units (radians).
    pub margin: f64,
    pub round: usize,
    /// Pairs accepted now may share points with earlier pairs (an overlap pass): B arcs that
    /// kept pairs hold are no barrier, and the pair is marked [`super::MatchedPair::shared`].
    pub shared: bool,
    /// The orphan round ([`MatchParams::orphans`]): its seeds are anchored pairs up to
    /// [`MatchParams::orphan_max_cost`], whatever their coverage, and need not start the tree.
    pub orphans: bool,
}

/// `true` when pair `(i, j)` is a seed: long, covering both paths (in the orphan round instead:
/// anchored, and costing at most [`MatchParams::orphan_max_cost`]), and clearly cheaper than
/// every other candidate of path `i` of A and path `j` of B.
fn is_seed(ctx: &Ctx<'_>, ws: &Ws<'_>, i: usize, j: usize) -> bool {
    let p = ctx.params;
    let c = ws.s.pair_cost[i][j];
    if !ws.s.pair_valid[i][j].get() || usize::from(ws.s.pair_matched[i][j]) < p.seed_min_points {
        return false;
    }
    let confident = if ctx.orphans {
        // An orphan (`MatchParams::orphans`) need not cover both paths: anchored at a tip and
        // cheap, it explains the part of a vessel beyond a stretch superposed in one view.
        c <= p.orphan_max_cost
            && consistent_anchors(
                &ws.s.anchor_of_a,
                i,
                j,
                ws.s.pair_cache[i][j].reversed.get(),
            ) > 0
    } else {
        c <= p.seed_max_cost
            && ws.s.pair_cov_a[i][j].min(ws.s.pair_cov_b[i][j]) >= p.seed_min_coverage
    };
    if !confident {
        return false;
    }
    let clear = |other: f32| other >= c + p.seed_margin;
    (0..ctx.nb).all(|jj| jj == j || !ws.s.pair_valid[i][jj].get() || clear(ws.s.pair_cost[i][jj]))
        && (0..ctx.a.num_paths())
            .all(|ii| ii == i || !ws.s.pair_valid[ii][j].get() || clear(ws.s.pair_cost[ii][j]))
}

/// Commits the assigned pairs of one round, cheapest first: seeds as they are (when
/// `allow_seeds`), other pairs up to [`MatchParams::max_cost`] if they attach to earlier matches. Returns how many were accepted
/// and how many were set aside (rejected or deferred).
pub(super) fn accept_round(
    ctx: &Ctx<'_>,
    allow_seeds: bool,
    ws: &mut Ws<'_>,
    out: &mut Matches,
    stats: &mut MatchStats,
) -> Result<(usize, usize), MatchError> {
    let na = ctx.a.num_paths();
    let mut accepted = 0;
    let mut rejected = 0;
    let mut taken = [false; MAX_PATHS];
    // Each pass takes the cheapest remaining assigned pair (at most `na` passes).
    for _ in 0..na {
        let mut best: Option<(usize, usize, f32)> = None;
        for (i, t) in taken.iter().enumerate().take(na) {
            if *t {
                continue;
            }
            let Some(j) = ws.s.assign.col_of_row(i) else {
                continue;
            };
            if !ws.s.pair_valid[i][j].get() || ws.s.pair_cost[i][j] > ctx.params.max_cost {
                continue;
            }
            let c = ws.s.pair_cost[i][j];
            if best.is_none_or(|(_, _, bc)| c < bc) {
                best = Some((i, j, c));
            }
        }
        let Some((i, j, cost)) = best else { break };
        taken[i] = true;
        let seed = allow_seeds && is_seed(ctx, ws, i, j);
        if !seed && out.is_empty() {
            continue;
        }
        if align::commit_pair(ctx, i, j, cost, !seed, ws, out, stats)? {
            accepted += 1;
            ws.s.dirty_a[i] = Flag::YES;
            ws.s.dirty_b[j] = Flag::YES;
        } else {
            rejected += 1;
        }
    }
    Ok((accepted, rejected))
}

/// Commits a first pair when no pair is a confident seed: the cheapest valid pair (up to
/// [`MatchParams::max_cost`]) that aligns [`MatchParams::seed_min_points`] points, or, when
/// none does, the cheapest valid pair. (The cheapest alone let a short pair of texture in one
/// view start the tree, to which the long pair of the vessel itself then did not attach; the
/// long pair alone, in some coronary frames, a small wrong tree where the cheapest grew the
/// right one: the cheapest is kept in [`crate::matching::MatchScratch::alt_start`], and
/// [`crate::matching::match_views`] also searches from it and keeps the search with more
/// correspondences.)
pub(super) fn accept_cheapest(
    ctx: &Ctx<'_>,
    ws: &mut Ws<'_>,
    out: &mut Matches,
    stats: &mut MatchStats,
) -> Result<usize, MatchError> {
    // In one pass: the cheapest valid pair (`any`) and the cheapest that aligns a seed's
    // points (`long`), which starts the tree when there is one.
    let mut any: Option<(usize, usize, f32)> = None;
    let mut long = None;
    for i in 0..ctx.a.num_paths() {
        for j in 0..ctx.nb {
            let c = ws.s.pair_cost[i][j];
            if !ws.s.pair_valid[i][j].get() || c > ctx.params.max_cost {
                continue;
            }
            if any.is_none_or(|(_, _, bc)| c < bc) {
                any = Some((i, j, c));
            }
            if usize::from(ws.s.pair_matched[i][j]) >= ctx.params.seed_min_points
                && long.is_none_or(|(_, _, bc)| c < bc)
            {
                long = Some((i, j, c));
            }
        }
    }
    let Some((i, j, cost)) = long.or(any) else {
        return Ok(0);
    };
    // The cheapest of all, where it is another pair, is the start of a second search.
    ws.s.alt_start = match any {
        Some((ai, aj, _)) if (ai, aj) != (i, j) => [ai as u16, aj as u16],
        _ => [super::NO_PATH; 2],
    };
    let ok = align::commit_pair(ctx, i, j, cost, false, ws, out, stats)?;
    if ok {
        ws.s.dirty_a[i] = Flag::YES;
        ws.s.dirty_b[j] = Flag::YES;
    }
    Ok(usize::from(ok))
}

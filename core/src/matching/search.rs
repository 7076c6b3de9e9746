//! One search of the branch-to-branch correspondence: the rounds of pair assignment from a
//! starting hypothesis, then the optional overlap pass.
//!
//! [`super::match_views`] runs several searches: the first grows from the confident seeds; each
//! of the cheapest long pairs that the first one lists ([`MatchParams::seed_hypotheses`]) then
//! starts a search of its own, and the search with the best [`score`] (its correspondences,
//! weighted by how well their pairs aligned) is kept, a later one only where it beats the best
//! so far by [`MatchParams::hypothesis_margin`]. A wrong start grows little, because the pairs
//! that would continue it do not attach in 3D; so one wrong first seed no longer decides the
//! whole reconstruction.

use super::rounds::{
    accept_cheapest, accept_round, cached_a_range, cached_b_range, evaluate_dirty, Ctx, PairCache,
    Share,
};
use super::FORBIDDEN;
use super::{align, prepare, FirstRound, MatchError, MatchParams, MatchStats, Matches, Ws};
use crate::config::MAX_SEED_HYPOTHESES;
use crate::flag::Flag;
use crate::paths::PathSet;
use core::sync::atomic::Ordering;

/// No path, in [`MatchScratch::unique_a`].
pub(super) const NO_PATH: u16 = u16::MAX;

/// Which pass of a search [`Search::rounds`] runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Pass {
    /// The tree grows from its seeds (or the given start).
    Grow,
    /// Points of A are shared with the paths of B left without a partner.
    ShareA,
    /// Points of B are shared with the paths of A left without a partner.
    ShareB,
    /// The tree grows on from what the overlap passes added.
    Continue,
    /// After the searches: anchored pairs that do not attach start parts of their own (its
    /// first round), and the tree grows on from them.
    Orphan,
}

/// In [`MatchScratch::unique_a`]: the epipolar line meets several paths, but each only near
/// one of its ends, and those ends are one point: the junction they share, whose 3D point is
/// unique. It counts for every path there ([`share_of`]).
pub(super) const AT_JUNCTION: u16 = u16::MAX - 1;

/// Ends of paths closer than this are one junction, and a path whose points near the line all
/// lie this close to one of its ends meets the line only there, pixels.
const JUNCTION_PX: f32 = 3.0;

/// The only path of `view` (of `n` paths) that the epipolar coordinate `phi` crosses, and
/// crosses once (within `margin`); [`AT_JUNCTION`] where it meets several only at one junction
/// they share; [`NO_PATH`] where there is none or several otherwise. Work: `n` plus the points
/// of the paths it meets.
fn only_crossing(view: &prepare::ViewData, n: usize, phi: f64, margin: f64) -> u16 {
    // A path whose φ range holds φ crosses the epipolar line (it is connected).
    let meets = |ii: usize| {
        let [lo, hi] = view.phi_range[ii];
        phi >= lo - margin && phi <= hi + margin
    };
    let mut only = NO_PATH;
    for ii in (0..n).filter(|&ii| meets(ii)) {
        if only != NO_PATH {
            return at_one_junction(view, n, phi, margin, meets);
        }
        only = ii as u16;
    }
    if only != NO_PATH {
        // Crossings of that path: sign changes of φ − φ_other along it.
        let r = view.range(usize::from(only));
        let crossings = view.phi[r]
            .windows(2)
            .filter(|w| (w[0] - phi) * (w[1] - phi) <= 0.0)
            .count();
        if crossings > 1 {
            return NO_PATH;
        }
    }
    only
}

/// [`AT_JUNCTION`] when every path that `meets` meets the line only near one of its ends, and
/// those ends are one point; [`NO_PATH`] otherwise.
fn at_one_junction(
    view: &prepare::ViewData,
    n: usize,
    phi: f64,
    margin: f64,
    meets: impl Fn(usize) -> bool,
) -> u16 {
    let mut junction: Option<[f32; 2]> = None;
    for ii in (0..n).filter(|&ii| meets(ii)) {
        match (meets_at_end(view, ii, phi, margin), junction) {
            (Some(p), None) => junction = Some(p),
            (Some(p), Some(q)) if dist(p, q) <= JUNCTION_PX => {}
            _ => return NO_PATH,
        }
    }
    AT_JUNCTION
}

fn dist(p: [f32; 2], q: [f32; 2]) -> f32 {
    libm::sqrtf((p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1]))
}

/// The end of path `ii` near which, within [`JUNCTION_PX`], lie all its points within `margin`
/// of `phi` and all its crossings of `phi`; `None` when they lie elsewhere too.
fn meets_at_end(view: &prepare::ViewData, ii: usize, phi: f64, margin: f64) -> Option<[f32; 2]> {
    let r = view.range(ii);
    let (first, last) = (view.pts[r.start], view.pts[r.end - 1]);
    let near = |q: usize| (libm::fabs(view.phi[q] - phi) <= margin).then_some(view.pts[q]);
    let crossing = |q: usize| {
        (q + 1 < r.end && (view.phi[q] - phi) * (view.phi[q + 1] - phi) <= 0.0)
            .then_some(view.pts[q])
    };
    // Cheap test first: the points within JUNCTION_PX of the end, and the next one (a crossing
    // there lies between them), must span φ within the margin; only then the whole path.
    let near_end = |end: [f32; 2], zone: &mut dyn Iterator<Item = usize>| {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for q in zone {
            lo = lo.min(view.phi[q]);
            hi = hi.max(view.phi[q]);
            if dist(view.pts[q], end) > JUNCTION_PX {
                break;
            }
        }
        phi >= lo - margin && phi <= hi + margin
    };
    let ends = [
        (first, near_end(first, &mut r.clone())),
        (last, near_end(last, &mut r.clone().rev())),
    ];
    ends.into_iter()
        .filter(|&(_, possible)| possible)
        .map(|(end, _)| end)
        .find(|&end| {
            r.clone()
                .filter_map(|q| near(q).or_else(|| crossing(q)))
                .all(|p| dist(p, end) <= JUNCTION_PX)
        })
}

/// What every search of one [`super::match_views`] call shares.
pub(super) struct Search<'a> {
    pub a: &'a PathSet,
    pub b: &'a PathSet,
    pub epi: &'a prepare::Epipolar,
    pub params: &'a MatchParams,
    /// Epipolar tolerance in φ units (radians).
    pub margin: f64,
}

/// Pair cost above which a pair's correspondences add nothing to a search's [`score`]: a pair
/// accepted near [`MatchParams::max_cost`] (default 0.75) adds 0.05 per correspondence, a seed
/// at cost −0.2 adds 1.
pub(super) const SCORE_COST_CEILING: f32 = 0.8;

/// The score of a search: its correspondences (each explains one point of A and one of B), each
/// weighted by how well its pair aligned, `SCORE_COST_CEILING − cost` (at least 0). Counting
/// the correspondences alone lets a wrong tree of many poorly aligned pairs outscore the true
/// one (a ghost tree, where two vessels share an epipolar band of both views).
pub(super) fn score(out: &Matches) -> f32 {
    out.pairs()
        .iter()
        .map(|p| p.len as f32 * (SCORE_COST_CEILING - p.cost).max(0.0))
        .sum()
}

impl Search<'_> {
    /// Runs one search into `out` (cleared first) from a fresh state. With `seed` the search
    /// starts from that pair of paths (committed as a seed when it still aligns); without, it
    /// starts from the confident seeds and lists the cheapest long pairs in `ws.s.seed_pairs`.
    ///
    /// With [`MatchParams::reuse_overlaps`], the overlap passes follow (points of A shared, then
    /// points of B shared); whatever they add lets the rounds grow the tree further from it,
    /// and that repeats at most [`MatchParams::overlap_passes`] times.
    pub fn run(
        &self,
        seed: Option<(u16, u16)>,
        ws: &mut Ws<'_>,
        out: &mut Matches,
        stats: &mut MatchStats,
    ) -> Result<(), MatchError> {
        out.clear();
        self.reset(ws, stats);
        // The alignments of the first round are the first search's (the same pairs from the
        // same state); its evaluation only recounts them. (A recording search always records:
        // its first round evaluates every candidate pair before anything else, and
        // `MatchParams::max_rounds` is at least 1.)
        if let FirstRound::Reuse(first) = &ws.first_round {
            let nb = self.b.num_paths();
            for (row, first) in ws.s.pair_cache[..self.a.num_paths()]
                .iter_mut()
                .zip(first.iter())
            {
                row[..nb].copy_from_slice(&first[..nb]);
            }
        }
        self.rounds(seed, Pass::Grow, ws, out, stats)?;
        self.overlaps(ws, out, stats)
    }

    /// The first round of [`Self::run`] without a start (the first search); returns whether
    /// the growing rounds ended with it. [`Self::run_on`] does the rest.
    pub fn run_first_round(
        &self,
        ws: &mut Ws<'_>,
        out: &mut Matches,
        stats: &mut MatchStats,
    ) -> Result<bool, MatchError> {
        out.clear();
        self.reset(ws, stats);
        self.rounds_in(None, Pass::Grow, 0..1, ws, out, stats)
    }

    /// The rest of [`Self::run`] after [`Self::run_first_round`] (`ended`: what it returned),
    /// on the same scratch, tree and statistics.
    pub fn run_on(
        &self,
        ended: bool,
        ws: &mut Ws<'_>,
        out: &mut Matches,
        stats: &mut MatchStats,
    ) -> Result<(), MatchError> {
        if !ended {
            self.rounds_in(None, Pass::Grow, 1..self.params.max_rounds, ws, out, stats)?;
        }
        self.overlaps(ws, out, stats)
    }

    /// With [`MatchParams::reuse_overlaps`], the overlap passes and the rounds that continue
    /// what they add, at most [`MatchParams::overlap_passes`] times.
    fn overlaps(
        &self,
        ws: &mut Ws<'_>,
        out: &mut Matches,
        stats: &mut MatchStats,
    ) -> Result<(), MatchError> {
        if !self.params.reuse_overlaps {
            return Ok(());
        }
        for _ in 0..self.params.overlap_passes {
            if out.is_empty() {
                break;
            }
            let before = out.num_pairs();
            self.overlap_pass(ws, out, stats)?;
            let shared_a = before..out.num_pairs();
            self.mirror_pass(ws, out, stats)?;
            if out.num_pairs() == before {
                break;
            }
            // Continuations of what the overlap passes found attach to it now.
            self.restore_claims(ws, out);
            self.rounds(None, Pass::Continue, ws, out, stats)?;
            if self.drop_unfinished_shares(shared_a, ws, out) {
                self.restore_claims(ws, out);
            }
        }
        Ok(())
    }

    /// The orphan round after the searches ([`MatchParams::orphans`]), on the winning search in
    /// `out` (whose 3D points `ws.s.x3` must hold): anchored pairs that did not attach (a branch
    /// whose stretch next to its parent is superposed on another vessel in one view) start parts
    /// of their own, and the rounds and the overlap passes grow them like any other part of the
    /// tree. Returns how many pairs it added.
    pub fn orphans(
        &self,
        ws: &mut Ws<'_>,
        out: &mut Matches,
        stats: &mut MatchStats,
    ) -> Result<usize, MatchError> {
        self.restore_candidates(ws);
        self.restore_claims(ws, out);
        let before = out.num_pairs();
        self.rounds(None, Pass::Orphan, ws, out, stats)?;
        if out.num_pairs() > before {
            self.overlaps(ws, out, stats)?;
        }
        Ok(out.num_pairs() - before)
    }

    /// A pair of the overlap pass that shares A's points but explains only part of its B path
    /// (less than [`MatchParams::seed_min_coverage`] of it by the evaluation that accepted it,
    /// `MatchScratch::partial_share`) is kept only where the rounds
    /// after it continued that B path with another pair: a superposed stretch of A (a branch
    /// that leaves the trunk on top of it) links the tree to the rest of a B path, which a lone
    /// partial share does not. Returns whether a pair was dropped.
    fn drop_unfinished_shares(
        &self,
        shared_a: core::ops::Range<usize>,
        ws: &mut Ws<'_>,
        out: &mut Matches,
    ) -> bool {
        let mut dropped = false;
        for k in shared_a.rev() {
            let Some(p) = out.pair(k).copied() else {
                continue;
            };
            if !ws.s.partial_share[k].get() {
                continue;
            }
            let continued = out
                .pairs()
                .iter()
                .enumerate()
                .any(|(m, q)| m != k && q.path_b == p.path_b);
            if !continued && out.remove_pair(k, &mut ws.s.x3) {
                let n = out.num_pairs();
                ws.s.partial_share.copy_within(k + 1..=n, k);
                dropped = true;
            }
        }
        dropped
    }

    /// Every point free, every candidate pair to be evaluated.
    fn reset(&self, ws: &mut Ws<'_>, stats: &mut MatchStats) {
        let (na, nb) = (self.a.num_paths(), self.b.num_paths());
        let m = self.margin;
        stats.candidate_pairs = 0;
        for i in 0..na {
            for j in 0..nb {
                let ra = ws.s.view_a.phi_range[i];
                let rb = ws.s.view_b.phi_range[j];
                let c = ra[0] <= rb[1] + m && rb[0] <= ra[1] + m;
                ws.s.pair_candidate[i][j] = Flag::from(c);
                ws.s.pair_valid[i][j] = Flag::NO;
                ws.s.pair_deferred[i][j] = Flag::NO;
                ws.s.pair_cache[i][j] = PairCache::EMPTY;
                stats.candidate_pairs += u32::from(c);
            }
        }
        let end_a = ws.s.view_a.range(na - 1).end;
        let end_b = ws.s.view_b.range(nb - 1).end;
        ws.s.view_a.used[..end_a].fill(Flag::NO);
        ws.s.view_b.used[..end_b].fill(Flag::NO);
        ws.s.dirty_a[..na].fill(Flag::YES);
        ws.s.dirty_b[..nb].fill(Flag::YES);
        ws.s.alt_start = [super::NO_PATH; 2];
    }

    /// Overlap pass: vessels superposed in view A share its points, so every point of A is
    /// offered again, to the paths of B that found no partner; B's claims stay. A pair is kept
    /// only where the 3D point of each of its B points is unique (see [`Self::unique_share`]).
    fn overlap_pass(
        &self,
        ws: &mut Ws<'_>,
        out: &mut Matches,
        stats: &mut MatchStats,
    ) -> Result<(), MatchError> {
        self.restore_candidates(ws);
        let na = self.a.num_paths();
        // Only paths of B left wholly unmatched look for a partner among A's shared points.
        for p in out.pairs() {
            for row in ws.s.pair_candidate[..na].iter_mut() {
                row[usize::from(p.path_b)] = Flag::NO;
            }
        }
        self.fill_unique(ws);
        self.rounds(None, Pass::ShareA, ws, out, stats)
    }

    /// The mirror of [`Self::overlap_pass`]: vessels superposed in view B share its points (a
    /// junction that B sees late, where two branches leave it on top of each other), so every
    /// point of B is offered again, to the paths of A that found no partner; A's claims stay. A
    /// pair is kept only where the 3D point of each of its A points is unique (the epipolar line
    /// meets one path of B, once), and it must attach to the tree in 3D.
    fn mirror_pass(
        &self,
        ws: &mut Ws<'_>,
        out: &mut Matches,
        stats: &mut MatchStats,
    ) -> Result<(), MatchError> {
        self.restore_candidates(ws);
        self.restore_claims(ws, out);
        let nb = self.b.num_paths();
        for p in out.pairs() {
            ws.s.pair_candidate[usize::from(p.path_a)][..nb].fill(Flag::NO);
        }
        self.fill_unique_b(ws);
        self.rounds(None, Pass::ShareB, ws, out, stats)
    }

    /// Every pair of paths whose epipolar ranges overlap is a candidate again, to be evaluated
    /// afresh (an overlap pass narrows the candidates, and its claims move).
    fn restore_candidates(&self, ws: &mut Ws<'_>) {
        let (na, nb) = (self.a.num_paths(), self.b.num_paths());
        let m = self.margin;
        let first: Option<&super::PairCaches> = match &ws.first_round {
            FirstRound::Record(f) => Some(f),
            FirstRound::Reuse(f) => Some(f),
            FirstRound::Ignore => None,
        };
        for i in 0..na {
            for j in 0..nb {
                let ra = ws.s.view_a.phi_range[i];
                let rb = ws.s.view_b.phi_range[j];
                ws.s.pair_candidate[i][j] = Flag::from(ra[0] <= rb[1] + m && rb[0] <= ra[1] + m);
                ws.s.pair_valid[i][j] = Flag::NO;
                ws.s.pair_deferred[i][j] = Flag::NO;
                // The pass frees claims, which opens better alignments than the cached ones
                // (within the pass, claims only grow from its start's, so caches stay valid).
                // The first round's, made with nothing claimed, stay optimal wherever no claim
                // touches them.
                ws.s.pair_cache[i][j] = first.map_or(PairCache::EMPTY, |f| f[i][j]);
            }
        }
        ws.s.dirty_a[..na].fill(Flag::YES);
        ws.s.dirty_b[..nb].fill(Flag::YES);
    }

    /// Marks as claimed exactly what the kept pairs use: the points of A from each pair's first
    /// to last correspondence, and the segments of B its arc spans (an overlap pass frees one
    /// view's claims while it runs).
    fn restore_claims(&self, ws: &mut Ws<'_>, out: &Matches) {
        let (na, nb) = (self.a.num_paths(), self.b.num_paths());
        let end_a = ws.s.view_a.range(na - 1).end;
        let end_b = ws.s.view_b.range(nb - 1).end;
        ws.s.view_a.used[..end_a].fill(Flag::NO);
        ws.s.view_b.used[..end_b].fill(Flag::NO);
        for (k, p) in out.pairs().iter().enumerate() {
            let cs = out.correspondences(k);
            let (Some(c0), Some(c1)) = (cs.first(), cs.last()) else {
                continue;
            };
            let ra = ws.s.view_a.range(usize::from(p.path_a));
            let (a0, a1) = (c0.index_a as usize, c1.index_a as usize);
            ws.s.view_a.used[ra.start + a0.min(a1)..=ra.start + a0.max(a1)].fill(Flag::YES);
            let (s0, s1) = (c0.s_b.min(c1.s_b), c0.s_b.max(c1.s_b));
            let rb = ws.s.view_b.range(usize::from(p.path_b));
            for q in rb.start..rb.end - 1 {
                if ws.s.view_b.arc[q + 1] >= s0 && ws.s.view_b.arc[q] <= s1 {
                    ws.s.view_b.used[q] = Flag::YES;
                }
            }
        }
        ws.s.dirty_a[..na].fill(Flag::YES);
        ws.s.dirty_b[..nb].fill(Flag::YES);
    }

    /// For every point of B, the only path of A its epipolar line meets, and meets once
    /// (`ws.s.unique_a`, [`NO_PATH`] where there is none or several): the 3D point of that B point
    /// is then the only one the two views allow, whichever vessels overlap in A. Work:
    /// `points_B · (paths_A + points of that path)`.
    fn fill_unique(&self, ws: &mut Ws<'_>) {
        let (na, nb) = (self.a.num_paths(), self.b.num_paths());
        let m = self.margin;
        let end_b = ws.s.view_b.range(nb - 1).end;
        for q in 0..end_b {
            ws.s.unique_a[q] = only_crossing(&ws.s.view_a, na, ws.s.view_b.phi[q], m);
        }
    }

    /// Share of the B points of pair `(i, j)`'s cached alignment whose 3D point is unique and
    /// on path `i` of A (from [`Self::fill_unique`]); 0 without a cached alignment.
    fn unique_share(&self, ws: &Ws<'_>, i: usize, j: usize) -> f32 {
        share_of(&ws.s.unique_a, cached_b_range(ws, i, j), i)
    }

    /// The mirror of [`Self::fill_unique`]: for every point of A, the only path of B its
    /// epipolar line meets, and meets once (`ws.s.unique_b`, [`NO_PATH`] otherwise).
    fn fill_unique_b(&self, ws: &mut Ws<'_>) {
        let (na, nb) = (self.a.num_paths(), self.b.num_paths());
        let m = self.margin;
        let end_a = ws.s.view_a.range(na - 1).end;
        for q in 0..end_a {
            ws.s.unique_b[q] = only_crossing(&ws.s.view_b, nb, ws.s.view_a.phi[q], m);
        }
    }

    /// Share of the A points of pair `(i, j)`'s cached alignment whose 3D point is unique and
    /// on path `j` of B (from [`Self::fill_unique_b`]); 0 without a cached alignment.
    fn unique_share_a(&self, ws: &Ws<'_>, i: usize, j: usize) -> f32 {
        share_of(&ws.s.unique_b, cached_a_range(ws, i, j), j)
    }

    /// Lists the cheapest valid pairs that align at least [`MatchParams::seed_min_points`]
    /// points, at most one per path of A, cheapest first, into `ws.s.seed_pairs`.
    fn list_seed_candidates(&self, ws: &mut Ws<'_>) {
        let (na, nb) = (self.a.num_paths(), self.b.num_paths());
        let want = self.params.seed_hypotheses.min(MAX_SEED_HYPOTHESES);
        ws.s.seed_count = 0;
        let mut row_taken = [false; crate::config::MAX_PATHS];
        for _ in 0..want {
            let mut best: Option<(usize, usize, f32)> = None;
            for (i, taken) in row_taken.iter().enumerate().take(na) {
                if *taken {
                    continue;
                }
                for j in 0..nb {
                    let c = ws.s.pair_cost[i][j];
                    if ws.s.pair_valid[i][j].get()
                        && c <= self.params.max_cost
                        && usize::from(ws.s.pair_matched[i][j]) >= self.params.seed_min_points
                        && best.is_none_or(|(_, _, bc)| c < bc)
                    {
                        best = Some((i, j, c));
                    }
                }
            }
            let Some((i, j, _)) = best else { break };
            row_taken[i] = true;
            ws.s.seed_pairs[ws.s.seed_count as usize] = [i as u16, j as u16];
            ws.s.seed_count += 1;
        }
    }

    /// The rounds of pair assignment until nothing more is accepted (at most
    /// [`MatchParams::max_rounds`]); in an overlap pass no pair starts a new part of the tree.
    fn rounds(
        &self,
        seed: Option<(u16, u16)>,
        pass: Pass,
        ws: &mut Ws<'_>,
        out: &mut Matches,
        stats: &mut MatchStats,
    ) -> Result<(), MatchError> {
        self.rounds_in(seed, pass, 0..self.params.max_rounds, ws, out, stats)
            .map(|_| ())
    }

    /// Rounds `range` of [`Self::rounds`] (which is all of them): the same state carries from
    /// one round to the next. Returns whether they ended before the range did (nothing more
    /// to accept). [`MatchError::Stopped`] where `ws.stop` is set when a round starts.
    fn rounds_in(
        &self,
        seed: Option<(u16, u16)>,
        pass: Pass,
        range: core::ops::Range<usize>,
        ws: &mut Ws<'_>,
        out: &mut Matches,
        stats: &mut MatchStats,
    ) -> Result<bool, MatchError> {
        let (a, params) = (self.a, self.params);
        let (na, nb) = (a.num_paths(), self.b.num_paths());
        let overlap = matches!(pass, Pass::ShareA | Pass::ShareB);
        for round in range {
            if ws.stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
                return Err(MatchError::Stopped);
            }
            stats.rounds += 1;
            // Every point of the shared view stays on offer: superposed vessels share it. The
            // claims freed here are those of the last round's pairs, whose paths are marked
            // dirty already; every other pair keeps its evaluation, and so stays set aside
            // when it did not attach.
            if pass == Pass::ShareA {
                let end_a = ws.s.view_a.range(na - 1).end;
                ws.s.view_a.used[..end_a].fill(Flag::NO);
            } else if pass == Pass::ShareB {
                let end_b = ws.s.view_b.range(nb - 1).end;
                ws.s.view_b.used[..end_b].fill(Flag::NO);
            }

            evaluate_dirty(
                a,
                self.b,
                params,
                self.margin,
                match pass {
                    Pass::ShareA => Share::A,
                    Pass::ShareB => Share::B,
                    _ => Share::None,
                },
                ws,
                stats,
            );
            if round == 0 && pass == Pass::Grow && seed.is_none() {
                if let FirstRound::Record(first) = &mut ws.first_round {
                    for (first, row) in first.iter_mut().zip(&ws.s.pair_cache[..na]) {
                        first[..nb].copy_from_slice(&row[..nb]);
                    }
                }
            }
            let ctx = Ctx {
                a,
                nb,
                epi: self.epi,
                params,
                margin: self.margin,
                round,
                shared: overlap,
                orphans: pass == Pass::Orphan && round == 0,
            };
            if round == 0 && pass == Pass::Grow {
                if let Some((i, j)) = seed {
                    // A given start: committed as a seed when it still aligns.
                    let (i, j) = (usize::from(i), usize::from(j));
                    let cost = ws.s.pair_cost[i][j];
                    if !ws.s.pair_valid[i][j].get()
                        || !align::commit_pair(&ctx, i, j, cost, false, ws, out, stats)?
                    {
                        return Ok(true);
                    }
                    ws.s.dirty_a[i] = Flag::YES;
                    ws.s.dirty_b[j] = Flag::YES;
                    continue;
                }
                self.list_seed_candidates(ws);
            }
            if overlap {
                // A shared stretch must be matched over a seed's length, where the 3D point is
                // unique, to count. A stretch of A that covers only part of its B path stays
                // only if the B path is continued later (`drop_unfinished_shares`).
                for i in 0..na {
                    for j in 0..nb {
                        if !ws.s.pair_valid[i][j].get() {
                            continue;
                        }
                        let ok = usize::from(ws.s.pair_matched[i][j]) >= params.seed_min_points
                            && if pass == Pass::ShareA {
                                self.unique_share(ws, i, j) >= params.overlap_unique_share
                            } else {
                                self.unique_share_a(ws, i, j) >= params.overlap_unique_share
                            };
                        ws.s.pair_valid[i][j] = Flag::from(ok);
                    }
                }
            }
            ws.s.assign.reset(na, nb).map_err(MatchError::Assignment)?;
            for i in 0..na {
                for j in 0..nb {
                    let c = if ws.s.pair_valid[i][j].get() {
                        f64::from(ws.s.pair_cost[i][j])
                    } else {
                        FORBIDDEN
                    };
                    ws.s.assign.set(i, j, c);
                }
            }
            ws.s.assign.solve().map_err(MatchError::Assignment)?;
            // Grow from what is matched; seeds only start the tree or a part that does not attach.
            let seeds = (out.is_empty() && !overlap) || ctx.orphans;
            let kept_before = out.num_pairs();
            let (mut accepted, rejected) = accept_round(&ctx, seeds, ws, out, stats)?;
            for k in kept_before..out.num_pairs() {
                let p = out.pairs()[k];
                let (i, j) = (usize::from(p.path_a), usize::from(p.path_b));
                ws.s.partial_share[k] = Flag::from(
                    pass == Pass::ShareA && ws.s.pair_cov_b[i][j] < params.seed_min_coverage,
                );
            }
            if accepted == 0 && rejected == 0 && !out.is_empty() && !overlap {
                accepted = accept_round(&ctx, true, ws, out, stats)?.0;
            }
            if accepted == 0 && out.is_empty() {
                // No seed at all: start from one pair (the cheapest long one) rather than nothing.
                accepted = accept_cheapest(&ctx, ws, out, stats)?;
            }
            if accepted > 0 {
                // New matches may let deferred pairs attach now.
                for i in 0..na {
                    for j in 0..nb {
                        if ws.s.pair_deferred[i][j].get() {
                            ws.s.pair_deferred[i][j] = Flag::NO;
                            ws.s.pair_valid[i][j] = Flag::YES;
                        }
                    }
                }
            } else if rejected == 0 {
                return Ok(true);
            }
        }
        Ok(false)
    }
}

/// Share of the points `range` (first and last, absolute) whose only crossing in `unique` is
/// path `path`, or a junction ([`AT_JUNCTION`]); 0 without a range.
fn share_of(unique: &[u16], range: Option<[usize; 2]>, path: usize) -> f32 {
    let Some([p0, p1]) = range else {
        return 0.0;
    };
    let n = unique[p0..=p1]
        .iter()
        .filter(|&&u| usize::from(u) == path || u == AT_JUNCTION)
        .count();
    n as f32 / (p1 - p0 + 1) as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A view whose epipolar coordinate is the row: a trunk down to a junction at (120, 108),
    /// two branches leaving it, and a vessel elsewhere that ends on row 150.
    fn junction_view() -> Box<prepare::ViewData> {
        let mut v = Box::new(prepare::ViewData::new());
        let paths: [&[[f32; 2]]; 4] = [
            &[[105.0, 6.0], [120.0, 108.0]],
            &[[120.0, 108.0], [124.0, 195.0]],
            &[[120.0, 108.0], [144.0, 134.0]],
            &[[40.0, 150.0], [60.0, 190.0]],
        ];
        let mut q = 0;
        for (i, ends) in paths.iter().enumerate() {
            let [a, b] = [ends[0], ends[1]];
            let steps = libm::fabsf(b[1] - a[1]) as usize;
            v.start[i] = q as u32;
            for s in 0..=steps {
                let t = s as f32 / steps as f32;
                let p = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
                v.pts[q] = p;
                v.phi[q] = f64::from(p[1]);
                q += 1;
            }
            v.len[i] = (steps + 1) as u32;
            let r = v.range(i);
            let (lo, hi) = v.phi[r.clone()]
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &x| {
                    (l.min(x), h.max(x))
                });
            v.phi_range[i] = [lo, hi];
        }
        v
    }

    #[test]
    fn a_line_through_the_junction_alone_meets_one_point() {
        let v = junction_view();
        let m = 0.5;
        assert_eq!(only_crossing(&v, 4, 60.0, m), 0);
        // At the junction's row the trunk ends and both branches start: one 3D point.
        assert_eq!(only_crossing(&v, 4, 108.0, m), AT_JUNCTION);
        // Below it the two branches are two points.
        assert_eq!(only_crossing(&v, 4, 120.0, m), NO_PATH);
        // The far vessel's end on row 150 is no junction of the branch that passes there.
        assert_eq!(only_crossing(&v, 4, 150.0, m), NO_PATH);
        assert_eq!(only_crossing(&v, 4, 170.0, m), NO_PATH);
        // The counting: a junction point counts for each path there.
        let unique = [0, AT_JUNCTION, NO_PATH, 1];
        assert_eq!(share_of(&unique, Some([0, 3]), 0), 0.5);
        assert_eq!(share_of(&unique, Some([0, 3]), 1), 0.5);
        assert_eq!(share_of(&unique, Some([0, 3]), 2), 0.25);
    }
}

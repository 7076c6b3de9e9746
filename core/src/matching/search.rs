//! One search of the branch-to-branch correspondence: the rounds of pair assignment from a
//! starting hypothesis, then the optional overlap pass.
//!
//! [`super::match_views`] runs several searches: the first grows from the confident seeds; each
//! of the cheapest long pairs that the first one lists ([`MatchParams::seed_hypotheses`]) then
//! starts a search of its own, and the search that explains the most points of the two views
//! ([`score`]) is kept. A wrong start grows little, because the pairs that would continue it do
//! not attach in 3D; so one wrong first seed no longer decides the whole reconstruction.

use super::rounds::{
    accept_cheapest, accept_round, cached_b_range, evaluate_dirty, Ctx, PairCache,
};
use super::FORBIDDEN;
use super::{align, prepare, MatchError, MatchParams, MatchStats, MatchWorkspace, Matches};
use crate::config::MAX_SEED_HYPOTHESES;
use crate::paths::PathSet;

/// What every search of one [`super::match_views`] call shares.
pub(super) struct Search<'a> {
    pub a: &'a PathSet,
    pub b: &'a PathSet,
    pub epi: &'a prepare::Epipolar,
    pub params: &'a MatchParams,
    /// Epipolar tolerance in φ units (radians).
    pub margin: f64,
}

/// The score of a search: correspondences kept (each explains one point of A and one of B).
pub(super) fn score(out: &Matches) -> usize {
    out.num_correspondences()
}

impl Search<'_> {
    /// Runs one search into `out` (cleared first) from a fresh state. With `seed` the search
    /// starts from that pair of paths (committed as a seed when it still aligns); without, it
    /// starts from the confident seeds and lists the cheapest long pairs in `ws.seed_pairs`.
    pub fn run(
        &self,
        seed: Option<(u16, u16)>,
        ws: &mut MatchWorkspace,
        out: &mut Matches,
        stats: &mut MatchStats,
    ) -> Result<(), MatchError> {
        out.clear();
        self.reset(ws, stats);
        self.rounds(seed, false, ws, out, stats)?;
        if self.params.reuse_overlaps && !out.is_empty() {
            self.overlap_pass(ws, out, stats)?;
        }
        Ok(())
    }

    /// Every point free, every candidate pair to be evaluated.
    fn reset(&self, ws: &mut MatchWorkspace, stats: &mut MatchStats) {
        let (na, nb) = (self.a.num_paths(), self.b.num_paths());
        let m = self.margin;
        stats.candidate_pairs = 0;
        for i in 0..na {
            for j in 0..nb {
                let ra = ws.view_a.phi_range[i];
                let rb = ws.view_b.phi_range[j];
                let c = ra[0] <= rb[1] + m && rb[0] <= ra[1] + m;
                ws.pair_candidate[i][j] = c;
                ws.pair_valid[i][j] = false;
                ws.pair_deferred[i][j] = false;
                ws.pair_cache[i][j] = PairCache::EMPTY;
                stats.candidate_pairs += u32::from(c);
            }
        }
        let end_a = ws.view_a.range(na - 1).end;
        let end_b = ws.view_b.range(nb - 1).end;
        ws.view_a.used[..end_a].fill(false);
        ws.view_b.used[..end_b].fill(false);
        ws.dirty_a[..na].fill(true);
        ws.dirty_b[..nb].fill(true);
    }

    /// Overlap pass: vessels superposed in view A share its points, so every point of A is
    /// offered again, to the paths of B that found no partner; B's claims stay. A pair is kept
    /// only where the 3D point of each of its B points is unique (see [`Self::unique_share`]).
    fn overlap_pass(
        &self,
        ws: &mut MatchWorkspace,
        out: &mut Matches,
        stats: &mut MatchStats,
    ) -> Result<(), MatchError> {
        let na = self.a.num_paths();
        // Only paths of B left wholly unmatched look for a partner among A's shared points.
        for p in out.pairs() {
            for row in ws.pair_candidate[..na].iter_mut() {
                row[usize::from(p.path_b)] = false;
            }
        }
        self.rounds(None, true, ws, out, stats)
    }

    /// Share of the B points of pair `(i, j)`'s cached alignment whose epipolar line meets no
    /// path of A but `i`, and `i` only once: their 3D point is then the only one the two views
    /// allow, whichever vessels overlap in A. 0 without a cached alignment.
    fn unique_share(&self, ws: &MatchWorkspace, i: usize, j: usize) -> f32 {
        let Some([b0, b1]) = cached_b_range(ws, i, j) else {
            return 0.0;
        };
        let (va, vb) = (&ws.view_a, &ws.view_b);
        let m = self.margin;
        let mut unique = 0usize;
        for q in b0..=b1 {
            let phi = vb.phi[q];
            // Another path whose φ range holds φ crosses the epipolar line (it is connected).
            let others = (0..self.a.num_paths()).any(|ii| {
                let [lo, hi] = va.phi_range[ii];
                ii != i && phi >= lo - m && phi <= hi + m
            });
            if others {
                continue;
            }
            // Crossings of path `i` itself: sign changes of φ − φ_b along it.
            let r = va.range(i);
            let mut crossings = 0u32;
            for w in va.phi[r].windows(2) {
                if (w[0] - phi) * (w[1] - phi) <= 0.0 {
                    crossings += 1;
                }
            }
            unique += usize::from(crossings <= 1);
        }
        unique as f32 / (b1 - b0 + 1) as f32
    }

    /// Lists the cheapest valid pairs that align at least [`MatchParams::seed_min_points`]
    /// points, at most one per path of A, cheapest first, into `ws.seed_pairs`.
    fn list_seed_candidates(&self, ws: &mut MatchWorkspace) {
        let (na, nb) = (self.a.num_paths(), self.b.num_paths());
        let want = self.params.seed_hypotheses.min(MAX_SEED_HYPOTHESES);
        ws.seed_count = 0;
        let mut row_taken = [false; crate::config::MAX_PATHS];
        for _ in 0..want {
            let mut best: Option<(usize, usize, f32)> = None;
            for (i, taken) in row_taken.iter().enumerate().take(na) {
                if *taken {
                    continue;
                }
                for j in 0..nb {
                    let c = ws.pair_cost[i][j];
                    if ws.pair_valid[i][j]
                        && c <= self.params.max_cost
                        && usize::from(ws.pair_matched[i][j]) >= self.params.seed_min_points
                        && best.is_none_or(|(_, _, bc)| c < bc)
                    {
                        best = Some((i, j, c));
                    }
                }
            }
            let Some((i, j, _)) = best else { break };
            row_taken[i] = true;
            ws.seed_pairs[ws.seed_count] = (i as u16, j as u16);
            ws.seed_count += 1;
        }
    }

    /// The rounds of pair assignment until nothing more is accepted (at most
    /// [`MatchParams::max_rounds`]); in the `overlap` pass no pair starts a new part of the tree.
    fn rounds(
        &self,
        seed: Option<(u16, u16)>,
        overlap: bool,
        ws: &mut MatchWorkspace,
        out: &mut Matches,
        stats: &mut MatchStats,
    ) -> Result<(), MatchError> {
        let (a, params) = (self.a, self.params);
        let (na, nb) = (a.num_paths(), self.b.num_paths());
        for round in 0..params.max_rounds {
            stats.rounds += 1;
            if overlap {
                // Every point of A stays on offer: superposed vessels share it.
                let end_a = ws.view_a.range(na - 1).end;
                ws.view_a.used[..end_a].fill(false);
                ws.dirty_a[..na].fill(true);
            }
            evaluate_dirty(a, self.b, params, self.margin, ws, stats);
            let ctx = Ctx {
                a,
                nb,
                epi: self.epi,
                params,
                margin: self.margin,
                round,
            };
            if round == 0 && !overlap {
                if let Some((i, j)) = seed {
                    // A given start: committed as a seed when it still aligns.
                    let (i, j) = (usize::from(i), usize::from(j));
                    let cost = ws.pair_cost[i][j];
                    if !ws.pair_valid[i][j]
                        || !align::commit_pair(&ctx, i, j, cost, false, ws, out, stats)?
                    {
                        return Ok(());
                    }
                    ws.dirty_a[i] = true;
                    ws.dirty_b[j] = true;
                    continue;
                }
                self.list_seed_candidates(ws);
            }
            if overlap {
                // A shared stretch of A must be matched over a seed's length, where the 3D
                // point is unique, to count.
                for i in 0..na {
                    for j in 0..nb {
                        if ws.pair_valid[i][j]
                            && (usize::from(ws.pair_matched[i][j]) < params.seed_min_points
                                || ws.pair_cov_b[i][j] < params.seed_min_coverage
                                || self.unique_share(ws, i, j) < params.overlap_unique_share)
                        {
                            ws.pair_valid[i][j] = false;
                        }
                    }
                }
            }
            ws.assign.reset(na, nb).map_err(MatchError::Assignment)?;
            for i in 0..na {
                for j in 0..nb {
                    let c = if ws.pair_valid[i][j] {
                        f64::from(ws.pair_cost[i][j])
                    } else {
                        FORBIDDEN
                    };
                    ws.assign.set(i, j, c);
                }
            }
            ws.assign.solve().map_err(MatchError::Assignment)?;
            // Grow from what is matched; seeds only start the tree or a part that does not attach.
            let seeds = out.is_empty() && !overlap;
            let (mut accepted, rejected) = accept_round(&ctx, seeds, ws, out, stats)?;
            if accepted == 0 && rejected == 0 && !out.is_empty() && !overlap {
                accepted = accept_round(&ctx, true, ws, out, stats)?.0;
            }
            if accepted == 0 && out.is_empty() {
                // No seed at all: start from the single cheapest pair rather than from nothing.
                accepted = accept_cheapest(&ctx, ws, out, stats)?;
            }
            if accepted > 0 {
                // New matches may let deferred pairs attach now.
                for i in 0..na {
                    for j in 0..nb {
                        if ws.pair_deferred[i][j] {
                            ws.pair_deferred[i][j] = false;
                            ws.pair_valid[i][j] = true;
                        }
                    }
                }
            } else if rejected == 0 {
                break;
            }
        }
        Ok(())
    }
}

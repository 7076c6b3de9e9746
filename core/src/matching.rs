//! Matching of the two views' skeleton paths: which 2D point of view B images the same vessel
//! point as a given point of view A.
//!
//! Paper A matches skeleton endpoints by shape context and a bipartite assignment. VesselNav keeps
//! the endpoints as anchors and adds what the calibration and the skeleton order give:
//!
//! 1. **Preparation** (`prepare`): each path is smoothed (a symmetric moving average that keeps
//!    its ends), and every point gets its *epipolar coordinate* φ: the angle, around the baseline
//!    joining the two sources, of the plane through the baseline and the point's ray. Corresponding
//!    points have the same φ in both views exactly (their rays span the same epipolar plane), so
//!    the epipolar constraint becomes a 1D comparison, and an epipolar line meets a polyline where φ
//!    crosses a value (a sub-pixel intersection, not a pixel snap).
//! 2. **Anchors**: the tips ([`NodeKind::Endpoint`] ends) of both views are paired by a min-cost
//!    assignment on their shape-context chi-square cost (5×12 log-polar bins, paper A eq. 9) plus
//!    their epipolar distance; a tip farther than [`MatchParams::anchor_tol_px`] from the other's
//!    epipolar line is no candidate, a pair with a rival tip in either band is no anchor
//!    ([`MatchParams::anchor_exclusive`]), and ends at the image border are cuts, not tips
//!    ([`MatchParams::tip_border_px`]).
//! 3. **Order-preserving alignment** (`align`): for a pair of paths, a local dynamic-programming
//!    alignment of path A's points to path B's segments, monotone along B in either direction,
//!    with gaps and partial overlap, scoring points of A whose φ lies on a B segment (within the
//!    epipolar tolerance).
//! 4. **Branch-to-branch correspondence** in rounds: every candidate pair of paths (overlapping φ
//!    ranges) is scored by its coverage (share of both paths' still free points that the alignment
//!    uses) and its consistent anchors; a min-cost assignment over path pairs picks one partner per
//!    path; accepted pairs claim their points, and the next round matches what is left, so a vessel
//!    split into several paths in one view (crossings create junctions that differ between views)
//!    is matched piece by piece. Seeds are confident pairs (long, covering both paths, clearly
//!    cheaper than any alternative of either path); every other pair must attach to earlier
//!    matches (an end whose triangulated point and pixels in both views lie close to an already
//!    matched one, [`MatchParams::join_mm`], [`MatchParams::join_px`]): junctions are consistent
//!    in 3D, so the tree grows from its seeds along its own topology. Without a confident seed,
//!    the cheapest pair aligning [`MatchParams::seed_min_points`] points starts the tree (the
//!    cheapest of all when none does); where the cheapest of all is another pair, a second
//!    search starts from it. Then each of the cheapest long pairs
//!    ([`MatchParams::seed_hypotheses`]) starts a search of its own too. The search with the best
//!    score wins (its correspondences, each weighted by how well its pair aligned; a later search
//!    must beat the best so far by [`MatchParams::hypothesis_margin`]): a wrong start grows
//!    little where its continuations do not attach in 3D. Vessels superposed in one view
//!    share its points: an overlap pass offers every point of A again to the paths of B left
//!    without a partner, where the epipolar line of each B point meets A only once, so that the
//!    3D point is unique, and a share that explains only part of its B path stays only where the
//!    rounds after it continue that path ([`MatchParams::reuse_overlaps`]); its mirror does the
//!    same for the points of B and the paths of A (a junction seen late in view B), and the
//!    rounds then grow the tree on from what they added ([`MatchParams::overlap_passes`]).
//!    Last, an orphan round on the winning tree ([`MatchParams::orphans`]): a cheap pair
//!    anchored at a tip that did not attach (a branch superposed on another vessel in one view
//!    next to its parent, whose visible rest meets that view's tree at no 3D junction) starts a
//!    part of its own, and the rounds and overlap passes grow it. The first search's first-round
//!    alignments, made with nothing claimed, are kept ([`SearchPlan`]): every later evaluation
//!    of a pair whose alignment no claim touches starts from them and only recounts it (the
//!    further searches' first rounds, the overlap passes, the orphan round). The searches can
//!    also be run step by step ([`first_search_in`], [`start_search_in`], [`SearchChoice`],
//!    [`finish_searches_in`]), the further ones on other cores, with the same result.
//! 5. **Per-point refinement**: the B position is the intersection of A's epipolar line with B's
//!    polyline; where a vessel runs nearly parallel to the epipolar lines (the intersection is
//!    ill-conditioned) the position is interpolated along B by arc length between well-conditioned
//!    neighbours and the confidence lowered; points whose order along B would go backwards are
//!    dropped, and so are points whose midpoint triangulation re-projects worse than
//!    [`MatchParams::max_reproj_px`].
//!
//! Work is bounded by the capacities: at most `MAX_PATHS²` pair evaluations per round (only pairs
//! whose paths changed are re-evaluated), each at most `2·MAX_ALIGN_SAMPLES²` cells, at most
//! [`MatchParams::max_rounds`] rounds per pass, and [`MatchStats::passes_bound`] passes.

mod align;
mod prepare;
mod rounds;
mod search;
mod searches;

pub use searches::{
    finish_searches_in, first_round_in, first_search_in, prepare_pair_in, rest_of_first_search_in,
    start_search_in, start_search_until_in, FirstRoundDone, SearchChoice, SearchPlan,
    MAX_FURTHER_STARTS,
};

use rounds::{Ctx, PairCache};

use crate::assignment::{AssignmentError, AssignmentWorkspace};
use crate::config::{
    MAX_MATCHED_BRANCHES, MAX_MATCHES, MAX_PATHS, MAX_PATH_POINTS, MAX_SEED_HYPOTHESES,
};
use crate::flag::Flag;
use crate::geometry::{BiplaneGeometry, GeometryError};
use crate::paths::{NodeKind, PathSet};
use crate::shape_context::{ShapeContextParams, ShapeContexts};
use crate::triangulate::TriangulateParams;
use core::fmt;
use core::sync::atomic::AtomicBool;

/// Parameters of [`match_views`]. Pixel values are in each view's pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct MatchParams {
    /// Half width of the moving average that smooths each path before matching (points; default 2,
    /// a 5-point window that removes the staircase of pixel skeletons; at most 16, 0 disables).
    pub smooth_radius: usize,
    /// Epipolar tolerance: a point of A is a candidate for a segment of B that its epipolar line
    /// misses by at most this (default 1 px: skeleton jitter after smoothing; 0.7–2.5 px give
    /// the same coverage on the synthetic trees, 0.7–1 px the lowest error).
    pub epipolar_tol_px: f32,
    /// Correspondences whose midpoint triangulation re-projects worse than this in either view are
    /// rejected (default 2 px).
    pub max_reproj_px: f32,
    /// Alignment score lost per skipped point of A inside an alignment (a matched point scores up
    /// to 1; default 0.25: short gaps at crossings are bridged, long ones end the alignment).
    pub gap_penalty: f32,
    /// Fewest aligned points for a pair of paths to be accepted (default 5).
    pub min_match_points: usize,
    /// Least coverage, of the better-covered path of a pair, for the pair to be accepted (default
    /// 0.6: a short piece of a split vessel is covered almost fully by its partner).
    pub min_coverage: f32,
    /// Highest cost of a seed pair, accepted without attaching to earlier matches (default 0.3;
    /// the cost is `1 − mean coverage − anchor bonus`).
    pub seed_max_cost: f32,
    /// Fewest aligned points of a seed pair (default 15).
    pub seed_min_points: usize,
    /// Least coverage of both paths of a seed pair (default 0.75).
    pub seed_min_coverage: f32,
    /// A seed's cost must be lower by this than every other candidate of its two paths (default
    /// 0.1: an ambiguous pair is never a seed; against 0, simulated coronary trees seeds 11-15 go
    /// from 4.2 to 3.7 mm mean error with the segmentation, 2.8 to 2.3 mm with true masks).
    pub seed_margin: f32,
    /// Highest pair cost accepted in later rounds, where a pair must also attach in 3D (default 0.75).
    pub max_cost: f32,
    /// A pair that is no seed must attach: an end whose triangulated point lies within this
    /// distance, plus 1.5 times the pixel gap between them in millimetres, of an already matched
    /// one (default 1 mm: branches start on their parent, split pieces continue their vessel)...
    pub join_mm: f32,
    /// ...and whose pixels lie within this distance of that match's pixels in both views (default
    /// 20 px), so that it continues the same junction rather than a vessel that passes nearby.
    pub join_px: f32,
    /// Most rounds of pair assignment (default 32; at most 64).
    pub max_rounds: usize,
    /// A correspondence is ill-conditioned where the sine of the angle between the path and the
    /// epipolar lines is below this in either view (default 0.2, about 11.5°); its B position is
    /// interpolated along B and its confidence scaled by the sine over this value.
    pub ambiguity_sin: f32,
    /// Largest epipolar distance of two tips paired as anchors (default 4 px).
    pub anchor_tol_px: f32,
    /// Keep only exclusive anchors (default `true`): a tip pair is no anchor when another tip
    /// of either view lies within [`Self::anchor_tol_px`] of the epipolar line of the pair's
    /// tip in the other view (sibling vessels whose tips share an epipolar band pair either
    /// way, and a wrong anchor makes a ghost pair a confident seed).
    pub anchor_exclusive: bool,
    /// A free path end within this distance of the image border is where the vessel leaves
    /// the field of view, not a tip, and anchors nothing (default 8 px: a skeleton end stops
    /// short of the border by up to the vessel's radius). [`match_views`] does not know the
    /// image size: the pipeline applies it with [`PathSet::cut_ends_at_border`].
    pub tip_border_px: f32,
    /// Cost bonus of a pair of paths per consistent anchor (default 0.5: a pair whose tips are
    /// anchored to each other is preferred over any pair that merely covers the same epipolar band).
    pub anchor_bonus: f32,
    /// Weight in a pair's cost of how much the vessel's width differs between the two paths:
    /// `|ln(w_A / w_B)|`, at most 1, of their mean widths over the aligned points in
    /// millimetres at the isocentre (default 0.5: one vessel has one width in both views, two
    /// vessels that share an epipolar band seldom do; 0 disables; paths without widths are
    /// unaffected).
    pub width_weight: f32,
    /// [`Self::width_weight`] in the overlap pass and its mirror (default 0: off). Those passes
    /// pair a path with a stretch that vessels superposed in the other view share, whose width
    /// there is that of the vessels together: with the width cue, a branch lying on its trunk
    /// in one view for its first centimetres was never paired with the trunk's stretch, and the
    /// rest of the branch, starting away from the tree, never attached (phantoms: coverage
    /// +4 points with every segmentation, coronary and thin trees unchanged; see
    /// `overlap_pass_without_the_width_cue_attaches_a_branch_superposed_on_its_trunk`).
    pub share_width_weight: f32,
    /// After the rounds, run an overlap pass (default `true`): every point of A is offered
    /// again to the paths of B that found no partner, each new pair attaching to the tree in 3D,
    /// aligning at least [`Self::seed_min_points`] points and scored by its coverage of B alone.
    /// Vessels superposed in view A share its points, so each can find its own B partner; a pair
    /// is kept only where, for [`Self::overlap_unique_share`] of its B points, the epipolar line
    /// meets a single point of A (the 3D point is then unique). A pair that explains less than
    /// [`Self::seed_min_coverage`] of its B path is kept only when the rounds after the pass
    /// continue that B path with another pair (where a branch leaves its trunk on top of it in
    /// A, the stretch of A between the two views' junctions is trunk and branch at once, and
    /// links the trunk's continuation to the tree).
    pub reuse_overlaps: bool,
    /// Least share of a pair's B points with a unique 3D point for the overlap pass to keep
    /// the pair (default 0.9), and of its A points for the mirror pass.
    pub overlap_unique_share: f32,
    /// Most repetitions of the overlap passes with [`Self::reuse_overlaps`] (default 3; at most
    /// 8). Each repetition runs the overlap pass, then its mirror (every point of B offered
    /// again to the paths of A left without a partner: where view B sees a junction late, the
    /// two branches leave it superposed, so the start of one lies inside the other's B path),
    /// then, when either added a pair, the rounds again, so that the continuations of the new
    /// pairs attach to them. A mirror pair is scored by its coverage of A alone, needs
    /// [`Self::seed_min_points`] points, a unique 3D point for [`Self::overlap_unique_share`]
    /// of its A points, and must attach in 3D.
    pub overlap_passes: usize,
    /// Seed hypotheses tried besides the confident seeds (default 3; at most
    /// [`MAX_SEED_HYPOTHESES`], 0 turns them off): each of the cheapest pairs aligning at least
    /// [`Self::seed_min_points`] points (one per path of A) starts a search of its own, and the
    /// search with the best score wins: its correspondences, each weighted by how well its pair
    /// aligned (`0.8 − cost`, at least 0), and a later search must beat the best so far by
    /// [`Self::hypothesis_margin`]. Each costs about one more matching. Against 0 (40 simulated
    /// cases per kind, seeds 1-6, 11-44; `vesselnav eval-recon --gt-masks`): vesselness masks,
    /// coronary 3.18 -> 2.94 mm at 32.3 -> 35.0 % coverage, phantom 0.33 -> 0.35 mm at 78.5 ->
    /// 81.5 %, thin 1.13 -> 1.08 mm; true masks, coronary 1.29 -> 1.16 mm at 47.4 -> 50.0 %,
    /// phantom 0.57 -> 0.45 mm, thin 1.12 -> 1.14 mm; network masks, coronary 1.68 -> 1.75 mm
    /// at 45.0 -> 46.5 %, phantom 0.49 -> 0.50 mm at 73.5 -> 75.2 %, thin 1.07 -> 0.96 mm at
    /// 28.0 -> 29.2 %. Counting correspondences alone (the
    /// score before) let ghost trees win: phantoms whose two branches share an epipolar band
    /// of both views, early frames of a sequence.
    pub seed_hypotheses: usize,
    /// A seed hypothesis' search (and the second first pair's, see [`match_views`]) replaces the
    /// best search so far only where its score is more than `1 + hypothesis_margin` times the
    /// best's (default 0.1): near ties keep the tree grown first, from the confident seeds.
    /// On a 1000-pair coronary replay the frames' mean distance to their truth goes 3.52 mm
    /// (no margin) -> 3.02 mm (0.1) -> 2.88 mm (0.25), while the 40 cases per kind above lose
    /// most of their gain at 0.25 (coronary 3.14 mm).
    pub hypothesis_margin: f32,
    /// After the searches, an orphan round on the winning tree (default `true`): a pair of
    /// paths that did not attach is accepted as the seed of a part of its own where it is
    /// anchored at a tip (a consistent anchor, see [`Self::anchor_bonus`]), costs at most
    /// [`Self::orphan_max_cost`] whatever its coverage, aligns [`Self::seed_min_points`] points
    /// and is clearly cheaper than the other candidates of its paths
    /// ([`Self::seed_margin`]); the rounds and the overlap passes then grow the tree on from
    /// it. Where a branch runs superposed on another vessel in one view for its first
    /// centimetres, that view's junction with the branch's visible rest is no junction in 3D,
    /// and the rest never attached although its tip is anchored. Against `false` (40 simulated
    /// cases per kind, seeds 1-6, 11-44; `vesselnav eval-recon --gt-masks`, and `--segmenter
    /// net`): true masks, coronary coverage 50.0 -> 51.6 % at the same mean (1.16 mm), thin
    /// 56.8 -> 57.3 % at 1.14 -> 1.13 mm; network masks, coronary 46.5 -> 47.9 % at 1.75 ->
    /// 1.72 mm, thin 29.2 -> 29.4 %; vesselness masks, coronary 35.0 -> 35.6 % at 2.94 -> 2.93
    /// mm; every other mean and coverage the same. On a 1000-pair coronary replay (vesselness)
    /// the frames' mean distance to their truth 3.020 -> 3.027 mm, coverage 34.7 -> 34.9 %.
    /// Confident seeds by the usual rule that did not attach are no orphans: admitted too, they
    /// raised that replay's mean to 3.054 mm. Costs at most one more search.
    pub orphans: bool,
    /// Highest cost of an orphan ([`Self::orphans`]; default −0.1: with one consistent anchor,
    /// more than about three fifths of both paths covered). On the cases above the wrong
    /// orphans, whose anchor pairs two vessels' tips, cost −0.09 to 0.23, the right ones down
    /// to −0.34; a bound of 0.3 admitted the wrong ones and raised the mean of thin trees with
    /// vesselness masks by 0.07 mm.
    pub orphan_max_cost: f32,
    /// Shape context of the tips (default: 5 radial × 12 angular bins, paper A).
    pub shape_context: ShapeContextParams,
    /// Triangulation used by the re-projection check.
    pub triangulate: TriangulateParams,
}

impl Default for MatchParams {
    fn default() -> Self {
        Self {
            smooth_radius: 2,
            epipolar_tol_px: 1.0,
            max_reproj_px: 2.0,
            gap_penalty: 0.25,
            min_match_points: 5,
            min_coverage: 0.6,
            seed_max_cost: 0.3,
            seed_min_points: 15,
            seed_min_coverage: 0.75,
            seed_margin: 0.1,
            max_cost: 0.75,
            join_mm: 1.0,
            join_px: 20.0,
            max_rounds: 32,
            ambiguity_sin: 0.2,
            anchor_tol_px: 4.0,
            anchor_exclusive: true,
            tip_border_px: 8.0,
            anchor_bonus: 0.5,
            width_weight: 0.5,
            share_width_weight: 0.0,
            reuse_overlaps: true,
            overlap_unique_share: 0.9,
            overlap_passes: 3,
            seed_hypotheses: 3,
            hypothesis_margin: 0.1,
            orphans: true,
            orphan_max_cost: -0.1,
            shape_context: ShapeContextParams::default(),
            triangulate: TriangulateParams::DEFAULT,
        }
    }
}

impl MatchParams {
    fn valid(&self) -> bool {
        let pos = |x: f32| x > 0.0 && x.is_finite();
        let unit = |x: f32| (0.0..=1.0).contains(&x);
        self.smooth_radius <= 16
            && pos(self.epipolar_tol_px)
            && pos(self.max_reproj_px)
            && self.gap_penalty >= 0.0
            && self.gap_penalty.is_finite()
            && self.min_match_points >= 2
            && unit(self.min_coverage)
            && self.seed_max_cost.is_finite()
            && self.max_cost.is_finite()
            && pos(self.join_mm)
            && pos(self.join_px)
            && self.seed_min_points >= 2
            && unit(self.seed_min_coverage)
            && self.seed_margin >= 0.0
            && self.seed_margin.is_finite()
            && (1..=64).contains(&self.max_rounds)
            && self.seed_hypotheses <= MAX_SEED_HYPOTHESES
            && self.hypothesis_margin >= 0.0
            && self.hypothesis_margin.is_finite()
            && self.orphan_max_cost.is_finite()
            && unit(self.overlap_unique_share)
            && self.overlap_passes <= 8
            && unit(self.ambiguity_sin)
            && pos(self.anchor_tol_px)
            && self.tip_border_px >= 0.0
            && self.tip_border_px.is_finite()
            && self.anchor_bonus >= 0.0
            && self.width_weight >= 0.0
            && self.width_weight.is_finite()
            && self.share_width_weight >= 0.0
            && self.share_width_weight.is_finite()
            && self.anchor_bonus.is_finite()
            && self.triangulate.min_ray_angle_rad.is_finite()
    }
}

/// Why [`match_views`] failed.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum MatchError {
    /// A parameter is out of range or not finite.
    BadParams,
    /// A view has no path.
    EmptyView,
    /// The calibration has no usable epipolar geometry (coincident sources, a source on the other
    /// view's optical axis).
    Geometry(GeometryError),
    /// More matched pairs than [`MAX_MATCHED_BRANCHES`], or correspondences than [`MAX_MATCHES`].
    CapacityExceeded,
    /// The assignment solver failed.
    Assignment(AssignmentError),
    /// The caller stopped the search ([`start_search_until_in`]: a search run before it was
    /// known to be wanted, and then not wanted).
    Stopped,
}

impl fmt::Display for MatchError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BadParams => f.write_str("invalid matching parameters"),
            Self::EmptyView => f.write_str("a view has no skeleton path"),
            Self::Geometry(e) => write!(f, "no epipolar geometry: {e}"),
            Self::CapacityExceeded => {
                f.write_str("too many matched path pairs or correspondences for the capacity")
            }
            Self::Assignment(e) => write!(f, "path assignment failed: {e}"),
            Self::Stopped => f.write_str("the search was stopped by its caller"),
        }
    }
}

impl core::error::Error for MatchError {}

/// One point correspondence: a point of path A and where the same vessel point lies on path B.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Correspondence {
    /// Index of the point within its path of view A (`a.path(path_a)[index_a]`).
    pub index_a: u32,
    /// The point of A after smoothing, pixels `[u, v]`.
    pub pa: [f32; 2],
    /// The corresponding sub-pixel position on B's smoothed polyline, pixels `[u, v]`.
    pub pb: [f32; 2],
    /// Arc length of `pb` along path B from its first point, pixels (monotone within a pair:
    /// increasing, or decreasing for a reversed pair).
    pub s_b: f32,
    /// Distance of `pb` from the epipolar line of `pa`, pixels.
    pub epipolar_px: f32,
    /// Larger re-projection error of the two views after midpoint triangulation, pixels.
    pub reproj_px: f32,
    /// Confidence in `[0, 1]`: 1 for a clean epipolar intersection, lower in the tolerance band
    /// and where the vessel runs nearly parallel to the epipolar lines.
    pub confidence: f32,
    /// `true` when `pb` was interpolated along B because the intersection was ill-conditioned.
    pub interpolated: bool,
}

impl Correspondence {
    /// The all-zero correspondence, which fills unused slots of fixed-capacity arrays.
    pub const ZERO: Self = Self {
        index_a: 0,
        pa: [0.0; 2],
        pb: [0.0; 2],
        s_b: 0.0,
        epipolar_px: 0.0,
        reproj_px: 0.0,
        confidence: 0.0,
        interpolated: false,
    };
}

/// A matched pair of paths and where its correspondences are stored.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct MatchedPair {
    /// Path index in view A.
    pub path_a: u16,
    /// Path index in view B.
    pub path_b: u16,
    /// `true` when path B runs against path A (its arc length decreases along the pair).
    pub reversed: bool,
    /// The assignment round (0 = seeding) that accepted the pair.
    pub round: u8,
    /// `true` when an overlap pass accepted the pair: vessels superposed in one view share its
    /// points there, so its points of A, or its arc of B, may also belong to another pair.
    pub shared: bool,
    /// The pair's cost when accepted.
    pub cost: f32,
    /// First correspondence of the pair in [`Matches::all`].
    pub first: u32,
    /// Number of correspondences.
    pub len: u32,
}

/// The output of [`match_views`]: matched path pairs, each with its ordered correspondences
/// (ordered by increasing `index_a`). Outside [`MatchedPair::shared`] pairs, every point of A
/// appears at most once and the B arcs of different pairs never overlap. The all-zero value is a
/// valid, empty set.
#[derive(Clone)]
pub struct Matches {
    pairs: [MatchedPair; MAX_MATCHED_BRANCHES],
    corr: [Correspondence; MAX_MATCHES],
    n_pairs: u32,
    n_corr: u32,
}

impl Default for Matches {
    fn default() -> Self {
        Self::new()
    }
}

impl Matches {
    /// An empty set (usable in a `static`).
    pub const fn new() -> Self {
        const C: Correspondence = Correspondence::ZERO;
        const P: MatchedPair = MatchedPair {
            path_a: 0,
            path_b: 0,
            reversed: false,
            round: 0,
            shared: false,
            cost: 0.0,
            first: 0,
            len: 0,
        };
        Self {
            pairs: [P; MAX_MATCHED_BRANCHES],
            corr: [C; MAX_MATCHES],
            n_pairs: 0,
            n_corr: 0,
        }
    }

    /// Makes `self` a copy of `other` (only the used slots are copied).
    pub fn copy_from(&mut self, other: &Self) {
        let (np, nc) = (other.num_pairs(), other.num_correspondences());
        self.pairs[..np].copy_from_slice(&other.pairs[..np]);
        self.corr[..nc].copy_from_slice(&other.corr[..nc]);
        self.n_pairs = other.n_pairs;
        self.n_corr = other.n_corr;
    }

    /// Removes everything.
    pub fn clear(&mut self) {
        self.n_pairs = 0;
        self.n_corr = 0;
    }

    /// Number of matched path pairs.
    pub fn num_pairs(&self) -> usize {
        self.n_pairs as usize
    }

    /// `true` when no pair is matched.
    pub fn is_empty(&self) -> bool {
        self.n_pairs == 0
    }

    /// Number of correspondences, all pairs together.
    pub fn num_correspondences(&self) -> usize {
        self.n_corr as usize
    }

    /// Pair `i` (in the order pairs were accepted).
    pub fn pair(&self, i: usize) -> Option<&MatchedPair> {
        self.pairs[..self.num_pairs()].get(i)
    }

    /// The matched pairs.
    pub fn pairs(&self) -> &[MatchedPair] {
        &self.pairs[..self.num_pairs()]
    }

    /// The correspondences of pair `i`, ordered along path A (empty out of range).
    pub fn correspondences(&self, i: usize) -> &[Correspondence] {
        match self.pair(i) {
            Some(p) => &self.corr[p.first as usize..(p.first + p.len) as usize],
            None => &[],
        }
    }

    /// Every correspondence, pairs one after the other.
    pub fn all(&self) -> &[Correspondence] {
        &self.corr[..self.num_correspondences()]
    }

    /// Removes pair `k` and its correspondences; the later pairs and their correspondences move
    /// down, in order, and so do the per-correspondence values `x3` kept beside them. Returns
    /// `false` (and changes nothing) when `k` is out of range.
    pub(crate) fn remove_pair(&mut self, k: usize, x3: &mut [[f32; 3]]) -> bool {
        let (np, nc) = (self.num_pairs(), self.num_correspondences());
        if k >= np {
            return false;
        }
        let (first, len) = (self.pairs[k].first as usize, self.pairs[k].len as usize);
        self.corr.copy_within(first + len..nc, first);
        x3.copy_within(first + len..nc, first);
        self.pairs.copy_within(k + 1..np, k);
        for p in &mut self.pairs[k..np - 1] {
            p.first -= len as u32;
        }
        self.n_pairs -= 1;
        self.n_corr -= len as u32;
        true
    }
}

/// What [`match_views`] did, for logs and evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct MatchStats {
    /// Tip pairs accepted as anchors.
    pub anchors: u32,
    /// Path pairs whose epipolar ranges overlap (evaluated at least once).
    pub candidate_pairs: u32,
    /// Alignments computed, all rounds together.
    pub pair_evaluations: u32,
    /// Assignment rounds run, all passes of the search together: at most
    /// [`MatchParams::max_rounds`] per pass, and [`MatchStats::passes_bound`] passes.
    pub rounds: u32,
    /// Matched path pairs.
    pub pairs: u32,
    /// Correspondences kept.
    pub correspondences: u32,
    /// Correspondences interpolated along B (ill-conditioned intersections).
    pub interpolated: u32,
    /// Correspondences dropped because their order along B went backwards.
    pub rejected_order: u32,
    /// Correspondences dropped by the re-projection check.
    pub rejected_reproj: u32,
    /// Pairs assigned after the first round but rejected for not attaching in 3D.
    pub rejected_unattached: u32,
    /// Paths of A with no correspondence.
    pub unmatched_paths_a: u32,
    /// Paths of B with no correspondence.
    pub unmatched_paths_b: u32,
    /// Mean epipolar distance of the kept correspondences, pixels.
    pub mean_epipolar_px: f32,
    /// Searches run (the confident seeds' and each seed hypothesis'); every other figure but
    /// `pair_evaluations` (all searches together) describes the search kept.
    pub hypotheses: u32,
    /// Pairs the orphan round ([`MatchParams::orphans`]) added to the search kept: its orphans
    /// and what grew from them.
    pub orphan_pairs: u32,
}

impl Default for MatchStats {
    fn default() -> Self {
        Self::ZERO
    }
}

impl MatchStats {
    /// All counts zero (also [`MatchStats::default`]).
    pub const ZERO: Self = Self {
        anchors: 0,
        candidate_pairs: 0,
        pair_evaluations: 0,
        rounds: 0,
        pairs: 0,
        correspondences: 0,
        interpolated: 0,
        rejected_order: 0,
        rejected_reproj: 0,
        rejected_unattached: 0,
        unmatched_paths_a: 0,
        unmatched_paths_b: 0,
        mean_epipolar_px: 0.0,
        hypotheses: 0,
        orphan_pairs: 0,
    };

    /// Most passes of rounds one search runs with `params`: the growth from the seeds, then
    /// per repetition of the overlap passes ([`MatchParams::overlap_passes`]) the overlap pass,
    /// its mirror and the rounds grown from them; each pass runs at most
    /// [`MatchParams::max_rounds`] rounds.
    pub const fn passes_bound(params: &MatchParams) -> usize {
        if params.reuse_overlaps {
            1 + 3 * params.overlap_passes
        } else {
            1
        }
    }
}

/// Scratch of [`match_views`] but for its two buffers of structured results
/// ([`MatchBuffers`]): plain data (every byte pattern is a valid value, so all-zero is too;
/// [`MatchScratch::new`] is `const`), which lets a controller short of memory place it in
/// memory that another stage lends while it is idle ([`crate::pipeline::CompactWorkspace`]
/// places it in the vesselness filter's images). Every search writes what it reads, so stale
/// content gives the same result. About 1.1 MB.
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct MatchScratch {
    // Ordered by alignment, so the layout has no padding on any target.
    pub(crate) view_a: prepare::ViewData,
    pub(crate) view_b: prepare::ViewData,
    pub(crate) assign: AssignmentWorkspace,
    pub(crate) align: align::AlignScratch,
    pub(crate) sc_a: ShapeContexts,
    pub(crate) sc_b: ShapeContexts,
    /// Cached pair cost (`f32::INFINITY` bits are never stored: invalid pairs keep `valid` false).
    pub(crate) pair_cost: [[f32; MAX_PATHS]; MAX_PATHS],
    /// Cached coverage of the A path of each pair (seed test).
    pub(crate) pair_cov_a: [[f32; MAX_PATHS]; MAX_PATHS],
    /// Cached coverage of the B path of each pair (overlap pass).
    pub(crate) pair_cov_b: [[f32; MAX_PATHS]; MAX_PATHS],
    /// Midpoint-triangulated world point of each kept correspondence (attachment test), mm.
    pub(crate) x3: [[f32; 3]; MAX_MATCHES],
    pub(crate) tmp_seg: [u32; MAX_PATH_POINTS],
    pub(crate) tmp_cond: [f32; MAX_PATH_POINTS],
    pub(crate) seed_count: u32,
    /// Starting pairs of the seed hypotheses, cheapest first.
    pub(crate) seed_pairs: [[u16; 2]; MAX_SEED_HYPOTHESES],
    /// Anchor partner of each end of each A path: `path_b · 2 + end_b + 1`, 0 for none.
    pub(crate) anchor_of_a: [[u16; 2]; MAX_PATHS],
    /// The other first pair of the last search without a confident seed (the cheapest of all,
    /// where the cheapest long pair started the tree); `[NO_PATH; 2]` for none.
    pub(crate) alt_start: [u16; 2],
    /// The last alignment of each pair (re-used while nothing it uses is claimed).
    pub(crate) pair_cache: [[PairCache; MAX_PATHS]; MAX_PATHS],
    pub(crate) pair_matched: [[u16; MAX_PATHS]; MAX_PATHS],
    /// Per point of B, the only path of A that its epipolar line meets (overlap pass).
    pub(crate) unique_a: [u16; MAX_PATH_POINTS],
    /// Per point of A, the only path of B that its epipolar line meets (mirror overlap pass).
    pub(crate) unique_b: [u16; MAX_PATH_POINTS],
    pub(crate) pair_valid: [[Flag; MAX_PATHS]; MAX_PATHS],
    /// Pairs set aside because they did not attach yet (re-allowed after new matches).
    pub(crate) pair_deferred: [[Flag; MAX_PATHS]; MAX_PATHS],
    pub(crate) pair_candidate: [[Flag; MAX_PATHS]; MAX_PATHS],
    /// Pairs of the round being evaluated whose alignment is computed (not recounted from the
    /// cache); cleared when the round's evaluation ends.
    pub(crate) pair_align: [[Flag; MAX_PATHS]; MAX_PATHS],
    pub(crate) dirty_a: [Flag; MAX_PATHS],
    pub(crate) dirty_b: [Flag; MAX_PATHS],
    /// Per kept pair: accepted by the overlap pass as a partial share (less than
    /// [`MatchParams::seed_min_coverage`] of its B path, by the evaluation that chose it).
    pub(crate) partial_share: [Flag; MAX_MATCHED_BRANCHES],
}

impl MatchScratch {
    /// An empty scratch (usable in a `static`).
    pub const fn new() -> Self {
        Self {
            view_a: prepare::ViewData::new(),
            view_b: prepare::ViewData::new(),
            assign: AssignmentWorkspace::new(),
            align: align::AlignScratch::new(),
            sc_a: ShapeContexts::new(),
            sc_b: ShapeContexts::new(),
            pair_cost: [[0.0; MAX_PATHS]; MAX_PATHS],
            pair_cov_a: [[0.0; MAX_PATHS]; MAX_PATHS],
            pair_cov_b: [[0.0; MAX_PATHS]; MAX_PATHS],
            x3: [[0.0; 3]; MAX_MATCHES],
            tmp_seg: [0; MAX_PATH_POINTS],
            tmp_cond: [0.0; MAX_PATH_POINTS],
            seed_count: 0,
            seed_pairs: [[0, 0]; MAX_SEED_HYPOTHESES],
            anchor_of_a: [[0; 2]; MAX_PATHS],
            alt_start: [NO_PATH; 2],
            pair_cache: [[PairCache::EMPTY; MAX_PATHS]; MAX_PATHS],
            pair_matched: [[0; MAX_PATHS]; MAX_PATHS],
            unique_a: [0; MAX_PATH_POINTS],
            unique_b: [0; MAX_PATH_POINTS],
            pair_valid: [[Flag::NO; MAX_PATHS]; MAX_PATHS],
            pair_deferred: [[Flag::NO; MAX_PATHS]; MAX_PATHS],
            pair_candidate: [[Flag::NO; MAX_PATHS]; MAX_PATHS],
            pair_align: [[Flag::NO; MAX_PATHS]; MAX_PATHS],
            dirty_a: [Flag::NO; MAX_PATHS],
            dirty_b: [Flag::NO; MAX_PATHS],
            partial_share: [Flag::NO; MAX_MATCHED_BRANCHES],
        }
    }
}

impl Default for MatchScratch {
    fn default() -> Self {
        Self::new()
    }
}

/// The two buffers of [`match_views`] that hold structured results: one pair's refined
/// correspondences before filtering, and the best search so far while another one runs.
/// All-zero is a valid value; [`MatchBuffers::new`] is `const`. About 170 KB.
#[derive(Clone)]
pub struct MatchBuffers {
    pub(crate) tmp: [Correspondence; MAX_PATH_POINTS],
    pub(crate) best: Matches,
    pub(crate) plan: SearchPlan,
}

impl MatchBuffers {
    /// Empty buffers (usable in a `static`).
    pub const fn new() -> Self {
        const C: Correspondence = Correspondence::ZERO;
        Self {
            tmp: [C; MAX_PATH_POINTS],
            best: Matches::new(),
            plan: SearchPlan::new(),
        }
    }
}

impl Default for MatchBuffers {
    fn default() -> Self {
        Self::new()
    }
}

/// Scratch of [`match_views`]: a [`MatchScratch`] and [`MatchBuffers`]. All-zero is a valid
/// value; [`MatchWorkspace::new`] is `const`. About 1.3 MB: place it in a `static` or allocate
/// it zeroed.
#[derive(Clone, Default)]
pub struct MatchWorkspace {
    /// The plain-data part.
    pub scratch: MatchScratch,
    /// The structured buffers.
    pub buffers: MatchBuffers,
}

impl MatchWorkspace {
    /// An empty workspace (usable in a `static`).
    pub const fn new() -> Self {
        Self {
            scratch: MatchScratch::new(),
            buffers: MatchBuffers::new(),
        }
    }
}

/// What the searches borrow: the scratch, and the correspondence buffer.
pub(crate) struct Ws<'a> {
    pub(crate) s: &'a mut MatchScratch,
    /// Scratch of one pair's refined correspondences before filtering.
    pub(crate) tmp: &'a mut [Correspondence; MAX_PATH_POINTS],
    /// The first round's alignments: recorded by the first search, reused by the others.
    pub(crate) first_round: FirstRound<'a>,
    /// A second core for the rounds' alignments, if any.
    pub(crate) fork: Option<Fork<'a>>,
    /// Set by the caller to stop the search at its next round ([`MatchError::Stopped`]).
    pub(crate) stop: Option<&'a AtomicBool>,
}

/// Runs two closures, at once where it can: the host's thread pool on its two cores
/// (`rayon::ThreadPool::join`). The matching's steps take one, with a [`Fork`], to share each
/// round's alignments of candidate pairs between two cores.
pub trait Join: Sync {
    /// Runs `a` and `b`, and returns when both have run.
    fn join(&self, a: &mut (dyn FnMut() + Send), b: &mut (dyn FnMut() + Send));
}

/// A second core for a search: the [`Join`] that reaches it and a scratch it aligns in. Each
/// round that computes at least [`MIN_FORK_ALIGNMENTS`] alignments computes every second one in
/// `scratch` (its alignment scratch and its pairs' costs are overwritten; its views are not
/// read), through `join`. The result is the same bits as on one core: each pair's alignment
/// depends only on what the round starts from.
pub struct Fork<'a> {
    /// Runs the two halves.
    pub join: &'a dyn Join,
    /// The second half's scratch (another core's matching scratch, between its searches).
    pub scratch: &'a mut MatchScratch,
}

/// Fewest alignments a round splits between two cores ([`Fork`]); a round with fewer aligns
/// them all on its own core. (Not tuned: at 4 each core gets at least two; an alignment takes
/// 5-9 µs on the host.)
pub const MIN_FORK_ALIGNMENTS: usize = 4;

/// Every pair's alignment, as the first round of a search leaves it in
/// [`MatchScratch::pair_cache`].
pub(crate) type PairCaches = [[PairCache; MAX_PATHS]; MAX_PATHS];

/// What a search does with the first round's alignments. The first round of every search of a
/// pair evaluates the same pairs from the same state (nothing claimed yet), so the later
/// searches start from the alignments the first one found and only recount them.
pub(crate) enum FirstRound<'a> {
    /// Neither recorded nor reused (the orphan round, the overlap passes).
    Ignore,
    /// The first search: its first round's alignments are copied here.
    Record(&'a mut PairCaches),
    /// A further search: its alignments start as these.
    Reuse(&'a PairCaches),
}

/// No path (a `u16` path index).
pub(crate) const NO_PATH: u16 = u16::MAX;

/// A cost no accepted pair reaches; stands for "no candidate" in the assignment matrices.
const FORBIDDEN: f64 = 1e6;

/// Matches the paths of view A to those of view B (see the module documentation).
///
/// `out` is cleared first. An empty `out` with `Ok` means that nothing matched (the stats say how
/// far it got); the pipeline turns that into an empty reconstruction with a reason.
///
/// # Errors
/// [`MatchError::BadParams`], [`MatchError::EmptyView`] when a path set is empty,
/// [`MatchError::Geometry`] when the calibration has no epipolar geometry,
/// [`MatchError::CapacityExceeded`] when more than [`MAX_MATCHED_BRANCHES`] pairs would be kept.
pub fn match_views(
    a: &PathSet,
    b: &PathSet,
    geom: &BiplaneGeometry,
    params: &MatchParams,
    ws: &mut MatchWorkspace,
    out: &mut Matches,
) -> Result<MatchStats, MatchError> {
    match_views_in(a, b, geom, params, &mut ws.scratch, &mut ws.buffers, out)
}

/// [`match_views`] with its scratch and buffers wherever the caller keeps them (the same
/// result for any content they hold before).
///
/// # Errors
/// As [`match_views`].
pub fn match_views_in(
    a: &PathSet,
    b: &PathSet,
    geom: &BiplaneGeometry,
    params: &MatchParams,
    scratch: &mut MatchScratch,
    buffers: &mut MatchBuffers,
    out: &mut Matches,
) -> Result<MatchStats, MatchError> {
    out.clear();
    let epi = searches::epipolar(a, b, geom, params)?;
    let MatchBuffers { tmp, best, plan } = buffers;
    searches::first_search(a, b, &epi, params, scratch, tmp, plan, out, None)?;
    let mut choice = SearchChoice::new(plan, out);
    // Where the kept search is: `out`, or `best` while a trial fills `out`.
    let mut kept_in_out = true;
    for k in 0..plan.len() {
        let kept = if kept_in_out { &*out } else { &*best };
        if !choice.wants(plan, k, kept) {
            continue;
        }
        if kept_in_out {
            best.copy_from(out);
        }
        let stats = searches::start_search(a, b, &epi, params, plan, k, scratch, tmp, out, None)?;
        kept_in_out = choice.offer(k, out, stats, params);
    }
    if !kept_in_out {
        out.copy_from(best);
    }
    // `scratch` holds the last search's 3D points: the kept one's only where it is in `out`.
    searches::finish_searches(
        a,
        b,
        &epi,
        params,
        plan,
        &choice,
        kept_in_out,
        scratch,
        tmp,
        out,
        None,
    )
}

fn finish_stats(a: &PathSet, b: &PathSet, out: &Matches, stats: &mut MatchStats) {
    let mut seen_a = [false; MAX_PATHS];
    let mut seen_b = [false; MAX_PATHS];
    for p in out.pairs() {
        if p.len > 0 {
            seen_a[usize::from(p.path_a)] = true;
            seen_b[usize::from(p.path_b)] = true;
        }
    }
    stats.unmatched_paths_a = seen_a[..a.num_paths()].iter().filter(|s| !**s).count() as u32;
    stats.unmatched_paths_b = seen_b[..b.num_paths()].iter().filter(|s| !**s).count() as u32;
    stats.pairs = out.num_pairs() as u32;
    stats.correspondences = out.num_correspondences() as u32;
    let n = out.num_correspondences();
    if n > 0 {
        let s: f64 = out.all().iter().map(|c| f64::from(c.epipolar_px)).sum();
        stats.mean_epipolar_px = (s / n as f64) as f32;
    }
}

/// `true` for a path end that is a free vessel tip.
fn is_tip(kind: NodeKind) -> bool {
    kind == NodeKind::Endpoint
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Three pairs of 2, 3 and 1 correspondences; each correspondence's `index_a` and `x3` hold
    /// its pair and position, so moves show.
    fn three_pairs(x3: &mut [[f32; 3]]) -> Box<Matches> {
        let mut m = Box::new(Matches::new());
        let mut n = 0;
        for (k, len) in [2u32, 3, 1].into_iter().enumerate() {
            m.pairs[k] = MatchedPair {
                path_a: k as u16,
                path_b: 10 + k as u16,
                first: n,
                len,
                ..MatchedPair::default()
            };
            for q in 0..len {
                m.corr[n as usize] = Correspondence {
                    index_a: 100 * k as u32 + q,
                    ..Correspondence::ZERO
                };
                x3[n as usize] = [k as f32, q as f32, 0.0];
                n += 1;
            }
        }
        m.n_pairs = 3;
        m.n_corr = n;
        m
    }

    #[test]
    fn a_non_finite_orphan_cost_or_hypothesis_margin_is_refused() {
        assert!(MatchParams::default().valid());
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let p = MatchParams {
                orphan_max_cost: bad,
                ..MatchParams::default()
            };
            assert!(!p.valid(), "orphan_max_cost {bad}");
            let p = MatchParams {
                hypothesis_margin: bad,
                ..MatchParams::default()
            };
            assert!(!p.valid(), "hypothesis_margin {bad}");
        }
    }

    #[test]
    fn removing_a_pair_moves_the_later_ones_down_with_their_points() {
        let mut x3 = [[0.0f32; 3]; 8];
        let mut m = three_pairs(&mut x3);
        assert!(m.remove_pair(1, &mut x3));
        assert_eq!(m.num_pairs(), 2);
        assert_eq!(m.num_correspondences(), 3);
        assert_eq!(m.pairs()[1].path_a, 2);
        assert_eq!(m.pairs()[1].first, 2);
        let idx: Vec<u32> = m.all().iter().map(|c| c.index_a).collect();
        assert_eq!(idx, [0, 1, 200]);
        assert_eq!(m.correspondences(1)[0].index_a, 200);
        assert_eq!(
            &x3[..3],
            &[[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [2.0, 0.0, 0.0]]
        );
        // The last pair, then out of range.
        assert!(m.remove_pair(1, &mut x3));
        assert_eq!(m.num_correspondences(), 2);
        assert!(!m.remove_pair(1, &mut x3));
        assert_eq!(m.num_pairs(), 1);
    }
}

//! The biplane reconstruction pipeline: two synchronised frames and a calibration in, a 3D
//! centerline out, with all scratch in a caller-owned [`ReconstructorWorkspace`].
//!
//! The stages, in order:
//! 1. [`crate::equalize`]: midway equalisation of the pair (both views, one call);
//! 2. per view, independent of the other view ([`BiplaneReconstructor::run_view`], so a host
//!    can run the two views on two cores): [`crate::enhance`] (inversion and de-haze),
//!    segmentation through a [`Segmenter`], [`crate::skeleton`] (thinning and pruning),
//!    [`crate::graph`] (the skeleton graph and its paths), [`crate::refine`] (sub-pixel paths);
//! 3. [`crate::matching`]: correspondences between the two views' paths;
//! 4. [`crate::reconstruct`]: triangulation into ordered, resampled 3D branches.
//!
//! Every stage is timed with the caller's [`Clock`]; [`StageTimings`] holds the figures.

use crate::clock::Clock;
use crate::enhance::{enhance_in, EnhanceError, EnhanceParams};
use crate::equalize::{EqualizeError, EqualizeWorkspace, MidwayParams, MidwayState};
use crate::geometry::BiplaneGeometry;
use crate::graph::{build_in, CrossingParams, GraphError, SkeletonGraph};
use crate::image::{Image, ImageF32, Mask};
use crate::matching::{
    match_views_in, MatchBuffers, MatchError, MatchParams, MatchScratch, MatchStats,
    MatchWorkspace, Matches,
};
use crate::paths::{PathError, PathSet};
use crate::reconstruct::{
    reconstruct, ReconStats, ReconstructError, ReconstructParams, Reconstruction,
};
use crate::refine::{measure_widths, refine_paths, RefineParams, RefineWorkspace};
use crate::segment::{
    field_of_view_outside, FovParams, SegmentError, Segmenter, VesselnessParams,
    VesselnessSegmenter, VesselnessWorkspace,
};
use crate::skeleton::{skeletonize_in, SkeletonError, SkeletonParams, SkeletonScratch};
use core::fmt;

/// Which plane of the biplane system.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum View {
    /// Plane A (first view of the calibration file).
    A,
    /// Plane B (second view).
    B,
}

impl fmt::Display for View {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::A => "A",
            Self::B => "B",
        })
    }
}

/// Why a reconstruction failed, and in which stage (and view).
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum PipelineError {
    /// Midway equalisation of the pair failed (for example an empty or constant frame).
    Equalize(EqualizeError),
    /// Enhancement of one view failed.
    Enhance(View, EnhanceError),
    /// Segmentation of one view failed.
    Segment(View, SegmentError),
    /// Thinning or pruning of one view failed.
    Skeleton(View, SkeletonError),
    /// The skeleton graph of one view could not be built.
    Graph(View, GraphError),
    /// The paths of one view exceeded their capacity.
    Paths(View, PathError),
    /// Matching between the views failed.
    Matching(MatchError),
    /// Triangulation of the matches failed.
    Reconstruct(ReconstructError),
    /// The memory a workspace lends a stage does not hold that stage's scratch. The compact
    /// workspace's lent memory is checked at compile time, so it does not occur there.
    Workspace,
}

impl fmt::Display for PipelineError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Equalize(e) => write!(f, "equalisation: {e}"),
            Self::Enhance(v, e) => write!(f, "view {v}: enhancement: {e}"),
            Self::Segment(v, e) => write!(f, "view {v}: segmentation: {e}"),
            Self::Skeleton(v, e) => write!(f, "view {v}: skeleton: {e}"),
            Self::Graph(v, e) => write!(f, "view {v}: skeleton graph: {e}"),
            Self::Paths(v, e) => write!(f, "view {v}: paths: {e}"),
            Self::Matching(e) => write!(f, "matching: {e}"),
            Self::Reconstruct(e) => write!(f, "triangulation: {e}"),
            Self::Workspace => write!(f, "workspace: lent memory too small for a stage's scratch"),
        }
    }
}

impl core::error::Error for PipelineError {}

/// All parameters of the pipeline, each stage's with its documented defaults.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ReconstructorParams {
    /// Midway equalisation (its `window` applies across the frames of a sequence).
    pub midway: MidwayParams,
    /// Inversion and de-haze.
    pub enhance: EnhanceParams,
    /// Model-free vesselness segmentation.
    pub vesselness: VesselnessParams,
    /// Detection of a circular field of view's dark surround (collimation), kept out of the
    /// segmentation.
    pub fov: FovParams,
    /// Thinning, pruning and small-component removal.
    pub skeleton: SkeletonParams,
    /// Paths continued through vessel crossings (one path per vessel, not per graph edge).
    pub crossings: CrossingParams,
    /// Sub-pixel refinement of the paths.
    pub refine: RefineParams,
    /// Matching between the views.
    pub matching: MatchParams,
    /// Triangulation, smoothing and resampling.
    pub reconstruct: ReconstructParams,
}

/// Microseconds spent in each stage of one view.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ViewTimings {
    /// Inversion and de-haze.
    pub enhance_us: u64,
    /// Segmentation.
    pub segment_us: u64,
    /// Thinning and pruning.
    pub skeleton_us: u64,
    /// Skeleton graph and paths.
    pub graph_us: u64,
    /// Sub-pixel refinement.
    pub refine_us: u64,
}

impl ViewTimings {
    /// Sum of the view's stages.
    pub fn total_us(&self) -> u64 {
        self.enhance_us + self.segment_us + self.skeleton_us + self.graph_us + self.refine_us
    }
}

/// Microseconds spent in each stage of one reconstruction, read from the caller's clock.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct StageTimings {
    /// Midway equalisation of the pair.
    pub equalize_us: u64,
    /// The per-view stages of views A and B.
    pub views: [ViewTimings; 2],
    /// Matching.
    pub matching_us: u64,
    /// Triangulation, smoothing and resampling.
    pub reconstruct_us: u64,
    /// From the first stage's start to the last stage's end.
    pub total_us: u64,
}

impl StageTimings {
    /// Sum of every stage, both views included: what one core spends, whether or not the views
    /// ran in parallel.
    pub fn stages_sum_us(&self) -> u64 {
        self.equalize_us
            + self.views[0].total_us()
            + self.views[1].total_us()
            + self.matching_us
            + self.reconstruct_us
    }
}

/// What one view's chain produced, for overlays and diagnostics.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ViewSummary {
    /// Vessel pixels of the mask.
    pub mask_pixels: usize,
    /// Skeleton pixels after pruning.
    pub skeleton_pixels: usize,
    /// Paths (skeleton graph edges).
    pub paths: usize,
    /// Points on the paths.
    pub path_points: usize,
}

/// Scratch and intermediate results of one view. All-zero is a valid state; a host allocates it
/// once with `vesselnav_drivers::heap::boxed_zeroed`, a controller places it in a `static`.
pub struct ViewWorkspace<const W: usize, const H: usize> {
    /// The equalised frame in `[0, 1]`, vessels dark.
    pub equalized: ImageF32<W, H>,
    /// The enhanced frame, vessels bright.
    pub enhanced: ImageF32<W, H>,
    /// The vessel mask.
    pub mask: Mask<W, H>,
    /// The pruned skeleton.
    pub skeleton: Mask<W, H>,
    /// The skeleton graph.
    pub graph: SkeletonGraph,
    /// The graph's paths, on integer pixels.
    pub raw_paths: PathSet,
    /// The refined paths that matching consumes.
    pub paths: PathSet,
    /// Also the enhancement's scratch before the segmentation
    /// ([`VesselnessWorkspace::enhance_scratch`]) and, after the segmentation, three of the skeleton's four scratch images
    /// ([`VesselnessWorkspace::skeleton_scratch`]).
    vesselness_ws: VesselnessWorkspace<W, H>,
    /// The fourth: the marks of the skeleton and then of its graph.
    skeleton_mark: Image<u8, W, H>,
    refine_ws: RefineWorkspace,
}

impl<const W: usize, const H: usize> ViewWorkspace<W, H> {
    /// The vesselness segmenter's workspace of the last run (its response, thresholds, peak and
    /// field of view), for diagnostics and overlays.
    pub fn vesselness(&self) -> &VesselnessWorkspace<W, H> {
        &self.vesselness_ws
    }
}

/// Scratch of the whole pipeline: the two views' workspaces, the equaliser's and the matcher's.
pub struct ReconstructorWorkspace<const W: usize, const H: usize> {
    /// Views A and B.
    pub views: [ViewWorkspace<W, H>; 2],
    /// The correspondences of the last run.
    pub matches: Matches,
    /// What matching did in the last run.
    pub match_stats: MatchStats,
    /// What triangulation did in the last run.
    pub recon_stats: ReconStats,
    midway: MidwayState,
    equalize_ws: EqualizeWorkspace,
    match_ws: MatchWorkspace,
}

/// Scratch of the whole pipeline for a controller short of memory: one view's workspace that
/// both views use in turn (A, then B), and a copy of view A's paths for the matching, so one view
/// workspace less than a [`ReconstructorWorkspace`] (see `docs/memory.md`), for views that run
/// one after the other on one core. The matching's [`MatchScratch`] has no memory of its own
/// here: it lives in the view's vesselness filter images, idle once view B's chain is done
/// (which needs `5 · W · H · 4` bytes to hold it: 256 × 256 and larger; a smaller size does not
/// compile). [`BiplaneReconstructor::reconstruct_compact`] gives the same result as
/// [`BiplaneReconstructor::reconstruct`]. All-zero is a valid state.
pub struct CompactWorkspace<const W: usize, const H: usize> {
    /// The view being processed; after a reconstruction, view B's.
    pub view: ViewWorkspace<W, H>,
    /// View A's refined paths, kept while view B runs.
    pub paths_a: PathSet,
    /// The correspondences of the last run.
    pub matches: Matches,
    /// What matching did in the last run.
    pub match_stats: MatchStats,
    /// What triangulation did in the last run.
    pub recon_stats: ReconStats,
    midway: MidwayState,
    equalize_ws: EqualizeWorkspace,
    match_buffers: MatchBuffers,
}

/// The matching of a pair's paths as [`match_views_in`] does it (its arguments, its result):
/// what [`BiplaneReconstructor::match_and_triangulate_with`] takes, so that a caller can run
/// the steps of [`crate::matching::first_search_in`] on more cores.
pub trait PairMatcher:
    FnOnce(
    &PathSet,
    &PathSet,
    &BiplaneGeometry,
    &MatchParams,
    &mut MatchScratch,
    &mut MatchBuffers,
    &mut Matches,
) -> Result<MatchStats, MatchError>
{
}

impl<F> PairMatcher for F where
    F: FnOnce(
        &PathSet,
        &PathSet,
        &BiplaneGeometry,
        &MatchParams,
        &mut MatchScratch,
        &mut MatchBuffers,
        &mut Matches,
    ) -> Result<MatchStats, MatchError>
{
}

/// The biplane reconstructor: holds the parameters; all memory is in the workspace.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BiplaneReconstructor {
    /// The parameters of every stage.
    pub params: ReconstructorParams,
}

impl BiplaneReconstructor {
    /// A reconstructor with the given parameters.
    pub const fn new(params: ReconstructorParams) -> Self {
        Self { params }
    }

    /// Stage 1: midway equalisation of the pair into the views' `equalized` images, onto the
    /// running target of the sequence kept in the workspace (a fresh workspace, or one after
    /// [`Self::reset_sequence`], equalises the pair alone).
    pub fn equalize<const W: usize, const H: usize>(
        &self,
        a: &Image<u16, W, H>,
        b: &Image<u16, W, H>,
        ws: &mut ReconstructorWorkspace<W, H>,
    ) -> Result<(), PipelineError> {
        let [va, vb] = &mut ws.views;
        ws.midway.params = self.params.midway;
        ws.midway
            .equalize_pair(
                a,
                b,
                &mut va.equalized,
                &mut vb.equalized,
                &mut ws.equalize_ws,
            )
            .map_err(PipelineError::Equalize)
    }

    /// Starts a new sequence: the next pair is equalised on its own.
    pub fn reset_sequence<const W: usize, const H: usize>(
        &self,
        ws: &mut ReconstructorWorkspace<W, H>,
    ) {
        ws.midway.reset();
    }

    /// Stage 2 for one view, on its `equalized` image, with the model-free segmenter. Views are
    /// independent: a host may run A and B on two threads.
    pub fn run_view<const W: usize, const H: usize, C: Clock>(
        &self,
        view: View,
        vw: &mut ViewWorkspace<W, H>,
        clock: &C,
    ) -> Result<(ViewTimings, ViewSummary), PipelineError> {
        // The surround of a circular field of view, found on the equalised frame, in scratch
        // that the segmentation overwrites afterwards.
        let (dark, scratch, mut comps, outside) = vw.vesselness_ws.fov_scratch();
        field_of_view_outside(
            &vw.equalized,
            &self.params.fov,
            dark,
            scratch,
            &mut comps,
            outside,
        );
        let enhance_us = Self::enhance_view(&self.params, view, vw, clock)?;
        Self::segment_and_finish(&self.params, view, vw, clock, enhance_us, |parts, ws| {
            let mut seg = VesselnessSegmenter {
                params: self.params.vesselness,
                ws,
            };
            Self::segment_view(view, parts, &mut seg, clock)
        })
    }

    /// Inversion and de-haze of the view's `equalized` image into `enhanced`, in scratch that the
    /// segmentation overwrites afterwards; returns the microseconds spent.
    fn enhance_view<const W: usize, const H: usize, C: Clock>(
        params: &ReconstructorParams,
        view: View,
        vw: &mut ViewWorkspace<W, H>,
        clock: &C,
    ) -> Result<u64, PipelineError> {
        let t0 = clock.now_us();
        let scratch = vw.vesselness_ws.enhance_scratch();
        enhance_in(&vw.equalized, &mut vw.enhanced, &params.enhance, scratch)
            .map_err(|e| PipelineError::Enhance(view, e))?;
        Ok(clock.now_us().saturating_sub(t0))
    }

    /// Stage 2 for one view with any [`Segmenter`] (for example a network).
    pub fn run_view_with_segmenter<const W: usize, const H: usize, C: Clock, S: Segmenter<W, H>>(
        &self,
        view: View,
        vw: &mut ViewWorkspace<W, H>,
        segmenter: &mut S,
        clock: &C,
    ) -> Result<(ViewTimings, ViewSummary), PipelineError> {
        let enhance_us = Self::enhance_view(&self.params, view, vw, clock)?;
        Self::segment_and_finish(&self.params, view, vw, clock, enhance_us, |parts, _| {
            Self::segment_view(view, parts, segmenter, clock)
        })
    }

    /// The segmentation (`segment`, given the view's parts and the vesselness workspace, which
    /// it may use as its own; returns its microseconds), then the stages after it in the
    /// skeleton scratch that the vesselness workspace lends once the segmentation is done.
    fn segment_and_finish<const W: usize, const H: usize, C: Clock>(
        params: &ReconstructorParams,
        view: View,
        vw: &mut ViewWorkspace<W, H>,
        clock: &C,
        enhance_us: u64,
        segment: impl FnOnce(
            &mut ViewParts<'_, W, H>,
            &mut VesselnessWorkspace<W, H>,
        ) -> Result<u64, PipelineError>,
    ) -> Result<(ViewTimings, ViewSummary), PipelineError> {
        let (mut parts, vesselness_ws, mark) = split(vw);
        let segment_us = segment(&mut parts, vesselness_ws)?;
        let mut scratch = vesselness_ws.skeleton_scratch(mark);
        Self::finish_view(
            params,
            view,
            &mut parts,
            &mut scratch,
            clock,
            [enhance_us, segment_us],
        )
    }

    /// The segmentation of a view's `enhanced` image into its mask; returns the microseconds
    /// spent.
    fn segment_view<const W: usize, const H: usize, C: Clock, S: Segmenter<W, H>>(
        view: View,
        vw: &mut ViewParts<'_, W, H>,
        segmenter: &mut S,
        clock: &C,
    ) -> Result<u64, PipelineError> {
        let t0 = clock.now_us();
        segmenter
            .segment(vw.enhanced, vw.mask)
            .map_err(|e| PipelineError::Segment(view, e))?;
        Ok(clock.now_us().saturating_sub(t0))
    }

    /// The stages after the segmentation: skeleton, graph, paths, refinement and widths, in
    /// `scratch` lent by the segmentation's workspace. `us`: the enhancement's and the
    /// segmentation's microseconds.
    fn finish_view<const W: usize, const H: usize, C: Clock>(
        params: &ReconstructorParams,
        view: View,
        vw: &mut ViewParts<'_, W, H>,
        scratch: &mut SkeletonScratch<'_, W, H>,
        clock: &C,
        us: [u64; 2],
    ) -> Result<(ViewTimings, ViewSummary), PipelineError> {
        let mut t = ViewTimings::default();
        let t2 = clock.now_us();
        skeletonize_in(vw.mask, vw.skeleton, &params.skeleton, scratch)
            .map_err(|e| PipelineError::Skeleton(view, e))?;
        let t3 = clock.now_us();
        build_in(vw.skeleton, vw.graph, scratch).map_err(|e| PipelineError::Graph(view, e))?;
        vw.graph
            .to_paths_through_crossings(&params.crossings, vw.raw_paths)
            .map_err(|e| PipelineError::Paths(view, e))?;
        let t4 = clock.now_us();
        refine_paths(
            vw.raw_paths,
            vw.enhanced,
            Some(&*vw.mask),
            &params.refine,
            vw.refine_ws,
            vw.paths,
        )
        .map_err(|e| PipelineError::Paths(view, e))?;
        // Vessels leaving the image end at its border: cuts, not tips to anchor on.
        vw.paths
            .cut_ends_at_border(W, H, params.matching.tip_border_px);
        measure_widths(vw.paths, vw.mask);
        let t5 = clock.now_us();
        t.enhance_us = us[0];
        t.segment_us = us[1];
        t.skeleton_us = t3.saturating_sub(t2);
        t.graph_us = t4.saturating_sub(t3);
        t.refine_us = t5.saturating_sub(t4);
        let summary = ViewSummary {
            mask_pixels: vw.mask.count(),
            skeleton_pixels: vw.skeleton.count(),
            paths: vw.paths.num_paths(),
            path_points: vw.paths.num_points(),
        };
        Ok((t, summary))
    }

    /// Stages 3 and 4: matching of the two views' paths and triangulation into `out`.
    pub fn match_and_triangulate<const W: usize, const H: usize, C: Clock>(
        &self,
        geometry: &BiplaneGeometry,
        ws: &mut ReconstructorWorkspace<W, H>,
        clock: &C,
        out: &mut Reconstruction,
        timings: &mut StageTimings,
    ) -> Result<(), PipelineError> {
        self.match_and_triangulate_with(geometry, ws, clock, out, timings, match_views_in)
    }

    /// [`Self::match_and_triangulate`] with the matching done by `matcher`, called as
    /// [`match_views_in`] is (the same arguments, in the workspace's matching scratch): a
    /// caller with more cores runs the searches side by side with the steps of
    /// [`crate::matching::first_search_in`] and gives the same matches.
    pub fn match_and_triangulate_with<const W: usize, const H: usize, C: Clock, M: PairMatcher>(
        &self,
        geometry: &BiplaneGeometry,
        ws: &mut ReconstructorWorkspace<W, H>,
        clock: &C,
        out: &mut Reconstruction,
        timings: &mut StageTimings,
        matcher: M,
    ) -> Result<(), PipelineError> {
        let [va, vb] = &ws.views;
        let mut pair = PairParts {
            matches: &mut ws.matches,
            match_stats: &mut ws.match_stats,
            recon_stats: &mut ws.recon_stats,
            scratch: &mut ws.match_ws.scratch,
            buffers: &mut ws.match_ws.buffers,
        };
        self.match_paths(
            &va.paths, &vb.paths, geometry, &mut pair, clock, out, timings, matcher,
        )
    }

    #[allow(clippy::too_many_arguments)]
    fn match_paths<C: Clock, M: PairMatcher>(
        &self,
        pa: &PathSet,
        pb: &PathSet,
        geometry: &BiplaneGeometry,
        ws: &mut PairParts<'_>,
        clock: &C,
        out: &mut Reconstruction,
        timings: &mut StageTimings,
        matcher: M,
    ) -> Result<(), PipelineError> {
        let t0 = clock.now_us();
        *ws.match_stats = MatchStats::default();
        *ws.recon_stats = ReconStats::default();
        *ws.match_stats = matcher(
            pa,
            pb,
            geometry,
            &self.params.matching,
            ws.scratch,
            ws.buffers,
            ws.matches,
        )
        .map_err(PipelineError::Matching)?;
        let t1 = clock.now_us();
        *ws.recon_stats = reconstruct(pa, pb, ws.matches, geometry, &self.params.reconstruct, out)
            .map_err(PipelineError::Reconstruct)?;
        let t2 = clock.now_us();
        timings.matching_us = t1.saturating_sub(t0);
        timings.reconstruct_us = t2.saturating_sub(t1);
        Ok(())
    }

    /// The whole pipeline on one core: frames `a` and `b` (16-bit, vessels dark, already at the
    /// pipeline size) and their calibration in, the 3D centerline in `out`.
    pub fn reconstruct<const W: usize, const H: usize, C: Clock>(
        &self,
        a: &Image<u16, W, H>,
        b: &Image<u16, W, H>,
        geometry: &BiplaneGeometry,
        ws: &mut ReconstructorWorkspace<W, H>,
        clock: &C,
        out: &mut Reconstruction,
    ) -> Result<StageTimings, PipelineError> {
        let mut timings = StageTimings::default();
        let start = clock.now_us();
        self.equalize(a, b, ws)?;
        timings.equalize_us = clock.now_us().saturating_sub(start);
        let [va, vb] = &mut ws.views;
        timings.views[0] = self.run_view(View::A, va, clock)?.0;
        timings.views[1] = self.run_view(View::B, vb, clock)?.0;
        self.match_and_triangulate(geometry, ws, clock, out, &mut timings)?;
        timings.total_us = clock.now_us().saturating_sub(start);
        Ok(timings)
    }

    /// The whole pipeline on one core in a [`CompactWorkspace`]: view A's chain, then view B's
    /// in the same memory, then matching and triangulation. The same result as
    /// [`Self::reconstruct`] (the same stages on the same data), in one view workspace less.
    pub fn reconstruct_compact<const W: usize, const H: usize, C: Clock>(
        &self,
        a: &Image<u16, W, H>,
        b: &Image<u16, W, H>,
        geometry: &BiplaneGeometry,
        ws: &mut CompactWorkspace<W, H>,
        clock: &C,
        out: &mut Reconstruction,
    ) -> Result<StageTimings, PipelineError> {
        let mut timings = StageTimings::default();
        let start = clock.now_us();
        ws.midway.params = self.params.midway;
        ws.midway
            .prepare_pair(a, b, &mut ws.equalize_ws)
            .map_err(PipelineError::Equalize)?;
        let mut equalize_us = 0;
        for (k, (view, frame)) in [(View::A, a), (View::B, b)].into_iter().enumerate() {
            let t0 = clock.now_us();
            ws.midway
                .equalize_view(view, frame, &mut ws.view.equalized, &mut ws.equalize_ws);
            equalize_us += clock.now_us().saturating_sub(t0);
            timings.views[k] = self.run_view(view, &mut ws.view, clock)?.0;
            if view == View::A {
                ws.paths_a.copy_from(&ws.view.paths);
            }
        }
        timings.equalize_us = equalize_us;
        const {
            assert!(
                5 * W * H * 4 >= size_of::<MatchScratch>() && align_of::<MatchScratch>() <= 8,
                "a compact workspace needs 5·W·H·4 bytes of filter images for the matching scratch"
            );
        }
        // The filter's images hold view B's last scale; the matching writes everything it
        // reads (`stale_scratch_gives_the_same_matches`), so they need no clearing.
        let lent = &mut ws.view.vesselness_ws.lend_filter_images()[..size_of::<MatchScratch>()];
        let scratch: &mut MatchScratch =
            bytemuck::try_from_bytes_mut(lent).map_err(|_| PipelineError::Workspace)?;
        let mut pair = PairParts {
            matches: &mut ws.matches,
            match_stats: &mut ws.match_stats,
            recon_stats: &mut ws.recon_stats,
            scratch,
            buffers: &mut ws.match_buffers,
        };
        self.match_paths(
            &ws.paths_a,
            &ws.view.paths,
            geometry,
            &mut pair,
            clock,
            out,
            &mut timings,
            match_views_in,
        )?;
        timings.total_us = clock.now_us().saturating_sub(start);
        Ok(timings)
    }

    /// Starts a new sequence in a [`CompactWorkspace`]: the next pair is equalised on its own.
    pub fn reset_sequence_compact<const W: usize, const H: usize>(
        &self,
        ws: &mut CompactWorkspace<W, H>,
    ) {
        ws.midway.reset();
    }
}

/// The pair's part of a workspace: what matching and triangulation write.
struct PairParts<'a> {
    matches: &'a mut Matches,
    match_stats: &'a mut MatchStats,
    recon_stats: &'a mut ReconStats,
    scratch: &'a mut MatchScratch,
    buffers: &'a mut MatchBuffers,
}

/// Disjoint borrows of a view's fields, so the segmenter can borrow its own workspace.
struct ViewParts<'a, const W: usize, const H: usize> {
    enhanced: &'a mut ImageF32<W, H>,
    mask: &'a mut Mask<W, H>,
    skeleton: &'a mut Mask<W, H>,
    graph: &'a mut SkeletonGraph,
    raw_paths: &'a mut PathSet,
    paths: &'a mut PathSet,
    refine_ws: &'a mut RefineWorkspace,
}

/// Splits a view workspace into the pipeline's parts, the vesselness segmenter's scratch and the
/// skeleton's marks.
fn split<const W: usize, const H: usize>(
    vw: &mut ViewWorkspace<W, H>,
) -> (
    ViewParts<'_, W, H>,
    &mut VesselnessWorkspace<W, H>,
    &mut Image<u8, W, H>,
) {
    let ViewWorkspace {
        enhanced,
        mask,
        skeleton,
        graph,
        raw_paths,
        paths,
        vesselness_ws,
        skeleton_mark,
        refine_ws,
        ..
    } = vw;
    (
        ViewParts {
            enhanced,
            mask,
            skeleton,
            graph,
            raw_paths,
            paths,
            refine_ws,
        },
        vesselness_ws,
        skeleton_mark,
    )
}

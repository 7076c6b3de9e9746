//! Vessel segmentation of an enhanced view behind the [`Segmenter`] trait.
//!
//! [`VesselnessSegmenter`] is the model-free path: Frangi vesselness at scales from the expected
//! vessel widths ([`crate::vesselness`], `c` relative to the view's median Hessian strength), multi-level Otsu on the response inside the field of
//! view, hysteresis between the lowest and highest Otsu threshold, and removal of components
//! below a size. A network segmenter implements the same trait.
//!
//! The field of view: X-ray detectors often show a circular field of view with a dark surround.
//! [`field_of_view_outside`] finds that surround on the (equalised, vessels dark) view; the
//! caller stores it in [`VesselnessWorkspace::outside_fov`]. All-false (the zeroed workspace)
//! means the whole image is inside.

use crate::components::{
    connected_to_border, connected_to_seeds, remove_small_or_compact, ComponentsIn,
    ComponentsScratch,
};
use crate::enhance::EnhanceScratch;
use crate::guided::GuidedScratch;
use crate::image::{Image, ImageF32, Mask};
use crate::segment_edges::{dilate, grow_to_half_maximum, EdgeParams, EdgeScratch};
use crate::skeleton::SkeletonScratch;
use crate::threshold::MAX_OTSU_CLASSES;
use crate::threshold::{hysteresis_in, multi_otsu, Histogram, ThresholdError};
use crate::vesselness::{frangi_masked, FrangiParams, HessianWorkspace, VesselnessError};
use core::fmt;

/// Errors of segmentation.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum SegmentError {
    /// The vesselness filter refused its parameters or input.
    Vesselness(VesselnessError),
    /// A segmentation parameter is out of range.
    BadParams,
    /// The input has a NaN or infinite pixel.
    NonFinite,
    /// The field of view is empty (the whole view is surround).
    EmptyFieldOfView,
    /// The segmenter's inference backend failed on this view.
    Backend,
}

impl fmt::Display for SegmentError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Vesselness(e) => write!(f, "vesselness: {e}"),
            Self::BadParams => f.write_str("segmentation parameter out of range"),
            Self::NonFinite => f.write_str("input has a NaN or infinite pixel"),
            Self::EmptyFieldOfView => f.write_str("the field of view is empty"),
            Self::Backend => f.write_str("the segmenter's inference backend failed"),
        }
    }
}

impl core::error::Error for SegmentError {}

impl From<VesselnessError> for SegmentError {
    fn from(e: VesselnessError) -> Self {
        Self::Vesselness(e)
    }
}

/// A vessel segmenter of enhanced views (vessels bright).
pub trait Segmenter<const W: usize, const H: usize> {
    /// Writes the vessel mask of `enhanced` into `mask`. A view without vessels gives an empty
    /// mask (`Ok`); bad input gives an `Err`, never a panic.
    fn segment(
        &mut self,
        enhanced: &ImageF32<W, H>,
        mask: &mut Mask<W, H>,
    ) -> Result<(), SegmentError>;
}

/// The segmenter's relative `c` ([`FrangiParams::c_relative`]): each scale's `c` is 8 times the
/// view's median Hessian strength at that scale, at least [`DEFAULT_C_MIN`]. Against the fixed
/// `c` 0.1 it raises the mean Dice of the 40 real angiograms and of the simulated phantom and
/// coronary views and leaves the thin ones level (measured with `vesselnav eval-seg`).
pub const DEFAULT_C_RELATIVE: f32 = 8.0;
/// The segmenter's lower bound of the relative `c` ([`FrangiParams::c_min`]): 0.07, 0.7 of the
/// fixed `c`. Without it the noisiest simulated views (the thin kind's dark, high-attenuation
/// regions) lose Dice; at 0.1 the real angiograms gain less.
pub const DEFAULT_C_MIN: f32 = 0.07;
/// The segmenter's local noise window ([`FrangiParams::noise_radius`]): 48 px, a `97²` window
/// (the scale of the de-haze's transmission map). Measured with `vesselnav eval-seg` on the
/// 40 real angiograms and 20 simulated views of each kind (seeds 11-20), against the gain off:
/// real 0.681 (0.682), phantom 0.948 (0.952), coronary 0.797 (0.798), thin 0.390 (0.343); and the
/// first 80 pairs of a simulated coronary recording all reconstruct (36 did without it: the
/// amplified noise of a dense region overflowed a view's path set). Radii 16-32 cost the real
/// angiograms 0.015.
pub const DEFAULT_NOISE_RADIUS: usize = 48;

/// Parameters of [`VesselnessSegmenter`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct VesselnessParams {
    /// The vesselness filter (scales from the expected widths). Default: [`FrangiParams::new`]
    /// with `c_relative` [`DEFAULT_C_RELATIVE`], `c_min` [`DEFAULT_C_MIN`] and `noise_radius`
    /// [`DEFAULT_NOISE_RADIUS`].
    pub frangi: FrangiParams,
    /// Otsu classes of the response, 2 to [`MAX_OTSU_CLASSES`]. Hysteresis keeps pixels above the
    /// lowest threshold connected to pixels above the highest. Default 3.
    pub classes: usize,
    /// Components smaller than this are removed, pixels. Default 40.
    pub min_component_px: usize,
    /// Components that are not elongated are removed: those whose bounding box's squared
    /// diagonal over their pixel count is below this (about length / width for a straight band,
    /// 2 to 2.6 for a square or a disc; see [`remove_small_or_compact`]). Vesselness answers to
    /// blobs of the background's texture at its larger scales; alone, they become short false
    /// paths. Default 0 (off): at 6 the 40 real angiograms' Dice goes 0.681 -> 0.683 and the thin
    /// kind's reconstruction 1.58 -> 1.55 mm at 19.6 -> 20.3 % coverage (26 cases), but a thin
    /// case loses 0.75 mm; 4 changes nothing, at 8 and 11 thin coverage falls to 19.4 and
    /// 19.0 % (`vesselnav eval-seg --min-elongation`, `eval-recon` with the default changed).
    pub min_elongation: f32,
    /// Pixels next to the field of view's surround that are never vessel (the filter answers to
    /// the surround's edge). Default 4.
    pub fov_margin_px: usize,
    /// A mask covering more than this fraction of the field of view is noise, not vessels: the
    /// result is then empty. Default 0.25 (angiograms show well below 15 % vessel).
    pub max_vessel_fraction: f32,
    /// The strongest plain vesselness answer ([`crate::vesselness::FrangiStats::peak_plain`]:
    /// at the fixed `c`, which makes it absolute, also when the response itself is relative)
    /// below which the view holds no vessel and the mask is empty. Without this floor the
    /// normalised response always has a "strongest ridge", and Otsu splits a vessel-free view
    /// (a smooth gradient, the trace of the de-haze) into a vessel. Default 0.3: smooth vessel-free
    /// views peak at 0.25-0.34, the faintest of the 40 real angiograms at 0.42, phantom and
    /// coronary views at 0.5 and above. The faint small vessels of the thin kind peak at 0.1-0.3,
    /// so 7 of 20 thin views (seeds 11-20) come out empty (thin Dice 0.390; 0.514 at 0.1), but at
    /// 0.1 a smooth ramp reconstructs to a centerline (`tests/tests/pipeline.rs`): the floor stays
    /// until a test tells the two apart.
    pub min_peak_response: f32,
    /// Floor of the lower hysteresis threshold, on the response normalised to the view's
    /// strongest ridge: a vessel pixel answers with at least this fraction of it. Otsu's lower
    /// threshold follows the response's histogram; in a view with few vessels and a large region
    /// of amplified noise (a dense region behind the de-haze before the contrast arrives) it falls
    /// to 0.04-0.07, and hysteresis then joins the noise around the few strong ridges into a maze
    /// of false paths (47-100 paths where the view shows one catheter). Where vessels fill the
    /// view it is 0.13-0.19, above the floor. Default 0.1 (0: Otsu's alone).
    pub min_low_threshold: f32,
    /// Widening of the thresholded mask to the vessels' edges at half maximum (thresholded
    /// vesselness stops inside the edges of wide vessels); `grow_px` 0 turns it off.
    pub edges: EdgeParams,
}

impl VesselnessParams {
    /// The documented defaults.
    pub const fn new() -> Self {
        Self {
            frangi: FrangiParams {
                c_relative: DEFAULT_C_RELATIVE,
                c_min: DEFAULT_C_MIN,
                noise_radius: DEFAULT_NOISE_RADIUS,
                ..FrangiParams::new()
            },
            classes: 3,
            min_component_px: 40,
            min_elongation: 0.0,
            fov_margin_px: 4,
            max_vessel_fraction: 0.25,
            min_peak_response: 0.3,
            min_low_threshold: 0.1,
            edges: EdgeParams::new(),
        }
    }
}

impl Default for VesselnessParams {
    fn default() -> Self {
        Self::new()
    }
}

/// Scratch memory of [`VesselnessSegmenter`]. All-zero is valid (whole image inside the field
/// of view).
pub struct VesselnessWorkspace<const W: usize, const H: usize> {
    /// Pixels outside the field of view (see [`field_of_view_outside`]); all false: none.
    pub outside_fov: Mask<W, H>,
    /// The vesselness response of the last call, normalised to `[0, 1]` inside the field of view.
    pub response: ImageF32<W, H>,
    input: ImageF32<W, H>,
    hessian: HessianWorkspace<W, H>,
    excluded: Mask<W, H>,
    scratch: Mask<W, H>,
    /// Pixel visits of the last hysteresis (its queue is the filter's first image).
    hyst_visits: usize,
    /// Pixel visits of the last small-component removal (its labels and queue are the
    /// filter's second and third images).
    comps_visits: usize,
    hist: Histogram,
    ring: Mask<W, H>,
    outer: Mask<W, H>,
    /// Otsu thresholds of the last call (the first `classes − 1` are valid).
    pub thresholds: [f32; MAX_OTSU_CLASSES - 1],
    /// The strongest plain vesselness answer of the last call (what
    /// [`VesselnessParams::min_peak_response`] is compared with).
    pub peak_response: f32,
}

/// The components' labels and queue in the filter's second and third images, which are idle
/// before the enhancement (the field of view) and from the hysteresis to the edges (the
/// small-component removal).
fn comps_in<'a, const W: usize, const H: usize>(
    images: &'a mut [ImageF32<W, H>; 5],
    visits: &'a mut usize,
) -> ComponentsIn<'a, W, H> {
    let [_, labels, queue, _, _] = images;
    ComponentsIn {
        labels: labels.as_u32_mut(),
        queue: queue.as_u32_mut(),
        visits,
    }
}

impl<const W: usize, const H: usize> VesselnessWorkspace<W, H> {
    /// The vesselness filter's five images as one block of bytes (`5 · W · H · 4`, starting
    /// 8-aligned), lent to a stage that runs after the view's chain (the pipeline's compact
    /// workspace keeps the matching scratch there). The segmentation writes them before it
    /// reads them.
    pub fn lend_filter_images(&mut self) -> &mut [u8] {
        self.hessian.lend()
    }

    /// What [`field_of_view_outside`] needs, lent from this workspace before a segmentation:
    /// two scratch masks and the components' scratch (in the filter's images; the segmentation
    /// writes them before it reads them), and `outside_fov`, which the segmentation then reads.
    pub fn fov_scratch(
        &mut self,
    ) -> (
        &mut Mask<W, H>,
        &mut Mask<W, H>,
        ComponentsIn<'_, W, H>,
        &mut Mask<W, H>,
    ) {
        (
            &mut self.ring,
            &mut self.outer,
            comps_in(&mut self.hessian.images, &mut self.comps_visits),
            &mut self.outside_fov,
        )
    }

    /// The scratch of [`crate::enhance::enhance_in`] before a segmentation: seven of this
    /// workspace's images (the segmentation writes them before it reads them).
    pub fn enhance_scratch(&mut self) -> EnhanceScratch<'_, W, H> {
        let [tmp, smooth, shape, strength, inv_gain2] = &mut self.hessian.images;
        EnhanceScratch {
            inverted: &mut self.response,
            dark: &mut self.input,
            guided: GuidedScratch {
                mean_i: shape,
                mean_p: strength,
                corr: inv_gain2,
                prod: tmp,
                tmp: smooth,
            },
        }
    }

    /// The scratch of [`crate::skeleton::skeletonize_in`] and [`crate::graph::build_in`] after a
    /// segmentation: the filter's first image (as `u32` words) and the components' labels and
    /// queue (the next segmentation writes them before it reads them), and `mark`. The mask, `response` and
    /// `outside_fov` are not lent.
    pub fn skeleton_scratch<'a>(
        &'a mut self,
        mark: &'a mut Image<u8, W, H>,
    ) -> SkeletonScratch<'a, W, H> {
        let [list, aux, cand, _, _] = &mut self.hessian.images;
        SkeletonScratch {
            mark,
            list: list.as_u32_mut(),
            aux: aux.as_u32_mut(),
            cand: cand.as_u32_mut(),
        }
    }

    /// A zeroed workspace. Usable in a `static`.
    pub const fn new() -> Self {
        Self {
            outside_fov: Mask::filled(false),
            response: ImageF32::filled(0.0),
            input: ImageF32::filled(0.0),
            hessian: HessianWorkspace::new(),
            excluded: Mask::filled(false),
            scratch: Mask::filled(false),
            hyst_visits: 0,
            comps_visits: 0,
            hist: Histogram::new(),
            ring: Mask::filled(false),
            outer: Mask::filled(false),
            thresholds: [0.0; MAX_OTSU_CLASSES - 1],
            peak_response: 0.0,
        }
    }
}

impl<const W: usize, const H: usize> VesselnessWorkspace<W, H> {
    /// Pixel visits of the last call's hysteresis and small-component removal (at most
    /// `10·W·H` and `11·W·H`; 0 before the first call or when the call stopped before them).
    pub fn visits(&self) -> (usize, usize) {
        (self.hyst_visits, self.comps_visits)
    }
}

impl<const W: usize, const H: usize> Default for VesselnessWorkspace<W, H> {
    fn default() -> Self {
        Self::new()
    }
}

/// The model-free segmenter: Frangi vesselness, multi-level Otsu with hysteresis, small
/// components removed.
pub struct VesselnessSegmenter<'a, const W: usize, const H: usize> {
    /// Parameters.
    pub params: VesselnessParams,
    /// Scratch memory (and the field of view).
    pub ws: &'a mut VesselnessWorkspace<W, H>,
}

impl<const W: usize, const H: usize> Segmenter<W, H> for VesselnessSegmenter<'_, W, H> {
    fn segment(
        &mut self,
        enhanced: &ImageF32<W, H>,
        mask: &mut Mask<W, H>,
    ) -> Result<(), SegmentError> {
        let p = &self.params;
        let ws = &mut *self.ws;
        mask.fill(false);
        if p.classes < 2
            || p.classes > MAX_OTSU_CLASSES
            || !(p.max_vessel_fraction > 0.0)
            || !(0.0..1.0).contains(&p.min_low_threshold)
            || !(0.0..f32::INFINITY).contains(&p.min_elongation)
            || !p.edges.valid::<W, H>()
        {
            return Err(SegmentError::BadParams);
        }
        if enhanced.as_slice().iter().any(|v| !v.is_finite()) {
            return Err(SegmentError::NonFinite);
        }
        // The surround is replaced by the mean inside, so its edge does not look like a vessel.
        let (mut sum, mut n) = (0.0f64, 0usize);
        for (&v, &out) in enhanced.as_slice().iter().zip(ws.outside_fov.as_slice()) {
            if !out {
                sum += v as f64;
                n += 1;
            }
        }
        if n == 0 {
            return Err(SegmentError::EmptyFieldOfView);
        }
        let mean = (sum / n as f64) as f32;
        for ((d, &v), &out) in ws
            .input
            .as_mut_slice()
            .iter_mut()
            .zip(enhanced.as_slice())
            .zip(ws.outside_fov.as_slice())
        {
            *d = if out { mean } else { v };
        }
        dilate(
            &ws.outside_fov,
            p.fov_margin_px,
            &mut ws.scratch,
            &mut ws.excluded,
        );
        let stats = frangi_masked(
            &ws.input,
            &p.frangi,
            Some(&ws.excluded),
            &mut ws.hessian,
            &mut ws.response,
        )?;
        let mut peak = 0.0f32;
        for (r, &ex) in ws
            .response
            .as_mut_slice()
            .iter_mut()
            .zip(ws.excluded.as_slice())
        {
            if ex {
                *r = 0.0;
            }
            peak = peak.max(*r);
        }
        ws.peak_response = stats.peak_plain;
        if peak <= 0.0 || stats.peak_plain < p.min_peak_response {
            return Ok(()); // no ridge, or none strong enough: no vessel
        }
        for r in ws.response.as_mut_slice() {
            *r /= peak;
        }
        // Otsu over the field of view (not the excluded margin).
        for (s, &ex) in ws
            .scratch
            .as_mut_slice()
            .iter_mut()
            .zip(ws.excluded.as_slice())
        {
            *s = !ex;
        }
        let nt = p.classes - 1;
        let thr = &mut ws.thresholds[..nt];
        match ws
            .hist
            .from_image(&ws.response, Some(&ws.scratch))
            .and_then(|_| multi_otsu(&ws.hist, thr))
        {
            Ok(()) => {}
            // A (nearly) flat response has nothing to separate: no vessel.
            Err(
                ThresholdError::Constant | ThresholdError::TooFewLevels | ThresholdError::Empty,
            ) => return Ok(()),
            Err(_) => return Err(SegmentError::BadParams),
        }
        let high = thr[nt - 1];
        let low = thr[0].max(p.min_low_threshold).min(high);
        // The filter's images are dead until the edges: its first holds the queue.
        let queue = ws.hessian.images[0].as_u32_mut();
        ws.hyst_visits = hysteresis_in(&ws.response, low, high, queue, mask).1;
        let mut inside = 0usize;
        for (m, &ex) in mask.as_mut_slice().iter_mut().zip(ws.excluded.as_slice()) {
            *m &= !ex;
            inside += !ex as usize;
        }
        let mut comps = comps_in(&mut ws.hessian.images, &mut ws.comps_visits);
        let stats = remove_small_or_compact(mask, p.min_component_px, p.min_elongation, &mut comps);
        if stats.pixels as f32 > p.max_vessel_fraction * inside as f32 {
            mask.fill(false); // texture everywhere: noise, not vessels
            return Ok(());
        }
        let [tmp, smooth, shape, strength, inv_gain2] = &mut ws.hessian.images;
        let scratch = EdgeScratch {
            ring: &mut ws.ring,
            outer: &mut ws.outer,
            tmp_mask: &mut ws.scratch,
            fg: smooth,
            bg: shape,
            count: strength,
            tmp,
            // The noise-gain map is dead once the response is made.
            tmp_count: inv_gain2,
        };
        grow_to_half_maximum(&ws.input, mask, &ws.excluded, &p.edges, scratch);
        Ok(())
    }
}

/// Parameters of [`field_of_view_outside`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct FovParams {
    /// A pixel may be surround when it is within this fraction of the view's range above the
    /// view's minimum. Default 0.06.
    pub dark_fraction: f32,
    /// If more than this fraction of the view is surround, no surround is reported (a mostly dark
    /// view is content, not collimation). Default 0.5.
    pub max_outside_fraction: f32,
    /// Only dark regions wider than `2·r + 1` pixels somewhere seed the surround (a dark vessel
    /// running off the border is not collimation); a seeded dark component is surround whole.
    /// Default 3.
    pub min_radius_px: usize,
}

impl FovParams {
    /// The documented defaults.
    pub const fn new() -> Self {
        Self {
            dark_fraction: 0.06,
            max_outside_fraction: 0.5,
            min_radius_px: 3,
        }
    }
}

impl Default for FovParams {
    fn default() -> Self {
        Self::new()
    }
}

/// Finds the dark surround of a circular field of view on `view` (vessels dark): the darkest
/// pixels (see [`FovParams`]), wide enough to survive an opening, 8-connected to the image
/// border, into `outside`. `dark` and `scratch` are scratch masks. Returns the count (0 when
/// there is no surround; a constant or non-finite view has none).
pub fn field_of_view_outside<const W: usize, const H: usize>(
    view: &ImageF32<W, H>,
    params: &FovParams,
    dark: &mut Mask<W, H>,
    scratch: &mut Mask<W, H>,
    ws: &mut impl ComponentsScratch<W, H>,
    outside: &mut Mask<W, H>,
) -> usize {
    outside.fill(false);
    let Some((lo, hi)) = view.finite_range() else {
        return 0;
    };
    if !(hi > lo) {
        return 0;
    }
    let cut = lo + params.dark_fraction * (hi - lo);
    let r = params.min_radius_px;
    // Seeds: the dark pixels that survive an erosion (dilation of their complement) and touch
    // the border. The surround: the dark components that hold a seed, whole (so thin slivers of
    // real surround stay, and a thin dark vessel alone never seeds).
    outside.map_from(view, |v| v > cut);
    dilate(outside, r, scratch, dark);
    for d in dark.as_mut_slice() {
        *d = !*d;
    }
    connected_to_border(dark, ws, scratch);
    dark.map_from(view, |v| v <= cut);
    let n = connected_to_seeds(dark, scratch, ws, outside);
    if n as f32 > params.max_outside_fraction * (W * H) as f32 {
        outside.fill(false);
        return 0;
    }
    n
}

#[cfg(test)]
#[path = "segment_tests.rs"]
mod tests;

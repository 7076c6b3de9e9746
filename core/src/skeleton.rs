//! Skeletons of vessel masks: hole filling, thinning, spur pruning and removal of short pieces.
//!
//! [`skeletonize`] turns a binary vessel mask into a one-pixel-thick, 8-connected centerline that
//! keeps the mask's topology (one skeleton component per mask component, one loop per hole):
//!
//! 1. **Hole filling** (optional): background regions (4-connected) that do not reach the image
//!    border and have at most [`SkeletonParams::max_hole_area`] pixels are filled, because tiny
//!    segmentation holes would otherwise become loops of the skeleton.
//! 2. **Thinning**: Zhang–Suen's two sub-iterations. Candidates of a sub-iteration are found in
//!    parallel, as Zhang–Suen prescribe (bit-parallel, 32 pixels per word), but each one is deleted
//!    only if it is still a *simple point* (8-connectivity of the vessels, 4-connectivity of the
//!    background: Yokoi's connectivity number is 1) at the moment it is deleted, and a candidate
//!    that had two neighbours only if it still has two (so the tips of 2-pixel-thick ends are not
//!    eroded). Every deletion therefore keeps the topology, which plain parallel Zhang–Suen does
//!    not (it erases 2×2 squares). A clean-up then deletes the remaining simple points with at
//!    least two neighbours (staircase corners), so the result is one pixel thick. On vessel masks
//!    the result agrees with scikit-image's `skeletonize` within one pixel (F1 ≥ 0.95, checked by
//!    `core/tests/skeleton_reference.rs`).
//! 3. **Pruning**: spurs (paths from an end point to a junction) shorter than
//!    [`SkeletonParams::spur_len`] pixels are removed, shortest first, and the search is repeated
//!    until a round removes nothing (one pass is known not to suffice: removing a spur can turn a
//!    junction into a plain path pixel and expose a new spur). A spur is re-checked just before it
//!    is removed, so at a junction with only short branches the longest one survives (the vessel
//!    keeps its tip).
//! 4. **Short pieces**: skeleton components with fewer than
//!    [`SkeletonParams::min_component_len`] pixels are removed.
//!
//! Work is bounded: thinning re-evaluates only rows next to a change and stops after
//! [`SkeletonParams::max_thin_iterations`] iterations; the later steps visit only the skeleton's
//! pixels; pruning stops after [`SkeletonParams::max_prune_rounds`] rounds. Both caps are
//! reported in [`SkeletonStats`].

use crate::image::{Image, Mask};
use core::fmt;

/// Parameters of [`skeletonize`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SkeletonParams {
    /// Background holes (4-connected regions not touching the border) of at most this many pixels
    /// are filled before thinning. Default 8 px; 0 disables filling.
    pub max_hole_area: usize,
    /// Spurs (end point to junction) with fewer pixels than this are pruned. Default 10 px
    /// (paper A); 0 or 1 disables pruning.
    pub spur_len: usize,
    /// Skeleton components with fewer pixels than this are removed. Default 10 px (paper A);
    /// 0 or 1 keeps every component.
    pub min_component_len: usize,
    /// Most thinning iterations (each peels at most one pixel from every side of a region).
    /// Default 256: enough for any region up to 512 px across. Must be at least 1.
    pub max_thin_iterations: u32,
    /// Most pruning rounds. Default 64. Must be at least 1.
    pub max_prune_rounds: u32,
}

impl SkeletonParams {
    /// The documented defaults (usable in a `const`).
    pub const DEFAULT: Self = Self {
        max_hole_area: 8,
        spur_len: 10,
        min_component_len: 10,
        max_thin_iterations: 256,
        max_prune_rounds: 64,
    };

    /// Thinning only: no hole filling, no pruning, every component kept (the setting that is
    /// compared with scikit-image's `skeletonize`).
    pub const THIN_ONLY: Self = Self {
        max_hole_area: 0,
        spur_len: 0,
        min_component_len: 0,
        ..Self::DEFAULT
    };
}

impl Default for SkeletonParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// What [`skeletonize`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SkeletonStats {
    /// Holes filled before thinning.
    pub holes_filled: u32,
    /// Pixels added by hole filling.
    pub hole_pixels: u32,
    /// Thinning iterations run (the last one deleted nothing unless `thin_capped`).
    pub thin_iterations: u32,
    /// Thinning stopped at [`SkeletonParams::max_thin_iterations`] before converging; the result
    /// may be thicker than one pixel.
    pub thin_capped: bool,
    /// Pruning rounds run.
    pub prune_rounds: u32,
    /// Pruning stopped at [`SkeletonParams::max_prune_rounds`] with spurs left.
    pub prune_capped: bool,
    /// Spurs removed.
    pub spurs_removed: u32,
    /// Short skeleton components removed.
    pub components_removed: u32,
    /// Skeleton pixels left.
    pub pixels: u32,
}

/// Why [`skeletonize`] refused to run.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum SkeletonError {
    /// An iteration cap is zero.
    InvalidParams,
    /// The image has more pixels than a `u32` index can address.
    ImageTooLarge,
}

impl fmt::Display for SkeletonError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::InvalidParams => "invalid skeleton parameters (an iteration cap is zero)",
            Self::ImageTooLarge => "image too large for skeleton pixel indices",
        })
    }
}

impl core::error::Error for SkeletonError {}

/// Scratch memory of [`skeletonize`] for `W × H` masks (all-zero is a valid value; 13 bytes per
/// pixel, 832 KiB for 256×256).
pub struct SkeletonWorkspace<const W: usize, const H: usize> {
    list: Image<u32, W, H>,
    aux: Image<u32, W, H>,
    cand: Image<u32, W, H>,
    mark: Image<u8, W, H>,
}

impl<const W: usize, const H: usize> SkeletonWorkspace<W, H> {
    /// A zeroed workspace. Usable in a `static`.
    pub const fn new() -> Self {
        Self {
            list: Image::filled(0),
            aux: Image::filled(0),
            cand: Image::filled(0),
            mark: Image::filled(0),
        }
    }
}

impl<const W: usize, const H: usize> SkeletonWorkspace<W, H> {
    /// The buffers as the [`SkeletonScratch`] of [`skeletonize_in`] and
    /// [`crate::graph::build_in`].
    pub fn scratch(&mut self) -> SkeletonScratch<'_, W, H> {
        SkeletonScratch {
            mark: &mut self.mark,
            list: &mut self.list,
            aux: &mut self.aux,
            cand: &mut self.cand,
        }
    }
}

/// The scratch of [`skeletonize_in`] and then of [`crate::graph::build_in`], borrowed: a `u8`
/// image and three `u32` images of `W × H`. [`SkeletonWorkspace::scratch`] lends its own; a caller
/// whose earlier stages are done may lend theirs instead (the pipeline lends the vesselness
/// segmenter's queues and labels, `VesselnessWorkspace::skeleton_scratch`). Old content does not
/// matter: both stages write every element before they read it.
pub struct SkeletonScratch<'a, const W: usize, const H: usize> {
    /// Per-pixel marks.
    pub mark: &'a mut Image<u8, W, H>,
    /// Pixel lists.
    pub list: &'a mut Image<u32, W, H>,
    /// Bit rows of the thinning, then the pruning's scratch.
    pub aux: &'a mut Image<u32, W, H>,
    /// Candidates of the thinning, then the skeleton's pixel indices.
    pub cand: &'a mut Image<u32, W, H>,
}

impl<const W: usize, const H: usize> Default for SkeletonWorkspace<W, H> {
    fn default() -> Self {
        Self::new()
    }
}

// Neighbour bits, counter-clockwise from east: E, NE, N, NW, W, SW, S, SE.
const DX: [isize; 8] = [1, 1, 0, -1, -1, -1, 0, 1];
const DY: [isize; 8] = [0, -1, -1, -1, 0, 1, 1, 1];
const BIT_E: u8 = 1;
const BIT_N: u8 = 1 << 2;
const BIT_W: u8 = 1 << 4;
const BIT_S: u8 = 1 << 6;

/// Yokoi's 8-connectivity number is 1: deleting the pixel changes neither the number of
/// 8-connected foreground components nor of 4-connected background components.
const fn is_simple(n: u8) -> bool {
    let mut c = 0;
    let mut k = 0;
    while k < 8 {
        let a = (n >> k) & 1 == 0;
        let b = (n >> ((k + 1) % 8)) & 1 == 0;
        let d = (n >> ((k + 2) % 8)) & 1 == 0;
        if a && !(b && d) {
            c += 1;
        }
        k += 2;
    }
    c == 1
}

/// Zhang–Suen's deletion test for sub-iteration `pass` (0 or 1): 2 ≤ B ≤ 6 neighbours, one
/// 0→1 transition around the pixel, and the directional condition of the sub-iteration.
const fn zhang_suen(n: u8, pass: usize) -> bool {
    let b = n.count_ones();
    if b < 2 || b > 6 {
        return false;
    }
    let mut a = 0;
    let mut k = 0;
    while k < 8 {
        if (n >> k) & 1 == 0 && (n >> ((k + 1) % 8)) & 1 == 1 {
            a += 1;
        }
        k += 1;
    }
    if a != 1 {
        return false;
    }
    let (e, nn, w, s) = (
        n & BIT_E != 0,
        n & BIT_N != 0,
        n & BIT_W != 0,
        n & BIT_S != 0,
    );
    // Pass 0: N·E·S = 0 and E·S·W = 0 (south-east border); pass 1: N·E·W = 0 and N·S·W = 0.
    if pass == 0 {
        !(e && s && (nn || w))
    } else {
        !(nn && w && (e || s))
    }
}

const fn table(kind: usize) -> [bool; 256] {
    let mut t = [false; 256];
    let mut n = 0;
    while n < 256 {
        let c = n as u8;
        t[n] = match kind {
            0 => zhang_suen(c, 0),
            1 => zhang_suen(c, 1),
            2 => is_simple(c),
            _ => is_simple(c) && c.count_ones() >= 2,
        };
        n += 1;
    }
    t
}

#[cfg(test)]
const ZS: [[bool; 256]; 2] = [table(0), table(1)];
/// Simple points.
pub(crate) const SIMPLE: [bool; 256] = table(2);
/// Simple points with at least two neighbours: deletable without shortening a branch.
const REDUNDANT: [bool; 256] = table(3);

/// The 8-neighbourhood code of pixel `i` (bits as `DX`/`DY`); outside the image is background.
#[inline(always)]
pub(crate) fn code<const W: usize, const H: usize>(s: &[bool], i: usize) -> u8 {
    let (x, y) = (i % W, i / W);
    let (l, r, u, d) = (x > 0, x + 1 < W, y > 0, y + 1 < H);
    let mut c = 0u8;
    if r && s[i + 1] {
        c |= 1;
    }
    if u {
        let j = i - W;
        if r && s[j + 1] {
            c |= 2;
        }
        if s[j] {
            c |= 4;
        }
        if l && s[j - 1] {
            c |= 8;
        }
    }
    if l && s[i - 1] {
        c |= 16;
    }
    if d {
        let j = i + W;
        if l && s[j - 1] {
            c |= 32;
        }
        if s[j] {
            c |= 64;
        }
        if r && s[j + 1] {
            c |= 128;
        }
    }
    c
}

/// Index of neighbour `k` of pixel `i` (only meaningful when bit `k` of its code is set).
#[inline]
pub(crate) fn step<const W: usize>(i: usize, k: usize) -> usize {
    (i as isize + DY[k] * W as isize + DX[k]) as usize
}

/// Skeleton of `mask` into `skel`: optional hole filling, topology-preserving thinning, iterated
/// spur pruning and removal of short components (see the module documentation).
///
/// An empty mask gives an empty skeleton, a full one an empty skeleton too (its single centre
/// piece is shorter than `min_component_len`). Thinning costs at most
/// `2·max_thin_iterations·H·⌈W/32⌉` word evaluations plus one simple-point test per candidate;
/// each pruning round costs at most `spur_len` steps per skeleton pixel.
pub fn skeletonize<const W: usize, const H: usize>(
    mask: &Mask<W, H>,
    skel: &mut Mask<W, H>,
    params: &SkeletonParams,
    ws: &mut SkeletonWorkspace<W, H>,
) -> Result<SkeletonStats, SkeletonError> {
    skeletonize_in(mask, skel, params, &mut ws.scratch())
}

/// [`skeletonize`] in borrowed scratch (see [`SkeletonScratch`]); the same result.
pub fn skeletonize_in<const W: usize, const H: usize>(
    mask: &Mask<W, H>,
    skel: &mut Mask<W, H>,
    params: &SkeletonParams,
    ws: &mut SkeletonScratch<'_, W, H>,
) -> Result<SkeletonStats, SkeletonError> {
    if params.max_thin_iterations == 0 || params.max_prune_rounds == 0 {
        return Err(SkeletonError::InvalidParams);
    }
    if W.checked_mul(H).is_none_or(|n| n > u32::MAX as usize) {
        return Err(SkeletonError::ImageTooLarge);
    }
    let mut stats = SkeletonStats::default();
    skel.copy_from(mask);
    let s = skel.as_mut_slice();
    ws.mark.fill(0);
    let bits = ws.aux.as_mut_slice();
    thin::pack::<W, H>(s, bits);
    if params.max_hole_area > 0 {
        (stats.holes_filled, stats.hole_pixels) = fill_holes::<W, H>(
            s,
            bits,
            params.max_hole_area,
            ws.mark.as_mut_slice(),
            ws.cand.as_mut_slice(),
            ws.list.as_mut_slice(),
        );
    }
    (stats.thin_iterations, stats.thin_capped) = thin::thin::<W, H>(
        s,
        bits,
        ws.cand.as_mut_slice(),
        ws.list.as_mut_slice(),
        ws.mark.as_mut_slice(),
        params.max_thin_iterations,
    );
    #[cfg(test)]
    {
        let mut nb = 0;
        thin::for_each_set::<W, H>(bits, |i| {
            assert!(s[i], "bit without pixel at {i}");
            nb += 1;
        });
        assert_eq!(nb, s.iter().filter(|&&p| p).count(), "bit rows out of step");
    }
    // From here on only the skeleton's pixels are visited.
    let mut n = 0usize;
    let pixels = ws.cand.as_mut_slice();
    thin::for_each_set::<W, H>(bits, |i| {
        pixels[n] = i as u32;
        n += 1;
    });
    let pixels = &ws.cand.as_slice()[..n];
    cleanup::<W, H>(s, pixels, params.max_thin_iterations);
    if params.spur_len > 1 {
        (stats.prune_rounds, stats.prune_capped, stats.spurs_removed) = prune::<W, H>(
            s,
            pixels,
            params.spur_len,
            params.max_prune_rounds,
            ws.list.as_mut_slice(),
            ws.aux.as_mut_slice(),
        );
    }
    if params.min_component_len > 1 {
        stats.components_removed = remove_short::<W, H>(
            s,
            pixels,
            params.min_component_len,
            ws.mark.as_mut_slice(),
            ws.list.as_mut_slice(),
        );
    }
    stats.pixels = pixels.iter().filter(|&&p| s[p as usize]).count() as u32;
    Ok(stats)
}

#[path = "skeleton_post.rs"]
mod post;
#[path = "skeleton_thin.rs"]
mod thin;
#[cfg(test)]
use post::trace_spur;
use post::{cleanup, fill_holes, prune, remove_short};

#[cfg(test)]
#[path = "skeleton_tests.rs"]
mod tests;

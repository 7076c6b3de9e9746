//! Skeletons of vessel masks: hole filling, thinning, spur pruning and removal of short pieces.
//!
//! [`skeletonize`] turns a binary vessel mask into a one-pixel-thick, 8-connected centerline that
//! keeps the mask's topology (one skeleton component per mask component, one loop per hole):
//!
//! 1. **Hole filling** (optional): background regions (4-connected) that do not reach the image
//!    border and have at most [`SkeletonParams::max_hole_area`] pixels are filled, because tiny
//!    segmentation holes would otherwise become loops of the skeleton.
//! 2. **Thinning**: Zhang–Suen's two sub-iterations (the deletion conditions of scikit-image's
//!    `skeletonize`). Candidates of a sub-iteration are found in parallel, as Zhang–Suen prescribe,
//!    but each one is deleted only if it is still a *simple point* (8-connectivity of the vessels,
//!    4-connectivity of the background: Yokoi's connectivity number is 1) and not an end point at
//!    the moment it is deleted. Every deletion therefore keeps the topology, which plain parallel
//!    Zhang–Suen does not (it erases 2×2 squares). A final clean-up deletes the remaining simple
//!    points with at least two neighbours (staircase corners), so the result is one pixel thick.
//! 3. **Pruning**: spurs (paths from an end point to a junction) shorter than
//!    [`SkeletonParams::spur_len`] pixels are removed, shortest first, and the search is repeated
//!    until a round removes nothing (one pass is known not to suffice: removing a spur can turn a
//!    junction into a plain path pixel and expose a new spur). A spur is re-checked just before it
//!    is removed, so at a junction with only short branches the longest one survives (the vessel
//!    keeps its tip).
//! 4. **Short pieces**: skeleton components with fewer than
//!    [`SkeletonParams::min_component_len`] pixels are removed.
//!
//! Work is bounded: thinning visits only the pixels next to a deletion after its first pass and
//! stops after [`SkeletonParams::max_thin_iterations`] iterations; pruning stops after
//! [`SkeletonParams::max_prune_rounds`] rounds. Both caps are reported in [`SkeletonStats`].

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

/// Scratch memory of [`skeletonize`] for `W × H` masks (all-zero is a valid value).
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

const ZS: [[bool; 256]; 2] = [table(0), table(1)];
/// Simple points.
pub(crate) const SIMPLE: [bool; 256] = table(2);
/// Simple points with at least two neighbours: deletable without shortening a branch.
const REDUNDANT: [bool; 256] = table(3);

/// The 8-neighbourhood code of pixel `i` (bits as `DX`/`DY`); outside the image is background.
#[inline]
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

/// Fills 4-connected background regions of at most `max_area` pixels that do not touch the
/// border. Returns (holes, pixels). At most `5·W·H` pixel visits.
fn fill_holes<const W: usize, const H: usize>(
    s: &mut [bool],
    max_area: usize,
    ws: &mut SkeletonWorkspace<W, H>,
) -> (u32, u32) {
    let mark = ws.mark.as_mut_slice();
    let queue = ws.list.as_mut_slice();
    mark.fill(0);
    let (mut holes, mut pixels) = (0u32, 0u32);
    for start in 0..W * H {
        if s[start] || mark[start] != 0 {
            continue;
        }
        mark[start] = 1;
        queue[0] = start as u32;
        let (mut head, mut tail, mut border) = (0usize, 1usize, false);
        while head < tail {
            let i = queue[head] as usize;
            head += 1;
            let (x, y) = (i % W, i / W);
            border |= x == 0 || y == 0 || x + 1 == W || y + 1 == H;
            let mut visit = |j: usize| {
                if !s[j] && mark[j] == 0 {
                    mark[j] = 1;
                    queue[tail] = j as u32;
                    tail += 1;
                }
            };
            if x + 1 < W {
                visit(i + 1);
            }
            if x > 0 {
                visit(i - 1);
            }
            if y + 1 < H {
                visit(i + W);
            }
            if y > 0 {
                visit(i - W);
            }
        }
        if !border && tail <= max_area {
            holes += 1;
            pixels += tail as u32;
            for &q in &queue[..tail] {
                s[q as usize] = true;
            }
        }
    }
    (holes, pixels)
}

/// Flag of a thinning candidate that had two neighbours when the sub-iteration started.
const TIP: u32 = 1 << 31;

/// Topology-preserving Zhang–Suen thinning in place. Returns (iterations, capped).
fn thin<const W: usize, const H: usize>(
    s: &mut [bool],
    max_iter: u32,
    ws: &mut SkeletonWorkspace<W, H>,
) -> (u32, bool) {
    let mark = ws.mark.as_mut_slice();
    let list = ws.list.as_mut_slice();
    let cand = ws.cand.as_mut_slice();
    mark.fill(0);
    // The work list holds every foreground pixel that is not interior; an interior pixel joins it
    // when one of its neighbours is deleted. Each pixel is listed at most once (`mark`).
    let mut n = 0usize;
    for i in 0..W * H {
        if s[i] && code::<W, H>(s, i) != 0xFF {
            mark[i] = 1;
            list[n] = i as u32;
            n += 1;
        }
    }
    for iter in 1..=max_iter {
        let mut deleted = 0usize;
        for table in &ZS {
            let mut nc = 0usize;
            for &p in &list[..n] {
                let i = p as usize;
                let c = code::<W, H>(s, i);
                if s[i] && table[c as usize] {
                    cand[nc] = p | if c.count_ones() == 2 { TIP } else { 0 };
                    nc += 1;
                }
            }
            for &p in &cand[..nc] {
                let i = (p & !TIP) as usize;
                let c = code::<W, H>(s, i);
                if !SIMPLE[c as usize] || (p & TIP != 0 && c.count_ones() < 2) {
                    continue;
                }
                s[i] = false;
                deleted += 1;
                for k in 0..8 {
                    if c & (1 << k) != 0 {
                        let j = step::<W>(i, k);
                        if mark[j] == 0 {
                            mark[j] = 1;
                            list[n] = j as u32;
                            n += 1;
                        }
                    }
                }
            }
            // Drop deleted and interior pixels from the list.
            let mut kept = 0usize;
            for r in 0..n {
                let i = list[r] as usize;
                if s[i] && code::<W, H>(s, i) != 0xFF {
                    list[kept] = list[r];
                    kept += 1;
                } else {
                    mark[i] = 0;
                }
            }
            n = kept;
        }
        if deleted == 0 {
            cleanup::<W, H>(s, max_iter);
            return (iter, false);
        }
    }
    cleanup::<W, H>(s, max_iter);
    (max_iter, true)
}

/// Deletes redundant pixels (simple, at least two neighbours) in raster order until none is
/// left or `max_passes` passes over the image were made.
fn cleanup<const W: usize, const H: usize>(s: &mut [bool], max_passes: u32) {
    for _ in 0..max_passes {
        let mut changed = false;
        for i in 0..W * H {
            if s[i] && REDUNDANT[code::<W, H>(s, i) as usize] {
                s[i] = false;
                changed = true;
            }
        }
        if !changed {
            return;
        }
    }
}

/// Length (pixels, the junction excluded) of the spur that starts at end point `e`, if it reaches
/// a junction within fewer than `max_len` pixels.
fn trace_spur<const W: usize, const H: usize>(
    s: &[bool],
    e: usize,
    max_len: usize,
) -> Option<usize> {
    let c = code::<W, H>(s, e);
    if c.count_ones() != 1 {
        return None;
    }
    let mut prev = e;
    let mut cur = step::<W>(e, c.trailing_zeros() as usize);
    let mut len = 1usize;
    while len < max_len {
        let c = code::<W, H>(s, cur);
        match c.count_ones() {
            0 | 1 => return None,
            2 => {}
            _ => return Some(len),
        }
        len += 1;
        let mut next = cur;
        for k in 0..8 {
            if c & (1 << k) != 0 {
                let j = step::<W>(cur, k);
                if j != prev {
                    next = j;
                }
            }
        }
        prev = cur;
        cur = next;
    }
    None
}

/// Deletes the spur that starts at end point `e` (end points one after the other, at most
/// `max_len` pixels) and then the redundant pixels it leaves at its junction.
fn remove_spur<const W: usize, const H: usize>(s: &mut [bool], e: usize, max_len: usize) {
    let mut cur = e;
    let mut last = None;
    for _ in 0..max_len {
        let c = code::<W, H>(s, cur);
        if c.count_ones() != 1 {
            break;
        }
        s[cur] = false;
        last = Some(cur);
        cur = step::<W>(cur, c.trailing_zeros() as usize);
    }
    if let Some(l) = last {
        let c = code::<W, H>(s, l);
        for k in 0..8 {
            if c & (1 << k) != 0 {
                let j = step::<W>(l, k);
                if REDUNDANT[code::<W, H>(s, j) as usize] {
                    s[j] = false;
                }
            }
        }
    }
}

/// Prunes spurs shorter than `spur_len`, round after round. Returns (rounds, capped, removed).
fn prune<const W: usize, const H: usize>(
    s: &mut [bool],
    spur_len: usize,
    max_rounds: u32,
    ws: &mut SkeletonWorkspace<W, H>,
) -> (u32, bool, u32) {
    let ends = ws.list.as_mut_slice();
    let lens = ws.aux.as_mut_slice();
    let mut removed = 0u32;
    for round in 1..=max_rounds {
        let mut n = 0usize;
        for i in 0..W * H {
            if s[i] {
                if let Some(len) = trace_spur::<W, H>(s, i, spur_len) {
                    ends[n] = i as u32;
                    lens[n] = len as u32;
                    n += 1;
                }
            }
        }
        let mut this_round = 0u32;
        // Shortest first; a spur is re-traced because earlier removals may have merged it into a
        // longer branch.
        for len in 1..spur_len.min(W * H) {
            for k in 0..n {
                if lens[k] as usize != len {
                    continue;
                }
                let e = ends[k] as usize;
                if s[e] && trace_spur::<W, H>(s, e, spur_len).is_some() {
                    remove_spur::<W, H>(s, e, spur_len);
                    this_round += 1;
                }
            }
        }
        removed += this_round;
        if this_round == 0 {
            return (round, false, removed);
        }
    }
    (max_rounds, true, removed)
}

/// Removes 8-connected components of fewer than `min_len` pixels. Returns how many.
fn remove_short<const W: usize, const H: usize>(
    s: &mut [bool],
    min_len: usize,
    ws: &mut SkeletonWorkspace<W, H>,
) -> u32 {
    let mark = ws.mark.as_mut_slice();
    let queue = ws.list.as_mut_slice();
    mark.fill(0);
    let mut removed = 0u32;
    for start in 0..W * H {
        if !s[start] || mark[start] != 0 {
            continue;
        }
        mark[start] = 1;
        queue[0] = start as u32;
        let (mut head, mut tail) = (0usize, 1usize);
        while head < tail {
            let i = queue[head] as usize;
            head += 1;
            let c = code::<W, H>(s, i);
            for k in 0..8 {
                if c & (1 << k) != 0 {
                    let j = step::<W>(i, k);
                    if mark[j] == 0 {
                        mark[j] = 1;
                        queue[tail] = j as u32;
                        tail += 1;
                    }
                }
            }
        }
        if tail < min_len {
            removed += 1;
            for &q in &queue[..tail] {
                s[q as usize] = false;
            }
        }
    }
    removed
}

/// Skeleton of `mask` into `skel`: optional hole filling, topology-preserving thinning, iterated
/// spur pruning and removal of short components (see the module documentation).
///
/// `skel` may not alias `mask`. An empty mask gives an empty skeleton. Runs in at most about
/// `W·H·(12 + 2·max_thin_iterations·8)` pixel visits for thinning (far fewer in practice: after the
/// first pass only pixels next to a deletion are visited) plus `W·H·(spur_len + 1)` per pruning
/// round.
pub fn skeletonize<const W: usize, const H: usize>(
    mask: &Mask<W, H>,
    skel: &mut Mask<W, H>,
    params: &SkeletonParams,
    ws: &mut SkeletonWorkspace<W, H>,
) -> Result<SkeletonStats, SkeletonError> {
    if params.max_thin_iterations == 0 || params.max_prune_rounds == 0 {
        return Err(SkeletonError::InvalidParams);
    }
    if W.checked_mul(H).is_none_or(|n| n >= TIP as usize) {
        return Err(SkeletonError::ImageTooLarge);
    }
    let mut stats = SkeletonStats::default();
    skel.copy_from(mask);
    let s = skel.as_mut_slice();
    if params.max_hole_area > 0 {
        (stats.holes_filled, stats.hole_pixels) = fill_holes(s, params.max_hole_area, ws);
    }
    (stats.thin_iterations, stats.thin_capped) = thin(s, params.max_thin_iterations, ws);
    if params.spur_len > 1 {
        (stats.prune_rounds, stats.prune_capped, stats.spurs_removed) =
            prune(s, params.spur_len, params.max_prune_rounds, ws);
    }
    if params.min_component_len > 1 {
        stats.components_removed = remove_short(s, params.min_component_len, ws);
    }
    stats.pixels = s.iter().filter(|&&p| p).count() as u32;
    Ok(stats)
}

#[cfg(test)]
#[path = "skeleton_tests.rs"]
mod tests;

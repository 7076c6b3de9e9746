//! Sub-pixel refinement of skeleton paths on the enhanced image.
//!
//! Thinning puts a centerline on integer pixels, up to half a pixel off the vessel's axis and
//! staircased along it; half a pixel is a few tenths of a millimetre in 3D. Each path point is
//! moved along the path's normal to the centre of the bright ridge of the enhanced image (vessels
//! bright): the profile across the vessel is sampled, the contiguous run above half its height
//! around the peak nearest the point is found, and its intensity-weighted centre is taken. The
//! positions are then smoothed along the path. Work is bounded by
//! `MAX_PATH_POINTS · (2·search_px/step_px + 1)` bilinear samples.

use crate::config::MAX_PATH_POINTS;
use crate::image::{ImageF32, Mask};
use crate::paths::{NodeKind, PathError, PathSet};

/// Most samples of one cross profile.
const MAX_PROFILE: usize = 65;

/// Parameters of [`refine_paths`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct RefineParams {
    /// Half-length of the cross profile, in pixels; at least the largest vessel radius in pixels.
    pub search_px: f32,
    /// Spacing of the profile samples, in pixels.
    pub step_px: f32,
    /// Largest move of one point, in pixels; farther centres are treated as another vessel.
    pub max_shift_px: f32,
    /// Points on either side used for the tangent.
    pub tangent_half_window: usize,
    /// Passes of the `[1, 2, 1] / 4` smoothing along the path after the moves (ends stay put).
    pub smooth_passes: usize,
    /// Extension of a tip, as a fraction of the vessel's radius there (the distance from the
    /// tip to the mask's edge); 0 turns it off. Thinning ends a vessel's skeleton about its
    /// radius short of the vessel's end (where the largest disc inside the mask touches the
    /// end), and the mask reaches a little beyond the end (blur, partial volume), so every
    /// [`NodeKind::Endpoint`] end is continued in the path's direction by this share of the
    /// radius, one point per pixel, while the points stay on the mask (see [`refine_paths`]).
    pub tip_extension: f32,
    /// Longest extension of a tip, pixels.
    pub max_tip_extension_px: usize,
    /// Points back from a tip over which its direction is taken (at least 1).
    pub tip_direction_points: usize,
}

impl RefineParams {
    /// Defaults: a ±6 px profile in 0.5 px steps, moves up to 1.5 px, tangents over ±3 points,
    /// two smoothing passes; tips extended by 0.7 of their radius (at most 12 px) in their
    /// direction over their last 6 points.
    pub const DEFAULT: Self = Self {
        search_px: 6.0,
        step_px: 0.5,
        max_shift_px: 1.5,
        tangent_half_window: 3,
        smooth_passes: 2,
        tip_extension: 0.7,
        max_tip_extension_px: 12,
        tip_direction_points: 6,
    };
}

impl Default for RefineParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// What [`refine_paths`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct RefineStats {
    /// Points moved to a ridge centre.
    pub moved: usize,
    /// Points left where they were (no clear ridge, or the centre was too far).
    pub kept: usize,
    /// Mean move of the moved points, in pixels.
    pub mean_shift_px: f32,
    /// Points added by the tips' extensions.
    pub tip_points: usize,
}

/// Scratch of [`refine_paths`]: two point buffers of one path (32 KiB with the default
/// capacity), kept off the stack. All-zero is a valid state.
pub struct RefineWorkspace {
    buf: [[f32; 2]; MAX_PATH_POINTS],
    tmp: [[f32; 2]; MAX_PATH_POINTS],
}

impl RefineWorkspace {
    /// A workspace, usable in a `static`.
    pub const fn new() -> Self {
        Self {
            buf: [[0.0; 2]; MAX_PATH_POINTS],
            tmp: [[0.0; 2]; MAX_PATH_POINTS],
        }
    }
}

impl Default for RefineWorkspace {
    fn default() -> Self {
        Self::new()
    }
}

/// Bilinear sample with clamping at the borders.
fn sample<const W: usize, const H: usize>(img: &ImageF32<W, H>, u: f32, v: f32) -> f32 {
    let u = u.clamp(0.0, (W - 1) as f32);
    let v = v.clamp(0.0, (H - 1) as f32);
    let (x0, y0) = (u as usize, v as usize);
    let (x1, y1) = ((x0 + 1).min(W - 1), (y0 + 1).min(H - 1));
    let (fx, fy) = (u - x0 as f32, v - y0 as f32);
    let r0 = img.rows()[y0][x0] * (1.0 - fx) + img.rows()[y0][x1] * fx;
    let r1 = img.rows()[y1][x0] * (1.0 - fx) + img.rows()[y1][x1] * fx;
    r0 * (1.0 - fy) + r1 * fy
}

/// Signed offset along `n` of the ridge centre nearest `p`, or `None` when there is no ridge.
fn ridge_offset<const W: usize, const H: usize>(
    img: &ImageF32<W, H>,
    p: [f32; 2],
    n: [f32; 2],
    params: &RefineParams,
) -> Option<f32> {
    let half = ((params.search_px / params.step_px) as usize).min((MAX_PROFILE - 1) / 2);
    let len = 2 * half + 1;
    let mut prof = [0.0f32; MAX_PROFILE];
    for (k, slot) in prof.iter_mut().enumerate().take(len) {
        let s = (k as f32 - half as f32) * params.step_px;
        *slot = sample(img, p[0] + s * n[0], p[1] + s * n[1]);
    }
    let prof = &prof[..len];
    // Climb from the centre to the nearest local maximum.
    let mut peak = half;
    while peak + 1 < len && prof[peak + 1] > prof[peak] {
        peak += 1;
    }
    while peak > 0 && prof[peak - 1] > prof[peak] {
        peak -= 1;
    }
    let base = prof.iter().copied().fold(f32::INFINITY, f32::min);
    let height = prof[peak] - base;
    if !(height > 1e-6) {
        return None;
    }
    let level = base + 0.5 * height;
    let (mut lo, mut hi) = (peak, peak);
    while lo > 0 && prof[lo - 1] > level {
        lo -= 1;
    }
    while hi + 1 < len && prof[hi + 1] > level {
        hi += 1;
    }
    // A run that reaches the end of the profile is not a whole vessel cross-section.
    if lo == 0 || hi == len - 1 {
        return None;
    }
    let (mut sw, mut sws) = (0.0f32, 0.0f32);
    for (k, &f) in prof.iter().enumerate().take(hi + 1).skip(lo) {
        let w = f - level;
        sw += w;
        sws += w * (k as f32 - half as f32) * params.step_px;
    }
    if sw > 0.0 {
        Some(sws / sw)
    } else {
        None
    }
}

/// Points that continue a path's `end` in the direction from its point `from`, one per pixel,
/// while their pixels lie on `mask` and inside the image: `share` of the distance from the end
/// to the mask's edge, rounded, and at most `max` points, into `ext`. Returns how many.
fn tip_extension<const W: usize, const H: usize>(
    [end, from]: [[f32; 2]; 2],
    mask: &Mask<W, H>,
    (share, max): (f32, usize),
    ext: &mut [[f32; 2]],
) -> usize {
    let (dx, dy) = (end[0] - from[0], end[1] - from[1]);
    let len = libm::sqrtf(dx * dx + dy * dy);
    if !(len > 0.0) {
        return 0;
    }
    let (dx, dy) = (dx / len, dy / len);
    // A thinned end lies about a radius (the mask's distance from it) from the vessel's end.
    let radius = squared_distance_to_outside(mask, end).map_or(0.0, libm::sqrtf);
    let max = max.min(libm::roundf(radius * share) as usize);
    let mut k = 0;
    while k < max.min(ext.len()) {
        let t = (k + 1) as f32;
        let q = [end[0] + t * dx, end[1] + t * dy];
        let (x, y) = (libm::roundf(q[0]), libm::roundf(q[1]));
        let inside = x >= 0.0 && y >= 0.0 && x < W as f32 && y < H as f32;
        if !(inside && mask.row(y as usize)[x as usize]) {
            break;
        }
        ext[k] = q;
        k += 1;
    }
    k
}

/// Refines every path of `input` onto the ridge of `enhanced` (vessels bright) and writes the
/// result, path for path with the same end kinds, into `out` (cleared first).
///
/// With a vessel `mask`, each [`NodeKind::Endpoint`] end of a path is first continued in the
/// path's direction (over its last `tip_direction_points` points), a point per pixel, by
/// `tip_extension` of the vessel's radius there (at most `max_tip_extension_px` points) and
/// while the points lie on the mask: thinning stops a vessel's skeleton about a radius short of
/// its end. The points added are refined with the others. Extensions use only the room the input
/// leaves in `out`, so they never make it overflow. `mask` `None` or `tip_extension` 0 (or not
/// finite): no extension.
///
/// Points are never moved by more than `max_shift_px`; a point without a clear ridge across it
/// stays where it is. Bad parameters (non-positive or non-finite) leave the points unmoved.
pub fn refine_paths<const W: usize, const H: usize>(
    input: &PathSet,
    enhanced: &ImageF32<W, H>,
    mask: Option<&Mask<W, H>>,
    params: &RefineParams,
    ws: &mut RefineWorkspace,
    out: &mut PathSet,
) -> Result<RefineStats, PathError> {
    let RefineWorkspace { buf, tmp } = ws;
    out.clear();
    let valid = params.search_px > 0.0
        && params.step_px > 0.0
        && params.max_shift_px >= 0.0
        && params.search_px.is_finite()
        && params.step_px.is_finite()
        && params.max_shift_px.is_finite();
    let mut stats = RefineStats::default();
    let mut shift_sum = 0.0f32;
    // The points the extensions may add in all.
    let mut room = MAX_PATH_POINTS.saturating_sub(input.num_points());
    for i in 0..input.num_paths() {
        let path = input.path(i);
        let [s, e] = input.ends(i);
        // The path with its tips continued, into `tmp`: the start's extension reversed, the
        // path, the end's extension.
        let (mut pre, mut post) = (0usize, 0usize);
        let mut n = path.len().min(MAX_PATH_POINTS);
        let share = params.tip_extension;
        if let (Some(mask), true) = (mask, n >= 2 && share > 0.0 && share.is_finite()) {
            let max = params.max_tip_extension_px;
            let back = params.tip_direction_points.clamp(1, n - 1);
            if s == NodeKind::Endpoint {
                let ends = [path[0], path[back]];
                pre = tip_extension(ends, mask, (share, max.min(room)), &mut tmp[..]);
                room -= pre;
                // Outwards from the start: reversed, it leads up to the path.
                tmp[..pre].reverse();
            }
            if e == NodeKind::Endpoint {
                let ends = [path[n - 1], path[n - 1 - back]];
                post = tip_extension(ends, mask, (share, max.min(room)), &mut buf[..]);
                room -= post;
            }
        }
        tmp[pre..pre + n].copy_from_slice(&path[..n]);
        tmp[pre + n..pre + n + post].copy_from_slice(&buf[..post]);
        n += pre + post;
        let path = &tmp[..n];
        for j in 0..n {
            let p = path[j];
            buf[j] = p;
            if !valid || n < 2 {
                stats.kept += 1;
                continue;
            }
            let w = params.tangent_half_window.max(1);
            let (a, b) = (path[j.saturating_sub(w)], path[(j + w).min(n - 1)]);
            let (tx, ty) = (b[0] - a[0], b[1] - a[1]);
            let norm = libm::sqrtf(tx * tx + ty * ty);
            if !(norm > 0.0) {
                stats.kept += 1;
                continue;
            }
            let normal = [-ty / norm, tx / norm];
            match ridge_offset(enhanced, p, normal, params) {
                Some(s) if s.abs() <= params.max_shift_px => {
                    buf[j] = [p[0] + s * normal[0], p[1] + s * normal[1]];
                    stats.moved += 1;
                    shift_sum += s.abs();
                }
                _ => stats.kept += 1,
            }
        }
        if valid {
            for _ in 0..params.smooth_passes {
                tmp[..n].copy_from_slice(&buf[..n]);
                for j in 1..n.saturating_sub(1) {
                    for c in 0..2 {
                        buf[j][c] = 0.25 * tmp[j - 1][c] + 0.5 * tmp[j][c] + 0.25 * tmp[j + 1][c];
                    }
                }
            }
        }
        out.push(&buf[..n], s, e)?;
        stats.tip_points += pre + post;
    }
    if stats.moved > 0 {
        stats.mean_shift_px = shift_sum / stats.moved as f32;
    }
    Ok(stats)
}

/// Farthest a width measurement looks for the vessel's edge, pixels (vessels up to about
/// `2·MAX_WIDTH_RADIUS_PX` wide are measured; wider ones read as that).
pub const MAX_WIDTH_RADIUS_PX: usize = 16;

/// Sets the width of every point of `paths` from the vessel `mask`: `2·d − 1` pixels, `d` the
/// distance from the point to the nearest pixel outside the mask (a vessel `w` pixels across,
/// centred on the point, has its first outside pixel centres at `(w + 1)/2`); at least 1. Pixels
/// beyond the image are not outside. Points with no outside pixel within [`MAX_WIDTH_RADIUS_PX`]
/// get `2·MAX_WIDTH_RADIUS_PX`; points off the mask the smallest width, 1.
///
/// Work: per point, the square rings around it out to one beyond the nearest outside pixel
/// found (at most `(2·MAX_WIDTH_RADIUS_PX + 1)²` pixels).
pub fn measure_widths<const W: usize, const H: usize>(paths: &mut PathSet, mask: &Mask<W, H>) {
    for i in 0..paths.num_paths() {
        let s = paths.path_start(i);
        let n = paths.path(i).len();
        for q in 0..n {
            let p = paths.all_points()[s + q];
            let w = match squared_distance_to_outside(mask, p) {
                Some(best) => (2.0 * libm::sqrtf(best) - 1.0).max(1.0),
                None => 2.0 * MAX_WIDTH_RADIUS_PX as f32,
            };
            paths.widths_mut(i)[q] = w;
        }
    }
}

/// The squared distance from `p` to the nearest pixel centre outside `mask` (pixels beyond the
/// image are not outside: a vessel leaving the frame is as wide there), searched in square
/// rings around `p`'s pixel out to [`MAX_WIDTH_RADIUS_PX`]; `None` when there is none.
fn squared_distance_to_outside<const W: usize, const H: usize>(
    mask: &Mask<W, H>,
    p: [f32; 2],
) -> Option<f32> {
    let (cx, cy) = (libm::roundf(p[0]) as isize, libm::roundf(p[1]) as isize);
    let outside = |x: isize, y: isize| {
        x >= 0 && y >= 0 && x < W as isize && y < H as isize && !mask.row(y as usize)[x as usize]
    };
    let mut best = f32::INFINITY;
    for d in 0..=MAX_WIDTH_RADIUS_PX as isize {
        // A pixel of ring `d` lies at least `d − ½` from the point.
        let near = d as f32 - 0.5;
        if near > 0.0 && near * near > best {
            break;
        }
        for (x, y) in Ring::new(cx, cy, d) {
            if outside(x, y) {
                let (dx, dy) = (x as f32 - p[0], y as f32 - p[1]);
                best = best.min(dx * dx + dy * dy);
            }
        }
    }
    best.is_finite().then_some(best)
}

/// The pixels of the square ring at Chebyshev distance `d` around `(cx, cy)`.
struct Ring {
    cx: isize,
    cy: isize,
    d: isize,
    k: isize,
}

impl Ring {
    fn new(cx: isize, cy: isize, d: isize) -> Self {
        Self { cx, cy, d, k: 0 }
    }
}

impl Iterator for Ring {
    type Item = (isize, isize);

    fn next(&mut self) -> Option<(isize, isize)> {
        let d = self.d;
        if d == 0 {
            self.d = -1;
            return Some((self.cx, self.cy));
        }
        if d < 0 || self.k >= 8 * d {
            return None;
        }
        // Walk the ring's 8·d pixels: top row left to right, right column down, bottom row
        // right to left, left column up.
        let k = self.k;
        self.k += 1;
        let side = 2 * d;
        let (x, y) = match k / side {
            0 => (-d + k, -d),
            1 => (d, -d + (k - side)),
            2 => (d - (k - 2 * side), d),
            _ => (-d, d - (k - 3 * side)),
        };
        Some((self.cx + x, self.cy + y))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::Image;
    use crate::paths::NodeKind;

    const N: usize = 64;

    fn ws() -> Box<RefineWorkspace> {
        Box::new(RefineWorkspace::new())
    }

    /// [`refine_paths`] in a fresh workspace.
    fn refine(
        input: &PathSet,
        img: &ImageF32<N, N>,
        mask: Option<&Mask<N, N>>,
        params: &RefineParams,
        out: &mut PathSet,
    ) -> RefineStats {
        refine_paths(input, img, mask, params, &mut ws(), out).unwrap()
    }

    /// [`refine_paths`] with the defaults and no mask (no tip extension).
    fn plain(input: &PathSet, img: &ImageF32<N, N>, out: &mut PathSet) -> RefineStats {
        refine(input, img, None, &RefineParams::DEFAULT, out)
    }

    /// A bright Gaussian ridge along `v = v0 + slope·u`, of standard deviation `sigma` px.
    fn ridge(v0: f32, slope: f32, sigma: f32) -> Box<ImageF32<N, N>> {
        let mut img = Box::new(Image::filled(0.1f32));
        for y in 0..N {
            for x in 0..N {
                let d = (y as f32 - (v0 + slope * x as f32)) / libm::sqrtf(1.0 + slope * slope);
                img.set(x, y, 0.1 + libm::expf(-0.5 * d * d / (sigma * sigma)));
            }
        }
        img
    }

    fn pixel_path(v0: f32, slope: f32) -> PathSet {
        let mut p = PathSet::new();
        let pts: std::vec::Vec<[f32; 2]> = (4..60)
            .map(|u| [u as f32, libm::roundf(v0 + slope * u as f32)])
            .collect();
        p.push(&pts, NodeKind::Endpoint, NodeKind::Endpoint)
            .unwrap();
        p
    }

    fn mean_error(p: &PathSet, v0: f32, slope: f32) -> f32 {
        let pts = p.path(0);
        let e: f32 = pts
            .iter()
            .map(|q| (q[1] - (v0 + slope * q[0])).abs() / libm::sqrtf(1.0 + slope * slope))
            .sum();
        e / pts.len() as f32
    }

    #[test]
    fn moves_pixel_paths_onto_the_ridge() {
        for (v0, slope, sigma) in [(30.3, 0.0, 1.0), (20.0, 0.37, 1.5), (12.6, 0.71, 2.5)] {
            let img = ridge(v0, slope, sigma);
            let input = pixel_path(v0, slope);
            let mut out = PathSet::new();
            let st = plain(&input, &img, &mut out);
            let (before, after) = (mean_error(&input, v0, slope), mean_error(&out, v0, slope));
            assert!(after < 0.08, "{v0} {slope}: {before} -> {after}");
            assert!(after < before * 0.5 || before < 0.05, "{before} -> {after}");
            assert!(st.moved > st.kept);
            assert_eq!(out.ends(0), input.ends(0));
            assert_eq!(out.path(0).len(), input.path(0).len());
        }
    }

    #[test]
    fn flat_image_and_bad_params_keep_points() {
        let img = Box::new(Image::<f32, N, N>::filled(0.5));
        let input = pixel_path(30.0, 0.2);
        let mut out = PathSet::new();
        let st = plain(&input, &img, &mut out);
        assert_eq!(st.moved, 0);
        let bad = RefineParams {
            step_px: f32::NAN,
            ..RefineParams::DEFAULT
        };
        let img = ridge(30.3, 0.0, 1.0);
        let st = refine(&input, &img, None, &bad, &mut out);
        assert_eq!(st.moved, 0);
        assert_eq!(out.path(0), input.path(0));
    }

    #[test]
    fn far_ridges_are_not_followed() {
        // The path lies 4 px off a ridge: beyond max_shift, the points stay.
        let img = ridge(34.0, 0.0, 1.0);
        let input = pixel_path(30.0, 0.0);
        let mut out = PathSet::new();
        let st = plain(&input, &img, &mut out);
        assert_eq!(st.moved, 0);
    }

    /// A horizontal band of the mask, rows `y0..y0 + w`, columns `x0..x1`; its ridge image.
    fn band(y0: usize, w: usize, x0: usize, x1: usize) -> (Box<Mask<N, N>>, Box<ImageF32<N, N>>) {
        let mut mask: Box<Mask<N, N>> = Box::new(Mask::filled(false));
        for y in y0..y0 + w {
            for x in x0..x1 {
                mask.set(x, y, true);
            }
        }
        let img = ridge(y0 as f32 + (w as f32 - 1.0) / 2.0, 0.0, w as f32 / 4.0);
        (mask, img)
    }

    /// The band's middle row from `u0` to `u1` (inclusive) as a path with the given ends.
    fn middle(v: f32, u0: usize, u1: usize, ends: [NodeKind; 2]) -> PathSet {
        let mut p = PathSet::new();
        p.push_iter((u0..=u1).map(|u| [u as f32, v]), ends[0], ends[1])
            .unwrap();
        p
    }

    #[test]
    fn tips_are_extended_by_their_share_of_the_radius_and_junctions_are_not() {
        // A band 11 px across (radius: 6 px from the middle row to the first outside pixel),
        // columns 10..54; a thinned skeleton stops about a radius short of each end.
        let (mask, img) = band(20, 11, 10, 54);
        let input = middle(25.0, 16, 47, [NodeKind::Endpoint, NodeKind::Junction]);
        let mut out = PathSet::new();
        let st = refine(&input, &img, Some(&*mask), &RefineParams::DEFAULT, &mut out);
        // 0.7 · 6 = 4.2 → 4 points before the start, none after the junction end.
        let p = out.path(0);
        assert_eq!(p.len(), input.path(0).len() + 4, "{p:?}");
        assert_eq!(st.tip_points, 4);
        assert!(
            (p[0][0] - 12.0).abs() < 1e-4 && (p[0][1] - 25.0).abs() < 0.05,
            "{:?}",
            p[0]
        );
        assert!((p[p.len() - 1][0] - 47.0).abs() < 1e-4);
        assert_eq!(out.ends(0), input.ends(0));
        // Both ends tips: both extended. Without a mask, or with the share 0: none.
        let input = middle(25.0, 16, 47, [NodeKind::Endpoint; 2]);
        refine(&input, &img, Some(&*mask), &RefineParams::DEFAULT, &mut out);
        assert_eq!(out.path(0).len(), input.path(0).len() + 8);
        let off = RefineParams {
            tip_extension: 0.0,
            ..RefineParams::DEFAULT
        };
        for (m, params) in [(None, RefineParams::DEFAULT), (Some(&*mask), off)] {
            let st = refine(&input, &img, m, &params, &mut out);
            assert_eq!((out.path(0).len(), st.tip_points), (input.path(0).len(), 0));
        }
    }

    #[test]
    fn tip_extensions_stop_at_the_mask_edge_the_image_border_and_the_capacity() {
        // The path's end 2 px from the band's end: a share of 3 radii would be 18 px, the mask
        // allows 2 (columns 48 and 49).
        let (mask, img) = band(20, 11, 10, 50);
        let input = middle(25.0, 16, 47, [NodeKind::Junction, NodeKind::Endpoint]);
        let far = RefineParams {
            tip_extension: 3.0,
            max_tip_extension_px: 40,
            ..RefineParams::DEFAULT
        };
        let mut out = PathSet::new();
        refine(&input, &img, Some(&*mask), &far, &mut out);
        let p = out.path(0);
        assert_eq!(p.len(), input.path(0).len() + 2);
        assert!((p[p.len() - 1][0] - 49.0).abs() < 1e-4);
        // At most `max_tip_extension_px`.
        let capped = RefineParams {
            max_tip_extension_px: 1,
            ..far
        };
        refine(&input, &img, Some(&*mask), &capped, &mut out);
        assert_eq!(out.path(0).len(), input.path(0).len() + 1);
        // A band running off the image: the extension stops at the border.
        let (mask, img) = band(20, 11, 0, N);
        refine(&input, &img, Some(&*mask), &far, &mut out);
        let p = out.path(0);
        assert!(
            (p[p.len() - 1][0] - (N - 1) as f32).abs() < 1e-4,
            "{:?}",
            p[p.len() - 1]
        );
        // Paths that fill the set leave no room: no extension, no error.
        let mut full = PathSet::new();
        let per = MAX_PATH_POINTS / 4;
        for _ in 0..4 {
            full.push_iter(
                (0..per).map(|i| [16.0 + (i % 30) as f32, 25.0 + (i / 30 % 2) as f32]),
                NodeKind::Endpoint,
                NodeKind::Endpoint,
            )
            .unwrap();
        }
        let st = refine(&full, &img, Some(&*mask), &far, &mut out);
        assert_eq!((out.num_points(), st.tip_points), (MAX_PATH_POINTS, 0));
    }

    #[test]
    fn widths_are_read_across_the_vessel() {
        // Horizontal bars 1, 4 and 9 pixels thick, each with a path along its middle.
        let mut mask: Box<Mask<N, N>> = Box::new(Mask::filled(false));
        let bars = [(8usize, 1usize), (20, 4), (40, 9)];
        let mut paths = PathSet::new();
        for &(y0, w) in &bars {
            for y in y0..y0 + w {
                for x in 5..55 {
                    mask.set(x, y, true);
                }
            }
            let v = y0 as f32 + (w as f32 - 1.0) / 2.0;
            paths
                .push_iter(
                    (10..50).map(|x| [x as f32, v]),
                    NodeKind::Endpoint,
                    NodeKind::Endpoint,
                )
                .unwrap();
        }
        assert!(paths.widths(0).iter().all(|&w| w == 0.0), "unknown before");
        measure_widths(&mut paths, &mask);
        for (i, &(_, w)) in bars.iter().enumerate() {
            for &m in paths.widths(i) {
                assert!((m - w as f32).abs() <= 0.5, "bar {w}: measured {m}");
            }
        }
        // A path off the mask reads the smallest width; one inside a region wider than the
        // search reads the largest.
        let mut off = PathSet::new();
        off.push(
            &[[30.0, 2.0], [31.0, 2.0]],
            NodeKind::Endpoint,
            NodeKind::Endpoint,
        )
        .unwrap();
        measure_widths(&mut off, &mask);
        assert_eq!(off.widths(0), &[1.0, 1.0]);
        let full: Box<Mask<N, N>> = Box::new(Mask::filled(true));
        measure_widths(&mut off, &full);
        assert_eq!(off.widths(0)[0], 2.0 * MAX_WIDTH_RADIUS_PX as f32);
    }

    #[test]
    fn rings_cover_each_pixel_once() {
        let mut seen = [[0u8; 11]; 11];
        for d in 0..=5 {
            for (x, y) in Ring::new(5, 5, d) {
                seen[y as usize][x as usize] += 1;
                assert_eq!((x - 5).abs().max((y - 5).abs()), d);
            }
        }
        assert!(seen.iter().flatten().all(|&c| c == 1));
    }
}

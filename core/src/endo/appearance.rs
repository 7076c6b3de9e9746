//! Appearance cue `P_k`, `P_t` (paper B, "Tissue appearance"): kidney and tumour from local
//! colour histograms and texture, through a random forest given as flat arrays.
//!
//! Features of a pixel, over the `(2r+1)²` window around it (clipped at the frame border):
//! normalised histograms (`APPEARANCE_BINS` bins each) of normalised `r, g, b` (`c / (R+G+B)`)
//! and of BT.601 full-range `Y, Cb, Cr`, then the standard deviation of `Y` and the mean
//! gradient magnitude of `Y` (8-bit units), then the normalised histograms of the pixels' local
//! binary patterns ([`lbp_code`], `APPEARANCE_LBP_BINS` bins) on the rings at distance 1 and 2
//! (`APPEARANCE_LBP_RINGS`), [`APPEARANCE_FEATURES`] values in all. The local binary patterns (Ojala, Pietikäinen and Mäenpää 2002, rotation-invariant
//! uniform codes of the 8-neighbourhood) describe texture by the order of neighbouring
//! brightnesses only, so they do not change with the illumination's gain and offset (shading
//! across a curved organ, a veil of smoke) as the standard deviation and gradient do.
//! The forest is evaluated on a grid of step `stride` and bilinearly upsampled, so the work is
//! `W·H + (W/stride)·(H/stride)·((2r+1)² + trees·depth)` (`Y` and the local binary patterns
//! are computed once per pixel, in the workspace), the same for every frame.
//!
//! The forest ([`Forest`]) borrows flat node arrays, as a host-side trainer exports them
//! (scikit-learn's `tree_` layout): per node a feature index (`LEAF` at leaves), a threshold
//! (go left when `x[feature] <= threshold`), left and right children (each greater than its
//! parent, so every walk ends) and class probabilities, read at leaves.

use super::Rgb8;
use crate::config::{
    APPEARANCE_BINS, APPEARANCE_CHANNELS, APPEARANCE_FEATURES, APPEARANCE_LBP_BINS,
    APPEARANCE_LBP_RINGS, APPEARANCE_TEXTURE_FEATURES, MAX_APPEARANCE_RADIUS, MAX_TREE_DEPTH,
    TISSUE_CLASSES,
};
use crate::image::{Image, ImageF32};
use core::fmt;

/// Index of the first bin of the local binary pattern histograms in a feature vector (ring
/// `k`'s histogram starts at `LBP_FIRST + k · APPEARANCE_LBP_BINS`).
pub const LBP_FIRST: usize = APPEARANCE_CHANNELS * APPEARANCE_BINS + APPEARANCE_TEXTURE_FEATURES;

/// Feature index marking a leaf node.
pub const LEAF: u16 = u16::MAX;

/// Parameters of the appearance cue.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct AppearanceParams {
    /// Radius of the feature window, pixels (default 7: 15×15), at most `MAX_APPEARANCE_RADIUS`.
    pub radius: usize,
    /// Step of the grid the forest is evaluated on, pixels (default 4), `1..=radius+1`
    /// so that windows of neighbouring grid points overlap.
    pub stride: usize,
}

impl AppearanceParams {
    /// The defaults (see each field).
    pub const fn new() -> Self {
        Self {
            radius: 7,
            stride: 4,
        }
    }
}

impl Default for AppearanceParams {
    fn default() -> Self {
        Self::new()
    }
}

/// Why the appearance cue refused its input.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum AppearanceError {
    /// Radius above `MAX_APPEARANCE_RADIUS`, or stride 0 or above `radius + 1`.
    InvalidParams,
    /// The forest's arrays differ in length, or it has no tree.
    ForestShape,
    /// A node names a feature, child or root out of range, a child not after its parent, or a
    /// non-finite threshold or probability.
    ForestNode {
        /// Index of the offending node (or root).
        node: usize,
    },
    /// A walk went deeper than `MAX_TREE_DEPTH`.
    TooDeep,
}

impl fmt::Display for AppearanceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::InvalidParams => f.write_str("invalid appearance parameters"),
            Self::ForestShape => f.write_str("forest arrays differ in length or hold no tree"),
            Self::ForestNode { node } => write!(f, "forest node {node} is malformed"),
            Self::TooDeep => write!(f, "forest deeper than {MAX_TREE_DEPTH}"),
        }
    }
}

impl core::error::Error for AppearanceError {}

/// A random forest over [`APPEARANCE_FEATURES`] features and [`TISSUE_CLASSES`] classes, as
/// flat node arrays (see the module docs). Build it with [`Forest::new`], which checks it.
#[derive(Debug, Clone, Copy)]
pub struct Forest<'a> {
    feature: &'a [u16],
    threshold: &'a [f32],
    left: &'a [u32],
    right: &'a [u32],
    value: &'a [[f32; TISSUE_CLASSES]],
    roots: &'a [u32],
}

impl<'a> Forest<'a> {
    /// Checks and wraps the node arrays; `roots` holds the first node of each tree.
    pub fn new(
        feature: &'a [u16],
        threshold: &'a [f32],
        left: &'a [u32],
        right: &'a [u32],
        value: &'a [[f32; TISSUE_CLASSES]],
        roots: &'a [u32],
    ) -> Result<Self, AppearanceError> {
        let n = feature.len();
        if roots.is_empty()
            || threshold.len() != n
            || left.len() != n
            || right.len() != n
            || value.len() != n
        {
            return Err(AppearanceError::ForestShape);
        }
        for (k, &r) in roots.iter().enumerate() {
            if r as usize >= n {
                return Err(AppearanceError::ForestNode { node: k });
            }
        }
        for i in 0..n {
            let bad = if feature[i] == LEAF {
                value[i].iter().any(|v| !v.is_finite())
            } else {
                let (l, r) = (left[i] as usize, right[i] as usize);
                feature[i] as usize >= APPEARANCE_FEATURES
                    || !threshold[i].is_finite()
                    || l <= i
                    || r <= i
                    || l >= n
                    || r >= n
            };
            if bad {
                return Err(AppearanceError::ForestNode { node: i });
            }
        }
        Ok(Self {
            feature,
            threshold,
            left,
            right,
            value,
            roots,
        })
    }

    /// Number of trees.
    pub fn trees(&self) -> usize {
        self.roots.len()
    }

    /// Class probabilities of one feature vector: the mean of the trees' leaf values.
    pub fn predict(
        &self,
        x: &[f32; APPEARANCE_FEATURES],
    ) -> Result<[f32; TISSUE_CLASSES], AppearanceError> {
        let mut acc = [0.0f32; TISSUE_CLASSES];
        for &root in self.roots {
            let mut i = root as usize;
            let mut steps = 0;
            while self.feature[i] != LEAF {
                if steps == MAX_TREE_DEPTH {
                    return Err(AppearanceError::TooDeep);
                }
                steps += 1;
                i = if x[self.feature[i] as usize] <= self.threshold[i] {
                    self.left[i] as usize
                } else {
                    self.right[i] as usize
                };
            }
            for (a, v) in acc.iter_mut().zip(&self.value[i]) {
                *a += v;
            }
        }
        let inv = 1.0 / self.roots.len() as f32;
        Ok(acc.map(|a| a * inv))
    }
}

/// BT.601 full-range `(Y, Cb, Cr)` of a pixel, each in `[0, 255]`.
#[inline]
pub fn ycbcr(c: Rgb8) -> [f32; 3] {
    let (r, g, b) = (c[0] as f32, c[1] as f32, c[2] as f32);
    [
        0.299 * r + 0.587 * g + 0.114 * b,
        128.0 - 0.168_736 * r - 0.331_264 * g + 0.5 * b,
        128.0 + 0.5 * r - 0.418_688 * g - 0.081_312 * b,
    ]
}

#[inline]
fn bin(v: f32, full: f32) -> usize {
    ((v / full * APPEARANCE_BINS as f32) as usize).min(APPEARANCE_BINS - 1)
}

/// Offsets of the 8 neighbours of a local binary pattern, in order around the ring.
const LBP_RING: [(isize, isize); 8] = [
    (1, 0),
    (1, 1),
    (0, 1),
    (-1, 1),
    (-1, 0),
    (-1, -1),
    (0, -1),
    (1, -1),
];

/// The rotation-invariant uniform local binary pattern of pixel `(x, y)` on `Y`, in
/// `0..APPEARANCE_LBP_BINS`: with the 8 neighbours at `distance` (the ring of offsets
/// `(±d, 0), (0, ±d), (±d, ±d)`; replicated at the frame border) marked 1
/// where `Y` is at least the centre's, the count of 1s if the ring has at most two 0/1
/// transitions, else `APPEARANCE_LBP_BINS - 1`.
pub fn lbp_code<const W: usize, const H: usize>(
    frame: &Image<Rgb8, W, H>,
    x: usize,
    y: usize,
    distance: usize,
) -> usize {
    lbp_code_of(|xx, yy| luma(frame, xx, yy), (W, H), (x, y), distance)
}

/// The codes of pixel `(x, y)` on the rings at distance `1..=APPEARANCE_LBP_RINGS`.
#[inline]
fn lbp_codes(
    luma: impl Fn(usize, usize) -> f32,
    size: (usize, usize),
    at: (usize, usize),
) -> [u8; APPEARANCE_LBP_RINGS] {
    core::array::from_fn(|k| lbp_code_of(&luma, size, at, k + 1) as u8)
}

#[inline]
fn luma<const W: usize, const H: usize>(frame: &Image<Rgb8, W, H>, x: usize, y: usize) -> f32 {
    ycbcr(frame.get(x, y).unwrap_or([0; 3]))[0]
}

/// [`lbp_code`] on any `Y` of a `w × h` frame.
#[inline]
fn lbp_code_of(
    luma: impl Fn(usize, usize) -> f32,
    (w, h): (usize, usize),
    (x, y): (usize, usize),
    distance: usize,
) -> usize {
    let centre = luma(x, y);
    let mut bits = [false; 8];
    for (b, &(dx, dy)) in bits.iter_mut().zip(&LBP_RING) {
        let d = distance as isize;
        let xx = x.saturating_add_signed(dx * d).min(w - 1);
        let yy = y.saturating_add_signed(dy * d).min(h - 1);
        *b = luma(xx, yy) >= centre;
    }
    let ones = bits.iter().filter(|&&b| b).count();
    let transitions = (0..8).filter(|&i| bits[i] != bits[(i + 1) % 8]).count();
    if transitions <= 2 {
        ones
    } else {
        APPEARANCE_LBP_BINS - 1
    }
}

/// The features of pixel `(x, y)` over a `(2r+1)²` window (see the module docs).
pub fn features<const W: usize, const H: usize>(
    frame: &Image<Rgb8, W, H>,
    x: usize,
    y: usize,
    radius: usize,
    out: &mut [f32; APPEARANCE_FEATURES],
) {
    window_features(
        frame,
        |xx, yy| luma(frame, xx, yy),
        |xx, yy| lbp_codes(|a, b| luma(frame, a, b), (W, H), (xx, yy)),
        (x, y, radius),
        out,
    );
}

/// [`features`], reading `Y` and the local binary patterns through `luma` and `code` (computed
/// on the fly, or looked up in a workspace: the same values either way).
fn window_features<const W: usize, const H: usize>(
    frame: &Image<Rgb8, W, H>,
    luma: impl Fn(usize, usize) -> f32,
    code: impl Fn(usize, usize) -> [u8; APPEARANCE_LBP_RINGS],
    (x, y, radius): (usize, usize, usize),
    out: &mut [f32; APPEARANCE_FEATURES],
) {
    out.fill(0.0);
    let r = radius.min(MAX_APPEARANCE_RADIUS);
    let (mut n, mut sy, mut syy, mut sgrad) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
    for yy in y.saturating_sub(r)..(y + r + 1).min(H) {
        for xx in x.saturating_sub(r)..(x + r + 1).min(W) {
            let c = frame.get(xx, yy).unwrap_or([0; 3]);
            let sum = c[0] as u32 + c[1] as u32 + c[2] as u32;
            for k in 0..3 {
                let nc = if sum == 0 {
                    1.0 / 3.0
                } else {
                    c[k] as f32 / sum as f32
                };
                out[k * APPEARANCE_BINS + bin(nc, 1.0)] += 1.0;
            }
            let yc = ycbcr(c);
            for k in 0..3 {
                out[(3 + k) * APPEARANCE_BINS + bin(yc[k], 256.0)] += 1.0;
            }
            let gx = 0.5 * (luma((xx + 1).min(W - 1), yy) - luma(xx.saturating_sub(1), yy));
            let gy = 0.5 * (luma(xx, (yy + 1).min(H - 1)) - luma(xx, yy.saturating_sub(1)));
            sgrad += libm::sqrtf(gx * gx + gy * gy);
            for (k, &c) in code(xx, yy).iter().enumerate() {
                let c = (c as usize).min(APPEARANCE_LBP_BINS - 1);
                out[LBP_FIRST + k * APPEARANCE_LBP_BINS + c] += 1.0;
            }
            sy += yc[0];
            syy += yc[0] * yc[0];
            n += 1.0;
        }
    }
    if n == 0.0 {
        return;
    }
    let hist = 6 * APPEARANCE_BINS;
    for v in out[..hist].iter_mut() {
        *v /= n;
    }
    let mean = sy / n;
    out[hist] = libm::sqrtf((syy / n - mean * mean).max(0.0));
    out[hist + 1] = sgrad / n;
    for v in out[LBP_FIRST..].iter_mut() {
        *v /= n;
    }
}

/// Scratch memory of the appearance cue: `Y` and the local binary pattern of every pixel
/// (computed once per frame, where each pixel lies in the windows of about `((2r+1)/stride)²`
/// grid points) and the forest's output on the grid.
pub struct AppearanceWorkspace<const W: usize, const H: usize> {
    luma: ImageF32<W, H>,
    lbp: Image<[u8; APPEARANCE_LBP_RINGS], W, H>,
    grid_k: ImageF32<W, H>,
    grid_t: ImageF32<W, H>,
}

impl<const W: usize, const H: usize> AppearanceWorkspace<W, H> {
    /// An empty workspace. Usable in a `static`; all-zero bits are the same value.
    pub const fn new() -> Self {
        Self {
            luma: Image::filled(0.0),
            lbp: Image::filled([0; APPEARANCE_LBP_RINGS]),
            grid_k: Image::filled(0.0),
            grid_t: Image::filled(0.0),
        }
    }
}

impl<const W: usize, const H: usize> AppearanceWorkspace<W, H> {
    /// Fills `luma` and `lbp` from `frame`.
    fn prepare(&mut self, frame: &Image<Rgb8, W, H>) {
        for y in 0..H {
            for x in 0..W {
                self.luma.set(x, y, luma(frame, x, y));
            }
        }
        for y in 0..H {
            for x in 0..W {
                let c = lbp_codes(|a, b| self.luma.get(a, b).unwrap_or(0.0), (W, H), (x, y));
                self.lbp.set(x, y, c);
            }
        }
    }

    /// [`features`] of `frame`, which [`Self::prepare`] was last given.
    fn features(
        &self,
        frame: &Image<Rgb8, W, H>,
        x: usize,
        y: usize,
        radius: usize,
        out: &mut [f32; APPEARANCE_FEATURES],
    ) {
        window_features(
            frame,
            |a, b| self.luma.get(a, b).unwrap_or(0.0),
            |a, b| self.lbp.get(a, b).unwrap_or([0; APPEARANCE_LBP_RINGS]),
            (x, y, radius),
            out,
        );
    }
}

impl<const W: usize, const H: usize> Default for AppearanceWorkspace<W, H> {
    fn default() -> Self {
        Self::new()
    }
}

/// `P_k` (class 1, kidney) and `P_t` (class 2, tumour) of a frame, in `[0, 1]`: the forest on
/// the grid of step `stride`, bilinearly upsampled.
pub fn tissue_probabilities<const W: usize, const H: usize>(
    frame: &Image<Rgb8, W, H>,
    forest: &Forest<'_>,
    params: &AppearanceParams,
    ws: &mut AppearanceWorkspace<W, H>,
    p_kidney: &mut ImageF32<W, H>,
    p_tumour: &mut ImageF32<W, H>,
) -> Result<(), AppearanceError> {
    let s = params.stride;
    if params.radius > MAX_APPEARANCE_RADIUS || s == 0 || s > params.radius + 1 {
        return Err(AppearanceError::InvalidParams);
    }
    let (gw, gh) = ((W - 1) / s + 1, (H - 1) / s + 1);
    ws.prepare(frame);
    let mut f = [0.0f32; APPEARANCE_FEATURES];
    for gy in 0..gh {
        for gx in 0..gw {
            ws.features(frame, gx * s, gy * s, params.radius, &mut f);
            let p = forest.predict(&f)?;
            ws.grid_k.set(gx, gy, p[1]);
            ws.grid_t.set(gx, gy, p[2]);
        }
    }
    for (grid, out) in [(&ws.grid_k, p_kidney), (&ws.grid_t, p_tumour)] {
        for y in 0..H {
            let fy = y as f32 / s as f32;
            let y0 = (fy as usize).min(gh - 1);
            let y1 = (y0 + 1).min(gh - 1);
            let ty = fy - y0 as f32;
            for x in 0..W {
                let fx = x as f32 / s as f32;
                let x0 = (fx as usize).min(gw - 1);
                let x1 = (x0 + 1).min(gw - 1);
                let tx = fx - x0 as f32;
                let g = |a: usize, b: usize| grid.get(a, b).unwrap_or(0.0);
                let top = g(x0, y0) * (1.0 - tx) + g(x1, y0) * tx;
                let bot = g(x0, y1) * (1.0 - tx) + g(x1, y1) * tx;
                out.set(x, y, (top * (1.0 - ty) + bot * ty).clamp(0.0, 1.0));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
#[path = "appearance_tests.rs"]
mod tests;

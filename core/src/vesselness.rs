//! Multiscale Hessian vesselness (Frangi et al. 1998) of bright, tubular structures.
//!
//! At each scale `σ` the image is smoothed by a Gaussian (separable, truncated at
//! `truncate · σ`, reflected borders), the Hessian is taken by central differences and
//! normalised by `σ²`, and its eigenvalues `|λ1| ≤ |λ2|` give Frangi's measure
//! `V = exp(−R_b² / 2β²) · (1 − exp(−S² / 2c²))` with `R_b = |λ1| / |λ2|`, `S² = λ1² + λ2²`,
//! and `V = 0` where `λ2 > 0` (a dark structure). `c` is half the largest `S` of the scale unless
//! set, as in scikit-image's `frangi`; with [`FrangiParams::c_relative`] it is a multiple of the
//! scale's median `S` over the view instead (sampled before the scale's pass, bounded below by
//! [`FrangiParams::c_min`]), so the answer is relative to the view's own background structure.
//! With [`FrangiParams::noise_radius`] the `c` of each pixel is further multiplied by its local
//! noise gain ([`crate::noise_map`]), so that regions whose noise the de-haze amplified do not
//! answer like vessels. The response is the maximum over the scales.
//!
//! Scales come from the expected vessel widths: a bar of width `w` answers most strongly at
//! `σ = w / (2√3)`; [`FrangiParams`] spaces the scales geometrically between the narrowest
//! and widest expected vessel.
//!
//! On x86-64 CPUs with AVX2 the filter runs compiled for them, with the same bits
//! ([`crate::isa`]).

use crate::config::{MAX_C_SAMPLES, MAX_GAUSSIAN_RADIUS, MAX_VESSELNESS_SCALES};
use crate::image::{ImageF32, Mask};
#[cfg(target_arch = "x86_64")]
use crate::isa::Avx2;
use crate::isa::{Isa, VECTOR_LANES};
use crate::noise_map::{inverse_gain_squared, GainScratch};
use core::fmt;

/// Errors of the vesselness filter.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum VesselnessError {
    /// The widths, scale count, `β`, `c` or truncation are out of range, or the widest scale's
    /// kernel exceeds [`MAX_GAUSSIAN_RADIUS`] or the image.
    BadParams,
    /// The input has a NaN or infinite pixel.
    NonFinite,
}

impl fmt::Display for VesselnessError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::BadParams => "vesselness parameter out of range",
            Self::NonFinite => "input has a NaN or infinite pixel",
        })
    }
}

impl core::error::Error for VesselnessError {}

/// Parameters of the vesselness filter.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct FrangiParams {
    /// Narrowest expected vessel, pixels of the working image. Default 2.5.
    pub min_width_px: f32,
    /// Widest expected vessel, pixels. Default 12.
    pub max_width_px: f32,
    /// Number of scales, 1 to [`MAX_VESSELNESS_SCALES`]. Default 4.
    pub scales: usize,
    /// Frangi's `β` (sensitivity to blobs). Default 0.5.
    pub beta: f32,
    /// Frangi's `c` (sensitivity to structure); 0 takes half the largest `S` of each scale
    /// (scikit-image's default, which lifts noise to the level of vessels in a view without any).
    /// Default 0.1, for enhanced views in `[0, 1]`.
    pub c: f32,
    /// When above 0, `c` of each scale is this multiple of the median `S` of that scale over the
    /// view (pixels not excluded, sampled on a grid of at most [`MAX_C_SAMPLES`] points): the
    /// answer is then relative to the view's own background structure (noise, clutter, the
    /// contrast of the equalisation), as a robust form of scikit-image's half-the-largest-`S`
    /// default. `c` then only sets the plain answer reported in [`FrangiStats::peak_plain`].
    /// 0 turns it off. Default 0 (plain Frangi, as scikit-image).
    pub c_relative: f32,
    /// Lower bound of the relative `c` (so that a view of little structure does not have its
    /// noise lifted to the level of vessels, the weakness of scikit-image's relative default).
    /// Default 0.
    pub c_min: f32,
    /// Gaussian kernel truncation, in `σ`. Default 3.
    pub truncate: f32,
    /// Sensitivity `κ` of the off-centre penalty `exp(−R_g² / 2κ²)`, `R_g = σ·|∇I| / √(S²/2)` (about `σ·|∇I| / |λ2|`), which
    /// suppresses the answer beside step edges (the flanks of wide bright bars); 0 turns it off
    /// (plain Frangi, as scikit-image). Default 0.
    pub kappa: f32,
    /// From this `σ` on, second derivatives are central differences of central differences
    /// (5-point) instead of the 3-point stencil; both approximate the Gaussian derivatives of
    /// scikit-image, each best in its range. Default 2.
    pub wide_stencil_sigma: f32,
    /// When above 0, `c` of each pixel is multiplied by the local noise gain of
    /// [`crate::noise_map`] (the noise in a `(2r+1)²` window against the view's median noise,
    /// at least 1), so that regions whose noise the de-haze or a low dose amplified answer
    /// like the rest of the view. The plain answer ([`FrangiStats::peak_plain`]) is not
    /// adapted. 0 turns it off. Default 0 (plain Frangi, as scikit-image).
    pub noise_radius: usize,
    /// Largest local noise gain, at least 1. Default 8.
    pub noise_max_gain: f32,
}

impl FrangiParams {
    /// The documented defaults.
    pub const fn new() -> Self {
        Self {
            min_width_px: 2.5,
            max_width_px: 12.0,
            scales: 4,
            beta: 0.5,
            c: 0.1,
            c_relative: 0.0,
            c_min: 0.0,
            truncate: 3.0,
            kappa: 0.0,
            wide_stencil_sigma: 2.0,
            noise_radius: 0,
            noise_max_gain: 8.0,
        }
    }

    /// The Gaussian scale of scale index `k`.
    pub fn sigma(&self, k: usize) -> f32 {
        let s0 = self.min_width_px / (2.0 * libm::sqrtf(3.0));
        if self.scales <= 1 {
            return s0;
        }
        let ratio = self.max_width_px / self.min_width_px;
        s0 * libm::powf(ratio, k as f32 / (self.scales - 1) as f32)
    }

    fn radius(&self, sigma: f32) -> usize {
        libm::ceilf(self.truncate * sigma) as usize
    }

    fn valid<const W: usize, const H: usize>(&self) -> bool {
        if !(self.min_width_px > 0.0
            && self.max_width_px >= self.min_width_px
            && self.max_width_px.is_finite()
            && self.scales >= 1
            && self.scales <= MAX_VESSELNESS_SCALES
            && self.beta > 0.0
            && self.beta.is_finite()
            && self.c >= 0.0
            && self.c.is_finite()
            && self.c_relative >= 0.0
            && self.c_relative.is_finite()
            && self.c_min >= 0.0
            && self.c_min.is_finite()
            && self.kappa >= 0.0
            && self.kappa.is_finite()
            && self.truncate > 0.0
            && self.truncate <= 8.0
            && self.noise_max_gain >= 1.0
            && self.noise_max_gain.is_finite()
            && self.noise_radius < W.min(H))
        {
            return false;
        }
        let r = self.radius(self.sigma(self.scales - 1));
        (1..=MAX_GAUSSIAN_RADIUS).contains(&r) && r < W.min(H)
    }
}

impl Default for FrangiParams {
    fn default() -> Self {
        Self::new()
    }
}

/// Scratch memory of [`frangi`]: five frame-sized float images and the samples of the
/// relative `c`. All-zero is valid.
///
/// The five images are one array, aligned to 8 bytes, so that a stage that runs while the
/// filter is idle can see them as one block of memory ([`HessianWorkspace::lend`]).
#[repr(C)]
pub struct HessianWorkspace<const W: usize, const H: usize> {
    _align: [u64; 0],
    /// In order: `tmp`, `smooth`, `shape`, `strength` and `inv_gain2` (`1 / g²` of the local
    /// noise gain, see [`FrangiParams::noise_radius`]).
    pub(crate) images: [ImageF32<W, H>; 5],
    samples: [f32; MAX_C_SAMPLES],
}

/// What [`frangi_masked`] reports besides the response.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct FrangiStats {
    /// The strongest plain answer (at the fixed `c`, or half the largest `S` when `c` is 0) over
    /// the pixels not excluded: an absolute measure of the strongest ridge, also when the
    /// response itself is relative ([`FrangiParams::c_relative`]).
    pub peak_plain: f32,
    /// The `c` each scale used (the first `scales` are valid).
    pub c: [f32; MAX_VESSELNESS_SCALES],
}

impl<const W: usize, const H: usize> HessianWorkspace<W, H> {
    /// A zeroed workspace. Usable in a `static`.
    pub const fn new() -> Self {
        Self {
            _align: [],
            images: [const { ImageF32::filled(0.0) }; 5],
            samples: [0.0; MAX_C_SAMPLES],
        }
    }

    /// The five images as one block of bytes (`5 · W · H · 4`, starting 8-aligned), for a
    /// stage that runs while the filter is idle. The filter writes every image before it reads
    /// it, so what the borrower leaves there does not change its results.
    pub fn lend(&mut self) -> &mut [u8] {
        let rows: &mut [[[f32; W]; H]] =
            bytemuck::TransparentWrapper::peel_slice_mut(&mut self.images[..]);
        bytemuck::cast_slice_mut(rows)
    }
}

impl<const W: usize, const H: usize> Default for HessianWorkspace<W, H> {
    fn default() -> Self {
        Self::new()
    }
}

/// `e^x` for `x ≤ 0` (`x` is clamped into `[−87, 0]`, NaN counts as −87, so the result is at
/// least `e^−87 ≈ 1.6e−38`), by range reduction to `|r| ≤ ln2 / 2` and a degree-5 polynomial:
/// relative error below 1e-6, branch-free (it vectorises), several times faster than `libm::expf`.
#[inline]
pub fn exp_neg(x: f32) -> f32 {
    // Not `clamp`: `max` maps NaN to −87 where `clamp` would keep it.
    #[allow(clippy::manual_clamp)]
    let x = x.max(-87.0).min(0.0);
    let t = x * core::f32::consts::LOG2_E;
    // Round to nearest by the 1.5·2²³ trick: the integer lands in the low mantissa bits, so no
    // float-to-int conversion is needed (|t| ≤ 126 here).
    const MAGIC: f32 = 12_582_912.0;
    let shifted = t + MAGIC;
    let n_f = shifted - MAGIC;
    let n = shifted.to_bits() as i32 - MAGIC.to_bits() as i32;
    // ln 2 in two parts (Cody–Waite), so that r keeps its precision for large |n|.
    let r = (x - n_f * 0.693_145_75) - n_f * 1.428_606_8e-6;
    // Near-minimax degree 5 on |r| ≤ ln2/2 with p(0) = 1 (relative error below 2e-7 in f32).
    let p = 1.0
        + r * (0.999_999_7
            + r * (0.499_991_5 + r * (0.166_676_36 + r * (0.041_897_93 + r * 0.008_290_314))));
    // n ≥ −126 here, so the exponent field is a normal number.
    p * f32::from_bits(((n + 127) as u32) << 23)
}

/// `√x` for finite `x ≥ 0`, branch-free (it vectorises, where `libm::sqrtf`'s inline assembly
/// does not): the classic reciprocal-square-root estimate refined by three Newton steps, relative
/// error below 1e-6; `√0 = 0`.
#[inline]
pub fn sqrt_nonneg(x: f32) -> f32 {
    let x = x.max(0.0);
    let mut y = f32::from_bits(0x5f37_59df_u32.wrapping_sub(x.to_bits() >> 1));
    for _ in 0..3 {
        y *= 1.5 - 0.5 * x * y * y;
    }
    x * y
}

#[inline]
fn reflect(i: isize, n: usize) -> usize {
    let n = n as isize;
    let j = if i < 0 {
        -i - 1
    } else if i >= n {
        2 * n - i - 1
    } else {
        i
    };
    j.clamp(0, n - 1) as usize
}

/// Separable Gaussian smoothing of `src` into `out` (reflected borders), `radius ≤
/// MAX_GAUSSIAN_RADIUS` and `< min(W, H)` (checked by the caller).
#[inline(always)]
pub(crate) fn gaussian<const W: usize, const H: usize>(
    src: &ImageF32<W, H>,
    sigma: f32,
    radius: usize,
    tmp: &mut ImageF32<W, H>,
    out: &mut ImageF32<W, H>,
) {
    let mut kernel = [0.0f32; 2 * MAX_GAUSSIAN_RADIUS + 1];
    let len = 2 * radius + 1;
    let mut sum = 0.0f32;
    for (j, k) in kernel.iter_mut().enumerate().take(len) {
        let d = j as f32 - radius as f32;
        *k = libm::expf(-0.5 * d * d / (sigma * sigma));
        sum += *k;
    }
    for k in kernel.iter_mut().take(len) {
        *k /= sum;
    }
    let kernel = &kernel[..len];
    // Horizontal pass. The interior `r ≤ x < W − r` by symmetric pairs of taps over whole
    // slices (vectorises over x), the reflected borders pixel by pixel.
    let r = radius as isize;
    let (k0, side) = (kernel[radius], &kernel[radius + 1..]);
    for (srow, trow) in src.rows().iter().zip(tmp.rows_mut().iter_mut()) {
        let interior = 2 * radius < W;
        if interior {
            let inner = &mut trow[radius..W - radius];
            for (t, &v) in inner.iter_mut().zip(&srow[radius..W - radius]) {
                *t = k0 * v;
            }
            for (j, &k) in side.iter().enumerate() {
                let j = j + 1;
                let left = &srow[radius - j..W - radius - j];
                let right = &srow[radius + j..W - radius + j];
                for ((t, &a), &b) in inner.iter_mut().zip(left).zip(right) {
                    *t += k * (a + b);
                }
            }
        }
        if interior {
            // The borders from reflected copies of their ends (the same sums, without an index
            // reflection per tap): `pad[i]` is the pixel at `i − r` (left) or `W − 2r + i`
            // (right), `i < 3r + 1`.
            let mut pad = [0.0f32; 3 * MAX_GAUSSIAN_RADIUS + 1];
            let n = 3 * radius + 1;
            for (side, start) in [(0usize, -r), (W - radius, W as isize - 2 * r)] {
                for (i, p) in pad.iter_mut().enumerate().take(n) {
                    *p = srow[reflect(start + i as isize, W)];
                }
                for x in 0..radius {
                    let mut acc = 0.0f32;
                    for (&k, &v) in kernel.iter().zip(&pad[x..x + len]) {
                        acc += k * v;
                    }
                    trow[side + x] = acc;
                }
            }
        } else {
            for x in 0..W {
                let mut acc = 0.0f32;
                for (j, &k) in kernel.iter().enumerate() {
                    acc += k * srow[reflect(x as isize + j as isize - r, W)];
                }
                trow[x] = acc;
            }
        }
    }
    // Vertical pass, by symmetric pairs of rows (vectorises over x).
    for y in 0..H {
        let orow = out.row_mut(y);
        for (o, &t) in orow.iter_mut().zip(tmp.row(y).iter()) {
            *o = k0 * t;
        }
        for (j, &k) in side.iter().enumerate() {
            let j = j as isize + 1;
            let up = tmp.row(reflect(y as isize - j, H));
            let down = tmp.row(reflect(y as isize + j, H));
            for ((o, &a), &b) in orow.iter_mut().zip(up.iter()).zip(down.iter()) {
                *o += k * (a + b);
            }
        }
    }
}

/// Second derivatives of one row `r0` of the smoothed image (unnormalised): `xx`, `yy`, `xy`,
/// from the rows two and one above (`rmm`, `rm`) and below (`rp`, `rpp`), border columns
/// replicated. `wide`: 5-point second differences. Interior columns run as slice arithmetic.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn second_derivatives<const W: usize>(
    rmm: &[f32; W],
    rm: &[f32; W],
    r0: &[f32; W],
    rp: &[f32; W],
    rpp: &[f32; W],
    wide: bool,
    xx: &mut [f32; W],
    yy: &mut [f32; W],
    xy: &mut [f32; W],
) {
    let at = |r: &[f32; W], x: isize| r[x.clamp(0, W as isize - 1) as usize];
    let one = |x: usize, xx: &mut [f32; W], xy: &mut [f32; W]| {
        let xi = x as isize;
        xx[x] = if wide {
            0.25 * (at(r0, xi + 2) - 2.0 * r0[x] + at(r0, xi - 2))
        } else {
            at(r0, xi + 1) - 2.0 * r0[x] + at(r0, xi - 1)
        };
        xy[x] = 0.25 * (at(rp, xi + 1) - at(rp, xi - 1) - at(rm, xi + 1) + at(rm, xi - 1));
    };
    if W < 5 {
        for x in 0..W {
            one(x, xx, xy);
        }
    } else {
        for x in [0, 1, W - 2, W - 1] {
            one(x, xx, xy);
        }
        if wide {
            for (((o, &a), &b), &c) in xx[2..W - 2]
                .iter_mut()
                .zip(&r0[4..])
                .zip(&r0[2..W - 2])
                .zip(&r0[..W - 4])
            {
                *o = 0.25 * (a - 2.0 * b + c);
            }
        } else {
            for (((o, &a), &b), &c) in xx[1..W - 1]
                .iter_mut()
                .zip(&r0[2..])
                .zip(&r0[1..W - 1])
                .zip(&r0[..W - 2])
            {
                *o = a - 2.0 * b + c;
            }
        }
        for ((((o, &a), &b), &c), &d) in xy[1..W - 1]
            .iter_mut()
            .zip(&rp[2..])
            .zip(&rp[..W - 2])
            .zip(&rm[2..])
            .zip(&rm[..W - 2])
        {
            *o = 0.25 * (a - b - c + d);
        }
    }
    if wide {
        for (((o, &a), &b), &c) in yy.iter_mut().zip(rpp).zip(r0).zip(rmm) {
            *o = 0.25 * (a - 2.0 * b + c);
        }
    } else {
        for (((o, &a), &b), &c) in yy.iter_mut().zip(rp).zip(r0).zip(rm) {
            *o = a - 2.0 * b + c;
        }
    }
}

/// The larger of two responses (finite, at least +0), written for each target: `f32::max` on
/// x86-64, where the select below becomes a masked store into the maximum (slow on some CPUs,
/// microcoded on AMD's), the select elsewhere (the Cortex-M4F has no `max` instruction). The
/// same value either way.
#[inline(always)]
fn larger_response(a: f32, b: f32) -> f32 {
    if cfg!(target_arch = "x86_64") {
        a.max(b)
    } else if b > a {
        b
    } else {
        a
    }
}

/// Frangi's shape term `exp(−R_b² / 2β²)` (0 where `λ2 ≥ 0`) and `S²` of the Hessian
/// `[[a, b], [b, c]]` (already times `σ²`), `inv_two_beta2 = 1 / 2β²`.
#[inline(always)]
fn shape_and_strength(a: f32, b: f32, c: f32, inv_two_beta2: f32) -> (f32, f32) {
    let (l1, l2) = eigen_sorted(a, b, c);
    let s2 = l1 * l1 + l2 * l2;
    let rb = l1 / if l2 < 0.0 { l2 } else { -1.0 };
    // A reciprocal instead of a division per pixel.
    let sh = exp_neg(-rb * rb * inv_two_beta2);
    (if l2 < 0.0 { sh } else { 0.0 }, s2)
}

/// The larger of `peak` and the plain answers `sh · (1 − exp(−s2 · inv_two_c2))` of a row's
/// pixels not `excluded`, from their shape terms `sh` and strengths `s2`. The same value as
/// computing every answer, with fewer exponentials: a block of pixels is skipped where a bound
/// on its answers (`1 − e^−x ≤ min(x, 1)`, with margins for `exp_neg`'s error and the
/// rounding) stays below the peak so far, and so could not raise it. `plain` is scratch.
#[inline(always)]
fn peak_plain_row<const W: usize>(
    sh: &[f32; W],
    s2: &[f32; W],
    inv_two_c2: f32,
    excluded: Option<&[bool; W]>,
    peak: f32,
    plain: &mut [f32; W],
    lanes: bool,
) -> f32 {
    const BLOCK: usize = 16;
    const LANES: usize = 8;
    let bound_of = |h: f32, s: f32| h * (s * inv_two_c2).min(1.0);
    // With vector units, each pixel's bound first, over the whole row (vectorised), in `plain`,
    // and each block's largest in lanes; without, each block's by one running maximum. The
    // maximum of finite values does not depend on the order.
    if lanes {
        for ((b, &h), &s) in plain.iter_mut().zip(sh).zip(s2) {
            *b = bound_of(h, s);
        }
    }
    let mut peak = peak;
    let mut start = 0usize;
    while start < W {
        let end = (start + BLOCK).min(W);
        let (shb, s2b) = (&sh[start..end], &s2[start..end]);
        let bound = if lanes {
            let bounds = &plain[start..end];
            let mut acc = [0.0f32; LANES];
            let whole = bounds.len() - bounds.len() % LANES;
            for chunk in bounds[..whole].chunks_exact(LANES) {
                for (l, &v) in acc.iter_mut().zip(chunk) {
                    *l = larger_response(*l, v);
                }
            }
            bounds[whole..]
                .iter()
                .chain(acc.iter())
                .fold(0.0f32, |m, &v| larger_response(m, v))
        } else {
            shb.iter()
                .zip(s2b)
                .fold(0.0f32, |m, (&h, &s)| larger_response(m, bound_of(h, s)))
        };
        if bound * (1.0 + 1e-4) + 1e-5 >= peak {
            let pb = &mut plain[start..end];
            for ((p, &h), &s) in pb.iter_mut().zip(shb).zip(s2b) {
                *p = h * (1.0 - exp_neg(-s * inv_two_c2));
            }
            match excluded {
                Some(ex) => {
                    for (&p, &e) in pb.iter().zip(&ex[start..end]) {
                        peak = if !e && p > peak { p } else { peak };
                    }
                }
                None => {
                    for &p in pb.iter() {
                        peak = if p > peak { p } else { peak };
                    }
                }
            }
        }
        start = end;
    }
    peak
}

/// Eigenvalues `(λ1, λ2)`, `|λ1| ≤ |λ2|`, of the symmetric matrix `[[a, b], [b, c]]`.
#[inline]
fn eigen_sorted(a: f32, b: f32, c: f32) -> (f32, f32) {
    let m = 0.5 * (a + c);
    let d = sqrt_nonneg(0.25 * (a - c) * (a - c) + b * b);
    let (e1, e2) = (m + d, m - d);
    if e1.abs() <= e2.abs() {
        (e1, e2)
    } else {
        (e2, e1)
    }
}

/// Frangi vesselness of the bright structures of `input` into `out` (values in `[0, 1]`), the
/// maximum over `params.scales` scales. Cost per scale: `2·(2r+1)` multiply-adds per pixel for
/// the smoothing plus a fixed stencil and two exponentials per pixel.
pub fn frangi<const W: usize, const H: usize>(
    input: &ImageF32<W, H>,
    params: &FrangiParams,
    ws: &mut HessianWorkspace<W, H>,
    out: &mut ImageF32<W, H>,
) -> Result<(), VesselnessError> {
    frangi_masked(input, params, None, ws, out).map(|_| ())
}

/// [`frangi`], with the pixels of `excluded` (when given) left out of the relative `c`'s
/// samples and of [`FrangiStats::peak_plain`] (their response is still written).
/// Runs with AVX2 where the CPU has it, with the same bits ([`crate::isa`]).
pub fn frangi_masked<const W: usize, const H: usize>(
    input: &ImageF32<W, H>,
    params: &FrangiParams,
    excluded: Option<&Mask<W, H>>,
    ws: &mut HessianWorkspace<W, H>,
    out: &mut ImageF32<W, H>,
) -> Result<FrangiStats, VesselnessError> {
    frangi_on(Isa::detect(), input, params, excluded, ws, out)
}

/// [`frangi_masked`] on the instruction set `isa`.
// The module's one exception to the crate's `deny(unsafe_code)`: the call of the AVX2 build.
#[allow(unsafe_code)]
pub(crate) fn frangi_on<const W: usize, const H: usize>(
    isa: Isa,
    input: &ImageF32<W, H>,
    params: &FrangiParams,
    excluded: Option<&Mask<W, H>>,
    ws: &mut HessianWorkspace<W, H>,
    out: &mut ImageF32<W, H>,
) -> Result<FrangiStats, VesselnessError> {
    match isa {
        Isa::Baseline => frangi_body(input, params, excluded, ws, out),
        // SAFETY: an `Avx2` token exists only where the CPU and the OS run AVX2 code.
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2(token) => unsafe { frangi_avx2(token, input, params, excluded, ws, out) },
    }
}

/// [`frangi_body`] compiled for AVX2 (its callees are inlined into it, so they are too).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn frangi_avx2<const W: usize, const H: usize>(
    _: Avx2,
    input: &ImageF32<W, H>,
    params: &FrangiParams,
    excluded: Option<&Mask<W, H>>,
    ws: &mut HessianWorkspace<W, H>,
    out: &mut ImageF32<W, H>,
) -> Result<FrangiStats, VesselnessError> {
    frangi_body(input, params, excluded, ws, out)
}

/// The filter itself, inlined into each instruction set's build together with the loops it
/// calls (the smoothing, the second derivatives, the noise gain).
#[inline(always)]
fn frangi_body<const W: usize, const H: usize>(
    input: &ImageF32<W, H>,
    params: &FrangiParams,
    excluded: Option<&Mask<W, H>>,
    ws: &mut HessianWorkspace<W, H>,
    out: &mut ImageF32<W, H>,
) -> Result<FrangiStats, VesselnessError> {
    let mut stats = FrangiStats {
        peak_plain: 0.0,
        c: [0.0; MAX_VESSELNESS_SCALES],
    };
    if !params.valid::<W, H>() {
        return Err(VesselnessError::BadParams);
    }
    if input.as_slice().iter().any(|v| !v.is_finite()) {
        return Err(VesselnessError::NonFinite);
    }
    out.fill(0.0);
    let HessianWorkspace {
        images: [tmp, smooth, shape, strength, inv_gain2],
        samples,
        ..
    } = ws;
    let two_beta2 = 2.0 * params.beta * params.beta;
    let two_kappa2 = 2.0 * params.kappa * params.kappa;
    // With a fixed `c` and no off-centre penalty, each scale's answer goes straight into the
    // maximum, in the same pass as the eigenvalues.
    let relative = params.c_relative > 0.0;
    // With a fixed `c` (or a relative one, found from samples first) and no off-centre penalty,
    // each scale's answer goes straight into the maximum, in the same pass as the eigenvalues.
    let fused = params.c > 0.0 && two_kappa2 == 0.0;
    let two_c2_fixed = 2.0 * params.c * params.c;
    let (inv_two_beta2, inv_two_c2_fixed) = (1.0 / two_beta2, 1.0 / two_c2_fixed);
    let adaptive = params.noise_radius > 0;
    if adaptive {
        let scratch = GainScratch {
            samples: &mut *samples,
            tmp: &mut *tmp,
            tmp2: &mut *smooth,
        };
        inverse_gain_squared(
            input,
            excluded,
            (params.noise_radius, params.noise_max_gain),
            scratch,
            &mut *inv_gain2,
        );
    } else {
        inv_gain2.fill(1.0);
    }
    let mut plain = [0.0f32; W];
    for k in 0..params.scales {
        let sigma = params.sigma(k);
        let radius = params.radius(sigma);
        gaussian(input, sigma, radius, &mut *tmp, &mut *smooth);
        let norm = sigma * sigma;
        let wide = sigma >= params.wide_stencil_sigma;
        let mut max_s2 = 0.0f32;
        let (mut hxx, mut hyy, mut hxy) = ([0.0f32; W], [0.0f32; W], [0.0f32; W]);
        let inv_two_c2 = if fused && relative {
            let m = sampled_median_strength(&*smooth, norm, wide, excluded, &mut *samples);
            let c = (params.c_relative * m).max(params.c_min);
            if c > 0.0 {
                stats.c[k] = c;
                1.0 / (2.0 * c * c)
            } else {
                stats.c[k] = params.c;
                inv_two_c2_fixed
            }
        } else {
            stats.c[k] = params.c;
            inv_two_c2_fixed
        };
        for y in 0..H {
            let (rm, r0, rp) = (
                smooth.row(y.saturating_sub(1)),
                smooth.row(y),
                smooth.row((y + 1).min(H - 1)),
            );
            // Wide stencil (central difference of central differences) at coarse scales.
            let (rmm, rpp) = (
                smooth.row(y.saturating_sub(2)),
                smooth.row((y + 2).min(H - 1)),
            );
            second_derivatives(rmm, rm, r0, rp, rpp, wide, &mut hxx, &mut hyy, &mut hxy);
            if fused {
                let orow = out.row_mut(y);
                let grow = inv_gain2.row(y);
                let ex_row = excluded.map(|e| e.row(y));
                if !relative {
                    for (((((o, pl), &a), &c), &b), &ig) in orow
                        .iter_mut()
                        .zip(plain.iter_mut())
                        .zip(hxx.iter())
                        .zip(hyy.iter())
                        .zip(hxy.iter())
                        .zip(grow.iter())
                    {
                        let (sh, s2) =
                            shape_and_strength(a * norm, b * norm, c * norm, inv_two_beta2);
                        let v = sh * (1.0 - exp_neg(-s2 * inv_two_c2 * ig));
                        *o = larger_response(*o, v);
                        *pl = v;
                    }
                    stats.peak_plain = masked_row_max(&plain, ex_row, stats.peak_plain);
                    continue;
                }
                // Relative `c`: the answer, with the pixel's shape and strength kept in place of
                // its second derivatives for the plain answer.
                for ((((o, a), c), b), &ig) in orow
                    .iter_mut()
                    .zip(hxx.iter_mut())
                    .zip(hyy.iter_mut())
                    .zip(hxy.iter())
                    .zip(grow.iter())
                {
                    let (sh, s2) =
                        shape_and_strength(*a * norm, *b * norm, *c * norm, inv_two_beta2);
                    let v = sh * (1.0 - exp_neg(-s2 * inv_two_c2 * ig));
                    *o = larger_response(*o, v);
                    (*a, *c) = (sh, s2);
                }
                stats.peak_plain = peak_plain_row(
                    &hxx,
                    &hyy,
                    inv_two_c2_fixed,
                    ex_row,
                    stats.peak_plain,
                    &mut plain,
                    VECTOR_LANES,
                );
                continue;
            }
            let shape = shape.row_mut(y);
            let strength = strength.row_mut(y);
            // Branch-free per pixel, so that it vectorises.
            for ((((sh, st), &a), &c), &b) in shape
                .iter_mut()
                .zip(strength.iter_mut())
                .zip(hxx.iter())
                .zip(hyy.iter())
                .zip(hxy.iter())
            {
                let (l1, l2) = eigen_sorted(a * norm, b * norm, c * norm);
                let s2 = l1 * l1 + l2 * l2;
                let rb = l1 / if l2 < 0.0 { l2 } else { -1.0 };
                let f = exp_neg(-rb * rb / two_beta2);
                *sh = if l2 < 0.0 { f } else { 0.0 };
                *st = s2;
            }
            max_s2 = strength.iter().fold(max_s2, |m, &v| m.max(v));
            if two_kappa2 > 0.0 {
                // Off-centre penalty: σ·|∇| is small against |λ2| on a ridge's centre line and
                // large beside a step edge. |λ2| ≥ sqrt(S²/2).
                for x in 0..W {
                    let (xm, xp) = (x.saturating_sub(1), (x + 1).min(W - 1));
                    let gx = 0.5 * (r0[xp] - r0[xm]);
                    let gy = 0.5 * (rp[x] - rm[x]);
                    let g2 = (gx * gx + gy * gy) * norm;
                    let l2sq = (0.5 * strength[x]).max(f32::MIN_POSITIVE);
                    shape[x] *= exp_neg(-g2 / (l2sq * two_kappa2));
                }
            }
        }
        if fused {
            continue;
        }
        let two_c2_plain = if params.c > 0.0 {
            2.0 * params.c * params.c
        } else if max_s2 > 0.0 {
            0.5 * max_s2
        } else {
            1.0
        };
        let two_c2 = if relative {
            let c = params.c_relative * median_strength(&*strength, excluded, &mut *samples);
            let c = c.max(params.c_min);
            if c > 0.0 {
                2.0 * c * c
            } else {
                two_c2_plain
            }
        } else {
            two_c2_plain
        };
        stats.c[k] = sqrt_nonneg(0.5 * two_c2);
        let (inv_c2, inv_c2_plain) = (1.0 / two_c2, 1.0 / two_c2_plain);
        for y in 0..H {
            let (sh_row, s2_row) = (shape.row(y), strength.row(y));
            let g_row = inv_gain2.row(y);
            for (((o, &sh), &s2), &ig) in
                out.row_mut(y).iter_mut().zip(sh_row).zip(s2_row).zip(g_row)
            {
                *o = o.max(sh * (1.0 - exp_neg(-s2 * inv_c2 * ig)));
            }
            for ((p, &sh), &s2) in plain.iter_mut().zip(sh_row).zip(s2_row) {
                *p = sh * (1.0 - exp_neg(-s2 * inv_c2_plain));
            }
            let ex_row = excluded.map(|e| e.row(y));
            stats.peak_plain = masked_row_max(&plain, ex_row, stats.peak_plain);
        }
    }
    Ok(stats)
}

/// The largest of `peak` and the values of `row` whose `excluded` flag (when given) is false;
/// by lanes, so that it vectorises.
#[inline(always)]
fn masked_row_max<const W: usize>(row: &[f32; W], excluded: Option<&[bool; W]>, peak: f32) -> f32 {
    const LANES: usize = 8;
    let mut lanes = [peak; LANES];
    let mut rest = peak;
    match excluded {
        Some(ex) => {
            for (v, e) in row.chunks_exact(LANES).zip(ex.chunks_exact(LANES)) {
                for ((l, &v), &e) in lanes.iter_mut().zip(v).zip(e) {
                    let v = if e { 0.0 } else { v };
                    *l = if v > *l { v } else { *l };
                }
            }
            let n = W - W % LANES;
            for (&v, &e) in row[n..].iter().zip(&ex[n..]) {
                rest = if !e && v > rest { v } else { rest };
            }
        }
        None => {
            for v in row.chunks_exact(LANES) {
                for (l, &v) in lanes.iter_mut().zip(v) {
                    *l = if v > *l { v } else { *l };
                }
            }
            for &v in &row[W - W % LANES..] {
                rest = if v > rest { v } else { rest };
            }
        }
    }
    lanes.iter().fold(rest, |m, &v| if v > m { v } else { m })
}

/// The grid step that keeps the samples of a `W × H` image within [`MAX_C_SAMPLES`].
fn sample_step<const W: usize, const H: usize>() -> usize {
    let mut step = 1usize;
    while W.div_ceil(step) * H.div_ceil(step) > MAX_C_SAMPLES {
        step += 1;
    }
    step
}

/// The median `S = √(λ1² + λ2²)` (Hessian of `smooth` times `norm`) over the pixels not
/// `excluded`, sampled on a regular grid (at most [`MAX_C_SAMPLES`] points, the same stencils
/// as the filter's rows); 0 when there is none.
fn sampled_median_strength<const W: usize, const H: usize>(
    smooth: &ImageF32<W, H>,
    norm: f32,
    wide: bool,
    excluded: Option<&Mask<W, H>>,
    samples: &mut [f32; MAX_C_SAMPLES],
) -> f32 {
    let step = sample_step::<W, H>();
    let (mut hxx, mut hyy, mut hxy) = ([0.0f32; W], [0.0f32; W], [0.0f32; W]);
    let mut n = 0usize;
    for y in (step / 2..H).step_by(step) {
        let row = |d: isize| smooth.row((y as isize + d).clamp(0, H as isize - 1) as usize);
        second_derivatives(
            row(-2),
            row(-1),
            row(0),
            row(1),
            row(2),
            wide,
            &mut hxx,
            &mut hyy,
            &mut hxy,
        );
        // The sampled columns first, packed to the front of the rows (each source at or after
        // its destination), so that their eigenvalues run over whole vectors.
        let mut cols = 0usize;
        for x in (step / 2..W).step_by(step) {
            (hxx[cols], hyy[cols], hxy[cols]) = (hxx[x], hyy[x], hxy[x]);
            cols += 1;
        }
        for ((a, &b), &c) in hxx[..cols].iter_mut().zip(&hxy[..cols]).zip(&hyy[..cols]) {
            let (l1, l2) = eigen_sorted(*a * norm, b * norm, c * norm);
            *a = l1 * l1 + l2 * l2;
        }
        let ex_row = excluded.map(|e| e.row(y));
        for (j, x) in (step / 2..W).step_by(step).enumerate() {
            if !ex_row.is_some_and(|e| e[x]) && n < MAX_C_SAMPLES {
                samples[n] = hxx[j];
                n += 1;
            }
        }
    }
    median_of(&mut samples[..n])
}

/// The median `S` of the scale's `S²` image `s2` over the pixels not `excluded`, from samples
/// on the same grid as [`sampled_median_strength`]; 0 when there is none.
pub(crate) fn median_strength<const W: usize, const H: usize>(
    s2: &ImageF32<W, H>,
    excluded: Option<&Mask<W, H>>,
    samples: &mut [f32; MAX_C_SAMPLES],
) -> f32 {
    let step = sample_step::<W, H>();
    let mut n = 0usize;
    for y in (step / 2..H).step_by(step) {
        let row = s2.row(y);
        let ex_row = excluded.map(|e| e.row(y));
        for x in (step / 2..W).step_by(step) {
            if !ex_row.is_some_and(|e| e[x]) && n < MAX_C_SAMPLES {
                samples[n] = row[x];
                n += 1;
            }
        }
    }
    median_of(&mut samples[..n])
}

/// `√` of the median of the `S²` samples; 0 for none.
fn median_of(samples: &mut [f32]) -> f32 {
    if samples.is_empty() {
        return 0.0;
    }
    let mid = samples.len() / 2;
    let (_, m, _) = samples.select_nth_unstable_by(mid, f32::total_cmp);
    sqrt_nonneg(*m)
}

#[cfg(test)]
#[path = "vesselness_tests.rs"]
mod tests;

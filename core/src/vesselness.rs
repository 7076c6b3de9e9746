//! Multiscale Hessian vesselness (Frangi et al. 1998) of bright, tubular structures.
//!
//! At each scale `σ` the image is smoothed by a Gaussian (separable, truncated at
//! `truncate · σ`, reflected borders), the Hessian is taken by central differences and
//! normalised by `σ²`, and its eigenvalues `|λ1| ≤ |λ2|` give Frangi's measure
//! `V = exp(−R_b² / 2β²) · (1 − exp(−S² / 2c²))` with `R_b = |λ1| / |λ2|`, `S² = λ1² + λ2²`,
//! and `V = 0` where `λ2 > 0` (a dark structure). `c` is half the largest `S` of the scale unless
//! set, as in scikit-image's `frangi`. The response is the maximum over the scales.
//!
//! Scales come from the expected vessel widths: a bar of width `w` answers most strongly at
//! `σ = w / (2√3)`; [`FrangiParams`] spaces the scales geometrically between the narrowest
//! and widest expected vessel.

use crate::config::{MAX_GAUSSIAN_RADIUS, MAX_VESSELNESS_SCALES};
use crate::image::ImageF32;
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
            truncate: 3.0,
            kappa: 0.0,
            wide_stencil_sigma: 2.0,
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
            && self.kappa >= 0.0
            && self.kappa.is_finite()
            && self.truncate > 0.0
            && self.truncate <= 8.0)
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

/// Scratch memory of [`vesselness`]: four frame-sized float images. All-zero is valid.
pub struct HessianWorkspace<const W: usize, const H: usize> {
    pub(crate) tmp: ImageF32<W, H>,
    pub(crate) smooth: ImageF32<W, H>,
    pub(crate) shape: ImageF32<W, H>,
    pub(crate) strength: ImageF32<W, H>,
}

impl<const W: usize, const H: usize> HessianWorkspace<W, H> {
    /// A zeroed workspace. Usable in a `static`.
    pub const fn new() -> Self {
        Self {
            tmp: ImageF32::filled(0.0),
            smooth: ImageF32::filled(0.0),
            shape: ImageF32::filled(0.0),
            strength: ImageF32::filled(0.0),
        }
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
        let (lo, hi) = if interior {
            (radius, W - radius)
        } else {
            (W, W)
        };
        for x in (0..lo).chain(hi..W) {
            let mut acc = 0.0f32;
            for (j, &k) in kernel.iter().enumerate() {
                acc += k * srow[reflect(x as isize + j as isize - r, W)];
            }
            trow[x] = acc;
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
    if !params.valid::<W, H>() {
        return Err(VesselnessError::BadParams);
    }
    if input.as_slice().iter().any(|v| !v.is_finite()) {
        return Err(VesselnessError::NonFinite);
    }
    out.fill(0.0);
    let two_beta2 = 2.0 * params.beta * params.beta;
    let two_kappa2 = 2.0 * params.kappa * params.kappa;
    // With a fixed `c` and no off-centre penalty, each scale's answer goes straight into the
    // maximum, in the same pass as the eigenvalues.
    let fused = params.c > 0.0 && two_kappa2 == 0.0;
    let two_c2_fixed = 2.0 * params.c * params.c;
    let (inv_two_beta2, inv_two_c2_fixed) = (1.0 / two_beta2, 1.0 / two_c2_fixed);
    for k in 0..params.scales {
        let sigma = params.sigma(k);
        let radius = params.radius(sigma);
        gaussian(input, sigma, radius, &mut ws.tmp, &mut ws.smooth);
        let norm = sigma * sigma;
        let wide = sigma >= params.wide_stencil_sigma;
        let mut max_s2 = 0.0f32;
        let (mut hxx, mut hyy, mut hxy) = ([0.0f32; W], [0.0f32; W], [0.0f32; W]);
        for y in 0..H {
            let (rm, r0, rp) = (
                ws.smooth.row(y.saturating_sub(1)),
                ws.smooth.row(y),
                ws.smooth.row((y + 1).min(H - 1)),
            );
            // Wide stencil (central difference of central differences) at coarse scales.
            let (rmm, rpp) = (
                ws.smooth.row(y.saturating_sub(2)),
                ws.smooth.row((y + 2).min(H - 1)),
            );
            second_derivatives(rmm, rm, r0, rp, rpp, wide, &mut hxx, &mut hyy, &mut hxy);
            if fused {
                let orow = out.row_mut(y);
                for (((o, &a), &c), &b) in orow
                    .iter_mut()
                    .zip(hxx.iter())
                    .zip(hyy.iter())
                    .zip(hxy.iter())
                {
                    let (l1, l2) = eigen_sorted(a * norm, b * norm, c * norm);
                    let s2 = l1 * l1 + l2 * l2;
                    let rb = l1 / if l2 < 0.0 { l2 } else { -1.0 };
                    // Reciprocals instead of two divisions per pixel.
                    let v =
                        exp_neg(-rb * rb * inv_two_beta2) * (1.0 - exp_neg(-s2 * inv_two_c2_fixed));
                    let v = if l2 < 0.0 { v } else { 0.0 };
                    *o = if v > *o { v } else { *o };
                }
                continue;
            }
            let shape = ws.shape.row_mut(y);
            let strength = ws.strength.row_mut(y);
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
        let two_c2 = if params.c > 0.0 {
            2.0 * params.c * params.c
        } else if max_s2 > 0.0 {
            0.5 * max_s2
        } else {
            1.0
        };
        for ((o, &sh), &s2) in out
            .as_mut_slice()
            .iter_mut()
            .zip(ws.shape.as_slice())
            .zip(ws.strength.as_slice())
        {
            *o = o.max(sh * (1.0 - exp_neg(-s2 / two_c2)));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line_image(width: f32) -> Box<ImageF32<48, 48>> {
        let mut img = Box::new(ImageF32::filled(0.1));
        for y in 0..48 {
            for x in 0..48 {
                let d = (x as f32 - 24.0).abs();
                if d <= width / 2.0 {
                    img.set(x, y, 0.9);
                }
            }
        }
        img
    }

    #[test]
    fn bright_line_answers_dark_line_does_not() {
        let img = line_image(5.0);
        let mut ws = Box::new(HessianWorkspace::new());
        let mut out = Box::new(ImageF32::filled(0.0));
        let p = FrangiParams::new();
        frangi(&img, &p, &mut ws, &mut out).unwrap();
        let on = out.get(24, 24).unwrap();
        let off = out.get(8, 24).unwrap();
        assert!(on > 0.5 && off < 0.01, "on {on} off {off}");
        let mut dark = Box::new(ImageF32::filled(0.0));
        dark.map_from(&img, |v| 1.0 - v);
        frangi(&dark, &p, &mut ws, &mut out).unwrap();
        assert!(out.get(24, 24).unwrap() < 0.01);
    }

    #[test]
    fn blob_answers_less_than_line() {
        let mut img = Box::new(ImageF32::<48, 48>::filled(0.1));
        for y in 20..29 {
            for x in 20..29 {
                img.set(x, y, 0.9);
            }
        }
        for y in 0..48 {
            for x in 5..10 {
                img.set(x, y, 0.9);
            }
        }
        let mut ws = Box::new(HessianWorkspace::new());
        let mut out = Box::new(ImageF32::filled(0.0));
        frangi(&img, &FrangiParams::new(), &mut ws, &mut out).unwrap();
        assert!(out.get(24, 24).unwrap() < 0.5 * out.get(7, 24).unwrap());
    }

    #[test]
    fn exp_neg_matches_libm() {
        let mut x = 0.0f32;
        while x > -87.0 {
            let (a, b) = (exp_neg(x), libm::expf(x));
            assert!((a - b).abs() <= 2e-6 * b + 1e-37, "{x}: {a} vs {b}");
            x -= 0.0137;
        }
        assert!(exp_neg(f32::NAN) < 1e-37);
        assert!(exp_neg(f32::NEG_INFINITY) < 1e-37);
        assert_eq!(exp_neg(0.0), 1.0);
    }

    #[test]
    fn sqrt_nonneg_matches_libm() {
        let mut x = 1e-30f32;
        while x < 1e30 {
            let (a, b) = (sqrt_nonneg(x), libm::sqrtf(x));
            assert!((a - b).abs() <= 1e-6 * b, "{x}: {a} vs {b}");
            x *= 1.37;
        }
        assert_eq!(sqrt_nonneg(0.0), 0.0);
        assert_eq!(sqrt_nonneg(-1.0), 0.0);
    }

    #[test]
    fn scales_follow_widths() {
        let p = FrangiParams::new();
        let s0 = p.sigma(0);
        assert!((s0 - 2.5 / (2.0 * 3f32.sqrt())).abs() < 1e-6);
        assert!((p.sigma(3) - 12.0 / (2.0 * 3f32.sqrt())).abs() < 1e-5);
    }

    #[test]
    fn bad_params_and_input() {
        let mut ws = Box::new(HessianWorkspace::<16, 16>::new());
        let mut out = Box::new(ImageF32::filled(0.0));
        let img = ImageF32::<16, 16>::filled(0.0);
        let wide = FrangiParams {
            max_width_px: 40.0,
            ..FrangiParams::new()
        };
        assert_eq!(
            frangi(&img, &wide, &mut ws, &mut out),
            Err(VesselnessError::BadParams)
        );
        let mut nan = ImageF32::<16, 16>::filled(0.0);
        nan.set(0, 0, f32::INFINITY);
        let p = FrangiParams {
            max_width_px: 5.0,
            ..FrangiParams::new()
        };
        assert_eq!(
            frangi(&nan, &p, &mut ws, &mut out),
            Err(VesselnessError::NonFinite)
        );
        frangi(&img, &p, &mut ws, &mut out).unwrap();
        assert!(out.as_slice().iter().all(|&v| v == 0.0));
    }
}

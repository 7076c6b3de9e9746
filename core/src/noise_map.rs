//! Local noise level of a view relative to its typical level, for noise-adaptive vesselness.
//!
//! The de-haze divides the inverted view by its transmission `T` (down to `t_min`), which
//! multiplies the noise by up to `1 / t_min` where the patient is dense; detector noise also
//! varies with the dose behind each region. A vesselness whose `c` is set for the view's typical
//! noise answers to the amplified noise of such regions as if it were vessels. The gain map
//! estimates the noise around each pixel against the view's median noise:
//!
//! 1. the high-pass `d = I − (mean of the 4 neighbours)` of every pixel (a blurred vessel's
//!    interior and flanks are smooth at this scale, its noise is not);
//! 2. `|d|` clipped at [`CLIP_FACTOR`] times its median over the view, so that a vessel's edges
//!    or a marker do not raise their own surround;
//! 3. its mean over a `(2r+1)²` window (`r` = [`crate::vesselness::FrangiParams::noise_radius`]);
//! 4. the gain `g = local mean / median of the local means`, bounded to `[1, max_gain]`: only
//!    regions noisier than the view's typical level are made less sensitive (the lower quartile
//!    as the reference, which makes more regions less sensitive, cost the real angiograms 0.04
//!    Dice).
//!
//! The map holds `1 / g²`, the factor of `S² / 2c²` in Frangi's structure term, which is the
//! same as a `c` of `g · c` at that pixel.

use crate::config::MAX_C_SAMPLES;
use crate::guided::box_mean;
use crate::image::{ImageF32, Mask};
use crate::vesselness::median_strength;

/// `|d|` above this multiple of its median is clipped before the local mean.
pub const CLIP_FACTOR: f32 = 4.0;

/// Scratch of [`inverse_gain_squared`], borrowed from the caller's workspace.
pub struct GainScratch<'a, const W: usize, const H: usize> {
    /// Samples of the medians.
    pub samples: &'a mut [f32; MAX_C_SAMPLES],
    /// A frame-sized image.
    pub tmp: &'a mut ImageF32<W, H>,
    /// Another frame-sized image.
    pub tmp2: &'a mut ImageF32<W, H>,
}

/// Writes `1 / g²` of each pixel of `input` into `out` (see the module documentation), the gain
/// from a `(2·radius+1)²` window and at most `max_gain`; pixels `excluded` neither count in the
/// medians nor in the local means (they take the median level). A view without noise (all `|d|`
/// zero), a `radius` of 0 or a `max_gain` of 1 give 1 everywhere.
#[inline(always)]
pub fn inverse_gain_squared<const W: usize, const H: usize>(
    input: &ImageF32<W, H>,
    excluded: Option<&Mask<W, H>>,
    (radius, max_gain): (usize, f32),
    scratch: GainScratch<'_, W, H>,
    out: &mut ImageF32<W, H>,
) {
    let GainScratch { samples, tmp, tmp2 } = scratch;
    // 1. Squared high-pass into `tmp` (the median helper takes squares).
    for y in 0..H {
        let (rm, r0, rp) = (
            input.row(y.saturating_sub(1)),
            input.row(y),
            input.row((y + 1).min(H - 1)),
        );
        let trow = tmp.row_mut(y);
        for x in 0..W {
            let (xm, xp) = (x.saturating_sub(1), (x + 1).min(W - 1));
            let d = r0[x] - 0.25 * (r0[xm] + r0[xp] + rm[x] + rp[x]);
            trow[x] = d * d;
        }
    }
    let m = median_strength(tmp, excluded, samples);
    if !(m > 0.0) || !(max_gain > 1.0) || radius == 0 {
        out.fill(1.0);
        return;
    }
    // 2. Clipped |d|; excluded pixels at the median.
    let clip = CLIP_FACTOR * m;
    for y in 0..H {
        let ex_row = excluded.map(|e| e.row(y));
        for (x, v) in tmp.row_mut(y).iter_mut().enumerate() {
            *v = if ex_row.is_some_and(|e| e[x]) {
                m
            } else {
                crate::vesselness::sqrt_nonneg(*v).min(clip)
            };
        }
    }
    // 3. Local mean into `out`.
    box_mean(tmp, radius, tmp2, out);
    // 4. Median of the local means (as squares in `tmp`), then the bounded gain.
    for (t, &o) in tmp.as_mut_slice().iter_mut().zip(out.as_slice()) {
        *t = o * o;
    }
    let ml = median_strength(tmp, excluded, samples);
    if !(ml > 0.0) {
        out.fill(1.0);
        return;
    }
    let inv_ml = 1.0 / ml;
    for v in out.as_mut_slice() {
        let g = (*v * inv_ml).clamp(1.0, max_gain);
        *v = 1.0 / (g * g);
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    extern crate std;
    use std::boxed::Box;

    /// A deterministic pseudo-random value in `[-0.5, 0.5)` (also the segmenter's tests').
    pub(crate) fn hash_noise(i: usize) -> f32 {
        let mut x = (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0x5851_F42D_4C95_7F2D;
        x ^= x >> 31;
        x = x.wrapping_mul(0xBF58_476D_1CE4_E5B9);
        x ^= x >> 29;
        (x >> 40) as f32 / (1u64 << 24) as f32 - 0.5
    }

    /// `1 / g²` of `img` with `radius` and a largest gain of 8, on fresh scratch.
    fn gain_map(img: &ImageF32<64, 64>, radius: usize) -> Box<ImageF32<64, 64>> {
        let mut samples = Box::new([0.0; MAX_C_SAMPLES]);
        let (mut tmp, mut tmp2) = (
            Box::new(ImageF32::filled(0.0)),
            Box::new(ImageF32::filled(0.0)),
        );
        let mut out = Box::new(ImageF32::filled(0.0));
        let scratch = GainScratch {
            samples: &mut samples,
            tmp: &mut tmp,
            tmp2: &mut tmp2,
        };
        inverse_gain_squared(img, None, (radius, 8.0), scratch, &mut out);
        out
    }

    #[test]
    fn noisier_half_gets_its_noise_ratio_and_the_quiet_half_one() {
        // Left half noise amplitude 0.02, right half 0.08 (4×), on a smooth ramp.
        let mut img = Box::new(ImageF32::<64, 64>::filled(0.0));
        for y in 0..64 {
            for x in 0..64 {
                let amp = if x < 32 { 0.02 } else { 0.08 };
                img.row_mut(y)[x] = 0.3 + 0.002 * x as f32 + amp * hash_noise(y * 64 + x);
            }
        }
        let out = gain_map(&img, 6);
        // Far from the boundary: the quiet side is at gain 1; the noisy side's gain is the
        // ratio of its noise to the median noise, which lies between the two levels.
        let quiet = out.row(32)[8];
        let noisy = out.row(32)[56];
        assert!((quiet - 1.0).abs() < 1e-6, "quiet side 1/g² = {quiet}");
        let g = 1.0 / noisy.sqrt();
        assert!(g > 1.5 && g < 4.5, "noisy side gain {g}");
    }

    #[test]
    fn flat_view_and_disabled_map_are_one() {
        let img = Box::new(ImageF32::<64, 64>::filled(0.4));
        let out = gain_map(&img, 6);
        assert!(out.as_slice().iter().all(|&v| v == 1.0));
        let mut noisy = Box::new(ImageF32::<64, 64>::filled(0.0));
        for (i, v) in noisy.as_mut_slice().iter_mut().enumerate() {
            *v = 0.5 + 0.1 * hash_noise(i);
        }
        let out = gain_map(&noisy, 0);
        assert!(out.as_slice().iter().all(|&v| v == 1.0));
    }

    #[test]
    fn a_vessel_does_not_raise_its_own_surround() {
        // Uniform noise with a bright, blurred bar: the bar's region keeps gain near 1.
        let mut img = Box::new(ImageF32::<64, 64>::filled(0.0));
        for y in 0..64 {
            for x in 0..64 {
                let dx = x as f32 - 32.0;
                let bar = 0.5 * libm::expf(-dx * dx / (2.0 * 1.5 * 1.5));
                img.row_mut(y)[x] = 0.2 + bar + 0.03 * hash_noise(y * 64 + x);
            }
        }
        let out = gain_map(&img, 20);
        // Unclipped, the bar's high-pass (about 9 times the noise's) would double the gain.
        let g = 1.0 / out.row(32)[32].sqrt();
        assert!(g < 1.6, "gain on the bar {g}");
    }
}

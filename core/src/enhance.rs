//! Enhancement of an equalised view: inversion and de-hazing (paper A, after He et al.'s dark
//! channel prior).
//!
//! The equalised view `I` (vessels dark, `[0, 1]`) is inverted, `I_inv = 1 − I`, so vessels are
//! bright over a hazy background of scatter and overlapping tissue. The dark channel (local
//! minimum over a `(2r+1)²` patch) of `I_inv` is the haze; the atmospheric light `A` is the mean of
//! `I_inv` over the brightest fraction of the dark channel; the transmission
//! `T = 1 − ω · dark(I_inv) / A` is refined by a guided filter with `I_inv` as guide and bounded
//! below by `t_min`; the result is `J = (I_inv − A)/T + A`, clamped to `[0, 1]`: vessels bright,
//! background flattened towards zero.

use crate::guided::{guided_filter_in, min_filter, GuidedScratch, GuidedWorkspace};
use crate::image::ImageF32;
use core::fmt;

/// Errors of [`enhance`].
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum EnhanceError {
    /// The input has a NaN or infinite pixel.
    NonFinite,
    /// Every pixel has the same value: there is nothing to enhance.
    Constant,
    /// A parameter is out of range (see [`EnhanceParams`]).
    BadParams,
}

impl fmt::Display for EnhanceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::NonFinite => "input has a NaN or infinite pixel",
            Self::Constant => "input is constant; nothing to enhance",
            Self::BadParams => "enhancement parameter out of range",
        })
    }
}

impl core::error::Error for EnhanceError {}

/// Parameters of [`enhance`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct EnhanceParams {
    /// Radius of the dark-channel patch, pixels; the patch is `(2r+1)²` and must be wider than the
    /// widest vessel. Default 7 (He et al.'s 15×15 patch).
    pub patch_radius: usize,
    /// Fraction of the haze removed, `ω` in `(0, 1]`. Default 0.95 (He et al.).
    pub omega: f32,
    /// Fraction of the brightest dark-channel pixels that set `A`, in `(0, 1]`. Default 0.001.
    pub light_fraction: f32,
    /// Lower bound of the transmission, `t_min` in `(0, 1]`. Default 0.1 (He et al.).
    pub t_min: f32,
    /// Radius of the guided filter that refines `T`, pixels. Default 8.
    pub guided_radius: usize,
    /// Regularisation `ε` of the guided filter (squared grey units). Default 1e-3.
    pub guided_eps: f32,
}

impl EnhanceParams {
    /// The documented defaults.
    pub const fn new() -> Self {
        Self {
            patch_radius: 7,
            omega: 0.95,
            light_fraction: 0.001,
            t_min: 0.1,
            guided_radius: 8,
            guided_eps: 1e-3,
        }
    }

    fn valid<const W: usize, const H: usize>(&self) -> bool {
        let small = W.min(H);
        self.patch_radius < small
            && self.guided_radius < small
            && self.omega > 0.0
            && self.omega <= 1.0
            && self.light_fraction > 0.0
            && self.light_fraction <= 1.0
            && self.t_min > 0.0
            && self.t_min <= 1.0
            && self.guided_eps > 0.0
            && self.guided_eps.is_finite()
    }
}

impl Default for EnhanceParams {
    fn default() -> Self {
        Self::new()
    }
}

/// `v` clamped into `[lo, hi]` by two comparisons (`f32::clamp` also orders NaN, which costs
/// several instructions per lane; the values here are finite).
#[inline]
fn clamp_to(v: f32, lo: f32, hi: f32) -> f32 {
    let v = if v < lo { lo } else { v };
    if v > hi {
        hi
    } else {
        v
    }
}

/// Bins of the dark-channel histogram that picks the brightest fraction.
const LIGHT_BINS: usize = 256;

/// Scratch memory of [`enhance`]. All-zero is valid.
pub struct EnhanceWorkspace<const W: usize, const H: usize> {
    /// The inverted view `I_inv`.
    pub inverted: ImageF32<W, H>,
    /// The dark channel, then the raw transmission.
    dark: ImageF32<W, H>,
    guided: GuidedWorkspace<W, H>,
    /// Atmospheric light `A` of the last call.
    pub light: f32,
}

impl<const W: usize, const H: usize> EnhanceWorkspace<W, H> {
    /// A zeroed workspace. Usable in a `static`.
    pub const fn new() -> Self {
        Self {
            inverted: ImageF32::filled(0.0),
            dark: ImageF32::filled(0.0),
            guided: GuidedWorkspace::new(),
            light: 0.0,
        }
    }
}

impl<const W: usize, const H: usize> Default for EnhanceWorkspace<W, H> {
    fn default() -> Self {
        Self::new()
    }
}

/// The scratch of [`enhance_in`]: two images and the guided filter's five, borrowed (for example
/// from the workspace of the segmentation that follows). The refined transmission `T` is made in
/// the output image, which then becomes the de-hazed view in place.
pub struct EnhanceScratch<'a, const W: usize, const H: usize> {
    /// The inverted view `I_inv`.
    pub inverted: &'a mut ImageF32<W, H>,
    /// The dark channel, then the raw transmission.
    pub dark: &'a mut ImageF32<W, H>,
    /// The guided filter's; its `tmp` is also the min filter's scratch.
    pub guided: GuidedScratch<'a, W, H>,
}

/// Inverts and de-hazes `input` (values in `[0, 1]`, vessels dark) into `out` (vessels bright,
/// `[0, 1]`). Cost: a min filter of `2·(2r+1)` comparisons per pixel, six box means and a few
/// passes over the image. NaN/infinite input, a constant input and bad parameters are `Err`.
pub fn enhance<const W: usize, const H: usize>(
    input: &ImageF32<W, H>,
    out: &mut ImageF32<W, H>,
    params: &EnhanceParams,
    ws: &mut EnhanceWorkspace<W, H>,
) -> Result<(), EnhanceError> {
    let s = EnhanceScratch {
        inverted: &mut ws.inverted,
        dark: &mut ws.dark,
        guided: ws.guided.scratch(),
    };
    ws.light = enhance_in(input, out, params, s)?;
    Ok(())
}

/// [`enhance`] in borrowed scratch (its earlier content does not matter); returns the
/// atmospheric light `A`.
pub fn enhance_in<const W: usize, const H: usize>(
    input: &ImageF32<W, H>,
    out: &mut ImageF32<W, H>,
    params: &EnhanceParams,
    s: EnhanceScratch<'_, W, H>,
) -> Result<f32, EnhanceError> {
    let EnhanceScratch {
        inverted,
        dark,
        guided,
    } = s;
    if !params.valid::<W, H>() {
        return Err(EnhanceError::BadParams);
    }
    let Some((lo, hi)) = input.finite_range() else {
        return Err(EnhanceError::NonFinite);
    };
    if hi <= lo {
        return Err(EnhanceError::Constant);
    }
    inverted.map_from(input, |v| 1.0 - clamp_to(v, 0.0, 1.0));
    min_filter(inverted, params.patch_radius, guided.tmp, dark);

    // Atmospheric light: mean of I_inv where the dark channel is in its brightest fraction,
    // found with a histogram of the dark channel (values in [0, 1]).
    let mut counts = [0u32; LIGHT_BINS];
    // `as i32` saturates (NaN to 0) with fewer instructions than `as usize`.
    let bin = |v: f32| ((v * LIGHT_BINS as f32) as i32).clamp(0, LIGHT_BINS as i32 - 1) as usize;
    for &d in dark.as_slice() {
        counts[bin(d)] += 1;
    }
    let wanted = libm::ceilf((W * H) as f32 * params.light_fraction).max(1.0) as u32;
    let mut cut = LIGHT_BINS - 1;
    let mut seen = 0u32;
    for b in (0..LIGHT_BINS).rev() {
        seen += counts[b];
        cut = b;
        if seen >= wanted {
            break;
        }
    }
    // `bin(d) >= cut` as a comparison of floats: the truncation of `t` reaches an integer
    // `cut >= 1` exactly where `t` does (and every bin reaches 0).
    let cut_t = if cut == 0 {
        f32::NEG_INFINITY
    } else {
        cut as f32
    };
    let (mut sum, mut n) = (0.0f32, 0u32);
    for (&d, &v) in dark.as_slice().iter().zip(inverted.as_slice()) {
        if d * LIGHT_BINS as f32 >= cut_t {
            sum += v;
            n += 1;
        }
    }
    // `n >= 1`: the bin search stops at an occupied bin.
    let light = (sum / n.max(1) as f32).max(f32::EPSILON);

    // Raw transmission, then refined by the guided filter (guide: the inverted view).
    for d in dark.as_mut_slice() {
        *d = 1.0 - params.omega * (*d / light).min(1.0);
    }
    // The refined transmission in `out`, bounded below by `t_min`; then J in place.
    guided_filter_in(
        inverted,
        dark,
        params.guided_radius,
        params.guided_eps,
        guided,
        out,
    );
    for (o, &i) in out.as_mut_slice().iter_mut().zip(inverted.as_slice()) {
        let t = clamp_to(*o, params.t_min, 1.0);
        *o = clamp_to((i - light) / t + light, 0.0, 1.0);
    }
    Ok(light)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hazy_line() -> Box<ImageF32<64, 64>> {
        // Background brightening left to right (haze), one dark vertical vessel at x = 32.
        let mut img = Box::new(ImageF32::filled(0.0));
        for y in 0..64 {
            for x in 0..64 {
                let bg = 0.5 + 0.4 * x as f32 / 63.0;
                let d = (x as f32 - 32.0).abs();
                let v = if d <= 1.5 { bg - 0.15 } else { bg };
                img.set(x, y, v);
            }
        }
        img
    }

    #[test]
    fn vessel_becomes_bright_and_contrast_grows() {
        let img = hazy_line();
        let mut out = Box::new(ImageF32::filled(0.0));
        let mut ws = Box::new(EnhanceWorkspace::new());
        enhance(&img, &mut out, &EnhanceParams::new(), &mut ws).unwrap();
        let v = out.get(32, 32).unwrap();
        let b = out.get(24, 32).unwrap();
        assert!(v > b + 0.15, "vessel {v} background {b}");
        assert!(out.as_slice().iter().all(|&p| (0.0..=1.0).contains(&p)));
        assert!(ws.light > 0.0 && ws.light <= 1.0);
    }

    #[test]
    fn the_transmission_is_bounded_below() {
        // Dense haze: a bright, nearly flat view whose dark channel reaches the atmospheric
        // light, so the raw transmission is near 0; `t_min` caps the gain at `1 / t_min`.
        let mut img = Box::new(ImageF32::<64, 64>::filled(0.0));
        for y in 0..64 {
            for x in 0..64 {
                let v = 0.02 + 0.002 * ((x * 7 + y * 13) % 11) as f32;
                img.set(x, y, if x == 32 { v + 0.05 } else { v });
            }
        }
        let p = EnhanceParams::new();
        let mut out = Box::new(ImageF32::filled(0.0));
        let mut ws = Box::new(EnhanceWorkspace::new());
        enhance(&img, &mut out, &p, &mut ws).unwrap();
        let mut amplified = 0;
        for (&o, &i) in out.as_slice().iter().zip(ws.inverted.as_slice()) {
            let (d_in, d_out) = ((i - ws.light).abs(), (o - ws.light).abs());
            assert!(
                d_out <= d_in / p.t_min + 1e-5,
                "gain above 1/t_min: {d_in} -> {d_out}"
            );
            if d_out > 2.0 * d_in + 1e-4 {
                amplified += 1;
            }
        }
        // The haze is really removed somewhere (the bound is not trivially met).
        assert!(amplified > 0);
    }

    #[test]
    fn the_checks_reach_the_pixels_past_the_last_whole_lane_block() {
        // 13 × 7 = 91 pixels: five blocks of 16 and 11 past them.
        let p = EnhanceParams {
            patch_radius: 2,
            guided_radius: 2,
            ..EnhanceParams::new()
        };
        let mut ws = Box::new(EnhanceWorkspace::<13, 7>::new());
        let mut out = ImageF32::filled(0.0);
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let mut img = ImageF32::<13, 7>::filled(0.4);
            img.set(12, 6, bad);
            assert_eq!(
                enhance(&img, &mut out, &p, &mut ws),
                Err(EnhanceError::NonFinite)
            );
        }
        let mut img = ImageF32::<13, 7>::filled(0.4);
        assert_eq!(
            enhance(&img, &mut out, &p, &mut ws),
            Err(EnhanceError::Constant)
        );
        img.set(12, 6, 0.1);
        assert!(enhance(&img, &mut out, &p, &mut ws).is_ok());
        img.set(12, 6, 0.9);
        assert!(enhance(&img, &mut out, &p, &mut ws).is_ok());
    }

    #[test]
    fn bad_inputs_are_errors() {
        let mut out = Box::new(ImageF32::<16, 16>::filled(0.0));
        let mut ws = Box::new(EnhanceWorkspace::new());
        let p = EnhanceParams::new();
        let flat = ImageF32::<16, 16>::filled(0.3);
        assert_eq!(
            enhance(&flat, &mut out, &p, &mut ws),
            Err(EnhanceError::Constant)
        );
        let mut nan = ImageF32::<16, 16>::filled(0.3);
        nan.set(3, 3, f32::NAN);
        assert_eq!(
            enhance(&nan, &mut out, &p, &mut ws),
            Err(EnhanceError::NonFinite)
        );
        let mut ramp = ImageF32::<16, 16>::filled(0.0);
        ramp.set(1, 1, 1.0);
        let bad = EnhanceParams {
            patch_radius: 16,
            ..EnhanceParams::new()
        };
        assert_eq!(
            enhance(&ramp, &mut out, &bad, &mut ws),
            Err(EnhanceError::BadParams)
        );
        assert!(enhance(&ramp, &mut out, &p, &mut ws).is_ok());
    }

    #[test]
    fn borrowed_scratch_with_old_content_gives_the_same_result() {
        let img = hazy_line();
        let p = EnhanceParams::new();
        let mut ws = Box::new(EnhanceWorkspace::<64, 64>::new());
        let mut want = Box::new(ImageF32::filled(0.0));
        enhance(&img, &mut want, &p, &mut ws).unwrap();
        // Seven images left with whatever a stage wrote before.
        let mut imgs: Vec<Box<ImageF32<64, 64>>> = (0..7)
            .map(|k| Box::new(ImageF32::filled(k as f32 - 3.5)))
            .collect();
        let [a, b, e, f, g, h, i] = &mut imgs[..] else {
            unreachable!()
        };
        let s = EnhanceScratch {
            inverted: a,
            dark: b,
            guided: GuidedScratch {
                mean_i: e,
                mean_p: f,
                corr: g,
                prod: h,
                tmp: i,
            },
        };
        let mut got = Box::new(ImageF32::filled(9.0));
        let light = enhance_in(&img, &mut got, &p, s).unwrap();
        assert_eq!(light, ws.light);
        assert!(*got == *want);
    }
}

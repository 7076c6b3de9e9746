//! Midway histogram equalisation (Delon 2004) of the two views of a pair and across frames.
//!
//! Each 16-bit frame's cumulative histogram `H` is built in [`EQUALIZE_BINS`] bins. The midway
//! inverse cumulative histogram is the average of the views' inverse cumulative histograms
//! (`H_mid⁻¹ = ½ (H_a⁻¹ + H_b⁻¹)`), sampled at [`EQUALIZE_QUANTILES`] quantiles, and every pixel
//! `v` of view `k` becomes `H_mid⁻¹(H_k(v))`: both views then share one grey-level distribution.
//! [`MidwayState`] streams over a sequence: the target is a running average of the pairs' midway
//! inverse histograms, so consecutive frames share it too and a drifting gain does not flicker.
//! The output is in `[0, 1]` with vessels still dark (no inversion here).

use crate::config::{EQUALIZE_BINS, EQUALIZE_QUANTILES};
use crate::image::{Image, ImageF32};
use crate::pipeline::View;
use core::fmt;

/// Grey values of a 16-bit frame per histogram bin.
const VALUES_PER_BIN: u32 = 65_536 / EQUALIZE_BINS as u32;

/// Errors of midway equalisation.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum EqualizeError {
    /// View A has a single grey level (blank, all-zero or saturated frame).
    ConstantA,
    /// View B has a single grey level (blank, all-zero or saturated frame).
    ConstantB,
    /// A parameter is out of range (the temporal window is zero).
    BadParams,
}

impl fmt::Display for EqualizeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::ConstantA => "view A has a single grey level (blank or saturated frame)",
            Self::ConstantB => "view B has a single grey level (blank or saturated frame)",
            Self::BadParams => "equalisation parameter out of range",
        })
    }
}

impl core::error::Error for EqualizeError {}

/// Parameters of [`MidwayState`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct MidwayParams {
    /// Frames over which the sequence's midway target is averaged: the first `window` pairs are
    /// averaged equally, later ones enter a running average with weight `1 / window`.
    /// Default 8 (about a quarter second at 30 frames per second). 1 equalises each pair alone.
    pub window: u32,
    /// Stretch the output so that the target's lowest and highest quantiles map to 0 and 1.
    /// Default `true`.
    pub stretch: bool,
}

impl MidwayParams {
    /// The documented defaults.
    pub const fn new() -> Self {
        Self {
            window: 8,
            stretch: true,
        }
    }
}

impl Default for MidwayParams {
    fn default() -> Self {
        Self::new()
    }
}

/// Scratch memory of the equaliser (histograms, quantiles and a lookup table; no frame-sized
/// buffer). All-zero is a valid value.
pub struct EqualizeWorkspace {
    hist_a: [u32; EQUALIZE_BINS],
    hist_b: [u32; EQUALIZE_BINS],
    quant_a: [f32; EQUALIZE_QUANTILES],
    quant_b: [f32; EQUALIZE_QUANTILES],
    lut: [f32; EQUALIZE_BINS],
}

impl EqualizeWorkspace {
    /// A zeroed workspace. Usable in a `static`.
    pub const fn new() -> Self {
        Self {
            hist_a: [0; EQUALIZE_BINS],
            hist_b: [0; EQUALIZE_BINS],
            quant_a: [0.0; EQUALIZE_QUANTILES],
            quant_b: [0.0; EQUALIZE_QUANTILES],
            lut: [0.0; EQUALIZE_BINS],
        }
    }
}

impl Default for EqualizeWorkspace {
    fn default() -> Self {
        Self::new()
    }
}

/// Fills `hist` with the frame's histogram; returns whether more than one bin is occupied.
fn histogram<const W: usize, const H: usize>(
    img: &Image<u16, W, H>,
    hist: &mut [u32; EQUALIZE_BINS],
) -> bool {
    hist.fill(0);
    for &v in img.as_slice() {
        hist[(v as u32 / VALUES_PER_BIN) as usize] += 1;
    }
    hist.iter().filter(|&&c| c > 0).count() > 1
}

/// Samples the inverse cumulative histogram at quantiles `(k + ½) / Q`, as grey values in
/// `[0, 1]` (linear within a bin). One pass over the bins.
fn quantiles(hist: &[u32; EQUALIZE_BINS], total: u32, out: &mut [f32; EQUALIZE_QUANTILES]) {
    let mut bin = 0usize;
    let mut below = 0u64; // pixels in bins before `bin`
    for (k, o) in out.iter_mut().enumerate() {
        let target = (k as f64 + 0.5) / EQUALIZE_QUANTILES as f64 * total as f64;
        while bin < EQUALIZE_BINS - 1 && (below + hist[bin] as u64) as f64 <= target {
            below += hist[bin] as u64;
            bin += 1;
        }
        let c = hist[bin].max(1) as f64;
        let frac = ((target - below as f64) / c).clamp(0.0, 1.0);
        *o = ((bin as f64 + frac) / EQUALIZE_BINS as f64) as f32;
    }
}

/// Builds the bin → output lookup table mapping a view with histogram `hist` onto `target`.
fn build_lut(
    hist: &[u32; EQUALIZE_BINS],
    total: u32,
    target: &[f32; EQUALIZE_QUANTILES],
    stretch: bool,
    lut: &mut [f32; EQUALIZE_BINS],
) {
    let (lo, hi) = if stretch {
        (target[0], target[EQUALIZE_QUANTILES - 1])
    } else {
        (0.0, 1.0)
    };
    let span = if hi > lo { hi - lo } else { 1.0 };
    let mut below = 0u64;
    for (i, l) in lut.iter_mut().enumerate() {
        let c = hist[i] as u64;
        // Mid-bin cumulative frequency, as a fractional quantile index.
        let q = (below as f64 + 0.5 * c as f64) / total as f64;
        below += c;
        let pos = (q * EQUALIZE_QUANTILES as f64 - 0.5).clamp(0.0, (EQUALIZE_QUANTILES - 1) as f64);
        let k = pos as usize;
        let t = (pos - k as f64) as f32;
        let k1 = (k + 1).min(EQUALIZE_QUANTILES - 1);
        let v = target[k] * (1.0 - t) + target[k1] * t;
        *l = ((v - lo) / span).clamp(0.0, 1.0);
    }
}

fn apply<const W: usize, const H: usize>(
    img: &Image<u16, W, H>,
    lut: &[f32; EQUALIZE_BINS],
    out: &mut ImageF32<W, H>,
) {
    for (o, &v) in out.as_mut_slice().iter_mut().zip(img.as_slice()) {
        *o = lut[(v as u32 / VALUES_PER_BIN) as usize];
    }
}

/// Streaming midway equaliser of a biplane sequence: keeps the running midway target (fixed
/// size, [`EQUALIZE_QUANTILES`] floats). All-zero is a valid (fresh) state.
pub struct MidwayState {
    target: [f32; EQUALIZE_QUANTILES],
    frames: u32,
    /// Parameters; may be changed between frames.
    pub params: MidwayParams,
}

impl MidwayState {
    /// A fresh state. Usable in a `static`.
    pub const fn new(params: MidwayParams) -> Self {
        Self {
            target: [0.0; EQUALIZE_QUANTILES],
            frames: 0,
            params,
        }
    }

    /// Forgets the sequence (the next pair starts a new target).
    pub fn reset(&mut self) {
        self.frames = 0;
    }

    /// Pairs equalised since the last reset.
    pub fn frames(&self) -> u32 {
        self.frames
    }

    /// Equalises the next pair of the sequence onto the running midway target. Costs two passes
    /// over each frame plus `O(EQUALIZE_BINS + EQUALIZE_QUANTILES)`. A constant view is an `Err`
    /// and leaves the state unchanged.
    pub fn equalize_pair<const W: usize, const H: usize>(
        &mut self,
        a: &Image<u16, W, H>,
        b: &Image<u16, W, H>,
        out_a: &mut ImageF32<W, H>,
        out_b: &mut ImageF32<W, H>,
        ws: &mut EqualizeWorkspace,
    ) -> Result<(), EqualizeError> {
        self.prepare_pair(a, b, ws)?;
        self.equalize_view(View::A, a, out_a, ws);
        self.equalize_view(View::B, b, out_b, ws);
        Ok(())
    }

    /// The first half of [`Self::equalize_pair`]: the pair's histograms and the running target,
    /// without writing either view; [`Self::equalize_view`] then maps each view (one at a time,
    /// into one buffer if the caller wishes), with the same result as [`Self::equalize_pair`].
    pub fn prepare_pair<const W: usize, const H: usize>(
        &mut self,
        a: &Image<u16, W, H>,
        b: &Image<u16, W, H>,
        ws: &mut EqualizeWorkspace,
    ) -> Result<(), EqualizeError> {
        if self.params.window == 0 {
            return Err(EqualizeError::BadParams);
        }
        if !histogram(a, &mut ws.hist_a) {
            return Err(EqualizeError::ConstantA);
        }
        if !histogram(b, &mut ws.hist_b) {
            return Err(EqualizeError::ConstantB);
        }
        let total = (W * H) as u32;
        quantiles(&ws.hist_a, total, &mut ws.quant_a);
        quantiles(&ws.hist_b, total, &mut ws.quant_b);
        let n = self.frames.saturating_add(1).min(self.params.window);
        let w = 1.0 / n as f32;
        for ((t, &qa), &qb) in self.target.iter_mut().zip(&ws.quant_a).zip(&ws.quant_b) {
            let mid = 0.5 * (qa + qb);
            *t = if self.frames == 0 {
                mid
            } else {
                (1.0 - w) * *t + w * mid
            };
        }
        self.frames = self.frames.saturating_add(1);
        Ok(())
    }

    /// Maps `frame`, view `view` of the pair last given to [`Self::prepare_pair`], onto the
    /// pair's target into `out`.
    pub fn equalize_view<const W: usize, const H: usize>(
        &self,
        view: View,
        frame: &Image<u16, W, H>,
        out: &mut ImageF32<W, H>,
        ws: &mut EqualizeWorkspace,
    ) {
        let total = (W * H) as u32;
        let hist = match view {
            View::A => &ws.hist_a,
            View::B => &ws.hist_b,
        };
        build_lut(hist, total, &self.target, self.params.stretch, &mut ws.lut);
        apply(frame, &ws.lut, out);
    }
}

/// Midway equalisation of one pair on its own (a fresh [`MidwayState`] with default parameters):
/// both outputs in `[0, 1]`, with one shared grey-level distribution, vessels still dark.
pub fn midway_pair<const W: usize, const H: usize>(
    a: &Image<u16, W, H>,
    b: &Image<u16, W, H>,
    out_a: &mut ImageF32<W, H>,
    out_b: &mut ImageF32<W, H>,
    ws: &mut EqualizeWorkspace,
) -> Result<(), EqualizeError> {
    MidwayState::new(MidwayParams::new()).equalize_pair(a, b, out_a, out_b, ws)
}

#[cfg(test)]
mod tests {
    use super::*;

    type Img = Image<u16, 32, 32>;

    fn ramp(gain: f32, offset: f32) -> Box<Img> {
        let mut img = Box::new(Img::filled(0));
        for (i, p) in img.as_mut_slice().iter_mut().enumerate() {
            let v = ((i * 37) % 1024) as f32 / 1024.0;
            *p = (offset + gain * v * v).clamp(0.0, 65_535.0) as u16;
        }
        img
    }

    fn sorted(img: &ImageF32<32, 32>) -> [f32; 1024] {
        let mut s = [0.0f32; 1024];
        s.copy_from_slice(img.as_slice());
        s.sort_by(f32::total_cmp);
        s
    }

    #[test]
    fn views_with_different_gain_get_one_distribution() {
        let a = ramp(20_000.0, 1000.0);
        let b = ramp(50_000.0, 9000.0);
        let (mut oa, mut ob) = (ImageF32::filled(0.0), ImageF32::filled(0.0));
        let mut ws = EqualizeWorkspace::new();
        midway_pair(&a, &b, &mut oa, &mut ob, &mut ws).unwrap();
        let (sa, sb) = (sorted(&oa), sorted(&ob));
        for (x, y) in sa.iter().zip(sb.iter()) {
            assert!((x - y).abs() < 0.01, "{x} vs {y}");
        }
        assert!(sa[0] >= 0.0 && sa[1023] <= 1.0 && sa[1023] > 0.95 && sa[0] < 0.05);
    }

    #[test]
    fn order_is_preserved() {
        let a = ramp(30_000.0, 500.0);
        let b = ramp(30_000.0, 700.0);
        let (mut oa, mut ob) = (ImageF32::filled(0.0), ImageF32::filled(0.0));
        let mut ws = EqualizeWorkspace::new();
        midway_pair(&a, &b, &mut oa, &mut ob, &mut ws).unwrap();
        for i in 0..1024 {
            for j in 0..1024 {
                if a.as_slice()[i] < a.as_slice()[j] {
                    assert!(oa.as_slice()[i] <= oa.as_slice()[j]);
                }
            }
        }
    }

    #[test]
    fn sequence_target_follows_slowly() {
        let mut st = MidwayState::new(MidwayParams::new());
        let mut ws = EqualizeWorkspace::new();
        let (mut oa, mut ob) = (ImageF32::filled(0.0), ImageF32::filled(0.0));
        let a = ramp(20_000.0, 1000.0);
        for _ in 0..4 {
            st.equalize_pair(&a, &a, &mut oa, &mut ob, &mut ws).unwrap();
        }
        let before = sorted(&oa);
        // A sudden gain change: the running target keeps the frames' distribution close.
        let brighter = ramp(40_000.0, 3000.0);
        st.equalize_pair(&brighter, &brighter, &mut oa, &mut ob, &mut ws)
            .unwrap();
        assert_eq!(st.frames(), 5);
        let after = sorted(&oa);
        for (x, y) in before.iter().zip(after.iter()) {
            assert!((x - y).abs() < 0.05);
        }
    }

    #[test]
    fn constant_views_are_errors() {
        let mut ws = EqualizeWorkspace::new();
        let (mut oa, mut ob) = (ImageF32::filled(0.0), ImageF32::filled(0.0));
        let zero = Box::new(Img::filled(0));
        let sat = Box::new(Img::filled(u16::MAX));
        let ok = ramp(20_000.0, 0.0);
        assert_eq!(
            midway_pair(&zero, &ok, &mut oa, &mut ob, &mut ws),
            Err(EqualizeError::ConstantA)
        );
        assert_eq!(
            midway_pair(&ok, &sat, &mut oa, &mut ob, &mut ws),
            Err(EqualizeError::ConstantB)
        );
        let mut st = MidwayState::new(MidwayParams {
            window: 0,
            stretch: true,
        });
        assert_eq!(
            st.equalize_pair(&ok, &ok, &mut oa, &mut ob, &mut ws),
            Err(EqualizeError::BadParams)
        );
    }

    #[test]
    fn views_one_at_a_time_match_the_pair_at_once() {
        // A sequence of three pairs: the running target carries over in both forms.
        let mut pair = MidwayState::new(MidwayParams::new());
        let mut single = MidwayState::new(MidwayParams::new());
        let (mut ws1, mut ws2) = (EqualizeWorkspace::new(), EqualizeWorkspace::new());
        let (mut oa, mut ob) = (ImageF32::filled(0.0), ImageF32::filled(0.0));
        let mut one = ImageF32::filled(0.0);
        for k in 0..3 {
            let a = ramp(20_000.0 + 5_000.0 * k as f32, 1000.0);
            let b = ramp(50_000.0 - 9_000.0 * k as f32, 9000.0);
            pair.equalize_pair(&a, &b, &mut oa, &mut ob, &mut ws1)
                .unwrap();
            single.prepare_pair(&a, &b, &mut ws2).unwrap();
            single.equalize_view(View::A, &a, &mut one, &mut ws2);
            assert!(one == oa, "pair {k}, view A");
            single.equalize_view(View::B, &b, &mut one, &mut ws2);
            assert!(one == ob, "pair {k}, view B");
        }
    }
}

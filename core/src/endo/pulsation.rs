//! Vessel pulsation cue `P_v` (paper B, "Vascular pulsatile motion", eq. 5–8), streaming.
//!
//! Each frame: luminance → Gaussian/Laplacian pyramid → Riesz transform per level (the cheaper
//! equivalent of a complex steerable pyramid: its quaternionic phase carries the local phase
//! *and* the local orientation, so every orientation is covered at once) → phase difference to
//! the previous frame, accumulated into the local phase `φ·(cos θ, sin θ)` → temporal band-pass
//! tuned to the heart rate → amplitude-weighted spatial denoising → displacement per scale
//! `|Q̃_ω| / (2πω)` → mean over scales, `L` (eq. 7). `L` of the last `N` frames (paper B: 2 s)
//! sits in a ring buffer with an exact integer running sum, so each new frame costs the same.
//! [`PulsationState::probability`] averages the window, applies the spatial median, normalises
//! and maps through eq. 8, `P_v = 1/2 + atan((L − 0.3)/ε)/π`.
//!
//! The temporal filter is recursive (a 4th-order Butterworth high-pass at `low_hz` and a
//! 2nd-order low-pass at `high_hz`, as biquads with fixed state per pixel) instead of the
//! paper's ideal band-pass over the whole clip: it needs no frame history, and its steep
//! low side rejects breathing (≈0.2–0.3 Hz), the main rival motion.
//!
//! A motion gate restarts a pixel's filters where the phase jumps by more than sub-pixel
//! motion can, or the local amplitude changes by more than a factor (a tool passing, an
//! occlusion), at that pixel or a finer level's pixel under it, and holds its output at zero while they settle,
//! and restarts them again when the hold ends, so a tool that passed leaves no ringing behind.
//!
//! Memory: [`PulsationState`] holds 18 `f32` per pixel of two `W × H` buffers (the pyramid,
//! see [`super::pyramid`]) plus the window's `N` `u16` images and a `u32` sum; for 480×270 and
//! `N = 60` that is ≈ 18.7 MB + 15.6 MB + 0.5 MB. [`PulsationWorkspace`] adds ≈ 8 MB of scratch.
//! Both are all-zero valid (`const fn new`), so the host places them with `boxed_zeroed`.

use super::filters::{median_filter, percentile, BandPass};
use super::pyramid::{
    convolve_sep, convolve_sep_in_place, decimate, gaussian_kernel, level_geom, Pyr, BINOMIAL5,
};
use super::{luma_of, Rgb8};
use crate::config::{MAX_PULSE_DENOISE_RADIUS, MAX_PULSE_LEVELS, MAX_PULSE_MEDIAN_RADIUS};
use crate::image::{Image, ImageF32, ImageU16};
use core::fmt;

/// Storage unit of `L` in the window ring buffer, in pixels of displacement: `L` is kept as
/// `u16` multiples of this (so at most 6.5535 px, far above any pulsation) and summed exactly.
pub const L_QUANTUM_PX: f32 = 1.0e-4;

/// Peak spatial frequency of every band of the pyramid, in cycles per level pixel: the band is
/// `G − B(G)` with `B` the binomial low-pass, whose response `(1 − cos⁴ πf)·cos⁴(πf/2)` peaks
/// near 0.3. Converts phase to displacement, `d = φ / (2π·0.3)`.
pub const BAND_PEAK_CYCLES_PER_PX: f32 = 0.3;

/// Per-pixel temporal state: previous Riesz triple (3), accumulated phase (2), the band-pass
/// biquads' states (3 biquads × 2 components × 2) and the motion gate's hold counter (1).
type PixelState = [f32; 18];

/// Index of the motion gate's hold counter (frames left) in [`PixelState`].
const HOLD: usize = 17;

/// Parameters of the pulsation cue, defaults from paper B and its reference \[2\].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct PulsationParams {
    /// Frame rate of the feed, in frames per second (default 30, the da Vinci feed).
    pub fps: f32,
    /// Low cut-off `B_L` of the band-pass, Hz (default 0.8: passes 60 bpm, rejects breathing).
    pub low_hz: f32,
    /// High cut-off `B_H` of the band-pass, Hz (default 2.0: passes 100 bpm and its rise).
    pub high_hz: f32,
    /// Length of the pulsation window, seconds (default 2.0, paper B); the state's `N` must be
    /// `round(window_s · fps)`.
    pub window_s: f32,
    /// Finest pyramid level used (0 = the frame itself; default 0).
    pub first_level: usize,
    /// Number of scales combined into `L`, `1..=MAX_PULSE_LEVELS` (default 4: 1, 1/2, 1/4, 1/8).
    pub levels: usize,
    /// Standard deviation of the amplitude-weighted Gaussian that denoises the band-passed
    /// phase, in level pixels (default 4.0: its 2σ radius fills `MAX_PULSE_DENOISE_RADIUS`;
    /// tuned on simulated renal vessels, whose fat footprints are 25–70 px wide at 480×270).
    pub denoise_sigma: f32,
    /// Radius of the spatial median applied to the window-averaged `L`, pixels (default 3:
    /// a 7×7 median), at most `MAX_PULSE_MEDIAN_RADIUS`.
    pub median_radius: usize,
    /// Percentile of the window-averaged `L` that normalises it to about `[0, 1]` (the paper's
    /// `C`; default 0.99).
    pub norm_percentile: f32,
    /// Percentile of the window-averaged `L` taken as the background level and subtracted
    /// before the normalisation (default 0.5, the median: most of a view does not pulsate, so
    /// that `L − median` is the excess motion; 0 keeps paper B's plain `L / C`).
    pub background_percentile: f32,
    /// Smallest normaliser, pixels of displacement (default 0.02): a scene with no pulsation
    /// is not blown up to look like one.
    pub min_norm_px: f32,
    /// Threshold of eq. 8 on the normalised `L` (default 0.3, paper B).
    pub threshold: f32,
    /// Slope `ε` of eq. 8 (default 0.1, paper B).
    pub epsilon: f32,
    /// Leak of the phase accumulator per frame (default 0.999): keeps the accumulated phase
    /// bounded over hours; its high-pass pole (≈0.005 Hz at 30 fps) is far below `low_hz`.
    pub phase_leak: f32,
    /// Frames whose fraction of saturated pixels (luma ≥ 250) exceeds this are refused
    /// (default 0.5).
    pub max_saturated_fraction: f32,
    /// Frames whose luma standard deviation is below this (8-bit units) are refused as blank
    /// (default 1.0).
    pub min_luma_std: f32,
    /// A frame whose luma differs from the previous one by less than this everywhere (8-bit
    /// units) is refused as frozen, i.e. a repeated frame of a stalled feed (default 0.5).
    pub frozen_tolerance: f32,
    /// Motion gate: a phase step above this (radians per frame, at any level) is no sub-pixel
    /// pulsation but a tool passing, an occlusion or a cut; the pixel's filters restart and
    /// its output is held at zero (default 1.2 rad: 0.64 level pixels per frame, twice the
    /// step of breathing at 1 mm, four times that of a 0.5 px pulse at 100 bpm).
    pub gate_rad: f32,
    /// Frames the output of a gated pixel stays at zero while its filters settle (default 30,
    /// a second at 30 fps: the band-pass's impulse response has decayed by then).
    pub gate_hold_frames: u16,
    /// Motion gate on the local amplitude: a change by more than this factor from one frame
    /// to the next (up or down) is an occlusion, not a pulse (default 2.0).
    pub gate_amplitude_ratio: f32,
    /// The gate only acts where the local amplitude (now or before) is at least this, in
    /// 8-bit grey levels (default 3.0): below it the phase is camera noise, not motion.
    pub gate_min_amplitude: f32,
}

impl PulsationParams {
    /// Paper B's defaults (see each field).
    pub const fn paper() -> Self {
        Self {
            fps: 30.0,
            low_hz: 0.8,
            high_hz: 2.0,
            window_s: 2.0,
            first_level: 0,
            levels: 4,
            denoise_sigma: 4.0,
            median_radius: 3,
            norm_percentile: 0.99,
            background_percentile: 0.5,
            min_norm_px: 0.02,
            threshold: 0.3,
            epsilon: 0.1,
            phase_leak: 0.999,
            max_saturated_fraction: 0.5,
            min_luma_std: 1.0,
            frozen_tolerance: 0.5,
            gate_rad: 1.2,
            gate_hold_frames: 30,
            gate_amplitude_ratio: 2.0,
            gate_min_amplitude: 3.0,
        }
    }

    fn validate<const W: usize, const H: usize>(&self) -> Result<(), PulsationError> {
        let finite = [
            self.fps,
            self.low_hz,
            self.high_hz,
            self.window_s,
            self.denoise_sigma,
            self.norm_percentile,
            self.background_percentile,
            self.min_norm_px,
            self.threshold,
            self.epsilon,
            self.phase_leak,
            self.max_saturated_fraction,
            self.min_luma_std,
            self.frozen_tolerance,
            self.gate_rad,
            self.gate_amplitude_ratio,
            self.gate_min_amplitude,
        ];
        if finite.iter().any(|v| !v.is_finite())
            || self.fps <= 0.0
            || !(self.low_hz > 0.0 && self.low_hz < self.high_hz && self.high_hz < 0.5 * self.fps)
            || self.epsilon <= 0.0
            || self.gate_rad <= 0.0
            || self.gate_amplitude_ratio <= 1.0
            || self.min_norm_px <= 0.0
            || !(0.0..=1.0).contains(&self.norm_percentile)
            || !(0.0..=self.norm_percentile).contains(&self.background_percentile)
            || !(0.0..=1.0).contains(&self.phase_leak)
            || self.median_radius > MAX_PULSE_MEDIAN_RADIUS
        {
            return Err(PulsationError::InvalidParams);
        }
        let last = self.first_level + self.levels;
        if self.levels == 0 || last > MAX_PULSE_LEVELS {
            return Err(PulsationError::TooManyLevels);
        }
        let g = level_geom::<W, H>(last - 1);
        if g.w < 8 || g.h < 8 {
            return Err(PulsationError::TooManyLevels);
        }
        Ok(())
    }
}

impl Default for PulsationParams {
    fn default() -> Self {
        Self::paper()
    }
}

/// Why a frame or a query of the pulsation cue was refused.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum PulsationError {
    /// A parameter is non-finite or out of range (cut-offs must satisfy `0 < low < high < fps/2`).
    InvalidParams,
    /// The coarsest requested level would be under 8×8 pixels, or more than `MAX_PULSE_LEVELS`.
    TooManyLevels,
    /// The window of the state (`N` frames) does not match `window_s · fps` of the caller.
    WindowMismatch {
        /// Frames the caller's window needs.
        need: usize,
        /// Frames the state holds.
        capacity: usize,
    },
    /// Too many saturated pixels (glare, a light-source fault).
    SaturatedFrame,
    /// The frame is (nearly) constant: a blank or disconnected feed.
    BlankFrame,
    /// The frame repeats the previous one: the feed is frozen.
    FrozenFrame,
    /// Fewer frames than the window have been pushed: the clip is shorter than the window.
    WindowNotFull {
        /// Frames pushed so far.
        have: usize,
        /// Frames the window needs.
        need: usize,
    },
}

impl fmt::Display for PulsationError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::InvalidParams => f.write_str("invalid pulsation parameters"),
            Self::TooManyLevels => f.write_str("too many pyramid levels for the frame size"),
            Self::WindowMismatch { need, capacity } => write!(
                f,
                "pulsation window of {need} frames does not match the state's {capacity}"
            ),
            Self::SaturatedFrame => f.write_str("frame is saturated"),
            Self::BlankFrame => f.write_str("frame is blank (no contrast)"),
            Self::FrozenFrame => f.write_str("frame repeats the previous one (frozen feed)"),
            Self::WindowNotFull { have, need } => write!(
                f,
                "clip shorter than the pulsation window: {have} frames, need {need}"
            ),
        }
    }
}

impl core::error::Error for PulsationError {}

/// Scratch memory of the pulsation cue (contents are meaningless between calls).
pub struct PulsationWorkspace<const W: usize, const H: usize> {
    luma: ImageF32<W, H>,
    gauss: Pyr<f32, W, H>,
    blur: Pyr<f32, W, H>,
    tmp: Pyr<f32, W, H>,
    wc: Pyr<f32, W, H>,
    ws: Pyr<f32, W, H>,
    wa: Pyr<f32, W, H>,
    lframe: ImageF32<W, H>,
    lavg: ImageF32<W, H>,
    // Motion-gate flags of this frame, of the level before (fine) and the current one,
    // alternating by level parity.
    gate_even: Image<u8, W, H>,
    gate_odd: Image<u8, W, H>,
}

impl<const W: usize, const H: usize> PulsationWorkspace<W, H> {
    /// An empty workspace. Usable in a `static`; all-zero bits are the same value.
    pub const fn new() -> Self {
        Self {
            luma: Image::filled(0.0),
            gauss: Pyr::filled(0.0),
            blur: Pyr::filled(0.0),
            tmp: Pyr::filled(0.0),
            wc: Pyr::filled(0.0),
            ws: Pyr::filled(0.0),
            wa: Pyr::filled(0.0),
            lframe: Image::filled(0.0),
            lavg: Image::filled(0.0),
            gate_even: Image::filled(0),
            gate_odd: Image::filled(0),
        }
    }

    /// The window-averaged, median-filtered and normalised `L` of the last
    /// [`PulsationState::probability`] call (dimensionless, ≈ `[0, 1]`).
    pub fn l_normalised(&self) -> &ImageF32<W, H> {
        &self.lavg
    }
}

impl<const W: usize, const H: usize> Default for PulsationWorkspace<W, H> {
    fn default() -> Self {
        Self::new()
    }
}

/// Streaming state of the pulsation cue over a window of `N` frames.
pub struct PulsationState<const W: usize, const H: usize, const N: usize> {
    px: Pyr<PixelState, W, H>,
    prev_luma: ImageF32<W, H>,
    ring: [ImageU16<W, H>; N],
    sum: Image<u32, W, H>,
    head: usize,
    count: usize,
    frames: u64,
}

/// What [`PulsationState::probability`] measured.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct PulsationSummary {
    /// The normaliser `C`: the `norm_percentile` of the window-averaged `L` less the
    /// background, pixels.
    pub norm_px: f32,
    /// The background level: the `background_percentile` of the window-averaged `L`, pixels.
    pub background_px: f32,
    /// Largest window-averaged displacement `L`, pixels.
    pub max_px: f32,
    /// Frames pushed since the last reset.
    pub frames: u64,
}

impl<const W: usize, const H: usize, const N: usize> PulsationState<W, H, N> {
    /// An empty state (no frame seen). Usable in a `static`; all-zero bits are the same value.
    pub const fn new() -> Self {
        Self {
            px: Pyr::filled([0.0; 18]),
            prev_luma: Image::filled(0.0),
            ring: [const { Image::filled(0) }; N],
            sum: Image::filled(0),
            head: 0,
            count: 0,
            frames: 0,
        }
    }

    /// Forgets every frame (a new clip).
    pub fn reset(&mut self) {
        self.px.fill([0.0; 18]);
        for r in self.ring.iter_mut() {
            r.fill(0);
        }
        self.sum.fill(0);
        self.head = 0;
        self.count = 0;
        self.frames = 0;
    }

    /// Frames in the window so far (at most `N`).
    pub fn frames_in_window(&self) -> usize {
        self.count
    }

    /// Pushes one RGB frame. Cost is the same for every frame: about `W·H·(4/3)` pixel updates
    /// of a few dozen operations, plus the per-level filters. A refused frame (saturated,
    /// blank, frozen) leaves the state unchanged.
    pub fn push_frame(
        &mut self,
        frame: &Image<Rgb8, W, H>,
        params: &PulsationParams,
        ws: &mut PulsationWorkspace<W, H>,
    ) -> Result<(), PulsationError> {
        params.validate::<W, H>()?;
        Self::check_window(params.window_s, params.fps)?;
        ws.luma.map_from(frame, luma_of);
        check_frame(&ws.luma, frame, params)?;
        if self.frames > 0 {
            let mut max_diff = 0.0f32;
            for (a, b) in ws.luma.as_slice().iter().zip(self.prev_luma.as_slice()) {
                max_diff = max_diff.max((a - b).abs());
            }
            if max_diff < params.frozen_tolerance {
                return Err(PulsationError::FrozenFrame);
            }
        }
        self.prev_luma.copy_from(&ws.luma);

        build_pyramid::<W, H>(ws, params.first_level + params.levels);
        let bp = BandPass::design(params);
        let mut kernel = [0.0; 2 * MAX_PULSE_DENOISE_RADIUS + 1];
        let klen = gaussian_kernel(params.denoise_sigma, &mut kernel);
        let first = self.frames == 0;
        ws.lframe.fill(0.0);
        for s in params.first_level..params.first_level + params.levels {
            self.update_level(s, first, params, &bp, ws);
            let g = level_geom::<W, H>(s);
            // Amplitude-weighted denoising: low-amplitude pixels carry unreliable phase.
            convolve_sep_in_place(ws.wc.buf_mut(s), ws.tmp.buf_mut(s), g, &kernel[..klen]);
            convolve_sep_in_place(ws.ws.buf_mut(s), ws.tmp.buf_mut(s), g, &kernel[..klen]);
            convolve_sep_in_place(ws.wa.buf_mut(s), ws.tmp.buf_mut(s), g, &kernel[..klen]);
            let to_px = (1u32 << s) as f32
                / (2.0 * core::f32::consts::PI * BAND_PEAK_CYCLES_PER_PX)
                / params.levels as f32;
            accumulate_level::<W, H>(s, to_px, ws);
        }
        self.push_l(&ws.lframe);
        self.frames += 1;
        Ok(())
    }

    fn update_level(
        &mut self,
        s: usize,
        first: bool,
        params: &PulsationParams,
        bp: &BandPass,
        ws: &mut PulsationWorkspace<W, H>,
    ) {
        let g = level_geom::<W, H>(s);
        let gauss = ws.gauss.buf(s);
        let blur = ws.blur.buf(s);
        let st = self.px.buf_mut(s);
        let (wc, wsn, wa) = (ws.wc.buf_mut(s), ws.ws.buf_mut(s), ws.wa.buf_mut(s));
        let band = |x: usize, y: usize| gauss[g.at(x, y)] - blur[g.at(x, y)];
        let (leak, gate, hold) = (params.phase_leak, params.gate_rad, params.gate_hold_frames);
        // Flags of the finer level (written by the previous call) and of this one.
        let (fine, cur) = if s.is_multiple_of(2) {
            (&ws.gate_odd, &mut ws.gate_even)
        } else {
            (&ws.gate_even, &mut ws.gate_odd)
        };
        let gf = level_geom::<W, H>(s.saturating_sub(1));
        let check_fine = s > params.first_level;
        let ratio2 = params.gate_amplitude_ratio * params.gate_amplitude_ratio;
        let floor2 = params.gate_min_amplitude * params.gate_min_amplitude;
        for y in 0..g.h {
            let (ym, yp) = (y.saturating_sub(1), (y + 1).min(g.h - 1));
            for x in 0..g.w {
                let (xm, xp) = (x.saturating_sub(1), (x + 1).min(g.w - 1));
                let i = g.at(x, y);
                let b = band(x, y);
                // Riesz transform by the 3-tap approximation [-1/2, 0, 1/2].
                let r1 = 0.5 * (band(xp, y) - band(xm, y));
                let r2 = 0.5 * (band(x, yp) - band(x, ym));
                let p = &mut st[i];
                let (mut dc, mut ds) = if first {
                    (0.0, 0.0)
                } else {
                    quaternion_phase_step(b, r1, r2, p[0], p[1], p[2])
                };
                let a2 = b * b + r1 * r1 + r2 * r2;
                let pa2 = p[0] * p[0] + p[1] * p[1] + p[2] * p[2];
                let strong = a2.max(pa2) >= floor2;
                let jump = !first && strong && (a2 > ratio2 * pa2 || pa2 > ratio2 * a2);
                p[0] = b;
                p[1] = r1;
                p[2] = r2;
                let mut trigger = jump || (strong && !(dc * dc + ds * ds <= gate * gate));
                if check_fine && !trigger {
                    // A coarse pixel is gated with any finer pixel under or next to it.
                    let (x0, y0) = ((2 * x).saturating_sub(1), (2 * y).saturating_sub(1));
                    'fine: for yy in y0..(2 * y + 3).min(gf.h) {
                        for xx in x0..(2 * x + 3).min(gf.w) {
                            if fine.as_slice()[gf.at(xx, yy)] != 0 {
                                trigger = true;
                                break 'fine;
                            }
                        }
                    }
                }
                cur.as_mut_slice()[i] = trigger as u8;
                if trigger {
                    // Gross motion: restart the accumulator and the filters, hold the output.
                    p[3..HOLD].fill(0.0);
                    p[HOLD] = hold as f32;
                    (dc, ds) = (0.0, 0.0);
                }
                p[3] = leak * p[3] + dc;
                p[4] = leak * p[4] + ds;
                let (pc, ps) = (p[3], p[4]);
                let mut fc = bp.run(pc, &mut p[5..11]);
                let mut fs = bp.run(ps, &mut p[11..17]);
                if p[HOLD] > 0.0 {
                    p[HOLD] -= 1.0;
                    (fc, fs) = (0.0, 0.0);
                    if p[HOLD] <= 0.0 {
                        // Forget what the filters saw while the motion died down.
                        p[3..HOLD].fill(0.0);
                    }
                }
                let a = libm::sqrtf(a2);
                wc[i] = a * fc;
                wsn[i] = a * fs;
                wa[i] = a;
            }
        }
    }

    fn push_l(&mut self, lframe: &ImageF32<W, H>) {
        if N == 0 {
            return;
        }
        let slot = &mut self.ring[self.head];
        for ((q, s), &l) in slot
            .as_mut_slice()
            .iter_mut()
            .zip(self.sum.as_mut_slice())
            .zip(lframe.as_slice())
        {
            let nq = if l.is_finite() {
                (l / L_QUANTUM_PX).clamp(0.0, u16::MAX as f32) as u16
            } else {
                0
            };
            *s = *s - *q as u32 + nq as u32;
            *q = nq;
        }
        self.head = (self.head + 1) % N;
        self.count = (self.count + 1).min(N);
    }

    /// `P_v` of the last `N` frames into `out` (eq. 8), in `[0, 1]`: window mean of `L`,
    /// `(2r+1)²` median, less the `background_percentile` value (clamped at 0), divided by
    /// the `norm_percentile` value less the same (at least `min_norm_px`), then
    /// `1/2 + atan((L − threshold)/ε)/π`. The normalised `L` stays in the workspace
    /// ([`PulsationWorkspace::l_normalised`]). Cost: `W·H·(2r+1)²` comparisons at most.
    pub fn probability(
        &self,
        params: &PulsationParams,
        ws: &mut PulsationWorkspace<W, H>,
        out: &mut ImageF32<W, H>,
    ) -> Result<PulsationSummary, PulsationError> {
        params.validate::<W, H>()?;
        if N == 0 || self.count < N {
            return Err(PulsationError::WindowNotFull {
                have: self.count,
                need: N,
            });
        }
        let scale = L_QUANTUM_PX / N as f32;
        for (d, &s) in ws.lframe.as_mut_slice().iter_mut().zip(self.sum.as_slice()) {
            *d = s as f32 * scale;
        }
        median_filter(&ws.lframe, &mut ws.lavg, params.median_radius);
        let (top, max) = percentile(&ws.lavg, params.norm_percentile);
        let bg = if params.background_percentile > 0.0 {
            percentile(&ws.lavg, params.background_percentile)
                .0
                .min(top)
        } else {
            0.0
        };
        let c = (top - bg).max(params.min_norm_px);
        for (l, o) in ws.lavg.as_mut_slice().iter_mut().zip(out.as_mut_slice()) {
            *l = ((*l - bg) / c).max(0.0);
            *o =
                0.5 + libm::atanf((*l - params.threshold) / params.epsilon) / core::f32::consts::PI;
        }
        Ok(PulsationSummary {
            norm_px: c,
            background_px: bg,
            max_px: max,
            frames: self.frames,
        })
    }

    /// Checks that this state's window `N` is `round(window_s · fps)` frames.
    pub fn check_window(window_s: f32, fps: f32) -> Result<(), PulsationError> {
        let need = libm::roundf(window_s * fps);
        if !need.is_finite() || need < 1.0 || need as usize != N {
            return Err(PulsationError::WindowMismatch {
                need: if need.is_finite() && need > 0.0 {
                    need as usize
                } else {
                    0
                },
                capacity: N,
            });
        }
        Ok(())
    }
}

impl<const W: usize, const H: usize, const N: usize> Default for PulsationState<W, H, N> {
    fn default() -> Self {
        Self::new()
    }
}

fn check_frame<const W: usize, const H: usize>(
    luma: &ImageF32<W, H>,
    frame: &Image<Rgb8, W, H>,
    p: &PulsationParams,
) -> Result<(), PulsationError> {
    let n = (W * H).max(1) as f32;
    let saturated = frame
        .as_slice()
        .iter()
        .filter(|c| c[0] >= 250 && c[1] >= 250 && c[2] >= 250)
        .count() as f32;
    if saturated / n > p.max_saturated_fraction {
        return Err(PulsationError::SaturatedFrame);
    }
    let mean = luma.as_slice().iter().sum::<f32>() / n;
    let var = luma
        .as_slice()
        .iter()
        .map(|&v| (v - mean) * (v - mean))
        .sum::<f32>()
        / n;
    if !(libm::sqrtf(var) >= p.min_luma_std) {
        return Err(PulsationError::BlankFrame);
    }
    Ok(())
}

/// Builds the Gaussian pyramid `G_s` (`G_0` = binomial-blurred luma, so that level 0's band is
/// shaped like the others) and `B(G_s)`, from which each level's band is `G_s − B(G_s)`.
fn build_pyramid<const W: usize, const H: usize>(ws: &mut PulsationWorkspace<W, H>, levels: usize) {
    let g0 = level_geom::<W, H>(0);
    convolve_sep(
        ws.luma.as_slice(),
        ws.gauss.buf_mut(0),
        ws.tmp.buf_mut(0),
        g0,
        &BINOMIAL5,
    );
    for s in 0..levels {
        let g = level_geom::<W, H>(s);
        convolve_sep(
            ws.gauss.buf(s),
            ws.blur.buf_mut(s),
            ws.tmp.buf_mut(s),
            g,
            &BINOMIAL5,
        );
        if s + 1 < levels {
            let gn = level_geom::<W, H>(s + 1);
            decimate(ws.blur.buf(s), g, ws.gauss.buf_mut(s + 1), gn);
        }
    }
}

/// Quaternionic phase difference between the Riesz triples `(b, r1, r2)` now and `(pb, pr1,
/// pr2)` before: the phase step times the local orientation `(cos θ, sin θ)`, in radians.
#[inline]
fn quaternion_phase_step(b: f32, r1: f32, r2: f32, pb: f32, pr1: f32, pr2: f32) -> (f32, f32) {
    let re = b * pb + r1 * pr1 + r2 * pr2;
    let qx = pb * r1 - b * pr1;
    let qy = pb * r2 - b * pr2;
    let vn = libm::sqrtf(qx * qx + qy * qy);
    if !(vn > 1.0e-12) {
        return (0.0, 0.0);
    }
    let dphi = libm::atan2f(vn, re);
    (dphi * qx / vn, dphi * qy / vn)
}

/// Adds level `s`'s denoised displacement `|Q̃| · to_px` to `ws.lframe`, bilinearly
/// upsampled to the frame.
fn accumulate_level<const W: usize, const H: usize>(
    s: usize,
    to_px: f32,
    ws: &mut PulsationWorkspace<W, H>,
) {
    let g = level_geom::<W, H>(s);
    let (wc, wsn, wa) = (ws.wc.buf(s), ws.ws.buf(s), ws.wa.buf(s));
    // The displacement of the level into `tmp` first, then upsample.
    let tmp = ws.tmp.buf_mut(s);
    for y in 0..g.h {
        for x in 0..g.w {
            let i = g.at(x, y);
            let a = wa[i];
            tmp[i] = if a > 1.0e-6 {
                libm::sqrtf(wc[i] * wc[i] + wsn[i] * wsn[i]) / a * to_px
            } else {
                0.0
            };
        }
    }
    let inv = 1.0 / (1u32 << s) as f32;
    // Each level row is interpolated along x once for the `2^s` frame rows that share it.
    let (mut top, mut bot) = ([0.0f32; W], [0.0f32; W]);
    let mut cached: Option<usize> = None;
    let lerp_row = |yl: usize, out: &mut [f32; W]| {
        for (x, o) in out.iter_mut().enumerate() {
            let fx = ((x as f32 + 0.5) * inv - 0.5).clamp(0.0, (g.w - 1) as f32);
            let x0 = fx as usize;
            let x1 = (x0 + 1).min(g.w - 1);
            let tx = fx - x0 as f32;
            *o = tmp[g.at(x0, yl)] * (1.0 - tx) + tmp[g.at(x1, yl)] * tx;
        }
    };
    for y in 0..H {
        let fy = ((y as f32 + 0.5) * inv - 0.5).clamp(0.0, (g.h - 1) as f32);
        let y0 = fy as usize;
        let y1 = (y0 + 1).min(g.h - 1);
        let ty = fy - y0 as f32;
        if cached != Some(y0) {
            lerp_row(y0, &mut top);
            lerp_row(y1, &mut bot);
            cached = Some(y0);
        }
        let row = ws.lframe.row_mut(y);
        for ((o, &t), &b) in row.iter_mut().zip(&top).zip(&bot) {
            *o += t * (1.0 - ty) + b * ty;
        }
    }
}

#[cfg(test)]
#[path = "pulsation_tests.rs"]
mod tests;

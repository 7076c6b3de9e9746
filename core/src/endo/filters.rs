//! Filters of the pulsation cue: the recursive temporal band-pass (cascaded biquads with fixed
//! state per pixel), the spatial median and a histogram percentile.

use super::pulsation::PulsationParams;
use crate::config::MAX_PULSE_MEDIAN_RADIUS;
use crate::image::ImageF32;

/// Three cascaded biquads (direct form II transposed): two Butterworth high-pass sections
/// (4th order at `low_hz`) and one Butterworth low-pass (2nd order at `high_hz`).
pub struct BandPass {
    c: [[f32; 5]; 3],
}

impl BandPass {
    /// The band-pass of `p`: high-pass at `p.low_hz`, low-pass at `p.high_hz`, at `p.fps`.
    pub fn design(p: &PulsationParams) -> Self {
        let hp = |q: f64| biquad(p.low_hz as f64 / p.fps as f64, q, true);
        let lp = biquad(
            p.high_hz as f64 / p.fps as f64,
            core::f64::consts::FRAC_1_SQRT_2,
            false,
        );
        Self {
            c: [hp(0.541_196_1), hp(1.306_563), lp],
        }
    }

    /// Filters one sample through the cascade, `z` holding the 3 × 2 states.
    #[inline]
    pub fn run(&self, x: f32, z: &mut [f32]) -> f32 {
        let mut v = x;
        for (k, c) in self.c.iter().enumerate() {
            let (z1, z2) = (z[2 * k], z[2 * k + 1]);
            let y = c[0] * v + z1;
            z[2 * k] = c[1] * v - c[3] * y + z2;
            z[2 * k + 1] = c[2] * v - c[4] * y;
            v = y;
        }
        v
    }
}

/// RBJ biquad `[b0, b1, b2, a1, a2]` (normalised by `a0`) at `f` cycles per sample.
fn biquad(f: f64, q: f64, high_pass: bool) -> [f32; 5] {
    let w0 = 2.0 * core::f64::consts::PI * f;
    let (sn, cs) = (libm::sin(w0), libm::cos(w0));
    let alpha = sn / (2.0 * q);
    let a0 = 1.0 + alpha;
    let (b0, b1) = if high_pass {
        ((1.0 + cs) / 2.0, -(1.0 + cs))
    } else {
        ((1.0 - cs) / 2.0, 1.0 - cs)
    };
    [
        (b0 / a0) as f32,
        (b1 / a0) as f32,
        (b0 / a0) as f32,
        (-2.0 * cs / a0) as f32,
        ((1.0 - alpha) / a0) as f32,
    ]
}

/// `(2r+1)²` median of `src` into `dst`, windows clipped at the borders.
pub fn median_filter<const W: usize, const H: usize>(
    src: &ImageF32<W, H>,
    dst: &mut ImageF32<W, H>,
    r: usize,
) {
    const CAP: usize = (2 * MAX_PULSE_MEDIAN_RADIUS + 1) * (2 * MAX_PULSE_MEDIAN_RADIUS + 1);
    let r = r.min(MAX_PULSE_MEDIAN_RADIUS);
    let mut win = [0.0f32; CAP];
    for y in 0..H {
        for x in 0..W {
            let mut n = 0;
            for yy in y.saturating_sub(r)..(y + r + 1).min(H) {
                for &v in &src.row(yy)[x.saturating_sub(r)..(x + r + 1).min(W)] {
                    win[n] = v;
                    n += 1;
                }
            }
            let w = &mut win[..n];
            let k = n / 2;
            w.select_nth_unstable_by(k, f32::total_cmp);
            dst.set(x, y, w[k]);
        }
    }
}

/// The `q`-quantile of `img` (non-negative values) from a 4096-bin histogram over
/// `[0, max]`, and the maximum.
pub fn percentile<const W: usize, const H: usize>(img: &ImageF32<W, H>, q: f32) -> (f32, f32) {
    const BINS: usize = 4096;
    let max = img
        .as_slice()
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(0.0f32, f32::max);
    if max <= 0.0 {
        return (0.0, 0.0);
    }
    let mut hist = [0u32; BINS];
    for &v in img.as_slice() {
        if v.is_finite() && v > 0.0 {
            let b = ((v / max) * (BINS - 1) as f32) as usize;
            hist[b.min(BINS - 1)] += 1;
        }
    }
    let target = (q * (W * H) as f32) as u64;
    let zeros = img.as_slice().iter().filter(|v| !(**v > 0.0)).count() as u64;
    let mut acc = zeros;
    for (b, &h) in hist.iter().enumerate() {
        acc += h as u64;
        if acc >= target {
            return ((b as f32 + 0.5) / (BINS - 1) as f32 * max, max);
        }
    }
    (max, max)
}

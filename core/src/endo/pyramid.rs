//! Fixed-size image pyramids and the small separable filters the endoscopic cues share.
//!
//! Const generics cannot spell `W / 2`, so a [`Pyr`] stores its levels in two `W × H` images:
//! level 0 fills the first, and levels `1..` sit side by side in the top rows of the second
//! (level 1 at column 0, level 2 right of it, ...). Level `s` is `(W >> s) × (H >> s)` pixels
//! with a row stride of `W`; [`level_geom`] says where it lies.

use crate::config::MAX_PULSE_DENOISE_RADIUS;
use crate::image::Image;

/// Where one pyramid level lies inside its buffer: first pixel, size, row stride `W`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Geom {
    /// Index of the level's pixel (0, 0) in the buffer's row-major slice.
    pub base: usize,
    /// Level width in pixels.
    pub w: usize,
    /// Level height in pixels.
    pub h: usize,
    /// Row stride of the buffer (the full width `W`).
    pub stride: usize,
}

impl Geom {
    /// Index of pixel `(x, y)` of the level in its buffer.
    #[inline]
    pub const fn at(&self, x: usize, y: usize) -> usize {
        self.base + y * self.stride + x
    }
}

/// The geometry of level `s` of a `W × H` pyramid. Level 0 is the frame; level `s ≥ 1` is
/// `(W >> s) × (H >> s)` and starts at column `Σ_{k<s, k≥1} W >> k` of the second buffer.
pub const fn level_geom<const W: usize, const H: usize>(s: usize) -> Geom {
    if s == 0 {
        return Geom {
            base: 0,
            w: W,
            h: H,
            stride: W,
        };
    }
    let mut x0 = 0;
    let mut k = 1;
    while k < s {
        x0 += W >> k;
        k += 1;
    }
    Geom {
        base: x0,
        w: W >> s,
        h: H >> s,
        stride: W,
    }
}

/// A pyramid of `T` pixels stored in two `W × H` images (see the module docs).
#[derive(Debug, Clone)]
pub struct Pyr<T, const W: usize, const H: usize> {
    l0: Image<T, W, H>,
    up: Image<T, W, H>,
}

impl<T: Copy, const W: usize, const H: usize> Pyr<T, W, H> {
    /// A pyramid with every pixel of every level set to `v`. Usable in a `static`.
    pub const fn filled(v: T) -> Self {
        Self {
            l0: Image::filled(v),
            up: Image::filled(v),
        }
    }

    /// The buffer holding level `s` (index it with [`level_geom`]).
    #[inline]
    pub fn buf(&self, s: usize) -> &[T] {
        if s == 0 {
            self.l0.as_slice()
        } else {
            self.up.as_slice()
        }
    }

    /// The buffer holding level `s`, mutable.
    #[inline]
    pub fn buf_mut(&mut self, s: usize) -> &mut [T] {
        if s == 0 {
            self.l0.as_mut_slice()
        } else {
            self.up.as_mut_slice()
        }
    }

    /// Sets every pixel of both buffers to `v`.
    pub fn fill(&mut self, v: T) {
        self.l0.fill(v);
        self.up.fill(v);
    }
}

/// The 5-tap binomial kernel `[1 4 6 4 1] / 16`: the pyramid's anti-alias low-pass
/// (frequency response `cos⁴(πf)`).
pub const BINOMIAL5: [f32; 5] = [0.0625, 0.25, 0.375, 0.25, 0.0625];

/// Separable convolution of one level with a symmetric kernel `k` of odd length `2r + 1`
/// (`r ≤ MAX_PULSE_DENOISE_RADIUS`), replicate borders. `src` and `dst` may be the same level
/// of different buffers; `tmp` is a scratch buffer with the same geometry. `W·H·(2r+1)·2` taps.
pub fn convolve_sep(src: &[f32], dst: &mut [f32], tmp: &mut [f32], g: Geom, k: &[f32]) {
    if g.w == 0 || g.h == 0 || k.is_empty() {
        return;
    }
    convolve_rows(src, tmp, g, k);
    convolve_columns(tmp, dst, g, k);
}

/// Like [`convolve_sep`] but in place: `buf` is filtered through `tmp` and back.
pub fn convolve_sep_in_place(buf: &mut [f32], tmp: &mut [f32], g: Geom, k: &[f32]) {
    if g.w == 0 || g.h == 0 || k.is_empty() {
        return;
    }
    convolve_rows(buf, tmp, g, k);
    convolve_columns(tmp, buf, g, k);
}

/// The horizontal pass of [`convolve_sep`]: `dst = src ⊛ k` along rows, replicate borders.
/// Each output sums its taps in kernel order, so the interior (tap by tap over the whole row,
/// which vectorises) and the clamped borders give the same bits as [`convolve_rows_reference`].
fn convolve_rows(src: &[f32], dst: &mut [f32], g: Geom, k: &[f32]) {
    let r = k.len() / 2;
    let w = g.w;
    for y in 0..g.h {
        let row = g.at(0, y);
        let s = &src[row..row + w];
        let d = &mut dst[row..row + w];
        let clamped = |x: usize| {
            let mut acc = 0.0f32;
            for (j, &kj) in k.iter().enumerate() {
                acc += kj * s[(x + j).saturating_sub(r).min(w - 1)];
            }
            acc
        };
        if w <= 2 * r {
            for (x, o) in d.iter_mut().enumerate() {
                *o = clamped(x);
            }
            continue;
        }
        let n = w - 2 * r;
        let inner = &mut d[r..w - r];
        inner.fill(0.0);
        for (j, &kj) in k.iter().enumerate() {
            for (o, &v) in inner.iter_mut().zip(&s[j..j + n]) {
                *o += kj * v;
            }
        }
        for x in (0..r).chain(w - r..w) {
            d[x] = clamped(x);
        }
    }
}

/// The horizontal pass pixel by pixel, every tap's index clamped: what [`convolve_rows`] must
/// equal.
#[cfg(test)]
fn convolve_rows_reference(src: &[f32], dst: &mut [f32], g: Geom, k: &[f32]) {
    let r = k.len() / 2;
    for y in 0..g.h {
        let row = g.at(0, y);
        for x in 0..g.w {
            let mut acc = 0.0f32;
            for (j, &kj) in k.iter().enumerate() {
                let xx = (x + j).saturating_sub(r).min(g.w - 1);
                acc += kj * src[row + xx];
            }
            dst[row + x] = acc;
        }
    }
}

/// The vertical pass of [`convolve_sep`]: `dst = src ⊛ k` along columns, replicate borders;
/// row by row, each tap over the whole row.
fn convolve_columns(src: &[f32], dst: &mut [f32], g: Geom, k: &[f32]) {
    let r = k.len() / 2;
    let w = g.w;
    for y in 0..g.h {
        let row = g.at(0, y);
        let d = &mut dst[row..row + w];
        d.fill(0.0);
        for (j, &kj) in k.iter().enumerate() {
            let srow = g.at(0, (y + j).saturating_sub(r).min(g.h - 1));
            for (o, &v) in d.iter_mut().zip(&src[srow..srow + w]) {
                *o += kj * v;
            }
        }
    }
}

/// Keeps every second pixel of level `src_g` of `src` into level `dst_g` of `dst`
/// (the pyramid's decimation, after the binomial low-pass).
pub fn decimate(src: &[f32], src_g: Geom, dst: &mut [f32], dst_g: Geom) {
    for y in 0..dst_g.h {
        let sy = (2 * y).min(src_g.h.saturating_sub(1));
        for x in 0..dst_g.w {
            let sx = (2 * x).min(src_g.w.saturating_sub(1));
            dst[dst_g.at(x, y)] = src[src_g.at(sx, sy)];
        }
    }
}

/// A normalised Gaussian kernel of standard deviation `sigma` (pixels) and radius
/// `ceil(2σ)` clamped to `MAX_PULSE_DENOISE_RADIUS`, written into `out`; returns its length
/// `2r + 1`. A `sigma ≤ 0` gives the identity kernel `[1]`.
pub fn gaussian_kernel(sigma: f32, out: &mut [f32; 2 * MAX_PULSE_DENOISE_RADIUS + 1]) -> usize {
    if sigma.is_nan() || sigma <= 0.0 {
        out[0] = 1.0;
        return 1;
    }
    let r = (libm::ceilf(2.0 * sigma) as usize).clamp(1, MAX_PULSE_DENOISE_RADIUS);
    let mut sum = 0.0;
    for (i, o) in out.iter_mut().take(2 * r + 1).enumerate() {
        let d = i as f32 - r as f32;
        *o = libm::expf(-0.5 * d * d / (sigma * sigma));
        sum += *o;
    }
    for o in out.iter_mut().take(2 * r + 1) {
        *o /= sum;
    }
    2 * r + 1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_pack_side_by_side() {
        let g1 = level_geom::<480, 270>(1);
        let g2 = level_geom::<480, 270>(2);
        let g3 = level_geom::<480, 270>(3);
        assert_eq!((g1.base, g1.w, g1.h), (0, 240, 135));
        assert_eq!((g2.base, g2.w, g2.h), (240, 120, 67));
        assert_eq!((g3.base, g3.w, g3.h), (360, 60, 33));
        assert!(g3.base + g3.w <= 480);
    }

    #[test]
    fn binomial_keeps_constants_and_decimates() {
        let mut a = [0.0f32; 16 * 8];
        let mut b = [0.0f32; 16 * 8];
        let mut t = [0.0f32; 16 * 8];
        a.iter_mut().for_each(|p| *p = 3.0);
        let g = Geom {
            base: 0,
            w: 16,
            h: 8,
            stride: 16,
        };
        convolve_sep(&a, &mut b, &mut t, g, &BINOMIAL5);
        assert!(b.iter().all(|&p| (p - 3.0).abs() < 1e-6));
        let mut k = [0.0; 2 * MAX_PULSE_DENOISE_RADIUS + 1];
        let n = gaussian_kernel(2.0, &mut k);
        assert_eq!(n, 9);
        assert!((k[..n].iter().sum::<f32>() - 1.0).abs() < 1e-6);
    }

    #[test]
    fn row_pass_gives_the_bits_of_the_clamped_reference() {
        // Level 2 of a 64 × 16 pyramid (a level inside a wider buffer), and rows narrower
        // than the kernel.
        let mut buf = [0.0f32; 64 * 16];
        let mut next = crate::test_support::xorshift(0x9e37_79b9);
        for v in buf.iter_mut() {
            *v = (next() >> 8) as f32 / (1u32 << 24) as f32 - 0.5;
        }
        let mut k = [0.0; 2 * MAX_PULSE_DENOISE_RADIUS + 1];
        for sigma in [0.0, 0.8, 2.0, 3.5] {
            let n = gaussian_kernel(sigma, &mut k);
            for g in [
                level_geom::<64, 16>(0),
                level_geom::<64, 16>(2),
                Geom {
                    base: 3,
                    w: 5,
                    h: 4,
                    stride: 64,
                },
            ] {
                let (mut fast, mut slow) = ([7.0f32; 64 * 16], [7.0f32; 64 * 16]);
                convolve_rows(&buf, &mut fast, g, &k[..n]);
                convolve_rows_reference(&buf, &mut slow, g, &k[..n]);
                let bits = |a: &[f32]| a.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&fast), bits(&slow), "sigma {sigma}, {g:?}");
            }
        }
    }
}

//! Thresholds: fixed-size histograms, multi-level Otsu and hysteresis.
//!
//! Multi-level Otsu (Liao, Chen & Chung 2001) picks the `CLASSES - 1` thresholds that maximise the
//! between-class variance of a histogram, by exhaustive search over bin indices, exactly like
//! scikit-image's `threshold_multiotsu` (same histogram in, same bin centres out). Hysteresis keeps
//! pixels above a low threshold that are 8-connected to a pixel above the high threshold.

use crate::image::{Image, ImageF32, LaneRange, Mask, LANES};
use core::fmt;

/// Number of bins of [`Histogram`] (scikit-image's default `nbins` for `threshold_multiotsu`).
pub const HISTOGRAM_BINS: usize = 256;

/// Largest number of classes [`multi_otsu`] accepts (thresholds = classes − 1).
pub const MAX_OTSU_CLASSES: usize = 5;

/// Errors of the thresholding steps.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ThresholdError {
    /// No finite value was given (empty selection, or every value NaN/infinite).
    Empty,
    /// Every selected value is the same: there is nothing to separate.
    Constant,
    /// Fewer distinct histogram bins are occupied than classes were asked for.
    TooFewLevels,
    /// The number of classes is below 2 or above [`MAX_OTSU_CLASSES`], or does not match the
    /// output length.
    BadClassCount,
}

impl fmt::Display for ThresholdError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Empty => "no finite value to threshold",
            Self::Constant => "every value is the same; nothing to threshold",
            Self::TooFewLevels => "fewer occupied histogram bins than classes",
            Self::BadClassCount => "number of Otsu classes out of range",
        })
    }
}

impl core::error::Error for ThresholdError {}

/// A histogram of `HISTOGRAM_BINS` equal bins over `[lo, hi]`, as `numpy.histogram` builds it
/// (the last bin includes `hi`). Bin centres are `lo + (i + 0.5)·(hi − lo)/HISTOGRAM_BINS`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Histogram {
    /// Pixel count per bin.
    pub counts: [u32; HISTOGRAM_BINS],
    /// Lower edge of the first bin.
    pub lo: f32,
    /// Upper edge of the last bin.
    pub hi: f32,
}

impl Histogram {
    /// An empty histogram over `[0, 1]`. Usable in a `static`.
    pub const fn new() -> Self {
        Self {
            counts: [0; HISTOGRAM_BINS],
            lo: 0.0,
            hi: 1.0,
        }
    }

    /// Fills the histogram with the finite values of `img` where `select` is true (every pixel
    /// when `select` is `None`), over their own `[min, max]`. Runs in two passes over the image,
    /// each in blocks of 16 pixels without a branch per pixel (so that they run as
    /// vectors where the target has them): the range, then the bins, of which only those past
    /// the first (where most pixels of a response fall) are counted one by one.
    pub fn from_image<const W: usize, const H: usize>(
        &mut self,
        img: &ImageF32<W, H>,
        select: Option<&Mask<W, H>>,
    ) -> Result<(), ThresholdError> {
        let values = img.as_slice();
        let blocks = values.len().div_ceil(BLOCK);
        match select {
            Some(m) => {
                let m = m.as_slice();
                self.fill(blocks, |b| {
                    (block_of(values, b, f32::NAN), block_of(m, b, false))
                })
            }
            None => self.fill(blocks, |b| (block_of(values, b, f32::NAN), [true; BLOCK])),
        }
    }

    /// [`Histogram::from_image`] of `blocks` blocks of pixels and their choice.
    #[inline(always)]
    fn fill(
        &mut self,
        blocks: usize,
        block: impl Fn(usize) -> ([f32; BLOCK], [bool; BLOCK]),
    ) -> Result<(), ThresholdError> {
        // The range of the chosen finite pixels, lane by lane.
        let mut range = LaneRange::new();
        for b in 0..blocks {
            let (vs, chosen) = block(b);
            for l in 0..BLOCK {
                range.take(l, vs[l], vs[l].is_finite() & chosen[l]);
            }
        }
        let (lo, hi) = range.get();
        if lo > hi {
            return Err(ThresholdError::Empty);
        }
        if lo == hi {
            return Err(ThresholdError::Constant);
        }
        self.counts = [0; HISTOGRAM_BINS];
        self.lo = lo;
        self.hi = hi;
        // The first bin's pixels counted in a register (as a sum over each block), the others'
        // one by one from the block's bit set of them.
        let mut first = 0u32;
        for b in 0..blocks {
            let (vs, chosen) = block(b);
            let mut bins = [0u8; BLOCK];
            let mut others = 0u32;
            for l in 0..BLOCK {
                let v = vs[l];
                let ok = v.is_finite() & chosen[l];
                // x86-64's vectors truncate without saturating; Arm's convert saturates.
                let bin = if cfg!(target_arch = "x86_64") {
                    bin_as_vector(lo, hi, v)
                } else {
                    bin_in(lo, hi, v)
                };
                bins[l] = bin as u8;
                first += u32::from(ok & (bin == 0));
                others |= u32::from(ok & (bin != 0)) << l;
            }
            while others != 0 {
                let l = others.trailing_zeros() as usize;
                self.counts[usize::from(bins[l & (BLOCK - 1)])] += 1;
                others &= others - 1;
            }
        }
        self.counts[0] += first;
        Ok(())
    }

    /// The bin index of value `v` (clamped into the range).
    #[inline]
    pub fn bin_of(&self, v: f32) -> usize {
        bin_in(self.lo, self.hi, v)
    }

    /// The centre value of bin `i`.
    #[inline]
    pub fn centre(&self, i: usize) -> f32 {
        self.lo + (i as f32 + 0.5) * (self.hi - self.lo) / HISTOGRAM_BINS as f32
    }

    /// Total count.
    pub fn total(&self) -> u64 {
        self.counts.iter().map(|&c| c as u64).sum()
    }
}

/// Pixels a block of [`Histogram::from_image`]'s passes takes (a power of two, at most 32: a
/// bit set of them): the lanes of its range.
const BLOCK: usize = LANES;

/// Block `b` of `xs` ([`BLOCK`] items), `pad` past its end.
#[inline(always)]
fn block_of<T: Copy>(xs: &[T], b: usize, pad: T) -> [T; BLOCK] {
    let start = b * BLOCK;
    match xs.get(start..start + BLOCK) {
        Some(whole) => whole.try_into().unwrap_or([pad; BLOCK]),
        None => {
            let mut out = [pad; BLOCK];
            let rest = xs.get(start..).unwrap_or(&[]);
            out[..rest.len().min(BLOCK)].copy_from_slice(&rest[..rest.len().min(BLOCK)]);
            out
        }
    }
}

/// The bin of `v` in [`HISTOGRAM_BINS`] equal bins over `[lo, hi]`, clamped into the range.
#[inline(always)]
fn bin_in(lo: f32, hi: f32, v: f32) -> usize {
    let t = (v - lo) / (hi - lo) * HISTOGRAM_BINS as f32;
    // `as i32` saturates NaN and negatives to 0 (with fewer instructions than `as usize`).
    (t as i32).clamp(0, HISTOGRAM_BINS as i32 - 1) as usize
}

/// [`bin_in`] for a `v` in `[lo, hi]` (any bin else), in operations that run as vectors: the
/// truncation of a `t` in `[0, 256]` is its floor, found as the nearest integer (by adding and
/// subtracting 2²³) less one where that is above `t`, and read from the bits of `floor + 2²³`.
#[inline(always)]
fn bin_as_vector(lo: f32, hi: f32, v: f32) -> usize {
    const SHIFT: f32 = 8_388_608.0; // 2^23: the spacing of f32 at it is 1
    let t = (v - lo) / (hi - lo) * HISTOGRAM_BINS as f32;
    let nearest = (t + SHIFT) - SHIFT;
    let floor = if nearest > t { nearest - 1.0 } else { nearest };
    let int = (floor + SHIFT).to_bits().wrapping_sub(SHIFT.to_bits()) as i32;
    int.clamp(0, HISTOGRAM_BINS as i32 - 1) as usize
}

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

/// Multi-level Otsu on `hist`: writes the `thresholds.len()` (= classes − 1, between 1 and
/// `MAX_OTSU_CLASSES − 1`) thresholds, increasing, as bin centres. A pixel belongs to class `k`
/// when its value is above `thresholds[k-1]` and at most `thresholds[k]`.
///
/// Exhaustive search as in scikit-image's `threshold_multiotsu` (its float32 arithmetic, its
/// lexicographic order and first-maximum tie-breaking), so the same histogram gives the same
/// thresholds: at most `HISTOGRAM_BINS^(classes−1)` evaluations (65 536 for three classes).
pub fn multi_otsu(hist: &Histogram, thresholds: &mut [f32]) -> Result<(), ThresholdError> {
    let n_thr = thresholds.len();
    if n_thr == 0 || n_thr >= MAX_OTSU_CLASSES {
        return Err(ThresholdError::BadClassCount);
    }
    let total = hist.total();
    if total == 0 {
        return Err(ThresholdError::Empty);
    }
    let occupied = hist.counts.iter().filter(|&&c| c > 0).count();
    if occupied < n_thr + 1 {
        return Err(ThresholdError::TooFewLevels);
    }
    if occupied == n_thr + 1 {
        // One class per occupied bin: the thresholds are the occupied bins but the last.
        let mut k = 0;
        for (i, &c) in hist.counts.iter().enumerate() {
            if c > 0 && k < n_thr {
                thresholds[k] = hist.centre(i);
                k += 1;
            }
        }
        return Ok(());
    }
    // Cumulative zeroth and first moments of the normalised histogram over bin indices.
    let mut zeroth = [0.0f32; HISTOGRAM_BINS];
    let mut first = [0.0f32; HISTOGRAM_BINS];
    let prob = |i: usize| (hist.counts[i] as f64 / total as f64) as f32;
    // scikit-image seeds the first moment with prob[0] (not 0·prob[0]) and leaves the class
    // [0, 0] at zero; both are kept so that ties break identically.
    zeroth[0] = prob(0);
    first[0] = prob(0);
    for i in 1..HISTOGRAM_BINS {
        zeroth[i] = zeroth[i - 1] + prob(i);
        first[i] = first[i - 1] + i as f32 * prob(i);
    }
    // Between-class term of the class of bins a..=b: (Σ i·p)² / Σ p.
    let var = |a: usize, b: usize| -> f32 {
        if a == 0 && b == 0 {
            return 0.0;
        }
        let (w, m) = if a == 0 {
            (zeroth[b], first[b])
        } else {
            (zeroth[b] - zeroth[a - 1], first[b] - first[a - 1])
        };
        if w > 0.0 {
            m * m / w
        } else {
            0.0
        }
    };
    if n_thr == 2 {
        // Three classes (the segmenters' default): the same enumeration and sums as below, with
        // the last class's term from a table and the first's once per first threshold (one
        // division per pair of thresholds instead of three).
        let mut tail = [0.0f32; HISTOGRAM_BINS];
        for (j, t) in tail.iter_mut().enumerate().take(HISTOGRAM_BINS - 1) {
            *t = var(j + 1, HISTOGRAM_BINS - 1);
        }
        let (mut best, mut best_ij) = (0.0f32, [0usize; 2]);
        for i in 0..=HISTOGRAM_BINS - 3 {
            let head = var(0, i);
            for (j, &t) in tail.iter().enumerate().take(HISTOGRAM_BINS - 1).skip(i + 1) {
                let sigma = head + t + var(i + 1, j);
                if sigma > best {
                    best = sigma;
                    best_ij = [i, j];
                }
            }
        }
        for (t, &i) in thresholds.iter_mut().zip(best_ij.iter()) {
            *t = hist.centre(i);
        }
        return Ok(());
    }
    let mut idx = [0usize; MAX_OTSU_CLASSES - 1];
    let mut best_idx = [0usize; MAX_OTSU_CLASSES - 1];
    let mut best = 0.0f32;
    // Iterative enumeration of idx[0] < ... < idx[n_thr-1] <= HISTOGRAM_BINS - 2 in lexicographic
    // order (no recursion).
    for (k, v) in idx.iter_mut().enumerate().take(n_thr) {
        *v = k;
    }
    loop {
        let mut sigma = var(0, idx[0]) + var(idx[n_thr - 1] + 1, HISTOGRAM_BINS - 1);
        for k in 0..n_thr - 1 {
            sigma += var(idx[k] + 1, idx[k + 1]);
        }
        if sigma > best {
            best = sigma;
            best_idx = idx;
        }
        // Advance the last index that can still move.
        let mut k = n_thr;
        loop {
            if k == 0 {
                for (t, &i) in thresholds.iter_mut().zip(best_idx.iter()) {
                    *t = hist.centre(i);
                }
                return Ok(());
            }
            k -= 1;
            let limit = HISTOGRAM_BINS - 1 - (n_thr - k);
            if idx[k] < limit {
                idx[k] += 1;
                for j in k + 1..n_thr {
                    idx[j] = idx[j - 1] + 1;
                }
                break;
            }
        }
    }
}

/// Scratch memory of [`hysteresis`]: a queue of pixel indices.
pub struct HysteresisWorkspace<const W: usize, const H: usize> {
    queue: Image<u32, W, H>,
    /// Pixel visits of the last [`hysteresis`]: the pass over the image and the in-image 3 × 3
    /// neighbourhood of every queued pixel (at most `10·W·H`).
    pub visits: usize,
}

impl<const W: usize, const H: usize> HysteresisWorkspace<W, H> {
    /// A zeroed workspace. Usable in a `static`.
    pub const fn new() -> Self {
        Self {
            queue: Image::filled(0),
            visits: 0,
        }
    }
}

impl<const W: usize, const H: usize> Default for HysteresisWorkspace<W, H> {
    fn default() -> Self {
        Self::new()
    }
}

/// Hysteresis thresholding: `out` is true where `img > low` and the pixel is 8-connected through
/// such pixels to one with `img > high`. NaN never passes. Each pixel enters the queue at most
/// once, so the work is at most `10·W·H` pixel visits (counted in
/// [`HysteresisWorkspace::visits`]). Returns the number of pixels set.
pub fn hysteresis<const W: usize, const H: usize>(
    img: &ImageF32<W, H>,
    low: f32,
    high: f32,
    ws: &mut HysteresisWorkspace<W, H>,
    out: &mut Mask<W, H>,
) -> usize {
    let (n, visits) = hysteresis_in(img, low, high, &mut ws.queue, out);
    ws.visits = visits;
    n
}

/// [`hysteresis`] with its queue wherever the caller keeps it (written before it is read);
/// returns the pixel count and the pixel visits.
pub fn hysteresis_in<const W: usize, const H: usize>(
    img: &ImageF32<W, H>,
    low: f32,
    high: f32,
    queue: &mut Image<u32, W, H>,
    out: &mut Mask<W, H>,
) -> (usize, usize) {
    out.fill(false);
    let src = img.as_slice();
    let q = queue.as_mut_slice();
    let o = out.as_mut_slice();
    let mut tail = 0usize;
    for (i, &v) in src.iter().enumerate() {
        if v > high && v > low {
            o[i] = true;
            q[tail] = i as u32;
            tail += 1;
        }
    }
    let mut head = 0usize;
    let mut visits = W * H;
    while head < tail {
        let i = q[head] as usize;
        head += 1;
        let (x, y) = (i % W, i / W);
        visits += ((x + 1).min(W - 1) - x.saturating_sub(1) + 1)
            * ((y + 1).min(H - 1) - y.saturating_sub(1) + 1);
        for dy in -1isize..=1 {
            for dx in -1isize..=1 {
                let (nx, ny) = (x as isize + dx, y as isize + dy);
                if nx < 0 || ny < 0 || nx >= W as isize || ny >= H as isize {
                    continue;
                }
                let j = ny as usize * W + nx as usize;
                if !o[j] && src[j] > low {
                    o[j] = true;
                    q[tail] = j as u32;
                    tail += 1;
                }
            }
        }
    }
    (tail, visits)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Three classes by plain enumeration of every pair of thresholds (the generic loop's order
    /// and sums): what the three-class path of [`multi_otsu`] must give.
    fn three_classes_by_enumeration(h: &Histogram) -> [f32; 2] {
        let total = h.total() as f64;
        let prob = |i: usize| (h.counts[i] as f64 / total) as f32;
        let (mut zeroth, mut first) = ([0.0f32; HISTOGRAM_BINS], [0.0f32; HISTOGRAM_BINS]);
        zeroth[0] = prob(0);
        first[0] = prob(0);
        for i in 1..HISTOGRAM_BINS {
            zeroth[i] = zeroth[i - 1] + prob(i);
            first[i] = first[i - 1] + i as f32 * prob(i);
        }
        let var = |a: usize, b: usize| -> f32 {
            if a == 0 && b == 0 {
                return 0.0;
            }
            let (w, m) = if a == 0 {
                (zeroth[b], first[b])
            } else {
                (zeroth[b] - zeroth[a - 1], first[b] - first[a - 1])
            };
            if w > 0.0 {
                m * m / w
            } else {
                0.0
            }
        };
        let (mut best, mut at) = (0.0f32, [0usize; 2]);
        for i in 0..HISTOGRAM_BINS - 2 {
            for j in i + 1..HISTOGRAM_BINS - 1 {
                let mut sigma = var(0, i) + var(j + 1, HISTOGRAM_BINS - 1);
                sigma += var(i + 1, j);
                if sigma > best {
                    best = sigma;
                    at = [i, j];
                }
            }
        }
        at.map(|i| h.centre(i))
    }

    #[test]
    fn three_classes_match_the_enumeration_of_every_pair() {
        // Histograms of vesselness-like responses (most pixels in the first bins), bimodal and
        // flat ones, from a fixed pseudo-random sequence.
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for case in 0..40 {
            let mut h = Histogram::new();
            h.lo = 0.0;
            h.hi = 1.0;
            for (i, c) in h.counts.iter_mut().enumerate() {
                let r = (next() % 1000) as u32;
                *c = match case % 4 {
                    0 => r * 64 / (1 + i as u32),
                    1 => {
                        r % 7
                            + if (60..80).contains(&i) || (180..200).contains(&i) {
                                300
                            } else {
                                0
                            }
                    }
                    2 => r % 3,
                    _ => {
                        if next() % 5 == 0 {
                            r
                        } else {
                            0
                        }
                    }
                };
            }
            h.counts[(next() % 256) as usize] += 1;
            h.counts[(next() % 256) as usize] += 1;
            h.counts[(next() % 256) as usize] += 1;
            let mut t = [0.0f32; 2];
            if multi_otsu(&h, &mut t).is_ok() {
                assert_eq!(t, three_classes_by_enumeration(&h), "case {case}");
            }
        }
    }

    #[test]
    fn otsu_two_classes_splits_bimodal() {
        let mut h = Histogram::new();
        h.counts[20] = 100;
        h.counts[200] = 100;
        let mut t = [0.0f32; 1];
        multi_otsu(&h, &mut t).unwrap();
        assert!(t[0] >= h.centre(20) && t[0] < h.centre(200));
    }

    #[test]
    fn otsu_three_classes_trimodal() {
        let mut h = Histogram::new();
        h.counts[10] = 50;
        h.counts[100] = 50;
        h.counts[240] = 50;
        let mut t = [0.0f32; 2];
        multi_otsu(&h, &mut t).unwrap();
        assert!(t[0] >= h.centre(10) && t[0] < h.centre(100));
        assert!(t[1] >= h.centre(100) && t[1] < h.centre(240));
    }

    #[test]
    fn otsu_errors() {
        let mut h = Histogram::new();
        let mut t = [0.0f32; 2];
        assert_eq!(multi_otsu(&h, &mut t), Err(ThresholdError::Empty));
        h.counts[3] = 9;
        assert_eq!(multi_otsu(&h, &mut t), Err(ThresholdError::TooFewLevels));
        assert_eq!(multi_otsu(&h, &mut []), Err(ThresholdError::BadClassCount));
    }

    #[test]
    fn histogram_rejects_constant_and_nan() {
        let mut h = Histogram::new();
        let img = ImageF32::<4, 4>::filled(0.5);
        assert_eq!(h.from_image(&img, None), Err(ThresholdError::Constant));
        let nan = ImageF32::<4, 4>::filled(f32::NAN);
        assert_eq!(h.from_image(&nan, None), Err(ThresholdError::Empty));
    }

    /// The histogram pixel by pixel, in the image's order: what [`Histogram::from_image`]'s
    /// blocks must give.
    fn histogram_pixel_by_pixel<const W: usize, const H: usize>(
        img: &ImageF32<W, H>,
        select: Option<&Mask<W, H>>,
    ) -> Result<Histogram, ThresholdError> {
        let chosen = |i: usize| select.is_none_or(|m| m.as_slice()[i]);
        let picked = || {
            img.as_slice()
                .iter()
                .enumerate()
                .filter(|&(i, v)| v.is_finite() && chosen(i))
                .map(|(_, &v)| v)
        };
        let lo = picked().fold(f32::INFINITY, f32::min);
        let hi = picked().fold(f32::NEG_INFINITY, f32::max);
        if lo > hi {
            return Err(ThresholdError::Empty);
        }
        if lo == hi {
            return Err(ThresholdError::Constant);
        }
        let mut h = Histogram {
            counts: [0; HISTOGRAM_BINS],
            lo,
            hi,
        };
        for v in picked() {
            let t = (v - lo) / (hi - lo) * HISTOGRAM_BINS as f32;
            h.counts[(t.floor() as usize).min(HISTOGRAM_BINS - 1)] += 1;
        }
        Ok(h)
    }

    /// A pixel value: mostly 0 (a response's background), else anything a filter could give.
    fn pixel() -> impl Strategy<Value = f32> {
        prop_oneof![
            6 => Just(0.0f32),
            1 => Just(-0.0f32),
            1 => Just(f32::NAN),
            1 => Just(f32::INFINITY),
            1 => Just(f32::NEG_INFINITY),
            6 => 0.0f32..1.0,
            2 => -3.0f32..3.0,
            1 => (0u32..4).prop_map(|k| k as f32 * 0.25),
        ]
    }

    #[test]
    fn vector_bins_are_the_truncations_at_every_bin_edge() {
        // Each edge k/256 of [0, 1] and its neighbours a few ulps either side.
        for k in 0..=HISTOGRAM_BINS as u32 {
            let edge = k as f32 / HISTOGRAM_BINS as f32;
            for d in -3i32..=3 {
                let v = f32::from_bits(edge.to_bits().wrapping_add_signed(d)).clamp(0.0, 1.0);
                assert_eq!(bin_as_vector(0.0, 1.0, v), bin_in(0.0, 1.0, v), "v = {v}");
            }
        }
    }

    proptest! {
        #[test]
        fn histogram_blocks_count_as_pixel_by_pixel(
            values in proptest::collection::vec(pixel(), 13 * 7),
            select in proptest::collection::vec(proptest::bool::weighted(0.8), 13 * 7),
            use_select in proptest::bool::ANY,
        ) {
            // 91 pixels: five blocks and a part of one.
            let mut img = ImageF32::<13, 7>::filled(0.0);
            img.as_mut_slice().copy_from_slice(&values);
            let mut mask = Mask::<13, 7>::filled(false);
            mask.as_mut_slice().copy_from_slice(&select);
            let select = use_select.then_some(&mask);
            let mut h = Histogram::new();
            let got = h.from_image(&img, select).map(|()| h);
            prop_assert_eq!(got, histogram_pixel_by_pixel(&img, select));
        }

        #[test]
        fn vector_bins_are_the_truncations(
            lo in -1.0e4f32..1.0e4,
            width in 1.0e-6f32..1.0e4,
            at in 0.0f32..=1.0,
        ) {
            let hi = lo + width;
            prop_assume!(hi > lo);
            let v = (lo + at * (hi - lo)).clamp(lo, hi);
            prop_assert_eq!(bin_as_vector(lo, hi, v), bin_in(lo, hi, v));
        }
    }

    #[test]
    fn hysteresis_grows_from_seeds_only() {
        let mut img = ImageF32::<8, 3>::filled(0.0);
        // A connected run 0..4 with one strong pixel, and an isolated weak run 6..8.
        for x in 0..4 {
            img.set(x, 1, 0.5);
        }
        img.set(2, 1, 0.9);
        img.set(6, 1, 0.5);
        img.set(7, 1, 0.5);
        let mut ws = HysteresisWorkspace::new();
        let mut m = Mask::filled(false);
        let n = hysteresis(&img, 0.3, 0.8, &mut ws, &mut m);
        assert_eq!(n, 4);
        assert!(m.get(0, 1).unwrap() && !m.get(6, 1).unwrap());
    }

    /// Hysteresis's counted work stays within `10·W·H` on adversarial images (the adversarial
    /// masks of the components' tests as responses 0.9 / 0.1, and a mask above the low threshold
    /// only), and a view above both thresholds visits one pass plus every neighbourhood.
    #[test]
    fn hysteresis_visits_within_bound() {
        const N: usize = 48;
        let area = N * N;
        let mut ws = Box::new(HysteresisWorkspace::<N, N>::new());
        let mut out = Box::new(Mask::filled(false));
        for (name, m) in crate::components::tests::adversarial_masks::<N>() {
            for (on, label) in [(0.9f32, "seeded"), (0.4, "low only")] {
                let mut img = Box::new(ImageF32::<N, N>::filled(0.1));
                for (v, &b) in img.as_mut_slice().iter_mut().zip(m.as_slice()) {
                    if b {
                        *v = on;
                    }
                }
                // One seed in the corner so that "low only" still grows.
                img.set(0, 0, 0.9);
                hysteresis(&img, 0.3, 0.8, &mut ws, &mut out);
                assert!(ws.visits <= 10 * area, "{name} {label}: {}", ws.visits);
                if name == "all" && on > 0.8 {
                    assert_eq!(ws.visits, area + (3 * N - 2) * (3 * N - 2));
                }
            }
        }
    }
}

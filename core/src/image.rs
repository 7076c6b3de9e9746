//! Fixed-size images.
//!
//! An [`Image`] owns `W × H` pixels in row-major order, with the size in the type, so that every
//! buffer of the pipeline has a size known at compile time and can live in a `static` (see
//! [`Image::filled`], a `const fn`). Pixel `(x, y)` is column `x`, row `y`; `(0, 0)` is the centre of
//! the top-left pixel, as in the calibration contract.
//!
//! Never build a frame-sized image on the stack: place it in a `static`, in a caller-owned
//! workspace, or on the host's heap.

use core::fmt;

/// A `W × H` image of pixels `T`, row-major. It is its rows and nothing else (transparent), so a
/// workspace can see an array of images as one block of pixels.
#[derive(Clone, PartialEq, bytemuck::TransparentWrapper)]
#[repr(transparent)]
pub struct Image<T, const W: usize, const H: usize> {
    rows: [[T; W]; H],
}

/// An 8-bit grayscale image.
pub type ImageU8<const W: usize, const H: usize> = Image<u8, W, H>;
/// A 16-bit grayscale image (the detectors' raw frames).
pub type ImageU16<const W: usize, const H: usize> = Image<u16, W, H>;
/// A floating-point image (intermediate results).
pub type ImageF32<const W: usize, const H: usize> = Image<f32, W, H>;
/// A binary mask.
pub type Mask<const W: usize, const H: usize> = Image<bool, W, H>;

impl<T: Copy, const W: usize, const H: usize> Image<T, W, H> {
    /// Width in pixels.
    pub const WIDTH: usize = W;
    /// Height in pixels.
    pub const HEIGHT: usize = H;
    /// Number of pixels.
    pub const LEN: usize = W * H;

    /// An image with every pixel set to `value`. Usable in a `static` initialiser.
    pub const fn filled(value: T) -> Self {
        Self {
            rows: [[value; W]; H],
        }
    }

    /// Width in pixels.
    pub const fn width(&self) -> usize {
        W
    }

    /// Height in pixels.
    pub const fn height(&self) -> usize {
        H
    }

    /// Sets every pixel to `value`.
    pub fn fill(&mut self, value: T) {
        for row in self.rows.iter_mut() {
            row.fill(value);
        }
    }

    /// The pixel at column `x`, row `y`, or `None` outside the image.
    #[inline]
    pub fn get(&self, x: usize, y: usize) -> Option<T> {
        self.rows.get(y).and_then(|r| r.get(x)).copied()
    }

    /// The pixel at column `x`, row `y`, with signed coordinates clamped to the border
    /// (replicate padding).
    #[inline]
    pub fn get_clamped(&self, x: isize, y: isize) -> T {
        let xc = x.clamp(0, W as isize - 1) as usize;
        let yc = y.clamp(0, H as isize - 1) as usize;
        self.rows[yc][xc]
    }

    /// Sets the pixel at column `x`, row `y`; does nothing outside the image.
    #[inline]
    pub fn set(&mut self, x: usize, y: usize, value: T) {
        if let Some(p) = self.rows.get_mut(y).and_then(|r| r.get_mut(x)) {
            *p = value;
        }
    }

    /// Row `y`. Panics if `y >= H` (use [`Image::rows`] to iterate without indices).
    #[inline]
    pub fn row(&self, y: usize) -> &[T; W] {
        &self.rows[y]
    }

    /// Row `y`, mutable. Panics if `y >= H`.
    #[inline]
    pub fn row_mut(&mut self, y: usize) -> &mut [T; W] {
        &mut self.rows[y]
    }

    /// All rows, top to bottom.
    pub fn rows(&self) -> &[[T; W]; H] {
        &self.rows
    }

    /// All rows, mutable.
    pub fn rows_mut(&mut self) -> &mut [[T; W]; H] {
        &mut self.rows
    }

    /// All pixels as one row-major slice of length `W · H`.
    pub fn as_slice(&self) -> &[T] {
        self.rows.as_flattened()
    }

    /// All pixels as one mutable row-major slice of length `W · H`.
    pub fn as_mut_slice(&mut self) -> &mut [T] {
        self.rows.as_flattened_mut()
    }

    /// Copies every pixel from `other`.
    pub fn copy_from(&mut self, other: &Self) {
        self.rows.copy_from_slice(&other.rows);
    }

    /// Writes `f(pixel)` of `src` into `self`, pixel by pixel.
    pub fn map_from<S: Copy>(&mut self, src: &Image<S, W, H>, mut f: impl FnMut(S) -> T) {
        for (d, s) in self.as_mut_slice().iter_mut().zip(src.as_slice()) {
            *d = f(*s);
        }
    }

    /// Copies a row-major slice of exactly `W · H` pixels into the image.
    pub fn copy_from_slice(&mut self, src: &[T]) -> Result<(), SizeMismatch> {
        if src.len() != W * H {
            return Err(SizeMismatch {
                expected: W * H,
                got: src.len(),
            });
        }
        self.as_mut_slice().copy_from_slice(src);
        Ok(())
    }
}

impl<T: Copy + Default, const W: usize, const H: usize> Default for Image<T, W, H> {
    fn default() -> Self {
        Self::filled(T::default())
    }
}

impl<T, const W: usize, const H: usize> fmt::Debug for Image<T, W, H> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Image<{}, {W}, {H}>", core::any::type_name::<T>())
    }
}

/// Lanes of [`LaneRange`]: a block of pixels side by side.
pub(crate) const LANES: usize = 16;

/// The smallest and largest of the values taken, each lane on its own so that a block of
/// [`LANES`] pixels runs without a branch a pixel (vectorises). Of values that are not NaN, the
/// minimum and maximum do not depend on the order: they are those of one pass in order.
pub(crate) struct LaneRange {
    lo: [f32; LANES],
    hi: [f32; LANES],
}

impl LaneRange {
    /// Nothing taken yet: `(+∞, −∞)`.
    #[inline(always)]
    pub(crate) fn new() -> Self {
        Self {
            lo: [f32::INFINITY; LANES],
            hi: [f32::NEG_INFINITY; LANES],
        }
    }

    /// Takes `v` into lane `l` where `ok` (a value not taken counts as +∞ for the minimum and
    /// −∞ for the maximum).
    #[inline(always)]
    pub(crate) fn take(&mut self, l: usize, v: f32, ok: bool) {
        let (a, b) = if ok {
            (v, v)
        } else {
            (f32::INFINITY, f32::NEG_INFINITY)
        };
        self.lo[l] = if a < self.lo[l] { a } else { self.lo[l] };
        self.hi[l] = if b > self.hi[l] { b } else { self.hi[l] };
    }

    /// The smallest and largest over all lanes.
    #[inline(always)]
    pub(crate) fn get(&self) -> (f32, f32) {
        let lo = self
            .lo
            .iter()
            .fold(f32::INFINITY, |m, &v| if v < m { v } else { m });
        let hi = self
            .hi
            .iter()
            .fold(f32::NEG_INFINITY, |m, &v| if v > m { v } else { m });
        (lo, hi)
    }
}

impl<const W: usize, const H: usize> ImageF32<W, H> {
    /// The smallest and largest value, `None` when a value is not finite. In lanes, without a
    /// branch a pixel (vectorises); the minimum and maximum of finite values do not depend on
    /// the order, so they are those of one pass in order.
    pub fn finite_range(&self) -> Option<(f32, f32)> {
        let mut finite = true;
        let mut range = LaneRange::new();
        let mut blocks = self.as_slice().chunks_exact(LANES);
        for block in &mut blocks {
            for (l, &v) in block.iter().enumerate() {
                finite &= v.is_finite();
                range.take(l, v, true);
            }
        }
        for &v in blocks.remainder() {
            finite &= v.is_finite();
            range.take(0, v, true);
        }
        finite.then(|| range.get())
    }

    /// The same memory seen as `u32` words, for a stage that borrows the image as scratch of
    /// pixel indices while its float content is dead (every bit pattern is valid for both).
    pub fn as_u32_mut(&mut self) -> &mut Image<u32, W, H> {
        use bytemuck::TransparentWrapper;
        let rows: &mut [[f32; W]; H] = Self::peel_mut(self);
        Image::wrap_mut(bytemuck::cast_mut(rows))
    }
}

impl<const W: usize, const H: usize> Mask<W, H> {
    /// Number of `true` pixels.
    pub fn count(&self) -> usize {
        self.as_slice().iter().filter(|&&p| p).count()
    }
}

/// A slice of the wrong length was given where a whole image was expected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SizeMismatch {
    /// Pixels expected (`W · H`).
    pub expected: usize,
    /// Pixels given.
    pub got: usize,
}

impl fmt::Display for SizeMismatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "image size mismatch: expected {} pixels, got {}",
            self.expected, self.got
        )
    }
}

impl core::error::Error for SizeMismatch {}

#[cfg(test)]
mod tests {
    use super::*;

    proptest::proptest! {
        /// The range in lanes is that of one pass in order, and `None` exactly when a value is
        /// not finite, wherever it is (91 pixels: five lane blocks and a part of one).
        #[test]
        fn finite_range_is_the_ordered_passes(
            finite in proptest::collection::vec(-5.0f32..5.0, 13 * 7),
            bad in proptest::collection::vec(
                (0usize..13 * 7, proptest::sample::select(vec![f32::NAN, f32::INFINITY, f32::NEG_INFINITY])),
                0..3,
            ),
        ) {
            let mut values = finite;
            for &(i, v) in &bad {
                values[i] = v;
            }
            let mut img = ImageF32::<13, 7>::filled(0.0);
            img.as_mut_slice().copy_from_slice(&values);
            let want = values.iter().all(|v| v.is_finite()).then(|| {
                let lo = values.iter().fold(f32::INFINITY, |m, &v| m.min(v));
                let hi = values.iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v));
                (lo, hi)
            });
            proptest::prop_assert_eq!(img.finite_range(), want);
        }
    }

    static STATIC_IMAGE: ImageU16<8, 4> = Image::filled(7);

    #[test]
    fn filled_is_const_and_row_major() {
        assert_eq!(STATIC_IMAGE.as_slice().len(), 32);
        let mut img = ImageU8::<4, 3>::filled(0);
        img.set(2, 1, 9);
        assert_eq!(img.as_slice()[4 + 2], 9);
        assert_eq!(img.get(2, 1), Some(9));
        assert_eq!(img.get(4, 0), None);
        assert_eq!(img.get_clamped(-3, 7), img.get(0, 2).unwrap());
    }

    #[test]
    fn copy_from_slice_checks_length() {
        let mut img = ImageF32::<2, 2>::filled(0.0);
        assert_eq!(
            img.copy_from_slice(&[1.0; 3]),
            Err(SizeMismatch {
                expected: 4,
                got: 3
            })
        );
        img.copy_from_slice(&[1.0, 2.0, 3.0, 4.0]).unwrap();
        assert_eq!(img.get(1, 1), Some(4.0));
    }

    #[test]
    fn mask_count() {
        let mut m = Mask::<3, 3>::filled(false);
        m.set(1, 1, true);
        m.set(0, 2, true);
        assert_eq!(m.count(), 2);
    }
}

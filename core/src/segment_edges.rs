//! Vessel edges at half maximum: widening a vesselness mask to the vessel's own edges.
//!
//! Thresholded vesselness finds vessel centres well but their edges poorly: Frangi's strength
//! term falls to zero where the cross-section's second derivative changes sign, so the mask of
//! a wide vessel stops one or two pixels inside its edges (a 14 px tube of the phantom loses a
//! quarter of its area). `grow_to_half_maximum` adds to the mask the pixels within
//! [`EdgeParams::grow_px`] of it whose intensity is above the local half maximum: half-way
//! (for [`EdgeParams::fraction`] 0.5) between the local mean over the mask and the local mean
//! of a background ring just outside the grown band, both over a `(2r+1)²` window. A vessel
//! of width `w` then keeps the pixels where its profile is above half its contrast: its full
//! width at half maximum, what a reader draws.

use crate::image::{ImageF32, Mask};

/// Parameters of `grow_to_half_maximum`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct EdgeParams {
    /// Farthest a pixel may be from the mask (square neighbourhood) to be added, pixels; 0 turns
    /// the step off. Default 2.
    pub grow_px: usize,
    /// Radius of the window of the local vessel and background means, pixels. Default 5.
    pub radius_px: usize,
    /// Where between the local background (0) and vessel (1) means a pixel counts as vessel.
    /// Default 0.5 (half maximum).
    pub fraction: f32,
}

impl EdgeParams {
    /// The documented defaults.
    pub const fn new() -> Self {
        Self {
            grow_px: 2,
            radius_px: 5,
            fraction: 0.5,
        }
    }

    /// Whether the parameters are in range (`fraction` finite in `[0, 1]`, the window smaller
    /// than the image).
    pub fn valid<const W: usize, const H: usize>(&self) -> bool {
        (0.0..=1.0).contains(&self.fraction) && self.radius_px < W.min(H) && self.grow_px < W.min(H)
    }
}

impl Default for EdgeParams {
    fn default() -> Self {
        Self::new()
    }
}

/// Frame-sized scratch of [`grow_to_half_maximum`], borrowed from the caller's workspaces.
pub(crate) struct EdgeScratch<'a, const W: usize, const H: usize> {
    /// The band within `grow_px` of the mask.
    pub ring: &'a mut Mask<W, H>,
    /// The background ring outside the band.
    pub outer: &'a mut Mask<W, H>,
    /// A mask for the dilations.
    pub tmp_mask: &'a mut Mask<W, H>,
    /// Box sums, then the local vessel mean.
    pub fg: &'a mut ImageF32<W, H>,
    /// Box sums, then the local background mean.
    pub bg: &'a mut ImageF32<W, H>,
    /// Box counts.
    pub count: &'a mut ImageF32<W, H>,
    /// The horizontal pass of the box sums.
    pub tmp: &'a mut ImageF32<W, H>,
    /// The horizontal pass of the box counts.
    pub tmp_count: &'a mut ImageF32<W, H>,
}

/// Dilates `src` by a square of radius `r` into `out` (separable, `tmp` for the first pass): an
/// OR of `2r+1` shifted rows each way over whole slices (vectorises; meant for small `r`).
pub(crate) fn dilate<const W: usize, const H: usize>(
    src: &Mask<W, H>,
    r: usize,
    tmp: &mut Mask<W, H>,
    out: &mut Mask<W, H>,
) {
    let r = r.min(W.max(H));
    for (s, t) in src.rows().iter().zip(tmp.rows_mut().iter_mut()) {
        t.copy_from_slice(s);
        for k in 1..=r.min(W - 1) {
            // Pixel x takes s[x + k] and s[x − k].
            for (tv, &v) in t[..W - k].iter_mut().zip(&s[k..]) {
                *tv |= v;
            }
            for (tv, &v) in t[k..].iter_mut().zip(&s[..W - k]) {
                *tv |= v;
            }
        }
    }
    for y in 0..H {
        let orow = out.row_mut(y);
        orow.copy_from_slice(tmp.row(y));
        for yy in y.saturating_sub(r)..=(y + r).min(H - 1) {
            for (o, &v) in orow.iter_mut().zip(tmp.row(yy).iter()) {
                *o |= v;
            }
        }
    }
}

/// Sums over the `(2r+1)²` window around each pixel, truncated at the image border, of
/// `image` where `sel` is set (`sum`) and of `sel`'s count (`count`); `tmp` and `tmp_count` hold
/// the horizontal passes. Counts are exact; sums carry running-sum rounding of a few ulps.
fn box_sums<const W: usize, const H: usize>(
    image: &ImageF32<W, H>,
    sel: &Mask<W, H>,
    r: usize,
    tmp: &mut ImageF32<W, H>,
    tmp_count: &mut ImageF32<W, H>,
    sum: &mut ImageF32<W, H>,
    count: &mut ImageF32<W, H>,
) {
    let r = r.min(W.max(H));
    // The selected values and their counts, staged in `sum` and `count` (which the vertical
    // pass writes last).
    for (((v, c), &i), &m) in sum
        .as_mut_slice()
        .iter_mut()
        .zip(count.as_mut_slice().iter_mut())
        .zip(image.as_slice())
        .zip(sel.as_slice())
    {
        *c = m as u8 as f32;
        *v = i * *c;
    }
    // Horizontal: a running sum over each row's window, `ROWS` rows side by side so that their
    // sums (each a chain of dependent additions) advance together; each row's additions are
    // the same, in the same order, as one row alone.
    const ROWS: usize = 8;
    let head = r.min(W - 1) + 1;
    for (((vb, cb), tb), tcb) in sum
        .rows()
        .chunks(ROWS)
        .zip(count.rows().chunks(ROWS))
        .zip(tmp.rows_mut().chunks_mut(ROWS))
        .zip(tmp_count.rows_mut().chunks_mut(ROWS))
    {
        let (mut a, mut n) = ([0.0f32; ROWS], [0.0f32; ROWS]);
        for (((a, n), v), c) in a.iter_mut().zip(n.iter_mut()).zip(vb).zip(cb) {
            for x in 0..head {
                *a += v[x];
                *n += c[x];
            }
        }
        for x in 0..W {
            let rows = a.iter_mut().zip(n.iter_mut()).zip(vb.iter().zip(cb));
            for (((a, n), (v, c)), (trow, tcrow)) in rows.zip(tb.iter_mut().zip(tcb.iter_mut())) {
                trow[x] = *a;
                tcrow[x] = *n;
                if x + r + 1 < W {
                    *a += v[x + r + 1];
                    *n += c[x + r + 1];
                }
                if x >= r {
                    *a -= v[x - r];
                    *n -= c[x - r];
                }
            }
        }
    }
    vertical_sums(tmp, r, sum);
    vertical_sums(tmp_count, r, count);
}

/// Sums of `src` over the `2r+1` rows around each row, truncated at the image border, into
/// `dst`: a running sum of whole rows (vectorises over x).
fn vertical_sums<const W: usize, const H: usize>(
    src: &ImageF32<W, H>,
    r: usize,
    dst: &mut ImageF32<W, H>,
) {
    let mut acc = [0.0f32; W];
    for row in src.rows().iter().take(r.min(H - 1) + 1) {
        for (a, &v) in acc.iter_mut().zip(row.iter()) {
            *a += v;
        }
    }
    for y in 0..H {
        dst.row_mut(y).copy_from_slice(&acc);
        if y + r + 1 < H {
            for (a, &v) in acc.iter_mut().zip(src.row(y + r + 1).iter()) {
                *a += v;
            }
        }
        if y >= r {
            for (a, &v) in acc.iter_mut().zip(src.row(y - r).iter()) {
                *a -= v;
            }
        }
    }
}

/// Local means of `image` over the pixels of `sel` into `mean` (NaN where the window holds none
/// of them); `count`, `tmp` and `tmp_count` are scratch.
fn local_mean<const W: usize, const H: usize>(
    image: &ImageF32<W, H>,
    sel: &Mask<W, H>,
    r: usize,
    count: &mut ImageF32<W, H>,
    tmp: &mut ImageF32<W, H>,
    tmp_count: &mut ImageF32<W, H>,
    mean: &mut ImageF32<W, H>,
) {
    box_sums(image, sel, r, tmp, tmp_count, mean, count);
    for (m, &c) in mean.as_mut_slice().iter_mut().zip(count.as_slice()) {
        // Counts are whole numbers summed exactly: below one half means none.
        *m = if c > 0.5 { *m / c } else { f32::NAN };
    }
}

/// Adds to `mask` the pixels of `image` (vessels bright) within `params.grow_px` of it, not in
/// `excluded`, whose value is at least the local half maximum (see the module). Returns the
/// pixels added. Cost: two dilations and four box sums, `O(W·H)` whatever the radii.
pub(crate) fn grow_to_half_maximum<const W: usize, const H: usize>(
    image: &ImageF32<W, H>,
    mask: &mut Mask<W, H>,
    excluded: &Mask<W, H>,
    params: &EdgeParams,
    s: EdgeScratch<'_, W, H>,
) -> usize {
    if params.grow_px == 0 || mask.count() == 0 {
        return 0;
    }
    /// Width of the background ring outside the band, pixels.
    const BACKGROUND_RING_PX: usize = 2;
    dilate(mask, params.grow_px, s.tmp_mask, s.ring);
    dilate(s.ring, BACKGROUND_RING_PX, s.tmp_mask, s.outer);
    for (o, (&r, &ex)) in s
        .outer
        .as_mut_slice()
        .iter_mut()
        .zip(s.ring.as_slice().iter().zip(excluded.as_slice()))
    {
        *o &= !r && !ex;
    }
    let r = params.radius_px;
    local_mean(image, mask, r, s.count, s.tmp, s.tmp_count, s.fg);
    local_mean(image, s.outer, r, s.count, s.tmp, s.tmp_count, s.bg);
    let mut added = 0usize;
    for (i, m) in mask.as_mut_slice().iter_mut().enumerate() {
        if *m || !s.ring.as_slice()[i] || excluded.as_slice()[i] {
            continue;
        }
        let (fg, bg) = (s.fg.as_slice()[i], s.bg.as_slice()[i]);
        // NaN (no vessel or no background in the window) compares false: not added.
        if fg > bg && image.as_slice()[i] >= bg + params.fraction * (fg - bg) {
            *m = true;
            added += 1;
        }
    }
    added
}

#[cfg(test)]
mod tests {
    use super::*;

    /// [`box_sums`] one row at a time, its running sums in the same order (then the same
    /// vertical pass): what the rows side by side must give, bit for bit.
    fn box_sums_row_by_row<const W: usize, const H: usize>(
        image: &ImageF32<W, H>,
        sel: &Mask<W, H>,
        r: usize,
    ) -> (ImageF32<W, H>, ImageF32<W, H>) {
        let r = r.min(W.max(H));
        let (mut tmp, mut tmp_count) =
            (ImageF32::<W, H>::filled(0.0), ImageF32::<W, H>::filled(0.0));
        for y in 0..H {
            let (irow, mrow) = (image.row(y), sel.row(y));
            let c: [f32; W] = core::array::from_fn(|x| mrow[x] as u8 as f32);
            let v: [f32; W] = core::array::from_fn(|x| irow[x] * c[x]);
            let (mut a, mut n) = (0.0f32, 0.0f32);
            for x in 0..r.min(W - 1) + 1 {
                a += v[x];
                n += c[x];
            }
            for x in 0..W {
                tmp.row_mut(y)[x] = a;
                tmp_count.row_mut(y)[x] = n;
                if x + r + 1 < W {
                    a += v[x + r + 1];
                    n += c[x + r + 1];
                }
                if x >= r {
                    a -= v[x - r];
                    n -= c[x - r];
                }
            }
        }
        let (mut sum, mut count) = (ImageF32::<W, H>::filled(0.0), ImageF32::<W, H>::filled(0.0));
        vertical_sums(&tmp, r, &mut sum);
        vertical_sums(&tmp_count, r, &mut count);
        (sum, count)
    }

    proptest::proptest! {
        #[test]
        fn box_sums_rows_side_by_side_are_the_rows_alone(
            values in proptest::collection::vec(-2.0f32..2.0, 19 * 13),
            sel in proptest::collection::vec(proptest::bool::ANY, 19 * 13),
            r in 0usize..22,
        ) {
            // 13 rows: one block of 8 and a part of one; radii past both sizes.
            let mut img = ImageF32::<19, 13>::filled(0.0);
            img.as_mut_slice().copy_from_slice(&values);
            let mut mask = Mask::<19, 13>::filled(false);
            mask.as_mut_slice().copy_from_slice(&sel);
            let [mut t, mut tc, mut sum, mut count] = [(); 4].map(|()| ImageF32::filled(0.0));
            box_sums(&img, &mask, r, &mut t, &mut tc, &mut sum, &mut count);
            let (want_sum, want_count) = box_sums_row_by_row(&img, &mask, r);
            let bits = |i: &ImageF32<19, 13>| i.as_slice().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            proptest::prop_assert_eq!(bits(&sum), bits(&want_sum));
            proptest::prop_assert_eq!(bits(&count), bits(&want_count));
        }
    }

    fn scratch_run<const W: usize, const H: usize>(
        image: &ImageF32<W, H>,
        mask: &mut Mask<W, H>,
        excluded: &Mask<W, H>,
        params: &EdgeParams,
    ) -> usize {
        let mut m = [
            Box::new(Mask::<W, H>::filled(false)),
            Box::new(Mask::filled(false)),
            Box::new(Mask::filled(false)),
        ];
        let mut f = [
            Box::new(ImageF32::<W, H>::filled(0.0)),
            Box::new(ImageF32::filled(0.0)),
            Box::new(ImageF32::filled(0.0)),
            Box::new(ImageF32::filled(0.0)),
            Box::new(ImageF32::filled(0.0)),
        ];
        let [m0, m1, m2] = &mut m;
        let [f0, f1, f2, f3, f4] = &mut f;
        let s = EdgeScratch {
            ring: m0,
            outer: m1,
            tmp_mask: m2,
            fg: f0,
            bg: f1,
            count: f2,
            tmp: f3,
            tmp_count: f4,
        };
        grow_to_half_maximum(image, mask, excluded, params, s)
    }

    #[test]
    fn dilate_matches_brute_force() {
        let mut src = Box::new(Mask::<20, 17>::filled(false));
        for (i, p) in src.as_mut_slice().iter_mut().enumerate() {
            *p = (i * 2_654_435_761usize) % 97 < 4;
        }
        src.set(0, 0, true);
        src.set(19, 16, true);
        let (mut tmp, mut out) = (Box::new(Mask::filled(false)), Box::new(Mask::filled(false)));
        for r in [0usize, 1, 2, 5, 30] {
            dilate(&src, r, &mut tmp, &mut out);
            for y in 0..17usize {
                for x in 0..20usize {
                    let mut want = false;
                    for yy in y.saturating_sub(r)..=(y + r).min(16) {
                        for xx in x.saturating_sub(r)..=(x + r).min(19) {
                            want |= src.get(xx, yy).unwrap();
                        }
                    }
                    assert_eq!(out.get(x, y).unwrap(), want, "r {r} at {x},{y}");
                }
            }
        }
    }

    /// A vertical bar 8 px wide with soft (linear, 2 px) edges whose mask was found 1 px too
    /// narrow on each side: growing restores the pixels above half the contrast, no more.
    #[test]
    fn narrow_mask_grows_to_half_maximum() {
        let mut img = Box::new(ImageF32::<48, 32>::filled(0.1));
        // Profile: 0.9 for |x − 23.5| ≤ 4, linear to 0.1 at |x − 23.5| = 6.
        for y in 0..32 {
            for x in 0..48 {
                let d = (x as f32 - 23.5).abs();
                let v = if d <= 4.0 {
                    0.9
                } else if d >= 6.0 {
                    0.1
                } else {
                    0.9 - 0.4 * (d - 4.0)
                };
                img.set(x, y, v);
            }
        }
        let mut mask = Box::new(Mask::filled(false));
        for y in 0..32 {
            for x in 21..27 {
                mask.set(x, y, true);
            }
        }
        let ex = Box::new(Mask::filled(false));
        let p = EdgeParams::new();
        let added = scratch_run(&img, &mut mask, &ex, &p);
        // Local vessel mean 0.9, background ring (columns 17, 18 and 29, 30) 0.2: the half
        // maximum 0.55 keeps columns 19..=28 (0.7 and up), not 18 or 29 (0.3).
        for x in 0..48 {
            let want = (19..=28).contains(&x);
            assert_eq!(mask.get(x, 16).unwrap(), want, "column {x}");
        }
        assert_eq!(added, 4 * 32);
    }

    #[test]
    fn excluded_and_flat_pixels_stay_out() {
        let img = Box::new(ImageF32::<32, 32>::filled(0.4));
        let mut mask = Box::new(Mask::filled(false));
        mask.set(10, 10, true);
        let ex = Box::new(Mask::filled(false));
        // A flat image has no contrast: nothing is added.
        assert_eq!(scratch_run(&img, &mut mask, &ex, &EdgeParams::new()), 0);
        let mut img = img;
        for y in 0..32 {
            for x in 14..17 {
                img.set(x, y, 0.9);
            }
        }
        let mut mask = Box::new(Mask::filled(false));
        for y in 0..32 {
            mask.set(15, y, true);
        }
        let mut ex = Box::new(Mask::filled(false));
        for x in 0..32 {
            ex.set(x, 0, true);
        }
        let added = scratch_run(&img, &mut mask, &ex, &EdgeParams::new());
        assert_eq!(added, 2 * 31);
        assert!(!mask.get(14, 0).unwrap() && mask.get(14, 1).unwrap());
        let off = EdgeParams {
            grow_px: 0,
            ..EdgeParams::new()
        };
        assert_eq!(scratch_run(&img, &mut mask, &ex, &off), 0);
    }
}

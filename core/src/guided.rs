//! Edge-preserving smoothing: box means, local minima and the guided filter (He, Sun & Tang 2013).
//!
//! The guided filter fits, in every `(2r+1)²` window, the linear model `q = a·I + b` of the output
//! on the guide `I` that best explains the input `p` (`a = cov(I, p) / (var(I) + ε)`), and averages
//! the models of all windows covering a pixel. It costs a fixed number of box means whatever `r`,
//! each `O(W·H)` by running sums. Borders reflect the image with its edge pixel repeated
//! (`cba|abc`, OpenCV's `BORDER_REFLECT`), like OpenCV's `ximgproc::guidedFilter`.

use crate::image::ImageF32;
use crate::isa::VECTOR_LANES;

/// Index `i` (possibly outside `0..n`) reflected into the image, edge pixel repeated.
#[inline]
fn reflect(i: isize, n: usize) -> usize {
    let n = n as isize;
    let mut i = i;
    // A radius below the image size needs at most one reflection; the loop bound keeps any
    // radius safe.
    for _ in 0..4 {
        if i < 0 {
            i = -i - 1;
        } else if i >= n {
            i = 2 * n - i - 1;
        } else {
            break;
        }
    }
    i.clamp(0, n - 1) as usize
}

/// The smaller of `a` and `b` by one comparison (`f32::min`'s NaN handling costs several
/// instructions per lane and the inputs here are finite).
#[inline]
fn min2(a: f32, b: f32) -> f32 {
    if b < a {
        b
    } else {
        a
    }
}

/// Mean of `src` over the `(2r+1) × (2r+1)` window around each pixel (reflected borders), into
/// `out`, using `tmp` for the horizontal pass. `O(W·H)` whatever `r`.
pub fn box_mean<const W: usize, const H: usize>(
    src: &ImageF32<W, H>,
    r: usize,
    tmp: &mut ImageF32<W, H>,
    out: &mut ImageF32<W, H>,
) {
    box_mean_with(src, r, tmp, out, VECTOR_LANES);
}

/// [`box_mean`], its horizontal pass by blocks of rows as lanes (`lanes`, where `H` allows) or
/// row by row; the same bits.
fn box_mean_with<const W: usize, const H: usize>(
    src: &ImageF32<W, H>,
    r: usize,
    tmp: &mut ImageF32<W, H>,
    out: &mut ImageF32<W, H>,
    lanes: bool,
) {
    let ri = r as isize;
    let norm = 1.0 / (2 * r + 1) as f32;
    // Horizontal pass: a running sum along each row, `ROWS` rows at a time as the lanes of one
    // vector, so that their sums (each a chain of dependent additions) advance together. Each
    // row's additions are the same, in the same order, as one row alone. Borders through
    // reflection; the interior `r < x < W − r` without it.
    const ROWS: usize = 8;
    let lo = (r + 1).min(W);
    let hi = W.saturating_sub(r).max(lo);
    let index = |x: usize| {
        if lo <= x && x < hi {
            (x + r, x - r - 1)
        } else {
            let xi = x as isize;
            (reflect(xi + ri, W), reflect(xi - ri - 1, W))
        }
    };
    for (sblock, tblock) in src.rows().chunks(ROWS).zip(tmp.rows_mut().chunks_mut(ROWS)) {
        if lanes && H >= ROWS {
            // The block's columns as lanes (in `out`, free until the vertical pass; lanes past
            // a last, shorter block hold 0), so that the running sums advance as one vector.
            let cols: &mut [[f32; ROWS]] =
                bytemuck::cast_slice_mut(&mut out.as_mut_slice()[..ROWS * W]);
            for (x, lane) in cols.iter_mut().enumerate() {
                *lane = [0.0; ROWS];
                for (l, srow) in lane.iter_mut().zip(sblock) {
                    *l = srow[x];
                }
            }
            let mut acc = [0.0f32; ROWS];
            for k in -ri..=ri {
                for (a, &v) in acc.iter_mut().zip(&cols[reflect(k, W)]) {
                    *a += v;
                }
            }
            for (t, &a) in tblock.iter_mut().zip(&acc) {
                t[0] = a * norm;
            }
            for x in 1..W {
                let (add, sub) = index(x);
                let (pa, pm) = (cols[add], cols[sub]);
                for ((a, &p), &m) in acc.iter_mut().zip(&pa).zip(&pm) {
                    *a += p - m;
                }
                for (t, &a) in tblock.iter_mut().zip(&acc) {
                    t[x] = a * norm;
                }
            }
            continue;
        }
        // Row by row (the same sums): without vector units, or fewer rows than a block.
        let mut acc = [0.0f32; ROWS];
        for ((a, srow), trow) in acc.iter_mut().zip(sblock).zip(tblock.iter_mut()) {
            for k in -ri..=ri {
                *a += srow[reflect(k, W)];
            }
            trow[0] = *a * norm;
        }
        for x in 1..W {
            let (add, sub) = index(x);
            for ((a, srow), trow) in acc.iter_mut().zip(sblock).zip(tblock.iter_mut()) {
                *a += srow[add] - srow[sub];
                trow[x] = *a * norm;
            }
        }
    }
    // Vertical pass: running sum of whole rows (vectorises over x).
    let mut acc = [0.0f32; W];
    for k in -ri..=ri {
        let row = tmp.row(reflect(k, H));
        for (a, &v) in acc.iter_mut().zip(row.iter()) {
            *a += v;
        }
    }
    for (o, &a) in out.row_mut(0).iter_mut().zip(acc.iter()) {
        *o = a * norm;
    }
    for y in 1..H {
        let yi = y as isize;
        let add = reflect(yi + ri, H);
        let sub = reflect(yi - ri - 1, H);
        for ((a, &p), &m) in acc.iter_mut().zip(tmp.row(add)).zip(tmp.row(sub)) {
            *a += p - m;
        }
        for (o, &a) in out.row_mut(y).iter_mut().zip(acc.iter()) {
            *o = a * norm;
        }
    }
}

/// Minimum of `src` over the `(2r+1) × (2r+1)` window around each pixel (reflected borders),
/// into `out`, using `tmp`; `src` finite (the order of the comparisons is not the window's).
///
/// Along each axis, the minima over `2, 4, …, h` pixels (`h` the largest power of two not above
/// `2r + 1`) come from the previous ones by one comparison each, and a window's minimum is that
/// of its first and last `h` pixels: `⌊log₂(2r+1)⌋ + 1` comparisons a pixel and axis instead of
/// `2r`, over whole rows (vectorised). The pixels within `r` of a border, whose windows reflect,
/// are prefix or suffix minima (the reflected part of such a window repeats pixels nearer the
/// edge): one comparison each, after `r` for the first; where `2r` reaches the image's width or
/// height, every pixel takes its `2r + 1` reflected pixels one by one along that axis.
pub fn min_filter<const W: usize, const H: usize>(
    src: &ImageF32<W, H>,
    r: usize,
    tmp: &mut ImageF32<W, H>,
    out: &mut ImageF32<W, H>,
) {
    let ri = r as isize;
    let len = 2 * r + 1;
    let half = 1usize << (usize::BITS - 1 - len.leading_zeros());
    let doublings = half.trailing_zeros();
    // Along x, into `tmp`, with `out`'s row as the other buffer of the doublings.
    for y in 0..H {
        let srow = src.row(y);
        let (trow, orow) = (tmp.row_mut(y), out.row_mut(y));
        if 2 * r < W {
            // The doublings end in `orow` (`trow` takes the windows), so they start in the
            // buffer that parity gives (none: `src` is read as it is).
            let (mut dst, mut spare): (&mut [f32], &mut [f32]) =
                if doublings % 2 == 1 || doublings == 0 {
                    (&mut orow[..], &mut trow[..])
                } else {
                    (&mut trow[..], &mut orow[..])
                };
            let (mut width, mut from_src) = (1usize, true);
            for _ in 0..doublings {
                if from_src {
                    min_pairs(dst, srow, width);
                    from_src = false;
                } else {
                    min_pairs(spare, dst, width);
                    core::mem::swap(&mut dst, &mut spare);
                }
                width *= 2;
            }
            // `dst` holds the minima over `half` pixels (or is `src` itself), `spare` is `trow`.
            let mins: &[f32] = if from_src { srow } else { dst };
            let inner = &mut spare[r..W - r];
            for ((t, &a), &b) in inner
                .iter_mut()
                .zip(&mins[..W - 2 * r])
                .zip(&mins[len - half..])
            {
                *t = min2(a, b);
            }
        }
        let trow = tmp.row_mut(y);
        if 2 * r < W {
            // A border pixel's reflected window holds the pixels from the edge to its far end
            // (the reflected part repeats pixels nearer the edge): a prefix minimum on the left,
            // a suffix minimum on the right, one comparison each.
            let mut m = srow[..r].iter().fold(f32::INFINITY, |m, &v| min2(m, v));
            for x in 0..r {
                m = min2(m, srow[x + r]);
                trow[x] = m;
            }
            let mut m = srow[W - r..].iter().fold(f32::INFINITY, |m, &v| min2(m, v));
            for x in (W - r..W).rev() {
                m = min2(m, srow[x - r]);
                trow[x] = m;
            }
        } else {
            for x in 0..W {
                let mut m = f32::INFINITY;
                for k in -ri..=ri {
                    m = min2(m, srow[reflect(x as isize + k, W)]);
                }
                trow[x] = m;
            }
        }
    }
    // Along y: the border rows from `tmp` as it is, then the doublings in `tmp` in place (a row
    // takes the row `width` below it, which is still the previous doubling's), then the rest.
    if 2 * r >= H {
        for y in 0..H {
            let orow = out.row_mut(y);
            orow.copy_from_slice(tmp.row(reflect(y as isize - ri, H)));
            for k in -ri + 1..=ri {
                let trow = tmp.row(reflect(y as isize + k, H));
                for (o, &v) in orow.iter_mut().zip(trow.iter()) {
                    *o = min2(*o, v);
                }
            }
        }
        return;
    }
    // The border rows as prefix and suffix minima of whole rows (as along x), each from its
    // neighbour nearer the edge and one more row.
    if r > 0 {
        let rows = out.rows_mut();
        rows[0] = *tmp.row(0);
        for k in 1..=r {
            min_pairs_rows(&mut rows[0], tmp.row(k));
        }
        for y in 1..r {
            let (done, rest) = rows.split_at_mut(y);
            rest[0] = done[y - 1];
            min_pairs_rows(&mut rest[0], tmp.row(y + r));
        }
        rows[H - 1] = *tmp.row(H - 1);
        for k in 1..=r {
            min_pairs_rows(&mut rows[H - 1], tmp.row(H - 1 - k));
        }
        for y in (H - r..H - 1).rev() {
            let (rest, done) = rows.split_at_mut(y + 1);
            rest[y] = done[0];
            min_pairs_rows(&mut rest[y], tmp.row(y - r));
        }
    }
    let mut width = 1usize;
    for _ in 0..doublings {
        let rows = tmp.rows_mut();
        for y in 0..H - width {
            let (upper, lower) = rows.split_at_mut(y + width);
            min_pairs_rows(&mut upper[y], &lower[0]);
        }
        width *= 2;
    }
    for y in r..H - r {
        let (a, b) = (tmp.row(y - r), tmp.row(y - r + len - half));
        for ((o, &p), &q) in out.row_mut(y).iter_mut().zip(a).zip(b) {
            *o = min2(p, q);
        }
    }
}

/// `dst[x] = min(src[x], src[x + width])` for every `x` below `src.len() − width`.
#[inline]
fn min_pairs(dst: &mut [f32], src: &[f32], width: usize) {
    let n = src.len() - width;
    for ((d, &p), &q) in dst[..n].iter_mut().zip(&src[..n]).zip(&src[width..]) {
        *d = min2(p, q);
    }
}

/// `row[x] = min(row[x], below[x])`.
#[inline]
fn min_pairs_rows<const W: usize>(row: &mut [f32; W], below: &[f32; W]) {
    for (d, &q) in row.iter_mut().zip(below) {
        *d = min2(*d, q);
    }
}

/// Scratch memory of [`guided_filter`]: five frame-sized float images. All-zero is valid.
pub struct GuidedWorkspace<const W: usize, const H: usize> {
    mean_i: ImageF32<W, H>,
    mean_p: ImageF32<W, H>,
    corr: ImageF32<W, H>,
    prod: ImageF32<W, H>,
    tmp: ImageF32<W, H>,
}

impl<const W: usize, const H: usize> GuidedWorkspace<W, H> {
    /// A zeroed workspace. Usable in a `static`.
    pub const fn new() -> Self {
        Self {
            mean_i: ImageF32::filled(0.0),
            mean_p: ImageF32::filled(0.0),
            corr: ImageF32::filled(0.0),
            prod: ImageF32::filled(0.0),
            tmp: ImageF32::filled(0.0),
        }
    }
}

impl<const W: usize, const H: usize> GuidedWorkspace<W, H> {
    /// Its images as the scratch of [`guided_filter_in`].
    pub fn scratch(&mut self) -> GuidedScratch<'_, W, H> {
        GuidedScratch {
            mean_i: &mut self.mean_i,
            mean_p: &mut self.mean_p,
            corr: &mut self.corr,
            prod: &mut self.prod,
            tmp: &mut self.tmp,
        }
    }
}

impl<const W: usize, const H: usize> Default for GuidedWorkspace<W, H> {
    fn default() -> Self {
        Self::new()
    }
}

/// The scratch of [`guided_filter_in`]: five images, borrowed (for example from a workspace of a
/// stage that runs later).
pub struct GuidedScratch<'a, const W: usize, const H: usize> {
    /// Mean of the guide, then of `a`.
    pub mean_i: &'a mut ImageF32<W, H>,
    /// Mean of the source, then of `b`.
    pub mean_p: &'a mut ImageF32<W, H>,
    /// Mean of the guide's square, then `b`.
    pub corr: &'a mut ImageF32<W, H>,
    /// Products, then `a`.
    pub prod: &'a mut ImageF32<W, H>,
    /// The box means' scratch.
    pub tmp: &'a mut ImageF32<W, H>,
}

/// Guided filter of `src` with guide `guide`, window radius `r` and regularisation `eps` (in
/// squared grey units of the guide), into `out`. Six box means: `O(W·H)` whatever `r`.
pub fn guided_filter<const W: usize, const H: usize>(
    guide: &ImageF32<W, H>,
    src: &ImageF32<W, H>,
    r: usize,
    eps: f32,
    ws: &mut GuidedWorkspace<W, H>,
    out: &mut ImageF32<W, H>,
) {
    guided_filter_in(guide, src, r, eps, ws.scratch(), out);
}

/// [`guided_filter`] in borrowed scratch (its earlier content does not matter).
pub fn guided_filter_in<const W: usize, const H: usize>(
    guide: &ImageF32<W, H>,
    src: &ImageF32<W, H>,
    r: usize,
    eps: f32,
    s: GuidedScratch<'_, W, H>,
    out: &mut ImageF32<W, H>,
) {
    let GuidedScratch {
        mean_i,
        mean_p,
        corr,
        prod,
        tmp,
    } = s;
    box_mean(guide, r, tmp, mean_i);
    box_mean(src, r, tmp, mean_p);
    // corr ← mean(I·I), out ← mean(I·p) (out is free until the end).
    prod.map_from(guide, |v| v * v);
    box_mean(prod, r, tmp, corr);
    for ((q, &i), &p) in prod
        .as_mut_slice()
        .iter_mut()
        .zip(guide.as_slice())
        .zip(src.as_slice())
    {
        *q = i * p;
    }
    box_mean(prod, r, tmp, out);
    // a → prod, b → corr.
    for ((((pa, cb), &mi), &mp), &mip) in prod
        .as_mut_slice()
        .iter_mut()
        .zip(corr.as_mut_slice().iter_mut())
        .zip(mean_i.as_slice())
        .zip(mean_p.as_slice())
        .zip(out.as_slice())
    {
        let var = *cb - mi * mi;
        let a = (mip - mi * mp) / (var + eps);
        *pa = a;
        *cb = mp - a * mi;
    }
    box_mean(prod, r, tmp, mean_i);
    box_mean(corr, r, tmp, mean_p);
    for (((o, &a), &g), &b) in out
        .as_mut_slice()
        .iter_mut()
        .zip(mean_i.as_slice())
        .zip(guide.as_slice())
        .zip(mean_p.as_slice())
    {
        *o = a * g + b;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reflect_repeats_the_edge() {
        assert_eq!(reflect(-1, 5), 0);
        assert_eq!(reflect(-2, 5), 1);
        assert_eq!(reflect(5, 5), 4);
        assert_eq!(reflect(6, 5), 3);
        assert_eq!(reflect(2, 5), 2);
    }

    /// Every pixel is the mean of its `(2r + 1)²` window with reflected borders, on a size whose
    /// rows do not fill the last block of rows the horizontal pass runs together, and for radii
    /// from 0 to beyond the image.
    #[test]
    fn box_mean_is_the_windows_mean_at_every_size_and_radius() {
        const W: usize = 11;
        const H: usize = 13;
        let mut img = ImageF32::<W, H>::filled(0.0);
        for y in 0..H {
            for x in 0..W {
                img.set(x, y, ((x * 7 + y * 13) % 17) as f32 * 0.25);
            }
        }
        let (mut t, mut o) = (ImageF32::filled(0.0), ImageF32::filled(0.0));
        for r in [0usize, 1, 2, 5, 10, 12] {
            box_mean(&img, r, &mut t, &mut o);
            let ri = r as isize;
            for y in 0..H {
                for x in 0..W {
                    let mut sum = 0.0f64;
                    for dy in -ri..=ri {
                        for dx in -ri..=ri {
                            let (sx, sy) =
                                (reflect(x as isize + dx, W), reflect(y as isize + dy, H));
                            sum += f64::from(img.get(sx, sy).unwrap());
                        }
                    }
                    let want = sum / ((2 * r + 1) * (2 * r + 1)) as f64;
                    let got = f64::from(o.get(x, y).unwrap());
                    assert!(
                        (got - want).abs() < 1e-4,
                        "r {r} ({x}, {y}): {got} vs {want}"
                    );
                }
            }
        }
    }

    /// [`box_mean`]'s horizontal pass one row at a time, its running sum in the same order, then
    /// the same vertical pass: what the rows side by side (as lanes, and the rows left over)
    /// must give, bit for bit.
    fn box_mean_row_by_row<const W: usize, const H: usize>(
        src: &ImageF32<W, H>,
        r: usize,
    ) -> ImageF32<W, H> {
        let (ri, norm) = (r as isize, 1.0 / (2 * r + 1) as f32);
        let mut tmp = ImageF32::<W, H>::filled(0.0);
        for y in 0..H {
            let srow = src.row(y);
            let mut a = 0.0f32;
            for k in -ri..=ri {
                a += srow[reflect(k, W)];
            }
            tmp.row_mut(y)[0] = a * norm;
            for x in 1..W {
                let xi = x as isize;
                a += srow[reflect(xi + ri, W)] - srow[reflect(xi - ri - 1, W)];
                tmp.row_mut(y)[x] = a * norm;
            }
        }
        // The vertical pass alone: box_mean of an image that is constant along x gives it.
        let mut out = ImageF32::<W, H>::filled(0.0);
        let mut acc = [0.0f32; W];
        for k in -ri..=ri {
            for (a, &v) in acc.iter_mut().zip(tmp.row(reflect(k, H))) {
                *a += v;
            }
        }
        for (o, &a) in out.row_mut(0).iter_mut().zip(&acc) {
            *o = a * norm;
        }
        for y in 1..H {
            let yi = y as isize;
            let (add, sub) = (reflect(yi + ri, H), reflect(yi - ri - 1, H));
            for ((a, &p), &m) in acc.iter_mut().zip(tmp.row(add)).zip(tmp.row(sub)) {
                *a += p - m;
            }
            for (o, &a) in out.row_mut(y).iter_mut().zip(&acc) {
                *o = a * norm;
            }
        }
        out
    }

    /// [`box_mean_with`], with lanes and row by row, against [`box_mean_row_by_row`] on the
    /// first `W·H` values of `px`, bit for bit.
    fn check_box_mean_bits<const W: usize, const H: usize>(
        px: &[f32],
        r: usize,
    ) -> Result<(), proptest::test_runner::TestCaseError> {
        let mut img = ImageF32::<W, H>::filled(0.0);
        img.copy_from_slice(&px[..W * H]).unwrap();
        let want = box_mean_row_by_row(&img, r);
        for lanes in [true, false] {
            let (mut t, mut o) = (ImageF32::filled(0.0), ImageF32::filled(0.0));
            box_mean_with(&img, r, &mut t, &mut o, lanes);
            for (g, w) in o.as_slice().iter().zip(want.as_slice()) {
                proptest::prop_assert_eq!(g.to_bits(), w.to_bits());
            }
        }
        Ok(())
    }

    proptest::proptest! {
        /// The rows side by side give each row's own running sums, bit for bit: 20 rows are two
        /// blocks of eight as lanes and a block of four (and row by row, as without vector
        /// units), 5 rows fewer than a block; radii from 0 to beyond the image.
        #[test]
        fn box_mean_rows_side_by_side_keep_each_rows_bits(
            px in proptest::collection::vec(-4.0f32..4.0, 23 * 20),
            r in 0usize..30,
        ) {
            check_box_mean_bits::<23, 20>(&px, r)?;
            check_box_mean_bits::<23, 5>(&px, r)?;
        }
    }

    #[test]
    fn box_mean_of_constant_and_impulse() {
        let mut img = ImageF32::<9, 7>::filled(2.0);
        let (mut t, mut o) = (ImageF32::filled(0.0), ImageF32::filled(0.0));
        box_mean(&img, 2, &mut t, &mut o);
        assert!(o.as_slice().iter().all(|&v| (v - 2.0).abs() < 1e-6));
        img.fill(0.0);
        img.set(4, 3, 25.0);
        box_mean(&img, 2, &mut t, &mut o);
        assert!((o.get(4, 3).unwrap() - 1.0).abs() < 1e-6);
        assert!((o.get(6, 5).unwrap() - 1.0).abs() < 1e-6);
        assert!(o.get(7, 3).unwrap().abs() < 1e-6);
    }

    /// The minimum over each reflected window, pixel by pixel: what [`min_filter`] must give.
    fn min_filter_pixel_by_pixel<const W: usize, const H: usize>(
        src: &ImageF32<W, H>,
        r: usize,
    ) -> ImageF32<W, H> {
        let mut out = ImageF32::filled(0.0);
        let ri = r as isize;
        for y in 0..H {
            for x in 0..W {
                let mut m = f32::INFINITY;
                for dy in -ri..=ri {
                    for dx in -ri..=ri {
                        let v = src.row(reflect(y as isize + dy, H))[reflect(x as isize + dx, W)];
                        m = m.min(v);
                    }
                }
                out.row_mut(y)[x] = m;
            }
        }
        out
    }

    proptest::proptest! {
        #[test]
        fn min_filter_is_the_windows_minimum(
            values in proptest::collection::vec(-4.0f32..4.0, 21 * 13),
            r in 0usize..12,
        ) {
            // 21 × 13: radii from none to past both sizes' halves.
            let mut img = ImageF32::<21, 13>::filled(0.0);
            img.as_mut_slice().copy_from_slice(&values);
            let (mut t, mut o) = (ImageF32::filled(0.0), ImageF32::filled(0.0));
            min_filter(&img, r, &mut t, &mut o);
            proptest::prop_assert_eq!(o, min_filter_pixel_by_pixel(&img, r));
        }
    }

    #[test]
    fn min_filter_spreads_minimum() {
        let mut img = ImageF32::<8, 8>::filled(1.0);
        img.set(3, 3, 0.0);
        let (mut t, mut o) = (ImageF32::filled(0.0), ImageF32::filled(0.0));
        min_filter(&img, 1, &mut t, &mut o);
        assert_eq!(o.get(4, 4), Some(0.0));
        assert_eq!(o.get(5, 5), Some(1.0));
    }

    #[test]
    fn guided_filter_keeps_edges_of_its_guide() {
        // A step guide and a noisy step input: the output keeps the step.
        let mut g = ImageF32::<32, 8>::filled(0.0);
        let mut p = ImageF32::<32, 8>::filled(0.0);
        for y in 0..8 {
            for x in 0..32 {
                let v = if x >= 16 { 1.0 } else { 0.0 };
                g.set(x, y, v);
                p.set(x, y, v + if (x + y) % 2 == 0 { 0.05 } else { -0.05 });
            }
        }
        let mut ws = GuidedWorkspace::new();
        let mut o = ImageF32::filled(0.0);
        guided_filter(&g, &p, 3, 1e-3, &mut ws, &mut o);
        assert!(o.get(14, 4).unwrap() < 0.1 && o.get(17, 4).unwrap() > 0.9);
    }
}

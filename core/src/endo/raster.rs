//! Projection of a triangle mesh through a pinhole view, its silhouette (z-buffered, with the
//! front face of every pixel) and the silhouette's signed distance map: the level set `φ` of
//! paper B's eq. 1–2 (positive inside, negative outside, zero on the boundary), in pixels.
//!
//! Work is confined to the silhouette's bounding box (plus a margin for the outside band), so a
//! small structure costs little whatever the frame size: rasterising visits each face's pixel
//! box once, the distance map two passes over the box.

use crate::image::{Image, ImageF32};

/// A view: pinhole intrinsics and the transform from the reference camera to this view
/// (`x_view = R·x_ref + t`, millimetres; identity for the reference view itself). Pixels follow
/// the calibration contract: `u = fx·x/z + cx`, `v = fy·y/z + cy`, pixel centres at integers.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Camera {
    /// Focal length along x, pixels.
    pub fx: f32,
    /// Focal length along y, pixels.
    pub fy: f32,
    /// Principal point column.
    pub cx: f32,
    /// Principal point row.
    pub cy: f32,
    /// Rotation reference camera → this view (row-major).
    pub r: [[f32; 3]; 3],
    /// Translation reference camera → this view, mm.
    pub t: [f32; 3],
}

impl Camera {
    /// A reference view (no extrinsic offset) with these intrinsics.
    pub const fn reference(fx: f32, fy: f32, cx: f32, cy: f32) -> Self {
        Self {
            fx,
            fy,
            cx,
            cy,
            r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            t: [0.0; 3],
        }
    }

    /// The same view on a grid scaled by `s` (pixel centres kept: `u' = (u + 0.5)·s − 0.5`).
    pub fn scaled(&self, s: f32) -> Self {
        Self {
            fx: self.fx * s,
            fy: self.fy * s,
            cx: (self.cx + 0.5) * s - 0.5,
            cy: (self.cy + 0.5) * s - 0.5,
            ..*self
        }
    }

    /// Reference-camera point → this view's camera frame.
    #[inline]
    pub fn to_view(&self, p: [f32; 3]) -> [f32; 3] {
        let r = &self.r;
        [
            r[0][0] * p[0] + r[0][1] * p[1] + r[0][2] * p[2] + self.t[0],
            r[1][0] * p[0] + r[1][1] * p[1] + r[1][2] * p[2] + self.t[1],
            r[2][0] * p[0] + r[2][1] * p[1] + r[2][2] * p[2] + self.t[2],
        ]
    }
}

/// Nearest depth a vertex may have in front of the camera, mm.
pub const NEAR_MM: f32 = 1.0;

/// Why a mesh could not be rasterised.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum RasterError {
    /// A vertex lies behind the camera or closer than [`NEAR_MM`].
    BehindCamera,
    /// A projected coordinate is not finite.
    NonFinite,
}

impl core::fmt::Display for RasterError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::BehindCamera => f.write_str("model vertex behind the camera"),
            Self::NonFinite => f.write_str("model projection not finite"),
        }
    }
}

impl core::error::Error for RasterError {}

/// A pixel box `x0 ≤ x < x1`, `y0 ≤ y < y1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct PixelBox {
    /// First column.
    pub x0: usize,
    /// First row.
    pub y0: usize,
    /// One past the last column.
    pub x1: usize,
    /// One past the last row.
    pub y1: usize,
}

impl PixelBox {
    /// No pixel.
    pub fn is_empty(&self) -> bool {
        self.x1 <= self.x0 || self.y1 <= self.y0
    }
}

/// One structure's silhouette in one view: depth and front face per pixel, and `φ`.
pub struct Silhouette<const W: usize, const H: usize> {
    /// Camera depth of the front surface, mm (valid where `face` is non-zero).
    pub depth: ImageF32<W, H>,
    /// Front face index + 1; 0 outside the silhouette.
    pub face: Image<u32, W, H>,
    /// Signed distance to the silhouette's boundary, pixels (valid inside `bbox`; outside it the
    /// pixel is outside the silhouette by more than the margin).
    pub sdm: ImageF32<W, H>,
    /// Where `face` and `sdm` are valid.
    pub bbox: PixelBox,
    /// Pixels inside the silhouette.
    pub area: usize,
}

impl<const W: usize, const H: usize> Silhouette<W, H> {
    /// An empty silhouette (all zeros).
    pub const fn new() -> Self {
        Self {
            depth: Image::filled(0.0),
            face: Image::filled(0),
            sdm: Image::filled(0.0),
            bbox: PixelBox {
                x0: 0,
                y0: 0,
                x1: 0,
                y1: 0,
            },
            area: 0,
        }
    }

    /// Is pixel `(x, y)` inside the silhouette?
    #[inline]
    pub fn inside(&self, x: usize, y: usize) -> bool {
        self.face.row(y)[x] != 0
    }

    fn clear(&mut self) {
        let b = self.bbox;
        for y in b.y0..b.y1 {
            self.face.row_mut(y)[b.x0..b.x1].fill(0);
        }
        self.bbox = PixelBox::default();
        self.area = 0;
    }

    /// Rasterises the faces of `pix` (per vertex: column, row, camera depth in mm) with a
    /// z-buffer, then builds `φ` over the silhouette's box grown by `margin` pixels. Runs in
    /// `O(Σ face boxes + box area)`.
    pub fn render(
        &mut self,
        pix: &[[f32; 3]],
        faces: &[[u16; 3]],
        margin: usize,
    ) -> Result<(), RasterError> {
        self.render_front(pix, faces, margin, usize::MAX, 0.0)
    }

    /// [`Self::render`] with two economies for a narrow-band energy:
    /// - `|φ|` is exact only below `exact_px` pixels (chamfer distance) and at least `exact_px`
    ///   elsewhere, the sign always right; each row's own neighbours are then taken in
    ///   `exact_px` whole-row passes instead of one serial scan (`usize::MAX`: exact
    ///   everywhere);
    /// - only the faces that face the camera are rasterised: those whose projected signed area
    ///   has the sign of `front` (`0`: every face). For a closed, consistently oriented mesh
    ///   seen from outside, the nearest surface at every pixel is a front face, so the
    ///   silhouette and the front face of each pixel are the same, at about half the work.
    pub fn render_front(
        &mut self,
        pix: &[[f32; 3]],
        faces: &[[u16; 3]],
        margin: usize,
        exact_px: usize,
        front: f32,
    ) -> Result<(), RasterError> {
        self.clear();
        let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
        for p in pix {
            if !(p[0].is_finite() && p[1].is_finite() && p[2].is_finite()) {
                return Err(RasterError::NonFinite);
            }
            if p[2] < NEAR_MM {
                return Err(RasterError::BehindCamera);
            }
            lo = [lo[0].min(p[0]), lo[1].min(p[1])];
            hi = [hi[0].max(p[0]), hi[1].max(p[1])];
        }
        let clampi = |v: f32, n: usize| -> usize { v.clamp(0.0, n as f32) as usize };
        let m = margin as f32;
        let b = PixelBox {
            x0: clampi(libm::floorf(lo[0] - m), W),
            y0: clampi(libm::floorf(lo[1] - m), H),
            x1: clampi(libm::ceilf(hi[0] + m) + 1.0, W),
            y1: clampi(libm::ceilf(hi[1] + m) + 1.0, H),
        };
        if b.is_empty() {
            return Ok(());
        }
        self.bbox = b;
        for (fi, f) in faces.iter().enumerate() {
            let (a, bb, c) = (pix[f[0] as usize], pix[f[1] as usize], pix[f[2] as usize]);
            let area = (bb[0] - a[0]) * (c[1] - a[1]) - (bb[1] - a[1]) * (c[0] - a[0]);
            if area.abs() < 1e-9 || area * front < 0.0 {
                continue;
            }
            let inv = 1.0 / area;
            let x0 = ceil_in(a[0].min(bb[0]).min(c[0]), W).max(b.x0);
            let x1 = end_in(a[0].max(bb[0]).max(c[0]), W).min(b.x1);
            let y0 = ceil_in(a[1].min(bb[1]).min(c[1]), H).max(b.y0);
            let y1 = end_in(a[1].max(bb[1]).max(c[1]), H).min(b.y1);
            // Each barycentric weight is linear along a row, `w = c0 + c1·x`, with `c1` the
            // face's own: the span where all three are ≥ 0 bounds the columns visited (a long
            // thin triangle's box is mostly empty). The span takes `c1`'s reciprocal (its
            // 10⁻³ px slack covers the rounding); the per-pixel test decides.
            let k1 = (c[1] - a[1]) * inv;
            let m1 = -(bb[1] - a[1]) * inv;
            let slopes = [k1, m1, -k1 - m1];
            let recip = slopes.map(|c1| if c1.abs() > 1e-12 { 1.0 / c1 } else { 0.0 });
            for y in y0..y1 {
                let py = y as f32;
                let k0 = (-a[0] * (c[1] - a[1]) - (py - a[1]) * (c[0] - a[0])) * inv;
                let m0 = ((bb[0] - a[0]) * (py - a[1]) + (bb[1] - a[1]) * a[0]) * inv;
                let (mut lo, mut hi) = (x0 as f32, x1 as f32 - 1.0);
                for ((c0, c1), r) in [k0, m0, 1.0 - k0 - m0].into_iter().zip(slopes).zip(recip) {
                    if c1 > 1e-12 {
                        lo = lo.max(-c0 * r - 1e-3);
                    } else if c1 < -1e-12 {
                        hi = hi.min(-c0 * r + 1e-3);
                    } else if c0 < 0.0 {
                        hi = lo - 1.0;
                    }
                }
                if hi < lo {
                    continue;
                }
                // `0 ≤ x0 ≤ lo ≤ hi`: truncation is the floor.
                let xs = (lo as usize + usize::from((lo as usize as f32) < lo)).max(x0);
                let xe = (hi as usize + 1).min(x1);
                for x in xs..xe {
                    let px = x as f32;
                    let w1 = k0 + k1 * px;
                    let w2 = m0 + m1 * px;
                    let w0 = 1.0 - w1 - w2;
                    if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                        continue;
                    }
                    let z = w0 * a[2] + w1 * bb[2] + w2 * c[2];
                    let cur = self.face.row(y)[x];
                    if cur == 0 || z < self.depth.row(y)[x] {
                        self.face.row_mut(y)[x] = fi as u32 + 1;
                        self.depth.row_mut(y)[x] = z;
                    }
                }
            }
        }
        self.distance_map(exact_px);
        Ok(())
    }

    /// `φ` over the box: boundary pixels (inside with an outside 4-neighbour in the box, or the
    /// reverse) start at ±½ px, then a two-pass chamfer (weights 1 and √2) spreads the distance;
    /// the sign is + inside. Neighbours beyond the box are ignored, so where the box is cut by
    /// the frame the frame's edge is no boundary.
    /// The distance map's start: `½` on the pixels with a 4-neighbour on the other side of the
    /// boundary, far elsewhere; counts the area.
    fn seed_edges(&mut self) {
        let b = self.bbox;
        let (x0, x1) = (b.x0, b.x1);
        let mut area = 0;
        for y in b.y0..b.y1 {
            let row = &self.face.row(y)[x0..x1];
            let up = (y > b.y0).then(|| &self.face.row(y - 1)[x0..x1]);
            let dn = (y + 1 < b.y1).then(|| &self.face.row(y + 1)[x0..x1]);
            let out = &mut self.sdm.row_mut(y)[x0..x1];
            let n = row.len();
            for i in 0..n {
                let inn = row[i] != 0;
                area += inn as usize;
                let edge = (i > 0 && (row[i - 1] != 0) != inn)
                    || (i + 1 < n && (row[i + 1] != 0) != inn)
                    || up.is_some_and(|u| (u[i] != 0) != inn)
                    || dn.is_some_and(|d| (d[i] != 0) != inn);
                out[i] = if edge { 0.5 } else { SDM_FAR };
            }
        }
        self.area = area;
    }

    /// The distance map's end: negative outside the silhouette.
    fn sign_outside(&mut self) {
        let b = self.bbox;
        for y in b.y0..b.y1 {
            let f = &self.face.row(y)[b.x0..b.x1];
            let out = &mut self.sdm.row_mut(y)[b.x0..b.x1];
            for (d, &fc) in out.iter_mut().zip(f) {
                if fc == 0 {
                    *d = -*d;
                }
            }
        }
    }

    fn distance_map(&mut self, exact_px: usize) {
        const DIAG: f32 = core::f32::consts::SQRT_2;
        #[inline(always)]
        fn min2(a: f32, b: f32) -> f32 {
            if b < a {
                b
            } else {
                a
            }
        }
        /// `cur[i] = min(cur[i], o[i] + 1, o[i ± 1] + √2)`: the row `o` above or below.
        #[inline(always)]
        fn from_row(cur: &mut [f32], o: &[f32]) {
            let n = cur.len();
            if n == 0 {
                return;
            }
            cur[0] = min2(cur[0], o[0] + 1.0);
            if n > 1 {
                cur[0] = min2(cur[0], o[1] + DIAG);
                cur[n - 1] = min2(min2(cur[n - 1], o[n - 1] + 1.0), o[n - 2] + DIAG);
            }
            if n > 2 {
                let inner = &mut cur[1..n - 1];
                for (((d, &l), &m), &r) in inner
                    .iter_mut()
                    .zip(&o[..n - 2])
                    .zip(&o[1..n - 1])
                    .zip(&o[2..])
                {
                    *d = min2(min2(min2(*d, m + 1.0), l + DIAG), r + DIAG);
                }
            }
        }
        self.seed_edges();
        let b = self.bbox;
        let (x0, x1) = (b.x0, b.x1);
        let n = x1 - x0;
        // Two chamfer passes (steps 1 and √2). Each row takes the row before (after) it first,
        // tap by tap over the whole row (vectorises), then its own left (right) neighbour: in
        // one serial scan, or (a narrow band) in `exact_px` whole-row passes, each moving the
        // distances one pixel on, which gives the same bits below `exact_px` (`min` is exact
        // and `+ 1` monotone, so the sums are the serial scan's).
        let band = exact_px < n;
        let mut shifted = [0.0f32; W];
        for y in b.y0..b.y1 {
            let (above, here) = self.sdm.rows_mut().split_at_mut(y);
            let cur = &mut here[0][x0..x1];
            if y > b.y0 {
                from_row(cur, &above[y - 1][x0..x1]);
            }
            if band {
                for _ in 0..exact_px {
                    shifted[..n].copy_from_slice(cur);
                    for (c, &l) in cur[1..].iter_mut().zip(&shifted[..n - 1]) {
                        *c = min2(*c, l + 1.0);
                    }
                }
            } else {
                for i in 1..n {
                    cur[i] = min2(cur[i], cur[i - 1] + 1.0);
                }
            }
        }
        for y in (b.y0..b.y1).rev() {
            let (here, below) = self.sdm.rows_mut().split_at_mut(y + 1);
            let cur = &mut here[y][x0..x1];
            if y + 1 < b.y1 {
                from_row(cur, &below[0][x0..x1]);
            }
            if band {
                for _ in 0..exact_px {
                    shifted[..n].copy_from_slice(cur);
                    for (c, &r) in cur[..n - 1].iter_mut().zip(&shifted[1..]) {
                        *c = min2(*c, r + 1.0);
                    }
                }
            } else {
                for i in (0..n.saturating_sub(1)).rev() {
                    cur[i] = min2(cur[i], cur[i + 1] + 1.0);
                }
            }
        }
        self.sign_outside();
    }

    #[cfg(test)]
    /// The distance map pixel by pixel, every neighbour in one serial pass: what
    /// [`Self::distance_map`] must equal bit for bit.
    fn distance_map_reference(&mut self) {
        const DIAG: f32 = core::f32::consts::SQRT_2;
        #[inline(always)]
        fn min2(a: f32, b: f32) -> f32 {
            if b < a {
                b
            } else {
                a
            }
        }
        self.seed_edges();
        let b = self.bbox;
        let (x0, x1) = (b.x0, b.x1);
        let n = x1 - x0;
        for y in b.y0..b.y1 {
            let (above, here) = self.sdm.rows_mut().split_at_mut(y);
            let cur = &mut here[0][x0..x1];
            let prev = (y > b.y0).then(|| &above[y - 1][x0..x1]);
            for i in 0..n {
                let mut d = cur[i];
                if i > 0 {
                    d = min2(d, cur[i - 1] + 1.0);
                }
                if let Some(u) = prev {
                    d = min2(d, u[i] + 1.0);
                    if i > 0 {
                        d = min2(d, u[i - 1] + DIAG);
                    }
                    if i + 1 < n {
                        d = min2(d, u[i + 1] + DIAG);
                    }
                }
                cur[i] = d;
            }
        }
        for y in (b.y0..b.y1).rev() {
            let (here, below) = self.sdm.rows_mut().split_at_mut(y + 1);
            let cur = &mut here[y][x0..x1];
            let next = (y + 1 < b.y1).then(|| &below[0][x0..x1]);
            for i in (0..n).rev() {
                let mut d = cur[i];
                if i + 1 < n {
                    d = min2(d, cur[i + 1] + 1.0);
                }
                if let Some(dn) = next {
                    d = min2(d, dn[i] + 1.0);
                    if i > 0 {
                        d = min2(d, dn[i - 1] + DIAG);
                    }
                    if i + 1 < n {
                        d = min2(d, dn[i + 1] + DIAG);
                    }
                }
                cur[i] = d;
            }
        }
        self.sign_outside();
    }
}

impl<const W: usize, const H: usize> Default for Silhouette<W, H> {
    fn default() -> Self {
        Self::new()
    }
}

/// The distance map's value far from any boundary, before the chamfer passes.
const SDM_FAR: f32 = 1e9;

/// `⌈v⌉` clamped to `0..=n` (`v` finite), without a library call.
#[inline]
fn ceil_in(v: f32, n: usize) -> usize {
    let v = v.clamp(0.0, n as f32);
    let t = v as usize;
    t + usize::from((t as f32) < v)
}

/// `⌊v⌋ + 1` clamped to `0..=n` (`v` finite), without a library call.
#[inline]
fn end_in(v: f32, n: usize) -> usize {
    if v < 0.0 {
        0
    } else {
        (v.min(n as f32) as usize + 1).min(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::xorshift;

    #[test]
    fn a_square_fills_its_pixels_and_its_distance_map_is_signed() {
        let mut s: Silhouette<32, 32> = Silhouette::new();
        let pix = [
            [7.6, 7.6, 10.0],
            [20.4, 7.6, 10.0],
            [20.4, 20.4, 12.0],
            [7.6, 20.4, 12.0],
        ];
        s.render(&pix, &[[0, 1, 2], [0, 2, 3]], 3).unwrap();
        assert_eq!(s.area, 13 * 13);
        assert!(s.inside(8, 8) && s.inside(20, 20) && !s.inside(7, 8) && !s.inside(21, 14));
        assert!((s.sdm.row(14)[14] - 6.5).abs() < 1e-4);
        assert!((s.sdm.row(14)[8] - 0.5).abs() < 1e-4);
        assert!((s.sdm.row(14)[6] + 1.5).abs() < 1e-4);
        // Depth interpolates between the rows' depths.
        assert!((s.depth.row(14)[14] - 11.0).abs() < 0.05);
        // Behind the camera: refused.
        let back = [[1.0, 1.0, -5.0], [2.0, 1.0, 5.0], [1.0, 2.0, 5.0]];
        assert_eq!(
            s.render(&back, &[[0, 1, 2]], 1),
            Err(RasterError::BehindCamera)
        );
    }

    #[test]
    fn the_frame_edge_is_no_boundary() {
        let mut s: Silhouette<16, 16> = Silhouette::new();
        let pix = [
            [-10.0, -10.0, 5.0],
            [30.0, -10.0, 5.0],
            [-10.0, 8.0, 5.0],
            [30.0, 8.0, 5.0],
        ];
        s.render(&pix, &[[0, 1, 2], [1, 3, 2]], 2).unwrap();
        // Row 0 is far from the silhouette's only boundary (row 8/9), not half a pixel.
        assert!(s.sdm.row(0)[0] > 7.0);
        assert!((s.sdm.row(8)[5] - 0.5).abs() < 1e-4);
    }

    #[test]
    fn the_distance_map_has_the_bits_of_the_serial_reference_and_the_band_below_its_width() {
        // Random blobs (union of discs), touching the box edge or not, and one-pixel shapes.
        let mut next = xorshift(0x2545_f491u32);
        for case in 0..40 {
            let mut s: Silhouette<48, 40> = Silhouette::new();
            let discs = 1 + next() % 5;
            for _ in 0..discs {
                let (cx, cy) = ((next() % 48) as i32, (next() % 40) as i32);
                let r = (next() % 9) as i32;
                for y in 0..40i32 {
                    for x in 0..48i32 {
                        if (x - cx).pow(2) + (y - cy).pow(2) <= r * r {
                            s.face.row_mut(y as usize)[x as usize] = 1;
                        }
                    }
                }
            }
            let (x0, y0) = ((next() % 6) as usize, (next() % 6) as usize);
            let (x1, y1) = (48 - (next() % 6) as usize, 40 - (next() % 6) as usize);
            s.bbox = PixelBox { x0, y0, x1, y1 };
            let mut r: Silhouette<48, 40> = Silhouette::new();
            r.face = s.face.clone();
            r.bbox = s.bbox;
            let mut band: Silhouette<48, 40> = Silhouette::new();
            band.face = s.face.clone();
            band.bbox = s.bbox;
            s.distance_map(usize::MAX);
            r.distance_map_reference();
            let exact = 1 + case % 7;
            band.distance_map(exact);
            assert_eq!(s.area, r.area, "case {case}");
            for y in y0..y1 {
                for x in x0..x1 {
                    let (a, b) = (s.sdm.row(y)[x], r.sdm.row(y)[x]);
                    assert_eq!(
                        a.to_bits(),
                        b.to_bits(),
                        "case {case} at ({x}, {y}): {a} vs {b}"
                    );
                }
            }
        }
    }

    /// The rasteriser pixel by pixel: every face's box from the library's floor and ceiling,
    /// every pixel of it tested with the same weights, the faces in order.
    fn rasterise_reference<const W: usize, const H: usize>(
        pix: &[[f32; 3]],
        faces: &[[u16; 3]],
    ) -> (Image<u32, W, H>, ImageF32<W, H>) {
        let (mut face, mut depth) = (Image::filled(0u32), Image::filled(0.0f32));
        let clampi = |v: f32, n: usize| -> usize { v.clamp(0.0, n as f32) as usize };
        for (fi, f) in faces.iter().enumerate() {
            let (a, bb, c) = (pix[f[0] as usize], pix[f[1] as usize], pix[f[2] as usize]);
            let area = (bb[0] - a[0]) * (c[1] - a[1]) - (bb[1] - a[1]) * (c[0] - a[0]);
            if area.abs() < 1e-9 {
                continue;
            }
            let inv = 1.0 / area;
            let x0 = clampi(libm::ceilf(a[0].min(bb[0]).min(c[0])), W);
            let x1 = clampi(libm::floorf(a[0].max(bb[0]).max(c[0])) + 1.0, W);
            let y0 = clampi(libm::ceilf(a[1].min(bb[1]).min(c[1])), H);
            let y1 = clampi(libm::floorf(a[1].max(bb[1]).max(c[1])) + 1.0, H);
            for y in y0..y1 {
                let py = y as f32;
                let k1 = (c[1] - a[1]) * inv;
                let k0 = (-a[0] * (c[1] - a[1]) - (py - a[1]) * (c[0] - a[0])) * inv;
                let m1 = -(bb[1] - a[1]) * inv;
                let m0 = ((bb[0] - a[0]) * (py - a[1]) + (bb[1] - a[1]) * a[0]) * inv;
                for x in x0..x1 {
                    let px = x as f32;
                    let (w1, w2) = (k0 + k1 * px, m0 + m1 * px);
                    let w0 = 1.0 - w1 - w2;
                    if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                        continue;
                    }
                    let z = w0 * a[2] + w1 * bb[2] + w2 * c[2];
                    if face.row(y)[x] == 0 || z < depth.row(y)[x] {
                        face.row_mut(y)[x] = fi as u32 + 1;
                        depth.row_mut(y)[x] = z;
                    }
                }
            }
        }
        (face, depth)
    }

    #[test]
    fn rasterising_gives_the_faces_and_depths_of_the_pixel_by_pixel_reference() {
        // Random triangle soups: tiny, thin and large faces, vertices off the grid and on
        // pixel centres (weights exactly 0), overlapping at different depths.
        let mut next = xorshift(0x1234_5677u32);
        for case in 0..60 {
            let n = 3 + (next() % 40) as usize;
            let pix: std::vec::Vec<[f32; 3]> = (0..n)
                .map(|_| {
                    let mut q = |m: u32| (next() % (m * 4)) as f32 / 4.0;
                    let z = 5.0 + q(20);
                    if case % 3 == 0 {
                        // On the pixel grid.
                        [(next() % 40) as f32 - 4.0, (next() % 36) as f32 - 4.0, z]
                    } else {
                        [q(44) - 6.0, q(40) - 6.0, z]
                    }
                })
                .collect();
            let faces: std::vec::Vec<[u16; 3]> = (0..2 * n)
                .map(|_| {
                    let mut v = || (next() % n as u32) as u16;
                    [v(), v(), v()]
                })
                .collect();
            let mut s: Silhouette<32, 28> = Silhouette::new();
            s.render(&pix, &faces, 2).unwrap();
            let (face, depth) = rasterise_reference::<32, 28>(&pix, &faces);
            for y in 0..28 {
                for x in 0..32 {
                    assert_eq!(s.face.row(y)[x], face.row(y)[x], "case {case} ({x}, {y})");
                    if face.row(y)[x] != 0 {
                        assert_eq!(
                            s.depth.row(y)[x].to_bits(),
                            depth.row(y)[x].to_bits(),
                            "case {case} ({x}, {y})"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn front_faces_alone_give_the_silhouette_and_the_nearest_surface() {
        // An octahedron whose faces turn counter-clockwise seen from outside, turned and seen
        // from 60 mm along +z (x right, y down): its front faces project with negative area.
        let verts: [[f32; 3]; 6] = [
            [10.0, 0.0, 0.0],
            [-10.0, 0.0, 0.0],
            [0.0, 10.0, 0.0],
            [0.0, -10.0, 0.0],
            [0.0, 0.0, 10.0],
            [0.0, 0.0, -10.0],
        ];
        let faces: [[u16; 3]; 8] = [
            [0, 2, 4],
            [2, 1, 4],
            [1, 3, 4],
            [3, 0, 4],
            [2, 0, 5],
            [1, 2, 5],
            [3, 1, 5],
            [0, 3, 5],
        ];
        let (c, s) = (0.6f32.cos(), 0.6f32.sin());
        let (c2, s2) = (0.4f32.cos(), 0.4f32.sin());
        let pix: std::vec::Vec<[f32; 3]> = verts
            .iter()
            .map(|v| {
                // About x, then about y, then 60 mm out.
                let (y, z) = (c * v[1] - s * v[2], s * v[1] + c * v[2]);
                let (x, z) = (c2 * v[0] + s2 * z, -s2 * v[0] + c2 * z);
                let z = z + 60.0;
                [60.0 * x / z + 24.0, 60.0 * y / z + 20.0, z]
            })
            .collect();
        let mut all: Silhouette<48, 40> = Silhouette::new();
        all.render(&pix, &faces, 2).unwrap();
        let mut front: Silhouette<48, 40> = Silhouette::new();
        front
            .render_front(&pix, &faces, 2, usize::MAX, -1.0)
            .unwrap();
        let mut back: Silhouette<48, 40> = Silhouette::new();
        back.render_front(&pix, &faces, 2, usize::MAX, 1.0).unwrap();
        assert!(all.area > 100, "{}", all.area);
        assert_eq!(front.area, all.area);
        let mut farther = 0;
        for y in 0..40 {
            for x in 0..48 {
                assert_eq!(front.inside(x, y), all.inside(x, y), "({x}, {y})");
                if all.inside(x, y) {
                    assert_eq!(front.face.row(y)[x], all.face.row(y)[x], "({x}, {y})");
                    assert_eq!(front.sdm.row(y)[x], all.sdm.row(y)[x]);
                    farther += usize::from(back.depth.row(y)[x] > all.depth.row(y)[x] + 1.0);
                }
            }
        }
        // The other sign keeps the far side.
        assert!(farther * 2 > all.area, "{farther} of {}", all.area);
    }
}

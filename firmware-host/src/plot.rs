//! Pictures a person can look at: overlays on views and a 3D plot of centerlines as PNGs.
//!
//! Plain raster drawing (lines, dots, text-free panels) on `image::RgbImage`, so no plotting
//! dependency is needed.

use image::{Rgb, RgbImage};

/// A distinct colour per branch index.
pub fn branch_colour(i: usize) -> Rgb<u8> {
    const PALETTE: [[u8; 3]; 8] = [
        [230, 25, 75],
        [60, 180, 75],
        [255, 225, 25],
        [0, 130, 200],
        [245, 130, 48],
        [145, 30, 180],
        [70, 240, 240],
        [240, 50, 230],
    ];
    Rgb(PALETTE[i % PALETTE.len()])
}

/// A grayscale image (values in [0, 1], row-major) as an RGB canvas.
pub fn gray_canvas(values: &[f32], width: u32, height: u32) -> RgbImage {
    RgbImage::from_fn(width, height, |x, y| {
        let v = values[(y * width + x) as usize];
        let g = (v.clamp(0.0, 1.0) * 255.0).round() as u8;
        Rgb([g, g, g])
    })
}

/// Sets a pixel if it lies inside the canvas.
pub fn put(img: &mut RgbImage, x: i64, y: i64, c: Rgb<u8>) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, c);
    }
}

/// Draws a filled square dot of half-size `r` centred at `(x, y)`.
pub fn dot(img: &mut RgbImage, x: f64, y: f64, r: i64, c: Rgb<u8>) {
    let (cx, cy) = (x.round() as i64, y.round() as i64);
    for dy in -r..=r {
        for dx in -r..=r {
            put(img, cx + dx, cy + dy, c);
        }
    }
}

/// Draws a line from `(x0, y0)` to `(x1, y1)` (DDA, one pixel wide).
pub fn line(img: &mut RgbImage, x0: f64, y0: f64, x1: f64, y1: f64, c: Rgb<u8>) {
    if ![x0, y0, x1, y1].iter().all(|v| v.is_finite()) {
        return;
    }
    let n = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).clamp(1, 100_000);
    for k in 0..=n {
        let t = k as f64 / n as f64;
        put(
            img,
            (x0 + t * (x1 - x0)).round() as i64,
            (y0 + t * (y1 - y0)).round() as i64,
            c,
        );
    }
}

/// Draws a polyline of 2D points.
pub fn polyline(img: &mut RgbImage, pts: &[[f64; 2]], c: Rgb<u8>) {
    for w in pts.windows(2) {
        line(img, w[0][0], w[0][1], w[1][0], w[1][1], c);
    }
    if let [p] = pts {
        dot(img, p[0], p[1], 1, c);
    }
}

/// Maps a 3D point (mm) to panel coordinates, given cos and sin of the oblique view's angle.
type Projector = fn(&[f64; 3], f64, f64) -> [f64; 2];

/// Renders 3D branches as a 2×2 plot: front (x–y), side (z–y), top (x–z) and an oblique view.
/// `truth` (optional) is drawn in gray under the branches. Each panel is `panel` pixels square.
pub fn plot_3d(branches: &[Vec<[f64; 3]>], truth: &[Vec<[f64; 3]>], panel: u32) -> RgbImage {
    let mut img = RgbImage::from_pixel(panel * 2, panel * 2, Rgb([255, 255, 255]));
    let all = branches.iter().chain(truth.iter()).flat_map(|b| b.iter());
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for p in all {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    if !lo[0].is_finite() {
        return img;
    }
    let centre = [
        (lo[0] + hi[0]) / 2.0,
        (lo[1] + hi[1]) / 2.0,
        (lo[2] + hi[2]) / 2.0,
    ];
    let extent = (0..3).map(|k| hi[k] - lo[k]).fold(1e-6, f64::max) * 1.15;
    let scale = panel as f64 / extent;
    let (c30, s30) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
    let projections: [(u32, u32, Projector); 4] = [
        (0, 0, |p, _, _| [p[0], p[1]]),
        (1, 0, |p, _, _| [p[2], p[1]]),
        (0, 1, |p, _, _| [p[0], p[2]]),
        (1, 1, |p, c, s| {
            [
                c * p[0] + s * p[2],
                p[1] * c - (-s * p[0] + c * p[2]) * s * 0.5,
            ]
        }),
    ];
    for (px, py, proj) in projections {
        let ox = (px * panel) as f64 + panel as f64 / 2.0;
        let oy = (py * panel) as f64 + panel as f64 / 2.0;
        let map = |p: &[f64; 3]| {
            let q = [p[0] - centre[0], p[1] - centre[1], p[2] - centre[2]];
            let uv = proj(&q, c30, s30);
            [ox + uv[0] * scale, oy + uv[1] * scale]
        };
        for b in truth {
            let pts: Vec<[f64; 2]> = b.iter().map(map).collect();
            polyline(&mut img, &pts, Rgb([170, 170, 170]));
        }
        for (i, b) in branches.iter().enumerate() {
            let pts: Vec<[f64; 2]> = b.iter().map(map).collect();
            polyline(&mut img, &pts, branch_colour(i));
        }
        // Panel frame.
        let (x0, y0) = ((px * panel) as f64, (py * panel) as f64);
        let e = panel as f64 - 1.0;
        let frame = Rgb([200, 200, 200]);
        line(&mut img, x0, y0, x0 + e, y0, frame);
        line(&mut img, x0, y0, x0, y0 + e, frame);
        line(&mut img, x0 + e, y0, x0 + e, y0 + e, frame);
        line(&mut img, x0, y0 + e, x0 + e, y0 + e, frame);
    }
    img
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_and_plot_draw_pixels() {
        let mut img = RgbImage::new(10, 10);
        line(&mut img, 0.0, 0.0, 9.0, 9.0, Rgb([255, 0, 0]));
        assert_eq!(img.get_pixel(5, 5), &Rgb([255, 0, 0]));
        line(&mut img, f64::NAN, 0.0, 9.0, 9.0, Rgb([0, 255, 0]));
        let p = plot_3d(&[vec![[0.0, 0.0, 0.0], [10.0, 5.0, 2.0]]], &[], 64);
        let red = p.pixels().filter(|px| **px == branch_colour(0)).count();
        assert!(red > 50, "{red} branch pixels drawn");
    }
}

//! Image statistics that compare simulated angiograms with real ones: measured the same way on
//! both, from an image and its vessel mask.
//!
//! - **spread**: `(p95 − p5) / p50` of the intensities inside the field of view.
//! - **contrast**: `(b − v) / b`, with `v` the median over vessel pixels and `b` the median over
//!   a background ring 3 to 6 px outside the vessels.
//! - **noise**: the robust (1.4826 · MAD) standard deviation of the residual from a 3 × 3 mean,
//!   over background pixels more than 3 px from a vessel, divided by the background median.
//! - **widths**: vessel widths in pixels, `2·d − 1` at ridge pixels of the mask's distance map
//!   (`d` = distance to the nearest non-vessel pixel).
//!
//! The field of view excludes a dark collimator surround: pixels whose 5 × 5 mean is below
//! [`FOV_FRACTION`] of the image's 99th percentile, grown by [`FOV_MARGIN_PX`].

/// Pixels darker than this fraction of the 99th percentile (after a 5 × 5 mean) are outside the
/// field of view.
pub const FOV_FRACTION: f64 = 0.12;
/// Margin removed inside the field of view's edge, pixels.
pub const FOV_MARGIN_PX: i64 = 6;
/// The largest half-width the distance map looks for, pixels.
const MAX_DISTANCE_PX: i64 = 24;

/// The statistics of one image.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageStats {
    /// `(p95 − p5) / p50` inside the field of view.
    pub spread: f64,
    /// Vessel-to-background contrast `(b − v) / b`.
    pub contrast: f64,
    /// Relative noise level.
    pub noise: f64,
    /// Vessel widths at ridge pixels, pixels.
    pub widths: Vec<f64>,
    /// Fraction of field-of-view pixels inside the vessel mask.
    pub vessel_fraction: f64,
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let i = ((v.len() - 1) as f64 * q).round() as usize;
    v[i]
}

/// Median of `v` (NaN when empty).
pub fn median(v: &mut [f64]) -> f64 {
    percentile(v, 0.5)
}

/// The `q` quantile of `v` (0 to 1; NaN when empty).
pub fn quantile(v: &mut [f64], q: f64) -> f64 {
    percentile(v, q)
}

fn box_mean(img: &[f64], w: usize, h: usize, r: i64) -> Vec<f64> {
    let mut out = vec![0.0; w * h];
    for y in 0..h as i64 {
        for x in 0..w as i64 {
            let (mut s, mut n) = (0.0, 0.0);
            for yy in (y - r).max(0)..=(y + r).min(h as i64 - 1) {
                for xx in (x - r).max(0)..=(x + r).min(w as i64 - 1) {
                    s += img[yy as usize * w + xx as usize];
                    n += 1.0;
                }
            }
            out[y as usize * w + x as usize] = s / n;
        }
    }
    out
}

/// Grows `m` by a square of half-side `r`.
pub fn dilate(m: &[bool], w: usize, h: usize, r: i64) -> Vec<bool> {
    let mut out = vec![false; w * h];
    for y in 0..h as i64 {
        for x in 0..w as i64 {
            if !m[y as usize * w + x as usize] {
                continue;
            }
            for yy in (y - r).max(0)..=(y + r).min(h as i64 - 1) {
                for xx in (x - r).max(0)..=(x + r).min(w as i64 - 1) {
                    out[yy as usize * w + xx as usize] = true;
                }
            }
        }
    }
    out
}

/// The field of view of `img` (see the module documentation).
pub fn field_of_view(img: &[f64], w: usize, h: usize) -> Vec<bool> {
    let mean = box_mean(img, w, h, 2);
    let p99 = percentile(&mut img.to_vec(), 0.99);
    let outside: Vec<bool> = mean.iter().map(|&m| m < FOV_FRACTION * p99).collect();
    let mut grown = dilate(&outside, w, h, FOV_MARGIN_PX);
    // The image border is an edge of the field of view too.
    for y in 0..h {
        for x in 0..w {
            let b = FOV_MARGIN_PX as usize / 2;
            if x < b || y < b || x + b >= w || y + b >= h {
                grown[y * w + x] = true;
            }
        }
    }
    grown.iter().map(|&g| !g).collect()
}

/// Distance from each vessel pixel to the nearest non-vessel pixel (0 outside), pixels, up to
/// [`MAX_DISTANCE_PX`].
fn distance_map(m: &[bool], w: usize, h: usize) -> Vec<f64> {
    let mut d = vec![0.0; w * h];
    for y in 0..h as i64 {
        for x in 0..w as i64 {
            if !m[y as usize * w + x as usize] {
                continue;
            }
            let mut best = (MAX_DISTANCE_PX * MAX_DISTANCE_PX) as f64;
            for r in 1..=MAX_DISTANCE_PX {
                if (r * r) as f64 > best {
                    break;
                }
                for yy in y - r..=y + r {
                    for xx in x - r..=x + r {
                        if (yy - y).abs() != r && (xx - x).abs() != r {
                            continue;
                        }
                        let out = xx < 0 || yy < 0 || xx >= w as i64 || yy >= h as i64;
                        if out || !m[yy as usize * w + xx as usize] {
                            best = best.min(((xx - x).pow(2) + (yy - y).pow(2)) as f64);
                        }
                    }
                }
            }
            d[y as usize * w + x as usize] = best.sqrt();
        }
    }
    d
}

/// Measures `img` (row-major `w × h`, any intensity scale) against its vessel `mask`.
pub fn measure(img: &[f64], mask: &[bool], w: usize, h: usize) -> ImageStats {
    let fov = field_of_view(img, w, h);
    let mut inside: Vec<f64> = img
        .iter()
        .zip(&fov)
        .filter(|(_, &f)| f)
        .map(|(&v, _)| v)
        .collect();
    let p50 = percentile(&mut inside, 0.5);
    let spread = (percentile(&mut inside, 0.95) - percentile(&mut inside, 0.05)) / p50;
    let d3 = dilate(mask, w, h, 3);
    let d6 = dilate(mask, w, h, 6);
    let (mut vessel, mut ring, mut far) = (Vec::new(), Vec::new(), Vec::new());
    let local = box_mean(img, w, h, 1);
    for i in 0..w * h {
        if !fov[i] {
            continue;
        }
        if mask[i] {
            vessel.push(img[i]);
        } else if d6[i] && !d3[i] {
            ring.push(img[i]);
        }
        if !d3[i] {
            far.push(img[i] - local[i]);
        }
    }
    let b = median(&mut ring);
    let contrast = (b - median(&mut vessel)) / b;
    let m = median(&mut far);
    let mut dev: Vec<f64> = far.iter().map(|r| (r - m).abs()).collect();
    let noise = 1.4826 * median(&mut dev) / b;
    let dist = distance_map(mask, w, h);
    let mut widths = Vec::new();
    for y in 1..h.saturating_sub(1) {
        for x in 1..w.saturating_sub(1) {
            let c = dist[y * w + x];
            if c <= 0.0 || !fov[y * w + x] {
                continue;
            }
            let ridge = (-1i64..=1).all(|dy| {
                (-1i64..=1)
                    .all(|dx| dist[(y as i64 + dy) as usize * w + (x as i64 + dx) as usize] <= c)
            });
            if ridge {
                widths.push(2.0 * c - 1.0);
            }
        }
    }
    let n_fov = fov.iter().filter(|&&f| f).count().max(1);
    let n_vessel = mask.iter().zip(&fov).filter(|(&m, &f)| m && f).count();
    ImageStats {
        spread,
        contrast,
        noise,
        widths,
        vessel_fraction: n_vessel as f64 / n_fov as f64,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dark_bar_of_known_width_and_contrast() {
        let (w, h) = (64, 64);
        let mut img = vec![100.0; w * h];
        let mut mask = vec![false; w * h];
        for y in 0..h {
            for x in 30..35 {
                img[y * w + x] = 80.0;
                mask[y * w + x] = true;
            }
        }
        let s = measure(&img, &mask, w, h);
        assert!((s.contrast - 0.2).abs() < 1e-9);
        assert!(s.noise.abs() < 1e-9);
        let mut ws = s.widths.clone();
        assert_eq!(median(&mut ws), 5.0);
    }
}

//! Image formation: analytic ray-tube path lengths, Beer-Lambert attenuation, scatter, detector
//! blur, quantum and electronic noise, gain.
//!
//! Every attenuating structure (contrast-filled lumen, ribs, spine, catheter) is a chain of
//! straight tube segments. For each pixel the renderer intersects the rays from the source with
//! each nearby segment's finite cylinder in closed form and adds `mu · chord` to the pixel's line
//! integral; sub-pixel rays (a `supersample × supersample` grid per pixel) give the detector
//! element's mean transmission, so edges are anti-aliased. The ground-truth mask is the pixel
//! centre's ray: 255 where it crosses contrast.

use super::rng::Rng;
use nalgebra::{Matrix3, Vector3};
use vesselnav_core::geometry::Camera;

/// One straight tube segment of an attenuating structure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// Start of the axis, world millimetres.
    pub p0: Vector3<f64>,
    /// End of the axis, world millimetres.
    pub p1: Vector3<f64>,
    /// Radius, millimetres.
    pub radius: f64,
    /// Linear attenuation coefficient in excess of the surrounding tissue, per millimetre.
    pub mu: f64,
}

/// A segment prepared for one view: everything about it that does not depend on the ray.
struct Prepared {
    axis: Vector3<f64>,
    len: f64,
    /// Source minus `p0`, projected off the axis.
    w_perp: Vector3<f64>,
    /// Source minus `p0`, along the axis.
    w_axial: f64,
    /// `|w_perp|² − r²`.
    c: f64,
    mu: f64,
    bbox: [i64; 4],
}

/// The rays of one view: the source and the map from pixel to ray direction.
pub struct RayCaster {
    source: Vector3<f64>,
    /// `Rᵀ·K⁻¹`: pixel `(u, v, 1)` to an (unnormalised) world direction.
    m: Matrix3<f64>,
    cam: Camera,
    width: usize,
    height: usize,
}

impl RayCaster {
    /// Rays of `cam` for a `width × height` detector.
    pub fn new(cam: &Camera, width: usize, height: usize) -> Self {
        Self {
            source: cam.source().coords,
            m: cam.r().transpose() * cam.k_inv(),
            cam: *cam,
            width,
            height,
        }
    }

    /// The X-ray source, world millimetres.
    pub fn source(&self) -> Vector3<f64> {
        self.source
    }

    /// Unit world direction of the ray through pixel `(u, v)`.
    pub fn direction(&self, u: f64, v: f64) -> Vector3<f64> {
        (self.m * Vector3::new(u, v, 1.0)).normalize()
    }

    fn prepare(&self, s: &Segment) -> Option<Prepared> {
        let a = s.p1 - s.p0;
        let len = a.norm();
        if !(len > 0.0) || !(s.radius > 0.0) {
            return None;
        }
        let axis = a / len;
        let w = self.source - s.p0;
        let w_axial = w.dot(&axis);
        let w_perp = w - axis * w_axial;
        let c = w_perp.norm_squared() - s.radius * s.radius;
        // Footprint: both ends projected, grown by the projected radius and a pixel of margin.
        let mut bbox = [i64::MAX, i64::MAX, i64::MIN, i64::MIN];
        let k = self.cam.k();
        for p in [s.p0, s.p1] {
            let q = self.cam.to_camera(&p.into());
            if !(q.z > s.radius) {
                return None;
            }
            let (u, v) = (
                k[(0, 0)] * q.x / q.z + k[(0, 2)],
                k[(1, 1)] * q.y / q.z + k[(1, 2)],
            );
            let rp = k[(0, 0)].max(k[(1, 1)]) * s.radius / (q.z - s.radius) + 1.5;
            bbox[0] = bbox[0].min((u - rp).floor() as i64);
            bbox[1] = bbox[1].min((v - rp).floor() as i64);
            bbox[2] = bbox[2].max((u + rp).ceil() as i64);
            bbox[3] = bbox[3].max((v + rp).ceil() as i64);
        }
        bbox[0] = bbox[0].max(0);
        bbox[1] = bbox[1].max(0);
        bbox[2] = bbox[2].min(self.width as i64 - 1);
        bbox[3] = bbox[3].min(self.height as i64 - 1);
        if bbox[0] > bbox[2] || bbox[1] > bbox[3] {
            return None;
        }
        Some(Prepared {
            axis,
            len,
            w_perp,
            w_axial,
            c,
            mu: s.mu,
            bbox,
        })
    }

    /// Adds `mu · path length` of every segment to `line_integral` (row-major, one value per
    /// pixel, the mean over `supersample²` rays per pixel), and sets `mask` where the pixel
    /// centre's ray crosses a segment. Visits at most `segments · footprint · (supersample² + 1)`
    /// rays, where the footprint is the segment's projected bounding box.
    pub fn accumulate(
        &self,
        segments: &[Segment],
        supersample: usize,
        line_integral: &mut [f32],
        mut mask: Option<&mut [bool]>,
    ) {
        let ss = supersample.max(1);
        let inv = 1.0 / (ss * ss) as f64;
        let offsets: Vec<f64> = (0..ss)
            .map(|i| (i as f64 + 0.5) / ss as f64 - 0.5)
            .collect();
        for s in segments {
            let Some(p) = self.prepare(s) else { continue };
            for v in p.bbox[1]..=p.bbox[3] {
                for u in p.bbox[0]..=p.bbox[2] {
                    let (uf, vf) = (u as f64, v as f64);
                    let idx = v as usize * self.width + u as usize;
                    let centre = chord(&p, &self.direction(uf, vf));
                    if let Some(m) = mask.as_deref_mut() {
                        if centre > 0.0 {
                            m[idx] = true;
                        }
                    }
                    let mut sum = 0.0;
                    if ss == 1 {
                        sum = centre;
                    } else {
                        for dv in &offsets {
                            for du in &offsets {
                                sum += chord(&p, &self.direction(uf + du, vf + dv));
                            }
                        }
                        sum *= inv;
                    }
                    line_integral[idx] += (p.mu * sum) as f32;
                }
            }
        }
    }
}

/// Length of the ray `source + s·d` (unit `d`) inside the finite cylinder, millimetres.
fn chord(p: &Prepared, d: &Vector3<f64>) -> f64 {
    let da = d.dot(&p.axis);
    let a = 1.0 - da * da;
    let (lo, hi) = if a < 1e-12 {
        // Ray along the axis: inside the tube or not at all.
        if p.c >= 0.0 {
            return 0.0;
        }
        (f64::NEG_INFINITY, f64::INFINITY)
    } else {
        let b = d.dot(&p.w_perp);
        let disc = b * b - a * p.c;
        if disc <= 0.0 {
            return 0.0;
        }
        let r = disc.sqrt();
        ((-b - r) / a, (-b + r) / a)
    };
    // Between the two end planes: 0 <= w_axial + s·da <= len.
    let (sa, sb) = if da.abs() < 1e-12 {
        if p.w_axial < 0.0 || p.w_axial > p.len {
            return 0.0;
        }
        (f64::NEG_INFINITY, f64::INFINITY)
    } else {
        let s0 = -p.w_axial / da;
        let s1 = (p.len - p.w_axial) / da;
        (s0.min(s1), s0.max(s1))
    };
    (hi.min(sb) - lo.max(sa)).max(0.0)
}

/// Parameters of the detector chain.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DetectorParams {
    /// Mean photons per pixel of an unattenuated ray at 256 × 256 (scaled by the pixel area at
    /// other sizes; default 6000).
    pub photons_per_px: f64,
    /// Scatter-to-primary ratio (default 0.25, cardiac imaging with an anti-scatter grid).
    pub scatter_fraction: f64,
    /// Width of the scatter kernel, millimetres at the detector (default 40).
    pub scatter_sigma_mm: f64,
    /// Detector point-spread function (Gaussian) sigma, millimetres at the detector (default 0.5).
    pub blur_sigma_mm: f64,
    /// Electronic noise, standard deviation in photon units (default 3).
    pub electronic_noise: f64,
    /// Output digital number per detected photon, before the per-view gain (chosen so the
    /// brightest pixels stay well below 65535).
    pub dn_per_photon: f64,
    /// Dark offset added to every pixel, digital numbers (default 1000).
    pub dark_offset: f64,
    /// Range of the per-view gain factor (default 0.8-1.2).
    pub gain_range: [f64; 2],
}

impl Default for DetectorParams {
    fn default() -> Self {
        Self {
            photons_per_px: 6000.0,
            scatter_fraction: 0.25,
            scatter_sigma_mm: 40.0,
            blur_sigma_mm: 0.5,
            electronic_noise: 3.0,
            dn_per_photon: 8.0,
            dark_offset: 1000.0,
            gain_range: [0.8, 1.2],
        }
    }
}

/// Separable Gaussian blur of a row-major `w × h` image, edges clamped. `sigma` in pixels; a
/// no-op below 0.05.
pub fn gaussian_blur(img: &mut [f64], w: usize, h: usize, sigma: f64) {
    if !(sigma >= 0.05) || w == 0 || h == 0 {
        return;
    }
    let r = (3.0 * sigma).ceil() as i64;
    let kernel: Vec<f64> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let norm: f64 = kernel.iter().sum();
    let kernel: Vec<f64> = kernel.iter().map(|k| k / norm).collect();
    let mut tmp = vec![0.0; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut s = 0.0;
            for (j, k) in kernel.iter().enumerate() {
                let xx = (x as i64 + j as i64 - r).clamp(0, w as i64 - 1) as usize;
                s += k * img[y * w + xx];
            }
            tmp[y * w + x] = s;
        }
    }
    for y in 0..h {
        for x in 0..w {
            let mut s = 0.0;
            for (j, k) in kernel.iter().enumerate() {
                let yy = (y as i64 + j as i64 - r).clamp(0, h as i64 - 1) as usize;
                s += k * tmp[yy * w + x];
            }
            img[y * w + x] = s;
        }
    }
}

/// A wide low-pass of `img` (scatter): block means over `block × block` pixels, blurred by
/// `sigma_px / block` blocks, bilinearly upsampled. Costs about `w·h` plus the small blur.
pub fn lowpass(img: &[f64], w: usize, h: usize, sigma_px: f64, block: usize) -> Vec<f64> {
    let b = block.max(1);
    let (bw, bh) = (w.div_ceil(b), h.div_ceil(b));
    let mut small = vec![0.0; bw * bh];
    let mut count = vec![0.0f64; bw * bh];
    for y in 0..h {
        for x in 0..w {
            let i = (y / b) * bw + x / b;
            small[i] += img[y * w + x];
            count[i] += 1.0;
        }
    }
    for (s, c) in small.iter_mut().zip(&count) {
        *s /= c.max(1.0);
    }
    gaussian_blur(&mut small, bw, bh, sigma_px / b as f64);
    let mut out = vec![0.0; w * h];
    for y in 0..h {
        let fy = ((y as f64 + 0.5) / b as f64 - 0.5).clamp(0.0, (bh - 1) as f64);
        let (y0, ty) = (fy.floor() as usize, fy - fy.floor());
        let y1 = (y0 + 1).min(bh - 1);
        for x in 0..w {
            let fx = ((x as f64 + 0.5) / b as f64 - 0.5).clamp(0.0, (bw - 1) as f64);
            let (x0, tx) = (fx.floor() as usize, fx - fx.floor());
            let x1 = (x0 + 1).min(bw - 1);
            let top = small[y0 * bw + x0] * (1.0 - tx) + small[y0 * bw + x1] * tx;
            let bot = small[y1 * bw + x0] * (1.0 - tx) + small[y1 * bw + x1] * tx;
            out[y * w + x] = top * (1.0 - ty) + bot * ty;
        }
    }
    out
}

/// What differs between exposures of the same detector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Exposure {
    /// Detector pixel pitch, millimetres.
    pub pitch_mm: f64,
    /// Pixel area relative to a 256 × 256 detector of the same side (fewer photons per smaller
    /// pixel).
    pub size_scale: f64,
    /// The view's gain factor (including any drift).
    pub gain: f64,
}

/// Turns a line-integral image (total `mu · length` per pixel, dimensionless) into a 16-bit raw
/// frame: Beer-Lambert primary, scatter, Poisson quanta, detector blur, electronic noise, gain
/// and dark offset.
pub fn expose(
    line_integral: &[f32],
    (w, h): (usize, usize),
    p: &DetectorParams,
    x: &Exposure,
    rng: &mut Rng,
) -> Vec<u16> {
    let (pitch_mm, size_scale, gain) = (x.pitch_mm, x.size_scale, x.gain);
    let primary: Vec<f64> = line_integral.iter().map(|&l| (-(l as f64)).exp()).collect();
    let scatter = lowpass(&primary, w, h, p.scatter_sigma_mm / pitch_mm, 8);
    let i0 = p.photons_per_px * size_scale;
    let mut counts: Vec<f64> = primary
        .iter()
        .zip(&scatter)
        .map(|(pr, sc)| rng.poisson(i0 * (pr + p.scatter_fraction * sc)))
        .collect();
    // The scintillator spreads each absorbed quantum's light: signal and quantum noise are both
    // blurred, so the noise is correlated over the PSF as in a real flat panel.
    gaussian_blur(&mut counts, w, h, p.blur_sigma_mm / pitch_mm);
    counts
        .iter()
        .map(|c| {
            let e = c + p.electronic_noise * rng.normal();
            let dn = p.dark_offset + gain * p.dn_per_photon * e / size_scale;
            dn.round().clamp(0.0, 65535.0) as u16
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::phantom::carm::CArmParams;

    #[test]
    fn chord_through_a_tube_across_the_beam_is_its_diameter() {
        let arm = CArmParams::default().build(256).unwrap();
        let cam = &arm.cameras[0];
        let rc = RayCaster::new(cam, 256, 256);
        // A tube along world x through the isocentre, radius 2 mm, perpendicular to view A's rays.
        let s = Segment {
            p0: Vector3::new(-20.0, 0.0, 0.0),
            p1: Vector3::new(20.0, 0.0, 0.0),
            radius: 2.0,
            mu: 1.0,
        };
        let p = rc.prepare(&s).unwrap();
        let q = cam.project(&nalgebra::Point3::origin()).unwrap();
        let d = rc.direction(q.x, q.y);
        assert!((chord(&p, &d) - 4.0).abs() < 1e-9);
        let mut li = vec![0.0f32; 256 * 256];
        let mut mask = vec![false; 256 * 256];
        rc.accumulate(&[s], 4, &mut li, Some(&mut mask));
        // Projected width: 4 mm × magnification 4/3 / 0.547 mm pitch ≈ 9.8 px per column.
        let col = q.x.round() as usize;
        let n = (0..256).filter(|&v| mask[v * 256 + col]).count();
        assert!((9..=11).contains(&n), "{n}");
        // Anti-aliased profile integrates to the tube's cross-section area (π r²) over the
        // column, in pixels at the isocentre.
        let mm_per_px = CArmParams::default().mm_per_px_at_iso(256);
        let area: f64 = (0..256).map(|v| li[v * 256 + col] as f64).sum::<f64>() * mm_per_px;
        assert!((area - std::f64::consts::PI * 4.0).abs() < 0.3, "{area}");
    }

    #[test]
    fn blur_keeps_the_mean() {
        let mut img: Vec<f64> = (0..64 * 64).map(|i| (i % 7) as f64).collect();
        let m0: f64 = img.iter().sum::<f64>();
        gaussian_blur(&mut img, 64, 64, 1.5);
        let m1: f64 = img.iter().sum::<f64>();
        assert!((m0 - m1).abs() / m0 < 0.01);
    }
}

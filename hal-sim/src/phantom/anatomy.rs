//! The anatomy around the vessels: a low-frequency body field per view, and 3D tubular
//! distractors seen consistently by both views (ribs, spine, a contrast-filled catheter).

use super::rng::Rng;
use super::xray::{RayCaster, Segment};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Parameters of the anatomical background.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AnatomyParams {
    /// Mean line integral of the body (soft tissue), dimensionless (default 2.6: about 13 cm of
    /// water-equivalent tissue at 70 keV).
    pub body_attenuation: f64,
    /// Peak amplitude of the low-frequency tissue blobs, line-integral units (default 0.65).
    pub blob_amplitude: f64,
    /// Number of tissue blobs per view (default 7).
    pub blob_count: usize,
    /// Amplitudes of the mottled texture (lung markings, overlapping tissue) at cell sizes of
    /// 1/8, 1/16 and 1/32 of the field, line-integral units (default 0.08, 0.05, 0.03).
    pub texture: [f64; 3],
    /// Excess attenuation of the heart (blood and muscle) over the lungs around it, per
    /// millimetre; 0 turns the heart shadow off (default 0.004).
    pub heart_mu: f64,
    /// The heart shadow's size relative to the surface the coronaries lie on (default 1.25:
    /// pericardial fat and the far wall extend beyond the epicardial arteries).
    pub heart_scale: f64,
    /// Amplitude of the linear gradient across the field, line-integral units (default 0.25).
    pub gradient: f64,
    /// Extra attenuation below the diaphragm dome (liver), line-integral units; 0 turns it off
    /// (default 0.45).
    pub diaphragm: f64,
    /// Number of rib pairs; 0 turns ribs off (default 9).
    pub rib_pairs: usize,
    /// Rib radius, millimetres (default 5).
    pub rib_radius_mm: f64,
    /// Excess attenuation of rib bone over soft tissue, per millimetre (default 0.006: ribs are
    /// thin cortical shells, faint behind the heart).
    pub rib_mu: f64,
    /// Spine: radius in millimetres, 0 turns it off (default 20).
    pub spine_radius_mm: f64,
    /// Excess attenuation of the vertebrae, per millimetre (default 0.004).
    pub spine_mu: f64,
    /// Catheter radius, millimetres; 0 turns it off (default 0.9: a 6 F guiding catheter with
    /// its wall).
    pub catheter_radius_mm: f64,
    /// Catheter attenuation as a multiple of the contrast's (default 0.9: contrast-filled lumen
    /// inside a thin wall).
    pub catheter_mu_factor: f64,
}

impl Default for AnatomyParams {
    fn default() -> Self {
        Self {
            body_attenuation: 2.6,
            blob_amplitude: 0.65,
            blob_count: 7,
            texture: [0.08, 0.05, 0.03],
            heart_mu: 0.004,
            heart_scale: 1.25,
            gradient: 0.25,
            diaphragm: 0.45,
            rib_pairs: 9,
            rib_radius_mm: 5.0,
            rib_mu: 0.006,
            spine_radius_mm: 20.0,
            spine_mu: 0.004,
            catheter_radius_mm: 0.9,
            catheter_mu_factor: 0.9,
        }
    }
}

impl AnatomyParams {
    /// A water tank around a tube phantom: a flat field with a mild gradient, nothing else.
    pub fn tank() -> Self {
        Self {
            body_attenuation: 2.0,
            blob_amplitude: 0.08,
            blob_count: 3,
            texture: [0.01, 0.0, 0.0],
            heart_mu: 0.0,
            gradient: 0.1,
            diaphragm: 0.0,
            rib_pairs: 0,
            spine_radius_mm: 0.0,
            catheter_radius_mm: 0.0,
            ..Self::default()
        }
    }

    /// A small animal: thinner body, no catheter, faint small ribs.
    pub fn small_animal() -> Self {
        Self {
            body_attenuation: 1.2,
            blob_amplitude: 0.2,
            diaphragm: 0.2,
            heart_mu: 0.003,
            rib_pairs: 0,
            spine_radius_mm: 6.0,
            catheter_radius_mm: 0.0,
            ..Self::default()
        }
    }
}

/// The per-view low-frequency line-integral field, row-major `w × h`.
pub fn body_field(rng: &mut Rng, w: usize, h: usize, p: &AnatomyParams) -> Vec<f32> {
    struct Blob {
        cx: f64,
        cy: f64,
        sx: f64,
        sy: f64,
        a: f64,
    }
    let blobs: Vec<Blob> = (0..p.blob_count)
        .map(|_| Blob {
            cx: rng.range(-0.2, 1.2),
            cy: rng.range(-0.2, 1.2),
            sx: rng.range(0.12, 0.4),
            sy: rng.range(0.12, 0.4),
            a: p.blob_amplitude * rng.range(-1.0, 1.0),
        })
        .collect();
    let g_angle = rng.range(0.0, std::f64::consts::TAU);
    let (gx, gy) = (g_angle.cos() * p.gradient, g_angle.sin() * p.gradient);
    // Diaphragm dome: a parabola low in the field, a soft step of about 4 % of the field.
    let dome_x = rng.range(0.3, 0.7);
    let dome_y = rng.range(0.7, 0.95);
    let dome_k = rng.range(0.5, 1.2);
    let mut out = vec![0.0f32; w * h];
    for (amp, div) in p.texture.iter().zip([8usize, 16, 32]) {
        if *amp > 0.0 {
            value_noise(rng, (w, h), (w / div).max(2), *amp, &mut out);
        }
    }
    for y in 0..h {
        let fy = y as f64 / h.max(1) as f64;
        for x in 0..w {
            let fx = x as f64 / w.max(1) as f64;
            let mut l = p.body_attenuation + gx * (fx - 0.5) + gy * (fy - 0.5);
            for b in &blobs {
                let dx = (fx - b.cx) / b.sx;
                let dy = (fy - b.cy) / b.sy;
                l += b.a * (-0.5 * (dx * dx + dy * dy)).exp();
            }
            if p.diaphragm > 0.0 {
                let edge = dome_y + dome_k * (fx - dome_x) * (fx - dome_x);
                l += p.diaphragm / (1.0 + (-(fy - edge) / 0.04).exp());
            }
            out[y * w + x] += l as f32;
        }
    }
    out
}

/// Adds smooth random texture: uniform values in `[-amp, amp]` on a grid of `cell`-pixel cells,
/// interpolated with a smoothstep.
fn value_noise(rng: &mut Rng, (w, h): (usize, usize), cell: usize, amp: f64, out: &mut [f32]) {
    let (gw, gh) = (w / cell + 2, h / cell + 2);
    let grid: Vec<f64> = (0..gw * gh).map(|_| rng.range(-amp, amp)).collect();
    let smooth = |t: f64| t * t * (3.0 - 2.0 * t);
    for y in 0..h {
        let fy = y as f64 / cell as f64;
        let (y0, ty) = (fy.floor() as usize, smooth(fy.fract()));
        for x in 0..w {
            let fx = x as f64 / cell as f64;
            let (x0, tx) = (fx.floor() as usize, smooth(fx.fract()));
            let g = |xx: usize, yy: usize| grid[yy * gw + xx];
            let top = g(x0, y0) * (1.0 - tx) + g(x0 + 1, y0) * tx;
            let bot = g(x0, y0 + 1) * (1.0 - tx) + g(x0 + 1, y0 + 1) * tx;
            out[y * w + x] += (top * (1.0 - ty) + bot * ty) as f32;
        }
    }
}

/// Adds `mu ×` the chord of every pixel centre's ray through the axis-aligned ellipsoid
/// (`centre`, `semi` axes, millimetres) to `li`.
pub fn add_ellipsoid(
    rc: &RayCaster,
    (w, h): (usize, usize),
    centre: Vector3<f64>,
    semi: Vector3<f64>,
    mu: f64,
    li: &mut [f32],
) {
    let o = (rc.source() - centre).component_div(&semi);
    for y in 0..h {
        for x in 0..w {
            let d = rc.direction(x as f64, y as f64).component_div(&semi);
            let a = d.norm_squared();
            let b = o.dot(&d);
            let disc = b * b - a * (o.norm_squared() - 1.0);
            if disc > 0.0 {
                li[y * w + x] += (mu * 2.0 * disc.sqrt() / a) as f32;
            }
        }
    }
}

fn polyline(points: &[Vector3<f64>], radius: f64, mu: f64, out: &mut Vec<Segment>) {
    for w in points.windows(2) {
        out.push(Segment {
            p0: w[0],
            p1: w[1],
            radius,
            mu,
        });
    }
}

/// Catmull-Rom spline through `ctrl`, about `step` millimetres between samples.
fn spline(ctrl: &[Vector3<f64>], step: f64) -> Vec<Vector3<f64>> {
    let mut out = Vec::new();
    if ctrl.len() < 2 {
        return ctrl.to_vec();
    }
    for i in 0..ctrl.len() - 1 {
        let p0 = ctrl[i.saturating_sub(1)];
        let (p1, p2) = (ctrl[i], ctrl[i + 1]);
        let p3 = ctrl[(i + 2).min(ctrl.len() - 1)];
        let n = ((p2 - p1).norm() / step).ceil().max(1.0) as usize;
        for k in 0..n {
            let t = k as f64 / n as f64;
            let (t2, t3) = (t * t, t * t * t);
            out.push(
                0.5 * ((2.0 * p1)
                    + (p2 - p0) * t
                    + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * t2
                    + (3.0 * p1 - p0 - 3.0 * p2 + p3) * t3),
            );
        }
    }
    out.push(ctrl[ctrl.len() - 1]);
    out
}

/// The 3D distractors: bones (wide, drawn without supersampling) and the catheter.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Distractors {
    /// Ribs and spine.
    pub bones: Vec<Segment>,
    /// The contrast-filled guiding catheter.
    pub catheter: Vec<Segment>,
}

/// Ribs, spine and a catheter around a tree centred near the origin. `root` is where the tree's
/// first branch starts (the catheter's tip engages it); `contrast_mu` the contrast's attenuation.
pub fn distractors(
    rng: &mut Rng,
    root: Vector3<f64>,
    contrast_mu: f64,
    p: &AnatomyParams,
) -> Distractors {
    let mut segs = Vec::new();
    // The heart sits anterior and to the left in the chest: the chest's centre is behind and to
    // the right of the isocentre.
    let (cx, cz) = (rng.range(-25.0, -5.0), rng.range(-50.0, -30.0));
    let (ax, az) = (rng.range(130.0, 150.0), rng.range(90.0, 110.0));
    let spacing = 26.0;
    let y_top = rng.range(60.0, 90.0);
    for k in 0..p.rib_pairs {
        let y0 = y_top - spacing * k as f64;
        for side in [-1.0, 1.0] {
            // From beside the spine (posterior) round the side to the front, dropping anteriorly.
            let pts: Vec<Vector3<f64>> = (0..=60)
                .map(|i| {
                    let th = -std::f64::consts::FRAC_PI_2 + side * (0.1 + 2.3 * i as f64 / 60.0);
                    let drop = 35.0 * (1.0 + th.sin()) / 2.0;
                    Vector3::new(cx + ax * th.cos(), y0 - drop, cz + az * th.sin())
                })
                .collect();
            polyline(&pts, p.rib_radius_mm, p.rib_mu, &mut segs);
        }
    }
    if p.spine_radius_mm > 0.0 {
        let z = cz - az + p.spine_radius_mm * 1.5;
        let pts: Vec<Vector3<f64>> = (0..=40)
            .map(|i| Vector3::new(cx, -250.0 + 12.5 * i as f64, z))
            .collect();
        // Two nested columns: vertebral bodies are denser at the centre than at the edges.
        polyline(&pts, p.spine_radius_mm, p.spine_mu / 2.0, &mut segs);
        polyline(&pts, 0.7 * p.spine_radius_mm, p.spine_mu / 2.0, &mut segs);
    }
    let mut catheter = Vec::new();
    if p.catheter_radius_mm > 0.0 {
        // Up the ascending aorta from the ostium, over the arch, down the descending aorta.
        let out = Vector3::new(root.x, 0.0, root.z).normalize() * 15.0;
        let ctrl = [
            root,
            root + out + Vector3::new(0.0, 15.0, 0.0),
            Vector3::new(cx + 20.0, root.y + 60.0, cz + 30.0),
            Vector3::new(cx + 40.0, root.y + 85.0, cz - 10.0),
            Vector3::new(cx + 45.0, root.y + 40.0, cz - 45.0),
            Vector3::new(cx + 45.0, -300.0, cz - 50.0),
        ];
        let pts = spline(&ctrl, 1.0);
        polyline(
            &pts,
            p.catheter_radius_mm,
            contrast_mu * p.catheter_mu_factor,
            &mut catheter,
        );
    }
    Distractors {
        bones: segs,
        catheter,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spline_passes_through_its_control_points() {
        let c = [
            Vector3::zeros(),
            Vector3::new(10.0, 0.0, 0.0),
            Vector3::new(10.0, 10.0, 0.0),
        ];
        let s = spline(&c, 1.0);
        for q in c {
            assert!(s.iter().any(|p| (p - q).norm() < 1e-9));
        }
        assert!(s.windows(2).all(|w| (w[1] - w[0]).norm() < 1.6));
    }
}

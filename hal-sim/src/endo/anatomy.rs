//! The anatomy of a simulated partial-nephrectomy scene and the rays that see it.
//!
//! Everything lives in the pre-operative (CT) frame, millimetres: the kidney is an ellipsoid
//! centred at the origin, the tumour a sphere set into its front surface, the renal artery and
//! vein are tubes (chains of capsules) leaving the hilum, and perirenal fat is a thicker chain
//! of capsules around them, so the vessels are hidden. Behind all of it lies other tissue (a
//! plane). The camera sees the CT frame through the true pose `x_cam = R·X + t` plus breathing,
//! a translation that varies in time. Rays are intersected analytically, so the labels are the
//! exact projections of the same shapes that the pre-operative models mesh.

use crate::phantom::rng::Rng;

/// A 3-vector of `f32`.
pub type V3 = [f32; 3];

/// Label values of the ground truth (DESIGN.md): background, kidney, tumour, artery, vein.
pub mod label {
    /// Background (anything that is none of the structures).
    pub const BACKGROUND: u8 = 0;
    /// Kidney.
    pub const KIDNEY: u8 = 1;
    /// Tumour.
    pub const TUMOUR: u8 = 2;
    /// Artery.
    pub const ARTERY: u8 = 3;
    /// Vein.
    pub const VEIN: u8 = 4;
    /// Surface classes beyond the labels: perirenal fat (seen, never labelled).
    pub const FAT: u8 = 5;
    /// Surface class of the surgical tool.
    pub const TOOL: u8 = 6;
}

#[inline]
pub(crate) fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
pub(crate) fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline]
pub(crate) fn scale(a: V3, s: f32) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
#[inline]
pub(crate) fn dot(a: V3, b: V3) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
pub(crate) fn norm(a: V3) -> V3 {
    let l = dot(a, a).sqrt().max(1e-12);
    scale(a, 1.0 / l)
}

/// A segment with a radius: the points within `r` of segment `a`–`b`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capsule {
    /// First end, mm.
    pub a: V3,
    /// Second end, mm.
    pub b: V3,
    /// Radius, mm.
    pub r: f32,
}

impl Capsule {
    /// Nearest ray parameter `s > 0` where `o + s·d` (`d` unit) enters the capsule.
    pub fn hit(&self, o: V3, d: V3) -> Option<f32> {
        let ba = sub(self.b, self.a);
        let oa = sub(o, self.a);
        let baba = dot(ba, ba);
        let bard = dot(ba, d);
        let baoa = dot(ba, oa);
        let rdoa = dot(d, oa);
        let oaoa = dot(oa, oa);
        let a = baba - bard * bard;
        let b = baba * rdoa - baoa * bard;
        let c = baba * oaoa - baoa * baoa - self.r * self.r * baba;
        let h = b * b - a * c;
        if h < 0.0 {
            return None;
        }
        let s = (-b - h.sqrt()) / a;
        let y = baoa + s * bard;
        if y > 0.0 && y < baba && s > 0.0 {
            return Some(s);
        }
        // The caps.
        let oc = if y <= 0.0 { oa } else { sub(o, self.b) };
        let b = dot(d, oc);
        let c = dot(oc, oc) - self.r * self.r;
        let h = b * b - c;
        if h > 0.0 {
            let s = -b - h.sqrt();
            if s > 0.0 {
                return Some(s);
            }
        }
        None
    }

    /// Closest point of the axis to `p`.
    pub fn closest(&self, p: V3) -> V3 {
        let ba = sub(self.b, self.a);
        let t = (dot(sub(p, self.a), ba) / dot(ba, ba).max(1e-12)).clamp(0.0, 1.0);
        add(self.a, scale(ba, t))
    }
}

/// A vessel: its centreline (mm, CT frame), lumen radius and pulsation.
#[derive(Debug, Clone, PartialEq)]
pub struct Vessel {
    /// [`label::ARTERY`] or [`label::VEIN`].
    pub label: u8,
    /// Centreline points, mm.
    pub points: Vec<V3>,
    /// Lumen radius, mm.
    pub radius: f32,
    /// Peak sideways displacement of the fat surface above it, pixels.
    pub amp_px: f32,
    /// Phase lag of its pulse behind the heart, radians.
    pub lag: f32,
}

impl Vessel {
    /// The tube as capsules.
    pub fn capsules(&self) -> impl Iterator<Item = Capsule> + '_ {
        self.points.windows(2).map(|w| Capsule {
            a: w[0],
            b: w[1],
            r: self.radius,
        })
    }
}

/// What a ray hits first (the visible surface).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Surface class: [`label::BACKGROUND`], `KIDNEY`, `TUMOUR` or `FAT`.
    pub class: u8,
    /// Ray parameter (distance along the unit ray), mm.
    pub s: f32,
    /// Point, CT frame, mm.
    pub p: V3,
    /// Outward unit normal, CT frame.
    pub n: V3,
}

/// The anatomy of one scene (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Anatomy {
    /// Kidney semi-axes along CT x, y, z, mm (centred at the origin).
    pub kidney_axes: V3,
    /// Tumour centre, mm.
    pub tumour_centre: V3,
    /// Tumour radius, mm.
    pub tumour_radius: f32,
    /// Renal artery and vein.
    pub vessels: Vec<Vessel>,
    /// Perirenal fat around the vessels.
    pub fat: Vec<Capsule>,
    /// CT z of the tissue behind the kidney, mm.
    pub back_z: f32,
    /// True rotation CT → camera (row-major).
    pub rot: [[f32; 3]; 3],
    /// True translation CT → camera at rest (no breathing), mm.
    pub trans: V3,
    /// Heart rate, Hz.
    pub heart_hz: f32,
    /// Breathing rate, Hz.
    pub breath_hz: f32,
    /// Breathing excursion (peak), camera frame, mm.
    pub breath_mm: V3,
}

/// Rotation about x then y then z by the given angles, radians.
pub fn rotation(ax: f32, ay: f32, az: f32) -> [[f32; 3]; 3] {
    let (sx, cx) = ax.sin_cos();
    let (sy, cy) = ay.sin_cos();
    let (sz, cz) = az.sin_cos();
    let rx = [[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]];
    let ry = [[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]];
    let rz = [[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]];
    matmul(rz, matmul(ry, rx))
}

fn matmul(a: [[f32; 3]; 3], b: [[f32; 3]; 3]) -> [[f32; 3]; 3] {
    let mut m = [[0.0; 3]; 3];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    m
}

/// `R·v`.
pub fn rot_apply(r: &[[f32; 3]; 3], v: V3) -> V3 {
    [dot(r[0], v), dot(r[1], v), dot(r[2], v)]
}

/// `Rᵀ·v`.
pub fn rot_apply_t(r: &[[f32; 3]; 3], v: V3) -> V3 {
    [
        r[0][0] * v[0] + r[1][0] * v[1] + r[2][0] * v[2],
        r[0][1] * v[0] + r[1][1] * v[1] + r[2][1] * v[2],
        r[0][2] * v[0] + r[1][2] * v[1] + r[2][2] * v[2],
    ]
}

impl Anatomy {
    /// A random anatomy for `seed`; `artery_px` and `vein_px` are the peak pulsation
    /// amplitudes (pixels), `heart_bpm` the heart rate (`None`: drawn in 60–100 bpm).
    pub fn generate(seed: u64, heart_bpm: Option<f32>, artery_px: f32, vein_px: f32) -> Self {
        let mut rng = Rng::stream(seed, 0x656e_646f);
        let mut r = |lo: f64, hi: f64| rng.range(lo, hi) as f32;
        let kidney_axes = [r(28.0, 34.0), r(50.0, 58.0), r(20.0, 25.0)];
        // The tumour sits on the kidney's front surface, on the lateral side (away from the
        // hilum), a third to a half of it outside the kidney.
        let (u, v) = (r(0.15, 0.55), r(-0.45, 0.45));
        let w = -(1.0 - u * u - v * v).max(0.05).sqrt();
        let surf = [u * kidney_axes[0], v * kidney_axes[1], w * kidney_axes[2]];
        let tumour_radius = r(9.0, 13.0);
        let n = norm([
            surf[0] / (kidney_axes[0] * kidney_axes[0]),
            surf[1] / (kidney_axes[1] * kidney_axes[1]),
            surf[2] / (kidney_axes[2] * kidney_axes[2]),
        ]);
        let tumour_centre = add(surf, scale(n, r(0.0, 0.3) * tumour_radius));
        // The hilum on the medial (−x) side; artery above the vein, both heading medially
        // out of view, gently curved, at the depth of the kidney's front half.
        let hy = r(-10.0, 10.0);
        let hz = r(-8.0, -4.0);
        let bend = r(-12.0, 12.0);
        let tilt = r(-0.3, 0.3);
        let gap = r(10.0, 13.0);
        let axis = |k: usize, off: f32| -> V3 {
            let s = k as f32 / 5.0;
            let x = -kidney_axes[0] + 6.0 - 95.0 * s;
            [x, hy + off + tilt * (x + kidney_axes[0]) + bend * s * s, hz]
        };
        let heart_hz = heart_bpm.unwrap_or_else(|| r(60.0, 100.0)) / 60.0;
        let artery = Vessel {
            label: label::ARTERY,
            points: (0..6).map(|k| axis(k, -0.5 * gap)).collect(),
            radius: r(2.5, 3.5),
            amp_px: artery_px,
            lag: 0.0,
        };
        let vein = Vessel {
            label: label::VEIN,
            points: (0..6).map(|k| axis(k, 0.5 * gap)).collect(),
            radius: r(4.0, 5.5),
            amp_px: vein_px,
            lag: r(0.4, 0.9),
        };
        let fat_r = 0.5 * gap + vein.radius + r(4.0, 7.0);
        let fat = (0..5)
            .map(|k| Capsule {
                a: axis(k, 0.0),
                b: axis(k + 1, 0.0),
                r: fat_r * (1.0 + 0.08 * k as f32),
            })
            .collect();
        let rot = rotation(r(-0.15, 0.15), r(-0.2, 0.2), r(-0.5, 0.5));
        let trans = [r(4.0, 14.0), r(-8.0, 8.0), r(118.0, 132.0)];
        let breath_mm = [r(-0.3, 0.3), r(0.5, 1.0), r(-0.4, 0.4)];
        Self {
            kidney_axes,
            tumour_centre,
            tumour_radius,
            vessels: vec![artery, vein],
            fat,
            back_z: kidney_axes[2] * 0.1,
            rot,
            trans,
            heart_hz,
            breath_hz: r(0.2, 0.3),
            breath_mm,
        }
    }

    /// The CT → camera translation at time `t` seconds (rest pose plus breathing).
    pub fn trans_at(&self, t: f32) -> V3 {
        let b = (core::f32::consts::TAU * self.breath_hz * t).sin();
        add(self.trans, scale(self.breath_mm, b))
    }

    /// The cardiac pulse of a vessel at `t` seconds, in `[-1, 1]`: a fundamental with two
    /// harmonics (a sharp systolic rise, a dicrotic wave), normalised to unit peak.
    pub fn pulse(&self, lag: f32, t: f32) -> f32 {
        let ph = core::f32::consts::TAU * self.heart_hz * t - lag;
        let raw = |p: f32| p.sin() + 0.35 * (2.0 * p - 0.8).sin() + 0.12 * (3.0 * p - 1.6).sin();
        raw(ph) / PULSE_PEAK
    }

    fn kidney_hit(&self, o: V3, d: V3) -> Option<(f32, V3)> {
        let a = self.kidney_axes;
        let os = [o[0] / a[0], o[1] / a[1], o[2] / a[2]];
        let ds = [d[0] / a[0], d[1] / a[1], d[2] / a[2]];
        let qa = dot(ds, ds);
        let qb = dot(os, ds);
        let qc = dot(os, os) - 1.0;
        let h = qb * qb - qa * qc;
        if h < 0.0 {
            return None;
        }
        let s = (-qb - h.sqrt()) / qa;
        (s > 0.0).then(|| {
            let p = add(o, scale(d, s));
            let n = norm([
                p[0] / (a[0] * a[0]),
                p[1] / (a[1] * a[1]),
                p[2] / (a[2] * a[2]),
            ]);
            (s, n)
        })
    }

    fn tumour_hit(&self, o: V3, d: V3) -> Option<f32> {
        let oc = sub(o, self.tumour_centre);
        let b = dot(d, oc);
        let c = dot(oc, oc) - self.tumour_radius * self.tumour_radius;
        let h = b * b - c;
        (h > 0.0).then(|| -b - h.sqrt()).filter(|&s| s > 0.0)
    }

    /// The visible surface along the CT-frame ray `o + s·d` (`d` unit).
    pub fn trace(&self, o: V3, d: V3) -> Hit {
        let mut best = Hit {
            class: label::BACKGROUND,
            s: f32::INFINITY,
            p: o,
            n: [0.0, 0.0, -1.0],
        };
        if d[2] > 1e-6 {
            best.s = (self.back_z - o[2]) / d[2];
        }
        if let Some((s, n)) = self.kidney_hit(o, d) {
            if s < best.s {
                best = Hit {
                    class: label::KIDNEY,
                    s,
                    p: o,
                    n,
                };
            }
        }
        if let Some(s) = self.tumour_hit(o, d) {
            if s < best.s {
                let p = add(o, scale(d, s));
                best = Hit {
                    class: label::TUMOUR,
                    s,
                    p: o,
                    n: norm(sub(p, self.tumour_centre)),
                };
            }
        }
        for c in &self.fat {
            if let Some(s) = c.hit(o, d) {
                if s < best.s {
                    let p = add(o, scale(d, s));
                    best = Hit {
                        class: label::FAT,
                        s,
                        p: o,
                        n: norm(sub(p, c.closest(p))),
                    };
                }
            }
        }
        best.p = add(o, scale(d, best.s));
        best
    }

    /// The ground-truth label along the ray, visible or occluded alike: artery over vein over
    /// tumour over kidney over background.
    pub fn label(&self, o: V3, d: V3) -> u8 {
        for want in [label::ARTERY, label::VEIN] {
            for v in self.vessels.iter().filter(|v| v.label == want) {
                if v.capsules().any(|c| c.hit(o, d).is_some()) {
                    return want;
                }
            }
        }
        if self.tumour_hit(o, d).is_some() {
            label::TUMOUR
        } else if self.kidney_hit(o, d).is_some() {
            label::KIDNEY
        } else {
            label::BACKGROUND
        }
    }
}

/// Peak of `sin p + 0.35 sin(2p − 0.8) + 0.12 sin(3p − 1.6)` over a period (found numerically
/// once; checked by a test).
const PULSE_PEAK: f32 = 1.396_6;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pulse_has_unit_peak_and_the_heart_period() {
        let a = Anatomy::generate(3, Some(72.0), 0.3, 0.15);
        let peak = (0..10_000)
            .map(|k| a.pulse(0.0, k as f32 / 10_000.0 / a.heart_hz))
            .fold(0.0f32, f32::max);
        assert!((peak - 1.0).abs() < 2e-3, "peak {peak}");
        let (t, p) = (0.37, 1.0 / a.heart_hz);
        assert!((a.pulse(0.0, t) - a.pulse(0.0, t + p)).abs() < 1e-3);
    }

    #[test]
    fn capsule_hit_matches_its_distance() {
        let c = Capsule {
            a: [-5.0, 0.0, 10.0],
            b: [5.0, 0.0, 10.0],
            r: 2.0,
        };
        let s = c.hit([0.0, 1.0, 0.0], [0.0, 0.0, 1.0]).expect("hit");
        let p = [0.0, 1.0, s];
        let q = c.closest(p);
        assert!((dot(sub(p, q), sub(p, q)).sqrt() - 2.0).abs() < 1e-4);
        assert!(c.hit([0.0, 2.5, 0.0], [0.0, 0.0, 1.0]).is_none());
        // Through the cap.
        assert!(c.hit([6.5, 0.0, 0.0], [0.0, 0.0, 1.0]).is_some());
    }

    #[test]
    fn vessels_lie_inside_the_fat_and_the_tumour_on_the_kidney() {
        for seed in 0..20 {
            let a = Anatomy::generate(seed, None, 0.3, 0.15);
            assert!((1.0..=100.0 / 60.0 + 1e-6).contains(&a.heart_hz));
            for v in &a.vessels {
                for p in &v.points {
                    let inside = a.fat.iter().any(|c| {
                        let q = c.closest(*p);
                        dot(sub(*p, q), sub(*p, q)).sqrt() + v.radius < c.r
                    });
                    assert!(inside, "seed {seed}: vessel outside the fat");
                }
            }
            let c = a.tumour_centre;
            let k = a.kidney_axes;
            let e = (c[0] / k[0]).powi(2) + (c[1] / k[1]).powi(2) + (c[2] / k[2]).powi(2);
            assert!(e < 1.6, "seed {seed}: tumour off the kidney");
        }
    }
}

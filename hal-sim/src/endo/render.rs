//! Image formation of a simulated endoscope frame: the pinhole camera's rays through the
//! [`Anatomy`], procedural tissue albedo, a light at the camera (Lambert plus Blinn–Phong
//! highlights on wet, bumpy tissue), sub-pixel pulsation of the fat above the vessels, a tool
//! passing in front, smoke, and camera noise.
//!
//! Pulsation: a point of the fat surface at distance `d` (in the CT x–y plane) from a vessel's
//! axis shows, at time `t`, the texture of the point `amp·pulse(t)·w(d)` behind it along the
//! vessel's in-plane normal, with `w(d) = cos²(π d / 2 R)` for `d < R = radius + margin`: the
//! distending vessel lifts and pushes the fat over it, which the oblique endoscope sees as a
//! sideways shift. `amp` is set in pixels and converted through the depth of the point.

use super::anatomy::{add, dot, label, norm, rot_apply, rot_apply_t, scale, sub, Anatomy, V3};
use super::noise::{fbm, pixel_normal, ridges, value_noise};

/// Camera intrinsics of a scene: pinhole, `u = fx·x/z + cx`, `v = fy·y/z + cy`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// Frame rate, frames per second.
    pub fps: f32,
    /// Focal length along x, pixels.
    pub fx: f32,
    /// Focal length along y, pixels.
    pub fy: f32,
    /// Principal point column.
    pub cx: f32,
    /// Principal point row.
    pub cy: f32,
}

impl Intrinsics {
    /// A da Vinci-like endoscope scaled to `width × height`: 500 px focal length at 480 wide
    /// (a 51° horizontal field of view), principal point at the centre.
    pub fn endoscope(width: usize, height: usize, fps: f32) -> Self {
        let f = 500.0 * width as f32 / 480.0;
        Self {
            width,
            height,
            fps,
            fx: f,
            fy: f,
            cx: 0.5 * (width as f32 - 1.0),
            cy: 0.5 * (height as f32 - 1.0),
        }
    }

    /// Unit ray through pixel `(u, v)`, camera frame.
    #[inline]
    pub fn ray(&self, u: f32, v: f32) -> V3 {
        norm([(u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0])
    }
}

/// What happens in the clip beyond the anatomy: tool, smoke, noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Events {
    /// The tool is in view during `[tool_in_s, tool_out_s]` (enters, reaches in, leaves).
    pub tool_in_s: f32,
    /// See `tool_in_s`; no tool when not after it.
    pub tool_out_s: f32,
    /// Tool entry side: the point on the border it comes from, as a fraction of the perimeter.
    pub tool_entry: f32,
    /// Smoke rises from `smoke_s` on (none when infinite), over a second, to `smoke_alpha`.
    pub smoke_s: f32,
    /// Peak opacity of the smoke.
    pub smoke_alpha: f32,
    /// Where the smoke comes from, as fractions of width and height.
    pub smoke_at: [f32; 2],
    /// Camera noise, standard deviation in 8-bit grey levels per channel.
    pub noise_sigma: f32,
    /// Seed of the texture and the noise.
    pub seed: u32,
}

/// Colours (albedo, 8-bit units) of the tissues, chosen so that the rendered kidney and
/// background match the colour statistics of the real frames (see `tools/endo_colour_stats.py`).
mod albedo {
    pub const KIDNEY: [f32; 3] = [160.0, 108.0, 128.0];
    pub const KIDNEY_CAPILLARY: [f32; 3] = [150.0, 42.0, 55.0];
    pub const TUMOUR: [f32; 3] = [196.0, 138.0, 100.0];
    pub const TUMOUR_SPOT: [f32; 3] = [160.0, 90.0, 70.0];
    pub const FAT: [f32; 3] = [222.0, 190.0, 130.0];
    pub const FAT_STRAND: [f32; 3] = [185.0, 105.0, 80.0];
    pub const OTHER: [f32; 3] = [200.0, 112.0, 118.0];
    pub const OTHER_VESSEL: [f32; 3] = [115.0, 32.0, 40.0];
    pub const SMOKE: [f32; 3] = [206.0, 200.0, 196.0];
    pub const TOOL: [f32; 3] = [118.0, 120.0, 126.0];
}

fn mix(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

/// Albedo, bump gradient (per mm, CT x–y) and specular strength of a tissue at texture point `p`.
fn tissue(class: u8, p: V3, seed: u32) -> ([f32; 3], [f32; 2], f32) {
    let (x, y) = (p[0], p[1]);
    match class {
        label::KIDNEY => {
            let (m, _, _) = fbm(x / 9.0, y / 9.0, seed ^ 11, 2);
            let cap =
                ridges(x / 3.5, y / 3.5, seed ^ 12).max(0.6 * ridges(x / 1.6, y / 1.6, seed ^ 13));
            let (_, bx, by) = fbm(x / 1.2, y / 1.2, seed ^ 14, 2);
            let c = mix(albedo::KIDNEY, albedo::KIDNEY_CAPILLARY, 0.8 * cap);
            (
                scale(c, 0.85 + 0.3 * m),
                [bx / 1.2 * 0.35, by / 1.2 * 0.35],
                150.0,
            )
        }
        label::TUMOUR => {
            let (m, _, _) = fbm(x / 4.0, y / 4.0, seed ^ 21, 3);
            let (_, bx, by) = fbm(x / 1.5, y / 1.5, seed ^ 22, 2);
            let spot = ((m - 0.55) * 4.0).clamp(0.0, 1.0);
            let c = mix(albedo::TUMOUR, albedo::TUMOUR_SPOT, spot);
            (
                scale(c, 0.9 + 0.2 * m),
                [bx / 1.5 * 0.4, by / 1.5 * 0.4],
                130.0,
            )
        }
        label::FAT => {
            // Lobules about 1.5 mm across, strands between them.
            let (l, lx, ly) = value_noise(x / 1.4, y / 1.4, seed ^ 31);
            let (m, _, _) = fbm(x / 6.0, y / 6.0, seed ^ 32, 2);
            let strand = ridges(x / 5.0, y / 5.0, seed ^ 33);
            let c = mix(albedo::FAT, albedo::FAT_STRAND, 0.7 * strand);
            (
                scale(c, 0.78 + 0.3 * l + 0.12 * m),
                [lx / 1.4 * 0.5, ly / 1.4 * 0.5],
                110.0,
            )
        }
        _ => {
            let (m, _, _) = fbm(x / 7.0, y / 7.0, seed ^ 41, 3);
            let ves = ridges(x / 6.0, y / 6.0, seed ^ 42);
            let (_, bx, by) = fbm(x / 2.0, y / 2.0, seed ^ 43, 2);
            let c = mix(albedo::OTHER, albedo::OTHER_VESSEL, 0.8 * ves);
            (
                scale(c, 0.75 + 0.5 * m),
                [bx / 2.0 * 0.3, by / 2.0 * 0.3],
                90.0,
            )
        }
    }
}

/// Sideways displacement (CT mm) of the fat surface at `p` at time `t`, for a point at camera
/// depth `z` (see the module docs).
pub fn pulsation_at(a: &Anatomy, p: V3, z: f32, t: f32, fx: f32) -> V3 {
    let mut d = [0.0f32; 3];
    for v in &a.vessels {
        let reach = v.radius + PULSE_MARGIN_MM;
        let mut best = (f32::INFINITY, [0.0f32; 2]);
        for c in v.capsules() {
            let (ax, ay) = (c.b[0] - c.a[0], c.b[1] - c.a[1]);
            let l2 = (ax * ax + ay * ay).max(1e-9);
            let s = (((p[0] - c.a[0]) * ax + (p[1] - c.a[1]) * ay) / l2).clamp(0.0, 1.0);
            let (qx, qy) = (c.a[0] + s * ax - p[0], c.a[1] + s * ay - p[1]);
            let dist = (qx * qx + qy * qy).sqrt();
            if dist < best.0 {
                let l = l2.sqrt();
                best = (dist, [-ay / l, ax / l]);
            }
        }
        if best.0 < reach {
            let w = (core::f32::consts::FRAC_PI_2 * best.0 / reach)
                .cos()
                .powi(2);
            let m = v.amp_px * z / fx * a.pulse(v.lag, t) * w;
            d[0] += m * best.1[0];
            d[1] += m * best.1[1];
        }
    }
    d
}

/// How far beyond a vessel's lumen the fat over it moves, mm.
pub const PULSE_MARGIN_MM: f32 = 2.5;

/// The tool's shaft in image coordinates at time `t`: entry point, tip, radius (pixels).
pub fn tool_at(ev: &Events, k: &Intrinsics, t: f32) -> Option<([f32; 2], [f32; 2], f32)> {
    if !(ev.tool_out_s > ev.tool_in_s) || t < ev.tool_in_s || t > ev.tool_out_s {
        return None;
    }
    let (w, h) = (k.width as f32, k.height as f32);
    // Entry on the bottom or the right border, outside the frame.
    let f = ev.tool_entry.clamp(0.0, 1.0);
    let entry = if f < 0.5 {
        [w * (0.1 + 1.6 * f), h + 0.1 * h]
    } else {
        [w + 0.1 * w, h * (1.8 * (f - 0.5) + 0.05)]
    };
    let target = [0.45 * w, 0.4 * h];
    let reach = ((t - ev.tool_in_s) / (ev.tool_out_s - ev.tool_in_s) * core::f32::consts::PI).sin();
    let tip = [
        entry[0] + (target[0] - entry[0]) * reach,
        entry[1] + (target[1] - entry[1]) * reach,
    ];
    Some((entry, tip, 0.045 * w))
}

/// One rendered frame: RGB pixels, row-major.
pub struct Frame {
    /// RGB, 8 bits per channel, row-major.
    pub rgb: Vec<[u8; 3]>,
    /// Visible surface class per pixel ([`label`]: 0, 1, 2, `FAT`, `TOOL`).
    pub surface: Vec<u8>,
}

/// Renders frame `index` (time `index / fps`) of the scene.
pub fn render(a: &Anatomy, ev: &Events, k: &Intrinsics, index: usize) -> Frame {
    let n = k.width * k.height;
    let mut rgb = vec![[0u8; 3]; n];
    let mut surface = vec![0u8; n];
    let threads = std::thread::available_parallelism()
        .map_or(1, |t| t.get())
        .min(8);
    let rows_per = k.height.div_ceil(threads);
    std::thread::scope(|sc| {
        for (band, (rgb_b, surf_b)) in rgb
            .chunks_mut(rows_per * k.width)
            .zip(surface.chunks_mut(rows_per * k.width))
            .enumerate()
        {
            sc.spawn(move || {
                for (i, (c, s)) in rgb_b.iter_mut().zip(surf_b.iter_mut()).enumerate() {
                    let p = band * rows_per * k.width + i;
                    (*c, *s) = pixel(a, ev, k, index, p % k.width, p / k.width);
                }
            });
        }
    });
    Frame { rgb, surface }
}

fn pixel(
    a: &Anatomy,
    ev: &Events,
    k: &Intrinsics,
    index: usize,
    x: usize,
    y: usize,
) -> ([u8; 3], u8) {
    let t = index as f32 / k.fps;
    let trans = a.trans_at(t);
    let o = rot_apply_t(&a.rot, scale(trans, -1.0));
    let dc = k.ray(x as f32, y as f32);
    let d = rot_apply_t(&a.rot, dc);
    let hit = a.trace(o, d);
    let z = hit.s * dc[2];
    let mut ptex = hit.p;
    if hit.class == label::FAT {
        ptex = sub(ptex, pulsation_at(a, hit.p, z, t, k.fx));
    }
    let (alb, bump, spec) = tissue(hit.class, ptex, ev.seed);
    // Normal in the camera frame, tilted by the bump gradient.
    let n_ct = norm(sub(hit.n, [bump[0], bump[1], 0.0]));
    let n = rot_apply(&a.rot, n_ct);
    let view = scale(dc, -1.0);
    let ndv = dot(n, view).max(0.0);
    let fall = (105.0 / z.max(1.0)).powi(2).min(1.6);
    let diffuse = (0.35 + 0.65 * ndv) * fall;
    // Light at the camera: the half vector is the view direction.
    let highlight = spec * ndv.powi(60) * fall;
    let mut c = [
        alb[0] * diffuse + highlight,
        alb[1] * diffuse + highlight,
        alb[2] * diffuse + highlight,
    ];
    let mut class = hit.class;
    if let Some((tc, tcl)) = tool_pixel(ev, k, t, x as f32, y as f32) {
        c = tc;
        class = tcl;
    }
    let alpha = smoke(ev, k, t, x as f32, y as f32);
    c = mix(c, albedo::SMOKE, alpha);
    let p = (y * k.width + x) as u32;
    let mut out = [0u8; 3];
    for ch in 0..3 {
        let v = c[ch] + ev.noise_sigma * pixel_normal(ev.seed, index as u32, p, ch as u32);
        out[ch] = v.round().clamp(0.0, 255.0) as u8;
    }
    (out, class)
}

fn tool_pixel(ev: &Events, k: &Intrinsics, t: f32, x: f32, y: f32) -> Option<([f32; 3], u8)> {
    let (e, tip, r) = tool_at(ev, k, t)?;
    let (ax, ay) = (tip[0] - e[0], tip[1] - e[1]);
    let l2 = (ax * ax + ay * ay).max(1e-6);
    let s = (((x - e[0]) * ax + (y - e[1]) * ay) / l2).clamp(0.0, 1.0);
    let (qx, qy) = (e[0] + s * ax - x, e[1] + s * ay - y);
    let dist = (qx * qx + qy * qy).sqrt();
    if dist >= r {
        return None;
    }
    // A cylinder lit from the camera: brightest along its axis, with a highlight stripe.
    let across = (qx * ay - qy * ax) / l2.sqrt() / r;
    let ndv = (1.0 - across * across).max(0.0).sqrt();
    let stripe = 140.0 * (-((across - 0.3) / 0.12).powi(2)).exp();
    let l = l2.sqrt();
    let near_tip = ((s * l - (l - 2.5 * r)) / (2.5 * r)).clamp(0.0, 1.0);
    let base = mix(albedo::TOOL, [175.0, 176.0, 180.0], near_tip);
    let c = [
        base[0] * (0.3 + 0.7 * ndv) + stripe,
        base[1] * (0.3 + 0.7 * ndv) + stripe,
        base[2] * (0.3 + 0.7 * ndv) + stripe,
    ];
    Some((c, label::TOOL))
}

fn smoke(ev: &Events, k: &Intrinsics, t: f32, x: f32, y: f32) -> f32 {
    if !(t > ev.smoke_s) {
        return 0.0;
    }
    let ramp = (t - ev.smoke_s).min(1.0);
    let w = k.width as f32;
    let (sx, sy) = (ev.smoke_at[0] * w, ev.smoke_at[1] * k.height as f32);
    // A plume that drifts up and to the side, patchy.
    let (u, v) = ((x - sx) / w, (y - sy) / w);
    let env = (-(u * u + v * v) / 0.06).exp();
    let (m, _, _) = fbm(u * 6.0 + 0.25 * t, v * 6.0 + 0.4 * t, ev.seed ^ 51, 3);
    ev.smoke_alpha * ramp * env * (1.6 * m - 0.3).clamp(0.0, 1.0)
}

/// The ground truth of frame `index`: labels (visible or occluded alike) and, per pixel,
/// whether the labelled structure is the visible surface (not under fat or the tool).
pub fn ground_truth(
    a: &Anatomy,
    ev: &Events,
    k: &Intrinsics,
    index: usize,
) -> (Vec<u8>, Vec<bool>) {
    let t = index as f32 / k.fps;
    let o = rot_apply_t(&a.rot, scale(a.trans_at(t), -1.0));
    let mut labels = vec![0u8; k.width * k.height];
    let mut visible = vec![false; k.width * k.height];
    for y in 0..k.height {
        for x in 0..k.width {
            let dc = k.ray(x as f32, y as f32);
            let d = rot_apply_t(&a.rot, dc);
            let l = a.label(o, d);
            let hit = a.trace(o, d);
            let tool = tool_pixel(ev, k, t, x as f32, y as f32).is_some();
            labels[y * k.width + x] = l;
            visible[y * k.width + x] = !tool && hit.class == l;
        }
    }
    (labels, visible)
}

/// Projects a CT-frame point through the pose at time `t` into pixel coordinates.
pub fn project(a: &Anatomy, k: &Intrinsics, p: V3, t: f32) -> Option<[f32; 2]> {
    let c = add(rot_apply(&a.rot, p), a.trans_at(t));
    (c[2] > 1e-3).then(|| [k.fx * c[0] / c[2] + k.cx, k.fy * c[1] / c[2] + k.cy])
}

//! Alignment of the pre-operative models to the endoscopic views (paper B, eq. 2–4 and 9–12).
//!
//! Every structure `n` is deformed by its modes and posed (`T(P) = R(P + Ψu) + t`), projected
//! into each view `m`, rasterised, and its silhouette turned into a signed distance map `φ`
//! ([`super::raster`]). The energy is paper B's eq. 4,
//! `E = Σ_n Σ_m Σ_x c_m^n(x)·H_ε(φ_m^n(x))`, with the region term `c = 2ρ − 1`, `ρ = −ln P` as in
//! the paper or, by default, the log-odds `ln((1 − P)/P)` ([`RegionTerm`]: the paper's term is
//! zero at `P ≈ 0.61`, which shrinks silhouettes inside blurred boundaries), from the cue of the
//! structure (the caller says which probability image each structure follows, blurred per
//! level), and a smoothed Heaviside of width [`AlignParams::eps_px`]. Structures that follow one
//! cue can form one region ([`AlignView::region`]), scored on the union of their silhouettes,
//! `1 − Π(1 − H_ε(φ))`, so that none gains by covering another's pixels. Its gradient (eq. 9–12) is
//! `∂E/∂ξ = −Σ c·δ_ε(φ)·∇φ·∂x/∂ξ` over the band `|φ| < ε`, where `∂x/∂ξ` is the image
//! velocity of the model point under the pixel (the front face's barycentric point, or the
//! nearest inside pixel's face for the band outside), through eq. 12's pinhole derivative, for
//! the three rotation angles (about the kidney's centre, camera axes), the three translations and
//! every structure's mode weights (`∂P/∂u_k = R·ψ_k`, and `R_m^ext·R` in view `m`).
//!
//! The optimiser is a bounded gradient descent with step control: a normalised step in scaled
//! parameters (radians / [`AlignParams::rot_scale_rad`], mm / [`AlignParams::trans_scale_mm`],
//! weights / (σ·[`AlignParams::mode_scale_sd`])), grown after a step that lowers `E`, halved and
//! retried after one that does not (or that puts the model behind the camera or out of view);
//! mode weights are clamped to ±[`AlignParams::mode_limit_sd`]·σ. It runs coarse to fine over
//! cost maps blurred by [`AlignParams::blur_px`] (a wide basin first), at most
//! [`AlignParams::max_iterations`] steps per level, and reports whether each level converged
//! (the step fell below [`AlignParams::step_min`]) or hit the cap.

use super::models::{mat_mul, mat_vec, rotation_exp, AlignError, AlignModels, Pose};
use super::raster::{Camera, Silhouette};
use crate::config::{
    ALIGN_MAX_LEVELS, ALIGN_MAX_MODES, ALIGN_MAX_STRUCTURES, ALIGN_MAX_VERTICES, ALIGN_MAX_VIEWS,
    ALIGN_PARAMS,
};
use crate::guided::box_mean;
use crate::image::ImageF32;

/// Pose and deformation being estimated.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct AlignState {
    /// CT → reference camera.
    pub pose: Pose,
    /// Mode weights per structure (unit of each mode, mm RMS for modes from the host).
    pub weights: [[f32; ALIGN_MAX_MODES]; ALIGN_MAX_STRUCTURES],
}

impl AlignState {
    /// `pose` with every mode weight 0.
    pub fn rigid(pose: Pose) -> Self {
        Self {
            pose,
            weights: [[0.0; ALIGN_MAX_MODES]; ALIGN_MAX_STRUCTURES],
        }
    }
}

/// Parameters of [`align`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct AlignParams {
    /// Coarse-to-fine levels used (at most [`ALIGN_MAX_LEVELS`]; default 3).
    pub levels: usize,
    /// Box-blur radius of the cost maps per level, pixels of the alignment grid, applied twice
    /// (default 6, 3, 1: a basin for initial poses off by 15° and 15 mm, then detail).
    pub blur_px: [usize; ALIGN_MAX_LEVELS],
    /// Step cap per level (default 60).
    pub max_iterations: usize,
    /// Rotation per unit step, radians (default 0.02, about 1.1°).
    pub rot_scale_rad: f32,
    /// Translation per unit step, mm (default 1).
    pub trans_scale_mm: f32,
    /// Mode weight per unit step, standard deviations (default 0.5).
    pub mode_scale_sd: f32,
    /// First step, units (default 2).
    pub step0: f32,
    /// Step growth after a step that lowers the energy (default 1.5).
    pub grow: f32,
    /// Step reduction after one that does not (default 0.5).
    pub shrink: f32,
    /// Largest step, units (default 8).
    pub step_max: f32,
    /// A level has converged when the step falls below this, units (default 0.01).
    pub step_min: f32,
    /// Width of the smoothed Heaviside and Dirac, pixels (default 1.5).
    pub eps_px: f32,
    /// Probabilities are kept in `[floor, 1 − floor]` before the logarithm (default 0.01: a
    /// region term of at most 4.6 in magnitude).
    pub prob_floor: f32,
    /// The region term (default [`RegionTerm::LogOdds`]; see there for paper B's).
    pub region: RegionTerm,
    /// Mode weights are bounded by this many standard deviations (paper B: 3).
    pub mode_limit_sd: f32,
    /// Estimate the mode weights (default true); false keeps the models rigid.
    pub deform: bool,
    /// Structures (in the models' order) kept rigid even when [`Self::deform`] is on: their
    /// mode weights stay those of the initial state (default: none).
    pub rigid_structures: [bool; ALIGN_MAX_STRUCTURES],
}

impl AlignParams {
    /// The documented defaults.
    pub const fn new() -> Self {
        Self {
            levels: 3,
            blur_px: [6, 3, 1, 0],
            max_iterations: 60,
            rot_scale_rad: 0.02,
            trans_scale_mm: 1.0,
            mode_scale_sd: 0.5,
            step0: 2.0,
            grow: 1.5,
            shrink: 0.5,
            step_max: 8.0,
            step_min: 0.01,
            eps_px: 1.5,
            prob_floor: 0.01,
            region: RegionTerm::LogOdds,
            mode_limit_sd: 3.0,
            deform: true,
            rigid_structures: [false; ALIGN_MAX_STRUCTURES],
        }
    }
}

impl Default for AlignParams {
    fn default() -> Self {
        Self::new()
    }
}

/// One view to align to: its camera and, per structure (in the models' order), the probability
/// image its region term follows (`None`: the structure is not used in this view).
pub struct AlignView<'a, const W: usize, const H: usize> {
    /// The view's camera on the `W × H` grid.
    pub camera: Camera,
    /// Probability per structure.
    pub probability: [Option<&'a ImageF32<W, H>>; ALIGN_MAX_STRUCTURES],
    /// Region per structure: structures with the same number are scored as one region, the
    /// union of their silhouettes, with the region term of the first of them (for structures
    /// that follow one cue, such as artery and vein the pulsation: scored apart, each could
    /// cover the other's pixels and count them twice). [`AlignView::new`] gives each structure
    /// its own.
    pub region: [u8; ALIGN_MAX_STRUCTURES],
}

impl<'a, const W: usize, const H: usize> AlignView<'a, W, H> {
    /// A view in which every structure is scored on its own.
    pub fn new(
        camera: Camera,
        probability: [Option<&'a ImageF32<W, H>>; ALIGN_MAX_STRUCTURES],
    ) -> Self {
        let mut region = [0u8; ALIGN_MAX_STRUCTURES];
        for (i, r) in region.iter_mut().enumerate() {
            *r = i as u8;
        }
        Self {
            camera,
            probability,
            region,
        }
    }

    /// Whether structure `o` (in use in this view) shares `s`'s region.
    fn same_region(&self, s: usize, o: usize) -> bool {
        o != s && self.probability[o].is_some() && self.region[o] == self.region[s]
    }

    /// The first structure of `s`'s region: whose region term the region takes.
    fn first_of_region(&self, s: usize) -> usize {
        (0..s).find(|&o| self.same_region(s, o)).unwrap_or(s)
    }
}

/// What [`align`] reports.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct AlignReport {
    /// Energy at the end (finest level's cost maps).
    pub energy: f32,
    /// Energy of the initial state on the finest level's cost maps.
    pub initial_energy: f32,
    /// Steps taken (accepted or not), all levels.
    pub iterations: usize,
    /// Energy evaluations.
    pub evaluations: usize,
    /// Every level ended with a step below `step_min` (not at the iteration cap).
    pub converged: bool,
    /// Kidney pixels in the reference view at the end (0: lost from view).
    pub kidney_area: usize,
    /// Mean region term over the kidney's silhouette at the end (negative: the silhouette
    /// covers pixels that look like kidney).
    pub kidney_mean_cost: f32,
}

/// Scratch of [`align`]: the blurred cost maps, the structures' silhouettes, projected
/// vertices.
pub struct AlignWorkspace<const W: usize, const H: usize> {
    /// Region terms per view and structure at the current level (of a region of several
    /// structures, only its first one's: the term the region is scored with).
    pub cost: [[ImageF32<W, H>; ALIGN_MAX_STRUCTURES]; ALIGN_MAX_VIEWS],
    tmp: ImageF32<W, H>,
    tmp2: ImageF32<W, H>,
    /// The silhouette of each structure in the last view evaluated.
    pub sil: [Silhouette<W, H>; ALIGN_MAX_STRUCTURES],
    reference: [[[f32; 3]; ALIGN_MAX_VERTICES]; ALIGN_MAX_STRUCTURES],
    pix: [[[f32; 3]; ALIGN_MAX_VERTICES]; ALIGN_MAX_STRUCTURES],
}

impl<const W: usize, const H: usize> AlignWorkspace<W, H> {
    /// All zeros.
    pub const fn new() -> Self {
        Self {
            cost: [const { [const { ImageF32::filled(0.0) }; ALIGN_MAX_STRUCTURES] };
                ALIGN_MAX_VIEWS],
            tmp: ImageF32::filled(0.0),
            tmp2: ImageF32::filled(0.0),
            sil: [const { Silhouette::new() }; ALIGN_MAX_STRUCTURES],
            reference: [[[0.0; 3]; ALIGN_MAX_VERTICES]; ALIGN_MAX_STRUCTURES],
            pix: [[[0.0; 3]; ALIGN_MAX_VERTICES]; ALIGN_MAX_STRUCTURES],
        }
    }
}

impl<const W: usize, const H: usize> Default for AlignWorkspace<W, H> {
    fn default() -> Self {
        Self::new()
    }
}

#[inline]
fn heaviside(phi: f32, eps: f32) -> f32 {
    if phi >= eps {
        1.0
    } else if phi <= -eps {
        0.0
    } else {
        let a = core::f32::consts::PI * phi / eps;
        0.5 * (1.0 + phi / eps + libm::sinf(a) / core::f32::consts::PI)
    }
}

#[inline]
fn dirac(phi: f32, eps: f32) -> f32 {
    if phi.abs() >= eps {
        0.0
    } else {
        0.5 / eps * (1.0 + libm::cosf(core::f32::consts::PI * phi / eps))
    }
}

#[inline]
fn det3(r: &[[f32; 3]; 3]) -> f32 {
    r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
        - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
        + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0])
}

#[inline]
fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Unit gradient of `φ` at `(x, y)` from a wide (5×3) stencil, clamped to the box `b`, and the
/// factor `|n_x| + |n_y|` that converts pixels of the band into length of the boundary (a
/// boundary at 45° crosses the band on fewer pixels per unit length). The 3-pixel centred
/// difference of a chamfer map points up to 25° off the boundary normal, which spoils the
/// normal component of a velocity that is mostly tangential (rotations).
fn normal<const W: usize, const H: usize>(
    sdm: &ImageF32<W, H>,
    b: super::raster::PixelBox,
    x: usize,
    y: usize,
) -> (f32, f32, f32) {
    let cx = |d: isize| (x as isize + d).clamp(b.x0 as isize, b.x1 as isize - 1) as usize;
    let cy = |d: isize| (y as isize + d).clamp(b.y0 as isize, b.y1 as isize - 1) as usize;
    let (mut gx, mut gy) = (0.0f32, 0.0f32);
    for (o, w) in [(-1isize, 1.0f32), (0, 2.0), (1, 1.0)] {
        gx += w * (sdm.row(cy(o))[cx(2)] - sdm.row(cy(o))[cx(-2)]);
        gy += w * (sdm.row(cy(2))[cx(o)] - sdm.row(cy(-2))[cx(o)]);
    }
    let n = libm::sqrtf(gx * gx + gy * gy);
    if !(n > 0.0) {
        return (0.0, 0.0, 0.0);
    }
    let (nx, ny) = (gx / n, gy / n);
    (nx, ny, nx.abs() + ny.abs())
}

/// Energy and kidney figures of one evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Eval {
    energy: f32,
    kidney_area: usize,
    kidney_cost: f32,
}

/// The region term of a pixel from the probability `P` that it belongs to the structure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum RegionTerm {
    /// Paper B's `2ρ − 1` with `ρ = −ln P`: zero at `P = e^{-1/2} ≈ 0.61`, so a silhouette is
    /// drawn inside a blurred or uncertain boundary.
    PaperLog,
    /// The log-odds `ln((1 − P)/P)` (Chan–Vese with `ρ_in = −ln P`, `ρ_out = −ln(1 − P)`): zero
    /// at `P = ½`, as costly to leave a structure's pixels out as to take others in.
    LogOdds,
}

/// Fills `ws.cost` for one level: `P` box-blurred twice by `r`, floored, then the region term.
fn prepare_costs<const W: usize, const H: usize>(
    views: &[AlignView<'_, W, H>],
    count: usize,
    r: usize,
    p: &AlignParams,
    ws: &mut AlignWorkspace<W, H>,
) {
    let floor = p.prob_floor;
    for (m, v) in views.iter().enumerate() {
        for s in 0..count {
            let Some(prob) = v.probability[s] else {
                continue;
            };
            // A region of several structures is scored with its first one's term only.
            if v.first_of_region(s) != s {
                continue;
            }
            let out = &mut ws.cost[m][s];
            out.map_from(prob, |q| if q.is_nan() { 0.0 } else { q });
            if r > 0 {
                box_mean(out, r, &mut ws.tmp, &mut ws.tmp2);
                box_mean(&ws.tmp2, r, &mut ws.tmp, out);
            }
            for q in out.as_mut_slice() {
                let pr = q.clamp(floor, 1.0 - floor);
                *q = match p.region {
                    RegionTerm::PaperLog => -2.0 * libm::logf(pr) - 1.0,
                    RegionTerm::LogOdds => libm::logf((1.0 - pr) / pr),
                };
            }
        }
    }
}

/// Evaluates `E` at `st` and, with `grad`, adds `∂E/∂ξ` to it (layout: rotation 0..3,
/// translation 3..6, then structure `s`'s mode `k` at `6 + s·ALIGN_MAX_MODES + k`).
fn evaluate<const W: usize, const H: usize>(
    models: &AlignModels,
    views: &[AlignView<'_, W, H>],
    st: &AlignState,
    centre: [f32; 3],
    eps: f32,
    ws: &mut AlignWorkspace<W, H>,
    mut grad: Option<&mut [f32; ALIGN_PARAMS]>,
) -> Result<Eval, super::raster::RasterError> {
    let mut out = Eval {
        energy: 0.0,
        kidney_area: 0,
        kidney_cost: 0.0,
    };
    let margin = libm::ceilf(eps) as usize + 1;
    // `φ` is read where `|φ| < eps` and, for the normal, at offsets of chamfer length up to
    // 1 + √2 from there; `|φ|` changes by at most a step's length per step (also across the
    // boundary, whose two sides sit at ±½), so values below `eps + 1 + √2` must be exact;
    // beyond, only the sign matters.
    let exact = libm::ceilf(eps + 1.0 + core::f32::consts::SQRT_2) as usize;
    let used = models.used();
    for (s, model) in used.iter().enumerate() {
        for i in 0..model.n_vertices {
            ws.reference[s][i] = st.pose.apply(model.deformed(i, &st.weights[s]));
        }
    }
    for (m, view) in views.iter().enumerate() {
        let cam = &view.camera;
        // Every structure the view uses is rendered before any is scored: a region of several
        // structures scores their union.
        for (s, model) in used.iter().enumerate() {
            if view.probability[s].is_none() {
                continue;
            }
            let n = model.n_vertices;
            // A face turning counter-clockwise seen from outside projects with a negative
            // signed area (x right, y down, looking along +z) when it faces the camera; a
            // mirroring camera (`fx·fy < 0` or `det R < 0`) turns that round.
            let front =
                -f32::from(model.orientation) * (cam.fx * cam.fy).signum() * det3(&cam.r).signum();
            for i in 0..n {
                let x = cam.to_view(ws.reference[s][i]);
                let iz = 1.0 / x[2];
                ws.pix[s][i] = [
                    cam.fx * x[0] * iz + cam.cx,
                    cam.fy * x[1] * iz + cam.cy,
                    x[2],
                ];
            }
            ws.sil[s].render_front(
                &ws.pix[s][..n],
                &model.faces[..model.n_faces],
                margin,
                exact,
                front,
            )?;
        }
        for (s, model) in used.iter().enumerate() {
            if view.probability[s].is_none() {
                continue;
            }
            // The other structures of the region, and its first (whose region term it takes).
            let mut others = [0usize; ALIGN_MAX_STRUCTURES];
            let mut n_others = 0;
            for o in 0..used.len() {
                if view.same_region(s, o) {
                    others[n_others] = o;
                    n_others += 1;
                }
            }
            let others = &others[..n_others];
            let first = view.first_of_region(s);
            let sil = &ws.sil[s];
            let (pix, reference) = (&ws.pix[s], &ws.reference[s]);
            let b = sil.bbox;
            let cost = &ws.cost[m][first];
            let mut e = 0.0f32;
            let mut inside_cost = 0.0f32;
            for y in b.y0..b.y1 {
                let crow = cost.row(y);
                for (x, &c) in crow.iter().enumerate().take(b.x1).skip(b.x0) {
                    let phi = sil.sdm.row(y)[x];
                    // The union `1 − Π(1 − H)`: the share of the pixel the structures before
                    // this one leave (so no pixel counts twice) and the share all the others
                    // leave (what this structure's boundary moves).
                    let (mut before, mut rest) = (1.0f32, 1.0f32);
                    for &o in others {
                        let so = &ws.sil[o];
                        let bo = so.bbox;
                        if x >= bo.x0 && x < bo.x1 && y >= bo.y0 && y < bo.y1 {
                            let left = 1.0 - heaviside(so.sdm.row(y)[x], eps);
                            rest *= left;
                            if o < s {
                                before *= left;
                            }
                        }
                    }
                    e += c * heaviside(phi, eps) * before;
                    if phi > 0.0 {
                        inside_cost += c;
                    }
                    let Some(g) = grad.as_deref_mut() else {
                        continue;
                    };
                    let d = dirac(phi, eps);
                    if d == 0.0 || c == 0.0 || rest == 0.0 {
                        continue;
                    }
                    let sd = |xx: usize, yy: usize| sil.sdm.row(yy)[xx];
                    let (xl, xr) = (x.saturating_sub(1).max(b.x0), (x + 1).min(b.x1 - 1));
                    let (yu, yd) = (y.saturating_sub(1).max(b.y0), (y + 1).min(b.y1 - 1));
                    let (gx, gy, len) = normal(&sil.sdm, b, x, y);
                    // The face under the pixel, or (outside) under the neighbour deepest inside.
                    let mut face = sil.face.row(y)[x];
                    if face == 0 {
                        let mut best = 0.0f32;
                        for (xx, yy) in [
                            (xl, y),
                            (xr, y),
                            (x, yu),
                            (x, yd),
                            (xl, yu),
                            (xr, yu),
                            (xl, yd),
                            (xr, yd),
                        ] {
                            let f = sil.face.row(yy)[xx];
                            if f != 0 && sd(xx, yy) > best {
                                best = sd(xx, yy);
                                face = f;
                            }
                        }
                        if face == 0 {
                            continue;
                        }
                    }
                    let f = model.faces[face as usize - 1];
                    let (pa, pb, pc) = (pix[f[0] as usize], pix[f[1] as usize], pix[f[2] as usize]);
                    let area =
                        (pb[0] - pa[0]) * (pc[1] - pa[1]) - (pb[1] - pa[1]) * (pc[0] - pa[0]);
                    if area.abs() < 1e-9 {
                        continue;
                    }
                    let (px, py) = (x as f32, y as f32);
                    let w1 =
                        ((px - pa[0]) * (pc[1] - pa[1]) - (py - pa[1]) * (pc[0] - pa[0])) / area;
                    let w2 =
                        ((pb[0] - pa[0]) * (py - pa[1]) - (pb[1] - pa[1]) * (px - pa[0])) / area;
                    let bw = [1.0 - w1 - w2, w1, w2];
                    let mut xr3 = [0.0f32; 3];
                    for (j, &vi) in f.iter().enumerate() {
                        let q = reference[vi as usize];
                        xr3 = [
                            xr3[0] + bw[j] * q[0],
                            xr3[1] + bw[j] * q[1],
                            xr3[2] + bw[j] * q[2],
                        ];
                    }
                    let xv = cam.to_view(xr3);
                    let iz = 1.0 / xv[2];
                    // −c·δ·∇φ·(∂x/∂ξ) through eq. 12, on the share of the pixel the region's
                    // other structures leave; `len` turns the band's pixel count into boundary
                    // length whatever the boundary's direction.
                    let k = -c * rest * d * len;
                    let mut push = |idx: usize, dref: [f32; 3]| {
                        let a = mat_vec(&cam.r, dref);
                        let du = cam.fx * iz * (a[0] - xv[0] * iz * a[2]);
                        let dv = cam.fy * iz * (a[1] - xv[1] * iz * a[2]);
                        g[idx] += k * (gx * du + gy * dv);
                    };
                    let rel = [xr3[0] - centre[0], xr3[1] - centre[1], xr3[2] - centre[2]];
                    for j in 0..3 {
                        let mut e_j = [0.0; 3];
                        e_j[j] = 1.0;
                        push(j, cross(e_j, rel));
                        push(3 + j, e_j);
                    }
                    for kk in 0..model.n_modes {
                        let mut psi = [0.0f32; 3];
                        for (j, &vi) in f.iter().enumerate() {
                            let q = model.modes[kk][vi as usize];
                            psi = [
                                psi[0] + bw[j] * q[0],
                                psi[1] + bw[j] * q[1],
                                psi[2] + bw[j] * q[2],
                            ];
                        }
                        push(6 + s * ALIGN_MAX_MODES + kk, st.pose.rotate(psi));
                    }
                }
            }
            out.energy += e;
            if s == 0 && m == 0 {
                out.kidney_area = sil.area;
                out.kidney_cost = inside_cost / sil.area.max(1) as f32;
            }
        }
    }
    Ok(out)
}

/// `st` moved by `delta` (layout of [`evaluate`]'s gradient): rotation about `centre`, then
/// translation, mode weights clamped to ±`limit`·σ.
fn step(
    models: &AlignModels,
    st: &AlignState,
    delta: &[f32; ALIGN_PARAMS],
    centre: [f32; 3],
    limit: f32,
) -> AlignState {
    let rot = rotation_exp([delta[0], delta[1], delta[2]]);
    let rel = [
        st.pose.t[0] - centre[0],
        st.pose.t[1] - centre[1],
        st.pose.t[2] - centre[2],
    ];
    let moved = mat_vec(&rot, rel);
    let mut out = *st;
    out.pose.r = mat_mul(&rot, &st.pose.r);
    out.pose.t = [
        moved[0] + centre[0] + delta[3],
        moved[1] + centre[1] + delta[4],
        moved[2] + centre[2] + delta[5],
    ];
    for (s, m) in models.used().iter().enumerate() {
        for k in 0..m.n_modes {
            let b = limit * m.sigma[k];
            let w = st.weights[s][k] + delta[6 + s * ALIGN_MAX_MODES + k];
            out.weights[s][k] = w.clamp(-b, b);
        }
    }
    out
}

/// Aligns `models` to `views` from `init` (see the module docs). Returns the final state and
/// the report; `report.converged == false` means some level hit the iteration cap.
///
/// Errors: no structure or view ([`AlignError::NoStructures`], [`AlignError::NoViews`]),
/// non-finite input ([`AlignError::NonFinite`]), the kidney behind the camera or outside every
/// view at the start ([`AlignError::OutOfView`]). Runs at most
/// `levels · (max_iterations + 1)` energy evaluations.
pub fn align<const W: usize, const H: usize>(
    models: &AlignModels,
    views: &[AlignView<'_, W, H>],
    init: &AlignState,
    p: &AlignParams,
    ws: &mut AlignWorkspace<W, H>,
) -> Result<(AlignState, AlignReport), AlignError> {
    if models.count == 0 || models.structures[0].label != 1 {
        return Err(AlignError::NoStructures);
    }
    if views.is_empty()
        || views.len() > ALIGN_MAX_VIEWS
        || views
            .iter()
            .all(|v| v.probability.iter().all(Option::is_none))
    {
        return Err(AlignError::NoViews);
    }
    let cam_ok = views.iter().all(|v| {
        let c = &v.camera;
        [c.fx, c.fy, c.cx, c.cy]
            .iter()
            .chain(c.r.iter().flatten())
            .chain(&c.t)
            .all(|x| x.is_finite())
    });
    if !cam_ok || !init.pose.is_finite() || init.weights.iter().flatten().any(|w| !w.is_finite()) {
        return Err(AlignError::NonFinite);
    }
    let levels = p.levels.clamp(1, ALIGN_MAX_LEVELS);
    let kidney_centroid = models.structures[0].centroid();
    let mut st = *init;
    let mut report = AlignReport {
        energy: 0.0,
        initial_energy: 0.0,
        iterations: 0,
        evaluations: 0,
        converged: true,
        kidney_area: 0,
        kidney_mean_cost: 0.0,
    };
    let mut scale = [0.0f32; ALIGN_PARAMS];
    scale[..3].fill(p.rot_scale_rad);
    scale[3..6].fill(p.trans_scale_mm);
    for (s, m) in models.used().iter().enumerate() {
        for k in 0..m.n_modes {
            scale[6 + s * ALIGN_MAX_MODES + k] = if p.deform && !p.rigid_structures[s] {
                p.mode_scale_sd * m.sigma[k]
            } else {
                0.0
            };
        }
    }
    for level in 0..levels {
        prepare_costs(views, models.count, p.blur_px[level], p, ws);
        let mut centre = st.pose.apply(kidney_centroid);
        let mut g = [0.0f32; ALIGN_PARAMS];
        let mut cur = match evaluate(models, views, &st, centre, p.eps_px, ws, Some(&mut g)) {
            Ok(e) if e.kidney_area > 0 || level > 0 => e,
            _ => return Err(AlignError::OutOfView),
        };
        report.evaluations += 1;
        let mut eta = p.step0;
        let mut done = false;
        for _ in 0..p.max_iterations {
            report.iterations += 1;
            let mut norm = 0.0f32;
            for i in 0..ALIGN_PARAMS {
                norm += (g[i] * scale[i]) * (g[i] * scale[i]);
            }
            let norm = libm::sqrtf(norm);
            if !(norm > 0.0) || !norm.is_finite() {
                done = true;
                break;
            }
            let mut delta = [0.0f32; ALIGN_PARAMS];
            for i in 0..ALIGN_PARAMS {
                delta[i] = -eta * scale[i] * scale[i] * g[i] / norm;
            }
            let trial = step(models, &st, &delta, centre, p.mode_limit_sd);
            let c_trial = trial.pose.apply(kidney_centroid);
            let mut g_trial = [0.0f32; ALIGN_PARAMS];
            let r = evaluate(
                models,
                views,
                &trial,
                c_trial,
                p.eps_px,
                ws,
                Some(&mut g_trial),
            );
            report.evaluations += 1;
            match r {
                Ok(e) if e.energy < cur.energy && e.kidney_area > 0 => {
                    st = trial;
                    cur = e;
                    g = g_trial;
                    centre = c_trial;
                    eta = (eta * p.grow).min(p.step_max);
                }
                _ => {
                    eta *= p.shrink;
                    if eta < p.step_min {
                        done = true;
                        break;
                    }
                }
            }
        }
        report.converged &= done;
        if level + 1 == levels {
            report.energy = cur.energy;
            report.kidney_area = cur.kidney_area;
            report.kidney_mean_cost = cur.kidney_cost;
            let c0 = init.pose.apply(kidney_centroid);
            if let Ok(e0) = evaluate(models, views, init, c0, p.eps_px, ws, None) {
                report.initial_energy = e0.energy;
            }
            report.evaluations += 1;
        }
    }
    Ok((st, report))
}

#[cfg(test)]
#[path = "alignment_tests.rs"]
mod tests;

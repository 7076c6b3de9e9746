//! Preparation of one view for matching: smoothed paths, epipolar coordinates, arc lengths and
//! conditioning, and the anchor pairs of tips.

use super::{is_tip, MatchParams, Ws, FORBIDDEN};
use crate::config::{MAX_ASSIGNMENT, MAX_PATHS, MAX_PATH_POINTS};
use crate::epipolar::{distance_to_line, epipolar_line, fundamental_matrix};
use crate::flag::Flag;
use crate::geometry::{BiplaneGeometry, Camera, GeometryError};
use crate::paths::PathSet;
use crate::shape_context::{chi_square, compute};
use nalgebra::{Matrix3, Point2, Vector3};

/// Which view a [`ViewData`] describes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Side {
    A,
    B,
}

/// The epipolar geometry of the pair in the form matching uses.
///
/// The epipolar coordinate of a pixel is `φ = atan2(n·e₁, n·e₂)`, where `n = b × d` is the normal
/// of the plane through the baseline direction `b` and the pixel's ray `d`, and `(e₁, e₂)` is a
/// frame orthogonal to the baseline with `e₁` along view A's optical axis (so the central epipolar
/// plane has `φ = 0` and the field of view stays far from the wrap at ±π). Because `n·e =
/// d·(e × b)` and `d = Rᵀ·K⁻¹·x`, φ is two dot products with precomputed vectors and one `atan2`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Epipolar {
    pub f: Matrix3<f64>,
    pub cams: [Camera; 2],
    w: [[Vector3<f64>; 2]; 2],
    /// Change of φ per pixel across the epipolar lines at view A's principal point, radians.
    pub rad_per_px_a: f64,
    /// The same for view B.
    pub rad_per_px_b: f64,
    /// Millimetres per pixel of each view where the two central rays pass closest (the biplane
    /// isocentre; 0 where they do not meet in front of both sources).
    pub mm_per_px: [f32; 2],
}

impl Epipolar {
    pub fn new(g: &BiplaneGeometry) -> Result<Self, GeometryError> {
        let f = fundamental_matrix(&g.a, &g.b)?;
        let base = g.b.source() - g.a.source();
        let bn = base.norm();
        if !(bn > crate::epipolar::MIN_BASELINE_MM) {
            return Err(GeometryError::Singular);
        }
        let bdir = base / bn;
        let axis = g.a.r().row(2).transpose();
        let perp = axis - bdir * axis.dot(&bdir);
        let pn = perp.norm();
        // View A looking along the baseline has no epipolar pencil around its field of view.
        if !(pn > 1e-6) {
            return Err(GeometryError::Singular);
        }
        let e1 = perp / pn;
        let e2 = bdir.cross(&e1);
        let c1 = e1.cross(&bdir);
        let c2 = e2.cross(&bdir);
        let w_of = |cam: &Camera| {
            let m = cam.k_inv().transpose() * cam.r();
            [m * c1, m * c2]
        };
        let mut epi = Self {
            f,
            cams: [g.a, g.b],
            w: [w_of(&g.a), w_of(&g.b)],
            rad_per_px_a: 0.0,
            rad_per_px_b: 0.0,
            mm_per_px: [0.0; 2],
        };
        let centre = |c: &Camera| Point2::new(c.k()[(0, 2)], c.k()[(1, 2)]);
        if let Ok(iso) =
            crate::triangulate::triangulate_midpoint(&g.a, &g.b, &centre(&g.a), &centre(&g.b))
        {
            for (m, c) in epi.mm_per_px.iter_mut().zip([&g.a, &g.b]) {
                let z = c.to_camera(&iso.point).z;
                if z > 0.0 && z.is_finite() {
                    *m = (z / c.k()[(0, 0)].abs()) as f32;
                }
            }
        }
        epi.rad_per_px_a = epi.gradient(Side::A);
        epi.rad_per_px_b = epi.gradient(Side::B);
        let ok = |x: f64| x > 0.0 && x.is_finite();
        if !(ok(epi.rad_per_px_a) && ok(epi.rad_per_px_b)) {
            return Err(GeometryError::Singular);
        }
        Ok(epi)
    }

    /// Magnitude of the gradient of φ at the principal point of a view (central differences).
    fn gradient(&self, side: Side) -> f64 {
        let k = self.cams[side as usize].k();
        let (cx, cy) = (k[(0, 2)], k[(1, 2)]);
        let gx = self.phi64(side, cx + 0.5, cy) - self.phi64(side, cx - 0.5, cy);
        let gy = self.phi64(side, cx, cy + 0.5) - self.phi64(side, cx, cy - 0.5);
        libm::hypot(gx, gy)
    }

    fn phi64(&self, side: Side, u: f64, v: f64) -> f64 {
        let w = &self.w[side as usize];
        let x = Vector3::new(u, v, 1.0);
        libm::atan2(w[0].dot(&x), w[1].dot(&x))
    }

    /// The epipolar coordinate of pixel `p` of a view, radians.
    pub fn phi(&self, side: Side, p: [f32; 2]) -> f64 {
        self.phi64(side, f64::from(p[0]), f64::from(p[1]))
    }

    /// Distance in B pixels of `pb` from the epipolar line of `pa`.
    pub fn distance_px(&self, pa: [f32; 2], pb: [f32; 2]) -> f64 {
        let l = epipolar_line(&self.f, &Point2::new(f64::from(pa[0]), f64::from(pa[1])));
        distance_to_line(&l, &Point2::new(f64::from(pb[0]), f64::from(pb[1])))
    }
}

/// One view's paths prepared for matching (indices as in the view's [`PathSet`]).
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub(crate) struct ViewData {
    /// Epipolar coordinate of each smoothed point, radians.
    pub phi: [f64; MAX_PATH_POINTS],
    /// Smallest and largest φ of each path.
    pub phi_range: [[f64; 2]; MAX_PATHS],
    /// Smoothed points, pixels.
    pub pts: [[f32; 2]; MAX_PATH_POINTS],
    /// Arc length from the start of the point's path, pixels.
    pub arc: [f32; MAX_PATH_POINTS],
    /// Sine of the angle between the path and the epipolar lines at each point (1 = across).
    pub sin: [f32; MAX_PATH_POINTS],
    /// Vessel width at each point, millimetres at the isocentre (0: unknown).
    pub width: [f32; MAX_PATH_POINTS],
    pub start: [u32; MAX_PATHS],
    pub len: [u32; MAX_PATHS],
    /// View A: the point is claimed by a pair. View B: the segment from this point to the next is.
    pub used: [Flag; MAX_PATH_POINTS],
}

impl ViewData {
    pub const fn new() -> Self {
        Self {
            pts: [[0.0; 2]; MAX_PATH_POINTS],
            phi: [0.0; MAX_PATH_POINTS],
            arc: [0.0; MAX_PATH_POINTS],
            sin: [0.0; MAX_PATH_POINTS],
            width: [0.0; MAX_PATH_POINTS],
            used: [Flag::NO; MAX_PATH_POINTS],
            phi_range: [[0.0; 2]; MAX_PATHS],
            start: [0; MAX_PATHS],
            len: [0; MAX_PATHS],
        }
    }

    /// The index range of path `i` in the point arrays.
    pub fn range(&self, i: usize) -> core::ops::Range<usize> {
        let s = self.start[i] as usize;
        s..s + self.len[i] as usize
    }

    /// Fills every array from `set`. Work: `num_points · (2·radius + 1)`.
    pub fn fill(&mut self, set: &PathSet, epi: &Epipolar, side: Side, radius: usize) {
        let (rad_per_px, mm_per_px) = match side {
            Side::A => (epi.rad_per_px_a, epi.mm_per_px[0]),
            Side::B => (epi.rad_per_px_b, epi.mm_per_px[1]),
        };
        for i in 0..set.num_paths() {
            let p = set.path(i);
            let s = set.path_start(i);
            let n = p.len();
            self.start[i] = s as u32;
            self.len[i] = n as u32;
            for (d, &w) in self.width[s..s + n].iter_mut().zip(set.widths(i)) {
                *d = w * mm_per_px;
            }
            for q in 0..n {
                // Symmetric window shrunk at the ends, so ends stay put and nothing is biased.
                let r = radius.min(q).min(n - 1 - q);
                let (mut su, mut sv) = (0.0f32, 0.0f32);
                for w in &p[q - r..=q + r] {
                    su += w[0];
                    sv += w[1];
                }
                let k = (2 * r + 1) as f32;
                self.pts[s + q] = [su / k, sv / k];
            }
            let mut lo = f64::INFINITY;
            let mut hi = f64::NEG_INFINITY;
            let mut arc = 0.0f32;
            for q in 0..n {
                let idx = s + q;
                let phi = epi.phi(side, self.pts[idx]);
                self.phi[idx] = phi;
                lo = lo.min(phi);
                hi = hi.max(phi);
                if q > 0 {
                    let (x, y) = (self.pts[idx], self.pts[idx - 1]);
                    arc += libm::hypotf(x[0] - y[0], x[1] - y[1]);
                }
                self.arc[idx] = arc;
                self.used[idx] = Flag::NO;
            }
            self.phi_range[i] = [lo, hi];
            for q in 0..n {
                let (q0, q1) = (q.saturating_sub(1), (q + 1).min(n - 1));
                let len = f64::from(self.arc[s + q1] - self.arc[s + q0]);
                let dphi = (self.phi[s + q1] - self.phi[s + q0]).abs();
                let sin = if len > 0.0 {
                    (dphi / (len * rad_per_px)).min(1.0)
                } else {
                    0.0
                };
                self.sin[s + q] = sin as f32;
            }
        }
    }
}

/// A free tip of one view.
#[derive(Debug, Clone, Copy, Default)]
struct Tip {
    path: u16,
    end: u8,
}

/// Pairs the tips of both views (shape-context chi-square plus epipolar distance over the
/// tolerance, a min-cost assignment) and records each A tip's partner in `ws.s.anchor_of_a`.
/// Returns the number of anchors; 0 when a view has no tip, more than [`MAX_ASSIGNMENT`] tips, or
/// shape contexts cannot be computed (anchors are a cue, not a requirement).
pub(crate) fn anchors(
    a: &PathSet,
    b: &PathSet,
    epi: &Epipolar,
    params: &MatchParams,
    ws: &mut Ws<'_>,
) -> u32 {
    ws.s.anchor_of_a[..a.num_paths()].fill([0; 2]);
    let mut tips_a = [Tip::default(); MAX_ASSIGNMENT];
    let mut tips_b = [Tip::default(); MAX_ASSIGNMENT];
    let mut pos_a = [[0.0f32; 2]; MAX_ASSIGNMENT];
    let mut pos_b = [[0.0f32; 2]; MAX_ASSIGNMENT];
    let Some(n_a) = collect_tips(a, &ws.s.view_a, &mut tips_a, &mut pos_a) else {
        return 0;
    };
    let Some(n_b) = collect_tips(b, &ws.s.view_b, &mut tips_b, &mut pos_b) else {
        return 0;
    };
    if n_a == 0 || n_b == 0 {
        return 0;
    }
    let sa = &ws.s.view_a.pts[..a.num_points()];
    let sb = &ws.s.view_b.pts[..b.num_points()];
    if compute(&pos_a[..n_a], sa, &params.shape_context, &mut ws.s.sc_a).is_err()
        || compute(&pos_b[..n_b], sb, &params.shape_context, &mut ws.s.sc_b).is_err()
        || ws.s.assign.reset(n_a, n_b).is_err()
    {
        return 0;
    }
    let tol = f64::from(params.anchor_tol_px);
    for (i, pa) in pos_a.iter().enumerate().take(n_a) {
        for (j, pb) in pos_b.iter().enumerate().take(n_b) {
            let d = epi.distance_px(*pa, *pb);
            let c = if d <= tol {
                f64::from(chi_square(&ws.s.sc_a, i, &ws.s.sc_b, j)) + d / tol
            } else {
                FORBIDDEN
            };
            ws.s.assign.set(i, j, c);
        }
    }
    if ws.s.assign.solve().is_err() {
        return 0;
    }
    let mut n = 0;
    for (i, t) in tips_a.iter().enumerate().take(n_a) {
        let Some(j) = ws.s.assign.col_of_row(i) else {
            continue;
        };
        if ws.s.assign.cost(i, j) >= FORBIDDEN {
            continue;
        }
        if params.anchor_exclusive {
            // A tip with a rival in the other view's epipolar band is ambiguous: sibling
            // vessels whose tips share the band pair either way, and a wrong anchor seeds a ghost.
            let rival_b = (0..n_b).any(|k| k != j && epi.distance_px(pos_a[i], pos_b[k]) <= tol);
            let rival_a = (0..n_a).any(|k| k != i && epi.distance_px(pos_a[k], pos_b[j]) <= tol);
            if rival_a || rival_b {
                continue;
            }
        }
        let tb = tips_b[j];
        ws.s.anchor_of_a[usize::from(t.path)][usize::from(t.end)] =
            tb.path * 2 + u16::from(tb.end) + 1;
        n += 1;
    }
    n
}

/// Collects the tips of a view; `None` when there are more than [`MAX_ASSIGNMENT`].
fn collect_tips(
    set: &PathSet,
    view: &ViewData,
    tips: &mut [Tip; MAX_ASSIGNMENT],
    pos: &mut [[f32; 2]; MAX_ASSIGNMENT],
) -> Option<usize> {
    let mut n = 0;
    for i in 0..set.num_paths() {
        let ends = set.ends(i);
        let r = view.range(i);
        for (e, kind) in ends.iter().enumerate() {
            if !is_tip(*kind) {
                continue;
            }
            if n >= MAX_ASSIGNMENT {
                return None;
            }
            tips[n] = Tip {
                path: i as u16,
                end: e as u8,
            };
            pos[n] = view.pts[if e == 0 { r.start } else { r.end - 1 }];
            n += 1;
        }
    }
    Some(n)
}

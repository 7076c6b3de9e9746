//! 3D centerline branches from the matched correspondences of the two views.
//!
//! For each matched pair of paths ([`crate::matching::Matches`]): every correspondence is
//! triangulated (DLT by default, paper A's eq. 12–13 or the midpoint selectable through
//! [`ReconstructParams::method`]); points that re-project worse than
//! [`ReconstructParams::max_reproj_px`] are dropped; the ordered points are split where
//! consecutive points lie more than [`ReconstructParams::max_gap_mm`] apart; each run is smoothed
//! by a Gaussian along its arc length (the window shrinks symmetrically at the ends, so ends are
//! not pulled inwards) and resampled every [`ReconstructParams::spacing_mm`]. Finally a branch
//! that mostly lies within [`ReconstructParams::merge_distance_mm`] of a longer one (the same 3D
//! vessel reconstructed from two pairs) is merged into it (dropped), and a branch's free end that
//! points at another branch a few millimetres away (where a branch leaves its parent) is bridged
//! to it where the bridge lies on both branches' paths in both views
//! ([`ReconstructParams::bridge_max_mm`]).
//!
//! Work: one triangulation per correspondence, smoothing bounded by the run length times the
//! window, merging at most `MAX_RECON_POINTS²` distance tests, bridging at most
//! `2·MAX_RECON_BRANCHES·MAX_RECON_POINTS` distance tests plus, per end near another branch,
//! `MAX_BRIDGE_POINTS` steps over the points near it and the two paths' points.

use crate::config::{MAX_MATCHES, MAX_RECON_BRANCHES, MAX_RECON_POINTS};
use crate::geometry::BiplaneGeometry;
use crate::geometry::Camera;
use crate::matching::Matches;
use crate::paths::PathSet;
use crate::triangulate::{
    triangulate_dlt_with, triangulate_midpoint_with, triangulate_similar_triangles,
    TriangulateParams, TriangulationMethod,
};
use core::fmt;
use nalgebra::Point2;

/// Parameters of [`reconstruct`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ReconstructParams {
    /// Triangulation method (default DLT; paper A's similar triangles for comparison).
    pub method: TriangulationMethod,
    /// Triangulation conditioning.
    pub triangulate: TriangulateParams,
    /// Points re-projecting worse than this in either view are dropped (default 2 px).
    pub max_reproj_px: f32,
    /// A branch is split where consecutive points are farther apart (default 3 mm).
    pub max_gap_mm: f32,
    /// Standard deviation of the Gaussian smoothing along the arc length (default 0.6 mm; 0
    /// disables). The window is cut at 3σ.
    pub smooth_sigma_mm: f32,
    /// Spacing of the resampled points (default 0.5 mm).
    pub spacing_mm: f32,
    /// Fewest triangulated points for a run to become a branch (default 4).
    pub min_branch_points: usize,
    /// Distance within which a point counts as lying on another branch (default 1 mm).
    pub merge_distance_mm: f32,
    /// A branch with at least this share of its points on a longer branch is merged into it
    /// (default 0.6).
    pub merge_fraction: f32,
    /// Longest bridge from a branch's free end to another branch, millimetres (default 8; 0
    /// turns bridging off). Where a branch leaves its parent, the two share one vessel region in
    /// both views for the first millimetres and the skeleton holds the parent alone there, so the
    /// branch's 3D centerline starts that far from its parent. Each free end is continued
    /// straight in its direction until it comes within [`Self::bridge_reach_mm`] of another
    /// branch; the bridge is kept only where it re-projects onto the two branches' paths (within
    /// half their width and a pixel) in both views.
    pub bridge_max_mm: f32,
    /// Distance from another branch at which a bridge ends, millimetres (default 0.5).
    pub bridge_reach_mm: f32,
    /// A free end this close to another branch is first joined to that branch's nearest point,
    /// whatever its direction, millimetres (default 3; at a junction the branches' ends stop
    /// about a vessel radius short of it, each bent towards the other vessels).
    pub bridge_gap_mm: f32,
}

impl Default for ReconstructParams {
    fn default() -> Self {
        Self {
            method: TriangulationMethod::Dlt,
            triangulate: TriangulateParams::DEFAULT,
            max_reproj_px: 2.0,
            max_gap_mm: 3.0,
            smooth_sigma_mm: 0.6,
            spacing_mm: 0.5,
            min_branch_points: 4,
            merge_distance_mm: 1.0,
            merge_fraction: 0.6,
            bridge_max_mm: 8.0,
            bridge_reach_mm: 1.0,
            bridge_gap_mm: 3.0,
        }
    }
}

impl ReconstructParams {
    fn valid(&self) -> bool {
        let pos = |x: f32| x > 0.0 && x.is_finite();
        pos(self.max_reproj_px)
            && pos(self.max_gap_mm)
            && self.smooth_sigma_mm >= 0.0
            && self.smooth_sigma_mm.is_finite()
            && pos(self.spacing_mm)
            && self.min_branch_points >= 2
            && pos(self.merge_distance_mm)
            && (0.0..=1.0).contains(&self.merge_fraction)
            && self.bridge_max_mm >= 0.0
            && self.bridge_max_mm.is_finite()
            && pos(self.bridge_reach_mm)
            && self.bridge_gap_mm >= 0.0
            && self.bridge_gap_mm.is_finite()
            && self.triangulate.min_ray_angle_rad.is_finite()
    }
}

/// Why [`reconstruct`] produced nothing.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ReconstructError {
    /// A parameter is out of range or not finite.
    BadParams,
    /// The matches hold no correspondence: nothing was found in common between the views.
    NoMatches,
    /// Every correspondence was rejected (re-projection error, degenerate rays) or no run was
    /// long enough to form a branch.
    AllRejected,
    /// The matches refer to paths or points the path sets do not hold.
    InvalidMatches,
    /// More than [`MAX_RECON_BRANCHES`] branches or [`MAX_RECON_POINTS`] points.
    CapacityExceeded,
}

impl fmt::Display for ReconstructError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::BadParams => "invalid reconstruction parameters",
            Self::NoMatches => "no correspondence between the two views",
            Self::AllRejected => "every correspondence was rejected",
            Self::InvalidMatches => "matches refer to missing paths or points",
            Self::CapacityExceeded => "reconstruction larger than its capacity",
        })
    }
}

impl core::error::Error for ReconstructError {}

/// One point of a reconstructed centerline.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ReconPoint {
    /// World position, millimetres.
    pub x_mm: [f32; 3],
    /// Re-projection error (larger of the two views) interpolated from the triangulated points,
    /// pixels.
    pub reproj_px: f32,
    /// Confidence in `[0, 1]` from the matching (lower where the vessel runs along the epipolar
    /// lines).
    pub confidence: f32,
}

/// One reconstructed branch: an ordered 3D polyline.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ReconBranch {
    /// First point in [`Reconstruction::all_points`].
    pub first: u32,
    /// Number of points.
    pub len: u32,
    /// Index of the matched pair it comes from.
    pub pair: u16,
    /// Path index in view A.
    pub path_a: u16,
    /// Path index in view B.
    pub path_b: u16,
    /// Length along the branch, millimetres.
    pub length_mm: f32,
    /// Mean re-projection error of its triangulated points, pixels.
    pub mean_reproj_px: f32,
}

/// A 3D centerline: up to [`MAX_RECON_BRANCHES`] branches, [`MAX_RECON_POINTS`] points in all,
/// plus the scratch [`reconstruct`] needs. The all-zero value is a valid, empty reconstruction.
#[derive(Clone)]
pub struct Reconstruction {
    points: [ReconPoint; MAX_RECON_POINTS],
    branches: [ReconBranch; MAX_RECON_BRANCHES],
    n_points: u32,
    n_branches: u32,
    raw: [[f64; 3]; MAX_MATCHES],
    raw_smooth: [[f64; 3]; MAX_MATCHES],
    raw_arc: [f64; MAX_MATCHES],
    raw_reproj: [f32; MAX_MATCHES],
    raw_conf: [f32; MAX_MATCHES],
    keep: [bool; MAX_RECON_BRANCHES],
}

impl Default for Reconstruction {
    fn default() -> Self {
        Self::new()
    }
}

impl Reconstruction {
    /// An empty reconstruction (usable in a `static`).
    pub const fn new() -> Self {
        const P: ReconPoint = ReconPoint {
            x_mm: [0.0; 3],
            reproj_px: 0.0,
            confidence: 0.0,
        };
        const B: ReconBranch = ReconBranch {
            first: 0,
            len: 0,
            pair: 0,
            path_a: 0,
            path_b: 0,
            length_mm: 0.0,
            mean_reproj_px: 0.0,
        };
        Self {
            points: [P; MAX_RECON_POINTS],
            branches: [B; MAX_RECON_BRANCHES],
            n_points: 0,
            n_branches: 0,
            raw: [[0.0; 3]; MAX_MATCHES],
            raw_smooth: [[0.0; 3]; MAX_MATCHES],
            raw_arc: [0.0; MAX_MATCHES],
            raw_reproj: [0.0; MAX_MATCHES],
            raw_conf: [0.0; MAX_MATCHES],
            keep: [false; MAX_RECON_BRANCHES],
        }
    }

    /// Removes every branch.
    pub fn clear(&mut self) {
        self.n_points = 0;
        self.n_branches = 0;
    }

    /// Number of branches.
    pub fn num_branches(&self) -> usize {
        self.n_branches as usize
    }

    /// `true` when there is no branch.
    pub fn is_empty(&self) -> bool {
        self.n_branches == 0
    }

    /// The branches.
    pub fn branches(&self) -> &[ReconBranch] {
        &self.branches[..self.num_branches()]
    }

    /// The points of branch `i`, ordered along it (empty out of range).
    pub fn branch_points(&self, i: usize) -> &[ReconPoint] {
        match self.branches().get(i) {
            Some(b) => &self.points[b.first as usize..(b.first + b.len) as usize],
            None => &[],
        }
    }

    /// Every point, branches one after the other.
    pub fn all_points(&self) -> &[ReconPoint] {
        &self.points[..self.n_points as usize]
    }
}

/// What [`reconstruct`] did.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ReconStats {
    /// Branches kept.
    pub branches: u32,
    /// Points kept, all branches together.
    pub points: u32,
    /// Correspondences triangulated and kept.
    pub triangulated: u32,
    /// Correspondences dropped for their re-projection error.
    pub rejected_reproj: u32,
    /// Correspondences whose triangulation failed (parallel rays, behind a source).
    pub rejected_triangulation: u32,
    /// Branches merged into a longer one.
    pub merged_branches: u32,
    /// Mean re-projection error of the kept triangulated points, pixels.
    pub mean_reproj_px: f32,
    /// Largest re-projection error of the kept triangulated points, pixels.
    pub max_reproj_px: f32,
    /// Total length of the kept branches, millimetres.
    pub length_mm: f32,
    /// Branch ends bridged to another branch ([`ReconstructParams::bridge_max_mm`]).
    pub bridges: u32,
}

fn dist(p: &[f64; 3], q: &[f64; 3]) -> f64 {
    let d = [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
    libm::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
}

/// Reconstructs the 3D centerline from `matches` between path sets `a` and `b` (see the module
/// documentation). `out` is cleared first.
///
/// # Errors
/// [`ReconstructError::NoMatches`] when there is no correspondence,
/// [`ReconstructError::AllRejected`] when none survives, [`ReconstructError::InvalidMatches`]
/// when a match refers to a missing path or point, [`ReconstructError::CapacityExceeded`],
/// [`ReconstructError::BadParams`]. On error `out` is empty.
pub fn reconstruct(
    a: &PathSet,
    b: &PathSet,
    matches: &Matches,
    geom: &BiplaneGeometry,
    params: &ReconstructParams,
    out: &mut Reconstruction,
) -> Result<ReconStats, ReconstructError> {
    out.clear();
    if !params.valid() {
        return Err(ReconstructError::BadParams);
    }
    if matches.num_correspondences() == 0 {
        return Err(ReconstructError::NoMatches);
    }
    let mut stats = ReconStats::default();
    let mut reproj_sum = 0.0f64;
    for (pi, pair) in matches.pairs().iter().enumerate() {
        let (ia, ib) = (usize::from(pair.path_a), usize::from(pair.path_b));
        if ia >= a.num_paths() || ib >= b.num_paths() {
            out.clear();
            return Err(ReconstructError::InvalidMatches);
        }
        let len_a = a.path(ia).len();
        let mut n = 0usize;
        for c in matches.correspondences(pi) {
            if c.index_a as usize >= len_a {
                out.clear();
                return Err(ReconstructError::InvalidMatches);
            }
            let pa = Point2::new(f64::from(c.pa[0]), f64::from(c.pa[1]));
            let pb = Point2::new(f64::from(c.pb[0]), f64::from(c.pb[1]));
            let t = match params.method {
                TriangulationMethod::Midpoint => {
                    triangulate_midpoint_with(&params.triangulate, &geom.a, &geom.b, &pa, &pb)
                }
                TriangulationMethod::SimilarTriangles => {
                    triangulate_similar_triangles(&geom.a, &geom.b, &pa, &pb)
                }
                _ => triangulate_dlt_with(&params.triangulate, &geom.a, &geom.b, &pa, &pb),
            };
            let Ok(t) = t else {
                stats.rejected_triangulation += 1;
                continue;
            };
            let e = t.reproj_px[0].max(t.reproj_px[1]);
            if !(e <= f64::from(params.max_reproj_px)) {
                stats.rejected_reproj += 1;
                continue;
            }
            out.raw[n] = [t.point.x, t.point.y, t.point.z];
            out.raw_reproj[n] = e as f32;
            out.raw_conf[n] = c.confidence;
            reproj_sum += e;
            stats.max_reproj_px = stats.max_reproj_px.max(e as f32);
            stats.triangulated += 1;
            n += 1;
        }
        // Split into runs at gaps, then smooth and resample each run into a branch.
        let mut r0 = 0;
        while r0 < n {
            let mut r1 = r0 + 1;
            while r1 < n && dist(&out.raw[r1 - 1], &out.raw[r1]) <= f64::from(params.max_gap_mm) {
                r1 += 1;
            }
            if r1 - r0 >= params.min_branch_points {
                emit_branch(out, r0, r1, pi, ia, ib, params)?;
            }
            r0 = r1;
        }
    }
    stats.merged_branches = merge_duplicates(out, params);
    if params.bridge_max_mm > 0.0 {
        stats.bridges = bridge_ends(out, [a, b], geom, params)?;
    }
    if out.is_empty() {
        out.clear();
        return Err(ReconstructError::AllRejected);
    }
    stats.branches = out.n_branches;
    stats.points = out.n_points;
    stats.length_mm = out.branches().iter().map(|b| b.length_mm).sum();
    if stats.triangulated > 0 {
        stats.mean_reproj_px = (reproj_sum / f64::from(stats.triangulated)) as f32;
    }
    Ok(stats)
}

/// Smooths raw points `r0..r1` along their arc length and appends them, resampled, as a branch.
fn emit_branch(
    out: &mut Reconstruction,
    r0: usize,
    r1: usize,
    pair: usize,
    path_a: usize,
    path_b: usize,
    params: &ReconstructParams,
) -> Result<(), ReconstructError> {
    let mut arc = 0.0;
    out.raw_arc[r0] = 0.0;
    for r in r0 + 1..r1 {
        arc += dist(&out.raw[r - 1], &out.raw[r]);
        out.raw_arc[r] = arc;
    }
    let total = arc;
    let sigma = f64::from(params.smooth_sigma_mm);
    let mut reproj_sum = 0.0f64;
    for r in r0..r1 {
        reproj_sum += f64::from(out.raw_reproj[r]);
        let s = out.raw_arc[r];
        // Symmetric window: never wider than the distance to either end.
        let h = (3.0 * sigma).min(s).min(total - s);
        if sigma == 0.0 || h <= 0.0 {
            out.raw_smooth[r] = out.raw[r];
            continue;
        }
        let mut acc = [0.0f64; 3];
        let mut wsum = 0.0;
        let mut lo = r;
        while lo > r0 && s - out.raw_arc[lo - 1] <= h {
            lo -= 1;
        }
        let mut q = lo;
        while q < r1 && out.raw_arc[q] - s <= h {
            let d = (out.raw_arc[q] - s) / sigma;
            let w = libm::exp(-0.5 * d * d);
            for (k, v) in acc.iter_mut().enumerate() {
                *v += w * out.raw[q][k];
            }
            wsum += w;
            q += 1;
        }
        out.raw_smooth[r] = [acc[0] / wsum, acc[1] / wsum, acc[2] / wsum];
    }
    // Resample the smoothed polyline every `spacing` of its own arc length.
    let nb = out.n_branches as usize;
    if nb >= MAX_RECON_BRANCHES {
        return Err(ReconstructError::CapacityExceeded);
    }
    let first = out.n_points as usize;
    let spacing = f64::from(params.spacing_mm);
    let mut length = 0.0;
    for r in r0 + 1..r1 {
        length += dist(&out.raw_smooth[r - 1], &out.raw_smooth[r]);
    }
    let mut count = 0usize;
    let mut seg = r0;
    let mut seg_start = 0.0; // arc length at raw_smooth[seg]
    let mut target = 0.0;
    // One point per `spacing` (at most length/spacing + 1); the segment cursor only advances.
    let max_points = (length / spacing) as usize + 1;
    for _ in 0..max_points {
        if target > length {
            break;
        }
        let mut seg_len = dist(&out.raw_smooth[seg], &out.raw_smooth[seg + 1]);
        while seg + 2 < r1 && seg_start + seg_len < target {
            seg_start += seg_len;
            seg += 1;
            seg_len = dist(&out.raw_smooth[seg], &out.raw_smooth[seg + 1]);
        }
        let t = if seg_len > 0.0 {
            ((target - seg_start) / seg_len).clamp(0.0, 1.0)
        } else {
            0.0
        };
        push_point(out, first + count, seg, t)?;
        count += 1;
        target += spacing;
    }
    // Close the branch at its end unless the last sample is already close to it.
    if count == 0 || length - (target - spacing) > 0.25 * spacing {
        push_point(out, first + count, r1 - 2, 1.0)?;
        count += 1;
    }
    out.branches[nb] = ReconBranch {
        first: first as u32,
        len: count as u32,
        pair: pair as u16,
        path_a: path_a as u16,
        path_b: path_b as u16,
        length_mm: length as f32,
        mean_reproj_px: (reproj_sum / (r1 - r0) as f64) as f32,
    };
    out.n_branches += 1;
    out.n_points += count as u32;
    Ok(())
}

fn to_f32(p: &[f64; 3]) -> [f32; 3] {
    [p[0] as f32, p[1] as f32, p[2] as f32]
}

/// Writes point `idx` interpolated at fraction `t` of smoothed raw segment `seg..seg+1`.
fn push_point(
    out: &mut Reconstruction,
    idx: usize,
    seg: usize,
    t: f64,
) -> Result<(), ReconstructError> {
    if idx >= MAX_RECON_POINTS {
        return Err(ReconstructError::CapacityExceeded);
    }
    let (p, q) = (out.raw_smooth[seg], out.raw_smooth[seg + 1]);
    let x = [
        p[0] + t * (q[0] - p[0]),
        p[1] + t * (q[1] - p[1]),
        p[2] + t * (q[2] - p[2]),
    ];
    let tf = t as f32;
    out.points[idx] = ReconPoint {
        x_mm: to_f32(&x),
        reproj_px: out.raw_reproj[seg] + tf * (out.raw_reproj[seg + 1] - out.raw_reproj[seg]),
        confidence: out.raw_conf[seg] + tf * (out.raw_conf[seg + 1] - out.raw_conf[seg]),
    };
    Ok(())
}

/// Drops every branch that lies mostly on a longer one; compacts the rest. Returns the number
/// dropped.
fn merge_duplicates(out: &mut Reconstruction, params: &ReconstructParams) -> u32 {
    let nb = out.num_branches();
    out.keep[..nb].fill(true);
    let d2max = params.merge_distance_mm * params.merge_distance_mm;
    let mut merged = 0;
    for i in 0..nb {
        let bi = out.branches[i];
        for j in 0..nb {
            let bj = out.branches[j];
            // Compare with longer kept branches only (ties broken by index).
            if i == j || !out.keep[j] || (bj.len, j) < (bi.len, i) {
                continue;
            }
            let pj = &out.points[bj.first as usize..(bj.first + bj.len) as usize];
            let pi = &out.points[bi.first as usize..(bi.first + bi.len) as usize];
            let mut on = 0usize;
            for p in pi {
                let near = pj.iter().any(|q| {
                    let d = [
                        p.x_mm[0] - q.x_mm[0],
                        p.x_mm[1] - q.x_mm[1],
                        p.x_mm[2] - q.x_mm[2],
                    ];
                    d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= d2max
                });
                on += usize::from(near);
            }
            if on as f32 >= params.merge_fraction * pi.len() as f32 {
                out.keep[i] = false;
                merged += 1;
                break;
            }
        }
    }
    if merged == 0 {
        return 0;
    }
    let mut nbr = 0usize;
    let mut np = 0usize;
    for i in 0..nb {
        if !out.keep[i] {
            continue;
        }
        let b = out.branches[i];
        let (f, l) = (b.first as usize, b.len as usize);
        out.points.copy_within(f..f + l, np);
        out.branches[nbr] = ReconBranch {
            first: np as u32,
            ..b
        };
        np += l;
        nbr += 1;
    }
    out.n_branches = nbr as u32;
    out.n_points = np as u32;
    merged
}

/// Most points of one bridge ([`ReconstructParams::bridge_max_mm`] over the spacing, at most).
pub const MAX_BRIDGE_POINTS: usize = 32;

/// Whether pixel `q` lies within half the width (and a pixel) of a point of path `i` or `j` of
/// `set`.
fn on_paths(set: &PathSet, [i, j]: [usize; 2], q: [f64; 2]) -> bool {
    [i, j].into_iter().any(|k| {
        set.path(k).iter().zip(set.widths(k)).any(|(p, &w)| {
            let (du, dv) = (q[0] - f64::from(p[0]), q[1] - f64::from(p[1]));
            let r = 0.5 * f64::from(w.max(1.0)) + 1.0;
            du * du + dv * dv <= r * r
        })
    })
}

/// Pixel of world point `x` in `cam`, `None` behind the source.
fn pixel(cam: &Camera, x: &[f64; 3]) -> Option<[f64; 2]> {
    cam.project(&nalgebra::Point3::new(x[0], x[1], x[2]))
        .ok()
        .map(|p| [p.x, p.y])
}

/// A free end of branch `i`: its point, the branch's direction there (outwards), the end point.
#[derive(Clone, Copy)]
struct End {
    x: [f64; 3],
    dir: [f64; 3],
    point: ReconPoint,
}

/// The end of branch `i` (`at_start`: its first point) with its outward direction over about
/// `back` points; `None` for a branch of one point or a degenerate direction.
fn branch_end(out: &Reconstruction, i: usize, at_start: bool, back: usize) -> Option<End> {
    let b = out.branches[i];
    let (f, n) = (b.first as usize, b.len as usize);
    if n < 2 {
        return None;
    }
    let (end, from) = if at_start {
        (f, f + back.min(n - 1))
    } else {
        (f + n - 1, f + n - 1 - back.min(n - 1))
    };
    let x = out.points[end].x_mm.map(f64::from);
    let o = out.points[from].x_mm.map(f64::from);
    let d = [x[0] - o[0], x[1] - o[1], x[2] - o[2]];
    let len = libm::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    (len > 0.0).then(|| End {
        x,
        dir: d.map(|c| c / len),
        point: out.points[end],
    })
}

/// The points of the branches other than `i`, in order, each with its branch.
fn other_points<'a>(
    branches: &'a [ReconBranch],
    points: &'a [ReconPoint],
    i: usize,
) -> impl Iterator<Item = (usize, [f64; 3])> + 'a {
    branches
        .iter()
        .enumerate()
        .filter(move |&(j, _)| j != i)
        .flat_map(move |(j, b)| {
            points[b.first as usize..(b.first + b.len) as usize]
                .iter()
                .map(move |p| (j, p.x_mm.map(f64::from)))
        })
}

/// The first nearest of `points` (each with its branch) to `x`: (distance, branch, point);
/// infinitely far when there is none.
fn nearest_of(
    points: impl Iterator<Item = (usize, [f64; 3])>,
    x: &[f64; 3],
) -> (f64, usize, [f64; 3]) {
    let mut best = (f64::INFINITY, usize::MAX, [0.0; 3]);
    for (j, q) in points {
        let dd = dist(x, &q);
        if dd < best.0 {
            best = (dd, j, q);
        }
    }
    best
}

/// The nearest point of a branch other than `i` to `x`: (distance, branch, point).
fn nearest_point_other(out: &Reconstruction, i: usize, x: &[f64; 3]) -> (f64, usize, [f64; 3]) {
    nearest_of(other_points(out.branches(), &out.points, i), x)
}

/// Whether the `k` points `at(1..=k)` of a bridge between branches `i` and `j` re-project onto
/// the two branches' paths in both views.
fn bridge_on_paths(
    out: &Reconstruction,
    paths: [&PathSet; 2],
    geom: &BiplaneGeometry,
    (i, j): (usize, usize),
    k: usize,
    at: impl Fn(usize) -> [f64; 3],
) -> bool {
    let (bi, bj) = (out.branches[i], out.branches[j]);
    let ids = [
        [usize::from(bi.path_a), usize::from(bj.path_a)],
        [usize::from(bi.path_b), usize::from(bj.path_b)],
    ];
    (1..=k).all(|s| {
        let q = at(s);
        [(&geom.a, 0usize), (&geom.b, 1)]
            .into_iter()
            .all(|(cam, v)| pixel(cam, &q).is_some_and(|px| on_paths(paths[v], ids[v], px)))
    })
}

/// Inserts the `k` points `at(1..=k)` (from the end outwards) at the start (`at_start`, so
/// that the branch stays ordered) or after the end of branch `i`.
fn insert_bridge(
    out: &mut Reconstruction,
    i: usize,
    at_start: bool,
    end: &End,
    (k, step_mm): (usize, f64),
    at: impl Fn(usize) -> [f64; 3],
) -> Result<(), ReconstructError> {
    let total = out.n_points as usize;
    if total + k > MAX_RECON_POINTS {
        return Err(ReconstructError::CapacityExceeded);
    }
    let b = out.branches[i];
    let (f, n) = (b.first as usize, b.len as usize);
    let slot0 = if at_start { f } else { f + n };
    out.points.copy_within(slot0..total, slot0 + k);
    for s in 1..=k {
        // At the start the bridge's far end comes first.
        let slot = if at_start {
            slot0 + k - s
        } else {
            slot0 + s - 1
        };
        out.points[slot] = ReconPoint {
            x_mm: to_f32(&at(s)),
            reproj_px: end.point.reproj_px,
            confidence: 0.5 * end.point.confidence,
        };
    }
    out.n_points += k as u32;
    out.branches[i].len += k as u32;
    out.branches[i].length_mm += (k as f64 * step_mm) as f32;
    let nb = out.num_branches();
    for bl in out.branches[i + 1..nb].iter_mut() {
        bl.first += k as u32;
    }
    Ok(())
}

/// Bridges the free ends of branches where a branch leaves its parent (see
/// [`ReconstructParams::bridge_max_mm`]), in two passes. First a free end is continued straight
/// in its direction (over its last 2 mm) until it comes within `bridge_reach_mm` of another
/// branch. Then an end still free and within `bridge_gap_mm` of another branch is joined to that
/// branch's nearest point by a straight segment (the parent's pieces cut at a junction, each
/// bent towards the other vessels). Every bridge must re-project onto the two branches' paths in
/// both views. Returns the number of
/// bridges. An end within `merge_distance_mm` of another branch is not free. Points of the
/// bridges take the end's re-projection error and half its confidence (they are not
/// triangulated).
fn bridge_ends(
    out: &mut Reconstruction,
    paths: [&PathSet; 2],
    geom: &BiplaneGeometry,
    params: &ReconstructParams,
) -> Result<u32, ReconstructError> {
    let spacing = f64::from(params.spacing_mm);
    let reach = f64::from(params.bridge_reach_mm);
    let max_len = f64::from(params.bridge_max_mm);
    let steps = ((max_len / spacing) as usize).min(MAX_BRIDGE_POINTS);
    let free = f64::from(params.merge_distance_mm);
    // Points back from the end over which its direction is taken: about 2 mm.
    let back = ((2.0 / spacing) as usize).max(1);
    let mut bridges = 0;
    // Pass 1: free ends that point at another branch.
    for i in 0..out.num_branches() {
        for at_start in [true, false] {
            let Some(e) = branch_end(out, i, at_start, back) else {
                continue;
            };
            // The other branches' points that a step can come within reach of, in order, into
            // the triangulation's scratch (free by now); the nearest of all on the way.
            let r = max_len + reach;
            let (mut c, mut d0, mut overflow) = (0usize, f64::INFINITY, false);
            let nb = out.num_branches();
            for (j, q) in other_points(&out.branches[..nb], &out.points, i) {
                let dd = dist(&e.x, &q);
                d0 = d0.min(dd);
                if dd <= r {
                    if c == MAX_MATCHES {
                        overflow = true;
                    } else {
                        (out.raw[c], out.raw_arc[c]) = (q, j as f64);
                        c += 1;
                    }
                }
            }
            if d0 <= free || d0 > r {
                continue;
            }
            let near = |out: &Reconstruction, x: &[f64; 3]| {
                let (d, j, _) = if overflow {
                    nearest_point_other(out, i, x)
                } else {
                    let near = out.raw[..c].iter().zip(&out.raw_arc[..c]);
                    nearest_of(near.map(|(&q, &j)| (j as usize, q)), x)
                };
                (d, j)
            };
            let at = |s: usize| {
                let t = s as f64 * spacing;
                [
                    e.x[0] + t * e.dir[0],
                    e.x[1] + t * e.dir[1],
                    e.x[2] + t * e.dir[2],
                ]
            };
            let mut k = 0usize;
            let mut target = None;
            while k < steps {
                k += 1;
                let (dq, j) = near(out, &at(k));
                if dq <= reach {
                    target = Some(j);
                    break;
                }
            }
            let Some(j) = target else {
                continue;
            };
            if !bridge_on_paths(out, paths, geom, (i, j), k, at) {
                continue;
            }
            insert_bridge(out, i, at_start, &e, (k, spacing), at)?;
            bridges += 1;
        }
    }
    // Pass 2: gaps shorter than `bridge_gap_mm`, to the nearest point of another branch.
    let gap = f64::from(params.bridge_gap_mm);
    for i in 0..out.num_branches() {
        for at_start in [true, false] {
            let Some(e) = branch_end(out, i, at_start, back) else {
                continue;
            };
            let (d0, j, q) = nearest_point_other(out, i, &e.x);
            if d0 <= free || d0 > gap {
                continue;
            }
            // Evenly spaced points strictly between the end and that point.
            let m = (libm::round(d0 / spacing) as usize).clamp(1, MAX_BRIDGE_POINTS + 1);
            let k = m - 1;
            let at = |s: usize| {
                let t = s as f64 / m as f64;
                [
                    e.x[0] + t * (q[0] - e.x[0]),
                    e.x[1] + t * (q[1] - e.x[1]),
                    e.x[2] + t * (q[2] - e.x[2]),
                ]
            };
            if k == 0 || !bridge_on_paths(out, paths, geom, (i, j), k, at) {
                continue;
            }
            insert_bridge(out, i, at_start, &e, (k, d0 / m as f64), at)?;
            bridges += 1;
        }
    }
    Ok(bridges)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Camera;
    use crate::paths::NodeKind;
    use std::boxed::Box;
    use std::vec::Vec;

    fn k(f: f64) -> [[f64; 3]; 3] {
        [[f, 0.0, 128.0], [0.0, f, 128.0], [0.0, 0.0, 1.0]]
    }

    /// Perpendicular biplane: A looks along +z, B along +x (about 2 px per mm at the centre).
    fn geometry() -> BiplaneGeometry {
        let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        let a = Camera::new(k(1000.0), id, [0.0, 0.0, 500.0]).unwrap();
        let b = Camera::new(
            k(1000.0),
            [[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]],
            [0.0, 0.0, 500.0],
        )
        .unwrap();
        BiplaneGeometry { a, b }
    }

    /// Points every 0.5 mm from `p` to `q` (both included).
    fn line(p: [f64; 3], q: [f64; 3]) -> Vec<[f64; 3]> {
        let n = (dist(&p, &q) / 0.5).round() as usize;
        (0..=n)
            .map(|s| {
                let t = s as f64 / n as f64;
                [0, 1, 2].map(|c| p[c] + t * (q[c] - p[c]))
            })
            .collect()
    }

    /// A reconstruction of the given 3D branches (branch `i` from path `i` in both views), and
    /// the two views' paths: the projections of `paths_3d` (one pixel apart at most), `width_px`
    /// wide.
    fn scene(
        branches: &[Vec<[f64; 3]>],
        paths_3d: &[Vec<[f64; 3]>],
        width_px: f32,
    ) -> (Box<Reconstruction>, [Box<PathSet>; 2]) {
        let g = geometry();
        let mut out = Box::new(Reconstruction::new());
        for (i, b) in branches.iter().enumerate() {
            let first = out.n_points;
            for (j, x) in b.iter().enumerate() {
                out.points[first as usize + j] = ReconPoint {
                    x_mm: to_f32(x),
                    reproj_px: 0.1,
                    confidence: 0.8,
                };
            }
            out.branches[i] = ReconBranch {
                first,
                len: b.len() as u32,
                pair: i as u16,
                path_a: i as u16,
                path_b: i as u16,
                length_mm: 0.5 * (b.len() - 1) as f32,
                mean_reproj_px: 0.1,
            };
            out.n_points += b.len() as u32;
            out.n_branches += 1;
        }
        let sets = [&g.a, &g.b].map(|cam| {
            let mut set = Box::new(PathSet::new());
            for p in paths_3d {
                let px: Vec<[f32; 2]> = p
                    .iter()
                    .map(|x| pixel(cam, x).unwrap().map(|c| c as f32))
                    .collect();
                let i = set
                    .push(&px, NodeKind::Junction, NodeKind::Endpoint)
                    .unwrap();
                set.widths_mut(i).fill(width_px);
            }
            set
        });
        (out, sets)
    }

    fn min_dist(out: &Reconstruction, x: &[f64; 3]) -> f64 {
        out.all_points()
            .iter()
            .map(|p| dist(x, &p.x_mm.map(f64::from)))
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn a_branch_that_starts_short_of_its_parent_is_bridged_to_it_along_its_direction() {
        // The parent along y; the branch leaves it at the origin at 45 degrees in x-y and was
        // reconstructed from 4 mm out. The paths of both views run to the junction.
        let parent = line([0.0, -20.0, 0.0], [0.0, 20.0, 0.0]);
        let s = 4.0 / 2f64.sqrt();
        let branch_full = line([0.0, 0.0, 0.0], [14.0, 14.0, 0.0]);
        let branch = line([s, s, 0.0], [14.0, 14.0, 0.0]);
        let (mut out, [pa, pb]) = scene(
            &[parent.clone(), branch.clone()],
            &[parent, branch_full],
            4.0,
        );
        let before = out.all_points().len();
        let n = bridged(&mut out, [&pa, &pb], &ReconstructParams::default());
        assert_eq!(n, 1);
        let bp = out.branch_points(1);
        assert!(bp.len() > branch.len(), "{} points", bp.len());
        // The branch now starts within the reach of the parent, every point on its line.
        let first = bp[0].x_mm.map(f64::from);
        assert!(dist(&first, &[0.0, 0.0, 0.0]) <= 1.0 + 1e-6, "{first:?}");
        for p in &bp[..bp.len() - branch.len()] {
            let x = p.x_mm.map(f64::from);
            assert!((x[0] - x[1]).abs() < 1e-3 && x[2].abs() < 1e-3, "{x:?}");
            assert_eq!(p.confidence, 0.4);
        }
        // The truth's first millimetres are covered now.
        for t in [0.5, 1.5, 2.5] {
            let x = [t / 2f64.sqrt(), t / 2f64.sqrt(), 0.0];
            assert!(min_dist(&out, &x) < 1.0, "{t}");
        }
        assert_eq!(out.all_points().len(), before + (bp.len() - branch.len()));
        assert_eq!(out.branch_points(0).len(), 81, "the parent is unchanged");
    }

    #[test]
    fn a_parent_cut_at_a_junction_is_joined_across_the_gap() {
        // The parent cut into two pieces 2 mm apart: the upper piece's end steps on until the
        // lower piece is within reach (1 mm), two points.
        let whole = line([0.0, -20.0, 0.0], [0.0, 20.0, 0.0]);
        let upper = line([0.0, -20.0, 0.0], [0.0, -1.0, 0.0]);
        let lower = line([0.0, 1.0, 0.0], [0.0, 20.0, 0.0]);
        let (mut out, [pa, pb]) = scene(&[upper.clone(), lower], &[whole.clone(), whole], 4.0);
        let n = bridged(&mut out, [&pa, &pb], &ReconstructParams::default());
        assert_eq!(n, 1);
        assert!(min_dist(&out, &[0.0, 0.0, 0.0]) < 0.3);
        assert_eq!(out.branch_points(0).len(), upper.len() + 2);
        assert_eq!(
            out.branch_points(1).len(),
            39,
            "the lower piece is no longer free"
        );
        // Ordered: the bridge follows the upper piece's end.
        let p = out.branch_points(0);
        assert!(p.windows(2).all(|w| w[1].x_mm[1] > w[0].x_mm[1]));
    }

    #[test]
    fn no_bridge_where_the_views_show_no_vessel_between_or_when_turned_off() {
        // A branch whose end points at the parent 4 mm away, but whose paths stop at the
        // branch's end in both views: nothing between them to bridge over.
        let parent = line([0.0, -20.0, 0.0], [0.0, 20.0, 0.0]);
        let s = 4.0 / 2f64.sqrt();
        let branch = line([s, s, 0.0], [14.0, 14.0, 0.0]);
        let (mut out, [pa, pb]) = scene(
            &[parent.clone(), branch.clone()],
            &[parent.clone(), branch.clone()],
            2.0,
        );
        let params = ReconstructParams::default();
        assert_eq!(bridged(&mut out, [&pa, &pb], &params), 0);
        // Turned off: no bridge even where the paths allow one.
        let full = line([0.0, 0.0, 0.0], [14.0, 14.0, 0.0]);
        let (mut out, [pa, pb]) = scene(&[parent.clone(), branch], &[parent, full], 4.0);
        let off = ReconstructParams {
            bridge_max_mm: 0.0,
            ..params
        };
        let before = out.all_points().len();
        assert!(off.valid());
        assert_eq!(bridged(&mut out, [&pa, &pb], &off), 0);
        assert_eq!(out.all_points().len(), before);
    }

    /// What [`reconstruct`] runs after the merge, in the test's geometry.
    fn bridged(out: &mut Reconstruction, paths: [&PathSet; 2], params: &ReconstructParams) -> u32 {
        if params.bridge_max_mm > 0.0 {
            bridge_ends(out, paths, &geometry(), params).unwrap()
        } else {
            0
        }
    }
}

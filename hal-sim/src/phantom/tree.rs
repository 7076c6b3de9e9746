//! 3D vessel trees: random trees by kind, and the common tree type the renderer draws.
//!
//! Trees are in world millimetres, centred on the origin (the C-arm's isocentre sits at
//! [`super::carm::CArmParams::iso_offset_mm`]). Branch points are spaced at most
//! [`TreeParams::step_mm`] apart so the renderer's straight tube segments follow the curve.

use super::rng::Rng;
use nalgebra::{Unit, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// The kind of a simulated case.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    /// Paper A's tube phantom: a large main vessel with two branches, constant radius.
    Phantom,
    /// A coronary-like tree: 4-8 branches on a heart-sized surface, radii 2.0 to 0.5 mm,
    /// branching angles 30-70 deg, with overlaps and foreshortening.
    Coronary,
    /// A mouse-like tree: many vessels 1-3 px wide, low contrast.
    Thin,
    /// A tree read from a centerline file.
    File,
}

impl Kind {
    /// The lowercase name used on the command line and in `case.json`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Phantom => "phantom",
            Self::Coronary => "coronary",
            Self::Thin => "thin",
            Self::File => "file",
        }
    }
}

/// One branch: an ordered polyline with a radius per point.
#[derive(Debug, Clone, PartialEq)]
pub struct Branch {
    /// Centerline points, millimetres, in order from the branch's start.
    pub points: Vec<Vector3<f64>>,
    /// Lumen radius at each point, millimetres.
    pub radii: Vec<f64>,
    /// `(parent branch, point index in the parent)` where this branch leaves its parent.
    pub parent: Option<(usize, usize)>,
}

/// A vessel tree: branches in drawing order (a parent before its children).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct VesselTree {
    /// The branches.
    pub branches: Vec<Branch>,
}

impl VesselTree {
    /// Number of centerline points over all branches.
    pub fn point_count(&self) -> usize {
        self.branches.iter().map(|b| b.points.len()).sum()
    }

    /// Mean of all centerline points (the origin for an empty tree).
    pub fn centroid(&self) -> Vector3<f64> {
        let n = self.point_count();
        if n == 0 {
            return Vector3::zeros();
        }
        let s: Vector3<f64> = self.branches.iter().flat_map(|b| b.points.iter()).sum();
        s / n as f64
    }

    /// Centre of the axis-aligned bounding box of all points.
    pub fn bbox_centre(&self) -> Vector3<f64> {
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for p in self.branches.iter().flat_map(|b| b.points.iter()) {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        if lo.x.is_finite() {
            (lo + hi) / 2.0
        } else {
            Vector3::zeros()
        }
    }

    /// Moves every point by `d` millimetres.
    pub fn translate(&mut self, d: Vector3<f64>) {
        for p in self.branches.iter_mut().flat_map(|b| b.points.iter_mut()) {
            *p += d;
        }
    }

    /// Arc length from the tree's root to every point (the contrast front's arrival distance),
    /// millimetres, one `Vec` per branch.
    pub fn arrival_distance(&self) -> Vec<Vec<f64>> {
        let mut out: Vec<Vec<f64>> = Vec::with_capacity(self.branches.len());
        for b in &self.branches {
            let start = match b.parent {
                Some((pb, pi)) if pb < out.len() => out[pb].get(pi).copied().unwrap_or(0.0),
                _ => 0.0,
            };
            let mut d = Vec::with_capacity(b.points.len());
            let mut acc = start;
            for (i, p) in b.points.iter().enumerate() {
                if i > 0 {
                    acc += (p - b.points[i - 1]).norm();
                }
                d.push(acc);
            }
            out.push(d);
        }
        out
    }

    /// Splits every segment longer than `step_mm` by linear interpolation of points and radii.
    pub fn resample(&mut self, step_mm: f64) {
        if !(step_mm > 0.0) {
            return;
        }
        for bi in 0..self.branches.len() {
            let b = &self.branches[bi];
            let mut pts = Vec::new();
            let mut rad = Vec::new();
            let mut map = Vec::with_capacity(b.points.len());
            for i in 0..b.points.len() {
                if i > 0 {
                    let (p0, p1) = (b.points[i - 1], b.points[i]);
                    let n = ((p1 - p0).norm() / step_mm).ceil().max(1.0) as usize;
                    for k in 1..n {
                        let t = k as f64 / n as f64;
                        pts.push(p0.lerp(&p1, t));
                        rad.push(b.radii[i - 1] + t * (b.radii[i] - b.radii[i - 1]));
                    }
                }
                map.push(pts.len());
                pts.push(b.points[i]);
                rad.push(b.radii[i]);
            }
            self.branches[bi].points = pts;
            self.branches[bi].radii = rad;
            // Children keep pointing at the same physical point of this parent.
            for c in self.branches.iter_mut() {
                if let Some((pb, pi)) = c.parent.as_mut() {
                    if *pb == bi {
                        *pi = map.get(*pi).copied().unwrap_or(0);
                    }
                }
            }
        }
    }
}

/// Parameters of the random tree generators.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TreeParams {
    /// Spacing of centerline points, millimetres (default 0.5: about one pixel at the isocentre).
    pub step_mm: f64,
    /// Semi-axes of the heart surface the coronary tree lies on, millimetres (default 50, 42, 46:
    /// an adult heart is about 12 x 8 x 9 cm).
    pub heart_semi_axes_mm: [f64; 3],
    /// Coronary: radius at the tree's root, millimetres (default 2.0, from the issue).
    pub root_radius_mm: f64,
    /// Coronary: smallest radius at branch ends, millimetres (default 0.5).
    pub tip_radius_mm: f64,
    /// Coronary: branching angle range, degrees (default 30-70).
    pub branch_angle_deg: [f64; 2],
    /// Thin: vessel width range in pixels at the isocentre (default 1.2-3.0, the issue's 1-3 px
    /// with margin so the thinnest still covers half a pixel).
    pub thin_width_px: [f64; 2],
    /// Phantom: radius of the main tube and of its two branches, millimetres (default 3.0, 2.0).
    pub phantom_radii_mm: [f64; 2],
}

impl Default for TreeParams {
    fn default() -> Self {
        Self {
            step_mm: 0.5,
            heart_semi_axes_mm: [50.0, 42.0, 46.0],
            root_radius_mm: 2.0,
            tip_radius_mm: 0.5,
            branch_angle_deg: [30.0, 70.0],
            thin_width_px: [1.2, 3.0],
            phantom_radii_mm: [3.0, 2.0],
        }
    }
}

fn any_perpendicular(v: &Vector3<f64>) -> Vector3<f64> {
    let c = if v.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    v.cross(&c).normalize()
}

fn rotate(v: &Vector3<f64>, axis: &Vector3<f64>, angle: f64) -> Vector3<f64> {
    UnitQuaternion::from_axis_angle(&Unit::new_normalize(*axis), angle) * v
}

/// A walker that follows an ellipsoid's surface (`semi` = semi-axes) or free space (`None`).
struct Walk<'a> {
    rng: &'a mut Rng,
    semi: Option<Vector3<f64>>,
    step: f64,
    /// Standard deviation of the turn per step, radians.
    turn_sd: f64,
}

impl Walk<'_> {
    fn surface_normal(&self, p: &Vector3<f64>) -> Option<Vector3<f64>> {
        self.semi.map(|s| {
            Vector3::new(p.x / (s.x * s.x), p.y / (s.y * s.y), p.z / (s.z * s.z)).normalize()
        })
    }

    fn to_surface(&self, p: Vector3<f64>) -> Vector3<f64> {
        match self.semi {
            Some(s) => {
                let q = Vector3::new(p.x / s.x, p.y / s.y, p.z / s.z);
                let n = q.norm();
                if n > 0.0 {
                    p / n
                } else {
                    p
                }
            }
            None => p,
        }
    }

    /// Walks `length` mm from `start` along `dir`, radius going linearly from `r0` to `r1`.
    fn run(
        &mut self,
        start: Vector3<f64>,
        dir: Vector3<f64>,
        length: f64,
        r0: f64,
        r1: f64,
    ) -> (Vec<Vector3<f64>>, Vec<f64>) {
        let n = (length / self.step).ceil().max(2.0) as usize;
        let mut p = self.to_surface(start);
        let mut d = dir.normalize();
        let mut bend = 0.0;
        let mut pts = Vec::with_capacity(n + 1);
        let mut rad = Vec::with_capacity(n + 1);
        for i in 0..=n {
            pts.push(p);
            rad.push(r0 + (r1 - r0) * i as f64 / n as f64);
            // The turn rate itself wanders, giving smooth curves rather than jitter.
            bend = 0.9 * bend + self.turn_sd * self.rng.normal();
            match self.surface_normal(&p) {
                Some(nrm) => {
                    d = rotate(&d, &nrm, bend);
                    d = (d - nrm * d.dot(&nrm)).normalize();
                }
                None => {
                    let axis = any_perpendicular(&d);
                    let axis = rotate(&axis, &d, self.rng.range(0.0, std::f64::consts::TAU));
                    d = rotate(&d, &axis, bend);
                }
            }
            p = self.to_surface(p + d * self.step);
        }
        (pts, rad)
    }
}

/// Picks an attachment point on a random existing branch (away from its ends) and the child's
/// start direction at `angle` from the parent's tangent.
fn attach(
    rng: &mut Rng,
    tree: &VesselTree,
    angle: f64,
    normal_of: &dyn Fn(&Vector3<f64>) -> Vector3<f64>,
) -> Option<(usize, usize, Vector3<f64>)> {
    let bi = rng.int(0, tree.branches.len().saturating_sub(1));
    let b = tree.branches.get(bi)?;
    let n = b.points.len();
    if n < 12 {
        return None;
    }
    let pi = rng.int(n / 10, n * 7 / 10);
    let tangent = (b.points[pi + 1] - b.points[pi - 1]).normalize();
    let nrm = normal_of(&b.points[pi]);
    Some((bi, pi, rotate(&tangent, &nrm, rng.sign() * angle)))
}

/// A child branch starts at the parent's wall, not its axis, so the renderer does not count the
/// overlap of the two lumens twice.
fn add_child(
    tree: &mut VesselTree,
    walk: &mut Walk,
    (bi, pi, dir): (usize, usize, Vector3<f64>),
    length: f64,
    r_end: f64,
    r_ratio: f64,
) {
    let parent = &tree.branches[bi];
    let (p, rp) = (parent.points[pi], parent.radii[pi]);
    let r0 = (rp * r_ratio).max(r_end);
    let (pts, rad) = walk.run(p + dir * rp, dir, length, r0, r_end);
    tree.branches.push(Branch {
        points: pts,
        radii: rad,
        parent: Some((bi, pi)),
    });
}

/// Generates a coronary-like tree: a trunk of 110-150 mm and 3-7 side branches of 40-90 mm on an
/// ellipsoidal heart surface.
pub fn coronary(rng: &mut Rng, p: &TreeParams) -> VesselTree {
    let semi = Vector3::from(p.heart_semi_axes_mm);
    let mut tree = VesselTree::default();
    // Start on the upper (cranial, +y) cap and head around the heart.
    let theta = rng.range(0.25, 0.6);
    let phi = rng.range(0.0, std::f64::consts::TAU);
    let start = Vector3::new(
        semi.x * theta.sin() * phi.cos(),
        semi.y * theta.cos(),
        semi.z * theta.sin() * phi.sin(),
    );
    let mut walk = Walk {
        rng,
        semi: Some(semi),
        step: p.step_mm,
        turn_sd: 0.02,
    };
    let nrm0 = walk.surface_normal(&start).unwrap_or(Vector3::y());
    let down = (-Vector3::y() - nrm0 * (-nrm0.y)).normalize();
    let dir = rotate(&down, &nrm0, walk.rng.range(-0.8, 0.8));
    let trunk_len = walk.rng.range(110.0, 150.0);
    let (pts, rad) = walk.run(
        start,
        dir,
        trunk_len,
        p.root_radius_mm,
        p.root_radius_mm * 0.5,
    );
    tree.branches.push(Branch {
        points: pts,
        radii: rad,
        parent: None,
    });
    let children = walk.rng.int(3, 7);
    let normal_of = |q: &Vector3<f64>| {
        Vector3::new(
            q.x / (semi.x * semi.x),
            q.y / (semi.y * semi.y),
            q.z / (semi.z * semi.z),
        )
        .normalize()
    };
    let mut tries = 0;
    while tree.branches.len() < children + 1 && tries < 64 {
        tries += 1;
        let angle = walk
            .rng
            .range(p.branch_angle_deg[0], p.branch_angle_deg[1])
            .to_radians();
        if let Some(a) = attach(walk.rng, &tree, angle, &normal_of) {
            if tree.branches[a.0].radii[a.1] < p.tip_radius_mm * 1.6 {
                continue;
            }
            let len = walk.rng.range(40.0, 90.0);
            let ratio = walk.rng.range(0.6, 0.8);
            add_child(&mut tree, &mut walk, a, len, p.tip_radius_mm, ratio);
        }
    }
    tree
}

/// Generates paper A's phantom: a gently curved main tube of 100-120 mm with two branches of
/// 45-60 mm leaving at 35-55 deg, constant radii. The branches lie in one plane through the tube
/// (a flat phantom) whose orientation about the tube is drawn uniformly, so a case may show the
/// plane face-on, oblique or edge-on to either view, as a phantom placed on the table by hand does.
pub fn phantom(rng: &mut Rng, p: &TreeParams) -> VesselTree {
    let [r_main, r_branch] = p.phantom_radii_mm;
    let dir = Vector3::new(rng.range(-0.3, 0.3), -1.0, rng.range(-0.3, 0.3)).normalize();
    let len = rng.range(100.0, 120.0);
    let mut walk = Walk {
        rng,
        semi: None,
        step: p.step_mm,
        turn_sd: 0.004,
    };
    let mut tree = VesselTree::default();
    let (pts, rad) = walk.run(-dir * len / 2.0, dir, len, r_main, r_main);
    let n = pts.len();
    tree.branches.push(Branch {
        points: pts,
        radii: rad,
        parent: None,
    });
    let roll = walk.rng.range(0.0, core::f64::consts::PI);
    let side = rotate(&any_perpendicular(&dir), &dir, roll);
    for (k, frac) in [(1.0, 0.35), (-1.0, 0.6)] {
        let pi = (n as f64 * frac) as usize;
        let angle = walk.rng.range(35.0, 55.0).to_radians();
        let axis = dir.cross(&side);
        let tangent =
            (tree.branches[0].points[pi + 1] - tree.branches[0].points[pi - 1]).normalize();
        let bdir = rotate(&tangent, &axis, k * angle);
        let blen = walk.rng.range(45.0, 60.0);
        add_child(
            &mut tree,
            &mut walk,
            (0, pi, bdir),
            blen,
            r_branch,
            r_branch / r_main,
        );
    }
    tree
}

/// Generates a mouse-like tree of 8-14 thin, tortuous branches whose widths are
/// [`TreeParams::thin_width_px`] at `mm_per_px` (the pixel size at the isocentre).
pub fn thin(rng: &mut Rng, p: &TreeParams, mm_per_px: f64) -> VesselTree {
    let r_max = p.thin_width_px[1] * mm_per_px / 2.0;
    let r_min = p.thin_width_px[0] * mm_per_px / 2.0;
    // The field of view at the isocentre is about 256 px; the tree spans about half of it.
    let span = 120.0 * mm_per_px;
    let dir = Vector3::new(rng.range(-0.4, 0.4), -1.0, rng.range(-0.4, 0.4)).normalize();
    let mut walk = Walk {
        rng,
        semi: None,
        step: p.step_mm.min(mm_per_px),
        turn_sd: 0.03,
    };
    let mut tree = VesselTree::default();
    let (pts, rad) = walk.run(
        -dir * span / 2.0,
        dir,
        span * 1.1,
        r_max,
        (r_max + r_min) / 2.0,
    );
    tree.branches.push(Branch {
        points: pts,
        radii: rad,
        parent: None,
    });
    let count = walk.rng.int(8, 14);
    let mut tries = 0;
    while tree.branches.len() < count && tries < 64 {
        tries += 1;
        let angle = walk.rng.range(30.0, 80.0).to_radians();
        let a = {
            let t = &tree;
            let bi = walk.rng.int(0, t.branches.len() - 1);
            let b = &t.branches[bi];
            let n = b.points.len();
            if n < 12 || b.radii[n / 2] < r_min * 1.05 {
                continue;
            }
            let pi = walk.rng.int(n / 10, n * 7 / 10);
            let tangent = (b.points[pi + 1] - b.points[pi - 1]).normalize();
            let axis = rotate(
                &any_perpendicular(&tangent),
                &tangent,
                walk.rng.range(0.0, std::f64::consts::TAU),
            );
            (bi, pi, rotate(&tangent, &axis, angle))
        };
        let len = walk.rng.range(0.3, 0.6) * span;
        add_child(&mut tree, &mut walk, a, len, r_min, 0.8);
    }
    tree
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coronary_meets_the_issue() {
        for seed in 0..20 {
            let t = coronary(&mut Rng::new(seed), &TreeParams::default());
            assert!(
                (4..=8).contains(&t.branches.len()),
                "{} branches",
                t.branches.len()
            );
            let rmax = t
                .branches
                .iter()
                .flat_map(|b| b.radii.iter())
                .fold(0.0f64, |a, &b| a.max(b));
            let rmin = t
                .branches
                .iter()
                .flat_map(|b| b.radii.iter())
                .fold(9.0f64, |a, &b| a.min(b));
            assert!(
                (rmax - 2.0).abs() < 1e-9 && rmin >= 0.5 - 1e-9,
                "{rmin}..{rmax}"
            );
        }
    }

    /// The flat phantom's branch plane is turned at random about the tube: over seeds, its normal
    /// points along the antero-posterior axis (plane face-on to an AP view) in some cases and
    /// across it (edge-on) in others, instead of always the same way.
    #[test]
    fn phantom_plane_orientation_varies_over_seeds() {
        let mut along_ap = Vec::new();
        for seed in 0..24 {
            let t = phantom(&mut Rng::new(seed), &TreeParams::default());
            let trunk = &t.branches[0].points;
            let branch = &t.branches[1].points;
            let d0 = (trunk[trunk.len() - 1] - trunk[0]).normalize();
            let d1 = (branch[branch.len() - 1] - branch[0]).normalize();
            let normal = d0.cross(&d1).normalize();
            along_ap.push(normal.z.abs());
        }
        let lo = along_ap.iter().copied().fold(1.0f64, f64::min);
        let hi = along_ap.iter().copied().fold(0.0f64, f64::max);
        let oblique = along_ap
            .iter()
            .filter(|&&a| (0.3..0.8).contains(&a))
            .count();
        assert!(lo < 0.3 && hi > 0.8 && oblique >= 4, "{along_ap:?}");
    }

    #[test]
    fn resample_keeps_ends_and_parents() {
        let mut t = phantom(&mut Rng::new(1), &TreeParams::default());
        let before: Vec<_> = t
            .branches
            .iter()
            .map(|b| b.parent.map(|(pb, pi)| t.branches[pb].points[pi]))
            .collect();
        t.resample(0.1);
        for (b, p) in t.branches.iter().zip(before) {
            if let (Some((pb, pi)), Some(q)) = (b.parent, p) {
                assert!((t.branches[pb].points[pi] - q).norm() < 1e-12);
            }
            assert!(b
                .points
                .windows(2)
                .all(|w| (w[1] - w[0]).norm() <= 0.1 + 1e-9));
        }
    }
}

//! Synthetic vessel trees with exact ground truth, projected into biplane views and rasterised
//! into pixel paths the way a skeleton graph would deliver them (split at bifurcations and at 2D
//! crossings, arbitrary path order and direction). No images are involved.
#![allow(dead_code)]

use nalgebra::{Matrix3, Point3, Vector3};
use vesselnav_core::geometry::{BiplaneGeometry, Camera};
use vesselnav_core::paths::{NodeKind, PathSet};
use vesselnav_core::reconstruct::Reconstruction;

/// Dense sampling step of the true curves, mm.
pub const STEP_MM: f64 = 0.1;

/// A small deterministic generator (SplitMix64).
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn unit(&mut self) -> Vector3<f64> {
        loop {
            let v = Vector3::new(
                self.uniform(-1.0, 1.0),
                self.uniform(-1.0, 1.0),
                self.uniform(-1.0, 1.0),
            );
            let n = v.norm();
            if n > 0.1 && n <= 1.0 {
                return v / n;
            }
        }
    }
}

/// A vessel tree: curve 0 is the main vessel; `parent[k] = Some(i)` is the index of the main
/// vessel's sample where branch `k` starts.
pub struct Tree {
    pub curves: Vec<Vec<Point3<f64>>>,
    pub parent: Vec<Option<usize>>,
}

fn perpendicular(d: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let h = if d.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let n1 = d.cross(&h).normalize();
    let n2 = d.cross(&n1);
    (n1, n2)
}

/// A smooth curve from `p0` along `d0`, `len` mm, curvature up to about `kappa` per mm.
fn smooth_curve(
    rng: &mut Rng,
    p0: Point3<f64>,
    d0: Vector3<f64>,
    len: f64,
    kappa: f64,
) -> Vec<Point3<f64>> {
    let (w1, w2) = (rng.uniform(0.05, 0.2), rng.uniform(0.05, 0.2));
    let (f1, f2) = (rng.uniform(0.0, 6.3), rng.uniform(0.0, 6.3));
    let mut p = p0;
    let mut d = d0.normalize();
    let n = (len / STEP_MM) as usize;
    let mut out = Vec::with_capacity(n + 1);
    out.push(p);
    for i in 0..n {
        let s = i as f64 * STEP_MM;
        let (n1, n2) = perpendicular(&d);
        let bend = n1 * (kappa * (w1 * s + f1).sin()) + n2 * (kappa * (w2 * s + f2).sin());
        d = (d + bend * STEP_MM).normalize();
        p += d * STEP_MM;
        out.push(p);
    }
    out
}

/// A random tree: a main vessel of 34–42 mm and `branches` side branches of 10–18 mm, all within
/// `radius` mm of the origin (at most 10 000 tries).
pub fn random_tree(rng: &mut Rng, branches: usize, radius: f64) -> Tree {
    'retry: for _ in 0..10_000 {
        let len = rng.uniform(34.0, 42.0);
        let d0 = rng.unit();
        let p0 = Point3::from(-d0 * (len * 0.45) + rng.unit() * 3.0);
        let main = smooth_curve(rng, p0, d0, len, 0.04);
        let mut curves = vec![main];
        let mut parent = vec![None];
        let mut starts: Vec<f64> = Vec::new();
        for _ in 0..branches {
            let mut t;
            let mut tries = 0;
            loop {
                t = rng.uniform(0.12, 0.88);
                tries += 1;
                if starts.iter().all(|s| (s - t).abs() > 0.1) || tries > 50 {
                    break;
                }
            }
            starts.push(t);
            let i = (t * (curves[0].len() - 1) as f64) as usize;
            let tangent = (curves[0][i + 1] - curves[0][i]).normalize();
            let (n1, n2) = perpendicular(&tangent);
            let ang = rng.uniform(0.5, 1.2);
            let rot = rng.uniform(0.0, std::f64::consts::TAU);
            let side = n1 * rot.cos() + n2 * rot.sin();
            let d = tangent * ang.cos() + side * ang.sin();
            let blen = rng.uniform(10.0, 18.0);
            let c = smooth_curve(rng, curves[0][i], d, blen, 0.05);
            curves.push(c);
            parent.push(Some(i));
        }
        for c in &curves {
            if c.iter().any(|p| p.coords.norm() > radius) {
                continue 'retry;
            }
        }
        return Tree { curves, parent };
    }
    panic!("no tree fits within {radius} mm");
}

/// A view looking at the origin from direction angles `alpha` (about the vertical y axis) and
/// `beta` (elevation), source-to-isocentre 700 mm, source-to-detector 1000 mm, 0.3 mm pixels,
/// 256×256 pixels.
pub fn camera(alpha: f64, beta: f64) -> Camera {
    let v = Vector3::new(
        alpha.sin() * beta.cos(),
        beta.sin(),
        alpha.cos() * beta.cos(),
    );
    let x = Vector3::y().cross(&v).normalize();
    let y = v.cross(&x);
    let r = Matrix3::from_rows(&[x.transpose(), y.transpose(), v.transpose()]);
    let t = Vector3::new(0.0, 0.0, 700.0);
    let f = 1000.0 / 0.3;
    let k = Matrix3::new(f, 0.0, 127.5, 0.0, f, 127.5, 0.0, 0.0, 1.0);
    Camera::from_matrices(k, r, t).unwrap()
}

/// A biplane pair whose central rays meet at about `angle_deg` (±4°, small random elevations).
pub fn biplane(rng: &mut Rng, angle_deg: f64) -> BiplaneGeometry {
    let a0 = rng.uniform(-0.6, 0.6);
    let da = (angle_deg + rng.uniform(-4.0, 4.0)).to_radians();
    BiplaneGeometry {
        a: camera(a0, rng.uniform(-0.25, 0.25)),
        b: camera(a0 + da, rng.uniform(-0.25, 0.25)),
    }
}

/// How the views are degraded.
#[derive(Clone, Copy, Debug)]
pub struct Degrade {
    /// Amplitude of a smooth wobble added to the projected curves before rounding, px.
    pub wobble_px: f64,
    /// In view B, cut the last `truncate` share of branch 1 (as if its contrast faded).
    pub truncate: f64,
}

pub const CLEAN: Degrade = Degrade {
    wobble_px: 0.0,
    truncate: 0.0,
};

/// Which samples of each curve a view shows.
fn visible_len(tree: &Tree, k: usize, degrade: &Degrade, view_b: bool) -> usize {
    let n = tree.curves[k].len();
    if view_b && k == 1 && degrade.truncate > 0.0 {
        ((1.0 - degrade.truncate) * n as f64) as usize
    } else {
        n
    }
}

/// Segment intersection parameters of `p0p1` and `q0q1` (2D), if they cross.
fn cross2(p0: [f64; 2], p1: [f64; 2], q0: [f64; 2], q1: [f64; 2]) -> Option<(f64, f64)> {
    let r = [p1[0] - p0[0], p1[1] - p0[1]];
    let s = [q1[0] - q0[0], q1[1] - q0[1]];
    let den = r[0] * s[1] - r[1] * s[0];
    if den.abs() < 1e-12 {
        return None;
    }
    let w = [q0[0] - p0[0], q0[1] - p0[1]];
    let t = (w[0] * s[1] - w[1] * s[0]) / den;
    let u = (w[0] * r[1] - w[1] * r[0]) / den;
    ((0.0..1.0).contains(&t) && (0.0..1.0).contains(&u)).then_some((t, u))
}

/// Projects the tree into `cam` and builds the view's path set: every curve split at its
/// bifurcations and at 2D crossings with other curves, each piece rounded to pixels (consecutive
/// duplicates removed), paths in shuffled order and random direction.
pub fn view_paths(
    tree: &Tree,
    cam: &Camera,
    degrade: &Degrade,
    view_b: bool,
    rng: &mut Rng,
) -> Box<PathSet> {
    let nc = tree.curves.len();
    let mut proj: Vec<Vec<[f64; 2]>> = Vec::new();
    for (k, c) in tree.curves.iter().enumerate() {
        let n = visible_len(tree, k, degrade, view_b);
        let (w, f) = (rng.uniform(0.2, 0.5), rng.uniform(0.0, 6.3));
        let mut v = Vec::with_capacity(n);
        for (i, p) in c.iter().take(n).enumerate() {
            let q = cam.project(p).unwrap();
            let s = i as f64 * STEP_MM;
            let o = degrade.wobble_px * (w * s + f).sin();
            v.push([q.x + o, q.y - o]);
        }
        proj.push(v);
    }
    // Split points: sample indices per curve (sorted, deduplicated) with the kind of node there.
    let mut splits: Vec<Vec<usize>> = vec![Vec::new(); nc];
    for k in 1..nc {
        if let Some(i) = tree.parent[k] {
            splits[0].push(i);
        }
    }
    let near_fork = |k: usize, i: usize, l: usize, j: usize| -> bool {
        // Crossings within 3 mm of a shared bifurcation are the bifurcation itself.
        let fork = |a: usize, b: usize, ia: usize, ib: usize| {
            a == 0 && tree.parent[b].is_some_and(|p| (ia as i64 - p as i64).abs() < 30) && ib < 30
        };
        fork(k, l, i, j) || fork(l, k, j, i)
    };
    for k in 0..nc {
        for l in (k + 1)..nc {
            let (pk, pl) = (&proj[k], &proj[l]);
            for i in 0..pk.len().saturating_sub(1) {
                for j in 0..pl.len().saturating_sub(1) {
                    if cross2(pk[i], pk[i + 1], pl[j], pl[j + 1]).is_some()
                        && !near_fork(k, i, l, j)
                    {
                        splits[k].push(i);
                        splits[l].push(j);
                    }
                }
            }
        }
    }
    let mut pieces: Vec<(Vec<[f32; 2]>, NodeKind, NodeKind)> = Vec::new();
    for k in 0..nc {
        let n = proj[k].len();
        let mut cuts: Vec<usize> = splits[k]
            .iter()
            .copied()
            .filter(|&i| i > 0 && i + 1 < n)
            .collect();
        cuts.sort_unstable();
        cuts.dedup();
        let mut bounds = vec![0];
        bounds.extend(cuts);
        bounds.push(n - 1);
        for w in bounds.windows(2) {
            let (s, e) = (w[0], w[1]);
            let mut px: Vec<[f32; 2]> = Vec::new();
            for q in &proj[k][s..=e] {
                let r = [q[0].round() as f32, q[1].round() as f32];
                if px.last() != Some(&r) {
                    px.push(r);
                }
            }
            if px.len() < 2 {
                continue;
            }
            let start_kind = if s == 0 && tree.parent[k].is_none() {
                NodeKind::Endpoint
            } else {
                NodeKind::Junction
            };
            let end_kind = if e == n - 1 {
                NodeKind::Endpoint
            } else {
                NodeKind::Junction
            };
            pieces.push((px, start_kind, end_kind));
        }
    }
    // Shuffle the order and flip some directions, as a skeleton graph would.
    for i in (1..pieces.len()).rev() {
        let j = (rng.next_u64() % (i as u64 + 1)) as usize;
        pieces.swap(i, j);
    }
    let mut set = Box::new(PathSet::new());
    for (mut px, s, e) in pieces {
        let (s, e) = if rng.next_u64().is_multiple_of(2) {
            px.reverse();
            (e, s)
        } else {
            (s, e)
        };
        set.push(&px, s, e).unwrap();
    }
    set
}

/// Accuracy of a reconstruction against the tree.
#[derive(Clone, Copy, Debug, Default)]
pub struct Accuracy {
    /// Mean distance of reconstructed points to the true centerline, mm.
    pub mean_mm: f64,
    /// 95th percentile of that distance, mm.
    pub p95_mm: f64,
    /// Share of the true centerline seen in both views within 1 mm of the reconstruction.
    pub coverage: f64,
    pub points: usize,
}

pub fn accuracy(tree: &Tree, degrade: &Degrade, rec: &Reconstruction) -> Accuracy {
    let pts: Vec<Point3<f64>> = rec
        .all_points()
        .iter()
        .map(|p| {
            Point3::new(
                f64::from(p.x_mm[0]),
                f64::from(p.x_mm[1]),
                f64::from(p.x_mm[2]),
            )
        })
        .collect();
    let truth: Vec<Point3<f64>> = tree.curves.iter().flatten().copied().collect();
    let mut d: Vec<f64> = pts
        .iter()
        .map(|p| {
            truth
                .iter()
                .map(|q| (p - q).norm_squared())
                .fold(f64::INFINITY, f64::min)
                .sqrt()
        })
        .collect();
    let mean = if d.is_empty() {
        f64::INFINITY
    } else {
        d.iter().sum::<f64>() / d.len() as f64
    };
    d.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let p95 = d
        .get(((d.len() as f64 * 0.95) as usize).min(d.len().saturating_sub(1)))
        .copied()
        .unwrap_or(f64::INFINITY);
    let (mut seen, mut covered) = (0usize, 0usize);
    for (k, c) in tree.curves.iter().enumerate() {
        let n = visible_len(tree, k, degrade, true);
        for q in &c[..n] {
            seen += 1;
            if pts.iter().any(|p| (p - q).norm_squared() <= 1.0) {
                covered += 1;
            }
        }
    }
    Accuracy {
        mean_mm: mean,
        p95_mm: p95,
        coverage: covered as f64 / seen.max(1) as f64,
        points: pts.len(),
    }
}

/// The points projected into `cam`, as path points.
pub fn project(cam: &Camera, pts: &[Point3<f64>]) -> Vec<[f32; 2]> {
    pts.iter()
        .map(|p| {
            let q = cam.project(p).unwrap();
            [q.x as f32, q.y as f32]
        })
        .collect()
}

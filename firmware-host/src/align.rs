//! Rigid alignment of two 3D point sets (Kabsch on closest points, iterated: ICP), to compare a
//! reconstructed centerline with a reference given in another frame.
//!
//! [`icp`] starts from every rotation of [`start_rotations`] about the centroids, runs a trimmed
//! ICP on subsamples, refines the best starts on all points and keeps the lowest trimmed RMS:
//! deterministic, and insensitive to the initial pose. With `reflect` the moving set is mirrored
//! first (`x → −x`), which tells whether a reconstruction is the mirror image of the reference.

use nalgebra::{Matrix3, Rotation3, Unit, Vector3};

/// Parameters of [`icp`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpParams {
    /// Fraction of the closest pairs used in each Kabsch step (default 0.9: a few spurious
    /// branches do not pull the fit).
    pub trim: f64,
    /// Iteration cap per start (default 60).
    pub max_iterations: usize,
    /// Stop when the trimmed RMS changes by less than this, millimetres (default 1e-6).
    pub tolerance_mm: f64,
    /// Points of each set used in the coarse stage (default 150).
    pub coarse_points: usize,
    /// Starts refined on all points (default 4).
    pub refine_starts: usize,
    /// Iteration cap per start in the coarse stage (default 15).
    pub coarse_iterations: usize,
}

impl Default for IcpParams {
    fn default() -> Self {
        Self {
            trim: 0.9,
            max_iterations: 60,
            tolerance_mm: 1e-6,
            coarse_points: 150,
            refine_starts: 4,
            coarse_iterations: 15,
        }
    }
}

/// A rigid transform `x → R·x + t` (with `R` possibly a reflection when asked for).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rigid {
    /// Rotation (or rotation times the mirror).
    pub r: Matrix3<f64>,
    /// Translation, millimetres.
    pub t: Vector3<f64>,
}

impl Rigid {
    /// Applies the transform.
    pub fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.r * p + self.t
    }
}

/// The result of [`icp`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Alignment {
    /// Moving → fixed.
    pub transform: Rigid,
    /// RMS of the trimmed closest-point distances at the end, millimetres.
    pub trimmed_rms_mm: f64,
    /// Iterations of the winning start's refinement.
    pub iterations: usize,
}

fn centroid(p: &[Vector3<f64>]) -> Vector3<f64> {
    p.iter().sum::<Vector3<f64>>() / p.len().max(1) as f64
}

/// The proper rotation and translation that best map `a[i]` onto `b[i]` (least squares).
pub fn kabsch(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> Rigid {
    let (ca, cb) = (centroid(a), centroid(b));
    let mut h = Matrix3::zeros();
    for (p, q) in a.iter().zip(b) {
        h += (p - ca) * (q - cb).transpose();
    }
    let svd = h.svd(true, true);
    let (u, vt) = (svd.u.unwrap_or_default(), svd.v_t.unwrap_or_default());
    let d = (vt.transpose() * u.transpose()).determinant().signum();
    let r = vt.transpose() * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
    Rigid { r, t: cb - r * ca }
}

/// The 24 rotations of the cube and, about 8 diagonal axes, ±60°: a cover of orientations
/// coarse enough to be cheap and fine enough for ICP to converge from one of them.
pub fn start_rotations() -> Vec<Matrix3<f64>> {
    let mut out: Vec<Matrix3<f64>> = Vec::new();
    let axes = [Vector3::x(), Vector3::y(), Vector3::z()];
    for (i, &a) in axes.iter().enumerate() {
        for (j, &b) in axes.iter().enumerate() {
            if i == j {
                continue;
            }
            for sa in [1.0, -1.0] {
                for sb in [1.0, -1.0] {
                    let (x, y) = (a * sa, b * sb);
                    out.push(Matrix3::from_columns(&[x, y, x.cross(&y)]));
                }
            }
        }
    }
    for sx in [1.0, -1.0] {
        for sy in [1.0, -1.0] {
            for sz in [1.0, -1.0] {
                let axis = Unit::new_normalize(Vector3::new(sx, sy, sz));
                for ang in [60f64, -60.0] {
                    out.push(*Rotation3::from_axis_angle(&axis, ang.to_radians()).matrix());
                }
            }
        }
    }
    out
}

/// Index of and distance to the point of `set` nearest `q` (plain arrays: this is the hot loop,
/// and it stays fast in unoptimised builds).
fn nearest(q: [f64; 3], set: &[[f64; 3]]) -> (usize, f64) {
    let mut best = (0, f64::INFINITY);
    for (i, p) in set.iter().enumerate() {
        let (dx, dy, dz) = (p[0] - q[0], p[1] - q[1], p[2] - q[2]);
        let d = dx * dx + dy * dy + dz * dz;
        if d < best.1 {
            best = (i, d);
        }
    }
    (best.0, best.1.sqrt())
}

fn apply_plain(tf: &Rigid, m: &Vector3<f64>) -> [f64; 3] {
    let (r, t) = (&tf.r, &tf.t);
    core::array::from_fn(|i| r[(i, 0)] * m.x + r[(i, 1)] * m.y + r[(i, 2)] * m.z + t[i])
}

fn subsample(p: &[Vector3<f64>], n: usize) -> Vec<Vector3<f64>> {
    if p.len() <= n || n == 0 {
        return p.to_vec();
    }
    (0..n).map(|i| p[i * p.len() / n]).collect()
}

/// Trimmed ICP from `init`: returns the transform, trimmed RMS and iterations.
fn run(
    moving: &[Vector3<f64>],
    fixed: &[Vector3<f64>],
    init: Rigid,
    p: &IcpParams,
) -> (Rigid, f64, usize) {
    let mut tf = init;
    let mut last = f64::INFINITY;
    let plain: Vec<[f64; 3]> = fixed.iter().map(|p| [p.x, p.y, p.z]).collect();
    let keep =
        ((moving.len() as f64 * p.trim).ceil() as usize).clamp(3.min(moving.len()), moving.len());
    for it in 1..=p.max_iterations {
        let mut pairs: Vec<(f64, Vector3<f64>, Vector3<f64>)> = moving
            .iter()
            .map(|m| {
                let (j, d) = nearest(apply_plain(&tf, m), &plain);
                (d, *m, fixed[j])
            })
            .collect();
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        pairs.truncate(keep);
        let rms = (pairs.iter().map(|p| p.0 * p.0).sum::<f64>() / keep.max(1) as f64).sqrt();
        let (a, b): (Vec<_>, Vec<_>) = pairs.iter().map(|p| (p.1, p.2)).unzip();
        // Kabsch on the original moving points keeps any initial reflection out of the fit:
        // the mirror is applied to `moving` by the caller.
        tf = kabsch(&a, &b);
        if (last - rms).abs() < p.tolerance_mm {
            return (tf, rms, it);
        }
        last = rms;
    }
    (tf, last, p.max_iterations)
}

/// Aligns `moving` to `fixed` (see the module documentation). With `reflect`, `moving` is
/// mirrored (`x → −x`) before the search and the returned transform includes the mirror.
/// Returns `None` when either set has fewer than three points.
pub fn icp(
    moving: &[Vector3<f64>],
    fixed: &[Vector3<f64>],
    reflect: bool,
    p: &IcpParams,
) -> Option<Alignment> {
    if moving.len() < 3 || fixed.len() < 3 {
        return None;
    }
    let mirror = Matrix3::from_diagonal(&Vector3::new(if reflect { -1.0 } else { 1.0 }, 1.0, 1.0));
    let mv: Vec<Vector3<f64>> = moving.iter().map(|m| mirror * m).collect();
    let (cm, cf) = (centroid(&mv), centroid(fixed));
    let (ms, fs) = (
        subsample(&mv, p.coarse_points),
        subsample(fixed, 4 * p.coarse_points),
    );
    let mut coarse: Vec<(f64, Rigid)> = start_rotations()
        .into_iter()
        .map(|r| {
            let init = Rigid { r, t: cf - r * cm };
            let (tf, rms, _) = run(&ms, &fs, init, p);
            (rms, tf)
        })
        .collect();
    coarse.sort_by(|a, b| a.0.total_cmp(&b.0));
    let best = coarse
        .iter()
        .take(p.refine_starts.max(1))
        .map(|(_, init)| run(&mv, fixed, *init, p))
        .min_by(|a, b| a.1.total_cmp(&b.1))?;
    Some(Alignment {
        transform: Rigid {
            r: best.0.r * mirror,
            t: best.0.t,
        },
        trimmed_rms_mm: best.1,
        iterations: best.2,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A non-planar, asymmetric curve with a side branch.
    fn shape() -> Vec<Vector3<f64>> {
        let mut p: Vec<Vector3<f64>> = (0..80)
            .map(|i| {
                let s = i as f64 * 0.1;
                Vector3::new(20.0 * s.cos(), 15.0 * s.sin(), 4.0 * s * s)
            })
            .collect();
        p.extend((0..30).map(|i| Vector3::new(10.0 + i as f64 * 0.8, 5.0, -3.0 + 0.2 * i as f64)));
        p
    }

    #[test]
    fn kabsch_recovers_an_exact_transform() {
        let a = shape();
        let r = *Rotation3::from_euler_angles(0.3, -1.1, 2.0).matrix();
        let t = Vector3::new(5.0, -40.0, 600.0);
        let b: Vec<_> = a.iter().map(|p| r * p + t).collect();
        let tf = kabsch(&a, &b);
        assert!((tf.r - r).abs().max() < 1e-9 && (tf.t - t).norm() < 1e-7);
    }

    #[test]
    fn icp_aligns_from_any_pose_and_tells_a_mirror_apart() {
        let fixed = shape();
        let r = *Rotation3::from_euler_angles(2.5, 0.7, -2.2).matrix();
        let t = Vector3::new(-100.0, 30.0, -580.0);
        // The moving set: every other point (not the same samples), turned and shifted.
        let moving: Vec<_> = fixed.iter().step_by(2).map(|p| r * p + t).collect();
        let a = icp(&moving, &fixed, false, &IcpParams::default()).unwrap();
        assert!(a.trimmed_rms_mm < 1e-6, "{}", a.trimmed_rms_mm);
        let m = a.transform.apply(&moving[10]);
        assert!((m - fixed[20]).norm() < 1e-6);
        // Its mirror image cannot be aligned as well by a proper rotation...
        let mirrored: Vec<_> = moving
            .iter()
            .map(|p| Vector3::new(-p.x, p.y, p.z))
            .collect();
        let wrong = icp(&mirrored, &fixed, false, &IcpParams::default()).unwrap();
        assert!(wrong.trimmed_rms_mm > 0.5, "{}", wrong.trimmed_rms_mm);
        // ...but with the reflection allowed it can.
        let right = icp(&mirrored, &fixed, true, &IcpParams::default()).unwrap();
        assert!(right.trimmed_rms_mm < 1e-6, "{}", right.trimmed_rms_mm);
        assert!(icp(&moving[..2], &fixed, false, &IcpParams::default()).is_none());
    }
}

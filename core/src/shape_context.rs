//! Shape context descriptors (Belongie et al. 2002; paper A, section 2.4, eq. 9).
//!
//! The shape context of a point is a log-polar histogram of where the rest of the shape lies
//! around it: [`ShapeContextParams::radial_bins`] log-spaced rings from
//! [`ShapeContextParams::r_inner`] to [`ShapeContextParams::r_outer`] times the mean pairwise
//! distance of the shape (which makes it scale invariant), and
//! [`ShapeContextParams::angular_bins`] equal sectors in image axes. Two descriptors are compared
//! by the chi-square cost of eq. 9, `C = ½ Σ (h_i − h_j)² / (h_i + h_j)` over normalised histograms,
//! a value in `[0, 1]`.
//!
//! The shape is represented by at most [`SC_MAX_REFERENCE`] of its points, taken at a regular
//! stride, so one descriptor costs at most `SC_MAX_REFERENCE` point visits, and a call at most
//! `points.len() · SC_MAX_REFERENCE + SC_MAX_REFERENCE²`.

use crate::config::{MAX_PATH_POINTS, SC_MAX_BINS, SC_MAX_REFERENCE};
use core::f32::consts::PI;
use core::fmt;

/// Parameters of the shape context.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ShapeContextParams {
    /// Number of log-spaced radial bins. Default 5 (Belongie et al.; paper A).
    pub radial_bins: usize,
    /// Number of angular sectors. Default 12 (Belongie et al.; paper A).
    pub angular_bins: usize,
    /// Outer radius of the innermost ring, in units of the mean pairwise distance. Default 1/8.
    pub r_inner: f32,
    /// Outer radius of the outermost ring, in units of the mean pairwise distance; points farther
    /// away are not counted. Default 2.
    pub r_outer: f32,
    /// Most reference points representing the shape (≤ [`SC_MAX_REFERENCE`]). Default 64: enough
    /// for a stable histogram of 60 bins at a fraction of the cost of all skeleton points.
    pub max_reference: usize,
}

impl Default for ShapeContextParams {
    fn default() -> Self {
        Self {
            radial_bins: 5,
            angular_bins: 12,
            r_inner: 0.125,
            r_outer: 2.0,
            max_reference: 64,
        }
    }
}

/// Why shape contexts could not be computed.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ShapeContextError {
    /// The shape has fewer than two distinct points.
    Degenerate,
    /// More descriptor points than [`MAX_PATH_POINTS`].
    CapacityExceeded,
    /// Bin counts are zero or exceed [`SC_MAX_BINS`], radii are not `0 < r_inner < r_outer`, or
    /// `max_reference` is outside `2..=SC_MAX_REFERENCE`.
    BadParams,
    /// A coordinate is NaN or infinite.
    NonFinite,
}

impl fmt::Display for ShapeContextError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Degenerate => "shape has fewer than two distinct points",
            Self::CapacityExceeded => "too many shape-context points for the capacity",
            Self::BadParams => "invalid shape-context parameters",
            Self::NonFinite => "non-finite shape-context coordinate",
        })
    }
}

impl core::error::Error for ShapeContextError {}

/// Shape-context descriptors of up to [`MAX_PATH_POINTS`] points, stored as bin counts.
///
/// Counts fit a `u8` because at most [`SC_MAX_REFERENCE`] (≤ 255) reference points are binned.
/// The all-zero value is a valid empty set.
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct ShapeContexts {
    counts: [[u8; SC_MAX_BINS]; MAX_PATH_POINTS],
    inv_total: [f32; MAX_PATH_POINTS],
    n: u32,
    bins: u32,
    mean_distance: f32,
}

impl Default for ShapeContexts {
    fn default() -> Self {
        Self::new()
    }
}

impl ShapeContexts {
    /// An empty descriptor set (usable in a `static`).
    pub const fn new() -> Self {
        Self {
            counts: [[0; SC_MAX_BINS]; MAX_PATH_POINTS],
            inv_total: [0.0; MAX_PATH_POINTS],
            n: 0,
            bins: 0,
            mean_distance: 0.0,
        }
    }

    /// Number of descriptors.
    pub fn len(&self) -> usize {
        self.n as usize
    }

    /// `true` when no descriptor is stored.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Number of bins per descriptor.
    pub fn bins(&self) -> usize {
        self.bins as usize
    }

    /// The mean pairwise distance of the reference points, in the points' units (pixels).
    pub fn mean_distance(&self) -> f32 {
        self.mean_distance
    }

    /// The bin counts of descriptor `i` (empty for an index out of range).
    pub fn counts(&self, i: usize) -> &[u8] {
        if i >= self.len() {
            return &[];
        }
        &self.counts[i][..self.bins()]
    }

    /// The normalised histogram value of bin `k` of descriptor `i` (0 out of range).
    pub fn value(&self, i: usize, k: usize) -> f32 {
        if i >= self.len() || k >= self.bins() {
            return 0.0;
        }
        f32::from(self.counts[i][k]) * self.inv_total[i]
    }
}

/// The chi-square cost of paper A eq. 9 between descriptor `i` of `a` and descriptor `j` of `b`:
/// `½ Σ_k (h_i(k) − h_j(k))² / (h_i(k) + h_j(k))` over normalised histograms, in `[0, 1]`.
/// An empty histogram against a non-empty one costs 1; two empty ones (or an index out of range,
/// or different bin layouts) cost 1 as well, so a missing descriptor never looks like a match.
pub fn chi_square(a: &ShapeContexts, i: usize, b: &ShapeContexts, j: usize) -> f32 {
    if i >= a.len() || j >= b.len() || a.bins != b.bins {
        return 1.0;
    }
    let (wa, wb) = (a.inv_total[i], b.inv_total[j]);
    if wa == 0.0 || wb == 0.0 {
        return 1.0;
    }
    let (ca, cb) = (&a.counts[i], &b.counts[j]);
    let mut sum = 0.0f32;
    for k in 0..a.bins() {
        let hi = f32::from(ca[k]) * wa;
        let hj = f32::from(cb[k]) * wb;
        let s = hi + hj;
        if s > 0.0 {
            let d = hi - hj;
            sum += d * d / s;
        }
    }
    0.5 * sum
}

/// Computes the shape context of every point of `points` with respect to the shape `shape`
/// (both `[u, v]` pixels), writing descriptor `i` for `points[i]` into `out`.
///
/// `shape` is represented by at most `params.max_reference` of its points at a regular stride; a
/// reference point closer than 1e-6 of the mean distance to the described point (the point
/// itself) is not counted. Work: at most `points.len() · max_reference + max_reference²` visits.
pub fn compute(
    points: &[[f32; 2]],
    shape: &[[f32; 2]],
    params: &ShapeContextParams,
    out: &mut ShapeContexts,
) -> Result<(), ShapeContextError> {
    out.n = 0;
    let bins = params.radial_bins.saturating_mul(params.angular_bins);
    if params.radial_bins == 0
        || params.angular_bins == 0
        || bins > SC_MAX_BINS
        || !(params.r_inner > 0.0 && params.r_inner < params.r_outer && params.r_outer.is_finite())
        || !(2..=SC_MAX_REFERENCE).contains(&params.max_reference)
    {
        return Err(ShapeContextError::BadParams);
    }
    if points.len() > MAX_PATH_POINTS {
        return Err(ShapeContextError::CapacityExceeded);
    }
    let finite = |p: &[f32; 2]| p[0].is_finite() && p[1].is_finite();
    if !points.iter().all(finite) || !shape.iter().all(finite) {
        return Err(ShapeContextError::NonFinite);
    }
    if shape.len() < 2 {
        return Err(ShapeContextError::Degenerate);
    }
    // Regular stride so the reference set spans the whole shape.
    let stride = shape.len().div_ceil(params.max_reference);
    let mut reference = [[0.0f32; 2]; SC_MAX_REFERENCE];
    let mut n_ref = 0;
    for p in shape.iter().step_by(stride).take(SC_MAX_REFERENCE) {
        reference[n_ref] = *p;
        n_ref += 1;
    }
    // Mean pairwise distance of the reference set (f64 accumulation for determinism and range).
    let mut sum = 0.0f64;
    let mut pairs = 0u32;
    for i in 0..n_ref {
        for j in (i + 1)..n_ref {
            let dx = reference[i][0] - reference[j][0];
            let dy = reference[i][1] - reference[j][1];
            sum += f64::from(libm::sqrtf(dx * dx + dy * dy));
            pairs += 1;
        }
    }
    let mean = if pairs > 0 {
        (sum / f64::from(pairs)) as f32
    } else {
        0.0
    };
    if !(mean > 0.0 && mean.is_finite()) {
        return Err(ShapeContextError::Degenerate);
    }
    // Squared ring edges in pixels², log-spaced from r_inner to r_outer (the first ring also holds
    // everything inside r_inner).
    let mut edges2 = [0.0f32; SC_MAX_BINS];
    let nr = params.radial_bins;
    let (l0, l1) = (libm::logf(params.r_inner), libm::logf(params.r_outer));
    for (k, e) in edges2.iter_mut().enumerate().take(nr) {
        let t = if nr > 1 {
            k as f32 / (nr - 1) as f32
        } else {
            1.0
        };
        let r = libm::expf(l0 + t * (l1 - l0)) * mean;
        *e = r * r;
    }
    let outer2 = edges2[nr - 1];
    let self2 = (1e-6 * mean) * (1e-6 * mean);
    let na = params.angular_bins;
    let sector = 2.0 * PI / na as f32;
    for (i, p) in points.iter().enumerate() {
        let row = &mut out.counts[i];
        row[..bins].fill(0);
        let mut total = 0u32;
        for q in &reference[..n_ref] {
            let dx = q[0] - p[0];
            let dy = q[1] - p[1];
            let r2 = dx * dx + dy * dy;
            if r2 <= self2 || r2 >= outer2 {
                continue;
            }
            let mut rb = 0;
            while rb + 1 < nr && r2 >= edges2[rb] {
                rb += 1;
            }
            let ang = libm::atan2f(dy, dx) + PI;
            let ab = ((ang / sector) as usize).min(na - 1);
            let k = rb * na + ab;
            row[k] = row[k].saturating_add(1);
            total += 1;
        }
        out.inv_total[i] = if total > 0 { 1.0 / total as f32 } else { 0.0 };
    }
    out.n = points.len() as u32;
    out.bins = bins as u32;
    out.mean_distance = mean;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn curve(n: usize, rot: f32, scale: f32, shift: [f32; 2]) -> [[f32; 2]; 64] {
        let mut p = [[0.0; 2]; 64];
        for (i, q) in p.iter_mut().enumerate().take(n) {
            let t = i as f32 * 0.1;
            let (x, y) = (t * 10.0, 8.0 * libm::sinf(t));
            let (c, s) = (libm::cosf(rot), libm::sinf(rot));
            *q = [
                scale * (c * x - s * y) + shift[0],
                scale * (s * x + c * y) + shift[1],
            ];
        }
        p
    }

    #[test]
    fn histograms_are_normalised_and_self_cost_is_zero() {
        let c = curve(50, 0.0, 1.0, [0.0; 2]);
        let mut sc = ShapeContexts::new();
        compute(&c[..50], &c[..50], &ShapeContextParams::default(), &mut sc).unwrap();
        assert_eq!(sc.len(), 50);
        assert_eq!(sc.bins(), 60);
        for i in 0..50 {
            let s: f32 = (0..60).map(|k| sc.value(i, k)).sum();
            assert!((s - 1.0).abs() < 1e-5, "sum {s}");
            assert_eq!(chi_square(&sc, i, &sc, i), 0.0);
        }
        let c0 = chi_square(&sc, 0, &sc, 49);
        assert!(c0 > 0.3 && c0 <= 1.0, "{c0}");
    }

    #[test]
    fn invariant_to_translation_and_scale_not_to_rotation() {
        let p = ShapeContextParams::default();
        let a = curve(50, 0.0, 1.0, [0.0; 2]);
        let b = curve(50, 0.0, 2.5, [40.0, -7.0]);
        let r = curve(50, 1.2, 1.0, [0.0; 2]);
        let (mut sa, mut sb, mut sr) = (
            ShapeContexts::new(),
            ShapeContexts::new(),
            ShapeContexts::new(),
        );
        compute(&a[..50], &a[..50], &p, &mut sa).unwrap();
        compute(&b[..50], &b[..50], &p, &mut sb).unwrap();
        compute(&r[..50], &r[..50], &p, &mut sr).unwrap();
        let mut same = 0.0;
        let mut rotated = 0.0;
        for i in 0..50 {
            same += chi_square(&sa, i, &sb, i);
            rotated += chi_square(&sa, i, &sr, i);
        }
        assert!(same / 50.0 < 0.02, "scaled copy cost {same}");
        assert!(rotated / 50.0 > 0.2, "rotated copy cost {rotated}");
    }

    #[test]
    fn hand_checked_bins() {
        // Described point at the origin; shape of 3 points: mean distance (1 + 1 + √2)/3.
        let shape = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]];
        let mut sc = ShapeContexts::new();
        compute(
            &[[0.0, 0.0]],
            &shape,
            &ShapeContextParams::default(),
            &mut sc,
        )
        .unwrap();
        let mean = (2.0 + 2.0f32.sqrt()) / 3.0;
        assert!((sc.mean_distance() - mean).abs() < 1e-6);
        // r = 1/mean = 0.88: ring edges 0.125, 0.25, 0.5, 1, 2 → ring 3. (1,0): angle 0 → sector 6
        // (angles are measured from −π); (0,1): angle π/2 → sector 9.
        let c = sc.counts(0);
        assert_eq!(c.iter().map(|&x| x as u32).sum::<u32>(), 2);
        assert_eq!(c[3 * 12 + 6], 1);
        assert_eq!(c[3 * 12 + 9], 1);
    }

    #[test]
    fn bad_input() {
        let mut sc = ShapeContexts::new();
        let p = ShapeContextParams::default();
        let pts = [[0.0, 0.0], [1.0, 1.0]];
        assert_eq!(
            compute(&pts, &[[1.0, 1.0]], &p, &mut sc),
            Err(ShapeContextError::Degenerate)
        );
        assert_eq!(
            compute(&pts, &[[1.0, 1.0], [1.0, 1.0]], &p, &mut sc),
            Err(ShapeContextError::Degenerate)
        );
        assert_eq!(
            compute(&[[f32::NAN, 0.0]], &pts, &p, &mut sc),
            Err(ShapeContextError::NonFinite)
        );
        let bad = ShapeContextParams {
            angular_bins: 20,
            ..p
        };
        assert_eq!(
            compute(&pts, &pts, &bad, &mut sc),
            Err(ShapeContextError::BadParams)
        );
        let bad = ShapeContextParams { r_inner: 3.0, ..p };
        assert_eq!(
            compute(&pts, &pts, &bad, &mut sc),
            Err(ShapeContextError::BadParams)
        );
        assert!(sc.is_empty());
        assert_eq!(chi_square(&sc, 0, &sc, 0), 1.0);
    }
}

//! Deterministic inputs for the per-frame core entry points, shared by two harnesses:
//! the zero-allocation tests of this crate (`tests/tests/zero_alloc.rs`, on the host) and the
//! emulated Cortex-M4F checks of `firmware-mcu/` (which includes this file by path). So both run the
//! same inputs, and this file must stay `no_std`: only `core` and `vesselnav_core`, no allocation,
//! frame-sized buffers filled in place (never returned by value).
//!
//! Every scene is built so that the right answer is known by construction (a permutation that is
//! the unique optimum, an image with three separated intensity levels, points projected from a known
//! world point), so the harnesses check results, not only that the calls return.

use nalgebra::Point3;
use vesselnav_core::assignment::AssignmentWorkspace;
use vesselnav_core::config::{MAX_ASSIGNMENT, PIPELINE_HEIGHT, PIPELINE_WIDTH};
use vesselnav_core::geometry::Camera;
use vesselnav_core::image::{ImageF32, ImageU16};

/// Scene image width (the pipeline's working size).
pub const W: usize = PIPELINE_WIDTH;
/// Scene image height.
pub const H: usize = PIPELINE_HEIGHT;

/// A well-mixed 32-bit hash (splitmix-style finaliser) of `x`.
pub const fn hash(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^= x >> 16;
    x
}

/// `hash(x)` mapped to `[0, 1)`, exactly representable in `f32` (24 bits).
pub fn unit(x: u32) -> f32 {
    (hash(x) >> 8) as f32 / (1u32 << 24) as f32
}

// ---------------------------------------------------------------------------------------------
// Biplane geometry

/// Focal length of both views in pixels (source-to-detector distance over pixel spacing).
pub const FOCAL_PX: f64 = 1000.0;
/// Source-to-isocentre distance of both views, millimetres.
pub const SOURCE_TO_ISO_MM: f64 = 750.0;

/// A biplane pair looking at the isocentre (world origin): plane A frontal, plane B lateral
/// (rotated 90° about the world y axis), both with the principal point at the image centre.
pub fn biplane() -> (Camera, Camera) {
    biplane_sized(W)
}

/// [`biplane`] for `size × size` images (the focal length scaled with the image, so the same
/// world is seen at another resolution).
pub fn biplane_sized(size: usize) -> (Camera, Camera) {
    let c = (size as f64 - 1.0) / 2.0;
    let f = FOCAL_PX * size as f64 / W as f64;
    let k = [[f, 0.0, c], [0.0, f, c], [0.0, 0.0, 1.0]];
    let t = [0.0, 0.0, SOURCE_TO_ISO_MM];
    let ra = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let rb = [[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]];
    match (Camera::new(k, ra, t), Camera::new(k, rb, t)) {
        (Ok(a), Ok(b)) => (a, b),
        _ => panic!("scene cameras are valid by construction"),
    }
}

/// Point `i` of `n` along a smooth 3D curve through the isocentre region (millimetres), like a
/// vessel centerline: a cubic in each coordinate, about 60 mm long.
pub fn centerline_point(i: usize, n: usize) -> Point3<f64> {
    let s = i as f64 / (n.max(2) - 1) as f64 * 2.0 - 1.0;
    Point3::new(30.0 * s, 12.0 * (s * s - 0.5), 8.0 * s * s * s - 4.0 * s)
}

// ---------------------------------------------------------------------------------------------
// A vesselness-like image with three separated intensity levels

/// Background pixels lie in `[0, BACKGROUND_MAX)`.
pub const BACKGROUND_MAX: f32 = 0.05;
/// Intensity of the weak blobs: above the background, below the vessels.
pub const BLOB_LEVEL: f32 = 0.5;
/// Lowest intensity of a vessel pixel; vessels lie in `[VESSEL_MIN, 1)`.
pub const VESSEL_MIN: f32 = 0.95;
/// A threshold in the gap between background and blobs (hysteresis' low threshold).
pub const LOW_THRESHOLD: f32 = (BACKGROUND_MAX + BLOB_LEVEL) / 2.0;
/// A threshold in the gap between blobs and vessels (hysteresis' high threshold).
pub const HIGH_THRESHOLD: f32 = (BLOB_LEVEL + VESSEL_MIN) / 2.0;
/// Half-width of the drawn vessels, pixels.
pub const VESSEL_RADIUS: f32 = 3.0;
/// Radius of the weak blobs, pixels.
pub const BLOB_RADIUS: f32 = 4.0;

/// The vessel segments `[x0, y0, x1, y1]`: the first two cross (one tree), the third is apart.
pub const VESSELS: [[f32; 4]; 3] = [
    [20.0, 30.0, 230.0, 200.0],
    [40.0, 220.0, 200.0, 20.0],
    [150.0, 240.0, 250.0, 235.0],
];
/// Centres of the weak blobs, each clear of the vessels and of each other.
pub const BLOBS: [[f32; 2]; 4] = [[20.0, 120.0], [128.0, 40.0], [235.0, 60.0], [60.0, 250.0]];
/// Number of 8-connected vessel structures: the crossing pair and the separate segment.
pub const VESSEL_COMPONENTS: usize = 2;

/// Squared distance from `(x, y)` to segment `s`.
fn dist2_to_segment(x: f32, y: f32, s: &[f32; 4]) -> f32 {
    let (dx, dy) = (s[2] - s[0], s[3] - s[1]);
    let t = (((x - s[0]) * dx + (y - s[1]) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
    let (ex, ey) = (s[0] + t * dx - x, s[1] + t * dy - y);
    ex * ex + ey * ey
}

/// Whether pixel `(x, y)` belongs to a vessel of the scene.
pub fn is_vessel(x: usize, y: usize) -> bool {
    let (xf, yf) = (x as f32, y as f32);
    VESSELS
        .iter()
        .any(|s| dist2_to_segment(xf, yf, s) <= VESSEL_RADIUS * VESSEL_RADIUS)
}

/// Whether pixel `(x, y)` belongs to a weak blob of the scene.
pub fn is_blob(x: usize, y: usize) -> bool {
    let (xf, yf) = (x as f32, y as f32);
    BLOBS.iter().any(|b| {
        let (dx, dy) = (xf - b[0], yf - b[1]);
        dx * dx + dy * dy <= BLOB_RADIUS * BLOB_RADIUS
    })
}

/// Fills `img` with the scene: noisy background, weak blobs at [`BLOB_LEVEL`] and vessels in
/// `[VESSEL_MIN, 1)`. Returns the number of vessel pixels.
pub fn vessel_image(img: &mut ImageF32<W, H>) -> usize {
    let mut vessels = 0;
    for y in 0..H {
        let row = img.row_mut(y);
        for (x, p) in row.iter_mut().enumerate() {
            let noise = unit((y * W + x) as u32);
            *p = if is_vessel(x, y) {
                vessels += 1;
                VESSEL_MIN + (1.0 - VESSEL_MIN) * noise
            } else if is_blob(x, y) {
                BLOB_LEVEL
            } else {
                BACKGROUND_MAX * noise
            };
        }
    }
    vessels
}

// ---------------------------------------------------------------------------------------------
// Skeleton-like point sets for shape contexts

/// Points sampled per vessel segment by [`skeleton_points`].
pub const POINTS_PER_VESSEL: usize = 100;
/// Number of points [`skeleton_points`] writes.
pub const SKELETON_POINTS: usize = POINTS_PER_VESSEL * VESSELS.len();

/// Writes integer-pixel points along the scene's vessel centrelines (as a skeleton has them),
/// shifted by `(dx, dy)` pixels; returns the number written (`SKELETON_POINTS`, or fewer if `out`
/// is shorter). A whole-pixel shift keeps every pairwise difference exact in `f32`.
pub fn skeleton_points(out: &mut [[f32; 2]], dx: f32, dy: f32) -> usize {
    let mut n = 0;
    for s in &VESSELS {
        for k in 0..POINTS_PER_VESSEL {
            if n == out.len() {
                return n;
            }
            let t = k as f32 / (POINTS_PER_VESSEL - 1) as f32;
            let x = (s[0] + t * (s[2] - s[0]) + 0.5) as i32 as f32;
            let y = (s[1] + t * (s[3] - s[1]) + 0.5) as i32 as f32;
            out[n] = [x + dx, y + dy];
            n += 1;
        }
    }
    n
}

// ---------------------------------------------------------------------------------------------
// An assignment problem with a known unique optimum

/// Side of the assignment problem: the solver's capacity.
pub const ASSIGNMENT_SIDE: usize = MAX_ASSIGNMENT;

/// The column assigned to row `r` in the optimum: a fixed permutation of `0..ASSIGNMENT_SIDE`
/// (`r·PERM_STRIDE mod n`, a bijection because the stride is odd and `n` a power of two).
pub const fn optimal_column(r: usize) -> usize {
    const PERM_STRIDE: usize = 37;
    (r * PERM_STRIDE + 11) % ASSIGNMENT_SIDE
}

/// Fills `ws` with a `ASSIGNMENT_SIDE²` problem whose unique optimum is [`optimal_column`]: those
/// pairs cost `[0, 0.5)`, every other pair `[1, 2)`, so replacing any optimal pair costs at least
/// 1 more and saves at most 0.5. Returns the optimal total.
pub fn assignment_problem(ws: &mut AssignmentWorkspace) -> f64 {
    let n = ASSIGNMENT_SIDE;
    if ws.reset(n, n).is_err() {
        panic!("ASSIGNMENT_SIDE is the capacity");
    }
    let mut total = 0.0;
    for r in 0..n {
        let best = optimal_column(r);
        for (c, v) in ws.cost_row_mut(r).iter_mut().enumerate() {
            let u = f64::from(unit((r * n + c) as u32 ^ 0x5eed_0000));
            *v = if c == best { 0.5 * u } else { 1.0 + u };
        }
        total += ws.cost(r, best);
    }
    total
}

// ---------------------------------------------------------------------------------------------
// A biplane pair of the centerline curve, for the whole pipeline

/// Radius of the simulated vessel in [`biplane_frames`], pixels of a `W`-wide image (scaled with
/// the frame size).
pub const FRAME_VESSEL_RADIUS_PX: f64 = 3.0;
/// Points sampled along [`frame_curve_point`]'s curve by [`biplane_frames`].
pub const FRAME_CURVE_POINTS: usize = 121;

/// Point `i` of `n` along the 3D curve drawn by [`biplane_frames`] (millimetres): about 80 mm
/// long, mostly along `y` (across the epipolar lines of [`biplane`], which run along rows) and
/// bending in both `x` and `z`, so both views see it without foreshortening.
pub fn frame_curve_point(i: usize, n: usize) -> Point3<f64> {
    let s = i as f64 / (n.max(2) - 1) as f64 * 2.0 - 1.0;
    Point3::new(
        14.0 * s * s - 7.0 + 6.0 * s,
        34.0 * s,
        12.0 * s * s * s - 8.0 * s + 3.0,
    )
}

/// Raw 16-bit frames (vessels dark) of [`frame_curve_point`]'s curve seen by [`biplane`]'s two
/// views: a sloping background with hash noise and a tube of radius [`FRAME_VESSEL_RADIUS_PX`]
/// darkened by its chord length. The whole pipeline must find the curve in both and triangulate
/// it back to within about a millimetre.
pub fn biplane_frames<const FW: usize, const FH: usize>(
    a: &mut ImageU16<FW, FH>,
    b: &mut ImageU16<FW, FH>,
) {
    let (ca, cb) = biplane_sized(FW);
    let r = FRAME_VESSEL_RADIUS_PX * FW as f64 / W as f64;
    for (view, (img, cam)) in [(a, &ca), (b, &cb)].into_iter().enumerate() {
        for (y, row) in img.rows_mut().iter_mut().enumerate() {
            for (x, p) in row.iter_mut().enumerate() {
                let n = unit((view * FW * FH + y * FW + x) as u32) - 0.5;
                let (u, v) = (
                    x as f32 * W as f32 / FW as f32,
                    y as f32 * H as f32 / FH as f32,
                );
                *p = (36_000.0 + 40.0 * u + 25.0 * v + 600.0 * n) as u16;
            }
        }
        for i in 1..FRAME_CURVE_POINTS {
            let (p0, p1) = match (
                cam.project(&frame_curve_point(i - 1, FRAME_CURVE_POINTS)),
                cam.project(&frame_curve_point(i, FRAME_CURVE_POINTS)),
            ) {
                (Ok(p0), Ok(p1)) => (p0, p1),
                _ => continue,
            };
            let (x0, x1) = (p0.x.min(p1.x) - r - 1.0, p0.x.max(p1.x) + r + 1.0);
            let (y0, y1) = (p0.y.min(p1.y) - r - 1.0, p0.y.max(p1.y) + r + 1.0);
            let d = p1 - p0;
            let len2 = d.norm_squared().max(1e-12);
            for y in (y0.max(0.0) as usize)..=(y1.min((FH - 1) as f64) as usize) {
                for x in (x0.max(0.0) as usize)..=(x1.min((FW - 1) as f64) as usize) {
                    let q = nalgebra::Point2::new(x as f64, y as f64);
                    let t = ((q - p0).dot(&d) / len2).clamp(0.0, 1.0);
                    let dist = (q - (p0 + d * t)).norm();
                    if dist < r {
                        let chord = nalgebra::ComplexField::sqrt(r * r - dist * dist) / r;
                        let v = (f64::from(img.rows()[y][x]) * (1.0 - 0.35 * chord)) as u16;
                        if v < img.rows()[y][x] {
                            img.set(x, y, v);
                        }
                    }
                }
            }
        }
    }
}

/// Distance of `p` (millimetres) to [`frame_curve_point`]'s curve, sampled finely.
pub fn distance_to_curve(p: &Point3<f64>) -> f64 {
    let n = 4 * FRAME_CURVE_POINTS;
    let mut best = f64::INFINITY;
    for i in 1..n {
        let (a, b) = (frame_curve_point(i - 1, n), frame_curve_point(i, n));
        let d = b - a;
        let t = ((p - a).dot(&d) / d.norm_squared().max(1e-12)).clamp(0.0, 1.0);
        best = best.min((p - (a + d * t)).norm());
    }
    best
}

//! Procedural texture: seeded 2D value noise with its analytic gradient, fractal sums of it,
//! and a hash for per-pixel camera noise. Everything is a pure function of its inputs and the
//! seed, so frames can be rendered in any order (or on any number of threads) with the same bytes.

/// 32-bit integer hash (Wellons' `lowbias32`), the lattice values of the noise.
#[inline]
pub fn hash32(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^= x >> 16;
    x
}

/// Hash of a lattice point `(i, j)` under `seed`, uniform in `[0, 1)`.
#[inline]
fn lattice(i: i32, j: i32, seed: u32) -> f32 {
    let h =
        hash32((i as u32).wrapping_mul(0x8da6_b343) ^ (j as u32).wrapping_mul(0xd816_3841) ^ seed);
    (h >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
}

/// Value noise at `(x, y)` (lattice spacing 1) with its gradient: `(v, dv/dx, dv/dy)`,
/// `v` in `[0, 1]`, smooth (C¹, quintic fade).
#[inline]
pub fn value_noise(x: f32, y: f32, seed: u32) -> (f32, f32, f32) {
    let (fx, fy) = (x.floor(), y.floor());
    let (i, j) = (fx as i32, fy as i32);
    let (tx, ty) = (x - fx, y - fy);
    let fade = |t: f32| t * t * t * (t * (t * 6.0 - 15.0) + 10.0);
    let dfade = |t: f32| 30.0 * t * t * (t * (t - 2.0) + 1.0);
    let (u, v) = (fade(tx), fade(ty));
    let (du, dv) = (dfade(tx), dfade(ty));
    let a = lattice(i, j, seed);
    let b = lattice(i + 1, j, seed);
    let c = lattice(i, j + 1, seed);
    let d = lattice(i + 1, j + 1, seed);
    let k1 = b - a;
    let k2 = c - a;
    let k3 = a - b - c + d;
    (
        a + k1 * u + k2 * v + k3 * u * v,
        du * (k1 + k3 * v),
        dv * (k2 + k3 * u),
    )
}

/// Fractal sum of `octaves` value-noise octaves (each twice the frequency and half the weight
/// of the one before, the lattice turned by about 37° each time so that no axis shows),
/// normalised to `[0, 1]`, with its gradient.
#[inline]
pub fn fbm(x: f32, y: f32, seed: u32, octaves: u32) -> (f32, f32, f32) {
    // Rotation by 0.65 rad and scaling by 2.
    const C: f32 = 0.796_084;
    const S: f32 = 0.605_186;
    let (mut v, mut gx, mut gy) = (0.0, 0.0, 0.0);
    let (mut amp, mut norm) = (1.0f32, 0.0f32);
    // Coordinates of the octave and the Jacobian back to (x, y): rows (a, b), (c, d).
    let (mut px, mut py) = (x, y);
    let (mut ja, mut jb, mut jc, mut jd) = (1.0f32, 0.0f32, 0.0f32, 1.0f32);
    for o in 0..octaves {
        let (n, nx, ny) = value_noise(px, py, seed.wrapping_add(o.wrapping_mul(0x9e37_79b9)));
        v += amp * n;
        gx += amp * (nx * ja + ny * jc);
        gy += amp * (nx * jb + ny * jd);
        norm += amp;
        amp *= 0.5;
        let (qx, qy) = (2.0 * (C * px - S * py), 2.0 * (S * px + C * py));
        (px, py) = (qx + 17.3, qy - 9.1);
        let (na, nb) = (2.0 * (C * ja - S * jc), 2.0 * (C * jb - S * jd));
        let (nc, nd) = (2.0 * (S * ja + C * jc), 2.0 * (S * jb + C * jd));
        (ja, jb, jc, jd) = (na, nb, nc, nd);
    }
    (v / norm, gx / norm, gy / norm)
}

/// Ridged noise in `[0, 1]`: 1 on the zero crossings of centred two-octave noise, a network
/// of thin winding lines (capillaries on the kidney capsule, strands in fat).
#[inline]
pub fn ridges(x: f32, y: f32, seed: u32) -> f32 {
    let (n, _, _) = fbm(x, y, seed, 2);
    let r = 1.0 - (2.0 * n - 1.0).abs() * 2.5;
    let r = r.max(0.0);
    r * r
}

/// Approximately standard normal value for pixel `p` of frame `frame` (Irwin–Hall sum of four
/// hashed uniforms, rescaled): cheap camera noise that does not depend on the render order.
#[inline]
pub fn pixel_normal(seed: u32, frame: u32, p: u32, channel: u32) -> f32 {
    let base = hash32(seed ^ hash32(frame.wrapping_mul(0x27d4_eb2d) ^ hash32(p * 3 + channel)));
    let mut s = 0.0;
    let mut h = base;
    for _ in 0..2 {
        h = hash32(h);
        s += (h & 0xffff) as f32 + (h >> 16) as f32;
    }
    // Four uniforms on [0, 65535]: mean 2·65535, variance 4·65536²/12.
    (s - 2.0 * 65535.0) / (65536.0 * (4.0f32 / 12.0).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_bounded_and_its_gradient_matches_finite_differences() {
        let h = 1e-3;
        for k in 0..200 {
            let (x, y) = (k as f32 * 0.173 - 7.0, k as f32 * 0.291 + 3.0);
            let (v, gx, gy) = value_noise(x, y, 5);
            assert!((0.0..=1.0).contains(&v));
            let nx = (value_noise(x + h, y, 5).0 - value_noise(x - h, y, 5).0) / (2.0 * h);
            let ny = (value_noise(x, y + h, 5).0 - value_noise(x, y - h, 5).0) / (2.0 * h);
            assert!(
                (nx - gx).abs() < 0.02 && (ny - gy).abs() < 0.02,
                "{gx} {nx} {gy} {ny}"
            );
        }
    }

    #[test]
    fn fbm_gradient_matches_finite_differences() {
        let h = 1e-3;
        for k in 0..100 {
            let (x, y) = (k as f32 * 0.173 - 7.0, k as f32 * 0.291 + 3.0);
            let (v, gx, gy) = fbm(x, y, 9, 3);
            assert!((0.0..=1.0).contains(&v));
            let nx = (fbm(x + h, y, 9, 3).0 - fbm(x - h, y, 9, 3).0) / (2.0 * h);
            let ny = (fbm(x, y + h, 9, 3).0 - fbm(x, y - h, 9, 3).0) / (2.0 * h);
            assert!(
                (nx - gx).abs() < 0.05 && (ny - gy).abs() < 0.05,
                "{gx} {nx} {gy} {ny}"
            );
        }
    }

    #[test]
    fn pixel_noise_has_unit_variance_and_zero_mean() {
        let xs: Vec<f32> = (0..40_000).map(|p| pixel_normal(3, 7, p, 1)).collect();
        let m = xs.iter().sum::<f32>() / xs.len() as f32;
        let v = xs.iter().map(|x| (x - m) * (x - m)).sum::<f32>() / xs.len() as f32;
        assert!(m.abs() < 0.02, "mean {m}");
        assert!((v - 1.0).abs() < 0.03, "variance {v}");
        assert_ne!(pixel_normal(3, 7, 5, 0), pixel_normal(3, 8, 5, 0));
    }
}

//! Connected components of binary masks (8-connectivity), without recursion.
//!
//! Labelling is a breadth-first flood fill whose queue lives in the caller's
//! [`ComponentsWorkspace`]: every pixel enters the queue at most once, so labelling a `W × H` mask
//! costs at most `10·W·H` pixel visits whatever the mask looks like (one pass over the mask and
//! the 3 × 3 neighbourhood of each queued pixel; a recursive fill would need a stack as deep as the
//! largest component). Each call counts its visits in [`ComponentsWorkspace::visits`].

use crate::image::{Image, Mask};

/// Scratch memory for connected-component operations on `W × H` masks.
pub struct ComponentsWorkspace<const W: usize, const H: usize> {
    /// Label of each pixel after [`label`]: 0 for background, 1..=n for the components.
    pub labels: Image<u32, W, H>,
    queue: Image<u32, W, H>,
    /// Pixel visits of the last call: its passes over the image and the in-image 3 × 3
    /// neighbourhood of every queued pixel (the bound each function states).
    pub visits: usize,
}

impl<const W: usize, const H: usize> ComponentsWorkspace<W, H> {
    /// A zeroed workspace. Usable in a `static`.
    pub const fn new() -> Self {
        Self {
            labels: Image::filled(0),
            queue: Image::filled(0),
            visits: 0,
        }
    }
}

impl<const W: usize, const H: usize> Default for ComponentsWorkspace<W, H> {
    fn default() -> Self {
        Self::new()
    }
}

/// The memory of the functions here: the labels, the queue and the visit count. A
/// [`ComponentsWorkspace`] owns them; [`ComponentsIn`] borrows them from another stage's idle
/// images.
pub trait ComponentsScratch<const W: usize, const H: usize> {
    /// The labels, the queue and the visit count of the last call.
    fn parts(&mut self) -> (&mut Image<u32, W, H>, &mut Image<u32, W, H>, &mut usize);
}

impl<const W: usize, const H: usize> ComponentsScratch<W, H> for ComponentsWorkspace<W, H> {
    fn parts(&mut self) -> (&mut Image<u32, W, H>, &mut Image<u32, W, H>, &mut usize) {
        (&mut self.labels, &mut self.queue, &mut self.visits)
    }
}

/// The components' memory borrowed: labels and queue from images another stage lends (every
/// function here writes them before it reads them).
pub struct ComponentsIn<'a, const W: usize, const H: usize> {
    /// Label of each pixel after [`label`].
    pub labels: &'a mut Image<u32, W, H>,
    /// The fill's queue.
    pub queue: &'a mut Image<u32, W, H>,
    /// Pixel visits of the last call.
    pub visits: &'a mut usize,
}

impl<const W: usize, const H: usize> ComponentsScratch<W, H> for ComponentsIn<'_, W, H> {
    fn parts(&mut self) -> (&mut Image<u32, W, H>, &mut Image<u32, W, H>, &mut usize) {
        (self.labels, self.queue, self.visits)
    }
}

/// A component's pixel count and bounding box (inclusive pixel coordinates).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Extent {
    size: u32,
    x0: usize,
    x1: usize,
    y0: usize,
    y1: usize,
}

impl Extent {
    /// The squared diagonal of the bounding box over the pixel count: about length / width for
    /// a straight band (a band 40 px long and 4 px wide gives 10), 2 to 2.6 for a square or a
    /// disc of any size.
    fn elongation(&self) -> f32 {
        let w = (self.x1 - self.x0 + 1) as f32;
        let h = (self.y1 - self.y0 + 1) as f32;
        (w * w + h * h) / self.size as f32
    }
}

/// Flood-fills from pixel `start` (already labelled `lab`) through pixels of `mask` that are still
/// unlabelled, marking them `lab`. Returns the component's size and bounding box; adds the
/// neighbourhood visits to `visits`.
fn flood<const W: usize, const H: usize>(
    mask: &Mask<W, H>,
    labels: &mut [u32],
    queue: &mut [u32],
    (start, lab): (usize, u32),
    visits: &mut usize,
) -> Extent {
    let m = mask.as_slice();
    let mut head = 0usize;
    let mut tail = 1usize;
    queue[0] = start as u32;
    let mut e = Extent {
        size: 0,
        x0: start % W,
        x1: start % W,
        y0: start / W,
        y1: start / W,
    };
    while head < tail {
        let i = queue[head] as usize;
        head += 1;
        let (x, y) = (i % W, i / W);
        e.x0 = e.x0.min(x);
        e.x1 = e.x1.max(x);
        e.y0 = e.y0.min(y);
        e.y1 = e.y1.max(y);
        let x0 = x.saturating_sub(1);
        let x1 = (x + 1).min(W - 1);
        let y0 = y.saturating_sub(1);
        let y1 = (y + 1).min(H - 1);
        *visits += (x1 - x0 + 1) * (y1 - y0 + 1);
        for ny in y0..=y1 {
            for nx in x0..=x1 {
                let j = ny * W + nx;
                if m[j] && labels[j] == 0 {
                    labels[j] = lab;
                    queue[tail] = j as u32;
                    tail += 1;
                }
            }
        }
    }
    e.size = tail as u32;
    e
}

/// Labels the 8-connected components of `mask` into the scratch's labels (row-major scan order). Returns
/// the number of components (at most `W·H / 2 + 1`). At most `10·W·H` pixel visits.
pub fn label<const W: usize, const H: usize>(
    mask: &Mask<W, H>,
    ws: &mut impl ComponentsScratch<W, H>,
) -> usize {
    let (labels, queue, visits) = ws.parts();
    labels.fill(0);
    *visits = W * H;
    let mut n = 0u32;
    for i in 0..W * H {
        if mask.as_slice()[i] && labels.as_slice()[i] == 0 {
            n += 1;
            labels.as_mut_slice()[i] = n;
            flood(
                mask,
                labels.as_mut_slice(),
                queue.as_mut_slice(),
                (i, n),
                visits,
            );
        }
    }
    n as usize
}

/// What [`remove_small`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct RemovalStats {
    /// Components kept.
    pub kept: usize,
    /// Components removed.
    pub removed: usize,
    /// Pixels left in the mask.
    pub pixels: usize,
}

/// Removes from `mask` every 8-connected component with fewer than `min_size` pixels
/// (scikit-image's `remove_small_objects` with `connectivity=2`). At most `11·W·H` pixel visits.
pub fn remove_small<const W: usize, const H: usize>(
    mask: &mut Mask<W, H>,
    min_size: usize,
    ws: &mut impl ComponentsScratch<W, H>,
) -> RemovalStats {
    remove_small_or_compact(mask, min_size, 0.0, ws)
}

/// Removes from `mask` every 8-connected component with fewer than `min_size` pixels, and every
/// component that is not elongated: whose bounding box's squared diagonal over its pixel count
/// is below `min_elongation`. That ratio is about length / width for a straight band (a band
/// 40 px long and 4 px wide gives 10) and 2 to 2.6 for a square or a disc of any size; a
/// branching tree spans a box far larger than its pixels. `min_elongation` 0 keeps every
/// component of `min_size` or more ([`remove_small`]). At most `11·W·H` pixel visits.
pub fn remove_small_or_compact<const W: usize, const H: usize>(
    mask: &mut Mask<W, H>,
    min_size: usize,
    min_elongation: f32,
    ws: &mut impl ComponentsScratch<W, H>,
) -> RemovalStats {
    let (labels, queue, visits) = ws.parts();
    labels.fill(0);
    *visits = W * H;
    let mut stats = RemovalStats::default();
    let mut n = 0u32;
    for i in 0..W * H {
        if mask.as_slice()[i] && labels.as_slice()[i] == 0 {
            n += 1;
            labels.as_mut_slice()[i] = n;
            let e = flood(
                mask,
                labels.as_mut_slice(),
                queue.as_mut_slice(),
                (i, n),
                visits,
            );
            if (e.size as usize) < min_size || e.elongation() < min_elongation {
                // The queue holds the component's pixels; they are labelled, so clearing them
                // changes no later fill.
                let m = mask.as_mut_slice();
                for &q in &queue.as_slice()[..e.size as usize] {
                    m[q as usize] = false;
                }
                *visits += e.size as usize;
                stats.removed += 1;
            } else {
                stats.kept += 1;
                stats.pixels += e.size as usize;
            }
        }
    }
    stats
}

/// Writes into `out` the pixels of `mask` that are 8-connected, through `mask`, to the image
/// border (used to find the dark surround of a circular field of view). Returns their count.
/// At most `10·W·H` pixel visits.
pub fn connected_to_border<const W: usize, const H: usize>(
    mask: &Mask<W, H>,
    ws: &mut impl ComponentsScratch<W, H>,
    out: &mut Mask<W, H>,
) -> usize {
    connected_to(
        mask,
        |x, y| x == 0 || y == 0 || x == W - 1 || y == H - 1,
        ws,
        out,
    )
}

/// Writes into `out` the pixels of `mask` that are 8-connected, through `mask`, to a pixel of
/// `seeds` in `mask`: the components of `mask` that hold a seed, whole. Returns their count.
/// At most `10·W·H` pixel visits.
pub fn connected_to_seeds<const W: usize, const H: usize>(
    mask: &Mask<W, H>,
    seeds: &Mask<W, H>,
    ws: &mut impl ComponentsScratch<W, H>,
    out: &mut Mask<W, H>,
) -> usize {
    connected_to(mask, |x, y| seeds.as_slice()[y * W + x], ws, out)
}

/// The pixels of `mask` 8-connected through it to a pixel `(x, y)` of `mask` where `seed` holds.
fn connected_to<const W: usize, const H: usize>(
    mask: &Mask<W, H>,
    seed: impl Fn(usize, usize) -> bool,
    ws: &mut impl ComponentsScratch<W, H>,
    out: &mut Mask<W, H>,
) -> usize {
    let (labels, queue, visits) = ws.parts();
    labels.fill(0);
    *visits = W * H;
    let mut total = 0u32;
    for i in 0..W * H {
        if mask.as_slice()[i] && labels.as_slice()[i] == 0 && seed(i % W, i / W) {
            labels.as_mut_slice()[i] = 1;
            total += flood(
                mask,
                labels.as_mut_slice(),
                queue.as_mut_slice(),
                (i, 1),
                visits,
            )
            .size;
        }
    }
    for (o, &l) in out.as_mut_slice().iter_mut().zip(labels.as_slice()) {
        *o = l != 0;
    }
    total as usize
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    #[test]
    fn labels_diagonal_as_one_component() {
        let mut m = Mask::<6, 6>::filled(false);
        for i in 0..4 {
            m.set(i, i, true);
        }
        m.set(5, 0, true);
        let mut ws = ComponentsWorkspace::new();
        assert_eq!(label(&m, &mut ws), 2);
        let labels = ws.labels.as_slice();
        assert_eq!(labels.iter().filter(|&&l| l == 1).count(), 4);
        assert_eq!(labels.iter().filter(|&&l| l == 2).count(), 1);
    }

    #[test]
    fn removes_small_components_only() {
        let mut m = Mask::<8, 8>::filled(false);
        for x in 0..6 {
            m.set(x, 2, true);
        }
        m.set(7, 7, true);
        let mut ws = ComponentsWorkspace::new();
        let s = remove_small(&mut m, 3, &mut ws);
        assert_eq!(
            s,
            RemovalStats {
                kept: 1,
                removed: 1,
                pixels: 6
            }
        );
        assert!(!m.get(7, 7).unwrap());
    }

    #[test]
    fn compact_components_are_removed_elongated_ones_kept() {
        // A 12 × 2 band (elongation (144 + 4) / 24 = 6.2), a 5 × 5 square (50 / 25 = 2) and an
        // L of two 1 × 8 arms (128 / 15 = 8.5).
        let mut m = Mask::<24, 24>::filled(false);
        for x in 0..12 {
            m.set(x, 1, true);
            m.set(x, 2, true);
        }
        for y in 10..15 {
            for x in 10..15 {
                m.set(x, y, true);
            }
        }
        for i in 0..8 {
            m.set(2, 12 + i, true);
            m.set(2 + i, 19, true);
        }
        let mut ws = ComponentsWorkspace::new();
        let mut kept = m.clone();
        let s = remove_small_or_compact(&mut kept, 10, 3.0, &mut ws);
        assert_eq!((s.kept, s.removed, s.pixels), (2, 1, 24 + 15));
        assert!(kept.get(0, 1).unwrap() && !kept.get(12, 12).unwrap() && kept.get(9, 19).unwrap());
        let s = remove_small_or_compact(&mut m, 10, 7.0, &mut ws);
        assert_eq!((s.kept, s.removed, s.pixels), (1, 2, 15));
        // 0 keeps every component of the size, as `remove_small` does.
        let mut m = kept.clone();
        assert_eq!(remove_small_or_compact(&mut m, 10, 0.0, &mut ws).kept, 2);
        assert_eq!(m, kept);
    }

    #[test]
    fn seeded_components_are_kept_whole() {
        let mut m = Mask::<9, 9>::filled(false);
        for x in 0..4 {
            m.set(x, 1, true); // seeded at its right end
            m.set(x + 5, 6, true); // no seed
        }
        m.set(8, 8, true); // a seed on its own pixel
        let mut seeds = Mask::filled(false);
        seeds.set(3, 1, true);
        seeds.set(8, 8, true);
        seeds.set(4, 4, true); // outside the mask: seeds nothing
        let mut ws = ComponentsWorkspace::new();
        let mut out = Mask::filled(true);
        assert_eq!(connected_to_seeds(&m, &seeds, &mut ws, &mut out), 5);
        assert!(out.get(0, 1).unwrap() && out.get(8, 8).unwrap());
        assert!(!out.get(5, 6).unwrap() && !out.get(4, 4).unwrap());
    }

    #[test]
    fn full_and_empty_masks() {
        let mut ws = ComponentsWorkspace::<5, 4>::new();
        let mut full = Mask::filled(true);
        assert_eq!(label(&full, &mut ws), 1);
        assert_eq!(remove_small(&mut full, 21, &mut ws).pixels, 0);
        let empty = Mask::<5, 4>::filled(false);
        assert_eq!(label(&empty, &mut ws), 0);
    }

    #[test]
    fn border_connected_skips_interior_blob() {
        let mut m = Mask::<7, 7>::filled(false);
        m.set(0, 0, true);
        m.set(1, 1, true);
        m.set(3, 3, true);
        let mut ws = ComponentsWorkspace::new();
        let mut out = Mask::filled(false);
        assert_eq!(connected_to_border(&m, &mut ws, &mut out), 2);
        assert!(out.get(1, 1).unwrap() && !out.get(3, 3).unwrap());
    }

    /// Adversarial masks of `N × N`: all set, none, 1-px checkerboard (one 8-connected
    /// component), 1-px stripes, a 1-px grid, and half-density noise.
    pub(crate) fn adversarial_masks<const N: usize>() -> [(&'static str, Mask<N, N>); 6] {
        let make = |f: &dyn Fn(usize, usize) -> bool| {
            let mut m = Mask::<N, N>::filled(false);
            for y in 0..N {
                for x in 0..N {
                    m.set(x, y, f(x, y));
                }
            }
            m
        };
        let noise = |x: usize, y: usize| {
            let h = ((y * N + x) as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            (h >> 63) == 1
        };
        [
            ("all", make(&|_, _| true)),
            ("none", make(&|_, _| false)),
            ("checkerboard", make(&|x, y| (x + y) % 2 == 0)),
            ("stripes", make(&|x, _| x % 2 == 0)),
            ("grid", make(&|x, y| x % 3 == 0 || y % 3 == 0)),
            ("noise", make(&noise)),
        ]
    }

    /// The counted work stays within each function's stated bound on adversarial masks, and a
    /// full mask visits exactly one pass plus every pixel's in-image neighbourhood.
    #[test]
    fn pixel_visits_within_bounds() {
        const N: usize = 48;
        let area = N * N;
        let mut ws = Box::new(ComponentsWorkspace::<N, N>::new());
        let mut out = Box::new(Mask::filled(false));
        for (name, m) in adversarial_masks::<N>() {
            label(&m, &mut *ws);
            assert!(ws.visits <= 10 * area, "{name}: label {}", ws.visits);
            if name == "all" {
                assert_eq!(ws.visits, area + (3 * N - 2) * (3 * N - 2));
            }
            if name == "none" {
                assert_eq!(ws.visits, area);
            }
            connected_to_border(&m, &mut *ws, &mut out);
            assert!(ws.visits <= 10 * area, "{name}: border {}", ws.visits);
            connected_to_seeds(&m, &m, &mut *ws, &mut out);
            assert!(ws.visits <= 10 * area, "{name}: seeds {}", ws.visits);
            let mut mm = m.clone();
            remove_small(&mut mm, 40, &mut *ws);
            assert!(ws.visits <= 11 * area, "{name}: remove_small {}", ws.visits);
            let mut mm = m.clone();
            remove_small_or_compact(&mut mm, 40, 1e9, &mut *ws);
            assert!(ws.visits <= 11 * area, "{name}: compact {}", ws.visits);
        }
    }
}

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
    /// Pixel count of each label (index = label; entry 0 unused). Valid for labels 1..=n.
    pub sizes: Image<u32, W, H>,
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
            sizes: Image::filled(0),
            visits: 0,
        }
    }

    /// The labels and the queue, lent as scratch to a later stage (every function here writes
    /// them before it reads them).
    pub(crate) fn labels_and_queue(&mut self) -> (&mut Image<u32, W, H>, &mut Image<u32, W, H>) {
        (&mut self.labels, &mut self.queue)
    }
}

impl<const W: usize, const H: usize> Default for ComponentsWorkspace<W, H> {
    fn default() -> Self {
        Self::new()
    }
}

/// Flood-fills from pixel `start` (already labelled `lab`) through pixels of `mask` that are still
/// unlabelled, marking them `lab`. Returns the component size; adds the neighbourhood visits to
/// `visits`.
fn flood<const W: usize, const H: usize>(
    mask: &Mask<W, H>,
    labels: &mut [u32],
    queue: &mut [u32],
    (start, lab): (usize, u32),
    visits: &mut usize,
) -> u32 {
    let m = mask.as_slice();
    let mut head = 0usize;
    let mut tail = 1usize;
    queue[0] = start as u32;
    while head < tail {
        let i = queue[head] as usize;
        head += 1;
        let (x, y) = (i % W, i / W);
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
    tail as u32
}

/// Labels the 8-connected components of `mask` into `ws.labels` (row-major scan order) and their
/// sizes into `ws.sizes`. Returns the number of components (at most `W·H / 2 + 1`). At most
/// `10·W·H` pixel visits.
pub fn label<const W: usize, const H: usize>(
    mask: &Mask<W, H>,
    ws: &mut ComponentsWorkspace<W, H>,
) -> usize {
    ws.labels.fill(0);
    ws.visits = W * H;
    let mut n = 0u32;
    for i in 0..W * H {
        if mask.as_slice()[i] && ws.labels.as_slice()[i] == 0 {
            n += 1;
            ws.labels.as_mut_slice()[i] = n;
            let size = flood(
                mask,
                ws.labels.as_mut_slice(),
                ws.queue.as_mut_slice(),
                (i, n),
                &mut ws.visits,
            );
            ws.sizes.as_mut_slice()[n as usize] = size;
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
    ws: &mut ComponentsWorkspace<W, H>,
) -> RemovalStats {
    let n = label(mask, ws);
    let sizes = ws.sizes.as_slice();
    let mut stats = RemovalStats::default();
    for &s in &sizes[1..=n.min(W * H - 1)] {
        if (s as usize) < min_size {
            stats.removed += 1;
        } else {
            stats.kept += 1;
        }
    }
    ws.visits += W * H;
    for (p, &l) in mask.as_mut_slice().iter_mut().zip(ws.labels.as_slice()) {
        if l != 0 && (sizes[l as usize] as usize) < min_size {
            *p = false;
        }
        stats.pixels += *p as usize;
    }
    stats
}

/// Writes into `out` the pixels of `mask` that are 8-connected, through `mask`, to the image
/// border (used to find the dark surround of a circular field of view). Returns their count.
/// At most `10·W·H` pixel visits.
pub fn connected_to_border<const W: usize, const H: usize>(
    mask: &Mask<W, H>,
    ws: &mut ComponentsWorkspace<W, H>,
    out: &mut Mask<W, H>,
) -> usize {
    ws.labels.fill(0);
    ws.visits = W * H;
    let mut total = 0u32;
    for i in 0..W * H {
        let (x, y) = (i % W, i / W);
        let on_border = x == 0 || y == 0 || x == W - 1 || y == H - 1;
        if on_border && mask.as_slice()[i] && ws.labels.as_slice()[i] == 0 {
            ws.labels.as_mut_slice()[i] = 1;
            total += flood(
                mask,
                ws.labels.as_mut_slice(),
                ws.queue.as_mut_slice(),
                (i, 1),
                &mut ws.visits,
            );
        }
    }
    for (o, &l) in out.as_mut_slice().iter_mut().zip(ws.labels.as_slice()) {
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
        assert_eq!(ws.sizes.as_slice()[1] + ws.sizes.as_slice()[2], 5);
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
            label(&m, &mut ws);
            assert!(ws.visits <= 10 * area, "{name}: label {}", ws.visits);
            if name == "all" {
                assert_eq!(ws.visits, area + (3 * N - 2) * (3 * N - 2));
            }
            if name == "none" {
                assert_eq!(ws.visits, area);
            }
            connected_to_border(&m, &mut ws, &mut out);
            assert!(ws.visits <= 10 * area, "{name}: border {}", ws.visits);
            let mut mm = m.clone();
            remove_small(&mut mm, 40, &mut ws);
            assert!(ws.visits <= 11 * area, "{name}: remove_small {}", ws.visits);
        }
    }
}

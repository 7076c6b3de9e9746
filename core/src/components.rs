//! Connected components of binary masks (8-connectivity), without recursion.
//!
//! Labelling is a breadth-first flood fill whose queue lives in the caller's
//! [`ComponentsWorkspace`]: every pixel enters the queue at most once, so labelling a `W × H` mask
//! costs at most `9·W·H` pixel visits whatever the mask looks like (a recursive fill would need a
//! stack as deep as the largest component).

use crate::image::{Image, Mask};

/// Scratch memory for connected-component operations on `W × H` masks.
pub struct ComponentsWorkspace<const W: usize, const H: usize> {
    /// Label of each pixel after [`label`]: 0 for background, 1..=n for the components.
    pub labels: Image<u32, W, H>,
    queue: Image<u32, W, H>,
    /// Pixel count of each label (index = label; entry 0 unused). Valid for labels 1..=n.
    pub sizes: Image<u32, W, H>,
}

impl<const W: usize, const H: usize> ComponentsWorkspace<W, H> {
    /// A zeroed workspace. Usable in a `static`.
    pub const fn new() -> Self {
        Self {
            labels: Image::filled(0),
            queue: Image::filled(0),
            sizes: Image::filled(0),
        }
    }
}

impl<const W: usize, const H: usize> Default for ComponentsWorkspace<W, H> {
    fn default() -> Self {
        Self::new()
    }
}

/// Flood-fills from pixel `start` (already labelled `lab`) through pixels of `mask` that are still
/// unlabelled, marking them `lab`. Returns the component size.
fn flood<const W: usize, const H: usize>(
    mask: &Mask<W, H>,
    labels: &mut [u32],
    queue: &mut [u32],
    start: usize,
    lab: u32,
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
/// sizes into `ws.sizes`. Returns the number of components (at most `W·H / 2 + 1`).
pub fn label<const W: usize, const H: usize>(
    mask: &Mask<W, H>,
    ws: &mut ComponentsWorkspace<W, H>,
) -> usize {
    ws.labels.fill(0);
    let mut n = 0u32;
    for i in 0..W * H {
        if mask.as_slice()[i] && ws.labels.as_slice()[i] == 0 {
            n += 1;
            ws.labels.as_mut_slice()[i] = n;
            let size = flood(
                mask,
                ws.labels.as_mut_slice(),
                ws.queue.as_mut_slice(),
                i,
                n,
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
/// (scikit-image's `remove_small_objects` with `connectivity=2`). At most `10·W·H` pixel visits.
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
/// At most `9·W·H` pixel visits.
pub fn connected_to_border<const W: usize, const H: usize>(
    mask: &Mask<W, H>,
    ws: &mut ComponentsWorkspace<W, H>,
    out: &mut Mask<W, H>,
) -> usize {
    ws.labels.fill(0);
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
                i,
                1,
            );
        }
    }
    for (o, &l) in out.as_mut_slice().iter_mut().zip(ws.labels.as_slice()) {
        *o = l != 0;
    }
    total as usize
}

#[cfg(test)]
mod tests {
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
}

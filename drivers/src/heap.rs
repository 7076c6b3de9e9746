//! Heap placement of the core's large, fixed-size workspaces.
//!
//! Core workspaces are `const`-constructible so a controller can put them in a `static`. On the
//! host they are too large for a thread's stack (a 256×256 biplane workspace is megabytes), and
//! `Box::new(Workspace::new())` may build the value on the stack first, especially in debug builds.
//! [`boxed_zeroed`] allocates zeroed memory and never touches the stack.

use vesselnav_core::graph::{GraphPath, GraphWorkspace, SkeletonGraph};
use vesselnav_core::image::Image;
use vesselnav_core::skeleton::SkeletonWorkspace;

/// Types for which the all-zero bit pattern is a valid value.
///
/// # Safety
/// Implement only for types made of integers, floats, `bool`, arrays and structs of such types
/// (no references, no enums without a zero discriminant, no `NonZero*`, no padding-sensitive
/// invariants).
pub unsafe trait ZeroInit {}

// SAFETY: an image is a plain array of its pixels; zero is valid for these pixel types.
unsafe impl<const W: usize, const H: usize> ZeroInit for Image<u8, W, H> {}
// SAFETY: as above.
unsafe impl<const W: usize, const H: usize> ZeroInit for Image<u16, W, H> {}
// SAFETY: as above (all-zero bits are 0.0).
unsafe impl<const W: usize, const H: usize> ZeroInit for Image<f32, W, H> {}
// SAFETY: as above (all-zero bits are `false`).
unsafe impl<const W: usize, const H: usize> ZeroInit for Image<bool, W, H> {}

// SAFETY: images of `u32` and `u8` only; the all-zero workspace is the one `new()` builds.
unsafe impl<const W: usize, const H: usize> ZeroInit for SkeletonWorkspace<W, H> {}

// SAFETY: images of `u8` and `u32` only.
unsafe impl<const W: usize, const H: usize> ZeroInit for GraphWorkspace<W, H> {}
// SAFETY: arrays of integers and floats; all-zero is the empty graph `new()` builds.
unsafe impl ZeroInit for SkeletonGraph {}
// SAFETY: arrays of integers, floats and `(f32, u32)` pairs; all-zero is the empty path.
unsafe impl ZeroInit for GraphPath {}

/// Allocates a zero-initialised `T` directly on the heap.
pub fn boxed_zeroed<T: ZeroInit>() -> Box<T> {
    let b = Box::<T>::new_zeroed();
    // SAFETY: `T: ZeroInit` promises that all-zero bytes are a valid `T`.
    unsafe { b.assume_init() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zeroed_image_on_heap() {
        let img = boxed_zeroed::<Image<f32, 1024, 1024>>();
        assert!(img.as_slice().iter().all(|&p| p == 0.0));
        assert_eq!(img.as_slice().len(), 1024 * 1024);
    }

    #[test]
    fn zeroed_skeleton_workspaces_are_empty() {
        use vesselnav_core::graph::build;
        use vesselnav_core::skeleton::{skeletonize, SkeletonParams};
        let mask = boxed_zeroed::<Image<bool, 256, 256>>();
        let mut skel = boxed_zeroed::<Image<bool, 256, 256>>();
        let mut sws = boxed_zeroed::<SkeletonWorkspace<256, 256>>();
        let st = skeletonize(&mask, &mut skel, &SkeletonParams::DEFAULT, &mut sws).unwrap();
        assert_eq!(st.pixels, 0);
        let mut g = boxed_zeroed::<SkeletonGraph>();
        assert_eq!(g.num_nodes(), 0);
        let mut gws = boxed_zeroed::<GraphWorkspace<256, 256>>();
        assert_eq!(build(&skel, &mut g, &mut gws).unwrap().nodes, 0);
        let path = boxed_zeroed::<GraphPath>();
        assert_eq!(path.num_edges(), 0);
    }
}

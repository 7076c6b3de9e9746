//! Heap placement of the core's large, fixed-size workspaces.
//!
//! Core workspaces are `const`-constructible so a controller can put them in a `static`. On the
//! host they are too large for a thread's stack (a 256×256 biplane workspace is megabytes), and
//! `Box::new(Workspace::new())` may build the value on the stack first, especially in debug builds.
//! [`boxed_zeroed`] allocates zeroed memory and never touches the stack.

use vesselnav_core::image::Image;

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

// SAFETY: plain arrays of floats, integers and `bool`s (path points, shape-context counts,
// assignment matrices, alignment tables) and structs of them; all-zero is the empty workspace.
unsafe impl ZeroInit for vesselnav_core::matching::MatchWorkspace {}
// SAFETY: arrays of correspondences and pairs (floats, integers, `bool`s) and counters.
unsafe impl ZeroInit for vesselnav_core::matching::Matches {}
// SAFETY: arrays of points and branches (floats, integers) and counters.
unsafe impl ZeroInit for vesselnav_core::reconstruct::Reconstruction {}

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
    fn zeroed_matching_buffers_are_empty() {
        let m = boxed_zeroed::<vesselnav_core::matching::Matches>();
        assert!(m.is_empty() && m.all().is_empty());
        let r = boxed_zeroed::<vesselnav_core::reconstruct::Reconstruction>();
        assert!(r.is_empty() && r.all_points().is_empty());
        let _ws = boxed_zeroed::<vesselnav_core::matching::MatchWorkspace>();
    }

    #[test]
    fn zeroed_image_on_heap() {
        let img = boxed_zeroed::<Image<f32, 1024, 1024>>();
        assert!(img.as_slice().iter().all(|&p| p == 0.0));
        assert_eq!(img.as_slice().len(), 1024 * 1024);
    }
}

//! Placement of the core's large, fixed-size workspaces.
//!
//! Core workspaces are `const`-constructible so a controller can put them in a `static`. On the
//! host they are too large for a thread's stack (a 256×256 biplane workspace is megabytes), and
//! `Box::new(Workspace::new())` may build the value on the stack first, especially in debug builds.
//! [`boxed_zeroed`] (`std`) allocates zeroed memory and never touches the stack. [`ZeroInit`] is
//! available without `std` too, so bare-metal code (the emulated-MCU harness, a controller) can
//! place the same workspaces in zeroed RAM of its choosing.

use vesselnav_core::assignment::AssignmentWorkspace;
use vesselnav_core::components::ComponentsWorkspace;
use vesselnav_core::graph::{GraphPath, GraphWorkspace, SkeletonGraph};
use vesselnav_core::image::Image;
use vesselnav_core::paths::PathSet;
use vesselnav_core::shape_context::ShapeContexts;
use vesselnav_core::skeleton::SkeletonWorkspace;
use vesselnav_core::threshold::{Histogram, HysteresisWorkspace};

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
// SAFETY: as above.
unsafe impl<const W: usize, const H: usize> ZeroInit for Image<u32, W, H> {}
// SAFETY: as above (RGB pixels of three bytes).
unsafe impl<const W: usize, const H: usize> ZeroInit for Image<[u8; 3], W, H> {}
// SAFETY: as above (all-zero bits are 0.0).
unsafe impl<const W: usize, const H: usize> ZeroInit for Image<f32, W, H> {}
// SAFETY: as above (all-zero bits are `false`).
unsafe impl<const W: usize, const H: usize> ZeroInit for Image<bool, W, H> {}
// SAFETY: a queue of `u32` pixel indices (an `Image<u32>`); `new()` is all zeros.
unsafe impl<const W: usize, const H: usize> ZeroInit for HysteresisWorkspace<W, H> {}
// SAFETY: three `Image<u32>`; `new()` is all zeros.
unsafe impl<const W: usize, const H: usize> ZeroInit for ComponentsWorkspace<W, H> {}
// SAFETY: `u32` counts and two `f32` bounds; zero is an empty histogram over `[0, 0]`, which
// `from_image` overwrites (and `multi_otsu` rejects as empty).
unsafe impl ZeroInit for Histogram {}
// SAFETY: `u8` counts, `f32` weights, `u32` sizes and an `f32` distance; `new()` is all zeros.
unsafe impl ZeroInit for ShapeContexts {}
// SAFETY: `f64`, `u32` and `bool` arrays and scalars; `new()` is all zeros.
unsafe impl ZeroInit for AssignmentWorkspace {}
// SAFETY: `f32` points, `u32` offsets and lengths, `u8` end codes (0 is `NodeKind::Other`);
// `new()` is all zeros.
unsafe impl ZeroInit for PathSet {}

// SAFETY: histograms, quantile tables and a lookup table of integers and floats.
unsafe impl ZeroInit for vesselnav_core::equalize::EqualizeWorkspace {}
// SAFETY: float images and a float.
unsafe impl<const W: usize, const H: usize> ZeroInit
    for vesselnav_core::enhance::EnhanceWorkspace<W, H>
{
}
// SAFETY: float images.
unsafe impl<const W: usize, const H: usize> ZeroInit
    for vesselnav_core::guided::GuidedWorkspace<W, H>
{
}
// SAFETY: float images.
unsafe impl<const W: usize, const H: usize> ZeroInit
    for vesselnav_core::vesselness::HessianWorkspace<W, H>
{
}
// SAFETY: masks, float and integer images, a histogram of integers and floats, float thresholds.
unsafe impl<const W: usize, const H: usize> ZeroInit
    for vesselnav_core::segment::VesselnessWorkspace<W, H>
{
}

// SAFETY: images of `u32` and `u8` only; the all-zero workspace is the one `new()` builds.
unsafe impl<const W: usize, const H: usize> ZeroInit for SkeletonWorkspace<W, H> {}

// SAFETY: images of `u8` and `u32` only.
unsafe impl<const W: usize, const H: usize> ZeroInit for GraphWorkspace<W, H> {}
// SAFETY: arrays of integers and floats; all-zero is the empty graph `new()` builds.
unsafe impl ZeroInit for SkeletonGraph {}
// SAFETY: arrays of integers, floats and `(f32, u32)` pairs; all-zero is the empty path.
unsafe impl ZeroInit for GraphPath {}

// SAFETY: `u8` labels, `usize` counts, `f32` vertices, modes and σ, `u16` faces; all-zero is
// the empty set of models `new()` builds.
unsafe impl ZeroInit for vesselnav_core::endo::models::AlignModels {}
// SAFETY: float images, one silhouette per structure (float and `u32` images, `usize` box and
// area) and float vertex arrays; all-zero is what `new()` builds.
unsafe impl<const W: usize, const H: usize> ZeroInit
    for vesselnav_core::endo::alignment::AlignWorkspace<W, H>
{
}
// SAFETY: as above.
unsafe impl<const W: usize, const H: usize> ZeroInit
    for vesselnav_core::endo::labels::LabelWorkspace<W, H>
{
}

// SAFETY: plain arrays of floats, integers and `bool`s (path points, shape-context counts,
// assignment matrices, alignment tables) and structs of them; all-zero is the empty workspace.
unsafe impl ZeroInit for vesselnav_core::matching::MatchWorkspace {}
// SAFETY: arrays of correspondences and pairs (floats, integers, `bool`s) and counters.
unsafe impl ZeroInit for vesselnav_core::matching::Matches {}
// SAFETY: plain data (path indices, counts, cached alignments of integers and flags); all-zero
// is the empty plan.
unsafe impl ZeroInit for vesselnav_core::matching::SearchPlan {}
// SAFETY: arrays of points and branches (floats, integers) and counters.
unsafe impl ZeroInit for vesselnav_core::reconstruct::Reconstruction {}

// SAFETY: the pipeline's view workspace is made of images, the graph, path sets and the stage
// workspaces above, each valid when all-zero.
unsafe impl<const W: usize, const H: usize> ZeroInit
    for vesselnav_core::pipeline::ViewWorkspace<W, H>
{
}
// SAFETY: two view workspaces, matches, statistics of integers and floats, the midway state
// (all-zero is a fresh state; its parameters are set before each use) and the workspaces above.
unsafe impl<const W: usize, const H: usize> ZeroInit
    for vesselnav_core::pipeline::ReconstructorWorkspace<W, H>
{
}
// SAFETY: one view workspace, a path set, matches, statistics, the midway state and the
// workspaces above, as for `ReconstructorWorkspace`.
unsafe impl<const W: usize, const H: usize> ZeroInit
    for vesselnav_core::pipeline::CompactWorkspace<W, H>
{
}

// SAFETY: pyramids of `f32` arrays, float and integer images, integer counters; all-zero is
// the empty state `new()` builds.
unsafe impl<const W: usize, const H: usize, const N: usize> ZeroInit
    for vesselnav_core::endo::pulsation::PulsationState<W, H, N>
{
}
// SAFETY: float images and float pyramids.
unsafe impl<const W: usize, const H: usize> ZeroInit
    for vesselnav_core::endo::pulsation::PulsationWorkspace<W, H>
{
}

// SAFETY: float and byte images.
unsafe impl<const W: usize, const H: usize> ZeroInit
    for vesselnav_core::endo::appearance::AppearanceWorkspace<W, H>
{
}

/// Allocates a zero-initialised `T` directly on the heap.
#[cfg(feature = "std")]
pub fn boxed_zeroed<T: ZeroInit>() -> Box<T> {
    let b = Box::<T>::new_zeroed();
    // SAFETY: `T: ZeroInit` promises that all-zero bytes are a valid `T`.
    unsafe { b.assume_init() }
}

/// Like [`boxed_zeroed`], but writes every byte now, so that the OS maps every page of `T`
/// before the first frame instead of on first touch during it (a large zeroed allocation is
/// mapped lazily, and each first write to a page is a page fault inside the timed loop).
#[cfg(feature = "std")]
pub fn boxed_zeroed_resident<T: ZeroInit>() -> Box<T> {
    let mut b = Box::<T>::new_uninit();
    // SAFETY: the pointer is valid for one `T`; writing zero bytes over it makes an all-zero `T`,
    // which `T: ZeroInit` promises is valid.
    unsafe {
        core::ptr::write_bytes(b.as_mut_ptr(), 0, 1);
        b.assume_init()
    }
}

#[cfg(all(test, feature = "std"))]
mod tests {
    use super::*;

    #[test]
    fn resident_buffers_are_zero_too() {
        let img = boxed_zeroed_resident::<Image<f32, 512, 512>>();
        assert!(img.as_slice().iter().all(|&v| v == 0.0));
    }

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

    #[test]
    fn zeroed_workspaces_are_empty() {
        let sc = boxed_zeroed::<ShapeContexts>();
        assert!(sc.is_empty());
        let ws = boxed_zeroed::<AssignmentWorkspace>();
        assert_eq!((ws.rows(), ws.cols()), (0, 0));
        let p = boxed_zeroed::<PathSet>();
        assert!(p.is_empty());
        let h = boxed_zeroed::<Histogram>();
        assert_eq!(h.total(), 0);
    }

    #[test]
    fn zeroed_segmentation_workspace_is_whole_field_of_view() {
        let ws = boxed_zeroed::<vesselnav_core::segment::VesselnessWorkspace<256, 256>>();
        assert_eq!(ws.outside_fov.count(), 0);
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

//! VesselNav core: the deterministic, allocation-free heart of VesselNav.
//!
//! `vesselnav-core` turns two trigger-synchronised X-ray frames into a 3D vessel centerline (and,
//! later, endoscopic frames into labels) in bounded time, with every byte of scratch memory owned by
//! the caller. It is `#![no_std]` without `alloc` and builds for `thumbv7em-none-eabihf`.
//!
//! # Module map (in the order data flows)
//! - [`config`]: named capacities and the pipeline's default image size.
//! - [`image`]: fixed-size images (`const W, const H`) of `u8`, `u16`, `f32` and `bool` pixels.
//! - [`clock`]: the [`clock::Clock`] trait: time is an input, never a global.
//! - [`threshold`]: histograms, multi-level Otsu thresholds and hysteresis.
//! - [`components`]: connected components of masks and removal of small ones.
//! - [`equalize`]: midway equalisation of the two views and across frames of a sequence.
//! - [`guided`]: box means, local minima and the guided filter.
//! - [`enhance`]: inversion and de-hazing (dark channel, guided transmission).
//! - [`vesselness`]: multiscale Hessian (Frangi) vesselness.
//! - [`isa`]: the instruction set the vesselness filter runs with (AVX2 where the CPU has it).
//! - [`segment`]: the [`segment::Segmenter`] trait and the vesselness segmenter.
//! - [`segment_edges`]: widening of a vesselness mask to the vessels' edges at half maximum.
//! - [`geometry`]: the calibration contract's camera model (K, R, t), projection and rays.
//! - [`projection`]: RQ decomposition of 3×4 projection matrices into K, R, t.
//! - [`epipolar`]: fundamental matrix, epipolar lines and epipoles between the two views.
//! - [`triangulate`]: a 3D point from a pixel pair (DLT, midpoint, paper A's similar triangles),
//!   with per-view re-projection error.
//! - [`skeleton`]: hole filling, topology-preserving thinning, iterated spur pruning.
//! - [`graph`]: the skeleton graph (end points, junctions, ordered edges), shortest paths and
//!   the [`paths::PathSet`] that matching consumes.
//! - [`paths`]: ordered 2D paths of one view (skeleton graph edges), the input of matching.
//! - [`refine`]: sub-pixel refinement of skeleton paths onto the enhanced image's ridge.
//! - [`shape_context`]: log-polar shape-context descriptors and their chi-square cost.
//! - [`assignment`]: one-to-one minimum-cost assignment (Hungarian / Jonker–Volgenant).
//! - [`matching`]: path-to-path and point-to-point correspondences between the two views
//!   (epipolar coordinates, tip anchors, order-preserving alignment, rounds of assignment).
//! - [`reconstruct`]: triangulated, smoothed, resampled 3D centerline branches from the matches.
//! - [`endo`]: endoscopic cues (paper B): `P_v` from sub-pixel vessel pulsation at the heart
//!   rate (Riesz pyramid phase, recursive band-pass, 2 s window), streaming with fixed memory.
//! - [`pipeline`]: the [`pipeline::BiplaneReconstructor`]: every stage above in order, timed, with
//!   the two views' 2D chains separable for two cores.
//!
//! # Rules
//! Sizes are compile-time, capacities are named constants, a full capacity is an `Err`, every
//! per-frame call takes its scratch from a caller-owned workspace, loops are bounded and bad input
//! gets a small `Copy` error, never a panic.
#![cfg_attr(not(test), no_std)]
#![deny(unsafe_code)]
#![deny(missing_docs)]
// `!(x > 0.0)` is how the core rejects NaN together with out-of-range values; keep it readable.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod assignment;
pub mod clock;
pub mod components;
pub mod config;
pub mod endo;
pub mod enhance;
pub mod epipolar;
pub mod equalize;
mod flag;
pub mod geometry;
pub mod graph;
pub mod guided;
pub mod image;
pub mod isa;
pub mod matching;
pub mod noise_map;
pub mod paths;
pub mod pipeline;
pub mod projection;
pub mod reconstruct;
pub mod refine;
pub mod segment;
pub mod segment_edges;
pub mod shape_context;
pub mod skeleton;
pub mod threshold;
pub mod triangulate;
pub mod vesselness;

#[cfg(test)]
mod test_support;

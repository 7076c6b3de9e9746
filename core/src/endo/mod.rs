//! Endoscopic cues (paper B, part 1): per-pixel evidence for hidden vessels and for kidney and
//! tumour, from an RGB endoscope feed of fixed size `W × H` (480×270 in paper B).
//!
//! - [`pyramid`]: fixed-size pyramids and separable filters shared by the cues.
//! - [`appearance`]: `P_k`, `P_t`, kidney and tumour from local colour histograms and texture,
//!   through a random forest given as flat arrays (trained on the host).
//! - [`filters`]: the pulsation cue's temporal band-pass, spatial median and percentile.
//! - [`pulsation`]: `P_v`, vessels found by their sub-pixel pulsation at the heart rate
//!   (local phase, temporal band-pass, 2 s window), streaming with fixed memory.
//! - [`models`]: the pre-operative models (meshes, vibration modes, σ) and the pose.
//! - [`raster`]: projection, z-buffered silhouettes and their signed distance maps.
//! - [`alignment`]: paper B's energy over structures and views, its gradient in pose and mode
//!   weights, and the bounded gradient descent that aligns the models.
//! - [`labels`]: the label image of the aligned models, visible or occluded, and the front one.

pub mod alignment;
pub mod appearance;
pub mod filters;
pub mod labels;
pub mod models;
pub mod pulsation;
pub mod pyramid;
pub mod raster;

/// One RGB pixel, 8 bits per channel, in the order red, green, blue.
pub type Rgb8 = [u8; 3];

/// Luma `Y = 0.299 R + 0.587 G + 0.114 B` (ITU-R BT.601), in 8-bit units `[0, 255]`.
#[inline]
pub fn luma_of(c: Rgb8) -> f32 {
    0.299 * c[0] as f32 + 0.587 * c[1] as f32 + 0.114 * c[2] as f32
}

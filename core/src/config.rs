//! Named capacities and sizes. Every bounded container in the core takes its capacity from here
//! (or from a const generic), so a reader finds each limit in one place.

/// Width of the biplane pipeline's working images, in pixels. Inputs of other sizes are resampled.
pub const PIPELINE_WIDTH: usize = 256;
/// Height of the biplane pipeline's working images, in pixels.
pub const PIPELINE_HEIGHT: usize = 256;

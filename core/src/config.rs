//! Named capacities and sizes. Every bounded container in the core takes its capacity from here
//! (or from a const generic), so a reader finds each limit in one place.

/// Width of the biplane pipeline's working images, in pixels. Inputs of other sizes are resampled.
pub const PIPELINE_WIDTH: usize = 256;
/// Height of the biplane pipeline's working images, in pixels.
pub const PIPELINE_HEIGHT: usize = 256;

/// Most 2D points in one view's [`crate::paths::PathSet`] (all paths together). A 256×256
/// skeleton has a few hundred points; this leaves room for dense, tortuous trees.
pub const MAX_PATH_POINTS: usize = 2048;
/// Most ordered paths (skeleton graph edges) in one view's [`crate::paths::PathSet`].
pub const MAX_PATHS: usize = 128;
/// Most histogram bins of one shape-context descriptor (radial × angular bins).
pub const SC_MAX_BINS: usize = 64;
/// Most reference points a shape-context histogram is built from (counts then fit a `u8`).
pub const SC_MAX_REFERENCE: usize = 128;
/// Largest side of an assignment problem solved by [`crate::assignment`].
pub const MAX_ASSIGNMENT: usize = 128;
/// Most points of one path that take part in the order-preserving alignment of
/// [`crate::matching`]; longer paths are sampled with a larger stride.
pub const MAX_ALIGN_SAMPLES: usize = 256;
/// Most matched branch pairs produced by [`crate::matching`].
pub const MAX_MATCHED_BRANCHES: usize = 128;
/// Most point correspondences produced by [`crate::matching`] (at most one per view-A point).
pub const MAX_MATCHES: usize = MAX_PATH_POINTS;
/// Most seed hypotheses matching tries besides its confident seeds
/// (`MatchParams::seed_hypotheses`).
pub const MAX_SEED_HYPOTHESES: usize = 8;
/// Most 3D branches of a [`crate::reconstruct::Reconstruction`].
pub const MAX_RECON_BRANCHES: usize = 128;
/// Most 3D points of a [`crate::reconstruct::Reconstruction`] (all branches together; 4096
/// points at 0.5 mm spacing is a 2 m vessel tree).
pub const MAX_RECON_POINTS: usize = 4096;

/// Bins of the midway equaliser's histograms of 16-bit frames (16 grey values per bin).
pub const EQUALIZE_BINS: usize = 4096;
/// Quantiles of the midway equaliser's inverse cumulative histograms.
pub const EQUALIZE_QUANTILES: usize = 1024;
/// Most scales of the multiscale Hessian vesselness.
pub const MAX_VESSELNESS_SCALES: usize = 8;
/// Most samples of one scale's median Hessian strength (the relative `c` of the vesselness).
pub const MAX_C_SAMPLES: usize = 4096;
/// Largest Gaussian kernel radius (pixels) of the vesselness filter; larger scales are an `Err`.
pub const MAX_GAUSSIAN_RADIUS: usize = 24;
/// Most nodes (end points, junction clusters, loop anchors) of a
/// [`crate::graph::SkeletonGraph`].
pub const MAX_GRAPH_NODES: usize = 1024;
/// Most edges of a [`crate::graph::SkeletonGraph`].
pub const MAX_GRAPH_EDGES: usize = 1024;
/// Most edge points of a [`crate::graph::SkeletonGraph`], all edges together (node pixels are
/// repeated at the ends of each edge that meets them). A 256×256 vessel skeleton has well under
/// 2000 pixels.
pub const MAX_GRAPH_POINTS: usize = 8192;

/// Width of the endoscope's working frames, in pixels (paper B resizes every frame to 480×270).
pub const ENDO_WIDTH: usize = 480;
/// Height of the endoscope's working frames, in pixels.
pub const ENDO_HEIGHT: usize = 270;
/// Frames in the pulsation window of the default endoscope state: paper B's 2 s at 30 fps.
pub const ENDO_PULSE_WINDOW_FRAMES: usize = 60;
/// Most pyramid scales the pulsation cue may combine (the finest is the frame itself).
pub const MAX_PULSE_LEVELS: usize = 5;
/// Largest radius, in level pixels, of the amplitude-weighted Gaussian that denoises the phase.
pub const MAX_PULSE_DENOISE_RADIUS: usize = 8;
/// Largest radius of the spatial median applied to the window-averaged pulsation, in pixels
/// (a `(2r+1)²` window, at most 81 values).
pub const MAX_PULSE_MEDIAN_RADIUS: usize = 4;
/// Tissue classes of the appearance forest: 0 background, 1 kidney, 2 tumour.
pub const TISSUE_CLASSES: usize = 3;
/// Bins per colour channel in the appearance features' local histograms.
pub const APPEARANCE_BINS: usize = 8;
/// Colour channels histogrammed by the appearance features: normalised r, g, b and Y, Cb, Cr.
pub const APPEARANCE_CHANNELS: usize = 6;
/// Texture measures appended to the histograms (local standard deviation of Y and mean gradient
/// magnitude of Y).
pub const APPEARANCE_TEXTURE_FEATURES: usize = 2;
/// Bins of each local binary pattern histogram appended after the texture measures: the
/// rotation-invariant uniform codes of 8 neighbours (0 to 8 neighbours at least as bright as
/// the centre, for patterns with at most two 0/1 transitions around the ring) and one bin for
/// every other pattern.
pub const APPEARANCE_LBP_BINS: usize = 10;
/// Rings of local binary patterns, one histogram each: the 8 neighbours at distance 1 and at
/// distance 2 (multiresolution patterns: fine and coarser texture).
pub const APPEARANCE_LBP_RINGS: usize = 2;
/// Features per pixel of the appearance cue.
pub const APPEARANCE_FEATURES: usize = APPEARANCE_CHANNELS * APPEARANCE_BINS
    + APPEARANCE_TEXTURE_FEATURES
    + APPEARANCE_LBP_RINGS * APPEARANCE_LBP_BINS;
/// Largest radius of the appearance features' local window, in pixels.
pub const MAX_APPEARANCE_RADIUS: usize = 15;
/// Deepest decision tree the appearance forest accepts (root at depth 0); inference visits at
/// most this many nodes per tree.
pub const MAX_TREE_DEPTH: usize = 24;

/// Structures the endoscopic alignment holds: kidney, tumour, artery, vein.
pub const ALIGN_MAX_STRUCTURES: usize = 4;
/// Most vertices of one structure's pre-operative mesh (the host refuses or decimates more).
pub const ALIGN_MAX_VERTICES: usize = 4096;
/// Most faces of one structure's mesh (indices are 16-bit).
pub const ALIGN_MAX_FACES: usize = 8192;
/// Most vibration modes per structure (paper B uses 6).
pub const ALIGN_MAX_MODES: usize = 8;
/// Most camera views the alignment sums over (stereo: 2).
pub const ALIGN_MAX_VIEWS: usize = 2;
/// Most coarse-to-fine levels of the alignment.
pub const ALIGN_MAX_LEVELS: usize = 4;
/// Unknowns of the alignment: 3 rotation, 3 translation and every structure's mode weights.
pub const ALIGN_PARAMS: usize = 6 + ALIGN_MAX_STRUCTURES * ALIGN_MAX_MODES;

//! The host's biplane reconstructor: the core pipeline with its workspace on the heap, the two
//! views' 2D chains on two threads, a monotonic clock, and inputs of any size mapped to the
//! pipeline size (images resampled, intrinsics scaled to match).
//!
//! The two threads are made once, with the reconstructor: a two-thread pool whose thread `i`
//! pins itself to core `i` (when the OS has two cores and allows it; otherwise it runs unpinned,
//! see [`HostReconstructor::pinned`]) and always runs view `i`'s chain. No thread is spawned per
//! frame. After the join, the matching's further searches (where the first search lists more
//! than one) run on the same two threads ([`crate::two_core_matching`]), with the same result as
//! on one.

use crate::error::{cli_err, CliResult};
use crate::imageio::GrayImage;
use crate::net::NetSegmenter;
use crate::two_core_matching::TwoCoreMatching;
use nalgebra::Matrix3;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;
use vesselnav_core::clock::Clock;
use vesselnav_core::config::{PIPELINE_HEIGHT, PIPELINE_WIDTH};
use vesselnav_core::geometry::{BiplaneGeometry, Camera};
use vesselnav_core::image::{Image, ImageF32, Mask};
use vesselnav_core::pipeline::{
    BiplaneReconstructor, PipelineError, ReconstructorParams, ReconstructorWorkspace, StageTimings,
    View, ViewSummary, ViewWorkspace,
};
use vesselnav_core::reconstruct::Reconstruction;
use vesselnav_core::segment::{SegmentError, Segmenter};
use vesselnav_drivers::heap::boxed_zeroed_resident;

/// The pipeline's frame type.
pub type Frame = Image<u16, PIPELINE_WIDTH, PIPELINE_HEIGHT>;
/// The pipeline's workspace type.
pub type Workspace = ReconstructorWorkspace<PIPELINE_WIDTH, PIPELINE_HEIGHT>;

/// Microseconds since the clock was made, from [`Instant`] (monotonic).
#[derive(Debug, Clone, Copy)]
pub struct HostClock {
    origin: Instant,
}

impl HostClock {
    /// A clock reading zero now.
    pub fn new() -> Self {
        Self {
            origin: Instant::now(),
        }
    }
}

impl Default for HostClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for HostClock {
    fn now_us(&self) -> u64 {
        self.origin.elapsed().as_micros() as u64
    }
}

/// Maps a camera for `from` pixel size images to the same camera seen through images resampled to
/// `to` (pixel centres aligned: `u' = (u + 0.5)·s − 0.5`).
pub fn scale_camera(cam: &Camera, from: (usize, usize), to: (usize, usize)) -> CliResult<Camera> {
    let sx = to.0 as f64 / from.0 as f64;
    let sy = to.1 as f64 / from.1 as f64;
    let s = Matrix3::new(
        sx,
        0.0,
        0.5 * sx - 0.5,
        0.0,
        sy,
        0.5 * sy - 0.5,
        0.0,
        0.0,
        1.0,
    );
    let k = s * cam.k();
    Camera::from_matrices(k, *cam.r(), *cam.t()).map_err(|e| cli_err(format!("scaled camera: {e}")))
}

/// Both cameras of a geometry mapped from `from`-sized images to `to`-sized ones.
pub fn scale_geometry(
    g: &BiplaneGeometry,
    from: (usize, usize),
    to: (usize, usize),
) -> CliResult<BiplaneGeometry> {
    Ok(BiplaneGeometry {
        a: scale_camera(&g.a, from, to)?,
        b: scale_camera(&g.b, from, to)?,
    })
}

/// A reconstruction with its timings and per-view summaries.
#[derive(Debug, Clone, Copy)]
pub struct RunReport {
    /// Per-stage microseconds; with two threads `views` are measured on each thread.
    pub timings: StageTimings,
    /// Wall-clock microseconds of the whole call (what a controller waits for).
    pub latency_us: u64,
    /// What each view's chain found.
    pub summaries: [ViewSummary; 2],
}

/// The core pipeline with its memory on the heap, allocated once.
pub struct HostReconstructor {
    /// The core reconstructor (parameters).
    pub reconstructor: BiplaneReconstructor,
    /// Scratch and intermediate results (masks, skeletons, paths) of the last run.
    pub workspace: Box<Workspace>,
    /// The last reconstruction.
    pub output: Box<Reconstruction>,
    /// Run the two views' 2D chains on two threads.
    pub parallel: bool,
    /// The network segmenters of views A and B (one session each, so the two threads never share
    /// one); `None`: the model-free vesselness segmenter.
    pub nets: Option<[Box<NetSegmenter>; 2]>,
    clock: HostClock,
    pool: Option<ViewPool>,
    /// The matching's further searches on the pool's two threads (with the pool).
    matching: Option<Box<TwoCoreMatching>>,
}

/// The persistent two-thread pool of the views' chains.
struct ViewPool {
    pool: rayon::ThreadPool,
    pinned: Arc<[AtomicBool; 2]>,
}

impl ViewPool {
    /// Two threads, thread `i` pinned to core `i` where possible; `None` if the OS refuses the
    /// threads (the chains then run one after the other on the caller's thread).
    fn new() -> Option<Self> {
        let pinned = Arc::new([AtomicBool::new(false), AtomicBool::new(false)]);
        let cores = core_affinity::get_core_ids().unwrap_or_default();
        let flags = Arc::clone(&pinned);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .thread_name(|i| format!("view-{}", if i == 0 { 'A' } else { 'B' }))
            .start_handler(move |i| {
                if let Some(&core) = cores.get(i) {
                    flags[i].store(core_affinity::set_for_current(core), Ordering::SeqCst);
                }
            })
            .build()
            .ok()?;
        Some(Self { pool, pinned })
    }
}

impl HostReconstructor {
    /// Allocates the workspace (once) for the given parameters.
    pub fn new(params: ReconstructorParams, parallel: bool) -> Self {
        let pool = if parallel { ViewPool::new() } else { None };
        Self {
            reconstructor: BiplaneReconstructor::new(params),
            // Mapped now, not by page faults during the first frames.
            workspace: boxed_zeroed_resident(),
            output: boxed_zeroed_resident(),
            parallel,
            nets: None,
            clock: HostClock::new(),
            matching: pool.as_ref().map(|_| Box::new(TwoCoreMatching::new())),
            pool,
        }
    }

    /// Whether each view's thread is pinned to its core (`[false; 2]` without the pool, or where
    /// pinning failed: the chains still run, unpinned). Known once the threads have started.
    pub fn pinned(&self) -> [bool; 2] {
        self.pool.as_ref().map_or([false; 2], |p| {
            [0, 1].map(|i| p.pinned[i].load(Ordering::SeqCst))
        })
    }

    /// Reconstructs from two pipeline-size frames and a geometry for pipeline-size images.
    pub fn run(
        &mut self,
        a: &Frame,
        b: &Frame,
        geometry: &BiplaneGeometry,
    ) -> Result<RunReport, PipelineError> {
        self.run_inner(a, b, geometry, None)
    }

    /// Like [`Self::run`], but with the given vessel masks of views A and B in place of the
    /// segmentation (a diagnostic: with true masks, what remains is the error of the skeleton,
    /// matching and triangulation stages).
    pub fn run_with_masks(
        &mut self,
        a: &Frame,
        b: &Frame,
        geometry: &BiplaneGeometry,
        masks: [&PipelineMask; 2],
    ) -> Result<RunReport, PipelineError> {
        self.run_inner(a, b, geometry, Some(masks))
    }

    fn run_inner(
        &mut self,
        a: &Frame,
        b: &Frame,
        geometry: &BiplaneGeometry,
        masks: Option<[&PipelineMask; 2]>,
    ) -> Result<RunReport, PipelineError> {
        let clock = self.clock;
        let rec = self.reconstructor;
        let start = clock.now_us();
        let mut timings = StageTimings::default();
        rec.equalize(a, b, &mut self.workspace)?;
        let t_eq = clock.now_us();
        timings.equalize_us = t_eq - start;
        let [va, vb] = &mut self.workspace.views;
        let (na, nb) = match &mut self.nets {
            Some([a, b]) => (Some(&mut **a), Some(&mut **b)),
            None => (None, None),
        };
        let one = |view: View,
                   vw: &mut ViewWorkspace<PIPELINE_WIDTH, PIPELINE_HEIGHT>,
                   net: Option<&mut NetSegmenter>| match (masks, net) {
            (Some(m), _) => {
                let mut seg = GivenMask(m[view as usize]);
                rec.run_view_with_segmenter(view, vw, &mut seg, &clock)
            }
            (None, Some(net)) => {
                net.set_field_of_view(&vw.equalized, &rec.params.fov);
                rec.run_view_with_segmenter(view, vw, net, &clock)
            }
            (None, None) => rec.run_view(view, vw, &clock),
        };
        let (ra, rb) = match self.pool.as_ref().filter(|_| self.parallel) {
            Some(pool) => {
                // One view on each of the pool's two threads: `join` inside the pool runs A on
                // the thread that takes the call and hands B to the other, which takes it at
                // once (it idles), without touching the heap (a `broadcast` allocates its jobs).
                pool.pool
                    .install(|| rayon::join(|| one(View::A, va, na), || one(View::B, vb, nb)))
            }
            None => {
                let ra = one(View::A, va, na);
                (ra, one(View::B, vb, nb))
            }
        };
        let (ta, sa) = ra?;
        let (tb, sb) = rb?;
        timings.views = [ta, tb];
        match (
            self.pool.as_ref().filter(|_| self.parallel),
            &mut self.matching,
        ) {
            (Some(pool), Some(matching)) => rec.match_and_triangulate_with(
                geometry,
                &mut self.workspace,
                &clock,
                &mut self.output,
                &mut timings,
                |a, b, g, p, scratch, buffers, out| {
                    matching.run(&pool.pool, a, b, g, p, scratch, buffers, out)
                },
            )?,
            _ => rec.match_and_triangulate(
                geometry,
                &mut self.workspace,
                &clock,
                &mut self.output,
                &mut timings,
            )?,
        }
        let end = clock.now_us();
        timings.total_us = end - start;
        Ok(RunReport {
            timings,
            latency_us: end - start,
            summaries: [sa, sb],
        })
    }
}

/// A pipeline-size vessel mask.
pub type PipelineMask = Mask<PIPELINE_WIDTH, PIPELINE_HEIGHT>;

/// A [`Segmenter`] that returns a mask given in advance, whatever the frame.
struct GivenMask<'a>(&'a PipelineMask);

impl Segmenter<PIPELINE_WIDTH, PIPELINE_HEIGHT> for GivenMask<'_> {
    fn segment(
        &mut self,
        _enhanced: &ImageF32<PIPELINE_WIDTH, PIPELINE_HEIGHT>,
        mask: &mut PipelineMask,
    ) -> Result<(), SegmentError> {
        mask.copy_from(self.0);
        Ok(())
    }
}

/// Inputs of one reconstruction read from files and mapped to the pipeline size.
pub struct Inputs {
    /// View A at the pipeline size.
    pub a: Box<Frame>,
    /// View B at the pipeline size.
    pub b: Box<Frame>,
    /// The geometry for pipeline-size images.
    pub geometry: BiplaneGeometry,
    /// The geometry of the input images (for overlays at the input size).
    pub input_geometry: BiplaneGeometry,
    /// Size of the input images (width, height).
    pub input_size: (usize, usize),
}

impl Inputs {
    /// Input pixels per pipeline pixel (along x), to give pipeline-pixel errors in input pixels.
    pub fn input_px_per_pipeline_px(&self) -> f64 {
        self.input_size.0 as f64 / PIPELINE_WIDTH as f64
    }

    /// Checks the two images against the calibration and maps them to the pipeline size.
    pub fn new(
        geometry: BiplaneGeometry,
        calib_size: (usize, usize),
        a: &GrayImage,
        b: &GrayImage,
    ) -> CliResult<Self> {
        for (name, img) in [("A", a), ("B", b)] {
            if (img.width, img.height) != calib_size {
                return Err(cli_err(format!(
                    "view {name} is {}x{} but the calibration is for {}x{} images",
                    img.width, img.height, calib_size.0, calib_size.1
                )));
            }
        }
        let pipe = (PIPELINE_WIDTH, PIPELINE_HEIGHT);
        Ok(Self {
            a: a.to_pipeline_u16(),
            b: b.to_pipeline_u16(),
            geometry: scale_geometry(&geometry, calib_size, pipe)?,
            input_geometry: geometry,
            input_size: calib_size,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Vector3};

    #[test]
    fn scaled_camera_projects_to_resampled_pixels() {
        let k = Matrix3::new(1000.0, 0.0, 255.5, 0.0, 1000.0, 255.5, 0.0, 0.0, 1.0);
        let cam =
            Camera::from_matrices(k, Matrix3::identity(), Vector3::new(0.0, 0.0, 500.0)).unwrap();
        let half = scale_camera(&cam, (512, 512), (256, 256)).unwrap();
        let x = Point3::new(12.0, -7.0, 30.0);
        let p = cam.project(&x).unwrap();
        let q = half.project(&x).unwrap();
        // Pixel centres aligned: source pixels 2i and 2i+1 average into pixel i.
        assert!((q.x - ((p.x + 0.5) * 0.5 - 0.5)).abs() < 1e-9);
        assert!((q.y - ((p.y + 0.5) * 0.5 - 0.5)).abs() < 1e-9);
        // The principal point of a centred 512 image maps to the centre of the 256 image.
        assert!((half.k()[(0, 2)] - 127.5).abs() < 1e-12);
    }
}

//! `vesselnav replay RECORDING --out DIR`: a recording through the simulated HAL and the real
//! acquisition, each good pair reconstructed (`centerline_NNNN.csv`), and `report.json` with the
//! outcome counts and latencies (see [`crate::replay`]).

use crate::centerline::Branch;
use crate::cmd::reconstruct::{
    branches, nets_for, params_for, to_centerline, Method, SegmenterChoice,
};
use crate::error::{cli_err, CliResult};
use crate::recon::{Frame, HostReconstructor, RunReport};
use crate::replay::{parse_faults, replay, Options, Reconstruct};
use std::path::PathBuf;
use vesselnav_core::config::{MAX_SEED_HYPOTHESES, PIPELINE_HEIGHT as H, PIPELINE_WIDTH as W};
use vesselnav_core::geometry::BiplaneGeometry;
use vesselnav_core::pipeline::StageTimings;
use vesselnav_hal_sim::recording::Recording;

/// The host reconstructor (two threads for the two views) as the replay loop's reconstruction.
pub struct HostRecon {
    rec: HostReconstructor,
    geometry: BiplaneGeometry,
    last: Option<RunReport>,
}

impl HostRecon {
    /// DLT triangulation, the two views on two threads, for pipeline-size frames of `geometry`.
    pub fn new(geometry: BiplaneGeometry) -> Self {
        Self::with_threads(geometry, 2)
    }

    /// Like [`HostRecon::new`], the two views on `threads` threads (1: one after the other on
    /// the caller's thread; 2: the persistent two-thread pool).
    pub fn with_threads(geometry: BiplaneGeometry, threads: u8) -> Self {
        Self {
            rec: HostReconstructor::new(params_for(Method::Dlt), threads == 2),
            geometry,
            last: None,
        }
    }

    /// Sets how many seed hypotheses the matching tries (`MatchParams::seed_hypotheses`, at most
    /// `MAX_SEED_HYPOTHESES`; 0 grows from the confident seeds alone, the tighter timing tail).
    pub fn set_seed_hypotheses(&mut self, n: usize) {
        self.rec.reconstructor.params.matching.seed_hypotheses = n.min(MAX_SEED_HYPOTHESES);
    }

    /// Sets whether the matching runs its orphan round after the searches
    /// (`MatchParams::orphans`, on by default).
    pub fn set_orphans(&mut self, on: bool) {
        self.rec.reconstructor.params.matching.orphans = on;
    }

    /// Applies the matching options `replay` and `serve` share.
    pub fn apply(&mut self, seed_hypotheses: Option<u8>, orphans: Option<bool>) {
        if let Some(n) = seed_hypotheses {
            self.set_seed_hypotheses(usize::from(n));
        }
        if let Some(o) = orphans {
            self.set_orphans(o);
        }
    }
}

impl Reconstruct<W, H> for HostRecon {
    fn reconstruct(&mut self, a: &Frame, b: &Frame) -> Result<Vec<Branch>, String> {
        self.last = None;
        let report = self
            .rec
            .run(a, b, &self.geometry)
            .map_err(|e| format!("no centerline: {e}"))?;
        self.last = Some(report);
        let out = branches(&self.rec.output);
        if out.is_empty() {
            return Err("no centerline: nothing matched between the views".into());
        }
        Ok(to_centerline(&out))
    }

    fn last_stages(&self) -> Option<StageTimings> {
        self.last.map(|r| r.timings)
    }
}

/// Arguments of `replay`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Recording folder (`recording.json` and its frames; `vesselnav simulate --frames N` writes one).
    pub recording: PathBuf,
    /// Output folder (created if needed): `centerline_NNNN.csv` per reconstructed pair, `report.json`, `pair_latency.csv` (each pair's latency and stage times), `events.csv` (each frame without a centerline).
    #[arg(long)]
    pub out: PathBuf,
    /// Fire the triggers at the recording's frame times on the host clock (default: simulated time).
    #[arg(long)]
    pub realtime: bool,
    /// Injected faults per frame, e.g. `drop=0.01,desync=0.01,corrupt=0.01` (also `late`, `dup`).
    #[arg(long, default_value = "")]
    pub faults: String,
    /// Seed of the injected faults: the same seed gives the same faults and the same centerlines.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Threads for the two views' 2D chains (1 or 2); the centerlines are the same either way.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(1..=2))]
    pub threads: u8,
    /// Segmenter of the two views: model-free vesselness (the default, which docs/timing.md and
    /// the soak measure) or the network (`reconstruct`'s default; a missing runtime is an error).
    #[arg(long, value_enum, default_value_t = SegmenterChoice::Vesselness)]
    pub segmenter: SegmenterChoice,
    /// ONNX model for `--segmenter net` (default: the bundled one, see models/MODEL.md).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Seed hypotheses the matching tries per pair (default: the core's default,
    /// `MatchParams::seed_hypotheses`, 3). 0 grows each tree from its confident seeds alone: a
    /// little less coverage, and a matching p99 about 3 ms shorter (docs/timing.md).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u8).range(0..=8))]
    pub seed_hypotheses: Option<u8>,
    /// Whether the matching runs its orphan round after the searches (`true` or `false`;
    /// default: the core's default, `MatchParams::orphans`, on), as `eval-recon --orphans`.
    #[arg(long, value_name = "BOOL")]
    pub orphans: Option<bool>,
}

/// Runs `replay`.
pub fn run(args: &Args) -> CliResult {
    let rec = Recording::open(&args.recording).map_err(cli_err)?;
    let (w, h) = rec.size();
    if (w as usize, h as usize) != (W, H) {
        return Err(cli_err(format!(
            "recording frames are {w}x{h}; the pipeline is built for {W}x{H}"
        )));
    }
    let opts = Options {
        realtime: args.realtime,
        rates: parse_faults(&args.faults).map_err(cli_err)?,
        seed: args.seed,
        progress: true,
    };
    let geometry = rec.calibration().to_geometry().map_err(cli_err)?;
    let mut recon = HostRecon::with_threads(geometry, args.threads);
    recon.apply(args.seed_hypotheses, args.orphans);
    recon.rec.nets = nets_for(Some(args.segmenter), args.model.as_deref())?;
    let r = replay::<_, W, H>(&rec, &args.out, &opts, &mut recon)?;
    println!(
        "{} frames: {} ok, {} dropped, {} desync, {} corrupt, {} late, {} duplicated, {} errors; \
         latency p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms ({} vesselness) -> {}",
        r.frames,
        r.ok,
        r.dropped,
        r.desync,
        r.corrupt,
        r.late,
        r.duplicated,
        r.errors,
        r.latency_ms.p50,
        r.latency_ms.p99,
        r.latency_ms.max,
        vesselnav_core::isa::vector_path().name(),
        args.out.join("report.json").display()
    );
    Ok(())
}

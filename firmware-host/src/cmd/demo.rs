//! `vesselnav demo`: the main job on its built-in default. Simulates a biplane recording with
//! exact ground truth, replays it through the simulated HAL (replay grabbers, trigger lines, the
//! real acquisition), reconstructs every pair, compares with the truth, writes centerlines,
//! overlays and a 3D plot, and prints the timing.

use crate::centerline::{self, Branch};
use crate::cmd::reconstruct::{branches, timings_json, to_centerline, write_overlays};
use crate::error::{cli_err, CliResult};
use crate::imageio::GrayImage;
use crate::recon::{HostReconstructor, Inputs, RunReport};
use crate::replay::{self, Options, Reconstruct};
use std::path::{Path, PathBuf};
use vesselnav_core::config::{PIPELINE_HEIGHT as H, PIPELINE_WIDTH as W};
use vesselnav_core::geometry::BiplaneGeometry;
use vesselnav_core::image::ImageU16;
use vesselnav_core::pipeline::StageTimings;
use vesselnav_hal_sim::phantom::case::CaseParams;
use vesselnav_hal_sim::phantom::sequence::{write_recording, SequenceParams};
use vesselnav_hal_sim::phantom::tree::Kind;
use vesselnav_hal_sim::recording::Recording;

/// Tree kinds of the demo.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum DemoKind {
    /// Paper A's tube phantom.
    Phantom,
    /// Coronary-like tree.
    Coronary,
    /// Thin, mouse-like vessels.
    Thin,
}

/// Arguments of `demo`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Output folder: `recording/`, `replay/` (centerlines, report.json), overlays, summary.json.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// Kind of simulated vessel tree.
    #[arg(long, value_enum, default_value_t = DemoKind::Phantom)]
    pub kind: DemoKind,
    /// Frames of the simulated sequence.
    #[arg(long, default_value_t = 12)]
    pub frames: usize,
    /// Seed of the simulation.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Threads for the two views' 2D chains (1 or 2).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(1..=2))]
    pub threads: u8,
}

/// The pipeline behind the replay loop, keeping every run's report.
pub struct PipelineReplay {
    rec: HostReconstructor,
    geometry: BiplaneGeometry,
    /// Reports of the reconstructed pairs, in order.
    pub reports: Vec<RunReport>,
    /// Whether the last pair handed to the pipeline was reconstructed (its workspace and output
    /// then belong to the last centerline written).
    pub last_ok: bool,
}

impl PipelineReplay {
    /// A pipeline for frames of the recording's calibration (pipeline-size frames).
    pub fn new(geometry: BiplaneGeometry, parallel: bool) -> Self {
        Self {
            rec: HostReconstructor::new(Default::default(), parallel),
            geometry,
            reports: Vec::new(),
            last_ok: false,
        }
    }
}

impl Reconstruct<W, H> for PipelineReplay {
    fn reconstruct(
        &mut self,
        a: &ImageU16<W, H>,
        b: &ImageU16<W, H>,
    ) -> Result<Vec<Branch>, String> {
        self.last_ok = false;
        let report = self
            .rec
            .run(a, b, &self.geometry)
            .map_err(|e| e.to_string())?;
        self.reports.push(report);
        self.last_ok = true;
        Ok(to_centerline(&branches(&self.rec.output)))
    }

    fn last_stages(&self) -> Option<StageTimings> {
        self.reports
            .last()
            .filter(|_| self.last_ok)
            .map(|r| r.timings)
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    centerline::percentile(&v, 0.5).unwrap_or(f64::NAN)
}

fn gray(w: u32, h: u32, px: Vec<u16>) -> GrayImage {
    GrayImage {
        width: w as usize,
        height: h as usize,
        bits: 16,
        pixels: px,
    }
}

/// Runs `demo`.
pub fn run(args: &Args) -> CliResult {
    let kind = match args.kind {
        DemoKind::Phantom => Kind::Phantom,
        DemoKind::Coronary => Kind::Coronary,
        DemoKind::Thin => Kind::Thin,
    };
    let rec_dir = args.out.join("recording");
    eprintln!(
        "simulating {} frames of a {} tree (seed {}) into {}",
        args.frames,
        kind.name(),
        args.seed,
        rec_dir.display()
    );
    let case = CaseParams::new(kind, args.seed, W);
    let seq = SequenceParams {
        frames: args.frames.max(1),
        ..SequenceParams::default()
    };
    let recording = write_recording(&case, &seq, &rec_dir).map_err(cli_err)?;
    let geometry = recording.calibration().to_geometry().map_err(cli_err)?;
    let mut pipeline = PipelineReplay::new(geometry, args.threads == 2);
    let replay_dir = args.out.join("replay");
    eprintln!(
        "replaying through the simulated HAL into {}",
        replay_dir.display()
    );
    let report = replay::replay(&recording, &replay_dir, &Options::default(), &mut pipeline)?;
    summarise(args, &recording, &replay_dir, &pipeline, &report)
}

fn summarise(
    args: &Args,
    recording: &Recording,
    replay_dir: &Path,
    pipeline: &PipelineReplay,
    report: &replay::Report,
) -> CliResult {
    // Accuracy of every reconstructed frame against its own ground truth.
    let mut rows = Vec::new();
    for k in 0..recording.len() {
        let got = replay_dir.join(format!("centerline_{k:04}.csv"));
        let truth = recording.dir().join(format!("gt/centerline_{k:06}.csv"));
        if !got.is_file() || !truth.is_file() {
            continue;
        }
        let recon = centerline::read_csv(&got)?;
        let gt = centerline::read_csv(&truth)?;
        rows.push((k, centerline::accuracy(&recon, &gt, &[], 1.0)));
    }
    // Pictures of the last reconstructed pair, from the replay's own workspace (its skeletons
    // and output are those of the last centerline written, when that pair was the last one).
    let last = (0..recording.len())
        .rev()
        .find(|k| replay_dir.join(format!("centerline_{k:04}.csv")).is_file());
    match last {
        Some(last) if pipeline.last_ok => {
            let (pa, pb) = recording.load_frame_vec(last).map_err(cli_err)?;
            let (w, h) = recording.size();
            let images = [gray(w, h, pa), gray(w, h, pb)];
            let geometry = recording.calibration().to_geometry().map_err(cli_err)?;
            let inputs = Inputs::new(geometry, (w as usize, h as usize), &images[0], &images[1])?;
            let recon = branches(&pipeline.rec.output);
            let truth_path = recording.dir().join(format!("gt/centerline_{last:06}.csv"));
            let truth = centerline::read_csv(&truth_path).unwrap_or_default();
            write_overlays(&args.out, &pipeline.rec, &inputs, &images, &recon, &truth)?;
        }
        _ => eprintln!("no pictures: the last pair gave no centerline"),
    }

    // Timing: medians over the reconstructed pairs.
    let r = &pipeline.reports;
    let ms =
        |f: &dyn Fn(&RunReport) -> u64| median(r.iter().map(|x| f(x) as f64 / 1000.0).collect());
    let latency = ms(&|x| x.latency_us);
    let seq = ms(&|x| x.timings.stages_sum_us());
    println!(
        "VesselNav demo: {} frames of a {:?} recording",
        report.frames, args.kind
    );
    println!(
        "  acquisition: {} ok, {} dropped, {} desync, {} corrupt, {} late, {} duplicated, {} errors",
        report.ok, report.dropped, report.desync, report.corrupt, report.late, report.duplicated, report.errors
    );
    println!("  accuracy against the exact 3D truth (points within 1 mm = coverage):");
    println!("    frame  points  mean_mm  p95_mm  coverage");
    for (k, a) in &rows {
        println!(
            "    {k:>5} {:>7} {:>8.3} {:>7.3} {:>8.1}%",
            a.points,
            a.mean_mm,
            a.p95_mm,
            100.0 * a.coverage
        );
    }
    println!(
        "  timing (median over {} pairs, {} thread(s), {} vesselness): latency {latency:.2} ms, stages summed {seq:.2} ms",
        r.len(),
        args.threads,
        vesselnav_core::isa::vector_path().name()
    );
    if let Some(last) = r.last() {
        println!(
            "  stages of the last pair (ms): {}",
            timings_json(last)["stages"]
        );
    }
    println!(
        "  trigger-to-centerline latency: p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
        report.latency_ms.p50, report.latency_ms.p99, report.latency_ms.max
    );
    println!("  wrote {} (recording, replay/centerline_NNNN.csv, overlay_a.png, overlay_b.png, centerline_3d.png, summary.json)", args.out.display());
    let summary = serde_json::json!({
        "frames": report.frames,
        "ok": report.ok,
        "median_latency_ms": latency,
        "median_stages_sum_ms": seq,
        "accuracy": rows.iter().map(|(k, a)| serde_json::json!({
            "frame": k, "points": a.points, "mean_mm": a.mean_mm, "p95_mm": a.p95_mm, "coverage": a.coverage
        })).collect::<Vec<_>>(),
    });
    let path = args.out.join("summary.json");
    std::fs::write(
        &path,
        serde_json::to_string_pretty(&summary).map_err(cli_err)? + "\n",
    )
    .map_err(|e| cli_err(format!("cannot write {}: {e}", path.display())))?;
    Ok(())
}

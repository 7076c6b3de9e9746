//! `vesselnav simulate`: writes a simulated biplane case (and optionally a recording) with exact
//! ground truth.

use crate::error::{cli_err, CliResult};
use std::path::PathBuf;
use vesselnav_hal_sim::phantom::case::{generate, CaseParams};
use vesselnav_hal_sim::phantom::sequence::{write_recording, SequenceParams};
use vesselnav_hal_sim::phantom::tree::Kind;
use vesselnav_hal_sim::phantom::vtk;

/// Tree kind on the command line.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum KindArg {
    /// Paper A's tube phantom: a main vessel and two branches.
    Phantom,
    /// Coronary-like tree: 4-8 branches, radii 2.0 to 0.5 mm.
    Coronary,
    /// Mouse-like thin vessels, 1-3 px wide, low contrast.
    Thin,
}

/// Arguments of `simulate`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Kind of vessel tree (and of anatomy around it); with `--tree`, the anatomy to use.
    #[arg(long, value_enum, default_value = "coronary")]
    pub kind: KindArg,
    /// Draw this centerline (legacy VTK POLYDATA with a per-point `radii` array, millimetres)
    /// instead of a random tree; its coordinates are kept and the isocentre moves to its centre.
    #[arg(long)]
    pub tree: Option<PathBuf>,
    /// Lumen radius for a `--tree` file without a radius array, millimetres.
    #[arg(long, value_name = "MM")]
    pub tree_radius_mm: Option<f64>,
    /// Seed of every random choice: the same seed gives the same bytes.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Image side in pixels (square detector).
    #[arg(long, default_value_t = 256)]
    pub size: usize,
    /// Output folder (created if needed).
    #[arg(long)]
    pub out: PathBuf,
    /// Also write a recording of this many frames to OUT/recording (contrast filling, cardiac
    /// motion, gain drift; see docs/recording.md).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Heart rate of the recording's cardiac motion, beats per minute (0: no motion).
    #[arg(long, default_value_t = 72.0)]
    pub heart_rate: f64,
    /// Source-to-image distance, millimetres (400 as paper A's system; clinical 1000-1200).
    #[arg(long, default_value_t = 400.0)]
    pub sid_mm: f64,
    /// Detector side, millimetres (the pixel pitch is this over --size).
    #[arg(long, default_value_t = 140.0)]
    pub detector_mm: f64,
    /// Plane A primary angle (LAO +, RAO -), degrees.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub primary_a: f64,
    /// Plane A secondary angle (cranial +, caudal -), degrees.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub secondary_a: f64,
    /// Plane B primary angle, degrees.
    #[arg(long, default_value_t = 90.0, allow_hyphen_values = true)]
    pub primary_b: f64,
    /// Plane B secondary angle, degrees.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub secondary_b: f64,
}

/// Builds the case parameters the arguments describe.
pub fn params(args: &Args) -> CliResult<CaseParams> {
    let kind = match args.kind {
        KindArg::Phantom => Kind::Phantom,
        KindArg::Coronary => Kind::Coronary,
        KindArg::Thin => Kind::Thin,
    };
    if !(args.sid_mm > 0.0 && args.sid_mm.is_finite()) {
        return Err(cli_err(format!(
            "--sid-mm must be positive, got {}",
            args.sid_mm
        )));
    }
    let mut p = CaseParams::new(kind, args.seed, args.size);
    p.carm.sid_mm = args.sid_mm;
    if !(args.detector_mm > 0.0 && args.detector_mm.is_finite()) {
        return Err(cli_err(format!(
            "--detector-mm must be positive, got {}",
            args.detector_mm
        )));
    }
    p.carm.detector_mm = args.detector_mm;
    p.carm.a.primary_deg = args.primary_a;
    p.carm.a.secondary_deg = args.secondary_a;
    p.carm.b.primary_deg = args.primary_b;
    p.carm.b.secondary_deg = args.secondary_b;
    if let Some(path) = &args.tree {
        let tree = vtk::read_with_radius(path, args.tree_radius_mm).map_err(cli_err)?;
        p.kind = Kind::File;
        p.custom_tree = Some(tree);
    }
    Ok(p)
}

/// Runs `simulate`.
pub fn run(args: &Args) -> CliResult {
    let p = params(args)?;
    let case = generate(&p).map_err(cli_err)?;
    case.write(&args.out).map_err(cli_err)?;
    if let Some(frames) = args.frames {
        let seq = SequenceParams {
            frames,
            heart_rate_bpm: args.heart_rate,
            ..SequenceParams::default()
        };
        let dir = args.out.join("recording");
        let rec = write_recording(&p, &seq, &dir).map_err(cli_err)?;
        println!("recording of {} frames -> {}", rec.len(), dir.display());
    }
    let proj = case.projections();
    let visible = |v: usize| proj[v].iter().filter(|q| q.visible).count();
    println!(
        "{} case, seed {}, {}x{}: {} branches, {} centerline points ({} / {} visible in A / B) -> {}",
        p.kind.name(),
        p.seed,
        p.size,
        p.size,
        case.tree.branches.len(),
        case.tree.point_count(),
        visible(0),
        visible(1),
        args.out.display()
    );
    Ok(())
}

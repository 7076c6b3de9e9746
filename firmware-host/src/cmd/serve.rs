//! `vesselnav serve --port PATH`: the acquisition-and-reconstruct loop behind a real serial port,
//! driven by the X-ray controller on the other end (see [`crate::serve`] and `docs/protocol.md`).
//! Frames come from a recording (`--recording DIR`) or, without one, from a phantom recording
//! simulated first, replayed through the simulated HAL.

use crate::cmd::replay::HostRecon;
use crate::error::{cli_err, CliResult};
use crate::replay::parse_faults;
use crate::serve::{serve, ServeOptions};
use std::path::PathBuf;
use std::time::Duration;
use vesselnav_core::config::{PIPELINE_HEIGHT as H, PIPELINE_WIDTH as W};
use vesselnav_drivers::link::{open_serial, Link};
use vesselnav_hal_sim::phantom::case::CaseParams;
use vesselnav_hal_sim::phantom::sequence::{write_recording, SequenceParams};
use vesselnav_hal_sim::phantom::tree::Kind;
use vesselnav_hal_sim::recording::Recording;

/// Arguments of `serve`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Serial port of the controller link (e.g. `/dev/ttyUSB0`, or a pty's `/dev/pts/N`).
    #[arg(long)]
    pub port: String,
    /// Baud rate (8N1, no flow control).
    #[arg(long, default_value_t = 115_200)]
    pub baud: u32,
    /// Recording to serve frames from; without it a phantom recording is simulated into
    /// `--sim-dir`.
    #[arg(long)]
    pub recording: Option<PathBuf>,
    /// Frames of the simulated recording (without `--recording`).
    #[arg(long, default_value_t = 30)]
    pub frames: usize,
    /// Where the simulated recording is written (without `--recording`).
    #[arg(long, default_value = "out/serve/recording")]
    pub sim_dir: PathBuf,
    /// Also write each cycle's centerline as `centerline_NNNN.csv` into this folder.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Fire the triggers on the host clock at the configured frame period.
    #[arg(long)]
    pub realtime: bool,
    /// Injected faults per cycle, e.g. `drop=0.01,desync=0.01,corrupt=0.01` (also `late`, `dup`).
    #[arg(long, default_value = "")]
    pub faults: String,
    /// Seed of the injected faults (and of the simulated recording).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Seed hypotheses the matching tries per cycle (default: the core's default,
    /// `MatchParams::seed_hypotheses`, 3; 0: the tighter timing tail, see `replay`).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u8).range(0..=8))]
    pub seed_hypotheses: Option<u8>,
    /// Whether the matching runs its orphan round (`true` or `false`; default on, see `replay`).
    #[arg(long, value_name = "BOOL")]
    pub orphans: Option<bool>,
}

/// Polling period of the port while idle: how soon a hang-up is noticed.
const READ_TIMEOUT: Duration = Duration::from_millis(200);

/// Runs `serve`.
pub fn run(args: &Args) -> CliResult {
    let rec = match &args.recording {
        Some(dir) => Recording::open(dir).map_err(cli_err)?,
        None => {
            eprintln!(
                "simulating {} frames of a phantom (seed {}) into {}",
                args.frames,
                args.seed,
                args.sim_dir.display()
            );
            let seq = SequenceParams {
                frames: args.frames.max(1),
                ..SequenceParams::default()
            };
            write_recording(
                &CaseParams::new(Kind::Phantom, args.seed, W),
                &seq,
                &args.sim_dir,
            )
            .map_err(cli_err)?
        }
    };
    let opts = ServeOptions {
        realtime: args.realtime,
        rates: parse_faults(&args.faults).map_err(cli_err)?,
        seed: args.seed,
        out: args.out.clone(),
    };
    let geometry = rec.calibration().to_geometry().map_err(cli_err)?;
    let mut recon = HostRecon::new(geometry);
    recon.apply(args.seed_hypotheses, args.orphans);
    let io = open_serial(&args.port, args.baud, READ_TIMEOUT)
        .map_err(|e| cli_err(format!("cannot open {}: {e}", args.port)))?;
    let mut link = Link::new(io);
    eprintln!("serving {} frames on {}", rec.len(), args.port);
    let s = serve::<_, _, W, H>(&mut link, &rec, &opts, &mut recon)?;
    println!(
        "link closed: {} runs, {} cycles, {} centerlines sent, {} bad packets",
        s.runs, s.cycles, s.ok, s.bad_packets
    );
    Ok(())
}

//! `vesselnav`: the VesselNav host program.

use clap::{Parser, Subcommand};
use vesselnav_firmware_host::cmd;

#[derive(Parser)]
#[command(
    name = "vesselnav",
    version,
    about = "3D vessel guidance from biplane X-ray and endoscopy"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Check a calibration file: validate both views and report their epipolar geometry.
    CheckCalib(cmd::check_calib::Args),
    /// Triangulate the XCAT phantom's centerline from pairs of its 19 views; print the 3D error per pair.
    XcatCheck(cmd::xcat_check::Args),
    /// Simulate a biplane angiography case (and optionally a recording) with exact ground truth.
    Simulate(cmd::simulate::Args),
    /// The main job: simulate a biplane recording, replay it through the simulated HAL,
    /// reconstruct every pair, write results and pictures, print the timing.
    Demo(cmd::demo::Args),
    /// Reconstruct the 3D vessel centerline from a calibrated biplane pair.
    Reconstruct(cmd::reconstruct::Args),
    /// Evaluate the reconstruction on simulated case folders: accuracy per kind.
    EvalRecon(cmd::eval_recon::Args),
    /// Replay a recording through the simulated HAL (faults optional): centerlines and a report.
    Replay(cmd::replay::Args),
    /// Serve the X-ray controller on a serial port: acquisition and reconstruction on its commands.
    Serve(cmd::serve::Args),
    /// Segment the vessels of one view: an 8-bit mask (255 vessel) of the input's size.
    Segment(cmd::segment::Args),
    /// Evaluate the segmentation (Dice, ACC, JS) on real angiograms and simulated cases.
    EvalSeg(cmd::eval_seg::Args),
    /// Paper A's Table 2 on our data: ACC, F1, JS, AUC and time per view of the trained networks.
    Table2(cmd::table2::Args),
    /// Compare simulated coronary angiograms with real ones (side-by-side PNG and statistics).
    SimRealism(cmd::sim_realism::Args),
    /// Skeleton and skeleton graph of one view (or mask): mask, skeleton, overlay and paths.
    Skeleton(cmd::skeleton::Args),
    /// Vessel pulsation P_v of an endoscope clip (PNG frames): P_v, L and an overlay.
    EndoPulse(cmd::endo_pulse::Args),
    /// Simulate a partial-nephrectomy endoscope scene with exact labels, seeds and models.
    SimulateEndo(cmd::simulate_endo::Args),
    /// Endoscopic cues of a scene folder: P_v (pulsation), P_k and P_t (appearance), overlay.
    EndoCues(cmd::endo_cues::Args),
    /// Evaluate the endoscopic cues on simulated scenes: AUC of P_v, forest pixel accuracy.
    EvalEndo(cmd::eval_endo::Args),
    /// Vibration modes of pre-operative models (mass-spring, stiffness from HU): modes.json.
    EndoModes(cmd::endo_modes::Args),
    /// Label kidney, tumour, artery and vein (visible and occluded) by aligning the models.
    EndoLabel(cmd::endo_label::Args),
    /// Evaluate endo-label on simulated scenes: Dice per structure, pose error from offset starts.
    EvalEndoLabel(cmd::eval_endo_label::Args),
    /// Calibration of a biplane pair from two XA DICOM files or their header dumps.
    XaCalib(cmd::xa_calib::Args),
    /// Distance between a centerline and a reference in another frame, after rigid alignment.
    CompareCenterlines(cmd::compare_centerlines::Args),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::CheckCalib(args) => cmd::check_calib::run(&args),
        Command::XcatCheck(args) => cmd::xcat_check::run(&args),
        Command::Simulate(args) => cmd::simulate::run(&args),
        Command::Demo(args) => cmd::demo::run(&args),
        Command::Reconstruct(args) => cmd::reconstruct::run(&args),
        Command::EvalRecon(args) => cmd::eval_recon::run(&args),
        Command::Replay(args) => cmd::replay::run(&args),
        Command::Serve(args) => cmd::serve::run(&args),
        Command::Segment(args) => cmd::segment::run(&args),
        Command::EvalSeg(args) => cmd::eval_seg::run(&args),
        Command::Table2(args) => cmd::table2::run(&args),
        Command::SimRealism(args) => cmd::sim_realism::run(&args),
        Command::Skeleton(args) => cmd::skeleton::run(&args),
        Command::EndoPulse(args) => cmd::endo_pulse::run(&args),
        Command::SimulateEndo(args) => cmd::simulate_endo::run(&args),
        Command::EndoCues(args) => cmd::endo_cues::run(&args),
        Command::EvalEndo(args) => cmd::eval_endo::run(&args),
        Command::EndoModes(args) => cmd::endo_modes::run(&args),
        Command::EndoLabel(args) => cmd::endo_label::run(&args),
        Command::EvalEndoLabel(args) => cmd::eval_endo_label::run(&args),
        Command::XaCalib(args) => cmd::xa_calib::run(&args),
        Command::CompareCenterlines(args) => cmd::compare_centerlines::run(&args),
    };
    if let Err(e) = result {
        eprintln!("vesselnav: {e}");
        std::process::exit(1);
    }
}

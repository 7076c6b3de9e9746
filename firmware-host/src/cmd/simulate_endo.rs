//! `vesselnav simulate-endo --seed N --seconds S --out DIR`: a simulated partial-nephrectomy
//! scene folder (frames, intrinsics, seeds, models, poses, labels; see
//! `vesselnav_hal_sim::endo::scene`).

use crate::error::{cli_err, CliResult};
use std::path::PathBuf;
use vesselnav_hal_sim::endo::scene::{EndoScene, EndoSceneParams};

/// Arguments of `simulate-endo`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Seed of every random choice: the same arguments give the same bytes.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Length of the clip, seconds.
    #[arg(long, default_value_t = 3.0)]
    pub seconds: f32,
    /// Frame width, pixels.
    #[arg(long, default_value_t = 480)]
    pub width: usize,
    /// Frame height, pixels.
    #[arg(long, default_value_t = 270)]
    pub height: usize,
    /// Frame rate, frames per second.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f32,
    /// Heart rate, beats per minute (default: drawn from the seed in 60-100).
    #[arg(long)]
    pub heart_bpm: Option<f32>,
    /// Peak motion of the fat over the artery, pixels.
    #[arg(long, default_value_t = 0.4)]
    pub artery_px: f32,
    /// Peak motion of the fat over the vein, pixels.
    #[arg(long, default_value_t = 0.2)]
    pub vein_px: f32,
    /// Camera noise, grey levels per channel.
    #[arg(long, default_value_t = 2.0)]
    pub noise: f32,
    /// When the tool is in view, as fractions of the clip: FROM,TO (e.g. 0.05,0.3).
    #[arg(long, value_delimiter = ',', default_values_t = [0.05f32, 0.3])]
    pub tool_window: Vec<f32>,
    /// No tool.
    #[arg(long)]
    pub no_tool: bool,
    /// No smoke.
    #[arg(long)]
    pub no_smoke: bool,
    /// Also a second, calibrated view: the same clip seen from a camera this many millimetres
    /// to the right, written as OUT/right/ (a scene folder) with OUT/stereo.json (left → right).
    #[arg(long)]
    pub stereo_mm: Option<f32>,
    /// Output folder (created if needed).
    #[arg(long)]
    pub out: PathBuf,
}

impl Args {
    /// The scene parameters these arguments ask for.
    pub fn params(&self) -> CliResult<EndoSceneParams> {
        let [from, to] = self.tool_window[..] else {
            return Err(cli_err("--tool-window takes two fractions: FROM,TO"));
        };
        Ok(EndoSceneParams {
            width: self.width,
            height: self.height,
            fps: self.fps,
            heart_bpm: self.heart_bpm,
            artery_px: self.artery_px,
            vein_px: self.vein_px,
            noise_sigma: self.noise,
            tool: !self.no_tool,
            tool_window: [from, to],
            smoke_from: (!self.no_smoke).then_some(0.5),
            ..EndoSceneParams::new(self.seed, self.seconds)
        })
    }
}

/// Runs the command.
pub fn run(args: &Args) -> CliResult {
    let t0 = std::time::Instant::now();
    let scene = EndoScene::new(args.params()?).map_err(cli_err)?;
    let info = scene.write(&args.out).map_err(cli_err)?;
    // The pre-operative models' vibration modes, saved with them.
    super::endo_modes::solve(&args.out.join("models"), &Default::default())?;
    if let Some(b) = args.stereo_mm {
        if !(b.is_finite() && b > 0.0 && b < 100.0) {
            return Err(cli_err("--stereo-mm takes a baseline in (0, 100) mm"));
        }
        // The right camera sits b mm along the left camera's x axis: x_right = x_left - (b,0,0).
        let mut right = EndoScene::new(args.params()?).map_err(cli_err)?;
        right.anatomy.trans[0] -= b;
        right.write(&args.out.join("right")).map_err(cli_err)?;
        let p = args.out.join("stereo.json");
        std::fs::write(
            &p,
            format!(
                "{{\"R\": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], \"t\": [{}, 0, 0]}}\n",
                -b
            ),
        )
        .map_err(|e| cli_err(format!("cannot write {}: {e}", p.display())))?;
    }
    println!(
        "{}: {} frames {}x{} at {} fps, heart {:.0} bpm, breathing {:.0}/min, artery {:.2} px, \
         vein {:.2} px ({:.1} s)",
        args.out.display(),
        info.frames,
        args.width,
        args.height,
        args.fps,
        info.heart_bpm,
        info.breathing_per_min,
        info.artery_px,
        info.vein_px,
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

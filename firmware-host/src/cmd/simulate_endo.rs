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
    /// The pre-operative models differ from the anatomy in view by their own vibration modes:
    /// each mode's weight drawn from N(0, (SD·σ)²), bounded by ±2σ (0: the models are the
    /// anatomy). The weights are in `models/preop_deformation.json`; aligning the models
    /// with their modes can undo them.
    #[arg(long, default_value_t = 0.0)]
    pub preop_deform_sd: f32,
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
    if !(args.preop_deform_sd.is_finite() && (0.0..=3.0).contains(&args.preop_deform_sd)) {
        return Err(cli_err("--preop-deform-sd takes a value in [0, 3]"));
    }
    if args.preop_deform_sd > 0.0 {
        deform_preop(
            &args.out.join("models"),
            args.preop_deform_sd,
            args.seed,
            &Default::default(),
        )?;
    }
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

/// What [`deform_preop`] applied to one structure.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PreopDeformation {
    /// Structure name.
    pub label: String,
    /// σ of each mode of the anatomy's own mesh, mm.
    pub sigma_mm: Vec<f32>,
    /// The weight of each mode, mm: the models are the anatomy moved by `−Σ w_k ψ_k`.
    pub weights_mm: Vec<f32>,
}

/// Rewrites the meshes in `dir` (the anatomy in view, as `EndoScene::write` leaves them) as
/// pre-operative models that differ from it by a low-frequency deformation: the anatomy's own
/// vibration modes ψ_k, weights `w_k ~ N(0, (sd·σ_k)²)` bounded by ±2σ_k, vertices moved by
/// `−Σ w_k ψ_k`. Writes `preop_deformation.json`. Seeded: the same seed, the same models.
pub fn deform_preop(
    dir: &std::path::Path,
    sd: f32,
    seed: u64,
    mode_params: &crate::endo_modes::ModeParams,
) -> CliResult<Vec<PreopDeformation>> {
    use crate::endo_models::read_models;
    use crate::endo_modes::all_modes;
    use vesselnav_hal_sim::endo::models::{write_ply, Mesh};
    use vesselnav_hal_sim::phantom::rng::Rng;
    let structures = read_models(dir)?;
    let modes = all_modes(&structures, mode_params)?;
    let mut rng = Rng::new(seed ^ 0x7072_656f_705f_6466);
    let mut out = Vec::new();
    for (s, m) in structures.iter().zip(&modes) {
        let weights: Vec<f32> = m
            .sigma_mm
            .iter()
            .map(|&sigma| (rng.normal() as f32 * sd).clamp(-2.0, 2.0) * sigma)
            .collect();
        let mut vertices = s.mesh.vertices.clone();
        for (w, psi) in weights.iter().zip(&m.modes) {
            for (v, d) in vertices.iter_mut().zip(psi.chunks_exact(3)) {
                for j in 0..3 {
                    v[j] -= w * d[j];
                }
            }
        }
        let mesh = Mesh {
            vertices,
            faces: s.mesh.faces.clone(),
        };
        write_ply(&mesh, &s.path)
            .map_err(|e| cli_err(format!("cannot write {}: {e}", s.path.display())))?;
        out.push(PreopDeformation {
            label: m.label.clone(),
            sigma_mm: m.sigma_mm.clone(),
            weights_mm: weights,
        });
    }
    let p = dir.join("preop_deformation.json");
    let text = serde_json::to_string_pretty(&out).map_err(cli_err)?;
    std::fs::write(&p, text + "\n")
        .map_err(|e| cli_err(format!("cannot write {}: {e}", p.display())))?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::endo_models::read_models;
    use crate::endo_modes::{all_modes, ModeParams};
    use vesselnav_hal_sim::endo::scene::{EndoScene, EndoSceneParams};

    fn models_dir(tag: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("vesselnav_preop_{tag}_{}", std::process::id()));
        let p = EndoSceneParams {
            width: 160,
            height: 90,
            fps: 10.0,
            ..EndoSceneParams::new(5, 0.2)
        };
        EndoScene::new(p).unwrap().write(&dir).unwrap();
        dir.join("models")
    }

    #[test]
    fn preop_models_are_the_anatomy_moved_by_its_own_modes_within_two_sigma() {
        let (a, b) = (models_dir("a"), models_dir("b"));
        let anatomy = read_models(&a).unwrap();
        // A coarse spring network keeps the test quick.
        let mp = ModeParams {
            nodes: 40,
            ..ModeParams::default()
        };
        let modes = all_modes(&anatomy, &mp).unwrap();
        let applied = deform_preop(&a, 1.5, 9, &mp).unwrap();
        assert_eq!(deform_preop(&b, 1.5, 9, &mp).unwrap(), applied, "seeded");
        let preop = read_models(&a).unwrap();
        let json = std::fs::read_to_string(a.join("preop_deformation.json")).unwrap();
        assert!(json.contains("\"weights_mm\""));
        let mut moved = 0.0f32;
        for ((s, m), (d, p)) in anatomy.iter().zip(&modes).zip(applied.iter().zip(&preop)) {
            assert_eq!(d.label, m.label);
            assert_eq!(d.weights_mm.len(), m.sigma_mm.len());
            for (w, sigma) in d.weights_mm.iter().zip(&m.sigma_mm) {
                assert!(w.abs() <= 2.0 * sigma + 1e-6, "{w} beyond 2 sigma {sigma}");
            }
            assert_eq!(p.mesh.faces, s.mesh.faces);
            for (i, (v, q)) in s.mesh.vertices.iter().zip(&p.mesh.vertices).enumerate() {
                for j in 0..3 {
                    let shift: f32 = d
                        .weights_mm
                        .iter()
                        .zip(&m.modes)
                        .map(|(w, psi)| w * psi[3 * i + j])
                        .sum();
                    // The PLY keeps a few decimals.
                    assert!(
                        (q[j] - (v[j] - shift)).abs() < 2e-3,
                        "{} vertex {i}",
                        d.label
                    );
                    moved = moved.max(shift.abs());
                }
            }
        }
        assert!(moved > 1.0, "the models moved {moved} mm at most");
    }
}

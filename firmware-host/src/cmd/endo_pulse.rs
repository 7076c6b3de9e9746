//! `vesselnav endo-pulse --frames DIR --fps F --out DIR`: the pulsation cue `P_v` of an
//! endoscope clip (a folder of PNG frames, in name order, resized to 480×270), streamed frame
//! by frame through the core; writes `p_v.png`, `l_normalised.png` (window-averaged `L / C`)
//! and `overlay.png` (`P_v` in red over the last frame).

use crate::error::{cli_err, CliResult};
use crate::imageio::{write_png_rgb, write_png_unit_f32};
use image::imageops::{resize, FilterType};
use std::path::PathBuf;
use vesselnav_core::config::{ENDO_HEIGHT as H, ENDO_WIDTH as W};
use vesselnav_core::endo::pulsation::{PulsationParams, PulsationState, PulsationWorkspace};
use vesselnav_core::endo::Rgb8;
use vesselnav_core::image::{Image, ImageF32};
use vesselnav_drivers::heap::boxed_zeroed;

/// Arguments of `endo-pulse`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Folder of RGB PNG frames, taken in file-name order.
    #[arg(long)]
    pub frames: PathBuf,
    /// Frame rate of the clip: 10, 15, 25 or 30 (the window is 2 s of frames).
    #[arg(long, default_value_t = 30)]
    pub fps: u32,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs the command.
pub fn run(args: &Args) -> CliResult {
    match args.fps {
        10 => run_window::<20>(args),
        15 => run_window::<30>(args),
        25 => run_window::<50>(args),
        30 => run_window::<60>(args),
        f => Err(cli_err(format!(
            "unsupported frame rate {f} (10, 15, 25 or 30)"
        ))),
    }
}

fn run_window<const N: usize>(args: &Args) -> CliResult {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&args.frames)
        .map_err(|e| cli_err(format!("cannot read {}: {e}", args.frames.display())))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("png")))
        .collect();
    paths.sort();
    if paths.is_empty() {
        return Err(cli_err(format!(
            "no PNG frames in {}",
            args.frames.display()
        )));
    }
    let params = PulsationParams {
        fps: args.fps as f32,
        ..PulsationParams::paper()
    };
    let mut st: Box<PulsationState<W, H, N>> = boxed_zeroed();
    let mut ws: Box<PulsationWorkspace<W, H>> = boxed_zeroed();
    let mut frame: Box<Image<Rgb8, W, H>> = boxed_zeroed();
    let t0 = std::time::Instant::now();
    for p in &paths {
        let img = image::open(p)
            .map_err(|e| cli_err(format!("cannot read {}: {e}", p.display())))?
            .to_rgb8();
        let img = resize(&img, W as u32, H as u32, FilterType::Triangle);
        for (d, s) in frame.as_mut_slice().iter_mut().zip(img.pixels()) {
            *d = s.0;
        }
        st.push_frame(&frame, &params, &mut ws)
            .map_err(|e| cli_err(format!("{}: {e}", p.display())))?;
    }
    let per_frame = t0.elapsed().as_secs_f64() / paths.len() as f64;
    let mut pv: Box<ImageF32<W, H>> = boxed_zeroed();
    let sum = st
        .probability(&params, &mut ws, &mut pv)
        .map_err(|e| cli_err(e.to_string()))?;
    std::fs::create_dir_all(&args.out)
        .map_err(|e| cli_err(format!("cannot create {}: {e}", args.out.display())))?;
    let write = |name: &str, img: &ImageF32<W, H>| {
        write_png_unit_f32(&args.out.join(name), W, H, img.as_slice())
            .map_err(|e| cli_err(e.to_string()))
    };
    write("p_v.png", &pv)?;
    write("l_normalised.png", ws.l_normalised())?;
    let mut rgb = Vec::with_capacity(W * H * 3);
    for (c, &p) in frame.as_slice().iter().zip(pv.as_slice()) {
        let a = p.clamp(0.0, 1.0);
        rgb.push((c[0] as f32 * (1.0 - a) + 255.0 * a) as u8);
        rgb.push((c[1] as f32 * (1.0 - a)) as u8);
        rgb.push((c[2] as f32 * (1.0 - a)) as u8);
    }
    write_png_rgb(&args.out.join("overlay.png"), W, H, &rgb).map_err(|e| cli_err(e.to_string()))?;
    let high = pv.as_slice().iter().filter(|&&v| v > 0.5).count();
    println!(
        "{} frames at {} fps ({:.1} ms per frame incl. decoding): C = {:.4} px, max L = {:.4} px, \
         P_v > 0.5 on {:.1}% of the view",
        paths.len(),
        args.fps,
        per_frame * 1e3,
        sum.norm_px,
        sum.max_px,
        100.0 * high as f64 / (W * H) as f64
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unsupported_rate_and_empty_folder_are_refused() {
        let dir = std::env::temp_dir().join(format!("vesselnav_endo_pulse_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let args = |fps| Args {
            frames: dir.clone(),
            fps,
            out: dir.join("out"),
        };
        let e = run(&args(24)).unwrap_err();
        assert!(e.to_string().contains("unsupported frame rate 24"), "{e}");
        let e = run(&args(10)).unwrap_err();
        assert!(e.to_string().contains("no PNG frames"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

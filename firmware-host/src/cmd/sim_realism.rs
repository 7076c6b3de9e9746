//! `vesselnav sim-realism`: compares simulated coronary angiograms with real ones, side by side
//! and by statistics measured the same way on both (see `vesselnav_hal_sim::phantom::realism`).

use crate::error::{cli_err, CliResult};
use std::path::{Path, PathBuf};
use vesselnav_hal_sim::phantom::case::{generate, CaseParams};
use vesselnav_hal_sim::phantom::realism::{measure, quantile, ImageStats};
use vesselnav_hal_sim::phantom::tree::Kind;

/// Arguments of `sim-realism`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Folder of real angiograms `N.png` with vessel masks `N_gt.png`.
    #[arg(long)]
    pub real: PathBuf,
    /// Output folder for `side_by_side.png` and `stats.csv`.
    #[arg(long)]
    pub out: PathBuf,
    /// Number of simulated coronary cases (two views each).
    #[arg(long, default_value_t = 10)]
    pub cases: u64,
    /// First seed of the simulated cases.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Image side of the simulated cases, pixels (0: the real images' width).
    #[arg(long, default_value_t = 0)]
    pub size: usize,
}

fn load_gray(path: &Path) -> CliResult<(Vec<f64>, usize, usize)> {
    let img = image::open(path).map_err(|e| cli_err(format!("{}: {e}", path.display())))?;
    let g = img.to_luma16();
    let (w, h) = (g.width() as usize, g.height() as usize);
    Ok((g.into_raw().into_iter().map(f64::from).collect(), w, h))
}

/// Real image pairs `(N.png, N_gt.png)` in `dir`, sorted by `N`.
fn real_pairs(dir: &Path) -> CliResult<Vec<(PathBuf, PathBuf)>> {
    let rd = std::fs::read_dir(dir).map_err(|e| cli_err(format!("{}: {e}", dir.display())))?;
    let mut ids: Vec<u64> = rd
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().into_string().ok()?;
            name.strip_suffix(".png")?.parse::<u64>().ok()
        })
        .filter(|n| dir.join(format!("{n}_gt.png")).is_file())
        .collect();
    ids.sort_unstable();
    Ok(ids
        .into_iter()
        .map(|n| {
            (
                dir.join(format!("{n}.png")),
                dir.join(format!("{n}_gt.png")),
            )
        })
        .collect())
}

struct Summary {
    spread: Vec<f64>,
    contrast: Vec<f64>,
    noise: Vec<f64>,
    widths: Vec<f64>,
    fraction: Vec<f64>,
}

impl Summary {
    fn new() -> Self {
        Self {
            spread: Vec::new(),
            contrast: Vec::new(),
            noise: Vec::new(),
            widths: Vec::new(),
            fraction: Vec::new(),
        }
    }
    fn add(&mut self, s: ImageStats) {
        self.spread.push(s.spread);
        self.contrast.push(s.contrast);
        self.noise.push(s.noise);
        self.fraction.push(s.vessel_fraction);
        self.widths.extend(s.widths);
    }
}

fn q3(v: &[f64]) -> [f64; 3] {
    let mut v = v.to_vec();
    [
        quantile(&mut v, 0.1),
        quantile(&mut v, 0.5),
        quantile(&mut v, 0.9),
    ]
}

/// Maps an image to 8 bits with a linear window from its 0.5th to 99.5th percentile.
fn to_display(img: &[f64]) -> Vec<u8> {
    let mut s = img.to_vec();
    let lo = quantile(&mut s, 0.005);
    let hi = quantile(&mut s, 0.995);
    img.iter()
        .map(|&v| {
            ((v - lo) / (hi - lo).max(1e-9) * 255.0)
                .round()
                .clamp(0.0, 255.0) as u8
        })
        .collect()
}

/// Runs `sim-realism`.
pub fn run(args: &Args) -> CliResult {
    let pairs = real_pairs(&args.real)?;
    if pairs.is_empty() {
        return Err(cli_err(format!(
            "{}: no N.png with N_gt.png found",
            args.real.display()
        )));
    }
    std::fs::create_dir_all(&args.out)
        .map_err(|e| cli_err(format!("{}: {e}", args.out.display())))?;
    let mut real = Summary::new();
    let mut tiles: Vec<(Vec<u8>, usize)> = Vec::new();
    let mut real_size = 0;
    for (i, (img_p, gt_p)) in pairs.iter().enumerate() {
        let (img, w, h) = load_gray(img_p)?;
        let (gt, gw, gh) = load_gray(gt_p)?;
        if (w, h) != (gw, gh) {
            return Err(cli_err(format!(
                "{}: mask size differs from the image",
                gt_p.display()
            )));
        }
        real_size = w;
        let mask: Vec<bool> = gt.iter().map(|&g| g > 0.0).collect();
        real.add(measure(&img, &mask, w, h));
        if i < 4 && w == h {
            tiles.push((to_display(&img), w));
        }
    }
    let size = if args.size > 0 {
        args.size
    } else {
        real_size.max(16)
    };
    let mut sim = Summary::new();
    let mut sim_tiles = Vec::new();
    for k in 0..args.cases {
        let case =
            generate(&CaseParams::new(Kind::Coronary, args.seed + k, size)).map_err(cli_err)?;
        for v in 0..2 {
            let img: Vec<f64> = case.frame.views[v].iter().map(|&p| f64::from(p)).collect();
            sim.add(measure(&img, &case.frame.masks[v], size, size));
            if sim_tiles.len() < 4 {
                sim_tiles.push((to_display(&img), size));
            }
        }
    }
    // Side by side: real angiograms on the top row, simulated views below, each tile scaled to
    // the largest tile's side by nearest neighbour.
    let side = tiles
        .iter()
        .chain(&sim_tiles)
        .map(|t| t.1)
        .max()
        .unwrap_or(size);
    let cols = 4;
    let (w, h) = (side * cols, side * 2);
    let mut canvas = vec![0u8; w * h];
    for (row, set) in [&tiles, &sim_tiles].into_iter().enumerate() {
        for (c, (px, s)) in set.iter().take(cols).enumerate() {
            for y in 0..side {
                for x in 0..side {
                    let v = px[(y * s / side) * s + x * s / side];
                    canvas[(row * side + y) * w + c * side + x] = v;
                }
            }
        }
    }
    let png = args.out.join("side_by_side.png");
    image::GrayImage::from_raw(w as u32, h as u32, canvas)
        .ok_or_else(|| cli_err("canvas size"))?
        .save(&png)
        .map_err(|e| cli_err(format!("{}: {e}", png.display())))?;
    let mut csv = String::from("set,statistic,p10,p50,p90\n");
    println!(
        "statistic (p10 / median / p90)   real ({} images, {} px)   simulated ({} views, {} px)",
        pairs.len(),
        real_size,
        2 * args.cases,
        size
    );
    for (name, r, s) in [
        ("histogram spread (p95-p5)/p50", &real.spread, &sim.spread),
        ("vessel contrast (b-v)/b", &real.contrast, &sim.contrast),
        ("noise sigma / background", &real.noise, &sim.noise),
        ("vessel width, px", &real.widths, &sim.widths),
        ("vessel fraction of FOV", &real.fraction, &sim.fraction),
    ] {
        let (a, b) = (q3(r), q3(s));
        println!(
            "{name:<32} {:>7.3} {:>7.3} {:>7.3}   {:>7.3} {:>7.3} {:>7.3}",
            a[0], a[1], a[2], b[0], b[1], b[2]
        );
        for (set, q) in [("real", a), ("sim", b)] {
            csv.push_str(&format!(
                "{set},{name},{:.5},{:.5},{:.5}\n",
                q[0], q[1], q[2]
            ));
        }
    }
    let stats = args.out.join("stats.csv");
    std::fs::write(&stats, csv).map_err(|e| cli_err(format!("{}: {e}", stats.display())))?;
    println!("wrote {} and {}", png.display(), stats.display());
    Ok(())
}

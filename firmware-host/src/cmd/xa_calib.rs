//! `vesselnav xa-calib`: the calibration (contract) of a biplane pair from two XA DICOM files or
//! two text dumps of their headers, and optionally the pair's frames in the orientation that
//! calibration describes (see `docs/dicom.md`).

use crate::error::{cli_err, CliResult};
use crate::imageio::{self, GrayImage};
use crate::xa::dump;
use crate::xa::geometry::{ColumnOrder, PixelMap, XaGeometry};
use crate::xa::pair::load_pair;
use std::path::{Path, PathBuf};
use vesselnav_drivers::calib::{CalibrationFile, VIEW_NAMES};

/// Arguments of `xa-calib`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Plane A: an XA DICOM file, or a text dump of its header (MATLAB `dicominfo`).
    #[arg(long)]
    pub a: PathBuf,
    /// Plane B, as `--a`.
    #[arg(long)]
    pub b: PathBuf,
    /// Output calibration (JSON contract).
    #[arg(long)]
    pub out: PathBuf,
    /// Column order of the images: `dicom` (standard) or `mirrored` (exports flipped
    /// left-right).
    #[arg(long, value_enum, default_value_t = ColumnOrder::Dicom)]
    pub columns: ColumnOrder,
    /// Frame of DICOM files, 0-based (for `--frames-out`).
    #[arg(long, default_value_t = 0)]
    pub frame: usize,
    /// With header dumps: plane A's picture (PNG/TIFF, as exported) to map to the calibration's
    /// orientation.
    #[arg(long, requires = "image_b")]
    pub image_a: Option<PathBuf>,
    /// With header dumps: plane B's picture.
    #[arg(long, requires = "image_a")]
    pub image_b: Option<PathBuf>,
    /// Write the two frames the calibration is for (`view_a.png`, `view_b.png`) into DIR.
    #[arg(long, value_name = "DIR")]
    pub frames_out: Option<PathBuf>,
}

/// True when the file starts like a DICOM Part 10 file (`DICM` after the 128-byte preamble).
pub fn is_dicom(path: &Path) -> bool {
    use std::io::Read;
    let mut head = [0u8; 132];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut head))
        .is_ok()
        && &head[128..] == b"DICM"
}

fn write_frames(dir: &Path, images: &[GrayImage; 2]) -> CliResult {
    std::fs::create_dir_all(dir)
        .map_err(|e| cli_err(format!("cannot create {}: {e}", dir.display())))?;
    for (img, name) in images.iter().zip(["view_a.png", "view_b.png"]) {
        if img.bits == 8 {
            imageio::write_png_u8(&dir.join(name), img.width, img.height, &img.to_u8())?;
        } else {
            imageio::write_png_u16(&dir.join(name), img.width, img.height, &img.pixels)?;
        }
    }
    Ok(())
}

/// The calibration of two header dumps, and the pictures mapped to its orientation.
fn from_dumps(args: &Args) -> CliResult<(CalibrationFile, Option<[GrayImage; 2]>)> {
    let read = |p: &Path| -> CliResult<dump::DumpedView> {
        let text = std::fs::read_to_string(p)
            .map_err(|e| cli_err(format!("cannot read {}: {e}", p.display())))?;
        dump::parse(&text).map_err(|e| cli_err(format!("{}: {e}", p.display())))
    };
    let (va, vb) = (read(&args.a)?, read(&args.b)?);
    let maps = [va, vb].map(|v| PixelMap::new(&v.geometry, v.columns, v.rows, args.columns));
    if maps[0].pinhole != maps[1].pinhole {
        return Err(cli_err("the two views have different image sizes"));
    }
    let (w, h) = maps[0].pinhole;
    let view = |g: &XaGeometry, name| g.view_calibration(name, w, h);
    let calib = CalibrationFile {
        image_width: w as u32,
        image_height: h as u32,
        views: vec![
            view(&va.geometry, VIEW_NAMES[0]),
            view(&vb.geometry, VIEW_NAMES[1]),
        ],
    };
    calib.to_geometry().map_err(cli_err)?;
    let images = match (&args.image_a, &args.image_b) {
        (Some(a), Some(b)) => {
            let mut out = Vec::new();
            for (p, m) in [a, b].into_iter().zip(&maps) {
                let img = GrayImage::read(p)?;
                if (img.width, img.height) != m.stored {
                    return Err(cli_err(format!(
                        "{} is {}x{} but its header says {}x{}",
                        p.display(),
                        img.width,
                        img.height,
                        m.stored.0,
                        m.stored.1
                    )));
                }
                out.push(GrayImage {
                    width: w,
                    height: h,
                    bits: img.bits,
                    pixels: m.apply(&img.pixels),
                });
            }
            let [ia, ib]: [GrayImage; 2] = out.try_into().map_err(|_| cli_err("two images"))?;
            Some([ia, ib])
        }
        _ => None,
    };
    Ok((calib, images))
}

/// Runs `xa-calib`.
pub fn run(args: &Args) -> CliResult {
    for p in [&args.a, &args.b] {
        if let Err(e) = std::fs::metadata(p) {
            return Err(cli_err(format!("cannot read {}: {e}", p.display())));
        }
    }
    let (calib, images) = match (is_dicom(&args.a), is_dicom(&args.b)) {
        (true, true) => {
            let pair = load_pair(&args.a, &args.b, args.frame, args.columns)?;
            (pair.calibration, Some(pair.images))
        }
        (false, false) => from_dumps(args)?,
        _ => {
            return Err(cli_err(
                "give two DICOM files or two header dumps, not one of each (a DICOM file has \
                 `DICM` at byte 128)",
            ))
        }
    };
    calib.save(&args.out).map_err(cli_err)?;
    if let Some(dir) = &args.frames_out {
        let images = images.ok_or_else(|| {
            cli_err("--frames-out needs the pictures (--image-a, --image-b) with header dumps")
        })?;
        write_frames(dir, &images)?;
    }
    Ok(())
}

//! `vesselnav check-calib --calib CALIB.json [--image-size WxH]`: validates a calibration file and
//! prints a short summary of its biplane geometry.

use crate::error::{cli_err, CliResult};
use nalgebra::{Point2, Point3};
use std::fmt::Write as _;
use std::path::PathBuf;
use vesselnav_core::epipolar::{central_ray_angle, epipole_pixel, epipoles};
use vesselnav_core::geometry::{BiplaneGeometry, Camera};
use vesselnav_core::triangulate::triangulate_midpoint;
use vesselnav_drivers::calib::CalibrationFile;

/// Arguments of `check-calib`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Calibration file (JSON contract; views as K, R, t or as a 3x4 "P").
    #[arg(long)]
    pub calib: PathBuf,
    /// Also check that the calibration is for images of this size, e.g. `512x512`.
    #[arg(long, value_name = "WxH", value_parser = parse_size)]
    pub image_size: Option<(u32, u32)>,
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("expected WxH, got {s:?}"))?;
    let num = |v: &str| {
        v.trim()
            .parse::<u32>()
            .map_err(|e| format!("{v:?} in {s:?}: {e}"))
    };
    Ok((num(w)?, num(h)?))
}

/// Rounds to `1e-3`, printing `0.000` rather than `-0.000` for values that round to zero.
fn mm(v: f64) -> f64 {
    if v.abs() < 5e-4 {
        0.0
    } else {
        v
    }
}

fn point(p: &Point3<f64>) -> String {
    format!("({:.3}, {:.3}, {:.3}) mm", mm(p.x), mm(p.y), mm(p.z))
}

fn epipole(e: &nalgebra::Vector3<f64>) -> String {
    epipole_pixel(e).map_or("at infinity".into(), |p| {
        format!("({:.2}, {:.2}) px", p.x, p.y)
    })
}

/// The principal point of a camera: the pixel of its central ray.
fn principal_point(c: &Camera) -> Point2<f64> {
    Point2::new(c.k()[(0, 2)], c.k()[(1, 2)])
}

/// The summary printed by `check-calib` (one fact per line).
pub fn summary(g: &BiplaneGeometry) -> CliResult<String> {
    let mut s = String::new();
    let (sa, sb) = (g.a.source(), g.b.source());
    for (name, src) in [("A", &sa), ("B", &sb)] {
        writeln!(
            s,
            "source {name}: {}, {:.3} mm from the world origin",
            point(src),
            src.coords.norm()
        )
        .map_err(cli_err)?;
    }
    writeln!(
        s,
        "baseline (source A to source B): {:.3} mm",
        (sa - sb).norm()
    )
    .map_err(cli_err)?;
    writeln!(
        s,
        "angle between the central rays: {:.3} deg",
        central_ray_angle(&g.a, &g.b).to_degrees()
    )
    .map_err(cli_err)?;
    match triangulate_midpoint(&g.a, &g.b, &principal_point(&g.a), &principal_point(&g.b)) {
        Ok(iso) => {
            let da = g.a.ray_direction(&principal_point(&g.a));
            let on_a = sa + da * (iso.point - sa).dot(&da);
            writeln!(
                s,
                "isocentre (closest approach of the central rays): {}, rays {:.3} mm apart; \
                 source to isocentre: A {:.3} mm, B {:.3} mm",
                point(&iso.point),
                2.0 * (iso.point - on_a).norm(),
                (iso.point - sa).norm(),
                (iso.point - sb).norm()
            )
            .map_err(cli_err)?;
        }
        Err(e) => writeln!(s, "isocentre: none ({e})").map_err(cli_err)?,
    }
    let e = epipoles(&g.a, &g.b).map_err(|e| cli_err(format!("epipoles: {e}")))?;
    writeln!(s, "epipole in A (image of source B): {}", epipole(&e.in_a)).map_err(cli_err)?;
    writeln!(s, "epipole in B (image of source A): {}", epipole(&e.in_b)).map_err(cli_err)?;
    Ok(s)
}

/// Runs `check-calib`.
pub fn run(args: &Args) -> CliResult {
    let file = CalibrationFile::load(&args.calib).map_err(cli_err)?;
    if let Some((w, h)) = args.image_size {
        file.check_image_size(w, h)
            .map_err(|e| cli_err(e.in_file(&args.calib)))?;
    }
    let g = file
        .to_geometry()
        .map_err(|e| cli_err(e.in_file(&args.calib)))?;
    println!(
        "{}: valid, {}x{} images, views A and B",
        args.calib.display(),
        file.image_width,
        file.image_height
    );
    print!("{}", summary(&g)?);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_of_a_perpendicular_pair() {
        let k = [[1000.0, 0.0, 128.0], [0.0, 1000.0, 128.0], [0.0, 0.0, 1.0]];
        let a = Camera::new(
            k,
            [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            [0.0, 0.0, 700.0],
        )
        .unwrap();
        let b = Camera::new(
            k,
            [[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]],
            [0.0, 0.0, 650.0],
        )
        .unwrap();
        let s = summary(&BiplaneGeometry { a, b }).unwrap();
        assert!(
            s.contains("angle between the central rays: 90.000 deg"),
            "{s}"
        );
        assert!(
            s.contains("source A: (0.000, 0.000, -700.000) mm, 700.000 mm"),
            "{s}"
        );
        assert!(
            s.contains("(0.000, 0.000, 0.000) mm, rays 0.000 mm apart"),
            "{s}"
        );
        // Source B at (-650, 0, 0) is at depth 700 in A: u = 1000·(-650)/700 + 128.
        assert!(
            s.contains("epipole in A (image of source B): (-800.57, 128.00) px"),
            "{s}"
        );
    }

    #[test]
    fn image_size_argument() {
        assert_eq!(parse_size("512x256"), Ok((512, 256)));
        assert!(parse_size("512").is_err());
        assert!(parse_size("ax2").is_err());
    }
}

//! `vesselnav xcat-check [--data DIR] [--units mm|px] [--pair I,J [--write-calib OUT.json]]`:
//! triangulates the XCAT oracle's centerline from pairs of views and prints the 3D error per pair
//! (see [`crate::xcat`]).

use crate::error::{cli_err, CliResult};
use crate::xcat::{self, Oracle, PairErrors, Units, METHODS};
use std::path::PathBuf;
use vesselnav_core::geometry::BiplaneGeometry;
use vesselnav_drivers::calib::CalibrationFile;

/// Arguments of `xcat-check`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The oracle's `XCAT XRA projections` folder [default: its place below ../shared/data/real,
    /// or below $VESSELNAV_REAL_DATA when set].
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Image units: `mm` (detector millimetres, as in the files) or `px` (pixels of the
    /// 960×960, 0.184 mm detector, the calibration contract's unit).
    #[arg(long, default_value = "mm", value_parser = parse_units)]
    pub units: Units,
    /// Only this pair of frames (1–19), e.g. `1,5`.
    #[arg(long, value_name = "I,J", value_parser = parse_pair)]
    pub pair: Option<(usize, usize)>,
    /// Write the calibration file (pixels, 960×960) of `--pair`, view A = I, view B = J.
    #[arg(long, requires = "pair")]
    pub write_calib: Option<PathBuf>,
}

fn parse_units(s: &str) -> Result<Units, String> {
    match s {
        "mm" => Ok(Units::DetectorMm),
        "px" => Ok(Units::Pixels),
        _ => Err(format!("expected mm or px, got {s:?}")),
    }
}

fn parse_pair(s: &str) -> Result<(usize, usize), String> {
    let (a, b) = s
        .split_once(',')
        .ok_or_else(|| format!("expected I,J, got {s:?}"))?;
    let frame = |v: &str| match v.trim().parse::<usize>() {
        Ok(n) if (1..=xcat::VIEWS).contains(&n) => Ok(n),
        _ => Err(format!("{v:?}: frames are 1 to {}", xcat::VIEWS)),
    };
    let (a, b) = (frame(a)?, frame(b)?);
    if a == b {
        return Err("the two frames must differ".into());
    }
    Ok((a, b))
}

fn cell(e: &xcat::MethodErrors) -> String {
    if e.ok == 0 {
        format!(
            "{:>21}",
            e.first_failure.map_or("-".into(), |f| f.to_string())
        )
    } else {
        let failed = if e.ok < xcat::POINTS { "*" } else { " " };
        format!("{:>9.2e} / {:>9.2e}{failed}", e.mean_mm, e.max_mm)
    }
}

/// The table printed by `xcat-check`: one row per pair, then the worst pair per separation.
pub fn table(rows: &[PairErrors], units: Units) -> String {
    let unit = match units {
        Units::DetectorMm => "mm",
        Units::Pixels => "px",
    };
    let mut s = format!(
        "pair   angle  {:>22}  {:>22}  {:>22}  max reproj ({unit})\n",
        "DLT mean/max mm", "midpoint mean/max mm", "sim. triangles mean/max"
    );
    for r in rows {
        s.push_str(&format!(
            "{:>2}-{:<2} {:>6.1}  {}  {}  {}  {:.2e}\n",
            r.frames[0],
            r.frames[1],
            r.angle_deg,
            cell(&r.methods[0]),
            cell(&r.methods[1]),
            cell(&r.methods[2]),
            r.methods[0].max_reproj,
        ));
    }
    if rows.len() > 1 {
        s.push_str("\nby separation (worst pair; failures excluded):\nangle  pairs  DLT max mm  midpoint max mm  sim. triangles mean mm\n");
        let mut angles: Vec<i64> = rows.iter().map(|r| r.angle_deg.round() as i64).collect();
        angles.sort_unstable();
        angles.dedup();
        for ang in angles {
            let group: Vec<&PairErrors> = rows
                .iter()
                .filter(|r| r.angle_deg.round() as i64 == ang)
                .collect();
            let worst = |m: usize, f: fn(&xcat::MethodErrors) -> f64| {
                group
                    .iter()
                    .filter(|r| r.methods[m].ok > 0)
                    .map(|r| f(&r.methods[m]))
                    .fold(f64::NAN, f64::max)
            };
            s.push_str(&format!(
                "{:>5}  {:>5}  {:>10.2e}  {:>15.2e}  {:>22.2e}\n",
                ang,
                group.len(),
                worst(0, |e| e.max_mm),
                worst(1, |e| e.max_mm),
                worst(2, |e| e.mean_mm),
            ));
        }
        for (m, (_, name)) in METHODS.iter().enumerate() {
            let ok: Vec<&PairErrors> = rows.iter().filter(|r| r.methods[m].ok > 0).collect();
            let mean = ok.iter().map(|r| r.methods[m].mean_mm).sum::<f64>() / ok.len() as f64;
            let max = ok.iter().map(|r| r.methods[m].max_mm).fold(0.0, f64::max);
            let failed: Vec<String> = rows
                .iter()
                .filter(|r| r.methods[m].ok < xcat::POINTS)
                .map(|r| {
                    format!(
                        "{}-{} ({} failed: {})",
                        r.frames[0],
                        r.frames[1],
                        xcat::POINTS - r.methods[m].ok,
                        r.methods[m]
                            .first_failure
                            .map_or("?".into(), |f| f.to_string())
                    )
                })
                .collect();
            s.push_str(&format!(
                "{name}: {} pairs, mean of pair means {mean:.2e} mm, max {max:.2e} mm{}\n",
                ok.len(),
                if failed.is_empty() {
                    String::new()
                } else {
                    format!("; incomplete: {}", failed.join(", "))
                }
            ));
        }
    }
    s
}

/// Runs `xcat-check`.
pub fn run(args: &Args) -> CliResult {
    let dir = args
        .data
        .clone()
        .unwrap_or_else(|| xcat::default_dir(std::path::Path::new(".")));
    if !dir.is_dir() {
        return Err(cli_err(format!(
            "XCAT oracle not found at {} (give --data DIR or set {})",
            dir.display(),
            xcat::REAL_DATA_ENV
        )));
    }
    let oracle = Oracle::load(&dir).map_err(cli_err)?;
    let rows = match args.pair {
        Some((i, j)) => {
            vec![xcat::evaluate_pair(&oracle, i - 1, j - 1, args.units).map_err(cli_err)?]
        }
        None => xcat::evaluate_all(&oracle, args.units).map_err(cli_err)?,
    };
    println!(
        "XCAT oracle: {} views, {} points, image units {} ({})",
        oracle.views.len(),
        oracle.centerline.len(),
        match args.units {
            Units::DetectorMm => "detector mm",
            Units::Pixels => "pixels",
        },
        dir.display()
    );
    print!("{}", table(&rows, args.units));
    if let (Some(out), Some((i, j))) = (&args.write_calib, args.pair) {
        let (va, vb) = (&oracle.views[i - 1], &oracle.views[j - 1]);
        let geometry = BiplaneGeometry {
            a: va.camera(Units::Pixels).map_err(cli_err)?,
            b: vb.camera(Units::Pixels).map_err(cli_err)?,
        };
        let d = va
            .detector
            .ok_or_else(|| cli_err("no Params file: detector size unknown"))?;
        let mut file = CalibrationFile::from_geometry(d.size_px[0], d.size_px[1], &geometry);
        for (v, view) in file.views.iter_mut().zip([va, vb]) {
            if let Some(d) = view.detector {
                v.sid_mm = Some(d.sid_mm);
                v.sod_mm = Some(d.sod_mm);
                v.pixel_spacing_mm = Some(d.spacing_mm[0]);
            }
        }
        file.save(out).map_err(cli_err)?;
        println!("wrote {}", out.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arguments() {
        assert_eq!(parse_pair("1,19"), Ok((1, 19)));
        assert!(
            parse_pair("0,3").is_err() && parse_pair("3,3").is_err() && parse_pair("20,1").is_err()
        );
        assert_eq!(parse_units("px"), Ok(Units::Pixels));
        assert!(parse_units("cm").is_err());
    }
}

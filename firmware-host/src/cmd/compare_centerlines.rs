//! `vesselnav compare-centerlines`: the distance between a centerline and a reference given in
//! another frame (for example the authors' own reconstruction of a data set), after a rigid
//! alignment (trimmed ICP from many starts, see [`crate::align`]).

use crate::align::{icp, IcpParams};
use crate::centerline::{densify, distance_to_branches, percentile, Branch};
use crate::error::{cli_err, CliResult};
use crate::export;
use nalgebra::Vector3;
use std::path::PathBuf;

/// Reference points are taken this far apart along the reference for the alignment, mm.
pub const REFERENCE_STEP_MM: f64 = 0.5;

/// Arguments of `compare-centerlines`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Reference centerline (`.vtk` polydata or unstructured grid lines, `.csv`, `.vtp`,
    /// `.mrk.json`, `.ply`).
    #[arg(long)]
    pub reference: PathBuf,
    /// Centerline to compare (same formats).
    #[arg(long)]
    pub centerline: PathBuf,
    /// Compare in the files' own frames, without alignment.
    #[arg(long)]
    pub no_align: bool,
    /// Write the aligned centerline (the format by extension).
    #[arg(long, value_name = "FILE")]
    pub aligned_out: Option<PathBuf>,
    /// Write the figures as JSON.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
}

/// Distance statistics, millimetres.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Distances {
    /// Points measured.
    pub points: usize,
    /// Mean.
    pub mean_mm: f64,
    /// Median.
    pub median_mm: f64,
    /// Root mean square.
    pub rms_mm: f64,
    /// 95th percentile (nearest rank).
    pub p95_mm: f64,
    /// Largest.
    pub max_mm: f64,
}

impl Distances {
    /// Statistics of `d`.
    pub fn of(mut d: Vec<f64>) -> Self {
        if d.is_empty() {
            return Self::default();
        }
        d.sort_by(f64::total_cmp);
        let n = d.len() as f64;
        Self {
            points: d.len(),
            mean_mm: d.iter().sum::<f64>() / n,
            median_mm: percentile(&d, 0.5).unwrap_or(0.0),
            rms_mm: (d.iter().map(|x| x * x).sum::<f64>() / n).sqrt(),
            p95_mm: percentile(&d, 0.95).unwrap_or(0.0),
            max_mm: *d.last().unwrap_or(&0.0),
        }
    }
}

/// The comparison of one alignment.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Comparison {
    /// Centerline points to the reference polylines.
    pub to_reference: Distances,
    /// Reference points (every [`REFERENCE_STEP_MM`]) to the centerline polylines.
    pub from_reference: Distances,
    /// Trimmed RMS of the alignment, mm (0 without alignment).
    pub alignment_rms_mm: f64,
    /// The transform applied to the centerline: rows of `R`, then `t`.
    pub rotation: [[f64; 3]; 3],
    /// Translation, mm.
    pub translation: [f64; 3],
}

fn points(b: &[Branch]) -> Vec<Vector3<f64>> {
    b.iter()
        .flat_map(|b| &b.points)
        .map(|p| Vector3::new(p[0], p[1], p[2]))
        .collect()
}

fn transformed(b: &[Branch], f: impl Fn(&Vector3<f64>) -> Vector3<f64>) -> Vec<Branch> {
    b.iter()
        .map(|br| Branch {
            points: br
                .points
                .iter()
                .map(|p| {
                    let q = f(&Vector3::new(p[0], p[1], p[2]));
                    [q.x, q.y, q.z]
                })
                .collect(),
            radii: br.radii.clone(),
        })
        .collect()
}

/// Compares `centerline` with `reference`: aligned (`reflect` mirrors the centerline first) or
/// as they are (`align = false`). Returns the comparison and the moved centerline.
pub fn compare(
    reference: &[Branch],
    centerline: &[Branch],
    align: bool,
    reflect: bool,
) -> CliResult<(Comparison, Vec<Branch>)> {
    let dense_ref = densify(reference, REFERENCE_STEP_MM);
    let (moved, rms, r, t) = if align {
        let a = icp(
            &points(centerline),
            &points(&dense_ref),
            reflect,
            &IcpParams::default(),
        )
        .ok_or_else(|| cli_err("both centerlines need at least three points"))?;
        let tf = a.transform;
        (
            transformed(centerline, |p| tf.apply(p)),
            a.trimmed_rms_mm,
            tf.r,
            tf.t,
        )
    } else {
        (
            centerline.to_vec(),
            0.0,
            nalgebra::Matrix3::identity(),
            Vector3::zeros(),
        )
    };
    let to_reference = Distances::of(
        moved
            .iter()
            .flat_map(|b| &b.points)
            .map(|p| distance_to_branches(p, reference))
            .collect(),
    );
    let from_reference = Distances::of(
        dense_ref
            .iter()
            .flat_map(|b| &b.points)
            .map(|p| distance_to_branches(p, &moved))
            .collect(),
    );
    Ok((
        Comparison {
            to_reference,
            from_reference,
            alignment_rms_mm: rms,
            rotation: core::array::from_fn(|i| core::array::from_fn(|j| r[(i, j)])),
            translation: [t.x, t.y, t.z],
        },
        moved,
    ))
}

fn line(name: &str, d: &Distances) -> String {
    format!(
        "{name}: {} points, mean {:.2} mm, median {:.2}, RMS {:.2}, p95 {:.2}, max {:.2}",
        d.points, d.mean_mm, d.median_mm, d.rms_mm, d.p95_mm, d.max_mm
    )
}

/// Runs `compare-centerlines`: prints the proper rigid alignment's figures and, for reference,
/// those of the best alignment with a mirror (a mirrored reconstruction fits that one better).
pub fn run(args: &Args) -> CliResult {
    let reference = export::read(&args.reference)?;
    let centerline = export::read(&args.centerline)?;
    if reference.is_empty() || centerline.is_empty() {
        return Err(cli_err("a centerline file holds no branch"));
    }
    let (c, moved) = compare(&reference, &centerline, !args.no_align, false)?;
    println!("{}", line("centerline to reference", &c.to_reference));
    println!("{}", line("reference to centerline", &c.from_reference));
    let mut json = serde_json::json!({ "rigid": c });
    if !args.no_align {
        let (m, _) = compare(&reference, &centerline, true, true)?;
        println!(
            "alignment trimmed RMS {:.2} mm; with a mirror {:.2} mm (centerline to reference mean {:.2} mm)",
            c.alignment_rms_mm, m.alignment_rms_mm, m.to_reference.mean_mm
        );
        json["mirrored"] = serde_json::to_value(&m).map_err(cli_err)?;
    }
    if let Some(p) = &args.aligned_out {
        export::write(p, &moved)?;
    }
    if let Some(p) = &args.json {
        let text = serde_json::to_string_pretty(&json).map_err(cli_err)?;
        std::fs::write(p, text)
            .map_err(|e| cli_err(format!("cannot write {}: {e}", p.display())))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tree() -> Vec<Branch> {
        let a: Vec<[f64; 3]> = (0..60)
            .map(|i| {
                let s = i as f64 * 0.1;
                [30.0 * s.cos(), 20.0 * s.sin(), 3.0 * s * s]
            })
            .collect();
        let b: Vec<[f64; 3]> = (0..25)
            .map(|i| [20.0 + i as f64, 10.0, -2.0 + 0.3 * i as f64])
            .collect();
        vec![
            Branch {
                points: a,
                radii: vec![],
            },
            Branch {
                points: b,
                radii: vec![],
            },
        ]
    }

    #[test]
    fn a_moved_copy_aligns_to_zero_distance() {
        let reference = tree();
        let r = nalgebra::Rotation3::from_euler_angles(1.0, -0.4, 2.6);
        let t = Vector3::new(40.0, 90.0, -580.0);
        let moved = transformed(&reference, |p| r * p + t);
        let (c, back) = compare(&reference, &moved, true, false).unwrap();
        // The reference is sampled every 0.5 mm for the alignment: sub-millimetre, not exact.
        assert!(c.to_reference.mean_mm < 0.5, "{:?}", c.to_reference);
        assert!(c.from_reference.p95_mm < 1.5, "{:?}", c.from_reference);
        assert_eq!(back.len(), 2);
        // Without alignment the distance is the displacement.
        let (raw, _) = compare(&reference, &moved, false, false).unwrap();
        assert!(raw.to_reference.mean_mm > 100.0);
        // A mirrored copy aligns only with the mirror allowed.
        let mirrored = transformed(&moved, |p| Vector3::new(-p.x, p.y, p.z));
        let (m, _) = compare(&reference, &mirrored, true, false).unwrap();
        let (mm, _) = compare(&reference, &mirrored, true, true).unwrap();
        assert!(
            m.alignment_rms_mm > 2.0 * mm.alignment_rms_mm,
            "{} vs {}",
            m.alignment_rms_mm,
            mm.alignment_rms_mm
        );
    }
}

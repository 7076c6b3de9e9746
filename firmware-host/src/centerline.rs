//! 3D centerlines on the host: the contract CSV (`branch,index,x_mm,y_mm,z_mm`), the simulator's
//! ground truth (`..., radius_mm`) and the accuracy measures of `eval-recon`.

use crate::error::{cli_err, CliResult};
use std::fmt::Write as _;
use std::path::Path;

/// One 3D polyline (a branch), points in millimetres, ordered along the vessel.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Branch {
    /// Points `[x, y, z]` in millimetres.
    pub points: Vec<[f64; 3]>,
    /// Radius per point in millimetres, where known (ground truth).
    pub radii: Vec<f64>,
}

/// Reads a centerline CSV (contract header `branch,index,x_mm,y_mm,z_mm`, optionally `radius_mm`).
/// Rows are grouped by branch id in order of first appearance and sorted by `index`.
pub fn read_csv(path: &Path) -> CliResult<Vec<Branch>> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| cli_err(format!("cannot read {}: {e}", path.display())))?;
    parse_csv(&text).map_err(|e| cli_err(format!("{}: {e}", path.display())))
}

/// Parses centerline CSV text; see [`read_csv`].
pub fn parse_csv(text: &str) -> Result<Vec<Branch>, String> {
    let mut lines = text.lines();
    let header = lines.next().ok_or("empty file")?;
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    let find = |name: &str| cols.iter().position(|c| *c == name);
    let (bi, ii, xi, yi, zi) = match (
        find("branch"),
        find("index"),
        find("x_mm"),
        find("y_mm"),
        find("z_mm"),
    ) {
        (Some(b), Some(i), Some(x), Some(y), Some(z)) => (b, i, x, y, z),
        _ => {
            return Err(format!(
                "header must contain branch,index,x_mm,y_mm,z_mm, got `{header}`"
            ))
        }
    };
    let ri = find("radius_mm");
    let mut ids: Vec<i64> = Vec::new();
    let mut rows: Vec<Vec<(i64, [f64; 3], f64)>> = Vec::new();
    for (n, line) in lines.enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        let get = |i: usize| -> Result<f64, String> {
            let s = f
                .get(i)
                .ok_or_else(|| format!("line {}: missing column", n + 2))?;
            let v: f64 = s
                .parse()
                .map_err(|_| format!("line {}: `{s}` is not a number", n + 2))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(format!("line {}: non-finite value", n + 2))
            }
        };
        let b = get(bi)? as i64;
        let idx = get(ii)? as i64;
        let p = [get(xi)?, get(yi)?, get(zi)?];
        let r = match ri {
            Some(ri) => get(ri)?,
            None => f64::NAN,
        };
        let slot = match ids.iter().position(|&x| x == b) {
            Some(s) => s,
            None => {
                ids.push(b);
                rows.push(Vec::new());
                ids.len() - 1
            }
        };
        rows[slot].push((idx, p, r));
    }
    Ok(rows
        .into_iter()
        .map(|mut r| {
            r.sort_by_key(|x| x.0);
            Branch {
                points: r.iter().map(|x| x.1).collect(),
                radii: if ri.is_some() {
                    r.iter().map(|x| x.2).collect()
                } else {
                    Vec::new()
                },
            }
        })
        .collect())
}

/// Formats branches as the contract CSV.
pub fn to_csv(branches: &[Branch]) -> String {
    let mut s = String::from("branch,index,x_mm,y_mm,z_mm\n");
    for (b, br) in branches.iter().enumerate() {
        for (i, p) in br.points.iter().enumerate() {
            let _ = writeln!(s, "{b},{i},{:.4},{:.4},{:.4}", p[0], p[1], p[2]);
        }
    }
    s
}

fn sub(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Distance from `p` to the segment `a`–`b`.
pub fn point_segment_distance(p: &[f64; 3], a: &[f64; 3], b: &[f64; 3]) -> f64 {
    let ab = sub(b, a);
    let ap = sub(p, a);
    let len2 = dot(&ab, &ab);
    let t = if len2 > 0.0 {
        (dot(&ap, &ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let q = [a[0] + t * ab[0], a[1] + t * ab[1], a[2] + t * ab[2]];
    let d = sub(p, &q);
    dot(&d, &d).sqrt()
}

/// Distance from `p` to the nearest segment (or lone point) of any branch; infinite if empty.
pub fn distance_to_branches(p: &[f64; 3], branches: &[Branch]) -> f64 {
    let mut best = f64::INFINITY;
    for br in branches {
        match br.points.len() {
            0 => {}
            1 => best = best.min(point_segment_distance(p, &br.points[0], &br.points[0])),
            _ => {
                for w in br.points.windows(2) {
                    best = best.min(point_segment_distance(p, &w[0], &w[1]));
                }
            }
        }
    }
    best
}

/// Resamples each branch so consecutive points are at most `step_mm` apart (linear interpolation).
pub fn densify(branches: &[Branch], step_mm: f64) -> Vec<Branch> {
    branches
        .iter()
        .map(|br| {
            let mut out = Vec::new();
            for w in br.points.windows(2) {
                let d = sub(&w[1], &w[0]);
                let len = dot(&d, &d).sqrt();
                let n = ((len / step_mm).ceil() as usize).max(1);
                for k in 0..n {
                    let t = k as f64 / n as f64;
                    out.push([w[0][0] + t * d[0], w[0][1] + t * d[1], w[0][2] + t * d[2]]);
                }
            }
            if let Some(last) = br.points.last() {
                out.push(*last);
            }
            Branch {
                points: out,
                radii: Vec::new(),
            }
        })
        .collect()
}

/// Accuracy of a reconstruction against a true centerline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Accuracy {
    /// Mean distance of reconstructed points to the true centerline, mm.
    pub mean_mm: f64,
    /// 95th percentile of that distance, mm.
    pub p95_mm: f64,
    /// Share of the (visible) true centerline within `tolerance_mm` of the reconstruction.
    pub coverage: f64,
    /// Number of reconstructed points.
    pub points: usize,
}

/// Compares `recon` with `truth`. `truth_visible` (same shape as `truth`'s points, or empty for all)
/// marks the true points that count for coverage (those visible in both views).
pub fn accuracy(
    recon: &[Branch],
    truth: &[Branch],
    truth_visible: &[Vec<bool>],
    tolerance_mm: f64,
) -> Accuracy {
    accuracy_with_distances(
        &distances(recon, truth),
        recon,
        truth,
        truth_visible,
        tolerance_mm,
    )
}

/// Distance of every reconstructed point (branches in order) to the true centerline, mm.
pub fn distances(recon: &[Branch], truth: &[Branch]) -> Vec<f64> {
    recon
        .iter()
        .flat_map(|b| b.points.iter())
        .map(|p| distance_to_branches(p, truth))
        .collect()
}

/// Nearest-rank percentile `q` in `[0, 1]` of ascending `sorted` values (`None` when empty).
pub fn percentile(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let i = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len()) - 1;
    Some(sorted[i])
}

/// [`accuracy`] from the [`distances`] of `recon` to `truth`, already computed.
pub fn accuracy_with_distances(
    distances: &[f64],
    recon: &[Branch],
    truth: &[Branch],
    truth_visible: &[Vec<bool>],
    tolerance_mm: f64,
) -> Accuracy {
    let mut d = distances.to_vec();
    let points = d.len();
    d.sort_by(f64::total_cmp);
    let mean_mm = if d.is_empty() {
        f64::NAN
    } else {
        d.iter().sum::<f64>() / d.len() as f64
    };
    let p95_mm = percentile(&d, 0.95).unwrap_or(f64::NAN);
    let dense = densify(recon, 0.25);
    let (mut seen, mut covered) = (0usize, 0usize);
    for (bi, br) in truth.iter().enumerate() {
        for (pi, p) in br.points.iter().enumerate() {
            let vis = truth_visible
                .get(bi)
                .and_then(|v| v.get(pi))
                .copied()
                .unwrap_or(true);
            if !vis {
                continue;
            }
            seen += 1;
            if distance_to_branches(p, &dense) <= tolerance_mm {
                covered += 1;
            }
        }
    }
    let coverage = if seen == 0 {
        0.0
    } else {
        covered as f64 / seen as f64
    };
    Accuracy {
        mean_mm,
        p95_mm,
        coverage,
        points,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_round_trip_and_grouping() {
        let text =
            "branch,index,x_mm,y_mm,z_mm,radius_mm\n1,1,1,0,0,0.5\n1,0,0,0,0,0.5\n0,0,5,5,5,1\n";
        let b = parse_csv(text).unwrap();
        assert_eq!(b.len(), 2);
        assert_eq!(b[0].points, vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]);
        assert_eq!(b[0].radii, vec![0.5, 0.5]);
        let again = parse_csv(&to_csv(&b)).unwrap();
        assert_eq!(again[1].points, b[1].points);
        assert!(parse_csv("a,b\n").is_err());
        assert!(parse_csv("branch,index,x_mm,y_mm,z_mm\n0,0,nan,0,0\n").is_err());
    }

    #[test]
    fn nearest_rank_percentiles() {
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(percentile(&v, 0.5), Some(2.0));
        assert_eq!(percentile(&v, 0.95), Some(4.0));
        assert_eq!(percentile(&v, 0.0), Some(1.0));
        assert_eq!(percentile(&[], 0.5), None);
    }

    #[test]
    fn accuracy_of_offset_line() {
        let truth = vec![Branch {
            points: vec![[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]],
            radii: vec![],
        }];
        let recon = vec![Branch {
            points: (0..=10).map(|i| [i as f64 * 0.5, 0.2, 0.0]).collect(),
            radii: vec![],
        }];
        let truth_dense = densify(&truth, 0.1);
        let a = accuracy(&recon, &truth_dense, &[], 1.0);
        assert!((a.mean_mm - 0.2).abs() < 1e-9);
        assert!((a.p95_mm - 0.2).abs() < 1e-9);
        // Reconstruction spans x in [0, 5]: about half of the true line is covered.
        assert!((a.coverage - 0.6).abs() < 0.06, "coverage {}", a.coverage);
    }
}

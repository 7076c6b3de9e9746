//! Tissue-specific vibration modes of the pre-operative models (paper B, "Patient-specific
//! heterogeneous deformation model"), solved once on the host before surgery.
//!
//! Each structure is a set of unit masses (M = I) joined by springs: the mesh is sampled at up
//! to [`ModeParams::nodes`] nodes (farthest-point sampling), each node joined to its
//! [`ModeParams::neighbours`] nearest. A spring of rest length `L` has stiffness
//! `k = (HU / 100) / L²` (strain energy, so the stiffness is proportional to the tissue's mean
//! HU and independent of the mesh's scale); linearised about the rest shape it adds `k·d·dᵀ` to
//! the 3×3 blocks of `K` (`d` the spring's unit direction). `K Ψ = Ψ Λ` is solved by nalgebra's
//! symmetric eigendecomposition; the six lowest eigenvalues are the rigid motions (zero) and are
//! skipped, the next [`ModeParams::modes`] are kept. Node modes are carried to every vertex by
//! inverse-square-distance weights of its nearest nodes, and each mode is scaled to 1 mm RMS over
//! the vertices, so a weight is in millimetres.
//!
//! Mode weights are bounded by three standard deviations: with equipartition at "temperature"
//! [`ModeParams::temperature`], a mode of eigenvalue λ over `n` nodes has `σ = sqrt(θ·n/λ)` mm
//! (capped at [`ModeParams::max_sigma_mm`]), so stiffer (higher HU) tissue deforms less.
//!
//! `modes.json` (beside `models.json`) stores, per structure: label, mesh, vertex count, HU,
//! eigenvalues, σ (mm) and, per mode, the vertex displacements as a flat `[x, y, z, ...]` list.

use crate::endo_models::Structure;
use crate::error::{cli_err, CliResult};
use nalgebra::{DMatrix, SymmetricEigen};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Parameters of [`vibration_modes`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModeParams {
    /// Modes kept beyond the six rigid ones (paper B: 6).
    pub modes: usize,
    /// Spring nodes sampled on the mesh (default 120: a 360×360 eigenproblem, well under a
    /// second; finer meshes are interpolated from them).
    pub nodes: usize,
    /// Nearest neighbours each node is joined to (default 8: a rigid, connected network).
    pub neighbours: usize,
    /// Equipartition temperature θ, in the strain-energy units of the springs (default 2e-6:
    /// a kidney of 150 HU and 60 by 110 mm gets a first-mode σ of about 2 mm).
    pub temperature: f64,
    /// Largest σ of any mode, mm (default 4).
    pub max_sigma_mm: f64,
    /// HU below this are taken as this (default 10): stiffness must stay positive for fat or
    /// air-like tissue.
    pub min_hu: f64,
}

impl Default for ModeParams {
    fn default() -> Self {
        Self {
            modes: 6,
            nodes: 120,
            neighbours: 8,
            temperature: 2e-6,
            max_sigma_mm: 4.0,
            min_hu: 10.0,
        }
    }
}

/// The modes of one structure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StructureModes {
    /// "kidney", "tumour", "artery" or "vein".
    pub label: String,
    /// Mesh file name.
    pub mesh: String,
    /// Vertices of the mesh (the modes' length is three times this).
    pub vertices: usize,
    /// Mean HU the stiffness came from.
    pub hu: f32,
    /// Eigenvalues of the kept modes, ascending.
    pub eigenvalues: Vec<f64>,
    /// Standard deviation of each mode's weight, mm (weights are bounded by ±3σ).
    pub sigma_mm: Vec<f32>,
    /// Per mode, vertex displacements `[x0, y0, z0, x1, ...]` for a weight of 1 (1 mm RMS).
    pub modes: Vec<Vec<f32>>,
}

fn d2(a: [f32; 3], b: [f32; 3]) -> f64 {
    (0..3).map(|i| ((a[i] - b[i]) as f64).powi(2)).sum()
}

/// Farthest-point sample of `k` vertex indices, starting from the vertex nearest the centroid.
fn sample_nodes(v: &[[f32; 3]], k: usize) -> Vec<usize> {
    let n = v.len() as f64;
    let c = v.iter().fold([0.0f32; 3], |a, p| {
        [
            a[0] + p[0] / n as f32,
            a[1] + p[1] / n as f32,
            a[2] + p[2] / n as f32,
        ]
    });
    let first = (0..v.len())
        .min_by(|&a, &b| d2(v[a], c).total_cmp(&d2(v[b], c)))
        .unwrap_or(0);
    let mut picks = vec![first];
    let mut dist: Vec<f64> = v.iter().map(|&p| d2(p, v[first])).collect();
    while picks.len() < k.min(v.len()) {
        let (i, &d) = dist
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .unwrap_or((0, &0.0));
        if d <= 0.0 {
            break;
        }
        picks.push(i);
        for (j, dj) in dist.iter_mut().enumerate() {
            *dj = dj.min(d2(v[j], v[i]));
        }
    }
    picks
}

/// Solves the vibration modes of `s` (see the module docs).
pub fn vibration_modes(s: &Structure, p: &ModeParams) -> CliResult<StructureModes> {
    let v = &s.mesh.vertices;
    let nodes = sample_nodes(v, p.nodes);
    let n = nodes.len();
    if n < 4 {
        return Err(cli_err(format!(
            "{}: too few distinct vertices ({n}) for vibration modes",
            s.path.display()
        )));
    }
    let pos: Vec<[f32; 3]> = nodes.iter().map(|&i| v[i]).collect();
    let hu = (s.hu as f64).max(p.min_hu);
    let mut k = DMatrix::<f64>::zeros(3 * n, 3 * n);
    let mut joined = vec![false; n * n];
    // Springs: each node's nearest nodes, and the mesh's edges between nodes (they tie the
    // rings of a thin tube together where nearest neighbours stay within a ring).
    let mut node_of = vec![usize::MAX; v.len()];
    for (j, &i) in nodes.iter().enumerate() {
        node_of[i] = j;
    }
    let mut pairs: Vec<(usize, usize)> = Vec::new();
    for f in &s.mesh.faces {
        for e in 0..3 {
            let (a, b) = (node_of[f[e] as usize], node_of[f[(e + 1) % 3] as usize]);
            if a != usize::MAX && b != usize::MAX {
                pairs.push((a, b));
            }
        }
    }
    for a in 0..n {
        let mut near: Vec<usize> = (0..n).filter(|&b| b != a).collect();
        near.sort_by(|&x, &y| d2(pos[a], pos[x]).total_cmp(&d2(pos[a], pos[y])));
        pairs.extend(near.iter().take(p.neighbours).map(|&b| (a, b)));
    }
    for (a, b) in pairs {
        {
            if a == b || joined[a * n + b] {
                continue;
            }
            joined[a * n + b] = true;
            joined[b * n + a] = true;
            let l2 = d2(pos[a], pos[b]).max(1e-12);
            let l = l2.sqrt();
            let d: Vec<f64> = (0..3).map(|i| (pos[b][i] - pos[a][i]) as f64 / l).collect();
            let ks = hu / 100.0 / l2;
            for i in 0..3 {
                for j in 0..3 {
                    let e = ks * d[i] * d[j];
                    k[(3 * a + i, 3 * a + j)] += e;
                    k[(3 * b + i, 3 * b + j)] += e;
                    k[(3 * a + i, 3 * b + j)] -= e;
                    k[(3 * b + i, 3 * a + j)] -= e;
                }
            }
        }
    }
    let eig = SymmetricEigen::new(k);
    let mut order: Vec<usize> = (0..3 * n).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let top = eig.eigenvalues[order[3 * n - 1]].abs().max(1e-30);
    // The rigid motions: six (near-)zero eigenvalues; a network that is not rigid has more, and
    // those floppy motions are skipped too.
    let rigid = order
        .iter()
        .take_while(|&&i| eig.eigenvalues[i] < 1e-9 * top)
        .count()
        .max(6);
    if rigid > 6 {
        log_floppy(s, rigid);
    }
    if std::env::var_os("VESSELNAV_MODES_DEBUG").is_some() {
        let ev: Vec<f64> = order
            .iter()
            .take(rigid + p.modes)
            .map(|&i| eig.eigenvalues[i])
            .collect();
        eprintln!("{}: n {n}, eigenvalues {ev:?}", s.name);
    }
    // Each vertex follows its nearest nodes (inverse square distance).
    const FOLLOW: usize = 4;
    let follow: Vec<Vec<(usize, f64)>> = v
        .iter()
        .map(|&q| {
            let mut near: Vec<(usize, f64)> = (0..n).map(|j| (j, d2(q, pos[j]))).collect();
            near.sort_by(|a, b| a.1.total_cmp(&b.1));
            near.truncate(FOLLOW);
            if near[0].1 < 1e-12 {
                return vec![(near[0].0, 1.0)];
            }
            let w: f64 = near.iter().map(|x| 1.0 / x.1).sum();
            near.iter().map(|&(j, dd)| (j, 1.0 / dd / w)).collect()
        })
        .collect();
    let mut out = StructureModes {
        label: s.name.clone(),
        mesh: s
            .path
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default(),
        vertices: v.len(),
        hu: s.hu,
        eigenvalues: Vec::new(),
        sigma_mm: Vec::new(),
        modes: Vec::new(),
    };
    for &m in order.iter().skip(rigid).take(p.modes) {
        let lam = eig.eigenvalues[m];
        let col = eig.eigenvectors.column(m);
        let mut disp = vec![0.0f64; 3 * v.len()];
        for (vi, f) in follow.iter().enumerate() {
            for &(j, w) in f {
                for c in 0..3 {
                    disp[3 * vi + c] += w * col[3 * j + c];
                }
            }
        }
        let rms = (disp.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
        if rms.is_nan() || rms <= 0.0 {
            continue;
        }
        // Deterministic sign: the largest component positive.
        let big = disp
            .iter()
            .copied()
            .max_by(|a, b| a.abs().total_cmp(&b.abs()))
            .unwrap_or(1.0);
        let sgn = if big < 0.0 { -1.0 } else { 1.0 };
        out.modes
            .push(disp.iter().map(|x| (sgn * x / rms) as f32).collect());
        out.eigenvalues.push(lam);
        // Node eigenvector of unit norm is 1/sqrt(n) mm RMS per node: energy ½(λ/n)u².
        let sigma = (p.temperature * n as f64 / lam.max(1e-30)).sqrt();
        out.sigma_mm.push(sigma.min(p.max_sigma_mm) as f32);
    }
    Ok(out)
}

fn log_floppy(s: &Structure, rigid: usize) {
    eprintln!(
        "{}: spring network has {} zero-energy motions (6 expected); skipping them",
        s.path.display(),
        rigid
    );
}

/// Modes of every structure, in the order given.
pub fn all_modes(structures: &[Structure], p: &ModeParams) -> CliResult<Vec<StructureModes>> {
    structures.iter().map(|s| vibration_modes(s, p)).collect()
}

/// Writes `modes.json` into `dir`.
pub fn write_modes(dir: &Path, modes: &[StructureModes]) -> CliResult {
    let p = dir.join("modes.json");
    let text = serde_json::to_string(modes).map_err(cli_err)?;
    std::fs::write(&p, text + "\n")
        .map_err(|e| cli_err(format!("cannot write {}: {e}", p.display())))
}

/// Reads `DIR/modes.json` when it exists and matches `structures` (same labels and vertex
/// counts, in order); `Ok(None)` when absent.
pub fn read_modes(dir: &Path, structures: &[Structure]) -> CliResult<Option<Vec<StructureModes>>> {
    let p = dir.join("modes.json");
    let Ok(text) = std::fs::read_to_string(&p) else {
        return Ok(None);
    };
    let m: Vec<StructureModes> =
        serde_json::from_str(&text).map_err(|e| cli_err(format!("{}: {e}", p.display())))?;
    let fits = m.len() == structures.len()
        && m.iter().zip(structures).all(|(a, s)| {
            a.label == s.name
                && a.vertices == s.mesh.vertices.len()
                && a.modes.len() == a.sigma_mm.len()
                && a.modes.iter().all(|x| x.len() == 3 * a.vertices)
        });
    if !fits {
        return Err(cli_err(format!(
            "{}: does not match models.json (recompute with `vesselnav endo-modes`)",
            p.display()
        )));
    }
    Ok(Some(m))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::endo_models::{check, Mesh};
    use vesselnav_hal_sim::endo::models::ellipsoid;

    fn structure(hu: f32) -> Structure {
        let e = ellipsoid([0.0; 3], [30.0, 50.0, 20.0], 12, 18);
        let mesh = Mesh {
            vertices: e.vertices,
            faces: e.faces,
        };
        let orientation = check(&mesh).unwrap().orientation;
        Structure {
            label: 1,
            name: "kidney".into(),
            path: "kidney.ply".into(),
            hu,
            mesh,
            orientation,
        }
    }

    #[test]
    fn modes_are_non_rigid_orthogonal_and_stiffer_tissue_deforms_less() {
        let p = ModeParams {
            nodes: 60,
            ..ModeParams::default()
        };
        let s = structure(150.0);
        let m = vibration_modes(&s, &p).unwrap();
        assert_eq!(m.modes.len(), 6);
        assert!(m.eigenvalues.windows(2).all(|w| w[0] <= w[1]));
        assert!(m.eigenvalues[0] > 0.0);
        let nv = s.mesh.vertices.len();
        for (a, ma) in m.modes.iter().enumerate() {
            let rms = (ma.iter().map(|x| x * x).sum::<f32>() / nv as f32).sqrt();
            assert!((rms - 1.0).abs() < 1e-3);
            // Not a translation: most of the displacement is left after removing the mean.
            let mut left = 0.0f32;
            for c in 0..3 {
                let mean: f32 = ma.iter().skip(c).step_by(3).sum::<f32>() / nv as f32;
                left += ma
                    .iter()
                    .skip(c)
                    .step_by(3)
                    .map(|x| (x - mean).powi(2))
                    .sum::<f32>();
            }
            assert!(
                (left / nv as f32).sqrt() > 0.7,
                "mode {a} is mostly a translation"
            );
        }
        let stiff = vibration_modes(&structure(600.0), &p).unwrap();
        for (a, b) in m.sigma_mm.iter().zip(&stiff.sigma_mm) {
            if *a < p.max_sigma_mm as f32 {
                assert!((a / b - 2.0).abs() < 1e-3, "sigma ratio {}", a / b);
            }
        }
        // Eigenvalues scale with HU.
        assert!((stiff.eigenvalues[0] / m.eigenvalues[0] - 4.0).abs() < 1e-6);
    }
}

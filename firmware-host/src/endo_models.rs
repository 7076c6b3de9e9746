//! Pre-operative models of an endoscopic scene (DESIGN.md, "Endoscopic scene folder"): surface
//! meshes of kidney, tumour, artery and vein read from PLY (`ply-rs-bw`), STL (`stl_io`) or OBJ
//! (`tobj`), in millimetres in the CT frame, and `models.json` with each structure's mean
//! Hounsfield units, given directly (`"hu"`) or as a CT value with the CT's rescale slope and
//! intercept (`"ct_value"`, `"rescale_slope"`, `"rescale_intercept"`: HU = value × slope +
//! intercept).
//!
//! Meshes are checked before use: an empty mesh, a face with an index out of range or repeated,
//! a coordinate that is not finite, or an edge shared by more than two faces (non-manifold) is a
//! clear error naming the file. Open boundaries are allowed (vessel models are open tubes).

use crate::error::{cli_err, CliResult};
use serde::Deserialize;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// A triangle mesh, millimetres.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    /// Vertices.
    pub vertices: Vec<[f32; 3]>,
    /// Triangles (vertex indices).
    pub faces: Vec<[u32; 3]>,
}

/// The label value of a structure name (DESIGN.md): kidney 1, tumour 2, artery 3, vein 4.
pub fn label_of(name: &str) -> Option<u8> {
    match name {
        "kidney" => Some(1),
        "tumour" | "tumor" => Some(2),
        "artery" => Some(3),
        "vein" => Some(4),
        _ => None,
    }
}

/// One structure of `models.json`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct ModelEntry {
    /// "kidney", "tumour", "artery" or "vein".
    pub label: String,
    /// Mesh file, relative to the models folder.
    pub mesh: String,
    /// Mean Hounsfield units of the structure.
    #[serde(default)]
    pub hu: Option<f32>,
    /// Mean CT value (stored pixel value), used with the rescale slope and intercept.
    #[serde(default)]
    pub ct_value: Option<f32>,
    /// The CT's rescale slope (DICOM 0028,1053).
    #[serde(default)]
    pub rescale_slope: Option<f32>,
    /// The CT's rescale intercept (DICOM 0028,1052).
    #[serde(default)]
    pub rescale_intercept: Option<f32>,
}

impl ModelEntry {
    /// The structure's mean HU: `hu`, or `ct_value × rescale_slope + rescale_intercept`.
    pub fn hounsfield(&self) -> CliResult<f32> {
        let hu = match (
            self.hu,
            self.ct_value,
            self.rescale_slope,
            self.rescale_intercept,
        ) {
            (Some(h), _, _, _) => h,
            (None, Some(v), Some(s), Some(i)) => v * s + i,
            _ => {
                return Err(cli_err(format!(
                    "model {:?}: give \"hu\", or \"ct_value\" with \"rescale_slope\" and \
                     \"rescale_intercept\"",
                    self.label
                )))
            }
        };
        if !hu.is_finite() {
            return Err(cli_err(format!(
                "model {:?}: Hounsfield units not finite",
                self.label
            )));
        }
        Ok(hu)
    }
}

/// A structure read and checked: its label, name, mean HU and mesh.
#[derive(Debug, Clone, PartialEq)]
pub struct Structure {
    /// Label value (1 kidney, 2 tumour, 3 artery, 4 vein).
    pub label: u8,
    /// Its name in `models.json`.
    pub name: String,
    /// Mesh file.
    pub path: PathBuf,
    /// Mean Hounsfield units.
    pub hu: f32,
    /// The mesh.
    pub mesh: Mesh,
    /// Its orientation ([`MeshStats::orientation`]).
    pub orientation: i8,
}

/// Reads `DIR/models.json` and every mesh it names; refuses unknown or repeated labels, a missing
/// kidney, and meshes that [`check`] refuses.
pub fn read_models(dir: &Path) -> CliResult<Vec<Structure>> {
    let jp = dir.join("models.json");
    let text = std::fs::read_to_string(&jp)
        .map_err(|e| cli_err(format!("cannot read {}: {e}", jp.display())))?;
    let entries: Vec<ModelEntry> =
        serde_json::from_str(&text).map_err(|e| cli_err(format!("{}: {e}", jp.display())))?;
    let mut out: Vec<Structure> = Vec::new();
    for e in &entries {
        let label = label_of(&e.label).ok_or_else(|| {
            cli_err(format!(
                "{}: unknown model label {:?} (kidney, tumour, artery or vein)",
                jp.display(),
                e.label
            ))
        })?;
        if out.iter().any(|s| s.label == label) {
            return Err(cli_err(format!(
                "{}: model {:?} given twice",
                jp.display(),
                e.label
            )));
        }
        let path = dir.join(&e.mesh);
        let mesh = read_mesh(&path)?;
        let stats = check(&mesh).map_err(|m| cli_err(format!("{}: {m}", path.display())))?;
        out.push(Structure {
            label,
            name: e.label.clone(),
            path,
            hu: e.hounsfield()?,
            mesh,
            orientation: stats.orientation,
        });
    }
    if !out.iter().any(|s| s.label == 1) {
        return Err(cli_err(format!("{}: no kidney model", jp.display())));
    }
    out.sort_by_key(|s| s.label);
    Ok(out)
}

/// Reads a mesh by its extension: `.ply` (ASCII or binary), `.stl` (ASCII or binary), `.obj`.
/// Polygons are fanned into triangles.
pub fn read_mesh(path: &Path) -> CliResult<Mesh> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    let fail = |e: &dyn std::fmt::Display| cli_err(format!("cannot read {}: {e}", path.display()));
    match ext.as_str() {
        "ply" => {
            let mut f = std::fs::File::open(path).map_err(|e| fail(&e))?;
            let parser = ply_rs_bw::parser::Parser::<ply_rs_bw::ply::DefaultElement>::new();
            let ply = parser.read_ply(&mut f).map_err(|e| fail(&e))?;
            ply_mesh(&ply).map_err(|m| fail(&m))
        }
        "stl" => {
            let mut f = std::fs::File::open(path).map_err(|e| fail(&e))?;
            let m = stl_io::read_stl(&mut f).map_err(|e| fail(&e))?;
            Ok(Mesh {
                vertices: m.vertices.iter().map(|v| v.0).collect(),
                faces: m
                    .faces
                    .iter()
                    .map(|t| t.vertices.map(|i| i as u32))
                    .collect(),
            })
        }
        "obj" => {
            let opts = tobj::LoadOptions {
                triangulate: true,
                single_index: true,
                ..Default::default()
            };
            let (models, _) = tobj::load_obj(path, &opts).map_err(|e| fail(&e))?;
            let mut mesh = Mesh::default();
            for m in models {
                let base = mesh.vertices.len() as u32;
                mesh.vertices
                    .extend(m.mesh.positions.chunks_exact(3).map(|p| [p[0], p[1], p[2]]));
                mesh.faces.extend(
                    m.mesh
                        .indices
                        .chunks_exact(3)
                        .map(|t| [t[0] + base, t[1] + base, t[2] + base]),
                );
            }
            Ok(mesh)
        }
        _ => Err(cli_err(format!(
            "{}: unknown mesh format (.ply, .stl or .obj)",
            path.display()
        ))),
    }
}

fn ply_mesh(ply: &ply_rs_bw::ply::Ply<ply_rs_bw::ply::DefaultElement>) -> Result<Mesh, String> {
    use ply_rs_bw::ply::Property as P;
    let mut mesh = Mesh::default();
    let coord = |e: &ply_rs_bw::ply::DefaultElement, k: &str| -> Result<f32, String> {
        e.get(k)
            .and_then(|p| p.to_f32_lossy())
            .ok_or_else(|| format!("vertex without a numeric {k}"))
    };
    for v in ply.payload.get("vertex").map_or(&[][..], |v| &v[..]) {
        mesh.vertices
            .push([coord(v, "x")?, coord(v, "y")?, coord(v, "z")?]);
    }
    for f in ply.payload.get("face").map_or(&[][..], |v| &v[..]) {
        let list = f
            .get("vertex_indices")
            .or_else(|| f.get("vertex_index"))
            .ok_or("face without vertex_indices")?;
        let idx: Vec<i64> = match list {
            P::ListChar(v) => v.iter().map(|&i| i as i64).collect(),
            P::ListUChar(v) => v.iter().map(|&i| i as i64).collect(),
            P::ListShort(v) => v.iter().map(|&i| i as i64).collect(),
            P::ListUShort(v) => v.iter().map(|&i| i as i64).collect(),
            P::ListInt(v) => v.iter().map(|&i| i as i64).collect(),
            P::ListUInt(v) => v.iter().map(|&i| i as i64).collect(),
            _ => return Err("face indices are not an integer list".into()),
        };
        if idx.len() < 3 || idx.iter().any(|&i| i < 0 || i > u32::MAX as i64) {
            return Err(format!("bad face {idx:?}"));
        }
        for k in 1..idx.len() - 1 {
            mesh.faces
                .push([idx[0] as u32, idx[k] as u32, idx[k + 1] as u32]);
        }
    }
    Ok(mesh)
}

/// What [`check`] found in a valid mesh.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MeshStats {
    /// Edges on one face only (an open boundary; 0 for a closed surface).
    pub boundary_edges: usize,
    /// `1`: closed, every edge run once each way by its two faces, enclosing a positive volume
    /// (the faces turn counter-clockwise seen from outside); `−1`: the same turning clockwise;
    /// `0`: open or inconsistently oriented.
    pub orientation: i8,
}

/// Checks a mesh: not empty, finite coordinates, face indices in range and distinct, no edge
/// shared by more than two faces.
pub fn check(mesh: &Mesh) -> Result<MeshStats, String> {
    if mesh.vertices.is_empty() || mesh.faces.is_empty() {
        return Err(format!(
            "empty mesh ({} vertices, {} faces)",
            mesh.vertices.len(),
            mesh.faces.len()
        ));
    }
    if let Some(i) = mesh
        .vertices
        .iter()
        .position(|v| v.iter().any(|c| !c.is_finite()))
    {
        return Err(format!("vertex {i} is not finite"));
    }
    let n = mesh.vertices.len() as u32;
    let mut edges: HashMap<(u32, u32), u32> = HashMap::new();
    for (k, f) in mesh.faces.iter().enumerate() {
        if f.iter().any(|&i| i >= n) {
            return Err(format!("face {k} {f:?} indexes past the {n} vertices"));
        }
        if f[0] == f[1] || f[1] == f[2] || f[0] == f[2] {
            return Err(format!("face {k} {f:?} repeats a vertex"));
        }
        for j in 0..3 {
            let (a, b) = (f[j], f[(j + 1) % 3]);
            *edges.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    if let Some((e, c)) = edges.iter().find(|(_, &c)| c > 2) {
        return Err(format!(
            "non-manifold: edge {}-{} is shared by {c} faces",
            e.0, e.1
        ));
    }
    let boundary_edges = edges.values().filter(|&&c| c == 1).count();
    Ok(MeshStats {
        boundary_edges,
        orientation: orientation(mesh),
    })
}

/// [`MeshStats::orientation`]: on the surface with coincident vertices taken as one (a
/// latitude-longitude sphere repeats its poles, up to rounding) and the faces that collapse dropped, closed and
/// consistent means every edge is run once each way; the sign is the enclosed volume's.
fn orientation(mesh: &Mesh) -> i8 {
    // Coincident: equal on a grid of a millionth of the mesh's extent.
    let extent = mesh
        .vertices
        .iter()
        .flatten()
        .fold(0.0f64, |m, &c| m.max(f64::from(c).abs()));
    let cell = (extent * 1e-6).max(f64::MIN_POSITIVE);
    let mut first: HashMap<[i64; 3], u32> = HashMap::new();
    let canon: Vec<u32> = mesh
        .vertices
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let key = v.map(|c| (f64::from(c) / cell).round() as i64);
            *first.entry(key).or_insert(i as u32)
        })
        .collect();
    let mut directed: HashMap<(u32, u32), u32> = HashMap::new();
    let mut volume6 = 0.0f64;
    for f in &mesh.faces {
        let g = f.map(|i| canon[i as usize]);
        if g[0] == g[1] || g[1] == g[2] || g[0] == g[2] {
            continue;
        }
        for j in 0..3 {
            *directed.entry((g[j], g[(j + 1) % 3])).or_default() += 1;
        }
        let [p, q, r] = g.map(|i| mesh.vertices[i as usize].map(f64::from));
        volume6 += p[0] * (q[1] * r[2] - q[2] * r[1]) - p[1] * (q[0] * r[2] - q[2] * r[0])
            + p[2] * (q[0] * r[1] - q[1] * r[0]);
    }
    let consistent = !directed.is_empty()
        && directed
            .iter()
            .all(|(&(a, b), &c)| c == 1 && directed.get(&(b, a)) == Some(&1));
    if consistent && volume6 != 0.0 {
        if volume6 > 0.0 {
            1
        } else {
            -1
        }
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("vn-models-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    const TETRA_V: [[f32; 3]; 4] = [
        [0.0, 0.0, 0.0],
        [10.0, 0.0, 0.0],
        [0.0, 10.0, 0.0],
        [0.0, 0.0, 10.0],
    ];
    const TETRA_F: [[u32; 3]; 4] = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]];

    #[test]
    fn the_three_formats_read_the_same_tetrahedron() {
        let d = tmp("formats");
        let ply = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n\
                   property float z\nelement face 4\nproperty list uchar int vertex_indices\n\
                   end_header\n0 0 0\n10 0 0\n0 10 0\n0 0 10\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";
        std::fs::write(d.join("t.ply"), ply).unwrap();
        let obj = "v 0 0 0\nv 10 0 0\nv 0 10 0\nv 0 0 10\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
        std::fs::write(d.join("t.obj"), obj).unwrap();
        let mut stl = String::from("solid t\n");
        for f in TETRA_F {
            stl += "facet normal 0 0 0\nouter loop\n";
            for i in f {
                let v = TETRA_V[i as usize];
                stl += &format!("vertex {} {} {}\n", v[0], v[1], v[2]);
            }
            stl += "endloop\nendfacet\n";
        }
        stl += "endsolid t\n";
        std::fs::write(d.join("t.stl"), stl).unwrap();
        for f in ["t.ply", "t.obj", "t.stl"] {
            let m = read_mesh(&d.join(f)).unwrap();
            assert_eq!(m.faces.len(), 4, "{f}");
            assert_eq!(m.vertices.len(), 4, "{f}");
            assert_eq!(check(&m).unwrap().boundary_edges, 0, "{f}");
            // Same triangles up to vertex order.
            for t in &m.faces {
                let mut p: Vec<[i32; 3]> = t
                    .iter()
                    .map(|&i| m.vertices[i as usize].map(|c| c as i32))
                    .collect();
                p.sort();
                assert!(TETRA_F.iter().any(|g| {
                    let mut q: Vec<[i32; 3]> = g
                        .iter()
                        .map(|&i| TETRA_V[i as usize].map(|c| c as i32))
                        .collect();
                    q.sort();
                    p == q
                }));
            }
        }
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn orientation_is_known_only_for_closed_consistent_meshes() {
        let e = vesselnav_hal_sim::endo::models::ellipsoid([0.0; 3], [30.0, 50.0, 20.0], 8, 12);
        let mut m = Mesh {
            vertices: e.vertices,
            faces: e.faces,
        };
        // The simulator's meshes turn counter-clockwise seen from outside.
        assert_eq!(check(&m).unwrap().orientation, 1);
        let flipped: Vec<[u32; 3]> = m.faces.iter().map(|f| [f[0], f[2], f[1]]).collect();
        let mut inside_out = m.clone();
        inside_out.faces = flipped;
        assert_eq!(check(&inside_out).unwrap().orientation, -1);
        // One face turned: inconsistent.
        m.faces[3] = [m.faces[3][0], m.faces[3][2], m.faces[3][1]];
        assert_eq!(check(&m).unwrap().orientation, 0);
        // One face gone: open.
        m.faces.remove(3);
        let stats = check(&m).unwrap();
        assert!(stats.boundary_edges > 0);
        assert_eq!(stats.orientation, 0);
    }

    #[test]
    fn empty_and_non_manifold_meshes_are_refused() {
        assert!(check(&Mesh::default()).unwrap_err().contains("empty"));
        let mut m = Mesh {
            vertices: TETRA_V.to_vec(),
            faces: TETRA_F.to_vec(),
        };
        m.vertices.push([5.0, 5.0, -5.0]);
        // A third face on edge 0-1.
        m.faces.push([0, 1, 4]);
        assert!(check(&m).unwrap_err().contains("non-manifold"));
        m.faces.pop();
        m.faces.push([0, 0, 4]);
        assert!(check(&m).unwrap_err().contains("repeats"));
        m.faces.pop();
        m.faces.push([0, 1, 9]);
        assert!(check(&m).unwrap_err().contains("past"));
        m.faces.pop();
        m.vertices[4][1] = f32::NAN;
        assert!(check(&m).unwrap_err().contains("finite"));
    }

    #[test]
    fn models_json_gives_hu_directly_or_from_the_rescale() {
        let d = tmp("json");
        let ply = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n\
                   property float z\nelement face 4\nproperty list uchar int vertex_indices\n\
                   end_header\n0 0 0\n10 0 0\n0 10 0\n0 0 10\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";
        std::fs::write(d.join("k.ply"), ply).unwrap();
        std::fs::write(
            d.join("models.json"),
            r#"[{"label": "tumour", "mesh": "k.ply", "ct_value": 1114, "rescale_slope": 1.0, "rescale_intercept": -1024},
                {"label": "kidney", "mesh": "k.ply", "hu": 150}]"#,
        )
        .unwrap();
        let s = read_models(&d).unwrap();
        assert_eq!(s.iter().map(|s| s.label).collect::<Vec<_>>(), vec![1, 2]);
        assert_eq!(s[1].hu, 90.0);
        std::fs::write(
            d.join("models.json"),
            r#"[{"label": "kidney", "mesh": "k.ply"}]"#,
        )
        .unwrap();
        assert!(read_models(&d).unwrap_err().0.contains("hu"));
        std::fs::write(d.join("empty.ply"), "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n").unwrap();
        std::fs::write(
            d.join("models.json"),
            r#"[{"label": "kidney", "mesh": "empty.ply", "hu": 150}]"#,
        )
        .unwrap();
        let e = read_models(&d).unwrap_err().0;
        assert!(e.contains("empty.ply") && e.contains("empty mesh"), "{e}");
        std::fs::remove_dir_all(&d).ok();
    }
}

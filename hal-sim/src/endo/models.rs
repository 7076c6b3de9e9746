//! Pre-operative surface models of a scene: meshes of the kidney, tumour, artery and vein in
//! the CT frame (millimetres), written as ASCII PLY, and `models.json` with each tissue's mean
//! Hounsfield units (the alignment's stiffness comes from them).

use super::anatomy::{add, norm, scale, sub, Anatomy, V3};
use std::io::Write;
use std::path::Path;

/// Mean Hounsfield units of the simulated tissues (contrast-enhanced CT): kidney
/// parenchyma, tumour, artery and vein.
pub const HU: [(&str, f32); 4] = [
    ("kidney", 150.0),
    ("tumour", 90.0),
    ("artery", 300.0),
    ("vein", 180.0),
];

/// A triangle mesh.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    /// Vertices, mm.
    pub vertices: Vec<V3>,
    /// Triangles (vertex indices, counter-clockwise seen from outside).
    pub faces: Vec<[u32; 3]>,
}

/// A latitude–longitude ellipsoid with semi-axes `axes` around `centre`.
pub fn ellipsoid(centre: V3, axes: V3, rings: usize, segments: usize) -> Mesh {
    let mut m = Mesh::default();
    for i in 0..=rings {
        let th = core::f32::consts::PI * i as f32 / rings as f32;
        for j in 0..segments {
            let ph = core::f32::consts::TAU * j as f32 / segments as f32;
            let d = [th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()];
            m.vertices.push(add(
                centre,
                [d[0] * axes[0], d[1] * axes[1], d[2] * axes[2]],
            ));
        }
    }
    let s = segments as u32;
    for i in 0..rings as u32 {
        for j in 0..s {
            let (a, b) = (i * s + j, i * s + (j + 1) % s);
            let (c, d) = (a + s, b + s);
            m.faces.push([a, c, b]);
            m.faces.push([b, c, d]);
        }
    }
    m
}

/// A tube of radius `r` along the polyline `pts`, `sides` vertices per ring, open ends.
pub fn tube(pts: &[V3], r: f32, sides: usize) -> Mesh {
    let mut m = Mesh::default();
    for (k, &p) in pts.iter().enumerate() {
        let a = pts[k.saturating_sub(1)];
        let b = pts[(k + 1).min(pts.len() - 1)];
        let t = norm(sub(b, a));
        let up = if t[2].abs() < 0.9 {
            [0.0, 0.0, 1.0]
        } else {
            [1.0, 0.0, 0.0]
        };
        let u = norm(cross(t, up));
        let v = cross(t, u);
        for j in 0..sides {
            let ph = core::f32::consts::TAU * j as f32 / sides as f32;
            m.vertices
                .push(add(p, add(scale(u, r * ph.cos()), scale(v, r * ph.sin()))));
        }
    }
    let s = sides as u32;
    for k in 0..pts.len().saturating_sub(1) as u32 {
        for j in 0..s {
            let (a, b) = (k * s + j, k * s + (j + 1) % s);
            m.faces.push([a, b, a + s]);
            m.faces.push([b, b + s, a + s]);
        }
    }
    m
}

fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Writes `mesh` as ASCII PLY.
pub fn write_ply(mesh: &Mesh, path: &Path) -> std::io::Result<()> {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(
        f,
        "ply\nformat ascii 1.0\ncomment VesselNav simulated pre-operative model, mm, CT frame"
    )?;
    writeln!(
        f,
        "element vertex {}\nproperty float x\nproperty float y\nproperty float z",
        mesh.vertices.len()
    )?;
    writeln!(
        f,
        "element face {}\nproperty list uchar int vertex_indices\nend_header",
        mesh.faces.len()
    )?;
    for v in &mesh.vertices {
        writeln!(f, "{} {} {}", v[0], v[1], v[2])?;
    }
    for t in &mesh.faces {
        writeln!(f, "3 {} {} {}", t[0], t[1], t[2])?;
    }
    f.flush()
}

/// Writes the four models and `models.json` into `dir`.
pub fn write_models(a: &Anatomy, dir: &Path) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let artery = a
        .vessels
        .iter()
        .find(|v| v.label == super::anatomy::label::ARTERY);
    let vein = a
        .vessels
        .iter()
        .find(|v| v.label == super::anatomy::label::VEIN);
    let meshes = [
        ellipsoid([0.0; 3], a.kidney_axes, 24, 36),
        ellipsoid(a.tumour_centre, [a.tumour_radius; 3], 12, 18),
        artery
            .map(|v| tube(&v.points, v.radius, 12))
            .unwrap_or_default(),
        vein.map(|v| tube(&v.points, v.radius, 12))
            .unwrap_or_default(),
    ];
    let mut entries = Vec::new();
    for ((name, hu), mesh) in HU.iter().zip(&meshes) {
        let file = format!("{name}.ply");
        write_ply(mesh, &dir.join(&file))?;
        entries.push(format!(
            "  {{\"label\": \"{name}\", \"mesh\": \"{file}\", \"hu\": {hu:.1}}}"
        ));
    }
    std::fs::write(
        dir.join("models.json"),
        format!("[\n{}\n]\n", entries.join(",\n")),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn meshes_are_closed_where_they_should_be_and_on_their_surfaces() {
        let m = ellipsoid([1.0, 2.0, 3.0], [3.0, 4.0, 5.0], 8, 12);
        for v in &m.vertices {
            let e = ((v[0] - 1.0) / 3.0).powi(2)
                + ((v[1] - 2.0) / 4.0).powi(2)
                + ((v[2] - 3.0) / 5.0).powi(2);
            assert!((e - 1.0).abs() < 1e-4);
        }
        assert!(m
            .faces
            .iter()
            .flatten()
            .all(|&i| (i as usize) < m.vertices.len()));
        let t = tube(&[[0.0; 3], [10.0, 0.0, 0.0], [20.0, 5.0, 0.0]], 2.0, 8);
        assert_eq!(t.vertices.len(), 24);
        assert_eq!(t.faces.len(), 32);
        let d = sub(t.vertices[8], [10.0, 0.0, 0.0]);
        assert!(((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() - 2.0).abs() < 1e-4);
    }
}

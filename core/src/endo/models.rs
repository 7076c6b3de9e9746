//! Pre-operative models as the alignment holds them: per structure a triangle mesh (CT frame,
//! mm), its vibration modes (per-vertex displacements for a unit weight) and each mode's
//! standard deviation; fixed capacities ([`ALIGN_MAX_VERTICES`], [`ALIGN_MAX_FACES`],
//! [`ALIGN_MAX_MODES`]), filled by the host from the mesh files and `modes.json`. Also the pose
//! `x_cam = R·(P + Ψu) + t` of paper B's eq. 3.

use crate::config::{ALIGN_MAX_FACES, ALIGN_MAX_MODES, ALIGN_MAX_STRUCTURES, ALIGN_MAX_VERTICES};

/// Why models could not be loaded or aligned.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum AlignError {
    /// No structure, or no kidney first.
    NoStructures,
    /// A mesh without vertices or faces.
    EmptyMesh,
    /// More vertices than [`ALIGN_MAX_VERTICES`].
    TooManyVertices,
    /// More faces than [`ALIGN_MAX_FACES`].
    TooManyFaces,
    /// More structures than [`ALIGN_MAX_STRUCTURES`] or modes than [`ALIGN_MAX_MODES`].
    Capacity,
    /// A face index past the vertices.
    BadFace,
    /// A vertex, mode, σ, pose or camera value that is not finite (or σ ≤ 0).
    NonFinite,
    /// A mode whose length is not three times the vertex count.
    ModeSize,
    /// No view, or a view without any cue.
    NoViews,
    /// The kidney's projection misses every view (or lies behind the camera) at the start.
    OutOfView,
}

impl core::fmt::Display for AlignError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Self::NoStructures => "no models (the kidney must come first)",
            Self::EmptyMesh => "empty model mesh",
            Self::TooManyVertices => "model mesh has more vertices than ALIGN_MAX_VERTICES",
            Self::TooManyFaces => "model mesh has more faces than ALIGN_MAX_FACES",
            Self::Capacity => "more structures or modes than the alignment holds",
            Self::BadFace => "model face indexes past its vertices",
            Self::NonFinite => "model, mode, pose or camera value not finite",
            Self::ModeSize => "mode length is not three times the vertex count",
            Self::NoViews => "no view with a cue to align to",
            Self::OutOfView => "the kidney model projects outside every view",
        })
    }
}

impl core::error::Error for AlignError {}

/// One structure's model.
pub struct StructureModel {
    /// Label value (1 kidney, 2 tumour, 3 artery, 4 vein).
    pub label: u8,
    /// Vertices in use.
    pub n_vertices: usize,
    /// Faces in use.
    pub n_faces: usize,
    /// Modes in use.
    pub n_modes: usize,
    /// Vertices, CT frame, mm.
    pub vertices: [[f32; 3]; ALIGN_MAX_VERTICES],
    /// Faces (vertex indices).
    pub faces: [[u16; 3]; ALIGN_MAX_FACES],
    /// Per mode, per vertex displacement for a unit weight, mm.
    pub modes: [[[f32; 3]; ALIGN_MAX_VERTICES]; ALIGN_MAX_MODES],
    /// Standard deviation of each mode's weight.
    pub sigma: [f32; ALIGN_MAX_MODES],
    /// `1` for a closed mesh whose faces turn counter-clockwise seen from outside, `−1` for one
    /// that turns clockwise, `0` when not known (open, inconsistent, or never said): with `±1`
    /// the alignment rasterises only the faces towards the camera. [`Self::set_mesh`] resets
    /// it; the caller that checked the mesh sets it.
    pub orientation: i8,
}

impl StructureModel {
    /// An empty model (all zeros).
    pub const fn new() -> Self {
        Self {
            label: 0,
            n_vertices: 0,
            n_faces: 0,
            n_modes: 0,
            vertices: [[0.0; 3]; ALIGN_MAX_VERTICES],
            faces: [[0; 3]; ALIGN_MAX_FACES],
            modes: [[[0.0; 3]; ALIGN_MAX_VERTICES]; ALIGN_MAX_MODES],
            sigma: [0.0; ALIGN_MAX_MODES],
            orientation: 0,
        }
    }

    /// Sets the mesh (and drops any modes).
    pub fn set_mesh(
        &mut self,
        label: u8,
        vertices: &[[f32; 3]],
        faces: &[[u32; 3]],
    ) -> Result<(), AlignError> {
        if vertices.is_empty() || faces.is_empty() {
            return Err(AlignError::EmptyMesh);
        }
        if vertices.len() > ALIGN_MAX_VERTICES {
            return Err(AlignError::TooManyVertices);
        }
        if faces.len() > ALIGN_MAX_FACES {
            return Err(AlignError::TooManyFaces);
        }
        if vertices.iter().flatten().any(|c| !c.is_finite()) {
            return Err(AlignError::NonFinite);
        }
        if faces
            .iter()
            .flatten()
            .any(|&i| i as usize >= vertices.len())
        {
            return Err(AlignError::BadFace);
        }
        self.label = label;
        self.n_vertices = vertices.len();
        self.n_faces = faces.len();
        self.n_modes = 0;
        self.orientation = 0;
        self.vertices[..vertices.len()].copy_from_slice(vertices);
        for (d, s) in self.faces.iter_mut().zip(faces) {
            *d = [s[0] as u16, s[1] as u16, s[2] as u16];
        }
        Ok(())
    }

    /// Appends a mode: `flat` holds `[x0, y0, z0, x1, ...]` for every vertex, `sigma` the
    /// standard deviation of its weight.
    pub fn push_mode(&mut self, flat: &[f32], sigma: f32) -> Result<(), AlignError> {
        if self.n_modes >= ALIGN_MAX_MODES {
            return Err(AlignError::Capacity);
        }
        if flat.len() != 3 * self.n_vertices {
            return Err(AlignError::ModeSize);
        }
        if !(sigma.is_finite() && sigma > 0.0) || flat.iter().any(|c| !c.is_finite()) {
            return Err(AlignError::NonFinite);
        }
        let k = self.n_modes;
        for (d, s) in self.modes[k].iter_mut().zip(flat.chunks_exact(3)) {
            *d = [s[0], s[1], s[2]];
        }
        self.sigma[k] = sigma;
        self.n_modes += 1;
        Ok(())
    }

    /// Vertex `i` deformed by `weights` (CT frame).
    #[inline]
    pub fn deformed(&self, i: usize, weights: &[f32; ALIGN_MAX_MODES]) -> [f32; 3] {
        let mut p = self.vertices[i];
        for (k, &w) in weights.iter().enumerate().take(self.n_modes) {
            let d = self.modes[k][i];
            p = [p[0] + w * d[0], p[1] + w * d[1], p[2] + w * d[2]];
        }
        p
    }

    /// Mean of the vertices, CT frame.
    pub fn centroid(&self) -> [f32; 3] {
        let n = self.n_vertices.max(1) as f32;
        let mut c = [0.0; 3];
        for v in &self.vertices[..self.n_vertices] {
            c = [c[0] + v[0] / n, c[1] + v[1] / n, c[2] + v[2] / n];
        }
        c
    }
}

impl Default for StructureModel {
    fn default() -> Self {
        Self::new()
    }
}

/// The models of a patient: the kidney first, then any of tumour, artery, vein.
pub struct AlignModels {
    /// Structures; the first `count` are in use.
    pub structures: [StructureModel; ALIGN_MAX_STRUCTURES],
    /// Structures in use.
    pub count: usize,
}

impl AlignModels {
    /// No structure (all zeros).
    pub const fn new() -> Self {
        Self {
            structures: [const { StructureModel::new() }; ALIGN_MAX_STRUCTURES],
            count: 0,
        }
    }

    /// The next free structure, to fill with [`StructureModel::set_mesh`].
    pub fn push(&mut self) -> Result<&mut StructureModel, AlignError> {
        if self.count >= ALIGN_MAX_STRUCTURES {
            return Err(AlignError::Capacity);
        }
        self.count += 1;
        Ok(&mut self.structures[self.count - 1])
    }

    /// Structures in use.
    pub fn used(&self) -> &[StructureModel] {
        &self.structures[..self.count]
    }
}

impl Default for AlignModels {
    fn default() -> Self {
        Self::new()
    }
}

/// A rigid CT → reference-camera transform, `x = R·X + t` (mm).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Pose {
    /// Rotation, row-major.
    pub r: [[f32; 3]; 3],
    /// Translation, mm.
    pub t: [f32; 3],
}

impl Pose {
    /// `R·p + t`.
    #[inline]
    pub fn apply(&self, p: [f32; 3]) -> [f32; 3] {
        let r = &self.r;
        [
            r[0][0] * p[0] + r[0][1] * p[1] + r[0][2] * p[2] + self.t[0],
            r[1][0] * p[0] + r[1][1] * p[1] + r[1][2] * p[2] + self.t[1],
            r[2][0] * p[0] + r[2][1] * p[1] + r[2][2] * p[2] + self.t[2],
        ]
    }

    /// `R·d` (a direction).
    #[inline]
    pub fn rotate(&self, d: [f32; 3]) -> [f32; 3] {
        mat_vec(&self.r, d)
    }

    /// Are all entries finite?
    pub fn is_finite(&self) -> bool {
        self.r
            .iter()
            .flatten()
            .chain(&self.t)
            .all(|v| v.is_finite())
    }
}

/// `M·v`.
#[inline]
pub fn mat_vec(m: &[[f32; 3]; 3], v: [f32; 3]) -> [f32; 3] {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}

/// `A·B`.
pub fn mat_mul(a: &[[f32; 3]; 3], b: &[[f32; 3]; 3]) -> [[f32; 3]; 3] {
    let mut m = [[0.0; 3]; 3];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    m
}

/// The rotation `exp([ω]×)` of the rotation vector `ω` (radians), by Rodrigues' formula.
pub fn rotation_exp(w: [f32; 3]) -> [[f32; 3]; 3] {
    let th = libm::sqrtf(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
    if th < 1e-12 {
        return [[1.0, -w[2], w[1]], [w[2], 1.0, -w[0]], [-w[1], w[0], 1.0]];
    }
    let k = [w[0] / th, w[1] / th, w[2] / th];
    let (s, c) = (libm::sinf(th), libm::cosf(th));
    let v = 1.0 - c;
    [
        [
            c + k[0] * k[0] * v,
            k[0] * k[1] * v - k[2] * s,
            k[0] * k[2] * v + k[1] * s,
        ],
        [
            k[1] * k[0] * v + k[2] * s,
            c + k[1] * k[1] * v,
            k[1] * k[2] * v - k[0] * s,
        ],
        [
            k[2] * k[0] * v - k[1] * s,
            k[2] * k[1] * v + k[0] * s,
            c + k[2] * k[2] * v,
        ],
    ]
}

/// Angle of the rotation `A·Bᵀ`, radians (the angle between two rotations).
pub fn rotation_angle_between(a: &[[f32; 3]; 3], b: &[[f32; 3]; 3]) -> f32 {
    let mut tr = 0.0;
    for i in 0..3 {
        for k in 0..3 {
            tr += a[i][k] * b[i][k];
        }
    }
    libm::acosf(((tr - 1.0) * 0.5).clamp(-1.0, 1.0))
}

//! Labels of the aligned models in a view: every structure's projection, visible or occluded
//! alike (DESIGN.md: 0 background, 1 kidney, 2 tumour, 3 artery, 4 vein; where projections
//! overlap, artery over vein over tumour over kidney, the convention of the ground truth), and
//! the structure whose surface is nearest the camera, which tells the occluded ones apart.

use super::alignment::AlignState;
use super::models::{AlignError, AlignModels};
use super::raster::{Camera, Silhouette};
use crate::config::ALIGN_MAX_VERTICES;
use crate::image::{ImageF32, ImageU8};

/// Scratch of [`render_labels`].
pub struct LabelWorkspace<const W: usize, const H: usize> {
    sil: Silhouette<W, H>,
    depth: ImageF32<W, H>,
    pix: [[f32; 3]; ALIGN_MAX_VERTICES],
}

impl<const W: usize, const H: usize> LabelWorkspace<W, H> {
    /// All zeros.
    pub const fn new() -> Self {
        Self {
            sil: Silhouette::new(),
            depth: ImageF32::filled(0.0),
            pix: [[0.0; 3]; ALIGN_MAX_VERTICES],
        }
    }
}

impl<const W: usize, const H: usize> Default for LabelWorkspace<W, H> {
    fn default() -> Self {
        Self::new()
    }
}

/// Rank of a label where projections overlap (higher wins).
fn rank(label: u8) -> u8 {
    match label {
        3 => 4,
        4 => 3,
        2 => 2,
        1 => 1,
        _ => 0,
    }
}

/// Writes the labels of `models` at `st` through `camera` into `labels`, and into `front` the
/// label of the structure nearest the camera at each pixel (0 where none). A structure
/// behind the camera is an [`AlignError::OutOfView`].
pub fn render_labels<const W: usize, const H: usize>(
    models: &AlignModels,
    st: &AlignState,
    camera: &Camera,
    ws: &mut LabelWorkspace<W, H>,
    labels: &mut ImageU8<W, H>,
    front: &mut ImageU8<W, H>,
) -> Result<(), AlignError> {
    labels.fill(0);
    front.fill(0);
    ws.depth.fill(f32::INFINITY);
    for (s, model) in models.used().iter().enumerate() {
        let n = model.n_vertices;
        for i in 0..n {
            let x = camera.to_view(st.pose.apply(model.deformed(i, &st.weights[s])));
            let iz = 1.0 / x[2];
            ws.pix[i] = [
                camera.fx * x[0] * iz + camera.cx,
                camera.fy * x[1] * iz + camera.cy,
                x[2],
            ];
        }
        // Only the faces and depths are read: no distance band; every face.
        ws.sil
            .render_front(&ws.pix[..n], &model.faces[..model.n_faces], 0, 0, 0.0)
            .map_err(|_| AlignError::OutOfView)?;
        let b = ws.sil.bbox;
        for y in b.y0..b.y1 {
            for x in b.x0..b.x1 {
                if !ws.sil.inside(x, y) {
                    continue;
                }
                let l = labels.row(y)[x];
                if rank(model.label) > rank(l) {
                    labels.row_mut(y)[x] = model.label;
                }
                let z = ws.sil.depth.row(y)[x];
                if z < ws.depth.row(y)[x] {
                    ws.depth.row_mut(y)[x] = z;
                    front.row_mut(y)[x] = model.label;
                }
            }
        }
    }
    Ok(())
}

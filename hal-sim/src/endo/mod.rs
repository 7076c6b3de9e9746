//! The endoscopic scene simulator: partial-nephrectomy clips with exact ground truth.
//!
//! Data flows: [`anatomy`] draws the kidney, tumour, fat and vessels from a seed and traces
//! rays through them; [`render`] forms the frames (procedural texture from [`noise`], light at
//! the camera, highlights, sub-pixel pulsation at the heart rate, breathing, a tool, smoke,
//! camera noise); [`models`] meshes the same shapes as pre-operative models; [`scene`] writes
//! the scene folder of DESIGN.md. The same parameters give the same bytes.

pub mod anatomy;
pub mod models;
pub mod noise;
pub mod render;
pub mod scene;

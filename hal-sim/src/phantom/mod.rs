//! The biplane angiography simulator with exact ground truth.
//!
//! Data flows: a vessel tree ([`tree`], or a centerline file through [`vtk`]) and the anatomy
//! around it ([`anatomy`]) are seen by a calibrated C-arm ([`carm`]); [`xray`] forms the raw
//! frames; [`case`] ties them into a case folder and [`sequence`] into a recording. All
//! randomness comes from seeded streams ([`rng`]): the same parameters give the same bytes.

pub mod anatomy;
pub mod carm;
pub mod case;
pub mod realism;
pub mod rng;
pub mod sequence;
pub mod tree;
pub mod vtk;
pub mod xray;

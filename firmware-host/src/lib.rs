//! The VesselNav host program's library: command implementations shared by the `vesselnav` binary
//! and the integration tests.
#![deny(missing_docs)]

pub mod align;
pub mod centerline;
pub mod cmd;
pub mod endo_models;
pub mod endo_modes;
pub mod endo_scene;
pub mod error;
pub mod export;
pub mod export_read;
pub mod fuzzing;
pub mod imageio;
pub mod net;
pub mod plot;
pub mod recon;
pub mod replay;
pub mod reproj;
pub mod serve;
pub mod two_core_matching;
pub mod xa;
pub mod xcat;

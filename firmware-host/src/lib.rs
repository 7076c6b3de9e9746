//! The VesselNav host program's library: command implementations shared by the `vesselnav` binary
//! and the integration tests.
#![deny(missing_docs)]

pub mod centerline;
pub mod cmd;
pub mod endo_scene;
pub mod error;
pub mod imageio;
pub mod plot;
pub mod recon;
pub mod replay;
pub mod serve;
pub mod xcat;

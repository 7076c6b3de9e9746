//! One module per `vesselnav` subcommand: its `Args` (clap) and its `run`.

pub mod check_calib;
pub mod compare_centerlines;
pub mod demo;
pub mod endo_cues;
pub mod endo_label;
pub mod endo_modes;
pub mod endo_pulse;
pub mod eval_endo;
pub mod eval_endo_label;
pub mod eval_recon;
pub mod eval_seg;
pub mod reconstruct;
pub mod replay;
pub mod segment;
pub mod serve;
pub mod sim_realism;
pub mod simulate;
pub mod simulate_endo;
pub mod skeleton;
pub mod table2;
pub mod xa_calib;
pub mod xcat_check;

//! Simulated sequences: contrast filling over time, optional cardiac motion and a slow gain
//! drift, written as a recording ([`crate::recording`]).
//!
//! Frame `k` is exposed at `t = k · frame_interval_us` on plane A and `plane_b_delay_us` later
//! on plane B (biplane systems fire the planes alternately so each detector's scatter does not
//! reach the other). Both planes are rendered at the cardiac phase of time `t`, so one 3D
//! centerline (`gt/centerline_NNNNNN.csv`) is the ground truth of the whole frame.

use super::case::{centerline_csv, make_tree, CaseError, CaseParams, Scene};
use super::tree::VesselTree;
use crate::recording::{PlaneMeta, Recording, RecordingWriter};
use nalgebra::{Rotation3, Vector3};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Parameters of a simulated sequence.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SequenceParams {
    /// Number of frames (at least 1).
    pub frames: usize,
    /// Time between frames, microseconds (default 66 667: 15 frames per second).
    pub frame_interval_us: u64,
    /// Delay of plane B's exposure after plane A's, microseconds (default 2000).
    pub plane_b_delay_us: u64,
    /// Frames the contrast front takes to reach the farthest point of the tree (default 0: half
    /// the sequence).
    pub fill_frames: f64,
    /// Length of the contrast front's ramp from none to full, millimetres (default 15).
    pub front_ramp_mm: f64,
    /// Heart rate, beats per minute; 0 turns cardiac motion off (default 72).
    pub heart_rate_bpm: f64,
    /// Peak contraction of the heart at systole, a fraction of its size (default 0.08).
    pub contraction: f64,
    /// Peak twist of the heart about its long (`y`) axis at systole, degrees (default 4).
    pub twist_deg: f64,
    /// Relative change of both views' gain per frame (default 0.002: a slow tube warm-up).
    pub gain_drift_per_frame: f64,
}

impl Default for SequenceParams {
    fn default() -> Self {
        Self {
            frames: 10,
            frame_interval_us: 66_667,
            plane_b_delay_us: 2000,
            fill_frames: 0.0,
            front_ramp_mm: 15.0,
            heart_rate_bpm: 72.0,
            contraction: 0.08,
            twist_deg: 4.0,
            gain_drift_per_frame: 0.002,
        }
    }
}

fn smoothstep(x: f64) -> f64 {
    let t = x.clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Contrast concentration (0 to 1) at every point of `tree` when the front has travelled
/// `front_mm` along the tree from its root.
pub fn fill(tree: &VesselTree, front_mm: f64, ramp_mm: f64) -> Vec<Vec<f64>> {
    tree.arrival_distance()
        .into_iter()
        .map(|b| {
            b.into_iter()
                .map(|s| smoothstep((front_mm - s) / ramp_mm.max(1e-6)))
                .collect()
        })
        .collect()
}

/// `tree` deformed to cardiac phase `phase` (radians; 0 = end-diastole, the rest pose): an
/// anisotropic contraction towards `centre` and a twist about the long axis.
pub fn cardiac_pose(
    tree: &VesselTree,
    centre: Vector3<f64>,
    phase: f64,
    p: &SequenceParams,
) -> VesselTree {
    let s = 0.5 * (1.0 - phase.cos());
    let scale = Vector3::new(
        1.0 - p.contraction * s,
        1.0 - 0.6 * p.contraction * s,
        1.0 - p.contraction * s,
    );
    let rot = Rotation3::from_axis_angle(&Vector3::y_axis(), p.twist_deg.to_radians() * s);
    let mut out = tree.clone();
    for q in out.branches.iter_mut().flat_map(|b| b.points.iter_mut()) {
        *q = centre + rot * (*q - centre).component_mul(&scale);
    }
    out
}

/// Generates the sequence and writes it as a recording in `dir`, with ground-truth masks and
/// one centerline per frame; returns the reopened (validated) recording.
pub fn write_recording(
    case: &CaseParams,
    seq: &SequenceParams,
    dir: impl AsRef<Path>,
) -> Result<Recording, CaseError> {
    if seq.frames == 0 {
        return Err(CaseError::BadParams(
            "a sequence needs at least one frame".into(),
        ));
    }
    let dir = dir.as_ref();
    let (tree, heart) = make_tree(case)?;
    let scene = Scene::new(case, &tree, heart)?;
    let mut w = RecordingWriter::create(dir, scene.carm.calibration.clone())?;
    let reach = tree
        .arrival_distance()
        .iter()
        .flat_map(|b| b.iter().copied())
        .fold(0.0f64, f64::max)
        + seq.front_ramp_mm;
    let fill_frames = if seq.fill_frames > 0.0 {
        seq.fill_frames
    } else {
        (seq.frames as f64 / 2.0).max(1.0)
    };
    let gt = dir.join("gt");
    std::fs::create_dir_all(&gt).map_err(|e| CaseError::Io {
        path: gt.clone(),
        source: e,
    })?;
    for k in 0..seq.frames {
        let t_us = k as u64 * seq.frame_interval_us;
        let phase = std::f64::consts::TAU * seq.heart_rate_bpm / 60.0 * t_us as f64 * 1e-6;
        let posed = if seq.heart_rate_bpm > 0.0 {
            cardiac_pose(&tree, heart, phase, seq)
        } else {
            tree.clone()
        };
        let front = reach * (k as f64 + 1.0) / fill_frames;
        let conc = fill(&tree, front, seq.front_ramp_mm);
        let gain = 1.0 + seq.gain_drift_per_frame * k as f64;
        let frame = scene.render(&posed, Some(&conc), k as u64, gain);
        let meta = (
            PlaneMeta {
                seq: k as u32 + 1,
                timestamp_us: t_us,
            },
            PlaneMeta {
                seq: k as u32 + 1,
                timestamp_us: t_us + seq.plane_b_delay_us,
            },
        );
        w.push_frame(
            meta,
            (&frame.views[0], &frame.views[1]),
            Some((&frame.masks[0], &frame.masks[1])),
        )?;
        super::case::write_text(
            &gt.join(format!("centerline_{k:06}.csv")),
            &centerline_csv(&posed),
        )?;
    }
    Ok(w.finish()?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::phantom::rng::Rng;
    use crate::phantom::tree::{phantom, TreeParams};

    #[test]
    fn contrast_fills_from_the_root() {
        let t = phantom(&mut Rng::new(2), &TreeParams::default());
        let c = fill(&t, 20.0, 10.0);
        assert_eq!(c[0][0], 1.0);
        assert_eq!(*c[0].last().unwrap(), 0.0);
        assert!(c[0].windows(2).all(|w| w[1] <= w[0]));
    }

    #[test]
    fn rest_pose_is_the_tree() {
        let t = phantom(&mut Rng::new(2), &TreeParams::default());
        let p = SequenceParams::default();
        assert_eq!(cardiac_pose(&t, Vector3::zeros(), 0.0, &p), t);
        let sys = cardiac_pose(&t, Vector3::zeros(), std::f64::consts::PI, &p);
        assert!(sys.branches[0].points[0].norm() < t.branches[0].points[0].norm());
    }
}

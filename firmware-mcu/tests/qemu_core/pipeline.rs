//! `core::pipeline` on the MCU: the whole biplane reconstruction of the scene's pair
//! (equalisation, both views' 2D chains, matching, triangulation), checked against the curve it
//! was drawn from. With the two-view workspace at 128×128, and with the compact workspace (views
//! one after the other, about 5.4 MiB) at the pipeline's own 256×256 (docs/memory.md).

use crate::scenes;
use core::hint::black_box;
use vesselnav_core::clock::NoClock;
use vesselnav_core::geometry::BiplaneGeometry;
use vesselnav_core::image::ImageU16;
use vesselnav_core::pipeline::{BiplaneReconstructor, CompactWorkspace, ReconstructorWorkspace};
use vesselnav_core::reconstruct::Reconstruction;
use vesselnav_firmware_mcu::{ensure, require, Arena, Check, CheckResult, Failure, Meter};

/// Frame side of the check.
const N: usize = 128;

pub const CHECKS: &[Check] = &[
    Check::new("pipeline::reconstruct", reconstruct),
    Check::new("pipeline::reconstruct_compact", reconstruct_compact),
];

/// Frame side of the compact check: the pipeline size.
const P: usize = 256;

/// The scene's two frames at `S × S` in the arena, and their geometry.
fn scene_pair<const S: usize>(
    a: &Arena,
) -> Result<(&mut ImageU16<S, S>, &mut ImageU16<S, S>, BiplaneGeometry), Failure> {
    let fa = a.zeroed::<ImageU16<S, S>>()?;
    let fb = a.zeroed::<ImageU16<S, S>>()?;
    scenes::biplane_frames(fa, fb);
    let (ca, cb) = scenes::biplane_sized(S);
    Ok((fa, fb, BiplaneGeometry { a: ca, b: cb }))
}

fn reconstruct(m: &mut Meter, a: &Arena) -> CheckResult {
    let (fa, fb, geom) = scene_pair::<N>(a)?;
    let ws = a.zeroed::<ReconstructorWorkspace<N, N>>()?;
    let out = a.zeroed::<Reconstruction>()?;
    let rec = BiplaneReconstructor::default();
    let r = m.measure("pipeline::reconstruct (128x128 pair)", || {
        rec.reconstruct(black_box(&*fa), black_box(&*fb), &geom, ws, &NoClock, out)
    });
    require(r.ok(), "reconstruct failed")?;
    near_the_curve(out)
}

fn reconstruct_compact(m: &mut Meter, a: &Arena) -> CheckResult {
    let (fa, fb, geom) = scene_pair::<P>(a)?;
    let ws = a.zeroed::<CompactWorkspace<P, P>>()?;
    let out = a.zeroed::<Reconstruction>()?;
    let rec = BiplaneReconstructor::default();
    let r = m.measure("pipeline::reconstruct_compact (256x256 pair)", || {
        rec.reconstruct_compact(black_box(&*fa), black_box(&*fb), &geom, ws, &NoClock, out)
    });
    require(r.ok(), "reconstruct_compact failed")?;
    near_the_curve(out)
}

/// At least one branch of more than 100 points, within 0.3 mm of the scene's curve on average.
fn near_the_curve(out: &Reconstruction) -> CheckResult {
    ensure!(out.num_branches() > 0, "no branch");
    let pts = out.all_points();
    ensure!(pts.len() > 100, "too few points");
    let mut sum = 0.0;
    for p in pts {
        let x = nalgebra::Point3::new(
            f64::from(p.x_mm[0]),
            f64::from(p.x_mm[1]),
            f64::from(p.x_mm[2]),
        );
        sum += scenes::distance_to_curve(&x);
    }
    ensure!(
        sum / (pts.len() as f64) < 0.3,
        "mean distance to the curve above 0.3 mm"
    );
    Ok(())
}

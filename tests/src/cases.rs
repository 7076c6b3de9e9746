//! Simulated cases (`vesselnav_hal_sim::phantom::case`) as the pipeline takes them: the two
//! frames and the two true masks at the pipeline size, the geometry, and the true centerline.

use vesselnav_core::config::{PIPELINE_HEIGHT as H, PIPELINE_WIDTH as W};
use vesselnav_core::geometry::BiplaneGeometry;
use vesselnav_core::image::{Image, Mask};
use vesselnav_drivers::heap::boxed_zeroed;
use vesselnav_firmware_host::centerline::Branch;
use vesselnav_hal_sim::phantom::case::{generate, Case, CaseParams};
use vesselnav_hal_sim::phantom::tree::Kind;

/// The simulated case of `kind` and `seed` at the pipeline size.
pub fn case(kind: Kind, seed: u64) -> Case {
    generate(&CaseParams::new(kind, seed, W)).expect("simulated case")
}

/// The case's two frames (views A and B).
pub fn frames(c: &Case) -> [Box<Image<u16, W, H>>; 2] {
    c.frame.views.clone().map(|v| {
        let mut img = boxed_zeroed::<Image<u16, W, H>>();
        img.copy_from_slice(&v).expect("pipeline-size frame");
        img
    })
}

/// The case's two true vessel masks (views A and B).
pub fn masks(c: &Case) -> [Box<Mask<W, H>>; 2] {
    c.frame.masks.clone().map(|m| {
        let mut mask = boxed_zeroed::<Mask<W, H>>();
        mask.copy_from_slice(&m).expect("pipeline-size mask");
        mask
    })
}

/// The case's biplane geometry.
pub fn geometry(c: &Case) -> BiplaneGeometry {
    let [a, b] = *c.cameras();
    BiplaneGeometry { a, b }
}

/// The case's whole true centerline, branch by branch.
pub fn truth(c: &Case) -> Vec<Branch> {
    c.tree
        .branches
        .iter()
        .map(|b| Branch {
            points: b.points.iter().map(|p| [p.x, p.y, p.z]).collect(),
            radii: Vec::new(),
        })
        .collect()
}

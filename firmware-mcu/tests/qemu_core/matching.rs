//! `core::shape_context` and `core::assignment` on the MCU: the matching step's building blocks.

use crate::scenes;
use core::hint::black_box;
use vesselnav_core::assignment::AssignmentWorkspace;
use vesselnav_core::shape_context::{self, ShapeContextParams, ShapeContexts};
use vesselnav_firmware_mcu::{ensure, require, Arena, Check, CheckResult, Meter};

pub const CHECKS: &[Check] = &[
    Check::new("shape_context::compute", shape_contexts),
    Check::new("assignment::solve", assignment),
];

fn shape_contexts(m: &mut Meter, a: &Arena) -> CheckResult {
    let mut pts = [[0.0f32; 2]; scenes::SKELETON_POINTS];
    let mut moved = [[0.0f32; 2]; scenes::SKELETON_POINTS];
    let n = scenes::skeleton_points(&mut pts, 0.0, 0.0);
    scenes::skeleton_points(&mut moved, -7.0, 3.0);
    let params = ShapeContextParams::default();
    let sa = a.zeroed::<ShapeContexts>()?;
    let sb = a.zeroed::<ShapeContexts>()?;
    let r = m.measure("shape_context::compute (300 points, 64 reference)", || {
        shape_context::compute(black_box(&pts[..n]), &pts[..n], &params, sa)
    });
    require(r.ok(), "shape_context::compute failed")?;
    let r = shape_context::compute(&moved[..n], &moved[..n], &params, sb);
    require(r.ok(), "shape_context::compute (shifted) failed")?;
    ensure!(sa.len() == n);
    // Shape contexts are translation invariant: a whole-pixel shift changes no count.
    for i in 0..n {
        ensure!(sa.counts(i) == sb.counts(i), "a shifted descriptor differs");
    }
    let c = m.measure("shape_context::chi_square", || {
        shape_context::chi_square(black_box(&*sa), 5, black_box(&*sb), 5)
    });
    ensure!(c == 0.0);
    Ok(())
}

fn assignment(m: &mut Meter, a: &Arena) -> CheckResult {
    let ws = a.zeroed::<AssignmentWorkspace>()?;
    let optimum = scenes::assignment_problem(ws);
    let total = m.measure("AssignmentWorkspace::solve (128x128)", || ws.solve());
    let total = require(total.ok(), "solve failed")?;
    ensure!(
        (total - optimum).abs() < 1e-9,
        "total differs from the known optimum"
    );
    for r in 0..scenes::ASSIGNMENT_SIDE {
        ensure!(
            ws.col_of_row(r) == Some(scenes::optimal_column(r)),
            "a row got the wrong column"
        );
    }
    Ok(())
}

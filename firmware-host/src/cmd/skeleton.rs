//! `vesselnav skeleton --image IN.png --out DIR` (or `--mask MASK.png`): the vessel skeleton and
//! its graph for one view, with files a person can look at.
//!
//! The view is segmented by the vesselness chain of `segment` (or a given mask is used), at the
//! pipeline size; the mask is skeletonized and turned into the skeleton graph. Written to `DIR`:
//! - `mask.png`: the vessel mask at the input's size (255 vessel);
//! - `skeleton.png`: the skeleton mapped back to the input's size (its graph edges drawn as
//!   one-pixel lines between the mapped pixel centres);
//! - `overlay.png`: the view (or the mask) in gray, enlarged, with every graph edge in its own
//!   colour, end points green, junctions red and loop anchors blue;
//! - `paths.csv`: `path,index,u,v,start_kind,end_kind`, one row per path point in input pixels
//!   (the paths matching consumes: the graph edges, joined through vessel crossings).

use crate::cmd::segment::Chain2d;
use crate::error::{cli_err, CliResult};
use crate::imageio::{mask_to_size, read_pipeline_mask, write_png_rgb, write_png_u8, GrayImage};
use std::fmt::Write as _;
use std::path::PathBuf;
use vesselnav_core::config::{PIPELINE_HEIGHT as PH, PIPELINE_WIDTH as PW};
use vesselnav_core::graph::{
    build, CrossingParams, CrossingStats, GraphStats, GraphWorkspace, SkeletonGraph,
};
use vesselnav_core::image::Mask;
use vesselnav_core::paths::{NodeKind, PathSet};
use vesselnav_core::skeleton::{skeletonize, SkeletonParams, SkeletonStats, SkeletonWorkspace};
use vesselnav_drivers::heap::boxed_zeroed;

/// Arguments of `skeleton`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Input view: 8/16-bit grayscale PNG or TIFF, vessels dark (segmented as by `segment`).
    #[arg(long, required_unless_present = "mask", conflicts_with = "mask")]
    pub image: Option<PathBuf>,
    /// A vessel mask to skeletonize instead of segmenting a view (nonzero = vessel, any size).
    #[arg(long)]
    pub mask: Option<PathBuf>,
    /// Output folder (created if needed).
    #[arg(long)]
    pub out: PathBuf,
    /// Spurs shorter than this many pixels (pipeline size) are pruned.
    #[arg(long, default_value_t = SkeletonParams::DEFAULT.spur_len)]
    pub spur_len: usize,
    /// Skeleton pieces shorter than this many pixels are removed.
    #[arg(long, default_value_t = SkeletonParams::DEFAULT.min_component_len)]
    pub min_len: usize,
    /// Mask holes of at most this many pixels are filled before thinning (0: none).
    #[arg(long, default_value_t = SkeletonParams::DEFAULT.max_hole_area)]
    pub max_hole: usize,
    /// Segmentation overrides, among them the expected vessel widths (defaults: the library's).
    #[command(flatten)]
    pub tune: crate::cmd::eval_seg::Tune,
}

/// The skeleton of one view at the pipeline size, with its graph and paths.
pub struct ViewSkeleton {
    /// The vessel mask that was skeletonized.
    pub mask: Box<Mask<PW, PH>>,
    /// The skeleton.
    pub skeleton: Box<Mask<PW, PH>>,
    /// The skeleton graph.
    pub graph: Box<SkeletonGraph>,
    /// The paths matching gets: one per graph edge, joined through vessel crossings.
    pub paths: Box<PathSet>,
    /// What skeletonization did.
    pub skeleton_stats: SkeletonStats,
    /// What the graph holds.
    pub graph_stats: GraphStats,
    /// The crossings the paths run through.
    pub crossing_stats: CrossingStats,
}

/// Skeletonizes `mask` and builds its graph and paths.
pub fn skeleton_of(mask: Box<Mask<PW, PH>>, params: &SkeletonParams) -> CliResult<ViewSkeleton> {
    let mut skeleton = boxed_zeroed::<Mask<PW, PH>>();
    let mut ws = boxed_zeroed::<SkeletonWorkspace<PW, PH>>();
    let skeleton_stats = skeletonize(&mask, &mut skeleton, params, &mut ws)
        .map_err(|e| cli_err(format!("skeleton: {e}")))?;
    let mut graph = boxed_zeroed::<SkeletonGraph>();
    let mut gws = boxed_zeroed::<GraphWorkspace<PW, PH>>();
    let graph_stats = build(&skeleton, &mut graph, &mut gws)
        .map_err(|e| cli_err(format!("skeleton graph: {e}")))?;
    let mut paths = Box::new(PathSet::new());
    let crossing_stats = graph
        .to_paths_through_crossings(&CrossingParams::DEFAULT, &mut paths)
        .map_err(|e| cli_err(format!("skeleton paths: {e}")))?;
    Ok(ViewSkeleton {
        mask,
        skeleton,
        graph,
        paths,
        skeleton_stats,
        graph_stats,
        crossing_stats,
    })
}

/// Maps a pipeline pixel centre to the input's pixel coordinates.
fn to_input(p: [u16; 2], w: usize, h: usize) -> [f32; 2] {
    let sx = w as f32 / PW as f32;
    let sy = h as f32 / PH as f32;
    [
        (f32::from(p[0]) + 0.5) * sx - 0.5,
        (f32::from(p[1]) + 0.5) * sy - 0.5,
    ]
}

/// Calls `put(x, y)` for the pixels of the segment from `a` to `b` (both rounded, both included).
fn segment(a: [f32; 2], b: [f32; 2], mut put: impl FnMut(i64, i64)) {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let n = dx.abs().max(dy.abs()).ceil().max(1.0) as i64;
    for t in 0..=n {
        let f = t as f32 / n as f32;
        put(
            (a[0] + f * dx).round() as i64,
            (a[1] + f * dy).round() as i64,
        );
    }
}

const PALETTE: [[u8; 3]; 8] = [
    [255, 200, 0],
    [0, 200, 255],
    [255, 80, 200],
    [140, 255, 60],
    [255, 140, 40],
    [160, 120, 255],
    [0, 255, 170],
    [255, 255, 120],
];

fn node_colour(k: NodeKind) -> [u8; 3] {
    match k {
        NodeKind::Endpoint => [0, 230, 0],
        NodeKind::Junction => [255, 0, 0],
        NodeKind::Other => [40, 90, 255],
    }
}

/// Draws the overlay: `gray` (input size) enlarged by `scale` with the mask tinted blue, the
/// edges and the nodes.
fn overlay(
    v: &ViewSkeleton,
    gray: &[u8],
    mask: &[u8],
    (w, h): (usize, usize),
    scale: usize,
) -> Vec<u8> {
    let (ow, oh) = (w * scale, h * scale);
    let mut rgb = vec![0u8; ow * oh * 3];
    for y in 0..oh {
        for x in 0..ow {
            let i = (y / scale) * w + x / scale;
            let g = gray[i] / 2 + 40;
            let c = if mask[i] > 0 {
                [g / 2, g / 2 + 20, g.saturating_add(60)]
            } else {
                [g, g, g]
            };
            rgb[(y * ow + x) * 3..(y * ow + x) * 3 + 3].copy_from_slice(&c);
        }
    }
    let mut put = |x: i64, y: i64, c: [u8; 3]| {
        if x >= 0 && y >= 0 && (x as usize) < ow && (y as usize) < oh {
            let i = (y as usize * ow + x as usize) * 3;
            rgb[i..i + 3].copy_from_slice(&c);
        }
    };
    let s = scale as f32;
    let to_overlay = |p: [u16; 2]| {
        let q = to_input(p, w, h);
        [(q[0] + 0.5) * s - 0.5, (q[1] + 0.5) * s - 0.5]
    };
    for e in 0..v.graph.num_edges() {
        let c = PALETTE[e % PALETTE.len()];
        for pair in v.graph.edge_points(e).windows(2) {
            segment(to_overlay(pair[0]), to_overlay(pair[1]), |x, y| {
                put(x, y, c)
            });
        }
    }
    let r = (scale as i64 + 1).max(2);
    for n in 0..v.graph.num_nodes() {
        let Some(p) = v.graph.node_pos(n) else {
            continue;
        };
        let c = node_colour(v.graph.node_kind(n));
        let q = to_overlay(p);
        let (cx, cy) = (q[0].round() as i64, q[1].round() as i64);
        for dy in -r..=r {
            for dx in -r..=r {
                if dx * dx + dy * dy <= r * r {
                    put(cx + dx, cy + dy, c);
                }
            }
        }
    }
    rgb
}

fn kind_name(k: NodeKind) -> &'static str {
    match k {
        NodeKind::Endpoint => "endpoint",
        NodeKind::Junction => "junction",
        NodeKind::Other => "other",
    }
}

/// Runs `skeleton`.
pub fn run(args: &Args) -> CliResult {
    let params = SkeletonParams {
        spur_len: args.spur_len,
        min_component_len: args.min_len,
        max_hole_area: args.max_hole,
        ..SkeletonParams::DEFAULT
    };
    let (w, h, mask, view) = match (&args.image, &args.mask) {
        (Some(img), _) => {
            let view = GrayImage::read(img)?;
            let mut chain = Chain2d::new();
            args.tune.apply(&mut chain);
            chain.run(&view)?;
            let mut mask = boxed_zeroed::<Mask<PW, PH>>();
            mask.copy_from(&chain.mask);
            (view.width, view.height, mask, Some(view))
        }
        (None, Some(m)) => {
            let (w, h, mask) = read_pipeline_mask(m)?;
            (w, h, mask, None)
        }
        (None, None) => return Err(cli_err("give --image or --mask")),
    };
    let v = skeleton_of(mask, &params)?;
    std::fs::create_dir_all(&args.out)
        .map_err(|e| cli_err(format!("cannot create {}: {e}", args.out.display())))?;

    let mask_in = mask_to_size(&v.mask, w, h);
    write_png_u8(&args.out.join("mask.png"), w, h, &mask_in)?;

    let mut skel_in = vec![0u8; w * h];
    let mut csv = String::from("path,index,u,v,start_kind,end_kind\n");
    for e in 0..v.paths.num_paths() {
        let [a, b] = v.paths.ends(e);
        // Path points are the skeleton's integer pixels (before refinement).
        let pts: Vec<[u16; 2]> = v
            .paths
            .path(e)
            .iter()
            .map(|p| [p[0] as u16, p[1] as u16])
            .collect();
        for (i, &p) in pts.iter().enumerate() {
            let q = to_input(p, w, h);
            let _ = writeln!(
                csv,
                "{e},{i},{:.2},{:.2},{},{}",
                q[0],
                q[1],
                kind_name(a),
                kind_name(b)
            );
        }
        for pair in pts.windows(2) {
            segment(to_input(pair[0], w, h), to_input(pair[1], w, h), |x, y| {
                if x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h {
                    skel_in[y as usize * w + x as usize] = 255;
                }
            });
        }
    }
    for n in 0..v.graph.num_nodes() {
        if let Some(p) = v.graph.node_pos(n) {
            let q = to_input(p, w, h);
            let (x, y) = (q[0].round() as usize, q[1].round() as usize);
            if x < w && y < h {
                skel_in[y * w + x] = 255;
            }
        }
    }
    write_png_u8(&args.out.join("skeleton.png"), w, h, &skel_in)?;
    std::fs::write(args.out.join("paths.csv"), csv)
        .map_err(|e| cli_err(format!("cannot write paths.csv: {e}")))?;

    let gray = match &view {
        Some(view) => view.to_u8(),
        None => vec![0; w * h],
    };
    let scale = (768 / w.max(h).max(1)).clamp(1, 4);
    let rgb = overlay(&v, &gray, &mask_in, (w, h), scale);
    write_png_rgb(&args.out.join("overlay.png"), w * scale, h * scale, &rgb)?;

    let (s, g, c) = (v.skeleton_stats, v.graph_stats, v.crossing_stats);
    println!(
        "{}: skeleton {} px (thinning {} iterations{}, {} spurs pruned in {} rounds{}, {} short pieces \
         removed, {} holes filled); graph {} end points, {} junctions, {} loops, {} edges; {} paths \
         through {} crossings",
        args.out.display(),
        s.pixels,
        s.thin_iterations,
        if s.thin_capped { ", capped" } else { "" },
        s.spurs_removed,
        s.prune_rounds,
        if s.prune_capped { ", capped" } else { "" },
        s.components_removed,
        s.holes_filled,
        g.endpoints,
        g.junctions,
        g.loops,
        g.edges,
        c.paths,
        c.crossings + c.bridged
    );
    if g.edges == 0 {
        println!("no vessel skeleton found");
    }
    Ok(())
}

#[cfg(test)]
#[path = "skeleton_tests.rs"]
mod tests;

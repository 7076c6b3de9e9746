//! The per-view 2D chain on 256×256 views: each step and the whole chain (midway equalisation,
//! field of view, enhancement, vesselness segmentation; then also thinning, pruning and the
//! skeleton graph). `tools/bench_chain2d.py` times the
//! scikit-image / OpenCV equivalents on the same synthetic view.

use criterion::{criterion_group, criterion_main, Criterion};
use std::hint::black_box;
use vesselnav_core::components::{remove_small, ComponentsWorkspace};
use vesselnav_core::enhance::{enhance, EnhanceParams, EnhanceWorkspace};
use vesselnav_core::equalize::{midway_pair, EqualizeWorkspace};
use vesselnav_core::graph::{build, GraphWorkspace, SkeletonGraph};
use vesselnav_core::guided::{guided_filter, GuidedWorkspace};
use vesselnav_core::image::{ImageF32, ImageU16, Mask};
use vesselnav_core::paths::PathSet;
use vesselnav_core::refine::measure_widths;
use vesselnav_core::segment::{
    field_of_view_outside, FovParams, Segmenter, VesselnessParams, VesselnessSegmenter,
    VesselnessWorkspace,
};
use vesselnav_core::skeleton::{skeletonize, SkeletonParams, SkeletonWorkspace};
use vesselnav_core::threshold::{hysteresis, multi_otsu, Histogram, HysteresisWorkspace};
use vesselnav_core::vesselness::{frangi, HessianWorkspace};

const N: usize = 256;

/// The synthetic view of `tools/bench_chain2d.py` (same formula): a bright, sloping background,
/// a dark curved vessel with two branches, hash noise; 16-bit, vessels dark.
fn view(shift: f32) -> Box<ImageU16<N, N>> {
    let mut img = Box::new(ImageU16::filled(0));
    for y in 0..N {
        for x in 0..N {
            let (xf, yf) = (x as f32, y as f32);
            let mut v = 0.55 + 0.25 * xf / N as f32 + 0.1 * yf / N as f32 + shift;
            let c = 128.0 + 40.0 * (yf / 40.0).sin();
            let d0 = (xf - c).abs();
            let d1 = (yf - 0.5 * xf - 20.0).abs() / 1.118;
            let d2 = (yf + 0.7 * xf - 300.0).abs() / 1.221;
            v -= 0.25 * (-d0 * d0 / (2.0 * 3.0 * 3.0)).exp();
            v -= 0.18 * (-d1 * d1 / (2.0 * 1.8 * 1.8)).exp();
            v -= 0.15 * (-d2 * d2 / (2.0 * 1.2 * 1.2)).exp();
            let h = ((y * N + x) as u32).wrapping_mul(2_654_435_761);
            v += 0.04 * (h as f32 / u32::MAX as f32 - 0.5);
            img.set(x, y, (v.clamp(0.0, 1.0) * 65_535.0) as u16);
        }
    }
    img
}

/// The buffers and workspaces of one view's chain, and the chain itself, run by the benches of
/// the whole chain and once before any bench for their inputs.
struct ViewChain {
    eq_ws: Box<EqualizeWorkspace>,
    ea: Box<ImageF32<N, N>>,
    eb: Box<ImageF32<N, N>>,
    dark: Box<Mask<N, N>>,
    scratch: Box<Mask<N, N>>,
    comps: Box<ComponentsWorkspace<N, N>>,
    en_ws: Box<EnhanceWorkspace<N, N>>,
    enhanced: Box<ImageF32<N, N>>,
    seg_ws: Box<VesselnessWorkspace<N, N>>,
    skel: Box<Mask<N, N>>,
    sk_ws: Box<SkeletonWorkspace<N, N>>,
    graph: Box<SkeletonGraph>,
    g_ws: Box<GraphWorkspace<N, N>>,
    ep: EnhanceParams,
    sp: VesselnessParams,
    fp: FovParams,
}

impl ViewChain {
    fn new() -> Self {
        Self {
            eq_ws: Box::new(EqualizeWorkspace::new()),
            ea: Box::new(ImageF32::filled(0.0)),
            eb: Box::new(ImageF32::filled(0.0)),
            dark: Box::new(Mask::filled(false)),
            scratch: Box::new(Mask::filled(false)),
            comps: Box::new(ComponentsWorkspace::new()),
            en_ws: Box::new(EnhanceWorkspace::new()),
            enhanced: Box::new(ImageF32::filled(0.0)),
            seg_ws: Box::new(VesselnessWorkspace::new()),
            skel: Box::new(Mask::filled(false)),
            sk_ws: Box::new(SkeletonWorkspace::new()),
            graph: Box::new(SkeletonGraph::new()),
            g_ws: Box::new(GraphWorkspace::new()),
            ep: EnhanceParams::new(),
            sp: VesselnessParams::new(),
            fp: FovParams::new(),
        }
    }

    /// View `a`, equalised with `b`, to its vessel mask: equalisation, field of view,
    /// enhancement, vesselness segmentation.
    fn segment(&mut self, a: &ImageU16<N, N>, b: &ImageU16<N, N>, mask: &mut Mask<N, N>) {
        midway_pair(a, b, &mut self.ea, &mut self.eb, &mut self.eq_ws).unwrap();
        field_of_view_outside(
            &self.ea,
            &self.fp,
            &mut self.dark,
            &mut self.scratch,
            &mut *self.comps,
            &mut self.seg_ws.outside_fov,
        );
        enhance(&self.ea, &mut self.enhanced, &self.ep, &mut self.en_ws).unwrap();
        VesselnessSegmenter {
            params: self.sp,
            ws: &mut self.seg_ws,
        }
        .segment(&self.enhanced, mask)
        .unwrap();
    }

    /// The mask's skeleton, graph and paths.
    fn paths(&mut self, mask: &Mask<N, N>, paths: &mut PathSet) {
        skeletonize(
            mask,
            &mut self.skel,
            &SkeletonParams::DEFAULT,
            &mut self.sk_ws,
        )
        .unwrap();
        build(&self.skel, &mut self.graph, &mut self.g_ws).unwrap();
        self.graph.to_paths(paths).unwrap();
    }
}

fn bench(c: &mut Criterion) {
    let a = view(0.0);
    let b = view(0.05);
    let mut ch = ViewChain::new();
    let mut hess = Box::new(HessianWorkspace::<N, N>::new());
    let mut resp = Box::new(ImageF32::<N, N>::filled(0.0));
    let mut mask = Box::new(Mask::<N, N>::filled(false));
    let mut gws = Box::new(GuidedWorkspace::<N, N>::new());
    let mut hyst = Box::new(HysteresisWorkspace::<N, N>::new());
    let mut paths = Box::new(PathSet::new());

    // Every bench's input made here, before any bench runs (a filter on the command line skips
    // the benches it does not name, so none may rely on an earlier one's output): the chain's
    // vesselness response, mask and paths of the first view.
    let mut chain_mask = Box::new(Mask::<N, N>::filled(false));
    ch.segment(&a, &b, &mut chain_mask);
    frangi(&ch.enhanced, &ch.sp.frangi, &mut hess, &mut resp).unwrap();
    let mut width_paths = Box::new(PathSet::new());
    ch.paths(&chain_mask, &mut width_paths);
    // The output of the benches of the guided filter and frangi.
    let mut bench_out = Box::new(ImageF32::<N, N>::filled(0.0));

    let mut g = c.benchmark_group("chain2d_256");
    g.bench_function("midway_pair (two views)", |bn| {
        bn.iter(|| midway_pair(black_box(&a), &b, &mut ch.ea, &mut ch.eb, &mut ch.eq_ws).unwrap())
    });
    g.bench_function("field_of_view", |bn| {
        bn.iter(|| {
            field_of_view_outside(
                black_box(&ch.ea),
                &ch.fp,
                &mut ch.dark,
                &mut ch.scratch,
                &mut *ch.comps,
                &mut mask,
            )
        })
    });
    g.bench_function("guided_filter r8", |bn| {
        bn.iter(|| guided_filter(black_box(&ch.ea), &ch.eb, 8, 1e-3, &mut gws, &mut bench_out))
    });
    g.bench_function("enhance", |bn| {
        bn.iter(|| enhance(black_box(&ch.ea), &mut ch.enhanced, &ch.ep, &mut ch.en_ws).unwrap())
    });
    g.bench_function("frangi 4 scales", |bn| {
        bn.iter(|| {
            frangi(
                black_box(&ch.enhanced),
                &ch.sp.frangi,
                &mut hess,
                &mut bench_out,
            )
            .unwrap()
        })
    });
    let mut hist = Histogram::new();
    g.bench_function("multi_otsu 3 classes", |bn| {
        bn.iter(|| {
            hist.from_image(black_box(&resp), None).unwrap();
            let mut t = [0.0f32; 2];
            multi_otsu(&hist, &mut t).unwrap();
            t
        })
    });
    g.bench_function("hysteresis + remove_small", |bn| {
        bn.iter(|| {
            hysteresis(black_box(&resp), 0.1, 0.3, &mut hyst, &mut mask);
            remove_small(&mut mask, 40, &mut *ch.comps)
        })
    });
    g.bench_function("segment (vesselness segmenter)", |bn| {
        bn.iter(|| {
            let mut s = VesselnessSegmenter {
                params: ch.sp,
                ws: &mut ch.seg_ws,
            };
            s.segment(black_box(&ch.enhanced), &mut mask).unwrap()
        })
    });
    // Equalisation is shared by the two views of a pair: half of it per view is charged by
    // equalising the view with itself.
    g.bench_function("whole chain per view", |bn| {
        bn.iter(|| ch.segment(black_box(&a), &a, &mut mask))
    });
    g.bench_function("whole chain per view with skeleton and graph", |bn| {
        bn.iter(|| {
            ch.segment(black_box(&a), &a, &mut mask);
            ch.paths(&mask, &mut paths);
        })
    });
    // On the paths and mask of the chain (the matching's width cue).
    g.bench_function("measure_widths", |bn| {
        bn.iter(|| measure_widths(black_box(&mut width_paths), &chain_mask))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

//! `vesselnav segment --image IN.png --out MASK.png [--method vesselness|net] [--model PATH]`: the
//! vessel mask of one view, as an 8-bit PNG (255 vessel, 0 background) of the input's size.

use crate::error::{cli_err, CliResult};
use crate::imageio::{mask_to_size, write_png_u8, GrayImage};
use crate::net::NetSegmenter;
use std::path::PathBuf;
use vesselnav_core::components::ComponentsWorkspace;
use vesselnav_core::config::{PIPELINE_HEIGHT as PH, PIPELINE_WIDTH as PW};
use vesselnav_core::enhance::{enhance, EnhanceParams, EnhanceWorkspace};
use vesselnav_core::equalize::{midway_pair, EqualizeWorkspace};
use vesselnav_core::image::{ImageF32, Mask};
use vesselnav_core::segment::{
    field_of_view_outside, FovParams, Segmenter, VesselnessParams, VesselnessSegmenter,
    VesselnessWorkspace,
};
use vesselnav_drivers::heap::boxed_zeroed;
use vesselnav_drivers::net_segment::NetParams;

/// Segmentation methods.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Method {
    /// Model-free multiscale Hessian vesselness with Otsu thresholds and hysteresis.
    #[default]
    Vesselness,
    /// The trained lightweight MultiResUNet through ONNX Runtime (see models/MODEL.md).
    Net,
}

/// Arguments of `segment`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Input view: 8/16-bit grayscale (or RGB) PNG or TIFF, vessels dark.
    #[arg(long)]
    pub image: PathBuf,
    /// Output mask: 8-bit PNG of the input's size, 255 vessel.
    #[arg(long)]
    pub out: PathBuf,
    /// Segmentation method.
    #[arg(long, value_enum, default_value_t = Method::Vesselness)]
    pub method: Method,
    /// ONNX model of `--method net` (default: the bundled models/lightweight.onnx).
    #[arg(long, value_name = "PATH")]
    pub model: Option<PathBuf>,
    /// Network post-processing overrides (`--method net`).
    #[command(flatten)]
    pub net: NetTune,
    /// Also write the enhanced view (pipeline size) to this PNG.
    #[arg(long)]
    pub enhanced: Option<PathBuf>,
    /// Parameter overrides, among them the expected vessel widths (defaults: the library's).
    #[command(flatten)]
    pub tune: crate::cmd::eval_seg::Tune,
}

/// Overrides of the network segmenter's post-processing.
#[derive(clap::Args, Debug, Default, Clone, Copy)]
pub struct NetTune {
    /// Vessel probability that seeds the mask (hysteresis high).
    #[arg(long)]
    pub net_high: Option<f32>,
    /// Vessel probability down to which the mask grows from the seeds (hysteresis low).
    #[arg(long)]
    pub net_low: Option<f32>,
    /// Smallest kept component of the network's mask, pixels.
    #[arg(long)]
    pub net_min_component: Option<usize>,
}

impl NetTune {
    /// The network parameters with the overrides applied.
    pub fn params(&self) -> NetParams {
        let d = NetParams::new();
        NetParams {
            high: self.net_high.unwrap_or(d.high),
            low: self
                .net_low
                .unwrap_or(self.net_high.map_or(d.low, |h| h.min(d.low))),
            min_component_px: self.net_min_component.unwrap_or(d.min_component_px),
            ..d
        }
    }
}

/// The per-view 2D chain at the pipeline size, with its workspaces on the heap (reused across
/// views): midway equalisation, enhancement, field of view and segmentation (vesselness, or the
/// network when [`Chain2d::net`] is set).
pub struct Chain2d {
    /// Enhancement parameters.
    pub enhance: EnhanceParams,
    /// Segmentation parameters.
    pub segment: VesselnessParams,
    /// Field-of-view parameters.
    pub fov: FovParams,
    eq_ws: Box<EqualizeWorkspace>,
    en_ws: Box<EnhanceWorkspace<PW, PH>>,
    seg_ws: Box<VesselnessWorkspace<PW, PH>>,
    comps: Box<ComponentsWorkspace<PW, PH>>,
    dark: Box<Mask<PW, PH>>,
    fov_scratch: Box<Mask<PW, PH>>,
    /// The equalised view of the last call.
    pub equalized: Box<ImageF32<PW, PH>>,
    /// The enhanced view of the last call.
    pub enhanced: Box<ImageF32<PW, PH>>,
    /// The vessel mask of the last call.
    pub mask: Box<Mask<PW, PH>>,
    scratch: Box<ImageF32<PW, PH>>,
    /// The network segmenter; `None`: vesselness.
    pub net: Option<Box<NetSegmenter>>,
}

impl Default for Chain2d {
    fn default() -> Self {
        Self::new()
    }
}

impl Chain2d {
    /// The chain with default parameters.
    pub fn new() -> Self {
        Self {
            enhance: EnhanceParams::new(),
            segment: VesselnessParams::new(),
            fov: FovParams::new(),
            eq_ws: boxed_zeroed(),
            en_ws: boxed_zeroed(),
            seg_ws: boxed_zeroed(),
            comps: boxed_zeroed(),
            dark: boxed_zeroed(),
            fov_scratch: boxed_zeroed(),
            equalized: boxed_zeroed(),
            enhanced: boxed_zeroed(),
            mask: boxed_zeroed(),
            scratch: boxed_zeroed(),
            net: None,
        }
    }

    /// The chain with the network segmenter of `model` (the bundled model when `None`).
    pub fn with_net(model: Option<&std::path::Path>, params: NetParams) -> CliResult<Self> {
        Ok(Self {
            net: Some(crate::net::load(model, params)?),
            ..Self::new()
        })
    }

    /// The vesselness response of the last view run without the network (normalised to
    /// `[0, 1]` inside the field of view).
    pub fn vesselness_response(&self) -> &ImageF32<PW, PH> {
        &self.seg_ws.response
    }

    /// Pixels outside the field of view found on the last view.
    pub fn outside_fov(&self) -> &Mask<PW, PH> {
        &self.seg_ws.outside_fov
    }

    /// Runs the chain on one view (equalised on its own) into [`Chain2d::mask`].
    pub fn run(&mut self, view: &GrayImage) -> CliResult {
        let raw = view.to_pipeline_u16();
        midway_pair(
            &raw,
            &raw,
            &mut self.equalized,
            &mut self.scratch,
            &mut self.eq_ws,
        )
        .map_err(|e| cli_err(format!("equalisation: {e}")))?;
        field_of_view_outside(
            &self.equalized,
            &self.fov,
            &mut self.dark,
            &mut self.fov_scratch,
            &mut *self.comps,
            &mut self.seg_ws.outside_fov,
        );
        enhance(
            &self.equalized,
            &mut self.enhanced,
            &self.enhance,
            &mut self.en_ws,
        )
        .map_err(|e| cli_err(format!("enhancement: {e}")))?;
        let result = match &mut self.net {
            Some(net) => {
                net.outside_fov.copy_from(&self.seg_ws.outside_fov);
                net.segment(&self.enhanced, &mut self.mask)
            }
            None => VesselnessSegmenter {
                params: self.segment,
                ws: &mut self.seg_ws,
            }
            .segment(&self.enhanced, &mut self.mask),
        };
        result.map_err(|e| cli_err(format!("segmentation: {e}")))
    }
}

/// Runs `segment`.
pub fn run(args: &Args) -> CliResult {
    let view = GrayImage::read(&args.image)?;
    let mut chain = match args.method {
        Method::Vesselness => Chain2d::new(),
        Method::Net => Chain2d::with_net(args.model.as_deref(), args.net.params())?,
    };
    args.tune.apply(&mut chain);
    chain.run(&view)?;
    let out = mask_to_size(&chain.mask, view.width, view.height);
    write_png_u8(&args.out, view.width, view.height, &out)?;
    if let Some(p) = &args.enhanced {
        crate::imageio::write_png_unit_f32(p, PW, PH, chain.enhanced.as_slice())?;
    }
    let n = out.iter().filter(|&&v| v > 0).count();
    println!(
        "{}: {} vessel pixels of {} ({:.1}%)",
        args.out.display(),
        n,
        out.len(),
        100.0 * n as f64 / out.len() as f64
    );
    Ok(())
}

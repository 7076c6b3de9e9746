//! The network segmenter: a trained ONNX model (paper A's lightweight MultiResUNet, see
//! `models/MODEL.md`) run through ONNX Runtime, behind core's [`Segmenter`] trait.
//!
//! ONNX Runtime is loaded at run time (ort's `load-dynamic`) from the `libonnxruntime.so.*` that
//! the PyPI `onnxruntime` wheel ships; [`find_runtime`] says where it is looked for. One session
//! is created when the segmenter is built, with a single intra-op thread by default, and the input
//! and output tensors are allocated once and reused for every view.
//!
//! Per view: the enhanced view (vessels bright, `[0, 1]`) is quantised to the 8-bit steps the
//! network was trained on, the network gives vessel logits, their sigmoid is the vessel
//! probability ([`OrtSegmenter::probability`]), and the mask is its hysteresis threshold (pixels
//! above `low` connected to pixels above `high`) inside the field of view, without components
//! below a size.

use crate::heap::boxed_zeroed;
use ort::memory::Allocator;
use ort::session::{HasSelectedOutputs, OutputSelector, RunOptions, Session};
use ort::value::Tensor;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use vesselnav_core::components::{remove_small, ComponentsWorkspace};
use vesselnav_core::image::{ImageF32, Mask};
use vesselnav_core::segment::{field_of_view_outside, FovParams, SegmentError, Segmenter};
use vesselnav_core::threshold::{hysteresis, HysteresisWorkspace};

/// The environment variable naming the ONNX Runtime library file.
pub const RUNTIME_ENV: &str = "ORT_DYLIB_PATH";

/// The one line that says how to install the runtime.
pub const RUNTIME_FIX: &str =
    "run tools/setup.sh (installs onnxruntime==1.32.0 into ./venv) or set ORT_DYLIB_PATH to its libonnxruntime.so.*";

/// Errors of building an [`OrtSegmenter`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum NetError {
    /// No ONNX Runtime library was found or it did not load.
    Runtime(String),
    /// The model file is missing or ONNX Runtime refused it.
    Model(String),
    /// The model's input or output is not one `(1, 1, H, W)` float tensor each.
    Shape(String),
    /// A parameter is out of range (see [`NetParams`]).
    BadParams,
}

impl std::fmt::Display for NetError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Runtime(e) => write!(f, "ONNX Runtime unavailable ({e}): {RUNTIME_FIX}"),
            Self::Model(e) => write!(f, "segmentation model: {e}"),
            Self::Shape(e) => write!(f, "segmentation model: {e}"),
            Self::BadParams => f.write_str("network segmenter parameter out of range"),
        }
    }
}

impl std::error::Error for NetError {}

/// Parameters of [`OrtSegmenter`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NetParams {
    /// Vessel probability that seeds the mask (hysteresis high). Default 0.5 (the network's own
    /// decision).
    pub high: f32,
    /// Vessel probability down to which the mask grows from the seeds (hysteresis low), at most
    /// `high`. Default 0.5 (no growth; set lower to keep faint vessel ends).
    pub low: f32,
    /// Components smaller than this are removed, pixels. Default 10 (paper A's small-region
    /// threshold).
    pub min_component_px: usize,
    /// ONNX Runtime intra-op threads. Default 1 (one core; the other runs the other view).
    pub threads: usize,
}

impl NetParams {
    /// The documented defaults.
    pub const fn new() -> Self {
        Self {
            high: 0.5,
            low: 0.5,
            min_component_px: 10,
            threads: 1,
        }
    }

    fn valid(&self) -> bool {
        self.high > 0.0 && self.high < 1.0 && self.low > 0.0 && self.low <= self.high
    }
}

impl Default for NetParams {
    fn default() -> Self {
        Self::new()
    }
}

/// Where ONNX Runtime is looked for: `ORT_DYLIB_PATH` if it names a file, else the newest
/// `venv/lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so.*` under the current
/// folder or any folder above the running program (the repository's `./venv` from
/// `tools/setup.sh`, whatever its Python version). `None` when none exists.
pub fn find_runtime() -> Option<PathBuf> {
    let named = std::env::var_os(RUNTIME_ENV).map(PathBuf::from);
    if let Some(p) = named.as_ref().filter(|p| p.is_file()) {
        return Some(p.clone());
    }
    let mut roots: Vec<PathBuf> = Vec::new();
    if let Ok(cwd) = std::env::current_dir() {
        roots.push(cwd);
    }
    if let Ok(exe) = std::env::current_exe() {
        roots.extend(exe.ancestors().skip(1).map(Path::to_path_buf));
    }
    // A named file that is missing is reported as such when nothing else is found.
    roots
        .iter()
        .find_map(|r| runtime_in_venv(&r.join("venv")))
        .or(named)
}

fn runtime_in_venv(venv: &Path) -> Option<PathBuf> {
    let mut found: Vec<PathBuf> = std::fs::read_dir(venv.join("lib"))
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .map(|py| py.join("site-packages/onnxruntime/capi"))
        .filter_map(|capi| std::fs::read_dir(capi).ok())
        .flatten()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("libonnxruntime.so."))
        })
        .collect();
    found.sort();
    found.pop()
}

static ENVIRONMENT: OnceLock<Result<ort::environment::Environment, String>> = OnceLock::new();

/// The process's ONNX Runtime environment, loading the library on first use.
pub fn environment() -> Result<&'static ort::environment::Environment, NetError> {
    ENVIRONMENT
        .get_or_init(|| {
            let path = find_runtime().ok_or_else(|| "library not found".to_owned())?;
            if !path.exists() {
                return Err(format!("{} does not exist", path.display()));
            }
            let builder = ort::init_from(&path).map_err(|e| format!("{}: {e}", path.display()))?;
            builder.build().map_err(|e| e.to_string())
        })
        .as_ref()
        .map_err(|e| NetError::Runtime(e.clone()))
}

/// Whether ONNX Runtime can be loaded here.
pub fn runtime_available() -> bool {
    environment().is_ok()
}

/// Where a model comes from.
#[derive(Debug, Clone, Copy)]
pub enum ModelSource<'a> {
    /// An ONNX file.
    File(&'a Path),
    /// ONNX bytes (a model built into the program).
    Bytes(&'a [u8]),
}

/// The network segmenter of `W`×`H` views.
pub struct OrtSegmenter<const W: usize, const H: usize> {
    /// Post-processing parameters.
    pub params: NetParams,
    /// Pixels outside the field of view (never vessel); all false: none.
    pub outside_fov: Box<Mask<W, H>>,
    /// The vessel probability of the last view.
    pub probability: Box<ImageF32<W, H>>,
    /// Wall-clock time of the last view's inference (quantisation, network, sigmoid).
    pub last_inference: std::time::Duration,
    session: Session,
    input: Tensor<f32>,
    options: RunOptions<HasSelectedOutputs>,
    hyst: Box<HysteresisWorkspace<W, H>>,
    comps: Box<ComponentsWorkspace<W, H>>,
    fov_dark: Box<Mask<W, H>>,
    fov_scratch: Box<Mask<W, H>>,
}

fn model_err(e: impl std::fmt::Display) -> NetError {
    NetError::Model(e.to_string())
}

impl<const W: usize, const H: usize> OrtSegmenter<W, H> {
    /// Loads the runtime (once per process) and the model, and allocates the tensors.
    pub fn new(model: ModelSource<'_>, params: NetParams) -> Result<Self, NetError> {
        if !params.valid() || params.threads == 0 {
            return Err(NetError::BadParams);
        }
        let env = environment()?;
        if let ModelSource::File(p) = model {
            if !p.is_file() {
                return Err(NetError::Model(format!(
                    "{} not found (give --model PATH or rebuild with the bundled models/lightweight.onnx)",
                    p.display()
                )));
            }
        }
        let mut builder = Session::builder(env)
            .map_err(model_err)?
            .with_intra_threads(params.threads)
            .map_err(model_err)?
            .with_inter_threads(1)
            .map_err(model_err)?
            .with_deterministic_compute(true)
            .map_err(model_err)?;
        let session = match model {
            ModelSource::File(p) => builder
                .commit_from_file(p)
                .map_err(|e| NetError::Model(format!("{}: {e}", p.display())))?,
            ModelSource::Bytes(b) => builder.commit_from_memory(b).map_err(model_err)?,
        };
        if session.inputs().len() != 1 || session.outputs().len() != 1 {
            return Err(NetError::Shape(format!(
                "expected one input and one output, found {} and {}",
                session.inputs().len(),
                session.outputs().len()
            )));
        }
        let shape = [1usize, 1, H, W];
        let input = Tensor::<f32>::new(&Allocator::default(), shape).map_err(model_err)?;
        let output = Tensor::<f32>::new(&Allocator::default(), shape).map_err(model_err)?;
        let out_name = session.outputs()[0].name().to_owned();
        let options = RunOptions::new().map_err(model_err)?.with_outputs(
            OutputSelector::no_default()
                .with(&out_name)
                .preallocate(&out_name, output),
        );
        let mut s = Self {
            params,
            outside_fov: boxed_zeroed(),
            probability: boxed_zeroed(),
            last_inference: std::time::Duration::ZERO,
            session,
            input,
            options,
            hyst: boxed_zeroed(),
            comps: boxed_zeroed(),
            fov_dark: boxed_zeroed(),
            fov_scratch: boxed_zeroed(),
        };
        // One run at build time: a model that does not take (1, 1, H, W) fails here, not on the
        // first view.
        s.infer()
            .map_err(|e| NetError::Shape(format!("does not run on 1x1x{H}x{W}: {e}")))?;
        Ok(s)
    }

    /// Finds the field of view's surround on the equalised view (vessels dark) into
    /// [`Self::outside_fov`], as the model-free segmenter does.
    pub fn set_field_of_view(&mut self, equalized: &ImageF32<W, H>, params: &FovParams) {
        field_of_view_outside(
            equalized,
            params,
            &mut self.fov_dark,
            &mut self.fov_scratch,
            &mut *self.comps,
            &mut self.outside_fov,
        );
    }

    /// Runs the network on the input tensor into [`Self::probability`].
    fn infer(&mut self) -> Result<(), String> {
        let outputs = self
            .session
            .run_with_options(ort::inputs![&self.input], &self.options)
            .map_err(|e| e.to_string())?;
        let (shape, logits) = outputs[0]
            .try_extract_tensor::<f32>()
            .map_err(|e| e.to_string())?;
        if logits.len() != W * H {
            return Err(format!("output shape {shape:?}"));
        }
        for (p, &z) in self.probability.as_mut_slice().iter_mut().zip(logits) {
            *p = 1.0 / (1.0 + (-z).exp());
        }
        Ok(())
    }

    /// Runs the network only: [`Self::probability`] of `enhanced`, no threshold.
    pub fn predict(&mut self, enhanced: &ImageF32<W, H>) -> Result<(), SegmentError> {
        if enhanced.as_slice().iter().any(|v| !v.is_finite()) {
            return Err(SegmentError::NonFinite);
        }
        let t0 = std::time::Instant::now();
        let (_, data) = self.input.extract_tensor_mut();
        for (d, &v) in data.iter_mut().zip(enhanced.as_slice()) {
            *d = (v.clamp(0.0, 1.0) * 255.0).round() / 255.0;
        }
        // The session was checked to run at build time; a failure now is the runtime's.
        let r = self.infer().map_err(|_| SegmentError::Backend);
        self.last_inference = t0.elapsed();
        r
    }
}

impl<const W: usize, const H: usize> Segmenter<W, H> for OrtSegmenter<W, H> {
    fn segment(
        &mut self,
        enhanced: &ImageF32<W, H>,
        mask: &mut Mask<W, H>,
    ) -> Result<(), SegmentError> {
        mask.fill(false);
        if !self.params.valid() {
            return Err(SegmentError::BadParams);
        }
        self.predict(enhanced)?;
        for (p, &out) in self
            .probability
            .as_mut_slice()
            .iter_mut()
            .zip(self.outside_fov.as_slice())
        {
            if out {
                *p = 0.0;
            }
        }
        hysteresis(
            &self.probability,
            self.params.low,
            self.params.high,
            &mut self.hyst,
            mask,
        );
        remove_small(mask, self.params.min_component_px, &mut *self.comps);
        Ok(())
    }
}

#[cfg(test)]
#[path = "net_segment_tests.rs"]
mod tests;

//! The instruction set of the vesselness filter's loops, chosen at run time.
//!
//! The crate builds for its target's baseline (SSE2 on x86-64), so one binary runs on any
//! x86-64. The multiscale vesselness filter ([`crate::vesselness`]), about half of a view's 2D
//! chain, is compiled a second time for AVX2 and runs that way when the CPU has it: detected once
//! per process through `cpufeatures`, which also checks that the operating system saves the wide
//! registers. Both ways give the same bits: Rust does not contract a multiply and an add into a
//! fused multiply-add unless asked, so only the width of the vectors changes, and every sum runs
//! in the same order. `tests` in [`crate::vesselness`] compare the two on the segmenter's
//! parameters. On other targets (the MCU among them) only the baseline exists.

/// Whether the target has vector units for loops written as lanes (x86-64, AArch64). Where it
/// has none (the Cortex-M4F), such a loop costs loads and stores for nothing, and the scalar form
/// of the same sums runs instead (the same bits either way).
pub(crate) const VECTOR_LANES: bool = cfg!(any(target_arch = "x86_64", target_arch = "aarch64"));

/// The instruction set the vesselness filter runs with in this process.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum VectorPath {
    /// The target's baseline (SSE2 on x86-64).
    Baseline,
    /// 256-bit AVX2 vectors (x86-64 CPUs that have them).
    Avx2,
}

impl VectorPath {
    /// A short lower-case name (`"baseline"`, `"avx2"`), for logs and timing reports.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Baseline => "baseline",
            Self::Avx2 => "avx2",
        }
    }
}

/// The instruction set of [`crate::vesselness`]'s loops in this process (the same on every call).
pub fn vector_path() -> VectorPath {
    match Isa::detect() {
        Isa::Baseline => VectorPath::Baseline,
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2(_) => VectorPath::Avx2,
    }
}

/// A loop's instruction set; [`Isa::Avx2`] holds the proof that the CPU has it.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Isa {
    Baseline,
    #[cfg(target_arch = "x86_64")]
    Avx2(Avx2),
}

/// Proof that this CPU and its operating system support AVX2: only [`Isa::detect`] makes one, so
/// a function compiled with `#[target_feature(enable = "avx2")]` that takes it is sound to call.
#[cfg(target_arch = "x86_64")]
#[derive(Debug, Clone, Copy)]
pub(crate) struct Avx2(());

#[cfg(target_arch = "x86_64")]
cpufeatures::new!(avx2_cpu, "avx2");

impl Isa {
    /// The widest instruction set of this CPU that the crate has loops for (cached after the
    /// first call; a build for a CPU with AVX2, `-C target-cpu=x86-64-v3`, needs no detection).
    #[inline]
    pub(crate) fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        if avx2_cpu::get() {
            return Self::Avx2(Avx2(()));
        }
        Self::Baseline
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reported path agrees with the CPU (`std`'s own detection, in the tests).
    #[test]
    fn the_reported_path_is_the_cpus() {
        #[cfg(target_arch = "x86_64")]
        let expected = if std::is_x86_feature_detected!("avx2") {
            VectorPath::Avx2
        } else {
            VectorPath::Baseline
        };
        #[cfg(not(target_arch = "x86_64"))]
        let expected = VectorPath::Baseline;
        assert_eq!(vector_path(), expected);
        assert_eq!(vector_path(), vector_path());
    }
}

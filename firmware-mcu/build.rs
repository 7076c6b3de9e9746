//! Puts `memory.x` on the linker's search path and links with cortex-m-rt's `link.x`.
use std::{env, fs, path::PathBuf};

fn main() {
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    fs::copy("memory.x", out.join("memory.x")).expect("copy memory.x");
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=memory.x");
    println!("cargo:rerun-if-changed=build.rs");
    // `rustc-link-arg`, not `-arg-bins`: the test image needs the vector table too (else QEMU
    // reports a lockup at reset).
    println!("cargo:rustc-link-arg=-Tlink.x");
}

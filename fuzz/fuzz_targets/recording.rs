//! The recording parser: an arbitrary manifest over a folder of valid frames; the harness is
//! `vesselnav_firmware_host::fuzzing::recording` (see there for what must hold).
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::PathBuf;
use std::sync::OnceLock;

fn scratch() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        std::env::temp_dir().join(format!("vesselnav-fuzz-recording-{}", std::process::id()))
    })
}

fuzz_target!(|data: &[u8]| {
    vesselnav_firmware_host::fuzzing::run_target("recording", data, scratch());
});

//! The XA DICOM input path (header, geometry, pixel data, calibration) on arbitrary bytes; the harness is
//! `vesselnav_firmware_host::fuzzing::dicom_input` (see there for what must hold).
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::PathBuf;
use std::sync::OnceLock;

fn scratch() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        std::env::temp_dir().join(format!("vesselnav-fuzz-dicom_input-{}", std::process::id()))
    })
}

fuzz_target!(|data: &[u8]| {
    vesselnav_firmware_host::fuzzing::run_target("dicom_input", data, scratch());
});

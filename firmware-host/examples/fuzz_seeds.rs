//! Writes the fuzz targets' seeds (`vesselnav_firmware_host::fuzzing::seeds`) into
//! `DIR/<target>/`: `cargo run -p vesselnav-firmware-host --example fuzz_seeds -- fuzz/seeds`.

use std::path::PathBuf;
use vesselnav_firmware_host::fuzzing::{seeds, TARGETS};

fn main() {
    let Some(dir) = std::env::args_os().nth(1).map(PathBuf::from) else {
        eprintln!("usage: fuzz_seeds DIR");
        std::process::exit(2);
    };
    let scratch = std::env::temp_dir().join(format!("vesselnav-fuzz-seeds-{}", std::process::id()));
    for target in TARGETS {
        let out = dir.join(target);
        for (name, bytes) in seeds(target, &scratch) {
            if let Err(e) =
                std::fs::create_dir_all(&out).and_then(|()| std::fs::write(out.join(&name), bytes))
            {
                eprintln!(
                    "fuzz_seeds: cannot write {}: {e}",
                    out.join(&name).display()
                );
                std::process::exit(1);
            }
        }
        println!("{target}: {}", out.display());
    }
    let _ = std::fs::remove_dir_all(&scratch);
}

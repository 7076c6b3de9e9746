//! Every fuzz target (`fuzz/fuzz_targets/`) on its committed seeds (`fuzz/seeds/<target>/`) and on
//! the inputs of past findings (`fuzz/regressions/<target>/`), through the same entry points as
//! the fuzzer (`vesselnav_firmware_host::fuzzing`): none may panic. This is how CI runs the
//! targets without libFuzzer and a nightly toolchain.

use std::path::{Path, PathBuf};
use vesselnav_firmware_host::fuzzing::{run_target, seeds, TARGETS};

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz")
}

fn files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|rd| rd.filter_map(|e| e.ok()).map(|e| e.path()).collect())
        .unwrap_or_default();
    v.retain(|p| p.is_file());
    v.sort();
    v
}

fn scratch(target: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("fuzz_corpus_{target}"));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn committed_seeds_are_the_built_seeds() {
    for target in TARGETS {
        let dir = fuzz_dir().join("seeds").join(target);
        for (name, bytes) in seeds(target, &scratch(target)) {
            let committed = std::fs::read(dir.join(&name))
                .unwrap_or_else(|e| panic!("{target}/{name}: {e} (rerun the fuzz_seeds example)"));
            // The DICOM writer stamps no time, so every seed is reproducible byte for byte.
            assert!(
                committed == bytes,
                "{target}/{name} differs from the built seed"
            );
        }
    }
}

#[test]
fn every_target_survives_its_seeds_and_regressions() {
    for target in TARGETS {
        let s = scratch(target);
        let mut n = 0;
        for sub in ["seeds", "regressions"] {
            for f in files(&fuzz_dir().join(sub).join(target)) {
                let data = std::fs::read(&f).unwrap();
                run_target(target, &data, &s);
                n += 1;
            }
        }
        assert!(n > 0, "{target}: no committed inputs");
    }
}

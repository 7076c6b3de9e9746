//! Determinism of `reconstruct` and `replay` through the binary: the same inputs give the same
//! output bytes in separate runs (separate processes) and with the two views' chains on one
//! thread or on two (`--threads 1` vs `2`). Only the measured latencies of the replay's report
//! may differ between runs; everything else in it is compared too.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use vesselnav_hal_sim::phantom::case::{generate, CaseParams};
use vesselnav_hal_sim::phantom::sequence::{write_recording, SequenceParams};
use vesselnav_hal_sim::phantom::tree::Kind;

fn tmp(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn vesselnav(args: &[&str]) {
    let out = Command::new(env!("CARGO_BIN_EXE_vesselnav"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "vesselnav {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Every file of `dir` (not recursive) by name.
fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap())
        .filter(|e| e.file_type().unwrap().is_file())
        .map(|e| {
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect()
}

#[test]
fn reconstruct_gives_the_same_bytes_across_runs_and_thread_counts() {
    let d = tmp("determinism_reconstruct");
    let case = d.join("case");
    generate(&CaseParams::new(Kind::Coronary, 2, 256))
        .unwrap()
        .write(&case)
        .unwrap();
    let s = |p: &Path| p.display().to_string();
    let (calib, a, b) = (
        s(&case.join("calib.json")),
        s(&case.join("view_a.png")),
        s(&case.join("view_b.png")),
    );
    let mut outputs = Vec::new();
    for (run, threads) in [(0, "2"), (1, "2"), (2, "1")] {
        let out = d.join(format!("run{run}"));
        std::fs::create_dir_all(&out).unwrap();
        for ext in ["csv", "vtk"] {
            let path = s(&out.join(format!("centerline.{ext}")));
            vesselnav(&[
                "reconstruct",
                "--calib",
                &calib,
                "--view-a",
                &a,
                "--view-b",
                &b,
                "--out",
                &path,
                "--threads",
                threads,
            ]);
        }
        outputs.push(files(&out));
    }
    let csv = &outputs[0]["centerline.csv"];
    assert!(
        csv.iter().filter(|&&c| c == b'\n').count() > 20,
        "a real centerline"
    );
    assert_eq!(outputs[0], outputs[1], "two runs, two threads");
    assert_eq!(outputs[0], outputs[2], "one thread against two");
}

/// `report.json` without the host-measured latency percentiles.
fn report_without_latencies(bytes: &[u8]) -> serde_json::Value {
    let mut v: serde_json::Value = serde_json::from_slice(bytes).unwrap();
    let m = v.as_object_mut().unwrap();
    for k in ["latency_ms", "reconstruct_ms"] {
        assert!(m.remove(k).is_some(), "report has {k}");
    }
    v
}

#[test]
fn replay_gives_the_same_bytes_across_runs_and_thread_counts() {
    let d = tmp("determinism_replay");
    let rec = d.join("rec");
    let seq = SequenceParams {
        frames: 12,
        ..SequenceParams::default()
    };
    write_recording(&CaseParams::new(Kind::Coronary, 4, 256), &seq, &rec).unwrap();
    let mut outputs = Vec::new();
    for (run, threads) in [(0, "2"), (1, "2"), (2, "1")] {
        let out = d.join(format!("run{run}"));
        vesselnav(&[
            "replay",
            &rec.display().to_string(),
            "--out",
            &out.display().to_string(),
            "--faults",
            "drop=0.1,desync=0.1,corrupt=0.1",
            "--seed",
            "3",
            "--threads",
            threads,
        ]);
        let mut f = files(&out);
        let report = report_without_latencies(&f.remove("report.json").unwrap());
        // Each pair's host-measured latency: the frames are the centerlines', the times vary.
        let pairs = String::from_utf8(f.remove("pair_latency.csv").unwrap()).unwrap();
        let frames: Vec<&str> = pairs
            .lines()
            .map(|l| l.split(',').next().unwrap())
            .collect();
        assert_eq!(frames[0], "frame");
        let events = f.remove("events.csv").unwrap();
        assert_eq!(frames.len() - 1, f.len(), "one latency per centerline");
        f.insert("events.csv".into(), events);
        outputs.push((f, report));
    }
    let (centerlines, report) = &outputs[0];
    assert!(centerlines.len() >= 3, "{} centerlines", centerlines.len());
    assert!(
        report["events"].as_u64().unwrap() > 0,
        "faults were injected"
    );
    assert_eq!(outputs[0], outputs[1], "two runs, two threads");
    assert_eq!(outputs[0], outputs[2], "one thread against two");
}

/// Replays a five-frame coronary recording of `seed` three times: without `option`, with it at
/// `default` and at `other`. A flag that reached the matching changes at least one centerline at
/// `other` (measured with the release binary on these seeds); the default changes none.
fn replay_option_reaches_the_matching(
    name: &str,
    seed: u64,
    option: &str,
    default: &str,
    other: &str,
) {
    let d = tmp(name);
    let rec = d.join("rec");
    let seq = SequenceParams {
        frames: 5,
        ..SequenceParams::default()
    };
    write_recording(&CaseParams::new(Kind::Coronary, seed, 256), &seq, &rec).unwrap();
    let centerlines = |name: &str, extra: &[&str]| {
        let out = d.join(name);
        let (rec, out_s) = (rec.display().to_string(), out.display().to_string());
        let mut args = vec!["replay", rec.as_str(), "--out", out_s.as_str()];
        args.extend_from_slice(extra);
        vesselnav(&args);
        let mut f = files(&out);
        f.retain(|k, _| k.starts_with("centerline_"));
        f
    };
    let unset = centerlines("unset", &[]);
    let at_default = centerlines("default", &[option, default]);
    let at_other = centerlines("other", &[option, other]);
    assert!(unset.len() >= 4, "{} centerlines", unset.len());
    assert_eq!(unset, at_default, "{option} {default} is the default");
    let changed = unset
        .iter()
        .filter(|(k, v)| at_other.get(*k) != Some(v))
        .count();
    assert!(changed >= 1, "no centerline changed with {option} {other}");
}

#[test]
fn replays_seed_hypotheses_option_reaches_the_matching() {
    // Frame 3's centerline changes without the seed hypotheses.
    replay_option_reaches_the_matching("replay_seed_hypotheses", 4, "--seed-hypotheses", "3", "0");
}

#[test]
fn replays_orphans_option_reaches_the_matching() {
    // One of the five centerlines changes without the orphan round.
    replay_option_reaches_the_matching("replay_orphans", 5, "--orphans", "true", "false");
}

//! `vesselnav replay` end to end on a simulated 256×256 recording: the host reconstructor on every
//! good pair, faults at the frames the seed chose, outputs identical for the same seed.

use std::path::{Path, PathBuf};
use vesselnav_firmware_host::centerline::read_csv;
use vesselnav_firmware_host::cmd::reconstruct::SegmenterChoice;
use vesselnav_firmware_host::cmd::replay::{run, Args};
use vesselnav_firmware_host::replay::{read_events, PAIR_LATENCY_HEADER};
use vesselnav_hal_sim::phantom::case::CaseParams;
use vesselnav_hal_sim::phantom::sequence::{write_recording, SequenceParams};
use vesselnav_hal_sim::phantom::tree::Kind;

fn tmp(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn args(rec: &Path, out: &Path, seed: u64) -> Args {
    Args {
        recording: rec.to_path_buf(),
        out: out.to_path_buf(),
        realtime: false,
        faults: "drop=0.2,desync=0.2,corrupt=0.1".into(),
        seed,
        threads: 2,
        segmenter: SegmenterChoice::Vesselness,
        model: None,
        seed_hypotheses: None,
        orphans: None,
    }
}

#[test]
fn a_simulated_recording_replays_into_centerlines_and_a_report() {
    let rec_dir = tmp("replay_cmd_rec");
    let seq = SequenceParams {
        frames: 6,
        heart_rate_bpm: 0.0,
        ..SequenceParams::default()
    };
    write_recording(&CaseParams::new(Kind::Phantom, 1, 256), &seq, &rec_dir).unwrap();
    let out = tmp("replay_cmd_out");
    run(&args(&rec_dir, &out, 4)).unwrap();
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let n = |k: &str| report[k].as_u64().unwrap();
    assert_eq!(n("frames"), 6);
    let faults = [
        "dropped",
        "desync",
        "corrupt",
        "late",
        "duplicated",
        "errors",
    ];
    assert_eq!(n("ok") + faults.iter().map(|k| n(k)).sum::<u64>(), 6);
    assert!(n("ok") >= 1, "{report}");
    // Each pair's latency with the reconstruction's stages, which fit inside its host time.
    let pairs = std::fs::read_to_string(out.join("pair_latency.csv")).unwrap();
    let mut lines = pairs.lines();
    assert_eq!(lines.next(), Some(PAIR_LATENCY_HEADER));
    let mut rows = 0;
    for line in lines {
        let v: Vec<f64> = line.split(',').map(|f| f.parse().unwrap()).collect();
        assert_eq!(v.len(), 8, "{line}");
        let (latency, host) = (v[1], v[2]);
        assert!(host > 0.0 && host <= latency, "{line}");
        assert!(v[3..].iter().all(|&t| t >= 0.0), "{line}");
        // Equalisation, the slower view (the two run side by side), matching, triangulation.
        assert!(v[3] + v[4].max(v[5]) + v[6] + v[7] <= host + 0.01, "{line}");
        rows += 1;
    }
    assert_eq!(rows, n("ok"));
    let events = read_events(&out.join("events.csv")).unwrap();
    assert_eq!(events.len() as u64, n("events"));
    let bad: Vec<u64> = events.iter().map(|e| u64::from(e.frame)).collect();
    for k in 0..6u64 {
        let path = out.join(format!("centerline_{k:04}.csv"));
        assert_eq!(path.exists(), !bad.contains(&k), "frame {k}");
        if path.exists() {
            let c = read_csv(&path).unwrap();
            assert!(!c.is_empty() && c.iter().all(|b| !b.points.is_empty()));
        }
    }
    // The same seed gives the same centerlines, byte for byte.
    let again = tmp("replay_cmd_out2");
    run(&args(&rec_dir, &again, 4)).unwrap();
    for k in 0..6u64 {
        let name = format!("centerline_{k:04}.csv");
        assert_eq!(
            std::fs::read(out.join(&name)).ok(),
            std::fs::read(again.join(&name)).ok()
        );
    }
}

/// `--segmenter net` runs the loop on the bundled network: every pair of a clean recording gives a
/// centerline; a missing model is one error naming it.
#[test]
fn the_loop_runs_on_the_network_too() {
    let rec_dir = tmp("replay_net_rec");
    let seq = SequenceParams {
        frames: 3,
        heart_rate_bpm: 0.0,
        ..SequenceParams::default()
    };
    write_recording(&CaseParams::new(Kind::Phantom, 2, 256), &seq, &rec_dir).unwrap();
    let out = tmp("replay_net_out");
    let mut a = args(&rec_dir, &out, 0);
    a.faults = String::new();
    a.segmenter = SegmenterChoice::Net;
    run(&a).unwrap_or_else(|e| panic!("{e}"));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["ok"].as_u64(), Some(3), "{report}");
    for k in 0..3 {
        assert!(
            out.join(format!("centerline_{k:04}.csv")).exists(),
            "frame {k}"
        );
    }
    a.model = Some(rec_dir.join("missing.onnx"));
    let e = run(&a).unwrap_err().to_string();
    assert!(e.contains("missing.onnx") && !e.contains('\n'), "{e}");
}

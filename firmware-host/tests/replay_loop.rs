//! The replay loop over the simulated HAL: faults at their frames, one centerline per good pair,
//! each holding its own frame's result, and counts that add up.

mod common;

use common::{tagged_recording, tmp, TagReader};
use std::collections::BTreeSet;
use vesselnav_core::image::ImageU16;
use vesselnav_firmware_host::centerline::{read_csv, Branch};
use vesselnav_firmware_host::replay::{
    parse_faults, read_events, replay, Latency, LatencyHistogram, Options, Reconstruct,
};

fn opts(spec: &str, seed: u64) -> Options {
    Options {
        realtime: false,
        rates: parse_faults(spec).unwrap(),
        seed,
        progress: false,
    }
}

#[test]
fn every_frame_is_a_centerline_or_one_event_at_its_frame() {
    let rec = tagged_recording("replay_rec_300", 300);
    let out = tmp("replay_out_300");
    let mut recon = TagReader {
        fail: vec![17, 250],
        points: 1,
    };
    let o = opts("drop=0.03,desync=0.03,corrupt=0.03,late=0.02,dup=0.02", 11);
    let r = replay(&rec, &out, &o, &mut recon).unwrap();
    assert_eq!(r.frames, 300);
    assert_eq!(
        r.ok + r.dropped + r.desync + r.corrupt + r.late + r.duplicated + r.errors,
        r.frames
    );
    assert!(
        r.injected.len() >= 10,
        "{} faults injected",
        r.injected.len()
    );
    // Each injected fault is the event of its frame; the failed reconstructions are the others.
    let injected: Vec<(u32, &str)> = r
        .injected
        .iter()
        .map(|f| {
            let outcome = match f.fault {
                "drop" => "dropped",
                "duplicate" => "duplicated",
                other => other,
            };
            (f.frame, outcome)
        })
        .collect();
    let all_events = read_events(&out.join("events.csv")).unwrap();
    assert_eq!(all_events.len(), r.events as usize);
    let events: Vec<(u32, &str)> = all_events
        .iter()
        .filter(|e| e.outcome != "recon_error")
        .map(|e| (e.frame, e.outcome))
        .collect();
    assert_eq!(events, injected);
    let recon_errors: Vec<u32> = all_events
        .iter()
        .filter(|e| e.outcome == "recon_error")
        .map(|e| e.frame)
        .collect();
    let expected: Vec<u32> = [17, 250]
        .into_iter()
        .filter(|f| !injected.iter().any(|i| i.0 == *f))
        .collect();
    assert_eq!(recon_errors, expected);
    for e in all_events.iter().filter(|e| e.outcome == "recon_error") {
        let tag = e.frame;
        assert_eq!(
            e.message,
            format!("no vessel found in frame {tag}, \"tag\" {tag}")
        );
    }
    assert_eq!(r.errors as usize, expected.len());
    // One file per good pair, holding that frame's own result.
    let bad: BTreeSet<u32> = all_events.iter().map(|e| e.frame).collect();
    let mut files = 0;
    for k in 0..300u32 {
        let path = out.join(format!("centerline_{k:04}.csv"));
        if bad.contains(&k) {
            assert!(!path.exists(), "frame {k} has an event and a centerline");
            continue;
        }
        let c = read_csv(&path).unwrap();
        assert_eq!(
            c[0].points[0],
            [f64::from(k), f64::from(k), 0.0],
            "frame {k}"
        );
        files += 1;
    }
    assert_eq!(files, r.ok);
    let l = r.latency_ms;
    assert!(l.p50 >= 5.0 && l.p50 <= l.p99 && l.p99 <= l.max, "{l:?}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    for key in [
        "frames",
        "ok",
        "dropped",
        "desync",
        "corrupt",
        "errors",
        "latency_ms",
    ] {
        assert!(json.get(key).is_some(), "report.json lacks {key}");
    }
    assert_eq!(json["frames"], 300);
}

#[test]
fn the_same_seed_gives_the_same_outputs() {
    let rec = tagged_recording("replay_rec_60", 60);
    let o = opts("drop=0.1,desync=0.1,corrupt=0.1", 5);
    let (o1, o2) = (tmp("replay_out_60a"), tmp("replay_out_60b"));
    let r1 = replay(
        &rec,
        &o1,
        &o,
        &mut TagReader {
            fail: vec![],
            points: 1,
        },
    )
    .unwrap();
    let r2 = replay(
        &rec,
        &o2,
        &o,
        &mut TagReader {
            fail: vec![],
            points: 1,
        },
    )
    .unwrap();
    let events = |dir: &std::path::Path| read_events(&dir.join("events.csv")).unwrap();
    assert_eq!(events(&o1), events(&o2));
    assert_eq!(
        (r1.ok, r1.dropped, r1.desync, r1.corrupt),
        (r2.ok, r2.dropped, r2.desync, r2.corrupt)
    );
    for k in 0..60 {
        let name = format!("centerline_{k:04}.csv");
        assert_eq!(
            std::fs::read(o1.join(&name)).ok(),
            std::fs::read(o2.join(&name)).ok(),
            "{name}"
        );
    }
    let o3 = tmp("replay_out_60c");
    let _r3 = replay(
        &rec,
        &o3,
        &opts("drop=0.1,desync=0.1,corrupt=0.1", 6),
        &mut TagReader {
            fail: vec![],
            points: 1,
        },
    )
    .unwrap();
    assert_ne!(events(&o1), events(&o3), "another seed, other faults");
}

#[test]
fn fault_specs_are_checked() {
    let r = parse_faults("drop=0.1, desync=0.05,corrupt=0,dup=0.01").unwrap();
    assert_eq!(
        (r.drop, r.desync, r.corrupt, r.duplicate),
        (0.1, 0.05, 0.0, 0.01)
    );
    assert!(parse_faults("drop").is_err());
    assert!(parse_faults("drop=x").is_err());
    assert!(parse_faults("drop=1.5").is_err());
    assert!(parse_faults("jitter=0.1").is_err());
    assert!(parse_faults("drop=0.6,corrupt=0.6").is_err());
    assert_eq!(parse_faults("").unwrap(), Default::default());
}

/// The constant-memory histogram gives the nearest-rank percentiles to within its 0.1 % bins,
/// never below them, and the largest value exactly.
#[test]
fn latency_histogram_matches_the_nearest_rank() {
    let mut h = LatencyHistogram::new();
    assert_eq!(h.latency(), Latency::default());
    let mut x = 0x2545_f491_4f6c_dd1du64;
    let v: Vec<f64> = (0..5000)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            5.0 + (x % 100_000) as f64 / 1000.0 * if x.is_multiple_of(97) { 40.0 } else { 1.0 }
        })
        .collect();
    for &ms in &v {
        h.add(ms);
    }
    let (exact, approx) = (Latency::of(&v), h.latency());
    assert_eq!(approx.max, exact.max);
    for (a, e) in [(approx.p50, exact.p50), (approx.p99, exact.p99)] {
        assert!(a >= e && a <= e * 1.001 + 1e-9, "{a} against {e}");
    }
}

#[test]
fn latency_percentiles_use_the_nearest_rank() {
    let v: Vec<f64> = (1..=200).map(f64::from).collect();
    let l = Latency::of(&v);
    assert_eq!((l.p50, l.p99, l.max), (100.0, 198.0, 200.0));
    assert_eq!(Latency::of(&[]), Latency::default());
}

#[test]
fn a_recording_of_another_size_is_refused() {
    let rec = tagged_recording("replay_rec_small", 2);
    struct Big;
    impl Reconstruct<32, 32> for Big {
        fn reconstruct(
            &mut self,
            _: &ImageU16<32, 32>,
            _: &ImageU16<32, 32>,
        ) -> Result<Vec<Branch>, String> {
            Ok(vec![])
        }
    }
    let e = replay(&rec, &tmp("replay_out_small"), &opts("", 0), &mut Big).unwrap_err();
    assert!(e.to_string().contains("16x16"), "{e}");
}

#[test]
fn a_realtime_replay_takes_the_recording_time_and_sees_the_same_faults() {
    let rec = tagged_recording("replay_rec_rt", 12);
    let mut o = opts("drop=0.15,desync=0.15,corrupt=0.15,late=0.1", 2);
    let (sim_out, rt_out) = (tmp("replay_out_rt_sim"), tmp("replay_out_rt"));
    let _sim = replay(
        &rec,
        &sim_out,
        &o,
        &mut TagReader {
            fail: vec![],
            points: 1,
        },
    )
    .unwrap();
    o.realtime = true;
    let t0 = std::time::Instant::now();
    let rt = replay(
        &rec,
        &rt_out,
        &o,
        &mut TagReader {
            fail: vec![],
            points: 1,
        },
    )
    .unwrap();
    let took = t0.elapsed().as_secs_f64();
    // 11 frame periods of 66.667 ms pass before the last trigger.
    assert!(took >= 11.0 * 0.066_667, "{took} s");
    assert!(rt.realtime);
    let outcomes = |dir: &std::path::Path| {
        read_events(&dir.join("events.csv"))
            .unwrap()
            .iter()
            .map(|e| (e.frame, e.outcome))
            .collect::<Vec<_>>()
    };
    // Every fault of the simulated run shows at its frame; on a busy host a poll that wakes up
    // very late can only add a late pair, nothing else.
    let (rt_events, sim_events) = (outcomes(&rt_out), outcomes(&sim_out));
    for e in &sim_events {
        assert!(rt_events.contains(e), "{e:?} missing from {rt_events:?}");
    }
    for e in &rt_events {
        assert!(sim_events.contains(e) || e.1 == "late", "{e:?}");
    }
    assert!(rt.latency_ms.p50 >= 5.0, "{:?}", rt.latency_ms);
}

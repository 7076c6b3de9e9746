//! `serve` against the independent Python controller (`tools/controller_client.py`, pyserial,
//! written from `docs/protocol.md`) through a pseudo-terminal pair. Needs the venv of
//! `tools/setup.sh` (or `VESSELNAV_PYTHON`) with pyserial; skipped with a message otherwise.

mod common;

use common::{tagged_recording, TagReader, N};
use serialport::SerialPort as _;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Duration;
use vesselnav_drivers::link::{Link, StdIo};
use vesselnav_firmware_host::replay::parse_faults;
use vesselnav_firmware_host::serve::{serve, ServeOptions};
use vesselnav_hal_sim::faults::FaultSchedule;

/// The venv's Python when it has pyserial.
fn python_with_pyserial() -> Option<PathBuf> {
    let py = std::env::var_os("VESSELNAV_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../venv/bin/python"))
        });
    let ok = Command::new(&py)
        .args(["-c", "import serial"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        eprintln!(
            "skipped: {} with pyserial not found (run tools/setup.sh or set VESSELNAV_PYTHON)",
            py.display()
        );
    }
    ok.then_some(py)
}

#[test]
fn the_python_controller_runs_vesselnav() {
    let Some(py) = python_with_pyserial() else {
        return;
    };
    let frames = 12;
    let opts = ServeOptions {
        rates: parse_faults("drop=0.15,corrupt=0.15").unwrap(),
        seed: 2,
        ..ServeOptions::default()
    };
    let schedule = FaultSchedule::seeded(&opts.rates, opts.seed, frames).unwrap();
    let rec = tagged_recording("serve_python_rec", frames as usize);
    // VesselNav on the master side; the client opens the slave by its name.
    let (mut master, slave) = serialport::TTYPort::pair().expect("pseudo-terminal pair");
    master.set_timeout(Duration::from_millis(50)).unwrap();
    let path = slave.name().expect("slave name");
    let vesselnav = std::thread::spawn(move || {
        let mut link = Link::new(StdIo(master));
        let mut recon = TagReader {
            fail: vec![],
            points: 20,
        };
        serve::<_, _, N, N>(&mut link, &rec, &opts, &mut recon).unwrap()
    });
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../tools/controller_client.py");
    let out = Command::new(py)
        .args([script, &path, "--frames", &frames.to_string(), "--noise"])
        .stdout(Stdio::piped())
        .output()
        .expect("python runs");
    // The slave is closed only now, so the link stays up while the client runs.
    drop(slave);
    let summary = vesselnav.join().unwrap();
    assert!(out.status.success(), "client failed: {out:?}");
    let lines: Vec<serde_json::Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let ty = |m: &serde_json::Value| m["type"].as_str().unwrap().to_string();
    // Noise, Configure, Arm; then one cycle after another; then the idle status.
    assert_eq!(
        (ty(&lines[0]), lines[0]["code"].as_u64()),
        ("Error".into(), Some(1))
    );
    assert_eq!(
        (ty(&lines[1]), lines[1]["state"].as_u64()),
        ("Status".into(), Some(0))
    );
    assert_eq!(
        (ty(&lines[2]), lines[2]["state"].as_u64()),
        ("Status".into(), Some(2))
    );
    let seqs: Vec<u64> = lines.iter().map(|m| m["seq"].as_u64().unwrap()).collect();
    assert_eq!(seqs, (0..lines.len() as u64).collect::<Vec<_>>());
    let mut at = 3;
    for k in 0..frames {
        let done = &lines[at];
        assert_eq!(
            (ty(done), done["cycle"].as_u64()),
            ("FrameDone".into(), Some(k.into()))
        );
        at += 1;
        if schedule.get(k).is_some() {
            assert_ne!(done["outcome"], 0, "cycle {k}");
            assert_eq!(
                (ty(&lines[at]), lines[at]["code"].as_u64()),
                ("Error".into(), Some(4))
            );
            at += 1;
            continue;
        }
        assert_eq!(done["outcome"], 0, "cycle {k}");
        let mut points = Vec::new();
        for chunk in 0..2 {
            let r = &lines[at];
            assert_eq!(
                (ty(r), r["cycle"].as_u64(), r["chunk"].as_u64()),
                ("Result".into(), Some(k.into()), Some(chunk))
            );
            assert_eq!(r["chunks"], 2);
            points.extend(r["points"].as_array().unwrap().iter().cloned());
            at += 1;
        }
        for (j, p) in points.iter().enumerate() {
            let p: Vec<f64> = p
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            assert_eq!(p, [0.0, j as f64, f64::from(k), f64::from(k), j as f64]);
        }
    }
    let end = &lines[at];
    let ok = frames - schedule.len() as u32;
    assert_eq!(ty(end), "Status");
    assert_eq!(
        (
            end["state"].as_u64(),
            end["cycles"].as_u64(),
            end["ok"].as_u64()
        ),
        (Some(0), Some(frames.into()), Some(ok.into()))
    );
    assert_eq!(at + 1, lines.len());
    assert!(!schedule.is_empty() && ok > 0, "{} faults", schedule.len());
    assert_eq!(
        (summary.cycles, summary.ok, summary.bad_packets),
        (frames, ok, 1)
    );
}

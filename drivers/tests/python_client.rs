//! The controller link against an independent client: `tools/controller_client.py` (Python with
//! pyserial, written from `docs/protocol.md`) on the far end of a pseudo-terminal pair. Needs the
//! venv of `tools/setup.sh` (or `VESSELNAV_PYTHON`) with pyserial; skipped with a message otherwise.

use serialport::SerialPort;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Duration;
use vesselnav_drivers::link::{Link, StdIo};
use vesselnav_drivers::protocol::{
    CenterlinePoint, Configure, ErrorReport, FrameDone, Message, Status,
};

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
fn the_python_controller_understands_vesselnav() {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../tools/controller_client.py");
    let Some(python) = python_with_pyserial() else {
        return;
    };
    let (mut master, slave) = serialport::TTYPort::pair().expect("pseudo-terminal pair");
    master.set_timeout(Duration::from_secs(10)).unwrap();
    let path = slave.name().expect("slave name");
    let child = Command::new(python)
        .args([script, &path, "--frames", "2"])
        .stdout(Stdio::piped())
        .spawn()
        .expect("python3 runs");
    let mut link = Link::new(StdIo(master));

    let configure = link.recv().unwrap();
    assert_eq!(configure.seq, 0);
    assert_eq!(
        configure.message,
        Message::Configure(Configure {
            frame_period_us: 66_667,
            pulse_width_us: 100,
            timeout_us: 66_666,
            max_skew_us: 500,
        })
    );
    let idle = Status {
        state: 0,
        cycles: 0,
        ok: 0,
        faults: 0,
    };
    link.send(&Message::Status(idle)).unwrap();
    let arm = link.recv().unwrap();
    assert_eq!((arm.seq, arm.message), (1, Message::Arm { frames: 2 }));
    link.send(&Message::Status(Status { state: 2, ..idle }))
        .unwrap();
    let points: Vec<CenterlinePoint> = (0..20)
        .map(|i| CenterlinePoint {
            branch: i / 8,
            index: i % 8,
            xyz_mm: [f32::from(i) * 0.5, -1.0, 100.25],
        })
        .collect();
    link.send(&Message::FrameDone(FrameDone {
        cycle: 0,
        outcome: 0,
        latency_us: 5_150,
    }))
    .unwrap();
    assert_eq!(link.send_centerline(0, &points).unwrap(), 2);
    link.send(&Message::FrameDone(FrameDone {
        cycle: 1,
        outcome: 1,
        latency_us: 66_700,
    }))
    .unwrap();
    link.send(&Message::Error(ErrorReport { code: 4, cycle: 1 }))
        .unwrap();
    link.send(&Message::Status(Status {
        state: 0,
        cycles: 2,
        ok: 1,
        faults: 1,
    }))
    .unwrap();

    let out = child.wait_with_output().unwrap();
    drop(slave);
    assert!(out.status.success(), "client failed");
    let lines: Vec<serde_json::Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let types: Vec<&str> = lines.iter().map(|m| m["type"].as_str().unwrap()).collect();
    assert_eq!(
        types,
        [
            "Status",
            "Status",
            "FrameDone",
            "Result",
            "Result",
            "FrameDone",
            "Error",
            "Status"
        ]
    );
    let seqs: Vec<u64> = lines.iter().map(|m| m["seq"].as_u64().unwrap()).collect();
    assert_eq!(seqs, [0, 1, 2, 3, 4, 5, 6, 7]);
    assert_eq!(lines[2]["latency_us"], 5_150);
    let mut got = Vec::new();
    for m in &lines[3..5] {
        for p in m["points"].as_array().unwrap() {
            let p: Vec<f64> = p
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            got.push(p);
        }
    }
    let want: Vec<Vec<f64>> = points
        .iter()
        .map(|p| {
            let [x, y, z] = p.xyz_mm.map(f64::from);
            vec![f64::from(p.branch), f64::from(p.index), x, y, z]
        })
        .collect();
    assert_eq!(got, want);
    assert_eq!(
        (lines[6]["code"].as_u64(), lines[6]["cycle"].as_u64()),
        (Some(4), Some(1))
    );
    assert_eq!(lines[7]["ok"], 1);
}

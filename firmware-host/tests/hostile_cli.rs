//! Hostile inputs to every `vesselnav` command that reads files, through the binary: garbage,
//! empty and truncated PNGs, a PNG claiming a huge size, NaN and infinity in the calibration,
//! images of another size than the calibration's (or than each other), missing files and
//! folders, garbage and truncated DICOM, broken recordings. Each must end with a non-zero exit
//! status (not a panic's 101, not a signal) and exactly one line on stderr, `vesselnav: ...`,
//! with no panic message and no backtrace (`RUST_BACKTRACE=1` is set, so a panic would show one).

use std::path::{Path, PathBuf};
use std::process::Command;
use vesselnav_firmware_host::xa::geometry::XaGeometry;
use vesselnav_firmware_host::xa::write::{write_xa, XaSpec};
use vesselnav_hal_sim::phantom::case::{generate, CaseParams};
use vesselnav_hal_sim::phantom::sequence::{write_recording, SequenceParams};
use vesselnav_hal_sim::phantom::tree::Kind;

fn tmp(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A PNG with this header and a tiny zlib stream of zeros as its only data.
fn png_claiming(width: u32, height: u32, bit_depth: u8) -> Vec<u8> {
    let crc = |bytes: &[u8]| {
        let mut c = 0xFFFF_FFFFu32;
        for &b in bytes {
            c ^= u32::from(b);
            for _ in 0..8 {
                c = if c & 1 != 0 {
                    0xEDB8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
        }
        !c
    };
    let chunk = |kind: &[u8], data: &[u8]| {
        let mut v = (data.len() as u32).to_be_bytes().to_vec();
        let mut body = kind.to_vec();
        body.extend_from_slice(data);
        v.extend_from_slice(&body);
        v.extend_from_slice(&crc(&body).to_be_bytes());
        v
    };
    let mut ihdr = width.to_be_bytes().to_vec();
    ihdr.extend_from_slice(&height.to_be_bytes());
    ihdr.extend_from_slice(&[bit_depth, 0, 0, 0, 0]);
    // zlib: a stored block of 8 zero bytes.
    let idat = [
        0x78, 0x01, 0x01, 0x08, 0x00, 0xF7, 0xFF, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0,
    ];
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    png.extend(chunk(b"IHDR", &ihdr));
    png.extend(chunk(b"IDAT", &idat));
    png.extend(chunk(b"IEND", &[]));
    png
}

/// Pseudo-random bytes (not a valid file of any kind the program reads).
fn garbage(n: usize) -> Vec<u8> {
    let mut x = 0x2545_F491_4F6C_DD1Du64;
    (0..n)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 56) as u8
        })
        .collect()
}

struct Fixture {
    d: PathBuf,
}

impl Fixture {
    fn new() -> Self {
        let d = tmp("hostile_cli");
        generate(&CaseParams::new(Kind::Phantom, 3, 256))
            .unwrap()
            .write(d.join("case"))
            .unwrap();
        let f = Self { d };
        let good_png = std::fs::read(f.p("case/view_a.png")).unwrap();
        f.write("garbage.png", &garbage(3000));
        f.write("empty.png", &[]);
        f.write("truncated.png", &good_png[..good_png.len() / 2]);
        f.write("huge.png", &png_claiming(60_000, 60_000, 16));
        f.write("zero.png", &png_claiming(0, 0, 8));
        image::GrayImage::new(200, 200)
            .save(f.p("small.png"))
            .unwrap();
        image::GrayImage::new(256, 200)
            .save(f.p("wide.png"))
            .unwrap();
        // Calibrations: NaN and infinity in place of a number, out of range, truncated, garbage.
        let calib = std::fs::read_to_string(f.p("case/calib.json")).unwrap();
        let first_number = |with: &str| {
            let i = calib.find("[[").unwrap() + 2;
            let j = i + calib[i..].find([',', ']']).unwrap();
            format!("{}{with}{}", &calib[..i], &calib[j..])
        };
        f.write("nan.json", first_number("NaN").as_bytes());
        f.write("infinity.json", first_number("Infinity").as_bytes());
        f.write("overflow.json", first_number("1e999").as_bytes());
        f.write("truncated.json", &calib.as_bytes()[..calib.len() / 2]);
        f.write("garbage.json", &garbage(500));
        // DICOM: a good 16×16 XA file, then garbage, truncated and JPEG 2000 (unsupported) ones.
        let g = XaGeometry {
            sid_mm: 1000.0,
            sod_mm: 750.0,
            primary_deg: 0.0,
            secondary_deg: 0.0,
            spacing_mm: [0.5; 2],
            fov_rotation_deg: 0,
            fov_flip: false,
        };
        write_xa(
            &f.p("good.dcm"),
            &XaSpec::new(16, 16, vec![vec![100; 256]], g),
        )
        .unwrap();
        let mut j2k = XaSpec::new(16, 16, vec![vec![100; 256]], g);
        j2k.transfer_syntax = "1.2.840.10008.1.2.4.90".into();
        write_xa(&f.p("j2k.dcm"), &j2k).unwrap();
        let dcm = std::fs::read(f.p("good.dcm")).unwrap();
        f.write("truncated.dcm", &dcm[..dcm.len() - 200]);
        f.write("garbage.dcm", &garbage(2000));
        // Recordings: a good one, one whose manifest is garbage, one with a truncated frame, one
        // with a missing frame file.
        let seq = SequenceParams {
            frames: 2,
            heart_rate_bpm: 0.0,
            ..SequenceParams::default()
        };
        write_recording(&CaseParams::new(Kind::Phantom, 3, 256), &seq, f.p("rec")).unwrap();
        for name in ["rec_garbage", "rec_truncated", "rec_missing"] {
            copy_dir(&f.p("rec"), &f.p(name));
        }
        f.write("rec_garbage/recording.json", &garbage(400));
        let frame = f.p("rec_truncated/frames/a_000001.png");
        let bytes = std::fs::read(&frame).unwrap();
        std::fs::write(&frame, &bytes[..bytes.len() / 2]).unwrap();
        std::fs::remove_file(f.p("rec_missing/frames/b_000000.png")).unwrap();
        // Folders: an empty one, one holding only a garbage PNG, a scene with garbage JSON.
        std::fs::create_dir_all(f.p("empty_dir")).unwrap();
        std::fs::create_dir_all(f.p("bad_frames")).unwrap();
        f.write("bad_frames/0001.png", &garbage(1000));
        f.write("bad_frames/1.png", &garbage(1000));
        f.write("bad_frames/1_gt.png", &garbage(1000));
        std::fs::create_dir_all(f.p("bad_scene/frames")).unwrap();
        f.write("bad_scene/intrinsics.json", &garbage(100));
        f.write("bad_scene/seeds.json", b"{");
        f.write("bad_scene/frames/0000.png", &good_png[..100]);
        // Centerlines.
        f.write(
            "nan.csv",
            b"branch,index,x_mm,y_mm,z_mm\n0,0,NaN,1,2\n0,1,1,2,3\n",
        );
        f.write("short.csv", b"branch,index,x_mm\n0,0\n");
        f.write("garbage.vtk", &garbage(800));
        f
    }

    fn p(&self, rel: &str) -> PathBuf {
        self.d.join(rel)
    }

    fn s(&self, rel: &str) -> String {
        self.p(rel).display().to_string()
    }

    fn write(&self, rel: &str, bytes: &[u8]) {
        std::fs::write(self.p(rel), bytes).unwrap();
    }
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), target).unwrap();
        }
    }
}

/// Runs the binary with `args`; checks the exit status and the single stderr line, which must
/// contain `expect` (case-insensitive).
fn refuses(args: &[String], expect: &str) {
    let out = Command::new(env!("CARGO_BIN_EXE_vesselnav"))
        .args(args)
        .env("RUST_BACKTRACE", "1")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    let shown = format!("vesselnav {}: {err:?}", args.join(" "));
    assert_eq!(out.status.code(), Some(1), "{shown}");
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "{shown}");
    assert!(lines[0].starts_with("vesselnav: "), "{shown}");
    for bad in ["panicked", "backtrace", "RUST_BACKTRACE"] {
        assert!(!err.contains(bad), "{shown}");
    }
    assert!(
        lines[0].to_lowercase().contains(&expect.to_lowercase()),
        "expected {expect:?}: {shown}"
    );
}

fn argv(parts: &[&str]) -> Vec<String> {
    parts.iter().map(|s| s.to_string()).collect()
}

#[test]
fn every_file_reading_command_refuses_hostile_input_in_one_line() {
    let f = Fixture::new();
    let calib = f.s("case/calib.json");
    let (va, vb) = (f.s("case/view_a.png"), f.s("case/view_b.png"));
    let out = f.s("out.csv");
    let recon = |c: &str, a: &str, b: &str| {
        argv(&[
            "reconstruct",
            "--calib",
            c,
            "--view-a",
            a,
            "--view-b",
            b,
            "--out",
            &out,
        ])
    };

    // check-calib and reconstruct: the calibration.
    for (file, expect) in [
        ("nan.json", "non-finite"),
        ("infinity.json", "infinity.json"),
        ("overflow.json", "non-finite"),
        ("truncated.json", "truncated.json"),
        ("garbage.json", "garbage.json"),
        ("missing.json", "missing.json"),
    ] {
        refuses(&argv(&["check-calib", "--calib", &f.s(file)]), expect);
        refuses(&recon(&f.s(file), &va, &vb), expect);
    }
    // reconstruct: the images.
    for (file, expect) in [
        ("garbage.png", "garbage.png"),
        ("empty.png", "empty.png"),
        ("truncated.png", "truncated.png"),
        ("huge.png", "huge.png"),
        ("zero.png", "zero.png"),
        ("small.png", "200x200"),
        ("missing.png", "missing.png"),
    ] {
        refuses(&recon(&calib, &f.s(file), &vb), expect);
        refuses(&recon(&calib, &va, &f.s(file)), expect);
    }
    refuses(
        &recon(&calib, &f.s("small.png"), &f.s("wide.png")),
        "200x200",
    );
    refuses(&recon(&calib, &va, &f.s("wide.png")), "256x200");
    // reconstruct and xa-calib: DICOM (xa-calib also reads header dumps, so garbage is neither).
    for (a, b, expect, xa_expect) in [
        ("garbage.dcm", "good.dcm", "garbage.dcm", "DICOM"),
        (
            "good.dcm",
            "truncated.dcm",
            "truncated.dcm",
            "truncated.dcm",
        ),
        ("j2k.dcm", "good.dcm", "JPEG 2000", "JPEG 2000"),
        ("good.dcm", "missing.dcm", "missing.dcm", "missing.dcm"),
    ] {
        let args = argv(&[
            "reconstruct",
            "--dicom-a",
            &f.s(a),
            "--dicom-b",
            &f.s(b),
            "--out",
            &out,
        ]);
        refuses(&args, expect);
        let c = f.s("c.json");
        refuses(
            &argv(&["xa-calib", "--a", &f.s(a), "--b", &f.s(b), "--out", &c]),
            xa_expect,
        );
    }
    // replay: the recording.
    let replay = |rec: &str| argv(&["replay", &f.s(rec), "--out", &f.s("replay_out")]);
    refuses(&replay("no_recording"), "no_recording");
    refuses(&replay("rec_garbage"), "recording.json");
    refuses(&replay("rec_missing"), "b_000000.png");
    refuses(&replay("rec_truncated"), "a_000001.png");
    // segment and skeleton: an image or a mask.
    for file in [
        "garbage.png",
        "truncated.png",
        "empty.png",
        "missing.png",
        "huge.png",
    ] {
        refuses(
            &argv(&["segment", "--image", &f.s(file), "--out", &f.s("m.png")]),
            file,
        );
        refuses(
            &argv(&["skeleton", "--image", &f.s(file), "--out", &f.s("sk")]),
            file,
        );
        refuses(
            &argv(&["skeleton", "--mask", &f.s(file), "--out", &f.s("sk")]),
            file,
        );
    }
    // The folder readers.
    refuses(
        &argv(&[
            "endo-pulse",
            "--frames",
            &f.s("bad_frames"),
            "--out",
            &f.s("ep"),
        ]),
        ".png",
    );
    refuses(
        &argv(&[
            "endo-pulse",
            "--frames",
            &f.s("empty_dir"),
            "--out",
            &f.s("ep"),
        ]),
        "empty_dir",
    );
    refuses(
        &argv(&[
            "endo-pulse",
            "--frames",
            &f.s("missing_dir"),
            "--out",
            &f.s("ep"),
        ]),
        "missing_dir",
    );
    refuses(
        &argv(&[
            "endo-cues",
            "--scene",
            &f.s("bad_scene"),
            "--out",
            &f.s("ec"),
        ]),
        "bad_scene",
    );
    refuses(
        &argv(&[
            "endo-cues",
            "--scene",
            &f.s("missing_dir"),
            "--out",
            &f.s("ec"),
        ]),
        "missing_dir",
    );
    refuses(&argv(&["eval-recon", &f.s("empty_dir")]), "empty_dir");
    refuses(&argv(&["eval-recon", &f.s("missing_dir")]), "missing_dir");
    refuses(&argv(&["eval-seg", "--real", &f.s("bad_frames")]), "1.png");
    refuses(
        &argv(&["eval-seg", "--real", &f.s("empty_dir")]),
        "empty_dir",
    );
    refuses(
        &argv(&["eval-seg", "--cases", &f.s("empty_dir")]),
        "empty_dir",
    );
    refuses(
        &argv(&["eval-seg", "--cases", &f.s("missing_dir")]),
        "missing_dir",
    );
    refuses(&argv(&["eval-endo", &f.s("empty_dir")]), "empty_dir");
    refuses(
        &argv(&[
            "sim-realism",
            "--real",
            &f.s("empty_dir"),
            "--out",
            &f.s("sr"),
        ]),
        "empty_dir",
    );
    refuses(
        &argv(&[
            "sim-realism",
            "--real",
            &f.s("bad_frames"),
            "--out",
            &f.s("sr"),
        ]),
        "1.png",
    );
    refuses(
        &argv(&["xcat-check", "--data", &f.s("missing_dir")]),
        "missing_dir",
    );
    // Centerline and tree files.
    for (file, expect) in [
        ("nan.csv", "non-finite"),
        ("short.csv", "short.csv"),
        ("garbage.vtk", "garbage.vtk"),
        ("missing.csv", "missing.csv"),
    ] {
        refuses(
            &argv(&[
                "compare-centerlines",
                "--reference",
                &f.s(file),
                "--centerline",
                &f.s("nan.csv"),
            ]),
            expect,
        );
        refuses(
            &argv(&[
                "compare-centerlines",
                "--reference",
                &f.s("case/gt_centerline.csv"),
                "--centerline",
                &f.s(file),
            ]),
            expect,
        );
    }
    refuses(
        &argv(&[
            "simulate",
            "--tree",
            &f.s("garbage.vtk"),
            "--out",
            &f.s("simt"),
        ]),
        "garbage.vtk",
    );
    refuses(
        &argv(&[
            "simulate",
            "--tree",
            &f.s("missing.vtk"),
            "--out",
            &f.s("simt"),
        ]),
        "missing.vtk",
    );
}

//! `vesselnav reconstruct` end to end through its library entry: the contract CSV on a simulated
//! case, and one clear error (never a centerline) for mismatched sizes, a NaN or singular
//! calibration and blank frames.

use std::path::{Path, PathBuf};
use vesselnav_firmware_host::centerline::read_csv;
use vesselnav_firmware_host::cmd::reconstruct::{run, Args};
use vesselnav_hal_sim::phantom::case::{generate, CaseParams};
use vesselnav_hal_sim::phantom::tree::Kind;

fn case_dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    generate(&CaseParams::new(Kind::Phantom, 5, 256))
        .expect("case")
        .write(&d)
        .expect("write case");
    d
}

fn args(calib: &Path, a: &Path, b: &Path, out: &Path) -> Args {
    Args::from_files(calib, a, b, out)
}

#[test]
fn writes_the_contract_csv_and_rejects_bad_input() {
    let d = case_dir("reconstruct_cli");
    let (calib, a, b) = (
        d.join("calib.json"),
        d.join("view_a.png"),
        d.join("view_b.png"),
    );
    let out = d.join("centerline.csv");
    let mut ok = args(&calib, &a, &b, &out);
    ok.timings = Some(d.join("timings.json"));
    run(&ok).expect("reconstruction of a phantom case");
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(
        text.starts_with("branch,index,x_mm,y_mm,z_mm\n"),
        "{text:.80}"
    );
    assert!(!read_csv(&out).unwrap().is_empty());
    let t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("timings.json")).unwrap()).unwrap();
    assert!(t["total_ms"].as_f64().unwrap() > 0.0);
    assert!(t["stages"]["matching"].is_number());

    // A view of another size than the calibration's.
    let small = d.join("small.png");
    image::GrayImage::new(200, 200).save(&small).unwrap();
    let e = run(&args(&calib, &small, &b, &d.join("x.csv"))).unwrap_err();
    assert!(e.to_string().contains("200x200"), "{e}");

    // NaN and singular intrinsics.
    let good = std::fs::read_to_string(&calib).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&good).unwrap();
    v["views"][1]["K"] = serde_json::json!([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]]);
    let singular = d.join("singular.json");
    std::fs::write(&singular, v.to_string()).unwrap();
    let e = run(&args(&singular, &a, &b, &d.join("x.csv"))).unwrap_err();
    assert!(e.to_string().contains("view B"), "{e}");
    let nan = d.join("nan.json");
    let fx = v["views"][0]["K"][0][0].to_string();
    std::fs::write(&nan, good.replacen(&fx, "NaN", 1)).unwrap();
    assert!(run(&args(&nan, &a, &b, &d.join("x.csv"))).is_err());

    // Blank frames: an error saying why, and no file.
    let blank = d.join("blank.png");
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_pixel(256, 256, image::Luma([30_000]))
        .save(&blank)
        .unwrap();
    let none = d.join("none.csv");
    let e = run(&args(&calib, &blank, &blank, &none)).unwrap_err();
    assert!(e.to_string().starts_with("no centerline"), "{e}");
    assert!(!none.exists());
}

#[test]
fn set_changes_the_matching_and_refuses_what_it_does_not_know() {
    let d = case_dir("reconstruct_cli_set");
    let (calib, a, b) = (
        d.join("calib.json"),
        d.join("view_a.png"),
        d.join("view_b.png"),
    );
    let plain = d.join("plain.csv");
    run(&args(&calib, &a, &b, &plain)).expect("defaults");
    // Unsmoothed paths: another centerline from the same views.
    let raw = d.join("raw.csv");
    let mut set = args(&calib, &a, &b, &raw);
    set.settings = vec![("smooth_radius".into(), 0.0)];
    run(&set).expect("smooth_radius=0");
    let (p, r) = (
        std::fs::read_to_string(&plain).unwrap(),
        std::fs::read_to_string(&raw).unwrap(),
    );
    assert!(p.starts_with("branch,index,x_mm,y_mm,z_mm\n") && r.starts_with("branch,index,"));
    assert_ne!(p, r, "the setting took no effect");
    // An unknown name, and a value the core refuses: one clear error, no file.
    for (name, value) in [("join_pixels", 12.0), ("join_px", f64::NAN)] {
        let out = d.join(format!("{name}.csv"));
        let mut bad = args(&calib, &a, &b, &out);
        bad.settings = vec![(name.into(), value)];
        let e = run(&bad).unwrap_err().to_string();
        assert!(!e.contains('\n') && !out.exists(), "{name}: {e}");
        if name == "join_pixels" {
            assert!(e.contains("join_pixels"), "{e}");
        }
    }
}

//! `vesselnav simulate` end to end: the case folder and the recording it writes.

use std::path::PathBuf;
use std::process::Command;
use vesselnav_drivers::calib::CalibrationFile;
use vesselnav_hal_sim::recording::Recording;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vesselnav-cli-{}-{name}", std::process::id()));
    std::fs::remove_dir_all(&d).ok();
    d
}

#[test]
fn simulate_writes_a_complete_case_and_recording() {
    let out = tmp("sim");
    let st = Command::new(env!("CARGO_BIN_EXE_vesselnav"))
        .args([
            "simulate", "--kind", "phantom", "--seed", "4", "--size", "96", "--frames", "3",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let calib =
        CalibrationFile::from_json(&std::fs::read_to_string(out.join("calib.json")).unwrap())
            .unwrap();
    assert_eq!(
        (calib.image_width, calib.image_height, calib.views.len()),
        (96, 96, 2)
    );
    for f in ["view_a.png", "view_b.png"] {
        let img = image::open(out.join(f)).unwrap();
        assert!(
            matches!(img, image::DynamicImage::ImageLuma16(_)),
            "{f} is not 16-bit gray"
        );
        assert_eq!((img.width(), img.height()), (96, 96));
    }
    for f in ["mask_a.png", "mask_b.png"] {
        let img = image::open(out.join(f)).unwrap().to_luma8();
        assert!(img.pixels().all(|p| p.0[0] == 0 || p.0[0] == 255));
        assert!(img.pixels().any(|p| p.0[0] == 255), "{f} is empty");
    }
    let gt = std::fs::read_to_string(out.join("gt_centerline.csv")).unwrap();
    assert!(gt.starts_with("branch,index,x_mm,y_mm,z_mm,radius_mm\n") && gt.lines().count() > 100);
    let proj = std::fs::read_to_string(out.join("gt_proj_a.csv")).unwrap();
    assert!(proj.starts_with("branch,index,u_px,v_px,visible\n"));
    assert_eq!(proj.lines().count(), gt.lines().count());
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("case.json")).unwrap()).unwrap();
    assert_eq!(
        info,
        serde_json::json!({"kind": "phantom", "seed": 4, "size": 96})
    );
    let rec = Recording::open(out.join("recording")).unwrap();
    assert_eq!(rec.len(), 3);
    assert_eq!(rec.calibration(), &calib);
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn simulate_rejects_a_bad_tree_file_with_one_line() {
    let out = tmp("bad");
    std::fs::create_dir_all(&out).unwrap();
    let tree = out.join("tree.vtk");
    std::fs::write(&tree, "# vtk DataFile Version 3.0\nt\nASCII\nDATASET POLYDATA\nPOINTS 2 float\n0 0 0 1 1 1\nLINES 1 3\n2 0 1\n").unwrap();
    let st = Command::new(env!("CARGO_BIN_EXE_vesselnav"))
        .args(["simulate", "--tree"])
        .arg(&tree)
        .arg("--out")
        .arg(out.join("case"))
        .output()
        .unwrap();
    assert!(!st.status.success());
    let err = String::from_utf8_lossy(&st.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("radius"), "{err}");
    std::fs::remove_dir_all(&out).ok();
}

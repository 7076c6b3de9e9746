//! `vesselnav skeleton --mask` end to end: the paths it writes are the ones matching gets, so two
//! vessels crossing give two paths, each from tip to tip, not four cut at the crossing.

use std::process::Command;

#[test]
fn two_crossing_vessels_are_two_paths_in_paths_csv() {
    let d = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("skeleton_cli");
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    // A vertical and a horizontal vessel, 5 px wide, crossing in the middle of a 256x256 mask.
    let mut m = image::GrayImage::new(256, 256);
    for i in 40..216 {
        for w in 126..131 {
            m.put_pixel(w, i, image::Luma([255]));
            m.put_pixel(i, w, image::Luma([255]));
        }
    }
    let mask = d.join("mask_in.png");
    m.save(&mask).unwrap();
    let out = d.join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_vesselnav"))
        .args(["skeleton", "--mask"])
        .arg(&mask)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout} {}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        stdout.contains("4 edges; 2 paths through 1 crossings"),
        "{stdout}"
    );
    let csv = std::fs::read_to_string(out.join("paths.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("path,index,u,v,start_kind,end_kind"));
    let mut ends: Vec<Vec<(f32, f32)>> = vec![vec![], vec![]];
    let mut last: Option<(usize, f32, f32)> = None;
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        let (p, u, v): (usize, f32, f32) = (
            f[0].parse().unwrap(),
            f[2].parse().unwrap(),
            f[3].parse().unwrap(),
        );
        assert!(p < 2, "{l}");
        assert_eq!((f[4], f[5]), ("endpoint", "endpoint"), "{l}");
        if f[1] == "0" {
            if let Some((q, lu, lv)) = last {
                ends[q].push((lu, lv));
            }
            ends[p].push((u, v));
        }
        last = Some((p, u, v));
    }
    let (q, lu, lv) = last.unwrap();
    ends[q].push((lu, lv));
    // Each path runs from one end of a vessel to its other end, through the crossing.
    for e in &ends {
        let [a, b] = [e[0], e[1]];
        let straight_v = (a.0 - b.0).abs() < 3.0 && (a.1 - b.1).abs() > 150.0;
        let straight_h = (a.1 - b.1).abs() < 3.0 && (a.0 - b.0).abs() > 150.0;
        assert!(straight_v || straight_h, "{e:?}");
    }
}

use super::*;
use std::path::Path;

fn tmp(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("vesselnav-skeleton-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn args(mask: Option<PathBuf>, image: Option<PathBuf>, out: &Path) -> Args {
    Args {
        image,
        mask,
        out: out.to_path_buf(),
        spur_len: SkeletonParams::DEFAULT.spur_len,
        min_len: SkeletonParams::DEFAULT.min_component_len,
        max_hole: SkeletonParams::DEFAULT.max_hole_area,
        tune: Default::default(),
    }
}

fn write_mask(path: &Path, w: usize, h: usize, f: impl Fn(f32, f32) -> bool) {
    let data: Vec<u8> = (0..w * h)
        .map(|i| {
            if f((i % w) as f32, (i / w) as f32) {
                255
            } else {
                0
            }
        })
        .collect();
    write_png_u8(path, w, h, &data).unwrap();
}

fn near_segment(x: f32, y: f32, a: (f32, f32), b: (f32, f32), r: f32) -> bool {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let t = (((x - a.0) * dx + (y - a.1) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
    let (qx, qy) = (a.0 + t * dx - x, a.1 + t * dy - y);
    qx * qx + qy * qy <= r * r
}

fn read_csv(dir: &Path) -> Vec<(usize, f32, f32, String, String)> {
    let text = std::fs::read_to_string(dir.join("paths.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("path,index,u,v,start_kind,end_kind"));
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (
                f[0].parse().unwrap(),
                f[2].parse().unwrap(),
                f[3].parse().unwrap(),
                f[4].to_string(),
                f[5].to_string(),
            )
        })
        .collect()
}

#[test]
fn y_mask_of_another_size_maps_back() {
    let dir = tmp("y");
    let (w, h) = (400, 300);
    let m = dir.join("in.png");
    let (j, a, b, c) = ((200.0, 150.0), (200.0, 290.0), (40.0, 20.0), (360.0, 20.0));
    write_mask(&m, w, h, |x, y| {
        near_segment(x, y, j, a, 7.0)
            || near_segment(x, y, j, b, 6.0)
            || near_segment(x, y, j, c, 6.0)
    });
    let out = dir.join("out");
    run(&args(Some(m), None, &out)).unwrap();
    for f in ["mask.png", "skeleton.png", "overlay.png"] {
        let g = GrayImage::read(&out.join(f)).unwrap();
        if f == "overlay.png" {
            assert_eq!((g.width % w, g.height % h), (0, 0));
        } else {
            assert_eq!((g.width, g.height), (w, h), "{f}");
        }
    }
    let rows = read_csv(&out);
    let paths = rows.iter().map(|r| r.0).max().unwrap() + 1;
    assert_eq!(paths, 3);
    for p in 0..3 {
        let pts: Vec<_> = rows.iter().filter(|r| r.0 == p).collect();
        let kinds = [pts[0].3.as_str(), pts[0].4.as_str()];
        assert!(
            kinds.contains(&"endpoint") && kinds.contains(&"junction"),
            "{kinds:?}"
        );
        let junction = if kinds[0] == "junction" {
            pts[0]
        } else {
            *pts.last().unwrap()
        };
        let d = ((junction.1 - j.0).powi(2) + (junction.2 - j.1).powi(2)).sqrt();
        assert!(
            d < 8.0,
            "junction at ({}, {}), {d} px from the drawn one",
            junction.1,
            junction.2
        );
        // The tips come back near the drawn tips, in input pixels.
        let tip = if kinds[0] == "endpoint" {
            pts[0]
        } else {
            *pts.last().unwrap()
        };
        let near = [a, b, c]
            .iter()
            .map(|t| ((tip.1 - t.0).powi(2) + (tip.2 - t.1).powi(2)).sqrt())
            .fold(f32::INFINITY, f32::min);
        assert!(
            near < 12.0,
            "tip ({}, {}) {near} px from a drawn tip",
            tip.1,
            tip.2
        );
    }
    let skel = GrayImage::read(&out.join("skeleton.png")).unwrap();
    let on = skel.pixels.iter().filter(|&&v| v > 0).count();
    assert!(on > 300 && on < 900, "{on} skeleton pixels");
}

#[test]
fn bad_masks_are_empty_results_or_errors() {
    let dir = tmp("bad");
    let empty = dir.join("empty.png");
    write_mask(&empty, 256, 256, |_, _| false);
    run(&args(Some(empty), None, &dir.join("o1"))).unwrap();
    assert_eq!(read_csv(&dir.join("o1")).len(), 0);
    let full = dir.join("full.png");
    write_mask(&full, 100, 80, |_, _| true);
    run(&args(Some(full), None, &dir.join("o2"))).unwrap();
    let noise = dir.join("noise.png");
    write_mask(&noise, 256, 256, |x, y| {
        ((x as u32 * 7919 + y as u32 * 104729) ^ 0x5bd1e995).is_multiple_of(3)
    });
    // Noise has too many pieces for the path set: a clear error, or a result.
    if let Err(e) = run(&args(Some(noise), None, &dir.join("o3"))) {
        assert!(e.to_string().contains("capacity"), "{e}");
    }
    let border = dir.join("border.png");
    write_mask(&border, 256, 256, |x, y| {
        near_segment(x, y, (-20.0, 40.0), (300.0, 200.0), 5.0)
    });
    run(&args(Some(border), None, &dir.join("o4"))).unwrap();
    let rows = read_csv(&dir.join("o4"));
    // The vessel leaves the image: the skeleton reaches the border within about its radius.
    let (lo, hi) = rows
        .iter()
        .fold((f32::MAX, f32::MIN), |(l, h), r| (l.min(r.1), h.max(r.1)));
    assert!(lo < 7.0 && hi > 248.0, "{lo} {hi}");
    assert!(run(&args(Some(dir.join("missing.png")), None, &dir.join("o5"))).is_err());
    let text = dir.join("text.png");
    std::fs::write(&text, b"not a png").unwrap();
    assert!(run(&args(Some(text), None, &dir.join("o6"))).is_err());
}

#[test]
fn real_angiogram_end_to_end() {
    let data = match std::env::var_os(crate::xcat::REAL_DATA_ENV) {
        Some(d) => PathBuf::from(d),
        None => Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("..")
            .join(crate::xcat::REAL_DATA),
    };
    let real = data.join("fercer_coronary_angios40/Angios_40_training");
    if !real.is_dir() {
        eprintln!("skipping: real angiograms not found in {}", real.display());
        return;
    }
    let out = tmp("real");
    run(&args(None, Some(real.join("1.png")), &out)).unwrap();
    let rows = read_csv(&out);
    assert!(!rows.is_empty(), "no path on a real angiogram");
    let mask = GrayImage::read(&out.join("mask.png")).unwrap();
    assert_eq!((mask.width, mask.height), (300, 300));
}

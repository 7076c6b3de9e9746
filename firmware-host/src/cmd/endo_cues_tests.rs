//! `endo-cues` on small simulated scenes (160×90 at 10 fps, a 20-frame window): the cues find
//! the hidden vessels and the tissues, and bad input gets one clear line.

use super::*;
use crate::cmd::eval_endo::auc;
use vesselnav_hal_sim::endo::scene::{EndoScene, EndoSceneParams};

const W: usize = 160;
const H: usize = 90;
const N: usize = 20;

fn scene_dir(tag: &str, seconds: f32) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vesselnav_cues_{tag}_{}", std::process::id()));
    let p = EndoSceneParams {
        width: W,
        height: H,
        fps: 10.0,
        ..EndoSceneParams::new(7, seconds)
    };
    EndoScene::new(p)
        .expect("scene")
        .write(&dir)
        .expect("written");
    dir
}

fn args(dir: &Path) -> Args {
    Args {
        scene: dir.to_path_buf(),
        out: dir.join("cues"),
        trees: 10,
        forest_seed: 1,
        radius: 11,
        no_pulsation: false,
        no_tumour: false,
        pulse: PulseArgs::default(),
    }
}

fn err_of(dir: &Path, a: &Args) -> String {
    let scene = SceneDir::open(dir).expect("scene opens");
    match compute::<W, H, N>(&scene, a) {
        Ok(_) => panic!("accepted"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn cues_find_hidden_vessels_and_tissues_on_a_small_scene() {
    let dir = scene_dir("ok", 2.1);
    let a = args(&dir);
    let scene = SceneDir::open(&dir).expect("scene opens");
    let c = compute::<W, H, N>(&scene, &a).expect("cues");
    let labels = image::open(dir.join("labels_gt.png"))
        .unwrap()
        .to_luma8()
        .into_raw();
    let surface = image::open(dir.join("surface_gt.png"))
        .unwrap()
        .to_luma8()
        .into_raw();
    let vessel: Vec<bool> = labels.iter().map(|&l| l == 3 || l == 4).collect();
    let pv = c.p_v.as_ref().expect("pulsation ran");
    let auc = auc(pv.as_slice(), &vessel).expect("both classes");
    let (mut right, mut total) = (0, 0);
    for (i, &s) in surface.iter().enumerate().filter(|(_, &s)| s != 6) {
        let truth = if s == 1 || s == 2 { s } else { 0 };
        right += (c.tissue(i) == truth) as usize;
        total += 1;
    }
    let acc = right as f64 / total as f64;
    println!("160x90: AUC(P_v) {auc:.3}, tissue accuracy {acc:.3}");
    assert!(auc > 0.75, "AUC {auc}");
    assert!(acc > 0.85, "accuracy {acc}");
    write(&a.out, &c).expect("written");
    for f in [
        "p_v.png",
        "p_k.png",
        "p_t.png",
        "tissue.png",
        "overlay.png",
        "cues.json",
    ] {
        assert!(a.out.join(f).exists(), "{f} missing");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_scenes_get_clear_errors() {
    let dir = scene_dir("bad", 1.0);
    let a = args(&dir);
    let e = err_of(&dir, &a);
    assert!(
        e.contains("clip shorter than the pulsation window: 10 frames"),
        "{e}"
    );

    // Appearance alone works on the short clip; seeds then go missing.
    let scene = SceneDir::open(&dir).unwrap();
    let only = Args {
        no_pulsation: true,
        ..a.clone()
    };
    assert!(compute::<W, H, N>(&scene, &only).is_ok());
    let seeds = std::fs::read_to_string(dir.join("seeds.json")).unwrap();
    let no_tumour: Vec<serde_json::Value> = serde_json::from_str::<Vec<serde_json::Value>>(&seeds)
        .unwrap()
        .into_iter()
        .filter(|s| s["label"] != "tumour")
        .collect();
    std::fs::write(
        dir.join("seeds.json"),
        serde_json::to_string(&no_tumour).unwrap(),
    )
    .unwrap();
    let e = err_of(&dir, &only);
    assert!(
        e.contains("missing seeds") && e.contains("no tumour patch"),
        "{e}"
    );
    let lenient = Args {
        no_tumour: true,
        ..only.clone()
    };
    assert!(compute::<W, H, N>(&scene, &lenient).is_ok());
    std::fs::remove_file(dir.join("seeds.json")).unwrap();
    let e = err_of(&dir, &only);
    assert!(e.contains("missing seeds: cannot read"), "{e}");
    std::fs::write(
        dir.join("seeds.json"),
        "[{\"label\": \"kidney\", \"frame\": 0, \"x\": 150, \"y\": 0, \"w\": 20, \"h\": 20}]",
    )
    .unwrap();
    let e = err_of(&dir, &only);
    assert!(e.contains("leaves the 160x90 frame"), "{e}");
    std::fs::write(dir.join("seeds.json"), seeds).unwrap();

    // A frozen frame (a repeat of the one before) and a saturated one, early in the clip.
    let long = scene_dir("bad2", 2.1);
    let f = |i: usize| long.join(format!("frames/{i:06}.png"));
    std::fs::copy(f(0), f(1)).unwrap();
    let e = err_of(&long, &args(&long));
    assert!(e.contains("000001.png") && e.contains("frozen"), "{e}");
    let white = image::RgbImage::from_pixel(W as u32, H as u32, image::Rgb([255, 255, 255]));
    white.save(f(1)).unwrap();
    let e = err_of(&long, &args(&long));
    assert!(e.contains("000001.png") && e.contains("saturated"), "{e}");
    for d in [dir, long] {
        std::fs::remove_dir_all(&d).unwrap();
    }
}

//! Scene tests on small clips: determinism, ground truth, seeds and the folder.

use super::*;

fn small(seed: u64) -> EndoScene {
    EndoScene::new(EndoSceneParams {
        width: 240,
        height: 135,
        ..EndoSceneParams::new(seed, 0.5)
    })
    .expect("scene")
}

#[test]
fn same_seed_same_bytes_other_seed_other_scene() {
    let (a, b, c) = (small(4), small(4), small(5));
    assert_eq!(a.frame(3).rgb, b.frame(3).rgb);
    assert_ne!(a.frame(3).rgb, c.frame(3).rgb);
    assert_ne!(
        a.frame(3).rgb,
        a.frame(4).rgb,
        "noise and motion change every frame"
    );
}

#[test]
fn labels_hold_every_structure_and_vessels_are_hidden_under_fat() {
    let s = small(2);
    let (labels, visible) = s.ground_truth(0);
    let f = s.frame(0);
    for l in 0..=4u8 {
        assert!(labels.contains(&l), "label {l} missing");
    }
    for (i, &l) in labels.iter().enumerate() {
        if l == label::ARTERY || l == label::VEIN {
            assert!(!visible[i], "a vessel pixel is visible");
            assert!(matches!(
                f.surface[i],
                label::FAT | label::TOOL | label::KIDNEY
            ));
        }
        if visible[i] {
            assert_eq!(f.surface[i], l);
        }
    }
}

#[test]
fn fat_over_the_artery_moves_sub_pixel_at_the_heart_rate() {
    let mut p = EndoSceneParams::new(3, 1.0);
    (p.width, p.height, p.noise_sigma, p.tool, p.smoke_from) = (160, 90, 0.0, false, None);
    let s = EndoScene::new(p).expect("scene");
    let a = &s.anatomy;
    // The displacement of the fat at the artery axis, through the renderer's own function.
    let art = &a.vessels[0];
    let mid = art.points[1];
    let z = 120.0;
    let amp: Vec<f32> = (0..60)
        .map(|k| {
            let d = super::super::render::pulsation_at(a, mid, z, k as f32 / 60.0, s.intrinsics.fx);
            (d[0] * d[0] + d[1] * d[1]).sqrt() * s.intrinsics.fx / z
        })
        .collect();
    let peak = amp.iter().copied().fold(0.0, f32::max);
    assert!(
        (peak - art.amp_px).abs() < 0.05 * art.amp_px,
        "peak {peak} px"
    );
}

#[test]
fn seeds_lie_in_their_tissue_and_the_folder_is_complete() {
    let s = small(1);
    let dir = std::env::temp_dir().join(format!("vesselnav_endo_scene_{}", std::process::id()));
    let info = s.write(&dir).expect("written");
    assert_eq!(info.frames, 15);
    let seeds: Vec<SeedPatch> =
        serde_json::from_str(&std::fs::read_to_string(dir.join("seeds.json")).unwrap()).unwrap();
    let (labels0, _) = s.ground_truth(0);
    for name in ["kidney", "tumour", "background"] {
        assert!(seeds.iter().any(|p| p.label == name), "no {name} seed");
    }
    for p in &seeds {
        let want = match p.label.as_str() {
            "kidney" => 1,
            "tumour" => 2,
            _ => 0,
        };
        let l = labels0[(p.y + 10) * 240 + p.x + 10];
        assert!(l == want || (want == 0 && l >= 3), "{p:?} on label {l}");
    }
    for f in [
        "frames/000014.png",
        "intrinsics.json",
        "labels_gt.png",
        "visibility_gt.png",
        "surface_gt.png",
        "init_pose.json",
        "true_pose.json",
        "models/models.json",
        "models/kidney.ply",
        "models/vein.ply",
    ] {
        assert!(dir.join(f).exists(), "{f} missing");
    }
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(EndoScene::new(EndoSceneParams::new(0, -1.0)).is_err());
}

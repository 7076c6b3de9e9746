//! `endo-label` refuses bad models and poses with one clear line, before any cue is computed.

use super::*;
use vesselnav_hal_sim::endo::scene::{EndoScene, EndoSceneParams};

fn scene_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vesselnav_label_{tag}_{}", std::process::id()));
    let p = EndoSceneParams {
        width: 160,
        height: 90,
        fps: 10.0,
        ..EndoSceneParams::new(3, 0.2)
    };
    EndoScene::new(p)
        .expect("scene")
        .write(&dir)
        .expect("written");
    dir
}

fn err_of(dir: &Path) -> String {
    let a = Args {
        scene: dir.to_path_buf(),
        out: dir.join("out"),
        align: AlignArgs {
            rigid: false,
            deform_vessels: false,
            paper_region: false,
            stereo: false,
            iterations: 5,
        },
        no_pulsation: true,
    };
    run(&a).expect_err("must fail").0
}

#[test]
fn bad_models_and_poses_are_refused_clearly() {
    let dir = scene_dir("bad");
    let models = dir.join("models");
    // Modes are solved on the fly when modes.json is absent; the scene's own models load.
    let loaded = load_models(&models).expect("models");
    assert_eq!(loaded.models.count, 4);
    assert!(loaded.modes.iter().all(|m| m.modes.len() == 6));
    // Far out of view.
    std::fs::write(
        dir.join("init_pose.json"),
        r#"{"R": [[1,0,0],[0,1,0],[0,0,1]], "t": [900, 0, 120]}"#,
    )
    .unwrap();
    assert!(err_of(&dir).contains("out of view"));
    std::fs::write(
        dir.join("init_pose.json"),
        r#"{"R": [[1,0,0],[0,1,0],[0,0,1]], "t": [0, 0, -200]}"#,
    )
    .unwrap();
    assert!(err_of(&dir).contains("out of view"));
    // An empty mesh.
    std::fs::write(
        models.join("tumour.ply"),
        "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\n\
         property float z\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n",
    )
    .unwrap();
    let e = err_of(&dir);
    assert!(e.contains("tumour.ply") && e.contains("empty mesh"), "{e}");
    // A non-manifold one: a third face on an edge.
    std::fs::write(
        models.join("tumour.ply"),
        "ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\n\
         property float z\nelement face 3\nproperty list uchar int vertex_indices\nend_header\n\
         0 0 0\n1 0 0\n0 1 0\n0 0 1\n1 1 1\n3 0 1 2\n3 0 1 3\n3 0 1 4\n",
    )
    .unwrap();
    let e = err_of(&dir);
    assert!(e.contains("non-manifold"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_two_grid_alignment_reports_every_level_and_takes_any_level_count() {
    let dir = scene_dir("levels");
    let scene = SceneDir::open(&dir).unwrap();
    let models = load_models(&dir.join("models")).unwrap();
    let init = read_pose(&dir.join("init_pose.json")).unwrap();
    // This short scene has no tumour patch: kidney and other tissue only.
    let mut cue = cue_args(&dir, &dir.join("out"), true);
    cue.no_tumour = true;
    let cues = compute_endo(&scene, &cue).unwrap();
    let view = view_cues(&scene, &cues, None);
    let mut ws = AlignWorkspaces::new();
    for levels in [1, 3, 9] {
        let p = AlignParams {
            levels,
            max_iterations: 3,
            deform: false,
            ..AlignParams::new()
        };
        let (_, rep, _) = run_alignment(&models, &[&view], &init, &p, &mut ws).unwrap();
        let used = levels.clamp(1, ALIGN_MAX_LEVELS);
        // One to three steps per level, the coarse grid's levels counted too.
        assert!(
            (used..=3 * used).contains(&rep.iterations),
            "{levels} levels: {rep:?}"
        );
        assert!(
            rep.initial_energy.is_finite() && rep.energy.is_finite(),
            "{rep:?}"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn vessels_are_one_region_and_keep_their_shape_unless_asked() {
    let dir = scene_dir("regions");
    let loaded = load_models(&dir.join("models")).unwrap();
    let labels: Vec<u8> = loaded.structures.iter().map(|s| s.label).collect();
    assert_eq!(labels, [1, 2, 3, 4]);
    // Kidney and tumour each alone; artery and vein (one pulsation cue) one region.
    let r = regions(&loaded.structures);
    assert!(r[0] != r[1] && r[1] != r[2] && r[0] != r[2]);
    assert_eq!(r[2], r[3]);
    let mut a = AlignArgs {
        rigid: false,
        deform_vessels: false,
        paper_region: false,
        stereo: false,
        iterations: 5,
    };
    let p = params(&a, &loaded.structures);
    assert!(p.deform);
    assert_eq!(p.rigid_structures, [false, false, true, true]);
    a.deform_vessels = true;
    assert_eq!(params(&a, &loaded.structures).rigid_structures, [false; 4]);
    std::fs::remove_dir_all(&dir).ok();
}

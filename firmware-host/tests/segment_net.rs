//! The network segmenter end to end with the bundled model through ONNX Runtime (from ./venv,
//! see tools/setup.sh and .cargo/config.toml): Dice on held-out simulated views, identical
//! masks run to run, `segment --method net`, `reconstruct --segmenter net`, and one clear line
//! for a missing model.

use std::path::{Path, PathBuf};
use vesselnav_drivers::net_segment::NetParams;
use vesselnav_firmware_host::cmd::eval_seg::Confusion;
use vesselnav_firmware_host::cmd::segment::Chain2d;
use vesselnav_firmware_host::cmd::{reconstruct, segment};
use vesselnav_firmware_host::imageio::{mask_to_size, read_mask, GrayImage};
use vesselnav_hal_sim::phantom::case::{generate, CaseParams};
use vesselnav_hal_sim::phantom::tree::Kind;

/// A held-out case (seeds 5000.. are never trained on).
fn case(kind: Kind, seed: u64) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("net-{kind:?}-{seed}"));
    if !d.join("mask_b.png").exists() {
        generate(&CaseParams::new(kind, seed, 256))
            .expect("case")
            .write(&d)
            .expect("write case");
    }
    d
}

fn dice(chain: &mut Chain2d, dir: &Path, v: &str) -> f64 {
    let view = GrayImage::read(&dir.join(format!("view_{v}.png"))).unwrap();
    let (_, _, truth) = read_mask(&dir.join(format!("mask_{v}.png"))).unwrap();
    chain.run(&view).unwrap();
    let got: Vec<bool> = mask_to_size(&chain.mask, view.width, view.height)
        .iter()
        .map(|&m| m > 0)
        .collect();
    Confusion::count(&got, &truth, None).dice()
}

#[test]
fn bundled_model_segments_held_out_views() {
    let mut chain = Chain2d::with_net(None, NetParams::new()).unwrap_or_else(|e| panic!("{e}"));
    let mut all = Vec::new();
    for (kind, seed) in [(Kind::Phantom, 5003), (Kind::Coronary, 5004)] {
        let d = case(kind, seed);
        for v in ["a", "b"] {
            all.push((kind, dice(&mut chain, &d, v)));
        }
    }
    let mean = all.iter().map(|x| x.1).sum::<f64>() / all.len() as f64;
    assert!(mean >= FLOOR_DICE, "Dice per view {all:?}");
}

/// Mean Dice floor of the four held-out views above (measured with the bundled model: 0.973;
/// phantom 0.991 and 0.990, coronary 0.951 and 0.960).
const FLOOR_DICE: f64 = 0.93;

#[test]
fn same_mask_run_to_run_and_between_chains() {
    let d = case(Kind::Coronary, 5005);
    let view = GrayImage::read(&d.join("view_a.png")).unwrap();
    let mut a = Chain2d::with_net(None, NetParams::new()).unwrap();
    let mut b = Chain2d::with_net(None, NetParams::new()).unwrap();
    a.run(&view).unwrap();
    let first = a.mask.clone();
    let p1: Vec<u32> = a
        .net
        .as_ref()
        .unwrap()
        .probability
        .as_slice()
        .iter()
        .map(|p| p.to_bits())
        .collect();
    a.run(&view).unwrap();
    b.run(&view).unwrap();
    let p2: Vec<u32> = b
        .net
        .as_ref()
        .unwrap()
        .probability
        .as_slice()
        .iter()
        .map(|p| p.to_bits())
        .collect();
    assert!(first.count() > 0);
    assert_eq!(first.as_slice(), a.mask.as_slice());
    assert_eq!(first.as_slice(), b.mask.as_slice());
    assert_eq!(p1, p2);
}

fn segment_args(image: &Path, out: &Path, model: Option<PathBuf>) -> segment::Args {
    segment::Args {
        image: image.to_path_buf(),
        out: out.to_path_buf(),
        method: segment::Method::Net,
        model,
        net: Default::default(),
        enhanced: None,
        tune: Default::default(),
    }
}

#[test]
fn segment_command_with_the_bundled_model_and_a_missing_one() {
    let d = case(Kind::Phantom, 5006);
    let out = d.join("net_mask.png");
    segment::run(&segment_args(&d.join("view_a.png"), &out, None)).unwrap();
    let (w, h, m) = read_mask(&out).unwrap();
    assert_eq!((w, h), (256, 256));
    assert!(m.iter().any(|&v| v));
    let missing = d.join("no-such-model.onnx");
    let e = segment::run(&segment_args(&d.join("view_a.png"), &out, Some(missing)))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no-such-model.onnx") && e.contains("not found"),
        "{e}"
    );
    assert!(!e.contains('\n'), "one line: {e}");
}

#[test]
fn reconstruct_with_the_network_and_with_vesselness() {
    let d = case(Kind::Phantom, 5007);
    for choice in [
        reconstruct::SegmenterChoice::Net,
        reconstruct::SegmenterChoice::Vesselness,
    ] {
        let out = d.join(format!("centerline-{choice:?}.csv"));
        let mut args = reconstruct::Args::from_files(
            &d.join("calib.json"),
            &d.join("view_a.png"),
            &d.join("view_b.png"),
            &out,
        );
        args.segmenter = Some(choice);
        reconstruct::run(&args).unwrap_or_else(|e| panic!("{choice:?}: {e}"));
        let text = std::fs::read_to_string(&out).unwrap();
        assert!(text.starts_with("branch,index,x_mm,y_mm,z_mm\n"));
        assert!(text.lines().count() > 10, "{choice:?}: {text:.200}");
    }
    let mut args = reconstruct::Args::from_files(
        &d.join("calib.json"),
        &d.join("view_a.png"),
        &d.join("view_b.png"),
        &d.join("x.csv"),
    );
    args.segmenter = Some(reconstruct::SegmenterChoice::Net);
    args.model = Some(d.join("missing.onnx"));
    let e = reconstruct::run(&args).unwrap_err().to_string();
    assert!(e.contains("missing.onnx"), "{e}");
}

#[test]
fn eval_recon_with_the_network() {
    use vesselnav_firmware_host::cmd::eval_recon;
    let d = case(Kind::Phantom, 5007);
    let json = d.join("eval-net.json");
    let args = eval_recon::Args {
        cases: d.clone(),
        method: reconstruct::Method::Dlt,
        threads: 1,
        out: None,
        json: Some(json.clone()),
        verbose: false,
        gt_masks: false,
        reuse_overlaps: None,
        seed_hypotheses: None,
        orphans: None,
        crossings: None,
        settings: Vec::new(),
        segmenter: reconstruct::SegmenterChoice::Net,
        model: None,
    };
    eval_recon::run(&args).unwrap_or_else(|e| panic!("{e}"));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let case = &v.as_array().expect("a list of cases")[0];
    assert!(case["error"].is_null(), "{case}");
    assert!(case["mean_mm"].as_f64().unwrap() < 1.0, "{case}");
    assert!(case["points"].as_u64().unwrap() > 50, "{case}");
}

//! `vesselnav reconstruct --dicom-a/--dicom-b` end to end: a simulated phantom rendered by the
//! C-arm simulator, written as two XA DICOM files the way an angiography system stores them
//! (DICOM column order, angles and distances in the header), reconstructed from the files alone.
//! The derived calibration must be the simulator's own (the angle conventions agree), the
//! centerline must lie on the true one, the mirrored column order must fit worse, and
//! `--calib-out`/`--frames-out` must reproduce the run through the contract's PNG path.

use nalgebra::{Matrix3, Vector3};
use std::path::{Path, PathBuf};
use vesselnav_firmware_host::centerline::{self, Branch};
use vesselnav_firmware_host::cmd::reconstruct::{run, Args};
use vesselnav_firmware_host::export;
use vesselnav_firmware_host::xa::geometry::{ColumnOrder, XaGeometry};
use vesselnav_firmware_host::xa::pair::load_pair;
use vesselnav_firmware_host::xa::write::{write_xa, XaSpec, EXPLICIT_LE, RLE_LOSSLESS};
use vesselnav_hal_sim::phantom::carm::PlaneAngles;
use vesselnav_hal_sim::phantom::case::{generate, Case, CaseParams};
use vesselnav_hal_sim::phantom::tree::Kind;

const SIZE: usize = 256;
const SID: f64 = 976.0;
const SOD: f64 = 720.0;
const DETECTOR_MM: f64 = 200.0;
const ANGLES: [(f64, f64); 2] = [(-29.3, 25.5), (30.7, 23.6)];

fn dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The simulator's world (x left, y cranial, z anterior) in DICOM patient coordinates (LPS).
fn sim_to_lps() -> Matrix3<f64> {
    Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0)
}

fn case() -> Case {
    let mut p = CaseParams::new(Kind::Phantom, 3, SIZE);
    let [(pa, sa), (pb, sb)] = ANGLES;
    // The simulator's primary angle turns the other way than DICOM's: its positive angle puts
    // the detector at its −x (the patient's right), DICOM's LAO at the patient's left.
    p.carm.a = PlaneAngles {
        primary_deg: -pa,
        secondary_deg: sa,
    };
    p.carm.b = PlaneAngles {
        primary_deg: -pb,
        secondary_deg: sb,
    };
    p.carm.sid_mm = SID;
    p.carm.sod_fraction = SOD / SID;
    p.carm.detector_mm = DETECTOR_MM;
    p.carm.principal_offset_px = [[0.0; 2]; 2];
    p.carm.iso_offset_mm = [0.0; 3];
    generate(&p).expect("case")
}

/// Writes the case's views as XA files: the simulator renders pinhole images (seen from the
/// source); the DICOM image is seen from the detector, so its columns are mirrored.
fn write_dicoms(c: &Case, d: &Path) -> [PathBuf; 2] {
    core::array::from_fn(|k| {
        let pinhole = &c.frame.views[k];
        let stored: Vec<u16> = pinhole
            .chunks(SIZE)
            .flat_map(|r| r.iter().rev().copied().collect::<Vec<_>>())
            .collect();
        let g = XaGeometry {
            sid_mm: SID,
            sod_mm: SOD,
            primary_deg: ANGLES[k].0,
            secondary_deg: ANGLES[k].1,
            spacing_mm: [DETECTOR_MM / SIZE as f64; 2],
            fov_rotation_deg: 0,
            fov_flip: false,
        };
        let mut spec = XaSpec::new(SIZE, SIZE, vec![vec![0; SIZE * SIZE], stored], g);
        spec.bits_allocated = 16;
        spec.bits_stored = 16;
        spec.transfer_syntax = [EXPLICIT_LE, RLE_LOSSLESS][k].into();
        let p = d.join(format!("plane_{k}.dcm"));
        write_xa(&p, &spec).unwrap();
        p
    })
}

fn truth_lps(c: &Case) -> Vec<Branch> {
    let m = sim_to_lps();
    c.tree
        .branches
        .iter()
        .map(|b| Branch {
            points: b
                .points
                .iter()
                .map(|p| {
                    let q = m * p;
                    [q.x, q.y, q.z]
                })
                .collect(),
            radii: b.radii.clone(),
        })
        .collect()
}

fn mean_error(recon: &[Branch], truth: &[Branch]) -> f64 {
    let d = centerline::distances(recon, truth);
    d.iter().sum::<f64>() / d.len().max(1) as f64
}

#[test]
fn dicom_pair_reconstructs_like_the_simulator_geometry() {
    let d = dir("dicom_cli");
    let c = case();
    let [a, b] = write_dicoms(&c, &d);

    // The derived calibration is the simulator's, seen in the LPS frame.
    let pair = load_pair(&a, &b, 1, ColumnOrder::Dicom).unwrap();
    let m = sim_to_lps();
    for (v, sim) in pair
        .calibration
        .views
        .iter()
        .zip(&c.scene.carm.calibration.views)
    {
        let r = Matrix3::from_fn(|i, j| v.r[i][j]);
        let rs = Matrix3::from_fn(|i, j| sim.r[i][j]);
        assert!(
            (r - rs * m.transpose()).abs().max() < 1e-12,
            "{}: R",
            v.name
        );
        let (t, ts) = (Vector3::from(v.t), Vector3::from(sim.t));
        assert!((t - ts).norm() < 1e-9, "{}: t {t:?} vs {ts:?}", v.name);
        for i in 0..3 {
            for j in 0..3 {
                assert!((v.k[i][j] - sim.k[i][j]).abs() < 1e-9, "{}: K", v.name);
            }
        }
    }
    // The frames read back are the simulator's pinhole images.
    assert_eq!(pair.images[0].pixels, c.frame.views[0]);
    assert_eq!(pair.images[1].pixels, c.frame.views[1]);

    // Reconstruct frame 1 from the files, as legacy VTK with radii.
    let out = d.join("centerline.vtk");
    let mut args = Args::from_dicom(&a, &b, &out);
    args.frame = 1;
    args.calib_out = Some(d.join("calib.json"));
    args.frames_out = Some(d.join("frames"));
    run(&args).expect("reconstruction from DICOM");
    let recon = export::read(&out).unwrap();
    assert!(!recon.is_empty());
    assert!(recon.iter().all(|b| b.radii.len() == b.points.len()));
    // Each point's re-projection error and confidence are point arrays beside the radii.
    let text = std::fs::read_to_string(&out).unwrap();
    let n: usize = recon.iter().map(|b| b.points.len()).sum();
    for (name, lo, hi) in [("ReprojectionError", 0.0, 3.0), ("Confidence", 0.0, 1.0)] {
        let head = format!("SCALARS {name} double 1\nLOOKUP_TABLE default\n");
        let at = text
            .find(&head)
            .unwrap_or_else(|| panic!("no {name} array"))
            + head.len();
        let v: Vec<f64> = text[at..].lines().map_while(|l| l.parse().ok()).collect();
        assert_eq!(v.len(), n, "{name}");
        assert!(v.iter().all(|x| (lo..=hi).contains(x)), "{name}: {v:?}");
    }
    let truth = truth_lps(&c);
    let err = mean_error(&recon, &truth);
    // The same case through the simulator's own calibration and pictures, mapped to LPS: the
    // DICOM run must find the same centerline (only the world frame differs).
    let sim_dir = d.join("sim");
    c.write(&sim_dir).unwrap();
    let sim_csv = d.join("sim.csv");
    run(&Args::from_files(
        &sim_dir.join("calib.json"),
        &sim_dir.join("view_a.png"),
        &sim_dir.join("view_b.png"),
        &sim_csv,
    ))
    .unwrap();
    let sim: Vec<Branch> = centerline::read_csv(&sim_csv)
        .unwrap()
        .into_iter()
        .map(|b| Branch {
            points: b
                .points
                .iter()
                .map(|p| {
                    let q = m * Vector3::from(*p);
                    [q.x, q.y, q.z]
                })
                .collect(),
            radii: vec![],
        })
        .collect();
    let sim_err = mean_error(&sim, &truth);
    let between = mean_error(&recon, &sim);
    eprintln!(
        "DICOM pair: mean distance to the true centerline {err:.3} mm (simulator's calibration \
         {sim_err:.3} mm), {between:.4} mm between the two"
    );
    assert!(
        between < 0.01,
        "{between} mm between the DICOM and simulator runs"
    );
    assert!(
        err <= sim_err + 0.01 && err < 10.0,
        "{err:.3} mm vs {sim_err:.3} mm"
    );
    // Radii of the phantom's tubes (1.5 to 3 mm) within a factor of two.
    let radii: Vec<f64> = recon.iter().flat_map(|b| b.radii.iter().copied()).collect();
    let mean_r = radii.iter().sum::<f64>() / radii.len() as f64;
    let true_r: Vec<f64> = truth.iter().flat_map(|b| b.radii.iter().copied()).collect();
    let mean_true = true_r.iter().sum::<f64>() / true_r.len() as f64;
    assert!(
        mean_r > 0.5 * mean_true && mean_r < 2.0 * mean_true,
        "radius {mean_r:.2} vs {mean_true:.2} mm"
    );

    // The calibration and frames written reproduce the run through the contract's path.
    let csv_dicom = d.join("dicom.csv");
    let mut args_csv = Args::from_dicom(&a, &b, &csv_dicom);
    args_csv.frame = 1;
    run(&args_csv).unwrap();
    let csv_png = d.join("png.csv");
    let frames = d.join("frames");
    run(&Args::from_files(
        &d.join("calib.json"),
        &frames.join("view_a.png"),
        &frames.join("view_b.png"),
        &csv_png,
    ))
    .unwrap();
    assert_eq!(
        std::fs::read_to_string(&csv_dicom).unwrap(),
        std::fs::read_to_string(&csv_png).unwrap()
    );

    // Read with the wrong column order, the views no longer fit each other.
    let mut wrong = Args::from_dicom(&a, &b, &d.join("mirrored.csv"));
    wrong.frame = 1;
    wrong.dicom_columns = ColumnOrder::Mirrored;
    match run(&wrong) {
        Err(e) => eprintln!("mirrored column order: {e}"),
        Ok(()) => {
            let r = centerline::read_csv(&d.join("mirrored.csv")).unwrap();
            let e = mean_error(&r, &truth);
            eprintln!("mirrored column order: mean distance {e:.3} mm");
            assert!(e > 2.0 * err, "mirrored {e:.2} mm vs {err:.2} mm");
        }
    }
}

#[test]
fn bad_dicom_inputs_fail_with_one_line() {
    let d = dir("dicom_cli_bad");
    let c = case();
    let [a, b] = write_dicoms(&c, &d);
    let out = d.join("x.vtk");
    // Frame out of range.
    let mut args = Args::from_dicom(&a, &b, &out);
    args.frame = 5;
    let e = run(&args).unwrap_err().to_string();
    assert!(e.contains("(0028,0008)") && !e.contains('\n'), "{e}");
    // Truncated second file.
    let bytes = std::fs::read(&b).unwrap();
    let cut = d.join("cut.dcm");
    std::fs::write(&cut, &bytes[..bytes.len() / 3]).unwrap();
    let e = run(&Args::from_dicom(&a, &cut, &out))
        .unwrap_err()
        .to_string();
    assert!(e.contains("cut.dcm") && !e.contains('\n'), "{e}");
    // A file without geometry.
    let mut spec = XaSpec::new(
        SIZE,
        SIZE,
        vec![vec![100; SIZE * SIZE]],
        XaGeometry {
            sid_mm: SID,
            sod_mm: SOD,
            primary_deg: 0.0,
            secondary_deg: 0.0,
            spacing_mm: [0.5; 2],
            fov_rotation_deg: 0,
            fov_flip: false,
        },
    );
    spec.geometry = None;
    let bare = d.join("bare.dcm");
    write_xa(&bare, &spec).unwrap();
    let e = run(&Args::from_dicom(&a, &bare, &out))
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing (0018,"), "{e}");
    assert!(!out.exists());
}

/// The static phantom's real pair (IM7, IM8: JPEG Lossless, 60° apart): the calibration from the
/// headers and a reconstruction whose points re-project onto both views' skeletons.
#[test]
fn real_static_phantom_pair_reconstructs() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join(
        "../../shared/data/real/vukicevic_xray_angio/Dataset I    - static phantom/X-Ray Angio",
    );
    let (a, b) = (root.join("XRA DICOMs/IM7"), root.join("XRA DICOMs/IM8"));
    if !a.exists() || !b.exists() {
        eprintln!("skipped: real data absent ({})", a.display());
        return;
    }
    let pair = load_pair(&a, &b, 4, ColumnOrder::Dicom).unwrap();
    let c = &pair.calibration;
    assert_eq!((c.image_width, c.image_height), (512, 512));
    assert_eq!(c.views[0].k[0][0], 976.0 / 0.390625);
    assert_eq!(c.views[1].sod_mm, Some(720.0));
    let d = dir("dicom_cli_real");
    let out = d.join("centerline.mrk.json");
    let mut args = Args::from_dicom(&a, &b, &out);
    args.frame = 4;
    // The static phantom's figures (docs/dicom.md) are the vesselness segmenter's; the network
    // is trained on simulated and real coronary angiograms, not on this tube phantom.
    args.segmenter = Some(vesselnav_firmware_host::cmd::reconstruct::SegmenterChoice::Vesselness);
    run(&args).expect("reconstruction of the static phantom");
    let recon = export::read(&out).unwrap();
    let n: usize = recon.iter().map(|b| b.points.len()).sum();
    assert!(n >= 50, "{n} points");
    // Every point within a few pixels of both skeletons: checked through the command's own
    // measure, on the same run (library entry points).
    let (inputs, _) = (
        vesselnav_firmware_host::recon::Inputs::new(
            c.to_geometry().unwrap(),
            (512, 512),
            &pair.images[0],
            &pair.images[1],
        )
        .unwrap(),
        (),
    );
    let mut rec = vesselnav_firmware_host::recon::HostReconstructor::new(
        vesselnav_firmware_host::cmd::reconstruct::params_for(
            vesselnav_firmware_host::cmd::reconstruct::Method::Dlt,
        ),
        false,
    );
    rec.run(&inputs.a, &inputs.b, &inputs.geometry).unwrap();
    let cl = vesselnav_firmware_host::cmd::reconstruct::to_centerline(
        &vesselnav_firmware_host::cmd::reconstruct::branches(&rec.output),
    );
    let [sa, sb] = vesselnav_firmware_host::cmd::reconstruct::reprojection(&rec, &inputs, &cl);
    eprintln!("re-projection A {sa:?}, B {sb:?}");
    assert!(sa.median_px < 2.0 && sb.median_px < 2.0);
}

/// Through the binary: one line on stderr naming the tag or transfer syntax, non-zero exit.
#[test]
fn the_binary_reports_bad_dicom_in_one_line() {
    let d = dir("dicom_cli_binary");
    let g = XaGeometry {
        sid_mm: SID,
        sod_mm: SOD,
        primary_deg: 0.0,
        secondary_deg: 0.0,
        spacing_mm: [0.5; 2],
        fov_rotation_deg: 0,
        fov_flip: false,
    };
    let good = d.join("good.dcm");
    write_xa(&good, &XaSpec::new(16, 16, vec![vec![100; 256]], g)).unwrap();
    let mut j2k = XaSpec::new(16, 16, vec![vec![100; 256]], g);
    j2k.transfer_syntax = "1.2.840.10008.1.2.4.91".into();
    let j2k_path = d.join("j2k.dcm");
    write_xa(&j2k_path, &j2k).unwrap();
    let mut ct = XaSpec::new(16, 16, vec![vec![100; 256]], g);
    ct.modality = "CT".into();
    ct.omit.push(dicom_dictionary_std::tags::SOP_CLASS_UID);
    let ct_path = d.join("ct.dcm");
    write_xa(&ct_path, &ct).unwrap();
    let mut nospacing = XaSpec::new(16, 16, vec![vec![100; 256]], g);
    nospacing
        .omit
        .push(dicom_dictionary_std::tags::IMAGER_PIXEL_SPACING);
    let ns_path = d.join("nospacing.dcm");
    write_xa(&ns_path, &nospacing).unwrap();
    for (bad, want) in [
        (
            &j2k_path,
            "unsupported transfer syntax 1.2.840.10008.1.2.4.91",
        ),
        (&ct_path, "(0008,0060) Modality is CT"),
        (&ns_path, "missing (0018,1164) Imager Pixel Spacing"),
    ] {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_vesselnav"))
            .args(["reconstruct", "--dicom-a"])
            .arg(&good)
            .arg("--dicom-b")
            .arg(bad)
            .arg("--out")
            .arg(d.join("x.csv"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(want), "{err}");
    }
}

/// `xa-calib` from two header dumps and their pictures: the calibration of the dumps' geometry
/// and the pictures mirrored into its orientation; the DICOM path gives the same calibration.
#[test]
fn xa_calib_from_header_dumps_matches_the_dicom_path() {
    use vesselnav_drivers::calib::CalibrationFile;
    use vesselnav_firmware_host::cmd::xa_calib;
    use vesselnav_firmware_host::imageio::{write_png_u8, GrayImage};
    let d = dir("dicom_cli_xa_calib");
    let (w, h) = (8usize, 6usize);
    let dump = |p: f64, s: f64| {
        format!(
            "Modality: 'XA'\nDistanceSourceToDetector: {SID}\nDistanceSourceToPatient: {SOD}\n\
             ImagerPixelSpacing: [2x1 double]  =  [ 0.3080, 0.3080]\n\
             PositionerPrimaryAngle: {p}\nPositionerSecondaryAngle: {s}\nRows: {h}\nColumns: {w}\n"
        )
    };
    let (da, db) = (d.join("a.txt"), d.join("b.txt"));
    std::fs::write(&da, dump(0.0, -30.0)).unwrap();
    std::fs::write(&db, dump(46.3, -26.7)).unwrap();
    let pic: Vec<u8> = (0..w * h).map(|i| (i * 5) as u8).collect();
    let (pa, pb) = (d.join("a.png"), d.join("b.png"));
    write_png_u8(&pa, w, h, &pic).unwrap();
    write_png_u8(&pb, w, h, &pic).unwrap();
    let args = xa_calib::Args {
        a: da,
        b: db,
        out: d.join("calib.json"),
        columns: ColumnOrder::Dicom,
        frame: 0,
        image_a: Some(pa),
        image_b: Some(pb),
        frames_out: Some(d.join("frames")),
    };
    xa_calib::run(&args).unwrap();
    let from_dumps = CalibrationFile::load(d.join("calib.json")).unwrap();
    let f = GrayImage::read(&d.join("frames/view_a.png")).unwrap();
    assert_eq!(f.to_u8()[0], pic[w - 1], "columns mirrored");

    // The same geometry written as DICOM files.
    let g = |p: f64, s: f64| XaGeometry {
        sid_mm: SID,
        sod_mm: SOD,
        primary_deg: p,
        secondary_deg: s,
        spacing_mm: [0.308; 2],
        fov_rotation_deg: 0,
        fov_flip: false,
    };
    let px: Vec<u16> = pic.iter().map(|&v| u16::from(v)).collect();
    let (xa, xb) = (d.join("a.dcm"), d.join("b.dcm"));
    write_xa(&xa, &XaSpec::new(w, h, vec![px.clone()], g(0.0, -30.0))).unwrap();
    write_xa(&xb, &XaSpec::new(w, h, vec![px], g(46.3, -26.7))).unwrap();
    let dicom = xa_calib::Args {
        a: xa,
        b: xb,
        out: d.join("calib_dicom.json"),
        image_a: None,
        image_b: None,
        frames_out: None,
        ..args
    };
    xa_calib::run(&dicom).unwrap();
    let from_dicom = CalibrationFile::load(d.join("calib_dicom.json")).unwrap();
    assert_eq!(from_dumps, from_dicom);
}

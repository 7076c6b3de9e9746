//! The calibration file: every error it reports, and exact round trips.

use nalgebra::{Matrix3, Point3, Rotation3, Vector3};
use vesselnav_core::geometry::{BiplaneGeometry, Camera, GeometryError};
use vesselnav_drivers::calib::{CalibError, CalibrationFile, TEXT_LABEL};

fn geometry() -> BiplaneGeometry {
    let k = Matrix3::new(1200.0, 0.25, 127.5, 0.0, 1190.0, 130.25, 0.0, 0.0, 1.0);
    let a = Camera::from_matrices(
        k,
        Rotation3::from_euler_angles(0.1, -0.3, 0.05).into_inner(),
        Vector3::new(1.5, -2.0, 765.0),
    )
    .unwrap();
    let b = Camera::from_matrices(
        k,
        Rotation3::from_euler_angles(-0.2, 1.4, 0.3).into_inner(),
        Vector3::new(-3.0, 0.5, 700.0),
    )
    .unwrap();
    BiplaneGeometry { a, b }
}

fn valid_json() -> String {
    CalibrationFile::from_geometry(256, 256, &geometry()).to_json()
}

/// The valid file with view B's fields replaced by `b` (a JSON object body without braces).
fn with_view_b(b: &str) -> String {
    let v: serde_json::Value = serde_json::from_str(&valid_json()).unwrap();
    let a = serde_json::to_string(&v["views"][0]).unwrap();
    format!(r#"{{"image_width": 256, "image_height": 256, "views": [{a}, {{"name": "B", {b}}}]}}"#)
}

const K: &str = r#""K": [[1000, 0, 128], [0, 1000, 128], [0, 0, 1]]"#;
const R: &str = r#""R": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]"#;
const T: &str = r#""t": [0, 0, 700]"#;

fn err(text: &str) -> CalibError {
    CalibrationFile::from_json(text).unwrap_err()
}

#[test]
fn round_trip_is_exact() {
    let g = geometry();
    let file = CalibrationFile::from_geometry(256, 200, &g);
    let back = CalibrationFile::from_json(&file.to_json()).unwrap();
    assert_eq!(back, file);
    assert_eq!(back.to_geometry().unwrap(), g);
    // With metadata, through a file on disk.
    let mut file = file;
    file.views[0].sid_mm = Some(1194.0);
    file.views[0].sod_mm = Some(765.0);
    file.views[1].pixel_spacing_mm = Some(0.184);
    let path = std::env::temp_dir().join(format!("vesselnav-calib-{}.json", std::process::id()));
    file.save(&path).unwrap();
    let loaded = CalibrationFile::load(&path).unwrap();
    std::fs::remove_file(&path).unwrap();
    assert_eq!(loaded, file);
    assert!(loaded.check_image_size(256, 200).is_ok());
}

#[test]
fn contract_field_names_are_written() {
    let v: serde_json::Value = serde_json::from_str(&valid_json()).unwrap();
    assert_eq!(v["image_width"], 256);
    assert_eq!(v["image_height"], 256);
    for (view, name) in v["views"].as_array().unwrap().iter().zip(["A", "B"]) {
        assert_eq!(view["name"], name);
        assert_eq!(view["K"].as_array().unwrap().len(), 3);
        assert_eq!(view["R"][2].as_array().unwrap().len(), 3);
        assert_eq!(view["t"].as_array().unwrap().len(), 3);
    }
}

#[test]
fn projection_matrix_is_decomposed() {
    let g = geometry();
    // P of view B, scaled by an arbitrary negative factor: P is only defined up to scale and sign.
    let p = g.b.projection_matrix() * -0.0375;
    let rows: Vec<Vec<f64>> = (0..3)
        .map(|i| (0..4).map(|j| p[(i, j)]).collect())
        .collect();
    let text = with_view_b(&format!(
        r#""P": {}, "sid_mm": 1194"#,
        serde_json::to_string(&rows).unwrap()
    ));
    let file = CalibrationFile::from_json(&text).unwrap();
    assert_eq!(file.views[1].sid_mm, Some(1194.0));
    let got = file.to_geometry().unwrap();
    assert!((got.b.k() - g.b.k()).norm() < 1e-9);
    assert!((got.b.r() - g.b.r()).norm() < 1e-12);
    assert!((got.b.t() - g.b.t()).norm() < 1e-9);
    let x = Point3::new(10.0, -20.0, 5.0);
    let d = got.b.project(&x).unwrap() - g.b.project(&x).unwrap();
    assert!(d.norm() < 1e-9);
    // Written back as K, R, t.
    let v: serde_json::Value = serde_json::from_str(&file.to_json()).unwrap();
    assert!(v["views"][1].get("P").is_none() && v["views"][1].get("K").is_some());
}

#[test]
fn missing_fields_are_named() {
    assert_eq!(
        err(&with_view_b(&format!("{K}, {T}"))).to_string(),
        "calibration: view B: missing field \"R\""
    );
    let e = err(r#"{"image_height": 256, "views": []}"#);
    assert_eq!(e.to_string(), "calibration: missing field \"image_width\"");
    let e = err(r#"{"image_width": 256, "image_height": 256}"#);
    assert!(matches!(e, CalibError::MissingField { ref field, .. } if field == "views"));
    let e = err(&valid_json().replace(r#""name": "B","#, ""));
    assert_eq!(
        e.to_string(),
        "calibration: view views[1]: missing field \"name\""
    );
}

#[test]
fn wrong_shapes_are_named() {
    let e = err(&with_view_b(&format!(
        r#""K": [[1000, 0, 128], [0, 1000, 128]], {R}, {T}"#
    )));
    assert_eq!(
        e.to_string(),
        "calibration: view B: \"K\" must be a 3x3 array of numbers (rows), found an array of 2 entries"
    );
    let e = err(&with_view_b(&format!(
        r#"{K}, "R": [[1, 0, 0], [0, 1], [0, 0, 1]], {T}"#
    )));
    assert!(
        matches!(e, CalibError::WrongShape { ref field, .. } if field == "R[1]"),
        "{e}"
    );
    let e = err(&with_view_b(&format!(r#"{K}, {R}, "t": [0, 0, 700, 1]"#)));
    assert!(
        matches!(e, CalibError::WrongShape { ref field, .. } if field == "t"),
        "{e}"
    );
    let e = err(&with_view_b(&format!(r#"{K}, {R}, "t": [0, "0", 700]"#)));
    assert_eq!(
        e.to_string(),
        "calibration: view B: \"t[1]\" must be a number, found the string \"0\""
    );
    let e = err(&with_view_b(r#""P": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]"#));
    assert!(
        matches!(e, CalibError::WrongShape { ref field, .. } if field == "P[0]"),
        "{e}"
    );
    let e = err(&valid_json().replace("\"image_width\": 256", "\"image_width\": 25.5"));
    assert!(matches!(e, CalibError::WrongShape { ref field, .. } if field == "image_width"));
    let e = err(&valid_json().replace("\"image_height\": 256", "\"image_height\": 0"));
    assert!(matches!(e, CalibError::WrongShape { ref field, .. } if field == "image_height"));
    assert!(matches!(err("[1, 2]"), CalibError::WrongShape { .. }));
}

#[test]
fn non_finite_values_are_named() {
    for bad in ["NaN", "Infinity", "-Infinity", "1e999", "\"NaN\""] {
        let e = err(&with_view_b(&format!(
            r#""K": [[1000, 0, {bad}], [0, 1000, 128], [0, 0, 1]], {R}, {T}"#
        )));
        match &e {
            CalibError::NonFinite { view, field, .. } if bad == "1e999" => {
                // serde_json rejects the number itself: only its position is known.
                assert!(view.is_none() && field.contains("line 1"), "{e}");
            }
            CalibError::NonFinite { view, field, .. } => {
                assert_eq!(
                    (view.as_deref(), field.as_str()),
                    (Some("B"), "K[0][2]"),
                    "{bad}"
                );
                assert_eq!(
                    e.to_string(),
                    "calibration: view B: non-finite value (NaN, infinite or out of range) in K[0][2]"
                );
            }
            other => panic!("{bad}: {other}"),
        }
    }
    // A token inside a string is left alone.
    let e = err(&valid_json().replace("\"name\": \"B\"", "\"name\": \"NaN\""));
    assert!(matches!(e, CalibError::Views { .. }), "{e}");
    let e = err(&with_view_b(&format!("{K}, {R}, {T}, \"sod_mm\": NaN")));
    assert!(matches!(e, CalibError::NonFinite { ref field, .. } if field == "sod_mm"));
}

#[test]
fn singular_and_malformed_cameras() {
    let e = err(&with_view_b(&format!(
        r#""K": [[1000, 0, 128], [0, 0, 128], [0, 0, 1]], {R}, {T}"#
    )));
    assert_eq!(
        e.to_string(),
        "calibration: view B: intrinsic matrix K is singular (zero focal length)"
    );
    let e = err(&with_view_b(&format!(
        r#""K": [[1000, 0, 128], [0, 1000, 128], [0, 1, 1]], {R}, {T}"#
    )));
    assert!(matches!(
        e,
        CalibError::BadCamera {
            field: "K",
            reason: GeometryError::BadIntrinsics,
            ..
        }
    ));
    let e = err(&with_view_b(&format!(
        r#"{K}, "R": [[1, 0, 0], [0, 1, 0], [0, 0, -1]], {T}"#
    )));
    assert_eq!(
        e.to_string(),
        "calibration: view B: R: R is not a rotation matrix"
    );
    let e = err(&with_view_b(
        r#""P": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 1]]"#,
    ));
    assert!(matches!(
        e,
        CalibError::BadCamera {
            field: "P",
            reason: GeometryError::Singular,
            ..
        }
    ));
    let e = err(&with_view_b(&format!(
        r#"{K}, "P": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 1]]"#
    )));
    assert!(matches!(e, CalibError::Conflicting { .. }));
}

#[test]
fn views_must_be_a_then_b() {
    let v: serde_json::Value = serde_json::from_str(&valid_json()).unwrap();
    let a = serde_json::to_string(&v["views"][0]).unwrap();
    let b = serde_json::to_string(&v["views"][1]).unwrap();
    let doc =
        |views: &str| format!(r#"{{"image_width": 1, "image_height": 1, "views": [{views}]}}"#);
    let e = err(&doc(&a));
    assert_eq!(e.to_string(), "calibration: 1 views, expected 2 (A then B)");
    let e = err(&doc(&format!("{b}, {a}")));
    assert!(
        e.to_string()
            .contains("views[0] is named \"B\", expected \"A\""),
        "{e}"
    );
    assert!(CalibrationFile::from_json(&doc(&format!("{a}, {b}"))).is_ok());
}

#[test]
fn size_mismatch_and_files_are_named() {
    let file = CalibrationFile::from_json(&valid_json()).unwrap();
    let e = file.check_image_size(512, 256).unwrap_err();
    assert_eq!(
        e.to_string(),
        format!("{TEXT_LABEL}: calibration is for 256x256 images but the images are 512x256")
    );
    assert!(e
        .in_file("calib.json")
        .to_string()
        .starts_with("calib.json: "));
    let dir = std::env::temp_dir();
    let missing = dir.join("vesselnav-no-such-calib.json");
    let e = CalibrationFile::load(&missing).unwrap_err();
    assert!(matches!(e, CalibError::Io { .. }));
    assert!(
        e.to_string().starts_with(&missing.display().to_string()),
        "{e}"
    );
    // Errors while loading name the path and the view.
    let path = dir.join(format!("vesselnav-bad-calib-{}.json", std::process::id()));
    std::fs::write(&path, with_view_b(&format!("{K}, {R}"))).unwrap();
    let e = CalibrationFile::load(&path).unwrap_err();
    std::fs::remove_file(&path).unwrap();
    assert_eq!(
        e.to_string(),
        format!("{}: view B: missing field \"t\"", path.display())
    );
    let e = err("{\"image_width\": 256,");
    assert!(matches!(e, CalibError::Syntax { .. }));
    assert!(!e.to_string().contains('\n'));
}

#[test]
fn save_refuses_invalid_calibrations() {
    let mut file = CalibrationFile::from_geometry(64, 64, &geometry());
    file.views[1].sod_mm = Some(f64::NAN);
    let path =
        std::env::temp_dir().join(format!("vesselnav-nan-calib-{}.json", std::process::id()));
    let e = file.save(&path).unwrap_err();
    assert!(
        matches!(e, CalibError::NonFinite { ref field, .. } if field == "sod_mm"),
        "{e}"
    );
    assert!(!path.exists());
    file.views[1].sod_mm = None;
    file.views[0].k[1][1] = 0.0;
    let e = file.save(&path).unwrap_err();
    assert!(matches!(e, CalibError::SingularK { ref view, .. } if view == "A"));
    assert!(!path.exists());
}

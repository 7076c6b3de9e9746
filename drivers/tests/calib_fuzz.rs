//! The calibration reader never panics: arbitrary text, and valid files with one character
//! replaced or the text cut short, give `Ok` or a one-line `CalibError`.

use nalgebra::{Matrix3, Vector3};
use proptest::prelude::*;
use vesselnav_core::geometry::{BiplaneGeometry, Camera};
use vesselnav_drivers::calib::CalibrationFile;

fn valid_json() -> String {
    let k = Matrix3::new(1000.0, 0.0, 128.0, 0.0, 1000.0, 128.0, 0.0, 0.0, 1.0);
    let a = Camera::from_matrices(k, Matrix3::identity(), Vector3::new(0.0, 0.0, 700.0)).unwrap();
    let r = Matrix3::new(0.0, 0.0, -1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0);
    let b = Camera::from_matrices(k, r, Vector3::new(0.0, 0.0, 650.0)).unwrap();
    CalibrationFile::from_geometry(256, 256, &BiplaneGeometry { a, b }).to_json()
}

fn check(text: &str) {
    if let Err(e) = CalibrationFile::from_json(text) {
        let line = e.to_string();
        assert!(!line.is_empty() && !line.contains('\n'), "{line:?}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1024))]

    #[test]
    fn arbitrary_text(text in ".{0,200}") {
        check(&text);
    }

    #[test]
    fn one_character_replaced(pos in 0usize..10_000, c in prop::sample::select(
        vec!['"', ',', '[', ']', '{', '}', '-', 'e', '0', '9', '.', ' ', 'N', 'I', 'x', '\\'])) {
        let text = valid_json();
        let pos = pos % text.len();
        let mut mutated = String::with_capacity(text.len());
        mutated.push_str(&text[..pos]);
        mutated.push(c);
        mutated.push_str(&text[pos + 1..]);
        check(&mutated);
    }

    #[test]
    fn cut_short(len in 0usize..10_000) {
        let text = valid_json();
        check(&text[..len % (text.len() + 1)]);
    }
}

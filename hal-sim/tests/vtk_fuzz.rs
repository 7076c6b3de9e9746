//! The centerline reader never panics, whatever follows a valid header.

use proptest::prelude::*;
use vesselnav_hal_sim::phantom::vtk::parse;

const HEADER: &str = "# vtk DataFile Version 3.0\nt\nASCII\n";

proptest! {
    #[test]
    fn arbitrary_bodies_give_a_tree_or_an_error(body in "[A-Z_a-z0-9 .\\-\n]{0,300}") {
        let _ = parse(&format!("{HEADER}{body}"));
    }

    #[test]
    fn keyword_soup_gives_a_tree_or_an_error(
        words in proptest::collection::vec(
            prop_oneof![
                Just("DATASET POLYDATA".to_string()), Just("POINTS".to_string()), Just("LINES".to_string()),
                Just("CELLS".to_string()), Just("CELL_TYPES".to_string()), Just("POINT_DATA".to_string()),
                Just("SCALARS radii float".to_string()), Just("LOOKUP_TABLE default".to_string()),
                Just("FIELD FieldData".to_string()), Just("OFFSETS".to_string()), Just("CONNECTIVITY".to_string()),
                (0u32..6).prop_map(|n| n.to_string()), (-2.0f64..2.0).prop_map(|x| x.to_string()),
            ],
            0..60,
        )
    ) {
        let _ = parse(&format!("{HEADER}{}", words.join(" ")));
    }
}

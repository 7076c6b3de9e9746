use super::*;

fn sample(radii: bool) -> Vec<Branch> {
    let b0: Vec<[f64; 3]> = (0..5)
        .map(|i| [i as f64 * 1.5, -2.25, 10.0 + i as f64])
        .collect();
    let b1: Vec<[f64; 3]> = (0..3).map(|i| [3.0, i as f64 * 2.0, -7.125]).collect();
    let r = |n: usize, base: f64| {
        if radii {
            (0..n).map(|i| base - 0.1 * i as f64).collect()
        } else {
            Vec::new()
        }
    };
    vec![
        Branch {
            points: b0,
            radii: r(5, 1.5),
        },
        Branch {
            points: b1,
            radii: r(3, 0.8),
        },
    ]
}

fn close(a: &[Branch], b: &[Branch]) {
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        assert_eq!(x.points.len(), y.points.len());
        for (p, q) in x.points.iter().zip(&y.points) {
            for k in 0..3 {
                assert!((p[k] - q[k]).abs() < 1e-6, "{p:?} vs {q:?}");
            }
        }
        assert_eq!(x.radii.len(), y.radii.len());
        for (r, s) in x.radii.iter().zip(&y.radii) {
            assert!((r - s).abs() < 1e-6);
        }
    }
}

#[test]
fn formats_follow_the_extension() {
    for (name, f) in [
        ("a.csv", Format::Csv),
        ("a.VTK", Format::Vtk),
        ("a.vtp", Format::Vtp),
        ("a.mrk.json", Format::Markups),
        ("a.json", Format::Csv),
        ("a.ply", Format::Ply),
        ("centerline", Format::Csv),
    ] {
        assert_eq!(Format::from_path(Path::new(name)), f, "{name}");
    }
}

#[test]
fn every_format_reads_back_with_and_without_radii() {
    for radii in [true, false] {
        let b = sample(radii);
        for f in [Format::Vtk, Format::Vtp, Format::Markups, Format::Ply] {
            let text = to_text(&b, f);
            let back = parse(&text, f).unwrap_or_else(|e| panic!("{f:?}: {e}\n{text}"));
            close(&b, &back);
        }
        // The CSV is the contract's: no radius column.
        let csv = to_text(&b, Format::Csv);
        assert!(csv.starts_with("branch,index,x_mm,y_mm,z_mm\n"));
        let back = parse(&csv, Format::Csv).unwrap();
        assert_eq!(back.len(), 2);
    }
}

#[test]
fn legacy_vtk_is_read_by_the_simulators_reader_with_its_radii() {
    let text = to_vtk(&sample(true));
    let tree = vesselnav_hal_sim::phantom::vtk::parse(&text).unwrap();
    assert_eq!(tree.branches.len(), 2);
    assert_eq!(tree.branches[1].points.len(), 3);
    assert!((tree.branches[0].radii[4] - 1.1).abs() < 1e-9);
    assert!(text.contains("LINES 2 10\n5 0 1 2 3 4\n3 5 6 7\n"));
}

#[test]
fn markups_carry_slicers_schema_fields() {
    let doc: serde_json::Value = serde_json::from_str(&to_markups(&sample(true))).unwrap();
    assert_eq!(doc["@schema"], MARKUPS_SCHEMA);
    let m = doc["markups"].as_array().unwrap();
    assert_eq!(m.len(), 2, "one curve per branch");
    for (i, c) in m.iter().enumerate() {
        assert_eq!(c["type"], "Curve");
        assert_eq!(c["coordinateSystem"], "LPS");
        assert_eq!(c["coordinateUnits"], "mm");
        let cps = c["controlPoints"].as_array().unwrap();
        assert_eq!(cps.len(), [5, 3][i]);
        for cp in cps {
            assert_eq!(cp["position"].as_array().unwrap().len(), 3);
            assert_eq!(cp["positionStatus"], "defined");
            assert_eq!(cp["orientation"].as_array().unwrap().len(), 9);
            assert!(cp["id"].is_string() && cp["label"].is_string());
        }
        let r = &c["measurements"][0];
        assert_eq!(r["name"], "Radius");
        assert_eq!(r["controlPointValues"].as_array().unwrap().len(), cps.len());
    }
    // Without radii there is no measurement.
    let doc: serde_json::Value = serde_json::from_str(&to_markups(&sample(false))).unwrap();
    assert!(doc["markups"][0]["measurements"]
        .as_array()
        .unwrap()
        .is_empty());
}

#[test]
fn vtp_and_ply_declare_their_sizes() {
    let vtp = to_vtp(&sample(true));
    assert!(vtp.contains("NumberOfPoints=\"8\"") && vtp.contains("NumberOfLines=\"2\""));
    let ply = to_ply(&sample(false));
    assert!(ply.contains("element vertex 8\n") && !ply.contains("radius"));
    assert!(parse_ply_truncated(&ply).is_err());
}

fn parse_ply_truncated(ply: &str) -> Result<Vec<Branch>, String> {
    let cut: Vec<&str> = ply.lines().collect();
    parse(&cut[..cut.len() - 2].join("\n"), Format::Ply)
}

#[test]
fn files_are_written_by_extension() {
    let dir = std::env::temp_dir().join(format!("vesselnav-export-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for name in ["c.csv", "c.vtk", "c.vtp", "c.mrk.json", "c.ply"] {
        let p = dir.join(name);
        write(&p, &sample(true)).unwrap();
        let back = read(&p).unwrap();
        assert_eq!(back.len(), 2, "{name}");
    }
    assert!(write(Path::new("/nonexistent/dir/c.vtk"), &sample(true)).is_err());
}

/// Two point arrays shaped like [`sample`]: the point's index within its branch, and a
/// per-branch constant.
fn sample_arrays() -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let index = vec![
        (0..5).map(f64::from).collect(),
        (0..3).map(f64::from).collect(),
    ];
    let conf = vec![vec![0.25; 5], vec![0.75; 3]];
    (index, conf)
}

fn arrays<'a>(index: &'a [Vec<f64>], conf: &'a [Vec<f64>]) -> [PointArray<'a>; 2] {
    [
        PointArray {
            name: "Index",
            ply_name: "index",
            units: "",
            description: "index",
            values: index,
        },
        PointArray {
            name: "Confidence",
            ply_name: "confidence",
            units: "",
            description: "confidence",
            values: conf,
        },
    ]
}

/// The numbers after `header` in `text`, up to the next line that is not one number.
fn numbers_after(text: &str, header: &str) -> Vec<f64> {
    let at = text
        .find(header)
        .unwrap_or_else(|| panic!("no {header}:\n{text}"))
        + header.len();
    text[at..]
        .lines()
        .skip(1)
        .map_while(|l| l.trim().parse::<f64>().ok())
        .collect()
}

#[test]
fn point_arrays_go_beside_the_radii_in_every_format_and_read_back_unchanged() {
    let (index, conf) = sample_arrays();
    let a = arrays(&index, &conf);
    let flat = |v: &[Vec<f64>]| v.iter().flatten().copied().collect::<Vec<f64>>();
    for radii in [true, false] {
        let b = sample(radii);
        for f in [Format::Vtk, Format::Vtp, Format::Markups, Format::Ply] {
            let text = to_text_with(&b, &a, f);
            // The centerline and its radii read back as without the arrays.
            let back = parse(&text, f).unwrap_or_else(|e| panic!("{f:?}: {e}\n{text}"));
            close(&b, &back);
            match f {
                Format::Vtk => {
                    assert_eq!(text.matches("POINT_DATA 8\n").count(), 1, "{text}");
                    let got = numbers_after(&text, "SCALARS Index double 1\nLOOKUP_TABLE default");
                    assert_eq!(got, flat(&index));
                    let got =
                        numbers_after(&text, "SCALARS Confidence double 1\nLOOKUP_TABLE default");
                    assert_eq!(got, flat(&conf));
                    // The simulator's reader still finds the radii among the arrays.
                    if radii {
                        let tree = vesselnav_hal_sim::phantom::vtk::parse(&text).unwrap();
                        assert!((tree.branches[0].radii[4] - 1.1).abs() < 1e-9);
                    }
                }
                Format::Vtp => {
                    let active = if radii { "Radius" } else { "Index" };
                    assert!(text.contains(&format!("<PointData Scalars=\"{active}\">")));
                    let head = "<DataArray type=\"Float64\" Name=\"Confidence\"";
                    let at = text.find(head).expect("a Confidence array");
                    let body = &text[at..text[at..].find("</DataArray>").unwrap() + at];
                    let got: Vec<f64> = body
                        .lines()
                        .skip(1)
                        .flat_map(|l| l.split_whitespace().map(|v| v.parse::<f64>().unwrap()))
                        .collect();
                    assert_eq!(got, flat(&conf));
                }
                Format::Markups => {
                    let doc: serde_json::Value = serde_json::from_str(&text).unwrap();
                    for (i, c) in doc["markups"].as_array().unwrap().iter().enumerate() {
                        let m = c["measurements"].as_array().unwrap();
                        assert_eq!(m.len(), 2 + radii as usize);
                        let conf_m = m.iter().find(|x| x["name"] == "Confidence").unwrap();
                        let got: Vec<f64> = conf_m["controlPointValues"]
                            .as_array()
                            .unwrap()
                            .iter()
                            .map(|v| v.as_f64().unwrap())
                            .collect();
                        assert_eq!(got, conf[i]);
                    }
                }
                Format::Ply => {
                    let header = if radii {
                        "property double radius\nproperty double index\nproperty double confidence\nend_header\n"
                    } else {
                        "property int branch\nproperty double index\nproperty double confidence\nend_header\n"
                    };
                    assert!(text.contains(header), "{text}");
                    let rows: Vec<Vec<f64>> = text
                        .split("end_header\n")
                        .nth(1)
                        .unwrap()
                        .lines()
                        .map(|l| l.split_whitespace().map(|v| v.parse().unwrap()).collect())
                        .collect();
                    let last: Vec<f64> = rows.iter().map(|r| r[r.len() - 1]).collect();
                    let before: Vec<f64> = rows.iter().map(|r| r[r.len() - 2]).collect();
                    assert_eq!(last, flat(&conf));
                    assert_eq!(before, flat(&index));
                }
                Format::Csv => unreachable!(),
            }
        }
        // The contract CSV has no arrays.
        assert_eq!(to_text_with(&b, &a, Format::Csv), to_text(&b, Format::Csv));
    }
}

#[test]
fn a_point_array_of_another_shape_is_left_out() {
    let (index, _) = sample_arrays();
    let short = vec![vec![0.5; 5], vec![0.5; 2]];
    let a = arrays(&index, &short);
    let b = sample(false);
    for f in [Format::Vtk, Format::Vtp, Format::Markups, Format::Ply] {
        let text = to_text_with(&b, &a, f);
        assert!(text.contains("Index") || text.contains("index"), "{f:?}");
        assert!(!text.to_lowercase().contains("confidence"), "{f:?}: {text}");
    }
    // No array fits: the files are the plain ones.
    let none = arrays(&short, &short);
    for f in [Format::Vtk, Format::Vtp, Format::Markups, Format::Ply] {
        assert_eq!(to_text_with(&b, &none, f), to_text(&b, f), "{f:?}");
    }
}

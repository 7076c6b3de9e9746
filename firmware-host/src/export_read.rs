//! Readers of the non-CSV centerline files [`crate::export`] writes (VTK XML polydata with ASCII
//! arrays, 3D Slicer markups curves, ASCII PLY), so results can be read back and compared.

use crate::centerline::Branch;

/// The text of the first `<DataArray ... Name="name" ...>` element, with its attributes.
fn data_array<'a>(text: &'a str, name: &str) -> Option<(&'a str, &'a str)> {
    let key = format!("Name=\"{name}\"");
    let mut rest = text;
    while let Some(i) = rest.find("<DataArray") {
        let tail = &rest[i..];
        let head_end = tail.find('>')?;
        let head = &tail[..head_end];
        if head.contains(&key) {
            let body = &tail[head_end + 1..];
            let end = body.find("</DataArray>")?;
            return Some((head, &body[..end]));
        }
        rest = &tail[head_end..];
    }
    None
}

fn numbers<T: std::str::FromStr>(body: &str, what: &str) -> Result<Vec<T>, String> {
    body.split_whitespace()
        .map(|t| {
            t.parse()
                .map_err(|_| format!("{what}: {t:?} is not a number"))
        })
        .collect()
}

/// Parses VTK XML polydata (ASCII arrays `Points`, `connectivity`, `offsets`, optional
/// `Radius`).
pub fn parse_vtp(text: &str) -> Result<Vec<Branch>, String> {
    if !text.contains("<VTKFile") || !text.contains("type=\"PolyData\"") {
        return Err("not a VTK XML PolyData file".into());
    }
    let get = |name: &str| data_array(text, name).ok_or(format!("no DataArray named {name}"));
    let (head, body) = get("Points")?;
    if !head.contains("format=\"ascii\"") {
        return Err("only ASCII data arrays are read".into());
    }
    let xyz: Vec<f64> = numbers(body, "Points")?;
    if !xyz.len().is_multiple_of(3) {
        return Err("Points: not a multiple of 3 values".into());
    }
    let conn: Vec<usize> = numbers(get("connectivity")?.1, "connectivity")?;
    let offsets: Vec<usize> = numbers(get("offsets")?.1, "offsets")?;
    let radii: Option<Vec<f64>> = match data_array(text, "Radius") {
        Some((_, b)) => Some(numbers(b, "Radius")?),
        None => None,
    };
    let n = xyz.len() / 3;
    let mut out = Vec::new();
    let mut start = 0;
    for &end in &offsets {
        let ids = conn
            .get(start..end)
            .ok_or("offsets outside the connectivity")?;
        if let Some(&bad) = ids.iter().find(|&&i| i >= n) {
            return Err(format!("line refers to point {bad} of {n}"));
        }
        out.push(Branch {
            points: ids
                .iter()
                .map(|&i| [xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]])
                .collect(),
            radii: radii
                .as_ref()
                .map(|r| {
                    ids.iter()
                        .map(|&i| r.get(i).copied().unwrap_or(f64::NAN))
                        .collect()
                })
                .unwrap_or_default(),
        });
        start = end;
    }
    Ok(out)
}

/// Parses 3D Slicer markups JSON: every `Curve` (or `ClosedCurve`, `Line`) markup becomes a
/// branch, in LPS millimetres (RAS files are converted), with the `Radius` measurement's
/// control-point values as radii where present.
pub fn parse_markups(text: &str) -> Result<Vec<Branch>, String> {
    let doc: serde_json::Value = serde_json::from_str(text).map_err(|e| e.to_string())?;
    let markups = doc
        .get("markups")
        .and_then(|m| m.as_array())
        .ok_or("no \"markups\" array")?;
    let mut out = Vec::new();
    for (i, m) in markups.iter().enumerate() {
        let ty = m.get("type").and_then(|t| t.as_str()).unwrap_or("");
        if !["Curve", "ClosedCurve", "Line"].contains(&ty) {
            continue;
        }
        let ras = m.get("coordinateSystem").and_then(|c| c.as_str()) == Some("RAS");
        let cps = m
            .get("controlPoints")
            .and_then(|c| c.as_array())
            .ok_or(format!("markups[{i}]: no controlPoints"))?;
        let mut points = Vec::with_capacity(cps.len());
        for (k, cp) in cps.iter().enumerate() {
            let pos = cp
                .get("position")
                .and_then(|p| p.as_array())
                .filter(|p| p.len() == 3)
                .ok_or(format!("markups[{i}].controlPoints[{k}]: no 3D position"))?;
            let mut p = [0.0; 3];
            for (j, v) in pos.iter().enumerate() {
                p[j] = v.as_f64().ok_or(format!(
                    "markups[{i}].controlPoints[{k}]: position not numeric"
                ))?;
            }
            if ras {
                p[0] = -p[0];
                p[1] = -p[1];
            }
            points.push(p);
        }
        let radii = m
            .get("measurements")
            .and_then(|ms| ms.as_array())
            .and_then(|ms| {
                ms.iter()
                    .find(|x| x.get("name").and_then(|n| n.as_str()) == Some("Radius"))
            })
            .and_then(|x| x.get("controlPointValues"))
            .and_then(|v| v.as_array())
            .map(|v| v.iter().map(|r| r.as_f64().unwrap_or(f64::NAN)).collect())
            .unwrap_or_default();
        out.push(Branch { points, radii });
    }
    Ok(out)
}

/// Parses an ASCII PLY point cloud with `x y z` and optional `branch` and `radius` vertex
/// properties; points are grouped by `branch` in order of first appearance.
pub fn parse_ply(text: &str) -> Result<Vec<Branch>, String> {
    let mut lines = text.lines();
    if lines.next().map(str::trim) != Some("ply") {
        return Err("not a PLY file".into());
    }
    let mut count = None;
    let mut props: Vec<String> = Vec::new();
    let mut in_vertex = false;
    for line in lines.by_ref() {
        let t: Vec<&str> = line.split_whitespace().collect();
        match t.as_slice() {
            ["format", f, ..] if *f != "ascii" => return Err(format!("format {f}; only ascii")),
            ["element", "vertex", n] => {
                count = Some(n.parse::<usize>().map_err(|_| "bad vertex count")?);
                in_vertex = true;
            }
            ["element", ..] => in_vertex = false,
            ["property", _, name] if in_vertex => props.push((*name).to_string()),
            ["end_header"] => break,
            _ => {}
        }
    }
    let count = count.ok_or("no vertex element")?;
    let col = |n: &str| props.iter().position(|p| p == n);
    let (xi, yi, zi) = match (col("x"), col("y"), col("z")) {
        (Some(x), Some(y), Some(z)) => (x, y, z),
        _ => return Err("vertex has no x, y, z".into()),
    };
    let (bi, ri) = (col("branch"), col("radius"));
    let mut ids: Vec<i64> = Vec::new();
    let mut out: Vec<Branch> = Vec::new();
    for (k, line) in lines.take(count).enumerate() {
        let v: Vec<f64> = numbers(line, &format!("vertex {k}"))?;
        if v.len() < props.len() {
            return Err(format!(
                "vertex {k}: {} values for {} properties",
                v.len(),
                props.len()
            ));
        }
        let b = bi.map_or(0, |i| v[i] as i64);
        let slot = ids.iter().position(|&x| x == b).unwrap_or_else(|| {
            ids.push(b);
            out.push(Branch::default());
            ids.len() - 1
        });
        out[slot].points.push([v[xi], v[yi], v[zi]]);
        if let Some(ri) = ri {
            out[slot].radii.push(v[ri]);
        }
    }
    if out.iter().map(|b| b.points.len()).sum::<usize>() != count {
        return Err("file ends before its vertices".into());
    }
    Ok(out)
}

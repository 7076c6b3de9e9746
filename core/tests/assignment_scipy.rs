//! `assignment` against `scipy.optimize.linear_sum_assignment` (fixtures written by
//! `tools/fixtures_assignment.py`).

use vesselnav_core::assignment::AssignmentWorkspace;

#[test]
fn agrees_with_scipy() {
    let text = include_str!("fixtures/assignment.txt");
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let mut ws = Box::new(AssignmentWorkspace::new());
    let mut cases = 0;
    while let Some(head) = lines.next() {
        let h: Vec<&str> = head.split_whitespace().collect();
        assert_eq!(h[0], "case");
        let (rows, cols): (usize, usize) = (h[1].parse().unwrap(), h[2].parse().unwrap());
        let total: f64 = h[3].parse().unwrap();
        ws.reset(rows, cols).unwrap();
        for r in 0..rows {
            let vals: Vec<f64> = lines
                .next()
                .unwrap()
                .split_whitespace()
                .map(|x| x.parse().unwrap())
                .collect();
            assert_eq!(vals.len(), cols);
            ws.cost_row_mut(r).copy_from_slice(&vals);
        }
        let got = ws.solve().unwrap();
        assert!(
            (got - total).abs() <= 1e-9 * total.abs().max(1.0),
            "{rows}x{cols}: {got} vs scipy {total}"
        );
        let assign = lines.next().unwrap();
        for pair in assign.split_whitespace().skip(1) {
            let (r, c) = pair.split_once(':').unwrap();
            let (r, c): (usize, usize) = (r.parse().unwrap(), c.parse().unwrap());
            assert_eq!(ws.col_of_row(r), Some(c), "{rows}x{cols} row {r}");
        }
        cases += 1;
    }
    assert_eq!(cases, 10);
}

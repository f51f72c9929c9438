//! The hierarchical and the flat file describe the same polygons, read back by a minimal GDSII reader written
//! here independently of the writer (the Python tests read them with gdstk and KLayout too).

use metalens_layout::layout::{Layout, LensCells, OUTSIDE, Pillar, Spec};
use metalens_sim::design::{ArrayDesign, LensDesign, PhaseModel, Variation};
use std::collections::HashMap;

type Poly = Vec<(i64, i64)>;

#[derive(Default)]
struct Structure {
    boundaries: Vec<Poly>,
    refs: Vec<(String, i64, i64, i64, i64, i64, i64)>, // name, x, y, cols, rows, dx, dy
}

/// Parse records into structures (BOUNDARY, SREF and AREF only, as the writer emits).
fn read(bytes: &[u8]) -> HashMap<String, Structure> {
    let mut out = HashMap::new();
    let (mut i, mut name, mut cur) = (0, String::new(), Structure::default());
    let (mut kind, mut sname, mut colrow, mut xy) = (0u16, String::new(), (1i64, 1i64), Vec::<(i64, i64)>::new());
    while i + 4 <= bytes.len() {
        let len = u16::from_be_bytes([bytes[i], bytes[i + 1]]) as usize;
        let rt = u16::from_be_bytes([bytes[i + 2], bytes[i + 3]]);
        let data = &bytes[i + 4..i + len];
        let text = || String::from_utf8_lossy(data).trim_end_matches('\0').to_string();
        match rt {
            0x0606 => name = text(),
            0x0800 | 0x0A00 | 0x0B00 => {
                kind = rt;
                colrow = (1, 1);
            }
            0x1206 => sname = text(),
            0x1302 => colrow = (i16::from_be_bytes([data[0], data[1]]) as i64, i16::from_be_bytes([data[2], data[3]]) as i64),
            0x1003 => {
                xy = data
                    .chunks(8)
                    .map(|c| (i32::from_be_bytes([c[0], c[1], c[2], c[3]]) as i64, i32::from_be_bytes([c[4], c[5], c[6], c[7]]) as i64))
                    .collect()
            }
            0x1100 => match kind {
                0x0800 => {
                    assert_eq!(xy.first(), xy.last(), "a boundary is closed");
                    cur.boundaries.push(xy[..xy.len() - 1].to_vec());
                }
                0x0A00 => cur.refs.push((sname.clone(), xy[0].0, xy[0].1, 1, 1, 0, 0)),
                _ => {
                    let (c, r) = colrow;
                    cur.refs.push((sname.clone(), xy[0].0, xy[0].1, c, r, (xy[1].0 - xy[0].0) / c, (xy[2].1 - xy[0].1) / r));
                }
            },
            0x0700 => {
                out.insert(std::mem::take(&mut name), std::mem::take(&mut cur));
            }
            _ => {}
        }
        i += len;
    }
    out
}

fn expand(lib: &HashMap<String, Structure>, name: &str, at: (i64, i64), out: &mut Vec<Poly>) {
    let s = &lib[name];
    for b in &s.boundaries {
        out.push(b.iter().map(|&(x, y)| (x + at.0, y + at.1)).collect());
    }
    for (n, x, y, cols, rows, dx, dy) in &s.refs {
        for r in 0..*rows {
            for c in 0..*cols {
                expand(lib, n, (at.0 + x + c * dx, at.1 + y + r * dy), out);
            }
        }
    }
}

fn layout(pillar: Pillar, variation: Variation) -> Layout {
    let lens = LensDesign { width: 12e-6, focal_length: 40e-6, model: PhaseModel::Quantized { levels: 8 }, ..LensDesign::paper() };
    let array = ArrayDesign { lens, pitch: 12e-6, count: (3, 2) };
    let widths = vec![0.0, 100e-9, 150e-9, 190e-9, 230e-9, 270e-9, 310e-9, 0.0];
    let spec = Spec { lenses: array.lenses(&variation).unwrap(), widths, widths_y: None, pillar, layer: 3, datatype: 7, db_unit: 1e-9 };
    Layout::new(spec, 1 << 30).unwrap()
}

#[test]
fn hierarchical_and_flat_files_hold_the_same_pillars() {
    for (pillar, variation) in [
        (Pillar::Square, Variation::none()),
        (Pillar::Circle { vertices: 24 }, Variation::none()),
        (Pillar::Square, Variation { focal_sigma: 0.02, phase_sigma: 0.0, seed: 3 }),
    ] {
        let l = layout(pillar, variation);
        let stats = l.stats(30e-9);
        let (hier, flat) = (l.write_hierarchical(Vec::new()).unwrap(), l.write_flat(Vec::new()).unwrap());
        let (mut a, mut b) = (Vec::new(), Vec::new());
        expand(&read(&hier), "ARRAY", (0, 0), &mut a);
        expand(&read(&flat), "ARRAY", (0, 0), &mut b);
        a.sort();
        b.sort();
        assert_eq!(a.len() as u64, stats.pillars, "{pillar:?}");
        assert_eq!(a, b, "{pillar:?} {variation:?}");
        assert!(hier.len() < flat.len(), "the hierarchy is smaller: {} vs {}", hier.len(), flat.len());
        assert_eq!(l.cells.len(), if variation.is_some() { 6 } else { 1 });
        // Every pillar is the square (or polygon) of its level's width, centred on its cell.
        let widths: Vec<i64> = l.widths_db.iter().map(|&w| w as i64).collect();
        for p in &a {
            let (x0, x1) = (p.iter().map(|v| v.0).min().unwrap(), p.iter().map(|v| v.0).max().unwrap());
            assert!(widths.iter().any(|&w| (x1 - x0 - w).abs() <= 2), "a pillar {} wide", x1 - x0);
        }
    }
}

#[test]
fn the_gap_check_flags_a_pillar_set_too_wide_for_the_lattice() {
    let l = layout(Pillar::Square, Variation::none());
    let ok = l.stats(30e-9);
    // 310 nm pillars on a 416 nm lattice leave 106 nm between neighbours; 400 nm ones leave 16 nm.
    assert!((ok.min_gap_inside - 106e-9).abs() < 1e-12, "{}", ok.min_gap_inside);
    assert_eq!(ok.gap_violations, (0, 0));
    // Whole cells never overlap across a seam: no seam is closer than the closest pair inside a lens.
    assert_eq!(ok.min_gap, ok.min_gap_inside);
    let with = |widths: Vec<f64>, pillar: Pillar| {
        let mut s = l.spec.clone();
        s.widths = widths;
        s.pillar = pillar;
        Layout::new(s, 1 << 30).unwrap().stats(30e-9)
    };
    let wide = with(vec![0.0, 100e-9, 150e-9, 190e-9, 230e-9, 270e-9, 400e-9, 0.0], Pillar::Square);
    assert!(wide.gap_violations.0 > 0 && (wide.min_gap_inside - 16e-9).abs() < 1e-12, "{:?}", wide.gap_violations);
    // A hexagon with a circle's area reaches past w/2 along x (a vertex on the axis): 386 nm circles as
    // hexagons overlap their row neighbours, which the check sees from the polygon, not from the width.
    let widths = vec![0.0, 100e-9, 150e-9, 190e-9, 230e-9, 270e-9, 386e-9, 0.0];
    let square = with(widths.clone(), Pillar::Square);
    let hexagon = with(widths, Pillar::Circle { vertices: 6 });
    assert!((square.min_gap_inside - 30e-9).abs() < 1e-12);
    assert!(hexagon.min_gap_inside < 0.0, "{}", hexagon.min_gap_inside);
}

/// A level map given cell by cell: the computed map given back lays out the same file, byte for byte. A map of
/// rectangles draws each level's (wx, wy), hierarchical and flat alike, and the gap check measures each axis by
/// its own width.
#[test]
fn a_given_level_map_and_rectangles_are_laid_out() {
    let l = layout(Pillar::Square, Variation::none());
    let given = Layout::with_cells(l.spec.clone(), l.cells[0].clone()).unwrap();
    assert_eq!(given.write_hierarchical(Vec::new()).unwrap(), l.write_hierarchical(Vec::new()).unwrap());
    // Level 1 is 100 x 380 nm: 316 nm apart along x on the 416 nm lattice, 36 nm along y. Level 2, 0 x 200 nm,
    // is the empty cell; it fills row 0 of the map.
    let mut spec = l.spec.clone();
    spec.widths = vec![0.0, 100e-9, 0.0];
    spec.widths_y = Some(vec![0.0, 380e-9, 200e-9]);
    let c = &l.cells[0];
    let levels: Vec<u8> = (0..c.n * c.n)
        .map(|k| {
            if c.levels[k] == OUTSIDE {
                OUTSIDE
            } else if k < c.n {
                2
            } else {
                1
            }
        })
        .collect();
    let inside = levels.iter().filter(|&&v| v == 1).count() as u64;
    let r = Layout::with_cells(spec, LensCells { i0: c.i0, n: c.n, levels }).unwrap();
    assert_eq!(r.pillar_polygon(1, (0, 0)), vec![(-50, -190), (50, -190), (50, 190), (-50, 190)]);
    assert!(!r.drawn(2) && r.drawn(1));
    let s = r.stats(30e-9);
    assert_eq!(s.pillars, inside * 6, "six lenses");
    assert!((s.min_gap_inside - 36e-9).abs() < 1e-15 && (s.min_feature - 100e-9).abs() < 1e-15, "{s:?}");
    assert_eq!(s.gap_violations.0, 0);
    assert!(r.stats(40e-9).gap_violations.0 > 0, "36 nm along y is below 40 nm");
    let (mut a, mut b) = (Vec::new(), Vec::new());
    expand(&read(&r.write_hierarchical(Vec::new()).unwrap()), "ARRAY", (0, 0), &mut a);
    expand(&read(&r.write_flat(Vec::new()).unwrap()), "ARRAY", (0, 0), &mut b);
    a.sort();
    b.sort();
    assert_eq!(a, b);
    assert_eq!(a.len() as u64, s.pillars);
    // A map with a level the set does not have (it has 8), or of the wrong size, is refused.
    let bad = LensCells { i0: c.i0, n: c.n, levels: vec![9; c.n * c.n] };
    assert!(Layout::with_cells(l.spec.clone(), bad).is_err());
    assert!(Layout::with_cells(l.spec.clone(), LensCells { i0: c.i0, n: c.n, levels: vec![0; 3] }).is_err());
}

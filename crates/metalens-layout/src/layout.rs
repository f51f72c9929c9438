//! The pillar layout of a metalens array: every lens's lattice cells and their levels, checked, and written as
//! GDSII, hierarchical or flat.
//!
//! Cell `(i, j)` of a lens is centred at `((i + 1/2) a, (j + 1/2) a)` from the lens centre, and holds the
//! pillar of its level ([`metalens_sim::design::LensDesign::cell_level`], the level `fig2 --lens library`
//! simulates). A cell is laid out when it lies wholly inside the aperture
//! ([`metalens_sim::design::LensDesign::cell_inside`]), so the cells of neighbouring lenses never overlap. A
//! level whose pillar width is 0 is the empty cell: nothing is drawn there.

use crate::error::{Error, Result, invalid};
use crate::gdsii::{self, Writer};
use metalens_sim::design::LensInstance;
use rayon::prelude::*;
use std::io::Write;

/// The pillar's cross-section.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pillar {
    /// A square of side the pillar width.
    Square,
    /// A circle of diameter the pillar width, as a regular polygon of `vertices` with the circle's area.
    Circle {
        /// Vertices (3 to [`gdsii::MAX_VERTICES`]).
        vertices: usize,
    },
}

/// What to lay out and how.
#[derive(Clone, Debug)]
pub struct Spec {
    /// Every lens of the array as built (`ArrayDesign::lenses`): centre and design.
    pub lenses: Vec<LensInstance>,
    /// Pillar width of each level, metres (0 is the empty cell).
    pub widths: Vec<f64>,
    /// Rectangles: each level's width along y, metres (`widths` is then the width along x; a level with either
    /// width 0 is the empty cell). `None`: the cross-section is `pillar` of width `widths`.
    pub widths_y: Option<Vec<f64>>,
    /// The pillars' cross-section.
    pub pillar: Pillar,
    /// GDSII layer and datatype of the pillars.
    pub layer: i16,
    /// GDSII datatype.
    pub datatype: i16,
    /// Database unit, metres (1e-9 by default in the CLI).
    pub db_unit: f64,
}

/// One distinct lens: its level grid, shared by every lens of the array built the same.
#[derive(Clone, Debug, PartialEq)]
pub struct LensCells {
    /// The first cell index along each axis (cells `i0 .. i0 + n`).
    pub i0: i64,
    /// Cells per side.
    pub n: usize,
    /// Level of cell `(i0 + c, i0 + r)` at `[r * n + c]` (row 0 at the bottom); [`OUTSIDE`] outside the aperture.
    pub levels: Vec<u8>,
}

/// The level of a cell outside the aperture in [`LensCells::levels`] and the pillar map.
pub const OUTSIDE: u8 = 255;

/// A laid-out array: the distinct lenses and which lens each array position uses.
#[derive(Clone, Debug)]
pub struct Layout {
    /// The spec it was made from.
    pub spec: Spec,
    /// The distinct lenses.
    pub cells: Vec<LensCells>,
    /// For each lens of `spec.lenses`, its index in `cells`.
    pub lens_cell: Vec<usize>,
    /// The lattice constant, in database units.
    pub lattice_db: i32,
    /// Each level's pillar width snapped to the database grid, in database units.
    pub widths_db: Vec<i32>,
    /// Each level's width along y on the database grid (rectangles), in database units.
    pub widths_y_db: Option<Vec<i32>>,
}

/// Counts and checks of a layout, as the CLI reports them.
#[derive(Clone, Debug, PartialEq)]
pub struct Stats {
    /// Lattice cells inside the apertures, all lenses.
    pub cells: u64,
    /// Pillars drawn (cells whose level is not the empty cell).
    pub pillars: u64,
    /// Cells per level, all lenses.
    pub per_level: Vec<u64>,
    /// The narrowest drawn pillar across x or y, metres (its polygon, on the database grid).
    pub min_feature: f64,
    /// The smallest edge-to-edge gap between neighbouring pillars (along rows and columns, within a lens and
    /// across the seam between neighbouring lenses), metres.
    pub min_gap: f64,
    /// The smallest gap within lenses alone, metres.
    pub min_gap_inside: f64,
    /// Neighbouring pairs closer than the gap limit, within lenses and across seams.
    pub gap_violations: (u64, u64),
    /// The bounding box of the drawn pillars, metres: `(x0, y0, x1, y1)`.
    pub bbox: (f64, f64, f64, f64),
}

impl Layout {
    /// Lay out `spec`: check it, and compute the levels of every distinct lens, within `max_bytes` of memory.
    pub fn new(spec: Spec, max_bytes: u64) -> Result<Self> {
        Self::check(&spec)?;
        let first = &spec.lenses[0];
        let levels = spec.widths.len();
        // Lenses of an array differ by their focal length alone (`ArrayDesign::lenses`): keyed by it, with the
        // whole design compared, the distinct ones are found in one pass.
        let mut keys: std::collections::HashMap<u64, Vec<usize>> = std::collections::HashMap::new();
        let mut designs: Vec<&metalens_sim::design::LensDesign> = Vec::new();
        let mut lens_cell = Vec::with_capacity(spec.lenses.len());
        for l in &spec.lenses {
            let bucket = keys.entry(l.design.focal_length.to_bits()).or_default();
            let k = match bucket.iter().copied().find(|&k| *designs[k] == l.design) {
                Some(k) => k,
                None => {
                    designs.push(&l.design);
                    bucket.push(designs.len() - 1);
                    designs.len() - 1
                }
            };
            lens_cell.push(k);
        }
        // A level byte per cell of every distinct lens, counted before any is allocated.
        let across = (first.design.cell_range().end - first.design.cell_range().start) as u64;
        optics_core::memory::check(
            &format!("layout ({} distinct lenses of {across} x {across} cells)", designs.len()),
            (designs.len() as u64).saturating_mul(across.saturating_mul(across)),
            max_bytes,
        )?;
        let cells: Vec<LensCells> = designs
            .iter()
            .map(|d| {
                let range = d.cell_range();
                let n = (range.end - range.start) as usize;
                let i0 = range.start;
                let levels: Vec<u8> = (0..n * n)
                    .into_par_iter()
                    .map(|k| {
                        let (i, j) = (i0 + (k % n) as i64, i0 + (k / n) as i64);
                        if d.cell_inside(i, j) { d.cell_level(i, j, levels).map_or(OUTSIDE, |v| v as u8) } else { OUTSIDE }
                    })
                    .collect();
                LensCells { i0, n, levels }
            })
            .collect();
        Ok(Self::assemble(spec, cells, lens_cell))
    }

    /// Lay out `spec` with every lens holding the given level map (`cells`: one distinct lens whose cells were
    /// chosen one by one, by an optimiser or a selection rule, instead of by its design's phase). The map's cells
    /// that do not lie wholly inside the aperture are left out, as [`Layout::new`] leaves them.
    pub fn with_cells(spec: Spec, mut cells: LensCells) -> Result<Self> {
        Self::check(&spec)?;
        if cells.n == 0 || cells.levels.len() != cells.n * cells.n {
            return Err(invalid("level map", format!("{n} x {n} levels", n = cells.n), cells.levels.len()));
        }
        if let Some(v) = cells.levels.iter().find(|&&v| v != OUTSIDE && v as usize >= spec.widths.len()) {
            return Err(invalid("level map", format!("levels below {} or {OUTSIDE} (outside)", spec.widths.len()), v));
        }
        let d = &spec.lenses[0].design;
        for (k, v) in cells.levels.iter_mut().enumerate() {
            let (i, j) = (cells.i0 + (k % cells.n) as i64, cells.i0 + (k / cells.n) as i64);
            if !d.cell_inside(i, j) {
                *v = OUTSIDE;
            }
        }
        let lens_cell = vec![0; spec.lenses.len()];
        Ok(Self::assemble(spec, vec![cells], lens_cell))
    }

    /// The checks both constructors make: lenses, levels, database grid, widths, cross-section and extent.
    fn check(spec: &Spec) -> Result<()> {
        let Some(first) = spec.lenses.first() else {
            return Err(invalid("lenses", "at least one lens", "none"));
        };
        let levels = spec.widths.len();
        if !(2..=254).contains(&levels) {
            return Err(invalid("levels", "2 to 254 pillar levels", levels));
        }
        let db = spec.db_unit;
        if !(db.is_finite() && (1e-12..=1e-6).contains(&db)) {
            return Err(invalid("--db-unit", "a database unit from 1 pm to 1 um", format!("{db:e} m")));
        }
        let a = first.design.lattice;
        // Cell centres sit at half-lattice offsets from lens centres: both must fall on the database grid, so
        // that the flat and the hierarchical files place every pillar at the same integer coordinates.
        let whole = |v: f64| (v / db - (v / db).round()).abs() < 1e-4;
        if !whole(a / 2.0) {
            return Err(invalid(
                "lattice",
                format!("half the lattice on the database grid of {:e} m (a smaller --db-unit)", db),
                format!("{a:e} m"),
            ));
        }
        for l in &spec.lenses {
            if l.design.lattice != a {
                return Err(invalid("lattice", "one lattice for every lens", format!("{:e} and {a:e} m", l.design.lattice)));
            }
            if !whole(l.centre.0) || !whole(l.centre.1) {
                return Err(invalid(
                    "lens centres",
                    format!("lens centres on the database grid of {db:e} m (a smaller --db-unit)"),
                    format!("({:e}, {:e}) m", l.centre.0, l.centre.1),
                ));
            }
        }
        if let Some(w) = spec.widths.iter().find(|w| !(w.is_finite() && **w >= 0.0 && **w < a)) {
            return Err(invalid("pillar set", format!("widths from 0 to below the lattice {a:e} m"), format!("{w:e} m")));
        }
        if let Pillar::Circle { vertices } = spec.pillar
            && !(3..=gdsii::MAX_VERTICES).contains(&vertices)
        {
            return Err(invalid("--vertices", format!("3 to {} vertices", gdsii::MAX_VERTICES), vertices));
        }
        if let Some(wy) = &spec.widths_y {
            if wy.len() != levels {
                return Err(invalid("pillar set", format!("{levels} widths along y, one per level"), wy.len()));
            }
            if let Some(w) = wy.iter().find(|w| !(w.is_finite() && **w >= 0.0 && **w < a)) {
                return Err(invalid("pillar set", format!("widths along y from 0 to below the lattice {a:e} m"), format!("{w:e} m")));
            }
            if spec.pillar != Pillar::Square {
                return Err(invalid("pillar", "square cross-sections for rectangles", format!("{:?}", spec.pillar)));
            }
        }
        let across = (first.design.cell_range().end - first.design.cell_range().start) as u64;
        // Every coordinate, and an array reference's far corners, must fit GDSII's 32-bit integers.
        let widest = spec.widths.iter().chain(spec.widths_y.iter().flatten()).copied().fold(0.0, f64::max) * 1.6;
        let far = spec.lenses.iter().map(|l| l.centre.0.abs().max(l.centre.1.abs())).fold(0.0, f64::max)
            + (across as f64 / 2.0 + 1.0) * a
            + widest;
        let extent = far + spec.lenses.iter().map(|l| l.centre.0.abs() + l.centre.1.abs()).fold(0.0, f64::max);
        if extent / db > 1.0e9 {
            return Err(invalid(
                "--db-unit",
                format!(
                    "coordinates within +-2^31 database units: the layout reaches {far:.3e} m, at a database unit of {db:e} m (a larger unit)"
                ),
                format!("{db:e} m"),
            ));
        }
        Ok(())
    }

    fn assemble(spec: Spec, cells: Vec<LensCells>, lens_cell: Vec<usize>) -> Self {
        let (a, db) = (spec.lenses[0].design.lattice, spec.db_unit);
        let lattice_db = (a / db).round() as i32;
        let snap = |w: &Vec<f64>| w.iter().map(|w| (w / db).round() as i32).collect::<Vec<i32>>();
        let widths_db = snap(&spec.widths);
        let widths_y_db = spec.widths_y.as_ref().map(snap);
        Layout { spec, cells, lens_cell, lattice_db, widths_db, widths_y_db }
    }

    /// Whether `level` draws a pillar (neither of its widths is 0 on the database grid).
    pub fn drawn(&self, level: usize) -> bool {
        self.widths_db[level] > 0 && self.widths_y_db.as_ref().is_none_or(|w| w[level] > 0)
    }

    /// Lens columns and rows `(Mx, My)` of the array.
    pub fn grid(&self) -> (usize, usize) {
        let l = &self.spec.lenses;
        (l.iter().map(|l| l.index.0).max().unwrap_or(0) + 1, l.iter().map(|l| l.index.1).max().unwrap_or(0) + 1)
    }

    fn cell_name(&self, k: usize) -> String {
        if self.cells.len() == 1 { "LENS".into() } else { format!("LENS_{k}") }
    }

    fn pillar_name(&self, level: usize) -> String {
        match &self.widths_y_db {
            None => format!("PILLAR_L{level}_W{}", self.widths_db[level]),
            Some(wy) => format!("PILLAR_L{level}_W{}x{}", self.widths_db[level], wy[level]),
        }
    }

    /// The pillar of `level` centred at `(x, y)`, in database units.
    pub fn pillar_polygon(&self, level: usize, (x, y): (i32, i32)) -> Vec<(i32, i32)> {
        let w = self.widths_db[level];
        match self.spec.pillar {
            Pillar::Square => {
                let h = self.widths_y_db.as_ref().map_or(w, |wy| wy[level]);
                let (lo, hi) = (-(w / 2), w - w / 2);
                let (ylo, yhi) = (-(h / 2), h - h / 2);
                vec![(x + lo, y + ylo), (x + hi, y + ylo), (x + hi, y + yhi), (x + lo, y + yhi)]
            }
            Pillar::Circle { vertices } => {
                // The regular polygon with the circle's area: circumradius r sqrt(2 pi / (n sin(2 pi / n))).
                let n = vertices as f64;
                let r = w as f64 / 2.0 * (2.0 * std::f64::consts::PI / (n * (2.0 * std::f64::consts::PI / n).sin())).sqrt();
                (0..vertices)
                    .map(|k| {
                        let t = 2.0 * std::f64::consts::PI * (k as f64 + 0.5) / n;
                        (x + (r * t.cos()).round() as i32, y + (r * t.sin()).round() as i32)
                    })
                    .collect()
            }
        }
    }

    /// The centre of cell `(i, j)` of lens `lens`, database units.
    fn centre_db(&self, lens: usize, i: i64, j: i64) -> (i32, i32) {
        let (cx, cy) = self.spec.lenses[lens].centre;
        let db = self.spec.db_unit;
        let half = self.lattice_db as i64;
        let at = |c: f64, i: i64| ((c / db).round() as i64 + (2 * i + 1) * half / 2) as i32;
        (at(cx, i), at(cy, j))
    }

    /// Each level's polygon extents from its centre, database units: `[+x, -x, +y, -y]` (all >= 0; zeros for
    /// the empty cell). A circle's polygon reaches past `w/2` where a vertex lies on an axis.
    pub fn extents(&self) -> Vec<[i64; 4]> {
        (0..self.widths_db.len())
            .map(|l| {
                if !self.drawn(l) {
                    return [0; 4];
                }
                let p = self.pillar_polygon(l, (0, 0));
                let (xs, ys) = (p.iter().map(|v| v.0 as i64), p.iter().map(|v| v.1 as i64));
                [xs.clone().max().unwrap_or(0), -xs.min().unwrap_or(0), ys.clone().max().unwrap_or(0), -ys.min().unwrap_or(0)]
            })
            .collect()
    }

    /// Count the pillars, and check the edge-to-edge gaps of neighbouring pillars (from their polygons' real
    /// extents) against `min_gap` (metres).
    pub fn stats(&self, min_gap: f64) -> Stats {
        let db = self.spec.db_unit;
        let levels = self.widths_db.len();
        let mut uses = vec![0u64; self.cells.len()];
        for &k in &self.lens_cell {
            uses[k] += 1;
        }
        let mut per_level = vec![0u64; levels];
        for (k, c) in self.cells.iter().enumerate() {
            for &v in &c.levels {
                if v != OUTSIDE {
                    per_level[v as usize] += uses[k];
                }
            }
        }
        let drawn = |v: u8| v != OUTSIDE && self.drawn(v as usize);
        let ext = self.extents();
        // The gap between pillar p and its neighbour q at +x (axis 0) or +y (axis 1), centres `d` apart.
        let gap = |p: u8, q: u8, axis: usize, d: i64| d - ext[p as usize][2 * axis] - ext[q as usize][2 * axis + 1];
        let a = self.lattice_db as i64;
        let limit = (min_gap / db).round() as i64;
        let (mut min_inside, mut inside_bad) = (i64::MAX, 0u64);
        for (k, c) in self.cells.iter().enumerate() {
            let n = c.n;
            let (g, bad) = (0..n)
                .into_par_iter()
                .map(|r| {
                    let (mut g, mut bad) = (i64::MAX, 0u64);
                    for col in 0..n {
                        let v = c.levels[r * n + col];
                        if !drawn(v) {
                            continue;
                        }
                        for (axis, rr, cc) in [(0, r, col + 1), (1, r + 1, col)] {
                            if rr < n && cc < n && drawn(c.levels[rr * n + cc]) {
                                let gp = gap(v, c.levels[rr * n + cc], axis, a);
                                g = g.min(gp);
                                bad += (gp < limit) as u64;
                            }
                        }
                    }
                    (g, bad)
                })
                .reduce(|| (i64::MAX, 0), |x, y| (x.0.min(y.0), x.1 + y.1));
            min_inside = min_inside.min(g);
            inside_bad += bad * uses[k];
        }
        // Seams: the outermost drawn cells of neighbouring lenses in the same row (or column). Under the
        // whole-cell rule the cells of two lenses never overlap, so a seam is never closer than the lattice;
        // it is checked all the same, against the polygons.
        let (mut min_seam, mut seam_bad) = (i64::MAX, 0u64);
        let lenses = &self.spec.lenses;
        let at: std::collections::HashMap<(usize, usize), usize> = lenses.iter().enumerate().map(|(i, l)| (l.index, i)).collect();
        for (p, lp) in lenses.iter().enumerate() {
            for (axis, q) in [(0, at.get(&(lp.index.0 + 1, lp.index.1))), (1, at.get(&(lp.index.0, lp.index.1 + 1)))] {
                let Some(&q) = q else { continue };
                let (cp, cq) = (&self.cells[self.lens_cell[p]], &self.cells[self.lens_cell[q]]);
                for t in 0..cp.n.min(cq.n) {
                    // Along the seam: the last drawn cell of p and the first of q on line t.
                    let line = |c: &LensCells, fwd: bool| -> Option<(usize, u8)> {
                        let at = |s: usize| if axis == 0 { c.levels[t * c.n + s] } else { c.levels[s * c.n + t] };
                        let s = if fwd { (0..c.n).find(|&s| at(s) != OUTSIDE) } else { (0..c.n).rfind(|&s| at(s) != OUTSIDE) };
                        s.map(|s| (s, at(s)))
                    };
                    let (Some((sp, vp)), Some((sq, vq))) = (line(cp, false), line(cq, true)) else { continue };
                    if !drawn(vp) || !drawn(vq) {
                        continue;
                    }
                    let (ip, iq) = (cp.i0 + sp as i64, cq.i0 + sq as i64);
                    let d = if axis == 0 {
                        self.centre_db(q, iq, cq.i0 + t as i64).0 as i64 - self.centre_db(p, ip, cp.i0 + t as i64).0 as i64
                    } else {
                        self.centre_db(q, cq.i0 + t as i64, iq).1 as i64 - self.centre_db(p, cp.i0 + t as i64, ip).1 as i64
                    };
                    let gp = gap(vp, vq, axis, d);
                    min_seam = min_seam.min(gp);
                    seam_bad += (gp < limit) as u64;
                }
            }
        }
        let gap_m = |g: i64| if g == i64::MAX { f64::INFINITY } else { g as f64 * db };
        // A pillar's narrowest extent across x or y.
        let min_feature = (0..levels)
            .filter(|&l| per_level[l] > 0 && self.drawn(l))
            .map(|l| (ext[l][0] + ext[l][1]).min(ext[l][2] + ext[l][3]) as f64 * db)
            .fold(f64::INFINITY, f64::min);
        Stats {
            cells: per_level.iter().sum(),
            pillars: (0..levels).filter(|&l| self.drawn(l)).map(|l| per_level[l]).sum(),
            per_level,
            min_feature,
            min_gap: gap_m(min_inside.min(min_seam)),
            min_gap_inside: gap_m(min_inside),
            gap_violations: (inside_bad, seam_bad),
            bbox: self.bbox(),
        }
    }

    fn bbox(&self) -> (f64, f64, f64, f64) {
        let mut b = (i64::MAX, i64::MAX, i64::MIN, i64::MIN);
        for (lens, &k) in self.lens_cell.iter().enumerate() {
            let c = &self.cells[k];
            for r in 0..c.n {
                for col in 0..c.n {
                    let v = c.levels[r * c.n + col];
                    if v == OUTSIDE || !self.drawn(v as usize) {
                        continue;
                    }
                    let poly = self.pillar_polygon(v as usize, self.centre_db(lens, c.i0 + col as i64, c.i0 + r as i64));
                    for (x, y) in poly {
                        b = (b.0.min(x as i64), b.1.min(y as i64), b.2.max(x as i64), b.3.max(y as i64));
                    }
                }
            }
        }
        let db = self.spec.db_unit;
        (b.0 as f64 * db, b.1 as f64 * db, b.2 as f64 * db, b.3 as f64 * db)
    }

    /// Write the hierarchical layout: one cell per drawn pillar level, one per distinct lens (each row's runs of
    /// equal pillars as array references), and `ARRAY` placing the lenses (one array reference when they are
    /// all the same and on a regular grid).
    pub fn write_hierarchical<W: Write>(&self, out: W) -> Result<W> {
        let mut w = Writer::new(out, "METAII", self.spec.db_unit)?;
        for level in 0..self.widths_db.len() {
            if self.drawn(level) {
                w.begin_structure(&self.pillar_name(level))?;
                w.boundary(self.spec.layer, self.spec.datatype, &self.pillar_polygon(level, (0, 0)))?;
                w.end_structure()?;
            }
        }
        let a = self.lattice_db;
        for (k, c) in self.cells.iter().enumerate() {
            w.begin_structure(&self.cell_name(k))?;
            for r in 0..c.n {
                let row = &c.levels[r * c.n..(r + 1) * c.n];
                let mut s = 0;
                while s < c.n {
                    let v = row[s];
                    let mut e = s + 1;
                    while e < c.n && row[e] == v && e - s < gdsii::MAX_COLROW as usize {
                        e += 1;
                    }
                    if v != OUTSIDE && self.drawn(v as usize) {
                        // Centre of cell (i, j) relative to the lens centre: (2i + 1) a / 2.
                        let at = |i: i64| ((2 * i + 1) * a as i64 / 2) as i32;
                        let origin = (at(c.i0 + s as i64), at(c.i0 + r as i64));
                        let name = self.pillar_name(v as usize);
                        if e - s == 1 {
                            w.sref(&name, origin)?;
                        } else {
                            w.aref(&name, origin, (e - s) as u32, 1, a, a)?;
                        }
                    }
                    s = e;
                }
            }
            w.end_structure()?;
        }
        w.begin_structure("ARRAY")?;
        let db = self.spec.db_unit;
        let to_db = |v: f64| (v / db).round() as i32;
        let lenses = &self.spec.lenses;
        let (mx, my) = self.grid();
        let regular = self.cells.len() == 1 && lenses.len() == mx * my;
        let at: std::collections::HashMap<(usize, usize), (i32, i32)> =
            lenses.iter().map(|l| (l.index, (to_db(l.centre.0), to_db(l.centre.1)))).collect();
        let first = at.get(&(0, 0)).copied();
        let px = first.zip(at.get(&(1, 0))).map_or(0, |(f, l)| l.0 - f.0);
        let py = first.zip(at.get(&(0, 1))).map_or(0, |(f, l)| l.1 - f.1);
        let f = first.unwrap_or_default();
        let grid_ok = regular
            && first.is_some()
            && at
                .iter()
                .all(|(&(a, b), &c)| c.0 as i64 == f.0 as i64 + a as i64 * px as i64 && c.1 as i64 == f.1 as i64 + b as i64 * py as i64);
        if grid_ok && mx as u32 <= gdsii::MAX_COLROW && my as u32 <= gdsii::MAX_COLROW {
            w.aref(&self.cell_name(0), f, mx as u32, my as u32, px, py)?;
        } else {
            for (lens, l) in lenses.iter().enumerate() {
                w.sref(&self.cell_name(self.lens_cell[lens]), (to_db(l.centre.0), to_db(l.centre.1)))?;
            }
        }
        w.end_structure()?;
        Ok(w.finish()?)
    }

    /// Write the flat layout: every pillar its own polygon in one cell, `ARRAY`. Rows are built in parallel in
    /// batches and written in order, so memory stays bounded whatever the pillar count.
    pub fn write_flat<W: Write>(&self, out: W) -> Result<W> {
        let mut w = Writer::new(out, "METAII", self.spec.db_unit)?;
        w.begin_structure("ARRAY")?;
        let (layer, datatype) = (self.spec.layer, self.spec.datatype);
        for (lens, &k) in self.lens_cell.iter().enumerate() {
            let c = &self.cells[k];
            for batch in (0..c.n).collect::<Vec<_>>().chunks(64) {
                let rows: Vec<Vec<u8>> = batch
                    .par_iter()
                    .map(|&r| {
                        let mut bytes = Vec::new();
                        for col in 0..c.n {
                            let v = c.levels[r * c.n + col];
                            if v != OUTSIDE && self.drawn(v as usize) {
                                let poly = self.pillar_polygon(v as usize, self.centre_db(lens, c.i0 + col as i64, c.i0 + r as i64));
                                gdsii::boundary_bytes(&mut bytes, layer, datatype, &poly);
                            }
                        }
                        bytes
                    })
                    .collect();
                for b in rows {
                    w.raw().write_all(&b).map_err(Error::Io)?;
                }
            }
        }
        w.end_structure()?;
        Ok(w.finish()?)
    }
}

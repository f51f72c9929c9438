//! `metaii gds`: the lens array that `fig2 --lens library` simulates, cell for cell, as a GDSII layout for
//! electron-beam lithography, with the layout checks a mask shop asks for (docs/fab.md).
//!
//! The pillar set is fig2's: `--library` (a CSV), or the paper's cell solved by RCWA at the design
//! wavelength. Lenses that differ by fabrication variation (`--focal-sigma`) become distinct lens cells.

use crate::Context;
use crate::error::{Result, bad_input, failed};
use crate::input::{lens_of, load_system};
use metalens_layout::layout::{Layout, OUTSIDE, Pillar, Spec, Stats};
use metalens_sim::design::{ArrayDesign, PhaseModel, Variation};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The pillars' cross-section.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PillarShape {
    /// Squares, as the paper's library.
    #[default]
    Square,
    /// Circles, as regular polygons with the circle's area.
    Circle,
}

/// What `metaii gds` is asked for (SI units).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Request {
    /// System file or built-in name (`None`: paper-real).
    pub system: Option<String>,
    /// Pillar library CSV (`None`: the paper's cell by RCWA at the design wavelength).
    pub library: Option<PathBuf>,
    /// Pillar levels.
    pub levels: usize,
    /// The pillars' cross-section.
    pub pillar: PillarShape,
    /// Vertices of a circular pillar's polygon.
    pub vertices: usize,
    /// GDSII layer.
    pub layer: i16,
    /// GDSII datatype.
    pub datatype: i16,
    /// Database unit, metres.
    pub db_unit: f64,
    /// Every pillar its own polygon in one cell.
    pub flat: bool,
    /// The smallest allowed gap between neighbouring pillars, metres.
    pub min_gap: f64,
    /// The smallest allowed pillar, metres.
    pub min_feature: f64,
    /// Refuse a layout that fails its checks, instead of warning.
    pub strict: bool,
    /// Relative spread of each lens's focal length (fabrication variation; 0: none).
    pub focal_sigma: f64,
    /// Seed of the variation.
    pub seed: u64,
}

impl Default for Request {
    fn default() -> Self {
        Request {
            system: None,
            library: None,
            levels: 8,
            pillar: PillarShape::Square,
            vertices: 32,
            layer: 1,
            datatype: 0,
            db_unit: 1e-9,
            flat: false,
            min_gap: 30e-9,
            min_feature: 50e-9,
            strict: false,
            focal_sigma: 0.0,
            seed: 1,
        }
    }
}

/// The layout checks (docs/fab.md).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Checks {
    /// The smallest edge-to-edge gap between neighbouring pillars, within lenses and across seams, m.
    pub min_gap_m: f64,
    /// The smallest gap within lenses alone, m.
    pub min_gap_inside_m: f64,
    /// The gap limit, m.
    pub gap_limit_m: f64,
    /// Neighbouring pillar pairs closer than the limit inside lenses.
    pub gap_violations_inside: u64,
    /// Pairs closer than the limit across the seams between neighbouring lenses.
    pub gap_violations_seam: u64,
    /// The smallest drawn pillar, m.
    pub min_feature_m: f64,
    /// The feature limit, m.
    pub feature_limit_m: f64,
    /// Levels whose target phase no pillar reaches, so that their cells fall back on the empty cell (the
    /// paper's eighth level).
    pub unreachable_levels: Vec<usize>,
    /// Cells on those levels, all lenses.
    pub unreachable_cells: u64,
    /// Whether the fabrication rules (gap and feature) are met; unreachable levels are reported, not failed.
    pub passed: bool,
}

/// What `metaii gds` computed.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Report {
    /// The system file or built-in name.
    pub system: String,
    /// Where the pillar set came from.
    pub library: String,
    /// Pillar width per level, m.
    pub width_m: Vec<f64>,
    /// The chosen pillar's phase error per level against its target, rad.
    pub phase_error_rad: Vec<f64>,
    /// Lattice cells inside the apertures, all lenses.
    pub cells: u64,
    /// Pillars drawn.
    pub pillars: u64,
    /// Cells per level, all lenses.
    pub cells_per_level: Vec<u64>,
    /// Lens cells in the file (distinct lenses).
    pub distinct_lenses: usize,
    /// The pillars' bounding box, m: `[x0, y0, x1, y1]`.
    pub bbox_m: [f64; 4],
    /// Hierarchical or flat.
    pub flat: bool,
    /// The checks.
    pub checks: Checks,
    /// Seconds of the layout (levels and checks).
    pub layout_s: f64,
    /// Seconds of writing the GDSII file ([`Report::write`]; 0 before).
    pub write_s: f64,
    /// Bytes of the GDSII file (0 before writing).
    pub gds_bytes: u64,
    /// Warnings (failed checks, when not strict).
    pub warnings: Vec<String>,
    /// Files written by [`Report::write`].
    pub files: Vec<PathBuf>,
    /// The layout, for writing (not in the JSON).
    #[serde(skip)]
    pub layout: Option<std::sync::Arc<Layout>>,
}

/// Check the request's ranges.
fn check(req: &Request) -> Result<()> {
    if req.levels < 2 || req.levels > 254 {
        return Err(bad_input(format!("--levels: expected 2 to 254, got {}", req.levels)));
    }
    for (flag, v) in [("--min-gap", req.min_gap), ("--min-feature", req.min_feature)] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(bad_input(format!("{flag}: expected a length >= 0, got {v:e} m")));
        }
    }
    if !(req.focal_sigma.is_finite() && req.focal_sigma >= 0.0) {
        return Err(bad_input(format!("--focal-sigma: expected a finite spread >= 0, got {}", req.focal_sigma)));
    }
    if req.layer < 0 || req.datatype < 0 {
        return Err(bad_input(format!("--layer/--datatype: expected 0 to 32767, got {} and {}", req.layer, req.datatype)));
    }
    Ok(())
}

/// Lay out the request's array and check it (writes nothing; [`Report::write`] writes the files).
pub fn run(req: &Request, ctx: &Context) -> Result<Report> {
    let t0 = Instant::now();
    check(req)?;
    let (sys, source) = load_system(req.system.as_deref(), "paper-real")?;
    let lambda = sys.design_wavelength;
    let f2 = crate::fig2::Request { system: req.system.clone(), library: req.library.clone(), levels: req.levels, ..Default::default() };
    let (set, info) = crate::fig2::pillar_set(&f2, &sys, &[lambda], ctx)?;
    let widths = set.widths.clone();
    let array = ArrayDesign {
        lens: lens_of(&sys, PhaseModel::Pillars(std::sync::Arc::new(set))),
        pitch: sys.lens_pitch,
        count: (sys.lens_count[0], sys.lens_count[1]),
    };
    array.validate().map_err(bad_input)?;
    let lenses = array.lenses(&Variation { focal_sigma: req.focal_sigma, phase_sigma: 0.0, seed: req.seed }).map_err(bad_input)?;
    let pillar = match req.pillar {
        PillarShape::Square => Pillar::Square,
        PillarShape::Circle => Pillar::Circle { vertices: req.vertices },
    };
    let spec =
        Spec { lenses, widths: widths.clone(), widths_y: None, pillar, layer: req.layer, datatype: req.datatype, db_unit: req.db_unit };
    let layout = Layout::new(spec, ctx.max_memory).map_err(bad_input)?;
    let stats: Stats = layout.stats(req.min_gap);
    if stats.pillars == 0 {
        return Err(bad_input(format!(
            "gds: expected a layout with pillars, got none (an aperture of {:.4e} m holds no whole {:.4e} m cell with a pillar)",
            sys.lens_pitch, sys.lattice
        )));
    }
    // pillar_map.npy holds a byte per cell of every lens (not only the distinct ones).
    let n = layout.cells.iter().map(|c| c.n as u64).max().unwrap_or(0);
    crate::memory::check("gds: pillar_map.npy", (layout.lens_cell.len() as u64).saturating_mul(n * n), ctx.max_memory)?;
    // A level other than 0 whose chosen pillar is the empty cell more than half a level's step off: its target
    // phase is out of the library's reach (the in-phase rule or a floor may give a reachable level the empty cell).
    let half_step = std::f64::consts::PI / widths.len() as f64;
    let unreachable: Vec<usize> = (1..widths.len()).filter(|&k| widths[k] == 0.0 && info.phase_error_rad[k].abs() > half_step).collect();
    let unreachable_cells = unreachable.iter().map(|&k| stats.per_level[k]).sum();
    let feature_bad = stats.min_feature < req.min_feature;
    let gap_bad = stats.gap_violations.0 + stats.gap_violations.1 > 0;
    let checks = Checks {
        min_gap_m: stats.min_gap,
        min_gap_inside_m: stats.min_gap_inside,
        gap_limit_m: req.min_gap,
        gap_violations_inside: stats.gap_violations.0,
        gap_violations_seam: stats.gap_violations.1,
        min_feature_m: stats.min_feature,
        feature_limit_m: req.min_feature,
        unreachable_levels: unreachable.clone(),
        unreachable_cells,
        passed: !feature_bad && !gap_bad,
    };
    let mut warnings = Vec::new();
    if gap_bad {
        warnings.push(format!(
            "layout: {} neighbouring pillar pairs inside lenses and {} across lens seams are closer than --min-gap {:.1} nm (smallest {:.1} nm inside, {:.1} nm in all)",
            stats.gap_violations.0,
            stats.gap_violations.1,
            req.min_gap * 1e9,
            stats.min_gap_inside * 1e9,
            stats.min_gap * 1e9
        ));
    }
    if feature_bad {
        warnings.push(format!(
            "layout: the smallest pillar is {:.1} nm, below --min-feature {:.1} nm",
            stats.min_feature * 1e9,
            req.min_feature * 1e9
        ));
    }
    if req.strict && !warnings.is_empty() {
        return Err(bad_input(format!("--strict: {}", warnings.join("; "))));
    }
    if !unreachable.is_empty() {
        warnings.push(format!(
            "layout: levels {unreachable:?} are out of the library's phase reach and fall back on the empty cell ({unreachable_cells} cells)"
        ));
    }
    let (x0, y0, x1, y1) = stats.bbox;
    Ok(Report {
        system: source,
        library: info.source,
        width_m: widths,
        phase_error_rad: info.phase_error_rad,
        cells: stats.cells,
        pillars: stats.pillars,
        cells_per_level: stats.per_level,
        distinct_lenses: layout.cells.len(),
        bbox_m: [x0, y0, x1, y1],
        flat: req.flat,
        checks,
        layout_s: t0.elapsed().as_secs_f64(),
        write_s: 0.0,
        gds_bytes: 0,
        warnings,
        files: Vec::new(),
        layout: Some(std::sync::Arc::new(layout)),
    })
}

/// Check `--out`: a `.gds` file.
pub fn check_out(out: &Path) -> Result<()> {
    if out.extension().is_none_or(|e| !e.eq_ignore_ascii_case("gds")) {
        return Err(bad_input(format!("--out {}: expected a .gds file", out.display())));
    }
    Ok(())
}

impl Report {
    /// Write the GDSII file at `gds` (atomically), and beside it `pillar_map.npy` (the level of every cell of
    /// every lens, `(My, Mx, N, N)` uint8, row 0 at the bottom, 255 outside the aperture) and `preview.png`
    /// (a lens's centre and edge, the pillars drawn to scale).
    pub fn write(&mut self, gds: &Path) -> Result<()> {
        check_out(gds)?;
        crate::output::out_parent(gds)?;
        let layout = self.layout.clone().ok_or_else(|| failed("gds: the report holds no layout"))?;
        let t = Instant::now();
        let flat = self.flat;
        optics_core::io::atomic_write(gds, |w| {
            let r = if flat { layout.write_flat(w) } else { layout.write_hierarchical(w) };
            r.map(|_| ()).map_err(|e| optics_core::Error::Io { path: gds.into(), source: std::io::Error::other(e.to_string()) })
        })?;
        self.write_s = t.elapsed().as_secs_f64();
        self.gds_bytes = std::fs::metadata(gds).map_or(0, |m| m.len());
        let dir = gds.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        let map = dir.join("pillar_map.npy");
        optics_core::io::write_npy(&map, &pillar_map(&layout))?;
        let mut files = vec![gds.to_path_buf(), map];
        files.extend(preview(&layout, &dir.join("preview"))?);
        self.files = files;
        Ok(())
    }

    /// A few lines for the terminal.
    pub fn text(&self) -> String {
        let c = &self.checks;
        format!(
            "{} pillars in {} cells ({} distinct lens cell{}, {}), {:.1} MB in {:.2} s\nlevels: {}\nchecks: min gap {:.1} nm (limit {:.1} nm; {} pairs inside lenses, {} across seams below it), min feature {:.1} nm (limit {:.1} nm), unreachable levels {:?}: {}",
            self.pillars,
            self.cells,
            self.distinct_lenses,
            if self.distinct_lenses == 1 { "" } else { "s" },
            if self.flat { "flat" } else { "hierarchical" },
            self.gds_bytes as f64 / 1e6,
            self.write_s,
            self.width_m.iter().zip(&self.cells_per_level).map(|(w, n)| format!("{:.0} nm x {n}", w * 1e9)).collect::<Vec<_>>().join(", "),
            c.min_gap_m * 1e9,
            c.gap_limit_m * 1e9,
            c.gap_violations_inside,
            c.gap_violations_seam,
            c.min_feature_m * 1e9,
            c.feature_limit_m * 1e9,
            c.unreachable_levels,
            if c.passed { "passed" } else { "FAILED" }
        )
    }
}

/// The level of every cell of every lens: `(My, Mx, N, N)`, row 0 at the bottom, [`OUTSIDE`] outside.
pub fn pillar_map(layout: &Layout) -> ndarray::Array4<u8> {
    let lenses = &layout.spec.lenses;
    let (mx, my) = layout.grid();
    let n = layout.cells.iter().map(|c| c.n).max().unwrap_or(0);
    let mut map = ndarray::Array4::from_elem((my, mx, n, n), OUTSIDE);
    for (lens, l) in lenses.iter().enumerate() {
        let c = &layout.cells[layout.lens_cell[lens]];
        for r in 0..c.n {
            for col in 0..c.n {
                map[[l.index.1, l.index.0, r, col]] = c.levels[r * c.n + col];
            }
        }
    }
    map
}

/// `preview.png`: the first lens near its centre (where its first pillars are) and at its right edge, 12 um x
/// 12 um each, rasterised at 10 nm with the pillars to scale, coloured by width.
fn preview(layout: &Layout, stem: &Path) -> Result<Vec<PathBuf>> {
    let db = layout.spec.db_unit;
    let c = &layout.cells[layout.lens_cell[0]];
    let (cx, cy) = layout.spec.lenses[0].centre;
    let half_w = layout.spec.lenses[0].design.width / 2.0;
    let (side, step) = (12e-6, 10e-9);
    let n = (side / step) as usize;
    let a = layout.lattice_db as f64 * db;
    // The central zone (levels 0 and, on the paper's set, the unreachable last one) is empty: the window starts
    // 2 um before the first drawn pillar along the centre row.
    let row0 = (-c.i0) as usize;
    let first = (row0..c.n).find(|&col| {
        let v = c.levels[row0 * c.n + col];
        v != OUTSIDE && layout.widths_db[v as usize] > 0
    });
    let first_x = first.map_or(0.0, |col| (c.i0 + col as i64) as f64 * a);
    let centre_x0 = (first_x - 2e-6).clamp(-side / 2.0, (half_w - side).max(-side / 2.0));
    let panel = |x0: f64, y0: f64| {
        // Sample (r, k) at (x0 + (k + 1/2) step, y0 + (r + 1/2) step) relative to the lens centre.
        ndarray::Array2::from_shape_fn((n, n), |(r, k)| {
            let (x, y) = (x0 + (k as f64 + 0.5) * step, y0 + (r as f64 + 0.5) * step);
            let (i, j) = ((x / a).floor() as i64, (y / a).floor() as i64);
            let (col, row) = (i - c.i0, j - c.i0);
            if col < 0 || row < 0 || col >= c.n as i64 || row >= c.n as i64 {
                return 0.0;
            }
            let v = c.levels[row as usize * c.n + col as usize];
            if v == OUTSIDE {
                return 0.0;
            }
            let w = layout.widths_db[v as usize] as f64 * db;
            let (dx, dy) = (x - (i as f64 + 0.5) * a, y - (j as f64 + 0.5) * a);
            let inside = match layout.spec.pillar {
                Pillar::Square => dx.abs() <= w / 2.0 && dy.abs() <= w / 2.0,
                Pillar::Circle { .. } => dx * dx + dy * dy <= w * w / 4.0,
            };
            if inside { w * 1e9 } else { 0.0 }
        })
    };
    let widest = layout.widths_db.iter().copied().max().unwrap_or(1) as f64 * db * 1e9;
    let grid = optics_core::plot::HeatmapGrid {
        title: format!("Pillars of lens (0, 0) at ({:.0}, {:.0}) um, to scale", cx * 1e6, cy * 1e6),
        panels: vec![
            (
                format!("near the centre: x = {:.0} to {:.0} um (the first pillars)", centre_x0 * 1e6, (centre_x0 + side) * 1e6),
                panel(centre_x0, -side / 2.0),
            ),
            (
                format!(
                    "edge: x = {:.0} to {:.0} um (aperture edge {:.0} um)",
                    (half_w - side + 2e-6) * 1e6,
                    (half_w + 2e-6) * 1e6,
                    half_w * 1e6
                ),
                panel(half_w - side + 2e-6, -side / 2.0),
            ),
        ],
        columns: 2,
        x_extent: (0.0, side * 1e6),
        y_extent: (-side / 2.0 * 1e6, side / 2.0 * 1e6),
        origin: optics_core::plot::Origin::Lower,
        x_label: "x from the panel's left side (um)".into(),
        y_label: "y from the lens centre (um)".into(),
        value_label: "pillar width (nm)".into(),
        colormap: optics_core::plot::Colormap::Viridis,
        value_range: (0.0, widest.max(1.0)),
        size: (1200, 660),
    };
    Ok(grid.save(stem)?)
}

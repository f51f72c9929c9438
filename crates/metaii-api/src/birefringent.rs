//! `metaii library --rectangular`: the library of rectangular pillars `(wx, wy)` at both linear
//! polarisations at the design wavelength (the one nearest 547 nm), the pillar chosen for each of a grid of
//! target phase pairs `(phi_x, phi_y)` by the complex-distance rule, and the coverage of that plane
//! (`metalens_sim::birefringent`). The cell, widths, orders and rule are `metaii library`'s.
//!
//! `report.write(dir)` writes `birefringent.csv` (one row per rectangle), the phase and coverage maps and
//! `birefringent.json`.

use crate::context::Context;
use crate::error::{Result, bad_input};
use crate::library::{MIN_T00_POWER, Request, check, design_wavelength, spec};
use crate::output::{out_dir, write_json};
use crate::rcwa::PillarShape;
use metalens_sim::birefringent::{Coverage, Library, coverage, sweep};
use metalens_sim::rcwa::Solver;
use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, TAU};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Target phases per axis of the coverage grid.
pub const TARGETS: usize = 24;

/// The rectangular library; serialises to the JSON of `metaii library --rectangular --json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Report {
    /// Lattice period, m.
    pub period_m: f64,
    /// Pillar height, m.
    pub height_m: f64,
    /// Retained orders.
    pub harmonics: usize,
    /// The wavelength solved (the one of the request's nearest 547 nm), m.
    pub wavelength_m: f64,
    /// The widths along each axis, m.
    pub widths_m: Vec<f64>,
    /// `phi_x` against the empty cell in `[0, 2 pi)`, row-major in `wy` (`[iy * n + ix]`), rad.
    pub phase_x_rad: Vec<f64>,
    /// `phi_y`, the same layout.
    pub phase_y_rad: Vec<f64>,
    /// Zero-order power, x-polarised.
    pub tx_power: Vec<f64>,
    /// Zero-order power, y-polarised.
    pub ty_power: Vec<f64>,
    /// Targets per axis of the coverage grid (cell centres of `[0, 2 pi)^2`).
    pub targets: usize,
    /// The least zero-order power, both polarisations, of a chosen pillar.
    pub min_t00_power: f64,
    /// Fraction of targets realised with both phase errors within pi / 8 (half a step of 8 levels).
    pub coverage_within_pi_8: f64,
    /// The same within pi / 4.
    pub coverage_within_pi_4: f64,
    /// RMS phase error over the targets and both axes, rad.
    pub rms_phase_error_rad: f64,
    /// Mean zero-order power of the chosen pillars (the mean of x and y).
    pub mean_chosen_power: f64,
    /// Wall-clock seconds of the sweep.
    pub seconds: f64,
    /// Files written by [`Report::write`].
    pub files: Vec<PathBuf>,
    /// The solved library.
    #[serde(skip)]
    pub library: Option<Library>,
    /// The choices over the target grid.
    #[serde(skip)]
    pub coverage: Option<Coverage>,
    /// Where [`Report::write`] wrote.
    #[serde(skip)]
    pub dir: Option<PathBuf>,
}

/// Solve every `(wx, wy)` of the request's widths at its wavelength nearest 547 nm (one x-polarised solve per
/// pair; y from the turned cell) and the coverage of `TARGETS x TARGETS` target pairs; writes nothing.
pub fn run(req: &Request, ctx: &Context) -> Result<Report> {
    let t0 = Instant::now();
    check(req)?;
    if req.shape != PillarShape::Square {
        return Err(bad_input("--shape: expected square with --rectangular (rectangles of widths (wx, wy))"));
    }
    crate::work::check_rcwa("rectangular library", req.widths.saturating_mul(req.widths), req.harmonics, ctx)?;
    let spec = spec(req)?;
    let wavelength = design_wavelength(&req.wavelengths).ok_or_else(|| bad_input("--wavelengths: expected at least one wavelength"))?;
    let lib = sweep(&spec, wavelength, &Solver::new(), ctx.parallelism).map_err(bad_input)?;
    let cov = coverage(&lib, TARGETS, metalens_sim::library::Eligible::power(MIN_T00_POWER));
    let chosen: Vec<_> = cov.choices.iter().flatten().collect();
    let errors: Vec<f64> = chosen.iter().flat_map(|c| [c.error.0, c.error.1]).collect();
    let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len().max(1) as f64).sqrt();
    let mean_power = chosen.iter().map(|c| 0.5 * (c.cell.tx_power + c.cell.ty_power)).sum::<f64>() / chosen.len().max(1) as f64;
    let col = |f: fn(&metalens_sim::birefringent::Cell) -> f64| lib.cells.iter().map(f).collect::<Vec<_>>();
    Ok(Report {
        period_m: req.period,
        height_m: req.height,
        harmonics: req.harmonics,
        wavelength_m: wavelength,
        widths_m: lib.widths.clone(),
        phase_x_rad: col(|c| c.phases().0),
        phase_y_rad: col(|c| c.phases().1),
        tx_power: col(|c| c.tx_power),
        ty_power: col(|c| c.ty_power),
        targets: TARGETS,
        min_t00_power: MIN_T00_POWER,
        coverage_within_pi_8: cov.fraction_within(PI / 8.0),
        coverage_within_pi_4: cov.fraction_within(PI / 4.0),
        rms_phase_error_rad: rms,
        mean_chosen_power: mean_power,
        seconds: t0.elapsed().as_secs_f64(),
        files: Vec::new(),
        library: Some(lib),
        coverage: Some(cov),
        dir: None,
    })
}

impl Report {
    /// The CSV: one row per rectangle.
    pub fn csv(&self) -> String {
        let mut csv = String::from("wx_m,wy_m,wavelength_m,tx_re,tx_im,ty_re,ty_im,phase_x_rad,phase_y_rad,tx_power,ty_power\n");
        for c in self.library.iter().flat_map(|l| &l.cells) {
            let (px, py) = c.phases();
            csv += &format!(
                "{:.6e},{:.6e},{:.6e},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9}\n",
                c.wx, c.wy, self.wavelength_m, c.tx.re, c.tx.im, c.ty.re, c.ty.im, px, py, c.tx_power, c.ty_power
            );
        }
        csv
    }

    /// Write `birefringent.csv`, the maps `birefringent-phase-x` (`phi_x` over `(wx, wy)`),
    /// `birefringent-coverage` (the larger phase error of the chosen pillar over the target plane) and
    /// `birefringent-power` (its mean zero-order power), then `birefringent.json`.
    pub fn write(&mut self, dir: &Path) -> Result<Vec<PathBuf>> {
        use ndarray::Array2;
        use optics_core::plot::{Colormap, Heatmap};
        let dir = out_dir(dir)?;
        let csv_path = dir.join("birefringent.csv");
        optics_core::io::write_bytes(&csv_path, self.csv().as_bytes())?;
        let mut files = vec![csv_path];
        let n = self.widths_m.len();
        let half = 0.5 * (self.widths_m.last().copied().unwrap_or(0.0) - self.widths_m[0]) / (n.max(2) - 1) as f64 * 1e9;
        let w_extent = (self.widths_m[0] * 1e9 - half, self.widths_m.last().copied().unwrap_or(0.0) * 1e9 + half);
        let phase = Heatmap {
            colormap: Colormap::Viridis,
            value_range: Some((0.0, TAU)),
            ..Heatmap::new(
                format!("x-polarised delay of a (wx, wy) pillar at {:.0} nm (y: the transpose)", self.wavelength_m * 1e9),
                Array2::from_shape_fn((n, n), |(iy, ix)| self.phase_x_rad[iy * n + ix]),
                w_extent,
                w_extent,
            )
            .labels("wx (nm)", "wy (nm)", "phi_x (rad)")
        };
        files.extend(phase.save(&dir.join("birefringent-phase-x"))?);
        let k = self.targets;
        let choices = self.coverage.as_ref().map(|c| c.choices.clone()).unwrap_or_default();
        let at = |f: &dyn Fn(&metalens_sim::birefringent::Choice) -> f64| {
            Array2::from_shape_fn((k, k), |(iy, ix)| choices.get(iy * k + ix).copied().flatten().map_or(f64::NAN, |c| f(&c)))
        };
        let target_extent = (0.0, TAU);
        let error = Heatmap {
            value_range: Some((0.0, PI / 2.0)),
            ..Heatmap::new(
                format!("Phase error of the chosen pillar ({k} x {k} targets)"),
                at(&|c| c.error.0.abs().max(c.error.1.abs())),
                target_extent,
                target_extent,
            )
            .labels("target phi_x (rad)", "target phi_y (rad)", "max(|error x|, |error y|) (rad)")
        };
        files.extend(error.save(&dir.join("birefringent-coverage"))?);
        let power = Heatmap {
            colormap: Colormap::Viridis,
            value_range: Some((0.0, 1.0)),
            ..Heatmap::new(
                "Mean zero-order power of the chosen pillar (x and y)",
                at(&|c| 0.5 * (c.cell.tx_power + c.cell.ty_power)),
                target_extent,
                target_extent,
            )
            .labels("target phi_x (rad)", "target phi_y (rad)", "T00, mean of x and y (fraction of incident power)")
        };
        files.extend(power.save(&dir.join("birefringent-power"))?);
        let path = dir.join("birefringent.json");
        files.push(path.clone());
        self.files = files.clone();
        self.dir = Some(dir);
        write_json(&path, self)?;
        Ok(files)
    }

    /// The summary printed.
    pub fn text(&self) -> String {
        let n = self.widths_m.len();
        let to = self.dir.as_ref().map_or(String::new(), |d| format!(" -> {}", d.display()));
        format!(
            "{n} x {n} rectangles at {:.0} nm, {} orders, in {:.1} s{to}\n\
             coverage of {k} x {k} target pairs (T00 >= {}): {:.1} % within pi/8, {:.1} % within pi/4; rms phase error {:.3} rad; mean T00 of the chosen pillars {:.3}",
            self.wavelength_m * 1e9,
            self.harmonics,
            self.seconds,
            self.min_t00_power,
            100.0 * self.coverage_within_pi_8,
            100.0 * self.coverage_within_pi_4,
            self.rms_phase_error_rad,
            self.mean_chosen_power,
            k = self.targets,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A coarse library: the coverage fractions are ordered and the files are written; circles are refused by
    /// flag.
    #[test]
    fn a_coarse_rectangular_library_covers_and_writes() {
        let req = Request { widths: 6, harmonics: 21, wavelengths: vec![460e-9, 547e-9], ..Request::default() };
        let mut r = run(&req, &Context::sequential()).unwrap();
        assert_eq!(r.wavelength_m, 547e-9);
        assert_eq!(r.phase_x_rad.len(), 36);
        assert!(r.coverage_within_pi_8 <= r.coverage_within_pi_4 && r.coverage_within_pi_4 <= 1.0);
        assert!(r.coverage_within_pi_4 > 0.0 && r.coverage_within_pi_4 < 1.0, "{}", r.coverage_within_pi_4);
        let dir = tempfile::tempdir().unwrap();
        let files = r.write(dir.path()).unwrap();
        assert_eq!(files.len(), 8, "{files:?}");
        assert!(files.iter().all(|f| f.exists()));
        assert_eq!(std::fs::read_to_string(dir.path().join("birefringent.csv")).unwrap().lines().count(), 37);
        let e = run(&Request { wavelengths: vec![], ..req.clone() }, &Context::sequential()).unwrap_err();
        assert!(e.is_input() && e.to_string() == "--wavelengths: expected at least one wavelength", "{e}");
        let e = run(&Request { shape: PillarShape::Circle, ..req }, &Context::sequential()).unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("--shape: expected square"), "{e}");
    }
}

//! `metaii library`: the nanopillar phase/amplitude library (the paper's Fig. S1): a width sweep of one pillar
//! cell by RCWA at each wavelength, the phase against the empty cell unwrapped along the width, and the
//! discrete `levels`-pillar set chosen at the design wavelength (the one nearest 547 nm) by a rule (the
//! paper's nearest phase, or the largest in-phase transmission) among pillars that transmit at least 30 % in
//! the zero order (`metalens_sim::library`).
//!
//! `report.write(dir)` writes `library.csv` (one row per width and wavelength: `metaii fig2 --lens library
//! --library FILE` reads it), the phase and transmission charts, and `library.json`.

use crate::context::Context;
use crate::error::{Result, bad_input};
use crate::input::quantity;
use crate::material::IndexSpec;
use crate::output::{out_dir, write_json};
use crate::rcwa::{Factorization, PillarShape, indices};
pub use ii_render::system::PillarRule;
use metalens_sim::library::{Choice, Curve, Eligible, LibrarySpec, Rule, choose, sweep_with};
use metalens_sim::rcwa::Solver;
use optics_core::units::Dimension;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Zero-order power a pillar of the discrete set must transmit at the design wavelength.
pub const MIN_T00_POWER: f64 = 0.3;

/// The library's selection rule for a system's (or a request's) rule.
pub fn rule(r: PillarRule) -> Rule {
    match r {
        PillarRule::NearestPhase => Rule::NearestPhase,
        PillarRule::InPhase => Rule::InPhase,
    }
}

/// The library to compute, SI units; `Default` is the command's defaults (the paper's cell: 416 nm lattice,
/// 500 nm of n = 1.9 on glass, square pillars, 64 widths up to the period minus a 30 nm gap, 460/547/630 nm,
/// 197 orders, Li's rule, 8 levels by the nearest phase).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Request {
    /// Lattice period, m.
    pub period: f64,
    /// Pillar height, m.
    pub height: f64,
    /// Pillar index: a number or a material, taken at each wavelength.
    pub n_pillar: IndexSpec,
    /// Substrate index: a number or a material.
    pub n_substrate: IndexSpec,
    /// Pillar cross-section.
    pub shape: PillarShape,
    /// Fabrication gap: the widest pillar is the period minus this, m.
    pub gap: f64,
    /// Widths swept from 0 to the widest (at least 2).
    pub widths: usize,
    /// Wavelengths, m.
    pub wavelengths: Vec<f64>,
    /// Retained orders per solve.
    pub harmonics: usize,
    /// Phase levels of the discrete pillar set (at least 2).
    pub levels: usize,
    /// How each level gets its pillar.
    pub rule: PillarRule,
    /// Fourier factorisation rule.
    pub factorization: Factorization,
}

impl Default for Request {
    fn default() -> Self {
        Request {
            period: ii_render::system::paper::LATTICE,
            height: ii_render::system::paper::PILLAR_HEIGHT,
            n_pillar: ii_render::system::paper::PILLAR_INDEX.into(),
            n_substrate: ii_render::system::paper::SUBSTRATE_INDEX.into(),
            shape: PillarShape::Square,
            gap: 30e-9,
            widths: 64,
            wavelengths: ii_render::system::paper::WAVELENGTHS.to_vec(),
            harmonics: 197,
            levels: 8,
            rule: PillarRule::NearestPhase,
            factorization: Factorization::Li,
        }
    }
}

/// A library configuration file (TOML): any of the request's keys, lengths as quantity text (`"416nm"`),
/// `shape` as `square`/`circle`, `factorization` as `li`/`laurent`, `rule` as `nearest-phase`/`in-phase`,
/// indices as numbers or material names or YAML files (relative to the configuration file). Unknown keys are
/// refused.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Lattice period.
    pub period: Option<String>,
    /// Pillar height.
    pub height: Option<String>,
    /// Pillar index.
    pub n_pillar: Option<IndexSpec>,
    /// Substrate index.
    pub n_substrate: Option<IndexSpec>,
    /// `square` or `circle`.
    pub shape: Option<String>,
    /// Fabrication gap.
    pub gap: Option<String>,
    /// Widths swept.
    pub widths: Option<usize>,
    /// Wavelengths.
    pub wavelengths: Option<Vec<String>>,
    /// Retained orders.
    pub harmonics: Option<usize>,
    /// Phase levels.
    pub levels: Option<usize>,
    /// `nearest-phase` or `in-phase`.
    pub rule: Option<String>,
    /// `li` or `laurent`.
    pub factorization: Option<String>,
}

impl Config {
    /// Read a configuration file; errors name it (`--config PATH: ...`).
    pub fn read(path: &Path) -> Result<Config> {
        let text = optics_core::io::read_text_bounded(path, optics_core::io::MAX_TEXT_FILE)
            .map_err(|e| bad_input(format!("--config {}: {e}", path.display())))?;
        let mut c: Config = toml::from_str(&text).map_err(|e| bad_input(format!("--config {}: {}", path.display(), e.message())))?;
        // Material files are named relative to the configuration file.
        let base = path.parent().unwrap_or(Path::new(""));
        for i in [&mut c.n_pillar, &mut c.n_substrate].into_iter().flatten() {
            if let IndexSpec::Material(m) = i
                && (m.ends_with(".yml") || m.ends_with(".yaml"))
                && Path::new(m.as_str()).is_relative()
            {
                *m = base.join(&*m).display().to_string();
            }
        }
        Ok(c)
    }

    /// The request: the given keys over the defaults. Quantities are parsed in the order period, height, gap,
    /// then shape, factorization and wavelengths; errors name the flag (`--period: ...`).
    pub fn request(&self) -> Result<Request> {
        let d = Request::default();
        let len = |flag: &str, v: &Option<String>, d: f64| v.as_deref().map_or(Ok(d), |t| quantity(flag, t, Dimension::Length));
        let period = len("--period", &self.period, d.period)?;
        let height = len("--height", &self.height, d.height)?;
        let gap = len("--gap", &self.gap, d.gap)?;
        let shape = match self.shape.as_deref() {
            None | Some("square") => PillarShape::Square,
            Some("circle") => PillarShape::Circle,
            Some(other) => return Err(bad_input(format!("shape: expected square or circle, got `{other}`"))),
        };
        let factorization = match self.factorization.as_deref() {
            None | Some("li") => Factorization::Li,
            Some("laurent") => Factorization::Laurent,
            Some(other) => return Err(bad_input(format!("factorization: expected li or laurent, got `{other}`"))),
        };
        let rule = match self.rule.as_deref() {
            None | Some("nearest-phase") => PillarRule::NearestPhase,
            Some("in-phase") => PillarRule::InPhase,
            Some(other) => return Err(bad_input(format!("rule: expected nearest-phase or in-phase, got `{other}`"))),
        };
        let wavelengths = match &self.wavelengths {
            Some(v) => v.iter().map(|t| quantity("wavelengths", t, Dimension::Length)).collect::<Result<_>>()?,
            None => d.wavelengths,
        };
        Ok(Request {
            period,
            height,
            n_pillar: self.n_pillar.clone().unwrap_or(d.n_pillar),
            n_substrate: self.n_substrate.clone().unwrap_or(d.n_substrate),
            shape,
            gap,
            widths: self.widths.unwrap_or(d.widths),
            wavelengths,
            harmonics: self.harmonics.unwrap_or(d.harmonics),
            levels: self.levels.unwrap_or(d.levels),
            rule,
            factorization,
        })
    }
}

/// One wavelength's curve as columns.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CurveColumns {
    /// Wavelength, m.
    pub wavelength_m: f64,
    /// Pillar widths, m.
    pub width_m: Vec<f64>,
    /// Phase against the empty cell, unwrapped along the width (rad).
    pub phase_rad: Vec<f64>,
    /// Transmission amplitude relative to the empty cell.
    pub amplitude: Vec<f64>,
    /// Zero-order transmitted power fraction.
    pub t00_power: Vec<f64>,
    /// Total transmitted power fraction.
    pub t_total: Vec<f64>,
    /// Total reflected power fraction.
    pub r_total: Vec<f64>,
}

/// One chosen pillar.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pillar {
    /// Target delay, rad in `[0, 2 pi)`.
    pub target_rad: f64,
    /// Chosen width, m.
    pub width_m: f64,
    /// Its phase minus the target, wrapped (rad).
    pub phase_error_rad: f64,
    /// Its zero-order power.
    pub t00_power: f64,
}

/// The discrete pillar set.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PillarSetReport {
    /// The design wavelength it was chosen at, m.
    pub wavelength_m: f64,
    /// Phase levels.
    pub levels: usize,
    /// How each level got its pillar: `nearest-phase` or `in-phase`.
    pub rule: PillarRule,
    /// The minimum zero-order power of a chosen pillar.
    pub min_t00_power: f64,
    /// RMS phase error over the levels (rad).
    pub rms_phase_error_rad: f64,
    /// The mean over the levels of `Re(t exp(-i target))`, the chosen transmission along its target phasor
    /// (1 for lossless exact levels): the set's focal field on axis relative to ideal levels'.
    pub mean_in_phase: f64,
    /// The pillars, by target.
    pub pillars: Vec<Pillar>,
}

/// The library; serialises to the JSON of `metaii library --json` (`files` once written).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Report {
    /// Lattice period, m.
    pub period_m: f64,
    /// Pillar height, m.
    pub height_m: f64,
    /// Pillar index as asked (a number or a material).
    pub n_pillar: IndexSpec,
    /// Substrate index as asked.
    pub n_substrate: IndexSpec,
    /// The pillar's `(n, k)` at each wavelength.
    pub pillar_nk: Vec<[f64; 2]>,
    /// The substrate's index at each wavelength (its real part).
    pub substrate_n: Vec<f64>,
    /// Pillar cross-section.
    pub shape: PillarShape,
    /// Retained orders.
    pub harmonics: usize,
    /// The rule used.
    pub factorization: Factorization,
    /// Wavelengths, m.
    pub wavelengths_m: Vec<f64>,
    /// Largest minus smallest unwrapped phase per wavelength (rad).
    pub phase_coverage_rad: Vec<f64>,
    /// The curves as columns.
    pub curves: Vec<CurveColumns>,
    /// The discrete set.
    pub set: PillarSetReport,
    /// Wall-clock seconds of the sweep.
    pub seconds: f64,
    /// Files written by [`Report::write`] (empty before).
    pub files: Vec<PathBuf>,
    /// The solved curves (complex transmissions included), what `library.csv` holds.
    #[serde(skip)]
    pub library: Vec<Curve>,
    /// The chosen pillars as the library computed them.
    #[serde(skip)]
    pub choices: Vec<Choice>,
    /// Where [`Report::write`] wrote (for the text summary).
    #[serde(skip)]
    pub dir: Option<PathBuf>,
}

/// The design wavelength of a list: the one nearest 547 nm (the first of equals); `None` for an empty list.
pub fn design_wavelength(wavelengths: &[f64]) -> Option<f64> {
    wavelengths.iter().copied().min_by(|a, b| (a - 547e-9).abs().total_cmp(&(b - 547e-9).abs()))
}

/// Check the request's ranges (the messages of `metaii library`).
pub fn check(req: &Request) -> Result<()> {
    if req.widths < 2 || req.levels < 2 {
        return Err(bad_input("--widths/--levels: expected at least 2"));
    }
    let widest = req.period - req.gap;
    if widest.is_nan() || widest <= 0.0 {
        return Err(bad_input(format!("--gap: expected less than the period ({:.4e} m), got {:.4e} m", req.period, req.gap)));
    }
    if let Some(l) = req.wavelengths.iter().find(|l| !(l.is_finite() && **l > 0.0)) {
        return Err(bad_input(format!("--wavelengths: expected lengths > 0, got {l:e} m")));
    }
    indices(&req.n_pillar, &req.n_substrate, &req.wavelengths).map(|_| ())
}

/// The sweep spec of a request (checked by [`check`]: its indices are defined at its wavelengths).
pub fn spec(req: &Request) -> Result<LibrarySpec> {
    let widest = req.period - req.gap;
    let (n_pillar, n_substrate) = indices(&req.n_pillar, &req.n_substrate, &req.wavelengths)?;
    Ok(LibrarySpec {
        period: req.period,
        height: req.height,
        n_pillar,
        n_substrate,
        circular: req.shape == PillarShape::Circle,
        widths: (0..req.widths).map(|i| widest * i as f64 / (req.widths - 1) as f64).collect(),
        wavelengths: req.wavelengths.clone(),
        harmonics: req.harmonics,
        factorization: req.factorization.rule(),
    })
}

/// Compute the library: one solver (sequential dense algebra) for every solve, widths in parallel under
/// `ctx.parallelism`; writes nothing.
pub fn run(req: &Request, ctx: &Context) -> Result<Report> {
    let t0 = Instant::now();
    check(req)?;
    crate::work::check_rcwa("library", req.widths.saturating_mul(req.wavelengths.len()), req.harmonics, ctx)?;
    let spec = spec(req)?;
    let curves = sweep_with(&spec, &Solver::new(), ctx.parallelism).map_err(bad_input)?;
    // The discrete set at the design wavelength (the one nearest 547 nm).
    let wavelength = design_wavelength(&req.wavelengths).expect("one curve at least");
    let design = curves.iter().find(|c| c.wavelength == wavelength).expect("a curve per wavelength");
    let set = choose(design, req.levels, Eligible::power(MIN_T00_POWER), rule(req.rule));
    let design_wavelength = design.wavelength;
    let rms = (set.iter().map(|s| s.error * s.error).sum::<f64>() / set.len().max(1) as f64).sqrt();
    let amplitude = |s: &Choice| design.points.iter().find(|p| p.width == s.width).map_or(0.0, |p| p.t_rel.norm());
    let mean_in_phase = set.iter().map(|s| amplitude(s) * s.error.cos()).sum::<f64>() / set.len().max(1) as f64;
    let col = |c: &Curve, f: fn(&metalens_sim::library::Point) -> f64| c.points.iter().map(f).collect::<Vec<_>>();
    let columns = curves
        .iter()
        .map(|c| CurveColumns {
            wavelength_m: c.wavelength,
            width_m: col(c, |p| p.width),
            phase_rad: col(c, |p| p.phase),
            amplitude: col(c, |p| p.t_rel.norm()),
            t00_power: col(c, |p| p.t00_power),
            t_total: col(c, |p| p.t_total),
            r_total: col(c, |p| p.r_total),
        })
        .collect();
    Ok(Report {
        period_m: req.period,
        height_m: req.height,
        n_pillar: req.n_pillar.clone(),
        n_substrate: req.n_substrate.clone(),
        pillar_nk: crate::material::nk_at(&spec.n_pillar, &req.wavelengths),
        substrate_n: crate::material::nk_at(&spec.n_substrate, &req.wavelengths).iter().map(|nk| nk[0]).collect(),
        shape: req.shape,
        harmonics: req.harmonics,
        factorization: req.factorization,
        wavelengths_m: req.wavelengths.clone(),
        phase_coverage_rad: curves.iter().map(|c| c.phase_coverage()).collect(),
        curves: columns,
        set: PillarSetReport {
            wavelength_m: design_wavelength,
            levels: req.levels,
            rule: req.rule,
            min_t00_power: MIN_T00_POWER,
            rms_phase_error_rad: rms,
            mean_in_phase,
            pillars: set
                .iter()
                .map(|s| Pillar { target_rad: s.target, width_m: s.width, phase_error_rad: s.error, t00_power: s.t00_power })
                .collect(),
        },
        seconds: t0.elapsed().as_secs_f64(),
        files: Vec::new(),
        library: curves,
        choices: set,
        dir: None,
    })
}

impl Report {
    /// The CSV `metaii library` writes (`metalens_sim::library::import_csv` reads it back).
    pub fn csv(&self) -> String {
        let mut csv = String::from("width_m,wavelength_m,t_rel_re,t_rel_im,amplitude,phase_rad,t00_power,t_total,r_total\n");
        for c in &self.library {
            for p in &c.points {
                csv += &format!(
                    "{:.6e},{:.6e},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9}\n",
                    p.width,
                    c.wavelength,
                    p.t_rel.re,
                    p.t_rel.im,
                    p.t_rel.norm(),
                    p.phase,
                    p.t00_power,
                    p.t_total,
                    p.r_total
                );
            }
        }
        csv
    }

    /// Write `library.csv`, `library-phase` and `library-t00` (the charts), then `library.json` with `files`
    /// listing all of them; returns the paths.
    pub fn write(&mut self, dir: &Path) -> Result<Vec<PathBuf>> {
        use optics_core::plot::{LineChart, Series};
        let dir = out_dir(dir)?;
        let csv_path = dir.join("library.csv");
        optics_core::io::write_bytes(&csv_path, self.csv().as_bytes())?;
        let mut files = vec![csv_path];
        let mut phase_chart = LineChart::new(
            format!(
                "Pillar phase against width ({:.0} nm tall, n = {}, {:.0} nm lattice, {} orders, {})",
                self.height_m * 1e9,
                self.n_pillar,
                self.period_m * 1e9,
                self.harmonics,
                self.factorization.name()
            ),
            "pillar width (nm)",
            "phase against the empty cell (rad)",
        );
        let mut power_chart =
            LineChart::new("Zero-order transmission against width", "pillar width (nm)", "T00 (fraction of incident power)");
        for c in &self.library {
            let label = format!("{:.0} nm", c.wavelength * 1e9);
            phase_chart = phase_chart.with(Series::line(label.clone(), c.points.iter().map(|p| (p.width * 1e9, p.phase)).collect()));
            power_chart = power_chart.with(Series::line(label, c.points.iter().map(|p| (p.width * 1e9, p.t00_power)).collect()));
        }
        let design_phase0 =
            self.library.iter().find(|c| c.wavelength == self.set.wavelength_m).and_then(|c| c.points.first()).map_or(0.0, |p| p.phase);
        phase_chart = phase_chart.with(Series::points(
            format!("{}-level set at {:.0} nm", self.set.levels, self.set.wavelength_m * 1e9),
            self.set.pillars.iter().map(|s| (s.width_m * 1e9, s.target_rad + design_phase0)).collect(),
        ));
        files.extend(phase_chart.save(&dir.join("library-phase"))?);
        files.extend(power_chart.save(&dir.join("library-t00"))?);
        let path = dir.join("library.json");
        files.push(path.clone());
        self.files = files.clone();
        self.dir = Some(dir);
        write_json(&path, self)?;
        Ok(files)
    }

    /// The summary `metaii library` prints.
    pub fn text(&self) -> String {
        let cov: Vec<String> = self
            .phase_coverage_rad
            .iter()
            .zip(&self.wavelengths_m)
            .map(|(c, w)| format!("{:.0} nm: {:.3} rad ({:.2} x 2 pi)", w * 1e9, c, c / std::f64::consts::TAU))
            .collect();
        let mut s = format!("phase coverage {}\n", cov.join(", "));
        s += &format!(
            "{}-level set at {:.0} nm by the {} rule (rms phase error {:.3} rad, mean in-phase transmission {:.3}):\n",
            self.set.levels,
            self.set.wavelength_m * 1e9,
            self.set.rule.name(),
            self.set.rms_phase_error_rad,
            self.set.mean_in_phase
        );
        for c in &self.set.pillars {
            s += &format!(
                "  target {:.3} rad: width {:.1} nm, error {:+.3} rad, T00 {:.3}\n",
                c.target_rad,
                c.width_m * 1e9,
                c.phase_error_rad,
                c.t00_power
            );
        }
        let widths = self.curves.first().map_or(0, |c| c.width_m.len());
        let to = self.dir.as_ref().map_or(String::new(), |d| format!(" -> {}", d.display()));
        s + &format!("{} widths x {} wavelengths in {:.1} s{to}", widths, self.curves.len(), self.seconds)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> Request {
        Request { widths: 9, harmonics: 9, wavelengths: vec![547e-9, 630e-9], ..Request::default() }
    }

    /// The coarse library covers more than 1 rad at both wavelengths, starts at no delay, conserves energy,
    /// and its 8-level set has the empty cell as level 0; written, its files are under the folder and the CSV
    /// has one row per width and wavelength.
    #[test]
    fn the_library_covers_the_phase_and_writes_its_files() {
        // The in-phase rule's set carries at least as much of each level's phasor as the nearest phase's.
        let ip = run(&Request { rule: PillarRule::InPhase, ..small() }, &Context::sequential()).unwrap();
        let mut r = run(&small(), &Context::sequential()).unwrap();
        assert!(ip.set.mean_in_phase >= r.set.mean_in_phase && ip.set.mean_in_phase <= 1.0 + 1e-9, "{}", ip.set.mean_in_phase);
        assert!(ip.text().contains("by the in-phase rule") && r.text().contains("by the nearest-phase rule"), "{}", ip.text());
        assert_eq!(r.phase_coverage_rad.len(), 2);
        assert!(r.phase_coverage_rad.iter().all(|&c| c > 1.0), "{:?}", r.phase_coverage_rad);
        for c in &r.curves {
            assert!(c.phase_rad[0].abs() < 1e-12);
            assert!(c.r_total.iter().zip(&c.t_total).all(|(r, t)| (r + t - 1.0).abs() < 1e-9));
        }
        assert_eq!(r.set.pillars.len(), 8);
        assert!(r.set.pillars[0].width_m == 0.0 && r.set.wavelength_m == 547e-9);
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("lib");
        let files = r.write(&out).unwrap();
        assert!(files.iter().all(|f| f.starts_with(&out) && f.exists()), "{files:?}");
        assert_eq!(r.files, files);
        let csv = std::fs::read_to_string(out.join("library.csv")).unwrap();
        assert_eq!(csv.lines().count(), 1 + 2 * 9);
        let back = metalens_sim::library::import_csv(&csv, "library.csv").unwrap();
        assert_eq!(back.len(), 2);
        let saved: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("library.json")).unwrap()).unwrap();
        assert_eq!(saved, serde_json::to_value(&r).unwrap());
        assert!(r.text().contains("9 widths x 2 wavelengths"), "{}", r.text());
    }

    #[test]
    fn bad_input_is_refused_by_name() {
        let ctx = Context::sequential();
        let e = run(&Request { gap: 500e-9, ..small() }, &ctx).unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("--gap: expected less than the period"), "{e}");
        let e = run(&Request { levels: 1, ..small() }, &ctx).unwrap_err();
        assert!(e.is_input() && e.to_string() == "--widths/--levels: expected at least 2", "{e}");
        let e = run(&Request { n_substrate: 0.0.into(), ..small() }, &ctx).unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("--n-substrate"), "{e}");
        let e = Config { shape: Some("hexagon".into()), ..Config::default() }.request().unwrap_err();
        assert_eq!(e.to_string(), "shape: expected square or circle, got `hexagon`");
        let e = Config { rule: Some("nearest".into()), ..Config::default() }.request().unwrap_err();
        assert_eq!(e.to_string(), "rule: expected nearest-phase or in-phase, got `nearest`");
        let r = Config { rule: Some("in-phase".into()), ..Config::default() }.request().unwrap();
        assert_eq!(r.rule, PillarRule::InPhase);
        let e = Config { period: Some("4 furlongs".into()), ..Config::default() }.request().unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("--period:"), "{e}");
        let dir = tempfile::tempdir().unwrap();
        let cfg = dir.path().join("lib.toml");
        std::fs::write(&cfg, "perriod = \"416nm\"\n").unwrap();
        let e = Config::read(&cfg).unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("--config "), "{e}");
    }

    #[test]
    fn a_config_file_sets_the_request() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = dir.path().join("lib.toml");
        std::fs::write(&cfg, "period = \"416nm\"\nwidths = 5\nharmonics = 9\nwavelengths = [\"547nm\"]\nshape = \"circle\"\n").unwrap();
        let req = Config::read(&cfg).unwrap().request().unwrap();
        assert_eq!(req, Request { widths: 5, harmonics: 9, wavelengths: vec![547e-9], shape: PillarShape::Circle, ..Request::default() });
        assert_eq!(Config::default().request().unwrap(), Request::default());
    }

    /// The same report on one thread and on a two-thread pool; the JSON round trip keeps every value.
    #[test]
    fn sequential_and_parallel_agree_and_the_report_round_trips() {
        let req = Request { shape: PillarShape::Circle, ..small() };
        let a = run(&req, &Context::sequential()).unwrap();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        let b = pool.install(|| run(&req, &Context::new())).unwrap();
        assert_eq!(a.library, b.library);
        assert_eq!(a.curves, b.curves);
        let back: Report = serde_json::from_str(&serde_json::to_string(&a).unwrap()).unwrap();
        assert_eq!(serde_json::to_value(&back).unwrap(), serde_json::to_value(&a).unwrap());
        assert_eq!(serde_json::to_value(&a).unwrap()["shape"], "circle");
    }
}

//! `metaii study rcwa`: accuracy against truncation and solve time for both factorisation rules (Laurent's and
//! Li's), on the paper's cell at 547 nm with square and circular pillars, for docs/rcwa.md.
//!
//! Each case is solved at every truncation of [`HARMONICS`] (S4's NumG, cut back to whole `|G|` shells) under
//! both rules. The converged value is taken from Li's sequence, the faster-converging one: extrapolated
//! (`v = a + b N^-p` through the last three truncations, `metalens_sim::rcwa::extrapolate`) when monotone with
//! a fitted order `p >= 1`, otherwise the mean of the last three with their spread as the uncertainty.

use crate::context::Context;
use crate::error::{Result, bad_input};
use crate::output::{out_dir, write_json};
use crate::rcwa::{Factorization, PillarShape};
use metalens_sim::library::{LibrarySpec, wrap};
use metalens_sim::rcwa::{Incidence, Settings, Solution, Solver, extrapolate};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The truncations studied by default.
pub const HARMONICS: [usize; 11] = [9, 21, 37, 49, 69, 97, 145, 197, 253, 317, 401];

/// One pillar studied.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Case {
    /// Cross-section.
    pub shape: PillarShape,
    /// Side or diameter, m.
    pub width: f64,
}

/// What to study; `Default` is the command's study (200 and 380 nm squares and circles, [`HARMONICS`],
/// 547 nm).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Request {
    /// The pillars, each in the paper's cell.
    pub cases: Vec<Case>,
    /// Truncations, increasing (at least three).
    pub harmonics: Vec<usize>,
    /// Vacuum wavelength, m.
    pub wavelength: f64,
}

impl Default for Request {
    fn default() -> Self {
        let c = |shape, width| Case { shape, width };
        Request {
            cases: vec![
                c(PillarShape::Square, 200e-9),
                c(PillarShape::Square, 380e-9),
                c(PillarShape::Circle, 200e-9),
                c(PillarShape::Circle, 380e-9),
            ],
            harmonics: HARMONICS.to_vec(),
            wavelength: 547e-9,
        }
    }
}

/// One solve of the study.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// Cross-section.
    pub shape: PillarShape,
    /// Width, m.
    pub width_m: f64,
    /// Rule.
    pub factorization: Factorization,
    /// Orders retained.
    pub orders: usize,
    /// Phase against the empty cell (rad, wrapped).
    pub phase_rad: f64,
    /// Zero-order power.
    pub t00_power: f64,
    /// Best of two solve times, s.
    pub seconds: f64,
    /// `|phase - converged phase|` (wrapped), rad.
    pub phase_error_rad: f64,
    /// `|T00 - converged T00|`.
    pub t00_error: f64,
}

/// One rule's convergence on one case.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RuleSummary {
    /// Rule.
    pub factorization: Factorization,
    /// Its own sequence's extrapolated phase (rad), when the sequence allows one.
    pub extrapolated_phase_rad: Option<f64>,
    /// The fitted convergence order `p`.
    pub convergence_order: Option<f64>,
    /// The fewest orders from which every larger truncation stays within 0.01 rad of the converged phase.
    pub orders_to_0_01_rad: Option<usize>,
    /// The solve time there, s.
    pub seconds_to_0_01_rad: Option<f64>,
}

/// One case's converged values and both rules' convergence.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CaseSummary {
    /// Cross-section.
    pub shape: PillarShape,
    /// Width, m.
    pub width_m: f64,
    /// Wavelength, m.
    pub wavelength_m: f64,
    /// The converged phase (rad).
    pub converged_phase_rad: f64,
    /// Its uncertainty (rad).
    pub converged_phase_uncertainty_rad: f64,
    /// The converged zero-order power.
    pub converged_t00_power: f64,
    /// Its uncertainty.
    pub converged_t00_uncertainty: f64,
    /// How the converged phase was found (`li, extrapolated` or `li, mean of the last three`).
    pub converged_from: String,
    /// Laurent's rule, then Li's.
    pub rules: Vec<RuleSummary>,
}

/// One chart series: its label and points `[orders, seconds, phase error, T00 error]`.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct ChartSeries {
    /// `shape width, rule`.
    pub label: String,
    /// The points (errors floored at 1e-9 for the log axes).
    pub points: Vec<[f64; 4]>,
}

/// The study; serialises to the JSON of `metaii study rcwa --json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Report {
    /// Wavelength, m.
    pub wavelength_m: f64,
    /// The truncations asked.
    pub harmonics: Vec<usize>,
    /// Per case.
    pub cases: Vec<CaseSummary>,
    /// Every solve.
    pub rows: Vec<Row>,
    /// How to read the errors.
    pub reading: String,
    /// Wall-clock seconds.
    pub seconds: f64,
    /// Files written by [`Report::write`].
    pub files: Vec<PathBuf>,
    /// The charts' series.
    #[serde(skip)]
    pub series: Vec<ChartSeries>,
}

fn timed(f: impl Fn() -> std::result::Result<Solution, metalens_sim::Error>) -> Result<(Solution, f64)> {
    // Best of two: the machines are shared, the minimum is the least disturbed.
    let mut best = f64::INFINITY;
    let mut out = None;
    for _ in 0..2 {
        let t0 = Instant::now();
        let s = f().map_err(bad_input)?;
        best = best.min(t0.elapsed().as_secs_f64());
        out = Some(s);
    }
    Ok((out.expect("two runs"), best))
}

/// Run the study (solves on the caller's thread, one solver with sequential dense algebra, so the times are
/// one core's; progress per solve).
pub fn run(req: &Request, ctx: &Context) -> Result<Report> {
    let t_start = Instant::now();
    if req.harmonics.len() < 3 || req.harmonics.windows(2).any(|w| w[1] <= w[0]) || req.harmonics[0] == 0 {
        return Err(bad_input(format!("harmonics: expected at least three increasing truncations, got {:?}", req.harmonics)));
    }
    if req.cases.is_empty() {
        return Err(bad_input("cases: expected at least one pillar"));
    }
    let rules = [Factorization::Laurent, Factorization::Li];
    let solver = Solver::new();
    let inc = Incidence::normal_x(req.wavelength);
    let mut rows = Vec::new();
    let mut summaries = Vec::new();
    let mut series = Vec::new();
    ctx.progress.begin("study rcwa", (req.cases.len() * rules.len() * req.harmonics.len()) as u64);
    for case in &req.cases {
        let (shape, width) = (case.shape, case.width);
        let sp = LibrarySpec {
            circular: shape == PillarShape::Circle,
            widths: vec![width],
            wavelengths: vec![req.wavelength],
            ..LibrarySpec::paper()
        };
        // The empty cell is uniform: solved analytically, the same at every truncation.
        let empty = solver.solve(&sp.cell(None, req.wavelength).map_err(bad_input)?, &inc, &Settings::new(1)).map_err(bad_input)?.t00[0];
        let cell = sp.cell(Some(width), req.wavelength).map_err(bad_input)?;
        let mut per_rule = Vec::new();
        for &rule in &rules {
            let mut pts = Vec::new();
            for &h in &req.harmonics {
                let settings = Settings::new(h).with(rule.rule());
                let (s, secs) = timed(|| solver.solve(&cell, &inc, &settings))?;
                let phase = (s.t00[0] / empty).arg();
                pts.push((s.orders.len() as f64, secs, phase, s.t00_power));
                ctx.progress.advance(1);
            }
            per_rule.push((rule, pts));
        }
        let li = &per_rule[1].1;
        let unwrap_from = li.last().expect("points").2;
        let unwrapped = |p: f64| unwrap_from + wrap(p - unwrap_from);
        let converged = |vals: Vec<(f64, f64)>| -> (f64, f64, &'static str) {
            let tail: Vec<f64> = vals[vals.len() - 3..].iter().map(|p| p.1).collect();
            match extrapolate(&vals) {
                Some(x) if x.order >= 1.0 => (x.limit, (x.limit - tail[2]).abs(), "extrapolated"),
                _ => {
                    let mean = tail.iter().sum::<f64>() / 3.0;
                    (mean, tail.iter().map(|t| (t - mean).abs()).fold(0.0, f64::max), "mean of the last three")
                }
            }
        };
        let (phase_ref, phase_unc, phase_how) = converged(li.iter().map(|p| (p.0, unwrapped(p.2))).collect());
        let (t00_ref, t00_unc, _) = converged(li.iter().map(|p| (p.0, p.3)).collect());
        let mut case_rules = Vec::new();
        for (rule, pts) in &per_rule {
            let xs = extrapolate(&pts.iter().map(|p| (p.0, unwrapped(p.2))).collect::<Vec<_>>());
            let mut chart = ChartSeries { label: format!("{} {:.0} nm, {}", shape.name(), width * 1e9, rule.name()), points: Vec::new() };
            for &(n, secs, phase, t00) in pts {
                let (pe, te) = (wrap(phase - phase_ref).abs(), (t00 - t00_ref).abs());
                rows.push(Row {
                    shape,
                    width_m: width,
                    factorization: *rule,
                    orders: n as usize,
                    phase_rad: phase,
                    t00_power: t00,
                    seconds: secs,
                    phase_error_rad: pe,
                    t00_error: te,
                });
                chart.points.push([n, secs, pe.max(1e-9), te.max(1e-9)]);
            }
            let first = (0..pts.len())
                .find(|&i| pts[i..].iter().all(|p| wrap(p.2 - phase_ref).abs() < 0.01))
                .map(|i| (pts[i].0 as usize, pts[i].1));
            case_rules.push(RuleSummary {
                factorization: *rule,
                extrapolated_phase_rad: xs.map(|x| x.limit),
                convergence_order: xs.map(|x| x.order),
                orders_to_0_01_rad: first.map(|f| f.0),
                seconds_to_0_01_rad: first.map(|f| f.1),
            });
            series.push(chart);
        }
        summaries.push(CaseSummary {
            shape,
            width_m: width,
            wavelength_m: req.wavelength,
            converged_phase_rad: phase_ref,
            converged_phase_uncertainty_rad: phase_unc,
            converged_t00_power: t00_ref,
            converged_t00_uncertainty: t00_unc,
            converged_from: format!("li, {phase_how}"),
            rules: case_rules,
        });
    }
    ctx.progress.end();
    Ok(Report {
        wavelength_m: req.wavelength,
        harmonics: req.harmonics.clone(),
        cases: summaries,
        rows,
        reading: "errors against the converged value from Li's sequence: extrapolated (v = a + b N^-p, last three truncations) when monotone with p >= 1, else the mean of its last three".into(),
        seconds: t_start.elapsed().as_secs_f64(),
        files: Vec::new(),
        series,
    })
}

impl Report {
    /// Write the three charts (phase error against orders and against time, T00 error against orders) and
    /// `study-rcwa.json` with `files`; returns the paths.
    pub fn write(&mut self, dir: &Path) -> Result<Vec<PathBuf>> {
        use optics_core::plot::{LineChart, Series};
        let dir = out_dir(dir)?;
        let mut files = Vec::new();
        let charts = [
            ("rcwa-phase-vs-orders", "Phase error against retained orders (paper cell, 547 nm)", "retained orders", "phase error (rad)", 0),
            ("rcwa-phase-vs-time", "Phase error against solve time (paper cell, 547 nm)", "solve time (s)", "phase error (rad)", 1),
            ("rcwa-t00-vs-orders", "Zero-order transmission error against retained orders", "retained orders", "|T00 - converged T00|", 2),
        ];
        for (stem, title, xl, yl, kind) in charts {
            let mut c = LineChart::new(title, xl, yl).log(true, true);
            for s in &self.series {
                let p: Vec<(f64, f64)> = s
                    .points
                    .iter()
                    .map(|&[n, t, pe, te]| match kind {
                        0 => (n, pe),
                        1 => (t, pe),
                        _ => (n, te),
                    })
                    .collect();
                c = c.with(Series::line_points(s.label.clone(), p));
            }
            files.extend(c.save(&dir.join(stem))?);
        }
        let path = dir.join("study-rcwa.json");
        files.push(path.clone());
        self.files = files.clone();
        write_json(&path, self)?;
        Ok(files)
    }

    /// The summary `metaii study rcwa` prints (without the folder line).
    pub fn text(&self) -> String {
        let mut s = String::new();
        for c in &self.cases {
            s += &format!(
                "{} {:.0} nm: converged phase {:.4} +- {:.4} rad, T00 {:.4} ({})\n",
                c.shape.name(),
                c.width_m * 1e9,
                c.converged_phase_rad,
                c.converged_phase_uncertainty_rad,
                c.converged_t00_power,
                c.converged_from
            );
            for r in &c.rules {
                s += &format!(
                    "  {}: stays within 0.01 rad from {} orders ({} s per solve there)\n",
                    r.factorization.name(),
                    r.orders_to_0_01_rad.map_or("never in range".into(), |n| n.to_string()),
                    r.seconds_to_0_01_rad.map_or("-".into(), |s| format!("{s:.3}"))
                );
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A short study: Li's rule converges on a 200 nm circle where Laurent's lags (Li's error at the last
    /// truncation is the smaller), the rows cover every solve, and the report round-trips through JSON.
    #[test]
    fn li_converges_faster_than_laurent() {
        let req = Request {
            cases: vec![Case { shape: PillarShape::Circle, width: 200e-9 }],
            harmonics: vec![9, 21, 37, 49],
            ..Request::default()
        };
        let mut r = run(&req, &Context::sequential()).unwrap();
        assert_eq!(r.rows.len(), 8);
        assert_eq!(r.cases[0].rules[1].factorization, Factorization::Li);
        let last = |f: Factorization| r.rows.iter().rfind(|x| x.factorization == f).unwrap().phase_error_rad;
        assert!(
            last(Factorization::Li) < last(Factorization::Laurent),
            "Li {} Laurent {}",
            last(Factorization::Li),
            last(Factorization::Laurent)
        );
        assert!(r.cases[0].converged_phase_rad.is_finite() && r.cases[0].converged_t00_power > 0.3);
        let dir = tempfile::tempdir().unwrap();
        let files = r.write(dir.path()).unwrap();
        assert_eq!(files.len(), r.files.len());
        assert!(files.iter().all(|f| f.exists()));
        let back: Report = serde_json::from_str(&serde_json::to_string(&r).unwrap()).unwrap();
        assert_eq!(serde_json::to_value(&back).unwrap(), serde_json::to_value(&r).unwrap());
        assert!(r.text().starts_with("circle 200 nm: converged phase"), "{}", r.text());
    }

    #[test]
    fn too_few_truncations_are_refused() {
        let e = run(&Request { harmonics: vec![9, 21], ..Request::default() }, &Context::sequential()).unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("harmonics: expected at least three"), "{e}");
    }
}

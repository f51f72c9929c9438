//! The two shipped studies' analyses (specs in data/sweeps/, figures in docs/sweeps.md): the pillar phase
//! coverage over height x period, and the display's Monte Carlo tolerance.

use crate::error::{Error, Result, io};
use crate::spec::Value;
use crate::table::{Row, Table, collect};
use metalens_sim::library::{Curve, Eligible, Point, Rule, choose};
use ndarray::Array2;
use num_complex::Complex64;
use optics_core::plot::{Colormap, HeatmapGrid, LineChart, Origin, Series};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Phase levels of the set whose transmission the coverage study reports (the paper's 8).
pub const LEVELS: usize = 8;

/// The least zero-order power a pillar of the set may transmit (as `metaii library`).
pub const MIN_T00_POWER: f64 = 0.3;

fn column(t: &Table, name: &str) -> Result<usize> {
    t.columns.iter().position(|c| c == name).ok_or_else(|| Error::Input(format!("the sweep has no `{name}` axis")))
}

fn metric(t: &Table, name: &str) -> Result<usize> {
    t.metrics.iter().position(|c| c == name).ok_or_else(|| Error::Input(format!("the sweep has no `{name}` metric")))
}

fn num(v: &Value) -> f64 {
    match v {
        Value::Num(x) => *x,
        Value::Text(_) => f64::NAN,
    }
}

/// One (height, period, wavelength) of the coverage study.
#[derive(Clone, Debug, Serialize)]
pub struct Coverage {
    /// Pillar height.
    pub height_m: f64,
    /// Lattice period.
    pub period_m: f64,
    /// Wavelength.
    pub wavelength_m: f64,
    /// Largest minus smallest unwrapped phase over the widths, as a fraction of 2 pi.
    pub coverage_2pi: f64,
    /// Mean zero-order power of the 8-level set chosen as `metaii library` chooses it (`None` if a level has
    /// no pillar transmitting at least [`MIN_T00_POWER`]).
    pub set_mean_t00: Option<f64>,
    /// RMS phase error of the set (rad).
    pub set_rms_error_rad: Option<f64>,
}

/// The coverage study's result.
#[derive(Clone, Debug, Serialize)]
pub struct CoverageReport {
    /// Every (height, period, wavelength).
    pub cells: Vec<Coverage>,
    /// The (height, period) whose smallest coverage over the wavelengths is largest, and that coverage.
    pub best: Option<(f64, f64, f64)>,
    /// The (height, period) pairs reaching 2 pi at every wavelength, with their smallest set mean T00.
    pub full_coverage: Vec<(f64, f64, f64)>,
    /// Files written.
    pub files: Vec<PathBuf>,
}

/// Coverage and the 8-level set per (height, period, wavelength) from an `rcwa` sweep with `height`,
/// `period`, `fill` (or `width`) and `wavelength` axes and the `phase_rad`, `t00_power` metrics; heat maps of
/// both over height x period per wavelength into `fig_dir`.
pub fn phase_coverage(sweep: &Path, fig_dir: &Path) -> Result<CoverageReport> {
    let (_, t) = collect(sweep)?;
    let (ih, ip, il) = (column(&t, "height")?, column(&t, "period")?, column(&t, "wavelength")?);
    let iw = column(&t, "fill").or_else(|_| column(&t, "width"))?;
    let (mp, mt) = (metric(&t, "phase_rad")?, metric(&t, "t00_power")?);
    let key = |r: &Row| (num(&r.params[ih]).to_bits(), num(&r.params[ip]).to_bits(), num(&r.params[il]).to_bits());
    let mut groups: BTreeMap<(u64, u64, u64), Vec<&Row>> = BTreeMap::new();
    for r in t.rows.iter().filter(|r| r.error.is_none()) {
        groups.entry(key(r)).or_default().push(r);
    }
    let mut cells = Vec::new();
    for ((h, p, l), mut rows) in groups {
        rows.sort_by(|a, b| num(&a.params[iw]).total_cmp(&num(&b.params[iw])));
        let (h, p, l) = (f64::from_bits(h), f64::from_bits(p), f64::from_bits(l));
        let points: Vec<Point> = rows
            .iter()
            .filter_map(|r| {
                let (phase, power) = (r.metrics[mp]?, r.metrics[mt]?);
                let w = num(&r.params[iw]);
                let width = if t.columns[iw] == "fill" { w * p } else { w };
                // The nearest-phase `choose` reads the width, the phase and the power only.
                Some(Point {
                    width,
                    t00: Complex64::ZERO,
                    t_rel: Complex64::ZERO,
                    phase,
                    t00_power: power,
                    t_total: f64::NAN,
                    r_total: f64::NAN,
                })
            })
            .collect();
        let curve = Curve { wavelength: l, points };
        let set = choose(&curve, LEVELS, Eligible::power(MIN_T00_POWER), Rule::NearestPhase);
        let full = set.len() == LEVELS;
        cells.push(Coverage {
            height_m: h,
            period_m: p,
            wavelength_m: l,
            coverage_2pi: curve.phase_coverage() / std::f64::consts::TAU,
            set_mean_t00: full.then(|| set.iter().map(|c| c.t00_power).sum::<f64>() / LEVELS as f64),
            set_rms_error_rad: full.then(|| (set.iter().map(|c| c.error * c.error).sum::<f64>() / LEVELS as f64).sqrt()),
        });
    }
    let uniq = |f: &dyn Fn(&Coverage) -> f64| {
        let mut v: Vec<f64> = cells.iter().map(f).collect();
        v.sort_by(f64::total_cmp);
        v.dedup();
        v
    };
    let (hs, ps, ls) = (uniq(&|c| c.height_m), uniq(&|c| c.period_m), uniq(&|c| c.wavelength_m));
    if hs.len() < 2 || ps.len() < 2 {
        return Err(Error::Input("the coverage study needs at least two heights and two periods".into()));
    }
    let at = |h: f64, p: f64, l: f64| cells.iter().find(|c| c.height_m == h && c.period_m == p && c.wavelength_m == l);
    let mut best: Option<(f64, f64, f64)> = None;
    let mut full_coverage = Vec::new();
    for &h in &hs {
        for &p in &ps {
            let cs: Vec<&Coverage> = ls.iter().filter_map(|&l| at(h, p, l)).collect();
            // A pair missing a wavelength (its points refused) is not judged on the others.
            if cs.len() != ls.len() {
                continue;
            }
            let worst = cs.iter().map(|c| c.coverage_2pi).fold(f64::INFINITY, f64::min);
            if best.is_none_or(|b| worst > b.2) {
                best = Some((h, p, worst));
            }
            if worst >= 1.0 {
                let t = cs.iter().map(|c| c.set_mean_t00.unwrap_or(0.0)).fold(f64::INFINITY, f64::min);
                full_coverage.push((h, p, t));
            }
        }
    }
    std::fs::create_dir_all(fig_dir).map_err(|e| io(fig_dir, e))?;
    let step = |v: &[f64]| (v[v.len() - 1] - v[0]) / (v.len() - 1) as f64;
    let (dp, dh) = (step(&ps), step(&hs));
    let x_extent = ((ps[0] - dp / 2.0) * 1e9, (ps[ps.len() - 1] + dp / 2.0) * 1e9);
    let y_extent = ((hs[0] - dh / 2.0) * 1e9, (hs[hs.len() - 1] + dh / 2.0) * 1e9);
    let grid = |f: &dyn Fn(&Coverage) -> f64, l: f64| {
        Array2::from_shape_fn((hs.len(), ps.len()), |(i, j)| at(hs[i], ps[j], l).map_or(f64::NAN, f))
    };
    let mut files = Vec::new();
    for (stem, title, label, f, range) in [
        (
            "coverage",
            "Phase coverage of square pillars (fraction of 2 pi) over height x period",
            "phase coverage / 2 pi",
            &(|c: &Coverage| c.coverage_2pi) as &dyn Fn(&Coverage) -> f64,
            (0.0, 1.5),
        ),
        (
            "set-t00",
            "Mean T00 of the best 8-level pillar set over height x period (0: a level unreachable)",
            "mean zero-order power of the set",
            &(|c: &Coverage| c.set_mean_t00.unwrap_or(0.0)) as &dyn Fn(&Coverage) -> f64,
            (0.0, 1.0),
        ),
    ] {
        let g = HeatmapGrid {
            title: title.into(),
            panels: ls.iter().map(|&l| (format!("{:.0} nm", l * 1e9), grid(f, l))).collect(),
            columns: ls.len(),
            x_extent,
            y_extent,
            origin: Origin::Lower,
            x_label: "period (nm)".into(),
            y_label: "pillar height (nm)".into(),
            value_label: label.into(),
            colormap: Colormap::Viridis,
            value_range: range,
            size: (1500, 560),
        };
        files.extend(g.save(&fig_dir.join(stem))?);
    }
    let mut report = CoverageReport { cells, best, full_coverage, files };
    let json = fig_dir.join("coverage.json");
    report.files.push(json.clone());
    optics_core::io::write_bytes(&json, (serde_json::to_string_pretty(&report).expect("serialises") + "\n").as_bytes())?;
    Ok(report)
}

/// One metric of the tolerance study.
#[derive(Clone, Debug, Serialize)]
pub struct MetricSummary {
    /// The metric.
    pub metric: String,
    /// Samples with a value.
    pub samples: usize,
    /// Mean.
    pub mean: f64,
    /// Standard deviation.
    pub sd: f64,
    /// 5th and 95th percentiles.
    pub p05_p95: [f64; 2],
    /// Per error parameter: the standardised regression coefficient of the metric (its change in standard
    /// deviations per standard deviation of the error, all errors fitted together by least squares): errors
    /// that shift the metric.
    pub sensitivity: BTreeMap<String, f64>,
    /// R^2 of that fit.
    pub r2: f64,
    /// The same for the metric's distance from its median: errors that spread it both ways (a random per-lens
    /// focal error widens the focal length's distribution without moving its mean).
    pub spread_sensitivity: BTreeMap<String, f64>,
    /// R^2 of that fit.
    pub spread_r2: f64,
    /// The error with the largest |coefficient| in the better of the two fits, if that fit explains at least
    /// [`MIN_R2`] of the variance (else no error stands out from the sampling noise).
    pub dominant: Option<String>,
}

/// The least R^2 for the tolerance study to name a dominant error.
pub const MIN_R2: f64 = 0.2;

/// The tolerance study's result.
#[derive(Clone, Debug, Serialize)]
pub struct ToleranceReport {
    /// The errors drawn (the spec's random draws; `gap` enters as its deviation from its mean).
    pub errors: Vec<String>,
    /// Per metric.
    pub metrics: Vec<MetricSummary>,
    /// Files written.
    pub files: Vec<PathBuf>,
}

/// Least squares `y ~ b0 + X b` on standardised columns: the coefficients `b` and the fit's R^2 (Gaussian
/// elimination on the normal equations, which are tiny here).
fn standardised_regression(x: &[Vec<f64>], y: &[f64]) -> (Vec<f64>, f64) {
    let n = y.len() as f64;
    let z = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / n;
        let s = (v.iter().map(|a| (a - m) * (a - m)).sum::<f64>() / n).sqrt();
        v.iter().map(|a| if s > 0.0 { (a - m) / s } else { 0.0 }).collect::<Vec<f64>>()
    };
    let xs: Vec<Vec<f64>> = x.iter().map(|c| z(c)).collect();
    let yz = z(y);
    let k = xs.len();
    let mut a = vec![vec![0.0; k + 1]; k];
    for i in 0..k {
        for j in 0..k {
            a[i][j] = xs[i].iter().zip(&xs[j]).map(|(p, q)| p * q).sum();
        }
        a[i][k] = xs[i].iter().zip(&yz).map(|(p, q)| p * q).sum();
    }
    for c in 0..k {
        let piv = (c..k).max_by(|&p, &q| a[p][c].abs().total_cmp(&a[q][c].abs())).unwrap_or(c);
        a.swap(c, piv);
        if a[c][c].abs() < 1e-12 {
            continue;
        }
        let pivot = a[c].clone();
        for row in a.iter_mut().enumerate().filter(|(r, _)| *r != c).map(|(_, row)| row) {
            let f = row[c] / pivot[c];
            for (x, p) in row[c..].iter_mut().zip(&pivot[c..]) {
                *x -= f * p;
            }
        }
    }
    let b: Vec<f64> = (0..k).map(|i| if a[i][i].abs() < 1e-12 { 0.0 } else { a[i][k] / a[i][i] }).collect();
    // For standardised columns R^2 = sum_i b_i corr(x_i, y).
    let r2 = b.iter().zip(&xs).map(|(bi, xi)| bi * xi.iter().zip(&yz).map(|(p, q)| p * q).sum::<f64>() / n).sum();
    (b, r2)
}

/// Histograms of every metric and each error's standardised sensitivity, from a sweep whose `[random]` draws
/// are the errors (`seed` excepted: it picks the fabricated array, not an error size).
pub fn tolerance(sweep: &Path, fig_dir: &Path) -> Result<ToleranceReport> {
    let (m, t) = collect(sweep)?;
    let spec = &m.spec;
    let draws: Vec<String> = spec["random"]["draws"]
        .as_array()
        .ok_or_else(|| Error::Input("the tolerance study needs a [random] section".into()))?
        .iter()
        .filter_map(|d| d["name"].as_str().map(str::to_string))
        .filter(|n| n != "seed")
        .collect();
    let rows: Vec<&Row> = t.rows.iter().filter(|r| r.error.is_none()).collect();
    let mut x: Vec<Vec<f64>> = Vec::new();
    for d in &draws {
        let i = column(&t, d)?;
        let v: Vec<f64> = rows.iter().map(|r| num(&r.params[i])).collect();
        // The gap errs both ways; its harm depends on the size of the deviation.
        let v = if d == "gap" {
            let mean = v.iter().sum::<f64>() / v.len().max(1) as f64;
            v.iter().map(|g| (g - mean).abs()).collect()
        } else {
            v
        };
        x.push(v);
    }
    std::fs::create_dir_all(fig_dir).map_err(|e| io(fig_dir, e))?;
    let mut files = Vec::new();
    let mut metrics = Vec::new();
    for (j, name) in t.metrics.iter().enumerate() {
        let keep: Vec<usize> = (0..rows.len()).filter(|&i| rows[i].metrics[j].is_some_and(f64::is_finite)).collect();
        if keep.len() < 3 {
            continue;
        }
        let y: Vec<f64> = keep.iter().map(|&i| rows[i].metrics[j].unwrap_or(f64::NAN)).collect();
        let xs: Vec<Vec<f64>> = x.iter().map(|c| keep.iter().map(|&i| c[i]).collect()).collect();
        let n = y.len() as f64;
        let mean = y.iter().sum::<f64>() / n;
        let sd = (y.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n).sqrt();
        let mut sorted = y.clone();
        sorted.sort_by(f64::total_cmp);
        let q = |p: f64| sorted[((p * (sorted.len() - 1) as f64).round() as usize).min(sorted.len() - 1)];
        let (b, r2) = standardised_regression(&xs, &y);
        let median = sorted[sorted.len() / 2];
        let dev: Vec<f64> = y.iter().map(|v| (v - median).abs()).collect();
        let (bs, spread_r2) = standardised_regression(&xs, &dev);
        let sensitivity: BTreeMap<String, f64> = draws.iter().cloned().zip(b.iter().copied()).collect();
        let spread_sensitivity: BTreeMap<String, f64> = draws.iter().cloned().zip(bs.iter().copied()).collect();
        let best = if spread_r2 > r2 { (&spread_sensitivity, spread_r2) } else { (&sensitivity, r2) };
        let dominant =
            (best.1 >= MIN_R2).then(|| best.0.iter().max_by(|a, b| a.1.abs().total_cmp(&b.1.abs())).map(|(k, _)| k.clone())).flatten();
        // A histogram as a step line: 16 bins over the range.
        let (lo, hi) = (sorted[0], sorted[sorted.len() - 1]);
        let bins = 16;
        let width = if hi > lo { (hi - lo) / bins as f64 } else { 1.0 };
        let mut counts = vec![0usize; bins];
        for v in &y {
            counts[(((v - lo) / width) as usize).min(bins - 1)] += 1;
        }
        let (scale, unit) = if name.ends_with("_m") {
            (1e3, "mm")
        } else if name.ends_with("_rad") {
            (1e3, "mrad")
        } else {
            (1.0, "dimensionless")
        };
        let mut stairs = Vec::new();
        for (i, c) in counts.iter().enumerate() {
            let (a, b) = (lo + i as f64 * width, lo + (i + 1) as f64 * width);
            stairs.push((a * scale, *c as f64));
            stairs.push((b * scale, *c as f64));
        }
        let chart = LineChart::new(
            format!(
                "{name}: {} samples, mean {:.4}, sd {:.2e}; dominant: {}",
                y.len(),
                mean * scale,
                sd * scale,
                dominant.as_deref().unwrap_or("none")
            ),
            format!("{name} ({unit})"),
            "samples per bin",
        )
        .with(Series::line("histogram", stairs))
        .ranges(None, Some((0.0, 1.15 * counts.iter().copied().max().unwrap_or(1) as f64)));
        files.extend(chart.save(&fig_dir.join(format!("tolerance-{name}")))?);
        metrics.push(MetricSummary {
            metric: name.clone(),
            samples: y.len(),
            mean,
            sd,
            p05_p95: [q(0.05), q(0.95)],
            sensitivity,
            r2,
            spread_sensitivity,
            spread_r2,
            dominant,
        });
    }
    let mut report = ToleranceReport { errors: draws, metrics, files };
    let json = fig_dir.join("tolerance.json");
    report.files.push(json.clone());
    optics_core::io::write_bytes(&json, (serde_json::to_string_pretty(&report).expect("serialises") + "\n").as_bytes())?;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::standardised_regression;

    #[test]
    fn the_regression_recovers_known_standardised_coefficients() {
        // y = 3 a - b exactly, a and b uncorrelated with equal spread: coefficients 3/sqrt(10), -1/sqrt(10).
        let a: Vec<f64> = (0..40).map(|i| (i % 2) as f64).collect();
        let b: Vec<f64> = (0..40).map(|i| ((i / 2) % 2) as f64).collect();
        let y: Vec<f64> = a.iter().zip(&b).map(|(p, q)| 3.0 * p - q).collect();
        let (c, r2) = standardised_regression(&[a, b], &y);
        assert!((c[0] - 3.0 / 10f64.sqrt()).abs() < 1e-12 && (c[1] + 1.0 / 10f64.sqrt()).abs() < 1e-12, "{c:?}");
        assert!((r2 - 1.0).abs() < 1e-12, "an exact fit explains everything: {r2}");
    }
}

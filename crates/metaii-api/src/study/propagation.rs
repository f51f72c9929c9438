//! `metaii study propagation`: every propagation method on the paper's lens (square 460 um aperture,
//! f = 5.8 mm at 547 nm), its x-cut error against the direct Rayleigh-Sommerfeld sum and its time, at seven
//! distances and four samplings (the planner's pitch, half of it, 1.6 times it, the 416 nm lattice), with
//! each method's own validity verdict; the charts in docs/propagation/.

use crate::context::Context;
use crate::error::{Result, bad_input};
use crate::output::write_json;
use metalens_sim::design::LensDesign;
use metalens_sim::propagation::planner::{self, Request as PlanRequest};
use metalens_sim::propagation::{
    AngularSpectrum, AngularSpectrumPlane, BandLimitedAngularSpectrum, FresnelImpulse, FresnelTransfer, Plans, Propagator,
    RayleighSommerfeld, relative_l2,
};
use num_complex::Complex64;
use optics_core::Field;
use optics_core::plot::{LineChart, Series};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The paper's design wavelength (547 nm).
pub const LAMBDA: f64 = ii_render::system::paper::DESIGN_WAVELENGTH;
/// The paper's focal length (5.8 mm).
pub const F: f64 = ii_render::system::paper::FOCAL_LENGTH;
/// The paper's square aperture width (460 um).
pub const APERTURE: f64 = ii_render::system::paper::LENS_PITCH;
/// Half width of the x cut compared, metres (the focal spot is about 6.6 um wide).
pub const HALF: f64 = 25e-6;
/// The distances of the study, metres.
pub const DISTANCES: [f64; 7] = [0.2e-3, 0.5e-3, 1e-3, 2e-3, F, 10e-3, 20e-3];

/// The paper's ideal lens ([`LensDesign::paper`]).
pub fn paper_lens() -> LensDesign {
    LensDesign::paper()
}

/// The largest direction sine the paper's lens sends light in: its corner ray, `rho / sqrt(rho^2 + f^2)`
/// with `rho` the half diagonal ([`LensDesign::na`]).
pub fn lens_na() -> f64 {
    paper_lens().na(LAMBDA)
}

/// The paper's ideal lens on a grid of pitch `dx` covering the aperture (an even number of samples, two more
/// than the aperture needs): [`LensDesign::field`], whose samples are weighted by the fraction of their cell
/// inside the aperture, so every sampling represents the same aperture (area and centroid exact), and
/// differences between samplings are propagation errors, not a moved edge.
pub fn lens(dx: f64) -> Result<Field> {
    let n = (APERTURE / dx).ceil() as usize + 2;
    let n = n + n % 2;
    paper_lens().field(LAMBDA, n, dx, None).map_err(bad_input)
}

/// The distances to study (`Default`: [`DISTANCES`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Request {
    /// Propagation distances, metres (> 0).
    pub distances: Vec<f64>,
}

impl Default for Request {
    fn default() -> Self {
        Request { distances: DISTANCES.to_vec() }
    }
}

/// One method at one sampling and distance.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// Method name (`angular-spectrum`, ..., `asm-line-cut`, `rayleigh-sommerfeld`, `reference-floor`).
    pub method: String,
    /// The sampling (`planner`, `planner / 2`, `planner x 1.6`, `lattice 416 nm`, or the reference's).
    pub sampling: String,
    /// Distance.
    pub z_m: f64,
    /// Input pitch.
    pub pitch_m: f64,
    /// Input samples per side.
    pub n: usize,
    /// Relative L2 error of the x cut against the Rayleigh-Sommerfeld sum.
    pub rel_error: f64,
    /// Seconds per propagation.
    pub seconds: f64,
    /// The method's own verdict (and not under-sampled).
    pub valid: bool,
    /// The verdict's reason.
    pub reason: String,
}

/// The planner's plan at one distance.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanRow {
    /// Distance.
    pub z_m: f64,
    /// `AngularSpectrum` or `FresnelImpulse`.
    pub method: String,
    /// Input pitch.
    pub pitch_m: f64,
    /// Samples across the aperture.
    pub n: usize,
    /// Zero-padding factor.
    pub pad: usize,
    /// The planner's reasons.
    pub explanation: Vec<String>,
    /// The planner's warnings.
    pub warnings: Vec<String>,
}

/// The study's result; serialises to the JSON `metaii study propagation --json` prints.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Report {
    /// Every row.
    pub rows: Vec<Row>,
    /// The plan at each distance.
    pub plans: Vec<PlanRow>,
    /// Files written by [`Report::write`].
    pub files: Vec<PathBuf>,
    /// Seconds of the whole study.
    pub seconds: f64,
    /// The planner's pitch at the focus.
    pub planner_pitch_m: f64,
    /// The folder written to.
    #[serde(skip)]
    pub out: PathBuf,
}

fn plan(z: f64) -> Result<planner::Plan> {
    planner::plan(&PlanRequest { wavelength: LAMBDA, aperture: APERTURE, na: lens_na(), z, output_half_width: HALF, pitch: None })
        .map_err(|r| crate::error::failed(r.0))
}

/// Run the study (see the module docs); writes no file.
pub fn run(req: &Request, ctx: &Context) -> Result<Report> {
    let t_all = Instant::now();
    if let Some(z) = req.distances.iter().find(|z| !(z.is_finite() && **z > 0.0)) {
        return Err(bad_input(format!("distances: expected distances > 0 m, got {z:e}")));
    }
    let plans_fft = Plans::new(ctx.parallelism);
    let par = ctx.parallelism;
    let p0 = plan(F)?.pitch;
    let samplings = ["planner", "planner / 2", "planner x 1.6", "lattice 416 nm"];
    // The reference: point sources every 0.5 um (valid: 1/dx - B >= 1/lambda for B = na / lambda).
    let reference = lens(0.5e-6)?;
    let reference_fine = lens(0.35e-6)?;
    let ref_valid = RayleighSommerfeld.validity(&reference, F, &plans_fft);
    let mut rows = Vec::new();
    let mut plans = Vec::new();
    ctx.progress.begin("study propagation", (req.distances.len() * samplings.len()) as u64);
    let fine: Vec<f64> = (0..=200).map(|i| -HALF + 2.0 * HALF * i as f64 / 200.0).collect();
    for &z in &req.distances {
        let plan = plan(z)?;
        plans.push(PlanRow {
            z_m: z,
            method: format!("{:?}", plan.method),
            pitch_m: plan.pitch,
            n: plan.n,
            pad: plan.pad,
            explanation: plan.explanation.clone(),
            warnings: plan.warnings.clone(),
        });
        // The planner's pitch for this z, finer, coarser than Nyquist (the failure region), and the lattice.
        let pz = plan.pitch;
        let pitches = [pz, pz / 2.0, 1.6 * pz, 416e-9];
        let nyquist = pz * planner::OVERSAMPLING / 2.0;
        // Reference values at every output point any method needs at this z, in one parallel sum.
        let mut jobs: Vec<(usize, Field, Vec<f64>)> = Vec::new();
        for (pi, &dx) in pitches.iter().enumerate() {
            let f = lens(dx)?;
            let xs: Vec<f64> = f.grid.xs().into_iter().filter(|x| x.abs() <= HALF).collect();
            jobs.push((pi, f, xs));
        }
        let mut all_x: Vec<f64> = fine.clone();
        for (_, _, xs) in &jobs {
            all_x.extend(xs);
        }
        let t_ref = Instant::now();
        let ref_vals = RayleighSommerfeld.line_x(&reference, z, 0.0, &all_x, par).map_err(bad_input)?;
        let ref_per_point = t_ref.elapsed().as_secs_f64() / all_x.len() as f64;
        let lookup =
            |xs: &[f64]| -> Vec<Complex64> { xs.iter().map(|x| ref_vals[all_x.iter().position(|v| v == x).unwrap_or(0)]).collect() };
        // The reference's own error, from the hard aperture edge and the 0.5 um quadrature: the same sum with
        // 0.35 um samples, compared on the fine cut.
        let finer = RayleighSommerfeld.line_x(&reference_fine, z, 0.0, &fine, par).map_err(bad_input)?;
        rows.push(Row {
            method: "reference-floor".into(),
            sampling: "reference 0.35 um".into(),
            z_m: z,
            pitch_m: 0.35e-6,
            n: reference_fine.grid.nx,
            rel_error: relative_l2(&lookup(&fine), &finer),
            seconds: 0.0,
            valid: true,
            reason: "Rayleigh-Sommerfeld at 0.5 um against 0.35 um samples: errors below this are not resolved".into(),
        });
        rows.push(Row {
            method: "rayleigh-sommerfeld".into(),
            sampling: "reference 0.5 um".into(),
            z_m: z,
            pitch_m: 0.5e-6,
            n: reference.grid.nx,
            rel_error: 0.0,
            seconds: ref_per_point * fine.len() as f64,
            valid: ref_valid.valid,
            reason: format!("the reference (timed for the 201-point cut); {}", ref_valid.reason),
        });
        for (pi, f, xs) in &jobs {
            let dx = pitches[*pi];
            let want = lookup(xs);
            let centre = f.grid.ny / 2;
            let under = dx > nyquist * (1.0 + 1e-12);
            let methods: Vec<Box<dyn Propagator>> = vec![
                Box::new(AngularSpectrum::new(plan.pad)),
                Box::new(BandLimitedAngularSpectrum::new(plan.pad)),
                Box::new(FresnelTransfer::new(2)),
                Box::new(FresnelImpulse::new(2)),
            ];
            for m in methods {
                let t = Instant::now();
                let out = m.propagate(f, z, &plans_fft).map_err(bad_input)?;
                let secs = t.elapsed().as_secs_f64();
                let cut: Vec<Complex64> =
                    f.grid.xs().iter().enumerate().filter(|(_, x)| x.abs() <= HALF).map(|(i, _)| out.data[[centre, i]]).collect();
                let v = m.validity(f, z, &plans_fft);
                let (valid, reason) = if under {
                    (false, format!("under-sampled: pitch {dx:.3e} m > 1/(2B) = {nyquist:.3e} m (planner); {}", v.reason))
                } else {
                    (v.valid, v.reason)
                };
                rows.push(Row {
                    method: m.name().into(),
                    sampling: samplings[*pi].into(),
                    z_m: z,
                    pitch_m: dx,
                    n: f.grid.nx,
                    rel_error: relative_l2(&cut, &want),
                    seconds: secs,
                    valid,
                    reason,
                });
            }
            // The spectrum line cut: any output pitch (here 0.25 um), no inverse FFT.
            let t = Instant::now();
            let plane = AngularSpectrumPlane::new(f, plan.pad, false, &plans_fft).map_err(bad_input)?;
            let cut = plane.line_x(z, 0.0, &fine).map_err(bad_input)?;
            let secs = t.elapsed().as_secs_f64();
            let v = AngularSpectrum::new(plan.pad).validity(f, z, &plans_fft);
            rows.push(Row {
                method: "asm-line-cut".into(),
                sampling: samplings[*pi].into(),
                z_m: z,
                pitch_m: dx,
                n: f.grid.nx,
                rel_error: relative_l2(&cut, &lookup(&fine)),
                seconds: secs,
                valid: v.valid && !under,
                reason: if under { format!("under-sampled phase; {}", v.reason) } else { v.reason },
            });
            ctx.progress.advance(1);
        }
    }
    ctx.progress.end();
    Ok(Report { rows, plans, files: Vec::new(), seconds: t_all.elapsed().as_secs_f64(), planner_pitch_m: p0, out: PathBuf::new() })
}

/// The rows and plans, as `propagation.json` holds them.
#[derive(Serialize)]
struct Table<'a> {
    rows: &'a [Row],
    plans: &'a [PlanRow],
}

impl Report {
    /// Write `propagation.json` (rows and plans), `propagation.csv` and the two charts (error against time at
    /// the focus, error against distance at the planner's pitch) into `dir`; the paths go into `files`.
    pub fn write(&mut self, dir: &Path) -> Result<Vec<PathBuf>> {
        let mut files = Vec::new();
        let jpath = dir.join("propagation.json");
        write_json(&jpath, &Table { rows: &self.rows, plans: &self.plans })?;
        files.push(jpath);
        let mut csv = String::from("method,sampling,z_m,pitch_m,n,rel_error,seconds,valid\n");
        for r in &self.rows {
            csv +=
                &format!("{},{},{:e},{:e},{},{:e},{:e},{}\n", r.method, r.sampling, r.z_m, r.pitch_m, r.n, r.rel_error, r.seconds, r.valid);
        }
        let cpath = dir.join("propagation.csv");
        optics_core::io::write_bytes(&cpath, csv.as_bytes())?;
        files.push(cpath);
        files.extend(charts(&self.rows, dir, self.planner_pitch_m)?);
        self.files = files.clone();
        self.out = dir.to_path_buf();
        Ok(files)
    }

    /// The table `metaii study propagation` prints.
    pub fn text(&self) -> String {
        self.text_explained(false)
    }

    /// The table, preceded by the planner's reasoning at each distance when `explain`.
    pub fn text_explained(&self, explain: bool) -> String {
        let mut t = String::new();
        if explain {
            for p in &self.plans {
                t += &format!("plan for z = {:.2} mm:\n", p.z_m * 1e3);
                for line in &p.explanation {
                    t += &format!("  {line}\n");
                }
            }
        }
        for r in &self.rows {
            t += &format!(
                "{:<20} {:<18} z {:>6.2} mm  pitch {:>6.3} um  n {:>5}  error {:>9.2e}  {:>8.4} s  {}\n",
                r.method,
                r.sampling,
                r.z_m * 1e3,
                r.pitch_m * 1e6,
                r.n,
                r.rel_error,
                r.seconds,
                if r.valid { "valid" } else { "INVALID" }
            );
        }
        t + &format!("wrote {} files to {}\n", self.files.len(), self.out.display())
    }
}

fn charts(rows: &[Row], dir: &Path, p0: f64) -> Result<Vec<PathBuf>> {
    let methods = ["angular-spectrum", "band-limited-asm", "fresnel-transfer", "fresnel-impulse", "asm-line-cut"];
    let floor_at_f = rows.iter().find(|r| r.method == "reference-floor" && (r.z_m - F).abs() < 1e-12).map_or(0.0, |r| r.rel_error);
    // Error against time at the focal plane, one point per method and sampling; the Pareto front dashed.
    let at_f: Vec<&Row> = rows.iter().filter(|r| (r.z_m - F).abs() < 1e-12 && methods.contains(&r.method.as_str())).collect();
    let floor = 1e-16;
    let mut chart = LineChart::new(
        "Propagation at the focal plane (z = 5.8 mm): x-cut error against time",
        "time per propagation (s)",
        "relative L2 error against Rayleigh-Sommerfeld",
    )
    .log(true, true);
    for m in methods {
        let pts: Vec<(f64, f64)> = at_f.iter().filter(|r| r.method == m).map(|r| (r.seconds.max(1e-6), r.rel_error.max(floor))).collect();
        chart = chart.with(Series::points(m, pts));
    }
    let mut sorted: Vec<(f64, f64)> = at_f.iter().map(|r| (r.seconds.max(1e-6), r.rel_error.max(floor))).collect();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut front = Vec::new();
    let mut best = f64::INFINITY;
    for p in sorted {
        if p.1 < best {
            best = p.1;
            front.push(p);
        }
    }
    let (t_lo, t_hi) = at_f.iter().fold((f64::INFINITY, 0.0f64), |(a, b), r| (a.min(r.seconds.max(1e-6)), b.max(r.seconds)));
    chart = chart.with(Series::dashed("Pareto front", front).color(optics_core::plot::PALETTE[6]));
    chart = chart.with(
        Series::dashed("reference floor", vec![(t_lo, floor_at_f.max(floor)), (t_hi, floor_at_f.max(floor))])
            .color(optics_core::plot::PALETTE[7]),
    );
    let mut files = chart.save(&dir.join("error-vs-time"))?;
    // Error against z per method at the planner's pitch.
    let mut chart = LineChart::new(
        format!("Error against distance at the planner's pitch for each z ({:.2} um at the focus)", p0 * 1e6),
        "z (mm)",
        "relative L2 error against Rayleigh-Sommerfeld",
    )
    .log(true, true);
    for m in methods {
        let pts: Vec<(f64, f64)> =
            rows.iter().filter(|r| r.method == m && r.sampling == "planner").map(|r| (r.z_m * 1e3, r.rel_error.max(floor))).collect();
        chart = chart.with(Series::line_points(m, pts));
    }
    let fl: Vec<(f64, f64)> =
        rows.iter().filter(|r| r.method == "reference-floor").map(|r| (r.z_m * 1e3, r.rel_error.max(floor))).collect();
    chart = chart.with(Series::dashed("reference floor", fl));
    files.extend(chart.save(&dir.join("error-vs-z"))?);
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// [`lens`] is the study's old closed form (the unwrapped hyperbolic phase with the same edge weights).
    #[test]
    fn the_lens_design_field_is_the_closed_form_hyperbolic_lens() {
        let dx = 4e-6;
        let f = lens(dx).unwrap();
        assert_eq!(f.grid.nx, 118);
        let k = 2.0 * std::f64::consts::PI / LAMBDA;
        let cover = |x: f64| ((APERTURE / 2.0 - x.abs()) / dx + 0.5).clamp(0.0, 1.0);
        let (xs, ys) = (f.grid.xs(), f.grid.ys());
        for (r, &y) in ys.iter().enumerate() {
            for (c, &x) in xs.iter().enumerate() {
                let want = Complex64::from_polar(cover(x) * cover(y), -k * ((x * x + y * y + F * F).sqrt() - F));
                assert!((f.data[[r, c]] - want).norm() < 1e-12, "({x}, {y})");
            }
        }
        let rho = APERTURE / 2.0 * 2f64.sqrt();
        assert!((lens_na() - rho / (rho * rho + F * F).sqrt()).abs() < 1e-15);
    }

    #[test]
    fn at_the_focus_the_planner_sampling_is_accurate_and_the_coarse_one_is_flagged() {
        let ctx = Context::new();
        let r = run(&Request { distances: vec![F] }, &ctx).unwrap();
        let get = |m: &str, s: &str| r.rows.iter().find(|x| x.method == m && x.sampling == s).unwrap();
        let fast = get("asm-line-cut", "planner");
        assert!(fast.valid && fast.rel_error < 1e-2, "{fast:?}");
        assert!(get("band-limited-asm", "lattice 416 nm").rel_error < 1e-2);
        assert!(!get("angular-spectrum", "planner x 1.6").valid, "under-sampled is invalid");
        assert!(get("reference-floor", "reference 0.35 um").rel_error < 1e-4);
        let back: Report = serde_json::from_str(&serde_json::to_string(&r).unwrap()).unwrap();
        assert_eq!(serde_json::to_value(&back).unwrap(), serde_json::to_value(&r).unwrap());
    }

    #[test]
    fn bad_distances_are_refused_as_input() {
        let e = run(&Request { distances: vec![0.0] }, &Context::sequential()).unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("distances:"), "{e}");
    }
}

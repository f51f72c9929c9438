//! `metaii study ...`: accuracy-against-time studies that write tables and charts into docs/.

use crate::inputs::{out_dir, print_json, write_json};
use anyhow::Result;
use indicatif::{ProgressBar, ProgressStyle};
use metalens_sim::propagation::planner::{self, Request};
use metalens_sim::propagation::{
    AngularSpectrum, AngularSpectrumPlane, BandLimitedAngularSpectrum, FresnelImpulse, FresnelTransfer, Propagator, RayleighSommerfeld,
    relative_l2,
};
use num_complex::Complex64;
use optics_core::plot::{LineChart, Series};
use optics_core::{Field, Grid};
use serde_json::{Value, json};
use std::path::PathBuf;
use std::time::Instant;

/// What to study.
#[derive(clap::Subcommand, Debug)]
pub enum What {
    /// Propagation methods on the paper's lens: error of the x cut against Rayleigh-Sommerfeld, and time.
    Propagation(PropArgs),
    /// EIA rendering of continuous-depth (RGB-D) scenes: PSNR against the ray-traced reference, and frame
    /// time, for 1-64 layers by the look-up table and the viewpoint method, and for ray tracing itself.
    Render(RenderArgs),
    /// Retinal images: error against a converged ray-sampled eye and time, for the fast method and the
    /// reference at several ray counts, and the fast method's failure regions (view angle, pupil clipping).
    View(crate::view_study::StudyArgs),
    /// RCWA on the paper's cell: phase and T00 error against retained orders and solve time for Laurent's
    /// and Li's rules, against the converged value extrapolated from Li's sequence.
    Rcwa(crate::rcwa_study::StudyArgs),
}

/// Arguments of `metaii study render`.
#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    /// Output directory (the committed charts live in docs/render/).
    #[arg(long, default_value = "out/study-render")]
    pub out: PathBuf,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `metaii study propagation`.
#[derive(clap::Args, Debug)]
pub struct PropArgs {
    /// Output directory (the committed charts live in docs/propagation/).
    #[arg(long, default_value = "out/study-propagation")]
    pub out: PathBuf,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Print the planner's reasoning for each distance (always in the JSON as `plans`).
    #[arg(long)]
    pub explain: bool,
}

/// Run a study.
pub fn run(w: What) -> Result<()> {
    match w {
        What::Propagation(a) => propagation(a),
        What::Render(a) => render(a),
        What::View(a) => crate::view_study::study(a),
        What::Rcwa(a) => crate::rcwa_study::study(a),
    }
}

pub(crate) const LAMBDA: f64 = 547e-9;
pub(crate) const F: f64 = 5.8e-3;
pub(crate) const APERTURE: f64 = 460e-6;
/// Half width of the x cut compared, metres (the focal spot is about 6.6 um wide).
pub(crate) const HALF: f64 = 25e-6;

/// The largest direction sine the paper's lens sends light in: its corner ray, `rho / sqrt(rho^2 + f^2)`.
pub(crate) fn lens_na() -> f64 {
    let rho = APERTURE / 2.0 * 2f64.sqrt();
    rho / (rho * rho + F * F).sqrt()
}

/// The paper's ideal lens: square 460 um aperture, hyperbolic phase for f = 5.8 mm at 547 nm, on a grid of
/// pitch `dx` covering the aperture. Each sample is weighted by the fraction of its cell inside the aperture,
/// so every sampling represents the same aperture (area and centroid exact), and differences between
/// samplings are propagation errors, not a moved edge.
pub(crate) fn lens(dx: f64) -> Result<Field> {
    let n = (APERTURE / dx).ceil() as usize + 2;
    let n = n + n % 2;
    let k = 2.0 * std::f64::consts::PI / LAMBDA;
    let grid = Grid::square(n, dx)?;
    let cover = |x: f64| ((APERTURE / 2.0 - x.abs()) / dx + 0.5).clamp(0.0, 1.0);
    Ok(Field::from_fn(grid, LAMBDA, |x, y| Complex64::from_polar(cover(x) * cover(y), -k * ((x * x + y * y + F * F).sqrt() - F)))?)
}

struct Row {
    method: &'static str,
    sampling: &'static str,
    z: f64,
    pitch: f64,
    n: usize,
    err: f64,
    secs: f64,
    valid: bool,
    reason: String,
}

fn propagation(a: PropArgs) -> Result<()> {
    let t_all = Instant::now();
    let dir = out_dir(&a.out)?;
    let na = lens_na();
    let zs = [0.2e-3, 0.5e-3, 1e-3, 2e-3, F, 10e-3, 20e-3];
    let p0 = planner::plan(&Request { wavelength: LAMBDA, aperture: APERTURE, na, z: F, output_half_width: HALF, pitch: None })
        .map_err(|r| anyhow::anyhow!(r.0))?
        .pitch;
    let samplings = ["planner", "planner / 2", "planner x 1.6", "lattice 416 nm"];
    // The reference: point sources every 0.5 um (valid: 1/dx - B >= 1/lambda for B = na / lambda).
    let reference = lens(0.5e-6)?;
    let reference_fine = lens(0.35e-6)?;
    let ref_valid = RayleighSommerfeld.validity(&reference, F);
    let mut rows = Vec::new();
    let mut plans = Vec::new();
    let total = (zs.len() * samplings.len()) as u64;
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template("study propagation {bar:30} {pos}/{len} {elapsed}").unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let fine: Vec<f64> = (0..=200).map(|i| -HALF + 2.0 * HALF * i as f64 / 200.0).collect();
    for &z in &zs {
        let plan = planner::plan(&Request { wavelength: LAMBDA, aperture: APERTURE, na, z, output_half_width: HALF, pitch: None })
            .map_err(|r| anyhow::anyhow!(r.0))?;
        plans.push(json!({
            "z_m": z, "method": format!("{:?}", plan.method), "pitch_m": plan.pitch, "n": plan.n, "pad": plan.pad,
            "explanation": plan.explanation, "warnings": plan.warnings,
        }));
        if a.explain && !a.json {
            println!("plan for z = {:.2} mm:", z * 1e3);
            for line in &plan.explanation {
                println!("  {line}");
            }
        }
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
        let ref_vals = RayleighSommerfeld.line_x(&reference, z, 0.0, &all_x)?;
        let ref_per_point = t_ref.elapsed().as_secs_f64() / all_x.len() as f64;
        let lookup =
            |xs: &[f64]| -> Vec<Complex64> { xs.iter().map(|x| ref_vals[all_x.iter().position(|v| v == x).unwrap_or(0)]).collect() };
        // The reference's own error, from the hard aperture edge and the 0.5 um quadrature: the same sum with
        // 0.35 um samples, compared on the fine cut.
        let finer = RayleighSommerfeld.line_x(&reference_fine, z, 0.0, &fine)?;
        rows.push(Row {
            method: "reference-floor",
            sampling: "reference 0.35 um",
            z,
            pitch: 0.35e-6,
            n: reference_fine.grid.nx,
            err: relative_l2(&lookup(&fine), &finer),
            secs: 0.0,
            valid: true,
            reason: "Rayleigh-Sommerfeld at 0.5 um against 0.35 um samples: errors below this are not resolved".into(),
        });
        rows.push(Row {
            method: "rayleigh-sommerfeld",
            sampling: "reference 0.5 um",
            z,
            pitch: 0.5e-6,
            n: reference.grid.nx,
            err: 0.0,
            secs: ref_per_point * fine.len() as f64,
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
                let out = m.propagate(f, z)?;
                let secs = t.elapsed().as_secs_f64();
                let cut: Vec<Complex64> =
                    f.grid.xs().iter().enumerate().filter(|(_, x)| x.abs() <= HALF).map(|(i, _)| out.data[[centre, i]]).collect();
                let v = m.validity(f, z);
                let (valid, reason) = if under {
                    (false, format!("under-sampled: pitch {dx:.3e} m > 1/(2B) = {nyquist:.3e} m (planner); {}", v.reason))
                } else {
                    (v.valid, v.reason)
                };
                rows.push(Row {
                    method: m.name(),
                    sampling: samplings[*pi],
                    z,
                    pitch: dx,
                    n: f.grid.nx,
                    err: relative_l2(&cut, &want),
                    secs,
                    valid,
                    reason,
                });
            }
            // The spectrum line cut: any output pitch (here 0.25 um), no inverse FFT.
            let t = Instant::now();
            let plane = AngularSpectrumPlane::new(f, plan.pad, false)?;
            let cut = plane.line_x(z, 0.0, &fine)?;
            let secs = t.elapsed().as_secs_f64();
            let v = AngularSpectrum::new(plan.pad).validity(f, z);
            rows.push(Row {
                method: "asm-line-cut",
                sampling: samplings[*pi],
                z,
                pitch: dx,
                n: f.grid.nx,
                err: relative_l2(&cut, &lookup(&fine)),
                secs,
                valid: v.valid && !under,
                reason: if under { format!("under-sampled phase; {}", v.reason) } else { v.reason },
            });
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    let json_rows: Vec<Value> = rows
        .iter()
        .map(|r| {
            json!({"method": r.method, "sampling": r.sampling, "z_m": r.z, "pitch_m": r.pitch, "n": r.n, "rel_error": r.err,
                   "seconds": r.secs, "valid": r.valid, "reason": r.reason})
        })
        .collect();
    let mut files = Vec::new();
    let jpath = dir.join("propagation.json");
    write_json(&jpath, &json!({ "rows": json_rows, "plans": plans }))?;
    files.push(jpath);
    let mut csv = String::from("method,sampling,z_m,pitch_m,n,rel_error,seconds,valid\n");
    for r in &rows {
        csv += &format!("{},{},{:e},{:e},{},{:e},{:e},{}\n", r.method, r.sampling, r.z, r.pitch, r.n, r.err, r.secs, r.valid);
    }
    let cpath = dir.join("propagation.csv");
    optics_core::io::write_bytes(&cpath, csv.as_bytes())?;
    files.push(cpath);
    files.extend(charts(&rows, &dir, p0)?);
    let out = json!({ "rows": json_rows, "plans": plans, "files": files, "seconds": t_all.elapsed().as_secs_f64(), "planner_pitch_m": p0 });
    if a.json {
        print_json(&out)
    } else {
        for r in &rows {
            println!(
                "{:<20} {:<18} z {:>6.2} mm  pitch {:>6.3} um  n {:>5}  error {:>9.2e}  {:>8.4} s  {}",
                r.method,
                r.sampling,
                r.z * 1e3,
                r.pitch * 1e6,
                r.n,
                r.err,
                r.secs,
                if r.valid { "valid" } else { "INVALID" }
            );
        }
        println!("wrote {} files to {}", files.len(), dir.display());
        Ok(())
    }
}

fn charts(rows: &[Row], dir: &std::path::Path, p0: f64) -> Result<Vec<PathBuf>> {
    let methods = ["angular-spectrum", "band-limited-asm", "fresnel-transfer", "fresnel-impulse", "asm-line-cut"];
    let floor_at_f = rows.iter().find(|r| r.method == "reference-floor" && (r.z - F).abs() < 1e-12).map_or(0.0, |r| r.err);
    // Error against time at the focal plane, one point per method and sampling; the Pareto front dashed.
    let at_f: Vec<&Row> = rows.iter().filter(|r| (r.z - F).abs() < 1e-12 && methods.contains(&r.method)).collect();
    let floor = 1e-16;
    let mut chart = LineChart::new(
        "Propagation at the focal plane (z = 5.8 mm): x-cut error against time",
        "time per propagation (s)",
        "relative L2 error against Rayleigh-Sommerfeld",
    )
    .log(true, true);
    for m in methods {
        let pts: Vec<(f64, f64)> = at_f.iter().filter(|r| r.method == m).map(|r| (r.secs.max(1e-6), r.err.max(floor))).collect();
        chart = chart.with(Series::points(m, pts));
    }
    let mut sorted: Vec<(f64, f64)> = at_f.iter().map(|r| (r.secs.max(1e-6), r.err.max(floor))).collect();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut front = Vec::new();
    let mut best = f64::INFINITY;
    for p in sorted {
        if p.1 < best {
            best = p.1;
            front.push(p);
        }
    }
    let (t_lo, t_hi) = at_f.iter().fold((f64::INFINITY, 0.0f64), |(a, b), r| (a.min(r.secs.max(1e-6)), b.max(r.secs)));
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
            rows.iter().filter(|r| r.method == m && r.sampling == "planner").map(|r| (r.z * 1e3, r.err.max(floor))).collect();
        chart = chart.with(Series::line_points(m, pts));
    }
    let fl: Vec<(f64, f64)> = rows.iter().filter(|r| r.method == "reference-floor").map(|r| (r.z * 1e3, r.err.max(floor))).collect();
    chart = chart.with(Series::dashed("reference floor", fl));
    files.extend(chart.save(&dir.join("error-vs-z"))?);
    Ok(files)
}

/// Run `metaii study render`.
fn render(a: RenderArgs) -> Result<()> {
    // The folder first: a bad --out is refused before minutes of work.
    out_dir(&a.out)?;
    let bar = crate::progress::Bar::new(!a.json);
    let ctx = metaii_api::Context { parallelism: optics_core::fft::Parallelism::Rayon, progress: &bar };
    let mut report = metaii_api::study::render::run(&metaii_api::study::render::Request::default(), &ctx)?;
    report.write(&a.out)?;
    if a.json {
        print_json(&report)
    } else {
        print!("{}", report.text());
        println!("wrote {}", a.out.display());
        Ok(())
    }
}

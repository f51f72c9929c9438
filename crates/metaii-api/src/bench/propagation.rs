//! `metaii bench propagation`: the paper's lens, focal-plane x cut: the planner-sampled spectrum line cut
//! (sample the lens, one spectrum, one cut; timed whole) against the band-limited ASM of the whole plane at the
//! 416 nm lattice (what a numpy user would run), with the FWHM of each against the Rayleigh-Sommerfeld
//! reference. One [`Plans`] serves every run, so the plan is made once, as a caller would.

use crate::context::Context;
use crate::error::{Result, bad_input, failed};
use crate::study::propagation::{APERTURE, F, HALF, LAMBDA, lens, lens_na};
use crate::timing::{cpu_model, median};
use metalens_sim::propagation::planner::{Request as PlanRequest, plan};
use metalens_sim::propagation::{AngularSpectrumPlane, BandLimitedAngularSpectrum, Plans, Propagator, RayleighSommerfeld};
use num_complex::Complex64;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// What to time (`Default` is the command's defaults).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Request {
    /// Timed runs of the fast method (1 to 10000; the lattice baseline runs 3 times).
    pub runs: usize,
}

impl Default for Request {
    fn default() -> Self {
        Request { runs: 20 }
    }
}

/// The timings; serialises to the JSON `metaii bench propagation --json` prints.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// The case.
    pub case: String,
    /// The fast method.
    pub fast_method: String,
    /// Its pitch (the planner's).
    pub fast_pitch_m: f64,
    /// Its samples across the aperture.
    pub fast_n: usize,
    /// Its padding.
    pub fast_pad: usize,
    /// Median seconds of the fast path.
    pub fast_median_s: f64,
    /// Its timed runs.
    pub fast_runs: usize,
    /// Its focal-spot FWHM.
    pub fast_fwhm_m: f64,
    /// The Rayleigh-Sommerfeld FWHM.
    pub reference_fwhm_m: f64,
    /// Seconds of the reference.
    pub reference_s: f64,
    /// `|fast / reference - 1|`.
    pub fwhm_rel_error: f64,
    /// The baseline.
    pub lattice_method: String,
    /// Median seconds of the baseline.
    pub lattice_median_s: f64,
    /// Its FWHM.
    pub lattice_fwhm_m: f64,
    /// `|lattice / reference - 1|`.
    pub lattice_fwhm_rel_error: f64,
    /// `lattice_median_s / fast_median_s`.
    pub speedup: f64,
    /// Threads.
    pub threads: usize,
    /// The CPU model.
    pub cpu: String,
}

fn intensity_fwhm(xs: &[f64], u: &[Complex64]) -> Option<f64> {
    let i: Vec<f64> = u.iter().map(|c| c.norm_sqr()).collect();
    metalens_sim::analysis::fwhm(xs, &i)
}

/// Time both paths.
pub fn run(req: &Request, ctx: &Context) -> Result<Report> {
    if !(1..=10_000).contains(&req.runs) {
        return Err(bad_input(format!("--runs: expected 1 to 10000, got {}", req.runs)));
    }
    let plans = Plans::new(ctx.parallelism);
    let fine: Vec<f64> = (0..=200).map(|i| -HALF + 2.0 * HALF * i as f64 / 200.0).collect();
    let p = plan(&PlanRequest { wavelength: LAMBDA, aperture: APERTURE, na: lens_na(), z: F, output_half_width: HALF, pitch: None })
        .map_err(|r| failed(r.0))?;
    let t = Instant::now();
    let reference = RayleighSommerfeld.line_x(&lens(0.5e-6)?, F, 0.0, &fine, ctx.parallelism).map_err(failed)?;
    let ref_s = t.elapsed().as_secs_f64();
    let ref_fwhm = intensity_fwhm(&fine, &reference).ok_or_else(|| failed("reference peak not inside the window"))?;
    // The fast path, timed whole: sample the lens, one spectrum, one line cut.
    let mut times = Vec::new();
    let mut cut = Vec::new();
    for _ in 0..req.runs {
        let t = Instant::now();
        let field = lens(p.pitch)?;
        let plane = AngularSpectrumPlane::new(&field, p.pad, false, &plans).map_err(failed)?;
        cut = plane.line_x(F, 0.0, &fine).map_err(failed)?;
        times.push(t.elapsed().as_secs_f64());
    }
    let fast_s = median(times);
    let fast_fwhm = intensity_fwhm(&fine, &cut).ok_or_else(|| failed("fast peak not inside the window"))?;
    // The baseline a numpy user would run: band-limited ASM at the 416 nm lattice, a whole plane.
    let mut times = Vec::new();
    let mut lattice_fwhm = f64::NAN;
    for _ in 0..3 {
        let t = Instant::now();
        let field = lens(416e-9)?;
        let out = BandLimitedAngularSpectrum::new(2).propagate(&field, F, &plans).map_err(failed)?;
        times.push(t.elapsed().as_secs_f64());
        let g = out.grid;
        let xs: Vec<f64> = g.xs();
        let row: Vec<Complex64> = out.data.row(g.ny / 2).to_vec();
        let keep: Vec<usize> = (0..xs.len()).filter(|&i| xs[i].abs() <= HALF).collect();
        let kx: Vec<f64> = keep.iter().map(|&i| xs[i]).collect();
        let ku: Vec<Complex64> = keep.iter().map(|&i| row[i]).collect();
        lattice_fwhm = intensity_fwhm(&kx, &ku).unwrap_or(f64::NAN);
    }
    let lattice_s = median(times);
    Ok(Report {
        case: "paper lens, square 460 um, f 5.8 mm, 547 nm; x cut at the focal plane".into(),
        fast_method: "angular-spectrum line cut (AngularSpectrumPlane), planner pitch".into(),
        fast_pitch_m: p.pitch,
        fast_n: p.n,
        fast_pad: p.pad,
        fast_median_s: fast_s,
        fast_runs: req.runs,
        fast_fwhm_m: fast_fwhm,
        reference_fwhm_m: ref_fwhm,
        reference_s: ref_s,
        fwhm_rel_error: (fast_fwhm / ref_fwhm - 1.0).abs(),
        lattice_method: "band-limited ASM, 416 nm lattice, pad 2, whole plane".into(),
        lattice_median_s: lattice_s,
        lattice_fwhm_m: lattice_fwhm,
        lattice_fwhm_rel_error: (lattice_fwhm / ref_fwhm - 1.0).abs(),
        speedup: lattice_s / fast_s,
        threads: super::fft::threads(ctx.parallelism),
        cpu: cpu_model(),
    })
}

impl Report {
    /// The line `metaii bench propagation` prints.
    pub fn text(&self) -> String {
        format!(
            "focal x cut: {:.2} ms (planner pitch {:.2} um), FWHM {:.4} um vs reference {:.4} um ({:.3} %); lattice BLASM {:.0} ms, FWHM {:.4} um; speed-up {:.0}x ({})",
            self.fast_median_s * 1e3,
            self.fast_pitch_m * 1e6,
            self.fast_fwhm_m * 1e6,
            self.reference_fwhm_m * 1e6,
            self.fwhm_rel_error * 100.0,
            self.lattice_median_s * 1e3,
            self.lattice_fwhm_m * 1e6,
            self.speedup,
            self.cpu
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fast_cut_has_the_reference_focal_width() {
        let r = run(&Request { runs: 1 }, &Context::new()).unwrap();
        // The square aperture's 0.886 lambda f / D = 6.10 um, within the planner's accuracy of the reference.
        assert!((r.reference_fwhm_m / (0.886 * LAMBDA * F / APERTURE) - 1.0).abs() < 0.01, "{}", r.reference_fwhm_m);
        assert!(r.fwhm_rel_error < 1e-3 && r.lattice_fwhm_rel_error < 1e-2, "{r:?}");
        let back: Report = serde_json::from_str(&serde_json::to_string(&r).unwrap()).unwrap();
        assert_eq!(back, r);
        let e = run(&Request { runs: 0 }, &Context::new()).unwrap_err();
        assert!(e.is_input() && e.to_string() == "--runs: expected 1 to 10000, got 0");
    }
}

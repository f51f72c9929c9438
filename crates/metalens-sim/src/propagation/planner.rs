//! Choosing a propagation method and its sampling from what the answer needs.

use super::asm::band_limit;

/// What a caller wants propagated: the physics of the input and the output it needs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Request {
    /// Vacuum wavelength, metres.
    pub wavelength: f64,
    /// Full width of the input's non-zero region (the aperture), metres.
    pub aperture: f64,
    /// Largest direction sine the input field contains (for a lens of focal length f and half-diagonal
    /// rho: `rho / sqrt(rho^2 + f^2)`); sets the field's bandwidth `na / lambda`.
    pub na: f64,
    /// Propagation distance, metres.
    pub z: f64,
    /// Half width of the output window wanted, metres.
    pub output_half_width: f64,
    /// Input pitch forced by the caller (a metasurface's lattice, say); `None` lets the planner choose.
    pub pitch: Option<f64>,
}

/// The methods the planner can choose.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// [`super::AngularSpectrum`] / [`super::AngularSpectrumPlane`], exact.
    AngularSpectrum,
    /// [`super::FresnelImpulse`], for distances where the transfer function would need a huge window.
    FresnelImpulse,
}

/// The planner's choice, with its reasons.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// The method.
    pub method: Method,
    /// Input sampling pitch, metres.
    pub pitch: f64,
    /// Samples across the aperture (before padding). An FFT-aligned grid of `n` samples holds only
    /// `n / 2 - 1` right of its centre, so sample an aperture centred on the grid on `n + 2` (as
    /// `metaii propagate` does), or the right edge loses up to half a sample.
    pub n: usize,
    /// Zero-padding factor.
    pub pad: usize,
    /// The smallest window (metres) meeting the method's criteria; `n * pad * pitch` rounds it up to a power
    /// of two, so a caller free to pick any fast FFT length can use this instead.
    pub window_needed: f64,
    /// One line per decision, with the numbers and the criterion.
    pub explanation: Vec<String>,
    /// Conditions that make the result doubtful (empty when none).
    pub warnings: Vec<String>,
}

/// Samples per period of the field's highest frequency the planner asks for: 2 is Nyquist; 2.5 leaves room
/// for the lens's amplitude edge.
pub const OVERSAMPLING: f64 = 2.5;

/// The largest padded grid edge the planner will propose (a 16384^2 complex f64 array is 4 GiB).
pub const MAX_N: usize = 16384;

/// Why a request cannot be planned.
#[derive(Clone, Debug, PartialEq)]
pub struct Refusal(pub String);

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Refusal {}

impl From<Refusal> for crate::Error {
    fn from(r: Refusal) -> Self {
        crate::Error::invalid("propagation plan", r.0, "")
    }
}

/// Plan a propagation.
///
/// - Pitch: the bandwidth to resolve is `B = max(na, s_edge) / lambda`, where `s_edge` is the direction sine
///   under which the output window sees the aperture edge (its diffracted waves reach the window at that
///   angle; at short z this exceeds the field's own na). Sample at `1 / (OVERSAMPLING B)` (the sampling
///   theorem), not at a metasurface lattice, unless the caller forces a pitch. A forced pitch coarser than
///   `1 / (2 B)` under-samples: warned, since the result aliases.
/// - Padding: the exact transfer function sampled on a window L aliases beyond
///   `u_limit = 1 / (lambda sqrt((2 z / L)^2 + 1))` (Matsushima & Shimobaba 2009, eq. 13); the window must
///   also hold the aperture and the output window without wrap-around. The smallest power-of-two padding
///   meeting both is chosen.
/// - Method: the angular spectrum when that padding fits in [`MAX_N`]; otherwise, if the Fresnel
///   approximation's fourth-order phase `k z na^4 / 8` is below 0.1 rad and the impulse-response chirp is
///   sampled (`z >= L dx / lambda`, Voelz & Roggemann 2009), the Fresnel impulse response; otherwise a refusal.
pub fn plan(req: &Request) -> Result<Plan, Refusal> {
    let Request { wavelength: lambda, aperture, na, z, output_half_width, pitch } = *req;
    for (name, v) in [("wavelength", lambda), ("aperture", aperture), ("z", z), ("output half width", output_half_width)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(Refusal(format!("{name}: expected a finite value > 0, got {v}")));
        }
    }
    if !(na.is_finite() && na > 0.0 && na < 1.0) {
        return Err(Refusal(format!("na: expected a direction sine in (0, 1), got {na}")));
    }
    // The output window also sees the aperture's edge, whose diffraction reaches it at direction sine
    // s_edge; at short distances that exceeds the field's own na and must be sampled too.
    let reach = aperture / 2.0 + output_half_width;
    let s_edge = reach / (reach * reach + z * z).sqrt();
    let na_eff = na.max(s_edge);
    let b = na_eff / lambda;
    let mut explanation = vec![format!(
        "bandwidth B = max(na, s_edge) / lambda = {b:.4e} /m (field na = {na:.4}; the aperture edge is seen from the output window at direction sine {s_edge:.4})"
    )];
    let mut warnings = Vec::new();
    let nyquist = 1.0 / (2.0 * b);
    let dx = match pitch {
        Some(p) => {
            explanation.push(format!("pitch {p:.4e} m forced by the caller (Nyquist for the field: {nyquist:.4e} m)"));
            if p > nyquist {
                warnings.push(format!(
                    "under-sampled phase: pitch {p:.4e} m > 1 / (2B) = {nyquist:.4e} m; the field's highest frequencies alias"
                ));
            }
            p
        }
        None => {
            let p = 1.0 / (OVERSAMPLING * b);
            explanation.push(format!("pitch 1 / ({OVERSAMPLING} B) = {p:.4e} m: what the field needs, not a metasurface lattice"));
            p
        }
    };
    if !(dx.is_finite() && dx > 0.0 && aperture / dx <= MAX_N as f64) {
        return Err(Refusal(format!(
            "pitch: {dx:.4e} m puts {:.3e} samples across the {aperture:.4e} m aperture (limit {MAX_N})",
            aperture / dx
        )));
    }
    let n = (aperture / dx).ceil() as usize;
    let n = n + n % 2;
    // Window needed against wrap-around: the aperture plus the output window on either side.
    let l_wrap = aperture + 2.0 * output_half_width;
    // Window needed against transfer-function aliasing at the field's bandwidth.
    let q = (1.0 / (lambda * b)).powi(2) - 1.0;
    let l_alias = if q > 0.0 { 2.0 * z / q.sqrt() } else { f64::INFINITY };
    let need = l_wrap.max(l_alias);
    let mut pad = 1usize;
    while (n * pad) as f64 * dx < need && n * pad <= MAX_N {
        pad *= 2;
    }
    let l = (n * pad) as f64 * dx;
    explanation.push(format!(
        "window: wrap-around needs {l_wrap:.4e} m, alias-free transfer function at z = {z:.4e} m needs {l_alias:.4e} m (Matsushima & Shimobaba eq. 13)"
    ));
    if n * pad <= MAX_N && l >= need {
        let ul = band_limit(lambda, 1.0 / l, z);
        explanation
            .push(format!("angular spectrum: {n} samples x pad {pad} = {} (window {l:.4e} m, band limit {ul:.4e} /m >= B)", n * pad));
        return Ok(Plan { method: Method::AngularSpectrum, pitch: dx, n, pad, window_needed: need, explanation, warnings });
    }
    // Too long for the transfer function: the Fresnel impulse response on a window holding the output.
    let phase = 2.0 * std::f64::consts::PI / lambda * z * na.powi(4) / 8.0;
    let mut pad = 1usize;
    while ((n * pad) as f64 * dx) < l_wrap && n * pad <= MAX_N {
        pad *= 2;
    }
    let l = (n * pad) as f64 * dx;
    let z_ir = l * dx / lambda;
    explanation.push(format!("the transfer function would need a {need:.4e} m window (> {MAX_N} samples)"));
    if phase <= 0.1 && z >= z_ir && n * pad <= MAX_N {
        explanation.push(format!(
            "Fresnel impulse response: fourth-order phase {phase:.3e} rad <= 0.1, z >= L dx / lambda = {z_ir:.4e} m (Voelz & Roggemann 2009)"
        ));
        return Ok(Plan { method: Method::FresnelImpulse, pitch: dx, n, pad, window_needed: l_wrap, explanation, warnings });
    }
    let side = (need / dx).ceil();
    let gib = side * side * 16.0 / (1u64 << 30) as f64;
    Err(Refusal(format!(
        "no method fits: the angular spectrum needs a {need:.4e} m window ({side:.0}^2 samples at {dx:.4e} m, {gib:.1} GiB per complex array; limit {MAX_N}^2) and the Fresnel impulse response has fourth-order phase {phase:.3e} rad (limit 0.1) or an aliased chirp (z {z:.4e} m < L dx / lambda = {z_ir:.4e} m)"
    )))
}

/// Pitch refinement per step of [`refine`].
pub const REFINE: f64 = 1.5;

/// The outcome of [`refine`].
#[derive(Clone, Debug)]
pub struct Refined<T> {
    /// Every plan solved, coarsest first.
    pub plans: Vec<Plan>,
    /// Relative L2 change of the output between consecutive solves (one fewer than `plans`).
    pub changes: Vec<f64>,
    /// The finest solve's result.
    pub result: T,
    /// Whether the target was met: the last two changes are below it and the last is at most half the one
    /// before (a settled sequence, not one lucky drop), so that it bounds the finest solve's error
    /// (`err <= rho / (1 - rho) change` for a ratio `rho <= 1/2`).
    pub met: bool,
    /// Why the refinement stopped short of the target, when it did.
    pub stopped: Option<String>,
}

impl<T> Refined<T> {
    /// The error estimate of the finest solve: the last change (a bound when [`Self::met`]).
    pub fn estimate(&self) -> Option<f64> {
        self.changes.last().copied()
    }
}

/// Meet a relative-error `target` on an output by a refinement study, since the sampling criteria of
/// [`plan`] are necessary, not sufficient (a hard-edged aperture's spectrum never ends). `solve` evaluates
/// one plan and returns its result and the output samples compared between solves (a line cut, say; the
/// caller's propagation should be band-limited, or a finer pitch's wider spectrum aliases back). The first
/// solve is at `plan(req)`; each next one re-plans at a pitch [`REFINE`] times finer, until the target is met
/// ([`Refined::met`]), `max_steps` refinements were made, or the planner refuses the finer pitch (then
/// [`Refined::stopped`] says why). A refusal of the first plan is the caller's error.
pub fn refine<T, E: From<Refusal>>(
    req: &Request,
    target: f64,
    max_steps: usize,
    mut solve: impl FnMut(&Plan) -> Result<(T, Vec<num_complex::Complex64>), E>,
) -> Result<Refined<T>, E> {
    let first = plan(req)?;
    let (r0, mut out) = solve(&first)?;
    let mut result = Some(r0);
    let mut plans = vec![first];
    let mut changes: Vec<f64> = Vec::new();
    let mut stopped = None;
    let mut met = false;
    loop {
        if let [.., prev, cur] = changes[..]
            && prev < target
            && cur <= 0.5 * prev
        {
            met = true;
            break;
        }
        if plans.len() > max_steps {
            stopped = Some(format!("not reached after {max_steps} refinements"));
            break;
        }
        let last = plans.last().expect("one plan");
        let finer = match plan(&Request { pitch: Some(last.pitch / REFINE), ..*req }) {
            Ok(p) => p,
            Err(r) => {
                stopped = Some(format!("the planner refused the next pitch ({})", r.0));
                break;
            }
        };
        // Drop the coarser result first, so one result (a spectrum, say) is alive at a time; an error returns.
        drop(result.take());
        let (r, o) = solve(&finer)?;
        changes.push(super::relative_l2(&out, &o));
        (result, out) = (Some(r), o);
        plans.push(finer);
    }
    Ok(Refined { plans, changes, result: result.expect("every path keeps the last result"), met, stopped })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's lens: 460 um square, f = 5.8 mm, 547 nm.
    fn paper(z: f64, pitch: Option<f64>) -> Request {
        let rho = 230e-6 * 2f64.sqrt();
        Request { wavelength: 547e-9, aperture: 460e-6, na: rho / (rho * rho + 5.8e-3 * 5.8e-3).sqrt(), z, output_half_width: 30e-6, pitch }
    }

    #[test]
    fn the_paper_lens_at_its_focus_is_sampled_for_its_bandwidth_not_its_lattice() {
        let p = plan(&paper(5.8e-3, None)).unwrap();
        assert_eq!(p.method, Method::AngularSpectrum);
        // na = 0.056: B = 0.102 /um, pitch 1 / (2.5 B) = 3.9 um, about 10x the 416 nm lattice.
        assert!(p.pitch > 3.5e-6 && p.pitch < 4.5e-6, "{}", p.pitch);
        assert!(p.warnings.is_empty());
        // Check the chosen window really satisfies both criteria it names.
        let l = (p.n * p.pad) as f64 * p.pitch;
        assert!(l >= 460e-6 + 60e-6);
        assert!(band_limit(547e-9, 1.0 / l, 5.8e-3) >= paper(5.8e-3, None).na / 547e-9);
        assert!(!p.explanation.is_empty());
        // 0.2 mm behind the lens the output window sees the edge at direction sine 0.79: sampled for that.
        let near = plan(&paper(0.2e-3, None)).unwrap();
        assert!(near.pitch < 0.35e-6, "{}", near.pitch);
    }

    #[test]
    fn a_forced_coarse_pitch_is_flagged_as_under_sampled() {
        let p = plan(&paper(5.8e-3, Some(10e-6))).unwrap();
        assert!(p.warnings.iter().any(|w| w.contains("under-sampled phase")), "{:?}", p.warnings);
        let lattice = plan(&paper(5.8e-3, Some(416e-9))).unwrap();
        assert!(lattice.warnings.is_empty());
    }

    #[test]
    fn long_distances_need_more_padding_then_the_impulse_response_then_a_refusal() {
        let near = plan(&paper(1e-3, None)).unwrap();
        let far = plan(&paper(20e-3, None)).unwrap();
        assert!(far.pad > near.pad, "{} vs {}", far.pad, near.pad);
        // The paper's lens 2 m away: the transfer function needs a 0.22 m window, and the Fresnel phase error
        // of its 0.056-NA field is 28 rad there, so nothing is valid: refused, with the numbers.
        let e = plan(&paper(2.0, None)).unwrap_err();
        assert!(e.0.contains("no method fits"), "{}", e.0);
        // A weak (na 0.005) field 80 m away: the transfer function would need > 16384 samples, while the
        // Fresnel phase error is 0.07 rad and the impulse-response chirp is sampled: the impulse response.
        let weak = Request { na: 0.005, ..paper(80.0, None) };
        let p = plan(&weak).unwrap();
        assert_eq!(p.method, Method::FresnelImpulse, "{:?}", p.explanation);
        // A wide-angle field far away: neither fits.
        let wide = Request { na: 0.9, ..paper(0.5, None) };
        assert!(plan(&wide).is_err());
        assert!(plan(&Request { z: -1.0, ..paper(1.0, None) }).is_err());
        assert!(plan(&Request { na: 1.5, ..paper(1.0, None) }).is_err());
        // A pitch that would put more samples across the aperture than any grid holds is refused, not cast.
        assert!(plan(&paper(5.8e-3, Some(1e-24))).unwrap_err().0.starts_with("pitch"));
    }

    /// The refinement study on the paper lens's focal x cut (band-limited spectrum): the target is met with a
    /// halving change below it, each plan 1.5x finer than the last; with one refinement allowed and an
    /// unreachable target it stops and says so; a solver error is passed through. A 100 um lens, whose
    /// planned window leaves the band limit just above its own bandwidth (so the cut moves across its
    /// spectrum with every window), does not settle: reported as not met, not as converged.
    #[test]
    fn refinement_meets_a_target_or_says_why_not() {
        use crate::design::LensDesign;
        use crate::propagation::AngularSpectrumPlane;
        type Cut = Vec<num_complex::Complex64>;
        let xs: Vec<f64> = (0..41).map(|i| -25e-6 + 1.25e-6 * i as f64).collect();
        let study = |width: f64, target: f64, steps: usize| {
            let lens = LensDesign { width, ..LensDesign::paper() };
            let req =
                Request { wavelength: 547e-9, aperture: width, na: lens.na(547e-9), z: 5.8e-3, output_half_width: 25e-6, pitch: None };
            refine(&req, target, steps, |p: &Plan| -> Result<((), Cut), crate::Error> {
                let field = lens.field(547e-9, p.n + 2, p.pitch, None)?;
                Ok((
                    (),
                    AngularSpectrumPlane::new(&field, p.pad, true, &super::super::Plans::new(optics_core::fft::Parallelism::Rayon))?
                        .line_x(5.8e-3, 0.0, &xs)?,
                ))
            })
            .unwrap()
        };
        let r = study(460e-6, 3e-3, 6);
        assert!(r.met && r.stopped.is_none() && r.estimate().unwrap() < 3e-3, "{:?}", r.changes);
        assert_eq!(r.changes.len() + 1, r.plans.len());
        for w in r.plans.windows(2) {
            assert!((w[0].pitch / w[1].pitch - REFINE).abs() < 1e-12);
        }
        let short = study(460e-6, 1e-12, 1);
        assert!(!short.met && short.stopped.as_deref().unwrap().contains("1 refinements") && short.plans.len() == 2);
        let small = study(100e-6, 3e-3, 6);
        assert!(!small.met && small.stopped.is_some(), "{:?}", small.changes);
        let req = Request { wavelength: 547e-9, aperture: 460e-6, na: 0.05, z: 5.8e-3, output_half_width: 25e-6, pitch: None };
        let failing =
            refine(&req, 1e-3, 6, |_p: &Plan| -> Result<((), Cut), crate::Error> { Err(crate::Error::invalid("solver", "nothing", "")) });
        assert!(failing.unwrap_err().to_string().starts_with("solver"));
    }
}

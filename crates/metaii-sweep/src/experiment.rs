//! The experiments a sweep can run, their parameters and metrics, and one point's evaluation through the
//! library API (`metaii_api`): the same code as the commands.

use crate::error::{Error, Result};
use crate::spec::Value;
use metaii_api::{Context, focus_cue, rcwa, system};
use serde::Serialize;
use std::collections::BTreeMap;

/// An experiment of the library API.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Experiment {
    /// One pillar cell (`metaii rcwa`).
    Rcwa,
    /// The metalens array (`metaii fig2`).
    Fig2,
    /// The focus cue and parallax (`metaii focus-cue`).
    FocusCue,
}

/// Every experiment.
pub const ALL: &[Experiment] = &[Experiment::Rcwa, Experiment::Fig2, Experiment::FocusCue];

/// How a parameter is written and read.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Kind {
    /// Metres (quantity text such as `"600nm"`, or a number in metres).
    Length,
    /// Radians (`"0.3rad"`, `"1deg"`, or a number in radians).
    Angle,
    /// A plain number.
    Number,
    /// An integer >= 0.
    Integer,
    /// One of the listed choices.
    Text(&'static [&'static str]),
}

const RCWA_PARAMS: &[(&str, Kind)] = &[
    ("period", Kind::Length),
    ("height", Kind::Length),
    ("width", Kind::Length),
    // The width as a fraction of the period, so one axis spans every period's widths.
    ("fill", Kind::Number),
    ("wavelength", Kind::Length),
    ("n_pillar", Kind::Number),
    ("n_substrate", Kind::Number),
    ("harmonics", Kind::Integer),
    ("shape", Kind::Text(&["square", "circle"])),
    ("factorization", Kind::Text(&["li", "laurent"])),
];
const FIG2_PARAMS: &[(&str, Kind)] = &[
    ("lens", Kind::Text(&["ideal", "quantized", "library"])),
    ("levels", Kind::Integer),
    ("focal_sigma", Kind::Number),
    ("phase_sigma", Kind::Angle),
    ("seed", Kind::Integer),
    // The dispersion study's one wavelength besides the design one (the metrics are at the design
    // wavelength; giving the design wavelength skips the study, which is faster).
    ("dispersion_wavelength", Kind::Length),
    ("z_samples", Kind::Integer),
];
const FOCUS_CUE_PARAMS: &[(&str, Kind)] = &[
    ("mode", Kind::Text(&["real", "ar"])),
    ("gap", Kind::Length),
    ("relief", Kind::Length),
    ("pupil", Kind::Length),
    ("retina", Kind::Integer),
];

const RCWA_METRICS: &[&str] = &["t00_re", "t00_im", "t00_power", "phase_rad", "phase_wrapped_rad", "r_total", "t_total"];
const FIG2_METRICS: &[&str] = &["focal_length_m", "focal_shift_m", "fwhm_x_m", "fwhm_airy_m", "dof_m", "efficiency", "strehl"];
const FOCUS_CUE_METRICS: &[&str] = &["cue_ratio_near", "cue_ratio_far", "parallax_predicted_rad", "parallax_simulated_rad"];

impl Experiment {
    /// Parse `rcwa`, `fig2` or `focus-cue`.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "rcwa" => Ok(Experiment::Rcwa),
            "fig2" => Ok(Experiment::Fig2),
            "focus-cue" => Ok(Experiment::FocusCue),
            _ => Err(Error::Spec(format!("experiment: expected `rcwa`, `fig2` or `focus-cue`, got `{s}`"))),
        }
    }

    /// The command's name.
    pub fn name(self) -> &'static str {
        match self {
            Experiment::Rcwa => "rcwa",
            Experiment::Fig2 => "fig2",
            Experiment::FocusCue => "focus-cue",
        }
    }

    /// The parameters a spec may set or vary.
    pub fn params(self) -> &'static [(&'static str, Kind)] {
        match self {
            Experiment::Rcwa => RCWA_PARAMS,
            Experiment::Fig2 => FIG2_PARAMS,
            Experiment::FocusCue => FOCUS_CUE_PARAMS,
        }
    }

    /// A parameter's kind, if the experiment has it.
    pub fn param(self, name: &str) -> Option<Kind> {
        self.params().iter().find(|p| p.0 == name).map(|p| p.1)
    }

    /// The metrics it offers: keys of the command's JSON, and for `focus-cue` the sharpness ratios
    /// `cue_ratio_near` (eye on the near glyph: its sharpness over the far one's) and `cue_ratio_far` (eye on
    /// the far glyph: the far one's over the near one's), both at the view angle nearest 0.
    pub fn metrics(self) -> &'static [&'static str] {
        match self {
            Experiment::Rcwa => RCWA_METRICS,
            Experiment::Fig2 => FIG2_METRICS,
            Experiment::FocusCue => FOCUS_CUE_METRICS,
        }
    }

    /// Run at one point (`params`: every parameter set, fixed or varying), returning each of `metrics` it
    /// offers (`None` where the report has no value, e.g. an efficiency it does not define).
    pub fn run(
        self,
        system: Option<&str>,
        params: &BTreeMap<String, Value>,
        metrics: &[String],
        ctx: &Context,
    ) -> std::result::Result<Vec<(String, Option<f64>)>, metaii_api::Error> {
        let mine = |name: &str| self.param(name).is_some();
        let report = match self {
            Experiment::Rcwa => {
                let mut req: rcwa::Request = request(rcwa::Request::default(), params, &|n| mine(n) && n != "fill", self)?;
                if let Some(Value::Num(f)) = params.get("fill") {
                    if params.contains_key("width") {
                        return Err(metaii_api::bad_input("fill/width: give one, not both"));
                    }
                    req.width = f * req.period;
                }
                metaii_api::output::to_value(&rcwa::run(&req, ctx)?)?
            }
            Experiment::Fig2 => {
                let mut req: metaii_api::fig2::Request =
                    request(metaii_api::fig2::Request::default(), params, &|n| mine(n) && n != "dispersion_wavelength", self)?;
                req.system = system.map(str::to_string);
                if let Some(Value::Num(w)) = params.get("dispersion_wavelength") {
                    req.wavelengths = vec![*w];
                }
                metaii_api::output::to_value(&metaii_api::fig2::run(&req, ctx)?)?
            }
            Experiment::FocusCue => {
                let mut req = focus_cue::Request::default();
                if let Some(Value::Text(m)) = params.get("mode") {
                    req.mode = if m == "ar" { focus_cue::Mode::Ar } else { focus_cue::Mode::Real };
                }
                if let Some(Value::Num(r)) = params.get("retina") {
                    req.optics.retina = *r as usize;
                }
                let num = |k: &str| match params.get(k) {
                    Some(Value::Num(v)) => Some(*v),
                    _ => None,
                };
                let sreq = system::Request {
                    system: Some(system.unwrap_or(req.mode.builtin()).to_string()),
                    gap: num("gap"),
                    relief: num("relief"),
                    pupil: num("pupil"),
                    ..system::Request::default()
                };
                let (sys, source) = system::resolve(&sreq)?;
                let r = focus_cue::run_on(&req, sys, source, ctx)?;
                let mut v = metaii_api::output::to_value(&r)?;
                let (near, far) = cue_ratios(&r);
                v["cue_ratio_near"] = near.into();
                v["cue_ratio_far"] = far.into();
                v
            }
        };
        Ok(metrics
            .iter()
            .filter(|m| self.metrics().contains(&m.as_str()))
            .map(|m| (m.clone(), report.get(m).and_then(serde_json::Value::as_f64)))
            .collect())
    }
}

/// The request: `base` with the experiment's parameters of `params` written over its JSON form.
fn request<R: Serialize + serde::de::DeserializeOwned>(
    base: R,
    params: &BTreeMap<String, Value>,
    mine: &dyn Fn(&str) -> bool,
    e: Experiment,
) -> std::result::Result<R, metaii_api::Error> {
    let mut v = serde_json::to_value(base)?;
    for (k, val) in params.iter().filter(|(k, _)| mine(k)) {
        v[k.as_str()] = match (val, e.param(k)) {
            (Value::Num(x), Some(Kind::Integer)) => serde_json::Value::from(*x as u64),
            (Value::Num(x), _) => serde_json::Value::from(*x),
            (Value::Text(s), _) => serde_json::Value::from(s.as_str()),
        };
    }
    serde_json::from_value(v).map_err(|e| metaii_api::bad_input(format!("request: {e}")))
}

/// The sharpness ratios of a focus-cue report (see [`Experiment::metrics`]).
fn cue_ratios(r: &focus_cue::Report) -> (Option<f64>, Option<f64>) {
    let at = |glyph: usize| -> Option<f64> {
        let z = r.cases.first()?.glyphs.get(glyph)?.z_m;
        let case = r
            .cases
            .iter()
            .filter(|c| (c.accommodation_z_m - z).abs() < 1e-12)
            .min_by(|a, b| a.view_angle_rad.abs().total_cmp(&b.view_angle_rad.abs()))?;
        let (on, off) = (case.glyphs.get(glyph)?.sharpness, case.glyphs.get(1 - glyph)?.sharpness);
        (off > 0.0).then(|| on / off)
    };
    (at(0), at(1))
}

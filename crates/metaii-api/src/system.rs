//! `metaii system`: the first-order model of a display system (central depth plane, field of view, angular
//! resolution, eyebox, depth of field; docs/system.md explains each model).

use crate::context::Context;
use crate::error::{Result, bad_input};
use crate::input::load_system;
use ii_render::system::{AngularResolution, DepthPlane, FieldOfView, Limit, System};
use serde::{Deserialize, Serialize};

/// What to derive: a system (file or built-in name) with optional overrides, in SI units.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Request {
    /// System file (TOML), or a built-in name (`paper-real`, `paper-ar`); `None` is `paper-real`.
    pub system: Option<String>,
    /// Display-to-array gap override (m).
    pub gap: Option<f64>,
    /// Eye relief override (m).
    pub relief: Option<f64>,
    /// Pupil diameter override (m).
    pub pupil: Option<f64>,
    /// Depth layers for the look-up-table size (1 to 64).
    pub layers: usize,
}

impl Default for Request {
    fn default() -> Self {
        Request { system: None, gap: None, relief: None, pupil: None, layers: 8 }
    }
}

/// The angular resolution's three values (rad).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Resolutions {
    /// Pixel-limited: the CDP voxel's angle at the eye.
    pub geometric: f64,
    /// Diffraction-limited by the lens aperture.
    pub diffraction: f64,
    /// The larger of the two.
    pub limiting: f64,
}

/// Every derived value of a system; serialises to the JSON of `metaii system --json` (SI units in the keys).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// The system's name (with the overrides listed).
    pub system: String,
    /// `built-in:NAME` or the file's path.
    pub source: String,
    /// Panel pixel pitch.
    pub pixel_pitch_m: f64,
    /// Panel pixels `[x, y]`.
    pub resolution: [usize; 2],
    /// Lens pitch.
    pub lens_pitch_m: f64,
    /// Lenses `[x, y]`.
    pub lens_count: [usize; 2],
    /// Panel pixels per lens pitch.
    pub pixels_per_lens: f64,
    /// Focal length at the design wavelength.
    pub focal_length_m: f64,
    /// Design wavelength.
    pub design_wavelength_m: f64,
    /// Display-to-array gap.
    pub gap_m: f64,
    /// Array-to-eye distance.
    pub eye_relief_m: f64,
    /// Pupil diameter.
    pub pupil_diameter_m: f64,
    /// `real`, `virtual` or `infinity`: where the central depth plane's image is.
    pub mode: String,
    /// Signed depth of the central depth plane from the array (`None` at infinity).
    pub cdp_z_m: Option<f64>,
    /// Whether the central depth plane is at infinity (gap = focal length).
    pub cdp_at_infinity: bool,
    /// `d z_cdp / d g`.
    pub cdp_sensitivity_m_per_m: Option<f64>,
    /// Lateral magnification of the central depth plane.
    pub magnification: Option<f64>,
    /// One pixel's angle through its lens.
    pub angular_pixel_rad: f64,
    /// Field of view along x.
    pub fov_rad: f64,
    /// The field-of-view model's parts.
    pub fov: FieldOfView,
    /// Geometric, diffraction and limiting angular resolution.
    pub angular_resolution_rad: Resolutions,
    /// What limits the resolution.
    pub resolution_limited_by: Limit,
    /// Pixels per degree at the limiting resolution.
    pub pixels_per_degree: f64,
    /// Eyebox width.
    pub eyebox_m: f64,
    /// One lens's viewing zone at the eye.
    pub viewing_zone_m: f64,
    /// Distances from the array of the in-focus range's nearest and farthest points (0 when the range contains
    /// the array plane; `None` for an unbounded side or no range).
    pub depth_of_field_m: [Option<f64>; 2],
    /// The signed in-focus range `[z_far, z_near]`.
    pub depth_of_field_z_m: [Option<f64>; 2],
    /// The blur angle that bounds the depth of field.
    pub depth_of_field_blur_rad: Option<f64>,
    /// Layers of the look-up-table size.
    pub lut_layers: usize,
    /// Bytes of the voxel-pixel look-up table.
    pub lut_bytes: u64,
    /// Where the system leaves the models' tested region.
    pub warnings: Vec<String>,
}

/// Load the request's system with its overrides applied; returns it and its source.
pub fn resolve(req: &Request) -> Result<(System, String)> {
    let (mut sys, source) = load_system(req.system.as_deref(), "paper-real")?;
    let mut changed = Vec::new();
    if let Some(g) = req.gap {
        sys = sys.with_gap(g).map_err(bad_input)?;
        changed.push(format!("gap {}", mm_text(g)));
    }
    if let Some(r) = req.relief {
        sys = sys.with_eye_relief(r).map_err(bad_input)?;
        changed.push(format!("relief {}", mm_text(r)));
    }
    if let Some(p) = req.pupil {
        sys = sys.with_pupil(p).map_err(bad_input)?;
        changed.push(format!("pupil {}", mm_text(p)));
    }
    if !changed.is_empty() {
        sys.name = format!("{}, with {}", sys.name, changed.join(", "));
    }
    Ok((sys, source))
}

fn mm_text(v: f64) -> String {
    format!("{}mm", (v * 1e3 * 1e9).round() / 1e9)
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// The report of a loaded system (`source` names where it came from).
pub fn summary(sys: &System, source: &str, layers: usize) -> Report {
    let cdp = sys.central_depth_plane();
    let (cdp_z, mode) = match cdp {
        DepthPlane::Finite { z } if z < 0.0 => (Some(z), "virtual"),
        DepthPlane::Finite { z } => (Some(z), "real"),
        DepthPlane::Infinity => (None, "infinity"),
    };
    let fov = sys.field_of_view();
    let res: AngularResolution = sys.angular_resolution();
    let dof = sys.depth_of_field();
    let (dof_m, dof_z) = match dof {
        Some(d) => {
            let (near, far) = if d.z_near <= 0.0 {
                (-d.z_near, -d.z_far)
            } else if d.z_far >= 0.0 {
                (d.z_far, d.z_near)
            } else {
                (0.0, (-d.z_far).max(d.z_near))
            };
            ([finite(near), finite(far)], [finite(d.z_far), finite(d.z_near)])
        }
        None => ([None, None], [None, None]),
    };
    Report {
        system: sys.name.clone(),
        source: source.to_string(),
        pixel_pitch_m: sys.pixel_pitch,
        resolution: sys.resolution,
        lens_pitch_m: sys.lens_pitch,
        lens_count: sys.lens_count,
        pixels_per_lens: sys.pixels_per_lens(),
        focal_length_m: sys.focal_length,
        design_wavelength_m: sys.design_wavelength,
        gap_m: sys.gap,
        eye_relief_m: sys.eye_relief,
        pupil_diameter_m: sys.pupil_diameter,
        mode: mode.into(),
        cdp_z_m: cdp_z,
        cdp_at_infinity: cdp == DepthPlane::Infinity,
        cdp_sensitivity_m_per_m: sys.cdp_sensitivity(),
        magnification: sys.magnification(),
        angular_pixel_rad: sys.angular_pixel(),
        fov_rad: fov.x_rad,
        fov,
        angular_resolution_rad: Resolutions { geometric: res.geometric_rad, diffraction: res.diffraction_rad, limiting: res.limiting_rad },
        resolution_limited_by: res.limited_by,
        pixels_per_degree: res.pixels_per_degree,
        eyebox_m: sys.eyebox(),
        viewing_zone_m: sys.viewing_zone(),
        depth_of_field_m: dof_m,
        depth_of_field_z_m: dof_z,
        depth_of_field_blur_rad: dof.map(|d| d.blur_rad),
        lut_layers: layers,
        lut_bytes: sys.lut_bytes(layers),
        warnings: sys.warnings(),
    }
}

/// Derive a system's first-order values.
pub fn run(req: &Request, _ctx: &Context) -> Result<Report> {
    if req.layers == 0 || req.layers > 64 {
        return Err(bad_input(format!("--layers: expected 1 to 64, got {}", req.layers)));
    }
    let (sys, source) = resolve(req)?;
    Ok(summary(&sys, &source, req.layers))
}

impl Report {
    /// Human-readable lines (what `metaii system` prints).
    pub fn text(&self) -> String {
        let mm = |v: Option<f64>| v.map_or("infinity".into(), |x| format!("{:.3} mm", x * 1e3));
        let deg = |x: f64| if x.is_finite() { format!("{:.3} deg", x.to_degrees()) } else { "-".into() };
        let r = &self.angular_resolution_rad;
        let limited = match self.resolution_limited_by {
            Limit::Pixel => "pixel",
            Limit::Diffraction => "diffraction",
        };
        let mut out = format!(
            "{}\n  central depth plane  {} ({} image), magnification {}\n  field of view        {} (viewing angle {}, array from pupil {})\n  angular resolution   {} limited by {} ({:.1} PPD; CDP voxel {}, diffraction {})\n  eyebox               {} (one lens's viewing zone {})\n  depth of field       {}\n  LUT, {} layers       {:.2} MB\n",
            self.system,
            mm(self.cdp_z_m),
            self.mode,
            self.magnification.filter(|m| m.is_finite()).map_or("-".into(), |m| format!("{m:.3}")),
            deg(self.fov_rad),
            deg(self.fov.viewing_angle_rad),
            deg(self.fov.array_subtense_x_rad),
            deg(r.limiting),
            limited,
            self.pixels_per_degree,
            deg(r.geometric),
            deg(r.diffraction),
            mm(finite(self.eyebox_m)),
            mm(finite(self.viewing_zone_m)),
            match self.depth_of_field_m {
                [None, _] => "none (the central depth plane is at or behind the eye)".to_string(),
                [near, far] => format!("{} to {} from the array", mm(near), mm(far)),
            },
            self.lut_layers,
            self.lut_bytes as f64 / 1e6,
        );
        for w in &self.warnings {
            out += &format!("  warning: {w}\n");
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_systems_have_their_central_depth_planes() {
        let ctx = Context::sequential();
        let real = run(&Request::default(), &ctx).unwrap();
        assert!((real.cdp_z_m.unwrap() + 36.25e-3).abs() < 1e-9, "{:?}", real.cdp_z_m);
        assert_eq!(real.mode, "virtual");
        let ar = run(&Request { system: Some("paper-ar".into()), ..Request::default() }, &ctx).unwrap();
        assert!((ar.cdp_z_m.unwrap() + 0.555).abs() < 1e-3);
        // g = f: at infinity, no magnification.
        let inf = run(&Request { gap: Some(5.8e-3), ..Request::default() }, &ctx).unwrap();
        assert!(inf.cdp_at_infinity && inf.cdp_z_m.is_none() && inf.magnification.is_none());
        assert!(inf.system.contains("gap 5.8mm"), "{}", inf.system);
    }

    #[test]
    fn bad_layers_are_refused_as_input() {
        let e = run(&Request { layers: 0, ..Request::default() }, &Context::sequential()).unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("--layers:"), "{e}");
    }

    #[test]
    fn the_report_round_trips_through_json() {
        let r = run(&Request::default(), &Context::sequential()).unwrap();
        let text = serde_json::to_string(&r).unwrap();
        let back: Report = serde_json::from_str(&text).unwrap();
        assert_eq!(serde_json::to_value(&back).unwrap(), serde_json::to_value(&r).unwrap());
    }
}

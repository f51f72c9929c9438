//! `metaii system`: the first-order model of a display system.

use crate::inputs::{load_system, print_json, quantity};
use anyhow::Result;
use ii_render::system::{DepthPlane, System};
use optics_core::units::Dimension;
use serde_json::{Value, json};

/// Arguments of `metaii system`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// System file (TOML), or a built-in name: paper-real (default), paper-ar.
    #[arg(long)]
    pub system: Option<String>,
    /// Override the display-to-array gap, e.g. `5.6mm`.
    #[arg(long, allow_hyphen_values = true)]
    pub gap: Option<String>,
    /// Override the eye relief, e.g. `46mm`.
    #[arg(long, allow_hyphen_values = true)]
    pub relief: Option<String>,
    /// Override the pupil diameter, e.g. `3mm`.
    #[arg(long, allow_hyphen_values = true)]
    pub pupil: Option<String>,
    /// Depth layers for the look-up-table size.
    #[arg(long, default_value_t = 8)]
    pub layers: usize,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Load the system with the overrides applied.
pub fn resolve(a: &Args) -> Result<(System, String)> {
    let (mut sys, source) = load_system(a.system.as_deref(), "paper-real")?;
    let mut changed = Vec::new();
    if let Some(g) = &a.gap {
        sys = sys.with_gap(quantity("--gap", g, Dimension::Length)?).map_err(crate::bad_input)?;
        changed.push(format!("gap {g}"));
    }
    if let Some(r) = &a.relief {
        sys = sys.with_eye_relief(quantity("--relief", r, Dimension::Length)?).map_err(crate::bad_input)?;
        changed.push(format!("relief {r}"));
    }
    if let Some(p) = &a.pupil {
        sys = sys.with_pupil(quantity("--pupil", p, Dimension::Length)?).map_err(crate::bad_input)?;
        changed.push(format!("pupil {p}"));
    }
    if !changed.is_empty() {
        sys.name = format!("{}, with {}", sys.name, changed.join(", "));
    }
    Ok((sys, source))
}

fn finite_or_null(v: f64) -> Value {
    if v.is_finite() { json!(v) } else { Value::Null }
}

/// The JSON summary of a system (the DESIGN.md contract keys and more).
pub fn summary(sys: &System, source: &str, layers: usize) -> Value {
    let cdp = sys.central_depth_plane();
    let (cdp_z, mode) = match cdp {
        DepthPlane::Finite { z } if z < 0.0 => (json!(z), "virtual"),
        DepthPlane::Finite { z } => (json!(z), "real"),
        DepthPlane::Infinity => (Value::Null, "infinity"),
    };
    let fov = sys.field_of_view();
    let res = sys.angular_resolution();
    let dof = sys.depth_of_field();
    // `depth_of_field_m`: distances from the array of the in-focus range's nearest and farthest points (0 when
    // the range contains the array plane; null for an unbounded side); `depth_of_field_z_m`: the signed range.
    let (dof_m, dof_z) = match dof {
        Some(d) => {
            let (near, far) = if d.z_near <= 0.0 {
                (-d.z_near, -d.z_far)
            } else if d.z_far >= 0.0 {
                (d.z_far, d.z_near)
            } else {
                (0.0, (-d.z_far).max(d.z_near))
            };
            (json!([finite_or_null(near), finite_or_null(far)]), json!([finite_or_null(d.z_far), finite_or_null(d.z_near)]))
        }
        None => (json!([null, null]), json!([null, null])),
    };
    json!({
        "system": sys.name,
        "source": source,
        "pixel_pitch_m": sys.pixel_pitch,
        "resolution": sys.resolution,
        "lens_pitch_m": sys.lens_pitch,
        "lens_count": sys.lens_count,
        "pixels_per_lens": sys.pixels_per_lens(),
        "focal_length_m": sys.focal_length,
        "design_wavelength_m": sys.design_wavelength,
        "gap_m": sys.gap,
        "eye_relief_m": sys.eye_relief,
        "pupil_diameter_m": sys.pupil_diameter,
        "mode": mode,
        "cdp_z_m": cdp_z,
        "cdp_at_infinity": cdp == DepthPlane::Infinity,
        "cdp_sensitivity_m_per_m": sys.cdp_sensitivity(),
        "magnification": sys.magnification(),
        "angular_pixel_rad": sys.angular_pixel(),
        "fov_rad": fov.x_rad,
        "fov": fov,
        "angular_resolution_rad": {
            "geometric": res.geometric_rad,
            "diffraction": res.diffraction_rad,
            "limiting": res.limiting_rad,
        },
        "resolution_limited_by": res.limited_by,
        "pixels_per_degree": res.pixels_per_degree,
        "eyebox_m": sys.eyebox(),
        "viewing_zone_m": sys.viewing_zone(),
        "depth_of_field_m": dof_m,
        "depth_of_field_z_m": dof_z,
        "depth_of_field_blur_rad": dof.map(|d| d.blur_rad),
        "lut_layers": layers,
        "lut_bytes": sys.lut_bytes(layers),
        "warnings": sys.warnings(),
    })
}

fn mm(v: &Value) -> String {
    v.as_f64().map_or("infinity".into(), |x| format!("{:.3} mm", x * 1e3))
}

/// Human-readable lines of a summary.
pub fn text(s: &Value) -> String {
    let deg = |v: &Value| v.as_f64().map_or("-".into(), |x| format!("{:.3} deg", x.to_degrees()));
    let r = &s["angular_resolution_rad"];
    let mut out = format!(
        "{}\n  central depth plane  {} ({} image), magnification {}\n  field of view        {} (viewing angle {}, array from pupil {})\n  angular resolution   {} limited by {} ({:.1} PPD; CDP voxel {}, diffraction {})\n  eyebox               {} (one lens's viewing zone {})\n  depth of field       {}\n  LUT, {} layers       {:.2} MB\n",
        s["system"].as_str().unwrap_or(""),
        mm(&s["cdp_z_m"]),
        s["mode"].as_str().unwrap_or(""),
        s["magnification"].as_f64().map_or("-".into(), |m| format!("{m:.3}")),
        deg(&s["fov_rad"]),
        deg(&s["fov"]["viewing_angle_rad"]),
        deg(&s["fov"]["array_subtense_x_rad"]),
        deg(&r["limiting"]),
        s["resolution_limited_by"].as_str().unwrap_or(""),
        s["pixels_per_degree"].as_f64().unwrap_or(f64::NAN),
        deg(&r["geometric"]),
        deg(&r["diffraction"]),
        mm(&s["eyebox_m"]),
        mm(&s["viewing_zone_m"]),
        if s["depth_of_field_m"][0].is_null() {
            "none (the central depth plane is at or behind the eye)".to_string()
        } else {
            format!("{} to {} from the array", mm(&s["depth_of_field_m"][0]), mm(&s["depth_of_field_m"][1]))
        },
        s["lut_layers"],
        s["lut_bytes"].as_f64().unwrap_or(0.0) / 1e6,
    );
    for w in s["warnings"].as_array().into_iter().flatten() {
        out += &format!("  warning: {}\n", w.as_str().unwrap_or(""));
    }
    out
}

/// Run `metaii system`.
pub fn run(a: Args) -> Result<()> {
    if a.layers == 0 || a.layers > 64 {
        return Err(crate::bad_input(format!("--layers: expected 1 to 64, got {}", a.layers)));
    }
    let (sys, source) = resolve(&a)?;
    let s = summary(&sys, &source, a.layers);
    if a.json {
        print_json(&s)
    } else {
        print!("{}", text(&s));
        Ok(())
    }
}

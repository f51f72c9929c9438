//! `metaii rcwa`: one nanopillar cell solved by RCWA (DESIGN.md's contract).

use crate::bad_input;
use crate::inputs::{finish, quantity};
use anyhow::Result;
use metalens_sim::rcwa::{Incidence, Layer, Shape, Stack, solve};
use num_complex::Complex64;
use optics_core::units::Dimension;
use serde_json::json;
use std::time::Instant;

/// Pillar cross-section.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum PillarShape {
    /// A square pillar of side `--width`.
    Square,
    /// A circular pillar of diameter `--width`.
    Circle,
}

/// Fourier factorisation rule.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Factorization {
    /// Laurent's rule (the permittivity's convolution matrix).
    Laurent,
    /// Li's inverse rule (not yet implemented: refused).
    Li,
}

/// Arguments of `metaii rcwa`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Lattice period (square lattice).
    #[arg(long, default_value = "416nm", allow_hyphen_values = true)]
    pub period: String,
    /// Pillar height.
    #[arg(long, default_value = "500nm", allow_hyphen_values = true)]
    pub height: String,
    /// Pillar width (side or diameter).
    #[arg(long, allow_hyphen_values = true)]
    pub width: String,
    /// Pillar cross-section.
    #[arg(long, value_enum, default_value_t = PillarShape::Square)]
    pub shape: PillarShape,
    /// Pillar refractive index (resin).
    #[arg(long, default_value_t = 1.9, allow_hyphen_values = true)]
    pub n_pillar: f64,
    /// Substrate refractive index (glass; light comes from it).
    #[arg(long, default_value_t = 1.46, allow_hyphen_values = true)]
    pub n_substrate: f64,
    /// Vacuum wavelength.
    #[arg(long, default_value = "547nm", allow_hyphen_values = true)]
    pub wavelength: String,
    /// Total retained orders (circular truncation, as S4's NumG).
    #[arg(long, default_value_t = 97)]
    pub harmonics: usize,
    /// Fourier factorisation rule.
    #[arg(long, value_enum, default_value_t = Factorization::Laurent)]
    pub factorization: Factorization,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Run `metaii rcwa`.
pub fn run(a: Args) -> Result<()> {
    let t0 = Instant::now();
    if a.factorization == Factorization::Li {
        return Err(bad_input("--factorization li: Li's inverse rule is not implemented yet (issue 7); use laurent"));
    }
    let period = quantity("--period", &a.period, Dimension::Length)?;
    let height = quantity("--height", &a.height, Dimension::Length)?;
    let width = quantity("--width", &a.width, Dimension::Length)?;
    let lambda = quantity("--wavelength", &a.wavelength, Dimension::Length)?;
    if !(a.n_pillar.is_finite() && a.n_pillar > 0.0) {
        return Err(bad_input(format!("--n-pillar: expected a finite index > 0, got {}", a.n_pillar)));
    }
    if !(a.n_substrate.is_finite() && a.n_substrate > 0.0) {
        return Err(bad_input(format!("--n-substrate: expected a finite index > 0, got {}", a.n_substrate)));
    }
    if !(width.is_finite() && width >= 0.0 && width <= period) {
        return Err(bad_input(format!("--width: expected a width between 0 and the period ({period:.4e} m), got {width:.4e} m")));
    }
    let shape = match a.shape {
        PillarShape::Square => Shape::Rectangle { wx: width, wy: width },
        PillarShape::Circle => Shape::Ellipse { dx: width, dy: width },
    };
    let air = Complex64::new(1.0, 0.0);
    let cell = |pillar: bool| Stack {
        period: (period, period),
        incident_index: a.n_substrate,
        exit_index: 1.0,
        layers: vec![if pillar {
            Layer::patterned(height, air, shape, Complex64::new(a.n_pillar, 0.0))
        } else {
            Layer::uniform(height, air)
        }],
    };
    let inc = Incidence::normal_x(lambda);
    let s = solve(&cell(true), &inc, a.harmonics).map_err(bad_input)?;
    let empty = solve(&cell(false), &inc, a.harmonics).map_err(bad_input)?;
    let t = s.t00[0];
    let phase = (t / empty.t00[0]).arg();
    let v = json!({
        "t00_re": t.re, "t00_im": t.im, "t00_power": s.t00_power, "phase_rad": phase, "r_total": s.r_total, "t_total": s.t_total,
        "orders": s.orders.len(), "factorization": "laurent", "seconds": t0.elapsed().as_secs_f64(),
        "convention": "light from the substrate at normal incidence, x-polarised, into air; phase_rad = arg(t00) against the cell without the pillar, positive = more delay (exp(-i omega t))",
    });
    finish(a.json, &v, &[], || {
        format!(
            "{:?} pillar {:.1} nm wide, {:.1} nm tall, period {:.1} nm, {:.1} nm, {} orders (Laurent): T00 {:.4}, phase {:+.4} rad, R {:.4}, T {:.4} ({:.3} s)",
            a.shape,
            width * 1e9,
            height * 1e9,
            period * 1e9,
            lambda * 1e9,
            s.orders.len(),
            s.t00_power,
            phase,
            s.r_total,
            s.t_total,
            t0.elapsed().as_secs_f64()
        )
    })
}

//! Lens and array design: the phase a metalens imposes, sampled as a [`Field`], and the array of lenses with
//! a seeded fabrication-variation model.
//!
//! The lens is the hyperbolic (aberration-free on axis) phase of the conventions,
//! `phi(x, y) = -k_d (sqrt(x^2 + y^2 + f^2) - f)` at the design wavelength `lambda_d`, which a metasurface
//! realises modulo 2 pi as a delay `phi_w = phi mod 2 pi` in `[0, 2 pi)`. At another wavelength `lambda` the
//! same structure delays by `phi_w lambda_d / lambda` (a fixed optical path, the dispersion model of a
//! diffractive lens: Sweeney & Sommargren, Appl. Opt. 34, 2469 (1995)), so the first-order focus moves to
//! `f lambda_d / lambda` and some light goes to other orders. At the design wavelength the wrapping changes
//! nothing.

use crate::Error;
use num_complex::Complex64;
use optics_core::{Field, Grid};
use rand::{Rng, SeedableRng};
use rayon::prelude::*;

/// The metasurface lattice of the paper (416 nm, rectangular): the cell on which a realised (quantised or
/// pillar) phase is constant ([`ii_system::paper::LATTICE`]).
pub const PAPER_LATTICE: f64 = ii_system::paper::LATTICE;

/// Shape of a lens aperture: the display-system model's [`ii_system::Aperture`] (one type for every crate).
pub use ii_system::Aperture as ApertureShape;

/// A discrete pillar set realising the phase: level `k` of `L` is meant to delay `2 pi k / L` at the design
/// wavelength, and each level's real transmission (amplitude and phase, relative to the bare substrate) is
/// known per wavelength, from RCWA ([`crate::library`]) or imported.
#[derive(Clone, Debug, PartialEq)]
pub struct PillarSet {
    /// Pillar width of each level, metres.
    pub widths: Vec<f64>,
    /// Per wavelength (metres): the complex transmission of each level relative to the empty cell.
    pub transmissions: Vec<(f64, Vec<Complex64>)>,
}

impl PillarSet {
    /// Number of levels.
    pub fn levels(&self) -> usize {
        self.widths.len()
    }

    /// The levels' transmissions at `wavelength` (which must be one the set was solved at, to 1e-9 relative).
    pub fn at(&self, wavelength: f64) -> Result<&[Complex64], Error> {
        self.transmissions.iter().find(|(l, _)| (l / wavelength - 1.0).abs() < 1e-9).map(|(_, t)| t.as_slice()).ok_or_else(|| {
            let have: Vec<String> = self.transmissions.iter().map(|(l, _)| format!("{:.1} nm", l * 1e9)).collect();
            Error::invalid(
                "pillar library wavelength",
                format!("one of the library's wavelengths ({}), got {:.1} nm", have.join(", "), wavelength * 1e9),
                "",
            )
        })
    }

    /// Check the set: at least 2 levels, every wavelength with one finite transmission per level.
    pub fn validate(&self) -> Result<(), Error> {
        let bad = |expected: String| Err(Error::invalid("pillar set", expected, ""));
        if self.widths.len() < 2 {
            return bad(format!("at least 2 levels, got {}", self.widths.len()));
        }
        for (l, t) in &self.transmissions {
            if t.len() != self.widths.len() || t.iter().any(|c| !(c.re.is_finite() && c.im.is_finite())) {
                return bad(format!("{} finite transmissions at {:.1} nm", self.widths.len(), l * 1e9));
            }
        }
        Ok(())
    }
}

/// One complex transmission per lattice cell, at one wavelength: a lens whose cells are chosen one by one
/// rather than by a rule of the design phase (an optimised assignment, or one polarisation of a birefringent
/// pillar lens, each cell's pillar chosen for a pair of phases).
#[derive(Clone, Debug, PartialEq)]
pub struct CellMap {
    /// The wavelength the transmissions hold at, metres (the only one the map can be simulated at).
    pub wavelength: f64,
    /// The integer coordinates `(i, j)` of the cell in column 0 and row 0; cell `(i, j)` is centred at
    /// `((i + 1/2) a, (j + 1/2) a)` from the lens centre.
    pub first: (i64, i64),
    /// `t[[j - first.1, i - first.0]]`: rows run along y, columns along x. Cells outside it transmit nothing.
    pub t: ndarray::Array2<Complex64>,
}

impl CellMap {
    /// The transmission of cell `(i, j)` (zero outside the map).
    pub fn at(&self, i: i64, j: i64) -> Complex64 {
        let (c, r) = (i - self.first.0, j - self.first.1);
        let (rows, cols) = self.t.dim();
        if c < 0 || r < 0 || c as usize >= cols || r as usize >= rows {
            return Complex64::new(0.0, 0.0);
        }
        self.t[[r as usize, c as usize]]
    }

    /// Check the map: a finite positive wavelength, at least one cell, finite transmissions.
    pub fn validate(&self) -> Result<(), Error> {
        if !(self.wavelength.is_finite() && self.wavelength > 0.0) {
            return Err(Error::invalid("cell map wavelength", "a finite value > 0 m", format!("{}", self.wavelength)));
        }
        if self.t.is_empty() {
            return Err(Error::invalid("cell map", "at least one cell", ""));
        }
        if let Some(((r, c), v)) = self.t.indexed_iter().find(|(_, v)| !(v.re.is_finite() && v.im.is_finite())) {
            return Err(Error::invalid("cell map", "finite transmissions", format!("{v} at row {r}, column {c}")));
        }
        Ok(())
    }
}

/// How the lens phase is realised.
#[derive(Clone, Debug, PartialEq)]
pub enum PhaseModel {
    /// The continuous hyperbolic phase.
    Ideal,
    /// The wrapped phase rounded to `levels` equally spaced values per lattice cell (constant over each cell
    /// of the lattice, as a metasurface of `levels` pillar types realises it).
    Quantized {
        /// Number of phase levels over 2 pi (>= 2).
        levels: usize,
    },
    /// The wrapped phase rounded to the set's levels per lattice cell, each cell transmitting its pillar's
    /// RCWA transmission at the simulated wavelength (amplitude and real phase, not the ideal level).
    Pillars(std::sync::Arc<PillarSet>),
    /// Every cell's transmission given ([`CellMap`]), at the map's wavelength only; the aperture still
    /// clips the cells it straddles, as for the other models.
    Cells(std::sync::Arc<CellMap>),
}

impl PhaseModel {
    /// The number of discrete levels, if the phase is discrete.
    pub fn levels(&self) -> Option<usize> {
        match self {
            PhaseModel::Ideal => None,
            PhaseModel::Quantized { levels } => Some(*levels),
            PhaseModel::Pillars(set) => Some(set.levels()),
            PhaseModel::Cells(_) => None,
        }
    }

    /// A short description for reports.
    pub fn describe(&self) -> String {
        match self {
            PhaseModel::Ideal => "ideal".into(),
            PhaseModel::Quantized { levels } => format!("quantized ({levels} levels)"),
            PhaseModel::Pillars(set) => format!(
                "pillar library ({} levels: {} nm)",
                set.levels(),
                set.widths.iter().map(|w| format!("{:.0}", w * 1e9)).collect::<Vec<_>>().join(", ")
            ),
            PhaseModel::Cells(map) => {
                let (rows, cols) = map.t.dim();
                format!("cell map ({cols} x {rows} cells at {:.1} nm)", map.wavelength * 1e9)
            }
        }
    }
}

/// One metalens.
#[derive(Clone, Debug, PartialEq)]
pub struct LensDesign {
    /// Aperture side (square) or diameter (circle), metres.
    pub width: f64,
    /// Aperture shape.
    pub shape: ApertureShape,
    /// Focal length at the design wavelength, metres.
    pub focal_length: f64,
    /// Design wavelength, metres.
    pub design_wavelength: f64,
    /// How the phase is realised.
    pub model: PhaseModel,
    /// Metasurface lattice constant (cell of a realised phase), metres.
    pub lattice: f64,
}

impl LensDesign {
    /// The paper's lens: 460 um square, f = 5.8 mm at 547 nm, ideal phase, 416 nm lattice.
    pub fn paper() -> Self {
        LensDesign {
            width: ii_system::paper::LENS_PITCH,
            shape: ApertureShape::Square,
            focal_length: ii_system::paper::FOCAL_LENGTH,
            design_wavelength: ii_system::paper::DESIGN_WAVELENGTH,
            model: PhaseModel::Ideal,
            lattice: PAPER_LATTICE,
        }
    }

    /// Check every parameter, naming the first bad one.
    pub fn validate(&self) -> Result<(), Error> {
        for (name, v) in [
            ("aperture width", self.width),
            ("focal length", self.focal_length),
            ("design wavelength", self.design_wavelength),
            ("lattice", self.lattice),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::invalid(name, "a finite value > 0 m", format!("{v}")));
            }
        }
        if let PhaseModel::Quantized { levels } = self.model
            && levels < 2
        {
            return Err(Error::invalid("levels", "at least 2 phase levels", format!("{levels}")));
        }
        match &self.model {
            PhaseModel::Pillars(set) => set.validate()?,
            PhaseModel::Cells(map) => map.validate()?,
            _ => {}
        }
        Ok(())
    }

    /// Half the aperture's largest extent from its centre (the half-diagonal of a square).
    pub fn half_extent(&self) -> f64 {
        match self.shape {
            ApertureShape::Square => self.width / 2.0 * std::f64::consts::SQRT_2,
            ApertureShape::Circle => self.width / 2.0,
        }
    }

    /// Largest direction sine of the first-order light at `wavelength`: the marginal ray of the aperture's
    /// largest extent towards the focus `f lambda_d / lambda`.
    pub fn na(&self, wavelength: f64) -> f64 {
        let rho = self.half_extent();
        let f = self.focal_length_at(wavelength);
        rho / (rho * rho + f * f).sqrt()
    }

    /// First-order focal length at `wavelength` (`f lambda_d / lambda`, the diffractive-lens dispersion:
    /// a metalens is diffractive whatever the system file says, since its wrapped phase is what is simulated).
    pub fn focal_length_at(&self, wavelength: f64) -> f64 {
        ii_system::Dispersion::Diffractive.focal_length(self.focal_length, self.design_wavelength, wavelength)
    }

    /// The metalens of a display system, with the phase realised by `model` on the system's lattice.
    pub fn of(sys: &ii_system::System, model: PhaseModel) -> Self {
        LensDesign {
            width: sys.aperture_width,
            shape: sys.aperture,
            focal_length: sys.focal_length,
            design_wavelength: sys.design_wavelength,
            model,
            lattice: sys.lattice,
        }
    }

    /// Area of the aperture, square metres.
    pub fn area(&self) -> f64 {
        match self.shape {
            ApertureShape::Square => self.width * self.width,
            ApertureShape::Circle => std::f64::consts::PI * self.width * self.width / 4.0,
        }
    }

    /// Whether the lattice matters for this lens at `wavelength`: a quantised phase is constant per cell, and
    /// away from the design wavelength the wrapped phase's 2 pi jumps no longer vanish, so both must be
    /// sampled at the lattice; the ideal phase at the design wavelength is smooth and needs only its bandwidth.
    pub fn needs_lattice(&self, wavelength: f64) -> bool {
        self.model.levels().is_some()
            || matches!(self.model, PhaseModel::Cells(_))
            || (wavelength / self.design_wavelength - 1.0).abs() > 1e-9
    }

    /// The design delay (radians in `[0, 2 pi)`) at `(x, y)` relative to the lens centre, as realised by the
    /// model: continuous, or the value at the centre of the lattice cell rounded to the nearest level.
    pub fn delay(&self, x: f64, y: f64) -> f64 {
        let two_pi = 2.0 * std::f64::consts::PI;
        if let PhaseModel::Cells(map) = &self.model {
            let a = self.lattice;
            return map.at((x / a).floor() as i64, (y / a).floor() as i64).arg().rem_euclid(two_pi);
        }
        match self.model.levels() {
            None => self.wrapped(x, y),
            Some(levels) => self.level(x, y, levels) as f64 * two_pi / levels as f64,
        }
    }

    /// The wrapped design delay at `(x, y)`, radians in `[0, 2 pi)`.
    fn wrapped(&self, x: f64, y: f64) -> f64 {
        let two_pi = 2.0 * std::f64::consts::PI;
        let kd = two_pi / self.design_wavelength;
        let f = self.focal_length;
        (-kd * ((x * x + y * y + f * f).sqrt() - f)).rem_euclid(two_pi)
    }

    /// The level (of `levels`) whose delay is nearest the wrapped delay at the centre of the lattice cell
    /// holding `(x, y)`.
    fn level(&self, x: f64, y: f64, levels: usize) -> usize {
        let a = self.lattice;
        let (cx, cy) = (((x / a).floor() + 0.5) * a, ((y / a).floor() + 0.5) * a);
        let step = 2.0 * std::f64::consts::PI / levels as f64;
        ((self.wrapped(cx, cy) / step).round() as usize) % levels
    }

    /// The level (of `levels`) of lattice cell `(i, j)`, the cell centred at `((i + 1/2) a, (j + 1/2) a)` from
    /// the lens centre, as [`LensDesign::field`] realises it; `None` for a cell whose centre lies outside the
    /// aperture (a layout places a pillar only where the cell's centre is inside).
    pub fn cell_level(&self, i: i64, j: i64, levels: usize) -> Option<usize> {
        let a = self.lattice;
        let (cx, cy) = ((i as f64 + 0.5) * a, (j as f64 + 0.5) * a);
        let h = self.width / 2.0;
        let inside = match self.shape {
            ApertureShape::Square => cx.abs() <= h && cy.abs() <= h,
            ApertureShape::Circle => cx * cx + cy * cy <= h * h,
        };
        inside.then(|| self.level(cx, cy, levels))
    }

    /// Whether lattice cell `(i, j)` lies wholly inside the aperture (a layout's rule: a pillar is placed only in
    /// a whole cell, so the cells of neighbouring lenses never overlap; the field model instead counts a cell
    /// straddling the edge by the part of it inside).
    pub fn cell_inside(&self, i: i64, j: i64) -> bool {
        let a = self.lattice;
        let (cx, cy) = ((i as f64 + 0.5) * a, (j as f64 + 0.5) * a);
        let h = self.width / 2.0 * (1.0 + 1e-12);
        match self.shape {
            ApertureShape::Square => cx.abs() + a / 2.0 <= h && cy.abs() + a / 2.0 <= h,
            ApertureShape::Circle => (cx * cx + cy * cy).sqrt() + a * std::f64::consts::FRAC_1_SQRT_2 <= h,
        }
    }

    /// The cell indices along each axis that can hold a cell of the aperture: `-n..n` with `n = ceil(w / 2a)`.
    pub fn cell_range(&self) -> std::ops::Range<i64> {
        let n = (self.width / (2.0 * self.lattice)).ceil() as i64;
        -n..n
    }

    /// Fraction of the square cell of side `dx` centred at `(x, y)` that lies inside the aperture, so that a
    /// sampled aperture keeps its area and centroid at any pitch (a hard edge is not moved by sampling).
    fn cover(&self, x: f64, y: f64, dx: f64) -> f64 {
        let h = self.width / 2.0;
        match self.shape {
            ApertureShape::Square => {
                let c = |u: f64| ((h - u.abs()) / dx + 0.5).clamp(0.0, 1.0);
                c(x) * c(y)
            }
            // The edge is locally straight at the scale of a cell: the signed distance gives the fraction.
            ApertureShape::Circle => ((h - (x * x + y * y).sqrt()) / dx + 0.5).clamp(0.0, 1.0),
        }
    }

    /// The transmitted field of a unit-amplitude normally incident plane wave of `wavelength`, on a square
    /// grid of `n` samples of pitch `dx` centred on the lens. `phase_error` adds a per-lattice-cell delay
    /// error (radians, indexed by the cell's integer coordinates) for fabrication variation.
    pub fn field(&self, wavelength: f64, n: usize, dx: f64, phase_error: Option<&CellPhaseError>) -> Result<Field, Error> {
        self.validate()?;
        if !(wavelength.is_finite() && wavelength > 0.0) {
            return Err(Error::invalid("wavelength", "a finite value > 0 m", format!("{wavelength}")));
        }
        let grid = Grid::square(n, dx)?;
        let scale = self.design_wavelength / wavelength;
        let a = self.lattice;
        let (xs, ys) = (grid.xs(), grid.ys());
        let pillars = match &self.model {
            PhaseModel::Pillars(set) => Some((set.at(wavelength)?, set.levels())),
            _ => None,
        };
        let cells = match &self.model {
            PhaseModel::Cells(map) if (map.wavelength / wavelength - 1.0).abs() < 1e-9 => Some(map),
            PhaseModel::Cells(map) => {
                return Err(Error::invalid(
                    "wavelength",
                    format!("the cell map's {:.1} nm (its transmissions hold there only)", map.wavelength * 1e9),
                    format!("{:.1} nm", wavelength * 1e9),
                ));
            }
            _ => None,
        };
        let sample = |x: f64, y: f64| {
            let c = self.cover(x, y, dx);
            if c == 0.0 {
                return Complex64::new(0.0, 0.0);
            }
            let error = phase_error.map_or(0.0, |e| e.at((x / a).floor() as i64, (y / a).floor() as i64));
            match (pillars, cells) {
                // The pillar's own transmission at this wavelength (its dispersion is in the library).
                (Some((t, levels)), _) => c * t[self.level(x, y, levels)] * Complex64::from_polar(1.0, error * scale),
                (None, Some(map)) => c * map.at((x / a).floor() as i64, (y / a).floor() as i64) * Complex64::from_polar(1.0, error * scale),
                (None, None) => Complex64::from_polar(c, (self.delay(x, y) + error) * scale),
            }
        };
        // Rows in parallel, written in place: a lattice-sampled lens is millions of samples.
        let mut data = ndarray::Array2::<Complex64>::zeros((n, n));
        data.axis_iter_mut(ndarray::Axis(0)).into_par_iter().zip(ys.par_iter()).for_each(|(mut row, &y)| {
            for (v, &x) in row.iter_mut().zip(&xs) {
                *v = sample(x, y);
            }
        });
        Ok(Field::new(data, grid, wavelength)?)
    }

    /// The ideal lens's field at `wavelength` as its diffraction orders `-orders..=orders`.
    ///
    /// Away from the design wavelength the wrapped delay `theta` in `[0, 2 pi)` transmits
    /// `exp(i alpha theta)`, with `alpha = lambda_d / lambda`. That is a periodic function of `theta`. Its
    /// Fourier series is a sum of smooth lenses, `sum_m c_m exp(i m theta)`, with
    /// `c_m = exp(i pi (alpha - m)) sinc(alpha - m)`. Order `m` focuses at `f lambda_d / (m lambda)` (Sweeney
    /// & Sommargren, "Harmonic diffractive lenses", Appl. Opt. 34, 2469 (1995), eq. 5). Each order is smooth,
    /// with local direction sines up to `|m|` times the first order's.
    ///
    /// The truncated sum can therefore be sampled at the pitch its highest order needs, instead of at the
    /// lattice that the wrapped phase's jumps need. What is left out is the orders beyond `orders`
    /// (`sum |c_m|^2` of them, [`LensDesign::order_power`]). At the design wavelength `c_1 = 1` and the rest
    /// vanish. Refused for any model but the ideal one: a quantised or pillar lens snaps its zones to the
    /// lattice's cells, which this expansion does not see.
    pub fn field_orders(&self, wavelength: f64, n: usize, dx: f64, orders: usize) -> Result<Field, Error> {
        self.validate()?;
        if !matches!(self.model, PhaseModel::Ideal) {
            return Err(Error::invalid(
                "lens model",
                "the ideal phase for the diffraction-order expansion",
                format!("{:?}", self.model.levels()),
            ));
        }
        if !(wavelength.is_finite() && wavelength > 0.0) {
            return Err(Error::invalid("wavelength", "a finite value > 0 m", format!("{wavelength}")));
        }
        let grid = Grid::square(n, dx)?;
        let m = orders as i64;
        let c: Vec<Complex64> = (-m..=m).map(|k| order_coefficient(self.design_wavelength / wavelength, k)).collect();
        let (xs, ys) = (grid.xs(), grid.ys());
        let sample = |x: f64, y: f64| {
            let cover = self.cover(x, y, dx);
            if cover == 0.0 {
                return Complex64::new(0.0, 0.0);
            }
            let z = Complex64::from_polar(1.0, self.wrapped(x, y));
            // sum_k c_k z^k by Horner's rule in z, from z^-m.
            let acc = c.iter().rev().fold(Complex64::new(0.0, 0.0), |acc, ck| acc * z + ck);
            cover * acc * z.powi(-(m as i32))
        };
        let data: Vec<Complex64> = ys.par_iter().flat_map_iter(|&y| xs.iter().map(move |&x| sample(x, y))).collect();
        let data = ndarray::Array2::from_shape_vec((n, n), data).map_err(|e| Error::invalid("grid", e.to_string(), ""))?;
        Ok(Field::new(data, grid, wavelength)?)
    }

    /// The power (of the transmitted) in diffraction orders `-orders..=orders` of the ideal lens at
    /// `wavelength`: `sum |c_m|^2` ([`LensDesign::field_orders`]).
    pub fn order_power(&self, wavelength: f64, orders: usize) -> f64 {
        let m = orders as i64;
        (-m..=m).map(|k| order_coefficient(self.design_wavelength / wavelength, k).norm_sqr()).sum()
    }
}

/// `c_m = exp(i pi (alpha - m)) sinc(alpha - m)`, the amplitude of diffraction order `m` of a wrapped phase
/// `alpha theta` ([`LensDesign::field_orders`]).
pub fn order_coefficient(alpha: f64, m: i64) -> Complex64 {
    let x = alpha - m as f64;
    let sinc = if x.abs() < 1e-12 { 1.0 } else { (std::f64::consts::PI * x).sin() / (std::f64::consts::PI * x) };
    Complex64::from_polar(sinc, std::f64::consts::PI * x)
}

/// A seeded per-cell delay error: independent normal values of standard deviation `sigma` radians per
/// lattice cell, generated from `(seed, cell)` so that any sampling of the lens sees the same cells.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CellPhaseError {
    /// Standard deviation, radians.
    pub sigma: f64,
    /// Seed (one per lens).
    pub seed: u64,
}

impl CellPhaseError {
    /// The error of cell `(i, j)`.
    pub fn at(&self, i: i64, j: i64) -> f64 {
        // SplitMix64 of the cell index and seed: a cheap, well-mixed, reproducible per-cell stream.
        let mut z = self.seed ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (j as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
        let mut next = || {
            z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut x = z;
            x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((x ^ (x >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        };
        // Box-Muller from two uniforms in (0, 1].
        let (u1, u2) = (1.0 - next(), next());
        self.sigma * (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

/// Fabrication variation of an array: relative focal-length error per lens and delay error per lattice cell
/// (the phase equivalent of a pillar-width error; with the pillar library it maps through the library's
/// slope), both normal and seeded.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Variation {
    /// Standard deviation of each lens's focal length, relative (0.01 = 1 %).
    pub focal_sigma: f64,
    /// Standard deviation of each lattice cell's delay, radians.
    pub phase_sigma: f64,
    /// Seed of the whole array.
    pub seed: u64,
}

impl Variation {
    /// No variation: every lens is the design.
    pub fn none() -> Self {
        Variation { focal_sigma: 0.0, phase_sigma: 0.0, seed: 0 }
    }

    /// True when lenses can differ.
    pub fn is_some(&self) -> bool {
        self.focal_sigma > 0.0 || self.phase_sigma > 0.0
    }
}

/// A lens of an array as built: its position and its own design.
#[derive(Clone, Debug, PartialEq)]
pub struct LensInstance {
    /// Column (a, along x) and row (b, along y, 0 at the bottom) in the array.
    pub index: (usize, usize),
    /// Centre, metres (the conventions' lens centres).
    pub centre: (f64, f64),
    /// This lens's design (focal length with its error applied).
    pub design: LensDesign,
    /// Its per-cell delay error, if any.
    pub phase_error: Option<CellPhaseError>,
}

/// A rectangular array of lenses.
#[derive(Clone, Debug, PartialEq)]
pub struct ArrayDesign {
    /// The nominal lens.
    pub lens: LensDesign,
    /// Lens pitch, metres.
    pub pitch: f64,
    /// Lens count (Mx, My).
    pub count: (usize, usize),
}

impl ArrayDesign {
    /// The paper's 4 x 4 array of 460 um lenses.
    pub fn paper() -> Self {
        ArrayDesign { lens: LensDesign::paper(), pitch: 460e-6, count: (4, 4) }
    }

    /// Check the array: a valid lens, a positive pitch, an aperture that fits in its cell, and lenses.
    pub fn validate(&self) -> Result<(), Error> {
        self.lens.validate()?;
        if !(self.pitch.is_finite() && self.pitch > 0.0) {
            return Err(Error::invalid("lens pitch", "a finite value > 0 m", format!("{}", self.pitch)));
        }
        if self.lens.width > self.pitch * (1.0 + 1e-12) {
            return Err(Error::invalid(
                "aperture width",
                format!("at most the lens pitch {:.4e} m (lenses would overlap), got {:.4e} m", self.pitch, self.lens.width),
                "",
            ));
        }
        if self.count.0 == 0 || self.count.1 == 0 {
            return Err(Error::invalid("lens count", "at least 1 x 1", format!("{:?}", self.count)));
        }
        Ok(())
    }

    /// Every lens as built under `variation` (row-major from the bottom-left lens). Without variation all are
    /// the nominal design.
    pub fn lenses(&self, variation: &Variation) -> Result<Vec<LensInstance>, Error> {
        self.validate()?;
        for (name, v) in [("focal sigma", variation.focal_sigma), ("phase sigma", variation.phase_sigma)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::invalid(name, "a finite value >= 0", format!("{v}")));
            }
        }
        let (mx, my) = self.count;
        let mut rng = rand::rngs::StdRng::seed_from_u64(variation.seed);
        let mut out = Vec::with_capacity(mx * my);
        for b in 0..my {
            for a in 0..mx {
                let centre = ((a as f64 + 0.5 - mx as f64 / 2.0) * self.pitch, (b as f64 + 0.5 - my as f64 / 2.0) * self.pitch);
                // Always draw, so lens (a, b) gets the same values whatever the sigmas.
                let (u1, u2): (f64, f64) = (1.0 - rng.r#gen::<f64>(), rng.r#gen::<f64>());
                let normal = (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos();
                let seed: u64 = rng.r#gen();
                let mut design = self.lens.clone();
                design.focal_length *= 1.0 + variation.focal_sigma * normal;
                if design.focal_length.is_nan() || design.focal_length <= 0.0 {
                    return Err(Error::invalid(
                        "focal sigma",
                        format!("a spread that keeps every focal length > 0 (lens {a},{b} drew {:.4e} m)", design.focal_length),
                        "",
                    ));
                }
                let phase_error = (variation.phase_sigma > 0.0).then_some(CellPhaseError { sigma: variation.phase_sigma, seed });
                out.push(LensInstance { index: (a, b), centre, design, phase_error });
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_delay_is_the_wrapped_hyperbolic_phase_and_quantises_to_its_levels() {
        let d = LensDesign::paper();
        let two_pi = 2.0 * std::f64::consts::PI;
        let (x, y) = (123e-6, -45e-6);
        let phi = -two_pi / d.design_wavelength * ((x * x + y * y + d.focal_length * d.focal_length).sqrt() - d.focal_length);
        let w = d.delay(x, y);
        assert!((0.0..two_pi).contains(&w));
        // Equal modulo 2 pi.
        assert!(((w - phi) / two_pi - ((w - phi) / two_pi).round()).abs() < 1e-9);
        let q = LensDesign { model: PhaseModel::Quantized { levels: 8 }, ..d };
        let v = q.delay(x, y);
        let level = v / (two_pi / 8.0);
        assert!((level - level.round()).abs() < 1e-12, "{level}");
        // Constant over a lattice cell.
        let a = d.lattice;
        let (cx, cy) = (((x / a).floor() + 0.1) * a, ((y / a).floor() + 0.9) * a);
        assert_eq!(q.delay(cx, cy), v);
        assert!(LensDesign { model: PhaseModel::Quantized { levels: 1 }, ..d }.validate().is_err());
    }

    /// A cell map holding the quantised lens's own transmissions samples to the same field, bit for bit, and
    /// refuses any other wavelength.
    #[test]
    fn a_cell_map_of_the_quantised_lens_is_the_quantised_lens() {
        let q = LensDesign { width: 12e-6, focal_length: 40e-6, model: PhaseModel::Quantized { levels: 8 }, ..LensDesign::paper() };
        let range = q.cell_range();
        let n = range.clone().count();
        let mut t = ndarray::Array2::zeros((n, n));
        // Every cell of the range, those straddling the aperture's edge included (the field counts their part
        // inside): the quantised delay at the cell's centre.
        let a = q.lattice;
        for (r, j) in range.clone().enumerate() {
            for (c, i) in range.clone().enumerate() {
                t[[r, c]] = Complex64::from_polar(1.0, q.delay((i as f64 + 0.5) * a, (j as f64 + 0.5) * a));
            }
        }
        let map = CellMap { wavelength: q.design_wavelength, first: (range.start, range.start), t };
        let m = LensDesign { model: PhaseModel::Cells(std::sync::Arc::new(map)), ..q.clone() };
        for (samples, dx) in [(64, q.lattice / 2.0), (40, q.lattice)] {
            let a = q.field(q.design_wavelength, samples, dx, None).unwrap();
            let b = m.field(q.design_wavelength, samples, dx, None).unwrap();
            assert!(a.data.iter().zip(&b.data).all(|(u, v)| u.re.to_bits() == v.re.to_bits() && u.im.to_bits() == v.im.to_bits()));
            assert!(a.data.iter().any(|u| u.norm() > 0.0));
        }
        assert!(m.needs_lattice(q.design_wavelength) && m.model.describe().starts_with("cell map"));
        let e = m.field(630e-9, 64, q.lattice, None).unwrap_err().to_string();
        assert!(e.contains("cell map's 547.0 nm"), "{e}");
    }

    #[test]
    fn the_sampled_aperture_keeps_its_area_at_any_pitch() {
        for shape in [ApertureShape::Square, ApertureShape::Circle] {
            let d = LensDesign { shape, ..LensDesign::paper() };
            for dx in [3.7e-6, 2.9e-6, 1.3e-6] {
                let n = (d.width / dx) as usize + 4;
                let f = d.field(d.design_wavelength, n, dx, None).unwrap();
                let area: f64 = f.data.iter().map(|v| v.norm()).sum::<f64>() * dx * dx;
                // Square: exact. Circle: the straight-edge approximation errs by ~ dx^2 / (R^2) relative.
                let tol = if shape == ApertureShape::Square { 1e-12 } else { (dx / (d.width / 2.0)).powi(2) };
                assert!((area / d.area() - 1.0).abs() < tol, "{shape:?} {dx}: {area} vs {}", d.area());
            }
        }
    }

    #[test]
    fn arrays_refuse_overlapping_lenses_and_vary_reproducibly() {
        let mut a = ArrayDesign::paper();
        let lenses = a.lenses(&Variation::none()).unwrap();
        assert_eq!(lenses.len(), 16);
        assert!(lenses.iter().all(|l| l.design == a.lens && l.phase_error.is_none()));
        assert!((lenses[0].centre.0 + 690e-6).abs() < 1e-18 && (lenses[0].centre.1 + 690e-6).abs() < 1e-18);
        let v = Variation { focal_sigma: 0.01, phase_sigma: 0.1, seed: 7 };
        let l1 = a.lenses(&v).unwrap();
        let l2 = a.lenses(&v).unwrap();
        assert_eq!(l1, l2, "same seed, same array");
        let fs: Vec<f64> = l1.iter().map(|l| l.design.focal_length).collect();
        let mean = fs.iter().sum::<f64>() / 16.0;
        let sd = (fs.iter().map(|f| (f - mean).powi(2)).sum::<f64>() / 15.0).sqrt() / mean;
        // 16 draws of sigma 1 %: the sample spread lies within a factor 2 of it with overwhelming probability.
        assert!(sd > 0.005 && sd < 0.02, "{sd}");
        let e = l1[3].phase_error.unwrap();
        assert_eq!(e.at(5, -9), e.at(5, -9));
        assert_ne!(e.at(5, -9), e.at(6, -9));
        a.lens.width = 500e-6;
        let err = a.lenses(&Variation::none()).unwrap_err().to_string();
        assert!(err.starts_with("aperture width:"), "{err}");
    }

    #[test]
    fn cell_errors_have_the_stated_spread() {
        let e = CellPhaseError { sigma: 0.3, seed: 42 };
        let v: Vec<f64> = (0..200).flat_map(|i| (0..200).map(move |j| e.at(i, j))).collect();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64).sqrt();
        // 40000 samples: standard errors 0.0015 (mean) and 0.001 (sd).
        assert!(mean.abs() < 0.01 && (sd - 0.3).abs() < 0.01, "{mean} {sd}");
    }

    /// A pillar set whose levels transmit exactly their ideal delays gives the quantised lens's field; a set
    /// with real transmissions changes each cell by its level's transmission and nothing else.
    #[test]
    fn ideal_pillars_are_the_quantised_lens() {
        let d = LensDesign { width: 20e-6, ..LensDesign::paper() };
        let q = LensDesign { model: PhaseModel::Quantized { levels: 8 }, ..d.clone() };
        let ideal: Vec<Complex64> = (0..8).map(|k| Complex64::from_polar(1.0, std::f64::consts::TAU * k as f64 / 8.0)).collect();
        let real: Vec<Complex64> = ideal.iter().enumerate().map(|(k, t)| t * (0.5 + 0.05 * k as f64)).collect();
        let set = |t: Vec<Complex64>| PillarSet { widths: (0..8).map(|k| 40e-9 * k as f64).collect(), transmissions: vec![(547e-9, t)] };
        let p = LensDesign { model: PhaseModel::Pillars(std::sync::Arc::new(set(ideal.clone()))), ..d.clone() };
        let r = LensDesign { model: PhaseModel::Pillars(std::sync::Arc::new(set(real.clone()))), ..d.clone() };
        let (fq, fp, fr) = (
            q.field(547e-9, 64, 0.35e-6, None).unwrap(),
            p.field(547e-9, 64, 0.35e-6, None).unwrap(),
            r.field(547e-9, 64, 0.35e-6, None).unwrap(),
        );
        for ((a, b), c) in fq.data.iter().zip(&fp.data).zip(&fr.data) {
            assert!((a - b).norm() < 1e-12, "{a} vs {b}");
            if a.norm() > 0.0 {
                // Recover the level from the ideal phase and check the real cell carries that level's value.
                let k = ((a.arg().rem_euclid(std::f64::consts::TAU) / (std::f64::consts::TAU / 8.0)).round() as usize) % 8;
                assert!((c - a / ideal[k] * real[k]).norm() < 1e-12);
            }
        }
        // A wavelength the set was not solved at is refused by name.
        let e = p.field(630e-9, 16, 0.35e-6, None).unwrap_err().to_string();
        assert!(e.contains("pillar library wavelength"), "{e}");
    }
}

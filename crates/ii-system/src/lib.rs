//! # ii-system
//!
//! The display-system model of metaii, defined once for every crate above it (metalens-sim, ii-render,
//! ii-view, the library API): what a metalens-array integral-imaging near-eye display is, and the
//! first-order quantities that follow from it. [`paper`] holds the paper's values with their sources.
//!
//! A system is a pixelated panel at z = -g behind an array of identical lenses in z = 0, viewed by an eye
//! whose pupil is at z = +d (the eye relief). Every derived quantity below is first-order (paraxial,
//! chief-ray) geometry plus the diffraction of one lens aperture; each method's doc comment states its model
//! and source. The wave-optical and ray-traced models of the later crates refine them.

pub mod error;
pub mod paper;

pub use error::{Error, Result};
use optics_core::units::{Angle, Length};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Shape of each lens's clear aperture.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Aperture {
    /// A square of side `aperture_width` (default: the pitch, the paper's lenses; the array has no gaps).
    Square,
    /// A circle of diameter `aperture_width` (default: the pitch, inscribed in the cell).
    Circle,
}

/// A `[x, y]` pair of integers, refusing any other length (serde's fixed-size arrays read from TOML ignore
/// extra elements).
fn exactly_two<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<[i64; 2], D::Error> {
    let v: Vec<i64> = Deserialize::deserialize(d)?;
    <[i64; 2]>::try_from(v.as_slice()).map_err(|_| serde::de::Error::custom(format!("expected two values [x, y], got {}", v.len())))
}

/// The `[display]` table.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DisplayFile {
    /// Pixel pitch.
    pub pixel_pitch: Length,
    /// `[Nx, Ny]`: the pixels of the panel the array uses.
    #[serde(deserialize_with = "exactly_two")]
    pub resolution: [i64; 2],
}

/// The `[lens_array]` table.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LensArrayFile {
    /// Lens pitch (centre-to-centre), also the aperture size.
    pub pitch: Length,
    /// `[Mx, My]` lenses.
    #[serde(deserialize_with = "exactly_two")]
    pub count: [i64; 2],
    /// Focal length at `design_wavelength`.
    pub focal_length: Length,
    /// Wavelength the lenses are designed for.
    pub design_wavelength: Length,
    /// Aperture shape.
    pub aperture: Aperture,
    /// Clear aperture width (side or diameter); default: the pitch (no gaps between lenses).
    #[serde(default)]
    pub aperture_width: Option<Length>,
    /// Metasurface lattice constant, the cell on which a realised (quantised or pillar) phase is constant;
    /// default: the paper's 416 nm.
    #[serde(default)]
    pub lattice: Option<Length>,
    /// How the focal length changes with wavelength; default `diffractive`.
    #[serde(default)]
    pub dispersion: Option<Dispersion>,
}

/// How a lens's focal length depends on the wavelength.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Dispersion {
    /// A metalens (a diffractive lens): a fixed optical path per cell, so the first-order focus is
    /// `f lambda_d / lambda` (Sweeney & Sommargren, Appl. Opt. 34, 2469 (1995)).
    #[default]
    Diffractive,
    /// No dispersion: the focal length is `f` at every wavelength (an ideal achromat, for comparison).
    None,
}

impl Dispersion {
    /// The focal length at `wavelength` of a lens with focal length `f` at `design_wavelength`.
    pub fn focal_length(self, f: f64, design_wavelength: f64, wavelength: f64) -> f64 {
        match self {
            Dispersion::Diffractive => f * design_wavelength / wavelength,
            Dispersion::None => f,
        }
    }
}

/// The `[layout]` table.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LayoutFile {
    /// Display-to-array distance.
    pub gap: Length,
}

/// The `[eye]` table.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EyeFile {
    /// Array-to-pupil distance.
    pub relief: Length,
    /// Entrance-pupil diameter.
    pub pupil_diameter: Length,
}

/// An index as written in a file: a number (`1.9`), or text naming a shipped material (`"fused-silica"`) or
/// a YAML file of refractiveindex.info's format (relative to the system file).
#[derive(Clone, Debug, Deserialize)]
#[serde(untagged)]
pub enum IndexText {
    /// A constant index.
    Number(f64),
    /// A material's name or file.
    Text(String),
}

impl IndexText {
    /// The index, files resolved against `base`.
    pub fn resolve(&self, base: &Path) -> std::result::Result<optics_materials::Index, optics_materials::Error> {
        match self {
            IndexText::Number(n) => optics_materials::Index::parse(&n.to_string(), base),
            IndexText::Text(t) => optics_materials::Index::parse(t, base),
        }
    }
}

/// The `[metasurface]` table: what the lenses' pillars are made of (for the pillar-realised lens: the RCWA
/// library, fig2's dispersion, the viewer's pillar kernels, the GDSII layout). Every key is optional; the
/// defaults are the paper's cell.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MetasurfaceFile {
    /// Pillar height; default 500 nm.
    #[serde(default)]
    pub pillar_height: Option<Length>,
    /// Pillar index; default 1.9 at every wavelength.
    #[serde(default)]
    pub pillar_index: Option<IndexText>,
    /// Substrate index (light comes from it); default 1.46 at every wavelength.
    #[serde(default)]
    pub substrate_index: Option<IndexText>,
    /// How each phase level gets its pillar; default `nearest-phase` (the paper's).
    #[serde(default)]
    pub pillar_rule: Option<PillarRule>,
    /// The narrowest pillar the designs may use (a fabrication floor); default none.
    #[serde(default)]
    pub min_feature: Option<Length>,
}

/// How each phase level of the lenses' discrete pillar set gets its pillar from the RCWA library
/// (`[metasurface] pillar_rule`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PillarRule {
    /// The width whose delay is nearest the level's (the paper's rule).
    #[default]
    NearestPhase,
    /// The width whose transmission has the largest component along the level's phasor, `Re(t exp(-i phi))`:
    /// the largest contribution to the focal field.
    InPhase,
}

impl PillarRule {
    /// `nearest-phase` or `in-phase`, as in files and JSON.
    pub fn name(self) -> &'static str {
        match self {
            PillarRule::NearestPhase => "nearest-phase",
            PillarRule::InPhase => "in-phase",
        }
    }
}

/// A system file as written (see `data/systems/*.toml`); [`System::from_file`] validates it.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SystemFile {
    /// Optional human-readable name.
    pub name: Option<String>,
    /// The panel.
    pub display: DisplayFile,
    /// The lens array.
    pub lens_array: LensArrayFile,
    /// Their spacing.
    pub layout: LayoutFile,
    /// The viewer.
    pub eye: EyeFile,
    /// The pillars' materials and height (optional).
    #[serde(default)]
    pub metasurface: MetasurfaceFile,
}

/// A validated display system, all values SI.
#[derive(Clone, Debug, PartialEq)]
pub struct System {
    /// Name (from the file, or its stem).
    pub name: String,
    /// Pixel pitch d, metres.
    pub pixel_pitch: f64,
    /// Pixels used, `[Nx, Ny]`.
    pub resolution: [usize; 2],
    /// Lens pitch p, metres. Need not be a whole number of pixels.
    pub lens_pitch: f64,
    /// Lenses, `[Mx, My]`.
    pub lens_count: [usize; 2],
    /// Focal length f at the design wavelength, metres.
    pub focal_length: f64,
    /// Design wavelength, metres.
    pub design_wavelength: f64,
    /// Aperture shape.
    pub aperture: Aperture,
    /// Clear aperture width (side or diameter), metres, at most the pitch.
    pub aperture_width: f64,
    /// Metasurface lattice constant, metres.
    pub lattice: f64,
    /// The lenses' dispersion model.
    pub dispersion: Dispersion,
    /// Gap g (display to array), metres.
    pub gap: f64,
    /// Eye relief d (array to pupil), metres.
    pub eye_relief: f64,
    /// Pupil diameter, metres.
    pub pupil_diameter: f64,
    /// Pillar height, metres (`[metasurface]`).
    pub pillar_height: f64,
    /// Pillar index, constant or dispersive (`[metasurface]`).
    pub pillar_index: optics_materials::Index,
    /// Substrate index, constant or dispersive (`[metasurface]`).
    pub substrate_index: optics_materials::Index,
    /// How the pillar set's levels get their pillars (`[metasurface]`).
    pub pillar_rule: PillarRule,
    /// The narrowest pillar side the pillar sets and designs may use, metres; 0 for no floor (`[metasurface]`).
    pub min_feature: f64,
}

/// Where the central depth plane (the image of the panel through the lenses) lies.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DepthPlane {
    /// At signed depth `z` (metres): z < 0 behind the array (virtual image, g < f), z > 0 in front (real, g > f).
    Finite {
        /// Signed depth, metres.
        z: f64,
    },
    /// At infinity (g = f): the lenses collimate each pixel.
    Infinity,
}

/// Which effect limits the angular resolution.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Limit {
    /// The magnified pixel.
    Pixel,
    /// Diffraction at one lens aperture.
    Diffraction,
}

/// Angular resolution as seen by the eye, radians.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AngularResolution {
    /// One voxel of the central depth plane, seen from the pupil (pixel-limited), radians.
    pub geometric_rad: f64,
    /// The diffraction spread of the beam leaving one lens, radians.
    pub diffraction_rad: f64,
    /// The larger of the two: what the eye can resolve.
    pub limiting_rad: f64,
    /// Which one limits.
    pub limited_by: Limit,
    /// Pixels per degree at the limiting resolution.
    pub pixels_per_degree: f64,
}

/// Field of view seen from the pupil centre, radians (full angles, along x and y).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FieldOfView {
    /// The full FOV along x: the smaller of the two limits below.
    pub x_rad: f64,
    /// The full FOV along y.
    pub y_rad: f64,
    /// Limit from one elemental image seen through its own lens: 2 atan(p / 2g).
    pub viewing_angle_rad: f64,
    /// Limit from the array's extent seen from the pupil centre, along x: 2 atan(Mx p / 2d).
    pub array_subtense_x_rad: f64,
    /// The same along y.
    pub array_subtense_y_rad: f64,
}

/// The range of depths over which a voxel is rendered within the limiting angular resolution.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DepthOfField {
    /// Signed depth of the limit farther from the eye (`-inf` when unbounded), metres.
    pub z_far: f64,
    /// Signed depth of the limit nearer the eye, metres.
    pub z_near: f64,
    /// The angular blur allowed (the limiting angular resolution), radians.
    pub blur_rad: f64,
}

fn invalid(field: &str, expected: &str, got: impl ToString) -> Error {
    Error::Invalid { field: field.into(), expected: expected.into(), got: got.to_string() }
}

fn positive(field: &str, v: Length) -> Result<f64> {
    let v = v.si();
    if v.is_finite() && v > 0.0 { Ok(v) } else { Err(invalid(field, "a finite length > 0", Length(v))) }
}

fn count(field: &str, v: i64) -> Result<usize> {
    if (1..=1 << 20).contains(&v) { Ok(v as usize) } else { Err(invalid(field, "a whole number from 1 to 1048576", v)) }
}

/// Line and column (1-based) of byte `offset` in `text`.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map_or(before.len(), |i| before.len() - i - 1) + 1;
    (line, col)
}

/// The dotted key (`layout.gap`) whose value or line contains byte `offset`, from the table headers and
/// `key = value` lines above it.
fn key_at(text: &str, offset: usize) -> Option<String> {
    let mut table = String::new();
    let mut pos = 0;
    for raw in text.split_inclusive('\n') {
        let end = pos + raw.len();
        let line = raw.trim();
        if line.starts_with('[') {
            table = line.trim_matches(|c| c == '[' || c == ']').trim().to_string();
        }
        if offset >= pos && offset < end.max(pos + 1) {
            let key = line.split_once('=').map(|(k, _)| k.trim().trim_matches('"').to_string());
            return match key {
                Some(k) if table.is_empty() => Some(k),
                Some(k) => Some(format!("{table}.{k}")),
                None if !table.is_empty() => Some(table),
                None => None,
            };
        }
        pos = end;
    }
    None
}

/// Deserialize TOML text, mapping errors to `file:line:col: key: message` (one line).
pub fn parse_toml<T: serde::de::DeserializeOwned>(text: &str, path: &Path) -> Result<T> {
    toml::from_str(text).map_err(|e| {
        let offset = e.span().map_or(0, |s| s.start);
        let (line, column) = line_col(text, offset);
        let msg = e.message().trim().replace('\n', " ");
        let message = match key_at(text, offset) {
            Some(k) if !msg.contains(&format!("`{k}`")) => format!("{k}: {msg}"),
            _ => msg,
        };
        Error::Parse { path: PathBuf::from(path), line, column, message }
    })
}

impl System {
    /// Read and validate a system file.
    pub fn from_file(path: &Path) -> Result<Self> {
        let text = optics_core::io::read_text_bounded(path, optics_core::io::MAX_TEXT_FILE)
            .map_err(|source| Error::Io { path: path.into(), source })?;
        Self::from_toml(&text, path)
    }

    /// Parse and validate TOML text; `path` names the source in messages.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self> {
        let file: SystemFile = parse_toml(text, path)?;
        let name = file.name.clone().unwrap_or_else(|| path.file_stem().map_or("system".into(), |s| s.to_string_lossy().into_owned()));
        Self::from_parts(name, &file, path.parent().unwrap_or(Path::new("")))
    }

    /// Validate a parsed file; material files are read relative to `base` (the system file's folder).
    pub fn from_parts(name: String, f: &SystemFile, base: &Path) -> Result<Self> {
        let index = |field: &str, v: &Option<IndexText>, default: f64, design: f64| -> Result<optics_materials::Index> {
            let material = |source| Error::Material { field: field.into(), source };
            let i = match v {
                Some(t) => t.resolve(base).map_err(material)?,
                None => optics_materials::Index::Constant(default),
            };
            i.nk(design).map_err(material)?;
            Ok(i)
        };
        let design = positive("lens_array.design_wavelength", f.lens_array.design_wavelength)?;
        let sys = System {
            name,
            pixel_pitch: positive("display.pixel_pitch", f.display.pixel_pitch)?,
            resolution: [
                count("display.resolution[0]", f.display.resolution[0])?,
                count("display.resolution[1]", f.display.resolution[1])?,
            ],
            lens_pitch: positive("lens_array.pitch", f.lens_array.pitch)?,
            lens_count: [count("lens_array.count[0]", f.lens_array.count[0])?, count("lens_array.count[1]", f.lens_array.count[1])?],
            focal_length: positive("lens_array.focal_length", f.lens_array.focal_length)?,
            design_wavelength: positive("lens_array.design_wavelength", f.lens_array.design_wavelength)?,
            aperture: f.lens_array.aperture,
            aperture_width: match f.lens_array.aperture_width {
                Some(w) => positive("lens_array.aperture_width", w)?,
                None => positive("lens_array.pitch", f.lens_array.pitch)?,
            },
            lattice: match f.lens_array.lattice {
                Some(l) => positive("lens_array.lattice", l)?,
                None => paper::LATTICE,
            },
            dispersion: f.lens_array.dispersion.unwrap_or_default(),
            gap: positive("layout.gap", f.layout.gap)?,
            eye_relief: positive("eye.relief", f.eye.relief)?,
            pupil_diameter: positive("eye.pupil_diameter", f.eye.pupil_diameter)?,
            pillar_height: match f.metasurface.pillar_height {
                Some(h) => positive("metasurface.pillar_height", h)?,
                None => paper::PILLAR_HEIGHT,
            },
            pillar_index: index("metasurface.pillar_index", &f.metasurface.pillar_index, paper::PILLAR_INDEX, design)?,
            substrate_index: index("metasurface.substrate_index", &f.metasurface.substrate_index, paper::SUBSTRATE_INDEX, design)?,
            pillar_rule: f.metasurface.pillar_rule.unwrap_or_default(),
            min_feature: match f.metasurface.min_feature {
                Some(w) => positive("metasurface.min_feature", w)?,
                None => 0.0,
            },
        };
        if sys.min_feature >= sys.lattice {
            return Err(invalid("metasurface.min_feature", "less than the lattice constant", Length(sys.min_feature)));
        }
        if sys.lens_pitch < sys.pixel_pitch {
            return Err(invalid("lens_array.pitch", "at least one pixel pitch", Length(sys.lens_pitch)));
        }
        // Lenses with no pixel behind any part of their cell, beyond one ring around the panel (which still shows
        // neighbouring elemental images obliquely), add nothing but cost.
        for (axis, n) in sys.lens_count.iter().enumerate() {
            let panel = sys.resolution[axis] as f64 * sys.pixel_pitch;
            let most = (panel / sys.lens_pitch * (1.0 - 1e-12)).ceil() as usize + 2;
            if *n > most {
                return Err(Error::Invalid {
                    field: format!("lens_array.count[{axis}]"),
                    expected: format!(
                        "at most {most} lenses across the panel's {} pixels ({:.4e} m) at a pitch of {:.4e} m (one ring beyond it)",
                        sys.resolution[axis], panel, sys.lens_pitch
                    ),
                    got: format!("{n}"),
                });
            }
        }
        if sys.aperture_width > sys.lens_pitch * (1.0 + 1e-12) {
            return Err(invalid(
                "lens_array.aperture_width",
                "at most the lens pitch (apertures would overlap)",
                Length(sys.aperture_width),
            ));
        }
        Ok(sys)
    }

    /// The lenses' focal length at `wavelength` by the system's dispersion model.
    pub fn focal_length_at(&self, wavelength: f64) -> f64 {
        self.dispersion.focal_length(self.focal_length, self.design_wavelength, wavelength)
    }

    /// Replace the gap (for what-if studies); validated like the file's value.
    pub fn with_gap(mut self, gap: f64) -> Result<Self> {
        self.gap = positive("gap", Length(gap))?;
        Ok(self)
    }

    /// Replace the eye relief; validated like the file's value.
    pub fn with_eye_relief(mut self, relief: f64) -> Result<Self> {
        self.eye_relief = positive("relief", Length(relief))?;
        Ok(self)
    }

    /// Replace the pupil diameter; validated like the file's value.
    pub fn with_pupil(mut self, pupil: f64) -> Result<Self> {
        self.pupil_diameter = positive("pupil", Length(pupil))?;
        Ok(self)
    }

    /// Pixels per lens along one axis, `p / d`; fractional values are normal for real hardware.
    pub fn pixels_per_lens(&self) -> f64 {
        self.lens_pitch / self.pixel_pitch
    }

    /// Width and height of the lens array, `(Mx p, My p)`.
    pub fn array_size(&self) -> (f64, f64) {
        (self.lens_count[0] as f64 * self.lens_pitch, self.lens_count[1] as f64 * self.lens_pitch)
    }

    /// Width and height of the panel area used, `(Nx d, Ny d)`.
    pub fn panel_size(&self) -> (f64, f64) {
        (self.resolution[0] as f64 * self.pixel_pitch, self.resolution[1] as f64 * self.pixel_pitch)
    }

    /// The central depth plane: the image of the panel through a thin lens,
    /// `1/g + 1/z = 1/f` with the panel at distance g in front of the lens, so `z = g f / (g - f)`
    /// (Gaussian lens equation, e.g. Hecht, *Optics*, 5th ed., eq. 5.17). For g < f this is negative:
    /// a virtual image behind the array, `1/g - 1/|z| = 1/f` (the "virtual mode"; g = 5 mm, f = 5.8 mm gives
    /// z = -36.25 mm). For g > f it is a real image in front. When g = f to within 1e-12 relative the plane
    /// is at infinity, returned as [`DepthPlane::Infinity`], never as a division by zero.
    pub fn central_depth_plane(&self) -> DepthPlane {
        let (g, f) = (self.gap, self.focal_length);
        if (g - f).abs() <= 1e-12 * f { DepthPlane::Infinity } else { DepthPlane::Finite { z: g * f / (g - f) } }
    }

    /// How far the central depth plane moves per metre of gap: `dz/dg = -f^2 / (g - f)^2` (the derivative
    /// of the lens equation). Near g = f this is huge: in the paper's AR set-up 10 um of gap moves the plane
    /// by about 9 cm. `None` at g = f.
    pub fn cdp_sensitivity(&self) -> Option<f64> {
        let (g, f) = (self.gap, self.focal_length);
        match self.central_depth_plane() {
            DepthPlane::Infinity => None,
            DepthPlane::Finite { .. } => Some(-f * f / ((g - f) * (g - f))),
        }
    }

    /// Lateral magnification from the panel to the central depth plane, `m = -z / g` (Hecht eq. 5.24 with the
    /// image distance z): positive (upright) for the virtual image, negative (inverted) for the real one.
    /// `None` when the plane is at infinity; then [`System::angular_pixel`] is the useful quantity.
    pub fn magnification(&self) -> Option<f64> {
        match self.central_depth_plane() {
            DepthPlane::Finite { z } => Some(-z / self.gap),
            DepthPlane::Infinity => None,
        }
    }

    /// The angle one pixel subtends at its lens, `2 atan(d / 2g)`: a voxel's angular size seen from the lens
    /// when the central depth plane is at infinity, and the angular sampling of each elemental image.
    pub fn angular_pixel(&self) -> f64 {
        2.0 * (self.pixel_pitch / (2.0 * self.gap)).atan()
    }

    /// Voxel pitch of a depth layer at signed depth `z`: the pixel pitch magnified along the chief ray,
    /// `d |z| / g` (the default of docs/cli.md and docs/conventions.md).
    pub fn voxel_pitch(&self, z: f64) -> f64 {
        self.pixel_pitch * z.abs() / self.gap
    }

    /// Field of view from the pupil centre. Model (chief rays, pinhole lenses; Park, Hong & Lee, "Recent
    /// progress in three-dimensional information processing based on integral imaging", Appl. Opt. 48, H77
    /// (2009), sec. 2): the eye sees direction theta through the lens its line of sight crosses, and that
    /// lens shows the pixel at lateral offset `g tan(theta)` from its centre, which must lie inside its own
    /// elemental image (|offset| < p/2, the viewing angle `2 atan(p / 2g)`); and the line of sight must
    /// cross the array (`2 atan(M p / 2d)`). The FOV is the smaller. The pupil's finite size adds a
    /// vignetted fringe beyond this, which the retinal-image simulator models.
    pub fn field_of_view(&self) -> FieldOfView {
        let viewing = 2.0 * (self.lens_pitch / (2.0 * self.gap)).atan();
        let (w, h) = self.array_size();
        let ax = 2.0 * (w / (2.0 * self.eye_relief)).atan();
        let ay = 2.0 * (h / (2.0 * self.eye_relief)).atan();
        FieldOfView {
            x_rad: viewing.min(ax),
            y_rad: viewing.min(ay),
            viewing_angle_rad: viewing,
            array_subtense_x_rad: ax,
            array_subtense_y_rad: ay,
        }
    }

    /// Angular resolution at the central depth plane, seen from the pupil.
    ///
    /// - Geometric (pixel-limited): one voxel of the plane, pitch `d |z| / g`, at distance `|z - d_eye|` from
    ///   the pupil; `d / g` (in angle) when the plane is at infinity.
    /// - Diffraction: the beam leaving one lens from one pixel is as wide as the aperture p, so it spreads by
    ///   the angle to the first zero of its far-field pattern: `lambda / p` for a square aperture (sinc^2),
    ///   `1.22 lambda / p` for a circle (Airy) (Born & Wolf, *Principles of Optics*, 7th ed., sec. 8.5).
    ///
    /// The larger one is what the eye resolves; this is the resolution-limit analysis of Hoshino, Okano,
    /// Isono & Yuyama, "Analysis of resolution limitation of integral photography", JOSA A 15, 2059 (1998),
    /// evaluated at the central depth plane.
    pub fn angular_resolution(&self) -> AngularResolution {
        let geometric = match self.central_depth_plane() {
            DepthPlane::Finite { z } => {
                let dist = (self.eye_relief - z).abs().max(f64::MIN_POSITIVE);
                (self.voxel_pitch(z) / dist).atan()
            }
            DepthPlane::Infinity => self.pixel_pitch / self.gap,
        };
        let diffraction = match self.aperture {
            Aperture::Square => self.design_wavelength / self.aperture_width,
            Aperture::Circle => 1.22 * self.design_wavelength / self.aperture_width,
        };
        let (limiting, limited_by) = if diffraction >= geometric { (diffraction, Limit::Diffraction) } else { (geometric, Limit::Pixel) };
        AngularResolution {
            geometric_rad: geometric,
            diffraction_rad: diffraction,
            limiting_rad: limiting,
            limited_by,
            pixels_per_degree: 1f64.to_radians() / limiting,
        }
    }

    /// Eyebox along x: the range of pupil-centre positions, in the eye plane, from which every lens's chief
    /// ray reaches the pupil from that lens's own elemental image. Lens a's elemental image, projected through
    /// its centre c_a to the eye plane, covers `c_a +- p d / 2g` (its viewing zone, width `p d / g`); all
    /// zones overlap on `p d / g - (M - 1) p` (Park, Hong & Lee 2009, sec. 2, for elemental images directly
    /// under their lenses). Zero when they do not overlap; see [`System::warnings`].
    pub fn eyebox(&self) -> f64 {
        (self.viewing_zone() - (self.lens_count[0] as f64 - 1.0) * self.lens_pitch).max(0.0)
    }

    /// Width of one lens's viewing zone in the eye plane, `p d / g`.
    pub fn viewing_zone(&self) -> f64 {
        self.lens_pitch * self.eye_relief / self.gap
    }

    /// Depth of field: the signed depths around the central depth plane where a voxel is rendered within
    /// the limiting angular resolution `delta` of [`System::angular_resolution`].
    ///
    /// Model: the beam one lens sends to a voxel on the central depth plane z_c is a cone with base p at the
    /// lens and apex at z_c, so at depth z its footprint is `p |z - z_c| / |z_c|`; seen from the pupil at
    /// z = d it subtends `p |z - z_c| / (|z_c| (d - z))`. Setting that equal to delta gives, on each side,
    /// a linear equation in z:
    /// `z_near = (delta |z_c| d + p z_c) / (p + delta |z_c|)` and, when `p > delta |z_c|`,
    /// `z_far = (delta |z_c| d - p z_c) / (delta |z_c| - p)` (otherwise the far side is unbounded).
    /// With the plane at infinity the footprint is p and `z_near = d - p / delta`. This is the
    /// marginal-depth criterion of Jang, Jin & Javidi, "Three-dimensional integral imaging with large depth
    /// of focus by use of real and virtual image fields", Opt. Lett. 28, 1421 (2003), with the blur measured
    /// as an angle at the eye. `None` when a real central depth plane lies at or behind the eye.
    pub fn depth_of_field(&self) -> Option<DepthOfField> {
        let delta = self.angular_resolution().limiting_rad;
        let (p, d) = (self.lens_pitch, self.eye_relief);
        match self.central_depth_plane() {
            DepthPlane::Finite { z: zc } if zc >= d => None,
            DepthPlane::Finite { z: zc } => {
                let a = delta * zc.abs();
                let z_near = (a * d + p * zc) / (p + a);
                let z_far = if p > a { (a * d - p * zc) / (a - p) } else { f64::NEG_INFINITY };
                Some(DepthOfField { z_far, z_near, blur_rad: delta })
            }
            DepthPlane::Infinity => Some(DepthOfField { z_far: f64::NEG_INFINITY, z_near: d - p / delta, blur_rad: delta }),
        }
    }

    /// Bytes of a voxel-pixel look-up table of `layers` depth layers in the compact pixel-major layout: one
    /// `u32` voxel index per panel pixel per layer (a pixel's chief ray meets exactly one voxel per layer).
    /// The paper's 5-10 layers for 400 x 400 pixels give 3-6 MB ("several megabytes").
    pub fn lut_bytes(&self, layers: usize) -> u64 {
        layers as u64 * self.resolution[0] as u64 * self.resolution[1] as u64 * 4
    }

    /// Warnings about a valid but questionable system (empty when there are none).
    pub fn warnings(&self) -> Vec<String> {
        let mut w = Vec::new();
        let (ax, ay) = self.array_size();
        let (px, py) = self.panel_size();
        if ax > px * (1.0 + 1e-9) || ay > py * (1.0 + 1e-9) {
            w.push(format!(
                "the lens array ({:.3} x {:.3} mm) is larger than the panel area used ({:.3} x {:.3} mm): edge lenses have no pixels behind part of their cell",
                ax * 1e3, ay * 1e3, px * 1e3, py * 1e3
            ));
        }
        if self.eyebox() == 0.0 {
            w.push(format!(
                "no eyebox: the viewing zones of the outer lenses do not overlap at {:.1} mm eye relief (zone {:.3} mm < array span {:.3} mm); the eye sees neighbouring elemental images",
                self.eye_relief * 1e3,
                self.viewing_zone() * 1e3,
                (self.lens_count[0] as f64 - 1.0) * self.lens_pitch * 1e3
            ));
        }
        if let DepthPlane::Finite { z } = self.central_depth_plane()
            && z > 0.0
            && z >= self.eye_relief
        {
            w.push(format!(
                "the real central depth plane (z = {:.2} mm) lies at or behind the eye (relief {:.2} mm): it cannot be viewed",
                z * 1e3,
                self.eye_relief * 1e3
            ));
        }
        w
    }
}

/// An angle, for callers that format JSON or text from [`Angle`]s.
pub fn degrees(rad: f64) -> String {
    Angle(rad).to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    const PAPER_REAL: &str = r#"
name = "test"
[display]
pixel_pitch = "4.6um"
resolution = [400, 400]
[lens_array]
pitch = "460um"
count = [4, 4]
focal_length = "5.8mm"
design_wavelength = "547nm"
aperture = "square"
[layout]
gap = "5mm"
[eye]
relief = "20mm"
pupil_diameter = "4mm"
"#;

    fn sys(text: &str) -> Result<System> {
        System::from_toml(text, Path::new("t.toml"))
    }

    fn paper() -> System {
        sys(PAPER_REAL).unwrap()
    }

    /// The shipped TiO2 variant is the paper's real-mode system with only the metasurface changed.
    #[test]
    fn the_tio2_system_is_the_papers_with_another_cell() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/systems");
        let (t, p) =
            (System::from_file(&dir.join("paper-real-tio2.toml")).unwrap(), System::from_file(&dir.join("paper-real.toml")).unwrap());
        assert_eq!((t.pillar_height, t.pillar_rule), (600e-9, PillarRule::InPhase));
        assert!((t.pillar_index.nk(547e-9).unwrap().0 - 2.166).abs() < 1e-3, "{:?}", t.pillar_index.nk(547e-9));
        let cell = System {
            name: p.name.clone(),
            pillar_height: p.pillar_height,
            pillar_index: p.pillar_index.clone(),
            substrate_index: p.substrate_index.clone(),
            pillar_rule: p.pillar_rule,
            min_feature: p.min_feature,
            ..t
        };
        assert_eq!(cell, p);
    }

    #[test]
    fn lattice_and_dispersion_default_to_the_paper_metalens() {
        let p = paper();
        assert_eq!(p.lattice, paper::LATTICE);
        assert_eq!(p.dispersion, Dispersion::Diffractive);
        // A diffractive lens focuses blue further, red nearer: f lambda_d / lambda.
        assert!((p.focal_length_at(460e-9) - 5.8e-3 * 547.0 / 460.0).abs() < 1e-15);
        assert_eq!(p.focal_length_at(547e-9), p.focal_length);
        let text = PAPER_REAL.replacen("aperture = \"square\"", "aperture = \"square\"\nlattice = \"300nm\"\ndispersion = \"none\"", 1);
        let s = sys(&text).unwrap();
        assert_eq!(s.lattice, 300e-9);
        assert_eq!(s.focal_length_at(460e-9), s.focal_length);
    }

    /// `[metasurface]` takes numbers, shipped materials and YAML files (relative to the system file); without it
    /// the paper's constants hold. A material without data at the design wavelength, an unknown name or a
    /// missing file is refused naming the key.
    #[test]
    fn the_metasurface_table_takes_numbers_materials_and_files() {
        use optics_materials::Index;
        let p = paper();
        assert_eq!((p.pillar_height, &p.pillar_index, &p.substrate_index), (500e-9, &Index::Constant(1.9), &Index::Constant(1.46)));
        let with = |table: &str| sys(&format!("{PAPER_REAL}\n[metasurface]\n{table}\n"));
        let s = with("pillar_index = \"imprint-resin\"\nsubstrate_index = 1.5\npillar_height = \"600nm\"").unwrap();
        assert_eq!(s.pillar_height, 600e-9);
        assert_eq!(s.substrate_index, Index::Constant(1.5));
        assert!((s.pillar_index.nk(547e-9).unwrap().0 - 1.9).abs() < 1e-4);
        assert_eq!((p.pillar_rule, s.pillar_rule), (PillarRule::NearestPhase, PillarRule::NearestPhase));
        assert_eq!(with("pillar_rule = \"in-phase\"").unwrap().pillar_rule, PillarRule::InPhase);
        assert_eq!((p.min_feature, with("min_feature = \"80nm\"").unwrap().min_feature), (0.0, 80e-9));
        let dir = std::env::temp_dir().join(format!("ii-system-material-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("glass.yml"), "DATA:\n  - type: tabulated n\n    data: |\n        0.4 1.5\n        0.7 1.6\n").unwrap();
        let text = format!("{PAPER_REAL}\n[metasurface]\nsubstrate_index = \"glass.yml\"\n");
        let s = System::from_toml(&text, &dir.join("sys.toml")).unwrap();
        assert!((s.substrate_index.nk(547e-9).unwrap().0 - (1.5 + 0.1 * 147.0 / 300.0)).abs() < 1e-12);
        for (table, want) in [
            ("pillar_index = \"unobtainium\"", "metasurface.pillar_index: unobtainium: expected an index"),
            ("pillar_index = \"no-such.yml\"", "metasurface.pillar_index: no-such.yml"),
            ("pillar_index = -2.0", "metasurface.pillar_index: -2: expected an index > 0"),
            ("substrate_index = \"sin\"", ""),
            ("pillar_height = \"0nm\"", "metasurface.pillar_height: expected a finite length > 0"),
            ("pillar_colour = 1", "unknown field `pillar_colour`"),
            ("pillar_rule = \"nearest\"", "unknown variant `nearest`, expected `nearest-phase` or `in-phase`"),
            ("min_feature = \"0nm\"", "metasurface.min_feature: expected a finite length > 0"),
            ("min_feature = \"416nm\"", "metasurface.min_feature: expected less than the lattice constant"),
        ] {
            match with(table) {
                Ok(_) => assert!(want.is_empty(), "{table} accepted"),
                Err(e) => {
                    let e = e.to_string();
                    assert!(!want.is_empty() && e.contains(want) && !e.contains('\n'), "{table}: `{e}` lacks `{want}`");
                }
            }
        }
        // Data that stops short of the design wavelength: refused with its range.
        std::fs::write(dir.join("uv.yml"), "DATA:\n  - type: tabulated n\n    data: |\n        0.2 1.5\n        0.4 1.6\n").unwrap();
        let text = format!("{PAPER_REAL}\n[metasurface]\npillar_index = \"uv.yml\"\n");
        let e = System::from_toml(&text, &dir.join("sys.toml")).unwrap_err().to_string();
        assert!(e.contains("metasurface.pillar_index") && e.contains("0.2 to 0.4 um") && e.contains("547.0 nm"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn central_depth_plane_of_both_paper_modes() {
        let s = paper();
        let DepthPlane::Finite { z } = s.central_depth_plane() else { panic!() };
        assert!((z + 36.25e-3).abs() < 1e-12, "{z}");
        assert!((s.magnification().unwrap() - 7.25).abs() < 1e-12);
        let ar = s.clone().with_gap(5.74e-3).unwrap();
        let DepthPlane::Finite { z } = ar.central_depth_plane() else { panic!() };
        // 5.74 * 5.8 / (5.74 - 5.8) mm = -554.87 mm
        assert!((z + 5.74e-3 * 5.8e-3 / 0.06e-3).abs() < 1e-9, "{z}");
        // Real image for g > f, inverted.
        let real = s.clone().with_gap(7e-3).unwrap();
        let DepthPlane::Finite { z } = real.central_depth_plane() else { panic!() };
        assert!(z > 0.0 && real.magnification().unwrap() < 0.0);
        // ... here behind the eye (z = 33.8 mm > 20 mm relief): warned, and no depth of field.
        assert!(real.depth_of_field().is_none());
        assert!(real.warnings().iter().any(|w| w.contains("behind the eye")));
    }

    #[test]
    fn gap_equal_to_focal_length_is_infinity_not_a_division_by_zero() {
        let s = paper().with_gap(5.8e-3).unwrap();
        assert_eq!(s.central_depth_plane(), DepthPlane::Infinity);
        assert_eq!(s.magnification(), None);
        assert_eq!(s.cdp_sensitivity(), None);
        let dof = s.depth_of_field().unwrap();
        assert!(dof.z_far == f64::NEG_INFINITY && dof.z_near.is_finite());
        assert!(s.angular_resolution().geometric_rad.is_finite());
    }

    #[test]
    fn sensitivity_matches_a_finite_difference() {
        let s = paper().with_gap(5.74e-3).unwrap();
        let h = 1e-9;
        let z = |g: f64| match s.clone().with_gap(g).unwrap().central_depth_plane() {
            DepthPlane::Finite { z } => z,
            DepthPlane::Infinity => unreachable!(),
        };
        let fd = (z(s.gap + h) - z(s.gap - h)) / (2.0 * h);
        let an = s.cdp_sensitivity().unwrap();
        assert!((fd - an).abs() < 1e-5 * an.abs(), "{fd} vs {an}");
    }

    #[test]
    fn field_of_view_and_resolution_follow_their_formulas() {
        let s = paper();
        let fov = s.field_of_view();
        assert!((fov.viewing_angle_rad - 2.0 * (0.46f64 / 10.0).atan()).abs() < 1e-15);
        assert!((fov.array_subtense_x_rad - 2.0 * (0.92f64 / 20.0).atan()).abs() < 1e-15);
        assert!(fov.x_rad <= fov.viewing_angle_rad && fov.x_rad <= fov.array_subtense_x_rad);
        let r = s.angular_resolution();
        assert_eq!(r.limited_by, Limit::Diffraction);
        assert!((r.diffraction_rad - 547e-9 / 460e-6).abs() < 1e-18);
        // The voxel of the 36.25 mm plane (33.35 um) seen from 56.25 mm.
        assert!((r.geometric_rad - (4.6e-6 * 7.25 / 56.25e-3f64).atan()).abs() < 1e-15);
        // A clear aperture smaller than the pitch sets the diffraction limit.
        let small = sys(&PAPER_REAL.replace("aperture = \"square\"", "aperture = \"square\"\naperture_width = \"230um\"")).unwrap();
        let full = sys(PAPER_REAL).unwrap();
        assert_eq!(full.aperture_width, full.lens_pitch);
        let ratio = small.angular_resolution().diffraction_rad / full.angular_resolution().diffraction_rad;
        assert!((ratio - 2.0).abs() < 1e-12, "{ratio}");
        let c = sys(&PAPER_REAL.replace("\"square\"", "\"circle\"")).unwrap();
        assert!((c.angular_resolution().diffraction_rad / r.diffraction_rad - 1.22).abs() < 1e-12);
        // A coarse panel is pixel-limited.
        let coarse = sys(&PAPER_REAL.replace("4.6um", "20um").replace("[400, 400]", "[92, 92]")).unwrap();
        assert_eq!(coarse.angular_resolution().limited_by, Limit::Pixel);
    }

    #[test]
    fn depth_of_field_edges_have_exactly_the_allowed_blur() {
        // Virtual planes near and far, and a real plane between the array and the eye.
        for g in [5e-3, 5.74e-3, 10e-3] {
            let s = paper().with_gap(g).unwrap();
            let DepthPlane::Finite { z: zc } = s.central_depth_plane() else { panic!() };
            let dof = s.depth_of_field().unwrap();
            let blur = |z: f64| s.lens_pitch * (z - zc).abs() / (zc.abs() * (s.eye_relief - z));
            assert!(dof.z_far < zc && zc < dof.z_near, "{g}: {dof:?} around {zc}");
            assert!((blur(dof.z_near) / dof.blur_rad - 1.0).abs() < 1e-9);
            if dof.z_far.is_finite() {
                assert!((blur(dof.z_far) / dof.blur_rad - 1.0).abs() < 1e-9);
            } else {
                assert!(blur(-1e6) < dof.blur_rad);
            }
        }
    }

    #[test]
    fn eyebox_lut_and_fractional_pitch() {
        let s = paper();
        assert!((s.viewing_zone() - 0.46e-3 * 20.0 / 5.0).abs() < 1e-15);
        assert!((s.eyebox() - (1.84e-3 - 3.0 * 0.46e-3)).abs() < 1e-15);
        assert_eq!(s.lut_bytes(8), 8 * 400 * 400 * 4);
        let odd = sys(&PAPER_REAL.replace("460um", "461.3um")).unwrap();
        assert!((odd.pixels_per_lens() - 461.3 / 4.6).abs() < 1e-12);
        assert!(odd.warnings().iter().any(|w| w.contains("larger than the panel")));
        assert!(paper().warnings().is_empty(), "{:?}", paper().warnings());
    }

    #[test]
    fn bad_files_give_one_line_errors_naming_the_field() {
        let cases: &[(&str, &str, &str)] = &[
            ("\"5mm\"", "\"5.8 furlongs\"", "layout.gap: invalid length `5.8 furlongs`: unknown unit `furlongs`"),
            ("\"5mm\"", "\"1deg\"", "layout.gap: invalid length `1deg`: `deg` is a unit of angle"),
            ("\"5mm\"", "\"-5mm\"", "layout.gap: expected a finite length > 0"),
            ("\"5mm\"", "0", "layout.gap: expected a finite length > 0"),
            ("\"5mm\"", "nan", "layout.gap: invalid length NaN"),
            ("\"4mm\"", "\"0mm\"", "eye.pupil_diameter: expected a finite length > 0"),
            ("[4, 4]", "[0, 4]", "lens_array.count[0]: expected a whole number"),
            ("[400, 400]", "[400, -1]", "display.resolution[1]: expected a whole number"),
            ("gap = ", "gapp = ", "unknown field `gapp`"),
            ("\"square\"", "\"hexagon\"", "unknown variant `hexagon`"),
            (
                "aperture = \"square\"",
                "aperture = \"square\"\naperture_width = \"500um\"",
                "lens_array.aperture_width: expected at most the lens pitch",
            ),
            (
                "aperture = \"square\"",
                "aperture = \"square\"\naperture_width = \"0um\"",
                "lens_array.aperture_width: expected a finite length > 0",
            ),
            ("aperture = \"square\"", "aperture = \"square\"\nlattice = \"-1nm\"", "lens_array.lattice: expected a finite length > 0"),
            ("aperture = \"square\"", "aperture = \"square\"\ndispersion = \"magic\"", "unknown variant `magic`"),
            ("[eye]", "[eye", "t.toml:"),
        ];
        for (from, to, want) in cases {
            let text = PAPER_REAL.replacen(from, to, 1);
            assert_ne!(text, PAPER_REAL, "{from} not in the template");
            let e = sys(&text).unwrap_err().to_string();
            assert!(e.contains(want), "{to}: `{e}` lacks `{want}`");
            assert!(!e.contains('\n'), "multi-line error: {e}");
        }
        // Parse errors carry line and column.
        let e = sys(&PAPER_REAL.replace("\"5mm\"", "\"5 furlongs\"")).unwrap_err().to_string();
        assert!(e.starts_with("t.toml:13:7:"), "{e}");
        let e = sys("[display]\npixel_pitch = \"4.6um\"\n").unwrap_err().to_string();
        assert!(e.contains("missing field"), "{e}");
        assert!(System::from_file(Path::new("/no/such/system.toml")).unwrap_err().to_string().contains("/no/such/system.toml"));
    }
}

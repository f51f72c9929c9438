//! The values of the paper the toolkit is built from, each with where the paper gives it: Fan, Cheng, Chen et
//! al., "Integral imaging near-eye 3D display using a nanoimprint metalens array", eLight 4, 3 (2024).
//! Every other crate takes the paper's numbers from here.

/// Panel pixel pitch: 4.6 um (Sec. 2.1: the micro-display's 5644 PPI).
pub const PIXEL_PITCH: f64 = 4.6e-6;
/// Lens pitch and aperture side: 460 um square lenses, no gaps (Sec. 2.2).
pub const LENS_PITCH: f64 = 460e-6;
/// Lenses in the array: 4 x 4 (Sec. 2.2).
pub const LENS_COUNT: [usize; 2] = [4, 4];
/// Design focal length: 5.8 mm, the array's measured average taken as the design (Sec. 2.2).
pub const FOCAL_LENGTH: f64 = 5.8e-3;
/// Design wavelength: 547 nm, the green at which the array is characterised (Sec. 2.2, Fig. 2e-h).
pub const DESIGN_WAVELENGTH: f64 = 547e-9;
/// Metasurface lattice: 416 nm rectangular cells (Sec. 2.2).
pub const LATTICE: f64 = 416e-9;
/// Nanopillar height: 500 nm (Sec. 2.2).
pub const PILLAR_HEIGHT: f64 = 500e-9;
/// Refractive index of the nanoimprinted pillars: 1.9 (Sec. 2.2, the imprinting adhesive).
pub const PILLAR_INDEX: f64 = 1.9;
/// Refractive index of the glass substrate: 1.46. Not given in the paper; fused silica at 547 nm is assumed.
pub const SUBSTRATE_INDEX: f64 = 1.46;
/// Gap of the real-mode experiment: 5 mm (Sec. 2.4, Fig. 3).
pub const GAP_REAL: f64 = 5e-3;
/// Gap of the AR-mode experiment: 5.74 mm (Sec. 2.5, for green images).
pub const GAP_AR: f64 = 5.74e-3;
/// Measured focal length: 5.8 mm (Sec. 2.2, Fig. 2e, the average over the array).
pub const MEASURED_FOCAL_LENGTH: f64 = 5.8e-3;
/// Measured focal-spot FWHM: 6.6 um (Sec. 2.2, Fig. 2g, Airy fit).
pub const MEASURED_FWHM: f64 = 6.6e-6;
/// Measured depth of focus: 392 um (Sec. 2.2, Fig. 2e, the average over the array).
pub const MEASURED_DOF: f64 = 392e-6;
/// The three colours of the dispersion study: 460, 547 and 630 nm. The paper characterises 547 nm only; the
/// blue and red are typical micro-OLED primaries, assumed.
pub const WAVELENGTHS: [f64; 3] = [460e-9, 547e-9, 630e-9];

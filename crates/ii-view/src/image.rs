//! The fast retinal image: every lens's view of the panel mapped through the lens and the eye, weighted by
//! the pupil, convolved with the beam's PSF, summed incoherently.
//!
//! For lens `c` and retinal sample `q` (world tangents), the first-order optics of [`Beam`] give the pixel
//! whose beam is centred there, `delta = (q - (c - E) A) / kappa`, and where that beam crosses the pupil,
//! `u_c = c - z_e delta / g`. The sample receives `L(c + delta) x gain x clip(u_c - E)` from that lens, for
//! every lens and every pixel of the panel (light from neighbouring elemental images through a lens, the
//! crosstalk that makes repeated images, included); each sample integrates the panel over its own footprint.
//! Every beam through a lens has the same shape, so one
//! kernel per wavelength ([`crate::psf`]) spreads the sum (the image-formation model of Huang & Hua,
//! "Systematic characterization and optimization of 3D light field displays", Opt. Express 25, 18508
//! (2017), with the pupil handled per beam). Only lenses and retinal samples whose beams can reach the
//! pupil are visited; the mapping is separable in x and y, so the inner loop is a table look-up.
//!
//! **Where it is approximate** (reported in [`Diagnostics`] and checked against [`crate::reference`]):
//! - a beam partly clipped by the pupil keeps its unclipped centroid and shape: its position is wrong by up
//!   to `h |beta|` (h the footprint's half-width), which matters when the eye is defocused from the central
//!   depth plane and the pupil cuts many beams (small pupils, eyes off the eyebox);
//! - the first-order lens: beams from pixels far off a lens's axis (crosstalk at large field angles) meet
//!   the hyperbolic lens's off-axis aberrations, which the on-axis kernel does not have.

use crate::eye::{Beam, DiscEdge, Eye, Retina};
use crate::psf::{FocalPsf, Psf, geometric_psf, measured_psf, wave_psf};
use crate::{Error, Result};
use ii_render::system::System;
use ndarray::{Array2, Array3};
use optics_core::conv::{ConvMode, FftConvolver};
use optics_core::fft::Parallelism;
use rayon::prelude::*;

/// The wavelengths of the R, G and B channels: the paper's 630, 547 and 460 nm.
pub const RGB_WAVELENGTHS: [f64; 3] = [630e-9, 547e-9, 460e-9];

/// Field angle (from a lens's axis) beyond which a beam is counted as off-axis in [`Diagnostics`]
/// (0.1 rad, 5.7 deg: the paraxial lens's ray-angle error `theta^3 / 2` there is 5e-4 rad, two retinal
/// samples of the default retina).
pub const MAX_FIELD_ANGLE: f64 = 0.1;

/// Share of off-axis light above which a warning is given. On the paper's system in focus (`metaii study
/// view`), the relative L2 error against the ray-sampled eye is 1.3 % on axis, 1.9 % at a 4 deg view
/// (27 % off-axis), 2.9 % at 6 deg (50 %), 4.2 % at 8 deg (72 %) and 9.4 % at 12 deg (100 %): the warning
/// starts at 8 deg, where the error has tripled from its on-axis value.
pub const MAX_OFF_AXIS_SHARE: f64 = 0.7;

/// Which kernel spreads the beams.
#[derive(Clone, Debug, PartialEq)]
pub enum PsfModel {
    /// Wave optics from the ideal lens design (defocus and diffraction together).
    Wave,
    /// The footprint's geometric defocus blur only (no diffraction).
    Geometric,
    /// A measured focal-plane PSF (at the system's design wavelength; other channels take the same
    /// physical spot, as a diffractive lens gives, at their own first-order focal length), plus geometric
    /// defocus.
    Measured(FocalPsf),
    /// A focal-plane PSF per channel, each computed at that channel's wavelength (the pillar-realised lens,
    /// whose pillars transmit differently at each wavelength), plus geometric defocus.
    PerChannel(Vec<ChannelPsf>),
}

/// One channel's focal-plane PSF for [`PsfModel::PerChannel`].
#[derive(Clone, Debug, PartialEq)]
pub struct ChannelPsf {
    /// The wavelength it was computed at, metres (matched to a channel's to 1e-9, relative).
    pub wavelength: f64,
    /// The focal-plane PSF there.
    pub focal: FocalPsf,
    /// The lens's focal length at that wavelength (the plane of `focal`), metres.
    pub focal_length: f64,
}

/// A kernel for one lens of the array in place of [`ViewOptions::psf`]: a lens that differs from the others,
/// such as a field-corrected edge lens.
#[derive(Clone, Debug, PartialEq)]
pub struct LensPsf {
    /// The lens `[a, b]`: column `a` from the left (-x), row `b` from the bottom (-y), its centre at
    /// `((a + 0.5 - Mx/2) p, (b + 0.5 - My/2) p)`.
    pub lens: [usize; 2],
    /// Its kernel model.
    pub psf: PsfModel,
}

/// Options of a retinal image.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewOptions {
    /// The retina's sampling.
    pub retina: Retina,
    /// The kernel model of every lens not in `lens_psfs`.
    pub psf: PsfModel,
    /// Lenses with a kernel of their own (none by default). Each such lens's mapped view is convolved with its
    /// own kernel and added: one more convolution per lens and channel.
    pub lens_psfs: Vec<LensPsf>,
    /// Wavelength of each RGB channel, metres.
    pub wavelengths: [f64; 3],
    /// Threads for the mapping's rows and the FFTs: `Sequential` runs on the caller's thread alone (results do
    /// not depend on it).
    pub parallelism: Parallelism,
}

impl ViewOptions {
    /// The default: 512 samples over 1.4 times the system's field of view, wave kernels, the paper's RGB.
    pub fn default_for(sys: &System) -> Result<Self> {
        Ok(ViewOptions {
            retina: Retina::default_for(sys)?,
            psf: PsfModel::Wave,
            lens_psfs: Vec::new(),
            wavelengths: RGB_WAVELENGTHS,
            parallelism: Parallelism::Rayon,
        })
    }
}

/// What the fast method knows about its own validity for one image.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Diagnostics {
    /// Fraction of the image's energy carried by beams the pupil clips partly.
    pub clipped_energy_fraction: f64,
    /// Largest centroid error a clipped beam can have, `h |beta|`, radians (0 when nothing is clipped).
    pub clipped_centroid_error_rad: f64,
    /// Fraction of the energy from beams more than [`MAX_FIELD_ANGLE`] off their lens's axis.
    pub off_axis_energy_fraction: f64,
    /// Largest field angle of a contributing beam, radians.
    pub max_field_angle_rad: f64,
    /// Geometric blur of one beam, radians.
    pub beam_blur_rad: f64,
    /// The kernel's share of the beam power inside its window.
    pub psf_window_fraction: f64,
    /// Lenses that contributed.
    pub lenses: usize,
    /// Total light of the mapped image before normalisation (pupil-area units times retinal samples).
    pub energy: f64,
    /// Fraction of the energy that reached the eye from pixels outside the lens's own cell (light from
    /// neighbouring elemental images: the repeated images).
    pub crosstalk_energy_fraction: f64,
    /// Warnings: where this image leaves the method's tested region (empty when it does not).
    pub warnings: Vec<String>,
}

/// A simulated retinal image.
#[derive(Clone, Debug, PartialEq)]
pub struct RetinalImage {
    /// Irradiance per channel `(3, n, n)`, image order, normalised so that an in-focus white layer's
    /// brightest sample is 1 (per channel).
    pub data: Array3<f64>,
    /// The sampling.
    pub retina: Retina,
    /// The normalisers: the unnormalised peak of the white panel per channel (0 for a channel not simulated).
    pub white_peak: [f64; 3],
    /// Per channel diagnostics (default for channels without content).
    pub diagnostics: [Diagnostics; 3],
    /// The kernel model used, one line per simulated channel.
    pub models: Vec<String>,
}

impl RetinalImage {
    /// The channels summed (the figure of merit for a monochrome glyph).
    pub fn luminance(&self) -> Array2<f64> {
        self.data.sum_axis(ndarray::Axis(0))
    }

    /// All warnings of all channels.
    pub fn warnings(&self) -> Vec<String> {
        let mut w: Vec<String> = self.diagnostics.iter().flat_map(|d| d.warnings.iter().cloned()).collect();
        w.dedup();
        w
    }
}

/// The panel, the eye and one lens axis: per retinal column (or row), the panel columns (rows) its sample
/// covers with their overlap weights, the pupil-relative footprint coordinate of the sample's centre, and the
/// span of samples whose beams can reach the pupil.
struct AxisMap {
    /// Per sample: the range of `taps` it uses.
    range: Vec<(u32, u32)>,
    /// (panel index, weight, in the lens's own cell) triples; a sample's weights sum to the fraction of it
    /// that lies on the panel.
    taps: Vec<(u32, f64, bool)>,
    u: Vec<f64>,
    /// The footprint's edges against the pupil at each sample (the clip fraction's per-axis part).
    edges: Vec<[DiscEdge; 2]>,
    field: Vec<f64>,
    span: (usize, usize),
}

/// Parameters of the separable mapping along one axis.
struct Axis {
    /// World tangents of each retinal sample's low edge, centre and high edge.
    q: Vec<[f64; 3]>,
    /// Eye pupil coordinate.
    e: f64,
    /// Panel samples and pitch.
    pixels: usize,
    pitch: f64,
    /// Image-row order (index grows downwards).
    flipped: bool,
    /// Lens pitch (the cell whose pixels are the lens's own elemental image).
    cell: f64,
}

/// Each retinal sample integrates the panel over its own footprint (the box the sample's edges map to),
/// so a pixel's image carries exactly its area whatever the sampling: point sampling would snap every pixel
/// to a whole number of samples.
fn axis_map(axis: &Axis, beam: &Beam, c: f64, reach: f64, r_pupil: f64) -> AxisMap {
    let n = axis.q.len();
    let mut range = vec![(0, 0); n];
    let mut taps = Vec::with_capacity(2 * n);
    let mut u = vec![f64::INFINITY; n];
    let mut field = vec![0.0; n];
    let (mut lo, mut hi) = (n, 0);
    let to_panel = |q: f64| {
        let x = c + (q - (c - axis.e) * beam.vergence) / beam.kappa;
        if axis.flipped { axis.pixels as f64 / 2.0 - x / axis.pitch } else { x / axis.pitch + axis.pixels as f64 / 2.0 }
    };
    for (j, q) in axis.q.iter().enumerate() {
        let delta = (q[1] - (c - axis.e) * beam.vergence) / beam.kappa;
        let uc = c - beam.z_e * delta / beam.gap - axis.e;
        if uc.abs() >= reach {
            continue;
        }
        let (a, b) = (to_panel(q[0]), to_panel(q[2]));
        let (a, b) = (a.min(b), a.max(b));
        let len = b - a;
        let start = taps.len() as u32;
        let (i0, i1) = (a.floor().max(0.0), b.ceil().min(axis.pixels as f64));
        let mut i = i0;
        while i < i1 {
            let w = ((i + 1.0).min(b) - i.max(a)) / len;
            if w > 0.0 {
                let centre = if axis.flipped {
                    (axis.pixels as f64 / 2.0 - i - 0.5) * axis.pitch
                } else {
                    (i + 0.5 - axis.pixels as f64 / 2.0) * axis.pitch
                };
                let own = centre >= c - axis.cell / 2.0 && centre < c + axis.cell / 2.0;
                taps.push((i as u32, w, own));
            }
            i += 1.0;
        }
        if taps.len() as u32 > start {
            range[j] = (start, taps.len() as u32);
            u[j] = uc;
            field[j] = delta / beam.gap;
            lo = lo.min(j);
            hi = hi.max(j + 1);
        }
    }
    let edges = u.iter().map(|&v| beam.footprint_edges(if v.is_finite() { v } else { 0.0 }, r_pupil)).collect();
    AxisMap { range, taps, u, edges, field, span: (lo, hi.max(lo)) }
}

/// Lens centres along one axis, centred: `(a + 0.5 - M/2) p`.
fn centres(count: usize, pitch: f64) -> Vec<f64> {
    (0..count).map(|a| (a as f64 + 0.5 - count as f64 / 2.0) * pitch).collect()
}

struct Warp {
    image: Array2<f64>,
    energy: f64,
    clipped: f64,
    off_axis: f64,
    max_field: f64,
    lenses: usize,
    crosstalk: f64,
}

/// The separable mapping of every lens for one eye, wavelength and retina (reused for every image).
struct Mapping {
    cols: Vec<AxisMap>,
    rows: Vec<AxisMap>,
    n: usize,
    gain: f64,
    inner: f64,
    r_pupil: f64,
    beam: Beam,
    par: Parallelism,
    /// Panel columns.
    panel_cols: usize,
}

impl Mapping {
    fn new(sys: &System, eye: &Eye, beam: &Beam, retina: &Retina, par: Parallelism) -> Self {
        let n = retina.n;
        let (ex, ey, _) = eye.pupil_centre();
        let r_pupil = eye.pupil_radius();
        let h = beam.footprint_width() / 2.0;
        let reach = r_pupil + h * std::f64::consts::SQRT_2;
        let edges = |psi: f64, off: f64| {
            let h = retina.pitch / 2.0;
            [(psi - h - off).tan(), (psi - off).tan(), (psi + h - off).tan()]
        };
        let ax = Axis {
            q: (0..n).map(|j| edges(retina.psi_x(j), eye.view_angle)).collect(),
            e: ex,
            pixels: sys.resolution[0],
            pitch: sys.pixel_pitch,
            flipped: false,
            cell: sys.lens_pitch,
        };
        let ay = Axis {
            q: (0..n).map(|r| edges(retina.psi_y(r), 0.0)).collect(),
            e: ey,
            pixels: sys.resolution[1],
            pitch: sys.pixel_pitch,
            flipped: true,
            cell: sys.lens_pitch,
        };
        Mapping {
            cols: centres(sys.lens_count[0], sys.lens_pitch).iter().map(|&c| axis_map(&ax, beam, c, reach, r_pupil)).collect(),
            rows: centres(sys.lens_count[1], sys.lens_pitch).iter().map(|&c| axis_map(&ay, beam, c, reach, r_pupil)).collect(),
            n,
            gain: beam.gain(r_pupil),
            inner: (r_pupil - h * std::f64::consts::SQRT_2).max(0.0),
            r_pupil,
            beam: *beam,
            par,
            panel_cols: sys.resolution[0],
        }
    }

    /// What lens `(rm, cm)` sends to sample `(r, j)`: the tap-weighted radiance, the part of it from the
    /// lens's own cell, and the share of the beam inside the pupil; `None` when nothing arrives.
    fn beam_at<F: Fn(usize, usize) -> f64>(&self, value: &F, rm: &AxisMap, cm: &AxisMap, r: usize, j: usize) -> Option<(f64, f64, f64)> {
        let ((r0, r1), (c0, c1)) = (rm.range[r], cm.range[j]);
        if r0 == r1 || c0 == c1 {
            return None;
        }
        let (mut v, mut own) = (0.0, 0.0);
        for &(pr, wr, own_r) in &rm.taps[r0 as usize..r1 as usize] {
            for &(pc, wc, own_c) in &cm.taps[c0 as usize..c1 as usize] {
                let x = wr * wc * value(pr as usize, pc as usize);
                v += x;
                if own_r && own_c {
                    own += x;
                }
            }
        }
        if v == 0.0 {
            return None;
        }
        let f = self.clip_at(rm, cm, r, j);
        (f > 0.0).then_some((v, own, f))
    }

    /// The share of lens `(rm, cm)`'s beam at sample `(r, j)` that the pupil passes.
    fn clip_at(&self, rm: &AxisMap, cm: &AxisMap, r: usize, j: usize) -> f64 {
        let (ux, uy) = (cm.u[j], rm.u[r]);
        if self.inner > 0.0 && ux * ux + uy * uy <= self.inner * self.inner {
            return 1.0;
        }
        self.beam.clip_fraction_edges(ux, uy, self.r_pupil, &cm.edges[j], &rm.edges[r])
    }

    /// One sample's irradiance from every lens (no statistics).
    fn at<F: Fn(usize, usize) -> f64>(&self, value: &F, r: usize, j: usize) -> f64 {
        let mut sum = 0.0;
        for rm in &self.rows {
            for cm in &self.cols {
                if let Some((v, _, f)) = self.beam_at(value, rm, cm, r, j) {
                    sum += v * f * self.gain;
                }
            }
        }
        sum
    }

    /// The largest sample over `rows x cols` and where it is.
    fn peak<F: Fn(usize, usize) -> f64 + Sync>(&self, value: &F, rows: &[usize], cols: &[usize]) -> (f64, usize, usize) {
        let row = |&r: &usize| {
            cols.iter().map(|&j| (self.at(value, r, j), r, j)).fold((f64::NEG_INFINITY, 0, 0), |a, b| if b.0 > a.0 { b } else { a })
        };
        // The larger value, ties to the first sample: the same pick in any order of the rows.
        let pick =
            |a: (f64, usize, usize), b: (f64, usize, usize)| if b.0 > a.0 || (b.0 == a.0 && (b.1, b.2) < (a.1, a.2)) { b } else { a };
        let none = (f64::NEG_INFINITY, 0, 0);
        match self.par {
            Parallelism::Sequential => rows.iter().map(row).fold(none, pick),
            Parallelism::Rayon => rows.par_iter().map(row).reduce(|| none, pick),
        }
    }

    /// Accumulate every lens's mapped, pupil-weighted view of `value(row, col)` (radiance in [0, 1]).
    fn apply<F: Fn(usize, usize) -> f64 + Sync>(&self, value: &F) -> Warp {
        self.apply_lenses(value, &|_, _| true)
    }

    /// [`apply`](Self::apply) over the lenses `(b, a)` (row, column of `rows` and `cols`) that `lens` keeps.
    fn apply_lenses<F: Fn(usize, usize) -> f64 + Sync, L: Fn(usize, usize) -> bool + Sync>(&self, value: &F, lens: &L) -> Warp {
        let n = self.n;
        let tan_max = MAX_FIELD_ANGLE.tan();
        let (cols, rows) = (&self.cols, &self.rows);
        let mut image = Array2::zeros((n, n));
        let px = self.panel_cols;
        let one_row = |(r, mut line): (usize, ndarray::ArrayViewMut1<f64>)| {
            let (mut energy, mut clipped, mut off_axis, mut max_field, mut crosstalk) = (0.0, 0.0, 0.0, 0.0f64, 0.0);
            let mut lens_mask = vec![false; rows.len() * cols.len()];
            // The panel rows this sample row sees through lens row b, blended by their taps once (all, and
            // those of the lens's own cell): each sample then reads its column taps alone. The mapping is
            // separable, so this is the per-sample double sum of `beam_at` regrouped.
            let (mut all, mut own_line) = (vec![0.0; px], vec![0.0; px]);
            for (b, rm) in rows.iter().enumerate() {
                let (r0, r1) = rm.range[r];
                if r0 == r1 || !(0..cols.len()).any(|a| lens(b, a)) {
                    continue;
                }
                all.fill(0.0);
                own_line.fill(0.0);
                let (mut lo, mut hi) = (px, 0);
                for &(pr, wr, own_r) in &rm.taps[r0 as usize..r1 as usize] {
                    for pc in 0..px {
                        let x = wr * value(pr as usize, pc);
                        if x != 0.0 {
                            all[pc] += x;
                            if own_r {
                                own_line[pc] += x;
                            }
                            lo = lo.min(pc);
                            hi = hi.max(pc + 1);
                        }
                    }
                }
                if lo >= hi {
                    continue; // a dark panel row: nothing arrives from this lens row
                }
                let fy = rm.field[r];
                for (a, cm) in cols.iter().enumerate().filter(|&(a, _)| lens(b, a)) {
                    for j in cm.span.0..cm.span.1 {
                        let (c0, c1) = cm.range[j];
                        if c0 == c1 {
                            continue;
                        }
                        let (mut v, mut own) = (0.0, 0.0);
                        for &(pc, wc, own_c) in &cm.taps[c0 as usize..c1 as usize] {
                            let pc = pc as usize;
                            v += wc * all[pc];
                            if own_c {
                                own += wc * own_line[pc];
                            }
                        }
                        if v == 0.0 {
                            continue;
                        }
                        let f = self.clip_at(rm, cm, r, j);
                        if f <= 0.0 {
                            continue;
                        }
                        let e = v * f * self.gain;
                        line[j] += e;
                        energy += e;
                        crosstalk += (v - own) * f * self.gain;
                        if f < 1.0 {
                            clipped += e;
                        }
                        let fx = cm.field[j];
                        let t2 = fx * fx + fy * fy;
                        if t2 > tan_max * tan_max {
                            off_axis += e;
                        }
                        max_field = max_field.max(t2);
                        lens_mask[b * cols.len() + a] = true;
                    }
                }
            }
            (energy, clipped, off_axis, max_field, lens_mask, crosstalk)
        };
        let rows_of = image.axis_iter_mut(ndarray::Axis(0));
        let stats: Vec<(f64, f64, f64, f64, Vec<bool>, f64)> = match self.par {
            Parallelism::Sequential => rows_of.enumerate().map(one_row).collect(),
            Parallelism::Rayon => rows_of.into_par_iter().enumerate().map(one_row).collect(),
        };
        let mut used = vec![false; rows.len() * cols.len()];
        let (mut energy, mut clipped, mut off_axis, mut max_field, mut crosstalk) = (0.0, 0.0, 0.0, 0.0f64, 0.0);
        for t in &stats {
            energy += t.0;
            clipped += t.1;
            off_axis += t.2;
            max_field = max_field.max(t.3);
            used.iter_mut().zip(&t.4).for_each(|(u, &l)| *u |= l);
            crosstalk += t.5;
        }
        // The largest tan^2 of the field angle, as an angle (atan is monotonic: taken once).
        let max_field = max_field.sqrt().atan();
        Warp { image, energy, clipped, off_axis, max_field, lenses: used.iter().filter(|&&u| u).count(), crosstalk }
    }
}

impl Warp {
    /// The statistics of two disjoint sets of lenses together (the images are not added: each is convolved
    /// with its own kernel first).
    fn merge_stats(&mut self, o: &Warp) {
        self.energy += o.energy;
        self.clipped += o.clipped;
        self.off_axis += o.off_axis;
        self.max_field = self.max_field.max(o.max_field);
        self.lenses += o.lenses;
        self.crosstalk += o.crosstalk;
    }
}

/// Whether a pixel's centre lies in the lens array's footprint (the LUT lights no other pixel).
fn in_array(sys: &System, r: usize, c: usize) -> bool {
    let (w, h) = sys.array_size();
    let x = (c as f64 + 0.5 - sys.resolution[0] as f64 / 2.0) * sys.pixel_pitch;
    let y = (sys.resolution[1] as f64 / 2.0 - r as f64 - 0.5) * sys.pixel_pitch;
    x.abs() < w / 2.0 && y.abs() < h / 2.0
}

/// The kernel of one channel.
pub fn channel_psf(beam: &Beam, opts: &ViewOptions) -> Result<Psf> {
    let pitch = opts.retina.pitch;
    match &opts.psf {
        PsfModel::Wave => wave_psf(beam, beam.lattice, pitch, opts.parallelism),
        PsfModel::Geometric => Ok(geometric_psf(beam, pitch)),
        PsfModel::Measured(f) => measured_psf(beam, f, beam.focal_length, pitch),
        PsfModel::PerChannel(channels) => {
            let c = channels.iter().find(|c| (c.wavelength / beam.wavelength - 1.0).abs() < 1e-9).ok_or_else(|| {
                Error::invalid(
                    "per-channel PSF",
                    format!("a PSF at the channel's wavelength {:.1} nm", beam.wavelength * 1e9),
                    channels.iter().map(|c| format!("{:.1} nm", c.wavelength * 1e9)).collect::<Vec<_>>().join(", "),
                )
            })?;
            measured_psf(beam, &c.focal, c.focal_length, pitch)
        }
    }
}

/// The unnormalised peak of an in-focus white layer: the white panel (every pixel in the array footprint
/// lit) mapped without a kernel (a uniform region is unchanged by a kernel that sums to one).
pub fn white_peak(sys: &System, eye: &Eye, beam: &Beam, retina: &Retina, par: Parallelism) -> f64 {
    white_of(sys, &Mapping::new(sys, eye, beam, retina, par))
}

fn white_of(sys: &System, m: &Mapping) -> f64 {
    // The white image is smooth at the scale of a few samples (sums of pupil-overlap fractions), so its peak is
    // found on every 4th sample and then refined at full resolution around the best of those.
    let lit: Vec<bool> = (0..sys.resolution[1]).flat_map(|r| (0..sys.resolution[0]).map(move |c| in_array(sys, r, c))).collect();
    let nx = sys.resolution[0];
    let value = |r: usize, c: usize| if lit[r * nx + c] { 1.0 } else { 0.0 };
    let coarse: Vec<usize> = (0..m.n).step_by(4).collect();
    let (_, r0, c0) = m.peak(&value, &coarse, &coarse);
    let near = |k: usize| -> Vec<usize> { (k.saturating_sub(6)..(k + 7).min(m.n)).collect() };
    m.peak(&value, &near(r0), &near(c0)).0
}

/// Check an EIA buffer against the system.
pub fn check_eia(sys: &System, eia: &[u8]) -> Result<()> {
    let [nx, ny] = sys.resolution;
    if eia.len() != nx * ny * 3 {
        return Err(Error::invalid(
            "elemental image array",
            format!("{nx} x {ny} RGB pixels ({} bytes) for this system, got {} bytes", nx * ny * 3, eia.len()),
            "",
        ));
    }
    Ok(())
}

/// One channel's prepared state: its beam, mapping, kernel (and its FFT) and white peak, and the kernels of
/// the lenses that have their own (`(b, a)`: row and column of the mapping).
struct Channel {
    beam: Beam,
    mapping: Mapping,
    psf: Psf,
    conv: FftConvolver,
    lenses: Vec<((usize, usize), Psf, FftConvolver)>,
    white: f64,
}

impl Channel {
    fn heap_bytes(&self) -> u64 {
        let axis = |m: &AxisMap| {
            (m.range.len() * 8
                + m.taps.len() * std::mem::size_of::<(u32, f64, bool)>()
                + (m.u.len() + m.field.len()) * 8
                + m.edges.len() * std::mem::size_of::<[DiscEdge; 2]>()) as u64
        };
        let maps: u64 = self.mapping.cols.iter().chain(&self.mapping.rows).map(axis).sum();
        let lenses: u64 = self.lenses.iter().map(|(_, p, c)| (p.data.len() * 8) as u64 + c.heap_bytes()).sum();
        maps + (self.psf.data.len() * 8) as u64 + self.conv.heap_bytes() + lenses
    }
}

/// A prepared eye: everything that does not depend on the image (per channel, built on first use), so
/// many images seen by one eye cost one mapping and one convolution each.
pub struct Viewer {
    sys: System,
    eye: Eye,
    opts: ViewOptions,
    channels: [Option<Channel>; 3],
}

impl Viewer {
    /// Check the eye and the sampling; channels are prepared when an image first needs them. The viewer keeps
    /// its own copy of the system (a few hundred bytes), so it can be cached apart from it.
    pub fn new(sys: &System, eye: &Eye, opts: &ViewOptions) -> Result<Self> {
        eye.validate()?;
        opts.retina.validate()?;
        let [mx, my] = sys.lens_count;
        for (k, l) in opts.lens_psfs.iter().enumerate() {
            let [a, b] = l.lens;
            if a >= mx || b >= my {
                return Err(Error::invalid(
                    format!("lens_psfs[{k}].lens"),
                    format!("a lens [column, row] of the {mx} x {my} array"),
                    format!("[{a}, {b}]"),
                ));
            }
            if opts.lens_psfs[..k].iter().any(|o| o.lens == l.lens) {
                return Err(Error::invalid(format!("lens_psfs[{k}].lens"), "each lens once", format!("[{a}, {b}] again")));
            }
        }
        Ok(Viewer { sys: sys.clone(), eye: *eye, opts: opts.clone(), channels: [None, None, None] })
    }

    /// The eye this viewer was prepared for.
    pub fn eye(&self) -> &Eye {
        &self.eye
    }

    /// The bytes its prepared channels hold (the mapping's taps, the kernel and its transform), for caches that
    /// bound their memory.
    pub fn heap_bytes(&self) -> u64 {
        let kernel = |m: &PsfModel| match m {
            PsfModel::Measured(f) => f.data.len() as u64 * 8,
            PsfModel::PerChannel(c) => c.iter().map(|c| c.focal.data.len() as u64 * 8).sum(),
            _ => 0,
        };
        let own: u64 = self.opts.lens_psfs.iter().map(|l| kernel(&l.psf)).sum();
        kernel(&self.opts.psf) + own + self.channels.iter().flatten().map(Channel::heap_bytes).sum::<u64>()
    }

    fn channel(&mut self, ch: usize) -> Result<&Channel> {
        if self.channels[ch].is_none() {
            let (sys, opts) = (&self.sys, &self.opts);
            let beam = Beam::new(sys, &self.eye, opts.wavelengths[ch])?;
            let psf = channel_psf(&beam, opts)?;
            let mapping = Mapping::new(sys, &self.eye, &beam, &opts.retina, opts.parallelism);
            let white = white_of(sys, &mapping);
            if white.is_nan() || white <= 0.0 {
                return Err(Error::invalid("eye", "a pupil that sees the display (no beam reaches it from here)", ""));
            }
            let n = opts.retina.n;
            let conv = FftConvolver::new(psf.data.view(), (n, n), ConvMode::Same, opts.parallelism)?;
            let mut lenses = Vec::new();
            for l in &opts.lens_psfs {
                // The lens's options without the other lenses' kernels (which can be large measured images).
                let one = ViewOptions {
                    retina: opts.retina,
                    psf: l.psf.clone(),
                    lens_psfs: Vec::new(),
                    wavelengths: opts.wavelengths,
                    parallelism: opts.parallelism,
                };
                let own = channel_psf(&beam, &one)?;
                let c = FftConvolver::new(own.data.view(), (n, n), ConvMode::Same, opts.parallelism)?;
                lenses.push(((l.lens[1], l.lens[0]), own, c));
            }
            self.channels[ch] = Some(Channel { beam, mapping, psf, conv, lenses, white });
        }
        Ok(self.channels[ch].as_ref().expect("prepared above"))
    }

    /// Prepare the channels marked (R, G, B) now rather than when an image first needs them (a cache that
    /// holds viewers counts their memory after this).
    pub fn prepare(&mut self, channels: [bool; 3]) -> Result<()> {
        for (ch, _) in channels.iter().enumerate().filter(|(_, on)| **on) {
            self.channel(ch)?;
        }
        Ok(())
    }

    /// The retinal image of `eia` (RGB bytes, `Nx x Ny`, row 0 at the top). Channels without content are
    /// not simulated (left zero).
    pub fn image(&mut self, eia: &[u8]) -> Result<RetinalImage> {
        check_eia(&self.sys, eia)?;
        let n = self.opts.retina.n;
        let nx = self.sys.resolution[0];
        let retina = self.opts.retina;
        let eye = self.eye;
        let mut data = Array3::zeros((3, n, n));
        let mut white = [0.0; 3];
        let mut diagnostics: [Diagnostics; 3] = Default::default();
        let mut models = Vec::new();
        for ch in 0..3 {
            if !eia.chunks_exact(3).any(|p| p[ch] != 0) {
                continue;
            }
            let c = self.channel(ch)?;
            let value = |r: usize, col: usize| eia[(r * nx + col) * 3 + ch] as f64 / 255.0;
            let (w, img) = if c.lenses.is_empty() {
                let w = c.mapping.apply(&value);
                let img = c.conv.apply(w.image.view())?;
                (w, img)
            } else {
                // The lenses with the common kernel, then each lens with its own, each convolved and added.
                let own = |b: usize, a: usize| c.lenses.iter().any(|(l, ..)| *l == (b, a));
                let mut w = c.mapping.apply_lenses(&value, &|b, a| !own(b, a));
                let mut img = c.conv.apply(w.image.view())?;
                for ((lb, la), _, conv) in &c.lenses {
                    let wl = c.mapping.apply_lenses(&value, &|b, a| (b, a) == (*lb, *la));
                    img += &conv.apply(wl.image.view())?;
                    w.merge_stats(&wl);
                }
                (w, img)
            };
            data.index_axis_mut(ndarray::Axis(0), ch).assign(&img.mapv(|v| v.max(0.0) / c.white));
            white[ch] = c.white;
            diagnostics[ch] = diagnose(&w, &c.beam, &c.psf, &eye, &retina);
            let own = c.lenses.iter().map(|((b, a), p, _)| format!("; lens [{a}, {b}]: {}", p.model)).collect::<String>();
            models.push(format!("{}: {}{own}", ["red", "green", "blue"][ch], c.psf.model));
        }
        Ok(RetinalImage { data, retina, white_peak: white, diagnostics, models })
    }
}

/// The retinal image of elemental image array `eia` (RGB bytes, `Nx x Ny`, row 0 at the top) shown on
/// `sys`, seen by `eye` (a one-image [`Viewer`]).
pub fn retinal_image(sys: &System, eye: &Eye, eia: &[u8], opts: &ViewOptions) -> Result<RetinalImage> {
    Viewer::new(sys, eye, opts)?.image(eia)
}

fn diagnose(w: &Warp, beam: &Beam, psf: &Psf, eye: &Eye, retina: &Retina) -> Diagnostics {
    let frac = |x: f64| if w.energy > 0.0 { x / w.energy } else { 0.0 };
    let h = beam.footprint_width() / 2.0;
    let mut d = Diagnostics {
        clipped_energy_fraction: frac(w.clipped),
        clipped_centroid_error_rad: if w.clipped > 0.0 { h * beam.beta.abs() } else { 0.0 },
        off_axis_energy_fraction: frac(w.off_axis),
        max_field_angle_rad: w.max_field,
        beam_blur_rad: beam.blur_width(),
        psf_window_fraction: psf.window_fraction,
        lenses: w.lenses,
        energy: w.energy,
        crosstalk_energy_fraction: frac(w.crosstalk),
        warnings: Vec::new(),
    };
    // The light-weighted misplacement the clipped beams can have, against half the beam's diffraction width
    // (the display's resolution). On the paper's system accommodated 10 mm behind the CDP (`metaii study
    // view`): silent with the 4 mm pupil (error 3.3 % against the ray-sampled eye), warning from 2 mm (4.6 %)
    // down to 1 mm (6.4 %) and beyond (18 % at 1 mm accommodated at 100 mm); silent in focus at any pupil.
    let displacement = d.clipped_energy_fraction * d.clipped_centroid_error_rad;
    let tolerance = 0.5 * beam.diffraction_width();
    if displacement > tolerance {
        d.warnings.push(format!(
            "pupil clipping: {:.0} % of the light comes through beams the {:.2} mm pupil cuts, which the fast method may misplace by up to {:.2e} rad ({:.2e} rad on average, over half the beam's diffraction width {:.2e} rad); compare with --method reference",
            100.0 * d.clipped_energy_fraction,
            eye.pupil_diameter * 1e3,
            d.clipped_centroid_error_rad,
            displacement,
            beam.diffraction_width()
        ));
    }
    if d.off_axis_energy_fraction > MAX_OFF_AXIS_SHARE {
        d.warnings.push(format!(
            "field angle: {:.0} % of the light leaves its lens more than {:.1} deg off axis (up to {:.1} deg), where the first-order lens model misplaces beams; compare with --method reference",
            100.0 * d.off_axis_energy_fraction,
            MAX_FIELD_ANGLE.to_degrees(),
            d.max_field_angle_rad.to_degrees()
        ));
    }
    if retina.half_field() < 1e-9 {
        d.warnings.push("empty retina".into());
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    /// The row-blended accumulation equals the per-sample sum over every lens and tap (`Mapping::at`, the
    /// obviously correct form) to rounding, for an eye the pupil clips (off the central depth plane, a
    /// small pupil, off axis).
    #[test]
    fn the_accumulation_equals_the_per_sample_sum() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data");
        let sys = System::from_file(&root.join("systems/paper-real.toml")).unwrap().with_pupil(1.5e-3).unwrap();
        let scene = ii_render::scene::Scene::from_file(&root.join("scenes/paper-real.toml"), &sys, u64::MAX).unwrap();
        let eia = crate::focus::render_eia(&sys, scene.layers).unwrap();
        let eye = Eye::of_system(&sys, -46.25e-3).at_angle(1.5f64.to_radians());
        let beam = Beam::new(&sys, &eye, 547e-9).unwrap();
        let retina = Retina::spanning(72, 0.13).unwrap();
        let m = Mapping::new(&sys, &eye, &beam, &retina, Parallelism::Rayon);
        let nx = sys.resolution[0];
        let value = |r: usize, c: usize| eia[(r * nx + c) * 3 + 1] as f64 / 255.0;
        let w = m.apply(&value);
        let max = w.image.iter().fold(0.0f64, |a, &b| a.max(b));
        assert!(max > 0.1 && w.clipped > 0.0, "a lit image the pupil clips: {max}, {}", w.clipped);
        for r in 0..retina.n {
            for j in 0..retina.n {
                let direct = m.at(&value, r, j);
                assert!((w.image[[r, j]] - direct).abs() <= 1e-12 * max, "({r}, {j}): {} against {direct}", w.image[[r, j]]);
            }
        }
        let total: f64 = w.image.sum();
        assert!((w.energy - total).abs() <= 1e-12 * total);
    }
}

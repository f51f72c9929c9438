//! Outputs that need no whole output plane: on-axis values, line cuts, zoomed windows and y-z maps,
//! evaluated directly from one angular spectrum.

use super::asm::{band_limit, kz};
use super::{Plans, check_z, fft_freq, par_map};
use crate::Error;
use crate::rcwa::dense::Dense;
use faer::Mat;
use ndarray::Array2;
use num_complex::Complex64;
use optics_core::Field;
use optics_core::fft::Parallelism;

/// Steps of the y-z recurrence between exact recomputations of the transfer factor. Every step repeats the
/// rounding of `exp(i kz dz)`, whose phase is near half an ulp of `kz dz`: in fig2 (`kz dz` about 72 rad) 127
/// steps drift by about 1e-12 rad, under the rounding of the exact factor itself (`kz z` about 7e4 rad, an ulp
/// of 1.5e-11). A recomputation costs a complex exponential per plane wave, some twenty steps' work.
const YZ_RESYNC: usize = 128;

/// The angular spectrum of a (zero-padded) field, kept so that any number of distances and output points
/// can be evaluated from it without another FFT.
///
/// `A(fx, fy) = dx dy sum U(x, y) exp(-2 pi i (fx x + fy y))` on the padded frequency grid, and the field at
/// `(x, y, z)` is the inverse sum `df_x df_y sum A H(z) exp(2 pi i (fx x + fy y))` with the exact transfer
/// function `H = exp(i kz z)` (optionally band-limited after Matsushima & Shimobaba 2009). At the input's
/// sample points this is exactly [`super::AngularSpectrum`] with the same padding; between them it is its
/// trigonometric interpolant, so a focal spot can be sampled as finely as wanted (a "zoomed" output,
/// Soummer et al., Opt. Express 15, 15935 (2007), done here as direct matrix sums over the spectrum).
/// The same validity criteria as the FFT form apply: the output repeats with the padded window's period
/// and the sampled transfer function aliases beyond the band limit.
///
/// The spectrum is transformed with the [`Plans`] given to [`Self::new`], and every evaluation runs with
/// their parallelism (each output value is one sum in a fixed order, so the result does not depend on it).
#[derive(Clone, Debug)]
pub struct AngularSpectrumPlane {
    parallelism: Parallelism,
    spectrum: Array2<Complex64>,
    fx: Vec<f64>,
    fy: Vec<f64>,
    dfx: f64,
    dfy: f64,
    k: f64,
    wavelength: f64,
    band_limited: bool,
    /// The carrier's direction sines ([`Self::with_carrier`]; zero without): its frequency `s / lambda` is the
    /// crop's centre, its chief ray's slopes ([`chief_slopes`]) the frame the periodic window moves with.
    carrier: (f64, f64),
}

/// The slopes `(tx, ty) = s / sqrt(1 - |s|^2)` of the ray of direction sines `s`: it crosses the plane at
/// distance z at `(tx z, ty z)`. `|s| < 1`.
pub fn chief_slopes(s: (f64, f64)) -> (f64, f64) {
    let c = (1.0 - (s.0 * s.0 + s.1 * s.1)).sqrt();
    (s.0 / c, s.1 / c)
}

impl AngularSpectrumPlane {
    /// Transform `field`, zero-padded by `pad` (>= 1) in each dimension, by the plans' FFT; the plane keeps
    /// the plans' parallelism for its evaluations.
    pub fn new(field: &Field, pad: usize, band_limited: bool, plans: &Plans) -> Result<Self, Error> {
        super::check_finite(field)?;
        let g = field.grid;
        let (mut spec, _, _) = super::padded_spectrum(field, pad, plans)?;
        let (py, px) = spec.dim();
        let area = g.dx * g.dy;
        spec.mapv_inplace(|v| v * area);
        Ok(AngularSpectrumPlane {
            parallelism: plans.parallelism(),
            spectrum: spec,
            fx: (0..px).map(|k| fft_freq(k, px, g.dx)).collect(),
            fy: (0..py).map(|k| fft_freq(k, py, g.dy)).collect(),
            dfx: 1.0 / (px as f64 * g.dx),
            dfy: 1.0 / (py as f64 * g.dy),
            k: field.k(),
            wavelength: field.wavelength,
            band_limited,
            carrier: (0.0, 0.0),
        })
    }

    /// The same field lit by the plane wave of direction sines `s`, `exp(i k (sx x + sy y))` times it: its
    /// spectrum is this one shifted by `s / lambda`, which is exact and needs no finer sampling, since only the
    /// frequencies' labels move. The periodic copies of the field then travel with the tilt, so an output is
    /// refused only when it lies more than half the padded window from the chief ray's point `(tx z, ty z)`
    /// (`t = s / sqrt(1 - |s|^2)`), and [`Self::crop`] keeps a band around `s / lambda`. Not for a
    /// band-limited plane (its limit is centred on zero frequency), and only once.
    pub fn with_carrier(mut self, s: (f64, f64)) -> Result<Self, Error> {
        let s2 = s.0 * s.0 + s.1 * s.1;
        if !(s.0.is_finite() && s.1.is_finite() && s2 < 1.0) {
            return Err(Error::invalid("carrier", "direction sines with sx^2 + sy^2 < 1", format!("({}, {})", s.0, s.1)));
        }
        if self.band_limited || self.carrier != (0.0, 0.0) {
            return Err(Error::invalid("carrier", "a plane without a band limit or another carrier", ""));
        }
        let (cx, cy) = (s.0 / self.wavelength, s.1 / self.wavelength);
        self.fx.iter_mut().for_each(|f| *f += cx);
        self.fy.iter_mut().for_each(|f| *f += cy);
        self.carrier = s;
        Ok(self)
    }

    /// The parallelism of this plane's evaluations.
    pub fn parallelism(&self) -> Parallelism {
        self.parallelism
    }

    /// The same plane, evaluated with another parallelism.
    pub fn with_parallelism(mut self, parallelism: Parallelism) -> Self {
        self.parallelism = parallelism;
        self
    }

    /// The transfer function at `(fx, fy)` for distance `z`, zero beyond the band limit when band-limited.
    fn h(&self, fx: f64, fy: f64, z: f64, limits: (f64, f64)) -> Complex64 {
        if self.band_limited && (fx.abs() > limits.0 || fy.abs() > limits.1) {
            return Complex64::new(0.0, 0.0);
        }
        (Complex64::i() * kz(self.k, fx, fy) * z).exp()
    }

    fn limits(&self, z: f64) -> (f64, f64) {
        (band_limit(self.wavelength, self.dfx, z), band_limit(self.wavelength, self.dfy, z))
    }

    /// `B(fx) = sum_fy A(fx, fy) H(fx, fy, z) exp(2 pi i fy y)`, one value per fx column.
    fn column_sums(&self, z: f64, y: f64) -> Vec<Complex64> {
        let lim = self.limits(z);
        let two_pi = 2.0 * std::f64::consts::PI;
        let ey: Vec<Complex64> = self.fy.iter().map(|&fy| Complex64::from_polar(1.0, two_pi * fy * y)).collect();
        par_map(self.parallelism, self.fx.len(), |c| {
            let fx = self.fx[c];
            let mut acc = Complex64::new(0.0, 0.0);
            for (r, &fy) in self.fy.iter().enumerate() {
                let a = self.spectrum[[r, c]];
                if a.norm_sqr() > 0.0 {
                    acc += a * self.h(fx, fy, z, lim) * ey[r];
                }
            }
            acc
        })
    }

    /// Refuse output points at distance z outside the padded window (around the chief ray's point with a
    /// carrier): the spectral sums are periodic with the window's period, so such a point would silently return
    /// the field of another place.
    fn check_reach(&self, z: f64, xs: &[f64], ys: &[f64]) -> Result<(), Error> {
        let (hx, hy) = (0.5 / self.dfx, 0.5 / self.dfy);
        let frame = chief_slopes(self.carrier);
        let (x0, y0) = (frame.0 * z, frame.1 * z);
        if let Some(x) = xs.iter().find(|x| x.is_nan() || (*x - x0).abs() > hx) {
            return Err(Error::invalid(
                "output x",
                format!("|x - {x0:.4e} m| <= {hx:.4e} m (half the padded window from the chief ray), got {x:.4e} m; pad more"),
                "",
            ));
        }
        if let Some(y) = ys.iter().find(|y| y.is_nan() || (*y - y0).abs() > hy) {
            return Err(Error::invalid(
                "output y",
                format!("|y - {y0:.4e} m| <= {hy:.4e} m (half the padded window from the chief ray), got {y:.4e} m; pad more"),
                "",
            ));
        }
        Ok(())
    }

    /// The field at `(x, y, z)` for every x in `xs`: a line cut along x at height y.
    pub fn line_x(&self, z: f64, y: f64, xs: &[f64]) -> Result<Vec<Complex64>, Error> {
        check_z(z)?;
        self.check_reach(z, xs, &[y])?;
        let b = self.column_sums(z, y);
        let two_pi = 2.0 * std::f64::consts::PI;
        let scale = self.dfx * self.dfy;
        Ok(par_map(self.parallelism, xs.len(), |j| {
            let x = xs[j];
            b.iter().zip(&self.fx).map(|(bv, &fx)| bv * Complex64::from_polar(1.0, two_pi * fx * x)).sum::<Complex64>() * scale
        }))
    }

    /// The field at `(x, y, z)` for every y in `ys`: a line cut along y at abscissa x.
    pub fn line_y(&self, z: f64, x: f64, ys: &[f64]) -> Result<Vec<Complex64>, Error> {
        check_z(z)?;
        self.check_reach(z, &[x], ys)?;
        let lim = self.limits(z);
        let two_pi = 2.0 * std::f64::consts::PI;
        let ex: Vec<Complex64> = self.fx.iter().map(|&fx| Complex64::from_polar(1.0, two_pi * fx * x)).collect();
        // Row sums over fx first, then the y sum per output point.
        let rows: Vec<Complex64> = par_map(self.parallelism, self.fy.len(), |r| {
            let fy = self.fy[r];
            let mut acc = Complex64::new(0.0, 0.0);
            for (c, &fx) in self.fx.iter().enumerate() {
                let a = self.spectrum[[r, c]];
                if a.norm_sqr() > 0.0 {
                    acc += a * self.h(fx, fy, z, lim) * ex[c];
                }
            }
            acc
        });
        let scale = self.dfx * self.dfy;
        Ok(par_map(self.parallelism, ys.len(), |i| {
            let y = ys[i];
            rows.iter().zip(&self.fy).map(|(rv, &fy)| rv * Complex64::from_polar(1.0, two_pi * fy * y)).sum::<Complex64>() * scale
        }))
    }

    /// The on-axis field `U(0, 0, z)` for every z in `zs`.
    pub fn on_axis(&self, zs: &[f64]) -> Result<Vec<Complex64>, Error> {
        zs.iter().map(|&z| self.line_x(z, 0.0, &[0.0]).map(|v| v[0])).collect()
    }

    /// The field on a window `xs x ys` at distance z, shape `(ys.len(), xs.len())` (grid order: row i at
    /// `ys[i]`): `E_y (A H) E_x^T`, two matrix products over the spectrum, any output pitch (the matrix
    /// Fourier transform of Soummer et al. 2007, with the exact transfer function between its two factors).
    pub fn window(&self, z: f64, xs: &[f64], ys: &[f64]) -> Result<Array2<Complex64>, Error> {
        check_z(z)?;
        self.check_reach(z, xs, ys)?;
        let lim = self.limits(z);
        let two_pi = 2.0 * std::f64::consts::PI;
        let (nfy, nfx) = self.spectrum.dim();
        let scale = self.dfx * self.dfy;
        // The spectrum times the transfer function, and the two Fourier factors E_y[i][r] = scale exp(2 pi i
        // fy_r y_i) and E_x[c][j] = exp(2 pi i fx_c x_j); the products are faer's blocked matrix products.
        let rows: Vec<Vec<Complex64>> = par_map(self.parallelism, nfy, |r| {
            (0..nfx)
                .map(|c| {
                    let a = self.spectrum[[r, c]];
                    if a.norm_sqr() == 0.0 { a } else { a * self.h(self.fx[c], self.fy[r], z, lim) }
                })
                .collect()
        });
        let ah = Mat::<Complex64>::from_fn(nfy, nfx, |r, c| rows[r][c]);
        let ex = Mat::<Complex64>::from_fn(nfx, xs.len(), |c, j| Complex64::from_polar(1.0, two_pi * self.fx[c] * xs[j]));
        let ey = Mat::<Complex64>::from_fn(ys.len(), nfy, |i, r| Complex64::from_polar(scale, two_pi * self.fy[r] * ys[i]));
        let la = Dense::new(self.parallelism);
        let out = la.mul(&ey, &la.mul(&ah, &ex));
        Ok(Array2::from_shape_fn((ys.len(), xs.len()), |(i, j)| out[(i, j)]))
    }

    /// The field on the line `(x, ys)` for each of `nz` equally spaced distances `z0 + i dz`: row i is
    /// `z0 + i dz`, column j is `ys[j]`. The fast form of [`Self::line_y`] for y-z maps and on-axis scans:
    /// along the z steps each plane wave's transfer factor is advanced by one complex multiplication,
    /// `H(z + dz) = H(z) exp(i kz dz)`, and recomputed exactly every 128 steps (`YZ_RESYNC`) so rounding cannot
    /// build up; the y sums are one matrix product. The mirror columns `fx` and `-fx` share `kz`, so their
    /// x-phased amplitudes are added first and stepped once. Same result as [`Self::line_y`] per z (tested).
    pub fn yz_field(&self, z0: f64, dz: f64, nz: usize, x: f64, ys: &[f64]) -> Result<Array2<Complex64>, Error> {
        self.yz_field_along(z0, dz, nz, x, (0.0, 0.0), ys)
    }

    /// [`Self::yz_field`] on a line that moves with z, as a chief ray of slopes `(tx, ty)` does: row i is the
    /// field at `(x + tx z_i, ys[j] + ty z_i, z_i)`. The shift is the factor `exp(2 pi i (fx tx + fy ty) z)`,
    /// which joins the transfer factor's step, so the recurrence costs the same; only with `tx != 0` are the
    /// mirror columns stepped apart (their shifts differ). Same result as [`Self::line_y`] at each z's point
    /// (tested); `(0, 0)` is [`Self::yz_field`], bit for bit.
    pub fn yz_field_along(&self, z0: f64, dz: f64, nz: usize, x: f64, slope: (f64, f64), ys: &[f64]) -> Result<Array2<Complex64>, Error> {
        check_z(z0)?;
        if !(dz.is_finite() && dz >= 0.0) {
            return Err(Error::invalid("dz", "a finite step >= 0", format!("{dz}")));
        }
        let (tx, ty) = slope;
        if !(tx.is_finite() && ty.is_finite()) {
            return Err(Error::invalid("slope", "finite slopes", format!("({tx}, {ty})")));
        }
        let z1 = z0 + dz * nz.saturating_sub(1) as f64;
        check_z(z1)?;
        for z in [z0, z1] {
            let shifted: Vec<f64> = ys.iter().map(|y| y + ty * z).collect();
            self.check_reach(z, &[x + tx * z], &shifted)?;
        }
        let two_pi = 2.0 * std::f64::consts::PI;
        let (nfy, nfx) = self.spectrum.dim();
        let zs: Vec<f64> = (0..nz).map(|i| z0 + dz * i as f64).collect();
        let lims: Vec<(f64, f64)> = zs.iter().map(|&z| self.limits(z)).collect();
        // The column groups whose amplitudes are added before stepping: the columns fx and -fx (exact
        // negatives on the grid) have the same kz, so their x-phased amplitudes step as one, which halves the
        // work for any spectrum and any x. Groups are sorted by |fx|, so the band limit keeps a prefix.
        let negative: std::collections::HashMap<u64, usize> =
            (0..nfx).filter(|&c| self.fx[c] < 0.0).map(|c| (self.fx[c].to_bits(), c)).collect();
        let mut paired = vec![false; nfx];
        let mut groups: Vec<(f64, Vec<usize>)> = Vec::with_capacity(nfx);
        for c in (0..nfx).filter(|&c| self.fx[c] >= 0.0) {
            let mut members = vec![c];
            if let Some(&m) = negative.get(&(-self.fx[c]).to_bits()).filter(|_| self.fx[c] > 0.0 && tx == 0.0) {
                members.push(m);
                paired[m] = true;
            }
            groups.push((self.fx[c], members));
        }
        groups.extend((0..nfx).filter(|&c| self.fx[c] < 0.0 && !paired[c]).map(|c| (-self.fx[c], vec![c])));
        groups.sort_by(|a, b| a.0.total_cmp(&b.0));
        let phase_x: Vec<Complex64> = (0..nfx).map(|c| Complex64::from_polar(1.0, two_pi * self.fx[c] * x)).collect();
        // R[r][i] = sum_c A[r, c] exp(2 pi i fx_c x) H(fx_c, fy_r, z_i), one spectrum row per task.
        let rsum: Vec<Vec<Complex64>> = par_map(self.parallelism, nfy, |r| {
            let fy = self.fy[r];
            let (mut fabs, mut base, mut kzs) = (Vec::with_capacity(groups.len()), Vec::with_capacity(groups.len()), Vec::new());
            for (f, members) in &groups {
                let b: Complex64 = members.iter().map(|&c| self.spectrum[[r, c]] * phase_x[c]).sum();
                if b.norm_sqr() > 0.0 {
                    fabs.push(*f);
                    base.push(b);
                    // The shift's phase rate joins kz's (adding 0 on axis leaves its bits).
                    kzs.push(kz(self.k, self.fx[members[0]], fy) + two_pi * (self.fx[members[0]] * tx + fy * ty));
                }
            }
            let step: Vec<Complex64> = kzs.iter().map(|k| (Complex64::i() * k * dz).exp()).collect();
            let mut p = vec![Complex64::new(0.0, 0.0); base.len()];
            let mut out = vec![Complex64::new(0.0, 0.0); nz];
            for (i, &z) in zs.iter().enumerate() {
                if i % YZ_RESYNC == 0 {
                    for ((pv, b), k) in p.iter_mut().zip(&base).zip(&kzs) {
                        *pv = b * (Complex64::i() * k * z).exp();
                    }
                } else {
                    for (pv, s) in p.iter_mut().zip(&step) {
                        *pv *= s;
                    }
                }
                let (lx, ly) = lims[i];
                if self.band_limited && fy.abs() > ly {
                    continue;
                }
                let kept = if self.band_limited { fabs.partition_point(|&f| f <= lx) } else { p.len() };
                out[i] = p[..kept].iter().sum();
            }
            out
        });
        let scale = self.dfx * self.dfy;
        let ey: Vec<Vec<Complex64>> =
            self.fy.iter().map(|&fy| ys.iter().map(|&y| Complex64::from_polar(scale, two_pi * fy * y)).collect()).collect();
        let rows: Vec<Vec<Complex64>> = par_map(self.parallelism, nz, |i| {
            let mut out = vec![Complex64::new(0.0, 0.0); ys.len()];
            for r in 0..nfy {
                let v = rsum[r][i];
                for (o, e) in out.iter_mut().zip(&ey[r]) {
                    *o += v * e;
                }
            }
            out
        });
        Array2::from_shape_vec((nz, ys.len()), rows.into_iter().flatten().collect())
            .map_err(|e| Error::invalid("yz_field", e.to_string(), ""))
    }

    /// Keep only the plane waves with `|fx - cx| <= max_f` and `|fy - cy| <= max_f` (cycles per metre; `c` the carrier, zero
    /// without one), and return the
    /// fraction of the power dropped. Used when the output region can only be reached by directions inside
    /// that band (light at direction sine s from the aperture misses a window it cannot geometrically reach),
    /// so a field sampled finely for its own structure (a metasurface lattice) costs no more to evaluate than
    /// the band the answer needs. The dropped fraction says how much light went elsewhere.
    pub fn crop(&mut self, max_f: f64) -> f64 {
        let total = self.power();
        // Around the carrier's frequency (zero without one).
        let (cx, cy) = (self.carrier.0 / self.wavelength, self.carrier.1 / self.wavelength);
        let rows: Vec<usize> = (0..self.fy.len()).filter(|&r| (self.fy[r] - cy).abs() <= max_f).collect();
        let cols: Vec<usize> = (0..self.fx.len()).filter(|&c| (self.fx[c] - cx).abs() <= max_f).collect();
        let mut spec = Array2::zeros((rows.len(), cols.len()));
        for (i, &r) in rows.iter().enumerate() {
            for (j, &c) in cols.iter().enumerate() {
                spec[[i, j]] = self.spectrum[[r, c]];
            }
        }
        self.spectrum = spec;
        self.fx = cols.iter().map(|&c| self.fx[c]).collect();
        self.fy = rows.iter().map(|&r| self.fy[r]).collect();
        if total > 0.0 { 1.0 - self.power() / total } else { 0.0 }
    }

    /// Power carried by the plane waves, `df_x df_y sum |A|^2` (by Parseval the input's power before any
    /// [`Self::crop`]; propagating waves keep it along z).
    pub fn power(&self) -> f64 {
        self.spectrum.iter().map(|a| a.norm_sqr()).sum::<f64>() * self.dfx * self.dfy
    }

    /// The spectrum at distance z, `A H(z)`, in natural order (frequencies increasing along both axes) with
    /// the frequencies of its columns and rows and the spacings `(dfx, dfy)`: what an optical transfer
    /// function is computed from (the OTF is the autocorrelation of this).
    pub fn spectrum_at(&self, z: f64) -> Result<SpectrumAt, Error> {
        check_z(z)?;
        let lim = self.limits(z);
        let mut cols: Vec<usize> = (0..self.fx.len()).collect();
        cols.sort_by(|&a, &b| self.fx[a].total_cmp(&self.fx[b]));
        let mut rows: Vec<usize> = (0..self.fy.len()).collect();
        rows.sort_by(|&a, &b| self.fy[a].total_cmp(&self.fy[b]));
        let mut p = Array2::zeros((rows.len(), cols.len()));
        for (i, &r) in rows.iter().enumerate() {
            for (j, &c) in cols.iter().enumerate() {
                p[[i, j]] = self.spectrum[[r, c]] * self.h(self.fx[c], self.fy[r], z, lim);
            }
        }
        Ok(SpectrumAt {
            values: p,
            fx: cols.iter().map(|&c| self.fx[c]).collect(),
            fy: rows.iter().map(|&r| self.fy[r]).collect(),
            dfx: self.dfx,
            dfy: self.dfy,
        })
    }

    /// Frequency spacings `(dfx, dfy)` of the spectrum, cycles per metre: the output repeats with period
    /// `1 / df` along each axis.
    pub fn spacing(&self) -> (f64, f64) {
        (self.dfx, self.dfy)
    }

    /// Intensity map over `(z, y)` at abscissa x: row i is `zs[i]`, column j is `ys[j]`, one line cut per z.
    pub fn yz_intensity(&self, zs: &[f64], x: f64, ys: &[f64]) -> Result<Array2<f64>, Error> {
        let mut m = Array2::zeros((zs.len(), ys.len()));
        for (i, &z) in zs.iter().enumerate() {
            for (j, v) in self.line_y(z, x, ys)?.into_iter().enumerate() {
                m[[i, j]] = v.norm_sqr();
            }
        }
        Ok(m)
    }
}

/// The angular spectrum at one distance, in natural order (see [`AngularSpectrumPlane::spectrum_at`]).
#[derive(Clone, Debug)]
pub struct SpectrumAt {
    /// `A H(z)`, row i at `fy[i]`, column j at `fx[j]`.
    pub values: Array2<Complex64>,
    /// Column frequencies, increasing, cycles per metre.
    pub fx: Vec<f64>,
    /// Row frequencies, increasing, cycles per metre.
    pub fy: Vec<f64>,
    /// Column spacing, cycles per metre.
    pub dfx: f64,
    /// Row spacing, cycles per metre.
    pub dfy: f64,
}

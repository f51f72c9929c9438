//! Dispersive refractive indices, in the format of the refractiveindex.info database (M. N. Polyanskiy,
//! "Refractiveindex.info database of optical constants", Sci. Data 11, 94 (2024); the database's
//! "Dispersion formulas" document gives the nine formulas).
//!
//! - [`Material`]: a database YAML file: formulas 1-9 and tabulated `n`, `k` and `n k` data, each over its
//!   wavelength range. Wavelengths in the files are micrometres; this crate's API takes metres.
//! - [`Index`]: what a user gives where an index is taken: a number (`1.9`), the name of a shipped material
//!   (`fused-silica`, `n-bk7`, `sio2`, `tio2`, `tio2-rutile-o`, `sin`, `air`, `imprint-resin`; data/materials/),
//!   or a path to a YAML file.
//!
//! ```
//! use optics_materials::Index;
//! let silica = Index::parse("fused-silica", ".".as_ref()).unwrap();
//! let (n, k) = silica.nk(587.6e-9).unwrap();
//! assert!((n - 1.45846).abs() < 5e-6 && k == 0.0); // Malitson (1965)
//! assert_eq!(Index::parse("1.9", ".".as_ref()).unwrap().nk(547e-9).unwrap(), (1.9, 0.0));
//! assert!(silica.nk(10e-6).unwrap_err().to_string().contains("0.21 to 6.7 um"));
//! ```

use std::path::Path;
use std::sync::Arc;
use yaml_rust2::{Yaml, YamlLoader};

/// Everything that can go wrong here, as one line naming the file or field.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file or specification is not a valid material.
    #[error("{field}: expected {expected}, got {got}")]
    Invalid {
        /// The file or the specification.
        field: String,
        /// What was expected.
        expected: String,
        /// What was given.
        got: String,
    },
    /// A file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The underlying error.
        source: std::io::Error,
    },
}

/// Result with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

fn invalid(field: &str, expected: impl Into<String>, got: impl ToString) -> Error {
    Error::Invalid { field: field.into(), expected: expected.into(), got: got.to_string() }
}

/// One entry of a file's `DATA` list.
#[derive(Clone, Debug, PartialEq)]
pub enum Data {
    /// `formula N` (1 to 9) with its coefficients, over `range` (um).
    Formula {
        /// The formula's number.
        kind: u8,
        /// Its wavelength range, um.
        range: (f64, f64),
        /// `C1, C2, ...`.
        c: Vec<f64>,
    },
    /// `tabulated n`, `tabulated k` or `tabulated nk`: rows of `(wavelength um, n or NaN, k or NaN)`, sorted.
    Table {
        /// Rows `[um, n, k]`, NaN where the table has no such column.
        rows: Vec<[f64; 3]>,
    },
}

impl Data {
    fn range(&self) -> (f64, f64) {
        match self {
            Data::Formula { range, .. } => *range,
            Data::Table { rows } => (rows[0][0], rows[rows.len() - 1][0]),
        }
    }

    fn has(&self, col: usize) -> bool {
        match self {
            Data::Formula { .. } => col == 1,
            Data::Table { rows } => !rows[0][col].is_nan(),
        }
    }

    /// Column `col` (1: n, 2: k) at `um`, inside the range.
    fn at(&self, um: f64, col: usize) -> f64 {
        match self {
            Data::Formula { kind, c, .. } => formula(*kind, c, um),
            Data::Table { rows } => {
                let i = rows.partition_point(|r| r[0] < um);
                if i == 0 {
                    return rows[0][col];
                }
                if i >= rows.len() {
                    return rows[rows.len() - 1][col];
                }
                let (a, b) = (rows[i - 1], rows[i]);
                let t = (um - a[0]) / (b[0] - a[0]);
                a[col] + t * (b[col] - a[col])
            }
        }
    }
}

/// The refractive index `n` of formula `kind` at `um` micrometres (the database's "Dispersion formulas").
pub fn formula(kind: u8, c: &[f64], um: f64) -> f64 {
    let l2 = um * um;
    let cc = |i: usize| c.get(i - 1).copied().unwrap_or(0.0);
    // Pairs (C_i, C_{i+1}) from index `from`, as many as the file gives.
    let pairs = |from: usize| (from..=c.len()).step_by(2).filter(move |&i| i < c.len()).map(move |i| (cc(i), cc(i + 1)));
    match kind {
        1 => (1.0 + cc(1) + pairs(2).map(|(b, s)| b * l2 / (l2 - s * s)).sum::<f64>()).sqrt(),
        2 => (1.0 + cc(1) + pairs(2).map(|(b, s)| b * l2 / (l2 - s)).sum::<f64>()).sqrt(),
        3 => (cc(1) + pairs(2).map(|(a, p)| a * um.powf(p)).sum::<f64>()).sqrt(),
        4 => {
            // A pole term present only when all four of its coefficients are.
            let term = |i: usize| if c.len() >= i + 3 { cc(i) * um.powf(cc(i + 1)) / (l2 - cc(i + 2).powf(cc(i + 3))) } else { 0.0 };
            let tail: f64 = pairs(10).map(|(a, p)| a * um.powf(p)).sum();
            (cc(1) + term(2) + term(6) + tail).sqrt()
        }
        5 => cc(1) + pairs(2).map(|(a, p)| a * um.powf(p)).sum::<f64>(),
        6 => 1.0 + cc(1) + pairs(2).map(|(b, s)| b / (s - 1.0 / l2)).sum::<f64>(),
        7 => {
            let q = 1.0 / (l2 - 0.028);
            cc(1) + cc(2) * q + cc(3) * q * q + cc(4) * l2 + cc(5) * l2 * l2 + cc(6) * l2 * l2 * l2
        }
        8 => {
            // (n^2 - 1) / (n^2 + 2) = r, so n^2 = (1 + 2r) / (1 - r).
            let r = cc(1) + cc(2) * l2 / (l2 - cc(3)) + cc(4) * l2;
            ((1.0 + 2.0 * r) / (1.0 - r)).sqrt()
        }
        9 => (cc(1) + cc(2) / (l2 - cc(3)) + cc(4) * (um - cc(5)) / ((um - cc(5)).powi(2) + cc(6))).sqrt(),
        _ => f64::NAN,
    }
}

/// A material: a refractiveindex.info database file.
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    /// Its name (the shipped name or the file).
    pub name: String,
    /// The file's REFERENCES, as given (HTML tags and all).
    pub references: String,
    /// The DATA entries.
    pub data: Vec<Data>,
}

impl Material {
    /// Parse a database YAML file's text; `name` names it in errors.
    pub fn from_yaml(text: &str, name: &str) -> Result<Self> {
        let docs = YamlLoader::load_from_str(text).map_err(|e| invalid(name, "a refractiveindex.info YAML file", e))?;
        let doc = docs.first().ok_or_else(|| invalid(name, "a refractiveindex.info YAML file", "an empty file"))?;
        let entries = doc["DATA"].as_vec().filter(|v| !v.is_empty()).ok_or_else(|| invalid(name, "a DATA list", "none"))?;
        let numbers = |field: &str, s: &str| -> Result<Vec<f64>> {
            s.split_whitespace()
                .map(|t| t.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| invalid(&format!("{name}: {field}"), "numbers", t)))
                .collect()
        };
        let mut data = Vec::with_capacity(entries.len());
        for (i, e) in entries.iter().enumerate() {
            let at = |key: &str| format!("DATA[{i}].{key}");
            let kind = e["type"].as_str().ok_or_else(|| invalid(name, format!("{} (a string)", at("type")), "none"))?;
            if let Some(f) = kind.strip_prefix("formula ") {
                let k: u8 = f.trim().parse().ok().filter(|k| (1..=9).contains(k)).ok_or_else(|| invalid(name, "formula 1 to 9", kind))?;
                let range = numbers(&at("wavelength_range"), &scalar_text(&e["wavelength_range"]))?;
                let c = numbers(&at("coefficients"), &scalar_text(&e["coefficients"]))?;
                if range.len() != 2 || !(range[0] > 0.0 && range[1] > range[0]) {
                    return Err(invalid(
                        name,
                        format!("{}: two wavelengths 0 < min < max (um)", at("wavelength_range")),
                        format!("{range:?}"),
                    ));
                }
                // The counts each formula's terms come in (C1, then pairs; formula 4's poles take four each).
                let (ok, want) = match k {
                    1 | 2 | 3 | 5 | 6 => (c.len() % 2 == 1 && c.len() <= 17, "an odd number, at most 17"),
                    4 => (matches!(c.len(), 1 | 5 | 9 | 11 | 13 | 15 | 17), "1, 5, 9, 11, 13, 15 or 17"),
                    7 | 9 => (c.len() <= 6, "at most 6"),
                    _ => (c.len() <= 4, "at most 4"),
                };
                if !ok {
                    return Err(invalid(name, format!("{}: {want} coefficients for formula {k}", at("coefficients")), c.len()));
                }
                data.push(Data::Formula { kind: k, range: (range[0], range[1]), c });
            } else if let Some(cols) = kind.strip_prefix("tabulated ") {
                let layout: &[usize] = match cols.trim() {
                    "n" => &[1],
                    "k" => &[2],
                    "nk" => &[1, 2],
                    other => return Err(invalid(name, format!("{}: tabulated n, k or nk", at("type")), other)),
                };
                let text = e["data"].as_str().ok_or_else(|| invalid(name, format!("{} (rows of numbers)", at("data")), "none"))?;
                let mut rows = Vec::new();
                for line in text.lines().filter(|l| !l.trim().is_empty()) {
                    let v = numbers(&at("data"), line)?;
                    if v.len() != 1 + layout.len() || v[0] <= 0.0 {
                        return Err(invalid(
                            name,
                            format!("{}: rows of a wavelength > 0 and {} value(s)", at("data"), layout.len()),
                            line.trim(),
                        ));
                    }
                    let mut row = [v[0], f64::NAN, f64::NAN];
                    for (j, &col) in layout.iter().enumerate() {
                        row[col] = v[1 + j];
                    }
                    rows.push(row);
                }
                if rows.is_empty() || rows.windows(2).any(|w| w[1][0] <= w[0][0]) {
                    return Err(invalid(
                        name,
                        format!("{}: rows of strictly increasing wavelength", at("data")),
                        format!("{} rows", rows.len()),
                    ));
                }
                data.push(Data::Table { rows });
            } else {
                return Err(invalid(name, format!("{}: formula N or tabulated n, k or nk", at("type")), kind));
            }
        }
        if !data.iter().any(|d| d.has(1)) {
            return Err(invalid(name, "a formula or a table of n", "k only"));
        }
        Ok(Material { name: name.to_string(), references: doc["REFERENCES"].as_str().unwrap_or_default().trim().to_string(), data })
    }

    /// The wavelength range over which `n` is known, metres.
    pub fn range(&self) -> (f64, f64) {
        let (lo, hi) =
            self.data.iter().filter(|d| d.has(1)).map(Data::range).fold((f64::INFINITY, 0.0f64), |(a, b), (c, d)| (a.min(c), b.max(d)));
        (lo * 1e-6, hi * 1e-6)
    }

    /// `(n, k)` at `wavelength` metres: n from the first entry that covers it, k from a table of k where one
    /// covers it (else 0). A wavelength outside the data is refused with the range.
    pub fn nk(&self, wavelength: f64) -> Result<(f64, f64)> {
        let um = wavelength * 1e6;
        let covers = |d: &&Data, col: usize| d.has(col) && (d.range().0..=d.range().1).contains(&um);
        let n = self.data.iter().find(|d| covers(d, 1)).map(|d| d.at(um, 1)).ok_or_else(|| {
            let (lo, hi) = self.range();
            invalid(
                &self.name,
                format!("a wavelength within its data, {} to {} um", trim(lo * 1e6), trim(hi * 1e6)),
                format!("{:.1} nm", wavelength * 1e9),
            )
        })?;
        if !n.is_finite() {
            return Err(invalid(&self.name, "a finite index (the formula has a pole here)", format!("{:.1} nm", wavelength * 1e9)));
        }
        let k = self.data.iter().find(|d| covers(d, 2)).map_or(0.0, |d| d.at(um, 2));
        Ok((n, k))
    }
}

fn trim(v: f64) -> String {
    let s = format!("{v:.4}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// A YAML scalar as text (`coefficients: 0 0.69 ...` is a string, `wavelength_range: 1` a number).
fn scalar_text(y: &Yaml) -> String {
    match y {
        Yaml::String(s) | Yaml::Real(s) => s.clone(),
        Yaml::Integer(i) => i.to_string(),
        _ => String::new(),
    }
}

/// The materials shipped in data/materials/, by name.
pub const SHIPPED: &[(&str, &str)] = &[
    ("fused-silica", include_str!("../../../data/materials/fused-silica.yml")),
    ("n-bk7", include_str!("../../../data/materials/n-bk7.yml")),
    ("sio2", include_str!("../../../data/materials/sio2.yml")),
    ("tio2", include_str!("../../../data/materials/tio2.yml")),
    ("tio2-rutile-o", include_str!("../../../data/materials/tio2-rutile-o.yml")),
    ("sin", include_str!("../../../data/materials/sin.yml")),
    ("air", include_str!("../../../data/materials/air.yml")),
    ("imprint-resin", include_str!("../../../data/materials/imprint-resin.yml")),
];

/// A refractive index as a user gives it.
#[derive(Clone, Debug, PartialEq)]
pub enum Index {
    /// The same `n` at every wavelength (k = 0).
    Constant(f64),
    /// A dispersive material.
    Material(Arc<Material>),
}

impl Index {
    /// Read `spec`: a number, a shipped material's name, or a YAML file (relative to `base`).
    pub fn parse(spec: &str, base: &Path) -> Result<Self> {
        let s = spec.trim();
        if let Ok(n) = s.parse::<f64>() {
            if !(n.is_finite() && n > 0.0) {
                return Err(invalid(spec, "an index > 0", n));
            }
            return Ok(Index::Constant(n));
        }
        if let Some((name, text)) = SHIPPED.iter().find(|(n, _)| n.eq_ignore_ascii_case(s)) {
            return Ok(Index::Material(Arc::new(Material::from_yaml(text, name)?)));
        }
        if s.ends_with(".yml") || s.ends_with(".yaml") {
            let path = base.join(s);
            let meta = std::fs::metadata(&path).map_err(|source| Error::Io { path: path.display().to_string(), source })?;
            if !meta.is_file() || meta.len() > 16 << 20 {
                return Err(invalid(&path.display().to_string(), "a YAML file of at most 16 MiB", format!("{} bytes", meta.len())));
            }
            let text = std::fs::read_to_string(&path).map_err(|source| Error::Io { path: path.display().to_string(), source })?;
            return Ok(Index::Material(Arc::new(Material::from_yaml(&text, &path.display().to_string())?)));
        }
        let names: Vec<&str> = SHIPPED.iter().map(|(n, _)| *n).collect();
        Err(invalid(spec, format!("an index: a number, a material ({}) or a .yml file", names.join(", ")), "an unknown material"))
    }

    /// `(n, k)` at `wavelength` metres.
    pub fn nk(&self, wavelength: f64) -> Result<(f64, f64)> {
        match self {
            Index::Constant(n) => Ok((*n, 0.0)),
            Index::Material(m) => m.nk(wavelength),
        }
    }

    /// A short description: the number, or the material's name.
    pub fn describe(&self) -> String {
        match self {
            Index::Constant(n) => format!("{n}"),
            Index::Material(m) => m.name.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped(name: &str) -> Index {
        Index::parse(name, Path::new(".")).unwrap()
    }

    /// Independent published values, not the database: each shipped material against its own source.
    #[test]
    fn shipped_materials_give_their_sources_published_values() {
        // Malitson (1965): 1.45846 at the helium d line, 587.6 nm.
        assert!((shipped("fused-silica").nk(587.6e-9).unwrap().0 - 1.45846).abs() < 5e-6);
        // SCHOTT N-BK7 catalogue: n_d, n_F, n_C to five decimals (formula 2), and its tabulated k.
        let bk7 = shipped("n-bk7");
        for (nm, n) in [(587.5618, 1.51680), (486.1327, 1.52238), (656.2725, 1.51432)] {
            let got = bk7.nk(nm * 1e-9).unwrap().0;
            assert!((got - n).abs() < 5e-6 + 1e-9, "{nm} nm: {got}");
        }
        assert!(bk7.nk(500e-9).unwrap().1 > 0.0 && bk7.nk(500e-9).unwrap().1 < 1e-7);
        // Ciddor (1996), standard air at 633 nm: n - 1 = 2.7653e-4 (formula 6).
        assert!((shipped("air").nk(632.8e-9).unwrap().0 - 1.00027653).abs() < 5e-8);
        // The assumed resin passes through the paper's n = 1.9 at 547 nm.
        assert!((shipped("imprint-resin").nk(547e-9).unwrap().0 - 1.9).abs() < 1e-5);
    }

    #[test]
    fn tables_interpolate_linearly_and_keep_their_rows() {
        let t = shipped("tio2");
        // Sarkar's table: 0.3000 2.809982 0.592784 and 0.3010 2.813419 0.577750.
        assert_eq!(t.nk(300e-9).unwrap(), (2.809982, 0.592784));
        let (n, k) = t.nk(300.5e-9).unwrap();
        assert!((n - (2.809982 + 2.813419) / 2.0).abs() < 1e-12 && (k - (0.592784 + 0.577750) / 2.0).abs() < 1e-12);
    }

    /// The formulas against each other: the same dispersion written in several of them agrees.
    #[test]
    fn formulas_that_describe_the_same_dispersion_agree() {
        let (b, s) = ([0.6961663, 0.4079426, 0.8974794], [0.0684043, 0.1162414, 9.896161]);
        let f1: Vec<f64> = std::iter::once(0.0).chain(b.iter().zip(&s).flat_map(|(b, s)| [*b, *s])).collect();
        let f2: Vec<f64> = std::iter::once(0.0).chain(b.iter().zip(&s).flat_map(|(b, s)| [*b, s * s])).collect();
        // Formula 4 with C3 = C7 = 2 and C5 = C9 = 2 is a two-term Sellmeier (formula 1).
        let f4 = vec![1.0, b[0], 2.0, s[0], 2.0, b[1], 2.0, s[1], 2.0];
        let two = |l: f64| (1.0 + b[0] * l * l / (l * l - s[0] * s[0]) + b[1] * l * l / (l * l - s[1] * s[1])).sqrt();
        for um in [0.4, 0.547, 0.7, 1.5] {
            assert!((formula(1, &f1, um) - formula(2, &f2, um)).abs() < 1e-12);
            assert!((formula(4, &f4, um) - two(um)).abs() < 1e-12);
            // Polynomial (3) is Cauchy (5) squared when the Cauchy has one term: n = C1 + C2 l^-2.
            let n5 = formula(5, &[1.8, 0.02, -2.0], um);
            let n3 = formula(3, &[1.8 * 1.8, 2.0 * 1.8 * 0.02, -2.0, 0.02 * 0.02, -4.0], um);
            assert!((n3 - n5).abs() < 1e-12);
            // Retro (8) inverts the Lorentz-Lorenz relation of n.
            let n8 = formula(8, &[0.2, 0.05, 0.01, 0.001], um);
            let r = (n8 * n8 - 1.0) / (n8 * n8 + 2.0);
            assert!((r - (0.2 + 0.05 * um * um / (um * um - 0.01) + 0.001 * um * um)).abs() < 1e-12);
            // Exotic (9) with C4 = 0 is formula 2's one-term form shifted: n^2 = C1 + C2 / (l^2 - C3).
            assert!((formula(9, &[2.5, 0.1, 0.02, 0.0, 0.0, 1.0], um).powi(2) - (2.5 + 0.1 / (um * um - 0.02))).abs() < 1e-12);
            // Herzberger (7) with only C1 and C4 is n = C1 + C4 l^2.
            assert!((formula(7, &[1.5, 0.0, 0.0, 0.01], um) - (1.5 + 0.01 * um * um)).abs() < 1e-12);
        }
        // Devore's rutile (formula 4, n^2 = 5.913 + 0.2441 / (l^2 - 0.0803)) at the sodium D line.
        let n = shipped("tio2-rutile-o").nk(589.3e-9).unwrap().0;
        assert!((n * n - (5.913 + 0.2441 / (0.5893f64.powi(2) - 0.0803))).abs() < 1e-12);
    }

    #[test]
    fn numbers_names_files_and_bad_specifications() {
        assert_eq!(Index::parse("1.46", Path::new(".")).unwrap(), Index::Constant(1.46));
        assert!(Index::parse("N-BK7", Path::new(".")).is_ok(), "names are case-insensitive");
        let dir = std::env::temp_dir().join(format!("optics-materials-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("m.yml"), SHIPPED[0].1).unwrap();
        assert_eq!(Index::parse("m.yml", &dir).unwrap().nk(600e-9).unwrap(), shipped("fused-silica").nk(600e-9).unwrap());
        std::fs::write(dir.join("bad.yml"), "DATA:\n  - type: formula 12\n    wavelength_range: 0.2 1\n    coefficients: 1\n").unwrap();
        let e = Index::parse("bad.yml", &dir).unwrap_err().to_string();
        assert!(e.contains("expected formula 1 to 9, got formula 12"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
        let e = Index::parse("unobtainium", Path::new(".")).unwrap_err().to_string();
        assert!(e.starts_with("unobtainium: expected an index: a number, a material (fused-silica"), "{e}");
        assert!(Index::parse("-1", Path::new(".")).is_err());
        let e = shipped("sin").nk(200e-9).unwrap_err().to_string();
        assert_eq!(e, "sin: expected a wavelength within its data, 0.31 to 5.504 um, got 200.0 nm");
    }
}

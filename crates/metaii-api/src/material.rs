//! Refractive indices as requests carry them: a number, or the name of a shipped material or a YAML file of
//! refractiveindex.info's format (`optics_materials`; docs/fab.md lists the shipped ones and their sources).

use crate::error::{Result, bad_input};
use optics_materials::Index;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// An index in a request: a number (`1.9`, JSON `1.9`) or a material (`"fused-silica"`, `"resin.yml"`). A
/// number serialises as a number, so requests written before materials existed still read.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum IndexSpec {
    /// The same index at every wavelength.
    Number(f64),
    /// A shipped material's name, or a YAML file's path (relative to the working folder).
    Material(String),
}

impl From<f64> for IndexSpec {
    fn from(n: f64) -> Self {
        IndexSpec::Number(n)
    }
}

impl std::str::FromStr for IndexSpec {
    type Err = std::convert::Infallible;

    /// A number when the text parses as one, else a material.
    fn from_str(s: &str) -> std::result::Result<Self, Self::Err> {
        Ok(match s.trim().parse::<f64>() {
            Ok(n) => IndexSpec::Number(n),
            Err(_) => IndexSpec::Material(s.to_string()),
        })
    }
}

impl std::fmt::Display for IndexSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            IndexSpec::Number(n) => write!(f, "{n}"),
            IndexSpec::Material(m) => f.write_str(m),
        }
    }
}

impl IndexSpec {
    /// The index, defined at every one of `wavelengths` (metres); errors name `field` (`--n-pillar`) and, for a
    /// material, its wavelength range.
    pub fn resolve(&self, field: &str, wavelengths: &[f64]) -> Result<Index> {
        let index = match self {
            IndexSpec::Number(n) if !(n.is_finite() && *n > 0.0) => {
                return Err(bad_input(format!("{field}: expected a finite index > 0, got {n}")));
            }
            IndexSpec::Number(n) => Index::Constant(*n),
            IndexSpec::Material(m) => Index::parse(m, Path::new("")).map_err(|e| bad_input(format!("{field}: {e}")))?,
        };
        check_range(&index, field, wavelengths)?;
        Ok(index)
    }
}

/// Refuse a material at a wavelength outside its data (the message gives its range).
pub fn check_range(index: &Index, field: &str, wavelengths: &[f64]) -> Result<()> {
    for &l in wavelengths {
        index.nk(l).map_err(|e| bad_input(format!("{field}: {e}")))?;
    }
    Ok(())
}

/// `n 1.9` for a number, `imprint-resin (n 1.9000)` for a material at the wavelength its `(n, k)` is for.
pub fn describe(spec: &IndexSpec, nk: [f64; 2]) -> String {
    match spec {
        IndexSpec::Number(n) => format!("n {n}"),
        IndexSpec::Material(m) if nk[1] > 0.0 => format!("{m} (n {:.4}, k {:.2e})", nk[0], nk[1]),
        IndexSpec::Material(m) => format!("{m} (n {:.4})", nk[0]),
    }
}

/// `(n, k)` of `index` at each of `wavelengths` (checked first by [`check_range`]), for reports.
pub fn nk_at(index: &Index, wavelengths: &[f64]) -> Vec<[f64; 2]> {
    wavelengths.iter().map(|&l| index.nk(l).map_or([f64::NAN; 2], |(n, k)| [n, k])).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_and_materials_parse_serialise_and_resolve() {
        let n: IndexSpec = "1.9".parse().unwrap();
        assert_eq!(n, IndexSpec::Number(1.9));
        assert_eq!(serde_json::to_string(&n).unwrap(), "1.9");
        let m: IndexSpec = serde_json::from_str("\"fused-silica\"").unwrap();
        assert_eq!(m, IndexSpec::Material("fused-silica".into()));
        assert_eq!(m.resolve("--n-substrate", &[547e-9]).unwrap().describe(), "fused-silica");
        assert_eq!(n.resolve("--n-pillar", &[547e-9]).unwrap(), Index::Constant(1.9));
        for (spec, want) in [
            (IndexSpec::Number(0.0), "--n-pillar: expected a finite index > 0, got 0"),
            (IndexSpec::Number(f64::NAN), "--n-pillar: expected a finite index > 0, got NaN"),
            (IndexSpec::Material("unobtainium".into()), "--n-pillar: unobtainium: expected an index"),
            (IndexSpec::Material("imprint-resin".into()), "--n-pillar: imprint-resin: expected a wavelength within its data"),
        ] {
            let e = spec.resolve("--n-pillar", &[547e-9, 250e-9]).unwrap_err().to_string();
            assert!(e.contains(want) && !e.contains('\n'), "`{e}` lacks `{want}`");
        }
    }
}

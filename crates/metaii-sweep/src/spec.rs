//! The sweep spec (TOML): the experiments, the parameters that vary (grid axes and seeded random draws), the
//! fixed ones, the metrics kept; and the points it defines, each a deterministic function of its index.

use crate::error::{Error, Result};
use crate::experiment::{Experiment, Kind};
use optics_core::units::Dimension;
use serde::Serialize;
use std::collections::BTreeMap;

/// A parameter's value at a point: a number in SI units, or a text choice (`shape = "circle"`).
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Value {
    /// SI units (metres, radians) or a plain number.
    Num(f64),
    /// A choice.
    Text(String),
}

impl std::fmt::Display for Value {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            // Rust's shortest round-trip form: the CSV reads back the same f64.
            Value::Num(v) => write!(f, "{v:?}"),
            Value::Text(s) => f.write_str(s),
        }
    }
}

/// One grid axis, its values expanded.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Axis {
    /// The parameter.
    pub name: String,
    /// Its values, in order.
    pub values: Vec<Value>,
}

/// A distribution of a random draw.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Dist {
    /// Normal with mean and standard deviation.
    Normal {
        /// Mean.
        mean: f64,
        /// Standard deviation.
        sd: f64,
    },
    /// Uniform on `[low, high)`.
    Uniform {
        /// Lower bound.
        low: f64,
        /// Upper bound.
        high: f64,
    },
}

/// One randomly drawn parameter.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Draw {
    /// The parameter.
    pub name: String,
    /// Its distribution.
    pub dist: Dist,
}

/// Seeded random samples: `count` joint draws of every `draws` parameter, crossed with the grid.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Random {
    /// Samples.
    pub count: usize,
    /// Seed of the sample stream (sample `s` is drawn from its own generator seeded by `(seed, s)`).
    pub seed: u64,
    /// The parameters drawn.
    pub draws: Vec<Draw>,
}

/// A parsed, checked sweep spec.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Spec {
    /// The experiments run at every point, in order.
    pub experiments: Vec<Experiment>,
    /// The base system (file or built-in name) of `fig2` and `focus-cue`.
    pub system: Option<String>,
    /// The metrics kept, each offered by exactly one of the experiments.
    pub metrics: Vec<String>,
    /// Points per chunk file.
    pub chunk: usize,
    /// Fixed parameters.
    pub base: BTreeMap<String, Value>,
    /// Grid axes (the first varies slowest).
    pub axes: Vec<Axis>,
    /// Random samples (vary fastest).
    pub random: Option<Random>,
}

/// The largest number of points a spec may define.
pub const MAX_POINTS: u64 = 100_000_000;

fn bad(field: &str, expected: impl std::fmt::Display) -> Error {
    Error::Spec(format!("{field}: expected {expected}"))
}

/// A value of parameter `name` of kind `kind` from TOML (a number, or quantity text such as `"600nm"`).
fn value(field: &str, kind: Kind, v: &toml::Value) -> Result<Value> {
    let dim = |d: Dimension, v: &toml::Value| -> Result<f64> {
        match v {
            toml::Value::String(s) => optics_core::units::parse(s, d).map_err(|e| Error::Spec(format!("{field}: {e}"))),
            toml::Value::Float(x) => Ok(*x),
            toml::Value::Integer(i) => Ok(*i as f64),
            _ => Err(bad(field, format!("a {} (a number in SI units or text such as \"600nm\"), got {v}", d.name()))),
        }
    };
    match kind {
        Kind::Length => Ok(Value::Num(dim(Dimension::Length, v)?)),
        Kind::Angle => Ok(Value::Num(dim(Dimension::Angle, v)?)),
        Kind::Number => match v {
            toml::Value::Float(x) if x.is_finite() => Ok(Value::Num(*x)),
            toml::Value::Integer(i) => Ok(Value::Num(*i as f64)),
            _ => Err(bad(field, format!("a finite number, got {v}"))),
        },
        Kind::Integer => match v {
            toml::Value::Integer(i) if *i >= 0 => Ok(Value::Num(*i as f64)),
            _ => Err(bad(field, format!("an integer >= 0, got {v}"))),
        },
        Kind::Text(allowed) => match v {
            toml::Value::String(s) if allowed.contains(&s.as_str()) => Ok(Value::Text(s.clone())),
            _ => Err(bad(field, format!("one of {}, got {v}", allowed.join(", ")))),
        },
    }
}

fn table<'a>(field: &str, v: &'a toml::Value) -> Result<&'a toml::Table> {
    v.as_table().ok_or_else(|| bad(field, format!("a table, got {v}")))
}

fn refuse_unknown(field: &str, t: &toml::Table, known: &[&str]) -> Result<()> {
    match t.keys().find(|k| !known.contains(&k.as_str())) {
        Some(k) => Err(Error::Spec(format!("{field}: unknown key `{k}` (expected {})", known.join(", ")))),
        None => Ok(()),
    }
}

fn usize_of(field: &str, v: &toml::Value) -> Result<usize> {
    match v {
        toml::Value::Integer(i) if *i >= 1 => Ok(*i as usize),
        _ => Err(bad(field, format!("an integer >= 1, got {v}"))),
    }
}

impl Spec {
    /// Parse and check a spec (`path` names it in messages). A relative `system` path is taken relative to
    /// the spec file's folder when a file is there (a spec's tasks may run anywhere: Slurm starts them in the
    /// script's folder).
    pub fn parse(text: &str, path: &str) -> Result<Spec> {
        let doc: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| Error::Spec(format!("{path}: {}", e.message().lines().next().unwrap_or("malformed TOML"))))?;
        let mut spec = Self::from_table(&doc).map_err(|e| match e {
            Error::Spec(m) => Error::Spec(format!("{path}: {m}")),
            e => e,
        })?;
        if let Some(s) = &spec.system
            && std::path::Path::new(s).is_relative()
            && let Some(r) = std::path::Path::new(path).parent().map(|d| d.join(s)).filter(|r| r.is_file())
        {
            spec.system = Some(std::path::absolute(&r).unwrap_or(r).display().to_string());
        }
        Ok(spec)
    }

    fn from_table(doc: &toml::Table) -> Result<Spec> {
        refuse_unknown("spec", doc, &["experiment", "system", "metrics", "chunk", "base", "axis", "random"])?;
        let names: Vec<String> = match doc.get("experiment") {
            Some(toml::Value::String(s)) => vec![s.clone()],
            Some(toml::Value::Array(a)) => a.iter().map(|v| v.as_str().map(str::to_string)).collect::<Option<_>>().unwrap_or_default(),
            _ => Vec::new(),
        };
        if names.is_empty() {
            return Err(bad("experiment", "`rcwa`, `fig2`, `focus-cue` or a list of them"));
        }
        let experiments = names.iter().map(|n| Experiment::parse(n)).collect::<Result<Vec<_>>>()?;
        if experiments.contains(&Experiment::Rcwa) && experiments.len() > 1 {
            return Err(bad("experiment", "`rcwa` alone (a pillar cell has no display to combine it with)"));
        }
        let kind_of = |field: &str, name: &str| -> Result<Kind> {
            experiments.iter().find_map(|e| e.param(name)).ok_or_else(|| {
                let known: Vec<&str> = experiments.iter().flat_map(|e| e.params().iter().map(|p| p.0)).collect();
                Error::Spec(format!("{field}: unknown parameter `{name}` (parameters of {}: {})", names.join(" + "), known.join(", ")))
            })
        };
        let system = match doc.get("system") {
            None => None,
            Some(toml::Value::String(s)) => Some(s.clone()),
            Some(v) => return Err(bad("system", format!("a system file or built-in name, got {v}"))),
        };
        let metrics: Vec<String> = match doc.get("metrics") {
            Some(toml::Value::Array(a)) if !a.is_empty() => {
                a.iter().map(|v| v.as_str().map(str::to_string).ok_or_else(|| bad("metrics", "names"))).collect::<Result<_>>()?
            }
            _ => return Err(bad("metrics", "a non-empty list of metric names")),
        };
        for m in &metrics {
            let offered: Vec<&Experiment> = experiments.iter().filter(|e| e.metrics().contains(&m.as_str())).collect();
            if offered.is_empty() {
                let known: Vec<&str> = experiments.iter().flat_map(|e| e.metrics().iter().copied()).collect();
                return Err(Error::Spec(format!("metrics: unknown metric `{m}` (metrics of {}: {})", names.join(" + "), known.join(", "))));
            }
        }
        if let Some(d) = metrics.iter().enumerate().find(|(i, m)| metrics[..*i].contains(m)) {
            return Err(Error::Spec(format!("metrics: `{}` listed twice", d.1)));
        }
        let chunk = doc.get("chunk").map(|v| usize_of("chunk", v)).transpose()?.unwrap_or(16);
        let mut base = BTreeMap::new();
        if let Some(b) = doc.get("base") {
            for (k, v) in table("base", b)? {
                let kind = kind_of(&format!("base.{k}"), k)?;
                base.insert(k.clone(), value(&format!("base.{k}"), kind, v)?);
            }
        }
        let mut axes = Vec::new();
        if let Some(a) = doc.get("axis") {
            let list = a.as_array().ok_or_else(|| bad("axis", "an array of tables ([[axis]])"))?;
            for (i, item) in list.iter().enumerate() {
                let field = format!("axis[{i}]");
                let t = table(&field, item)?;
                refuse_unknown(&field, t, &["name", "values", "range"])?;
                let name = t.get("name").and_then(|v| v.as_str()).ok_or_else(|| bad(&format!("{field}.name"), "a parameter name"))?;
                let field = format!("axis `{name}`");
                let kind = kind_of(&field, name)?;
                let values = match (t.get("values"), t.get("range")) {
                    (Some(toml::Value::Array(vs)), None) => {
                        vs.iter().map(|v| value(&format!("{field} values"), kind, v)).collect::<Result<Vec<_>>>()?
                    }
                    (None, Some(r)) => range(&field, kind, table(&format!("{field} range"), r)?)?,
                    _ => return Err(bad(&field, "either `values = [...]` or `range = { from, to, count }`")),
                };
                if values.is_empty() {
                    return Err(bad(&field, "at least one value (the range is empty)"));
                }
                if axes.iter().any(|a: &Axis| a.name == name) || base.contains_key(name) {
                    return Err(Error::Spec(format!("{field}: `{name}` is given twice")));
                }
                axes.push(Axis { name: name.to_string(), values });
            }
        }
        let random = match doc.get("random") {
            None => None,
            Some(r) => {
                let t = table("random", r)?;
                refuse_unknown("random", t, &["count", "seed", "draw"])?;
                let count = usize_of("random.count", t.get("count").ok_or_else(|| bad("random.count", "the number of samples"))?)?;
                let seed = match t.get("seed") {
                    None => 1,
                    Some(toml::Value::Integer(i)) if *i >= 0 => *i as u64,
                    Some(v) => return Err(bad("random.seed", format!("an integer >= 0, got {v}"))),
                };
                let list =
                    t.get("draw").and_then(|v| v.as_array()).ok_or_else(|| bad("random.draw", "an array of tables ([[random.draw]])"))?;
                let mut draws = Vec::new();
                for (i, item) in list.iter().enumerate() {
                    let field = format!("random.draw[{i}]");
                    let d = table(&field, item)?;
                    refuse_unknown(&field, d, &["name", "normal", "uniform"])?;
                    let name = d.get("name").and_then(|v| v.as_str()).ok_or_else(|| bad(&format!("{field}.name"), "a parameter name"))?;
                    let field = format!("draw `{name}`");
                    let kind = kind_of(&field, name)?;
                    if matches!(kind, Kind::Text(_)) {
                        return Err(bad(&field, "a numeric parameter (choices are swept with an axis)"));
                    }
                    let num = |t: &toml::Table, k: &str| -> Result<f64> {
                        let v = t.get(k).ok_or_else(|| bad(&format!("{field}.{k}"), "a value"))?;
                        match value(&format!("{field}.{k}"), if matches!(kind, Kind::Integer) { Kind::Number } else { kind }, v)? {
                            Value::Num(x) => Ok(x),
                            Value::Text(_) => unreachable!("numeric kinds give numbers"),
                        }
                    };
                    let dist = match (d.get("normal"), d.get("uniform")) {
                        (Some(n), None) => {
                            let n = table(&field, n)?;
                            refuse_unknown(&format!("{field}.normal"), n, &["mean", "sd"])?;
                            let (mean, sd) = (num(n, "mean")?, num(n, "sd")?);
                            if sd.is_nan() || sd < 0.0 {
                                return Err(bad(&format!("{field}.sd"), format!("a standard deviation >= 0, got {sd}")));
                            }
                            Dist::Normal { mean, sd }
                        }
                        (None, Some(u)) => {
                            let u = table(&field, u)?;
                            refuse_unknown(&format!("{field}.uniform"), u, &["low", "high"])?;
                            let (low, high) = (num(u, "low")?, num(u, "high")?);
                            if high.is_nan() || low.is_nan() || high <= low {
                                return Err(Error::Spec(format!("{field}: expected high > low, got [{low}, {high}] (an empty range)")));
                            }
                            Dist::Uniform { low, high }
                        }
                        _ => return Err(bad(&field, "either `normal = { mean, sd }` or `uniform = { low, high }`")),
                    };
                    if axes.iter().any(|a| a.name == name) || base.contains_key(name) || draws.iter().any(|d: &Draw| d.name == name) {
                        return Err(Error::Spec(format!("{field}: `{name}` is given twice")));
                    }
                    draws.push(Draw { name: name.to_string(), dist });
                }
                if draws.is_empty() {
                    return Err(bad("random.draw", "at least one drawn parameter"));
                }
                Some(Random { count, seed, draws })
            }
        };
        let spec = Spec { experiments, system, metrics, chunk, base, axes, random };
        let n = spec.axes.iter().try_fold(1u64, |p, a| p.checked_mul(a.values.len() as u64));
        let n = n.and_then(|n| n.checked_mul(spec.random.as_ref().map_or(1, |r| r.count as u64)));
        match n {
            Some(n) if n <= MAX_POINTS => Ok(spec),
            _ => Err(Error::Spec(format!("the spec defines more than {MAX_POINTS} points"))),
        }
    }

    /// The number of points.
    pub fn points(&self) -> usize {
        self.axes.iter().map(|a| a.values.len()).product::<usize>() * self.random.as_ref().map_or(1, |r| r.count)
    }

    /// The names of the parameters that vary, in column order: the axes, then the draws (and `sample`).
    pub fn columns(&self) -> Vec<String> {
        let mut c: Vec<String> = self.axes.iter().map(|a| a.name.clone()).collect();
        if let Some(r) = &self.random {
            c.push("sample".into());
            c.extend(r.draws.iter().map(|d| d.name.clone()));
        }
        c
    }

    /// Point `index`'s varying parameters, in [`Spec::columns`] order: grid axes with the first slowest,
    /// then the random sample (fastest), whose draws come from a generator seeded by `(seed, sample)` alone.
    pub fn point(&self, index: usize) -> Vec<(String, Value)> {
        let samples = self.random.as_ref().map_or(1, |r| r.count);
        let (mut grid, sample) = (index / samples, index % samples);
        let mut out = Vec::with_capacity(self.axes.len() + 2);
        let mut idx = vec![0; self.axes.len()];
        for (i, a) in self.axes.iter().enumerate().rev() {
            idx[i] = grid % a.values.len();
            grid /= a.values.len();
        }
        for (a, &i) in self.axes.iter().zip(&idx) {
            out.push((a.name.clone(), a.values[i].clone()));
        }
        if let Some(r) = &self.random {
            out.push(("sample".into(), Value::Num(sample as f64)));
            let mut rng = SplitMix(splitmix(r.seed ^ splitmix(sample as u64)));
            for d in &r.draws {
                let v = match d.dist {
                    Dist::Uniform { low, high } => low + (high - low) * rng.uniform(),
                    Dist::Normal { mean, sd } => {
                        // Box-Muller on (0, 1] x [0, 1).
                        let (u1, u2) = (1.0 - rng.uniform(), rng.uniform());
                        mean + sd * (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
                    }
                };
                let v = if matches!(self.kind(&d.name), Some(Kind::Integer)) { v.round().max(0.0) } else { v };
                out.push((d.name.clone(), Value::Num(v)));
            }
        }
        out
    }

    /// The kind of a parameter of one of the spec's experiments.
    pub fn kind(&self, name: &str) -> Option<Kind> {
        self.experiments.iter().find_map(|e| e.param(name))
    }

    /// Every parameter at point `index`: the base, then the point's (without `sample`).
    pub fn parameters(&self, index: usize) -> BTreeMap<String, Value> {
        self.parameters_of(&self.point(index))
    }

    /// Every parameter of a point already drawn ([`Spec::point`]): the base, then the point's (without `sample`).
    pub fn parameters_of(&self, point: &[(String, Value)]) -> BTreeMap<String, Value> {
        let mut all = self.base.clone();
        all.extend(point.iter().filter(|(k, _)| k != "sample").cloned());
        all
    }

    /// A hash of the spec's meaning (its parsed, expanded form), to refuse resuming into another spec's folder.
    pub fn hash(&self) -> String {
        let text = serde_json::to_string(self).expect("a spec serialises");
        format!("{:016x}", fnv1a(text.as_bytes()))
    }

    /// The experiment each metric comes from.
    pub fn metric_sources(&self) -> Vec<(Experiment, String)> {
        self.metrics
            .iter()
            .map(|m| (*self.experiments.iter().find(|e| e.metrics().contains(&m.as_str())).expect("checked at parse"), m.clone()))
            .collect()
    }
}

fn range(field: &str, kind: Kind, r: &toml::Table) -> Result<Vec<Value>> {
    refuse_unknown(&format!("{field} range"), r, &["from", "to", "count"])?;
    if matches!(kind, Kind::Text(_)) {
        return Err(bad(field, "`values = [...]` for a choice"));
    }
    let get = |k: &str| r.get(k).ok_or_else(|| bad(&format!("{field} range.{k}"), "a value"));
    let num_kind = if matches!(kind, Kind::Integer) { Kind::Number } else { kind };
    let (Value::Num(from), Value::Num(to)) =
        (value(&format!("{field} range.from"), num_kind, get("from")?)?, value(&format!("{field} range.to"), num_kind, get("to")?)?)
    else {
        unreachable!("numeric kinds give numbers")
    };
    let count = match get("count")? {
        toml::Value::Integer(0) => return Err(bad(&format!("{field} range.count"), "at least 1 (the range is empty)")),
        v => usize_of(&format!("{field} range.count"), v)?,
    };
    if count > 1 && (to.is_nan() || from.is_nan() || to <= from) {
        return Err(Error::Spec(format!("{field}: expected to > from, got from {from} to {to} (an empty range)")));
    }
    Ok((0..count)
        .map(|i| {
            let v = if count == 1 { from } else { from + (to - from) * i as f64 / (count - 1) as f64 };
            Value::Num(if matches!(kind, Kind::Integer) { v.round() } else { v })
        })
        .collect())
}

/// FNV-1a, 64 bits: a stable hash (std's is not promised to stay the same across Rust versions).
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3))
}

/// The SplitMix64 generator (Steele, Lea & Flood, OOPSLA 2014): its stream is fixed by this code, so a
/// spec's draws never change with a dependency's version.
struct SplitMix(u64);

impl SplitMix {
    /// A uniform double in [0, 1): the top 53 bits of the next output.
    fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        (splitmix_mix(self.0) >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

fn splitmix_mix(mut x: u64) -> u64 {
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^ (x >> 31)
}

/// SplitMix64's finaliser: spreads nearby seeds over the seed space.
fn splitmix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^ (x >> 31)
}

//! Physical quantities at the edges: parse `4.6um`, `5.8 mm`, `547nm`, `1deg`, `0.02rad`, or a plain SI
//! number, into SI `f64` values.
//!
//! Inside the toolkit every value is an SI `f64` (metres, radians, seconds). Units appear only where people
//! type numbers: command-line flags and configuration files. The newtypes [`Length`], [`Angle`] and
//! [`Duration`] implement `serde::Deserialize` from either a string with a unit or a bare number (taken as SI),
//! so a TOML file may say `gap = "5mm"` or `gap = 0.005`.
//!
//! ```
//! use optics_core::units::{parse, Dimension};
//! assert_eq!(parse("4.6um", Dimension::Length).unwrap(), 4.6e-6);
//! assert!((parse("1deg", Dimension::Angle).unwrap() - std::f64::consts::PI / 180.0).abs() < 1e-15);
//! assert!(parse("5.8 furlongs", Dimension::Length).is_err());
//! assert!(parse("1deg", Dimension::Length).is_err()); // an angle where a length belongs
//! ```

use crate::error::{Error, Result};
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;

/// The physical dimension a quantity must have.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dimension {
    /// Metres.
    Length,
    /// Radians.
    Angle,
    /// Seconds.
    Time,
}

impl Dimension {
    /// The lower-case name used in messages ("length", "angle", "time").
    pub fn name(self) -> &'static str {
        match self {
            Dimension::Length => "length",
            Dimension::Angle => "angle",
            Dimension::Time => "time",
        }
    }
    fn example(self) -> &'static str {
        match self {
            Dimension::Length => "`5.8mm`, `4.6um`, `547nm` or metres",
            Dimension::Angle => "`1deg`, `0.02rad`, `5mrad` or radians",
            Dimension::Time => "`15ms`, `2s` or seconds",
        }
    }
}

/// How a unit converts to SI: a decimal prefix (applied to the decimal exponent, so `4.6um` is exactly the
/// `f64` nearest 4.6e-6, as if typed so) or a factor.
#[derive(Clone, Copy)]
enum Scale {
    Pow10(i32),
    Factor(f64),
}

/// Every unit the parser knows: symbol, dimension, conversion to SI.
const UNITS: &[(&str, Dimension, Scale)] = &[
    ("km", Dimension::Length, Scale::Pow10(3)),
    ("m", Dimension::Length, Scale::Pow10(0)),
    ("cm", Dimension::Length, Scale::Pow10(-2)),
    ("mm", Dimension::Length, Scale::Pow10(-3)),
    ("um", Dimension::Length, Scale::Pow10(-6)),
    ("µm", Dimension::Length, Scale::Pow10(-6)),
    ("μm", Dimension::Length, Scale::Pow10(-6)),
    ("micron", Dimension::Length, Scale::Pow10(-6)),
    ("nm", Dimension::Length, Scale::Pow10(-9)),
    ("pm", Dimension::Length, Scale::Pow10(-12)),
    ("rad", Dimension::Angle, Scale::Pow10(0)),
    ("mrad", Dimension::Angle, Scale::Pow10(-3)),
    ("urad", Dimension::Angle, Scale::Pow10(-6)),
    ("µrad", Dimension::Angle, Scale::Pow10(-6)),
    ("deg", Dimension::Angle, Scale::Factor(std::f64::consts::PI / 180.0)),
    ("°", Dimension::Angle, Scale::Factor(std::f64::consts::PI / 180.0)),
    ("arcmin", Dimension::Angle, Scale::Factor(std::f64::consts::PI / 10_800.0)),
    ("arcsec", Dimension::Angle, Scale::Factor(std::f64::consts::PI / 648_000.0)),
    ("s", Dimension::Time, Scale::Pow10(0)),
    ("ms", Dimension::Time, Scale::Pow10(-3)),
    ("us", Dimension::Time, Scale::Pow10(-6)),
    ("µs", Dimension::Time, Scale::Pow10(-6)),
    ("ns", Dimension::Time, Scale::Pow10(-9)),
    ("min", Dimension::Time, Scale::Factor(60.0)),
    ("h", Dimension::Time, Scale::Factor(3600.0)),
];

/// Parse `text` as a quantity of dimension `dim` and return its SI value.
///
/// Accepted: a decimal number (with optional exponent) followed by optional white space and a unit
/// symbol of the right dimension, or a bare number, taken as already SI. NaN and infinities are refused.
pub fn parse(text: &str, dim: Dimension) -> Result<f64> {
    let err = |reason: String| Error::Quantity { expected: dim.name(), input: text.to_string(), reason };
    let t = text.trim();
    // The number is the longest prefix made of number characters; an `e` is part of it only when
    // digits follow (so `5em` is not taken for an exponent).
    let bytes = t.as_bytes();
    let mut end = 0;
    while end < bytes.len() {
        let c = bytes[end] as char;
        let is_exp =
            (c == 'e' || c == 'E') && end > 0 && bytes.get(end + 1).is_some_and(|n| n.is_ascii_digit() || *n == b'-' || *n == b'+');
        if c.is_ascii_digit() || c == '.' || ((c == '-' || c == '+') && (end == 0 || matches!(bytes[end - 1], b'e' | b'E'))) || is_exp {
            end += 1;
        } else {
            break;
        }
    }
    let (num, unit) = t.split_at(end);
    if num.is_empty() {
        return Err(err(format!("expected a number with a unit, such as {}", dim.example())));
    }
    let not_number = || err(format!("`{num}` is not a number"));
    let (mantissa, exp) = match num.find(['e', 'E']) {
        Some(i) => (&num[..i], num[i + 1..].parse::<i32>().map_err(|_| not_number())?),
        None => (num, 0),
    };
    mantissa.parse::<f64>().map_err(|_| not_number())?;
    let unit = unit.trim();
    let scale = if unit.is_empty() {
        Scale::Pow10(0)
    } else {
        match UNITS.iter().find(|(sym, _, _)| *sym == unit) {
            Some((_, d, f)) if *d == dim => *f,
            Some((_, d, _)) => {
                return Err(err(format!("`{unit}` is a unit of {}, expected a {} such as {}", d.name(), dim.name(), dim.example())));
            }
            None => return Err(err(format!("unknown unit `{unit}`, expected a {} such as {}", dim.name(), dim.example()))),
        }
    };
    let si = match scale {
        Scale::Pow10(p) => format!("{mantissa}e{}", exp.saturating_add(p)).parse::<f64>().map_err(|_| not_number())?,
        Scale::Factor(f) => format!("{mantissa}e{exp}").parse::<f64>().map_err(|_| not_number())? * f,
    };
    if !si.is_finite() {
        return Err(err("the value must be finite".into()));
    }
    Ok(si)
}

/// Format an SI value with a readable unit of its dimension (`5.8 mm`, `547 nm`, `2.29 deg`).
pub fn format(value: f64, dim: Dimension) -> String {
    let (v, u) = match dim {
        Dimension::Length => {
            let a = value.abs();
            if a == 0.0 || !a.is_finite() || a >= 1.0 {
                (value, "m")
            } else if a >= 1e-3 {
                (value * 1e3, "mm")
            } else if a >= 1e-6 {
                (value * 1e6, "um")
            } else {
                (value * 1e9, "nm")
            }
        }
        Dimension::Angle => (value.to_degrees(), "deg"),
        Dimension::Time => {
            if value.abs() >= 1.0 {
                (value, "s")
            } else {
                (value * 1e3, "ms")
            }
        }
    };
    // A value too large for its display unit (1e308 rad in degrees) is shown in the SI unit.
    let (v, u) = if v.is_finite() {
        (v, u)
    } else {
        (
            value,
            match dim {
                Dimension::Length => "m",
                Dimension::Angle => "rad",
                Dimension::Time => "s",
            },
        )
    };
    format!("{} {u}", trim_number(v))
}

fn trim_number(v: f64) -> String {
    // Fixed six decimals in the usual range; beyond it an exponent, so that nothing rounds to 0 or runs to
    // hundreds of digits.
    if v != 0.0 && !(1e-3..1e15).contains(&v.abs()) {
        let s = format!("{v:.6e}");
        let (mantissa, exp) = s.split_once('e').unwrap_or((&s, "0"));
        return format!("{}e{exp}", mantissa.trim_end_matches('0').trim_end_matches('.'));
    }
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s.is_empty() || s == "-" { "0".into() } else { s.to_string() }
}

macro_rules! quantity {
    ($(#[$doc:meta])* $name:ident, $dim:expr) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, PartialEq, PartialOrd, Default)]
        pub struct $name(pub f64);

        impl $name {
            /// The SI value.
            pub fn si(self) -> f64 {
                self.0
            }
        }

        impl std::str::FromStr for $name {
            type Err = Error;
            fn from_str(s: &str) -> Result<Self> {
                parse(s, $dim).map($name)
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(&format(self.0, $dim))
            }
        }

        impl Serialize for $name {
            fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
                s.serialize_f64(self.0)
            }
        }

        impl<'de> Deserialize<'de> for $name {
            fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
                struct V;
                impl serde::de::Visitor<'_> for V {
                    type Value = $name;
                    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                        write!(f, "a {} such as {}", $dim.name(), $dim.example())
                    }
                    fn visit_str<E: serde::de::Error>(self, v: &str) -> std::result::Result<$name, E> {
                        parse(v, $dim).map($name).map_err(E::custom)
                    }
                    fn visit_f64<E: serde::de::Error>(self, v: f64) -> std::result::Result<$name, E> {
                        if v.is_finite() { Ok($name(v)) } else { Err(E::custom(format!("invalid {} {v}: the value must be finite", $dim.name()))) }
                    }
                    fn visit_i64<E: serde::de::Error>(self, v: i64) -> std::result::Result<$name, E> {
                        Ok($name(v as f64))
                    }
                    fn visit_u64<E: serde::de::Error>(self, v: u64) -> std::result::Result<$name, E> {
                        Ok($name(v as f64))
                    }
                }
                d.deserialize_any(V)
            }
        }
    };
}

quantity!(
    /// A length in metres; deserialises from `"5.8mm"` or a number of metres.
    Length,
    Dimension::Length
);
quantity!(
    /// An angle in radians; deserialises from `"1deg"` or a number of radians.
    Angle,
    Dimension::Angle
);
quantity!(
    /// A duration in seconds; deserialises from `"15ms"` or a number of seconds.
    Duration,
    Dimension::Time
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_lengths_with_and_without_space() {
        let cases = [
            ("4.6um", 4.6e-6),
            ("5.8 mm", 5.8e-3),
            ("547nm", 547e-9),
            ("0.005", 0.005),
            ("1e-3m", 1e-3),
            ("460 µm", 460e-6),
            ("-36.25mm", -36.25e-3),
            ("2.5e2um", 250e-6),
        ];
        for (s, v) in cases {
            let got = parse(s, Dimension::Length).unwrap();
            assert_eq!(got, v, "{s}");
        }
    }

    #[test]
    fn parses_angles() {
        assert!((parse("1deg", Dimension::Angle).unwrap() - 1f64.to_radians()).abs() < 1e-16);
        assert_eq!(parse("0.02rad", Dimension::Angle).unwrap(), 0.02);
        assert_eq!(parse("5 mrad", Dimension::Angle).unwrap(), 5e-3);
    }

    #[test]
    fn refuses_unknown_units_and_wrong_dimensions() {
        let e = parse("5.8 furlongs", Dimension::Length).unwrap_err().to_string();
        assert!(e.contains("unknown unit `furlongs`"), "{e}");
        let e = parse("1deg", Dimension::Length).unwrap_err().to_string();
        assert!(e.contains("unit of angle") && e.contains("expected a length"), "{e}");
        let e = parse("3mm", Dimension::Angle).unwrap_err().to_string();
        assert!(e.contains("unit of length"), "{e}");
        for bad in ["", "mm", "nan", "inf", "1e999mm", "five mm", "1.2.3mm"] {
            assert!(parse(bad, Dimension::Length).is_err(), "{bad} accepted");
        }
    }

    #[test]
    fn deserialises_from_string_or_number() {
        #[derive(Deserialize)]
        struct C {
            a: Length,
            b: Length,
            c: Angle,
        }
        let c: C = toml::from_str("a = \"5mm\"\nb = 0.002\nc = \"1deg\"").unwrap();
        assert_eq!(c.a.si(), 5e-3);
        assert_eq!(c.b.si(), 2e-3);
        assert!((c.c.si() - 1f64.to_radians()).abs() < 1e-16);
        let e = toml::from_str::<C>("a = \"5 furlongs\"\nb = 1\nc = 1").err().unwrap().to_string();
        assert!(e.contains("furlongs"), "{e}");
    }

    #[test]
    fn formats_readably() {
        assert_eq!(format(5.8e-3, Dimension::Length), "5.8 mm");
        assert_eq!(format(547e-9, Dimension::Length), "547 nm");
        assert_eq!(Length(4.6e-6).to_string(), "4.6 um");
        // Found by the units fuzz target: 1e308 rad is infinite in degrees; extremes keep an exponent.
        assert_eq!(format(1e308, Dimension::Angle), "1e308 rad");
        assert_eq!(format(1e300, Dimension::Length), "1e300 m");
        assert_eq!(format(2e-15, Dimension::Length), "2e-6 nm");
        for (v, d) in [(1e308, Dimension::Angle), (1e300, Dimension::Length), (2e-15, Dimension::Length), (-3e-20, Dimension::Time)] {
            let back = parse(&format(v, d), d).unwrap();
            assert!((back - v).abs() <= 1e-6 * v.abs(), "{v} -> {} -> {back}", format(v, d));
        }
    }
}

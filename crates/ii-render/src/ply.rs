//! Point clouds from PLY files (ASCII and binary little/big endian), and their resampling into layers.
//!
//! Vertices need `x`, `y`, `z` (any numeric type; metres times the scene's `scale`) and may have `red`,
//! `green`, `blue` (uchar; white when absent). Other properties and elements after the vertices are ignored.

use crate::error::{Error, Result};
use crate::scene::{DiopterBins, Layer, MAX_LAYERS, voxel_index};
use crate::system::System;
use std::path::Path;

/// One coloured point, metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Point {
    /// Position (x, y, z), metres, z signed as the conventions (z < 0 behind the array).
    pub p: [f64; 3],
    /// Colour.
    pub rgb: [u8; 3],
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Format {
    Ascii,
    Binary { little: bool },
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Kind {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Kind {
    fn parse(s: &str) -> Option<Kind> {
        Some(match s {
            "char" | "int8" => Kind::I8,
            "uchar" | "uint8" => Kind::U8,
            "short" | "int16" => Kind::I16,
            "ushort" | "uint16" => Kind::U16,
            "int" | "int32" => Kind::I32,
            "uint" | "uint32" => Kind::U32,
            "float" | "float32" => Kind::F32,
            "double" | "float64" => Kind::F64,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Kind::I8 | Kind::U8 => 1,
            Kind::I16 | Kind::U16 => 2,
            Kind::I32 | Kind::U32 | Kind::F32 => 4,
            Kind::F64 => 8,
        }
    }
    fn read(self, b: &[u8], little: bool) -> f64 {
        macro_rules! get {
            ($t:ty, $n:expr) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                (if little { <$t>::from_le_bytes(a) } else { <$t>::from_be_bytes(a) }) as f64
            }};
        }
        match self {
            Kind::I8 => b[0] as i8 as f64,
            Kind::U8 => b[0] as f64,
            Kind::I16 => get!(i16, 2),
            Kind::U16 => get!(u16, 2),
            Kind::I32 => get!(i32, 4),
            Kind::U32 => get!(u32, 4),
            Kind::F32 => get!(f32, 4),
            Kind::F64 => get!(f64, 8),
        }
    }
}

/// Read the vertices of a PLY file, positions multiplied by `scale` (1 for metres, 1e-3 for millimetres).
pub fn read_ply(path: &Path, scale: f64) -> Result<Vec<Point>> {
    let data = std::fs::read(path).map_err(|source| Error::Io { path: path.into(), source })?;
    let bad = |what: String| Error::Invalid { field: path.display().to_string(), expected: "a PLY file".into(), got: what };
    let end = data.windows(11).position(|w| w == b"end_header\n").ok_or_else(|| bad("no `end_header` line".into()))? + 11;
    let header = std::str::from_utf8(&data[..end]).map_err(|_| bad("a header that is not text".into()))?;
    let mut lines = header.lines();
    if lines.next().map(str::trim) != Some("ply") {
        return Err(bad("no `ply` magic line".into()));
    }
    let (mut format, mut count, mut props, mut in_vertex, mut seen_vertex) = (None, 0usize, Vec::new(), false, false);
    for line in lines {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.as_slice() {
            ["format", "ascii", _] => format = Some(Format::Ascii),
            ["format", "binary_little_endian", _] => format = Some(Format::Binary { little: true }),
            ["format", "binary_big_endian", _] => format = Some(Format::Binary { little: false }),
            ["element", name, n] => {
                if seen_vertex && !in_vertex {
                    continue;
                }
                in_vertex = *name == "vertex";
                if in_vertex {
                    seen_vertex = true;
                    count = n.parse().map_err(|_| bad(format!("vertex count `{n}`")))?;
                } else if !seen_vertex {
                    return Err(bad(format!("element `{name}` before the vertices (only vertex-first files are read)")));
                }
            }
            ["property", "list", ..] if in_vertex => return Err(bad("a list property on vertices".into())),
            ["property", t, name] if in_vertex => {
                props.push((name.to_string(), Kind::parse(t).ok_or_else(|| bad(format!("property type `{t}`")))?));
            }
            _ => {}
        }
    }
    let format = format.ok_or_else(|| bad("no `format` line".into()))?;
    let find = |n: &str| props.iter().position(|(p, _)| p == n);
    let (ix, iy, iz) = match (find("x"), find("y"), find("z")) {
        (Some(a), Some(b), Some(c)) => (a, b, c),
        _ => return Err(bad("vertex properties x, y and z".into())),
    };
    let colour = (find("red"), find("green"), find("blue"));
    let mut points = Vec::with_capacity(count);
    let mut push = |vals: &[f64], k: usize| -> Result<()> {
        let p = [vals[ix] * scale, vals[iy] * scale, vals[iz] * scale];
        if p.iter().any(|v| !v.is_finite()) {
            return Err(bad(format!("a non-finite coordinate at vertex {k}")));
        }
        let rgb = match colour {
            (Some(r), Some(g), Some(b)) => [vals[r] as u8, vals[g] as u8, vals[b] as u8],
            _ => [255, 255, 255],
        };
        points.push(Point { p, rgb });
        Ok(())
    };
    match format {
        Format::Ascii => {
            let body = std::str::from_utf8(&data[end..]).map_err(|_| bad("an ASCII body that is not text".into()))?;
            let mut rows = body.lines().filter(|l| !l.trim().is_empty());
            for k in 0..count {
                let row = rows.next().ok_or_else(|| bad(format!("{count} vertices, the file ends after {k} (truncated)")))?;
                let vals: Vec<f64> = row.split_whitespace().take(props.len()).map(|t| t.parse().unwrap_or(f64::NAN)).collect();
                if vals.len() < props.len() {
                    return Err(bad(format!("{} values in vertex {k}, found {} (truncated or malformed)", props.len(), vals.len())));
                }
                push(&vals, k)?;
            }
        }
        Format::Binary { little } => {
            let stride: usize = props.iter().map(|(_, t)| t.size()).sum();
            let need = count * stride;
            if data.len() - end < need {
                return Err(bad(format!("{count} vertices of {stride} bytes, the file ends after {} bytes (truncated)", data.len() - end)));
            }
            let mut vals = vec![0.0; props.len()];
            for k in 0..count {
                let mut off = end + k * stride;
                for (v, (_, t)) in vals.iter_mut().zip(&props) {
                    *v = t.read(&data[off..], little);
                    off += t.size();
                }
                push(&vals, k)?;
            }
        }
    }
    Ok(points)
}

/// Resample points into `n` layers uniform in diopters over their depth range (all on one side of the array,
/// in front of the eye): each point is projected along the ray through the array centre onto its bin's layer
/// and lights the voxel it lands in (the nearer point wins). Automatic voxel pitch; each layer just covers
/// its points. A point cloud sparser than the voxels leaves holes: black, seen through.
pub fn points_to_layers(points: &[Point], n: usize, sys: &System, source: &str) -> Result<Vec<Layer>> {
    if n == 0 || n > MAX_LAYERS {
        return Err(Error::Invalid { field: "layers".into(), expected: format!("1 to {MAX_LAYERS}"), got: format!("{n}") });
    }
    let bad = |expected: &str, got: String| Error::Invalid { field: source.into(), expected: expected.into(), got };
    let lit: Vec<&Point> = points.iter().filter(|p| p.rgb != [0, 0, 0]).collect();
    if lit.is_empty() {
        return Err(bad("at least one non-black point", "none".into()));
    }
    if let Some(p) = lit.iter().find(|p| p.p[2] == 0.0 || p.p[2] >= sys.eye_relief || p.p[2].signum() != lit[0].p[2].signum()) {
        return Err(bad("depths on one side of the array, non-zero and in front of the eye", format!("z = {:e} m", p.p[2])));
    }
    let bins = DiopterBins::new(lit.iter().map(|p| p.p[2]), n).ok_or_else(|| bad("at least one non-black point", "none".into()))?;
    (0..n)
        .map(|k| {
            let zl = bins.depth(k);
            let v = sys.pixel_pitch * zl.abs() / sys.gap;
            let members: Vec<&&Point> = lit.iter().filter(|p| bins.bin(p.p[2]) == k).collect();
            let half = members.iter().fold(v, |h, p| h.max(p.p[0].abs() * zl / p.p[2]).max(p.p[1].abs() * zl / p.p[2]));
            let w = ((2.0 * half / v).ceil() as usize + 2).min(1 << 14);
            let mut rgb = vec![[0u8; 3]; w * w];
            let mut zbuf = vec![f64::NEG_INFINITY; w * w];
            for p in members {
                let s = zl / p.p[2];
                if let Some(j) = voxel_index(p.p[0] * s, p.p[1] * s, v, w, w)
                    && p.p[2] > zbuf[j]
                {
                    zbuf[j] = p.p[2];
                    rgb[j] = p.rgb;
                }
            }
            Layer::new(zl, v, w, w, rgb, format!("{source}: layer {k} of {n}"))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sys() -> System {
        System::from_toml(include_str!("../../../data/systems/paper-real.toml"), "paper-real.toml".as_ref()).unwrap()
    }

    fn cloud() -> Vec<Point> {
        (0..500)
            .map(|i| Point {
                p: [(i % 25) as f64 * 1e-4 - 1.2e-3, (i / 25) as f64 * 1e-4 - 1e-3, -30e-3 - i as f64 * 4e-5],
                rgb: [(i % 256) as u8, 200, 7],
            })
            .collect()
    }

    fn ascii(points: &[Point]) -> Vec<u8> {
        let mut s = format!(
            "ply\nformat ascii 1.0\ncomment test\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n",
            points.len()
        );
        for p in points {
            s += &format!("{:e} {:e} {:e} {} {} {}\n", p.p[0], p.p[1], p.p[2], p.rgb[0], p.rgb[1], p.rgb[2]);
        }
        s.into_bytes()
    }

    fn binary(points: &[Point], little: bool) -> Vec<u8> {
        let fmt = if little { "binary_little_endian" } else { "binary_big_endian" };
        let mut b = format!("ply\nformat {fmt} 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty double z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n", points.len()).into_bytes();
        for p in points {
            let (x, y) = (p.p[0] as f32, p.p[1] as f32);
            if little {
                b.extend(x.to_le_bytes().iter().chain(&y.to_le_bytes()).chain(&p.p[2].to_le_bytes()));
            } else {
                b.extend(x.to_be_bytes().iter().chain(&y.to_be_bytes()).chain(&p.p[2].to_be_bytes()));
            }
            b.extend_from_slice(&p.rgb);
        }
        b
    }

    #[test]
    fn ascii_and_binary_files_give_the_same_points() {
        let dir = tempfile::tempdir().unwrap();
        let pts = cloud();
        let (a, l, bg) = (dir.path().join("a.ply"), dir.path().join("l.ply"), dir.path().join("b.ply"));
        std::fs::write(&a, ascii(&pts)).unwrap();
        std::fs::write(&l, binary(&pts, true)).unwrap();
        std::fs::write(&bg, binary(&pts, false)).unwrap();
        let (ra, rl, rb) = (read_ply(&a, 1.0).unwrap(), read_ply(&l, 1.0).unwrap(), read_ply(&bg, 1.0).unwrap());
        assert_eq!(ra.len(), 500);
        assert_eq!(rl, rb, "endianness");
        for (p, q) in ra.iter().zip(&rl) {
            // x and y went through f32 in the binary files.
            assert!((p.p[0] - q.p[0]).abs() < 1e-9 && (p.p[1] - q.p[1]).abs() < 1e-9 && (p.p[2] - q.p[2]).abs() < 1e-15 && p.rgb == q.rgb);
        }
        let mm = read_ply(&a, 1e3).unwrap();
        assert!((mm[3].p[2] / ra[3].p[2] - 1e3).abs() < 1e-9);
        let layers = points_to_layers(&ra, 8, &sys(), "a.ply").unwrap();
        assert_eq!(layers.len(), 8);
        let lit: usize = layers.iter().map(|l| l.rgb.iter().filter(|v| **v != [0, 0, 0]).count()).sum();
        assert!(lit > 400 && lit <= 500, "{lit} voxels lit by 500 well-separated points");
    }

    #[test]
    fn malformed_and_truncated_files_are_refused_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let pts = cloud();
        let cases: Vec<(&str, Vec<u8>, &str)> = vec![
            ("nomagic.ply", b"plx\nend_header\n".to_vec(), "magic"),
            ("noend.ply", b"ply\nformat ascii 1.0\n".to_vec(), "end_header"),
            (
                "trunc.ply",
                {
                    let b = binary(&pts, true);
                    b[..b.len() - 5].to_vec()
                },
                "truncated",
            ),
            (
                "truncascii.ply",
                {
                    let b = ascii(&pts);
                    b[..b.len() / 2].to_vec()
                },
                "truncated",
            ),
            (
                "noz.ply",
                b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n".to_vec(),
                "x, y and z",
            ),
            (
                "nan.ply",
                b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 nan -0.03\n"
                    .to_vec(),
                "non-finite",
            ),
            ("type.ply", b"ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n".to_vec(), "property type"),
        ];
        for (name, bytes, want) in cases {
            let p = dir.path().join(name);
            std::fs::write(&p, bytes).unwrap();
            let e = read_ply(&p, 1.0).unwrap_err().to_string();
            assert!(e.contains(name) && e.contains(want) && !e.contains('\n'), "{name}: {e}");
        }
        assert!(points_to_layers(&[], 8, &sys(), "x").is_err());
        let mixed = [Point { p: [0.0, 0.0, -0.03], rgb: [1, 1, 1] }, Point { p: [0.0, 0.0, 0.01], rgb: [1, 1, 1] }];
        assert!(points_to_layers(&mixed, 8, &sys(), "x").unwrap_err().to_string().contains("one side"));
    }
}

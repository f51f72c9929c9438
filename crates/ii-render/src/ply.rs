//! Point clouds from PLY files (ASCII and binary little/big endian), and their resampling into layers.
//!
//! Vertices need `x`, `y`, `z` (any numeric type; metres times the scene's `scale`) and may have `red`,
//! `green`, `blue` (uchar; white when absent). Other properties and elements after the vertices are ignored.

use crate::error::{Error, Result};
use crate::layer::{DiopterBins, Layer, MAX_LAYERS, voxel_index};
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
/// The points may take at most `max_bytes` of memory (refused before they are allocated).
pub fn read_ply(path: &Path, scale: f64, max_bytes: u64) -> Result<Vec<Point>> {
    let data =
        optics_core::io::read_bounded(path, optics_core::io::MAX_DATA_FILE).map_err(|source| Error::Io { path: path.into(), source })?;
    parse_ply(&data, scale, &path.display().to_string(), max_bytes)
}

/// Parse the bytes of a PLY file, as [`read_ply`] reads them; `name` names the file in errors.
pub fn parse_ply(data: &[u8], scale: f64, name: &str, max_bytes: u64) -> Result<Vec<Point>> {
    let bad = |what: String| Error::Invalid { field: name.to_string(), expected: "a PLY file".into(), got: what };
    // The header ends at `end_header` and its line break (LF, or CRLF from Windows tools).
    let end = data
        .windows(10)
        .position(|w| w == b"end_header")
        .and_then(|i| match data.get(i + 10..i + 12) {
            Some([b'\r', b'\n']) => Some(i + 12),
            Some([b'\n', ..]) => Some(i + 11),
            None if data.get(i + 10) == Some(&b'\n') => Some(i + 11),
            _ => None,
        })
        .ok_or_else(|| bad("no `end_header` line".into()))?;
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
    // The declared count is checked against what the file can hold before anything is allocated for it.
    let body = data.len() - end;
    let fits = match format {
        Format::Binary { .. } => count.checked_mul(props.iter().map(|p| p.1.size()).sum::<usize>()).is_some_and(|n| n <= body),
        // At least two bytes (a digit and a separator) per value.
        Format::Ascii => count.checked_mul(2 * props.len()).is_some_and(|n| n <= body),
    };
    if !fits {
        return Err(bad(format!("truncated data: a header declaring {count} vertices, more than the file's {body} bytes of data hold")));
    }
    optics_core::memory::check(
        &format!("{name}: {count} points"),
        optics_core::memory::bytes_of::<Point>(count as u64).saturating_add(data.len() as u64),
        max_bytes,
    )?;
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

/// The points resampled into layers, with what the resampling left empty.
#[derive(Clone, Debug, PartialEq)]
pub struct Resampled {
    /// The layers, one per diopter bin.
    pub layers: Vec<Layer>,
    /// Interior holes left after filling: empty voxels with lit voxels within 2 on both sides along a row,
    /// column or diagonal, as a fraction of the lit voxels (0 for a cloud as dense as the voxels, up to its
    /// concave corners).
    pub hole_fraction: f64,
    /// Voxels lit by the filling, as a fraction of the lit voxels.
    pub filled_fraction: f64,
    /// Lit points beyond what any ray from the panel reaches at their layer: dropped.
    pub outside: usize,
}

/// Whether the empty voxel `(x, y)` has lit voxels on both sides of it along a row, a column or a diagonal,
/// each within `r` voxels (Chebyshev distance): a gap in a surface, not the outside of an object.
fn enclosed(lit: &impl Fn(isize, isize) -> bool, x: isize, y: isize, r: isize) -> bool {
    let seen = |dx: isize, dy: isize| (1..=r).any(|t| lit(x + t * dx, y + t * dy));
    [(1, 0), (0, 1), (1, 1), (1, -1)].iter().any(|&(dx, dy)| seen(dx, dy) && seen(-dx, -dy))
}

fn lit_at(rgb: &[[u8; 3]], w: usize, h: usize) -> impl Fn(isize, isize) -> bool + '_ {
    move |u, v| u >= 0 && v >= 0 && (u as usize) < w && (v as usize) < h && rgb[v as usize * w + u as usize] != [0, 0, 0]
}

/// The bounding box `(x0, x1, y0, y1)` (half-open) of the lit voxels: no voxel outside it is enclosed.
fn lit_box(rgb: &[[u8; 3]], w: usize) -> Option<(usize, usize, usize, usize)> {
    rgb.iter().enumerate().filter(|(_, c)| **c != [0, 0, 0]).fold(None, |b, (i, _)| {
        let (x, y) = (i % w, i / w);
        Some(b.map_or((x, x + 1, y, y + 1), |(x0, x1, y0, y1): (usize, usize, usize, usize)| {
            (x0.min(x), x1.max(x + 1), y0.min(y), y1.max(y + 1))
        }))
    })
}

/// Interior holes of one layer image: empty voxels enclosed within 2 voxels ([`enclosed`]).
fn interior_holes(rgb: &[[u8; 3]], w: usize, h: usize) -> usize {
    let lit = lit_at(rgb, w, h);
    let Some((x0, x1, y0, y1)) = lit_box(rgb, w) else { return 0 };
    (y0 as isize..y1 as isize)
        .flat_map(|y| (x0 as isize..x1 as isize).map(move |x| (x, y)))
        .filter(|&(x, y)| !lit(x, y) && enclosed(&lit, x, y, 2))
        .count()
}

/// Close gaps: an empty voxel with lit voxels of the splat on both sides of it along a row, a column or a
/// diagonal, each within `radius` voxels, takes the colour of the nearest lit voxel in the square window of
/// that radius (Euclidean; the first in row order on ties). Only voxels the points lit count, so gaps of
/// `2 radius` voxels or wider stay open and straight outlines do not grow (concave corners within `radius`
/// do fill in, and objects closer than `2 radius` voxels are bridged). Only the lit bounding box is visited.
fn fill_holes(rgb: &mut [[u8; 3]], w: usize, h: usize, radius: usize) -> usize {
    if radius == 0 {
        return 0;
    }
    let Some((x0, x1, y0, y1)) = lit_box(rgb, w) else { return 0 };
    let src = rgb.to_vec();
    let r = radius as isize;
    let lit = lit_at(&src, w, h);
    let mut filled = 0;
    for y in y0 as isize..y1 as isize {
        for x in x0 as isize..x1 as isize {
            let i = y as usize * w + x as usize;
            if src[i] != [0, 0, 0] || !enclosed(&lit, x, y, r) {
                continue;
            }
            let mut best: Option<(isize, [u8; 3])> = None;
            for dy in -r..=r {
                for dx in -r..=r {
                    let d = dx * dx + dy * dy;
                    if lit(x + dx, y + dy) && best.is_none_or(|(bd, _)| d < bd) {
                        best = Some((d, src[(y + dy) as usize * w + (x + dx) as usize]));
                    }
                }
            }
            if let Some((_, c)) = best {
                rgb[i] = c;
                filled += 1;
            }
        }
    }
    filled
}

/// Resample points into `n` layers uniform in diopters over their depth range (all on one side of the array,
/// in front of the eye): each point is projected along the ray through the array centre onto its bin's layer
/// and lights the voxel it lands in (the nearer point wins). Automatic voxel pitch; each layer just covers
/// its points, clipped to what any ray from the panel through any lens reaches there (points beyond are
/// invisible to every renderer and dropped, [`Resampled::outside`]). A point cloud sparser than the voxels
/// leaves holes, black and seen through; `fill` closes the ones within `fill` voxels of a lit voxel (nearest
/// lit colour), and [`Resampled::hole_fraction`] reports what is left (the detector of a too-sparse cloud).
/// The layers' voxels are counted before they are allocated and refused beyond `max_bytes`.
pub fn points_to_layers(points: &[Point], n: usize, fill: usize, sys: &System, source: &str, max_bytes: u64) -> Result<Resampled> {
    if n == 0 || n > MAX_LAYERS {
        return Err(Error::Invalid { field: "layers".into(), expected: format!("1 to {MAX_LAYERS}"), got: format!("{n}") });
    }
    if fill > MAX_FILL {
        return Err(Error::Invalid { field: "points.fill".into(), expected: format!("0 to {MAX_FILL} voxels"), got: format!("{fill}") });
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
    // Each layer's depth, voxel pitch, members and width, planned before any voxel is allocated.
    let mut members: Vec<Vec<&Point>> = vec![Vec::new(); n];
    for p in &lit {
        members[bins.bin(p.p[2])].push(p);
    }
    let mut outside = 0usize;
    let mut plan: Vec<(f64, f64, usize)> = Vec::with_capacity(n);
    for (k, members) in members.iter_mut().enumerate() {
        let zl = bins.depth(k);
        let v = sys.pixel_pitch * zl.abs() / sys.gap;
        let (rx, ry) = crate::scene::ray_reach_any(sys, zl);
        let extent = |p: &Point| (p.p[0].abs() * zl / p.p[2]).max(p.p[1].abs() * zl / p.p[2]);
        let before = members.len();
        members.retain(|p| extent(p) <= rx.max(ry));
        outside += before - members.len();
        let half = members.iter().fold(v, |h, p| h.max(extent(p)));
        // Clamped in f64 first: a huge extent must not overflow the cast.
        let w = ((2.0 * half / v).ceil().min(MAX_WIDTH as f64) as usize + 2).min(MAX_WIDTH);
        plan.push((zl, v, w));
    }
    if outside == lit.len() {
        return Err(bad(
            "points within what the panel's rays reach (is points.scale right?)",
            format!("all {outside} lit points beyond it, e.g. at ({:e}, {:e}, {:e}) m", lit[0].p[0], lit[0].p[1], lit[0].p[2]),
        ));
    }
    let voxels = |w: usize| (w as u64).pow(2);
    // The layers (at most max_heap_bytes) stay; one layer's depth buffer (8 a voxel) and hole-filling copy (3)
    // are transient.
    let bytes = plan.iter().map(|&(.., w)| crate::layer::max_heap_bytes(w as u64, w as u64)).sum::<u64>()
        + plan.iter().map(|&(.., w)| 11 * voxels(w)).max().unwrap_or(0);
    optics_core::memory::check(&format!("{source}: {n} point layers"), bytes, max_bytes)?;
    let (mut lit_voxels, mut holes, mut filled) = (0usize, 0usize, 0usize);
    let layers = plan
        .iter()
        .zip(&members)
        .enumerate()
        .map(|(k, (&(zl, v, w), members))| {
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
            lit_voxels += rgb.iter().filter(|c| **c != [0, 0, 0]).count();
            filled += fill_holes(&mut rgb, w, w, fill);
            holes += interior_holes(&rgb, w, w);
            Layer::new(zl, v, w, w, rgb, format!("{source}: layer {k} of {n}"))
        })
        .collect::<Result<Vec<_>>>()?;
    let lit_voxels = lit_voxels.max(1) as f64;
    Ok(Resampled { layers, hole_fraction: holes as f64 / lit_voxels, filled_fraction: filled as f64 / lit_voxels, outside })
}

/// The widest resampled layer, voxels.
pub const MAX_WIDTH: usize = 1 << 14;

/// The largest hole-filling radius, voxels.
pub const MAX_FILL: usize = 16;

/// The interior-hole fraction above which a point cloud is warned about as too sparse for its voxels.
pub const MAX_HOLES: f64 = 0.05;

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
        let (ra, rl, rb) =
            (read_ply(&a, 1.0, u64::MAX).unwrap(), read_ply(&l, 1.0, u64::MAX).unwrap(), read_ply(&bg, 1.0, u64::MAX).unwrap());
        assert_eq!(ra.len(), 500);
        assert_eq!(rl, rb, "endianness");
        for (p, q) in ra.iter().zip(&rl) {
            // x and y went through f32 in the binary files.
            assert!((p.p[0] - q.p[0]).abs() < 1e-9 && (p.p[1] - q.p[1]).abs() < 1e-9 && (p.p[2] - q.p[2]).abs() < 1e-15 && p.rgb == q.rgb);
        }
        let mm = read_ply(&a, 1e3, u64::MAX).unwrap();
        assert!((mm[3].p[2] / ra[3].p[2] - 1e3).abs() < 1e-9);
        let layers = points_to_layers(&ra, 8, 0, &sys(), "a.ply", u64::MAX).unwrap().layers;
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
            let e = read_ply(&p, 1.0, u64::MAX).unwrap_err().to_string();
            assert!(e.contains(name) && e.contains(want) && !e.contains('\n'), "{name}: {e}");
        }
        assert!(points_to_layers(&[], 8, 0, &sys(), "x", u64::MAX).is_err());
        assert!(points_to_layers(&pts, 8, MAX_FILL + 1, &sys(), "x", u64::MAX).unwrap_err().to_string().contains("points.fill"));
        let mixed = [Point { p: [0.0, 0.0, -0.03], rgb: [1, 1, 1] }, Point { p: [0.0, 0.0, 0.01], rgb: [1, 1, 1] }];
        assert!(points_to_layers(&mixed, 8, 0, &sys(), "x", u64::MAX).unwrap_err().to_string().contains("one side"));
    }

    /// A plane of points one per voxel (a quarter voxel off the voxel edges), and the same plane with every other point dropped in x and y: the
    /// sparse one leaves three quarters of its voxels as holes (flagged by the detector); filling with radius
    /// 1 closes them with the neighbours' colours, and the dense plane is neither flagged nor changed.
    #[test]
    fn sparse_clouds_are_detected_and_filled() {
        let s = sys();
        let z: f64 = -40e-3;
        let v = s.pixel_pitch * z.abs() / s.gap;
        let plane = |step: usize| -> Vec<Point> {
            (0..60 * 60)
                .filter(|i| (i % 60) % step == 0 && (i / 60) % step == 0)
                .map(|i| Point {
                    p: [((i % 60) as f64 - 29.25) * v, ((i / 60) as f64 - 29.25) * v, z],
                    rgb: [200, 100, (i % 250) as u8 + 1],
                })
                .collect()
        };
        let lit = |r: &Resampled| r.layers.iter().map(|l| l.rgb.iter().filter(|c| **c != [0, 0, 0]).count()).sum::<usize>();
        let dense = points_to_layers(&plane(1), 1, 0, &s, "dense", u64::MAX).unwrap();
        let dense_filled = points_to_layers(&plane(1), 1, 1, &s, "dense", u64::MAX).unwrap();
        assert_eq!(lit(&dense), 3600);
        assert!(
            dense.hole_fraction < 0.01 && dense_filled.filled_fraction == 0.0,
            "{} {}",
            dense.hole_fraction,
            dense_filled.filled_fraction
        );
        let sparse = points_to_layers(&plane(2), 1, 0, &s, "sparse", u64::MAX).unwrap();
        assert_eq!(lit(&sparse), 900);
        assert!(sparse.hole_fraction > MAX_HOLES, "holes {}", sparse.hole_fraction);
        let filled = points_to_layers(&plane(2), 1, 1, &s, "sparse", u64::MAX).unwrap();
        assert!(filled.hole_fraction < 0.01, "holes after filling {}", filled.hole_fraction);
        // The gaps between the 30 x 30 points close (59 x 59 voxels); nothing grows outside them.
        assert_eq!(lit(&filled), 59 * 59, "filled voxels");
    }
}

//! Scenes: depth layers of RGB voxels, from the layered-scene TOML of docs/cli.md.
//!
//! A layer is a W x H image at signed depth z (z < 0 behind the array) with voxel pitch v, centred on the
//! axis: voxel (row, col) covers `x in [(col - W/2) v, (col + 1 - W/2) v)` and
//! `y in ((H/2 - row - 1) v, (H/2 - row) v]` (row 0 at the top). Black voxels (all channels zero) are empty.

use crate::error::{Error, Result};
use crate::layer::DiopterBins;
pub use crate::layer::{Layer, MAX_LAYERS, RUN_BUCKET, max_heap_bytes};
use crate::system::{DepthPlane, System, parse_toml};
use optics_core::units::{Dimension, parse};
use serde::Deserialize;
use std::path::{Path, PathBuf};

fn decode_rgb(png: &[u8], name: &Path) -> Result<(usize, usize, Vec<[u8; 3]>)> {
    let (w, h, bytes) = optics_core::io::decode_png_rgb8(png, name)?;
    Ok((w, h, bytes.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect()))
}

/// The half-extent `(x, y)` of what any ray from the panel through any lens reaches at depth `z`: a pixel at
/// the panel's edge through the lens centre farthest from it, widened by a whole lens aperture's footprint
/// there (`pitch (1 + |z| / g) / 2`, which covers the thin-lens renderers' beams). Layers built from samples
/// (RGB-D images, point clouds) are clipped to it. Lens offsets of a calibration are not included.
pub fn ray_reach_any(sys: &System, z: f64) -> (f64, f64) {
    let (px, py) = sys.panel_size();
    let (ax, ay) = sys.array_size();
    let m = (z / sys.gap).abs();
    let reach = |panel: f64, array: f64| {
        let c = (array / 2.0 - sys.lens_pitch / 2.0).max(0.0);
        c + (c + panel / 2.0) * m + sys.lens_pitch * (1.0 + m) / 2.0
    };
    (reach(px, ax), reach(py, ay))
}

/// A scene: layers sorted nearest the eye first (largest z first), so the first non-empty voxel along a
/// pixel's ray is the visible one.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// The layers, largest z first.
    pub layers: Vec<Layer>,
    /// Warnings about a valid but questionable scene (empty when none).
    pub warnings: Vec<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    #[serde(default)]
    layer: Vec<LayerFile>,
    #[serde(default)]
    rgbd: Option<RgbdFile>,
    #[serde(default)]
    points: Option<PointsFile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PointsFile {
    file: String,
    #[serde(default)]
    scale: Option<f64>,
    #[serde(default)]
    layers: Option<usize>,
    /// Hole-filling radius in voxels (default 0: none).
    #[serde(default)]
    fill: Option<usize>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RgbdFile {
    color: String,
    depth: String,
    pitch: String,
    #[serde(default)]
    layers: Option<usize>,
    /// For a 16-bit PNG depth map: the signed length one count stands for (`z = offset + count x scale`).
    #[serde(default)]
    depth_scale: Option<String>,
    /// For a 16-bit PNG depth map: the signed length added to every count's depth (default 0).
    #[serde(default)]
    depth_offset: Option<String>,
}

/// The slip fraction ([`Rgbd::slip_fraction`]) above which an RGB-D scene is warned about.
pub const MAX_SLIP: f64 = 0.05;

/// Layers resampled from an RGB-D image when a scene file has no `layers` key for it.
pub const DEFAULT_RGBD_LAYERS: usize = 8;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LayerFile {
    image: String,
    z: String,
    #[serde(default)]
    pitch: Option<String>,
}

impl Scene {
    /// Layers sorted nearest-eye first, checked against the system (at most [`MAX_LAYERS`], none at or
    /// behind the eye; warnings for layers on the other side of the array from the central depth plane and
    /// layers whose image does not cover what the panel's chief rays reach).
    pub fn new(mut layers: Vec<Layer>, sys: &System) -> Result<Self> {
        if layers.is_empty() {
            return Err(Error::Invalid { field: "layer".into(), expected: "at least one [[layer]]".into(), got: "none".into() });
        }
        if layers.len() > MAX_LAYERS {
            return Err(Error::Invalid {
                field: "layer".into(),
                expected: format!("at most {MAX_LAYERS} layers"),
                got: format!("{}", layers.len()),
            });
        }
        let mut warnings = Vec::new();
        for l in &layers {
            if l.z >= sys.eye_relief {
                return Err(Error::Invalid {
                    field: format!("{}: z", l.source),
                    expected: format!("a depth in front of the eye (< {:.4e} m)", sys.eye_relief),
                    got: format!("{:.4e} m", l.z),
                });
            }
            if let DepthPlane::Finite { z } = sys.central_depth_plane()
                && z.signum() != l.z.signum()
            {
                warnings.push(format!(
                        "{}: z = {:.4e} m is on the other side of the array from the central depth plane ({z:.4e} m): far from where the display images sharply",
                        l.source, l.z
                    ));
            }
            // The chief rays of the panel's outermost pixels through the outermost lens centres.
            let (px, py) = sys.panel_size();
            let (ax, ay) = sys.array_size();
            let m = (-l.z / sys.gap).abs();
            let reach = |panel: f64, array: f64| {
                (array / 2.0 - sys.lens_pitch / 2.0) + (panel / 2.0 - (array / 2.0 - sys.lens_pitch / 2.0)).abs() * m
            };
            let (hx, hy) = l.half_extent();
            if hx < reach(px, ax) || hy < reach(py, ay) {
                warnings.push(format!(
                    "{}: the layer covers +-{hx:.3e} x +-{hy:.3e} m but the panel's rays reach about +-{:.3e} x +-{:.3e} m there: pixels beyond see nothing on it",
                    l.source,
                    reach(px, ax),
                    reach(py, ay)
                ));
            }
        }
        layers.sort_by(|a, b| b.z.total_cmp(&a.z));
        Ok(Scene { layers, warnings })
    }

    /// Read a layered scene file (docs/cli.md: `[[layer]]` with `image`, `z`, `pitch` = "auto" or a length;
    /// images are PNG, relative to the file; auto pitch is `pixel_pitch |z| / gap`). The scene may take at most
    /// `max_bytes` of memory: images are measured from their headers, and resampled layers planned, before
    /// anything is decoded or allocated.
    pub fn from_file(path: &Path, sys: &System, max_bytes: u64) -> Result<Self> {
        let text = optics_core::io::read_text_bounded(path, optics_core::io::MAX_TEXT_FILE)
            .map_err(|source| Error::Io { path: path.into(), source })?;
        Self::from_toml(&text, path, sys, &read_data, max_bytes)
    }

    /// Parse a layered scene's TOML text. `path` names it in messages, and its folder is the base of the
    /// relative file names; `layer_image` supplies the bytes of each layer's PNG (from disk in
    /// [`Scene::from_file`], from memory for the scenes compiled into a program). `[rgbd]` and `[points]` tables
    /// read their files from disk. At most `max_bytes` of memory, as [`Scene::from_file`].
    pub fn from_toml(
        text: &str,
        path: &Path,
        sys: &System,
        layer_image: &dyn Fn(&Path) -> Result<Vec<u8>>,
        max_bytes: u64,
    ) -> Result<Self> {
        let file: SceneFile = parse_toml(text, path)?;
        let base = path.parent().unwrap_or(Path::new("."));
        if file.layer.len() > MAX_LAYERS {
            return Err(Error::Invalid {
                field: format!("{}: layer", path.display()),
                expected: format!("at most {MAX_LAYERS} layers"),
                got: format!("{}", file.layer.len()),
            });
        }
        // First every image's header: the decoded layers (3 bytes a voxel) and the largest decode's transient
        // buffers are counted, with the files held, before any image is decoded.
        let mut images = Vec::with_capacity(file.layer.len());
        let (mut kept, mut peak) = (0u64, 0u64);
        for (i, lf) in file.layer.iter().enumerate() {
            let at = |key: &str| format!("{}: layer[{i}].{key}", path.display());
            let qty = |key: &str, text: &str| {
                parse(text, Dimension::Length).map_err(|e| Error::Invalid {
                    field: at(key),
                    expected: "a length".into(),
                    got: e.to_string(),
                })
            };
            let z = qty("z", &lf.z)?;
            // Checked here, before the image is read, to name the key in the file.
            if !z.is_finite() || z == 0.0 {
                return Err(Error::Invalid {
                    field: at("z"),
                    expected: "a finite non-zero depth (z = 0 is the lens array)".into(),
                    got: lf.z.clone(),
                });
            }
            let pitch = match lf.pitch.as_deref() {
                None | Some("auto") => sys.pixel_pitch * z.abs() / sys.gap,
                Some(t) => qty("pitch", t)?,
            };
            let img_path: PathBuf = base.join(&lf.image);
            let bytes = layer_image(&img_path)?;
            let (w, h, decoded) = optics_core::io::image_header(&bytes, &img_path)?;
            let layer_bytes = crate::layer::max_heap_bytes(w as u64, h as u64);
            kept = kept.saturating_add(bytes.len() as u64).saturating_add(layer_bytes);
            peak = peak.max(decoded.saturating_add(layer_bytes));
            // Checked as the files come in, so that a long list of large files is refused at the first too many.
            optics_core::memory::check(
                &format!("{}: {} layer images", path.display(), file.layer.len()),
                kept.saturating_add(peak),
                max_bytes,
            )?;
            images.push((z, pitch, img_path, bytes));
        }
        optics_core::memory::check(&format!("{}: {} layer images", path.display(), images.len()), kept.saturating_add(peak), max_bytes)?;
        let mut layers = Vec::with_capacity(images.len());
        for (z, pitch, img_path, bytes) in images {
            let (w, h, rgb) = decode_rgb(&bytes, &img_path)?;
            drop(bytes);
            layers.push(Layer::new(z, pitch, w, h, rgb, img_path.display().to_string())?);
        }
        let spent: u64 = layers.iter().map(Layer::heap_bytes).sum();
        let left = max_bytes.saturating_sub(spent);
        let mut slip = None;
        let mut point_warnings = Vec::new();
        if let Some(rf) = &file.rgbd {
            let img = load_rgbd(rf, base, path, sys, left)?;
            slip = Some(img.slip_fraction(sys));
            let held = img.rgb.len() as u64 * 11;
            layers.extend(img.to_layers(rf.layers.unwrap_or(DEFAULT_RGBD_LAYERS), sys, left.saturating_sub(held))?);
        }
        if let Some(pf) = &file.points {
            let ppath = base.join(&pf.file);
            let scale = pf.scale.unwrap_or(1.0);
            if !(scale.is_finite() && scale > 0.0) {
                return Err(Error::Invalid {
                    field: format!("{}: points.scale", path.display()),
                    expected: "a finite factor > 0".into(),
                    got: format!("{scale}"),
                });
            }
            let pts = crate::ply::read_ply(&ppath, scale, left)?;
            let r = crate::ply::points_to_layers(
                &pts,
                pf.layers.unwrap_or(DEFAULT_RGBD_LAYERS),
                pf.fill.unwrap_or(0),
                sys,
                &ppath.display().to_string(),
                left.saturating_sub(optics_core::memory::bytes_of::<crate::ply::Point>(pts.len() as u64)),
            )?;
            if r.outside > 0 {
                point_warnings.push(format!(
                    "{}: points: {} of {} lie beyond what any ray from the panel reaches at their layer, and are dropped",
                    ppath.display(),
                    r.outside,
                    pts.len()
                ));
            }
            if r.hole_fraction > crate::ply::MAX_HOLES {
                point_warnings.push(format!(
                    "{}: points: the cloud is sparser than the voxels ({:.0} % of the lit voxels are interior holes, limit {:.0} %): black holes will show; set points.fill (voxels) to close them",
                    ppath.display(),
                    r.hole_fraction * 100.0,
                    crate::ply::MAX_HOLES * 100.0
                ));
            }
            layers.extend(r.layers);
        }
        let mut scene = Self::new(layers, sys)?;
        scene.warnings.extend(point_warnings);
        if let Some(f) = slip.filter(|f| *f > MAX_SLIP) {
            scene.warnings.push(format!(
                "{}: rgbd: the depth slopes make rays slip past {:.0} % of each layer strip (limit {:.0} %): the layered render will not converge to the continuous scene with more layers",
                path.display(),
                f * 100.0,
                MAX_SLIP * 100.0
            ));
        }
        Ok(scene)
    }
}

/// Read the `[rgbd]` table: a colour PNG and a depth map of the same size: `.npy` of f64 metres, `.exr`
/// (first channel, metres), or a 16-bit grey `.png` of counts with `depth_scale` (the signed length of one
/// count) and optional `depth_offset`, `z = depth_offset + count x depth_scale`, where count 0 means no
/// depth (the sample is empty, as a black one is; the convention of depth cameras).
fn read_data(p: &Path) -> Result<Vec<u8>> {
    optics_core::io::read_bounded(p, optics_core::io::MAX_DATA_FILE).map_err(|source| Error::Io { path: p.into(), source })
}

fn load_rgbd(rf: &RgbdFile, base: &Path, path: &Path, sys: &System, max_bytes: u64) -> Result<Rgbd> {
    let at = |key: &str| format!("{}: rgbd.{key}", path.display());
    let pitch = parse(&rf.pitch, Dimension::Length).map_err(|e| Error::Invalid {
        field: at("pitch"),
        expected: "a length".into(),
        got: e.to_string(),
    })?;
    let cpath = base.join(&rf.color);
    let colour = read_data(&cpath)?;
    let (cw, ch, decoded) = optics_core::io::image_header(&colour, &cpath)?;
    // The colour (3 bytes a sample) and depth (8, and as much again while it is read) are held, with the
    // largest decode's buffers.
    let samples = cw as u64 * ch as u64;
    let dpath = base.join(&rf.depth);
    let depth_file = std::fs::metadata(&dpath).map_or(0, |m| m.len());
    // A PNG depth map decodes to far more than its file: its samples are counted from its header (16 bits
    // read, then f64 twice).
    let depth_png = if dpath.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")) { Some(read_data(&dpath)?) } else { None };
    let depth_samples = match &depth_png {
        Some(bytes) => {
            let (w, h, _) = optics_core::io::image_header(bytes, &dpath)?;
            w as u64 * h as u64
        }
        None => 0,
    };
    let need = samples
        .saturating_mul(19)
        .saturating_add(decoded)
        .saturating_add(2 * depth_file)
        .saturating_add(depth_samples.saturating_mul(2 + 8 + 8 + 8));
    optics_core::memory::check(&format!("{}: rgbd", path.display()), need, max_bytes)?;
    let (w, h, mut rgb) = decode_rgb(&colour, &cpath)?;
    drop(colour);
    let ext = dpath.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    let length = |key: &str, v: &Option<String>| -> Result<Option<f64>> {
        v.as_ref()
            .map(|t| {
                parse(t, Dimension::Length).map_err(|e| Error::Invalid {
                    field: at(key),
                    expected: "a signed length".into(),
                    got: e.to_string(),
                })
            })
            .transpose()
    };
    let (scale, offset) = (length("depth_scale", &rf.depth_scale)?, length("depth_offset", &rf.depth_offset)?);
    if ext != "png" && (scale.is_some() || offset.is_some()) {
        return Err(Error::Invalid {
            field: at("depth_scale"),
            expected: "depth_scale and depth_offset only with a 16-bit PNG depth map".into(),
            got: rf.depth.clone(),
        });
    }
    let (dh, dw, depth): (usize, usize, Vec<f64>) = match ext.as_str() {
        "npy" => {
            let a = optics_core::io::read_npy_f64(&dpath)?;
            if a.ndim() != 2 {
                return Err(Error::Invalid { field: at("depth"), expected: "a 2-D array".into(), got: format!("{} dimensions", a.ndim()) });
            }
            (a.shape()[0], a.shape()[1], a.iter().copied().collect())
        }
        "exr" => {
            let chans = optics_core::io::read_exr(&dpath)?;
            let (_, a) = chans.into_iter().next().ok_or_else(|| Error::Invalid {
                field: at("depth"),
                expected: "an EXR with a channel".into(),
                got: "none".into(),
            })?;
            (a.nrows(), a.ncols(), a.iter().map(|&v| v as f64).collect())
        }
        "png" => {
            let scale = scale.filter(|s| s.is_finite() && *s != 0.0).ok_or_else(|| Error::Invalid {
                field: at("depth_scale"),
                expected: "a non-zero signed length per count for a PNG depth map (e.g. \"-0.01mm\", negative behind the array)".into(),
                got: rf.depth_scale.clone().unwrap_or_else(|| "nothing".into()),
            })?;
            // The bytes read for the header above (a `.png` extension is what brought us here).
            let img = match &depth_png {
                Some(bytes) => optics_core::io::decode_png(bytes, &dpath)?,
                None => optics_core::io::read_png(&dpath)?,
            };
            let (ih, iw, depth) = png16_depth(&img, scale, offset.unwrap_or(0.0), &dpath)?;
            if ih * iw == rgb.len() {
                // Count 0 is "no depth": the sample is made empty.
                for (c, px) in img.data.iter().zip(rgb.iter_mut()) {
                    if *c == 0.0 {
                        *px = [0, 0, 0];
                    }
                }
            }
            (ih, iw, depth)
        }
        _ => {
            return Err(Error::Invalid {
                field: at("depth"),
                expected: "a .npy, .exr or 16-bit .png depth map".into(),
                got: rf.depth.clone(),
            });
        }
    };
    if (dh, dw) != (h, w) {
        return Err(Error::Invalid {
            field: at("depth"),
            expected: format!("the colour image's size {w} x {h}"),
            got: format!("{dw} x {dh} ({})", dpath.display()),
        });
    }
    Rgbd::new(w, h, pitch, rgb, depth, sys).map_err(|e| match e {
        Error::Invalid { field, expected, got } => Error::Invalid { field: format!("{}: {field}", dpath.display()), expected, got },
        e => e,
    })
}

/// The depths of a 16-bit grey PNG depth map, `z = offset + count x scale` (metres), as `(height, width,
/// depths)`. Count 0 means no depth; such samples are given the first valid depth so that checks pass (the
/// caller makes them empty). `name` names the file in errors.
pub fn png16_depth(img: &optics_core::io::Image, scale: f64, offset: f64, name: &Path) -> Result<(usize, usize, Vec<f64>)> {
    let (ih, iw, ch) = img.data.dim();
    if img.bits != 16 || ch != 1 {
        return Err(Error::Invalid {
            field: format!("{}: rgbd.depth", name.display()),
            expected: "a 16-bit grey PNG".into(),
            got: format!("{}-bit, {ch} channel(s)", img.bits),
        });
    }
    let counts = img.data.iter().map(|v| (v * 65535.0).round());
    let fill = counts.clone().find(|&c| c > 0.0).map(|c| offset + c * scale).ok_or_else(|| Error::Invalid {
        field: format!("{}: rgbd.depth", name.display()),
        expected: "at least one sample with a depth (count > 0)".into(),
        got: "all zero".into(),
    })?;
    Ok((ih, iw, counts.map(|c| if c == 0.0 { fill } else { offset + c * scale }).collect()))
}

/// An RGB-D image: a colour and a signed depth (metres) per sample, the samples on a centred lateral grid of
/// `pitch`: sample (row, col) is the square of side `pitch` centred at `x = (col + 0.5 - W/2) pitch`,
/// `y = (H/2 - row - 0.5) pitch`, facing the array at its depth. Black samples are empty.
#[derive(Clone, Debug, PartialEq)]
pub struct Rgbd {
    /// Width in samples.
    pub width: usize,
    /// Height in samples.
    pub height: usize,
    /// Lateral sample pitch, metres.
    pub pitch: f64,
    /// Colours, row-major from the top row.
    pub rgb: Vec<[u8; 3]>,
    /// Signed depths, metres (all on one side of the array).
    pub depth: Vec<f64>,
}

impl Rgbd {
    /// Validate sizes (colour and depth must match), depths (finite, non-zero, one side of the array, in front
    /// of the eye) and the pitch.
    pub fn new(width: usize, height: usize, pitch: f64, rgb: Vec<[u8; 3]>, depth: Vec<f64>, sys: &System) -> Result<Self> {
        let bad =
            |field: &str, expected: &str, got: String| Error::Invalid { field: format!("rgbd.{field}"), expected: expected.into(), got };
        if width == 0 || height == 0 || rgb.len() != width * height || depth.len() != width * height {
            return Err(bad(
                "size",
                "a colour image and a depth map of the same width x height",
                format!("{width} x {height}, {} colours, {} depths", rgb.len(), depth.len()),
            ));
        }
        if !(pitch.is_finite() && pitch > 0.0) {
            return Err(bad("pitch", "a finite lateral pitch > 0", format!("{pitch}")));
        }
        if let Some((i, z)) = depth.iter().enumerate().find(|(_, z)| !z.is_finite() || **z == 0.0 || **z >= sys.eye_relief) {
            return Err(bad("depth", "finite, non-zero depths in front of the eye", format!("{z} at sample {i}")));
        }
        if depth.iter().any(|z| z.signum() != depth[0].signum()) {
            return Err(bad("depth", "all depths on one side of the array", "both signs".into()));
        }
        Ok(Rgbd { width, height, pitch, rgb, depth })
    }

    /// Centre `(x, y)` of sample `i`.
    pub fn centre(&self, i: usize) -> (f64, f64) {
        let (r, c) = (i / self.width, i % self.width);
        ((c as f64 + 0.5 - self.width as f64 / 2.0) * self.pitch, (self.height as f64 / 2.0 - r as f64 - 0.5) * self.pitch)
    }

    /// The fraction of a layer strip that a pixel's ray slips past between layers, for the image's median depth
    /// slope: the ray from a pixel at the edge of its lens (offset p/2 from the centre) moves laterally by
    /// `(p / 2g) dz` while the surface's layer strip moves by `dz / slope`, so a staircase of layers misses
    /// `(p / 2g) |dz/dx|` of each strip whatever the layer count. Above about 0.05 the layered render stops
    /// converging to the continuous scene (docs/render.md, the tilted-plane study).
    pub fn slip_fraction(&self, sys: &System) -> f64 {
        let mut slopes: Vec<f64> = Vec::new();
        for i in 0..self.rgb.len() {
            let (r, c) = (i / self.width, i % self.width);
            if self.rgb[i] == [0, 0, 0] {
                continue;
            }
            let mut g2 = 0.0;
            if c + 1 < self.width && self.rgb[i + 1] != [0, 0, 0] {
                g2 += ((self.depth[i + 1] - self.depth[i]) / self.pitch).powi(2);
            }
            if r + 1 < self.height && self.rgb[i + self.width] != [0, 0, 0] {
                g2 += ((self.depth[i + self.width] - self.depth[i]) / self.pitch).powi(2);
            }
            slopes.push(g2.sqrt());
        }
        if slopes.is_empty() {
            return 0.0;
        }
        slopes.sort_by(f64::total_cmp);
        sys.lens_pitch / (2.0 * sys.gap) * slopes[slopes.len() / 2]
    }

    /// Resample into `n` layers (the paper's "image resampling"): layer depths at the centres of `n` bins
    /// uniform in diopters (1/|z|, the eye's depth resolution) over the image's depth range; each sample goes to
    /// its bin's layer, its square projected along the rays through the array centre (`x z_l / z`) and painted
    /// into every voxel whose centre it covers, the nearer sample winning where two overlap. Automatic voxel
    /// pitch `d |z_l| / g`; each layer just covers its samples, clipped to what any panel ray reaches there
    /// ([`ray_reach_any`]). The layers' voxels are counted before they are allocated and refused beyond
    /// `max_bytes`.
    pub fn to_layers(&self, n: usize, sys: &System, max_bytes: u64) -> Result<Vec<Layer>> {
        if n == 0 || n > MAX_LAYERS {
            return Err(Error::Invalid { field: "layers".into(), expected: format!("1 to {MAX_LAYERS}"), got: format!("{n}") });
        }
        let lit: Vec<usize> = (0..self.rgb.len()).filter(|&i| self.rgb[i] != [0, 0, 0]).collect();
        // Over the lit samples' depths (over the first sample's when none is lit: all layers black).
        let bins = DiopterBins::new(lit.iter().map(|&i| self.depth[i]), n)
            .or_else(|| DiopterBins::new(std::iter::once(self.depth[0]), n))
            .ok_or_else(|| Error::Invalid { field: "rgbd".into(), expected: "samples".into(), got: "none".into() })?;
        // Each layer's depth, voxel pitch, members and width, planned before any voxel is allocated.
        let mut plan = Vec::with_capacity(n);
        for k in 0..n {
            let zl = bins.depth(k);
            let v = sys.pixel_pitch * zl.abs() / sys.gap;
            let members: Vec<usize> = lit.iter().copied().filter(|&i| bins.bin(self.depth[i]) == k).collect();
            // Extent of the projected squares, up to what the panel's rays reach.
            let (rx, ry) = ray_reach_any(sys, zl);
            let mut half: f64 = v;
            for &i in &members {
                let (x, y) = self.centre(i);
                let s = zl / self.depth[i];
                half = half.max((x.abs() + self.pitch / 2.0) * s).max((y.abs() + self.pitch / 2.0) * s);
            }
            let half = half.min(rx.max(ry) + v);
            // Clamped in f64 first: a huge coordinate must not overflow the cast.
            let w = ((2.0 * half / v).ceil().min(crate::ply::MAX_WIDTH as f64) as usize + 2).min(crate::ply::MAX_WIDTH);
            plan.push((zl, v, members, w));
        }
        let voxels = |w: usize| (w as u64).pow(2);
        // The layers (at most max_heap_bytes) stay; one layer's depth buffer (8 a voxel) is transient.
        let bytes = plan.iter().map(|p| crate::layer::max_heap_bytes(p.3 as u64, p.3 as u64)).sum::<u64>()
            + plan.iter().map(|p| 8 * voxels(p.3)).max().unwrap_or(0);
        optics_core::memory::check(&format!("rgbd: {n} layers"), bytes, max_bytes)?;
        let mut layers = Vec::with_capacity(n);
        for (k, (zl, v, members, w)) in plan.into_iter().enumerate() {
            let mut rgb = vec![[0u8; 3]; w * w];
            let mut zbuf = vec![f64::NEG_INFINITY; w * w];
            for &i in &members {
                let (x, y) = self.centre(i);
                let s = zl / self.depth[i];
                let (h, cx, cy) = (self.pitch / 2.0 * s, x * s, y * s);
                // Voxel centres inside [cx - h, cx + h) x (cy - h, cy + h].
                let c0 = ((cx - h) / v + w as f64 / 2.0 - 0.5).ceil().max(0.0) as usize;
                let c1 = (((cx + h) / v + w as f64 / 2.0 - 0.5).ceil().max(0.0) as usize).min(w);
                let r0 = ((w as f64 / 2.0 - (cy + h) / v - 0.5).ceil().max(0.0)) as usize;
                let r1 = (((w as f64 / 2.0 - (cy - h) / v - 0.5).ceil().max(0.0)) as usize).min(w);
                for r in r0..r1 {
                    for c in c0..c1 {
                        let j = r * w + c;
                        if self.depth[i] > zbuf[j] {
                            zbuf[j] = self.depth[i];
                            rgb[j] = self.rgb[i];
                        }
                    }
                }
            }
            layers.push(Layer::new(zl, v, w, w, rgb, format!("rgbd layer {k} of {n}"))?);
        }
        Ok(layers)
    }
}

/// Seeded synthetic RGB-D scenes for tests and studies (they fill the paper's real-mode field of view).
pub mod synthetic {
    use super::Rgbd;
    use crate::system::System;
    use rand::{Rng, SeedableRng, rngs::StdRng};

    /// A plane tilted in depth from 30 mm to 60 mm behind the array, covering the field, with a smooth colour
    /// texture (random phases, periods of 12-24 samples): smooth, so that what the score sees is the layers'
    /// depth error, not the nearest-voxel quantisation of sharp edges.
    pub fn tilted(sys: &System) -> Rgbd {
        let (w, h, pitch) = (96, 96, 62e-6);
        let mut rng = StdRng::seed_from_u64(5);
        let waves: Vec<(f64, f64, f64)> =
            (0..3).map(|_| (rng.gen_range(12.0..24.0), rng.gen_range(12.0..24.0), rng.gen_range(0.0..6.3))).collect();
        let rgb = (0..w * h)
            .map(|i| {
                let (r, c) = ((i / w) as f64, (i % w) as f64);
                let ch = |k: usize| {
                    let (px, py, ph) = waves[k];
                    let (px, py) = (px * 3.0, py * 3.0);
                    (140.0 + 100.0 * (2.0 * std::f64::consts::PI * (c / px + r / py) + ph).sin()).round() as u8
                };
                [ch(0), ch(1), ch(2)]
            })
            .collect();
        let depth = (0..w * h).map(|i| -30e-3 - 30e-3 * (i % w) as f64 / (w - 1) as f64).collect();
        Rgbd::new(w, h, pitch, rgb, depth, sys).unwrap_or_else(|e| unreachable!("fixed valid scene: {e}"))
    }

    /// The same texture on 6 x 6 fronto-parallel patches, each at its own depth drawn from 30-60 mm: continuous
    /// depths that no layer set matches exactly, without the steep depth slopes of the tilted plane.
    pub fn patches(sys: &System) -> Rgbd {
        let mut s = tilted(sys);
        let mut rng = StdRng::seed_from_u64(9);
        let depths: Vec<f64> = (0..36).map(|_| -rng.gen_range(30e-3..60e-3)).collect();
        for i in 0..s.depth.len() {
            let (r, c) = (i / s.width, i % s.width);
            s.depth[i] = depths[(r / 16) * 6 + c / 16];
        }
        s
    }
}

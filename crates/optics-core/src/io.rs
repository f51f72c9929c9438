//! Image and array files: PNG (8- and 16-bit), OpenEXR (f32), NPY and NPZ (for numpy users).
//!
//! Every writer goes through [`atomic_write`]: the bytes go to a temporary file beside the target, which is
//! renamed over the target only when everything has been written, so a failure never leaves a partial file.
//!
//! Images are `[row, col]` (grey) or `[row, col, channel]` (RGB) arrays of `f64` in `[0, 1]`, row 0 at the
//! top, as in every image format. Values are clamped to `[0, 1]` and rounded to the nearest code on writing.

use crate::error::{Error, Result};
use image::{DynamicImage, ImageBuffer, Luma, Rgb, codecs::png::PngEncoder};
use ndarray::{Array2, Array3, ArrayBase, ArrayView2, Data, Dimension, IxDyn};
use ndarray_npy::{NpzWriter, ReadNpyExt, WritableElement, WriteNpyExt};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Bits per channel of a PNG.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BitDepth {
    /// 8 bits per channel.
    Eight,
    /// 16 bits per channel.
    Sixteen,
}

fn temp_path(path: &Path) -> PathBuf {
    // Unique per write, not only per process: two threads writing the same file never share a temporary.
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.{n}.tmp", std::process::id()))
}

/// The temporaries being written now, for [`remove_temporaries`].
static IN_FLIGHT: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());

fn in_flight() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    IN_FLIGHT.lock().unwrap_or_else(|p| p.into_inner())
}

/// Remove the temporary files of every [`atomic_write`] under way: what a program told to stop (SIGTERM,
/// SIGINT) calls before it exits, so that no partial file is left behind.
pub fn remove_temporaries() {
    for tmp in in_flight().drain(..) {
        let _ = std::fs::remove_file(tmp);
    }
}

/// Write a file through `write`, atomically: into a temporary file in the same directory, then renamed.
/// On any error the temporary file is removed and the target is left as it was; while it is written, the
/// temporary is known to [`remove_temporaries`].
pub fn atomic_write(path: &Path, write: impl FnOnce(&mut BufWriter<File>) -> Result<()>) -> Result<()> {
    let tmp = temp_path(path);
    in_flight().push(tmp.clone());
    let result = (|| {
        let file = File::create(&tmp).map_err(|e| Error::io(path, e))?;
        let mut w = BufWriter::new(file);
        write(&mut w)?;
        let file = w.into_inner().map_err(|e| Error::io(path, e.into_error()))?;
        file.sync_all().map_err(|e| Error::io(path, e))?;
        std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    in_flight().retain(|t| *t != tmp);
    if result.is_ok() {
        remove_stale_temporaries(path);
    }
    result
}

/// Remove the temporaries of `path` left by writers that were killed (`.NAME.PID[.N].tmp` of a PID that no
/// longer runs), so that a SIGKILL during a large write leaves nothing behind once the file is written again.
/// Linux only (a process's liveness is read from /proc).
fn remove_stale_temporaries(path: &Path) {
    if !cfg!(target_os = "linux") {
        return;
    }
    let (Some(dir), Some(name)) = (path.parent(), path.file_name()) else { return };
    let prefix = format!(".{}.", name.to_string_lossy());
    let dir = if dir.as_os_str().is_empty() { Path::new(".") } else { dir };
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    let me = std::process::id();
    for e in entries.flatten() {
        let f = e.file_name();
        let f = f.to_string_lossy();
        let Some(rest) = f.strip_prefix(&prefix).and_then(|r| r.strip_suffix(".tmp")) else { continue };
        let Some(pid) = rest.split('.').next().and_then(|p| p.parse::<u32>().ok()) else { continue };
        if pid != me && !Path::new(&format!("/proc/{pid}")).exists() {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// Write bytes atomically.
pub fn write_bytes(path: &Path, bytes: &[u8]) -> Result<()> {
    atomic_write(path, |w| w.write_all(bytes).map_err(|e| Error::io(path, e)))
}

/// Flip a grid-ordered array (row 0 at the most negative y, see [`crate::Grid`]) into image order (row 0
/// at the top, largest y), for the image writers, which write arrays as they are.
pub fn grid_to_image<A: Clone>(a: ndarray::ArrayView2<A>) -> Array2<A> {
    a.slice(ndarray::s![..;-1, ..]).to_owned()
}

fn to_code(v: f64, max: f64) -> f64 {
    if v.is_nan() { 0.0 } else { (v.clamp(0.0, 1.0) * max).round() }
}

fn save_dynamic(path: &Path, img: DynamicImage) -> Result<()> {
    atomic_write(path, |w| img.write_with_encoder(PngEncoder::new(w)).map_err(|e| Error::format(path, e)))
}

/// Write a grey image (values in `[0, 1]`) as PNG.
pub fn write_png_gray(path: &Path, img: ArrayView2<f64>, depth: BitDepth) -> Result<()> {
    let (h, w) = img.dim();
    let (h32, w32) = (dim_u32(path, h)?, dim_u32(path, w)?);
    let dynimg = match depth {
        BitDepth::Eight => {
            DynamicImage::ImageLuma8(ImageBuffer::from_fn(w32, h32, |x, y| Luma([to_code(img[[y as usize, x as usize]], 255.0) as u8])))
        }
        BitDepth::Sixteen => {
            DynamicImage::ImageLuma16(ImageBuffer::from_fn(w32, h32, |x, y| Luma([to_code(img[[y as usize, x as usize]], 65535.0) as u16])))
        }
    };
    save_dynamic(path, dynimg)
}

/// Write an RGB image, shape `[rows, cols, 3]`, values in `[0, 1]`, as PNG.
pub fn write_png_rgb(path: &Path, img: &Array3<f64>, depth: BitDepth) -> Result<()> {
    let (h, w, c) = img.dim();
    if c != 3 {
        return Err(Error::Shape(format!("RGB image needs 3 channels, got {c}")));
    }
    let (h32, w32) = (dim_u32(path, h)?, dim_u32(path, w)?);
    let px = |x: u32, y: u32, ch: usize| img[[y as usize, x as usize, ch]];
    let dynimg = match depth {
        BitDepth::Eight => {
            DynamicImage::ImageRgb8(ImageBuffer::from_fn(w32, h32, |x, y| Rgb([0, 1, 2].map(|ch| to_code(px(x, y, ch), 255.0) as u8))))
        }
        BitDepth::Sixteen => {
            DynamicImage::ImageRgb16(ImageBuffer::from_fn(w32, h32, |x, y| Rgb([0, 1, 2].map(|ch| to_code(px(x, y, ch), 65535.0) as u16))))
        }
    };
    save_dynamic(path, dynimg)
}

/// Write packed 8-bit RGB bytes (`w * h * 3`, row 0 at the top) as PNG. Used by the plot helpers.
pub fn write_png_rgb8_bytes(path: &Path, width: u32, height: u32, bytes: Vec<u8>) -> Result<()> {
    let buf = ImageBuffer::<Rgb<u8>, _>::from_raw(width, height, bytes)
        .ok_or_else(|| Error::Shape(format!("{width} x {height} RGB image needs {} bytes", width as usize * height as usize * 3)))?;
    save_dynamic(path, DynamicImage::ImageRgb8(buf))
}

/// Encode packed 8-bit RGB bytes (`w * h * 3`, row 0 at the top) as PNG in memory, with fast compression (for
/// images sent over a network, where encoding time counts more than size).
pub fn encode_png_rgb8(width: u32, height: u32, bytes: &[u8]) -> Result<Vec<u8>> {
    use image::ImageEncoder;
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    if bytes.len() != width as usize * height as usize * 3 {
        return Err(Error::Shape(format!(
            "{width} x {height} RGB image needs {} bytes, got {}",
            width as usize * height as usize * 3,
            bytes.len()
        )));
    }
    let mut out = Vec::with_capacity(bytes.len() / 2);
    PngEncoder::new_with_quality(&mut out, CompressionType::Fast, FilterType::Sub)
        .write_image(bytes, width, height, image::ExtendedColorType::Rgb8)
        .map_err(|e| Error::format(Path::new("<memory>"), e))?;
    Ok(out)
}

fn dim_u32(path: &Path, n: usize) -> Result<u32> {
    u32::try_from(n).ok().filter(|&n| n > 0).ok_or_else(|| Error::format(path, format!("image dimension {n} is not in 1..=u32::MAX")))
}

/// A decoded image: `[rows, cols, channels]` in `[0, 1]` (1 channel for grey, 3 for colour; alpha is
/// dropped), with the bit depth of the file.
#[derive(Clone, Debug)]
pub struct Image {
    /// The samples.
    pub data: Array3<f64>,
    /// Bits per channel in the file (8 or 16; 32 for float formats).
    pub bits: u8,
}

/// Read a PNG as 8-bit RGB: `(width, height, bytes)`, row-major from the top row, 3 bytes a pixel (grey is
/// replicated, alpha dropped, 16-bit samples reduced to 8 by the image crate's conversion). The fast path for
/// images that are colours rather than measurements.
pub fn read_png_rgb8(path: &Path) -> Result<(usize, usize, Vec<u8>)> {
    let reader = image::ImageReader::open(path).map_err(|e| Error::io(path, e))?;
    let img = reader.with_guessed_format().map_err(|e| Error::io(path, e))?.decode().map_err(|e| Error::format(path, e))?;
    let (w, h) = (img.width() as usize, img.height() as usize);
    Ok((w, h, img.into_rgb8().into_raw()))
}

/// Decode PNG bytes as 8-bit RGB, like [`read_png_rgb8`]; `name` names the image in errors (for images held
/// in memory, such as the data compiled into a program).
pub fn decode_png_rgb8(bytes: &[u8], name: &Path) -> Result<(usize, usize, Vec<u8>)> {
    let reader = image::ImageReader::new(std::io::Cursor::new(bytes));
    let img = reader.with_guessed_format().map_err(|e| Error::io(name, e))?.decode().map_err(|e| Error::format(name, e))?;
    let (w, h) = (img.width() as usize, img.height() as usize);
    Ok((w, h, img.into_rgb8().into_raw()))
}

/// The width, height and decoded size in bytes of an image, from its header alone (nothing is decoded): what
/// a caller checks against its memory limit first.
pub fn image_header(bytes: &[u8], name: &Path) -> Result<(u32, u32, u64)> {
    use image::ImageDecoder;
    let reader = image::ImageReader::new(std::io::Cursor::new(bytes)).with_guessed_format().map_err(|e| Error::io(name, e))?;
    let decoder = reader.into_decoder().map_err(|e| Error::format(name, e))?;
    let (w, h) = decoder.dimensions();
    Ok((w, h, decoder.total_bytes()))
}

/// Read a PNG (8 or 16 bits, grey or colour, with or without alpha).
pub fn read_png(path: &Path) -> Result<Image> {
    let bytes = read_bounded(path, MAX_DATA_FILE).map_err(|e| Error::io(path, e))?;
    decode_png(&bytes, path)
}

/// Decode PNG bytes, as [`read_png`] reads them; `name` names the image in errors.
pub fn decode_png(bytes: &[u8], name: &Path) -> Result<Image> {
    let reader = image::ImageReader::new(std::io::Cursor::new(bytes));
    let img = reader.with_guessed_format().map_err(|e| Error::io(name, e))?.decode().map_err(|e| Error::format(name, e))?;
    let (w, h) = (img.width() as usize, img.height() as usize);
    let grey = !img.color().has_color();
    let sixteen = img.color().bytes_per_pixel() / img.color().channel_count() >= 2;
    let data = match (grey, sixteen) {
        (true, false) => {
            let b = img.to_luma8();
            Array3::from_shape_fn((h, w, 1), |(r, c, _)| b.get_pixel(c as u32, r as u32)[0] as f64 / 255.0)
        }
        (true, true) => {
            let b = img.to_luma16();
            Array3::from_shape_fn((h, w, 1), |(r, c, _)| b.get_pixel(c as u32, r as u32)[0] as f64 / 65535.0)
        }
        (false, false) => {
            let b = img.to_rgb8();
            Array3::from_shape_fn((h, w, 3), |(r, c, ch)| b.get_pixel(c as u32, r as u32)[ch] as f64 / 255.0)
        }
        (false, true) => {
            let b = img.to_rgb16();
            Array3::from_shape_fn((h, w, 3), |(r, c, ch)| b.get_pixel(c as u32, r as u32)[ch] as f64 / 65535.0)
        }
    };
    Ok(Image { data, bits: if sixteen { 16 } else { 8 } })
}

/// Write named f32 channels of one size as a single-layer OpenEXR file (uncompressed, 32-bit float).
/// Use `"Y"` for a single luminance channel and `"R"`, `"G"`, `"B"` for colour.
pub fn write_exr(path: &Path, channels: &[(&str, ArrayView2<f32>)]) -> Result<()> {
    use exr::prelude::*;
    let Some((_, first)) = channels.first() else {
        return Err(crate::Error::Shape("an EXR file needs at least one channel".into()));
    };
    let (h, w) = first.dim();
    if channels.iter().any(|(_, c)| c.dim() != (h, w)) {
        return Err(crate::Error::Shape("all EXR channels must have one size".into()));
    }
    let list: Vec<AnyChannel<FlatSamples>> =
        channels.iter().map(|(name, c)| AnyChannel::new(*name, FlatSamples::F32(c.iter().copied().collect()))).collect();
    let layer = Layer::new((w, h), LayerAttributes::default(), Encoding::UNCOMPRESSED, AnyChannels::sort(list.into()));
    let image = exr::image::Image::from_layer(layer);
    atomic_write(path, |wr| image.write().to_buffered(wr).map_err(|e| crate::Error::format(path, e)))
}

/// Read every channel of the first layer of an OpenEXR file as f32 arrays, by name (sorted by name).
pub fn read_exr(path: &Path) -> Result<Vec<(String, Array2<f32>)>> {
    use exr::prelude::*;
    let img = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .map_err(|e| crate::Error::format(path, e))?;
    let size = img.layer_data.size;
    img.layer_data
        .channel_data
        .list
        .iter()
        .map(|ch| {
            let v: Vec<f32> = ch.sample_data.values_as_f32().collect();
            Array2::from_shape_vec((size.height(), size.width()), v)
                .map(|a| (ch.name.to_string(), a))
                .map_err(|e| crate::Error::format(path, e))
        })
        .collect()
}

/// Write an array as `.npy` (numpy can `np.load` it). Complex arrays are stored as numpy complex.
pub fn write_npy<A, S, D>(path: &Path, array: &ArrayBase<S, D>) -> Result<()>
where
    A: WritableElement,
    S: Data<Elem = A>,
    D: Dimension,
{
    atomic_write(path, |w| array.write_npy(w).map_err(|e| Error::format(path, e)))
}

/// Read a `.npy` file of f64 values of any dimensionality.
pub fn read_npy_f64(path: &Path) -> Result<ndarray::ArrayD<f64>> {
    let bytes = read_bounded(path, MAX_DATA_FILE).map_err(|e| Error::io(path, e))?;
    decode_npy_f64(&bytes, path)
}

/// Decode the bytes of a `.npy` file of f64 values, as [`read_npy_f64`] reads them; `name` names it in errors.
/// The header's shape is checked against the data's length before any array is allocated.
pub fn decode_npy_f64(bytes: &[u8], name: &Path) -> Result<ndarray::ArrayD<f64>> {
    if let Some((n, header)) = npy_header_len(bytes, name)?
        && n.checked_mul(8).is_none_or(|need| need > (bytes.len() as u64).saturating_sub(header))
    {
        return Err(Error::format(name, format!("its header declares {n} elements, more than the file's {} bytes hold", bytes.len())));
    }
    ndarray::ArrayD::<f64>::read_npy(bytes).map_err(|e| Error::format(name, e))
}

/// The largest system, scene, spec or configuration file (TOML, CSV) read: 16 MiB.
pub const MAX_TEXT_FILE: u64 = 16 << 20;

/// The largest image or point-cloud file read: 2 GiB.
pub const MAX_DATA_FILE: u64 = 2 << 30;

/// Read a whole file of at most `limit` bytes. A device, pipe or directory (`/dev/zero`, say) and a larger file
/// are refused before anything is read, with an `InvalidData` error saying why; a file that grows past the
/// limit while being read is refused too (at most `limit + 1` bytes are read).
pub fn read_bounded(path: &Path, limit: u64) -> std::io::Result<Vec<u8>> {
    use std::io::{Error as IoError, ErrorKind, Read};
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        return Err(IoError::new(ErrorKind::InvalidData, "expected a regular file, got a device, pipe or directory"));
    }
    let too_big = |n: u64| IoError::new(ErrorKind::InvalidData, format!("expected a file of at most {limit} bytes, got {n} bytes"));
    if meta.len() > limit {
        return Err(too_big(meta.len()));
    }
    let mut buf = Vec::with_capacity(meta.len() as usize);
    File::open(path)?.take(limit + 1).read_to_end(&mut buf)?;
    if buf.len() as u64 > limit {
        return Err(too_big(buf.len() as u64));
    }
    Ok(buf)
}

/// [`read_bounded`] as UTF-8 text.
pub fn read_text_bounded(path: &Path, limit: u64) -> std::io::Result<String> {
    String::from_utf8(read_bounded(path, limit)?).map_err(|_| std::io::Error::new(std::io::ErrorKind::InvalidData, "expected UTF-8 text"))
}

/// The element count an `.npy` file's header declares (its shape's product) and the header's length, from the
/// file's first bytes; `None` for a file that is not NPY. Used to refuse a header whose data would not fit the
/// file.
fn npy_header_len(bytes: &[u8], name: &Path) -> Result<Option<(u64, u64)>> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Ok(None);
    }
    let truncated = || Error::format(name, "a truncated NPY header");
    let (len, skip) = if bytes[6] == 1 {
        (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10)
    } else {
        let b = bytes.get(8..12).ok_or_else(truncated)?;
        (u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize, 12)
    };
    if len > 1 << 20 {
        return Err(Error::format(name, format!("an NPY header of {len} bytes")));
    }
    let dict = bytes.get(skip..skip + len).ok_or_else(truncated)?;
    let text = String::from_utf8_lossy(dict);
    // A header is one flat dict with one shape tuple (`{'descr': '<f8', 'fortran_order': False, 'shape': (3,
    // 4), }`). Anything nested is refused here: the NPY reader's header parser backtracks exponentially on
    // nested brackets (found by the npy fuzz target: 120 bytes took over 10 s).
    let count = |c: char| text.matches(c).count();
    if count('{') != 1 || count('}') != 1 || count('(') > 1 || count(')') > 1 || count('[') > 0 || count(']') > 0 {
        return Err(Error::format(name, "an NPY header that is not one flat dict with one shape tuple"));
    }
    let Some(shape) = text.split("'shape':").nth(1).and_then(|r| r.split(')').next()) else {
        return Ok(None);
    };
    let dims: Option<Vec<u64>> =
        shape.trim().trim_start_matches('(').split(',').map(str::trim).filter(|d| !d.is_empty()).map(|d| d.parse().ok()).collect();
    let Some(dims) = dims else {
        return Err(Error::format(name, format!("an NPY shape `{}`", shape.trim())));
    };
    let n = dims.iter().try_fold(1u64, |p, &d| p.checked_mul(d));
    Ok(Some((n.unwrap_or(u64::MAX), (skip + len) as u64)))
}

/// Write several named f64 arrays into one uncompressed `.npz` archive (`np.load(path)["name"]`).
pub fn write_npz(path: &Path, arrays: &[(&str, ndarray::ArrayView<f64, IxDyn>)]) -> Result<()> {
    atomic_write(path, |w| {
        let mut npz = NpzWriter::new(w);
        for (name, a) in arrays {
            npz.add_array(*name, a).map_err(|e| Error::format(path, e))?;
        }
        npz.finish().map_err(|e| Error::format(path, e))?;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::Array2;

    #[test]
    fn a_write_removes_temporaries_of_dead_writers_and_keeps_live_ones() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out.csv");
        // PID 4194305 is above Linux's largest (2^22): no such process runs.
        let dead = dir.path().join(".out.csv.4194305.7.tmp");
        let old_style = dir.path().join(".out.csv.4194305.tmp");
        let live = dir.path().join(format!(".out.csv.{}.99.tmp", std::process::id()));
        let other = dir.path().join(".other.csv.4194305.1.tmp");
        for p in [&dead, &old_style, &live, &other] {
            std::fs::write(p, b"partial").unwrap();
        }
        write_bytes(&target, b"whole").unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"whole");
        if cfg!(target_os = "linux") {
            assert!(!dead.exists() && !old_style.exists(), "a dead writer's temporaries stay");
        }
        assert!(live.exists() && other.exists(), "a live writer's or another file's temporary was removed");
    }

    fn ramp(h: usize, w: usize) -> Array2<f64> {
        Array2::from_shape_fn((h, w), |(r, c)| ((r * w + c) % 97) as f64 / 96.0)
    }

    #[test]
    fn png_round_trips_at_8_and_16_bits() {
        let dir = tempfile::tempdir().unwrap();
        let img = ramp(13, 21);
        for (depth, q) in [(BitDepth::Eight, 255.0), (BitDepth::Sixteen, 65535.0)] {
            let p = dir.path().join(format!("g{q}.png"));
            write_png_gray(&p, img.view(), depth).unwrap();
            let back = read_png(&p).unwrap();
            assert_eq!(back.data.dim(), (13, 21, 1));
            let err = back.data.iter().zip(img.iter()).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            assert!(err <= 0.5 / q + 1e-12, "{depth:?}: {err}");
        }
        let rgb = Array3::from_shape_fn((5, 7, 3), |(r, c, ch)| ((r + c + ch) % 4) as f64 / 3.0);
        let p = dir.path().join("c.png");
        write_png_rgb(&p, &rgb, BitDepth::Sixteen).unwrap();
        let back = read_png(&p).unwrap();
        assert_eq!(back.bits, 16);
        assert!(back.data.iter().zip(rgb.iter()).all(|(a, b)| (a - b).abs() < 1e-4));
    }

    #[test]
    fn exr_and_npy_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let a = ramp(9, 4).mapv(|v| v as f32 * 1e3);
        let p = dir.path().join("a.exr");
        write_exr(&p, &[("Y", a.view())]).unwrap();
        let back = read_exr(&p).unwrap();
        assert_eq!(back.len(), 1);
        assert_eq!(back[0].0, "Y");
        assert_eq!(back[0].1, a);
        let p = dir.path().join("a.npy");
        let b = ramp(6, 5);
        write_npy(&p, &b).unwrap();
        assert_eq!(read_npy_f64(&p).unwrap().into_dimensionality::<ndarray::Ix2>().unwrap(), b);
        let p = dir.path().join("a.npz");
        write_npz(&p, &[("x", b.view().into_dyn()), ("y", b.t().into_dyn())]).unwrap();
        let mut npz = ndarray_npy::NpzReader::new(File::open(&p).unwrap()).unwrap();
        let x: ndarray::Array2<f64> = npz.by_name("x").unwrap();
        let y: ndarray::Array2<f64> = npz.by_name("y").unwrap();
        assert_eq!(x, b);
        assert_eq!(y, b.t());
    }

    #[test]
    fn grid_arrays_flip_to_image_order() {
        let g = Array2::from_shape_fn((3, 2), |(r, c)| r * 10 + c);
        let img = grid_to_image(g.view());
        assert_eq!(img[[0, 0]], 20); // the largest-y grid row is the image's top row
        assert_eq!(img[[2, 1]], 1);
    }

    #[test]
    fn nested_npy_headers_are_refused_at_once() {
        // A header of nested brackets, as the npy fuzz target found: the NPY reader's parser took over 10 s.
        let dict = format!("{{'descr': '<f8', 'shape': {} }}", "[{ ".repeat(30));
        let mut npy = b"\x93NUMPY\x01\x00".to_vec();
        npy.extend_from_slice(&(dict.len() as u16).to_le_bytes());
        npy.extend_from_slice(dict.as_bytes());
        let e = decode_npy_f64(&npy, Path::new("n.npy")).unwrap_err().to_string();
        assert!(e.contains("not one flat dict"), "{e}");
        // A standard header still reads.
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.npy");
        write_npy(&p, &ndarray::Array2::<f64>::ones((2, 3))).unwrap();
        assert_eq!(read_npy_f64(&p).unwrap().shape(), &[2, 3]);
    }

    #[test]
    fn failed_writes_leave_no_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("never.png");
        let r = atomic_write(&p, |w| {
            w.write_all(b"half a file").unwrap();
            Err(Error::Shape("simulated failure".into()))
        });
        assert!(r.is_err());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "target or temporary file left behind");
        // A missing directory is an error naming the file, not a panic.
        let e = write_png_gray(&dir.path().join("no/such/dir.png"), ramp(2, 2).view(), BitDepth::Eight).unwrap_err();
        assert!(e.to_string().contains("dir.png"), "{e}");
        let e = read_png(&dir.path().join("missing.png")).unwrap_err();
        assert!(e.to_string().contains("missing.png"), "{e}");
    }
}

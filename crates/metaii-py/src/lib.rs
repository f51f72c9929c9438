//! `metaii._native`: the Python package's native module, a thin binding over [`metaii_api`].
//!
//! Every function takes its experiment's request as a dict, read by serde through `pythonize` (the
//! pure-Python layer in `python/metaii` builds it from keyword arguments, in SI units, leaving out what the
//! caller did not give so that the request's `Default`, the CLI's defaults, fills it in) and returns the
//! report's JSON, which is exactly what
//! `metaii ... --json` prints, with the report's arrays handed to numpy without a copy
//! ([`numpy::IntoPyArray`] moves the Rust buffer into the array's base object).
//!
//! Long calls run on a worker thread while the calling thread waits with the GIL released, re-taking it every
//! [`SIGNAL_POLL`] to run Python's signal handlers: Ctrl-C raises `KeyboardInterrupt` at once (the worker
//! finishes its computation in the background and its result is dropped). [`metaii_api::Error::Input`]
//! becomes `ValueError`, [`metaii_api::Error::Failed`] `RuntimeError`, both with the CLI's one-line message.
//!
//! Python usage is in docs/python.md; this crate is not usable from Rust (call `metaii_api` instead).

use metaii_api as api;
use metaii_api::{Context, Error};
use ndarray::Array2;
use num_complex::Complex64;
use numpy::{IntoPyArray, PyArray1, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use serde::de::DeserializeOwned;
use std::sync::mpsc;
use std::time::Duration;

/// How often a waiting call re-takes the GIL to run Python's signal handlers (KeyboardInterrupt).
pub const SIGNAL_POLL: Duration = Duration::from_millis(100);

/// The Python exception of a library error.
fn py_err(e: Error) -> PyErr {
    match e {
        Error::Input(m) => PyValueError::new_err(m),
        Error::Failed(m) => PyRuntimeError::new_err(m),
    }
}

/// A request from its Python dict (read by serde, as the JSON form would be); a malformed one (a wrong type
/// for a field) is the caller's fault.
fn read_request<R: DeserializeOwned>(obj: &Bound<'_, PyAny>) -> PyResult<R> {
    // The path names the field at fault (`period: invalid type: null, expected f64`).
    serde_path_to_error::deserialize(&mut pythonize::Depythonizer::from_object(obj)).map_err(|e| {
        let path = e.path().to_string();
        PyValueError::new_err(if path == "." { format!("request: {}", e.inner()) } else { format!("{path}: {}", e.inner()) })
    })
}

/// A report's JSON (what the CLI prints with `--json`).
fn json<T: serde::Serialize>(report: &T) -> PyResult<String> {
    serde_json::to_string(report).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// A call's context. No run-time limit: a Python caller chose the call, and Ctrl-C interrupts the wait (the
/// CLI's `--max-time` guards against mistyped flags). The memory limit stays.
fn context(parallel: bool) -> Context<'static> {
    let c = if parallel { Context::new() } else { Context::sequential() };
    c.with_max_time(f64::INFINITY)
}

/// Run `work` on a worker thread; wait with the GIL released, checking signals every [`SIGNAL_POLL`].
fn blocking<T: Send + 'static>(py: Python<'_>, work: impl FnOnce() -> T + Send + 'static) -> PyResult<T> {
    blocking_cancel(py, None, work)
}

/// [`blocking`], setting `cancel` when the wait is interrupted so that work which checks it stops early.
fn blocking_cancel<T: Send + 'static>(
    py: Python<'_>,
    cancel: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
    work: impl FnOnce() -> T + Send + 'static,
) -> PyResult<T> {
    let (tx, rx) = mpsc::sync_channel(1);
    std::thread::Builder::new()
        .name("metaii-call".into())
        .spawn(move || {
            // The receiver is gone only after an interrupt: nobody wants the result then.
            let _ = tx.send(work());
        })
        .map_err(|e| PyRuntimeError::new_err(format!("could not start a worker thread: {e}")))?;
    let mut rx = rx;
    loop {
        let (got, back) = py.detach(move || (rx.recv_timeout(SIGNAL_POLL), rx));
        rx = back;
        match got {
            Ok(v) => return Ok(v),
            Err(mpsc::RecvTimeoutError::Timeout) => {
                if let Err(e) = py.check_signals() {
                    if let Some(c) = &cancel {
                        c.store(true, std::sync::atomic::Ordering::Relaxed);
                    }
                    return Err(e);
                }
            }
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                return Err(PyRuntimeError::new_err("metaii: the computation panicked (a bug: please report it with the call)"));
            }
        }
    }
}

/// Parse a quantity in the CLI's unit syntax (`"547nm"`, `"0.5deg"`); `dim` is `length`, `angle` or `time`.
#[pyfunction]
fn quantity(name: &str, text: &str, dim: &str) -> PyResult<f64> {
    let d = match dim {
        "length" => optics_core::units::Dimension::Length,
        "angle" => optics_core::units::Dimension::Angle,
        "time" => optics_core::units::Dimension::Time,
        _ => return Err(PyValueError::new_err(format!("dim: expected length, angle or time, got {dim}"))),
    };
    metaii_api::input::quantity(name, text, d).map_err(py_err)
}

/// The built-in systems' names.
#[pyfunction]
fn builtin_systems() -> Vec<&'static str> {
    metaii_api::input::BUILTIN.iter().map(|(n, _)| *n).collect()
}

/// `metaii system --json` of a request.
#[pyfunction]
fn system(py: Python<'_>, request: &Bound<'_, PyAny>) -> PyResult<String> {
    let req: api::system::Request = read_request(request)?;
    let r = py.detach(|| api::system::run(&req, &Context::sequential())).map_err(py_err)?;
    json(&r)
}

/// Move a vector into a numpy array (no copy).
fn vec1<'py>(py: Python<'py>, v: Vec<f64>) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_vec(py, v)
}

/// `metaii fig2`: the report's JSON and its arrays.
#[pyfunction]
fn fig2<'py>(py: Python<'py>, request: &Bound<'py, PyAny>, parallel: bool) -> PyResult<(String, Bound<'py, PyDict>)> {
    let req: api::fig2::Request = read_request(request)?;
    let mut r = blocking(py, move || api::fig2::run(&req, &context(parallel)))?.map_err(py_err)?;
    let text = json(&r)?;
    let a = std::mem::take(&mut r.arrays);
    let d = PyDict::new(py);
    let disp = PyList::empty(py);
    for l in a.dispersion {
        let e = PyDict::new(py);
        e.set_item("wavelength_m", l.wavelength)?;
        e.set_item("z_m", vec1(py, l.zs))?;
        e.set_item("on_axis", vec1(py, l.on_axis))?;
        disp.append(e)?;
    }
    d.set_item("dispersion", disp)?;
    d.set_item("yz_maps", a.yz_maps.into_pyarray(py))?;
    let one = a.lenses.into_iter().next().ok_or_else(|| PyRuntimeError::new_err("fig2: no lens simulated"))?;
    d.set_item("z_m", vec1(py, one.zs))?;
    d.set_item("y_m", vec1(py, one.ys))?;
    d.set_item("on_axis", vec1(py, one.on_axis))?;
    d.set_item("window_m", vec1(py, one.window))?;
    d.set_item("focal_plane", one.focal_plane.into_pyarray(py))?;
    d.set_item("x_section", vec1(py, one.x_cut))?;
    d.set_item("mtf_freq_per_m", vec1(py, one.mtf_freq))?;
    d.set_item("mtf_x", vec1(py, one.mtf_x))?;
    d.set_item("mtf_limit_square", vec1(py, one.limit_square))?;
    d.set_item("mtf_limit_diagonal", vec1(py, one.limit_diagonal))?;
    Ok((text, d))
}

/// Describe an array argument that is not what was expected.
fn describe(obj: &Bound<'_, PyAny>) -> String {
    match obj.cast::<PyUntypedArray>() {
        Ok(a) => format!("a {} array of shape {:?}", a.dtype(), a.shape()),
        Err(_) => format!("a {}", obj.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "value".into())),
    }
}

/// A complex128 2-D array in any memory layout, copied into an owned standard-layout array.
fn complex_2d(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Array2<Complex64>> {
    match obj.extract::<PyReadonlyArray2<'_, Complex64>>() {
        Ok(a) => Ok(a.as_array().to_owned()),
        Err(_) => Err(PyValueError::new_err(format!(
            "{name}: expected a 2-D complex128 numpy array (convert with np.asarray(x, dtype=np.complex128)), got {}",
            describe(obj)
        ))),
    }
}

/// An `(H, W, 3)` uint8 array in any memory layout, as row-major RGB triples.
fn rgb_image(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<(usize, usize, Vec<[u8; 3]>)> {
    let bad = || PyValueError::new_err(format!("{name}: expected an (H, W, 3) uint8 numpy array, got {}", describe(obj)));
    let a = obj.extract::<PyReadonlyArray3<'_, u8>>().map_err(|_| bad())?;
    let v = a.as_array();
    let (h, w, c) = v.dim();
    if c != 3 || h == 0 || w == 0 {
        return Err(bad());
    }
    let rgb = match v.as_slice() {
        Some(s) => s.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect(),
        None => v.outer_iter().flat_map(|row| row.outer_iter().map(|p| [p[0], p[1], p[2]]).collect::<Vec<_>>()).collect(),
    };
    Ok((h, w, rgb))
}

/// Propagate a caller's field: the report's JSON and the output field on the input's grid.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn propagate_field<'py>(
    py: Python<'py>,
    field: &Bound<'py, PyAny>,
    dx: f64,
    dy: f64,
    wavelength: f64,
    z: f64,
    method: &str,
    parallel: bool,
) -> PyResult<(String, Bound<'py, PyAny>)> {
    let data = complex_2d("field", field)?;
    let method = api::propagate::FieldMethod::parse(method).map_err(py_err)?;
    let (ny, nx) = data.dim();
    let grid = optics_core::Grid::new(nx, ny, dx, dy).map_err(|e| PyValueError::new_err(format!("field: {e}")))?;
    let input = optics_core::Field::new(data, grid, wavelength).map_err(|e| PyValueError::new_err(e.to_string()))?;
    let mut r = blocking(py, move || api::propagate::field(&input, z, method, &context(parallel)))?.map_err(py_err)?;
    let text = json(&r)?;
    let out = std::mem::take(&mut r.output.data);
    Ok((text, out.into_pyarray(py).into_any()))
}

/// One RCWA cell (short: solved on the calling thread with the GIL released).
#[pyfunction]
fn rcwa_solve(py: Python<'_>, request: &Bound<'_, PyAny>, parallel: bool) -> PyResult<String> {
    let req: api::rcwa::Request = read_request(request)?;
    let r = py.detach(|| api::rcwa::run(&req, &context(parallel))).map_err(py_err)?;
    json(&r)
}

/// A cell swept over widths and wavelengths: the JSON and the `(wavelengths, widths)` arrays.
#[pyfunction]
fn rcwa_sweep<'py>(py: Python<'py>, request: &Bound<'py, PyAny>, parallel: bool) -> PyResult<(String, Bound<'py, PyDict>)> {
    let req: api::rcwa::SweepRequest = read_request(request)?;
    let r = blocking(py, move || api::rcwa::sweep(&req, &context(parallel)))?.map_err(py_err)?;
    let text = json(&r)?;
    let d = PyDict::new(py);
    d.set_item("t00", r.t00.into_pyarray(py))?;
    d.set_item("t00_power", r.t00_power.into_pyarray(py))?;
    d.set_item("phase_rad", r.phase_rad.into_pyarray(py))?;
    d.set_item("r_total", r.r_total.into_pyarray(py))?;
    d.set_item("t_total", r.t_total.into_pyarray(py))?;
    Ok((text, d))
}

/// `metaii library`: the JSON and the library's `(wavelengths, widths)` arrays.
#[pyfunction]
fn pillar_library<'py>(py: Python<'py>, request: &Bound<'py, PyAny>, parallel: bool) -> PyResult<(String, Bound<'py, PyDict>)> {
    let req: api::library::Request = read_request(request)?;
    let r = blocking(py, move || api::library::run(&req, &context(parallel)))?.map_err(py_err)?;
    let text = json(&r)?;
    let nw = r.library.first().map_or(0, |c| c.points.len());
    let shape = (r.library.len(), nw);
    let of = |f: &dyn Fn(&metalens_sim::library::Point) -> f64| Array2::from_shape_fn(shape, |(i, j)| f(&r.library[i].points[j]));
    let d = PyDict::new(py);
    d.set_item("width_m", vec1(py, r.library.first().map(|c| c.points.iter().map(|p| p.width).collect()).unwrap_or_default()))?;
    d.set_item("t00", Array2::from_shape_fn(shape, |(i, j)| r.library[i].points[j].t00).into_pyarray(py))?;
    d.set_item("t_rel", Array2::from_shape_fn(shape, |(i, j)| r.library[i].points[j].t_rel).into_pyarray(py))?;
    d.set_item("phase_rad", of(&|p| p.phase).into_pyarray(py))?;
    d.set_item("t00_power", of(&|p| p.t00_power).into_pyarray(py))?;
    d.set_item("t_total", of(&|p| p.t_total).into_pyarray(py))?;
    d.set_item("r_total", of(&|p| p.r_total).into_pyarray(py))?;
    Ok((text, d))
}

/// Layers given as `(image, z, pitch)` tuples (`pitch` `None`: auto), copied out of numpy (the only copy).
fn layer_images(layers: &Bound<'_, PyList>) -> PyResult<Vec<api::render::LayerImage>> {
    let mut out = Vec::with_capacity(layers.len());
    for (i, item) in layers.iter().enumerate() {
        let (img, z, pitch): (Bound<'_, PyAny>, f64, Option<f64>) =
            item.extract().map_err(|_| PyValueError::new_err(format!("layers[{i}]: expected an (image, z, pitch) tuple")))?;
        let (height, width, rgb) = rgb_image(&format!("layers[{i}] image"), &img)?;
        out.push(api::render::LayerImage { z, pitch, width, height, rgb });
    }
    Ok(out)
}

/// `metaii render`: the JSON and the EIA `(Ny, Nx, 3)` uint8; `layers` (a list of `(image, z, pitch)`) replaces
/// the request's scene.
#[pyfunction]
#[pyo3(signature = (request, layers, parallel))]
fn render<'py>(
    py: Python<'py>,
    request: &Bound<'_, PyAny>,
    layers: Option<Bound<'py, PyList>>,
    parallel: bool,
) -> PyResult<(String, Bound<'py, PyAny>)> {
    let req: api::render::Request = read_request(request)?;
    let r = match layers {
        None => blocking(py, move || api::render::run(&req, &context(parallel)))?,
        Some(l) => {
            let layers = layer_images(&l)?;
            blocking(py, move || api::render::run_layers(&req, layers, &context(parallel)))?
        }
    }
    .map_err(py_err)?;
    let text = json(&r)?;
    Ok((text, r.image.into_pyarray(py).into_any()))
}

/// `metaii view`: the JSON and the retinal image `(3, n, n)`; `eia` (an `(Ny, Nx, 3)` uint8 array) replaces the
/// request's scene.
#[pyfunction]
#[pyo3(signature = (request, eia, parallel))]
fn view<'py>(
    py: Python<'py>,
    request: &Bound<'py, PyAny>,
    eia: Option<Bound<'py, PyAny>>,
    parallel: bool,
) -> PyResult<(String, Bound<'py, PyAny>)> {
    let req: api::view::Request = read_request(request)?;
    let r = match eia {
        None => blocking(py, move || api::view::run(&req, &context(parallel)))?,
        Some(e) => {
            let (h, w, rgb) = rgb_image("eia", &e)?;
            let bytes: Vec<u8> = rgb.into_iter().flatten().collect();
            blocking(py, move || api::view::run_eia(&req, &bytes, (h, w), &context(parallel)))?
        }
    }
    .map_err(py_err)?;
    let text = json(&r)?;
    Ok((text, r.image.into_pyarray(py).into_any()))
}

/// `metaii focus-cue`: the JSON and each case's retinal image `(3, n, n)`, in the order of the JSON's cases.
#[pyfunction]
fn focus_cue<'py>(py: Python<'py>, request: &Bound<'py, PyAny>, parallel: bool) -> PyResult<(String, Bound<'py, PyList>)> {
    let req: api::focus_cue::Request = read_request(request)?;
    let mut r = blocking(py, move || api::focus_cue::run(&req, &context(parallel)))?.map_err(py_err)?;
    let text = json(&r)?;
    let images = PyList::empty(py);
    for c in &mut r.cases {
        images.append(std::mem::take(&mut c.image).into_pyarray(py))?;
    }
    Ok((text, images))
}

/// `metaii resolution`: the JSON and the ring target's retinal image.
#[pyfunction]
fn resolution<'py>(py: Python<'py>, request: &Bound<'py, PyAny>, parallel: bool) -> PyResult<(String, Bound<'py, PyAny>)> {
    let req: api::resolution::Request = read_request(request)?;
    let mut r = blocking(py, move || api::resolution::run(&req, &context(parallel)))?.map_err(py_err)?;
    let text = json(&r)?;
    let img: Array2<f64> = std::mem::take(&mut r.rings.image);
    Ok((text, img.into_pyarray(py).into_any()))
}

/// `metaii design field`: the report's JSON, the optimised and the hyperbolic phase per lattice cell, and their
/// pillar levels.
#[pyfunction]
fn design_field<'py>(py: Python<'py>, request: &Bound<'py, PyAny>, parallel: bool) -> PyResult<FieldArrays<'py>> {
    let req: api::design::FieldRequest = read_request(request)?;
    let mut r = blocking(py, move || api::design::field(&req, &context(parallel)))?.map_err(py_err)?;
    let text = json(&r)?;
    let (after, before) = (std::mem::take(&mut r.phase), std::mem::take(&mut r.phase_before));
    let (levels, levels_before) = (std::mem::take(&mut r.pillar_levels), std::mem::take(&mut r.levels_before));
    Ok((
        text,
        after.into_pyarray(py).into_any(),
        before.into_pyarray(py).into_any(),
        levels.into_pyarray(py).into_any(),
        levels_before.into_pyarray(py).into_any(),
    ))
}

/// The JSON and the four arrays of [`design_field`].
type FieldArrays<'py> = (String, Bound<'py, PyAny>, Bound<'py, PyAny>, Bound<'py, PyAny>, Bound<'py, PyAny>);

/// `metaii design pillars`: the report's JSON, the optimised and the nearest-phase level per lattice cell.
#[pyfunction]
fn design_pillars<'py>(
    py: Python<'py>,
    request: &Bound<'py, PyAny>,
    parallel: bool,
) -> PyResult<(String, Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let req: api::design::PillarsRequest = read_request(request)?;
    let mut r = blocking(py, move || api::design::pillars(&req, &context(parallel)))?.map_err(py_err)?;
    let text = json(&r)?;
    let (after, before) = (std::mem::take(&mut r.pillar_levels), std::mem::take(&mut r.pillar_levels_before));
    Ok((text, after.into_pyarray(py).into_any(), before.into_pyarray(py).into_any()))
}

/// `metaii design bifocal`: the report's JSON and the chosen rectangle's widths `wx`, `wy` per lattice cell.
#[pyfunction]
fn design_bifocal<'py>(
    py: Python<'py>,
    request: &Bound<'py, PyAny>,
    parallel: bool,
) -> PyResult<(String, Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let req: api::bifocal::BifocalRequest = read_request(request)?;
    let mut r = blocking(py, move || api::bifocal::bifocal(&req, &context(parallel)))?.map_err(py_err)?;
    let text = json(&r)?;
    let mut widths = std::mem::take(&mut r.pillar_widths).into_iter();
    let (wx, wy) = (widths.next().unwrap_or_default(), widths.next().unwrap_or_default());
    Ok((text, wx.into_pyarray(py).into_any(), wy.into_pyarray(py).into_any()))
}

/// A test hook: a call that takes `seconds` on the worker thread without the GIL, to show that other Python
/// threads run meanwhile and that Ctrl-C interrupts the wait.
#[pyfunction]
fn _sleep(py: Python<'_>, seconds: f64) -> PyResult<f64> {
    if !seconds.is_finite() {
        return Err(PyValueError::new_err(format!("seconds: expected a finite duration, got {seconds}")));
    }
    let d = Duration::from_secs_f64(seconds.clamp(0.0, 60.0));
    blocking(py, move || {
        std::thread::sleep(d);
        d.as_secs_f64()
    })
}

fn sweep_err(e: metaii_sweep::Error) -> PyErr {
    if e.is_input() { PyValueError::new_err(e.to_string()) } else { PyRuntimeError::new_err(e.to_string()) }
}

/// Run shard `k` of `n` of a sweep spec (its TOML text; `name` names it in messages) into `out`; the shard
/// report's JSON.
#[pyfunction]
#[pyo3(signature = (spec, name, out, k, n, threads, resume))]
#[allow(clippy::too_many_arguments)]
fn sweep_shard(
    py: Python<'_>,
    spec: &str,
    name: &str,
    out: std::path::PathBuf,
    k: usize,
    n: usize,
    threads: usize,
    resume: bool,
) -> PyResult<String> {
    let spec = metaii_sweep::Spec::parse(spec, name).map_err(sweep_err)?;
    let shard = metaii_sweep::Shard::new(k, n).map_err(sweep_err)?;
    let cancel = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let opts = metaii_sweep::Options { shard, resume, threads, stop_after_chunks: None, cancel: Some(cancel.clone()) };
    // Ctrl-C stops the shard before its next chunk: the chunks written stay, and `resume=True` continues.
    let r =
        blocking_cancel(py, Some(cancel), move || metaii_sweep::run_shard(&spec, &out, &opts, &metaii_api::Silent))?.map_err(sweep_err)?;
    json(&r)
}

/// Check a sweep spec and write (or check) the folder's manifest, before any shard runs.
#[pyfunction]
fn sweep_prepare(spec: &str, name: &str, out: std::path::PathBuf) -> PyResult<usize> {
    let spec = metaii_sweep::Spec::parse(spec, name).map_err(sweep_err)?;
    metaii_sweep::prepare(&spec, &out).map_err(sweep_err)?;
    Ok(spec.points())
}

/// Merge a sweep folder's shards (`sweep.parquet`, `sweep.csv`); the merge report's JSON.
#[pyfunction]
fn sweep_merge(py: Python<'_>, out: std::path::PathBuf, allow_missing: bool) -> PyResult<String> {
    let r = blocking(py, move || metaii_sweep::merge(&out, allow_missing))?.map_err(sweep_err)?;
    json(&r)
}

/// A sweep folder's rows as columns: `index` (int64), each parameter (float64, or a list of str for
/// choices), each metric (float64, NaN where none), `error` (list of str or None), `seconds`; and the missing
/// indices.
#[pyfunction]
fn sweep_table<'py>(py: Python<'py>, out: std::path::PathBuf) -> PyResult<(Bound<'py, PyDict>, Vec<usize>)> {
    let (m, t) = metaii_sweep::collect(&out).map_err(sweep_err)?;
    let d = PyDict::new(py);
    d.set_item("index", numpy::PyArray1::from_vec(py, t.rows.iter().map(|r| r.index as i64).collect()))?;
    for (j, c) in m.columns.iter().enumerate() {
        if m.text_columns.contains(c) {
            let v: Vec<String> = t.rows.iter().map(|r| r.params[j].to_string()).collect();
            d.set_item(c, v)?;
        } else {
            let v: Vec<f64> = t.rows.iter().map(|r| if let metaii_sweep::Value::Num(x) = r.params[j] { x } else { f64::NAN }).collect();
            d.set_item(c, vec1(py, v))?;
        }
    }
    for (j, c) in m.metrics.iter().enumerate() {
        d.set_item(c, vec1(py, t.rows.iter().map(|r| r.metrics[j].unwrap_or(f64::NAN)).collect()))?;
    }
    d.set_item("error", t.rows.iter().map(|r| r.error.clone()).collect::<Vec<_>>())?;
    d.set_item("seconds", vec1(py, t.rows.iter().map(|r| r.seconds).collect()))?;
    Ok((d, t.missing))
}

/// A benchmark hook: the median seconds of `repeats` runs of `metaii system` on the request, timed in Rust, so
/// that the Python call's overhead is its own time minus this.
#[pyfunction]
fn _system_seconds(request: &Bound<'_, PyAny>, repeats: usize) -> PyResult<f64> {
    let req: api::system::Request = read_request(request)?;
    let mut times = Vec::with_capacity(repeats.max(1));
    for _ in 0..repeats.max(1) {
        let t = std::time::Instant::now();
        let r = api::system::run(&req, &Context::sequential()).map_err(py_err)?;
        let _ = json(&r)?;
        times.push(t.elapsed().as_secs_f64());
    }
    Ok(api::timing::median(times))
}

/// The CPU model, for benchmark output.
#[pyfunction]
fn _cpu_model() -> String {
    api::timing::cpu_model()
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(quantity, m)?)?;
    m.add_function(wrap_pyfunction!(builtin_systems, m)?)?;
    m.add_function(wrap_pyfunction!(system, m)?)?;
    m.add_function(wrap_pyfunction!(fig2, m)?)?;
    m.add_function(wrap_pyfunction!(propagate_field, m)?)?;
    m.add_function(wrap_pyfunction!(rcwa_solve, m)?)?;
    m.add_function(wrap_pyfunction!(rcwa_sweep, m)?)?;
    m.add_function(wrap_pyfunction!(pillar_library, m)?)?;
    m.add_function(wrap_pyfunction!(render, m)?)?;
    m.add_function(wrap_pyfunction!(view, m)?)?;
    m.add_function(wrap_pyfunction!(focus_cue, m)?)?;
    m.add_function(wrap_pyfunction!(resolution, m)?)?;
    m.add_function(wrap_pyfunction!(design_field, m)?)?;
    m.add_function(wrap_pyfunction!(design_pillars, m)?)?;
    m.add_function(wrap_pyfunction!(design_bifocal, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_shard, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_merge, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_prepare, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_table, m)?)?;
    m.add_function(wrap_pyfunction!(_sleep, m)?)?;
    m.add_function(wrap_pyfunction!(_system_seconds, m)?)?;
    m.add_function(wrap_pyfunction!(_cpu_model, m)?)?;
    m.add("SIGNAL_POLL_S", SIGNAL_POLL.as_secs_f64())?;
    Ok(())
}

//! The command-line contract of docs/cli.md: JSON keys, exit codes, one-line errors, no partial files.

use serde_json::Value;
use std::path::Path;
use std::process::{Command, Output};

fn metaii(args: &[&str]) -> Output {
    metaii_in(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../.."), args)
}

fn metaii_in(cwd: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_metaii")).args(args).current_dir(cwd).output().unwrap()
}

fn json(args: &[&str]) -> Value {
    let out = metaii(args);
    assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{args:?}: stdout is not one JSON object: {e}"))
}

/// Exit code 2, exactly one line on stderr containing `want`, nothing on stdout.
fn refused(args: &[&str], want: &str) {
    let out = metaii(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: not one line: {err}");
    assert!(err.contains(want), "{args:?}: `{err}` lacks `{want}`");
    assert!(!err.contains("panicked") && !err.contains("backtrace"), "{err}");
    assert!(out.stdout.is_empty(), "{args:?}: wrote to stdout");
}

#[test]
fn system_json_has_the_contract_keys_and_the_paper_values() {
    let s = json(&["system", "--system", "data/systems/paper-real.toml", "--json"]);
    assert!((s["cdp_z_m"].as_f64().unwrap() + 0.03625).abs() < 1e-6);
    for key in ["magnification", "fov_rad", "angular_resolution_rad", "eyebox_m", "depth_of_field_m"] {
        assert!(!s[key].is_null(), "missing {key}");
    }
    let r = &s["angular_resolution_rad"];
    assert!(r["geometric"].is_f64() && r["diffraction"].is_f64() && r["limiting"] == r["diffraction"]);
    assert_eq!(s["resolution_limited_by"], "diffraction");
    assert_eq!(s["depth_of_field_m"].as_array().unwrap().len(), 2);
    let ar = json(&["system", "--system", "data/systems/paper-ar.toml", "--json"]);
    assert!((ar["cdp_z_m"].as_f64().unwrap() + 0.555).abs() < 1e-3);
    // Built-in names work without files.
    let b = json(&["system", "--system", "paper-ar", "--json"]);
    assert_eq!(b["cdp_z_m"], ar["cdp_z_m"]);
    // g = f: the plane is at infinity, reported, not divided by zero.
    let inf = json(&["system", "--gap", "5.8mm", "--json"]);
    assert!(inf["cdp_z_m"].is_null() && inf["cdp_at_infinity"] == true && inf["magnification"].is_null());
    // A real central depth plane behind the eye: no depth of field, still a two-element array, and a warning.
    let behind = json(&["system", "--gap", "7mm", "--json"]);
    assert_eq!(behind["depth_of_field_m"], serde_json::json!([null, null]));
    assert!(behind["warnings"].as_array().unwrap().iter().any(|w| w.as_str().unwrap().contains("behind the eye")));
}

#[test]
fn bad_input_is_refused_in_one_line_with_exit_code_2() {
    let dir = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/systems/paper-real.toml")).unwrap();
    let write = |name: &str, text: String| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    };
    refused(&["system", "--gap", "5.8 furlongs"], "--gap: invalid length `5.8 furlongs`: unknown unit `furlongs`");
    refused(&["system", "--gap", "1deg"], "`deg` is a unit of angle");
    refused(&["system", "--pupil", "0mm"], "pupil: expected a finite length > 0");
    refused(&["system", "--relief", "-20mm"], "relief: expected a finite length > 0");
    refused(&["system", "--system", "/no/such/file.toml"], "/no/such/file.toml");
    refused(&["system", "--system", "nonsense"], "neither a file nor a built-in system");
    refused(&["system", "--frobnicate"], "--frobnicate");
    let typo = write("typo.toml", base.replace("gap = ", "gapp = "));
    refused(&["system", "--system", &typo], "unknown field `gapp`");
    let broken = write("broken.toml", base.replace("[eye]", "[eye"));
    refused(&["system", "--system", &broken], "broken.toml:");
    let nan = write("nan.toml", base.replace("\"4mm\"", "nan"));
    refused(&["system", "--system", &nan], "eye.pupil_diameter");
    let zero = write("zero.toml", base.replace("count = [4, 4]", "count = [4, 0]"));
    refused(&["system", "--system", &zero], "lens_array.count[1]");
    let unit = write("unit.toml", base.replace("\"460um\"", "\"460 furlongs\""));
    refused(&["system", "--system", &unit], "lens_array.pitch");
    refused(&["bench", "fft", "--precision", "f16"], "--precision: expected f32 or f64");
    refused(&["bench", "fft", "--size", "1"], "--size");
    refused(&["bench", "fft", "--runs", "18446744073709551615"], "--runs");
    refused(&["bench", "propagation", "--runs", "0"], "--runs");
}

#[test]
fn bench_fft_reports_its_keys() {
    let b = json(&["bench", "fft", "--size", "64", "--runs", "3", "--json"]);
    assert_eq!(b["size"], 64);
    assert_eq!(b["precision"], "f64");
    assert_eq!(b["runs"], 3);
    assert!(b["median_s"].as_f64().unwrap() > 0.0);
    let b = json(&["bench", "fft", "--size", "48", "--precision", "f32", "--runs", "1", "--json"]);
    assert_eq!(b["precision"], "f32");
}

#[test]
fn demo_writes_its_files_only_under_out() {
    let dir = tempfile::tempdir().unwrap();
    let cwd = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let o = metaii_in(cwd.path(), &["demo", "--out", out.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let d: Value = serde_json::from_slice(&o.stdout).unwrap();
    let files: Vec<&str> = d["files"].as_array().unwrap().iter().map(|f| f.as_str().unwrap()).collect();
    assert!(files.len() >= 4);
    for f in &files {
        assert!(Path::new(f).starts_with(&out) && Path::new(f).exists(), "{f}");
    }
    // Nothing outside --out: the working directory stays empty, and --out holds exactly the listed files.
    assert_eq!(std::fs::read_dir(cwd.path()).unwrap().count(), 0);
    fn walk(p: &Path, acc: &mut Vec<std::path::PathBuf>) {
        for e in std::fs::read_dir(p).unwrap() {
            let path = e.unwrap().path();
            if path.is_dir() { walk(&path, acc) } else { acc.push(path) }
        }
    }
    let mut present = Vec::new();
    walk(&out, &mut present);
    assert_eq!(present.len(), files.len(), "{present:?}");
    assert_eq!(d["systems"].as_array().unwrap().len(), 2);
    assert!(d["fig2"]["focal_length_m"].is_f64(), "the demo runs fig2");
    // No temporary files are left behind.
    assert!(present.iter().all(|p| !p.to_string_lossy().ends_with(".tmp")));
    // An output path that is a file, not a directory, is bad input: exit 2, one line naming --out.
    let blocker = dir.path().join("file");
    std::fs::write(&blocker, "x").unwrap();
    refused(&["demo", "--out", blocker.to_str().unwrap()], "--out");
    refused(&["study", "propagation", "--out", blocker.to_str().unwrap()], "--out");
}

fn fig2_in(dir: &Path, extra: &[&str], threads: Option<&str>) -> Value {
    let out = dir.to_str().unwrap();
    let mut args = vec!["fig2", "--out", out, "--json"];
    args.extend_from_slice(extra);
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_metaii"));
    cmd.args(&args).current_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("../.."));
    if let Some(t) = threads {
        cmd.env("RAYON_NUM_THREADS", t);
    }
    let o = cmd.output().unwrap();
    assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn fig2_json_has_the_contract_keys_and_writes_its_files_under_out() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("fig2");
    let v = fig2_in(&out, &["--wavelengths", "547nm,630nm"], None);
    for key in ["focal_length_m", "fwhm_x_m", "fwhm_airy_m", "dof_m", "seconds"] {
        assert!(v[key].as_f64().is_some_and(|x| x.is_finite() && x > 0.0), "{key}: {}", v[key]);
    }
    let mtf = &v["mtf"];
    let n = mtf["freq_per_m"].as_array().unwrap().len();
    assert!(n > 10);
    for key in ["mtf_x", "limit_square", "limit_diagonal"] {
        assert_eq!(mtf[key].as_array().unwrap().len(), n, "{key}");
    }
    assert_eq!(v["lens_count"], 16);
    assert_eq!(v["lenses_simulated"], 1, "identical lenses are simulated once");
    assert!((v["focal_length_m"].as_f64().unwrap() / 5.8e-3 - 1.0).abs() < 0.01);
    // The dispersion: a diffractive lens's focus goes about as 1 / lambda.
    let d = v["dispersion"].as_array().unwrap();
    assert_eq!(d.len(), 2);
    let ratio = d[1]["focal_length_m"].as_f64().unwrap() / d[0]["focal_length_m"].as_f64().unwrap();
    assert!((ratio / (547.0 / 630.0) - 1.0).abs() < 0.01, "{ratio}");
    let files = v["files"].as_array().unwrap();
    assert!(files.len() >= 15);
    for f in files {
        let p = Path::new(f.as_str().unwrap());
        assert!(p.starts_with(&out) && p.is_file(), "{}", p.display());
    }
    assert!(out.join("fig2e_yz_maps.png").is_file() && out.join("fig2h_mtf.svg").is_file());
    assert!(v["reference_check"]["max_error_of_peak"].as_f64().unwrap() < 1e-2);
}

#[test]
fn fig2_results_do_not_depend_on_the_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let strip = |mut v: Value| {
        for k in ["seconds", "stages_s", "first_lens_stages_s", "dispersion_stages_s", "files"] {
            v.as_object_mut().unwrap().remove(k);
        }
        v
    };
    let a = fig2_in(&dir.path().join("one"), &["--wavelengths", "547nm", "--z-samples", "201"], Some("1"));
    let b = fig2_in(&dir.path().join("two"), &["--wavelengths", "547nm", "--z-samples", "201"], Some("2"));
    assert_eq!(strip(a), strip(b));
    for f in ["fig2_yz_maps.npy", "fig2_focal_plane.npy", "fig2_mtf.csv"] {
        let (x, y) = (std::fs::read(dir.path().join("one").join(f)).unwrap(), std::fs::read(dir.path().join("two").join(f)).unwrap());
        assert!(x == y, "{f} differs between 1 and 2 threads");
    }
}

#[test]
fn fig2_with_fabrication_variation_simulates_every_lens() {
    let dir = tempfile::tempdir().unwrap();
    let v = fig2_in(&dir.path().join("var"), &["--focal-sigma", "1%", "--wavelengths", "547nm", "--z-samples", "201", "--seed", "3"], None);
    assert_eq!(v["lenses_simulated"], 16);
    let fs: Vec<f64> = v["per_lens"].as_array().unwrap().iter().map(|l| l["focal_length_m"].as_f64().unwrap()).collect();
    let designs: Vec<f64> = v["per_lens"].as_array().unwrap().iter().map(|l| l["design_focal_length_m"].as_f64().unwrap()).collect();
    let spread = fs.iter().copied().fold(f64::NEG_INFINITY, f64::max) - fs.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(spread > 0.01 * 5.8e-3, "16 draws of a 1 % spread span more than 1 %: {spread:e}");
    // Each lens focuses where its own design puts it (less its focal shift, ~0.2 %).
    for (f, d) in fs.iter().zip(&designs) {
        assert!((f / d - 1.0).abs() < 0.005, "{f} vs {d}");
    }
}

#[test]
fn fig2_bad_input_is_refused_without_output() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bad");
    let o = out.to_str().unwrap();
    refused(&["fig2", "--lens", "library", "--library", "no-such.csv", "--out", o], "--library no-such.csv");
    let csv = dir.path().join("lib.csv");
    std::fs::write(&csv, "width_m,wavelength_m,amplitude,phase_rad\n0,5.47e-7,1,0\n1e-7,5.47e-7,1,1\n").unwrap();
    let c = csv.to_str().unwrap();
    // A library without the run's other wavelengths, and one with too few widths for the levels.
    refused(&["fig2", "--lens", "library", "--library", c, "--wavelengths", "630nm", "--out", o], "pillar library");
    refused(&["fig2", "--lens", "library", "--library", c, "--wavelengths", "547nm", "--levels", "1", "--out", o], "levels");
    refused(&["fig2", "--z-min", "4mm", "--z-max", "5mm", "--wavelengths", "547nm", "--out", o], "axial range");
    refused(&["fig2", "--z-min", "4mm", "--out", o], "--z-min/--z-max");
    refused(&["fig2", "--focal-sigma", "lots", "--out", o], "--focal-sigma");
    refused(&["fig2", "--wavelengths", "5mm", "--out", o], "--wavelengths");
    refused(&["fig2", "--levels", "1", "--lens", "quantized", "--out", o], "levels");
    assert!(!out.join("fig2.json").exists(), "a refused run wrote its result");
}

/// `metaii render` of the paper's scene with `method` and extra flags, into `out`.
fn render_paper(out: &Path, method: &str, extra: &[&str]) -> Value {
    let mut args = vec!["render", "--system", "paper-real", "--scene", "data/scenes/paper-real.toml", "--method", method, "--json"];
    args.extend_from_slice(&["--out", out.to_str().unwrap()]);
    args.extend_from_slice(extra);
    json(&args)
}

#[test]
fn render_writes_the_eia_and_the_methods_agree() {
    let dir = tempfile::tempdir().unwrap();
    let mut images = Vec::new();
    for method in ["auto", "lut", "viewpoint"] {
        let out = dir.path().join(format!("eia-{method}.png"));
        let v = render_paper(&out, method, &[]);
        assert_eq!(v["pixels"], 160000);
        assert_eq!(v["layers"], 2);
        assert!(out.is_file());
        images.push(std::fs::read(&out).unwrap());
    }
    assert!(images[0] == images[1] && images[1] == images[2], "the three renderers wrote different images");
    // A rotated array: the full table (auto falls back to it) against the reference.
    let (a, b) = (dir.path().join("rot-auto.png"), dir.path().join("rot-ref.png"));
    assert_eq!(render_paper(&a, "auto", &["--rotation", "0.2deg"])["method"], "lut");
    render_paper(&b, "viewpoint", &["--rotation", "0.2deg"]);
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
}

#[test]
fn render_by_the_thin_lens_mapping_and_its_reference() {
    let dir = tempfile::tempdir().unwrap();
    let (fast, rays, pin) = (dir.path().join("tl.png"), dir.path().join("rays.png"), dir.path().join("pin.png"));
    let v = render_paper(&fast, "thin-lens", &[]);
    assert_eq!(v["method"], "thin-lens");
    let mixed = v["thin_lens_mixed_fraction"].as_f64().unwrap();
    assert!((0.0..0.05).contains(&mixed), "two glyphs, little overlap: {mixed}");
    render_paper(&rays, "thin-lens-rays", &["--rays", "3"]);
    render_paper(&pin, "auto", &[]);
    let read = |p: &Path| optics_core::io::read_png_rgb8(p).unwrap().2;
    let (fast, rays, pin) = (read(&fast), read(&rays), read(&pin));
    let mean_abs = |a: &[u8], b: &[u8]| a.iter().zip(b).map(|(&x, &y)| (x as f64 - y as f64).abs()).sum::<f64>() / a.len() as f64;
    // The table and its 3^4-ray reference agree to within the reference's noise; the pinhole render, which
    // point-samples what the beams average, is further from both.
    let (fr, fp) = (mean_abs(&fast, &rays), mean_abs(&fast, &pin));
    assert!(fr < 1.0 && fr < fp, "thin-lens vs rays {fr}, vs pinhole {fp}");
    let o = dir.path().join("bad.png");
    let o = o.to_str().unwrap();
    let base = ["render", "--system", "paper-real", "--scene", "data/scenes/paper-real.toml", "--out", o];
    refused(&[&base[..], &["--method", "thin-lens", "--rotation", "0.1deg"]].concat(), "calibration.rotation");
    refused(&[&base[..], &["--method", "thin-lens-rays", "--rays", "0"]].concat(), "--rays");
    assert!(!Path::new(o).exists(), "a refused run wrote its image");
}

#[test]
fn bench_render_reports_its_keys() {
    let v = json(&["bench", "render", "--frames", "3", "--json"]);
    for key in [
        "median_frame_s",
        "lut_build_s",
        "reference_median_frame_s",
        "speedup_vs_reference",
        "output_copy_s",
        "layer_prepare_s",
        "separable_outside_pool_median_frame_s",
        "separable_sequential_median_frame_s",
    ] {
        assert!(v[key].as_f64().is_some_and(|x| x > 0.0), "{key}: {}", v[key]);
    }
    assert_eq!(v["lut_bytes"], 400 * 400 * 8 * 4);
    assert_eq!(v["pixels"], 160000);
    assert_eq!(v["layers"], 8);
    assert_eq!(v["identical_to_reference"], true);
    let names = ["portable", "avx2", "avx2-select", "avx512", "composite", "composite-avx2", "composite-avx512", "lit-copy"];
    assert!(names.contains(&v["kernel"].as_str().unwrap()), "{}", v["kernel"]);
    let kernels = v["kernel_sequential_median_frame_s"].as_object().unwrap();
    assert!(kernels.contains_key("portable") && kernels.contains_key(v["kernel"].as_str().unwrap()), "{kernels:?}");
}

#[test]
fn render_bad_input_is_refused_without_output() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.png");
    let o = out.to_str().unwrap();
    let scene = |text: &str| {
        let p = dir.path().join(format!("s{}.toml", text.len()));
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    let three = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/scenes/paper-real/three.png");
    let t = three.to_str().unwrap();
    refused(&["render", "--system", "paper-real", "--scene", "no/such.toml", "--out", o], "no/such.toml");
    refused(
        &["render", "--system", "paper-real", "--scene", &scene(&format!("[[layer]]\nimage = \"{t}\"\nz = \"0mm\"\n")), "--out", o],
        "layer[0].z",
    );
    refused(
        &["render", "--system", "paper-real", "--scene", &scene("[[layer]]\nimage = \"missing.png\"\nz = \"-36mm\"\n"), "--out", o],
        "missing.png",
    );
    refused(&["render", "--system", "paper-real", "--scene", &scene(""), "--out", o], "layer");
    refused(
        &["render", "--system", "paper-real", "--scene", &scene(&format!("[[layer]]\nimage = \"{t}\"\nz = \"25mm\"\n")), "--out", o],
        "in front of the eye",
    );
    refused(
        &[
            "render",
            "--system",
            "paper-real",
            "--scene",
            &scene(&format!("[[layer]]\nimage = \"{t}\"\nz = \"-36mm\"\npitch = \"-1um\"\n")),
            "--out",
            o,
        ],
        "pitch",
    );
    refused(
        &[
            "render",
            "--system",
            "paper-real",
            "--scene",
            "data/scenes/paper-real.toml",
            "--out",
            o,
            "--method",
            "separable",
            "--rotation",
            "1deg",
        ],
        "calibration.rotation",
    );
    refused(
        &[
            "render",
            "--system",
            "paper-real",
            "--scene",
            "data/scenes/paper-real.toml",
            "--out",
            dir.path().join("x.jpg").to_str().unwrap(),
        ],
        "--out",
    );
    assert!(!out.exists(), "a refused render wrote its image");
    let many: String = (0..65).map(|i| format!("[[layer]]\nimage = \"{t}\"\nz = \"-{}mm\"\n", 30 + i)).collect();
    refused(&["render", "--system", "paper-real", "--scene", &scene(&many), "--out", o], "at most 64 layers");
}

/// The study's rows, thin-lens section and charts are tested in the library (`metaii_api::study::render`, at
/// small settings); here the command-line contract: a bad `--out` is refused before the minutes of work.
#[test]
fn study_render_refuses_a_bad_out_before_working() {
    let dir = tempfile::tempdir().unwrap();
    let blocker = dir.path().join("file");
    std::fs::write(&blocker, "x").unwrap();
    let t = std::time::Instant::now();
    refused(&["study", "render", "--out", blocker.to_str().unwrap()], "--out");
    assert!(t.elapsed().as_secs_f64() < 10.0, "the study ran before its output folder was checked");
}

/// A little-endian f64 `.npy` file of shape (h, w).
fn write_npy(path: &Path, h: usize, w: usize, v: &[f64]) {
    let mut header = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({h}, {w}), }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    for x in v {
        bytes.extend_from_slice(&x.to_le_bytes());
    }
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn render_takes_rgbd_scenes_and_refuses_bad_depth_maps() {
    let dir = tempfile::tempdir().unwrap();
    let three = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/scenes/paper-real/three.png");
    std::fs::copy(&three, dir.path().join("c.png")).unwrap();
    // A depth ramp from 30 to 45 mm behind the array across the 150 x 150 glyph image.
    let depth: Vec<f64> = (0..150 * 150).map(|i| -30e-3 - 15e-3 * (i % 150) as f64 / 149.0).collect();
    write_npy(&dir.path().join("d.npy"), 150, 150, &depth);
    write_npy(&dir.path().join("small.npy"), 10, 10, &depth[..100]);
    let mut nan = depth.clone();
    nan[77] = f64::NAN;
    write_npy(&dir.path().join("nan.npy"), 150, 150, &nan);
    let scene = |d: &str, extra: &str| {
        let p = dir.path().join(format!("scene-{d}.toml"));
        std::fs::write(&p, format!("[rgbd]\ncolor = \"c.png\"\ndepth = \"{d}\"\npitch = \"33um\"\n{extra}")).unwrap();
        p.to_str().unwrap().to_string()
    };
    let out = dir.path().join("eia.png");
    let v =
        json(&["render", "--system", "paper-real", "--scene", &scene("d.npy", "layers = 6\n"), "--out", out.to_str().unwrap(), "--json"]);
    assert_eq!(v["layers"], 6);
    assert!(out.is_file());
    // A 15 mm ramp over 5 mm of image is a steep slope: warned as the layered method's failure region.
    assert!(v["warnings"].as_array().unwrap().iter().any(|w| w.as_str().unwrap().contains("slip")), "{}", v["warnings"]);
    let o = dir.path().join("bad.png");
    refused(&["render", "--system", "paper-real", "--scene", &scene("small.npy", ""), "--out", o.to_str().unwrap()], "rgbd.depth");
    refused(&["render", "--system", "paper-real", "--scene", &scene("nan.npy", ""), "--out", o.to_str().unwrap()], "NaN");
    refused(
        &["render", "--system", "paper-real", "--scene", &scene("d.txt", ""), "--out", o.to_str().unwrap()],
        ".npy, .exr or 16-bit .png",
    );
    // The same ramp as a 16-bit PNG of 1 um counts (z = -count x 1 um) renders exactly as the NPY of the same
    // quantised depths; a zero count is an empty sample.
    let counts: Vec<f64> = depth.iter().map(|z| (-z / 1e-6).round()).collect();
    let png = ndarray::Array2::from_shape_fn((150, 150), |(r, c)| counts[r * 150 + c] / 65535.0);
    optics_core::io::write_png_gray(&dir.path().join("d16.png"), png.view(), optics_core::io::BitDepth::Sixteen).unwrap();
    write_npy(&dir.path().join("dq.npy"), 150, 150, &counts.iter().map(|c| -c * 1e-6).collect::<Vec<_>>());
    let (a, b) = (dir.path().join("a.png"), dir.path().join("b.png"));
    json(&["render", "--system", "paper-real", "--scene", &scene("dq.npy", ""), "--out", a.to_str().unwrap(), "--json"]);
    json(&[
        "render",
        "--system",
        "paper-real",
        "--scene",
        &scene("d16.png", "depth_scale = \"-1um\"\n"),
        "--out",
        b.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap(), "PNG16 and NPY depth renders differ");
    // With depth_offset = -30 mm the ramp's first column is count 0: empty, as the same column made black in
    // the colour image is for the NPY route.
    let offset_counts: Vec<f64> = depth.iter().map(|z| ((-30e-3 - z) / 1e-6).round()).collect();
    let png0 = ndarray::Array2::from_shape_fn((150, 150), |(r, c)| offset_counts[r * 150 + c] / 65535.0);
    optics_core::io::write_png_gray(&dir.path().join("d0.png"), png0.view(), optics_core::io::BitDepth::Sixteen).unwrap();
    let mut colour = optics_core::io::read_png(&dir.path().join("c.png")).unwrap().data;
    for r in 0..150 {
        for ch in 0..3 {
            colour[[r, 0, ch]] = 0.0;
        }
    }
    optics_core::io::write_png_rgb(&dir.path().join("c0.png"), &colour, optics_core::io::BitDepth::Eight).unwrap();
    let dq0: Vec<f64> = offset_counts.iter().map(|c| -30e-3 - c * 1e-6).map(|z| if z == -30e-3 { -31e-3 } else { z }).collect();
    write_npy(&dir.path().join("dq0.npy"), 150, 150, &dq0);
    let scene_c = |colour: &str, d: &str, extra: &str| {
        let p = dir.path().join(format!("scene-{colour}-{d}.toml"));
        std::fs::write(&p, format!("[rgbd]\ncolor = \"{colour}\"\ndepth = \"{d}\"\npitch = \"33um\"\n{extra}")).unwrap();
        p.to_str().unwrap().to_string()
    };
    let (c0, d0) = (dir.path().join("c0-eia.png"), dir.path().join("d0-eia.png"));
    json(&["render", "--system", "paper-real", "--scene", &scene_c("c0.png", "dq0.npy", ""), "--out", c0.to_str().unwrap(), "--json"]);
    json(&[
        "render",
        "--system",
        "paper-real",
        "--scene",
        &scene_c("c.png", "d0.png", "depth_scale = \"-1um\"\ndepth_offset = \"-30mm\"\n"),
        "--out",
        d0.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(std::fs::read(&c0).unwrap(), std::fs::read(&d0).unwrap(), "count 0 is not an empty sample");
    refused(&["render", "--system", "paper-real", "--scene", &scene("d16.png", ""), "--out", o.to_str().unwrap()], "depth_scale");
    refused(
        &["render", "--system", "paper-real", "--scene", &scene("c.png", "depth_scale = \"-1um\"\n"), "--out", o.to_str().unwrap()],
        "16-bit grey",
    );
    refused(
        &["render", "--system", "paper-real", "--scene", &scene("d.npy", "depth_scale = \"-1um\"\n"), "--out", o.to_str().unwrap()],
        "only with a 16-bit PNG",
    );
    assert!(!o.exists());
}

#[test]
fn render_a_folder_of_scenes_as_a_sequence() {
    let dir = tempfile::tempdir().unwrap();
    let frames = dir.path().join("frames");
    std::fs::create_dir(&frames).unwrap();
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/scenes/paper-real");
    let (three, d) = (data.join("three.png"), data.join("d.png"));
    // Three frames: the "3" moving in depth in front of a fixed "D" (the first and last share geometry).
    for (i, z) in ["-36.25mm", "-40mm", "-36.25mm"].iter().enumerate() {
        let text = format!(
            "[[layer]]\nimage = \"{}\"\nz = \"{z}\"\n\n[[layer]]\nimage = \"{}\"\nz = \"-46.25mm\"\n",
            three.display(),
            d.display()
        );
        std::fs::write(frames.join(format!("f{i}.toml")), text).unwrap();
    }
    let out = dir.path().join("eias");
    let v = json(&["render", "--system", "paper-real", "--scene", frames.to_str().unwrap(), "--out", out.to_str().unwrap(), "--json"]);
    assert_eq!(v["frames"], 3);
    assert_eq!(v["table_builds"], 3, "each frame's geometry differs from the one before it");
    assert!(v["frames_per_s"].as_f64().unwrap() > 0.0);
    for i in 0..3 {
        assert!(out.join(format!("f{i}.png")).is_file());
    }
    assert_eq!(std::fs::read(out.join("f0.png")).unwrap(), std::fs::read(out.join("f2.png")).unwrap());
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    refused(&["render", "--system", "paper-real", "--scene", empty.to_str().unwrap(), "--out", out.to_str().unwrap()], "found none");
}

#[test]
fn render_takes_point_clouds_and_refuses_truncated_ones() {
    let dir = tempfile::tempdir().unwrap();
    let n = 2000;
    let mut body = Vec::new();
    for i in 0..n {
        // A spiral of points 30-50 mm behind the array, in millimetres (scale 1e-3).
        let t = i as f64 / n as f64;
        let (x, y, z) = ((t * 40.0).cos() * 2.0 * t, (t * 40.0).sin() * 2.0 * t, -30.0 - 20.0 * t);
        for v in [x as f32, y as f32, z as f32] {
            body.extend_from_slice(&v.to_le_bytes());
        }
        body.extend_from_slice(&[255, (i % 256) as u8, 40]);
    }
    let header = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
    );
    let mut ply = header.into_bytes();
    ply.extend_from_slice(&body);
    std::fs::write(dir.path().join("c.ply"), &ply).unwrap();
    std::fs::write(dir.path().join("t.ply"), &ply[..ply.len() - 100]).unwrap();
    for (name, file) in [("good", "c.ply"), ("trunc", "t.ply")] {
        std::fs::write(dir.path().join(format!("{name}.toml")), format!("[points]\nfile = \"{file}\"\nscale = 1e-3\nlayers = 5\n"))
            .unwrap();
    }
    let out = dir.path().join("eia.png");
    let scene = |n: &str| dir.path().join(format!("{n}.toml")).to_str().unwrap().to_string();
    let v = json(&["render", "--system", "paper-real", "--scene", &scene("good"), "--out", out.to_str().unwrap(), "--json"]);
    assert_eq!(v["layers"], 5);
    let bad = dir.path().join("bad.png");
    refused(&["render", "--system", "paper-real", "--scene", &scene("trunc"), "--out", bad.to_str().unwrap()], "truncated");
    assert!(!bad.exists());
    // A plane of points two voxels apart (the voxel is 36.8 um at 40 mm): warned as too sparse, and quiet
    // once points.fill closes the gaps.
    let mut plane = String::from(
        "ply\nformat ascii 1.0\nelement vertex 900\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n",
    );
    for i in 0..900 {
        let (x, y) = (((i % 30) as f64 - 14.75) * 0.0736, ((i / 30) as f64 - 14.75) * 0.0736);
        plane += &format!("{x} {y} -40 200 120 60\n");
    }
    std::fs::write(dir.path().join("plane.ply"), plane).unwrap();
    for (name, extra) in [("sparse", ""), ("filled", "fill = 1\n")] {
        std::fs::write(
            dir.path().join(format!("{name}.toml")),
            format!("[points]\nfile = \"plane.ply\"\nscale = 1e-3\nlayers = 1\n{extra}"),
        )
        .unwrap();
    }
    let warned = |v: &Value| v["warnings"].as_array().unwrap().iter().any(|w| w.as_str().unwrap().contains("points.fill"));
    let sparse = json(&["render", "--system", "paper-real", "--scene", &scene("sparse"), "--out", out.to_str().unwrap(), "--json"]);
    let filled = json(&["render", "--system", "paper-real", "--scene", &scene("filled"), "--out", out.to_str().unwrap(), "--json"]);
    assert!(warned(&sparse) && !warned(&filled), "{} / {}", sparse["warnings"], filled["warnings"]);
}

fn view_paper(out: &Path, extra: &[&str], threads: &str) -> Output {
    let mut args = vec!["view", "--system", "paper-real", "--scene", "data/scenes/paper-real.toml", "--retina", "128", "--json"];
    args.extend_from_slice(&["--out", out.to_str().unwrap()]);
    args.extend_from_slice(extra);
    Command::new(env!("CARGO_BIN_EXE_metaii"))
        .args(&args)
        .current_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("../.."))
        .env("RAYON_NUM_THREADS", threads)
        .output()
        .unwrap()
}

#[test]
fn view_writes_the_retinal_image_independently_of_threads() {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = Vec::new();
    for threads in ["1", "2"] {
        let out = dir.path().join(format!("retina-{threads}.png"));
        let o = view_paper(&out, &["--focus", "-36.25mm", "--angle", "1deg"], threads);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v: Value = serde_json::from_slice(&o.stdout).unwrap();
        for key in ["focus_z_m", "view_angle_rad", "peak", "image_s", "seconds"] {
            assert!(v[key].is_f64(), "{key}: {}", v[key]);
        }
        assert!((v["focus_z_m"].as_f64().unwrap() + 36.25e-3).abs() < 1e-12);
        assert!(v["diagnostics"].as_array().unwrap().len() == 3 && v["files"][0].as_str().unwrap().ends_with(".png"));
        assert!(v["peak"].as_f64().unwrap() > 0.3, "a glyph in focus is bright: {}", v["peak"]);
        bytes.push(std::fs::read(&out).unwrap());
    }
    assert!(bytes[0] == bytes[1], "1 and 2 threads wrote different images");
    // The reference method runs through the same command.
    let out = dir.path().join("reference.png");
    let o = view_paper(&out, &["--focus", "-36.25mm", "--method", "reference", "--rays", "50"], "2");
    assert!(o.status.success() && out.is_file(), "{}", String::from_utf8_lossy(&o.stderr));
    // The quantised lens's kernel (from metalens-sim's focal plane) dims the image by its efficiency.
    let peak = |extra: &[&str]| {
        let out = dir.path().join("k.png");
        let o = view_paper(&out, &[&["--focus", "-36.25mm"], extra].concat(), "2");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice::<Value>(&o.stdout).unwrap()["peak"].as_f64().unwrap()
    };
    let (ideal, quantized) = (peak(&[]), peak(&["--psf", "quantized", "--levels", "4"]));
    assert!(quantized < 0.95 * ideal && quantized > 0.5 * ideal, "4-level lens {quantized} against ideal {ideal}");
    // An angle outside the field of view is a warning, not a refusal.
    let out = dir.path().join("wide.png");
    let o = view_paper(&out, &["--focus", "-36.25mm", "--angle", "4deg"], "2");
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["warnings"].as_array().unwrap().iter().any(|w| w.as_str().unwrap().contains("outside the field of view")), "{v}");
}

#[test]
fn view_bad_input_is_refused_without_output() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.png");
    let o = out.to_str().unwrap();
    let base = ["view", "--scene", "data/scenes/paper-real.toml", "--out", o];
    fn join<'a>(base: &[&'a str], extra: &[&'a str]) -> Vec<&'a str> {
        base.iter().chain(extra).copied().collect()
    }
    refused(&join(&base, &["--focus", "30mm"]), "accommodation");
    refused(&join(&base, &["--focus", "-36.25mm", "--pupil", "0mm"]), "--pupil");
    refused(&join(&base, &["--focus", "-36.25mm", "--pupil", "-2mm"]), "--pupil");
    refused(&join(&base, &["--focus", "banana"]), "--focus");
    refused(&join(&base, &["--focus", "-36.25mm", "--retina", "1"]), "--retina");
    let npy = dir.path().join("spot.npy");
    write_npy(&npy, 2, 2, &[1.0, f64::NAN, 0.5, 0.2]);
    refused(&join(&base, &["--focus", "-36.25mm", "--psf", npy.to_str().unwrap()]), "--psf-pitch");
    refused(&join(&base, &["--focus", "-36.25mm", "--psf", npy.to_str().unwrap(), "--psf-pitch", "0.1um"]), "spot.npy");
    refused(
        &["view", "--scene", "data/scenes/paper-real.toml", "--focus", "-36.25mm", "--out", dir.path().join("x.jpg").to_str().unwrap()],
        "--out",
    );
    // A scene that does not fit the system: a layer behind the eye.
    let scene = dir.path().join("behind.toml");
    let png = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/scenes/paper-real/three.png");
    std::fs::write(&scene, format!("[[layer]]\nimage = \"{}\"\nz = \"30mm\"\n", png.display())).unwrap();
    refused(&["view", "--scene", scene.to_str().unwrap(), "--focus", "-36.25mm", "--out", o], "z");
    assert!(!out.exists(), "a refused command wrote its output");
}

#[test]
fn focus_cue_json_has_the_contract_keys() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("fc");
    let v = json(&["focus-cue", "--out", out.to_str().unwrap(), "--retina", "160", "--pupils", "1mm", "--json"]);
    for key in ["parallax_predicted_rad", "parallax_simulated_rad", "seconds", "cue_s"] {
        assert!(v[key].is_f64(), "{key}: {}", v[key]);
    }
    let cases = v["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 6, "two accommodations x three views");
    for c in cases {
        let g = c["glyphs"].as_array().unwrap();
        assert_eq!(g.len(), 2);
        for glyph in g {
            assert!(glyph["sharpness"].as_f64().unwrap() > 0.0 && glyph["centroid_rad"][0].is_f64(), "{glyph}");
        }
    }
    // The focus cue: on the near glyph it is the sharper one, on the far glyph the reverse.
    let s = |i: usize, k: usize| cases[i]["glyphs"][k]["sharpness"].as_f64().unwrap();
    assert!(s(1, 0) > s(1, 1) && s(4, 1) > s(4, 0), "{} {} {} {}", s(1, 0), s(1, 1), s(4, 0), s(4, 1));
    assert!(v["parallax_predicted_rad"].as_f64().unwrap() < 0.0);
    assert_eq!(v["parallax_by_pupil"].as_array().unwrap().len(), 1);
    for f in v["files"].as_array().unwrap() {
        let f = Path::new(f.as_str().unwrap());
        assert!(f.starts_with(&out) && f.exists(), "{}", f.display());
    }
}

#[test]
fn rcwa_json_has_the_contract_keys_and_refuses_bad_input() {
    let v = json(&[
        "rcwa",
        "--period",
        "416nm",
        "--height",
        "500nm",
        "--width",
        "200nm",
        "--shape",
        "square",
        "--n-pillar",
        "1.9",
        "--n-substrate",
        "1.46",
        "--wavelength",
        "547nm",
        "--harmonics",
        "25",
        "--json",
    ]);
    for key in ["t00_re", "t00_im", "t00_power", "phase_rad", "r_total", "t_total", "seconds"] {
        assert!(v[key].is_f64(), "{key}: {}", v[key]);
    }
    let (r, t) = (v["r_total"].as_f64().unwrap(), v["t_total"].as_f64().unwrap());
    assert!((r + t - 1.0).abs() < 1e-9, "lossless: R + T = {}", r + t);
    // No pillar: the phase against the empty cell is zero.
    let e = json(&["rcwa", "--width", "0nm", "--harmonics", "9", "--json"]);
    assert!(e["phase_rad"].as_f64().unwrap().abs() < 1e-12, "{e}");
    refused(&["rcwa", "--width", "500nm"], "--width");
    refused(&["rcwa", "--width", "200nm", "--harmonics", "0"], "harmonics");
    refused(&["rcwa", "--width", "200nm", "--n-pillar", "NaN"], "--n-pillar");
    refused(&["rcwa", "--width", "200nm", "--factorization", "zigzag"], "--factorization");
    refused(&["rcwa", "--width", "200nm", "--wavelength", "-5nm"], "wavelength");
    // Materials: by name or YAML file, each at the wavelength; unknown ones and wavelengths beyond the data
    // are refused with what was expected (exit 2, one line).
    let m = json(&["rcwa", "--width", "200nm", "--harmonics", "25", "--n-pillar", "tio2", "--n-substrate", "fused-silica", "--json"]);
    let nk = m["pillar_nk"].as_array().unwrap();
    assert!((nk[0].as_f64().unwrap() - 2.166).abs() < 1e-3 && nk[1].as_f64().unwrap() < 1e-3, "{m}");
    assert!((m["substrate_n"].as_f64().unwrap() - 1.46004).abs() < 1e-5, "Malitson at 547 nm: {m}");
    refused(&["rcwa", "--width", "200nm", "--n-pillar", "unobtainium"], "--n-pillar: unobtainium: expected an index");
    refused(&["rcwa", "--width", "200nm", "--n-substrate", "missing.yml"], "--n-substrate: missing.yml");
    refused(&["rcwa", "--width", "200nm", "--n-pillar", "imprint-resin", "--wavelength", "300nm"], "0.38 to 1 um, got 300.0 nm");
    refused(
        &["library", "--out", "/tmp/never", "--n-pillar", "imprint-resin", "--wavelengths", "547nm,1200nm"],
        "0.38 to 1 um, got 1200.0 nm",
    );
}

/// The pillar-realised lens from a library `metaii library` wrote: realistic (lower) efficiency than the
/// ideal lens, the chosen pillars reported, the same focus within the sampling's uncertainty.
#[test]
fn fig2_realises_the_lens_from_a_pillar_library() {
    let dir = tempfile::tempdir().unwrap();
    let lib = dir.path().join("lib");
    json(&["library", "--out", lib.to_str().unwrap(), "--widths", "24", "--harmonics", "49", "--wavelengths", "547nm", "--json"]);
    let csv = lib.join("library.csv");
    let common = ["--wavelengths", "547nm", "--z-samples", "101"];
    let ideal = fig2_in(&dir.path().join("ideal"), &common, None);
    let mut extra = vec!["--lens", "library", "--library", csv.to_str().unwrap()];
    extra.extend(common);
    let real = fig2_in(&dir.path().join("real"), &extra, None);
    let p = &real["pillars"];
    assert_eq!(p["width_m"].as_array().unwrap().len(), 8, "{p}");
    assert!(real["lens_model"].as_str().unwrap().starts_with("pillar library"), "{}", real["lens_model"]);
    let (e0, e1) = (ideal["efficiency"].as_f64().unwrap(), real["efficiency"].as_f64().unwrap());
    assert!(e1 < 0.9 * e0 && e1 > 0.3, "pillar lens efficiency {e1} against ideal {e0}");
    let (f0, f1) = (ideal["focal_length_m"].as_f64().unwrap(), real["focal_length_m"].as_f64().unwrap());
    assert!((f1 / f0 - 1.0).abs() < 0.01, "focus {f1} against {f0}");
}

#[test]
fn library_writes_its_files_and_reports_coverage() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("lib");
    let v =
        json(&["library", "--out", out.to_str().unwrap(), "--widths", "9", "--harmonics", "9", "--wavelengths", "547nm,630nm", "--json"]);
    let cov = v["phase_coverage_rad"].as_array().unwrap();
    assert_eq!(cov.len(), 2);
    assert!(cov.iter().all(|c| c.as_f64().unwrap() > 1.0), "{cov:?}");
    assert_eq!(v["set"]["pillars"].as_array().unwrap().len(), 8);
    for f in v["files"].as_array().unwrap() {
        let f = Path::new(f.as_str().unwrap());
        assert!(f.starts_with(&out) && f.exists(), "{}", f.display());
    }
    let csv = std::fs::read_to_string(out.join("library.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 2 * 9, "header and one row per width and wavelength");
    // A config file, and bad input refused in one line.
    let cfg = dir.path().join("lib.toml");
    std::fs::write(&cfg, "period = \"416nm\"\nwidths = 5\nharmonics = 9\nwavelengths = [\"547nm\"]\nshape = \"circle\"\n").unwrap();
    let c = json(&["library", "--out", out.to_str().unwrap(), "--config", cfg.to_str().unwrap(), "--json"]);
    assert_eq!(c["shape"], "circle");
    std::fs::write(&cfg, "perriod = \"416nm\"\n").unwrap();
    refused(&["library", "--out", out.to_str().unwrap(), "--config", cfg.to_str().unwrap()], "--config");
    refused(&["library", "--out", out.to_str().unwrap(), "--gap", "500nm"], "--gap");
}

/// `metaii propagate`: the plan explained, the accuracy target met by refinement with an estimate the direct
/// Rayleigh-Sommerfeld sum confirms, the files under --out, bad input refused.
#[test]
fn propagate_meets_its_accuracy_target_and_explains_its_plan() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("p");
    let o = out.to_str().unwrap();
    let plain = json(&["propagate", "--samples", "41", "--reference", "--out", o, "--json"]);
    assert_eq!(plain["plan"]["method"], "AngularSpectrum");
    assert!(!plain["plan"]["explanation"].as_array().unwrap().is_empty());
    assert!(plain["estimated_rel_error"].is_null(), "no target, no estimate");
    let e_plan = plain["reference_rel_l2"].as_f64().unwrap();
    let v = json(&["propagate", "--samples", "41", "--accuracy", "3e-3", "--reference", "--out", o, "--json"]);
    let est = v["estimated_rel_error"].as_f64().unwrap();
    let reference = v["reference_rel_l2"].as_f64().unwrap();
    assert!(est < 3e-3 && v["accuracy_met"] == true, "target not met: {est}");
    assert!(v["refinements"].as_array().unwrap().len() >= 2);
    // The refined solve is closer to the independent reference than the plan's, and within twice the estimate
    // or the reference's own resolution (a sum over the lens sampled near a wavelength: about 1e-3).
    assert!(reference < e_plan && reference < (2.0 * est).max(1.5e-3), "reference {reference}, estimate {est}, plan {e_plan}");
    let fwhm = v["fwhm_x_m"].as_f64().unwrap();
    assert!((fwhm - 6.1e-6).abs() < 0.2e-6, "{fwhm}");
    for f in v["files"].as_array().unwrap() {
        assert!(Path::new(f.as_str().unwrap()).starts_with(&out));
    }
    assert!(out.join("intensity.png").is_file() && out.join("x_cut.csv").is_file());
    let bad = dir.path().join("bad");
    let b = bad.to_str().unwrap();
    refused(&["propagate", "--z", "-1mm", "--out", b], "--z");
    refused(&["propagate", "--accuracy", "2", "--out", b], "--accuracy");
    refused(&["propagate", "--samples", "1", "--out", b], "--samples");
    refused(&["propagate", "--window", "0um", "--out", b], "--window");
    assert!(!bad.join("propagate.json").exists());
}

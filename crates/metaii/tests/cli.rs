//! The command-line contract of DESIGN.md: JSON keys, exit codes, one-line errors, no partial files.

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
    assert_eq!(std::fs::read_dir(&out).unwrap().count(), files.len());
    assert_eq!(d["systems"].as_array().unwrap().len(), 2);
    // No temporary files are left behind.
    assert!(std::fs::read_dir(&out).unwrap().all(|e| !e.unwrap().file_name().to_string_lossy().ends_with(".tmp")));
    // An output path that is a file, not a directory, is bad input: exit 2, one line naming --out.
    let blocker = dir.path().join("file");
    std::fs::write(&blocker, "x").unwrap();
    refused(&["demo", "--out", blocker.to_str().unwrap()], "--out");
    refused(&["study", "propagation", "--out", blocker.to_str().unwrap()], "--out");
}

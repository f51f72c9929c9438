//! `metaii gds` from the command line: the layout checks, the strict refusal, and bad input (docs/fab.md).
//! The files are read back by gdstk and KLayout in the Python suite (crates/metaii-py/tests/test_gds.py).

use std::path::Path;
use std::process::Command;

fn metaii(args: &[&str], cwd: &Path) -> (Option<i32>, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_metaii")).args(args).current_dir(cwd).output().unwrap();
    (o.status.code(), String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

/// A small array of the paper's kind: 4 x 4 lenses of 46 um (f = 580 um) on a 40 x 40 panel.
fn small_system(dir: &Path) -> String {
    let mut text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/systems/paper-real.toml")).unwrap();
    for (key, value) in [("resolution", "[40, 40]"), ("pitch", "\"46um\""), ("focal_length", "\"580um\"")] {
        let line = text.lines().find(|l| l.trim_start().starts_with(&format!("{key} "))).unwrap().to_string();
        text = text.replace(&line, &format!("{key} = {value}"));
    }
    std::fs::write(dir.join("small.toml"), text).unwrap();
    "small.toml".into()
}

/// A library CSV of `metaii library` on the paper's cell, at the design wavelength, up to `period - gap`.
fn library(dir: &Path, gap: &str) -> String {
    let out = format!("lib{gap}");
    let (code, _, err) =
        metaii(&["library", "--widths", "24", "--wavelengths", "547nm", "--harmonics", "49", "--gap", gap, "--out", &out], dir);
    assert_eq!(code, Some(0), "{err}");
    format!("{out}/library.csv")
}

#[test]
fn the_check_passes_the_papers_gap_and_flags_a_pillar_set_too_wide_for_the_lattice() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let sys = small_system(d);
    for (gap, passes) in [("30nm", true), ("10nm", false)] {
        let lib = library(d, gap);
        let (code, out, err) = metaii(&["gds", "--system", &sys, "--library", &lib, "--out", "a.gds", "--json"], d);
        assert_eq!(code, Some(0), "{err}");
        let r: serde_json::Value = serde_json::from_str(&out).unwrap();
        let c = &r["checks"];
        assert_eq!(c["passed"], passes, "{gap}: {c}");
        assert_eq!(c["gap_violations_inside"].as_u64().unwrap() > 0, !passes, "{gap}: {c}");
        let widest = r["width_m"].as_array().unwrap().iter().map(|w| w.as_f64().unwrap()).fold(0.0, f64::max);
        let min_gap = c["min_gap_inside_m"].as_f64().unwrap();
        assert!(min_gap >= 416e-9 - widest - 1e-9, "{gap}: {min_gap} with the widest {widest}");
        let warned = r["warnings"].as_array().unwrap().iter().any(|w| w.as_str().unwrap().contains("closer than --min-gap"));
        assert_eq!(warned, !passes, "{}", r["warnings"]);
        // --strict refuses the failing layout and writes nothing.
        let _ = std::fs::remove_file(d.join("s.gds"));
        let (code, _, err) = metaii(&["gds", "--system", &sys, "--library", &lib, "--out", "s.gds", "--strict"], d);
        assert_eq!(code, Some(if passes { 0 } else { 2 }), "{err}");
        assert_eq!(d.join("s.gds").exists(), passes);
        if !passes {
            assert!(err.starts_with("metaii: --strict: layout:") && err.trim_end().lines().count() == 1, "{err}");
        }
    }
}

#[test]
fn bad_input_is_one_line_with_exit_2_and_no_file() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let sys = small_system(d);
    std::fs::write(d.join("file"), "in the way").unwrap();
    std::fs::write(d.join("bad.csv"), "not,a,library\n").unwrap();
    for (args, want) in [
        (vec!["--out", "a.txt"], "--out a.txt: expected a .gds file"),
        (vec!["--levels", "1", "--out", "a.gds"], "--levels: expected 2 to 254, got 1"),
        (vec!["--db-unit", "7nm", "--out", "a.gds"], "lattice: expected half the lattice on the database grid"),
        (vec!["--db-unit", "lots", "--out", "a.gds"], "--db-unit"),
        (vec!["--library", "bad.csv", "--out", "a.gds"], "bad.csv"),
        (vec!["--pillar", "circle", "--vertices", "2", "--out", "a.gds"], "--vertices: expected 3 to 8190 vertices"),
        (vec!["--min-gap", "-5nm", "--out", "a.gds"], "--min-gap: expected a length >= 0"),
        (vec!["--out", "file/a.gds"], "file/a.gds"),
    ] {
        let mut all = vec!["gds", "--system", &sys];
        all.extend(args.iter().copied());
        let (code, _, err) = metaii(&all, d);
        assert_eq!(code, Some(2), "{args:?}: {err}");
        assert!(err.contains(want) && err.trim_end().lines().count() == 1, "{args:?}: wanted `{want}`, got {err}");
    }
    let left: Vec<_> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".gds") || n.ends_with(".tmp"))
        .collect();
    assert!(left.is_empty(), "partial output: {left:?}");
}

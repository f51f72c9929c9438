//! Hostile inputs (issue 20): sizes from headers and files are not trusted. Each case must exit 2 with one line,
//! under a virtual-memory cap (`ulimit -v`, 1 GiB), before allocating what the header claims.

use std::path::Path;
use std::process::Command;

/// Run `metaii ARGS` under a 1 GiB address-space cap; returns (exit code, stderr).
fn capped(args: &[&str], cwd: &Path) -> (Option<i32>, String) {
    let exe = env!("CARGO_BIN_EXE_metaii");
    let quoted: Vec<String> = args.iter().map(|a| format!("'{}'", a.replace('\'', r"'\''"))).collect();
    let o = Command::new("bash")
        .arg("-c")
        .arg(format!("ulimit -v 1048576 && exec '{exe}' {}", quoted.join(" ")))
        .current_dir(cwd)
        .output()
        .unwrap();
    (o.status.code(), String::from_utf8_lossy(&o.stderr).into_owned())
}

fn refused(args: &[&str], cwd: &Path, want: &str) {
    let (code, err) = capped(args, cwd);
    assert_eq!(code, Some(2), "{args:?}: {err}");
    assert!(err.contains(want) && err.trim_end().lines().count() == 1, "{args:?}: wanted `{want}` in one line, got: {err}");
}

fn points_scene(dir: &Path, ply: &[u8]) {
    std::fs::write(dir.join("cloud.ply"), ply).unwrap();
    std::fs::write(dir.join("scene.toml"), "[points]\nfile = \"cloud.ply\"\nscale = 1e-3\n").unwrap();
}

#[test]
fn devices_and_oversized_files_are_refused_before_reading() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    refused(&["system", "--system", "/dev/zero", "--json"], d, "expected a regular file");
    refused(&["render", "--system", "paper-real", "--scene", "/dev/zero", "--out", "eia.png"], d, "expected a regular file");
    refused(&["sweep", "/dev/zero", "--out", "sw"], d, "expected a regular file");
    // A system file of 17 MiB (comments): more than a system file may be.
    let mut big = String::from("# padding\n");
    while big.len() < 17 << 20 {
        big.push_str("# ................................................................................\n");
    }
    std::fs::write(d.join("big.toml"), big).unwrap();
    refused(&["system", "--system", "big.toml"], d, "expected a file of at most 16777216 bytes");
    assert!(!d.join("eia.png").exists() && !d.join("sw").exists());
}

#[test]
fn ply_vertex_counts_beyond_the_file_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    for count in ["18446744073709551615", "4000000000"] {
        let mut ply = format!("ply\nformat binary_little_endian 1.0\nelement vertex {count}\nproperty float x\nproperty float y\nproperty float z\nend_header\n").into_bytes();
        ply.extend_from_slice(&[0u8; 24]);
        points_scene(d, &ply);
        refused(
            &["render", "--system", "paper-real", "--scene", "scene.toml", "--out", "eia.png"],
            d,
            "more than the file's 24 bytes of data hold",
        );
    }
    // ASCII too.
    points_scene(
        d,
        b"ply\nformat ascii 1.0\nelement vertex 1000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 -30\n",
    );
    refused(&["render", "--system", "paper-real", "--scene", "scene.toml", "--out", "eia.png"], d, "declaring 1000000 vertices");
}

#[test]
fn a_crlf_ascii_ply_is_read() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let mut ply = String::from(
        "ply\r\nformat ascii 1.0\r\nelement vertex 4\r\nproperty float x\r\nproperty float y\r\nproperty float z\r\nend_header\r\n",
    );
    for (x, y) in [(-0.2, -0.2), (0.2, -0.2), (-0.2, 0.2), (0.2, 0.2)] {
        ply.push_str(&format!("{x} {y} -36.25\r\n"));
    }
    points_scene(d, ply.as_bytes());
    let (code, err) = capped(&["render", "--system", "paper-real", "--scene", "scene.toml", "--out", "eia.png", "--json"], d);
    assert_eq!(code, Some(0), "{err}");
    assert!(d.join("eia.png").exists());
}

#[test]
fn an_npy_header_larger_than_its_file_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    // A valid NPY header declaring a 1e9 x 1e9 float64 array, followed by 8 bytes.
    let dict = "{'descr': '<f8', 'fortran_order': False, 'shape': (1000000000, 1000000000), }";
    let mut header = dict.to_string();
    while !(10 + header.len() + 1).is_multiple_of(64) {
        header.push(' ');
    }
    header.push('\n');
    let mut npy = b"\x93NUMPY\x01\x00".to_vec();
    npy.extend_from_slice(&(header.len() as u16).to_le_bytes());
    npy.extend_from_slice(header.as_bytes());
    npy.extend_from_slice(&[0u8; 8]);
    std::fs::write(d.join("psf.npy"), npy).unwrap();
    refused(
        &["view", "--scene", "paper-real", "--focus", "-36.25mm", "--psf", "psf.npy", "--psf-pitch", "1um", "--out", "r.png"],
        d,
        "its header declares 1000000000000000000 elements",
    );
    assert!(!d.join("r.png").exists());
}

/// The paper's real-mode system with its panel resolution replaced.
fn system_with_resolution(dir: &Path, res: &str) -> std::path::PathBuf {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/systems/paper-real.toml")).unwrap();
    let line = text.lines().find(|l| l.trim_start().starts_with("resolution")).unwrap().to_string();
    let p = dir.join("huge.toml");
    std::fs::write(&p, text.replace(&line, &format!("resolution = {res}"))).unwrap();
    p
}

#[test]
fn a_panel_too_large_for_memory_is_refused_with_its_estimate() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let sys = system_with_resolution(d, "[100000, 100000]");
    let s = sys.to_str().unwrap();
    refused(&["render", "--system", s, "--scene", "paper-real", "--out", "eia.png"], d, "render: needs about");
    refused(&["view", "--system", s, "--scene", "paper-real", "--focus", "-36.25mm", "--out", "r.png"], d, "view: needs about");
    // The limit is the caller's: a normal render refused under 1 MB, and a bad limit named.
    refused(
        &["render", "--system", "paper-real", "--scene", "paper-real", "--out", "eia.png", "--max-memory", "1MB"],
        d,
        "more than the limit of 0.00 GB",
    );
    refused(
        &["render", "--system", "paper-real", "--scene", "paper-real", "--out", "eia.png", "--max-memory", "lots"],
        d,
        "--max-memory: expected a size",
    );
    assert!(!d.join("eia.png").exists() && !d.join("r.png").exists());
}

#[test]
fn malformed_pairs_empty_lists_and_huge_arrays_are_refused_and_leave_no_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let three = system_with_resolution(d, "[400, 400, 1]");
    refused(&["system", "--system", three.to_str().unwrap()], d, "expected two values [x, y], got 3");
    refused(&["fig2", "--wavelengths", "", "--out", "f2"], d, "--wavelengths: expected comma-separated wavelengths");
    // 10000 x 10000 lenses: the y-z maps alone would not fit.
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/systems/paper-real.toml")).unwrap();
    let line = text.lines().find(|l| l.trim_start().starts_with("count")).unwrap().to_string();
    std::fs::write(d.join("many.toml"), text.replace(&line, "count = [10000, 10000]")).unwrap();
    refused(&["fig2", "--system", "many.toml", "--out", "f2"], d, "fig2 (the y-z maps of 100000000 lenses at 401 z samples): needs about");
    // A failure after the folder was made removes it again (a bad library file is found only while working).
    std::fs::write(d.join("bad.csv"), "not,a,library\n").unwrap();
    let (code, err) = capped(&["fig2", "--lens", "library", "--library", "bad.csv", "--out", "f2"], d);
    assert_eq!(code, Some(2), "{err}");
    assert!(!d.join("f2").exists(), "fig2 left an empty --out folder");
}

#[test]
fn a_render_sequence_with_a_bad_frame_writes_no_frame() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let seq = d.join("seq");
    std::fs::create_dir(&seq).unwrap();
    let scene = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/scenes/paper-real.toml")).unwrap();
    let glyphs = concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/scenes/paper-real");
    for f in ["three.png", "d.png"] {
        std::fs::create_dir_all(seq.join("paper-real")).unwrap();
        std::fs::copy(format!("{glyphs}/{f}"), seq.join("paper-real").join(f)).unwrap();
    }
    std::fs::write(seq.join("a.toml"), &scene).unwrap();
    std::fs::write(seq.join("b.toml"), &scene).unwrap();
    std::fs::write(seq.join("c.toml"), "bad = 1\n").unwrap();
    refused(&["render", "--system", "paper-real", "--scene", "seq", "--out", "frames"], d, "c.toml");
    assert!(!d.join("frames").exists(), "frames were written before the bad one was found");
}

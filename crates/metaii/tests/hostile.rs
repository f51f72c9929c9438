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
        // The run-time estimates divide by the threads: two, as on the machines the expected texts were set on.
        .env("RAYON_NUM_THREADS", "2")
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
    refused(&["fig2", "--field-angle", "70deg", "--out", "f2"], d, "--field-angle: expected an angle from 0 to 60 deg, got 70.0000 deg");
    refused(&["fig2", "--field-angle", "ten", "--out", "f2"], d, "--field-angle:");
    refused(&["fig2", "--field-angle", "-5deg", "--out", "f2"], d, "--field-angle: expected an angle from 0 to 60 deg, got -5.0000 deg");
    // 10000 x 10000 lenses over a 400 x 400 panel: all but a few have no pixel behind them.
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/systems/paper-real.toml")).unwrap();
    let line = text.lines().find(|l| l.trim_start().starts_with("count")).unwrap().to_string();
    std::fs::write(d.join("many.toml"), text.replace(&line, "count = [10000, 10000]")).unwrap();
    for cmd in [
        &["fig2", "--system", "many.toml", "--out", "f2"][..],
        &["view", "--system", "many.toml", "--scene", "paper-real", "--focus", "-36.25mm", "--out", "r.png"],
    ] {
        refused(cmd, d, "lens_array.count[0]: expected at most 6 lenses across the panel's 400 pixels");
    }
    refused(
        &["fig2", "--z-samples", "100000000", "--out", "f2"],
        d,
        "fig2 (the y-z maps of 16 lenses at 100000000 z samples): needs about",
    );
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

#[test]
fn image_bombs_and_far_flung_point_clouds_are_bounded_before_decoding() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    // A 10000 x 10000 white PNG is small on disk and 300 MB decoded; 64 layers of it would be 19 GB.
    optics_core::io::write_png_rgb8_bytes(&d.join("big.png"), 10000, 10000, vec![255; 10000 * 10000 * 3]).unwrap();
    assert!(std::fs::metadata(d.join("big.png")).unwrap().len() < 30_000_000, "the PNG compresses more than tenfold");
    let layers: String = (0..64).map(|i| format!("[[layer]]\nimage = \"big.png\"\nz = \"-{}mm\"\n\n", 30 + i)).collect();
    std::fs::write(d.join("bomb.toml"), layers).unwrap();
    // Refused at the first image past the limit (counted as they come in), whatever the machine's memory.
    let (code, err) = capped(&["render", "--system", "paper-real", "--scene", "bomb.toml", "--out", "eia.png", "--max-memory", "4GB"], d);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("bomb.toml: 64 layer images: needs about") && err.contains("more than the limit of 4.00 GB"), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    // Two points at +-1e30 (scale 1e-3): beyond every ray, refused, not a 3 GB layer.
    let far = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n1e30 1e30 -40\n-1e30 -1e30 -40\n";
    points_scene(d, far.as_bytes());
    refused(
        &["render", "--system", "paper-real", "--scene", "scene.toml", "--out", "eia.png"],
        d,
        "expected points within what the panel's rays reach",
    );
    // A cloud spanning +-1 m in 64 layers: clipped to what the panel sees, rendered in well under the cap.
    let mut wide =
        String::from("ply\nformat ascii 1.0\nelement vertex 4000\nproperty float x\nproperty float y\nproperty float z\nend_header\n");
    let mut x = 12345u64;
    let mut next = || {
        x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (x >> 11) as f64 / (1u64 << 53) as f64
    };
    for _ in 0..4000 {
        let (a, b, c) = (next(), next(), next());
        wide += &format!("{} {} {}\n", 2000.0 * a - 1000.0, 2000.0 * b - 1000.0, -30.0 - 970.0 * c);
    }
    points_scene(d, wide.as_bytes());
    std::fs::write(d.join("scene.toml"), "[points]\nfile = \"cloud.ply\"\nscale = 1e-3\nlayers = 64\n").unwrap();
    let (code, err) = capped(&["render", "--system", "paper-real", "--scene", "scene.toml", "--out", "eia.png"], d);
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("lie beyond what any ray from the panel reaches at their layer, and are dropped"), "{err}");
    assert!(d.join("eia.png").exists());
}

#[test]
fn counts_that_would_run_for_minutes_are_refused_with_their_estimate() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let cases: [(&[&str], &str); 4] = [
        (&["rcwa", "--width", "200nm", "--harmonics", "2001"], "rcwa (8 solves at 2001 orders): would take about"),
        (
            &["view", "--scene", "paper-real", "--focus", "-36.25mm", "--method", "reference", "--rays", "100000", "--out", "r.png"],
            "view --method reference (100000 rays per retinal sample",
        ),
        (&["bench", "render", "--frames", "1000000000"], "bench render (1000000000 frames): would take about"),
        (&["library", "--widths", "100000000", "--out", "lib"], "library (300000000 solves at 197 orders): would take about"),
    ];
    for (args, want) in cases {
        refused(args, d, want);
        let (_, err) = capped(args, d);
        assert!(err.contains("more than the limit of 60 s (--max-time sets it"), "{err}");
    }
    // The limit is the caller's: a short request refused under 1 s, and a bad limit named.
    refused(
        &["rcwa", "--width", "200nm", "--harmonics", "501", "--max-time", "1s"],
        d,
        "rcwa (8 solves at 501 orders): would take about 3 s",
    );
    refused(&["rcwa", "--width", "200nm", "--max-time", "soon"], d, "--max-time: expected a time > 0 such as 90s, 10min or 2h, or none");
    assert!(!d.join("r.png").exists() && !d.join("lib").exists());
}

#[test]
fn an_output_path_that_cannot_be_written_is_bad_input() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    std::fs::write(d.join("file"), "in the way").unwrap();
    // A regular file where a folder is needed (root ignores permissions, so this is how it is tested).
    refused(&["render", "--system", "paper-real", "--scene", "paper-real", "--out", "file/eia.png"], d, "file/eia.png");
    refused(&["view", "--scene", "paper-real", "--focus", "-36.25mm", "--out", "file/r.png"], d, "file/r.png");
    refused(&["fig2", "--out", "file/f2"], d, "--out file/f2: cannot create the directory");
    refused(&["library", "--widths", "4", "--harmonics", "9", "--out", "file/lib"], d, "--out file/lib: cannot create the directory");
    // A folder named like a built-in system does not hide it.
    std::fs::create_dir(d.join("paper-real")).unwrap();
    let (code, err) = capped(&["system", "--system", "paper-real", "--json"], d);
    assert_eq!(code, Some(0), "{err}");
}

#[test]
fn sigterm_during_a_large_write_leaves_no_partial_file() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    // A noise layer over the 4K panel's field: a 25 MB PNG that takes a while to encode and write.
    let mut x = 7u64;
    let noise: Vec<u8> = (0..700 * 700 * 3)
        .map(|_| {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            1 + (x >> 56) as u8 % 254
        })
        .collect();
    optics_core::io::write_png_rgb8_bytes(&d.join("noise.png"), 700, 700, noise).unwrap();
    std::fs::write(d.join("noise.toml"), "[[layer]]\nimage = \"noise.png\"\nz = \"-36.25mm\"\n").unwrap();
    let system = concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/systems/panel-4k.toml");
    let out = d.join("out");
    std::fs::create_dir(&out).unwrap();
    let temporaries =
        || std::fs::read_dir(&out).unwrap().filter(|e| e.as_ref().unwrap().file_name().to_string_lossy().ends_with(".tmp")).count();
    let mut caught = 0;
    for _ in 0..10 {
        let mut child = Command::new(env!("CARGO_BIN_EXE_metaii"))
            .args(["render", "--system", system, "--scene", "noise.toml", "--out", "out/eia.png"])
            .current_dir(d)
            .stderr(std::process::Stdio::null())
            .stdout(std::process::Stdio::null())
            .spawn()
            .unwrap();
        // Wait for the temporary to appear, then stop the writer.
        let t0 = std::time::Instant::now();
        while temporaries() == 0 && child.try_wait().unwrap().is_none() && t0.elapsed().as_secs() < 20 {
            std::thread::sleep(std::time::Duration::from_micros(200));
        }
        let writing = temporaries() > 0;
        if writing {
            Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap();
        }
        let status = child.wait().unwrap();
        if writing && status.code() == Some(143) {
            caught += 1;
            assert_eq!(temporaries(), 0, "SIGTERM left a temporary file");
            assert!(!out.join("eia.png").exists(), "a stopped write left a file");
        }
        let _ = std::fs::remove_file(out.join("eia.png"));
        if caught >= 2 {
            break;
        }
    }
    assert!(caught >= 1, "no run was stopped while writing (the write was too quick to catch)");
}

/// `design bifocal` refuses an unreachable focal length, a malformed pair and a library too small to hold a
/// rectangle in one line each, before any work, and leaves no `--out` folder.
#[test]
fn unreachable_bifocal_designs_are_refused_in_one_line() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    refused(
        &["design", "bifocal", "--focal-lengths", "4mm,6mm", "--out", "bf"],
        d,
        "--focal-lengths (x): expected a focal length longer than the 5.000 mm gap",
    );
    refused(&["design", "bifocal", "--focal-lengths", "6mm", "--out", "bf"], d, "--focal-lengths: expected two lengths FX,FY, got 1");
    refused(
        &["design", "bifocal", "--focal-lengths", "6mm,0.2mm", "--out", "bf"],
        d,
        "--focal-lengths (y): expected a focal length longer than the 5.000 mm gap",
    );
    refused(&["design", "bifocal", "--widths", "1", "--out", "bf"], d, "--widths: expected a library of 2 to 64 widths per axis, got 1");
    assert!(!d.join("bf").exists());
}

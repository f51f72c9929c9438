//! An installed `metaii` carries its data: installed into a temporary root and run from an empty directory far
//! from the source tree, `metaii demo` writes its figures.

use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").canonicalize().unwrap()
}

/// `cargo install` into `root`, reusing this build's release artefacts; a test build of another profile copies
/// the binary instead (a release build from nothing would take minutes).
fn install(root: &Path) -> PathBuf {
    let built = PathBuf::from(env!("CARGO_BIN_EXE_metaii"));
    let profile_dir = built.parent().unwrap();
    let bin = root.join("bin").join("metaii");
    if profile_dir.file_name().is_some_and(|n| n == "release") {
        let target = profile_dir.parent().unwrap();
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let out = Command::new(cargo)
            .args(["install", "--quiet", "--offline", "--locked", "--path"])
            .arg(repo().join("crates/metaii"))
            .arg("--root")
            .arg(root)
            .arg("--target-dir")
            .arg(target)
            .env_remove("CARGO_TARGET_DIR")
            .output()
            .unwrap();
        assert!(out.status.success(), "cargo install failed: {}", String::from_utf8_lossy(&out.stderr));
    } else {
        std::fs::create_dir_all(bin.parent().unwrap()).unwrap();
        std::fs::copy(&built, &bin).unwrap();
    }
    assert!(bin.is_file(), "{} not installed", bin.display());
    bin
}

#[test]
fn an_installed_binary_runs_the_demo_from_an_empty_directory() {
    let root = tempfile::tempdir().unwrap();
    let bin = install(root.path());
    // The binary holds no path into the source tree's data folder.
    let bytes = std::fs::read(&bin).unwrap();
    let data = format!("{}/data", repo().display());
    assert!(!bytes.windows(data.len()).any(|w| w == data.as_bytes()), "the binary refers to {data}");
    let cwd = tempfile::tempdir().unwrap();
    let out = Command::new(&bin).args(["demo", "--out", "D", "--json"]).current_dir(cwd.path()).env_clear().output().unwrap();
    assert!(out.status.success(), "demo failed: {}", String::from_utf8_lossy(&out.stderr));
    let d = cwd.path().join("D");
    for f in [
        "summary.md",
        "system-paper-real.json",
        "cdp-vs-gap.png",
        "resolution-map.png",
        "fig2/fig2f_focal_plane.png",
        "focus-cue-real/contact-sheet.png",
        "focus-cue-ar/contact-sheet.png",
        "fig2-library/fig2h_mtf.png",
        "eia-paper-real.png",
        "resolution/rings.png",
        "library/library.csv",
    ] {
        let p = d.join(f);
        assert!(p.metadata().is_ok_and(|m| m.len() > 0), "demo did not write {}", p.display());
    }
}

#[test]
fn no_library_or_binary_source_finds_data_through_the_source_tree() {
    let mut offenders = Vec::new();
    for krate in std::fs::read_dir(repo().join("crates")).unwrap() {
        let src = krate.unwrap().path().join("src");
        let mut stack = vec![src];
        while let Some(dir) = stack.pop() {
            let Ok(entries) = std::fs::read_dir(&dir) else { continue };
            for e in entries {
                let p = e.unwrap().path();
                if p.is_dir() {
                    stack.push(p);
                } else if p.extension().is_some_and(|x| x == "rs") {
                    let text = std::fs::read_to_string(&p).unwrap();
                    // Doc examples and test modules may point at the repository's files; code may not.
                    let code = text
                        .lines()
                        .take_while(|l| !l.contains("#[cfg(test)]"))
                        .filter(|l| !l.trim_start().starts_with("//"))
                        .any(|l| l.contains("CARGO_MANIFEST_DIR"));
                    if code {
                        offenders.push(p.display().to_string());
                    }
                }
            }
        }
    }
    assert!(offenders.is_empty(), "CARGO_MANIFEST_DIR in library or binary code: {offenders:?}");
}

//! The fuzz targets' bodies (docs/hardening.md): one function per parser, taking arbitrary bytes. The cargo-fuzz
//! targets in `fuzz/` call these, and `tests/fuzz_corpora.rs` runs every committed corpus file through them in
//! the ordinary test suite, so a crash the fuzzer found stays a regression test.
//!
//! Each returns nothing: a parser may refuse the input with an error, but must not panic, abort, hang or
//! allocate beyond the limit it is given; what it accepts must satisfy the invariants asserted here.

use ii_render::system::System;
use optics_core::units::{self, Dimension};
use std::path::Path;

/// The memory limit the fuzz targets give the parsers that take one: 256 MiB, so that libFuzzer's 2 GB RSS
/// limit catches any allocation the limit does not bound.
pub const FUZZ_MEMORY: u64 = 256 << 20;

fn paper_system() -> System {
    System::from_toml(include_str!("../../../data/systems/paper-real.toml"), Path::new("paper-real.toml")).expect("the paper's system")
}

/// Quantities with units (`36.25mm`, `2deg`): what parses is finite, and what [`units::format`] writes parses.
pub fn units(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    for dim in [Dimension::Length, Dimension::Angle, Dimension::Time] {
        if let Ok(v) = units::parse(text, dim) {
            assert!(v.is_finite(), "{text:?} parsed to {v}");
            let shown = units::format(v, dim);
            assert!(units::parse(&shown, dim).is_ok(), "{text:?} -> {v} formats as {shown:?}, which does not parse");
        }
    }
}

/// A system file: what parses gives finite first-order quantities without panicking.
pub fn system_toml(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(sys) = System::from_toml(text, Path::new("fuzz.toml")) {
        let _ = sys.central_depth_plane();
        let _ = sys.field_of_view();
        let _ = sys.angular_resolution();
        assert!(sys.pixels_per_lens().is_finite() && sys.pixels_per_lens() > 0.0);
        let _ = sys.lut_bytes(8);
    }
}

/// A layered scene file against the paper's system. Every layer image is the paper's glyph "3"; `[rgbd]` and
/// `[points]` files are looked for under a folder that does not exist.
pub fn scene_toml(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let sys = paper_system();
    let image = |_: &Path| -> ii_render::Result<Vec<u8>> { Ok(include_bytes!("../../../data/scenes/paper-real/three.png").to_vec()) };
    if let Ok(scene) = ii_render::scene::Scene::from_toml(text, Path::new("/nonexistent-fuzz/scene.toml"), &sys, &image, FUZZ_MEMORY) {
        assert!(!scene.layers.is_empty() && scene.layers.len() <= ii_render::scene::MAX_LAYERS);
        assert!(scene.layers.windows(2).all(|w| w[0].z >= w[1].z), "layers not sorted nearest-eye first");
    }
}

/// A PLY point cloud (ASCII or binary), then its resampling into 8 layers for the paper's system.
pub fn ply(data: &[u8]) {
    let Ok(points) = ii_render::ply::parse_ply(data, 1e-3, "fuzz.ply", FUZZ_MEMORY) else { return };
    assert!(points.iter().all(|p| p.p.iter().all(|v| v.is_finite())));
    if let Ok(r) = ii_render::ply::points_to_layers(&points, 8, 1, &paper_system(), "fuzz.ply", FUZZ_MEMORY) {
        assert!(r.layers.len() == 8 && r.hole_fraction.is_finite());
    }
}

/// A pillar library CSV, then the 8-level pillar set chosen from it.
pub fn library_csv(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(curves) = metalens_sim::library::import_csv(text, "fuzz.csv")
        && let Ok((set, choices)) = metalens_sim::library::pillar_set(
            &curves,
            547e-9,
            8,
            metalens_sim::library::Eligible::power(0.0),
            metalens_sim::library::Rule::NearestPhase,
        )
    {
        assert_eq!(choices.len(), 8);
        let _ = set;
    }
}

/// An `.npy` array of f64: what decodes has as many elements as its shape says.
pub fn npy(data: &[u8]) {
    if let Ok(a) = optics_core::io::decode_npy_f64(data, Path::new("fuzz.npy")) {
        assert_eq!(a.len(), a.shape().iter().product::<usize>());
    }
}

/// A 16-bit grey PNG depth map, as an `[rgbd]` scene reads it (`z = offset + count x scale`).
pub fn png16_depth(data: &[u8]) {
    if let Ok(img) = optics_core::io::decode_png(data, Path::new("fuzz.png")) {
        let (h, w, ch) = img.data.dim();
        assert!(img.bits == 8 || img.bits == 16);
        assert_eq!(img.data.len(), h * w * ch);
        if let Ok((dh, dw, depth)) = ii_render::scene::png16_depth(&img, -1e-5, -3e-2, Path::new("fuzz.png")) {
            assert!((dh, dw) == (h, w) && depth.iter().all(|z| z.is_finite() && *z != 0.0));
        }
    }
}

/// A fuzz target's body.
pub type Target = fn(&[u8]);

/// The targets by name, as `fuzz/fuzz_targets/NAME.rs` and `fuzz/corpus/NAME/` call them.
pub const TARGETS: &[(&str, Target)] = &[
    ("units", units),
    ("system_toml", system_toml),
    ("scene_toml", scene_toml),
    ("ply", ply),
    ("library_csv", library_csv),
    ("npy", npy),
    ("png16_depth", png16_depth),
];

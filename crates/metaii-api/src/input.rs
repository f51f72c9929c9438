//! What the caller gives: systems (files or built-in names), scenes, quantities.

use crate::error::{Result, bad_input};
use ii_render::scene::Scene;
use ii_render::system::System;
use optics_core::units::{Dimension, parse};
use std::path::Path;

/// The systems compiled into the program, by name (also in `data/systems/`).
pub const BUILTIN: &[(&str, &str)] = &[
    ("paper-real", include_str!("../../../data/systems/paper-real.toml")),
    ("paper-ar", include_str!("../../../data/systems/paper-ar.toml")),
];

/// The scene files compiled into the program, by their path under `data/scenes/`.
const SCENE_FILES: &[(&str, &[u8])] = &[
    ("paper-real.toml", include_bytes!("../../../data/scenes/paper-real.toml")),
    ("paper-ar.toml", include_bytes!("../../../data/scenes/paper-ar.toml")),
    ("paper-real/three.png", include_bytes!("../../../data/scenes/paper-real/three.png")),
    ("paper-real/d.png", include_bytes!("../../../data/scenes/paper-real/d.png")),
    ("bench8.toml", include_bytes!("../../../data/scenes/bench8.toml")),
    ("bench8/layer0.png", include_bytes!("../../../data/scenes/bench8/layer0.png")),
    ("bench8/layer1.png", include_bytes!("../../../data/scenes/bench8/layer1.png")),
    ("bench8/layer2.png", include_bytes!("../../../data/scenes/bench8/layer2.png")),
    ("bench8/layer3.png", include_bytes!("../../../data/scenes/bench8/layer3.png")),
    ("bench8/layer4.png", include_bytes!("../../../data/scenes/bench8/layer4.png")),
    ("bench8/layer5.png", include_bytes!("../../../data/scenes/bench8/layer5.png")),
    ("bench8/layer6.png", include_bytes!("../../../data/scenes/bench8/layer6.png")),
    ("bench8/layer7.png", include_bytes!("../../../data/scenes/bench8/layer7.png")),
];

/// The folder the built-in scenes are named under (in messages and layer sources).
const SCENE_ROOT: &str = "data/scenes";

/// The names of the built-in scenes (`data/scenes/NAME.toml`, compiled into the program).
pub const BUILTIN_SCENES: &[&str] = &["paper-real", "paper-ar", "bench8"];

/// A built-in scene by name (`paper-real`, `paper-ar`, `bench8`), read from the data compiled into the program,
/// so it is found from any directory.
pub fn builtin_scene(name: &str, sys: &System) -> Result<Scene> {
    let file = |rel: &str| SCENE_FILES.iter().find(|(p, _)| *p == rel).map(|(_, b)| *b);
    let text = file(&format!("{name}.toml"))
        .filter(|_| BUILTIN_SCENES.contains(&name))
        .ok_or_else(|| bad_input(format!("--scene: `{name}` is not a built-in scene (built-in: {})", BUILTIN_SCENES.join(", "))))?;
    let text = std::str::from_utf8(text).map_err(crate::failed)?;
    let path = Path::new(SCENE_ROOT).join(format!("{name}.toml"));
    let image = |p: &Path| -> ii_render::Result<Vec<u8>> {
        let rel = p.strip_prefix(SCENE_ROOT).ok().and_then(|r| r.to_str()).unwrap_or_default().replace('\\', "/");
        file(&rel).map(<[u8]>::to_vec).ok_or_else(|| ii_render::Error::Io {
            path: p.into(),
            source: std::io::Error::new(std::io::ErrorKind::NotFound, "not among the built-in scene files"),
        })
    };
    // Compiled in and small: no memory limit is needed.
    Scene::from_toml(text, &path, sys, &image, u64::MAX).map_err(bad_input)
}

/// A scene from `--scene`: an existing file (read within `max_bytes` of memory), else a built-in name. Returns
/// the scene and its source (`built-in:NAME` or the path).
pub fn load_scene(arg: &Path, sys: &System, max_bytes: u64) -> Result<(Scene, String)> {
    let name = arg.to_str().unwrap_or_default();
    if arg.is_file() || !BUILTIN_SCENES.contains(&name) {
        return Ok((Scene::from_file(arg, sys, max_bytes).map_err(bad_input)?, arg.display().to_string()));
    }
    Ok((builtin_scene(name, sys)?, format!("built-in:{name}")))
}

/// A system from `--system`: an existing file, else a built-in name; `None` gives `default`. Returns the system
/// and its source (`built-in:NAME` or the path).
pub fn load_system(arg: Option<&str>, default: &str) -> Result<(System, String)> {
    let name = arg.unwrap_or(default);
    let path = Path::new(name);
    // Only a name the user gave can be a file: the default is always the built-in system.
    if arg.is_some_and(|a| path.is_file() || a.contains('/') || a.ends_with(".toml")) {
        let sys = System::from_file(path).map_err(bad_input)?;
        return Ok((sys, path.display().to_string()));
    }
    match BUILTIN.iter().find(|(n, _)| *n == name) {
        Some((n, text)) => {
            let sys = System::from_toml(text, Path::new(&format!("data/systems/{n}.toml"))).map_err(bad_input)?;
            Ok((sys, format!("built-in:{n}")))
        }
        None => Err(bad_input(format!(
            "--system: `{name}` is neither a file nor a built-in system (built-in: {})",
            BUILTIN.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ")
        ))),
    }
}

/// Parse a quantity given as text (`5.6mm`, `0.3rad`), naming the flag or field in the error.
pub fn quantity(flag: &str, text: &str, dim: Dimension) -> Result<f64> {
    parse(text, dim).map_err(|e| bad_input(format!("{flag}: {e}")))
}

/// The system's metalens with the given phase model, on the system's lattice ([`LensDesign::of`]).
///
/// [`LensDesign::of`]: metalens_sim::design::LensDesign::of
pub fn lens_of(sys: &System, model: metalens_sim::design::PhaseModel) -> metalens_sim::design::LensDesign {
    metalens_sim::design::LensDesign::of(sys, model)
}

/// The repository's data folder, for tests that read files from disk.
#[cfg(test)]
pub(crate) mod test_data {
    use std::path::{Path, PathBuf};

    /// A path under the repository's `data/`.
    pub fn data_path(relative: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data").join(relative)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn built_in_scenes_equal_their_files_and_unknown_names_are_refused() {
        let (sys, _) = load_system(None, "paper-real").unwrap();
        for name in BUILTIN_SCENES {
            let embedded = builtin_scene(name, &sys).unwrap();
            let file = Scene::from_file(&test_data::data_path(&format!("scenes/{name}.toml")), &sys, u64::MAX).unwrap();
            assert_eq!(embedded.layers.len(), file.layers.len(), "{name}");
            for (a, b) in embedded.layers.iter().zip(&file.layers) {
                assert_eq!((a.z, a.pitch, a.width, a.height), (b.z, b.pitch, b.width, b.height), "{name}");
                assert!(a.rgb == b.rgb, "{name}: the embedded image differs from the file");
                assert!(a.source.starts_with("data/scenes/"), "{}", a.source);
            }
        }
        let e = builtin_scene("nope", &sys).unwrap_err();
        assert!(e.is_input() && e.to_string().contains("built-in: paper-real, paper-ar, bench8"), "{e}");
        // A name that is a built-in scene loads from memory; a path loads the file.
        assert_eq!(load_scene(Path::new("bench8"), &sys, u64::MAX).unwrap().1, "built-in:bench8");
        let e = load_scene(Path::new("no/such.toml"), &sys, u64::MAX).unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("no/such.toml"), "{e}");
    }
}

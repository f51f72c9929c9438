//! What the caller gives: systems (files or built-in names), scenes, quantities.

use crate::error::{Result, bad_input};
use ii_render::scene::Scene;
use ii_render::system::System;
use optics_core::units::{Dimension, parse};
use std::path::{Path, PathBuf};

/// The systems compiled into the program, by name (also in `data/systems/`).
pub const BUILTIN: &[(&str, &str)] = &[
    ("paper-real", include_str!("../../../data/systems/paper-real.toml")),
    ("paper-ar", include_str!("../../../data/systems/paper-ar.toml")),
];

/// A file under the repository's `data/` folder.
// TODO(data): replaced by embedded scenes so an installed binary finds them (issue 14).
pub fn data_path(relative: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data").join(relative)
}

/// A built-in scene by name (`paper-real`, `paper-ar`, `bench8`, as in `data/scenes/`).
pub fn builtin_scene(name: &str, sys: &System) -> Result<Scene> {
    Scene::from_file(&data_path(&format!("scenes/{name}.toml")), sys).map_err(bad_input)
}

/// A system from `--system`: an existing file, else a built-in name; `None` gives `default`. Returns the system
/// and its source (`built-in:NAME` or the path).
pub fn load_system(arg: Option<&str>, default: &str) -> Result<(System, String)> {
    let name = arg.unwrap_or(default);
    let path = Path::new(name);
    // Only a name the user gave can be a file: the default is always the built-in system.
    if arg.is_some_and(|a| path.exists() || a.contains('/') || a.ends_with(".toml")) {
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

//! Reading what the user gives and printing: the library's input helpers, errors as `anyhow`.

pub use metaii_api::output::out_dir;

/// An `--out` folder made before the work, so that an unusable one fails at once, and removed again if the
/// command fails before writing into it (a folder that existed, or that holds files, is left as it is).
pub struct OutDir {
    dir: std::path::PathBuf,
    created: bool,
    keep: std::cell::Cell<bool>,
}

impl OutDir {
    /// Create `dir` (and its parents) if needed.
    pub fn create(dir: &std::path::Path) -> anyhow::Result<OutDir> {
        let created = !dir.exists();
        out_dir(dir)?;
        Ok(OutDir { dir: dir.to_path_buf(), created, keep: std::cell::Cell::new(false) })
    }
    /// The folder.
    pub fn path(&self) -> &std::path::Path {
        &self.dir
    }
    /// The command succeeded: keep the folder.
    pub fn keep(&self) {
        self.keep.set(true);
    }
}

impl Drop for OutDir {
    fn drop(&mut self) {
        if self.created && !self.keep.get() {
            // Removes nothing but an empty folder.
            let _ = std::fs::remove_dir(&self.dir);
        }
    }
}
use serde::Serialize;

/// Parse a flag's quantity, naming the flag in the error.
pub fn quantity(flag: &str, text: &str, dim: optics_core::units::Dimension) -> anyhow::Result<f64> {
    Ok(metaii_api::input::quantity(flag, text, dim)?)
}

/// Print one JSON object on stdout (keys sorted, as `serde_json::Value` orders them).
pub fn print_json(value: &impl Serialize) -> anyhow::Result<()> {
    println!("{}", serde_json::to_string_pretty(&metaii_api::output::to_value(value)?)?);
    Ok(())
}

/// Finish a command: the JSON object on stdout with `--json`, else the warnings on stderr and `text` on
/// stdout.
pub fn finish(json: bool, v: &impl Serialize, warnings: &[String], text: impl FnOnce() -> String) -> anyhow::Result<()> {
    if json {
        return print_json(v);
    }
    for w in warnings {
        eprintln!("metaii: warning: {w}");
    }
    println!("{}", text());
    Ok(())
}

//! Writing a report's files: every file is written to a temporary name and renamed, so a failed run leaves no
//! partial file.

use crate::error::{Result, bad_input};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Create an output directory (and its parents).
pub fn out_dir(dir: &Path) -> Result<PathBuf> {
    std::fs::create_dir_all(dir).map_err(|e| bad_input(format!("--out {}: cannot create the directory: {e}", dir.display())))?;
    Ok(dir.to_path_buf())
}

/// Create the folder an output file goes into (and its parents).
pub fn out_parent(file: &Path) -> Result<()> {
    if let Some(dir) = file.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| bad_input(format!("--out {}: cannot create its folder: {e}", file.display())))?;
    }
    Ok(())
}

/// A report as the JSON value a CLI prints (keys sorted, non-finite numbers as `null`).
pub fn to_value(report: &impl Serialize) -> Result<serde_json::Value> {
    Ok(serde_json::to_value(report)?)
}

/// Write a serialisable value as pretty JSON, atomically.
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(&to_value(value)?)? + "\n";
    optics_core::io::write_bytes(path, text.as_bytes())?;
    Ok(())
}

/// Write a CSV table (one header line, values in `%.9e`), atomically.
pub fn write_csv(path: &Path, header: &str, rows: impl Iterator<Item = Vec<f64>>) -> Result<PathBuf> {
    let mut text = String::from(header);
    text.push('\n');
    for r in rows {
        text += &r.iter().map(|v| format!("{v:.9e}")).collect::<Vec<_>>().join(",");
        text.push('\n');
    }
    optics_core::io::write_bytes(path, text.as_bytes())?;
    Ok(path.to_path_buf())
}

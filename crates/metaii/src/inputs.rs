//! Reading what the user gives and printing: the library's input helpers, errors as `anyhow`.

pub use metaii_api::output::out_dir;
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

//! Memory estimates before allocating: a request whose buffers would not fit is refused up front, with the
//! estimate in the message, instead of aborting on a failed allocation.

use crate::error::{Result, bad_input};
use std::sync::OnceLock;

/// The default limit: half the machine's memory (`MemTotal` in /proc/meminfo), or 8 GiB where that is unknown.
pub fn machine_limit() -> u64 {
    static LIMIT: OnceLock<u64> = OnceLock::new();
    *LIMIT.get_or_init(|| {
        std::fs::read_to_string("/proc/meminfo")
            .ok()
            .and_then(|t| t.lines().find(|l| l.starts_with("MemTotal:")).and_then(|l| l.split_whitespace().nth(1)?.parse::<u64>().ok()))
            .map_or(8 << 30, |kib| kib * 1024 / 2)
    })
}

/// Refuse `what` if its estimated `bytes` exceed `limit` ([`optics_core::memory::check`], as bad input).
pub fn check(what: &str, bytes: u64, limit: u64) -> Result<()> {
    optics_core::memory::check(what, bytes, limit).map_err(bad_input)
}

/// Parse a memory size: bytes, or a number with `KB`, `MB`, `GB`, `TB` (powers of 1000) or `KiB`, `MiB`,
/// `GiB`, `TiB` (powers of 1024).
pub fn parse_bytes(flag: &str, text: &str) -> Result<u64> {
    let t = text.trim();
    let split = t.find(|c: char| c.is_ascii_alphabetic()).unwrap_or(t.len());
    let (num, unit) = (t[..split].trim(), &t[split..]);
    let scale: f64 = match unit {
        "" | "B" => 1.0,
        "KB" | "kB" => 1e3,
        "MB" => 1e6,
        "GB" => 1e9,
        "TB" => 1e12,
        "KiB" => 1024.0,
        "MiB" => 1024f64.powi(2),
        "GiB" => 1024f64.powi(3),
        "TiB" => 1024f64.powi(4),
        _ => return Err(bad_input(format!("{flag}: expected a size such as 4GB or 512MiB, got `{text}`"))),
    };
    match num.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v * scale < 1.8e19 => Ok((v * scale) as u64),
        _ => Err(bad_input(format!("{flag}: expected a size > 0 such as 4GB or 512MiB, got `{text}`"))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_with_decimal_and_binary_units_and_checks_name_the_estimate() {
        assert_eq!(parse_bytes("--max-memory", "4GB").unwrap(), 4_000_000_000);
        assert_eq!(parse_bytes("--max-memory", "512MiB").unwrap(), 512 << 20);
        assert_eq!(parse_bytes("--max-memory", "1000").unwrap(), 1000);
        assert!(parse_bytes("--max-memory", "lots").unwrap_err().to_string().starts_with("--max-memory: expected a size"));
        assert!(parse_bytes("--max-memory", "-1GB").is_err());
        let e = check("render", 30_000_000_000, 4_000_000_000).unwrap_err().to_string();
        assert!(e.starts_with("render: needs about 30.00 GB of memory, more than the limit of 4.00 GB"), "{e}");
        assert!(check("render", 1, 2).is_ok());
        assert!(machine_limit() > 1 << 20);
    }
}

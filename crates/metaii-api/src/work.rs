//! Run-time estimates before computing: a request whose estimate is longer than the caller's limit
//! ([`crate::Context::max_time`], `--max-time`) is refused up front with the estimate, instead of running for
//! minutes or days after a mistyped count.
//!
//! The estimates are operation counts times per-operation costs measured on one thread of an AMD EPYC
//! (docs/hardening.md gives the commands), divided by the threads the work is spread over. They are meant to
//! be right within a factor of two or three, not to predict: only requests far beyond the limit are refused.

use crate::error::{Result, bad_input};
use optics_core::fft::Parallelism;

/// The default limit: 60 s. metaii's commands answer in seconds; longer work is a sweep of short calls, or a
/// call given a longer `--max-time`.
pub const DEFAULT_MAX_TIME: f64 = 60.0;

/// One RCWA solve at `orders` retained orders on one thread, seconds: `6e-9 N^3` (`metaii rcwa --harmonics
/// 1001`, eight solves on two threads, took 25 s; 0.06 s a solve at 197 orders).
pub fn rcwa_solve_s(orders: usize) -> f64 {
    6e-9 * (orders as f64).powi(3)
}

/// `solves` independent RCWA solves at `orders` on `par`: the time and the memory of the solves that run at
/// once, refused beyond the context's limits.
pub fn check_rcwa(what: &str, solves: usize, orders: usize, ctx: &crate::Context) -> Result<()> {
    let at_once = threads(ctx.parallelism).min(solves.max(1) as f64);
    check(&format!("{what} ({solves} solves at {orders} orders)"), solves as f64 * rcwa_solve_s(orders) / at_once, ctx.max_time)?;
    let bytes = metalens_sim::rcwa::solve_bytes(orders).saturating_mul(at_once as u64);
    crate::memory::check(&format!("{what} ({} solves at once at {orders} orders)", at_once), bytes, ctx.max_memory)
}

/// The reference (ray-sampled) retinal image, seconds per retinal sample and pupil ray on one thread
/// (`metaii view --method reference` on the paper's scene, 512 x 512 samples: 1.3 s at 100 rays, 4.8 s at 400,
/// on two threads).
pub const REFERENCE_RAY_S: f64 = 9e-8;

/// One frame of the look-up-table render, seconds per panel pixel and layer on one thread (0.75 ms for the
/// portable kernel at 400 x 400 x 8).
pub const RENDER_PIXEL_LAYER_S: f64 = 6e-10;

/// The threads `par` spreads work over.
pub fn threads(par: Parallelism) -> f64 {
    match par {
        Parallelism::Sequential => 1.0,
        _ => rayon::current_num_threads().max(1) as f64,
    }
}

/// Refuse `what` if its estimated `seconds` exceed `limit`.
pub fn check(what: &str, seconds: f64, limit: f64) -> Result<()> {
    if seconds > limit {
        return Err(bad_input(format!(
            "{what}: would take about {} by its estimate, more than the limit of {} (--max-time sets it; {} by default)",
            duration(seconds),
            duration(limit),
            duration(DEFAULT_MAX_TIME)
        )));
    }
    Ok(())
}

/// A duration as people read it: `45 s`, `12 min`, `3.2 h`, `41 days`.
pub fn duration(s: f64) -> String {
    match s {
        s if !s.is_finite() => "no limit".into(),
        s if s < 120.0 => format!("{s:.0} s"),
        s if s < 7200.0 => format!("{:.0} min", s / 60.0),
        s if s < 172_800.0 => format!("{:.1} h", s / 3600.0),
        s => format!("{:.0} days", s / 86_400.0),
    }
}

/// Parse `--max-time`: a time with its unit (`90s`, `10min`, `2h`), or `none` for no limit.
pub fn parse_limit(flag: &str, text: &str) -> Result<f64> {
    let t = text.trim();
    if t.eq_ignore_ascii_case("none") {
        return Ok(f64::INFINITY);
    }
    match optics_core::units::parse(t, optics_core::units::Dimension::Time).ok() {
        Some(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(bad_input(format!("{flag}: expected a time > 0 such as 90s, 10min or 2h, or none, got `{text}`"))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits_parse_and_estimates_beyond_them_are_refused_with_both() {
        assert_eq!(parse_limit("--max-time", "90s").unwrap(), 90.0);
        assert_eq!(parse_limit("--max-time", "10min").unwrap(), 600.0);
        assert_eq!(parse_limit("--max-time", "2h").unwrap(), 7200.0);
        assert_eq!(parse_limit("--max-time", "none").unwrap(), f64::INFINITY);
        for bad in ["", "soon", "-5s", "0", "3 parsecs"] {
            assert!(parse_limit("--max-time", bad).unwrap_err().to_string().starts_with("--max-time: expected a time"), "{bad}");
        }
        let e = check("library", 3.5e7, 60.0).unwrap_err().to_string();
        assert_eq!(
            e,
            "library: would take about 405 days by its estimate, more than the limit of 60 s (--max-time sets it; 60 s by default)"
        );
        assert!(check("library", 59.0, 60.0).is_ok() && check("x", 1e30, f64::INFINITY).is_ok());
        // The calibration run: 8 solves at 1001 orders on 2 threads took 25.2 s.
        assert!((8.0 * rcwa_solve_s(1001) / 2.0 / 25.2 - 1.0).abs() < 0.1);
    }
}

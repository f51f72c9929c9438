//! Progress bars on stderr for the library's long stages.

use indicatif::{ProgressBar, ProgressStyle};
use std::sync::Mutex;

/// An indicatif bar per stage; hidden when `enabled` is false (with `--json`).
pub struct Bar {
    enabled: bool,
    bar: Mutex<Option<ProgressBar>>,
}

impl Bar {
    /// Bars drawn on stderr when `enabled`.
    pub fn new(enabled: bool) -> Self {
        Bar { enabled, bar: Mutex::new(None) }
    }
}

impl metaii_api::Progress for Bar {
    fn begin(&self, label: &str, total: u64) {
        if !self.enabled || total <= 1 {
            return;
        }
        let b = ProgressBar::new(total);
        let style = format!("{label} {{bar:30}} {{pos}}/{{len}} {{elapsed}} (ETA {{eta}})");
        b.set_style(ProgressStyle::with_template(&style).unwrap_or_else(|_| ProgressStyle::default_bar()));
        if let Ok(mut g) = self.bar.lock() {
            *g = Some(b);
        }
    }
    fn advance(&self, n: u64) {
        if let Ok(g) = self.bar.lock()
            && let Some(b) = g.as_ref()
        {
            b.inc(n);
        }
    }
    fn end(&self) {
        if let Ok(mut g) = self.bar.lock()
            && let Some(b) = g.take()
        {
            b.finish_and_clear();
        }
    }
}

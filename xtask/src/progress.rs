//! Progress bars on stderr for the studies' stages (hidden when stderr is not a terminal).

use indicatif::{ProgressBar, ProgressStyle};
use std::sync::Mutex;

/// One bar per stage of a [`nac_reproduce::Progress`] report.
#[derive(Default)]
pub struct Bars(Mutex<Option<ProgressBar>>);

impl Bars {
    fn with(&self, f: impl FnOnce(&mut Option<ProgressBar>)) {
        // a worker that panicked while ticking leaves the bar usable
        f(&mut self.0.lock().unwrap_or_else(|e| e.into_inner()));
    }
}

impl nac_reproduce::Progress for Bars {
    fn stage(&self, total: usize, what: &str) {
        self.with(|bar| {
            if let Some(b) = bar.take() {
                b.finish_and_clear();
            }
            let b = ProgressBar::new(total as u64);
            if let Ok(style) = ProgressStyle::with_template("{msg:>14} [{bar:40}] {pos}/{len} ({elapsed})") {
                b.set_style(style.progress_chars("=> "));
            }
            b.set_message(what.to_string());
            *bar = Some(b);
        });
    }

    fn tick(&self) {
        self.with(|bar| {
            if let Some(b) = bar {
                b.inc(1);
            }
        });
    }

    fn finish(&self) {
        self.with(|bar| {
            if let Some(b) = bar.take() {
                b.finish_and_clear();
            }
        });
    }
}

//! A progress line on stderr, redrawn in place: percent, what is done (the caller's words) and the
//! time left.

use std::io::Write;
use std::time::{Duration, Instant};

/// Redraws at most this often, so a fast run does not spend its time on the terminal.
const REDRAW_EVERY: Duration = Duration::from_millis(100);

/// Width of the bar between the brackets.
const BAR_WIDTH: usize = 30;

/// A redrawn progress line; only used when stderr is a terminal.
pub(crate) struct ProgressBar {
    started: Instant,
    last_drawn: Option<Instant>,
    width: usize,
}

impl ProgressBar {
    /// A bar starting now.
    pub(crate) fn new() -> Self {
        Self { started: Instant::now(), last_drawn: None, width: 0 }
    }

    /// Redraws the line for `fraction` (0..1) done, `done` saying what in words, unless it was drawn
    /// very recently. `done` is only called when the line is drawn.
    pub(crate) fn update(&mut self, fraction: f64, done: impl FnOnce() -> String) {
        let now = Instant::now();
        if self.last_drawn.is_some_and(|t| now - t < REDRAW_EVERY) && fraction < 1.0 {
            return;
        }
        self.last_drawn = Some(now);
        let line = render(fraction, &done(), now - self.started);
        self.width = self.width.max(line.len());
        let mut stderr = std::io::stderr().lock();
        // A progress line that cannot be drawn is not worth failing the run for.
        let _ = write!(stderr, "\r{line:<width$}", width = self.width);
        let _ = stderr.flush();
    }

    /// Erases the line, so the summary or an error starts at the left margin.
    pub(crate) fn clear(&mut self) {
        if self.last_drawn.is_some() {
            let mut stderr = std::io::stderr().lock();
            let _ = write!(stderr, "\r{:width$}\r", "", width = self.width);
            let _ = stderr.flush();
        }
    }
}

/// `  42% [############                  ] t = 0.441 / 1.050 s, 3 s left`
fn render(fraction: f64, done: &str, elapsed: Duration) -> String {
    let fraction = if fraction.is_finite() { fraction.clamp(0.0, 1.0) } else { 0.0 };
    let filled = (fraction * BAR_WIDTH as f64).round() as usize;
    let left = if fraction > 0.0 {
        let remaining_s = elapsed.as_secs_f64() * (1.0 - fraction) / fraction;
        format!("{} left", duration_words(remaining_s))
    } else {
        "starting".to_owned()
    };
    format!(
        "{percent:>4.0}% [{bar}{todo}] {done}, {left}",
        percent = fraction * 100.0,
        bar = "#".repeat(filled),
        todo = " ".repeat(BAR_WIDTH - filled),
    )
}

/// Seconds as `42 s` or `3 min 20 s`.
fn duration_words(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    if s < 60 { format!("{s} s") } else { format!("{} min {} s", s / 60, s % 60) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_line_shows_percent_time_and_what_is_left() {
        let line = render(0.25, "t = 0.263 / 1.050 s", Duration::from_secs(10));
        assert!(line.starts_with("  25% [########"), "{line}");
        assert!(line.contains("t = 0.263 / 1.050 s"), "{line}");
        // A quarter done in 10 s: 30 s to go.
        assert!(line.ends_with("30 s left"), "{line}");
        assert!(render(0.0, "0 / 6 records", Duration::ZERO).ends_with("0 / 6 records, starting"));
        assert_eq!(duration_words(200.4), "3 min 20 s");
    }
}

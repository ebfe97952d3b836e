//! Progress reporting: an indicatif bar on a terminal, plain lines otherwise.

use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::time::Instant;

/// A progress reporter over a known number of steps.
pub struct Progress {
    bar: Option<ProgressBar>,
    total: u64,
    started: Instant,
    last_line: u64,
    label: String,
    /// Prints nothing (the ranks other than 0 of a decomposed run).
    quiet: bool,
}

impl Progress {
    /// A bar when stderr is a terminal; otherwise a line at every 10 %; nothing if `quiet`.
    pub fn new(total: u64, label: &str, quiet: bool) -> Self {
        let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
            let bar = ProgressBar::new(total);
            bar.set_style(
                ProgressStyle::with_template(
                    "{msg} [{elapsed_precise}] {wide_bar:.cyan/blue} {pos}/{len} steps ({per_sec}, eta {eta})",
                )
                .expect("valid template")
                .progress_chars("=> "),
            );
            bar.set_message(label.to_string());
            bar
        });
        Self {
            bar,
            total,
            started: Instant::now(),
            last_line: 0,
            label: label.into(),
            quiet,
        }
    }

    /// Reports that `done` steps are complete, with a short status text.
    pub fn set(&mut self, done: u64, status: &str) {
        if self.quiet {
        } else if let Some(bar) = &self.bar {
            bar.set_position(done);
            if !status.is_empty() {
                bar.set_message(format!("{} {status}", self.label));
            }
        } else if self.total > 0 && (done * 10 / self.total > self.last_line || done == self.total)
        {
            self.last_line = done * 10 / self.total;
            let rate = done as f64 / self.started.elapsed().as_secs_f64().max(1e-9);
            eprintln!(
                "{}: step {done}/{} ({rate:.1} steps/s) {status}",
                self.label, self.total
            );
        }
    }

    /// Prints a message without breaking the bar.
    pub fn println(&self, message: &str) {
        match &self.bar {
            Some(bar) => bar.println(message),
            None if !self.quiet => eprintln!("{message}"),
            None => {}
        }
    }

    /// Removes the bar.
    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

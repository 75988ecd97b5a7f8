//! Progress of long commands: a bar on a terminal, and elsewhere (a file,
//! a pipe, a batch job's log) a line every few seconds, so that a run with
//! its output in a file still says how far it is. indicatif draws the bar
//! and hides itself off a terminal; the lines are ours.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Seconds between progress lines off a terminal.
const LINE_EVERY: Duration = Duration::from_secs(10);

pub struct Progress {
    bar: ProgressBar,
    /// `None` on a terminal; else when the last line was printed (none
    /// yet: the first update prints one).
    last_line: Option<Mutex<Option<Instant>>>,
    started: Instant,
    what: &'static str,
}

impl Progress {
    /// Progress of `total` steps of `what` (`tasks`, `certificates`).
    pub fn new(total: u64, what: &'static str) -> Progress {
        let terminal = std::io::stderr().is_terminal();
        let bar = ProgressBar::with_draw_target(
            Some(total),
            if terminal {
                ProgressDrawTarget::stderr()
            } else {
                ProgressDrawTarget::hidden()
            },
        );
        bar.set_style(
            ProgressStyle::with_template(&format!(
                "{{bar:30}} {{pos}}/{{len}} {what} {{msg}} [{{elapsed_precise}}, ETA {{eta}}]"
            ))
            .expect("valid template"),
        );
        Progress {
            bar,
            last_line: (!terminal).then(|| Mutex::new(None)),
            started: Instant::now(),
            what,
        }
    }

    /// `done` of `total` steps, with `message` (counts, volume...).
    pub fn update(&self, done: u64, total: u64, message: &str) {
        self.bar.set_length(total);
        self.bar.set_position(done);
        self.bar.set_message(message.to_string());
        let Some(last) = &self.last_line else {
            return;
        };
        let mut last = last.lock().unwrap_or_else(|p| p.into_inner());
        if done >= total || last.is_none_or(|t| t.elapsed() >= LINE_EVERY) {
            eprintln!(
                "progress: {done}/{total} {} {message} [{:.0} s]",
                self.what,
                self.started.elapsed().as_secs_f64()
            );
            *last = Some(Instant::now());
        }
    }

    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

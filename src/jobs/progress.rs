//! Progress of a scan: a bar on a terminal, plain log lines elsewhere (Slurm logs), or
//! nothing (`--quiet`). Figures: points done / total, points per second, RK4 lane-steps per
//! second, and the time left at the current rate.

use std::io::IsTerminal;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// How to show progress.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ProgressMode {
    Quiet,
    /// A bar when stderr is a terminal, else a log line at most every this many seconds.
    Auto {
        log_every: f64,
    },
}

pub struct Progress {
    bar: Option<ProgressBar>,
    log_every: Option<Duration>,
    last_log: Instant,
    start: Instant,
    total: u64,
    done: u64,
    /// Points already done when this run started (resume): not counted in the rates.
    base: u64,
}

impl Progress {
    pub fn new(mode: ProgressMode, total: u64, done: u64) -> Self {
        let (bar, log_every) = match mode {
            ProgressMode::Quiet => (None, None),
            ProgressMode::Auto { log_every } => {
                if std::io::stderr().is_terminal() {
                    let b =
                        ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
                    b.set_style(
                        ProgressStyle::with_template(
                            "{bar:40.cyan/blue} {pos}/{len} points  {msg}  elapsed {elapsed_precise}  ETA {eta_precise}",
                        )
                        .expect("valid template"),
                    );
                    b.set_position(done);
                    (Some(b), None)
                } else {
                    (None, Some(Duration::from_secs_f64(log_every.max(0.1))))
                }
            }
        };
        let now = Instant::now();
        Progress {
            bar,
            log_every,
            last_log: now,
            start: now,
            total,
            done,
            base: done,
        }
    }

    fn rates(&self, lane_steps: u64) -> (f64, f64, f64) {
        let t = self.start.elapsed().as_secs_f64().max(1e-9);
        let pps = (self.done - self.base) as f64 / t;
        let eta = if pps > 0.0 {
            (self.total - self.done) as f64 / pps
        } else {
            f64::INFINITY
        };
        (pps, lane_steps as f64 / t, eta)
    }

    /// `points` more are done; `lane_steps` so far in this run.
    pub fn advance(&mut self, points: u64, lane_steps: u64) {
        self.done += points;
        let (pps, lps, eta) = self.rates(lane_steps);
        if let Some(b) = &self.bar {
            b.set_message(format!("{pps:.1} points/s  {lps:.3e} lane-steps/s"));
            b.set_position(self.done);
        } else if let Some(every) = self.log_every {
            if self.last_log.elapsed() >= every || self.done == self.total {
                self.last_log = Instant::now();
                crate::say(format_args!(
                    "progress {}/{} points ({:.1}%), {pps:.1} points/s, {lps:.3e} lane-steps/s, ETA {}",
                    self.done,
                    self.total,
                    100.0 * self.done as f64 / self.total.max(1) as f64,
                    if eta.is_finite() { format!("{eta:.0} s") } else { "unknown".into() }
                ));
            }
        }
    }

    pub fn finish(&mut self) {
        if let Some(b) = self.bar.take() {
            b.finish();
        }
    }
}

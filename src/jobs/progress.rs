//! Progress of a scan: a bar on a terminal, plain log lines elsewhere (Slurm logs), or
//! nothing (`--quiet`). Figures: points done / total, points per second, RK4 lane-steps per
//! second, and the time left at the current rate.
//!
//! Points done move inside a tile, not only at its end: the engines count each point they
//! finish on the scan's [`Stop`](crate::engine::Stop) ([`Stop::count`](crate::engine::Stop::count)),
//! and a ticker thread shows that count every [`TICK`] (a log line at most every
//! `log_every`). What a tile's end makes durable is never less than what was shown; a
//! stopped tile's points were shown but are not kept, and the scan says so when it stops.

use std::io::IsTerminal;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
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

/// How often the ticker looks at the engines' count.
pub const TICK: Duration = Duration::from_millis(250);

pub struct Progress {
    shown: Arc<Mutex<Shown>>,
    /// The ticker's stop flag and thread, while it runs.
    ticker: Option<(Arc<AtomicBool>, JoinHandle<()>)>,
}

/// What the bar or the log lines show, shared with the ticker.
struct Shown {
    bar: Option<ProgressBar>,
    log_every: Option<Duration>,
    last_log: Instant,
    start: Instant,
    total: u64,
    /// Points made durable (whole tiles).
    done: u64,
    /// Points already done when this run started (resume): not counted in the rates.
    base: u64,
    /// The engines' count of points finished in this run.
    engines: Arc<AtomicU64>,
    /// Lane-steps of the tiles completed in this run, and when the last one completed.
    lane_steps: (u64, Instant),
}

impl Shown {
    /// Points done as far as is known: the durable ones, or more while a tile runs.
    fn points(&self) -> u64 {
        let counted = self.base + self.engines.load(Ordering::Relaxed);
        self.done.max(counted.min(self.total))
    }

    fn rates(&self, points: u64) -> (f64, f64, f64) {
        let t = self.start.elapsed().as_secs_f64().max(1e-9);
        let pps = (points - self.base) as f64 / t;
        let eta = match pps > 0.0 {
            true => (self.total - points) as f64 / pps,
            false => f64::INFINITY,
        };
        let (steps, at) = self.lane_steps;
        let lps = steps as f64 / (at - self.start).as_secs_f64().max(1e-9);
        (pps, lps, eta)
    }

    /// Update the bar, or write a log line if one is due (`force`: at the end).
    fn show(&mut self, force: bool) {
        let points = self.points();
        let (pps, lps, eta) = self.rates(points);
        // Lane-steps are known at a tile's end: none before the first.
        let lps = match lps > 0.0 {
            true => format!("{lps:.3e} lane-steps/s"),
            false => "lane-steps/s at the first tile's end".into(),
        };
        if let Some(b) = &self.bar {
            b.set_message(format!("{pps:.1} points/s  {lps}"));
            b.set_position(points);
        } else if let Some(every) = self.log_every {
            if self.last_log.elapsed() >= every || force {
                self.last_log = Instant::now();
                crate::say(format_args!(
                    "progress {points}/{} points ({:.1}%), {pps:.1} points/s, {lps}, ETA {}",
                    self.total,
                    100.0 * points as f64 / self.total.max(1) as f64,
                    if eta.is_finite() {
                        format!("{eta:.0} s")
                    } else {
                        "unknown".into()
                    }
                ));
            }
        }
    }
}

impl Progress {
    /// Progress of `total` points of which `done` are done, counting inside a tile what the
    /// engines count on `engines` ([`crate::engine::Stop::points_done`]).
    pub fn new(mode: ProgressMode, (total, done): (u64, u64), engines: Arc<AtomicU64>) -> Self {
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
        let shown = Shown {
            bar,
            log_every,
            last_log: now,
            start: now,
            total,
            done,
            base: done,
            engines,
            lane_steps: (0, now),
        };
        let quiet = shown.bar.is_none() && shown.log_every.is_none();
        let shown = Arc::new(Mutex::new(shown));
        let ticker = (!quiet).then(|| {
            let (flag, s) = (Arc::new(AtomicBool::new(false)), shown.clone());
            let f = flag.clone();
            let thread = std::thread::spawn(move || {
                while !f.load(Ordering::Relaxed) {
                    std::thread::sleep(TICK);
                    s.lock().expect("progress lock").show(false);
                }
            });
            (flag, thread)
        });
        Progress { shown, ticker }
    }

    /// A tile of `points` more is durable; `lane_steps` so far in this run.
    pub fn advance(&mut self, points: u64, lane_steps: u64) {
        let mut s = self.shown.lock().expect("progress lock");
        s.done += points;
        s.lane_steps = (lane_steps, Instant::now());
        let end = s.done == s.total;
        s.show(end);
    }

    pub fn finish(&mut self) {
        if let Some((flag, thread)) = self.ticker.take() {
            flag.store(true, Ordering::Relaxed);
            let _ = thread.join();
        }
        if let Some(b) = self.shown.lock().expect("progress lock").bar.take() {
            b.finish();
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.finish();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_move_with_the_engines_count_and_never_back() {
        let engines = Arc::new(AtomicU64::new(0));
        let mut p = Progress::new(ProgressMode::Quiet, (100, 20), engines.clone());
        let points = |p: &Progress| p.shown.lock().unwrap().points();
        assert_eq!(
            points(&p),
            20,
            "a resumed scan starts at its durable points"
        );
        engines.store(7, Ordering::Relaxed);
        assert_eq!(points(&p), 27, "inside a tile");
        p.advance(10, 1000);
        assert_eq!(
            points(&p),
            30,
            "a tile of 10 is durable, 7 of it counted already"
        );
        engines.store(500, Ordering::Relaxed);
        assert_eq!(points(&p), 100, "never past the total");
    }
}

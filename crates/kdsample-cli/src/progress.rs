//! Progress of long commands: an indicatif bar on a terminal; plain lines on stderr otherwise (piped,
//! CI), one every [`LINE_EVERY`] while the work runs and one when it ends, so a log never goes silent
//! for long and never gets more than one line a second. Work that ends within [`show_after`] (a
//! second) shows nothing at all. `quiet` silences both.

use std::io::IsTerminal;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// How often a plain progress line is printed when stderr is not a terminal.
pub const LINE_EVERY: Duration = Duration::from_secs(10);

/// How long work runs before its progress appears: 1 s, or `$KDSAMPLE_PROGRESS_AFTER` seconds (0 shows
/// it at once). Sub-second work, and work that fails at once, print no progress.
pub fn show_after() -> Duration {
    let secs = std::env::var("KDSAMPLE_PROGRESS_AFTER").ok().and_then(|s| s.parse::<f64>().ok());
    Duration::from_secs_f64(secs.filter(|s| s.is_finite() && *s >= 0.0).unwrap_or(1.0))
}

/// Counts work done out of a total and reports it; finish it with [`Progress::finish`] (dropping it
/// finishes it too).
pub struct Progress {
    state: Arc<State>,
    bar: Option<ProgressBar>,
    ticker: Option<JoinHandle<()>>,
}

struct State {
    what: String,
    unit: &'static str,
    total: u64,
    done: AtomicU64,
    message: Mutex<String>,
    start: Instant,
    stopped: Mutex<bool>,
    wake: Condvar,
    /// Expected cost of the units to do in this invocation and of those done so far, when the units
    /// differ in size ([`Progress::weighted`]): the estimate then comes from costs, not counts.
    cost: Option<(f64, Mutex<f64>)>,
    /// Units done before this invocation (a resumed run): counted as done, not in the rate.
    done_before: u64,
    /// Whether the progress has appeared (the work outlasted [`show_after`]).
    shown: std::sync::atomic::AtomicBool,
    /// Whether a line with every unit done has been printed: the final line would repeat it.
    shown_complete: std::sync::atomic::AtomicBool,
}

impl State {
    /// `what: done / total unit (pct%), elapsed, about N s left`.
    fn line(&self) -> String {
        let done = self.done.load(Ordering::Relaxed).min(self.total);
        let elapsed = self.start.elapsed().as_secs_f64();
        let mut s = format!(
            "{}: {done} / {} {} ({:.0}%), {}",
            self.what,
            self.total,
            self.unit,
            self.percent(done),
            secs(elapsed)
        );
        if let Some(left) = self.left(done, elapsed) {
            s += &format!(", about {} left", secs(left));
        }
        let msg = self.message.lock().unwrap_or_else(|e| e.into_inner());
        if !msg.is_empty() && done < self.total {
            s += &format!(" ({msg})");
        }
        s
    }

    /// Seconds left: from the costs done and to do when weighted, else from the counts.
    fn left(&self, done: u64, elapsed: f64) -> Option<f64> {
        if done >= self.total {
            return None;
        }
        match &self.cost {
            Some((todo, done_cost)) => {
                let d = *done_cost.lock().unwrap_or_else(|e| e.into_inner());
                (d > 0.0).then(|| elapsed * (todo - d).max(0.0) / d)
            }
            None => {
                let now = done.saturating_sub(self.done_before);
                (now > 0).then(|| elapsed * (self.total - done) as f64 / now as f64)
            }
        }
    }

    fn percent(&self, done: u64) -> f64 {
        if self.total == 0 { 100.0 } else { 100.0 * done as f64 / self.total as f64 }
    }
}

/// `12.3 s`, or `4 min 05 s` from a minute on.
fn secs(s: f64) -> String {
    if s < 60.0 { format!("{s:.1} s") } else { format!("{} min {:02} s", (s / 60.0) as u64, (s % 60.0) as u64) }
}

impl Progress {
    /// Starts reporting `total` units of `what` (e.g. "verify", 20000, "rays").
    pub fn new(what: &str, total: u64, unit: &'static str, quiet: bool) -> Self {
        Self::with_mode(what, total, unit, if quiet { Mode::Quiet } else { Mode::detect() })
    }

    /// As [`Progress::new`] with the output mode given (tests use [`Mode::Lines`]).
    pub fn with_mode(what: &str, total: u64, unit: &'static str, mode: Mode) -> Self {
        Self::make(what, total, unit, mode, 0, None)
    }

    /// Progress over units of different sizes: `total` units of which `done_before` are already done
    /// (counted, but not in the estimate), and the rest of expected cost `cost_todo` in all; report each
    /// with [`Progress::inc_cost`]. The estimate of the time left is elapsed x cost left / cost done.
    pub fn weighted(what: &str, total: u64, unit: &'static str, mode: Mode, done_before: u64, cost_todo: f64) -> Self {
        Self::make(what, total, unit, mode, done_before, Some(cost_todo))
    }

    fn make(what: &str, total: u64, unit: &'static str, mode: Mode, done_before: u64, cost: Option<f64>) -> Self {
        let state = Arc::new(State {
            what: what.to_string(),
            unit,
            total,
            done: AtomicU64::new(done_before),
            message: Mutex::new(String::new()),
            start: Instant::now(),
            stopped: Mutex::new(false),
            wake: Condvar::new(),
            cost: cost.map(|c| (c, Mutex::new(0.0))),
            done_before,
            shown: std::sync::atomic::AtomicBool::new(false),
            shown_complete: std::sync::atomic::AtomicBool::new(false),
        });
        let bar = match mode {
            Mode::Bar => {
                // Drawn only once the work has outlasted `show_after` (the ticker shows it).
                let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::hidden());
                bar.set_position(done_before);
                // A weighted estimate is shown as the prefix (indicatif's own {eta} counts units).
                let eta = if cost.is_some() { "{prefix}" } else { "<{eta}" };
                let template = format!("{what} [{{bar:30}}] {{pos}}/{{len}} {unit} {{elapsed}}{eta} {{msg}}");
                if let Ok(style) = ProgressStyle::with_template(&template) {
                    bar.set_style(style.progress_chars("=> "));
                }
                Some(bar)
            }
            _ => None,
        };
        let ticker = match mode {
            Mode::Quiet => None,
            Mode::Bar | Mode::Lines(_) => {
                let (s, shown_bar, after) = (Arc::clone(&state), bar.clone(), show_after());
                // Shown at once: here, not in the ticker, which work that ends at once may never let run.
                let mut wait = if after.is_zero() { show(&state, bar.as_ref(), mode) } else { Some(after) };
                wait.map(|_| {
                    std::thread::spawn(move || {
                        let mut stopped = s.stopped.lock().unwrap_or_else(|e| e.into_inner());
                        // Checked before every wait: a stop that came before the first wait is not lost.
                        while let Some(w) = wait.filter(|_| !*stopped) {
                            let (guard, timeout) = s.wake.wait_timeout(stopped, w).unwrap_or_else(|e| e.into_inner());
                            stopped = guard;
                            if !*stopped && timeout.timed_out() {
                                wait = show(&s, shown_bar.as_ref(), mode);
                            }
                        }
                    })
                })
            }
        };
        Progress { state, bar, ticker }
    }

    /// Adds `n` units done (callable from any thread).
    pub fn inc(&self, n: u64) {
        self.state.done.fetch_add(n, Ordering::Relaxed);
        if let Some(bar) = &self.bar {
            bar.inc(n);
        }
    }

    /// Adds `n` units done of expected cost `cost` (for [`Progress::weighted`]).
    pub fn inc_cost(&self, n: u64, cost: f64) {
        if let Some((_, d)) = &self.state.cost {
            *d.lock().unwrap_or_else(|e| e.into_inner()) += cost;
        }
        self.inc(n);
        if let Some(bar) = &self.bar {
            let done = self.state.done.load(Ordering::Relaxed);
            let left = self.state.left(done, self.state.start.elapsed().as_secs_f64());
            bar.set_prefix(left.map_or(String::new(), |l| format!(", about {} left", secs(l))));
        }
    }

    /// What is being done now: shown beside the bar, and in the next progress line.
    pub fn set_message(&self, msg: impl Into<String>) {
        let msg = msg.into();
        if let Some(bar) = &self.bar {
            bar.set_message(msg.clone());
        }
        *self.state.message.lock().unwrap_or_else(|e| e.into_inner()) = msg;
    }

    /// Prints a line to stderr without garbling the bar (nothing when quiet).
    pub fn println(&self, line: impl AsRef<str>) {
        match (&self.bar, &self.ticker) {
            (Some(bar), _) if self.state.shown.load(Ordering::Relaxed) => bar.println(line.as_ref()),
            (_, Some(_)) => eprintln!("{}", line.as_ref()),
            (_, None) => {}
        }
    }

    /// A callback that adds units done, for library functions that take one.
    pub fn tick(&self) -> impl Fn(u64) + Sync + '_ {
        move |n| self.inc(n)
    }

    /// Units done so far.
    pub fn done(&self) -> u64 {
        self.state.done.load(Ordering::Relaxed)
    }

    /// Stops reporting; in line mode prints the final line (`what: done ... in T`).
    pub fn finish(mut self) {
        self.stop();
    }

    fn stop(&mut self) {
        let had_bar = self.bar.is_some();
        if let Some(bar) = self.bar.take() {
            bar.finish_and_clear();
        }
        if let Some(t) = self.ticker.take() {
            *self.state.stopped.lock().unwrap_or_else(|e| e.into_inner()) = true;
            self.state.wake.notify_all();
            let _ = t.join();
            // A bar was cleared above; lines that have appeared end with the final one, unless the last
            // line printed already said every unit was done.
            if !had_bar
                && self.state.shown.load(Ordering::Relaxed)
                && !self.state.shown_complete.load(Ordering::Relaxed)
            {
                eprintln!("{}", self.state.line());
            }
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.stop();
    }
}

/// Makes the progress appear (the work has outlasted [`show_after`], or that is 0): draws the bar, or
/// prints a line. Returns how long until the next line, or `None` when nothing more is to be shown
/// until the end (a bar draws itself).
fn show(s: &State, bar: Option<&ProgressBar>, mode: Mode) -> Option<Duration> {
    s.shown.store(true, Ordering::Relaxed);
    match (bar, mode) {
        (Some(bar), _) => {
            bar.set_draw_target(ProgressDrawTarget::stderr());
            None
        }
        (None, Mode::Lines(every)) => {
            let complete = s.done.load(Ordering::Relaxed) >= s.total;
            eprintln!("{}", s.line());
            s.shown_complete.store(complete, Ordering::Relaxed);
            Some(every)
        }
        _ => None,
    }
}

/// How progress is shown.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    Quiet,
    /// An indicatif bar (stderr is a terminal).
    Bar,
    /// Plain lines on stderr, one per interval and one at the end (after [`show_after`]).
    Lines(Duration),
}

impl Mode {
    /// A bar when stderr is a terminal, else lines every [`LINE_EVERY`].
    pub fn detect() -> Mode {
        if std::io::stderr().is_terminal() { Mode::Bar } else { Mode::Lines(LINE_EVERY) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_reports_done_total_and_an_estimate() {
        let p = Progress::with_mode("verify", 200, "rays", Mode::Quiet);
        p.inc(50);
        let line = p.state.line();
        assert!(line.starts_with("verify: 50 / 200 rays (25%), "), "{line}");
        assert!(line.contains("left"), "{line}");
        p.set_message("seed 2");
        assert!(p.state.line().ends_with(" (seed 2)"), "{}", p.state.line());
        p.inc(150);
        assert!(!p.state.line().contains("left"));
        assert_eq!(p.done(), 200);
    }

    #[test]
    fn weighted_estimate_comes_from_costs_and_skips_resumed_units() {
        let p = Progress::weighted("experiment", 4, "rows", Mode::Quiet, 1, 100.0);
        assert!(p.state.line().starts_with("experiment: 1 / 4 rows (25%), "), "{}", p.state.line());
        assert!(!p.state.line().contains("left"), "no estimate before a unit of this invocation");
        std::thread::sleep(Duration::from_millis(20));
        p.inc_cost(1, 25.0);
        let elapsed = p.state.start.elapsed().as_secs_f64();
        let left = p.state.left(2, elapsed).unwrap();
        // 25 of 100 done: three times the elapsed time left (not 2 units / 1 unit).
        assert!((left / elapsed - 3.0).abs() < 0.2, "{left} {elapsed}");
    }

    #[test]
    fn seconds_read_as_minutes_from_a_minute_on() {
        assert_eq!(secs(12.34), "12.3 s");
        assert_eq!(secs(125.0), "2 min 05 s");
    }

    #[test]
    fn line_mode_stops_its_ticker_promptly() {
        let p = Progress::with_mode("test", 10, "items", Mode::Lines(Duration::from_secs(3600)));
        let t0 = Instant::now();
        p.finish();
        assert!(t0.elapsed() < Duration::from_secs(5));
    }
}

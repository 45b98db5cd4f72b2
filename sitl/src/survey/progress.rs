//! The survey's progress: a bar redrawn in place on a terminal (sim time,
//! waypoints, coverage), plain log lines otherwise.

use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

use super::job::Phase;

/// A terminal's bar is redrawn at most this often.
const REDRAW: Duration = Duration::from_millis(250);
/// Without a terminal, a line at most this often (wall time)...
const LINE_EVERY: Duration = Duration::from_secs(10);
/// ...or whenever this much more of the plan is done, percent.
const LINE_STEP_PCT: f64 = 10.0;

pub struct Progress {
    total: usize,
    terminal: bool,
    started: Instant,
    last_draw: Option<Instant>,
    last_pct: f64,
    drawn: bool,
}

impl Progress {
    /// `total`: waypoints of the whole survey.
    pub fn new(total: usize) -> Self {
        Self {
            total,
            terminal: std::io::stderr().is_terminal(),
            started: Instant::now(),
            last_draw: None,
            last_pct: 0.0,
            drawn: false,
        }
    }

    pub fn update(&mut self, sim_s: f64, reached: usize, coverage_pct: f64, phase: &Phase) {
        let now = Instant::now();
        let pct = if self.total == 0 {
            0.0
        } else {
            100.0 * reached.min(self.total) as f64 / self.total as f64
        };
        let due = match (self.terminal, self.last_draw) {
            (_, None) => true,
            (true, Some(at)) => now.duration_since(at) >= REDRAW,
            (false, Some(at)) => {
                now.duration_since(at) >= LINE_EVERY || pct - self.last_pct >= LINE_STEP_PCT
            }
        };
        if !due {
            return;
        }
        self.last_draw = Some(now);
        self.last_pct = pct;
        let wall = self.started.elapsed().as_secs_f64();
        let what = match phase {
            Phase::Starting => "starting",
            Phase::Fencing => "setting fences",
            Phase::Engaging => "forming",
            Phase::Formation => "in formation",
            Phase::OwnPasses => "own passes",
            Phase::Resailing => "re-sailing",
            Phase::Finishing | Phase::Done => "finishing",
            Phase::Failed(_) => "failed",
        };
        let text = format!(
            "{:>7.0} s fleet time  waypoints {reached}/{}  coverage {coverage_pct:5.1} %  {what}  ({wall:.0} s)",
            sim_s, self.total
        );
        let mut err = std::io::stderr().lock();
        if self.terminal {
            let width = 30;
            let filled = ((pct / 100.0) * width as f64).round() as usize;
            let bar: String =
                "#".repeat(filled.min(width)) + &"-".repeat(width - filled.min(width));
            let _ = write!(err, "\r\x1b[2K[{bar}] {pct:3.0} %  {text}");
            let _ = err.flush();
            self.drawn = true;
        } else {
            let _ = writeln!(err, "sitl survey: {pct:3.0} %  {text}");
        }
    }

    /// Ends the bar's line.
    pub fn finish(&mut self) {
        if self.drawn {
            let _ = writeln!(std::io::stderr());
            self.drawn = false;
        }
    }
}

//! The node log printed to stderr when [`SolveOptions::verbose`](crate::SolveOptions) is set,
//! a table in the style of Juniper's:
//!
//! ```text
//!    Nodes     Open  Depth       Incumbent       BestBound       Gap     Time
//! ---------------------------------------------------------------------------
//! *      1        2      0       35.000000       37.750000     7.86%    0.00s
//! ```
//!
//! A row is printed for the first node, whenever the incumbent improves (marked `*`), and at
//! most once a second otherwise; values are in the user's sense (maximisation shown as such).

use std::time::{Duration, Instant};

/// One line's numbers.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LogRow {
    /// Nodes evaluated.
    pub nodes: u64,
    /// Open nodes.
    pub open: usize,
    /// Depth of the last node evaluated.
    pub depth: u32,
    /// Incumbent objective (user's sense).
    pub incumbent: Option<f64>,
    /// Best bound (user's sense).
    pub bound: Option<f64>,
    /// Relative gap.
    pub gap: Option<f64>,
}

/// Prints the table when enabled; does nothing otherwise.
pub(crate) struct NodeLog {
    enabled: bool,
    start: Instant,
    last: Option<Instant>,
}

const EVERY: Duration = Duration::from_secs(1);

fn number(v: Option<f64>) -> String {
    match v {
        Some(v) if v == 0.0 || (1e-3..1e7).contains(&v.abs()) => format!("{v:>15.6}"),
        Some(v) if v.is_finite() => format!("{v:>15.6e}"),
        _ => format!("{:>15}", "-"),
    }
}

impl NodeLog {
    /// A log that prints when `enabled`.
    pub fn new(enabled: bool, start: Instant) -> Self {
        NodeLog {
            enabled,
            start,
            last: None,
        }
    }

    /// Print the header.
    pub fn header(&self, solver: &str, integers: usize, groups: usize, threads: usize) {
        if !self.enabled {
            return;
        }
        eprintln!(
            "branch and bound ({solver} relaxations): {integers} integers, {groups} one-hot \
             groups used for branching, {threads} thread(s)"
        );
        eprintln!(
            " {:>8} {:>8} {:>6} {:>15} {:>15} {:>9} {:>8}",
            "Nodes", "Open", "Depth", "Incumbent", "BestBound", "Gap", "Time"
        );
        eprintln!("{}", "-".repeat(76));
    }

    /// True when a row would be printed now (`improved` forces one).
    pub fn due(&self, improved: bool) -> bool {
        self.enabled && (improved || self.last.map_or(true, |t| t.elapsed() >= EVERY))
    }

    /// Print a row (marked `*` when the incumbent `improved`).
    pub fn row(&mut self, row: &LogRow, improved: bool) {
        if !self.enabled {
            return;
        }
        let now = Instant::now();
        self.last = Some(now);
        let gap = match row.gap {
            Some(g) if g.is_finite() => format!("{:>8.2}%", 100.0 * g),
            _ => format!("{:>9}", "-"),
        };
        eprintln!(
            "{}{:>8} {:>8} {:>6} {} {} {} {:>7.2}s",
            if improved { '*' } else { ' ' },
            row.nodes,
            row.open,
            row.depth,
            number(row.incumbent),
            number(row.bound),
            gap,
            (now - self.start).as_secs_f64()
        );
    }

    /// Print the closing summary.
    pub fn summary(&self, status: &str, row: &LogRow, iterations: u64) {
        if !self.enabled {
            return;
        }
        let secs = self.start.elapsed().as_secs_f64();
        eprintln!("{}", "-".repeat(76));
        eprintln!(
            "status {status}: incumbent {}, bound {}, gap {}",
            number(row.incumbent).trim(),
            number(row.bound).trim(),
            row.gap
                .map_or("-".to_string(), |g| format!("{:.4}%", 100.0 * g))
        );
        eprintln!(
            "{} nodes ({:.0} nodes/s), {iterations} interior-point iterations, {secs:.3}s",
            row.nodes,
            row.nodes as f64 / secs.max(1e-9)
        );
    }
}

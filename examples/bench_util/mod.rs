//! Shared pieces of the `bench_planners` and `scaling` examples (and of
//! `tests/bench_harness.rs`, which includes this file): clocks, medians, the measurement of one
//! planner, the comparison against SCIP and CPLEX, tables and the log-scale SVG charts.
//!
//! Not a library module: the examples include it with `#[path = "bench_util/mod.rs"]`.

#![allow(dead_code)]

use std::fmt::Write as _;
use std::path::Path;
use std::process::Command;
use std::time::Instant;

use nalgebra::Vector2;
use riskcone::backends::{BranchAndBound, Clarabel, SolveOptions, Solver, Status};
use riskcone::dsl::{ConeProgram, Disjunction};
use riskcone::planners::{self, Method, PlanResult, Planner, PlannerError, PlannerOptions};
use riskcone::plot::svg::{Canvas, Style};
use riskcone::prelude::VecExpr;
use riskcone::scene::Scene;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The relative gap of every "proven optimal" figure (issue #7).
pub const REL_GAP: f64 = 1e-6;

/// Wall clock and CPU seconds of one measured call.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timing {
    /// Wall-clock seconds.
    pub wall_s: f64,
    /// CPU seconds (of the calling thread, or of the process for parallel code).
    pub cpu_s: f64,
}

/// A CPU clock of `clock_gettime` (Linux): thread or process CPU time in seconds, measured to
/// the nanosecond (the scheduler's statistics in /proc only advance by ticks of a few ms).
#[cfg(all(target_os = "linux", target_pointer_width = "64"))]
fn cpu_clock(id: i32) -> Option<f64> {
    #[repr(C)]
    struct Timespec {
        tv_sec: i64,
        tv_nsec: i64,
    }
    extern "C" {
        fn clock_gettime(clock_id: i32, tp: *mut Timespec) -> i32;
    }
    let mut ts = Timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec of the platform's layout (64-bit time_t and
    // long on 64-bit Linux); clock_gettime writes only it.
    let rc = unsafe { clock_gettime(id, &mut ts) };
    (rc == 0).then_some(ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9)
}

#[cfg(not(all(target_os = "linux", target_pointer_width = "64")))]
fn cpu_clock(_id: i32) -> Option<f64> {
    None
}

/// CPU seconds the calling thread has run (`CLOCK_THREAD_CPUTIME_ID`); None off 64-bit Linux.
pub fn thread_cpu_s() -> Option<f64> {
    cpu_clock(3)
}

/// CPU seconds of the whole process, all threads (`CLOCK_PROCESS_CPUTIME_ID`); None off
/// 64-bit Linux.
pub fn process_cpu_s() -> Option<f64> {
    cpu_clock(2)
}

/// CPU seconds of the whole process from `/proc/self/stat` (user plus system clock ticks of
/// 10 ms): a second, independent reading of [`process_cpu_s`] for the tests.
pub fn process_cpu_ticks_s() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name (which is in parentheses and may hold spaces).
    let rest = &text[text.rfind(')')? + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // utime and stime are fields 14 and 15 of the full line, 11 and 12 after the name.
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

/// Runs `f`, timing wall clock and the calling thread's CPU (for single-threaded code: the
/// figure that stays fair on a machine shared with other work). Without a CPU clock the CPU
/// time is the wall time.
pub fn timed<T>(f: impl FnOnce() -> T) -> (T, Timing) {
    timed_with(thread_cpu_s, f)
}

/// As [`timed`], with the process's CPU time (for code that runs on several threads).
pub fn timed_process<T>(f: impl FnOnce() -> T) -> (T, Timing) {
    timed_with(process_cpu_s, f)
}

fn timed_with<T>(clock: fn() -> Option<f64>, f: impl FnOnce() -> T) -> (T, Timing) {
    let cpu0 = clock();
    let start = Instant::now();
    let out = f();
    let wall_s = start.elapsed().as_secs_f64();
    let cpu_s = match (cpu0, clock()) {
        (Some(a), Some(b)) => b - a,
        _ => wall_s,
    };
    (out, Timing { wall_s, cpu_s })
}

/// Median (the mean of the two middle values for an even count, as Python's
/// `statistics.median`, which the comparison script uses), minimum and maximum.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// Median.
    pub median: f64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
}

/// The [`Summary`] of `values`, None when empty or when a value is NaN.
pub fn summarize(values: &[f64]) -> Option<Summary> {
    if values.is_empty() || values.iter().any(|v| v.is_nan()) {
        return None;
    }
    let mut v = values.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    let median = if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    };
    Some(Summary {
        median,
        min: v[0],
        max: v[n - 1],
    })
}

/// Median of the times of runs that may not have finished (None: stopped by the limit, counted
/// as longer than any finished one). None when the median run did not finish.
pub fn median_finished(times: &[Option<f64>]) -> Option<f64> {
    if times.is_empty() {
        return None;
    }
    let v: Vec<f64> = times.iter().map(|t| t.unwrap_or(f64::INFINITY)).collect();
    summarize(&v).map(|s| s.median).filter(|m| m.is_finite())
}

/// `|a - b| / max(|a|, |b|, 1e-10)`: the relative difference of two optima.
pub fn rel_diff(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(1e-10)
}

/// A table with `|` separators (Markdown), columns padded to their widest cell.
pub fn table(headers: &[&str], rows: &[Vec<String>]) -> String {
    let cols = headers.len();
    let mut width: Vec<usize> = headers.iter().map(|h| h.chars().count()).collect();
    for row in rows {
        for (k, cell) in row.iter().enumerate().take(cols) {
            width[k] = width[k].max(cell.chars().count());
        }
    }
    let line = |cells: Vec<String>| {
        let mut s = String::from("|");
        for (k, w) in width.iter().enumerate() {
            let cell = cells.get(k).map_or("", String::as_str);
            let _ = write!(s, " {cell:<w$} |");
        }
        s.push('\n');
        s
    };
    let mut out = line(headers.iter().map(|h| h.to_string()).collect());
    out.push_str(&line(width.iter().map(|w| "-".repeat(*w)).collect()));
    for row in rows {
        out.push_str(&line(row.clone()));
    }
    out
}

/// Comma-separated unsigned integers (`"0,1,2"`); the empty string and `none` give no values.
pub fn parse_list(text: &str) -> Result<Vec<u64>, String> {
    if text.is_empty() || text == "none" {
        return Ok(Vec::new());
    }
    text.split(',')
        .map(|s| {
            s.trim()
                .parse::<u64>()
                .map_err(|e| format!("'{s}' in '{text}': {e}"))
        })
        .collect()
}

/// Milliseconds with three significant digits or so.
pub fn ms(seconds: f64) -> String {
    let v = seconds * 1e3;
    if v >= 100.0 {
        format!("{v:.0}")
    } else if v >= 10.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

/// Median (min to max) in milliseconds.
pub fn ms_range(s: &Summary) -> String {
    format!("{} ({}-{})", ms(s.median), ms(s.min), ms(s.max))
}

/// Everything measured on one planner of one scene.
#[derive(Debug, Clone)]
pub struct PlannerFigures {
    /// The scene's label (`scene 1`, `synthetic 0`).
    pub scene: String,
    /// The planner.
    pub method: Method,
    /// How its avoidance disjunctions are written.
    pub disjunction: Disjunction,
    /// The compiled planner of the last repeat.
    pub planner: Planner,
    /// Per repeat: the avoidance events (face samples and their moments) alone.
    pub events: Vec<Timing>,
    /// Per repeat: `planners::build` (events included, then the joint statement, LP bounds for
    /// Big-M and the compile).
    pub build: Vec<Timing>,
    /// Per repeat: Clarabel on the continuous relaxation of the program.
    pub root: Vec<Timing>,
    /// Per repeat: branch and bound to relative gap [`REL_GAP`] (`planners::solve`).
    pub bnb: Vec<Timing>,
    /// The root relaxation's optimum.
    pub root_objective: Option<f64>,
    /// The plan of the last branch-and-bound repeat.
    pub plan: PlanResult,
}

impl PlannerFigures {
    /// `MTA` for the paper's Big-M program, `MTA hull` for the convex hull.
    pub fn name(&self) -> String {
        match self.disjunction {
            Disjunction::BigM => self.method.paper_name().to_string(),
            d => format!("{} {}", self.method.paper_name(), d.name()),
        }
    }

    /// The proven optimum (None unless the status is optimal).
    pub fn optimum(&self) -> Option<f64> {
        if self.plan.status == Status::Optimal {
            self.plan.cost
        } else {
            None
        }
    }
}

/// Summary of one field of several timings.
pub fn summary_of(t: &[Timing], field: fn(&Timing) -> f64) -> Option<Summary> {
    summarize(&t.iter().map(field).collect::<Vec<_>>())
}

/// Threads of the branch-and-bound figures ([`set_threads`]; 1 unless changed).
static THREADS: AtomicUsize = AtomicUsize::new(1);

/// Let branch and bound search on `threads` threads in every later measurement (its CPU
/// time is then the process's, summed over the threads, and wall clock is the figure).
pub fn set_threads(threads: usize) {
    THREADS.store(threads.max(1), Ordering::Relaxed);
}

/// The threads set by [`set_threads`].
pub fn threads() -> usize {
    THREADS.load(Ordering::Relaxed)
}

/// The options of the branch-and-bound figures: relative gap [`REL_GAP`], [`threads`].
pub fn bnb_options(time_limit: Option<f64>) -> SolveOptions {
    SolveOptions {
        rel_gap: REL_GAP,
        time_limit,
        threads: threads(),
        ..SolveOptions::default()
    }
}

/// [`timed`] for a branch-and-bound solve: the process's CPU time when it runs on several
/// threads.
pub fn timed_bnb<T>(f: impl FnOnce() -> T) -> (T, Timing) {
    if threads() > 1 {
        timed_process(f)
    } else {
        timed(f)
    }
}

/// Times the avoidance events of `method` on `scene` (the faces from the sampled poses and
/// their moment estimates, `planners::obstacles::events`) as `planners::build` makes them
/// with default options (faces in the start-centred frame).
pub fn time_events(scene: &Scene, method: Method) -> Result<Timing, PlannerError> {
    let mut model = riskcone::prelude::Model::new();
    let traj = planners::ego::add_ego(&mut model, scene)?;
    let frame = scene.start_frame();
    let q_of = |t: usize| VecExpr::homogeneous(traj.x(t).slice(0..2));
    let options = PlannerOptions::default();
    let (events, timing) =
        timed(|| planners::obstacles::events(scene, method, &options, &frame, q_of));
    events?;
    Ok(timing)
}

/// Builds, relaxes and solves `method` on `scene` `repeat` times (at least once).
pub fn measure_planner(
    label: &str,
    scene: &Scene,
    method: Method,
    disjunction: Disjunction,
    repeat: usize,
) -> Result<PlannerFigures, PlannerError> {
    let options = PlannerOptions {
        disjunction,
        ..PlannerOptions::default()
    };
    let relaxed = SolveOptions {
        relax_integers: true,
        ..SolveOptions::default()
    };
    let bnb = BranchAndBound::new();
    let (mut events, mut builds, mut roots, mut solves) = (vec![], vec![], vec![], vec![]);
    let mut last = None;
    for _ in 0..repeat.max(1) {
        events.push(time_events(scene, method)?);
        let (planner, t) = timed(|| {
            planners::Planner::builder(scene, method)
                .options(&options)
                .build()
        });
        let planner = planner?;
        builds.push(t);
        let (root, t) = timed(|| Clarabel.solve(&planner.program, &relaxed));
        let root = root?;
        roots.push(t);
        let (plan, t) = timed_bnb(|| planners::solve(&planner, &bnb, &bnb_options(None)));
        solves.push(t);
        last = Some((planner, root.objective, plan?));
    }
    let (planner, root_objective, plan) = last.expect("at least one repeat");
    Ok(PlannerFigures {
        scene: label.to_string(),
        method,
        disjunction,
        planner,
        events,
        build: builds,
        root: roots,
        bnb: solves,
        root_objective,
        plan,
    })
}

/// One solver's outcome on one file, as `benches/compare_solvers.py --json` prints it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Other {
    /// Median wall seconds of the optimise call.
    pub wall_s: Option<f64>,
    /// Median CPU seconds of the optimise call.
    pub cpu_s: Option<f64>,
    /// Its objective.
    pub objective: Option<f64>,
    /// Its status text.
    pub status: Option<String>,
}

/// The SCIP and CPLEX outcomes on one file, and the script's notes.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct OtherSolvers {
    /// The CBF file.
    pub file: String,
    /// SCIP.
    pub scip: Other,
    /// CPLEX.
    pub cplex: Other,
    /// Skipped solvers and errors.
    pub notes: Vec<String>,
}

/// Reads the JSON list of `benches/compare_solvers.py --json`.
pub fn parse_compare_json(text: &str) -> Result<Vec<OtherSolvers>, String> {
    let v: serde_json::Value =
        serde_json::from_str(text.trim()).map_err(|e| format!("not JSON ({e}): {text}"))?;
    let list = v.as_array().ok_or("expected a JSON list")?;
    let other = |o: &serde_json::Value, s: &str| Other {
        wall_s: o[format!("{s}_s")].as_f64(),
        cpu_s: o[format!("{s}_cpu_s")].as_f64(),
        objective: o[format!("{s}_obj")].as_f64(),
        status: o[format!("{s}_status")].as_str().map(str::to_string),
    };
    Ok(list
        .iter()
        .map(|o| OtherSolvers {
            file: o["file"].as_str().unwrap_or_default().to_string(),
            scip: other(o, "scip"),
            cplex: other(o, "cplex"),
            notes: o["notes"]
                .as_array()
                .map(|n| {
                    n.iter()
                        .filter_map(|s| s.as_str().map(str::to_string))
                        .collect()
                })
                .unwrap_or_default(),
        })
        .collect())
}

/// Runs `benches/compare_solvers.py` (under `root`) on `files` with `repeat` solves each.
pub fn run_compare_script(
    root: &Path,
    files: &[std::path::PathBuf],
    repeat: usize,
) -> Result<Vec<OtherSolvers>, String> {
    let out = Command::new("python3")
        .arg(root.join("benches/compare_solvers.py"))
        .args(files)
        .args(["--repeat", &repeat.max(1).to_string(), "--json"])
        .args(["--gap", &REL_GAP.to_string()])
        .output()
        .map_err(|e| format!("python3: {e}"))?;
    if !out.status.success() {
        return Err(format!(
            "compare_solvers.py failed: {}",
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    parse_compare_json(&String::from_utf8_lossy(&out.stdout))
}

/// One row of the comparison: riskcone's median against the others', on one clock.
#[derive(Debug, Clone, PartialEq)]
pub struct CompareRow {
    /// Scene and planner.
    pub name: String,
    /// riskcone's median seconds.
    pub ours_s: f64,
    /// CPLEX's median seconds.
    pub cplex_s: Option<f64>,
    /// SCIP's median seconds.
    pub scip_s: Option<f64>,
    /// `|optimum - CPLEX's| / max(|.|)`.
    pub cplex_diff: Option<f64>,
    /// `|optimum - SCIP's| / max(|.|)`.
    pub scip_diff: Option<f64>,
}

impl CompareRow {
    /// The row of one planner, on wall clock (`cpu` false) or CPU time.
    pub fn new(
        name: &str,
        ours_s: f64,
        optimum: Option<f64>,
        other: &OtherSolvers,
        cpu: bool,
    ) -> Self {
        let pick = |o: &Other| if cpu { o.cpu_s } else { o.wall_s };
        let diff = |o: &Other| Some(rel_diff(optimum?, o.objective?));
        CompareRow {
            name: name.to_string(),
            ours_s,
            cplex_s: pick(&other.cplex),
            scip_s: pick(&other.scip),
            cplex_diff: diff(&other.cplex),
            scip_diff: diff(&other.scip),
        }
    }

    /// Whether an optimum differs from riskcone's by more than [`REL_GAP`] (relative).
    pub fn flagged(&self) -> bool {
        [self.cplex_diff, self.scip_diff]
            .iter()
            .flatten()
            .any(|d| *d > REL_GAP)
    }

    /// The cells of [`COMPARE_HEADERS`].
    pub fn cells(&self) -> Vec<String> {
        let opt_ms = |s: Option<f64>| s.map_or("n/a".into(), ms);
        let ratio = |s: Option<f64>| s.map_or("n/a".into(), |s| format!("{:.1}x", s / self.ours_s));
        let diff = |d: Option<f64>| {
            d.map_or("n/a".into(), |d| {
                format!("{d:.1e}{}", if d > REL_GAP { " (!)" } else { "" })
            })
        };
        vec![
            self.name.clone(),
            ms(self.ours_s),
            opt_ms(self.cplex_s),
            opt_ms(self.scip_s),
            ratio(self.cplex_s),
            ratio(self.scip_s),
            diff(self.cplex_diff),
            diff(self.scip_diff),
        ]
    }
}

/// Columns of the comparison table.
pub const COMPARE_HEADERS: [&str; 8] = [
    "planner",
    "riskcone ms",
    "CPLEX ms",
    "SCIP ms",
    "CPLEX/riskcone",
    "SCIP/riskcone",
    "optimum diff CPLEX",
    "optimum diff SCIP",
];

/// Decade ticks from `10^lo` to `10^hi` seconds: (log10 value, label such as `10 ms`).
pub fn decade_ticks(lo: i32, hi: i32) -> Vec<(f64, String)> {
    (lo..=hi)
        .map(|e| {
            let label = match e {
                e if e < -3 => format!("1e{e} s"),
                -3 => "1 ms".to_string(),
                -2 => "10 ms".to_string(),
                -1 => "100 ms".to_string(),
                0 => "1 s".to_string(),
                1 => "10 s".to_string(),
                2 => "100 s".to_string(),
                e => format!("1e{e} s"),
            };
            (f64::from(e), label)
        })
        .collect()
}

/// Colours of chart lines.
pub const COLOURS: [&str; 8] = [
    "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#17becf", "#000000",
];

/// One line of a chart: label, points `(x, y)` with `y` already on the chart's scale, and a
/// colour and width.
#[derive(Debug, Clone)]
pub struct Line {
    /// Legend text.
    pub label: String,
    /// Points.
    pub points: Vec<Vector2<f64>>,
    /// Hollow markers at these points (runs stopped by the limit).
    pub open: Vec<Vector2<f64>>,
    /// Stroke.
    pub colour: &'static str,
    /// Stroke width.
    pub width: f64,
    /// Dots at the points.
    pub dots: bool,
}

/// A chart whose y axis is log10 of a quantity: frame, x ticks at `x_ticks` (labelled by
/// `x_label`), y ticks from `y_ticks` (log10 value, label), lines, legend and title. The text
/// the canvas API does not draw (tick labels) is added to the finished SVG.
pub fn log_chart(
    title: &str,
    labels: (&str, &str),
    x_range: (f64, f64),
    x_ticks: &[(f64, String)],
    y_ticks: &[(f64, String)],
    lines: &[Line],
) -> String {
    let (w, h, right) = (760.0, 460.0, 190.0);
    let y_lo = y_ticks.first().map_or(0.0, |t| t.0);
    let y_hi = y_ticks.last().map_or(1.0, |t| t.0);
    let mut c = Canvas::chart(x_range, (y_lo, y_hi), w, h, right, labels);
    let grid = Style::stroke("#ddd", 0.6);
    let frame = Style::stroke("#444", 1.0);
    let (x0, x1) = x_range;
    c.polyline(
        &[
            Vector2::new(x0, y_lo),
            Vector2::new(x1, y_lo),
            Vector2::new(x1, y_hi),
            Vector2::new(x0, y_hi),
            Vector2::new(x0, y_lo),
        ],
        &frame,
    );
    let mut text = String::new();
    let mut label = |c: &Canvas, p: Vector2<f64>, dx: f64, dy: f64, anchor: &str, s: &str| {
        let (x, y) = c.px(&p);
        let _ = writeln!(
            text,
            r#"<text x="{:.1}" y="{:.1}" font-family="sans-serif" font-size="11" text-anchor="{anchor}">{}</text>"#,
            x + dx,
            y + dy,
            s.replace('&', "&amp;").replace('<', "&lt;")
        );
    };
    for (v, s) in y_ticks {
        c.polyline(&[Vector2::new(x0, *v), Vector2::new(x1, *v)], &grid);
        label(&c, Vector2::new(x0, *v), -6.0, 4.0, "end", s);
    }
    for (v, s) in x_ticks {
        c.polyline(&[Vector2::new(*v, y_lo), Vector2::new(*v, y_hi)], &grid);
        label(&c, Vector2::new(*v, y_lo), 0.0, 16.0, "middle", s);
    }
    let (xl, yl) = labels;
    let (cx, _) = c.px(&Vector2::new((x0 + x1) / 2.0, y_lo));
    let (_, cy) = c.px(&Vector2::new(x0, (y_lo + y_hi) / 2.0));
    let _ = writeln!(
        text,
        r#"<text x="{cx:.1}" y="{:.1}" font-family="sans-serif" font-size="13" text-anchor="middle">{xl}</text>"#,
        h - 20.0
    );
    let _ = writeln!(
        text,
        r#"<text x="16" y="{cy:.1}" font-family="sans-serif" font-size="13" text-anchor="middle" transform="rotate(-90 16 {cy:.1})">{yl}</text>"#
    );
    let mut legend = Vec::new();
    for line in lines {
        let style = Style::stroke(line.colour, line.width);
        if line.points.len() > 1 {
            c.polyline(&line.points, &style);
        }
        if line.dots {
            for p in &line.points {
                c.dot(p, 3.0, &Style::fill(line.colour, 1.0));
            }
        }
        for p in &line.open {
            c.dot(p, 4.5, &Style::outline(line.colour, 1.5, 0.0));
        }
        legend.push((line.label.clone(), style));
    }
    c.legend(&legend);
    c.title(title);
    c.finish().replace("</svg>", &format!("{text}</svg>"))
}

/// log10 of `v` clamped to `[lo, hi]` (a chart's y range).
pub fn log_clamped(v: f64, lo: f64, hi: f64) -> f64 {
    if v > 0.0 {
        v.log10().clamp(lo, hi)
    } else {
        lo
    }
}

/// Branch and bound on one instance, with its trace: for the scaling study.
pub fn solve_traced(
    program: &ConeProgram,
    time_limit: Option<f64>,
) -> Result<(riskcone::backends::Solution, Timing), riskcone::backends::SolverError> {
    let (sol, t) = timed_bnb(|| BranchAndBound::new().solve(program, &bnb_options(time_limit)));
    Ok((sol?, t))
}

/// Whether a solve proved optimality.
pub fn proven(status: Status) -> bool {
    status == Status::Optimal
}

/// One bar series of [`bar_chart`]: a legend label, a colour, and per category the bar's
/// height (None: no bar) and the text printed above it.
#[derive(Debug, Clone)]
pub struct Bars {
    /// Legend text.
    pub label: String,
    /// Fill colour.
    pub colour: &'static str,
    /// Per category: height on the chart's linear y scale, and its annotation (one or more
    /// lines, drawn above the bar).
    pub values: Vec<Option<(f64, String)>>,
}

/// A grouped bar chart on a linear y axis from 0 to `y_max`: one group of bars per category
/// (one bar per series, side by side), each bar annotated above, ticks every `y_step`.
pub fn bar_chart(
    title: &str,
    y_label: &str,
    categories: &[String],
    series: &[Bars],
    y_max: f64,
    y_step: f64,
) -> String {
    let (w, h, right) = (760.0, 460.0, 190.0);
    let groups = categories.len().max(1) as f64;
    let mut c = Canvas::chart((0.0, groups), (0.0, y_max), w, h, right, ("", y_label));
    let grid = Style::stroke("#ddd", 0.6);
    let frame = Style::stroke("#444", 1.0);
    let mut text = String::new();
    let mut label = |c: &Canvas, p: Vector2<f64>, dy: f64, anchor: &str, size: f64, s: &str| {
        let (x, y) = c.px(&p);
        let _ = writeln!(
            text,
            r#"<text x="{x:.1}" y="{:.1}" font-family="sans-serif" font-size="{size}" text-anchor="{anchor}">{}</text>"#,
            y + dy,
            s.replace('&', "&amp;").replace('<', "&lt;")
        );
    };
    let mut tick = 0.0;
    while tick <= y_max + 1e-9 {
        c.polyline(
            &[Vector2::new(0.0, tick), Vector2::new(groups, tick)],
            &grid,
        );
        label(
            &c,
            Vector2::new(0.0, tick),
            4.0,
            "end",
            11.0,
            &format!("{tick} "),
        );
        tick += y_step;
    }
    let width = 0.8 / series.len().max(1) as f64;
    for (g, name) in categories.iter().enumerate() {
        label(
            &c,
            Vector2::new(g as f64 + 0.5, 0.0),
            18.0,
            "middle",
            13.0,
            name,
        );
        for (s, bars) in series.iter().enumerate() {
            let Some(Some((v, note))) = bars.values.get(g) else {
                continue;
            };
            let x0 = g as f64 + 0.1 + s as f64 * width;
            let top = v.clamp(0.0, y_max);
            c.polygon(
                &[
                    Vector2::new(x0, 0.0),
                    Vector2::new(x0 + width, 0.0),
                    Vector2::new(x0 + width, top),
                    Vector2::new(x0, top),
                ],
                &Style::fill(bars.colour, 0.85),
            );
            // Lines stacked upwards from the bar's top, the first line lowest.
            for (i, line) in note.lines().enumerate() {
                let dy = -4.0 - 12.0 * (note.lines().count() - 1 - i) as f64;
                label(
                    &c,
                    Vector2::new(x0 + width / 2.0, top),
                    dy,
                    "middle",
                    10.0,
                    line,
                );
            }
        }
    }
    c.polyline(
        &[
            Vector2::new(0.0, y_max),
            Vector2::new(0.0, 0.0),
            Vector2::new(groups, 0.0),
        ],
        &frame,
    );
    let (_, cy) = c.px(&Vector2::new(0.0, y_max / 2.0));
    let _ = writeln!(
        text,
        r#"<text x="16" y="{cy:.1}" font-family="sans-serif" font-size="13" text-anchor="middle" transform="rotate(-90 16 {cy:.1})">{y_label}</text>"#
    );
    let legend: Vec<(String, Style)> = series
        .iter()
        .map(|b| (b.label.clone(), Style::fill(b.colour, 0.85)))
        .collect();
    c.legend(&legend);
    c.title(title);
    c.finish().replace("</svg>", &format!("{text}</svg>"))
}

//! How the cost of proven optimality grows: synthetic scenes over a grid of horizons T and
//! numbers of other vehicles J (each with up to `--max-modes` modes), one planner, branch and
//! bound to relative gap 1e-6 (one thread) under a time limit. Prints a table per (T, J):
//! binaries and rows after presolve, median nodes, median time to proven optimality over the
//! seeds (or "> limit" with the final gap), median compile time; draws the median time against
//! T (log scale, one line per J) and the anytime behaviour (incumbent and bound against the
//! final incumbent, over time, from `SolveStats::trace`) of the runs stopped by the limit, or
//! of the slowest runs when none was.
//!
//! ```text
//! cargo run --release --example scaling -- [--horizons 8,12,16,20] [--obstacles 2,4,6]
//!     [--max-modes 3] [--seeds 0,1,2] [--time-limit 30] [--method mta]
//!     [--disjunction big-m|hull] [--svg docs/scaling.svg] [--anytime-svg docs/anytime.svg] [--json FILE] [--quick]
//! ```
//!
//! `--quick`: horizons 8,12, obstacles 2,4, seeds 0,1, time limit 10 s (a few minutes).
//! The default grid stays under about 20 minutes (36 runs of at most 30 s each).

#[path = "bench_util/mod.rs"]
mod bench_util;

use std::path::PathBuf;

use bench_util::{
    decade_ticks, log_chart, log_clamped, median_finished, ms, summarize, table, Line, COLOURS,
};
use clap::Parser;
use nalgebra::Vector2;
use riskcone::backends::{Progress, Status};
use riskcone::cli::plan::MethodArg;
use riskcone::dsl::Disjunction;
use riskcone::planners::{self, Method, PlannerOptions};
use riskcone::scene::synthetic::{self, SyntheticOptions};
use serde_json::json;

#[derive(Parser, Debug)]
#[command(about = "Nodes and time to proven optimality over horizon and number of obstacles")]
struct Args {
    /// Horizons T (steps of 0.5 s).
    #[arg(long, default_value = "8,12,16,20")]
    horizons: String,
    /// Numbers of other vehicles J (2 to 6).
    #[arg(long, default_value = "2,4,6")]
    obstacles: String,
    /// Modes per vehicle at most (1 to 3).
    #[arg(long, default_value_t = 3)]
    max_modes: usize,
    /// Seeds of the synthetic scenes of each (T, J).
    #[arg(long, default_value = "0,1,2")]
    seeds: String,
    /// Time limit of each branch and bound, wall-clock seconds.
    #[arg(long, default_value_t = 30.0)]
    time_limit: f64,
    /// The planner.
    #[arg(long, value_enum, default_value_t = MethodArg::Mta)]
    method: MethodArg,
    /// How the avoidance disjunctions are written: `big-m` (the paper's) or `hull`.
    #[arg(long, default_value = "big-m", value_parser = planners::parse_disjunction)]
    disjunction: Disjunction,
    /// The plot of time against T.
    #[arg(long)]
    svg: Option<PathBuf>,
    /// The plot of the anytime behaviour.
    #[arg(long)]
    anytime_svg: Option<PathBuf>,
    /// Every run as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
    /// A small grid (horizons 8,12, obstacles 2,4, seeds 0,1, 10 s limit).
    #[arg(long)]
    quick: bool,
}

/// One solved instance.
struct Run {
    horizon: usize,
    vehicles: usize,
    seed: u64,
    binaries: usize,
    rows: usize,
    compile_s: f64,
    status: String,
    proven: bool,
    nodes: u64,
    cpu_s: f64,
    wall_s: f64,
    objective: Option<f64>,
    gap: Option<f64>,
    trace: Vec<Progress>,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = Args::parse();
    if args.quick {
        args.horizons = "8,12".into();
        args.obstacles = "2,4".into();
        args.seeds = "0,1".into();
        args.time_limit = 10.0;
    }
    let horizons = bench_util::parse_list(&args.horizons)?;
    let vehicles = bench_util::parse_list(&args.obstacles)?;
    let seeds = bench_util::parse_list(&args.seeds)?;
    println!(
        "# scaling: {} ({}) on synthetic scenes, up to {} modes per vehicle, seeds {:?}, relative \
         gap {:.0e}, one thread, time limit {} s (wall); times are CPU of the solving thread",
        Method::from(args.method).paper_name(),
        args.disjunction.name(),
        args.max_modes,
        seeds,
        bench_util::REL_GAP,
        args.time_limit
    );
    let mut runs = Vec::new();
    for &t in &horizons {
        for &j in &vehicles {
            for &seed in &seeds {
                let scene = synthetic::generate(
                    seed,
                    &SyntheticOptions {
                        vehicles: j as usize,
                        horizon: t as usize,
                        max_modes: args.max_modes,
                        ..SyntheticOptions::default()
                    },
                )?;
                let options = PlannerOptions {
                    disjunction: args.disjunction,
                    ..PlannerOptions::default()
                };
                let planner = planners::Planner::builder(&scene, Method::from(args.method))
                    .options(&options)
                    .build()?;
                let (sol, timing) =
                    bench_util::solve_traced(&planner.program, Some(args.time_limit))?;
                let run = Run {
                    horizon: t as usize,
                    vehicles: j as usize,
                    seed,
                    binaries: planner.binaries,
                    rows: planner.rows,
                    compile_s: planner.compile_time_s,
                    status: sol.status.as_str().to_string(),
                    proven: bench_util::proven(sol.status),
                    nodes: sol.stats.nodes,
                    cpu_s: timing.cpu_s,
                    wall_s: timing.wall_s,
                    objective: sol.objective,
                    gap: sol.gap,
                    trace: sol.stats.trace,
                };
                println!(
                    "#   T={t:<2} J={j} seed {seed}: {} binaries, {} nodes, {} in {} ms CPU ({} ms wall), gap {}",
                    run.binaries,
                    run.nodes,
                    run.status,
                    ms(run.cpu_s),
                    ms(run.wall_s),
                    run.gap.map_or("n/a".into(), |g| format!("{g:.1e}"))
                );
                runs.push(run);
            }
        }
    }

    let cells = cells(&runs, &horizons, &vehicles);
    println!();
    print!(
        "{}",
        table(
            &TABLE_HEADERS,
            &cells
                .iter()
                .map(|c| c.cells(args.time_limit))
                .collect::<Vec<_>>()
        )
    );

    let infeasible = runs
        .iter()
        .filter(|r| r.status == Status::Infeasible.as_str())
        .count();
    let decided = runs.iter().filter(|r| r.proven).count() + infeasible;
    // Feasible only with a plan in hand: a run stopped without an incumbent is undecided.
    let feasible = runs.iter().filter(|r| r.objective.is_some()).count();
    println!(
        "\n{} of {} runs decided within the limit; {} of {} scenes feasible (a plan found), \
         {} proven infeasible, {} undecided.",
        decided,
        runs.len(),
        feasible,
        runs.len(),
        infeasible,
        runs.len() - feasible - infeasible
    );

    let stopped = stopped_runs(&runs, 12);
    if stopped.is_empty() {
        println!("\nEvery run was decided (proven optimal or infeasible) within the limit.");
    } else {
        println!(
            "\nRuns stopped by the time limit (the largest {}):\n",
            stopped.len()
        );
        print!(
            "{}",
            table(
                &ANYTIME_HEADERS,
                &stopped.iter().map(|r| anytime_cells(r)).collect::<Vec<_>>()
            )
        );
    }
    let chosen = plotted_runs(&runs, 4);

    if let Some(file) = &args.svg {
        std::fs::write(
            file,
            time_svg(
                &cells,
                &vehicles,
                args.time_limit,
                Method::from(args.method),
            ),
        )?;
        println!("\nwrote {}", file.display());
    }
    if let Some(file) = &args.anytime_svg {
        std::fs::write(
            file,
            anytime_svg(&chosen, args.time_limit, Method::from(args.method)),
        )?;
        println!("wrote {}", file.display());
    }
    if let Some(file) = &args.json {
        let doc = json!({
            "method": Method::from(args.method).paper_name(),
            "disjunction": args.disjunction.name(),
            "max_modes": args.max_modes,
            "time_limit_s": args.time_limit,
            "rel_gap": bench_util::REL_GAP,
            "runs": runs.iter().map(|r| json!({
                "horizon": r.horizon, "vehicles": r.vehicles, "seed": r.seed,
                "binaries": r.binaries, "rows": r.rows, "compile_s": r.compile_s,
                "status": r.status, "nodes": r.nodes, "cpu_s": r.cpu_s, "wall_s": r.wall_s,
                "objective": r.objective, "gap": r.gap,
                "trace": r.trace.iter().map(|p| json!({
                    "time_s": p.time_s, "nodes": p.nodes, "incumbent": p.incumbent,
                    "bound": p.bound, "gap": p.gap,
                })).collect::<Vec<_>>(),
            })).collect::<Vec<_>>(),
        });
        std::fs::write(file, serde_json::to_string_pretty(&doc)?)?;
        println!("wrote {}", file.display());
    }
    Ok(())
}

const TABLE_HEADERS: [&str; 9] = [
    "T",
    "J",
    "binaries",
    "rows",
    "median nodes",
    "median time to optimality",
    "proven",
    "median compile ms",
    "median CPU / wall ms, all runs",
];

/// The runs of one (T, J).
struct Cell {
    horizon: usize,
    vehicles: usize,
    binaries: Vec<usize>,
    rows: Vec<usize>,
    nodes: Vec<u64>,
    /// CPU seconds of the proven runs, None for the others.
    times: Vec<Option<f64>>,
    wall: Vec<f64>,
    cpu: Vec<f64>,
    gaps: Vec<f64>,
    compile: Vec<f64>,
    /// Runs proven infeasible (no plan exists: the scene leaves no room at this horizon).
    infeasible: usize,
}

fn cells(runs: &[Run], horizons: &[u64], vehicles: &[u64]) -> Vec<Cell> {
    let mut out = Vec::new();
    for &t in horizons {
        for &j in vehicles {
            let rs: Vec<&Run> = runs
                .iter()
                .filter(|r| r.horizon == t as usize && r.vehicles == j as usize)
                .collect();
            out.push(Cell {
                horizon: t as usize,
                vehicles: j as usize,
                binaries: rs.iter().map(|r| r.binaries).collect(),
                rows: rs.iter().map(|r| r.rows).collect(),
                nodes: rs.iter().map(|r| r.nodes).collect(),
                times: rs.iter().map(|r| r.proven.then_some(r.cpu_s)).collect(),
                wall: rs.iter().map(|r| r.wall_s).collect(),
                cpu: rs.iter().map(|r| r.cpu_s).collect(),
                gaps: rs
                    .iter()
                    .filter(|r| !r.proven && r.status != "infeasible")
                    .map(|r| r.gap.unwrap_or(f64::INFINITY))
                    .collect(),
                compile: rs.iter().map(|r| r.compile_s).collect(),
                infeasible: rs.iter().filter(|r| r.status == "infeasible").count(),
            });
        }
    }
    out
}

fn med_usize(v: &[usize]) -> String {
    summarize(&v.iter().map(|&x| x as f64).collect::<Vec<_>>())
        .map_or("n/a".into(), |s| format!("{:.0}", s.median))
}

impl Cell {
    /// Median CPU seconds to proven optimality, None when the median run hit the limit.
    fn median_time(&self) -> Option<f64> {
        median_finished(&self.times)
    }

    fn cells(&self, limit: f64) -> Vec<String> {
        let time = match self.median_time() {
            Some(t) => format!("{} ms", ms(t)),
            // Every run that is not proven optimal is proven infeasible: the median over the
            // optimal ones, or "infeasible" when there are none.
            None if self.gaps.is_empty() => {
                let done: Vec<f64> = self.times.iter().flatten().copied().collect();
                summarize(&done).map_or("infeasible".to_string(), |s| {
                    format!("{} ms (the optimal runs)", ms(s.median))
                })
            }
            None => {
                let gap =
                    summarize(&self.gaps).map_or("n/a".into(), |s| format!("{:.1e}", s.median));
                if gap == "inf" {
                    format!("> {limit} s (no incumbent)")
                } else {
                    format!("> {limit} s (gap {gap})")
                }
            }
        };
        vec![
            self.horizon.to_string(),
            self.vehicles.to_string(),
            med_usize(&self.binaries),
            med_usize(&self.rows),
            med_usize(&self.nodes.iter().map(|&n| n as usize).collect::<Vec<_>>()),
            time,
            format!(
                "{}/{}{}",
                self.times.iter().filter(|t| t.is_some()).count(),
                self.times.len(),
                if self.infeasible > 0 {
                    format!(" (+{} infeasible)", self.infeasible)
                } else {
                    String::new()
                }
            ),
            summarize(&self.compile).map_or("n/a".into(), |s| ms(s.median)),
            format!(
                "{} / {}",
                summarize(&self.cpu).map_or("n/a".into(), |s| ms(s.median)),
                summarize(&self.wall).map_or("n/a".into(), |s| ms(s.median))
            ),
        ]
    }
}

/// Runs stopped by the limit, the largest (binaries, then wall time) first; at most `k`.
fn stopped_runs(runs: &[Run], k: usize) -> Vec<&Run> {
    // Proven infeasible runs are decided, not stopped.
    let mut out: Vec<&Run> = runs
        .iter()
        .filter(|r| !r.proven && r.status != Status::Infeasible.as_str())
        .collect();
    out.sort_by(|a, b| {
        (b.binaries, b.wall_s)
            .partial_cmp(&(a.binaries, a.wall_s))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    out.truncate(k);
    out
}

/// The runs whose anytime curves are drawn (at most `k`): the largest stopped runs that found
/// an incumbent (the curves are relative to it), then the slowest proven runs.
fn plotted_runs(runs: &[Run], k: usize) -> Vec<&Run> {
    let mut out: Vec<&Run> = stopped_runs(runs, runs.len())
        .into_iter()
        .filter(|r| r.objective.is_some())
        .take(k.saturating_sub(1).max(1))
        .collect();
    let mut proven: Vec<&Run> = runs.iter().filter(|r| r.proven).collect();
    proven.sort_by(|a, b| b.wall_s.total_cmp(&a.wall_s));
    let room = k.saturating_sub(out.len());
    out.extend(proven.into_iter().take(room));
    out
}

/// A trace point: wall seconds, incumbent gap, bound gap.
type GapPoint = (f64, Option<f64>, Option<f64>);

/// Gaps of the incumbent and of the bound against the final incumbent `f` (the planners
/// minimise): `(incumbent - f) / |f|` and `(f - bound) / |f|` at each trace point.
fn trace_gaps(trace: &[Progress], f: f64) -> Vec<GapPoint> {
    if !f.is_finite() {
        return Vec::new();
    }
    let scale = f.abs().max(1e-10);
    trace
        .iter()
        .map(|p| {
            (
                p.time_s,
                p.incumbent.map(|i| ((i - f) / scale).max(0.0)),
                p.bound.map(|b| ((f - b) / scale).max(0.0)),
            )
        })
        .collect()
}

const ANYTIME_HEADERS: [&str; 7] = [
    "instance",
    "binaries",
    "first incumbent at s",
    "gap <= 1e-2 at s",
    "gap at the limit",
    "nodes",
    "CPU s in the limit",
];

fn anytime_cells(r: &Run) -> Vec<String> {
    let f = r.objective.unwrap_or(f64::NAN);
    let gaps = trace_gaps(&r.trace, f);
    let first = gaps.iter().find(|g| g.1.is_some()).map(|g| g.0);
    let close = r
        .trace
        .iter()
        .find(|p| p.gap.is_some_and(|g| g <= 1e-2))
        .map(|p| p.time_s);
    let s = |t: Option<f64>| t.map_or("n/a".into(), |t| format!("{t:.2}"));
    vec![
        format!("T={} J={} seed {}", r.horizon, r.vehicles, r.seed),
        r.binaries.to_string(),
        s(first),
        s(close),
        if r.status == "infeasible" {
            "proven infeasible".into()
        } else {
            r.gap.map_or("no incumbent".into(), |g| format!("{g:.1e}"))
        },
        r.nodes.to_string(),
        format!("{:.2}", r.cpu_s),
    ]
}

fn time_svg(cells: &[Cell], vehicles: &[u64], limit: f64, method: Method) -> String {
    let finite: Vec<f64> = cells.iter().filter_map(Cell::median_time).collect();
    let lo = finite.iter().fold(limit, |a, &b| a.min(b)).log10().floor() as i32;
    let hi = limit.log10().ceil() as i32;
    let lo = lo.min(hi - 2);
    let ticks = decade_ticks(lo, hi);
    let (ylo, yhi) = (f64::from(lo), f64::from(hi));
    let horizons: Vec<usize> = {
        let mut h: Vec<usize> = cells.iter().map(|c| c.horizon).collect();
        h.dedup();
        h
    };
    let x0 = *horizons.first().unwrap_or(&0) as f64 - 2.0;
    let x1 = *horizons.last().unwrap_or(&1) as f64 + 2.0;
    let lines: Vec<Line> = vehicles
        .iter()
        .enumerate()
        .map(|(k, &j)| {
            let mine: Vec<&Cell> = cells.iter().filter(|c| c.vehicles == j as usize).collect();
            Line {
                label: format!("J = {j} vehicles"),
                points: mine
                    .iter()
                    .filter_map(|c| {
                        c.median_time()
                            .map(|t| Vector2::new(c.horizon as f64, log_clamped(t, ylo, yhi)))
                    })
                    .collect(),
                open: mine
                    .iter()
                    .filter(|c| c.median_time().is_none())
                    .map(|c| {
                        let dx = (k as f64 - (vehicles.len() as f64 - 1.0) / 2.0) * 0.25;
                        Vector2::new(c.horizon as f64 + dx, yhi)
                    })
                    .collect(),
                colour: COLOURS[k % COLOURS.len()],
                width: 2.0,
                dots: true,
            }
        })
        .collect();
    let x_ticks: Vec<(f64, String)> = horizons
        .iter()
        .map(|&h| (h as f64, h.to_string()))
        .collect();
    log_chart(
        &format!(
            "{}: median CPU time to gap 1e-6 (open: {limit} s limit hit)",
            method.paper_name()
        ),
        ("horizon T (steps of 0.5 s)", "CPU time (log scale)"),
        (x0, x1),
        &x_ticks,
        &ticks,
        &lines,
    )
}

fn anytime_svg(runs: &[&Run], limit: f64, method: Method) -> String {
    let (ylo, yhi) = (-7.0, 1.0);
    let t_max = runs
        .iter()
        .flat_map(|r| r.trace.iter().map(|p| p.time_s))
        .fold(0.0_f64, f64::max)
        .max(1e-3)
        .min(limit * 1.05);
    let mut lines = Vec::new();
    for (k, r) in runs.iter().enumerate() {
        let colour = COLOURS[k % COLOURS.len()];
        let f = r.objective.unwrap_or(f64::NAN);
        let gaps = trace_gaps(&r.trace, f);
        // Piecewise constant between trace points.
        let steps = |pick: fn(&GapPoint) -> Option<f64>| {
            let mut pts: Vec<Vector2<f64>> = Vec::new();
            for g in &gaps {
                if let Some(v) = pick(g) {
                    let y = log_clamped(v, ylo, yhi);
                    if let Some(last) = pts.last().copied() {
                        pts.push(Vector2::new(g.0, last.y));
                    }
                    pts.push(Vector2::new(g.0, y));
                }
            }
            pts
        };
        let name = format!("T={} J={} s{}", r.horizon, r.vehicles, r.seed);
        lines.push(Line {
            label: format!("{name} incumbent"),
            points: steps(|g| g.1),
            open: Vec::new(),
            colour,
            width: 2.5,
            dots: false,
        });
        lines.push(Line {
            label: format!("{name} bound"),
            points: steps(|g| g.2),
            open: Vec::new(),
            colour,
            width: 1.0,
            dots: false,
        });
    }
    let y_ticks: Vec<(f64, String)> = (-7..=1)
        .map(|e| {
            (
                f64::from(e),
                if e == -7 {
                    "<= 1e-7".to_string()
                } else {
                    format!("1e{e}")
                },
            )
        })
        .collect();
    let step = if t_max > 20.0 {
        5.0
    } else if t_max > 5.0 {
        2.0
    } else if t_max > 1.0 {
        0.5
    } else {
        0.1
    };
    let x_ticks: Vec<(f64, String)> = (0..)
        .map(|i| i as f64 * step)
        .take_while(|&t| t <= t_max)
        .map(|t| (t, format!("{t}")))
        .collect();
    log_chart(
        &format!(
            "{}: anytime behaviour (thick: incumbent, thin: bound)",
            method.paper_name()
        ),
        (
            "wall-clock time (s)",
            "gap to the final incumbent, relative",
        ),
        (0.0, t_max),
        &x_ticks,
        &y_ticks,
        &lines,
    )
}

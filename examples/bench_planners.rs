//! The speed figures of issue #7: per planner, medians (min-max) of building and compiling the
//! model (the avoidance events, i.e. face samples and their moments, measured alone too), one
//! root relaxation (Clarabel on the continuous relaxation), and branch and bound to relative
//! gap 1e-6 (one thread), with nodes and the optimum; Monte Carlo validation time of the
//! scene-1 plans (1e5 draws per obstacle, mode and step); and with `--compare` the same
//! programs, exported as CBF, solved by CPLEX and SCIP (one thread each, relative gap 1e-6,
//! `benches/compare_solvers.py`) in the same run, as ratios.
//!
//! Each planner is measured once per formulation of its avoidance disjunctions
//! (`--disjunction big-m,hull`: the paper's Big-M rows and the convex hull).
//!
//! ```text
//! cargo run --release --example bench_planners -- [--repeat 11] [--scene FILE]
//!     [--synthetic 0,1] [--disjunction big-m,hull] [--compare] [--compare-repeat 3]
//!     [--no-mc] [--json FILE]
//! ```
//!
//! Scene 1 comes from `--scene`, else `RISKCONE_SCENE1`, else `../shared/data/lcss_scene1.json`
//! (skipped with a note when absent). Times are given as CPU time of the measuring thread
//! (fair on a machine shared with other work; the solvers here are single-threaded) and as
//! wall clock; the Monte Carlo check runs on all cores and reports wall clock and process CPU.

#[path = "bench_util/mod.rs"]
mod bench_util;

use std::path::{Path, PathBuf};

use bench_util::{
    bar_chart, ms, ms_range, summary_of, table, timed_process, Bars, CompareRow, PlannerFigures,
    Timing, COLOURS, COMPARE_HEADERS,
};
use clap::Parser;
use riskcone::dsl::Disjunction;
use riskcone::planners::montecarlo::{self, McOptions};
use riskcone::planners::{parse_disjunction, Method};
use riskcone::scene::{synthetic, Scene};
use serde_json::json;

#[derive(Parser, Debug)]
#[command(about = "Medians of compile, root relaxation and branch and bound per planner")]
struct Args {
    /// Repeats of every riskcone measurement.
    #[arg(long, default_value_t = 11)]
    repeat: usize,
    /// Scene 1 (default: RISKCONE_SCENE1 or ../shared/data/lcss_scene1.json).
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Seeds of synthetic scenes (default options: 3 vehicles, horizon 8, up to 3 modes);
    /// `none` for none.
    #[arg(long, default_value = "0,1")]
    synthetic: String,
    /// Also solve the programs with CPLEX and SCIP (benches/compare_solvers.py).
    #[arg(long)]
    compare: bool,
    /// Repeats of every CPLEX and SCIP solve.
    #[arg(long, default_value_t = 3)]
    compare_repeat: usize,
    /// Compare the synthetic programs too (scene 1 only by default).
    #[arg(long)]
    compare_synthetic: bool,
    /// Skip the Monte Carlo timing.
    #[arg(long)]
    no_mc: bool,
    /// Include the scenario planner (Ahn et al.).
    #[arg(long)]
    scenario: bool,
    /// Branch-and-bound threads (1: the single-thread figures; `riskcone plan` uses all
    /// cores, at most 4). With more than one, compare the wall-clock table.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// The disjunction formulations to measure, comma-separated (`big-m`, the paper's, and
    /// `hull`, the convex hull): each planner once per formulation.
    #[arg(long, default_value = "big-m,hull")]
    disjunction: String,
    /// Write every figure to this JSON file.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Draw scene 1's root gap (optimum minus root relaxation, % of the optimum) and node
    /// counts per planner and formulation to this SVG (the README's picture).
    #[arg(long)]
    gap_svg: Option<PathBuf>,
}

fn cpu(t: &Timing) -> f64 {
    t.cpu_s
}

fn wall(t: &Timing) -> f64 {
    t.wall_s
}

fn timing_json(t: &[Timing]) -> serde_json::Value {
    let s = |f: fn(&Timing) -> f64| {
        summary_of(t, f).map(|s| json!({"median": s.median, "min": s.min, "max": s.max}))
    };
    json!({"cpu_s": s(cpu), "wall_s": s(wall)})
}

fn figures_json(f: &PlannerFigures) -> serde_json::Value {
    json!({
        "scene": f.scene,
        "method": f.method.paper_name(),
        "disjunction": f.disjunction.name(),
        "binaries": f.planner.binaries,
        "rows": f.planner.rows,
        "columns": f.planner.program.n,
        "events": timing_json(&f.events),
        "build": timing_json(&f.build),
        "root_relaxation": timing_json(&f.root),
        "branch_and_bound": timing_json(&f.bnb),
        "nodes": f.plan.nodes,
        "status": f.plan.status,
        "optimum": f.optimum(),
        "root_objective": f.root_objective,
    })
}

/// The per-planner table of one scene.
fn planner_rows(figs: &[PlannerFigures]) -> Vec<Vec<String>> {
    let cell = |t: &[Timing], f: fn(&Timing) -> f64| {
        summary_of(t, f).map_or("n/a".into(), |s| ms_range(&s))
    };
    let med = |t: &[Timing], f: fn(&Timing) -> f64| {
        summary_of(t, f).map_or("n/a".into(), |s| ms(s.median))
    };
    figs.iter()
        .map(|f| {
            vec![
                f.name(),
                format!("{}/{}", f.planner.binaries, f.planner.rows),
                cell(&f.events, cpu),
                cell(&f.build, cpu),
                cell(&f.root, cpu),
                cell(&f.bnb, cpu),
                med(&f.bnb, wall),
                f.plan.nodes.to_string(),
                f.optimum()
                    .map_or(format!("({})", f.plan.status), |o| format!("{o:.9}")),
                f.root_objective.map_or("n/a".into(), |o| format!("{o:.6}")),
            ]
        })
        .collect()
}

const PLANNER_HEADERS: [&str; 10] = [
    "planner",
    "binaries/rows",
    "events ms",
    "build+compile ms",
    "root relaxation ms",
    "B&B ms",
    "B&B wall ms",
    "nodes",
    "optimum",
    "root bound",
];

fn machine_note() -> String {
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    format!(
        "{cores} cores, load average {} (1, 5, 15 min){}",
        load.split_whitespace()
            .take(3)
            .collect::<Vec<_>>()
            .join(" "),
        if cfg!(debug_assertions) {
            "; DEBUG BUILD: run with --release for meaningful figures"
        } else {
            ""
        }
    )
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    bench_util::set_threads(args.threads);
    let seeds = bench_util::parse_list(&args.synthetic)?;
    let disjunctions = args
        .disjunction
        .split(',')
        .map(|d| parse_disjunction(d.trim()))
        .collect::<Result<Vec<_>, _>>()?;
    let mut methods = vec![Method::Mta, Method::Mra, Method::Cvar, Method::Cvarr];
    if args.scenario {
        methods.push(Method::Scenario);
    }
    println!("# bench_planners: {}", machine_note());
    println!(
        "# medians (min-max) over {} repeats, CPU ms of the measuring thread unless marked wall; \
         B&B: relative gap {:.0e}, one thread",
        args.repeat,
        bench_util::REL_GAP
    );

    let mut scenes: Vec<(String, Scene, bool)> = Vec::new();
    let path = args.scene.clone().unwrap_or_else(Scene::scene1_path);
    match Scene::load(&path) {
        Ok(s) => scenes.push(("scene 1".to_string(), s, true)),
        Err(e) => println!("\n(scene 1 skipped: {}: {e})", path.display()),
    }
    for seed in &seeds {
        let s = synthetic::generate(*seed, &synthetic::SyntheticOptions::default())?;
        scenes.push((format!("synthetic {seed}"), s, false));
    }

    let mut all: Vec<PlannerFigures> = Vec::new();
    let mut mc_json = Vec::new();
    for (label, scene, is_scene1) in &scenes {
        let samples: usize = scene
            .obstacles
            .iter()
            .flat_map(|o| o.modes.iter().map(|m| m.samples))
            .sum();
        println!(
            "\n## {label}: {} obstacles, horizon {}, modes {:?}, {samples} sampled trajectories\n",
            scene.obstacles.len(),
            scene.horizon,
            scene.mode_counts()
        );
        let mut figs = Vec::new();
        for &disjunction in &disjunctions {
            for &method in &methods {
                figs.push(bench_util::measure_planner(
                    label,
                    scene,
                    method,
                    disjunction,
                    args.repeat,
                )?);
            }
        }
        print!("{}", table(&PLANNER_HEADERS, &planner_rows(&figs)));
        if *is_scene1 && !args.no_mc {
            mc_json.push(monte_carlo(scene, &figs, args.repeat.min(3))?);
        }
        all.extend(figs);
    }

    if let Some(file) = &args.gap_svg {
        let scene1: Vec<&PlannerFigures> = all.iter().filter(|f| f.scene == "scene 1").collect();
        if scene1.is_empty() {
            println!("\n(root-gap chart skipped: scene 1 not loaded)");
        } else {
            std::fs::write(file, root_gap_chart(&scene1, &methods, &disjunctions))?;
            println!("\nwrote {}", file.display());
        }
    }

    let mut compare_json = serde_json::Value::Null;
    if args.compare {
        let chosen: Vec<&PlannerFigures> = all
            .iter()
            .filter(|f| args.compare_synthetic || f.scene == "scene 1")
            .collect();
        compare_json = compare(&chosen, args.compare_repeat)?;
    }

    if let Some(file) = &args.json {
        let doc = json!({
            "machine": machine_note(),
            "repeat": args.repeat,
            "rel_gap": bench_util::REL_GAP,
            "planners": all.iter().map(figures_json).collect::<Vec<_>>(),
            "monte_carlo": mc_json,
            "compare": compare_json,
        });
        std::fs::write(file, serde_json::to_string_pretty(&doc)?)?;
        println!("\nwrote {}", file.display());
    }
    Ok(())
}

/// Root gap `(optimum - root relaxation) / |optimum|` in percent, one bar per formulation and
/// planner, annotated with the gap and the branch-and-bound nodes.
fn root_gap_chart(
    figs: &[&PlannerFigures],
    methods: &[Method],
    disjunctions: &[Disjunction],
) -> String {
    let categories: Vec<String> = methods.iter().map(|m| m.paper_name().to_string()).collect();
    let gap = |f: &PlannerFigures| match (f.optimum(), f.root_objective) {
        (Some(o), Some(r)) if o != 0.0 => Some(100.0 * (o - r) / o.abs()),
        _ => None,
    };
    let series: Vec<Bars> = disjunctions
        .iter()
        .zip(COLOURS)
        .map(|(&d, colour)| Bars {
            label: match d {
                Disjunction::BigM => "Big-M (paper)".to_string(),
                d => d.name().to_string(),
            },
            colour,
            values: methods
                .iter()
                .map(|&m| {
                    let f = figs.iter().find(|f| f.method == m && f.disjunction == d)?;
                    let g = gap(f)?;
                    Some((g, format!("{g:.0}%\n{} nodes", f.plan.nodes)))
                })
                .collect(),
        })
        .collect();
    let top = series
        .iter()
        .flat_map(|s| s.values.iter().flatten().map(|v| v.0))
        .fold(10.0_f64, f64::max);
    let y_max = (top / 10.0).ceil() * 10.0 + 10.0;
    bar_chart(
        "Scene 1: root gap and branch-and-bound nodes by formulation",
        "root gap, % of |optimum|",
        &categories,
        &series,
        y_max,
        10.0,
    )
}

/// Times the Monte Carlo validation of the scene's plans: the fitted face Gaussians (once per
/// scene), then VRate and the collision probabilities with 1e5 draws.
fn monte_carlo(
    scene: &Scene,
    figs: &[PlannerFigures],
    repeat: usize,
) -> Result<serde_json::Value, Box<dyn std::error::Error>> {
    let options = McOptions::default();
    let (groups, fit) = timed_process(|| montecarlo::face_groups(scene, options.faces));
    let groups = groups?;
    println!(
        "\nMonte Carlo validation, {} draws per obstacle, mode and step ({} groups), all cores; \
         fitting the face Gaussians once: {} ms wall\n",
        options.draws,
        groups.len(),
        ms(fit.wall_s)
    );
    let mut rows = Vec::new();
    let mut out = Vec::new();
    for f in figs {
        if f.plan.trajectory_world.0.is_empty() {
            continue;
        }
        let mut times = Vec::new();
        let mut report = None;
        for _ in 0..repeat.max(1) {
            let (r, t) = timed_process(|| {
                montecarlo::evaluate(scene, &groups, &f.plan.trajectory_world, &options, None)
            });
            report = Some(r?);
            times.push(t);
        }
        let report = report.expect("one repeat");
        let w = summary_of(&times, wall).expect("timings");
        let c = summary_of(&times, cpu).expect("timings");
        rows.push(vec![
            f.method.paper_name().to_string(),
            ms_range(&w),
            ms(c.median),
            format!("{:.3}", report.vrate_percent),
            format!("{:.4}", report.p_collision_fitted),
        ]);
        out.push(json!({
            "method": f.name(),
            "wall_s": w.median, "cpu_s": c.median,
            "vrate_percent": report.vrate_percent,
            "p_collision_fitted": report.p_collision_fitted,
        }));
    }
    print!(
        "{}",
        table(
            &[
                "planner",
                "wall ms",
                "process CPU ms",
                "VRate %",
                "P(collision), fitted"
            ],
            &rows
        )
    );
    Ok(json!({"draws": options.draws, "fit_wall_s": fit.wall_s, "plans": out}))
}

/// Exports the programs as CBF, runs the comparison script once on all of them and prints the
/// CPU and the wall-clock tables.
fn compare(
    figs: &[&PlannerFigures],
    repeat: usize,
) -> Result<serde_json::Value, Box<dyn std::error::Error>> {
    if figs.is_empty() {
        println!("\n(comparison skipped: no programs)");
        return Ok(serde_json::Value::Null);
    }
    let dir = std::env::temp_dir().join(format!("riskcone-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let mut files = Vec::new();
    for f in figs {
        let name = format!(
            "{}_{}.cbf",
            f.scene.replace(' ', "_"),
            f.name().replace(' ', "_").to_lowercase()
        );
        let file = dir.join(name);
        std::fs::write(&file, riskcone::cbf::to_cbf_string(&f.planner.program)?)?;
        files.push(file);
    }
    println!(
        "\n## riskcone ({} thread(s)) vs CPLEX and SCIP (one thread) on the identical programs \
         (CBF in {}), relative gap {:.0e}; CPLEX and SCIP: median of {repeat} solves each\n",
        bench_util::threads(),
        dir.display(),
        bench_util::REL_GAP
    );
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let others = match bench_util::run_compare_script(root, &files, repeat) {
        Ok(o) => o,
        Err(e) => {
            println!("(comparison skipped: {e}; pip install pyscipopt cplex)");
            return Ok(serde_json::Value::Null);
        }
    };
    let mut out = Vec::new();
    for (clock, is_cpu) in [("CPU time", true), ("wall clock", false)] {
        let mut rows = Vec::new();
        let mut flagged = Vec::new();
        for (f, o) in figs.iter().zip(&others) {
            let name = format!("{} {}", f.scene, f.name());
            let ours = summary_of(&f.bnb, if is_cpu { cpu } else { wall }).expect("timings");
            let row = CompareRow::new(&name, ours.median, f.optimum(), o, is_cpu);
            if row.flagged() {
                flagged.push(name.clone());
            }
            rows.push(row.cells());
            if is_cpu {
                out.push(json!({
                    "planner": name,
                    "riskcone_cpu_s": ours.median,
                    "riskcone_wall_s": summary_of(&f.bnb, wall).map(|s| s.median),
                    "riskcone_obj": f.optimum(),
                    "cplex_cpu_s": o.cplex.cpu_s, "cplex_wall_s": o.cplex.wall_s,
                    "cplex_obj": o.cplex.objective, "cplex_status": o.cplex.status,
                    "scip_cpu_s": o.scip.cpu_s, "scip_wall_s": o.scip.wall_s,
                    "scip_obj": o.scip.objective, "scip_status": o.scip.status,
                    "notes": o.notes,
                }));
            }
        }
        println!("{clock}, medians:\n");
        print!("{}", table(&COMPARE_HEADERS, &rows));
        if flagged.is_empty() {
            println!(
                "\nall optima agree to {:.0e} (relative)\n",
                bench_util::REL_GAP
            );
        } else {
            println!(
                "\n(!) optimum differs by more than {:.0e} (relative): {}\n",
                bench_util::REL_GAP,
                flagged.join(", ")
            );
        }
    }
    for o in &others {
        for n in &o.notes {
            println!("note ({}): {n}", o.file);
        }
    }
    Ok(json!(out))
}

//! The cost of building a planner (issue #14, "a lean compile"), per planner: the avoidance
//! events (face moments from the sampled poses, `planners::obstacles::events`), the whole
//! `planners::build`, and the compile of its model alone with Big-M bounds from three sources:
//! LPs solved by Clarabel (`LpBounds`), the same LPs by the compiler's dense simplex with dual
//! certificates (`SimplexBounds`, what a build without a cache uses), and interval
//! propagation. Medians (min-max) over `--repeat` runs, milliseconds, wall
//! clock and CPU (the process's for the events and the build, which may run on several
//! threads; the calling thread's for a compile).
//!
//! ```text
//! cargo run --release --example bench_compile -- [--repeat 9] [--scene FILE] [--synthetic 0,1]
//! ```
//!
//! Only APIs that predate the compiler's reduction chain are used, except `SimplexBounds`
//! (issue #14): without its column the same file measures an older checkout for a
//! before/after comparison.

#[path = "bench_util/mod.rs"]
mod bench_util;

use std::path::PathBuf;

use bench_util::{ms_range, summary_of, table, timed, timed_process, Timing};
use clap::Parser;
use riskcone::backends::LpBounds;
use riskcone::dsl::compile::reachability::IntervalBounds;
use riskcone::dsl::compile::simplex::SimplexBounds;
use riskcone::planners::{self, Method, PlannerOptions};
use riskcone::prelude::VecExpr;
use riskcone::scene::{synthetic, Scene};

#[derive(Parser, Debug)]
#[command(about = "Medians of events, build and compile per planner")]
struct Args {
    /// Repeats of every measurement.
    #[arg(long, default_value_t = 9)]
    repeat: usize,
    /// Scene 1 (default: RISKCONE_SCENE1 or ../shared/data/lcss_scene1.json).
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Seeds of synthetic scenes (default options); `none` for none.
    #[arg(long, default_value = "none")]
    synthetic: String,
}

fn wall(t: &Timing) -> f64 {
    t.wall_s
}

fn cpu(t: &Timing) -> f64 {
    t.cpu_s
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    let mut scenes: Vec<(String, Scene)> = Vec::new();
    let path = args.scene.clone().unwrap_or_else(Scene::scene1_path);
    match Scene::load(&path) {
        Ok(s) => scenes.push(("scene 1".into(), s)),
        Err(e) => println!("(scene 1 skipped: {}: {e})", path.display()),
    }
    for seed in bench_util::parse_list(&args.synthetic)? {
        let s = synthetic::generate(seed, &synthetic::SyntheticOptions::default())?;
        scenes.push((format!("synthetic {seed}"), s));
    }
    println!(
        "# bench_compile: medians (min-max) over {} repeats, ms; {}",
        args.repeat,
        if cfg!(debug_assertions) {
            "DEBUG BUILD: run with --release"
        } else {
            "release build"
        }
    );
    let options = PlannerOptions::default();
    for (label, scene) in &scenes {
        let poses: usize = scene
            .obstacles
            .iter()
            .flat_map(|o| o.modes.iter().map(|m| m.samples))
            .sum::<usize>()
            * scene.horizon;
        println!("\n## {label}: {poses} sampled poses\n");
        let mut rows = Vec::new();
        for method in [Method::Mta, Method::Mra, Method::Cvar, Method::Cvarr] {
            let (mut ev, mut build, mut lp, mut iv) = (vec![], vec![], vec![], vec![]);
            let mut sx = vec![];
            for _ in 0..args.repeat.max(1) {
                let mut model = riskcone::prelude::Model::new();
                let traj = planners::ego::add_ego(&mut model, scene)?;
                let frame = scene.start_frame();
                let q_of = |t: usize| VecExpr::homogeneous(traj.x(t).slice(0..2));
                let (e, t) = timed_process(|| {
                    planners::obstacles::events(scene, method, &options, &frame, q_of)
                });
                e?;
                ev.push(t);
                let (p, t) = timed_process(|| {
                    planners::Planner::builder(scene, method)
                        .options(&options)
                        .build()
                });
                let planner = p?;
                build.push(t);
                let (c, t) = timed(|| planner.model.compile_with(&LpBounds));
                c?;
                lp.push(t);
                let (c, t) = timed(|| planner.model.compile_with(&SimplexBounds));
                c?;
                sx.push(t);
                let (c, t) = timed(|| planner.model.compile_with(&IntervalBounds));
                c?;
                iv.push(t);
            }
            let cell = |t: &[Timing], f: fn(&Timing) -> f64| {
                summary_of(t, f).map_or("n/a".into(), |s| ms_range(&s))
            };
            rows.push(vec![
                method.paper_name().to_string(),
                cell(&ev, wall),
                cell(&ev, cpu),
                cell(&build, wall),
                cell(&build, cpu),
                cell(&lp, cpu),
                cell(&sx, cpu),
                cell(&iv, cpu),
            ]);
        }
        print!(
            "{}",
            table(
                &[
                    "planner",
                    "events wall",
                    "events CPU",
                    "build+compile wall",
                    "build+compile CPU",
                    "compile, LP Big-M",
                    "compile, simplex Big-M",
                    "compile, interval Big-M",
                ],
                &rows
            )
        );
    }
    Ok(())
}

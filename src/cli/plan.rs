//! `riskcone plan`: build and solve one planner of Table I on a scene.

use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};
use riskcone_dsl::planning::FaceConvention;
use riskcone_dsl::risk::MeanBound;

use crate::planners::{
    build, default_solve_options, default_solver, solve, Method, PlanResult, PlannerOptions, QFrame,
};
use crate::scene::{synthetic, Scene};

/// The mean bound of the robust planners, as the command line spells it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MeanBoundArg {
    /// The paper's one-dimensional bound.
    #[value(name = "1d")]
    OneDim,
    /// Lefkopoulos and Schulz's n-dimensional bound (q in world coordinates by default).
    #[value(name = "nd")]
    NDim,
}

impl From<MeanBoundArg> for MeanBound {
    fn from(m: MeanBoundArg) -> Self {
        match m {
            MeanBoundArg::OneDim => MeanBound::OneDim,
            MeanBoundArg::NDim => MeanBound::NDim,
        }
    }
}

/// The face convention, as the command line spells it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FacesArg {
    /// The authors' code (the scene file's `faces` field), which made Table I.
    Authors,
    /// The vehicles' true footprints.
    Footprint,
}

impl From<FacesArg> for FaceConvention {
    fn from(f: FacesArg) -> Self {
        match f {
            FacesArg::Authors => FaceConvention::Authors,
            FacesArg::Footprint => FaceConvention::Footprint,
        }
    }
}

/// Arguments of `riskcone plan`.
#[derive(Debug, Args)]
pub struct PlanArgs {
    /// Scene file in the format of lcss_scene1.json (default: the built-in synthetic scene,
    /// seed 0).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// The planner.
    #[arg(long, value_enum)]
    pub method: Method,
    /// Pool all modes of a vehicle into one Gaussian.
    #[arg(long)]
    pub unimodal: bool,
    /// Mean bound of the robust planners (MRA, CVaRR).
    #[arg(long, value_enum, default_value = "1d")]
    pub mean_bound: MeanBoundArg,
    /// Face convention.
    #[arg(long, value_enum, default_value = "authors")]
    pub faces: FacesArg,
    /// Coordinates of q = [p; 1] (auto: start-centred, world for the nd bound).
    #[arg(long, value_enum, default_value = "auto")]
    pub frame: QFrame,
    /// Relative optimality gap of branch and bound.
    #[arg(long, default_value_t = 1e-6)]
    pub gap: f64,
    /// Time limit in seconds.
    #[arg(long)]
    pub time_limit: Option<f64>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Write the exact program solved in the Conic Benchmark Format.
    #[arg(long)]
    pub cbf: Option<PathBuf>,
    /// Print the cone program with the provenance of every row.
    #[arg(long)]
    pub inspect: bool,
    /// Write a picture of the scene and the plan.
    #[arg(long)]
    pub svg: Option<PathBuf>,
}

/// The scene at `path`, or the built-in synthetic scene (seed 0).
pub fn load_scene(path: Option<&Path>) -> Result<Scene, Box<dyn std::error::Error>> {
    Ok(match path {
        Some(p) => Scene::load(p)?,
        None => synthetic::generate(0, &synthetic::SyntheticOptions::default())?,
    })
}

/// The planner's options from the arguments.
pub fn options(args: &PlanArgs) -> PlannerOptions {
    PlannerOptions {
        unimodal: args.unimodal,
        mean_bound: args.mean_bound.into(),
        faces: args.faces.into(),
        frame: args.frame,
        user_big_m: None,
    }
}

/// Build, solve and report.
pub fn run(args: &PlanArgs) -> Result<(), Box<dyn std::error::Error>> {
    let scene = load_scene(args.scene.as_deref())?;
    let planner = build(&scene, args.method, &options(args))?;
    if args.inspect {
        println!("{}", planner.program);
    }
    if let Some(path) = &args.cbf {
        write_cbf(&planner.program, path)?;
    }
    let result = solve(
        &planner,
        &*default_solver(),
        &default_solve_options(args.gap, args.time_limit),
    )?;
    if let Some(path) = &args.svg {
        let svg = crate::plot::scene_svg(&scene, &[(label(&result), &result)]);
        std::fs::write(path, svg)?;
    }
    if args.json {
        println!("{}", serde_json::to_string(&result)?);
    } else {
        print_text(&result);
    }
    Ok(())
}

/// `MRA (unimodal, nd)` and the like.
pub fn label(r: &PlanResult) -> String {
    let mut extras = Vec::new();
    if r.unimodal {
        extras.push("unimodal");
    }
    if r.mean_bound == "nd" && (r.method == "MRA" || r.method == "CVaRR") {
        extras.push("nd");
    }
    if extras.is_empty() {
        r.method.clone()
    } else {
        format!("{} ({})", r.method, extras.join(", "))
    }
}

fn write_cbf(
    program: &riskcone_dsl::ConeProgram,
    path: &Path,
) -> Result<(), Box<dyn std::error::Error>> {
    let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
    riskcone_dsl::cbf::write_cbf(program, &mut out)?;
    std::io::Write::flush(&mut out)?;
    Ok(())
}

fn print_text(r: &PlanResult) {
    println!("method          {}", label(r));
    println!("faces           {}", r.faces);
    println!("status          {}", r.status);
    match r.cost {
        Some(c) => println!("cost            {c:.6}"),
        None => println!("cost            -"),
    }
    println!("nodes           {}", r.nodes);
    println!("solve time      {:.3} s", r.solve_time_s);
    println!("compile time    {:.3} s", r.compile_time_s);
    println!("binaries        {}", r.binaries);
    println!("rows            {}", r.rows);
    if !r.final_state.is_empty() {
        let s = &r.final_state;
        println!(
            "final state     px {:.4}  py {:.4}  vx {:.4}  vy {:.4} (ego frame)",
            s[0], s[1], s[2], s[3]
        );
        println!("plan (world)");
        for (t, (x, y)) in r
            .trajectory_world
            .0
            .iter()
            .zip(&r.trajectory_world.1)
            .enumerate()
        {
            println!("  t={t}  {x:.3}  {y:.3}");
        }
    }
}

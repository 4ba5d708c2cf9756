//! `riskcone solve FILE.cbf`: solve any Conic Benchmark Format file.

use std::io::Write;

use clap::{Args, ValueEnum};
use riskcone_backends::{BranchAndBound, Clarabel, SolveOptions, Solver, Status};
use riskcone_cbf::{read_cbf_with, CbfReadOptions};
use riskcone_dsl::ConeProgram;
use serde::Serialize;

use super::args::real_in;
use super::plan::{GAP, TIME_LIMIT};

/// Which backend solves.
#[derive(Debug, Clone, Copy, ValueEnum, PartialEq, Eq)]
pub enum Backend {
    /// Branch and bound over Clarabel (integers allowed).
    Bnb,
    /// Clarabel alone (continuous programs).
    Clarabel,
}

/// Arguments of `riskcone solve`.
#[derive(Debug, Args)]
#[command(allow_negative_numbers = true)]
pub struct SolveArgs {
    /// The CBF file.
    pub file: std::path::PathBuf,
    /// The backend.
    #[arg(long, value_enum, default_value_t = Backend::Bnb)]
    pub backend: Backend,
    /// Time limit in seconds (> 0; default none).
    #[arg(long, value_parser = real_in(TIME_LIMIT))]
    pub time_limit: Option<f64>,
    /// Relative optimality gap (a finite number >= 0).
    #[arg(long, default_value_t = 1e-4, value_parser = real_in(GAP))]
    pub gap: f64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Read the file as plain CBF, ignoring riskcone's own `#riskcone` records (names,
    /// one-hot groups of faces, the exact quadratic objective), which are used by default.
    #[arg(long)]
    pub plain: bool,
}

/// The JSON report.
#[derive(Debug, Serialize)]
pub struct SolveReport {
    /// The typed status; in JSON its snake_case name (`optimal`, `almost_optimal`,
    /// `infeasible`, `unbounded`, `time_limit`, `node_limit`, `iteration_limit`,
    /// `numerical_error`).
    pub status: Status,
    /// The objective (null when there is no point).
    pub objective: Option<f64>,
    /// The proven bound.
    pub bound: Option<f64>,
    /// The relative gap.
    pub gap: Option<f64>,
    /// Branch-and-bound nodes.
    pub nodes: u64,
    /// Interior-point iterations over every relaxation solved (machine-independent work).
    pub iterations: u64,
    /// Conic relaxation solves (retries included).
    pub relaxations: u64,
    /// Wall-clock seconds of the solve.
    pub solve_time_s: f64,
    /// Values in CBF variable order.
    pub x: Vec<f64>,
}

/// Run the command, printing on `out`.
pub fn run(args: &SolveArgs, out: &mut dyn Write) -> Result<(), Box<dyn std::error::Error>> {
    let text = std::fs::read_to_string(&args.file)
        .map_err(|e| format!("cannot read {}: {e}", args.file.display()))?;
    // The plain reading has exactly the file's variables (an epigraph variable `t` of a
    // quadratic objective included); riskcone's records, when the file has them, restore
    // the program as written: its one-hot groups (branch and bound branches on whole
    // groups) and `P` in place of `t`.
    let plain = read_cbf_with(
        &text,
        &CbfReadOptions {
            riskcone_comments: false,
        },
    )
    .map_err(|e| format!("{}: {e}", args.file.display()))?;
    let program = if args.plain {
        plain.clone()
    } else {
        read_cbf_with(&text, &CbfReadOptions::default()).map_err(|e| {
            format!(
                "{}: {e} (the file's #riskcone records disagree with its data; --plain \
                 ignores them)",
                args.file.display()
            )
        })?
    };
    let options = SolveOptions {
        time_limit: args.time_limit,
        rel_gap: args.gap,
        ..SolveOptions::default()
    };
    let backend: Box<dyn Solver> = match args.backend {
        Backend::Bnb => Box::new(BranchAndBound::new()),
        Backend::Clarabel => Box::new(Clarabel),
    };
    let sol = backend.solve(&program, &options)?;
    let report = SolveReport {
        status: sol.status,
        objective: sol.objective,
        bound: sol.bound,
        gap: sol.gap,
        nodes: sol.stats.nodes,
        iterations: sol.stats.iterations,
        relaxations: sol.stats.relaxations,
        solve_time_s: sol.stats.solve_time_s,
        x: in_file_order(&plain, &program, &sol.x),
    };
    if args.json {
        writeln!(out, "{}", serde_json::to_string(&report)?)?;
    } else {
        writeln!(out, "status     {}", report.status)?;
        let show = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.9}"));
        writeln!(out, "objective  {}", show(report.objective))?;
        writeln!(out, "bound      {}", show(report.bound))?;
        writeln!(out, "gap        {}", show(report.gap))?;
        writeln!(out, "nodes      {}", report.nodes)?;
        writeln!(out, "iterations {}", report.iterations)?;
        writeln!(out, "solves     {}", report.relaxations)?;
        writeln!(out, "time       {:.6} s", report.solve_time_s)?;
    }
    Ok(())
}

/// `x` of `program` in the file's variable order: the same columns, plus the epigraph
/// variable `t = 1/2 x'Px` when the plain reading has it and the records' program has `P`
/// instead (the writer's convention: `t` is the last column, `2 t >= x'Px`).
fn in_file_order(plain: &ConeProgram, program: &ConeProgram, x: &[f64]) -> Vec<f64> {
    let mut out = x.to_vec();
    if !x.is_empty() && plain.n == program.n + 1 {
        let quadratic: f64 = program
            .p
            .triplets()
            .map(|(r, c, v)| {
                if r == c {
                    v * x[r] * x[r]
                } else {
                    2.0 * v * x[r] * x[c]
                }
            })
            .sum();
        out.push(0.5 * quadratic);
    }
    out
}

//! The subcommands of the `riskcone` command-line tool, one file each.

pub mod bounds;
pub mod mpc;
pub mod plan;
pub mod scene;
pub mod solve;
pub mod table;

use clap::{Parser, Subcommand};

/// riskcone: chance-constrained trajectory planning with Gaussian-mixture uncertainty.
#[derive(Debug, Parser)]
#[command(name = "riskcone", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Print the constants of Lemma 1 and Theorem 1 (Gamma, r1, r2, C1, C2).
    Bounds(bounds::BoundsArgs),
    /// Solve a Conic Benchmark Format (CBF) file.
    Solve(solve::SolveArgs),
    /// Build and solve one planner of the paper's Table I on a scene.
    Plan(plan::PlanArgs),
    /// Run every planner, check each plan by Monte Carlo, print Table I.
    Table(table::TableArgs),
    /// Write a built-in synthetic intersection scene.
    Scene(scene::SceneArgs),
    /// Receding-horizon planning: re-plan every step, warm-started, apply the first input.
    Mpc(mpc::MpcArgs),
}

/// Run a parsed command line. Errors are printed by `main` with a non-zero exit.
pub fn run(cli: Cli) -> Result<(), Box<dyn std::error::Error>> {
    match cli.command {
        Command::Bounds(args) => bounds::run(&args),
        Command::Solve(args) => solve::run(&args),
        Command::Plan(args) => plan::run(&args),
        Command::Table(args) => table::run(&args),
        Command::Scene(args) => scene::run(&args),
        Command::Mpc(args) => mpc::run(&args),
    }
}

//! The subcommands of the `riskcone` command-line tool, one file each.

pub mod bounds;
pub mod solve;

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
}

/// Run a parsed command line. Errors are printed by `main` with a non-zero exit.
pub fn run(cli: Cli) -> Result<(), Box<dyn std::error::Error>> {
    match cli.command {
        Command::Bounds(args) => bounds::run(&args),
        Command::Solve(args) => solve::run(&args),
    }
}

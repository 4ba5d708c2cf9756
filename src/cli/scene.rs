//! `riskcone scene`: write a built-in synthetic intersection scene.

use std::path::PathBuf;

use clap::Args;

use crate::scene::synthetic::{generate, SyntheticOptions};

/// Arguments of `riskcone scene`.
#[derive(Debug, Args)]
pub struct SceneArgs {
    /// Seed of the generator (the same seed gives the same scene).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Number of other vehicles (2 to 6).
    #[arg(long, default_value_t = 3)]
    pub vehicles: usize,
    /// Horizon in steps of 0.5 s (4 to 30).
    #[arg(long, default_value_t = 8)]
    pub horizon: usize,
    /// At most this many modes per vehicle (1 to 3).
    #[arg(long, default_value_t = 3)]
    pub max_modes: usize,
    /// Predicted samples per vehicle.
    #[arg(long, default_value_t = 600)]
    pub samples: usize,
    /// Output file.
    #[arg(short, long)]
    pub output: PathBuf,
}

/// Generate and save.
pub fn run(args: &SceneArgs) -> Result<(), Box<dyn std::error::Error>> {
    let scene = generate(
        args.seed,
        &SyntheticOptions {
            vehicles: args.vehicles,
            horizon: args.horizon,
            max_modes: args.max_modes,
            samples_per_vehicle: args.samples,
            ..SyntheticOptions::default()
        },
    )?;
    scene.save(&args.output)?;
    eprintln!(
        "wrote {} ({} other vehicles, modes {:?}, horizon {})",
        args.output.display(),
        scene.obstacles.len(),
        scene.mode_counts(),
        scene.horizon
    );
    Ok(())
}

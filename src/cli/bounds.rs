//! `riskcone bounds`: the constants of the paper's risk reformulations for given N, beta, eps.

use clap::Args;
use riskcone_dsl::risk::{c1, c2, gamma_chance, gamma_cvar, r1, r2, MomentBeta};
use serde::Serialize;

/// Arguments of `riskcone bounds`.
#[derive(Debug, Args)]
pub struct BoundsArgs {
    /// Number of samples N of the mode.
    #[arg(long)]
    pub n: usize,
    /// Confidence parameter beta, split equally into beta_mean and beta_cov.
    #[arg(long, default_value_t = 1e-3)]
    pub beta: f64,
    /// beta_mean (overrides the split of --beta).
    #[arg(long)]
    pub beta_mean: Option<f64>,
    /// beta_cov (overrides the split of --beta).
    #[arg(long)]
    pub beta_cov: Option<f64>,
    /// Risk level eps in (0, 0.5).
    #[arg(long)]
    pub eps: f64,
    /// Dimension n of the uncertain vector, for C1 (the n-dimensional mean bound).
    #[arg(long, default_value_t = 3)]
    pub dim: usize,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// The printed constants.
#[derive(Debug, Serialize, PartialEq)]
pub struct Bounds {
    /// `Phi^-1(1 - eps)`.
    pub gamma_chance: f64,
    /// `phi(Phi^-1(1 - eps)) / eps`.
    pub gamma_cvar: f64,
    /// Theorem 1's one-dimensional mean radius.
    pub r1: f64,
    /// Theorem 1's covariance radius.
    pub r2: f64,
    /// The remark's C1 (n-dimensional mean bound).
    pub c1: f64,
    /// The remark's C2 (one-dimensional mean bound).
    pub c2: f64,
}

/// Compute the constants, with the beta split the arguments ask for.
pub fn compute(args: &BoundsArgs) -> Result<Bounds, Box<dyn std::error::Error>> {
    let split = MomentBeta::split(args.beta)?;
    let beta = MomentBeta::new(
        args.beta_mean.unwrap_or(split.beta_mean()),
        args.beta_cov.unwrap_or(split.beta_cov()),
    )?;
    Ok(Bounds {
        gamma_chance: gamma_chance(args.eps)?,
        gamma_cvar: gamma_cvar(args.eps)?,
        r1: r1(args.n, beta.beta_mean())?,
        r2: r2(args.n, beta.beta_cov())?,
        c1: c1(args.n, args.dim, beta.beta_mean())?,
        c2: c2(args.n, beta.beta_mean())?,
    })
}

/// Run the command.
pub fn run(args: &BoundsArgs) -> Result<(), Box<dyn std::error::Error>> {
    let b = compute(args)?;
    if args.json {
        println!("{}", serde_json::to_string(&b)?);
    } else {
        println!("gamma_chance  {:.12}", b.gamma_chance);
        println!("gamma_cvar    {:.12}", b.gamma_cvar);
        println!("r1            {:.12}", b.r1);
        println!("r2            {:.12}", b.r2);
        println!("c1 (n = {})    {:.12}", args.dim, b.c1);
        println!("c2            {:.12}", b.c2);
    }
    Ok(())
}

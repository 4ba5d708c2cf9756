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
    /// Draw C1 (n-dimensional bound, dimension `--dim`) and C2 (one-dimensional) against N
    /// at the given beta_mean, as the paper's figure comparing them, into this SVG file.
    #[arg(long)]
    pub svg: Option<std::path::PathBuf>,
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

/// The SVG of C1 and C2 against N (log scale), N from 20 (or `dim + 2`) to 10^4.
pub fn constants_svg(dim: usize, beta_mean: f64) -> Result<String, Box<dyn std::error::Error>> {
    use crate::plot::svg::{Canvas, Style};
    use nalgebra::Vector2;
    // From N = 20 (or dim + 2): below it C1 explodes and hides both curves.
    let lo = ((dim + 2).max(20) as f64).log10();
    let grid: Vec<f64> = (0..=120)
        .map(|i| lo + (4.0 - lo) * i as f64 / 120.0)
        .collect();
    let mut c1s = Vec::with_capacity(grid.len());
    let mut c2s = Vec::with_capacity(grid.len());
    for &l in &grid {
        let n = 10f64.powf(l).round() as usize;
        c1s.push(Vector2::new(l, c1(n, dim, beta_mean)?));
        c2s.push(Vector2::new(l, c2(n, beta_mean)?));
    }
    let top = c1s.iter().chain(&c2s).map(|p| p.y).fold(0.0f64, f64::max);
    let mut canvas = Canvas::chart(
        (lo, 4.0),
        (0.0, top * 1.05),
        900.0,
        560.0,
        200.0,
        ("log10 N (samples of the mode)", "constant"),
    );
    canvas.axes();
    canvas.title(&format!(
        "C1 (n = {dim}) and C2 against N, beta_mean = {beta_mean}"
    ));
    let (s1, s2) = (Style::stroke("#d62728", 2.0), Style::stroke("#1f77b4", 2.0));
    canvas.polyline(&c1s, &s1);
    canvas.polyline(&c2s, &s2);
    canvas.legend(&[
        (format!("C1, n-dim bound (n = {dim})"), s1),
        ("C2, 1-D bound (r1)".into(), s2),
    ]);
    Ok(canvas.finish())
}

/// Run the command.
pub fn run(args: &BoundsArgs) -> Result<(), Box<dyn std::error::Error>> {
    let b = compute(args)?;
    if let Some(path) = &args.svg {
        let beta_mean = args
            .beta_mean
            .unwrap_or(MomentBeta::split(args.beta)?.beta_mean());
        std::fs::write(path, constants_svg(args.dim, beta_mean)?)
            .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    }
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

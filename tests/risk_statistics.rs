//! Statistical checks of the risk reformulations (seeded, fast): the planner's guarantee is
//! checked against fresh draws or the exact Gaussian tail, never against the code's own
//! constants.

use nalgebra::{dmatrix, dvector, DMatrix, DVector};
use rand::rngs::StdRng;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use riskcone::dsl::risk::{Delta, MomentBeta, RiskSpec};
use riskcone::dsl::uncertainty::{EstimatedMode, Gaussian, Gmm, LabelledSamples, Mode};
use riskcone::prelude::*;
use statrs::distribution::{ContinuousCDF, Normal};

/// Maximise x subject to the risk constraint on delta^T (x, 1); returns x*.
fn solve_max_x(delta: Delta, spec: RiskSpec) -> f64 {
    let mut m = Model::new();
    let x = m.add_var("x").unwrap();
    let q = VecExpr::from(vec![x.into(), 1.0.into()]);
    m.add_risk("risk", q, delta, spec).unwrap();
    m.maximize(x);
    let sol = Clarabel
        .solve(&m.compile().unwrap(), &SolveOptions::default())
        .unwrap();
    assert_eq!(sol.status, Status::Optimal);
    sol.value(x)
}

/// Exact P(delta^T q > 0) for delta ~ N(mu, sigma).
fn true_violation(mu: &DVector<f64>, sigma: &DMatrix<f64>, q: &DVector<f64>) -> f64 {
    let m = mu.dot(q);
    let s = (q.transpose() * sigma * q)[(0, 0)].sqrt();
    1.0 - Normal::standard().cdf(-m / s)
}

fn draws(mu: &DVector<f64>, sigma: &DMatrix<f64>, n: usize, rng: &mut StdRng) -> Vec<DVector<f64>> {
    let l = sigma.clone().cholesky().unwrap().l();
    (0..n)
        .map(|_| {
            let z = DVector::from_fn(mu.len(), |_, _| StandardNormal.sample(rng));
            mu + &l * z
        })
        .collect()
}

fn sigma0() -> (DVector<f64>, DMatrix<f64>) {
    (dvector![1.0, -3.0], dmatrix![0.04, 0.01; 0.01, 0.09])
}

#[test]
fn gaussian_chance_constraint_at_the_boundary_violates_at_rate_eps() {
    let (mu, sigma) = sigma0();
    let eps = 0.05;
    let x = solve_max_x(
        Delta::Gaussian(Gaussian::new(mu.clone(), sigma.clone()).unwrap()),
        RiskSpec::chance(eps),
    );
    let q = dvector![x, 1.0];
    // Exact tail: equal to eps at the boundary.
    assert!((true_violation(&mu, &sigma, &q) - eps).abs() < 1e-6);
    // Empirical rate over fresh draws: within 3 sigma of eps.
    let n = 200_000;
    let mut rng = StdRng::seed_from_u64(7);
    let viol = draws(&mu, &sigma, n, &mut rng)
        .iter()
        .filter(|d| d.dot(&q) > 0.0)
        .count() as f64
        / n as f64;
    let sd = (eps * (1.0 - eps) / n as f64).sqrt();
    assert!(viol <= eps + 3.0 * sd && viol >= eps - 3.0 * sd, "{viol}");
}

#[test]
fn cvar_constraint_has_non_positive_empirical_cvar() {
    let (mu, sigma) = sigma0();
    let eps = 0.05;
    let x = solve_max_x(
        Delta::Gaussian(Gaussian::new(mu.clone(), sigma.clone()).unwrap()),
        RiskSpec::cvar(eps),
    );
    let q = dvector![x, 1.0];
    let n = 200_000;
    let mut rng = StdRng::seed_from_u64(11);
    let mut y: Vec<f64> = draws(&mu, &sigma, n, &mut rng)
        .iter()
        .map(|d| d.dot(&q))
        .collect();
    y.sort_by(|a, b| b.partial_cmp(a).unwrap());
    let tail = &y[..(eps * n as f64) as usize];
    let cvar = tail.iter().sum::<f64>() / tail.len() as f64;
    let sd_y = (q.transpose() * &sigma * &q)[(0, 0)].sqrt();
    // CVaR is 0 at the boundary; allow Monte Carlo noise (a few standard errors of the tail
    // mean), and check the chance constraint it implies.
    assert!(
        cvar <= 4.0 * sd_y / (tail.len() as f64).sqrt(),
        "cvar = {cvar}"
    );
    assert!(true_violation(&mu, &sigma, &q) < eps);
}

#[test]
fn robust_moments_hold_at_rate_at_least_one_minus_beta() {
    // Re-estimate the moments from N = 40 samples 300 times; the robust plan must satisfy the
    // true chance constraint in at least 1 - beta_mean - beta_cov of the repetitions.
    let (mu, sigma) = sigma0();
    let eps = 0.05;
    let beta = MomentBeta::new(0.05, 0.05).unwrap();
    let reps = 300;
    let mut rng = StdRng::seed_from_u64(3);
    let (mut robust_ok, mut trusted_ok) = (0, 0);
    for _ in 0..reps {
        let s = draws(&mu, &sigma, 40, &mut rng);
        let est = EstimatedMode::from_samples(&s).unwrap();
        let labelled = LabelledSamples::from_vectors(&s, vec![0; s.len()]).unwrap();
        let delta = Delta::Estimated(labelled.estimate().unwrap());
        let x = solve_max_x(delta.clone(), RiskSpec::chance(eps).robust(beta));
        robust_ok += (true_violation(&mu, &sigma, &dvector![x, 1.0]) <= eps) as usize;
        let x = solve_max_x(delta, RiskSpec::chance(eps));
        trusted_ok += (true_violation(&mu, &sigma, &dvector![x, 1.0]) <= eps) as usize;
        assert_eq!(est.n(), 40);
    }
    let rate = robust_ok as f64 / reps as f64;
    let target = 1.0 - 0.1;
    let sd = (target * (1.0 - target) / reps as f64).sqrt();
    assert!(rate >= target - 3.0 * sd, "robust rate {rate}");
    // Trusting 40-sample moments fails about half the time; robustification is what helps.
    assert!(
        trusted_ok < robust_ok,
        "trusted {trusted_ok}, robust {robust_ok}"
    );
}

#[test]
fn gmm_decomposition_with_uniform_allocation_holds_the_mixture_risk() {
    let eps = 0.05;
    let modes = [
        (0.3, dvector![1.0, -3.0], dmatrix![0.04, 0.0; 0.0, 0.09]),
        (0.7, dvector![0.8, -2.0], dmatrix![0.09, 0.02; 0.02, 0.04]),
    ];
    let gmm = Gmm::new(
        modes
            .iter()
            .map(|(w, m, s)| Mode::new(*w, Gaussian::new(m.clone(), s.clone()).unwrap()).unwrap())
            .collect(),
    )
    .unwrap();
    let x = solve_max_x(Delta::Gmm(gmm), RiskSpec::chance(eps));
    let q = dvector![x, 1.0];
    let mixture: f64 = modes
        .iter()
        .map(|(w, m, s)| w * true_violation(m, s, &q))
        .sum();
    assert!(mixture <= eps + 1e-9, "mixture violation {mixture}");
    // The binding mode sits exactly at eps.
    let worst = modes
        .iter()
        .map(|(_, m, s)| true_violation(m, s, &q))
        .fold(0.0f64, f64::max);
    assert!((worst - eps).abs() < 1e-6, "{worst}");
}

#[test]
fn bad_risk_input_gets_typed_errors() {
    let (mu, sigma) = sigma0();
    let g = Gaussian::new(mu.clone(), sigma.clone()).unwrap();
    let mut m = Model::new();
    let x = m.add_var("x").unwrap();
    let q = VecExpr::from(vec![x.into(), 1.0.into()]);
    for eps in [0.0, 0.5, 0.7, -0.1, f64::NAN] {
        let r = m.add_risk(
            "r",
            q.clone(),
            Delta::Gaussian(g.clone()),
            RiskSpec::chance(eps),
        );
        assert!(
            matches!(r, Err(ModelError::InvalidRisk { .. })),
            "eps {eps}"
        );
    }
    assert!(MomentBeta::new(0.0, 0.1).is_err());
    assert!(MomentBeta::split(1.5).is_err());
    // Robust moments without samples.
    let beta = MomentBeta::split(1e-3).unwrap();
    assert!(m
        .add_risk(
            "r",
            q.clone(),
            Delta::Gaussian(g.clone()),
            RiskSpec::chance(0.05).robust(beta)
        )
        .is_err());
    // Too few samples, NaN samples, mismatched dimensions, non-PSD covariance.
    assert!(EstimatedMode::from_samples(&[dvector![1.0, 2.0]]).is_err());
    assert!(EstimatedMode::from_samples(&[dvector![1.0, f64::NAN], dvector![0.0, 1.0]]).is_err());
    assert!(Gaussian::new(dvector![1.0], dmatrix![1.0, 0.0; 0.0, 1.0]).is_err());
    assert!(Gaussian::new(mu.clone(), dmatrix![1.0, 2.0; 2.0, 1.0]).is_err());
    let q3 = VecExpr::from(vec![x.into(), 1.0.into(), 0.0.into()]);
    assert!(matches!(
        m.add_risk("r", q3, Delta::Gaussian(g.clone()), RiskSpec::chance(0.05)),
        Err(ModelError::DimensionMismatch { .. })
    ));
    // Mixture weights that do not sum to 1; a per-mode allocation that breaks sum pi eps = eps.
    assert!(Gmm::new(vec![
        Mode::new(0.5, g.clone()).unwrap(),
        Mode::new(0.4, g.clone()).unwrap()
    ])
    .is_err());
    let gmm = Gmm::new(vec![
        Mode::new(0.5, g.clone()).unwrap(),
        Mode::new(0.5, g).unwrap(),
    ])
    .unwrap();
    let spec =
        RiskSpec::chance(0.05).with_allocation(riskcone::dsl::risk::ModeAllocation::PerMode(vec![
            0.05, 0.06,
        ]));
    assert!(m
        .add_risk("r", q.clone(), Delta::Gmm(gmm.clone()), spec)
        .is_err());
    let spec =
        RiskSpec::chance(0.05).with_allocation(riskcone::dsl::risk::ModeAllocation::PerMode(vec![
            0.04, 0.06,
        ]));
    assert!(m.add_risk("r", q, Delta::Gmm(gmm), spec).is_ok());
}

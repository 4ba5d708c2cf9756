//! [`LpBounds`]: bounds on affine expressions over the convex part of a model, by solving
//! `min e(x)` and `max e(x)` with Clarabel (integrality relaxed). Tighter than interval
//! propagation when limits couple variables (the paper's diamond-shaped velocity and input
//! limits), so the derived Big-M constants are small.
//!
//! One Clarabel solver is set up per compile and re-solved with a new `q` per query
//! (`update_q` keeps the factorisation pattern); answers are cached per expression.

use crate::clarabel_backend::{clarabel_settings, to_clarabel_cones, to_clarabel_csc};
use crate::solver::SolveOptions;
use clarabel::solver::{DefaultSolver, IPSolver, SolverStatus};
use riskcone_dsl::compile::reachability::{dense_terms, BoundOracle, BoundOracleFactory, ExprKey};
use riskcone_dsl::{AffExpr, ConeProgram, ModelError};
use std::cell::RefCell;
use std::collections::HashMap;

/// Builds an [`LpOracle`] (pass it to `Model::compile_with`).
#[derive(Clone, Copy, Debug, Default)]
pub struct LpBounds;

/// Answers bound queries with a Clarabel solver set up once.
pub struct LpOracle {
    solver: RefCell<DefaultSolver<f64>>,
    n: usize,
    cache: RefCell<HashMap<ExprKey, (f64, f64)>>,
}

impl BoundOracleFactory for LpBounds {
    fn build(&self, convex: &ConeProgram) -> Result<Box<dyn BoundOracle>, ModelError> {
        Ok(Box::new(LpOracle {
            solver: RefCell::new(lp_solver(convex)?),
            n: convex.n,
            cache: RefCell::new(HashMap::new()),
        }))
    }
}

/// The error of a bound oracle that cannot be set up.
fn oracle_error(why: String) -> ModelError {
    ModelError::InvalidRisk {
        what: "bounds for Big-M (LpBounds)".into(),
        why,
    }
}

/// A Clarabel solver for `min q'x` over the convex program, `q` to be set by `update_q`
/// (presolve off, structural zeros kept, so updates are allowed).
pub(crate) fn lp_solver(convex: &ConeProgram) -> Result<DefaultSolver<f64>, ModelError> {
    let options = SolveOptions {
        feas_tol: 1e-9,
        ..SolveOptions::default()
    };
    let settings = clarabel_settings(&options, false).map_err(|e| oracle_error(e.to_string()))?;
    let p = to_clarabel_csc(&riskcone_dsl::CscMatrix::zeros(convex.n, convex.n));
    let a = to_clarabel_csc(&convex.a);
    let cones = to_clarabel_cones(&convex.cones).map_err(|e| oracle_error(e.to_string()))?;
    let q = vec![0.0; convex.n];
    DefaultSolver::new(&p, &q, &a, &convex.b, &cones, settings)
        .map_err(|e| oracle_error(e.to_string()))
}

/// `min c'x` over the convex set by `solver`: the primal value stepped back by the
/// interior-point accuracy (so that it stays a valid lower bound), and the dual `z`
/// (`A'z + c = 0`, `z` in the dual cone, to solver accuracy). `None` when unbounded, infeasible
/// or failed.
pub(crate) fn lp_minimum<'s>(
    solver: &'s mut DefaultSolver<f64>,
    c: &[f64],
) -> Option<(f64, &'s [f64])> {
    solver.update_q(&c.to_vec()).ok()?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            let x = &solver.solution.x;
            let v: f64 = c.iter().zip(x).map(|(a, b)| a * b).sum();
            Some((v - 1e-6 * (1.0 + v.abs()), &solver.solution.z))
        }
        _ => None,
    }
}

impl LpOracle {
    /// `min c'x` over the convex set (`-inf` when unbounded or when the solve fails, so the
    /// answer is always a valid bound; an infeasible convex part makes every bound vacuous).
    fn minimise(&self, c: &[f64]) -> f64 {
        lp_minimum(&mut self.solver.borrow_mut(), c).map_or(f64::NEG_INFINITY, |(v, _)| v)
    }
}

impl BoundOracle for LpOracle {
    fn bounds(&self, e: &AffExpr) -> (f64, f64) {
        let e = e.simplified();
        if e.terms().is_empty() {
            return (e.constant(), e.constant());
        }
        let Some((key, c)) = dense_terms(&e, self.n) else {
            return (f64::NEG_INFINITY, f64::INFINITY);
        };
        if let Some(&(lo, hi)) = self.cache.borrow().get(&key) {
            return (lo + e.constant(), hi + e.constant());
        }
        let lo = self.minimise(&c);
        let neg: Vec<f64> = c.iter().map(|v| -v).collect();
        let hi = -self.minimise(&neg);
        self.cache.borrow_mut().insert(key, (lo, hi));
        (lo + e.constant(), hi + e.constant())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{dmatrix, dvector};
    use riskcone_dsl::compile::reachability::IntervalBounds;
    use riskcone_dsl::{Constraint, Model};

    #[test]
    fn lp_bounds_see_coupled_limits_that_intervals_miss() {
        // The diamond of the paper's limits, |y| <= x/2 and |y| <= 2 - x/2: x in [0, 4],
        // y in [-1, 1]. The LP gives the exact intervals; intervals (even with pairs of rows
        // combined) only bound each variable alone, so they miss the coupling in x + 2y.
        let mut m = Model::new();
        let v = m.add_vector("v", 2).unwrap();
        let h = dmatrix![-0.5, 1.0; -0.5, -1.0; 0.5, 1.0; 0.5, -1.0];
        m.add(Constraint::polytope(&h, &v.expr(), &dvector![0.0, 0.0, 2.0, 2.0]).unwrap())
            .unwrap();
        let p = m.compile().unwrap();
        let lp = LpBounds.build(&p).unwrap();
        let (lo, hi) = lp.bounds(&AffExpr::from(v[1]));
        assert!(
            (lo + 1.0).abs() < 1e-4 && (hi - 1.0).abs() < 1e-4,
            "{lo} {hi}"
        );
        assert!(lo <= -1.0 && hi >= 1.0, "bounds must stay valid");
        let (lo, hi) = lp.bounds(&(AffExpr::from(v[0]) * 2.0 + 1.0));
        assert!(
            (lo - 1.0).abs() < 1e-4 && (hi - 9.0).abs() < 1e-4,
            "{lo} {hi}"
        );
        // x + 2y is largest at the vertices (2, 1) and (4, 0): 4. The box [0, 4] x [-1, 1]
        // allows 6.
        let coupled = AffExpr::from(v[0]) + AffExpr::from(v[1]) * 2.0;
        let (_, hi) = lp.bounds(&coupled);
        assert!((hi - 4.0).abs() < 1e-4 && hi >= 4.0, "{hi}");
        let iv = IntervalBounds.build(&p).unwrap();
        assert!((iv.bounds(&coupled).1 - 6.0).abs() < 1e-6);
    }
}

//! Bounds the compiler can prove on affine expressions, for Big-M constants and presolve.
//!
//! A [`BoundOracle`] answers "what interval contains `e(x)` over the convex part of the
//! model?" (every constraint except the risk statements, integrality relaxed). The default,
//! [`IntervalBounds`], propagates variable bounds through the linear rows (equalities such as
//! the dynamics, and inequalities) by interval arithmetic; a backend can offer a tighter one
//! (riskcone-backends' `LpBounds` solves the two conic programs `min/max e(x)`).

use crate::error::ModelError;
use crate::expr::AffExpr;
use crate::program::{Cone, ConeProgram};

/// Proves intervals for affine expressions over the convex part of a model.
pub trait BoundOracle {
    /// An interval `[lo, hi]` containing `e(x)` for every feasible `x` (infinite ends when
    /// nothing can be proven).
    fn bounds(&self, e: &AffExpr) -> (f64, f64);
}

/// Builds a [`BoundOracle`] for the convex part of a model, given as a cone program.
pub trait BoundOracleFactory {
    /// Build the oracle.
    fn build(&self, convex: &ConeProgram) -> Result<Box<dyn BoundOracle>, ModelError>;
}

/// Interval propagation of variable bounds through linear rows (a few sweeps of
/// feasibility-based bound tightening).
#[derive(Clone, Copy, Debug, Default)]
pub struct IntervalBounds;

/// The variable intervals found by [`IntervalBounds`].
#[derive(Clone, Debug, PartialEq)]
pub struct VariableIntervals {
    /// Lower bound per variable.
    pub lower: Vec<f64>,
    /// Upper bound per variable.
    pub upper: Vec<f64>,
}

impl BoundOracle for VariableIntervals {
    fn bounds(&self, e: &AffExpr) -> (f64, f64) {
        let (mut lo, mut hi) = (e.constant(), e.constant());
        for (v, c) in e.simplified().terms() {
            let (l, u) = (self.lower[v.index()], self.upper[v.index()]);
            if *c > 0.0 {
                lo += c * l;
                hi += c * u;
            } else {
                lo += c * u;
                hi += c * l;
            }
        }
        (lo, hi)
    }
}

impl BoundOracleFactory for IntervalBounds {
    fn build(&self, convex: &ConeProgram) -> Result<Box<dyn BoundOracle>, ModelError> {
        Ok(Box::new(propagate(convex, 30)))
    }
}

/// Propagate variable bounds through the zero and nonnegative rows of `p`.
pub fn propagate(p: &ConeProgram, sweeps: usize) -> VariableIntervals {
    let mut lower: Vec<f64> = p.variables.iter().map(|v| v.lower).collect();
    let mut upper: Vec<f64> = p.variables.iter().map(|v| v.upper).collect();
    let rows = p.a.rows();
    // Rows a'x + s = b: s = 0 (zero cone) gives a'x = b, s >= 0 gives a'x <= b.
    let mut linear: Vec<(usize, bool)> = Vec::new();
    let mut start = 0;
    for cone in &p.cones {
        match cone {
            Cone::Zero(d) => linear.extend((start..start + d).map(|r| (r, true))),
            Cone::Nonnegative(d) => linear.extend((start..start + d).map(|r| (r, false))),
            Cone::SecondOrder(_) => {}
        }
        start += cone.dim();
    }
    for _ in 0..sweeps {
        let mut changed = false;
        for &(r, equality) in &linear {
            let row = &rows[r];
            let b = p.b[r];
            // Directions: a'x <= b, and -a'x <= -b for equalities.
            for sign in [1.0, -1.0] {
                if sign < 0.0 && !equality {
                    continue;
                }
                // min of sign * a'x over the box, and how many terms are unbounded below.
                let mut min_sum = 0.0;
                let mut inf_count = 0;
                for &(j, a) in row {
                    let a = sign * a;
                    let m = if a > 0.0 { a * lower[j] } else { a * upper[j] };
                    if m.is_finite() {
                        min_sum += m;
                    } else {
                        inf_count += 1;
                    }
                }
                if inf_count > 1 {
                    continue;
                }
                let rhs = sign * b;
                for &(j, a) in row {
                    let a = sign * a;
                    let mj = if a > 0.0 { a * lower[j] } else { a * upper[j] };
                    let rest = if mj.is_finite() {
                        if inf_count > 0 {
                            continue;
                        }
                        min_sum - mj
                    } else {
                        min_sum
                    };
                    // a x_j <= rhs - rest
                    let bound = (rhs - rest) / a;
                    if a > 0.0 && bound < upper[j] - 1e-12 * (1.0 + bound.abs()) {
                        upper[j] = bound;
                        changed = true;
                    } else if a < 0.0 && bound > lower[j] + 1e-12 * (1.0 + bound.abs()) {
                        lower[j] = bound;
                        changed = true;
                    }
                }
            }
        }
        if !changed {
            break;
        }
    }
    VariableIntervals { lower, upper }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Constraint, Dynamics, Model};
    use nalgebra::{dmatrix, dvector};

    #[test]
    fn bounds_propagate_through_dynamics() {
        // x_{t+1} = x_t + u_t, x_0 = 1, u in [-1, 2]: x_3 in [-2, 7].
        let mut m = Model::new();
        let d = Dynamics::lti(dmatrix![1.0], dmatrix![1.0]).unwrap();
        let traj = m.add_dynamics("x", "u", &d, &dvector![1.0], 3).unwrap();
        for t in 0..3 {
            m.add(Constraint::boxed(&traj.u(t).expr(), &dvector![-1.0], &dvector![2.0]).unwrap())
                .unwrap();
        }
        let p = m.compile().unwrap();
        let oracle = IntervalBounds.build(&p).unwrap();
        let (lo, hi) = oracle.bounds(&(traj.x(3)[0].clone() * 2.0 + 1.0));
        assert!(
            (lo - (-3.0)).abs() < 1e-9 && (hi - 15.0).abs() < 1e-9,
            "{lo} {hi}"
        );
    }
}

//! Bounds the compiler can prove on affine expressions, for Big-M constants, presolve and the
//! convex hull's boxes.
//!
//! A [`BoundOracle`] answers "what interval contains `e(x)` over the convex part of the
//! model?" (every constraint except the risk statements, integrality relaxed). The default,
//! [`IntervalBounds`], propagates variable bounds through the linear rows (equalities such as
//! the dynamics, and inequalities) by interval arithmetic; a backend can offer a tighter one
//! (riskcone-backends' `LpBounds` solves the two conic programs `min/max e(x)`).
//!
//! The compiler hands a factory the [`ConvexPart`]: the program, and the variable box interval
//! propagation proves on it ([`ConvexPart::intervals`], computed at most once per compile and
//! shared by every oracle that asks; [`interval_box`] is the same for any program).

use crate::error::ModelError;
use crate::expr::AffExpr;
use crate::program::{Cone, ConeProgram};
use std::cell::OnceCell;

/// Sweeps of [`propagate`] the compiler runs: far more than the dynamics of the planners need
/// to settle (propagation stops early once a sweep changes nothing).
pub const PROPAGATION_SWEEPS: usize = 30;

/// An expression's terms as `(column, coefficient bits)`: the cache key of the LP bound
/// oracles.
pub type ExprKey = Vec<(usize, u64)>;

/// An expression's terms as a cache key and a dense cost vector over `n` columns; `None` when
/// it has a column outside the program.
pub fn dense_terms(e: &AffExpr, n: usize) -> Option<(ExprKey, Vec<f64>)> {
    let mut c = vec![0.0; n];
    let mut key = Vec::with_capacity(e.terms().len());
    for (v, k) in e.terms() {
        if v.index() >= n {
            return None;
        }
        c[v.index()] = *k;
        key.push((v.index(), k.to_bits()));
    }
    Some((key, c))
}

/// Proves intervals for affine expressions over the convex part of a model.
pub trait BoundOracle {
    /// An interval `[lo, hi]` containing `e(x)` for every feasible `x` (infinite ends when
    /// nothing can be proven).
    fn bounds(&self, e: &AffExpr) -> (f64, f64);
}

/// The convex part of a model (every constraint except the risk statements, with the variable
/// bounds, integrality relaxed, objective zero) and the variable box interval propagation
/// proves on it, computed on first use.
#[derive(Debug)]
pub struct ConvexPart {
    program: ConeProgram,
    intervals: OnceCell<VariableIntervals>,
}

impl ConvexPart {
    /// The convex part `program` (its box is proven when first asked for).
    pub fn new(program: ConeProgram) -> Self {
        ConvexPart {
            program,
            intervals: OnceCell::new(),
        }
    }

    /// The program.
    pub fn program(&self) -> &ConeProgram {
        &self.program
    }

    /// The variable box proven by interval propagation ([`interval_box`]), once.
    pub fn intervals(&self) -> &VariableIntervals {
        self.intervals.get_or_init(|| interval_box(&self.program))
    }
}

/// The variable box interval propagation proves for `program` ([`propagate`] with
/// [`PROPAGATION_SWEEPS`] sweeps): valid for every point of its zero and nonnegative rows
/// within the variable bounds. The public entry for oracles that need a box of their own.
pub fn interval_box(program: &ConeProgram) -> VariableIntervals {
    propagate(program, PROPAGATION_SWEEPS)
}

/// Builds a [`BoundOracle`] for the convex part of a model.
pub trait BoundOracleFactory {
    /// Build the oracle over the convex part given as a cone program.
    fn build(&self, convex: &ConeProgram) -> Result<Box<dyn BoundOracle>, ModelError>;

    /// Build the oracle over `part`, which also offers the propagated variable box (the
    /// compiler calls this; the default calls [`BoundOracleFactory::build`]). Override it to
    /// use [`ConvexPart::intervals`] instead of propagating again.
    fn build_on<'a>(&self, part: &'a ConvexPart) -> Result<Box<dyn BoundOracle + 'a>, ModelError> {
        let oracle: Box<dyn BoundOracle + 'a> = self.build(part.program())?;
        Ok(oracle)
    }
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

impl BoundOracle for &VariableIntervals {
    fn bounds(&self, e: &AffExpr) -> (f64, f64) {
        (**self).bounds(e)
    }
}

impl BoundOracleFactory for IntervalBounds {
    fn build(&self, convex: &ConeProgram) -> Result<Box<dyn BoundOracle>, ModelError> {
        Ok(Box::new(interval_box(convex)))
    }

    fn build_on<'a>(&self, part: &'a ConvexPart) -> Result<Box<dyn BoundOracle + 'a>, ModelError> {
        Ok(Box::new(part.intervals()))
    }
}

/// Propagate variable bounds through the zero and nonnegative rows of `p`.
///
/// First, pairs of two-variable rows on the same two variables are combined so that one
/// variable cancels (Fourier-Motzkin on pairs: the authors' diamond limits bound each velocity
/// only jointly, `v_y - s v_x <= 0` with `v_y + s v_x <= b` gives `v_y <= b / 2`); then each
/// sweep tightens every variable from each row in turn.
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
            // Only the linear rows propagate bounds.
            Cone::SecondOrder(_) | Cone::Exponential | Cone::Power(_) | Cone::PsdTriangle(_) => {}
        }
        start += cone.dim();
    }
    // The combined rows do not depend on the box: one pass gives all they can.
    let pairs = two_variable_rows(&rows, &linear, &p.b);
    eliminate_pairs(&pairs, &mut lower, &mut upper);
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

/// A row `a_0 x_j0 + a_1 x_j1 <= b` (an equality gives two such rows).
#[derive(Clone, Copy, Debug)]
struct PairRow {
    j: [usize; 2],
    a: [f64; 2],
    b: f64,
}

/// The two-variable rows of the linear part, grouped by their pair of columns.
fn two_variable_rows(
    rows: &[Vec<(usize, f64)>],
    linear: &[(usize, bool)],
    b: &[f64],
) -> Vec<Vec<PairRow>> {
    let mut by_pair: std::collections::BTreeMap<[usize; 2], Vec<PairRow>> = Default::default();
    for &(r, equality) in linear {
        let row = &rows[r];
        if row.len() != 2 || row[0].0 == row[1].0 {
            continue;
        }
        let ((j0, a0), (j1, a1)) = (row[0], row[1]);
        let (j, a) = if j0 < j1 {
            ([j0, j1], [a0, a1])
        } else {
            ([j1, j0], [a1, a0])
        };
        let group = by_pair.entry(j).or_default();
        group.push(PairRow { j, a, b: b[r] });
        if equality {
            group.push(PairRow {
                j,
                a: [-a[0], -a[1]],
                b: -b[r],
            });
        }
    }
    by_pair.into_values().filter(|g| g.len() > 1).collect()
}

/// For every two rows on the same pair whose coefficients of one variable have opposite signs,
/// the positive combination that cancels it bounds the other.
fn eliminate_pairs(pairs: &[Vec<PairRow>], lower: &mut [f64], upper: &mut [f64]) {
    for group in pairs {
        for (i, r) in group.iter().enumerate() {
            for s in &group[i + 1..] {
                for cancel in 0..2 {
                    let keep = 1 - cancel;
                    let (ar, as_) = (r.a[cancel], s.a[cancel]);
                    if ar * as_ >= 0.0 {
                        continue;
                    }
                    // |as_| r + |ar| s: the `cancel` variable drops out.
                    let (lr, ls) = (as_.abs(), ar.abs());
                    let coef = lr * r.a[keep] + ls * s.a[keep];
                    let rhs = lr * r.b + ls * s.b;
                    // Nearly parallel rows: the remaining coefficient is mostly round-off, and
                    // the bound would be too.
                    let scale = lr * r.a[keep].abs() + ls * s.a[keep].abs();
                    if coef.abs() < 1e-8 * scale || !rhs.is_finite() {
                        continue;
                    }
                    let bound = rhs / coef;
                    let j = r.j[keep];
                    // Outward by the round-off of forming coef and rhs (a few ulps of each
                    // term, carried through the division), so the bound stays valid.
                    let rounding = 4.0
                        * f64::EPSILON
                        * (lr * r.b.abs() + ls * s.b.abs() + bound.abs() * scale)
                        / coef.abs();
                    let slack = rounding + 1e-12 * (1.0 + bound.abs());
                    if coef > 0.0 && bound + slack < upper[j] {
                        upper[j] = bound + slack;
                    } else if coef < 0.0 && bound - slack > lower[j] {
                        lower[j] = bound - slack;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Constraint, Dynamics, Model};
    use nalgebra::{dmatrix, dvector};

    #[test]
    fn pairs_of_rows_bound_the_diamond() {
        // |y| <= x/2 and |y| <= 2 - x/2: no row bounds a variable alone; the diamond's
        // vertices (0, 0), (2, +-1), (4, 0) give x in [0, 4], y in [-1, 1].
        let mut m = Model::new();
        let v = m.add_vector("v", 2).unwrap();
        let h = dmatrix![-0.5, 1.0; -0.5, -1.0; 0.5, 1.0; 0.5, -1.0];
        m.add(Constraint::polytope(&h, &v.expr(), &dvector![0.0, 0.0, 2.0, 2.0]).unwrap())
            .unwrap();
        let p = m.compile().unwrap();
        let iv = propagate(&p, 30);
        let close = |a: f64, b: f64| (a - b).abs() < 1e-9;
        assert!(close(iv.lower[0], 0.0) && close(iv.upper[0], 4.0), "{iv:?}");
        assert!(
            close(iv.lower[1], -1.0) && close(iv.upper[1], 1.0),
            "{iv:?}"
        );
        // Valid: never inside the true interval.
        assert!(iv.lower[0] <= 0.0 && iv.upper[0] >= 4.0);
        assert!(iv.lower[1] <= -1.0 && iv.upper[1] >= 1.0);
    }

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

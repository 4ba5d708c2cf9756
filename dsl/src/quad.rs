//! Quadratic expressions for objectives: `sum c_ij x_i x_j + affine`.
//!
//! Built from sums of squares of affine expressions or from `x' P x` with `P` checked PSD.
//! Convexity of the whole objective is checked again when the model compiles.

use crate::error::ModelError;
use crate::expr::{AffExpr, VecExpr};
use crate::var::Var;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use std::ops::{Add, Mul, Neg, Sub};

/// A quadratic expression `sum_k c_k x_{i_k} x_{j_k} + affine`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct QuadExpr {
    pub(crate) quad: Vec<(Var, Var, f64)>,
    pub(crate) affine: AffExpr,
}

impl QuadExpr {
    /// The product of two affine expressions.
    pub fn product(a: &AffExpr, b: &AffExpr) -> QuadExpr {
        let mut quad = Vec::with_capacity(a.terms.len() * b.terms.len());
        for &(va, ca) in &a.terms {
            for &(vb, cb) in &b.terms {
                quad.push((va, vb, ca * cb));
            }
        }
        let affine = a * b.constant + b * a.constant - a.constant * b.constant;
        QuadExpr { quad, affine }
    }

    /// `e' P e` for an expression vector `e`, with `P` symmetric positive semidefinite
    /// (checked: a quadratic form that is not convex is an error here, not at solve time).
    ///
    /// ```
    /// use riskcone_dsl::{Model, QuadExpr};
    /// use nalgebra::dmatrix;
    /// let mut m = Model::new();
    /// let x = m.add_vector("x", 2).unwrap();
    /// let q = QuadExpr::quad_form(&x.expr(), &dmatrix![2.0, 0.0; 0.0, 1.0]).unwrap();
    /// assert_eq!(q.eval(&[1.0, 3.0]), 11.0);
    /// assert!(QuadExpr::quad_form(&x.expr(), &dmatrix![1.0, 0.0; 0.0, -1.0]).is_err());
    /// ```
    pub fn quad_form(e: &VecExpr, p: &DMatrix<f64>) -> Result<QuadExpr, ModelError> {
        if p.nrows() != p.ncols() || p.nrows() != e.len() {
            return Err(ModelError::DimensionMismatch {
                what: "quadratic form matrix P".into(),
                expected: e.len(),
                found: p.nrows().max(p.ncols()),
            });
        }
        crate::linalg::check_psd(p, "quadratic form matrix P")?;
        let mut out = QuadExpr::default();
        for i in 0..p.nrows() {
            for j in 0..p.ncols() {
                let k = 0.5 * (p[(i, j)] + p[(j, i)]);
                if k != 0.0 {
                    out = out + QuadExpr::product(&e[i], &e[j]) * k;
                }
            }
        }
        Ok(out)
    }

    /// The affine part.
    pub fn affine(&self) -> &AffExpr {
        &self.affine
    }

    /// The quadratic terms `(x_i, x_j, c)`, meaning `c x_i x_j`.
    pub fn quadratic_terms(&self) -> &[(Var, Var, f64)] {
        &self.quad
    }

    /// Evaluate at a point (one value per variable column).
    pub fn eval(&self, x: &[f64]) -> f64 {
        let get = |v: &Var| x.get(v.index).copied().unwrap_or(f64::NAN);
        self.affine.eval(x)
            + self
                .quad
                .iter()
                .map(|(a, b, c)| c * get(a) * get(b))
                .sum::<f64>()
    }

    /// The convex constraint `self <= u` as a second-order cone: with `self = x'Qx + a(x)` and
    /// `Q = L L'` (checked positive semidefinite), `||L'x||^2 <= t` for `t = u - a(x)`, written
    /// `||(L'x, (t - 1)/2)|| <= (t + 1)/2`.
    ///
    /// ```
    /// use riskcone_dsl::{Model, AffExpr};
    /// let mut m = Model::new();
    /// let x = m.add_var("x").unwrap();
    /// let y = m.add_var("y").unwrap();
    /// // (x - 1)^2 + y^2 <= 4, the disc of radius 2 about (1, 0).
    /// let disc = (AffExpr::from(x) - 1.0).square() + AffExpr::from(y).square();
    /// m.add(disc.leq(4.0).unwrap()).unwrap();
    /// m.minimize(x * 1.0);
    /// let p = m.compile().unwrap();
    /// assert!(p.max_violation(&[-1.0 + 1e-9, 0.0]) < 1e-6);
    /// assert!(p.max_violation(&[-1.1, 0.0]) > 1e-2);
    /// // Not convex: an error, not a wrong cone.
    /// let saddle = AffExpr::from(x).square() - AffExpr::from(y).square();
    /// assert!(saddle.leq(1.0).is_err());
    /// ```
    ///
    /// Errors: a non-finite `u` or coefficient, a quadratic part that is not convex.
    pub fn leq(&self, u: f64) -> Result<crate::Constraint, ModelError> {
        let what = "quadratic constraint";
        let affine_finite = self.affine.constant().is_finite()
            && self.affine.terms().iter().all(|(_, c)| c.is_finite());
        if !u.is_finite() || !affine_finite || self.quad.iter().any(|t| !t.2.is_finite()) {
            return Err(ModelError::NonFinite { what: what.into() });
        }
        let mut vars: Vec<Var> = self.quad.iter().flat_map(|t| [t.0, t.1]).collect();
        vars.sort_by_key(|v| v.index);
        vars.dedup_by_key(|v| v.index);
        let k = vars.len();
        let at = |v: &Var| vars.iter().position(|w| w.index == v.index).unwrap_or(0);
        let mut q = DMatrix::zeros(k, k);
        for (a, b, c) in &self.quad {
            let (i, j) = (at(a), at(b));
            q[(i, j)] += 0.5 * c;
            q[(j, i)] += 0.5 * c;
        }
        let l = if k == 0 {
            DMatrix::zeros(0, 0)
        } else {
            crate::uncertainty::factor_psd(&q).map_err(|e| ModelError::NotConvex {
                what: what.into(),
                why: e.to_string(),
            })?
        };
        // w = L'x: one entry per column of L.
        let mut w: Vec<AffExpr> = Vec::with_capacity(l.ncols() + 1);
        for c in 0..l.ncols() {
            let mut e = AffExpr::from(0.0);
            for (i, v) in vars.iter().enumerate() {
                if l[(i, c)] != 0.0 {
                    e += AffExpr::from(*v) * l[(i, c)];
                }
            }
            w.push(e);
        }
        let t = AffExpr::from(u) - &self.affine;
        w.push((t.clone() - 1.0) * 0.5);
        Ok(crate::Constraint::SecondOrderCone {
            t: (t + 1.0) * 0.5,
            x: w,
        })
    }

    fn scale(mut self, k: f64) -> Self {
        for t in &mut self.quad {
            t.2 *= k;
        }
        self.affine = self.affine * k;
        self
    }
}

impl From<AffExpr> for QuadExpr {
    fn from(affine: AffExpr) -> Self {
        QuadExpr {
            quad: Vec::new(),
            affine,
        }
    }
}

impl From<&AffExpr> for QuadExpr {
    fn from(a: &AffExpr) -> Self {
        QuadExpr::from(a.clone())
    }
}

impl From<Var> for QuadExpr {
    fn from(v: Var) -> Self {
        QuadExpr::from(AffExpr::from(v))
    }
}

impl From<f64> for QuadExpr {
    fn from(c: f64) -> Self {
        QuadExpr::from(AffExpr::from(c))
    }
}

macro_rules! quad_binop {
    ($rhs:ty) => {
        impl Add<$rhs> for QuadExpr {
            type Output = QuadExpr;
            fn add(mut self, rhs: $rhs) -> QuadExpr {
                let r = QuadExpr::from(rhs);
                self.quad.extend(r.quad);
                self.affine += r.affine;
                self
            }
        }
        impl Sub<$rhs> for QuadExpr {
            type Output = QuadExpr;
            fn sub(self, rhs: $rhs) -> QuadExpr {
                self + (-QuadExpr::from(rhs))
            }
        }
    };
}

quad_binop!(QuadExpr);
quad_binop!(AffExpr);
quad_binop!(&AffExpr);
quad_binop!(Var);
quad_binop!(f64);

impl Add<QuadExpr> for AffExpr {
    type Output = QuadExpr;
    fn add(self, rhs: QuadExpr) -> QuadExpr {
        rhs + self
    }
}

impl Sub<QuadExpr> for AffExpr {
    type Output = QuadExpr;
    fn sub(self, rhs: QuadExpr) -> QuadExpr {
        QuadExpr::from(self) - rhs
    }
}

impl Add<QuadExpr> for f64 {
    type Output = QuadExpr;
    fn add(self, rhs: QuadExpr) -> QuadExpr {
        rhs + self
    }
}

impl Sub<QuadExpr> for f64 {
    type Output = QuadExpr;
    fn sub(self, rhs: QuadExpr) -> QuadExpr {
        QuadExpr::from(self) - rhs
    }
}

impl Add<QuadExpr> for Var {
    type Output = QuadExpr;
    fn add(self, rhs: QuadExpr) -> QuadExpr {
        rhs + self
    }
}

impl Sub<QuadExpr> for Var {
    type Output = QuadExpr;
    fn sub(self, rhs: QuadExpr) -> QuadExpr {
        QuadExpr::from(self) - rhs
    }
}

impl Neg for QuadExpr {
    type Output = QuadExpr;
    fn neg(self) -> QuadExpr {
        self.scale(-1.0)
    }
}

impl Mul<f64> for QuadExpr {
    type Output = QuadExpr;
    fn mul(self, k: f64) -> QuadExpr {
        self.scale(k)
    }
}

impl Mul<QuadExpr> for f64 {
    type Output = QuadExpr;
    fn mul(self, q: QuadExpr) -> QuadExpr {
        q.scale(self)
    }
}

impl std::iter::Sum<QuadExpr> for QuadExpr {
    fn sum<I: Iterator<Item = QuadExpr>>(iter: I) -> Self {
        iter.fold(QuadExpr::default(), |a, b| a + b)
    }
}

#[cfg(test)]
mod tests {
    use super::QuadExpr;
    use crate::Model;

    #[test]
    fn square_expands() {
        let mut m = Model::new();
        let x = m.add_var("x").unwrap();
        let q = (x * 2.0 + 1.0).square();
        // (2x+1)^2 at x = 3 is 49
        assert_eq!(q.eval(&[3.0]), 49.0);
    }

    #[test]
    fn the_cone_of_leq_holds_exactly_where_the_quadratic_is_below_u() {
        // f = x^2 + xy + y^2 - x + 0.5 (Q = [1 .5; .5 1], PSD), f <= 2; and a rank-one
        // f = (x + 2y)^2 + y <= 1. Compared with f evaluated directly on a grid.
        let mut m = Model::new();
        let x = m.add_var("x").unwrap();
        let y = m.add_var("y").unwrap();
        let (ax, ay) = (crate::AffExpr::from(x), crate::AffExpr::from(y));
        let f1 = ax.square() + QuadExpr::product(&ax, &ay) + ay.square() - &ax + 0.5;
        let f2 = (ax.clone() + ay.clone() * 2.0).square() + &ay;
        for (f, u) in [(f1, 2.0), (f2, 1.0)] {
            let mut m2 = m.clone();
            m2.add(f.leq(u).unwrap()).unwrap();
            m2.minimize(x * 0.0);
            let p = m2.compile().unwrap();
            let mut checked = 0;
            for i in -30..=30 {
                for j in -30..=30 {
                    let pt = [0.1 * f64::from(i), 0.1 * f64::from(j)];
                    let value = f.eval(&pt);
                    if (value - u).abs() < 1e-3 {
                        continue;
                    }
                    let inside = p.max_violation(&pt) <= 1e-9;
                    assert_eq!(inside, value <= u, "{pt:?}: f = {value}");
                    checked += 1;
                }
            }
            assert!(checked > 3000);
        }
        let bad = crate::AffExpr::from(x).square() * -1.0;
        assert!(bad.leq(0.0).is_err());
        assert!(crate::AffExpr::from(x).square().leq(f64::NAN).is_err());
    }
}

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

    use crate::Model;

    #[test]
    fn square_expands() {
        let mut m = Model::new();
        let x = m.add_var("x").unwrap();
        let q = (x * 2.0 + 1.0).square();
        // (2x+1)^2 at x = 3 is 49
        assert_eq!(q.eval(&[3.0]), 49.0);
    }
}

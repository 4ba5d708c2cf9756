//! Convex constraints between affine expressions: `==`, `<=`, `>=` (scalar and elementwise),
//! polytopes `H v <= h`, boxes and second-order cones `||v||_2 <= t`.
//!
//! Rust's comparison operators must return `bool`, so constraints are written with methods:
//!
//! ```
//! use riskcone_dsl::{Model, norm2};
//! let mut m = Model::new();
//! let x = m.add_vector("x", 2).unwrap();
//! let t = m.add_var("t").unwrap();
//! m.add((x[0] + x[1]).eq_to(1.0)).unwrap();
//! m.add(x.expr().leq(&nalgebra::dvector![5.0, 5.0])).unwrap();
//! m.add_named("cone", norm2(&x).leq(t)).unwrap();
//! ```

use crate::error::ModelError;
use crate::expr::{AffExpr, VecExpr};
use crate::var::{Var, VarVec};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// The sense of a linear constraint after normalisation to `expr (sense) 0`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Sense {
    /// `expr == 0`.
    Eq,
    /// `expr <= 0`.
    Le,
}

/// A convex constraint, not yet added to a model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Constraint {
    /// Rows `expr_i (sense) 0`.
    Linear {
        /// One expression per row.
        rows: Vec<AffExpr>,
        /// `== 0` or `<= 0`.
        sense: Sense,
        /// What the user wrote, for provenance (`"<="`, `"polytope"`, `"box"`, ...).
        form: String,
    },
    /// `||x||_2 <= t`.
    SecondOrderCone {
        /// The bound `t`.
        t: AffExpr,
        /// The vector `x`.
        x: Vec<AffExpr>,
    },
}

impl Constraint {
    /// The polytope `H v <= h`.
    ///
    /// ```
    /// use riskcone_dsl::{Model, Constraint};
    /// use nalgebra::{dmatrix, dvector};
    /// let mut m = Model::new();
    /// let v = m.add_vector("v", 2).unwrap();
    /// let c = Constraint::polytope(&dmatrix![1.0, 1.0; -1.0, 0.0], &v.expr(), &dvector![1.0, 0.0]);
    /// assert!(m.add(c.unwrap()).is_ok());
    /// ```
    pub fn polytope(
        h_mat: &DMatrix<f64>,
        v: &VecExpr,
        h: &DVector<f64>,
    ) -> Result<Constraint, ModelError> {
        if h_mat.ncols() != v.len() {
            return Err(ModelError::DimensionMismatch {
                what: "polytope H v <= h: columns of H".into(),
                expected: v.len(),
                found: h_mat.ncols(),
            });
        }
        if h_mat.nrows() != h.len() {
            return Err(ModelError::DimensionMismatch {
                what: "polytope H v <= h: length of h".into(),
                expected: h_mat.nrows(),
                found: h.len(),
            });
        }
        let hv = VecExpr::mul_matrix(h_mat, v)?;
        Ok(Constraint::Linear {
            rows: hv
                .0
                .into_iter()
                .zip(h.iter())
                .map(|(e, &k)| e - k)
                .collect(),
            sense: Sense::Le,
            form: "polytope".into(),
        })
    }

    /// The box `lower <= v <= upper` (infinite entries are skipped).
    pub fn boxed(
        v: &VecExpr,
        lower: &DVector<f64>,
        upper: &DVector<f64>,
    ) -> Result<Constraint, ModelError> {
        for (what, b) in [("box lower bound", lower), ("box upper bound", upper)] {
            if b.len() != v.len() {
                return Err(ModelError::DimensionMismatch {
                    what: what.into(),
                    expected: v.len(),
                    found: b.len(),
                });
            }
            if b.iter().any(|x| x.is_nan()) {
                return Err(ModelError::NonFinite { what: what.into() });
            }
        }
        let mut rows = Vec::new();
        for i in 0..v.len() {
            if upper[i] < lower[i] {
                return Err(ModelError::InvalidRisk {
                    what: format!("box entry {i}"),
                    why: format!("lower bound {} exceeds upper bound {}", lower[i], upper[i]),
                });
            }
            if upper[i].is_finite() {
                rows.push(&v[i] - upper[i]);
            }
            if lower[i].is_finite() {
                rows.push(lower[i] - &v[i]);
            }
        }
        Ok(Constraint::Linear {
            rows,
            sense: Sense::Le,
            form: "box".into(),
        })
    }

    /// Number of scalar rows this constraint makes.
    pub fn rows(&self) -> usize {
        match self {
            Constraint::Linear { rows, .. } => rows.len(),
            Constraint::SecondOrderCone { x, .. } => x.len() + 1,
        }
    }

    pub(crate) fn for_each_expr(&self, mut f: impl FnMut(&AffExpr)) {
        match self {
            Constraint::Linear { rows, .. } => rows.iter().for_each(f),
            Constraint::SecondOrderCone { t, x } => {
                f(t);
                x.iter().for_each(f)
            }
        }
    }
}

fn linear(rows: Vec<AffExpr>, sense: Sense, form: &str) -> Constraint {
    Constraint::Linear {
        rows,
        sense,
        form: form.into(),
    }
}

impl AffExpr {
    /// `self <= rhs`.
    pub fn leq<R: Into<AffExpr>>(&self, rhs: R) -> Constraint {
        linear(vec![self - rhs.into()], Sense::Le, "<=")
    }
    /// `self >= rhs`.
    pub fn geq<R: Into<AffExpr>>(&self, rhs: R) -> Constraint {
        linear(vec![rhs.into() - self], Sense::Le, ">=")
    }
    /// `self == rhs`.
    pub fn eq_to<R: Into<AffExpr>>(&self, rhs: R) -> Constraint {
        linear(vec![self - rhs.into()], Sense::Eq, "==")
    }
}

/// Constraint methods directly on a variable (`x.leq(3.0)`).
impl Var {
    /// `self <= rhs`.
    pub fn leq<R: Into<AffExpr>>(self, rhs: R) -> Constraint {
        AffExpr::from(self).leq(rhs)
    }
    /// `self >= rhs`.
    pub fn geq<R: Into<AffExpr>>(self, rhs: R) -> Constraint {
        AffExpr::from(self).geq(rhs)
    }
    /// `self == rhs`.
    pub fn eq_to<R: Into<AffExpr>>(self, rhs: R) -> Constraint {
        AffExpr::from(self).eq_to(rhs)
    }
}

fn elementwise(a: VecExpr, b: VecExpr, sense: Sense, flip: bool, form: &str) -> Constraint {
    assert_eq!(
        a.len(),
        b.len(),
        "elementwise constraint: lengths differ ({} vs {})",
        a.len(),
        b.len()
    );
    let rows =
        a.0.into_iter()
            .zip(b.0)
            .map(|(x, y)| if flip { y - x } else { x - y })
            .collect();
    linear(rows, sense, form)
}

impl VecExpr {
    /// `self <= rhs` elementwise.
    ///
    /// # Panics
    /// When the lengths differ.
    pub fn leq<R: Into<VecExpr>>(&self, rhs: R) -> Constraint {
        elementwise(self.clone(), rhs.into(), Sense::Le, false, "<=")
    }
    /// `self >= rhs` elementwise.
    ///
    /// # Panics
    /// When the lengths differ.
    pub fn geq<R: Into<VecExpr>>(&self, rhs: R) -> Constraint {
        elementwise(self.clone(), rhs.into(), Sense::Le, true, ">=")
    }
    /// `self == rhs` elementwise.
    ///
    /// # Panics
    /// When the lengths differ.
    pub fn eq_to<R: Into<VecExpr>>(&self, rhs: R) -> Constraint {
        elementwise(self.clone(), rhs.into(), Sense::Eq, false, "==")
    }
}

impl VarVec {
    /// `self <= rhs` elementwise.
    pub fn leq<R: Into<VecExpr>>(&self, rhs: R) -> Constraint {
        self.expr().leq(rhs)
    }
    /// `self >= rhs` elementwise.
    pub fn geq<R: Into<VecExpr>>(&self, rhs: R) -> Constraint {
        self.expr().geq(rhs)
    }
    /// `self == rhs` elementwise.
    pub fn eq_to<R: Into<VecExpr>>(&self, rhs: R) -> Constraint {
        self.expr().eq_to(rhs)
    }
}

/// The Euclidean norm of an affine vector, to be bounded above: `norm2(&v).leq(t)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Norm2(pub(crate) VecExpr);

/// `||v||_2`, for a second-order cone constraint `norm2(&v).leq(t)`.
pub fn norm2<V: Into<VecExpr>>(v: V) -> Norm2 {
    Norm2(v.into())
}

impl Norm2 {
    /// `||v||_2 <= t`, a second-order cone. (Only this direction is convex, so there is no
    /// `geq`.)
    pub fn leq<T: Into<AffExpr>>(self, t: T) -> Constraint {
        Constraint::SecondOrderCone {
            t: t.into(),
            x: self.0 .0,
        }
    }
}

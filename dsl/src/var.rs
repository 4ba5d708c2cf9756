//! Decision variables: handles, kinds and bounds.

use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicU64, Ordering};

/// Identifies one [`Model`](crate::Model), so that a handle from another model is caught.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct ModelId(pub(crate) u64);

impl ModelId {
    pub(crate) fn fresh() -> Self {
        static NEXT: AtomicU64 = AtomicU64::new(1);
        ModelId(NEXT.fetch_add(1, Ordering::Relaxed))
    }
}

/// A handle to one scalar decision variable of a model.
///
/// Handles are cheap to copy; they are only meaningful in the model that made them (using one
/// in another model is an error, not a silent mix-up).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Var {
    pub(crate) model: ModelId,
    pub(crate) index: usize,
}

impl Var {
    /// The column of this variable in the compiled [`ConeProgram`](crate::ConeProgram).
    pub fn index(&self) -> usize {
        self.index
    }

    /// The model this variable belongs to.
    pub fn model(&self) -> ModelId {
        self.model
    }
}

/// Whether a variable is continuous, binary or general integer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum VarKind {
    /// A real variable.
    Continuous,
    /// A variable in {0, 1}.
    Binary,
    /// A variable in Z (with finite bounds, which branch and bound needs).
    Integer,
}

impl VarKind {
    /// True for binary and general-integer variables.
    pub fn is_integer(self) -> bool {
        !matches!(self, VarKind::Continuous)
    }
}

/// Name, kind and bounds of one variable (`-inf`/`+inf` where unbounded).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VariableInfo {
    /// Display name, e.g. `x[3][1]`.
    pub name: String,
    /// Continuous, binary or integer.
    pub kind: VarKind,
    /// Lower bound (`f64::NEG_INFINITY` when none).
    #[serde(with = "crate::serde_f64")]
    pub lower: f64,
    /// Upper bound (`f64::INFINITY` when none).
    #[serde(with = "crate::serde_f64")]
    pub upper: f64,
}

/// A vector of variables, as made by [`Model::add_vector`](crate::Model::add_vector).
///
/// Index it for single [`Var`]s, or turn it into a [`VecExpr`](crate::VecExpr) for algebra
/// (`&A * &x` works directly for an nalgebra matrix `A`).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct VarVec(pub(crate) Vec<Var>);

impl VarVec {
    /// Number of entries.
    pub fn len(&self) -> usize {
        self.0.len()
    }
    /// True when it has no entries.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
    /// The entries as a slice.
    pub fn vars(&self) -> &[Var] {
        &self.0
    }
    /// Iterate over the entries.
    pub fn iter(&self) -> std::slice::Iter<'_, Var> {
        self.0.iter()
    }
    /// The affine expression vector of these variables.
    pub fn expr(&self) -> crate::VecExpr {
        crate::VecExpr::from(self)
    }
}

impl std::ops::Index<usize> for VarVec {
    type Output = Var;
    fn index(&self, i: usize) -> &Var {
        &self.0[i]
    }
}

impl From<Vec<Var>> for VarVec {
    fn from(v: Vec<Var>) -> Self {
        VarVec(v)
    }
}

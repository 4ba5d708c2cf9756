//! What the expansion of `riskcone::model!` calls besides the builder API: accessors whose
//! errors name the reference as written in the macro, and typed conversions whose errors point
//! at the user's expression. Not meant to be called by hand; it changes with the macro.

use crate::dynamics::Trajectory;
use crate::error::ModelError;
use crate::expr::{AffExpr, VecExpr};
use crate::options::Disjunction;
use crate::risk::UncertainPolytope;
use std::cell::RefCell;
use std::ops::{Bound, RangeBounds};

/// An out-of-range error of an accessor, told for the reference `src` of the macro
/// (`x[t][7]`); other errors unchanged.
fn at(src: &str, e: ModelError) -> ModelError {
    match e {
        ModelError::OutOfRange { what, index, valid } => ModelError::OutOfRange {
            what: format!("`{src}` in model! ({what})"),
            index,
            valid,
        },
        e => e,
    }
}

/// `x[t]`: the state at step `t`.
pub fn state(traj: &Trajectory, t: usize, src: &str) -> Result<VecExpr, ModelError> {
    traj.try_x(t).cloned().map_err(|e| at(src, e))
}

/// `u[t]`: the input at step `t`.
pub fn input(traj: &Trajectory, t: usize, src: &str) -> Result<VecExpr, ModelError> {
    traj.try_u(t).map(|u| u.expr()).map_err(|e| at(src, e))
}

/// `v[i]`: one component.
pub fn component(v: &VecExpr, i: usize, src: &str) -> Result<AffExpr, ModelError> {
    v.try_get(i).cloned().map_err(|e| at(src, e))
}

/// `v[a..b]` (any range form): a slice.
pub fn slice(
    v: &VecExpr,
    range: impl RangeBounds<usize>,
    src: &str,
) -> Result<VecExpr, ModelError> {
    v.try_slice(range).map_err(|e| at(src, e))
}

/// The longest placeholder of [`Deferred::slice`].
const PLACEHOLDER_MAX_LEN: usize = 4096;

/// The first accessor error inside closures (`(0..T).map(|t| u[t][0]^2).sum()`), where `?`
/// cannot return from the model: the accessor gives a placeholder of the asked shape, so the
/// closure runs to its end without a panic, and the statement returns the error before it
/// reaches the model.
#[derive(Debug, Default)]
pub struct Deferred(RefCell<Option<ModelError>>);

impl Deferred {
    /// No error yet.
    pub fn new() -> Self {
        Deferred::default()
    }

    /// The error seen first, if any (and none after).
    pub fn check(&self) -> Result<(), ModelError> {
        match self.0.take() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    fn keep<T>(&self, r: Result<T, ModelError>, placeholder: impl FnOnce() -> T) -> T {
        r.unwrap_or_else(|e| {
            self.0.borrow_mut().get_or_insert(e);
            placeholder()
        })
    }

    /// [`state`], with `x_0` in place of a step out of range.
    pub fn state(&self, traj: &Trajectory, t: usize, src: &str) -> VecExpr {
        let x0 = || traj.states().first().cloned().unwrap_or_default();
        self.keep(state(traj, t, src), x0)
    }

    /// [`input`], with `u_0` in place of a step out of range.
    pub fn input(&self, traj: &Trajectory, t: usize, src: &str) -> VecExpr {
        let u0 = || traj.inputs().first().map(|u| u.expr()).unwrap_or_default();
        self.keep(input(traj, t, src), u0)
    }

    /// [`component`], with zero in place of a component out of range.
    pub fn component(&self, v: &VecExpr, i: usize, src: &str) -> AffExpr {
        self.keep(component(v, i, src), AffExpr::zero)
    }

    /// [`slice`], with zeros of the asked length in place of a slice out of range.
    pub fn slice(&self, v: &VecExpr, range: impl RangeBounds<usize>, src: &str) -> VecExpr {
        let start = match range.start_bound() {
            Bound::Included(&a) => a,
            Bound::Excluded(&a) => a.saturating_add(1),
            Bound::Unbounded => 0,
        };
        let end = match range.end_bound() {
            Bound::Included(&b) => b.saturating_add(1),
            Bound::Excluded(&b) => b,
            Bound::Unbounded => v.len(),
        };
        // The asked length keeps the shapes of what follows in the closure; the cap keeps an
        // absurd range (`0..usize::MAX`) from exhausting memory.
        let len = end.saturating_sub(start).min(PLACEHOLDER_MAX_LEN);
        self.keep(slice(v, range, src), || VecExpr::zeros(len))
    }
}

/// A value that can stand for `polytope = ..` of an `avoid` statement.
#[diagnostic::on_unimplemented(
    message = "`polytope = ..` needs an `UncertainPolytope`, found `{Self}`",
    label = "not an `UncertainPolytope`",
    note = "give the obstacle's uncertain polytope at the event's step, e.g. `polytope = obstacles[j][t]` with `obstacles: Vec<Vec<UncertainPolytope>>`"
)]
pub trait AsPolytope {
    /// The polytope (cloned: the model keeps its own copy).
    fn as_polytope(&self) -> UncertainPolytope;
}

impl AsPolytope for UncertainPolytope {
    fn as_polytope(&self) -> UncertainPolytope {
        self.clone()
    }
}

impl AsPolytope for &UncertainPolytope {
    fn as_polytope(&self) -> UncertainPolytope {
        (*self).clone()
    }
}

/// `polytope = p`: the polytope `p` (by reference, so `obstacles[j]` is not moved).
pub fn as_polytope<P: AsPolytope + ?Sized>(p: &P) -> UncertainPolytope {
    p.as_polytope()
}

/// A value that can stand for `disjunction = ..` of an `avoid` statement.
#[diagnostic::on_unimplemented(
    message = "`disjunction = ..` needs a `Disjunction`, found `{Self}`",
    label = "not a `Disjunction`",
    note = "write `disjunction = hull`, `disjunction = big_m`, or a value of type `riskcone::dsl::Disjunction`"
)]
pub trait AsDisjunction {
    /// The disjunction.
    fn as_disjunction(&self) -> Disjunction;
}

impl AsDisjunction for Disjunction {
    fn as_disjunction(&self) -> Disjunction {
        *self
    }
}

impl AsDisjunction for &Disjunction {
    fn as_disjunction(&self) -> Disjunction {
        **self
    }
}

/// `disjunction = d`: the statement's disjunction `Some(d)`.
pub fn as_disjunction<D: AsDisjunction + ?Sized>(d: &D) -> Option<Disjunction> {
    Some(d.as_disjunction())
}

/// A value that can stand for `q = ..` of a `risk` or `avoid` statement: the affine map
/// `q(x)`.
#[diagnostic::on_unimplemented(
    message = "`q = ..` needs a vector of expressions (`VecExpr`), found `{Self}`",
    label = "not a vector of expressions",
    note = "write the vector's entries in brackets, e.g. `q = [x[t][0], x[t][1], 1]` for q(x_t) = [p_t; 1] (a scalar `e` is `[e]`)"
)]
pub trait IntoQ {
    /// The vector of expressions.
    fn into_q(self) -> VecExpr;
}

impl IntoQ for VecExpr {
    fn into_q(self) -> VecExpr {
        self
    }
}

impl IntoQ for &VecExpr {
    fn into_q(self) -> VecExpr {
        self.clone()
    }
}

impl IntoQ for crate::var::VarVec {
    fn into_q(self) -> VecExpr {
        self.expr()
    }
}

impl IntoQ for &crate::var::VarVec {
    fn into_q(self) -> VecExpr {
        self.expr()
    }
}

impl IntoQ for Vec<AffExpr> {
    fn into_q(self) -> VecExpr {
        VecExpr::from(self)
    }
}

impl IntoQ for nalgebra::DVector<f64> {
    fn into_q(self) -> VecExpr {
        VecExpr::from(self)
    }
}

impl IntoQ for &nalgebra::DVector<f64> {
    fn into_q(self) -> VecExpr {
        VecExpr::from(self)
    }
}

/// `q = e`: the vector of expressions `e`.
pub fn into_q(q: impl IntoQ) -> VecExpr {
    q.into_q()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Dynamics, Model};
    use nalgebra::{dmatrix, dvector};

    fn trajectory() -> Trajectory {
        let d = Dynamics::lti(dmatrix![1.0, 0.0; 0.0, 1.0], dmatrix![1.0; 0.0]).unwrap();
        Model::new()
            .add_dynamics("x", "u", &d, &dvector![1.0, 2.0], 3)
            .unwrap()
    }

    #[test]
    fn errors_name_the_reference_as_written() {
        let traj = trajectory();
        let e = state(&traj, 4, "x[t]").unwrap_err();
        assert_eq!(
            e.to_string(),
            "`x[t]` in model! (state 'x'): step 4 is out of range: the steps are 0..=3 (horizon 3)"
        );
        let x1 = state(&traj, 1, "x[1]").unwrap();
        let e = component(&x1, 2, "x[1][2]").unwrap_err();
        assert_eq!(
            e.to_string(),
            "`x[1][2]` in model! (vector expression): component 2 is out of range: the vector \
             has 2 components, 0..=1"
        );
        assert!(slice(&x1, 1..3, "x[1][1..3]").is_err());
        assert!(input(&traj, 3, "u[T]").is_err());
    }

    #[test]
    fn deferred_accessors_keep_the_first_error_and_give_placeholders_of_the_asked_shape() {
        let traj = trajectory();
        let d = Deferred::new();
        let x1 = d.state(&traj, 1, "x[1]");
        assert!(d.check().is_ok());
        assert_eq!(d.state(&traj, 9, "x[9]"), *traj.x(0));
        assert_eq!(d.input(&traj, 9, "u[9]").len(), 1);
        assert_eq!(d.component(&x1, 5, "x[1][5]"), AffExpr::zero());
        assert_eq!(d.slice(&x1, 1..3, "x[1][1..3]").len(), 2);
        assert_eq!(
            d.slice(&x1, 0..usize::MAX, "x[1][..]").len(),
            PLACEHOLDER_MAX_LEN
        );
        match d.check() {
            Err(ModelError::OutOfRange { what, index, .. }) => {
                assert!(what.starts_with("`x[9]`"), "{what}");
                assert_eq!(index, "step 9");
            }
            other => panic!("expected the first error, got {other:?}"),
        }
        assert!(d.check().is_ok(), "the error is returned once");
    }
}

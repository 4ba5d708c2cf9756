//! The [`Model`] builder: variables, statements and the objective.

use crate::constraint::Constraint;
use crate::error::ModelError;
use crate::expr::AffExpr;
use crate::quad::QuadExpr;
use crate::risk::statement::RiskStatement;
use crate::var::{ModelId, Var, VarKind, VarVec, VariableInfo};
use nalgebra::DVector;
use serde::{Deserialize, Serialize};
use std::collections::HashSet;

/// Identifies a statement of a model (its position in the order of addition).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct StatementId(pub usize);

/// What one statement of a model says.
#[derive(Clone, Debug, PartialEq)]
pub enum StatementBody {
    /// A convex constraint.
    Constraint(Constraint),
    /// The dynamics equalities `x_{t+1} = A_t x_t + B_t u_t`, one block per step.
    Dynamics {
        /// One block of equality rows per step `t = 0..T-1` (`x_{t+1} - A_t x_t - B_t u_t`).
        steps: Vec<Vec<AffExpr>>,
    },
    /// A risk statement (chance or CVaR constraint, avoidance, joint avoidance).
    Risk(Box<RiskStatement>),
}

/// One statement with its label.
#[derive(Clone, Debug, PartialEq)]
pub struct Statement {
    /// The user's label, or a generated one (`"constraint #3"`).
    pub label: String,
    /// What it says.
    pub body: StatementBody,
}

/// Minimise or maximise.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ObjectiveSense {
    /// Minimise a convex objective.
    Minimize,
    /// Maximise a concave objective.
    Maximize,
}

/// A planning problem under construction.
///
/// ```
/// use riskcone_dsl::Model;
/// let mut m = Model::new();
/// let x = m.add_bounded("x", 0.0, 4.0).unwrap();
/// let y = m.add_var("y").unwrap();
/// m.add_named("sum", (x + y).leq(3.0)).unwrap();
/// m.minimize((x - 1.0).square() - y);
/// let program = m.compile().unwrap();
/// assert_eq!(program.n, 2);
/// ```
#[derive(Clone, Debug)]
pub struct Model {
    pub(crate) id: ModelId,
    pub(crate) vars: Vec<VariableInfo>,
    names: HashSet<String>,
    pub(crate) statements: Vec<Statement>,
    pub(crate) objective: Option<(ObjectiveSense, QuadExpr)>,
    pub(crate) options: CompileOptions,
}

/// Options of the compiler.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CompileOptions {
    /// Drop avoidance faces that bounds prove can never be satisfied, and whole groups whose
    /// obstacle is provably avoided over the reachable set (default true). Either way the
    /// feasible set is the same.
    pub presolve: bool,
}

impl Default for CompileOptions {
    fn default() -> Self {
        CompileOptions { presolve: true }
    }
}

impl Default for Model {
    fn default() -> Self {
        Model::new()
    }
}

impl Model {
    /// An empty model.
    pub fn new() -> Self {
        Model {
            id: ModelId::fresh(),
            vars: Vec::new(),
            names: HashSet::new(),
            statements: Vec::new(),
            objective: None,
            options: CompileOptions::default(),
        }
    }

    /// The compiler's options.
    pub fn compile_options(&self) -> CompileOptions {
        self.options
    }

    /// Set the compiler's options.
    pub fn set_compile_options(&mut self, options: CompileOptions) {
        self.options = options;
    }

    /// This model's identity (handles carry it).
    pub fn id(&self) -> ModelId {
        self.id
    }

    /// Number of scalar variables so far.
    pub fn num_vars(&self) -> usize {
        self.vars.len()
    }

    /// Name, kind and bounds of a variable.
    pub fn variable(&self, v: Var) -> Result<&VariableInfo, ModelError> {
        self.check_var(v, "variable lookup")?;
        Ok(&self.vars[v.index])
    }

    /// The statements so far.
    pub fn statements(&self) -> &[Statement] {
        &self.statements
    }

    pub(crate) fn claim_name(&mut self, name: &str) -> Result<(), ModelError> {
        if !self.names.insert(name.to_string()) {
            return Err(ModelError::DuplicateName { name: name.into() });
        }
        Ok(())
    }

    pub(crate) fn push_var(&mut self, name: String, kind: VarKind, lower: f64, upper: f64) -> Var {
        let v = Var {
            model: self.id,
            index: self.vars.len(),
        };
        self.vars.push(VariableInfo {
            name,
            kind,
            lower,
            upper,
        });
        v
    }

    fn checked_var(
        &mut self,
        name: &str,
        kind: VarKind,
        lower: f64,
        upper: f64,
    ) -> Result<Var, ModelError> {
        check_bounds(name, kind, lower, upper)?;
        self.claim_name(name)?;
        Ok(self.push_var(name.into(), kind, lower, upper))
    }

    /// A free continuous variable.
    pub fn add_var(&mut self, name: &str) -> Result<Var, ModelError> {
        self.checked_var(name, VarKind::Continuous, f64::NEG_INFINITY, f64::INFINITY)
    }

    /// A continuous variable with bounds (either may be infinite).
    pub fn add_bounded(&mut self, name: &str, lower: f64, upper: f64) -> Result<Var, ModelError> {
        self.checked_var(name, VarKind::Continuous, lower, upper)
    }

    /// A binary variable.
    pub fn add_binary(&mut self, name: &str) -> Result<Var, ModelError> {
        self.checked_var(name, VarKind::Binary, 0.0, 1.0)
    }

    /// A general-integer variable with finite bounds.
    pub fn add_integer(&mut self, name: &str, lower: f64, upper: f64) -> Result<Var, ModelError> {
        self.checked_var(name, VarKind::Integer, lower, upper)
    }

    /// A vector of free continuous variables named `name[0]`, `name[1]`, ...
    pub fn add_vector(&mut self, name: &str, n: usize) -> Result<VarVec, ModelError> {
        let inf = DVector::from_element(n, f64::INFINITY);
        self.add_vector_bounded(name, &(-&inf), &inf)
    }

    /// A vector of continuous variables with elementwise bounds.
    pub fn add_vector_bounded(
        &mut self,
        name: &str,
        lower: &DVector<f64>,
        upper: &DVector<f64>,
    ) -> Result<VarVec, ModelError> {
        self.vector_of(name, VarKind::Continuous, lower, upper)
    }

    /// A vector of binary variables.
    pub fn add_binary_vector(&mut self, name: &str, n: usize) -> Result<VarVec, ModelError> {
        self.vector_of(
            name,
            VarKind::Binary,
            &DVector::zeros(n),
            &DVector::from_element(n, 1.0),
        )
    }

    /// A vector of general-integer variables with finite elementwise bounds.
    pub fn add_integer_vector(
        &mut self,
        name: &str,
        lower: &DVector<f64>,
        upper: &DVector<f64>,
    ) -> Result<VarVec, ModelError> {
        self.vector_of(name, VarKind::Integer, lower, upper)
    }

    pub(crate) fn vector_of(
        &mut self,
        name: &str,
        kind: VarKind,
        lower: &DVector<f64>,
        upper: &DVector<f64>,
    ) -> Result<VarVec, ModelError> {
        if lower.len() != upper.len() {
            return Err(ModelError::DimensionMismatch {
                what: format!("bounds of vector '{name}'"),
                expected: lower.len(),
                found: upper.len(),
            });
        }
        for i in 0..lower.len() {
            check_bounds(&format!("{name}[{i}]"), kind, lower[i], upper[i])?;
        }
        self.claim_name(name)?;
        Ok(VarVec(
            (0..lower.len())
                .map(|i| self.push_var(format!("{name}[{i}]"), kind, lower[i], upper[i]))
                .collect(),
        ))
    }

    /// Add a constraint; its label is generated (`constraint #k`).
    pub fn add(&mut self, c: Constraint) -> Result<StatementId, ModelError> {
        let label = format!("constraint #{}", self.statements.len());
        self.add_statement(label, StatementBody::Constraint(c))
    }

    /// Add a constraint with a label (shown in the cone program's provenance).
    pub fn add_named(&mut self, label: &str, c: Constraint) -> Result<StatementId, ModelError> {
        self.add_statement(label.into(), StatementBody::Constraint(c))
    }

    pub(crate) fn add_statement(
        &mut self,
        label: String,
        body: StatementBody,
    ) -> Result<StatementId, ModelError> {
        self.validate_body(&label, &body)?;
        self.statements.push(Statement { label, body });
        Ok(StatementId(self.statements.len() - 1))
    }

    fn validate_body(&self, label: &str, body: &StatementBody) -> Result<(), ModelError> {
        let mut result = Ok(());
        let mut check = |e: &AffExpr| {
            if result.is_ok() {
                result = self.check_expr(e, label);
            }
        };
        match body {
            StatementBody::Constraint(c) => c.for_each_expr(&mut check),
            StatementBody::Dynamics { steps } => steps.iter().flatten().for_each(&mut check),
            StatementBody::Risk(r) => r.for_each_expr(&mut check),
        }
        result
    }

    pub(crate) fn check_var(&self, v: Var, what: &str) -> Result<(), ModelError> {
        if v.model != self.id || v.index >= self.vars.len() {
            return Err(ModelError::ForeignVariable {
                what: what.into(),
                index: v.index,
            });
        }
        Ok(())
    }

    pub(crate) fn check_expr(&self, e: &AffExpr, what: &str) -> Result<(), ModelError> {
        if !e.is_finite() {
            return Err(ModelError::NonFinite { what: what.into() });
        }
        for (v, _) in &e.terms {
            self.check_var(*v, what)?;
        }
        Ok(())
    }

    /// Minimise a convex objective (linear plus convex quadratic; convexity is checked when
    /// the model compiles). Replaces any earlier objective.
    pub fn minimize<Q: Into<QuadExpr>>(&mut self, objective: Q) {
        self.objective = Some((ObjectiveSense::Minimize, objective.into()));
    }

    /// Maximise a concave objective. Replaces any earlier objective.
    pub fn maximize<Q: Into<QuadExpr>>(&mut self, objective: Q) {
        self.objective = Some((ObjectiveSense::Maximize, objective.into()));
    }

    /// Keep only the points whose objective is at least as good as `u` (at most `u` when
    /// minimising, at least `u` when maximising), as a second-order cone statement
    /// ([`QuadExpr::leq`]).
    ///
    /// With a known feasible point of value `u` (a warm start, an earlier plan) every optimum
    /// survives. A bound oracle that sees second-order cones (riskcone-backends' `LpBounds`
    /// and `ReusedLpBounds`, through [`Model::compile_with`]) then proves Big-M constants and
    /// presolves over the smaller convex part: smaller constants, and avoidance groups the
    /// better points cannot reach are dropped with their binaries. (The default interval
    /// propagation of [`Model::compile`] ignores cone rows, so it gains nothing.) Without such
    /// a point the model may become infeasible.
    ///
    /// ```
    /// use riskcone_dsl::Model;
    /// let mut m = Model::new();
    /// let x = m.add_bounded("x", -5.0, 5.0).unwrap();
    /// m.minimize(riskcone_dsl::AffExpr::from(x).square() - 2.0 * x); // (x - 1)^2 - 1
    /// m.add_objective_cutoff(3.0).unwrap(); // x in [-1, 3]
    /// let p = m.compile().unwrap();
    /// assert!(p.max_violation(&[3.0 - 1e-9]) < 1e-6);
    /// assert!(p.max_violation(&[3.5]) > 0.1);
    /// ```
    ///
    /// Errors: no objective set yet, a non-finite `u`, an objective that is not convex.
    pub fn add_objective_cutoff(&mut self, u: f64) -> Result<StatementId, ModelError> {
        let (sense, objective) = self
            .objective
            .clone()
            .ok_or_else(|| ModelError::NotConvex {
                what: "objective cutoff".into(),
                why: "the model has no objective yet".into(),
            })?;
        let c = match sense {
            ObjectiveSense::Minimize => objective.leq(u)?,
            ObjectiveSense::Maximize => (-objective).leq(-u)?,
        };
        self.add_named("objective cutoff", c)
    }

    /// The objective, if one was set.
    pub fn objective(&self) -> Option<&(ObjectiveSense, QuadExpr)> {
        self.objective.as_ref()
    }
}

fn check_bounds(name: &str, kind: VarKind, lower: f64, upper: f64) -> Result<(), ModelError> {
    if lower.is_nan() || upper.is_nan() || lower > upper || lower == f64::INFINITY {
        return Err(ModelError::InvalidBounds {
            name: name.into(),
            lower,
            upper,
        });
    }
    if kind == VarKind::Integer && !(lower.is_finite() && upper.is_finite()) {
        return Err(ModelError::UnboundedInteger { name: name.into() });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn duplicate_names_and_foreign_variables_are_errors() {
        let mut m = Model::new();
        m.add_var("x").unwrap();
        assert!(matches!(
            m.add_vector("x", 2),
            Err(ModelError::DuplicateName { .. })
        ));
        let mut other = Model::new();
        let y = other.add_var("y").unwrap();
        assert!(matches!(
            m.add(y.leq(1.0)),
            Err(ModelError::ForeignVariable { .. })
        ));
    }

    #[test]
    fn bad_bounds_are_errors() {
        let mut m = Model::new();
        assert!(m.add_bounded("a", 2.0, 1.0).is_err());
        assert!(m.add_bounded("b", f64::NAN, 1.0).is_err());
        assert!(matches!(
            m.add_integer("k", 0.0, f64::INFINITY),
            Err(ModelError::UnboundedInteger { .. })
        ));
        let x = m.add_var("x").unwrap();
        assert!(matches!(
            m.add((x * f64::NAN).leq(1.0)),
            Err(ModelError::NonFinite { .. })
        ));
    }
}

//! The syntax tree of a `model!` block: one [`Item`] per statement, Rust expressions kept as
//! `syn::Expr` so that they are emitted unchanged.

use proc_macro2::Span;
use syn::{Expr, Ident, LitStr, Pat, Path};

/// A whole `model! { ... }` block.
pub struct ModelInput {
    /// `crate = path;` (default `::riskcone`).
    pub krate: Option<Path>,
    /// The statements in source order.
    pub items: Vec<Item>,
}

/// One statement of the block.
// Built once per macro call; boxing the variants would only add noise.
#[allow(clippy::large_enum_variant)]
pub enum Item {
    /// `horizon T = expr;`
    Horizon { name: Ident, value: Expr },
    /// `state x[n] = x0;` or `input u[m];`
    Signal(Signal),
    /// `dynamics x[t+1] == A * x[t] + B * u[t];`
    Dynamics(DynamicsItem),
    /// `var y;`, `binary z[3];`, `integer k in [0, 4];`
    Var(VarDecl),
    /// `constraint ["label":] lhs (<=|>=|==) rhs;`
    Constraint(ConstraintItem),
    /// `risk "label" with chance(eps = ..) { q = .., delta = .. };`
    Risk(RiskItem),
    /// `avoid "label" with chance(eps = ..), .. for j in .., t in .. { q = .., polytope = .. };`
    Avoid(AvoidItem),
    /// `minimize expr;` / `maximize expr;`
    Objective(Objective),
    /// `presolve = bool;`
    Presolve { keyword: Ident, value: Expr },
    /// `for pat in range { items }`
    For(ForItem),
}

/// A state or input of the trajectory.
pub struct Signal {
    /// `state` or `input`.
    pub keyword: Ident,
    /// Its name.
    pub name: Ident,
    /// The declared dimension, when given.
    pub dim: Option<Expr>,
    /// The initial state `x0` (states only).
    pub init: Option<Expr>,
}

/// `dynamics x[t+1] == A * x[t] + B * u[t];`
pub struct DynamicsItem {
    /// The keyword (for spans).
    pub keyword: Ident,
    /// The whole equation as written (for spans).
    pub equation: Expr,
    /// `x` of `x[t+1]`.
    pub next_state: Ident,
    /// The step variable `t` of `x[t+1]`.
    pub step: Ident,
    /// `A` (a Rust expression; time-varying when it mentions `t`).
    pub a: Expr,
    /// `x` of `x[t]`.
    pub state: Ident,
    /// `B`.
    pub b: Expr,
    /// `u` of `u[t]`.
    pub input: Ident,
    /// `x0` of a trailing `, x[0] == x0` (instead of `state x[n] = x0;`).
    pub init: Option<Expr>,
}

/// Scalar or vector variable kinds.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum VarKind {
    /// `var`
    Continuous,
    /// `binary`
    Binary,
    /// `integer`
    Integer,
}

/// A variable declaration.
pub struct VarDecl {
    /// The keyword (for spans).
    pub keyword: Ident,
    /// Continuous, binary or integer.
    pub kind: VarKind,
    /// Its name.
    pub name: Ident,
    /// `Some(n)` for a vector `name[n]`.
    pub len: Option<Expr>,
    /// `in [lower, upper]`.
    pub bounds: Option<(Expr, Expr)>,
}

/// Comparison of a constraint.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Cmp {
    /// `<=`
    Le,
    /// `>=`
    Ge,
    /// `==`
    Eq,
}

/// `constraint ["label":] lhs cmp rhs;`
pub struct ConstraintItem {
    /// The label expression (a string literal or any `AsRef<str>`).
    pub label: Option<Expr>,
    /// The whole comparison as written (for spans).
    pub whole: Expr,
    /// Left side.
    pub lhs: Expr,
    /// The comparison.
    pub cmp: Cmp,
    /// Right side.
    pub rhs: Expr,
}

/// Chance or CVaR.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum RiskKind {
    /// `chance(eps = ..)`
    Chance,
    /// `cvar(eps = ..)`
    Cvar,
}

/// Trusted or robust moments.
#[allow(clippy::large_enum_variant)]
pub enum MomentsSpec {
    /// No `robust(..)` clause.
    Trusted,
    /// `robust(beta = b)` or `robust(beta_mean = a, beta_cov = b)`, `nd` for `robust_nd`.
    Robust {
        /// The clause keyword (for spans).
        keyword: Ident,
        /// `MomentBeta::split(b)` or `MomentBeta::new(a, b)`.
        beta: Beta,
        /// `robust_nd`: the n-dimensional mean bound.
        nd: bool,
    },
}

/// The confidence parameters of robust moments.
pub enum Beta {
    /// `beta = b`, split equally.
    Split(Expr),
    /// `beta_mean = a, beta_cov = b`.
    Explicit(Expr, Expr),
}

/// Where Big-M comes from.
pub enum BigMSpec {
    /// `big_m = derived` (and the default).
    Derived,
    /// `big_m = M`
    User(Expr),
    /// `big_m = tightest(M)`
    Tightest(Expr),
}

/// The `disjunction = ..` clause of an avoid statement.
pub enum DisjunctionSpec {
    /// `disjunction = big_m`: the paper's Big-M rows.
    BigM,
    /// `disjunction = hull`: the convex-hull (perspective) form.
    Hull,
    /// `disjunction = expr`, any expression of type `Disjunction`.
    Expr(Expr),
}

/// The `with ...` clauses of a risk or avoid statement.
pub struct RiskClauses {
    /// Chance or CVaR.
    pub kind: RiskKind,
    /// The risk level.
    pub eps: Expr,
    /// Trusted or robust.
    pub moments: MomentsSpec,
    /// Big-M (avoid only).
    pub big_m: Option<(Ident, BigMSpec)>,
    /// Big-M or hull (avoid only); `None` follows the model's compile options.
    pub disjunction: Option<(Ident, DisjunctionSpec)>,
    /// `allocation = expr` (a `JointAllocation` for joint avoid, a `ModeAllocation` otherwise).
    pub allocation: Option<(Ident, Expr)>,
}

/// `risk "label" with ... { q = .., delta = .. };`
pub struct RiskItem {
    /// The keyword (for spans).
    pub keyword: Ident,
    /// The label.
    pub label: Expr,
    /// Kind, eps, moments.
    pub clauses: RiskClauses,
    /// `q(x)`.
    pub q: Expr,
    /// The distribution of `delta`.
    pub delta: Expr,
}

/// One `pat in iter` of an avoid statement.
pub struct Binding {
    /// The pattern (an identifier or a tuple of them).
    pub pat: Pat,
    /// The iterator.
    pub iter: Expr,
}

/// `avoid [each] "label" with ... for bindings { q = .., polytope = .. };`
pub struct AvoidItem {
    /// The keyword (for spans).
    pub keyword: Ident,
    /// `each`: one risk budget per event (`Model::avoid`), else one joint budget.
    pub each: bool,
    /// The label.
    pub label: Expr,
    /// Kind, eps, moments, Big-M, allocation.
    pub clauses: RiskClauses,
    /// The quantifiers over obstacles and steps, outermost first.
    pub bindings: Vec<Binding>,
    /// `obstacle = ..` (default: the first bound name).
    pub obstacle: Option<Expr>,
    /// `step = ..` (default: the last bound name).
    pub step: Option<Expr>,
    /// `q = ..`.
    pub q: Expr,
    /// `polytope = ..`.
    pub polytope: Expr,
    /// The `{ ... }` body (for spans).
    pub body_span: Span,
}

/// `minimize` or `maximize`.
pub struct Objective {
    /// The keyword.
    pub keyword: Ident,
    /// True for `maximize`.
    pub maximize: bool,
    /// The objective.
    pub expr: Expr,
}

/// `for pat in range { items }`
pub struct ForItem {
    /// The `for` keyword (for spans).
    pub for_span: Span,
    /// The loop pattern.
    pub pat: Pat,
    /// The range or iterator.
    pub iter: Expr,
    /// The body.
    pub items: Vec<Item>,
}

/// A label for a statement: a string literal or a Rust expression.
pub fn label_of(lit: LitStr) -> Expr {
    Expr::Lit(syn::ExprLit {
        attrs: Vec::new(),
        lit: syn::Lit::Str(lit),
    })
}

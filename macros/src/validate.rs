//! Checks on the syntax tree before expansion: names (declared once, before use), index arity,
//! literal risk levels, convexity of what is written, one objective. Every error is collected;
//! a block without errors comes out as a [`Checked`] model, the only input of expansion.

use crate::ast::*;
use crate::symbols::{
    as_norm2, base_of, children, contains_var, find_norm, find_square, for_each_ref, is_square,
    literal_value, pat_idents, single_ident, visit_items, SymKind, Symbols, VarRef,
};
use proc_macro2::Span;
use quote::ToTokens;
use std::collections::HashMap;
use syn::{BinOp, Expr, Ident, UnOp};

/// A block that passed every check, with what expansion needs resolved.
pub struct Checked {
    /// The statements, as parsed.
    pub input: ModelInput,
    /// Every declared variable.
    pub symbols: Symbols,
    /// The trajectory, when the block has a `dynamics` statement.
    pub trajectory: Option<TrajectoryDecl>,
}

/// The trajectory's declarations, gathered from `horizon`, `state`, `input` and `dynamics`.
pub struct TrajectoryDecl {
    /// The horizon's name (a `usize` binding in the expansion).
    pub horizon: Ident,
    /// The state's name.
    pub state: Ident,
    /// The state's declared dimension, when given.
    pub state_dim: Option<Expr>,
    /// The input's name.
    pub input: Ident,
    /// The input's declared dimension, when given.
    pub input_dim: Option<Expr>,
    /// The initial state `x_0`, from `state x[n] = x0;` or the dynamics' `, x[0] == x0`.
    pub x0: Expr,
}

/// A block with errors: its statements (for a result of the right type) and every error.
pub struct Rejected {
    /// The statements, as parsed.
    pub input: ModelInput,
    /// The errors, in source order per check.
    pub errors: Vec<syn::Error>,
}

struct Checker<'s> {
    errors: Vec<syn::Error>,
    /// Declared names with the span of their declaration.
    declared: HashMap<String, Span>,
    /// Names that may be used now (states and inputs only after `dynamics`).
    syms: Symbols,
    /// Every declaration in the block, to tell "used before declared" from "unknown".
    all: &'s Symbols,
    horizon: Option<Ident>,
    signals: HashMap<String, SymKind>,
    dynamics: Option<Span>,
    objective: Option<Span>,
    loop_vars: Vec<String>,
    init_in_dynamics: bool,
    state_init_given: bool,
}

const RESERVED: &[&str] = &["model", "trajectory", "norm2", "sum_squares", "inf"];

/// Check the block. `complete` is false when statements were dropped by the parser (one of
/// them may be the objective, so its absence is not reported).
pub fn validate(input: ModelInput, complete: bool) -> Result<Checked, Rejected> {
    let all = Symbols::declared_in(&input.items);
    let mut c = Checker {
        errors: Vec::new(),
        declared: HashMap::new(),
        syms: Symbols::default(),
        all: &all,
        horizon: None,
        signals: HashMap::new(),
        dynamics: None,
        objective: None,
        loop_vars: Vec::new(),
        init_in_dynamics: false,
        state_init_given: false,
    };
    visit_items(&input.items, &mut |item| {
        if let Item::Dynamics(d) = item {
            c.init_in_dynamics |= d.init.is_some();
        }
    });
    c.items(&input.items, 0);
    for (name, kind) in &c.signals {
        if c.dynamics.is_none() {
            let what = if *kind == SymKind::State {
                "state"
            } else {
                "input"
            };
            c.errors.push(syn::Error::new(
                c.declared[name],
                format!(
                    "the {what} `{name}` has no dynamics: add \
                     `dynamics x[t+1] == A * x[t] + B * u[t];` after the state and input"
                ),
            ));
        }
    }
    if c.objective.is_none() && complete {
        c.errors.push(syn::Error::new(
            Span::call_site(),
            "the model has no objective: add `minimize <expr>;` or `maximize <expr>;` \
             (`minimize 0;` for a feasibility problem)",
        ));
    }
    let errors = c.errors;
    if !errors.is_empty() {
        return Err(Rejected { input, errors });
    }
    let trajectory = trajectory_decl(&input.items);
    Ok(Checked {
        input,
        symbols: all,
        trajectory,
    })
}

/// The trajectory of a block that passed the checks (which make every part present once the
/// block has `dynamics`).
fn trajectory_decl(items: &[Item]) -> Option<TrajectoryDecl> {
    let (mut horizon, mut state, mut input, mut dynamics) = (None, None, None, None);
    visit_items(items, &mut |item| match item {
        Item::Horizon { name, .. } => horizon = Some(name),
        Item::Signal(s) if s.keyword == "state" => state = Some(s),
        Item::Signal(s) => input = Some(s),
        Item::Dynamics(d) => dynamics = Some(d),
        _ => {}
    });
    let (horizon, state, input, dynamics) = (horizon?, state?, input?, dynamics?);
    Some(TrajectoryDecl {
        horizon: horizon.clone(),
        state: state.name.clone(),
        state_dim: state.dim.clone(),
        input: input.name.clone(),
        input_dim: input.dim.clone(),
        x0: state.init.clone().or_else(|| dynamics.init.clone())?,
    })
}

impl Checker<'_> {
    fn err(&mut self, span: Span, msg: impl std::fmt::Display) {
        self.errors.push(syn::Error::new(span, msg));
    }

    fn err_at(&mut self, t: &dyn ToTokens, msg: impl std::fmt::Display) {
        self.errors.push(syn::Error::new_spanned(t, msg));
    }

    fn declare(&mut self, name: &Ident, kind: Option<SymKind>) {
        let s = name.to_string();
        if RESERVED.contains(&s.as_str()) {
            self.err_at(
                name,
                format!(
                    "`{s}` is reserved in model! (a field of the result or a built-in): rename it"
                ),
            );
            return;
        }
        if let Some(first) = self.declared.get(&s).copied() {
            let mut e = syn::Error::new_spanned(
                name,
                format!("the name `{s}` is declared twice: rename one of them (names are unique in a model)"),
            );
            e.combine(syn::Error::new(
                first,
                format!("`{s}` is first declared here"),
            ));
            self.errors.push(e);
            return;
        }
        self.declared.insert(s.clone(), name.span());
        if let Some(k) = kind {
            self.syms.map.insert(s, k);
        }
    }

    fn items(&mut self, items: &[Item], depth: usize) {
        for item in items {
            self.item(item, depth);
        }
    }

    fn item(&mut self, item: &Item, depth: usize) {
        match item {
            Item::Horizon { name, .. } => {
                if depth > 0 {
                    self.err_at(
                        name,
                        "declare the horizon at the top of model!, not inside `for`",
                    );
                }
                if self.horizon.is_some() {
                    self.err_at(name, "a model has one horizon: remove this one");
                }
                self.declare(name, None);
                self.horizon = Some(name.clone());
            }
            Item::Signal(s) => {
                if depth > 0 {
                    self.err_at(&s.name, "declare states and inputs outside `for`");
                }
                let kind = if s.keyword == "state" {
                    SymKind::State
                } else {
                    SymKind::Input
                };
                if self.signals.values().any(|k| *k == kind) {
                    self.err_at(
                        &s.name,
                        format!("a model has one {}: remove this one", s.keyword),
                    );
                }
                // The initial value may also come with the dynamics (`, x[0] == x0`).
                if kind == SymKind::State && s.init.is_none() && !self.init_in_dynamics {
                    self.err_at(
                        &s.name,
                        format!(
                            "the state needs its initial value: write `state {0}[n] = x0;` or \
                             end the dynamics with `, {0}[0] == x0`",
                            s.name
                        ),
                    );
                }
                if self.dynamics.is_some() {
                    self.err_at(&s.name, "declare states and inputs before `dynamics`");
                }
                self.state_init_given |= s.init.is_some();
                self.declare(&s.name, None);
                self.signals.insert(s.name.to_string(), kind);
            }
            Item::Dynamics(d) => self.dynamics_item(d, depth),
            Item::Var(v) => {
                if depth > 0 {
                    self.err_at(
                        &v.name,
                        format!(
                            "declare variables outside `for` (one name per model): use a vector \
                             `{} {}[n];` and index it",
                            v.keyword, v.name
                        ),
                    );
                }
                if v.kind == VarKind::Integer && v.bounds.is_none() {
                    self.err_at(
                        &v.name,
                        format!(
                            "an integer variable needs finite bounds: write `integer {} in [lower, upper];`",
                            v.name
                        ),
                    );
                }
                let kind = if v.len.is_some() {
                    SymKind::Vector
                } else {
                    SymKind::Scalar
                };
                self.declare(&v.name, Some(kind));
            }
            Item::Constraint(c) => self.constraint(c),
            Item::Risk(r) => {
                self.clauses(&r.clauses, false);
                self.check_refs(&r.q);
                self.mentions_var(&r.q, "the risk statement's q");
            }
            Item::Avoid(a) => self.avoid(a),
            Item::Objective(o) => {
                if let Some(first) = self.objective {
                    let mut e = syn::Error::new_spanned(
                        &o.keyword,
                        "a model has one objective: remove one",
                    );
                    e.combine(syn::Error::new(first, "the first objective is here"));
                    self.errors.push(e);
                }
                if depth > 0 {
                    self.err_at(&o.keyword, "state the objective outside `for`");
                }
                self.objective = Some(o.keyword.span());
                self.check_refs(&o.expr);
                if literal_value(&o.expr).is_none() {
                    self.mentions_var(&o.expr, "the objective");
                }
                if let Some(n) = find_norm(&o.expr) {
                    self.err_at(
                        n,
                        "norm2(..) is a constraint form: bound it with a new variable \
                         (`var s; constraint norm2(v) <= s;`) and use `s` in the objective",
                    );
                }
                self.objective_convexity(&o.expr, if o.maximize { -1.0 } else { 1.0 }, o.maximize);
            }
            Item::Presolve { .. } => {}
            Item::For(f) => {
                let names = pat_idents(&f.pat);
                for n in &names {
                    if self.all.map.contains_key(&n.to_string()) {
                        self.err_at(
                            n,
                            format!("the loop variable `{n}` shadows the model variable `{n}`: rename it"),
                        );
                    }
                }
                self.loop_vars.extend(names.iter().map(|n| n.to_string()));
                self.items(&f.items, depth + 1);
                self.loop_vars.truncate(self.loop_vars.len() - names.len());
            }
        }
    }

    fn dynamics_item(&mut self, d: &DynamicsItem, depth: usize) {
        if depth > 0 {
            self.err_at(
                &d.keyword,
                "state the dynamics outside `for` (they cover every step)",
            );
        }
        if self.dynamics.is_some() {
            self.err_at(
                &d.keyword,
                "a model has one `dynamics` statement: remove this one",
            );
            return;
        }
        if self.horizon.is_none() {
            self.err_at(
                &d.keyword,
                "dynamics need a horizon: add `horizon T = <steps>;` before them",
            );
        }
        let check =
            |this: &mut Self, name: &Ident, want: SymKind, decl: &str| match this
                .signals
                .get(&name.to_string())
            {
                Some(k) if *k == want => {}
                _ => {
                    this.err_at(
                        name,
                        format!(
                    "`{name}` is not {decl} of this model: declare it with `{} {name}[n]{}` \
                     before the dynamics, or fix the name",
                    &decl[decl.find(' ').map_or(0, |i| i + 1)..],
                    if want == SymKind::State { " = x0;" } else { ";" }
                ),
                    )
                }
            };
        check(self, &d.next_state, SymKind::State, "a state");
        check(self, &d.state, SymKind::State, "a state");
        check(self, &d.input, SymKind::Input, "an input");
        if d.next_state != d.state {
            self.err_at(
                &d.state,
                format!(
                    "the same state on both sides: `{0}[t+1] == A * {0}[t] + ..`",
                    d.next_state
                ),
            );
        }
        if let Some(init) = &d.init {
            if self.signals.contains_key(&d.state.to_string()) {
                let given_twice = self
                    .declared
                    .get(&d.state.to_string())
                    .is_some_and(|_| self.state_init_given);
                if given_twice {
                    self.err_at(
                        init,
                        "the initial state is given twice (in `state .. = x0` and here): keep one",
                    );
                }
            }
        }
        self.dynamics = Some(d.keyword.span());
        for (name, kind) in self.signals.clone() {
            self.syms.map.insert(name, kind);
        }
    }

    /// Arity and declaration order of every reference in `e`.
    fn check_refs(&mut self, e: &Expr) {
        let mut errs = Vec::new();
        for_each_ref(e, self.all, &mut |node, r| {
            let name = match &r {
                Ok(VarRef::Scalar(i))
                | Ok(VarRef::Vector(i, _))
                | Ok(VarRef::Signal(_, i, _, _)) => (*i).clone(),
                Err(_) => match single_ident(base_of(node)) {
                    Some(i) => i,
                    None => return,
                },
            };
            if let Err(e) = r {
                errs.push(e);
                return;
            }
            if !self.syms.map.contains_key(&name.to_string()) {
                let msg = match self.all.map.get(&name.to_string()) {
                    Some(SymKind::State) | Some(SymKind::Input) => format!(
                        "`{name}` is used before the `dynamics` statement that creates it: move \
                         this statement after `dynamics`"
                    ),
                    _ => {
                        format!("`{name}` is used before its declaration: move the declaration up")
                    }
                };
                errs.push(syn::Error::new_spanned(&name, msg));
            }
        });
        self.errors.extend(errs);
    }

    /// The statement must mention at least one decision variable; the usual cause is a
    /// misspelt or undeclared name, which the error points at.
    fn mentions_var(&mut self, e: &Expr, what: &str) {
        if contains_var(e, self.all) {
            return;
        }
        let names: Vec<String> = {
            let mut v: Vec<String> = self.all.map.keys().cloned().collect();
            v.sort();
            v
        };
        let list = if names.is_empty() {
            "none are declared".to_string()
        } else {
            format!("the variables are {}", names.join(", "))
        };
        let target = first_candidate(e, &self.loop_vars, self.horizon.as_ref());
        match target {
            Some(id) => self.err_at(
                &id,
                format!(
                    "unknown variable `{id}`: {what} mentions no decision variable ({list}); \
                     declare it (`var {id};`, `var {id}[n];`, `binary {id};`) or fix the name"
                ),
            ),
            None => self.err_at(
                e,
                format!("{what} mentions no decision variable ({list}): use one of them"),
            ),
        }
    }

    fn constraint(&mut self, c: &ConstraintItem) {
        self.check_refs(&c.lhs);
        self.check_refs(&c.rhs);
        self.mentions_var(&c.whole, "this constraint");
        let (ln, rn) = (as_norm2(&c.lhs), as_norm2(&c.rhs));
        let convex_form = "the only cone form is `norm2(v) <= t` (or `t >= norm2(v)`), the \
                           second-order cone";
        match (ln, rn, c.cmp) {
            (Some(_), Some(_), _) => self.err_at(
                &c.whole,
                format!("a norm on both sides is not convex: {convex_form}"),
            ),
            (Some(_), None, Cmp::Le) | (None, Some(_), Cmp::Ge) => {}
            (Some(_), None, Cmp::Ge) | (None, Some(_), Cmp::Le) => self.err_at(
                &c.whole,
                format!(
                    "nonconvex constraint: a norm bounded from below (`norm2(v) >= t`) keeps v \
                     outside a ball, which is not convex; {convex_form}. To stay outside a \
                     region, use an `avoid` statement"
                ),
            ),
            (Some(_), None, Cmp::Eq) | (None, Some(_), Cmp::Eq) => self.err_at(
                &c.whole,
                format!("nonconvex constraint: `norm2(v) == t` is a sphere; {convex_form}"),
            ),
            (None, None, _) => {
                if let Some(n) = find_norm(&c.lhs).or_else(|| find_norm(&c.rhs)) {
                    self.err_at(
                        n,
                        "norm2(..) must stand alone on one side: write `norm2(v) <= t` \
                         (scale t, not the norm)",
                    );
                }
            }
        }
        let small_side = match c.cmp {
            Cmp::Le => Some(&c.lhs),
            Cmp::Ge => Some(&c.rhs),
            Cmp::Eq => None,
        };
        for side in [&c.lhs, &c.rhs] {
            if let Some(sq) = find_square(side) {
                if small_side.is_some_and(|s| std::ptr::eq(s, side)) {
                    self.err_at(
                        sq,
                        "a quadratic constraint is written as a cone in model!: \
                         `e^2 <= t` becomes `norm2([e]) <= sqrt(t)` for a constant t, or \
                         bound a sum of squares with `norm2(v) <= r`",
                    );
                } else {
                    self.err_at(
                        sq,
                        "nonconvex constraint: a square on the greater side of `<=` (or in `==`) \
                         bounds a convex function from below; move it to the smaller side as \
                         `norm2(..) <= ..` or drop it",
                    );
                }
            }
        }
    }

    /// Squares must have positive sign in `minimize`, negative in `maximize`.
    fn objective_convexity(&mut self, e: &Expr, sign: f64, maximize: bool) {
        match e {
            Expr::Binary(b) => match b.op {
                BinOp::Add(_) => {
                    self.objective_convexity(&b.left, sign, maximize);
                    self.objective_convexity(&b.right, sign, maximize);
                }
                BinOp::Sub(_) => {
                    self.objective_convexity(&b.left, sign, maximize);
                    self.objective_convexity(&b.right, -sign, maximize);
                }
                BinOp::Mul(_) => {
                    if let Some(k) = literal_value(&b.left) {
                        self.objective_convexity(&b.right, sign * k.signum(), maximize);
                    } else if let Some(k) = literal_value(&b.right) {
                        self.objective_convexity(&b.left, sign * k.signum(), maximize);
                    }
                    // Coefficients from Rust values are checked when the model compiles.
                }
                _ => {}
            },
            Expr::Unary(u) if matches!(u.op, UnOp::Neg(_)) => {
                self.objective_convexity(&u.expr, -sign, maximize)
            }
            Expr::Paren(p) => self.objective_convexity(&p.expr, sign, maximize),
            _ if is_square(e) && sign < 0.0 => {
                let (verb, want) = if maximize {
                    ("maximize", "concave: squares with negative coefficients")
                } else {
                    ("minimize", "convex: squares with positive coefficients")
                };
                self.err_at(
                    e,
                    format!(
                        "nonconvex objective: this square has the wrong sign to {verb}; the \
                         objective must be {want}"
                    ),
                );
            }
            _ => {}
        }
    }

    fn clauses(&mut self, c: &RiskClauses, avoid: bool) {
        if let Some(v) = literal_value(&c.eps) {
            if !(v > 0.0 && v < 0.5) {
                self.err_at(
                    &c.eps,
                    format!(
                        "eps = {v} is outside (0, 0.5): a risk level is a small probability \
                         (e.g. 0.05), and the cone reformulation needs eps < 0.5 (Gamma > 0)"
                    ),
                );
            }
        }
        if let MomentsSpec::Robust { beta, keyword, .. } = &c.moments {
            let check = |this: &mut Self, e: &Expr, name: &str| {
                if let Some(v) = literal_value(e) {
                    if !(v > 0.0 && v < 1.0) {
                        this.err_at(
                            e,
                            format!("{name} = {v} is outside (0, 1): it is a confidence level such as 1e-3"),
                        );
                    }
                }
            };
            match beta {
                Beta::Split(b) => check(self, b, "beta"),
                Beta::Explicit(a, b) => {
                    check(self, a, "beta_mean");
                    check(self, b, "beta_cov");
                    if let (Some(x), Some(y)) = (literal_value(a), literal_value(b)) {
                        if x + y >= 1.0 {
                            self.err_at(
                                keyword,
                                "beta_mean + beta_cov must be below 1 (the bound holds with \
                                 probability 1 - beta_mean - beta_cov)",
                            );
                        }
                    }
                }
            }
        }
        match &c.big_m {
            Some((key, _)) if !avoid => {
                self.err_at(key, "big_m belongs to avoid statements: remove it here")
            }
            Some((_, BigMSpec::User(m))) | Some((_, BigMSpec::Tightest(m))) => {
                if let Some(v) = literal_value(m) {
                    if !(v > 0.0 && v.is_finite()) {
                        self.err_at(m, format!("big_m = {v} must be positive and finite"));
                    }
                }
            }
            _ => {}
        }
        if let Some((key, _)) = &c.disjunction {
            if !avoid {
                self.err_at(
                    key,
                    "disjunction belongs to avoid statements: remove it here",
                )
            }
        }
    }

    fn avoid(&mut self, a: &AvoidItem) {
        self.clauses(&a.clauses, true);
        self.check_refs(&a.q);
        self.mentions_var(&a.q, "the avoid statement's q");
        let names: Vec<Ident> = a.bindings.iter().flat_map(|b| pat_idents(&b.pat)).collect();
        for n in &names {
            if self.all.map.contains_key(&n.to_string()) {
                self.err_at(
                    n,
                    format!("the event variable `{n}` shadows the model variable `{n}`: rename it"),
                );
            }
        }
        if (a.obstacle.is_none() || a.step.is_none()) && names.len() != 2 {
            self.err(
                a.body_span,
                "say which bound names are the obstacle and the step: bind exactly two names \
                 (`for j in .., t in ..` or `for (j, t) in ..`) or give `obstacle = .., step = ..`",
            );
        }
    }
}

/// The name most likely meant as a variable: the base of the first indexing, else the first
/// plain name, skipping loop variables and the horizon.
fn first_candidate(e: &Expr, loop_vars: &[String], horizon: Option<&Ident>) -> Option<Ident> {
    fn index_base(e: &Expr) -> Option<Ident> {
        if let Expr::Index(_) = e {
            return single_ident(base_of(e));
        }
        children(e).into_iter().find_map(index_base)
    }
    fn plain(e: &Expr, skip: &dyn Fn(&Ident) -> bool) -> Option<Ident> {
        if let Some(i) = single_ident(e) {
            return (!skip(&i)).then_some(i);
        }
        children(e).into_iter().find_map(|c| plain(c, skip))
    }
    let skip = |i: &Ident| {
        loop_vars.iter().any(|l| i == l) || horizon.is_some_and(|h| h == i) || i == "norm2"
    };
    index_base(e).or_else(|| plain(e, &skip))
}

//! The `model!` macro of riskcone: a planning problem written like the paper's problem (eq. 10)
//! and like JuMP's `@variable` / `@constraint` / `@objective`, expanded into calls of the
//! ordinary builder API.
//!
//! Use it through the facade as `riskcone::model!`; its grammar, what it returns, what it
//! checks and examples are on [`model!`] (so that the facade's documentation shows them too).
#![deny(missing_docs)]

mod ast;
mod expand;
mod parse;
mod symbols;
mod validate;

use proc_macro::TokenStream;

/// The `model!` macro of riskcone: a planning problem written like the paper's problem (eq. 10)
/// and like JuMP's `@variable` / `@constraint` / `@objective`, expanded into calls of the
/// ordinary builder API (`riskcone::dsl::Model`).
///
/// Use it through the facade as `riskcone::model!` (also in `riskcone::prelude`). The macro
/// adds no semantics of its own: every statement becomes the builder call a user would write
/// by hand, named by absolute paths (`::riskcone::dsl::...`), so a model written either way
/// compiles to the same `ConeProgram`. Rust values (matrices, vectors, scene data, closures) come from the
/// surrounding scope as ordinary Rust expressions.
///
/// # The macro and the builder, side by side
///
/// ```
/// use riskcone::prelude::*; // with nalgebra's dmatrix! and dvector!
///
/// let dt = 0.5;
/// let a = dmatrix![1.0, dt; 0.0, 1.0];
/// let b = dmatrix![dt * dt / 2.0; dt];
/// let x0 = dvector![0.0, 0.0];
/// let umax = 2.0;
///
/// let planner = riskcone::model! {
///     horizon T = 8;
///     state x[2] = x0;
///     input u[1];
///     dynamics x[t+1] == a * x[t] + b * u[t];
///     for t in 0..T {
///         constraint "input limits": -umax <= u[t][0];
///         constraint "input limits": u[t][0] <= umax;
///     }
///     for t in 1..=T {
///         constraint "speed": norm2(x[t][1..2]) <= 5;
///     }
///     minimize x[T][1]^2 - x[T][0];
/// }?;
///
/// // The same with the builder:
/// let mut m = Model::new();
/// let traj = m.add_dynamics("x", "u", &Dynamics::lti(a.clone(), b.clone())?, &x0, 8)?;
/// for t in 0..8 {
///     m.add_named("input limits", traj.u(t)[0].geq(-umax))?;
///     m.add_named("input limits", traj.u(t)[0].leq(umax))?;
/// }
/// for t in 1..=8 {
///     m.add_named("speed", norm2(traj.x(t).slice(1..2)).leq(5.0))?;
/// }
/// let xt = traj.x(8);
/// m.minimize(xt[1].square() - &xt[0]);
///
/// assert_eq!(planner.model.compile()?, m.compile()?);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
///
/// # Avoiding an uncertain obstacle
///
/// Avoidance of uncertain obstacles, joint over obstacles and steps (Boole's inequality), with
/// robust moments (Theorem 1). "Outside face i" is `delta_i^T q <= 0`: with `q = [p; 1]`, a
/// face with outward unit normal `n`, centre `c` and half-width `h` has
/// `delta = [-n; n^T c + h]`, so `delta^T [p; 1] <= 0` is `n^T (p - c) >= h`
/// (`riskcone::dsl::risk::FaceDelta`).
///
/// ```
/// use riskcone::prelude::*;
///
/// // One uncertain square [-1, 1] x [-1, 1]: outward normals n, offsets n'c + h = 1, each
/// // face's moments estimated from 200 samples.
/// let faces: Vec<FaceDelta> = [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)]
///     .iter()
///     .map(|&(nx, ny)| {
///         let s: Vec<[f64; 3]> =
///             (0..200).map(|k| [-nx, -ny, 1.0 + 0.01 * ((k % 7) as f64 - 3.0)]).collect();
///         EstimatedMode::from_arrays(&s).map(FaceDelta::from)
///     })
///     .collect::<Result<_, _>>()?;
/// let square = UncertainPolytope::single(faces)?;
/// let obstacles = vec![square];
///
/// let planner = riskcone::model! {
///     var p[2] in [-10, 10];
///     avoid "square" with cvar(eps = 0.05), robust(beta = 1e-3)
///         for j in 0..1, t in 1..2 {
///             q = [p[0], p[1], 1],
///             polytope = obstacles[j]
///         };
///     minimize (p[0] - 0.2)^2 + (p[1] - 0.1)^2;
/// }?;
///
/// // The same with the builder:
/// let mut m = Model::new();
/// let p = m.add_vector_bounded("p", &dvector![-10.0, -10.0], &dvector![10.0, 10.0])?;
/// let event = AvoidEvent {
///     obstacle: 0,
///     step: 1,
///     q: VecExpr::homogeneous(&p), // [p; 1]
///     polytope: obstacles[0].clone(),
/// };
/// // One joint budget: CVaR, robust moments (one-dimensional mean bound), Big-M derived.
/// let spec = AvoidSpec::cvar(0.05).robust(MomentBeta::split(1e-3)?);
/// m.add_avoid("square", vec![event], spec)?;
/// m.minimize((p[0] - 0.2).square() + (p[1] - 0.1).square());
///
/// let program = planner.model.compile()?;
/// assert_eq!(program, m.compile()?);
/// assert_eq!(planner.p.len(), 2);
///
/// // The target (0.2, 0.1) is inside the square: the plan leaves it through the nearest
/// // face, x = 1, with the margin of the robust CVaR row (riskcone's
/// // tests/macro_square_obstacle.rs derives 1.0545 by hand).
/// let sol = BranchAndBound::new().solve(&program, &SolveOptions::default())?;
/// let (px, py) = (sol.value(planner.p[0]), sol.value(planner.p[1]));
/// assert!((px - 1.0545).abs() < 1e-3 && (py - 0.1).abs() < 1e-4, "p = ({px}, {py})");
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
///
/// # What it returns
///
/// `Result<_, ModelError>` of a struct (with `Debug`) with the field `model` (the `Model`),
/// `trajectory` (the `Trajectory` of `dynamics`, when there is one) and one field per declared
/// variable (`Var` for a scalar, `VarVec` for a vector), named as declared. Errors of the
/// builder (dimensions, bounds, risk parameters known only at run time, steps and components
/// out of range) come back as the builder's `ModelError`, so `model! { .. }?` in a function
/// returning a compatible error.
///
/// # Grammar
///
/// Every statement the macro reads (`IDENT`, `STRING`, `expr`, `pat` and `path` are Rust's;
/// `mexpr` is a Rust expression in which declared names are decision variables, see below):
///
/// ```text
/// model      := ["crate" "=" path ";"] statement*
/// statement  := "horizon" IDENT "=" expr ";"                    // a usize: the steps T
///             | "state" IDENT ["[" expr "]"] ["=" expr] ";"     // x[n] = x0 (x0 from scope)
///             | "input" IDENT ["[" expr "]"] ";"                // u[m]
///             | "dynamics" IDENT "[" IDENT "+" "1" "]" "=="
///                   expr "*" IDENT "[" IDENT "]" "+" expr "*" IDENT "[" IDENT "]"
///                   ["," IDENT "[" "0" "]" "==" expr] ";"       // x[t+1] == A * x[t] + B * u[t]
///             | ("var" | "integer") IDENT ["[" expr "]"] ["in" "[" bound "," bound "]"] ";"
///             | "binary" IDENT ["[" expr "]"] ";"
///             | "constraint" [label ":"] mexpr ("<=" | ">=" | "==") mexpr ";"
///             | "risk" label "with" clauses "{" fields "}" ";"  // fields q, delta
///             | "avoid" ["each"] label "with" clauses
///                   "for" pat "in" expr ("," pat "in" expr)*
///                   "{" fields "}" ";"                          // fields q, polytope
///                                                               // [, obstacle, step]
///             | ("minimize" | "maximize") mexpr ";"
///             | "presolve" "=" expr ";"                         // a bool
///             | "for" pat "in" expr "{" statement* "}"          // t in 0..T, 1..=T, ...
/// label      := STRING | IDENT "!" "(" .. ")"                   // "name" or format!(..)
/// bound      := "inf" | "-" "inf" | expr
/// fields     := IDENT "=" expr ("," IDENT "=" expr)* [","]      // any order, each once
/// clauses    := kind "(" "eps" "=" expr [","] ")" ("," clause)*
/// kind       := "chance" | "cvar"
/// clause     := "trusted"
///             | ("robust" | "robust_nd") "(" beta ")"
///             | "big_m" "=" ("derived" | "tightest" "(" expr ")" | expr)
///             | "disjunction" "=" ("big_m" | "hull" | expr)        // expr: a Disjunction
///             | "allocation" "=" expr
/// beta       := "beta" "=" expr                                 // split equally
///             | "beta_mean" "=" expr "," "beta_cov" "=" expr    // (either order)
/// ```
///
/// - `horizon T = ..;` binds `T` as a `usize` in the block, so it must not clash with a
///   constant of the same name in scope.
/// - `state`, `input` and `dynamics` make the trajectory (`Model::add_dynamics`); the initial
///   state is given in `state x[n] = x0;` or as the trailing `, x[0] == x0` of the dynamics. A
///   declared dimension (`state x[4]`) is checked against the matrices when the model is built.
///   `dynamics` with `A[t]` or `B[t]` (mentioning the step) is time-varying (`Dynamics::ltv`
///   over `0..T`), otherwise `Dynamics::lti`.
/// - `var`, `integer` (bounds required) and `binary` declare a scalar, or a vector with
///   `[n]`; `in [lo, hi]` bounds every entry.
/// - `constraint` is `Model::add` (`Model::add_named` with a label): scalar or elementwise
///   (`hu * u[t] <= h`), or the second-order cone `norm2(v) <= t` (also `t >= norm2(v)`).
/// - `risk` is one chance or CVaR constraint `P(delta^T q <= 0) >= 1 - eps`
///   (`Model::add_risk`; `q = mexpr` a vector, `delta = expr` a `Delta`; `allocation` a
///   `ModeAllocation`).
/// - `avoid` makes one event per binding (`for j in obstacles, t in steps`, or a tuple pattern
///   over an iterator); the first bound name is the obstacle and the last the step unless
///   `obstacle = .., step = ..` say otherwise; `polytope = expr` is an `UncertainPolytope`.
///   Without `each` it is one joint budget (`Model::add_avoid` with an `AvoidSpec`,
///   `allocation` a `JointAllocation`, default `Uniform`); with `each` every event gets the
///   whole `eps`
///   (`Model::avoid`, `allocation` a `ModeAllocation`).
/// - Moments are trusted unless `robust(..)` (one-dimensional mean bound) or `robust_nd(..)`
///   (n-dimensional) is given; `big_m` (avoid only) defaults to `derived`; a later clause of
///   the same kind replaces an earlier one.
/// - `disjunction` (avoid only) writes the statement's "outside one face" disjunction as the
///   paper's Big-M rows (`big_m`) or as the convex hull (`hull`, [`Disjunction::Hull`]:
///   tighter relaxation, more rows); without it the model's `CompileOptions::disjunction`
///   decides (default Big-M). It sets `AvoidSpec::disjunction`.
///
/// [`Disjunction::Hull`]: https://docs.rs/riskcone-dsl/latest/riskcone_dsl/enum.Disjunction.html
/// - `presolve = false;` turns the compiler's presolve off (`Model::set_compile_options`).
/// - `crate = path;` names the facade when it is renamed (`crate = ::my_riskcone;`): the
///   expansion names `path::dsl::...` only.
///
/// # Expressions
///
/// In a `mexpr` the declared names are decision variables: a scalar `y`; a vector `z`, `z[i]`,
/// `z[a..b]`; the state `x[t]`, `x[t][i]`, `x[t][a..b]` and the input `u[t]` likewise (slices
/// take any range form: `a..b`, `a..=b`, `..b`, `a..`, `..`). Everything else (`A`, `hu`,
/// `cars[j][t]`, `q_of(x[t])`) is ordinary Rust from the scope. `e^2` is the square of a scalar
/// (`AffExpr::square`), `sum_squares(v)` of a vector, `norm2(v)` the Euclidean norm (only in
/// `norm2(v) <= t` or `t >= norm2(v)`), `[e1, e2, 1]` a vector of expressions, `e / c`
/// division by a constant. Integer literals are read as floats (`2 * x`). Sums are Rust
/// iterators with closures, whose bodies are translated too:
/// `(0..T).map(|t| u[t][0]^2).sum::<QuadExpr>()`.
///
/// # Checked when the macro expands
///
/// Each error is spanned on the tokens at fault, says the cause and the fix, and all are
/// reported at once: a statement that does not parse (it is skipped to its `;`, the others are
/// still read), a missing `;` (reported at the end of the statement that lacks it), unknown
/// statements, risk kinds, clauses, parameters and fields (the message lists the ones that
/// exist), names declared twice (or reserved: `model`, `trajectory`, `norm2`, `sum_squares`,
/// `inf`), names used before their declaration, a statement that mentions no decision
/// variable (usually a misspelt name), indices that do not fit the declaration, a literal
/// `eps` outside (0, 0.5), `beta` outside (0, 1), `big_m` not positive, `norm2(v) >= t` and
/// other nonconvex forms (a square on the greater side, a square with the wrong sign in the
/// objective), a missing or repeated objective, dynamics without a horizon, state or input.
/// A `polytope = ..` or `q = ..` of the wrong type is a type error at that value, saying what
/// it must be.
///
/// # Checked when the model is built
///
/// Everything that depends on run-time values is checked by the builder and returned as its
/// `ModelError`: dimensions, bounds, PSD matrices, moment counts, and steps and components out
/// of range. `x[t][7]` of a 4-dimensional state, `x[t][2..6]`, or `x[t]` with `t` past the
/// horizon (`for t in 1..=T+1`) return `ModelError::OutOfRange` naming the reference as written
/// and the valid range, also inside closures (the first such error of a statement is returned
/// before the statement reaches the model):
///
/// ```
/// use riskcone::prelude::*;
/// let (a, b, x0) = (dmatrix![1.0], dmatrix![1.0], dvector![0.0]);
/// let planner = riskcone::model! {
///     horizon T = 3;
///     state x[1] = x0;
///     input u[1];
///     dynamics x[t+1] == a * x[t] + b * u[t];
///     for t in 1..=T+1 { constraint x[t][0] <= 1; }
///     minimize x[T][0];
/// };
/// assert_eq!(
///     planner.unwrap_err().to_string(),
///     "`x[t][0]` in model! (state 'x'): step 4 is out of range: the steps are 0..=3 (horizon 3)"
/// );
/// ```
///
/// # A small complete example
///
/// ```
/// use riskcone::prelude::*;
/// let a = dmatrix![1.0];
/// let b = dmatrix![1.0];
/// let x0 = dvector![0.0];
/// let planner = riskcone::model! {
///     horizon T = 3;
///     state x[1] = x0;
///     input u[1];
///     var s in [0, inf];
///     dynamics x[t+1] == a * x[t] + b * u[t];
///     for t in 0..T { constraint norm2(u[t]) <= s; }
///     constraint x[T][0] == 1;
///     minimize s;
/// }?;
/// assert_eq!(planner.trajectory.horizon(), 3);
/// assert_eq!(planner.model.compile()?.n, 7);
/// # Ok::<(), riskcone::dsl::ModelError>(())
/// ```
#[proc_macro]
pub fn model(input: TokenStream) -> TokenStream {
    model_impl(input.into()).into()
}

/// The macro on `proc_macro2` tokens (testable outside a compiler invocation): parse, then
/// validate, then expand; each stage reads only what the one before produced.
fn model_impl(input: proc_macro2::TokenStream) -> proc_macro2::TokenStream {
    let tokens = parse::rewrite_squares(input);
    let parsed = match syn::parse2::<parse::Parsed>(tokens) {
        Ok(p) => p,
        Err(e) => return e.to_compile_error(),
    };
    let mut errors = parsed.errors;
    match validate::validate(parsed.input, !parsed.dropped) {
        Ok(checked) if errors.is_empty() => expand::expand(&checked),
        Ok(checked) => expand::dummy(&checked.input, errors),
        Err(rejected) => {
            errors.extend(rejected.errors);
            expand::dummy(&rejected.input, errors)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::model_impl;
    use proc_macro2::{TokenStream, TokenTree};
    use quote::quote;

    fn planner() -> TokenStream {
        quote! {
            horizon T = 4;
            state x[2] = x0;
            input u[1];
            var s in [0, inf];
            binary z[2];
            integer k in [0, 3];
            dynamics x[t+1] == a * x[t] + b * u[t];
            for t in 0..T { constraint "u": hu * u[t] <= h; }
            for t in 1..=T { constraint norm2(x[t][0..2]) <= s; }
            risk "r" with cvar(eps = 0.1), robust_nd(beta_mean = 1e-3, beta_cov = 1e-3) {
                q = [x[1][0], 1], delta = d
            };
            avoid each "o" with chance(eps = 0.05), big_m = tightest(50)
                for (j, t) in events { q = [x[t][0], x[t][1], 1], polytope = p[j][t] };
            presolve = false;
            maximize x[T][0] - s - z[0] - 2 * k;
        }
    }

    #[test]
    fn a_valid_block_expands_to_builder_calls_by_absolute_paths() {
        let out = model_impl(planner()).to_string();
        assert!(!out.contains("compile_error"), "{out}");
        for call in [
            "add_dynamics",
            "add_bounded",
            "add_binary_vector",
            "add_integer",
            "add_risk",
            "avoid",
            "set_compile_options",
            "maximize",
        ] {
            assert!(out.contains(call), "missing {call}");
        }
        assert!(out.contains(":: riskcone :: dsl :: Model :: new"));
        let mut renamed = quote!(crate = ::my_rc;);
        renamed.extend(planner());
        let out = model_impl(renamed).to_string();
        assert!(out.contains(":: my_rc :: dsl :: Model :: new"));
        assert!(!out.contains("riskcone ::"), "{out}");
    }

    /// No input makes the macro panic: every prefix of a valid block and every block with one
    /// top-level token deleted expands to code or to errors.
    #[test]
    fn no_panic_on_truncated_or_damaged_input() {
        let trees: Vec<TokenTree> = planner().into_iter().collect();
        for n in 0..=trees.len() {
            let prefix: TokenStream = trees[..n].iter().cloned().collect();
            let _ = model_impl(prefix);
            let mut damaged = trees.clone();
            if n < damaged.len() {
                damaged.remove(n);
                let out = model_impl(damaged.into_iter().collect()).to_string();
                assert!(!out.is_empty());
            }
        }
        for junk in [
            quote!(;;;),
            quote!(for),
            quote!(var 3;),
            quote!(crate = ;),
            quote!(x ^ 2 ^),
        ] {
            let out = model_impl(junk).to_string();
            assert!(out.contains("compile_error"), "{out}");
        }
    }

    #[test]
    fn squares_bind_tighter_than_sums() {
        let out = crate::parse::rewrite_squares(quote!(a ^ 2 + -b ^ 2 + c ^ 3)).to_string();
        assert_eq!(out, "a . __rc_square () + - b . __rc_square () + c ^ 3");
    }

    #[test]
    fn errors_are_collected() {
        let out = model_impl(quote! {
            var y; var y;
            constraint w <= 1;
            risk "r" with chance(eps = 0.9) { q = [y, 1], delta = d };
        })
        .to_string();
        // duplicate (+ its note), unknown variable, eps, missing objective
        assert_eq!(out.matches("compile_error").count(), 5, "{out}");
    }
}

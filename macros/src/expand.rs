//! The checked model to builder calls. Everything emitted is a call of the ordinary API by an
//! absolute path (`::riskcone::dsl::...`, or the `crate = path` override), so `model!` means
//! exactly what the same builder calls mean. Every path is made by [`Paths`].

use crate::ast::*;
use crate::symbols::{as_norm2, contains_var, is_call, single_ident, var_ref, visit_items};
use crate::symbols::{pat_idents, SymKind, Symbols, VarRef};
use crate::validate::{Checked, TrajectoryDecl};
use proc_macro2::{Group, Span, TokenStream, TokenTree};
use quote::{format_ident, quote, quote_spanned, ToTokens};
use std::cell::Cell;
use syn::spanned::Spanned;
use syn::{BinOp, Expr, Ident, UnOp};

/// The paths the expansion names, all below one root (`::riskcone`, or `crate = path;`):
/// the one place to change when the facade's layout changes.
struct Paths {
    root: TokenStream,
}

impl Paths {
    fn of(input: &ModelInput) -> Paths {
        let root = match &input.krate {
            Some(p) => p.to_token_stream(),
            None => quote!(::riskcone),
        };
        Paths { root }
    }

    /// The modelling core: `Model`, `ModelError`, expressions, `Dynamics`, `CompileOptions`.
    fn dsl(&self) -> TokenStream {
        let root = &self.root;
        quote!(#root::dsl)
    }

    /// Risk statements: `RiskSpec`, `AvoidEvent`, `BigM`, `Moments`, ...
    fn risk(&self) -> TokenStream {
        let dsl = self.dsl();
        quote!(#dsl::risk)
    }

    /// The macro's support items: accessors that name the source, typed conversions.
    fn support(&self) -> TokenStream {
        let dsl = self.dsl();
        quote!(#dsl::macro_support)
    }
}

/// The handle of a declared variable inside the expansion (never shadows the user's names).
fn handle(name: &Ident) -> Ident {
    format_ident!("__rc_v_{}", name)
}

/// The struct that `model!` returns: the model and a handle per declared name.
fn result_struct(p: &Paths, items: &[Item]) -> (TokenStream, Vec<TokenStream>) {
    let dsl = p.dsl();
    let mut fields = vec![quote!(model: #dsl::Model)];
    let mut inits = vec![quote!(model: __rc_model)];
    // A duplicated name is reported by validation; one field per name avoids a second error.
    let mut seen = std::collections::HashSet::new();
    visit_items(items, &mut |item| match item {
        Item::Dynamics(_) if seen.insert("trajectory".to_string()) => {
            fields.push(quote!(trajectory: #dsl::Trajectory));
            inits.push(quote!(trajectory: __rc_traj));
        }
        Item::Var(v) if seen.insert(v.name.to_string()) => {
            let name = &v.name;
            let h = handle(name);
            if v.len.is_some() {
                fields.push(quote!(#name: #dsl::VarVec));
            } else {
                fields.push(quote!(#name: #dsl::Var));
            }
            inits.push(quote!(#name: #h));
        }
        _ => {}
    });
    let def = quote! {
        /// The model built by `model!` and the handles of its variables.
        #[allow(non_snake_case, dead_code)]
        #[derive(Debug)]
        struct __RiskconeModel { #(#fields,)* }
    };
    (def, inits)
}

/// On errors: the errors, plus a value of the result type so that uses of the result do not
/// cascade into further errors.
pub fn dummy(input: &ModelInput, errors: Vec<syn::Error>) -> TokenStream {
    let p = Paths::of(input);
    let dsl = p.dsl();
    let mut it = errors.into_iter();
    let mut all = it
        .next()
        .unwrap_or_else(|| syn::Error::new(Span::call_site(), "model!"));
    for e in it {
        all.combine(e);
    }
    let errors = all.to_compile_error();
    let (def, _) = result_struct(&p, &input.items);
    quote! {{
        #errors
        #def
        // Never run (the block does not compile); typed like the real result.
        ::core::result::Result::<__RiskconeModel, #dsl::ModelError>::Err(
            #dsl::ModelError::EmptyHorizon { name: ::std::string::String::new() },
        )
    }}
}

/// The builder calls for a checked block.
pub fn expand(checked: &Checked) -> TokenStream {
    let input = &checked.input;
    let p = Paths::of(input);
    let ex = Expander {
        p: &p,
        syms: &checked.symbols,
        trajectory: checked.trajectory.as_ref(),
        closures: Cell::new(0),
        deferred: Cell::new(false),
        any_deferred: Cell::new(false),
    };
    let body: Vec<TokenStream> = input.items.iter().map(|i| ex.item(i)).collect();
    let (def, inits) = result_struct(&p, &input.items);
    let (dsl, support) = (p.dsl(), p.support());
    let deferred = if ex.any_deferred.get() {
        quote!(let __rc_deferred = #support::Deferred::new();)
    } else {
        TokenStream::new()
    };
    quote! {{
        #def
        #[allow(non_snake_case, unused_parens, unused_mut, unused_variables, clippy::all)]
        let __rc_result = (|| -> ::core::result::Result<__RiskconeModel, #dsl::ModelError> {
            let mut __rc_model = #dsl::Model::new();
            #deferred
            #(#body)*
            ::core::result::Result::Ok(__RiskconeModel { #(#inits,)* })
        })();
        __rc_result
    }}
}

struct Expander<'a> {
    p: &'a Paths,
    syms: &'a Symbols,
    trajectory: Option<&'a TrajectoryDecl>,
    /// How many closures enclose the expression being translated: inside one, `?` cannot
    /// return from the model, so accessors report through `__rc_deferred`.
    closures: Cell<usize>,
    /// The statement being translated has an accessor inside a closure.
    deferred: Cell<bool>,
    /// Some statement has one (the block then declares `__rc_deferred`).
    any_deferred: Cell<bool>,
}

/// A bound: `inf`, `-inf`, or a number.
fn bound(e: &Expr) -> TokenStream {
    match e {
        Expr::Path(_) if single_ident(e).is_some_and(|i| i == "inf") => {
            quote!(::core::primitive::f64::INFINITY)
        }
        Expr::Unary(u) if matches!(u.op, UnOp::Neg(_)) => {
            let inner = bound(&u.expr);
            quote!(-#inner)
        }
        _ => float_lit(e).unwrap_or_else(|| quote!((#e))),
    }
}

/// An integer literal as a float literal (`2` as `2.0`), so that `2 * x` reads as in maths.
fn float_lit(e: &Expr) -> Option<TokenStream> {
    match e {
        Expr::Lit(l) => match &l.lit {
            syn::Lit::Int(i) if i.suffix().is_empty() => {
                let f = syn::LitFloat::new(&format!("{}.0", i.base10_digits()), i.span());
                Some(f.to_token_stream())
            }
            syn::Lit::Float(f) => Some(f.to_token_stream()),
            _ => None,
        },
        _ => None,
    }
}

/// `tokens` with every span set to `span`: an expression emitted around the user's value (a
/// conversion by an absolute path) whose type errors must point at the value, not at the macro.
fn respan(tokens: TokenStream, span: Span) -> TokenStream {
    tokens
        .into_iter()
        .map(|tt| match tt {
            TokenTree::Group(g) => {
                let mut ng = Group::new(g.delimiter(), respan(g.stream(), span));
                ng.set_span(span);
                TokenTree::Group(ng)
            }
            mut t => {
                t.set_span(span);
                t
            }
        })
        .collect()
}

/// A reference as the user wrote it, for error messages: `x[t + 1][2..4]`.
fn source_text(name: &Ident, indices: &[&Expr]) -> String {
    let mut s = name.to_string();
    for ix in indices {
        let text = ix.to_token_stream().to_string();
        // `2 .. 4` -> `2..4`, `..= 3` -> `..=3`
        let text = text
            .replace(" ..= ", "..=")
            .replace(" .. ", "..")
            .replace("..= ", "..=")
            .replace(".. ", "..")
            .replace(" ..", "..");
        s.push_str(&format!("[{text}]"));
    }
    s
}

impl Expander<'_> {
    fn label(&self, label: &Expr) -> TokenStream {
        match label {
            Expr::Lit(_) => label.to_token_stream(),
            _ => quote!(::core::convert::AsRef::<str>::as_ref(&(#label))),
        }
    }

    /// `__rc_deferred.check()?;` when the statement translated so far has accessors inside
    /// closures: their errors return before the statement reaches the model.
    fn deferred_check(&self) -> TokenStream {
        if self.deferred.replace(false) {
            quote!(__rc_deferred.check()?;)
        } else {
            TokenStream::new()
        }
    }

    fn item(&self, item: &Item) -> TokenStream {
        let dsl = self.p.dsl();
        match item {
            Item::Horizon { name, value } => quote! { let #name: usize = #value; },
            Item::Signal(_) => TokenStream::new(),
            Item::Dynamics(d) => self.dynamics(d),
            Item::Var(v) => self.var(v),
            Item::Constraint(c) => self.constraint(c),
            Item::Risk(r) => {
                let label = self.label(&r.label);
                let spec = self.spec(&r.clauses, &label);
                let q = self.q(&r.q);
                let check = self.deferred_check();
                let delta = &r.delta;
                quote_spanned! {r.keyword.span()=>
                    let __rc_q = #q;
                    #check
                    __rc_model.add_risk(#label, __rc_q, #delta, #spec)?;
                }
            }
            Item::Avoid(a) => self.avoid(a),
            Item::Objective(o) => {
                let e = self.expr(&o.expr);
                let check = self.deferred_check();
                let f = if o.maximize {
                    quote!(maximize)
                } else {
                    quote!(minimize)
                };
                quote_spanned! {o.keyword.span()=>
                    let __rc_objective = #e;
                    #check
                    __rc_model.#f(__rc_objective);
                }
            }
            Item::Presolve { value, keyword } => quote_spanned! {keyword.span()=>
                __rc_model.set_compile_options(#dsl::CompileOptions {
                    presolve: #value,
                    ..__rc_model.compile_options()
                });
            },
            Item::For(f) => {
                let pat = &f.pat;
                let iter = &f.iter;
                let body: Vec<TokenStream> = f.items.iter().map(|i| self.item(i)).collect();
                quote_spanned! {f.for_span=> for #pat in #iter { #(#body)* } }
            }
        }
    }

    fn dynamics(&self, d: &DynamicsItem) -> TokenStream {
        let dsl = self.p.dsl();
        let Some(traj) = self.trajectory else {
            return TokenStream::new();
        };
        let horizon = &traj.horizon;
        let t = &d.step;
        let mentions_t = |e: &Expr| {
            e.to_token_stream()
                .into_iter()
                .any(|tt| matches!(&tt, proc_macro2::TokenTree::Ident(i) if i == t))
                || format!("{}", e.to_token_stream()).contains(&format!("[{t}]"))
        };
        let (a, b) = (&d.a, &d.b);
        let build = if mentions_t(a) || mentions_t(b) {
            quote_spanned! {d.equation.span()=>
                #dsl::Dynamics::ltv(
                    (0..#horizon).map(|#t| ::core::clone::Clone::clone(&(#a))).collect(),
                    (0..#horizon).map(|#t| ::core::clone::Clone::clone(&(#b))).collect(),
                )?
            }
        } else {
            quote_spanned! {d.equation.span()=>
                #dsl::Dynamics::lti(
                    ::core::clone::Clone::clone(&(#a)),
                    ::core::clone::Clone::clone(&(#b)),
                )?
            }
        };
        let check = |keyword: &str, name: &Ident, dim: Option<&Expr>, found: TokenStream| {
            let Some(dim) = dim else {
                return TokenStream::new();
            };
            let what = format!(
                "{keyword} '{name}' declared as {name}[{}]: dimension of the dynamics",
                dim.to_token_stream()
            );
            quote_spanned! {dim.span()=>
                if __rc_dynamics.#found() != (#dim) {
                    return ::core::result::Result::Err(#dsl::ModelError::DimensionMismatch {
                        what: ::std::string::ToString::to_string(#what),
                        expected: #dim,
                        found: __rc_dynamics.#found(),
                    });
                }
            }
        };
        let check_x = check(
            "state",
            &traj.state,
            traj.state_dim.as_ref(),
            quote!(state_dim),
        );
        let check_u = check(
            "input",
            &traj.input,
            traj.input_dim.as_ref(),
            quote!(input_dim),
        );
        let (xn, un) = (traj.state.to_string(), traj.input.to_string());
        let x0 = &traj.x0;
        quote_spanned! {d.keyword.span()=>
            let __rc_dynamics = #build;
            #check_x
            #check_u
            let __rc_traj = __rc_model.add_dynamics(#xn, #un, &__rc_dynamics, &(#x0), #horizon)?;
        }
    }

    fn var(&self, v: &VarDecl) -> TokenStream {
        let name = v.name.to_string();
        let h = handle(&v.name);
        let span = v.keyword.span();
        let bounds = v.bounds.as_ref().map(|(lo, hi)| (bound(lo), bound(hi)));
        let call = match (&v.len, v.kind, bounds) {
            (None, VarKind::Continuous, None) => quote!(add_var(#name)),
            (None, VarKind::Continuous, Some((lo, hi))) => quote!(add_bounded(#name, #lo, #hi)),
            (None, VarKind::Binary, _) => quote!(add_binary(#name)),
            (None, VarKind::Integer, Some((lo, hi))) => quote!(add_integer(#name, #lo, #hi)),
            (Some(n), VarKind::Continuous, None) => quote!(add_vector(#name, #n)),
            (Some(n), VarKind::Continuous, Some((lo, hi))) => quote!(add_vector_bounded(
                #name,
                &::core::convert::From::from(::std::vec![#lo; #n]),
                &::core::convert::From::from(::std::vec![#hi; #n]),
            )),
            (Some(n), VarKind::Binary, _) => quote!(add_binary_vector(#name, #n)),
            (Some(n), VarKind::Integer, Some((lo, hi))) => quote!(add_integer_vector(
                #name,
                &::core::convert::From::from(::std::vec![#lo; #n]),
                &::core::convert::From::from(::std::vec![#hi; #n]),
            )),
            // Rejected by validation.
            (_, VarKind::Integer, None) => return TokenStream::new(),
        };
        quote_spanned! {span=> let #h = __rc_model.#call?; }
    }

    fn constraint(&self, c: &ConstraintItem) -> TokenStream {
        let dsl = self.p.dsl();
        let span = c.whole.span();
        let built = if let Some(v) = as_norm2(&c.lhs) {
            let (v, t) = (self.expr(v), self.expr(&c.rhs));
            quote_spanned!(span=> #dsl::norm2(#v).leq(#t))
        } else if let Some(v) = as_norm2(&c.rhs) {
            let (v, t) = (self.expr(v), self.expr(&c.lhs));
            quote_spanned!(span=> #dsl::norm2(#v).leq(#t))
        } else {
            let lhs_var = contains_var(&c.lhs, self.syms);
            let (this, other, cmp) = if lhs_var {
                (&c.lhs, &c.rhs, c.cmp)
            } else {
                let flipped = match c.cmp {
                    Cmp::Le => Cmp::Ge,
                    Cmp::Ge => Cmp::Le,
                    Cmp::Eq => Cmp::Eq,
                };
                (&c.rhs, &c.lhs, flipped)
            };
            let method = match cmp {
                Cmp::Le => quote!(leq),
                Cmp::Ge => quote!(geq),
                Cmp::Eq => quote!(eq_to),
            };
            let (a, b) = (self.expr(this), self.expr(other));
            quote_spanned!(span=> (#a).#method(#b))
        };
        let check = self.deferred_check();
        let add = match &c.label {
            Some(l) => {
                let l = self.label(l);
                quote_spanned!(span=> __rc_model.add_named(#l, __rc_constraint)?;)
            }
            None => quote_spanned!(span=> __rc_model.add(__rc_constraint)?;),
        };
        quote_spanned! {span=>
            let __rc_constraint = #built;
            #check
            #add
        }
    }

    fn beta(&self, beta: &Beta, label: &TokenStream) -> TokenStream {
        let (dsl, risk) = (self.p.dsl(), self.p.risk());
        let call = match beta {
            Beta::Split(b) => quote!(#risk::MomentBeta::split(#b)),
            Beta::Explicit(a, b) => quote!(#risk::MomentBeta::new(#a, #b)),
        };
        quote! {
            #call.map_err(|source| #dsl::ModelError::Constants {
                what: ::std::string::ToString::to_string(#label),
                source,
            })?
        }
    }

    fn kind(&self, c: &RiskClauses) -> TokenStream {
        let risk = self.p.risk();
        match c.kind {
            RiskKind::Chance => quote!(#risk::RiskKind::Chance),
            RiskKind::Cvar => quote!(#risk::RiskKind::Cvar),
        }
    }

    /// A `RiskSpec` (single risk constraints and `avoid each`).
    fn spec(&self, c: &RiskClauses, label: &TokenStream) -> TokenStream {
        let risk = self.p.risk();
        let eps = &c.eps;
        let mut spec = match c.kind {
            RiskKind::Chance => quote!(#risk::RiskSpec::chance(#eps)),
            RiskKind::Cvar => quote!(#risk::RiskSpec::cvar(#eps)),
        };
        if let MomentsSpec::Robust { beta, nd, .. } = &c.moments {
            let beta = self.beta(beta, label);
            spec = if *nd {
                quote!(#spec.robust_nd(#beta))
            } else {
                quote!(#spec.robust(#beta))
            };
        }
        if let Some((_, a)) = &c.allocation {
            spec = quote!(#spec.with_allocation(#a));
        }
        spec
    }

    fn moments(&self, c: &RiskClauses, label: &TokenStream) -> TokenStream {
        let risk = self.p.risk();
        match &c.moments {
            MomentsSpec::Trusted => quote!(#risk::Moments::Trusted),
            MomentsSpec::Robust { beta, nd, .. } => {
                let beta = self.beta(beta, label);
                let bound = if *nd {
                    quote!(#risk::MeanBound::NDim)
                } else {
                    quote!(#risk::MeanBound::OneDim)
                };
                quote!(#risk::Moments::Robust { beta: #beta, mean_bound: #bound })
            }
        }
    }

    fn avoid(&self, a: &AvoidItem) -> TokenStream {
        let (risk, support) = (self.p.risk(), self.p.support());
        let label = self.label(&a.label);
        let names: Vec<Ident> = a.bindings.iter().flat_map(|b| pat_idents(&b.pat)).collect();
        let obstacle = a
            .obstacle
            .as_ref()
            .map(|e| e.to_token_stream())
            .or_else(|| names.first().map(|i| i.to_token_stream()))
            .unwrap_or_default();
        let step = a
            .step
            .as_ref()
            .map(|e| e.to_token_stream())
            .or_else(|| names.last().map(|i| i.to_token_stream()))
            .unwrap_or_default();
        let q = self.q(&a.q);
        let check = self.deferred_check();
        let polytope = &a.polytope;
        // Spanned on the user's expression, so a value of the wrong type is reported there.
        let as_polytope = respan(quote!(#support::as_polytope), polytope.span());
        let polytope = quote_spanned!(polytope.span()=> #as_polytope(&(#polytope)));
        let big_m = match &a.clauses.big_m {
            None | Some((_, BigMSpec::Derived)) => quote!(#risk::BigM::Derived),
            Some((_, BigMSpec::User(m))) => {
                let m = float_lit(m).unwrap_or_else(|| quote!(#m));
                quote!(#risk::BigM::User(#m))
            }
            Some((_, BigMSpec::Tightest(m))) => {
                let m = float_lit(m).unwrap_or_else(|| quote!(#m));
                quote!(#risk::BigM::Tightest(#m))
            }
        };
        let event = quote! {
            let __rc_q = #q;
            #check
            let __rc_event = #risk::AvoidEvent {
                obstacle: #obstacle,
                step: #step,
                q: __rc_q,
                polytope: #polytope,
            };
        };
        let span = a.keyword.span();
        let dsl = self.p.dsl();
        let disjunction = match &a.clauses.disjunction {
            None => quote!(::std::option::Option::None),
            Some((_, DisjunctionSpec::BigM)) => {
                quote!(::std::option::Option::Some(#dsl::Disjunction::BigM))
            }
            Some((_, DisjunctionSpec::Hull)) => {
                quote!(::std::option::Option::Some(#dsl::Disjunction::Hull))
            }
            Some((_, DisjunctionSpec::Expr(e))) => {
                // Spanned on the user's expression, so a value of the wrong type is reported
                // there.
                let as_disjunction = respan(quote!(#support::as_disjunction), e.span());
                quote_spanned!(e.span()=> #as_disjunction(&(#e)))
            }
        };
        let inner = if a.each {
            let spec = self.spec(&a.clauses, &label);
            quote! {
                #event
                __rc_model.add_avoid(
                    #label,
                    ::std::vec![__rc_event],
                    #risk::AvoidSpec {
                        disjunction: #disjunction,
                        ..#risk::AvoidSpec::single_event(&#spec, #big_m)
                    },
                )?;
            }
        } else {
            quote!(#event __rc_events.push(__rc_event);)
        };
        let mut looped = inner;
        for b in a.bindings.iter().rev() {
            let (pat, iter) = (&b.pat, &b.iter);
            looped = quote!(for #pat in #iter { #looped });
        }
        if a.each {
            return quote_spanned!(span=> #looped);
        }
        let eps = &a.clauses.eps;
        let allocation = match &a.clauses.allocation {
            Some((_, e)) => e.to_token_stream(),
            None => quote!(#risk::JointAllocation::Uniform),
        };
        let kind = self.kind(&a.clauses);
        let moments = self.moments(&a.clauses, &label);
        quote_spanned! {span=>
            {
                let mut __rc_events = ::std::vec::Vec::new();
                #looped
                __rc_model.add_avoid(
                    #label,
                    __rc_events,
                    #risk::AvoidSpec {
                        kind: #kind,
                        eps: #eps,
                        allocation: #allocation,
                        moments: #moments,
                        big_m: #big_m,
                        disjunction: #disjunction,
                    },
                )?;
            }
        }
    }

    /// `q = ..` as a `VecExpr`, the conversion spanned on the user's expression (a value of
    /// the wrong type is reported there).
    fn q(&self, e: &Expr) -> TokenStream {
        let support = self.p.support();
        let span = e.span();
        let into_q = respan(quote!(#support::into_q), span);
        let q = self.expr(e);
        // The value as one token with the user's span: the error's primary span.
        let value = Ident::new("__rc_q_value", span);
        quote!({
            let #value = #q;
            #into_q(#value)
        })
    }

    /// A checked accessor: `?` on its `Result` in a statement, through `__rc_deferred`
    /// inside a closure. `call` is the function of `macro_support` (and the method of
    /// `Deferred`) of the same name.
    fn access(&self, call: TokenStream, args: TokenStream) -> TokenStream {
        if self.closures.get() > 0 {
            self.deferred.set(true);
            self.any_deferred.set(true);
            quote!(__rc_deferred.#call(#args))
        } else {
            let support = self.p.support();
            quote!(#support::#call(#args)?)
        }
    }

    /// A component `[i]` or a slice `[a..b]` (any range form) of the vector `v`.
    fn component(&self, v: TokenStream, ix: &Expr, src: &str) -> TokenStream {
        let span = ix.span();
        let call = if matches!(ix, Expr::Range(_)) {
            self.access(quote!(slice), quote_spanned!(span=> &#v, #ix, #src))
        } else {
            self.access(quote!(component), quote_spanned!(span=> &#v, #ix, #src))
        };
        quote_spanned!(span=> #call)
    }

    fn var_ref(&self, r: &VarRef) -> TokenStream {
        let dsl = self.p.dsl();
        match r {
            VarRef::Scalar(i) => {
                let h = handle(i);
                quote!(#dsl::AffExpr::from(#h))
            }
            VarRef::Vector(i, None) => {
                let h = handle(i);
                quote!(#h.expr())
            }
            VarRef::Vector(i, Some(ix)) => {
                let h = handle(i);
                self.component(quote!(#h.expr()), ix, &source_text(i, &[ix]))
            }
            VarRef::Signal(kind, name, t, comp) => {
                let indices: Vec<&Expr> = std::iter::once(*t).chain(*comp).collect();
                let src = source_text(name, &indices);
                let call = if *kind == SymKind::State {
                    quote!(state)
                } else {
                    quote!(input)
                };
                let span = t.span();
                let signal = self.access(call, quote_spanned!(span=> &__rc_traj, #t, #src));
                match comp {
                    None => signal,
                    Some(ix) => self.component(signal, ix, &src),
                }
            }
        }
    }

    /// Translate an expression: variable references become builder expressions, Rust values
    /// are cloned where an operator would move them, integer literals become floats.
    fn expr(&self, e: &Expr) -> TokenStream {
        let dsl = self.p.dsl();
        let span = e.span();
        if let Some(Ok(r)) = var_ref(e, self.syms) {
            let t = self.var_ref(&r);
            return quote_spanned!(span=> #t);
        }
        match e {
            Expr::Binary(b) => {
                let (l, r) = (self.expr(&b.left), self.expr(&b.right));
                match b.op {
                    BinOp::Div(_) if !contains_var(&b.right, self.syms) => {
                        quote_spanned!(span=> (#l) * (1.0 / (#r)))
                    }
                    op => quote_spanned!(span=> (#l) #op (#r)),
                }
            }
            Expr::Unary(u) if matches!(u.op, UnOp::Neg(_)) => {
                let x = self.expr(&u.expr);
                quote_spanned!(span=> -(#x))
            }
            Expr::Paren(p) => {
                let x = self.expr(&p.expr);
                quote_spanned!(span=> (#x))
            }
            Expr::Lit(_) => float_lit(e).unwrap_or_else(|| e.to_token_stream()),
            Expr::MethodCall(m) if m.method == "__rc_square" => {
                let x = self.expr(&m.receiver);
                quote_spanned! {span=>
                    #dsl::AffExpr::square(&::core::convert::Into::<#dsl::AffExpr>::into(#x))
                }
            }
            Expr::Call(c) if is_call(c, "sum_squares") && c.args.len() == 1 => {
                let x = self.expr(&c.args[0]);
                quote_spanned!(span=> #dsl::VecExpr::from(#x).sum_squares())
            }
            Expr::Call(c) if is_call(c, "norm2") && c.args.len() == 1 => {
                let x = self.expr(&c.args[0]);
                quote_spanned!(span=> #dsl::norm2(#x))
            }
            _ if !contains_var(e, self.syms) => {
                quote_spanned!(span=> ::core::clone::Clone::clone(&(#e)))
            }
            Expr::Call(c) => {
                let f = &c.func;
                let args = c.args.iter().map(|a| self.arg(a));
                quote_spanned!(span=> #f(#(#args),*))
            }
            Expr::MethodCall(m) => {
                let recv = self.expr(&m.receiver);
                let method = &m.method;
                let turbofish = &m.turbofish;
                let args = m.args.iter().map(|a| self.arg(a));
                quote_spanned!(span=> (#recv).#method #turbofish(#(#args),*))
            }
            Expr::Closure(c) => {
                let mut c = c.clone();
                self.closures.set(self.closures.get() + 1);
                *c.body = Expr::Verbatim(self.expr(&c.body));
                self.closures.set(self.closures.get() - 1);
                c.to_token_stream()
            }
            Expr::Reference(r) => {
                let x = self.expr(&r.expr);
                quote_spanned!(span=> &(#x))
            }
            Expr::Array(a) => {
                // `[x[t][0], x[t][1], 1]`: a vector of affine expressions, as `q(x) = [p; 1]`.
                let xs = a.elems.iter().map(|x| self.expr(x));
                quote_spanned! {span=>
                    #dsl::VecExpr::from(::std::vec![
                        #(::core::convert::Into::<#dsl::AffExpr>::into(#xs)),*
                    ])
                }
            }
            Expr::Tuple(t) => {
                let xs = t.elems.iter().map(|x| self.expr(x));
                quote_spanned!(span=> (#(#xs,)*))
            }
            _ => e.to_token_stream(),
        }
    }

    /// A call argument: translated when it mentions a variable, else passed as written.
    fn arg(&self, a: &Expr) -> TokenStream {
        if contains_var(a, self.syms) {
            self.expr(a)
        } else {
            a.to_token_stream()
        }
    }
}

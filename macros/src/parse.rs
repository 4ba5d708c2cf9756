//! Tokens to [`ModelInput`]. A statement that does not parse is reported and skipped up to its
//! `;`, so one block reports all its syntax errors at once.

use crate::ast::*;
use proc_macro2::{Delimiter, Group, Punct, Spacing, TokenStream, TokenTree};
use syn::parse::{Parse, ParseStream};
use syn::{braced, bracketed, parenthesized, BinOp, Expr, Ident, LitStr, Pat, Token};

/// The statement keywords, for the "unknown statement" message.
pub const KEYWORDS: &str = "horizon, state, input, dynamics, var, binary, integer, constraint, \
                            risk, avoid, minimize, maximize, presolve, for";

/// Rewrite `e ^ 2` into `e.__rc_square()` before parsing: in Rust `^` binds looser than `+`, so
/// `a^2 + b^2` would parse as `a ^ (2 + b) ^ 2`; a method call binds like a power does in
/// mathematics (`-x^2` is `-(x^2)`).
pub fn rewrite_squares(tokens: TokenStream) -> TokenStream {
    let trees: Vec<TokenTree> = tokens.into_iter().collect();
    let mut out = Vec::with_capacity(trees.len());
    let mut i = 0;
    while i < trees.len() {
        match &trees[i] {
            TokenTree::Punct(p) if p.as_char() == '^' && p.spacing() == Spacing::Alone => {
                if let Some(TokenTree::Literal(l)) = trees.get(i + 1) {
                    if l.to_string() == "2" {
                        let span = p.span();
                        let mut dot = Punct::new('.', Spacing::Alone);
                        dot.set_span(span);
                        out.push(TokenTree::Punct(dot));
                        out.push(TokenTree::Ident(Ident::new("__rc_square", span)));
                        let mut g = Group::new(Delimiter::Parenthesis, TokenStream::new());
                        g.set_span(l.span());
                        out.push(TokenTree::Group(g));
                        i += 2;
                        continue;
                    }
                }
                out.push(trees[i].clone());
            }
            TokenTree::Group(g) => {
                let mut ng = Group::new(g.delimiter(), rewrite_squares(g.stream()));
                ng.set_span(g.span());
                out.push(TokenTree::Group(ng));
            }
            t => out.push(t.clone()),
        }
        i += 1;
    }
    out.into_iter().collect()
}

/// The parse result: the model and every syntax error found.
pub struct Parsed {
    /// The statements that parsed.
    pub input: ModelInput,
    /// The statements that did not.
    pub errors: Vec<syn::Error>,
}

impl Parse for Parsed {
    fn parse(input: ParseStream) -> syn::Result<Self> {
        let mut errors = Vec::new();
        let mut krate = None;
        if input.peek(Token![crate]) {
            input.parse::<Token![crate]>()?;
            input.parse::<Token![=]>()?;
            krate = Some(input.parse()?);
            input.parse::<Token![;]>()?;
        }
        let items = parse_items(input, &mut errors);
        Ok(Parsed {
            input: ModelInput { krate, items },
            errors,
        })
    }
}

fn parse_items(input: ParseStream, errors: &mut Vec<syn::Error>) -> Vec<Item> {
    let mut items = Vec::new();
    while !input.is_empty() {
        match parse_item(input, errors) {
            Ok(item) => items.push(item),
            Err(e) => {
                errors.push(e);
                skip_statement(input);
            }
        }
    }
    items
}

/// Skip token trees up to and including the next top-level `;` (a `for` body is one group).
fn skip_statement(input: ParseStream) {
    let _ = input.step(|cursor| {
        let mut rest = *cursor;
        while let Some((tt, next)) = rest.token_tree() {
            rest = next;
            match &tt {
                TokenTree::Punct(p) if p.as_char() == ';' => break,
                TokenTree::Group(g) if g.delimiter() == Delimiter::Brace => break,
                _ => {}
            }
        }
        Ok(((), rest))
    });
}

fn parse_item(input: ParseStream, errors: &mut Vec<syn::Error>) -> syn::Result<Item> {
    if input.peek(Token![for]) {
        let for_token: Token![for] = input.parse()?;
        let pat = Pat::parse_single(input)?;
        input.parse::<Token![in]>()?;
        let iter = Expr::parse_without_eager_brace(input)?;
        let body;
        braced!(body in input);
        let items = parse_items(&body, errors);
        return Ok(Item::For(ForItem {
            for_span: for_token.span,
            pat,
            iter,
            items,
        }));
    }
    let keyword: Ident = match input.parse() {
        Ok(k) => k,
        Err(e) => {
            return Err(syn::Error::new(
                e.span(),
                format!("expected a statement: one of {KEYWORDS}"),
            ))
        }
    };
    let item = match keyword.to_string().as_str() {
        "horizon" => {
            let name: Ident = input.parse()?;
            input.parse::<Token![=]>()?;
            let value = input.parse()?;
            Item::Horizon { name, value }
        }
        "state" | "input" => {
            let name: Ident = input.parse()?;
            let dim = if input.peek(syn::token::Bracket) {
                let inner;
                bracketed!(inner in input);
                Some(inner.parse()?)
            } else {
                None
            };
            let init = if input.peek(Token![=]) {
                let eq: Token![=] = input.parse()?;
                if keyword == "input" {
                    return Err(syn::Error::new(
                        eq.span,
                        "an input has no initial value: write `input u[m];`",
                    ));
                }
                Some(input.parse()?)
            } else {
                None
            };
            Item::Signal(Signal {
                keyword,
                name,
                dim,
                init,
            })
        }
        "dynamics" => Item::Dynamics(parse_dynamics(keyword, input)?),
        "var" | "binary" | "integer" => Item::Var(parse_var(keyword, input)?),
        "constraint" => Item::Constraint(parse_constraint(keyword, input)?),
        "risk" => {
            let label = parse_label(input)?;
            let clauses = parse_clauses(input)?;
            let body;
            let brace = braced!(body in input);
            let fields = parse_fields(&body, brace.span.join(), &["q", "delta"])?;
            let mut it = fields.into_iter();
            let (q, delta) = (it.next().flatten(), it.next().flatten());
            match (q, delta) {
                (Some(q), Some(delta)) => Item::Risk(RiskItem {
                    keyword,
                    label,
                    clauses,
                    q,
                    delta,
                }),
                _ => {
                    return Err(syn::Error::new(
                        brace.span.join(),
                        "a risk statement needs `{ q = <q(x)>, delta = <Delta> }`",
                    ))
                }
            }
        }
        "avoid" => Item::Avoid(parse_avoid(keyword, input)?),
        "minimize" | "maximize" => Item::Objective(Objective {
            maximize: keyword == "maximize",
            keyword,
            expr: input.parse()?,
        }),
        "presolve" => {
            input.parse::<Token![=]>()?;
            Item::Presolve {
                keyword,
                value: input.parse()?,
            }
        }
        _ => {
            return Err(syn::Error::new_spanned(
                &keyword,
                format!("unknown statement `{keyword}`: expected one of {KEYWORDS}"),
            ))
        }
    };
    if !input.peek(Token![;]) {
        return Err(input.error("expected `;` at the end of this statement"));
    }
    input.parse::<Token![;]>()?;
    Ok(item)
}

fn parse_dynamics(keyword: Ident, input: ParseStream) -> syn::Result<DynamicsItem> {
    let equation: Expr = input.parse()?;
    let shape = "dynamics must read `x[t+1] == A * x[t] + B * u[t]` (A, B Rust expressions, \
                 A[t] and B[t] for time-varying dynamics)";
    let bad = |e: &dyn quote::ToTokens| syn::Error::new_spanned(e, shape);
    let Expr::Binary(eq) = &equation else {
        return Err(bad(&equation));
    };
    if !matches!(eq.op, BinOp::Eq(_)) {
        return Err(bad(&eq.op));
    }
    let (next_state, step) = indexed_step(&eq.left, true).ok_or_else(|| bad(&eq.left))?;
    let Expr::Binary(sum) = &*eq.right else {
        return Err(bad(&eq.right));
    };
    if !matches!(sum.op, BinOp::Add(_)) {
        return Err(bad(&sum.op));
    }
    let product = |e: &Expr| -> syn::Result<(Expr, Ident)> {
        match e {
            Expr::Binary(p) if matches!(p.op, BinOp::Mul(_)) => {
                let (v, t) = indexed_step(&p.right, false).ok_or_else(|| bad(&p.right))?;
                if t != step {
                    return Err(syn::Error::new_spanned(
                        &t,
                        format!("the step index must be `{step}` as in `{next_state}[{step}+1]`"),
                    ));
                }
                Ok(((*p.left).clone(), v))
            }
            _ => Err(bad(e)),
        }
    };
    let (a, state) = product(&sum.left)?;
    let (b, input_name) = product(&sum.right)?;
    let init = if input.peek(Token![,]) {
        input.parse::<Token![,]>()?;
        let init: Expr = input.parse()?;
        let shape = "the initial state reads `x[0] == x0` (x0 a Rust vector)";
        match &init {
            Expr::Binary(b) if matches!(b.op, BinOp::Eq(_)) => match &*b.left {
                Expr::Index(ix)
                    if single_ident(&ix.expr).is_some_and(|i| i == next_state)
                        && quote::quote!(#ix).to_string().ends_with("[0]") =>
                {
                    Some((*b.right).clone())
                }
                other => return Err(syn::Error::new_spanned(other, shape)),
            },
            other => return Err(syn::Error::new_spanned(other, shape)),
        }
    } else {
        None
    };
    Ok(DynamicsItem {
        init,
        keyword,
        equation: equation.clone(),
        next_state,
        step,
        a,
        state,
        b,
        input: input_name,
    })
}

/// `x[t]` (or `x[t+1]` when `plus_one`): the name and the step identifier.
fn indexed_step(e: &Expr, plus_one: bool) -> Option<(Ident, Ident)> {
    let Expr::Index(ix) = e else { return None };
    let name = single_ident(&ix.expr)?;
    let step = if plus_one {
        let Expr::Binary(b) = &*ix.index else {
            return None;
        };
        match (&b.op, &*b.right) {
            (BinOp::Add(_), Expr::Lit(l)) if quote::quote!(#l).to_string() == "1" => {
                single_ident(&b.left)?
            }
            _ => return None,
        }
    } else {
        single_ident(&ix.index)?
    };
    Some((name, step))
}

/// The identifier of a one-segment path expression.
pub fn single_ident(e: &Expr) -> Option<Ident> {
    match e {
        Expr::Path(p) if p.qself.is_none() && p.path.segments.len() == 1 => {
            let seg = &p.path.segments[0];
            seg.arguments.is_none().then(|| seg.ident.clone())
        }
        _ => None,
    }
}

fn parse_var(keyword: Ident, input: ParseStream) -> syn::Result<VarDecl> {
    let kind = match keyword.to_string().as_str() {
        "binary" => VarKind::Binary,
        "integer" => VarKind::Integer,
        _ => VarKind::Continuous,
    };
    let name: Ident = input.parse()?;
    let len = if input.peek(syn::token::Bracket) {
        let inner;
        bracketed!(inner in input);
        Some(inner.parse()?)
    } else {
        None
    };
    let bounds = if input.peek(Token![in]) {
        let in_token: Token![in] = input.parse()?;
        if kind == VarKind::Binary {
            return Err(syn::Error::new(
                in_token.span,
                "a binary variable is in {0, 1} already: remove the bounds",
            ));
        }
        let inner;
        bracketed!(inner in input);
        let lower: Expr = inner.parse()?;
        inner.parse::<Token![,]>()?;
        let upper: Expr = inner.parse()?;
        if !inner.is_empty() {
            return Err(inner.error("bounds are `[lower, upper]`"));
        }
        Some((lower, upper))
    } else {
        None
    };
    Ok(VarDecl {
        keyword,
        kind,
        name,
        len,
        bounds,
    })
}

/// A statement label: a string literal or a `format!(..)`-like macro call.
fn parse_label(input: ParseStream) -> syn::Result<Expr> {
    if input.peek(LitStr) {
        return Ok(label_of(input.parse()?));
    }
    if input.peek(Ident) && input.peek2(Token![!]) {
        return Ok(Expr::Macro(input.parse()?));
    }
    Err(input.error("expected a label: a string literal such as \"obstacles\" or format!(..)"))
}

fn parse_constraint(keyword: Ident, input: ParseStream) -> syn::Result<ConstraintItem> {
    let label = if input.peek(LitStr) || (input.peek(Ident) && input.peek2(Token![!])) {
        let label = parse_label(input)?;
        input.parse::<Token![:]>()?;
        Some(label)
    } else {
        None
    };
    let whole: Expr = input.parse()?;
    let Expr::Binary(b) = &whole else {
        return Err(syn::Error::new_spanned(
            &whole,
            "a constraint compares two expressions: write `lhs <= rhs`, `lhs >= rhs` or `lhs == rhs`",
        ));
    };
    let cmp = match b.op {
        BinOp::Le(_) => Cmp::Le,
        BinOp::Ge(_) => Cmp::Ge,
        BinOp::Eq(_) => Cmp::Eq,
        BinOp::Lt(_) | BinOp::Gt(_) => {
            return Err(syn::Error::new_spanned(
                b.op,
                "strict inequalities are not closed sets: write `<=` or `>=`",
            ))
        }
        _ => {
            return Err(syn::Error::new_spanned(
                &whole,
                "a constraint compares two expressions: write `lhs <= rhs`, `lhs >= rhs` or `lhs == rhs`",
            ))
        }
    };
    Ok(ConstraintItem {
        keyword,
        label,
        lhs: (*b.left).clone(),
        rhs: (*b.right).clone(),
        cmp,
        whole: whole.clone(),
    })
}

/// `key = expr` pairs in braces; returns the values of `keys` in order (None when absent).
fn parse_fields(
    body: ParseStream,
    span: proc_macro2::Span,
    keys: &[&str],
) -> syn::Result<Vec<Option<Expr>>> {
    let mut out: Vec<Option<Expr>> = keys.iter().map(|_| None).collect();
    while !body.is_empty() {
        let key: Ident = body.parse()?;
        let Some(i) = keys.iter().position(|k| key == k) else {
            return Err(syn::Error::new_spanned(
                &key,
                format!("unknown field `{key}`: expected one of {}", keys.join(", ")),
            ));
        };
        if out[i].is_some() {
            return Err(syn::Error::new_spanned(
                &key,
                format!("field `{key}` is given twice: keep one"),
            ));
        }
        body.parse::<Token![=]>()?;
        out[i] = Some(body.parse()?);
        if body.is_empty() {
            break;
        }
        body.parse::<Token![,]>()?;
    }
    let _ = span;
    Ok(out)
}

fn with_error(span: proc_macro2::Span) -> syn::Error {
    syn::Error::new(
        span,
        "expected `with chance(eps = ..)` or `with cvar(eps = ..)`",
    )
}

fn parse_clauses(input: ParseStream) -> syn::Result<RiskClauses> {
    let with: Ident = input.parse().map_err(|e| with_error(e.span()))?;
    if with != "with" {
        return Err(with_error(with.span()));
    }
    let kind_ident: Ident = input.parse()?;
    let kind = match kind_ident.to_string().as_str() {
        "chance" => RiskKind::Chance,
        "cvar" => RiskKind::Cvar,
        _ => {
            return Err(syn::Error::new_spanned(
                &kind_ident,
                "expected the risk kind: `chance(eps = ..)` or `cvar(eps = ..)`",
            ))
        }
    };
    let args;
    parenthesized!(args in input);
    let eps = named_args(&args, &["eps"])?.remove(0).ok_or_else(|| {
        syn::Error::new_spanned(&kind_ident, format!("write `{kind_ident}(eps = <level>)`"))
    })?;
    let mut clauses = RiskClauses {
        kind_span: kind_ident.span(),
        kind,
        eps,
        moments: MomentsSpec::Trusted,
        big_m: None,
        allocation: None,
    };
    while input.peek(Token![,]) {
        input.parse::<Token![,]>()?;
        let key: Ident = input.parse()?;
        match key.to_string().as_str() {
            "trusted" => {}
            "robust" | "robust_nd" => {
                let args;
                parenthesized!(args in input);
                let mut v = named_args(&args, &["beta", "beta_mean", "beta_cov"])?.into_iter();
                let beta = match (v.next().flatten(), v.next().flatten(), v.next().flatten()) {
                    (Some(b), None, None) => Beta::Split(b),
                    (None, Some(a), Some(b)) => Beta::Explicit(a, b),
                    _ => {
                        return Err(syn::Error::new_spanned(
                            &key,
                            format!(
                                "write `{key}(beta = b)` (split equally) or \
                                 `{key}(beta_mean = a, beta_cov = b)`"
                            ),
                        ))
                    }
                };
                clauses.moments = MomentsSpec::Robust {
                    nd: key == "robust_nd",
                    keyword: key,
                    beta,
                };
            }
            "big_m" => {
                input.parse::<Token![=]>()?;
                let spec = if input.peek(Ident) && input.peek2(syn::token::Paren) {
                    let f: Ident = input.fork().parse()?;
                    if f == "tightest" {
                        input.parse::<Ident>()?;
                        let args;
                        parenthesized!(args in input);
                        BigMSpec::Tightest(args.parse()?)
                    } else {
                        BigMSpec::User(Expr::parse_without_eager_brace(input)?)
                    }
                } else if input.peek(Ident) && input.fork().parse::<Ident>()? == "derived" {
                    input.parse::<Ident>()?;
                    BigMSpec::Derived
                } else {
                    BigMSpec::User(Expr::parse_without_eager_brace(input)?)
                };
                clauses.big_m = Some((key, spec));
            }
            "allocation" => {
                input.parse::<Token![=]>()?;
                clauses.allocation = Some((key, Expr::parse_without_eager_brace(input)?));
            }
            _ => {
                return Err(syn::Error::new_spanned(
                    &key,
                    format!(
                        "unknown clause `{key}`: expected robust(..), robust_nd(..), trusted, \
                         big_m = .., allocation = .."
                    ),
                ))
            }
        }
    }
    Ok(clauses)
}

/// `name = expr, ...` inside parentheses.
fn named_args(args: ParseStream, keys: &[&str]) -> syn::Result<Vec<Option<Expr>>> {
    parse_fields(args, args.span(), keys)
}

fn parse_avoid(keyword: Ident, input: ParseStream) -> syn::Result<AvoidItem> {
    let each = if input.peek(Ident) && input.peek2(LitStr) {
        let e: Ident = input.parse()?;
        if e != "each" {
            return Err(syn::Error::new_spanned(
                &e,
                "expected `avoid \"label\"` or `avoid each \"label\"`",
            ));
        }
        true
    } else {
        false
    };
    let label = parse_label(input)?;
    let clauses = parse_clauses(input)?;
    input.parse::<Token![for]>().map_err(|e| {
        syn::Error::new(
            e.span(),
            "expected the events: `for j in <obstacles>, t in <steps> { q = .., polytope = .. }`",
        )
    })?;
    let mut bindings = Vec::new();
    loop {
        let pat = Pat::parse_single(input)?;
        input.parse::<Token![in]>()?;
        let iter = Expr::parse_without_eager_brace(input)?;
        bindings.push(Binding { pat, iter });
        if input.peek(Token![,]) {
            input.parse::<Token![,]>()?;
        } else {
            break;
        }
    }
    let body;
    let brace = braced!(body in input);
    let body_span = brace.span.join();
    let mut f = parse_fields(&body, body_span, &["obstacle", "step", "q", "polytope"])?.into_iter();
    let (obstacle, step, q, polytope) = (
        f.next().flatten(),
        f.next().flatten(),
        f.next().flatten(),
        f.next().flatten(),
    );
    let (Some(q), Some(polytope)) = (q, polytope) else {
        return Err(syn::Error::new(
            body_span,
            "an avoid statement needs `{ q = <q(x_t)>, polytope = <UncertainPolytope> }` \
             (and `obstacle = .., step = ..` unless the events are bound as `j, t`)",
        ));
    };
    Ok(AvoidItem {
        keyword,
        each,
        label,
        clauses,
        bindings,
        obstacle,
        step,
        q,
        polytope,
        body_span,
    })
}

/// Spans of a pattern's identifiers, in order (for the obstacle/step defaults).
pub fn pat_idents(p: &Pat) -> Vec<Ident> {
    match p {
        Pat::Ident(i) => vec![i.ident.clone()],
        Pat::Tuple(t) => t.elems.iter().flat_map(pat_idents).collect(),
        Pat::Paren(p) => pat_idents(&p.pat),
        _ => Vec::new(),
    }
}

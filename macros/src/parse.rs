//! Tokens to [`ModelInput`]. A statement that does not parse is reported and skipped up to its
//! `;`; a statement that parses but lacks its `;` is reported at its end and kept. So one block
//! reports all its syntax errors at once, without false errors after them.
//!
//! Every delimited group (`(..)`, `[..]`, `{..}`) is parsed to its end, also on errors: syn
//! replaces all errors of a block by "unexpected token" when a group is left half read.

use crate::ast::*;
use crate::symbols::single_ident;
use proc_macro2::{Delimiter, Group, Punct, Spacing, Span, TokenStream, TokenTree};
use syn::parse::{Parse, ParseStream};
use syn::{braced, bracketed, parenthesized, BinOp, Expr, Ident, LitStr, Pat, Token};

/// The statement keywords (and `for`), for the "unknown statement" message.
pub const KEYWORDS: &[&str] = &[
    "horizon",
    "state",
    "input",
    "dynamics",
    "var",
    "binary",
    "integer",
    "constraint",
    "risk",
    "avoid",
    "minimize",
    "maximize",
    "presolve",
    "for",
];

/// `a, b, c` of a list of names.
fn listed(names: &[&str]) -> String {
    names.join(", ")
}

/// `` `a`, `b` `` of a list of names.
fn quoted(names: &[&str]) -> String {
    names
        .iter()
        .map(|n| format!("`{n}`"))
        .collect::<Vec<_>>()
        .join(", ")
}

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
                let inner = rewrite_squares(g.stream());
                // A rebuilt group has one span for both delimiters: keep the original (with
                // its closing span, where a missing `;` is reported) when nothing changed.
                if inner.to_string() == g.stream().to_string() {
                    out.push(trees[i].clone());
                } else {
                    let mut ng = Group::new(g.delimiter(), inner);
                    ng.set_span(g.span());
                    out.push(TokenTree::Group(ng));
                }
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
    /// The syntax errors.
    pub errors: Vec<syn::Error>,
    /// True when a statement was dropped (it did not parse), so the model may lack parts that
    /// were written (validation then does not report a missing objective).
    pub dropped: bool,
}

impl Parse for Parsed {
    fn parse(input: ParseStream) -> syn::Result<Self> {
        let mut errors = Vec::new();
        let mut dropped = false;
        let mut krate = None;
        if input.peek(Token![crate]) {
            match parse_crate(input) {
                Ok(path) => krate = Some(path),
                Err(e) => {
                    errors.push(e);
                    skip_statement(input);
                }
            }
        }
        let items = parse_items(input, &mut errors, &mut dropped);
        Ok(Parsed {
            input: ModelInput { krate, items },
            errors,
            dropped,
        })
    }
}

/// `crate = path;`
fn parse_crate(input: ParseStream) -> syn::Result<syn::Path> {
    input.parse::<Token![crate]>()?;
    let usage = "name the facade as `crate = ::my_riskcone;`";
    input
        .parse::<Token![=]>()
        .map_err(|e| syn::Error::new(e.span(), format!("expected `=`: {usage}")))?;
    let path = input
        .parse()
        .map_err(|e| syn::Error::new(e.span(), format!("expected a path: {usage}")))?;
    input
        .parse::<Token![;]>()
        .map_err(|e| syn::Error::new(e.span(), format!("expected `;`: {usage}")))?;
    Ok(path)
}

fn parse_items(input: ParseStream, errors: &mut Vec<syn::Error>, dropped: &mut bool) -> Vec<Item> {
    let mut items = Vec::new();
    while !input.is_empty() {
        match parse_item(input, errors, dropped) {
            Ok(item) => items.push(item),
            Err(e) => {
                errors.push(e);
                *dropped = true;
                skip_statement(input);
            }
        }
    }
    items
}

/// Skip token trees up to and including the next top-level `;`, or up to a `{..}` body and the
/// `;` right after it (a `for` statement ends with its body, `risk` and `avoid` with `};`).
fn skip_statement(input: ParseStream) {
    let _ = input.step(|cursor| {
        let mut rest = *cursor;
        while let Some((tt, next)) = rest.token_tree() {
            rest = next;
            match &tt {
                TokenTree::Punct(p) if p.as_char() == ';' => break,
                TokenTree::Group(g) if g.delimiter() == Delimiter::Brace => {
                    if let Some((TokenTree::Punct(p), after)) = rest.token_tree() {
                        if p.as_char() == ';' {
                            rest = after;
                        }
                    }
                    break;
                }
                _ => {}
            }
        }
        Ok(((), rest))
    });
}

/// Parse a group's whole content with `f`. On an error the rest of the group is skipped, so the
/// error is the one reported (see the module docs).
fn whole_group<T>(
    content: ParseStream,
    f: impl FnOnce(ParseStream) -> syn::Result<T>,
) -> syn::Result<T> {
    let out = f(content);
    if out.is_err() {
        let _ = content.parse::<TokenStream>();
    }
    out
}

/// One expression filling a group (`[n]`, `tightest(M)`); `usage` says what belongs there.
fn one_expr(content: ParseStream, usage: &str) -> syn::Result<Expr> {
    whole_group(content, |c| {
        let e: Expr = c.parse()?;
        if !c.is_empty() {
            let extra: TokenTree = c.parse()?;
            return Err(syn::Error::new(
                extra.span(),
                format!("unexpected `{extra}`: {usage}"),
            ));
        }
        Ok(e)
    })
}

/// True when the next tokens start a statement (or end the block): then a missing `;` is all
/// that is wrong with the statement before.
fn at_statement_start(input: ParseStream) -> bool {
    if input.is_empty() || input.peek(Token![for]) {
        return true;
    }
    input
        .fork()
        .parse::<Ident>()
        .is_ok_and(|k| KEYWORDS.iter().any(|w| k == w))
}

/// The span of the last token tree from `start` up to (not including) `end`: where a missing
/// `;` belongs.
fn last_span(start: syn::buffer::Cursor, end: syn::buffer::Cursor) -> Option<Span> {
    let mut last = None;
    let mut c = start;
    while c != end {
        let Some((tt, next)) = c.token_tree() else {
            break;
        };
        last = Some(match &tt {
            TokenTree::Group(g) => g.span_close(),
            t => t.span(),
        });
        c = next;
    }
    last
}

fn parse_item(
    input: ParseStream,
    errors: &mut Vec<syn::Error>,
    dropped: &mut bool,
) -> syn::Result<Item> {
    let start = input.cursor();
    if input.peek(Token![for]) {
        let for_token: Token![for] = input.parse()?;
        let pat = Pat::parse_single(input)?;
        input.parse::<Token![in]>()?;
        let iter = Expr::parse_without_eager_brace(input)?;
        let body;
        braced!(body in input);
        let items = parse_items(&body, errors, dropped);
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
                format!("expected a statement: one of {}", listed(KEYWORDS)),
            ))
        }
    };
    let statement = keyword.to_string();
    let keyword_span = keyword.span();
    let item = match statement.as_str() {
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
                Some(one_expr(
                    &inner,
                    &format!("the dimension is one expression: `{keyword} {name}[n]`"),
                )?)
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
        "constraint" => Item::Constraint(parse_constraint(input)?),
        "risk" => {
            let label = parse_label(input)?;
            let clauses = parse_clauses(input)?;
            if !input.peek(syn::token::Brace) {
                return Err(input.error(format!(
                    "expected the body: write `{}`",
                    Fields::risk_body().usage
                )));
            }
            let body;
            let brace = braced!(body in input);
            let fields = whole_group(&body, |b| parse_fields(b, &Fields::risk_body()))?;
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
                format!(
                    "unknown statement `{keyword}`{}: expected one of {}",
                    did_you_mean(&keyword, KEYWORDS),
                    listed(KEYWORDS)
                ),
            ))
        }
    };
    if input.peek(Token![;]) {
        input.parse::<Token![;]>()?;
    } else if at_statement_start(input) {
        // Only the `;` is missing: say so where it belongs and keep the statement.
        let span = last_span(start, input.cursor()).unwrap_or(keyword_span);
        errors.push(syn::Error::new(
            span,
            format!("missing `;` at the end of this `{statement}` statement: add `;` here"),
        ));
    } else {
        let extra: TokenTree = input.parse()?;
        errors.push(syn::Error::new(
            extra.span(),
            format!(
                "unexpected `{extra}` after the `{statement}` statement: end the statement with \
                 `;` before it, or remove it"
            ),
        ));
        skip_statement(input);
    }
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
        Some(one_expr(
            &inner,
            &format!("the length is one expression: `{keyword} {name}[n]`"),
        )?)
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
        let usage = format!("write the bounds as `{keyword} {name} in [lower, upper]`");
        if !input.peek(syn::token::Bracket) {
            return Err(input.error(&usage));
        }
        let inner;
        bracketed!(inner in input);
        Some(whole_group(&inner, |b| {
            let lower: Expr = b.parse()?;
            b.parse::<Token![,]>()
                .map_err(|e| syn::Error::new(e.span(), &usage))?;
            let upper: Expr = b.parse()?;
            if !b.is_empty() {
                return Err(b.error(&usage));
            }
            Ok((lower, upper))
        })?)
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

fn parse_constraint(input: ParseStream) -> syn::Result<ConstraintItem> {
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
        label,
        lhs: (*b.left).clone(),
        rhs: (*b.right).clone(),
        cmp,
        whole: whole.clone(),
    })
}

/// A `key = value` list: a clause's parameters (`chance(eps = ..)`) or a statement's fields
/// (`{ q = .., delta = .. }`), with what the errors say about it.
struct Fields {
    /// Where the list is, for the messages: "`chance(..)`", "the risk statement".
    place: String,
    /// "parameter" or "field".
    noun: &'static str,
    /// The keys, in the order of the returned values.
    keys: &'static [&'static str],
    /// The list written correctly.
    usage: String,
    /// What the usage leaves out, after it.
    note: &'static str,
}

impl Fields {
    fn risk_kind(kind: &Ident) -> Fields {
        Fields {
            place: format!("`{kind}(..)`"),
            noun: "parameter",
            keys: &["eps"],
            usage: format!("{kind}(eps = 0.05)"),
            note: "",
        }
    }

    fn robust(clause: &Ident) -> Fields {
        Fields {
            place: format!("`{clause}(..)`"),
            noun: "parameter",
            keys: &["beta", "beta_mean", "beta_cov"],
            usage: format!(
                "{clause}(beta = 1e-3)` (split equally) or `{clause}(beta_mean = 5e-4, beta_cov = 5e-4)"
            ),
            note: "",
        }
    }

    fn risk_body() -> Fields {
        Fields {
            place: "the risk statement".into(),
            noun: "field",
            keys: &["q", "delta"],
            usage: "{ q = [x[t][0], x[t][1], 1], delta = <Delta> }".into(),
            note: "",
        }
    }

    fn avoid_body() -> Fields {
        Fields {
            place: "the avoid statement".into(),
            noun: "field",
            keys: &["obstacle", "step", "q", "polytope"],
            usage: "{ q = [x[t][0], x[t][1], 1], polytope = <UncertainPolytope> }".into(),
            note: ", with `obstacle = .., step = ..` when the events are not bound as `j, t`",
        }
    }

    fn unknown(&self, key: &Ident) -> syn::Error {
        let (place, noun, usage, note) = (&self.place, self.noun, &self.usage, self.note);
        let keys = quoted(self.keys);
        let known = if self.keys.len() == 1 {
            format!("its only {noun} is {keys}")
        } else {
            format!("its {noun}s are {keys}")
        };
        syn::Error::new_spanned(
            key,
            format!(
                "unknown {noun} `{key}` of {place}{}: {known}; write `{usage}`{note}",
                did_you_mean(key, self.keys)
            ),
        )
    }
}

/// `key = expr, ...` (the whole content of a group); the values of `spec.keys` in order (None
/// when absent).
fn parse_fields(body: ParseStream, spec: &Fields) -> syn::Result<Vec<Option<Expr>>> {
    let mut out: Vec<Option<Expr>> = spec.keys.iter().map(|_| None).collect();
    let usage = |e: syn::Error, what: &str| {
        syn::Error::new(
            e.span(),
            format!("expected {what}: write `{}`{}", spec.usage, spec.note),
        )
    };
    while !body.is_empty() {
        let key: Ident = body
            .parse()
            .map_err(|e| usage(e, &format!("a {}", spec.noun)))?;
        let Some(i) = spec.keys.iter().position(|k| key == k) else {
            return Err(spec.unknown(&key));
        };
        if out[i].is_some() {
            return Err(syn::Error::new_spanned(
                &key,
                format!("the {} `{key}` is given twice: keep one", spec.noun),
            ));
        }
        body.parse::<Token![=]>()
            .map_err(|e| usage(e, &format!("`=` after `{key}`")))?;
        out[i] = Some(body.parse()?);
        if body.is_empty() {
            break;
        }
        body.parse::<Token![,]>()
            .map_err(|e| usage(e, "`,` between the entries"))?;
    }
    Ok(out)
}

/// The clauses that may follow the risk kind, and their keywords.
const CLAUSES: &[&str] = &[
    "robust(..)",
    "robust_nd(..)",
    "trusted",
    "big_m = ..",
    "disjunction = ..",
    "allocation = ..",
];
const CLAUSE_KEYWORDS: &[&str] = &[
    "robust",
    "robust_nd",
    "trusted",
    "big_m",
    "disjunction",
    "allocation",
];

/// `` (did you mean `big_m`?)`` when `key` is one or two edits from a known name.
fn did_you_mean(key: &Ident, known: &[&str]) -> String {
    let key = key.to_string();
    known
        .iter()
        .map(|k| (edit_distance(&key, k), k))
        .filter(|(d, _)| *d <= 2)
        .min()
        .map(|(_, k)| format!(" (did you mean `{k}`?)"))
        .unwrap_or_default()
}

/// Levenshtein distance.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diag = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let next = (row[j + 1] + 1)
                .min(row[j] + 1)
                .min(diag + usize::from(ca != cb));
            diag = row[j + 1];
            row[j + 1] = next;
        }
    }
    row[b.len()]
}

fn with_error(span: Span) -> syn::Error {
    syn::Error::new(
        span,
        "expected `with chance(eps = ..)` or `with cvar(eps = ..)`",
    )
}

/// `name(..)` of a clause: the parenthesised content, or an error saying how it is written.
fn clause_args<'a>(
    input: ParseStream<'a>,
    usage: &str,
) -> syn::Result<syn::parse::ParseBuffer<'a>> {
    if !input.peek(syn::token::Paren) {
        return Err(input.error(format!("expected parentheses: write `{usage}`")));
    }
    let args;
    parenthesized!(args in input);
    Ok(args)
}

fn parse_clauses(input: ParseStream) -> syn::Result<RiskClauses> {
    let with: Ident = input.parse().map_err(|e| with_error(e.span()))?;
    if with != "with" {
        return Err(with_error(with.span()));
    }
    let kind_ident: Ident = input.parse().map_err(|e| with_error(e.span()))?;
    let kind = match kind_ident.to_string().as_str() {
        "chance" => RiskKind::Chance,
        "cvar" => RiskKind::Cvar,
        _ => {
            return Err(syn::Error::new_spanned(
                &kind_ident,
                format!(
                    "unknown risk kind `{kind_ident}`{}: the kinds are `chance` and `cvar`; \
                     write `chance(eps = 0.05)` or `cvar(eps = 0.05)`",
                    did_you_mean(&kind_ident, &["chance", "cvar"])
                ),
            ))
        }
    };
    let spec = Fields::risk_kind(&kind_ident);
    let args = clause_args(input, &spec.usage)?;
    let eps = whole_group(&args, |a| parse_fields(a, &spec))?
        .remove(0)
        .ok_or_else(|| {
            syn::Error::new_spanned(
                &kind_ident,
                format!(
                    "`{kind_ident}(..)` needs the risk level: write `{}`",
                    spec.usage
                ),
            )
        })?;
    let mut clauses = RiskClauses {
        kind,
        eps,
        moments: MomentsSpec::Trusted,
        big_m: None,
        disjunction: None,
        allocation: None,
    };
    while input.peek(Token![,]) {
        input.parse::<Token![,]>()?;
        let key: Ident = input.parse().map_err(|e| {
            syn::Error::new(
                e.span(),
                format!("expected a clause after `,`: one of {}", quoted(CLAUSES)),
            )
        })?;
        match key.to_string().as_str() {
            "trusted" => {}
            "robust" | "robust_nd" => {
                let spec = Fields::robust(&key);
                let args = clause_args(input, &spec.usage)?;
                let mut v = whole_group(&args, |a| parse_fields(a, &spec))?.into_iter();
                let beta = match (v.next().flatten(), v.next().flatten(), v.next().flatten()) {
                    (Some(b), None, None) => Beta::Split(b),
                    (None, Some(a), Some(b)) => Beta::Explicit(a, b),
                    _ => {
                        return Err(syn::Error::new_spanned(
                            &key,
                            format!(
                            "`{key}(..)` takes `beta`, or `beta_mean` and `beta_cov`: write `{}`",
                            spec.usage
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
                let usage = "write `big_m = derived`, `big_m = tightest(M)` or `big_m = M` \
                             (M a positive number)";
                input
                    .parse::<Token![=]>()
                    .map_err(|e| syn::Error::new(e.span(), format!("expected `=`: {usage}")))?;
                let spec = if input.peek(Ident) && input.peek2(syn::token::Paren) {
                    let f: Ident = input.fork().parse()?;
                    if f == "tightest" {
                        input.parse::<Ident>()?;
                        let args = clause_args(input, "tightest(M)")?;
                        BigMSpec::Tightest(one_expr(&args, usage)?)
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
            "disjunction" => {
                let usage = "write `disjunction = hull`, `disjunction = big_m` or \
                             `disjunction = <Disjunction>`";
                input
                    .parse::<Token![=]>()
                    .map_err(|e| syn::Error::new(e.span(), format!("expected `=`: {usage}")))?;
                let word = if input.peek(Ident) && !input.peek2(Token![::]) {
                    Some(input.fork().parse::<Ident>()?.to_string())
                } else {
                    None
                };
                let spec = match word.as_deref() {
                    Some("hull") => {
                        input.parse::<Ident>()?;
                        DisjunctionSpec::Hull
                    }
                    Some("big_m") => {
                        input.parse::<Ident>()?;
                        DisjunctionSpec::BigM
                    }
                    _ => DisjunctionSpec::Expr(Expr::parse_without_eager_brace(input)?),
                };
                clauses.disjunction = Some((key, spec));
            }
            "allocation" => {
                input.parse::<Token![=]>().map_err(|e| {
                    syn::Error::new(
                        e.span(),
                        "expected `=`: write `allocation = <JointAllocation>` (`avoid`) or \
                         `allocation = <ModeAllocation>` (`risk`, `avoid each`)",
                    )
                })?;
                clauses.allocation = Some((key, Expr::parse_without_eager_brace(input)?));
            }
            _ => {
                return Err(syn::Error::new_spanned(
                    &key,
                    format!(
                    "unknown clause `{key}`{}: the clauses after `{kind_ident}(eps = ..)` are {}",
                    did_you_mean(&key, CLAUSE_KEYWORDS),
                    quoted(CLAUSES)
                ),
                ))
            }
        }
    }
    Ok(clauses)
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
    if !input.peek(syn::token::Brace) {
        return Err(input.error(format!(
            "expected the body: write `{}`",
            Fields::avoid_body().usage
        )));
    }
    let body;
    let brace = braced!(body in input);
    let body_span = brace.span.join();
    let mut f = whole_group(&body, |b| parse_fields(b, &Fields::avoid_body()))?.into_iter();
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

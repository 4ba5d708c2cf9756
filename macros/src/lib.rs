//! The `model!` macro of riskcone (docs in progress).
#![deny(missing_docs)]

mod ast;
mod expand;
mod parse;
mod validate;

use proc_macro::TokenStream;

/// A planning problem in the paper's notation, expanded into calls of the builder API.
#[proc_macro]
pub fn model(input: TokenStream) -> TokenStream {
    let tokens = parse::rewrite_squares(input.into());
    let parsed = match syn::parse2::<parse::Parsed>(tokens) {
        Ok(p) => p,
        Err(e) => return e.to_compile_error().into(),
    };
    let (syms, errors) = validate::validate(&parsed.input, parsed.errors.is_empty());
    let mut all = parsed.errors;
    all.extend(errors);
    if all.is_empty() {
        expand::expand(&parsed.input, &syms).into()
    } else {
        expand::dummy(&parsed.input, all).into()
    }
}

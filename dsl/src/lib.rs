#![deny(missing_docs)]
//! Modeling core of riskcone: uncertainty models, risk constants and statements, and the compiler
//! from a chance-constrained planning model to a mixed-integer second-order cone program.

pub mod risk;
pub mod uncertainty;

//! riskcone: a modeling DSL for chance-constrained trajectory planning with Gaussian-mixture
//! uncertainty, compiled to mixed-integer second-order cone programs.
#![deny(missing_docs)]

pub mod scene;

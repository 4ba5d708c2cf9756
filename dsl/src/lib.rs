//! Modeling core of riskcone: chance-constrained trajectory planning with Gaussian-mixture
//! uncertainty.
#![deny(missing_docs)]

pub mod planning;
pub mod validate;

/// Placeholder from the workspace skeleton.
pub fn _x() {}

//! Solver backends of riskcone: the [`Solver`] trait, the [`Clarabel`] backend for continuous
//! cone programs, and (in `bnb`) branch and bound for mixed-integer SOCPs.
//!
//! Every backend takes a [`ConeProgram`](riskcone_dsl::ConeProgram) and [`SolveOptions`] and
//! returns a [`Solution`], so swapping backends is one line.
// `!(a <= b)` is how these crates say "fails unless provably within": a NaN must fail a
// check, which `a > b` would let pass.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
#![deny(missing_docs)]

pub mod bnb;
pub mod bounds;
pub mod certificate;
pub mod clarabel_backend;
pub mod enumerate;
pub mod error;
pub mod reused_bounds;
mod scaling;
pub mod solution;
pub mod solver;

// Clarabel's SDP support (feature `sdp`) calls BLAS and LAPACK by their Fortran names
// (`dsyevr_`, `dgemm_`, ...), which its `-sys` crates only declare. riskcone-lapack defines them
// in pure Rust; rustc links a dependency only when it is used, hence this `use`.
#[cfg(feature = "sdp")]
use riskcone_lapack as _;

pub use bnb::BranchAndBound;
pub use bounds::LpBounds;
pub use clarabel_backend::Clarabel;
pub use enumerate::Enumerate;
pub use error::SolverError;
pub use reused_bounds::{ReuseStats, ReusedLpBounds};
pub use solution::{Progress, Solution, SolveStats, Status};
pub use solver::{Capabilities, SolveOptions, Solver, StartEffort};

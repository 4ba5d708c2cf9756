//! Errors a backend returns instead of a solution (a solve that ran returns a
//! [`Solution`](crate::Solution) with its status, even when infeasible).

use thiserror::Error;

/// Why a backend could not run a solve.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum SolverError {
    /// The program has integer variables and the backend is continuous only.
    #[error("{backend} solves continuous programs only, but this program has {count} integer variables: use BranchAndBound, or set SolveOptions::relax_integers to solve the relaxation")]
    IntegersNotSupported {
        /// The backend's name.
        backend: &'static str,
        /// Number of integer variables.
        count: usize,
    },
    /// The program is malformed (sizes, cones, non-finite data).
    #[error("invalid cone program: {0}")]
    InvalidProgram(String),
    /// Options out of range.
    #[error("invalid solve options: {0}")]
    InvalidOptions(String),
    /// The underlying solver refused the data or failed to set up.
    #[error("{backend} failed: {message}")]
    Backend {
        /// The backend's name.
        backend: &'static str,
        /// What it said.
        message: String,
    },
}

//! The continuous relaxation backend that branch and bound solves at every node.
//!
//! A [`Relaxation`] sets a solver up once per branch-and-bound run ([`Relaxation::setup`]); the
//! [`RelaxationSession`] it returns re-solves the same program with new bounds on the integer
//! variables. Bounds are rows of `A` (see [`IntegerBoundRows`]), so a session only writes the
//! entries of `b` that changed and keeps everything else, including the symbolic factorisation.

use crate::error::SolverError;
use crate::solver::SolveOptions;
use riskcone_dsl::ConeProgram;
use std::time::Instant;

/// The two rows of `A` that hold one integer variable's bounds.
///
/// Row `lower_row` is `-x_j + s = -l` and row `upper_row` is `x_j + s = u`, both in a
/// nonnegative cone, each with no other entry; so the bounds of `x_j` are `-b[lower_row]` and
/// `b[upper_row]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct IntegerBoundRows {
    /// The variable's column.
    pub column: usize,
    /// Row of `-x_j + s = -l`.
    pub lower_row: usize,
    /// Row of `x_j + s = u`.
    pub upper_row: usize,
}

/// The program a session is set up for, with the integers' rows and root bounds.
#[derive(Clone, Copy, Debug)]
pub struct RelaxationProblem<'a> {
    /// The program (its `b` holds some bounds; the session overwrites the integers' rows).
    pub program: &'a ConeProgram,
    /// The bound rows of integer `k` of `program.integers`, for every `k`.
    pub rows: &'a [IntegerBoundRows],
    /// Lower bound of integer `k` at the root.
    pub lower: &'a [f64],
    /// Upper bound of integer `k` at the root.
    pub upper: &'a [f64],
}

/// How a node relaxation ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RelaxStatus {
    /// Solved; `objective`, `bound` and the point are valid.
    Solved,
    /// The relaxation has no feasible point (a certificate was found).
    Infeasible,
    /// The relaxation is unbounded below.
    Unbounded,
    /// The run's deadline passed during the solve.
    TimeLimit,
    /// The solver failed (numerical error, no progress, iteration limit): nothing is known.
    Failed,
}

/// The result of one relaxation solve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NodeRelaxation {
    /// How it ended.
    pub status: RelaxStatus,
    /// Primal objective `1/2 x'Px + q'x + c` of the stored minimisation (without the user's
    /// sign), when solved.
    pub objective: f64,
    /// A lower bound on the relaxation's optimum: the smaller of the primal and dual
    /// objectives (they differ by the solver's gap tolerance).
    pub bound: f64,
    /// Interior-point iterations spent.
    pub iterations: u64,
    /// The solver stopped at reduced accuracy (an "almost" status).
    pub reduced_accuracy: bool,
}

impl NodeRelaxation {
    /// A result that carries no solution (infeasible, failed, ...).
    pub fn without_point(status: RelaxStatus, iterations: u64, reduced_accuracy: bool) -> Self {
        NodeRelaxation {
            status,
            objective: f64::NAN,
            bound: f64::NAN,
            iterations,
            reduced_accuracy,
        }
    }

    /// True when a second opinion is needed before the result is trusted: the solver failed,
    /// or it reported infeasibility or unboundedness at reduced accuracy.
    pub fn needs_retry(&self) -> bool {
        match self.status {
            RelaxStatus::Failed => true,
            RelaxStatus::Infeasible | RelaxStatus::Unbounded => self.reduced_accuracy,
            RelaxStatus::Solved | RelaxStatus::TimeLimit => false,
        }
    }
}

/// A continuous conic solver used for node relaxations (the type parameter of
/// [`BranchAndBound`](crate::BranchAndBound)).
pub trait Relaxation: Sync {
    /// One solver set up for one program, re-solved with new integer bounds.
    type Session: RelaxationSession;

    /// The backend's name.
    fn name(&self) -> &'static str;

    /// Set a solver up for `problem` at its root bounds. `deadline`, when given, stops solves
    /// that run past it (they report [`RelaxStatus::TimeLimit`]).
    fn setup(
        &self,
        problem: &RelaxationProblem<'_>,
        options: &SolveOptions,
        deadline: Option<Instant>,
    ) -> Result<Self::Session, SolverError>;
}

/// A solver set up for one program.
///
/// The result of a solve must depend only on the bounds passed, not on earlier solves of the
/// session, so that branch and bound is deterministic.
pub trait RelaxationSession: Send {
    /// Solve with integer `k` bounded by `lower[k] <= x <= upper[k]`.
    fn solve(&mut self, lower: &[f64], upper: &[f64]) -> NodeRelaxation;

    /// Solve the same relaxation again with a fresh solver and more robust settings, after
    /// [`solve`](Self::solve) gave a result that [`needs_retry`](NodeRelaxation::needs_retry).
    fn retry(&mut self, lower: &[f64], upper: &[f64]) -> NodeRelaxation;

    /// The primal point of the last solve or retry that returned [`RelaxStatus::Solved`].
    fn x(&self) -> &[f64];
}

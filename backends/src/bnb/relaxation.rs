//! The continuous relaxation backend that branch and bound solves at every node.
//!
//! A [`Relaxation`] sets a solver up once per branch-and-bound run ([`Relaxation::setup`]); the
//! [`RelaxationSession`] it returns re-solves the same program with new bounds on the integer
//! variables. Bounds are rows of `A` (see [`IntegerBoundRows`]), so a session only writes the
//! entries of `b` that changed and keeps everything else, including the symbolic factorisation.
//! An infinite bound means "no row": a session leaves that row out of the solve (an integer
//! without a finite bound gets its bound rows only once branching gives it one).
//!
//! Branch and bound trusts nothing a session reports: it checks the point, bounds the node
//! from the dual point [`z`](RelaxationSession::z) and checks infeasibility certificates and
//! rays on the program itself (see [`certificate`](crate::certificate)).

use crate::error::SolverError;
use crate::solver::SolveOptions;
use riskcone_dsl::ConeProgram;
use std::time::Instant;

/// The two rows of `A` that hold one integer variable's bounds.
///
/// Row `lower_row` is `-x_j + s = -l` and row `upper_row` is `x_j + s = u`, both in a
/// nonnegative cone, each with no other entry; so the bounds of `x_j` are `-b[lower_row]` and
/// `b[upper_row]`. A row whose bound is infinite is left out of the solve.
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
    /// Lower bound of integer `k` at the root (`-inf`: no row).
    pub lower: &'a [f64],
    /// Upper bound of integer `k` at the root (`+inf`: no row).
    pub upper: &'a [f64],
    /// Factors of the continuous columns in extreme units under which to solve
    /// ([`column_scales`](crate::scaling::column_scales) of `program`, as branch and bound's
    /// preparation computed them; `None`: the program's own units). The search checks rays in
    /// these same units, so a session must not derive its own.
    pub scales: Option<&'a [f64]>,
}

/// How a node relaxation ended (what the solver claims; branch and bound checks it).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RelaxStatus {
    /// Solved to the solver's full accuracy: `objective`, `bound` and the point are its
    /// answer.
    Solved,
    /// Stopped early with a point (reduced accuracy, iteration limit, no progress): the point
    /// and the dual point [`z`](RelaxationSession::z) are the last iterates; `bound` is not
    /// to be trusted.
    Inexact,
    /// The solver claims no feasible point; [`z`](RelaxationSession::z) holds its
    /// certificate.
    Infeasible,
    /// The solver claims the relaxation unbounded below; [`x`](RelaxationSession::x) holds its
    /// improving ray.
    Unbounded,
    /// Stopped once the solver's dual objective passed the cutoff of
    /// [`set_cutoff`](RelaxationSession::set_cutoff): the point and the dual point are the last
    /// iterates, `bound` is not to be trusted (branch and bound certifies one from the dual
    /// point, and prunes the node only when that bound is past its incumbent).
    AboveCutoff,
    /// The run's deadline passed during the solve.
    TimeLimit,
    /// The solver failed without a usable point.
    Failed,
}

/// The result of one relaxation solve.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NodeRelaxation {
    /// How it ended.
    pub status: RelaxStatus,
    /// Primal objective `1/2 x'Px + q'x + c` of the stored minimisation (without the user's
    /// sign), when there is a point.
    pub objective: f64,
    /// The solver's own lower bound on the relaxation's optimum: the smaller of the primal and
    /// dual objectives (they differ by the solver's gap tolerance); meaningful for
    /// [`RelaxStatus::Solved`] only.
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
/// The results must be deterministic given the sequence of calls (branch and bound assigns
/// nodes to sessions deterministically, so its search is too). A session may adapt to the
/// solves before (the Clarabel session refines every node once its cheap solves often end
/// uncleanly), but the result of a solve must not depend on anything else.
pub trait RelaxationSession: Send {
    /// Solve with integer `k` bounded by `lower[k] <= x <= upper[k]` (infinite: no row).
    fn solve(&mut self, lower: &[f64], upper: &[f64]) -> NodeRelaxation;

    /// Solve the same relaxation again with a fresh solver and the session's fallback settings
    /// number `attempt` (0, 1, ...; tighter tolerances first), after a result that did not pass
    /// branch and bound's checks. `None` when there is no such attempt.
    fn retry(&mut self, lower: &[f64], upper: &[f64], attempt: usize) -> Option<NodeRelaxation>;

    /// Let the following [`solve`](Self::solve) calls stop early, with
    /// [`RelaxStatus::AboveCutoff`], once the solver's dual objective (the stored minimisation
    /// sense, the objective constant included) exceeds `cutoff` with its iterate nearly
    /// feasible; `f64::INFINITY` turns it off. Retries never stop early. Branch and bound sets
    /// it from its incumbent around a node's own solve only. The default ignores it (a
    /// backend need not stop early).
    fn set_cutoff(&mut self, cutoff: f64) {
        let _ = cutoff;
    }

    /// The primal point of the last solve or retry ([`RelaxStatus::Solved`],
    /// [`RelaxStatus::Inexact`] and [`RelaxStatus::AboveCutoff`]), or its improving ray
    /// ([`RelaxStatus::Unbounded`]).
    fn x(&self) -> &[f64];

    /// The dual point of the last solve or retry, one entry per row of the problem's program
    /// (0 for rows left out): the multipliers ([`RelaxStatus::Solved`],
    /// [`RelaxStatus::Inexact`], [`RelaxStatus::AboveCutoff`]) or the infeasibility certificate
    /// ([`RelaxStatus::Infeasible`]).
    fn z(&self) -> &[f64];
}

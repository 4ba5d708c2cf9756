//! Branch and bound for mixed-integer SOCPs over a continuous conic backend.
//!
//! [`BranchAndBound`] implements [`Solver`]; the relaxation backend is its type parameter
//! (`BranchAndBound<ClarabelRelaxation>` by default), so swapping the node solver is a type
//! and swapping the whole backend one line.
//!
//! ```
//! use riskcone_backends::{BranchAndBound, Solver, SolveOptions, Status};
//! use riskcone_dsl::Model;
//! // max 5a + 4b + 3c  s.t.  2a + 3b + c <= 5,  a, b, c binary: of the 8 choices the best
//! // feasible one is a = b = 1 (weight 5, value 9); all three weigh 6.
//! let mut m = Model::new();
//! let a = m.add_binary("a").unwrap();
//! let b = m.add_binary("b").unwrap();
//! let c = m.add_binary("c").unwrap();
//! m.add((2.0 * a + 3.0 * b + c).leq(5.0)).unwrap();
//! m.maximize(5.0 * a + 4.0 * b + 3.0 * c);
//! let sol = BranchAndBound::new().solve(&m.compile().unwrap(), &SolveOptions::default()).unwrap();
//! assert_eq!(sol.status, Status::Optimal);
//! assert!((sol.objective.unwrap() - 9.0).abs() < 1e-6);
//! ```
//!
//! # The algorithm
//! - **Nodes are cheap.** Integer bounds are rows of `A` ([`IntegerBoundRows`]); one relaxation
//!   session per thread is set up once per solve and a node only rewrites the entries of `b` at
//!   the rows whose bounds differ from the previous node's (Clarabel: `update_b`, presolve off,
//!   symbolic factorisation kept). A node stores only its bound changes from the root.
//! - **Selection.** Depth first until the first incumbent, then best bound with plunging:
//!   after a node is branched the search goes on with its preferred child (else a sibling)
//!   while that node's bound is within 2% of the gap between the best open bound and the
//!   incumbent, for at most 20 nodes; then the open node of smallest bound (deeper and newer
//!   first among equal bounds).
//! - **Branching** ([`BranchingRule`]): on one-hot groups when the program has verified ones
//!   (one child per face, the most fractional group first), otherwise reliability branching on the
//!   integers: pseudo-costs (the average bound gain per unit of fractionality down and up,
//!   learnt from every child's relaxation), scored by the product rule; integers with fewer
//!   than two observations per side are scored by strong branching (both children's
//!   relaxations solved, at most 8 candidates) instead, and a strong-branching child whose
//!   infeasibility is certified removes that side from the node.
//!   Groups whose point already satisfies one face's rows (*repairable*: the Big-M rows, or
//!   a convex-hull face's cone read at the aggregate point) come last; a
//!   node whose fractional groups are all repairable tries the repaired point at once, which
//!   settles it when it is as good as the node's bound (obstacles that do not matter at a node
//!   are never branched on there).
//! - **Incumbents.** A node whose point is integral within `int_tol` is rounded and the point
//!   verified by a solve with every integer fixed at its rounded value; the incumbent's
//!   objective is [`ConeProgram::objective_value`] at that point. A supplied
//!   [`SolveOptions::initial_solution`] and a rounding of the root point are tried first
//!   (the rounding only where some integer is outside the repairable groups).
//! - **Pruning at the cutoff.** A node whose relaxation bound prunes against the incumbent
//!   (as it stood when the node's batch was taken) is closed at once, without branching or
//!   heuristics; its solve may stop early, once the solver's dual objective is past the
//!   incumbent with a nearly feasible iterate, and the node is then closed only when the
//!   certified bound of that iterate's dual point prunes it (otherwise it is solved again in
//!   full).
//! - **Root cuts** (`cuts.rs`, programs without compiler-made one-hot groups): rounds of MIR
//!   cuts of the linear rows (aggregated with other rows and the cones' tangents), over
//!   integer and implied-integer columns, appended as rows of every node's relaxation when
//!   they raise the root bound by at least 2% (those that bind at the last root point).
//! - **Primal heuristics** (between batches, on the main thread, at points fixed by the node
//!   count, so the result does not depend on thread timing): dives every 50 nodes while there
//!   is no incumbent (rounding upwards, by locks, by fractionality; then towards the
//!   incumbent), RENS around a node's point, and RINS around the incumbent and a node's point
//!   once there is one; within a budget of node evaluations and interior-point
//!   iterations (20 node evaluations plus a fifth of the tree's nodes). Their points pass
//!   the same check as every other candidate.
//! - **Parallel search** (`threads > 1`): batches of up to `threads` open nodes, taken in
//!   selection order, are solved in parallel (node `i` of a batch on session `i`), and the
//!   results are applied in batch order. Evaluation depends on the incumbent only as it stood
//!   when the batch was taken (and on the worker's own history of stops at the cutoff), so
//!   the result is deterministic for a given input and thread count, and optimal within the
//!   same tolerances whatever the count.
//!
//! # What "optimal" means
//! Work is in the stored minimisation (`objective_sign *` the user's objective). A node is
//! pruned when `bound + tol >= incumbent - allowed`, where
//! `allowed = max(abs_gap, rel_gap * max(|incumbent|, 1e-10))` (so either gap being met
//! suffices: CPLEX's relative gap `|incumbent - bound| / max(|incumbent|, 1e-10)`, see
//! [`mip_gap`]) and `tol = 10 * feas_tol * max(1, |bound|)` is the accuracy of an
//! interior-point objective: a relaxation within it of the incumbent is treated as no better.
//! A node's bound is the smaller of its relaxation's primal and dual objectives (and at least
//! its parent's; on a badly scaled program, whose entries of `A` within a row or a column span
//! more than 1e8, and for a relaxation point that fails the point check, the certified bound
//! of its dual point instead, as for a solve stopped at the cutoff), raised to the next
//! value an integer point can have when the objective's values lie on a grid
//! (`objective.rs`: integer columns, or a column an equality defines from integers, with
//! commensurable coefficients). The reported `bound` is the smallest of the open nodes'
//! bounds, the closed nodes' bounds and the incumbent; with the tree exhausted it is within
//! `allowed` of the incumbent, so [`Status::Optimal`] comes with a gap that meets one of the
//! tolerances.
//!
//! # Limits and failures
//! - Node limit ([`SolveOptions::node_limit`]; nodes are relaxations solved in the tree) and
//!   time limit: [`Status::NodeLimit`] / [`Status::TimeLimit`] with the incumbent (if any),
//!   the bound over the open nodes, and the gap. The deadline also stops a relaxation in
//!   progress.
//! - Root relaxation infeasible, or every node infeasible: [`Status::Infeasible`]. An integer
//!   whose bounds hold no integer makes the program infeasible without a solve.
//! - A relaxation that stops at reduced accuracy ("almost solved") counts as solved and sets
//!   [`SolveStats::reduced_accuracy`].
//! - A relaxation that fails (numerical error, insufficient progress, iteration limit), or
//!   reports infeasibility or unboundedness only at reduced accuracy, is retried with a fresh
//!   solver and other settings ([`RelaxationSession::retry`]); a reduced-accuracy infeasibility
//!   that the retry confirms counts as infeasible. A relaxation that still fails is never
//!   pruned as infeasible: the node is split further without a point (the first group with two
//!   free faces, else the first free integer halved), its children inheriting its bound; a
//!   failed node with every integer fixed stays unresolved, its inherited bound part of the
//!   final bound. With unresolved nodes the status is [`Status::Optimal`] only if the
//!   incumbent is within the gap of that bound anyway, [`Status::NumericalError`] otherwise
//!   (with the incumbent, bound and gap when there is an incumbent).
//! - An unbounded relaxation: integers are bounded, so the program is unbounded exactly when
//!   it is feasible; a second search with a zero objective decides between
//!   [`Status::Unbounded`] and [`Status::Infeasible`] (no point is returned, as for Clarabel).
//!
//! [`Solver`]: crate::Solver
//! [`ConeProgram::objective_value`]: riskcone_dsl::ConeProgram::objective_value
//! [`SolveOptions::initial_solution`]: crate::SolveOptions::initial_solution
//! [`SolveOptions::node_limit`]: crate::SolveOptions::node_limit
//! [`SolveStats::reduced_accuracy`]: crate::SolveStats::reduced_accuracy
//! [`Status::Optimal`]: crate::Status::Optimal
//! [`Status::Infeasible`]: crate::Status::Infeasible
//! [`Status::Unbounded`]: crate::Status::Unbounded
//! [`Status::TimeLimit`]: crate::Status::TimeLimit
//! [`Status::NodeLimit`]: crate::Status::NodeLimit
//! [`Status::NumericalError`]: crate::Status::NumericalError

mod branching;
mod clarabel_relaxation;
mod cuts;
mod dive;
mod evaluate;
mod gap;
mod heuristic;
mod log;
mod node;
mod objective;
pub(crate) mod prepare;
mod presolve;
pub(crate) mod propagate;
mod pseudocost;
mod relaxation;
mod rins;
mod search;
mod structure;

pub use branching::{BranchingRule, FACE_CHILDREN_MAX};
pub use clarabel_relaxation::{ClarabelRelaxation, ClarabelSession};
pub use gap::mip_gap;
pub use heuristic::POINT_FEAS_TOL;
pub use relaxation::{
    IntegerBoundRows, NodeRelaxation, RelaxStatus, Relaxation, RelaxationProblem, RelaxationSession,
};

use crate::error::SolverError;
use crate::solution::Solution;
use crate::solver::{Capabilities, SolveOptions, Solver};
use riskcone_dsl::ConeProgram;

/// Branch and bound over the continuous relaxation backend `S`.
///
/// ```
/// use riskcone_backends::bnb::{BranchAndBound, BranchingRule, ClarabelRelaxation};
/// let default = BranchAndBound::new();
/// let plain: BranchAndBound<ClarabelRelaxation> =
///     BranchAndBound::with_relaxation(ClarabelRelaxation::default())
///         .branching(BranchingRule::MostFractional);
/// assert_eq!(default.branching_rule(), BranchingRule::Auto);
/// assert_eq!(plain.branching_rule(), BranchingRule::MostFractional);
/// ```
#[derive(Clone, Copy, Debug, Default)]
pub struct BranchAndBound<S = ClarabelRelaxation> {
    relaxation: S,
    rule: BranchingRule,
}

impl BranchAndBound<ClarabelRelaxation> {
    /// Branch and bound with Clarabel relaxations and [`BranchingRule::Auto`].
    pub fn new() -> Self {
        BranchAndBound::with_relaxation(ClarabelRelaxation::default())
    }
}

impl<S: Relaxation> BranchAndBound<S> {
    /// Branch and bound over `relaxation`, with [`BranchingRule::Auto`].
    pub fn with_relaxation(relaxation: S) -> Self {
        BranchAndBound {
            relaxation,
            rule: BranchingRule::Auto,
        }
    }

    /// The same solver with another branching rule.
    pub fn branching(mut self, rule: BranchingRule) -> Self {
        self.rule = rule;
        self
    }

    /// The branching rule.
    pub fn branching_rule(&self) -> BranchingRule {
        self.rule
    }

    /// The relaxation backend.
    pub fn relaxation(&self) -> &S {
        &self.relaxation
    }
}

impl<S: Relaxation> Solver for BranchAndBound<S> {
    fn name(&self) -> &'static str {
        "BranchAndBound"
    }

    fn capabilities(&self) -> Capabilities {
        Capabilities {
            integers: true,
            second_order_cones: true,
            quadratic_objective: true,
            time_limit: true,
        }
    }

    fn solve(
        &self,
        program: &ConeProgram,
        options: &SolveOptions,
    ) -> Result<Solution, SolverError> {
        search::solve(&self.relaxation, self.rule, program, options)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Enumerate, SolveOptions, StartEffort, Status};
    use riskcone_dsl::{Model, Var};
    use std::sync::atomic::{AtomicU64, Ordering};
    use std::time::Instant;

    /// min (k - 2.4)^2 + (j + 0.7)^2  s.t.  2k + j <= 4, k in 0..=5, j in -3..=3 integers.
    /// By hand: the nearest integers k = 2, j = -1 satisfy 2k + j = 3 <= 4: value 0.16 + 0.09.
    fn two_integers() -> (ConeProgram, Var, Var) {
        let mut m = Model::new();
        let k = m.add_integer("k", 0.0, 5.0).unwrap();
        let j = m.add_integer("j", -3.0, 3.0).unwrap();
        m.add((2.0 * k + j).leq(4.0)).unwrap();
        m.minimize((k - 2.4).square() + (j + 0.7).square());
        (m.compile().unwrap(), k, j)
    }

    /// max sum v_i z_i s.t. sum w_i z_i <= cap over 12 binaries (a knapsack).
    fn knapsack() -> ConeProgram {
        let v = [
            10.0, 13.0, 7.0, 8.0, 11.0, 9.0, 12.0, 6.0, 5.0, 14.0, 4.0, 3.0,
        ];
        let w = [5.0, 7.0, 4.0, 4.5, 6.0, 5.0, 6.5, 3.5, 3.0, 8.0, 2.5, 2.0];
        let mut m = Model::new();
        let z = m.add_binary_vector("z", v.len()).unwrap();
        let weight: riskcone_dsl::AffExpr = z.iter().zip(w).map(|(&zi, wi)| wi * zi).sum();
        m.add(weight.leq(20.0)).unwrap();
        let value: riskcone_dsl::AffExpr = z.iter().zip(v).map(|(&zi, vi)| vi * zi).sum();
        m.maximize(value);
        m.compile().unwrap()
    }

    #[test]
    fn general_integers_reach_the_hand_computed_optimum() {
        let (p, k, j) = two_integers();
        let sol = BranchAndBound::new()
            .solve(&p, &SolveOptions::default())
            .unwrap();
        assert_eq!(sol.status, Status::Optimal);
        assert_eq!((sol.value(k), sol.value(j)), (2.0, -1.0));
        assert!((sol.objective.unwrap() - 0.25).abs() < 1e-7);
        assert!(sol.gap.unwrap() <= 1e-4);
        assert!(sol.bound.unwrap() <= sol.objective.unwrap() + 1e-12);
    }

    #[test]
    fn programs_without_bound_rows_get_their_own() {
        // The same program with the integers' bound rows forgotten (as a program from
        // elsewhere might be): rows are appended from the variable bounds, same optimum.
        let (mut p, k, j) = two_integers();
        for v in [k, j] {
            p.bound_rows[v.index()] = Default::default();
        }
        let sol = BranchAndBound::new()
            .solve(&p, &SolveOptions::default())
            .unwrap();
        assert_eq!(sol.status, Status::Optimal);
        assert_eq!((sol.value(k), sol.value(j)), (2.0, -1.0));
        assert!((sol.objective.unwrap() - 0.25).abs() < 1e-7);
    }

    #[test]
    fn knapsack_matches_enumeration_and_reports_stats() {
        let p = knapsack();
        let o = SolveOptions {
            rel_gap: 1e-9,
            ..SolveOptions::default()
        };
        let bnb = BranchAndBound::new().solve(&p, &o).unwrap();
        let all = Enumerate::default().solve(&p, &o).unwrap();
        assert_eq!((bnb.status, all.status), (Status::Optimal, Status::Optimal));
        assert!((bnb.objective.unwrap() - all.objective.unwrap()).abs() < 1e-6);
        // A maximisation: the bound lies above the objective.
        assert!(bnb.bound.unwrap() >= bnb.objective.unwrap() - 1e-9);
        assert!(bnb.stats.nodes >= 1 && bnb.stats.iterations > 0);
        assert_eq!(all.stats.nodes, 1 << 12);
    }

    #[test]
    fn threads_give_the_same_optimum_and_runs_repeat_exactly() {
        let p = knapsack();
        let one = BranchAndBound::new()
            .solve(&p, &SolveOptions::default())
            .unwrap();
        let o2 = SolveOptions {
            threads: 2,
            ..SolveOptions::default()
        };
        let two = BranchAndBound::new().solve(&p, &o2).unwrap();
        let again = BranchAndBound::new().solve(&p, &o2).unwrap();
        assert!((one.objective.unwrap() - two.objective.unwrap()).abs() < 1e-6);
        assert_eq!(two.x, again.x);
        assert_eq!(two.stats.nodes, again.stats.nodes);
    }

    #[test]
    fn integer_infeasible_with_feasible_relaxation_is_infeasible() {
        // 2k = 3 has the relaxed solution k = 1.5 and no integer one: bound propagation
        // proves it before any node (the row's activity is even).
        let mut m = Model::new();
        let k = m.add_integer("k", 0.0, 3.0).unwrap();
        let x = m.add_bounded("x", -1.0, 1.0).unwrap();
        m.add((2.0 * k).eq_to(3.0)).unwrap();
        m.minimize(x + k);
        let sol = BranchAndBound::new()
            .solve(&m.compile().unwrap(), &SolveOptions::default())
            .unwrap();
        assert_eq!(sol.status, Status::Infeasible);
        assert!(!sol.has_point() && sol.objective.is_none());
        assert_eq!(sol.stats.nodes, 0);
        // ||(k - 0.5, 0.4)|| <= 0.5 puts k in [0.2, 0.8]: propagation reads only the cone's
        // linear consequences (|k - 0.5| <= 0.5), so the tree proves it, k <= 0 and k >= 1
        // both infeasible, after the relaxation k = 0.5: as two more nodes with the most
        // fractional rule, and within the root node by strong branching (k has no
        // pseudo-costs yet), whose two child relaxations are certified infeasible.
        let mut m = Model::new();
        let k = m.add_integer("k", 0.0, 3.0).unwrap();
        let x = m.add_bounded("x", -1.0, 1.0).unwrap();
        m.add(riskcone_dsl::norm2(vec![k - 0.5, riskcone_dsl::AffExpr::from(0.4)]).leq(0.5))
            .unwrap();
        m.minimize(x + k);
        let p = m.compile().unwrap();
        let sol = BranchAndBound::new()
            .branching(BranchingRule::MostFractional)
            .solve(&p, &SolveOptions::default())
            .unwrap();
        assert_eq!(sol.status, Status::Infeasible);
        assert!(sol.stats.nodes >= 3);
        let sol = BranchAndBound::new()
            .solve(&p, &SolveOptions::default())
            .unwrap();
        assert_eq!(sol.status, Status::Infeasible);
        assert_eq!(sol.stats.nodes, 1);
    }

    #[test]
    fn unbounded_is_told_apart_from_infeasible() {
        let mut m = Model::new();
        let x = m.add_bounded("x", 0.0, f64::INFINITY).unwrap();
        let z = m.add_binary("z").unwrap();
        m.add((x + z).geq(0.5)).unwrap();
        m.minimize(-x);
        let sol = BranchAndBound::new()
            .solve(&m.compile().unwrap(), &SolveOptions::default())
            .unwrap();
        assert_eq!(sol.status, Status::Unbounded);

        let mut m = Model::new();
        let x = m.add_bounded("x", 0.0, f64::INFINITY).unwrap();
        let k = m.add_integer("k", 0.0, 3.0).unwrap();
        m.add((2.0 * k).eq_to(1.0)).unwrap();
        m.minimize(-x);
        let sol = BranchAndBound::new()
            .solve(&m.compile().unwrap(), &SolveOptions::default())
            .unwrap();
        assert_eq!(sol.status, Status::Infeasible);
    }

    #[test]
    fn node_limit_returns_the_incumbent_with_a_bound() {
        let p = knapsack();
        let o = SolveOptions {
            node_limit: Some(2),
            ..SolveOptions::default()
        };
        let sol = BranchAndBound::new().solve(&p, &o).unwrap();
        assert_eq!(sol.status, Status::NodeLimit);
        assert_eq!(sol.stats.nodes, 2);
        let bound = sol.bound.unwrap();
        if let Some(obj) = sol.objective {
            assert!(bound >= obj - 1e-9);
            assert!(p.max_violation(&sol.x) < 1e-6);
        }
    }

    #[test]
    fn initial_solution_becomes_the_incumbent() {
        let (p, k, j) = two_integers();
        let mut x0 = vec![0.0; p.n];
        x0[k.index()] = 2.0;
        x0[j.index()] = -1.0;
        let o = SolveOptions {
            initial_solution: Some(x0),
            node_limit: Some(1),
            ..SolveOptions::default()
        };
        let sol = BranchAndBound::new().solve(&p, &o).unwrap();
        assert!((sol.objective.unwrap() - 0.25).abs() < 1e-7);
        let bad = SolveOptions {
            initial_solution: Some(vec![0.0]),
            ..SolveOptions::default()
        };
        assert!(matches!(
            BranchAndBound::new().solve(&p, &bad),
            Err(SolverError::InvalidOptions(_))
        ));
    }

    #[test]
    fn start_effort_decides_whether_the_start_is_completed() {
        // min (x - 1.5)^2 + k, x in [-3, 3], k integer in [0, 3], x + k >= 1. The start
        // (x = 0, k = 1) is feasible with value 2.25 + 1 by hand; with k fixed at 1 the best x
        // is 1.5, value 1. No node is solved (node limit 0), so the incumbent is the start's.
        let mut m = Model::new();
        let x = m.add_bounded("x", -3.0, 3.0).unwrap();
        let k = m.add_integer("k", 0.0, 3.0).unwrap();
        m.add((x + k).geq(1.0)).unwrap();
        m.minimize((x - 1.5).square() + k);
        let p = m.compile().unwrap();
        let mut start = vec![0.0; p.n];
        start[k.index()] = 1.0;
        let run = |effort: StartEffort, start: &[f64]| {
            let o = SolveOptions {
                initial_solution: Some(start.to_vec()),
                start_effort: effort,
                node_limit: Some(0),
                ..SolveOptions::default()
            };
            BranchAndBound::new().solve(&p, &o).unwrap()
        };
        let fixed = run(StartEffort::SolveFixed, &start);
        assert!((fixed.objective.unwrap() - 1.0).abs() < 1e-6);
        let checked = run(StartEffort::CheckFeasibility, &start);
        assert!((checked.objective.unwrap() - 3.25).abs() < 1e-9);
        assert_eq!(checked.status, Status::NodeLimit);
        // Infeasible as given (x + k = 0 < 1): only completing it gives a point, x = 1.5 with
        // value 0.
        let mut bad = start.clone();
        bad[k.index()] = 0.0;
        assert!(!run(StartEffort::CheckFeasibility, &bad).has_point());
        let completed = run(StartEffort::SolveFixed, &bad);
        assert!(completed.objective.unwrap().abs() < 1e-6);
    }

    #[test]
    fn complete_only_completes_the_start_without_a_node() {
        // The program of `start_effort_decides_whether_the_start_is_completed`: with k fixed
        // at 1 the best x is 1.5, value 1 by hand; the full optimum is k = 0, x = 1.5, value 0.
        let mut m = Model::new();
        let x = m.add_bounded("x", -3.0, 3.0).unwrap();
        let k = m.add_integer("k", 0.0, 3.0).unwrap();
        m.add((x + k).geq(1.0)).unwrap();
        m.minimize((x - 1.5).square() + k);
        let p = m.compile().unwrap();
        let mut start = vec![0.0; p.n];
        start[k.index()] = 1.0;
        let o = SolveOptions {
            initial_solution: Some(start),
            start_effort: StartEffort::CompleteOnly,
            ..SolveOptions::default()
        };
        let sol = BranchAndBound::new().solve(&p, &o).unwrap();
        assert_eq!(sol.status, Status::NodeLimit);
        assert_eq!(sol.stats.nodes, 0);
        assert!((sol.objective.unwrap() - 1.0).abs() < 1e-6);
        assert!((sol.value(x) - 1.5).abs() < 1e-5 && (sol.value(k) - 1.0).abs() < 1e-9);
        // Without the start-only level the search goes on to the optimum.
        let full = BranchAndBound::new()
            .solve(
                &p,
                &SolveOptions {
                    start_effort: StartEffort::SolveFixed,
                    ..o
                },
            )
            .unwrap();
        assert_eq!(full.status, Status::Optimal);
        assert!(full.objective.unwrap().abs() < 1e-6);
    }

    #[test]
    fn verbose_run_prints_and_solves() {
        let o = SolveOptions {
            verbose: true,
            ..SolveOptions::default()
        };
        let sol = BranchAndBound::new().solve(&knapsack(), &o).unwrap();
        assert_eq!(sol.status, Status::Optimal);
    }

    /// Clarabel relaxations that fail (solve and retry) whenever integer 0 is fixed to 1, and
    /// count their calls; `retry_works` makes only the first attempt fail.
    struct Flaky {
        retry_works: bool,
        calls: AtomicU64,
    }

    struct FlakySession {
        inner: ClarabelSession,
        retry_works: bool,
    }

    impl Relaxation for Flaky {
        type Session = FlakySession;
        fn name(&self) -> &'static str {
            "flaky"
        }
        fn setup(
            &self,
            problem: &RelaxationProblem<'_>,
            options: &SolveOptions,
            deadline: Option<Instant>,
        ) -> Result<FlakySession, SolverError> {
            self.calls.fetch_add(1, Ordering::Relaxed);
            Ok(FlakySession {
                inner: ClarabelRelaxation::default().setup(problem, options, deadline)?,
                retry_works: self.retry_works,
            })
        }
    }

    impl RelaxationSession for FlakySession {
        fn solve(&mut self, lower: &[f64], upper: &[f64]) -> NodeRelaxation {
            if lower[0] == 1.0 {
                return NodeRelaxation::without_point(RelaxStatus::Failed, 1, false);
            }
            self.inner.solve(lower, upper)
        }
        fn retry(
            &mut self,
            lower: &[f64],
            upper: &[f64],
            attempt: usize,
        ) -> Option<NodeRelaxation> {
            if lower[0] == 1.0 && !self.retry_works {
                return (attempt < 3)
                    .then(|| NodeRelaxation::without_point(RelaxStatus::Failed, 1, false));
            }
            self.inner.retry(lower, upper, attempt)
        }
        fn x(&self) -> &[f64] {
            self.inner.x()
        }
        fn z(&self) -> &[f64] {
            self.inner.z()
        }
    }

    #[test]
    fn a_retry_that_succeeds_changes_nothing() {
        let p = knapsack();
        let flaky = Flaky {
            retry_works: true,
            calls: AtomicU64::new(0),
        };
        let sol = BranchAndBound::with_relaxation(flaky)
            .solve(&p, &SolveOptions::default())
            .unwrap();
        let reference = Enumerate::default()
            .solve(&p, &SolveOptions::default())
            .unwrap();
        assert_eq!(sol.status, Status::Optimal);
        assert!((sol.objective.unwrap() - reference.objective.unwrap()).abs() < 1e-6);
    }

    #[test]
    fn failed_relaxations_are_never_pruned_as_infeasible() {
        // The knapsack's optimum has z0 = 1 (checked against enumeration below), so with every
        // z0 = 1 relaxation failing the search cannot prove it: NumericalError, with the best
        // z0 = 0 point and a bound that still covers the true optimum.
        let p = knapsack();
        let reference = Enumerate::default()
            .solve(&p, &SolveOptions::default())
            .unwrap();
        assert_eq!(reference.x[0], 1.0);
        let mut without = p.clone();
        let row = without.bound_rows[0].upper.unwrap();
        without.b[row] = 0.0;
        let best_without = Enumerate::default()
            .solve(&without, &SolveOptions::default())
            .unwrap();
        assert!(best_without.objective.unwrap() < reference.objective.unwrap() - 1e-3);

        let flaky = Flaky {
            retry_works: false,
            calls: AtomicU64::new(0),
        };
        let sol = BranchAndBound::with_relaxation(flaky)
            .solve(&p, &SolveOptions::default())
            .unwrap();
        assert_eq!(sol.status, Status::NumericalError);
        assert!((sol.objective.unwrap() - best_without.objective.unwrap()).abs() < 1e-6);
        // Maximisation: the bound is an upper bound on the true optimum.
        assert!(sol.bound.unwrap() >= reference.objective.unwrap() - 1e-6);
    }
}

//! Incumbents from outside the tree: a point supplied by the user
//! ([`SolveOptions::initial_solution`](crate::SolveOptions::initial_solution), e.g. the previous
//! plan shifted by one step), and the schedule of the primal heuristics that run during the
//! search ([`Heuristics`]: dives and RINS). The rounding heuristic at nodes lives with node
//! evaluation ([`Branching::rounding`](super::branching::Branching::rounding) and
//! [`Worker::fix_solve`](super::evaluate::Worker::fix_solve)).

use super::branching::fractionality;
use super::dive::{Dive, DiveRule, Locks};
use super::evaluate::{Candidate, Context, Worker};
use super::node::{BoundChange, Node};
use super::relaxation::RelaxationSession;
use super::rins::{neighbourhood, rens_neighbourhood, rins};
use crate::certificate::FEASIBILITY_TOL;
use crate::error::SolverError;
use crate::solver::StartEffort;

/// The relative tolerance at which a supplied point is accepted as it is: the point check of
/// [`certificate`](crate::certificate) with
/// [`FEASIBILITY_TOL`](crate::certificate::FEASIBILITY_TOL) (a point whose absolute
/// [`ConeProgram::max_violation`] is below this value passes it).
///
/// [`ConeProgram::max_violation`]: riskcone_dsl::ConeProgram::max_violation
pub const POINT_FEAS_TOL: f64 = FEASIBILITY_TOL;

/// An incumbent from a supplied point `x0`, when its integers are integral (within
/// `int_tol`) and inside their bounds: the better of `x0` itself (rounded, if it passes the
/// point check) and the solve with the integers fixed at `x0`'s values (which finds the best
/// continuous part for that assignment); only the former with
/// [`StartEffort::CheckFeasibility`].
pub(crate) fn initial_incumbent<S: RelaxationSession>(
    worker: &mut Worker<S>,
    ctx: &Context<'_>,
    x0: &[f64],
) -> Result<Option<Candidate>, SolverError> {
    let program = ctx.program;
    if x0.len() != program.n {
        return Err(SolverError::InvalidOptions(format!(
            "initial_solution has {} entries, the program {} variables",
            x0.len(),
            program.n
        )));
    }
    if x0.iter().any(|v| !v.is_finite()) {
        return Err(SolverError::InvalidOptions(
            "initial_solution contains NaN or infinite values".into(),
        ));
    }
    let tol = ctx.options.int_tol;
    for (k, row) in ctx.prep.rows.iter().enumerate() {
        let v = x0[row.column];
        if fractionality(v) > tol || v < ctx.prep.lower[k] - tol || v > ctx.prep.upper[k] + tol {
            return Ok(None);
        }
        worker.fixed[k] = v.round();
    }
    let mut rounded = x0.to_vec();
    for (k, row) in ctx.prep.rows.iter().enumerate() {
        rounded[row.column] = worker.fixed[k];
    }
    let as_given = Candidate::checked(ctx.original, rounded, POINT_FEAS_TOL);
    if ctx.options.start_effort == StartEffort::CheckFeasibility {
        return Ok(as_given);
    }
    Ok(Candidate::better(as_given, worker.fix_solve(ctx)))
}

/// Node evaluations the heuristics may spend in all: this many, plus [`SHARE`] of the tree's
/// nodes (so that on a long search they cost about a fifth of it, and on a short one a few
/// dozen relaxations).
///
/// It was 1000, which let the heuristics spend twenty times the tree's work before the tree
/// had earned any: on the synthetic T = 30, J = 6 scenes (1,100-1,200 binaries, relaxations of
/// about 55 ms) the first dive, due at node 50, took 18.6 of the 20 s while the tree's 51
/// nodes took 1.4 s, and no scene was decided. At 20 all three are proven infeasible, in 9.2,
/// 8.3 and 6.5 s (221, 203 and 128 nodes), and CBLIB's instances do no more work (`clay0204m`
/// 869 to 729 relaxations, `stolpe07-8.1flowc` 1,943 to 1,803, `tls4` 14,618 to 14,302, the
/// others the same or fewer; the same optima).
const BASE_EVALUATIONS: u64 = 20;

/// The share of the tree's nodes that the heuristics may spend on top of
/// [`BASE_EVALUATIONS`].
const SHARE: f64 = 0.2;

/// While there is no incumbent, a dive every this many tree nodes, the first after this many
/// (not at the root: a search that finds its incumbent within a few dozen nodes, as the
/// planners' do, would only pay for the dives).
const DIVE_EVERY: u64 = 50;

/// With an incumbent, RINS at most every this many tree nodes (doubled after a call that
/// finds nothing).
const RINS_EVERY: u64 = 50;

/// Node limit of the RENS sub-search at the root.
const RENS_NODES: u64 = 500;

/// Node limit of one RINS sub-search.
const RINS_NODES: u64 = 100;

/// At most this many node evaluations per dive.
const DIVE_MAX: u64 = 300;

/// The primal heuristics run between batches of the search, on the main thread with the
/// first worker, at points fixed by the node count: a search gives the same result whatever
/// the timing of its threads.
///
/// - Every [`DIVE_EVERY`] nodes while there is no incumbent: dives ([`dive`](super::dive))
///   from the node of the batch's first evaluation, the rules in turn (the first time from
///   the root's point, all of them, then RENS around that point).
/// - With an incumbent, from [`RINS_EVERY`] nodes on: RINS ([`rins`](super::rins)) around the
///   incumbent and the relaxation point of the batch's first node, then a guided dive when
///   RINS had nothing to search.
///
/// All of it within a budget of [`BASE_EVALUATIONS`] node evaluations plus [`SHARE`] of the
/// tree's nodes.
pub(crate) struct Heuristics {
    locks: Locks,
    /// Node evaluations spent by the heuristics.
    spent: u64,
    /// Interior-point iterations spent by the heuristics.
    spent_iterations: u64,
    /// Tree nodes the first worker evaluated (one per batch) and their iterations: the
    /// average cost of a node, the unit of the heuristics' iteration budgets.
    own_nodes: u64,
    own_iterations: u64,
    next_dive: u64,
    /// The root's relaxation point: the first dives start there (a deep node of a search
    /// without an incumbent often lies in a subtree without one).
    root_point: Option<Vec<f64>>,
    rule: usize,
    next_rins: u64,
    rins_every: u64,
    /// The fixings of the last RINS call (the same neighbourhood is not searched twice in a
    /// row).
    last_rins: Vec<u32>,
    /// Dives and RINS calls made.
    pub calls: u64,
    /// Calls whose point became the incumbent.
    pub successes: u64,
}

/// The rules a dive without an incumbent takes, in turn.
const RULES: [DiveRule; 3] = [DiveRule::Up, DiveRule::Coefficient, DiveRule::Fractional];

impl Heuristics {
    /// The heuristics of a search of `ctx`'s program.
    pub fn new(ctx: &Context<'_>) -> Self {
        let columns: Vec<usize> = ctx.prep.rows.iter().map(|r| r.column).collect();
        Heuristics {
            locks: Locks::new(ctx.program, &columns, &ctx.prep.bound_row),
            spent: 0,
            spent_iterations: 0,
            own_nodes: 0,
            own_iterations: 0,
            next_dive: DIVE_EVERY,
            root_point: None,
            rule: 0,
            next_rins: RINS_EVERY,
            rins_every: RINS_EVERY,
            last_rins: Vec::new(),
            calls: 0,
            successes: 0,
        }
    }

    /// Evaluations still allowed after `nodes` tree nodes.
    fn allowance(&self, nodes: u64) -> u64 {
        (BASE_EVALUATIONS + (SHARE * nodes as f64) as u64).saturating_sub(self.spent)
    }

    /// Interior-point iterations of an average tree node (at least 1).
    fn node_cost(&self) -> u64 {
        (self.own_iterations / self.own_nodes.max(1)).max(1)
    }

    /// Iterations allowed for a heuristic of at most `evaluations` node evaluations: twice
    /// what as many tree nodes cost, within the overall budget (the same unit, in iterations).
    fn iteration_limit(&self, evaluations: u64, nodes: u64) -> u64 {
        let cost = self.node_cost();
        let total = cost.saturating_mul(BASE_EVALUATIONS + (SHARE * nodes as f64) as u64);
        let left = total.saturating_sub(self.spent_iterations);
        cost.saturating_mul(2 * evaluations).min(left)
    }

    /// Run what is due after a batch whose first node `node` the worker evaluated last, with
    /// `nodes` tree nodes done: a checked candidate better than `incumbent`, if one was found.
    pub fn after_batch<S: RelaxationSession>(
        &mut self,
        worker: &mut Worker<S>,
        ctx: &Context<'_>,
        node: &Node,
        nodes: u64,
        incumbent: Option<&Candidate>,
    ) -> Option<Candidate> {
        // The worker's iterations since the last call are the batch's first node's.
        self.own_nodes += 1;
        self.own_iterations = worker.iterations - self.spent_iterations;
        let allowance = self.allowance(nodes);
        if allowance == 0 || self.iteration_limit(1, nodes) == 0 {
            return None;
        }
        let point = worker.last_point()?.to_vec();
        if node.depth == 0 && self.root_point.is_none() {
            self.root_point = Some(point.clone());
        }
        let found = match incumbent {
            None if nodes >= self.next_dive => {
                self.next_dive = nodes + DIVE_EVERY;
                // The first time every rule once, and RENS; later one dive per call, in turn.
                let first = self.calls == 0;
                let rules = if first { RULES.len() } else { 1 };
                let root = Node::root();
                let (node, point) = match (&self.root_point, first) {
                    (Some(p), true) => (&root, p.clone()),
                    _ => (node, point.clone()),
                };
                let mut found = None;
                for _ in 0..rules {
                    if found.is_some() {
                        break;
                    }
                    let rule = RULES[self.rule % RULES.len()];
                    self.rule += 1;
                    found = self.dive(worker, ctx, node, &point, rule, None, nodes);
                }
                if found.is_none() && first {
                    if let Some(fixings) = rens_neighbourhood(ctx, &point) {
                        let limit = RENS_NODES.min(self.allowance(nodes));
                        let iterations = self.iteration_limit(limit, nodes);
                        self.calls += 1;
                        let before = worker.iterations;
                        let r = rins(worker, ctx, None, fixings, limit, iterations);
                        self.spent += r.evaluations;
                        self.spent_iterations += worker.iterations - before;
                        found = r.candidate;
                    }
                }
                found
            }
            Some(inc) if nodes >= self.next_rins => {
                self.next_rins = nodes + self.rins_every;
                let found = match neighbourhood(ctx, inc, &point) {
                    Some(fixings) if !self.same_as_last(&fixings) => {
                        let limit = RINS_NODES.min(allowance);
                        let iterations = self.iteration_limit(limit, nodes);
                        self.calls += 1;
                        let before = worker.iterations;
                        let r = rins(worker, ctx, Some(inc), fixings, limit, iterations);
                        self.spent += r.evaluations;
                        self.spent_iterations += worker.iterations - before;
                        self.last_rins = r.fixed;
                        r.candidate
                    }
                    _ => self.dive(
                        worker,
                        ctx,
                        node,
                        &point,
                        DiveRule::Guided,
                        Some(inc),
                        nodes,
                    ),
                };
                if found.is_none() {
                    self.rins_every = self.rins_every.saturating_mul(2);
                }
                found
            }
            _ => None,
        };
        let better = found.filter(|c| incumbent.map_or(true, |i| c.value < i.value));
        if better.is_some() {
            self.successes += 1;
        }
        better
    }

    fn same_as_last(&self, fixings: &[BoundChange]) -> bool {
        fixings.len() == self.last_rins.len()
            && fixings.iter().zip(&self.last_rins).all(|(c, &k)| c.k == k)
    }

    #[allow(clippy::too_many_arguments)]
    fn dive<S: RelaxationSession>(
        &mut self,
        worker: &mut Worker<S>,
        ctx: &Context<'_>,
        node: &Node,
        point: &[f64],
        rule: DiveRule,
        incumbent: Option<&Candidate>,
        nodes: u64,
    ) -> Option<Candidate> {
        let budget = self
            .allowance(nodes)
            .min(DIVE_MAX)
            .min(ctx.prep.rows.len() as u64 + 10);
        if budget == 0 {
            return None;
        }
        self.calls += 1;
        let before = worker.iterations;
        let r = Dive {
            rule,
            locks: &self.locks,
            incumbent,
            budget,
            max_iterations: self.iteration_limit(budget, nodes),
        }
        .run(worker, ctx, node, point);
        self.spent += r.evaluations;
        self.spent_iterations += worker.iterations - before;
        r.candidate
    }
}

#[cfg(test)]
mod tests {
    use super::super::dive::tests::{cover, with_worker};
    use super::*;
    use crate::{BranchAndBound, Enumerate, SolveOptions, Solver, Status};

    #[test]
    fn the_first_dives_give_an_incumbent_where_rounding_fails() {
        // The cover program's root point rounds to zero (see `dive`); the dives due after
        // DIVE_EVERY nodes find the optimum 2 (by hand, and by enumeration).
        let p = cover();
        let found = with_worker(&p, |worker, ctx| {
            let mut h = Heuristics::new(ctx);
            let root = Node::root();
            assert!(worker.evaluate(&root, ctx, true).candidate.is_none());
            // Not due before DIVE_EVERY nodes.
            assert!(h.after_batch(worker, ctx, &root, 1, None).is_none());
            assert_eq!(h.calls, 0);
            worker.evaluate(&root, ctx, false);
            h.after_batch(worker, ctx, &root, DIVE_EVERY, None)
        });
        let c = found.expect("a dive finds a point");
        assert!((c.value - 2.0).abs() < 1e-9);
        assert!(p.max_violation(&c.x) < 1e-9);
        let all = Enumerate::default()
            .solve(&p, &SolveOptions::default())
            .unwrap();
        assert!((all.objective.unwrap() - 2.0).abs() < 1e-9);
        // The full search agrees, and repeats exactly with two threads.
        let full = BranchAndBound::new()
            .solve(&p, &SolveOptions::default())
            .unwrap();
        assert_eq!(full.status, Status::Optimal);
        assert!((full.objective.unwrap() - 2.0).abs() < 1e-9);
        let two = SolveOptions {
            threads: 2,
            ..SolveOptions::default()
        };
        let a = BranchAndBound::new().solve(&p, &two).unwrap();
        let b = BranchAndBound::new().solve(&p, &two).unwrap();
        assert_eq!((a.x, a.stats.nodes), (b.x, b.stats.nodes));
    }
}

//! Solving one node: bound propagation, its relaxation (checked, retried when a check fails),
//! the integrality check, the rounded point verified by a solve with every integer fixed, and
//! the node's children.
//!
//! Every claim of the relaxation is checked ([`certificate`](crate::certificate)) before it
//! is used:
//! - a point of a solve at full accuracy bounds its node by the smaller of the primal and
//!   dual objectives (the solver's gap accounted for), when the point passes the point check
//!   and the program is not badly scaled ([`Prepared::badly_scaled`]); otherwise, and for a
//!   point of a solve stopped early, by the certified bound of its dual point over the node's
//!   box, or not at all (the node is then branched on with its parent's bound); a constant
//!   objective bounds every node by itself;
//! - an unboundedness claim's ray is checked in the user's units, then in the units of the
//!   column scaling ([`scaling`](crate::scaling)) under which Clarabel solved;
//! - an infeasibility claim closes a node only when its certificate passes
//!   [`certifies_infeasible`](crate::certificate::certifies_infeasible) (or when propagation
//!   finds the node infeasible first);
//! - an unboundedness claim is used only with a ray that passes
//!   [`improving_ray`](crate::certificate::improving_ray) (in one of those units);
//! - a candidate incumbent is offered only when it passes the point check on the program as the
//!   user gave it (integers exactly integral); one that fails is solved again at tighter
//!   tolerances (polished), and dropped if that fails too.
//!
//! A result that fails its check is solved again with the session's fallback settings. The
//! evaluation depends only on the node and the incumbent as it stood when the node's batch
//! was taken ([`Context::incumbent`]), so a batch of nodes can be evaluated in parallel and
//! the results applied in a fixed order.

use super::branching::{fractionality, variable_children, Branching, Target};
use super::gap;
use super::node::{KnownRelaxation, Node, Origin};
use super::prepare::Prepared;
use super::pseudocost::{product_score, Observation, PseudoCosts, Side};
use super::relaxation::{NodeRelaxation, RelaxStatus, RelaxationSession};
use crate::certificate::{
    certifies_infeasible, dual_bound, point_violation, repair_ray, VariableBox, FEASIBILITY_TOL,
};
use crate::scaling::repair_ray_in_units;
use crate::solver::SolveOptions;
use riskcone_dsl::ConeProgram;

/// What every evaluation reads.
#[derive(Clone, Copy)]
pub(crate) struct Context<'a> {
    /// The program as the user gave it: candidates are checked on it.
    pub original: &'a ConeProgram,
    /// The prepared program (with a bound row for every integer and its Big-M rows
    /// tightened): relaxations, bounds and certificates are computed on it.
    pub program: &'a ConeProgram,
    /// Integer rows, root bounds and box.
    pub prep: &'a Prepared<'a>,
    /// The branching rule.
    pub branching: &'a Branching,
    /// The pseudo-costs as they were when the batch being evaluated was taken.
    pub pseudocosts: &'a PseudoCosts,
    /// The solve's options.
    pub options: &'a SolveOptions,
    /// The incumbent's value (stored sense) when the tree's batch being evaluated was taken
    /// (`None` for the heuristics' evaluations): a node whose bound is proven to prune
    /// against it is closed at once, and its solve may stop at the cutoff
    /// ([`CUTOFF_MARGIN`]).
    pub incumbent: Option<f64>,
}

/// How far past the incumbent (relative to `max(1, |incumbent|)`) a node solve's dual
/// objective must be before the solve stops there
/// ([`RelaxationSession::set_cutoff`](super::relaxation::RelaxationSession::set_cutoff)):
/// the room the dual point's certified bound has to fall short of the dual objective and
/// still prune. A stop whose certified bound does not prune is solved again in full.
pub const CUTOFF_MARGIN: f64 = 1e-3;

/// True when a node of bound `bound` prunes against the batch's incumbent.
fn prunes(ctx: &Context<'_>, bound: f64) -> bool {
    ctx.incumbent
        .is_some_and(|inc| gap::prunable(bound, inc, ctx.program.objective_constant, ctx.options))
}

/// An integer-feasible point and its objective (minimisation sense).
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Candidate {
    /// `objective_sign *` the user's objective at `x`.
    pub value: f64,
    /// The point, integers exactly integral.
    pub x: Vec<f64>,
}

impl Candidate {
    /// A candidate at `x` (integers already exactly integral) when it passes the point check
    /// on the user's program within `tol` ([`FEASIBILITY_TOL`] for solver points).
    pub fn checked(original: &ConeProgram, x: Vec<f64>, tol: f64) -> Option<Self> {
        let value = original.objective_sign * original.objective_value(&x);
        (value.is_finite() && point_violation(original, &x).relative <= tol)
            .then_some(Candidate { value, x })
    }

    /// The better (smaller) of two optional candidates; the first on ties.
    pub fn better(a: Option<Candidate>, b: Option<Candidate>) -> Option<Candidate> {
        match (a, b) {
            (Some(a), Some(b)) => Some(if b.value < a.value { b } else { a }),
            (a, b) => a.or(b),
        }
    }
}

/// How a node's evaluation ended.
#[derive(Debug)]
pub(crate) enum Outcome {
    /// Certified: the node holds no point.
    Infeasible,
    /// The root relaxation is unbounded along this checked ray.
    Unbounded(Vec<f64>),
    /// The deadline passed during the solve; the node is still open.
    TimedOut,
    /// Nothing usable came back, even after the retries. The node is not pruned: `children`
    /// split it further (empty when it cannot be split: the node stays unresolved).
    Failed {
        /// Children that inherit the node's bound.
        children: Vec<Node>,
    },
    /// Solved with relaxation bound `bound` (`-inf` when no bound could be proven);
    /// `children` is empty when the node is settled.
    Solved {
        /// The relaxation's proven lower bound (minimisation sense).
        bound: f64,
        /// The children to queue (least preferred first).
        children: Vec<Node>,
    },
}

/// The result of evaluating one node.
#[derive(Debug)]
pub(crate) struct Evaluation {
    /// How it ended.
    pub outcome: Outcome,
    /// An integer-feasible point found at the node, if any (checked).
    pub candidate: Option<Candidate>,
    /// Pseudo-cost observations made by strong branching at the node.
    pub observations: Vec<Observation>,
    /// The bound is the certified bound of a solve stopped at the cutoff: below the
    /// relaxation's value, it closes the node but measures no gain of the branching that
    /// made it (no pseudo-cost observation).
    pub stopped_at_cutoff: bool,
}

impl Evaluation {
    fn new(outcome: Outcome, candidate: Option<Candidate>) -> Self {
        Evaluation {
            outcome,
            candidate,
            observations: Vec::new(),
            stopped_at_cutoff: false,
        }
    }
}

/// Strong branching tries at most this many candidates at a node (SCIP's `maxsbcands`-like
/// cap; every candidate costs two relaxation solves, Clarabel has no warm start).
const STRONG_CANDIDATES: usize = 8;

/// Strong branching stops after this many candidates in a row that did not beat the best
/// score (SCIP's `lookahead` is 9, with cheaper warm-started solves).
const STRONG_LOOKAHEAD: usize = 4;

/// What a strong-branching child's relaxation gave.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Probe {
    /// Certified infeasible: the other child is the whole node.
    Infeasible,
    /// A proven bound of the child (`-inf`: none).
    Bound(f64),
    /// The deadline passed.
    TimeLimit,
}

/// A relaxation result after its checks.
#[derive(Debug, PartialEq)]
enum Relaxed {
    /// A point (in the worker's `relaxed_x`) with its proven bound (`-inf`: none), and whether
    /// the solve reached full accuracy.
    Point {
        bound: f64,
        exact: bool,
    },
    /// A certified infeasibility.
    Infeasible,
    /// A checked improving ray.
    Ray(Vec<f64>),
    TimeLimit,
    /// Nothing usable (a failure, or a claim whose certificate failed its check).
    Failed,
}

impl Relaxed {
    /// True when another attempt could do better: a failure, or a point short of full
    /// accuracy (another attempt may reach it, and its bound is the certified one only).
    fn unsettled(&self) -> bool {
        match self {
            Relaxed::Point { exact, .. } => !exact,
            Relaxed::Failed => true,
            Relaxed::Infeasible | Relaxed::Ray(_) | Relaxed::TimeLimit => false,
        }
    }
}

/// True when `candidate` is within the allowed gap of a node's relaxation `bound`: nothing in
/// the node can beat it by more than the gap, so the node needs no children.
fn settles(candidate: &Candidate, bound: f64, ctx: &Context<'_>) -> bool {
    let options = ctx.options;
    candidate.value
        <= gap::proven(bound, ctx.program.objective_constant, options)
            + gap::allowed_gap(candidate.value, options)
}

/// The point check's tolerance for points that no full-accuracy solve vouches for (repaired
/// points, reduced-accuracy solves): the relaxation's own accuracy, `10 * feas_tol`, at most
/// [`FEASIBILITY_TOL`].
fn inexact_tol(ctx: &Context<'_>) -> f64 {
    (10.0 * ctx.options.feas_tol).min(FEASIBILITY_TOL)
}

/// One relaxation session with its scratch vectors (one per thread).
pub(crate) struct Worker<S> {
    session: S,
    lower: Vec<f64>,
    upper: Vec<f64>,
    /// The box of every column at the node (root box, node bounds, propagation).
    col_lower: Vec<f64>,
    col_upper: Vec<f64>,
    /// Columns whose box differs from the root's at this node, and their flags.
    touched: Vec<usize>,
    seen: Vec<bool>,
    woken: Vec<usize>,
    xint: Vec<f64>,
    /// The point of the relaxation being evaluated (copied from the session).
    relaxed_x: Vec<f64>,
    /// Scratch: the dual point with the bound rows' entries zeroed.
    z: Vec<f64>,
    /// Preference among a group's faces for the children's order (see `Branching::classify`).
    order: Vec<f64>,
    /// The repair of each group at the last point ([`Branching::classify`]).
    repairs: Vec<Option<u32>>,
    /// Values at which [`fix_solve`](Self::fix_solve) fixes the integers.
    pub fixed: Vec<f64>,
    /// Scratch for a repaired point.
    point: Vec<f64>,
    /// The node's relaxed point, kept while strong branching solves its children.
    node_x: Vec<f64>,
    /// Whether `relaxed_x` is the point of a solve that ended `Solved`, at full accuracy. A
    /// settled bound (`Relaxed::Point::exact`) does not vouch for its point: a
    /// reduced-accuracy point just outside a cone has an objective below its certified bound,
    /// which passes that test trivially.
    relaxed_vouched: bool,
    /// `relaxed_vouched` of the node's point, kept with `node_x`.
    node_vouched: bool,
    /// Interior-point iterations spent by this worker.
    pub iterations: u64,
    /// Relaxation solves (retries included) of this worker.
    pub relaxations: u64,
    /// Node solves stopped at the cutoff whose certified bound pruned the node, and those
    /// whose bound did not (each then solved again in full): see [`Self::stops_pay`].
    cutoff_hits: u64,
    cutoff_misses: u64,
    /// The last [`relax`](Self::relax) ended with a solve stopped at the cutoff.
    stopped_at_cutoff: bool,
    /// Some solve of this worker stopped at reduced accuracy.
    pub reduced_accuracy: bool,
    /// Relaxations that gave nothing usable even after the retries.
    pub failures: u64,
    /// Candidates that failed the point check even after polishing.
    pub rejected: u64,
    /// The last [`evaluate`](Self::evaluate) solved its node's relaxation: `relaxed_x` is
    /// that node's point (the heuristics read it).
    solved_point: bool,
}

impl<S: RelaxationSession> Worker<S> {
    /// A worker around a session set up at the root bounds of `prep`, for `groups` groups.
    pub fn new(session: S, prep: &Prepared<'_>, groups: usize) -> Self {
        let count = prep.rows.len();
        let n = prep.program.n;
        Worker {
            session,
            lower: prep.lower.clone(),
            upper: prep.upper.clone(),
            col_lower: prep.col_lower.clone(),
            col_upper: prep.col_upper.clone(),
            touched: Vec::new(),
            seen: vec![false; n],
            woken: Vec::new(),
            xint: vec![0.0; count],
            relaxed_x: vec![0.0; n],
            z: vec![0.0; prep.program.m()],
            order: vec![0.0; count],
            repairs: vec![None; groups],
            fixed: vec![0.0; count],
            point: vec![0.0; n],
            node_x: vec![0.0; n],
            relaxed_vouched: false,
            node_vouched: false,
            iterations: 0,
            relaxations: 0,
            cutoff_hits: 0,
            cutoff_misses: 0,
            stopped_at_cutoff: false,
            reduced_accuracy: false,
            failures: 0,
            rejected: 0,
            solved_point: false,
        }
    }

    /// Whether node solves still stop at the cutoff: while the stops that failed to prune
    /// number at most half of those that pruned, plus one (once off, it stays off for the
    /// rest of the solve: no stops, no new hits). A miss costs a whole solve again and a hit
    /// saves part of one, and where the dual point's certified bound is weak (columns without
    /// finite bounds, whose reduced costs an early iterate leaves nonzero) every stop misses:
    /// CBLIB's `clay0204m`, whose first stops miss, took 1,320 relaxations with every node
    /// stopping against 869 with this rule.
    fn stops_pay(&self) -> bool {
        2 * self.cutoff_misses <= self.cutoff_hits + 2
    }

    /// The relaxation point of the node of the last [`evaluate`](Self::evaluate), when that
    /// evaluation solved it (`None` after an infeasible, failed or timed-out node).
    pub fn last_point(&self) -> Option<&[f64]> {
        self.solved_point.then_some(self.relaxed_x.as_slice())
    }

    /// The session's dual point with the integers' bound rows zeroed: their content is the
    /// box (the rows' `b` in the program is stale).
    fn masked_dual(&mut self, ctx: &Context<'_>) {
        self.z.copy_from_slice(self.session.z());
        for (z, &skip) in self.z.iter_mut().zip(&ctx.prep.bound_row) {
            if skip {
                *z = 0.0;
            }
        }
    }

    /// Check a relaxation result at the node's box (integers at `self.fixed` when `fixed`).
    fn judge(&mut self, ctx: &Context<'_>, r: &NodeRelaxation, fixed: bool) -> Relaxed {
        let with_box = |w: &mut Self, f: &mut dyn FnMut(&mut Self, &VariableBox<'_>) -> Relaxed| {
            let (mut lo, mut up) = (
                std::mem::take(&mut w.col_lower),
                std::mem::take(&mut w.col_upper),
            );
            let saved: Vec<(usize, f64, f64)> = if fixed {
                ctx.prep
                    .rows
                    .iter()
                    .enumerate()
                    .map(|(k, row)| {
                        let j = row.column;
                        let old = (j, lo[j], up[j]);
                        lo[j] = w.fixed[k];
                        up[j] = w.fixed[k];
                        old
                    })
                    .collect()
            } else {
                Vec::new()
            };
            let out = f(
                w,
                &VariableBox {
                    lower: &lo,
                    upper: &up,
                },
            );
            for (j, l, u) in saved {
                lo[j] = l;
                up[j] = u;
            }
            w.col_lower = lo;
            w.col_upper = up;
            out
        };
        match r.status {
            // A full-accuracy claim is taken at its word only on a program in ordinary units,
            // and only for a point that passes the point check. Clarabel's tolerances are
            // relative to the norms of its data: beside a coefficient of 1e15 a `Solved`
            // point can miss other rows by 1e-4 (relative), or be feasible at an objective
            // 0.05 above the relaxation's optimum (found by tests/solver_fuzz.rs). Otherwise
            // the point is bounded like one of a solve stopped early: by the certified bound
            // of its dual point, and settled when that is within the solver's accuracy of
            // its objective.
            RelaxStatus::Solved
                if !ctx.prep.badly_scaled
                    && point_violation(ctx.original, self.session.x()).relative
                        <= FEASIBILITY_TOL =>
            {
                self.relaxed_x.copy_from_slice(self.session.x());
                Relaxed::Point {
                    bound: r.bound,
                    exact: true,
                }
            }
            // A constant objective bounds every node by itself, whatever the dual point.
            RelaxStatus::Solved | RelaxStatus::Inexact | RelaxStatus::AboveCutoff
                if ctx.prep.constant_objective =>
            {
                self.relaxed_x.copy_from_slice(self.session.x());
                Relaxed::Point {
                    bound: ctx.program.objective_constant,
                    exact: true,
                }
            }
            RelaxStatus::Solved | RelaxStatus::Inexact | RelaxStatus::AboveCutoff => {
                self.relaxed_x.copy_from_slice(self.session.x());
                self.masked_dual(ctx);
                let bound = with_box(self, &mut |w, b| Relaxed::Point {
                    bound: dual_bound(ctx.program, &w.relaxed_x, &w.z, b),
                    exact: false,
                });
                match bound {
                    Relaxed::Point { bound, .. } => {
                        let tol = gap::relaxation_tol(
                            r.objective,
                            ctx.program.objective_constant,
                            ctx.options,
                        );
                        Relaxed::Point {
                            bound,
                            exact: r.objective - bound <= tol,
                        }
                    }
                    other => other,
                }
            }
            RelaxStatus::Infeasible => {
                self.masked_dual(ctx);
                with_box(self, &mut |w, b| {
                    if certifies_infeasible(ctx.program, &w.z, b) {
                        Relaxed::Infeasible
                    } else {
                        Relaxed::Failed
                    }
                })
            }
            RelaxStatus::Unbounded => {
                let d = self.session.x().to_vec();
                let integers = &ctx.original.integers;
                with_box(self, &mut |_, b| {
                    // In the user's units first; then in the units the relaxation was solved
                    // in, where a column in tiny units does not swamp the integer entries.
                    let ray =
                        repair_ray(ctx.original, &d, integers, b, ctx.options).or_else(|| {
                            let s = ctx.prep.scales.as_deref()?;
                            repair_ray_in_units(ctx.original, &d, integers, b, ctx.options, s)
                        });
                    match ray {
                        Some(ray) => Relaxed::Ray(ray),
                        None => Relaxed::Failed,
                    }
                })
            }
            RelaxStatus::TimeLimit => Relaxed::TimeLimit,
            RelaxStatus::Failed => Relaxed::Failed,
        }
    }

    /// Solve the relaxation at bounds `lower`/`upper` (when `fixed` is false) or with every
    /// integer at `self.fixed`, checked, and retried while the result is unsettled. For a fixed
    /// solve, `accept` says whether a point is good enough to stop (its candidate passes); it
    /// is told whether the attempt's solve ended `Solved` (the point is vouched for). The
    /// adopted point's flag is left in `relaxed_vouched`.
    fn relax(
        &mut self,
        ctx: &Context<'_>,
        fixed: bool,
        accept: &mut dyn FnMut(&mut Self, bool) -> bool,
    ) -> Relaxed {
        let solve = |w: &mut Self, attempt: Option<usize>| -> Option<NodeRelaxation> {
            let (lo, up) = if fixed {
                (&w.fixed, &w.fixed)
            } else {
                (&w.lower, &w.upper)
            };
            match attempt {
                None => Some(w.session.solve(lo, up)),
                Some(a) => w.session.retry(lo, up, a),
            }
        };
        let mut best = Relaxed::Failed;
        let mut best_x: Option<(Vec<f64>, bool)> = None;
        let mut attempt = None;
        let mut missed = false;
        self.stopped_at_cutoff = false;
        while let Some(r) = solve(self, attempt) {
            self.iterations += r.iterations;
            self.relaxations += 1;
            self.reduced_accuracy |= r.reduced_accuracy;
            let verdict = self.judge(ctx, &r, fixed);
            if r.status == RelaxStatus::AboveCutoff && !missed {
                // Only whether the certified bound prunes the node counts; if it does not,
                // the node is solved again in full (the cutoff off). A backend that stops
                // at the cutoff again has its result judged as any inexact one.
                if let Relaxed::Point { bound, .. } = verdict {
                    if prunes(ctx, bound) {
                        self.cutoff_hits += 1;
                        self.stopped_at_cutoff = true;
                        best = verdict;
                        best_x = Some((self.relaxed_x.clone(), false));
                        break;
                    }
                }
                self.cutoff_misses += 1;
                missed = true;
                self.session.set_cutoff(f64::INFINITY);
                continue;
            }
            let is_point = matches!(verdict, Relaxed::Point { .. });
            let vouched = r.status == RelaxStatus::Solved;
            let good = is_point && accept(self, vouched);
            let adopt = match (&best, &verdict) {
                (Relaxed::Failed, _) => true,
                (Relaxed::Point { .. }, Relaxed::Point { exact: true, .. }) => good,
                (
                    Relaxed::Point {
                        bound: old,
                        exact: false,
                    },
                    Relaxed::Point { bound: new, .. },
                ) => good && new > old,
                (Relaxed::Point { .. }, v) => !v.unsettled(),
                _ => false,
            };
            if adopt {
                best = verdict;
                best_x = is_point.then(|| (self.relaxed_x.clone(), vouched));
            }
            let settled = !best.unsettled() && (!fixed || !is_point || good);
            if settled || matches!(best, Relaxed::TimeLimit) {
                break;
            }
            attempt = Some(attempt.map_or(0, |a| a + 1));
        }
        if best == Relaxed::Failed {
            self.failures += 1;
        }
        if let Some((x, vouched)) = best_x {
            self.relaxed_x = x;
            self.relaxed_vouched = vouched;
        }
        best
    }

    /// The candidate at the relaxed point with integer `k` at `self.fixed[k]`, checked within
    /// `tol`.
    fn fixed_candidate(&mut self, ctx: &Context<'_>, tol: f64) -> Option<Candidate> {
        self.point.copy_from_slice(&self.relaxed_x);
        for (k, row) in ctx.prep.rows.iter().enumerate() {
            self.point[row.column] = self.fixed[k];
        }
        Candidate::checked(ctx.original, self.point.clone(), tol)
    }

    /// Solve with every integer fixed at `self.fixed`: the candidate, when feasible and its
    /// point passes the check (polished by the retries when it does not at first).
    ///
    /// A point of a reduced-accuracy solve may lie just outside a cone, by less than the
    /// point check forgives, at an objective better than any feasible point's: taking the
    /// best of the attempts by objective would prefer it to the polished point of a later
    /// attempt (a cross-check against SCIP and CPLEX found `optimal` 3e-5 beyond their
    /// optimum that way). So such a point is checked at the relaxation's own accuracy
    /// ([`inexact_tol`]), and a full-accuracy attempt's candidate replaces it.
    pub fn fix_solve(&mut self, ctx: &Context<'_>) -> Option<Candidate> {
        let mut found: Option<(Candidate, bool)> = None;
        let strict = inexact_tol(ctx);
        let r = self.relax(ctx, true, &mut |w, vouched| {
            let c = w.fixed_candidate(ctx, if vouched { FEASIBILITY_TOL } else { strict });
            let ok = c.is_some();
            // Every attempt's point that passes is a candidate: keep the best, not the last
            // (a later attempt runs only because the earlier bound was not proven), a
            // full-accuracy one before any other.
            if let Some(c) = c {
                found = match found.take() {
                    None => Some((c, vouched)),
                    Some((old, old_vouched)) if old_vouched == vouched => {
                        Candidate::better(Some(old), Some(c)).map(|b| (b, vouched))
                    }
                    Some((old, true)) => Some((old, true)),
                    Some((_, false)) => Some((c, true)),
                };
            }
            ok
        });
        let found = found.map(|(c, _)| c);
        if found.is_none() && matches!(r, Relaxed::Point { .. }) {
            self.rejected += 1;
        }
        found
    }

    /// Evaluate `node`; with `round`, also try the rounding heuristic at a fractional point.
    pub fn evaluate(&mut self, node: &Node, ctx: &Context<'_>, round: bool) -> Evaluation {
        node.apply(&mut self.lower, &mut self.upper);
        self.solved_point = false;
        let evaluation = match self.propagate(node, ctx) {
            Ok(()) => self.evaluate_applied(node, ctx, round),
            Err(()) => Evaluation::new(Outcome::Infeasible, None),
        };
        self.restore(node, ctx);
        evaluation
    }

    /// Bound propagation from the node's changes; `Err` when it proves the node infeasible.
    fn propagate(&mut self, node: &Node, ctx: &Context<'_>) -> Result<(), ()> {
        if node.changes.is_empty() {
            return Ok(());
        }
        self.woken.clear();
        for c in &node.changes {
            let k = c.k as usize;
            let j = ctx.prep.rows[k].column;
            self.col_lower[j] = self.lower[k];
            self.col_upper[j] = self.upper[k];
            if !self.seen[j] {
                self.seen[j] = true;
                self.touched.push(j);
            }
            self.woken.push(j);
        }
        let result = ctx.prep.propagator.propagate(
            &mut self.col_lower,
            &mut self.col_upper,
            Some(&self.woken),
            false,
            &mut self.touched,
            &mut self.seen,
        );
        if result.is_err() {
            return Err(());
        }
        for &j in &self.touched {
            if let Some(k) = ctx.prep.integer_of[j] {
                self.lower[k] = self.col_lower[j];
                self.upper[k] = self.col_upper[j];
            }
        }
        Ok(())
    }

    /// Put the root's bounds and box back.
    fn restore(&mut self, node: &Node, ctx: &Context<'_>) {
        node.restore(
            &mut self.lower,
            &mut self.upper,
            &ctx.prep.lower,
            &ctx.prep.upper,
        );
        for &j in &self.touched {
            self.col_lower[j] = ctx.prep.col_lower[j];
            self.col_upper[j] = ctx.prep.col_upper[j];
            self.seen[j] = false;
            if let Some(k) = ctx.prep.integer_of[j] {
                self.lower[k] = ctx.prep.lower[k];
                self.upper[k] = ctx.prep.upper[k];
            }
        }
        self.touched.clear();
    }

    fn evaluate_applied(&mut self, node: &Node, ctx: &Context<'_>, round: bool) -> Evaluation {
        let relaxed = match node
            .known
            .as_deref()
            .filter(|known| self.fits(ctx, &known.x))
        {
            // Strong branching at the parent solved this relaxation (see `KnownRelaxation`):
            // the same result, evaluated as if solved now.
            Some(known) => {
                self.relaxed_x.copy_from_slice(&known.x);
                self.relaxed_vouched = known.vouched;
                Relaxed::Point {
                    bound: known.bound,
                    exact: known.exact,
                }
            }
            None => {
                if let Some(inc) = ctx.incumbent.filter(|_| self.stops_pay()) {
                    self.session
                        .set_cutoff(inc + CUTOFF_MARGIN * inc.abs().max(1.0));
                }
                let relaxed = self.relax(ctx, false, &mut |_, _| true);
                self.session.set_cutoff(f64::INFINITY);
                relaxed
            }
        };
        let outcome = match relaxed {
            // Past the incumbent: closed without branching or heuristics (no point of the
            // node's region is better than the incumbent by more than the gap).
            Relaxed::Point { bound, .. } if prunes(ctx, bound) => {
                let mut ev = Evaluation::new(
                    Outcome::Solved {
                        bound,
                        children: Vec::new(),
                    },
                    None,
                );
                ev.stopped_at_cutoff = self.stopped_at_cutoff;
                return ev;
            }
            Relaxed::Infeasible => Outcome::Infeasible,
            Relaxed::Ray(d) if node.depth == 0 => Outcome::Unbounded(d),
            Relaxed::TimeLimit => Outcome::TimedOut,
            // Below a bounded root every relaxation is bounded: a ray there is a numerical
            // failure like any other.
            Relaxed::Ray(_) | Relaxed::Failed => Outcome::Failed {
                children: ctx.branching.branch_blind(node, &self.lower, &self.upper),
            },
            Relaxed::Point { bound, .. } => {
                let vouched = self.relaxed_vouched;
                let evaluation = self.after_solve(node, ctx, bound, vouched, round);
                // `after_solve` puts the node's point back after its fixed solves.
                self.solved_point = true;
                return evaluation;
            }
        };
        Evaluation::new(outcome, None)
    }

    /// True when the integers of `x` lie in the node's bounds (within `int_tol`). A known
    /// relaxation's bound holds for the node's region in any case (see `KnownRelaxation`);
    /// its point must also lie in the node's bounds, which the node's propagation may have
    /// tightened beyond those strong branching solved at, to be branched on (it is then
    /// optimal at the node's bounds too, as those lie inside the ones solved at).
    fn fits(&self, ctx: &Context<'_>, x: &[f64]) -> bool {
        let tol = ctx.options.int_tol;
        x.len() == self.relaxed_x.len()
            && ctx.prep.rows.iter().enumerate().all(|(k, row)| {
                let v = x[row.column];
                v >= self.lower[k] - tol && v <= self.upper[k] + tol
            })
    }

    /// The repaired point (integers at `self.fixed`, continuous part as relaxed) as a
    /// candidate when it passes the point check at the relaxation's own accuracy
    /// (`10 * feas_tol`, stricter than for solver points: nothing was solved).
    fn repaired_point(&mut self, ctx: &Context<'_>) -> Option<Candidate> {
        self.point.copy_from_slice(&self.relaxed_x);
        for (k, row) in ctx.prep.rows.iter().enumerate() {
            self.point[row.column] = self.fixed[k];
        }
        ctx.branching
            .move_hull_copies(&self.repairs, &mut self.point);
        Candidate::checked(ctx.original, self.point.clone(), inexact_tol(ctx))
    }

    fn after_solve(
        &mut self,
        node: &Node,
        ctx: &Context<'_>,
        bound: f64,
        vouched: bool,
        round: bool,
    ) -> Evaluation {
        for (k, row) in ctx.prep.rows.iter().enumerate() {
            self.xint[k] = self.relaxed_x[row.column];
        }
        let tol = ctx.options.int_tol;
        let free = |k: usize| self.lower[k] < self.upper[k];
        let fractional = (0..self.xint.len()).any(|k| free(k) && fractionality(self.xint[k]) > tol);
        let no_children = |children: Vec<super::node::Node>, settled: bool| {
            if settled || !children.is_empty() {
                Outcome::Solved { bound, children }
            } else {
                // It needs splitting and cannot be split (values beyond 2^53).
                Outcome::Failed { children }
            }
        };
        if fractional {
            self.order.copy_from_slice(&self.xint);
            let repairable = ctx.branching.classify(
                &self.relaxed_x,
                &self.xint,
                &self.lower,
                &self.upper,
                tol,
                &mut self.repairs,
                &mut self.order,
            );
            // The rounding heuristic at the root, and wherever the point is repairable: then
            // the repaired point itself is usually feasible and as good as the bound, which
            // settles the node without a solve; otherwise a solve with the integers fixed.
            let candidate = if round || repairable {
                ctx.branching.rounding(
                    &self.xint,
                    &self.lower,
                    &self.upper,
                    &self.repairs,
                    &self.order,
                    &mut self.fixed,
                );
                let repaired = if repairable {
                    self.repaired_point(ctx)
                } else {
                    None
                };
                if repaired.as_ref().is_some_and(|c| settles(c, bound, ctx)) {
                    repaired
                } else {
                    let saved = self.relaxed_x.clone();
                    let solved = self.fix_solve(ctx);
                    self.relaxed_x = saved;
                    Candidate::better(repaired, solved)
                }
            } else {
                None
            };
            let settled = candidate.as_ref().is_some_and(|c| settles(c, bound, ctx));
            let mut observations = Vec::new();
            let children = if settled {
                Vec::new()
            } else {
                match self.choose_children(node, ctx, bound, &mut observations) {
                    Some(children) => children,
                    None => {
                        return Evaluation {
                            outcome: Outcome::Infeasible,
                            candidate,
                            observations,
                            stopped_at_cutoff: false,
                        }
                    }
                }
            };
            return Evaluation {
                outcome: no_children(children, settled),
                candidate,
                observations,
                stopped_at_cutoff: false,
            };
        }
        let all_fixed = !(0..self.xint.len()).any(free);
        let candidate = if all_fixed {
            self.fixed.copy_from_slice(&self.lower);
            // The node's own point, polished by the fixed solve's retries when it fails (or
            // when it is a reduced-accuracy point that fails the stricter check; see
            // `fix_solve`).
            let tol = if vouched {
                FEASIBILITY_TOL
            } else {
                inexact_tol(ctx)
            };
            self.fixed_candidate(ctx, tol)
                .or_else(|| self.fix_solve(ctx))
        } else {
            for k in 0..self.xint.len() {
                self.fixed[k] = self.xint[k].round().clamp(self.lower[k], self.upper[k]);
            }
            let saved = self.relaxed_x.clone();
            let solved = self.fix_solve(ctx);
            self.relaxed_x = saved;
            solved
        };
        // The rounded point settles the node when it is as good as the node's bound allows;
        // otherwise (rounding moved a Big-M row, say) the node is split further.
        let settled = candidate.as_ref().is_some_and(|c| settles(c, bound, ctx));
        if all_fixed {
            // Nothing left to split: closed with its bound (a proven one, or the parent's).
            return Evaluation::new(
                Outcome::Solved {
                    bound,
                    children: Vec::new(),
                },
                candidate,
            );
        }
        let children = if settled {
            Vec::new()
        } else {
            ctx.branching
                .branch_near_integral(node, bound, &self.xint, &self.lower, &self.upper)
        };
        Evaluation::new(no_children(children, settled), candidate)
    }

    /// The children of a node with a fractional point (relaxation bound `bound`), from the
    /// branching rule; `None` when strong branching proved both children of an integer
    /// infeasible (certified), so the node holds no point.
    fn choose_children(
        &mut self,
        node: &Node,
        ctx: &Context<'_>,
        bound: f64,
        observations: &mut Vec<Observation>,
    ) -> Option<Vec<Node>> {
        let br = ctx.branching;
        let tol = ctx.options.int_tol;
        let target = br.target(&self.xint, &self.lower, &self.upper, tol, &self.repairs);
        match target {
            Target::Group(gi) => {
                Some(br.group_branch(node, bound, gi, &self.order, &self.lower, &self.upper))
            }
            Target::Variable(_) if !br.reliability() => Some(br.branch(
                node,
                bound,
                &self.xint,
                &self.lower,
                &self.upper,
                tol,
                &self.repairs,
                &self.order,
            )),
            Target::Variable(ks) => self.reliability_branch(node, ctx, bound, ks, observations),
            Target::None => Some(Vec::new()),
        }
    }

    /// Reliability branching among the fractional integers `ks`: their pseudo-cost scores
    /// (product rule), with the integers whose pseudo-costs are not yet reliable scored by
    /// strong branching instead (best pseudo-score first, at most [`STRONG_CANDIDATES`],
    /// stopping after [`STRONG_LOOKAHEAD`] without improvement). A strong-branching child
    /// proven infeasible makes the other child the node's only one; both: `None`.
    /// Children whose relaxation strong branching solved carry its bound and result
    /// ([`KnownRelaxation`]), so that evaluating them solves nothing again.
    fn reliability_branch(
        &mut self,
        node: &Node,
        ctx: &Context<'_>,
        bound: f64,
        ks: Vec<usize>,
        observations: &mut Vec<Observation>,
    ) -> Option<Vec<Node>> {
        let pc = ctx.pseudocosts;
        let mut scored: Vec<(usize, f64)> =
            ks.iter().map(|&k| (k, pc.score(k, self.xint[k]))).collect();
        // Best score first; ties: more fractional, then lower index.
        scored.sort_by(|a, b| {
            b.1.total_cmp(&a.1)
                .then(fractionality(self.xint[b.0]).total_cmp(&fractionality(self.xint[a.0])))
                .then(a.0.cmp(&b.0))
        });
        // The best reliable candidate by pseudo-costs is what strong branching must beat;
        // without one, the best pseudo-score (averages stand in for missing observations).
        let mut best = scored
            .iter()
            .find(|&&(k, _)| pc.reliable(k))
            .map(|&(k, s)| (k, s, None));
        // The two relaxations of `best` when strong branching solved them.
        let mut best_known: [Option<KnownRelaxation>; 2] = [None, None];
        let mut stale = 0;
        let mut tried = 0;
        if bound.is_finite() {
            self.node_x.copy_from_slice(&self.relaxed_x);
            self.node_vouched = self.relaxed_vouched;
            for &(k, _) in scored.iter().filter(|&&(k, _)| !pc.reliable(k)) {
                if tried == STRONG_CANDIDATES || stale == STRONG_LOOKAHEAD {
                    break;
                }
                tried += 1;
                let v = self.xint[k];
                let s = v.floor().clamp(self.lower[k], self.upper[k] - 1.0);
                let (lo, up) = (self.lower[k], self.upper[k]);
                let (down, down_known) = self.probe(ctx, k, lo, s);
                if down == Probe::TimeLimit {
                    break;
                }
                let (upside, up_known) = self.probe(ctx, k, s + 1.0, up);
                if upside == Probe::TimeLimit {
                    break;
                }
                let single = |side: Probe,
                              known: Option<KnownRelaxation>,
                              change_lo: f64,
                              change_up: f64| {
                    let mut child = node.child(
                        [super::node::BoundChange {
                            k: k as u32,
                            lower: change_lo,
                            upper: change_up,
                        }],
                        bound,
                    );
                    if let Probe::Bound(b) = side {
                        child.bound = child.bound.max(b);
                    }
                    child.known = known.map(Box::new);
                    child
                };
                match (down, upside) {
                    (Probe::Infeasible, Probe::Infeasible) => {
                        self.relaxed_x.copy_from_slice(&self.node_x);
                        self.relaxed_vouched = self.node_vouched;
                        return None;
                    }
                    (Probe::Infeasible, other) => {
                        self.relaxed_x.copy_from_slice(&self.node_x);
                        self.relaxed_vouched = self.node_vouched;
                        return Some(vec![single(other, up_known, s + 1.0, up)]);
                    }
                    (other, Probe::Infeasible) => {
                        self.relaxed_x.copy_from_slice(&self.node_x);
                        self.relaxed_vouched = self.node_vouched;
                        return Some(vec![single(other, down_known, lo, s)]);
                    }
                    (Probe::Bound(d), Probe::Bound(u)) => {
                        let mut gain = |b: f64, side: Side, distance: f64| {
                            if b.is_finite() {
                                observations.push(Observation {
                                    k: k as u32,
                                    side,
                                    distance,
                                    gain: b - bound,
                                });
                                b - bound
                            } else {
                                distance * pc.cost(k, side)
                            }
                        };
                        let gd = gain(d, Side::Down, v - s);
                        let gu = gain(u, Side::Up, s + 1.0 - v);
                        let score = product_score(gd, gu);
                        if best.map_or(true, |(_, bs, _)| score > bs) {
                            best = Some((k, score, Some((d, u))));
                            best_known = [down_known, up_known];
                            stale = 0;
                        } else {
                            stale += 1;
                        }
                    }
                    _ => {}
                }
            }
            self.relaxed_x.copy_from_slice(&self.node_x);
            self.relaxed_vouched = self.node_vouched;
        }
        let (k, _, probed) = best.unwrap_or((scored[0].0, scored[0].1, None));
        let v = self.xint[k];
        let mut children = variable_children(node, bound, k, v, &self.lower, &self.upper);
        let s = v.floor().clamp(self.lower[k], self.upper[k] - 1.0);
        for child in &mut children {
            let Some(c) = child.changes.iter().find(|c| c.k as usize == k) else {
                continue;
            };
            let (side, distance) = if c.upper <= s {
                (Side::Down, v - s)
            } else {
                (Side::Up, s + 1.0 - v)
            };
            match probed {
                // Observed already: the child's bound is the probe's.
                Some((d, u)) => {
                    let (b, known) = if side == Side::Down {
                        (d, best_known[0].take())
                    } else {
                        (u, best_known[1].take())
                    };
                    child.bound = child.bound.max(b);
                    child.known = known.map(Box::new);
                }
                None => {
                    child.origin = Some(Origin {
                        k: k as u32,
                        side,
                        distance,
                        parent_bound: bound,
                    })
                }
            }
        }
        Some(children)
    }

    /// Solve the relaxation of the node with integer `k` in `[lo, up]` (strong branching);
    /// with the result when it is a point, for the child to reuse.
    fn probe(
        &mut self,
        ctx: &Context<'_>,
        k: usize,
        lo: f64,
        up: f64,
    ) -> (Probe, Option<KnownRelaxation>) {
        let j = ctx.prep.rows[k].column;
        let saved = (
            self.lower[k],
            self.upper[k],
            self.col_lower[j],
            self.col_upper[j],
        );
        self.lower[k] = lo;
        self.upper[k] = up;
        // The box the certificates are checked on is the child's.
        self.col_lower[j] = saved.2.max(lo);
        self.col_upper[j] = saved.3.min(up);
        let r = self.relax(ctx, false, &mut |_, _| true);
        self.lower[k] = saved.0;
        self.upper[k] = saved.1;
        self.col_lower[j] = saved.2;
        self.col_upper[j] = saved.3;
        match r {
            Relaxed::Infeasible => (Probe::Infeasible, None),
            Relaxed::Point { bound, exact } => (
                Probe::Bound(bound),
                Some(KnownRelaxation {
                    bound,
                    exact,
                    vouched: self.relaxed_vouched,
                    x: self.relaxed_x.clone(),
                }),
            ),
            Relaxed::TimeLimit => (Probe::TimeLimit, None),
            Relaxed::Ray(_) | Relaxed::Failed => (Probe::Bound(f64::NEG_INFINITY), None),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::dive::tests::with_worker;
    use super::*;
    use riskcone_dsl::{CompileOptions, Model};

    /// max 8a + 5b + 4c, 4a + 3b + 3c <= 6, binaries, presolve off (no coefficient can be
    /// tightened: each binary's rest reaches 6 or more).
    fn knapsack() -> riskcone_dsl::ConeProgram {
        let mut m = Model::new();
        m.set_compile_options(CompileOptions {
            presolve: false,
            ..Default::default()
        });
        let a = m.add_binary("a").unwrap();
        let b = m.add_binary("b").unwrap();
        let c = m.add_binary("c").unwrap();
        m.add((4.0 * a + 3.0 * b + 3.0 * c).leq(6.0)).unwrap();
        m.maximize(8.0 * a + 5.0 * b + 4.0 * c);
        m.compile().unwrap()
    }

    #[test]
    fn stops_at_the_cutoff_end_once_misses_pass_half_the_hits_plus_one() {
        let mut m = Model::new();
        let a = m.add_binary("a").unwrap();
        m.minimize(1.0 * a);
        let p = m.compile().unwrap();
        with_worker(&p, |w, _| {
            // (hits, misses, still on): misses may be at most (hits + 2) / 2.
            for (hits, misses, on) in [
                (0, 0, true),
                (0, 1, true),
                (0, 2, false),
                (2, 2, true),
                (4, 3, true),
                (4, 4, false),
            ] {
                w.cutoff_hits = hits;
                w.cutoff_misses = misses;
                assert_eq!(w.stops_pay(), on, "{hits} hits, {misses} misses");
            }
        });
    }

    #[test]
    fn a_node_past_the_incumbent_is_closed_at_once_with_a_valid_bound() {
        // The knapsack: root relaxation -34/3 in the stored sense (by hand, see the test
        // below). Against an incumbent of -12 the root prunes: it is closed without children
        // or candidate, at a bound between -12 and -34/3 (a lower bound on the relaxation's
        // optimum). Against -11 it does not prune and is evaluated in full (bound -34/3, two
        // children).
        let p = knapsack();
        with_worker(&p, |w, ctx| {
            let before = w.relaxations;
            let past = Context {
                incumbent: Some(-12.0),
                ..*ctx
            };
            let root = w.evaluate(&Node::root(), &past, true);
            let stopped = root.stopped_at_cutoff;
            let Outcome::Solved { bound, children } = root.outcome else {
                panic!("root: {:?}", root.outcome);
            };
            assert!(children.is_empty());
            assert!(root.candidate.is_none());
            assert!(
                (-12.0 - 1e-6..=-34.0 / 3.0 + 1e-6).contains(&bound),
                "{bound}"
            );
            assert_eq!(
                w.relaxations - before,
                1,
                "one solve, no heuristic or strong branching"
            );
            assert!(w.last_point().is_none());
            // The solve stopped at the cutoff, so the bound says nothing of a gain.
            assert_eq!((w.cutoff_hits, w.cutoff_misses), (1, 0));
            assert!(stopped);
            // The cutoff is off again for every other solve.
            let (lo, up) = (w.lower.clone(), w.upper.clone());
            assert_eq!(w.session.solve(&lo, &up).status, RelaxStatus::Solved);
            let short = Context {
                incumbent: Some(-11.0),
                ..*ctx
            };
            let root = w.evaluate(&Node::root(), &short, false);
            let Outcome::Solved { bound, children } = root.outcome else {
                panic!("root: {:?}", root.outcome);
            };
            assert!((bound + 34.0 / 3.0).abs() < 1e-6, "{bound}");
            assert_eq!(children.len(), 2);
        });
    }

    #[test]
    fn strong_branching_children_are_evaluated_from_their_known_relaxations() {
        // The knapsack. By hand: the relaxation takes the best ratios a (2), then b = 2/3
        // (value 34/3); b = 0 gives a = 1, c = 2/3 (value 32/3), b = 1 leaves 3 for a = 3/4
        // (value 11; strong branching does not propagate). Strong branching on b solves both
        // children at the root.
        let p = knapsack();
        with_worker(&p, |w, ctx| {
            let root = w.evaluate(&Node::root(), ctx, true);
            let Outcome::Solved { bound, children } = root.outcome else {
                panic!("root: {:?}", root.outcome);
            };
            assert!((bound + 34.0 / 3.0).abs() < 1e-6, "{bound}");
            assert_eq!(children.len(), 2);
            let mut known_bounds: Vec<f64> = children
                .iter()
                .map(|c| c.known.as_ref().expect("strong branching solved it").bound)
                .collect();
            known_bounds.sort_by(f64::total_cmp);
            assert!((known_bounds[0] + 11.0).abs() < 1e-6, "{known_bounds:?}");
            assert!(
                (known_bounds[1] + 32.0 / 3.0).abs() < 1e-6,
                "{known_bounds:?}"
            );
            for child in &children {
                let before = w.relaxations;
                let reused = w.evaluate(child, ctx, false);
                let reused_solves = w.relaxations - before;
                let fresh_node = Node {
                    known: None,
                    ..child.clone()
                };
                let before = w.relaxations;
                let fresh = w.evaluate(&fresh_node, ctx, false);
                let fresh_solves = w.relaxations - before;
                // b = 0: nothing propagates, the same evaluation with one solve (the node's
                // relaxation) fewer. b = 1: propagation fixes a = 0 (4a <= 3), which the
                // known point (a = 3/4) leaves, so the child is solved again: a = 0, c = 1,
                // value 9 (by hand), above the known bound.
                let up = child.changes.iter().any(|c| c.k == 1 && c.lower == 1.0);
                if up {
                    assert_eq!(reused_solves, fresh_solves);
                } else {
                    assert_eq!(reused_solves + 1, fresh_solves);
                }
                let (
                    Outcome::Solved {
                        bound: b1,
                        children: c1,
                    },
                    Outcome::Solved {
                        bound: b2,
                        children: c2,
                    },
                ) = (&reused.outcome, &fresh.outcome)
                else {
                    panic!("{:?} / {:?}", reused.outcome, fresh.outcome);
                };
                assert!((b1 - b2).abs() < 1e-6, "{b1} {b2}");
                let want = if up { -9.0 } else { -32.0 / 3.0 };
                assert!((b1 - want).abs() < 1e-6, "{b1}");
                assert_eq!(c1.len(), c2.len());
                let value = |e: &Evaluation| e.candidate.as_ref().map(|c| c.value);
                match (value(&reused), value(&fresh)) {
                    (Some(u), Some(v)) => assert!((u - v).abs() < 1e-6, "{u} {v}"),
                    (u, v) => assert_eq!(u, v),
                }
            }
        });
    }

    #[test]
    fn candidates_are_checked_on_the_program_relative_to_each_row() {
        // 1e6 x <= 2e6: x = 2 + 1e-9 breaks the row by 1e-3, 5e-10 of its size, and passes;
        // x = 2.01 breaks it by 5e-3 of its size and fails.
        let mut m = Model::new();
        let x = m.add_var("x").unwrap();
        m.add((1e6 * x).leq(2e6)).unwrap();
        m.minimize(-x);
        let p = m.compile().unwrap();
        let c = Candidate::checked(&p, vec![2.0 + 1e-9], FEASIBILITY_TOL).unwrap();
        assert!((c.value + 2.0).abs() < 1e-8);
        assert!(Candidate::checked(&p, vec![2.01], FEASIBILITY_TOL).is_none());
        assert!(Candidate::checked(&p, vec![f64::NAN], FEASIBILITY_TOL).is_none());
    }
}

//! The search loop: node selection, pruning, incumbents, limits, parallel batches and the
//! final status.

use super::branching::{Branching, BranchingRule};
use super::cuts::root_cuts;
use super::evaluate::{Candidate, Context, Evaluation, Outcome, Worker};
use super::gap::{allowed_gap, mip_gap, prunable, relaxation_tol};
use super::heuristic::{initial_incumbent, Heuristics};
use super::log::{LogRow, NodeLog};
use super::node::{Node, OpenNodes};
use super::objective::ObjectiveGrid;
use super::prepare::{line_range, prepare, Prepared, BADLY_SCALED};
use super::pseudocost::{Observation, PseudoCosts};
use super::relaxation::{Relaxation, RelaxationProblem};
use crate::clarabel_backend::{check_program, without_variables};
use crate::error::SolverError;
use crate::solution::{Progress, Solution, SolveStats, Status};
use crate::solver::{SolveOptions, StartEffort};
use rayon::prelude::*;
use riskcone_dsl::{ConeProgram, CscMatrix};
use std::time::{Duration, Instant};

/// At most one trace point per this interval, besides those of new incumbents.
const TRACE_EVERY: Duration = Duration::from_millis(20);

/// Open nodes keep the relaxations strong branching solved for them
/// ([`KnownRelaxation`](super::node::KnownRelaxation)) only while the open nodes number at
/// most this many values of points over the program's columns (`2^24` doubles: 128 MiB).
const KNOWN_FLOATS_MAX: usize = 1 << 24;

/// Why the loop stopped.
#[derive(Clone, Debug, PartialEq)]
enum Stop {
    /// No open node is left.
    Exhausted,
    /// The node limit was reached.
    NodeLimit,
    /// The deadline passed.
    TimeLimit,
    /// The root relaxation is unbounded along this checked ray: the program is unbounded if
    /// it is feasible at all.
    Unbounded(Vec<f64>),
}

/// The state of one tree search, in the stored minimisation sense.
struct Tree {
    open: OpenNodes,
    incumbent: Option<Candidate>,
    /// Smallest proven bound of a node closed by its bound or settled by its point.
    fathomed: f64,
    /// Smallest inherited bound of a node whose relaxation failed with every integer fixed.
    unresolved: f64,
    unresolved_count: u64,
    nodes: u64,
    next_id: u64,
    last_depth: u32,
    /// The program's objective constant (for the relaxations' accuracy).
    constant: f64,
    /// Pseudo-costs, updated in the order evaluations are applied.
    pseudocosts: PseudoCosts,
    /// The grid of the objective's values at integer points, if it has one: node bounds are
    /// rounded up to it.
    grid: Option<ObjectiveGrid>,
}

impl Tree {
    fn new(constant: f64, integers: usize) -> Self {
        Tree {
            constant,
            pseudocosts: PseudoCosts::new(integers),
            open: OpenNodes::new(Node::root()),
            incumbent: None,
            fathomed: f64::INFINITY,
            unresolved: f64::INFINITY,
            unresolved_count: 0,
            nodes: 0,
            next_id: 1,
            last_depth: 0,
            grid: None,
        }
    }

    /// A node's proven bound raised to the objective's grid (unchanged without one).
    fn on_grid(&self, bound: f64, options: &SolveOptions) -> f64 {
        match &self.grid {
            Some(g) => g.round_up(bound, relaxation_tol(bound, self.constant, options)),
            None => bound,
        }
    }

    /// Take a candidate if it beats the incumbent; true when it did.
    fn offer(&mut self, candidate: Option<Candidate>) -> bool {
        let Some(c) = candidate else { return false };
        if !c.value.is_finite() || self.incumbent.as_ref().is_some_and(|i| c.value >= i.value) {
            return false;
        }
        self.incumbent = Some(c);
        self.open.switch_to_best_bound();
        true
    }

    fn can_prune(&self, bound: f64, options: &SolveOptions) -> bool {
        self.incumbent
            .as_ref()
            .is_some_and(|inc| prunable(bound, inc.value, self.constant, options))
    }

    /// Close a node whose proven bound is `bound`: the final bound stays at or below it (the
    /// tolerance that lets pruning treat a bound within the relaxation's accuracy as no better
    /// never enters the reported bound).
    fn close(&mut self, bound: f64) {
        self.fathomed = self.fathomed.min(bound);
    }

    fn push_children(&mut self, children: Vec<Node>, bound: f64, options: &SolveOptions) {
        for mut child in children {
            // A child may carry a better bound of its own (strong branching solved it).
            child.bound = self.on_grid(child.bound.max(bound), options);
            // A known relaxation is kept only while the open nodes could hold at most
            // `KNOWN_FLOATS_MAX` values of points: each open node holds one at most, and
            // one is added only below that count, so memory stays bounded whatever the tree.
            let n = child.known.as_ref().map_or(0, |k| k.x.len());
            if (self.open.len() + 1).saturating_mul(n) > KNOWN_FLOATS_MAX {
                child.known = None;
            }
            child.id = self.next_id;
            self.next_id += 1;
            self.open.push(child);
        }
    }

    /// The best proven bound on the optimum.
    fn bound(&self) -> f64 {
        let inc = self.incumbent.as_ref().map_or(f64::INFINITY, |c| c.value);
        self.open
            .min_bound()
            .min(self.fathomed)
            .min(self.unresolved)
            .min(inc)
    }

    /// Apply one evaluation, in batch order.
    fn apply(
        &mut self,
        node: Node,
        ev: Evaluation,
        options: &SolveOptions,
    ) -> (bool, Option<Stop>) {
        let improved = self.offer(ev.candidate);
        self.last_depth = node.depth;
        for o in &ev.observations {
            self.pseudocosts.record(o);
        }
        if let (Some(o), Outcome::Solved { bound, .. }) = (&node.origin, &ev.outcome) {
            if o.parent_bound.is_finite() && bound.is_finite() && !ev.stopped_at_cutoff {
                self.pseudocosts.record(&Observation {
                    k: o.k,
                    side: o.side,
                    distance: o.distance,
                    gain: bound - o.parent_bound,
                });
            }
        }
        if !matches!(ev.outcome, Outcome::TimedOut) {
            self.nodes += 1;
        }
        let stop = match ev.outcome {
            Outcome::Infeasible => None,
            Outcome::Unbounded(ray) => Some(Stop::Unbounded(ray)),
            Outcome::TimedOut => {
                self.open.push_leaf(node);
                Some(Stop::TimeLimit)
            }
            Outcome::Failed { children } => {
                if children.is_empty() {
                    self.unresolved = self.unresolved.min(node.bound);
                    self.unresolved_count += 1;
                } else {
                    self.push_children(children, node.bound, options);
                }
                None
            }
            Outcome::Solved { bound, children } => {
                // A child's region lies inside its parent's, so both bounds hold.
                // The objective's grid raises it further (no integer point lies below).
                let bound = self.on_grid(bound.max(node.bound), options);
                if children.is_empty() || self.can_prune(bound, options) {
                    self.close(bound);
                } else {
                    self.push_children(children, bound, options);
                }
                None
            }
        };
        (improved, stop)
    }

    fn progress(&self, sign: f64, start: Instant) -> Progress {
        let row = self.log_row(sign);
        Progress {
            time_s: start.elapsed().as_secs_f64(),
            nodes: row.nodes,
            incumbent: row.incumbent,
            bound: row.bound,
            gap: row.gap,
        }
    }

    fn log_row(&self, sign: f64) -> LogRow {
        let inc = self.incumbent.as_ref().map(|c| c.value);
        let bound = self.bound();
        LogRow {
            nodes: self.nodes,
            open: self.open.len(),
            depth: self.last_depth,
            incumbent: inc.map(|v| sign * v),
            bound: bound.is_finite().then_some(sign * bound),
            gap: inc.filter(|_| bound.is_finite()).map(|v| mip_gap(v, bound)),
        }
    }
}

/// Whether `node` tries the rounding heuristic: the root does, unless every integer is in a
/// verified one-hot group whose faces can be repaired (Big-M rows, or convex-hull faces read at
/// the aggregate point). There the repaired point of the group branching (tried at every node,
/// without a solve) already offers what rounding would, and the rounding's solve with the
/// integers fixed never changed a tree: identical nodes on scene 1's four Big-M planners and on
/// 18 synthetic scenes (T 12 to 20), for one solve fewer, 8 % of scene 1's interior-point
/// iterations; with the convex hull, identical nodes on scene 1's four planners and on 26 of
/// the 27 synthetic scenes of T 8 to 16 (the 27th, stopped at 10 s, 105 nodes against 104).
/// Elsewhere it pays: integers outside groups (sssd-strong-20-4: 245 nodes with it, 750
/// without).
fn rounds_at(node: &Node, ctx: &Context<'_>) -> bool {
    node.depth == 0 && !ctx.branching.all_in_repairable_groups()
}

/// Evaluate a batch of nodes, in parallel when it has more than one; results in batch order,
/// node `i` always on worker `i`.
fn evaluate_batch<S: super::relaxation::RelaxationSession>(
    workers: &mut [Worker<S>],
    batch: &[Node],
    ctx: &Context<'_>,
    pool: Option<&rayon::ThreadPool>,
) -> Vec<Evaluation> {
    match pool {
        Some(pool) if batch.len() > 1 => pool.install(|| {
            batch
                .par_iter()
                .zip(workers.par_iter_mut())
                .map(|(node, w)| w.evaluate(node, ctx, rounds_at(node, ctx)))
                .collect()
        }),
        _ => batch
            .iter()
            .zip(workers.iter_mut())
            .map(|(node, w)| w.evaluate(node, ctx, rounds_at(node, ctx)))
            .collect(),
    }
}

/// Solve `program` by branch and bound with relaxations from `relaxation`.
pub(crate) fn solve<S: Relaxation>(
    relaxation: &S,
    rule: BranchingRule,
    program: &ConeProgram,
    options: &SolveOptions,
) -> Result<Solution, SolverError> {
    options.validate()?;
    check_program(program)?;
    let start = Instant::now();
    if program.n == 0 {
        let stats = SolveStats {
            solve_time_s: start.elapsed().as_secs_f64(),
            ..SolveStats::default()
        };
        return Ok(without_variables(program, stats));
    }
    let deadline = options
        .time_limit
        .and_then(|t| Duration::try_from_secs_f64(t).ok())
        .and_then(|d| start.checked_add(d));
    let (solution, ray) = run(relaxation, rule, program, options, start, deadline)?;
    let Some(ray) = ray else {
        return Ok(solution);
    };
    // The root relaxation has a checked improving ray (integral in the integers): the program
    // is unbounded exactly when it has an integer-feasible point, from which the ray goes on.
    let mut feasibility = program.clone();
    feasibility.q.iter_mut().for_each(|v| *v = 0.0);
    feasibility.p = CscMatrix::zeros(program.n, program.n);
    feasibility.objective_constant = 0.0;
    let (found, _) = run(relaxation, rule, &feasibility, options, start, deadline)?;
    let stats = SolveStats {
        solve_time_s: start.elapsed().as_secs_f64(),
        iterations: solution.stats.iterations + found.stats.iterations,
        relaxations: solution.stats.relaxations + found.stats.relaxations,
        nodes: solution.stats.nodes + found.stats.nodes,
        reduced_accuracy: solution.stats.reduced_accuracy || found.stats.reduced_accuracy,
        trace: Vec::new(),
    };
    // Any incumbent of that search proves feasibility (it passed the point check on the
    // program's rows, integers integral), whether or not the search also proved its zero
    // objective optimal: on a badly scaled program a node's bound may stay unproven.
    let feasible = found.has_point()
        && found.objective.is_some()
        && !matches!(found.status, Status::Infeasible | Status::Unbounded);
    Ok(if feasible {
        Solution {
            x: found.x,
            ray,
            ..Solution::without_point(Status::Unbounded, stats)
        }
    } else {
        Solution::without_point(found.status, stats)
    })
}

/// One search; with the checked ray when the root relaxation is unbounded (the solution is
/// then meaningless).
fn run<S: Relaxation>(
    relaxation: &S,
    rule: BranchingRule,
    original: &ConeProgram,
    options: &SolveOptions,
    start: Instant,
    deadline: Option<Instant>,
) -> Result<(Solution, Option<Vec<f64>>), SolverError> {
    // Root cuts are rows of the relaxation only; candidates are checked on `original`.
    let cut_rounds = root_cuts(relaxation, original, options, deadline)?;
    if options.verbose && cut_rounds.cuts > 0 {
        eprintln!(
            "root cuts: {} MIR cuts in {} rounds, root bound {:.6} -> {:.6}",
            cut_rounds.cuts, cut_rounds.rounds, cut_rounds.bounds.0, cut_rounds.bounds.1
        );
    }
    let relaxed = cut_rounds.program.as_ref().unwrap_or(original);
    let mut prep: Prepared<'_> = match prepare(relaxed, options.int_tol)? {
        Some(p) => p,
        None => {
            let stats = SolveStats {
                solve_time_s: start.elapsed().as_secs_f64(),
                ..SolveStats::default()
            };
            return Ok((Solution::without_point(Status::Infeasible, stats), None));
        }
    };
    if cut_rounds.program.is_some() {
        // The user's rows decide how well the program is scaled, not the cut rows (which
        // follow the original's rows; `prepare` appends its own after them).
        let cuts = original.m()..relaxed.m();
        prep.badly_scaled =
            line_range(prep.program.as_ref(), prep.scales.as_deref(), cuts) > BADLY_SCALED;
    }
    let program = prep.program.as_ref();
    let sign = program.objective_sign;
    let branching = Branching::new(program, &prep, rule);
    let problem = RelaxationProblem {
        program,
        rows: &prep.rows,
        lower: &prep.lower,
        upper: &prep.upper,
        scales: prep.scales.as_deref(),
    };
    let new_worker = || {
        relaxation
            .setup(&problem, options, deadline)
            .map(|s| Worker::new(s, &prep, branching.groups.len()))
    };
    let mut workers = vec![new_worker()?];
    let threads = options.threads;
    let pool = if threads > 1 {
        Some(
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .map_err(|e| SolverError::Backend {
                    backend: "BranchAndBound",
                    message: format!("thread pool: {e}"),
                })?,
        )
    } else {
        None
    };
    let no_pseudocosts = PseudoCosts::new(prep.rows.len());
    let ctx = Context {
        original,
        program,
        prep: &prep,
        branching: &branching,
        pseudocosts: &no_pseudocosts,
        options,
        incumbent: None,
    };
    let mut log = NodeLog::new(options.verbose, start);
    log.header(
        relaxation.name(),
        prep.rows.len(),
        branching.groups.len(),
        threads,
    );

    let mut tree = Tree::new(program.objective_constant, prep.rows.len());
    tree.grid = ObjectiveGrid::detect(original);
    // The heuristics evaluate nodes only for their points and bounds: their children are
    // never queued, so they branch by the cheap rule (no strong branching).
    let heuristic_branching = branching.with_rule(BranchingRule::GroupsMostFractional);
    let heuristic_ctx = Context {
        branching: &heuristic_branching,
        ..ctx
    };
    let mut heuristics = Heuristics::new(&heuristic_ctx);
    let mut trace = Vec::new();
    let mut last_trace = start;
    if let Some(x0) = &options.initial_solution {
        let c = initial_incumbent(&mut workers[0], &ctx, x0)?;
        if tree.offer(c) {
            trace.push(tree.progress(sign, start));
            if log.due(true) {
                log.row(&tree.log_row(sign), true);
            }
        }
    }

    let mut batch: Vec<Node> = Vec::with_capacity(threads);
    let stop = loop {
        // Best-bound order: the top is the smallest bound, so pruning it may empty the tree.
        while let Some(b) = tree.open.peek_leaf_bound() {
            if !tree.can_prune(b, options) {
                break;
            }
            tree.open.pop_leaf();
            tree.close(b);
        }
        if tree.open.is_empty() {
            break Stop::Exhausted;
        }
        // A start-only solve is a search with no node to spend.
        let limit = match options.start_effort {
            StartEffort::CompleteOnly => Some(0),
            _ => options.node_limit,
        };
        let budget = limit.map_or(u64::MAX, |l| l.saturating_sub(tree.nodes));
        if budget == 0 {
            break Stop::NodeLimit;
        }
        if deadline.is_some_and(|d| Instant::now() >= d) {
            break Stop::TimeLimit;
        }
        let want = (threads as u64).min(budget) as usize;
        while batch.len() < want {
            let incumbent = tree.incumbent.as_ref().map(|c| c.value);
            let Some(node) = tree.open.pop(incumbent) else {
                break;
            };
            if tree.can_prune(node.bound, options) {
                tree.close(node.bound);
            } else {
                batch.push(node);
            }
        }
        if batch.is_empty() {
            continue;
        }
        while workers.len() < batch.len() {
            workers.push(new_worker()?);
        }
        // Every node of the batch reads the pseudo-costs as they are now.
        // ... and the incumbent as it is now.
        let batch_ctx = Context {
            pseudocosts: &tree.pseudocosts,
            incumbent: tree.incumbent.as_ref().map(|c| c.value),
            ..ctx
        };
        let evaluations = evaluate_batch(&mut workers, &batch, &batch_ctx, pool.as_ref());
        let first = batch[0].clone();
        let mut improved = false;
        let mut stop = None;
        for (node, ev) in batch.drain(..).zip(evaluations) {
            let (better, s) = tree.apply(node, ev, options);
            improved |= better;
            stop = stop.or(s);
        }
        // Dives and RINS from the first node's point, on the main thread (deterministic).
        if stop.is_none() {
            let inc = tree.incumbent.as_ref();
            let found =
                heuristics.after_batch(&mut workers[0], &heuristic_ctx, &first, tree.nodes, inc);
            improved |= tree.offer(found);
        }
        if log.due(improved) {
            log.row(&tree.log_row(sign), improved);
        }
        if improved || last_trace.elapsed() >= TRACE_EVERY {
            last_trace = Instant::now();
            trace.push(tree.progress(sign, start));
        }
        if let Some(s) = stop {
            break s;
        }
    };

    let bound = tree.bound();
    let ray = match &stop {
        Stop::Unbounded(ray) => Some(ray.clone()),
        _ => None,
    };
    let status = match stop {
        Stop::Unbounded(_) => Status::Unbounded,
        Stop::NodeLimit => Status::NodeLimit,
        Stop::TimeLimit => Status::TimeLimit,
        // Optimal when the proven bound is within the gap of the incumbent, the relaxations'
        // accuracy allowed for (a node whose relaxation was within it of the incumbent counted
        // as no better). Otherwise part of the tree was closed without a proof (failed
        // relaxations, nodes that could not be split).
        Stop::Exhausted => match &tree.incumbent {
            Some(inc)
                if inc.value - bound
                    <= allowed_gap(inc.value, options)
                        + relaxation_tol(inc.value, program.objective_constant, options) =>
            {
                Status::Optimal
            }
            Some(_) => Status::NumericalError,
            // Without an incumbent, a node closed as solved (`fathomed` below +inf) is one
            // whose integers were all fixed but whose point failed the check: its region is
            // not proven empty, so neither is the program.
            None if tree.unresolved_count > 0 || tree.fathomed < f64::INFINITY => {
                Status::NumericalError
            }
            None => Status::Infeasible,
        },
    };
    let stats = SolveStats {
        solve_time_s: start.elapsed().as_secs_f64(),
        iterations: workers.iter().map(|w| w.iterations).sum(),
        relaxations: workers.iter().map(|w| w.relaxations).sum(),
        nodes: tree.nodes,
        reduced_accuracy: workers.iter().any(|w| w.reduced_accuracy),
        trace: Vec::new(),
    };
    let row = tree.log_row(sign);
    log.summary(status.as_str(), &row, stats.iterations);
    trace.push(tree.progress(sign, start));
    let stats = SolveStats { trace, ..stats };
    if matches!(status, Status::Infeasible | Status::Unbounded) {
        return Ok((Solution::without_point(status, stats), ray));
    }
    let finite_bound = bound.is_finite().then_some(bound);
    let solution = match tree.incumbent {
        Some(inc) => Solution {
            status,
            objective: Some(sign * inc.value),
            bound: finite_bound.map(|b| sign * b),
            gap: finite_bound.map(|b| mip_gap(inc.value, b)),
            x: inc.x,
            ray: Vec::new(),
            stats,
        },
        None => Solution {
            bound: finite_bound.map(|b| sign * b),
            ..Solution::without_point(status, stats)
        },
    };
    Ok((solution, None))
}

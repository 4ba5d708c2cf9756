//! The default relaxation backend: Clarabel solvers per session, updated in place.
//!
//! Clarabel's presolve is off and structural zeros are kept (`input_sparse_dropzeros(false)`),
//! the two conditions under which `update_b` is allowed; an update keeps the equilibration and
//! the symbolic factorisation of the KKT system, so a node costs only its interior-point
//! iterations. Node solves skip Clarabel's iterative refinement while the session's solves end
//! cleanly, and fall back on it where they do not (`ClarabelSession::solve_node`). Their
//! termination callback also stops them at the cutoff branch and bound sets
//! ([`RelaxationSession::set_cutoff`]; [`CUTOFF_RESIDUAL`]). A retry
//! builds a fresh solver on the node's data with the settings of
//! [`retry_settings`](crate::clarabel_backend::retry_settings) (tighter tolerances; no
//! equilibration; shorter steps and more iterations; stronger regularisation).
//!
//! Continuous columns of extreme magnitude are scaled first ([`scaling`](crate::scaling):
//! `x_j = s_j y_j` with `s_j` a power of two), and points and rays are mapped back before the
//! session reports them, so that the rest of branch and bound sees the program's own units.
//!
//! A bound row whose bound is infinite is left out: the session keeps one solver per set of
//! rows in use (the integers' finite sides), at most [`KEPT_SOLVERS`] of them, most recently
//! used first. Branching only ever makes bounds finite, so a program whose integers are all
//! bounded uses one solver for the whole search.

use super::relaxation::{
    IntegerBoundRows, NodeRelaxation, RelaxStatus, Relaxation, RelaxationProblem, RelaxationSession,
};
use crate::clarabel_backend::{
    clarabel_settings, retry_settings, to_clarabel_cones, to_clarabel_csc,
};
use crate::error::SolverError;
use crate::scaling::{scaled_program, unscale};
use crate::solver::SolveOptions;
use clarabel::algebra::CscMatrix as ClCsc;
use clarabel::solver::{
    DefaultInfo, DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use riskcone_dsl::{Cone, ConeProgram};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// Solvers (sets of rows in use) a session keeps at once.
pub const KEPT_SOLVERS: usize = 8;

/// Node relaxations with Clarabel (the default of [`BranchAndBound`](crate::BranchAndBound)).
///
/// Node solves use the common options' tolerances with presolve off; [`tuned`](Self::tuned)
/// adjusts the settings further (the function runs once per session, before setup).
///
/// Node solves skip Clarabel's iterative refinement, and fall back on one refinement step per
/// KKT solve where a node stalls or the session's solves often end uncleanly (see
/// [`UNSETTLED_SHARE`]). A `tune` that sets `iterative_refinement_enable = true` has every
/// node solved with its own refinement settings instead.
///
/// ```
/// use riskcone_backends::bnb::{BranchAndBound, ClarabelRelaxation};
/// let quick = ClarabelRelaxation::tuned(|s| s.max_iter = 100);
/// let solver = BranchAndBound::with_relaxation(quick);
/// # let _ = solver;
/// ```
#[derive(Clone, Copy, Debug, Default)]
pub struct ClarabelRelaxation {
    tune: Option<fn(&mut DefaultSettings<f64>)>,
}

impl ClarabelRelaxation {
    /// Clarabel relaxations whose node settings `tune` adjusts (it must keep presolve off;
    /// with refinement switched on, it also sets the refinement every node uses).
    pub fn tuned(tune: fn(&mut DefaultSettings<f64>)) -> Self {
        ClarabelRelaxation { tune: Some(tune) }
    }
}

/// The program without the bound rows that are out (the rows of one mask).
struct SubProgram {
    a: ClCsc<f64>,
    /// `b` at the root bounds, rows in use only.
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
    /// Row of the program of each row in use.
    full_row: Vec<usize>,
}

/// One Clarabel solver for one set of rows in use.
struct MaskSolver {
    /// Per integer `k`: lower row in use (`2k`), upper row in use (`2k + 1`).
    mask: Vec<bool>,
    /// Position in the solver of each program row (`usize::MAX`: out).
    sub_row: Vec<usize>,
    sub: SubProgram,
    solver: DefaultSolver<f64>,
    /// The bounds currently written into the solver's `b`.
    lower: Vec<f64>,
    upper: Vec<f64>,
}

/// Clarabel solvers set up for a branch-and-bound run.
pub struct ClarabelSession {
    p: ClCsc<f64>,
    q: Vec<f64>,
    /// The program, its columns scaled by `scales`, for building sub-programs.
    program: ConeProgram,
    /// Column `j` of `program` is the user's column `j` times `scales[j]` (`None`: all 1).
    scales: Option<Vec<f64>>,
    rows: Vec<IntegerBoundRows>,
    root_lower: Vec<f64>,
    root_upper: Vec<f64>,
    settings: DefaultSettings<f64>,
    deadline: Option<Instant>,
    constant: f64,
    /// Most recently used last.
    solvers: Vec<MaskSolver>,
    /// Scratch for the partial update of `b` (reused, so a node allocates nothing here).
    index: Vec<usize>,
    value: Vec<f64>,
    mask: Vec<bool>,
    x: Vec<f64>,
    z: Vec<f64>,
    /// The settings a stalled node is solved again with, and retries start from.
    refined: DefaultSettings<f64>,
    /// Node solves without refinement so far, and how many of them did not end cleanly.
    cheap_solves: u64,
    unsettled: u64,
    /// Node solves with refinement so far (stalls solved again included).
    refined_solves: u64,
    /// Whether every node solve refines from now on (`settings` is then `refined`).
    refine_all: bool,
    /// Whether the last solve was cheap and ended cleanly (so a retry of it counts).
    last_cheap_settled: bool,
    /// The cutoff node solves stop at (shared with their callbacks).
    early_stop: Arc<EarlyStop>,
}

/// The share of a session's cheap node solves that may end uncleanly (not `Solved`, not
/// infeasible, or retried by branch and bound) before every node solve is refined: 5 %.
///
/// Without refinement, CBLIB's `robust_40_0` and `classical_40_0` end `AlmostSolved` or worse
/// in 104 of 249 and about 250 of 349 node solves, and cross it within their first nodes;
/// `tls4` (4 of about 13,000) and `stolpe07-8.1flowc` (13 of about 2,000, but 6 of its first
/// 273, which a 2 % share turned into refining everything at a cost of 1.5 s) keep the cheap
/// solves (counts before retries were counted too). Scene 1's planners have 0 or 1.
pub const UNSETTLED_SHARE: f64 = 0.05;

/// The fewest cheap solves [`UNSETTLED_SHARE`] is counted over (so the first nodes' stalls
/// do not decide alone): 100, so a session refines everything from its sixth unsettled solve
/// within its first 100.
pub const UNSETTLED_WINDOW: u64 = 100;

fn backend_error(message: impl std::fmt::Display) -> SolverError {
    SolverError::Backend {
        backend: "Clarabel",
        message: message.to_string(),
    }
}

/// Settings for node solves: the common options, presolve off (so `b` can be updated), quiet,
/// the time limit left to the deadline callback, and no iterative refinement of the KKT
/// solves (see [`refined`] for when a node gets it).
fn node_settings(options: &SolveOptions) -> Result<DefaultSettings<f64>, SolverError> {
    let mut settings = clarabel_settings(options, false)?;
    settings.verbose = false;
    settings.time_limit = f64::INFINITY;
    settings.max_threads = 1;
    // Refinement costs a residual (a product with the KKT matrix, computed even when no step
    // follows) and often a second triangular solve per KKT solve: without it scene 1's four
    // Big-M planners take about 24 % less time with the same trees (`riskcone solve` on their
    // exports). Clarabel's termination tests use the true residuals, so `Solved` means the
    // same with or without it; what refinement buys is robustness, which `solve_node` asks
    // for where a node stalls or the session's solves often end uncleanly.
    settings.iterative_refinement_enable = false;
    Ok(settings)
}

/// `settings` with one refinement step per KKT solve, skipped when the first solve's
/// residual is already below 1e-10 relative (Clarabel's default asks 1e-13).
///
/// This is what a node solve falls back on. As the node solves' only setting it cost scene
/// 1's planners about 31 % more time than none; with none at all, CBLIB's `classical_40_0`
/// stalled every few nodes (1,171 relaxations against 349, 5.1 s against 1.2 s) and
/// `chainsing_1000_3` ended `numerical_error`. A decade looser than 1e-10 grew `estein5_A`
/// from 839 to 971 nodes.
fn refined(settings: &DefaultSettings<f64>) -> DefaultSettings<f64> {
    let mut refined = settings.clone();
    refined.iterative_refinement_enable = true;
    refined.iterative_refinement_max_iter = 1;
    refined.iterative_refinement_reltol = 1e-10;
    refined.iterative_refinement_abstol = 1e-11;
    refined
}

/// Whether a node solve ended cleanly enough to keep: solved, or infeasible (which branch and
/// bound certifies from the dual point anyway), or stopped by the deadline.
fn settled(status: SolverStatus) -> bool {
    matches!(
        status,
        SolverStatus::Solved
            | SolverStatus::PrimalInfeasible
            | SolverStatus::MaxTime
            | SolverStatus::CallbackTerminated
    )
}

/// Give `solver` these settings, which differ from its own only in mutable fields (refinement);
/// `false` (and the solver unchanged) if Clarabel refused them, which costs speed only.
fn set_settings(solver: &mut DefaultSolver<f64>, settings: &DefaultSettings<f64>) -> bool {
    let done = solver.update_settings(settings.clone()).is_ok();
    debug_assert!(done, "Clarabel refused a change of refinement settings");
    done
}

/// Primal and dual residuals (Clarabel's, relative) at or below which a node solve may stop
/// at the cutoff: where the iterate is this nearly feasible, the dual point's certified bound
/// is close to the solver's dual objective, so the stop rarely has to be solved again.
pub const CUTOFF_RESIDUAL: f64 = 1e-6;

/// The cutoff of [`RelaxationSession::set_cutoff`], shared with the termination callbacks of
/// a session's node solvers.
#[derive(Debug)]
struct EarlyStop {
    /// The cutoff in the solver's objective (the program's constant left out), as `f64` bits;
    /// `+inf`: off.
    cutoff: AtomicU64,
    /// Whether the last solve was stopped by the cutoff.
    hit: AtomicBool,
}

impl EarlyStop {
    fn off() -> Self {
        EarlyStop {
            cutoff: AtomicU64::new(f64::INFINITY.to_bits()),
            hit: AtomicBool::new(false),
        }
    }

    /// Whether the iterate of `info` is past the cutoff (and recorded as such).
    fn passed(&self, info: &DefaultInfo<f64>) -> bool {
        let cutoff = f64::from_bits(self.cutoff.load(Ordering::Relaxed));
        let past = cutoff < f64::INFINITY
            && info.iterations >= 1
            && info.cost_dual > cutoff
            && info.res_primal <= CUTOFF_RESIDUAL
            && info.res_dual <= CUTOFF_RESIDUAL;
        if past {
            self.hit.store(true, Ordering::Relaxed);
        }
        past
    }
}

/// Stop `solver` at the deadline and, when `early` is given, at its cutoff.
fn install_callback(
    solver: &mut DefaultSolver<f64>,
    deadline: Option<Instant>,
    early: Option<Arc<EarlyStop>>,
) {
    if deadline.is_none() && early.is_none() {
        return;
    }
    solver.set_termination_callback(move |info: &DefaultInfo<f64>| {
        deadline.is_some_and(|d| Instant::now() >= d)
            || early.as_ref().is_some_and(|e| e.passed(info))
    });
}

/// Read a finished solver's result (the point is checked by branch and bound, not here);
/// `above_cutoff`: its callback stopped it at the cutoff, not the deadline.
fn read_result(solver: &DefaultSolver<f64>, constant: f64, above_cutoff: bool) -> NodeRelaxation {
    let sol = &solver.solution;
    let iterations = u64::from(sol.iterations);
    let finite_x = sol.x.iter().all(|v| v.is_finite());
    let (status, reduced) = match sol.status {
        SolverStatus::Solved => (RelaxStatus::Solved, false),
        SolverStatus::AlmostSolved => (RelaxStatus::Inexact, true),
        SolverStatus::MaxIterations
        | SolverStatus::InsufficientProgress
        | SolverStatus::NumericalError => (RelaxStatus::Inexact, false),
        SolverStatus::PrimalInfeasible => (RelaxStatus::Infeasible, false),
        SolverStatus::AlmostPrimalInfeasible => (RelaxStatus::Infeasible, true),
        SolverStatus::DualInfeasible => (RelaxStatus::Unbounded, false),
        SolverStatus::AlmostDualInfeasible => (RelaxStatus::Unbounded, true),
        SolverStatus::CallbackTerminated if above_cutoff => (RelaxStatus::AboveCutoff, false),
        SolverStatus::MaxTime | SolverStatus::CallbackTerminated => (RelaxStatus::TimeLimit, false),
        SolverStatus::Unsolved => (RelaxStatus::Failed, false),
    };
    let has_point = matches!(
        status,
        RelaxStatus::Solved | RelaxStatus::Inexact | RelaxStatus::AboveCutoff
    );
    if !has_point {
        return NodeRelaxation::without_point(status, iterations, reduced);
    }
    let objective = sol.obj_val + constant;
    let dual = sol.obj_val_dual + constant;
    if !finite_x || !objective.is_finite() {
        return NodeRelaxation::without_point(RelaxStatus::Failed, iterations, reduced);
    }
    let status = if status == RelaxStatus::Solved && !dual.is_finite() {
        RelaxStatus::Inexact
    } else {
        status
    };
    NodeRelaxation {
        status,
        objective,
        bound: objective.min(dual),
        iterations,
        reduced_accuracy: reduced,
    }
}

impl Relaxation for ClarabelRelaxation {
    type Session = ClarabelSession;

    fn name(&self) -> &'static str {
        "Clarabel"
    }

    fn setup(
        &self,
        problem: &RelaxationProblem<'_>,
        options: &SolveOptions,
        deadline: Option<Instant>,
    ) -> Result<ClarabelSession, SolverError> {
        let mut settings = node_settings(options)?;
        if let Some(tune) = self.tune {
            tune(&mut settings);
        }
        // Refinement asked for by `tune` is used as given, for every node.
        let refine_all = settings.iterative_refinement_enable;
        let refined = if refine_all {
            settings.clone()
        } else {
            refined(&settings)
        };
        let scales = problem.scales.map(<[f64]>::to_vec);
        let program = match &scales {
            Some(s) => scaled_program(problem.program, s),
            None => problem.program.clone(),
        };
        let mut session = ClarabelSession {
            p: to_clarabel_csc(&program.p),
            q: program.q.clone(),
            scales,
            rows: problem.rows.to_vec(),
            root_lower: problem.lower.to_vec(),
            root_upper: problem.upper.to_vec(),
            settings,
            deadline,
            constant: program.objective_constant,
            solvers: Vec::new(),
            index: Vec::with_capacity(2 * problem.rows.len()),
            value: Vec::with_capacity(2 * problem.rows.len()),
            mask: vec![true; 2 * problem.rows.len()],
            x: vec![0.0; program.n],
            z: vec![0.0; program.m()],
            refined,
            early_stop: Arc::new(EarlyStop::off()),
            cheap_solves: 0,
            unsettled: 0,
            refined_solves: 0,
            refine_all,
            last_cheap_settled: false,
            program,
        };
        // The root's solver, set up now so that setup errors surface here.
        let (lo, up) = (session.root_lower.clone(), session.root_upper.clone());
        session.solver_for(&lo, &up)?;
        Ok(session)
    }
}

impl ClarabelSession {
    /// The rows in use at these bounds, into `self.mask`.
    fn set_mask(&mut self, lower: &[f64], upper: &[f64]) {
        for k in 0..self.rows.len() {
            self.mask[2 * k] = lower[k].is_finite();
            self.mask[2 * k + 1] = upper[k].is_finite();
        }
    }

    /// The program without the rows out of `mask`, with `b` at the given bounds.
    fn sub_program(
        &self,
        mask: &[bool],
        lower: &[f64],
        upper: &[f64],
    ) -> Result<(SubProgram, Vec<usize>), SolverError> {
        let program = &self.program;
        let m = program.m();
        let mut out = vec![false; m];
        for (k, r) in self.rows.iter().enumerate() {
            out[r.lower_row] = !mask[2 * k];
            out[r.upper_row] = !mask[2 * k + 1];
        }
        let mut sub_row = vec![usize::MAX; m];
        let mut full_row = Vec::with_capacity(m);
        for r in 0..m {
            if !out[r] {
                sub_row[r] = full_row.len();
                full_row.push(r);
            }
        }
        let mut b: Vec<f64> = full_row.iter().map(|&r| program.b[r]).collect();
        for (k, r) in self.rows.iter().enumerate() {
            if mask[2 * k] {
                b[sub_row[r.lower_row]] = -lower[k];
            }
            if mask[2 * k + 1] {
                b[sub_row[r.upper_row]] = upper[k];
            }
        }
        let a = &program.a;
        let mut colptr = vec![0usize; a.n + 1];
        let mut rowval = Vec::with_capacity(a.nnz());
        let mut nzval = Vec::with_capacity(a.nnz());
        for j in 0..a.n {
            for idx in a.colptr[j]..a.colptr[j + 1] {
                let r = sub_row[a.rowval[idx]];
                if r != usize::MAX {
                    rowval.push(r);
                    nzval.push(a.nzval[idx]);
                }
            }
            colptr[j + 1] = rowval.len();
        }
        // Bound rows lie in nonnegative cones (prepare checks it), so only those shrink.
        let mut cones = Vec::with_capacity(program.cones.len());
        let mut start = 0;
        for cone in &program.cones {
            let rows = start..start + cone.dim();
            start = rows.end;
            let kept = rows.filter(|&r| !out[r]).count();
            match cone {
                Cone::Nonnegative(_) if kept == 0 => {}
                Cone::Nonnegative(_) => cones.push(Cone::Nonnegative(kept)),
                other => cones.push(*other),
            }
        }
        let sub = SubProgram {
            a: ClCsc::new(full_row.len(), a.n, colptr, rowval, nzval),
            b,
            cones: to_clarabel_cones(&cones)?,
            full_row,
        };
        Ok((sub, sub_row))
    }

    /// The solver for the rows in use at `lower`/`upper`, made most recent (set up if new).
    fn solver_for(&mut self, lower: &[f64], upper: &[f64]) -> Result<usize, SolverError> {
        self.set_mask(lower, upper);
        if let Some(i) = self.solvers.iter().position(|s| s.mask == self.mask) {
            let s = self.solvers.remove(i);
            self.solvers.push(s);
            return Ok(self.solvers.len() - 1);
        }
        let mask = self.mask.clone();
        let (sub, sub_row) = self.sub_program(&mask, lower, upper)?;
        let mut solver = DefaultSolver::new(
            &self.p,
            &self.q,
            &sub.a,
            &sub.b,
            &sub.cones,
            self.settings.clone(),
        )
        .map_err(backend_error)?;
        if !solver.is_data_update_allowed() {
            return Err(backend_error(
                "the solver refuses updates of b (presolve or dropped zeros)",
            ));
        }
        install_callback(
            &mut solver,
            self.deadline,
            Some(Arc::clone(&self.early_stop)),
        );
        if self.solvers.len() >= KEPT_SOLVERS {
            self.solvers.remove(0);
        }
        self.solvers.push(MaskSolver {
            mask,
            sub_row,
            sub,
            solver,
            lower: lower.to_vec(),
            upper: upper.to_vec(),
        });
        Ok(self.solvers.len() - 1)
    }

    /// Write the bounds that differ from those in solver `i` into its `b`.
    fn write_bounds(&mut self, i: usize, lower: &[f64], upper: &[f64]) -> Result<(), SolverError> {
        self.index.clear();
        self.value.clear();
        let s = &mut self.solvers[i];
        for (k, r) in self.rows.iter().enumerate() {
            if lower[k] != s.lower[k] {
                if lower[k].is_finite() {
                    self.index.push(s.sub_row[r.lower_row]);
                    self.value.push(-lower[k]);
                }
                s.lower[k] = lower[k];
            }
            if upper[k] != s.upper[k] {
                if upper[k].is_finite() {
                    self.index.push(s.sub_row[r.upper_row]);
                    self.value.push(upper[k]);
                }
                s.upper[k] = upper[k];
            }
        }
        if self.index.is_empty() {
            return Ok(());
        }
        let update = std::iter::zip(self.index.iter(), self.value.iter());
        s.solver.update_b(&update).map_err(backend_error)
    }

    /// Solve the node the solver holds: cheaply (no refinement) while the session's solves
    /// end cleanly; a node that stalls (iteration limit, insufficient progress, numerical
    /// error) again with refinement (one relaxation, its iterations summed); and every node
    /// with it once the cheap solves that did not end cleanly (`AlmostSolved` included, and
    /// those branch and bound retried) are more than [`UNSETTLED_SHARE`] of them, counted
    /// over at least [`UNSETTLED_WINDOW`].
    ///
    /// The solver holds `self.settings` before and after (the refined ones once this solve
    /// tipped the share: the solver in use is not among the kept ones while it solves).
    fn solve_node(&mut self, solver: &mut DefaultSolver<f64>) -> NodeRelaxation {
        let r = self.solve_node_once(solver);
        let held = solver.settings().iterative_refinement_enable;
        if held != self.settings.iterative_refinement_enable {
            set_settings(solver, &self.settings);
        }
        r
    }

    /// [`solve_node`](Self::solve_node) but for the settings the solver is left with.
    fn solve_node_once(&mut self, solver: &mut DefaultSolver<f64>) -> NodeRelaxation {
        solver.solve();
        let r = read_result(solver, self.constant, self.stopped_early());
        self.last_cheap_settled = false;
        if self.refine_all {
            self.refined_solves += 1;
            return r;
        }
        self.cheap_solves += 1;
        self.last_cheap_settled = settled(solver.solution.status);
        if self.last_cheap_settled {
            return r;
        }
        self.note_unsettled();
        // An `AlmostSolved` point is kept: branch and bound bounds it by its dual point's
        // certified bound, as any inexact result. Near-infeasibility and unboundedness claims
        // are judged by their certificates (an unbounded node below the root is a failure).
        // A stall is solved again.
        let stalled = !matches!(
            solver.solution.status,
            SolverStatus::AlmostSolved
                | SolverStatus::AlmostPrimalInfeasible
                | SolverStatus::DualInfeasible
                | SolverStatus::AlmostDualInfeasible
        );
        if !stalled || !set_settings(solver, &self.refined) {
            return r;
        }
        solver.solve();
        self.refined_solves += 1;
        let again = read_result(solver, self.constant, self.stopped_early());
        NodeRelaxation {
            iterations: r.iterations + again.iterations,
            ..again
        }
    }

    /// Whether the callback stopped the last node solve at the cutoff.
    fn stopped_early(&self) -> bool {
        self.early_stop.hit.load(Ordering::Relaxed)
    }

    /// Count a cheap solve that did not end cleanly; once they are too many, refine every
    /// node from now on (the kept solvers included).
    fn note_unsettled(&mut self) {
        self.unsettled += 1;
        let counted = self.cheap_solves.max(UNSETTLED_WINDOW) as f64;
        if self.unsettled as f64 > UNSETTLED_SHARE * counted {
            self.refine_all = true;
            self.settings = self.refined.clone();
            for s in &mut self.solvers {
                set_settings(&mut s.solver, &self.settings);
            }
        }
    }

    /// Copy the point (in the user's units) and the (expanded) dual point of a finished
    /// solver; column scaling leaves the dual point as it is.
    fn keep_result(&mut self, solver: &DefaultSolver<f64>, full_row: &[usize]) {
        self.x.clear();
        self.x.extend_from_slice(&solver.solution.x);
        if let Some(s) = &self.scales {
            unscale(&mut self.x, s);
        }
        self.z.iter_mut().for_each(|v| *v = 0.0);
        for (i, &r) in full_row.iter().enumerate() {
            self.z[r] = solver.solution.z[i];
        }
    }
}

impl RelaxationSession for ClarabelSession {
    fn solve(&mut self, lower: &[f64], upper: &[f64]) -> NodeRelaxation {
        let Ok(i) = self.solver_for(lower, upper) else {
            return NodeRelaxation::without_point(RelaxStatus::Failed, 0, false);
        };
        if self.write_bounds(i, lower, upper).is_err() {
            return NodeRelaxation::without_point(RelaxStatus::Failed, 0, false);
        }
        let mut s = self.solvers.remove(i);
        self.early_stop.hit.store(false, Ordering::Relaxed);
        let r = self.solve_node(&mut s.solver);
        self.keep_result(&s.solver, &s.sub.full_row);
        self.solvers.insert(i, s);
        r
    }

    fn retry(&mut self, lower: &[f64], upper: &[f64], attempt: usize) -> Option<NodeRelaxation> {
        if attempt == 0 && self.last_cheap_settled {
            // Branch and bound found the last cheap solve unsettled (its point failed the
            // check, or its bound was not proven): that counts against the cheap solves too,
            // once per node.
            self.last_cheap_settled = false;
            self.note_unsettled();
        }
        let mut settings = retry_settings(&self.refined).into_iter().nth(attempt)?;
        // A retry is after accuracy: refinement (see `node_settings` and `refined`), at
        // Clarabel's own tolerances for it.
        let defaults = DefaultSettings::<f64>::default();
        settings.iterative_refinement_reltol = defaults.iterative_refinement_reltol;
        settings.iterative_refinement_abstol = defaults.iterative_refinement_abstol;
        self.set_mask(lower, upper);
        let mask = self.mask.clone();
        let Ok((sub, _)) = self.sub_program(&mask, lower, upper) else {
            return Some(NodeRelaxation::without_point(RelaxStatus::Failed, 0, false));
        };
        let Ok(mut solver) =
            DefaultSolver::new(&self.p, &self.q, &sub.a, &sub.b, &sub.cones, settings)
        else {
            return Some(NodeRelaxation::without_point(RelaxStatus::Failed, 0, false));
        };
        install_callback(&mut solver, self.deadline, None);
        solver.solve();
        let r = read_result(&solver, self.constant, false);
        self.keep_result(&solver, &sub.full_row);
        Some(r)
    }

    fn set_cutoff(&mut self, cutoff: f64) {
        let off = cutoff.is_nan() || cutoff == f64::INFINITY;
        let at = if off {
            f64::INFINITY
        } else {
            cutoff - self.constant
        };
        self.early_stop
            .cutoff
            .store(at.to_bits(), Ordering::Relaxed);
    }

    fn x(&self) -> &[f64] {
        &self.x
    }

    fn z(&self) -> &[f64] {
        &self.z
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Clarabel, Solver};
    use riskcone_dsl::{norm2, AffExpr, Model};

    /// min (x - 0.3)^2 + (k - 1.7)^2 + y  s.t. ||(x, k)|| <= y, k integer in [klo, khi].
    fn model(klo: f64, khi: f64) -> riskcone_dsl::ConeProgram {
        let mut m = Model::new();
        let x = m.add_bounded("x", -2.0, 2.0).unwrap();
        let y = m.add_var("y").unwrap();
        let k = m.add_integer("k", klo, khi).unwrap();
        m.add(norm2(vec![AffExpr::from(x), AffExpr::from(k)]).leq(y))
            .unwrap();
        m.minimize((x - 0.3).square() + (k - 1.7).square() + y);
        m.compile().unwrap()
    }

    fn session(p: &riskcone_dsl::ConeProgram) -> ClarabelSession {
        session_with(p, ClarabelRelaxation::default())
    }

    fn session_with(
        p: &riskcone_dsl::ConeProgram,
        relaxation: ClarabelRelaxation,
    ) -> ClarabelSession {
        let j = p.integers[0];
        let rows = [IntegerBoundRows {
            column: j,
            lower_row: p.bound_rows[j].lower.unwrap(),
            upper_row: p.bound_rows[j].upper.unwrap(),
        }];
        let problem = RelaxationProblem {
            program: p,
            rows: &rows,
            lower: &[0.0],
            upper: &[3.0],
            scales: None,
        };
        relaxation
            .setup(&problem, &SolveOptions::default(), None)
            .unwrap()
    }

    #[test]
    fn a_solve_stops_at_the_cutoff_and_only_there() {
        // The relaxation at k in [0, 3]; its optimum `full` from the Clarabel backend alone.
        let base = model(0.0, 3.0);
        let relaxed = SolveOptions {
            relax_integers: true,
            ..SolveOptions::default()
        };
        let full = Clarabel.solve(&base, &relaxed).unwrap().objective.unwrap();
        let mut s = session(&base);
        let plain = s.solve(&[0.0], &[3.0]);
        assert_eq!(plain.status, RelaxStatus::Solved);
        assert!((plain.objective - full).abs() < 1e-6);
        // A cutoff well below the optimum: the solve stops once its dual objective passes
        // it, with fewer iterations, its last iterates kept.
        s.set_cutoff(full - 1.0);
        let early = s.solve(&[0.0], &[3.0]);
        assert_eq!(early.status, RelaxStatus::AboveCutoff);
        assert!(
            early.iterations < plain.iterations,
            "{} against {}",
            early.iterations,
            plain.iterations
        );
        assert!(s.x().iter().all(|v| v.is_finite()));
        assert!(s.z().iter().any(|&v| v != 0.0));
        // A cutoff above the optimum is never passed; off again, the solve is the plain one.
        s.set_cutoff(full + 1.0);
        assert_eq!(s.solve(&[0.0], &[3.0]).status, RelaxStatus::Solved);
        s.set_cutoff(f64::INFINITY);
        let again = s.solve(&[0.0], &[3.0]);
        assert_eq!(again.status, RelaxStatus::Solved);
        assert_eq!(again.iterations, plain.iterations);
        // Retries never stop early.
        s.set_cutoff(full - 1.0);
        let retried = s.retry(&[0.0], &[3.0], 0).unwrap();
        assert_eq!(retried.status, RelaxStatus::Solved);
    }

    #[test]
    fn updated_bounds_match_a_fresh_solve_of_the_tightened_model() {
        let base = model(0.0, 3.0);
        let mut s = session(&base);
        let relaxed = SolveOptions {
            relax_integers: true,
            ..SolveOptions::default()
        };
        for (lo, hi) in [(0.0, 3.0), (2.0, 3.0), (0.0, 1.0), (1.0, 1.0)] {
            let r = s.solve(&[lo], &[hi]);
            assert_eq!(r.status, RelaxStatus::Solved);
            // Independent reference: the model compiled with these bounds, solved by the
            // Clarabel backend from scratch.
            let fresh = Clarabel.solve(&model(lo, hi), &relaxed).unwrap();
            let want = fresh.objective.unwrap();
            assert!(
                (r.objective - want).abs() < 1e-6,
                "[{lo}, {hi}]: {} vs {want}",
                r.objective
            );
            assert!(r.bound <= r.objective);
            let k = base.integers[0];
            assert!((s.x()[k] - fresh.x[k]).abs() < 1e-5);
        }
    }

    #[test]
    fn a_solve_does_not_depend_on_the_previous_ones() {
        let base = model(0.0, 3.0);
        let mut a = session(&base);
        let first = a.solve(&[2.0], &[2.0]);
        let x_first = a.x().to_vec();
        a.solve(&[0.0], &[1.0]);
        a.solve(&[3.0], &[3.0]);
        let again = a.solve(&[2.0], &[2.0]);
        assert_eq!(first, again);
        assert_eq!(x_first, a.x());
    }

    fn refinement_held(s: &ClarabelSession) -> Vec<bool> {
        let held = s.solvers.iter().map(|m| m.solver.settings());
        held.map(|t| t.iterative_refinement_enable).collect()
    }

    #[test]
    fn clean_solves_stay_unrefined_and_stalls_are_solved_again_then_refine_everything() {
        let base = model(0.0, 3.0);
        let mut s = session(&base);
        for (lo, hi) in [(0.0, 3.0), (2.0, 3.0), (1.0, 1.0)] {
            assert_eq!(s.solve(&[lo], &[hi]).status, RelaxStatus::Solved);
        }
        assert_eq!((s.cheap_solves, s.unsettled, s.refined_solves), (3, 0, 0));
        assert!(!s.refine_all);
        assert_eq!(refinement_held(&s), [false]);

        // Three iterations are too few for this program: every solve stalls at the limit, is
        // solved again with refinement (three more), and counts as unsettled.
        let mut stalling = session(&base);
        stalling.settings.max_iter = 3;
        stalling.refined.max_iter = 3;
        stalling.solvers.clear();
        let window = UNSETTLED_WINDOW as f64 * UNSETTLED_SHARE;
        let switch_at = window.floor() as u64 + 1;
        for k in 1..=switch_at {
            let r = stalling.solve(&[0.0], &[3.0]);
            assert_eq!(r.status, RelaxStatus::Inexact);
            assert_eq!(r.iterations, 6, "a cheap solve and its refined one");
            assert_eq!((stalling.unsettled, stalling.refined_solves), (k, k));
            assert_eq!(stalling.refine_all, k == switch_at, "after {k} stalls");
            assert_eq!(refinement_held(&stalling), [k == switch_at]);
        }
        // From now on one refined solve per node.
        let r = stalling.solve(&[0.0], &[3.0]);
        assert_eq!(r.iterations, 3);
        assert_eq!(stalling.cheap_solves, switch_at);
        assert_eq!(stalling.refined_solves, switch_at + 1);
        assert_eq!(refinement_held(&stalling), [true]);
    }

    #[test]
    fn retries_count_once_per_node_and_the_share_is_counted_over_the_window() {
        let base = model(0.0, 3.0);
        // A retry means branch and bound found the solve unsettled: it counts, once per node.
        let mut s = session(&base);
        for _ in 0..2 {
            s.solve(&[0.0], &[3.0]);
            s.retry(&[0.0], &[3.0], 0);
            s.retry(&[0.0], &[3.0], 1);
        }
        assert_eq!((s.cheap_solves, s.unsettled), (2, 2));
        // A stall already counted is not counted again when branch and bound retries it.
        s.settings.max_iter = 3;
        s.solvers.clear();
        s.solve(&[0.0], &[3.0]);
        s.retry(&[0.0], &[3.0], 0);
        assert_eq!((s.cheap_solves, s.unsettled), (3, 3));

        // Past the window the share is of all cheap solves: 5 % of 200 is 10.
        let mut late = session(&base);
        late.cheap_solves = 200;
        late.unsettled = 9;
        late.note_unsettled();
        assert!(!late.refine_all, "10 of 200 is not more than 5 %");
        late.note_unsettled();
        assert!(late.refine_all, "11 of 200 is");
        assert_eq!(refinement_held(&late), [true]);
    }

    #[test]
    fn the_solver_that_tips_the_share_without_a_stall_keeps_refining() {
        // min x + k, x free: unbounded, which is unsettled but not solved again.
        let mut m = Model::new();
        let x = m.add_var("x").unwrap();
        let k = m.add_integer("k", 0.0, 3.0).unwrap();
        m.minimize(AffExpr::from(x) + AffExpr::from(k));
        let ray = m.compile().unwrap();
        let mut s = session(&ray);
        s.unsettled = (UNSETTLED_WINDOW as f64 * UNSETTLED_SHARE).floor() as u64;
        let r = s.solve(&[0.0], &[3.0]);
        assert_eq!(r.status, RelaxStatus::Unbounded);
        assert!(s.refine_all);
        assert_eq!(
            s.refined_solves, 0,
            "an unboundedness claim is not solved again"
        );
        assert_eq!(refinement_held(&s), [true]);
    }

    #[test]
    fn a_tune_that_refines_refines_every_node_with_its_own_settings() {
        let base = model(0.0, 3.0);
        let tuned = ClarabelRelaxation::tuned(|t| {
            t.iterative_refinement_enable = true;
            t.iterative_refinement_max_iter = 3;
        });
        let mut s = session_with(&base, tuned);
        assert_eq!(s.solve(&[0.0], &[3.0]).status, RelaxStatus::Solved);
        assert_eq!((s.cheap_solves, s.refined_solves), (0, 1));
        assert_eq!(s.refined.iterative_refinement_max_iter, 3);
        assert_eq!(refinement_held(&s), [true]);
    }

    #[test]
    fn infeasible_bounds_are_reported_and_retry_agrees() {
        let base = model(0.0, 3.0);
        let mut s = session(&base);
        // k >= 3 and k <= 2: no point.
        let r = s.solve(&[3.0], &[2.0]);
        assert_eq!(r.status, RelaxStatus::Infeasible);
        for attempt in 0..4 {
            let again = s.retry(&[3.0], &[2.0], attempt).unwrap();
            assert_eq!(again.status, RelaxStatus::Infeasible);
            let ok = s.retry(&[1.0], &[2.0], attempt).unwrap();
            assert_eq!(ok.status, RelaxStatus::Solved);
        }
        assert!(s.retry(&[1.0], &[2.0], 4).is_none());
        assert_eq!(s.x().len(), base.n);
    }
}

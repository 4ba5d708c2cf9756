//! Why is a planner infeasible? The answer in the obstacles' terms.
//!
//! Two questions, two solves:
//! - **Where is room missing?** [`elastic`] is the compiler's elastic variant of the planner's
//!   program ([`Compilation::elastic`](riskcone_dsl::compile::Compilation::elastic)): every
//!   risk cone row gets a nonnegative slack `sigma` on its head
//!   (`mu^T q + c ||L^T q|| <= rhs + sigma`), so that the program is feasible whatever the
//!   obstacles do, and the sum of the slacks is minimised. Face normals are unit vectors in the
//!   plane and `q = [p; 1]`, so a slack is metres of clearance the chosen face lacks at that
//!   step ([`elastic_room`] reports every (obstacle, mode, step, face) with a nonzero slack).
//!   The variant keeps the planner's presolve: the faces presolve dropped cannot hold anywhere
//!   the ego can be, so the minimum is over the faces that can (compiling without presolve
//!   would add those faces' binaries and, measured on a stalled-vehicle scene, turn a 1 s
//!   elastic solve into one that does not close its gap in 20 s).
//! - **Which eps would do?** Feasibility only grows with eps (every `Gamma` decreases in it),
//!   so [`smallest_feasible_eps`] bisects on `log eps` between the requested eps and
//!   [`EPS_CEILING`], rebuilding the planner and solving its feasibility problem (zero
//!   objective) each time, within a bounded number of solves; "no eps < 0.5 suffices" when the
//!   planner is infeasible even at the ceiling.
//!
//! [`diagnose`] does both when the planner is infeasible at the requested eps.
//!
//! ```no_run
//! use riskcone::planners::diagnose::{diagnose, DiagnoseOptions};
//! use riskcone::planners::{Method, PlannerOptions};
//! use riskcone::scene::Scene;
//! use riskcone_planning::FaceConvention;
//! let scene = Scene::load(Scene::scene1_path()).unwrap();
//! let options = PlannerOptions { faces: FaceConvention::Footprint, ..Default::default() };
//! let d = diagnose(&scene, Method::Mta, &options, &DiagnoseOptions::default()).unwrap();
//! for b in &d.blocking {
//!     println!("obstacle {} mode {} step {}: {:.3} m missing", b.obstacle, b.mode, b.step, b.room_m);
//! }
//! println!("{}", d.eps_verdict);
//! ```

use std::time::Instant;

use riskcone_backends::{SolveOptions, Solver, Status};
use riskcone_dsl::program::CscMatrix;
use riskcone_dsl::ConeProgram;
use serde::{Deserialize, Serialize};

use super::{default_solver, Method, Planner, PlannerError, PlannerOptions};
use crate::scene::Scene;

/// The largest eps the search tries: the cone reformulation needs eps < 0.5.
pub const EPS_CEILING: f64 = 0.499;

/// `x` with four significant digits (eps spans orders of magnitude).
fn sig(x: f64) -> String {
    let digits = (3 - x.abs().log10().floor() as i32).max(0) as usize;
    format!("{x:.digits$}")
}

pub use riskcone_dsl::compile::{ElasticProgram, ElasticSlack};

/// The elastic variant of `planner`'s program (see the module documentation): its columns
/// first, then one slack per risk cone row; the objective is the sum of the slacks.
///
/// Errors: the compiler's (the planner compiled once, so none in practice).
pub fn elastic(planner: &super::Planner) -> Result<ElasticProgram, PlannerError> {
    Ok(planner.compilation.elastic()?)
}

/// The feasibility problem of `program`: the same constraints, objective zero (any feasible
/// point is optimal, so branch and bound stops at its first incumbent).
pub fn feasibility_program(program: &ConeProgram) -> ConeProgram {
    let mut out = program.clone();
    out.p = CscMatrix::zeros(program.n, program.n);
    out.q = vec![0.0; program.n];
    out.objective_constant = 0.0;
    out.objective_sign = 1.0;
    out
}

/// Settings of [`diagnose`].
#[derive(Debug, Clone, PartialEq)]
pub struct DiagnoseOptions {
    /// Most feasibility solves of the eps search (default 12).
    pub max_solves: usize,
    /// The search stops when the bracket `[infeasible, feasible]` has ratio at most
    /// `1 + rel_tol` (default 0.02).
    pub rel_tol: f64,
    /// A slack above this (metres) is reported (default 1e-5).
    pub room_tol: f64,
    /// Options of every solve (default gap 1e-6, 30 s).
    pub solve: SolveOptions,
}

impl Default for DiagnoseOptions {
    fn default() -> Self {
        Self {
            max_solves: 12,
            rel_tol: 0.02,
            room_tol: 1e-5,
            solve: super::default_solve_options(1e-6, Some(30.0)),
        }
    }
}

/// One (obstacle, mode, step) that lacks room at the requested risk.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Blocking {
    /// Obstacle index.
    pub obstacle: usize,
    /// Mode index (0 when unimodal).
    pub mode: usize,
    /// Time step.
    pub step: usize,
    /// The face the elastic plan leans on.
    pub face: Option<usize>,
    /// Metres of clearance that face lacks (the slack).
    pub room_m: f64,
}

/// The elastic solve of a planner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Room {
    /// The solver's status on the elastic program.
    pub status: Status,
    /// The least total room missing, metres (None without a point).
    pub total_m: Option<f64>,
    /// The solver's lower bound on it (the answer is exact when it meets `total_m`).
    pub bound_m: Option<f64>,
    /// Every slack above the tolerance on a face the elastic plan enforces (its binary is 1,
    /// or it has none), largest first.
    pub blocking: Vec<Blocking>,
    /// Slack on rows whose binary is 0: the face is switched off, yet its Big-M is too small
    /// to relax it (a user or capped M below the row's range at the plan; e.g. the
    /// n-dimensional mean bound in world coordinates, whose rows exceed the scene's M = 200).
    /// Counted in `total_m`, not in `blocking`.
    pub big_m_shortfall_m: f64,
    /// Rows with such slack.
    pub big_m_shortfall_rows: usize,
    /// Seconds in the solver.
    pub solve_time_s: f64,
}

/// The result of [`smallest_feasible_eps`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpsSearch {
    /// The smallest eps found at which the planner is feasible (None when none below 0.5 is,
    /// or the search could not decide).
    pub min_eps: Option<f64>,
    /// The largest eps known infeasible (the requested one, or one the search proved).
    pub max_infeasible_eps: Option<f64>,
    /// Feasibility solves made.
    pub solves: usize,
    /// In words: `eps >= 0.07120 suffices (0.07010 does not)`, `no eps < 0.5 suffices`, ...
    pub verdict: String,
}

/// What [`diagnose`] finds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Diagnosis {
    /// The paper's name of the method.
    pub method: String,
    /// The requested joint risk.
    pub eps: f64,
    /// The planner's status at the requested eps.
    pub status: Status,
    /// Whether it has a plan there (then nothing else is computed).
    pub feasible: bool,
    /// The elastic solve (None when feasible).
    pub room: Option<Room>,
    /// Shortcut to `room.blocking`.
    pub blocking: Vec<Blocking>,
    /// The eps search (None when feasible).
    pub eps_search: Option<EpsSearch>,
    /// Shortcut to `eps_search.verdict`, or "feasible at the requested eps".
    pub eps_verdict: String,
    /// Seconds in total.
    pub time_s: f64,
}

/// Solves the elastic copy of `planner`'s program and reports the room missing per
/// (obstacle, mode, step).
///
/// Errors: the backend cannot run.
pub fn elastic_room(
    planner: &super::Planner,
    backend: &dyn Solver,
    options: &SolveOptions,
    room_tol: f64,
) -> Result<Room, PlannerError> {
    let el = elastic(planner)?;
    let mut opts = options.clone();
    opts.initial_solution = None;
    let sol = backend.solve(&el.program, &opts)?;
    let mut blocking = Vec::new();
    let (mut shortfall, mut shortfall_rows) = (0.0, 0);
    let usable = sol.is_usable();
    // The binary that switches each Big-M row.
    let mut switch = std::collections::HashMap::new();
    // (A convex-hull face's rows hold trivially when its binary is 0: no Big-M to be short.)
    for g in el
        .program
        .groups
        .iter()
        .filter(|g| g.disjunction == riskcone_dsl::Disjunction::BigM)
    {
        for (rows, &var) in g.rows.iter().zip(&g.vars) {
            for &r in rows {
                switch.insert(r, var);
            }
        }
    }
    if usable {
        for s in &el.slacks {
            let v = sol.x[s.column];
            let off = switch.get(&s.head_row).is_some_and(|&z| sol.x[z] < 0.5);
            if v > room_tol && off {
                shortfall += v;
                shortfall_rows += 1;
            } else if v > room_tol {
                blocking.push(Blocking {
                    obstacle: s.tags.obstacle.unwrap_or(0),
                    mode: s.tags.mode.unwrap_or(0),
                    step: s.tags.step.unwrap_or(0),
                    face: s.tags.face,
                    room_m: v,
                });
            }
        }
        blocking.sort_by(|a, b| b.room_m.total_cmp(&a.room_m));
    }
    Ok(Room {
        status: sol.status,
        total_m: sol.usable_objective(),
        bound_m: sol.bound,
        blocking,
        big_m_shortfall_m: shortfall,
        big_m_shortfall_rows: shortfall_rows,
        solve_time_s: sol.stats.solve_time_s,
    })
}

/// Whether `method` on `scene` with joint risk `eps` has a feasible plan: `Some(true)` with a
/// point, `Some(false)` when proved infeasible, None when a limit stopped the solve first.
///
/// Errors: eps outside (0, 0.5) and the errors of [`PlannerBuilder::build`](super::PlannerBuilder::build).
pub fn feasible_at(
    scene: &Scene,
    method: Method,
    options: &PlannerOptions,
    eps: f64,
    backend: &dyn Solver,
    solve: &SolveOptions,
) -> Result<Option<bool>, PlannerError> {
    let mut scene = scene.clone();
    scene.risk.epsilon = eps;
    let planner = Planner::builder(&scene, method).options(options).build()?;
    let sol = backend.solve(&feasibility_program(&planner.program), solve)?;
    Ok(match sol.status {
        Status::Infeasible => Some(false),
        _ if sol.has_point() => Some(true),
        _ => None,
    })
}

/// The smallest joint eps in `[requested, EPS_CEILING]` at which `method` on `scene` is
/// feasible, by bisection on `log eps` (feasibility is monotone in eps), assuming the
/// requested `scene.risk.epsilon` is infeasible. At most `opts.max_solves` solves.
///
/// Errors: the scenario method (no risk level), bad settings, and those of [`feasible_at`].
pub fn smallest_feasible_eps(
    scene: &Scene,
    method: Method,
    options: &PlannerOptions,
    opts: &DiagnoseOptions,
) -> Result<EpsSearch, PlannerError> {
    if method.kind().is_none() {
        return Err(PlannerError::Allocation(
            "the scenario planner has no risk level to search over".into(),
        ));
    }
    if !(opts.rel_tol > 0.0 && opts.rel_tol.is_finite()) || opts.max_solves == 0 {
        return Err(PlannerError::Allocation(format!(
            "the eps search needs rel_tol > 0 (got {}) and max_solves >= 1 (got {})",
            opts.rel_tol, opts.max_solves
        )));
    }
    let backend = default_solver();
    let mut lo = scene.risk.epsilon;
    let mut solves = 1;
    let undecided = |lo: f64, hi: Option<f64>, solves: usize, why: &str| EpsSearch {
        min_eps: hi,
        max_infeasible_eps: Some(lo),
        solves,
        verdict: match hi {
            Some(h) => format!("eps >= {} suffices, {} does not; {why}", sig(h), sig(lo)),
            None => format!("undecided: {why}"),
        },
    };
    let mut hi = match feasible_at(scene, method, options, EPS_CEILING, &*backend, &opts.solve)? {
        Some(true) => EPS_CEILING,
        Some(false) => {
            return Ok(EpsSearch {
                min_eps: None,
                max_infeasible_eps: Some(EPS_CEILING),
                solves,
                verdict: format!("no eps < 0.5 suffices (infeasible at eps = {EPS_CEILING})"),
            })
        }
        None => {
            return Ok(undecided(
                lo,
                None,
                solves,
                &format!("the solve at eps = {EPS_CEILING} hit a limit"),
            ))
        }
    };
    while hi / lo > 1.0 + opts.rel_tol {
        if solves >= opts.max_solves {
            return Ok(undecided(lo, Some(hi), solves, "solve budget used up"));
        }
        let mid = (lo * hi).sqrt();
        solves += 1;
        match feasible_at(scene, method, options, mid, &*backend, &opts.solve)? {
            Some(true) => hi = mid,
            Some(false) => lo = mid,
            None => {
                return Ok(undecided(
                    lo,
                    Some(hi),
                    solves,
                    &format!("the solve at eps = {} hit a limit", sig(mid)),
                ))
            }
        }
    }
    Ok(EpsSearch {
        min_eps: Some(hi),
        max_infeasible_eps: Some(lo),
        solves,
        verdict: format!("eps >= {} suffices ({} does not)", sig(hi), sig(lo)),
    })
}

/// Builds and solves `method` on `scene`; when it is infeasible, finds where room is missing
/// ([`elastic_room`]) and the smallest eps that would do ([`smallest_feasible_eps`], not for the
/// scenario planner).
///
/// Errors: bad settings and the errors of [`PlannerBuilder::build`](super::PlannerBuilder::build), the backend and the search.
pub fn diagnose(
    scene: &Scene,
    method: Method,
    options: &PlannerOptions,
    opts: &DiagnoseOptions,
) -> Result<Diagnosis, PlannerError> {
    let start = Instant::now();
    let planner = Planner::builder(scene, method).options(options).build()?;
    let result = super::solve(&planner, &*default_solver(), &opts.solve)?;
    diagnose_planner(scene, &planner, &result, opts, start)
}

/// [`diagnose`] for a planner already built and solved (`result`); `start` is when the caller
/// started (for `time_s`). The command line uses it after its own solve.
///
/// Errors: those of [`diagnose`].
pub fn diagnose_planner(
    scene: &Scene,
    planner: &super::Planner,
    result: &super::PlanResult,
    opts: &DiagnoseOptions,
    start: Instant,
) -> Result<Diagnosis, PlannerError> {
    let method = planner.method;
    let feasible = result.cost.is_some();
    let mut d = Diagnosis {
        method: method.paper_name().to_string(),
        eps: scene.risk.epsilon,
        status: result.status,
        feasible,
        room: None,
        blocking: Vec::new(),
        eps_search: None,
        eps_verdict: "feasible at the requested eps".into(),
        time_s: 0.0,
    };
    if feasible {
        d.time_s = start.elapsed().as_secs_f64();
        return Ok(d);
    }
    let backend = default_solver();
    let room = elastic_room(planner, &*backend, &opts.solve, opts.room_tol)?;
    d.blocking = room.blocking.clone();
    d.room = Some(room);
    if result.status != Status::Infeasible {
        d.eps_verdict = format!(
            "not searched: the solve at the requested eps ended '{}' without proving \
             infeasibility",
            result.status
        );
    } else if method.kind().is_none() {
        d.eps_verdict = "not searched: the scenario planner has no risk level".into();
    } else {
        let search = smallest_feasible_eps(scene, method, &planner.options, opts)?;
        d.eps_verdict = search.verdict.clone();
        d.eps_search = Some(search);
    }
    d.time_s = start.elapsed().as_secs_f64();
    Ok(d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use riskcone_dsl::compile::{reachability::IntervalBounds, Compilation};
    use riskcone_dsl::risk::{Delta, RiskSpec};
    use riskcone_dsl::uncertainty::Gaussian;
    use riskcone_dsl::{Model, VecExpr};

    #[test]
    fn four_significant_digits() {
        assert_eq!(sig(0.000912345), "0.0009123");
        assert_eq!(sig(0.0712), "0.07120");
        assert_eq!(sig(0.499), "0.4990");
    }

    #[test]
    fn elastic_slack_is_the_missing_room() {
        // x in [0, 1] and P(x >= 3 + w) >= 0.95 with w ~ N(0, 0.5^2): written as
        // delta^T (x, 1) <= 0 with delta = (-1, 3 + w). It needs x >= 3 + 1.6449 * 0.5, so
        // the room missing at x = 1 is 2 + 0.5 * 1.6448536269514722 (scipy norm.isf(0.05)).
        let mut m = Model::new();
        let x = m.add_bounded("x", 0.0, 1.0).unwrap();
        let q = VecExpr::from(vec![x.into(), 1.0.into()]);
        let delta = Delta::Gaussian(
            Gaussian::new(
                nalgebra::dvector![-1.0, 3.0],
                nalgebra::dmatrix![0.0, 0.0; 0.0, 0.25],
            )
            .unwrap(),
        );
        m.add_risk("right of the wall", q, delta, RiskSpec::chance(0.05))
            .unwrap();
        m.minimize(x);
        let compilation = Compilation::new(m, &IntervalBounds).unwrap();
        let program = compilation.program().clone();
        let el = compilation.elastic().unwrap();
        assert_eq!(el.slacks.len(), 1);
        el.program.check().unwrap();
        let sol = riskcone_backends::Clarabel
            .solve(&el.program, &SolveOptions::default())
            .unwrap();
        assert_eq!(sol.status, Status::Optimal);
        let want = 2.0 + 0.5 * 1.6448536269514722;
        let got = sol.x[el.slacks[0].column];
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
        // The original program is infeasible.
        let sol = riskcone_backends::Clarabel
            .solve(&program, &SolveOptions::default())
            .unwrap();
        assert_eq!(sol.status, Status::Infeasible);
    }
}

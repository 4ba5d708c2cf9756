//! The Clarabel backend for continuous cone programs.
//!
//! Given integer variables it returns [`SolverError::IntegersNotSupported`], or solves the
//! continuous relaxation when [`SolveOptions::relax_integers`] is set; it never panics on a
//! well-formed program and checks the program's structure first.
//!
//! Nothing Clarabel says is passed on unchecked (see [`certificate`](crate::certificate)):
//! - [`Status::Optimal`] only for a point that passes the point check on the program as given,
//!   with a bound from Clarabel's dual point (certified over the box that bound propagation
//!   proves, or, at full accuracy, the smaller of Clarabel's primal and dual objectives; not
//!   on a program whose entries of `A` span more than
//!   1e8 (`BADLY_SCALED`, as in branch and bound) within a row or column, where only the
//!   certified bound counts);
//! - [`Status::Infeasible`] only with a Farkas certificate that passes
//!   [`crate::certificate::certifies_infeasible`], or when bound
//!   propagation proves it;
//! - [`Status::Unbounded`] only with a checked improving ray and a checked feasible point;
//! - a reduced-accuracy stop ("almost solved") is [`Status::AlmostOptimal`] unless the checks
//!   prove it optimal anyway, the iteration limit [`Status::IterationLimit`].
//!
//! Continuous columns in extreme units are solved in units near 1 ([`scaling`](crate::scaling):
//! `x_j = s_j y_j`, `s_j` a power of two), and the point or ray mapped back before any check;
//! a ray that fails in the user's units is checked in the scaled ones.
//!
//! A result that fails its check is solved again with other settings (tighter tolerances; no
//! equilibration; shorter steps with more iterations; stronger regularisation); when none
//! passes, the answer is [`Status::NumericalError`] (with the best checked point, if any).
//! A program without variables is decided without a solve.

use crate::bnb::prepare::{line_range, BADLY_SCALED};
use crate::bnb::propagate::proven_box;
use crate::certificate::{
    certifies_infeasible, dual_bound, improving_ray, point_violation, repair_ray, VariableBox,
    ALMOST_FEASIBILITY_TOL, FEASIBILITY_TOL,
};
use crate::error::SolverError;
use crate::scaling::{column_scales, repair_ray_in_units, scaled_program, unscale};
use crate::solution::{Solution, SolveStats, Status};
use crate::solver::{Capabilities, SolveOptions, Solver};
use clarabel::algebra::CscMatrix as ClCsc;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use riskcone_dsl::{Cone, ConeProgram, CscMatrix};
use std::time::Instant;

/// The Clarabel interior-point solver (continuous programs).
#[derive(Clone, Copy, Debug, Default)]
pub struct Clarabel;

/// Convert riskcone's CSC matrix to Clarabel's.
pub fn to_clarabel_csc(m: &CscMatrix) -> ClCsc<f64> {
    ClCsc::new(
        m.m,
        m.n,
        m.colptr.clone(),
        m.rowval.clone(),
        m.nzval.clone(),
    )
}

/// Convert the cone list to Clarabel's: each [`Cone`] kind is the Clarabel cone of the same
/// name, with the same row order and scaling (see [`riskcone_dsl::cones`]).
///
/// # Errors
/// [`SolverError::InvalidProgram`] for a cone whose parameters [`Cone::validate`] refuses (a
/// power cone's `alpha` outside `(0, 1)`), and for a PSD cone when this crate is built without
/// its `sdp` feature (Clarabel's SDP support needs BLAS and LAPACK).
pub fn to_clarabel_cones(cones: &[Cone]) -> Result<Vec<SupportedConeT<f64>>, SolverError> {
    cones
        .iter()
        .enumerate()
        .map(|(k, c)| {
            c.validate()
                .map_err(|e| SolverError::InvalidProgram(format!("cone {k}: {e}")))?;
            Ok(match *c {
                Cone::Zero(d) => SupportedConeT::ZeroConeT(d),
                Cone::Nonnegative(d) => SupportedConeT::NonnegativeConeT(d),
                Cone::SecondOrder(d) => SupportedConeT::SecondOrderConeT(d),
                Cone::Exponential => SupportedConeT::ExponentialConeT(),
                Cone::Power(alpha) => SupportedConeT::PowerConeT(alpha),
                #[cfg(feature = "sdp")]
                Cone::PsdTriangle(n) => SupportedConeT::PSDTriangleConeT(n),
                #[cfg(not(feature = "sdp"))]
                Cone::PsdTriangle(n) => {
                    return Err(SolverError::InvalidProgram(format!(
                        "cone {k} is a {n} x {n} PSD cone, and riskcone-backends was built \
                         without its `sdp` feature (Clarabel's SDP support, with BLAS and \
                         LAPACK from riskcone-lapack)"
                    )))
                }
            })
        })
        .collect()
}

/// Clarabel settings from the common options. `presolve` is off when the caller will update
/// `b` in place (Clarabel forbids updates after presolve).
pub fn clarabel_settings(
    options: &SolveOptions,
    allow_presolve: bool,
) -> Result<DefaultSettings<f64>, SolverError> {
    let mut builder = DefaultSettingsBuilder::default();
    builder
        .verbose(options.verbose)
        .presolve_enable(allow_presolve)
        .input_sparse_dropzeros(false)
        .tol_feas(options.feas_tol)
        .tol_gap_abs(options.feas_tol)
        .tol_gap_rel(options.feas_tol);
    if let Some(t) = options.time_limit {
        builder.time_limit(t);
    }
    builder
        .build()
        .map_err(|e| SolverError::InvalidOptions(e.to_string()))
}

/// Tolerance of the polishing solve (feasibility and gap), tried first when a point fails
/// its check.
pub const POLISH_TOL: f64 = 1e-11;

/// The settings tried, in order, after a result that fails its check: tighter tolerances
/// ([`POLISH_TOL`], more iterations), no equilibration (which rescues most stalls on small
/// degenerate programs), shorter steps with more iterations, and stronger static
/// regularisation (contradictory equality rows). Each keeps `base`'s presolve choice.
pub fn retry_settings(base: &DefaultSettings<f64>) -> [DefaultSettings<f64>; 4] {
    let mut tight = base.clone();
    tight.tol_feas = POLISH_TOL.min(base.tol_feas);
    tight.tol_gap_abs = POLISH_TOL.min(base.tol_gap_abs);
    tight.tol_gap_rel = POLISH_TOL.min(base.tol_gap_rel);
    tight.max_iter = base.max_iter.max(400);
    let mut plain = base.clone();
    plain.equilibrate_enable = false;
    let mut short = base.clone();
    short.max_step_fraction = 0.9;
    short.max_iter = 500;
    let mut regularised = base.clone();
    regularised.static_regularization_constant = 1e-6;
    [tight, plain, short, regularised]
}

/// Map Clarabel's status to ours, honestly: reduced accuracy and the iteration limit are
/// statuses of their own; the flag says the status came at reduced accuracy.
pub fn map_status(s: SolverStatus) -> (Status, bool) {
    match s {
        SolverStatus::Solved => (Status::Optimal, false),
        SolverStatus::AlmostSolved => (Status::AlmostOptimal, true),
        SolverStatus::PrimalInfeasible => (Status::Infeasible, false),
        SolverStatus::AlmostPrimalInfeasible => (Status::Infeasible, true),
        SolverStatus::DualInfeasible => (Status::Unbounded, false),
        SolverStatus::AlmostDualInfeasible => (Status::Unbounded, true),
        SolverStatus::MaxTime | SolverStatus::CallbackTerminated => (Status::TimeLimit, false),
        SolverStatus::MaxIterations => (Status::IterationLimit, false),
        SolverStatus::NumericalError
        | SolverStatus::InsufficientProgress
        | SolverStatus::Unsolved => (Status::NumericalError, false),
    }
}

/// Check the program's structure before handing it to a solver.
pub fn check_program(program: &ConeProgram) -> Result<(), SolverError> {
    program.check().map_err(SolverError::InvalidProgram)
}

fn backend_error(message: impl std::fmt::Display) -> SolverError {
    SolverError::Backend {
        backend: "Clarabel",
        message: message.to_string(),
    }
}

/// A program without variables: `s = b` must lie in `K`, checked like a point.
pub(crate) fn without_variables(program: &ConeProgram, stats: SolveStats) -> Solution {
    let objective = program.objective_value(&[]);
    if point_violation(program, &[]).relative <= FEASIBILITY_TOL && objective.is_finite() {
        Solution {
            status: Status::Optimal,
            objective: Some(objective),
            bound: Some(objective),
            gap: Some(0.0),
            x: Vec::new(),
            ray: Vec::new(),
            stats,
        }
    } else {
        Solution::without_point(Status::Infeasible, stats)
    }
}

/// What one Clarabel run proved, after the checks.
enum Verdict {
    /// A checked point with its objective (user's sense) and proven bound (user's sense).
    Point {
        status: Status,
        objective: f64,
        bound: Option<f64>,
        x: Vec<f64>,
    },
    Infeasible,
    /// A checked improving ray (a feasible point is still to be found).
    Ray(Vec<f64>),
    TimeLimit(Option<(f64, Vec<f64>)>),
    /// Nothing usable.
    Nothing,
}

impl Verdict {
    /// True when no other settings can do better.
    fn is_final(&self) -> bool {
        matches!(
            self,
            Verdict::Point {
                status: Status::Optimal,
                ..
            } | Verdict::Infeasible
                | Verdict::Ray(_)
                | Verdict::TimeLimit(_)
        )
    }
}

/// What a checked solve is for.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// The user's program.
    Program,
    /// A feasible point of the user's program (after a ray was found).
    Feasibility,
    /// The recession problem of [`repair_ray`] (no ray is repaired within it).
    Recession,
}

/// Read and check a finished Clarabel solve of `program`, whose point (or ray) in the user's
/// units is `x` (Clarabel's own times the column `scales`, when the columns were scaled).
fn verdict(
    program: &ConeProgram,
    solver: &DefaultSolver<f64>,
    x: &[f64],
    scales: Option<&[f64]>,
    bounds: &VariableBox<'_>,
    options: &SolveOptions,
    mode: Mode,
) -> Verdict {
    let sol = &solver.solution;
    let sign = program.objective_sign;
    let checked_point = |x: &[f64], tol: f64| -> Option<f64> {
        let v = point_violation(program, x);
        let objective = program.objective_value(x);
        (v.relative <= tol && objective.is_finite()).then_some(objective)
    };
    match sol.status {
        SolverStatus::Solved
        | SolverStatus::AlmostSolved
        | SolverStatus::MaxIterations
        | SolverStatus::InsufficientProgress
        | SolverStatus::NumericalError => {
            let x = x.to_vec();
            // On a badly scaled program a `Solved` claim counts only as far as the certified
            // bound of its dual point confirms it, as in branch and bound (`Prepared::
            // badly_scaled`): next to a 1e15 entry Clarabel called a feasible point 0.05 off
            // the optimum `Solved`. The feasibility and recession problems only need a point.
            let full = sol.status == SolverStatus::Solved
                && (mode != Mode::Program || line_range(program, scales, 0..0) <= BADLY_SCALED);
            let certified = dual_bound(program, &x, &sol.z, bounds);
            // At full accuracy Clarabel's own objectives are trusted to its gap tolerance.
            let trusted = if full {
                (sol.obj_val.min(sol.obj_val_dual) + program.objective_constant).max(certified)
            } else {
                certified
            };
            let bound = trusted.is_finite().then_some(sign * trusted);
            let Some(objective) = checked_point(&x, FEASIBILITY_TOL) else {
                return match checked_point(&x, ALMOST_FEASIBILITY_TOL) {
                    Some(objective) => Verdict::Point {
                        status: Status::AlmostOptimal,
                        objective,
                        bound,
                        x,
                    },
                    None => Verdict::Nothing,
                };
            };
            let stored = sign * objective;
            // Optimal at full accuracy (Clarabel's objectives trusted to its tolerances), or
            // when the certified bound meets the gap whatever Clarabel's status.
            let allowed = options
                .abs_gap
                .max(options.rel_gap * stored.abs().max(1e-10))
                .max(10.0 * options.feas_tol * stored.abs().max(1.0));
            let status = if full || (certified.is_finite() && stored - certified <= allowed) {
                Status::Optimal
            } else if sol.status == SolverStatus::MaxIterations {
                Status::IterationLimit
            } else {
                Status::AlmostOptimal
            };
            Verdict::Point {
                status,
                objective,
                bound,
                x,
            }
        }
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            if certifies_infeasible(program, &sol.z, bounds) {
                Verdict::Infeasible
            } else {
                Verdict::Nothing
            }
        }
        SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => {
            let ray = match mode {
                // In the user's units, then in the scaled ones (a column in tiny units swamps
                // the others there).
                Mode::Program => repair_ray(program, x, &[], bounds, options)
                    .or_else(|| repair_ray_in_units(program, x, &[], bounds, options, scales?)),
                Mode::Feasibility | Mode::Recession => improving_ray(program, x, &[], bounds),
            };
            match ray {
                Some(d) => Verdict::Ray(d),
                None => Verdict::Nothing,
            }
        }
        SolverStatus::MaxTime | SolverStatus::CallbackTerminated => {
            Verdict::TimeLimit(checked_point(x, FEASIBILITY_TOL).map(|o| (o, x.to_vec())))
        }
        SolverStatus::Unsolved => Verdict::Nothing,
    }
}

/// Solve the recession problem of
/// [`repair_ray`](crate::certificate::repair_ray) with the checks of the module docs.
pub(crate) fn solve_recession(
    program: &ConeProgram,
    options: &SolveOptions,
) -> Result<Solution, SolverError> {
    solve_checked(program, options, Instant::now(), Mode::Recession)
}

/// Solve `program` (continuous; integrality ignored) with Clarabel and the checks of the
/// module docs.
fn solve_checked(
    program: &ConeProgram,
    options: &SolveOptions,
    start: Instant,
    mode: Mode,
) -> Result<Solution, SolverError> {
    let mut stats = SolveStats {
        nodes: 1,
        ..SolveStats::default()
    };
    if program.n == 0 {
        stats.solve_time_s = start.elapsed().as_secs_f64();
        return Ok(without_variables(program, stats));
    }
    let integer = vec![false; program.n];
    let free_lo = vec![f64::NEG_INFINITY; program.n];
    let free_hi = vec![f64::INFINITY; program.n];
    let (lower, upper) = match proven_box(program, &integer, &free_lo, &free_hi) {
        Ok(b) => b,
        Err(_) => {
            stats.solve_time_s = start.elapsed().as_secs_f64();
            return Ok(Solution::without_point(Status::Infeasible, stats));
        }
    };
    let bounds = VariableBox {
        lower: &lower,
        upper: &upper,
    };
    let base = clarabel_settings(options, true)?;
    // Continuous columns in extreme units are solved in units near 1 (`scaling`); integrality
    // is ignored here, so every column may be scaled.
    let scales = column_scales(program, &integer);
    let scaled = scales.as_ref().map(|s| scaled_program(program, s));
    let data = scaled.as_ref().unwrap_or(program);
    let p = to_clarabel_csc(&data.p);
    let a = to_clarabel_csc(&data.a);
    let cones = to_clarabel_cones(&program.cones)?;
    let mut best: Option<Verdict> = None;
    let mut attempts = vec![base.clone()];
    attempts.extend(retry_settings(&base));
    for (i, mut settings) in attempts.into_iter().enumerate() {
        if i > 0 {
            settings.verbose = false;
        }
        if let Some(t) = options.time_limit {
            let left = t - start.elapsed().as_secs_f64();
            if left <= 0.0 {
                break;
            }
            settings.time_limit = left;
        }
        let mut solver = DefaultSolver::new(&p, &data.q, &a, &program.b, &cones, settings)
            .map_err(backend_error)?;
        solver.solve();
        let mut x = solver.solution.x.clone();
        if let Some(s) = &scales {
            unscale(&mut x, s);
        }
        stats.iterations += u64::from(solver.solution.iterations);
        stats.relaxations += 1;
        stats.reduced_accuracy |= map_status(solver.solution.status).1;
        let v = verdict(
            program,
            &solver,
            &x,
            scales.as_deref(),
            &bounds,
            options,
            mode,
        );
        let done = v.is_final();
        best = Some(match best.take() {
            // A point is better than nothing; among points, the first (least perturbed
            // settings) unless the new one is optimal.
            Some(old @ Verdict::Point { .. }) if !done => old,
            _ => v,
        });
        if done {
            break;
        }
    }
    stats.solve_time_s = start.elapsed().as_secs_f64();
    let sign = program.objective_sign;
    Ok(match best.unwrap_or(Verdict::Nothing) {
        Verdict::Point {
            status,
            objective,
            bound,
            x,
        } => Solution {
            status,
            objective: Some(objective),
            bound,
            gap: bound.map(|b| crate::bnb::mip_gap(sign * objective, sign * b)),
            x,
            ray: Vec::new(),
            stats,
        },
        Verdict::Infeasible => Solution::without_point(Status::Infeasible, stats),
        Verdict::Ray(ray) if mode == Mode::Program => {
            // Unbounded exactly when some point is feasible: look for one without the
            // objective.
            let mut plain = program.clone();
            plain.q.iter_mut().for_each(|v| *v = 0.0);
            plain.p = CscMatrix::zeros(program.n, program.n);
            plain.objective_constant = 0.0;
            let found = solve_checked(&plain, options, start, Mode::Feasibility)?;
            let mut stats = SolveStats {
                iterations: stats.iterations + found.stats.iterations,
                relaxations: stats.relaxations + found.stats.relaxations,
                solve_time_s: start.elapsed().as_secs_f64(),
                ..stats
            };
            stats.reduced_accuracy |= found.stats.reduced_accuracy;
            match found.status {
                Status::Optimal => Solution {
                    status: Status::Unbounded,
                    ray,
                    x: found.x,
                    ..Solution::without_point(Status::Unbounded, stats)
                },
                Status::Infeasible => Solution::without_point(Status::Infeasible, stats),
                Status::TimeLimit => Solution::without_point(Status::TimeLimit, stats),
                _ => Solution::without_point(Status::NumericalError, stats),
            }
        }
        // A zero objective has no improving ray: Clarabel's claim was wrong.
        Verdict::Ray(_) | Verdict::Nothing => {
            Solution::without_point(Status::NumericalError, stats)
        }
        Verdict::TimeLimit(point) => match point {
            Some((objective, x)) => Solution {
                status: Status::TimeLimit,
                objective: Some(objective),
                x,
                ..Solution::without_point(Status::TimeLimit, stats)
            },
            None => Solution::without_point(Status::TimeLimit, stats),
        },
    })
}

impl Solver for Clarabel {
    fn name(&self) -> &'static str {
        "Clarabel"
    }

    fn capabilities(&self) -> Capabilities {
        Capabilities {
            integers: false,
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
        options.validate()?;
        check_program(program)?;
        if program.has_integers() && !options.relax_integers {
            return Err(SolverError::IntegersNotSupported {
                backend: self.name(),
                count: program.integers.len(),
            });
        }
        solve_checked(program, options, Instant::now(), Mode::Program)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use riskcone_dsl::{norm2, AffExpr, Model};

    #[test]
    fn a_program_without_variables_is_decided_without_a_solve() {
        // Model::new().compile() used to reach Clarabel with empty matrices and panic.
        let p = Model::new().compile().unwrap();
        let sol = Clarabel.solve(&p, &SolveOptions::default()).unwrap();
        assert_eq!(sol.status, Status::Optimal);
        assert_eq!(sol.objective, Some(0.0));
        let mut infeasible = p.clone();
        infeasible.b = vec![-1.0];
        infeasible.a = CscMatrix::zeros(1, 0);
        infeasible.cones = vec![Cone::Nonnegative(1)];
        infeasible.rows = vec![riskcone_dsl::RowOrigin {
            statement: 0,
            index: 0,
            tags: Default::default(),
        }];
        let sol = Clarabel
            .solve(&infeasible, &SolveOptions::default())
            .unwrap();
        assert_eq!(sol.status, Status::Infeasible);
    }

    #[test]
    fn optimal_points_pass_the_check_and_bounds_lie_below() {
        // min (x - 3)^2 + y s.t. |x| <= y, x in [-5, 5]: 2.75 at x = 2.5 (by hand).
        let mut m = Model::new();
        let x = m.add_bounded("x", -5.0, 5.0).unwrap();
        let y = m.add_var("y").unwrap();
        m.add(norm2(vec![AffExpr::from(x)]).leq(y)).unwrap();
        m.minimize((x - 3.0).square() + y);
        let p = m.compile().unwrap();
        let sol = Clarabel.solve(&p, &SolveOptions::default()).unwrap();
        assert_eq!(sol.status, Status::Optimal);
        assert!((sol.objective.unwrap() - 2.75).abs() < 1e-6);
        assert!(sol.bound.unwrap() <= 2.75 + 1e-9);
        assert!(p.relative_violation(&sol.x).relative <= FEASIBILITY_TOL);
    }

    #[test]
    fn unbounded_comes_with_a_point_and_a_ray_and_infeasible_is_certified() {
        let mut m = Model::new();
        let x = m.add_var("x").unwrap();
        let y = m.add_bounded("y", 0.0, 1.0).unwrap();
        m.add((x - y).geq(-3.0)).unwrap();
        m.minimize(-x);
        let p = m.compile().unwrap();
        let sol = Clarabel.solve(&p, &SolveOptions::default()).unwrap();
        assert_eq!(sol.status, Status::Unbounded);
        assert!(p.relative_violation(&sol.x).relative <= FEASIBILITY_TOL);
        assert!(sol.ray[x.index()] > 0.5 && sol.ray[y.index()].abs() < 1e-6);

        let mut m = Model::new();
        let x = m.add_var("x").unwrap();
        let y = m.add_var("y").unwrap();
        m.add((x + y).leq(1.0)).unwrap();
        m.add((x + y).geq(2.0)).unwrap();
        m.add(norm2(vec![AffExpr::from(x)]).leq(y + 4.0)).unwrap();
        m.minimize(x * 1.0);
        let sol = Clarabel
            .solve(&m.compile().unwrap(), &SolveOptions::default())
            .unwrap();
        assert_eq!(sol.status, Status::Infeasible);
    }
}

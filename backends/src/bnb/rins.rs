//! RINS (relaxation induced neighbourhood search): once an incumbent exists, fix every integer
//! on which the incumbent and a node's relaxation point agree, and search the rest by the same
//! branch and bound, depth first, on a small node limit. Where the two agree the optimum
//! likely agrees too, so the sub-problem (much smaller than the program) often holds a better
//! point that the main tree would reach only much later.
//!
//! The sub-search evaluates its nodes with the tree's own [`Worker::evaluate`] (propagation,
//! checked relaxations, roundings, the point check of every candidate on the user's program),
//! and prunes on the best value known, so it only ever offers checked candidates. It proves
//! nothing about the program: its nodes never enter the tree's bound.

use super::evaluate::{Candidate, Context, Outcome, Worker};
use super::gap;
use super::node::{BoundChange, Node};
use super::relaxation::RelaxationSession;

/// An integer is fixed when the relaxation's value is within this distance of the
/// incumbent's (interior-point values approach a bound but never reach it).
pub(crate) const AGREE_TOL: f64 = 1e-3;

/// The sub-problem is searched only when at least this share of the free integers is fixed
/// (otherwise it is hardly smaller than the program itself).
pub(crate) const MIN_FIXED_SHARE: f64 = 0.3;

/// The result of one RINS call.
#[derive(Debug, Default)]
pub(crate) struct RinsResult {
    /// A checked point better than the incumbent, if the sub-search found one.
    pub candidate: Option<Candidate>,
    /// Node evaluations spent.
    pub evaluations: u64,
    /// The fixings, by integer index (empty when the sub-problem was not searched).
    pub fixed: Vec<u32>,
}

/// The fixings of the neighbourhood of `incumbent` and `point` (a relaxation point): every
/// integer free at the root whose relaxed value is within [`AGREE_TOL`] of the incumbent's;
/// `None` when fewer than [`MIN_FIXED_SHARE`] of the free integers agree, or all do (the
/// incumbent's own continuous part is then already the best for that assignment, up to the
/// solve that found it).
pub(crate) fn neighbourhood(
    ctx: &Context<'_>,
    incumbent: &Candidate,
    point: &[f64],
) -> Option<Vec<BoundChange>> {
    let prep = ctx.prep;
    let mut free = 0usize;
    let mut changes = Vec::new();
    for (k, row) in prep.rows.iter().enumerate() {
        if prep.lower[k] >= prep.upper[k] {
            continue;
        }
        free += 1;
        let target = incumbent.x[row.column];
        if (point[row.column] - target).abs() <= AGREE_TOL {
            changes.push(BoundChange {
                k: k as u32,
                lower: target,
                upper: target,
            });
        }
    }
    let enough = changes.len() as f64 >= MIN_FIXED_SHARE * free as f64;
    (enough && changes.len() < free).then_some(changes)
}

/// The RENS neighbourhood of a relaxation point `point` (no incumbent needed): every integer
/// free at the root whose value is within [`AGREE_TOL`] of an integer fixed there, every other
/// one bounded by the two integers around its value; `None` when fewer than
/// [`RENS_MIN_FIXED_SHARE`] of the free integers are fixed.
pub(crate) fn rens_neighbourhood(ctx: &Context<'_>, point: &[f64]) -> Option<Vec<BoundChange>> {
    let prep = ctx.prep;
    let mut free = 0usize;
    let mut fixed = 0usize;
    let mut changes = Vec::new();
    for (k, row) in prep.rows.iter().enumerate() {
        let (lo, hi) = (prep.lower[k], prep.upper[k]);
        if lo >= hi {
            continue;
        }
        free += 1;
        let v = point[row.column].clamp(lo, hi);
        let r = v.round();
        let (l, u) = if (v - r).abs() <= AGREE_TOL {
            fixed += 1;
            (r, r)
        } else {
            (v.floor(), v.ceil())
        };
        if l > lo || u < hi {
            changes.push(BoundChange {
                k: k as u32,
                lower: l.max(lo),
                upper: u.min(hi),
            });
        }
    }
    (fixed as f64 >= RENS_MIN_FIXED_SHARE * free as f64 && fixed < free).then_some(changes)
}

/// RENS searches its neighbourhood only when at least this share of the free integers is
/// integral at the relaxation point (SCIP's default).
pub(crate) const RENS_MIN_FIXED_SHARE: f64 = 0.25;

/// Search the neighbourhood `fixings` (from [`neighbourhood`] or [`rens_neighbourhood`])
/// depth first with at most `node_limit` node evaluations and (about) `iteration_limit`
/// interior-point iterations, pruning on the `incumbent`'s value (if any) and then on the best
/// point found.
pub(crate) fn rins<S: RelaxationSession>(
    worker: &mut Worker<S>,
    ctx: &Context<'_>,
    incumbent: Option<&Candidate>,
    fixings: Vec<BoundChange>,
    node_limit: u64,
    iteration_limit: u64,
) -> RinsResult {
    let fixed: Vec<u32> = fixings.iter().map(|c| c.k).collect();
    let mut best_value = incumbent.map_or(f64::INFINITY, |c| c.value);
    let mut best: Option<Candidate> = None;
    let constant = ctx.program.objective_constant;
    let prunable = |bound: f64, value: f64| {
        value.is_finite() && gap::prunable(bound, value, constant, ctx.options)
    };
    let mut stack = vec![Node::root().child(fixings, f64::NEG_INFINITY)];
    let mut evaluations = 0;
    let first_iteration = worker.iterations;
    while let Some(node) = stack.pop() {
        if prunable(node.bound, best_value) {
            continue;
        }
        if evaluations >= node_limit || worker.iterations - first_iteration >= iteration_limit {
            break;
        }
        evaluations += 1;
        // The sub-problem's root tries the rounding heuristic, as the tree's root does.
        let ev = worker.evaluate(&node, ctx, evaluations == 1);
        if let Some(c) = ev.candidate {
            if c.value < best_value {
                best_value = c.value;
                best = Some(c);
            }
        }
        match ev.outcome {
            Outcome::Infeasible => {}
            Outcome::TimedOut | Outcome::Unbounded(_) => break,
            Outcome::Failed { children } => stack.extend(children),
            Outcome::Solved { bound, children } => {
                let bound = bound.max(node.bound);
                if !prunable(bound, best_value) {
                    // Least preferred first: the preferred child is popped next.
                    stack.extend(children.into_iter().map(|mut c| {
                        c.bound = bound;
                        c
                    }));
                }
            }
        }
    }
    RinsResult {
        candidate: best,
        evaluations,
        fixed,
    }
}

#[cfg(test)]
mod tests {
    use super::super::dive::tests::with_worker;
    use super::*;
    use crate::certificate::FEASIBILITY_TOL;
    use crate::{Enumerate, SolveOptions, Solver, Status};
    use riskcone_dsl::{CompileOptions, ConeProgram, Model};

    /// A knapsack over ten binaries (max value, weight <= 12), with item `j` fixed at `v` for
    /// every `(j, v)` in `fixed`.
    fn knapsack(fixed: &[(usize, f64)]) -> ConeProgram {
        let v = [9.0, 8.0, 7.5, 7.0, 6.0, 3.0, 2.5, 2.0, 1.5, 1.0];
        let w = [4.0, 4.5, 5.0, 5.5, 6.0, 4.0, 3.5, 3.0, 3.0, 2.5];
        let mut m = Model::new();
        m.set_compile_options(CompileOptions {
            presolve: false,
            ..Default::default()
        });
        let z = m.add_binary_vector("z", v.len()).unwrap();
        let weight: riskcone_dsl::AffExpr = z.iter().zip(w).map(|(&zi, wi)| wi * zi).sum();
        m.add(weight.leq(12.0)).unwrap();
        for &(j, value) in fixed {
            m.add((1.0 * z[j]).eq_to(value)).unwrap();
        }
        let value: riskcone_dsl::AffExpr = z.iter().zip(v).map(|(&zi, vi)| vi * zi).sum();
        m.maximize(value);
        m.compile().unwrap()
    }

    #[test]
    fn rins_finds_the_best_point_of_its_neighbourhood() {
        let p = knapsack(&[]);
        // The incumbent: only the last item (value 1, feasible by hand).
        let mut x = vec![0.0; p.n];
        x[9] = 1.0;
        let incumbent = Candidate::checked(&p, x, FEASIBILITY_TOL).unwrap();
        let (fixings, found) = with_worker(&p, |worker, ctx| {
            worker.evaluate(&Node::root(), ctx, false);
            let point = worker.last_point().unwrap().to_vec();
            let fixings = neighbourhood(ctx, &incumbent, &point).expect("enough agree");
            let r = rins(
                worker,
                ctx,
                Some(&incumbent),
                fixings.clone(),
                1000,
                u64::MAX,
            );
            (fixings, r)
        });
        assert_eq!(found.fixed.len(), fixings.len());
        // The best point with those fixings, by enumeration of the restricted program.
        let restricted: Vec<(usize, f64)> =
            fixings.iter().map(|c| (c.k as usize, c.lower)).collect();
        let reference = Enumerate::default()
            .solve(&knapsack(&restricted), &SolveOptions::default())
            .unwrap();
        assert_eq!(reference.status, Status::Optimal);
        let c = found.candidate.expect("a better point");
        // Minimisation sense inside: the value is minus the knapsack's.
        assert!((-c.value - reference.objective.unwrap()).abs() < 1e-6);
        assert!(c.value < incumbent.value);
        assert!(p.max_violation(&c.x) < 1e-9);
    }

    #[test]
    fn rens_fixes_the_integral_values_and_bounds_the_others() {
        let p = knapsack(&[]);
        with_worker(&p, |worker, ctx| {
            worker.evaluate(&Node::root(), ctx, false);
            let point = worker.last_point().unwrap().to_vec();
            let changes = rens_neighbourhood(ctx, &point).expect("mostly integral");
            for c in &changes {
                let v = point[ctx.prep.rows[c.k as usize].column];
                assert!(c.lower <= v + AGREE_TOL && v - AGREE_TOL <= c.upper);
                assert!(c.upper - c.lower <= 1.0);
            }
            // The search of the neighbourhood without an incumbent finds a point.
            let r = rins(worker, ctx, None, changes, 1000, u64::MAX);
            let c = r.candidate.expect("a point");
            assert!(p.max_violation(&c.x) < 1e-9);
        });
    }
}

//! Diving: a primal heuristic that walks down from a node's relaxation point, rounding one
//! fractional integer per step (and fixing the integers that are already integral), with the
//! node's bound propagation and a relaxation solve after each step, until the point is
//! integral (then the solve with every integer fixed of [`Worker::evaluate`] verifies it) or
//! the dive fails. A failed step is undone once: the rounded integer goes the other way.
//!
//! Which integer a step rounds, and which way ([`DiveRule`]):
//! - [`Coefficient`](DiveRule::Coefficient): the direction with fewer *locks* (rows that
//!   moving the integer that way could break: the constraints it makes harder to satisfy), so
//!   the rounding is the one least likely to make the dive infeasible; the integer with the
//!   fewest such locks first (ties: the nearest rounding). Good for covering rows (trim loss:
//!   demands are met by rounding pattern counts up).
//! - [`Fractional`](DiveRule::Fractional): the integer nearest to integral, to its nearest
//!   value (the relaxation moves least).
//! - [`Guided`](DiveRule::Guided) (with an incumbent): towards the incumbent's value, the
//!   integer nearest to it first, so the dive searches near the best known point.
//!
//! Each step is a node of its own ([`Node::child`] of the previous one) evaluated by the same
//! [`Worker::evaluate`] as the tree's nodes, so propagation, the relaxation's checks, the
//! rounding of repairable points and the point check of every candidate on the user's program
//! ([`Candidate::checked`]) are exactly the tree's. A dive only ever offers candidates; it
//! proves nothing and closes no node.

use super::branching::fractionality;
use super::evaluate::{Candidate, Context, Outcome, Worker};
use super::gap;
use super::node::{BoundChange, Node};
use super::relaxation::RelaxationSession;
use riskcone_dsl::{Cone, ConeProgram};

/// How a dive chooses the integer it rounds at each step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum DiveRule {
    /// The rounding with the fewest locks.
    Coefficient,
    /// The integer nearest to integral, to its nearest value.
    Fractional,
    /// Towards the incumbent (falls back to [`Fractional`](Self::Fractional) without one).
    Guided,
    /// Up, the integer nearest to its next integer first.
    Up,
}

/// Integers within this distance of an integral value are fixed there by a dive step along
/// with the integer it rounds: the relaxation already agrees with them, and fixing them keeps
/// the number of steps (relaxation solves) at about the number of fractional integers.
pub(crate) const NEAR_INTEGRAL: f64 = 1e-3;

/// For each integer, how many rows moving it up (down) could break.
///
/// A nonnegative row `s = b - a'x >= 0` locks `x_j` upwards when `a_j > 0` (a larger `x_j`
/// shrinks `s`) and downwards when `a_j < 0`; an equality or a cone row locks both ways. The
/// integers' own bound rows are not counted.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Locks {
    /// Rows that an increase of integer `k` could break.
    pub up: Vec<u32>,
    /// Rows that a decrease of integer `k` could break.
    pub down: Vec<u32>,
}

impl Locks {
    /// The locks of the integers `columns` (integer `k` is column `columns[k]`) in `program`;
    /// rows flagged in `skip` (the integers' bound rows) are left out.
    pub fn new(program: &ConeProgram, columns: &[usize], skip: &[bool]) -> Self {
        // Per row: 1 = nonnegative, 0 = both ways (zero and cone rows).
        let mut nonnegative = Vec::with_capacity(program.m());
        for cone in &program.cones {
            let d = cone.dim();
            let flag = matches!(cone, Cone::Nonnegative(_));
            nonnegative.extend(std::iter::repeat(flag).take(d));
        }
        let a = &program.a;
        let mut up = vec![0; columns.len()];
        let mut down = vec![0; columns.len()];
        for (k, &j) in columns.iter().enumerate() {
            for idx in a.colptr[j]..a.colptr[j + 1] {
                let r = a.rowval[idx];
                let c = a.nzval[idx];
                if c == 0.0 || skip.get(r).copied().unwrap_or(false) {
                    continue;
                }
                if nonnegative.get(r).copied().unwrap_or(false) {
                    if c > 0.0 {
                        up[k] += 1;
                    } else {
                        down[k] += 1;
                    }
                } else {
                    up[k] += 1;
                    down[k] += 1;
                }
            }
        }
        Locks { up, down }
    }
}

/// One rounding: integer `k` to at most `floor` (down) or at least `floor + 1` (up).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Rounding {
    k: usize,
    floor: f64,
    up: bool,
}

impl Rounding {
    /// The bound change of this rounding at bounds `lower`/`upper` (integral values stay
    /// inside them: `floor` lies in `[lower, upper - 1]`).
    fn change(&self, lower: &[f64], upper: &[f64]) -> BoundChange {
        let k = self.k;
        let (lo, hi) = if self.up {
            (self.floor + 1.0, upper[k])
        } else {
            (lower[k], self.floor)
        };
        BoundChange {
            k: k as u32,
            lower: lo,
            upper: hi,
        }
    }

    fn reversed(self) -> Self {
        Rounding {
            up: !self.up,
            ..self
        }
    }
}

/// What a dive needs besides the worker: the rule, the locks, the incumbent (to cut off steps
/// that cannot beat it and to guide) and the budget of node evaluations.
pub(crate) struct Dive<'a> {
    /// The rule of this dive.
    pub rule: DiveRule,
    /// The integers' locks (for [`DiveRule::Coefficient`]).
    pub locks: &'a Locks,
    /// The incumbent, if any (minimisation sense).
    pub incumbent: Option<&'a Candidate>,
    /// At most this many node evaluations.
    pub budget: u64,
    /// At most (about) this many interior-point iterations: a dive stops after the
    /// evaluation that reaches it (relaxations near many fixings can be far costlier than
    /// the tree's).
    pub max_iterations: u64,
}

/// The result of a dive: its candidate and the node evaluations it spent.
#[derive(Debug)]
pub(crate) struct DiveResult {
    /// The best checked point found (it may not beat the incumbent).
    pub candidate: Option<Candidate>,
    /// Node evaluations (each one relaxation solve or more).
    pub evaluations: u64,
}

/// The integer bounds of `node`: the root's with its changes applied.
fn node_bounds(node: &Node, ctx: &Context<'_>) -> (Vec<f64>, Vec<f64>) {
    let (mut lower, mut upper) = (ctx.prep.lower.clone(), ctx.prep.upper.clone());
    node.apply(&mut lower, &mut upper);
    (lower, upper)
}

impl Dive<'_> {
    /// True when a node of bound `bound` cannot beat the incumbent by more than the gap.
    fn cut_off(&self, bound: f64, ctx: &Context<'_>) -> bool {
        self.incumbent.is_some_and(|inc| {
            gap::prunable(
                bound,
                inc.value,
                ctx.program.objective_constant,
                ctx.options,
            )
        })
    }

    /// The rounding of a step at the point `x`, or `None` when no free integer is fractional
    /// beyond `int_tol` (then `evaluate` has already tried the rounded point).
    fn choose(
        &self,
        ctx: &Context<'_>,
        x: &[f64],
        lower: &[f64],
        upper: &[f64],
    ) -> Option<Rounding> {
        let tol = ctx.options.int_tol;
        // (score, tie-break) of the best rounding so far; smaller is better.
        let mut best: Option<(Rounding, f64, f64)> = None;
        for (k, row) in ctx.prep.rows.iter().enumerate() {
            if lower[k] >= upper[k] {
                continue;
            }
            let v = x[row.column].clamp(lower[k], upper[k]);
            let f = fractionality(v);
            if !(f > tol) {
                continue;
            }
            // Inside [lower, upper - 1] so that both roundings are bound changes.
            let floor = v.floor().clamp(lower[k], upper[k] - 1.0);
            if !(floor.abs() <= 4_503_599_627_370_496.0) {
                continue;
            }
            let down_dist = v - floor;
            let up_dist = floor + 1.0 - v;
            let nearest_up = up_dist < down_dist;
            let (up, score, tie) = match self.rule {
                DiveRule::Coefficient => {
                    let (lu, ld) = (self.locks.up[k] as f64, self.locks.down[k] as f64);
                    if lu < ld {
                        (true, lu, up_dist)
                    } else if ld < lu {
                        (false, ld, down_dist)
                    } else {
                        (nearest_up, lu, f)
                    }
                }
                DiveRule::Guided if self.incumbent.is_some() => {
                    let target = self.incumbent.map_or(v, |c| c.x[row.column]);
                    let up = target > v;
                    (up, (target - v).abs(), f)
                }
                DiveRule::Fractional | DiveRule::Guided => (nearest_up, f, 0.0),
                DiveRule::Up => (true, up_dist, 0.0),
            };
            // As SCIP's dives: decisions on binaries first (a general integer is often a
            // function of binaries), and tiny fractions last (they round by themselves).
            let binary = ctx.prep.lower[k] >= 0.0 && ctx.prep.upper[k] <= 1.0;
            let mut score = score;
            if !binary {
                score = score * 1000.0 + 1000.0;
            }
            if f < 0.01 {
                score += 10.0;
            }
            if best.map_or(true, |(_, s, t)| (score, tie) < (s, t)) {
                best = Some((Rounding { k, floor, up }, score, tie));
            }
        }
        best.map(|(r, _, _)| r)
    }

    /// The child of `node` that applies `rounding` and fixes every other free integer within
    /// [`NEAR_INTEGRAL`] of an integral value at `x` there.
    fn step(
        &self,
        ctx: &Context<'_>,
        node: &Node,
        x: &[f64],
        rounding: Rounding,
        lower: &[f64],
        upper: &[f64],
    ) -> Node {
        let mut changes = vec![rounding.change(lower, upper)];
        for (k, row) in ctx.prep.rows.iter().enumerate() {
            if k == rounding.k || lower[k] >= upper[k] {
                continue;
            }
            let v = x[row.column];
            let r = v.round();
            if (v - r).abs() <= NEAR_INTEGRAL && r >= lower[k] && r <= upper[k] {
                changes.push(BoundChange {
                    k: k as u32,
                    lower: r,
                    upper: r,
                });
            }
        }
        node.child(changes, node.bound)
    }

    /// Dive from `start`, whose relaxation point is `point` (the worker's last evaluation).
    pub fn run<S: RelaxationSession>(
        &self,
        worker: &mut Worker<S>,
        ctx: &Context<'_>,
        start: &Node,
        point: &[f64],
    ) -> DiveResult {
        let mut node = start.clone();
        let mut x = point.to_vec();
        let mut evaluations = 0;
        let first_iteration = worker.iterations;
        let mut backtracked = false;
        let mut candidate = None;
        loop {
            let (lower, upper) = node_bounds(&node, ctx);
            let Some(rounding) = self.choose(ctx, &x, &lower, &upper) else {
                break;
            };
            let mut next = self.step(ctx, &node, &x, rounding, &lower, &upper);
            // The step, and once per dive its reversal (only the rounded integer, the other
            // way) when the step fails.
            let mut reversed = false;
            let moved = loop {
                let used = worker.iterations - first_iteration;
                if evaluations >= self.budget || used >= self.max_iterations {
                    break None;
                }
                evaluations += 1;
                let ev = worker.evaluate(&next, ctx, false);
                let found = ev.candidate.is_some();
                candidate = Candidate::better(candidate, ev.candidate);
                let open = match ev.outcome {
                    Outcome::Solved { bound, children } => {
                        !children.is_empty() && !self.cut_off(bound.max(next.bound), ctx)
                    }
                    Outcome::Infeasible | Outcome::Failed { .. } => false,
                    // No more time, or nothing a dive can use.
                    Outcome::TimedOut | Outcome::Unbounded(_) => break None,
                };
                if found {
                    break None;
                }
                if open {
                    if let Some(p) = worker.last_point() {
                        x.copy_from_slice(p);
                        break Some(next);
                    }
                }
                if backtracked || reversed {
                    break None;
                }
                backtracked = true;
                reversed = true;
                let change = rounding.reversed().change(&lower, &upper);
                next = node.child([change], node.bound);
            };
            match moved {
                Some(n) => node = n,
                None => break,
            }
        }
        DiveResult {
            candidate,
            evaluations,
        }
    }
}

#[cfg(test)]
pub(super) mod tests {
    use super::super::branching::{Branching, BranchingRule};
    use super::super::clarabel_relaxation::{ClarabelRelaxation, ClarabelSession};
    use super::super::prepare::prepare;
    use super::super::pseudocost::PseudoCosts;
    use super::super::relaxation::{Relaxation, RelaxationProblem};
    use super::*;
    use crate::solver::SolveOptions;
    use riskcone_dsl::{CompileOptions, Model};

    /// Run `f` with a worker and context for `p` at the default options.
    pub(in crate::bnb) fn with_worker<R>(
        p: &ConeProgram,
        f: impl FnOnce(&mut Worker<ClarabelSession>, &Context<'_>) -> R,
    ) -> R {
        let options = SolveOptions::default();
        let prep = prepare(p, options.int_tol).unwrap().unwrap();
        let program = prep.program.as_ref();
        let branching = Branching::new(program, &prep, BranchingRule::Auto);
        let problem = RelaxationProblem {
            program,
            rows: &prep.rows,
            lower: &prep.lower,
            upper: &prep.upper,
            scales: prep.scales.as_deref(),
        };
        let session = ClarabelRelaxation::default()
            .setup(&problem, &options, None)
            .unwrap();
        let mut worker = Worker::new(session, &prep, branching.groups.len());
        let pseudocosts = PseudoCosts::new(prep.rows.len());
        let ctx = Context {
            original: p,
            program,
            prep: &prep,
            branching: &branching,
            pseudocosts: &pseudocosts,
            options: &options,
            incumbent: None,
        };
        f(&mut worker, &ctx)
    }

    /// min sum z over five binaries with sum z >= 2: by hand the optimum is 2 (any two
    /// ones); the relaxation's optimal face is sum z = 2, whose centre z = 0.4 rounds to zero.
    pub(in crate::bnb) fn cover() -> ConeProgram {
        let mut m = Model::new();
        m.set_compile_options(CompileOptions {
            presolve: false,
            ..Default::default()
        });
        let z = m.add_binary_vector("z", 5).unwrap();
        m.add(z.expr().sum().geq(2.0)).unwrap();
        m.minimize(z.expr().sum());
        m.compile().unwrap()
    }

    #[test]
    fn every_rule_dives_to_a_point_where_rounding_fails() {
        let p = cover();
        for rule in [
            DiveRule::Coefficient,
            DiveRule::Fractional,
            DiveRule::Guided,
            DiveRule::Up,
        ] {
            with_worker(&p, |worker, ctx| {
                let root = Node::root();
                // The root's own rounding heuristic finds nothing: every z rounds to 0.
                let ev = worker.evaluate(&root, ctx, true);
                assert!(ev.candidate.is_none(), "{rule:?}");
                let point = worker.last_point().unwrap().to_vec();
                assert!(point[..5].iter().all(|v| (v - 0.4).abs() < 1e-4));
                let locks = Locks::new(ctx.program, &[0, 1, 2, 3, 4], &ctx.prep.bound_row);
                let r = Dive {
                    rule,
                    locks: &locks,
                    incumbent: None,
                    budget: 20,
                    max_iterations: u64::MAX,
                }
                .run(worker, ctx, &root, &point);
                let c = r.candidate.expect("the dive finds a point");
                assert!((c.value - 2.0).abs() < 1e-9, "{rule:?}: {}", c.value);
                assert!(p.max_violation(&c.x) < 1e-9);
                assert!(r.evaluations >= 1 && r.evaluations <= 20);
            });
        }
    }

    #[test]
    fn a_dive_stops_at_its_budget() {
        // Two roundings are needed (two ones); one evaluation is not enough.
        let p = cover();
        with_worker(&p, |worker, ctx| {
            let root = Node::root();
            worker.evaluate(&root, ctx, false);
            let point = worker.last_point().unwrap().to_vec();
            let locks = Locks::new(ctx.program, &[0, 1, 2, 3, 4], &ctx.prep.bound_row);
            let r = Dive {
                rule: DiveRule::Up,
                locks: &locks,
                incumbent: None,
                budget: 1,
                max_iterations: u64::MAX,
            }
            .run(worker, ctx, &root, &point);
            assert_eq!(r.evaluations, 1);
            assert!(r.candidate.is_none());
        });
    }

    #[test]
    fn locks_count_the_rows_a_move_could_break() {
        // x + y >= 1 (a covering row: only a decrease can break it), x - 2y <= 3 (x up, y
        // down), x + y = 1 both ways; by hand x: up 2, down 2, y: up 1, down 3.
        let mut m = Model::new();
        m.set_compile_options(CompileOptions {
            presolve: false,
            ..Default::default()
        });
        let x = m.add_integer("x", 0.0, 5.0).unwrap();
        let y = m.add_integer("y", 0.0, 5.0).unwrap();
        m.add((x + y).geq(1.0)).unwrap();
        m.add((x - 2.0 * y).leq(3.0)).unwrap();
        m.add((x + y).eq_to(1.0)).unwrap();
        m.minimize(x + y);
        let p = m.compile().unwrap();
        let mut skip = vec![false; p.m()];
        for b in &p.bound_rows {
            for r in [b.lower, b.upper].into_iter().flatten() {
                skip[r] = true;
            }
        }
        let locks = Locks::new(&p, &[x.index(), y.index()], &skip);
        assert_eq!(locks.up, vec![2, 1]);
        assert_eq!(locks.down, vec![2, 3]);
    }
}

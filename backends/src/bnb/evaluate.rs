//! Solving one node: its relaxation (retried when it fails), the integrality check, the
//! rounded point verified by a solve with every integer fixed, and the node's children.
//!
//! Evaluation depends only on the node, never on the incumbent, so a batch of nodes can be
//! evaluated in parallel and the results applied in a fixed order.

use super::branching::{fractionality, Branching};
use super::gap;
use super::node::Node;
use super::prepare::Prepared;
use super::relaxation::{NodeRelaxation, RelaxStatus, RelaxationSession};
use crate::solver::SolveOptions;
use riskcone_dsl::ConeProgram;

/// What every evaluation reads.
#[derive(Clone, Copy)]
pub(crate) struct Context<'a> {
    /// The prepared program (with a bound row for every integer).
    pub program: &'a ConeProgram,
    /// Integer rows and root bounds.
    pub prep: &'a Prepared<'a>,
    /// The branching rule.
    pub branching: &'a Branching,
    /// The solve's options.
    pub options: &'a SolveOptions,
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
    /// A candidate at `x`, its objective from the program.
    pub fn at(program: &ConeProgram, x: Vec<f64>) -> Self {
        Candidate {
            value: program.objective_sign * program.objective_value(&x),
            x,
        }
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
    /// The relaxation is infeasible: the node holds no point.
    Infeasible,
    /// The relaxation is unbounded.
    Unbounded,
    /// The deadline passed during the solve; the node is still open.
    TimedOut,
    /// The relaxation failed even after a retry. The node is not pruned: `children` split it
    /// further (empty when every integer is fixed: the node stays unresolved).
    Failed {
        /// Children that inherit the node's bound.
        children: Vec<Node>,
    },
    /// Solved with relaxation bound `bound`; `children` is empty when the node is settled.
    Solved {
        /// The relaxation's lower bound (minimisation sense).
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
    /// An integer-feasible point found at the node, if any.
    pub candidate: Option<Candidate>,
}

/// One relaxation session with its scratch vectors (one per thread).
pub(crate) struct Worker<S> {
    session: S,
    lower: Vec<f64>,
    upper: Vec<f64>,
    xint: Vec<f64>,
    /// Values at which [`fix_solve`](Self::fix_solve) fixes the integers.
    pub fixed: Vec<f64>,
    /// Interior-point iterations spent by this worker.
    pub iterations: u64,
    /// Some solve of this worker stopped at reduced accuracy.
    pub reduced_accuracy: bool,
    /// Relaxations that failed even after a retry.
    pub failures: u64,
}

impl<S: RelaxationSession> Worker<S> {
    /// A worker around a session set up at the root bounds of `prep`.
    pub fn new(session: S, prep: &Prepared<'_>) -> Self {
        let count = prep.rows.len();
        Worker {
            session,
            lower: prep.lower.clone(),
            upper: prep.upper.clone(),
            xint: vec![0.0; count],
            fixed: vec![0.0; count],
            iterations: 0,
            reduced_accuracy: false,
            failures: 0,
        }
    }

    /// Solve the relaxation at bounds `lower`/`upper` (when `fixed` is false) or with every
    /// integer at `self.fixed`, retrying a result that needs it.
    fn relax(&mut self, fixed: bool) -> NodeRelaxation {
        let (lo, up) = if fixed {
            (&self.fixed, &self.fixed)
        } else {
            (&self.lower, &self.upper)
        };
        let mut r = self.session.solve(lo, up);
        let mut iterations = r.iterations;
        if r.needs_retry() {
            r = self.session.retry(lo, up);
            iterations += r.iterations;
            if r.status == RelaxStatus::Failed {
                self.failures += 1;
            }
        }
        self.iterations += iterations;
        self.reduced_accuracy |= r.reduced_accuracy;
        r
    }

    /// Solve with every integer fixed at `self.fixed`: the candidate, when feasible.
    pub fn fix_solve(&mut self, ctx: &Context<'_>) -> Option<Candidate> {
        let r = self.relax(true);
        if r.status != RelaxStatus::Solved {
            return None;
        }
        let mut x = self.session.x().to_vec();
        for (k, row) in ctx.prep.rows.iter().enumerate() {
            x[row.column] = self.fixed[k];
        }
        Some(Candidate::at(ctx.program, x))
    }

    /// Evaluate `node`; with `round`, also try the rounding heuristic at a fractional point.
    pub fn evaluate(&mut self, node: &Node, ctx: &Context<'_>, round: bool) -> Evaluation {
        node.apply(&mut self.lower, &mut self.upper);
        let evaluation = self.evaluate_applied(node, ctx, round);
        node.restore(
            &mut self.lower,
            &mut self.upper,
            &ctx.prep.lower,
            &ctx.prep.upper,
        );
        evaluation
    }

    fn evaluate_applied(&mut self, node: &Node, ctx: &Context<'_>, round: bool) -> Evaluation {
        let r = self.relax(false);
        let outcome = match r.status {
            RelaxStatus::Infeasible => Outcome::Infeasible,
            RelaxStatus::Unbounded => Outcome::Unbounded,
            RelaxStatus::TimeLimit => Outcome::TimedOut,
            RelaxStatus::Failed => Outcome::Failed {
                children: ctx.branching.branch_blind(node, &self.lower, &self.upper),
            },
            RelaxStatus::Solved => return self.after_solve(node, ctx, r.bound, round),
        };
        Evaluation {
            outcome,
            candidate: None,
        }
    }

    fn after_solve(
        &mut self,
        node: &Node,
        ctx: &Context<'_>,
        bound: f64,
        round: bool,
    ) -> Evaluation {
        let x = self.session.x();
        for (k, row) in ctx.prep.rows.iter().enumerate() {
            self.xint[k] = x[row.column];
        }
        let tol = ctx.options.int_tol;
        let free = |k: usize| self.lower[k] < self.upper[k];
        let fractional = (0..self.xint.len()).any(|k| free(k) && fractionality(self.xint[k]) > tol);
        if fractional {
            let children =
                ctx.branching
                    .branch(node, bound, &self.xint, &self.lower, &self.upper, tol);
            let candidate = if round {
                ctx.branching
                    .rounding(&self.xint, &self.lower, &self.upper, &mut self.fixed);
                self.fix_solve(ctx)
            } else {
                None
            };
            return Evaluation {
                outcome: Outcome::Solved { bound, children },
                candidate,
            };
        }
        let all_fixed = !(0..self.xint.len()).any(free);
        let candidate = if all_fixed {
            let mut x = x.to_vec();
            for (k, row) in ctx.prep.rows.iter().enumerate() {
                x[row.column] = self.lower[k];
            }
            Some(Candidate::at(ctx.program, x))
        } else {
            for k in 0..self.xint.len() {
                self.fixed[k] = self.xint[k].round().clamp(self.lower[k], self.upper[k]);
            }
            self.fix_solve(ctx)
        };
        // The rounded point settles the node when it is as good as the node's bound allows;
        // otherwise (rounding moved a Big-M row, say) the node is split further.
        let settled = candidate.as_ref().is_some_and(|c| {
            c.value <= gap::proven(bound, ctx.options) + gap::allowed_gap(c.value, ctx.options)
        });
        let children = if settled || all_fixed {
            Vec::new()
        } else {
            ctx.branching
                .branch_near_integral(node, bound, &self.xint, &self.lower, &self.upper)
        };
        Evaluation {
            outcome: Outcome::Solved { bound, children },
            candidate,
        }
    }
}

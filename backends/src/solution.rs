//! What a solve returns: status, objective, bound, primal point and statistics.

use riskcone_dsl::{AffExpr, Var, VecExpr};
use serde::{Deserialize, Serialize};

/// The outcome of a solve.
///
/// Serialised as the snake_case name [`as_str`](Status::as_str) gives (`"optimal"`,
/// `"almost_optimal"`, ...).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Optimal within the tolerances: `x` passes the point check on the program
    /// ([`certificate::FEASIBILITY_TOL`](crate::certificate::FEASIBILITY_TOL)), and for branch
    /// and bound the search is complete and `bound` is proven.
    Optimal,
    /// The solver reached only reduced accuracy: `x` passes the point check at
    /// [`ALMOST_FEASIBILITY_TOL`](crate::certificate::ALMOST_FEASIBILITY_TOL), and `bound` (when
    /// present) is proven, but the two are not known to meet the gap.
    AlmostOptimal,
    /// No feasible point exists: every part of the search was closed by a checked
    /// infeasibility certificate or by bound propagation.
    Infeasible,
    /// The objective is unbounded: `x` is a feasible point (integers integral) and `ray` an
    /// improving direction that stays feasible, both checked on the program.
    Unbounded,
    /// The time limit was hit; `x` holds the best point found, if any.
    TimeLimit,
    /// The node limit was hit; `x` holds the best point found, if any.
    NodeLimit,
    /// The conic solver hit its iteration limit; `x` holds a checked point, if any.
    IterationLimit,
    /// The solver failed numerically and nothing could be proven; `x` holds the best checked
    /// point, if any, and `bound` a proven bound, if any.
    NumericalError,
}

impl Status {
    /// The status as the command line prints it (`optimal`, `time_limit`, ...).
    pub fn as_str(&self) -> &'static str {
        match self {
            Status::Optimal => "optimal",
            Status::AlmostOptimal => "almost_optimal",
            Status::Infeasible => "infeasible",
            Status::Unbounded => "unbounded",
            Status::TimeLimit => "time_limit",
            Status::NodeLimit => "node_limit",
            Status::IterationLimit => "iteration_limit",
            Status::NumericalError => "numerical_error",
        }
    }
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // `pad`, not `write_str`: tables align statuses with `{:<11}`.
        f.pad(self.as_str())
    }
}

/// Statistics of a solve.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SolveStats {
    /// Wall-clock seconds.
    pub solve_time_s: f64,
    /// Interior-point iterations (summed over nodes for branch and bound).
    pub iterations: u64,
    /// Branch-and-bound nodes solved (1 for a continuous solve).
    pub nodes: u64,
    /// Conic relaxation solves, retries included (for branch and bound: the nodes', strong
    /// branching's and the heuristics'; 1 for a continuous solve). Counts the work that
    /// reusing results saves, which `nodes` does not show.
    #[serde(default)]
    pub relaxations: u64,
    /// The conic solver stopped at reduced accuracy somewhere.
    pub reduced_accuracy: bool,
    /// Anytime behaviour of branch and bound: incumbent and bound over time, one point per
    /// new incumbent and at most one per 20 ms otherwise, and one at the end (empty for a
    /// continuous solve).
    #[serde(default)]
    pub trace: Vec<Progress>,
}

/// One point of [`SolveStats::trace`], in the user's objective sense.
///
/// ```
/// use riskcone_backends::{BranchAndBound, Solver, SolveOptions};
/// use riskcone_dsl::Model;
/// let mut m = Model::new();
/// let k = m.add_integer("k", 0.0, 9.0).unwrap();
/// m.add((2.0 * k).leq(7.0)).unwrap();
/// m.maximize(1.0 * k);
/// let sol = BranchAndBound::new().solve(&m.compile().unwrap(), &SolveOptions::default()).unwrap();
/// let last = sol.stats.trace.last().unwrap();
/// assert_eq!(last.incumbent, sol.objective);
/// assert!(sol.stats.trace.windows(2).all(|w| w[0].time_s <= w[1].time_s));
/// ```
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    /// Seconds since the solve started.
    pub time_s: f64,
    /// Nodes solved so far.
    pub nodes: u64,
    /// The best objective found so far.
    pub incumbent: Option<f64>,
    /// The best proven bound so far.
    pub bound: Option<f64>,
    /// The relative gap ([`crate::bnb::mip_gap`]) when both are known.
    pub gap: Option<f64>,
}

/// The result of a solve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Solution {
    /// How it ended.
    pub status: Status,
    /// The objective at `x`, in the user's sense (None when there is no point).
    pub objective: Option<f64>,
    /// The best proven bound on the optimum (for a continuous solve, the objective itself).
    pub bound: Option<f64>,
    /// Relative gap `|objective - bound| / max(|objective|, 1e-10)`, CPLEX's definition (None when
    /// either is missing); see [`crate::bnb::mip_gap`].
    pub gap: Option<f64>,
    /// The primal point, one value per column (empty when there is none).
    pub x: Vec<f64>,
    /// For [`Status::Unbounded`], an improving direction: `x + t * ray` is feasible for every
    /// `t >= 0` (every integer `t` when `ray` moves integers; its integer entries are integral)
    /// and the objective improves without end along it. Empty otherwise.
    #[serde(default)]
    pub ray: Vec<f64>,
    /// Statistics.
    pub stats: SolveStats,
}

impl Solution {
    /// A solution without a point (infeasible, unbounded, failed).
    pub fn without_point(status: Status, stats: SolveStats) -> Self {
        Solution {
            status,
            objective: None,
            bound: None,
            gap: None,
            x: Vec::new(),
            ray: Vec::new(),
            stats,
        }
    }

    /// True when a point is available.
    pub fn has_point(&self) -> bool {
        !self.x.is_empty()
    }

    /// The point when it is a plan a caller may act on: the status is [`Status::Optimal`], or
    /// a limit ([`Status::TimeLimit`], [`Status::NodeLimit`]) stopped a search after it found a
    /// point. Every backend returns a point under these statuses only when it passed the point
    /// check ([`certificate::FEASIBILITY_TOL`](crate::certificate::FEASIBILITY_TOL)) with its
    /// integers integral. Reduced-accuracy, iteration-limit and failed solves give None even
    /// with a point: their point passed only a looser check, or none.
    ///
    /// ```
    /// use riskcone_backends::{Solution, SolveStats, Status};
    /// let mut sol = Solution::without_point(Status::TimeLimit, SolveStats::default());
    /// assert!(sol.usable_point().is_none());
    /// sol.x = vec![1.0, 2.0];
    /// assert_eq!(sol.usable_point(), Some(&[1.0, 2.0][..]));
    /// sol.status = Status::AlmostOptimal;
    /// assert!(sol.usable_point().is_none());
    /// ```
    pub fn usable_point(&self) -> Option<&[f64]> {
        let usable = matches!(
            self.status,
            Status::Optimal | Status::TimeLimit | Status::NodeLimit
        );
        (usable && self.has_point()).then_some(self.x.as_slice())
    }

    /// True when [`usable_point`](Solution::usable_point) gives a point.
    pub fn is_usable(&self) -> bool {
        self.usable_point().is_some()
    }

    /// The objective of the [usable point](Solution::usable_point) (None without one).
    pub fn usable_objective(&self) -> Option<f64> {
        self.usable_point().and(self.objective)
    }

    /// The value of a variable (NaN when there is no point).
    pub fn value(&self, v: Var) -> f64 {
        self.x.get(v.index()).copied().unwrap_or(f64::NAN)
    }

    /// The value of an affine expression (NaN when there is no point).
    pub fn eval(&self, e: &AffExpr) -> f64 {
        if self.x.is_empty() {
            return f64::NAN;
        }
        e.eval(&self.x)
    }

    /// The value of a vector expression, e.g. a state `traj.x(t)`.
    pub fn eval_vec(&self, e: &VecExpr) -> nalgebra::DVector<f64> {
        if self.x.is_empty() {
            return nalgebra::DVector::from_element(e.len(), f64::NAN);
        }
        e.eval(&self.x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statuses_serialise_as_their_snake_case_names() {
        let all = [
            Status::Optimal,
            Status::AlmostOptimal,
            Status::Infeasible,
            Status::Unbounded,
            Status::TimeLimit,
            Status::NodeLimit,
            Status::IterationLimit,
            Status::NumericalError,
        ];
        for s in all {
            let json = serde_json::to_string(&s).unwrap();
            assert_eq!(json, format!("\"{}\"", s.as_str()));
            assert_eq!(serde_json::from_str::<Status>(&json).unwrap(), s);
        }
    }
}

//! Pseudo-costs: for each integer, the average gain of a child's relaxation bound over its
//! parent's per unit of fractionality removed, once for the down side (`x <= floor(v)`, a
//! distance `v - floor(v)`) and once for the up side (`x >= ceil(v)`, `ceil(v) - v`).
//!
//! Observations come from children whose relaxation was solved (their bound versus the
//! parent's) and from strong branching. The search records them in the fixed order in which it
//! applies evaluations, and every node of a batch reads the same snapshot, so the branching
//! decisions do not depend on thread timing.
//!
//! Candidates are scored with the product rule (SCIP's default, Achterberg's thesis,
//! section 5.1): `max(gain_down, eps) * max(gain_up, eps)` with `gain = distance *
//! pseudo-cost`, which prefers a variable that moves both children's bounds over one that moves
//! a single side a lot.

/// Observations per side from which an integer's pseudo-costs count as reliable (SCIP adapts
/// between `minreliable` 1 and `maxreliable` 5). Every strong-branching candidate costs two
/// cold relaxation solves here; on eight CBLIB instances 2 took less CPU time than 4 on each
/// of the six solved (e.g. shortfall_40_0 2.9 s against 4.4 s) at similar node counts, and
/// moved the bound further on the two left at the time limit.
pub(crate) const RELIABLE: u32 = 2;

/// Floor of each side's gain in the product rule, so that a side with no gain still lets the
/// other side rank candidates (SCIP uses 1e-6 likewise).
const SCORE_EPS: f64 = 1e-6;

/// Which child an observation is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Side {
    /// `x <= floor(v)`.
    Down,
    /// `x >= floor(v) + 1`.
    Up,
}

/// One measured branching: integer `k`'s `side` moved it by `distance` and raised the bound
/// by `gain`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Observation {
    /// Index into the program's integers.
    pub k: u32,
    /// The child.
    pub side: Side,
    /// The fractionality removed: `v - floor(v)` down, `floor(v) + 1 - v` up.
    pub distance: f64,
    /// The child's bound minus the parent's (negative values count as 0).
    pub gain: f64,
}

/// Sums and counts of per-unit gains, per integer and side, and over all integers.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct PseudoCosts {
    sum: [Vec<f64>; 2],
    count: [Vec<u32>; 2],
    total_sum: [f64; 2],
    total_count: [u64; 2],
}

fn side_index(side: Side) -> usize {
    match side {
        Side::Down => 0,
        Side::Up => 1,
    }
}

impl PseudoCosts {
    /// No observation yet for `count` integers.
    pub fn new(count: usize) -> Self {
        PseudoCosts {
            sum: [vec![0.0; count], vec![0.0; count]],
            count: [vec![0; count], vec![0; count]],
            total_sum: [0.0; 2],
            total_count: [0; 2],
        }
    }

    /// Record one observation; ignored when its distance is not positive or a value is not
    /// finite (a child whose bound could not be proven tells nothing).
    pub fn record(&mut self, o: &Observation) {
        let k = o.k as usize;
        if k >= self.sum[0].len() || !(o.distance > 0.0) || !o.gain.is_finite() {
            return;
        }
        let per_unit = o.gain.max(0.0) / o.distance;
        if !per_unit.is_finite() {
            return;
        }
        let s = side_index(o.side);
        self.sum[s][k] += per_unit;
        self.count[s][k] += 1;
        self.total_sum[s] += per_unit;
        self.total_count[s] += 1;
    }

    /// Observations of integer `k`'s `side`.
    pub fn count(&self, k: usize, side: Side) -> u32 {
        self.count[side_index(side)][k]
    }

    /// True when both sides of integer `k` have at least [`RELIABLE`] observations.
    pub fn reliable(&self, k: usize) -> bool {
        self.count(k, Side::Down) >= RELIABLE && self.count(k, Side::Up) >= RELIABLE
    }

    /// The pseudo-cost of integer `k`'s `side`: its average per-unit gain, or the average over
    /// all integers while it has no observation (1 when there is none at all, so that the
    /// score falls back to the product of the distances).
    pub fn cost(&self, k: usize, side: Side) -> f64 {
        let s = side_index(side);
        if self.count[s][k] > 0 {
            self.sum[s][k] / f64::from(self.count[s][k])
        } else if self.total_count[s] > 0 {
            self.total_sum[s] / self.total_count[s] as f64
        } else {
            1.0
        }
    }

    /// The product-rule score of branching integer `k` at value `v`.
    pub fn score(&self, k: usize, v: f64) -> f64 {
        let down = v - v.floor();
        let up = 1.0 - down;
        product_score(down * self.cost(k, Side::Down), up * self.cost(k, Side::Up))
    }
}

/// The product rule on the two children's gains.
pub(crate) fn product_score(gain_down: f64, gain_up: f64) -> f64 {
    gain_down.max(SCORE_EPS) * gain_up.max(SCORE_EPS)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn obs(k: u32, side: Side, distance: f64, gain: f64) -> Observation {
        Observation {
            k,
            side,
            distance,
            gain,
        }
    }

    #[test]
    fn costs_average_the_gain_per_unit_and_fall_back_to_the_mean() {
        let mut pc = PseudoCosts::new(3);
        // Nothing observed: every cost is 1, so the score is the product of the distances.
        assert_eq!(pc.cost(0, Side::Down), 1.0);
        assert!((pc.score(0, 2.25) - 0.25 * 0.75).abs() < 1e-15);
        // Integer 0 down: gains 1 over 0.5 and 3 over 0.25 are 2 and 12 per unit: mean 7.
        pc.record(&obs(0, Side::Down, 0.5, 1.0));
        pc.record(&obs(0, Side::Down, 0.25, 3.0));
        // Integer 1 up: 0.2 over 0.4 is 0.5 per unit; a negative gain counts as 0.
        pc.record(&obs(1, Side::Up, 0.4, 0.2));
        pc.record(&obs(1, Side::Up, 0.5, -1.0));
        assert_eq!(pc.cost(0, Side::Down), 7.0);
        assert_eq!(pc.cost(1, Side::Up), 0.25);
        assert_eq!((pc.count(0, Side::Down), pc.count(1, Side::Up)), (2, 2));
        // Unobserved sides take the mean over all integers of that side: down (2 + 12) / 2,
        // up (0.5 + 0) / 2.
        assert_eq!(pc.cost(2, Side::Down), 7.0);
        assert_eq!(pc.cost(0, Side::Up), 0.25);
        // Useless observations are ignored.
        pc.record(&obs(2, Side::Up, 0.0, 1.0));
        pc.record(&obs(2, Side::Up, 0.5, f64::INFINITY));
        pc.record(&obs(9, Side::Up, 0.5, 1.0));
        assert_eq!(pc.count(2, Side::Up), 0);
    }

    #[test]
    fn product_rule_scores_both_sides() {
        let mut pc = PseudoCosts::new(2);
        // Integer 0: down 10 per unit, up 0 per unit; integer 1: 1 per unit both ways.
        pc.record(&obs(0, Side::Down, 1.0, 10.0));
        pc.record(&obs(0, Side::Up, 1.0, 0.0));
        pc.record(&obs(1, Side::Down, 1.0, 1.0));
        pc.record(&obs(1, Side::Up, 1.0, 1.0));
        // At v = 0.5: integer 0 scores max(5, 1e-6) * max(0, 1e-6) = 5e-6, integer 1
        // scores 0.5 * 0.5 = 0.25: the balanced one wins although its sum is smaller.
        assert!((pc.score(0, 0.5) - 5e-6).abs() < 1e-18);
        assert!((pc.score(1, 3.5) - 0.25).abs() < 1e-15);
        assert_eq!(product_score(-1.0, 2.0), 2e-6);
    }

    #[test]
    fn reliability_needs_enough_observations_on_both_sides() {
        let mut pc = PseudoCosts::new(1);
        for _ in 0..RELIABLE {
            pc.record(&obs(0, Side::Down, 0.5, 1.0));
        }
        assert!(!pc.reliable(0));
        for _ in 0..RELIABLE - 1 {
            pc.record(&obs(0, Side::Up, 0.5, 1.0));
        }
        assert!(!pc.reliable(0));
        pc.record(&obs(0, Side::Up, 0.5, 1.0));
        assert!(pc.reliable(0));
    }
}

//! Bound propagation: activity-based tightening of variable bounds on the linear rows, with
//! integer rounding, run to a fixpoint at the root and on a budget at every node.
//!
//! A row `a'x <= b` (a nonnegative row `s = b - a'x >= 0`; an equality gives it in both
//! directions) bounds each of its variables by what the others can contribute at least:
//!
//! ```text
//! a_j x_j <= b - sum_{k != j} min(a_k l_k, a_k u_k)
//! ```
//!
//! and proves the node infeasible when even `sum_k min(a_k l_k, a_k u_k) > b`. A second-order
//! cone `s_0 >= ||s_1..||` adds its linear consequences `s_0 >= 0` and `s_0 +- s_i >= 0`
//! (so that `||u|| <= u_max` bounds every `u_i`).
//!
//! # Validity in floating point
//! Every derived bound is moved outwards by [`PAD`] times the magnitudes it was computed from
//! (the side, each term of the sum, the result), which is far more than the rounding of the
//! sum (at most `(len + 2)` units of `2^-53` of those magnitudes), so a derived bound holds for
//! every point that satisfies the rows exactly; an infeasibility is declared only when it holds
//! beyond the same margins. Integer bounds are then rounded inwards (`floor`/`ceil` of the
//! padded value), which is exact. Rows whose variables are all integer with integral
//! coefficients (after one common scaling) have an integral activity, a multiple of the
//! coefficients' greatest common divisor `g`: their sides are rounded to multiples of `g`
//! first (an equality whose side is no such multiple is infeasible).
//!
//! # Termination
//! A continuous bound counts as changed only when it moves by more than [`MIN_PROGRESS`] of
//! its domain (an infinite side always counts), integer bounds by at least 1, and the work
//! (row visits) is capped, so propagation always stops.

use riskcone_dsl::{Cone, ConeProgram};

/// A linear row `lo <= a'x <= hi` as (sparse `a`, `lo`, `hi`, the program row it comes from).
type RangedRow = (Vec<(usize, f64)>, f64, f64, usize);

/// Outward margin of derived bounds, relative to the magnitudes they come from.
pub(crate) const PAD: f64 = 1e-9;

/// A continuous bound that moves by less than this fraction of its domain (`max(1, u - l)`)
/// does not wake its rows again.
pub(crate) const MIN_PROGRESS: f64 = 1e-3;

/// Root propagation stops after this many row visits per stored entry of `A`.
const ROOT_WORK: usize = 20;

/// Node propagation stops after this many row visits per stored entry of `A`.
const NODE_WORK: usize = 2;

/// The columns a propagation changed (to be undone by the caller) and those to wake.
struct Trail<'t> {
    touched: &'t mut Vec<usize>,
    seen: &'t mut [bool],
    wake: Vec<usize>,
}

impl Trail<'_> {
    fn record(&mut self, j: usize, wake: bool) {
        if !self.seen[j] {
            self.seen[j] = true;
            self.touched.push(j);
        }
        if wake {
            self.wake.push(j);
        }
    }
}

/// No feasible point: row `row` cannot hold within the bounds (or a bound is empty).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Infeasible {
    /// The row whose activity cannot meet its side.
    pub row: usize,
}

/// The linear rows of a program, row-wise, with what propagation needs.
#[derive(Clone, Debug)]
pub(crate) struct Propagator {
    /// Row start offsets into `cols`/`coefs` (length rows + 1).
    start: Vec<usize>,
    cols: Vec<u32>,
    coefs: Vec<f64>,
    /// Side of `a'x <= b` per row (rounded for integral rows).
    upper_side: Vec<f64>,
    /// Side of `a'x >= b` per row (`-inf` for inequalities).
    lower_side: Vec<f64>,
    /// Program row of each propagator row (for the error).
    origin: Vec<usize>,
    /// Rows of each column.
    col_rows: Vec<Vec<u32>>,
    integer: Vec<bool>,
    /// Some equality row has no integral solution (found while setting up).
    infeasible: Option<Infeasible>,
    nnz: usize,
}

/// Greatest common divisor of two nonnegative integral floats below `2^53`.
fn gcd(mut a: f64, mut b: f64) -> f64 {
    while b > 0.0 {
        let r = a % b;
        a = b;
        b = r;
    }
    a
}

/// For integral rows, the common divisor `g` of the coefficients times the scaling that makes
/// them integral: the activity is then a multiple of `g`. `None` otherwise.
fn activity_step(coefs: &[f64], all_integer: bool) -> Option<f64> {
    if !all_integer || coefs.is_empty() {
        return None;
    }
    let smallest = coefs.iter().fold(f64::INFINITY, |m, a| m.min(a.abs()));
    // The coefficients as they are, then in units of the smallest, so that a row such as
    // `0.0729 x - 0.0729 y = 0.0364` is seen to have integral coefficients. A multiple is taken
    // only when it is exact: `k * unit - |a|` is 0 with one rounding (a fused multiply-add),
    // so `k * unit == |a|` in exact arithmetic and the activity is exactly `unit` times an
    // integer (a quotient that merely rounds to `k` could be off by one unit in the last
    // place, which times a large integer value is not round-off any more).
    for unit in [1.0, smallest] {
        let scaled: Option<Vec<f64>> = coefs
            .iter()
            .map(|a| {
                let k = (a / unit).abs().round();
                let exact = k.mul_add(unit, -a.abs()) == 0.0;
                (exact && k < 2f64.powi(53) && k >= 1.0).then_some(k)
            })
            .collect();
        if let Some(scaled) = scaled {
            let g = scaled.iter().fold(0.0, |g, &v| gcd(v, g));
            if g > 0.0 {
                return Some(g * unit);
            }
        }
    }
    None
}

/// The power of two (with the sign of `a`) that scales `a` into `[1, 2)`, exactly; `None` for
/// values too small or large to scale without leaving the normal range.
fn power_of_two_scale(a: f64) -> Option<f64> {
    let exponent = ((a.to_bits() >> 52) & 0x7ff) as i32 - 1023;
    if !(-1000..=1000).contains(&exponent) {
        return None;
    }
    let scale = f64::from_bits(((1023 - exponent) as u64) << 52);
    Some(if a < 0.0 { -scale } else { scale })
}

/// `side` rounded to a multiple of `step`: down for `a'x <= side`, up for `a'x >= side`,
/// forgiving `PAD` of round-off in the side.
fn round_side(side: f64, step: f64, down: bool) -> f64 {
    let t = side / step;
    let slack = PAD * t.abs().max(1.0);
    if down {
        (t + slack).floor() * step
    } else {
        (t - slack).ceil() * step
    }
}

impl Propagator {
    /// The zero and nonnegative rows of `program` and the linear consequences of its
    /// second-order cones (`s_0 >= 0`, `s_0 +- s_i >= 0`), except cones with a row in `skip`
    /// (rows whose content the caller holds as bounds, e.g. the integers' bound rows).
    /// `integer[j]` marks the integer columns.
    pub fn new(program: &ConeProgram, integer: &[bool], skip: &[bool]) -> Self {
        let n = program.n;
        let all_rows = program.a.rows();
        let mut p = Propagator {
            start: vec![0],
            cols: Vec::new(),
            coefs: Vec::new(),
            upper_side: Vec::new(),
            lower_side: Vec::new(),
            origin: Vec::new(),
            col_rows: vec![Vec::new(); n],
            integer: integer.to_vec(),
            infeasible: None,
            nnz: 0,
        };
        // Each row as `lo <= a'x <= hi` with the program row it comes from. A cone's
        // consequence keeps both rows' entries as they are (a column may appear twice), so no
        // coefficient is rounded; its side is rounded outwards.
        let mut linear: Vec<RangedRow> = Vec::new();
        let mut start = 0;
        for cone in &program.cones {
            let rows = start..start + cone.dim();
            start = rows.end;
            let skipped = |r: &usize| skip.get(*r).copied().unwrap_or(false);
            let nonzero = |r: usize| -> Vec<(usize, f64)> {
                all_rows[r]
                    .iter()
                    .copied()
                    .filter(|&(_, a)| a != 0.0)
                    .collect()
            };
            match cone {
                Cone::Zero(_) => linear.extend(
                    rows.filter(|r| !skipped(r))
                        .map(|r| (nonzero(r), program.b[r], program.b[r], r)),
                ),
                Cone::Nonnegative(_) => linear.extend(
                    rows.filter(|r| !skipped(r))
                        .map(|r| (nonzero(r), f64::NEG_INFINITY, program.b[r], r)),
                ),
                Cone::SecondOrder(_) if rows.clone().any(|r| skipped(&r)) => {}
                Cone::SecondOrder(_) => {
                    let Some(head) = rows.clone().next() else {
                        continue;
                    };
                    let (h, b0) = (nonzero(head), program.b[head]);
                    linear.push((h.clone(), f64::NEG_INFINITY, b0, head));
                    for r in rows.skip(1) {
                        let t = nonzero(r);
                        let bi = program.b[r];
                        let round = 2.0 * f64::EPSILON * (b0.abs() + bi.abs());
                        for sign in [1.0, -1.0] {
                            let mut entries = h.clone();
                            entries.extend(t.iter().map(|&(j, a)| (j, sign * a)));
                            entries.sort_by_key(|e| e.0);
                            linear.push((entries, f64::NEG_INFINITY, b0 + sign * bi + round, head));
                        }
                    }
                }
                // Propagation only uses implied linear rows; leaving these cones out is sound.
                Cone::Exponential | Cone::Power(_) | Cone::PsdTriangle(_) => {}
            }
        }
        // Rows scaled by a power of two (exact) so that the first coefficient lies in [1, 2);
        // rows that are then identical (a row and its negation, or copies) become one ranged
        // row `lo <= a'x <= hi`, whose sides together may be contradictory.
        let mut merged: Vec<RangedRow> = Vec::new();
        let mut by_key: std::collections::HashMap<Vec<(usize, u64)>, usize> = Default::default();
        for (entries, lo, hi, r) in linear {
            let Some(&(_, first)) = entries.first() else {
                // A constant row: it holds or the program is infeasible.
                let broken = hi < -PAD * hi.abs().max(1.0)
                    || (lo.is_finite() && lo > PAD * lo.abs().max(1.0));
                if broken && p.infeasible.is_none() {
                    p.infeasible = Some(Infeasible { row: r });
                }
                continue;
            };
            let (entries, lo, hi) = match power_of_two_scale(first) {
                Some(scale) => {
                    let scaled = entries.iter().map(|&(j, a)| (j, a * scale)).collect();
                    if scale > 0.0 {
                        (scaled, lo * scale, hi * scale)
                    } else {
                        (scaled, hi * scale, lo * scale)
                    }
                }
                None => (entries, lo, hi),
            };
            let key: Vec<(usize, u64)> = entries.iter().map(|&(j, a)| (j, a.to_bits())).collect();
            match by_key.get(&key) {
                Some(&i) => {
                    let row = &mut merged[i];
                    row.1 = row.1.max(lo);
                    row.2 = row.2.min(hi);
                }
                None => {
                    by_key.insert(key, merged.len());
                    merged.push((entries, lo, hi, r));
                }
            }
        }
        for (entries, mut lo, mut hi, r) in merged {
            let row = (p.start.len() - 1) as u32;
            let coefs: Vec<f64> = entries.iter().map(|&(_, a)| a).collect();
            let all_integer = entries.iter().all(|&(j, _)| integer[j]);
            if let Some(step) = activity_step(&coefs, all_integer) {
                if hi.is_finite() {
                    hi = round_side(hi, step, true);
                }
                if lo.is_finite() {
                    lo = round_side(lo, step, false);
                }
            }
            if lo > hi && p.infeasible.is_none() {
                let gap = lo - hi;
                if gap > PAD * lo.abs().max(hi.abs()).max(1.0) || all_integer {
                    p.infeasible = Some(Infeasible { row: r });
                }
            }
            for &(j, a) in &entries {
                p.cols.push(j as u32);
                p.coefs.push(a);
                if p.col_rows[j].last() != Some(&row) {
                    p.col_rows[j].push(row);
                }
            }
            p.start.push(p.cols.len());
            p.upper_side.push(hi);
            p.lower_side.push(lo);
            p.origin.push(r);
        }
        p.nnz = p.cols.len();
        p
    }

    /// Number of rows held.
    pub fn rows(&self) -> usize {
        self.origin.len()
    }

    /// Propagate to a fixpoint (root) or on a small budget (node). `lower`/`upper` are per
    /// column and tightened in place; `touched` receives each column whose bounds changed at
    /// all (once; `seen` flags them, for the caller to undo the changes), also when the result
    /// is an infeasibility. `woken` lists the columns whose bounds changed since the last
    /// fixpoint (`None`: every row is visited). Integer bounds are kept integral.
    pub fn propagate(
        &self,
        lower: &mut [f64],
        upper: &mut [f64],
        woken: Option<&[usize]>,
        root: bool,
        touched: &mut Vec<usize>,
        seen: &mut [bool],
    ) -> Result<(), Infeasible> {
        if let Some(e) = self.infeasible {
            return Err(e);
        }
        if let Some(j) = (0..lower.len()).find(|&j| lower[j] > upper[j]) {
            return Err(Infeasible {
                row: self.col_rows[j]
                    .first()
                    .map_or(usize::MAX, |&r| self.origin[r as usize]),
            });
        }
        let rows = self.rows();
        let mut queued = vec![false; rows];
        let mut queue: std::collections::VecDeque<u32> = std::collections::VecDeque::new();
        match woken {
            None => {
                queue.extend(0..rows as u32);
                queued.iter_mut().for_each(|q| *q = true);
            }
            Some(cols) => {
                for &j in cols {
                    for &r in &self.col_rows[j] {
                        if !queued[r as usize] {
                            queued[r as usize] = true;
                            queue.push_back(r);
                        }
                    }
                }
            }
        }
        let budget = self.nnz.max(1) * if root { ROOT_WORK } else { NODE_WORK };
        let mut work = 0usize;
        let mut trail = Trail {
            touched,
            seen,
            wake: Vec::new(),
        };
        while let Some(r) = queue.pop_front() {
            let r = r as usize;
            queued[r] = false;
            work += self.start[r + 1] - self.start[r];
            if work > budget {
                break;
            }
            trail.wake.clear();
            let (hi, lo) = (self.upper_side[r], self.lower_side[r]);
            if hi.is_finite() {
                self.tighten(r, 1.0, hi, lower, upper, &mut trail)?;
            }
            if lo.is_finite() {
                self.tighten(r, -1.0, -lo, lower, upper, &mut trail)?;
            }
            // A row is not woken by its own tightenings, which its sides already account for,
            // except where it moved an integer's bound: that bound is rounded, which can raise
            // the row's least activity beyond what its other entries were tightened against
            // (an equality over integers can become infeasible by that alone).
            let rounded = trail.wake.iter().any(|&j| self.integer[j]);
            for &j in &trail.wake {
                for &q in &self.col_rows[j] {
                    if (q as usize != r || rounded) && !queued[q as usize] {
                        queued[q as usize] = true;
                        queue.push_back(q);
                    }
                }
            }
        }
        Ok(())
    }

    /// One direction of row `r`: `sign * a'x <= side`. Records every column it tightens in
    /// the trail, and those tightened enough to matter in its wake list.
    fn tighten(
        &self,
        r: usize,
        sign: f64,
        side: f64,
        lower: &mut [f64],
        upper: &mut [f64],
        trail: &mut Trail<'_>,
    ) -> Result<(), Infeasible> {
        let range = self.start[r]..self.start[r + 1];
        // The least activity, its magnitude, and the unbounded terms.
        let mut least = 0.0;
        let mut size = side.abs();
        // The unbounded entry, by position (a column may appear twice in a row).
        let mut infinite = 0usize;
        let mut infinite_entry = usize::MAX;
        for k in range.clone() {
            let j = self.cols[k] as usize;
            let a = sign * self.coefs[k];
            let m = if a > 0.0 { a * lower[j] } else { a * upper[j] };
            if m.is_finite() {
                least += m;
                size += m.abs();
            } else {
                infinite += 1;
                infinite_entry = k;
            }
        }
        let infeasible = Infeasible {
            row: self.origin[r],
        };
        if infinite == 0 && least - PAD * size > side {
            return Err(infeasible);
        }
        if infinite > 1 {
            return Ok(());
        }
        for k in range.clone() {
            let j = self.cols[k] as usize;
            if infinite == 1 && k != infinite_entry {
                continue;
            }
            let a = sign * self.coefs[k];
            let own = if a > 0.0 { a * lower[j] } else { a * upper[j] };
            // The others' least activity. `least - own` loses the others to cancellation when
            // `own` dominates the row (one term at most can): then they are summed afresh.
            let (rest, rest_size) = if infinite == 1 {
                (least, size)
            } else if own.abs() > 0.5 * size {
                let mut rest = 0.0;
                let mut rest_size = side.abs();
                for q in range.clone() {
                    if q != k {
                        let i = self.cols[q] as usize;
                        let c = sign * self.coefs[q];
                        let m = if c > 0.0 { c * lower[i] } else { c * upper[i] };
                        rest += m;
                        rest_size += m.abs();
                    }
                }
                (rest, rest_size)
            } else {
                (least - own, size)
            };
            // a x_j <= side - rest, padded by the magnitudes involved.
            let raw = (side - rest) / a;
            if !raw.is_finite() {
                continue;
            }
            // A single entry divides exactly by 1 and otherwise rounds once (half a unit).
            let pad = if range.len() == 1 {
                if a.abs() == 1.0 {
                    0.0
                } else {
                    4.0 * f64::EPSILON * raw.abs()
                }
            } else {
                PAD * (rest_size / a.abs() + raw.abs())
            };
            if a > 0.0 {
                let mut v = raw + pad;
                if self.integer[j] {
                    v = v.floor();
                }
                let old = upper[j];
                if v < old {
                    upper[j] = v;
                    trail.record(j, self.moved(j, old, v, lower[j], v));
                    if v < lower[j] {
                        return Err(infeasible);
                    }
                }
            } else {
                let mut v = raw - pad;
                if self.integer[j] {
                    v = v.ceil();
                }
                let old = lower[j];
                if v > old {
                    lower[j] = v;
                    trail.record(j, self.moved(j, old, v, v, upper[j]));
                    if v > upper[j] {
                        return Err(infeasible);
                    }
                }
            }
        }
        Ok(())
    }

    /// True when a bound of column `j` moved from `old` to `new` by enough to wake its rows.
    fn moved(&self, j: usize, old: f64, new: f64, lower: f64, upper: f64) -> bool {
        if self.integer[j] || !old.is_finite() {
            return true;
        }
        let width = (upper - lower).max(1.0);
        (old - new).abs() > MIN_PROGRESS * width
    }
}

/// Tighten `lower`/`upper` by the bounds that pairs of two-variable rows prove together (a
/// diamond `|u_0| + |u_1| <= c` bounds each `u_i`, which no single row does): the compiler's
/// pair elimination ([`propagate`](riskcone_dsl::compile::reachability::propagate) without
/// sweeps, whose combined rows are rounded outwards), run from no bounds at all so that only
/// the rows count. Integer columns are rounded inwards.
pub(crate) fn pair_bounds(
    program: &ConeProgram,
    integer: &[bool],
    lower: &mut [f64],
    upper: &mut [f64],
) {
    let mut free = program.clone();
    for v in &mut free.variables {
        v.lower = f64::NEG_INFINITY;
        v.upper = f64::INFINITY;
    }
    let pairs = riskcone_dsl::compile::reachability::propagate(&free, 0);
    for j in 0..program.n {
        let (mut lo, mut hi) = (pairs.lower[j], pairs.upper[j]);
        if integer[j] {
            lo = (lo - PAD * lo.abs().max(1.0)).ceil();
            hi = (hi + PAD * hi.abs().max(1.0)).floor();
        }
        lower[j] = lower[j].max(lo);
        upper[j] = upper[j].min(hi);
    }
}

/// The box every feasible point of `program` lies in, from `lower`/`upper` (per column)
/// tightened by [`pair_bounds`] and propagated to a fixpoint over all linear rows; `integer`
/// marks the columns rounded.
pub(crate) fn proven_box(
    program: &ConeProgram,
    integer: &[bool],
    lower: &[f64],
    upper: &[f64],
) -> Result<(Vec<f64>, Vec<f64>), Infeasible> {
    let prop = Propagator::new(program, integer, &[]);
    let (mut lo, mut hi) = (lower.to_vec(), upper.to_vec());
    pair_bounds(program, integer, &mut lo, &mut hi);
    let mut touched = Vec::new();
    let mut seen = vec![false; program.n];
    prop.propagate(&mut lo, &mut hi, None, true, &mut touched, &mut seen)?;
    Ok((lo, hi))
}

#[cfg(test)]
mod tests {
    use super::*;
    use riskcone_dsl::Model;

    fn run(p: &ConeProgram, lower: &mut [f64], upper: &mut [f64]) -> Result<(), Infeasible> {
        let integer: Vec<bool> = (0..p.n).map(|j| p.integers.contains(&j)).collect();
        let prop = Propagator::new(p, &integer, &vec![false; p.m()]);
        let mut touched = Vec::new();
        let mut seen = vec![false; p.n];
        prop.propagate(lower, upper, None, true, &mut touched, &mut seen)
    }

    #[test]
    fn a_chain_of_rows_bounds_continuous_and_rounds_integers() {
        // x in [0, 10], 2y <= x + 1, k integer with k <= y - 0.5: by hand y <= 5.5, k <= 5.
        let mut m = Model::new();
        let x = m.add_bounded("x", 0.0, 10.0).unwrap();
        let y = m.add_var("y").unwrap();
        let k = m.add_var("k").unwrap();
        m.add((2.0 * y).leq(x + 1.0)).unwrap();
        m.add((1.0 * k).leq(y - 0.5)).unwrap();
        m.minimize(x + y + k);
        let mut p = m.compile().unwrap();
        // An integer without bounds (the model API refuses to declare one).
        p.integers = vec![k.index()];
        let mut lower = vec![f64::NEG_INFINITY; 3];
        let mut upper = vec![f64::INFINITY; 3];
        run(&p, &mut lower, &mut upper).unwrap();
        assert_eq!((lower[x.index()], upper[x.index()]), (0.0, 10.0));
        assert!(upper[y.index()] >= 5.5 && upper[y.index()] < 5.5 + 1e-6);
        assert_eq!(upper[k.index()], 5.0);
        assert_eq!(lower[k.index()], f64::NEG_INFINITY);
    }

    #[test]
    fn integral_rows_with_no_integral_solution_are_infeasible() {
        // 2a - 2b = 1 with integers: the activity is even (the issue's kind of program that
        // branching alone never decides over [-1e15, 1e15]).
        let mut m = Model::new();
        let a = m.add_integer("a", -1e15, 1e15).unwrap();
        let b = m.add_integer("b", -1e15, 1e15).unwrap();
        m.add((2.0 * a - 2.0 * b).eq_to(1.0)).unwrap();
        m.minimize(a + b);
        let p = m.compile().unwrap();
        let mut lower = vec![-1e15; 2];
        let mut upper = vec![1e15; 2];
        assert!(run(&p, &mut lower, &mut upper).is_err());
        // a + b in [1.2, 1.8]: no integer in between once the sides are rounded.
        let mut m = Model::new();
        let a = m.add_integer("a", -1e15, 1e15).unwrap();
        let b = m.add_integer("b", -1e15, 1e15).unwrap();
        m.add((a + b).leq(1.8)).unwrap();
        m.add((a + b).geq(1.2)).unwrap();
        m.minimize(a + b);
        let p = m.compile().unwrap();
        let mut lower = vec![-1e15; 2];
        let mut upper = vec![1e15; 2];
        assert!(run(&p, &mut lower, &mut upper).is_err());
    }

    #[test]
    fn an_integer_rounded_by_its_own_row_wakes_the_row_again() {
        // 1.3 x + 2.9 y = 4 with x, y integers in [0, 5] has no solution (y = 0: x = 3.08;
        // y = 1: x = 0.85). By hand, one pass over the row: x <= 3 and y <= 1 (its <= side),
        // then x >= 1 (1.3 x >= 4 - 2.9) and y >= 1 (2.9 y >= 4 - 3.9, rounded up). Only a
        // second pass of the same row, with y = 1, finds x <= 0.85 < 1.
        let mut m = Model::new();
        let x = m.add_integer("x", 0.0, 5.0).unwrap();
        let y = m.add_integer("y", 0.0, 5.0).unwrap();
        m.add((1.3 * x + 2.9 * y).eq_to(4.0)).unwrap();
        m.minimize(x + y);
        let p = m.compile().unwrap();
        let mut lower = vec![0.0; 2];
        let mut upper = vec![5.0; 2];
        assert!(
            run(&p, &mut lower, &mut upper).is_err(),
            "{lower:?} {upper:?}"
        );
    }

    #[test]
    fn an_integral_row_in_units_that_are_no_power_of_two_is_seen_as_one() {
        // a x - a y = a / 2 with x, y >= 0 integers is x - y = 0.5: infeasible by parity, with
        // the relaxation unbounded (found by a cross-check: branch and bound ran 1.3 million
        // nodes to its time limit, SCIP and CPLEX answered at once). With this `a`, times the
        // reciprocal of its power-of-two-scaled self it is not 1 in floating point.
        let a = 0.07286254825833009;
        let mut m = Model::new();
        let x = m.add_integer("x", 0.0, 1e15).unwrap();
        let y = m.add_integer("y", 0.0, 1e15).unwrap();
        m.add((a * x - a * y).eq_to(0.036431274129165046)).unwrap();
        m.maximize(1.0 * x);
        let p = m.compile().unwrap();
        let mut lower = vec![0.0; 2];
        let mut upper = vec![1e15; 2];
        assert!(run(&p, &mut lower, &mut upper).is_err());
        // a x - 2a y = a (x - 2 y = 1) has integer points: no contradiction.
        let mut m = Model::new();
        let x = m.add_integer("x", 0.0, 1e15).unwrap();
        let y = m.add_integer("y", 0.0, 1e15).unwrap();
        m.add((a * x - (2.0 * a) * y).eq_to(a)).unwrap();
        m.maximize(1.0 * x);
        let p = m.compile().unwrap();
        let mut lower = vec![0.0; 2];
        let mut upper = vec![1e15; 2];
        assert!(run(&p, &mut lower, &mut upper).is_ok());
    }

    #[test]
    fn an_extreme_coefficient_fixes_an_integer() {
        // 1e15 k - y = 0.5 with y in [0, 1]: k in [-0.5e-15, 0.5e-15], so k = 0, then
        // y = -0.5 is outside [0, 1]: infeasible.
        let mut m = Model::new();
        let k = m.add_integer("k", -1e15, 1e15).unwrap();
        let y = m.add_bounded("y", 0.0, 1.0).unwrap();
        m.add((1e15 * k - y).eq_to(0.5)).unwrap();
        m.minimize(k + y);
        let p = m.compile().unwrap();
        let mut lower = vec![-1e15, 0.0];
        let mut upper = vec![1e15, 1.0];
        assert!(run(&p, &mut lower, &mut upper).is_err());
    }

    #[test]
    fn cones_bound_their_entries() {
        // ||(u0, u1)|| <= 2 and x = 3 + u0 (dynamics-like): by hand |u_i| <= 2, x in [1, 5].
        let mut m = Model::new();
        let u = m.add_vector("u", 2).unwrap();
        let x = m.add_var("x").unwrap();
        m.add(riskcone_dsl::norm2(vec![u[0].into(), u[1].into()]).leq(2.0))
            .unwrap();
        m.add((x - u[0]).eq_to(3.0)).unwrap();
        m.minimize(x * 1.0);
        let p = m.compile().unwrap();
        let mut lower = vec![f64::NEG_INFINITY; 3];
        let mut upper = vec![f64::INFINITY; 3];
        run(&p, &mut lower, &mut upper).unwrap();
        for (j, lo, hi) in [
            (u[0].index(), -2.0, 2.0),
            (u[1].index(), -2.0, 2.0),
            (x.index(), 1.0, 5.0),
        ] {
            assert!(lower[j] <= lo && lower[j] > lo - 1e-6, "{j}: {}", lower[j]);
            assert!(upper[j] >= hi && upper[j] < hi + 1e-6, "{j}: {}", upper[j]);
        }
    }

    #[test]
    fn a_column_twice_in_a_consequence_keeps_its_infinite_side() {
        // ||x + 1|| <= 2x holds exactly for x >= 1. Its consequence 2x - (x + 1) >= 0 lists x
        // twice; with x unbounded above, the entry with the infinite side must not be mistaken
        // for the other (which bounded x above by -1 and made the program infeasible).
        let mut m = Model::new();
        let x = m.add_var("x").unwrap();
        m.add(riskcone_dsl::norm2(vec![1.0 * x + 1.0]).leq(2.0 * x))
            .unwrap();
        m.minimize(x * 1.0);
        let p = m.compile().unwrap();
        let mut lower = vec![f64::NEG_INFINITY];
        let mut upper = vec![f64::INFINITY];
        run(&p, &mut lower, &mut upper).unwrap();
        assert!(lower[0] <= 1.0 && lower[0] >= 0.0, "{lower:?}");
        assert_eq!(upper[0], f64::INFINITY);
    }

    #[test]
    fn derived_bounds_never_cut_a_feasible_point() {
        // Random small systems (three rows and a cone), checked against points that satisfy
        // them exactly by construction: every point stays inside the propagated box.
        let mut seed = 0x2545_f491u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed % 2001) as f64 / 1000.0 - 1.0
        };
        for _ in 0..500 {
            let mut m = Model::new();
            let vars: Vec<_> = (0..3)
                .map(|i| m.add_bounded(&format!("x{i}"), -2.0, 2.0).unwrap())
                .collect();
            let point: Vec<f64> = (0..3).map(|_| next() * 1.5).collect();
            let form = |next: &mut dyn FnMut() -> f64| -> (riskcone_dsl::AffExpr, f64) {
                let coefs: Vec<f64> = (0..3).map(|_| (next() * 7.0).round() / 2.0).collect();
                let constant = (next() * 4.0).round() / 2.0;
                let act: f64 = coefs.iter().zip(&point).map(|(a, x)| a * x).sum::<f64>() + constant;
                let e: riskcone_dsl::AffExpr = vars.iter().zip(&coefs).map(|(&v, &a)| a * v).sum();
                (e + constant, act)
            };
            for _ in 0..3 {
                let (e, act) = form(&mut next);
                m.add(e.leq(act + next().abs() * 0.1)).unwrap();
            }
            // A cone through the point: ||(f, g)|| <= h + slack with h's value set to the norm,
            // so its linear consequences (head and head +- tail entries) are exercised too.
            let (f, fv) = form(&mut next);
            let (g, gv) = form(&mut next);
            let (h, hv) = form(&mut next);
            let head = h + (fv.hypot(gv) - hv + next().abs() * 0.1);
            m.add(riskcone_dsl::norm2(vec![f, g]).leq(head)).unwrap();
            m.minimize(vars[0] * 1.0);
            let p = m.compile().unwrap();
            assert!(p.max_violation(&point) <= 1e-12, "feasible by construction");
            let mut lower = vec![-2.0; 3];
            let mut upper = vec![2.0; 3];
            run(&p, &mut lower, &mut upper).expect("the point is feasible");
            for j in 0..3 {
                assert!(lower[j] <= point[j] && point[j] <= upper[j]);
            }
        }
    }
}

//! Root cuts: rounds of mixed-integer rounding (MIR) cuts of the linear rows, separated at
//! the root relaxation's point and appended to the program as rows before the search, so that
//! every node's relaxation carries them.
//!
//! A row `a'x <= beta` (a nonnegative row of `A x + s = b`, or either direction of an
//! equality) is brought to `alpha'z + gamma'y <= beta'` over `z >= 0` integer and `y >= 0`
//! continuous by shifting each column to the root bound nearer the point (`z = x - l` or
//! `z = u - x`; the root box holds every feasible point, and integer bounds are integral).
//! Divided by `delta` (each coefficient of an integer strictly between its bounds at the
//! point, and twice, four and eight times the best of them), with `f0 = frac(beta' / delta)`
//! and `f_j = frac(alpha_j / delta)`, the MIR inequality
//!
//! ```text
//! sum_j (floor(alpha_j / delta) + max(0, f_j - f0) / (1 - f0)) z_j
//!   + sum_{gamma_j < 0} gamma_j / (delta (1 - f0)) y_j  <=  floor(beta' / delta)
//! ```
//!
//! holds for every point of the row's mixed-integer set (Nemhauser and Wolsey, *Integer and
//! Combinatorial Optimization*, II.1.7; Marchand and Wolsey 2001, the c-MIR). A cut is kept
//! when it is violated at the point by more than [`MIN_EFFICACY`] of its coefficients' norm;
//! its right-hand side is moved outwards by [`PAD`] of its magnitudes (floating point). The
//! rounding of the shifted side (and of an aggregation, over the root box) is bounded: the MIR
//! is taken of the side moved out by that bound, and a divisor whose `f0` the bound could move
//! across an integer (or a bound above 1e-6 of it) is not used.
//! Only cuts over integer columns (and continuous columns that an equality makes integral,
//! `implied_integers`) are kept, at most as long as the longest row; rows may be aggregated
//! with other rows and the cones' tangents first to remove continuous columns and general
//! integers that equalities define (`aggregated_mir`, `eliminable`). The rounds run only on
//! programs without compiler-made one-hot groups (the planners solve in a few nodes without
//! them); the cuts are kept only when they raise the root bound by [`MIN_TOTAL_GAIN`], and
//! then only those that bind at the last root point.
//! Cuts are rows of the relaxation only: candidates are still checked on the user's program.

use super::prepare::{prepare, Prepared};
use super::relaxation::{RelaxStatus, Relaxation, RelaxationProblem, RelaxationSession};
use crate::error::SolverError;
use crate::solver::SolveOptions;
use riskcone_dsl::{
    Cone, ConeProgram, CscMatrix, RowOrigin, RowTags, StatementInfo, StatementKind,
};
use std::time::Instant;

/// At most this many separation rounds.
pub(crate) const ROUNDS: usize = 10;

/// At most this many cuts per round.
const CUTS_PER_ROUND: usize = 50;

/// At most this many cuts in all, per integer of the program (and at least 20).
const CUTS_PER_INTEGER: usize = 3;

/// A cut must be violated by this much, relative to the norm of its coefficients.
pub(crate) const MIN_EFFICACY: f64 = 1e-4;

/// The rounds stop when a round raises the root bound by less than this share of
/// `max(1, |bound|)`.
const MIN_GAIN: f64 = 1e-4;

/// The cuts are used only when all rounds together raise the root bound by at least this
/// share of `max(1, |bound|)` (measured on CBLIB: tls4 gains 9%, tls2 4%, the clay instances
/// far more; stolpe07's 1% does not pay for the slower nodes).
const MIN_TOTAL_GAIN: f64 = 0.02;

/// Outward margin of a cut's right-hand side, relative to its magnitudes.
const PAD: f64 = 1e-9;

/// `f0` must lie in `[F0_MIN, 1 - F0_MIN]` (a cut from an almost integral side is weak and
/// numerically poor).
const F0_MIN: f64 = 0.01;

/// Coefficients spread beyond this ratio make a cut numerically poor: it is not used.
const MAX_DYNAMISM: f64 = 1e6;

/// A cut `coefs' x <= rhs`.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Cut {
    /// Sparse coefficients by column.
    pub coefs: Vec<(usize, f64)>,
    /// Right-hand side.
    pub rhs: f64,
    /// Violation at the point over the coefficients' norm.
    pub efficacy: f64,
}

fn frac(v: f64) -> f64 {
    v - v.floor()
}

/// One column of a row after the bound shift.
struct Shifted {
    column: usize,
    integer: bool,
    /// `x = bound + sign * z` (`sign` is +1 from the lower bound, -1 from the upper).
    bound: f64,
    sign: f64,
    /// The coefficient of `z`.
    coef: f64,
    /// `z` at the point.
    value: f64,
}

/// The best MIR cut of `a'x <= beta` at `x` within the box `lower..upper` (see the module
/// documentation), if one is violated enough.
pub(crate) fn mir(
    row: &[(usize, f64)],
    beta: f64,
    integer: &[bool],
    lower: &[f64],
    upper: &[f64],
    x: &[f64],
) -> Option<Cut> {
    mir_inexact(row, beta, 0.0, integer, lower, upper, x)
}

/// [`mir`] of a row known only up to `beta_err`: `a'x <= beta + beta_err` holds at every
/// feasible point (an aggregated row's rounding, [`aggregated_mir`]).
fn mir_inexact(
    row: &[(usize, f64)],
    beta: f64,
    beta_err: f64,
    integer: &[bool],
    lower: &[f64],
    upper: &[f64],
    x: &[f64],
) -> Option<Cut> {
    let mut beta = beta;
    // Every magnitude that goes into the shifted `beta`: its rounding error is at most about
    // `(terms + 1) u` of their sum (`u = EPSILON / 2`, one rounding per product and per
    // subtraction; `(terms + 2) EPSILON` is taken), which may be far above `|beta|` when the
    // terms cancel (1e15 coefficients at 1e12 bounds).
    let mut magnitude = beta.abs();
    let mut cols = Vec::with_capacity(row.len());
    for &(j, a) in row {
        if a == 0.0 {
            continue;
        }
        let (l, u) = (lower[j], upper[j]);
        // An empty (or NaN) box holds no point: no cut is needed from this row.
        if !(l <= u) {
            return None;
        }
        let v = x[j].clamp(l, u);
        let from_lower = if l.is_finite() && u.is_finite() {
            v - l <= u - v
        } else if l.is_finite() {
            true
        } else if u.is_finite() {
            false
        } else {
            return None;
        };
        let (bound, sign) = if from_lower { (l, 1.0) } else { (u, -1.0) };
        beta -= a * bound;
        magnitude += (a * bound).abs();
        cols.push(Shifted {
            column: j,
            integer: integer[j],
            bound,
            sign,
            coef: a * sign,
            value: (v - bound) * sign,
        });
    }
    if !beta.is_finite() || !cols.iter().any(|c| c.integer) {
        return None;
    }
    let beta_err = beta_err + (cols.len() as f64 + 2.0) * f64::EPSILON * magnitude;
    if !beta_err.is_finite() {
        return None;
    }
    let mut deltas: Vec<f64> = Vec::new();
    for c in &cols {
        let width = upper[c.column] - lower[c.column];
        if c.integer && c.value > 1e-6 && c.value < width - 1e-6 && c.coef.abs() > 1e-9 {
            let d = c.coef.abs();
            if !deltas.iter().any(|&e| (e - d).abs() <= 1e-9 * d) {
                deltas.push(d);
            }
        }
    }
    let mut best: Option<(Cut, f64)> = None;
    let try_delta = |delta: f64, best: &mut Option<(Cut, f64)>| {
        if let Some(cut) = mir_with(&cols, beta, beta_err, delta, x) {
            if best.as_ref().map_or(true, |b| cut.efficacy > b.0.efficacy) {
                *best = Some((cut, delta));
            }
        }
    };
    for &d in &deltas {
        try_delta(d, &mut best);
    }
    // Multiples of the best divisor (the c-MIR's second step).
    if let Some(d) = best.as_ref().map(|b| b.1) {
        for k in [2.0, 4.0, 8.0] {
            try_delta(k * d, &mut best);
        }
    }
    best.map(|b| b.0).filter(|c| c.efficacy > MIN_EFFICACY)
}

/// The MIR cut of the shifted row for divisor `delta`, in the original columns; the exact
/// shifted side lies within `beta_err` of `beta`.
fn mir_with(cols: &[Shifted], beta: f64, beta_err: f64, delta: f64, x: &[f64]) -> Option<Cut> {
    let b = beta / delta;
    // The exact `b` lies within `err` of the computed one (the division's rounding too).
    let err = beta_err / delta + 2.0 * f64::EPSILON * b.abs();
    if !(err <= 1e-6) {
        return None;
    }
    // With `f0` at least `err` inside `[F0_MIN, 1 - F0_MIN]`, `floor` is the same for every
    // `b` within `err`; the MIR is that of the side `b + err` (a valid side, at least the
    // exact one), whose fraction is `frac(b) + err` (`b - floor(b)` is exact).
    let f0 = frac(b);
    if f0 < F0_MIN + err || f0 > 1.0 - F0_MIN - err {
        return None;
    }
    let f0 = f0 + err;
    let mut rhs = b.floor();
    let mut coefs = Vec::with_capacity(cols.len());
    let mut scale = 0.0f64;
    for c in cols {
        let a = c.coef / delta;
        let g = if c.integer {
            let fj = frac(a);
            a.floor() + (fj - f0).max(0.0) / (1.0 - f0)
        } else if a < 0.0 {
            a / (1.0 - f0)
        } else {
            0.0
        };
        if g == 0.0 {
            continue;
        }
        // g z = g sign (x - bound): back in x.
        let gx = g * c.sign;
        rhs += gx * c.bound;
        scale = scale.max(gx.abs());
        coefs.push((c.column, gx));
    }
    if coefs.is_empty() || !rhs.is_finite() || scale == 0.0 {
        return None;
    }
    let smallest = coefs
        .iter()
        .map(|c| c.1.abs())
        .fold(f64::INFINITY, f64::min);
    if scale / smallest > MAX_DYNAMISM {
        return None;
    }
    // Normalise to a largest coefficient of 1 and pad the side outwards.
    for c in &mut coefs {
        c.1 /= scale;
    }
    let mut rhs = rhs / scale;
    let magnitude = coefs
        .iter()
        .map(|&(j, a)| (a * x[j]).abs())
        .fold(rhs.abs(), f64::max)
        .max(1.0);
    rhs += PAD * magnitude * (coefs.len() as f64 + 1.0);
    let activity: f64 = coefs.iter().map(|&(j, a)| a * x[j]).sum();
    let norm = coefs.iter().map(|c| c.1 * c.1).sum::<f64>().sqrt();
    Some(Cut {
        efficacy: (activity - rhs) / norm,
        coefs,
        rhs,
    })
}

/// The linear rows of `program` as `a'x <= beta` (equalities in both directions), without the
/// single-entry rows (bounds, whose MIR is the bound itself).
fn linear_rows(program: &ConeProgram) -> Vec<(Vec<(usize, f64)>, f64)> {
    let rows = program.a.rows();
    let mut out = Vec::new();
    let mut start = 0;
    for cone in &program.cones {
        let d = cone.dim();
        let both = match cone {
            Cone::Zero(_) => true,
            Cone::Nonnegative(_) => false,
            _ => {
                start += d;
                continue;
            }
        };
        for (r, row) in rows.iter().enumerate().skip(start).take(d) {
            if row.len() < 2 {
                continue;
            }
            out.push((row.clone(), program.b[r]));
            if both {
                let neg = row.iter().map(|&(j, a)| (j, -a)).collect();
                out.push((neg, -program.b[r]));
            }
        }
        start += d;
    }
    out
}

/// Continuous columns that are integral at every feasible point: those an equality row
/// `+-x_j + sum_k a_k x_k = b` defines from integers, with `a_k` and `b` integral (the habit
/// of CBLIB's squared integers, `x = 1 + 3 z_1 + 8 z_2 + ...`). MIR may treat them as integers.
pub(crate) fn implied_integers(program: &ConeProgram, integer: &[bool]) -> Vec<bool> {
    let mut out = integer.to_vec();
    let rows = program.a.rows();
    let mut start = 0;
    let integral = |v: f64| v == v.round();
    for cone in &program.cones {
        let d = cone.dim();
        if matches!(cone, Cone::Zero(_)) {
            for (r, row) in rows.iter().enumerate().skip(start).take(d) {
                let continuous: Vec<&(usize, f64)> =
                    row.iter().filter(|(j, _)| !integer[*j]).collect();
                if let [&(j, a)] = continuous[..] {
                    let others_integral = row.iter().all(|&(k, v)| k == j || integral(v / a.abs()));
                    if a.abs() > 0.0 && others_integral && integral(program.b[r] / a.abs()) {
                        out[j] = true;
                    }
                }
            }
        }
        start += d;
    }
    out
}

/// Outer approximations of the second-order cones at `x`, as rows `a'x <= beta`: for a cone
/// `s = b - A x`, `s_0 >= ||t||` with `t = s_{1..}`, the tangent `s_0 >= u't`, `u = t*/||t*||`
/// at the point's `t* != 0` (valid for the whole cone by Cauchy-Schwarz). They are implied by
/// the cones, so they are only aggregated with the linear rows, never appended.
fn cone_tangents(program: &ConeProgram, x: &[f64]) -> Vec<(Vec<(usize, f64)>, f64)> {
    let rows = program.a.rows();
    let mut out = Vec::new();
    let mut start = 0;
    for cone in &program.cones {
        let d = cone.dim();
        if let Cone::SecondOrder(_) = cone {
            if d >= 2 {
                let s: Vec<f64> = (start..start + d)
                    .map(|r| program.b[r] - rows[r].iter().map(|&(j, a)| a * x[j]).sum::<f64>())
                    .collect();
                let norm = s[1..].iter().map(|v| v * v).sum::<f64>().sqrt();
                if norm > 1e-9 {
                    // (A_0 - sum u_i A_i) x <= b_0 - sum u_i b_i.
                    let mut dense: Vec<(usize, f64)> = rows[start].clone();
                    let mut beta = program.b[start];
                    for (i, r) in (start + 1..start + d).enumerate() {
                        let u = s[i + 1] / norm;
                        if u != 0.0 {
                            dense.extend(rows[r].iter().map(|&(j, a)| (j, -u * a)));
                            beta -= u * program.b[r];
                        }
                    }
                    out.push((merge(dense), beta));
                }
            }
        }
        start += d;
    }
    out
}

/// Sparse entries with duplicate columns summed (and zeros dropped), by column.
fn merge(mut entries: Vec<(usize, f64)>) -> Vec<(usize, f64)> {
    entries.sort_by_key(|e| e.0);
    let mut out: Vec<(usize, f64)> = Vec::with_capacity(entries.len());
    for (j, a) in entries {
        match out.last_mut() {
            Some(last) if last.0 == j => last.1 += a,
            _ => out.push((j, a)),
        }
    }
    out.retain(|e| e.1 != 0.0);
    out
}

/// At most this many rows are added to a starting row to remove its continuous columns:
/// tls4's demand rows have four product columns, each removed with a cone's tangent, which
/// brings in four squared counts, each removed with the equality that defines it (and the
/// squared multiplicities after them).
const MAX_AGGREGATIONS: usize = 12;

/// A cut binds at a point when its slack there is at most this share of `max(1, |rhs|)`.
const BINDING_TOL: f64 = 1e-4;

/// The columns an aggregation may remove: the continuous ones (implied integers too: their
/// defining equality replaces them by the integers they are made of), and the general
/// integers of an equality with other columns (tls4's squared multiplicities,
/// `M = 1 + 3 z_1 + 8 z_2 + ...`, declared in 1..=100, whose bound shift loses nearly everything,
/// where the binaries' `[0, 1]` boxes lose little). Any column may be removed without harm
/// to validity: the aggregated row is a nonnegative combination of valid rows either way; the
/// choice only decides which MIR inequalities are tried.
fn eliminable(program: &ConeProgram, declared: &[bool], lower: &[f64], upper: &[f64]) -> Vec<bool> {
    let mut in_equality = vec![false; program.n];
    let rows = program.a.rows();
    let mut start = 0;
    for cone in &program.cones {
        let d = cone.dim();
        if matches!(cone, Cone::Zero(_)) {
            for row in rows.iter().skip(start).take(d).filter(|r| r.len() >= 2) {
                for &(j, _) in row {
                    in_equality[j] = true;
                }
            }
        }
        start += d;
    }
    (0..program.n)
        .map(|j| !declared[j] || (in_equality[j] && upper[j] - lower[j] > 1.5))
        .collect()
}

/// The best MIR cut from `rows[start]` and its aggregations (SCIP's c-MIR heuristic): while
/// the row has a column to `eliminate` ([`eliminable`]) strictly inside its bounds at the
/// point (where the bound shift loses the most), another row with that column (the tightest at the point among
/// those whose nonnegative multiple cancels it) is added to remove it, and MIR is tried on
/// every row so obtained. A nonnegative combination of valid rows is valid.
#[allow(clippy::too_many_arguments)]
fn aggregated_mir(
    start: usize,
    rows: &[(Vec<(usize, f64)>, f64)],
    by_column: &[Vec<usize>],
    integer: &[bool],
    lower: &[f64],
    upper: &[f64],
    x: &[f64],
    slack: &[f64],
    eliminate: &[bool],
) -> Option<Cut> {
    let (row, mut beta) = rows[start].clone();
    // Sorted by column, for the look-ups below.
    let mut row = merge(row);
    // What the rounding of the aggregations may have moved the row by over the root box:
    // `row'x <= beta + beta_err` holds at every feasible point.
    let mut beta_err = 0.0f64;
    let mut used = vec![start];
    let mut best = mir(&row, beta, integer, lower, upper, x);
    for _ in 0..MAX_AGGREGATIONS {
        // The removable column farthest from its bounds.
        let pick = row
            .iter()
            .filter(|(j, _)| eliminate[*j])
            .map(|&(j, a)| {
                let dist = (x[j] - lower[j]).min(upper[j] - x[j]);
                (j, a, if dist.is_nan() { f64::INFINITY } else { dist })
            })
            .filter(|e| e.2 > 1e-6)
            .max_by(|a, b| a.2.total_cmp(&b.2));
        let Some((j, a, _)) = pick else { break };
        let other = by_column[j]
            .iter()
            .copied()
            .filter(|q| !used.contains(q))
            .filter_map(|q| {
                let c = rows[q].0.iter().find(|e| e.0 == j)?.1;
                let lambda = -a / c;
                (lambda > 0.0 && lambda.is_finite()).then_some((q, lambda))
            })
            .min_by(|p, q| slack[p.0].total_cmp(&slack[q.0]));
        let Some((q, lambda)) = other else { break };
        used.push(q);
        let mut entries = row.clone();
        entries.extend(rows[q].0.iter().map(|&(k, v)| (k, lambda * v)));
        entries.push((j, 0.0));
        let merged = merge(entries);
        // Rounding of this step: a coefficient `fl(a + fl(lambda v))` is within
        // `EPSILON (|a| + |lambda v|)` of the exact one, which moves the row by at most that
        // times `max(|l_k|, |u_k|)` over the box; the side likewise. Column `j` cancels up to
        // rounding and what is left of it is dropped: its whole exact leftover (the computed
        // one and the rounding) is accounted the same way. Over an unbounded column nothing
        // bounds the error: the aggregation stops.
        let reach = |k: usize| lower[k].abs().max(upper[k].abs());
        let coef = |r: &[(usize, f64)], k: usize| {
            r.binary_search_by_key(&k, |e| e.0).map_or(0.0, |i| r[i].1)
        };
        let mut step_err = f64::EPSILON * (beta.abs() + (lambda * rows[q].1).abs());
        for &(k, v) in &rows[q].0 {
            let mut e = f64::EPSILON * (coef(&row, k).abs() + (lambda * v).abs());
            if k == j {
                e += coef(&merged, j).abs();
            }
            if e != 0.0 {
                step_err += e * reach(k);
            }
        }
        // Summing the bounds rounds too: a relative 1e-12 covers it.
        beta_err = (beta_err + step_err) * (1.0 + 1e-12);
        if !beta_err.is_finite() {
            break;
        }
        row = merged;
        row.retain(|e| e.0 != j);
        beta += lambda * rows[q].1;
        if let Some(c) = mir_inexact(&row, beta, beta_err, integer, lower, upper, x) {
            if best.as_ref().map_or(true, |b| c.efficacy > b.efficacy) {
                best = Some(c);
            }
        }
    }
    best
}

/// The label of the statement that [`append_cuts`] records for the cut rows.
pub(crate) const CUT_STATEMENT: &str = "branch-and-bound root cuts";

/// The display role of each cut row.
pub(crate) const CUT_ROLE: &str = "MIR cut";

/// `program` with `cuts` appended as a nonnegative block of rows.
fn append_cuts(program: &ConeProgram, cuts: &[Cut]) -> ConeProgram {
    let mut out = program.clone();
    let m = program.m();
    let statement = out.statements.len();
    out.statements.push(StatementInfo {
        label: CUT_STATEMENT.into(),
        kind: StatementKind::Constraint,
    });
    let mut triplets: Vec<(usize, usize, f64)> = program.a.triplets().collect();
    for (i, cut) in cuts.iter().enumerate() {
        for &(j, a) in &cut.coefs {
            triplets.push((m + i, j, a));
        }
        out.b.push(cut.rhs);
        out.rows.push(RowOrigin {
            statement,
            index: i,
            tags: RowTags {
                role: Some(CUT_ROLE.into()),
                ..RowTags::default()
            },
        });
    }
    out.a = CscMatrix::from_triplets(m + cuts.len(), program.n, triplets);
    out.cones.push(Cone::Nonnegative(cuts.len()));
    out
}

/// The MIR cuts of `base`'s linear rows (and their aggregations) violated at `x`, the most
/// efficient first, each once. `prep` is `base` prepared: its root box (implied integers'
/// sides rounded inwards) is the box of every bound shift, so each cut holds at every
/// feasible point of `base` whichever relaxation `x` comes from (a node's point gives
/// globally valid cuts too).
fn separate(
    base: &ConeProgram,
    prep: &Prepared<'_>,
    x: &[f64],
    options: &SolveOptions,
) -> Vec<Cut> {
    let p = prep.program.as_ref();
    let declared: Vec<bool> = prep.integer_of.iter().map(Option::is_some).collect();
    let integer = implied_integers(base, &declared);
    // Implied integers take integral values: their root box may be rounded inwards.
    let (mut lo, mut up) = (prep.col_lower.clone(), prep.col_upper.clone());
    for j in 0..p.n {
        if integer[j] && prep.integer_of[j].is_none() {
            let (l, u) = (
                (lo[j] - options.int_tol).ceil(),
                (up[j] + options.int_tol).floor(),
            );
            // No integral value in the box: the program is infeasible and the search
            // will say so; the box is left as it is.
            if l <= u {
                (lo[j], up[j]) = (l, u);
            }
        }
    }
    // Rows of `base` (the appended bound rows are single entries) and the cones'
    // tangents at the point, to aggregate with.
    let mut rows = linear_rows(base);
    let linear = rows.len();
    // A cut denser than every row would densify the relaxation's factorisation (each
    // node pays for it): cuts are at most as long as the longest linear row.
    let longest = rows.iter().map(|r| r.0.len()).max().unwrap_or(0);
    rows.extend(cone_tangents(base, x));
    let mut by_column: Vec<Vec<usize>> = vec![Vec::new(); p.n];
    for (q, (row, _)) in rows.iter().enumerate() {
        for &(j, _) in row {
            by_column[j].push(q);
        }
    }
    let slack: Vec<f64> = rows
        .iter()
        .map(|(row, beta)| beta - row.iter().map(|&(j, a)| a * x[j]).sum::<f64>())
        .collect();
    let eliminate = eliminable(base, &declared, &lo, &up);
    let mut cuts: Vec<Cut> = (0..linear)
        .filter(|&q| rows[q].0.iter().any(|e| integer[e.0]))
        .filter_map(|q| {
            aggregated_mir(
                q, &rows, &by_column, &integer, &lo, &up, x, &slack, &eliminate,
            )
        })
        .filter(|c| c.coefs.len() <= longest)
        // Cuts over continuous columns (Big-M rows) cost more per node than they save:
        // on CBLIB's clay instances they doubled the time per node for no fewer nodes,
        // and on tls4 the integer-only ones alone gave the better bound.
        .filter(|c| c.coefs.iter().all(|e| integer[e.0]))
        .collect();
    // The same cut from several starting rows is kept once.
    cuts.sort_by(|a, b| b.efficacy.total_cmp(&a.efficacy));
    cuts.dedup_by(|a, b| {
        a.coefs.len() == b.coefs.len()
            && (a.rhs - b.rhs).abs() <= 1e-9 * a.rhs.abs().max(1.0)
            && a.coefs
                .iter()
                .zip(&b.coefs)
                .all(|(p, q)| p.0 == q.0 && (p.1 - q.1).abs() <= 1e-9)
    });
    cuts
}

/// What the root cut rounds did.
#[derive(Clone, Debug, Default)]
pub(crate) struct CutRounds {
    /// The program with the cuts appended (`None` when no cut was found).
    pub program: Option<ConeProgram>,
    /// Cuts appended.
    pub cuts: usize,
    /// Rounds run.
    pub rounds: usize,
    /// The root relaxation's bound before and after the cuts (stored minimisation).
    pub bounds: (f64, f64),
}

/// Rounds of MIR cuts at the root of `program` (see the module documentation): each solves
/// the root relaxation of the program with the cuts so far, separates, and appends the most
/// efficient violated cuts, until a round finds none, raises the bound by less than
/// [`MIN_GAIN`], the cut budget is spent, or the deadline passes.
pub(crate) fn root_cuts<S: Relaxation>(
    relaxation: &S,
    program: &ConeProgram,
    options: &SolveOptions,
    deadline: Option<Instant>,
) -> Result<CutRounds, SolverError> {
    let mut out = CutRounds {
        bounds: (f64::NAN, f64::NAN),
        ..CutRounds::default()
    };
    // Programs with compiler-made one-hot groups (the planners) solve in a few nodes by
    // branching on the groups: the rounds would only add root solves to them.
    if program.integers.is_empty() || options.relax_integers || !program.groups.is_empty() {
        return Ok(out);
    }
    let budget = (CUTS_PER_INTEGER * program.integers.len()).max(20);
    let mut current: Option<ConeProgram> = None;
    let mut last_bound = f64::NEG_INFINITY;
    let mut appended = 0;
    let mut all_cuts: Vec<Cut> = Vec::new();
    let mut accepted: Option<(Vec<Cut>, Vec<f64>)> = None;
    // Each round measures the program with the cuts so far (accepted when they raised the
    // bound enough), then separates at its point; the last one only measures.
    for round in 0..=ROUNDS {
        if deadline.is_some_and(|d| Instant::now() >= d) {
            break;
        }
        let base = current.as_ref().unwrap_or(program);
        let Some(prep) = prepare(base, options.int_tol)? else {
            break;
        };
        let p = prep.program.as_ref();
        let problem = RelaxationProblem {
            program: p,
            rows: &prep.rows,
            lower: &prep.lower,
            upper: &prep.upper,
            scales: prep.scales.as_deref(),
        };
        let mut session = relaxation.setup(&problem, options, deadline)?;
        let r = session.solve(&prep.lower, &prep.upper);
        if !matches!(r.status, RelaxStatus::Solved) || !r.bound.is_finite() {
            break;
        }
        let bound = r.bound.min(r.objective);
        if round == 0 {
            out.bounds = (bound, bound);
        } else if bound - last_bound < MIN_GAIN * bound.abs().max(1.0) {
            break;
        } else {
            out.program = current.clone();
            out.cuts = appended;
            out.rounds = round;
            out.bounds.1 = bound;
            accepted = Some((all_cuts.clone(), session.x()[..p.n].to_vec()));
        }
        last_bound = bound;
        if round == ROUNDS || appended >= budget {
            break;
        }
        let x = session.x()[..p.n].to_vec();
        let fractional = prep
            .rows
            .iter()
            .any(|row| (x[row.column] - x[row.column].round()).abs() > options.int_tol);
        if !fractional {
            break;
        }
        let mut cuts = separate(base, &prep, &x, options);
        if cuts.is_empty() {
            break;
        }
        cuts.sort_by(|a, b| b.efficacy.total_cmp(&a.efficacy));
        cuts.truncate(CUTS_PER_ROUND.min(budget - appended));
        appended += cuts.len();
        current = Some(append_cuts(base, &cuts));
        all_cuts.extend(cuts);
    }
    // Cuts the last accepted round's point leaves slack are dropped: on a convex relaxation
    // that point stays optimal without them, so the root bound is the same, and each node
    // solves a smaller system (tls4: 34 of 132 cuts bind, and with them the search finishes
    // in 12,116 nodes and 25 s; with all of them it made 7,025 nodes in 60 s and did not
    // finish, measured when 37 of 126 bound).
    if let (Some(_), Some((list, x))) = (&out.program, &accepted) {
        let binding: Vec<Cut> = list
            .iter()
            .filter(|c| {
                let activity: f64 = c.coefs.iter().map(|&(j, a)| a * x[j]).sum();
                activity >= c.rhs - BINDING_TOL * c.rhs.abs().max(1.0)
            })
            .cloned()
            .collect();
        out.cuts = binding.len();
        out.program = Some(append_cuts(program, &binding));
    }
    // Every node pays for the cut rows: they are kept only when they moved the root bound
    // visibly.
    if out.bounds.1 - out.bounds.0 < MIN_TOTAL_GAIN * out.bounds.0.abs().max(1.0) {
        out.program = None;
        out.cuts = 0;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    use super::super::prepare::{line_range, BADLY_SCALED};
    use super::super::ClarabelRelaxation;
    use crate::{BranchAndBound, Solver, Status};
    use riskcone_dsl::{CompileOptions, Model};

    /// max a + b + c + d + w/2  s.t.  2a + 2b + 2c + 2d <= 7,  a + w <= 2.7,  a..d integers in
    /// 0..=3, w in [0, 2]. The relaxation reaches 3.5 + 1 = 4.5 (by hand); the MIR of the first
    /// row for delta = 2 is a + b + c + d <= 3, so the root bound falls to 4 (an 11% gain,
    /// above the 2% that keeps cuts) and the optimum is 4 (a = 0, w = 2).
    fn small_integer_program() -> ConeProgram {
        let mut m = Model::new();
        m.set_compile_options(CompileOptions {
            presolve: false,
            ..Default::default()
        });
        let a = m.add_integer("a", 0.0, 3.0).unwrap();
        let b = m.add_integer("b", 0.0, 3.0).unwrap();
        let c = m.add_integer("c", 0.0, 3.0).unwrap();
        let d = m.add_integer("d", 0.0, 3.0).unwrap();
        let w = m.add_bounded("w", 0.0, 2.0).unwrap();
        m.add((2.0 * a + 2.0 * b + 2.0 * c + 2.0 * d).leq(7.0))
            .unwrap();
        m.add((1.0 * a + 1.0 * w).leq(2.7)).unwrap();
        m.maximize(1.0 * a + 1.0 * b + 1.0 * c + 1.0 * d + 0.5 * w);
        m.compile().unwrap()
    }

    #[test]
    fn root_cuts_hold_at_every_feasible_point_and_keep_the_optimum() {
        let p = small_integer_program();
        let rounds = root_cuts(
            &ClarabelRelaxation::default(),
            &p,
            &SolveOptions::default(),
            None,
        )
        .unwrap();
        assert!(
            rounds.cuts > 0,
            "the root point is fractional and a row cuts it"
        );
        let cut = rounds.program.expect("cuts appended");
        assert_eq!(cut.m(), p.m() + rounds.cuts);
        // Brute force over the integers, w at its best value min(2, 2.7 - a): the optimum,
        // and every feasible point (w on a grid) satisfies the cut program's rows.
        let mut best = f64::NEG_INFINITY;
        for code in 0..256usize {
            let z: Vec<f64> = (0..4).map(|i| ((code >> (2 * i)) & 3) as f64).collect();
            for wk in 0..=20 {
                let mut x = z.clone();
                x.push(wk as f64 * 0.1);
                if p.max_violation(&x) <= 1e-12 {
                    assert!(cut.max_violation(&x) <= 1e-7, "cut off {x:?}");
                    best = best.max(p.objective_value(&x));
                }
            }
            let mut x = z.clone();
            x.push((2.7 - z[0]).min(2.0));
            if p.max_violation(&x) <= 1e-12 {
                best = best.max(p.objective_value(&x));
            }
        }
        let sol = BranchAndBound::new()
            .solve(&p, &SolveOptions::default())
            .unwrap();
        assert_eq!(sol.status, Status::Optimal);
        assert!(
            (sol.objective.unwrap() - best).abs() < 1e-6,
            "{:?} vs {best}",
            sol.objective
        );
    }

    #[test]
    fn cut_rows_do_not_make_the_program_badly_scaled() {
        // A cut row spanning 1e9 (beyond BADLY_SCALED) beside the user's rows (entries 1
        // and 2): skipped by position, as the search skips its cut rows, the user's program
        // decides the scaling and stays well scaled; counted as a user row, it makes the
        // program badly scaled.
        let p = small_integer_program();
        let cut = Cut {
            coefs: vec![(0, 1.0), (1, 1e-9)],
            rhs: 10.0,
            efficacy: 0.0,
        };
        let with_cut = append_cuts(&p, &[cut]);
        assert_eq!(with_cut.m(), p.m() + 1);
        assert!(line_range(&p, None, 0..0) <= BADLY_SCALED);
        assert!(line_range(&with_cut, None, p.m()..with_cut.m()) <= BADLY_SCALED);
        assert!(line_range(&with_cut, None, 0..0) > BADLY_SCALED);
        assert!(
            prepare(&with_cut, 1e-6)
                .unwrap()
                .expect("feasible")
                .badly_scaled
        );
    }

    #[test]
    fn squared_integers_are_implied_integers_and_tangents_hold_on_the_cone() {
        // v = 1 + 3 z1 + 8 z2 (z binary: v in {1, 4, 9, 12}, integral by hand); y, free in
        // an inequality only, stays continuous. The cone (t, y, v) has t >= ||(y, v)||.
        let mut m = Model::new();
        m.set_compile_options(CompileOptions {
            presolve: false,
            ..Default::default()
        });
        let z1 = m.add_binary("z1").unwrap();
        let z2 = m.add_binary("z2").unwrap();
        let v = m.add_bounded("v", 0.0, 20.0).unwrap();
        let y = m.add_bounded("y", -5.0, 5.0).unwrap();
        let t = m.add_bounded("t", 0.0, 30.0).unwrap();
        m.add((1.0 * v - 3.0 * z1 - 8.0 * z2).eq_to(1.0)).unwrap();
        m.add((1.0 * y + 1.0 * z1).leq(3.0)).unwrap();
        m.add(riskcone_dsl::norm2(vec![1.0 * y, 1.0 * v]).leq(t))
            .unwrap();
        m.minimize(1.0 * t);
        let p = m.compile().unwrap();
        let integer: Vec<bool> = (0..p.n).map(|j| p.integers.contains(&j)).collect();
        let implied = implied_integers(&p, &integer);
        assert!(implied[v.index()] && !implied[y.index()] && !implied[t.index()]);
        // Tangents at a point off the cone's axis hold at points of the cone (by hand:
        // t = ||(y, v)|| exactly, and above it).
        let mut x0 = vec![0.0; p.n];
        (x0[y.index()], x0[v.index()], x0[t.index()]) = (1.0, 2.0, 1.0);
        let tangents = cone_tangents(&p, &x0);
        assert!(!tangents.is_empty());
        for (yv, vv) in [(3.0f64, 4.0f64), (-2.0, 0.5), (0.0, 7.0)] {
            for extra in [0.0, 0.3] {
                let mut x = vec![0.0; p.n];
                (x[y.index()], x[v.index()]) = (yv, vv);
                x[t.index()] = (yv * yv + vv * vv).sqrt() + extra;
                for (row, beta) in &tangents {
                    let act: f64 = row.iter().map(|&(j, a)| a * x[j]).sum();
                    assert!(act <= beta + 1e-12, "{act} > {beta}");
                }
            }
        }
    }

    #[test]
    fn mir_of_a_knapsack_row_cuts_off_the_fractional_point() {
        // 2 z1 + 2 z2 <= 3, z binary: the point (0.75, 0.75) satisfies the row; every integer
        // point has z1 + z2 <= 1 (by hand: (1, 1) weighs 4). The MIR for delta = 2 is
        // z1 + z2 <= 1 (f0 = 1/2, f_j = 0), violated there by 0.5, efficacy 0.5 / sqrt 2.
        let row = [(0, 2.0), (1, 2.0)];
        let integer = [true, true];
        let (l, u) = ([0.0, 0.0], [1.0, 1.0]);
        let x = [0.75, 0.75];
        let cut = mir(&row, 3.0, &integer, &l, &u, &x).expect("a cut");
        let a: Vec<f64> = cut.coefs.iter().map(|c| c.1).collect();
        // Normalised to a largest coefficient of 1: x1 + x2 <= 1 (and the pad).
        assert_eq!(cut.coefs.len(), 2);
        assert!(a.iter().all(|&v| (v - 1.0).abs() < 1e-12));
        assert!((cut.rhs - 1.0).abs() < 1e-6);
        assert!((cut.efficacy - 0.5 / 2f64.sqrt()).abs() < 1e-6);
        // Every integer point of the row satisfies the cut.
        for z1 in 0..=1 {
            for z2 in 0..=1 {
                if 2 * z1 + 2 * z2 <= 3 {
                    let lhs: f64 = cut.coefs.iter().map(|&(j, a)| a * [z1, z2][j] as f64).sum();
                    assert!(lhs <= cut.rhs);
                }
            }
        }
    }

    #[test]
    fn mir_accounts_for_the_rounding_of_a_cancelling_side() {
        // 1.5 z + 1e16 y <= beta with y >= y_l = 1 + 10 / 2^40 and z in 0..=6: the shifted
        // side beta - 1e16 y_l is 4.5298... exactly, but 1e16 y_l rounds up by 0.53 (an ulp
        // there is 2), so it is computed as 4: floor(4 / 1.5) = 2 would cut off z = 3 at
        // y = y_l, which is feasible (checked below in integers, in units of 2^-40).
        let y_l = 1.0 + 10.0 / 2f64.powi(40);
        let beta = 1e16 * y_l + 4.0;
        let scaled = |v: f64| (v * 2f64.powi(40)) as i128;
        assert_eq!(scaled(y_l), (1i128 << 40) + 10);
        assert!(9 * (1i128 << 39) + 10_000_000_000_000_000 * scaled(y_l) <= scaled(beta));
        let row = [(0, 1.5), (1, 1e16)];
        // z = 2.6 is nearer its lower bound: the shift keeps z and moves y to y_l.
        let (l, u) = ([0.0, y_l], [6.0, y_l + 1.0]);
        let cut = mir(&row, beta, &[true, false], &l, &u, &[2.6, y_l]);
        if let Some(cut) = cut {
            let lhs: f64 = cut.coefs.iter().map(|&(j, a)| a * [3.0, y_l][j]).sum();
            assert!(lhs <= cut.rhs, "{cut:?} cuts off z = 3");
        }
    }

    #[test]
    fn mir_cuts_hold_on_every_integer_point_of_random_rows() {
        // Rows a'z + c y <= beta with three integers in 0..=3 and one continuous y in [0, 2]:
        // the cut must hold at every integer point z and every y feasible with it. The cut
        // is linear in y, so its worst case is at an end of y's feasible range: 0, 2, or
        // the exact end (beta - a'z) / c clipped to [0, 2]; a grid of y is checked too.
        let mut seed = 12345u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 33) as f64 / (1u64 << 31) as f64) * 2.0 - 1.0
        };
        let integer = [true, true, true, false];
        let (l, u) = ([0.0; 4], [3.0, 3.0, 3.0, 2.0]);
        let mut found = 0;
        for _ in 0..300 {
            let row: Vec<(usize, f64)> = (0..4).map(|j| (j, 5.0 * next())).collect();
            let beta = 6.0 * next() + 2.0;
            let x = [1.5 + next(), 1.5 + next(), 1.5 + next(), 1.0 + next()];
            let Some(cut) = mir(&row, beta, &integer, &l, &u, &x) else {
                continue;
            };
            found += 1;
            for z0 in 0..=3 {
                for z1 in 0..=3 {
                    for z2 in 0..=3 {
                        let z = [z0 as f64, z1 as f64, z2 as f64];
                        let az: f64 = row[..3].iter().map(|&(j, a)| a * z[j]).sum();
                        let end = ((beta - az) / row[3].1).clamp(0.0, 2.0);
                        let grid = (0..=20).map(|yk| yk as f64 * 0.1);
                        for y in grid.chain([end]) {
                            let p = [z[0], z[1], z[2], y];
                            let act: f64 = row.iter().map(|&(j, a)| a * p[j]).sum();
                            // The exact end may miss the row by a rounding.
                            if act <= beta + 1e-12 * beta.abs().max(1.0) {
                                let lhs: f64 = cut.coefs.iter().map(|&(j, a)| a * p[j]).sum();
                                assert!(lhs <= cut.rhs + 1e-9, "{row:?} {beta} {cut:?} {p:?}");
                            }
                        }
                    }
                }
            }
        }
        assert!(found > 10, "only {found} cuts");
    }

    /// A random small MISOCP: continuous `x` in `[-4, 4]`, binaries, integers in `0..=3`,
    /// an implied integer defined from them by an equality; rows `a'v + c / 2 <= 3 / 2` (or
    /// `>= -3 / 2`, or `<= 9 / 2`) and a cone `||(a'v + c, a'v + c)|| <= a'v + c + 8` over
    /// all of them (`v`), and a linear objective plus a square; coefficients in `-2..=2`.
    fn random_program(
        (continuous, binaries, integers): (usize, usize, usize),
        numbers: &[i8],
    ) -> ConeProgram {
        let mut numbers = numbers.iter().cycle().map(|&v| f64::from(v));
        let mut m = Model::new();
        let mut vars = Vec::new();
        for i in 0..continuous {
            vars.push(m.add_bounded(&format!("x{i}"), -4.0, 4.0).unwrap());
        }
        for i in 0..binaries {
            vars.push(m.add_binary(&format!("z{i}")).unwrap());
        }
        for i in 0..integers {
            vars.push(m.add_integer(&format!("k{i}"), 0.0, 3.0).unwrap());
        }
        // `v = 1 + sum |c_k| y_k` over the integers `y`: continuous, integral through the
        // equality (as tls4's squared counts), so cuts may treat it as an integer and
        // aggregations may remove it or the integers it is made of.
        let v = m.add_bounded("v", -60.0, 60.0).unwrap();
        let mut definition = riskcone_dsl::AffExpr::from(v);
        for y in &vars[continuous..] {
            definition += -numbers.next().unwrap_or(0.0).abs() * *y;
        }
        m.add(definition.eq_to(1.0)).unwrap();
        vars.push(v);
        let mut form = |scale: f64| {
            let mut e = riskcone_dsl::AffExpr::from(scale * numbers.next().unwrap_or(0.0));
            for v in &vars {
                // About half the coefficients are zero.
                let c = numbers.next().unwrap_or(0.0);
                if c.abs() >= 2.0 {
                    e += (c - c.signum()) * *v;
                }
            }
            e
        };
        for r in 0..4 {
            let e = form(0.5);
            let c = match r {
                0 => e.leq(1.5),
                1 => e.geq(-1.5),
                _ => e.leq(4.5),
            };
            m.add(c).unwrap();
        }
        let (x1, x2, t) = (form(1.0), form(1.0), form(1.0) + 8.0);
        m.add(riskcone_dsl::norm2(vec![x1, x2]).leq(t)).unwrap();
        let (lin, sq) = (form(0.0), form(1.0));
        m.minimize(riskcone_dsl::QuadExpr::from(lin) + sq.square());
        m.compile().unwrap()
    }

    /// Root cuts cut off no integer point of the program: enumeration (which never sees
    /// the cuts' derivation) finds the same optimum with and without the cut rows, and its
    /// optimal point satisfies every cut. Programs whose rounds keep no cut prove nothing:
    /// enough of the cases must keep cuts (counted after the run).
    #[test]
    fn root_cuts_keep_the_enumerated_optimum() {
        use proptest::test_runner::{Config, RngSeed, TestRunner};
        let mut runner = TestRunner::new(Config {
            cases: 1500,
            rng_seed: RngSeed::Fixed(0x5eed_c075),
            failure_persistence: None,
            ..Config::default()
        });
        let with_cut_rows = std::cell::Cell::new(0usize);
        let strategy = (
            (1usize..=2, 1usize..=5, 0usize..=2),
            proptest::collection::vec(-3i8..=3, 40..=80),
        );
        let result = runner.run(&strategy, |(sizes, numbers)| {
            let p = random_program(sizes, &numbers);
            let o = SolveOptions {
                rel_gap: 1e-9,
                abs_gap: 1e-9,
                ..SolveOptions::default()
            };
            let rounds = root_cuts(&ClarabelRelaxation::default(), &p, &o, None).unwrap();
            let Some(cut) = rounds.program else {
                return Ok(());
            };
            with_cut_rows.set(with_cut_rows.get() + 1);
            let all = crate::Enumerate::default().solve(&p, &o).unwrap();
            let with_cuts = crate::Enumerate::default().solve(&cut, &o).unwrap();
            proptest::prop_assert_eq!(all.status, with_cuts.status);
            if let (Some(a), Some(b)) = (all.objective, with_cuts.objective) {
                proptest::prop_assert!((a - b).abs() <= 1e-6 * a.abs().max(1.0), "{} vs {}", a, b);
                // The cut rows alone (integer and implied-integer columns) at the point.
                let rows = cut.a.rows();
                for (row, &rhs) in rows.iter().zip(&cut.b).skip(p.m()) {
                    let act: f64 = row.iter().map(|&(j, v)| v * all.x[j]).sum();
                    proptest::prop_assert!(
                        act <= rhs + 1e-7,
                        "cut {:?} <= {} at {:?}",
                        row,
                        rhs,
                        all.x
                    );
                }
            }
            Ok(())
        });
        if let Err(e) = result {
            panic!("{e}");
        }
        // 157 of the 1500 keep cuts (measured with this seed); a change that made the rounds
        // keep far fewer would leave the property nearly untested.
        const MIN_CASES_WITH_CUTS: usize = 100;
        eprintln!("{} of 1500 programs kept root cuts", with_cut_rows.get());
        assert!(
            with_cut_rows.get() >= MIN_CASES_WITH_CUTS,
            "only {} of 1500 programs kept root cuts",
            with_cut_rows.get()
        );
    }
}

//! Checks of what a conic solver claims, made on the user's own program: a point's
//! feasibility, a lower bound from a dual point, an infeasibility (Farkas) certificate and an
//! improving ray. Nothing a backend reports is passed on to the user before one of these
//! checks has passed.
//!
//! The program is `min 1/2 x'Px + q'x + c` subject to `Ax + s = b`, `s in K`. For every `z` in
//! the dual cone `K*` and every feasible `x`, `z's = z'(b - Ax) >= 0`, so (weak duality, with
//! the tangent of the convex quadratic at any `x^`)
//!
//! ```text
//! f(x) >= c - b'z - 1/2 x^'P x^ + r'x,      r = q + P x^ + A'z,
//! ```
//!
//! and `min r'x` over a box that holds every feasible point is a number. A dual point from an
//! interior-point solver is in `K*` only to its accuracy, so it is projected onto `K*` first
//! ([`project_onto_dual`], one match arm per cone); the bound is then exact up to floating-point
//! rounding, which [`ROUNDING_MARGIN`] covers. A box side that is infinite where `r` is nonzero
//! gives no bound.
//!
//! The same inequality with `q = 0, P = 0` is Farkas' lemma: a `z in K*` with
//! `b'z < min_box (A'z)'x` proves that no point of the box is feasible.
//!
//! # Tolerances
//! - A point is accepted when every row `r` of a zero or nonnegative cone, and every other
//!   cone block, of `s = b - Ax` satisfies
//!   `violation <= `[`FEASIBILITY_TOL`]` * max(1, |b_r|, sum_j |A_rj x_j|)` (for a block, the
//!   largest over its rows; see [`ConeProgram::relative_violation`]), SCIP's relative
//!   feasibility tolerance.
//! - An infeasibility certificate must exclude every point of the box whose unbounded sides are
//!   cut at [`CERTIFICATE_RADIUS`] times the program's magnitude (`max(1, |b|, finite box
//!   bounds)`): points farther out than that are beyond what a double-precision solver can tell
//!   from infinity.
//! - An improving ray `d` must satisfy `-A d in K`, `P d = 0` and `q'd < 0`, each to
//!   [`FEASIBILITY_TOL`] relative to the size of the terms, so that every point of the ray
//!   passes the point check.

use riskcone_dsl::program::RowViolation;
use riskcone_dsl::{Cone, ConeProgram, CscMatrix};

/// Relative feasibility tolerance of an accepted point (see the [module docs](self)).
pub const FEASIBILITY_TOL: f64 = 1e-6;

/// The looser relative tolerance of a point reported at reduced accuracy
/// ([`Status::AlmostOptimal`](crate::Status::AlmostOptimal)).
pub const ALMOST_FEASIBILITY_TOL: f64 = 1e-4;

/// How far out, relative to the program's magnitude, an infeasibility certificate must exclude
/// points on the unbounded sides of the variable box.
pub const CERTIFICATE_RADIUS: f64 = 1e6;

/// Relative margin for floating-point rounding in a certified bound: the bound is lowered by
/// this times the sum of the magnitudes of the terms it adds up.
pub const ROUNDING_MARGIN: f64 = 1e-12;

/// A box `lower <= x <= upper` that holds every feasible point (infinite sides allowed).
#[derive(Clone, Copy, Debug)]
pub struct VariableBox<'a> {
    /// Lower bound per column.
    pub lower: &'a [f64],
    /// Upper bound per column.
    pub upper: &'a [f64],
}

/// True when `x` passes the point check of the [module docs](self) (integrality not checked).
pub fn point_passes(program: &ConeProgram, x: &[f64]) -> bool {
    point_violation(program, x).relative <= FEASIBILITY_TOL
}

/// The worst block of `x` ([`ConeProgram::relative_violation`]); wrong-length points are
/// infinitely violated.
pub fn point_violation(program: &ConeProgram, x: &[f64]) -> RowViolation {
    if x.len() != program.n {
        return RowViolation {
            row: 0,
            absolute: f64::INFINITY,
            relative: f64::INFINITY,
        };
    }
    program.relative_violation(x)
}

/// Move `z` into the dual cone of `cone`, in place: zero cone, anything (its dual is the whole
/// space); nonnegative, clipped at 0; second-order (self-dual), the Euclidean projection, with
/// the head then raised by the rounding of the tail's norm so that membership holds exactly;
/// exponential, power and PSD, [`Cone::project_dual`], or 0 where rounding left it outside.
pub fn project_onto_dual(cone: &Cone, z: &mut [f64]) {
    match cone {
        Cone::Zero(_) => {}
        Cone::Nonnegative(_) => z.iter_mut().for_each(|v| *v = v.max(0.0)),
        Cone::SecondOrder(_) => {
            let Some((head, tail)) = z.split_first_mut() else {
                return;
            };
            let norm = tail.iter().map(|v| v * v).sum::<f64>().sqrt();
            if norm > *head {
                if norm <= -*head {
                    *head = 0.0;
                    tail.iter_mut().for_each(|v| *v = 0.0);
                    return;
                }
                let alpha = 0.5 * (*head + norm);
                *head = alpha;
                tail.iter_mut().for_each(|v| *v *= alpha / norm);
            }
            let norm = tail.iter().map(|v| v * v).sum::<f64>().sqrt();
            let guard = norm * (1.0 + (tail.len() as f64 + 4.0) * f64::EPSILON);
            if *head < guard {
                *head = guard;
            }
        }
        Cone::Exponential | Cone::Power(_) | Cone::PsdTriangle(_) => {
            cone.project_dual(z);
            // The bound is valid only for a point exactly in K*: where rounding left the
            // projection outside, fall back to 0, which every dual cone holds.
            if cone.dual_violation(z) != 0.0 {
                z.iter_mut().for_each(|v| *v = 0.0);
            }
        }
    }
}

/// `z` projected onto the dual cone of every cone of `program` (NaN entries become 0).
pub fn dual_point(program: &ConeProgram, z: &[f64]) -> Vec<f64> {
    let mut out: Vec<f64> = z
        .iter()
        .map(|&v| if v.is_finite() { v } else { 0.0 })
        .collect();
    let mut start = 0;
    for cone in &program.cones {
        let end = start + cone.dim();
        project_onto_dual(cone, &mut out[start..end]);
        start = end;
    }
    out
}

/// `A'z`.
pub fn transpose_times(a: &CscMatrix, z: &[f64]) -> Vec<f64> {
    (0..a.n)
        .map(|j| {
            (a.colptr[j]..a.colptr[j + 1])
                .map(|k| a.nzval[k] * z[a.rowval[k]])
                .sum()
        })
        .collect()
}

/// `P x` with `P` symmetric from its stored upper triangle.
pub fn symmetric_times(p: &CscMatrix, x: &[f64]) -> Vec<f64> {
    let mut y = vec![0.0; p.n];
    for (r, c, v) in p.triplets() {
        y[r] += v * x[c];
        if r != c {
            y[c] += v * x[r];
        }
    }
    y
}

/// `min r'x` over the box and the sum of the magnitudes of its terms; `-inf` when an infinite
/// side meets a nonzero `r_j`.
fn box_minimum(r: &[f64], bounds: &VariableBox<'_>) -> (f64, f64) {
    let mut total = 0.0;
    let mut size = 0.0;
    for (j, &rj) in r.iter().enumerate() {
        let side = if rj > 0.0 {
            bounds.lower[j]
        } else if rj < 0.0 {
            bounds.upper[j]
        } else {
            continue;
        };
        let term = rj * side;
        if !term.is_finite() {
            return (f64::NEG_INFINITY, f64::INFINITY);
        }
        total += term;
        size += term.abs();
    }
    (total, size)
}

/// A lower bound on `1/2 x'Px + q'x + c` over the feasible points of `program` in `bounds`,
/// from the dual point `z` (any vector: it is projected onto `K*` here) and the primal point
/// `x_hat` (the tangent of the quadratic; any point gives a valid bound, the solver's gives the
/// tight one). `-inf` when it proves nothing (an infinite box side meets a nonzero residual,
/// or the data do not fit).
///
/// ```
/// use riskcone_backends::certificate::{dual_bound, VariableBox};
/// use riskcone_dsl::Model;
/// // min x s.t. x >= 2: the multiplier 1 of the row proves 2; 0.9 proves 1.8 with x in [0, 5].
/// let mut m = Model::new();
/// let x = m.add_var("x").unwrap();
/// m.add((1.0 * x).geq(2.0)).unwrap();
/// m.minimize(x * 1.0);
/// let p = m.compile().unwrap();
/// let open = VariableBox { lower: &[f64::NEG_INFINITY], upper: &[f64::INFINITY] };
/// // Exact up to the rounding margin (1e-12 of the terms' size).
/// assert!((dual_bound(&p, &[2.0], &[1.0], &open) - 2.0).abs() < 1e-11);
/// assert_eq!(dual_bound(&p, &[2.0], &[0.9], &open), f64::NEG_INFINITY);
/// let boxed = VariableBox { lower: &[0.0], upper: &[5.0] };
/// assert!((dual_bound(&p, &[2.0], &[0.9], &boxed) - 1.8).abs() < 1e-9);
/// ```
pub fn dual_bound(
    program: &ConeProgram,
    x_hat: &[f64],
    z: &[f64],
    bounds: &VariableBox<'_>,
) -> f64 {
    let n = program.n;
    if z.len() != program.m()
        || x_hat.len() != n
        || bounds.lower.len() != n
        || bounds.upper.len() != n
        || x_hat.iter().any(|v| !v.is_finite())
    {
        return f64::NEG_INFINITY;
    }
    let z = dual_point(program, z);
    let px = symmetric_times(&program.p, x_hat);
    let atz = transpose_times(&program.a, &z);
    let r: Vec<f64> = (0..n).map(|j| program.q[j] + px[j] + atz[j]).collect();
    let (box_term, box_size) = box_minimum(&r, bounds);
    if !box_term.is_finite() {
        return f64::NEG_INFINITY;
    }
    let quad: f64 = 0.5 * x_hat.iter().zip(&px).map(|(a, b)| a * b).sum::<f64>();
    let (bz, bz_size) = program
        .b
        .iter()
        .zip(&z)
        .fold((0.0, 0.0), |(s, m), (b, z)| (s + b * z, m + (b * z).abs()));
    let value = program.objective_constant - bz - quad + box_term;
    let size = program.objective_constant.abs() + bz_size + quad.abs() + box_size;
    let bound = value - ROUNDING_MARGIN * size;
    if bound.is_nan() {
        f64::NEG_INFINITY
    } else {
        bound
    }
}

/// The program's magnitude for [`CERTIFICATE_RADIUS`]: `max(1, |b|, finite box bounds)`.
fn magnitude(program: &ConeProgram, bounds: &VariableBox<'_>) -> f64 {
    program
        .b
        .iter()
        .chain(bounds.lower)
        .chain(bounds.upper)
        .filter(|v| v.is_finite())
        .fold(1.0f64, |m, v| m.max(v.abs()))
}

/// True when `z` (projected onto `K*` here) proves that no point of `bounds`, its unbounded
/// sides cut at [`CERTIFICATE_RADIUS`] times the program's magnitude, satisfies
/// `Ax + s = b, s in K`: `b'z < min (A'z)'x` over that box, with the rounding margin. When `z`
/// fails, it is tried once more with every entry below [`RAY_NOISE`] of its largest set to 0
/// (an interior-point certificate's round-off), under the same check.
///
/// ```
/// use riskcone_backends::certificate::{certifies_infeasible, VariableBox};
/// use riskcone_dsl::Model;
/// // x <= 1 and x >= 2: the multipliers (1, 1) add up to 0 <= -1.
/// let mut m = Model::new();
/// let x = m.add_var("x").unwrap();
/// m.add((1.0 * x).leq(1.0)).unwrap();
/// m.add((1.0 * x).geq(2.0)).unwrap();
/// m.minimize(x * 1.0);
/// let p = m.compile().unwrap();
/// let open = VariableBox { lower: &[f64::NEG_INFINITY], upper: &[f64::INFINITY] };
/// assert!(certifies_infeasible(&p, &[1.0, 1.0], &open));
/// assert!(!certifies_infeasible(&p, &[1.0, 0.5], &open));
/// ```
pub fn certifies_infeasible(program: &ConeProgram, z: &[f64], bounds: &VariableBox<'_>) -> bool {
    let n = program.n;
    if z.len() != program.m() || bounds.lower.len() != n || bounds.upper.len() != n {
        return false;
    }
    if farkas_holds(program, z, bounds) {
        return true;
    }
    // An interior-point solver's certificate keeps every cone's multipliers slightly inside
    // `K*`, round-off where the exact certificate has 0; beside a side of the box that is
    // only capped at the radius, such an entry alone can outweigh the proof. Any point of
    // `K*` is a candidate, so the same check is tried on `z` with those entries at 0.
    without_noise(z).is_some_and(|cleaned| farkas_holds(program, &cleaned, bounds))
}

/// `v` with every entry at most [`RAY_NOISE`] of its largest (finite) magnitude set to 0;
/// `None` when that changes nothing.
fn without_noise(v: &[f64]) -> Option<Vec<f64>> {
    let largest = v
        .iter()
        .filter(|x| x.is_finite())
        .fold(0.0f64, |m, x| m.max(x.abs()));
    let cleaned: Vec<f64> = v
        .iter()
        .map(|&x| {
            if x.abs() <= RAY_NOISE * largest {
                0.0
            } else {
                x
            }
        })
        .collect();
    (cleaned != v).then_some(cleaned)
}

/// [`certifies_infeasible`]'s check of one candidate `z` (of the right length).
fn farkas_holds(program: &ConeProgram, z: &[f64], bounds: &VariableBox<'_>) -> bool {
    let z = dual_point(program, z);
    let atz = transpose_times(&program.a, &z);
    let radius = CERTIFICATE_RADIUS * magnitude(program, bounds);
    let lower: Vec<f64> = bounds.lower.iter().map(|&l| l.max(-radius)).collect();
    let upper: Vec<f64> = bounds.upper.iter().map(|&u| u.min(radius)).collect();
    let capped = VariableBox {
        lower: &lower,
        upper: &upper,
    };
    let (box_term, box_size) = box_minimum(&atz, &capped);
    let (bz, bz_size) = program
        .b
        .iter()
        .zip(&z)
        .fold((0.0, 0.0), |(s, m), (b, z)| (s + b * z, m + (b * z).abs()));
    bz + ROUNDING_MARGIN * (bz_size + box_size) < box_term
}

/// Check an improving direction `d` of `program` (a solver's dual-infeasibility certificate):
/// `-A d in K`, `P d = 0` and `q'd < 0` to [`FEASIBILITY_TOL`] relative to the size of the
/// terms, and `d` respecting the box's finite sides. The components in `integers` are made
/// exactly integral (scaling `d` by a factor up to 12) so that a ray from an integer point stays
/// integral at integer steps. Returns the checked ray, scaled to a largest entry of about 1.
///
/// An interior-point solver's ray carries round-off in the entries that should be 0 (`-1e-8`
/// on a column bounded below, which no ray may decrease); when `d` fails, it is tried once more
/// with every entry below [`RAY_NOISE`] of its largest set to 0, under the same checks.
///
/// ```
/// use riskcone_backends::certificate::{improving_ray, VariableBox};
/// use riskcone_dsl::Model;
/// // min -x s.t. x >= 1: d = 1 improves; with x <= 10 as well nothing does.
/// let mut m = Model::new();
/// let x = m.add_var("x").unwrap();
/// m.add((1.0 * x).geq(1.0)).unwrap();
/// m.minimize(-x);
/// let p = m.compile().unwrap();
/// let free = VariableBox { lower: &[f64::NEG_INFINITY], upper: &[f64::INFINITY] };
/// assert_eq!(improving_ray(&p, &[0.5], &[], &free), Some(vec![1.0]));
/// assert_eq!(improving_ray(&p, &[-0.5], &[], &free), None);
/// let capped = VariableBox { lower: &[f64::NEG_INFINITY], upper: &[10.0] };
/// assert_eq!(improving_ray(&p, &[0.5], &[], &capped), None);
/// ```
pub fn improving_ray(
    program: &ConeProgram,
    d: &[f64],
    integers: &[usize],
    bounds: &VariableBox<'_>,
) -> Option<Vec<f64>> {
    checked_ray(program, d, integers, bounds).or_else(|| {
        without_noise(d).and_then(|cleaned| checked_ray(program, &cleaned, integers, bounds))
    })
}

/// Entries of a ray or a dual point below this fraction of its largest are taken for
/// round-off by the second tries of [`improving_ray`] and [`certifies_infeasible`].
pub const RAY_NOISE: f64 = 1e-7;

/// [`improving_ray`]'s checks of one direction.
fn checked_ray(
    program: &ConeProgram,
    d: &[f64],
    integers: &[usize],
    bounds: &VariableBox<'_>,
) -> Option<Vec<f64>> {
    let n = program.n;
    if d.len() != n || bounds.lower.len() != n || bounds.upper.len() != n {
        return None;
    }
    let largest = d.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if !(largest.is_finite() && largest > 0.0) {
        return None;
    }
    let mut d: Vec<f64> = d.iter().map(|v| v / largest).collect();
    integral_integer_part(&mut d, integers)?;
    // The box's finite sides: a direction may not leave them.
    let tol = FEASIBILITY_TOL;
    for ((dj, lo), up) in d.iter().zip(bounds.lower).zip(bounds.upper).take(n) {
        if (lo.is_finite() && *dj < -tol) || (up.is_finite() && *dj > tol) {
            return None;
        }
    }
    // -A d in K, block by block, relative to the size of the terms.
    let mut ad = vec![0.0; program.m()];
    let mut size = vec![0.0; program.m()];
    for (r, c, v) in program.a.triplets() {
        ad[r] += v * d[c];
        size[r] += (v * d[c]).abs();
    }
    let mut start = 0;
    for cone in &program.cones {
        let rows = start..start + cone.dim();
        start = rows.end;
        // A linear row alone, as the point check judges it: against the block's largest terms
        // a row `-d_j >= 0` with `d_j = -1e-8` would pass, and `x + t d` leave `x_j >= 0`. A
        // row whose terms are all round-off (below `RAY_NOISE` of the largest entry, 1) is
        // judged against `RAY_NOISE`: its violation then reaches the point check's absolute
        // floor of 1 only beyond `t = 1 / (FEASIBILITY_TOL RAY_NOISE) = 1e13`.
        if matches!(cone, Cone::Zero(_) | Cone::Nonnegative(_)) {
            for r in rows {
                // The row's slack is `-(A d)_r`: equal to 0, or at least 0.
                let v = if matches!(cone, Cone::Zero(_)) {
                    ad[r].abs()
                } else {
                    ad[r].max(0.0)
                };
                if !(v <= FEASIBILITY_TOL * size[r].max(RAY_NOISE)) {
                    return None;
                }
            }
            continue;
        }
        let s: Vec<f64> = rows.clone().map(|r| -ad[r]).collect();
        let scale = rows.clone().fold(f64::MIN_POSITIVE, |m, r| m.max(size[r]));
        if !(cone.violation(&s) <= FEASIBILITY_TOL * scale) {
            return None;
        }
    }
    // P d = 0, row by row relative to its terms.
    let mut pd_size = vec![0.0; n];
    for (r, c, v) in program.p.triplets() {
        pd_size[r] += (v * d[c]).abs();
        if r != c {
            pd_size[c] += (v * d[r]).abs();
        }
    }
    let pd = symmetric_times(&program.p, &d);
    if pd
        .iter()
        .zip(&pd_size)
        .any(|(v, s)| !(v.abs() <= FEASIBILITY_TOL * s))
    {
        return None;
    }
    let (qd, qd_size) = program
        .q
        .iter()
        .zip(&d)
        .fold((0.0, 0.0), |(s, m), (q, d)| (s + q * d, m + (q * d).abs()));
    (qd < -FEASIBILITY_TOL * qd_size && qd < 0.0).then_some(d)
}

/// An improving ray of `program` near the solver's `d`, checked by [`improving_ray`]: `d`
/// itself when it passes; otherwise its integer components rounded to a small rational
/// direction (entries within `1e-3` of the largest taken as 0, factors up to 12) and its
/// continuous part solved again as the best direction of the recession cone with that integer
/// part (`A d + s = 0, s in K`, `P d = 0`, the box's finite sides kept, continuous entries in
/// `[-1, 1]`, `min q'd`) by the [`Clarabel`](crate::Clarabel) backend. `None` when neither
/// passes the check.
pub fn repair_ray(
    program: &ConeProgram,
    d: &[f64],
    integers: &[usize],
    bounds: &VariableBox<'_>,
    options: &crate::SolveOptions,
) -> Option<Vec<f64>> {
    if let Some(ray) = improving_ray(program, d, integers, bounds) {
        return Some(ray);
    }
    let n = program.n;
    if d.len() != n || d.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let mut fixed: Vec<f64> = integers.iter().map(|&j| d[j]).collect();
    let largest = fixed.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let overall = d.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if largest <= 1e-3 * overall {
        fixed.iter_mut().for_each(|v| *v = 0.0);
    } else {
        let tol = 1e-3;
        fixed.iter_mut().for_each(|v| {
            *v /= largest;
            if v.abs() <= tol {
                *v = 0.0;
            }
        });
        let k = (1..=12).find(|&k| {
            let f = f64::from(k);
            fixed
                .iter()
                .all(|v| (v * f - (v * f).round()).abs() <= tol * f)
        })?;
        fixed
            .iter_mut()
            .for_each(|v| *v = (*v * f64::from(k)).round());
    }
    let recession = recession_program(program, integers, &fixed, bounds);
    let sub = crate::SolveOptions {
        relax_integers: true,
        verbose: false,
        initial_solution: None,
        ..options.clone()
    };
    let sol = crate::clarabel_backend::solve_recession(&recession, &sub).ok()?;
    if sol.status != crate::Status::Optimal {
        return None;
    }
    improving_ray(program, &sol.x, integers, bounds)
}

/// The recession cone of `program` as a program in the direction `d`: `A d + s = 0, s in K`,
/// `d_j = fixed` for the integers, `P d = 0`, `d_j >= 0` (`<= 0`) where the box has a finite
/// lower (upper) side, continuous entries in `[-1, 1]`; objective `q'd`.
fn recession_program(
    program: &ConeProgram,
    integers: &[usize],
    fixed: &[f64],
    bounds: &VariableBox<'_>,
) -> ConeProgram {
    let n = program.n;
    let m = program.m();
    let mut triplets: Vec<(usize, usize, f64)> = program.a.triplets().collect();
    let mut b = vec![0.0; m];
    let mut cones = program.cones.clone();
    let mut is_integer = vec![false; n];
    // Equalities: the integer part, then P d = 0.
    let mut zero = 0;
    for (&j, &v) in integers.iter().zip(fixed) {
        is_integer[j] = true;
        triplets.push((m + zero, j, 1.0));
        b.push(v);
        zero += 1;
    }
    let prow = program.p.rows();
    let mut sym: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
    for (r, entries) in prow.iter().enumerate() {
        for &(c, v) in entries {
            sym[r].push((c, v));
            if r != c {
                sym[c].push((r, v));
            }
        }
    }
    for entries in sym.iter().filter(|e| !e.is_empty()) {
        for &(c, v) in entries {
            triplets.push((m + zero, c, v));
        }
        b.push(0.0);
        zero += 1;
    }
    if zero > 0 {
        cones.push(Cone::Zero(zero));
    }
    // Inequalities: the box's finite sides and the unit box of the continuous part.
    let mut nonneg = 0;
    let mut push = |t: &mut Vec<(usize, usize, f64)>, b: &mut Vec<f64>, j: usize, a: f64, rhs| {
        t.push((m + zero + nonneg, j, a));
        b.push(rhs);
        nonneg += 1;
    };
    for j in (0..n).filter(|&j| !is_integer[j]) {
        push(&mut triplets, &mut b, j, 1.0, 1.0);
        push(&mut triplets, &mut b, j, -1.0, 1.0);
        if bounds.lower[j].is_finite() {
            push(&mut triplets, &mut b, j, -1.0, 0.0);
        }
        if bounds.upper[j].is_finite() {
            push(&mut triplets, &mut b, j, 1.0, 0.0);
        }
    }
    if nonneg > 0 {
        cones.push(Cone::Nonnegative(nonneg));
    }
    let rows = b.len();
    ConeProgram {
        n,
        p: CscMatrix::zeros(n, n),
        q: program.q.clone(),
        objective_constant: 0.0,
        objective_sign: 1.0,
        a: CscMatrix::from_triplets(rows, n, triplets),
        b,
        cones,
        variables: program.variables.clone(),
        integers: Vec::new(),
        bound_rows: vec![Default::default(); n],
        groups: Vec::new(),
        statements: Vec::new(),
        rows: (0..rows)
            .map(|index| riskcone_dsl::RowOrigin {
                statement: 0,
                index,
                tags: Default::default(),
            })
            .collect(),
    }
}

/// Scale `d` (largest entry 1) so that its integer components are integers and round them;
/// `None` when no factor up to 12 does it. Components within the tolerance of 0 become 0.
fn integral_integer_part(d: &mut [f64], integers: &[usize]) -> Option<()> {
    let tol = 1e-6;
    for &j in integers {
        if d[j].abs() <= tol {
            d[j] = 0.0;
        }
    }
    let largest = integers.iter().fold(0.0f64, |m, &j| m.max(d[j].abs()));
    if largest == 0.0 {
        return Some(());
    }
    for k in 1..=12 {
        let f = f64::from(k) / largest;
        if integers
            .iter()
            .all(|&j| (d[j] * f - (d[j] * f).round()).abs() <= tol * f64::from(k))
        {
            d.iter_mut().for_each(|v| *v *= f);
            for &j in integers {
                d[j] = d[j].round();
            }
            return Some(());
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use riskcone_dsl::{norm2, AffExpr, Model};

    #[test]
    fn round_off_multipliers_do_not_hide_an_infeasibility_proof() {
        // x <= 1, x >= 1.01 and y >= 0 with y free above: (1, 1, 0) proves it by
        // 1 - 1.01 < 0. A solver's certificate also carries 1e-8 on y's row (inside K*, as an
        // interior point's do): beside y's side capped at the radius (1e6 times the
        // magnitude 1.01), that entry lowers the box term by 1e-8 * 1.01e6 = 0.0101, more
        // than the proof's margin of 0.01.
        let mut m = Model::new();
        let x = m.add_var("x").unwrap();
        let y = m.add_var("y").unwrap();
        m.add((1.0 * x).leq(1.0)).unwrap();
        m.add((1.0 * x).geq(1.01)).unwrap();
        m.add((1.0 * y).geq(0.0)).unwrap();
        m.minimize(x + y);
        let p = m.compile().unwrap();
        let open = VariableBox {
            lower: &[f64::NEG_INFINITY; 2],
            upper: &[f64::INFINITY; 2],
        };
        // Which of the three rows is which, from the program itself.
        let row_of = |col: usize, sign: f64, b: f64| {
            (0..p.m())
                .find(|&r| {
                    p.a.triplets()
                        .any(|(i, j, v)| i == r && j == col && v == sign)
                        && p.b[r] == b
                })
                .unwrap()
        };
        let mut z = vec![0.0; p.m()];
        z[row_of(x.index(), 1.0, 1.0)] = 1.0;
        z[row_of(x.index(), -1.0, -1.01)] = 1.0;
        assert!(certifies_infeasible(&p, &z, &open));
        let noisy_row = row_of(y.index(), -1.0, 0.0);
        z[noisy_row] = 1e-8;
        assert!(!farkas_holds(&p, &z, &open), "the noisy point alone fails");
        assert!(
            certifies_infeasible(&p, &z, &open),
            "its cleaned copy passes"
        );
        // Above RAY_NOISE of the largest entry the multiplier is not round-off: no proof.
        z[noisy_row] = 1e-6;
        assert!(!certifies_infeasible(&p, &z, &open));
    }

    #[test]
    fn dual_projection_lands_in_the_cone_exactly() {
        let mut z = [1.0, 3.0, 4.0];
        project_onto_dual(&Cone::SecondOrder(3), &mut z);
        // By hand: (1 + 5) / 2 = 3 on the cone's boundary, tail scaled by 3/5.
        assert!((z[0] - 3.0).abs() < 1e-12 && (z[1] - 1.8).abs() < 1e-12);
        let norm = (z[1] * z[1] + z[2] * z[2]).sqrt();
        assert!(z[0] >= norm);
        let mut deep = [-6.0, 3.0, 4.0];
        project_onto_dual(&Cone::SecondOrder(3), &mut deep);
        assert_eq!(deep, [0.0, 0.0, 0.0]);
        let mut free = [-1.0, 2.0];
        project_onto_dual(&Cone::Zero(2), &mut free);
        assert_eq!(free, [-1.0, 2.0]);
        let mut clipped = [-1.0, 2.0];
        project_onto_dual(&Cone::Nonnegative(2), &mut clipped);
        assert_eq!(clipped, [0.0, 2.0]);
        let mut empty: [f64; 0] = [];
        project_onto_dual(&Cone::SecondOrder(0), &mut empty);
    }

    /// min (x - 3)^2 + y s.t. ||x|| <= y, x in [-5, 5]: by hand (x - 3)^2 + |x| is least at
    /// x = 2.5, value 0.25 + 2.5 = 2.75.
    fn quadratic_with_cone() -> ConeProgram {
        let mut m = Model::new();
        let x = m.add_bounded("x", -5.0, 5.0).unwrap();
        let y = m.add_var("y").unwrap();
        m.add(norm2(vec![AffExpr::from(x)]).leq(y)).unwrap();
        m.minimize((x - 3.0).square() + y);
        m.compile().unwrap()
    }

    /// Clarabel's primal and dual points for `p`, solved directly.
    fn clarabel_points(p: &ConeProgram) -> (Vec<f64>, Vec<f64>) {
        use crate::clarabel_backend::{clarabel_settings, to_clarabel_cones, to_clarabel_csc};
        use clarabel::solver::{DefaultSolver, IPSolver};
        let settings = clarabel_settings(&crate::SolveOptions::default(), false).unwrap();
        let (pp, a) = (to_clarabel_csc(&p.p), to_clarabel_csc(&p.a));
        let cones = to_clarabel_cones(&p.cones).unwrap();
        let mut s = DefaultSolver::new(&pp, &p.q, &a, &p.b, &cones, settings).unwrap();
        s.solve();
        (s.solution.x.clone(), s.solution.z.clone())
    }

    #[test]
    fn a_solver_dual_gives_the_hand_optimum_and_perturbed_ones_stay_below() {
        let p = quadratic_with_cone();
        let (x, z) = clarabel_points(&p);
        assert!((p.objective_value(&x) - 2.75).abs() < 1e-6);
        let sol = crate::Solution {
            x,
            ..crate::Solution::without_point(crate::Status::Optimal, Default::default())
        };
        let lower = [-5.0, 0.0];
        let upper = [5.0, 30.0];
        let b = VariableBox {
            lower: &lower,
            upper: &upper,
        };
        let tight = dual_bound(&p, &sol.x, &z, &b);
        assert!(
            (tight - 2.75).abs() < 1e-6 && tight <= 2.75 + 1e-9,
            "{tight}"
        );
        // Any dual point and any tangent point give a bound below the optimum.
        for (k, scale) in [0.0, 0.5, 1.3, -2.0].iter().enumerate() {
            let zz: Vec<f64> = z.iter().map(|v| v * scale).collect();
            let xx = [sol.x[0] + k as f64 - 1.0, sol.x[1]];
            assert!(dual_bound(&p, &xx, &zz, &b) <= 2.75 + 1e-9);
        }
        // y has no upper bound: a residual on it that needs one proves nothing.
        let open = VariableBox {
            lower: &lower,
            upper: &[5.0, f64::INFINITY],
        };
        let mut z2 = z.clone();
        let head = p
            .cones
            .iter()
            .take_while(|c| !matches!(c, Cone::SecondOrder(_)))
            .map(Cone::dim)
            .sum::<usize>();
        z2[head] *= 1.5;
        assert_eq!(dual_bound(&p, &sol.x, &z2, &open), f64::NEG_INFINITY);
    }

    #[test]
    fn rays_with_integer_parts_are_made_integral() {
        // min -x - y s.t. x - 2k = 0 (equality), k >= 0 integer: d = (2, 0, 1) after scaling.
        let mut m = Model::new();
        let x = m.add_var("x").unwrap();
        let y = m.add_bounded("y", 0.0, 1.0).unwrap();
        let k = m.add_bounded("k", 0.0, f64::INFINITY).unwrap();
        m.add((AffExpr::from(x) - 2.0 * k).eq_to(0.0)).unwrap();
        m.minimize(-x - y);
        let mut p = m.compile().unwrap();
        p.integers = vec![k.index()];
        let lower = [f64::NEG_INFINITY, 0.0, 0.0];
        let upper = [f64::INFINITY, 1.0, f64::INFINITY];
        let b = VariableBox {
            lower: &lower,
            upper: &upper,
        };
        let mut d = vec![0.0; 3];
        d[x.index()] = 0.8;
        d[k.index()] = 0.4;
        let ray = improving_ray(&p, &d, &p.integers, &b).unwrap();
        assert_eq!(ray[k.index()], 1.0);
        assert!((ray[x.index()] - 2.0).abs() < 1e-12);
        // A ray that leaves y's box, or does not improve, is refused.
        d[y.index()] = 0.5;
        assert!(improving_ray(&p, &d, &p.integers, &b).is_none());
        assert!(improving_ray(&p, &[-0.8, 0.0, -0.4], &p.integers, &b).is_none());
    }
}

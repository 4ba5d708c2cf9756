//! [`SimplexBounds`]: the bounds of an LP over the linear part of the convex part of a model,
//! without a conic solver, each proven by a dual certificate.
//!
//! A query `min c'x` over `A_e x = b_e`, `A_i x <= b_i` (the zero and nonnegative rows of the
//! convex part; second-order rows are left out, which only relaxes the set) is answered in
//! three steps:
//!
//! 1. once per oracle, the equalities are eliminated by Gauss-Jordan elimination
//!    (`x_B = b' - M y`, `y` the remaining columns), leaving `min g'y` over `G y <= h`: for
//!    the planners, the dynamics go and the inputs remain (16 columns, 64 rows on scene 1);
//! 2. the dual of that small LP, `min h'l` over `G'l = -g, l >= 0`, is solved by a dense
//!    two-phase simplex (Dantzig's rule, Bland's after many steps, so it cannot cycle);
//! 3. the dual point is carried back to the original rows (`mu` for the equalities, `l` for
//!    the inequalities) and turned into a bound by weak duality on the original data:
//!    `c'x >= -b_e'mu - b_i'l + min_box r'x` with the residual `r = c + A_e'mu + A_i'l` and the
//!    box interval propagation proved ([`ConvexPart::intervals`]), less the round-off of
//!    evaluating it. The simplex need not be exact: any `l >= 0` gives a valid bound, and an
//!    inaccurate one only a looser bound.
//!
//! The answer is then stepped back by [`STEP_BACK`] `(1 + |v|)`, the margin riskcone-backends'
//! `LpBounds` puts on its interior-point answers, so that both oracles give the same constants
//! to their solvers' accuracy. When a step fails (a rank-deficient or inconsistent equality
//! system, an unbounded or infeasible LP, a non-finite bound) the query falls back to the
//! interval box, which is always valid.
//!
//! On scene 1 a compile asks 32 such bounds: about 0.8 ms in all, against 8-15 ms for the
//! same bounds from Clarabel.

use super::reachability::{
    dense_terms, interval_box, BoundOracle, BoundOracleFactory, ConvexPart, ExprKey,
    VariableIntervals,
};
use crate::error::ModelError;
use crate::expr::AffExpr;
use crate::program::{Cone, ConeProgram};
use std::cell::RefCell;
use std::collections::HashMap;

/// The relative margin every bound is stepped back by (as riskcone-backends' `LpBounds`).
pub const STEP_BACK: f64 = 1e-6;

/// Pivot and feasibility tolerance of the elimination and the simplex (relative to the
/// largest entry involved).
const TOL: f64 = 1e-10;

/// Builds a [`SimplexOracle`] (pass it to `Model::compile_with` or `Compilation::new`).
#[derive(Clone, Copy, Debug, Default)]
pub struct SimplexBounds;

impl BoundOracleFactory for SimplexBounds {
    fn build(&self, convex: &ConeProgram) -> Result<Box<dyn BoundOracle>, ModelError> {
        Ok(Box::new(SimplexOracle::new(convex, interval_box(convex))))
    }

    fn build_on<'a>(&self, part: &'a ConvexPart) -> Result<Box<dyn BoundOracle + 'a>, ModelError> {
        Ok(Box::new(SimplexOracle::new(
            part.program(),
            part.intervals().clone(),
        )))
    }
}

/// A sparse row `a'x` with its right-hand side.
type Row = (Vec<(usize, f64)>, f64);

/// Answers bound queries over the linear part of one convex part (see the module docs).
pub struct SimplexOracle {
    n: usize,
    equalities: Vec<Row>,
    inequalities: Vec<Row>,
    reduced: Option<Reduced>,
    intervals: VariableIntervals,
    cache: RefCell<HashMap<ExprKey, (f64, f64)>>,
}

/// The LP with the equalities eliminated.
struct Reduced {
    /// The column each kept equality row was solved for.
    basic: Vec<usize>,
    /// The remaining columns `y`.
    free: Vec<usize>,
    /// `T`: kept row `k` of the eliminated system is `T_k` times the original equalities.
    t: Vec<Vec<f64>>,
    /// `M = A_B^{-1} A_N` (`basic.len() x free.len()`).
    m: Vec<Vec<f64>>,
    /// `G` (`inequalities x free`) and `h`.
    g: Vec<Vec<f64>>,
    h: Vec<f64>,
}

impl SimplexOracle {
    /// The oracle over the zero and nonnegative rows of `convex`, with `intervals` its proven
    /// variable box.
    pub fn new(convex: &ConeProgram, intervals: VariableIntervals) -> Self {
        let rows = convex.a.rows();
        let (mut equalities, mut inequalities) = (Vec::new(), Vec::new());
        let mut start = 0;
        for cone in &convex.cones {
            let d = cone.dim();
            let block = rows[start..start + d]
                .iter()
                .zip(&convex.b[start..start + d]);
            match cone {
                Cone::Zero(_) => equalities.extend(block.map(|(r, b)| (r.clone(), *b))),
                Cone::Nonnegative(_) => inequalities.extend(block.map(|(r, b)| (r.clone(), *b))),
                // Left out: only relaxes the set, so the bounds stay valid.
                _ => {}
            }
            start += d;
        }
        let reduced = Reduced::new(convex.n, &equalities, &inequalities);
        SimplexOracle {
            n: convex.n,
            equalities,
            inequalities,
            reduced,
            intervals,
            cache: RefCell::new(HashMap::new()),
        }
    }

    /// A proven lower bound of `c'x` (dense `c`), stepped back; `None` when a step fails.
    fn minimum(&self, c: &[f64]) -> Option<f64> {
        let red = self.reduced.as_ref()?;
        let nb = red.basic.len();
        // g = c_N - M' c_B: the objective on y.
        let g: Vec<f64> = (0..red.free.len())
            .map(|l| c[red.free[l]] - (0..nb).map(|k| red.m[k][l] * c[red.basic[k]]).sum::<f64>())
            .collect();
        // The dual: min h'l, G'l = -g, l >= 0.
        let rows: Vec<Vec<f64>> = (0..red.free.len())
            .map(|l| red.g.iter().map(|row| row[l]).collect())
            .collect();
        let rhs: Vec<f64> = g.iter().map(|v| -v).collect();
        let lambda = simplex(&rows, &rhs, &red.h)?;
        // mu = T' nu with nu = -(c_B + A_{i,B}' l): the basic columns' stationarity.
        let mut nu: Vec<f64> = red.basic.iter().map(|&j| -c[j]).collect();
        let position: HashMap<usize, usize> =
            red.basic.iter().enumerate().map(|(k, &j)| (j, k)).collect();
        for (i, (row, _)) in self.inequalities.iter().enumerate() {
            if lambda[i] != 0.0 {
                for &(j, a) in row {
                    if let Some(&k) = position.get(&j) {
                        nu[k] -= lambda[i] * a;
                    }
                }
            }
        }
        let mut mu = vec![0.0; self.equalities.len()];
        for (k, tk) in red.t.iter().enumerate() {
            for (e, v) in tk.iter().enumerate() {
                mu[e] += v * nu[k];
            }
        }
        self.certified(c, &mu, &lambda)
    }

    /// Weak duality on the original rows: `c'x >= -b_e'mu - b_i'l + min_box r'x`, less the
    /// round-off of evaluating it, then stepped back; `None` when not finite.
    fn certified(&self, c: &[f64], mu: &[f64], lambda: &[f64]) -> Option<f64> {
        let mut r = c.to_vec();
        // Magnitude of the terms of each residual entry, for its round-off.
        let mut size: Vec<f64> = c.iter().map(|v| v.abs()).collect();
        let (mut value, mut magnitude) = (0.0, 0.0);
        for ((row, b), &y) in self.equalities.iter().zip(mu) {
            if y != 0.0 {
                for &(j, a) in row {
                    r[j] += a * y;
                    size[j] += (a * y).abs();
                }
                value -= b * y;
                magnitude += (b * y).abs();
            }
        }
        for ((row, b), &y) in self.inequalities.iter().zip(lambda) {
            if y != 0.0 {
                for &(j, a) in row {
                    r[j] += a * y;
                    size[j] += (a * y).abs();
                }
                value -= b * y;
                magnitude += (b * y).abs();
            }
        }
        for j in 0..self.n {
            let (lo, hi) = (self.intervals.lower[j], self.intervals.upper[j]);
            let reach = lo.abs().max(hi.abs());
            if r[j] != 0.0 {
                let term = if r[j] > 0.0 { r[j] * lo } else { r[j] * hi };
                value += term;
                magnitude += term.abs();
            }
            // The residual is computed to a few ulps of its terms' size.
            if size[j] > 0.0 {
                magnitude += 4.0 * size[j] * reach;
            }
        }
        let n_terms = (self.n + self.equalities.len() + self.inequalities.len()) as f64;
        let bound = value - 2.0 * n_terms * f64::EPSILON * magnitude;
        bound
            .is_finite()
            .then(|| bound - STEP_BACK * (1.0 + bound.abs()))
    }
}

impl Reduced {
    /// Gauss-Jordan elimination of the equalities (largest pivot of each row); `None` for an
    /// inconsistent system (the convex part is then empty and every bound vacuous).
    fn new(n: usize, equalities: &[Row], inequalities: &[Row]) -> Option<Reduced> {
        let ne = equalities.len();
        let mut a: Vec<Vec<f64>> = vec![vec![0.0; n]; ne];
        let mut b: Vec<f64> = vec![0.0; ne];
        let mut t: Vec<Vec<f64>> = vec![vec![0.0; ne]; ne];
        for (e, (row, rhs)) in equalities.iter().enumerate() {
            for &(j, v) in row {
                a[e][j] += v;
            }
            b[e] = *rhs;
            t[e][e] = 1.0;
        }
        let scale = a.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        let mut is_basic = vec![false; n];
        let mut kept: Vec<(usize, usize)> = Vec::new(); // (row, column)
        for e in 0..ne {
            let (mut best, mut col) = (0.0, None);
            for (j, v) in a[e].iter().enumerate() {
                if !is_basic[j] && v.abs() > best {
                    best = v.abs();
                    col = Some(j);
                }
            }
            let Some(j) = col.filter(|_| best > TOL * scale.max(1.0)) else {
                // A dependent row: consistent only when its right-hand side vanished too.
                if b[e].abs() > 1e-9 * (1.0 + b.iter().fold(0.0f64, |m, v| m.max(v.abs()))) {
                    return None;
                }
                continue;
            };
            let p = a[e][j];
            for v in a[e].iter_mut() {
                *v /= p;
            }
            for v in t[e].iter_mut() {
                *v /= p;
            }
            b[e] /= p;
            a[e][j] = 1.0;
            let (pivot_a, pivot_t, pivot_b) = (a[e].clone(), t[e].clone(), b[e]);
            for o in 0..ne {
                if o == e || a[o][j] == 0.0 {
                    continue;
                }
                let f = a[o][j];
                for (v, pv) in a[o].iter_mut().zip(&pivot_a) {
                    *v -= f * pv;
                }
                for (v, pv) in t[o].iter_mut().zip(&pivot_t) {
                    *v -= f * pv;
                }
                b[o] -= f * pivot_b;
                a[o][j] = 0.0;
            }
            is_basic[j] = true;
            kept.push((e, j));
        }
        let free: Vec<usize> = (0..n).filter(|&j| !is_basic[j]).collect();
        let basic: Vec<usize> = kept.iter().map(|&(_, j)| j).collect();
        let m: Vec<Vec<f64>> = kept
            .iter()
            .map(|&(e, _)| free.iter().map(|&j| a[e][j]).collect())
            .collect();
        let xb: Vec<f64> = kept.iter().map(|&(e, _)| b[e]).collect();
        let t: Vec<Vec<f64>> = kept.iter().map(|&(e, _)| t[e].clone()).collect();
        let position: HashMap<usize, usize> =
            basic.iter().enumerate().map(|(k, &j)| (j, k)).collect();
        let free_position: HashMap<usize, usize> =
            free.iter().enumerate().map(|(l, &j)| (j, l)).collect();
        let mut g = Vec::with_capacity(inequalities.len());
        let mut h = Vec::with_capacity(inequalities.len());
        for (row, rhs) in inequalities {
            // a'x = a_B'(b' - M y) + a_N'y.
            let mut gr = vec![0.0; free.len()];
            let mut hr = *rhs;
            for &(j, v) in row {
                if let Some(&k) = position.get(&j) {
                    hr -= v * xb[k];
                    for (l, mv) in m[k].iter().enumerate() {
                        gr[l] -= v * mv;
                    }
                } else if let Some(&l) = free_position.get(&j) {
                    gr[l] += v;
                }
            }
            g.push(gr);
            h.push(hr);
        }
        Some(Reduced {
            basic,
            free,
            t,
            m,
            g,
            h,
        })
    }
}

/// `min cost'l` over `rows l = rhs`, `l >= 0` (`rows` is `p x m`) by the two-phase simplex on
/// a dense tableau; `None` when infeasible, unbounded or out of steps.
fn simplex(rows: &[Vec<f64>], rhs: &[f64], cost: &[f64]) -> Option<Vec<f64>> {
    let p = rows.len();
    let m = cost.len();
    let width = m + p + 1;
    let mut tab: Vec<Vec<f64>> = Vec::with_capacity(p + 1);
    for (i, row) in rows.iter().enumerate() {
        let sign = if rhs[i] < 0.0 { -1.0 } else { 1.0 };
        let mut line = vec![0.0; width];
        for (j, v) in row.iter().enumerate() {
            line[j] = sign * v;
        }
        line[m + i] = 1.0;
        line[width - 1] = sign * rhs[i];
        tab.push(line);
    }
    let mut basis: Vec<usize> = (m..m + p).collect();
    // Phase 1: minimise the sum of the artificials; the cost row is the last line.
    let mut obj = vec![0.0; width];
    for line in &tab {
        for (j, v) in line.iter().enumerate() {
            if j < m || j == width - 1 {
                obj[j] -= v;
            }
        }
    }
    tab.push(obj);
    let scale = rows
        .iter()
        .flatten()
        .chain(rhs)
        .fold(1.0f64, |s, v| s.max(v.abs()));
    iterate(&mut tab, &mut basis, m + p, scale)?;
    if -tab[p][width - 1] > 1e-9 * scale * (1 + p) as f64 {
        return None;
    }
    // Phase 2 on the original columns (artificials may stay basic at zero; they never enter).
    let cscale = cost.iter().fold(scale, |s, v| s.max(v.abs()));
    let mut obj = vec![0.0; width];
    obj[..m].copy_from_slice(cost);
    for (i, &bi) in basis.iter().enumerate() {
        let cb = if bi < m { cost[bi] } else { 0.0 };
        if cb != 0.0 {
            for (o, v) in obj.iter_mut().zip(&tab[i]) {
                *o -= cb * v;
            }
        }
    }
    tab[p] = obj;
    iterate(&mut tab, &mut basis, m, cscale)?;
    let mut l = vec![0.0; m];
    for (i, &bi) in basis.iter().enumerate() {
        if bi < m {
            l[bi] = tab[i][width - 1].max(0.0);
        }
    }
    Some(l)
}

/// Simplex steps on `tab` (cost row last) with columns `0..enter` allowed to enter, until no
/// reduced cost is negative; `None` when unbounded or out of steps.
fn iterate(tab: &mut [Vec<f64>], basis: &mut [usize], enter: usize, scale: f64) -> Option<()> {
    let p = basis.len();
    let width = tab[0].len();
    let tol = TOL * scale;
    let limit = 50 * (width + p);
    for step in 0..limit {
        let bland = step > 5 * (width + p);
        let mut entering = None;
        let mut best = -tol;
        for (j, &d) in tab[p][..enter].iter().enumerate() {
            if d < best {
                entering = Some(j);
                if bland {
                    break;
                }
                best = d;
            }
        }
        let Some(j) = entering else {
            return Some(());
        };
        let mut leave: Option<(usize, f64)> = None;
        for i in 0..p {
            let a = tab[i][j];
            if a > tol {
                let ratio = tab[i][width - 1] / a;
                let better = match leave {
                    None => true,
                    Some((li, r)) => ratio < r || (ratio == r && basis[i] < basis[li]),
                };
                if better {
                    leave = Some((i, ratio));
                }
            }
        }
        let (i, _) = leave?;
        let pivot = tab[i][j];
        for v in tab[i].iter_mut() {
            *v /= pivot;
        }
        let pivot_row = tab[i].clone();
        for (o, line) in tab.iter_mut().enumerate() {
            if o != i && line[j] != 0.0 {
                let f = line[j];
                for (v, pv) in line.iter_mut().zip(&pivot_row) {
                    *v -= f * pv;
                }
                line[j] = 0.0;
            }
        }
        basis[i] = j;
    }
    None
}

impl BoundOracle for SimplexOracle {
    fn bounds(&self, e: &AffExpr) -> (f64, f64) {
        let e = e.simplified();
        if e.terms().is_empty() {
            return (e.constant(), e.constant());
        }
        let fallback = self.intervals.bounds(&e);
        let Some((key, c)) = dense_terms(&e, self.n) else {
            return fallback;
        };
        if let Some(&(lo, hi)) = self.cache.borrow().get(&key) {
            return (lo + e.constant(), hi + e.constant());
        }
        let base = (fallback.0 - e.constant(), fallback.1 - e.constant());
        let lo = self.minimum(&c).unwrap_or(base.0);
        let neg: Vec<f64> = c.iter().map(|v| -v).collect();
        let hi = self.minimum(&neg).map_or(base.1, |v| -v);
        self.cache.borrow_mut().insert(key, (lo, hi));
        (lo + e.constant(), hi + e.constant())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Constraint, Dynamics, Model};
    use nalgebra::{dmatrix, dvector};

    #[test]
    fn the_diamond_gives_its_vertices() {
        // |y| <= x/2 and |y| <= 2 - x/2: the vertices (0, 0), (2, +-1), (4, 0) give
        // x + 2y in [0, 4] (at (0, 0) and (2, 1) or (4, 0)) and x - 2y in [0, 4]; intervals
        // alone give [-2, 6] for both.
        let mut m = Model::new();
        let v = m.add_vector("v", 2).unwrap();
        let h = dmatrix![-0.5, 1.0; -0.5, -1.0; 0.5, 1.0; 0.5, -1.0];
        m.add(Constraint::polytope(&h, &v.expr(), &dvector![0.0, 0.0, 2.0, 2.0]).unwrap())
            .unwrap();
        let p = m.compile().unwrap();
        let oracle = SimplexBounds.build(&p).unwrap();
        let near = |a: f64, b: f64| (a - b).abs() <= 2e-6 * (1.0 + b.abs());
        let (lo, hi) = oracle.bounds(&(v[0] + 2.0 * v[1]));
        assert!(near(lo, 0.0) && near(hi, 4.0), "{lo} {hi}");
        assert!(lo <= 0.0 && hi >= 4.0, "valid: {lo} {hi}");
        let (lo, hi) = oracle.bounds(&(v[0] - 2.0 * v[1] + 1.0));
        assert!(near(lo, 1.0) && near(hi, 5.0), "{lo} {hi}");
        assert!(lo <= 1.0 && hi >= 5.0);
    }

    #[test]
    fn bounds_through_dynamics_with_a_coupled_input_limit() {
        // x_{t+1} = x_t + u_t + w_t from x_0 = 0 over 3 steps with 0 <= u, 0 <= w,
        // u + w <= 1 and u - w <= 0.5 per step: x_3 = sum (u + w) in [0, 3]; the coupled
        // limits bound u_t in [0, 0.75] (vertex u = 0.75, w = 0.25), so u_0 + u_1 + u_2 in
        // [0, 2.25]. By hand at the vertices of each step's polygon.
        let mut m = Model::new();
        let d = Dynamics::lti(dmatrix![1.0], dmatrix![1.0, 1.0]).unwrap();
        let traj = m.add_dynamics("x", "u", &d, &dvector![0.0], 3).unwrap();
        let h = dmatrix![-1.0, 0.0; 0.0, -1.0; 1.0, 1.0; 1.0, -1.0];
        for t in 0..3 {
            m.add(
                Constraint::polytope(&h, &traj.u(t).expr(), &dvector![0.0, 0.0, 1.0, 0.5]).unwrap(),
            )
            .unwrap();
        }
        let p = m.compile().unwrap();
        let oracle = SimplexBounds.build(&p).unwrap();
        let near = |a: f64, b: f64| (a - b).abs() <= 2e-6 * (1.0 + b.abs());
        let (lo, hi) = oracle.bounds(&traj.x(3)[0]);
        assert!(near(lo, 0.0) && near(hi, 3.0), "{lo} {hi}");
        let sum_u = AffExpr::from(traj.u(0)[0]) + traj.u(1)[0] + traj.u(2)[0];
        let (lo, hi) = oracle.bounds(&sum_u);
        assert!(near(lo, 0.0) && near(hi, 2.25), "{lo} {hi}");
        assert!(lo <= 0.0 && hi >= 2.25);
    }

    #[test]
    fn an_unbounded_direction_falls_back_to_the_intervals() {
        // x >= 1 only: min x = 1 (stepped back), max x unbounded.
        let mut m = Model::new();
        let x = m.add_var("x").unwrap();
        m.add(x.geq(1.0)).unwrap();
        let p = m.compile().unwrap();
        let oracle = SimplexBounds.build(&p).unwrap();
        let (lo, hi) = oracle.bounds(&x.into());
        assert!(lo <= 1.0 && lo > 1.0 - 1e-5, "{lo}");
        assert_eq!(hi, f64::INFINITY);
    }
}

//! [`ReusedLpBounds`]: the bounds of [`LpBounds`](crate::LpBounds), remembered between compiles
//! as dual certificates, so that a receding-horizon loop proves its Big-M constants without
//! solving a linear program.
//!
//! For `min c'x` over `{x : Ax + s = b, s in K}`, every `z` in the dual cone `K*` gives, for
//! every feasible `x` (weak duality),
//!
//! ```text
//! c'x = -b'z + z's + r'x >= -b'z + r'x,      r = c + A'z.
//! ```
//!
//! The dual optimum `z` of one compile is such a certificate for every later compile whose
//! convex part has the same `A`, cones and columns, whatever its `b`; in the planners only `b`
//! moves between receding-horizon steps (the initial state `x_0`). A later query then costs a
//! product with `b` instead of an interior-point solve. The bound is exact while the same face
//! of the feasible set stays optimal (LP sensitivity) and below the true minimum otherwise,
//! never above it: the Big-M constants stay valid; a looser one costs nodes, never correctness.
//!
//! An interior-point dual is feasible only to the solver's accuracy, so a certificate is
//! projected onto `K*` first (then `z's >= 0` holds up to rounding, which the margin covers)
//! and its residual term `r'x` is bounded below over the variable box that interval
//! propagation proves for the new program (the compiler's box, [`ConvexPart::intervals`], so
//! propagation runs once per compile). A certificate is used only when
//! that bound is finite and above `-`[`RESIDUAL_TOL`]; otherwise the query is solved again,
//! and its new dual kept.

use crate::bounds::{lp_minimum, lp_solver};
use clarabel::solver::DefaultSolver;
use riskcone_dsl::compile::reachability::{
    dense_terms, interval_box, BoundOracle, BoundOracleFactory, ConvexPart, ExprKey,
    VariableIntervals,
};
use riskcone_dsl::{AffExpr, Cone, ConeProgram, CscMatrix, ModelError};
use std::cell::RefCell;
use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard};

/// Convex parts whose certificates are kept at once (the most recently used ones): a loop may
/// alternate between programs with and without an objective cutoff.
pub const KEPT_STRUCTURES: usize = 4;

/// Most negative lower bound of the residual term `r'x` over the variable box at which a
/// certificate is used; the bound is lowered by it and by the interior-point margin of
/// [`LpBounds`](crate::LpBounds).
pub const RESIDUAL_TOL: f64 = 1e-6;

/// What must be equal for a certificate to carry over: columns, `A` and cones (not `b`).
#[derive(Clone, Debug, PartialEq)]
struct Structure {
    n: usize,
    colptr: Vec<usize>,
    rowval: Vec<usize>,
    nzval: Vec<u64>,
    cones: Vec<Cone>,
}

impl Structure {
    fn of(p: &ConeProgram) -> Self {
        Structure {
            n: p.n,
            colptr: p.a.colptr.clone(),
            rowval: p.a.rowval.clone(),
            nzval: p.a.nzval.iter().map(|v| v.to_bits()).collect(),
            cones: p.cones.clone(),
        }
    }
}

/// The duals of `min c'x` and `min -c'x` for one expression (`None`: that side had no
/// minimum).
#[derive(Clone, Debug, Default)]
struct Certificate {
    lower: Option<Vec<f64>>,
    upper: Option<Vec<f64>>,
}

/// How many bounds were answered from certificates and how many needed a solve.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ReuseStats {
    /// Compiles whose convex part matched the stored certificates.
    pub matched_compiles: u64,
    /// Compiles that started afresh (first compile, or another structure).
    pub fresh_compiles: u64,
    /// One-sided bounds answered from a certificate of an earlier compile.
    pub reused: u64,
    /// One-sided bounds that needed an interior-point solve. (A compile asking for the same
    /// expression again gets its first answer, counted once.)
    pub solved: u64,
}

/// The certificates of one convex part.
#[derive(Debug)]
struct Entry {
    id: u64,
    structure: Structure,
    certificates: HashMap<ExprKey, Certificate>,
}

#[derive(Debug, Default)]
struct Memory {
    /// Most recently used first, at most [`KEPT_STRUCTURES`].
    entries: Vec<Entry>,
    next_id: u64,
    stats: ReuseStats,
}

impl Memory {
    fn certificates(&mut self, id: u64) -> Option<&mut HashMap<ExprKey, Certificate>> {
        self.entries
            .iter_mut()
            .find(|e| e.id == id)
            .map(|e| &mut e.certificates)
    }
}

/// LP bounds that keep their dual certificates between compiles (see the module docs).
///
/// Clones share the memory; pass `&bounds` to `Model::compile_with` at every step, or query
/// an oracle it builds.
///
/// ```
/// use riskcone_backends::ReusedLpBounds;
/// use riskcone_dsl::compile::reachability::BoundOracleFactory;
/// use riskcone_dsl::{Constraint, Dynamics, Model};
/// use nalgebra::{dmatrix, dvector};
/// // x_{t+1} = x_t + u_t with |u_t| <= 1: from x_0, x_3 lies in [x_0 - 3, x_0 + 3].
/// let bounds = ReusedLpBounds::new();
/// for x0 in [0.0, 0.5, 2.0] {
///     let mut m = Model::new();
///     let d = Dynamics::lti(dmatrix![1.0], dmatrix![1.0]).unwrap();
///     let traj = m.add_dynamics("x", "u", &d, &dvector![x0], 3).unwrap();
///     for t in 0..3 {
///         let u = traj.u(t).expr();
///         m.add(Constraint::boxed(&u, &dvector![-1.0], &dvector![1.0]).unwrap()).unwrap();
///     }
///     let oracle = bounds.build(&m.compile().unwrap()).unwrap();
///     let (lo, hi) = oracle.bounds(&(traj.x(3)[0].clone() * 1.0));
///     assert!((lo - (x0 - 3.0)).abs() < 1e-4 && lo <= x0 - 3.0);
///     assert!((hi - (x0 + 3.0)).abs() < 1e-4 && hi >= x0 + 3.0);
/// }
/// // Only the first program's two LPs were solved; the same A followed with a new b.
/// let stats = bounds.stats();
/// assert_eq!((stats.fresh_compiles, stats.matched_compiles), (1, 2));
/// assert_eq!((stats.solved, stats.reused), (2, 4));
/// ```
#[derive(Clone, Debug, Default)]
pub struct ReusedLpBounds {
    memory: Arc<Mutex<Memory>>,
}

impl ReusedLpBounds {
    /// An empty memory.
    pub fn new() -> Self {
        Self::default()
    }

    /// The counts so far.
    pub fn stats(&self) -> ReuseStats {
        lock(&self.memory).stats
    }

    /// Forget every certificate (the next compile solves its LPs).
    pub fn clear(&self) {
        lock(&self.memory).entries.clear();
    }
}

/// The memory, also after a panic elsewhere (it only ever holds complete certificates).
fn lock(memory: &Mutex<Memory>) -> MutexGuard<'_, Memory> {
    memory
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

impl BoundOracleFactory for ReusedLpBounds {
    fn build(&self, convex: &ConeProgram) -> Result<Box<dyn BoundOracle>, ModelError> {
        Ok(Box::new(self.oracle(convex, interval_box(convex))))
    }

    fn build_on<'a>(&self, part: &'a ConvexPart) -> Result<Box<dyn BoundOracle + 'a>, ModelError> {
        Ok(Box::new(
            self.oracle(part.program(), part.intervals().clone()),
        ))
    }
}

impl ReusedLpBounds {
    /// The oracle over `convex` whose certificates are checked over `boxes` (a variable box
    /// valid for `convex`).
    fn oracle(&self, convex: &ConeProgram, boxes: VariableIntervals) -> ReusingOracle {
        let structure = Structure::of(convex);
        let id = {
            let mut memory = lock(&self.memory);
            let found = memory.entries.iter().position(|e| e.structure == structure);
            let entry = match found {
                Some(i) => {
                    memory.stats.matched_compiles += 1;
                    memory.entries.remove(i)
                }
                None => {
                    memory.stats.fresh_compiles += 1;
                    memory.next_id += 1;
                    Entry {
                        id: memory.next_id,
                        structure,
                        certificates: HashMap::new(),
                    }
                }
            };
            let id = entry.id;
            memory.entries.insert(0, entry);
            memory.entries.truncate(KEPT_STRUCTURES);
            id
        };
        ReusingOracle {
            convex: convex.clone(),
            boxes,
            solver: RefCell::new(None),
            memory: Arc::clone(&self.memory),
            id,
            answers: RefCell::new(HashMap::new()),
        }
    }
}

/// The oracle of one compile: certificates first, a solve (set up on first need) otherwise.
struct ReusingOracle {
    convex: ConeProgram,
    boxes: VariableIntervals,
    solver: RefCell<Option<DefaultSolver<f64>>>,
    memory: Arc<Mutex<Memory>>,
    /// The memory entry of this oracle's convex part.
    id: u64,
    /// This compile's answers, by expression.
    answers: RefCell<HashMap<ExprKey, (f64, f64)>>,
}

impl ReusingOracle {
    /// `min c'x` by an interior-point solve, and its dual.
    fn solve(&self, c: &[f64]) -> Result<Option<(f64, Vec<f64>)>, ModelError> {
        let mut slot = self.solver.borrow_mut();
        if slot.is_none() {
            *slot = Some(lp_solver(&self.convex)?);
        }
        let Some(solver) = slot.as_mut() else {
            return Ok(None);
        };
        Ok(lp_minimum(solver, c).map(|(v, z)| (v, z.to_vec())))
    }

    /// One side: the certificate if it holds, else a solve (whose dual replaces it).
    fn side(&self, c: &[f64], stored: Option<&Vec<f64>>) -> (f64, Option<Vec<f64>>, bool) {
        if let Some(v) = stored.and_then(|z| certified_minimum(&self.convex, &self.boxes, c, z)) {
            return (v, None, true);
        }
        match self.solve(c) {
            Ok(Some((v, z))) => (v, Some(z), false),
            // Unbounded, infeasible or failed: no bound, and nothing to keep.
            Ok(None) | Err(_) => (f64::NEG_INFINITY, None, false),
        }
    }
}

impl BoundOracle for ReusingOracle {
    fn bounds(&self, e: &AffExpr) -> (f64, f64) {
        let e = e.simplified();
        if e.terms().is_empty() {
            return (e.constant(), e.constant());
        }
        let Some((key, c)) = dense_terms(&e, self.convex.n) else {
            return (f64::NEG_INFINITY, f64::INFINITY);
        };
        if let Some(&(lo, hi)) = self.answers.borrow().get(&key) {
            return (lo + e.constant(), hi + e.constant());
        }
        let stored = lock(&self.memory)
            .certificates(self.id)
            .and_then(|c| c.get(&key).cloned())
            .unwrap_or_default();
        let neg: Vec<f64> = c.iter().map(|v| -v).collect();
        let (lo, new_lower, reused_lo) = self.side(&c, stored.lower.as_ref());
        let (neg_lo, new_upper, reused_hi) = self.side(&neg, stored.upper.as_ref());
        self.answers.borrow_mut().insert(key.clone(), (lo, -neg_lo));
        let mut memory = lock(&self.memory);
        // The entry is gone only if other compiles pushed it out meanwhile: nothing to keep.
        if let Some(certificates) = memory.certificates(self.id) {
            let entry = certificates.entry(key).or_default();
            if new_lower.is_some() {
                entry.lower = new_lower;
            }
            if new_upper.is_some() {
                entry.upper = new_upper;
            }
        }
        for reused in [reused_lo, reused_hi] {
            if reused {
                memory.stats.reused += 1;
            } else {
                memory.stats.solved += 1;
            }
        }
        (lo + e.constant(), -neg_lo + e.constant())
    }
}

/// `z` projected onto the dual cone of `cones` (zero cone: free; nonnegative: clipped;
/// second-order: the Euclidean projection).
fn project_dual(cones: &[Cone], z: &[f64]) -> Vec<f64> {
    let mut out = z.to_vec();
    let mut start = 0;
    for cone in cones {
        let d = cone.dim();
        let block = &mut out[start..start + d];
        match cone {
            Cone::Zero(_) => {}
            Cone::Nonnegative(_) => block.iter_mut().for_each(|v| *v = v.max(0.0)),
            Cone::SecondOrder(_) => project_soc(block),
            Cone::Exponential | Cone::Power(_) | Cone::PsdTriangle(_) => cone.project_dual(block),
        }
        start += d;
    }
    out
}

/// Project `(t, x)` onto `{ ||x|| <= t }` in place.
fn project_soc(block: &mut [f64]) {
    let Some((t, x)) = block.split_first_mut() else {
        return;
    };
    let norm = x.iter().map(|v| v * v).sum::<f64>().sqrt();
    if norm <= *t {
        return;
    }
    if norm <= -*t {
        *t = 0.0;
        x.iter_mut().for_each(|v| *v = 0.0);
        return;
    }
    let alpha = 0.5 * (*t + norm);
    *t = alpha;
    x.iter_mut().for_each(|v| *v *= alpha / norm);
}

/// `A'z` for the CSC matrix `a`.
fn transpose_times(a: &CscMatrix, z: &[f64]) -> Vec<f64> {
    (0..a.n)
        .map(|j| {
            (a.colptr[j]..a.colptr[j + 1])
                .map(|k| a.nzval[k] * z[a.rowval[k]])
                .sum()
        })
        .collect()
}

/// The weak-duality bound on `min c'x` over `program` from the candidate dual `z`: `-b'z`
/// with `z` projected onto the dual cone, plus the least residual term `min r'x` over
/// `boxes` (when negative), minus the interior-point margin. `None` when that term is
/// unbounded or below `-`[`RESIDUAL_TOL`], or `z` does not fit the program.
pub(crate) fn certified_minimum(
    program: &ConeProgram,
    boxes: &VariableIntervals,
    c: &[f64],
    z: &[f64],
) -> Option<f64> {
    if z.len() != program.m() || c.len() != program.n {
        return None;
    }
    let z = project_dual(&program.cones, z);
    let atz = transpose_times(&program.a, &z);
    // min over the box of r'x: r_j l_j for r_j > 0, r_j u_j for r_j < 0 (so a column bounded
    // on the side that matters is enough).
    let mut residual_term = 0.0;
    for (j, (cj, aj)) in c.iter().zip(&atz).enumerate() {
        let r = cj + aj;
        if r > 0.0 {
            residual_term += r * boxes.lower[j];
        } else if r < 0.0 {
            residual_term += r * boxes.upper[j];
        }
    }
    // Only ever lower the bound (a positive term would be valid too, but is round-off).
    let residual_term = residual_term.min(0.0);
    // NaN and -inf fail the test.
    if residual_term.is_nan() || residual_term < -RESIDUAL_TOL {
        return None;
    }
    let value: f64 = -program.b.iter().zip(&z).map(|(b, z)| b * z).sum::<f64>();
    // The margin of LpBounds' primal answers, and the residual term.
    Some(value - 1e-6 * (1.0 + value.abs()) + residual_term)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::LpBounds;
    use nalgebra::{dmatrix, dvector};
    use riskcone_dsl::{Constraint, Dynamics, Model, Trajectory};

    /// The paper's double integrator in one axis pair, diamond limits on velocity and input,
    /// from `x0`, horizon `t`; the convex program (no objective needed for bounds).
    fn ego(x0: [f64; 4], horizon: usize) -> (Model, Trajectory, ConeProgram) {
        let dt = 0.5;
        let a = dmatrix![1.0, 0.0, dt, 0.0; 0.0, 1.0, 0.0, dt; 0.0, 0.0, 1.0, 0.0;
            0.0, 0.0, 0.0, 1.0];
        let b = dmatrix![0.0, 0.0; 0.0, 0.0; dt, 0.0; 0.0, dt];
        let mut m = Model::new();
        let d = Dynamics::lti(a, b).unwrap();
        let traj = m
            .add_dynamics("x", "u", &d, &dvector![x0[0], x0[1], x0[2], x0[3]], horizon)
            .unwrap();
        let h = dmatrix![-0.5, 1.0; 0.5, -1.0; 0.5, 1.0; -0.5, -1.0];
        for t in 1..=horizon {
            let v = traj.x(t).slice(2..4);
            m.add(Constraint::polytope(&h, &v, &dvector![0.0, 11.0, 11.0, 0.0]).unwrap())
                .unwrap();
        }
        for t in 0..horizon {
            let u = traj.u(t).expr();
            m.add(Constraint::polytope(&h, &u, &dvector![1.0, 3.0, 3.0, 1.0]).unwrap())
                .unwrap();
        }
        m.minimize(traj.x(horizon)[0].clone() * 1.0);
        let p = m.compile().unwrap();
        (m, traj, p)
    }

    /// Position queries of every step, rotated by 30 degrees as the planners' q frames are.
    fn queries(traj: &Trajectory, horizon: usize) -> Vec<AffExpr> {
        let (s, c) = 30f64.to_radians().sin_cos();
        (1..=horizon)
            .flat_map(|t| {
                let x = traj.x(t);
                [c * &x[0] + s * &x[1] + 3.0, -s * &x[0] + c * &x[1] - 1.0]
            })
            .collect()
    }

    #[test]
    fn certificates_stay_valid_for_new_initial_states_and_are_exact_at_the_old_one() {
        let horizon = 6;
        let reused = ReusedLpBounds::new();
        let start = [0.0, 0.0, 8.0, 0.5];
        let moved = [
            start,
            [4.1, 0.3, 8.3, 0.9],
            [8.3, 0.6, 8.6, 1.6],
            [12.4, 1.2, 8.1, 2.2],
        ];
        let mut worst_loss: f64 = 0.0;
        for (step, x0) in moved.iter().enumerate() {
            let (_, traj, p) = ego(*x0, horizon);
            let oracle = reused.build(&p).unwrap();
            // The independent reference: fresh interior-point solves of the same LPs.
            let fresh = LpBounds.build(&p).unwrap();
            for e in queries(&traj, horizon) {
                let (lo, hi) = oracle.bounds(&e);
                let (flo, fhi) = fresh.bounds(&e);
                assert!(lo.is_finite() && hi.is_finite(), "step {step}: {lo} {hi}");
                // Valid: never inside the fresh interval (up to the fresh answer's own margin).
                assert!(
                    lo <= flo + 1e-5 && hi >= fhi - 1e-5,
                    "step {step}: {lo} {hi} vs {flo} {fhi}"
                );
                if step == 0 {
                    assert!((lo - flo).abs() < 1e-5 && (hi - fhi).abs() < 1e-5);
                }
                worst_loss = worst_loss.max(flo - lo).max(hi - fhi);
            }
        }
        let stats = reused.stats();
        assert_eq!(stats.fresh_compiles, 1);
        assert_eq!(stats.matched_compiles, moved.len() as u64 - 1);
        // Every later query was answered by a certificate.
        assert_eq!(stats.solved, 2 * 2 * horizon as u64);
        assert_eq!(stats.reused, 3 * 2 * 2 * horizon as u64);
        // On this path the loss is small: the same vertices stay optimal or nearly so.
        assert!(worst_loss < 2.0, "loss {worst_loss}");
    }

    #[test]
    fn another_structure_starts_afresh() {
        let reused = ReusedLpBounds::new();
        let (_, traj, p) = ego([0.0, 0.0, 8.0, 0.0], 4);
        let oracle = reused.build(&p).unwrap();
        let e = &queries(&traj, 4)[3];
        let first = oracle.bounds(e);
        // A horizon of 5: another A. The bound for the same expression is solved anew.
        let (_, _, longer) = ego([0.0, 0.0, 8.0, 0.0], 5);
        let oracle = reused.build(&longer).unwrap();
        let second = oracle.bounds(e);
        let fresh = LpBounds.build(&longer).unwrap().bounds(e);
        assert!((second.0 - fresh.0).abs() < 1e-9 && (second.1 - fresh.1).abs() < 1e-9);
        assert!(first.0.is_finite());
        let stats = reused.stats();
        assert_eq!(stats.fresh_compiles, 2);
        assert_eq!(stats.reused, 0);
        assert_eq!(stats.solved, 4);
    }

    #[test]
    fn alternating_structures_keep_their_certificates() {
        let reused = ReusedLpBounds::new();
        for round in 0..3 {
            for horizon in [4, 5] {
                let x0 = [0.3 * f64::from(round), 0.0, 8.0, 0.0];
                let (_, traj, p) = ego(x0, horizon);
                let e = &queries(&traj, horizon)[3];
                let got = reused.build(&p).unwrap().bounds(e);
                let fresh = LpBounds.build(&p).unwrap().bounds(e);
                assert!(got.0 <= fresh.0 + 1e-5 && got.1 >= fresh.1 - 1e-5);
            }
        }
        let stats = reused.stats();
        assert_eq!((stats.fresh_compiles, stats.matched_compiles), (2, 4));
        assert_eq!((stats.solved, stats.reused), (4, 8));
    }

    #[test]
    fn a_residual_on_an_unbounded_side_refuses_the_certificate() {
        // min x over x >= 1, x free above (row -x + s = -1). The dual z = 1 certifies 1. An
        // inexact z = 0.5 leaves r = 0.5 > 0 on x, bounded below by 1: still valid, 0.5 <= 1.
        // z = 1.5 leaves r = -0.5, and r x has no lower bound (x has no upper one): refused.
        let mut m = Model::new();
        let x = m.add_var("x").unwrap();
        m.add(AffExpr::from(x).geq(1.0)).unwrap();
        m.minimize(x * 1.0);
        let p = m.compile().unwrap();
        let boxes = interval_box(&p);
        assert_eq!((boxes.lower[0], boxes.upper[0]), (1.0, f64::INFINITY));
        let row = (0..p.m()).find(|&r| p.a.rows()[r].len() == 1).unwrap();
        let mut z = vec![0.0; p.m()];
        z[row] = 1.0;
        let exact = certified_minimum(&p, &boxes, &[1.0], &z).unwrap();
        assert!((exact - 1.0).abs() < 1e-5 && exact <= 1.0);
        z[row] = 0.5;
        let weak = certified_minimum(&p, &boxes, &[1.0], &z).unwrap();
        assert!((weak - 0.5).abs() < 1e-5 && weak <= 0.5);
        z[row] = 1.5;
        assert_eq!(certified_minimum(&p, &boxes, &[1.0], &z), None);
    }

    #[test]
    fn soc_projection_lands_on_the_cone() {
        let mut v = [1.0, 3.0, 4.0];
        project_soc(&mut v);
        assert!((v[0] - 3.0).abs() < 1e-12);
        assert!((v[1] * v[1] + v[2] * v[2]).sqrt() - v[0] < 1e-12);
        let mut w = [-6.0, 3.0, 4.0];
        project_soc(&mut w);
        assert_eq!(w, [0.0, 0.0, 0.0]);
        let mut inside = [5.0, 3.0, 4.0];
        project_soc(&mut inside);
        assert_eq!(inside, [5.0, 3.0, 4.0]);
    }
}

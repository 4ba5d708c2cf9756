//! The cone-program IR: Clarabel's standard form plus integer markers and provenance.
//!
//! ```text
//! minimize    sign * ( 1/2 x'Px + q'x + c )
//! subject to  A x + s = b,   s in K = K_1 x ... x K_p,   x_i integer for i in `integers`
//! ```
//!
//! `P` is stored upper triangular, `A` in compressed sparse columns, and every row of `A` keeps
//! the model statement that produced it ([`RowOrigin`]).

use crate::options::Disjunction;
use crate::var::{VarKind, VariableInfo};
use serde::{Deserialize, Serialize};

/// A sparse matrix in compressed sparse column form (Clarabel's layout).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CscMatrix {
    /// Number of rows.
    pub m: usize,
    /// Number of columns.
    pub n: usize,
    /// Column pointers, length `n + 1`.
    pub colptr: Vec<usize>,
    /// Row index of each stored entry.
    pub rowval: Vec<usize>,
    /// Value of each stored entry.
    pub nzval: Vec<f64>,
}

impl CscMatrix {
    /// The `m x n` zero matrix.
    pub fn zeros(m: usize, n: usize) -> Self {
        CscMatrix {
            m,
            n,
            colptr: vec![0; n + 1],
            rowval: Vec::new(),
            nzval: Vec::new(),
        }
    }

    /// Build from `(row, col, value)` triplets; duplicates are summed, explicit zeros dropped,
    /// rows sorted within each column.
    ///
    /// # Panics
    /// When a triplet lies outside `m x n` (an internal invariant of the compiler).
    pub fn from_triplets(m: usize, n: usize, mut triplets: Vec<(usize, usize, f64)>) -> Self {
        triplets.sort_by_key(|t| (t.1, t.0));
        let mut colptr = vec![0usize; n + 1];
        let mut rowval = Vec::with_capacity(triplets.len());
        let mut nzval: Vec<f64> = Vec::with_capacity(triplets.len());
        let mut last: Option<(usize, usize)> = None;
        for (r, c, v) in triplets {
            assert!(r < m && c < n, "triplet ({r}, {c}) outside {m} x {n}");
            if last == Some((r, c)) {
                if let Some(x) = nzval.last_mut() {
                    *x += v;
                }
                continue;
            }
            last = Some((r, c));
            rowval.push(r);
            nzval.push(v);
            colptr[c + 1] += 1;
        }
        for c in 0..n {
            colptr[c + 1] += colptr[c];
        }
        let mut out = CscMatrix {
            m,
            n,
            colptr,
            rowval,
            nzval,
        };
        out.drop_zeros();
        out
    }

    fn drop_zeros(&mut self) {
        let mut colptr = vec![0usize; self.n + 1];
        let mut k = 0;
        for c in 0..self.n {
            for idx in self.colptr[c]..self.colptr[c + 1] {
                if self.nzval[idx] != 0.0 {
                    self.rowval[k] = self.rowval[idx];
                    self.nzval[k] = self.nzval[idx];
                    k += 1;
                }
            }
            colptr[c + 1] = k;
        }
        self.rowval.truncate(k);
        self.nzval.truncate(k);
        self.colptr = colptr;
    }

    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.nzval.len()
    }

    /// Iterate over `(row, col, value)`.
    pub fn triplets(&self) -> impl Iterator<Item = (usize, usize, f64)> + '_ {
        (0..self.n).flat_map(move |c| {
            (self.colptr[c]..self.colptr[c + 1]).map(move |k| (self.rowval[k], c, self.nzval[k]))
        })
    }

    /// `y = self * x`.
    pub fn mul_vec(&self, x: &[f64]) -> Vec<f64> {
        let mut y = vec![0.0; self.m];
        for (r, c, v) in self.triplets() {
            y[r] += v * x[c];
        }
        y
    }

    /// The rows as lists of `(col, value)`, for row-wise reading.
    pub fn rows(&self) -> Vec<Vec<(usize, f64)>> {
        let mut rows = vec![Vec::new(); self.m];
        for (r, c, v) in self.triplets() {
            rows[r].push((c, v));
        }
        rows
    }

    /// Structural checks: pointer monotonicity, lengths, sorted in-range rows, finite values.
    pub fn check(&self) -> Result<(), String> {
        if self.colptr.len() != self.n + 1 || self.colptr.first() != Some(&0) {
            return Err("colptr must have n + 1 entries starting at 0".into());
        }
        if self.colptr.windows(2).any(|w| w[0] > w[1]) {
            return Err("colptr must be non-decreasing".into());
        }
        if self.colptr[self.n] != self.rowval.len() || self.rowval.len() != self.nzval.len() {
            return Err("colptr[n], rowval and nzval lengths disagree".into());
        }
        for c in 0..self.n {
            let rows = &self.rowval[self.colptr[c]..self.colptr[c + 1]];
            if rows.iter().any(|&r| r >= self.m) || rows.windows(2).any(|w| w[0] >= w[1]) {
                return Err(format!(
                    "column {c}: row indices out of range or not increasing"
                ));
            }
        }
        if self.nzval.iter().any(|v| !v.is_finite()) {
            return Err("non-finite entry".into());
        }
        Ok(())
    }
}

/// One cone of the product `K`, in the order its rows appear.
///
/// Each kind is the Clarabel 0.11 cone of the same name, in Clarabel's row order and scaling
/// (the [`cones`](crate::cones) module has the exact definitions, the dual cones, and the
/// membership, projection and dual-projection primitives of every kind).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Cone {
    /// `s = 0` (equalities), of the given dimension.
    Zero(usize),
    /// `s >= 0` (inequalities), of the given dimension.
    Nonnegative(usize),
    /// `s_0 >= ||s_{1..}||_2`, of the given dimension (at least 1).
    SecondOrder(usize),
    /// The exponential cone, 3 rows `(x, y, z)`: the closure of
    /// `{y e^(x/y) <= z, y > 0}` (Clarabel's `ExponentialConeT`; the third entry is the bound).
    Exponential,
    /// The power cone with parameter `alpha` in `(0, 1)`, 3 rows `(x, y, z)`:
    /// `x^alpha y^(1 - alpha) >= |z|`, `x, y >= 0` (Clarabel's `PowerConeT`).
    Power(f64),
    /// The cone of positive semidefinite `n x n` matrices, `n (n + 1) / 2` rows: the upper
    /// triangle by columns, `(X_00, X_01, X_11, X_02, ...)`, with every off-diagonal entry
    /// scaled by `sqrt(2)` (Clarabel's `PSDTriangleConeT(n)`).
    PsdTriangle(usize),
}

impl Cone {
    /// Number of rows of this cone (for a [`PsdTriangle`](Cone::PsdTriangle) too large to
    /// count, `usize::MAX`, which [`Cone::validate`] refuses).
    pub fn dim(&self) -> usize {
        match *self {
            Cone::Zero(d) | Cone::Nonnegative(d) | Cone::SecondOrder(d) => d,
            Cone::Exponential | Cone::Power(_) => 3,
            Cone::PsdTriangle(n) => crate::cones::triangle_dim(n).unwrap_or(usize::MAX),
        }
    }
}

/// The worst constraint of a point (a linear row, or a nonlinear cone block), from
/// [`ConeProgram::relative_violation`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RowViolation {
    /// The worst linear row, or the first row of the worst nonlinear block (`0` when the
    /// program has no rows).
    pub row: usize,
    /// Its violation at the point, `s = b - A x` ([`Cone::violation`] for a block).
    pub absolute: f64,
    /// `absolute` divided by its magnitude `max(1, |b_i|, sum_j |A_ij x_j|)` (largest over a
    /// block's rows); infinite when the point has a NaN or infinite entry.
    pub relative: f64,
}

/// What kind of model statement a row comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum StatementKind {
    /// A convex constraint written by the user.
    Constraint,
    /// Dynamics equalities.
    Dynamics,
    /// A variable's bound.
    VariableBound,
    /// A single chance or CVaR constraint.
    Risk,
    /// An `avoid` statement (uncertain polytope, Big-M disjunction).
    Avoid,
}

/// A model statement, as listed in the program.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StatementInfo {
    /// The statement's label.
    pub label: String,
    /// Its kind.
    pub kind: StatementKind,
}

/// Where a Big-M constant came from.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum BigMSource {
    /// Given by the user.
    User,
    /// Derived from bounds the compiler proved (variable bounds through the dynamics).
    Derived,
    /// The smaller of the two: derived bound tighter than the user's value.
    DerivedTighterThanUser,
}

/// What part of a reformulation a row is, so that consumers select rows by type, never by
/// their display role.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum RowKind {
    /// A row without a more specific part: a user's constraint, the dynamics, a bound.
    #[default]
    Other,
    /// A risk cone of Lemma 1 / Theorem 1, `mu^T q + c ||L^T q|| (+ w) <= rhs` (its head and
    /// tail rows; with the convex hull, on the face's copy `q_f`).
    RiskCone,
    /// The auxiliary cone `w >= c_nd ||q||` of the n-dimensional mean bound.
    MeanBoundAux,
    /// `sum_i z_i = 1` of a one-hot group.
    OneHot,
    /// Convex hull: `p = sum_f p_f`, one row per entry of `p`.
    HullSum,
    /// Convex hull: `l z_f <= p_f` or `p_f <= u z_f`, one row per entry of `p_f` and side.
    HullBox,
    /// An elastic slack's `sigma >= 0` ([`crate::compile::Compilation::elastic`]).
    ElasticSlack,
}

/// Indices that locate a row within a statement: step, obstacle, mode, face, and Big-M data.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RowTags {
    /// Time step.
    pub step: Option<usize>,
    /// Obstacle index.
    pub obstacle: Option<usize>,
    /// Mode index.
    pub mode: Option<usize>,
    /// Face index (with the convex hull also the copy `p_f` the row is on).
    pub face: Option<usize>,
    /// The Big-M constant of this row and where it came from.
    pub big_m: Option<(f64, BigMSource)>,
    /// A short role for display, e.g. `"cone head"`, `"one-hot"`, `"x <= ub"`.
    pub role: Option<String>,
    /// Index of the event within an avoidance statement.
    #[serde(default)]
    pub event: Option<usize>,
    /// The row's part of its reformulation.
    #[serde(default)]
    pub kind: RowKind,
}

/// The model statement a row of `A` came from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RowOrigin {
    /// Index into [`ConeProgram::statements`].
    pub statement: usize,
    /// Row number within that statement.
    pub index: usize,
    /// Step, obstacle, mode, face and Big-M of the row.
    pub tags: RowTags,
}

/// The rows of `A` that hold a variable's lower and upper bound (`-x <= -l`, `x <= u`).
///
/// Branch and bound changes only `b` at these rows, so the factorisation pattern is kept.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct BoundRows {
    /// Row of `-x_i + s = -l`.
    pub lower: Option<usize>,
    /// Row of `x_i + s = u`.
    pub upper: Option<usize>,
}

/// A set of binaries of which exactly one is 1 (the faces of one obstacle, mode and step),
/// with the event, mode and face of every binary, so that a solution is read back by type.
///
/// Build one from the default for new fields' sake: `OneHotGroup { vars, ..Default::default() }`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct OneHotGroup {
    /// The binary variables' columns, in face order.
    pub vars: Vec<usize>,
    /// Time step of the group.
    pub step: Option<usize>,
    /// Obstacle.
    pub obstacle: Option<usize>,
    /// Mode.
    pub mode: Option<usize>,
    /// For each binary, the rows it switches: its Big-M rows, or, in a convex-hull group, the
    /// rows of its face's cone on the face's copy (which hold trivially at `z_f = 0`, where
    /// the copy is 0).
    pub rows: Vec<Vec<usize>>,
    /// The statement (index into [`ConeProgram::statements`]) of the group.
    #[serde(default)]
    pub statement: Option<usize>,
    /// The event within that statement.
    #[serde(default)]
    pub event: Option<usize>,
    /// For each binary, the face of the uncertain polytope it selects (same order as `vars`;
    /// faces presolve dropped are missing, so `faces[i]` need not be `i`).
    #[serde(default)]
    pub faces: Vec<usize>,
    /// How the disjunction was written.
    #[serde(default)]
    pub disjunction: Disjunction,
    /// For a convex-hull group, per binary: the columns of its face's copy `p_f`, one per
    /// non-constant entry of the event's `q`, in the same order for every face (so entry `k`
    /// of `q` is the sum of column `k` over the faces' copies). Empty for Big-M.
    ///
    /// With [`rows`](Self::rows) this says how to read a face's cone at the aggregate point:
    /// the copy replaced by the sum of the copies and `z_f` by 1.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub copies: Vec<Vec<usize>>,
}

impl OneHotGroup {
    /// The face selected by column `col`, when it is one of the group's binaries.
    pub fn face_of(&self, col: usize) -> Option<usize> {
        let i = self.vars.iter().position(|&c| c == col)?;
        self.faces.get(i).copied()
    }

    /// The binary column that selects `face`, when the group has one.
    pub fn column_of(&self, face: usize) -> Option<usize> {
        let i = self.faces.iter().position(|&f| f == face)?;
        self.vars.get(i).copied()
    }

    /// The face whose binary is above 1/2 at `x` (None when none is, or `x` is too short).
    pub fn chosen_face(&self, x: &[f64]) -> Option<usize> {
        let i = self
            .vars
            .iter()
            .position(|&c| x.get(c).is_some_and(|v| *v > 0.5))?;
        self.faces.get(i).copied()
    }
}

/// A compiled program in Clarabel's standard form plus integer markers and provenance.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConeProgram {
    /// Number of variables.
    pub n: usize,
    /// Upper triangle of `P` (`n x n`).
    pub p: CscMatrix,
    /// Linear objective `q`.
    pub q: Vec<f64>,
    /// Constant added to the objective.
    pub objective_constant: f64,
    /// `+1` for a minimisation; `-1` when the user maximised (the stored data is the
    /// minimisation of the negated objective, and the user's value is `sign * value`).
    pub objective_sign: f64,
    /// Constraint matrix (`m x n`).
    pub a: CscMatrix,
    /// Right-hand side (`m`).
    pub b: Vec<f64>,
    /// The cones, in row order.
    pub cones: Vec<Cone>,
    /// Name, kind and bounds of every variable.
    pub variables: Vec<VariableInfo>,
    /// Columns of integer (binary or general) variables, increasing.
    pub integers: Vec<usize>,
    /// Bound rows per variable (same length as `variables`).
    pub bound_rows: Vec<BoundRows>,
    /// One-hot groups the compiler made (branch and bound may branch on a whole group).
    pub groups: Vec<OneHotGroup>,
    /// The model's statements.
    pub statements: Vec<StatementInfo>,
    /// Provenance of every row (same length as `b`).
    pub rows: Vec<RowOrigin>,
}

impl ConeProgram {
    /// Number of rows `m`.
    pub fn m(&self) -> usize {
        self.b.len()
    }

    /// Number of binary variables.
    pub fn num_binaries(&self) -> usize {
        self.variables
            .iter()
            .filter(|v| v.kind == VarKind::Binary)
            .count()
    }

    /// True when some variable is integer.
    pub fn has_integers(&self) -> bool {
        !self.integers.is_empty()
    }

    /// The user's objective value at `x` (`sign * (1/2 x'Px + q'x + c)`, with `P` symmetric
    /// from its upper triangle).
    pub fn objective_value(&self, x: &[f64]) -> f64 {
        let mut quad = 0.0;
        for (r, c, v) in self.p.triplets() {
            let w = if r == c { 0.5 } else { 1.0 };
            quad += w * v * x[r] * x[c];
        }
        let lin: f64 = self.q.iter().zip(x).map(|(a, b)| a * b).sum();
        self.objective_sign * (quad + lin + self.objective_constant)
    }

    /// The largest violation of `A x + s = b, s in K` at `x` (0 when feasible), with integrality
    /// ignored: the largest [`Cone::violation`] of `s = b - A x` over the cones.
    pub fn max_violation(&self, x: &[f64]) -> f64 {
        let ax = self.a.mul_vec(x);
        let s: Vec<f64> = self.b.iter().zip(&ax).map(|(b, a)| b - a).collect();
        let mut worst = 0.0f64;
        let mut start = 0;
        for cone in &self.cones {
            let v = cone.violation(&s[start..start + cone.dim()]);
            worst = if v.is_nan() { f64::NAN } else { worst.max(v) };
            start += cone.dim();
        }
        worst
    }

    /// The constraint of `A x + s = b, s in K` that `x` violates most relative to its
    /// magnitude (integrality ignored): a row of a zero or nonnegative cone on its own, with
    /// `violation / max(1, |b_i|, sum_j |A_ij x_j|)` (each row is its own constraint, as in
    /// SCIP's relative tolerance), and a second-order, exponential, power or PSD cone as a whole
    /// block, its [`Cone::violation`] over the largest `|b_i|` and row activity of its rows.
    /// Rows whose terms cancel are judged against the size of the terms, which is the accuracy
    /// floating point can give them.
    ///
    /// ```
    /// use riskcone_dsl::Model;
    /// let mut m = Model::new();
    /// let x = m.add_var("x").unwrap();
    /// m.add((1e6 * x).leq(2e6)).unwrap();
    /// m.minimize(x * 1.0);
    /// let p = m.compile().unwrap();
    /// // 1e6 * (2 + 1e-9) - 2e6 = 1e-3 above the side, 5e-10 of the row's 2e6.
    /// let v = p.relative_violation(&[2.0 + 1e-9]);
    /// assert!((v.relative - 5e-10).abs() < 1e-15 && v.absolute > 9e-4);
    /// assert_eq!(p.relative_violation(&[2.0]).relative, 0.0);
    /// ```
    pub fn relative_violation(&self, x: &[f64]) -> RowViolation {
        let mut ax = vec![0.0; self.m()];
        let mut size = vec![0.0; self.m()];
        for (r, c, v) in self.a.triplets() {
            let term = v * x[c];
            ax[r] += term;
            size[r] += term.abs();
        }
        let mut worst = RowViolation {
            row: 0,
            absolute: 0.0,
            relative: 0.0,
        };
        if x.iter().any(|v| !v.is_finite()) {
            worst.relative = f64::INFINITY;
            worst.absolute = f64::INFINITY;
            return worst;
        }
        let magnitude = |r: usize| 1.0f64.max(self.b[r].abs()).max(size[r]);
        let mut note = |row: usize, absolute: f64, scale: f64| {
            let relative = if absolute.is_nan() {
                f64::INFINITY
            } else {
                absolute / scale
            };
            if relative > worst.relative {
                worst = RowViolation {
                    row,
                    absolute,
                    relative,
                };
            }
        };
        let mut start = 0;
        let mut s = Vec::new();
        for cone in &self.cones {
            let rows = start..start + cone.dim();
            start = rows.end;
            match cone {
                // Each row alone: a block of many rows must not lend one row the magnitude of
                // another (a row `-4 >= 0` next to `9e7 >= 0` is violated by 4, not 4e-8).
                Cone::Zero(_) | Cone::Nonnegative(_) => {
                    for r in rows {
                        let slack = self.b[r] - ax[r];
                        let absolute = if matches!(cone, Cone::Zero(_)) {
                            slack.abs()
                        } else {
                            (-slack).max(0.0)
                        };
                        note(r, absolute, magnitude(r));
                    }
                }
                _ => {
                    s.clear();
                    s.extend(rows.clone().map(|r| self.b[r] - ax[r]));
                    let scale = rows.clone().fold(1.0f64, |m, r| m.max(magnitude(r)));
                    note(rows.start, cone.violation(&s), scale);
                }
            }
        }
        worst
    }

    /// The largest distance of an integer variable's value from the nearest integer (0 when
    /// every integer is integral, NaN for a NaN value).
    pub fn integrality_violation(&self, x: &[f64]) -> f64 {
        self.integers.iter().fold(0.0f64, |m, &j| {
            let v = x[j];
            let d = (v - v.round()).abs();
            if d.is_nan() || m.is_nan() {
                f64::NAN
            } else {
                m.max(d)
            }
        })
    }

    /// Structural validity: sizes agree, cones cover the rows, matrices well formed.
    pub fn check(&self) -> Result<(), String> {
        self.a.check().map_err(|e| format!("A: {e}"))?;
        self.p.check().map_err(|e| format!("P: {e}"))?;
        if self.a.n != self.n || self.p.n != self.n || self.p.m != self.n {
            return Err("A and P must have n columns, P n rows".into());
        }
        if self.q.len() != self.n || self.variables.len() != self.n {
            return Err("q and variables must have n entries".into());
        }
        if self.a.m != self.b.len() || self.rows.len() != self.b.len() {
            return Err("A, b and rows must have m rows".into());
        }
        let mut rows = 0usize;
        for (k, cone) in self.cones.iter().enumerate() {
            cone.validate().map_err(|e| format!("cone {k}: {e}"))?;
            rows = rows
                .checked_add(cone.dim())
                .ok_or_else(|| "cone dimensions overflow".to_string())?;
        }
        if rows != self.b.len() {
            return Err("cone dimensions must add up to m".into());
        }
        if self.b.iter().chain(&self.q).any(|v| !v.is_finite()) {
            return Err("b and q must be finite".into());
        }
        if self.p.triplets().any(|(r, c, _)| r > c) {
            return Err("P must be upper triangular".into());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `x0 + x1 = 1` (zero cone), `x0 <= 2` (nonnegative), `||(x0, x1)|| <= 3` (second order)
    /// and an empty second-order cone, built by hand.
    fn small() -> ConeProgram {
        let a = CscMatrix::from_triplets(
            5,
            2,
            vec![
                (0, 0, 1.0),
                (0, 1, 1.0),
                (1, 0, 1.0),
                (3, 0, -1.0),
                (4, 1, -1.0),
            ],
        );
        ConeProgram {
            n: 2,
            p: CscMatrix::zeros(2, 2),
            q: vec![0.0; 2],
            objective_constant: 0.0,
            objective_sign: 1.0,
            a,
            b: vec![1.0, 2.0, 3.0, 0.0, 0.0],
            cones: vec![
                Cone::Zero(1),
                Cone::Nonnegative(1),
                Cone::SecondOrder(0),
                Cone::SecondOrder(3),
            ],
            variables: (0..2)
                .map(|j| VariableInfo {
                    name: format!("x{j}"),
                    kind: VarKind::Continuous,
                    lower: f64::NEG_INFINITY,
                    upper: f64::INFINITY,
                })
                .collect(),
            integers: Vec::new(),
            bound_rows: vec![BoundRows::default(); 2],
            groups: Vec::new(),
            statements: Vec::new(),
            rows: (0..5)
                .map(|index| RowOrigin {
                    statement: 0,
                    index,
                    tags: RowTags::default(),
                })
                .collect(),
        }
    }

    #[test]
    fn empty_cones_are_checked_without_a_panic() {
        // A second-order cone of dimension 0 used to index its missing head.
        let p = small();
        assert!(p.check().is_ok());
        assert_eq!(p.max_violation(&[0.5, 0.5]), 0.0);
        assert_eq!(p.relative_violation(&[0.5, 0.5]).relative, 0.0);
    }

    #[test]
    fn relative_violation_names_the_worst_block_by_hand() {
        let p = small();
        // x = (3, -2): the equality holds; x0 <= 2 is broken by 1 with |b| = 2 and activity 3
        // (relative 1/3), the cone by sqrt(13) - 3 with scale max(3, |x0|, |x1|) = 3 (0.20).
        let v = p.relative_violation(&[3.0, -2.0]);
        assert_eq!(v.row, 1);
        assert!((v.absolute - 1.0).abs() < 1e-15 && (v.relative - 1.0 / 3.0).abs() < 1e-15);
        // x = (-3, 4): only the cone, 5 - 3 = 2 over scale 4.
        let w = p.relative_violation(&[-3.0, 4.0]);
        assert_eq!(w.row, 2);
        assert!((w.absolute - 2.0).abs() < 1e-12 && (w.relative - 0.5).abs() < 1e-12);
        assert_eq!(p.max_violation(&[3.0, -2.0]), 1.0);
        // NaN and infinite points are infinitely violated, never passed.
        assert_eq!(
            p.relative_violation(&[f64::NAN, 0.0]).relative,
            f64::INFINITY
        );
        assert!(p.max_violation(&[f64::NAN, 0.0]).is_nan());
        assert_eq!(
            p.relative_violation(&[f64::INFINITY, 0.0]).relative,
            f64::INFINITY
        );
    }

    #[test]
    fn each_linear_row_is_judged_by_its_own_magnitude() {
        // No variables; the nonnegative block holds -4 >= 0 and 9e7 >= 0. By hand, the first
        // row is violated by 4 against its own magnitude max(1, 4) = 4: relative 1 (judged with
        // the block's largest |b| it was 4 / 9e7 = 4.4e-8, and passed).
        let mut p = small();
        p.n = 0;
        p.a = CscMatrix::zeros(2, 0);
        p.p = CscMatrix::zeros(0, 0);
        p.q.clear();
        p.variables.clear();
        p.bound_rows.clear();
        p.b = vec![-4.0, 9e7];
        p.cones = vec![Cone::Nonnegative(2)];
        p.rows.truncate(2);
        assert!(p.check().is_ok());
        let v = p.relative_violation(&[]);
        assert_eq!((v.row, v.absolute, v.relative), (0, 4.0, 1.0));
        // The same in an equality block: row 1 of (0, -3e-7) = 0 is 3e-7 off against 1.
        p.b = vec![5e8, -3e-7];
        p.cones = vec![Cone::Zero(2)];
        let w = p.relative_violation(&[]);
        assert_eq!(w.row, 0);
        assert_eq!(w.relative, 1.0);
        p.b = vec![0.0, -3e-7];
        let w = p.relative_violation(&[]);
        assert_eq!(w.row, 1);
        assert!((w.relative - 3e-7).abs() < 1e-20);
    }

    #[test]
    fn integrality_violation_is_the_distance_to_the_nearest_integer() {
        let mut p = small();
        p.integers = vec![1];
        assert_eq!(p.integrality_violation(&[0.3, 2.0]), 0.0);
        assert!((p.integrality_violation(&[0.0, -1.25]) - 0.25).abs() < 1e-15);
        assert!(p.integrality_violation(&[0.0, f64::NAN]).is_nan());
    }
}

//! Setup shared by every node: the integer columns, the rows of `A` that hold their bounds, the
//! root bounds rounded to integers and tightened by bound propagation, the box of every
//! column that the certificates of [`certificate`](crate::certificate) use, and, for a
//! program without group records, the one-hot groups its rows state
//! ([`structure`](super::structure)); last, the Big-M rows' binary coefficients are
//! tightened to the root box ([`presolve`](super::presolve)).
//!
//! Programs compiled by riskcone carry a bound row for each finite bound
//! ([`ConeProgram::bound_rows`]). A row is used only if it has exactly the expected form (one
//! entry, `-1` for a lower bound and `+1` for an upper bound, in a nonnegative cone); otherwise,
//! or when the row is missing (a program from elsewhere, or an infinite bound), a new row is
//! appended. A row whose bound is infinite is left out of the relaxation until branching gives
//! it a value. This is done once per solve, never per node.
//!
//! An integer whose finite bound exceeds [`MAX_INTEGER_MAGNITUDE`] (`2^53`, beyond which not
//! every integer is a double) is refused with an error.

use super::presolve::tighten_coefficients;
use super::propagate::{pair_bounds, Propagator};
use super::relaxation::IntegerBoundRows;
use super::structure::detect_groups;
use crate::error::SolverError;
use crate::scaling::column_scales;
use riskcone_dsl::{Cone, ConeProgram, RowOrigin, RowTags, StatementInfo, StatementKind};
use std::borrow::Cow;

/// The largest finite bound an integer variable may have: `2^53`.
pub const MAX_INTEGER_MAGNITUDE: f64 = 9_007_199_254_740_992.0;

/// The program with a bound row for every side of every integer, and the root bounds.
#[derive(Clone, Debug)]
pub(crate) struct Prepared<'a> {
    /// The working program (borrowed unless rows had to be appended or Big-M coefficients
    /// were tightened, see [`presolve`](super::presolve)); relaxations are solved on it,
    /// candidates are checked on the user's program.
    pub program: Cow<'a, ConeProgram>,
    /// Bound rows of integer `k` (`k` indexes `program.integers`).
    pub rows: Vec<IntegerBoundRows>,
    /// Root lower bound of integer `k` (integral or `-inf`).
    pub lower: Vec<f64>,
    /// Root upper bound of integer `k` (integral or `+inf`).
    pub upper: Vec<f64>,
    /// For each column, its integer index `k`, if it is an integer.
    pub integer_of: Vec<Option<usize>>,
    /// The root box of every column (the integers' entries equal `lower`/`upper`).
    pub col_lower: Vec<f64>,
    /// Upper side of the root box.
    pub col_upper: Vec<f64>,
    /// Rows that hold an integer's bound (their content is `lower`/`upper`, not `b`).
    pub bound_row: Vec<bool>,
    /// Bound propagation over the other linear rows.
    pub propagator: Propagator,
    /// The factors of the continuous columns in extreme units
    /// ([`column_scales`](crate::scaling::column_scales) of `program`; `None`: none), under
    /// which the Clarabel relaxation solves and rays are checked.
    pub scales: Option<Vec<f64>>,
    /// The entries of `A` (in the units of `scales`; the search recomputes it without its
    /// root cut rows) within a row or a column span more than [`BADLY_SCALED`]: a
    /// relaxation's `Solved` claim is then checked against its certified bound
    /// ([`evaluate`](super::evaluate)).
    pub badly_scaled: bool,
    /// The objective is its constant alone (`q = 0`, `P = 0`, as in the search for a feasible
    /// point after an unbounded root): every node is bounded by the constant.
    pub constant_objective: bool,
}

/// A program is badly scaled when the nonzero entries of `A` within one row, or within one
/// column, span more than this ratio (largest over smallest magnitude, after column scaling).
/// The CBLIB instances span at most 2.5e6 (`pajtest_sdp_cardls`), the planning programs of
/// scene 1 at most 2.2e3 and their elastic copies (`--explain`) 9.6e5; the solver fuzzer's
/// extreme coefficients (1e9 to 1e15 beside entries near 1) and rows scaled by up to 1e12
/// lie beyond.
pub const BADLY_SCALED: f64 = 1e8;

/// Largest ratio of largest over smallest nonzero `|A_ij s_j|` within one row and within one
/// column (1 without nonzeros), over the rows outside `skip`. The search skips its root cut
/// rows (`original.m()..` up to the rows `prepare` appends), found by their position, not
/// by their labels: the user's program decides how well it is scaled. A cut is normalised to
/// a largest coefficient of 1, with entries down to 1e-6: beside a column's entries near 1e3
/// it would span 1e9 and demote every node's `Solved` claim.
pub(crate) fn line_range(
    program: &ConeProgram,
    scales: Option<&[f64]>,
    skip: std::ops::Range<usize>,
) -> f64 {
    let a = &program.a;
    let m = program.m();
    let mut row_lo = vec![f64::INFINITY; m];
    let mut row_hi = vec![0.0f64; m];
    let mut worst = 1.0f64;
    for j in 0..a.n {
        let s = scales.and_then(|s| s.get(j)).copied().unwrap_or(1.0);
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        for idx in a.colptr[j]..a.colptr[j + 1] {
            let v = (a.nzval[idx] * s).abs();
            if v > 0.0 && v.is_finite() && !skip.contains(&a.rowval[idx]) {
                lo = lo.min(v);
                hi = hi.max(v);
                let r = a.rowval[idx];
                row_lo[r] = row_lo[r].min(v);
                row_hi[r] = row_hi[r].max(v);
            }
        }
        if hi > 0.0 {
            worst = worst.max(hi / lo);
        }
    }
    for r in 0..m {
        if row_hi[r] > 0.0 {
            worst = worst.max(row_hi[r] / row_lo[r]);
        }
    }
    worst
}

/// Which side of a variable a bound row holds.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Side {
    Lower,
    Upper,
}

/// True when row `row` is `-x_j + s = -l` (lower) or `x_j + s = u` (upper) and nothing else.
fn is_bound_row(
    program: &ConeProgram,
    nonnegative: &[bool],
    row_entries: &[u32],
    column: usize,
    row: usize,
    side: Side,
) -> bool {
    if row >= program.m() || !nonnegative[row] || row_entries[row] != 1 {
        return false;
    }
    let a = &program.a;
    let range = a.colptr[column]..a.colptr[column + 1];
    let want = if side == Side::Lower { -1.0 } else { 1.0 };
    match a.rowval[range.clone()].binary_search(&row) {
        Ok(pos) => a.nzval[range.start + pos] == want,
        Err(_) => false,
    }
}

/// Refuse a finite integer bound beyond `2^53`.
fn check_magnitude(name: &str, value: f64) -> Result<(), SolverError> {
    if value.is_finite() && value.abs() > MAX_INTEGER_MAGNITUDE {
        return Err(SolverError::InvalidProgram(format!(
            "integer variable '{name}' has the bound {value:e}, beyond 2^53 where not every \
             integer is a double"
        )));
    }
    Ok(())
}

/// Find or make the bound rows of every integer, the root bounds and the root box; `None` when
/// the program is infeasible by its bounds alone (an integer without an integral value in its
/// bounds, or a contradiction that bound propagation finds).
pub(crate) fn prepare<'a>(
    program: &'a ConeProgram,
    int_tol: f64,
) -> Result<Option<Prepared<'a>>, SolverError> {
    let m = program.m();
    let mut nonnegative = vec![false; m];
    let mut start = 0;
    for cone in &program.cones {
        if let Cone::Nonnegative(d) = cone {
            nonnegative[start..start + d]
                .iter_mut()
                .for_each(|v| *v = true);
        }
        start += cone.dim();
    }
    let mut row_entries = vec![0u32; m];
    for &r in &program.a.rowval {
        row_entries[r] += 1;
    }

    let mut integer_of = vec![None; program.n];
    let mut rows = Vec::with_capacity(program.integers.len());
    let mut lower = Vec::with_capacity(program.integers.len());
    let mut upper = Vec::with_capacity(program.integers.len());
    // Rows to append: (column, side, bound value; 0 stands in for an infinite one).
    let mut missing: Vec<(usize, Side, f64)> = Vec::new();
    for (k, &j) in program.integers.iter().enumerate() {
        if j >= program.n || integer_of[j].is_some() {
            return Err(SolverError::InvalidProgram(format!(
                "integer column {j} is out of range or listed twice"
            )));
        }
        integer_of[j] = Some(k);
        let info = &program.variables[j];
        let given = program.bound_rows.get(j).copied().unwrap_or_default();
        let mut pair = IntegerBoundRows {
            column: j,
            lower_row: usize::MAX,
            upper_row: usize::MAX,
        };
        let (mut lo, mut hi) = (info.lower, info.upper);
        if lo.is_nan() || hi.is_nan() {
            return Err(SolverError::InvalidProgram(format!(
                "integer variable '{}' has a NaN bound",
                info.name
            )));
        }
        match given.lower {
            Some(r) if is_bound_row(program, &nonnegative, &row_entries, j, r, Side::Lower) => {
                pair.lower_row = r;
                lo = lo.max(-program.b[r]);
            }
            _ => missing.push((j, Side::Lower, lo)),
        }
        match given.upper {
            Some(r) if is_bound_row(program, &nonnegative, &row_entries, j, r, Side::Upper) => {
                pair.upper_row = r;
                hi = hi.min(program.b[r]);
            }
            _ => missing.push((j, Side::Upper, hi)),
        }
        check_magnitude(&info.name, lo)?;
        check_magnitude(&info.name, hi)?;
        rows.push(pair);
        lower.push((lo - int_tol).ceil());
        upper.push((hi + int_tol).floor());
    }
    if lower.iter().zip(&upper).any(|(l, u)| l > u) {
        return Ok(None);
    }
    let program = if missing.is_empty() {
        Cow::Borrowed(program)
    } else {
        Cow::Owned(append_bound_rows(program, &missing, &integer_of, &mut rows))
    };
    let p = program.as_ref();
    let mut bound_row = vec![false; p.m()];
    for r in &rows {
        bound_row[r.lower_row] = true;
        bound_row[r.upper_row] = true;
    }
    let integer: Vec<bool> = integer_of.iter().map(Option::is_some).collect();
    let propagator = Propagator::new(p, &integer, &bound_row);
    let mut col_lower = vec![f64::NEG_INFINITY; p.n];
    let mut col_upper = vec![f64::INFINITY; p.n];
    for (k, r) in rows.iter().enumerate() {
        col_lower[r.column] = lower[k];
        col_upper[r.column] = upper[k];
    }
    pair_bounds(p, &integer, &mut col_lower, &mut col_upper);
    let mut touched = Vec::new();
    let mut seen = vec![false; p.n];
    if propagator
        .propagate(
            &mut col_lower,
            &mut col_upper,
            None,
            true,
            &mut touched,
            &mut seen,
        )
        .is_err()
    {
        return Ok(None);
    }
    for (k, r) in rows.iter().enumerate() {
        lower[k] = col_lower[r.column];
        upper[k] = col_upper[r.column];
    }
    // A program without group records (a plain CBF file, a hand-built program) may still
    // state its disjunctions in its rows.
    let detected = if p.groups.is_empty() {
        let binary: Vec<bool> = (0..p.n)
            .map(|j| integer[j] && col_lower[j] == 0.0 && col_upper[j] == 1.0)
            .collect();
        detect_groups(p, &binary, &bound_row)
    } else {
        Vec::new()
    };
    let mut program = program;
    if !detected.is_empty() {
        program.to_mut().groups = detected;
    }
    // Coefficient tightening of the Big-M rows over the root box (valid for every
    // integer-feasible point, see `presolve`): in the working copy only; the candidates are
    // checked on the user's program. Tried on a scratch copy first so that a program with
    // nothing to tighten stays borrowed.
    let binary: Vec<bool> = (0..integer.len())
        .map(|j| integer[j] && col_lower[j] == 0.0 && col_upper[j] == 1.0)
        .collect();
    if binary.iter().any(|&b| b) {
        let mut scratch = program.as_ref().clone();
        if tighten_coefficients(&mut scratch, &binary, &col_lower, &col_upper, &bound_row) > 0 {
            program = Cow::Owned(scratch);
        }
    }
    let scales = column_scales(program.as_ref(), &integer);
    let badly_scaled = line_range(program.as_ref(), scales.as_deref(), 0..0) > BADLY_SCALED;
    let p = program.as_ref();
    let constant_objective = p.q.iter().all(|&v| v == 0.0) && p.p.nzval.iter().all(|&v| v == 0.0);
    Ok(Some(Prepared {
        scales,
        badly_scaled,
        constant_objective,
        program,
        rows,
        lower,
        upper,
        integer_of,
        col_lower,
        col_upper,
        bound_row,
        propagator,
    }))
}

/// A copy of `program` with one nonnegative row per missing bound, appended at the end (an
/// infinite bound gets the placeholder 0: such a row is left out of every solve while its
/// bound stays infinite).
fn append_bound_rows(
    program: &ConeProgram,
    missing: &[(usize, Side, f64)],
    integer_of: &[Option<usize>],
    rows: &mut [IntegerBoundRows],
) -> ConeProgram {
    let mut out = program.clone();
    let m = program.m();
    let statement = out.statements.len();
    out.statements.push(StatementInfo {
        label: "branch-and-bound integer bounds".into(),
        kind: StatementKind::VariableBound,
    });
    let mut triplets: Vec<(usize, usize, f64)> = program.a.triplets().collect();
    for (i, &(j, side, value)) in missing.iter().enumerate() {
        let r = m + i;
        let value = if value.is_finite() { value } else { 0.0 };
        let (coef, rhs) = match side {
            Side::Lower => (-1.0, -value),
            Side::Upper => (1.0, value),
        };
        triplets.push((r, j, coef));
        out.b.push(rhs);
        out.rows.push(RowOrigin {
            statement,
            index: i,
            tags: RowTags {
                role: Some(
                    if side == Side::Lower {
                        "x >= lb"
                    } else {
                        "x <= ub"
                    }
                    .into(),
                ),
                ..RowTags::default()
            },
        });
        if let Some(k) = integer_of[j] {
            match side {
                Side::Lower => rows[k].lower_row = r,
                Side::Upper => rows[k].upper_row = r,
            }
        }
        if out.bound_rows.len() == out.n {
            match side {
                Side::Lower => out.bound_rows[j].lower = Some(r),
                Side::Upper => out.bound_rows[j].upper = Some(r),
            }
        }
    }
    out.a = riskcone_dsl::CscMatrix::from_triplets(m + missing.len(), program.n, triplets);
    out.cones.push(Cone::Nonnegative(missing.len()));
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use riskcone_dsl::Model;

    #[test]
    fn compiled_rows_are_used_and_bounds_rounded_inwards() {
        let mut m = Model::new();
        let x = m.add_var("x").unwrap();
        let k = m.add_integer("k", -0.5, 3.7).unwrap();
        let z = m.add_binary("z").unwrap();
        m.minimize(x + k + z);
        let p = m.compile().unwrap();
        let prep = prepare(&p, 1e-6).unwrap().expect("feasible bounds");
        assert!(matches!(prep.program, Cow::Borrowed(_)));
        assert_eq!(prep.lower, vec![0.0, 0.0]);
        assert_eq!(prep.upper, vec![3.0, 1.0]);
        assert_eq!(
            prep.rows[0].lower_row,
            p.bound_rows[k.index()].lower.unwrap()
        );
        assert_eq!(
            prep.rows[1].upper_row,
            p.bound_rows[z.index()].upper.unwrap()
        );
        assert_eq!(prep.integer_of[x.index()], None);
        assert_eq!(prep.integer_of[z.index()], Some(1));
    }

    #[test]
    fn missing_rows_are_appended_from_the_variable_bounds() {
        let mut m = Model::new();
        let k = m.add_integer("k", 1.0, 4.0).unwrap();
        m.minimize(k * 1.0);
        let mut p = m.compile().unwrap();
        p.bound_rows[k.index()].upper = None;
        let prep = prepare(&p, 1e-6).unwrap().expect("feasible bounds");
        let q = prep.program.as_ref();
        assert_eq!(q.m(), p.m() + 1);
        assert!(q.check().is_ok());
        let r = prep.rows[0].upper_row;
        assert_eq!(r, p.m());
        assert_eq!(q.b[r], 4.0);
        // The appended row is x + s = 4: at x = 5 it is violated by 1.
        assert_eq!(q.max_violation(&[5.0]), 1.0);
    }

    #[test]
    fn empty_integer_range_is_infeasible_and_huge_bounds_an_error() {
        let mut m = Model::new();
        let k = m.add_integer("k", 0.2, 0.8).unwrap();
        m.minimize(k * 1.0);
        let p = m.compile().unwrap();
        assert!(matches!(prepare(&p, 1e-6), Ok(None)));

        let mut m = Model::new();
        let k = m.add_integer("k", 0.0, 1e16).unwrap();
        m.minimize(k * 1.0);
        let err = prepare(&m.compile().unwrap(), 1e-6).unwrap_err();
        assert!(err.to_string().contains("2^53"), "{err}");
    }

    #[test]
    fn unbounded_integers_get_rows_and_propagated_bounds() {
        // x free integer, y continuous, 2x + y <= 7, y >= 1.5: x <= 2 by propagation; the
        // lower side stays infinite, with an appended placeholder row.
        let mut m = Model::new();
        let x = m.add_var("x").unwrap();
        let y = m.add_var("y").unwrap();
        m.add((2.0 * x + y).leq(7.0)).unwrap();
        m.add((1.0 * y).geq(1.5)).unwrap();
        m.minimize(x + y);
        let mut p = m.compile().unwrap();
        p.integers = vec![x.index()];
        p.variables[x.index()].kind = riskcone_dsl::VarKind::Integer;
        let prep = prepare(&p, 1e-6).unwrap().expect("feasible");
        assert_eq!(prep.lower, vec![f64::NEG_INFINITY]);
        assert_eq!(prep.upper, vec![2.0]);
        assert_eq!(prep.program.m(), p.m() + 2);
        assert!(prep.bound_row[prep.rows[0].lower_row] && prep.bound_row[prep.rows[0].upper_row]);
        assert!(prep.col_lower[y.index()] >= 1.5 - 1e-6);
    }
}

//! Setup shared by every node: the integer columns, the rows of `A` that hold their bounds, and
//! the root bounds rounded to integers.
//!
//! Programs compiled by riskcone carry a bound row for each finite bound
//! ([`ConeProgram::bound_rows`]). A row is used only if it has exactly the expected form (one
//! entry, `-1` for a lower bound and `+1` for an upper bound, in a nonnegative cone); otherwise,
//! or when the row is missing (a program from elsewhere), a new row is appended from the
//! variable's bound. This is done once per solve, never per node.

use super::relaxation::IntegerBoundRows;
use crate::error::SolverError;
use riskcone_dsl::{Cone, ConeProgram, RowOrigin, RowTags, StatementInfo, StatementKind};
use std::borrow::Cow;

/// The program with a usable bound row for every integer, and the integers' root bounds.
#[derive(Clone, Debug)]
pub(crate) struct Prepared<'a> {
    /// The program (borrowed unless rows had to be appended).
    pub program: Cow<'a, ConeProgram>,
    /// Bound rows of integer `k` (`k` indexes `program.integers`).
    pub rows: Vec<IntegerBoundRows>,
    /// Root lower bound of integer `k` (integral).
    pub lower: Vec<f64>,
    /// Root upper bound of integer `k` (integral).
    pub upper: Vec<f64>,
    /// For each column, its integer index `k`, if it is an integer.
    pub integer_of: Vec<Option<usize>>,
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

/// Find or make the bound rows of every integer and the root bounds; `None` when some
/// integer has no integral value within its bounds (the program is infeasible).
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
    // Rows to append: (column, side, bound value).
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
        if !(lo.is_finite() && hi.is_finite()) {
            return Err(SolverError::InvalidProgram(format!(
                "integer variable '{}' needs a finite lower and upper bound for branch and bound",
                info.name
            )));
        }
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
    Ok(Some(Prepared {
        program,
        rows,
        lower,
        upper,
        integer_of,
    }))
}

/// A copy of `program` with one nonnegative row per missing bound, appended at the end.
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
    fn empty_integer_range_is_infeasible_and_unbounded_integer_an_error() {
        let mut m = Model::new();
        let k = m.add_integer("k", 0.2, 0.8).unwrap();
        m.minimize(k * 1.0);
        let p = m.compile().unwrap();
        assert!(matches!(prepare(&p, 1e-6), Ok(None)));

        let mut m = Model::new();
        let x = m.add_var("x").unwrap();
        m.minimize(x * 1.0);
        let mut p = m.compile().unwrap();
        p.integers = vec![x.index()];
        assert!(matches!(
            prepare(&p, 1e-6),
            Err(SolverError::InvalidProgram(_))
        ));
    }
}

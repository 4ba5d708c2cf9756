//! Column scaling of a program before it goes to Clarabel.
//!
//! Clarabel stops on absolute tolerances of its residuals (after its own equilibration, whose
//! factors it bounds to `[1e-4, 1e4]`). A continuous column whose entries are all tiny, say
//! `1e-12 x` (a variable in the wrong units), leaves the dual residual of that column tiny
//! whatever the multipliers are, so Clarabel can report `Solved` at a point far from the
//! optimum, or at a point of an unbounded program (issue #13: `pajtest_maximize` with a column
//! scaled by 1e-12 came back optimal at `-4e-8` instead of `-9`).
//!
//! The substitution `x_j = s_j y_j` changes nothing but the units: `A` becomes `A S`, `q`
//! becomes `S q`, `P` becomes `S P S`, while the rows `s = b - A x` and so the cones, `b` and
//! the dual point `z` stay as they are (the cones constrain rows, not columns). A point or ray
//! `y` of the scaled program maps back to `x = S y`, which is then checked on the program as
//! the user gave it like every other point.
//!
//! Which columns are in extreme units is read from the rows: a *group* is one linear row, one
//! whole nonlinear cone block (its rows share their units), or the objective (`|q_j|`, and
//! `sqrt |P_ij|`: a quadratic term scales with `s_j^2`). A continuous column is scaled when,
//! in every group it shares with another column, its largest entry is below
//! `1 / COLUMN_RANGE` times the largest entry of the group's other columns (or above
//! `COLUMN_RANGE` times it), and there is at least one such group. Its factor is the power of
//! two nearest to `1 / sqrt(lo hi)`, `lo` and `hi` the smallest and largest of those ratios,
//! so that the column ends up level with its neighbours, and scaling and mapping back are
//! exact. Rows with one column (bounds) say nothing about units and are not read; a row in
//! extreme units (all its entries scaled alike) leaves every ratio as it was, and is left to
//! Clarabel's own equilibration, as is a single extreme coefficient in a column that is
//! ordinary elsewhere. Integer columns keep their units, since their integrality and bound
//! rows are stated in them. No column of the CBLIB instances or of the planning programs is
//! scaled, so those are solved exactly as before.

use crate::certificate::{repair_ray, VariableBox};
use crate::solver::SolveOptions;
use riskcone_dsl::{Cone, ConeProgram};

/// A column is scaled when its entries are below `1 / COLUMN_RANGE` times, or above
/// `COLUMN_RANGE` times, those of the other columns in every group it shares with them.
/// Within that range Clarabel's own equilibration (factors up to `1e4`) levels the columns;
/// the CBLIB instances' largest ratio is 300 (the `clay` instances).
pub const COLUMN_RANGE: f64 = 1e3;

/// Scale factors are powers of two within `2^-MAX_EXPONENT ..= 2^MAX_EXPONENT`, so that a
/// point of moderate size maps back without overflow.
const MAX_EXPONENT: i32 = 120;

/// The power of two nearest to `1 / m`, within the exponent limit.
fn factor(m: f64) -> f64 {
    let exponent = (-m.log2())
        .round()
        .clamp(-f64::from(MAX_EXPONENT), f64::from(MAX_EXPONENT));
    // The exponent is an integer within +-120 here, so the cast is exact.
    2f64.powi(exponent as i32)
}

/// The largest magnitude of each column in each group: `(group, column, magnitude)`, one
/// entry per pair, zeros left out; and the number of groups.
fn group_entries(program: &ConeProgram) -> (Vec<(usize, usize, f64)>, usize) {
    let m = program.m();
    let mut group = vec![0usize; m];
    let mut groups = 0;
    let mut start = 0;
    for cone in &program.cones {
        let rows = start..(start + cone.dim()).min(m);
        start += cone.dim();
        match cone {
            Cone::Zero(_) | Cone::Nonnegative(_) => {
                for r in rows {
                    group[r] = groups;
                    groups += 1;
                }
            }
            _ => {
                group[rows].iter_mut().for_each(|g| *g = groups);
                groups += 1;
            }
        }
    }
    let objective = groups;
    let a = &program.a;
    let mut entries = Vec::with_capacity(a.nnz() + program.n);
    for j in 0..a.n {
        // Rows are sorted within a column and a block's rows are contiguous, so a column's
        // entries in one group are consecutive.
        let mut last: Option<(usize, f64)> = None;
        for idx in a.colptr[j]..a.colptr[j + 1] {
            let Some(&g) = group.get(a.rowval[idx]) else {
                continue;
            };
            let v = a.nzval[idx].abs();
            last = match last {
                Some((lg, lv)) if lg == g => Some((g, lv.max(v))),
                Some((lg, lv)) => {
                    entries.push((lg, j, lv));
                    Some((g, v))
                }
                None => Some((g, v)),
            };
        }
        if let Some((g, v)) = last {
            entries.push((g, j, v));
        }
    }
    let mut objective_size: Vec<f64> = program.q.iter().map(|v| v.abs()).collect();
    objective_size.resize(program.n, 0.0);
    for (r, c, v) in program.p.triplets() {
        for k in [r, c] {
            if let Some(o) = objective_size.get_mut(k) {
                *o = o.max(v.abs().sqrt());
            }
        }
    }
    for (j, &v) in objective_size.iter().enumerate() {
        entries.push((objective, j, v));
    }
    entries.retain(|e| e.2 > 0.0 && e.2.is_finite());
    (entries, groups + 1)
}

/// Per-column factors `s_j` for `program` (1 for integer columns and columns level with their
/// neighbours), or `None` when every factor is 1.
pub(crate) fn column_scales(program: &ConeProgram, integer: &[bool]) -> Option<Vec<f64>> {
    let (entries, groups) = group_entries(program);
    // The two largest entries of each group, the first with its column.
    let mut first = vec![(0.0f64, usize::MAX); groups];
    let mut second = vec![0.0f64; groups];
    for &(g, j, v) in &entries {
        if v > first[g].0 {
            second[g] = first[g].0;
            first[g] = (v, j);
        } else if v > second[g] {
            second[g] = v;
        }
    }
    // Per column: the smallest and largest ratio to the group's other columns.
    let mut ratio = vec![(f64::INFINITY, 0.0f64); program.n];
    for &(g, j, v) in &entries {
        let others = if first[g].1 == j {
            second[g]
        } else {
            first[g].0
        };
        if others > 0.0 {
            let r = v / others;
            ratio[j] = (ratio[j].0.min(r), ratio[j].1.max(r));
        }
    }
    let mut scales = vec![1.0; program.n];
    let mut any = false;
    for (j, s) in scales.iter_mut().enumerate() {
        if integer.get(j).copied().unwrap_or(false) {
            continue;
        }
        let (lo, hi) = ratio[j];
        let extreme = hi < 1.0 / COLUMN_RANGE || lo > COLUMN_RANGE;
        if extreme && lo > 0.0 && hi.is_finite() {
            *s = factor((lo * hi).sqrt());
            any |= *s != 1.0;
        }
    }
    any.then_some(scales)
}

/// `program` in the units `x = S y`: `A S`, `S q`, `S P S` (same sparsity; `b`, cones and
/// everything else unchanged).
pub(crate) fn scaled_program(program: &ConeProgram, scales: &[f64]) -> ConeProgram {
    let mut out = program.clone();
    let a = &mut out.a;
    for (j, &s) in scales.iter().enumerate().take(a.n) {
        for v in &mut a.nzval[a.colptr[j]..a.colptr[j + 1]] {
            *v *= s;
        }
    }
    let p = &mut out.p;
    for j in 0..p.n.min(scales.len()) {
        for idx in p.colptr[j]..p.colptr[j + 1] {
            p.nzval[idx] *= scales[p.rowval[idx]] * scales[j];
        }
    }
    for (q, &s) in out.q.iter_mut().zip(scales) {
        *q *= s;
    }
    out
}

/// Map a point or ray of the scaled program back: `x_j = s_j y_j`, in place.
pub(crate) fn unscale(x: &mut [f64], scales: &[f64]) {
    for (v, &s) in x.iter_mut().zip(scales) {
        *v *= s;
    }
}

/// A point, ray or bound of the user's program in the scaled units: `y_j = x_j / s_j` (the
/// inverse of [`unscale`], exact for powers of two).
fn in_units(x: &[f64], scales: &[f64]) -> Vec<f64> {
    x.iter().zip(scales).map(|(v, s)| v / s).collect()
}

/// [`repair_ray`] in the units `x = S y`: the solver's direction `d` (in the user's units),
/// `program` and `bounds` are taken to the scaled units, the ray is checked (and repaired)
/// there by the same checks, and mapped back exactly (the factors are powers of two, integer
/// columns have factor 1 and so keep their integral entries).
///
/// The checks are those of a ray of the user's program: every term `A_ij d_j`, `P_ij d_j` and
/// `q_j d_j` is the same in both units, and the row and objective tests are relative to those
/// terms; what differs is only the normalisation to a largest entry of 1, which in the user's
/// units lets a column in tiny units (`1e-9 x`, so `x` of order `1e9`) swamp the integer
/// entries, so that they cannot be made integral.
pub(crate) fn repair_ray_in_units(
    program: &ConeProgram,
    d: &[f64],
    integers: &[usize],
    bounds: &VariableBox<'_>,
    options: &SolveOptions,
    scales: &[f64],
) -> Option<Vec<f64>> {
    let n = program.n;
    if d.len() != n || scales.len() != n || bounds.lower.len() != n || bounds.upper.len() != n {
        return None;
    }
    let scaled = scaled_program(program, scales);
    let y = in_units(d, scales);
    let lower = in_units(bounds.lower, scales);
    let upper = in_units(bounds.upper, scales);
    let boxed = VariableBox {
        lower: &lower,
        upper: &upper,
    };
    let mut ray = repair_ray(&scaled, &y, integers, &boxed, options)?;
    unscale(&mut ray, scales);
    ray.iter().all(|v| v.is_finite()).then_some(ray)
}

#[cfg(test)]
mod tests {
    use super::*;
    use riskcone_dsl::{CscMatrix, Model};

    /// Columns 0 (continuous, `1e-12` beside ordinary entries), 1 (continuous, ordinary), 2
    /// (integer), 3 (continuous, `2e6` beside 300); rows
    /// `3 x2 + 1e-12 x0`, `-5e-13 x0` (alone: a bound), `2e6 x3 + x1 + 300 x2`, `x1 + x2`;
    /// objective `-1e-12 x0 + x1 + x2 + 1e-24 x0^2`.
    fn program() -> ConeProgram {
        let mut m = Model::new();
        for name in ["a", "b", "c", "d"] {
            m.add_var(name).unwrap();
        }
        let mut p = m.compile().unwrap();
        p.a = CscMatrix::from_triplets(
            4,
            4,
            vec![
                (0, 2, 3.0),
                (0, 0, 1e-12),
                (1, 0, -5e-13),
                (2, 3, 2e6),
                (2, 1, 1.0),
                (2, 2, 300.0),
                (3, 1, 1.0),
                (3, 2, 1.0),
            ],
        );
        p.b = vec![1.0, 2.0, 3.0, 4.0];
        p.cones = vec![Cone::Nonnegative(4)];
        p.q = vec![-1e-12, 1.0, 1.0, 0.0];
        p.p = CscMatrix::from_triplets(4, 4, vec![(0, 0, 1e-24)]);
        p.integers = vec![2];
        p
    }

    const INTEGER: [bool; 4] = [false, false, true, false];

    #[test]
    fn continuous_columns_in_extreme_units_get_a_power_of_two() {
        let p = program();
        let s = column_scales(&p, &INTEGER).expect("two columns in extreme units");
        // Column 0: ratios 1e-12 / 3 (row 0) and 1e-12 / 1 (objective; sqrt 1e-24 = 1e-12),
        // sqrt(3.33e-13 * 1e-12) = 5.77e-13, log2 = -40.66 rounds to -41. Column 3: 2e6 / 300
        // = 6667 (row 2), log2 = 12.70 rounds to 13. Column 1 is ordinary in row 3 and the
        // objective although tiny beside 2e6 in row 2.
        assert_eq!(s, vec![2199023255552.0, 1.0, 1.0, 1.0 / 8192.0]);
        let q = scaled_program(&p, &s);
        // Entries in CSC order: column 0 rows 0, 1; column 1 rows 2, 3; column 2 rows 0, 2,
        // 3; column 3 row 2. 1e-12 * 2^41 = 2.199..., 2e6 / 2^13 = 244.14...
        assert!((q.a.nzval[0] - 2.199023255552).abs() < 1e-12);
        assert!((q.a.nzval[1] + 1.099511627776).abs() < 1e-12);
        assert_eq!(&q.a.nzval[2..7], &p.a.nzval[2..7]);
        assert!((q.a.nzval[7] - 244.140625).abs() < 1e-12);
        assert!((q.q[0] + 2.199023255552).abs() < 1e-12);
        assert!((q.p.nzval[0] - 2.199023255552f64.powi(2)).abs() < 1e-12);
        assert_eq!(q.b, p.b);
        assert_eq!(q.cones, p.cones);
        // A point maps back exactly, and the rows and the objective agree: A x = (A S) y.
        let y = [3.0, -1.0, 2.0, 0.5];
        let mut x = y;
        unscale(&mut x, &s);
        assert_eq!(x[0], 3.0 * 2199023255552.0);
        let (ax, ay) = (p.a.mul_vec(&x), q.a.mul_vec(&y));
        for r in 0..4 {
            assert!((ax[r] - ay[r]).abs() < 1e-9 * ax[r].abs().max(1.0));
        }
        assert!((p.objective_value(&x) - q.objective_value(&y)).abs() < 1e-9);
    }

    #[test]
    fn level_columns_rows_in_extreme_units_and_bounds_are_not_scaled() {
        let mut p = program();
        // Column 0 at 4e-3 / 3 and 2e-3 / 1 of its neighbours, column 3 at 1000 / 300: within
        // range.
        p.a.nzval = vec![4e-3, -5e-13, 1.0, 1.0, 3.0, 300.0, 1.0, 1000.0];
        p.q[0] = -2e-3;
        p.p = CscMatrix::from_triplets(4, 4, vec![]);
        assert_eq!(column_scales(&p, &INTEGER), None);
        // Row 0 in extreme units (`3e12 x2 + 4e9 x0`, every entry times 1e12): ratios unchanged.
        p.a.nzval[0] *= 1e12;
        p.a.nzval[4] *= 1e12;
        assert_eq!(column_scales(&p, &INTEGER), None);
        // A column that only has a bound row (and no objective term) is not read at all.
        p.a.nzval[0] = 0.0;
        p.q[0] = 0.0;
        assert_eq!(column_scales(&p, &INTEGER), None);
        // Integer columns keep their units however small their entries.
        let mut q = program();
        q.a.nzval[4] = 1e-12;
        q.a.nzval[5] = 1e-12;
        q.a.nzval[6] = 1e-12;
        q.q[2] = 1e-12;
        let s = column_scales(&q, &INTEGER).unwrap();
        assert_eq!(s[2], 1.0);
    }
}

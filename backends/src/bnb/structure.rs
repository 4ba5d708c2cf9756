//! One-hot groups found in a plain program: a program read from a plain CBF file (or built by
//! hand) carries no [`OneHotGroup`] records, but its rows may still say "exactly one of these
//! binaries is 1" (set partitioning) and "this binary switches these Big-M rows on". Found
//! here, such groups let the search branch on a whole disjunction and repair roundings as it
//! does for riskcone's own programs, so a plain export solves like the program `plan` built.
//!
//! A group is a row `c * sum_{j in S} x_j = c` (a zero-cone row; or the two nonnegative rows
//! `sum <= 1` and `sum >= 1`) over at least two binaries each of which switches rows on (a
//! disjunction; other partitions, such as assignments, are left to variable branching), each
//! binary in one group at most (the first row found wins). A binary's switched rows are the
//! nonnegative rows and
//! second-order cone heads in which its coefficient in `A` is positive: with
//! `s = b - A x >= 0`, such a row is tightest at `x_j = 1` and relaxed as `x_j` falls, which is
//! the Big-M form `a'x + M x_j <= b + M` of riskcone's own rows (and of Theorem 1's cone heads,
//! `M (1 - x_j)` added to the head). The switched rows only order the search and propose
//! repaired roundings, which are checked like every other point; the partition itself is
//! verified again by [`Branching::new`](super::branching::Branching::new) before the search
//! branches on it.

use super::branching::{row_cones, RowCone};
use riskcone_dsl::{ConeProgram, OneHotGroup};
use std::collections::HashMap;

/// Relative tolerance on `b / c = 1` of a one-hot row (the rows are written, not computed).
const ONE_HOT_TOL: f64 = 1e-12;

/// How a row bounds the sum of its binaries.
#[derive(Clone, Copy, PartialEq, Eq)]
enum SumSide {
    Equal,
    AtMost,
    AtLeast,
}

/// The one-hot groups of `program`'s rows, in row order. `binary[j]` says column `j` is an
/// integer whose root bounds are `[0, 1]`; `bound_row[r]` marks the rows that hold integer
/// bounds (never a group or switched row).
pub(crate) fn detect_groups(
    program: &ConeProgram,
    binary: &[bool],
    bound_row: &[bool],
) -> Vec<OneHotGroup> {
    let rows = program.a.rows();
    let cones = row_cones(program);
    // Supports (sorted columns) of the rows that bound a sum of binaries by 1.
    let mut sides: HashMap<Vec<usize>, (bool, bool, bool)> = HashMap::new();
    let mut order: Vec<Vec<usize>> = Vec::new();
    let mut one_hot_row = vec![false; rows.len()];
    for (r, entries) in rows.iter().enumerate() {
        let Some(side) = sum_side(entries, program.b[r], cones[r], binary) else {
            continue;
        };
        one_hot_row[r] = true;
        let mut support: Vec<usize> = entries.iter().map(|&(j, _)| j).collect();
        support.sort_unstable();
        let entry = sides.entry(support.clone()).or_insert_with(|| {
            order.push(support);
            (false, false, false)
        });
        match side {
            SumSide::Equal => entry.0 = true,
            SumSide::AtMost => entry.1 = true,
            SumSide::AtLeast => entry.2 = true,
        }
    }
    let mut taken = vec![false; program.n];
    let mut groups = Vec::new();
    for support in order {
        let (equal, at_most, at_least) = sides[&support];
        if !(equal || (at_most && at_least)) || support.iter().any(|&j| taken[j]) {
            continue;
        }
        // Only a disjunction is a group: every binary switches rows on. Branching on other
        // set-partitioning rows (assignments) as on a group made CBLIB's sssd-strong-20-4
        // time out (1.6 s before), while the Big-M disjunctions of clay0204m took half the time.
        let Some(switched) = switched_rows(program, &cones, &one_hot_row, bound_row, &support)
        else {
            continue;
        };
        for &j in &support {
            taken[j] = true;
        }
        groups.push(OneHotGroup {
            vars: support,
            rows: switched,
            ..OneHotGroup::default()
        });
    }
    groups
}

/// The side of a row `s = b - c * sum x_j` (equal coefficients `c`, every column binary, `b = c`)
/// over at least two binaries: `= 1` in a zero cone, else `<= 1` (`c > 0`) or `>= 1` (`c < 0`).
fn sum_side(entries: &[(usize, f64)], b: f64, cone: RowCone, binary: &[bool]) -> Option<SumSide> {
    let &(_, c) = entries.first()?;
    let uniform = entries.len() >= 2
        && c != 0.0
        && entries.iter().all(|&(j, v)| v == c && binary[j])
        && (b / c - 1.0).abs() <= ONE_HOT_TOL;
    if !uniform {
        return None;
    }
    match cone {
        RowCone::Zero => Some(SumSide::Equal),
        RowCone::Nonnegative if c > 0.0 => Some(SumSide::AtMost),
        RowCone::Nonnegative => Some(SumSide::AtLeast),
        _ => None,
    }
}

/// For each binary of a group, the rows it switches on (see the module docs); `None` when one
/// binary switches none (the row is then not a disjunction).
fn switched_rows(
    program: &ConeProgram,
    cones: &[RowCone],
    one_hot_row: &[bool],
    bound_row: &[bool],
    vars: &[usize],
) -> Option<Vec<Vec<usize>>> {
    let a = &program.a;
    let per_var: Vec<Vec<usize>> = vars
        .iter()
        .map(|&j| {
            (a.colptr[j]..a.colptr[j + 1])
                .filter(|&idx| a.nzval[idx] > 0.0)
                .map(|idx| a.rowval[idx])
                .filter(|&r| {
                    !one_hot_row[r]
                        && !bound_row.get(r).copied().unwrap_or(false)
                        && matches!(cones[r], RowCone::Nonnegative | RowCone::SocHead(_))
                })
                .collect()
        })
        .collect();
    (!per_var.iter().any(Vec::is_empty)).then_some(per_var)
}

#[cfg(test)]
mod tests {
    use super::*;
    use riskcone_dsl::{Model, Var};

    /// The columns of `program`'s binaries and its rows, for the detector's inputs.
    fn inputs(program: &ConeProgram) -> (Vec<bool>, Vec<bool>) {
        let mut binary = vec![false; program.n];
        for &j in &program.integers {
            let v = &program.variables[j];
            binary[j] = v.lower == 0.0 && v.upper == 1.0;
        }
        let mut bound_row = vec![false; program.m()];
        for b in &program.bound_rows {
            for r in [b.lower, b.upper].into_iter().flatten() {
                bound_row[r] = true;
            }
        }
        (binary, bound_row)
    }

    fn col(v: Var) -> usize {
        v.index()
    }

    #[test]
    fn a_set_partitioning_row_with_big_m_rows_is_a_group_with_its_switched_rows() {
        let mut m = Model::new();
        let x = m.add_var("x").unwrap();
        let y = m.add_var("y").unwrap();
        let z: Vec<Var> = (0..3)
            .map(|f| m.add_binary(&format!("z{f}")).unwrap())
            .collect();
        m.add((z[0] + z[1] + z[2]).eq_to(1.0)).unwrap();
        // Big-M rows, on at z_f = 1: x + 10 z_f <= 10 + f (face f: x <= f).
        for (f, &zf) in z.iter().enumerate() {
            m.add((x + 10.0 * zf).leq(10.0 + f as f64)).unwrap();
        }
        // On at z0 = 0 (coefficient of z0 negative): not a switched row of z0.
        m.add((y - 5.0 * z[0]).leq(0.0)).unwrap();
        m.minimize(-1.0 * x + y);
        let p = m.compile().unwrap();
        assert!(p.groups.is_empty());
        let (binary, bound_row) = inputs(&p);
        let groups = detect_groups(&p, &binary, &bound_row);
        assert_eq!(groups.len(), 1);
        assert_eq!(
            groups[0].vars,
            z.iter().map(|&v| col(v)).collect::<Vec<_>>()
        );
        let rows = p.a.rows();
        for (f, switched) in groups[0].rows.iter().enumerate() {
            assert_eq!(switched.len(), 1, "face {f}: {switched:?}");
            let r = switched[0];
            let mut entries = rows[r].clone();
            entries.sort_by_key(|e| e.0);
            assert_eq!(entries, vec![(col(x), 1.0), (col(z[f]), 10.0)]);
            assert_eq!(p.b[r], 10.0 + f as f64);
        }
    }

    #[test]
    fn a_pair_of_inequalities_is_a_group_and_a_covering_row_alone_is_not() {
        let mut m = Model::new();
        let z: Vec<Var> = (0..3)
            .map(|f| m.add_binary(&format!("z{f}")).unwrap())
            .collect();
        let x = m.add_var("x").unwrap();
        // At most one and at least one of z0, z1: exactly one.
        m.add((2.0 * z[0] + 2.0 * z[1]).leq(2.0)).unwrap();
        m.add((z[0] + z[1]).geq(1.0)).unwrap();
        // At least one of z1, z2 only (covering): not a partition.
        m.add((z[1] + z[2]).geq(1.0)).unwrap();
        // Every binary switches a Big-M row on.
        for &zf in &z {
            m.add((x + 4.0 * zf).leq(5.0)).unwrap();
        }
        m.minimize(z[0] + z[1] + z[2] - 1.0 * x);
        let p = m.compile().unwrap();
        let (binary, bound_row) = inputs(&p);
        let groups = detect_groups(&p, &binary, &bound_row);
        assert_eq!(groups.len(), 1);
        assert_eq!(groups[0].vars, vec![col(z[0]), col(z[1])]);
        assert!(groups[0].rows.iter().all(|r| r.len() == 1));
    }

    #[test]
    fn a_partition_whose_binaries_switch_no_rows_is_not_a_group() {
        // An assignment: exactly one of z0, z1, z2, each only in the objective.
        let mut m = Model::new();
        let z: Vec<Var> = (0..3)
            .map(|f| m.add_binary(&format!("z{f}")).unwrap())
            .collect();
        m.add((z[0] + z[1] + z[2]).eq_to(1.0)).unwrap();
        m.minimize(z[0] + 2.0 * z[1] + 3.0 * z[2]);
        let p = m.compile().unwrap();
        let (binary, bound_row) = inputs(&p);
        assert!(detect_groups(&p, &binary, &bound_row).is_empty());
    }

    #[test]
    fn rows_over_continuous_columns_or_overlapping_binaries_are_not_groups() {
        let mut m = Model::new();
        let x = m.add_var("x").unwrap();
        let z: Vec<Var> = (0..3)
            .map(|f| m.add_binary(&format!("z{f}")).unwrap())
            .collect();
        // x is not binary.
        m.add((x + z[0]).eq_to(1.0)).unwrap();
        // z0 + z1 = 1 and z1 + z2 = 1 overlap in z1: only the first is a group.
        m.add((z[0] + z[1]).eq_to(1.0)).unwrap();
        m.add((z[1] + z[2]).eq_to(1.0)).unwrap();
        // Not a one-hot row.
        m.add((z[0] + z[2]).eq_to(2.0)).unwrap();
        // Every binary switches a Big-M row on.
        let y = m.add_var("y").unwrap();
        for &zf in &z {
            m.add((y + 4.0 * zf).leq(5.0)).unwrap();
        }
        m.minimize(x + z[0] - 1.0 * y);
        let p = m.compile().unwrap();
        let (binary, bound_row) = inputs(&p);
        let groups = detect_groups(&p, &binary, &bound_row);
        assert_eq!(groups.len(), 1);
        assert_eq!(groups[0].vars, vec![col(z[0]), col(z[1])]);
    }
}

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
//! Only continuous columns whose magnitude (the largest `|A_ij|`, or `sqrt |P_ij|`) lies
//! outside `[1 / COLUMN_RANGE, COLUMN_RANGE]` are scaled, to a magnitude within a factor
//! `sqrt 2` of 1, by a power of two (so that scaling and mapping back are exact); integer
//! columns keep their units, since their integrality and bound rows are stated in them. No
//! column of the CBLIB instances or of the planning programs lies outside the range, so
//! those are solved exactly as before.

use crate::certificate::{repair_ray, VariableBox};
use crate::solver::SolveOptions;
use riskcone_dsl::ConeProgram;

/// Columns whose magnitude lies within `[1 / COLUMN_RANGE, COLUMN_RANGE]` are left alone.
/// Within that range Clarabel's own equilibration (factors up to `1e4`) reaches a magnitude
/// near 1; the CBLIB instances' largest column magnitude is 300 (the `clay` instances).
pub const COLUMN_RANGE: f64 = 1e3;

/// Scale factors are powers of two within `2^-MAX_EXPONENT ..= 2^MAX_EXPONENT`, so that a
/// point of moderate size maps back without overflow.
const MAX_EXPONENT: i32 = 120;

/// The magnitude of column `j`: its largest `|A_ij|`, or `sqrt |P_ij|` when larger (a
/// quadratic term scales with `s_j^2`). 0 for an empty column.
fn magnitude(program: &ConeProgram, j: usize) -> f64 {
    let a = &program.a;
    let mut m = a.nzval[a.colptr[j]..a.colptr[j + 1]]
        .iter()
        .fold(0.0f64, |m, v| m.max(v.abs()));
    let p = &program.p;
    if j < p.n {
        for idx in p.colptr[j]..p.colptr[j + 1] {
            m = m.max(p.nzval[idx].abs().sqrt());
        }
    }
    m
}

/// The power of two nearest to `1 / m`, within the exponent limit.
fn factor(m: f64) -> f64 {
    let exponent = (-m.log2())
        .round()
        .clamp(-f64::from(MAX_EXPONENT), f64::from(MAX_EXPONENT));
    // The exponent is an integer within +-120 here, so the cast is exact.
    2f64.powi(exponent as i32)
}

/// Per-column factors `s_j` for `program` (1 for integer columns and columns within range),
/// or `None` when every factor is 1.
pub(crate) fn column_scales(program: &ConeProgram, integer: &[bool]) -> Option<Vec<f64>> {
    let mut scales = vec![1.0; program.n];
    let mut any = false;
    for (j, s) in scales.iter_mut().enumerate() {
        if integer.get(j).copied().unwrap_or(false) {
            continue;
        }
        let m = magnitude(program, j);
        if m.is_finite() && m > 0.0 && !(1.0 / COLUMN_RANGE..=COLUMN_RANGE).contains(&m) {
            *s = factor(m);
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
    let y: Vec<f64> = d.iter().zip(scales).map(|(v, s)| v / s).collect();
    let lower: Vec<f64> = bounds
        .lower
        .iter()
        .zip(scales)
        .map(|(v, s)| v / s)
        .collect();
    let upper: Vec<f64> = bounds
        .upper
        .iter()
        .zip(scales)
        .map(|(v, s)| v / s)
        .collect();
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
    use riskcone_dsl::{Cone, CscMatrix, Model};

    /// Columns: 0 with entries 1e-12 (scaled), 1 with 300 (in range), 2 an integer with 1e-9
    /// (kept), 3 with 2e6 (scaled down), and a quadratic term on column 0.
    fn program() -> ConeProgram {
        let mut m = Model::new();
        for name in ["a", "b", "c", "d"] {
            m.add_var(name).unwrap();
        }
        let mut p = m.compile().unwrap();
        p.a = CscMatrix::from_triplets(
            2,
            4,
            vec![
                (0, 0, 1e-12),
                (1, 0, -5e-13),
                (0, 1, 300.0),
                (1, 2, 1e-9),
                (0, 3, 2e6),
            ],
        );
        p.b = vec![1.0, 2.0];
        p.cones = vec![Cone::Nonnegative(2)];
        p.q = vec![-1e-12, 1.0, 1.0, 1.0];
        p.p = CscMatrix::from_triplets(4, 4, vec![(0, 0, 1e-24)]);
        p.integers = vec![2];
        p
    }

    #[test]
    fn only_continuous_columns_out_of_range_get_a_power_of_two() {
        let p = program();
        let integer = [false, false, true, false];
        let s = column_scales(&p, &integer).expect("two columns out of range");
        // log2(1e-12) = -39.86 rounds to -40; log2(2e6) = 20.93 rounds to 21.
        assert_eq!(s, vec![1099511627776.0, 1.0, 1.0, 1.0 / 2097152.0]);
        let q = scaled_program(&p, &s);
        // 1e-12 * 2^40 = 1.0995..., 2e6 / 2^21 = 0.9537...: within sqrt 2 of 1.
        assert!((q.a.nzval[0] - 1.099511627776).abs() < 1e-12);
        assert!((q.a.nzval[3] - 1e-9).abs() < 1e-24);
        assert!((q.a.nzval[4] - 0.95367431640625).abs() < 1e-15);
        assert!((q.q[0] + 1.099511627776).abs() < 1e-12);
        assert!((q.p.nzval[0] - 1.099511627776f64.powi(2)).abs() < 1e-12);
        assert_eq!(q.b, p.b);
        assert_eq!(q.cones, p.cones);
        // A point maps back exactly, and the rows' slacks agree: A x = (A S) y.
        let y = [3.0, -1.0, 2.0, 0.5];
        let mut x = y;
        unscale(&mut x, &s);
        assert_eq!(x[0], 3.0 * 1099511627776.0);
        for r in 0..2 {
            assert!((p.a.mul_vec(&x)[r] - q.a.mul_vec(&y)[r]).abs() < 1e-9);
        }
        assert!((p.objective_value(&x) - q.objective_value(&y)).abs() < 1e-9);
    }

    #[test]
    fn a_program_within_range_is_not_scaled() {
        let mut p = program();
        p.a.nzval = vec![1.0, -0.5, 300.0, 1e-9, 2.0];
        p.p = CscMatrix::from_triplets(4, 4, vec![]);
        assert_eq!(column_scales(&p, &[false, false, true, false]), None);
        // A quadratic term counts by its square root: 1e-24 alone is out of range.
        p.a.nzval[0] = 0.0;
        p.a.nzval[1] = 0.0;
        p.p = CscMatrix::from_triplets(4, 4, vec![(0, 0, 1e-24)]);
        let s = column_scales(&p, &[false, false, true, false]).unwrap();
        assert_eq!(s[0], 1099511627776.0);
    }
}

//! Root presolve of the branch-and-bound working program: coefficient tightening of the
//! Big-M rows (Savelsbergh 1994, "Preprocessing and probing techniques for mixed integer
//! programming problems", section 4; SCIP's `consdataTightenCoefs` does the same).
//!
//! Only the working copy the relaxations are solved on is changed, never the program the
//! candidates are checked on ([`Candidate::checked`](super::evaluate::Candidate::checked)
//! reads the user's program), so no check is weakened: the change can only make relaxations
//! tighter, and it is valid because it keeps every integer-feasible point.
//!
//! # The rule
//! Take a nonnegative row `s = b - a'x >= 0`, i.e. `a'x <= b`, with a binary `z` (root bounds
//! `[0, 1]`) of coefficient `a_z`, and write `r = sum_{j != z} a_j x_j` for the rest. Over the
//! root box (the bounds propagation proved for every integer-feasible point), `r <= M` with
//! `M >= sum_{j != z} max(a_j l_j, a_j u_j)` (padded upwards for round-off, so `M` is an upper
//! bound of the exact maximum).
//!
//! - `a_z > 0`: at `z = 0` the row says `r <= b`, at `z = 1` it says `r <= b - a_z`. When
//!   `M < b < M + a_z`, the `z = 0` side is slack by `d = b - M` (it never binds) while the
//!   row is not redundant. Replace `(a_z, b)` by `(a_z - d, b - d) = (a_z - d, M)`: at `z = 0`
//!   it says `r <= M` (true at every point of the box), at `z = 1` `r <= b - a_z` as before.
//! - `a_z < 0`: at `z = 0` the row says `r <= b`, at `z = 1` `r <= b + |a_z|`. When
//!   `b < M < b + |a_z|`, the `z = 1` side is slack. Replace `a_z` by `b - M` (`b` stays): at
//!   `z = 1` it says `r <= M` (true on the box), at `z = 0` `r <= b` as before.
//!
//! Either way, at `z = 0` and at `z = 1` the new row holds on the box exactly where the old
//! one does, so the points with `z` binary in the box, and with them every integer-feasible
//! point, satisfy the old row if and only if they satisfy the new one: the integer-feasible
//! set and the optimum are unchanged. At a fractional `z` the new row is the convex
//! combination of its two sides, tighter than the old one (which is the combination of a
//! looser `z = 0` or `z = 1` side): the relaxation's bound can only rise. Every bound and
//! certificate branch and bound derives from the tightened relaxation (over a box that holds
//! every integer-feasible point) is therefore a valid bound or certificate for the user's
//! program.
//!
//! In floating point `M` is padded upwards and the new coefficient moved towards the old
//! one by a few units of round-off of the magnitudes involved (`(len + 4) * 2^-52` of them),
//! so the side that must not change is, if anything, looser by that much.
//! Changes are made one binary at a time, each row's maximum activity computed again after
//! every change (each step keeps the integer-feasible set, so their sequence does too).

use riskcone_dsl::{Cone, ConeProgram};

/// A slack smaller than this fraction of `max(1, |a_z|)` is not worth a change (it would
/// barely tighten the relaxation and only perturb the row).
const MIN_GAIN: f64 = 1e-6;

/// Tighten the coefficients of the binaries in the nonnegative rows of `program` (in place;
/// see the module docs). `binary[j]` marks the columns that are integers with root bounds
/// `[0, 1]`; `lower`/`upper` is the root box; rows with `skip[r]` (the integers' bound rows,
/// whose content is the box) are left alone. Returns the number of coefficients changed.
pub(crate) fn tighten_coefficients(
    program: &mut ConeProgram,
    binary: &[bool],
    lower: &[f64],
    upper: &[f64],
    skip: &[bool],
) -> usize {
    let m = program.m();
    let mut nonnegative = vec![false; m];
    let mut start = 0;
    for cone in &program.cones {
        if let Cone::Nonnegative(d) = cone {
            nonnegative[start..start + d].fill(true);
        }
        start += cone.dim();
    }
    // Row-wise: (column, index of the entry in `nzval`) for every stored entry.
    let a = &program.a;
    let mut rows: Vec<Vec<(usize, usize)>> = vec![Vec::new(); m];
    for j in 0..a.n {
        for idx in a.colptr[j]..a.colptr[j + 1] {
            let r = a.rowval[idx];
            if nonnegative[r] && !skip.get(r).copied().unwrap_or(false) {
                rows[r].push((j, idx));
            }
        }
    }
    let mut changed = 0;
    for (r, entries) in rows.iter().enumerate() {
        if entries.len() < 2 || !entries.iter().any(|&(j, _)| binary[j]) {
            continue;
        }
        for &(z, zidx) in entries {
            if !binary[z] {
                continue;
            }
            let az = program.a.nzval[zidx];
            let b = program.b[r];
            if az == 0.0 || !b.is_finite() {
                continue;
            }
            // The rest's maximum activity over the box, and the magnitudes it comes from.
            let mut max_rest = 0.0;
            let mut size = b.abs() + az.abs();
            for &(j, idx) in entries {
                if j == z {
                    continue;
                }
                let aj = program.a.nzval[idx];
                if aj == 0.0 {
                    continue;
                }
                let top = if aj > 0.0 {
                    aj * upper[j]
                } else {
                    aj * lower[j]
                };
                max_rest += top;
                size += top.abs();
            }
            if !max_rest.is_finite() {
                continue;
            }
            // Upwards by more than the round-off of the sum (each product and each addition
            // errs by at most one unit of 2^-53 of the magnitudes) and of the new
            // coefficient's two subtractions: an upper bound of the maximum. A larger margin
            // would loosen the side that must stay: on a tangent cone a row loosened by
            // 1e-8 lets the optimum move by 1e-4 (found by the enumeration test).
            let pad = (entries.len() as f64 + 4.0) * f64::EPSILON * size;
            let big_m = max_rest + pad;
            let gain = MIN_GAIN * az.abs().max(1.0);
            if az > 0.0 {
                // M < b < M + a_z: the z = 0 side is slack by b - M.
                if b - big_m > gain && big_m + az - b > gain {
                    // New (a_z, b) = (a_z - (b - M), M), the coefficient padded upwards so
                    // the z = 1 side `r <= b' - a_z'` stays at least `b - a_z`.
                    program.a.nzval[zidx] = (az - (b - big_m)) - pad;
                    program.b[r] = big_m;
                    changed += 1;
                }
            } else if big_m - b > gain && b - az - big_m > gain {
                // b < M < b + |a_z|: the z = 1 side is slack; its bound becomes M, the
                // coefficient padded downwards so `r <= b - a_z'` stays at least M.
                program.a.nzval[zidx] = (b - big_m) - pad;
                changed += 1;
            }
        }
    }
    changed
}

#[cfg(test)]
mod tests {
    use super::super::prepare::prepare;
    use super::*;
    use crate::{Clarabel, Enumerate, SolveOptions, Solver, Status};
    use riskcone_dsl::{CompileOptions, Model};

    /// Two Big-M rows over a box `x in [0, 10]`, `y in [0, 8]`:
    /// `x <= 100 z` (negative coefficient of `z`) and `y + 20 w <= 24` (positive), with
    /// `x + y <= 15`. Objective `min c'(x, y, z, w)`.
    fn big_m(c: [f64; 4]) -> ConeProgram {
        let mut m = Model::new();
        m.set_compile_options(CompileOptions {
            presolve: false,
            ..Default::default()
        });
        let x = m.add_var("x").unwrap();
        let y = m.add_var("y").unwrap();
        m.add(x.geq(0.0)).unwrap();
        m.add(x.leq(10.0)).unwrap();
        m.add(y.geq(0.0)).unwrap();
        m.add(y.leq(8.0)).unwrap();
        let z = m.add_binary("z").unwrap();
        let w = m.add_binary("w").unwrap();
        m.add((1.0 * x - 100.0 * z).leq(0.0)).unwrap();
        m.add((1.0 * y + 20.0 * w).leq(24.0)).unwrap();
        m.add((1.0 * x + 1.0 * y).leq(15.0)).unwrap();
        m.minimize(c[0] * x + c[1] * y + c[2] * z + c[3] * w);
        m.compile().unwrap()
    }

    fn relaxation_value(p: &ConeProgram) -> f64 {
        let options = SolveOptions {
            relax_integers: true,
            ..SolveOptions::default()
        };
        let sol = Clarabel.solve(p, &options).unwrap();
        assert_eq!(sol.status, Status::Optimal);
        sol.objective.unwrap()
    }

    #[test]
    fn big_m_rows_are_tightened_to_the_box() {
        // By hand: x <= 100 z has rest x <= 10, so its z coefficient becomes -10 (x <= 10 z);
        // y + 20 w <= 24 has rest y <= 8 < 24, slack 16 at w = 0: y + 4 w <= 8.
        let p = big_m([-1.0, -1.0, 5.0, 1.0]);
        let prep = prepare(&p, 1e-6).unwrap().unwrap();
        let q = prep.program.as_ref();
        let rows = q.a.rows();
        let find = |col: usize, want: f64| {
            rows.iter().enumerate().any(|(r, row)| {
                row.len() == 2
                    && row
                        .iter()
                        .any(|&(j, a)| j == col && (a - want).abs() < 1e-6 * want.abs())
                    && r < q.m()
            })
        };
        assert!(find(2, -10.0), "{rows:?}");
        assert!(find(3, 4.0), "{rows:?}");
        assert!(q.b.iter().any(|&b| (b - 8.0).abs() < 1e-6));
        // The user's program is untouched.
        assert!(p.a.rows().iter().any(|row| row.contains(&(2, -100.0))));
    }

    #[test]
    fn tightening_keeps_the_integer_optimum_and_raises_the_relaxation_bound() {
        // Enumerate (every binary assignment fixed, each solved by Clarabel) on the user's and
        // the tightened program agrees for several objectives: the integer-feasible set gives
        // the same optimum in every direction tried.
        let objectives = [
            [-1.0, -1.0, 5.0, 1.0],
            [1.0, -1.0, -3.0, 0.5],
            [-1.0, 1.0, 0.0, -2.0],
            [0.0, -1.0, 0.0, 3.0],
            [-2.0, -1.0, 1.0, -1.0],
        ];
        for c in objectives {
            let p = big_m(c);
            let prep = prepare(&p, 1e-6).unwrap().unwrap();
            let q = prep.program.as_ref();
            let options = SolveOptions::default();
            let before = Enumerate::default().solve(&p, &options).unwrap();
            let after = Enumerate::default().solve(q, &options).unwrap();
            assert_eq!(before.status, Status::Optimal);
            assert_eq!(after.status, Status::Optimal);
            let (a, b) = (before.objective.unwrap(), after.objective.unwrap());
            assert!((a - b).abs() < 1e-6, "{c:?}: {a} vs {b}");
            // Never below the user's relaxation.
            assert!(relaxation_value(q) >= relaxation_value(&p) - 1e-7, "{c:?}");
        }
        // min -x - y + 5 z + w. By hand: the integer optimum is z = 1, w = 0, x + y = 15:
        // -10 (z = 0 forces x = 0: -8). The user's relaxation takes w = 0 and z = x / 100, so
        // x costs -0.95 and y -1 per unit: y = 8, x = 7, value -14.65. Tightened, z = x / 10
        // and x costs -0.5: y = 8, x = 7, z = 0.7, value -11.5.
        let p = big_m([-1.0, -1.0, 5.0, 1.0]);
        let prep = prepare(&p, 1e-6).unwrap().unwrap();
        assert!((relaxation_value(&p) + 14.65).abs() < 1e-6);
        assert!((relaxation_value(prep.program.as_ref()) + 11.5).abs() < 1e-6);
    }
}

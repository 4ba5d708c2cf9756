//! Objective integrality: when every integer-feasible point has an objective value on a grid
//! `offset + step * Z`, a node whose relaxation bound lies strictly between two grid values
//! holds no point better than the upper one, so its bound may be rounded up to it.
//!
//! The grid is found from the stored (minimisation) objective `q'x + c` without a quadratic
//! part: each objective column is an integer (contributing `q_j * Z`), or a continuous column
//! that an equality row `a_j x_j + sum_k a_k x_k = b` defines from integers alone
//! (contributing `-q_j a_k / a_j * Z` per integer `k` and `q_j b / a_j` to the offset; the
//! MINLPLib and CBLIB habit of an objective variable `z = sum_k c_k x_k`). The contributions
//! must be integral after one common scaling by at most [`MAX_DENOMINATOR`] (within
//! [`INTEGRAL_TOL`]); `step` is their greatest common divisor over that scale.
//!
//! Rounding subtracts the relaxation's accuracy first, so a bound that is a grid value up to
//! the solver's error is never rounded past it.

use riskcone_dsl::{Cone, ConeProgram};

/// The largest common denominator tried for the objective's contributions.
pub(crate) const MAX_DENOMINATOR: u32 = 1000;

/// A scaled contribution counts as integral within this relative distance.
pub(crate) const INTEGRAL_TOL: f64 = 1e-9;

/// Contributions whose scaled magnitude exceeds this are not handled (their integer gcd
/// would not be exact in `i64`, and such objectives gain nothing from a grid).
const MAX_SCALED: f64 = 1e12;

/// The grid `offset + step * Z` that holds the objective value of every integer-feasible
/// point (stored minimisation sense).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct ObjectiveGrid {
    /// The spacing (positive).
    pub step: f64,
    /// A value on the grid.
    pub offset: f64,
}

fn gcd(mut a: i64, mut b: i64) -> i64 {
    a = a.abs();
    b = b.abs();
    while b != 0 {
        (a, b) = (b, a % b);
    }
    a
}

/// The equality rows of `program` (rows of its `Zero` cones).
fn equality_rows(program: &ConeProgram) -> Vec<bool> {
    let mut eq = vec![false; program.m()];
    let mut start = 0;
    for cone in &program.cones {
        let d = cone.dim();
        if matches!(cone, Cone::Zero(_)) {
            eq[start..start + d].iter_mut().for_each(|v| *v = true);
        }
        start += d;
    }
    eq
}

impl ObjectiveGrid {
    /// The grid of `program`'s objective, when it has one (see the module documentation).
    pub fn detect(program: &ConeProgram) -> Option<ObjectiveGrid> {
        if program.p.nzval.iter().any(|&v| v != 0.0) {
            return None;
        }
        let mut integer = vec![false; program.n];
        for &j in &program.integers {
            *integer.get_mut(j)? = true;
        }
        let eq = equality_rows(program);
        // Row-wise entries of the equality rows only (the rest is never needed).
        let mut rows: Vec<Vec<(usize, f64)>> = vec![Vec::new(); program.m()];
        for (r, c, v) in program.a.triplets() {
            if eq[r] && v != 0.0 {
                rows[r].push((c, v));
            }
        }
        let mut column_rows: Vec<Vec<usize>> = vec![Vec::new(); program.n];
        for (r, entries) in rows.iter().enumerate() {
            for &(c, _) in entries {
                column_rows[c].push(r);
            }
        }
        let mut terms = Vec::new();
        let mut offset = program.objective_constant;
        for (j, &qj) in program.q.iter().enumerate() {
            if qj == 0.0 {
                continue;
            }
            if integer[j] {
                terms.push(qj);
                continue;
            }
            // A defining equality: j its only continuous column.
            let r = *column_rows[j]
                .iter()
                .find(|&&r| rows[r].iter().all(|&(c, _)| c == j || integer[c]))?;
            let aj = rows[r].iter().find(|&&(c, _)| c == j)?.1;
            for &(c, v) in &rows[r] {
                if c != j {
                    terms.push(-qj * v / aj);
                }
            }
            offset += qj * program.b[r] / aj;
        }
        if terms.is_empty() || !offset.is_finite() {
            return None;
        }
        let scale = (1..=MAX_DENOMINATOR).map(f64::from).find(|&s| {
            terms.iter().all(|&t| {
                let v = t * s;
                v.abs() <= MAX_SCALED && (v - v.round()).abs() <= INTEGRAL_TOL * v.abs().max(1.0)
            })
        })?;
        let g = terms
            .iter()
            .fold(0i64, |g, &t| gcd(g, (t * scale).round() as i64));
        (g > 0).then(|| ObjectiveGrid {
            step: g as f64 / scale,
            offset,
        })
    }

    /// `bound` raised to the next grid value at or above `bound - tol` (`tol` the
    /// relaxation's accuracy), never lowered; non-finite bounds and bounds too far from the
    /// offset for the grid to be resolved are returned as they are.
    pub fn round_up(&self, bound: f64, tol: f64) -> f64 {
        if !bound.is_finite() {
            return bound;
        }
        let k = (bound - tol - self.offset) / self.step;
        if !k.is_finite() || k.abs() > MAX_SCALED {
            return bound;
        }
        bound.max(self.offset + k.ceil() * self.step)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use riskcone_dsl::{CompileOptions, Model};

    /// min z with z = 0.1 a + 0.25 b + 3 c (an equality over integers) and a continuous w
    /// outside the objective: the contributions 0.1, 0.25 and 3 have the common step 0.05.
    fn defined_objective() -> ConeProgram {
        let mut m = Model::new();
        m.set_compile_options(CompileOptions {
            presolve: false,
            ..Default::default()
        });
        let a = m.add_integer("a", 0.0, 9.0).unwrap();
        let b = m.add_integer("b", 0.0, 9.0).unwrap();
        let c = m.add_binary("c").unwrap();
        let z = m.add_bounded("z", -100.0, 100.0).unwrap();
        let w = m.add_bounded("w", 0.0, 1.0).unwrap();
        m.add((1.0 * z - 0.1 * a - 0.25 * b - 3.0 * c).eq_to(0.7))
            .unwrap();
        m.add((1.0 * a + 1.0 * w).geq(0.5)).unwrap();
        m.minimize(1.0 * z);
        m.compile().unwrap()
    }

    #[test]
    fn a_defined_objective_has_the_step_of_its_coefficients() {
        let p = defined_objective();
        let g = ObjectiveGrid::detect(&p).expect("a grid");
        // gcd(0.1, 0.25, 3) = 0.05 by hand (2, 5 and 60 twentieths); offset 0.7 or a value
        // 0.7 apart from it by a multiple of 0.05.
        assert!((g.step - 0.05).abs() < 1e-12);
        let k = (g.offset - 0.7) / 0.05;
        assert!((k - k.round()).abs() < 1e-9);
        // 0.73 lies between the grid values 0.7 and 0.75; 0.75 up to the tolerance stays.
        assert!((g.round_up(0.73, 1e-7) - 0.75).abs() < 1e-12);
        assert_eq!(g.round_up(0.75 + 1e-9, 1e-7), 0.75 + 1e-9);
        assert_eq!(g.round_up(f64::NEG_INFINITY, 1e-7), f64::NEG_INFINITY);
    }

    #[test]
    fn continuous_or_irrational_objectives_have_no_grid() {
        let mut m = Model::new();
        let a = m.add_integer("a", 0.0, 9.0).unwrap();
        let x = m.add_bounded("x", 0.0, 1.0).unwrap();
        m.add((1.0 * a + 1.0 * x).geq(0.5)).unwrap();
        m.minimize(1.0 * a + 1.0 * x);
        assert_eq!(ObjectiveGrid::detect(&m.compile().unwrap()), None);
        let mut m = Model::new();
        let a = m.add_integer("a", 0.0, 9.0).unwrap();
        let b = m.add_integer("b", 0.0, 9.0).unwrap();
        m.add((1.0 * a + 1.0 * b).geq(1.0)).unwrap();
        m.minimize(1.0 * a + std::f64::consts::SQRT_2 * b);
        assert_eq!(ObjectiveGrid::detect(&m.compile().unwrap()), None);
    }
}

//! Regressions of issue #13's wrong answers and panics, each on a program small enough to
//! solve by hand.

mod common;
use riskcone::backends::{BranchAndBound, Clarabel, Enumerate, SolveOptions, Solver, Status};
use riskcone::prelude::*;

fn backends() -> Vec<(&'static str, Box<dyn Solver>)> {
    vec![
        ("bnb", Box::new(BranchAndBound::new())),
        ("clarabel", Box::new(Clarabel)),
        ("enumerate", Box::new(Enumerate::default())),
    ]
}

#[test]
fn a_far_bound_row_is_a_bound_not_an_unbounded_program() {
    // min x + y  s.t.  x >= -5e10 (a row), ||y|| <= 1 + 0 x: the optimum is -5e10 - 1 at
    // x = -5e10, y = -1. The solver said `unbounded` for -5e10 (right for -5e9).
    for lo in [-5e9, -5e10] {
        let mut m = Model::new();
        let x = m.add_var("x").unwrap();
        let y = m.add_var("y").unwrap();
        m.add(x.geq(lo)).unwrap();
        m.add(norm2(vec![AffExpr::from(y)]).leq(1.0)).unwrap();
        m.minimize(x + y);
        let p = m.compile().unwrap();
        for (name, s) in backends() {
            let sol = s.solve(&p, &SolveOptions::default()).unwrap();
            assert_ne!(sol.status, Status::Unbounded, "{name} at {lo}");
            if sol.status == Status::Optimal {
                let want = lo - 1.0;
                let got = sol.objective.unwrap();
                assert!(
                    (got - want).abs() <= 1e-6 * want.abs(),
                    "{name} at {lo}: {got}"
                );
            }
        }
    }
}

#[test]
fn programs_without_variables_or_rows_get_their_exact_status() {
    // No variables: the empty program is optimal with objective 0 (issue: Clarabel's
    // factorisation indexed an empty matrix, exit 101).
    let p = Model::new().compile().unwrap();
    for (name, s) in backends() {
        let sol = s.solve(&p, &SolveOptions::default()).unwrap();
        assert_eq!(sol.status, Status::Optimal, "{name}");
        assert_eq!(sol.objective, Some(0.0), "{name}");
    }
    // Only bounds: min x over x in [2, 3] (an integer) is 2.
    let mut m = Model::new();
    let x = m.add_integer("x", 2.0, 3.0).unwrap();
    m.minimize(x * 1.0);
    let p = m.compile().unwrap();
    let sol = BranchAndBound::new()
        .solve(&p, &SolveOptions::default())
        .unwrap();
    assert_eq!(sol.status, Status::Optimal);
    assert!((sol.objective.unwrap() - 2.0).abs() < 1e-9);
}

#[test]
fn a_maximisation_reports_a_bound_no_feasible_point_beats() {
    // max 3a + 2b + c  s.t.  a + b + c <= 1e6 + 2, ||(a, b)|| <= 2.5, a, b, c integers in
    // [0, 1e6]. By hand: the integer points of the disc a^2 + b^2 <= 6.25 with a, b >= 0 are
    // those with a, b <= 2 except (2, 2); each takes c = min(1e6, 1e6 + 2 - a - b). (2, 1):
    // 8 + 999999 = 1e6 + 7; (1, 2) and (2, 0): 1e6 + 6; (1, 1): 1e6 + 5; so 1e6 + 7.
    let mut m = Model::new();
    let a = m.add_integer("a", 0.0, 1e6).unwrap();
    let b = m.add_integer("b", 0.0, 1e6).unwrap();
    let c = m.add_integer("c", 0.0, 1e6).unwrap();
    m.add((a + b + c).leq(1e6 + 2.0)).unwrap();
    m.add(norm2(vec![AffExpr::from(a), AffExpr::from(b)]).leq(2.5))
        .unwrap();
    m.maximize(3.0 * a + 2.0 * b + c);
    let p = m.compile().unwrap();
    let options = SolveOptions {
        rel_gap: 1e-9,
        abs_gap: 1e-9,
        ..SolveOptions::default()
    };
    let sol = BranchAndBound::new().solve(&p, &options).unwrap();
    assert_eq!(sol.status, Status::Optimal);
    let want = 1e6 + 7.0;
    assert!(
        (sol.objective.unwrap() - want).abs() < 1e-6,
        "{:?}",
        sol.objective
    );
    // A maximisation's bound is an upper bound: no feasible point lies above it.
    assert!(sol.bound.unwrap() >= want - 1e-6, "{:?}", sol.bound);
}

/// One row: `(entries (column, value), b)`, meaning `b - a'x` in the row's cone.
type HandRow = (Vec<(usize, f64)>, f64);

/// A hand-built program: one cone per listed block, with its rows.
fn program(n: usize, blocks: &[(riskcone::dsl::Cone, Vec<HandRow>)], q: Vec<f64>) -> ConeProgram {
    use riskcone::dsl::program::BoundRows;
    use riskcone::dsl::var::{VarKind, VariableInfo};
    use riskcone::dsl::CscMatrix;
    let mut triplets = Vec::new();
    let mut b = Vec::new();
    for (_, rows) in blocks {
        for (entries, rhs) in rows {
            let r = b.len();
            triplets.extend(entries.iter().map(|&(j, v)| (r, j, v)));
            b.push(*rhs);
        }
    }
    let m = b.len();
    let provenance = common::one_statement("hand", m);
    let p = ConeProgram {
        n,
        p: CscMatrix::zeros(n, n),
        q,
        objective_constant: 0.0,
        objective_sign: 1.0,
        a: CscMatrix::from_triplets(m, n, triplets),
        b,
        cones: blocks.iter().map(|(c, _)| *c).collect(),
        variables: (0..n)
            .map(|j| VariableInfo {
                name: format!("x{j}"),
                kind: VarKind::Continuous,
                lower: f64::NEG_INFINITY,
                upper: f64::INFINITY,
            })
            .collect(),
        integers: Vec::new(),
        bound_rows: vec![BoundRows::default(); n],
        groups: Vec::new(),
        statements: provenance.0,
        rows: provenance.1,
    };
    p.check().unwrap();
    p
}

#[test]
fn a_violated_row_is_not_excused_by_a_large_row_of_its_block() {
    use riskcone::backends::certificate::point_passes;
    use riskcone::dsl::Cone;
    // The fuzzer's pajtest_soc_infeasible with its rows scaled and every variable removed:
    // the constant rows -4 >= 0, 1 >= 0, 9e7 >= 0 in one nonnegative cone. -4 >= 0 is false,
    // so the program is infeasible; judged against the block's largest |b| (9e7) the point
    // check passed it (4 / 9e7 = 4.4e-8) and every backend said `optimal`, objective 0.
    let p = program(
        0,
        &[(
            Cone::Nonnegative(3),
            vec![(vec![], -4.0), (vec![], 1.0), (vec![], 9e7)],
        )],
        vec![],
    );
    for (name, s) in backends() {
        let sol = s.solve(&p, &SolveOptions::default()).unwrap();
        assert_eq!(sol.status, Status::Infeasible, "{name}");
    }
    // With a variable: x >= 1 and x <= 9e7 in one block. x = 0.9 breaks the first row by 0.1
    // against its own magnitude max(1, |b| = 1, |x| = 0.9) = 1: relative 0.1, not 1e-9.
    let p = program(
        1,
        &[(
            Cone::Nonnegative(2),
            vec![(vec![(0, -1.0)], -1.0), (vec![(0, 1.0)], 9e7)],
        )],
        vec![1.0],
    );
    assert!(!point_passes(&p, &[0.9]));
    assert!(point_passes(&p, &[1.0]));
    for (name, s) in backends() {
        let sol = s.solve(&p, &SolveOptions::default()).unwrap();
        assert_eq!(sol.status, Status::Optimal, "{name}");
        assert!((sol.objective.unwrap() - 1.0).abs() < 1e-6, "{name}");
    }
}

#[test]
fn a_ray_that_leaves_a_row_by_round_off_is_cleaned_not_passed() {
    use riskcone::backends::certificate::{improving_ray, VariableBox};
    use riskcone::dsl::Cone;
    // min -y s.t. x >= 0, y >= 0 (one nonnegative cone): d = (0, 1) improves without end.
    // The solver's d = (-1e-8, 1) leaves x >= 0 for t > x / 1e-8; judged against the block's
    // largest terms (|d_y| = 1) it passed as it was. Now its round-off entry is set to 0 and
    // the clean ray is checked; a real move (-1e-3) is refused.
    let p = program(
        2,
        &[(
            Cone::Nonnegative(2),
            vec![(vec![(0, -1.0)], 0.0), (vec![(1, -1.0)], 0.0)],
        )],
        vec![0.0, -1.0],
    );
    let inf = [f64::INFINITY; 2];
    let free = VariableBox {
        lower: &[f64::NEG_INFINITY; 2],
        upper: &inf,
    };
    assert_eq!(
        improving_ray(&p, &[-1e-8, 1.0], &[], &free),
        Some(vec![0.0, 1.0])
    );
    assert_eq!(improving_ray(&p, &[-1e-3, 1.0], &[], &free), None);
    // Clarabel takes continuous programs: the integers are fixed, so they can be dropped.
    let mut continuous = p.clone();
    continuous.integers.clear();
    let sol = Clarabel
        .solve(&continuous, &SolveOptions::default())
        .unwrap();
    assert_eq!(sol.status, Status::Unbounded);
    assert!(sol.ray[0] >= 0.0 && sol.ray[1] > 0.0, "{:?}", sol.ray);
}

fn read(text: &str) -> ConeProgram {
    riskcone::cbf::read_cbf_with(
        text,
        &riskcone::cbf::CbfReadOptions {
            riskcone_comments: false,
        },
    )
    .unwrap()
}

/// Found by tests/solver_fuzz.rs: Pajarito's `pajtest_maximize` with column 1 scaled by
/// 1e-12, `x1 = 1e12 y1`. By hand the optimum stays -9: `3 x0 = 1e-12 y1`, `x2 >= x0^2` from
/// the cone, `x2 <= 9`, so `x0 = 3`, `y1 = 9e12`, objective `-1e-12 y1 = -9`. Branch and bound
/// reported `optimal` -4.4e-8 with bound -1.3e-7 after one node: Clarabel called the node
/// relaxation `Solved` at `y1 = 4e4` (its dual residual in that column is tiny whatever the
/// multipliers), and that objective was taken as a bound. Now the relaxation solves the column
/// in units where its entries are near 1 (backends/src/scaling.rs).
#[test]
fn a_column_scaled_by_1e_minus_12_keeps_its_optimum() {
    let p = read(
        "VER\n3\nOBJSENSE\nMIN\nVAR\n3 1\nF 3\nINT\n1\n0\nCON\n7 3\nL= 1\nL+ 3\nQ 3\n\
         OBJACOORD\n1\n1 -1e-12\nACOORD\n7\n0 0 3.0\n0 1 -1e-12\n1 0 -1.0\n3 2 -1.0\n4 2 1.0\n\
         5 2 -1.0\n6 0 2.0\nBCOORD\n5\n1 10.0\n2 1.0\n3 9.0\n4 1.0\n5 1.0\n",
    );
    let sol = BranchAndBound::new()
        .solve(&p, &SolveOptions::default())
        .unwrap();
    assert!(
        sol.bound.is_none_or(|b| b <= -9.0 + 1e-5),
        "{:?}",
        sol.bound
    );
    if sol.status == Status::Optimal {
        assert!((sol.objective.unwrap() + 9.0).abs() < 1e-5);
    }
}

/// Found by tests/solver_fuzz.rs: a random program with the far bound row `0.5 x2 <= 5e11`
/// added. Branch and bound said `infeasible` after 3 nodes, but the point
/// `x = (-1.172864336731116, -1.811225454496486, 2.578259639424391, 1)` (from `Enumerate`)
/// satisfies every row: checked here by hand-written arithmetic, not by the solver. Both leaves
/// (the integer `x3` fixed) had relaxation points that failed the point check (Clarabel's
/// accuracy is relative to `|b| = 5e11`) and were closed as solved; without an incumbent the
/// search took that for infeasibility. Now it is `numerical_error`, with the bound. The
/// optimum by hand: the objective is `-x3` with `x3 <= 1` a row, and the point has `x3 = 1`,
/// so -1.
#[test]
fn a_far_bound_row_does_not_make_a_feasible_program_infeasible() {
    let p = read(
        "VER\n3\nOBJSENSE\nMIN\nVAR\n4 1\nF 4\nINT\n1\n3\nCON\n13 3\nL+ 9\nQ 3\nL+ 1\n\
         OBJACOORD\n1\n3 -1.0\nACOORD\n18\n0 0 -3.0\n1 0 1.0\n2 0 -1.0\n3 1 1.0\n4 1 -1.0\n\
         5 2 1.0\n6 2 -1.0\n7 3 1.0\n8 3 -1.0\n9 1 -3.0\n9 3 3.0\n10 0 3.0\n10 1 3.0\n10 2 3.0\n\
         11 0 3.0\n11 2 3.0\n11 3 -1.0\n12 2 0.5\nBCOORD\n12\n0 -1.0\n1 4.0\n2 4.0\n3 4.0\n\
         4 4.0\n5 4.0\n6 4.0\n8 1.0\n9 2.0\n10 -2.0\n11 2.0\n12 500000000000.0\n",
    );
    let x = [
        -1.172864336731116,
        -1.811225454496486,
        2.578259639424391,
        1.0,
    ];
    // s = b - A x per row; the reader puts the ten inequalities first, then the cone.
    let rows = p.a.rows();
    let s: Vec<f64> = (0..p.m())
        .map(|r| p.b[r] - rows[r].iter().map(|&(j, v)| v * x[j]).sum::<f64>())
        .collect();
    assert_eq!(p.cones, vec![Cone::Nonnegative(10), Cone::SecondOrder(3)]);
    assert!(s[..10].iter().all(|&v| v >= -1e-9), "{s:?}");
    assert!(
        s[10] + 1e-9 >= (s[11] * s[11] + s[12] * s[12]).sqrt(),
        "{s:?}"
    );
    let sol = BranchAndBound::new()
        .solve(&p, &SolveOptions::default())
        .unwrap();
    assert_ne!(sol.status, Status::Infeasible);
    assert_ne!(sol.status, Status::Unbounded);
    if let Some(b) = sol.bound {
        assert!(b <= -1.0 + 1e-6, "{b}");
    }
    if sol.status == Status::Optimal {
        assert!((sol.objective.unwrap() + 1.0).abs() < 1e-6);
    }
}

/// Found by tests/solver_fuzz.rs: Pajarito's `pajtest_soc_unbounded` with column 2 scaled by
/// 1e-9. Scaling a column changes nothing but the units, so the program stays unbounded
/// (CBLIB's reference); branch and bound reported `optimal` 2.3e-8 after a node relaxation
/// Clarabel called `Solved` (the same trust as above; an unbounded program has no finite
/// lower bound, so no certified bound could catch it). With the column solved in units near 1
/// Clarabel finds the ray; its entry in column 2 is 1e9 times the integer ones, which is why
/// the ray is checked in those units too.
#[test]
fn a_column_scaled_by_1e_minus_9_stays_unbounded() {
    let p = read(
        "VER\n3\nOBJSENSE\nMIN\nVAR\n4 1\nF 4\nINT\n2\n0\n1\nCON\n8 3\nL= 1\nL+ 4\nQ 3\n\
         OBJACOORD\n1\n2 1e-9\nACOORD\n10\n0 0 3.0\n0 1 -1.0\n0 2 -1e-9\n1 0 -1.0\n3 1 2.0\n\
         3 3 -1.0\n4 1 1.0\n5 3 1.0\n6 3 -1.0\n7 0 2.0\nBCOORD\n5\n1 10.0\n2 1.0\n4 -5.0\n\
         5 1.0\n6 1.0\n",
    );
    let sol = BranchAndBound::new()
        .solve(&p, &SolveOptions::default())
        .unwrap();
    assert_eq!(sol.status, Status::Unbounded, "{:?}", sol.objective);
    // A ray by hand: the rows on d are 3 d0 - d1 - 1e-9 d2 = 0, -d0 >= 0, 2 d1 - d3 >= 0,
    // d1 >= 0 and (d3, -d3, 2 d0) in the cone, so d0 = 0, d3 >= 0, d2 = -1e9 d1 and the
    // objective 1e-9 d2 = -d1 < 0 needs d1 > 0 (an integer entry, so integral).
    let d = &sol.ray;
    assert_eq!(d.len(), 4, "an unbounded answer carries its ray");
    assert_eq!(d[0], 0.0);
    assert!(d[1] >= 1.0 && d[1].fract() == 0.0, "{d:?}");
    assert!((d[2] + 1e9 * d[1]).abs() <= 1e-6 * d[2].abs(), "{d:?}");
    assert!(d[3] >= 0.0 && 2.0 * d[1] - d[3] >= -1e-6 * d[1], "{d:?}");
}

/// Found by tests/solver_fuzz.rs (the long run's one failure): a random program with the
/// coefficient 1e15 on the integer `x2` in a row, `1e15 x2 - x3 + 2.5 >= 0`. By hand: maximise
/// `3 x0 - 0.1 x1 + 2 x3 - 4 (x2 - x3)^2` with `x0 <= 4`, `x1 >= -40` and `x3 <= 1` among the
/// rows, so 18 is an upper bound, and `x = (4, -40, 1, 1)` attains it (checked row by row
/// below). Branch and bound reported `optimal` 17.96 with bound 17.96: with both integers at 1
/// Clarabel called a relaxation `Solved` at 17.95, a feasible point whose dual point leaves a
/// residual of 1e-2 (its tolerances are relative to the 1e15 entry). On a program whose
/// entries span more than 1e8 a `Solved` claim now counts only as far as the certified bound
/// of its dual point confirms it.
#[test]
fn a_coefficient_of_1e15_does_not_prove_a_wrong_bound() {
    let p = coefficient_of_1e15();
    let x = [4.0, -40.0, 1.0, 1.0];
    let rows = p.a.rows();
    let s: Vec<f64> = (0..p.m())
        .map(|r| p.b[r] - rows[r].iter().map(|&(j, v)| v * x[j]).sum::<f64>())
        .collect();
    assert!(s[..10].iter().all(|&v| v >= 0.0), "{s:?}");
    assert!(s[10] >= s[11].abs() && s[12] >= s[13].abs(), "{s:?}");
    let value = 3.0 * x[0] - 0.1 * x[1] + 2.0 * x[3] - 4.0 * (x[2] - x[3]) * (x[2] - x[3]);
    assert_eq!(value, 18.0);
    let sol = BranchAndBound::new()
        .solve(&p, &SolveOptions::default())
        .unwrap();
    assert!(sol.bound.is_some(), "{:?}", sol.status);
    holds_to_the_hand_optimum_18(&sol);
}

/// What an answer on the program of [`coefficient_of_1e15`] (optimum 18 by hand) may say: not
/// infeasible or unbounded, no bound below 18 (a maximisation: the bound may not lie below an
/// attained value), and `optimal` only for 18.
fn holds_to_the_hand_optimum_18(sol: &riskcone::backends::Solution) {
    assert!(
        !matches!(sol.status, Status::Infeasible | Status::Unbounded),
        "{:?}",
        sol.status
    );
    if let Some(bound) = sol.bound {
        assert!(bound >= 18.0 - 1e-6, "{:?} {bound}", sol.status);
    }
    if sol.status == Status::Optimal {
        assert!(
            (sol.objective.unwrap() - 18.0).abs() < 1e-5,
            "{:?}",
            sol.objective
        );
    }
}

/// The program above with both integers fixed at 1 (the assignment whose node relaxation
/// Clarabel called `Solved` at 17.95 inside branch and bound), given to the `Clarabel` backend
/// itself and to `Enumerate`, which solves each assignment with it. Both are the references of
/// the property tests and the fuzzer, and the backend now applies branch and bound's rule for
/// badly scaled programs too (a `Solved` claim counts only as far as its certified bound). On
/// this program Clarabel stops short of `Solved` either way (`almost_optimal` 17.99997, bound
/// 289), so the test holds the answer to the hand optimum rather than showing the rule: by
/// hand, as above, `x0 <= 4` and `x1 >= -40` give `3 x0 - 0.1 x1 + 2 <= 18`, attained at
/// `x = (4, -40, 1, 1)`; `optimal` is allowed only for 18, and no bound may lie below 18.
#[test]
fn the_clarabel_backend_does_not_trust_solved_next_to_a_1e15_entry() {
    let mut p = coefficient_of_1e15();
    for j in [2, 3] {
        let rows = p.bound_rows[j];
        let (lower, upper) = (rows.lower.unwrap(), rows.upper.unwrap());
        p.b[lower] = -1.0;
        p.b[upper] = 1.0;
        p.variables[j].lower = 1.0;
        p.variables[j].upper = 1.0;
    }
    // Clarabel takes continuous programs: the integers are fixed, so they can be dropped.
    let mut continuous = p.clone();
    continuous.integers.clear();
    let sol = Clarabel
        .solve(&continuous, &SolveOptions::default())
        .unwrap();
    holds_to_the_hand_optimum_18(&sol);
    let all = Enumerate::default()
        .solve(&p, &SolveOptions::default())
        .unwrap();
    holds_to_the_hand_optimum_18(&all);
}

/// The program of the two tests above.
fn coefficient_of_1e15() -> riskcone::dsl::ConeProgram {
    let mut p = read(
        "VER\n3\nOBJSENSE\nMAX\nVAR\n4 1\nF 4\nINT\n2\n2\n3\nCON\n14 3\nL+ 10\nQ 2\nQ 2\n\
         OBJACOORD\n3\n0 3.0\n1 -0.1\n3 2.0\nACOORD\n19\n0 0 -1.0\n0 2 3.0\n0 3 -2.0\n\
         1 2 1e15\n1 3 -1.0\n2 0 1.0\n3 0 -1.0\n4 1 0.1\n5 1 -0.1\n6 2 1.0\n7 2 -1.0\n\
         8 3 1.0\n9 3 -1.0\n10 0 1.0\n10 1 -0.30000000000000004\n11 1 -0.2\n11 3 2.0\n12 3 3.0\n13 2 1.0\n\
         BCOORD\n11\n0 5.0\n1 2.5\n2 4.0\n3 4.0\n4 4.0\n5 4.0\n7 1.0\n9 1.0\n11 -1.0\n\
         12 2.0\n13 -2.0\n",
    );
    // The stored minimisation is -(3 x0 - 0.1 x1 + 2 x3) + 1/2 x'Px with 1/2 x'Px =
    // 4 (x2 - x3)^2 (upper triangle of P).
    assert_eq!(p.objective_sign, -1.0);
    p.p =
        riskcone::dsl::CscMatrix::from_triplets(4, 4, vec![(2, 2, 8.0), (2, 3, -8.0), (3, 3, 8.0)]);
    // As the fuzzer's program had them: rows 2-3, 6-7 and 8-9 are the bounds of x0, x2, x3.
    for (j, lower, upper) in [(0, 2, 3), (2, 6, 7), (3, 8, 9)] {
        p.bound_rows[j] = riskcone::dsl::program::BoundRows {
            lower: Some(lower),
            upper: Some(upper),
        };
        p.variables[j].lower = -p.b[lower];
        p.variables[j].upper = p.b[upper];
    }
    p
}

/// Found by tests/solver_fuzz.rs: Pajarito's `pajtest_soc_unbounded` with the coefficient
/// -1e9 on the continuous `x2` in the row `x1 - 1e9 x2 - 5 >= 0`. By hand: min `x2` subject to
/// `3 x0 - x1 - x2 = 0`, `x0 <= 10`, `2 x1 >= x3`, `x1 - 1e9 x2 >= 5`, `x3 in [-1, 1]` and
/// `x3 >= x0^2` (the cone); `x = (0, 1, -1, 0)` is feasible (`1 + 1e9 >= 5`) and
/// `d = (0, 1, -1, 0)` keeps every row (`-1 + 1 = 0`, `1 + 1e9 >= 0`, `2 >= 0`) while the
/// objective falls by 1 per step: unbounded. After the root's ray, the search for a feasible
/// point (zero objective) found one at once but could not prove its bound on this badly
/// scaled program and ran on; a constant objective now bounds every node, and any point of
/// that search proves feasibility.
#[test]
fn a_badly_scaled_unbounded_program_finds_its_feasible_point() {
    let p = read(
        "VER\n3\nOBJSENSE\nMIN\nVAR\n4 1\nF 4\nINT\n2\n0\n1\nCON\n9 3\nL= 1\nL+ 5\nQ 3\n\
         OBJACOORD\n1\n2 1.0\nACOORD\n13\n0 0 3.0\n0 1 -1.0\n0 2 -1.0\n1 0 -1.0\n3 1 2.0\n\
         3 3 -1.0\n4 1 2.0\n4 3 -1.0\n5 1 1.0\n5 2 -1000000000.0\n6 3 1.0\n7 3 -1.0\n\
         8 0 2.0\nBCOORD\n5\n1 10.0\n2 1.0\n5 -5.0\n6 1.0\n7 1.0\n",
    );
    // Without the fixes the second search never ends: a node limit makes that a failure.
    let options = SolveOptions {
        node_limit: Some(500),
        ..SolveOptions::default()
    };
    let sol = BranchAndBound::new().solve(&p, &options).unwrap();
    assert_eq!(sol.status, Status::Unbounded);
    // The point is found within a few nodes, and then bounds every other node.
    assert!(sol.stats.nodes < 100, "{}", sol.stats.nodes);
}

/// Found by a cross-check against SCIP and CPLEX on generated equality knapsacks: seven
/// nonnegative columns, the integers x0..x5 in `9.4 x0 + 4.95 x1 + 8.03 x2 + 10.2 x3 + 4.61 x4
/// + 5.47 x5 = 71.1` (and `61.8 x0 <= 2470`), the cone `177 x6 >= |2.65 x4 - 12.9|`, minimise
/// `66.7 x6`. Branch and bound found the optimum but ended `numerical_error` after 2,808
/// nodes: at nodes whose integers were all fixed off the equality, Clarabel's infeasibility
/// certificate carried round-off multipliers on the cone, which beside `x6`'s uncapped side
/// hid the proof (now tried again without them, `certifies_infeasible`), and propagation
/// did not see the contradiction because a row that rounded its own integers was not
/// looked at again (now it is, `propagate.rs`).
const EQUALITY_KNAPSACK: &str = "VER\n3\nOBJSENSE\nMIN\nVAR\n7 1\nL+ 7\nINT\n6\n0\n1\n2\n3\n4\n5\n\
CON\n4 3\nL- 1\nL= 1\nQ 2\nOBJACOORD\n1\n6 66.7\nACOORD\n9\n1 3 10.2\n1 0 9.4\n0 0 61.8\n\
1 4 4.61\n1 1 4.95\n3 4 2.65\n1 2 8.03\n1 5 5.47\n2 6 177.0\nBCOORD\n3\n0 -2470.0\n1 -71.1\n\
3 -12.9\n";

#[test]
fn an_equality_knapsack_over_integers_is_decided() {
    // By brute force, in hundredths so that the equality is exact: every integer point of
    // 940 x0 + 495 x1 + 803 x2 + 1020 x3 + 461 x4 + 547 x5 = 7110, the best |2.65 x4 - 12.9|.
    let mut best = f64::INFINITY;
    for x0 in 0..=7 {
        for x1 in 0..=14 {
            for x2 in 0..=8 {
                for x3 in 0..=6 {
                    for x4 in 0..=15 {
                        let used = 940 * x0 + 495 * x1 + 803 * x2 + 1020 * x3 + 461 * x4;
                        let rest = 7110 - used;
                        if rest >= 0 && rest % 547 == 0 {
                            best = best.min((2.65 * f64::from(x4) - 12.9).abs());
                        }
                    }
                }
            }
        }
    }
    let want = 66.7 * best / 177.0;
    let got = bnb_optimum(EQUALITY_KNAPSACK);
    assert!((got - want).abs() <= 1e-6 * want, "{got} against {want}");
}

/// Branch and bound on the CBF `text` to relative gap 1e-6: its objective, which must be
/// `optimal`.
fn bnb_optimum(text: &str) -> f64 {
    let sol = BranchAndBound::new()
        .solve(
            &read(text),
            &SolveOptions {
                rel_gap: 1e-6,
                ..SolveOptions::default()
            },
        )
        .unwrap();
    assert_eq!(sol.status, Status::Optimal, "{sol:?}");
    sol.objective.unwrap()
}

/// Found by a cross-check against SCIP and CPLEX on generated small nonlinear integer
/// programs (a Pajarito/nvs style test): integers `x0`, `x1` free, `x2 >= 0`, maximise
/// `4 x0 - 3 x1 - 0.5 x2` over two rotated cones,
/// `2 (x2)(0.5) >= (0.755 - 3 x0 + 2 x1)^2 + (0.047 + x0 - 3 x1)^2 + (0.462 + x0 - 2 x1)^2` and
/// `2 (2 x2)(1) >= (1.51 - 6 x0 + 4 x1)^2 + (0.924 + 2 x0 - 4 x1)^2`, and `x0 + x1 + 17 >= 0`.
/// Branch and bound said `optimal` -0.1368071 against their -0.1368390: its fixed solve kept
/// the best of its attempts' points, and a reduced-accuracy attempt's point, 8e-7 outside the
/// first cone (within the point check), was better than any feasible one.
const ROTATED_CONES: &str =
    "VER\n3\nOBJSENSE\nMAX\nVAR\n3 3\nF 1\nF 1\nL+ 1\nINT\n2\n0\n1\nCON\n12 5\nQR 5\nQ 1\n\
Q 1\nQR 4\nQ 1\nOBJACOORD\n3\n0 4.0\n1 -3.0\n2 -0.5\nACOORD\n15\n0 2 1.0\n2 0 -3.0\n\
2 1 2.0\n3 0 1.0\n3 1 -3.0\n4 0 1.0\n4 1 -2.0\n5 0 1.0\n5 1 1.0\n7 2 2.0\n9 0 -6.0\n\
9 1 4.0\n10 0 2.0\n10 1 -4.0\n1 0 0.0\nBCOORD\n10\n1 0.5\n2 0.755\n3 0.047\n4 0.462\n\
5 17.0\n6 3.0\n8 1.0\n9 1.51\n10 0.924\n11 3.0\n";

#[test]
fn a_reduced_accuracy_point_does_not_beat_the_optimum() {
    // By enumeration: for each integer (x0, x1) the best x2 is the larger of the two cones'
    // least values (x2 >= S1 / (2 * 0.5), x2 >= S2 / (2 * 2)), and at least 0.
    let mut want = f64::NEG_INFINITY;
    for x0 in -40..=40 {
        for x1 in -40..=40 {
            let (a, b) = (f64::from(x0), f64::from(x1));
            if a + b + 17.0 < 0.0 {
                continue;
            }
            let s1 = (0.755 - 3.0 * a + 2.0 * b).powi(2)
                + (0.047 + a - 3.0 * b).powi(2)
                + (0.462 + a - 2.0 * b).powi(2);
            let s2 = (1.51 - 6.0 * a + 4.0 * b).powi(2) + (0.924 + 2.0 * a - 4.0 * b).powi(2);
            let x2 = (s1 / 1.0).max(s2 / 4.0).max(0.0);
            want = want.max(4.0 * a - 3.0 * b - 0.5 * x2);
        }
    }
    let got = bnb_optimum(ROTATED_CONES);
    assert!(
        (got - want).abs() <= 1e-6 * want.abs().max(1.0),
        "{got} against {want}"
    );
}

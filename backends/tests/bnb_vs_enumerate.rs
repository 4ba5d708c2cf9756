//! Branch and bound against brute-force enumeration (an independent backend that fixes every
//! integer assignment by equality rows and solves each with Clarabel) on random small MISOCPs,
//! plus the limit and infeasibility statuses and branching on one-hot groups.

use proptest::prelude::*;
use proptest::test_runner::{Config, FileFailurePersistence, RngSeed};
use riskcone_backends::bnb::{mip_gap, BranchingRule};
use riskcone_backends::{BranchAndBound, Enumerate, Solution, SolveOptions, Solver, Status};
use riskcone_dsl::{
    norm2, AffExpr, Cone, ConeProgram, CscMatrix, Model, OneHotGroup, QuadExpr, Var,
};
use std::time::Instant;

/// A random linear form over all variables plus a constant.
#[derive(Clone, Debug)]
struct Form {
    coefs: Vec<i8>,
    constant: i8,
}

/// One random mixed-integer SOCP: variables, rows, cones, objective.
#[derive(Clone, Debug)]
struct Spec {
    continuous: usize,
    binaries: usize,
    /// `(lower, width)` of each general integer: `lower..=lower + width`.
    integers: Vec<(i8, i8)>,
    /// `form <= 0` (0), `form >= 0` (1), `form == 0` (2); constants are halved.
    rows: Vec<(Form, u8)>,
    /// `||(x_1, x_2, ..)|| <= t` with `t` and each `x_i` a form.
    cones: Vec<(Form, Vec<Form>)>,
    linear: Vec<i8>,
    squares: Vec<Form>,
    maximize: bool,
}

fn coef() -> impl Strategy<Value = i8> {
    prop_oneof![2 => Just(0i8), 3 => -3i8..=3]
}

fn form(nv: usize, constants: std::ops::RangeInclusive<i8>) -> impl Strategy<Value = Form> {
    (prop::collection::vec(coef(), nv), constants)
        .prop_map(|(coefs, constant)| Form { coefs, constant })
}

fn spec(max_binaries: usize, max_integers: usize) -> impl Strategy<Value = Spec> {
    (
        1usize..=3,
        0usize..=max_binaries,
        prop::collection::vec((-2i8..=1, 1i8..=3), 0..=max_integers),
    )
        .prop_flat_map(|(continuous, binaries, integers)| {
            let nv = continuous + binaries + integers.len();
            let rows = prop::collection::vec(
                (
                    form(nv, -6..=12),
                    prop_oneof![6 => Just(0u8), 3 => Just(1u8), 1 => Just(2u8)],
                ),
                1..=4,
            );
            let cones = prop::collection::vec(
                (
                    form(nv, 0..=8),
                    prop::collection::vec(form(nv, -3..=3), 1..=2),
                ),
                0..=2,
            );
            let squares = prop::collection::vec(form(nv, -3..=3), 0..=2);
            (
                Just(continuous),
                Just(binaries),
                Just(integers),
                rows,
                cones,
                prop::collection::vec(coef(), nv),
                squares,
                prop::bool::weighted(0.25),
            )
        })
        .prop_map(
            |(continuous, binaries, integers, rows, cones, linear, squares, maximize)| Spec {
                continuous,
                binaries,
                integers,
                rows,
                cones,
                linear,
                squares,
                maximize,
            },
        )
}

fn affine(vars: &[Var], f: &Form, halve: bool) -> AffExpr {
    let scale = if halve { 0.5 } else { 1.0 };
    let mut e = AffExpr::from(scale * f64::from(f.constant));
    for (v, &c) in vars.iter().zip(&f.coefs) {
        if c != 0 {
            e += f64::from(c) * *v;
        }
    }
    e
}

/// Build the program; continuous variables lie in `[-4, 4]`, so nothing is unbounded.
fn build(s: &Spec) -> ConeProgram {
    let mut m = Model::new();
    let mut vars = Vec::new();
    for i in 0..s.continuous {
        vars.push(m.add_bounded(&format!("x{i}"), -4.0, 4.0).unwrap());
    }
    for i in 0..s.binaries {
        vars.push(m.add_binary(&format!("z{i}")).unwrap());
    }
    for (i, &(lo, w)) in s.integers.iter().enumerate() {
        let lo = f64::from(lo);
        vars.push(
            m.add_integer(&format!("k{i}"), lo, lo + f64::from(w))
                .unwrap(),
        );
    }
    for (f, sense) in &s.rows {
        let e = affine(&vars, f, true);
        let c = match sense {
            0 => e.leq(0.0),
            1 => e.geq(0.0),
            _ => e.eq_to(0.0),
        };
        m.add(c).unwrap();
    }
    for (t, xs) in &s.cones {
        let xs: Vec<AffExpr> = xs.iter().map(|f| affine(&vars, f, false)).collect();
        m.add(norm2(xs).leq(affine(&vars, t, false))).unwrap();
    }
    let lin = affine(
        &vars,
        &Form {
            coefs: s.linear.clone(),
            constant: 0,
        },
        false,
    );
    let mut squares = QuadExpr::default();
    for f in &s.squares {
        squares = squares + affine(&vars, f, false).square();
    }
    if s.maximize {
        m.maximize(QuadExpr::from(lin) - squares);
    } else {
        m.minimize(squares + lin);
    }
    m.compile().unwrap()
}

fn exact() -> SolveOptions {
    SolveOptions {
        rel_gap: 1e-9,
        abs_gap: 1e-9,
        ..SolveOptions::default()
    }
}

/// `p` with every constraint loosened by `eps` in the measure of
/// [`ConeProgram::max_violation`]: each nonnegative row's side and each second-order cone's
/// head moved out by `eps`, each equality made the two inequalities `|b - a'x| <= eps`. Every
/// point with `max_violation < eps` is feasible for it. The integers' bound rows stay as
/// they are: an integral value within `eps < 1` of an integral bound meets the bound exactly.
fn loosened(p: &ConeProgram, eps: f64) -> ConeProgram {
    let integer_bounds: Vec<usize> = p
        .integers
        .iter()
        .flat_map(|&j| [p.bound_rows[j].lower, p.bound_rows[j].upper])
        .flatten()
        .collect();
    let mut q = p.clone();
    let mut equalities = Vec::new();
    let mut start = 0;
    for (k, cone) in p.cones.iter().enumerate() {
        let d = cone.dim();
        match cone {
            Cone::Zero(_) => {
                q.cones[k] = Cone::Nonnegative(d);
                equalities.extend(start..start + d);
                for r in start..start + d {
                    q.b[r] += eps;
                }
            }
            Cone::Nonnegative(_) => {
                for r in (start..start + d).filter(|r| !integer_bounds.contains(r)) {
                    q.b[r] += eps;
                }
            }
            Cone::SecondOrder(_) => q.b[start] += eps,
            other => panic!("the generator makes no {other:?} cone"),
        }
        start += d;
    }
    // The other side of each equality, `-a'x <= -b + eps`, as rows after the last.
    let m = p.m();
    let mut triplets: Vec<(usize, usize, f64)> = p.a.triplets().collect();
    for (i, &r) in equalities.iter().enumerate() {
        triplets.extend(
            p.a.triplets()
                .filter(|t| t.0 == r)
                .map(|(_, c, v)| (m + i, c, -v)),
        );
        q.b.push(eps - p.b[r]);
        q.rows.push(p.rows[r].clone());
    }
    q.a = CscMatrix::from_triplets(m + equalities.len(), p.n, triplets);
    if !equalities.is_empty() {
        q.cones.push(Cone::Nonnegative(equalities.len()));
    }
    q
}

/// The statuses agree (an `AlmostOptimal` reference, which could not prove its point best to
/// full accuracy, also admits a proven `Optimal`); the B&B point is feasible to 1e-6 and
/// integral; its objective is no worse than the reference's to 1e-6 relative (a cut or
/// prune that removed the optimum fails here) and no better, unless the points that pass
/// the 1e-6 check reach that far. The last happens where an assignment's continuous part is
/// a single point at which a cone touches a face (no interior): a point `d` away along the
/// tangent violates the cone only by `O(d^2)`, so an interior-point solve that stops at
/// 1e-8 may return `d ~ 1e-4` and an objective `O(d)` better than the exact one. The test
/// then bounds the objective below by the optimum of the program loosened by 1e-6, where
/// every point that passes the check lies ([`loosened`]).
fn agree(p: &ConeProgram, bnb: &Solution, all: &Solution) -> Result<(), TestCaseError> {
    let proven_by_bnb = bnb.status == Status::Optimal && all.status == Status::AlmostOptimal;
    prop_assert!(
        bnb.status == all.status || proven_by_bnb,
        "bnb {:?} vs enumerate {:?}",
        bnb,
        all
    );
    if bnb.status == Status::Optimal {
        let (a, b) = (bnb.objective.unwrap(), all.objective.unwrap());
        prop_assert!(p.max_violation(&bnb.x) < 1e-6);
        for &j in &p.integers {
            prop_assert_eq!(bnb.x[j], bnb.x[j].round());
        }
        prop_assert!((p.objective_value(&bnb.x) - a).abs() < 1e-9 * a.abs().max(1.0));
        // Stored minimisation: `sign * objective` is minimised.
        let (sa, sb) = (p.objective_sign * a, p.objective_sign * b);
        let tol = 1e-6 * b.abs().max(1.0);
        prop_assert!(sa <= sb + tol, "objective {} vs {}", a, b);
        if sa < sb - tol {
            let loose = Enumerate::default()
                .solve(&loosened(p, 1e-6), &exact())
                .unwrap();
            prop_assert!(
                matches!(loose.status, Status::Optimal | Status::AlmostOptimal),
                "loosened: {:?}",
                loose
            );
            // The loosened optimum (or its least proven bound, at reduced accuracy).
            let lo = p.objective_sign * loose.bound.or(loose.objective).unwrap();
            prop_assert!(
                sa >= lo - tol,
                "objective {} vs {}, below the loosened program's {}",
                a,
                b,
                p.objective_sign * lo
            );
        }
    }
    Ok(())
}

fn check_case(s: &Spec) -> Result<Status, TestCaseError> {
    let p = build(s);
    let all = Enumerate::default().solve(&p, &exact()).unwrap();
    let bnb = BranchAndBound::new().solve(&p, &exact()).unwrap();
    agree(&p, &bnb, &all)?;
    Ok(all.status)
}

/// A saved case of the property test (seed 2e64..., before shrinking) that root cuts exposed.
/// By hand: of its 128 assignments only `z2 = z3 = 1` (the rest 0) and `z0 = z2 = z3 = 1`
/// are feasible. In the first, the second cone reads `||(-4, x0 - 1)|| <= 4`, so `x0 = 1`
/// exactly, and the objective `(2 - x0)^2 + (x0 - 1)^2` is 1 (the other rows hold there:
/// `x0 >= 1/2`, `x0 <= 4/3`, `|-2 x0 - 2| <= 2 x0 + 11`). In the second the rows give
/// `x0 <= 1` and the objective `(4 - x0)^2 + (x0 - 2)^2 >= 10`. The optimum is 1. A point
/// of the first assignment that violates the cone by at most `eps = 1e-6` has
/// `(x0 - 1)^2 <= 8 eps + eps^2`, so its objective is at least `(1 - d)^2 + d^2` with
/// `d = sqrt(8 eps + eps^2)`, about 0.99436: the 1e-6 check admits objectives that far
/// below the optimum, and one in `[0.99436, 1]` is as right as the tolerance can say.
fn tangent_cone_case() -> Spec {
    let f = |coefs: [i8; 8], constant| Form {
        coefs: coefs.to_vec(),
        constant,
    };
    Spec {
        continuous: 1,
        binaries: 6,
        integers: vec![(0, 1)],
        rows: vec![
            (f([0, 0, 1, 0, -3, 0, 0, 3], 5), 0),
            (f([0, 0, 0, -2, 3, 2, -2, 0], -4), 0),
            (f([-3, 0, 0, 0, -3, -3, 0, 1], 9), 0),
            (f([-3, -1, -2, 0, 1, 0, 0, -2], 6), 1),
        ],
        cones: vec![
            (
                f([2, 0, -3, 0, 3, 0, 0, 0], 8),
                vec![f([-2, 0, 0, -2, 0, 0, 2, 0], 0)],
            ),
            (
                f([0, 1, 0, 3, 0, 0, 2, 0], 1),
                vec![
                    f([0, 0, -2, 1, -2, 0, -3, -1], -3),
                    f([1, -2, 2, -3, 0, -2, -3, -3], 2),
                ],
            ),
        ],
        linear: vec![0, 0, 1, 1, -1, 0, 2, 0],
        squares: vec![
            f([-1, 2, 3, 0, 0, -1, 0, 1], 2),
            f([1, -1, 0, -2, 2, -3, 0, 0], -1),
        ],
        maximize: false,
    }
}

#[test]
fn a_cone_touching_its_face_bounds_the_objective_by_the_tolerance_only() {
    let p = build(&tangent_cone_case());
    let eps: f64 = 1e-6;
    let d = (8.0 * eps + eps * eps).sqrt();
    let floor = (1.0 - d).powi(2) + d * d;
    let bnb = BranchAndBound::new().solve(&p, &exact()).unwrap();
    assert_eq!(bnb.status, Status::Optimal);
    let a = bnb.objective.unwrap();
    // The hand optimum's assignment, a point the check accepts, no worse than the optimum
    // (nothing valid was cut off) and no better than the check allows; the bound is valid.
    let ints: Vec<f64> = (1..8).map(|j| bnb.x[j]).collect();
    assert_eq!(ints, [0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0]);
    assert!(p.max_violation(&bnb.x) < eps);
    assert!(
        a <= 1.0 + 1e-6 && a >= floor - 1e-9,
        "{a} outside [{floor}, 1]"
    );
    assert!(bnb.bound.unwrap() <= 1.0 + 1e-6);
    // The loosened program's optimum (enumeration) is the closed form's, to its accuracy.
    let loose = Enumerate::default()
        .solve(&loosened(&p, eps), &exact())
        .unwrap();
    let lo = loose.objective.unwrap();
    assert!((lo - floor).abs() < 1e-6, "{lo} vs {floor}");
    let all = Enumerate::default().solve(&p, &exact()).unwrap();
    agree(&p, &bnb, &all).unwrap();
}

/// What the property test shrank a root-cuts failure to (found without cuts as well): `x0`
/// continuous, `z0, z1` binary, two idle integers; `-x0 - 3/2 <= 0` and
/// `||(2 x0 - 1, x0 - 3)|| <= 3 - 2 x0`. By hand the cone says `(x0 + 1)^2 <= 0`, so
/// `x0 = -1`, and the objective `(x0 + z0 - 1)^2` is 1 at `z0 = 1` (4 at `z0 = 0`): the
/// optimum is 1. The relaxation has no interior, so Clarabel may stop short of full
/// accuracy: enumeration says `AlmostOptimal`. A point `x0 = -1 + d` violates the cone by
/// `sqrt(A^2 + d^2) - A` with `A = 5 - 2 d`, at most `eps` when
/// `d <= -2 eps + sqrt(5 eps^2 + 10 eps)`, where the objective is `(1 - d)^2`.
#[test]
fn a_cone_without_interior_is_optimal_within_the_tolerance() {
    let f = |coefs: [i8; 5], constant| Form {
        coefs: coefs.to_vec(),
        constant,
    };
    let s = Spec {
        continuous: 1,
        binaries: 2,
        integers: vec![(0, 2), (0, 3)],
        rows: vec![(f([-1, 0, 0, 0, 0], -3), 0)],
        cones: vec![(
            f([-2, 0, 0, 0, 0], 3),
            vec![f([2, 0, 0, 0, 0], -1), f([1, 0, 0, 0, 0], -3)],
        )],
        linear: vec![0; 5],
        squares: vec![f([1, 1, 0, 0, 0], -1), f([0; 5], 0)],
        maximize: false,
    };
    let p = build(&s);
    let eps: f64 = 1e-6;
    let d = -2.0 * eps + (5.0 * eps * eps + 10.0 * eps).sqrt();
    let floor = (1.0 - d).powi(2);
    let bnb = BranchAndBound::new().solve(&p, &exact()).unwrap();
    assert!(matches!(
        bnb.status,
        Status::Optimal | Status::AlmostOptimal
    ));
    let a = bnb.objective.unwrap();
    assert_eq!(bnb.x[1], 1.0);
    assert!(p.max_violation(&bnb.x) < eps);
    assert!(
        a <= 1.0 + 1e-6 && a >= floor - 1e-9,
        "{a} outside [{floor}, 1]"
    );
    assert!(bnb.bound.unwrap() <= 1.0 + 1e-6);
    let all = Enumerate::default().solve(&p, &exact()).unwrap();
    agree(&p, &bnb, &all).unwrap();
}

fn config(cases: u32, seed: u64) -> Config {
    Config {
        cases,
        rng_seed: RngSeed::Fixed(seed),
        max_shrink_iters: 2000,
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(
            "proptest-regressions/bnb_vs_enumerate.txt",
        ))),
        ..Config::default()
    }
}

proptest! {
    #![proptest_config(config(2500, 0x5eed_b4b0))]
    /// Up to 6 binaries and 2 general integers (at most 1024 assignments).
    #[test]
    fn bnb_equals_enumeration_small(s in spec(6, 2)) {
        check_case(&s)?;
    }
}

proptest! {
    #![proptest_config(config(600, 0x5eed_0010))]
    /// Up to 10 binaries and 2 general integers (at most 16384 assignments): slow, run with
    /// `cargo test -- --ignored`.
    #[test]
    #[ignore]
    fn bnb_equals_enumeration_large(s in spec(10, 2)) {
        check_case(&s)?;
    }
}

/// The statuses the small property test meets, so the suite is known to cover infeasible
/// programs as well as optimal ones (counted over the same seeded cases).
#[test]
fn random_cases_include_infeasible_ones() {
    use proptest::strategy::ValueTree;
    let mut runner = proptest::test_runner::TestRunner::new(config(200, 0x5eed_b4b0));
    let (mut optimal, mut infeasible) = (0, 0);
    for _ in 0..200 {
        let s = spec(6, 2).new_tree(&mut runner).unwrap().current();
        match Enumerate::default()
            .solve(&build(&s), &exact())
            .unwrap()
            .status
        {
            Status::Optimal => optimal += 1,
            Status::Infeasible => infeasible += 1,
            other => panic!("unexpected {other}"),
        }
    }
    assert!(
        optimal >= 50 && infeasible >= 10,
        "{optimal} optimal, {infeasible} infeasible"
    );
}

/// A strongly correlated 0-1 knapsack (values = weights + 10) of 36 items with an SOC on a
/// continuous slack: hard for branch and bound without cuts (thousands of nodes).
fn hard_knapsack() -> ConeProgram {
    let mut m = Model::new();
    let z = m.add_binary_vector("z", 36).unwrap();
    let w: Vec<f64> = (0..36)
        .map(|i| f64::from((i * 37 + 11) % 50 + 20))
        .collect();
    let cap = 0.5 * w.iter().sum::<f64>() + 0.5;
    let weight: AffExpr = z.iter().zip(&w).map(|(&zi, &wi)| wi * zi).sum();
    let value: AffExpr = z.iter().zip(&w).map(|(&zi, &wi)| (wi + 10.0) * zi).sum();
    let t = m.add_bounded("t", 0.0, 5.0).unwrap();
    m.add(weight.leq(cap)).unwrap();
    m.add(norm2(vec![AffExpr::from(z[0]) + z[1], AffExpr::from(z[2]) - 0.5]).leq(t))
        .unwrap();
    m.maximize(value - t);
    m.compile().unwrap()
}

#[test]
fn time_limit_returns_the_incumbent_bound_and_gap() {
    let p = hard_knapsack();
    let o = SolveOptions {
        time_limit: Some(0.2),
        ..exact()
    };
    let start = Instant::now();
    let sol = BranchAndBound::new().solve(&p, &o).unwrap();
    let elapsed = start.elapsed().as_secs_f64();
    assert_eq!(sol.status, Status::TimeLimit);
    assert!(elapsed < 0.2 + 1.0, "took {elapsed} s");
    let (obj, bound) = (sol.objective.unwrap(), sol.bound.unwrap());
    // Maximisation: the bound lies above the incumbent; the gap is CPLEX's.
    assert!(bound >= obj - 1e-9);
    assert!(p.max_violation(&sol.x) < 1e-6);
    let gap = (obj - bound).abs() / obj.abs().max(1e-10);
    assert!((sol.gap.unwrap() - gap).abs() < 1e-12);
    assert!(sol.gap.unwrap() > 1e-9);
}

#[test]
fn node_limit_returns_the_incumbent_bound_and_gap() {
    let p = hard_knapsack();
    let o = SolveOptions {
        node_limit: Some(40),
        ..exact()
    };
    let sol = BranchAndBound::new().solve(&p, &o).unwrap();
    assert_eq!(sol.status, Status::NodeLimit);
    assert_eq!(sol.stats.nodes, 40);
    let (obj, bound) = (sol.objective.unwrap(), sol.bound.unwrap());
    assert!(bound >= obj - 1e-9);
    assert!(p.max_violation(&sol.x) < 1e-6);
    assert_eq!(sol.gap, Some(mip_gap(obj, bound)));
    // With two threads the limit holds exactly as well.
    let two = BranchAndBound::new()
        .solve(&p, &SolveOptions { threads: 2, ..o })
        .unwrap();
    assert_eq!((two.status, two.stats.nodes), (Status::NodeLimit, 40));
}

#[test]
fn infeasible_programs_are_infeasible_for_both() {
    // k + j = 2.5 has no integer solution; the relaxation is feasible (parity argument).
    let mut m = Model::new();
    let k = m.add_integer("k", -2.0, 3.0).unwrap();
    let j = m.add_integer("j", 0.0, 4.0).unwrap();
    let z = m.add_binary_vector("z", 4).unwrap();
    let x = m.add_bounded("x", -1.0, 1.0).unwrap();
    m.add((2.0 * k + 2.0 * j + 0.0 * x).eq_to(5.0)).unwrap();
    m.add((z.expr().sum() + x).leq(2.0)).unwrap();
    m.minimize(x + k + z[0]);
    let p = m.compile().unwrap();
    let bnb = BranchAndBound::new().solve(&p, &exact()).unwrap();
    let all = Enumerate::default().solve(&p, &exact()).unwrap();
    assert_eq!(
        (bnb.status, all.status),
        (Status::Infeasible, Status::Infeasible)
    );
    assert!(bnb.objective.is_none() && bnb.bound.is_none() && bnb.x.is_empty());
}

/// Points `p_t` (t = 0..T) near given targets, outside the box `[-h, h]^2`: per step one
/// binary per face (`px >= 1`, `px <= -1`, `py >= 1`, `py <= -1`) with Big-M rows
/// (M = 20) and `sum = 1`; consecutive points within `step` of each other when given. The
/// one-hot groups are filled in by hand, with the Big-M rows each binary switches.
fn disjunction(targets: &[(f64, f64)], half: f64, step: Option<f64>) -> ConeProgram {
    let big_m = 20.0;
    let mut m = Model::new();
    let mut faces = Vec::new();
    let mut points = Vec::new();
    for (t, &(cx, cy)) in targets.iter().enumerate() {
        let px = m.add_bounded(&format!("px{t}"), -10.0, 10.0).unwrap();
        let py = m.add_bounded(&format!("py{t}"), -10.0, 10.0).unwrap();
        let z = m.add_binary_vector(&format!("z{t}"), 4).unwrap();
        let outside = [
            (AffExpr::from(px), half),
            (-px, half),
            (AffExpr::from(py), half),
            (-py, half),
        ];
        for (f, (e, h)) in outside.iter().enumerate() {
            // e >= h - M (1 - z_f)
            let label = format!("avoid t{t} f{f}");
            m.add_named(&label, e.geq(*h - big_m + big_m * z[f]))
                .unwrap();
        }
        m.add(z.expr().sum().eq_to(1.0)).unwrap();
        faces.push(z);
        points.push((px, py, cx, cy));
    }
    if let Some(d) = step {
        for w in points.windows(2) {
            let dx = AffExpr::from(w[1].0) - w[0].0;
            let dy = AffExpr::from(w[1].1) - w[0].1;
            m.add(norm2(vec![dx, dy]).leq(d)).unwrap();
        }
    }
    let mut obj = QuadExpr::default();
    for &(px, py, cx, cy) in &points {
        obj = obj + (px - cx).square() + (py - cy).square();
    }
    m.minimize(obj);
    let mut p = m.compile().unwrap();
    p.groups = faces
        .iter()
        .enumerate()
        .map(|(t, z)| OneHotGroup {
            vars: z.iter().map(|v| v.index()).collect(),
            step: Some(t),
            obstacle: Some(0),
            mode: None,
            rows: (0..4)
                .map(|f| {
                    let label = format!("avoid t{t} f{f}");
                    (0..p.m())
                        .filter(|&r| p.statements[p.rows[r].statement].label == label)
                        .collect()
                })
                .collect(),
            ..Default::default()
        })
        .collect();
    // Steps in reverse order in the list, so ordering by step is exercised.
    p.groups.reverse();
    assert!(p.groups.iter().all(|g| g.rows.iter().all(|r| r.len() == 1)));
    p
}

#[test]
fn group_branching_finds_the_hand_computed_optimum() {
    // Uncoupled points: each goes to its nearest face. By hand, the squared distances are
    // min(0.8, 1.2, 0.9, 1.1)^2 = 0.64, min(1.3, 0.7, 0.5, 1.5)^2 = 0.25 and
    // min(0.4, 1.6, 1.7, 0.3)^2 = 0.09: total 0.98.
    let p = disjunction(&[(0.2, 0.1), (-0.3, 0.5), (0.6, -0.7)], 1.0, None);
    for rule in [BranchingRule::Auto, BranchingRule::MostFractional] {
        let sol = BranchAndBound::new()
            .branching(rule)
            .solve(&p, &exact())
            .unwrap();
        assert_eq!(sol.status, Status::Optimal);
        assert!(
            (sol.objective.unwrap() - 0.98).abs() < 1e-6,
            "{rule:?}: {:?}",
            sol.objective
        );
    }
}

#[test]
fn group_branching_variable_branching_enumeration_and_threads_agree() {
    let targets = [(0.2, 0.1), (-0.3, 0.5), (0.6, -0.7), (0.1, 0.3)];
    let p = disjunction(&targets, 1.0, Some(1.2));
    let all = Enumerate::default().solve(&p, &exact()).unwrap();
    assert_eq!(all.status, Status::Optimal);
    let want = all.objective.unwrap();
    let runs = [
        (BranchingRule::Auto, 1),
        (BranchingRule::MostFractional, 1),
        (BranchingRule::Auto, 2),
        (BranchingRule::MostFractional, 2),
    ];
    for (rule, threads) in runs {
        let o = SolveOptions { threads, ..exact() };
        let sol = BranchAndBound::new().branching(rule).solve(&p, &o).unwrap();
        assert_eq!(sol.status, Status::Optimal, "{rule:?}, {threads} threads");
        let got = sol.objective.unwrap();
        assert!(
            (got - want).abs() <= 1e-6 * want.max(1.0),
            "{rule:?}, {threads}: {got} vs {want}"
        );
        assert!(p.max_violation(&sol.x) < 1e-6);
    }
}

proptest! {
    #![proptest_config(config(120, 0x5eed_9a0f))]
    /// Random disjunctions (up to 3 steps of 4 faces, optional step-length cones): group
    /// branching, variable branching and enumeration agree.
    #[test]
    fn group_branching_equals_enumeration(
        targets in prop::collection::vec((-2.5f64..2.5, -2.5f64..2.5), 1..=3),
        half in 0.3f64..1.5,
        step in prop::option::of(0.2f64..2.0),
    ) {
        let p = disjunction(&targets, half, step);
        let all = Enumerate::default().solve(&p, &exact()).unwrap();
        for rule in [BranchingRule::Auto, BranchingRule::MostFractional] {
            let bnb = BranchAndBound::new().branching(rule).solve(&p, &exact()).unwrap();
            agree(&p, &bnb, &all)?;
        }
    }
}

proptest! {
    #![proptest_config(config(300, 0x5eed_77c1))]
    /// Reliability branching with two threads (each batch reads one snapshot of the
    /// pseudo-costs) and the most-fractional rule it replaced agree with enumeration too.
    #[test]
    fn rules_and_threads_equal_enumeration(s in spec(6, 2)) {
        let p = build(&s);
        let all = Enumerate::default().solve(&p, &exact()).unwrap();
        // A reference short of full accuracy judges nothing (seen on a program whose optimum
        // is 0 within 1e-7, where Clarabel stops at reduced accuracy).
        prop_assume!(all.status != Status::AlmostOptimal);
        for (rule, threads) in [(BranchingRule::Auto, 2), (BranchingRule::GroupsMostFractional, 1)] {
            let o = SolveOptions { threads, ..exact() };
            let bnb = BranchAndBound::new().branching(rule).solve(&p, &o).unwrap();
            agree(&p, &bnb, &all)?;
        }
    }
}

/// Pseudo-costs are updated in the order evaluations are applied and a batch reads one
/// snapshot, so a search with two threads is the same search every time, however the threads
/// are scheduled: the same nodes, point and bound on a program that needs many nodes.
#[test]
fn reliability_branching_is_deterministic_with_threads() {
    let p = hard_knapsack();
    let o = SolveOptions {
        node_limit: Some(150),
        threads: 2,
        ..exact()
    };
    let first = BranchAndBound::new().solve(&p, &o).unwrap();
    for _ in 0..2 {
        let again = BranchAndBound::new().solve(&p, &o).unwrap();
        assert_eq!(again.stats.nodes, first.stats.nodes);
        assert_eq!(again.stats.iterations, first.stats.iterations);
        assert_eq!(again.x, first.x);
        assert_eq!(again.bound, first.bound);
    }
}

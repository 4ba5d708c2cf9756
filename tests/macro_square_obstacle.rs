//! The square-obstacle model of the README ("Risk in the paper's terms") and of the macros
//! crate docs avoids the square: solved by branch and bound, the point leaves the unit square
//! [-1, 1]^2 through its right face, at the distance the robust CVaR reformulation gives.
//!
//! Before the faces were oriented `delta = [-n; n'c + h]` (outward normal n), the example used
//! the inside half-planes, every point satisfied one of them, and the solution was the target
//! (0.2, 0.1) inside the square.
//!
//! The expected point, computed by hand (SPEC.md sections 1-2): the target (0.2, 0.1) is
//! nearest the right face (distance 0.8; the top face is 0.9 away), so the optimum keeps
//! p_y = 0.1 and puts p_x on that face's cone row. The face has delta = [-1, 0, o] with o the
//! sampled offset, so the row reads -p_x + mean(o) + (r1 + Gamma sqrt(1 + r2)) sd(o) <= 0:
//!
//! - offsets o_k = 1 + 0.01 ((k mod 7) - 3), k = 0..200: mean 0.9997, sd (divisor N - 1)
//!   0.020022851267097840779;
//! - CVaR at eps = 0.05: Gamma = phi(Phi^-1(0.95)) / 0.05 = 2.0627128075074260193;
//! - beta = 1e-3 split: r1 = sqrt(F^-1_{1,199}(1 - 5e-4) / 200), F quantile
//!   12.524312719331077493, r1 = 0.25024300908647855265; r2 = max |1 - 199 / chi2_199(q)| over
//!   q = 2.5e-4 (136.85702180121501435) and 1 - 2.5e-4 (275.93854739194935588):
//!   0.45407226739924046288;
//! - p_x = 0.9997 + 2.7375635758325800751 * 0.020022851267097840779 = 1.0545138283131202719.
//!
//! The quantiles are mpmath's (40 digits, root-finding on the regularized incomplete beta and
//! gamma functions), not riskcone's.

use riskcone::prelude::*;

/// The optimum, from the closed form above.
const EXPECTED: (f64, f64) = (1.054_513_828_313_120_3, 0.1);

/// The README's square: faces with outward normals (1, 0), (0, 1), (-1, 0), (0, -1), offsets
/// `n'c + h = 1` with sampled noise.
fn square() -> UncertainPolytope {
    let faces = [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)]
        .iter()
        .map(|&(nx, ny)| {
            let s: Vec<[f64; 3]> = (0..200)
                .map(|k| [-nx, -ny, 1.0 + 0.01 * ((k % 7) as f64 - 3.0)])
                .collect();
            FaceDelta::Estimated(EstimatedMode::from_arrays(&s).unwrap())
        })
        .collect();
    UncertainPolytope {
        modes: vec![PolytopeMode { weight: 1.0, faces }],
    }
}

/// The README's chance constraint "stay left of x = 5" (inactive at the optimum).
fn stay_left() -> Delta {
    Delta::Gaussian(
        Gaussian::new(
            dvector![1.0, 0.0, -5.0],
            dmatrix![0.01, 0.0, 0.0; 0.0, 0.01, 0.0; 0.0, 0.0, 0.04],
        )
        .unwrap(),
    )
}

#[test]
fn the_square_is_avoided_through_its_nearest_face() -> Result<(), Box<dyn std::error::Error>> {
    // The builder, as in the README.
    let mut m = Model::new();
    let p = m.add_vector_bounded("p", &dvector![-10.0, -10.0], &dvector![10.0, 10.0])?;
    let q = VecExpr::homogeneous(&p);
    m.add_risk(
        "stay left of x = 5",
        q.clone(),
        stay_left(),
        RiskSpec::chance(0.05),
    )?;
    let event = AvoidEvent {
        obstacle: 0,
        step: 1,
        q,
        polytope: square(),
    };
    m.add_avoid(
        "avoid the square",
        vec![event],
        AvoidSpec::cvar(0.05).robust(MomentBeta::split(1e-3)?),
    )?;
    m.minimize((p.expr() - dvector![0.2, 0.1]).sum_squares());
    let from_builder = m.compile()?;

    // The macro, as in the macros crate docs (with the same chance constraint).
    let obstacles = [square()];
    let delta = stay_left();
    let planner = riskcone::model! {
        var p[2] in [-10, 10];
        risk "stay left of x = 5" with chance(eps = 0.05) { q = [p[0], p[1], 1], delta = delta.clone() };
        avoid "avoid the square" with cvar(eps = 0.05), robust(beta = 1e-3)
            for j in 0..1, t in 1..2 {
                q = [p[0], p[1], 1],
                polytope = obstacles[j]
            };
        minimize (p[0] - 0.2)^2 + (p[1] - 0.1)^2;
    }?;
    let from_macro = planner.model.compile()?;
    assert_eq!(from_macro, from_builder);

    let sol = BranchAndBound::new().solve(&from_builder, &SolveOptions::default())?;
    assert_eq!(sol.status, Status::Optimal);
    let (px, py) = (sol.value(p[0]), sol.value(p[1]));
    let outside = px.abs() >= 1.0 || py.abs() >= 1.0;
    assert!(outside, "p = ({px}, {py}) is inside the square");
    assert!(
        (px - EXPECTED.0).abs() < 1e-6 && (py - EXPECTED.1).abs() < 1e-6,
        "p = ({px}, {py}), expected {EXPECTED:?}"
    );
    let cost = (EXPECTED.0 - 0.2).powi(2);
    let objective = sol.objective.expect("an optimal solution has an objective");
    assert!((objective - cost).abs() < 1e-6, "{objective} vs {cost}");
    Ok(())
}

/// `disjunction = hull` in `model!` is `AvoidSpec::disjunction(Disjunction::Hull)` in the
/// builder, for a joint budget and for `avoid each`; the hull program is a different program
/// (copies of `p` per face) with the same optimum, the closed form above.
#[test]
fn the_hull_clause_is_the_builders_hull_with_the_same_optimum(
) -> Result<(), Box<dyn std::error::Error>> {
    let obstacles = [square()];
    let builder = |spec: AvoidSpec| -> Result<(ConeProgram, VarVec), ModelError> {
        let mut m = Model::new();
        let p = m.add_vector_bounded("p", &dvector![-10.0, -10.0], &dvector![10.0, 10.0])?;
        let event = AvoidEvent {
            obstacle: 0,
            step: 1,
            q: VecExpr::homogeneous(&p),
            polytope: square(),
        };
        m.add_avoid("square", vec![event], spec)?;
        m.minimize((p.expr() - dvector![0.2, 0.1]).sum_squares());
        Ok((m.compile()?, p))
    };
    let spec = AvoidSpec::cvar(0.05).robust(MomentBeta::split(1e-3)?);
    let (hull, p) = builder(spec.clone().disjunction(Disjunction::Hull))?;
    let (big_m, _) = builder(spec.clone())?;

    let joint = riskcone::model! {
        var p[2] in [-10, 10];
        avoid "square" with cvar(eps = 0.05), robust(beta = 1e-3), disjunction = hull
            for j in 0..1, t in 1..2 {
                q = [p[0], p[1], 1],
                polytope = obstacles[j]
            };
        minimize (p[0] - 0.2)^2 + (p[1] - 0.1)^2;
    }?;
    assert_eq!(joint.model.compile()?, hull);

    // `avoid each` with one event is the same statement; an expression of type Disjunction
    // is accepted too.
    let chosen = Disjunction::Hull;
    let each = riskcone::model! {
        var p[2] in [-10, 10];
        avoid each "square" with cvar(eps = 0.05), robust(beta = 1e-3), disjunction = chosen
            for j in 0..1, t in 1..2 {
                q = [p[0], p[1], 1],
                polytope = obstacles[j]
            };
        minimize (p[0] - 0.2)^2 + (p[1] - 0.1)^2;
    }?;
    assert_eq!(each.model.compile()?, hull);

    // `disjunction = big_m` is the default program.
    let explicit_big_m = riskcone::model! {
        var p[2] in [-10, 10];
        avoid "square" with cvar(eps = 0.05), robust(beta = 1e-3), disjunction = big_m
            for j in 0..1, t in 1..2 {
                q = [p[0], p[1], 1],
                polytope = obstacles[j]
            };
        minimize (p[0] - 0.2)^2 + (p[1] - 0.1)^2;
    }?;
    assert_eq!(explicit_big_m.model.compile()?, big_m);

    assert_ne!(hull, big_m);
    assert!(hull
        .groups
        .iter()
        .all(|g| g.disjunction == Disjunction::Hull));
    assert!(hull.n > big_m.n);
    let sol = BranchAndBound::new().solve(&hull, &SolveOptions::default())?;
    assert_eq!(sol.status, Status::Optimal);
    let (px, py) = (sol.value(p[0]), sol.value(p[1]));
    assert!(
        (px - EXPECTED.0).abs() < 1e-6 && (py - EXPECTED.1).abs() < 1e-6,
        "p = ({px}, {py}), expected {EXPECTED:?}"
    );
    Ok(())
}

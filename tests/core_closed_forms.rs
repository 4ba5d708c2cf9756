//! Convex programs with optima known in closed form, solved end to end (builder, compiler,
//! Clarabel). Reference values are computed here from the closed forms with nalgebra, never
//! from riskcone's own output.

use nalgebra::{dmatrix, dvector, DMatrix, DVector};
use riskcone::prelude::*;

fn solve(m: &Model) -> Solution {
    let program = m.compile().expect("compiles");
    Clarabel
        .solve(&program, &SolveOptions::default())
        .expect("solve runs")
}

#[test]
fn least_norm_point_on_a_hyperplane() {
    // min ||x||^2 s.t. a'x = beta  has  x* = a beta / ||a||^2.
    let a = dvector![1.0, -2.0, 3.0, 0.5];
    let beta = 2.5;
    let mut m = Model::new();
    let x = m.add_vector("x", 4).unwrap();
    m.add(x.expr().dot(&a).eq_to(beta)).unwrap();
    m.minimize(x.expr().sum_squares());
    let sol = solve(&m);
    assert_eq!(sol.status, Status::Optimal);
    let expected = &a * (beta / a.norm_squared());
    let got = sol.eval_vec(&x.expr());
    assert!((got - &expected).norm() < 1e-6, "x = {expected}");
    let opt = beta * beta / a.norm_squared();
    assert!((sol.objective.unwrap() - opt).abs() < 1e-6);
}

#[test]
fn projection_onto_the_second_order_cone() {
    // Projection of (t0, v0) with |t0| < ||v0|| onto {||v|| <= t}:
    // ((||v0|| + t0) / 2) * (1, v0 / ||v0||).
    let t0 = 0.5;
    let v0 = dvector![3.0, -4.0];
    let mut m = Model::new();
    let t = m.add_var("t").unwrap();
    let v = m.add_vector("v", 2).unwrap();
    m.add(norm2(&v).leq(t)).unwrap();
    m.minimize((t - t0).square() + (&v - &v0).sum_squares());
    let sol = solve(&m);
    assert_eq!(sol.status, Status::Optimal);
    let k = (v0.norm() + t0) / 2.0;
    assert!((sol.value(t) - k).abs() < 1e-6);
    let vexp = &v0 * (k / v0.norm());
    assert!((sol.eval_vec(&v.expr()) - vexp).norm() < 1e-6);
}

#[test]
fn minimum_energy_double_integrator_transfer() {
    // x_{t+1} = A x_t + B u_t from x0 to xf in T steps, min sum u_t^2. With the
    // controllability matrix C = [A^{T-1}B, ..., AB, B] and the Gramian W = C C', the optimum
    // is d' W^{-1} d with d = xf - A^T x0, and u = C' W^{-1} d.
    let dt = 0.5;
    let a = dmatrix![1.0, dt; 0.0, 1.0];
    let b = dmatrix![dt * dt / 2.0; dt];
    let x0 = dvector![0.0, 1.0];
    let xf = dvector![10.0, 0.0];
    let horizon = 8;
    let mut ctrb = DMatrix::zeros(2, horizon);
    let mut ak = DMatrix::identity(2, 2);
    for k in (0..horizon).rev() {
        ctrb.set_column(k, &(&ak * &b).column(0));
        ak = &a * ak;
    }
    let d = &xf - &ak * &x0;
    let w = &ctrb * ctrb.transpose();
    let winv_d = w.clone().lu().solve(&d).unwrap();
    let energy = d.dot(&winv_d);
    let u_expected: DVector<f64> = ctrb.transpose() * winv_d;

    let mut m = Model::new();
    let dynamics = Dynamics::lti(a, b).unwrap();
    let traj = m.add_dynamics("x", "u", &dynamics, &x0, horizon).unwrap();
    m.add(traj.x(horizon).eq_to(&xf)).unwrap();
    m.minimize(
        traj.inputs()
            .iter()
            .map(|u| u.expr().sum_squares())
            .sum::<QuadExpr>(),
    );
    let sol = solve(&m);
    assert_eq!(sol.status, Status::Optimal);
    assert!((sol.objective.unwrap() - energy).abs() < 1e-6 * energy.max(1.0));
    for t in 0..horizon {
        assert!((sol.value(traj.u(t)[0]) - u_expected[t]).abs() < 1e-6);
    }
    assert!((sol.eval_vec(traj.x(horizon)) - xf).norm() < 1e-6);
}

#[test]
fn maximisation_reports_the_users_objective() {
    // max -(x-2)^2 + 1 over x in [0, 1]: x = 1, value 0.
    let mut m = Model::new();
    let x = m.add_bounded("x", 0.0, 1.0).unwrap();
    m.maximize(1.0 - (x - 2.0).square());
    let sol = solve(&m);
    assert_eq!(sol.status, Status::Optimal);
    assert!((sol.value(x) - 1.0).abs() < 1e-6);
    assert!(sol.objective.unwrap().abs() < 1e-6);
}

#[test]
fn infeasible_and_unbounded_programs_get_their_statuses() {
    let mut m = Model::new();
    let x = m.add_var("x").unwrap();
    m.add(x.geq(1.0)).unwrap();
    m.add(x.leq(0.0)).unwrap();
    m.minimize(x);
    assert_eq!(solve(&m).status, Status::Infeasible);

    let mut m = Model::new();
    let x = m.add_var("x").unwrap();
    m.add(x.leq(0.0)).unwrap();
    m.minimize(x);
    let sol = solve(&m);
    assert_eq!(sol.status, Status::Unbounded);
    assert!(sol.objective.is_none());
}

#[test]
fn integers_are_refused_by_clarabel_unless_relaxed() {
    let mut m = Model::new();
    let z = m.add_binary("z").unwrap();
    let x = m.add_bounded("x", 0.0, 1.0).unwrap();
    m.add((x - z * 0.5).geq(0.25)).unwrap();
    m.minimize(x + z);
    let p = m.compile().unwrap();
    let err = Clarabel.solve(&p, &SolveOptions::default()).unwrap_err();
    assert!(err.to_string().contains("1 integer variables"), "{err}");
    let relaxed = SolveOptions {
        relax_integers: true,
        ..SolveOptions::default()
    };
    let sol = Clarabel.solve(&p, &relaxed).unwrap();
    // The relaxation's optimum: z = 0, x = 0.25.
    assert!((sol.objective.unwrap() - 0.25).abs() < 1e-6);
}

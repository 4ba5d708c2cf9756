//! The cone-program IR: provenance of every row, the readable listing, the JSON round trip,
//! and typed errors for bad input.

use nalgebra::{dmatrix, dvector};
use riskcone::dsl::StatementKind;
use riskcone::prelude::*;

fn planning_model() -> (Model, Trajectory) {
    let mut m = Model::new();
    let dt = 0.5;
    let a = dmatrix![1.0, 0.0, dt, 0.0; 0.0, 1.0, 0.0, dt; 0.0, 0.0, 1.0, 0.0; 0.0, 0.0, 0.0, 1.0];
    let b = dmatrix![dt * dt / 2.0, 0.0; 0.0, dt * dt / 2.0; dt, 0.0; 0.0, dt];
    let dynamics = Dynamics::lti(a, b).unwrap();
    let traj = m
        .add_dynamics("x", "u", &dynamics, &dvector![0.0, 0.0, 0.0, 0.0], 4)
        .unwrap();
    for t in 0..4 {
        m.add_named(
            &format!("input box {t}"),
            Constraint::boxed(
                &traj.u(t).expr(),
                &dvector![-2.0, -2.0],
                &dvector![2.0, 2.0],
            )
            .unwrap(),
        )
        .unwrap();
        m.add_named(
            &format!("speed {t}"),
            norm2(traj.x(t + 1).slice(2..4)).leq(5.0),
        )
        .unwrap();
    }
    let k = m.add_integer("k", 0.0, 3.0).unwrap();
    m.add_named("k couples", (&traj.x(4)[0] - k).leq(0.0))
        .unwrap();
    m.minimize(traj.x(4)[1].square() - &traj.x(4)[0] + k * 0.1);
    (m, traj)
}

#[test]
fn every_row_has_provenance_naming_its_statement() {
    let (m, _) = planning_model();
    let p = m.compile().unwrap();
    p.check().unwrap();
    assert_eq!(p.rows.len(), p.m());
    for (r, o) in p.rows.iter().enumerate() {
        assert!(o.statement < p.statements.len(), "row {r}");
    }
    // Dynamics rows carry their step; 4 steps x 4 states = 16 equality rows.
    let dyn_rows: Vec<_> = p
        .rows
        .iter()
        .filter(|o| p.statements[o.statement].kind == StatementKind::Dynamics)
        .collect();
    assert_eq!(dyn_rows.len(), 16);
    assert!(dyn_rows.iter().all(|o| o.tags.step.is_some()));
    assert_eq!(p.cones[0], Cone::Zero(16));
    // Integer k has both bound rows.
    let k = p.variables.iter().position(|v| v.name == "k").unwrap();
    assert_eq!(p.integers, vec![k]);
    assert!(p.bound_rows[k].lower.is_some() && p.bound_rows[k].upper.is_some());
    // The listing names statements and variables.
    let text = p.to_string();
    assert!(text.contains("'speed 2'"), "{text}");
    assert!(text.contains("x[4][1]^2"), "{text}");
    assert!(text.contains("integers: k"), "{text}");
}

#[test]
fn json_round_trip_is_exact() {
    let (m, _) = planning_model();
    let p = m.compile().unwrap();
    let json = serde_json::to_string(&p).unwrap();
    let back: ConeProgram = serde_json::from_str(&json).unwrap();
    assert_eq!(p, back);
    // Infinite variable bounds survive too.
    assert!(back.variables.iter().any(|v| v.lower == f64::NEG_INFINITY));
}

#[test]
fn bad_input_gets_typed_errors() {
    let mut m = Model::new();
    let x = m.add_vector("x", 2).unwrap();
    // Non-PSD quadratic form.
    assert!(matches!(
        QuadExpr::quad_form(&x.expr(), &dmatrix![1.0, 2.0; 2.0, 1.0]),
        Err(ModelError::NotPsd { .. })
    ));
    // Nonconvex objective: maximising a convex quadratic.
    m.maximize(x.expr().sum_squares());
    assert!(matches!(m.compile(), Err(ModelError::NotConvex { .. })));
    // NaN data and mismatched dimensions.
    assert!(matches!(
        Constraint::polytope(&dmatrix![1.0, f64::NAN], &x.expr(), &dvector![1.0])
            .and_then(|c| m.add(c)),
        Err(ModelError::NonFinite { .. })
    ));
    assert!(matches!(
        Constraint::polytope(&dmatrix![1.0, 1.0, 1.0], &x.expr(), &dvector![1.0]),
        Err(ModelError::DimensionMismatch { .. })
    ));
    assert!(matches!(
        Constraint::boxed(&x.expr(), &dvector![0.0], &dvector![1.0, 1.0]),
        Err(ModelError::DimensionMismatch { .. })
    ));
    // Empty horizon and an unknown handle from another model.
    let d = Dynamics::lti(dmatrix![1.0], dmatrix![1.0]).unwrap();
    assert!(matches!(
        m.add_dynamics("s", "v", &d, &dvector![0.0], 0),
        Err(ModelError::EmptyHorizon { .. })
    ));
    let mut other = Model::new();
    let y = other.add_var("y").unwrap();
    assert!(matches!(
        m.add((x[0] + y).leq(1.0)),
        Err(ModelError::ForeignVariable { .. })
    ));
    other.minimize(x[0]);
    assert!(matches!(
        other.compile(),
        Err(ModelError::ForeignVariable { .. })
    ));
}

//! A convex planning problem with the builder: a planar double integrator drives forward for
//! 8 steps under input and speed limits. Prints the compiled cone program and the plan.
//!
//! `cargo run --release --example double_integrator`

use nalgebra::{dmatrix, dvector};
use riskcone::prelude::*;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dt = 0.5;
    let a = dmatrix![1.0, 0.0, dt, 0.0; 0.0, 1.0, 0.0, dt; 0.0, 0.0, 1.0, 0.0; 0.0, 0.0, 0.0, 1.0];
    let b = dmatrix![dt * dt / 2.0, 0.0; 0.0, dt * dt / 2.0; dt, 0.0; 0.0, dt];
    let mut m = Model::new();
    let traj = m.add_dynamics(
        "x",
        "u",
        &Dynamics::lti(a, b)?,
        &dvector![0.0, 0.0, 0.0, 0.0],
        8,
    )?;
    for t in 0..8 {
        m.add_named(
            &format!("input limits {t}"),
            Constraint::boxed(
                &traj.u(t).expr(),
                &dvector![-2.0, -2.0],
                &dvector![2.0, 2.0],
            )?,
        )?;
        m.add_named(
            &format!("speed limit {t}"),
            norm2(traj.x(t + 1).slice(2..4)).leq(5.0),
        )?;
    }
    // The paper's objective: reach far along x, end centred and slow.
    let xt = traj.x(8);
    m.minimize(xt[1].square() + xt[2].square() + xt[3].square() - &xt[0]);
    let program = m.compile()?;
    println!("{program}");
    let sol = Clarabel.solve(&program, &SolveOptions::default())?;
    println!(
        "status {}, objective {:.6}",
        sol.status,
        sol.objective.unwrap_or(f64::NAN)
    );
    for t in 0..=8 {
        let x = sol.eval_vec(traj.x(t));
        println!(
            "t = {t}: p = ({:.3}, {:.3}), v = ({:.3}, {:.3})",
            x[0], x[1], x[2], x[3]
        );
    }
    Ok(())
}

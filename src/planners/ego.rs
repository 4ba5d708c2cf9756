//! The ego's part of every planner: the scene's double integrator in the ego frame, the authors'
//! diamond limits on velocity and input, and the objective `py_T^2 + vx_T^2 + vy_T^2 - px_T`.

use nalgebra::{DMatrix, DVector};
use riskcone_dsl::{Constraint, Dynamics, Model, QuadExpr, Trajectory};

use super::PlannerError;
use crate::scene::{CoupledLimits, Scene};

/// The four rows `H v <= h` of the authors' diamond on a 2-vector `v = (v_x, v_y)` with slope
/// `s`, bound `b` and offset `o` (the scene's `coupled_limits.about`):
/// `v_y - s v_x <= -o`, `-v_y + s v_x <= b`, `v_y + s v_x <= b`, `-v_y - s v_x <= -o`.
pub fn diamond(slope: f64, bound: f64, offset: f64) -> (DMatrix<f64>, DVector<f64>) {
    let h_mat =
        DMatrix::from_row_slice(4, 2, &[-slope, 1.0, slope, -1.0, slope, 1.0, -slope, -1.0]);
    let h = DVector::from_row_slice(&[-offset, bound, bound, -offset]);
    (h_mat, h)
}

/// The velocity diamond (`c1, c2, c3`) and the input diamond (`t1, t2, t3`).
pub fn limits(cl: &CoupledLimits) -> [(DMatrix<f64>, DVector<f64>); 2] {
    [diamond(cl.c1, cl.c2, cl.c3), diamond(cl.t1, cl.t2, cl.t3)]
}

/// Adds the ego's dynamics (state `(px, py, vx, vy)` in the ego frame, from `(0, 0, v0, 0)`),
/// the diamond limits on the velocity of `x_1..x_T` and on the inputs `u_0..u_{T-1}`, and the
/// objective. Returns the trajectory handles.
///
/// Errors: dynamics that are not 4 states by 2 inputs (the planners read positions and
/// velocities by index), a model error.
pub fn add_ego(model: &mut Model, scene: &Scene) -> Result<Trajectory, PlannerError> {
    add_ego_from(model, scene, &initial_state(scene))
}

/// The scene's initial ego state `(0, 0, v0, 0)` in the ego frame.
pub fn initial_state(scene: &Scene) -> [f64; 4] {
    [0.0, 0.0, scene.ego.v0, 0.0]
}

/// The scene's `A` (4 x 4) and `B` (4 x 2) as matrices, state `(px, py, vx, vy)`, input
/// `(ux, uy)`.
///
/// Errors: dynamics of another shape.
pub fn dynamics_matrices(scene: &Scene) -> Result<(DMatrix<f64>, DMatrix<f64>), PlannerError> {
    let d = &scene.dynamics;
    if d.a.len() != 4
        || d.a.iter().any(|r| r.len() != 4)
        || d.b.len() != 4
        || d.b.iter().any(|r| r.len() != 2)
    {
        return Err(PlannerError::Dynamics(format!(
            "expected A 4 x 4 and B 4 x 2 (state px, py, vx, vy; input ux, uy), got A {} rows, \
             B {} x {}",
            d.a.len(),
            d.b.len(),
            d.b.first().map_or(0, Vec::len)
        )));
    }
    Ok((
        DMatrix::from_fn(4, 4, |r, c| d.a[r][c]),
        DMatrix::from_fn(4, 2, |r, c| d.b[r][c]),
    ))
}

/// [`add_ego`] from the ego-frame state `x0 = (px, py, vx, vy)` instead of the scene's start
/// (for receding-horizon planning, where the ego has moved on).
///
/// Errors: as [`add_ego`], and a non-finite `x0`.
pub fn add_ego_from(
    model: &mut Model,
    scene: &Scene,
    x0: &[f64; 4],
) -> Result<Trajectory, PlannerError> {
    let (a, b) = dynamics_matrices(scene)?;
    let dynamics = Dynamics::lti(a, b)?;
    let x0 = DVector::from_row_slice(x0);
    let traj = model.add_dynamics("x", "u", &dynamics, &x0, scene.horizon)?;
    let [(hv, hvb), (hu, hub)] = limits(&scene.coupled_limits);
    for t in 1..=scene.horizon {
        let v = traj.x(t).slice(2..4);
        model.add_named(
            &format!("velocity diamond t={t}"),
            Constraint::polytope(&hv, &v, &hvb)?,
        )?;
    }
    for t in 0..scene.horizon {
        model.add_named(
            &format!("input diamond t={t}"),
            Constraint::polytope(&hu, &traj.u(t).expr(), &hub)?,
        )?;
    }
    let xt = traj.x(scene.horizon);
    let objective: QuadExpr = xt[1].square() + xt[2].square() + xt[3].square() - &xt[0];
    model.minimize(objective);
    Ok(traj)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    #[test]
    fn diamond_rows_match_the_scene_text() {
        // Scene 1's velocity limits: c1 = 0.5, c2 = 100/9, c3 = 0. The text's four rows
        // at v = (vx, vy): vy - 0.5 vx <= 0, -vy + 0.5 vx <= c2, vy + 0.5 vx <= c2,
        // -vy - 0.5 vx <= 0. (4, 1) satisfies all; (4, 3) breaks the first; (30, 0) the third.
        let (h, b) = diamond(0.5, 100.0 / 9.0, 0.0);
        let inside = |v: Vector2<f64>| (0..4).all(|i| h[(i, 0)] * v.x + h[(i, 1)] * v.y <= b[i]);
        assert!(inside(Vector2::new(4.0, 1.0)));
        assert!(!inside(Vector2::new(4.0, 3.0)));
        assert!(!inside(Vector2::new(30.0, 0.0)));
        assert!(!inside(Vector2::new(-1.0, 0.0)));
        // Row by row against the text at v = (2, 7): 7 - 1, -7 + 1, 7 + 1, -7 - 1.
        let v = Vector2::new(2.0, 7.0);
        let rows: Vec<f64> = (0..4).map(|i| h[(i, 0)] * v.x + h[(i, 1)] * v.y).collect();
        assert_eq!(rows, vec![6.0, -6.0, 8.0, -8.0]);
        assert_eq!(b.as_slice(), &[0.0, 100.0 / 9.0, 100.0 / 9.0, 0.0]);
    }
}

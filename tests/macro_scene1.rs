//! The paper's scene-1 MTA planner written with `model!` compiles to the same `ConeProgram`
//! (`==`) as the planner the library builds with the builder (`riskcone::planners::build`).
//! The face polytopes (moments estimated from the 14000 samples) are taken from the builder's
//! own statement, so this checks the macro's statements, not the estimation twice.
//! Needs the scene-1 data (`RISKCONE_SCENE1`, default `../shared/data/lcss_scene1.json`):
//! passes with a note when absent, fails when absent under `CI=true`.

use nalgebra::DVector;
use riskcone::dsl::compile::simplex::SimplexBounds;
use riskcone::dsl::risk::{RiskStatement, UncertainPolytope};
use riskcone::dsl::StatementBody;
use riskcone::planners::ego::limits;
use riskcone::planners::{Method, Planner};
use riskcone::scene::Scene;

#[test]
fn scene1_mta_with_the_macro_equals_the_builder() -> Result<(), Box<dyn std::error::Error>> {
    let path = Scene::scene1_path();
    let scene = match Scene::load(&path) {
        Ok(s) => s,
        Err(e) if std::env::var("CI").as_deref() != Ok("true") => {
            eprintln!("note: scene-1 data not available ({e}); test skipped");
            return Ok(());
        }
        Err(e) => return Err(format!("scene-1 data required under CI: {e}").into()),
    };
    let built = Planner::builder(&scene, Method::Mta).build()?;

    // The builder's data: polytopes per (obstacle, step), the q map, the limits.
    let horizon = scene.horizon;
    let mut polytopes: Vec<Vec<UncertainPolytope>> = Vec::new();
    for st in built.model.statements() {
        if let StatementBody::Risk(r) = &st.body {
            if let RiskStatement::Avoid { events, .. } = &**r {
                for e in events {
                    if e.obstacle >= polytopes.len() {
                        polytopes.resize(e.obstacle + 1, vec![]);
                    }
                    let per = &mut polytopes[e.obstacle];
                    if per.is_empty() {
                        // index by step: slot 0 unused
                        per.push(e.polytope.clone());
                    }
                    per.push(e.polytope.clone());
                }
            }
        }
    }
    let (frame, ego) = (scene.start_frame(), scene.ego_frame());
    let r = frame.rotation.transpose() * ego.rotation;
    let o = frame.rotation.transpose() * (ego.origin - frame.origin);
    let (r00, r01, r10, r11, ox, oy) = (r[(0, 0)], r[(0, 1)], r[(1, 0)], r[(1, 1)], o.x, o.y);
    let d = &scene.dynamics;
    let a = nalgebra::DMatrix::from_fn(4, 4, |i, j| d.a[i][j]);
    let b = nalgebra::DMatrix::from_fn(4, 2, |i, j| d.b[i][j]);
    let x0 = DVector::from_row_slice(&[0.0, 0.0, scene.ego.v0, 0.0]);
    let [(hv, hvb), (hu, hub)] = limits(&scene.coupled_limits);
    let eps = scene.risk.epsilon;
    let big_m = scene.risk.big_m;
    let n_obstacles = polytopes.len();

    let planner = riskcone::model! {
        horizon T = horizon;
        state x[4] = x0;
        input u[2];
        dynamics x[t+1] == a * x[t] + b * u[t];
        for t in 1..=T {
            constraint format!("velocity diamond t={t}"): hv * x[t][2..4] <= hvb;
        }
        for t in 0..T {
            constraint format!("input diamond t={t}"): hu * u[t] <= hub;
        }
        avoid "avoid (MTA)" with chance(eps = eps), big_m = tightest(big_m)
            for j in 0..n_obstacles, t in 1..=T {
                q = [r00 * x[t][0] + r01 * x[t][1] + ox, r10 * x[t][0] + r11 * x[t][1] + oy, 1],
                polytope = polytopes[j][t]
            };
        minimize x[T][1]^2 + x[T][2]^2 + x[T][3]^2 - x[T][0];
    }?;
    let program = planner.model.compile_with(&SimplexBounds)?;
    assert_eq!(program.num_binaries(), built.program.num_binaries());
    assert_eq!(program, built.program);
    Ok(())
}

//! The avoidance events of the planners: for every other vehicle `j` and step `t = 1..T`, the
//! uncertain polytope of its four faces, one [`PolytopeMode`] per predicted mode.
//!
//! - Chance and CVaR planners: per mode, the samples of `delta_i = (-a_i, -b_i + safe_radius)`
//!   of each face ([`delta_samples`] in the chosen convention and frame), their moments
//!   estimated ([`EstimatedMode`]); the unimodal variant pools the modes' samples first.
//! - Scenario: per mode the box of Ahn et al. ([`ScenarioBox`]) holding every sampled true
//!   footprint, as deterministic faces (a Gaussian with zero covariance).

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use riskcone_dsl::planning::{delta_samples, Frame, Pose, ScenarioBox};
use riskcone_dsl::risk::{AvoidEvent, FaceDelta, PolytopeMode, UncertainPolytope};
use riskcone_dsl::uncertainty::{EstimatedMode, Gaussian};
use riskcone_dsl::VecExpr;

use super::{Method, PlannerError, PlannerOptions};
use crate::scene::Scene;

/// The sampled poses of obstacle `j` at step `t`, one entry per mode with its weight; a single
/// entry of weight 1 holding every sample when `unimodal`.
pub fn mode_poses(
    scene: &Scene,
    j: usize,
    t: usize,
    unimodal: bool,
) -> Result<Vec<(f64, Vec<Pose>)>, PlannerError> {
    let n_modes = scene.obstacles[j].modes.len();
    let mut modes = Vec::with_capacity(n_modes);
    for k in 0..n_modes {
        modes.push((scene.obstacles[j].modes[k].weight, scene.poses(j, k, t)?));
    }
    if unimodal && modes.len() > 1 {
        let pooled: Vec<Pose> = modes.into_iter().flat_map(|(_, p)| p).collect();
        return Ok(vec![(1.0, pooled)]);
    }
    Ok(modes)
}

/// The four faces of one mode of a chance or CVaR planner: moments of the `delta` samples.
fn estimated_faces(
    scene: &Scene,
    poses: &[Pose],
    options: &PlannerOptions,
    frame: &Frame,
) -> Result<Vec<FaceDelta>, PlannerError> {
    let deltas = delta_samples(
        &scene.other_vehicle_rectangle(),
        poses,
        options.faces,
        scene.ego.safe_radius,
        frame,
    )?;
    deltas
        .iter()
        .map(|face| {
            let arrays: Vec<[f64; 3]> = face.iter().map(|d| [d.x, d.y, d.z]).collect();
            Ok(FaceDelta::Estimated(EstimatedMode::from_arrays(&arrays)?))
        })
        .collect()
}

/// The four faces of one mode of the scenario planner: the box's deterministic deltas.
fn scenario_faces(
    scene: &Scene,
    poses: &[Pose],
    frame: &Frame,
) -> Result<Vec<FaceDelta>, PlannerError> {
    let b = ScenarioBox::from_samples(&scene.other_vehicle_rectangle(), poses)?;
    b.deltas(scene.ego.safe_radius, frame)
        .iter()
        .map(|d| {
            let g = Gaussian::new(
                DVector::from_row_slice(&[d.x, d.y, d.z]),
                DMatrix::zeros(3, 3),
            )?;
            Ok(FaceDelta::Known(g))
        })
        .collect()
}

/// The scenario boxes of obstacle `j` at step `t` (one per mode, or one when `unimodal`), in
/// world coordinates: for plots and reports.
pub fn scenario_boxes(
    scene: &Scene,
    j: usize,
    t: usize,
    unimodal: bool,
) -> Result<Vec<ScenarioBox>, PlannerError> {
    mode_poses(scene, j, t, unimodal)?
        .iter()
        .map(|(_, p)| {
            Ok(ScenarioBox::from_samples(
                &scene.other_vehicle_rectangle(),
                p,
            )?)
        })
        .collect()
}

/// Every (obstacle, step) event of the planner, with `q(x_t)` from `q_of(t)`; faces in `frame`.
pub fn events(
    scene: &Scene,
    method: Method,
    options: &PlannerOptions,
    frame: &Frame,
    q_of: impl Fn(usize) -> VecExpr,
) -> Result<Vec<AvoidEvent>, PlannerError> {
    // The faces and moments of every (obstacle, step) are independent: estimate them in
    // parallel (most of building a planner), then make the events in order.
    let keys: Vec<(usize, usize)> = (0..scene.obstacles.len())
        .flat_map(|j| (1..=scene.horizon).map(move |t| (j, t)))
        .collect();
    let modes: Vec<Result<Vec<PolytopeMode>, PlannerError>> = keys
        .par_iter()
        .map(|&(j, t)| {
            mode_poses(scene, j, t, options.unimodal)?
                .into_iter()
                .map(|(weight, poses)| {
                    let faces = match method {
                        Method::Scenario => scenario_faces(scene, &poses, frame)?,
                        _ => estimated_faces(scene, &poses, options, frame)?,
                    };
                    Ok(PolytopeMode { weight, faces })
                })
                .collect()
        })
        .collect();
    let mut out = Vec::with_capacity(keys.len());
    for (&(j, t), modes) in keys.iter().zip(modes) {
        out.push(AvoidEvent {
            obstacle: j,
            step: t,
            q: q_of(t),
            polytope: UncertainPolytope { modes: modes? },
        });
    }
    Ok(out)
}

//! The scene generator: vehicles placed by the seed, and per mode samples from a noisy path
//! model (speed, acceleration, turn point and radius, lateral drift per sample, a little
//! jitter per step).

use nalgebra::Vector2;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use riskcone_planning::{safe_radius, Frame, Pose, Rectangle};

use super::vehicles::{
    extra_vehicles, normal, path_pose, round_to, vehicles, wrap, Manoeuvre, Vehicle,
};
use super::{SyntheticOptions, HORIZON, MAX_MODES, SAMPLES_PER_VEHICLE, VEHICLES};
use crate::scene::{
    CoupledLimits, Dynamics, Ego, Mode, Obstacle, Risk, Scene, SceneError, VehicleSize,
};

/// One sampled trajectory of `v` in manoeuvre `m`, steps `1..=horizon`, in the ego frame.
fn sample_trajectory(
    rng: &mut StdRng,
    v: &Vehicle,
    m: Manoeuvre,
    horizon: usize,
    dt: f64,
) -> Vec<Pose> {
    let speed = v.speed * (1.0 + normal(rng, 0.04));
    let accel = normal(rng, 0.12);
    let m = match m {
        Manoeuvre::Straight => m,
        Manoeuvre::Left { turn_at, radius } => Manoeuvre::Left {
            turn_at: turn_at + normal(rng, 0.3),
            radius: radius * (1.0 + normal(rng, 0.05)),
        },
        Manoeuvre::Right { turn_at, radius } => Manoeuvre::Right {
            turn_at: turn_at + normal(rng, 0.3),
            radius: radius * (1.0 + normal(rng, 0.05)),
        },
    };
    let (l0, l1) = (normal(rng, 0.08), normal(rng, 0.08));
    let drift_yaw = (l1 / speed.max(1.0)).atan();
    let mut s_prev: f64 = 0.0;
    (1..=horizon)
        .map(|k| {
            let t = k as f64 * dt;
            let s = (speed * t + 0.5 * accel * t * t).max(s_prev);
            s_prev = s;
            let p = path_pose(v.start, v.heading, m, s, l0 + l1 * t);
            Pose::new(
                p.x + normal(rng, 0.04),
                p.y + normal(rng, 0.04),
                p.yaw + drift_yaw + normal(rng, 0.01),
            )
        })
        .collect()
}

/// Sample counts per mode from random weights, each at least 10, summing to `n`.
fn split(rng: &mut StdRng, modes: usize, n: usize) -> Vec<usize> {
    let raw: Vec<f64> = (0..modes).map(|_| 0.5 + rng.random::<f64>()).collect();
    let total: f64 = raw.iter().sum();
    let spare = n - 10 * modes;
    let mut counts: Vec<usize> = raw
        .iter()
        .map(|w| 10 + (w / total * spare as f64).floor() as usize)
        .collect();
    let short = n - counts.iter().sum::<usize>();
    counts[0] += short;
    counts
}

/// A synthetic intersection scene (see the module docs), deterministic per `seed`. Dynamics,
/// limits, risk settings, vehicle sizes and objective are those of scene 1; dt 0.5, horizon
/// `options.horizon` (8 by default, as scene 1).
///
/// Errors: `vehicles` outside 2..=6, `horizon` outside 4..=30, `max_modes` outside 1..=3,
/// `samples_per_vehicle` outside 30..=100 000, a non-finite world origin or yaw.
pub fn generate(seed: u64, options: &SyntheticOptions) -> Result<Scene, SceneError> {
    for (field, value, range) in [
        ("number of other vehicles", options.vehicles, VEHICLES),
        ("horizon (steps of 0.5 s)", options.horizon, HORIZON),
        ("most modes per vehicle", options.max_modes, MAX_MODES),
        (
            "samples per vehicle",
            options.samples_per_vehicle,
            SAMPLES_PER_VEHICLE,
        ),
    ] {
        if !range.contains(&value) {
            return Err(SceneError::Invalid {
                field: format!("synthetic scene: {field}"),
                reason: format!(
                    "must be from {} to {}, got {value}",
                    range.start(),
                    range.end()
                ),
            });
        }
    }
    for (what, v) in [
        ("world origin x", options.world_origin[0]),
        ("world origin y", options.world_origin[1]),
        ("world heading", options.world_yaw),
    ] {
        if !v.is_finite() {
            return Err(SceneError::NonFinite {
                field: format!("synthetic scene: {what}"),
                value: v,
            });
        }
    }
    let (horizon, dt) = (options.horizon, 0.5);
    let mut rng = StdRng::seed_from_u64(seed);
    let frame = Frame::from_yaw(
        options.world_yaw,
        Vector2::new(options.world_origin[0], options.world_origin[1]),
    );
    let to_world = |p: Pose| {
        let w = frame.pose_to_world(&p);
        Pose::new(round_to(w.x, 4), round_to(w.y, 4), round_to(wrap(w.yaw), 6))
    };
    let n = options.samples_per_vehicle;
    let mut obstacles = Vec::new();
    let mut all = vehicles(&mut rng, options.vehicles);
    all.extend(extra_vehicles(
        &mut StdRng::seed_from_u64(seed ^ 0x9e37_79b9_7f4a_7c15),
        options.vehicles,
    ));
    for mut v in all {
        v.modes.truncate(options.max_modes);
        let counts = split(&mut rng, v.modes.len(), n);
        let mut modes = Vec::new();
        for (&m, &count) in v.modes.iter().zip(&counts) {
            let (mut xs, mut ys, mut yaws) = (Vec::new(), Vec::new(), Vec::new());
            for _ in 0..count {
                let tr: Vec<Pose> = sample_trajectory(&mut rng, &v, m, horizon, dt)
                    .into_iter()
                    .map(to_world)
                    .collect();
                xs.push(tr.iter().map(|p| p.x).collect());
                ys.push(tr.iter().map(|p| p.y).collect());
                yaws.push(tr.iter().map(|p| p.yaw).collect());
            }
            modes.push(Mode {
                weight: count as f64 / n as f64,
                samples: count,
                x: xs,
                y: ys,
                yaw: yaws,
            });
        }
        // Ground truth: one more draw, of a mode chosen by weight.
        let u = rng.random_range(0..n);
        let mut k = 0;
        let mut acc = counts[0];
        while u >= acc {
            k += 1;
            acc += counts[k];
        }
        let ground_truth = sample_trajectory(&mut rng, &v, v.modes[k], horizon, dt)
            .into_iter()
            .map(|p| {
                let w = to_world(p);
                [w.x, w.y]
            })
            .collect();
        let start = to_world(Pose::new(v.start.x, v.start.y, v.heading));
        let past = (0..5)
            .rev()
            .map(|i| {
                let back = v.start
                    - Vector2::new(v.heading.cos(), v.heading.sin()) * (v.speed * dt * i as f64);
                let w = to_world(Pose::new(back.x, back.y, v.heading));
                [w.x, w.y]
            })
            .collect();
        obstacles.push(Obstacle {
            p0: [start.x, start.y],
            yaw0: start.yaw,
            modes,
            ground_truth,
            past,
        });
    }
    let (s, c) = options.world_yaw.sin_cos();
    let ego_rect = Rectangle {
        length: 4.0,
        width: 2.0,
    };
    let scene = Scene {
        about: format!(
            "Synthetic intersection scene from riskcone::scene::synthetic::generate (seed {seed}, \
             {} other vehicles, {n} predicted samples each). In the ego frame the ego starts at \
             rest at the origin heading +x, 20 m before an intersection; obstacle 0 is oncoming \
             (straight, left turn across the ego's lane, maybe right turn), obstacle 1 crosses \
             from the right (straight, right and/or left turn), obstacle 2 if present overtakes \
             in the lane to the right (straight, maybe right turn). Mode weights are the \
             sample fractions.",
            options.vehicles
        ),
        frame: "World coordinates in metres. The ego plans in its own frame: world = rot * \
                [px; py] + p0, with state (px, py, vx, vy) starting at zero."
            .to_string(),
        dt,
        horizon,
        ego: Ego {
            p0: options.world_origin,
            yaw0: options.world_yaw,
            rot: [[c, -s], [s, c]],
            v0: 0.0,
            length: ego_rect.length,
            width: ego_rect.width,
            safe_radius: safe_radius(ego_rect),
            past: vec![options.world_origin],
        },
        dynamics: Dynamics {
            a: vec![
                vec![1.0, 0.0, 0.5, 0.0],
                vec![0.0, 1.0, 0.0, 0.5],
                vec![0.0, 0.0, 1.0, 0.0],
                vec![0.0, 0.0, 0.0, 1.0],
            ],
            b: vec![
                vec![0.125, 0.0],
                vec![0.0, 0.125],
                vec![0.5, 0.0],
                vec![0.0, 0.5],
            ],
            note: "double integrator, zero-order hold at dt".to_string(),
        },
        coupled_limits: CoupledLimits {
            about: "diamond-shaped limits on (vx, vy) and on (ux, uy) from the authors' code: \
                    for velocity c1,c2,c3 with vy - c1*vx <= -c3, -vy + c1*vx <= c2, vy + c1*vx \
                    <= c2, -vy - c1*vx <= -c3; for input the same with t1,t2,t3 on (ux, uy)"
                .to_string(),
            c1: 0.5,
            c2: 11.11111111111111,
            c3: 0.0,
            t1: 0.7692307692307693,
            t2: 2.307692307692308,
            t3: -7.6923076923076925,
        },
        other_vehicle: VehicleSize {
            length: 4.5,
            width: 2.5,
        },
        risk: Risk {
            epsilon: 0.05,
            beta: 0.001,
            big_m: 200.0,
            allocation: "uniform: epsilon/(T*J) for every obstacle, time step and mode".to_string(),
        },
        objective: "minimize py_T^2 + vx_T^2 + vy_T^2 - px_T in the ego frame".to_string(),
        faces: "obstacle of yaw th at centre (cx, cy), half sizes (L/2, W/2); ego point p is \
                outside face i when a_i . p + b_i >= safe_radius, with a_1=(cos th, -sin th), \
                b_1=-cos th*cx + sin th*cy - W/2; a_2=(sin th, cos th), b_2=-sin th*cx - cos \
                th*cy - L/2; a_3=-a_1, b_3=cos th*cx - sin th*cy - W/2; a_4=-a_2, b_4=sin th*cx \
                + cos th*cy - L/2 (the authors' code, with W the width 2.5 and L the length 4.5)"
            .to_string(),
        obstacles,
        paper_table_1: None,
        paper_times_s: None,
        paper_trajectories_world: None,
    };
    scene.validate()?;
    Ok(scene)
}

#[cfg(test)]
mod tests {
    use super::*;
    use riskcone_planning::{face_coefficients, is_outside, FaceConvention};
    use riskcone_validate::{collision_probability, CollisionOptions, EgoPlan, FutureSource};
    use std::f64::consts::{FRAC_PI_2, PI};

    #[test]
    fn deterministic_round_trips_and_validates() {
        let opts = SyntheticOptions::default();
        let a = generate(0, &opts).unwrap();
        let b = generate(0, &opts).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, generate(1, &opts).unwrap());
        let text = a.to_json_string().unwrap();
        let back = Scene::from_json_str(&text, "synthetic").unwrap();
        assert_eq!(a, back);
        assert_eq!(a.obstacles.len(), 3);
        for o in &a.obstacles {
            assert_eq!(o.modes.iter().map(|m| m.samples).sum::<usize>(), 600);
            assert!((1..=3).contains(&o.modes.len()));
        }
        let two = generate(
            5,
            &SyntheticOptions {
                vehicles: 2,
                ..opts
            },
        )
        .unwrap();
        assert_eq!(two.obstacles.len(), 2);
        let six = generate(
            3,
            &SyntheticOptions {
                vehicles: 6,
                horizon: 20,
                max_modes: 1,
                ..opts
            },
        )
        .unwrap();
        assert_eq!(six.obstacles.len(), 6);
        assert_eq!(six.horizon, 20);
        assert!(six.obstacles.iter().all(|o| o.modes.len() == 1
            && o.ground_truth.len() == 20
            && o.modes[0].x.iter().all(|x| x.len() == 20)));
        // The extra vehicles come after the first three, so those are unchanged.
        let three = generate(3, &opts).unwrap();
        let six_all = generate(
            3,
            &SyntheticOptions {
                vehicles: 6,
                ..opts
            },
        )
        .unwrap();
        assert_eq!(three.obstacles[..], six_all.obstacles[..3]);
        for bad in [
            SyntheticOptions {
                vehicles: 7,
                ..opts
            },
            SyntheticOptions { horizon: 3, ..opts },
            SyntheticOptions {
                max_modes: 0,
                ..opts
            },
        ] {
            assert!(generate(0, &bad).is_err(), "{bad:?}");
        }
        assert!(generate(
            0,
            &SyntheticOptions {
                samples_per_vehicle: 5,
                ..opts
            }
        )
        .is_err());
    }

    #[test]
    fn path_model_by_hand() {
        // Heading pi from (26, 6), left turn of radius 6 at once: a quarter circle about
        // (26, 0) ends at (20, 0) heading -pi/2 + 2 pi.
        let m = Manoeuvre::Left {
            turn_at: 0.0,
            radius: 6.0,
        };
        let p = path_pose(Vector2::new(26.0, 6.0), PI, m, 3.0 * PI, 0.0);
        assert!((p.x - 20.0).abs() < 1e-9 && p.y.abs() < 1e-9);
        assert!((wrap(p.yaw) + FRAC_PI_2).abs() < 1e-9);
        // Right turn from (22, -4) heading +y, radius 4: ends at (26, 0) heading +x; 2 m later
        // at (28, 0); lateral +1 (left of +x) is y = 1.
        let m = Manoeuvre::Right {
            turn_at: 0.0,
            radius: 4.0,
        };
        let p = path_pose(Vector2::new(22.0, -4.0), FRAC_PI_2, m, 2.0 * PI + 2.0, 1.0);
        assert!((p.x - 28.0).abs() < 1e-9 && (p.y - 1.0).abs() < 1e-9 && p.yaw.abs() < 1e-9);
    }

    fn plan(xs: impl Fn(f64) -> f64, scene: &Scene) -> EgoPlan {
        let f = scene.ego_frame();
        EgoPlan {
            footprint: scene.ego_rectangle(),
            poses: (1..=scene.horizon)
                .map(|k| f.pose_to_world(&Pose::new(xs(k as f64 * scene.dt), 0.0, 0.0)))
                .collect(),
        }
    }

    fn held_collisions(scene: &Scene, p: &EgoPlan) -> f64 {
        let obs: Vec<_> = (0..scene.obstacles.len())
            .map(|j| scene.obstacle_samples(j).unwrap())
            .collect();
        let opts = CollisionOptions {
            source: FutureSource::Held,
            seed: 0,
        };
        collision_probability(p, &obs, &opts, None)
            .unwrap()
            .probability
    }

    #[test]
    fn holding_back_is_safe_racing_is_not() {
        for seed in 0..4 {
            for opts in [
                SyntheticOptions::default(),
                SyntheticOptions {
                    world_origin: [859.2, 1431.0],
                    world_yaw: -0.74,
                    ..Default::default()
                },
            ] {
                let s = generate(seed, &opts).unwrap();
                let ov = s.other_vehicle_rectangle();
                let conventions: &[FaceConvention] = if opts.world_yaw == 0.0 {
                    &[FaceConvention::Footprint, FaceConvention::Authors]
                } else {
                    // The authors' box depends on the world axes; only the footprint is frame
                    // independent.
                    &[FaceConvention::Footprint]
                };
                // The ego standing at its start is outside some face of every sampled rectangle
                // with half a metre to spare beyond safe_radius, at every step.
                let p0 = Vector2::new(s.ego.p0[0], s.ego.p0[1]);
                for &conv in conventions {
                    for j in 0..s.obstacles.len() {
                        for k in 0..s.obstacles[j].modes.len() {
                            for t in 1..=s.horizon {
                                for pose in s.poses(j, k, t).unwrap() {
                                    let c = face_coefficients(&ov, &pose, conv);
                                    assert!(
                                        c.iter().any(|f| is_outside(
                                            f,
                                            &p0,
                                            s.ego.safe_radius + 0.5
                                        )),
                                        "seed {seed} {conv:?} obstacle {j} mode {k} step {t}"
                                    );
                                }
                            }
                        }
                    }
                }
                // The unobstructed optimum of scene 1's dynamics, limits and objective
                // (scipy SLSQP: 3 m/s^2 for 3 s, then braking; px_t below, 18.53 m at t = 4)
                // collides with many held futures; the same profile scaled to stop at 12 m
                // collides with none, so a planner going forward must hold back but can.
                let free = [0.375, 1.5, 3.375, 6.0, 9.375, 13.5, 17.09, 18.53];
                let scaled =
                    |xt: f64| move |t: f64| free[(t / 0.5).round() as usize - 1] / 18.53 * xt;
                let slow = held_collisions(&s, &plan(scaled(12.0), &s));
                assert_eq!(slow, 0.0, "seed {seed}");
                let fast = held_collisions(&s, &plan(scaled(18.53), &s));
                eprintln!("seed {seed}: unobstructed optimum collides in {fast} of held futures");
                assert!(fast > 0.3, "seed {seed}: {fast}");
            }
        }
    }

    #[test]
    fn the_extra_vehicles_leave_room_at_the_start_at_boole_s_risk() {
        // The ego standing at its start meets, for every mode and step of vehicles 3 to 5,
        // some face's chance constraint at Boole's per-event risk eps / (T J): along the face
        // value g = a . p0 + b - safe_radius of the mode's samples, mean(g) >= z sd(g) with
        // z = Phi^-1(1 - eps / (T J)) (statrs). That is Lemma 1's row at q = [p0; 1], with the
        // moments taken from the samples here rather than by the compiler. With the old 4 to
        // 6 m turn radii seeds 0 and 2 failed (vehicle 5's right turn, 6 to 9 m short). The
        // scene's own face convention (the authors', what the planners and the scaling study
        // use by default); true footprints are stricter near a turn (vehicle 4's right turn
        // passes 9 m from the start), where the ego must be elsewhere than at its start.
        use statrs::distribution::{ContinuousCDF, Normal};
        let std_normal = Normal::new(0.0, 1.0).unwrap();
        for seed in 0..3 {
            for horizon in [12, 16] {
                let opts = SyntheticOptions {
                    vehicles: 6,
                    horizon,
                    ..Default::default()
                };
                let s = generate(seed, &opts).unwrap();
                let ov = s.other_vehicle_rectangle();
                let p0 = Vector2::new(s.ego.p0[0], s.ego.p0[1]);
                let delta = s.risk.epsilon / (s.horizon * s.obstacles.len()) as f64;
                let z = std_normal.inverse_cdf(1.0 - delta);
                {
                    let conv = FaceConvention::Authors;
                    for j in 3..6 {
                        for k in 0..s.obstacles[j].modes.len() {
                            for t in 1..=s.horizon {
                                let poses = s.poses(j, k, t).unwrap();
                                let n = poses.len() as f64;
                                let room = (0..4)
                                    .map(|f| {
                                        let g: Vec<f64> = poses
                                            .iter()
                                            .map(|pose| {
                                                let c = face_coefficients(&ov, pose, conv)[f];
                                                c.x * p0.x + c.y * p0.y + c.z - s.ego.safe_radius
                                            })
                                            .collect();
                                        let mean = g.iter().sum::<f64>() / n;
                                        let var = g.iter().map(|v| (v - mean).powi(2)).sum::<f64>()
                                            / (n - 1.0);
                                        mean - z * var.sqrt()
                                    })
                                    .fold(f64::NEG_INFINITY, f64::max);
                                assert!(
                                    room >= 0.0,
                                    "seed {seed} T {horizon} {conv:?} vehicle {j} mode {k} \
                                     step {t}: {room:.2} m short"
                                );
                            }
                        }
                    }
                }
            }
        }
    }
}

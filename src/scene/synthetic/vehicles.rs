//! What both generators share: the intersection's vehicles (start, heading, speed and
//! manoeuvres, with the seed's variations) and the path geometry of a manoeuvre.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use nalgebra::Vector2;
use rand::rngs::StdRng;
use rand::Rng;
use rand_distr::StandardNormal;
use riskcone_planning::Pose;

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Manoeuvre {
    Straight,
    /// Turn by +90 degrees after `turn_at` metres, with radius `radius`.
    Left {
        turn_at: f64,
        radius: f64,
    },
    /// Turn by -90 degrees.
    Right {
        turn_at: f64,
        radius: f64,
    },
}

#[derive(Debug, Clone)]
pub(super) struct Vehicle {
    pub(super) start: Vector2<f64>,
    pub(super) heading: f64,
    pub(super) speed: f64,
    pub(super) modes: Vec<Manoeuvre>,
}

/// Pose at arc length `s` along a path starting at `start` with heading `heading`, offset
/// `lateral` metres to the left of the path.
pub(super) fn path_pose(
    start: Vector2<f64>,
    heading: f64,
    m: Manoeuvre,
    s: f64,
    lateral: f64,
) -> Pose {
    let dir = |psi: f64| Vector2::new(psi.cos(), psi.sin());
    let (p, psi) = match m {
        Manoeuvre::Straight => (start + dir(heading) * s, heading),
        Manoeuvre::Left { turn_at, radius } | Manoeuvre::Right { turn_at, radius } => {
            let sigma = if matches!(m, Manoeuvre::Left { .. }) {
                1.0
            } else {
                -1.0
            };
            if s <= turn_at {
                (start + dir(heading) * s, heading)
            } else {
                let p_turn = start + dir(heading) * turn_at;
                let arc = FRAC_PI_2 * radius;
                let u = (s - turn_at).min(arc);
                let psi = heading + sigma * u / radius;
                // Circle through p_turn tangent to the heading, turning by sigma.
                let on_arc = p_turn
                    + Vector2::new(psi.sin() - heading.sin(), -psi.cos() + heading.cos())
                        * (sigma * radius);
                let after = (s - turn_at - arc).max(0.0);
                (on_arc + dir(psi) * after, psi)
            }
        }
    };
    let normal = Vector2::new(-psi.sin(), psi.cos());
    let q = p + normal * lateral;
    Pose::new(q.x, q.y, psi)
}

pub(super) fn normal(rng: &mut StdRng, sd: f64) -> f64 {
    sd * rng.sample::<f64, _>(StandardNormal)
}

pub(super) fn wrap(a: f64) -> f64 {
    (a + PI).rem_euclid(TAU) - PI
}

pub(super) fn round_to(v: f64, decimals: i32) -> f64 {
    let f = 10f64.powi(decimals);
    (v * f).round() / f
}

/// The vehicles of the scene in the ego frame, with the seed's variations.
pub(super) fn vehicles(rng: &mut StdRng, count: usize) -> Vec<Vehicle> {
    let mut out = Vec::with_capacity(count);
    // Oncoming: straight and left turn always, right turn with probability 0.6.
    let mut modes = vec![
        Manoeuvre::Straight,
        Manoeuvre::Left {
            turn_at: 12.0,
            radius: 6.0,
        },
    ];
    if rng.random::<f64>() < 0.6 {
        modes.push(Manoeuvre::Right {
            turn_at: 14.0,
            radius: 4.5,
        });
    }
    let shift = rng.random_range(-1.5..1.5);
    out.push(Vehicle {
        start: Vector2::new(38.0 + shift, 8.0),
        heading: PI,
        speed: 5.5 * rng.random_range(0.92..1.08),
        modes,
    });
    // Crossing from the right: 1 to 3 of straight, right turn, left turn.
    let shift = rng.random_range(-1.5..1.5);
    let right = Manoeuvre::Right {
        turn_at: 18.0 + shift,
        radius: 4.0,
    };
    let left = Manoeuvre::Left {
        turn_at: 18.0 + shift,
        radius: 10.0,
    };
    let modes = match rng.random_range(0..4) {
        0 => vec![Manoeuvre::Straight],
        1 => vec![Manoeuvre::Straight, right],
        2 => vec![Manoeuvre::Straight, left],
        _ => vec![Manoeuvre::Straight, right, left],
    };
    out.push(Vehicle {
        start: Vector2::new(22.0, -22.0 - shift),
        heading: FRAC_PI_2,
        speed: 6.0 * rng.random_range(0.92..1.08),
        modes,
    });
    if count > 2 {
        // The lane to the ego's right, overtaking: straight, sometimes also a right turn away.
        let mut modes = vec![Manoeuvre::Straight];
        if rng.random::<f64>() < 0.5 {
            modes.push(Manoeuvre::Right {
                turn_at: 24.0,
                radius: 5.0,
            });
        }
        let shift = rng.random_range(-2.0..2.0);
        out.push(Vehicle {
            start: Vector2::new(-8.0 + shift, -8.0),
            heading: 0.0,
            speed: 7.0 * rng.random_range(0.92..1.08),
            modes,
        });
    }
    out
}

/// Vehicles 3 to `count - 1`, from their own stream so that adding them leaves the draws of
/// the first three (and so every scene of up to three vehicles) unchanged.
///
/// Their turns are wide (radius 10 to 12 m): a predicted sample's arc length spreads by about
/// 2 m at 5 s, so mid-turn its heading spreads by 2 / radius, and a face whose normal turns by
/// that much moves by the heading spread times the distance at the ego's start, 20 to 25 m
/// away. With the 4 to 6 m radii of the first three vehicles, a turn near the intersection
/// leaves no face with room at the ego's start at Boole's `eps / (T J)`, so a scene with
/// these vehicles would be infeasible whatever the ego does; each turn ends in a lane
/// (`y = 8` oncoming, `y = 0` the ego's, ahead of it).
pub(super) fn extra_vehicles(rng: &mut StdRng, count: usize) -> Vec<Vehicle> {
    let mut out = Vec::new();
    if count > 3 {
        // A second oncoming car, 14 m behind the first: straight or a left turn across the
        // ego's lane at x = 14 (from 52 m, turning after 26 m with radius 12).
        let shift = rng.random_range(-1.5..1.5);
        out.push(Vehicle {
            start: Vector2::new(52.0 + shift, 8.0),
            heading: PI,
            speed: 5.5 * rng.random_range(0.92..1.08),
            modes: vec![
                Manoeuvre::Straight,
                Manoeuvre::Left {
                    turn_at: 26.0,
                    radius: 12.0,
                },
            ],
        });
    }
    if count > 4 {
        // Crossing from the left, down x = 17: straight, a right turn away from the ego into
        // the oncoming lane y = 8 (towards -x), or a left turn into the ego's lane y = 0 ahead
        // of it (ending at x = 27).
        let shift = rng.random_range(-1.5..1.5);
        out.push(Vehicle {
            start: Vector2::new(17.0, 26.0 + shift),
            heading: -FRAC_PI_2,
            speed: 5.0 * rng.random_range(0.92..1.08),
            modes: vec![
                Manoeuvre::Straight,
                Manoeuvre::Right {
                    turn_at: 8.0 + shift,
                    radius: 10.0,
                },
                Manoeuvre::Left {
                    turn_at: 16.0 + shift,
                    radius: 10.0,
                },
            ],
        });
    }
    if count > 5 {
        // A second car crossing from the right, 14 m behind the first: straight or a right
        // turn into the ego's lane y = 0 ahead of it (ending at x = 32).
        let shift = rng.random_range(-1.5..1.5);
        out.push(Vehicle {
            start: Vector2::new(22.0, -36.0 - shift),
            heading: FRAC_PI_2,
            speed: 6.0 * rng.random_range(0.92..1.08),
            modes: vec![
                Manoeuvre::Straight,
                Manoeuvre::Right {
                    turn_at: 26.0 + shift,
                    radius: 10.0,
                },
            ],
        });
    }
    out
}

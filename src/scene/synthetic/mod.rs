//! Seeded synthetic intersection scenes in the format of scene 1.
//!
//! In the ego frame the ego starts at the origin at rest, heading +x towards an intersection
//! whose centre is about 20 m ahead. Lanes are 6 m either side of the ego's: oncoming traffic
//! drives along `y = 6`, the lane to the ego's right along `y = -6`, crossing traffic from the
//! right along `x = 22`. The other vehicles (2 to 6) are:
//! - obstacle 0, oncoming from `x ~ 38`: straight past the ego 6 m to its left, a left turn that
//!   cuts across the ego's lane near `x = 20` at the end of the horizon, and (sometimes) a right
//!   turn away;
//! - obstacle 1, crossing from the right from `y ~ -22`: straight across the ego's lane near
//!   `x = 22`, a right turn into the ego's lane ahead of it, and/or a left turn across it;
//! - obstacle 2 (with 3 vehicles), in the lane to the ego's right, overtaking: straight, or a
//!   right turn away;
//! - obstacle 3, a second oncoming car 14 m behind obstacle 0 (straight or a wide left turn
//!   across the ego's lane at `x = 14`);
//! - obstacle 4, crossing from the left down `x = 17` (straight, a right turn into the
//!   oncoming lane, a left turn into the ego's lane ahead of it);
//! - obstacle 5, a second car crossing from the right 14 m behind obstacle 1 (straight or a
//!   right turn into the ego's lane ahead of it).
//!
//! Obstacles 3 to 5 turn wide (radius 10 to 12 m): a tight turn's heading spread, times the
//! 20 to 25 m to the ego's start, would leave no face with room there at Boole's
//! `eps / (T J)`, and the scene would be infeasible whatever the ego does (horizons of 12
//! steps and more, where those turns happen).
//!
//! The horizon (default 8 steps of 0.5 s, as scene 1) and the number of modes kept per vehicle
//! are options, for scaling studies.
//!
//! A planner that goes forward as far as it can meets the turning and crossing modes near the
//! intersection at the last steps: the unobstructed optimum (18.5 m in 4 s) collides with 40 to
//! 75 % of the held futures (true footprints, seeds 0 to 7), while the same speed profile scaled
//! to stop at 12 m, and standing still, collide with none. So it has to hold back, and can. Predicted poses per mode come from a
//! noisy path model (speed, acceleration, turn point and radius, lateral drift per sample, a
//! little jitter per step), so the sample spread grows over the horizon as in scene 1. Mode
//! weights are the modes' sample fractions. Everything is drawn from one `StdRng` seeded with the
//! seed: the same seed gives the same scene.

mod scene;
mod vehicles;
mod world;

pub use scene::generate;
pub use world::{SyntheticWorld, WorldPredictions, MODE_CONSISTENCY_M};

use std::ops::RangeInclusive;

/// The numbers of other vehicles [`generate`] knows how to place.
pub const VEHICLES: RangeInclusive<usize> = 2..=6;
/// The horizons, in steps of 0.5 s, [`generate`] accepts.
pub const HORIZON: RangeInclusive<usize> = 4..=30;
/// The most modes per vehicle [`generate`] can keep.
pub const MAX_MODES: RangeInclusive<usize> = 1..=3;
/// The predicted samples per vehicle [`generate`] accepts: enough to estimate every mode's
/// moments, few enough to stay a small file.
pub const SAMPLES_PER_VEHICLE: RangeInclusive<usize> = 30..=100_000;

/// Settings of [`generate`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SyntheticOptions {
    /// Number of other vehicles, 2 to 6 (default 3). Vehicles 3 to 5 are a second oncoming
    /// car, a car crossing from the left and a second car crossing from the right.
    pub vehicles: usize,
    /// Planning horizon in steps of 0.5 s, 4 to 30 (default 8, as scene 1).
    pub horizon: usize,
    /// At most this many modes per vehicle, 1 to 3 (default 3): the first `max_modes` of each
    /// vehicle's manoeuvres are kept (straight first).
    pub max_modes: usize,
    /// Predicted samples per vehicle, split among its modes, 30 to 100 000 (default 600).
    pub samples_per_vehicle: usize,
    /// World position of the ego's start (default the origin).
    pub world_origin: [f64; 2],
    /// World heading of the ego's start (default 0): the scene is built in the ego frame and
    /// mapped to the world by this rigid motion.
    pub world_yaw: f64,
}

impl Default for SyntheticOptions {
    fn default() -> Self {
        Self {
            vehicles: 3,
            horizon: 8,
            max_modes: 3,
            samples_per_vehicle: 600,
            world_origin: [0.0, 0.0],
            world_yaw: 0.0,
        }
    }
}

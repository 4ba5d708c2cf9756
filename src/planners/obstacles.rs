//! The avoidance events of the planners: for every other vehicle `j` and step `t = 1..T`, the
//! uncertain polytope of its four faces, one [`PolytopeMode`] per predicted mode.
//!
//! - Chance and CVaR planners: per mode, the samples of `delta_i = (-a_i, -b_i + safe_radius)`
//!   of each face in the chosen convention and frame, their moments estimated in one pass as
//!   the poses are read ([`MomentAccumulator`]); the unimodal variant pools the modes' samples first.
//! - Scenario: per mode the box of Ahn et al. ([`ScenarioBox`]) holding every sampled true
//!   footprint, as deterministic faces (a Gaussian with zero covariance).

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use riskcone_dsl::risk::{AvoidEvent, FaceDelta, PolytopeMode, UncertainPolytope};
use riskcone_dsl::uncertainty::{Gaussian, MomentAccumulator};
use riskcone_dsl::VecExpr;
use riskcone_planning::{
    check_delta_inputs, for_each_delta, opposite_offsets, pose_deltas_sc, sin_cos_batch, Frame,
    Pose, ScenarioBox,
};
use std::collections::HashMap;
use std::hash::{Hash, Hasher};
use std::sync::{Mutex, MutexGuard};

use super::{Method, PlannerError, PlannerOptions};
use crate::scene::{Scene, SceneError};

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

/// The four faces of one mode of a chance or CVaR planner: moments of the `delta` samples,
/// estimated in one pass as the poses are read ([`for_each_delta`], [`MomentAccumulator`]),
/// nothing stored per sample.
fn estimated_faces(
    scene: &Scene,
    poses: impl IntoIterator<Item = Pose>,
    options: &PlannerOptions,
    frame: &Frame,
) -> Result<Vec<FaceDelta>, PlannerError> {
    let mut acc = FaceSums::default();
    let rect = scene.other_vehicle_rectangle();
    for_each_delta(
        &rect,
        poses,
        options.faces,
        scene.ego.safe_radius,
        frame,
        |d| acc.push(&d),
    )?;
    acc.faces(scene, options)
}

/// The running sums of faces 1 and 2 of one (obstacle, mode, step). Faces 3 and 4 are their
/// reflections ([`opposite_offsets`]): the same covariance, bit for bit, so it is estimated
/// (and later factored) once per pair of opposite faces.
#[derive(Clone, Debug, Default)]
struct FaceSums([MomentAccumulator<3>; 2]);

impl FaceSums {
    #[inline]
    fn push(&mut self, d: &[nalgebra::Vector3<f64>; 2]) {
        for (a, d) in self.0.iter_mut().zip(d) {
            a.push(&[d.x, d.y, d.z]);
        }
    }

    /// The four faces' moments. Errors: no samples, too few, non-finite moments.
    fn faces(
        &self,
        scene: &Scene,
        options: &PlannerOptions,
    ) -> Result<Vec<FaceDelta>, PlannerError> {
        if self.0[0].count() == 0 {
            return Err(riskcone_planning::PlanningError::NoSamples.into());
        }
        let near = [self.0[0].estimate()?, self.0[1].estimate()?];
        let offsets = opposite_offsets(
            &scene.other_vehicle_rectangle(),
            options.faces,
            scene.ego.safe_radius,
        );
        let far = [
            near[0].opposite(offsets[0].as_slice())?,
            near[1].opposite(offsets[1].as_slice())?,
        ];
        Ok(near
            .into_iter()
            .chain(far)
            .map(FaceDelta::Estimated)
            .collect())
    }
}

/// The polytope modes of every (obstacle, step) of a chance or CVaR planner, `[j T + t - 1]`,
/// read straight from the scene's arrays: one walk per mode (per obstacle when `unimodal`)
/// over its samples, each sample's row of poses filling the sums of every step at once
/// ([`FaceSums`]), so every pose is read once and nothing is stored per sample. The modes run
/// in parallel.
fn streamed_events(
    scene: &Scene,
    options: &PlannerOptions,
    frame: &Frame,
) -> Result<Vec<Vec<PolytopeMode>>, PlannerError> {
    let rect = scene.other_vehicle_rectangle();
    let radius = scene.ego.safe_radius;
    check_delta_inputs(&rect, radius)?;
    let horizon = scene.horizon;
    // (obstacle, weight, modes pooled).
    let mut groups: Vec<(usize, f64, std::ops::Range<usize>)> = Vec::new();
    for (j, o) in scene.obstacles.iter().enumerate() {
        if options.unimodal && o.modes.len() > 1 {
            groups.push((j, 1.0, 0..o.modes.len()));
        } else {
            groups.extend(
                o.modes
                    .iter()
                    .enumerate()
                    .map(|(k, m)| (j, m.weight, k..k + 1)),
            );
        }
    }
    let sums: Vec<Result<Vec<FaceSums>, PlannerError>> = groups
        .par_iter()
        .map(|(j, _, ks)| {
            let mut acc = vec![FaceSums::default(); horizon];
            let mut sc = vec![(0.0, 0.0); horizon];
            for k in ks.clone() {
                let mode = &scene.obstacles[*j].modes[k];
                for s in 0..mode.x.len() {
                    let rows = (mode.x.get(s), mode.y.get(s), mode.yaw.get(s));
                    let (Some(xs), Some(ys), Some(yaws)) = rows else {
                        return Err(missing_step(scene, *j, k, s, 0));
                    };
                    let found = xs.len().min(ys.len()).min(yaws.len());
                    if found < horizon {
                        return Err(missing_step(scene, *j, k, s, found));
                    }
                    // The row's sines and cosines together (they overlap in the processor).
                    sin_cos_batch(&yaws[..horizon], &mut sc);
                    for (t, a) in acc.iter_mut().enumerate() {
                        let pose = Pose::new(xs[t], ys[t], yaws[t]);
                        // The message is built only for a bad pose.
                        if !pose.is_finite() {
                            pose.check_finite(&format!("pose {s}"))?;
                        }
                        let d = pose_deltas_sc(&rect, &pose, sc[t], options.faces, radius, frame);
                        a.push(&d);
                    }
                }
            }
            Ok(acc)
        })
        .collect();
    let sums = sums.into_iter().collect::<Result<Vec<_>, _>>()?;
    let mut out = Vec::with_capacity(scene.obstacles.len() * horizon);
    for j in 0..scene.obstacles.len() {
        for t in 0..horizon {
            let modes = groups
                .iter()
                .zip(&sums)
                .filter(|((g, _, _), _)| *g == j)
                .map(|((_, weight, _), acc)| {
                    Ok(PolytopeMode {
                        weight: *weight,
                        faces: acc[t].faces(scene, options)?,
                    })
                })
                .collect::<Result<Vec<_>, PlannerError>>()?;
            out.push(modes);
        }
    }
    Ok(out)
}

/// The error of a sample whose pose rows are shorter than the horizon (as [`Scene::poses`]).
fn missing_step(scene: &Scene, j: usize, k: usize, s: usize, found: usize) -> PlannerError {
    SceneError::Horizon {
        obstacle: j,
        mode: k,
        sample: s,
        field: "x, y or yaw",
        found,
        horizon: scene.horizon,
    }
    .into()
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
    events_cached(scene, method, options, frame, q_of, None)
}

/// The faces and moments of one (obstacle, step): one [`PolytopeMode`] per mode.
fn polytope_modes(
    scene: &Scene,
    method: Method,
    options: &PlannerOptions,
    frame: &Frame,
    modes: Vec<(f64, Vec<Pose>)>,
) -> Result<Vec<PolytopeMode>, PlannerError> {
    modes
        .into_iter()
        .map(|(weight, poses)| {
            let faces = match method {
                Method::Scenario => scenario_faces(scene, &poses, frame)?,
                _ => estimated_faces(scene, poses.iter().copied(), options, frame)?,
            };
            Ok(PolytopeMode { weight, faces })
        })
        .collect()
}

/// [`events`], with the faces and moments of every (obstacle, step) whose samples `cache`
/// already holds taken from it instead of estimated again.
///
/// Errors: those of [`events`].
pub fn events_cached(
    scene: &Scene,
    method: Method,
    options: &PlannerOptions,
    frame: &Frame,
    q_of: impl Fn(usize) -> VecExpr,
    cache: Option<&EventCache>,
) -> Result<Vec<AvoidEvent>, PlannerError> {
    // The faces and moments of every (obstacle, step) are independent: estimate them in
    // parallel (most of building a planner), then make the events in order.
    let keys: Vec<(usize, usize)> = (0..scene.obstacles.len())
        .flat_map(|j| (1..=scene.horizon).map(move |t| (j, t)))
        .collect();
    if cache.is_none() && method != Method::Scenario {
        // Nothing needs the poses gathered (no cache key): estimate as they are read.
        let modes = streamed_events(scene, options, frame)?;
        return Ok(keys
            .iter()
            .zip(modes)
            .map(|(&(j, t), modes)| AvoidEvent {
                obstacle: j,
                step: t,
                q: q_of(t),
                polytope: UncertainPolytope { modes },
            })
            .collect());
    }
    let found: Vec<Result<Found, PlannerError>> = keys
        .par_iter()
        .map(|&(j, t)| {
            let modes = mode_poses(scene, j, t, options.unimodal)?;
            let Some(cache) = cache else {
                let fresh = polytope_modes(scene, method, options, frame, modes)?;
                return Ok((EventKey::default(), fresh, false));
            };
            let key = EventKey::of(scene, method, options, frame, &modes);
            if let Some(hit) = cache.get(&key) {
                return Ok((key, hit, true));
            }
            let fresh = polytope_modes(scene, method, options, frame, modes)?;
            Ok((key, fresh, false))
        })
        .collect();
    let mut out = Vec::with_capacity(keys.len());
    let mut kept = HashMap::with_capacity(keys.len());
    let (mut hits, mut misses) = (0, 0);
    for (&(j, t), found) in keys.iter().zip(found) {
        let (key, modes, hit) = found?;
        if hit {
            hits += 1;
        } else {
            misses += 1;
        }
        if cache.is_some() {
            kept.insert(key.hash, (key.bits, modes.clone()));
        }
        out.push(AvoidEvent {
            obstacle: j,
            step: t,
            q: q_of(t),
            polytope: UncertainPolytope { modes },
        });
    }
    if let Some(cache) = cache {
        cache.replace(kept, hits, misses);
    }
    Ok(out)
}

/// One (obstacle, step)'s cache key, modes, and whether they came from the cache.
type Found = (EventKey, Vec<PolytopeMode>, bool);

/// Everything one (obstacle, step)'s faces and moments depend on, bit for bit: the method,
/// the face options, the footprint, the safe radius, the frame, and every mode's weight and
/// sampled poses; with its hash for the lookup.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
struct EventKey {
    hash: u64,
    bits: Vec<u64>,
}

impl EventKey {
    fn of(
        scene: &Scene,
        method: Method,
        options: &PlannerOptions,
        frame: &Frame,
        modes: &[(f64, Vec<Pose>)],
    ) -> EventKey {
        let rect = scene.other_vehicle_rectangle();
        let poses: usize = modes.iter().map(|(_, p)| p.len()).sum();
        let mut bits = Vec::with_capacity(16 + 2 * modes.len() + 3 * poses);
        bits.push(method as u64);
        bits.push(options.faces as u64);
        bits.push(u64::from(options.unimodal));
        bits.extend(
            [
                rect.length,
                rect.width,
                scene.ego.safe_radius,
                frame.origin.x,
                frame.origin.y,
            ]
            .iter()
            .chain(frame.rotation.iter())
            .map(|v| v.to_bits()),
        );
        bits.push(modes.len() as u64);
        for (weight, poses) in modes {
            bits.push(weight.to_bits());
            bits.push(poses.len() as u64);
            for p in poses {
                bits.extend([p.x.to_bits(), p.y.to_bits(), p.yaw.to_bits()]);
            }
        }
        let mut h = std::collections::hash_map::DefaultHasher::new();
        bits.hash(&mut h);
        EventKey {
            hash: h.finish(),
            bits,
        }
    }
}

/// The faces and moments of the last build's (obstacle, step) events, keyed by a hash of
/// their samples and settings ([`events_cached`]).
///
/// A receding-horizon loop on recorded predictions sees the same samples of an absolute step
/// at every step until it passes: they are estimated once. Fresh predictions miss and are
/// estimated as usual. After each build the cache holds exactly that build's events, so it
/// never grows past one planner's worth. An entry is found by a hash of every input bit and
/// used only when those bits are equal too, so a hash collision cannot hand one event
/// another's moments.
#[derive(Debug, Default)]
pub struct EventCache {
    inner: Mutex<EventCacheInner>,
}

#[derive(Debug, Default)]
struct EventCacheInner {
    modes: HashMap<u64, (Vec<u64>, Vec<PolytopeMode>)>,
    last: EventCacheStats,
    total: EventCacheStats,
}

/// Hits and misses of builds that used an [`EventCache`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EventCacheStats {
    /// Events taken from the cache.
    pub reused: usize,
    /// Events estimated from their samples.
    pub estimated: usize,
}

impl EventCache {
    /// An empty cache.
    pub fn new() -> Self {
        Self::default()
    }

    /// Hits and misses of the last build.
    pub fn last(&self) -> EventCacheStats {
        self.lock().last
    }

    /// Hits and misses of every build so far.
    pub fn total(&self) -> EventCacheStats {
        self.lock().total
    }

    fn lock(&self) -> MutexGuard<'_, EventCacheInner> {
        // The map only ever holds complete entries, also after a panic elsewhere.
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn get(&self, key: &EventKey) -> Option<Vec<PolytopeMode>> {
        let inner = self.lock();
        let (bits, modes) = inner.modes.get(&key.hash)?;
        (*bits == key.bits).then(|| modes.clone())
    }

    fn replace(
        &self,
        modes: HashMap<u64, (Vec<u64>, Vec<PolytopeMode>)>,
        reused: usize,
        estimated: usize,
    ) {
        let mut inner = self.lock();
        inner.modes = modes;
        inner.last = EventCacheStats { reused, estimated };
        inner.total.reused += reused;
        inner.total.estimated += estimated;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::synthetic::{generate, SyntheticOptions};

    fn q_of(_: usize) -> VecExpr {
        vec![0.0.into(), 0.0.into(), 1.0.into()].into()
    }

    #[test]
    fn cached_events_equal_fresh_ones_and_changed_samples_miss() {
        let scene = generate(3, &SyntheticOptions::default()).unwrap();
        let options = PlannerOptions::default();
        let frame = Frame::identity();
        let fresh = events(&scene, Method::Mta, &options, &frame, q_of).unwrap();
        let cache = EventCache::new();
        let first = events_cached(&scene, Method::Mta, &options, &frame, q_of, Some(&cache));
        assert_eq!(first.unwrap(), fresh);
        let n = fresh.len();
        assert_eq!(
            cache.last(),
            EventCacheStats {
                reused: 0,
                estimated: n
            }
        );
        let again = events_cached(&scene, Method::Mta, &options, &frame, q_of, Some(&cache));
        assert_eq!(again.unwrap(), fresh);
        assert_eq!(
            cache.last(),
            EventCacheStats {
                reused: n,
                estimated: 0
            }
        );

        // One sample of obstacle 0 moved by a millimetre: its steps are estimated again,
        // and match a fresh estimate of the changed scene.
        let mut moved = scene.clone();
        moved.obstacles[0].modes[0].x[0][0] += 1e-3;
        let fresh_moved = events(&moved, Method::Mta, &options, &frame, q_of).unwrap();
        let cached = events_cached(&moved, Method::Mta, &options, &frame, q_of, Some(&cache));
        assert_eq!(cached.unwrap(), fresh_moved);
        let last = cache.last();
        assert!(last.estimated >= 1 && last.estimated < n, "{last:?}");
        assert_eq!(last.reused + last.estimated, n);

        // Another method or frame never hits.
        let other = events_cached(&scene, Method::Cvar, &options, &frame, q_of, Some(&cache));
        assert!(other.is_ok());
        assert_eq!(cache.last().reused, 0);
    }
}

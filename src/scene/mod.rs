//! Planning scenes in the format of the paper's data file `lcss_scene1.json`.
//!
//! A [`Scene`] holds the ego's start, the dynamics and limits, the risk settings, and per other
//! vehicle (obstacle) its predicted poses split into modes: `x[s][t - 1]`, `y[s][t - 1]`,
//! `yaw[s][t - 1]` are sample `s` at step `t = 1..=horizon`, in world coordinates (metres,
//! radians). [`Scene::load`] parses and validates a file; [`synthetic::generate`] makes seeded
//! intersection scenes in the same format.

pub mod synthetic;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::{Matrix2, Vector2};
use riskcone_planning::{Frame, Pose, Rectangle};
use riskcone_validate::{ModeSamples, ObstacleSamples};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Errors of loading or validating a scene.
#[derive(Debug, Error)]
pub enum SceneError {
    /// The file could not be read.
    #[error("cannot read scene file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The file could not be written.
    #[error("cannot write scene file {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The file is not valid JSON or does not have the scene's fields.
    #[error(
        "scene file {path}: bad JSON at line {line}, column {column}: {message}{}",
        if near.is_empty() { String::new() } else { format!(" (near `{near}`)") }
    )]
    Json {
        /// The file.
        path: PathBuf,
        /// Line of the error (1-based).
        line: usize,
        /// Column of the error (1-based).
        column: usize,
        /// serde's message, without its position.
        message: String,
        /// The text just before the error on its line, which shows the field name.
        near: String,
    },
    /// A number that must be finite is NaN or infinite.
    #[error("{field} is not finite ({value})")]
    NonFinite {
        /// Which field.
        field: String,
        /// Its value.
        value: f64,
    },
    /// A number outside its allowed range.
    #[error("{field} = {value} is outside {range}")]
    OutOfRange {
        /// Which field.
        field: String,
        /// Its value.
        value: f64,
        /// The allowed range, as text.
        range: &'static str,
    },
    /// A mode's sample arrays do not agree with each other or with its `samples` count.
    #[error(
        "obstacles[{obstacle}].modes[{mode}]: samples = {declared} but x, y, yaw have {x}, {y}, \
         {yaw} rows"
    )]
    SampleCount {
        /// Obstacle index.
        obstacle: usize,
        /// Mode index.
        mode: usize,
        /// The `samples` field.
        declared: usize,
        /// Rows of `x`.
        x: usize,
        /// Rows of `y`.
        y: usize,
        /// Rows of `yaw`.
        yaw: usize,
    },
    /// A sampled trajectory whose length is not the horizon.
    #[error(
        "obstacles[{obstacle}].modes[{mode}].{field}[{sample}] has {found} steps, the horizon is \
         {horizon}"
    )]
    Horizon {
        /// Obstacle index.
        obstacle: usize,
        /// Mode index.
        mode: usize,
        /// Sample index.
        sample: usize,
        /// `x`, `y` or `yaw`.
        field: &'static str,
        /// Its length.
        found: usize,
        /// The scene's horizon.
        horizon: usize,
    },
    /// Mode weights that do not sum to 1 (to 1e-9).
    #[error("obstacles[{obstacle}].modes: the mode weights must sum to 1, they sum to {sum}")]
    Weights {
        /// Obstacle index.
        obstacle: usize,
        /// Their sum.
        sum: f64,
    },
    /// A mode weight that is not a positive number.
    #[error(
        "obstacles[{obstacle}].modes[{mode}].weight = {weight}: a mode weight must be positive"
    )]
    Weight {
        /// Obstacle index.
        obstacle: usize,
        /// Mode index.
        mode: usize,
        /// The weight.
        weight: f64,
    },
    /// Any other inconsistency, described.
    #[error("{field}: {reason}")]
    Invalid {
        /// Which field.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// The scene could not be written as JSON.
    #[error("cannot serialise scene: {0}")]
    Serialize(String),
    /// An obstacle, mode or step index that the scene does not have.
    #[error("{what} {index} does not exist (there are {count})")]
    NoSuchIndex {
        /// `obstacle`, `mode` or `step`.
        what: &'static str,
        /// The index asked for.
        index: usize,
        /// How many there are.
        count: usize,
    },
}

/// A scene: the ego, its dynamics and limits, risk settings, and the other vehicles' predicted
/// poses. Field names and layout are those of `lcss_scene1.json`; the text fields say what the
/// numbers mean.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    /// Provenance of the scene.
    pub about: String,
    /// How world and ego coordinates relate.
    pub frame: String,
    /// Time step in seconds.
    pub dt: f64,
    /// Number of planning steps `T`.
    pub horizon: usize,
    /// The ego vehicle.
    pub ego: Ego,
    /// The ego's linear dynamics.
    pub dynamics: Dynamics,
    /// The authors' diamond limits on velocity and input.
    pub coupled_limits: CoupledLimits,
    /// Size of the other vehicles.
    pub other_vehicle: VehicleSize,
    /// Risk settings.
    pub risk: Risk,
    /// The objective, in words.
    pub objective: String,
    /// How faces are built from poses, in words (the authors' convention).
    pub faces: String,
    /// The other vehicles.
    pub obstacles: Vec<Obstacle>,
    /// The paper's Table I for this scene, if known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub paper_table_1: Option<BTreeMap<String, PaperResult>>,
    /// The paper's solve times, if known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub paper_times_s: Option<BTreeMap<String, NumberOrText>>,
    /// The paper's planned trajectories in world coordinates, `[xs, ys]` over steps `0..=T`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub paper_trajectories_world: Option<BTreeMap<String, [Vec<f64>; 2]>>,
}

/// The ego vehicle's start and size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Ego {
    /// World position of the ego frame's origin (the ego's start).
    pub p0: [f64; 2],
    /// World heading of the ego at the start.
    pub yaw0: f64,
    /// Rotation from ego to world axes, row-major: `world = rot * p + p0`.
    pub rot: [[f64; 2]; 2],
    /// Initial speed.
    pub v0: f64,
    /// Length in metres.
    pub length: f64,
    /// Width in metres.
    pub width: f64,
    /// Margin of the face constraints: half the ego's diagonal.
    pub safe_radius: f64,
    /// Recorded past positions (world), as in the file.
    #[serde(default)]
    pub past: Vec<[f64; 2]>,
}

/// Linear dynamics `x_{t+1} = A x_t + B u_t` in the ego frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dynamics {
    /// State matrix, row-major.
    #[serde(rename = "A")]
    pub a: Vec<Vec<f64>>,
    /// Input matrix, row-major.
    #[serde(rename = "B")]
    pub b: Vec<Vec<f64>>,
    /// Description.
    pub note: String,
}

/// The authors' diamond-shaped limits; the `about` field gives the inequalities.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CoupledLimits {
    /// The inequalities, in words.
    pub about: String,
    /// Velocity slope.
    pub c1: f64,
    /// Velocity bound.
    pub c2: f64,
    /// Velocity offset.
    pub c3: f64,
    /// Input slope.
    pub t1: f64,
    /// Input bound.
    pub t2: f64,
    /// Input offset.
    pub t3: f64,
}

/// A vehicle's size.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VehicleSize {
    /// Length in metres.
    pub length: f64,
    /// Width in metres.
    pub width: f64,
}

/// Risk settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Risk {
    /// Joint risk bound, in (0, 0.5).
    pub epsilon: f64,
    /// Confidence parameter of the moment robustification, in (0, 1).
    pub beta: f64,
    /// The paper's Big-M.
    pub big_m: f64,
    /// Risk allocation, in words.
    pub allocation: String,
}

/// One other vehicle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Obstacle {
    /// Current world position.
    pub p0: [f64; 2],
    /// Current world heading.
    pub yaw0: f64,
    /// Predicted modes.
    pub modes: Vec<Mode>,
    /// Recorded future positions at steps `1..` (may be shorter than the horizon).
    #[serde(default)]
    pub ground_truth: Vec<[f64; 2]>,
    /// Recorded past positions, oldest first.
    #[serde(default)]
    pub past: Vec<[f64; 2]>,
}

/// One predicted mode of an obstacle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mode {
    /// Mode weight `pi_k`.
    pub weight: f64,
    /// Number of samples.
    pub samples: usize,
    /// `x[s][t - 1]`: x of sample `s` at step `t`.
    pub x: Vec<Vec<f64>>,
    /// `y[s][t - 1]`.
    pub y: Vec<Vec<f64>>,
    /// `yaw[s][t - 1]`.
    pub yaw: Vec<Vec<f64>>,
}

/// One row of the paper's table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PaperResult {
    /// The cost, or a word such as "infeasible".
    pub cost: NumberOrText,
    /// Violation rate in percent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vrate_percent: Option<f64>,
    /// The paper's expected violation amount in metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub e_vamt_m: Option<f64>,
}

/// A JSON value that is a number or a string (the paper's tables mix them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum NumberOrText {
    /// A number.
    Number(f64),
    /// A text.
    Text(String),
}

/// Up to 40 characters of `text` before (1-based) `line`, `column`, on that line: where a JSON
/// error is, with the field name in view.
fn excerpt(text: &str, line: usize, column: usize) -> String {
    let Some(l) = text.lines().nth(line.saturating_sub(1)) else {
        return String::new();
    };
    let upto: Vec<char> = l.chars().take(column).collect();
    let from = upto.len().saturating_sub(40);
    upto[from..].iter().collect::<String>().trim().to_string()
}

/// The longest horizon a scene may have: 500 s at the paper's 0.5 s steps. A scene's sample
/// arrays are as long as its horizon, but one without other vehicles has none, and its
/// horizon alone would size the model.
pub const MAX_HORIZON: usize = 1000;

fn finite(field: impl FnOnce() -> String, value: f64) -> Result<(), SceneError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(SceneError::NonFinite {
            field: field(),
            value,
        })
    }
}

fn positive(field: &str, value: f64) -> Result<(), SceneError> {
    finite(|| field.to_string(), value)?;
    if value > 0.0 {
        Ok(())
    } else {
        Err(SceneError::OutOfRange {
            field: field.to_string(),
            value,
            range: "(0, inf)",
        })
    }
}

/// True when every value is finite: no value has all exponent bits set (integer operations,
/// no branch per value).
fn all_finite(values: &[f64]) -> bool {
    const EXPONENT: u64 = 0x7ff0_0000_0000_0000;
    !values
        .iter()
        .fold(false, |bad, v| bad | (v.to_bits() & EXPONENT == EXPONENT))
}

fn finite_points(field: &str, pts: &[[f64; 2]]) -> Result<(), SceneError> {
    for (i, p) in pts.iter().enumerate() {
        for v in p {
            finite(|| format!("{field}[{i}]"), *v)?;
        }
    }
    Ok(())
}

/// States of the ego's dynamics: `(px, py, vx, vy)`.
const STATES: usize = 4;
/// Inputs of the ego's dynamics: `(ax, ay)`.
const INPUTS: usize = 2;

/// Checks that `m` is a `rows x cols` matrix of finite numbers; the message gives the shape
/// found and the one expected.
fn matrix_shape(field: &str, m: &[Vec<f64>], rows: usize, cols: usize) -> Result<(), SceneError> {
    let ragged = m.iter().any(|r| r.len() != m.first().map_or(0, Vec::len));
    if m.len() != rows || ragged || m.first().map_or(0, Vec::len) != cols {
        let found = if ragged {
            let lens: Vec<usize> = m.iter().map(Vec::len).collect();
            format!("{} rows of {lens:?} entries", m.len())
        } else {
            format!("{} x {}", m.len(), m.first().map_or(0, Vec::len))
        };
        return Err(SceneError::Invalid {
            field: field.to_string(),
            reason: format!(
                "is {found}, expected {rows} x {cols} (the planar double integrator: state \
                 px, py, vx, vy; input ax, ay)"
            ),
        });
    }
    for (r, row) in m.iter().enumerate() {
        for (c, v) in row.iter().enumerate() {
            finite(|| format!("{field}[{r}][{c}]"), *v)?;
        }
    }
    Ok(())
}

impl Scene {
    /// Reads, parses and validates a scene file.
    ///
    /// Errors: the file cannot be read ([`SceneError::Io`]), bad JSON or missing fields
    /// ([`SceneError::Json`], with serde's line and column), or an inconsistent scene (see
    /// [`Scene::validate`]).
    pub fn load(path: impl AsRef<Path>) -> Result<Scene, SceneError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| SceneError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_json_str(&text, path)
    }

    /// Parses and validates a scene from JSON text; `path` only labels the errors.
    pub fn from_json_str(text: &str, path: impl AsRef<Path>) -> Result<Scene, SceneError> {
        let scene: Scene = serde_json::from_str(text).map_err(|e| {
            let position = format!(" at line {} column {}", e.line(), e.column());
            let message = e.to_string();
            SceneError::Json {
                path: path.as_ref().to_path_buf(),
                line: e.line(),
                column: e.column(),
                message: message
                    .strip_suffix(&position)
                    .unwrap_or(&message)
                    .to_string(),
                near: excerpt(text, e.line(), e.column()),
            }
        })?;
        scene.validate()?;
        Ok(scene)
    }

    /// The scene as pretty-printed JSON in the file format. Non-finite numbers would be written
    /// as `null` (which [`Scene::load`] rejects), so the scene is validated first.
    pub fn to_json_string(&self) -> Result<String, SceneError> {
        self.validate()?;
        serde_json::to_string_pretty(self).map_err(|e| SceneError::Serialize(e.to_string()))
    }

    /// Validates and writes the scene as JSON (see [`Scene::to_json_string`]).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), SceneError> {
        let text = self.to_json_string()?;
        let path = path.as_ref();
        std::fs::write(path, text).map_err(|source| SceneError::Write {
            path: path.to_path_buf(),
            source,
        })
    }

    /// Where the paper's scene 1 is: the environment variable `RISKCONE_SCENE1` if set, else
    /// `../shared/data/lcss_scene1.json` relative to this crate's root.
    pub fn scene1_path() -> PathBuf {
        match std::env::var_os("RISKCONE_SCENE1") {
            Some(p) => PathBuf::from(p),
            None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/lcss_scene1.json"),
        }
    }

    /// Checks the scene's consistency: finite numbers; `dt > 0`, `horizon` in
    /// `1..=`[`MAX_HORIZON`]; ego sizes and
    /// `safe_radius` positive, `rot` a rotation matching `yaw0` (to 1e-6); `A` 4 x 4 and `B`
    /// 4 x 2 (the planar double integrator, state `(px, py, vx, vy)`); other-vehicle sizes
    /// positive; `epsilon` in (0, 0.5), `beta` in (0, 1), `big_m > 0`; per obstacle at least
    /// one mode, weights positive summing to 1 (to 1e-9); per mode at least two samples (its
    /// moments have divisor `N - 1`), `samples` equal to the rows of `x`, `y`, `yaw`, each row
    /// of `horizon` steps; ground truth at most `horizon` steps; paper trajectories of
    /// `horizon + 1` points. No other vehicles at all is valid: the plan then avoids nothing.
    pub fn validate(&self) -> Result<(), SceneError> {
        positive("dt", self.dt)?;
        if self.horizon == 0 || self.horizon > MAX_HORIZON {
            return Err(SceneError::Invalid {
                field: "horizon".to_string(),
                reason: format!("is {}, it must be from 1 to {MAX_HORIZON}", self.horizon),
            });
        }
        let e = &self.ego;
        finite_points("ego.p0", &[e.p0])?;
        finite(|| "ego.yaw0".to_string(), e.yaw0)?;
        finite(|| "ego.v0".to_string(), e.v0)?;
        positive("ego.length", e.length)?;
        positive("ego.width", e.width)?;
        positive("ego.safe_radius", e.safe_radius)?;
        finite_points("ego.rot", &e.rot)?;
        finite_points("ego.past", &e.past)?;
        let frame = Frame::from_rotation(self.rotation(), self.origin()).map_err(|err| {
            SceneError::Invalid {
                field: "ego.rot".to_string(),
                reason: err.to_string(),
            }
        })?;
        let dyaw = (frame.yaw() - e.yaw0 + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        if dyaw.abs() > 1e-6 {
            return Err(SceneError::Invalid {
                field: "ego.rot".to_string(),
                reason: format!(
                    "is a rotation by {} rad but ego.yaw0 is {}",
                    frame.yaw(),
                    e.yaw0
                ),
            });
        }
        // The planners' ego is the planar double integrator: 4 states, 2 inputs.
        matrix_shape("dynamics.A", &self.dynamics.a, STATES, STATES)?;
        matrix_shape("dynamics.B", &self.dynamics.b, STATES, INPUTS)?;
        let cl = &self.coupled_limits;
        for (name, v) in [
            ("c1", cl.c1),
            ("c2", cl.c2),
            ("c3", cl.c3),
            ("t1", cl.t1),
            ("t2", cl.t2),
            ("t3", cl.t3),
        ] {
            finite(|| format!("coupled_limits.{name}"), v)?;
        }
        positive("other_vehicle.length", self.other_vehicle.length)?;
        positive("other_vehicle.width", self.other_vehicle.width)?;
        let r = &self.risk;
        finite(|| "risk.epsilon".to_string(), r.epsilon)?;
        if !(r.epsilon > 0.0 && r.epsilon < 0.5) {
            return Err(SceneError::OutOfRange {
                field: "risk.epsilon".to_string(),
                value: r.epsilon,
                range: "(0, 0.5)",
            });
        }
        finite(|| "risk.beta".to_string(), r.beta)?;
        if !(r.beta > 0.0 && r.beta < 1.0) {
            return Err(SceneError::OutOfRange {
                field: "risk.beta".to_string(),
                value: r.beta,
                range: "(0, 1)",
            });
        }
        positive("risk.big_m", r.big_m)?;
        for (j, o) in self.obstacles.iter().enumerate() {
            self.validate_obstacle(j, o)?;
        }
        if let Some(trajs) = &self.paper_trajectories_world {
            for (name, [xs, ys]) in trajs {
                for (axis, v) in [("x", xs), ("y", ys)] {
                    if v.len() != self.horizon + 1 {
                        return Err(SceneError::Invalid {
                            field: format!("paper_trajectories_world.{name}.{axis}"),
                            reason: format!(
                                "has {} points, expected horizon + 1 = {}",
                                v.len(),
                                self.horizon + 1
                            ),
                        });
                    }
                    for (t, x) in v.iter().enumerate() {
                        finite(
                            || format!("paper_trajectories_world.{name}.{axis}[{t}]"),
                            *x,
                        )?;
                    }
                }
            }
        }
        Ok(())
    }

    fn validate_obstacle(&self, j: usize, o: &Obstacle) -> Result<(), SceneError> {
        finite_points(&format!("obstacles[{j}].p0"), &[o.p0])?;
        finite(|| format!("obstacles[{j}].yaw0"), o.yaw0)?;
        finite_points(&format!("obstacles[{j}].past"), &o.past)?;
        finite_points(&format!("obstacles[{j}].ground_truth"), &o.ground_truth)?;
        if o.ground_truth.len() > self.horizon {
            return Err(SceneError::Invalid {
                field: format!("obstacles[{j}].ground_truth"),
                reason: format!(
                    "has {} steps, more than the horizon {}",
                    o.ground_truth.len(),
                    self.horizon
                ),
            });
        }
        if o.modes.is_empty() {
            return Err(SceneError::Invalid {
                field: format!("obstacles[{j}].modes"),
                reason: "is empty".to_string(),
            });
        }
        for (k, m) in o.modes.iter().enumerate() {
            finite(|| format!("obstacles[{j}].modes[{k}].weight"), m.weight)?;
            if m.weight <= 0.0 {
                return Err(SceneError::Weight {
                    obstacle: j,
                    mode: k,
                    weight: m.weight,
                });
            }
        }
        let sum: f64 = o.modes.iter().map(|m| m.weight).sum();
        if (sum - 1.0).abs() > 1e-9 {
            return Err(SceneError::Weights { obstacle: j, sum });
        }
        for (k, m) in o.modes.iter().enumerate() {
            if m.samples < 2 && m.x.len() == m.samples {
                return Err(SceneError::Invalid {
                    field: format!("obstacles[{j}].modes[{k}].samples"),
                    reason: format!(
                        "is {}: a mode needs at least 2 samples (its moments have divisor \
                         N - 1)",
                        m.samples
                    ),
                });
            }
            if m.x.len() != m.samples || m.y.len() != m.samples || m.yaw.len() != m.samples {
                return Err(SceneError::SampleCount {
                    obstacle: j,
                    mode: k,
                    declared: m.samples,
                    x: m.x.len(),
                    y: m.y.len(),
                    yaw: m.yaw.len(),
                });
            }
            for (field, rows) in [("x", &m.x), ("y", &m.y), ("yaw", &m.yaw)] {
                for (s, row) in rows.iter().enumerate() {
                    if row.len() != self.horizon {
                        return Err(SceneError::Horizon {
                            obstacle: j,
                            mode: k,
                            sample: s,
                            field,
                            found: row.len(),
                            horizon: self.horizon,
                        });
                    }
                    // One branch-free pass over the row first: with scene 1's 14000 samples
                    // the element-wise check was a fifth of a planner build's instructions
                    // (callgrind; 3.7 M of 20 M, now 2.3 M). The element is looked for only
                    // when the row has a non-finite one.
                    if all_finite(row) {
                        continue;
                    }
                    for (t, v) in row.iter().enumerate() {
                        finite(
                            || format!("obstacles[{j}].modes[{k}].{field}[{s}][{t}]"),
                            *v,
                        )?;
                    }
                }
            }
        }
        Ok(())
    }

    fn rotation(&self) -> Matrix2<f64> {
        let r = &self.ego.rot;
        Matrix2::new(r[0][0], r[0][1], r[1][0], r[1][1])
    }

    fn origin(&self) -> Vector2<f64> {
        Vector2::new(self.ego.p0[0], self.ego.p0[1])
    }

    /// The ego frame: `world = rot * p + p0` (see the `frame` field).
    pub fn ego_frame(&self) -> Frame {
        Frame {
            rotation: self.rotation(),
            origin: self.origin(),
        }
    }

    /// A frame with world axes centred at the ego's start, `world = p + p0`: the frame in which
    /// to estimate face moments while keeping the authors' axis-aligned conventions.
    pub fn start_frame(&self) -> Frame {
        Frame::shifted(self.origin())
    }

    /// World coordinates of an ego-frame point.
    pub fn ego_to_world(&self, p: &Vector2<f64>) -> Vector2<f64> {
        self.ego_frame().to_world(p)
    }

    /// Ego-frame coordinates of a world point.
    pub fn world_to_ego(&self, p: &Vector2<f64>) -> Vector2<f64> {
        self.ego_frame().to_local(p)
    }

    /// The ego's size.
    pub fn ego_rectangle(&self) -> Rectangle {
        Rectangle {
            length: self.ego.length,
            width: self.ego.width,
        }
    }

    /// The other vehicles' size.
    pub fn other_vehicle_rectangle(&self) -> Rectangle {
        Rectangle {
            length: self.other_vehicle.length,
            width: self.other_vehicle.width,
        }
    }

    /// Number of modes of each obstacle.
    pub fn mode_counts(&self) -> Vec<usize> {
        self.obstacles.iter().map(|o| o.modes.len()).collect()
    }

    fn mode(&self, obstacle: usize, mode: usize) -> Result<&Mode, SceneError> {
        let o = self
            .obstacles
            .get(obstacle)
            .ok_or(SceneError::NoSuchIndex {
                what: "obstacle",
                index: obstacle,
                count: self.obstacles.len(),
            })?;
        o.modes.get(mode).ok_or(SceneError::NoSuchIndex {
            what: "mode",
            index: mode,
            count: o.modes.len(),
        })
    }

    /// The sampled world poses of `obstacle`'s `mode` at step `step` in `1..=horizon`.
    ///
    /// Errors: an index the scene does not have, or a mode whose arrays are shorter than the
    /// scene says (a scene that failed [`Scene::validate`]).
    pub fn poses(
        &self,
        obstacle: usize,
        mode: usize,
        step: usize,
    ) -> Result<Vec<Pose>, SceneError> {
        if step == 0 || step > self.horizon {
            return Err(SceneError::NoSuchIndex {
                what: "step",
                index: step,
                count: self.horizon,
            });
        }
        let m = self.mode(obstacle, mode)?;
        let t = step - 1;
        (0..m.x.len())
            .map(|s| {
                let row = |rows: &Vec<Vec<f64>>| rows.get(s).and_then(|r| r.get(t)).copied();
                match (row(&m.x), row(&m.y), row(&m.yaw)) {
                    (Some(x), Some(y), Some(yaw)) => Ok(Pose::new(x, y, yaw)),
                    _ => Err(SceneError::Horizon {
                        obstacle,
                        mode,
                        sample: s,
                        field: "x, y or yaw",
                        found: t,
                        horizon: self.horizon,
                    }),
                }
            })
            .collect()
    }

    /// The sampled world trajectories of `obstacle`'s `mode`: `result[s][t - 1]` is sample `s`
    /// at step `t`.
    pub fn trajectories(&self, obstacle: usize, mode: usize) -> Result<Vec<Vec<Pose>>, SceneError> {
        let m = self.mode(obstacle, mode)?;
        (0..m.x.len())
            .map(|s| {
                let (xs, ys, yaws) = (&m.x[s], m.y.get(s), m.yaw.get(s));
                match (ys, yaws) {
                    (Some(ys), Some(yaws))
                        if xs.len() == self.horizon
                            && ys.len() == self.horizon
                            && yaws.len() == self.horizon =>
                    {
                        Ok((0..self.horizon)
                            .map(|t| Pose::new(xs[t], ys[t], yaws[t]))
                            .collect())
                    }
                    _ => Err(SceneError::Horizon {
                        obstacle,
                        mode,
                        sample: s,
                        field: "x, y or yaw",
                        found: xs.len(),
                        horizon: self.horizon,
                    }),
                }
            })
            .collect()
    }

    /// An obstacle's held samples in world coordinates, for
    /// [`riskcone_validate::collision_probability`].
    pub fn obstacle_samples(&self, obstacle: usize) -> Result<ObstacleSamples, SceneError> {
        let o = self
            .obstacles
            .get(obstacle)
            .ok_or(SceneError::NoSuchIndex {
                what: "obstacle",
                index: obstacle,
                count: self.obstacles.len(),
            })?;
        let modes = (0..o.modes.len())
            .map(|k| {
                Ok(ModeSamples {
                    weight: o.modes[k].weight,
                    trajectories: self.trajectories(obstacle, k)?,
                })
            })
            .collect::<Result<Vec<_>, SceneError>>()?;
        Ok(ObstacleSamples {
            footprint: self.other_vehicle_rectangle(),
            modes,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene1() -> Option<Scene> {
        let path = Scene::scene1_path();
        if path.exists() {
            Some(Scene::load(&path).unwrap())
        } else {
            let ci = std::env::var("CI").is_ok_and(|v| v == "true");
            assert!(!ci, "scene 1 missing at {} (CI=true)", path.display());
            eprintln!(
                "note: scene 1 not found at {}; set RISKCONE_SCENE1 to test it",
                path.display()
            );
            None
        }
    }

    #[test]
    fn real_scene1_loads_with_expected_counts() {
        let Some(s) = scene1() else { return };
        // Counts from the file (inspected with python): 2 obstacles, 1 and 3 modes, 7000
        // samples each, horizon 8, dt 0.5; mode sizes 2204, 1751, 3045.
        assert_eq!(s.obstacles.len(), 2);
        assert_eq!(s.mode_counts(), vec![1, 3]);
        for o in &s.obstacles {
            assert_eq!(o.modes.iter().map(|m| m.samples).sum::<usize>(), 7000);
        }
        assert_eq!(
            s.obstacles[1]
                .modes
                .iter()
                .map(|m| m.samples)
                .collect::<Vec<_>>(),
            vec![2204, 1751, 3045]
        );
        assert_eq!((s.horizon, s.dt), (8, 0.5));
        assert!((s.ego.safe_radius - 5f64.sqrt()).abs() < 1e-12);
        let table = s.paper_table_1.as_ref().unwrap();
        assert_eq!(table["MTA"].cost, NumberOrText::Number(-11.04));
        assert_eq!(
            table["Unimodal (all methods)"].cost,
            NumberOrText::Text("infeasible".to_string())
        );
        // The paper's trajectories start at the ego's start.
        let mta = &s.paper_trajectories_world.as_ref().unwrap()["MTA"];
        assert!((mta[0][0] - s.ego.p0[0]).abs() < 1e-9);
        // First sample of obstacle 0 at step 1, as printed by python.
        let p = s.poses(0, 0, 1).unwrap();
        assert_eq!(p.len(), 7000);
        assert_eq!((p[0].x, p[0].y, p[0].yaw), (879.8766, 1415.5194, -3.09564));
        // The ego frame: the start maps to the origin, and the ego heading to +x.
        let o = s.world_to_ego(&Vector2::new(s.ego.p0[0], s.ego.p0[1]));
        assert!(o.norm() < 1e-9);
        let ahead = s.ego_to_world(&Vector2::new(1.0, 0.0)) - s.ego_to_world(&Vector2::zeros());
        assert!((ahead.y.atan2(ahead.x) - s.ego.yaw0).abs() < 1e-9);
        let samples = s.obstacle_samples(1).unwrap();
        assert_eq!(samples.len(), 7000);
        samples.validate(1, 8).unwrap();
    }

    fn tiny() -> Scene {
        synthetic::generate(
            1,
            &synthetic::SyntheticOptions {
                samples_per_vehicle: 40,
                ..Default::default()
            },
        )
        .unwrap()
    }

    #[test]
    fn load_errors() {
        let missing = Scene::load("/nonexistent/scene.json");
        assert!(matches!(missing, Err(SceneError::Io { .. })));
        let bad = Scene::from_json_str("{\n  \"about\": 3,\n}", "x.json");
        match bad {
            Err(SceneError::Json { line, column, .. }) => assert_eq!((line, column), (2, 12)),
            other => panic!("{other:?}"),
        }
        let text = tiny().to_json_string().unwrap();
        assert!(Scene::from_json_str(&text, "t").is_ok());
        // A JSON scene with a missing field names it.
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        let mut obj = v.as_object().unwrap().clone();
        obj.remove("horizon");
        let err = Scene::from_json_str(&serde_json::Value::Object(obj).to_string(), "t")
            .unwrap_err()
            .to_string();
        assert!(err.contains("missing field `horizon`"), "{err}");
    }

    #[test]
    fn validation_errors() {
        let mut s = tiny();
        s.obstacles[0].modes[0].y.pop();
        assert!(matches!(
            s.validate(),
            Err(SceneError::SampleCount {
                obstacle: 0,
                mode: 0,
                ..
            })
        ));

        let mut s = tiny();
        s.horizon = 7;
        for o in &mut s.obstacles {
            o.ground_truth.truncate(7);
        }
        assert!(matches!(
            s.validate(),
            Err(SceneError::Horizon {
                found: 8,
                horizon: 7,
                ..
            })
        ));

        let mut s = tiny();
        s.obstacles[0].modes[0].weight += 0.01;
        assert!(matches!(
            s.validate(),
            Err(SceneError::Weights { obstacle: 0, .. })
        ));

        let mut s = tiny();
        s.obstacles[1].modes[0].yaw[3][2] = f64::NAN;
        let err = s.validate().unwrap_err();
        assert!(matches!(err, SceneError::NonFinite { .. }));
        assert!(
            err.to_string().contains("obstacles[1].modes[0].yaw[3][2]"),
            "{err}"
        );
        // An infinity is found the same way, at the first sample's last step.
        let mut s = tiny();
        let last = s.horizon - 1;
        s.obstacles[0].modes[0].x[0][last] = f64::INFINITY;
        let err = s.validate().unwrap_err();
        assert!(
            err.to_string()
                .contains(&format!("obstacles[0].modes[0].x[0][{last}]")),
            "{err}"
        );

        let mut s = tiny();
        s.risk.epsilon = 0.5;
        assert!(matches!(s.validate(), Err(SceneError::OutOfRange { .. })));

        let mut s = tiny();
        s.ego.yaw0 += 0.1;
        assert!(matches!(s.validate(), Err(SceneError::Invalid { .. })));

        let mut s = tiny();
        s.dynamics.b.pop();
        assert!(matches!(s.validate(), Err(SceneError::Invalid { .. })));

        let s = tiny();
        assert!(matches!(
            s.poses(0, 0, 0),
            Err(SceneError::NoSuchIndex { what: "step", .. })
        ));
        assert!(matches!(
            s.poses(9, 0, 1),
            Err(SceneError::NoSuchIndex {
                what: "obstacle",
                ..
            })
        ));
    }

    #[test]
    fn paper_vrate_reproduced_on_scene1() {
        // End to end: faces of the authors' convention per sample, Gaussians fitted per
        // (obstacle, mode, step), 1e5 draws per group as in montecarlo_viol.m, for the paper's
        // own planned trajectories. Independent reference: the paper's Table I VRate
        // (0.045, 0.018, 0.015, 0.004 %), i.e. 45, 18, 15, 4 violating draws; tolerance four
        // Poisson standard deviations plus 2.
        use riskcone_planning::{face_samples, FaceConvention};
        use riskcone_validate::{vrate, FaceGaussian, FaceGroup, VrateOptions};
        let Some(s) = scene1() else { return };
        let ov = s.other_vehicle_rectangle();
        let frame = s.start_frame();
        let mut groups = vec![];
        for j in 0..s.obstacles.len() {
            for k in 0..s.obstacles[j].modes.len() {
                for t in 1..=s.horizon {
                    let poses = s.poses(j, k, t).unwrap();
                    let f = face_samples(&ov, &poses, FaceConvention::Authors, &frame).unwrap();
                    let faces = [0, 1, 2, 3].map(|i| FaceGaussian::fit(&f[i]).unwrap());
                    groups.push(FaceGroup {
                        obstacle: j,
                        mode: k,
                        step: t,
                        faces,
                    });
                }
            }
        }
        let table = s.paper_table_1.as_ref().unwrap();
        for (name, tr) in s.paper_trajectories_world.as_ref().unwrap() {
            let pos: Vec<Vector2<f64>> = (1..=s.horizon)
                .map(|t| frame.to_local(&Vector2::new(tr[0][t], tr[1][t])))
                .collect();
            let r = vrate(&groups, &pos, &VrateOptions::default(), None).unwrap();
            let paper = table[name].vrate_percent.unwrap() * 1000.0;
            let tol = 4.0 * paper.max(1.0).sqrt() + 2.0;
            eprintln!(
                "{name}: {} violating draws (paper {paper}), mean depth {:?} m",
                r.violating, r.mean_penetration_m
            );
            assert!(
                (r.violating as f64 - paper).abs() <= tol,
                "{name}: {}",
                r.violating
            );
        }
    }
}

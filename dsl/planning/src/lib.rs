//! Planar geometry of the planning problem: poses, rectangles, frames, and the faces of an
//! obstacle rectangle that the risk constraints are written on.
//!
//! Everything here is plain data and arithmetic; no optimisation model is built. The pieces:
//! - [`Pose`], [`Rectangle`], [`Frame`] and [`safe_radius`] (this file),
//! - [`faces`]: the four face coefficient vectors `c_i = (a_i, b_i)` of a rectangle at a pose in
//!   either [`FaceConvention`], and the uncertain coefficients `delta_i` of SPEC section 4,
//! - [`scenario_box`]: the deterministic box of the scenario approach (Ahn et al. 2022).
#![deny(missing_docs)]

pub mod faces;
pub mod scenario_box;
mod trig;

pub use trig::{sin_cos, sin_cos_batch};

pub use faces::{
    check_delta_inputs, delta_from_face, delta_samples, face_coefficients, face_samples,
    for_each_delta, is_outside, opposite_offsets, pose_deltas, pose_deltas_sc, samples_to_matrix,
    FaceConvention,
};
pub use scenario_box::ScenarioBox;

use nalgebra::{Matrix2, Vector2, Vector3};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Errors of the planning geometry.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum PlanningError {
    /// A number that must be finite is NaN or infinite.
    #[error("{what} is not finite ({value})")]
    NonFinite {
        /// Which quantity.
        what: String,
        /// The offending value.
        value: f64,
    },
    /// A rectangle side is zero or negative.
    #[error("rectangle {what} must be positive, got {value}")]
    NonPositiveSize {
        /// `length` or `width`.
        what: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A safety margin is negative.
    #[error("safety margin must be non-negative, got {0}")]
    NegativeMargin(f64),
    /// An operation that needs at least one sampled pose got none.
    #[error("no sampled poses given")]
    NoSamples,
    /// A matrix given as a frame rotation is not a proper rotation.
    #[error("matrix is not a rotation (|R^T R - I| = {orthogonality_error:e}, det = {det})")]
    NotARotation {
        /// Largest entry of `|R^T R - I|`.
        orthogonality_error: f64,
        /// Determinant of the matrix.
        det: f64,
    },
}

pub(crate) fn check_finite(what: impl FnOnce() -> String, value: f64) -> Result<(), PlanningError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(PlanningError::NonFinite {
            what: what(),
            value,
        })
    }
}

/// A planar pose: position `(x, y)` in metres and heading `yaw` in radians, measured from the
/// x axis counter-clockwise. The vehicle's heading vector is `(cos yaw, sin yaw)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// x coordinate of the centre.
    pub x: f64,
    /// y coordinate of the centre.
    pub y: f64,
    /// Heading angle in radians.
    pub yaw: f64,
}

impl Pose {
    /// A pose from its three numbers.
    pub fn new(x: f64, y: f64, yaw: f64) -> Self {
        Self { x, y, yaw }
    }

    /// The centre as a vector.
    pub fn position(&self) -> Vector2<f64> {
        Vector2::new(self.x, self.y)
    }

    /// The unit heading vector `(cos yaw, sin yaw)`.
    pub fn heading(&self) -> Vector2<f64> {
        Vector2::new(self.yaw.cos(), self.yaw.sin())
    }

    /// True when every component is finite (no NaN or infinity).
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.yaw.is_finite()
    }

    /// `Err` when a component is NaN or infinite; `what` names the pose in the message.
    pub fn check_finite(&self, what: &str) -> Result<(), PlanningError> {
        check_finite(|| format!("{what}.x"), self.x)?;
        check_finite(|| format!("{what}.y"), self.y)?;
        check_finite(|| format!("{what}.yaw"), self.yaw)
    }
}

/// A rectangle's size: `length` along its heading, `width` across it, in metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rectangle {
    /// Side along the heading.
    pub length: f64,
    /// Side across the heading.
    pub width: f64,
}

impl Rectangle {
    /// A rectangle with positive, finite sides.
    ///
    /// ```
    /// use riskcone_planning::Rectangle;
    /// assert!(Rectangle::new(4.0, 2.0).is_ok());
    /// assert!(Rectangle::new(4.0, -2.0).is_err());
    /// ```
    pub fn new(length: f64, width: f64) -> Result<Self, PlanningError> {
        let r = Self { length, width };
        r.validate()?;
        Ok(r)
    }

    /// `Err` unless both sides are finite and positive.
    pub fn validate(&self) -> Result<(), PlanningError> {
        for (what, value) in [("length", self.length), ("width", self.width)] {
            check_finite(|| format!("rectangle {what}"), value)?;
            if value <= 0.0 {
                return Err(PlanningError::NonPositiveSize { what, value });
            }
        }
        Ok(())
    }

    /// Half the diagonal, the radius of the circle through the corners.
    pub fn half_diagonal(&self) -> f64 {
        0.5 * self.length.hypot(self.width)
    }

    /// The four corners of the true footprint at `pose` (length along the heading), counter-
    /// clockwise starting front-left: front-left, rear-left, rear-right, front-right.
    pub fn corners(&self, pose: &Pose) -> [Vector2<f64>; 4] {
        let h = pose.heading();
        let n = Vector2::new(-h.y, h.x);
        let c = pose.position();
        let (hl, hw) = (0.5 * self.length, 0.5 * self.width);
        [
            c + h * hl + n * hw,
            c - h * hl + n * hw,
            c - h * hl - n * hw,
            c + h * hl - n * hw,
        ]
    }
}

/// The safety margin of the paper: the ego is treated as a disc of half its diagonal, so the ego
/// centre must keep this distance from an obstacle face. For the paper's 4 m x 2 m ego it is
/// `sqrt(5) = 2.2360679...` m, the value stored in the scene file.
pub fn safe_radius(ego: Rectangle) -> f64 {
    ego.half_diagonal()
}

/// A planar rigid frame: `world = rotation * local + origin`.
///
/// Face coefficients are affine forms `c^T [p; 1]`; [`Frame::express`] rewrites such a form in
/// the frame's local coordinates without changing its value, which is how moments are estimated
/// near the ego's start instead of about 1e3 m from the world origin (SPEC, Numerics).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    /// Rotation from local to world axes.
    pub rotation: Matrix2<f64>,
    /// World position of the local origin.
    pub origin: Vector2<f64>,
}

impl Frame {
    /// The world frame itself.
    pub fn identity() -> Self {
        Self {
            rotation: Matrix2::identity(),
            origin: Vector2::zeros(),
        }
    }

    /// A frame translated to `origin`, axes parallel to the world's: `world = local + origin`.
    pub fn shifted(origin: Vector2<f64>) -> Self {
        Self {
            rotation: Matrix2::identity(),
            origin,
        }
    }

    /// A frame whose x axis points along `yaw` in world coordinates, with origin `origin`.
    pub fn from_yaw(yaw: f64, origin: Vector2<f64>) -> Self {
        let (s, c) = yaw.sin_cos();
        Self {
            rotation: Matrix2::new(c, -s, s, c),
            origin,
        }
    }

    /// A frame from a rotation matrix given row-major, checked to be a proper rotation to 1e-9.
    pub fn from_rotation(
        rotation: Matrix2<f64>,
        origin: Vector2<f64>,
    ) -> Result<Self, PlanningError> {
        for v in rotation.iter().chain(origin.iter()) {
            check_finite(|| "frame entry".to_string(), *v)?;
        }
        let err = (rotation.transpose() * rotation - Matrix2::identity()).amax();
        let det = rotation.determinant();
        if err > 1e-9 || (det - 1.0).abs() > 1e-9 {
            return Err(PlanningError::NotARotation {
                orthogonality_error: err,
                det,
            });
        }
        Ok(Self { rotation, origin })
    }

    /// The heading of the local x axis in world coordinates.
    pub fn yaw(&self) -> f64 {
        self.rotation[(1, 0)].atan2(self.rotation[(0, 0)])
    }

    /// World coordinates of a local point.
    pub fn to_world(&self, local: &Vector2<f64>) -> Vector2<f64> {
        self.rotation * local + self.origin
    }

    /// Local coordinates of a world point.
    pub fn to_local(&self, world: &Vector2<f64>) -> Vector2<f64> {
        self.rotation.transpose() * (world - self.origin)
    }

    /// A world pose expressed in the local frame (yaw relative to the frame's x axis).
    pub fn pose_to_local(&self, world: &Pose) -> Pose {
        let p = self.to_local(&world.position());
        Pose::new(p.x, p.y, world.yaw - self.yaw())
    }

    /// A local pose expressed in world coordinates.
    pub fn pose_to_world(&self, local: &Pose) -> Pose {
        let p = self.to_world(&local.position());
        Pose::new(p.x, p.y, local.yaw + self.yaw())
    }

    /// Rewrites an affine form on world points, `c^T [p_world; 1]`, as a form on local points:
    /// with `p_world = R p' + o`, `c^T [p_world; 1] = (R^T c_a)^T p' + (c_a . o + c_b)`, so the
    /// result is `(R^T c_a, c_b + c_a . o)`. Applies equally to face coefficients `c` and to the
    /// uncertain `delta` of the risk constraint.
    ///
    /// ```
    /// use nalgebra::{Vector2, Vector3};
    /// use riskcone_planning::Frame;
    /// let f = Frame::shifted(Vector2::new(100.0, 0.0));
    /// // x - 101 >= 0 in the world is x' - 1 >= 0 locally.
    /// let c = f.express(&Vector3::new(1.0, 0.0, -101.0));
    /// assert_eq!(c, Vector3::new(1.0, 0.0, -1.0));
    /// ```
    pub fn express(&self, c: &Vector3<f64>) -> Vector3<f64> {
        let a = Vector2::new(c.x, c.y);
        let a_local = self.rotation.transpose() * a;
        Vector3::new(a_local.x, a_local.y, c.z + a.dot(&self.origin))
    }
}

impl Default for Frame {
    fn default() -> Self {
        Self::identity()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn safe_radius_of_paper_ego_is_sqrt5() {
        // The scene file stores 2.23606797749979 for the 4 m x 2 m ego; sqrt(4^2+2^2)/2 = sqrt(5).
        let r = safe_radius(Rectangle::new(4.0, 2.0).unwrap());
        assert!((r - 2.23606797749979).abs() < 1e-14);
    }

    #[test]
    fn rectangle_rejects_bad_sides() {
        assert!(matches!(
            Rectangle::new(0.0, 1.0),
            Err(PlanningError::NonPositiveSize { what: "length", .. })
        ));
        assert!(matches!(
            Rectangle::new(1.0, f64::NAN),
            Err(PlanningError::NonFinite { .. })
        ));
    }

    #[test]
    fn corners_at_yaw_90_degrees() {
        // Length 4 along +y, width 2 along x, centred at (1, 1): x in [0, 2], y in [-1, 3].
        let r = Rectangle::new(4.0, 2.0).unwrap();
        let c = r.corners(&Pose::new(1.0, 1.0, std::f64::consts::FRAC_PI_2));
        let expected = [(0.0, 3.0), (0.0, -1.0), (2.0, -1.0), (2.0, 3.0)];
        for (got, (x, y)) in c.iter().zip(expected) {
            assert!(
                (got.x - x).abs() < 1e-12 && (got.y - y).abs() < 1e-12,
                "{got}"
            );
        }
    }

    #[test]
    fn frame_round_trip_and_express() {
        let f = Frame::from_yaw(0.3, Vector2::new(800.0, 1400.0));
        let p = Vector2::new(3.0, -2.0);
        let w = f.to_world(&p);
        assert!((f.to_local(&w) - p).norm() < 1e-12);
        // The form value is frame independent.
        let c = Vector3::new(0.6, -0.8, 17.0);
        let world_value = c.x * w.x + c.y * w.y + c.z;
        let cl = f.express(&c);
        let local_value = cl.x * p.x + cl.y * p.y + cl.z;
        assert!((world_value - local_value).abs() < 1e-9);
        let pose = Pose::new(w.x, w.y, 1.0);
        let back = f.pose_to_world(&f.pose_to_local(&pose));
        assert!((back.x - pose.x).abs() < 1e-9 && (back.yaw - 1.0).abs() < 1e-12);
    }

    #[test]
    fn from_rotation_checks_orthogonality() {
        let ok = Frame::from_rotation(
            Matrix2::new(
                0.7375852118529899,
                0.6752540671893655,
                -0.6752540671893655,
                0.7375852118529899,
            ),
            Vector2::zeros(),
        )
        .unwrap();
        // Scene 1's ego yaw0 is -0.7413091059993828 rad.
        assert!((ok.yaw() - (-0.7413091059993828)).abs() < 1e-12);
        assert!(matches!(
            Frame::from_rotation(Matrix2::new(1.0, 0.0, 0.0, -1.0), Vector2::zeros()),
            Err(PlanningError::NotARotation { .. })
        ));
    }
}

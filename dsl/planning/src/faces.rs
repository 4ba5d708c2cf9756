//! The four faces of an obstacle rectangle and the uncertain coefficients of the risk constraint.
//!
//! A face is an affine form `c^T [p; 1] = a . p + b` with `c = (a, b)` in R^3; the ego point `p`
//! is outside face `i` with margin `m` when `a_i . p + b_i >= m`. The ego is safe from the
//! obstacle when it is outside at least one face (SPEC section 3). With the uncertain
//! coefficient `delta_i = (-a_i, -b_i + safe_radius)`, "outside face `i` with margin
//! `safe_radius`" reads `delta_i^T [p; 1] <= 0`, the form of SPEC section 1.

use nalgebra::{DMatrix, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use super::{check_finite, Frame, PlanningError, Pose, Rectangle};

/// How the four faces of an obstacle rectangle are built from its pose.
///
/// The two conventions describe different boxes. With `th` the obstacle's yaw:
/// - [`FaceConvention::Footprint`] is the vehicle's true footprint: length along the heading
///   `(cos th, sin th)`, width across it, outward unit normals.
/// - [`FaceConvention::Authors`] is the formula of the authors' code (the scene file's "faces"
///   field), which made the paper's Table I: half size `W/2` along `(cos th, -sin th)` and `L/2`
///   along `(sin th, cos th)`. That is the true footprint of a vehicle of yaw `pi/2 - th`: the
///   heading mirrored about the x axis and rotated by 90 degrees, so the box coincides with the
///   footprint only when `th = pi/4 (mod pi)`. A vehicle driving along the x axis (scene 1) is
///   modelled with its length along y.
///
/// Reproducing the paper needs `Authors`; `Footprint` is the geometrically right box.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum FaceConvention {
    /// The scene file's formulas, exactly: with `W` the width and `L` the length,
    /// `a_1 = (cos th, -sin th)`, `b_1 = -cos th cx + sin th cy - W/2`;
    /// `a_2 = (sin th, cos th)`, `b_2 = -sin th cx - cos th cy - L/2`;
    /// `a_3 = -a_1`, `b_3 = cos th cx - sin th cy - W/2`;
    /// `a_4 = -a_2`, `b_4 = sin th cx + cos th cy - L/2`.
    Authors,
    /// The true footprint, faces in the order front, left, rear, right: with `h = (cos th,
    /// sin th)`, `n = (-sin th, cos th)` and `c` the centre,
    /// `a_1 = h`, `b_1 = -h.c - L/2`; `a_2 = n`, `b_2 = -n.c - W/2`;
    /// `a_3 = -h`, `b_3 = h.c - L/2`; `a_4 = -n`, `b_4 = n.c - W/2`.
    Footprint,
}

/// The four face coefficient vectors `c_i = (a_i, b_i)` of `rect` at `pose`, in the coordinates
/// of the pose. The ego point `p` is outside face `i` with margin `m` when
/// `a_i . p + b_i >= m` (see [`is_outside`]). The normals `a_i` are unit vectors in both
/// conventions. Non-finite input gives non-finite output; [`face_samples`] checks its input.
///
/// ```
/// use riskcone_planning::{face_coefficients, FaceConvention, Pose, Rectangle};
/// let rect = Rectangle::new(4.5, 2.5).unwrap();
/// let c = face_coefficients(&rect, &Pose::new(0.0, 0.0, 0.0), FaceConvention::Footprint);
/// // The front face of a vehicle heading +x at the origin is x = 2.25.
/// assert_eq!((c[0].x, c[0].y, c[0].z), (1.0, 0.0, -2.25));
/// ```
pub fn face_coefficients(
    rect: &Rectangle,
    pose: &Pose,
    convention: FaceConvention,
) -> [Vector3<f64>; 4] {
    let (s, c) = pose.yaw.sin_cos();
    faces_at(rect, pose.x, pose.y, s, c, convention)
}

/// [`face_coefficients`] at centre `(cx, cy)` with `(s, c)` the sine and cosine of the yaw.
#[inline(always)]
fn faces_at(
    rect: &Rectangle,
    cx: f64,
    cy: f64,
    s: f64,
    c: f64,
    convention: FaceConvention,
) -> [Vector3<f64>; 4] {
    let (hl, hw) = (0.5 * rect.length, 0.5 * rect.width);
    match convention {
        FaceConvention::Authors => [
            Vector3::new(c, -s, -c * cx + s * cy - hw),
            Vector3::new(s, c, -s * cx - c * cy - hl),
            Vector3::new(-c, s, c * cx - s * cy - hw),
            Vector3::new(-s, -c, s * cx + c * cy - hl),
        ],
        FaceConvention::Footprint => {
            let hc = c * cx + s * cy;
            let nc = -s * cx + c * cy;
            [
                Vector3::new(c, s, -hc - hl),
                Vector3::new(-s, c, -nc - hw),
                Vector3::new(-c, -s, hc - hl),
                Vector3::new(s, -c, nc - hw),
            ]
        }
    }
}

/// Whether `p` is outside the face `c = (a, b)` with margin `margin`: `a . p + b >= margin`.
pub fn is_outside(c: &Vector3<f64>, p: &Vector2<f64>, margin: f64) -> bool {
    c.x * p.x + c.y * p.y + c.z >= margin
}

/// The uncertain coefficient of the risk constraint for face `c = (a, b)`:
/// `delta = (-a, -b + safe_radius)`, so that `delta^T [p; 1] <= 0` exactly when `p` is outside
/// the face with margin `safe_radius` (SPEC section 4).
pub fn delta_from_face(c: &Vector3<f64>, safe_radius: f64) -> Vector3<f64> {
    Vector3::new(-c.x, -c.y, -c.z + safe_radius)
}

/// Face coefficient samples of one (obstacle, mode, step): for every sampled world pose, the four
/// faces of [`face_coefficients`], expressed in `frame`'s local coordinates (see
/// [`Frame::express`]): `result[i][s]` is face `i` of sample `s`, and
/// `result[i][s]^T [p_local; 1]` equals the world form at `p_world = frame.to_world(p_local)`.
///
/// The obstacle centre is shifted to the frame origin before the faces are built, so the
/// offsets `b` never carry the large world coordinates (about 1e3 m in scene 1) whose
/// differences would lose digits; then the normals are rotated. That equals expressing the world
/// coefficients, for both conventions: a translation only changes `b` by `a . origin` in
/// either, while the rotation is applied to the world normals (the authors' convention is not
/// rotation covariant, so the faces are never rebuilt from a rotated yaw).
///
/// Errors: no poses, a non-finite pose.
pub fn face_samples(
    rect: &Rectangle,
    poses: &[Pose],
    convention: FaceConvention,
    frame: &Frame,
) -> Result<[Vec<Vector3<f64>>; 4], PlanningError> {
    if poses.is_empty() {
        return Err(PlanningError::NoSamples);
    }
    rect.validate()?;
    let rt = frame.rotation.transpose();
    let mut out: [Vec<Vector3<f64>>; 4] = std::array::from_fn(|_| Vec::with_capacity(poses.len()));
    for (s, pose) in poses.iter().enumerate() {
        // The message is built only for a bad pose: formatting it for every sample cost a
        // fifth of compiling scene 1.
        if !pose.is_finite() {
            pose.check_finite(&format!("pose {s}"))?;
        }
        let shifted = Pose::new(pose.x - frame.origin.x, pose.y - frame.origin.y, pose.yaw);
        for (i, c) in face_coefficients(rect, &shifted, convention)
            .iter()
            .enumerate()
        {
            let a = rt * Vector2::new(c.x, c.y);
            out[i].push(Vector3::new(a.x, a.y, c.z));
        }
    }
    Ok(out)
}

/// Samples of the uncertain coefficients `delta_i = (-a_i, -b_i + safe_radius)` of one
/// (obstacle, mode, step), one set per face: `result[i][s]` belongs to face `i` and sampled pose
/// `s`. The ego is outside face `i` of sample `s` with margin `safe_radius` exactly when
/// `result[i][s]^T [p_local; 1] <= 0`, with `p_local` the ego position in `frame`
/// (`Frame::identity()` for world coordinates, `Frame::shifted(p0)` to estimate moments near the
/// ego's start as SPEC Numerics recommends: there `b' = b + a . p0`). See [`face_samples`] for
/// how the frame is applied; [`samples_to_matrix`] gives the N x 3 matrix of one face.
///
/// Errors: no poses, a non-finite pose, a non-finite or negative `safe_radius`.
///
/// ```
/// use nalgebra::Vector2;
/// use riskcone_planning::{delta_samples, FaceConvention, Frame, Pose, Rectangle};
/// let rect = Rectangle::new(4.5, 2.5).unwrap();
/// let poses = [Pose::new(1000.0, 0.0, 0.0)];
/// let frame = Frame::shifted(Vector2::new(1000.0, 0.0));
/// let d = delta_samples(&rect, &poses, FaceConvention::Footprint, 1.0, &frame).unwrap();
/// // Front face x' = 2.25: outside with margin 1 when -x' + 2.25 + 1 <= 0.
/// assert_eq!((d[0][0].x, d[0][0].y, d[0][0].z), (-1.0, -0.0, 3.25));
/// ```
pub fn delta_samples(
    rect: &Rectangle,
    poses: &[Pose],
    convention: FaceConvention,
    safe_radius: f64,
    frame: &Frame,
) -> Result<[Vec<Vector3<f64>>; 4], PlanningError> {
    check_finite(|| "safe_radius".to_string(), safe_radius)?;
    if safe_radius < 0.0 {
        return Err(PlanningError::NegativeMargin(safe_radius));
    }
    let faces = face_samples(rect, poses, convention, frame)?;
    Ok(faces.map(|f| f.iter().map(|c| delta_from_face(c, safe_radius)).collect()))
}

/// The uncertain coefficients of faces 1 and 2 (`result[0]`, `result[1]`) of `rect` at one
/// world `pose`, in `frame`: the values [`delta_samples`] gives for that pose, to within an
/// ulp (the yaw's sine and cosine come from an inlined fdlibm `sincos`, not a libm call, which
/// was half the cost of estimating scene 1's moments). Faces 3 and 4 follow from them
/// ([`opposite_offsets`]). For estimating moments as the poses are read, without storing the
/// samples ([`for_each_delta`]).
#[inline]
pub fn pose_deltas(
    rect: &Rectangle,
    pose: &Pose,
    convention: FaceConvention,
    safe_radius: f64,
    frame: &Frame,
) -> [Vector3<f64>; 2] {
    let sc = crate::trig::sin_cos(pose.yaw);
    pose_deltas_sc(rect, pose, sc, convention, safe_radius, frame)
}

/// [`pose_deltas`] with the sine and cosine of the pose's yaw given, `sc = (sin, cos)` (from
/// [`sin_cos_batch`](crate::sin_cos_batch) over a row of poses).
#[inline]
pub fn pose_deltas_sc(
    rect: &Rectangle,
    pose: &Pose,
    sc: (f64, f64),
    convention: FaceConvention,
    safe_radius: f64,
    frame: &Frame,
) -> [Vector3<f64>; 2] {
    let rt = frame.rotation.transpose();
    let (s, c) = sc;
    let c = faces_at(
        rect,
        pose.x - frame.origin.x,
        pose.y - frame.origin.y,
        s,
        c,
        convention,
    );
    std::array::from_fn(|i| {
        let a = rt * Vector2::new(c[i].x, c[i].y);
        delta_from_face(&Vector3::new(a.x, a.y, c[i].z), safe_radius)
    })
}

/// The offsets `o_1`, `o_2` with `delta_3 = o_1 - delta_1` and `delta_4 = o_2 - delta_2` for
/// every pose and frame: opposite faces of a rectangle have opposite normals (`a_3 = -a_1`,
/// exactly, also after the frame's rotation) and offsets whose sum `b_1 + b_3` does not
/// depend on the pose (minus the width, or the length, in either convention), so
/// `o_i = (0, 0, 2 safe_radius - (b_i + b_{i+2}))`. Opposite faces therefore share one
/// covariance.
pub fn opposite_offsets(
    rect: &Rectangle,
    convention: FaceConvention,
    safe_radius: f64,
) -> [Vector3<f64>; 2] {
    let c = face_coefficients(rect, &Pose::new(0.0, 0.0, 0.0), convention);
    std::array::from_fn(|i| Vector3::new(0.0, 0.0, 2.0 * safe_radius - (c[i].z + c[i + 2].z)))
}

/// The checks of [`for_each_delta`] that do not depend on the poses, for a caller that
/// calls [`pose_deltas`] itself: a valid rectangle, a finite non-negative `safe_radius`.
///
/// Errors: a bad rectangle, a non-finite or negative `safe_radius`.
pub fn check_delta_inputs(rect: &Rectangle, safe_radius: f64) -> Result<(), PlanningError> {
    check_finite(|| "safe_radius".to_string(), safe_radius)?;
    if safe_radius < 0.0 {
        return Err(PlanningError::NegativeMargin(safe_radius));
    }
    rect.validate()
}

/// Calls `f` with [`pose_deltas`] of every pose, in order, storing nothing: one pass for
/// moments estimated as the poses are read (the faces of [`delta_samples`] without its four
/// vectors). Returns the number of poses.
///
/// Errors: no poses, a non-finite pose (named by its index), a non-finite or negative
/// `safe_radius`, a bad rectangle.
pub fn for_each_delta(
    rect: &Rectangle,
    poses: impl IntoIterator<Item = Pose>,
    convention: FaceConvention,
    safe_radius: f64,
    frame: &Frame,
    mut f: impl FnMut([Vector3<f64>; 2]),
) -> Result<usize, PlanningError> {
    check_delta_inputs(rect, safe_radius)?;
    let mut n = 0;
    for pose in poses {
        // The message is built only for a bad pose (see face_samples).
        if !pose.is_finite() {
            pose.check_finite(&format!("pose {n}"))?;
        }
        f(pose_deltas(rect, &pose, convention, safe_radius, frame));
        n += 1;
    }
    if n == 0 {
        return Err(PlanningError::NoSamples);
    }
    Ok(n)
}

/// The samples of one face as an N x 3 matrix, one sample per row.
pub fn samples_to_matrix(samples: &[Vector3<f64>]) -> DMatrix<f64> {
    DMatrix::from_fn(samples.len(), 3, |r, c| samples[r][c])
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn ov() -> Rectangle {
        Rectangle::new(4.5, 2.5).unwrap()
    }

    fn outside_set(faces: &[Vector3<f64>; 4], p: Vector2<f64>, m: f64) -> Vec<usize> {
        (0..4).filter(|&i| is_outside(&faces[i], &p, m)).collect()
    }

    #[test]
    fn yaw_zero_by_hand() {
        // Centre (10, 5), L = 4.5, W = 2.5, yaw 0.
        // Authors (from the file's formulas): x - 11.25, y - 7.25, -x + 8.75, -y + 2.75,
        // i.e. x in [8.75, 11.25], y in [2.75, 7.25] (width along x).
        // Footprint: x in [7.75, 12.25], y in [3.75, 6.25].
        let pose = Pose::new(10.0, 5.0, 0.0);
        let a = face_coefficients(&ov(), &pose, FaceConvention::Authors);
        let expect_a = [
            [1.0, 0.0, -11.25],
            [0.0, 1.0, -7.25],
            [-1.0, 0.0, 8.75],
            [0.0, -1.0, 2.75],
        ];
        let f = face_coefficients(&ov(), &pose, FaceConvention::Footprint);
        let expect_f = [
            [1.0, 0.0, -12.25],
            [0.0, 1.0, -6.25],
            [-1.0, 0.0, 7.75],
            [0.0, -1.0, 3.75],
        ];
        for i in 0..4 {
            for k in 0..3 {
                assert!((a[i][k] - expect_a[i][k]).abs() < 1e-12, "authors {i} {k}");
                assert!(
                    (f[i][k] - expect_f[i][k]).abs() < 1e-12,
                    "footprint {i} {k}"
                );
            }
        }
        // (12, 5): inside the footprint, outside the authors' face 1 only.
        assert_eq!(
            outside_set(&f, Vector2::new(12.0, 5.0), 0.0),
            Vec::<usize>::new()
        );
        assert_eq!(outside_set(&a, Vector2::new(12.0, 5.0), 0.0), vec![0]);
        // (10, 7): outside the footprint's left face only, inside the authors' box.
        assert_eq!(outside_set(&f, Vector2::new(10.0, 7.0), 0.0), vec![1]);
        assert_eq!(
            outside_set(&a, Vector2::new(10.0, 7.0), 0.0),
            Vec::<usize>::new()
        );
    }

    #[test]
    fn yaw_90_by_hand() {
        // Heading +y at the origin. Footprint: y - 2.25, -x - 1.25, -y - 2.25, x - 1.25.
        // Authors: -y - 1.25, x - 2.25, y - 1.25, -x - 2.25 (length along x).
        let pose = Pose::new(0.0, 0.0, FRAC_PI_2);
        let f = face_coefficients(&ov(), &pose, FaceConvention::Footprint);
        let a = face_coefficients(&ov(), &pose, FaceConvention::Authors);
        let p = Vector2::new(2.0, 0.5);
        // Footprint: only the right face, by 0.75.
        assert_eq!(outside_set(&f, p, 0.0), vec![3]);
        assert!((f[3].x * p.x + f[3].y * p.y + f[3].z - 0.75).abs() < 1e-12);
        assert_eq!(outside_set(&f, p, 0.76), Vec::<usize>::new());
        // Authors: x - 2.25 = -0.25, inside.
        assert_eq!(outside_set(&a, p, 0.0), Vec::<usize>::new());
        assert_eq!(outside_set(&a, Vector2::new(0.0, 1.5), 0.0), vec![2]);
    }

    #[test]
    fn authors_box_is_footprint_at_mirrored_yaw() {
        // The claim in FaceConvention's docs: Authors at th = Footprint at pi/2 - th, with faces
        // [1, 2, 3, 4] = footprint [4, 1, 2, 3] (right, front, left, rear).
        for &(x, y, th) in &[(3.0, -2.0, 0.3), (881.5, 1415.6, 2.96), (-5.0, 7.0, -1.2)] {
            let a = face_coefficients(&ov(), &Pose::new(x, y, th), FaceConvention::Authors);
            let f = face_coefficients(
                &ov(),
                &Pose::new(x, y, FRAC_PI_2 - th),
                FaceConvention::Footprint,
            );
            for (i, j) in [(0, 3), (1, 0), (2, 1), (3, 2)] {
                assert!((a[i] - f[j]).amax() < 1e-9, "th {th} face {i}");
            }
        }
        // They coincide at th = pi/4 only (up to order).
        let a = face_coefficients(
            &ov(),
            &Pose::new(0.0, 0.0, PI / 4.0),
            FaceConvention::Authors,
        );
        let f = face_coefficients(
            &ov(),
            &Pose::new(0.0, 0.0, PI / 4.0),
            FaceConvention::Footprint,
        );
        assert!((a[1] - f[0]).amax() < 1e-12);
    }

    #[test]
    fn delta_sign_and_frame() {
        let poses = [
            Pose::new(880.0, 1415.0, 2.9),
            Pose::new(879.0, 1416.0, -3.1),
        ];
        let r = 2.23606797749979;
        let origin = Vector2::new(859.2, 1431.0);
        let world = delta_samples(
            &ov(),
            &poses,
            FaceConvention::Authors,
            r,
            &Frame::identity(),
        )
        .unwrap();
        let shifted = delta_samples(
            &ov(),
            &poses,
            FaceConvention::Authors,
            r,
            &Frame::shifted(origin),
        )
        .unwrap();
        let rotated = delta_samples(
            &ov(),
            &poses,
            FaceConvention::Authors,
            r,
            &Frame::from_yaw(-0.74, origin),
        )
        .unwrap();
        let rot_frame = Frame::from_yaw(-0.74, origin);
        let p_local = Vector2::new(6.0, -1.5);
        let p_world = rot_frame.to_world(&p_local);
        let p_shift = p_world - origin;
        for i in 0..4 {
            for s in 0..2 {
                let dw = world[i][s];
                let vw = dw.x * p_world.x + dw.y * p_world.y + dw.z;
                let ds = shifted[i][s];
                let vs = ds.x * p_shift.x + ds.y * p_shift.y + ds.z;
                let dr = rotated[i][s];
                let vr = dr.x * p_local.x + dr.y * p_local.y + dr.z;
                assert!((vw - vs).abs() < 1e-9 && (vw - vr).abs() < 1e-9);
                // b' = b + a . origin (delta components).
                assert!((ds.z - (dw.z + dw.x * origin.x + dw.y * origin.y)).abs() < 1e-9);
                // Sign: delta^T q <= 0 exactly when outside the face with margin r.
                let c = face_coefficients(&ov(), &poses[s], FaceConvention::Authors)[i];
                assert_eq!(vw <= 0.0, is_outside(&c, &p_world, r));
            }
        }
        let m = samples_to_matrix(&shifted[2]);
        assert_eq!(m.shape(), (2, 3));
        assert_eq!(m[(1, 2)], shifted[2][1].z);
    }

    #[test]
    fn streamed_deltas_equal_the_stored_ones_and_opposite_faces_are_reflections() {
        let poses = [
            Pose::new(880.0, 1415.0, 2.9),
            Pose::new(879.0, 1416.0, -3.1),
            Pose::new(-3.0, 2.0, 0.7),
        ];
        let r = 2.23606797749979;
        for convention in [FaceConvention::Authors, FaceConvention::Footprint] {
            for frame in [
                Frame::identity(),
                Frame::shifted(Vector2::new(859.2, 1431.0)),
                Frame::from_yaw(-0.74, Vector2::new(859.2, 1431.0)),
            ] {
                let stored = delta_samples(&ov(), &poses, convention, r, &frame).unwrap();
                let mut streamed = Vec::new();
                let n = for_each_delta(&ov(), poses, convention, r, &frame, |d| streamed.push(d))
                    .unwrap();
                assert_eq!(n, 3);
                let o = opposite_offsets(&ov(), convention, r);
                for (s, d) in streamed.iter().enumerate() {
                    // To within the ulps of sin and cos, times offsets of about 1e3.
                    assert!((d[0] - stored[0][s]).amax() < 1e-12);
                    assert!((d[1] - stored[1][s]).amax() < 1e-12);
                    // The offsets, against the stored faces 3 and 4.
                    for i in 0..2 {
                        assert!((o[i] - d[i] - stored[i + 2][s]).amax() < 1e-9);
                    }
                }
            }
        }
        // By hand (Authors, W = 2.5, L = 4.5): b_1 + b_3 = -W, b_2 + b_4 = -L.
        let o = opposite_offsets(&ov(), FaceConvention::Authors, 1.0);
        assert_eq!(o[0], Vector3::new(0.0, 0.0, 4.5));
        assert_eq!(o[1], Vector3::new(0.0, 0.0, 6.5));
        let f = Frame::identity();
        let none: [Pose; 0] = [];
        assert_eq!(
            for_each_delta(&ov(), none, FaceConvention::Authors, 1.0, &f, |_| {}),
            Err(PlanningError::NoSamples)
        );
        assert!(for_each_delta(
            &ov(),
            [Pose::new(0.0, f64::NAN, 0.0)],
            FaceConvention::Authors,
            1.0,
            &f,
            |_| {}
        )
        .is_err());
        assert!(matches!(
            for_each_delta(&ov(), poses, FaceConvention::Authors, -1.0, &f, |_| {}),
            Err(PlanningError::NegativeMargin(_))
        ));
    }

    #[test]
    fn delta_samples_errors() {
        let f = Frame::identity();
        assert_eq!(
            delta_samples(&ov(), &[], FaceConvention::Footprint, 1.0, &f),
            Err(PlanningError::NoSamples)
        );
        assert!(matches!(
            delta_samples(
                &ov(),
                &[Pose::new(0.0, f64::NAN, 0.0)],
                FaceConvention::Footprint,
                1.0,
                &f
            ),
            Err(PlanningError::NonFinite { .. })
        ));
        assert_eq!(
            delta_samples(
                &ov(),
                &[Pose::new(0.0, 0.0, 0.0)],
                FaceConvention::Footprint,
                -1.0,
                &f
            ),
            Err(PlanningError::NegativeMargin(-1.0))
        );
    }
}

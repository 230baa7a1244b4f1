//! The grasp: a 6-DoF pose R = [X, Y, Z], T with a width and a depth
//! (thesis 6.4: X approach, Y closing, Z = X x Y), its score and the object
//! it belongs to.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::gripper_collision::GripperGeometry;

/// A parallel-jaw grasp in some frame (the scene frame unless said otherwise).
///
/// Columns of `rotation`: X (approach, into the object), Y (closing, from
/// one finger to the other), Z = X x Y. `translation` T is where the grasp
/// enters the object; the fingertips reach T + `depth` X and the fingers
/// close across Y on `width` (GraspNet's convention, the one the simulated
/// grasp rule reads).
///
/// Serialised as DESIGN's grasp record: `rotation` (3x3, row-major),
/// `translation`, `width`, `depth`, `score`, `object`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(into = "GraspRecord", try_from = "GraspRecord")]
pub struct Grasp {
    /// R = [X, Y, Z], a proper rotation.
    pub rotation: Rotation3<f64>,
    /// T, metres.
    pub translation: Point3<f64>,
    /// Width across Y the object needs, metres.
    pub width: f64,
    /// How far past T the fingertips go along X, metres.
    pub depth: f64,
    /// Final score: stability (Eq. 6.5) times detection confidence; 0 until scored.
    pub score: f64,
    /// Index of the object in the detections the grasp was computed for.
    pub object: usize,
    /// How much wider than `width` the fingers open before closing, metres;
    /// `None` takes the planner's [`super::CollisionConfig::opening_margin_m`]
    /// (see [`super::CollisionConfig::opening_of`]).
    pub opening_margin_m: Option<f64>,
}

impl Grasp {
    /// A grasp from an approach and a closing direction (not necessarily unit
    /// or orthogonal: the closing direction is made orthogonal to the approach
    /// by Gram-Schmidt), with score 0 and object 0.
    ///
    /// Returns `None` when either direction is zero or not finite, or the two
    /// are parallel.
    pub fn from_axes(
        approach: &Vector3<f64>,
        closing: &Vector3<f64>,
        translation: Point3<f64>,
        width: f64,
        depth: f64,
    ) -> Option<Grasp> {
        let x = approach.try_normalize(1e-12)?;
        let y = (closing - x * x.dot(closing)).try_normalize(1e-9)?;
        let z = x.cross(&y);
        Some(Grasp {
            rotation: Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z])),
            translation,
            width,
            depth,
            score: 0.0,
            object: 0,
            opening_margin_m: None,
        })
    }

    /// X, the approach direction.
    pub fn approach(&self) -> Vector3<f64> {
        self.rotation.matrix().column(0).into_owned()
    }

    /// Y, the closing direction.
    pub fn closing(&self) -> Vector3<f64> {
        self.rotation.matrix().column(1).into_owned()
    }

    /// Z = X x Y, the normal of the closing plane.
    pub fn plane_normal(&self) -> Vector3<f64> {
        self.rotation.matrix().column(2).into_owned()
    }

    /// The contact point of Eq. 6.5: T + d X, where the fingertips end up.
    pub fn fingertip_center(&self) -> Point3<f64> {
        self.translation + self.approach() * self.depth
    }

    /// The same grasp turned by `angle` radians about its own closing
    /// direction Y (X and Z turn, Y and T stay): the "rotated copy" of Alg. 1.
    pub fn tilted_about_closing(&self, angle: f64) -> Grasp {
        let turn = Rotation3::from_axis_angle(&Vector3::y_axis(), angle);
        Grasp { rotation: self.rotation * turn, ..*self }
    }

    /// The grasp expressed in another frame: `to_from_this` maps points of
    /// the grasp's current frame to the new one (e.g. `base_from_camera`).
    pub fn transformed(&self, to_from_this: &Isometry3<f64>) -> Grasp {
        Grasp {
            rotation: to_from_this.rotation.to_rotation_matrix() * self.rotation,
            translation: to_from_this * self.translation,
            ..*self
        }
    }

    /// The tool (TCP) pose that carries the grasp out, in the grasp's frame:
    /// tool z = X, tool y = Y, tool x = Y x X = -Z, fingertips at T + d X, so
    /// the TCP is `tcp_to_tip_m` behind them. Same as the simulator's
    /// `base_from_tool_for_grasp_depth`.
    pub fn tool_pose(&self, gripper: &GripperGeometry) -> Isometry3<f64> {
        self.tool_pose_backed_off(gripper, 0.0)
    }

    /// The pre-grasp pose: [`Grasp::tool_pose`] moved back along -X by
    /// `approach_distance_m`; the gripper comes straight in from there.
    pub fn pre_grasp_tool_pose(&self, gripper: &GripperGeometry, approach_distance_m: f64) -> Isometry3<f64> {
        self.tool_pose_backed_off(gripper, approach_distance_m)
    }

    fn tool_pose_backed_off(&self, gripper: &GripperGeometry, back_m: f64) -> Isometry3<f64> {
        let (x, y) = (self.approach(), self.closing());
        let tool = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[y.cross(&x), y, x]));
        let tcp = self.translation + x * (self.depth - gripper.tcp_to_tip_m - back_m);
        Isometry3::from_parts(Translation3::from(tcp.coords), UnitQuaternion::from_rotation_matrix(&tool))
    }

    /// The rotation as a row-major 3x3 array, as written in JSON files.
    pub fn rotation_rows(&self) -> [[f64; 3]; 3] {
        let m = self.rotation.matrix();
        std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]))
    }
}

/// A grasp as written in JSON files (DESIGN "Files"): `rotation` row-major.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraspRecord {
    /// R = [X, Y, Z], row-major.
    pub rotation: [[f64; 3]; 3],
    /// T, metres.
    pub translation: [f64; 3],
    /// Width, metres.
    pub width: f64,
    /// Depth, metres.
    pub depth: f64,
    /// Score.
    pub score: f64,
    /// Object index.
    pub object: usize,
}

impl From<Grasp> for GraspRecord {
    fn from(g: Grasp) -> GraspRecord {
        GraspRecord {
            rotation: g.rotation_rows(),
            translation: g.translation.into(),
            width: g.width,
            depth: g.depth,
            score: g.score,
            object: g.object,
        }
    }
}

impl TryFrom<GraspRecord> for Grasp {
    type Error = String;

    /// Checks that `rotation` is a proper rotation (orthonormality error at
    /// most 1e-4, determinant +1) and re-orthonormalises it.
    fn try_from(r: GraspRecord) -> Result<Grasp, String> {
        let m = Matrix3::from_fn(|i, j| r.rotation[i][j]);
        let error = (m.transpose() * m - Matrix3::identity()).abs().max();
        if !error.is_finite() || error > 1e-4 || m.determinant() < 0.0 {
            return Err(format!("grasp rotation is not a rotation matrix (orthonormality error {error:.2e})"));
        }
        let values = [r.width, r.depth, r.score].into_iter().chain(r.translation);
        if values.into_iter().any(|v| !v.is_finite()) {
            return Err("grasp translation, width, depth and score must be finite".into());
        }
        Ok(Grasp {
            rotation: Rotation3::from_matrix(&m),
            translation: Point3::from(r.translation),
            width: r.width,
            depth: r.depth,
            score: r.score,
            object: r.object,
            opening_margin_m: None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grasp::XARM_GRIPPER;

    fn sample() -> Grasp {
        let mut g = Grasp::from_axes(
            &Vector3::new(0.0, 1.0, 0.2),
            &Vector3::new(1.0, 0.3, 0.0),
            Point3::new(0.1, -0.2, 0.7),
            0.05,
            0.02,
        )
        .expect("valid axes");
        g.score = 0.8;
        g.object = 3;
        g
    }

    #[test]
    fn from_axes_gives_an_orthonormal_right_handed_frame() {
        let g = sample();
        let m = g.rotation.matrix();
        assert!((m.transpose() * m - Matrix3::identity()).abs().max() < 1e-12);
        assert!((m.determinant() - 1.0).abs() < 1e-12);
        assert!((g.approach().cross(&g.closing()) - g.plane_normal()).norm() < 1e-12);
        assert!(Grasp::from_axes(&Vector3::x(), &Vector3::x(), Point3::origin(), 0.0, 0.0).is_none());
    }

    #[test]
    fn json_round_trip_has_the_design_shape() {
        let g = sample();
        let json = serde_json::to_value(g).expect("serialises");
        for key in ["rotation", "translation", "width", "depth", "score", "object"] {
            assert!(json.get(key).is_some(), "missing {key}");
        }
        // Row-major: the first row holds the x components of X, Y, Z.
        let row0 = &json["rotation"][0];
        assert!((row0[0].as_f64().unwrap_or(f64::NAN) - g.approach().x).abs() < 1e-12);
        assert!((row0[1].as_f64().unwrap_or(f64::NAN) - g.closing().x).abs() < 1e-12);
        let back: Grasp = serde_json::from_value(json).expect("deserialises");
        assert!((back.rotation.matrix() - g.rotation.matrix()).abs().max() < 1e-12);
        assert_eq!(back.object, 3);
        let bad = r#"{"rotation":[[1,0,0],[0,1,0],[0,0,-1]],"translation":[0,0,0],
            "width":0.1,"depth":0.01,"score":1,"object":0}"#;
        assert!(serde_json::from_str::<Grasp>(bad).is_err());
    }

    #[test]
    fn tool_pose_puts_the_fingertips_at_t_plus_d_x() {
        let g = sample();
        let tool = g.tool_pose(&XARM_GRIPPER);
        let tips = tool * Point3::new(0.0, 0.0, XARM_GRIPPER.tcp_to_tip_m);
        assert!((tips - g.fingertip_center()).norm() < 1e-12);
        assert!((tool.rotation * Vector3::z() - g.approach()).norm() < 1e-12);
        assert!((tool.rotation * Vector3::y() - g.closing()).norm() < 1e-12);
        let pre = g.pre_grasp_tool_pose(&XARM_GRIPPER, 0.1);
        let back = tool.translation.vector - pre.translation.vector;
        assert!((back - g.approach() * 0.1).norm() < 1e-12);
    }

    #[test]
    fn tilting_keeps_the_closing_direction_and_the_point() {
        let g = sample();
        let t = g.tilted_about_closing(0.5);
        assert!((t.closing() - g.closing()).norm() < 1e-12);
        assert!((t.approach().dot(&g.approach()) - 0.5f64.cos()).abs() < 1e-12);
        assert_eq!(t.translation, g.translation);
    }
}

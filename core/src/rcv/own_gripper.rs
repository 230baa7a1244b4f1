//! Telling the robot's own gripper from the objects **(decision, beyond the
//! thesis)**.
//!
//! The camera sees the gripper whenever it is in view (at the arm's home pose
//! the xArm Gripper hangs in the top of the simulated cell's image), and the
//! 2D detector, which never saw a gripper in training, names it after the
//! nearest class it knows (a dark rectangle: a phone). As an object it would be
//! offered to the patient ("I can see: phone") and, as an obstacle, drop the
//! grasps of the objects near it. The arm knows where its gripper is, so a
//! detection whose points lie mostly inside the gripper's envelope
//! ([`GripperGeometry::envelope_in_tool`], grown by [`OWN_GRIPPER_MARGIN_M`]
//! for depth noise and calibration error) is the gripper, the way robot
//! self-filters drop the robot's own points from a point cloud.

use nalgebra::{Isometry3, Point3, Vector3};

use crate::gripper_geometry::GripperGeometry;
use crate::oriented_box::OrientedBox3;

/// How far around the gripper's envelope a point still counts as the gripper's, metres.
pub const OWN_GRIPPER_MARGIN_M: f64 = 0.015;
/// A detection with at least this fraction of its points on the gripper is the gripper.
pub const OWN_GRIPPER_FRACTION: f64 = 0.3;

/// The fraction of `points_in_camera` inside the gripper's envelope grown by
/// [`OWN_GRIPPER_MARGIN_M`], with the tool at `camera_from_tool`; 0 without points.
pub fn fraction_on_gripper(points_in_camera: &[Point3<f64>], camera_from_tool: &Isometry3<f64>, gripper: &GripperGeometry) -> f64 {
    if points_in_camera.is_empty() {
        return 0.0;
    }
    let envelope = own_gripper_envelope(camera_from_tool, gripper);
    let on = points_in_camera.iter().filter(|p| envelope.contains(p)).count();
    on as f64 / points_in_camera.len() as f64
}

/// The gripper's envelope grown by [`OWN_GRIPPER_MARGIN_M`], camera frame,
/// with the tool at `camera_from_tool`: points inside it are the gripper's.
pub fn own_gripper_envelope(camera_from_tool: &Isometry3<f64>, gripper: &GripperGeometry) -> OrientedBox3 {
    let (tool_from_envelope, half) = gripper.envelope_in_tool();
    let camera_from_envelope = camera_from_tool * tool_from_envelope;
    OrientedBox3 {
        center: Point3::from(camera_from_envelope.translation.vector),
        size: 2.0 * (half + Vector3::repeat(OWN_GRIPPER_MARGIN_M)),
        rotation: camera_from_envelope.rotation.to_rotation_matrix(),
    }
}

/// Whether a detection with these points is the robot's own gripper
/// (at least [`OWN_GRIPPER_FRACTION`] of them on it).
pub fn is_own_gripper(points_in_camera: &[Point3<f64>], camera_from_tool: &Isometry3<f64>, gripper: &GripperGeometry) -> bool {
    fraction_on_gripper(points_in_camera, camera_from_tool, gripper) >= OWN_GRIPPER_FRACTION
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gripper_geometry::XARM_GRIPPER;
    use nalgebra::{Translation3, UnitQuaternion};

    /// The tool 0.5 m in front of the camera, pointing down (tool z = camera +y).
    fn camera_from_tool() -> Isometry3<f64> {
        let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -std::f64::consts::FRAC_PI_2);
        Isometry3::from_parts(Translation3::new(0.0, -0.2, 0.5), down)
    }

    #[test]
    fn the_envelope_spans_flange_to_fingertips_and_both_open_fingers() {
        let (pose, half) = XARM_GRIPPER.envelope_in_tool();
        // z from -0.172 (flange) to +0.01 (tips); y across 85 mm plus two 1 cm fingers; x the palm's 4 cm.
        assert!((pose.translation.z - (-0.081)).abs() < 1e-12 && (half.z - 0.091).abs() < 1e-12);
        assert!((half.y - 0.0525).abs() < 1e-12 && (half.x - 0.02).abs() < 1e-12);
    }

    #[test]
    fn points_on_the_fingers_are_the_gripper_and_points_below_them_are_not() {
        let camera_from_tool = camera_from_tool();
        // The fingertips' plane (tool z = 0.01) across the open fingers.
        let on: Vec<Point3<f64>> = (0..20)
            .map(|i| camera_from_tool * Point3::new(0.0, -0.045 + 0.0045 * f64::from(i), 0.0))
            .collect();
        assert!((fraction_on_gripper(&on, &camera_from_tool, &XARM_GRIPPER) - 1.0).abs() < 1e-12);
        assert!(is_own_gripper(&on, &camera_from_tool, &XARM_GRIPPER));
        // An object 5 cm under the fingertips (beyond the 1.5 cm margin).
        let below: Vec<Point3<f64>> = on.iter().map(|p| p + Vector3::new(0.0, 0.05, 0.0)).collect();
        assert_eq!(fraction_on_gripper(&below, &camera_from_tool, &XARM_GRIPPER), 0.0);
        // A quarter on the gripper, the rest behind it: an object it partly hides.
        let mixed: Vec<Point3<f64>> = on[..5].iter().chain(&below[5..]).copied().collect();
        assert!(!is_own_gripper(&mixed, &camera_from_tool, &XARM_GRIPPER));
        assert_eq!(fraction_on_gripper(&[], &camera_from_tool, &XARM_GRIPPER), 0.0);
    }
}

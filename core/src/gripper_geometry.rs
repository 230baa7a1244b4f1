//! The parallel-jaw gripper's geometry, shared by the grasp planner
//! (GoalGrasp's collision check, thesis 6.4.4) and the simulator's grasp rule,
//! so both reason about the same fingers and palm.

use nalgebra::{Isometry3, Point3, Vector3};

/// Dimensions of a parallel-jaw gripper, metres, in the tool frame.
///
/// The tool frame's origin (the TCP) lies midway between the two finger
/// pads, at the pads' middle along the approach: the fingertips are
/// `tcp_to_tip_m` ahead of it (+z), the palm face `max_grasp_depth_m` behind
/// the tips. The pads' inner faces are `±width / 2` along y.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperGeometry {
    /// The stroke: the widest opening between the finger pads.
    pub stroke_m: f64,
    /// Length of a finger pad along the approach (tool z).
    pub finger_pad_length_m: f64,
    /// Width of a finger across the closing direction (tool x).
    pub finger_width_m: f64,
    /// Thickness of a finger along the closing direction (tool y).
    pub finger_thickness_m: f64,
    /// How deep an object can go in between the fingers: fingertips to palm face.
    pub max_grasp_depth_m: f64,
    /// Size of the palm box behind the fingers (tool x, y, z).
    pub palm_size_m: [f64; 3],
    /// From the TCP to the fingertips along the approach (+z).
    pub tcp_to_tip_m: f64,
    /// From the flange to the TCP along the flange's z axis.
    pub flange_to_tcp_m: f64,
}

/// The UFactory xArm Gripper of the thesis' cell (Fig. 6.9): 85 mm stroke, TCP 172 mm from the flange (UFactory's
/// model puts `link_tcp` 0.172 m along z from the gripper's base), fingers
/// 2 cm wide and 1 cm thick with 2 cm pads, objects up to 4 cm deep between
/// the fingers, and a palm that spans the open fingers.
pub const XARM_GRIPPER: GripperGeometry = GripperGeometry {
    stroke_m: 0.085,
    finger_pad_length_m: 0.02,
    finger_width_m: 0.02,
    finger_thickness_m: 0.01,
    max_grasp_depth_m: 0.04,
    palm_size_m: [0.04, 0.105, 0.03],
    tcp_to_tip_m: 0.01,
    flange_to_tcp_m: 0.172,
};

impl GripperGeometry {
    /// The approach coordinate (tool z) of the fingertips.
    pub fn tip_z_m(&self) -> f64 {
        self.tcp_to_tip_m
    }

    /// The approach coordinate (tool z) of the palm face.
    pub fn palm_face_z_m(&self) -> f64 {
        self.tcp_to_tip_m - self.max_grasp_depth_m
    }

    /// The box around the whole gripper at any opening, from the flange to
    /// the fingertips and across both fingers at the full stroke (or the
    /// palm, when it is wider), as pose and half extents in the tool frame.
    pub fn envelope_in_tool(&self) -> (Isometry3<f64>, Vector3<f64>) {
        let across = (0.5 * self.finger_width_m).max(0.5 * self.palm_size_m[0]);
        let closing = (0.5 * self.stroke_m + self.finger_thickness_m).max(0.5 * self.palm_size_m[1]);
        let (top, bottom) = (-self.flange_to_tcp_m, self.tcp_to_tip_m);
        (Isometry3::translation(0.0, 0.0, 0.5 * (top + bottom)), Vector3::new(across, closing, 0.5 * (bottom - top)))
    }

    /// Centres of the two finger pads' inner faces at opening `width_m`
    /// (first at -y, second at +y).
    pub fn pad_centers_in_tool(&self, width_m: f64) -> [Point3<f64>; 2] {
        let z = self.tcp_to_tip_m - 0.5 * self.finger_pad_length_m;
        let y = 0.5 * width_m;
        [Point3::new(0.0, -y, z), Point3::new(0.0, y, z)]
    }

    /// Each finger as a box from the palm face to the tip: its pose in the tool
    /// frame and its half extents (first at -y, second at +y).
    pub fn finger_boxes_in_tool(&self, width_m: f64) -> [(Isometry3<f64>, Vector3<f64>); 2] {
        let half = Vector3::new(
            0.5 * self.finger_width_m,
            0.5 * self.finger_thickness_m,
            0.5 * self.max_grasp_depth_m,
        );
        let z = self.tcp_to_tip_m - half.z;
        let y = 0.5 * width_m + half.y;
        [
            (Isometry3::translation(0.0, -y, z), half),
            (Isometry3::translation(0.0, y, z), half),
        ]
    }

    /// The palm as a box right behind the palm face: its pose in the tool frame
    /// and its half extents.
    pub fn palm_box_in_tool(&self) -> (Isometry3<f64>, Vector3<f64>) {
        let half = Vector3::new(
            0.5 * self.palm_size_m[0],
            0.5 * self.palm_size_m[1],
            0.5 * self.palm_size_m[2],
        );
        (
            Isometry3::translation(0.0, 0.0, self.palm_face_z_m() - half.z),
            half,
        )
    }
}


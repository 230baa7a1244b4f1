//! The filters that drop infeasible candidates (thesis 6.4.4, Eq. 6.1-6.4)
//! and the reachability interface the arm's kinematics implements.
//!
//! Each filter is a function of one grasp and plain geometry, so it can be
//! tested on a hand-made case; [`FilterConfig::check`] runs the four in order
//! and reports the first that fails. Thresholds are configurable; the
//! defaults are this project's choices (the thesis gives no values):
//!
//! - (6.1) `1 - cos(X, g) < TH0`: the approach is horizontal or downward.
//!   TH0 = [`DEFAULT_TH0`] = 1.05 lets approaches up to about 3° above the
//!   horizontal through, so exactly horizontal side grasps (cos = 0, the
//!   main grasps of a standing bottle) are not lost to rounding or to a box
//!   tilted by a degree.
//! - (6.2) the grasp point T is at least TH1 above the object's bottom (its
//!   lowest corner along gravity; Eq. 6.2 is this with g = +y).
//!   TH1 = [`DEFAULT_TH1_M`] = 5 mm: a phone lying flat (1 cm) can still be
//!   grasped from above; the gripper collision check guards the table.
//! - (6.3) `w < w_max`, the gripper's stroke (85 mm for the xArm Gripper).
//! - (6.4) T is farther than TH2 from the surface of every other object's box.
//!   The thesis discretises points on the boxes' surfaces; the exact
//!   point-to-box distance is used here (its limit, and cheaper). A point
//!   inside another box is at distance 0. TH2 = [`DEFAULT_TH2_M`] = 2 cm,
//!   about a finger's width. When it drops every candidate, the scene
//!   algorithm falls back to those the gripper collision check clears
//!   ([`super::GoalGraspConfig::near_neighbour_fallback`]).

use nalgebra::{Isometry3, Point3, Unit, Vector3};

use crate::oriented_box::OrientedBox3;

use super::Grasp;
use super::gripper_collision::{Collision, XARM_GRIPPER};

/// Default TH0 of Eq. 6.1.
pub const DEFAULT_TH0: f64 = 1.05;
/// Default TH1 of Eq. 6.2, metres.
pub const DEFAULT_TH1_M: f64 = 0.005;
/// Default TH2 of Eq. 6.4, metres.
pub const DEFAULT_TH2_M: f64 = 0.02;

/// Why a candidate was dropped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rejection {
    /// Eq. 6.1: the approach points up (cosine distance to gravity shown).
    ApproachFromBelow {
        /// 1 - cos(X, g).
        cosine_distance: f64,
    },
    /// Eq. 6.2: T too close to the object's bottom.
    TooLow {
        /// Height of T above the bottom, metres.
        height_m: f64,
    },
    /// Eq. 6.3: the object is wider than the gripper opens.
    TooWide {
        /// The grasp's width, metres.
        width_m: f64,
    },
    /// Eq. 6.4: T too close to another object's box.
    TooClose {
        /// Index of that object.
        object: usize,
        /// Distance from T to its surface, metres.
        distance_m: f64,
    },
    /// The gripper, at the grasp or along its approach, hits something.
    Collision(Collision),
    /// The arm cannot reach the pre-grasp or the grasp pose.
    Unreachable,
}

/// Thresholds of Eq. 6.1-6.4 (see the module documentation for the defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterConfig {
    /// TH0: largest 1 - cos(X, gravity) allowed (Eq. 6.1).
    pub th0_cosine_distance: f64,
    /// TH1: least height of T above the object's bottom, metres (Eq. 6.2).
    pub th1_height_m: f64,
    /// w_max: widths must be smaller, metres (Eq. 6.3).
    pub max_width_m: f64,
    /// TH2: least distance of T from other objects' boxes, metres (Eq. 6.4).
    pub th2_clearance_m: f64,
}

impl Default for FilterConfig {
    fn default() -> Self {
        FilterConfig {
            th0_cosine_distance: DEFAULT_TH0,
            th1_height_m: DEFAULT_TH1_M,
            max_width_m: XARM_GRIPPER.stroke_m,
            th2_clearance_m: DEFAULT_TH2_M,
        }
    }
}

impl FilterConfig {
    /// Runs Eq. 6.3, 6.1, 6.2, 6.4 on `grasp` (in the scene frame) for the
    /// object `target_box`, with `others` the other objects' boxes and their
    /// indices; the first failure is returned. Width comes first because it
    /// tells an object too wide for the gripper from one that is only badly
    /// placed.
    pub fn check<'a>(
        &self,
        grasp: &Grasp,
        target_box: &OrientedBox3,
        others: impl IntoIterator<Item = (usize, &'a OrientedBox3)>,
        gravity: &Unit<Vector3<f64>>,
    ) -> Result<(), Rejection> {
        if !width_fits(grasp, self.max_width_m) {
            return Err(Rejection::TooWide { width_m: grasp.width });
        }
        // Written as "passes" so that NaN fails every filter.
        let cosine_distance = approach_cosine_distance(grasp, gravity);
        let passes = cosine_distance < self.th0_cosine_distance;
        if !passes {
            return Err(Rejection::ApproachFromBelow { cosine_distance });
        }
        let height_m = height_above_bottom(&grasp.translation, target_box, gravity);
        let passes = height_m > self.th1_height_m;
        if !passes {
            return Err(Rejection::TooLow { height_m });
        }
        for (object, other) in others {
            let distance_m = distance_to_box(&grasp.translation, other);
            let passes = distance_m > self.th2_clearance_m;
            if !passes {
                return Err(Rejection::TooClose { object, distance_m });
            }
        }
        Ok(())
    }
}

/// Eq. 6.1's cosine distance 1 - cos(X, g) between the approach and gravity:
/// 0 straight down, 1 horizontal, 2 straight up.
pub fn approach_cosine_distance(grasp: &Grasp, gravity: &Unit<Vector3<f64>>) -> f64 {
    1.0 - grasp.approach().dot(gravity)
}

/// Eq. 6.2's height of `point` above the lowest corner of `object_box` along
/// gravity, metres (negative below it).
pub fn height_above_bottom(point: &Point3<f64>, object_box: &OrientedBox3, gravity: &Unit<Vector3<f64>>) -> f64 {
    let bottom = object_box.corners().iter().map(|c| c.coords.dot(gravity)).fold(f64::NEG_INFINITY, f64::max);
    bottom - point.coords.dot(gravity)
}

/// Eq. 6.3: `w < w_max`.
pub fn width_fits(grasp: &Grasp, max_width_m: f64) -> bool {
    grasp.width < max_width_m
}

/// Eq. 6.4's distance from `point` to the surface of `other`, metres; 0 for a
/// point inside the box.
pub fn distance_to_box(point: &Point3<f64>, other: &OrientedBox3) -> f64 {
    let local = other.rotation.inverse() * (point - other.center);
    let outside = Vector3::from_fn(|i, _| (local[i].abs() - other.size[i] / 2.0).max(0.0));
    outside.norm()
}

/// Whether the arm can put its tool at a pose. Implemented by the arm's
/// kinematics (inverse kinematics within joint limits); GoalGrasp keeps only
/// grasps whose pre-grasp and grasp poses are both reachable.
pub trait Reachability {
    /// Whether the tool (TCP) frame can be placed at `base_from_tool` (tool z
    /// the approach, tool y the closing direction, robot base frame).
    fn reachable(&self, base_from_tool: &Isometry3<f64>) -> bool;
}

/// Every pose is reachable: for tests, offline grasp sets and arms not yet
/// wired in.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AnyPoseReachable;

impl Reachability for AnyPoseReachable {
    fn reachable(&self, _base_from_tool: &Isometry3<f64>) -> bool {
        true
    }
}

impl<F: Fn(&Isometry3<f64>) -> bool> Reachability for F {
    fn reachable(&self, base_from_tool: &Isometry3<f64>) -> bool {
        self(base_from_tool)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    fn down() -> Unit<Vector3<f64>> {
        Vector3::y_axis()
    }

    /// A 6 cm cube resting on a table at y = 0.5 (camera frame, y down).
    fn cube() -> OrientedBox3 {
        OrientedBox3 {
            center: Point3::new(0.0, 0.47, 0.8),
            size: Vector3::new(0.06, 0.06, 0.06),
            rotation: Rotation3::identity(),
        }
    }

    fn side_grasp(y: f64) -> Grasp {
        Grasp::from_axes(&Vector3::x(), &Vector3::z(), Point3::new(-0.03, y, 0.8), 0.06, 0.02).expect("valid")
    }

    #[test]
    fn filter_6_1_rejects_an_approach_from_below() {
        let config = FilterConfig::default();
        let up =
            Grasp::from_axes(&-Vector3::y(), &Vector3::z(), Point3::new(0.0, 0.5, 0.8), 0.06, 0.02).expect("valid");
        let r = config.check(&up, &cube(), [], &down());
        assert!(
            matches!(r, Err(Rejection::ApproachFromBelow { cosine_distance }) if (cosine_distance - 2.0).abs() < 1e-12)
        );
        // Horizontal passes; 10 degrees above horizontal does not.
        assert!(config.check(&side_grasp(0.47), &cube(), [], &down()).is_ok());
        let tilted = side_grasp(0.47).tilted_about_closing(-10f64.to_radians());
        assert!(tilted.approach().y < 0.0);
        assert!(matches!(config.check(&tilted, &cube(), [], &down()), Err(Rejection::ApproachFromBelow { .. })));
    }

    #[test]
    fn filter_6_2_rejects_a_grasp_point_at_the_table() {
        let config = FilterConfig::default();
        // The cube's bottom is y = 0.5; 3 mm above it.
        let low = side_grasp(0.497);
        assert!(
            matches!(config.check(&low, &cube(), [], &down()), Err(Rejection::TooLow { height_m }) if (height_m - 0.003).abs() < 1e-12)
        );
        assert!((height_above_bottom(&Point3::new(0.0, 0.47, 0.8), &cube(), &down()) - 0.03).abs() < 1e-12);
    }

    #[test]
    fn filter_6_3_rejects_a_grasp_wider_than_the_gripper() {
        let config = FilterConfig::default();
        let mut wide = side_grasp(0.47);
        wide.width = 0.09;
        assert!(matches!(config.check(&wide, &cube(), [], &down()), Err(Rejection::TooWide { .. })));
        wide.width = 0.085;
        assert!(!width_fits(&wide, 0.085), "strict inequality of Eq. 6.3");
    }

    #[test]
    fn filter_6_4_rejects_a_grasp_point_next_to_another_box() {
        let config = FilterConfig::default();
        // A neighbour whose face is 1.5 cm from T (T at x = -0.03).
        let neighbour = OrientedBox3 { center: Point3::new(-0.075, 0.47, 0.8), ..cube() };
        assert!((distance_to_box(&Point3::new(-0.03, 0.47, 0.8), &neighbour) - 0.015).abs() < 1e-12);
        let r = config.check(&side_grasp(0.47), &cube(), [(4, &neighbour)], &down());
        assert!(matches!(r, Err(Rejection::TooClose { object: 4, .. })));
        let far = OrientedBox3 { center: Point3::new(-0.2, 0.47, 0.8), ..cube() };
        assert!(config.check(&side_grasp(0.47), &cube(), [(4, &far)], &down()).is_ok());
        // Inside a box: distance 0.
        assert_eq!(distance_to_box(&neighbour.center, &neighbour), 0.0);
    }

    #[test]
    fn closures_are_reachability_checks() {
        let near = |pose: &Isometry3<f64>| pose.translation.vector.norm() < 1.0;
        assert!(near.reachable(&Isometry3::identity()));
        assert!(!near.reachable(&Isometry3::translation(2.0, 0.0, 0.0)));
        assert!(AnyPoseReachable.reachable(&Isometry3::translation(9.0, 0.0, 0.0)));
    }
}

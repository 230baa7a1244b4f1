//! RCV: Recursive Cross-View 3D detection (thesis chapter 5, SPEC 1): fully
//! oriented 3D boxes from an RGB-D frame using only 2D detectors.
//!
//! One module per step of the method: [`frustum`] (5.2.2), projection frames
//! (5.2.4), [`pseudo_view`] rendering and [`cross_view`] box construction
//! (5.2.3), and the recursion that ties them together; [`own_gripper`] tells
//! the robot's own gripper from the objects.

pub mod cross_view;
pub mod frustum;
pub mod ground_truth_detector;
pub mod kmeans;
pub mod normals;
pub mod own_gripper;
pub mod projection_axes;
pub mod pseudo_view;
pub mod recursion;
pub mod resegmentation;

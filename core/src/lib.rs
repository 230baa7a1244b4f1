//! Algorithms of the handover system: perception (RCV, thesis ch. 5), grasping
//! (GoalGrasp, ch. 6) and anticipatory control (Deep-MPC, ch. 7), with the plain
//! data types they exchange with the robot and the service.
//!
//! This crate does no I/O besides reading model and data files, and knows
//! nothing of the robot hardware: it takes frames, clouds and poses as plain types.

pub mod bbox2d;
pub mod detector2d;
pub mod draw;
pub mod evaluation;
pub mod frame;
pub mod geometry;
pub mod grasp;
pub mod gripper_geometry;
pub mod handover_motion;
pub mod mpc;
pub mod occlusion;
pub mod onnx_detector;
pub mod oriented_box;
pub mod parallel;
pub mod rcv;
pub mod shape_family;

pub use bbox2d::BoundingBox2d;
pub use detector2d::{Detection2d, Detector2d, DetectorError, DetectorImage};
pub use frame::{CameraIntrinsics, DepthImage, RgbdFrame};
pub use oriented_box::{BoxRecord, OrientedBox3};
pub use shape_family::ShapeFamily;

//! The simulated robot cell, the project's default robot: a table with
//! everyday objects ([`catalog`], [`scene`], [`scene_generator`]), an RGB-D
//! camera ([`render`], [`depth_noise`]), a person's hand ([`hand`]), a
//! kinematic xArm 7 with its gripper, and a simulated clock.

pub mod arm;
pub mod catalog;
pub mod cell;
pub mod clock;
pub mod collision;
pub mod depth_noise;
pub mod grasp_rule;
pub mod graspable;
pub mod gripper;
pub mod hand;
pub mod kinematics;
pub mod mesh;
pub mod realtime;
pub mod render;
pub mod scene;
pub mod scene_folder;
pub mod scene_generator;

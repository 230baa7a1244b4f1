//! The robot as the task worker drives it: the arm and gripper behind the
//! `robot_io` traits, the perception that turns a camera frame into 3D boxes
//! (RCV, thesis ch. 5), the person's hand for direct handovers, and the stop
//! that any client can pull.
//!
//! The arm sits behind a mutex that is held only for single commands, so a
//! stop request reaches the arm at once even while a task is running; after
//! a stop every motion command is refused until a caregiver resumes.

pub mod hardware_station;
pub mod perception;
pub mod sim_station;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use nalgebra::{Isometry3, Point3};
use robot_io::arm::{Arm, ArmError, Gripper, MotionLimits};
use serde::Serialize;

pub use perception::{Perceived, Perception};

/// How often a running motion is checked for its end and for a stop.
pub const MOTION_POLL: Duration = Duration::from_millis(5);

/// The stop flag shared by the APIs and the worker, with the stop's reason.
#[derive(Debug, Default)]
pub struct StopFlag {
    stopped: AtomicBool,
    /// Set before the flag is raised, so whoever sees the flag can say why
    /// (the reason reaches SQLite only after the arm has halted).
    reason: Mutex<Option<String>>,
}

impl StopFlag {
    /// Whether motion is blocked.
    pub fn is_stopped(&self) -> bool {
        self.stopped.load(Ordering::SeqCst)
    }
    /// Unblocks motion and forgets the reason.
    pub fn resume(&self) {
        *self.reason.lock().unwrap_or_else(std::sync::PoisonError::into_inner) = None;
        self.stopped.store(false, Ordering::SeqCst);
    }
    /// Blocks motion, recording why first.
    pub fn stop_because(&self, reason: &str) {
        *self.reason.lock().unwrap_or_else(std::sync::PoisonError::into_inner) = Some(reason.to_owned());
        self.stopped.store(true, Ordering::SeqCst);
    }
    /// Why motion is blocked, when the stop gave a reason.
    pub fn reason(&self) -> Option<String> {
        self.reason.lock().unwrap_or_else(std::sync::PoisonError::into_inner).clone()
    }
}

/// Why a motion did not finish.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MotionError {
    /// The stop was pulled; the arm is halted.
    #[error("the robot was stopped")]
    Stopped,
    /// The task was canceled or corrected while the arm moved; the arm is halted.
    #[error("interrupted")]
    Interrupted,
    /// The arm refused or failed (it is stopped, by the trait's contract).
    #[error(transparent)]
    Arm(#[from] ArmError),
    /// The motion did not end in time.
    #[error("the arm did not finish its move within {0:.0} s")]
    Timeout(f64),
}

/// The arm, shareable between the worker (moves) and the APIs (stop, status).
#[derive(Clone)]
pub struct SharedArm {
    arm: Arc<Mutex<Box<dyn Arm>>>,
    stop: Arc<StopFlag>,
}

impl SharedArm {
    /// Wraps an arm.
    pub fn new(arm: Box<dyn Arm>, stop: Arc<StopFlag>) -> SharedArm {
        SharedArm { arm: Arc::new(Mutex::new(arm)), stop }
    }

    fn lock(&self) -> MutexGuard<'_, Box<dyn Arm>> {
        self.arm.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// Runs `f` on the arm; from inside the async runtime it runs as blocking
    /// work, since a network arm's driver blocks on its own I/O.
    fn with_arm<T>(&self, f: impl FnOnce(&mut Box<dyn Arm>) -> T) -> T {
        let in_runtime = tokio::runtime::Handle::try_current().is_ok_and(|h| h.runtime_flavor() == tokio::runtime::RuntimeFlavor::MultiThread);
        if in_runtime { tokio::task::block_in_place(|| f(&mut self.lock())) } else { f(&mut self.lock()) }
    }

    /// The stop flag.
    pub fn stop_flag(&self) -> &Arc<StopFlag> {
        &self.stop
    }

    /// Sets the stop flag with its reason and halts the arm now; returns the arm's own answer.
    pub fn emergency_stop(&self, reason: &str) -> Result<(), ArmError> {
        self.stop.stop_because(reason);
        self.with_arm(|arm| arm.stop())
    }

    /// The TCP pose now.
    pub fn tool_pose(&self) -> Result<Isometry3<f64>, ArmError> {
        self.with_arm(|arm| arm.tool_pose())
    }

    /// The joint positions now, rad.
    pub fn joint_positions(&self) -> Result<robot_io::arm::JointPositions, ArmError> {
        self.with_arm(|arm| arm.joint_positions())
    }

    /// Halts the arm (not a stop request: motion stays allowed).
    pub fn halt(&self) -> Result<(), ArmError> {
        self.with_arm(|arm| arm.stop())
    }

    /// Starts a move without waiting, refusing while stopped.
    pub fn start_move(&self, pose: &Isometry3<f64>, limits: &MotionLimits) -> Result<(), MotionError> {
        if self.stop.is_stopped() {
            return Err(MotionError::Stopped);
        }
        self.lock().move_to(pose, limits)?;
        Ok(())
    }

    /// Moves to `pose` within `limits` and waits until the arm is there.
    /// Every [`MOTION_POLL`] it checks the stop flag and `interrupted`; on
    /// either it halts the arm and returns the reason.
    pub fn move_and_wait(&self, pose: &Isometry3<f64>, limits: &MotionLimits, interrupted: &dyn Fn() -> bool) -> Result<(), MotionError> {
        self.start_move(pose, limits)?;
        let distance = (self.tool_pose()?.translation.vector - pose.translation.vector).norm();
        // Generous: the whole move at a tenth of the speed limit, plus 10 s.
        self.wait_for_move(10.0 + 10.0 * distance / limits.max_speed_m_s.max(1e-3), interrupted)
    }

    /// Moves the joints to `joints` (rad) at a peak joint speed of `max_joint_speed_rad_s` and
    /// waits until the arm is there, checking the stop flag and `interrupted` as
    /// [`SharedArm::move_and_wait`] does.
    pub fn move_joints_and_wait(
        &self,
        joints: &robot_io::arm::JointPositions,
        max_joint_speed_rad_s: f64,
        interrupted: &dyn Fn() -> bool,
    ) -> Result<(), MotionError> {
        if self.stop.is_stopped() {
            return Err(MotionError::Stopped);
        }
        let now = self.joint_positions()?;
        self.lock().move_joints(joints, max_joint_speed_rad_s)?;
        let largest_turn = now.iter().zip(joints).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        self.wait_for_move(10.0 + 10.0 * largest_turn / max_joint_speed_rad_s.max(1e-3), interrupted)
    }

    /// Polls a started move every [`MOTION_POLL`] until it ends, halting the arm on a stop, on
    /// `interrupted`, or after `timeout_s`.
    fn wait_for_move(&self, timeout_s: f64, interrupted: &dyn Fn() -> bool) -> Result<(), MotionError> {
        let started = std::time::Instant::now();
        loop {
            if self.stop.is_stopped() {
                let _ = self.lock().stop();
                return Err(MotionError::Stopped);
            }
            if interrupted() {
                let _ = self.lock().stop();
                return Err(MotionError::Interrupted);
            }
            if !self.lock().is_moving()? {
                return Ok(());
            }
            if started.elapsed().as_secs_f64() > timeout_s {
                let _ = self.lock().stop();
                return Err(MotionError::Timeout(timeout_s));
            }
            std::thread::sleep(MOTION_POLL);
        }
    }
}

/// A person's hand for direct handovers, as the robot sees it.
pub trait HandSource: Send {
    /// Where the hand's palm is at `t_s` (station time), robot base frame, or `None` when it is not seen.
    fn palm_at(&mut self, t_s: f64) -> Option<Point3<f64>>;
}

/// Where things are in the cell, robot base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellGeometry {
    /// The camera's pose.
    pub base_from_camera: Isometry3<f64>,
    /// The table top's height, m.
    pub table_z: f64,
    /// The platform's height, m.
    pub platform_z: f64,
    /// The arm's home pose.
    pub home: Isometry3<f64>,
    /// Path 1's fixed pose on the way to the person (thesis 8.3.3).
    pub fixed_pose: Isometry3<f64>,
}

/// The robot as the worker uses it.
pub struct RobotStation {
    /// The arm.
    pub arm: SharedArm,
    /// The gripper.
    pub gripper: Box<dyn Gripper>,
    /// Frames to 3D boxes.
    pub perception: Box<dyn Perception>,
    /// The person's hand, when the station can see one.
    pub hand: Option<Box<dyn HandSource>>,
    /// Where things are.
    pub geometry: CellGeometry,
    /// The station's clock, seconds (the simulated cell's clock, or wall time).
    pub clock: Box<dyn Fn() -> f64 + Send>,
    /// `"simulated"` or `"xarm"`.
    pub arm_kind: &'static str,
}

/// What the caregivers' robot view shows: the latest camera image with boxes and the grasp drawn, and the 3D scene.
#[derive(Debug, Clone, Default, Serialize)]
pub struct RobotView {
    /// PNG bytes of the annotated camera image.
    #[serde(skip)]
    pub annotated_png: Vec<u8>,
    /// PNG bytes of the plain camera image.
    #[serde(skip)]
    pub camera_png: Vec<u8>,
    /// Points `[x, y, z, r, g, b]`, base frame, at most a few thousand.
    pub points: Vec<[f32; 6]>,
    /// Detected boxes, base frame.
    pub boxes: Vec<serde_json::Value>,
    /// Planned grasps (best first), base frame.
    pub grasps: Vec<serde_json::Value>,
}

/// The robot's state as the APIs report it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RobotStatus {
    /// `idle`, `busy` or `stopped`.
    pub state: &'static str,
    /// Whether motion is blocked by a stop.
    pub stopped: bool,
    /// Why it was stopped.
    pub stop_reason: Option<String>,
    /// Who stopped it (display name).
    pub stopped_by: Option<String>,
    /// The task underway.
    pub current_task_id: Option<i64>,
    /// Where the TCP is, m, base frame.
    pub tcp_position_m: [f64; 3],
    /// The gripper's opening, m.
    pub gripper_width_m: f64,
    /// Whether the gripper holds something.
    pub holding: bool,
    /// `simulated` or `xarm`.
    pub arm: &'static str,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stop_carries_its_reason_until_the_robot_is_resumed() {
        let flag = StopFlag::default();
        assert!(!flag.is_stopped() && flag.reason().is_none());
        flag.stop_because("too close");
        assert!(flag.is_stopped());
        assert_eq!(flag.reason().as_deref(), Some("too close"));
        flag.resume();
        assert!(!flag.is_stopped() && flag.reason().is_none(), "resuming forgets the reason");
        // Whoever sees the flag raised also sees the reason (it is written first).
        let flag = Arc::new(StopFlag::default());
        let seen = std::thread::scope(|scope| {
            let watcher = scope.spawn(|| loop {
                if flag.is_stopped() {
                    return flag.reason();
                }
                std::hint::spin_loop();
            });
            flag.stop_because("stop pressed by Ann");
            watcher.join().expect("watcher")
        });
        assert_eq!(seen.as_deref(), Some("stop pressed by Ann"));
    }

    #[test]
    fn a_joint_move_ends_at_its_joints_and_is_refused_while_stopped() {
        use robot_io::sim::arm::{HOME_JOINTS, SimArm};
        use robot_io::sim::clock::SimClock;
        let clock = SimClock::new();
        let _time = robot_io::sim::realtime::RealTimeClock::start(clock.clone(), 50.0).expect("clock");
        let arm = SharedArm::new(Box::new(SimArm::new(clock)), Arc::new(StopFlag::default()));
        let mut bent = HOME_JOINTS;
        bent[0] += 0.4;
        bent[3] -= 0.3;
        arm.move_joints_and_wait(&bent, 1.0, &|| false).expect("joint move");
        let reached = arm.joint_positions().expect("joints");
        let off = reached.iter().zip(&bent).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(off < 1e-6, "ended {off} rad from the target: {reached:?}");

        arm.stop_flag().stop_because("test");
        assert!(matches!(arm.move_joints_and_wait(&HOME_JOINTS, 1.0, &|| false), Err(MotionError::Stopped)));
        assert_eq!(arm.joint_positions().expect("joints"), reached, "a refused move does not move");
        arm.stop_flag().resume();
        assert!(matches!(arm.move_joints_and_wait(&HOME_JOINTS, 1.0, &|| true), Err(MotionError::Interrupted)), "an interruption halts it");
    }
}

//! The simulated xArm 7: a kinematic arm that follows trajectories in
//! simulated time.
//!
//! A move is planned completely when it is commanded and then read off as a
//! function of the [`SimClock`]'s time: nothing runs in the background, and
//! [`SimArm::tool_pose`](crate::arm::Arm::tool_pose) at time `t` is the
//! trajectory evaluated at `t`.
//!
//! - A Cartesian move ([`Arm::move_to`]) drives the TCP along the straight
//!   line to the target while its orientation turns about one fixed axis
//!   (spherical linear interpolation), both following one trapezoidal profile
//!   that keeps the linear speed, linear acceleration and angular speed within
//!   the [`MotionLimits`] and the joints within the xArm's joint speed and
//!   acceleration. Before the move is accepted, the path is sampled every
//!   5 mm (and every 0.02 rad of turn) and each sample is solved by inverse
//!   kinematics seeded from the previous one; if a sample has no solution
//!   within the joint ranges, or the joints would jump (a singularity), the
//!   move is refused and the arm stays stopped where it is.
//! - A joint move ([`Arm::move_joints`]) is a synchronised trapezoidal profile
//!   in joint space: all joints start and stop together.
//! - [`Arm::stop`] freezes the arm at once at its pose of the moment.
//! - A move commanded while another runs replaces it from the arm's pose of
//!   the moment (the simulation does not blend the two).
//!
//! After any refused command the arm is stopped (DESIGN: "a command that
//! cannot be carried out safely returns an error and leaves the arm stopped").

use std::f64::consts::PI;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::arm::{Arm, ArmError, JOINT_COUNT, JointPositions, MotionLimits};
use crate::sim::clock::SimClock;
use crate::sim::kinematics::{IkAttempt, XArm7Kinematics, in_tcp_workspace};

/// The xArm 7's highest TCP speed, m/s (specification: 0-1000 mm/s).
pub const XARM7_MAX_TCP_SPEED_M_S: f64 = 1.0;

/// The xArm 7's highest TCP acceleration, m/s^2 (specification: 0-50000 mm/s^2).
pub const XARM7_MAX_TCP_ACCELERATION_M_S2: f64 = 50.0;

/// The highest angular speed of the TCP's orientation accepted in a Cartesian
/// move, rad/s: the joints' top speed, since a turn of the tool is made by the
/// wrist joints.
pub const XARM7_MAX_TCP_ANGULAR_SPEED_RAD_S: f64 = PI;

/// The xArm 7's highest joint speed, rad/s (specification: 180 deg/s).
pub const XARM7_MAX_JOINT_SPEED_RAD_S: f64 = PI;

/// The xArm 7's highest joint acceleration, rad/s^2 (specification: 1145 deg/s^2).
pub const XARM7_MAX_JOINT_ACCELERATION_RAD_S2: f64 = 1145.0 * PI / 180.0;

/// Spacing of the samples at which a Cartesian path is checked, metres.
pub const PATH_SAMPLE_STEP_M: f64 = 0.005;

/// Spacing in orientation of the samples at which a Cartesian path is checked, radians.
pub const PATH_SAMPLE_STEP_RAD: f64 = 0.02;

/// Largest change of any joint between two neighbouring path samples; a larger
/// one means the path passes (too) close to a singularity, radians.
pub const MAX_JOINT_JUMP_PER_SAMPLE_RAD: f64 = 0.3;

/// The home configuration: upper arm leaning back slightly, elbow bent, the
/// wrist turning the tool straight down with the TCP about 0.42 m in front of
/// the base and 0.31 m above its mounting plane (tool x along base x, tool y
/// along base -y).
pub const HOME_JOINTS: JointPositions = [0.0, -0.2, 0.0, 1.2, 0.0, 1.4, 0.0];

/// A trapezoidal speed profile over a distance: constant acceleration, an
/// optional cruise at the peak speed, constant deceleration (a triangle when
/// the distance is too short to reach the peak speed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrapezoidProfile {
    distance: f64,
    peak_speed: f64,
    acceleration: f64,
    accel_time: f64,
    cruise_time: f64,
}

impl TrapezoidProfile {
    /// A profile over `distance` (>= 0) with at most `max_speed` and
    /// `max_acceleration` (both > 0).
    pub fn new(distance: f64, max_speed: f64, max_acceleration: f64) -> Self {
        if distance <= 0.0 || max_speed <= 0.0 || max_acceleration <= 0.0 {
            return Self {
                distance: 0.0,
                peak_speed: 0.0,
                acceleration: max_acceleration.max(0.0),
                accel_time: 0.0,
                cruise_time: 0.0,
            };
        }
        let peak_speed = max_speed.min((distance * max_acceleration).sqrt());
        let accel_time = peak_speed / max_acceleration;
        let accel_distance = 0.5 * peak_speed * accel_time;
        let cruise_time = ((distance - 2.0 * accel_distance) / peak_speed).max(0.0);
        Self {
            distance,
            peak_speed,
            acceleration: max_acceleration,
            accel_time,
            cruise_time,
        }
    }

    /// The time the profile takes, seconds.
    pub fn duration(&self) -> f64 {
        2.0 * self.accel_time + self.cruise_time
    }

    /// The distance it covers.
    pub fn distance(&self) -> f64 {
        self.distance
    }

    /// The highest speed it reaches.
    pub fn peak_speed(&self) -> f64 {
        self.peak_speed
    }

    /// Distance covered `t` seconds after the start (clamped to the profile).
    pub fn position(&self, t: f64) -> f64 {
        if self.distance <= 0.0 || t <= 0.0 {
            return 0.0;
        }
        let total = self.duration();
        if t >= total {
            return self.distance;
        }
        let ta = self.accel_time;
        if t < ta {
            0.5 * self.acceleration * t * t
        } else if t < ta + self.cruise_time {
            0.5 * self.peak_speed * ta + self.peak_speed * (t - ta)
        } else {
            let remaining = total - t;
            self.distance - 0.5 * self.acceleration * remaining * remaining
        }
    }

    /// Speed `t` seconds after the start.
    pub fn speed(&self, t: f64) -> f64 {
        if self.distance <= 0.0 || t <= 0.0 {
            return 0.0;
        }
        let total = self.duration();
        if t >= total {
            0.0
        } else if t < self.accel_time {
            self.acceleration * t
        } else if t < self.accel_time + self.cruise_time {
            self.peak_speed
        } else {
            self.acceleration * (total - t)
        }
    }
}

/// A planned straight-line move of the TCP.
#[derive(Debug, Clone, PartialEq)]
struct CartesianMotion {
    start_time: f64,
    start_pose: Isometry3<f64>,
    end_pose: Isometry3<f64>,
    /// The rotation from start to end orientation as a rotation vector (in the
    /// start's tool frame), radians.
    turn: Vector3<f64>,
    /// Profile of the path parameter s from 0 to 1.
    profile: TrapezoidProfile,
    /// Joint configurations at s = k / (len - 1).
    samples: Vec<JointPositions>,
}

impl CartesianMotion {
    fn end_time(&self) -> f64 {
        self.start_time + self.profile.duration()
    }

    fn s_at(&self, t: f64) -> f64 {
        self.profile.position(t - self.start_time)
    }

    fn pose_at_s(&self, s: f64) -> Isometry3<f64> {
        interpolate(&self.start_pose, &self.end_pose, &self.turn, s)
    }

    fn end_joints(&self) -> JointPositions {
        self.samples.last().copied().unwrap_or([0.0; JOINT_COUNT])
    }

    fn joints_at_s(&self, kinematics: &XArm7Kinematics, s: f64) -> JointPositions {
        let segments = self.samples.len().saturating_sub(1);
        if segments == 0 || s >= 1.0 {
            return self.end_joints();
        }
        let position = (s.max(0.0) * segments as f64).min(segments as f64);
        let k = (position.floor() as usize).min(segments - 1);
        let (before, after) = (self.samples[k], self.samples[k + 1]);
        match kinematics.inverse_near(&self.pose_at_s(s), &before) {
            Ok(joints) => joints,
            Err(_) => {
                // The samples were solved when the move was planned; between
                // them fall back on linear interpolation.
                let f = position - k as f64;
                std::array::from_fn(|i| before[i] + f * (after[i] - before[i]))
            }
        }
    }
}

/// A planned joint-space move.
#[derive(Debug, Clone, PartialEq)]
struct JointMotion {
    start_time: f64,
    start: JointPositions,
    end: JointPositions,
    /// Profile of the fraction of the move from 0 to 1.
    profile: TrapezoidProfile,
}

impl JointMotion {
    fn end_time(&self) -> f64 {
        self.start_time + self.profile.duration()
    }

    fn joints_at(&self, t: f64) -> JointPositions {
        let s = self.profile.position(t - self.start_time);
        std::array::from_fn(|i| self.start[i] + s * (self.end[i] - self.start[i]))
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Motion {
    Still {
        joints: JointPositions,
        pose: Isometry3<f64>,
    },
    Cartesian(CartesianMotion),
    Joint(JointMotion),
}

/// Solves a straight TCP move from `start_pose` (at `start_joints`) to `target` sample by sample
/// ([`PATH_SAMPLE_STEP_M`], [`PATH_SAMPLE_STEP_RAD`]), each sample seeded from the one before,
/// as the simulated arm does before it moves. Returns the joint positions of every sample, the
/// start included.
///
/// # Errors
/// [`ArmError::Unreachable`] (with how far along and why) when a sample has no solution near the
/// previous one, leaves the joint limits, or would make a joint jump more than
/// [`MAX_JOINT_JUMP_PER_SAMPLE_RAD`] (the path passes too close to a singularity). A planner
/// uses this to choose a route the arm can take before commanding it.
pub fn straight_path_joints(
    kinematics: &XArm7Kinematics,
    start_pose: &Isometry3<f64>,
    start_joints: &JointPositions,
    target: &Isometry3<f64>,
) -> Result<Vec<JointPositions>, ArmError> {
    let length = (target.translation.vector - start_pose.translation.vector).norm();
    let turn = (start_pose.rotation.inverse() * target.rotation).scaled_axis();
    let angle = turn.norm();
    let segments = ((length / PATH_SAMPLE_STEP_M).ceil().max((angle / PATH_SAMPLE_STEP_RAD).ceil()) as usize).max(1);
    let mut samples = Vec::with_capacity(segments + 1);
    samples.push(*start_joints);
    for k in 1..=segments {
        let s = k as f64 / segments as f64;
        let pose = interpolate(start_pose, target, &turn, s);
        let previous = samples[k - 1];
        let attempt = kinematics.solve_from(&pose, &previous, 0.0);
        if !attempt.converged {
            return Err(path_failure(kinematics, &attempt, s));
        }
        let joints = attempt.joints;
        kinematics.check_limits(&joints)?;
        let jump = (0..JOINT_COUNT).map(|i| (joints[i] - previous[i]).abs()).fold(0.0, f64::max);
        if jump > MAX_JOINT_JUMP_PER_SAMPLE_RAD {
            return Err(ArmError::Unreachable(format!(
                "the straight path passes too close to a singularity {:.0}% of the way (a joint would jump {jump:.2} rad)",
                100.0 * s
            )));
        }
        samples.push(joints);
    }
    Ok(samples)
}

/// Solves straight TCP moves through `legs`, one after the other, from `start_pose` at
/// `start_joints`, each as [`straight_path_joints`] solves it. Returns the joint positions at
/// the end of the last leg (`start_joints` when there are no legs).
///
/// A pick is one such chain (pre-grasp, grasp, lift): checking it whole before anything moves
/// keeps the arm from closing on an object it then cannot lift.
///
/// # Errors
/// The first leg's [`ArmError::Unreachable`], with that leg's number.
pub fn straight_legs_joints(
    kinematics: &XArm7Kinematics,
    start_pose: &Isometry3<f64>,
    start_joints: &JointPositions,
    legs: &[Isometry3<f64>],
) -> Result<JointPositions, ArmError> {
    let (mut pose, mut joints) = (*start_pose, *start_joints);
    for (k, leg) in legs.iter().enumerate() {
        let samples = straight_path_joints(kinematics, &pose, &joints, leg).map_err(|e| match e {
            ArmError::Unreachable(why) if legs.len() > 1 => ArmError::Unreachable(format!("leg {} of {}: {why}", k + 1, legs.len())),
            other => other,
        })?;
        pose = *leg;
        joints = samples.last().copied().unwrap_or(joints);
    }
    Ok(joints)
}

/// Why the IK of a path sample failed, naming a joint held at its limit.
fn path_failure(kinematics: &XArm7Kinematics, attempt: &IkAttempt, s: f64) -> ArmError {
    let limits = kinematics.joint_limits();
    let pinned = (0..JOINT_COUNT).find(|&i| {
        let q = attempt.joints[i];
        (q - limits.min_rad[i]).abs() < 1e-9 || (q - limits.max_rad[i]).abs() < 1e-9
    });
    let reason = match pinned {
        Some(i) => format!("joint J{} is held at its limit {:.3} rad", i + 1, attempt.joints[i]),
        None => "no joint configuration near the previous sample reaches it".to_string(),
    };
    ArmError::Unreachable(format!(
        "the straight path fails {:.0}% of the way: {reason} (remaining error {:.4} m, {:.4} rad)",
        100.0 * s,
        attempt.position_error_m,
        attempt.orientation_error_rad
    ))
}

/// The pose a fraction `s` of the way from `start` to `end`: the position on
/// the straight line, the orientation turned by `s * turn` (a rotation vector
/// in the start's tool frame).
fn interpolate(
    start: &Isometry3<f64>,
    end: &Isometry3<f64>,
    turn: &Vector3<f64>,
    s: f64,
) -> Isometry3<f64> {
    if s >= 1.0 {
        return *end;
    }
    let position = start.translation.vector.lerp(&end.translation.vector, s);
    let rotation = start.rotation * UnitQuaternion::from_scaled_axis(turn * s);
    Isometry3::from_parts(Translation3::from(position), rotation)
}

fn validate_positive(name: &str, value: f64, max: f64, unit: &str) -> Result<(), ArmError> {
    if !value.is_finite() || value <= 0.0 {
        return Err(ArmError::InvalidLimits(format!(
            "{name} {value} {unit} must be positive and finite"
        )));
    }
    if value > max {
        return Err(ArmError::InvalidLimits(format!(
            "{name} {value} {unit} is above the arm's maximum {max} {unit}"
        )));
    }
    Ok(())
}

/// The simulated xArm 7 with the xArm Gripper's TCP, driven by a [`SimClock`].
#[derive(Debug, Clone)]
pub struct SimArm {
    clock: SimClock,
    kinematics: XArm7Kinematics,
    motion: Motion,
    max_tcp_speed_m_s: f64,
}

impl SimArm {
    /// The arm at [`HOME_JOINTS`], stopped, reading time from `clock`.
    pub fn new(clock: SimClock) -> Self {
        let kinematics = XArm7Kinematics::new();
        let pose = kinematics.base_from_tool(&HOME_JOINTS);
        Self {
            clock,
            kinematics,
            motion: Motion::Still {
                joints: HOME_JOINTS,
                pose,
            },
            max_tcp_speed_m_s: XARM7_MAX_TCP_SPEED_M_S,
        }
    }

    /// An arm with another kinematic model (another tool, say), stopped at `joints`.
    pub fn with_kinematics(
        clock: SimClock,
        kinematics: XArm7Kinematics,
        joints: JointPositions,
    ) -> Result<Self, ArmError> {
        kinematics.check_limits(&joints)?;
        let pose = kinematics.base_from_tool(&joints);
        Ok(Self {
            clock,
            kinematics,
            motion: Motion::Still { joints, pose },
            max_tcp_speed_m_s: XARM7_MAX_TCP_SPEED_M_S,
        })
    }

    /// The same arm with a lower TCP speed cap (a reduced mode, say); moves with
    /// a higher speed limit are refused with [`ArmError::InvalidLimits`].
    pub fn with_max_tcp_speed(mut self, max_tcp_speed_m_s: f64) -> Result<Self, ArmError> {
        validate_positive(
            "TCP speed cap",
            max_tcp_speed_m_s,
            XARM7_MAX_TCP_SPEED_M_S,
            "m/s",
        )?;
        self.max_tcp_speed_m_s = max_tcp_speed_m_s;
        Ok(self)
    }

    /// The TCP speed cap, m/s.
    pub fn max_tcp_speed_m_s(&self) -> f64 {
        self.max_tcp_speed_m_s
    }

    /// The clock the arm reads.
    pub fn clock(&self) -> &SimClock {
        &self.clock
    }

    /// The kinematic model.
    pub fn kinematics(&self) -> &XArm7Kinematics {
        &self.kinematics
    }

    /// The TCP pose at [`HOME_JOINTS`].
    pub fn home_pose(&self) -> Isometry3<f64> {
        self.kinematics.base_from_tool(&HOME_JOINTS)
    }

    /// Puts the arm at `joints` at once, stopped (for setting up a scene; not a move).
    pub fn teleport(&mut self, joints: &JointPositions) -> Result<(), ArmError> {
        self.kinematics.check_limits(joints)?;
        self.motion = Motion::Still {
            joints: *joints,
            pose: self.kinematics.base_from_tool(joints),
        };
        Ok(())
    }

    /// When the current move started, or `None` when the arm is still.
    pub fn motion_start_time(&self) -> Option<f64> {
        match &self.motion {
            Motion::Still { .. } => None,
            Motion::Cartesian(m) => Some(m.start_time),
            Motion::Joint(m) => Some(m.start_time),
        }
    }

    /// When the current move ends (simulated seconds), or `None` when the arm is
    /// still; `clock.set(end)` brings the arm to its target.
    pub fn motion_end_time(&self) -> Option<f64> {
        match &self.motion {
            Motion::Still { .. } => None,
            Motion::Cartesian(m) => Some(m.end_time()),
            Motion::Joint(m) => Some(m.end_time()),
        }
    }

    /// The TCP pose of the current trajectory at time `t_s` (no state changes;
    /// before the move's start it is the start pose, after its end the target).
    pub fn tool_pose_at(&self, t_s: f64) -> Isometry3<f64> {
        match &self.motion {
            Motion::Still { pose, .. } => *pose,
            Motion::Cartesian(m) => m.pose_at_s(m.s_at(t_s)),
            Motion::Joint(m) => self.kinematics.base_from_tool(&m.joints_at(t_s)),
        }
    }

    /// The joint positions of the current trajectory at time `t_s`.
    pub fn joint_positions_at(&self, t_s: f64) -> JointPositions {
        match &self.motion {
            Motion::Still { joints, .. } => *joints,
            Motion::Cartesian(m) => m.joints_at_s(&self.kinematics, m.s_at(t_s)),
            Motion::Joint(m) => m.joints_at(t_s),
        }
    }

    /// The TCP's linear speed at time `t_s` by a central difference of
    /// [`SimArm::tool_pose_at`] over +-`half_step_s`, m/s.
    pub fn tcp_speed_at(&self, t_s: f64, half_step_s: f64) -> f64 {
        let h = half_step_s.abs().max(1e-9);
        let a = self.tool_pose_at(t_s - h).translation.vector;
        let b = self.tool_pose_at(t_s + h).translation.vector;
        (b - a).norm() / (2.0 * h)
    }

    /// The TCP's angular speed at time `t_s` by a central difference, rad/s.
    pub fn tcp_angular_speed_at(&self, t_s: f64, half_step_s: f64) -> f64 {
        let h = half_step_s.abs().max(1e-9);
        let a = self.tool_pose_at(t_s - h).rotation;
        let b = self.tool_pose_at(t_s + h).rotation;
        (b * a.inverse()).angle() / (2.0 * h)
    }

    /// Turns a finished move into the still state at its target.
    fn settle(&mut self) {
        let now = self.clock.now();
        let finished = match &self.motion {
            Motion::Still { .. } => None,
            Motion::Cartesian(m) => (now >= m.end_time()).then(|| (m.end_joints(), m.end_pose)),
            Motion::Joint(m) => {
                (now >= m.end_time()).then(|| (m.end, self.kinematics.base_from_tool(&m.end)))
            }
        };
        if let Some((joints, pose)) = finished {
            self.motion = Motion::Still { joints, pose };
        }
    }

    /// Freezes the arm where it is now.
    fn halt(&mut self) {
        self.settle();
        if !matches!(self.motion, Motion::Still { .. }) {
            let now = self.clock.now();
            self.motion = Motion::Still {
                joints: self.joint_positions_at(now),
                pose: self.tool_pose_at(now),
            };
        }
    }

    /// Starts a planned motion; no motion (already there) or a refusal leaves the arm stopped.
    fn start(&mut self, planned: Result<Option<Motion>, ArmError>) -> Result<(), ArmError> {
        match planned {
            Ok(Some(motion)) => {
                self.motion = motion;
                Ok(())
            }
            Ok(None) => {
                self.halt();
                Ok(())
            }
            Err(e) => {
                self.halt();
                Err(e)
            }
        }
    }

    /// Plans a Cartesian move from the arm's pose now; `Err` leaves the arm untouched.
    fn plan_cartesian(
        &self,
        target: &Isometry3<f64>,
        limits: &MotionLimits,
    ) -> Result<Option<CartesianMotion>, ArmError> {
        validate_positive(
            "TCP speed",
            limits.max_speed_m_s,
            self.max_tcp_speed_m_s,
            "m/s",
        )?;
        validate_positive(
            "TCP acceleration",
            limits.max_acceleration_m_s2,
            XARM7_MAX_TCP_ACCELERATION_M_S2,
            "m/s^2",
        )?;
        validate_positive(
            "TCP angular speed",
            limits.max_angular_speed_rad_s,
            XARM7_MAX_TCP_ANGULAR_SPEED_RAD_S,
            "rad/s",
        )?;
        let finite = target.translation.vector.iter().all(|v| v.is_finite())
            && target.rotation.coords.iter().all(|v| v.is_finite());
        if !finite {
            return Err(ArmError::Unreachable("target pose is not finite".into()));
        }
        let p = target.translation.vector;
        if !in_tcp_workspace(&p) {
            return Err(ArmError::Unreachable(format!(
                "TCP target ({:.3}, {:.3}, {:.3}) m is outside the xArm 7 workspace box",
                p.x, p.y, p.z
            )));
        }
        let now = self.clock.now();
        let start_pose = self.tool_pose_at(now);
        let start_joints = self.joint_positions_at(now);
        let length = (p - start_pose.translation.vector).norm();
        let turn = (start_pose.rotation.inverse() * target.rotation).scaled_axis();
        let angle = turn.norm();
        let samples = straight_path_joints(&self.kinematics, &start_pose, &start_joints, target)?;
        let segments = samples.len() - 1;
        let joint_rate_per_s = samples
            .windows(2)
            .map(|w| (0..JOINT_COUNT).map(|i| (w[1][i] - w[0][i]).abs()).fold(0.0, f64::max) * segments as f64)
            .fold(0.0, f64::max);
        if length < 1e-12 && angle < 1e-12 {
            return Ok(None);
        }

        // Speed and acceleration of the path parameter s in [0, 1].
        let mut s_speed = f64::INFINITY;
        let mut s_accel = f64::INFINITY;
        if length > 0.0 {
            s_speed = s_speed.min(limits.max_speed_m_s / length);
            s_accel = s_accel.min(limits.max_acceleration_m_s2 / length);
        }
        if angle > 0.0 {
            // Angular acceleration: the angular speed limit reached in the time
            // the linear limit takes.
            let angular_accel = limits.max_angular_speed_rad_s * limits.max_acceleration_m_s2
                / limits.max_speed_m_s;
            s_speed = s_speed.min(limits.max_angular_speed_rad_s / angle);
            s_accel = s_accel.min(angular_accel / angle);
        }
        if joint_rate_per_s > 0.0 {
            s_speed = s_speed.min(XARM7_MAX_JOINT_SPEED_RAD_S / joint_rate_per_s);
            s_accel = s_accel.min(XARM7_MAX_JOINT_ACCELERATION_RAD_S2 / joint_rate_per_s);
        }
        Ok(Some(CartesianMotion {
            start_time: now,
            start_pose,
            end_pose: *target,
            turn,
            profile: TrapezoidProfile::new(1.0, s_speed, s_accel),
            samples,
        }))
    }

    /// Plans a joint move from the arm's joints now.
    fn plan_joints(
        &self,
        joints: &JointPositions,
        max_joint_speed_rad_s: f64,
    ) -> Result<Option<JointMotion>, ArmError> {
        validate_positive(
            "joint speed",
            max_joint_speed_rad_s,
            XARM7_MAX_JOINT_SPEED_RAD_S,
            "rad/s",
        )?;
        self.kinematics.check_limits(joints)?;
        let now = self.clock.now();
        let start = self.joint_positions_at(now);
        let largest = (0..JOINT_COUNT)
            .map(|i| (joints[i] - start[i]).abs())
            .fold(0.0, f64::max);
        if largest < 1e-12 {
            return Ok(None);
        }
        Ok(Some(JointMotion {
            start_time: now,
            start,
            end: *joints,
            profile: TrapezoidProfile::new(
                1.0,
                max_joint_speed_rad_s / largest,
                XARM7_MAX_JOINT_ACCELERATION_RAD_S2 / largest,
            ),
        }))
    }
}

impl Arm for SimArm {
    fn move_to(
        &mut self,
        base_from_tool: &Isometry3<f64>,
        limits: &MotionLimits,
    ) -> Result<(), ArmError> {
        self.settle();
        let planned = self.plan_cartesian(base_from_tool, limits).map(|m| m.map(Motion::Cartesian));
        self.start(planned)
    }

    fn move_joints(
        &mut self,
        joints: &JointPositions,
        max_joint_speed_rad_s: f64,
    ) -> Result<(), ArmError> {
        self.settle();
        let planned = self.plan_joints(joints, max_joint_speed_rad_s).map(|m| m.map(Motion::Joint));
        self.start(planned)
    }

    fn tool_pose(&mut self) -> Result<Isometry3<f64>, ArmError> {
        self.settle();
        Ok(self.tool_pose_at(self.clock.now()))
    }

    fn joint_positions(&mut self) -> Result<JointPositions, ArmError> {
        self.settle();
        Ok(self.joint_positions_at(self.clock.now()))
    }

    fn is_moving(&mut self) -> Result<bool, ArmError> {
        self.settle();
        Ok(!matches!(self.motion, Motion::Still { .. }))
    }

    fn stop(&mut self) -> Result<(), ArmError> {
        self.halt();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::sim::kinematics::tests::assert_pose_close;

    fn offset_target(arm: &SimArm, shift: Vector3<f64>, turn_about_z: f64) -> Isometry3<f64> {
        let home = arm.home_pose();
        Isometry3::from_parts(
            Translation3::from(home.translation.vector + shift),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), turn_about_z) * home.rotation,
        )
    }

    #[test]
    fn starts_at_home_pointing_down() {
        let mut arm = SimArm::new(SimClock::new());
        let pose = arm.tool_pose().expect("pose");
        let approach = pose.rotation * Vector3::z();
        assert!(
            (approach + Vector3::z()).norm() < 1e-9,
            "tool points {approach:?}"
        );
        assert!(pose.translation.vector.x > 0.3 && pose.translation.vector.z > 0.2);
        assert!(in_tcp_workspace(&pose.translation.vector));
        assert!(!arm.is_moving().expect("moving"));
        assert_eq!(arm.joint_positions().expect("joints"), HOME_JOINTS);
    }

    #[test]
    fn trapezoid_profile_respects_its_limits() {
        let p = TrapezoidProfile::new(1.0, 0.5, 2.0);
        // 0.25 s to reach 0.5, 0.0625 each ramp, cruise 0.875 / 0.5 = 1.75 s.
        assert!((p.duration() - 2.25).abs() < 1e-12);
        assert!((p.position(p.duration()) - 1.0).abs() < 1e-12);
        assert!((p.position(0.5 * p.duration()) - 0.5).abs() < 1e-12);
        let short = TrapezoidProfile::new(0.01, 0.5, 2.0);
        assert!(short.peak_speed() < 0.5);
        assert!((short.duration() - 2.0 * (0.01f64 / 2.0).sqrt()).abs() < 1e-12);
        let dt = 1e-4;
        let mut t = 0.0;
        while t < p.duration() {
            let v = (p.position(t + dt) - p.position(t)) / dt;
            assert!(v <= 0.5 + 1e-9);
            assert!((p.speed(t) - p.speed(t + dt)).abs() / dt <= 2.0 + 1e-6);
            t += dt;
        }
    }

    #[test]
    fn cartesian_move_is_straight_within_limits_and_reaches_target() {
        let clock = SimClock::new();
        let mut arm = SimArm::new(clock.clone());
        let start = arm.tool_pose().expect("pose");
        let target = offset_target(&arm, Vector3::new(0.12, 0.15, -0.1), 0.4);
        let limits = MotionLimits::DEFAULT_HANDOVER;
        arm.move_to(&target, &limits).expect("move accepted");
        assert!(arm.is_moving().expect("moving"));
        let t0 = arm.motion_start_time().expect("start");
        let t1 = arm.motion_end_time().expect("end");
        let length = (target.translation.vector - start.translation.vector).norm();
        assert!(
            t1 - t0 >= length / limits.max_speed_m_s,
            "too fast: {} s for {length} m",
            t1 - t0
        );

        // Mid-time: on the straight line, halfway (the profile is symmetric).
        let mid = arm.tool_pose_at(0.5 * (t0 + t1)).translation.vector;
        let a = start.translation.vector;
        let dir = (target.translation.vector - a).normalize();
        let off_line = ((mid - a) - dir * (mid - a).dot(&dir)).norm();
        assert!(off_line < 1e-9, "mid point {off_line} m off the line");
        assert!(((mid - a).dot(&dir) - 0.5 * length).abs() < 1e-9);
        // ...and the joints there put the TCP there.
        clock.set(0.5 * (t0 + t1)).expect("clock");
        let mid_joints = arm.joint_positions().expect("joints");
        assert_pose_close(
            &arm.kinematics().base_from_tool(&mid_joints),
            &arm.tool_pose().expect("pose"),
            1e-4,
            1e-3,
        );

        // Finite-difference speeds stay under the limits and get close to them.
        let (mut peak, mut peak_angular) = (0.0f64, 0.0f64);
        let steps = 2000;
        for k in 0..=steps {
            let t = t0 + (t1 - t0) * k as f64 / steps as f64;
            peak = peak.max(arm.tcp_speed_at(t, 1e-4));
            peak_angular = peak_angular.max(arm.tcp_angular_speed_at(t, 1e-4));
        }
        assert!(peak <= limits.max_speed_m_s * 1.001, "peak speed {peak}");
        assert!(peak >= limits.max_speed_m_s * 0.9, "peak speed only {peak}");
        assert!(
            peak_angular <= limits.max_angular_speed_rad_s * 1.001,
            "peak angular speed {peak_angular}"
        );

        // At the end time: at the target, stopped, joints agreeing.
        clock.set(t1).expect("clock");
        assert!(!arm.is_moving().expect("moving"));
        assert_pose_close(&arm.tool_pose().expect("pose"), &target, 1e-9, 1e-9);
        let joints = arm.joint_positions().expect("joints");
        arm.kinematics()
            .check_limits(&joints)
            .expect("within limits");
        assert_pose_close(
            &arm.kinematics().base_from_tool(&joints),
            &target,
            1e-4,
            1e-3,
        );
        clock.advance(3.0).expect("clock");
        assert_pose_close(&arm.tool_pose().expect("pose"), &target, 1e-12, 1e-12);
    }

    #[test]
    fn joints_follow_the_path_continuously() {
        let clock = SimClock::new();
        let mut arm = SimArm::new(clock.clone());
        let target = offset_target(&arm, Vector3::new(-0.1, -0.2, 0.05), -0.6);
        arm.move_to(&target, &MotionLimits::DEFAULT_HANDOVER)
            .expect("move");
        let (t0, t1) = (
            arm.motion_start_time().expect("t0"),
            arm.motion_end_time().expect("t1"),
        );
        let dt = 0.01;
        let mut previous = arm.joint_positions_at(t0);
        let mut t = t0 + dt;
        while t <= t1 + dt {
            let joints = arm.joint_positions_at(t);
            for i in 0..JOINT_COUNT {
                let rate = (joints[i] - previous[i]).abs() / dt;
                assert!(
                    rate <= XARM7_MAX_JOINT_SPEED_RAD_S * 1.05 + 0.05,
                    "joint {i} at {rate} rad/s"
                );
            }
            assert_pose_close(
                &arm.kinematics().base_from_tool(&joints),
                &arm.tool_pose_at(t),
                1e-4,
                1e-3,
            );
            previous = joints;
            t += dt;
        }
    }

    #[test]
    fn stop_mid_move_freezes_the_pose() {
        let clock = SimClock::new();
        let mut arm = SimArm::new(clock.clone());
        let target = offset_target(&arm, Vector3::new(0.0, 0.2, 0.0), 0.0);
        arm.move_to(&target, &MotionLimits::DEFAULT_HANDOVER)
            .expect("move");
        let end = arm.motion_end_time().expect("end");
        clock.set(0.4 * end).expect("clock");
        arm.stop().expect("stop");
        let frozen = arm.tool_pose().expect("pose");
        let frozen_joints = arm.joint_positions().expect("joints");
        assert!(!arm.is_moving().expect("moving"));
        assert!(arm.motion_end_time().is_none());
        // Part of the way, not at either end.
        let home = arm.home_pose();
        let moved = (frozen.translation.vector - home.translation.vector).norm();
        assert!(moved > 0.01 && moved < 0.19, "moved {moved} m");
        clock.advance(10.0).expect("clock");
        assert_eq!(arm.tool_pose().expect("pose"), frozen);
        assert_eq!(arm.joint_positions().expect("joints"), frozen_joints);
    }

    #[test]
    fn joint_move_past_a_limit_is_refused_and_the_arm_stays() {
        let clock = SimClock::new();
        let mut arm = SimArm::new(clock.clone());
        let before = arm.tool_pose().expect("pose");
        let mut target = HOME_JOINTS;
        target[3] = 4.0; // joint 4 tops out at 225 deg = 3.93 rad
        match arm.move_joints(&target, 1.0) {
            Err(ArmError::JointLimit {
                joint,
                value_rad,
                max_rad,
                ..
            }) => {
                assert_eq!(joint, 3);
                assert_eq!(value_rad, 4.0);
                assert!((max_rad - 225f64.to_radians()).abs() < 1e-12);
            }
            other => panic!("expected a joint-limit error, got {other:?}"),
        }
        clock.advance(2.0).expect("clock");
        assert!(!arm.is_moving().expect("moving"));
        assert_eq!(arm.tool_pose().expect("pose"), before);
        assert_eq!(arm.joint_positions().expect("joints"), HOME_JOINTS);
    }

    #[test]
    fn joint_move_is_synchronised_and_within_speed() {
        let clock = SimClock::new();
        let mut arm = SimArm::new(clock.clone());
        let target = [0.5, 0.1, -0.3, 1.6, 0.2, 1.5, -0.8];
        let speed = 0.8;
        arm.move_joints(&target, speed).expect("move");
        let (t0, t1) = (
            arm.motion_start_time().expect("t0"),
            arm.motion_end_time().expect("t1"),
        );
        // Halfway in time, every joint is halfway.
        let mid = arm.joint_positions_at(0.5 * (t0 + t1));
        for i in 0..JOINT_COUNT {
            assert!(
                (mid[i] - 0.5 * (HOME_JOINTS[i] + target[i])).abs() < 1e-9,
                "joint {i}"
            );
        }
        let dt = 1e-3;
        let mut t = t0;
        while t < t1 {
            let (a, b) = (arm.joint_positions_at(t), arm.joint_positions_at(t + dt));
            for i in 0..JOINT_COUNT {
                assert!(
                    (b[i] - a[i]).abs() / dt <= speed * (1.0 + 1e-9),
                    "joint {i} too fast"
                );
            }
            t += dt;
        }
        clock.set(t1).expect("clock");
        assert!(!arm.is_moving().expect("moving"));
        assert_eq!(arm.joint_positions().expect("joints"), target);
        assert_pose_close(
            &arm.tool_pose().expect("pose"),
            &arm.kinematics().base_from_tool(&target),
            1e-12,
            1e-12,
        );
    }

    #[test]
    fn limits_above_the_cap_or_not_positive_are_invalid() {
        let clock = SimClock::new();
        let mut arm = SimArm::new(clock.clone());
        let target = offset_target(&arm, Vector3::new(0.05, 0.0, 0.0), 0.0);
        let base = MotionLimits::DEFAULT_HANDOVER;
        let bad = [
            MotionLimits {
                max_speed_m_s: 1.5,
                ..base
            },
            MotionLimits {
                max_speed_m_s: -0.1,
                ..base
            },
            MotionLimits {
                max_speed_m_s: f64::NAN,
                ..base
            },
            MotionLimits {
                max_acceleration_m_s2: 0.0,
                ..base
            },
            MotionLimits {
                max_angular_speed_rad_s: 10.0,
                ..base
            },
        ];
        for limits in bad {
            assert!(
                matches!(
                    arm.move_to(&target, &limits),
                    Err(ArmError::InvalidLimits(_))
                ),
                "{limits:?}"
            );
            assert!(!arm.is_moving().expect("moving"));
        }
        assert!(matches!(
            arm.move_joints(&HOME_JOINTS, 4.0),
            Err(ArmError::InvalidLimits(_))
        ));
        // A reduced cap refuses what the full arm accepts.
        let mut reduced = SimArm::new(clock).with_max_tcp_speed(0.25).expect("cap");
        let fast = MotionLimits {
            max_speed_m_s: 0.3,
            ..base
        };
        assert!(matches!(
            reduced.move_to(&target, &fast),
            Err(ArmError::InvalidLimits(_))
        ));
        assert!(arm.move_to(&target, &fast).is_ok());
        assert!(
            SimArm::new(SimClock::new())
                .with_max_tcp_speed(2.0)
                .is_err()
        );
    }

    #[test]
    fn unreachable_targets_are_refused_and_the_arm_stops() {
        let clock = SimClock::new();
        let mut arm = SimArm::new(clock.clone());
        let home = arm.home_pose();
        let limits = MotionLimits::DEFAULT_HANDOVER;
        // Outside the workspace box.
        let far = Isometry3::from_parts(Translation3::new(1.5, 0.0, 0.3), home.rotation);
        assert!(matches!(
            arm.move_to(&far, &limits),
            Err(ArmError::Unreachable(_))
        ));
        // Inside the box but beyond the arm's stretch.
        let beyond = Isometry3::from_parts(Translation3::new(0.74, 0.0, 0.9), home.rotation);
        assert!(matches!(
            arm.move_to(&beyond, &limits),
            Err(ArmError::Unreachable(_))
        ));
        assert_eq!(arm.tool_pose().expect("pose"), home);

        // Refused while moving: the arm stops where it was.
        let ok = offset_target(&arm, Vector3::new(0.0, -0.15, 0.0), 0.0);
        arm.move_to(&ok, &limits).expect("move");
        clock.advance(0.3).expect("clock");
        let here = arm.tool_pose().expect("pose");
        assert!(arm.move_to(&beyond, &limits).is_err());
        assert!(!arm.is_moving().expect("moving"));
        clock.advance(1.0).expect("clock");
        assert_eq!(arm.tool_pose().expect("pose"), here);
    }

    #[test]
    fn a_reachable_target_whose_straight_path_is_not_is_refused() {
        // Low and close to the base: the target has a solution, but the
        // straight line from home drives the elbow into its limit.
        let clock = SimClock::new();
        let mut arm = SimArm::new(clock.clone());
        let home = arm.home_pose();
        let target = Isometry3::from_parts(Translation3::new(0.1, 0.0, 0.05), home.rotation);
        let solution = arm
            .kinematics()
            .inverse(&target, &HOME_JOINTS)
            .expect("the target itself is reachable");
        assert_pose_close(
            &arm.kinematics().base_from_tool(&solution),
            &target,
            1e-4,
            1e-3,
        );
        match arm.move_to(&target, &MotionLimits::DEFAULT_HANDOVER) {
            Err(ArmError::Unreachable(reason)) => {
                assert!(reason.contains("straight path"), "{reason}")
            }
            other => panic!("expected the path to be refused, got {other:?}"),
        }
        clock.advance(1.0).expect("clock");
        assert!(!arm.is_moving().expect("moving"));
        assert_eq!(arm.tool_pose().expect("pose"), home);
        // A joint move there is fine, and from there the TCP is at the target.
        arm.move_joints(&solution, 1.0).expect("joint move");
        clock
            .set(arm.motion_end_time().expect("end"))
            .expect("clock");
        assert_pose_close(&arm.tool_pose().expect("pose"), &target, 1e-4, 1e-3);
    }

    #[test]
    fn a_chain_of_straight_moves_is_checked_whole_before_the_arm_moves() {
        let clock = SimClock::new();
        let mut arm = SimArm::new(clock.clone());
        let home = arm.home_pose();
        let above = offset_target(&arm, Vector3::new(0.05, 0.05, -0.05), 0.0);
        let lower = offset_target(&arm, Vector3::new(0.05, 0.05, -0.15), 0.0);
        // Followable: the chain ends at the joints the arm itself reaches by the same two moves.
        let end = straight_legs_joints(arm.kinematics(), &home, &HOME_JOINTS, &[above, lower]).expect("followable");
        for leg in [above, lower] {
            arm.move_to(&leg, &MotionLimits::DEFAULT_HANDOVER).expect("move");
            clock.set(arm.motion_end_time().expect("end")).expect("clock");
        }
        let reached = arm.joint_positions().expect("joints");
        assert!((0..JOINT_COUNT).all(|i| (reached[i] - end[i]).abs() < 1e-9), "{reached:?} vs {end:?}");
        // The low target near the base (see the test above) as the second of three legs: the whole
        // chain is refused, naming that leg, though its first leg alone is fine.
        let near_base = Isometry3::from_parts(Translation3::new(0.1, 0.0, 0.05), home.rotation);
        match straight_legs_joints(arm.kinematics(), &home, &HOME_JOINTS, &[above, near_base, above]) {
            Err(ArmError::Unreachable(reason)) => assert!(reason.starts_with("leg 2 of 3: the straight path"), "{reason}"),
            other => panic!("expected leg 2 to be refused, got {other:?}"),
        }
        assert!(straight_legs_joints(arm.kinematics(), &home, &HOME_JOINTS, &[above]).is_ok());
        // No legs: where it started.
        assert_eq!(straight_legs_joints(arm.kinematics(), &home, &HOME_JOINTS, &[]).expect("nothing to do"), HOME_JOINTS);
    }

    #[test]
    fn a_new_move_replaces_the_running_one_from_the_current_pose() {
        let clock = SimClock::new();
        let mut arm = SimArm::new(clock.clone());
        let limits = MotionLimits::DEFAULT_HANDOVER;
        let first = offset_target(&arm, Vector3::new(0.0, 0.2, 0.0), 0.0);
        arm.move_to(&first, &limits).expect("move");
        clock.advance(0.5).expect("clock");
        let here = arm.tool_pose().expect("pose");
        let second = offset_target(&arm, Vector3::new(0.1, 0.0, -0.1), 0.2);
        arm.move_to(&second, &limits).expect("move");
        assert_pose_close(&arm.tool_pose().expect("pose"), &here, 1e-12, 1e-12);
        clock
            .set(arm.motion_end_time().expect("end"))
            .expect("clock");
        assert_pose_close(&arm.tool_pose().expect("pose"), &second, 1e-12, 1e-12);
    }

    #[test]
    fn works_behind_the_trait_object() {
        let clock = SimClock::new();
        let mut arm: Box<dyn Arm> = Box::new(SimArm::new(clock.clone()));
        let mut target = arm.tool_pose().expect("pose");
        target.translation.vector.z -= 0.1;
        arm.move_to(&target, &MotionLimits::DEFAULT_HANDOVER)
            .expect("move");
        clock.advance(5.0).expect("clock");
        assert!(!arm.is_moving().expect("moving"));
        assert_pose_close(&arm.tool_pose().expect("pose"), &target, 1e-12, 1e-12);
    }
}

//! The task worker: one thread per arm that takes the next task from the
//! queue and runs its phases on the robot (thesis Fig. 8.7's pipeline):
//! perceive (RCV) -> grasp (GoalGrasp) -> deliver (platform or direct with
//! Deep-MPC) -> await the patient's confirmation.
//!
//! Every state change is committed to SQLite and only then announced.
//! Failures are handled as the thesis' participants asked (4.3, 8.5.2): a
//! grasp that slips is retried with the next grasp, then with a fresh
//! detection; a wrong item is put back where it was before the right one is
//! fetched; and every step is reported in plain words.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::Context;
use handover_core::draw::draw_box_3d;
use handover_core::grasp::{Grasp, GraspRecord, ObjectGrasps};
use handover_core::gripper_geometry::XARM_GRIPPER;
use handover_core::oriented_box::BoxRecord;
use handover_core::rcv::recursion::{Detection3d, RcvConfig};
use nalgebra::{Isometry3, Translation3};
use robot_io::arm::MotionLimits;
use robot_io::sim::kinematics::XArm7Kinematics;

use super::control::{Interrupt, TaskControl};
use super::direct_delivery::{DirectOutcome, deliver_to_hand};
use super::events::EventHub;
use crate::cli::grasp::{GraspMethod, LIFT_M, PRE_GRASP_M, draw_grasp, grasp_opening, plan, raised, scene_context, scene_objects, seeing};
use crate::domain::{HandoverMode, PathChoice};
use crate::robot::{MotionError, Perceived, RobotStation, RobotStatus, RobotView};
use crate::store::Store;
use crate::store::tasks::{Phase, PhaseStatus, Task, TaskChange, TaskStatus};

/// Grasps tried on one detection before detecting again.
const GRASPS_PER_DETECTION: usize = 2;
/// Detections tried before the grasp phase fails.
const DETECTION_ATTEMPTS: usize = 2;
/// Speed of the last few centimetres to and from an object, m/s.
const APPROACH_SPEED_M_S: f64 = 0.08;
/// How far the tool backs off along its approach axis before a joint move home, m.
const RETREAT_M: f64 = 0.08;
/// The farthest the tool centre point gets from any joint's axis, m (the flange's reach,
/// `robot_io::sim::kinematics::REACH_M`, plus the gripper): a joint turning at w rad/s moves the
/// tool at most this times w.
const TOOL_LEVER_M: f64 = 1.0;

/// Shared robot status, written by the worker and the stop/resume operations.
#[derive(Debug, Clone)]
pub struct StatusCell {
    inner: Arc<Mutex<RobotStatus>>,
}

impl StatusCell {
    /// A status for an arm of `kind`.
    pub fn new(kind: &'static str) -> StatusCell {
        StatusCell {
            inner: Arc::new(Mutex::new(RobotStatus {
                state: "idle",
                stopped: false,
                stop_reason: None,
                stopped_by: None,
                current_task_id: None,
                tcp_position_m: [0.0; 3],
                gripper_width_m: 0.0,
                holding: false,
                arm: kind,
            })),
        }
    }

    /// A copy of the status now.
    pub fn get(&self) -> RobotStatus {
        self.inner.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }

    /// Changes the status; returns the status after.
    pub fn update(&self, change: impl FnOnce(&mut RobotStatus)) -> RobotStatus {
        let mut status = self.inner.lock().unwrap_or_else(|p| p.into_inner());
        change(&mut status);
        status.state = if status.stopped {
            "stopped"
        } else if status.current_task_id.is_some() {
            "busy"
        } else {
            "idle"
        };
        status.clone()
    }
}

/// Why a task did not finish normally.
#[derive(Debug)]
enum Ending {
    /// It failed; the message says why, in plain words.
    Failed(String),
    /// Canceled by someone.
    Canceled(String),
    /// A stop was pulled.
    Killed,
    /// The wrong item: the replacement task comes next.
    WrongItem,
}

type Step<T> = Result<T, Ending>;

fn motion_ending(error: MotionError, what: &str, control: &TaskControl) -> Ending {
    match error {
        MotionError::Stopped => Ending::Killed,
        MotionError::Interrupted => match control.peek_interrupt() {
            Some(Interrupt::Cancel { by }) => Ending::Canceled(by),
            Some(Interrupt::WrongItem { .. }) => Ending::WrongItem,
            _ => Ending::Failed(format!("The arm was interrupted while {what}.")),
        },
        other => Ending::Failed(format!("The arm could not finish {what}: {other}.")),
    }
}

/// What the worker needs besides the robot.
pub struct WorkerContext {
    /// The database.
    pub store: Store,
    /// Where changes are announced.
    pub hub: Arc<EventHub>,
    /// The queue and interrupts.
    pub control: Arc<TaskControl>,
    /// The robot's status.
    pub status: StatusCell,
    /// The caregivers' view.
    pub view: Arc<Mutex<RobotView>>,
    /// To run database calls from the worker thread.
    pub runtime: tokio::runtime::Handle,
}

/// The worker: owns the robot.
pub struct Worker {
    station: RobotStation,
    context: WorkerContext,
    kinematics: XArm7Kinematics,
    /// Where the held (or last delivered) item was picked up: its tool pose at the grasp.
    picked_from: Option<Isometry3<f64>>,
    /// Where the last item was released on the platform (tool pose), for returning it.
    placed_at: Option<Isometry3<f64>>,
    /// The gripper's last reading: opening and holding.
    gripper_state: Mutex<(f64, bool)>,
}

impl Worker {
    /// A worker for `station`.
    pub fn new(station: RobotStation, context: WorkerContext) -> Worker {
        Worker { station, context, kinematics: XArm7Kinematics::new(), picked_from: None, placed_at: None, gripper_state: Mutex::new((0.0, false)) }
    }

    /// Runs until the control is shut down.
    pub fn run(mut self) {
        self.refresh_status(None);
        let mut was_stopped = false;
        while !self.context.control.is_shut_down() {
            let stopped = self.station.arm.stop_flag().is_stopped();
            if stopped {
                was_stopped = true;
                std::thread::sleep(Duration::from_millis(20));
                continue;
            }
            if was_stopped {
                was_stopped = false;
                self.recover_after_resume();
            }
            let Some(id) = self.context.control.next(Duration::from_millis(100)) else { continue };
            if let Err(error) = self.run_task(id) {
                // A database failure: nothing more can be recorded; say it in the log and go on.
                eprintln!("task {id}: {error:#}");
            }
            self.context.control.finish_current();
            self.refresh_status(None);
        }
    }

    fn store<T>(&self, future: impl std::future::Future<Output = Result<T, crate::store::StoreError>>) -> anyhow::Result<T> {
        Ok(self.context.runtime.block_on(future)?)
    }

    /// Commits `change`, then announces the task.
    fn change(&self, id: i64, change: TaskChange) -> anyhow::Result<Task> {
        let task = self.store(self.context.store.change_task(id, &change))?;
        self.context.hub.publish("task", Some(task.patient_id), &task);
        Ok(task)
    }

    fn say(&self, id: i64, kind: &str, message: impl Into<String>) -> anyhow::Result<Task> {
        self.change(id, TaskChange { event: Some((kind.into(), message.into())), ..TaskChange::default() })
    }

    fn refresh_status(&self, current: Option<i64>) {
        let pose = self.station.arm.tool_pose().ok();
        let (width, holding) = self.gripper_report();
        let status = self.context.status.update(|s| {
            s.current_task_id = current;
            if let Some(p) = pose {
                s.tcp_position_m = p.translation.vector.into();
            }
            s.gripper_width_m = width;
            s.holding = holding;
            s.stopped = self.station.arm.stop_flag().is_stopped();
        });
        self.context.hub.publish("robot", None, &status);
    }

    fn interrupted(&self) -> impl Fn() -> bool + '_ {
        || matches!(self.context.control.peek_interrupt(), Some(Interrupt::Cancel { .. } | Interrupt::WrongItem { .. }))
    }

    fn limits(&self, task: &Task) -> MotionLimits {
        let (_, top) = task.speed_band.range_m_s();
        MotionLimits { max_speed_m_s: top.min(0.25), ..MotionLimits::DEFAULT_HANDOVER }
    }

    fn move_to(&self, pose: &Isometry3<f64>, limits: &MotionLimits, what: &str) -> Step<()> {
        self.station.arm.move_and_wait(pose, limits, &self.interrupted()).map_err(|e| motion_ending(e, what, &self.context.control))
    }

    /// Back to the rest position: in a straight line where the arm's kinematics can follow one
    /// (checked before anything moves); otherwise straight back along the tool's approach axis by
    /// [`RETREAT_M`], away from whatever the fingers just let go of, and from there a joint move,
    /// whose path no joint limit can cut, at a joint speed that keeps the tool within `limits`.
    fn go_home(&self, limits: &MotionLimits) -> Step<()> {
        const WHAT: &str = "going back to the rest position";
        let home = self.station.geometry.home;
        let (Ok(now), Ok(joints)) = (self.station.arm.tool_pose(), self.station.arm.joint_positions()) else {
            return self.move_to(&home, limits, WHAT);
        };
        if self.follows(&now, &joints, &[home]) {
            return self.move_to(&home, limits, WHAT);
        }
        let retreat = now * Translation3::new(0.0, 0.0, -RETREAT_M);
        if self.follows(&now, &joints, &[retreat]) {
            self.move_to(&retreat, limits, WHAT)?;
        }
        let Ok(home_joints) = self.kinematics.inverse(&home, &robot_io::sim::arm::HOME_JOINTS) else {
            return self.move_to(&home, limits, WHAT);
        };
        let joint_speed = limits.max_speed_m_s / TOOL_LEVER_M;
        self.station.arm.move_joints_and_wait(&home_joints, joint_speed, &self.interrupted()).map_err(|e| motion_ending(e, WHAT, &self.context.control))
    }

    fn run_task(&mut self, id: i64) -> anyhow::Result<()> {
        let Some(task) = self.store(self.context.store.task(id))? else { return Ok(()) };
        if task.status != TaskStatus::Queued {
            return Ok(());
        }
        self.refresh_status(Some(id));
        let where_from = task.source.as_deref().map(|s| format!(" from the {s}")).unwrap_or_default();
        self.change(
            id,
            TaskChange {
                status: Some(TaskStatus::Underway),
                phase: Some(Some(Phase::Perceive)),
                phase_updates: vec![(Phase::Perceive, PhaseStatus::Underway)],
                event: Some(("started".into(), format!("Started: fetching the {}{where_from}.", describe(&task)))),
                ..TaskChange::default()
            },
        )?;
        let result = self.fetch_and_deliver(&task);
        let ending = match result {
            Ok(Ok(())) => return self.await_confirmation(&task),
            Ok(Err(ending)) => ending,
            Err(error) => Ending::Failed(format!("Something went wrong inside the robot service: {error:#}")),
        };
        self.end_task(&task, ending)
    }

    fn phase(&self, id: i64, finished: Phase, next: Phase, message: String) -> anyhow::Result<Task> {
        self.change(
            id,
            TaskChange {
                phase: Some(Some(next)),
                phase_updates: vec![(finished, PhaseStatus::Completed), (next, PhaseStatus::Underway)],
                event: Some(("phase".into(), message)),
                ..TaskChange::default()
            },
        )
    }

    fn fetch_and_deliver(&mut self, task: &Task) -> anyhow::Result<Step<()>> {
        let limits = self.limits(task);
        // Perceive and grasp, retrying the grasp and then the detection.
        for attempt in 0..DETECTION_ATTEMPTS {
            if attempt > 0 {
                self.say(task.id, "retry", "Looking at the table again to find another way to pick it up.")?;
            }
            let (perceived, target) = match self.perceive(task)? {
                Ok(found) => found,
                Err(ending) => return Ok(Err(ending)),
            };
            if attempt == 0 {
                self.phase(task.id, Phase::Perceive, Phase::Grasp, format!("Found the {} on the table; planning how to pick it up.", describe(task)))?;
            }
            match self.grasp(task, &perceived, target, &limits)? {
                Ok(()) => break,
                // A failed grasp is retried on a fresh detection, until the last attempt.
                Err(Ending::Failed(_)) if attempt + 1 < DETECTION_ATTEMPTS => {}
                Err(other) => return Ok(Err(other)),
            }
        }
        let destination = match task.mode {
            HandoverMode::Platform => "Bringing it to the platform.",
            HandoverMode::Direct => "Bringing it to your hand.",
        };
        self.phase(task.id, Phase::Grasp, Phase::Deliver, format!("Picked up the {}. {destination}", describe(task)))?;
        self.refresh_status(Some(task.id));
        let delivered = match task.mode {
            HandoverMode::Platform => self.deliver_to_platform(task, &limits),
            HandoverMode::Direct => self.deliver_direct(task, &limits)?,
        };
        self.refresh_status(Some(task.id));
        Ok(delivered)
    }

    /// Perceive: RCV on a fresh frame; the target is the best detection of the class (and colour).
    fn perceive(&mut self, task: &Task) -> anyhow::Result<Step<(Perceived, usize)>> {
        let mut perceived = match self.station.perception.perceive(Some(&task.item.class)) {
            Ok(p) => p,
            Err(error) => return Ok(Err(Ending::Failed(format!("The camera view could not be used: {error:#}.")))),
        };
        // The gripper in view is the robot's own, not an object on the table.
        if let Ok(base_from_tool) = self.station.arm.tool_pose() {
            perceived.drop_own_gripper(&(self.station.geometry.base_from_camera.inverse() * base_from_tool));
        }
        let candidates: Vec<usize> = (0..perceived.detections.len()).filter(|i| perceived.detections[*i].class == task.item.class).collect();
        self.update_view(&perceived, None);
        if candidates.is_empty() {
            let mut seen: Vec<String> = perceived.detections.iter().map(|d| d.class.replace('_', " ")).collect();
            seen.sort();
            seen.dedup();
            let seen = if seen.is_empty() { "nothing I know".to_string() } else { seen.join(", ") };
            return Ok(Err(Ending::Failed(format!("I could not see a {} on the table. I can see: {seen}.", task.item.label))));
        }
        let target = match &task.item.color {
            Some(color) => match pick_by_color(&perceived, &candidates, color) {
                Some(i) => i,
                None => return Ok(Err(Ending::Failed(format!("I could not see a {color} {} on the table.", task.item.label)))),
            },
            None => candidates.iter().copied().max_by(|a, b| perceived.detections[*a].score.total_cmp(&perceived.detections[*b].score)).unwrap_or(candidates[0]),
        };
        // Found only because it was asked for (RCV's `min_requested_score`, or its last resort below it): say so.
        let score = perceived.detections[target].score;
        let rcv = RcvConfig::default();
        if score < rcv.min_score {
            let message = if score < rcv.min_requested_score {
                format!(
                    "I can barely make out the {}: it is mostly hidden. Fetching what I think it is; stop me if it is the wrong one.",
                    task.item.label
                )
            } else {
                let percent = (score * 100.0).round();
                format!(
                    "I am not sure that is the {}: it is partly hidden or unclear ({percent}% sure). Fetching it; stop me if it is the wrong one.",
                    task.item.label
                )
            };
            self.say(task.id, "progress", message)?;
        }
        Ok(Ok((perceived, target)))
    }

    fn grasp(&mut self, task: &Task, perceived: &Perceived, target: usize, limits: &MotionLimits) -> anyhow::Result<Step<()>> {
        let geometry = self.station.geometry;
        let context = scene_context(&geometry.base_from_camera, geometry.table_z);
        let camera_from_tool = self.station.arm.tool_pose().ok().map(|tool| geometry.base_from_camera.inverse() * tool);
        let context = seeing(&context, &perceived.frame, camera_from_tool.as_ref());
        let mut objects = scene_objects(&perceived.frame, &perceived.detections, &context);
        // Only the chosen detection keeps the class, so the planner grasps that one.
        for (i, object) in objects.iter_mut().enumerate() {
            if i != target && object.class == task.item.class {
                object.class = format!("{}#other", object.class);
            }
        }
        let planned: ObjectGrasps = match plan(GraspMethod::Goalgrasp, &objects, &task.item.class, &context, &self.kinematics) {
            Ok(p) => p,
            Err(error) => return Ok(Err(Ending::Failed(format!("I could not find a safe way to pick up the {}: {error:#}.", task.item.label)))),
        };
        self.update_view(perceived, Some(&planned.grasps));
        let slow = MotionLimits { max_speed_m_s: APPROACH_SPEED_M_S.min(limits.max_speed_m_s), ..*limits };
        let platform = (task.mode == HandoverMode::Platform).then(|| self.platform_xy(task));
        let mut tried = 0;
        for grasp in &planned.grasps {
            if tried == GRASPS_PER_DETECTION {
                break;
            }
            let grasp_in_base = geometry.base_from_camera * grasp.tool_pose(&XARM_GRIPPER);
            let pre_in_base = geometry.base_from_camera * grasp.pre_grasp_tool_pose(&XARM_GRIPPER, PRE_GRASP_M);
            if self.kinematics.inverse(&pre_in_base, &robot_io::sim::arm::HOME_JOINTS).is_err() {
                continue;
            }
            let lift = raised(&grasp_in_base, LIFT_M);
            if platform.is_some_and(|xy| !self.can_carry_to_platform(xy, &lift)) {
                continue;
            }
            // The approach from where the arm is now, or from the rest position if only that works,
            // then down to the grasp and up with the item: the whole pick, checked before anything moves.
            let Some(approach) = self.approach_route(&pre_in_base, &[grasp_in_base, lift]) else { continue };
            tried += 1;
            if tried > 1 {
                self.say(task.id, "retry", "That grasp did not hold; trying the next best one.")?;
            }
            for waypoint in &approach {
                if let Err(e) = self.move_to(waypoint, limits, "moving above the item") {
                    return Ok(Err(e));
                }
            }
            self.gripper_open_to(grasp_opening(grasp))?;
            if let Err(e) = self.move_to(&grasp_in_base, &slow, "reaching for the item") {
                return Ok(Err(e));
            }
            let holding = self.gripper_close()?;
            if let Err(e) = self.move_to(&lift, &slow, "lifting the item") {
                return Ok(Err(e));
            }
            self.refresh_status(Some(task.id));
            if holding && self.holding() {
                self.picked_from = Some(grasp_in_base);
                return Ok(Ok(()));
            }
            self.gripper_open()?;
        }
        Ok(Err(Ending::Failed(if tried == 0 {
            format!("The arm cannot reach the {} from where it stands.", task.item.label)
        } else {
            format!("The {} slipped from the gripper {tried} times.", task.item.label)
        })))
    }

    /// The gripper's opening and whether it holds something, as it reports them.
    fn gripper_report(&self) -> (f64, bool) {
        // `state` needs `&mut`; the report is read through a short-lived clone-free call.
        match self.gripper_state.lock() {
            Ok(state) => *state,
            Err(p) => *p.into_inner(),
        }
    }

    fn holding(&mut self) -> bool {
        self.read_gripper().1
    }

    /// Reads the gripper now and remembers the reading for the status.
    fn read_gripper(&mut self) -> (f64, bool) {
        let reading = self.station.gripper.state().map(|s| (s.width_m, s.holding_object)).unwrap_or((0.0, false));
        if let Ok(mut state) = self.gripper_state.lock() {
            *state = reading;
        }
        reading
    }

    fn gripper_open(&mut self) -> anyhow::Result<()> {
        self.station.gripper.open().context("opening the gripper")?;
        self.wait_gripper();
        self.read_gripper();
        Ok(())
    }

    /// Moves the fingers to `width_m` apart (stopping early on an object),
    /// waits for them, and returns the reading.
    fn gripper_to(&mut self, width_m: f64, what: &'static str) -> anyhow::Result<(f64, bool)> {
        self.station.gripper.close_to(width_m).context(what)?;
        self.wait_gripper();
        Ok(self.read_gripper())
    }

    /// Opens (or closes) the fingers to `width_m` apart, as the planner checked them for a grasp.
    fn gripper_open_to(&mut self, width_m: f64) -> anyhow::Result<()> {
        self.gripper_to(width_m, "opening the gripper").map(|_| ())
    }

    /// Closes and returns whether the fingers stopped on something.
    fn gripper_close(&mut self) -> anyhow::Result<bool> {
        Ok(self.gripper_to(0.0, "closing the gripper")?.1)
    }

    /// Waits until the fingers stop moving (three equal readings), at most 3 s.
    fn wait_gripper(&mut self) {
        let mut last = f64::NAN;
        let mut still = 0;
        for _ in 0..600 {
            std::thread::sleep(Duration::from_millis(5));
            let Ok(state) = self.station.gripper.state() else { return };
            if (state.width_m - last).abs() < 1e-5 {
                still += 1;
                if still == 3 {
                    return;
                }
            } else {
                still = 0;
            }
            last = state.width_m;
        }
    }

    fn via_path(&self, task: &Task, limits: &MotionLimits) -> Step<()> {
        if task.path == PathChoice::ViaFixedPose {
            let fixed = self.station.geometry.fixed_pose;
            let keep = self.station.arm.tool_pose().map(|p| p.rotation).unwrap_or(fixed.rotation);
            self.move_to(&Isometry3::from_parts(fixed.translation, keep), limits, "moving to the fixed pose of path 1")?;
        }
        Ok(())
    }

    fn deliver_to_platform(&mut self, task: &Task, limits: &MotionLimits) -> Step<()> {
        self.via_path(task, limits)?;
        let platform = self.platform_xy(task);
        let tcp = self.station.arm.tool_pose().map_err(|e| Ending::Failed(format!("The arm stopped answering: {e}.")))?;
        let picked = self.picked_from.unwrap_or(tcp);
        let over = over_platform(platform, &tcp);
        for waypoint in self.carry_route(&tcp, &over) {
            self.move_to(&waypoint, limits, "carrying the item to the platform")?;
        }
        // Down to where the item was held above the table, lifted by the platform's height, plus 5 mm.
        let place_z = picked.translation.z + (self.station.geometry.platform_z - self.station.geometry.table_z) + 0.005;
        let place = Isometry3::from_parts(Translation3::new(platform[0], platform[1], place_z), tcp.rotation);
        let slow = MotionLimits { max_speed_m_s: APPROACH_SPEED_M_S.min(limits.max_speed_m_s), ..*limits };
        self.move_to(&place, &slow, "putting the item on the platform")?;
        self.gripper_open().map_err(|e| Ending::Failed(format!("{e:#}")))?;
        self.placed_at = Some(place);
        self.move_to(&raised(&place, 0.10), &slow, "moving back from the platform")?;
        self.go_home(limits)?;
        Ok(())
    }

    /// Whether the arm's kinematics can follow the straight legs `legs` one after the other, from
    /// `from` at joint positions `joints` (each leg solved as the arm solves it, before it moves).
    fn follows(&self, from: &Isometry3<f64>, joints: &robot_io::arm::JointPositions, legs: &[Isometry3<f64>]) -> bool {
        robot_io::sim::arm::straight_legs_joints(&self.kinematics, from, joints, legs).is_ok()
    }

    /// Whether a grasp lifted to `lift` can be carried to the platform at `platform` (x, y; directly
    /// or by one of [`Worker::carry_route`]'s detours): checked before the grasp is tried, since a
    /// grasp whose hold the wrist cannot carry over is no grasp for this delivery.
    fn can_carry_to_platform(&self, platform: [f64; 2], lift: &Isometry3<f64>) -> bool {
        let Ok(joints) = self.kinematics.inverse(lift, &robot_io::sim::arm::HOME_JOINTS) else { return false };
        let over = over_platform(platform, lift);
        self.carry_legs(lift, &over).iter().any(|legs| self.follows(lift, &joints, legs))
    }

    /// The straight moves to the pre-grasp pose `pre` that the arm's kinematics can follow, and
    /// then the moves `then` (the pick): directly from where the arm is, or through the rest
    /// position; `None` when neither works. Returns the moves up to `pre`.
    fn approach_route(&self, pre: &Isometry3<f64>, then: &[Isometry3<f64>]) -> Option<Vec<Isometry3<f64>>> {
        let (Ok(now), Ok(joints)) = (self.station.arm.tool_pose(), self.station.arm.joint_positions()) else { return Some(vec![*pre]) };
        let home = self.station.geometry.home;
        [vec![*pre], vec![home, *pre]].into_iter().find(|legs| {
            let whole: Vec<Isometry3<f64>> = legs.iter().chain(then).copied().collect();
            self.follows(&now, &joints, &whole)
        })
    }

    /// The routes considered for carrying the held item from `from` to `to`: the direct line, then
    /// two legs through a point raised above the middle of the line or above the rest position.
    fn carry_legs(&self, from: &Isometry3<f64>, to: &Isometry3<f64>) -> Vec<Vec<Isometry3<f64>>> {
        let middle = (from.translation.vector + to.translation.vector) / 2.0;
        let home = self.station.geometry.home.translation.vector;
        let height = from.translation.z.max(to.translation.z);
        let vias = [
            Translation3::new(middle.x, middle.y, height + 0.10),
            Translation3::new(home.x, home.y, height),
            Translation3::new(home.x, home.y, height + 0.10),
        ];
        std::iter::once(vec![*to]).chain(vias.iter().map(|via| vec![Isometry3::from_parts(*via, from.rotation), *to])).collect()
    }

    /// The straight moves that carry the held item from `from` to `to`: the first route of
    /// [`Worker::carry_legs`] the arm's kinematics can follow, checked before anything moves (a
    /// real controller faults on a path it cannot follow). When none can be followed, the direct
    /// line, and the arm's refusal explains why.
    fn carry_route(&self, from: &Isometry3<f64>, to: &Isometry3<f64>) -> Vec<Isometry3<f64>> {
        let Ok(joints) = self.station.arm.joint_positions() else { return vec![*to] };
        self.carry_legs(from, to).into_iter().find(|legs| self.follows(from, &joints, legs)).unwrap_or_else(|| vec![*to])
    }

    fn platform_xy(&self, task: &Task) -> [f64; 2] {
        let stored = self.context.runtime.block_on(self.context.store.preferences(task.patient_id)).ok().flatten();
        stored.map_or(crate::robot::sim_station::DEFAULT_PLATFORM_XY, |p| [p.platform.x_m, p.platform.y_m])
    }

    fn deliver_direct(&mut self, task: &Task, limits: &MotionLimits) -> anyhow::Result<Step<()>> {
        if let Err(e) = self.via_path(task, limits) {
            return Ok(Err(e));
        }
        let Some(hand) = self.station.hand.as_mut() else {
            return Ok(Err(Ending::Failed("This robot cannot see hands yet, so it cannot hand items over directly. Please choose the platform.".into())));
        };
        let control = self.context.control.clone();
        let interrupted = move || matches!(control.peek_interrupt(), Some(Interrupt::Cancel { .. } | Interrupt::WrongItem { .. }));
        let home = self.station.geometry.home;
        let outcome = deliver_to_hand(&self.station.arm, hand.as_mut(), &*self.station.clock, task.speed_band, &home, &interrupted)?;
        match outcome {
            DirectOutcome::Released => {}
            DirectOutcome::Stopped => return Ok(Err(Ending::Killed)),
            DirectOutcome::Interrupted => return Ok(Err(motion_ending(MotionError::Interrupted, "handing the item over", &self.context.control))),
            DirectOutcome::HandNotReached(reason) => return Ok(Err(Ending::Failed(reason))),
        }
        self.gripper_open()?;
        self.placed_at = None;
        if let Err(e) = self.go_home(limits) {
            return Ok(Err(e));
        }
        Ok(Ok(()))
    }

    fn await_confirmation(&mut self, task: &Task) -> anyhow::Result<()> {
        let delivered = match task.mode {
            HandoverMode::Platform => format!("The {} is on the platform. Please tell me when you have it.", describe(task)),
            HandoverMode::Direct => format!("I handed you the {}. Please tell me when you have it.", describe(task)),
        };
        self.phase(task.id, Phase::Deliver, Phase::AwaitConfirmation, delivered)?;
        self.refresh_status(Some(task.id));
        loop {
            if self.station.arm.stop_flag().is_stopped() {
                // The item is delivered; a stop now ends the wait but nothing is lost.
                return self.complete(task, "Completed: the item was delivered before the robot was stopped.");
            }
            match self.context.control.take_interrupt() {
                Some(Interrupt::Confirm) => return self.complete(task, &format!("Completed: you have the {}.", describe(task))),
                Some(Interrupt::Cancel { by }) => return self.end_task(task, Ending::Canceled(by)),
                Some(Interrupt::WrongItem { .. }) => return self.end_task(task, Ending::WrongItem),
                None => {}
            }
            if self.context.control.has_queued() {
                return self.complete(task, "Completed: the item was delivered; the next request is starting.");
            }
            self.context.control.wait_for_interrupt_or_queue(Duration::from_millis(200));
        }
    }

    fn complete(&mut self, task: &Task, message: &str) -> anyhow::Result<()> {
        self.picked_from = None;
        self.change(
            task.id,
            TaskChange {
                status: Some(TaskStatus::Completed),
                phase: Some(None),
                phase_updates: vec![(Phase::AwaitConfirmation, PhaseStatus::Completed)],
                event: Some(("completed".into(), message.into())),
                ..TaskChange::default()
            },
        )?;
        Ok(())
    }

    fn skip_rest(task: &Task) -> Vec<(Phase, PhaseStatus)> {
        let mut updates = Vec::new();
        if let Some(current) = task.phase {
            updates.push((current, PhaseStatus::Failed));
        }
        updates.extend(Phase::FETCH.iter().map(|p| (*p, PhaseStatus::Skipped)));
        updates
    }

    fn end_task(&mut self, task: &Task, ending: Ending) -> anyhow::Result<()> {
        let current = self.store(self.context.store.task(task.id))?.unwrap_or_else(|| task.clone());
        match ending {
            Ending::Killed => {
                // The flag's reason first: it is set before the arm halts, the stored one just after.
                let flagged = self.station.arm.stop_flag().reason();
                let why = match flagged {
                    Some(r) => Some(r),
                    None => self.store(self.context.store.robot_stop())?.reason,
                }
                .map(|r| format!(": {r}"))
                .unwrap_or_default();
                self.change(
                    task.id,
                    TaskChange {
                        status: Some(TaskStatus::Killed),
                        phase: Some(None),
                        phase_updates: Self::skip_rest(&current),
                        failure: Some(format!("Stopped{why}. The arm is halted until a caregiver resumes it.")),
                        event: Some(("killed".into(), format!("The robot was stopped{why}. It will not move until a caregiver resumes it."))),
                        ..TaskChange::default()
                    },
                )?;
            }
            Ending::Canceled(by) => {
                self.put_back_if_holding(task)?;
                let _ = self.go_home(&self.limits(task));
                self.change(
                    task.id,
                    TaskChange {
                        status: Some(TaskStatus::Canceled),
                        phase: Some(None),
                        phase_updates: Self::skip_rest(&current),
                        failure: Some(format!("Canceled by {by}.")),
                        event: Some(("canceled".into(), format!("Canceled by {by}."))),
                        ..TaskChange::default()
                    },
                )?;
            }
            Ending::WrongItem => {
                self.return_wrong_item(task, &current)?;
            }
            Ending::Failed(reason) => {
                self.put_back_if_holding(task)?;
                let _ = self.go_home(&self.limits(task));
                self.change(
                    task.id,
                    TaskChange {
                        status: Some(TaskStatus::Failed),
                        phase: Some(None),
                        phase_updates: Self::skip_rest(&current),
                        failure: Some(reason.clone()),
                        event: Some(("failed".into(), format!("I could not finish: {reason}"))),
                        ..TaskChange::default()
                    },
                )?;
            }
        }
        Ok(())
    }

    /// If the gripper holds the item, puts it back where it was picked up.
    fn put_back_if_holding(&mut self, task: &Task) -> anyhow::Result<()> {
        if !self.holding() {
            return Ok(());
        }
        let Some(origin) = self.picked_from else { return Ok(()) };
        self.say(task.id, "progress", format!("Putting the {} back where it was.", describe(task)))?;
        let limits = self.limits(task);
        let slow = MotionLimits { max_speed_m_s: APPROACH_SPEED_M_S.min(limits.max_speed_m_s), ..limits };
        let steps = [(raised(&origin, LIFT_M), &limits), (raised(&origin, 0.005), &slow)];
        for (pose, l) in steps {
            if self.move_to(&pose, l, "putting the item back").is_err() {
                return Ok(());
            }
        }
        self.gripper_open()?;
        let _ = self.move_to(&raised(&origin, LIFT_M), &slow, "moving back from the item");
        self.picked_from = None;
        Ok(())
    }

    /// The wrong item: from the platform back to where it was, then the replacement runs next.
    fn return_wrong_item(&mut self, task: &Task, current: &Task) -> anyhow::Result<()> {
        self.change(
            task.id,
            TaskChange {
                add_phase: Some(Phase::ReturnItem),
                phase: Some(Some(Phase::ReturnItem)),
                ..TaskChange::default()
            },
        )?;
        self.change(
            task.id,
            TaskChange {
                phase_updates: vec![(Phase::ReturnItem, PhaseStatus::Underway)],
                event: Some(("phase".into(), format!("Sorry, that was the wrong item. Putting the {} back where it was.", describe(task)))),
                ..TaskChange::default()
            },
        )?;
        let limits = self.limits(task);
        let slow = MotionLimits { max_speed_m_s: APPROACH_SPEED_M_S.min(limits.max_speed_m_s), ..limits };
        let returned = if self.holding() {
            // Still carrying it.
            self.put_back_if_holding(task)?;
            true
        } else if let (Some(placed), Some(_)) = (self.placed_at, self.picked_from) {
            // On the platform: pick it up where it was put down, and put it back.
            let mut ok = self.move_to(&raised(&placed, 0.10), &limits, "going to the platform").is_ok();
            ok = ok && self.gripper_open().is_ok() && self.move_to(&placed, &slow, "reaching for the item").is_ok();
            ok = ok && self.gripper_close().unwrap_or(false);
            ok = ok && self.move_to(&raised(&placed, 0.10), &slow, "lifting the item").is_ok();
            if ok {
                self.put_back_if_holding(task)?;
            }
            ok
        } else {
            false
        };
        let _ = self.go_home(&limits);
        self.placed_at = None;
        let message = if returned {
            format!("Put the {} back where it was. Fetching the right item next.", describe(task))
        } else {
            format!("Could not take the {} back myself; please leave it on the platform. Fetching the right item next.", describe(task))
        };
        let mut updates = vec![(Phase::ReturnItem, if returned { PhaseStatus::Completed } else { PhaseStatus::Failed })];
        updates.extend(Self::skip_rest(current).into_iter().filter(|(p, _)| *p != Phase::ReturnItem));
        self.change(
            task.id,
            TaskChange {
                status: Some(TaskStatus::Failed),
                phase: Some(None),
                phase_updates: updates,
                failure: Some("Wrong item: the patient asked for a different one.".into()),
                event: Some(("failed".into(), message)),
                ..TaskChange::default()
            },
        )?;
        Ok(())
    }

    /// After a resume: an item left in the gripper by a stop goes back where it was picked up.
    fn recover_after_resume(&mut self) {
        if self.holding()
            && let Some(origin) = self.picked_from
        {
            let limits = MotionLimits { max_speed_m_s: APPROACH_SPEED_M_S, ..MotionLimits::DEFAULT_HANDOVER };
            let never = || false;
            let arm = self.station.arm.clone();
            let ok = arm.move_and_wait(&raised(&origin, LIFT_M), &limits, &never).is_ok()
                && arm.move_and_wait(&raised(&origin, 0.005), &limits, &never).is_ok();
            if ok {
                let _ = self.gripper_open();
                let _ = arm.move_and_wait(&raised(&origin, LIFT_M), &limits, &never);
            }
            self.picked_from = None;
        }
        let limits = MotionLimits { max_speed_m_s: 0.1, ..MotionLimits::DEFAULT_HANDOVER };
        let _ = self.station.arm.move_and_wait(&self.station.geometry.home, &limits, &|| false);
        self.refresh_status(None);
    }

    fn update_view(&self, perceived: &Perceived, grasps: Option<&[Grasp]>) {
        let base_from_camera = self.station.geometry.base_from_camera;
        let mut image = perceived.frame.color.clone();
        let mut plain = Vec::new();
        let _ = image::DynamicImage::ImageRgb8(image.clone()).write_to(&mut std::io::Cursor::new(&mut plain), image::ImageFormat::Png);
        for (i, d) in perceived.detections.iter().enumerate() {
            draw_box_3d(&mut image, &perceived.frame.intrinsics, &d.box_in_camera, handover_core::draw::palette_color(i));
        }
        if let Some(grasps) = grasps {
            for (rank, g) in grasps.iter().take(3).enumerate() {
                let color = if rank == 0 { [0, 220, 80] } else { [250, 200, 0] };
                draw_grasp(&mut image, &perceived.frame.intrinsics, g, color);
            }
        }
        let mut annotated = Vec::new();
        let _ = image::DynamicImage::ImageRgb8(image).write_to(&mut std::io::Cursor::new(&mut annotated), image::ImageFormat::Png);
        let frame = &perceived.frame;
        let (w, h) = (frame.intrinsics.width, frame.intrinsics.height);
        let step = ((f64::from(w) * f64::from(h) / 6000.0).sqrt().ceil() as u32).max(1);
        let mut points = Vec::new();
        for v in (0..h).step_by(step as usize) {
            for u in (0..w).step_by(step as usize) {
                let z = frame.depth_m.get(u, v);
                if z > 0.0 && z.is_finite() {
                    let p = base_from_camera * frame.intrinsics.unproject(u, v, f64::from(z));
                    let c = frame.color.get_pixel(u, v).0;
                    points.push([p.x as f32, p.y as f32, p.z as f32, f32::from(c[0]), f32::from(c[1]), f32::from(c[2])]);
                }
            }
        }
        let boxes = perceived
            .detections
            .iter()
            .map(|d| {
                let in_base = d.box_in_camera.transformed(&base_from_camera);
                let mut value = serde_json::to_value(BoxRecord::from(&in_base)).unwrap_or_default();
                if let Some(object) = value.as_object_mut() {
                    object.insert("class".into(), d.class.clone().into());
                    object.insert("score".into(), d.score.into());
                }
                value
            })
            .collect();
        let grasps = grasps
            .unwrap_or(&[])
            .iter()
            .take(10)
            .map(|g| serde_json::to_value(GraspRecord::from(g.transformed(&base_from_camera))).unwrap_or_default())
            .collect();
        let mut view = self.context.view.lock().unwrap_or_else(|p| p.into_inner());
        *view = RobotView { annotated_png: annotated, camera_png: plain, points, boxes, grasps };
    }
}


/// Where the carry to the platform at `platform` (x, y) ends: above it at `held`'s height, with
/// its rotation.
fn over_platform(platform: [f64; 2], held: &Isometry3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::new(platform[0], platform[1], held.translation.z), held.rotation)
}

/// "blue cup" or "cup".
pub fn describe(task: &Task) -> String {
    match &task.item.color {
        Some(color) => format!("{color} {}", task.item.label),
        None => task.item.label.clone(),
    }
}

/// Reference colours of the colour words patients use.
const NAMED_COLORS: [(&str, [f64; 3]); 12] = [
    ("red", [200.0, 40.0, 40.0]),
    ("blue", [50.0, 90.0, 190.0]),
    ("green", [60.0, 150.0, 70.0]),
    ("yellow", [235.0, 210.0, 60.0]),
    ("white", [240.0, 240.0, 240.0]),
    ("black", [30.0, 30.0, 30.0]),
    ("orange", [230.0, 130.0, 40.0]),
    ("purple", [140.0, 60.0, 160.0]),
    ("brown", [150.0, 100.0, 60.0]),
    ("grey", [128.0, 128.0, 128.0]),
    ("gray", [128.0, 128.0, 128.0]),
    ("pink", [230.0, 140.0, 170.0]),
];

/// The name of the reference colour nearest to `rgb`, comparing chromaticity
/// and brightness separately so that shading does not change the answer.
pub fn color_name(rgb: [f64; 3]) -> &'static str {
    let distance = |a: [f64; 3], b: [f64; 3]| {
        let (sa, sb) = (a.iter().sum::<f64>().max(1.0), b.iter().sum::<f64>().max(1.0));
        let chroma: f64 = (0..3).map(|i| (a[i] / sa - b[i] / sb).powi(2)).sum::<f64>().sqrt();
        let brightness = (sa - sb).abs() / 765.0;
        chroma * 3.0 + brightness * 0.6
    };
    NAMED_COLORS.iter().min_by(|x, y| distance(rgb, x.1).total_cmp(&distance(rgb, y.1))).map_or("grey", |c| c.0)
}

fn mean_color(perceived: &Perceived, detection: &Detection3d) -> [f64; 3] {
    let mut sum = [0.0; 3];
    let mut n = 0.0;
    for &(u, v) in &detection.pixels {
        if u < perceived.frame.color.width() && v < perceived.frame.color.height() {
            let c = perceived.frame.color.get_pixel(u, v).0;
            for i in 0..3 {
                sum[i] += f64::from(c[i]);
            }
            n += 1.0;
        }
    }
    if n == 0.0 { [128.0; 3] } else { sum.map(|s| s / n) }
}

/// The candidate whose mean colour is named `color` (the nearest in colour if several).
fn pick_by_color(perceived: &Perceived, candidates: &[usize], color: &str) -> Option<usize> {
    let wanted = if color == "gray" { "grey" } else { color };
    candidates.iter().copied().find(|i| {
        let name = color_name(mean_color(perceived, &perceived.detections[*i]));
        name == wanted || (wanted == "grey" && name == "gray")
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colour_names_survive_shading() {
        assert_eq!(color_name([200.0, 40.0, 40.0]), "red");
        assert_eq!(color_name([100.0, 20.0, 20.0]), "red", "a shaded red is still red");
        assert_eq!(color_name([40.0, 80.0, 150.0]), "blue");
        assert_eq!(color_name([245.0, 245.0, 240.0]), "white");
        assert_eq!(color_name([25.0, 25.0, 30.0]), "black");
        assert_eq!(color_name([235.0, 205.0, 60.0]), "yellow");
    }
}

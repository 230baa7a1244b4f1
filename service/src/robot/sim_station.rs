//! The simulated cell as the service's default robot: a generated bedside
//! scene with the items patients ask for most (thesis 8.3: water, drugs,
//! electronic devices, food), a handover platform, the xArm 7 with its gripper,
//! the RGB-D camera, and a person's hand moving in the handover zone for
//! direct handovers. The cell's clock runs with wall time, `speed` times
//! faster, so motions take the time they would take on the real arm.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Context;
use nalgebra::{Isometry3, Point3, Translation3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use robot_io::sim::catalog::ObjectClass;
use robot_io::sim::cell::SimCell;
use robot_io::sim::realtime::RealTimeClock;
use robot_io::sim::hand::HandSpec;
use robot_io::sim::scene::Surface;
use robot_io::sim::scene_generator::{SceneRequest, generate};

use super::perception::SimPerception;
use super::{CellGeometry, HandSource, RobotStation, SharedArm, StopFlag};
use crate::cli::detect::rcv_config;
use crate::handover_trials::perception::PerceptionConfig;
use crate::handover_trials::random_hand::random_hand;

/// The items on the simulated bedside table unless configured otherwise.
pub const DEFAULT_ITEMS: [&str; 6] = ["water_bottle", "pill_bottle", "cup", "remote_control", "apple", "phone"];

/// What the simulated cell is made of.
#[derive(Debug, Clone, PartialEq)]
pub struct SimSettings {
    /// Seed of the scene and the hand.
    pub seed: u64,
    /// Item classes on the table (1-8, each once).
    pub items: Vec<String>,
    /// Simulated seconds per wall-clock second.
    pub speed: f64,
    /// The 2D detectors RCV runs on.
    pub detector: SimDetector,
}

/// The 2D detectors behind the simulated cell's RCV.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum SimDetector {
    /// The simulator's own 2D labels: the rest of the task is exercised without detection errors.
    #[default]
    SimulatorLabels,
    /// Trained ONNX models (camera image, pseudo-views), as on a real camera (#4).
    Models {
        /// Camera-image model.
        camera: PathBuf,
        /// Pseudo-view model.
        view: PathBuf,
    },
}

impl Default for SimSettings {
    fn default() -> Self {
        SimSettings { seed: 7, items: DEFAULT_ITEMS.iter().map(|s| s.to_string()).collect(), speed: 1.0, detector: SimDetector::default() }
    }
}

/// The handover platform of the simulated cell: a tray on the patient's side of the table.
pub fn platform_surface(center: [f64; 2]) -> Surface {
    Surface { center, size: [0.16, 0.16], height: 0.05, color: [90, 140, 200] }
}

/// The default platform centre, base frame (as in `handover sim demo`).
pub const DEFAULT_PLATFORM_XY: [f64; 2] = [0.40, -0.37];

/// The simulated person's hand, seen at the rate, latency, noise and dropout of
/// RCV's hand detection (about 7 Hz, thesis 5.3.5; [`PerceptionConfig`]).
pub struct SimHand {
    hand: HandSpec,
    perception: PerceptionConfig,
    rng: ChaCha8Rng,
}

impl SimHand {
    /// The hand of `seed`.
    pub fn new(seed: u64) -> SimHand {
        SimHand { hand: random_hand(seed), perception: PerceptionConfig::default(), rng: ChaCha8Rng::seed_from_u64(seed ^ 0x4A4D) }
    }
}

impl HandSource for SimHand {
    fn palm_at(&mut self, t_s: f64) -> Option<Point3<f64>> {
        // What a detection finishing now saw: the hand one latency ago.
        let seen_at = (t_s - self.perception.latency_s).max(0.0);
        self.perception
            .detects(&mut self.rng)
            .then(|| Point3::from(self.hand.base_from_hand(seen_at).translation.vector) + self.perception.noise(&mut self.rng))
    }
}

/// How the worker reaches the simulated arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArmLink {
    /// Through the cell's own `Arm` and `Gripper` handles.
    Direct,
    /// Through the xArm network driver and a loopback controller that speaks
    /// the xArm protocol on 127.0.0.1 (robot_io::xarm), as a real arm would be reached.
    XArmLoopback,
}

/// A running simulated cell: the station for the worker plus handles for status and views.
pub struct SimStation {
    /// The cell (for status and rendering).
    pub cell: SimCell,
    /// Keeps the clock running with wall time.
    pub clock: RealTimeClock,
    /// The loopback xArm controller, when the arm is reached through the driver.
    pub controller: Option<robot_io::xarm::LoopbackServer>,
}

/// Builds the simulated cell and its station.
///
/// With [`ArmLink::XArmLoopback`] this connects the xArm driver, which blocks:
/// call it outside the async runtime (e.g. in `spawn_blocking`).
pub fn build(settings: &SimSettings, platform_xy: [f64; 2], stop: Arc<StopFlag>, link: ArmLink) -> anyhow::Result<(RobotStation, SimStation)> {
    anyhow::ensure!(settings.speed.is_finite() && settings.speed > 0.0, "the simulation speed must be positive");
    let classes = settings
        .items
        .iter()
        .map(|name| ObjectClass::from_name(name).with_context(|| format!("unknown item {name:?} for the simulated table")))
        .collect::<anyhow::Result<Vec<_>>>()?;
    anyhow::ensure!((1..=8).contains(&classes.len()), "the simulated table holds 1 to 8 items");
    let platform = platform_surface(platform_xy);
    let request = SceneRequest { classes: classes.clone(), platform: Some(platform), ..SceneRequest::new(settings.seed, classes.len()) };
    let scene = generate(&request).context("generating the simulated bedside table")?.scene;
    let base_from_camera = scene.camera.base_from_camera;
    let table_z = scene.table.height;
    let cell = SimCell::new(scene, settings.seed);
    let home = cell.arm().home_pose();
    // Path 1's fixed pose: above the table's near edge, between the items and the person.
    let fixed_pose = Isometry3::from_parts(Translation3::new(0.32, -0.15, home.translation.z), home.rotation);
    let geometry = CellGeometry { base_from_camera, table_z, platform_z: platform.height, home, fixed_pose };
    let config = rcv_config(None, Some(&base_from_camera))?;
    let clock = cell.clock();
    let realtime = RealTimeClock::start(clock.clone(), settings.speed).context("starting the simulated clock")?;
    let (arm, gripper, controller, arm_kind): (Box<dyn robot_io::arm::Arm>, Box<dyn robot_io::arm::Gripper>, _, &'static str) = match link {
        ArmLink::Direct => (Box::new(cell.arm()), Box::new(cell.gripper()), None, "simulated"),
        ArmLink::XArmLoopback => {
            use robot_io::xarm::{LoopbackConfig, LoopbackServer, XArm, XArmConfig};
            let listen = std::net::SocketAddr::from(([127, 0, 0, 1], 0));
            let server = LoopbackServer::start_with_cell(&cell, LoopbackConfig::new(listen), None).context("starting the loopback xArm controller")?;
            let arm = XArm::connect(XArmConfig::new(server.addr().to_string())).context("connecting the xArm driver to the loopback controller")?;
            let gripper = arm.gripper().context("the xArm gripper")?;
            (Box::new(arm), Box::new(gripper), Some(server), "xarm")
        }
    };
    let station = RobotStation {
        arm: SharedArm::new(arm, stop),
        gripper,
        perception: Box::new(match &settings.detector {
            SimDetector::SimulatorLabels => SimPerception::new(cell.clone(), config),
            SimDetector::Models { camera, view } => SimPerception::with_models(cell.clone(), camera, view, config)?,
        }),
        hand: Some(Box::new(SimHand::new(settings.seed))),
        geometry,
        clock: Box::new(move || clock.now()),
        arm_kind,
    };
    Ok((station, SimStation { cell, clock: realtime, controller }))
}


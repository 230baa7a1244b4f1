//! `handover serve`: the product people run. With no arguments it listens on
//! loopback (HTTP 127.0.0.1:8080, gRPC 127.0.0.1:50051), drives the simulated
//! cell, and keeps its SQLite file under `./data/`. Every setting can come
//! from a flag, an environment variable (`HANDOVER_*`) or a TOML file
//! (`--config`), in that order of precedence.
//!
//! `handover users add` creates accounts, the first admin among them (there is
//! no default password).

use std::io::Read;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use serde::Deserialize;

use crate::app::App;
use crate::domain::Role;
use crate::http::WebApps;
use crate::robot::hardware_station::HardwareSettings;
use crate::robot::sim_station::{self, DEFAULT_PLATFORM_XY, SimDetector, SimSettings};
use crate::robot::{RobotView, StopFlag};
use crate::store::Store;
use crate::store::preferences::PlatformLocation;
use crate::tasks::control::TaskControl;
use crate::tasks::events::EventHub;
use crate::tasks::worker::{StatusCell, Worker, WorkerContext};

/// Options of `handover serve`; each also reads `HANDOVER_<NAME>` and the TOML file.
#[derive(Debug, Clone, Default, Args)]
pub struct ServeArgs {
    /// A TOML file with any of the settings below (keys as the long flags, with underscores).
    #[arg(long, env = "HANDOVER_CONFIG")]
    pub config: Option<PathBuf>,
    /// HTTP listen address [default: 127.0.0.1:8080].
    #[arg(long, env = "HANDOVER_HTTP_ADDR")]
    pub http_addr: Option<SocketAddr>,
    /// gRPC listen address [default: 127.0.0.1:50051].
    #[arg(long, env = "HANDOVER_GRPC_ADDR")]
    pub grpc_addr: Option<SocketAddr>,
    /// Folder of the SQLite file `handover.sqlite` [default: ./data].
    #[arg(long, env = "HANDOVER_DATA_DIR")]
    pub data_dir: Option<PathBuf>,
    /// The arm: `sim` (the simulated cell), `xarm-loopback` (the simulated cell reached through the
    /// xArm network driver and a protocol simulator on loopback), or `xarm` (a real xArm at
    /// `--xarm-addr`, with `--camera`) [default: sim].
    #[arg(long, env = "HANDOVER_ARM")]
    pub arm: Option<String>,
    /// Seed of the simulated scene [default: 7].
    #[arg(long, env = "HANDOVER_SIM_SEED")]
    pub sim_seed: Option<u64>,
    /// Simulated seconds per wall-clock second [default: 1].
    #[arg(long, env = "HANDOVER_SIM_SPEED")]
    pub sim_speed: Option<f64>,
    /// Items on the simulated table, comma-separated class names.
    #[arg(long, env = "HANDOVER_SIM_ITEMS", value_delimiter = ',')]
    pub sim_items: Option<Vec<String>>,
    /// The simulated cell's 2D detectors: `labels` (the simulator's own) or `models` (the
    /// trained ONNX models, as on a real camera) [default: labels].
    #[arg(long, env = "HANDOVER_SIM_DETECTOR")]
    pub sim_detector: Option<String>,
    /// Folder holding `webapp/dist` and `mobile_client/dist` [default: the project folder].
    #[arg(long, env = "HANDOVER_WEB_DIR")]
    pub web_dir: Option<PathBuf>,
    /// With `--arm xarm`: the controller's address, host:502.
    #[arg(long, env = "HANDOVER_XARM_ADDR")]
    pub xarm_addr: Option<String>,
    /// With `--arm xarm`: the camera, `folder:DIR` (numbered frame folders) or `tum:DIR` (TUM RGB-D).
    #[arg(long, env = "HANDOVER_CAMERA")]
    pub camera: Option<String>,
    /// With `--arm xarm`: the camera's pose in the robot base frame (`base_from_camera.json` format).
    #[arg(long, env = "HANDOVER_CAMERA_POSE")]
    pub camera_pose: Option<PathBuf>,
    /// With `--arm xarm`: the table top's height in the base frame, m [default: 0].
    #[arg(long, env = "HANDOVER_TABLE_HEIGHT")]
    pub table_height: Option<f64>,
    /// The ggml Whisper model for spoken requests; without it voice is off
    /// [default: .models/whisper/ggml-tiny.en.bin, made by scripts/setup_voice.sh].
    #[arg(long, env = "HANDOVER_WHISPER_MODEL")]
    pub whisper_model: Option<PathBuf>,
}

/// The same settings as read from TOML.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileSettings {
    http_addr: Option<SocketAddr>,
    grpc_addr: Option<SocketAddr>,
    data_dir: Option<PathBuf>,
    arm: Option<String>,
    sim_seed: Option<u64>,
    sim_speed: Option<f64>,
    sim_items: Option<Vec<String>>,
    sim_detector: Option<String>,
    web_dir: Option<PathBuf>,
    xarm_addr: Option<String>,
    camera: Option<String>,
    camera_pose: Option<PathBuf>,
    table_height: Option<f64>,
    whisper_model: Option<PathBuf>,
}

/// Settings after flags, environment and file are merged.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// HTTP address.
    pub http_addr: SocketAddr,
    /// gRPC address.
    pub grpc_addr: SocketAddr,
    /// Data folder.
    pub data_dir: PathBuf,
    /// `sim`.
    pub arm: String,
    /// The simulated cell.
    pub sim: SimSettings,
    /// Where the web apps are.
    pub web_dir: Option<PathBuf>,
    /// The real arm and camera, with `--arm xarm`.
    pub hardware: Option<HardwareSettings>,
    /// The speech model.
    pub whisper_model: PathBuf,
}

impl ServeArgs {
    /// Merges flags and environment (already in `self`) over the TOML file over the defaults.
    pub fn settings(&self) -> anyhow::Result<Settings> {
        let file: FileSettings = match &self.config {
            Some(path) => {
                let text = std::fs::read_to_string(path).with_context(|| format!("reading the configuration {}", path.display()))?;
                toml::from_str(&text).with_context(|| format!("{}: not a valid configuration", path.display()))?
            }
            None => FileSettings::default(),
        };
        let defaults = SimSettings::default();
        let loopback = |port| SocketAddr::from(([127, 0, 0, 1], port));
        let settings = Settings {
            http_addr: self.http_addr.or(file.http_addr).unwrap_or(loopback(8080)),
            grpc_addr: self.grpc_addr.or(file.grpc_addr).unwrap_or(loopback(50051)),
            data_dir: self.data_dir.clone().or(file.data_dir).unwrap_or_else(|| PathBuf::from("data")),
            arm: self.arm.clone().or(file.arm).unwrap_or_else(|| "sim".into()),
            sim: SimSettings {
                seed: self.sim_seed.or(file.sim_seed).unwrap_or(defaults.seed),
                speed: self.sim_speed.or(file.sim_speed).unwrap_or(defaults.speed),
                items: self.sim_items.clone().or(file.sim_items).unwrap_or(defaults.items),
                detector: match self.sim_detector.clone().or(file.sim_detector).as_deref() {
                    None | Some("labels") => SimDetector::SimulatorLabels,
                    Some("models") => {
                        let (camera, view) = crate::robot::perception::model_paths();
                        SimDetector::Models { camera, view }
                    }
                    Some(other) => bail!("unknown simulated detector {other:?}: expected labels or models"),
                },
            },
            web_dir: self.web_dir.clone().or(file.web_dir).or_else(default_web_dir),
            hardware: None,
            whisper_model: self.whisper_model.clone().or(file.whisper_model).unwrap_or_else(crate::voice::default_model_path),
        };
        let mut settings = settings;
        match settings.arm.as_str() {
            "sim" | "xarm-loopback" => {}
            "xarm" => {
                let (camera_model, view_model) = crate::robot::perception::model_paths();
                settings.hardware = Some(HardwareSettings {
                    xarm_addr: self.xarm_addr.clone().or(file.xarm_addr).context("--arm xarm needs --xarm-addr host:502")?,
                    camera: self.camera.clone().or(file.camera).context("--arm xarm needs --camera folder:DIR or tum:DIR")?,
                    camera_pose: self.camera_pose.clone().or(file.camera_pose).context("--arm xarm needs --camera-pose FILE (base_from_camera.json)")?,
                    table_z: self.table_height.or(file.table_height).unwrap_or(0.0),
                    platform_z: self.table_height.or(file.table_height).unwrap_or(0.0) + 0.05,
                    camera_model,
                    view_model,
                });
            }
            other => bail!("unknown arm {other:?}: expected sim, xarm-loopback or xarm"),
        }
        Ok(settings)
    }
}

/// The project folder when the binary runs from a checkout (for the web apps' `dist` folders).
fn default_web_dir() -> Option<PathBuf> {
    let here = std::env::current_dir().ok()?;
    if here.join("webapp").is_dir() {
        return Some(here);
    }
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).parent()?.to_path_buf();
    workspace.join("webapp").is_dir().then_some(workspace)
}

/// The SQLite file in a data folder.
pub fn database_path(data_dir: &Path) -> PathBuf {
    data_dir.join("handover.sqlite")
}

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread().enable_all().build().context("starting the async runtime")
}

/// Runs `handover serve` until Ctrl-C or SIGTERM.
pub fn serve(args: &ServeArgs) -> anyhow::Result<()> {
    let settings = args.settings()?;
    let runtime = runtime()?;
    runtime.block_on(run_server(settings, wait_for_shutdown()))
}

async fn wait_for_shutdown() {
    #[cfg(unix)]
    {
        let mut term = match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(s) => s,
            Err(_) => {
                let _ = tokio::signal::ctrl_c().await;
                return;
            }
        };
        tokio::select! {
            _ = tokio::signal::ctrl_c() => {}
            _ = term.recv() => {}
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}

/// Starts everything and serves until `shutdown` completes.
pub async fn run_server(settings: Settings, shutdown: impl std::future::Future<Output = ()> + Send + 'static) -> anyhow::Result<()> {
    std::fs::create_dir_all(&settings.data_dir).with_context(|| format!("creating the data folder {}", settings.data_dir.display()))?;
    let db_path = database_path(&settings.data_dir);
    let store = Store::open(&db_path).await.with_context(|| format!("opening the database {}", db_path.display()))?;

    let stop = Arc::new(StopFlag::default());
    let platform_xy = DEFAULT_PLATFORM_XY;
    let link = if settings.arm == "xarm-loopback" { sim_station::ArmLink::XArmLoopback } else { sim_station::ArmLink::Direct };
    let sim_settings = settings.sim.clone();
    let hardware = settings.hardware.clone();
    let stop_flag = stop.clone();
    let (station, sim) = tokio::task::spawn_blocking(move || match hardware {
        Some(hardware) => crate::robot::hardware_station::build(&hardware, stop_flag).map(|station| (station, None)),
        None => sim_station::build(&sim_settings, platform_xy, stop_flag, link).map(|(station, sim)| (station, Some(sim))),
    })
    .await
    .context("building the robot station")??;
    let arm = station.arm.clone();
    let status = StatusCell::new(station.arm_kind);
    let hub = Arc::new(EventHub::new());
    let control = Arc::new(TaskControl::default());
    let view = Arc::new(Mutex::new(RobotView::default()));
    let app = Arc::new(App {
        store: store.clone(),
        hub: hub.clone(),
        control: control.clone(),
        status: status.clone(),
        view: view.clone(),
        arm,
        default_platform: PlatformLocation { x_m: platform_xy[0], y_m: platform_xy[1] },
        default_items: sim_station::DEFAULT_ITEMS.iter().map(|s| s.to_string()).collect(),
        started: Instant::now(),
        voice: load_voice(&settings.whisper_model),
    });
    let interrupted = app.recover().await.context("recovering tasks after a restart")?;
    for id in &interrupted {
        eprintln!("handover: task {id} was underway when the service stopped; it is marked interrupted and the robot is stopped until a caregiver resumes it");
    }

    let context = WorkerContext {
        store,
        hub,
        control: control.clone(),
        status,
        view,
        runtime: tokio::runtime::Handle::current(),
    };
    let worker = std::thread::Builder::new().name("task-worker".into()).spawn(move || Worker::new(station, context).run()).context("starting the task worker")?;

    let http_listener = tokio::net::TcpListener::bind(settings.http_addr).await.with_context(|| format!("listening on {}", settings.http_addr))?;
    let grpc_listener = tokio::net::TcpListener::bind(settings.grpc_addr).await.with_context(|| format!("listening on {}", settings.grpc_addr))?;
    let http_local = http_listener.local_addr()?;
    let grpc_local = grpc_listener.local_addr()?;
    let web = WebApps {
        webapp: settings.web_dir.as_ref().map(|d| d.join("webapp/dist")).filter(|d| d.is_dir()),
        phone: settings.web_dir.as_ref().map(|d| d.join("mobile_client/dist")).filter(|d| d.is_dir()),
    };
    let router = crate::http::router(app.clone(), &web);
    println!(
        "handover: listening http={http_local} grpc={grpc_local}; database {}; arm {}{}; web apps: {}",
        db_path.display(),
        settings.arm,
        match (&settings.hardware, &settings.sim.detector) {
            (None, SimDetector::Models { .. }) => " (detecting with the trained models)",
            _ => "",
        },
        match (&web.webapp, &web.phone) {
            (Some(_), Some(_)) => format!("http://{http_local}/app/ and http://{http_local}/phone/"),
            _ => "not built (run scripts/build_web.sh)".into(),
        }
    );
    let (done_tx, done_rx) = tokio::sync::watch::channel(false);
    let mut http_done = done_rx.clone();
    let http = tokio::spawn(async move {
        axum::serve(http_listener, router)
            .with_graceful_shutdown(async move {
                let _ = http_done.wait_for(|d| *d).await;
            })
            .await
    });
    let mut grpc_done = done_rx.clone();
    let grpc_app = app.clone();
    let grpc = tokio::spawn(async move {
        crate::grpc::serve(grpc_app, grpc_listener, async move {
            let _ = grpc_done.wait_for(|d| *d).await;
        })
        .await
    });
    shutdown.await;
    eprintln!("handover: shutting down; the arm is stopped");
    let _ = app.arm.halt();
    control.shut_down();
    let _ = done_tx.send(true);
    let _ = http.await;
    if let Ok(Err(error)) = grpc.await {
        eprintln!("handover: the gRPC server failed: {error:#}");
    }
    let _ = tokio::task::spawn_blocking(move || worker.join()).await;
    drop(sim);
    Ok(())
}

/// `handover users ...`.
#[derive(Debug, Subcommand)]
pub enum UsersCommand {
    /// Add a user; the password is read from standard input (one line) or `HANDOVER_NEW_PASSWORD`.
    Add(AddUserArgs),
    /// List the users.
    List {
        /// Folder of the SQLite file [default: ./data].
        #[arg(long, env = "HANDOVER_DATA_DIR", default_value = "data")]
        data_dir: PathBuf,
    },
}

/// Options of `handover users add`.
#[derive(Debug, Args)]
pub struct AddUserArgs {
    /// Login name.
    #[arg(long)]
    pub username: String,
    /// patient, caregiver, coordinator or admin.
    #[arg(long, value_parser = |s: &str| s.parse::<Role>())]
    pub role: Role,
    /// The name others see.
    #[arg(long, default_value = "")]
    pub display_name: String,
    /// Folder of the SQLite file [default: ./data].
    #[arg(long, env = "HANDOVER_DATA_DIR", default_value = "data")]
    pub data_dir: PathBuf,
}

/// Runs `handover users ...`.
pub fn users(command: &UsersCommand) -> anyhow::Result<()> {
    let runtime = runtime()?;
    runtime.block_on(async {
        match command {
            UsersCommand::Add(args) => {
                let password = match std::env::var("HANDOVER_NEW_PASSWORD") {
                    Ok(p) => p,
                    Err(_) => {
                        let mut line = String::new();
                        std::io::stdin().read_to_string(&mut line).context("reading the password from standard input")?;
                        line.lines().next().unwrap_or_default().to_string()
                    }
                };
                std::fs::create_dir_all(&args.data_dir).with_context(|| format!("creating {}", args.data_dir.display()))?;
                let store = Store::open(&database_path(&args.data_dir)).await?;
                let app = offline_app(store);
                let user = app.add_user(&args.username, &password, args.role, &args.display_name).await.map_err(|e| anyhow::anyhow!("{e}"))?;
                println!("added user {} ({}, id {})", user.username, user.role.as_str(), user.id);
                Ok(())
            }
            UsersCommand::List { data_dir } => {
                let store = Store::open(&database_path(data_dir)).await?;
                for user in store.users(None).await? {
                    println!("{:>4}  {:<24} {:<12} {}", user.id, user.username, user.role.as_str(), user.display_name);
                }
                Ok(())
            }
        }
    })
}

/// An [`App`] over a database with no robot attached (for the command line's user management).
fn offline_app(store: Store) -> App {
    struct NoArm;
    impl robot_io::arm::Arm for NoArm {
        fn move_to(&mut self, _: &nalgebra::Isometry3<f64>, _: &robot_io::arm::MotionLimits) -> Result<(), robot_io::arm::ArmError> {
            Err(robot_io::arm::ArmError::Disconnected("no arm in the command line".into()))
        }
        fn move_joints(&mut self, _: &robot_io::arm::JointPositions, _: f64) -> Result<(), robot_io::arm::ArmError> {
            Err(robot_io::arm::ArmError::Disconnected("no arm in the command line".into()))
        }
        fn tool_pose(&mut self) -> Result<nalgebra::Isometry3<f64>, robot_io::arm::ArmError> {
            Err(robot_io::arm::ArmError::Disconnected("no arm in the command line".into()))
        }
        fn joint_positions(&mut self) -> Result<robot_io::arm::JointPositions, robot_io::arm::ArmError> {
            Err(robot_io::arm::ArmError::Disconnected("no arm in the command line".into()))
        }
        fn is_moving(&mut self) -> Result<bool, robot_io::arm::ArmError> {
            Ok(false)
        }
        fn stop(&mut self) -> Result<(), robot_io::arm::ArmError> {
            Ok(())
        }
    }
    App {
        store,
        hub: Arc::new(EventHub::new()),
        control: Arc::new(TaskControl::default()),
        status: StatusCell::new("none"),
        view: Arc::new(Mutex::new(RobotView::default())),
        arm: crate::robot::SharedArm::new(Box::new(NoArm), Arc::new(StopFlag::default())),
        default_platform: PlatformLocation { x_m: DEFAULT_PLATFORM_XY[0], y_m: DEFAULT_PLATFORM_XY[1] },
        default_items: Vec::new(),
        started: Instant::now(),
        voice: None,
    }
}

/// Loads the speech model (`--whisper-model`, else `.models/whisper/ggml-tiny.en.bin` here or in
/// the project folder). A missing model is reported and voice stays off; the server runs on.
fn load_voice(path: &Path) -> Option<Arc<crate::voice::Transcriber>> {
    match crate::voice::Transcriber::load_with(path, crate::voice::request_options()) {
        Ok(t) => {
            eprintln!("handover: voice requests on, model {}", path.display());
            Some(Arc::new(t))
        }
        Err(error) => {
            eprintln!("handover: voice requests off: {error}");
            None
        }
    }
}

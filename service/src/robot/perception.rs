//! Frames to 3D boxes: RCV (thesis ch. 5) over a pair of 2D detectors.
//!
//! The simulated cell renders its scene and, by default, uses the simulator's
//! own 2D labels as the detector, so that the rest of a task runs without
//! detection errors; it can run the trained models instead (`serve
//! --sim-detector models`; `handover eval detect` measures RCV with both). A real
//! camera uses the ONNX detectors of `models/` (#4). Models are loaded once.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use nalgebra::{Isometry3, Point3};
use handover_core::RgbdFrame;
use handover_core::detector2d::Detector2d;
use handover_core::onnx_detector::{CameraAndViewDetectors, OnnxDetectorConfig};
use handover_core::gripper_geometry::XARM_GRIPPER;
use handover_core::rcv::ground_truth_detector::GroundTruthDetector;
use handover_core::grasp::TablePlane;
use handover_core::rcv::own_gripper::{is_own_gripper, own_gripper_envelope};
use handover_core::rcv::recursion::{Detection3d, Rcv, RcvConfig};
use robot_io::camera::RgbdCamera;
use robot_io::sim::cell::SimCell;
use robot_io::sim::scene_folder::object_classes;

/// One perception result.
pub struct Perceived {
    /// The frame it came from.
    pub frame: RgbdFrame,
    /// RCV's boxes, camera frame.
    pub detections: Vec<Detection3d>,
    /// Time RCV took, ms.
    pub rcv_ms: f64,
}

impl Perceived {
    /// Drops the detections that are the robot's own gripper, with the tool
    /// at `camera_from_tool` ([`handover_core::rcv::own_gripper`]); returns how many.
    pub fn drop_own_gripper(&mut self, camera_from_tool: &Isometry3<f64>) -> usize {
        let before = self.detections.len();
        let frame = &self.frame;
        self.detections.retain(|d| !is_own_gripper(&detection_points(frame, d), camera_from_tool, &XARM_GRIPPER));
        before - self.detections.len()
    }
}

/// The camera-frame points of a detection's segmented pixels in `frame` (those with a valid depth).
pub fn detection_points(frame: &RgbdFrame, detection: &Detection3d) -> Vec<Point3<f64>> {
    detection.pixels.iter().filter_map(|&(u, v)| pixel_point(frame, u, v)).collect()
}

/// The camera-frame point of pixel (u, v) of `frame`, where it has a valid depth.
fn pixel_point(frame: &RgbdFrame, u: u32, v: u32) -> Option<Point3<f64>> {
    let z = frame.depth_m.get(u, v);
    (z > 0.0 && z.is_finite()).then(|| frame.intrinsics.unproject(u, v, f64::from(z)))
}

/// Every this many pixels along a row and a column is read for the seen surface.
pub const SEEN_SURFACE_PIXEL_STRIDE: u32 = 2;
/// Readings up to this high over the table top are the table's, metres
/// **(decision)**: about four standard deviations of the depth noise at the
/// simulated camera's distance, and under the flattest object (a phone, 8 mm).
pub const SEEN_SURFACE_MIN_HEIGHT_M: f64 = 0.006;

/// The points the camera saw over the `table` in `frame` (camera frame), for
/// the planner's collision check ([`handover_core::grasp::SceneContext::seen_surface`]):
/// every [`SEEN_SURFACE_PIXEL_STRIDE`]th pixel with a reading more than
/// [`SEEN_SURFACE_MIN_HEIGHT_M`] over the table, less the robot's own gripper
/// where the tool is at `camera_from_tool`.
pub fn seen_surface(frame: &RgbdFrame, table: &TablePlane, camera_from_tool: Option<&Isometry3<f64>>) -> Vec<Point3<f64>> {
    let gripper = camera_from_tool.map(|pose| own_gripper_envelope(pose, &XARM_GRIPPER));
    let (width, height) = (frame.depth_m.width(), frame.depth_m.height());
    (0..height)
        .step_by(SEEN_SURFACE_PIXEL_STRIDE as usize)
        .flat_map(|v| (0..width).step_by(SEEN_SURFACE_PIXEL_STRIDE as usize).map(move |u| (u, v)))
        .filter_map(|(u, v)| pixel_point(frame, u, v))
        .filter(|p| table.height(p) > SEEN_SURFACE_MIN_HEIGHT_M)
        .filter(|p| !gripper.as_ref().is_some_and(|g| g.contains(p)))
        .collect()
}

/// A source of 3D detections.
pub trait Perception: Send {
    /// Takes a frame now and runs RCV on it for every object; a `requested`
    /// class is looked for down to RCV's `min_requested_score`, and below it
    /// for its best detection nothing else explains ([`Rcv::detect_for_request`]).
    fn perceive(&mut self, requested: Option<&str>) -> anyhow::Result<Perceived>;
}

/// The simulated cell's camera, with the simulator's labels or the trained models as 2D detectors.
pub struct SimPerception {
    cell: SimCell,
    models: Option<CameraAndViewDetectors>,
    config: RcvConfig,
}

impl SimPerception {
    /// Perception of `cell` with RCV's `config`, detecting with the simulator's labels.
    pub fn new(cell: SimCell, config: RcvConfig) -> SimPerception {
        SimPerception::with_detectors(cell, None, config)
    }

    /// Perception of `cell` detecting with the trained models.
    pub fn with_models(cell: SimCell, camera_model: &Path, view_model: &Path, config: RcvConfig) -> anyhow::Result<SimPerception> {
        Ok(SimPerception::with_detectors(cell, Some(load_models(camera_model, view_model)?), config))
    }

    /// Perception of `cell` detecting with `models` when given (loaded by [`load_models`]),
    /// else with the simulator's labels.
    pub fn with_detectors(cell: SimCell, models: Option<CameraAndViewDetectors>, config: RcvConfig) -> SimPerception {
        SimPerception { cell, models, config }
    }
}

impl Perception for SimPerception {
    fn perceive(&mut self, requested: Option<&str>) -> anyhow::Result<Perceived> {
        let rendered = self.cell.render_now();
        if let Some(models) = &self.models {
            return run_rcv(rendered.frame, models, models, &self.config, requested);
        }
        let mask = &rendered.instances;
        let detector = GroundTruthDetector::new(mask.width, mask.height, mask.ids.clone(), object_classes(&rendered.truth))?;
        run_rcv(rendered.frame, &detector, &detector, &self.config, requested)
    }
}

/// The trained models' files: `HANDOVER_CAMERA_MODEL` and `HANDOVER_VIEW_MODEL`,
/// else the shipped 8-bit models `models/camera.int8.onnx` and
/// `models/pseudo_view.int8.onnx` (quantized from `camera.onnx` and
/// `pseudo_view.onnx`, which stay beside them; see `models/README.md`). A relative path is taken
/// from the current directory, else from the workspace root (a run from a checkout).
pub fn model_paths() -> (PathBuf, PathBuf) {
    let model = |var: &str, default: &str| -> PathBuf {
        let path = std::env::var_os(var).map_or_else(|| PathBuf::from(default), PathBuf::from);
        let in_workspace = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(&path);
        if path.is_relative() && !path.exists() && in_workspace.exists() { in_workspace } else { path }
    };
    (model("HANDOVER_CAMERA_MODEL", "models/camera.int8.onnx"), model("HANDOVER_VIEW_MODEL", "models/pseudo_view.int8.onnx"))
}

/// The camera-image and pseudo-view models, as RCV runs them. RCV filters camera
/// detections by its own `min_score` and picks one pseudo-view detection of the
/// frustum's class per view, so the models' low threshold only adds candidates.
/// Each model runs on [`detector_threads`] threads (see [`load_models_with_threads`]).
pub fn load_models(camera_model: &Path, view_model: &Path) -> anyhow::Result<CameraAndViewDetectors> {
    load_models_with_threads(camera_model, view_model, detector_threads()?)
}

/// Threads for RCV: the ONNX models' (see [`load_models_with_threads`]) and
/// RCV's threads for its geometry (`RcvConfig::threads`). `HANDOVER_DETECTOR_THREADS`,
/// else the machine's cores up to [`DEFAULT_MAX_DETECTOR_THREADS`]. RCV runs
/// once per task, before the arm moves, so it may use every core; `handover
/// bench detect --threads` shows what each count buys.
pub fn detector_threads() -> anyhow::Result<usize> {
    let cores = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
    parse_detector_threads(std::env::var("HANDOVER_DETECTOR_THREADS").ok().as_deref(), cores)
}

/// The most threads RCV takes by default: a full scene's batch of about 16
/// small views gains little from more.
pub const DEFAULT_MAX_DETECTOR_THREADS: usize = 4;

fn parse_detector_threads(value: Option<&str>, cores: usize) -> anyhow::Result<usize> {
    match value {
        None => Ok(cores.clamp(1, DEFAULT_MAX_DETECTOR_THREADS)),
        Some(text) => match text.trim().parse::<usize>() {
            Ok(n) if (1..=64).contains(&n) => Ok(n),
            _ => anyhow::bail!("HANDOVER_DETECTOR_THREADS must be a whole number of threads from 1 to 64, not {text:?}"),
        },
    }
}

/// [`load_models`] with an explicit number of threads per model.
///
/// - The **camera model** gets one session with `threads` intra-op threads: it
///   sees one frame per call. Two threads took 0.83 times as long as one for
///   the 8-bit model on a 2-core machine (`handover bench detect`, one target).
/// - The **pseudo-view model** gets `threads` sessions of one thread each: a
///   batch of views is split between them (`OnnxDetectorConfig::sessions`),
///   which keeps the cores busier than ONNX Runtime's own threads on such small
///   images (two threads on one 160x160 view: 0.9 times as long as one, two
///   sessions on two views side by side: 0.55 times as long as one after the other).
pub fn load_models_with_threads(camera_model: &Path, view_model: &Path, threads: usize) -> anyhow::Result<CameraAndViewDetectors> {
    let view = OnnxDetectorConfig { score_threshold: 0.1, intra_threads: 1, sessions: threads, ..OnnxDetectorConfig::default() };
    let camera = OnnxDetectorConfig { intra_threads: threads, sessions: 1, ..view.clone() };
    CameraAndViewDetectors::load_each(camera_model, &camera, view_model, &view)
        .with_context(|| format!("loading the detectors {} and {}", camera_model.display(), view_model.display()))
}

/// A camera with the two ONNX detectors.
pub struct CameraPerception {
    camera: Box<dyn RgbdCamera>,
    detectors: CameraAndViewDetectors,
    config: RcvConfig,
}

impl CameraPerception {
    /// Loads the camera-image and pseudo-view models.
    pub fn new(camera: Box<dyn RgbdCamera>, camera_model: &Path, view_model: &Path, config: RcvConfig) -> anyhow::Result<CameraPerception> {
        Ok(CameraPerception { camera, detectors: load_models(camera_model, view_model)?, config })
    }
}

impl Perception for CameraPerception {
    fn perceive(&mut self, requested: Option<&str>) -> anyhow::Result<Perceived> {
        let frame = self.camera.next_frame().context("the camera gave no frame")?;
        run_rcv(frame, &self.detectors, &self.detectors, &self.config, requested)
    }
}

fn run_rcv(
    frame: RgbdFrame,
    image_detector: &dyn Detector2d,
    view_detector: &dyn Detector2d,
    config: &RcvConfig,
    requested: Option<&str>,
) -> anyhow::Result<Perceived> {
    let rcv = Rcv { image_detector, view_detector, config: config.clone() };
    let start = Instant::now();
    let detections = rcv.detect_for_request(&frame, requested)?.detections;
    Ok(Perceived { frame, detections, rcv_ms: start.elapsed().as_secs_f64() * 1000.0 })
}

#[cfg(test)]
mod tests {
    use super::*;
    use robot_io::arm::Arm;
    use robot_io::sim::catalog::ObjectClass;
    use robot_io::sim::scene_generator::{SceneRequest, generate};

    #[test]
    fn detector_threads_default_to_the_cores_up_to_four_and_reject_nonsense() {
        assert_eq!(parse_detector_threads(None, 2).expect("default"), 2);
        assert_eq!(parse_detector_threads(None, 1).expect("default"), 1);
        assert_eq!(parse_detector_threads(None, 16).expect("default"), DEFAULT_MAX_DETECTOR_THREADS);
        assert_eq!(parse_detector_threads(Some(" 2 "), 16).expect("two"), 2);
        assert_eq!(parse_detector_threads(Some("8"), 2).expect("more than the cores, if asked"), 8);
        for bad in ["0", "-1", "two", "65", ""] {
            let e = parse_detector_threads(Some(bad), 2).expect_err(bad).to_string();
            assert!(e.contains("HANDOVER_DETECTOR_THREADS") && e.contains("1 to 64"), "{e}");
        }
    }

    #[test]
    fn the_simulated_cell_can_detect_with_the_trained_models() {
        let request = SceneRequest { classes: vec![ObjectClass::LargeCylinder], ..SceneRequest::new(4, 1) };
        let cell = SimCell::new(generate(&request).expect("scene").scene, 4);
        let (camera, view) = model_paths();
        let mut perception = SimPerception::with_models(cell, &camera, &view, RcvConfig::default()).expect("models/ load (run scripts/setup.sh for ONNX Runtime)");
        let perceived = perception.perceive(None).expect("perceives");
        assert!(perceived.detections.iter().any(|d| d.class == "large_cylinder"), "{:?}", perceived.detections);

        // The gripper hangs in the top of the image at the home pose; whatever the
        // models call it, after the self-filter nothing is reported where it is.
        let cell = SimCell::new(generate(&request).expect("scene").scene, 4);
        let camera_from_tool = cell.scene_now().camera.base_from_camera.inverse() * cell.arm().tool_pose().expect("pose");
        let mut perceived = SimPerception::with_models(cell, &camera, &view, RcvConfig::default()).expect("models").perceive(None).expect("perceives");
        let on_gripper = |p: &Perceived| {
            p.detections.iter().filter(|d| is_own_gripper(&detection_points(&p.frame, d), &camera_from_tool, &XARM_GRIPPER)).count()
        };
        let before = (perceived.detections.len(), on_gripper(&perceived));
        assert!(before.1 > 0, "the models report the gripper as an object: {:?}", perceived.detections);
        assert_eq!(perceived.drop_own_gripper(&camera_from_tool), before.1);
        assert_eq!((perceived.detections.len(), on_gripper(&perceived)), (before.0 - before.1, 0));
        assert!(perceived.detections.iter().any(|d| d.class == "large_cylinder"), "the object stays: {:?}", perceived.detections);

        let missing = SimPerception::with_models(SimCell::new(generate(&request).expect("scene").scene, 4), Path::new("nowhere.onnx"), &view, RcvConfig::default());
        let message = format!("{:#}", missing.err().expect("a missing model is an error"));
        assert!(message.contains("nowhere.onnx"), "{message}");
    }

    #[test]
    fn the_seen_surface_is_every_object_but_not_the_table_or_the_gripper() {
        let generated = generate(&SceneRequest::new(8137, 7)).expect("scene");
        let scene = generated.scene.clone();
        let cell = SimCell::new(generated.scene, 8137);
        let base_from_camera = scene.camera.base_from_camera;
        let camera_from_tool = base_from_camera.inverse() * cell.arm().tool_pose().expect("pose");
        let frame = cell.camera().next_frame().expect("frame");
        let table = crate::cli::grasp::scene_context(&base_from_camera, scene.table.height).table.expect("table");
        let with_gripper = seen_surface(&frame, &table, None);
        let seen = seen_surface(&frame, &table, Some(&camera_from_tool));
        assert!(seen.iter().all(|p| table.height(p) > SEEN_SURFACE_MIN_HEIGHT_M));
        let envelope = own_gripper_envelope(&camera_from_tool, &XARM_GRIPPER);
        assert!(with_gripper.iter().any(|p| envelope.contains(p)), "the gripper hangs in view at home");
        assert!(seen.iter().all(|p| !envelope.contains(p)));
        // Every object shows points inside its true box (grown by 5 mm for the depth noise).
        for object in &scene.objects {
            let b = object.box_in_base();
            let grown = handover_core::OrientedBox3 { size: b.size.add_scalar(0.01), ..b };
            let on = seen.iter().filter(|p| grown.contains(&(base_from_camera * **p))).count();
            assert!(on >= 20, "{:?} shows {on} points", object.class);
        }
    }

    #[test]
    fn a_half_hidden_object_is_found_when_it_is_asked_for() {
        use robot_io::sim::scene_generator::TARGET_ID;
        // A banana half behind a large box (a scene of the occlusion trials):
        // the camera model scores it under RCV's `min_score`.
        let generated = generate(&SceneRequest { target_occlusion: Some(0.5), ..SceneRequest::new(4069, 2) }).expect("scene");
        let truth = generated.scene.object(TARGET_ID).expect("the banana").clone();
        assert_eq!(truth.class, ObjectClass::Banana);
        let camera_from_base = generated.scene.camera.base_from_camera.inverse();
        let centre = camera_from_base * truth.box_in_base().center;
        let (camera, view) = model_paths();
        let cell = SimCell::new(generated.scene, 4069);
        let mut perception = SimPerception::with_models(cell, &camera, &view, RcvConfig::default()).expect("models");
        let unasked = perception.perceive(None).expect("perceives");
        assert!(unasked.detections.iter().all(|d| d.class != "banana"), "{:?}", unasked.detections);
        let asked = perception.perceive(Some("banana")).expect("perceives");
        let banana = asked.detections.iter().find(|d| d.class == "banana").expect("found when asked for");
        assert!(banana.score < RcvConfig::default().min_score && banana.score >= RcvConfig::default().min_requested_score);
        let off = (banana.box_in_camera.center - centre).norm();
        assert!(off < 0.03, "the banana's box is {off} m off it");
        // The scene's other object is still there for the collision checks.
        assert!(asked.detections.iter().any(|d| d.class == "large_box"), "{:?}", asked.detections);
    }

    #[test]
    fn the_shipped_8_bit_models_find_what_their_float_originals_find() {
        // The defaults are quantized copies (scripts/quantize_detectors.py); on
        // simulated frames from seeds that neither saw (calibration used
        // 20000-20059), the 8-bit camera model's detections must match the
        // float one's confident detections in class and place (the
        // pseudo-view model's accuracy is measured by `dataset eval2d` and
        // `eval detect`, see models/README.md).
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models");
        let float = load_models_with_threads(&root.join("camera.onnx"), &root.join("pseudo_view.onnx"), 1).expect("float models load");
        let (camera, view) = model_paths();
        assert!(camera.ends_with("camera.int8.onnx") && view.ends_with("pseudo_view.int8.onnx"), "{camera:?} {view:?}");
        let int8 = load_models_with_threads(&camera, &view, 1).expect("8-bit models load");
        assert_eq!(float.camera.classes(), int8.camera.classes());
        let (mut confident, mut matched) = (0, 0);
        for seed in 0..4 {
            let request = SceneRequest::new(90_000 + seed, 6);
            let cell = SimCell::new(generate(&request).expect("scene").scene, 4);
            let frame = cell.render_now().frame;
            let image = handover_core::detector2d::DetectorImage::plain(&frame.color);
            let from_float = float.camera.detect(&image).expect("runs");
            let from_int8 = int8.camera.detect(&image).expect("runs");
            for d in from_float.iter().filter(|d| d.score > 0.5) {
                confident += 1;
                if from_int8.iter().any(|q| q.class == d.class && q.bbox.iou(&d.bbox) > 0.8) {
                    matched += 1;
                }
            }
        }
        assert!(confident >= 12, "the float model is confident about only {confident} objects");
        assert!(matched as f64 >= 0.9 * confident as f64, "the 8-bit model matches {matched} of {confident} confident detections");
    }
}

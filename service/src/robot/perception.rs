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
use handover_core::RgbdFrame;
use handover_core::detector2d::Detector2d;
use handover_core::onnx_detector::{CameraAndViewDetectors, OnnxDetectorConfig};
use handover_core::rcv::ground_truth_detector::GroundTruthDetector;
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

/// A source of 3D detections.
pub trait Perception: Send {
    /// Takes a frame now and runs RCV on it.
    fn perceive(&mut self) -> anyhow::Result<Perceived>;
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
    fn perceive(&mut self) -> anyhow::Result<Perceived> {
        let rendered = self.cell.render_now();
        if let Some(models) = &self.models {
            return run_rcv(rendered.frame, models, models, &self.config);
        }
        let mask = &rendered.instances;
        let detector = GroundTruthDetector::new(mask.width, mask.height, mask.ids.clone(), object_classes(&rendered.truth))?;
        run_rcv(rendered.frame, &detector, &detector, &self.config)
    }
}

/// The trained models' files: `HANDOVER_CAMERA_MODEL` and `HANDOVER_VIEW_MODEL`,
/// else `models/camera.onnx` and `models/pseudo_view.onnx`. A relative path is taken
/// from the current directory, else from the workspace root (a run from a checkout).
pub fn model_paths() -> (PathBuf, PathBuf) {
    let model = |var: &str, default: &str| -> PathBuf {
        let path = std::env::var_os(var).map_or_else(|| PathBuf::from(default), PathBuf::from);
        let in_workspace = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(&path);
        if path.is_relative() && !path.exists() && in_workspace.exists() { in_workspace } else { path }
    };
    (model("HANDOVER_CAMERA_MODEL", "models/camera.onnx"), model("HANDOVER_VIEW_MODEL", "models/pseudo_view.onnx"))
}

/// The camera-image and pseudo-view models, as RCV runs them. RCV filters camera
/// detections by its own `min_score` and picks one pseudo-view detection of the
/// frustum's class per view, so the models' low threshold only adds candidates.
/// Each model runs on [`detector_threads`] ONNX Runtime threads.
pub fn load_models(camera_model: &Path, view_model: &Path) -> anyhow::Result<CameraAndViewDetectors> {
    load_models_with_threads(camera_model, view_model, detector_threads()?)
}

/// ONNX Runtime intra-op threads per model, and RCV's threads for its geometry
/// (`RcvConfig::threads`): `HANDOVER_DETECTOR_THREADS`, else 1 (the other
/// cores stay free for the controller and the service; see `handover bench
/// detect --threads` for what more threads buy).
pub fn detector_threads() -> anyhow::Result<usize> {
    parse_detector_threads(std::env::var("HANDOVER_DETECTOR_THREADS").ok().as_deref())
}

fn parse_detector_threads(value: Option<&str>) -> anyhow::Result<usize> {
    match value {
        None => Ok(1),
        Some(text) => match text.trim().parse::<usize>() {
            Ok(n) if (1..=64).contains(&n) => Ok(n),
            _ => anyhow::bail!("HANDOVER_DETECTOR_THREADS must be a whole number of threads from 1 to 64, not {text:?}"),
        },
    }
}

/// [`load_models`] with an explicit number of ONNX Runtime threads per model.
pub fn load_models_with_threads(camera_model: &Path, view_model: &Path, threads: usize) -> anyhow::Result<CameraAndViewDetectors> {
    let onnx = OnnxDetectorConfig { score_threshold: 0.1, intra_threads: threads, ..OnnxDetectorConfig::default() };
    CameraAndViewDetectors::load(camera_model, view_model, &onnx)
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
    fn perceive(&mut self) -> anyhow::Result<Perceived> {
        let frame = self.camera.next_frame().context("the camera gave no frame")?;
        run_rcv(frame, &self.detectors, &self.detectors, &self.config)
    }
}

fn run_rcv(frame: RgbdFrame, image_detector: &dyn Detector2d, view_detector: &dyn Detector2d, config: &RcvConfig) -> anyhow::Result<Perceived> {
    let rcv = Rcv { image_detector, view_detector, config: config.clone() };
    let start = Instant::now();
    let detections = rcv.detect(&frame, None)?.detections;
    Ok(Perceived { frame, detections, rcv_ms: start.elapsed().as_secs_f64() * 1000.0 })
}

#[cfg(test)]
mod tests {
    use super::*;
    use robot_io::sim::catalog::ObjectClass;
    use robot_io::sim::scene_generator::{SceneRequest, generate};

    #[test]
    fn detector_threads_default_to_one_and_reject_nonsense() {
        assert_eq!(parse_detector_threads(None).expect("default"), 1);
        assert_eq!(parse_detector_threads(Some(" 2 ")).expect("two"), 2);
        for bad in ["0", "-1", "two", "65", ""] {
            let e = parse_detector_threads(Some(bad)).expect_err(bad).to_string();
            assert!(e.contains("HANDOVER_DETECTOR_THREADS") && e.contains("1 to 64"), "{e}");
        }
    }

    #[test]
    fn the_simulated_cell_can_detect_with_the_trained_models() {
        let request = SceneRequest { classes: vec![ObjectClass::LargeCylinder], ..SceneRequest::new(4, 1) };
        let cell = SimCell::new(generate(&request).expect("scene").scene, 4);
        let (camera, view) = model_paths();
        let mut perception = SimPerception::with_models(cell, &camera, &view, RcvConfig::default()).expect("models/ load (run scripts/setup.sh for ONNX Runtime)");
        let perceived = perception.perceive().expect("perceives");
        assert!(perceived.detections.iter().any(|d| d.class == "large_cylinder"), "{:?}", perceived.detections);

        let missing = SimPerception::with_models(SimCell::new(generate(&request).expect("scene").scene, 4), Path::new("nowhere.onnx"), &view, RcvConfig::default());
        let message = format!("{:#}", missing.err().expect("a missing model is an error"));
        assert!(message.contains("nowhere.onnx"), "{message}");
    }
}

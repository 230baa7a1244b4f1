//! `handover detect`, `handover eval detect` and `handover annotate`: RCV on
//! frame folders, its evaluation against simulated ground truth (with the PCA
//! box of the frustum as the baseline), and RCV as a 3D annotator (thesis 5.3.4).

use anyhow::{Context, bail};
use clap::{Args, ValueEnum};
use handover_core::detector2d::{Detection2d, Detector2d, DetectorImage};
use handover_core::draw::{draw_box_3d, draw_rect, palette_color};
use handover_core::evaluation::average_precision::{ApResult, ScoredMatch, average_precision};
use handover_core::evaluation::orientation_error::orientation_error_deg;
use handover_core::geometry::iou_3d;
use handover_core::rcv::frustum::frustum_points;
use handover_core::rcv::ground_truth_detector::GroundTruthDetector;
use handover_core::rcv::recursion::{Detection3d, Rcv, RcvConfig, StageTimings, coarse_box};
use handover_core::{BoundingBox2d, BoxRecord, OrientedBox3, RgbdFrame};
use nalgebra::{Isometry3, Vector3};
use robot_io::formats::read_frame_folder;
use robot_io::sim::render::GroundTruth;
use robot_io::sim::scene_folder::{GROUND_TRUTH_FILE, object_classes, read_ground_truth, read_instance_mask};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Which 2D detectors RCV runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum DetectorChoice {
    /// The simulator's 2D labels (`instances.png` next to the frame): measures the geometry's ceiling.
    GroundTruth,
    /// The trained ONNX models, quantized to 8 bits: `models/camera.int8.onnx`
    /// for camera images and `models/pseudo_view.int8.onnx` for pseudo-views
    /// (override with the environment variables `HANDOVER_CAMERA_MODEL` and
    /// `HANDOVER_VIEW_MODEL`, e.g. with the float `models/camera.onnx` and
    /// `models/pseudo_view.onnx`).
    Onnx,
}

/// Options of `handover detect`.
#[derive(Debug, Args)]
pub struct DetectArgs {
    /// A frame folder (`color.png`, `depth.png`, `intrinsics.json`, ...).
    #[arg(long)]
    pub frame: PathBuf,
    /// Only objects of this class.
    #[arg(long)]
    pub target: Option<String>,
    /// Where to write the boxes (JSON).
    #[arg(long)]
    pub out: PathBuf,
    /// Also draw the boxes over the colour image into this PNG.
    #[arg(long)]
    pub preview: Option<PathBuf>,
    /// The 2D detectors.
    #[arg(long, value_enum, default_value_t = DetectorChoice::Onnx)]
    pub detector: DetectorChoice,
    /// RCV thresholds as a JSON file (any subset of the fields of `RcvConfig`).
    #[arg(long)]
    pub config: Option<PathBuf>,
}

/// A frame with what RCV needs to run on it.
pub struct LoadedFrame {
    /// The frame.
    pub frame: RgbdFrame,
    /// The camera's pose, when the folder has one.
    pub base_from_camera: Option<Isometry3<f64>>,
    /// The 2D detector for this frame.
    pub detector: Box<dyn Detector2d>,
}

/// Reads a frame folder and sets up the chosen detector for it.
pub fn load_frame(dir: &Path, choice: DetectorChoice) -> anyhow::Result<LoadedFrame> {
    let folder = read_frame_folder(dir)?;
    let detector: Box<dyn Detector2d> = match choice {
        DetectorChoice::GroundTruth => {
            let truth = read_ground_truth(dir).with_context(|| {
                format!("the ground-truth detector needs a simulated scene folder ({} and instances.png in {})", GROUND_TRUTH_FILE, dir.display())
            })?;
            let mask = read_instance_mask(dir)?;
            Box::new(GroundTruthDetector::new(mask.width, mask.height, mask.ids, object_classes(&truth))?)
        }
        DetectorChoice::Onnx => {
            let (camera, view) = crate::robot::perception::model_paths();
            Box::new(crate::robot::perception::load_models(&camera, &view)?)
        }
    };
    Ok(LoadedFrame { frame: folder.frame, base_from_camera: folder.base_from_camera, detector })
}

/// RCV's configuration: defaults, a JSON file over them, and gravity from the camera pose.
/// The geometry's threads are `HANDOVER_DETECTOR_THREADS` when set, else the
/// file's `threads` when it has one, else the models' default thread count
/// ([`crate::robot::perception::detector_threads`]).
pub fn rcv_config(file: Option<&Path>, base_from_camera: Option<&Isometry3<f64>>) -> anyhow::Result<RcvConfig> {
    let (mut config, file_sets_threads) = match file {
        Some(path) => {
            let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
            let value: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{}: not valid JSON", path.display()))?;
            let sets_threads = value.get("threads").is_some();
            let config: RcvConfig = serde_json::from_value(value).with_context(|| format!("{}: not a valid RCV configuration", path.display()))?;
            (config, sets_threads)
        }
        None => (RcvConfig::default(), false),
    };
    if config.gravity_in_camera.is_none() {
        config.gravity_in_camera = base_from_camera.map(|pose| pose.rotation.inverse() * -Vector3::z());
    }
    if std::env::var_os("HANDOVER_DETECTOR_THREADS").is_some() || !file_sets_threads {
        config.threads = crate::robot::perception::detector_threads()?;
    }
    Ok(config)
}

#[derive(Debug, Serialize)]
struct DetectionRecord {
    class: String,
    score: f64,
    converged: bool,
    steps: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    reason: Option<String>,
    #[serde(rename = "box")]
    box_in_camera: BoxRecord,
    image_box: BoundingBox2d,
    points: usize,
}

#[derive(Debug, Serialize)]
struct DetectOutput<'a> {
    frame: String,
    detector: String,
    target: Option<&'a str>,
    frame_in: &'static str,
    detections: Vec<DetectionRecord>,
    timings_ms: StageTimings,
}

fn record(d: &Detection3d) -> DetectionRecord {
    DetectionRecord {
        class: d.class.clone(),
        score: d.score,
        converged: d.converged,
        steps: d.steps,
        reason: d.reason.clone(),
        box_in_camera: BoxRecord::from(&d.box_in_camera),
        image_box: d.image_box,
        points: d.pixels.len(),
    }
}

/// Runs `handover detect`.
pub fn detect(args: &DetectArgs) -> anyhow::Result<()> {
    let loaded = load_frame(&args.frame, args.detector)?;
    let config = rcv_config(args.config.as_deref(), loaded.base_from_camera.as_ref())?;
    let rcv = Rcv { image_detector: loaded.detector.as_ref(), view_detector: loaded.detector.as_ref(), config };
    let output = rcv.detect(&loaded.frame, args.target.as_deref())?;
    let json = DetectOutput {
        frame: args.frame.display().to_string(),
        detector: loaded.detector.name(),
        target: args.target.as_deref(),
        frame_in: "camera",
        detections: output.detections.iter().map(record).collect(),
        timings_ms: output.timings.clone(),
    };
    std::fs::write(&args.out, serde_json::to_string_pretty(&json)? + "\n").with_context(|| format!("writing {}", args.out.display()))?;
    for d in &output.detections {
        let c = d.box_in_camera.center;
        println!(
            "{:<15} score {:.2}  centre ({:+.3}, {:+.3}, {:+.3}) m  size {:.3} x {:.3} x {:.3} m  {} after {} steps{}",
            d.class, d.score, c.x, c.y, c.z, d.box_in_camera.size.x, d.box_in_camera.size.y, d.box_in_camera.size.z,
            if d.converged { "converged" } else { "NOT converged" },
            d.steps,
            d.reason.as_deref().map(|r| format!(" ({r})")).unwrap_or_default()
        );
    }
    if output.detections.is_empty() {
        println!("no objects{} found", args.target.as_deref().map(|t| format!(" of class {t}")).unwrap_or_default());
    }
    if let Some(path) = &args.preview {
        let mut image = loaded.frame.color.clone();
        for (i, d) in output.detections.iter().enumerate() {
            draw_rect(&mut image, &d.image_box, palette_color(i));
            draw_box_3d(&mut image, &loaded.frame.intrinsics, &d.box_in_camera, palette_color(i));
        }
        image.save(path).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// Options of `handover eval detect`.
#[derive(Debug, Args)]
pub struct EvalDetectArgs {
    /// A folder of simulated scene folders (as `handover sim scenes` writes).
    #[arg(long)]
    pub scenes: PathBuf,
    /// The 2D detectors.
    #[arg(long, value_enum, default_value_t = DetectorChoice::Onnx)]
    pub detector: DetectorChoice,
    /// Write the metrics as JSON here too.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// RCV thresholds as a JSON file.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Ground-truth objects with fewer visible pixels are not counted.
    #[arg(long, default_value_t = 50)]
    pub min_visible_pixels: u64,
}

/// The IoU thresholds of the evaluation (thesis Table 5.2 reports 0.15 and 0.25).
pub const IOU_THRESHOLDS: [f64; 3] = [0.15, 0.25, 0.5];

/// Metrics of one method over a set of scenes.
#[derive(Debug, Serialize)]
pub struct MethodMetrics {
    /// Method name.
    pub method: String,
    /// Per class: AP at each threshold of [`IOU_THRESHOLDS`].
    pub per_class: BTreeMap<String, Vec<ApResult>>,
    /// Mean over classes at each threshold.
    pub mean_ap: Vec<f64>,
    /// Mean 3D IoU of the detections matched at IoU 0.25.
    pub mean_matched_iou: f64,
    /// Median orientation error of matched detections, degrees (up to box symmetry).
    pub median_orientation_error_deg: f64,
    /// The same per class (classes whose boxes have an orientation).
    pub per_class_orientation_error_deg: BTreeMap<String, f64>,
    /// Mean IoU of the matched boxes (at 0.25) per class.
    pub per_class_matched_iou: BTreeMap<String, f64>,
    /// Fraction of detections that converged.
    pub convergence_rate: f64,
    /// Median time per scene, milliseconds.
    pub median_scene_ms: f64,
}

/// The evaluation's result.
#[derive(Debug, Serialize)]
pub struct EvalReport {
    /// Scenes evaluated.
    pub scenes: usize,
    /// Ground-truth objects counted.
    pub objects: usize,
    /// Detector name.
    pub detector: String,
    /// IoU thresholds.
    pub iou_thresholds: Vec<f64>,
    /// RCV, then the PCA baseline.
    pub methods: Vec<MethodMetrics>,
    /// Each class asked for in each scene, as a task asks (RCV's floors for a
    /// requested class).
    pub requests: RequestTally,
}

/// Requests for a class that no camera detection names with RCV's
/// `min_score`, one per class and scene, answered as RCV answers a task's
/// request ([`Rcv::requested_image_detections`]): what a patient asking for
/// something gets from the camera image.
#[derive(Debug, Default, Clone, PartialEq, Eq, Serialize)]
pub struct RequestTally {
    /// Requests for a class that is not in the scene at all.
    pub absent: usize,
    /// Of them, answered at `min_requested_score` or above: a false find.
    pub absent_found: usize,
    /// Of them, answered by the last resort (`min_unexplained_requested_score`): a false find.
    pub absent_found_last_resort: usize,
    /// Requests for a class in the scene (with the counted visible pixels)
    /// that the camera model does not name with `min_score`.
    pub unsure: usize,
    /// Of them, answered on an object of that class (2D IoU at least 0.5
    /// with its visible box), at `min_requested_score` or above.
    pub unsure_found_right: usize,
    /// The same, by the last resort.
    pub unsure_found_right_last_resort: usize,
    /// Of them, answered on something else, at `min_requested_score` or above.
    pub unsure_found_wrong: usize,
    /// The same, by the last resort.
    pub unsure_found_wrong_last_resort: usize,
}

/// An answer to a request is on an object of the class from this 2D IoU with its visible box.
const REQUEST_MATCH_IOU: f64 = 0.5;

impl RequestTally {
    /// Counts the requests for every class of `classes` that `camera` (the
    /// image's detections) does not name with `rcv`'s `min_score`.
    fn add_scene(&mut self, rcv: &Rcv<'_>, image: &DetectorImage<'_>, camera: &[Detection2d], truth: &GroundTruth, min_visible_pixels: u64, classes: &[&str]) -> anyhow::Result<()> {
        for &class in classes {
            if camera.iter().any(|d| d.class == class && d.score >= rcv.config.min_score) {
                continue;
            }
            let present = truth.objects.iter().any(|o| o.class == class);
            let visible: Vec<&BoundingBox2d> =
                truth.objects.iter().filter(|o| o.class == class && o.visible_pixels >= min_visible_pixels).filter_map(|o| o.visible_bbox.as_ref()).collect();
            if present && visible.is_empty() {
                continue; // in the scene, but too hidden to count either way
            }
            let answer = rcv.requested_image_detections(image, class, camera)?;
            let Some(best) = answer.first() else {
                self.absent += usize::from(!present);
                self.unsure += usize::from(present);
                continue;
            };
            let last_resort = usize::from(best.score < rcv.config.min_requested_score);
            let sure = 1 - last_resort;
            if !present {
                self.absent += 1;
                self.absent_found += sure;
                self.absent_found_last_resort += last_resort;
            } else if visible.iter().any(|b| b.iou(&best.bbox) >= REQUEST_MATCH_IOU) {
                self.unsure += 1;
                self.unsure_found_right += sure;
                self.unsure_found_right_last_resort += last_resort;
            } else {
                self.unsure += 1;
                self.unsure_found_wrong += sure;
                self.unsure_found_wrong_last_resort += last_resort;
            }
        }
        Ok(())
    }
}

struct Collected {
    /// Per class, per detection: the match data.
    detections: BTreeMap<String, Vec<(ScoredMatch, OrientedBox3, Vec<OrientedBox3>)>>,
    converged: usize,
    total: usize,
    times_ms: Vec<f64>,
}

impl Collected {
    fn new() -> Collected {
        Collected { detections: BTreeMap::new(), converged: 0, total: 0, times_ms: Vec::new() }
    }
}

/// The scene folders below `root`, sorted.
pub fn scene_folders(root: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let mut folders: Vec<PathBuf> = std::fs::read_dir(root)
        .with_context(|| format!("reading {}", root.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join(GROUND_TRUTH_FILE).is_file())
        .collect();
    folders.sort();
    if folders.is_empty() {
        bail!("{} holds no scene folders (subfolders with {GROUND_TRUTH_FILE})", root.display());
    }
    Ok(folders)
}

fn median(values: &mut [f64]) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 { values[n / 2] } else { 0.5 * (values[n / 2 - 1] + values[n / 2]) }
}

fn truth_boxes(truth: &GroundTruth, min_pixels: u64) -> BTreeMap<String, Vec<OrientedBox3>> {
    let mut out: BTreeMap<String, Vec<OrientedBox3>> = BTreeMap::new();
    for o in &truth.objects {
        if o.class == robot_io::sim::render::HAND_CLASS || o.visible_pixels < min_pixels {
            continue;
        }
        if let Ok(b) = o.box_in_camera.to_box() {
            out.entry(o.class.clone()).or_default().push(b);
        }
    }
    out
}

fn metrics(name: &str, collected: &mut Collected, truth_counts: &BTreeMap<String, Vec<usize>>) -> MethodMetrics {
    let mut per_class = BTreeMap::new();
    let mut matched_ious = Vec::new();
    let mut orientation_errors = Vec::new();
    let mut per_class_orientation = BTreeMap::new();
    let mut per_class_iou = BTreeMap::new();
    for (class, counts) in truth_counts {
        let mut class_errors = Vec::new();
        let mut class_ious = Vec::new();
        let dets = collected.detections.get(class).map(Vec::as_slice).unwrap_or(&[]);
        let matches: Vec<ScoredMatch> = dets.iter().map(|(m, _, _)| m.clone()).collect();
        let results: Vec<ApResult> = IOU_THRESHOLDS.iter().map(|&t| average_precision(&matches, counts, t)).collect();
        per_class.insert(class.clone(), results);
        // Matched boxes at 0.25: best IoU per detection among its image's truths.
        for (m, predicted, truths) in dets {
            if let Some(&(g, iou)) = m.ious.iter().max_by(|a, b| a.1.total_cmp(&b.1)) {
                if iou >= 0.25 {
                    matched_ious.push(iou);
                    class_ious.push(iou);
                    if let Some(error) = orientation_error_deg(predicted, &truths[g]) {
                        orientation_errors.push(error);
                        class_errors.push(error);
                    }
                }
            }
        }
        if !class_errors.is_empty() {
            per_class_orientation.insert(class.clone(), median(&mut class_errors));
        }
        if !class_ious.is_empty() {
            per_class_iou.insert(class.clone(), class_ious.iter().sum::<f64>() / class_ious.len() as f64);
        }
    }
    let mean_ap = (0..IOU_THRESHOLDS.len())
        .map(|i| {
            let aps: Vec<f64> = per_class.values().map(|r: &Vec<ApResult>| r[i].average_precision).collect();
            if aps.is_empty() { 0.0 } else { aps.iter().sum::<f64>() / aps.len() as f64 }
        })
        .collect();
    MethodMetrics {
        method: name.into(),
        per_class,
        mean_ap,
        mean_matched_iou: if matched_ious.is_empty() { 0.0 } else { matched_ious.iter().sum::<f64>() / matched_ious.len() as f64 },
        median_orientation_error_deg: median(&mut orientation_errors),
        per_class_orientation_error_deg: per_class_orientation,
        per_class_matched_iou: per_class_iou,
        convergence_rate: if collected.total == 0 { 0.0 } else { collected.converged as f64 / collected.total as f64 },
        median_scene_ms: median(&mut collected.times_ms),
    }
}

fn collect(collected: &mut Collected, image: usize, class: &str, score: f64, predicted: OrientedBox3, truths: &BTreeMap<String, Vec<OrientedBox3>>) {
    let boxes = truths.get(class).cloned().unwrap_or_default();
    let ious = boxes.iter().enumerate().map(|(g, t)| (g, iou_3d(&predicted, t))).collect();
    collected.detections.entry(class.to_string()).or_default().push((ScoredMatch { image, score, ious }, predicted, boxes));
}

/// Runs the evaluation over a folder of scenes.
pub fn evaluate(args: &EvalDetectArgs) -> anyhow::Result<EvalReport> {
    let folders = scene_folders(&args.scenes)?;
    let (mut rcv_results, mut completed, mut baseline) = (Collected::new(), Collected::new(), Collected::new());
    let mut truth_counts: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    let mut objects = 0;
    let mut detector_name = String::new();
    let mut requests = RequestTally::default();
    let classes: Vec<&str> = robot_io::sim::catalog::ObjectClass::ALL.iter().map(|c| c.name()).collect();
    for (image, dir) in folders.iter().enumerate() {
        if image % 20 == 0 {
            eprintln!("evaluating scene {}/{} ({})", image + 1, folders.len(), dir.display());
        }
        let loaded = load_frame(dir, args.detector)?;
        detector_name = loaded.detector.name();
        let truth = read_ground_truth(dir)?;
        let truths = truth_boxes(&truth, args.min_visible_pixels);
        for (class, boxes) in &truths {
            let counts = truth_counts.entry(class.clone()).or_insert_with(|| vec![0; folders.len()]);
            counts[image] = boxes.len();
            objects += boxes.len();
        }
        let config = rcv_config(args.config.as_deref(), loaded.base_from_camera.as_ref())?;
        let rcv = Rcv { image_detector: loaded.detector.as_ref(), view_detector: loaded.detector.as_ref(), config };
        let start = Instant::now();
        let output = rcv.detect(&loaded.frame, None)?;
        rcv_results.times_ms.push(start.elapsed().as_secs_f64() * 1000.0);
        for d in &output.detections {
            rcv_results.total += 1;
            rcv_results.converged += usize::from(d.converged);
            collect(&mut rcv_results, image, &d.class, d.score, d.box_in_camera, &truths);
        }
        // The same detections as GoalGrasp plans on them: round objects' boxes
        // completed on the unseen side and refined from their points, upright
        // boxes grown onto the table (`grasp::scene_objects`).
        if let Some(base_from_camera) = &loaded.base_from_camera {
            let table_z = robot_io::sim::scene::Scene::load(&dir.join(robot_io::sim::scene_folder::SCENE_FILE)).map_or(0.0, |s| s.table.height);
            let context = super::grasp::scene_context(base_from_camera, table_z);
            completed.times_ms.push(rcv_results.times_ms.last().copied().unwrap_or(0.0));
            for (d, object) in output.detections.iter().zip(super::grasp::scene_objects(&loaded.frame, &output.detections, &context)) {
                completed.total += 1;
                completed.converged += usize::from(d.converged);
                collect(&mut completed, image, &d.class, d.score, object.bbox, &truths);
            }
        }
        // Baseline: the PCA-oriented box of each detection's frustum points.
        let start = Instant::now();
        let detections = loaded.detector.detect(&DetectorImage::plain(&loaded.frame.color))?;
        for d in &detections {
            if let Some(b) = coarse_box(&frustum_points(&loaded.frame, &d.bbox)) {
                baseline.total += 1;
                collect(&mut baseline, image, &d.class, d.score, b, &truths);
            }
        }
        baseline.times_ms.push(start.elapsed().as_secs_f64() * 1000.0);
        requests.add_scene(&rcv, &DetectorImage::plain(&loaded.frame.color), &detections, &truth, args.min_visible_pixels, &classes)?;
    }
    for counts in truth_counts.values_mut() {
        counts.resize(folders.len(), 0);
    }
    // The baseline has no recursion, so nothing converges or fails to.
    baseline.converged = baseline.total;
    Ok(EvalReport {
        scenes: folders.len(),
        objects,
        detector: detector_name,
        iou_thresholds: IOU_THRESHOLDS.to_vec(),
        methods: [("rcv", &mut rcv_results), ("pca-baseline", &mut baseline), ("rcv+completion", &mut completed)]
            .into_iter()
            .filter(|(_, c)| c.total > 0 || !c.times_ms.is_empty())
            .map(|(name, c)| metrics(name, c, &truth_counts))
            .collect(),
        requests,
    })
}

/// Prints the report as tables.
pub fn print_report(report: &EvalReport) {
    println!("{} scenes, {} objects, detector {}", report.scenes, report.objects, report.detector);
    println!("{:<14} {:>9} {:>9} {:>9} {:>10} {:>10} {:>10} {:>9}", "method", "mAP@0.15", "mAP@0.25", "mAP@0.5", "mean IoU", "orient.err", "converged", "ms/scene");
    for m in &report.methods {
        println!(
            "{:<14} {:>9.3} {:>9.3} {:>9.3} {:>10.3} {:>9.1}° {:>9.1}% {:>9.1}",
            m.method, m.mean_ap[0], m.mean_ap[1], m.mean_ap[2], m.mean_matched_iou, m.median_orientation_error_deg,
            100.0 * m.convergence_rate, m.median_scene_ms
        );
    }
    println!();
    println!("per-class AP at 3D IoU 0.25 (objects), and mean IoU of the matched boxes");
    let classes: Vec<&String> = report.methods[0].per_class.keys().collect();
    for class in classes {
        let cells: Vec<String> = report
            .methods
            .iter()
            .map(|m| {
                let iou = m.per_class_matched_iou.get(class).map_or_else(|| "-".to_owned(), |v| format!("{v:.2}"));
                m.per_class.get(class).map(|r| format!("{}: {:.3} ({iou})", m.method, r[1].average_precision)).unwrap_or_default()
            })
            .collect();
        let n = report.methods[0].per_class.get(class).map(|r| r[1].ground_truth).unwrap_or(0);
        println!("  {:<15} ({:>3})  {}", class, n, cells.join("   "));
    }
    let r = &report.requests;
    println!();
    println!("requests for a class the camera model does not name with confidence (one per class and scene):");
    println!(
        "  absent from the scene: {} of {} found something ({} at the requested floor, {} by the last resort)",
        r.absent_found + r.absent_found_last_resort,
        r.absent,
        r.absent_found,
        r.absent_found_last_resort
    );
    println!(
        "  in the scene: {} of {} found it ({} + {} by the last resort), {} found something else ({} + {})",
        r.unsure_found_right + r.unsure_found_right_last_resort,
        r.unsure,
        r.unsure_found_right,
        r.unsure_found_right_last_resort,
        r.unsure_found_wrong + r.unsure_found_wrong_last_resort,
        r.unsure_found_wrong,
        r.unsure_found_wrong_last_resort
    );
}

/// Runs `handover eval detect`.
pub fn eval_detect(args: &EvalDetectArgs) -> anyhow::Result<()> {
    let report = evaluate(args)?;
    print_report(&report);
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&report)? + "\n").with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// Options of `handover annotate`.
#[derive(Debug, Args)]
pub struct AnnotateArgs {
    /// A folder of frame folders.
    #[arg(long)]
    pub frames: PathBuf,
    /// Where to write one label file per frame (`<frame name>.json`).
    #[arg(long)]
    pub out: PathBuf,
    /// The 2D detectors.
    #[arg(long, value_enum, default_value_t = DetectorChoice::Onnx)]
    pub detector: DetectorChoice,
    /// Keep only converged boxes (for a dataset of confident labels).
    #[arg(long)]
    pub converged_only: bool,
}

/// Runs `handover annotate`: RCV's boxes as 3D labels, one JSON file per frame.
pub fn annotate(args: &AnnotateArgs) -> anyhow::Result<()> {
    let mut frames: Vec<PathBuf> = std::fs::read_dir(&args.frames)
        .with_context(|| format!("reading {}", args.frames.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("depth.png").is_file())
        .collect();
    frames.sort();
    if frames.is_empty() {
        bail!("{} holds no frame folders", args.frames.display());
    }
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let mut total = 0;
    for (i, dir) in frames.iter().enumerate() {
        let loaded = load_frame(dir, args.detector)?;
        let config = rcv_config(None, loaded.base_from_camera.as_ref())?;
        let rcv = Rcv { image_detector: loaded.detector.as_ref(), view_detector: loaded.detector.as_ref(), config };
        let output = rcv.detect(&loaded.frame, None)?;
        let labels: Vec<DetectionRecord> =
            output.detections.iter().filter(|d| d.converged || !args.converged_only).map(record).collect();
        total += labels.len();
        let name = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| format!("{i:06}"));
        let path = args.out.join(format!("{name}.json"));
        let json = DetectOutput {
            frame: dir.display().to_string(),
            detector: loaded.detector.name(),
            target: None,
            frame_in: "camera",
            detections: labels,
            timings_ms: output.timings,
        };
        std::fs::write(&path, serde_json::to_string_pretty(&json)? + "\n").with_context(|| format!("writing {}", path.display()))?;
        eprintln!("annotated {}/{}: {}", i + 1, frames.len(), dir.display());
    }
    println!("wrote {total} 3D boxes for {} frames to {}", frames.len(), args.out.display());
    Ok(())
}

//! `handover dataset ...`: training data for RCV's two 2D detectors (thesis 5.3.1,
//! 5.3.2, 6.3, Fig. 5.5), in YOLO format (what ultralytics trains on) plus COCO JSON.
//!
//! - `dataset sim`: simulated scenes. Camera images are labelled with each
//!   object's visible 2D box from the ground truth. Pseudo-view images are the
//!   very views RCV renders while it runs (with the ground-truth detector) on the
//!   scene: a detector wrapped around RCV's view detector records every pair it
//!   is shown. Each view is labelled by projecting each object orthographically
//!   into it (Fig. 5.5): the 2D box of its whole shape's projection.
//!
//! **(decision)** Fig. 5.5 projects the ground-truth 3D box. For an object that
//! is round about its vertical axis (a fruit, a bottle, a cup) the box's yaw is
//! arbitrary, so its projected corners reach up to 1.4 times beyond the
//! silhouette, by an amount no image shows; a detector trained on such labels
//! learns boxes that are too large, and RCV's carved box with them. The labels
//! are therefore the projection of the object's mesh (all its vertices, seen or
//! not, so occlusion does not shrink them), which is the same as the projected
//! box for boxes seen square-on and the tight silhouette for round objects: what
//! a person labelling the view would draw.
//! - `dataset pseudo-views`: recorded frames of a real deployment plus YOLO 2D
//!   boxes on their camera images: the pseudo-views RCV visits, written to be
//!   labelled (pre-labelled when a first pseudo-view model is given).
//!
//! **(decision)** RCV does not expose the frame of each view it renders, only the
//! images (with each pixel's camera pixel). The map from camera-frame points to a
//! view pair's pixels is orthographic, the same scaled rotation for both views,
//! so it is recovered by least squares from the pixels' 3D points (front:
//! `x = m0.p + a, y = m1.p + b`; side: `x = m2.p + c, y = m1.p + d`), then
//! snapped to the nearest scaled rotation. Pairs whose fit leaves more than
//! [`MAX_FIT_RMS_PX`] of residual, or whose points are too flat to fix the
//! rotation, are skipped and counted. This keeps the dataset tied to exactly what
//! RCV renders, whatever its axis choices.

use super::detect::rcv_config;
use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use handover_core::detector2d::{Detection2d, Detector2d, DetectorError, DetectorImage};
use handover_core::onnx_detector::{OnnxDetector, OnnxDetectorConfig};
use handover_core::rcv::ground_truth_detector::GroundTruthDetector;
use handover_core::rcv::recursion::{Rcv, RcvConfig};
use handover_core::{BoundingBox2d, RgbdFrame};
use image::RgbImage;
use nalgebra::{DMatrix, DVector, Matrix3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use robot_io::formats::read_frame_folder;
use robot_io::sim::catalog::ObjectClass;
use robot_io::sim::render::{HAND_CLASS, RenderOptions, render};
use robot_io::sim::scene_folder::object_classes;
use robot_io::sim::scene_generator::{SceneRequest, generate};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// Largest RMS residual, pixels, of a view pair's recovered projection.
pub const MAX_FIT_RMS_PX: f64 = 2.5;

/// Dataset tools.
#[derive(Debug, Subcommand)]
pub enum DatasetCommand {
    /// Camera and pseudo-view datasets from simulated scenes.
    Sim(SimDatasetArgs),
    /// Pseudo-view images to label, from recorded frames with 2D boxes.
    PseudoViews(PseudoViewsArgs),
    /// A 2D ONNX detector on a YOLO dataset split: per-class AP at IoU 0.5 and inference time.
    Eval2d(Eval2dArgs),
}

/// Options of `handover dataset eval2d`.
#[derive(Debug, Args)]
pub struct Eval2dArgs {
    /// The ONNX model.
    #[arg(long)]
    pub model: PathBuf,
    /// A YOLO dataset folder (`images/<split>/`, `labels/<split>/`, `classes.txt`).
    #[arg(long)]
    pub dataset: PathBuf,
    /// Which split.
    #[arg(long, default_value = "val")]
    pub split: String,
    /// Score threshold of the detections counted (low, so the whole precision-recall curve is seen).
    #[arg(long, default_value_t = 0.001)]
    pub score_threshold: f64,
    /// Images run together per batch.
    #[arg(long, default_value_t = 1)]
    pub batch: usize,
    /// Write the result as JSON here too.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// Options of `handover dataset sim`.
#[derive(Debug, Args)]
pub struct SimDatasetArgs {
    /// Number of scenes.
    #[arg(long, default_value_t = 200)]
    pub scenes: usize,
    /// Seed of the first scene; scene i uses seed + i (keep apart from evaluation seeds).
    #[arg(long, default_value_t = 20_000)]
    pub seed: u64,
    /// Every k-th scene goes to the validation split (0: none).
    #[arg(long, default_value_t = 5)]
    pub val_every: usize,
    /// Most objects per scene (each scene draws 1 to this many).
    #[arg(long, default_value_t = 8)]
    pub max_objects: usize,
    /// Most occlusion of the target (each multi-object scene draws 0 to this much).
    #[arg(long, default_value_t = 0.5)]
    pub max_occlusion: f64,
    /// Objects with fewer visible pixels get no camera label.
    #[arg(long, default_value_t = 50)]
    pub min_visible_pixels: u64,
    /// Objects with fewer pixels in a pseudo-view get no label there.
    #[arg(long, default_value_t = 20)]
    pub min_view_pixels: usize,
    /// Objects covering less than this fraction of their projected box in a
    /// pseudo-view get no label there (a box around a sliver of points cannot be learned).
    #[arg(long, default_value_t = 0.05)]
    pub min_view_fill: f64,
    /// Output folder (`camera/`, `pseudo_view/`, `classes.txt`).
    #[arg(long)]
    pub out: PathBuf,
}

/// Options of `handover dataset pseudo-views`.
#[derive(Debug, Args)]
pub struct PseudoViewsArgs {
    /// A folder of frame folders (`color.png`, `depth.png`, `intrinsics.json`, ...).
    #[arg(long)]
    pub frames: PathBuf,
    /// A folder of YOLO label files, `<frame folder name>.txt`, for the camera images.
    #[arg(long)]
    pub labels: PathBuf,
    /// Class names, one per line, in label index order (default: `classes.txt` in the labels folder).
    #[arg(long)]
    pub classes: Option<PathBuf>,
    /// A first pseudo-view model: RCV then recurses with it (rendering the later
    /// steps' views too) and its detections are written as pre-labels. Without
    /// it, only the step-0 views (camera axes) are written, with empty labels.
    #[arg(long)]
    pub view_detector: Option<PathBuf>,
    /// Output folder (`images/`, `labels/`, `views.json`, `classes.txt`).
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs a dataset command.
pub fn run(command: DatasetCommand) -> anyhow::Result<()> {
    match command {
        DatasetCommand::Sim(args) => sim_dataset(&args),
        DatasetCommand::PseudoViews(args) => pseudo_views(&args),
        DatasetCommand::Eval2d(args) => eval_2d(&args),
    }
}

/// One pseudo-view image as RCV showed it to its view detector.
#[derive(Clone)]
struct CapturedView {
    image: RgbImage,
    source_pixels: Vec<Option<(u32, u32)>>,
    detections: Vec<Detection2d>,
}

/// Wraps RCV's view detector and records every image (pairs: front, side) it is shown.
struct CaptureViews<'a> {
    inner: &'a dyn Detector2d,
    pairs: Mutex<Vec<[CapturedView; 2]>>,
}

impl<'a> CaptureViews<'a> {
    fn new(inner: &'a dyn Detector2d) -> Self {
        CaptureViews { inner, pairs: Mutex::new(Vec::new()) }
    }

    fn take(&self) -> Vec<[CapturedView; 2]> {
        std::mem::take(&mut *self.pairs.lock().unwrap_or_else(std::sync::PoisonError::into_inner))
    }
}

impl Detector2d for CaptureViews<'_> {
    fn detect(&self, image: &DetectorImage<'_>) -> Result<Vec<Detection2d>, DetectorError> {
        self.inner.detect(image)
    }

    fn detect_batch(&self, images: &[DetectorImage<'_>]) -> Result<Vec<Vec<Detection2d>>, DetectorError> {
        let found = self.inner.detect_batch(images)?;
        // RCV's batches hold each hypothesis' front and side view in turn.
        let capture = |image: &DetectorImage<'_>, detections: &[Detection2d]| CapturedView {
            image: image.color.clone(),
            source_pixels: image.source_pixels.map(<[_]>::to_vec).unwrap_or_default(),
            detections: detections.to_vec(),
        };
        let mut pairs = self.pairs.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        for (views, views_found) in images.chunks_exact(2).zip(found.chunks_exact(2)) {
            pairs.push([capture(&views[0], &views_found[0]), capture(&views[1], &views_found[1])]);
        }
        Ok(found)
    }

    fn name(&self) -> String {
        self.inner.name()
    }
}

/// The orthographic map from camera-frame points to a view pair's pixels.
#[derive(Debug, Clone, Copy)]
struct ViewPairProjection {
    /// Rows: scaled frame axes 1, 2, 3 (pixels per metre), in camera coordinates.
    axes: Matrix3<f64>,
    /// The centre the offsets refer to.
    centre: Point3<f64>,
    /// Offsets (front x, front y, side x, side y), pixels.
    offsets: [f64; 4],
    /// RMS residual of the fit, pixels.
    rms_px: f64,
}

impl ViewPairProjection {
    /// Continuous pixel of a camera-frame point in the front (`view` 0) or side (1) view.
    fn pixel_of(&self, view: usize, p: &Point3<f64>) -> (f64, f64) {
        let q = self.axes * (p - self.centre);
        if view == 0 { (q[0] + self.offsets[0], q[1] + self.offsets[1]) } else { (q[2] + self.offsets[2], q[1] + self.offsets[3]) }
    }

    /// The 2D box of a set of camera-frame points (an object's mesh vertices) in one view.
    fn project_points(&self, view: usize, points: &[Point3<f64>]) -> BoundingBox2d {
        let mut out = BoundingBox2d { x_min: f64::INFINITY, y_min: f64::INFINITY, x_max: f64::NEG_INFINITY, y_max: f64::NEG_INFINITY };
        for c in points {
            let (x, y) = self.pixel_of(view, c);
            out.x_min = out.x_min.min(x);
            out.y_min = out.y_min.min(y);
            out.x_max = out.x_max.max(x);
            out.y_max = out.y_max.max(y);
        }
        out
    }
}

/// Each filled pixel of a view with the camera-frame point it shows.
fn view_correspondences(view: &CapturedView, frame: &RgbdFrame) -> Vec<((f64, f64), Point3<f64>)> {
    let width = view.image.width() as usize;
    let mut out = Vec::new();
    for (i, source) in view.source_pixels.iter().enumerate() {
        let Some((u, v)) = *source else { continue };
        if u >= frame.depth_m.width() || v >= frame.depth_m.height() {
            continue;
        }
        let z = f64::from(frame.depth_m.get(u, v));
        if !(z > 0.0 && z.is_finite()) {
            continue;
        }
        let pixel = ((i % width) as f64 + 0.5, (i / width) as f64 + 0.5);
        out.push((pixel, frame.intrinsics.unproject(u, v, z)));
    }
    out
}

/// Recovers a view pair's projection (see the module documentation), or says why not.
fn fit_view_pair(pair: &[CapturedView; 2], frame: &RgbdFrame) -> Result<ViewPairProjection, String> {
    let matches = [view_correspondences(&pair[0], frame), view_correspondences(&pair[1], frame)];
    let n: usize = matches.iter().map(Vec::len).sum();
    if matches.iter().any(|m| m.len() < 20) {
        return Err("fewer than 20 filled pixels".into());
    }
    let centre = Point3::from(matches.iter().flatten().map(|(_, p)| p.coords).sum::<Vector3<f64>>() / n as f64);
    // Unknowns: m0 (3), m1 (3), m2 (3), offsets (4).
    let mut ata = DMatrix::<f64>::zeros(13, 13);
    let mut atb = DVector::<f64>::zeros(13);
    let mut spread = Matrix3::<f64>::zeros();
    let mut add = |row: &[(usize, f64)], target: f64| {
        for &(i, a) in row {
            atb[i] += a * target;
            for &(j, b) in row {
                ata[(i, j)] += a * b;
            }
        }
    };
    for (view, list) in matches.iter().enumerate() {
        for ((x, y), p) in list {
            let q = p - centre;
            spread += q * q.transpose();
            let (x_axis, x_offset) = if view == 0 { (0, 9) } else { (6, 11) };
            let y_offset = if view == 0 { 10 } else { 12 };
            let row_x = [(x_axis, q.x), (x_axis + 1, q.y), (x_axis + 2, q.z), (x_offset, 1.0)];
            let row_y = [(3, q.x), (4, q.y), (5, q.z), (y_offset, 1.0)];
            add(&row_x, *x);
            add(&row_y, *y);
        }
    }
    let eigen = spread.symmetric_eigen().eigenvalues;
    let (lo, hi) = (eigen.min(), eigen.max());
    if hi.is_nan() || hi <= 0.0 || lo / hi < 1e-3 {
        return Err("the points are too flat to fix the view's rotation".into());
    }
    let solution = ata.svd(true, true).solve(&atb, 1e-12).map_err(|e| e.to_string())?;
    let fitted = Matrix3::from_fn(|r, c| solution[3 * r + c]);
    // Snap to the nearest scaled rotation: both views share one scale and one frame.
    let svd = fitted.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else { return Err("degenerate fit".into()) };
    let scale = svd.singular_values.mean();
    let mut rotation = u * v_t;
    if rotation.determinant() < 0.0 {
        return Err("the fitted map is a reflection".into());
    }
    rotation *= scale;
    let mut projection = ViewPairProjection { axes: rotation, centre, offsets: [0.0; 4], rms_px: 0.0 };
    // Offsets as mean residuals under the snapped axes, then the RMS.
    let mut sums = [0.0; 4];
    for (view, list) in matches.iter().enumerate() {
        for ((x, y), p) in list {
            let (px, py) = projection.pixel_of(view, p);
            sums[2 * view] += x - px;
            sums[2 * view + 1] += y - py;
        }
    }
    for k in 0..4 {
        projection.offsets[k] = sums[k] / matches[k / 2].len() as f64;
    }
    let mut squared = 0.0;
    for (view, list) in matches.iter().enumerate() {
        for ((x, y), p) in list {
            let (px, py) = projection.pixel_of(view, p);
            squared += (x - px).powi(2) + (y - py).powi(2);
        }
    }
    projection.rms_px = (squared / n as f64).sqrt();
    if projection.rms_px > MAX_FIT_RMS_PX {
        return Err(format!("residual {:.2} px", projection.rms_px));
    }
    Ok(projection)
}

/// One YOLO label: class index and box in pixels.
#[derive(Debug, Clone, PartialEq)]
struct Label {
    class: usize,
    bbox: BoundingBox2d,
}

fn yolo_lines(labels: &[Label], width: u32, height: u32) -> String {
    let (w, h) = (f64::from(width), f64::from(height));
    labels
        .iter()
        .map(|l| {
            let b = &l.bbox;
            format!(
                "{} {:.6} {:.6} {:.6} {:.6}\n",
                l.class,
                (b.x_min + b.x_max) / 2.0 / w,
                (b.y_min + b.y_max) / 2.0 / h,
                b.width() / w,
                b.height() / h
            )
        })
        .collect()
}

fn clip(b: &BoundingBox2d, width: u32, height: u32) -> BoundingBox2d {
    let (w, h) = (f64::from(width), f64::from(height));
    BoundingBox2d { x_min: b.x_min.clamp(0.0, w), y_min: b.y_min.clamp(0.0, h), x_max: b.x_max.clamp(0.0, w), y_max: b.y_max.clamp(0.0, h) }
}

#[derive(Debug, Serialize)]
struct CocoImage {
    id: usize,
    file_name: String,
    width: u32,
    height: u32,
}

#[derive(Debug, Serialize)]
struct CocoAnnotation {
    id: usize,
    image_id: usize,
    category_id: usize,
    bbox: [f64; 4],
    area: f64,
    iscrowd: u8,
}

#[derive(Debug, Serialize)]
struct CocoCategory {
    id: usize,
    name: String,
}

#[derive(Debug, Default, Serialize)]
struct Coco {
    images: Vec<CocoImage>,
    annotations: Vec<CocoAnnotation>,
    categories: Vec<CocoCategory>,
}

/// One YOLO dataset being written: `images/<split>/`, `labels/<split>/`, COCO per split.
struct YoloWriter {
    root: PathBuf,
    coco: BTreeMap<&'static str, Coco>,
    classes: Vec<String>,
    counts: BTreeMap<&'static str, (usize, usize)>,
}

impl YoloWriter {
    fn new(root: &Path, classes: &[String]) -> anyhow::Result<YoloWriter> {
        for split in ["train", "val"] {
            for kind in ["images", "labels"] {
                let dir = root.join(kind).join(split);
                std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
            }
        }
        Ok(YoloWriter { root: root.to_path_buf(), coco: BTreeMap::new(), classes: classes.to_vec(), counts: BTreeMap::new() })
    }

    fn add(&mut self, split: &'static str, name: &str, image: &RgbImage, labels: &[Label]) -> anyhow::Result<()> {
        let image_path = self.root.join("images").join(split).join(format!("{name}.png"));
        image.save(&image_path).with_context(|| format!("writing {}", image_path.display()))?;
        let label_path = self.root.join("labels").join(split).join(format!("{name}.txt"));
        std::fs::write(&label_path, yolo_lines(labels, image.width(), image.height()))
            .with_context(|| format!("writing {}", label_path.display()))?;
        let coco = self.coco.entry(split).or_default();
        let image_id = coco.images.len() + 1;
        coco.images.push(CocoImage { id: image_id, file_name: format!("images/{split}/{name}.png"), width: image.width(), height: image.height() });
        for l in labels {
            let id = coco.annotations.len() + 1;
            let b = &l.bbox;
            coco.annotations.push(CocoAnnotation {
                id,
                image_id,
                category_id: l.class + 1,
                bbox: [b.x_min, b.y_min, b.width(), b.height()],
                area: b.area(),
                iscrowd: 0,
            });
        }
        let count = self.counts.entry(split).or_default();
        count.0 += 1;
        count.1 += labels.len();
        Ok(())
    }

    /// Writes `data.yaml` (ultralytics), `classes.txt` and `annotations_<split>.json` (COCO, category id = index + 1).
    fn finish(mut self) -> anyhow::Result<BTreeMap<&'static str, (usize, usize)>> {
        let root = std::fs::canonicalize(&self.root).unwrap_or_else(|_| self.root.clone());
        let mut yaml = format!("# YOLO dataset written by `handover dataset`.\npath: {}\ntrain: images/train\nval: images/val\nnames:\n", root.display());
        for (i, name) in self.classes.iter().enumerate() {
            yaml.push_str(&format!("  {i}: {name}\n"));
        }
        std::fs::write(self.root.join("data.yaml"), yaml)?;
        std::fs::write(self.root.join("classes.txt"), self.classes.join("\n") + "\n")?;
        for split in ["train", "val"] {
            let mut coco = self.coco.remove(split).unwrap_or_default();
            coco.categories = self.classes.iter().enumerate().map(|(i, name)| CocoCategory { id: i + 1, name: name.clone() }).collect();
            let path = self.root.join(format!("annotations_{split}.json"));
            std::fs::write(&path, serde_json::to_string(&coco)? + "\n").with_context(|| format!("writing {}", path.display()))?;
        }
        Ok(self.counts)
    }
}

/// The simulator's class names in catalog order: the datasets' class indices.
pub fn sim_classes() -> Vec<String> {
    ObjectClass::ALL.iter().map(|c| c.name().to_string()).collect()
}

/// Runs `handover dataset sim`.
pub fn sim_dataset(args: &SimDatasetArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.scenes > 0, "--scenes must be at least 1");
    anyhow::ensure!((1..=8).contains(&args.max_objects), "--max-objects must be between 1 and 8");
    anyhow::ensure!((0.0..=0.9).contains(&args.max_occlusion), "--max-occlusion must be between 0 and 0.9");
    let classes = sim_classes();
    let index_of = |name: &str| classes.iter().position(|c| c == name);
    let mut camera = YoloWriter::new(&args.out.join("camera"), &classes)?;
    let mut views = YoloWriter::new(&args.out.join("pseudo_view"), &classes)?;
    let (mut skipped_pairs, mut pairs_total, mut fit_rms) = (0usize, 0usize, Vec::new());
    for i in 0..args.scenes {
        let seed = args.seed + i as u64;
        let split = if args.val_every > 0 && i % args.val_every == args.val_every - 1 { "val" } else { "train" };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0xda7a);
        let objects = rng.random_range(1..=args.max_objects);
        let occlusion = (objects > 1 && args.max_occlusion > 0.0).then(|| rng.random_range(0.0..=args.max_occlusion));
        let request = SceneRequest { target_occlusion: occlusion, ..SceneRequest::new(seed, objects) };
        let generated = match generate(&request) {
            Ok(g) => g,
            // An occlusion this draw of objects cannot reach: keep the scene without it.
            Err(_) => generate(&SceneRequest::new(seed, objects))?,
        };
        let rendered = render(&generated.scene, &RenderOptions { seed, ..RenderOptions::default() });
        let name = format!("scene_{seed:06}");

        // Camera image: visible 2D boxes.
        let labels: Vec<Label> = rendered
            .truth
            .objects
            .iter()
            .filter(|o| o.class != HAND_CLASS && o.visible_pixels >= args.min_visible_pixels)
            .filter_map(|o| Some(Label { class: index_of(&o.class)?, bbox: o.visible_bbox? }))
            .collect();
        camera.add(split, &name, &rendered.frame.color, &labels)?;

        // Pseudo-views: run RCV with the ground-truth detector and record what it renders.
        let mask = &rendered.instances;
        let truth_detector = GroundTruthDetector::new(mask.width, mask.height, mask.ids.clone(), object_classes(&rendered.truth))?;
        let capture = CaptureViews::new(&truth_detector);
        let config = square_views(rcv_config(None, Some(&generated.scene.camera.base_from_camera))?);
        let rcv = Rcv { image_detector: &truth_detector, view_detector: &capture, config };
        rcv.detect(&rendered.frame, None)?;
        let camera_from_base = generated.scene.camera.base_from_camera.inverse();
        let shapes: BTreeMap<u16, (usize, Vec<Point3<f64>>)> = generated
            .scene
            .objects
            .iter()
            .filter_map(|o| {
                let class = index_of(o.class.name())?;
                Some((o.id, (class, o.mesh_in_base().transformed(&camera_from_base).positions)))
            })
            .collect();
        for (k, pair) in capture.take().iter().enumerate() {
            pairs_total += 1;
            let projection = match fit_view_pair(pair, &rendered.frame) {
                Ok(p) => p,
                Err(_) => {
                    skipped_pairs += 1;
                    continue;
                }
            };
            fit_rms.push(projection.rms_px);
            for (view, captured) in pair.iter().enumerate() {
                let (width, height) = captured.image.dimensions();
                let mut pixels: BTreeMap<u16, usize> = BTreeMap::new();
                for (u, v) in captured.source_pixels.iter().flatten() {
                    *pixels.entry(mask.get(*u, *v)).or_default() += 1;
                }
                let labels: Vec<Label> = pixels
                    .iter()
                    .filter(|(_, count)| **count >= args.min_view_pixels)
                    .filter_map(|(id, count)| shapes.get(id).map(|shape| (shape, *count)))
                    .map(|((class, points), count)| {
                        (Label { class: *class, bbox: clip(&projection.project_points(view, points), width, height) }, count)
                    })
                    .filter(|(l, count)| {
                        l.bbox.width() >= 2.0 && l.bbox.height() >= 2.0 && *count as f64 >= args.min_view_fill * l.bbox.area()
                    })
                    .map(|(l, _)| l)
                    .collect();
                let kind = if view == 0 { "front" } else { "side" };
                views.add(split, &format!("{name}_{k:03}_{kind}"), &captured.image, &labels)?;
            }
        }
        if (i + 1) % 20 == 0 || i + 1 == args.scenes {
            eprintln!("dataset: {}/{} scenes", i + 1, args.scenes);
        }
    }
    let camera_counts = camera.finish()?;
    let view_counts = views.finish()?;
    std::fs::write(args.out.join("classes.txt"), classes.join("\n") + "\n")?;
    fit_rms.sort_by(f64::total_cmp);
    let median_rms = fit_rms.get(fit_rms.len() / 2).copied().unwrap_or(f64::NAN);
    for (what, counts) in [("camera", &camera_counts), ("pseudo_view", &view_counts)] {
        for (split, (images, labels)) in counts {
            println!("{what:<12} {split:<5} {images:>6} images {labels:>7} boxes");
        }
    }
    println!(
        "pseudo-view pairs: {pairs_total} rendered by RCV, {skipped_pairs} skipped (projection not recoverable); median fit residual {median_rms:.2} px"
    );
    println!("wrote {}", args.out.display());
    Ok(())
}

/// A camera-image detector that returns fixed boxes (the labels of a recorded frame).
struct FixedDetections(Vec<Detection2d>);

impl Detector2d for FixedDetections {
    fn detect(&self, _: &DetectorImage<'_>) -> Result<Vec<Detection2d>, DetectorError> {
        Ok(self.0.clone())
    }

    fn name(&self) -> String {
        "labels".into()
    }
}

/// A view detector that sees nothing: RCV then stops after rendering step 0.
struct NoViewDetections;

impl Detector2d for NoViewDetections {
    fn detect(&self, _: &DetectorImage<'_>) -> Result<Vec<Detection2d>, DetectorError> {
        Ok(Vec::new())
    }

    fn name(&self) -> String {
        "none".into()
    }
}

/// Reads a YOLO label file (`class cx cy w h`, normalised) into pixel boxes.
fn read_yolo_labels(path: &Path, classes: &[String], width: u32, height: u32) -> anyhow::Result<Vec<Detection2d>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let (w, h) = (f64::from(width), f64::from(height));
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.is_empty() {
            continue;
        }
        let bad = || format!("{}:{}: expected `class cx cy w h` (normalised), found {line:?}", path.display(), n + 1);
        if fields.len() < 5 {
            bail!(bad());
        }
        let class: usize = fields[0].parse().with_context(bad)?;
        let name = classes.get(class).with_context(|| format!("{}:{}: class {class} is not in the class list ({} classes)", path.display(), n + 1, classes.len()))?;
        let v: Vec<f64> = fields[1..5].iter().map(|s| s.parse::<f64>()).collect::<Result<_, _>>().with_context(bad)?;
        out.push(Detection2d {
            class: name.clone(),
            score: 1.0,
            bbox: BoundingBox2d { x_min: (v[0] - v[2] / 2.0) * w, y_min: (v[1] - v[3] / 2.0) * h, x_max: (v[0] + v[2] / 2.0) * w, y_max: (v[1] + v[3] / 2.0) * h },
        });
    }
    Ok(out)
}

#[derive(Debug, Serialize)]
struct ViewRecord {
    image: String,
    frame: String,
    view: &'static str,
    pair: usize,
}

/// RCV's configuration with square pseudo-views, for training data: a YOLO
/// trainer enlarges a smaller image to its input size, which would teach the
/// model a scale RCV never shows it. RCV cuts its views from these squares at
/// the same scale (`PseudoViewConfig::crop_multiple`), so a model trained on
/// them sees the same pixels at inference.
fn square_views(mut config: RcvConfig) -> RcvConfig {
    config.pseudo_view.crop_multiple = None;
    config
}

/// Runs `handover dataset pseudo-views`.
pub fn pseudo_views(args: &PseudoViewsArgs) -> anyhow::Result<()> {
    let classes_path = args.classes.clone().unwrap_or_else(|| args.labels.join("classes.txt"));
    let classes: Vec<String> = std::fs::read_to_string(&classes_path)
        .with_context(|| format!("reading the class list {} (give one with --classes)", classes_path.display()))?
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .map(String::from)
        .collect();
    anyhow::ensure!(!classes.is_empty(), "{} names no classes", classes_path.display());
    let view_model = match &args.view_detector {
        // Views are cut to their points at the model's scale: never enlarged.
        Some(path) => Some(OnnxDetector::load(path, OnnxDetectorConfig { scale_up: false, ..OnnxDetectorConfig::default() })?),
        None => None,
    };
    let class_index = |name: &str| classes.iter().position(|c| c == name);
    if let Some(model) = &view_model {
        for name in model.classes() {
            anyhow::ensure!(class_index(name).is_some(), "the view model's class {name:?} is not in {}", classes_path.display());
        }
    }
    let mut frames: Vec<PathBuf> = std::fs::read_dir(&args.frames)
        .with_context(|| format!("reading {}", args.frames.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("depth.png").is_file())
        .collect();
    frames.sort();
    anyhow::ensure!(!frames.is_empty(), "{} holds no frame folders", args.frames.display());
    let (images_dir, labels_dir) = (args.out.join("images"), args.out.join("labels"));
    for dir in [&images_dir, &labels_dir] {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let mut records = Vec::new();
    let mut unlabelled = 0;
    for dir in &frames {
        let name = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let label_path = args.labels.join(format!("{name}.txt"));
        if !label_path.is_file() {
            unlabelled += 1;
            continue;
        }
        let folder = read_frame_folder(dir)?;
        let (w, h) = folder.frame.color.dimensions();
        let boxes = FixedDetections(read_yolo_labels(&label_path, &classes, w, h)?);
        let inner: &dyn Detector2d = match &view_model {
            Some(model) => model,
            None => &NoViewDetections,
        };
        let capture = CaptureViews::new(inner);
        let config = square_views(rcv_config(None, folder.base_from_camera.as_ref())?);
        let rcv = Rcv { image_detector: &boxes, view_detector: &capture, config };
        rcv.detect(&folder.frame, None)?;
        for (k, pair) in capture.take().iter().enumerate() {
            for (view, captured) in pair.iter().enumerate() {
                let kind = if view == 0 { "front" } else { "side" };
                let file = format!("{name}_{k:03}_{kind}");
                captured.image.save(images_dir.join(format!("{file}.png"))).with_context(|| format!("writing {file}.png"))?;
                let pre: Vec<Label> =
                    captured.detections.iter().filter_map(|d| Some(Label { class: class_index(&d.class)?, bbox: d.bbox })).collect();
                std::fs::write(labels_dir.join(format!("{file}.txt")), yolo_lines(&pre, captured.image.width(), captured.image.height()))?;
                records.push(ViewRecord { image: format!("images/{file}.png"), frame: dir.display().to_string(), view: kind, pair: k });
            }
        }
    }
    std::fs::write(args.out.join("classes.txt"), classes.join("\n") + "\n")?;
    std::fs::write(args.out.join("views.json"), serde_json::to_string_pretty(&records)? + "\n")?;
    println!(
        "wrote {} pseudo-view images from {} frames to {} ({} frames had no label file){}",
        records.len(),
        frames.len() - unlabelled,
        args.out.display(),
        unlabelled,
        if view_model.is_some() { "; labels/ holds the view model's detections to correct" } else { "; label them (labels/ is empty)" }
    );
    Ok(())
}

#[derive(Debug, Serialize)]
struct Eval2dReport {
    model: String,
    images: usize,
    boxes: usize,
    map50: f64,
    per_class_ap50: BTreeMap<String, f64>,
    batch: usize,
    median_ms_per_batch: f64,
    mean_ms_per_image: f64,
}

/// Runs `handover dataset eval2d`.
pub fn eval_2d(args: &Eval2dArgs) -> anyhow::Result<()> {
    use handover_core::evaluation::average_precision::{ScoredMatch, average_precision};
    let classes: Vec<String> = std::fs::read_to_string(args.dataset.join("classes.txt"))
        .with_context(|| format!("reading {}", args.dataset.join("classes.txt").display()))?
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .map(String::from)
        .collect();
    // Never enlarging is right for both kinds of data: camera frames are larger
    // than the model's input, pseudo-views are cut at its scale.
    let config = OnnxDetectorConfig {
        score_threshold: args.score_threshold,
        max_detections: 300,
        expected_classes: Some(classes.clone()),
        scale_up: false,
        ..OnnxDetectorConfig::default()
    };
    let detector = OnnxDetector::load(&args.model, config)?;
    let image_dir = args.dataset.join("images").join(&args.split);
    let mut images: Vec<PathBuf> = std::fs::read_dir(&image_dir)
        .with_context(|| format!("reading {}", image_dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    images.sort();
    anyhow::ensure!(!images.is_empty(), "{} holds no images", image_dir.display());
    let mut truths: Vec<Vec<Detection2d>> = Vec::new();
    let mut found: Vec<Vec<Detection2d>> = Vec::new();
    let mut batch_ms = Vec::new();
    for chunk in images.chunks(args.batch.max(1)) {
        let loaded: Vec<RgbImage> = chunk
            .iter()
            .map(|p| image::open(p).map(|i| i.to_rgb8()).with_context(|| format!("reading {}", p.display())))
            .collect::<anyhow::Result<_>>()?;
        for (path, image) in chunk.iter().zip(&loaded) {
            let label = args.dataset.join("labels").join(&args.split).join(path.with_extension("txt").file_name().unwrap_or_default());
            truths.push(if label.is_file() { read_yolo_labels(&label, &classes, image.width(), image.height())? } else { Vec::new() });
        }
        let inputs: Vec<DetectorImage<'_>> = loaded.iter().map(DetectorImage::plain).collect();
        let start = std::time::Instant::now();
        found.extend(detector.detect_batch(&inputs)?);
        batch_ms.push(start.elapsed().as_secs_f64() * 1000.0);
    }
    let mut per_class = BTreeMap::new();
    for class in &classes {
        let counts: Vec<usize> = truths.iter().map(|t| t.iter().filter(|d| &d.class == class).count()).collect();
        if counts.iter().sum::<usize>() == 0 {
            continue;
        }
        let matches: Vec<ScoredMatch> = found
            .iter()
            .enumerate()
            .flat_map(|(image, ds)| {
                let truth: Vec<&Detection2d> = truths[image].iter().filter(|d| &d.class == class).collect();
                ds.iter().filter(|d| &d.class == class).map(move |d| ScoredMatch {
                    image,
                    score: d.score,
                    ious: truth.iter().enumerate().map(|(g, t)| (g, d.bbox.iou(&t.bbox))).collect(),
                })
            })
            .collect();
        per_class.insert(class.clone(), average_precision(&matches, &counts, 0.5).average_precision);
    }
    let map50 = per_class.values().sum::<f64>() / per_class.len().max(1) as f64;
    let total_ms: f64 = batch_ms.iter().sum();
    batch_ms.sort_by(f64::total_cmp);
    let report = Eval2dReport {
        model: detector.name(),
        images: images.len(),
        boxes: truths.iter().map(Vec::len).sum(),
        map50,
        per_class_ap50: per_class,
        batch: args.batch.max(1),
        median_ms_per_batch: batch_ms[batch_ms.len() / 2],
        mean_ms_per_image: total_ms / images.len() as f64,
    };
    println!(
        "{}: {} images, {} boxes: mAP@0.5 {:.3}; {:.2} ms per image (median {:.2} ms per batch of {})",
        report.model, report.images, report.boxes, report.map50, report.mean_ms_per_image, report.median_ms_per_batch, report.batch
    );
    for (class, ap) in &report.per_class_ap50 {
        println!("  {class:<15} AP@0.5 {ap:.3}");
    }
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&report)? + "\n").with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use handover_core::rcv::pseudo_view::{PseudoViewConfig, ViewPoint, render_pseudo_views};
    use handover_core::{CameraIntrinsics, DepthImage, OrientedBox3};
    use nalgebra::{Isometry3, Rotation3, Translation3, UnitQuaternion};

    /// A frame of points on a box's surface, and its pseudo-views rendered in a known frame.
    fn known_views() -> (RgbdFrame, [CapturedView; 2], Isometry3<f64>, [handover_core::rcv::pseudo_view::PseudoView; 2]) {
        let k = CameraIntrinsics::azure_kinect_like(320, 240);
        let truth = OrientedBox3 { center: Point3::new(0.0, 0.0, 0.7), size: Vector3::new(0.12, 0.08, 0.1), rotation: Rotation3::from_euler_angles(0.4, 0.6, 0.3) };
        let mut depth = DepthImage::missing(320, 240);
        let mut points = Vec::new();
        for v in 0..240 {
            for u in 0..320 {
                // Ray-box intersection by marching (coarse but exact enough for a test).
                let ray = k.unproject(u, v, 1.0).coords;
                let mut t = 0.5;
                while t < 0.9 {
                    if truth.contains(&Point3::from(ray * t)) {
                        depth.set(u, v, t as f32);
                        points.push((u, v, Point3::from(ray * t)));
                        break;
                    }
                    t += 0.0005;
                }
            }
        }
        let frame = RgbdFrame { color: RgbImage::new(320, 240), depth_m: depth, intrinsics: k, stamp: 0.0 };
        let camera_from_frame = Isometry3::from_parts(Translation3::new(0.01, -0.02, 0.7), UnitQuaternion::from_euler_angles(0.2, -0.5, 0.9));
        let view_points: Vec<ViewPoint> = points
            .iter()
            .map(|(u, v, _)| {
                let p = k.unproject(*u, *v, f64::from(frame.depth_m.get(*u, *v)));
                ViewPoint { position: camera_from_frame.inverse() * p, color: [200, 100, 50], pixel: (*u, *v), footprint_m: p.z / k.fx }
            })
            .collect();
        let views = render_pseudo_views(&view_points, &PseudoViewConfig::default()).expect("views");
        let captured = views.clone().map(|v| CapturedView { image: v.image, source_pixels: v.source_pixels, detections: Vec::new() });
        (frame, captured, camera_from_frame, views)
    }

    #[test]
    fn the_projection_of_a_view_pair_is_recovered_from_its_pixels() {
        let (frame, captured, camera_from_frame, views) = known_views();
        let fit = fit_view_pair(&captured, &frame).expect("fits");
        assert!(fit.rms_px < 1.5, "rms {}", fit.rms_px);
        // Compare with the renderer's own mapping on points off the visible surface too.
        for p in [Point3::new(0.05, 0.03, 0.75), Point3::new(-0.04, 0.0, 0.66), Point3::new(0.0, -0.05, 0.7)] {
            let q = camera_from_frame.inverse() * p;
            for (view, v) in views.iter().enumerate() {
                let (h, vert, _) = v.kind.axes();
                let truth = v.to_pixel(q[h], q[vert]);
                let got = fit.pixel_of(view, &p);
                assert!((truth.0 - got.0).abs() < 1.0 && (truth.1 - got.1).abs() < 1.0, "view {view}: {truth:?} vs {got:?}");
            }
        }
    }

    #[test]
    fn a_round_objects_view_label_is_its_silhouette_whatever_the_boxs_yaw() {
        // The ground-truth box of a fruit can have any yaw about the fruit's axis;
        // the label must not change with it (the image does not), and must be the
        // fruit's width, not the width of its box's projected corners.
        let (frame, captured, _, _) = known_views();
        let fit = fit_view_pair(&captured, &frame).expect("fits");
        let size = Vector3::new(0.08, 0.08, 0.075);
        let label_at = |yaw: f64| {
            let tilt = UnitQuaternion::from_euler_angles(-1.2, 0.0, 0.0);
            let pose = Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.7), tilt * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw));
            let points = ObjectClass::Apple.mesh(&size, [200, 30, 40]).transformed(&pose).positions;
            let corners = OrientedBox3 { center: Point3::new(0.0, 0.0, 0.7), size, rotation: pose.rotation.to_rotation_matrix() }.corners();
            (fit.project_points(0, &points), fit.project_points(0, &corners))
        };
        let (square, square_corners) = label_at(0.0);
        let (diagonal, diagonal_corners) = label_at(std::f64::consts::FRAC_PI_4);
        for (a, b) in [(square.x_min, diagonal.x_min), (square.x_max, diagonal.x_max), (square.y_min, diagonal.y_min), (square.y_max, diagonal.y_max)] {
            assert!((a - b).abs() < 1.0, "the label moved with the yaw: {square:?} vs {diagonal:?}");
        }
        // The corners' projection grows with the yaw; the silhouette stays inside it.
        let grown = diagonal_corners.area() / square_corners.area();
        assert!(grown > 1.1, "corner boxes {square_corners:?} and {diagonal_corners:?}");
        assert!(diagonal.area() < 0.85 * diagonal_corners.area(), "{diagonal:?} vs {diagonal_corners:?}");
    }

    #[test]
    fn yolo_labels_round_trip_through_pixels() {
        let labels = [Label { class: 3, bbox: BoundingBox2d { x_min: 10.0, y_min: 20.0, x_max: 50.0, y_max: 40.0 } }];
        let text = yolo_lines(&labels, 100, 80);
        assert_eq!(text, "3 0.300000 0.375000 0.400000 0.250000\n");
        let dir = std::env::temp_dir().join(format!("handover-yolo-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("f.txt");
        std::fs::write(&path, &text).expect("write");
        let classes: Vec<String> = ["a", "b", "c", "mug"].iter().map(|s| s.to_string()).collect();
        let back = read_yolo_labels(&path, &classes, 100, 80).expect("reads");
        assert_eq!(back[0].class, "mug");
        assert!((back[0].bbox.x_min - 10.0).abs() < 1e-9 && (back[0].bbox.y_max - 40.0).abs() < 1e-9);
        std::fs::write(&path, "7 0.5 0.5 0.1 0.1\n").expect("write");
        let e = read_yolo_labels(&path, &classes, 100, 80).expect_err("unknown class");
        assert!(e.to_string().contains("class 7 is not in the class list"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn sim_dataset_writes_yolo_and_coco_for_both_detectors() {
        let out = tempfile::tempdir().expect("temp dir");
        let args = SimDatasetArgs {
            scenes: 2,
            seed: 20_000,
            val_every: 2,
            max_objects: 4,
            max_occlusion: 0.3,
            min_visible_pixels: 50,
            min_view_pixels: 20,
            min_view_fill: 0.05,
            out: out.path().to_path_buf(),
        };
        sim_dataset(&args).expect("writes");
        let mut counts = BTreeMap::new();
        for (kind, min_images) in [("camera", 1), ("pseudo_view", 2)] {
            let root = out.path().join(kind);
            assert!(root.join("data.yaml").is_file() && root.join("classes.txt").is_file(), "{kind}");
            for split in ["train", "val"] {
                let images: Vec<PathBuf> = std::fs::read_dir(root.join("images").join(split)).expect("images").map(|e| e.expect("entry").path()).collect();
                assert!(images.len() >= min_images, "{kind}/{split}: {} images", images.len());
                let mut lines = 0;
                for image in &images {
                    let label = root.join("labels").join(split).join(image.with_extension("txt").file_name().expect("name"));
                    for line in std::fs::read_to_string(&label).expect("label file for every image").lines() {
                        let v: Vec<f64> = line.split_whitespace().map(|f| f.parse().expect("number")).collect();
                        assert_eq!(v.len(), 5, "{line}");
                        assert!(v[0] < 22.0 && v[1..].iter().all(|x| (0.0..=1.0).contains(x)), "{line}");
                        lines += 1;
                    }
                }
                let coco: serde_json::Value =
                    serde_json::from_str(&std::fs::read_to_string(root.join(format!("annotations_{split}.json"))).expect("coco")).expect("json");
                assert_eq!(coco["images"].as_array().map(Vec::len), Some(images.len()));
                assert_eq!(coco["annotations"].as_array().map(Vec::len), Some(lines));
                assert_eq!(coco["categories"].as_array().map(Vec::len), Some(22));
                let (all_images, all_lines) = counts.entry(kind).or_insert((0, 0));
                *all_images += images.len();
                *all_lines += lines;
            }
        }
        // Every labelled object is refined for at least one step past step 0,
        // each step a front and a side view, all of them captured (RCV batches
        // the views of all objects of a step together).
        assert!(counts["pseudo_view"].0 >= 4 * counts["camera"].1, "{counts:?}");
    }

    #[test]
    fn the_shipped_models_run_rcv_end_to_end() {
        use super::super::detect::{DetectorChoice, load_frame};
        use robot_io::sim::scene_folder::write_scene_folder;
        if let Err(e) = handover_core::onnx_detector::resolve_library_path(None) {
            panic!("this test needs ONNX Runtime: run scripts/setup.sh first ({e})");
        }
        let dir = tempfile::tempdir().expect("temp dir");
        // As `handover sim scene --seed 4 --objects 1 --classes large_cylinder` makes it.
        let request = SceneRequest { classes: vec![ObjectClass::LargeCylinder], ..SceneRequest::new(4, 1) };
        let generated = generate(&request).expect("scene");
        let rendered = render(&generated.scene, &RenderOptions { seed: 4, ..RenderOptions::default() });
        write_scene_folder(dir.path(), &generated.scene, &rendered).expect("writes");
        let loaded = load_frame(dir.path(), DetectorChoice::Onnx).expect("the shipped models load");
        assert_eq!(loaded.detector.name(), "camera.int8.onnx + pseudo_view.int8.onnx");
        let config = rcv_config(None, loaded.base_from_camera.as_ref()).expect("config");
        let rcv = Rcv { image_detector: loaded.detector.as_ref(), view_detector: loaded.detector.as_ref(), config };
        let out = rcv.detect(&loaded.frame, None).expect("runs");
        // The shipped models find this cylinder and RCV converges on it (a retrained model
        // may need another scene: models/README.md gives each class's accuracy).
        let truth = rendered.truth.objects[0].box_in_camera.to_box().expect("box");
        let found = out.detections.iter().find(|d| d.class == "large_cylinder").expect("the cylinder is detected");
        let iou = handover_core::geometry::iou_3d(&found.box_in_camera, &truth);
        eprintln!("score {:.2}, converged {} after {} steps, 3D IoU {iou:.3}", found.score, found.converged, found.steps);
        assert!(found.converged, "{:?}", found.reason);
        assert!(iou > 0.5, "3D IoU {iou}");
        assert!(out.timings.image_detector_ms > 0.0 && out.timings.view_detector_ms > 0.0);
    }
}

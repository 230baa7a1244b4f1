//! Step 2 of RCV (thesis 5.2.3, SPEC 1.2): the recursion that turns one
//! frustum into one or more fully oriented 3D boxes, and the detector that runs
//! it over a frame (step 1, 5.2.2) and merges the results with 3D NMS (step 3).
//!
//! Per step n, with points `P_n` and frame `F_n`: choose projection axes,
//! express the points in the frame (centred at their centroid), render the
//! front and side pseudo-views, detect in both, build the cross-view box, keep
//! the points inside it, and stop on one of the three criteria (axes stable,
//! box stable, step budget). The frames form a chain
//! `camera_from_frame_n = camera_from_frame_{n-1} * frame_{n-1}_from_frame_n`
//! (Eq. 5.1), which maps each step's box back to the camera frame.

use super::cross_view::{cross_view_box, range_overlap, vertical_range_of};
use super::frustum::frustum_points;
use super::normals::estimate_sampled_normals_on_threads;
use super::projection_axes::{AxisMethod, AxisParams, axis_change_deg, projection_axes};
use super::pseudo_view::{PseudoView, PseudoViewConfig, ViewPoint, render_pseudo_views};
use crate::detector2d::{Detection2d, Detector2d, DetectorError, DetectorImage};
use crate::frame::ColoredPoint;
use crate::geometry::box_nms::nms_3d_per_class;
use crate::{BoundingBox2d, OrientedBox3, RgbdFrame};
use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Every threshold of RCV. Defaults are justified in the issue notes by
/// measurement on held-out simulated scenes (`handover eval detect`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RcvConfig {
    /// Pseudo-view image size and margin.
    pub pseudo_view: PseudoViewConfig,
    /// How projection axes are chosen after step 0 (step 0 always uses the camera axes).
    pub axis_method: AxisMethod,
    /// Most recursion steps (criterion 3).
    pub max_steps: usize,
    /// Axes that turn by less than this between steps have converged (criterion 1), degrees.
    pub axis_tolerance_deg: f64,
    /// Boxes whose centre and edges change by less than this have converged (criterion 2), metres.
    pub box_tolerance_m: f64,
    /// **(decision)** Check criterion 1 as soon as a step's axes are known,
    /// before its pseudo-views are rendered: axes within `axis_tolerance_deg`
    /// of the previous step's end the recursion with the previous step's box,
    /// since views in (nearly) the same frame would only repeat it. Thesis
    /// 5.2.3 names the criterion, not when it is checked; `false` checks it
    /// after the views, as the first implementation did (one more view batch
    /// per object, most objects' last). Chosen on tuning scenes, see `models/README.md`.
    pub axes_checked_before_views: bool,
    /// Normal estimation and clustering for the projection axes.
    pub axes: AxisParams,
    /// Most points used per frustum (a deterministic even subsample beyond it).
    pub max_points: usize,
    /// Fewest points for a box; fewer and the object is reported as not converged.
    pub min_points: usize,
    /// Points within this distance outside a box still belong to it, metres.
    pub segmentation_margin_m: f64,
    /// 3D IoU above which a lower-scored box of the same class is suppressed.
    pub nms_iou: f64,
    /// Camera-image detections below this score are ignored.
    pub min_score: f64,
    /// **(decision, beyond the thesis)** When a class is asked for and no
    /// camera-image detection of it reaches `min_score`, the image is scored
    /// for that class alone ([`Detector2d::detect_class`]) and its detections
    /// down to this score are taken: a request names what the user knows is
    /// there, and an object half hidden behind another scores low, often
    /// lower than for a look-alike class. Chosen on `sim grasp-trials
    /// --occlusion 0.5` (seeds 4000-4099): of the 16 targets the camera model
    /// missed, 0.1 found 6 and 0.05 found 11 (one of them 17 cm off, on a
    /// neighbour). The price: asked for a class absent from the scene (716
    /// requests on held-out scenes 60000-60039), 0.05 finds something 20
    /// times (2.8%), 0.1 9 times (1.3%); the service says when it fetches
    /// an object it is not sure of. Above 1 it finds nothing more.
    pub min_requested_score: f64,
    /// **(decision, beyond the thesis)** The last resort for a requested
    /// class none of whose camera detections reaches `min_requested_score`:
    /// its best detection down to this score, unless a confident detection
    /// of another class explains the same pixels (`explaining_score`,
    /// `explained_iou`). A look-alike asked for by a wrong name scores low on
    /// an object the camera model names confidently as what it is; a target
    /// half hidden scores low where nothing else is named. On `sim
    /// grasp-trials --occlusion 0.5` (seeds 4000-4099) the 5 targets not
    /// found at 0.05 score about 0.01 to 0.05 as themselves, and each is the best
    /// of its class in its image; 0.005 finds all 5. The price, on requests
    /// for classes absent from the 200 held-out scenes of `handover eval
    /// detect` (3,524 requests): 98 more false finds (2.8%) beside the 107
    /// (3.0%) at `min_requested_score`. The service says when it fetches
    /// such an object. At `min_requested_score` or above, the last resort is
    /// off. See `models/README.md` for the variants measured.
    pub min_unexplained_requested_score: f64,
    /// A camera detection of another class scoring at least this explains
    /// the pixels of a low-scored requested one it overlaps by
    /// `explained_iou` (see `min_unexplained_requested_score`). 0.8 found
    /// one more half-hidden target (a medicine box the model names a pill
    /// bottle at 0.63) and 74 more false finds; 0.25 (RCV's `min_score`) one
    /// fewer (a jar named a pill bottle at 0.30) and 34 fewer false finds.
    pub explaining_score: f64,
    /// 2D IoU from which a confident detection of another class explains a
    /// low-scored requested one (see `min_unexplained_requested_score`): the
    /// half-hidden targets' boxes overlap their occluders' by 0.07 to 0.2.
    pub explained_iou: f64,
    /// **(decision)** When a pseudo-view shows no object of the frustum's class,
    /// take its detections of any class instead: the points were chosen by the
    /// camera detection, so the object in view is most likely that one, misnamed
    /// by the pseudo-view model. The box keeps the camera detection's class.
    /// SPEC 1.2d keeps only the frustum's label (`false`); with the shipped
    /// models that gave mAP 0.824 at 3D IoU 0.25 on the 40 tuning scenes of
    /// `handover eval detect`, the fallback 0.902 (convergence 87% to 98%).
    pub view_class_fallback: bool,
    /// Gravity in the camera frame (`+y` for a level camera), used to pick the
    /// vertical projection axis; `None` lets the axis method decide.
    pub gravity_in_camera: Option<Vector3<f64>>,
    /// Threads for the geometry of the hypotheses that run in step (normals,
    /// axes, rendering, boxes); the view detector still gets one batch per step.
    /// The result does not depend on it.
    pub threads: usize,
}

impl Default for RcvConfig {
    fn default() -> Self {
        RcvConfig {
            pseudo_view: PseudoViewConfig::default(),
            axis_method: AxisMethod::NormalClusters,
            max_steps: 4,
            axis_tolerance_deg: 2.0,
            box_tolerance_m: 0.003,
            axes_checked_before_views: true,
            axes: AxisParams { normal_neighbours: 16, ..AxisParams::default() },
            max_points: 2500,
            min_points: 20,
            segmentation_margin_m: 0.015,
            nms_iou: 0.3,
            min_score: 0.25,
            min_requested_score: 0.05,
            min_unexplained_requested_score: 0.005,
            explaining_score: 0.5,
            explained_iou: 0.3,
            view_class_fallback: true,
            gravity_in_camera: None,
            threads: 1,
        }
    }
}

/// One object found by RCV.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Detection3d {
    /// Class from the 2D detector.
    pub class: String,
    /// Score from the camera-image detector.
    pub score: f64,
    /// The fully oriented box in the camera frame.
    pub box_in_camera: OrientedBox3,
    /// The camera-image box it came from.
    pub image_box: BoundingBox2d,
    /// Whether one of the convergence criteria was met.
    pub converged: bool,
    /// Why not, when it did not converge.
    pub reason: Option<String>,
    /// Recursion steps run.
    pub steps: usize,
    /// Camera pixels of the object's segmented points.
    #[serde(skip)]
    pub pixels: Vec<(u32, u32)>,
}

/// Time spent per stage, milliseconds, summed over all frustums of a call (and
/// over threads when [`RcvConfig::threads`] is above 1: then the stages add up
/// to more than the call's wall time).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StageTimings {
    /// Camera-image detector.
    pub image_detector_ms: f64,
    /// Frustum extraction.
    pub frustum_ms: f64,
    /// Normals and projection axes.
    pub axes_ms: f64,
    /// Pseudo-view rendering.
    pub pseudo_view_ms: f64,
    /// Pseudo-view detector.
    pub view_detector_ms: f64,
    /// Cross-view boxes, segmentation, convergence, NMS.
    pub boxes_ms: f64,
}

impl StageTimings {
    /// Adds another set of timings (another thread's) to these.
    pub fn add(&mut self, other: &StageTimings) {
        self.image_detector_ms += other.image_detector_ms;
        self.frustum_ms += other.frustum_ms;
        self.axes_ms += other.axes_ms;
        self.pseudo_view_ms += other.pseudo_view_ms;
        self.view_detector_ms += other.view_detector_ms;
        self.boxes_ms += other.boxes_ms;
    }
}

/// RCV's result for a frame.
#[derive(Debug, Clone, Default)]
pub struct RcvOutput {
    /// Boxes after 3D NMS, best score first.
    pub detections: Vec<Detection3d>,
    /// Where the time went.
    pub timings: StageTimings,
}

/// RCV with its two 2D detectors (5.3.2: one for camera images, one for pseudo-views).
pub struct Rcv<'d> {
    /// Detector for camera images.
    pub image_detector: &'d dyn Detector2d,
    /// Detector for pseudo-view images.
    pub view_detector: &'d dyn Detector2d,
    /// Thresholds.
    pub config: RcvConfig,
}

/// Steps (step 0 in the camera axes included) before a convergence criterion
/// may end a hypothesis: step 1 is the first in axes from the normals, so the
/// first comparison that means anything is step 2's against step 1's.
const MIN_STEPS_BEFORE_CONVERGENCE: usize = 2;

/// How far the projection axes turned between two frames of the chain, degrees.
fn axes_turn_deg(previous: &Isometry3<f64>, next: &Isometry3<f64>) -> f64 {
    axis_change_deg(&previous.rotation.to_rotation_matrix(), &next.rotation.to_rotation_matrix())
}

fn ms_since(start: Instant) -> f64 {
    start.elapsed().as_secs_f64() * 1000.0
}

/// A hypothesis being refined: its frame chain and its current points.
struct Track {
    camera_from_frame: Isometry3<f64>,
    points: Vec<ColoredPoint>,
    /// Normals of `points` in the camera frame, estimated once on the first
    /// segmented set (a subset keeps its points' normals).
    normals: Option<Vec<Vector3<f64>>>,
    box_in_camera: Option<OrientedBox3>,
}

/// A hypothesis between two recursion steps.
enum Stage {
    /// Step 0 of one frustum (camera axes); its views may show several objects of the class.
    Frustum { points: Vec<ColoredPoint> },
    /// Steps 1.. of one object of a frustum; `steps` is the number already run.
    Refining { track: Box<Track>, steps: usize },
}

/// A hypothesis and where its result goes.
struct Hypothesis<'a> {
    /// The camera detection's index and the object's rank in its frustum: the
    /// results come out in this order, as if the frustums ran one after another.
    key: (usize, usize),
    detection: &'a Detection2d,
    stage: Stage,
}

/// A hypothesis whose views for the next step are rendered, waiting for the view detector.
struct Rendered<'a> {
    hypothesis: Hypothesis<'a>,
    camera_from_next: Isometry3<f64>,
    front: PseudoView,
    side: PseudoView,
}

/// A hypothesis with its next views rendered, or its result.
enum Rendering<'a> {
    Views(Rendered<'a>),
    Done((usize, usize), Detection3d),
}

/// What one step of a hypothesis leads to.
enum Outcome<'a> {
    Done((usize, usize), Box<Detection3d>),
    Next(Hypothesis<'a>),
}

/// A detection that RCV could not turn into a converged box, with the reason.
fn not_converged(detection: &Detection2d, reason: String, box_in_camera: OrientedBox3, steps: usize, pixels: Vec<(u32, u32)>) -> Detection3d {
    Detection3d {
        class: detection.class.clone(),
        score: detection.score,
        box_in_camera,
        image_box: detection.bbox,
        converged: false,
        reason: Some(reason),
        steps,
        pixels,
    }
}

/// The result of a track: its last box and points.
fn track_result(detection: &Detection2d, track: &Track, converged: bool, reason: Option<String>, steps: usize) -> Detection3d {
    Detection3d {
        class: detection.class.clone(),
        score: detection.score,
        box_in_camera: track.box_in_camera.unwrap_or_else(empty_box),
        image_box: detection.bbox,
        converged,
        reason,
        steps,
        pixels: track.points.iter().map(|p| p.pixel).collect(),
    }
}

/// The coarse box of points, or an empty one.
fn coarse_or_empty(points: &[ColoredPoint]) -> OrientedBox3 {
    coarse_box(points).unwrap_or_else(empty_box)
}

impl Rcv<'_> {
    /// Detects every object (`target` = `None`) or only objects of class
    /// `target` (mode 2), the target's camera detections down to
    /// `min_requested_score` where none reaches `min_score`, or its last
    /// resort below that ([`Rcv::requested_image_detections`]).
    pub fn detect(&self, frame: &RgbdFrame, target: Option<&str>) -> Result<RcvOutput, DetectorError> {
        self.detect_filtered(frame, target, target)
    }

    /// Detects every object, as [`Rcv::detect`] with no target, and a
    /// `requested` class none of whose camera detections reaches `min_score`
    /// as [`Rcv::requested_image_detections`] finds it: the scene as a grasp
    /// for that class needs it, its other objects included (the collision checks).
    pub fn detect_for_request(&self, frame: &RgbdFrame, requested: Option<&str>) -> Result<RcvOutput, DetectorError> {
        self.detect_filtered(frame, None, requested)
    }

    fn detect_filtered(&self, frame: &RgbdFrame, target: Option<&str>, requested: Option<&str>) -> Result<RcvOutput, DetectorError> {
        frame.validate().map_err(DetectorError::Input)?;
        let mut timings = StageTimings::default();
        let start = Instant::now();
        let image = DetectorImage::plain(&frame.color);
        let all_detections = self.image_detector.detect(&image)?;
        timings.image_detector_ms += ms_since(start);
        let mut image_detections: Vec<Detection2d> = all_detections
            .iter()
            .filter(|d| target.is_none_or(|t| d.class == t) && d.score >= self.config.min_score)
            .cloned()
            .collect();
        // A requested class not seen with confidence: the image again, scored for that class alone.
        if let Some(requested) = requested.filter(|r| !image_detections.iter().any(|d| d.class == *r)) {
            let start = Instant::now();
            let found = self.requested_image_detections(&image, requested, &all_detections)?;
            timings.image_detector_ms += ms_since(start);
            image_detections.extend(found);
        }
        image_detections.sort_by(|a, b| b.score.total_cmp(&a.score));

        let detections = self.detect_in_frustums(frame, &image_detections, &mut timings)?;
        let start = Instant::now();
        let scored: Vec<(OrientedBox3, f64)> = detections.iter().map(|d| (d.box_in_camera, d.score)).collect();
        let classes: Vec<&str> = detections.iter().map(|d| d.class.as_str()).collect();
        let keep = nms_3d_per_class(&scored, &classes, self.config.nms_iou);
        let mut kept: Vec<Detection3d> = keep.into_iter().map(|i| detections[i].clone()).collect();
        kept.sort_by(|a, b| b.score.total_cmp(&a.score));
        timings.boxes_ms += ms_since(start);
        Ok(RcvOutput { detections: kept, timings })
    }

    /// The camera-image detections of a `requested` class that none of
    /// `camera_detections` (the image's detections of every class) names with
    /// `min_score`: the image scored for that class alone, its detections
    /// from `min_requested_score` up, or where there are none, the best one
    /// from `min_unexplained_requested_score` up that no detection of another
    /// class scoring `explaining_score` overlaps by `explained_iou` (see
    /// there), best first. A detection scored under `min_requested_score` is
    /// the last resort's.
    pub fn requested_image_detections(
        &self,
        image: &DetectorImage<'_>,
        requested: &str,
        camera_detections: &[Detection2d],
    ) -> Result<Vec<Detection2d>, DetectorError> {
        let config = &self.config;
        let floor = config.min_requested_score.min(config.min_unexplained_requested_score);
        let mut found = self.image_detector.detect_class(image, requested, floor)?;
        found.retain(|d| d.class == requested && d.score >= floor);
        found.sort_by(|a, b| b.score.total_cmp(&a.score));
        let explained = |d: &Detection2d| {
            camera_detections
                .iter()
                .any(|other| other.class != requested && other.score >= config.explaining_score && other.bbox.iou(&d.bbox) >= config.explained_iou)
        };
        let (sure, unsure): (Vec<Detection2d>, Vec<Detection2d>) = found.into_iter().partition(|d| d.score >= config.min_requested_score);
        if !sure.is_empty() {
            return Ok(sure);
        }
        Ok(unsure.into_iter().find(|d| !explained(d)).into_iter().collect())
    }

    /// Runs the recursion for one camera-image detection; several objects of the
    /// detection's class in the frustum give several boxes.
    pub fn detect_in_frustum(
        &self,
        frame: &RgbdFrame,
        detection: &Detection2d,
        timings: &mut StageTimings,
    ) -> Result<Vec<Detection3d>, DetectorError> {
        self.detect_in_frustums(frame, std::slice::from_ref(detection), timings)
    }

    /// Runs the recursion for every camera-image detection, all frustums in
    /// step: each step's pseudo-views of every unfinished hypothesis go to the
    /// view detector as one batch (an 8-object scene: one batch of 16 views per
    /// step instead of 8 batches of 2), each hypothesis' front and side view in
    /// turn. The results are those of running the frustums one by one, in the
    /// detections' order.
    pub fn detect_in_frustums(
        &self,
        frame: &RgbdFrame,
        detections: &[Detection2d],
        timings: &mut StageTimings,
    ) -> Result<Vec<Detection3d>, DetectorError> {
        let config = &self.config;
        let footprint_per_m = 1.0 / frame.intrinsics.fx.min(frame.intrinsics.fy);
        let mut done: Vec<((usize, usize), Detection3d)> = Vec::new();
        let mut active: Vec<Hypothesis<'_>> = Vec::new();
        for (index, detection) in detections.iter().enumerate() {
            let start = Instant::now();
            let mut points = frustum_points(frame, &detection.bbox);
            subsample(&mut points, config.max_points);
            timings.frustum_ms += ms_since(start);
            if points.len() < config.min_points {
                // Nothing to build a box from: reported, not dropped.
                let reason = format!("frustum has {} valid depth points (fewer than {})", points.len(), config.min_points);
                let pixels = points.iter().map(|p| p.pixel).collect();
                done.push(((index, 0), not_converged(detection, reason, coarse_or_empty(&points), 0, pixels)));
                continue;
            }
            active.push(Hypothesis { key: (index, 0), detection, stage: Stage::Frustum { points } });
        }
        while !active.is_empty() {
            // Threads left over when fewer hypotheses than threads remain (one
            // target) go to each hypothesis' own normal estimation.
            let inner_threads = (config.threads / active.len()).max(1);
            let steps = map_in_parallel(std::mem::take(&mut active), config.threads, timings, |hypothesis, timings| {
                self.render_step(hypothesis, footprint_per_m, inner_threads, timings)
            });
            let mut rendered = Vec::with_capacity(steps.len());
            for step in steps {
                match step {
                    Rendering::Views(r) => rendered.push(r),
                    Rendering::Done(key, result) => done.push((key, result)),
                }
            }
            if rendered.is_empty() {
                break;
            }
            let images: Vec<DetectorImage<'_>> = rendered.iter().flat_map(|r| [view_image(&r.front), view_image(&r.side)]).collect();
            let start = Instant::now();
            let found = self.view_detector.detect_batch(&images)?;
            timings.view_detector_ms += ms_since(start);
            if found.len() != images.len() {
                return Err(DetectorError::Model(format!("the view detector gave {} results for {} images", found.len(), images.len())));
            }
            drop(images);
            let work: Vec<(Rendered<'_>, &[Vec<Detection2d>])> = rendered.into_iter().zip(found.chunks_exact(2)).collect();
            let outcomes = map_in_parallel(work, config.threads, timings, |(r, views_found), timings| {
                self.finish_step(r, &views_found[0], &views_found[1], timings)
            });
            for outcome in outcomes.into_iter().flatten() {
                match outcome {
                    Outcome::Done(key, result) => done.push((key, *result)),
                    Outcome::Next(next) => active.push(next),
                }
            }
        }
        done.sort_by_key(|(key, _)| *key);
        Ok(done.into_iter().map(|(_, result)| result).collect())
    }

    /// Chooses the next step's frame and renders its front and side
    /// pseudo-views (steps a-c), or ends the hypothesis (criterion 3, too few points).
    fn render_step<'a>(
        &self,
        mut hypothesis: Hypothesis<'a>,
        footprint_per_m: f64,
        inner_threads: usize,
        timings: &mut StageTimings,
    ) -> Rendering<'a> {
        let config = &self.config;
        let (key, detection) = (hypothesis.key, hypothesis.detection);
        let camera_from_next = match &mut hypothesis.stage {
            Stage::Frustum { points } => {
                // Step 0: the camera axes at the frustum's centroid.
                Isometry3::from_parts(Translation3::from(centroid_of(points).coords), UnitQuaternion::identity())
            }
            Stage::Refining { track, steps } => {
                if *steps >= config.max_steps {
                    // Criterion 3: the step budget is a convergence criterion of the thesis (5.2.3).
                    return Rendering::Done(key, track_result(detection, track, true, None, *steps));
                }
                if track.points.len() < config.min_points {
                    let reason = format!("only {} points left inside the box at step {steps}", track.points.len());
                    return Rendering::Done(key, track_result(detection, track, false, Some(reason), *steps));
                }
                let next = self.next_frame(track, inner_threads, timings);
                if config.axes_checked_before_views && *steps >= MIN_STEPS_BEFORE_CONVERGENCE && axes_turn_deg(&track.camera_from_frame, &next) < config.axis_tolerance_deg {
                    // Criterion 1: the new axes repeat the last step's frame.
                    return Rendering::Done(key, track_result(detection, track, true, None, *steps));
                }
                next
            }
        };
        let points = match &hypothesis.stage {
            Stage::Frustum { points } => points,
            Stage::Refining { track, .. } => &track.points,
        };
        let start = Instant::now();
        let views = render_views(points, &camera_from_next, footprint_per_m, &config.pseudo_view);
        timings.pseudo_view_ms += ms_since(start);
        let Some([front, side]) = views else {
            return Rendering::Done(
                key,
                match hypothesis.stage {
                    Stage::Frustum { points } => {
                        not_converged(detection, "no finite points in the frustum".into(), coarse_or_empty(&points), 0, Vec::new())
                    }
                    Stage::Refining { track, steps } => {
                        track_result(detection, &track, false, Some(format!("no finite points at step {steps}")), steps)
                    }
                },
            );
        };
        Rendering::Views(Rendered { hypothesis, camera_from_next, front, side })
    }

    /// Step a: projection axes from a track's points, expressed in its previous
    /// frame, and the new frame they give (the Eq. 5.1 chain).
    fn next_frame(&self, track: &mut Track, threads: usize, timings: &mut StageTimings) -> Isometry3<f64> {
        let config = &self.config;
        let start = Instant::now();
        let camera_centre = Point3::origin();
        let normals_in_camera = track.normals.get_or_insert_with(|| {
            let positions: Vec<Point3<f64>> = track.points.iter().map(|p| p.position).collect();
            estimate_sampled_normals_on_threads(&positions, config.axes.normal_neighbours, &camera_centre, config.axes.max_normals, threads)
        });
        let frame_from_camera = track.camera_from_frame.inverse();
        let local: Vec<Point3<f64>> = track.points.iter().map(|p| frame_from_camera * p.position).collect();
        let local_normals: Vec<Vector3<f64>> = normals_in_camera.iter().map(|n| frame_from_camera.rotation * n).collect();
        let gravity = config.gravity_in_camera.map(|g| frame_from_camera.rotation * g);
        let params = AxisParams { threads, ..config.axes };
        let choice = projection_axes(config.axis_method, &local, &local_normals, gravity, &params);
        let local_centroid = centroid_of_points(&local);
        let previous_from_next =
            Isometry3::from_parts(Translation3::from(local_centroid.coords), UnitQuaternion::from_rotation_matrix(&choice.rotation));
        timings.axes_ms += ms_since(start);
        track.camera_from_frame * previous_from_next
    }

    /// Steps d-g with the view detector's results: the cross-view box, the
    /// points inside it, and whether the hypothesis has converged. Step 0 may
    /// start several hypotheses, one per front/side pair.
    fn finish_step<'a>(
        &self,
        rendered: Rendered<'a>,
        front_found: &[Detection2d],
        side_found: &[Detection2d],
        timings: &mut StageTimings,
    ) -> Vec<Outcome<'a>> {
        let Rendered { hypothesis, camera_from_next, front, side } = rendered;
        let (key, detection) = (hypothesis.key, hypothesis.detection);
        match hypothesis.stage {
            Stage::Frustum { points } => self.finish_frustum(key, detection, points, &camera_from_next, (&front, front_found), (&side, side_found), timings),
            Stage::Refining { track, steps } => {
                vec![self.finish_refinement(key, detection, track, steps, camera_from_next, (&front, front_found), (&side, side_found), timings)]
            }
        }
    }

    /// Step 0's detections: one hypothesis per pair of front and side
    /// detections whose vertical extents overlap (SPEC 1.2d).
    #[allow(clippy::too_many_arguments)]
    fn finish_frustum<'a>(
        &self,
        key: (usize, usize),
        detection: &'a Detection2d,
        points: Vec<ColoredPoint>,
        camera_from_frame0: &Isometry3<f64>,
        (front, front_all): (&PseudoView, &[Detection2d]),
        (side, side_all): (&PseudoView, &[Detection2d]),
        timings: &mut StageTimings,
    ) -> Vec<Outcome<'a>> {
        let config = &self.config;
        let of_class = |ds: &[Detection2d]| -> Vec<Detection2d> {
            let named: Vec<Detection2d> = ds.iter().filter(|d| d.class == detection.class).cloned().collect();
            if named.is_empty() && config.view_class_fallback { ds.to_vec() } else { named }
        };
        let (front_found, side_found) = (of_class(front_all), of_class(side_all));
        let all_pixels = |points: &[ColoredPoint]| points.iter().map(|p| p.pixel).collect();
        if front_found.is_empty() || side_found.is_empty() {
            let which = if front_found.is_empty() { "front" } else { "side" };
            let reason = format!("the {which} pseudo-view shows no {} at step 0", detection.class);
            return vec![Outcome::Done(key, Box::new(not_converged(detection, reason, coarse_or_empty(&points), 0, all_pixels(&points))))];
        }
        let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
        for (i, f) in front_found.iter().enumerate() {
            for (j, s) in side_found.iter().enumerate() {
                let overlap = range_overlap(vertical_range_of(front, &f.bbox), vertical_range_of(side, &s.bbox));
                if overlap > 0.3 {
                    pairs.push((overlap * f.score * s.score, i, j));
                }
            }
        }
        pairs.sort_by(|a, b| b.0.total_cmp(&a.0));
        let (mut used_front, mut used_side) = (Vec::new(), Vec::new());
        let mut next = Vec::new();
        for (_, i, j) in pairs {
            if used_front.contains(&i) || used_side.contains(&j) {
                continue;
            }
            used_front.push(i);
            used_side.push(j);
            let start = Instant::now();
            let box_in_frame = cross_view_box(front, &front_found[i].bbox, side, &side_found[j].bbox);
            let box_in_camera = box_in_frame.transformed(camera_from_frame0);
            let inside = segment(&points, &box_in_camera, config.segmentation_margin_m);
            timings.boxes_ms += ms_since(start);
            let track = Track {
                camera_from_frame: *camera_from_frame0,
                points: inside.into_iter().map(|i| points[i]).collect(),
                normals: None,
                box_in_camera: Some(box_in_camera),
            };
            next.push(Outcome::Next(Hypothesis { key: (key.0, next.len()), detection, stage: Stage::Refining { track: Box::new(track), steps: 1 } }));
        }
        if next.is_empty() {
            let reason = format!("the front and side views show {} at different heights", detection.class);
            next.push(Outcome::Done(key, Box::new(not_converged(detection, reason, coarse_or_empty(&points), 0, all_pixels(&points)))));
        }
        next
    }

    /// A refinement step's detections: one per view, the one that best agrees
    /// with the previous box.
    #[allow(clippy::too_many_arguments)]
    fn finish_refinement<'a>(
        &self,
        key: (usize, usize),
        detection: &'a Detection2d,
        mut track: Box<Track>,
        mut steps: usize,
        camera_from_next: Isometry3<f64>,
        (front, front_all): (&PseudoView, &[Detection2d]),
        (side, side_all): (&PseudoView, &[Detection2d]),
        timings: &mut StageTimings,
    ) -> Outcome<'a> {
        let config = &self.config;
        let previous_box_in_next = track.box_in_camera.map(|b| to_frame(&camera_from_next, &b));
        let pick = |view: &PseudoView, ds: &[Detection2d]| -> Option<Detection2d> {
            let expected = previous_box_in_next.map(|b| projected_box(view, &b));
            let any_named = ds.iter().any(|d| d.class == detection.class);
            ds.iter()
                .filter(|d| d.class == detection.class || (!any_named && config.view_class_fallback))
                .map(|d| {
                    let overlap = expected.map_or(1.0, |e| d.bbox.iou(&e).max(1e-3));
                    (d.score * overlap, d)
                })
                .max_by(|a, b| a.0.total_cmp(&b.0))
                .map(|(_, d)| d.clone())
        };
        let (Some(front_det), Some(side_det)) = (pick(front, front_all), pick(side, side_all)) else {
            let which = if pick(front, front_all).is_none() { "front" } else { "side" };
            let reason = format!("the {which} pseudo-view shows no {} at step {steps}", detection.class);
            return Outcome::Done(key, Box::new(track_result(detection, &track, false, Some(reason), steps)));
        };
        // e-f. Cross-view box, segmentation.
        let start = Instant::now();
        let box_in_camera = cross_view_box(front, &front_det.bbox, side, &side_det.bbox).transformed(&camera_from_next);
        let inside = segment(&track.points, &box_in_camera, config.segmentation_margin_m);
        // g. Convergence.
        let axes_turn = axes_turn_deg(&track.camera_from_frame, &camera_from_next);
        let box_change = track.box_in_camera.map_or(f64::INFINITY, |b| box_change_m(&b, &box_in_camera));
        steps += 1;
        if inside.len() >= config.min_points {
            track.normals = track.normals.map(|n| inside.iter().map(|&i| n[i]).collect());
            track.points = inside.iter().map(|&i| track.points[i]).collect();
        }
        track.camera_from_frame = camera_from_next;
        track.box_in_camera = Some(box_in_camera);
        timings.boxes_ms += ms_since(start);
        let axes_stable = !config.axes_checked_before_views && axes_turn < config.axis_tolerance_deg;
        if steps > MIN_STEPS_BEFORE_CONVERGENCE && (axes_stable || box_change < config.box_tolerance_m) {
            return Outcome::Done(key, Box::new(track_result(detection, &track, true, None, steps)));
        }
        Outcome::Next(Hypothesis { key, detection, stage: Stage::Refining { track, steps } })
    }
}

/// `step` applied to every item, on up to `threads` threads (the calling one
/// included) over contiguous chunks; the results keep the items' order. Each
/// thread times into its own [`StageTimings`], added to `timings` at the end.
fn map_in_parallel<T: Send, R: Send>(
    items: Vec<T>,
    threads: usize,
    timings: &mut StageTimings,
    step: impl Fn(T, &mut StageTimings) -> R + Sync,
) -> Vec<R> {
    let threads = threads.clamp(1, items.len().max(1));
    if threads == 1 {
        return items.into_iter().map(|item| step(item, timings)).collect();
    }
    let chunk = items.len().div_ceil(threads);
    let mut chunks: Vec<Vec<T>> = Vec::with_capacity(threads);
    let mut rest = items.into_iter().peekable();
    while rest.peek().is_some() {
        chunks.push(rest.by_ref().take(chunk).collect());
    }
    let step = &step;
    let run = move |chunk: Vec<T>| {
        let mut own = StageTimings::default();
        let results: Vec<R> = chunk.into_iter().map(|item| step(item, &mut own)).collect();
        (results, own)
    };
    let mut chunks = chunks.into_iter();
    let first = chunks.next().unwrap_or_default();
    let parts: Vec<(Vec<R>, StageTimings)> = std::thread::scope(|scope| {
        let others: Vec<_> = chunks.map(|c| scope.spawn(move || run(c))).collect();
        let mut parts = vec![run(first)];
        parts.extend(others.into_iter().map(|h| h.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic))));
        parts
    });
    let mut results = Vec::new();
    for (part, own) in parts {
        results.extend(part);
        timings.add(&own);
    }
    results
}

fn empty_box() -> OrientedBox3 {
    OrientedBox3 { center: Point3::origin(), size: Vector3::zeros(), rotation: Rotation3::identity() }
}

fn view_image(view: &PseudoView) -> DetectorImage<'_> {
    DetectorImage { color: &view.image, source_pixels: Some(&view.source_pixels) }
}

/// Keeps at most `max` points (none for 0: no cap), evenly spread over the input order (deterministic).
pub(crate) fn subsample<T: Copy>(points: &mut Vec<T>, max: usize) {
    if max == 0 || points.len() <= max {
        return;
    }
    let n = points.len();
    let kept: Vec<T> = (0..max).map(|i| points[i * n / max]).collect();
    *points = kept;
}

fn centroid_of_points(points: &[Point3<f64>]) -> Point3<f64> {
    let finite: Vec<&Point3<f64>> = points.iter().filter(|p| p.iter().all(|c| c.is_finite())).collect();
    if finite.is_empty() {
        return Point3::origin();
    }
    let sum: Vector3<f64> = finite.iter().map(|p| p.coords).sum();
    Point3::from(sum / finite.len() as f64)
}

fn centroid_of(points: &[ColoredPoint]) -> Point3<f64> {
    centroid_of_points(&points.iter().map(|p| p.position).collect::<Vec<_>>())
}

fn render_views(
    points: &[ColoredPoint],
    camera_from_frame: &Isometry3<f64>,
    footprint_per_m: f64,
    config: &PseudoViewConfig,
) -> Option<[PseudoView; 2]> {
    let frame_from_camera = camera_from_frame.inverse();
    let view_points: Vec<ViewPoint> = points
        .iter()
        .map(|p| ViewPoint {
            position: frame_from_camera * p.position,
            color: p.color,
            pixel: p.pixel,
            footprint_m: p.position.z * footprint_per_m,
        })
        .collect();
    render_pseudo_views(&view_points, config)
}

fn to_frame(camera_from_frame: &Isometry3<f64>, box_in_camera: &OrientedBox3) -> OrientedBox3 {
    box_in_camera.transformed(&camera_from_frame.inverse())
}

/// The 2D box, in a view's pixels, around a 3D box given in the view's frame.
fn projected_box(view: &PseudoView, box_in_frame: &OrientedBox3) -> BoundingBox2d {
    let (h, v, _) = view.kind.axes();
    let mut b = BoundingBox2d { x_min: f64::INFINITY, y_min: f64::INFINITY, x_max: f64::NEG_INFINITY, y_max: f64::NEG_INFINITY };
    for c in box_in_frame.corners() {
        let (x, y) = view.to_pixel(c[h], c[v]);
        b.x_min = b.x_min.min(x);
        b.y_min = b.y_min.min(y);
        b.x_max = b.x_max.max(x);
        b.y_max = b.y_max.max(y);
    }
    b
}

/// Indices of the points inside the box grown by `margin` on every side (step 2f).
fn segment(points: &[ColoredPoint], box_in_camera: &OrientedBox3, margin: f64) -> Vec<usize> {
    let grown = box_in_camera.grown(margin);
    (0..points.len()).filter(|&i| grown.contains(&points[i].position)).collect()
}

/// How far apart two boxes are: the larger of the centre shift and the change
/// of the sorted edge lengths, metres.
pub fn box_change_m(a: &OrientedBox3, b: &OrientedBox3) -> f64 {
    let sorted = |s: &Vector3<f64>| {
        let mut v = [s.x, s.y, s.z];
        v.sort_by(f64::total_cmp);
        v
    };
    let (sa, sb) = (sorted(&a.size), sorted(&b.size));
    let size_change = (0..3).map(|i| (sa[i] - sb[i]).abs()).fold(0.0, f64::max);
    (a.center - b.center).norm().max(size_change)
}

/// The PCA-oriented box of a point set: what Open3D's `get_oriented_bounding_box`
/// gives, RCV's baseline. `None` for fewer than 3 finite points.
pub fn coarse_box(points: &[ColoredPoint]) -> Option<OrientedBox3> {
    pca_box(&points.iter().map(|p| p.position).collect::<Vec<_>>())
}

/// The box of `points` along the eigenvectors of their covariance.
pub fn pca_box(points: &[Point3<f64>]) -> Option<OrientedBox3> {
    let finite: Vec<&Point3<f64>> = points.iter().filter(|p| p.iter().all(|c| c.is_finite())).collect();
    if finite.len() < 3 {
        return None;
    }
    let centroid = finite.iter().map(|p| p.coords).sum::<Vector3<f64>>() / finite.len() as f64;
    let mut covariance = nalgebra::Matrix3::zeros();
    for p in &finite {
        let d = p.coords - centroid;
        covariance += d * d.transpose();
    }
    let eigen = covariance.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| eigen.eigenvalues[j].total_cmp(&eigen.eigenvalues[i]));
    let mut axes = nalgebra::Matrix3::from_columns(&[
        eigen.eigenvectors.column(order[0]).into_owned(),
        eigen.eigenvectors.column(order[1]).into_owned(),
        eigen.eigenvectors.column(order[2]).into_owned(),
    ]);
    if axes.determinant() < 0.0 {
        axes.set_column(2, &(-axes.column(2)));
    }
    let rotation = Rotation3::from_matrix(&axes);
    let (mut lo, mut hi) = (Vector3::repeat(f64::INFINITY), Vector3::repeat(f64::NEG_INFINITY));
    for p in &finite {
        let q = rotation.inverse() * (p.coords - centroid);
        lo = lo.inf(&q);
        hi = hi.sup(&q);
    }
    Some(OrientedBox3 { center: Point3::from(centroid + rotation * ((lo + hi) / 2.0)), size: hi - lo, rotation })
}

#[cfg(test)]
mod tests {
    //! RCV on frames made by ray casting boxes analytically (a second method,
    //! independent of the simulator's rasterizer), with the ground-truth detector.

    use super::*;
    use crate::geometry::iou_3d;
    use crate::rcv::ground_truth_detector::GroundTruthDetector;
    use crate::{CameraIntrinsics, DepthImage};
    use image::RgbImage;
    use std::collections::HashMap;

    /// Distance along `ray` (from the origin) to the box, by the slab method.
    fn ray_box(ray: &Vector3<f64>, b: &OrientedBox3) -> Option<(f64, usize)> {
        let inverse = b.rotation.inverse();
        let origin = inverse * (-b.center.coords);
        let direction = inverse * ray;
        let (mut t_near, mut t_far, mut face) = (f64::NEG_INFINITY, f64::INFINITY, 0);
        for i in 0..3 {
            let half = b.size[i] / 2.0;
            if direction[i].abs() < 1e-12 {
                if origin[i].abs() > half {
                    return None;
                }
                continue;
            }
            let (t1, t2) = ((-half - origin[i]) / direction[i], (half - origin[i]) / direction[i]);
            let (lo, hi) = (t1.min(t2), t1.max(t2));
            if lo > t_near {
                t_near = lo;
                face = i;
            }
            t_far = t_far.min(hi);
        }
        (t_near <= t_far && t_near > 0.0).then_some((t_near, face))
    }

    /// A 640x480 frame of boxes in front of a wall at 1.5 m, with labels.
    fn frame_of(boxes: &[OrientedBox3]) -> (RgbdFrame, GroundTruthDetector) {
        let k = CameraIntrinsics::azure_kinect_like(640, 480);
        let mut depth = DepthImage::missing(640, 480);
        let mut color = RgbImage::new(640, 480);
        let mut labels = vec![0u16; 640 * 480];
        for v in 0..480 {
            for u in 0..640 {
                let ray = Vector3::new((f64::from(u) + 0.5 - k.cx) / k.fx, (f64::from(v) + 0.5 - k.cy) / k.fy, 1.0);
                let mut best = (1.5, 0u16, [90u8, 90, 90]);
                for (i, b) in boxes.iter().enumerate() {
                    if let Some((t, face)) = ray_box(&ray, b) {
                        if t < best.0 {
                            let shade = [200u8, 160, 120][face];
                            best = (t, (i + 1) as u16, [shade, 60 + 40 * i as u8, 255 - shade]);
                        }
                    }
                }
                depth.set(u, v, best.0 as f32);
                color.put_pixel(u, v, image::Rgb(best.2));
                labels[v as usize * 640 + u as usize] = best.1;
            }
        }
        let classes: HashMap<u16, String> = (1..=boxes.len() as u16).map(|i| (i, "box".to_string())).collect();
        let detector = GroundTruthDetector::new(640, 480, labels, classes).expect("labels");
        (RgbdFrame { color, depth_m: depth, intrinsics: k, stamp: 0.0 }, detector)
    }

    fn lone_box(roll: f64, pitch: f64, yaw: f64) -> OrientedBox3 {
        OrientedBox3 {
            center: Point3::new(0.02, -0.01, 0.8),
            size: Vector3::new(0.16, 0.10, 0.06),
            rotation: Rotation3::from_euler_angles(roll, pitch, yaw),
        }
    }

    fn detect_all(frame: &RgbdFrame, detector: &GroundTruthDetector) -> RcvOutput {
        let rcv = Rcv { image_detector: detector, view_detector: detector, config: RcvConfig::default() };
        rcv.detect(frame, None).expect("runs")
    }

    #[test]
    fn a_partial_configuration_file_keeps_the_other_defaults() {
        // The README's example: nested sections need only the fields they change.
        let config: RcvConfig = serde_json::from_str(r#"{"max_steps": 5, "pseudo_view": {"image_size": 224}}"#).expect("parses");
        assert_eq!(config.max_steps, 5);
        assert_eq!(config.pseudo_view.image_size, 224);
        assert_eq!(config.pseudo_view.margin, PseudoViewConfig::default().margin);
        assert_eq!(config.axes, RcvConfig::default().axes);
    }

    #[test]
    fn lone_rotated_boxes_are_recovered_in_yaw_pitch_and_roll() {
        for (roll, pitch, yaw) in [(0.5, 0.3, 0.9), (-0.6, 0.4, 0.2), (0.3, -0.7, -1.1), (1.0, 0.2, 0.6)] {
            let truth = lone_box(roll, pitch, yaw);
            let (frame, detector) = frame_of(&[truth]);
            let out = detect_all(&frame, &detector);
            assert_eq!(out.detections.len(), 1);
            let d = &out.detections[0];
            assert!(d.converged, "{:?}", d.reason);
            let iou = iou_3d(&d.box_in_camera, &truth);
            let error = crate::evaluation::orientation_error::orientation_error_deg(&d.box_in_camera, &truth).expect("defined");
            eprintln!("rpy ({roll}, {pitch}, {yaw}): IoU {iou:.3}, orientation error {error:.2} deg, steps {}", d.steps);
            assert!(iou > 0.85, "rpy ({roll}, {pitch}, {yaw}): IoU {iou}");
            assert!(error < 1.5, "rpy ({roll}, {pitch}, {yaw}): orientation error {error} deg");
            // The PCA box of the frustum (the baseline) is far worse: the wall is in the frustum.
            let baseline = coarse_box(&frustum_points(&frame, &d.image_box)).expect("points");
            assert!(iou_3d(&baseline, &truth) < iou);
        }
    }

    #[test]
    fn two_boxes_in_one_frustum_give_two_boxes() {
        // The second box stands behind the first, offset so both show in the first's 2D box.
        let a = lone_box(0.4, 0.3, 0.2);
        let b = OrientedBox3 { center: Point3::new(0.1, -0.05, 1.0), ..lone_box(0.2, -0.3, 0.5) };
        let (frame, detector) = frame_of(&[a, b]);
        let out = detect_all(&frame, &detector);
        assert_eq!(out.detections.len(), 2, "NMS keeps both");
        for truth in [a, b] {
            let best = out.detections.iter().map(|d| iou_3d(&d.box_in_camera, &truth)).fold(0.0, f64::max);
            assert!(best > 0.5, "{best}");
        }
    }

    /// A view detector that records the size of every batch it is given.
    struct Counting<'a>(&'a GroundTruthDetector, std::sync::Mutex<Vec<usize>>);
    impl Detector2d for Counting<'_> {
        fn detect(&self, image: &DetectorImage<'_>) -> Result<Vec<Detection2d>, DetectorError> {
            self.0.detect(image)
        }
        fn detect_batch(&self, images: &[DetectorImage<'_>]) -> Result<Vec<Vec<Detection2d>>, DetectorError> {
            self.1.lock().expect("not poisoned").push(images.len());
            images.iter().map(|image| self.0.detect(image)).collect()
        }
        fn name(&self) -> String {
            "counting".into()
        }
    }

    #[test]
    fn stable_axes_end_the_recursion_before_views_that_would_repeat_the_last_frame() {
        for (roll, pitch, yaw) in [(0.5, 0.3, 0.9), (-0.6, 0.4, 0.2)] {
            let truth = lone_box(roll, pitch, yaw);
            let (frame, detector) = frame_of(&[truth]);
            let run = |axes_checked_before_views: bool| {
                let counting = Counting(&detector, std::sync::Mutex::new(Vec::new()));
                let config = RcvConfig { axes_checked_before_views, ..RcvConfig::default() };
                let out = Rcv { image_detector: &detector, view_detector: &counting, config }.detect(&frame, None).expect("runs");
                let batches = counting.1.into_inner().expect("not poisoned").len();
                (out.detections[0].clone(), batches)
            };
            let ((early, early_batches), (late, late_batches)) = (run(true), run(false));
            assert!(early.converged && late.converged, "{:?} {:?}", early.reason, late.reason);
            // The box converges on its axes here: checked before the views, the
            // last view batch (a repeat of the frame before) is not run.
            assert_eq!((early.steps, early_batches), (late.steps - 1, late_batches - 1), "rpy ({roll}, {pitch}, {yaw})");
            assert_eq!(early_batches, early.steps);
            for d in [&early, &late] {
                assert!(iou_3d(&d.box_in_camera, &truth) > 0.85, "rpy ({roll}, {pitch}, {yaw}): IoU {}", iou_3d(&d.box_in_camera, &truth));
            }
        }
    }

    #[test]
    fn frustums_run_in_step_with_one_view_batch_per_step_and_the_results_of_running_them_one_by_one_on_any_thread_count() {
        let boxes = [
            OrientedBox3 { center: Point3::new(-0.25, 0.0, 0.9), ..lone_box(0.4, 0.3, 0.2) },
            OrientedBox3 { center: Point3::new(0.0, 0.05, 0.85), ..lone_box(-0.3, 0.2, 0.7) },
            OrientedBox3 { center: Point3::new(0.25, -0.05, 0.95), ..lone_box(0.2, -0.4, -0.5) },
        ];
        let (frame, detector) = frame_of(&boxes);
        let counting = Counting(&detector, std::sync::Mutex::new(Vec::new()));
        let rcv = Rcv { image_detector: &detector, view_detector: &counting, config: RcvConfig::default() };
        let camera = detector.detect(&DetectorImage::plain(&frame.color)).expect("labels");
        assert_eq!(camera.len(), 3);
        let together = rcv.detect_in_frustums(&frame, &camera, &mut StageTimings::default()).expect("runs");
        let batches = counting.1.lock().expect("not poisoned").clone();
        // Step 0 and every later step: one batch holding both views of every unfinished frustum.
        assert!(batches.len() <= rcv.config.max_steps, "{batches:?}");
        assert_eq!(batches[0], 6, "{batches:?}");
        let one_by_one: Vec<Detection3d> =
            camera.iter().flat_map(|d| rcv.detect_in_frustum(&frame, d, &mut StageTimings::default()).expect("runs")).collect();
        assert_eq!(together, one_by_one);
        // Two threads for the geometry: the same results, in the same order.
        let threaded = Rcv { config: RcvConfig { threads: 2, ..RcvConfig::default() }, ..rcv };
        assert_eq!(threaded.detect_in_frustums(&frame, &camera, &mut StageTimings::default()).expect("runs"), together);
        for truth in boxes {
            let best = together.iter().map(|d| iou_3d(&d.box_in_camera, &truth)).fold(0.0, f64::max);
            assert!(best > 0.8, "{best}");
        }
    }

    /// A view detector that sees nothing, as a real one may on an odd view.
    struct Blind;
    impl Detector2d for Blind {
        fn detect(&self, _: &DetectorImage<'_>) -> Result<Vec<Detection2d>, DetectorError> {
            Ok(Vec::new())
        }
        fn name(&self) -> String {
            "blind".into()
        }
    }

    #[test]
    fn a_view_that_finds_nothing_is_reported_as_not_converged() {
        let (frame, detector) = frame_of(&[lone_box(0.3, 0.2, 0.1)]);
        let rcv = Rcv { image_detector: &detector, view_detector: &Blind, config: RcvConfig::default() };
        let out = rcv.detect(&frame, None).expect("runs");
        assert_eq!(out.detections.len(), 1, "never silently dropped");
        let d = &out.detections[0];
        assert!(!d.converged);
        assert!(d.reason.as_deref().is_some_and(|r| r.contains("pseudo-view shows no box")), "{:?}", d.reason);
    }

    /// A view detector that finds the object but calls it something else.
    struct Misnaming<'a>(&'a GroundTruthDetector);
    impl Detector2d for Misnaming<'_> {
        fn detect(&self, image: &DetectorImage<'_>) -> Result<Vec<Detection2d>, DetectorError> {
            Ok(self.0.detect(image)?.into_iter().map(|d| Detection2d { class: "cup".into(), ..d }).collect())
        }
        fn name(&self) -> String {
            "misnaming".into()
        }
    }

    #[test]
    fn a_misnamed_view_detection_is_used_only_with_the_class_fallback() {
        let truth = lone_box(0.3, 0.2, 0.1);
        let (frame, detector) = frame_of(&[truth]);
        let config = RcvConfig { view_class_fallback: false, ..RcvConfig::default() };
        let strict = Rcv { image_detector: &detector, view_detector: &Misnaming(&detector), config };
        let out = strict.detect(&frame, None).expect("runs");
        assert!(!out.detections[0].converged, "SPEC 1.2d: only the frustum's label counts");
        let lenient = Rcv { image_detector: &detector, view_detector: &Misnaming(&detector), config: RcvConfig::default() };
        let out = lenient.detect(&frame, None).expect("runs");
        let d = &out.detections[0];
        assert!(d.converged, "{:?}", d.reason);
        assert_eq!(d.class, "box", "the class stays the camera detection's");
        assert!(iou_3d(&d.box_in_camera, &truth) > 0.5);
    }

    #[test]
    fn bad_input_gives_a_clear_result_not_a_panic() {
        let (mut frame, detector) = frame_of(&[lone_box(0.3, 0.2, 0.1)]);
        // All depth invalid (missing, NaN): the object is reported, not converged, with the reason.
        for (i, d) in frame.depth_m.as_mut_slice().iter_mut().enumerate() {
            *d = if i % 2 == 0 { 0.0 } else { f32::NAN };
        }
        let out = detect_all(&frame, &detector);
        assert_eq!(out.detections.len(), 1);
        assert!(!out.detections[0].converged);
        assert!(out.detections[0].reason.as_deref().is_some_and(|r| r.contains("valid depth points")));
        // A detection outside the image: an empty frustum, same clear report.
        let rcv = Rcv { image_detector: &detector, view_detector: &detector, config: RcvConfig::default() };
        let outside = Detection2d { class: "box".into(), score: 0.9, bbox: BoundingBox2d { x_min: 900.0, y_min: 900.0, x_max: 950.0, y_max: 990.0 } };
        let results = rcv.detect_in_frustum(&frame, &outside, &mut StageTimings::default()).expect("runs");
        assert!(results.iter().all(|d| !d.converged && d.reason.is_some()));
        // A frame whose depth does not match its colour image is an input error.
        frame.depth_m = DepthImage::missing(10, 10);
        assert!(matches!(rcv.detect(&frame, None), Err(DetectorError::Input(_))));
    }

    #[test]
    fn a_requested_class_that_is_absent_gives_no_detection() {
        let (frame, detector) = frame_of(&[lone_box(0.3, 0.2, 0.1)]);
        let rcv = Rcv { image_detector: &detector, view_detector: &detector, config: RcvConfig::default() };
        assert!(rcv.detect(&frame, Some("mug")).expect("runs").detections.is_empty());
        assert_eq!(rcv.detect(&frame, Some("box")).expect("runs").detections.len(), 1);
    }

    /// A camera detector that gives the ground truth's boxes, left to right,
    /// the (class, score) pairs of `names`: several per object where a model
    /// scores an object for look-alike classes too.
    struct Relabelled<'a> {
        truth: &'a GroundTruthDetector,
        names: Vec<Vec<(&'static str, f64)>>,
    }
    impl Detector2d for Relabelled<'_> {
        fn detect(&self, image: &DetectorImage<'_>) -> Result<Vec<Detection2d>, DetectorError> {
            let mut found = self.truth.detect(image)?;
            found.sort_by(|a, b| a.bbox.x_min.total_cmp(&b.bbox.x_min));
            Ok(found
                .into_iter()
                .zip(&self.names)
                .flat_map(|(d, names)| names.iter().map(move |(class, score)| Detection2d { class: (*class).into(), score: *score, bbox: d.bbox }))
                .collect())
        }
        fn name(&self) -> String {
            "relabelled".into()
        }
    }

    /// An 8 cm cube 0.9 m in front of the camera, `x` metres to the side.
    fn cube_at(x: f64) -> OrientedBox3 {
        OrientedBox3 { center: Point3::new(x, 0.0, 0.9), size: Vector3::new(0.08, 0.08, 0.08), rotation: Rotation3::identity() }
    }

    #[test]
    fn a_requested_class_seen_only_with_a_low_score_is_still_found() {
        let (frame, truth) = frame_of(&[cube_at(-0.2), cube_at(0.0), cube_at(0.2)]);
        // A confident box, then a mug and a box at 0.15 (an object half hidden scores low).
        let camera = Relabelled { truth: &truth, names: vec![vec![("box", 0.9)], vec![("mug", 0.15)], vec![("box", 0.15)]] };
        let rcv = Rcv { image_detector: &camera, view_detector: &truth, config: RcvConfig::default() };
        let classes = |out: RcvOutput| -> Vec<(String, f64)> {
            out.detections.iter().map(|d| (d.class.clone(), (d.box_in_camera.center.x * 10.0).round() / 10.0)).collect()
        };
        // Nothing asked for: only what scores at least `min_score`.
        assert_eq!(classes(rcv.detect_for_request(&frame, None).expect("runs")), [("box".to_string(), -0.2)]);
        // The mug asked for: it is kept at its low score, and the scene's other objects with it.
        let out = rcv.detect_for_request(&frame, Some("mug")).expect("runs");
        assert_eq!(out.detections.iter().find(|d| d.class == "mug").map(|d| d.score), Some(0.15));
        assert_eq!(classes(out), [("box".to_string(), -0.2), ("mug".to_string(), 0.0)]);
        // A box asked for is seen with confidence, so the low-scored box stays out.
        assert_eq!(classes(rcv.detect_for_request(&frame, Some("box")).expect("runs")), [("box".to_string(), -0.2)]);
        // Mode 2 (the target only) takes the same floor.
        assert_eq!(classes(rcv.detect(&frame, Some("mug")).expect("runs")), [("mug".to_string(), 0.0)]);
        // With the floor at `min_score` (and the last resort off) the mug is not found.
        let strict = Rcv {
            config: RcvConfig { min_requested_score: 0.25, min_unexplained_requested_score: 0.25, ..RcvConfig::default() },
            ..rcv
        };
        assert!(strict.detect(&frame, Some("mug")).expect("runs").detections.is_empty());
    }

    #[test]
    fn the_last_resort_takes_a_faint_requested_object_that_nothing_else_explains() {
        let (frame, truth) = frame_of(&[cube_at(-0.15), cube_at(0.15)]);
        // Left: a box named with confidence, and faintly a mug (a look-alike).
        // Right: the half-hidden mug, fainter still, and named nothing else.
        let camera = Relabelled { truth: &truth, names: vec![vec![("box", 0.9), ("mug", 0.03), ("cup", 0.01)], vec![("mug", 0.02)]] };
        let rcv = Rcv { image_detector: &camera, view_detector: &truth, config: RcvConfig::default() };
        let image = DetectorImage::plain(&frame.color);
        let all = camera.detect(&image).expect("runs");
        let mug = rcv.requested_image_detections(&image, "mug", &all).expect("runs");
        let last_resort = |found: &[Detection2d]| found.first().is_some_and(|d| d.score < RcvConfig::default().min_requested_score);
        assert!(last_resort(&mug));
        assert_eq!(mug.iter().map(|d| (d.score, d.bbox.x_min > 320.0)).collect::<Vec<_>>(), [(0.02, true)]);
        // Through RCV the mug's box is the right-hand object, beside the box.
        let found = rcv.detect_for_request(&frame, Some("mug")).expect("runs");
        let mug_box = found.detections.iter().find(|d| d.class == "mug").expect("the mug is found");
        assert!((mug_box.box_in_camera.center.x - 0.15).abs() < 0.02, "{:?}", mug_box.box_in_camera.center);
        // A cup, absent: its only detection lies on the box, which explains it.
        let cup = rcv.requested_image_detections(&image, "cup", &all).expect("runs");
        assert!(cup.is_empty() && !last_resort(&cup));
        // With the box named with less than `explaining_score`, the look-alike mug on it is the best unexplained one.
        let unsure = Relabelled { truth: &truth, names: vec![vec![("box", 0.4), ("mug", 0.03)], vec![("mug", 0.02)]] };
        let all = unsure.detect(&image).expect("runs");
        let rcv_unsure = Rcv { image_detector: &unsure, view_detector: &truth, config: RcvConfig::default() };
        let mug = rcv_unsure.requested_image_detections(&image, "mug", &all).expect("runs");
        assert_eq!(mug.iter().map(|d| d.score).collect::<Vec<_>>(), [0.03]);
        // A detection at `min_requested_score` comes first: the last resort is not used.
        let clear = Relabelled { truth: &truth, names: vec![vec![("box", 0.9)], vec![("mug", 0.06)]] };
        let all = clear.detect(&image).expect("runs");
        let mug = Rcv { image_detector: &clear, view_detector: &truth, config: RcvConfig::default() }.requested_image_detections(&image, "mug", &all).expect("runs");
        assert_eq!((mug.len(), last_resort(&mug)), (1, false));
        // The last resort off: the faint mug is not found.
        let off = Rcv { config: RcvConfig { min_unexplained_requested_score: 0.05, ..RcvConfig::default() }, ..rcv };
        let all = camera.detect(&image).expect("runs");
        assert!(off.requested_image_detections(&image, "mug", &all).expect("runs").is_empty());
        assert!(off.detect_for_request(&frame, Some("mug")).expect("runs").detections.iter().all(|d| d.class != "mug"));
    }
}

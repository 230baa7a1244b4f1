//! `handover grasp` (RCV then GoalGrasp on a frame folder) and `handover sim
//! grasp-trials` (detect, grasp and lift the target in the simulated cell,
//! scored by the simulator's physical grasp rule), thesis chapter 6.

use super::detect::{DetectorChoice, load_frame, rcv_config};
use anyhow::{Context, bail};
use clap::{Args, ValueEnum};
use handover_core::draw::{draw_line, palette_color};
use handover_core::grasp::{
    AntipodalConfig, GoalGrasp, GoalGraspConfig, Grasp, GraspMode, GraspRecord, ObjectGrasps, SamplingDensity, SceneContext, SceneObject,
    TablePlane, antipodal_object_grasps, generate_candidates,
};
use handover_core::grasp::box_completion::complete_symmetric_box;
use handover_core::grasp::box_refinement::{lengthen_hidden_side, levelled_box, refine_box_among, rest_on_table, turned_to_seen_footprint};
use handover_core::grasp::hidden_faces::{completed_from_seen_top, hidden_end, hidden_face_shares, hidden_faces};
use handover_core::grasp::family_tool::shortest_length_m;
use handover_core::occlusion::occluded_outline_fraction;
use handover_core::grasp::unrefined_box::{MIN_POINTS as MIN_REBUILT_POINTS, unrefined_object_box};
use handover_core::gripper_geometry::XARM_GRIPPER;
use handover_core::onnx_detector::CameraAndViewDetectors;
use handover_core::rcv::recursion::{Detection3d, Rcv};
use handover_core::rcv::resegmentation::{NEIGHBOUR_MARGIN_M, resegmented_points};
use crate::robot::perception::{Perception, SimPerception, detection_points, seen_surface};
use handover_core::{BoxRecord, CameraIntrinsics, OrientedBox3, RgbdFrame, ShapeFamily};
use nalgebra::{Isometry3, Point3, Unit, Vector3};
use robot_io::arm::{Arm, Gripper, MotionLimits};
use robot_io::sim::arm::{HOME_JOINTS, straight_legs_joints};
use robot_io::sim::cell::SimCell;
use robot_io::sim::collision::ObjectShape;
use robot_io::sim::kinematics::XArm7Kinematics;
use robot_io::sim::scene::isometry_rows;
use robot_io::sim::scene_generator::{SceneRequest, TARGET_ID, generate};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// Distance of the pre-grasp pose behind the grasp along the approach, metres.
pub const PRE_GRASP_M: f64 = 0.10;
/// How far the object is lifted to test the grasp, metres.
pub const LIFT_M: f64 = 0.10;

/// `pose` moved up by `dz` metres (base z).
pub fn raised(pose: &Isometry3<f64>, dz: f64) -> Isometry3<f64> {
    Isometry3::from_parts((pose.translation.vector + Vector3::new(0.0, 0.0, dz)).into(), pose.rotation)
}

/// Which grasp planner.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum GraspMethod {
    /// GoalGrasp: shape-family generators on the 3D box (thesis ch. 6).
    Goalgrasp,
    /// Antipodal point pairs sampled from the object's points (thesis 6.6.4).
    PointLevel,
}

/// The IK of the xArm 7 from its home configuration, as GoalGrasp's reachability test.
fn reachable(kinematics: &XArm7Kinematics) -> impl Fn(&Isometry3<f64>) -> bool + '_ {
    move |base_from_tool: &Isometry3<f64>| kinematics.inverse(base_from_tool, &HOME_JOINTS).is_ok()
}

/// Gravity, the table plane and the camera (its origin) in the camera frame,
/// from the camera's pose (base frame z up, table top at `table_z`).
pub fn scene_context(base_from_camera: &Isometry3<f64>, table_z: f64) -> SceneContext {
    let camera_from_base = base_from_camera.inverse();
    let up = camera_from_base.rotation * Vector3::z();
    SceneContext {
        gravity: -up,
        table: Some(TablePlane { point: camera_from_base * Point3::new(0.0, 0.0, table_z), up: Unit::new_normalize(up) }),
        base_from_scene: *base_from_camera,
        viewpoint: Some(Point3::origin()),
        seen_surface: Arc::new([]),
    }
}

/// `context` with what the camera saw in `frame` over its table as the
/// planner's seen surface ([`seen_surface`]), the robot's own gripper left out
/// where the tool is at `camera_from_tool`.
pub fn seeing(context: &SceneContext, frame: &RgbdFrame, camera_from_tool: Option<&Isometry3<f64>>) -> SceneContext {
    let Some(table) = &context.table else { return context.clone() };
    SceneContext { seen_surface: seen_surface(frame, table, camera_from_tool).into(), ..context.clone() }
}

/// A box's footprint is refitted from its points only where at most this share
/// of its outline in the image borders something nearer ([`occluded_outline_fraction`]).
pub const MAX_OCCLUDED_OUTLINE: f64 = 0.05;

/// A box more occluded than that has the side across its hidden face
/// ([`completed_past_hidden_face`]), or where no one face is hidden its longer
/// horizontal side ([`lengthen_hidden_side`]), taken as at least this long:
/// past the gripper's stroke, so it is not closed across.
pub const HIDDEN_SIDE_AT_LEAST_M: f64 = 0.1;

/// Where a box's hidden side is the only one the gripper can close across,
/// the finger on the seen face comes down this far outside it **(decision)**:
/// the refined face is within a few millimetres ([`completed_past_hidden_face`]).
pub const SEEN_FACE_CLEARANCE_M: f64 = 0.003;

/// RCV's detections as GoalGrasp's objects (camera frame), with their
/// points cut afresh from the frame where RCV refined their box
/// ([`resegmented_points`]: the padded camera-image box's points in the final
/// box, less a neighbour's) and the share of their outline that borders something
/// nearer ([`SceneObject::hidden_outline`]), a box RCV could not refine rebuilt from its
/// points ([`unrefined_object_box`]; its frustum's, less those within [`NEIGHBOUR_MARGIN_M`]
/// of a refined neighbour's box where [`MIN_REBUILT_POINTS`] are left: a water bottle and a
/// large cylinder half hidden behind a large box and a larger cylinder had boxes rebuilt on
/// the object in front, wider than the stroke, seeds 4013 and 4020 of the occluded trials),
/// round objects' boxes completed on the unseen side, box-shaped objects'
/// leaning boxes levelled onto a face ([`levelled_box`]),
/// spheres', containers', flat rings', upright and lying cylinders', lying tools' and lying fruits' boxes refined
/// from their points, the table and the other detections' boxes ([`refine_box_among`]), boxes rebuilt on their footprint where at
/// most [`MAX_OCCLUDED_OUTLINE`] of their outline borders something nearer,
/// or where the depth image shows no level face of the footprint hidden
/// ([`hidden_face_shares`]: two phones and a medicine box with 4-12% of
/// their pixels hidden kept RCV's box, too wide for the stroke or for their
/// neighbours, seeds 3243, 3482 and 7321 of the trials)
/// (where neither holds, grown from the seen face past the one level face
/// the depth image shows hidden: of the seen top itself, whose other faces are
/// the object's own, or else of RCV's box turned to the seen top's yaw
/// ([`turned_to_seen_footprint`]), from the seen top where it shows that face
/// hidden too ([`completed_from_seen_top`]); where no one face is, RCV's turned
/// box with its longer level side taken as at least [`HIDDEN_SIDE_AT_LEAST_M`]),
/// a lying pen's one end the depth image shows hidden kept as its hidden side
/// ([`hidden_end`]; the planner looks past it where the seen part has no grasp),
/// and every upright box but a curved object's grown down onto the table
/// when it floats just above it ([`rest_on_table`]).
pub fn scene_objects(frame: &RgbdFrame, detections: &[Detection3d], context: &SceneContext) -> Vec<SceneObject> {
    detections
        .iter()
        .enumerate()
        .map(|(index, d)| {
            let others: Vec<OrientedBox3> =
                detections.iter().enumerate().filter(|(other, _)| *other != index).map(|(_, o)| o.box_in_camera).collect();
            // A box RCV refined takes its points afresh from the frame; one it could not keeps its frustum's,
            // less those a refined neighbour's box holds where enough are left.
            let points = if d.steps > 0 {
                resegmented_points(frame, d, &others)
            } else {
                let refined: Vec<OrientedBox3> = detections
                    .iter()
                    .enumerate()
                    .filter(|(other, o)| *other != index && o.steps > 0)
                    .map(|(_, o)| o.box_in_camera.grown(NEIGHBOUR_MARGIN_M))
                    .collect();
                let frustum = detection_points(frame, d);
                let unclaimed: Vec<Point3<f64>> = frustum.iter().copied().filter(|p| !refined.iter().any(|b| b.contains(p))).collect();
                if unclaimed.len() >= MIN_REBUILT_POINTS { unclaimed } else { frustum }
            };
            let hidden_outline = occluded_outline_fraction(&frame.depth_m, &d.pixels);
            // A detection RCV could not refine spans its whole frustum: its box is rebuilt from its points,
            // then completed and refined as RCV's own (a half-hidden pill bottle's rebuilt box held only
            // its seen half, 22 mm deep for 43 mm, seed 4067 of the occluded trials).
            let unrefined = (!d.converged && d.steps == 0)
                .then(|| Unit::try_new(context.gravity, 1e-12))
                .flatten()
                .and_then(|down| unrefined_object_box(&points, &Point3::origin(), &down, context.table.as_ref()));
            let detected = unrefined.unwrap_or(d.box_in_camera);
            let (completed, hidden_side) = ShapeFamily::of_class(&d.class)
                .map(|family| {
                    let symmetric = complete_symmetric_box(&detected, family, &Point3::origin(), &context.gravity);
                    // A box on the table lies on a face: RCV's lean is levelled out first.
                    let symmetric = if family == ShapeFamily::Box { levelled_box(&symmetric, &context.gravity) } else { symmetric };
                    // A box's footprint comes from its seen top, which an occluder cuts short.
                    let top_hidden = || hidden_outline.is_none_or(|f| f > MAX_OCCLUDED_OUTLINE);
                    let fitted = refine_box_among(&symmetric, family, &points, &context.gravity, context.table.as_ref(), &others);
                    let shares_of = |b: &OrientedBox3| hidden_face_shares(b, &frame.depth_m, &frame.intrinsics, &context.gravity);
                    let top_shares = (family == ShapeFamily::Box && top_hidden()).then(|| shares_of(&fitted));
                    // Where the occluder leaves every face of the seen top in view, the top is the footprint.
                    let none_hidden = |shares: &Option<Vec<_>>| shares.as_ref().is_some_and(|shares| hidden_faces(shares).is_empty());
                    let (refined, hidden_side) = if let Some(top_shares) = top_shares.filter(|shares| !none_hidden(shares)) {
                        // The seen top gives the yaw; RCV's box, turned to it, the sides where the seen top cannot.
                        let turned = turned_to_seen_footprint(&symmetric, &fitted, &context.gravity);
                        // A footprint that could not be fitted leaves RCV's box as it was: no seen top.
                        let seen_top = top_shares.as_deref().filter(|_| fitted != symmetric).map(|shares| (&fitted, shares));
                        let turned_shares = shares_of(&turned).unwrap_or_default();
                        match completed_from_seen_top(seen_top, &turned, &turned_shares, &others, HIDDEN_SIDE_AT_LEAST_M, XARM_GRIPPER.stroke_m, SEEN_FACE_CLEARANCE_M) {
                            Some((grown, outward)) => (grown, Some(outward)),
                            None => (lengthen_hidden_side(&turned, &context.gravity, HIDDEN_SIDE_AT_LEAST_M), None),
                        }
                    } else if family == ShapeFamily::Tool && shortest_length_m(&d.class).is_some() {
                        // A lying pen whose one end an occluder hides: the planner may look past it.
                        let hidden_end = shares_of(&fitted).and_then(|shares| hidden_end(&fitted, &shares)).map(|end| end.outward(&fitted));
                        (fitted, hidden_end)
                    } else {
                        (fitted, None)
                    };
                    // Curved objects' level boxes are not grown to the table:
                    // their generator fits the points inside the box, and a box
                    // grown to the table moved their grasps (12 more failed
                    // trials in 500 with it).
                    let grounded = match &context.table {
                        Some(table) if family != ShapeFamily::Curved => rest_on_table(&refined, &context.gravity, table),
                        _ => refined,
                    };
                    (grounded, hidden_side)
                })
                .unwrap_or((detected, None));
            SceneObject::new(d.class.clone(), d.score, completed).with_points(points).with_hidden_outline(hidden_outline).with_hidden_side(hidden_side)
        })
        .collect()
}

/// Before a grasp the fingers open this much wider than the grasp's width
/// (at most the stroke), metres **(decision)**; the planner checks the
/// fingers at that opening ([`grasp_opening`]). Opened fully (85 mm), a
/// pinch leaning 10 degrees about a pen's shaft lowered the far finger by
/// 7 mm, which the fit to the table took off the grasp's depth, and the pads
/// met the shaft above its widest; fingers opened less also keep further
/// from neighbours. Refined boxes are within a few millimetres across the
/// pinch. A 2 cm margin held 4 more of the 1,395 held-out grasp trials and 3
/// fewer of the 92 half-hidden ones (their boxes are narrow), so 3 cm.
pub const FINGER_OPENING_MARGIN_M: f64 = 0.03;

/// The opening the fingers take before `grasp`: its width plus
/// [`FINGER_OPENING_MARGIN_M`], or plus its own margin where the planner
/// narrowed it to clear a neighbour ([`Grasp::opening_margin_m`]), at most
/// the stroke.
pub fn grasp_opening(grasp: &Grasp) -> f64 {
    planner_config().collision.opening_of(grasp)
}

/// GoalGrasp's settings for the trials and the task worker: the 20 best
/// grasps, the fingers checked at [`grasp_opening`].
fn planner_config() -> GoalGraspConfig {
    let mut config = GoalGraspConfig { max_grasps: Some(20), ..GoalGraspConfig::default() };
    config.collision.opening_margin_m = FINGER_OPENING_MARGIN_M;
    config
}

/// Plans grasps for the best-scored object of `target` with `method`.
pub fn plan(
    method: GraspMethod,
    objects: &[SceneObject],
    target: &str,
    context: &SceneContext,
    kinematics: &XArm7Kinematics,
) -> anyhow::Result<ObjectGrasps> {
    let config = planner_config();
    let reach = reachable(kinematics);
    match method {
        GraspMethod::Goalgrasp => {
            let mut planner = GoalGrasp::new(config, reach);
            Ok(planner.request(GraspMode::TargetOnly, objects, context, target)?.grasps)
        }
        GraspMethod::PointLevel => {
            let index = objects
                .iter()
                .enumerate()
                .filter(|(_, o)| o.class == target)
                .max_by(|a, b| a.1.score.total_cmp(&b.1.score))
                .map(|(i, _)| i)
                .with_context(|| format!("no {target} detected"))?;
            Ok(antipodal_object_grasps(objects, index, None, context, &config, &AntipodalConfig::default(), &reach)?)
        }
    }
}

/// Options of `handover grasp`.
#[derive(Debug, Args)]
pub struct GraspArgs {
    /// A frame folder; needs `base_from_camera.json` (the table and the arm are in the base frame).
    #[arg(long)]
    pub frame: PathBuf,
    /// The class to grasp.
    #[arg(long)]
    pub target: String,
    /// Where to write the grasps (JSON, best first).
    #[arg(long)]
    pub out: PathBuf,
    /// Grasp from these boxes (the JSON `handover detect` writes) instead of running RCV.
    #[arg(long)]
    pub boxes: Option<PathBuf>,
    /// Draw the best grasps over the colour image into this PNG.
    #[arg(long)]
    pub preview: Option<PathBuf>,
    /// The 2D detectors for RCV.
    #[arg(long, value_enum, default_value_t = DetectorChoice::Onnx)]
    pub detector: DetectorChoice,
    /// The planner.
    #[arg(long, value_enum, default_value_t = GraspMethod::Goalgrasp)]
    pub method: GraspMethod,
}

/// A grasp as written for the user: the DESIGN record (camera frame) plus the
/// tool pose the arm is sent to, in the base frame.
#[derive(Debug, Serialize)]
struct GraspWithToolPose {
    #[serde(flatten)]
    grasp: GraspRecord,
    base_from_tool: [[f64; 4]; 4],
    /// How far the fingers open before closing, metres ([`grasp_opening`]).
    opening_m: f64,
}

#[derive(Debug, Serialize)]
struct GraspOutput {
    frame: String,
    target: String,
    method: GraspMethod,
    frame_in: &'static str,
    object_box: BoxRecord,
    grasps: Vec<GraspWithToolPose>,
}

fn boxes_from_file(path: &Path) -> anyhow::Result<Vec<SceneObject>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let json: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("{}: not JSON", path.display()))?;
    let list = json["detections"].as_array().with_context(|| format!("{}: no \"detections\" list", path.display()))?;
    list.iter()
        .enumerate()
        .map(|(i, d)| {
            let class = d["class"].as_str().with_context(|| format!("{}: detection {i} has no class", path.display()))?;
            let score = d["score"].as_f64().unwrap_or(1.0);
            let record: BoxRecord = serde_json::from_value(d["box"].clone())
                .with_context(|| format!("{}: detection {i} has no valid box", path.display()))?;
            let bbox = record.to_box().map_err(|e| anyhow::anyhow!("{}: detection {i}: {e}", path.display()))?;
            Ok(SceneObject::new(class, score, bbox))
        })
        .collect()
}

/// Runs `handover grasp`.
pub fn grasp(args: &GraspArgs) -> anyhow::Result<()> {
    let loaded = load_frame(&args.frame, args.detector)?;
    let base_from_camera = loaded
        .base_from_camera
        .with_context(|| format!("{} has no base_from_camera.json: grasps need the table and the arm's frame", args.frame.display()))?;
    let objects = match &args.boxes {
        Some(path) => boxes_from_file(path)?,
        None => {
            let config = rcv_config(None, Some(&base_from_camera))?;
            let rcv = Rcv { image_detector: loaded.detector.as_ref(), view_detector: loaded.detector.as_ref(), config };
            let output = rcv.detect(&loaded.frame, None)?;
            scene_objects(&loaded.frame, &output.detections, &scene_context(&base_from_camera, 0.0))
        }
    };
    // A frame folder does not say where the tool was: a gripper in view is taken as an obstacle.
    let context = seeing(&scene_context(&base_from_camera, 0.0), &loaded.frame, None);
    let kinematics = XArm7Kinematics::new();
    let planned = plan(args.method, &objects, &args.target, &context, &kinematics)?;
    let records: Vec<GraspWithToolPose> = planned
        .grasps
        .iter()
        .map(|g| GraspWithToolPose {
            grasp: GraspRecord::from(*g),
            base_from_tool: isometry_rows(&(base_from_camera * g.tool_pose(&XARM_GRIPPER))),
            opening_m: grasp_opening(g),
        })
        .collect();
    let json = GraspOutput {
        frame: args.frame.display().to_string(),
        target: args.target.clone(),
        method: args.method,
        frame_in: "camera",
        object_box: BoxRecord::from(&objects[planned.object].bbox),
        grasps: records,
    };
    std::fs::write(&args.out, serde_json::to_string_pretty(&json)? + "\n").with_context(|| format!("writing {}", args.out.display()))?;
    println!("{} grasps for the {} (best score {:.3})", planned.grasps.len(), args.target, planned.grasps.first().map_or(0.0, |g| g.score));
    if let Some(path) = &args.preview {
        let mut image = loaded.frame.color.clone();
        for (i, g) in planned.grasps.iter().take(5).enumerate().rev() {
            draw_grasp(&mut image, &loaded.frame.intrinsics, g, palette_color(i));
        }
        image.save(path).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// Draws a grasp as the gripper's outline: the two fingers and the palm bar.
pub fn draw_grasp(image: &mut image::RgbImage, intrinsics: &CameraIntrinsics, grasp: &Grasp, color: [u8; 3]) {
    let tool = grasp.tool_pose(&XARM_GRIPPER);
    let half = grasp.width.min(XARM_GRIPPER.stroke_m) / 2.0 + 0.005;
    let (tip, palm) = (XARM_GRIPPER.tcp_to_tip_m, XARM_GRIPPER.tcp_to_tip_m - XARM_GRIPPER.max_grasp_depth_m);
    let points = [
        Point3::new(0.0, -half, tip),
        Point3::new(0.0, -half, palm),
        Point3::new(0.0, half, palm),
        Point3::new(0.0, half, tip),
        Point3::new(0.0, 0.0, palm),
        Point3::new(0.0, 0.0, palm - 0.04),
    ]
    .map(|p| intrinsics.project(&(tool * p)));
    for (a, b) in [(0, 1), (1, 2), (2, 3), (4, 5)] {
        if let (Some(pa), Some(pb)) = (points[a], points[b]) {
            draw_line(image, pa, pb, color, 2);
        }
    }
}

/// Options of `handover sim grasp-trials`.
#[derive(Debug, Args)]
pub struct GraspTrialsArgs {
    /// Number of trials (one scene each).
    #[arg(long, default_value_t = 100)]
    pub trials: usize,
    /// Seed of the first scene; trial i uses seed + i.
    #[arg(long, default_value_t = 2000)]
    pub seed: u64,
    /// Objects per scene (default: 1 to 8 at random).
    #[arg(long)]
    pub objects: Option<usize>,
    /// Occlusion of the target (default: none requested).
    #[arg(long)]
    pub occlusion: Option<f64>,
    /// The planner.
    #[arg(long, value_enum, default_value_t = GraspMethod::Goalgrasp)]
    pub method: GraspMethod,
    /// Write the results as JSON here too.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Grasp attempts per trial, as the service makes them: after a grasp that
    /// holds nothing the gripper opens and backs off, the second attempt takes
    /// the plan's next grasp, the third and later ones detect and plan afresh.
    /// The report gives first-attempt success beside success within the attempts.
    #[arg(long, default_value_t = 1)]
    pub attempts: usize,
    /// RCV's 2D detectors: the simulator's labels (measures the planner on its
    /// own) or the shipped models (the whole pipeline).
    #[arg(long, value_enum, default_value_t = DetectorChoice::GroundTruth)]
    pub detector: DetectorChoice,
    /// Explain each trial from the simulator's ground truth (never seen by the
    /// planner): the detected box's error against the true one, the grasp
    /// rule's verdict on every planned grasp at its planned pose, how many of
    /// GoalGrasp's candidates on the target's true box the rule holds (could
    /// any grasp of its family fit here?), and each other object's true box
    /// beside the nearest detection's.
    #[arg(long)]
    pub diagnose: bool,
    /// RCV thresholds as a JSON file (any subset of the fields of `RcvConfig`,
    /// as `handover detect --config` takes), to measure a variant on the trials.
    #[arg(long)]
    pub rcv_config: Option<PathBuf>,
}

/// What `--diagnose` adds to a trial: ground truth against the plan.
#[derive(Debug, Clone, Serialize)]
pub struct TrialDiagnosis {
    /// Distance from the detected box's centre to the true one, metres.
    pub box_center_error_m: f64,
    /// The detected box's edge lengths, shortest first, metres.
    pub detected_size_m: [f64; 3],
    /// The true box's edge lengths, shortest first, metres.
    pub true_size_m: [f64; 3],
    /// The grasp rule's verdict on each planned grasp, best first ("holds" or the failure).
    pub planned_verdicts: Vec<String>,
    /// The best planned grasp in the target's true natural frame (T, X, Y,
    /// width, depth) and the rule's contacts there (point, normal), mm and unit vectors.
    pub first_grasp_in_object: Option<String>,
    /// The detected box (centre, size, axes) in the target's true natural frame.
    pub detected_box_in_object: String,
    /// The target's true box in its natural frame (centre, size, axes).
    pub true_box_in_object: String,
    /// The outward normal of the detected box's one level face an occluder
    /// hides, in the target's true natural frame, where one was found.
    pub hidden_side_in_object: Option<String>,
    /// The grasp rule's verdicts on GoalGrasp's candidates for the target's
    /// true box: whether the family's grasps could hold it at all, wherever
    /// the detection put it.
    pub true_box_grasps: Option<TrueBoxGrasps>,
    /// Each other object in the scene: its id and class, its true box (centre,
    /// edges and axes in the target's true natural frame, then the edges
    /// shortest first) and the nearest detection's (its class, centre error,
    /// centre, edges and axes), mm.
    pub neighbours: Vec<String>,
}

/// Candidates GoalGrasp generates on a target's true box for [`TrueBoxGrasps`].
pub const TRUE_BOX_CANDIDATES: usize = 2000;

/// How many of GoalGrasp's candidates on the target's true box (the
/// simulator's, in its natural frame, without points) the grasp rule holds,
/// every one tried at its pose with the fingers at [`grasp_opening`]: an
/// upper bound of the family's prior on this scene, before perception,
/// filters and reachability. None holding means no grasp of those kinds fits
/// the gripper between the target's neighbours.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct TrueBoxGrasps {
    /// Candidates generated ([`TRUE_BOX_CANDIDATES`], about).
    pub candidates: usize,
    /// Of them, those the grasp rule holds.
    pub holding: usize,
}

/// One trial's result.
#[derive(Debug, Clone, Serialize)]
pub struct TrialResult {
    /// Scene seed.
    pub seed: u64,
    /// Target class.
    pub class: String,
    /// Its shape family.
    pub family: String,
    /// Objects in the scene.
    pub objects: usize,
    /// Measured occlusion of the target.
    pub occlusion: f64,
    /// The target's narrowest horizontal width as it rests (its true mesh), metres.
    pub narrowest_width_m: f64,
    /// Whether that is wider than the gripper opens: no grasp can hold it,
    /// and the thesis leaves such objects out of its trials (Table 6.1, '/').
    /// The trial still runs and is reported; the rates over the targets
    /// within the gripper leave it out.
    pub larger_than_gripper: bool,
    /// Whether the target was held after a lift, within the attempts.
    pub success: bool,
    /// Attempts made (the successful one, or all of them).
    pub attempts: usize,
    /// Why not.
    pub failure: Option<String>,
    /// Score of the first executed grasp.
    pub score: Option<f64>,
    /// Grasps the planner returned.
    pub grasps: usize,
    /// RCV time for the whole scene, ms.
    pub rcv_ms: f64,
    /// Planning time for the target, ms.
    pub grasp_ms: f64,
    /// Ground-truth explanation (`--diagnose`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub diagnosis: Option<TrialDiagnosis>,
}

/// The failure's kind, for counting: the message without its parenthesised
/// details and without the words that carry numbers.
pub fn failure_kind(failure: &str) -> String {
    let mut depth = 0usize;
    let mut plain = String::with_capacity(failure.len());
    for c in failure.chars() {
        match c {
            '(' => depth += 1,
            ')' => depth = depth.saturating_sub(1),
            _ if depth == 0 => plain.push(c),
            _ => {}
        }
    }
    let words: Vec<&str> = plain.split_whitespace().filter(|w| !w.chars().any(|c| c.is_ascii_digit())).collect();
    words.join(" ")
}

fn diagnose(
    scene: &robot_io::sim::scene::Scene,
    target: &robot_io::sim::scene::SceneObject,
    objects: &[SceneObject],
    planned: Option<&ObjectGrasps>,
) -> Option<TrialDiagnosis> {
    let base_from_camera = scene.camera.base_from_camera;
    let index = planned.map(|p| p.object).or_else(|| {
        objects
            .iter()
            .enumerate()
            .filter(|(_, o)| o.class == target.class.name())
            .max_by(|a, b| a.1.score.total_cmp(&b.1.score))
            .map(|(i, _)| i)
    })?;
    let detected = &objects[index].bbox;
    let truth = target.box_in_base();
    let center = base_from_camera * detected.center;
    let sorted = |v: Vector3<f64>| {
        let mut a = [v.x, v.y, v.z];
        a.sort_by(f64::total_cmp);
        a
    };
    let (d, t) = (sorted(detected.size), sorted(truth.size));
    let rule = robot_io::sim::grasp_rule::GraspRule::default();
    let world = robot_io::sim::grasp_rule::GraspWorld::new(scene).ok();
    let object_from_base = target.base_from_object.inverse();
    let object_from_camera = object_from_base * base_from_camera;
    let mm = |p: &Point3<f64>| format!("({:.1}, {:.1}, {:.1})", p.x * 1e3, p.y * 1e3, p.z * 1e3);
    let dir = |v: &Vector3<f64>| format!("({:.2}, {:.2}, {:.2})", v.x, v.y, v.z);
    // A box's centre, edges and axes in the target's true frame, from the frame `object_from_box_frame` maps.
    let in_object = |b: &OrientedBox3, object_from_box_frame: &Isometry3<f64>| {
        let axes = object_from_box_frame.rotation.to_rotation_matrix() * b.rotation;
        let axes = (0..3).map(|i| dir(&axes.matrix().column(i).into_owned())).collect::<Vec<_>>().join(" ");
        (mm(&(object_from_box_frame * b.center)), mm(&Point3::from(b.size)), axes)
    };
    let (centre, size, axes) = in_object(detected, &object_from_camera);
    let detected_box_in_object = format!("centre {centre} size {size} axes {axes}");
    let (true_centre, true_size, true_axes) = in_object(&truth, &object_from_base);
    let true_box_in_object = format!("centre {true_centre} size {true_size} axes {true_axes}");
    let hidden_side_in_object = objects[index].hidden_side.map(|n| dir(&(object_from_camera.rotation * n)));
    let first_grasp_in_object = planned.and_then(|p| p.grasps.first()).map(|g| {
        let o = g.transformed(&object_from_camera);
        let pose = base_from_camera * g.tool_pose(&XARM_GRIPPER);
        let contacts = world
            .as_ref()
            .and_then(|w| rule.evaluate_in(w, target.id, &pose, grasp_opening(g)).ok())
            .and_then(|out| out.contacts)
            .map(|c| {
                c.iter()
                    .map(|c| format!("{} n {}", mm(&(object_from_base * c.point_in_base)), dir(&(object_from_base.rotation * c.normal_in_base))))
                    .collect::<Vec<_>>()
                    .join("; ")
            })
            .unwrap_or_default();
        format!(
            "T {} X {} Y {} w {:.1} d {:.1} contacts [{}]",
            mm(&o.translation),
            dir(&o.approach()),
            dir(&o.closing()),
            o.width * 1e3,
            o.depth * 1e3,
            contacts
        )
    });
    let planned_verdicts = planned
        .map_or(&[][..], |p| &p.grasps[..])
        .iter()
        .map(|g| {
            let pose = base_from_camera * g.tool_pose(&XARM_GRIPPER);
            match world.as_ref().map(|w| rule.evaluate_in(w, target.id, &pose, grasp_opening(g))) {
                Some(Ok(o)) if o.holds => "holds".to_string(),
                Some(Ok(o)) => o.failure.map_or_else(|| "?".into(), |f| f.to_string()),
                Some(Err(e)) => format!("rule error: {e}"),
                None => "no world".into(),
            }
        })
        .collect();
    let edges = |v: Vector3<f64>| {
        let [a, b, c] = sorted(v);
        format!("{:.0} x {:.0} x {:.0}", a * 1e3, b * 1e3, c * 1e3)
    };
    let neighbours = scene
        .objects
        .iter()
        .filter(|o| o.id != target.id)
        .map(|o| {
            let true_box = o.box_in_base();
            let nearest = objects
                .iter()
                .map(|d| (d, ((base_from_camera * d.bbox.center) - true_box.center).norm()))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .map_or_else(
                    || "no detection".to_string(),
                    |(d, error)| {
                        let (centre, size, axes) = in_object(&d.bbox, &object_from_camera);
                        format!("nearest detection {} off by {:.1}, at {centre}, size {size}, axes {axes}", d.class, error * 1e3)
                    },
                );
            let (centre, size, axes) = in_object(&true_box, &object_from_base);
            format!("{} {} at {centre}, size {size}, axes {axes}, {}; {nearest}", o.id, o.class.name(), edges(true_box.size))
        })
        .collect();
    let true_box_grasps = world.as_ref().and_then(|w| {
        let context = scene_context(&base_from_camera, scene.table.height);
        let object = SceneObject::new(target.class.name(), 1.0, truth.transformed(&base_from_camera.inverse()));
        let config = GoalGraspConfig { density: SamplingDensity { candidates_per_object: TRUE_BOX_CANDIDATES, seed: 0 }, ..planner_config() };
        let gravity = Unit::try_new(context.gravity, 1e-12)?;
        let (_, candidates) = generate_candidates(&object, &gravity, context.table.as_ref(), context.viewpoint.as_ref(), &config).ok()?;
        let holds = |g: &&Grasp| rule.evaluate_in(w, target.id, &(base_from_camera * g.tool_pose(&XARM_GRIPPER)), grasp_opening(g)).is_ok_and(|o| o.holds);
        Some(TrueBoxGrasps { candidates: candidates.len(), holding: candidates.iter().filter(holds).count() })
    });
    Some(TrialDiagnosis {
        true_box_grasps,
        neighbours,
        box_center_error_m: (center - truth.center).norm(),
        detected_size_m: d,
        true_size_m: t,
        planned_verdicts,
        first_grasp_in_object,
        detected_box_in_object,
        true_box_in_object,
        hidden_side_in_object,
    })
}

/// Success counts of a group.
#[derive(Debug, Default, Clone, Serialize)]
pub struct Tally {
    /// Trials.
    pub trials: usize,
    /// Successes.
    pub successes: usize,
}

impl Tally {
    fn add(&mut self, success: bool) {
        self.trials += 1;
        self.successes += usize::from(success);
    }
    fn rate(&self) -> f64 {
        if self.trials == 0 { 0.0 } else { self.successes as f64 / self.trials as f64 }
    }
}

/// The trials' report.
#[derive(Debug, Serialize)]
pub struct TrialsReport {
    /// The planner.
    pub method: GraspMethod,
    /// All trials, success within the attempts.
    pub overall: Tally,
    /// All trials, success at the first attempt.
    pub first_attempt: Tally,
    /// The trials whose target is within the gripper (the thesis' trials), success within the attempts.
    pub within_gripper: Tally,
    /// The same trials, success at the first attempt.
    pub within_gripper_first_attempt: Tally,
    /// Trials whose target is larger than the gripper, per class.
    pub larger_than_gripper: BTreeMap<String, usize>,
    /// Attempts allowed per trial.
    pub attempts: usize,
    /// The 2D detectors.
    pub detector: DetectorChoice,
    /// Per target class.
    pub per_class: BTreeMap<String, Tally>,
    /// Per shape family (thesis Table 6.1).
    pub per_family: BTreeMap<String, Tally>,
    /// Seeds whose scene the generator could not place (not counted as trials).
    pub skipped_seeds: Vec<u64>,
    /// Failures by kind (the failure message without its numbers).
    pub failure_kinds: BTreeMap<String, usize>,
    /// Executed grasps' stability scores in bins of 0.1 (thesis Table 6.2): count per bin.
    pub score_histogram: Vec<usize>,
    /// Median RCV time per scene, ms.
    pub median_rcv_ms: f64,
    /// Median planning time per target, ms.
    pub median_grasp_ms: f64,
    /// Every trial.
    pub trials: Vec<TrialResult>,
}

fn one_trial(
    seed: u64,
    args: &GraspTrialsArgs,
    kinematics: &XArm7Kinematics,
    models: Option<&CameraAndViewDetectors>,
) -> anyhow::Result<Option<TrialResult>> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x9a5b);
    let count = args.objects.unwrap_or_else(|| rng.random_range(1..=8));
    let request = SceneRequest { target_occlusion: args.occlusion.filter(|_| count > 1), ..SceneRequest::new(seed, count) };
    // A scene the generator cannot place is no trial of the grasp: skipped and reported.
    let Ok(generated) = generate(&request) else { return Ok(None) };
    let scene = generated.scene.clone();
    let target = scene.object(TARGET_ID).context("target")?.clone();
    let cell = SimCell::new(scene.clone(), seed);
    let fit = robot_io::sim::graspable::gripper_fit(&target, XARM_GRIPPER.stroke_m);
    let mut result = TrialResult {
        seed,
        class: target.class.name().into(),
        family: target.family().name().into(),
        objects: count,
        occlusion: generated.target_occlusion,
        narrowest_width_m: fit.narrowest_width_m,
        larger_than_gripper: !fit.fits,
        success: false,
        attempts: 0,
        failure: None,
        score: None,
        grasps: 0,
        rcv_ms: 0.0,
        grasp_ms: 0.0,
        diagnosis: None,
    };
    let base_from_camera = scene.camera.base_from_camera;
    let context = scene_context(&base_from_camera, scene.table.height);
    // Detects and plans on a frame of the cell as it is now.
    let mut perception = SimPerception::with_detectors(cell.clone(), models.cloned(), rcv_config(args.rcv_config.as_deref(), Some(&base_from_camera))?);
    let mut perceive_and_plan = |result: &mut TrialResult| -> anyhow::Result<anyhow::Result<ObjectGrasps>> {
        let mut perceived = perception.perceive(Some(target.class.name()))?;
        let camera_from_tool = base_from_camera.inverse() * cell.arm().tool_pose()?;
        perceived.drop_own_gripper(&camera_from_tool);
        let objects = scene_objects(&perceived.frame, &perceived.detections, &context);
        let start = Instant::now();
        let context = seeing(&context, &perceived.frame, Some(&camera_from_tool));
        let planned = plan(args.method, &objects, target.class.name(), &context, kinematics);
        if result.attempts == 0 {
            // The timings are the first perception's, before any attempt.
            (result.rcv_ms, result.grasp_ms) = (perceived.rcv_ms, start.elapsed().as_secs_f64() * 1000.0);
        }
        if args.diagnose && result.diagnosis.is_none() {
            result.diagnosis = diagnose(&scene, &target, &objects, planned.as_ref().ok());
        }
        Ok(planned)
    };
    let mut planned = match perceive_and_plan(&mut result)? {
        Ok(p) => p,
        Err(e) => {
            result.failure = Some(format!("no grasp: {e:#}"));
            return Ok(Some(result));
        }
    };
    result.grasps = planned.grasps.len();
    let (mut arm, mut gripper) = (cell.arm(), cell.gripper());
    let mut tried: Vec<Isometry3<f64>> = Vec::new();
    for attempt in 1..=args.attempts.max(1) {
        if attempt >= 3 {
            match perceive_and_plan(&mut result)? {
                Ok(p) => planned = p,
                Err(e) => {
                    result.failure = Some(format!("no grasp on attempt {attempt}: {e:#}"));
                    return Ok(Some(result));
                }
            }
        }
        result.attempts = attempt;
        match attempt_grasp(&cell, &mut arm, &mut gripper, &planned.grasps, &base_from_camera, &mut tried, &target, scene.table.height, kinematics)? {
            GraspAttempt::Held { score } => {
                result.score = result.score.or(Some(score));
                result.success = true;
                result.failure = None;
                return Ok(Some(result));
            }
            GraspAttempt::Executed { score, failure, retry } => {
                result.score = result.score.or(Some(score));
                result.failure = Some(if attempt > 1 { format!("{failure} (attempt {attempt})") } else { failure });
                if !retry {
                    return Ok(Some(result));
                }
            }
            GraspAttempt::Unreachable => {
                if result.score.is_none() {
                    result.failure = Some("the arm could reach none of the grasps".into());
                }
                // Only a fresh detection after a failed grasp (the target may have moved) can change the plan.
                if attempt == 1 || attempt >= 3 || args.attempts < 3 {
                    return Ok(Some(result));
                }
            }
        }
    }
    Ok(Some(result))
}

/// How one grasp attempt ended.
enum GraspAttempt {
    /// The target was lifted by a grasp of this score.
    Held { score: f64 },
    /// A grasp was executed and failed; `retry` when the cell is in a state to try again.
    Executed { score: f64, failure: String, retry: bool },
    /// No untried grasp could be reached.
    Unreachable,
}

/// Grasps closer than this to one tried before count as the same grasp (metres, radians).
const SAME_GRASP_M: f64 = 0.01;
const SAME_GRASP_RAD: f64 = 0.2;

/// Executes the best reachable grasp not tried yet: pre-grasp, grasp, close, lift;
/// on a failure that left the target on the table, opens and backs off to the pre-grasp.
#[allow(clippy::too_many_arguments)]
fn attempt_grasp(
    cell: &SimCell,
    arm: &mut impl Arm,
    gripper: &mut impl Gripper,
    grasps: &[Grasp],
    base_from_camera: &Isometry3<f64>,
    tried: &mut Vec<Isometry3<f64>>,
    target: &robot_io::sim::scene::SceneObject,
    table_z: f64,
    kinematics: &XArm7Kinematics,
) -> anyhow::Result<GraspAttempt> {
    let limits = MotionLimits { max_speed_m_s: 0.25, max_acceleration_m_s2: 0.5, max_angular_speed_rad_s: 1.5 };
    let is_tried = |pose: &Isometry3<f64>| {
        tried.iter().any(|t| (t.translation.vector - pose.translation.vector).norm() < SAME_GRASP_M && t.rotation.angle_to(&pose.rotation) < SAME_GRASP_RAD)
    };
    // The best grasp the arm can move to; a refused path falls back to the next.
    for g in grasps {
        let grasp_in_base = base_from_camera * g.tool_pose(&XARM_GRIPPER);
        if is_tried(&grasp_in_base) {
            continue;
        }
        let pre_in_base = base_from_camera * g.pre_grasp_tool_pose(&XARM_GRIPPER, PRE_GRASP_M);
        let lift = raised(&grasp_in_base, LIFT_M);
        // The whole pick (to the pre-grasp, down to the grasp, up with the object) is checked
        // before anything moves, as the task worker does: a grasp the arm could close on but not
        // lift is passed over.
        let (now, joints) = (arm.tool_pose()?, arm.joint_positions()?);
        if straight_legs_joints(kinematics, &now, &joints, &[pre_in_base, grasp_in_base, lift]).is_err() {
            continue;
        }
        if arm.move_to(&pre_in_base, &limits).is_err() {
            continue;
        }
        cell.settle();
        gripper.close_to(grasp_opening(g))?;
        cell.settle();
        if arm.move_to(&grasp_in_base, &limits).is_err() {
            continue;
        }
        cell.settle();
        tried.push(grasp_in_base);
        gripper.close_to(0.0)?;
        cell.settle();
        if let Err(e) = arm.move_to(&lift, &limits) {
            return Ok(GraspAttempt::Executed { score: g.score, failure: format!("lift refused: {e}"), retry: false });
        }
        cell.settle();
        let held = cell.held_object();
        let now = cell.scene_now();
        let lifted = held.and_then(|h| now.object(h.id)).map(|o| (o.class, ObjectShape::new(o).lowest_point_z()));
        let failure = match lifted {
            Some((class, lowest)) if class == target.class && lowest > table_z + 0.5 * LIFT_M => return Ok(GraspAttempt::Held { score: g.score }),
            // Another object in the hand: putting it back is not part of the trial.
            Some((class, _)) if class != target.class => {
                return Ok(GraspAttempt::Executed { score: g.score, failure: format!("lifted a {} instead", class.name()), retry: false });
            }
            _ => cell.last_grasp().and_then(|(_, o)| o.failure.map(|f| f.to_string())).unwrap_or_else(|| "nothing held".into()),
        };
        // Let go and back off before the next attempt.
        gripper.close_to(grasp_opening(g))?;
        cell.settle();
        let retreat = arm.move_to(&pre_in_base, &limits).is_ok();
        cell.settle();
        return Ok(GraspAttempt::Executed { score: g.score, failure, retry: retreat });
    }
    Ok(GraspAttempt::Unreachable)
}

/// Runs the trials.
pub fn grasp_trials(args: &GraspTrialsArgs) -> anyhow::Result<TrialsReport> {
    if args.trials == 0 {
        bail!("--trials must be at least 1");
    }
    if let Some(path) = &args.rcv_config {
        rcv_config(Some(path), None)?; // a bad file fails before the scenes are made
    }
    let kinematics = XArm7Kinematics::new();
    let models = match args.detector {
        DetectorChoice::GroundTruth => None,
        DetectorChoice::Onnx => {
            let (camera, view) = crate::robot::perception::model_paths();
            Some(crate::robot::perception::load_models(&camera, &view)?)
        }
    };
    let mut trials = Vec::with_capacity(args.trials);
    let mut skipped_seeds = Vec::new();
    for i in 0..args.trials {
        let seed = args.seed + i as u64;
        match one_trial(seed, args, &kinematics, models.as_ref())? {
            Some(t) => trials.push(t),
            None => skipped_seeds.push(seed),
        }
        if (i + 1) % 25 == 0 || i + 1 == args.trials {
            let done = trials.iter().filter(|t| t.success).count();
            eprintln!("trial {}/{}: {done} successes so far", i + 1, args.trials);
        }
    }
    let mut report = TrialsReport {
        method: args.method,
        overall: Tally::default(),
        first_attempt: Tally::default(),
        within_gripper: Tally::default(),
        within_gripper_first_attempt: Tally::default(),
        larger_than_gripper: BTreeMap::new(),
        attempts: args.attempts.max(1),
        detector: args.detector,
        per_class: BTreeMap::new(),
        per_family: BTreeMap::new(),
        skipped_seeds,
        failure_kinds: BTreeMap::new(),
        score_histogram: vec![0; 10],
        median_rcv_ms: 0.0,
        median_grasp_ms: 0.0,
        trials: Vec::new(),
    };
    for t in &trials {
        report.overall.add(t.success);
        report.first_attempt.add(t.success && t.attempts == 1);
        if t.larger_than_gripper {
            *report.larger_than_gripper.entry(t.class.clone()).or_default() += 1;
        } else {
            report.within_gripper.add(t.success);
            report.within_gripper_first_attempt.add(t.success && t.attempts == 1);
        }
        report.per_class.entry(t.class.clone()).or_default().add(t.success);
        report.per_family.entry(t.family.clone()).or_default().add(t.success);
        if let Some(f) = &t.failure {
            *report.failure_kinds.entry(failure_kind(f)).or_default() += 1;
        }
        if let Some(score) = t.score {
            report.score_histogram[((score * 10.0).floor() as usize).min(9)] += 1;
        }
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(0.0)
    };
    report.median_rcv_ms = median(trials.iter().map(|t| t.rcv_ms).collect());
    report.median_grasp_ms = median(trials.iter().map(|t| t.grasp_ms).collect());
    report.trials = trials;
    Ok(report)
}

/// Runs `handover sim grasp-trials` and prints the tables.
pub fn run_grasp_trials(args: &GraspTrialsArgs) -> anyhow::Result<()> {
    let report = grasp_trials(args)?;
    // "a/b targets held (r%) within n attempt(s), c/d (s%) at the first"
    let held = |within: &Tally, first: &Tally| {
        format!(
            "{}/{} targets held ({:.1}%) within {} attempt(s), {}/{} ({:.1}%) at the first",
            within.successes,
            within.trials,
            100.0 * within.rate(),
            report.attempts,
            first.successes,
            first.trials,
            100.0 * first.rate()
        )
    };
    println!(
        "{:?} with {:?} detectors: {}; median RCV {:.1} ms per scene, planning {:.2} ms per target",
        report.method,
        report.detector,
        held(&report.overall, &report.first_attempt),
        report.median_rcv_ms,
        report.median_grasp_ms
    );
    let excluded: usize = report.larger_than_gripper.values().sum();
    println!(
        "within the gripper (the thesis' trials, Table 6.1): {}",
        held(&report.within_gripper, &report.within_gripper_first_attempt)
    );
    if excluded > 0 {
        let classes: Vec<String> = report.larger_than_gripper.iter().map(|(c, n)| format!("{n} {c}")).collect();
        println!(
            "larger than the gripper ({:.0} mm) across every horizontal line, so no grasp can hold them: {excluded} targets ({})",
            XARM_GRIPPER.stroke_m * 1e3,
            classes.join(", ")
        );
    }
    if !report.skipped_seeds.is_empty() {
        println!("skipped (scene could not be generated): seeds {:?}", report.skipped_seeds);
    }
    println!("per family:");
    for (family, t) in &report.per_family {
        println!("  {family:<10} {:>4}/{:<4} {:>6.1}%", t.successes, t.trials, 100.0 * t.rate());
    }
    println!("per class:");
    for (class, t) in &report.per_class {
        println!("  {class:<15} {:>4}/{:<4} {:>6.1}%", t.successes, t.trials, 100.0 * t.rate());
    }
    println!("stability score of executed grasps (bins of 0.1): {:?}", report.score_histogram);
    if !report.failure_kinds.is_empty() {
        println!("failures by kind:");
        for (kind, n) in &report.failure_kinds {
            println!("  {n:>4}  {kind}");
        }
    }
    let failures: Vec<&TrialResult> = report.trials.iter().filter(|t| !t.success).collect();
    if !failures.is_empty() {
        println!("failures:");
        for t in failures.iter().take(20) {
            println!("  seed {} {}: {}", t.seed, t.class, t.failure.as_deref().unwrap_or("?"));
        }
    }
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&report)? + "\n").with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use handover_core::OrientedBox3;
    use robot_io::sim::catalog::ObjectClass;

    type OrientedBoxPair = (OrientedBox3, OrientedBox3);

    /// The scene of `request`, its planning context and what RCV perceived of
    /// it, driven by the simulator's labels.
    fn perceived_scene(request: &SceneRequest) -> (robot_io::sim::scene::Scene, SceneContext, crate::robot::perception::Perceived) {
        let scene = generate(request).expect("scene").scene;
        let base_from_camera = scene.camera.base_from_camera;
        let context = scene_context(&base_from_camera, scene.table.height);
        let cell = SimCell::new(scene.clone(), request.seed);
        let mut perception = SimPerception::new(cell, rcv_config(None, Some(&base_from_camera)).expect("config"));
        let perceived = perception.perceive(None).expect("perceives");
        (scene, context, perceived)
    }

    /// A standing cylinder half hidden behind a larger one.
    fn half_hidden_cylinder() -> SceneRequest {
        SceneRequest {
            classes: vec![ObjectClass::SmallCylinder, ObjectClass::LargeCylinder],
            target_occlusion: Some(0.5),
            ..SceneRequest::new(12, 2)
        }
    }

    /// The target's box as GoalGrasp plans on it (base frame), its true box and its object,
    /// RCV driven by the simulator's labels.
    fn planned_target_box(request: &SceneRequest) -> (OrientedBoxPair, SceneObject) {
        let (scene, context, perceived) = perceived_scene(request);
        let base_from_camera = scene.camera.base_from_camera;
        let target = scene.object(TARGET_ID).expect("target");
        let objects = scene_objects(&perceived.frame, &perceived.detections, &context);
        let (index, _) = objects
            .iter()
            .enumerate()
            .filter(|(_, o)| o.class == target.class.name())
            .min_by(|a, b| {
                let d = |o: &SceneObject| ((base_from_camera * o.bbox.center) - target.box_in_base().center).norm();
                d(a.1).total_cmp(&d(b.1))
            })
            .expect("the target is detected");
        ((objects[index].bbox.transformed(&base_from_camera), target.box_in_base()), objects[index].clone())
    }

    /// The box's horizontal edges, longest first.
    fn footprint(b: &OrientedBox3) -> (f64, f64) {
        let m = b.rotation.matrix();
        let mut edges: Vec<f64> = (0..3).filter(|i| m.column(*i).z.abs() < 0.5).map(|i| b.size[i]).collect();
        edges.sort_by(|a, b| b.total_cmp(a));
        (edges[0], edges[1])
    }

    #[test]
    fn the_fingers_open_a_margin_wider_than_the_grasp_and_never_past_the_stroke() {
        let grasp = |width: f64| {
            Grasp::from_axes(&Vector3::z(), &Vector3::y(), Point3::origin(), width, 0.01).expect("a grasp")
        };
        assert!((grasp_opening(&grasp(0.01)) - (0.01 + FINGER_OPENING_MARGIN_M)).abs() < 1e-12);
        assert_eq!(grasp_opening(&grasp(0.07)), XARM_GRIPPER.stroke_m);
    }

    #[test]
    fn a_cup_whose_box_is_off_by_a_millimetre_and_a_half_is_held_around_its_body() {
        // A rim pinch's inner pad sits flush on the concave inner wall only when the pinch is
        // centred on the axis to about a millimetre; around the body each pad touches the
        // convex outer wall where its normal is the pad's, wherever the centre lies.
        let kinematics = XArm7Kinematics::new();
        let rule = robot_io::sim::grasp_rule::GraspRule::default();
        for seed in [11, 12, 13] {
            let request = SceneRequest { classes: vec![ObjectClass::Cup], ..SceneRequest::new(seed, 1) };
            let scene = generate(&request).expect("scene").scene;
            let base_from_camera = scene.camera.base_from_camera;
            let context = scene_context(&base_from_camera, scene.table.height);
            let mut perception = SimPerception::new(SimCell::new(scene.clone(), seed), rcv_config(None, Some(&base_from_camera)).expect("config"));
            let perceived = perception.perceive(None).expect("perceives");
            let mut objects = scene_objects(&perceived.frame, &perceived.detections, &context);
            assert_eq!(objects.len(), 1, "seed {seed}: one cup");
            // 1.5 mm off across the view, level.
            let across = base_from_camera.inverse() * Vector3::new(0.0, 1.0, 0.0);
            objects[0].bbox.center += across * 1.5e-3;
            let target = scene.object(TARGET_ID).expect("target");
            let planned = plan(GraspMethod::Goalgrasp, &objects, "cup", &context, &kinematics).expect("planned");
            let best = planned.grasps.first().expect("a grasp");
            assert!((best.width - target.size.x).abs() < 6e-3, "seed {seed}: the best grasp closes {} m across a cup {} m wide", best.width, target.size.x);
            let world = robot_io::sim::grasp_rule::GraspWorld::new(&scene).expect("world");
            let outcome = rule.evaluate_in(&world, target.id, &(base_from_camera * best.tool_pose(&XARM_GRIPPER)), grasp_opening(best)).expect("evaluated");
            assert!(outcome.holds, "seed {seed}: {:?}", outcome.failure);
        }
    }

    #[test]
    fn the_diagnosis_counts_grasps_that_would_hold_on_the_true_box_and_none_on_a_book_wider_than_the_stroke() {
        for (class, some_hold) in [(ObjectClass::Cup, true), (ObjectClass::Lemon, true), (ObjectClass::Book, false)] {
            let request = SceneRequest { classes: vec![class], ..SceneRequest::new(11, 1) };
            let scene = generate(&request).expect("scene").scene;
            let target = scene.object(TARGET_ID).expect("target").clone();
            let camera_from_base = scene.camera.base_from_camera.inverse();
            let objects = vec![SceneObject::new(class.name(), 1.0, target.box_in_base().transformed(&camera_from_base))];
            let diagnosis = diagnose(&scene, &target, &objects, None).expect("a diagnosis");
            let counted = diagnosis.true_box_grasps.expect("counted");
            assert!(counted.candidates >= TRUE_BOX_CANDIDATES * 9 / 10, "{}: {counted:?}", class.name());
            assert_eq!(counted.holding > 0, some_hold, "{}: {counted:?}", class.name());
        }
    }

    #[test]
    fn a_pen_half_hidden_beside_a_large_cylinder_is_grasped_past_the_end_the_depth_image_shows_hidden() {
        let kinematics = XArm7Kinematics::new();
        let rule = robot_io::sim::grasp_rule::GraspRule::default();
        // Seeds where every grasp on the seen part of the pen meets the cylinder.
        const SEEDS: [u64; 4] = [19, 20, 44, 83];
        for seed in SEEDS {
            let request =
                SceneRequest { classes: vec![ObjectClass::Pen, ObjectClass::LargeCylinder], target_occlusion: Some(0.5), ..SceneRequest::new(seed, 2) };
            let (scene, context, perceived) = perceived_scene(&request);
            let base_from_camera = scene.camera.base_from_camera;
            let target = scene.object(TARGET_ID).expect("target");
            let truth = target.box_in_base();
            let mut objects = scene_objects(&perceived.frame, &perceived.detections, &context);
            let index = objects.iter().position(|o| o.class == "pen").expect("the pen is detected");
            let seen = objects[index].bbox.transformed(&base_from_camera);
            let outward = base_from_camera.rotation * objects[index].hidden_side.expect("the depth image shows the end the cylinder hides");
            // Along the shaft, towards the part the camera does not see.
            let shaft = truth.rotation.matrix().column(truth.size.imax()).into_owned();
            assert!(outward.dot(&shaft).abs() > 0.95, "seed {seed}: {outward:?} is not along the shaft {shaft:?}");
            assert!(outward.dot(&(truth.center - seen.center)) > 0.01, "seed {seed}: the pen goes on the other way");
            let planned = plan(GraspMethod::Goalgrasp, &objects, "pen", &context, &kinematics).expect("grasps past the hidden end");
            let best = planned.grasps.first().expect("a grasp");
            let world = robot_io::sim::grasp_rule::GraspWorld::new(&scene).expect("world");
            let outcome = rule.evaluate_in(&world, target.id, &(base_from_camera * best.tool_pose(&XARM_GRIPPER)), grasp_opening(best)).expect("evaluated");
            assert!(outcome.holds, "seed {seed}: {:?}", outcome.failure);
            // Without the hidden end, none.
            objects[index].hidden_side = None;
            assert!(plan(GraspMethod::Goalgrasp, &objects, "pen", &context, &kinematics).is_err(), "seed {seed}: the seen box has a grasp");
        }
    }

    #[test]
    fn a_lying_pen_is_planned_on_a_box_along_its_shaft_as_thick_as_it() {
        for seed in [11, 12, 13, 14] {
            let request = SceneRequest { classes: vec![ObjectClass::Pen], ..SceneRequest::new(seed, 1) };
            let ((planned, truth), _) = planned_target_box(&request);
            let shaft = |b: &OrientedBox3| b.rotation.matrix().column(b.size.imax()).into_owned();
            let turn = shaft(&planned).dot(&shaft(&truth)).abs().min(1.0).acos().to_degrees();
            // RCV's boxes of the pens of seeds 11-13 (the simulator's labels) are 1.7-3.4 degrees off; the
            // camera model's were up to 15 on the grasp trials.
            assert!(turn < 1.5, "seed {seed}: the box is {turn:.1} degrees off the pen's shaft");
            let (across, true_across) = (footprint(&planned).1, footprint(&truth).1);
            assert!((across - true_across).abs() < 3.5e-3, "seed {seed}: {across} wide for a pen {true_across} wide");
        }
    }

    #[test]
    fn a_detection_rcv_could_not_refine_is_rebuilt_from_its_points_then_completed_as_round() {
        // A standing cylinder half hidden behind another.
        let (scene, context, perceived) = perceived_scene(&half_hidden_cylinder());
        let base_from_camera = scene.camera.base_from_camera;
        // The target's detection as one RCV could not refine: it keeps its frustum's points.
        let target_class = scene.object(TARGET_ID).expect("target").class.name();
        let found = perceived.detections.iter().find(|d| d.class == target_class).expect("the target is detected");
        let detection = Detection3d { converged: false, steps: 0, ..found.clone() };
        let down = Unit::new_normalize(context.gravity);
        let points = detection_points(&perceived.frame, &detection);
        let rebuilt = unrefined_object_box(&points, &Point3::origin(), &down, context.table.as_ref()).expect("rebuilt");
        let planned = scene_objects(&perceived.frame, std::slice::from_ref(&detection), &context)[0].bbox;
        let diameter = scene.object(TARGET_ID).expect("target").size.x;
        let level = |b: &OrientedBox3| footprint(&b.transformed(&base_from_camera));
        // The points' own box holds the seen part of the cylinder; the planned one its whole section.
        assert!(level(&rebuilt).1 < 0.75 * diameter, "{:?} for a cylinder {diameter} m across", level(&rebuilt));
        let (long, short) = level(&planned);
        assert!((long - diameter).abs() < 4e-3 && (short - diameter).abs() < 4e-3, "{long} x {short} for a cylinder {diameter} m across");
    }

    #[test]
    fn a_detection_rcv_could_not_refine_is_rebuilt_from_the_points_its_refined_neighbours_do_not_hold() {
        // A standing cylinder half hidden behind another, its detection one RCV could not refine
        // whose pixels are its camera-image box's: the cylinder in front fills much of them.
        let (scene, context, perceived) = perceived_scene(&half_hidden_cylinder());
        let base_from_camera = scene.camera.base_from_camera;
        let target = scene.object(TARGET_ID).expect("target");
        let found = perceived.detections.iter().find(|d| d.class == target.class.name()).expect("the target is detected");
        let front = perceived.detections.iter().find(|d| d.class != target.class.name() && d.steps > 0).expect("the cylinder in front");
        let b = &found.image_box;
        let pixels: Vec<(u32, u32)> =
            (b.y_min.floor() as u32..b.y_max.ceil() as u32).flat_map(|v| (b.x_min.floor() as u32..b.x_max.ceil() as u32).map(move |u| (u, v))).collect();
        let unrefined = Detection3d { converged: false, steps: 0, pixels, ..found.clone() };
        let in_front: usize = detection_points(&perceived.frame, &unrefined).iter().filter(|p| front.box_in_camera.contains(p)).count();
        assert!(in_front > 100, "the cylinder in front shows in the target's pixels ({in_front} points)");
        let planned = scene_objects(&perceived.frame, &[unrefined, front.clone()], &context)[0].bbox.transformed(&base_from_camera);
        let truth = target.box_in_base();
        let (long, short) = footprint(&planned);
        let diameter = target.size.x;
        assert!((long - diameter).abs() < 5e-3 && (short - diameter).abs() < 5e-3, "{long} x {short} for a cylinder {diameter} m across");
        let off = (planned.center - truth.center).xy().norm();
        assert!(off < 5e-3, "{off} m off the cylinder's axis");
    }

    #[test]
    fn a_phone_in_the_open_is_planned_on_its_footprint_and_a_half_hidden_one_from_its_seen_end() {
        for seed in [11, 12, 13] {
            let request = SceneRequest { classes: vec![ObjectClass::Phone], ..SceneRequest::new(seed, 1) };
            let ((planned, truth), _) = planned_target_box(&request);
            // The width the gripper closes across and the length within 4%
            // (the sides' points and the depth noise make the width 2-3 mm
            // long; a box a few degrees off the phone's yaw is 10-30% wide).
            let (planned, truth) = (footprint(&planned), footprint(&truth));
            let within = |estimate: f64, true_edge: f64| (estimate / true_edge - 1.0).abs() < 0.04;
            assert!(within(planned.1, truth.1) && within(planned.0, truth.0), "seed {seed}: {planned:?} against {truth:?}");
        }
        // 40% hidden behind a bottle, the seen top is no footprint: the box is
        // RCV's turned to the seen top's yaw and grown from the end that is
        // seen past the end the bottle hides, its length taken past the
        // stroke (the phone is 15 cm long).
        let request = SceneRequest {
            classes: vec![ObjectClass::Phone, ObjectClass::WaterBottle],
            target_occlusion: Some(0.4),
            ..SceneRequest::new(30, 2)
        };
        let ((planned, truth), object) = planned_target_box(&request);
        assert!(footprint(&truth).0 > 0.14, "the target is the phone: {truth:?}");
        assert!(object.hidden_side.is_some(), "the depth image shows the end the bottle hides");
        assert!(footprint(&planned).0 >= HIDDEN_SIDE_AT_LEAST_M - 1e-9, "not closed across its length: {planned:?}");
        // Closed across its width: RCV's box turned a few degrees off the phone's yaw is wider, but within the stroke.
        let width = footprint(&planned).1;
        assert!(width > footprint(&truth).1 - 2e-3 && width < XARM_GRIPPER.stroke_m, "{planned:?} against {truth:?}");
        // The two ends along the phone's length: the seen one is where the phone's is.
        let axes = truth.rotation.matrix();
        let long = (0..3).filter(|i| axes.column(*i).z.abs() < 0.5).max_by(|x, y| truth.size[*x].total_cmp(&truth.size[*y])).expect("level axes");
        let direction = axes.column(long).into_owned();
        let ends = |b: &OrientedBox3| {
            let (middle, half) = (b.center.coords.dot(&direction), (b.size.component_mul(&(b.rotation.inverse() * direction))).abs().sum() / 2.0);
            (middle - half, middle + half)
        };
        let (planned_ends, true_ends) = (ends(&planned), ends(&truth));
        let end_error = (planned_ends.0 - true_ends.0).abs().min((planned_ends.1 - true_ends.1).abs());
        assert!(end_error < 5e-3, "the seen end {end_error} m off: {planned_ends:?} against {true_ends:?}");
    }
}

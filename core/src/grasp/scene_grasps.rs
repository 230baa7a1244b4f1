//! Grasps for a scene (thesis 6.4.6, Alg. 4) in the two modes of 6.5.3.
//!
//! For each detected object: the class picks the generator (Table 6.1),
//! candidates are filtered (Eq. 6.1-6.4 and the gripper collision check),
//! scored by Eq. 6.5 times the detection confidence, sorted best first, and
//! kept where the arm reaches both the pre-grasp and the grasp pose.
//! Reachability is checked last and in score order, because inverse
//! kinematics is the expensive test; [`GoalGraspConfig::max_grasps`] stops it
//! early once enough grasps are kept.
//!
//! # Modes (6.5.3)
//!
//! - **Mode 1** ([`GraspMode::PrecomputeScene`]): grasps for every object are
//!   computed once and requests are answered from that cache until the scene
//!   changes. The scene is unchanged when the context (gravity, table,
//!   camera-to-base transform) is the same and every current detection
//!   matches a cached one one-to-one: same class and oriented 3D IoU at
//!   least [`GoalGraspConfig::scene_change_iou`] (default
//!   [`DEFAULT_SCENE_CHANGE_IOU`] = 0.75: a 6 cm cube that moves 1 cm along an
//!   edge has IoU 0.71 and counts as moved, while a few millimetres of
//!   detection jitter do not). Cached objects that disappeared do not
//!   invalidate the cache: an object grasped and carried away only frees
//!   space, so the other objects' cached grasps stay collision-free (this
//!   is what Table 6.3's zero times for mode 1's later requests show). A new
//!   or moved object recomputes the whole scene.
//! - **Mode 2** ([`GraspMode::TargetOnly`]): only detections of the requested
//!   class are grasped, fresh on every request, with every other detection
//!   as an obstacle. The cache is neither read nor written.
//!
//! # Obstacles
//!
//! Every other detection is an obstacle (Eq. 6.4 and the collision check),
//! except one whose box holds the target's own seen points
//! ([`holds_the_points`]): two solid objects cannot share that space, so such
//! a box is the target detected twice or a box that spans it. Where the
//! points lie at one end of it, the box is only too long there, and it is
//! cut back to clear them and stays an obstacle ([`trimmed_clear_of`]). A
//! box, banana or cucumber partly hidden ([`MAX_HIDDEN_OUTLINE_FOR_CLEARANCE`])
//! has sides the camera did not see whole, so its grasps open the fingers to
//! the stroke wherever that clears everything ([`opens_wide_when_hidden`]). When Eq. 6.4
//! drops every candidate, those it alone dropped are kept if the gripper
//! collision check clears them ([`GoalGraspConfig::near_neighbour_fallback`]);
//! when still none is kept, those whose gripper hit another object's box are
//! retried reaching less deep ([`GoalGraspConfig::shallower_near_neighbours`]);
//! [`RejectionCounts`] says how many of each. Where the context carries the
//! camera's points ([`SceneContext::seen_surface`]), the grasps that pass
//! everything else are also checked against those that are not the target's,
//! best first, before their reachability. Grasps whose gripper clears the
//! neighbours' boxes and those points by a margin come before the ones that
//! pass closer, with the fingers opened less where that is what clears them
//! ([`GoalGraspConfig::neighbour_clearance_m`]): a neighbour's box from one
//! view can stop short of it. A half-hidden target asks a smaller margin
//! ([`HIDDEN_TARGET_NEIGHBOUR_CLEARANCE_M`]), and its fingers are never
//! opened less for it. Grasps whose width leaves the fingers less than
//! [`MIN_STROKE_ROOM_M`] of their stroke come after all the others: they
//! cannot open their full margin wider than the box. A pen's grasps whose
//! fingertips stop short of its shaft's axis come after those reaching it
//! ([`stops_short_of_thin_shaft_axis`]). A long fruit's grasps closing along its length
//! are kept only where none across it is ([`family_sphere::LONG_FRUIT_RATIO`]), and a half-hidden
//! box's grasps coming in through its hidden face only where none from elsewhere is
//! ([`comes_through_hidden_face`]). Where a pen whose one end an occluder
//! hides has no grasp on its seen part, its grasps past that end, on its box
//! lengthened to a pen's shortest length, are tried ([`past_hidden_end`]).
//!
//! # Bad input
//!
//! Never an empty success: an unknown class, a degenerate box, an invalid
//! gravity vector or confidence, an object too wide for the gripper, a
//! target that was not detected, or candidates all rejected give a
//! [`NoFeasibleGrasp`] naming the object and the [`InfeasibleReason`].
//! Neighbours whose boxes are not finite cannot be placed and are left out of
//! the obstacles.

use std::borrow::Cow;
use std::sync::Arc;

use nalgebra::{Isometry3, Point3, Unit, Vector3};
use thiserror::Error;

use crate::geometry::iou_3d;
use crate::oriented_box::OrientedBox3;
use crate::rcv::recursion::Detection3d;
use crate::shape_family::ShapeFamily;

use super::filters::{FilterConfig, Reachability, Rejection};
use super::frame_alignment::{align_object_frame, validate_box, validate_gravity};
use super::gripper_collision::{Collision, CollisionConfig, CollisionWorld, Obstacle, TablePlane, TargetShape};
use super::stability_score::{DEFAULT_ALPHA, stability};
use super::hidden_faces::{BoxFace, grown_to_length_past};
use super::{
    GeneratorInput, Grasp, ObjectFrame, SamplingDensity, family_box, family_container, family_curved, family_cylinder,
    family_ring, family_sphere, family_tool,
};

/// Default [`GoalGraspConfig::neighbour_clearance_m`], metres.
pub const DEFAULT_NEIGHBOUR_CLEARANCE_M: f64 = 0.01;

/// A target more of whose outline than this borders something nearer
/// ([`SceneObject::hidden_outline`]) asks its grasps to clear the neighbours
/// by only [`HIDDEN_TARGET_NEIGHBOUR_CLEARANCE_M`], not
/// [`GoalGraspConfig::neighbour_clearance_m`]. A box's grasps then open the
/// fingers to the stroke wherever that passes the collision check and the seen surface ([`opens_wide_when_hidden`],
/// **decision, beyond the thesis**): RCV's box of a medicine box of which only a corner showed
/// behind a large box came 41 mm wide for 54, and the finger opened 3 cm
/// wider than that came down on it (seed 4050 of the occluded trials).
pub const MAX_HIDDEN_OUTLINE_FOR_CLEARANCE: f64 = 0.15;

/// The clearance from its neighbours' boxes and the seen points that puts a
/// grasp first for a target more than [`MAX_HIDDEN_OUTLINE_FOR_CLEARANCE`] of
/// whose outline is hidden, metres **(decision, beyond the thesis)**. Its box
/// is the less certain, and a grasp kept a full centimetre from its occluder
/// goes round the box's hidden side, up to 15 mm short (two fruit and a jar
/// failed so with 1 cm). With no clearance asked, the palm met a neighbour
/// the plan had passed by a millimetre or less: a pen beside a tall box
/// (seed 6151 of the occluded trials), a medicine box beside a large box
/// (6933), a small box beside a cup (8449 of the held-out trials). 2 mm held
/// those; 4 mm gained nothing on 4000-4099 and 6000-6699 and lost two.
pub const HIDDEN_TARGET_NEIGHBOUR_CLEARANCE_M: f64 = 0.002;

/// [`GoalGraspConfig::near_neighbour_opening_margin_m`] for a target more
/// than [`MAX_HIDDEN_OUTLINE_FOR_CLEARANCE`] of whose outline is hidden: no
/// grasp's fingers are opened less to clear a neighbour **(decision, beyond
/// the thesis)**. The narrower opening trusts the box's sides, and a
/// half-hidden target's box can be a centimetre off: a pill bottle boxed
/// 13 mm off, its fingers narrowed to clear a neighbour by 2 mm, put one
/// through the bottle at the pre-grasp pose (seed 11314 of the occluded trials).
const NEVER_NARROWED: f64 = f64::INFINITY;

/// Whether a target of `family` more than [`MAX_HIDDEN_OUTLINE_FOR_CLEARANCE`]
/// of whose outline is hidden has its fingers opened to the stroke wherever
/// that passes the collision check and the seen surface **(decision, beyond
/// the thesis)**: boxes (above) and curved fruit. A half-hidden cucumber's
/// thickness is read from the one flank the camera sees and comes short, and
/// the fingers came down on it: opened 45.1 mm for 45.4 (seed 6222 of the
/// occluded trials) and 39.9 mm for 46.4 (6342). Opened to the stroke, four
/// cucumbers held that did not (6109, 6222 and 6342 of the occluded trials,
/// 8461 of the held-out ones), and one banana of the held-out trials met a
/// neighbour its box did not hold (7326). Tools are left out: opened so,
/// three pens and screwdrivers of the occluded trials and one of the
/// held-out ones that held before failed (6151, 6163, 6178, 9403), and none
/// gained. The other families' outcomes did not change on the 1,868
/// held-out and 458 occluded trials, so they keep the narrower opening.
pub fn opens_wide_when_hidden(family: ShapeFamily) -> bool {
    matches!(family, ShapeFamily::Box | ShapeFamily::Curved)
}

/// A grasp approaching within this angle of straight in through a box's
/// hidden face ([`SceneObject::hidden_side`]) comes through it, degrees
/// **(decision, beyond the thesis)**.
pub const THROUGH_HIDDEN_FACE_DEG: f64 = 60.0;

/// Whether `grasp` comes in through the face whose outward normal is
/// `outward` ([`THROUGH_HIDDEN_FACE_DEG`]). Past a face an occluder hides the
/// object may go on: a half-hidden remote 181 mm long was boxed 100 mm long,
/// and a grasp coming in nearly level through the box's far end put
/// the palm through the remote (seed 6570 of the occluded trials); a small
/// box's grasp closed on the far end of its box, where nothing was (6173).
/// Such grasps are tried only where none from elsewhere is kept ([`object_grasps`]).
pub fn comes_through_hidden_face(grasp: &Grasp, outward: &Vector3<f64>) -> bool {
    grasp.approach().dot(outward) < -THROUGH_HIDDEN_FACE_DEG.to_radians().cos() * outward.norm()
}

/// Default [`GoalGraspConfig::near_neighbour_opening_margin_m`], metres.
pub const DEFAULT_NEAR_NEIGHBOUR_OPENING_MARGIN_M: f64 = 0.01;

/// The depths, as fractions of a grasp's own, at which a grasp that hit
/// another object's box is retried ([`GoalGraspConfig::shallower_near_neighbours`]),
/// deepest first; no less than [`MIN_DEPTH_FRACTION`], as for the table, nor,
/// on a round target, than its pads need ([`PAD_FRICTION_COEFFICIENT`]).
pub const SHALLOWER_DEPTH_FRACTIONS: [f64; 5] = [0.9, 0.8, 0.7, 0.6, MIN_DEPTH_FRACTION];

/// Default IoU at or above which a detection is the same object as a cached one.
pub const DEFAULT_SCENE_CHANGE_IOU: f64 = 0.75;

/// Points up to this far outside an object's box still count as the object's
/// (for the curve fit and the handle search), metres.
pub const POINT_MARGIN_M: f64 = 0.005;

/// One detected object as GoalGrasp needs it, in the scene frame.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneObject {
    /// Class name (mapped to a shape family by [`ShapeFamily::of_class`]).
    pub class: String,
    /// Detection confidence in [0, 1].
    pub score: f64,
    /// The object's oriented box.
    pub bbox: OrientedBox3,
    /// The object's segmented points (may be empty: curved objects then use
    /// the box's mid-line, tools the whole shaft).
    pub points: Vec<Point3<f64>>,
    /// The share of the object's outline in the image that borders
    /// something nearer, where known ([`crate::occlusion::occluded_outline_fraction`]).
    pub hidden_outline: Option<f64>,
    /// The outward normal of the box's one level face an occluder hides,
    /// where the depth image shows one ([`super::hidden_faces`]): a box's
    /// side, or the end of a lying pen ([`super::hidden_faces::hidden_end`]),
    /// past which the planner looks where the seen part has no grasp.
    pub hidden_side: Option<Vector3<f64>>,
}

impl SceneObject {
    /// An object without points.
    pub fn new(class: impl Into<String>, score: f64, bbox: OrientedBox3) -> SceneObject {
        SceneObject { class: class.into(), score, bbox, points: Vec::new(), hidden_outline: None, hidden_side: None }
    }

    /// The same object with its segmented points.
    pub fn with_points(mut self, points: Vec<Point3<f64>>) -> SceneObject {
        self.points = points;
        self
    }

    /// The same object with the share of its outline that borders something nearer.
    pub fn with_hidden_outline(mut self, share: Option<f64>) -> SceneObject {
        self.hidden_outline = share;
        self
    }

    /// The same object with the outward normal of its box's one face an occluder hides.
    pub fn with_hidden_side(mut self, outward: Option<Vector3<f64>>) -> SceneObject {
        self.hidden_side = outward;
        self
    }
}

impl From<&Detection3d> for SceneObject {
    /// An RCV detection in the camera frame (its points, kept as pixels by
    /// RCV, are attached by the caller with [`SceneObject::with_points`]).
    fn from(d: &Detection3d) -> SceneObject {
        SceneObject::new(d.class.clone(), d.score, d.box_in_camera)
    }
}

/// Where the scene is: gravity and the table in the scene frame, the
/// scene frame's place in the robot base frame, and what the camera saw.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneContext {
    /// The "down" direction in the scene frame (any length but zero).
    pub gravity: Vector3<f64>,
    /// The table's top plane; `None`: the plane perpendicular to gravity under
    /// the lowest corner of all boxes.
    pub table: Option<TablePlane>,
    /// Maps scene-frame points to the robot base frame (`base_from_camera`
    /// for camera detections); reachability is asked in the base frame.
    pub base_from_scene: Isometry3<f64>,
    /// Where the camera that saw the objects stands, scene frame (the origin
    /// for RCV's camera-frame detections); `None` when it is not known. The
    /// rim generators order their pinches by it ([`super::family_container`]).
    pub viewpoint: Option<Point3<f64>>,
    /// The points the camera saw off the table, scene frame (any object's,
    /// detected or not); empty when not known. The gripper may not sweep
    /// through them, bar the target's own
    /// ([`CollisionWorld::with_seen_surface`]). Mode 1's cache does not
    /// compare them: a new frame of an unchanged scene keeps its grasps.
    pub seen_surface: Arc<[Point3<f64>]>,
}

impl SceneContext {
    /// A level camera (gravity +y), table under the objects, base = camera.
    pub fn level_camera() -> SceneContext {
        SceneContext {
            gravity: Vector3::y(),
            table: None,
            base_from_scene: Isometry3::identity(),
            viewpoint: Some(Point3::origin()),
            seen_surface: Arc::new([]),
        }
    }
}

impl Default for SceneContext {
    fn default() -> Self {
        SceneContext::level_camera()
    }
}

/// Everything GoalGrasp can be tuned by.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoalGraspConfig {
    /// Sampling budget and seed of the generators.
    pub density: SamplingDensity,
    /// Thresholds of Eq. 6.1-6.4 (`max_width_m` defaults to the gripper's stroke).
    pub filters: FilterConfig,
    /// The gripper, its approach and the collision tolerances; the gripper's
    /// maximum depth caps every candidate's depth.
    pub collision: CollisionConfig,
    /// Whether to run the gripper collision check (off: the thesis' four
    /// filters only).
    pub check_collisions: bool,
    /// The weight a of Eq. 6.5.
    pub stability_alpha: f64,
    /// Keep at most this many grasps per object (the best reachable ones);
    /// `None` keeps all.
    pub max_grasps: Option<usize>,
    /// Mode 1's scene-change IoU threshold.
    pub scene_change_iou: f64,
    /// When no candidate passes every filter, fall back to those that only
    /// Eq. 6.4 dropped and the gripper collision check clears **(decision,
    /// beyond the thesis)**. Eq. 6.4 stands in for the gripper's bulk with a
    /// fixed clearance around the grasp point; in clutter (a mug between two
    /// bottles) it can drop every candidate although the real fingers fit.
    /// Grasps that pass Eq. 6.4 always come first. Needs `check_collisions`.
    pub near_neighbour_fallback: bool,
    /// Grasps whose gripper clears every other object's box and the seen
    /// surface by this much ([`CollisionWorld::clears_neighbours_by`]) come
    /// before those that pass closer, each group best scored first, metres
    /// **(decision, beyond the thesis)**; 0 keeps the score order alone.
    /// A neighbour's box comes from one view and can stop short of the
    /// object (a cucumber's tapered tip, a mug's hidden handle, the far end
    /// of a half-hidden screwdriver). A target more than
    /// [`MAX_HIDDEN_OUTLINE_FOR_CLEARANCE`] of whose outline is hidden asks
    /// the smaller of this and [`HIDDEN_TARGET_NEIGHBOUR_CLEARANCE_M`].
    pub neighbour_clearance_m: f64,
    /// A grasp that does not clear its neighbours so with the fingers opened
    /// [`CollisionConfig::opening_margin_m`] wider than it, but does with
    /// them opened only this much wider, is taken with that opening
    /// ([`Grasp::opening_margin_m`]) among the clear ones, metres
    /// **(decision)**. One no smaller than a grasp's own margin never
    /// narrows it (a half-hidden target's, `NEVER_NARROWED`).
    pub near_neighbour_opening_margin_m: f64,
    /// When no grasp is kept otherwise, retry those whose gripper hit another
    /// object's box reaching only [`SHALLOWER_DEPTH_FRACTIONS`] of their
    /// depth, and keep the first depth that passes every test
    /// **(decision, beyond the thesis)**: a fruit beside a remote control
    /// is closed over the remote's top, and the fingertips, sent down to the
    /// fruit's widest, come onto it. Needs `check_collisions`.
    pub shallower_near_neighbours: bool,
}

impl Default for GoalGraspConfig {
    fn default() -> Self {
        GoalGraspConfig {
            density: SamplingDensity::default(),
            filters: FilterConfig::default(),
            collision: CollisionConfig::default(),
            check_collisions: true,
            stability_alpha: DEFAULT_ALPHA,
            max_grasps: None,
            scene_change_iou: DEFAULT_SCENE_CHANGE_IOU,
            near_neighbour_fallback: true,
            neighbour_clearance_m: DEFAULT_NEIGHBOUR_CLEARANCE_M,
            near_neighbour_opening_margin_m: DEFAULT_NEAR_NEIGHBOUR_OPENING_MARGIN_M,
            shallower_near_neighbours: true,
        }
    }
}

/// How many candidates each stage dropped, for one object.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RejectionCounts {
    /// Candidates generated.
    pub generated: usize,
    /// Dropped by Eq. 6.3 (wider than the gripper).
    pub too_wide: usize,
    /// Dropped by Eq. 6.1 (approach from below).
    pub approach_from_below: usize,
    /// Dropped by Eq. 6.2 (too close to the bottom).
    pub too_low: usize,
    /// Dropped by Eq. 6.4 (too close to another object).
    pub too_close: usize,
    /// Dropped by the gripper collision check.
    pub collision: usize,
    /// Of those, the ones whose gripper hit the table.
    pub collision_with_table: usize,
    /// Of those, the ones whose gripper hit the target's own primitive.
    pub collision_with_target: usize,
    /// Of those, the ones whose gripper hit another object.
    pub collision_with_other_object: usize,
    /// Of those, the ones whose gripper swept through seen points that are
    /// not the target's ([`SceneContext::seen_surface`]). Only the grasps
    /// that pass every other test are checked against them, best first, until
    /// [`GoalGraspConfig::max_grasps`] are kept.
    pub collision_with_seen_surface: usize,
    /// Dropped because the arm cannot reach the pre-grasp or the grasp.
    pub unreachable: usize,
    /// Kept.
    pub kept: usize,
    /// Of the kept ones, those that Eq. 6.4 had dropped (they are counted in
    /// `too_close` as well) and the collision check cleared: kept only
    /// because no grasp passed every filter
    /// ([`GoalGraspConfig::near_neighbour_fallback`]).
    pub kept_near_neighbour: usize,
    /// Of the kept ones, those whose gripper hit another object's box and
    /// that clear it reaching less deep: kept only because no other grasp
    /// was ([`GoalGraspConfig::shallower_near_neighbours`]).
    pub kept_shallower: usize,
    /// Other detections left out of the obstacles because their boxes hold
    /// the target's own points ([`holds_the_points`]).
    pub neighbours_holding_the_target: usize,
}

impl RejectionCounts {
    fn count(&mut self, rejection: &Rejection) {
        match rejection {
            Rejection::TooWide { .. } => self.too_wide += 1,
            Rejection::ApproachFromBelow { .. } => self.approach_from_below += 1,
            Rejection::TooLow { .. } => self.too_low += 1,
            Rejection::TooClose { .. } => self.too_close += 1,
            Rejection::Collision(hit) => {
                self.collision += 1;
                match hit.obstacle {
                    Obstacle::Table => self.collision_with_table += 1,
                    Obstacle::Target => self.collision_with_target += 1,
                    Obstacle::Object(_) => self.collision_with_other_object += 1,
                    Obstacle::SeenSurface => self.collision_with_seen_surface += 1,
                }
            }
            Rejection::Unreachable => self.unreachable += 1,
        }
    }
}

impl std::fmt::Display for RejectionCounts {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} generated: {} wider than the gripper, {} approaching from below, {} too low, \
             {} too close to another object, {} colliding ({} with the table, {} with the target, {} with another object, \
             {} with seen points no box holds), {} unreachable, {} kept",
            self.generated,
            self.too_wide,
            self.approach_from_below,
            self.too_low,
            self.too_close,
            self.collision,
            self.collision_with_table,
            self.collision_with_target,
            self.collision_with_other_object,
            self.collision_with_seen_surface,
            self.unreachable,
            self.kept
        )?;
        if self.kept_near_neighbour > 0 {
            write!(f, " ({} of them closer to another object than Eq. 6.4 allows, cleared by the collision check)", self.kept_near_neighbour)?;
        }
        if self.kept_shallower > 0 {
            write!(f, " ({} of them reaching less deep to clear another object)", self.kept_shallower)?;
        }
        if self.neighbours_holding_the_target > 0 {
            write!(f, "; {} other detection(s) holding the target's own points left out of the obstacles", self.neighbours_holding_the_target)?;
        }
        Ok(())
    }
}

/// The feasible grasps of one object, best first.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectGrasps {
    /// Index of the object among the detections.
    pub object: usize,
    /// Its class.
    pub class: String,
    /// Its shape family (`None` for the point-level baseline).
    pub family: Option<ShapeFamily>,
    /// The grasps (scene frame), best first: those leaving the fingers
    /// [`MIN_STROKE_ROOM_M`] of their stroke before those that do not; within
    /// each, those that clear the other objects by
    /// [`GoalGraspConfig::neighbour_clearance_m`] before those that do not,
    /// each group sorted by score (scores within [`SCORE_RESOLUTION`] count
    /// as equal); never empty.
    pub grasps: Vec<Grasp>,
    /// What each stage dropped.
    pub counts: RejectionCounts,
}

impl ObjectGrasps {
    /// The best grasp.
    pub fn best(&self) -> Option<&Grasp> {
        self.grasps.first()
    }

    fn best_score(&self) -> f64 {
        self.best().map_or(f64::NEG_INFINITY, |g| g.score)
    }

    fn renumbered(&self, object: usize) -> ObjectGrasps {
        let mut copy = self.clone();
        copy.object = object;
        copy.grasps.iter_mut().for_each(|g| g.object = object);
        copy
    }
}

/// Why an object has no feasible grasp.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum InfeasibleReason {
    /// The class maps to no shape family.
    #[error("unknown class: no shape family (Table 6.1) knows it")]
    UnknownClass,
    /// The box cannot be grasped from.
    #[error("degenerate box: {detail}")]
    DegenerateBox {
        /// What is wrong with it.
        detail: String,
    },
    /// The gravity vector is zero or not finite.
    #[error("gravity must be a finite, non-zero vector")]
    InvalidGravity,
    /// The detection confidence is not a finite non-negative number.
    #[error("detection confidence {score} is not a finite non-negative number")]
    InvalidConfidence {
        /// The confidence given.
        score: f64,
    },
    /// Every candidate is at least as wide as the gripper opens.
    #[error(
        "object too wide for the gripper: narrowest grasp {narrowest_width_m:.3} m, gripper opens {max_width_m:.3} m"
    )]
    TooWideForGripper {
        /// The narrowest candidate's width, metres.
        narrowest_width_m: f64,
        /// The largest width allowed (Eq. 6.3), metres.
        max_width_m: f64,
    },
    /// The point-level baseline needs the object's points.
    #[error("not enough points: {given} given, at least {needed} needed")]
    NotEnoughPoints {
        /// Points given.
        given: usize,
        /// Points needed.
        needed: usize,
    },
    /// No detection has the requested class.
    #[error("no detection of the requested class")]
    TargetNotDetected,
    /// The object index is out of range.
    #[error("object index {index} out of range ({count} detections)")]
    NoSuchObject {
        /// The index asked for.
        index: usize,
        /// How many detections there are.
        count: usize,
    },
    /// Candidates were generated but none passed the filters.
    #[error("every candidate was rejected ({counts})")]
    AllRejected {
        /// What each stage dropped.
        counts: Box<RejectionCounts>,
    },
}

/// No grasp for an object: which one, and why.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("no feasible grasp for {class}{}: {reason}", object.map(|i| format!(" (object {i})")).unwrap_or_default())]
pub struct NoFeasibleGrasp {
    /// The object's index, when there is one.
    pub object: Option<usize>,
    /// The object's (or requested) class.
    pub class: String,
    /// Why.
    pub reason: InfeasibleReason,
}

/// Points at most this high above a known table are the table's, not the
/// object's, and are left out of the points the generators fit, metres
/// **(decision)**. RCV keeps the points within its segmentation margin (15 mm)
/// of a box, and a box that reaches the table brings the table around the
/// object's foot with it: a bent fruit's parabola fitted through them came out
/// nearly straight, so the fingers closed obliquely across the fruit and it
/// slipped. The simulated camera's depth noise on the table is about 1 mm.
pub const TABLE_POINTS_HEIGHT_M: f64 = 0.004;

/// The points higher than [`TABLE_POINTS_HEIGHT_M`] above `table` (all of
/// them without a table).
fn points_off_table<'a>(points: &'a [Point3<f64>], table: Option<&TablePlane>) -> Cow<'a, [Point3<f64>]> {
    match table {
        Some(table) => points.iter().copied().filter(|p| table.height(p) > TABLE_POINTS_HEIGHT_M).collect(),
        None => Cow::Borrowed(points),
    }
}

/// The aligned frame and candidate grasps (scene frame, unscored, object
/// index 0) of one object: its family's generator (Alg. 1-3, 6-9). With a
/// `table`, points on it ([`TABLE_POINTS_HEIGHT_M`]) are not the object's;
/// `viewpoint` is [`SceneContext::viewpoint`].
///
/// # Errors
///
/// The [`InfeasibleReason`] when the class is unknown or the box or gravity
/// is invalid.
pub fn generate_candidates(
    object: &SceneObject,
    gravity: &Unit<Vector3<f64>>,
    table: Option<&TablePlane>,
    viewpoint: Option<&Point3<f64>>,
    config: &GoalGraspConfig,
) -> Result<(ObjectFrame, Vec<Grasp>), InfeasibleReason> {
    let family = ShapeFamily::of_class(&object.class).ok_or(InfeasibleReason::UnknownClass)?;
    let frame = align_object_frame(&object.bbox, family, gravity)?;
    let margin = if family == ShapeFamily::Container { family_container::SIDE_SEARCH_MARGIN_M } else { POINT_MARGIN_M };
    let points = frame.points_in_object(&points_off_table(&object.points, table), margin);
    let input = GeneratorInput {
        frame: &frame,
        class: &object.class,
        points_in_object: &points,
        gravity_in_object: frame.direction_in_object(gravity),
        viewpoint_in_object: viewpoint.map(|v| frame.scene_from_object.inverse_transform_point(v)),
        max_depth_m: config.collision.gripper.max_grasp_depth_m,
        stroke_m: config.collision.gripper.stroke_m,
        density: config.density,
    };
    let in_object = match family {
        ShapeFamily::Box => family_box::generate(&input),
        ShapeFamily::Sphere => family_sphere::generate(&input),
        ShapeFamily::Cylinder => family_cylinder::generate(&input),
        ShapeFamily::Curved => family_curved::generate(&input),
        ShapeFamily::Container => family_container::generate(&input),
        ShapeFamily::Tool => family_tool::generate(&input),
        ShapeFamily::Ring => family_ring::generate(&input),
    };
    let in_scene = in_object.iter().map(|g| g.transformed(&frame.scene_from_object)).collect();
    Ok((frame, in_scene))
}

/// The object at `index`, or the error that says there is none.
pub(crate) fn object_at(objects: &[SceneObject], index: usize) -> Result<&SceneObject, NoFeasibleGrasp> {
    objects.get(index).ok_or_else(|| NoFeasibleGrasp {
        object: Some(index),
        class: String::new(),
        reason: InfeasibleReason::NoSuchObject { index, count: objects.len() },
    })
}

/// Alg. 4 for one object: the grasps of `objects[index]`, every other object
/// an obstacle. Where none is kept on a pen whose one end is hidden, its
/// box lengthened past that end is tried ([`past_hidden_end`]).
///
/// # Errors
///
/// [`NoFeasibleGrasp`] with the reason (see the module documentation).
pub fn object_grasps(
    objects: &[SceneObject],
    index: usize,
    context: &SceneContext,
    config: &GoalGraspConfig,
    reach: &dyn Reachability,
) -> Result<ObjectGrasps, NoFeasibleGrasp> {
    let object = object_at(objects, index)?;
    let fail = |reason| NoFeasibleGrasp { object: Some(index), class: object.class.clone(), reason };
    let gravity = validate_gravity(&context.gravity).map_err(fail)?;
    validate_confidence(object.score).map_err(fail)?;
    let (frame, candidates) = generate_candidates(object, &gravity, context.table.as_ref(), context.viewpoint.as_ref(), config).map_err(fail)?;
    let run = |candidates: Vec<Grasp>| {
        filter_and_score(objects, index, candidates, Some(frame.family), TargetShape::for_frame(&frame), context, config, reach)
    };
    // A long fruit's grasps closing along its length, and a half-hidden box's coming in through its
    // hidden face, only where none of the others is kept.
    let length = (frame.family == ShapeFamily::Sphere)
        .then(|| family_sphere::long_axis(&frame.half_extents, &frame.direction_in_object(&gravity).into_inner()))
        .flatten()
        .map(|axis| frame.scene_from_object.rotation * axis);
    let preferred = |g: &Grasp| {
        length.is_none_or(|length| g.closing().dot(&length).abs() < 0.5)
            && (frame.family == ShapeFamily::Tool || object.hidden_side.is_none_or(|outward| !comes_through_hidden_face(g, &outward)))
    };
    let first: Vec<Grasp> = candidates.iter().filter(|g| preferred(g)).copied().collect();
    if !first.is_empty() && first.len() < candidates.len() {
        if let Ok(found) = run(first) {
            return Ok(found);
        }
    }
    let seen = run(candidates);
    // Only a tool has a shortest length.
    match (&seen, object.hidden_side, family_tool::shortest_length_m(&object.class)) {
        (Err(NoFeasibleGrasp { reason: InfeasibleReason::AllRejected { .. }, .. }), Some(outward), Some(length)) => {
            past_hidden_end(objects, index, &outward, length, &gravity, context, config, reach).or(seen)
        }
        _ => seen,
    }
}

/// **(decision, beyond the thesis)** The grasps of a tool (`objects[index]`)
/// whose one end an occluder hides ([`SceneObject::hidden_side`], its
/// outward normal `outward`), on its box lengthened past that end to
/// `length`, the tool's shortest ([`family_tool::shortest_length_m`]), and no
/// further than its neighbours' boxes: tried where every grasp on the seen
/// part is rejected. A pen half hidden behind a tall neighbour is seen
/// beside it, where the palm, 105 mm across the shaft, meets the
/// neighbour; past it the shaft goes on. The generator is given the
/// lengthened box without points, so its handle is the whole length: a
/// pen's tip is thinner than its body, but not so thin that the fingers
/// close on nothing, as a screwdriver's blade is. The seen part is tried
/// again with it: the pen of seed 11352 of the occluded trials, held by a
/// grasp on its seen part, was not gained with the grasps past the seen
/// end alone.
#[allow(clippy::too_many_arguments)]
fn past_hidden_end(
    objects: &[SceneObject],
    index: usize,
    outward: &Vector3<f64>,
    length: f64,
    gravity: &Unit<Vector3<f64>>,
    context: &SceneContext,
    config: &GoalGraspConfig,
    reach: &dyn Reachability,
) -> Result<ObjectGrasps, NoFeasibleGrasp> {
    let object = &objects[index];
    let others: Vec<OrientedBox3> = objects.iter().enumerate().filter(|(i, _)| *i != index).map(|(_, o)| o.bbox).collect();
    let face = BoxFace::nearest(&object.bbox, outward);
    let bbox = grown_to_length_past(&object.bbox, face, length, &others);
    let mut lengthened = objects.to_vec();
    lengthened[index].bbox = bbox;
    let fail = |reason| NoFeasibleGrasp { object: Some(index), class: object.class.clone(), reason };
    let unseen = SceneObject { points: Vec::new(), ..lengthened[index].clone() };
    let (frame, candidates) = generate_candidates(&unseen, gravity, context.table.as_ref(), context.viewpoint.as_ref(), config).map_err(fail)?;
    filter_and_score(&lengthened, index, candidates, Some(frame.family), TargetShape::for_frame(&frame), context, config, reach)
}

/// Alg. 4 for the whole scene: [`object_grasps`] for every object, in order.
pub fn scene_grasps(
    objects: &[SceneObject],
    context: &SceneContext,
    config: &GoalGraspConfig,
    reach: &dyn Reachability,
) -> Vec<Result<ObjectGrasps, NoFeasibleGrasp>> {
    (0..objects.len()).map(|i| object_grasps(objects, i, context, config, reach)).collect()
}

/// Filters, scores, sorts and reachability-checks candidates (scene frame) of
/// `objects[index]`: the part of Alg. 4 after generation, shared with the
/// point-level baseline. `target` is the object's own shape for the collision
/// check.
#[allow(clippy::too_many_arguments)]
pub(crate) fn filter_and_score(
    objects: &[SceneObject],
    index: usize,
    candidates: Vec<Grasp>,
    family: Option<ShapeFamily>,
    target: TargetShape,
    context: &SceneContext,
    config: &GoalGraspConfig,
    reach: &dyn Reachability,
) -> Result<ObjectGrasps, NoFeasibleGrasp> {
    let object = &objects[index];
    // A target partly hidden has the less certain box: the grasp kept far from its occluder goes round its
    // hidden side, and fingers opened less to clear a neighbour trust the box's sides.
    let unsure = object.hidden_outline.is_some_and(|share| share > MAX_HIDDEN_OUTLINE_FOR_CLEARANCE);
    let config = &if unsure {
        GoalGraspConfig {
            neighbour_clearance_m: config.neighbour_clearance_m.min(HIDDEN_TARGET_NEIGHBOUR_CLEARANCE_M),
            near_neighbour_opening_margin_m: NEVER_NARROWED,
            ..*config
        }
    } else {
        *config
    };
    let fail = |reason| NoFeasibleGrasp { object: Some(index), class: object.class.clone(), reason };
    let gravity = validate_gravity(&context.gravity).map_err(fail)?;
    validate_box(&object.bbox).map_err(fail)?;
    validate_confidence(object.score).map_err(fail)?;

    let max_width_m = config.filters.max_width_m;
    if !candidates.is_empty() && candidates.iter().all(|g| g.width >= max_width_m) {
        let narrowest_width_m = candidates.iter().map(|g| g.width).fold(f64::INFINITY, f64::min);
        return Err(fail(InfeasibleReason::TooWideForGripper { narrowest_width_m, max_width_m }));
    }

    let table = context
        .table
        .or_else(|| TablePlane::under_boxes(objects.iter().map(|o| &o.bbox).filter(|b| finite_box(b)), &gravity));
    let target_points = points_off_table(&object.points, table.as_ref());
    let neighbours = objects.iter().enumerate().filter(|(i, o)| *i != index && finite_box(&o.bbox));
    let (mut others, mut holding_the_target) = (Vec::new(), 0);
    for (i, o) in neighbours {
        if !holds_the_points(&o.bbox, &target_points) {
            others.push((i, o.bbox));
        } else if let Some(trimmed) = trimmed_clear_of(&o.bbox, &target_points) {
            others.push((i, trimmed));
        } else {
            holding_the_target += 1;
        }
    }
    let others: Vec<(usize, &OrientedBox3)> = others.iter().map(|(i, b)| (*i, b)).collect();
    let world = config.check_collisions.then(|| {
        CollisionWorld::new(config.collision, table, others.iter().copied(), target).with_seen_surface(
            &context.seen_surface,
            &object.bbox,
            &object.points,
        )
    });

    let mut counts = RejectionCounts {
        generated: candidates.len(),
        neighbours_holding_the_target: holding_the_target,
        ..RejectionCounts::default()
    };
    let mut feasible = Vec::with_capacity(candidates.len());
    // Candidates only Eq. 6.4 dropped, kept for the fallback where it can run; checked for
    // collisions only if it is needed.
    let fallback_possible = config.near_neighbour_fallback && world.is_some();
    let mut too_close = Vec::new();
    // Candidates whose gripper hit another object's box, kept for the shallower fallback.
    let mut hit_a_neighbour = Vec::new();
    let score = |mut grasp: Grasp| {
        grasp.object = index;
        grasp.score = stability(&grasp, &object.bbox, config.stability_alpha) * object.score;
        grasp
    };
    // A round target's grasp is not shortened past the depth its pads need to hold within the friction cone.
    let least_depth = |grasp: &Grasp| target.least_depth_within_contact_angle(grasp, PAD_FRICTION_COEFFICIENT.atan());
    let fitted_to_table = |grasp: Grasp| match &table {
        Some(table) => {
            let fitted = fit_depth_to_table(&grasp, table, &config.collision);
            if fitted.depth < grasp.depth && least_depth(&grasp).is_some_and(|least| fitted.depth < least) { grasp } else { fitted }
        }
        None => grasp,
    };
    // A box or a curved fruit partly hidden has sides the camera did not see whole: its fingers open to the stroke where that is clear.
    let open_wide = unsure && family.is_some_and(opens_wide_when_hidden);
    for candidate in candidates {
        let wide = world.as_ref().filter(|_| open_wide).and_then(|world| {
            let wide = fitted_to_table(Grasp { opening_margin_m: Some(config.collision.gripper.stroke_m - candidate.width), ..candidate });
            (world.check(&wide).is_ok() && world.check_seen_surface(&wide).is_ok()).then_some(wide)
        });
        let grasp = wide.unwrap_or_else(|| fitted_to_table(candidate));
        let verdict = config
            .filters
            .check(&grasp, &object.bbox, others.iter().copied(), &gravity)
            .and_then(|()| world.as_ref().map_or(Ok(()), |w| w.check(&grasp).map_err(Rejection::Collision)));
        match verdict {
            Ok(()) => feasible.push(score(grasp)),
            Err(rejection) => {
                match rejection {
                    Rejection::TooClose { .. } if fallback_possible => too_close.push(grasp),
                    Rejection::Collision(Collision { obstacle: Obstacle::Object(_), .. }) if config.shallower_near_neighbours => {
                        hit_a_neighbour.push(grasp);
                    }
                    _ => {}
                }
                counts.count(&rejection);
            }
        }
    }

    // A thin shaft's grasps whose pads stop short of its axis are tried after those reaching it.
    let short_of_axis = |g: &Grasp| stops_short_of_thin_shaft_axis(g, family, &target);
    let mut grasps = reachable_best_first(feasible, &short_of_axis, world.as_ref(), context, config, reach, &mut counts);
    // The fallback needs the real gripper geometry to stand in for Eq. 6.4.
    if let Some(world) = world.as_ref().filter(|_| grasps.is_empty() && fallback_possible) {
        let cleared: Vec<Grasp> = too_close.into_iter().filter(|g| world.check(g).is_ok()).map(score).collect();
        // Counted once, as too close: their reachability does not add to `unreachable`.
        grasps = reachable_best_first(cleared, &|_| false, Some(world), context, config, reach, &mut RejectionCounts::default());
        counts.kept_near_neighbour = grasps.len();
    }
    if let Some(world) = world.as_ref().filter(|_| grasps.is_empty()) {
        let passes = |g: &Grasp| config.filters.check(g, &object.bbox, others.iter().copied(), &gravity).is_ok() && world.check(g).is_ok();
        let shallower: Vec<Grasp> = hit_a_neighbour
            .iter()
            .filter_map(|g| {
                let least = least_depth(g);
                let deep_enough = |shallower: &Grasp| least.is_none_or(|least| shallower.depth >= least);
                SHALLOWER_DEPTH_FRACTIONS.iter().map(|k| Grasp { depth: g.depth * k, ..*g }).find(|g| deep_enough(g) && passes(g))
            })
            .map(score)
            .collect();
        // Counted once, as colliding.
        grasps = reachable_best_first(shallower, &|_| false, Some(world), context, config, reach, &mut RejectionCounts::default());
        counts.kept_shallower = grasps.len();
    }
    counts.kept = grasps.len();
    if grasps.is_empty() {
        return Err(fail(InfeasibleReason::AllRejected { counts: Box::new(counts) }));
    }
    Ok(ObjectGrasps { object: index, class: object.class.clone(), family, grasps, counts })
}

/// A tool whose box gives its shaft a radius under this is a thin shaft for
/// [`stops_short_of_thin_shaft_axis`], metres: a pen (4-6 mm), not a
/// screwdriver's handle (15-18 mm).
pub const THIN_SHAFT_MAX_RADIUS_M: f64 = 0.01;

/// Whether `grasp`'s fingertips stop short of the axis of a thin shaft
/// (a tool of `family` whose `target` cylinder is under
/// [`THIN_SHAFT_MAX_RADIUS_M`] in radius) **(decision, beyond the thesis)**.
/// Such grasps are tried after those reaching the axis. Pads stopping
/// short meet the shaft above its widest, and on a shaft a centimetre thick
/// RCV's box is off by a good share of the radius: the pinch leaning 10
/// degrees about a pen's shaft, fitted to the table at 5.7 mm for a 6.5 mm
/// radius, met the pen 20 degrees up its flank and slipped, where the
/// pinches leaning 5 degrees and none, reaching past the axis, held (seeds
/// 6064, 6404 and 6501 of the occluded trials, 8331 of the held-out ones).
/// On a screwdriver's handle the same shortfall is a small share of the
/// radius (6230 held so).
pub fn stops_short_of_thin_shaft_axis(grasp: &Grasp, family: Option<ShapeFamily>, target: &TargetShape) -> bool {
    let TargetShape::Cylinder { radius, .. } = *target else { return false };
    family == Some(ShapeFamily::Tool)
        && radius < THIN_SHAFT_MAX_RADIUS_M
        && target.least_depth_within_contact_angle(grasp, 0.0).is_some_and(|axis| grasp.depth < axis)
}

/// Scores closer than this count as equal when grasps are sorted
/// **(decision)**: a symmetric object's grasps score the same but for
/// rounding, and the generator's order among them is a preference (the rim
/// generators put the rim's far side first, [`super::family_container::far_side_first`]).
pub const SCORE_RESOLUTION: f64 = 1e-9;

/// A grasp whose width comes closer than this to the gripper's stroke is
/// tried after every grasp with more room **(decision, beyond the thesis)**,
/// metres: its fingers cannot open the full
/// [`CollisionConfig::opening_margin_m`] wider than it, so a box a few
/// millimetres short puts a finger on the object. RCV's box of a medicine box
/// 92 mm long came 84.8 mm long; the pinch along that length, opened to the
/// 85 mm stroke, scored above the pinches across its 23 and 49 mm edges and
/// was tried first (seed 9365).
pub const MIN_STROKE_ROOM_M: f64 = 0.005;

/// The scored grasps sorted best first (those `tried_later` holds after all
/// the others; within each part those leaving the fingers
/// [`MIN_STROKE_ROOM_M`] of their stroke first; within each group those
/// clearing the neighbours by [`GoalGraspConfig::neighbour_clearance_m`]
/// first, [`with_neighbour_clearance`]) and kept where the gripper sweeps
/// through none of the `world`'s seen points and the arm reaches both
/// the pre-grasp and the grasp, at most [`GoalGraspConfig::max_grasps`] of
/// them; the rejected ones are counted. The seen points and inverse
/// kinematics are the expensive tests, so they run last and stop once enough
/// grasps are kept.
fn reachable_best_first(
    mut scored: Vec<Grasp>,
    tried_later: &dyn Fn(&Grasp) -> bool,
    world: Option<&CollisionWorld>,
    context: &SceneContext,
    config: &GoalGraspConfig,
    reach: &dyn Reachability,
    counts: &mut RejectionCounts,
) -> Vec<Grasp> {
    // A stable sort on scores rounded to SCORE_RESOLUTION: equal grasps keep their generator's order.
    let rounded = |g: &Grasp| (g.score / SCORE_RESOLUTION).round();
    scored.sort_by(|a, b| rounded(b).total_cmp(&rounded(a)));
    let gripper = &config.collision.gripper;
    let limit = config.max_grasps.unwrap_or(usize::MAX);
    let mut grasps = Vec::with_capacity(scored.len().min(limit));
    let mut keep_if_clear_and_reachable = |grasp: Grasp, grasps: &mut Vec<Grasp>| {
        if let Some(Err(hit)) = world.map(|w| w.check_seen_surface(&grasp)) {
            counts.count(&Rejection::Collision(hit));
            return;
        }
        let at = context.base_from_scene * grasp.tool_pose(gripper);
        let pre = context.base_from_scene * grasp.pre_grasp_tool_pose(gripper, config.collision.approach_distance_m);
        if reach.reachable(&pre) && reach.reachable(&at) {
            grasps.push(grasp);
        } else {
            counts.count(&Rejection::Unreachable);
        }
    };
    let (first, later): (Vec<Grasp>, Vec<Grasp>) = scored.into_iter().partition(|g| !tried_later(g));
    let has_room = |g: &Grasp| gripper.stroke_m - g.width >= MIN_STROKE_ROOM_M;
    let groups = [first, later].into_iter().flat_map(|part| {
        let (roomy, tight): (Vec<Grasp>, Vec<Grasp>) = part.into_iter().partition(has_room);
        [roomy, tight]
    });
    // Those that do not clear the neighbours wait until every one of their group that does has
    // been tried; the clearance is only asked of grasps the limit may still take.
    let clearance = world.filter(|_| config.neighbour_clearance_m > 0.0);
    for group in groups {
        let mut close = Vec::new();
        for grasp in group {
            if grasps.len() >= limit {
                break;
            }
            match clearance.map(|w| with_neighbour_clearance(&grasp, w, config)) {
                Some(None) => close.push(grasp),
                Some(Some(cleared)) => keep_if_clear_and_reachable(cleared, &mut grasps),
                None => keep_if_clear_and_reachable(grasp, &mut grasps),
            }
        }
        for grasp in close {
            if grasps.len() >= limit {
                break;
            }
            keep_if_clear_and_reachable(grasp, &mut grasps);
        }
    }
    grasps
}

/// `grasp` where its gripper clears the other objects and the seen surface
/// by [`GoalGraspConfig::neighbour_clearance_m`]; else the same grasp with
/// the fingers opened only [`GoalGraspConfig::near_neighbour_opening_margin_m`]
/// wider than it, where that clears them and still passes `world`'s check;
/// else `None`.
fn with_neighbour_clearance(grasp: &Grasp, world: &CollisionWorld, config: &GoalGraspConfig) -> Option<Grasp> {
    let margin = config.neighbour_clearance_m;
    if world.clears_neighbours_by(grasp, margin) {
        return Some(*grasp);
    }
    let narrow = config.near_neighbour_opening_margin_m;
    if narrow >= world.config().opening_of(grasp) - grasp.width {
        return None;
    }
    let narrower = Grasp { opening_margin_m: Some(narrow), ..*grasp };
    (world.clears_neighbours_by(&narrower, margin) && world.check(&narrower).is_ok()).then_some(narrower)
}

/// A detection whose box holds at least this fraction of the target's seen
/// points (those off the table) is not an obstacle to the target's grasps.
pub const HOLDS_TARGET_FRACTION: f64 = 0.2;
/// Fewest seen target points for [`holds_the_points`] to judge.
pub const HOLDS_TARGET_MIN_POINTS: usize = 20;

/// Whether `neighbour` holds at least [`HOLDS_TARGET_FRACTION`] of the
/// target's seen `points` **(decision, beyond the thesis)**. Two solid objects
/// cannot share that space, so such a box is the target seen twice under
/// another name (RCV's 3D NMS is per class, 5.2.4: a mug also detected as a
/// tape), or a box RCV could not refine, which spans its whole frustum, or one
/// that merges the target with its neighbour. As an obstacle it would drop
/// every grasp of the target (Eq. 6.4 measures the distance to it as 0), so
/// the scene algorithm leaves it out. With fewer than
/// [`HOLDS_TARGET_MIN_POINTS`] points nothing is judged.
pub fn holds_the_points(neighbour: &OrientedBox3, points: &[Point3<f64>]) -> bool {
    if points.len() < HOLDS_TARGET_MIN_POINTS {
        return false;
    }
    let inside = points.iter().filter(|p| neighbour.contains(p)).count();
    inside as f64 >= HOLDS_TARGET_FRACTION * points.len() as f64
}

/// A box holding the target's points is cut back to clear them where that
/// takes at most this share off its edge **(decision, beyond the thesis)**.
pub const MAX_TRIMMED_SHARE: f64 = 0.25;

/// `neighbour` (a box that [`holds_the_points`] of the target) cut back at
/// one face to just short of the `points` inside it, at the face that takes
/// the least of its edge off, where that is at most [`MAX_TRIMMED_SHARE`]
/// of the edge; `None` where no face does (the target seen twice, or a box
/// spanning it) and the box is no obstacle. RCV's box of a large cylinder
/// lying with one end 9 mm from a half-hidden pill bottle came 19 mm too long
/// at that end and held the bottle's seen points; left out, nothing stood
/// for that end, and the pinch closing towards it put a finger on it
/// (seed 4009 of the occluded trials).
pub fn trimmed_clear_of(neighbour: &OrientedBox3, points: &[Point3<f64>]) -> Option<OrientedBox3> {
    let to_box = neighbour.pose().inverse();
    let inside: Vec<Vector3<f64>> = points.iter().filter(|p| neighbour.contains(p)).map(|p| (to_box * p).coords).collect();
    if inside.is_empty() {
        return Some(*neighbour);
    }
    let half = neighbour.size / 2.0;
    // For each axis and side, how far the face moves in to clear the points.
    let (axis, side, cut) = (0..3)
        .flat_map(|i| [1.0, -1.0].map(|side: f64| (i, side)))
        .map(|(i, side)| {
            let nearest = inside.iter().map(|q| side * q[i]).fold(f64::INFINITY, f64::min);
            (i, side, half[i] - nearest + TRIM_CLEARANCE_M)
        })
        .min_by(|a, b| (a.2 / neighbour.size[a.0]).total_cmp(&(b.2 / neighbour.size[b.0])))?;
    if cut > MAX_TRIMMED_SHARE * neighbour.size[axis] {
        return None;
    }
    let mut trimmed = *neighbour;
    trimmed.size[axis] -= cut;
    trimmed.center -= neighbour.rotation.matrix().column(axis) * (side * cut / 2.0);
    Some(trimmed)
}

/// A trimmed box's face stops this far short of the target's points, metres.
pub const TRIM_CLEARANCE_M: f64 = 0.001;

/// Least height of the gripper above the table at the grasp, metres.
pub const TABLE_CLEARANCE_M: f64 = 0.002;
/// The pads' Coulomb friction coefficient the planner assumes **(decision)**:
/// rubber on card, plastic and fruit skin, the friction cone's half angle
/// atan(0.5) = 26.6 degrees (also the point-level baseline's default
/// [`super::antipodal_baseline::AntipodalConfig::friction_coefficient`]). A
/// grasp fitted to the table is not shortened so far that its pads would
/// meet a round target outside that cone
/// ([`TargetShape::least_depth_within_contact_angle`]): a water bottle lying
/// down, grasped from above its flank at 34 degrees, had its depth cut from
/// 34 to 18 mm to keep the lower finger off the table; the pads met the
/// bottle 16 mm off its axis, and it slipped at 34 degrees (seed 6410 of the
/// occluded trials).
pub const PAD_FRICTION_COEFFICIENT: f64 = 0.5;

/// A grasp keeps at least this fraction of its depth when it is fitted to the table.
pub const MIN_DEPTH_FRACTION: f64 = 0.5;

/// The grasp with its depth shortened so that no gripper part (fingers at
/// the opening for its width, palm) comes lower than [`TABLE_CLEARANCE_M`]
/// above the table **(decision, beyond the thesis)**: a downward grasp on a
/// thin object (a pen, a lying screwdriver) reaches past the axis only as far
/// as the table lets it, instead of being rejected. Grasps that would keep
/// less than [`MIN_DEPTH_FRACTION`] of their depth, or whose approach does
/// not descend, are returned unchanged (the collision check decides). The
/// planner also keeps a round target's grasp at its own depth where the fit
/// would leave its pads outside the friction cone ([`PAD_FRICTION_COEFFICIENT`]).
pub fn fit_depth_to_table(grasp: &Grasp, table: &TablePlane, collision: &CollisionConfig) -> Grasp {
    let gripper = &collision.gripper;
    let descent = -grasp.approach().dot(&table.up);
    if descent < 0.05 {
        return *grasp;
    }
    let tool = grasp.tool_pose(gripper);
    let [neg, pos] = gripper.finger_boxes_in_tool(collision.opening_of(grasp));
    let lowest = [neg, pos, gripper.palm_box_in_tool()]
        .iter()
        .map(|(pose, half)| table.lowest_height_of_box(&(tool * pose), half))
        .fold(f64::INFINITY, f64::min);
    let deficit = TABLE_CLEARANCE_M - lowest;
    if deficit <= 0.0 {
        return *grasp;
    }
    let depth = grasp.depth - deficit / descent;
    if depth < MIN_DEPTH_FRACTION * grasp.depth {
        return *grasp;
    }
    Grasp { depth, ..*grasp }
}

fn validate_confidence(score: f64) -> Result<(), InfeasibleReason> {
    if score.is_finite() && score >= 0.0 { Ok(()) } else { Err(InfeasibleReason::InvalidConfidence { score }) }
}

fn finite_box(b: &OrientedBox3) -> bool {
    b.center.coords.iter().chain(b.size.iter()).chain(b.rotation.matrix().iter()).all(|v| v.is_finite())
}

/// Matches current detections to cached ones: for each current detection in
/// order, the unmatched cached detection of the same class with the highest
/// oriented 3D IoU, which must be at least `iou_threshold`. Returns the
/// cached index of every current detection, or `None` when one has no match
/// (a new or moved object). Cached detections left unmatched are objects
/// that have gone.
pub fn match_scene(cached: &[SceneObject], current: &[SceneObject], iou_threshold: f64) -> Option<Vec<usize>> {
    let mut taken = vec![false; cached.len()];
    let mut mapping = Vec::with_capacity(current.len());
    for object in current {
        let best = cached
            .iter()
            .enumerate()
            .filter(|(j, c)| !taken[*j] && c.class == object.class)
            .map(|(j, c)| (j, iou_3d(&c.bbox, &object.bbox)))
            .max_by(|a, b| a.1.total_cmp(&b.1))?;
        let same = best.1 >= iou_threshold;
        if !same {
            return None;
        }
        taken[best.0] = true;
        mapping.push(best.0);
    }
    Some(mapping)
}

/// Which of the two modes of 6.5.3 a request runs in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GraspMode {
    /// Mode 1: precompute every object, answer from the cache until the scene changes.
    PrecomputeScene,
    /// Mode 2: grasp only the requested target, fresh.
    TargetOnly,
}

/// The answer to a grasp request.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspAnswer {
    /// The target's grasps (object index into the request's detections).
    pub grasps: ObjectGrasps,
    /// Whether it came from mode 1's cache without computing anything.
    pub from_cache: bool,
}

#[derive(Debug, Clone)]
struct SceneCache {
    objects: Vec<SceneObject>,
    context: SceneContext,
    results: Vec<Result<ObjectGrasps, NoFeasibleGrasp>>,
}

/// GoalGrasp with mode 1's cache and an arm to check reachability with.
#[derive(Debug, Clone)]
pub struct GoalGrasp<R> {
    config: GoalGraspConfig,
    reach: R,
    cache: Option<SceneCache>,
}

impl<R: Reachability> GoalGrasp<R> {
    /// GoalGrasp with an empty cache.
    pub fn new(config: GoalGraspConfig, reach: R) -> GoalGrasp<R> {
        GoalGrasp { config, reach, cache: None }
    }

    /// The configuration.
    pub fn config(&self) -> &GoalGraspConfig {
        &self.config
    }

    /// Forgets mode 1's cache.
    pub fn invalidate(&mut self) {
        self.cache = None;
    }

    /// Whether mode 1 would answer `objects` in `context` from the cache.
    pub fn is_cached(&self, objects: &[SceneObject], context: &SceneContext) -> bool {
        self.cached_mapping(objects, context).is_some()
    }

    /// Mode 1's first step: computes and caches every object's grasps
    /// (Alg. 4), returning them in detection order.
    pub fn precompute(
        &mut self,
        objects: &[SceneObject],
        context: &SceneContext,
    ) -> &[Result<ObjectGrasps, NoFeasibleGrasp>] {
        let results = scene_grasps(objects, context, &self.config, &self.reach);
        let cache = self.cache.insert(SceneCache { objects: objects.to_vec(), context: context.clone(), results });
        &cache.results
    }

    /// Grasps for the detection of class `target_class` in `objects` (when
    /// several detections have that class, the one with the best grasp).
    ///
    /// # Errors
    ///
    /// [`InfeasibleReason::TargetNotDetected`] when no detection has the
    /// class; otherwise the target's own [`NoFeasibleGrasp`] (of the first
    /// such detection when none has a grasp).
    pub fn request(
        &mut self,
        mode: GraspMode,
        objects: &[SceneObject],
        context: &SceneContext,
        target_class: &str,
    ) -> Result<GraspAnswer, NoFeasibleGrasp> {
        let targets: Vec<usize> = (0..objects.len()).filter(|i| objects[*i].class == target_class).collect();
        if targets.is_empty() {
            return Err(NoFeasibleGrasp {
                object: None,
                class: target_class.to_string(),
                reason: InfeasibleReason::TargetNotDetected,
            });
        }
        let (results, from_cache): (Vec<Result<ObjectGrasps, NoFeasibleGrasp>>, bool) = match mode {
            GraspMode::TargetOnly => (
                targets.iter().map(|i| object_grasps(objects, *i, context, &self.config, &self.reach)).collect(),
                false,
            ),
            GraspMode::PrecomputeScene => match self.cached_mapping(objects, context) {
                Some(mapping) => {
                    let cache = self.cache.as_ref().map_or(&[][..], |c| &c.results[..]);
                    let results = targets
                        .iter()
                        .map(|i| match &cache[mapping[*i]] {
                            Ok(g) => Ok(g.renumbered(*i)),
                            Err(e) => Err(NoFeasibleGrasp { object: Some(*i), ..e.clone() }),
                        })
                        .collect();
                    (results, true)
                }
                None => {
                    let all = self.precompute(objects, context);
                    (targets.iter().map(|i| all[*i].clone()).collect(), false)
                }
            },
        };
        best_of(results).map(|grasps| GraspAnswer { grasps, from_cache })
    }

    fn cached_mapping(&self, objects: &[SceneObject], context: &SceneContext) -> Option<Vec<usize>> {
        let cache = self.cache.as_ref()?;
        if !same_place(&cache.context, context) {
            return None;
        }
        match_scene(&cache.objects, objects, self.config.scene_change_iou)
    }
}

/// Whether two contexts put the scene in the same place: every field but
/// the seen points, which are not compared.
fn same_place(a: &SceneContext, b: &SceneContext) -> bool {
    // Spelled out, so that a new field has to be placed on one side or the other.
    let SceneContext { gravity, table, base_from_scene, viewpoint, seen_surface: _ } = a;
    *gravity == b.gravity && *table == b.table && *base_from_scene == b.base_from_scene && *viewpoint == b.viewpoint
}

/// The result with the best top grasp, or the first error when none has one.
fn best_of(results: Vec<Result<ObjectGrasps, NoFeasibleGrasp>>) -> Result<ObjectGrasps, NoFeasibleGrasp> {
    let mut best: Option<ObjectGrasps> = None;
    let mut first_error = None;
    for result in results {
        match result {
            Ok(g) => {
                if best.as_ref().is_none_or(|b| g.best_score() > b.best_score()) {
                    best = Some(g);
                }
            }
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    match (best, first_error) {
        (Some(g), _) => Ok(g),
        (None, Some(e)) => Err(e),
        (None, None) => {
            Err(NoFeasibleGrasp { object: None, class: String::new(), reason: InfeasibleReason::TargetNotDetected })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grasp::{AnyPoseReachable, filters::approach_cosine_distance};
    use nalgebra::{Matrix3, Rotation3};

    /// Table top at camera y = 0.5 (level camera, y down); objects at z ~ 0.8.
    const TABLE_Y: f64 = 0.5;

    fn resting(class: &str, x: f64, size: Vector3<f64>) -> SceneObject {
        let bbox =
            OrientedBox3 { center: Point3::new(x, TABLE_Y - size.y / 2.0, 0.8), size, rotation: Rotation3::identity() };
        SceneObject::new(class, 0.9, bbox)
    }

    fn context() -> SceneContext {
        SceneContext {
            table: Some(TablePlane { point: Point3::new(0.0, TABLE_Y, 0.0), up: -Vector3::y_axis() }),
            ..SceneContext::level_camera()
        }
    }

    fn bottle(x: f64) -> SceneObject {
        // Box axes shuffled: the 22 cm edge is the box's x, pointing along camera y.
        let m = Matrix3::from_columns(&[Vector3::y(), Vector3::z(), Vector3::x()]);
        let bbox = OrientedBox3 {
            center: Point3::new(x, TABLE_Y - 0.11, 0.8),
            size: Vector3::new(0.22, 0.07, 0.07),
            rotation: Rotation3::from_matrix_unchecked(m),
        };
        SceneObject::new("water_bottle", 0.8, bbox)
    }

    #[test]
    fn every_family_gets_sorted_feasible_grasps_on_a_table() {
        let objects = vec![
            bottle(-0.45),
            resting("apple", -0.3, Vector3::repeat(0.075)),
            resting("banana", -0.15, Vector3::new(0.2, 0.035, 0.05)),
            resting("bowl", 0.05, Vector3::new(0.15, 0.06, 0.15)),
            resting("screwdriver", 0.25, Vector3::new(0.2, 0.03, 0.03)),
            resting("tape", 0.45, Vector3::new(0.1, 0.05, 0.1)),
            resting("medicine_box", 0.6, Vector3::new(0.08, 0.05, 0.04)),
        ];
        // Sorted by score alone (the neighbour clearance reorders them: see below).
        let config = GoalGraspConfig { neighbour_clearance_m: 0.0, ..GoalGraspConfig::default() };
        let g = validate_gravity(&context().gravity).expect("valid");
        for (i, result) in scene_grasps(&objects, &context(), &config, &AnyPoseReachable).into_iter().enumerate() {
            let found = result.unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(found.object, i);
            assert!(found.counts.kept > 0 && found.counts.kept == found.grasps.len());
            assert!(found.grasps.windows(2).all(|w| w[0].score >= w[1].score - SCORE_RESOLUTION), "sorted");
            for grasp in &found.grasps {
                assert_eq!(grasp.object, i);
                assert!(approach_cosine_distance(grasp, &g) < config.filters.th0_cosine_distance);
                assert!(grasp.width < 0.085);
                assert!(grasp.score > 0.0 && grasp.score <= objects[i].score + 1e-12);
                let m = grasp.rotation.matrix();
                assert!((m.transpose() * m - Matrix3::identity()).abs().max() < 1e-9);
                assert!((m.determinant() - 1.0).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn standing_bottle_grasps_close_across_its_diameter() {
        let objects = vec![bottle(0.0)];
        let found =
            object_grasps(&objects, 0, &context(), &GoalGraspConfig::default(), &AnyPoseReachable).expect("bottle");
        assert_eq!(found.family, Some(ShapeFamily::Cylinder));
        for grasp in &found.grasps {
            assert!((grasp.width - 0.07).abs() < 1e-12);
            // Closing is horizontal: perpendicular to the standing axis.
            assert!(grasp.closing().y.abs() < 1e-9);
        }
        // The best grasp's contact point is at the bottle's centre height.
        let best = found.best().expect("non-empty");
        assert!((best.fingertip_center() - objects[0].bbox.center).norm() < 0.03);
    }

    #[test]
    fn a_neighbour_removes_the_grasps_on_its_side() {
        let target = resting("medicine_box", 0.0, Vector3::new(0.06, 0.05, 0.04));
        let alone =
            object_grasps(std::slice::from_ref(&target), 0, &context(), &GoalGraspConfig::default(), &AnyPoseReachable)
                .expect("free box");
        // A tall box 1.5 cm to the right (+x) of the target.
        let wall = resting("large_box", 0.03 + 0.015 + 0.05, Vector3::new(0.1, 0.2, 0.2));
        let crowded = object_grasps(&[target, wall], 0, &context(), &GoalGraspConfig::default(), &AnyPoseReachable)
            .expect("still graspable from elsewhere");
        assert!(crowded.grasps.len() < alone.grasps.len());
        assert!(crowded.counts.too_close + crowded.counts.collision > 0);
        // Collisions are told apart by what the gripper hit, and add up.
        let c = crowded.counts;
        assert_eq!(
            c.collision,
            c.collision_with_table + c.collision_with_target + c.collision_with_other_object + c.collision_with_seen_surface
        );
        assert_eq!(alone.counts.collision_with_other_object, 0, "alone, nothing else can be hit: {}", alone.counts);
        assert!(c.collision_with_other_object > alone.counts.collision_with_other_object || c.too_close > 0, "{c}");
        assert!(c.to_string().contains(&format!("{} colliding ({} with the table", c.collision, c.collision_with_table)), "{c}");
        for grasp in &crowded.grasps {
            // No grasp enters from the +x face next to the wall.
            assert!(grasp.translation.x < 0.03 - 1e-9 || grasp.approach().x > -0.5);
        }
    }

    #[test]
    fn a_grasp_comes_through_a_hidden_face_within_60_degrees_of_straight_in() {
        // Approaching along -x, tilted from it by `degrees` towards +y (down in the camera frame).
        let approaching = |degrees: f64| {
            let a = f64::to_radians(degrees);
            Grasp::from_axes(&Vector3::new(-a.cos(), a.sin(), 0.0), &Vector3::z(), Point3::origin(), 0.05, 0.02).expect("a grasp")
        };
        let outward = Vector3::x() * 2.0;
        assert!(comes_through_hidden_face(&approaching(0.0), &outward));
        assert!(comes_through_hidden_face(&approaching(59.0), &outward));
        assert!(!comes_through_hidden_face(&approaching(61.0), &outward));
        assert!(!comes_through_hidden_face(&approaching(90.0), &outward), "from above");
        assert!(!comes_through_hidden_face(&approaching(180.0), &outward), "from the seen side");
    }

    #[test]
    fn a_half_hidden_boxs_grasps_do_not_come_through_its_hidden_face_where_others_are_kept() {
        // A remote lying flat, seen up to x = +5 cm: an occluder hides its +x face, and it may go on past it.
        let target = resting("remote_control", 0.0, Vector3::new(0.1, 0.025, 0.05));
        let config = GoalGraspConfig::default();
        let through = |found: &ObjectGrasps| found.grasps.iter().filter(|g| comes_through_hidden_face(g, &Vector3::x())).count();
        let open = object_grasps(std::slice::from_ref(&target), 0, &context(), &config, &AnyPoseReachable).expect("graspable");
        assert!(through(&open) > 0, "in the open some grasps come in level from +x");
        let hidden = target.with_hidden_side(Some(Vector3::x()));
        let found = object_grasps(std::slice::from_ref(&hidden), 0, &context(), &config, &AnyPoseReachable).expect("graspable");
        assert!(!found.grasps.is_empty());
        assert_eq!(through(&found), 0, "{:?}", found.grasps.iter().map(Grasp::approach).collect::<Vec<_>>());
    }

    #[test]
    fn grasps_with_little_room_to_the_stroke_come_after_the_others() {
        // A medicine box lying flat whose length leaves the fingers 2 mm of their 85 mm stroke.
        let target = resting("medicine_box", 0.0, Vector3::new(0.083, 0.023, 0.05));
        let found = object_grasps(std::slice::from_ref(&target), 0, &context(), &GoalGraspConfig::default(), &AnyPoseReachable)
            .expect("graspable");
        let stroke = GoalGraspConfig::default().collision.gripper.stroke_m;
        let tight = |g: &Grasp| stroke - g.width < MIN_STROKE_ROOM_M;
        let first_tight = found.grasps.iter().position(tight).expect("pinches along the length are kept");
        assert!(first_tight > 0, "a pinch across a shorter edge comes first");
        assert!(found.grasps[first_tight..].iter().all(tight), "every tight grasp after every roomy one");
        // By score alone a pinch along the length would have come first.
        let best_tight = found.grasps[first_tight..].iter().map(|g| g.score).fold(0.0, f64::max);
        assert!(best_tight >= found.grasps[0].score - SCORE_RESOLUTION, "{best_tight} < {}", found.grasps[0].score);
        for group in [&found.grasps[..first_tight], &found.grasps[first_tight..]] {
            assert!(group.windows(2).all(|w| w[0].score >= w[1].score - SCORE_RESOLUTION), "sorted");
        }
    }

    /// Where the first grasp that `clears` does not is, after checking that
    /// some come before it, that none after it clears, and that each part is
    /// sorted by score.
    fn clear_ones_first_each_by_score(grasps: &[Grasp], clears: impl Fn(&Grasp) -> bool) -> usize {
        let first_close = grasps.iter().position(|g| !clears(g)).unwrap_or(grasps.len());
        assert!(first_close > 0 && grasps[first_close..].iter().all(|g| !clears(g)));
        for group in [&grasps[..first_close], &grasps[first_close..]] {
            assert!(group.windows(2).all(|w| w[0].score >= w[1].score - SCORE_RESOLUTION), "sorted");
        }
        first_close
    }

    #[test]
    fn grasps_that_clear_the_neighbours_come_first_opened_less_where_that_clears_them() {
        // The box of the test above and a book lying 2.5 cm to its right (+x),
        // 3 cm high (under the palm of a grasp from above); the fingers open 3 cm
        // wider than the grasp, as in the trials.
        let target = resting("medicine_box", 0.0, Vector3::new(0.06, 0.05, 0.04));
        let wall = resting("book", 0.03 + 0.025 + 0.05, Vector3::new(0.1, 0.03, 0.2));
        let objects = [target, wall];
        let mut config = GoalGraspConfig::default();
        config.collision.opening_margin_m = 0.03;
        let by_score = GoalGraspConfig { neighbour_clearance_m: 0.0, ..config };
        let plain = object_grasps(&objects, 0, &context(), &by_score, &AnyPoseReachable).expect("graspable");
        let cleared = object_grasps(&objects, 0, &context(), &config, &AnyPoseReachable).expect("graspable");
        let table = context().table;
        let world = CollisionWorld::new(config.collision, table, [(1, &objects[1].bbox)], TargetShape::None);
        let clears = |g: &Grasp| world.clears_neighbours_by(g, config.neighbour_clearance_m);
        // By score alone the best grasp's fingers pass within 1 cm of the wall.
        assert!(!clears(&plain.grasps[0]) && plain.grasps.iter().all(|g| g.opening_margin_m.is_none()));
        // With the preference, the clear grasps come first, each group by score.
        assert_eq!(cleared.grasps.len(), plain.grasps.len());
        clear_ones_first_each_by_score(&cleared.grasps, clears);
        // Some clear only with the fingers opened 1 cm wider than the grasp, and pass the check so.
        let narrowed: Vec<&Grasp> = cleared.grasps.iter().filter(|g| g.opening_margin_m.is_some()).collect();
        assert!(!narrowed.is_empty());
        for g in narrowed {
            assert_eq!(g.opening_margin_m, Some(config.near_neighbour_opening_margin_m));
            assert!(clears(g) && !clears(&Grasp { opening_margin_m: None, ..*g }) && world.check(g).is_ok());
        }
        // A target whose outline is hidden in part asks only the smaller clearance, which every grasp
        // here has, so it keeps the score order (the next test has some that pass closer); a little
        // hidden is not enough.
        let with_outline = |share| {
            let hidden = [objects[0].clone().with_hidden_outline(Some(share)), objects[1].clone()];
            object_grasps(&hidden, 0, &context(), &config, &AnyPoseReachable).expect("graspable").grasps
        };
        let hidden = with_outline(MAX_HIDDEN_OUTLINE_FOR_CLEARANCE + 0.1);
        assert_eq!(hidden.len(), plain.grasps.len());
        assert!(hidden.iter().all(|g| world.clears_neighbours_by(g, HIDDEN_TARGET_NEIGHBOUR_CLEARANCE_M)));
        for (h, p) in hidden.iter().zip(&plain.grasps) {
            assert_eq!((h.rotation, h.translation, h.score), (p.rotation, p.translation, p.score));
        }
        assert_eq!(with_outline(MAX_HIDDEN_OUTLINE_FOR_CLEARANCE - 0.1), cleared.grasps);
        // Its sides not seen whole, the box's fingers open to the stroke wherever that clears the wall.
        let stroke = config.collision.gripper.stroke_m;
        let wide = |g: &Grasp| Grasp { opening_margin_m: Some(stroke - g.width), ..*g };
        assert!(hidden.iter().any(|g| g.opening_margin_m.is_some()));
        for g in &hidden {
            match g.opening_margin_m {
                Some(_) => assert!(config.collision.opening_of(g) == stroke && world.check(g).is_ok()),
                None => assert!(world.check(&wide(g)).is_err()),
            }
        }
    }

    #[test]
    fn a_half_hidden_box_puts_first_the_grasps_clearing_its_neighbours_by_2_mm() {
        // A medicine box half hidden, a book standing 1 cm to its right (+x): its fingers open to the stroke.
        let target = resting("medicine_box", 0.0, Vector3::new(0.06, 0.05, 0.04)).with_hidden_outline(Some(0.5));
        let wall = resting("book", 0.03 + 0.01 + 0.05, Vector3::new(0.1, 0.03, 0.2));
        let objects = [target, wall];
        let config = GoalGraspConfig::default();
        let found = object_grasps(&objects, 0, &context(), &config, &AnyPoseReachable).expect("graspable").grasps;
        let by_score = GoalGraspConfig { neighbour_clearance_m: 0.0, ..config };
        let plain = object_grasps(&objects, 0, &context(), &by_score, &AnyPoseReachable).expect("graspable").grasps;
        let world = CollisionWorld::new(config.collision, context().table, [(1, &objects[1].bbox)], TargetShape::None);
        let clears = |g: &Grasp| world.clears_neighbours_by(g, HIDDEN_TARGET_NEIGHBOUR_CLEARANCE_M);
        // The same grasps, those clearing the book by 2 mm first, each group by score.
        assert_eq!(found.len(), plain.len());
        let first_close = clear_ones_first_each_by_score(&found, clears);
        assert!(first_close < found.len(), "some pass within 2 mm of the book");
        // By score alone some that pass within 2 mm would come before some that clear it.
        assert!(plain.iter().skip_while(|g| clears(g)).any(clears));
        // Its sides not seen whole, every grasp opens to the stroke here.
        let stroke = config.collision.gripper.stroke_m;
        assert!(found.iter().all(|g| g.opening_margin_m.is_some_and(|_| (config.collision.opening_of(g) - stroke).abs() < 1e-12)));
    }

    #[test]
    fn a_half_hidden_targets_fingers_are_not_opened_less_to_clear_a_neighbour() {
        // A pill bottle with a book 17 mm to its right (+x); the fingers open 3 cm wider than the grasp.
        let mut config = GoalGraspConfig::default();
        config.collision.opening_margin_m = 0.03;
        let target = resting("pill_bottle", 0.0, Vector3::new(0.044, 0.068, 0.044));
        let wall = resting("book", 0.022 + 0.017 + 0.05, Vector3::new(0.1, 0.03, 0.2));
        let world = CollisionWorld::new(config.collision, context().table, [(1, &wall.bbox)], TargetShape::None);
        let grasps = |target: SceneObject| {
            object_grasps(&[target, wall.clone()], 0, &context(), &config, &AnyPoseReachable).expect("graspable").grasps
        };
        let narrowed = |g: &Grasp| g.opening_margin_m == Some(config.near_neighbour_opening_margin_m);
        // Seen whole, some of its grasps are opened less to clear the book by 1 cm.
        assert!(grasps(target.clone()).iter().any(narrowed));
        // Half hidden, none is, although some would clear it by 2 mm only so; those come after the ones that clear it.
        let hidden = grasps(target.with_hidden_outline(Some(0.5)));
        assert!(hidden.iter().all(|g| g.opening_margin_m.is_none()));
        let clears = |g: &Grasp| world.clears_neighbours_by(g, HIDDEN_TARGET_NEIGHBOUR_CLEARANCE_M);
        let clears_narrowed = |g: &Grasp| clears(&Grasp { opening_margin_m: Some(config.near_neighbour_opening_margin_m), ..*g });
        let first_close = hidden.iter().position(|g| !clears(g)).expect("some pass within 2 mm of the book");
        assert!(hidden[first_close..].iter().all(|g| !clears(g)));
        assert!(hidden[first_close..].iter().any(clears_narrowed));
    }

    #[test]
    fn a_half_hidden_cucumber_opens_the_fingers_to_the_stroke_and_a_half_hidden_pen_does_not() {
        let config = GoalGraspConfig::default();
        let stroke = config.collision.gripper.stroke_m;
        let grasps = |object: SceneObject| object_grasps(&[object], 0, &context(), &config, &AnyPoseReachable).expect("graspable").grasps;
        let hidden = Some(MAX_HIDDEN_OUTLINE_FOR_CLEARANCE + 0.1);
        let cucumber = resting("cucumber", 0.0, Vector3::new(0.2, 0.04, 0.04));
        let pen = resting("pen", 0.0, Vector3::new(0.14, 0.012, 0.012));
        // Seen whole, neither opens wider than the default margin.
        for seen in [grasps(cucumber.clone()), grasps(pen.clone())] {
            assert!(!seen.is_empty() && seen.iter().all(|g| g.opening_margin_m.is_none()));
        }
        // Half hidden, the cucumber's grasps open to the stroke wherever that clears the table; the pen's do not.
        let wide = grasps(cucumber.with_hidden_outline(hidden));
        assert!(wide.iter().any(|g| g.opening_margin_m.is_some()));
        for g in wide.iter().filter(|g| g.opening_margin_m.is_some()) {
            assert!((config.collision.opening_of(g) - stroke).abs() < 1e-12, "{g:?}");
        }
        assert!(grasps(pen.with_hidden_outline(hidden)).iter().all(|g| g.opening_margin_m.is_none()));
    }

    #[test]
    fn grasps_onto_low_neighbours_are_kept_shallower_when_nothing_else_is() {
        // A 7 cm apple ringed 6 mm off by four 4 cm high boxes: sent down past
        // its middle (3.5 cm up) the fingertips come onto the boxes, and from
        // the side the gripper runs into them.
        let apple = resting("apple", 0.0, Vector3::repeat(0.07));
        let side = 0.035 + 0.006 + 0.03;
        let ring = [
            OrientedBox3 { center: Point3::new(side, TABLE_Y - 0.02, 0.8), size: Vector3::new(0.06, 0.04, 0.2), rotation: Rotation3::identity() },
            OrientedBox3 { center: Point3::new(-side, TABLE_Y - 0.02, 0.8), size: Vector3::new(0.06, 0.04, 0.2), rotation: Rotation3::identity() },
            OrientedBox3 { center: Point3::new(0.0, TABLE_Y - 0.02, 0.8 + side), size: Vector3::new(0.2, 0.04, 0.06), rotation: Rotation3::identity() },
            OrientedBox3 { center: Point3::new(0.0, TABLE_Y - 0.02, 0.8 - side), size: Vector3::new(0.2, 0.04, 0.06), rotation: Rotation3::identity() },
        ];
        let objects: Vec<SceneObject> = std::iter::once(apple).chain(ring.iter().map(|b| SceneObject::new("book", 0.9, *b))).collect();
        let strict = GoalGraspConfig { shallower_near_neighbours: false, ..GoalGraspConfig::default() };
        let none = object_grasps(&objects, 0, &context(), &strict, &AnyPoseReachable).expect_err("every grasp hits the ring");
        let InfeasibleReason::AllRejected { counts } = none.reason else { panic!("{none}") };
        assert!(counts.collision_with_other_object > 0, "{counts}");
        let config = GoalGraspConfig::default();
        let kept = object_grasps(&objects, 0, &context(), &config, &AnyPoseReachable).expect("shallower grasps clear the ring");
        assert!(kept.counts.kept_shallower == kept.grasps.len() && kept.counts.kept == kept.grasps.len(), "{}", kept.counts);
        assert!(kept.counts.to_string().contains("reaching less deep"), "{}", kept.counts);
        let world = CollisionWorld::new(config.collision, context().table, ring.iter().enumerate().map(|(i, b)| (i + 1, b)), TargetShape::None);
        for g in &kept.grasps {
            assert!(world.check(g).is_ok());
            // The fingertips stop over the ring's top (4 cm up) and above the apple's bottom half.
            let tips_height = TABLE_Y - g.fingertip_center().y;
            assert!(tips_height > 0.04 && tips_height < 0.07, "{tips_height}");
        }
    }

    #[test]
    fn an_object_only_the_camera_saw_removes_the_grasps_on_its_side() {
        // The same box and wall as above, but the wall was not detected: only
        // the points of its top (y = 0.3) and of its face towards the target
        // (x = 0.045) tell it is there.
        let target = resting("medicine_box", 0.0, Vector3::new(0.06, 0.05, 0.04));
        let mut wall = Vec::new();
        for i in 0..=40 {
            for j in 0..=40 {
                let (a, b) = (f64::from(i) / 40.0, f64::from(j) / 40.0);
                wall.push(Point3::new(0.045 + 0.1 * a, 0.3, 0.7 + 0.2 * b));
                wall.push(Point3::new(0.045, 0.3 + 0.2 * a, 0.7 + 0.2 * b));
            }
        }
        let blind = object_grasps(std::slice::from_ref(&target), 0, &context(), &GoalGraspConfig::default(), &AnyPoseReachable)
            .expect("free box");
        let from_right = |g: &Grasp| g.translation.x > 0.03 - 1e-9 && g.approach().x < -0.5;
        assert!(blind.grasps.iter().any(from_right), "without the points some grasps come in from the right");
        let seeing = SceneContext { seen_surface: wall.clone().into(), ..context() };
        let config = GoalGraspConfig::default();
        let seen = object_grasps(std::slice::from_ref(&target), 0, &seeing, &config, &AnyPoseReachable).expect("still graspable");
        let c = seen.counts;
        assert!(c.collision_with_seen_surface > 0, "{c}");
        assert!(c.to_string().contains(&format!("{} with seen points no box holds", c.collision_with_seen_surface)), "{c}");
        assert!(!seen.grasps.is_empty() && !seen.grasps.iter().any(from_right));
        // Every kept grasp's gripper sweeps clear of the points, as the world checks it.
        let world = CollisionWorld::new(config.collision, context().table, [], TargetShape::None).with_seen_surface(&wall, &target.bbox, &[]);
        assert!(seen.grasps.iter().all(|g| world.check_seen_surface(g).is_ok()));
        // The target's own points are not obstacles to its grasps.
        let mut own = Vec::new();
        for i in 0..=20 {
            for j in 0..=20 {
                let (a, b) = (f64::from(i) / 20.0, f64::from(j) / 20.0);
                own.push(Point3::new(-0.03 + 0.06 * a, 0.45, 0.78 + 0.04 * b));
                own.push(Point3::new(0.03, 0.45 + 0.05 * a, 0.78 + 0.04 * b));
            }
        }
        let with_own = SceneContext { seen_surface: own.into(), ..context() };
        let unhindered = object_grasps(std::slice::from_ref(&target), 0, &with_own, &config, &AnyPoseReachable).expect("free box");
        assert_eq!(unhindered.grasps, blind.grasps);
    }

    #[test]
    fn grasps_only_eq_6_4_drops_are_a_fallback_behind_those_that_pass_it() {
        let target = resting("medicine_box", 0.0, Vector3::new(0.06, 0.05, 0.04));
        // A neighbour 30 cm away: no gripper part can reach it.
        let far = resting("apple", 0.3, Vector3::repeat(0.07));
        let objects = [target, far];
        let strict = |th2_clearance_m| GoalGraspConfig {
            filters: FilterConfig { th2_clearance_m, ..FilterConfig::default() },
            ..GoalGraspConfig::default()
        };
        // TH2 of a metre: Eq. 6.4 drops every candidate, the collision check clears them.
        let fallback = object_grasps(&objects, 0, &context(), &strict(1.0), &AnyPoseReachable).expect("fallback");
        let c = fallback.counts;
        assert!(c.kept > 0 && c.kept_near_neighbour == c.kept, "{c}");
        assert!(c.too_close >= c.kept && c.to_string().contains("closer to another object than Eq. 6.4 allows"), "{c}");
        // Without the fallback, or without the collision check that must stand in for Eq. 6.4: no grasp.
        let off = GoalGraspConfig { near_neighbour_fallback: false, ..strict(1.0) };
        let err = object_grasps(&objects, 0, &context(), &off, &AnyPoseReachable).expect_err("all too close");
        assert!(matches!(err.reason, InfeasibleReason::AllRejected { ref counts } if counts.too_close > 0 && counts.kept == 0));
        let unchecked = GoalGraspConfig { check_collisions: false, ..strict(1.0) };
        assert!(object_grasps(&objects, 0, &context(), &unchecked, &AnyPoseReachable).is_err());
        // A TH2 that only some candidates pass: those are the grasps, none from the fallback.
        let some = strict(0.25);
        let passing = object_grasps(&objects, 0, &context(), &some, &AnyPoseReachable).expect("some pass");
        assert_eq!(passing.counts.kept_near_neighbour, 0);
        assert!(passing.counts.too_close > 0);
        for grasp in &passing.grasps {
            assert!(crate::grasp::filters::distance_to_box(&grasp.translation, &objects[1].bbox) > 0.25);
        }
    }

    #[test]
    fn a_second_detection_holding_the_targets_points_is_not_an_obstacle() {
        // An apple seen from the camera (its front half's points), and the same
        // apple detected a second time as a tape, with a box 1 cm larger.
        let apple = resting("apple", 0.0, Vector3::repeat(0.07));
        let centre = apple.bbox.center;
        let points: Vec<Point3<f64>> = (0..200)
            .map(|i| {
                let (a, b) = (f64::from(i % 20) / 20.0 * std::f64::consts::PI, f64::from(i / 20) / 10.0 * std::f64::consts::PI);
                centre + 0.035 * Vector3::new(a.cos() * b.sin(), -b.cos(), -a.sin() * b.sin())
            })
            .collect();
        let apple = apple.with_points(points.clone());
        let twin = SceneObject::new("tape", 0.4, OrientedBox3 { size: Vector3::repeat(0.08), ..apple.bbox });
        assert!(holds_the_points(&twin.bbox, &points));
        let found = object_grasps(&[apple.clone(), twin.clone()], 0, &context(), &GoalGraspConfig::default(), &AnyPoseReachable)
            .expect("the twin does not block the apple");
        assert_eq!(found.counts.neighbours_holding_the_target, 1);
        assert!(found.counts.to_string().contains("holding the target's own points"));
        // Judged as an obstacle (the apple without points), the twin would drop every grasp (Eq. 6.4 measures 0 to it).
        let as_obstacle = object_grasps(&[SceneObject { points: Vec::new(), ..apple.clone() }, twin], 0, &context(), &GoalGraspConfig::default(), &AnyPoseReachable);
        assert!(as_obstacle.is_err());
        // A neighbour beside the apple holds none of its points and stays an obstacle.
        let beside = resting("medicine_box", 0.07, Vector3::new(0.05, 0.1, 0.05));
        assert!(!holds_the_points(&beside.bbox, &points));
        let next_to = object_grasps(&[apple, beside], 0, &context(), &GoalGraspConfig::default(), &AnyPoseReachable).expect("apple");
        assert_eq!(next_to.counts.neighbours_holding_the_target, 0);
        assert!(next_to.counts.too_close + next_to.counts.collision_with_other_object > 0);
    }

    #[test]
    fn a_neighbours_box_reaching_into_the_targets_points_at_one_end_is_cut_back_to_clear_them() {
        // A box 200 x 100 x 100 mm at the origin; the target's points from x = 80 to 120 mm, 20 mm across.
        let neighbour = OrientedBox3 { center: Point3::origin(), size: Vector3::new(0.2, 0.1, 0.1), rotation: Rotation3::identity() };
        let points: Vec<Point3<f64>> =
            (0..=40).flat_map(|i| (0..=4).map(move |k| Point3::new(0.08 + 0.001 * f64::from(i), 0.005 * f64::from(k) - 0.01, 0.0))).collect();
        assert!(holds_the_points(&neighbour, &points));
        // Its +x face moves in to 1 mm short of x = 80 mm: 21 mm off its 200.
        let trimmed = trimmed_clear_of(&neighbour, &points).expect("one end");
        assert!((trimmed.size - Vector3::new(0.179, 0.1, 0.1)).norm() < 1e-12, "{:?}", trimmed.size);
        assert!((trimmed.center - Point3::new(-0.0105, 0.0, 0.0)).norm() < 1e-12, "{:?}", trimmed.center);
        assert!(!points.iter().any(|p| trimmed.contains(p)));
        // The same box turned: the cut is along its own axis.
        let turn = Rotation3::from_axis_angle(&Vector3::y_axis(), 0.6);
        let turned = OrientedBox3 { rotation: turn, ..neighbour };
        let turned_points: Vec<Point3<f64>> = points.iter().map(|p| turn * p).collect();
        let cut = trimmed_clear_of(&turned, &turned_points).expect("one end");
        assert!((cut.size - trimmed.size).norm() < 1e-12 && (cut.center - turn * trimmed.center).norm() < 1e-12);
        // Points reaching 60 mm in (30% of the edge) or through the middle: no cut keeps the box.
        let deep: Vec<Point3<f64>> = points.iter().map(|p| p - Vector3::x() * 0.04).collect();
        assert!(trimmed_clear_of(&neighbour, &deep).is_none());
        let through: Vec<Point3<f64>> = (0..=20).map(|i| Point3::new(0.01 * f64::from(i) - 0.1, 0.0, 0.0)).collect();
        assert!(trimmed_clear_of(&neighbour, &through).is_none());
    }

    #[test]
    fn a_neighbour_cut_back_from_the_target_stays_an_obstacle_to_its_grasps() {
        // A bottle standing at the origin (70 mm across, 200 mm tall), its seen
        // front half; a box 150 mm tall lying along x whose end RCV put 10 mm
        // past the bottle's axis: it holds a third of the bottle's points.
        let bottle = resting("water_bottle", 0.0, Vector3::new(0.07, 0.2, 0.07));
        let centre = bottle.bbox.center;
        let points: Vec<Point3<f64>> = (0..=40)
            .flat_map(|i| {
                let a = std::f64::consts::PI * f64::from(i) / 40.0;
                (0..10).map(move |k| centre + Vector3::new(0.035 * a.cos(), 0.015 * f64::from(k) - 0.07, -0.035 * a.sin()))
            })
            .collect();
        let long_box = resting("large_box", 0.11, Vector3::new(0.2, 0.15, 0.09));
        assert!(holds_the_points(&long_box.bbox, &points));
        let bottle = bottle.with_points(points);
        let found = object_grasps(&[bottle, long_box.clone()], 0, &context(), &GoalGraspConfig::default(), &AnyPoseReachable).expect("bottle");
        assert_eq!(found.counts.neighbours_holding_the_target, 0, "cut back, not left out");
        // Every grasp clears the box where it really ends, 5 mm clear of the bottle.
        let real_end = OrientedBox3 { center: Point3::new(0.14, long_box.bbox.center.y, 0.8), ..long_box.bbox };
        let config = GoalGraspConfig::default();
        let world = CollisionWorld::new(config.collision, context().table, [(1, &real_end)], TargetShape::None);
        assert!(!found.grasps.is_empty());
        for grasp in &found.grasps {
            assert!(world.check(grasp).is_ok(), "{grasp:?} hits the box");
        }
    }

    #[test]
    fn only_reachable_pre_grasps_and_grasps_are_kept() {
        let objects = vec![bottle(0.0)];
        // An arm that reaches only the half-space x <= 0 of the base (= camera) frame.
        let left = |pose: &Isometry3<f64>| pose.translation.vector.x <= 0.0;
        let config = GoalGraspConfig::default();
        let found = object_grasps(&objects, 0, &context(), &config, &left).expect("left side");
        assert!(found.counts.unreachable > 0);
        for grasp in &found.grasps {
            assert!(grasp.tool_pose(&config.collision.gripper).translation.vector.x <= 0.0);
            let pre = grasp.pre_grasp_tool_pose(&config.collision.gripper, config.collision.approach_distance_m);
            assert!(pre.translation.vector.x <= 0.0);
        }
        let limited = GoalGraspConfig { max_grasps: Some(5), ..config };
        let top5 = object_grasps(&objects, 0, &context(), &limited, &left).expect("left side");
        assert_eq!(top5.grasps, found.grasps[..5].to_vec());
        let nowhere = |_: &Isometry3<f64>| false;
        let err = object_grasps(&objects, 0, &context(), &config, &nowhere).expect_err("unreachable");
        assert!(
            matches!(err.reason, InfeasibleReason::AllRejected { ref counts } if counts.unreachable > 0 && counts.kept == 0)
        );
    }

    #[test]
    fn mode_1_answers_from_the_cache_until_a_box_moves() {
        let mut objects = vec![
            bottle(-0.2),
            resting("apple", 0.0, Vector3::repeat(0.075)),
            resting("bowl", 0.2, Vector3::new(0.15, 0.06, 0.15)),
        ];
        let mut goal = GoalGrasp::new(GoalGraspConfig::default(), AnyPoseReachable);
        let first = goal.request(GraspMode::PrecomputeScene, &objects, &context(), "apple").expect("apple");
        assert!(!first.from_cache);
        assert_eq!(first.grasps.object, 1);
        // The same scene, detections in another order and jittered by 1 mm.
        let mut again = vec![objects[2].clone(), objects[0].clone(), objects[1].clone()];
        again[2].bbox.center.x += 0.001;
        let second = goal.request(GraspMode::PrecomputeScene, &again, &context(), "apple").expect("apple");
        assert!(second.from_cache);
        assert_eq!(second.grasps.object, 2, "renumbered to the request's detections");
        assert!(second.grasps.grasps.iter().all(|g| g.object == 2));
        assert_eq!(second.grasps.grasps.len(), first.grasps.grasps.len());
        // The bottle is carried away: the rest is still served from the cache.
        let without_bottle = vec![objects[1].clone(), objects[2].clone()];
        assert!(
            goal.request(GraspMode::PrecomputeScene, &without_bottle, &context(), "bowl").expect("bowl").from_cache
        );
        // Mode 2 always computes.
        assert!(!goal.request(GraspMode::TargetOnly, &objects, &context(), "apple").expect("apple").from_cache);
        // The apple moves 3 cm: recomputed, then cached again.
        objects[1].bbox.center.x += 0.03;
        assert!(!goal.is_cached(&objects, &context()));
        assert!(!goal.request(GraspMode::PrecomputeScene, &objects, &context(), "apple").expect("apple").from_cache);
        assert!(goal.request(GraspMode::PrecomputeScene, &objects, &context(), "apple").expect("apple").from_cache);
        // A new object, or a changed context, invalidates too.
        objects.push(resting("lemon", 0.4, Vector3::repeat(0.06)));
        assert!(!goal.is_cached(&objects, &context()));
        objects.pop();
        let tilted = SceneContext { gravity: Vector3::new(0.0, 1.0, 0.1), ..context() };
        assert!(!goal.is_cached(&objects, &tilted));
        // A new frame of the same scene (other seen points) keeps the cache.
        let new_frame = SceneContext { seen_surface: vec![Point3::new(0.3, 0.45, 0.8)].into(), ..context() };
        assert!(goal.is_cached(&objects, &new_frame));
        goal.invalidate();
        assert!(!goal.is_cached(&objects, &context()));
    }

    #[test]
    fn bad_inputs_give_no_feasible_grasp_with_a_reason() {
        let config = GoalGraspConfig::default();
        let reason = |objects: &[SceneObject], ctx: &SceneContext| {
            object_grasps(objects, 0, ctx, &config, &AnyPoseReachable).expect_err("must fail").reason
        };
        let unknown = resting("teapot", 0.0, Vector3::repeat(0.05));
        assert_eq!(reason(&[unknown], &context()), InfeasibleReason::UnknownClass);
        let flat = resting("medicine_box", 0.0, Vector3::new(0.05, 0.0, 0.05));
        assert!(matches!(reason(&[flat], &context()), InfeasibleReason::DegenerateBox { .. }));
        let mut nan = resting("apple", 0.0, Vector3::repeat(0.07));
        nan.bbox.center.y = f64::NAN;
        assert!(matches!(reason(&[nan], &context()), InfeasibleReason::DegenerateBox { .. }));
        let grapefruit = resting("grapefruit", 0.0, Vector3::repeat(0.11));
        let too_wide = reason(&[grapefruit], &context());
        assert!(
            matches!(too_wide, InfeasibleReason::TooWideForGripper { narrowest_width_m, .. } if (narrowest_width_m - 0.11).abs() < 1e-12)
        );
        let large_box = resting("large_box", 0.0, Vector3::new(0.2, 0.15, 0.3));
        assert!(matches!(reason(&[large_box], &context()), InfeasibleReason::TooWideForGripper { .. }));
        let apple = resting("apple", 0.0, Vector3::repeat(0.07));
        let no_gravity = SceneContext { gravity: Vector3::zeros(), ..context() };
        assert_eq!(reason(std::slice::from_ref(&apple), &no_gravity), InfeasibleReason::InvalidGravity);
        let unsure = SceneObject { score: f64::NAN, ..apple.clone() };
        assert!(matches!(reason(&[unsure], &context()), InfeasibleReason::InvalidConfidence { .. }));
        let err =
            object_grasps(std::slice::from_ref(&apple), 3, &context(), &config, &AnyPoseReachable).expect_err("index");
        assert_eq!(err.reason, InfeasibleReason::NoSuchObject { index: 3, count: 1 });
        let mut goal = GoalGrasp::new(config, AnyPoseReachable);
        let err = goal.request(GraspMode::TargetOnly, &[apple], &context(), "pen").expect_err("no pen");
        assert_eq!((err.object, err.reason.clone()), (None, InfeasibleReason::TargetNotDetected));
        assert!(err.to_string().contains("pen"));
        // The message says what is wrong.
        let message = NoFeasibleGrasp { object: Some(0), class: "grapefruit".into(), reason: too_wide }.to_string();
        assert!(message.contains("too wide") && message.contains("grapefruit"), "{message}");
    }

    #[test]
    fn a_lying_bottles_grasps_are_not_shortened_past_the_depth_its_pads_need() {
        // A water bottle lying along x on the table, 66 mm across: grasps from above its flank keep the lower
        // finger off the table by stopping short, but not so short that the pads meet the flank outside the cone.
        let lying = resting("water_bottle", 0.0, Vector3::new(0.22, 0.066, 0.066));
        let config = GoalGraspConfig { max_grasps: None, ..GoalGraspConfig::default() };
        let context = context();
        let gravity = validate_gravity(&context.gravity).expect("valid");
        let (frame, candidates) = generate_candidates(&lying, &gravity, context.table.as_ref(), None, &config).expect("candidates");
        let bottle = TargetShape::for_frame(&frame);
        let cone = PAD_FRICTION_COEFFICIENT.atan();
        let table = context.table.expect("a table");
        // The table would cut some candidates past that depth.
        let too_short = candidates
            .iter()
            .filter(|g| {
                let fitted = fit_depth_to_table(g, &table, &config.collision);
                bottle.least_depth_within_contact_angle(g, cone).is_some_and(|least| fitted.depth < least.min(g.depth))
            })
            .count();
        assert!(too_short > 0, "no candidate the table cuts too short");
        let found = object_grasps(std::slice::from_ref(&lying), 0, &context, &config, &AnyPoseReachable).expect("grasps");
        assert!(found.grasps.iter().any(|g| g.depth < config.collision.gripper.max_grasp_depth_m - 0.006 - 1e-9), "some are shortened");
        for g in &found.grasps {
            let least = bottle.least_depth_within_contact_angle(g, cone);
            assert!(least.is_none_or(|least| g.depth >= least - 1e-12), "depth {} under {least:?}", g.depth);
        }
    }

    #[test]
    fn a_pinch_stops_short_of_a_thin_shafts_axis_when_its_tips_do_not_reach_it() {
        // A shaft along z through the origin; a pinch straight down (+y) onto its top at y = -r, closing along x:
        // its tips reach the axis at depth r.
        let along_z = Isometry3::rotation(Vector3::x() * std::f64::consts::FRAC_PI_2);
        assert!((along_z.rotation * Vector3::y() - Vector3::z()).norm() < 1e-12);
        let shaft = |radius: f64| TargetShape::Cylinder { pose: along_z, half_height: 0.07, radius };
        let pinch = |radius: f64, depth: f64| {
            Grasp::from_axes(&Vector3::y(), &Vector3::x(), Point3::new(0.0, -radius, 0.0), 2.0 * radius, depth).expect("axes")
        };
        let tool = Some(ShapeFamily::Tool);
        // A pen 12 mm thick: 5.4 mm deep stops 0.6 mm short, 6.6 mm reaches past the axis.
        assert!(stops_short_of_thin_shaft_axis(&pinch(0.006, 0.0054), tool, &shaft(0.006)));
        assert!(!stops_short_of_thin_shaft_axis(&pinch(0.006, 0.0066), tool, &shaft(0.006)));
        // A screwdriver's handle is not a thin shaft, and only tools have shafts.
        assert!(!stops_short_of_thin_shaft_axis(&pinch(0.017, 0.016), tool, &shaft(0.017)));
        assert!(!stops_short_of_thin_shaft_axis(&pinch(0.006, 0.0054), Some(ShapeFamily::Cylinder), &shaft(0.006)));
    }

    #[test]
    fn a_pen_seen_only_beside_a_tall_box_is_grasped_past_its_hidden_end() {
        // 60 mm of a pen seen along x, from x = -40 to 20 mm; a box 15 cm tall 30 mm beside its shaft from
        // x = -60 to 40 mm, where the palm (105 mm across the shaft) meets it.
        let pen = resting("pen", -0.01, Vector3::new(0.06, 0.011, 0.011));
        let mut tall = resting("large_box", -0.01, Vector3::new(0.1, 0.15, 0.06));
        tall.bbox.center.z = 0.8 + 0.0055 + 0.03 + 0.03;
        let plan = |target: SceneObject| object_grasps(&[target, tall.clone()], 0, &context(), &GoalGraspConfig::default(), &AnyPoseReachable);
        let seen_only = plan(pen.clone()).expect_err("no grasp on the seen part");
        assert!(matches!(seen_only.reason, InfeasibleReason::AllRejected { .. }), "{seen_only}");
        // With its +x end hidden, the shaft goes on past it to the pen's shortest length: there the palm is clear.
        let found = plan(pen.clone().with_hidden_side(Some(Vector3::x()))).expect("grasps past the hidden end");
        let far_end = 0.02 + family_tool::PEN_SHORTEST_LENGTH_M - 0.06;
        for g in &found.grasps {
            assert!(g.translation.x > 0.04 && g.translation.x < far_end, "{:?} not on the shaft past the box", g.translation);
            assert!(g.closing().x.abs() < 1e-9, "closes across the shaft");
        }
        // A screwdriver's hidden part may be its blade: no length is assumed.
        let screwdriver = SceneObject { class: "screwdriver".into(), ..pen.with_hidden_side(Some(Vector3::x())) };
        assert!(plan(screwdriver).is_err());
    }

    #[test]
    fn a_lying_pens_grasps_reaching_its_axis_come_before_those_stopping_short() {
        // Opened 3 cm wider than the pen, the pinches leaning most about its shaft lower a finger that the
        // table fit takes off their depth, and their tips stop above the axis.
        let pen = resting("pen", 0.0, Vector3::new(0.14, 0.013, 0.013));
        let mut config = GoalGraspConfig { max_grasps: None, ..GoalGraspConfig::default() };
        config.collision.opening_margin_m = 0.03;
        let context = context();
        let gravity = validate_gravity(&context.gravity).expect("valid");
        let (frame, _) = generate_candidates(&pen, &gravity, context.table.as_ref(), None, &config).expect("candidates");
        let shaft = TargetShape::for_frame(&frame);
        let found = object_grasps(std::slice::from_ref(&pen), 0, &context, &config, &AnyPoseReachable).expect("grasps");
        let short: Vec<bool> = found.grasps.iter().map(|g| stops_short_of_thin_shaft_axis(g, found.family, &shaft)).collect();
        let first_short = short.iter().position(|s| *s).expect("some grasps stop short of the axis");
        assert!(first_short > 0 && short[first_short..].iter().all(|s| *s), "{short:?}");
        // By score alone some of them would have come earlier.
        let best_short = found.grasps[first_short..].iter().map(|g| g.score).fold(f64::NEG_INFINITY, f64::max);
        assert!(found.grasps[..first_short].iter().any(|g| g.score < best_short));
    }

    #[test]
    fn a_downward_grasp_is_shortened_to_clear_the_table() {
        // Table at y = 0.5 (level camera), a grasp straight down entering at
        // y = 0.49 (1 cm above the table) with depth 9 mm: the fingertips would
        // end 1 mm above the table, under the 2 mm clearance.
        let table = TablePlane { point: Point3::new(0.0, TABLE_Y, 0.0), up: -Vector3::y_axis() };
        let collision = CollisionConfig::default();
        let down = Grasp::from_axes(&Vector3::y(), &Vector3::x(), Point3::new(0.0, 0.49, 0.8), 0.01, 0.009).expect("axes");
        let fitted = fit_depth_to_table(&down, &table, &collision);
        // The fingers' lowest corners are their tips: depth 10 mm - 2 mm = 8 mm.
        assert!((fitted.depth - 0.008).abs() < 1e-9, "{}", fitted.depth);
        // Tilted 60 degrees from vertical: every millimetre of depth descends
        // cos 60 = 0.5 mm, but the 2 cm wide finger's lower edge also hangs
        // 1 cm x sin 60 below its tip centre; the grasp stays as it is when the
        // fit would cost more than half its depth.
        let tilted = down.tilted_about_closing(std::f64::consts::FRAC_PI_3);
        assert_eq!(fit_depth_to_table(&tilted, &table, &collision), tilted);
        // A horizontal grasp or one already clear is unchanged.
        let high = Grasp { translation: Point3::new(0.0, 0.45, 0.8), ..down };
        assert_eq!(fit_depth_to_table(&high, &table, &collision), high);
        let side = Grasp::from_axes(&Vector3::z(), &Vector3::x(), Point3::new(0.0, 0.49, 0.8), 0.01, 0.009).expect("axes");
        assert_eq!(fit_depth_to_table(&side, &table, &collision), side);
    }

    #[test]
    fn scene_matching_needs_the_same_class_and_overlap() {
        let a = vec![resting("apple", 0.0, Vector3::repeat(0.07)), resting("lemon", 0.2, Vector3::repeat(0.06))];
        assert_eq!(match_scene(&a, &a, 0.75), Some(vec![0, 1]));
        let relabelled = vec![SceneObject { class: "lemon".into(), ..a[0].clone() }];
        assert_eq!(match_scene(&a, &relabelled, 0.75), None);
        assert_eq!(match_scene(&a, &a[1..], 0.75), Some(vec![1]));
        // A 6 cm lemon moved 1 cm: IoU 5/7 < 0.75.
        let mut moved = a.clone();
        moved[1].bbox.center.x += 0.01;
        assert!((iou_3d(&a[1].bbox, &moved[1].bbox) - 5.0 / 7.0).abs() < 1e-9);
        assert_eq!(match_scene(&a, &moved, 0.75), None);
    }
}

//! GoalGrasp: 6-DoF grasps for a requested object from its 3D box and a shape
//! prior, without any grasp training (thesis chapter 6, appendix A).
//!
//! # Pipeline (Alg. 4, thesis 6.4.6)
//!
//! For every detected object (class, confidence, oriented box, optional
//! segmented points, all in one *scene frame*, usually the camera's):
//!
//! 1. the class picks one of seven shape families (6.4, Table 6.1,
//!    [`crate::shape_family`]);
//! 2. the box frame is aligned per family (6.6.1, [`frame_alignment`]);
//! 3. the family's generator samples dense candidate grasps in that frame
//!    ([`family_box`] Alg. 1, [`family_sphere`] Alg. 2, [`family_cylinder`]
//!    Alg. 3, [`family_curved`] Alg. 6, [`family_container`] Alg. 7,
//!    [`family_tool`] Alg. 8, [`family_ring`] Alg. 9);
//! 4. the four filters of Eq. 6.1-6.4 ([`filters`]) and, beyond the thesis,
//!    a collision check of the real gripper geometry along its approach
//!    ([`gripper_collision`]) drop infeasible candidates;
//! 5. the survivors are scored by the stability metric of Eq. 6.5 times the
//!    detection confidence ([`stability_score`]), sorted best first, and kept
//!    where the arm can reach both the pre-grasp and the grasp pose
//!    ([`filters::Reachability`]).
//!
//! [`scene_grasps`](mod@scene_grasps) runs this for a scene in the two modes of 6.5.3 (mode 1:
//! precompute every object and answer from a cache until the scene changes;
//! mode 2: only the requested target). [`antipodal_baseline`] is the
//! point-level alternative that 6.6.4 argues against, behind the same filters.
//!
//! # Conventions
//!
//! A grasp ([`Grasp`]) is R = [X, Y, Z] and T in the scene frame: X is the
//! approach (depth) direction, Y the closing (width) direction, Z = X x Y; T
//! is where the grasp enters the object, the fingertips reach T + d X, and the
//! fingers open to (at least) w across Y. SI units throughout (metres,
//! radians). Gravity is an input (a unit "down" vector in the scene frame:
//! +y for a level camera), never assumed from the boxes' axis order.

pub mod antipodal_baseline;
pub mod box_completion;
pub mod box_refinement;
pub mod family_box;
pub mod family_container;
pub mod family_curved;
pub mod family_cylinder;
pub mod family_ring;
pub mod family_sphere;
pub mod family_tool;
pub mod filters;
pub mod footprint_rectangle;
pub mod frame_alignment;
pub mod grasp_pose;
pub mod gripper_collision;
pub mod hidden_faces;
pub mod scene_grasps;
pub mod stability_score;
pub mod unrefined_box;

use nalgebra::{Point3, Unit, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub use antipodal_baseline::{AntipodalConfig, antipodal_candidates, antipodal_object_grasps};
pub use filters::{AnyPoseReachable, FilterConfig, Reachability, Rejection};
pub use frame_alignment::{ObjectFrame, align_object_frame};
pub use grasp_pose::{Grasp, GraspRecord};
pub use gripper_collision::{
    Collision, CollisionConfig, CollisionWorld, GripperGeometry, GripperPart, Obstacle, TablePlane, TargetShape,
    XARM_GRIPPER,
};
pub use scene_grasps::{
    GoalGrasp, GoalGraspConfig, GraspAnswer, GraspMode, InfeasibleReason, NoFeasibleGrasp, ObjectGrasps,
    RejectionCounts, SceneContext, SceneObject, generate_candidates, match_scene, object_grasps, scene_grasps,
};
pub use stability_score::{DEFAULT_ALPHA, StabilityTerms, stability, stability_terms};
pub use unrefined_box::unrefined_object_box;

/// How densely the generators sample, as one budget per object.
///
/// The thesis tunes its sampling to 300-500 poses per object (6.5.1). Each
/// generator splits [`SamplingDensity::candidates_per_object`] over its
/// trajectories (documented in each `family_*` module), so every family
/// produces about that many candidates before filtering.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SamplingDensity {
    /// About how many candidates to generate per object (at least one per
    /// trajectory is always generated).
    pub candidates_per_object: usize,
    /// Seed of the random tilts (Alg. 1, 3, 8) and random cap closing
    /// directions (Alg. 3): the same seed and input give the same grasps.
    pub seed: u64,
}

impl Default for SamplingDensity {
    fn default() -> Self {
        SamplingDensity { candidates_per_object: 400, seed: 0 }
    }
}

/// What every generator receives: the aligned object frame and what is known
/// of the object in it.
#[derive(Debug, Clone, Copy)]
pub struct GeneratorInput<'a> {
    /// The aligned box (6.6.1); candidates are produced in this frame.
    pub frame: &'a ObjectFrame,
    /// The object's class: a generator may know more of a class's shape than
    /// its family says (a mug's handle).
    pub class: &'a str,
    /// The object's segmented points in the object frame (may be empty).
    pub points_in_object: &'a [Point3<f64>],
    /// Gravity ("down") in the object frame.
    pub gravity_in_object: Unit<Vector3<f64>>,
    /// The camera that saw the object, in the object frame, when known.
    pub viewpoint_in_object: Option<Point3<f64>>,
    /// The gripper's maximum grasp depth: no candidate's depth exceeds it, or
    /// the palm would run into the object.
    pub max_depth_m: f64,
    /// The gripper's widest opening (its stroke): a generator may leave out
    /// grasp kinds no object this wide could fit.
    pub stroke_m: f64,
    /// Sampling budget and seed.
    pub density: SamplingDensity,
}

impl GeneratorInput<'_> {
    /// A deterministic random source for this object's tilts.
    pub(crate) fn rng(&self) -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(self.density.seed)
    }
}

/// Least gap between the palm and the object's surface at the grasp, metres
/// **(decision, beyond the thesis)**: a depth of r (Alg. 2, 3, 8) leaves the
/// palm face only 40 mm - r behind the surface, which a box a few
/// millimetres off closes.
pub const PALM_CLEARANCE_M: f64 = 0.006;

/// How far past a round object's axis (or centre) side grasps reach, as a
/// fraction of the radius, and at least [`PAST_AXIS_MIN_M`].
pub const PAST_AXIS_FRACTION: f64 = 0.25;
/// The least reach past the axis, metres.
pub const PAST_AXIS_MIN_M: f64 = 0.004;

/// The depth of a side grasp on a round object of radius `r` **(decision,
/// beyond Alg. 2, 3 and 8's d = r)**: past the axis by
/// max([`PAST_AXIS_FRACTION`] r, [`PAST_AXIS_MIN_M`]), so the pads close on
/// the widest circle even when the box sits a few millimetres off (at d = r
/// the fingertips just reach it, and an error puts the contacts on the
/// curved flank, out of the friction cone), and never so deep that the palm
/// comes closer than [`PALM_CLEARANCE_M`] to the surface.
pub(crate) fn round_side_depth(r: f64, max_depth_m: f64) -> f64 {
    (r + (PAST_AXIS_FRACTION * r).max(PAST_AXIS_MIN_M)).min(max_depth_m - PALM_CLEARANCE_M).max(0.0)
}

/// `n` evenly spaced values in `[lo, hi]`, at the centres of `n` equal bins
/// (never on the ends, where a finger pad would hang over an edge).
///
/// The thesis samples points on a trajectory at random; stratified samples
/// cover the trajectory evenly with fewer points and are reproducible.
pub(crate) fn bin_centres(lo: f64, hi: f64, n: usize) -> impl Iterator<Item = f64> {
    let n = n.max(1);
    let step = (hi - lo) / n as f64;
    (0..n).map(move |i| lo + (i as f64 + 0.5) * step)
}

/// The longest stretch of `sorted` in which each item `continues` from the
/// one before it: the first of equal length, empty for no items.
pub(crate) fn longest_run<T>(sorted: &[T], continues: impl Fn(&T, &T) -> bool) -> &[T] {
    let mut best = &sorted[..0];
    let mut start = 0;
    for end in 1..=sorted.len() {
        if end == sorted.len() || !continues(&sorted[end - 1], &sorted[end]) {
            if end - start > best.len() {
                best = &sorted[start..end];
            }
            start = end;
        }
    }
    best
}

/// The least and the greatest of `values`; (+inf, -inf) for none.
pub(crate) fn value_range(values: impl IntoIterator<Item = f64>) -> (f64, f64) {
    values.into_iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)))
}

/// `n` angles evenly spread over a full turn.
pub(crate) fn turn_angles(n: usize) -> impl Iterator<Item = f64> {
    bin_centres(0.0, std::f64::consts::TAU, n)
}

/// A random tilt about the closing direction, uniform in [-pi/4, pi/4]
/// (the "rotated copy" of Alg. 1, 3 and 8).
pub(crate) fn random_tilt(rng: &mut impl Rng) -> f64 {
    rng.random_range(-std::f64::consts::FRAC_PI_4..=std::f64::consts::FRAC_PI_4)
}

/// Levels along an axis and samples per circle for about `n` side poses,
/// with about three times as many samples around as levels along.
pub(crate) fn circle_grid(n: usize) -> (usize, usize) {
    let n = n.max(1);
    let levels = ((n as f64 / 3.0).sqrt().round() as usize).max(1);
    let per_circle = n.div_ceil(levels).max(1);
    (levels, per_circle)
}

/// What the generators' tests share.
#[cfg(test)]
pub(crate) mod test_inputs {
    use super::{GeneratorInput, ObjectFrame, SamplingDensity};
    use crate::shape_family::ShapeFamily;
    use nalgebra::{Isometry3, Vector3};

    /// The aligned frame of a `family` object at the origin with these half extents.
    pub fn frame_at_origin(family: ShapeFamily, half_extents: Vector3<f64>) -> ObjectFrame {
        ObjectFrame { family, scene_from_object: Isometry3::identity(), half_extents }
    }

    /// A generator input for `frame`: no class, no points, gravity along +y,
    /// no camera, the xArm Gripper's 40 mm depth and 85 mm stroke, `candidates`
    /// per object.
    pub fn plain_input(frame: &ObjectFrame, candidates: usize) -> GeneratorInput<'_> {
        GeneratorInput {
            frame,
            class: "",
            points_in_object: &[],
            gravity_in_object: Vector3::y_axis(),
            viewpoint_in_object: None,
            max_depth_m: 0.04,
            stroke_m: 0.085,
            density: SamplingDensity { candidates_per_object: candidates, seed: 0 },
        }
    }
}

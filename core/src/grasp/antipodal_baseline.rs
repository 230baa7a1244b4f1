//! The point-level baseline (thesis 6.6.4): antipodal point pairs sampled
//! from the object's points and normals, behind the same filters, collision
//! check, score and reachability as GoalGrasp's object-level grasps.
//!
//! # Method
//!
//! Normals are the caller's, or estimated by k-nearest-neighbour PCA
//! ([`crate::rcv::normals`]) and turned outwards (away from the points'
//! centroid). From `seed_points` points p1 spread evenly over the cloud, every
//! other point p2 is a partner when the pair is antipodal within the friction
//! cone (Nguyen's two-finger condition, as the simulator's grasp rule and
//! GraspNet use it): the line p1 -> p2 makes at most atan(mu) with -n1 and
//! p2 -> p1 at most atan(mu) with -n2, and the pair fits the gripper. Each p1
//! keeps its best partner (the smallest of the two angles' maximum). A pair
//! gives the closing direction Y = (p2 - p1)/|p2 - p1|, the width |p2 - p1|
//! and `approach_samples` approach directions X evenly around Y; the TCP sits
//! at the pair's midpoint (between the pads' centres), so with depth d the
//! grasp's T is the midpoint moved back by d - tcp_to_tip along X.
//!
//! Unlike GoalGrasp it needs the points, sees only the visible surface (a
//! single view rarely shows two opposite faces) and does not know the
//! object's shape: the target is no obstacle of its own in the collision
//! check, and the class may be anything.

use nalgebra::{Point3, Rotation3, Unit, Vector3};

use crate::rcv::normals::estimate_normals;

use super::filters::Reachability;
use super::frame_alignment::validate_box;
use super::gripper_collision::TargetShape;
use super::scene_grasps::{
    GoalGraspConfig, InfeasibleReason, NoFeasibleGrasp, ObjectGrasps, PAD_FRICTION_COEFFICIENT, SceneContext, SceneObject,
    filter_and_score,
};
use super::{Grasp, turn_angles};

/// Fewest points the baseline works from.
pub const MIN_POINTS: usize = 10;

/// Settings of the antipodal sampler.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AntipodalConfig {
    /// Coulomb friction coefficient: the friction cone's half-angle is atan(mu).
    pub friction_coefficient: f64,
    /// First contacts tried, spread evenly over the cloud.
    pub seed_points: usize,
    /// Approach directions per antipodal pair, evenly around the closing line.
    pub approach_samples: usize,
    /// How far past T the fingertips go, metres.
    pub depth_m: f64,
    /// Pairs closer than this are one surface, not two, metres.
    pub min_width_m: f64,
    /// Neighbours for normal estimation when the caller gives no normals.
    pub normal_neighbours: usize,
}

impl Default for AntipodalConfig {
    /// mu = [`PAD_FRICTION_COEFFICIENT`] (0.5, the simulator's default, as
    /// GoalGrasp's planner assumes), 60 seeds x 8 approaches (at most 480
    /// candidates, like GoalGrasp's budget), 2 cm depth (half the fingers).
    fn default() -> Self {
        AntipodalConfig {
            friction_coefficient: PAD_FRICTION_COEFFICIENT,
            seed_points: 60,
            approach_samples: 8,
            depth_m: 0.02,
            min_width_m: 0.002,
            normal_neighbours: 12,
        }
    }
}

/// Antipodal candidate grasps (unscored, object 0) from points and outward
/// unit normals in one frame; widths at most `max_width_m`.
pub fn antipodal_candidates(
    points: &[Point3<f64>],
    normals: &[Vector3<f64>],
    max_width_m: f64,
    tcp_to_tip_m: f64,
    config: &AntipodalConfig,
) -> Vec<Grasp> {
    let n = points.len().min(normals.len());
    if n < 2 {
        return Vec::new();
    }
    let cos_cone = config.friction_coefficient.atan().cos();
    let seeds = config.seed_points.clamp(1, n);
    let mut grasps = Vec::with_capacity(seeds * config.approach_samples);
    for s in 0..seeds {
        let i = s * n / seeds;
        let (p1, n1) = (points[i], normals[i]);
        if n1.norm_squared() < 0.5 {
            continue;
        }
        let mut best: Option<(f64, usize)> = None;
        for j in 0..n {
            let n2 = normals[j];
            if j == i || n2.norm_squared() < 0.5 {
                continue;
            }
            let line = points[j] - p1;
            let width = line.norm();
            if width < config.min_width_m || width > max_width_m {
                continue;
            }
            let u = line / width;
            // cos of the angles between the line and each inward normal.
            let (c1, c2) = (-n1.dot(&u), n2.dot(&u));
            let worst = c1.min(c2);
            if worst >= cos_cone && best.is_none_or(|(b, _)| worst > b) {
                best = Some((worst, j));
            }
        }
        let Some((_, j)) = best else { continue };
        let line = points[j] - p1;
        let width = line.norm();
        let closing = Unit::new_normalize(line);
        let middle = p1 + line / 2.0;
        let across = any_perpendicular(&closing);
        for angle in turn_angles(config.approach_samples) {
            let approach = Rotation3::from_axis_angle(&closing, angle) * across;
            let t = middle - approach * (config.depth_m - tcp_to_tip_m);
            if let Some(g) = Grasp::from_axes(&approach, &closing, t, width, config.depth_m) {
                grasps.push(g);
            }
        }
    }
    grasps
}

/// The baseline for `objects[index]`, through GoalGrasp's filters, collision
/// check, score and reachability; `normals` (paired with the object's points)
/// are estimated when `None`.
///
/// # Errors
///
/// [`NoFeasibleGrasp`] for fewer than [`MIN_POINTS`] points, a degenerate
/// box, or no candidate surviving.
pub fn antipodal_object_grasps(
    objects: &[SceneObject],
    index: usize,
    normals: Option<&[Vector3<f64>]>,
    context: &SceneContext,
    config: &GoalGraspConfig,
    antipodal: &AntipodalConfig,
    reach: &dyn Reachability,
) -> Result<ObjectGrasps, NoFeasibleGrasp> {
    let object = super::scene_grasps::object_at(objects, index)?;
    let fail = |reason| NoFeasibleGrasp { object: Some(index), class: object.class.clone(), reason };
    validate_box(&object.bbox).map_err(fail)?;
    if object.points.len() < MIN_POINTS {
        return Err(fail(InfeasibleReason::NotEnoughPoints { given: object.points.len(), needed: MIN_POINTS }));
    }
    let normals = match normals {
        Some(given) => given.to_vec(),
        None => outward_normals(&object.points, antipodal.normal_neighbours),
    };
    let candidates = antipodal_candidates(
        &object.points,
        &normals,
        config.filters.max_width_m,
        config.collision.gripper.tcp_to_tip_m,
        antipodal,
    );
    filter_and_score(objects, index, candidates, None, TargetShape::None, context, config, reach)
}

/// Normals by k-nearest-neighbour PCA, each turned away from the centroid.
fn outward_normals(points: &[Point3<f64>], k: usize) -> Vec<Vector3<f64>> {
    let centroid = points.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / points.len() as f64;
    let mut normals = estimate_normals(points, k);
    for (n, p) in normals.iter_mut().zip(points) {
        if n.dot(&(p.coords - centroid)) < 0.0 {
            *n = -*n;
        }
    }
    normals
}

fn any_perpendicular(v: &Unit<Vector3<f64>>) -> Vector3<f64> {
    let helper = if v.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    v.cross(&helper).normalize()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grasp::AnyPoseReachable;
    use crate::oriented_box::OrientedBox3;
    use crate::grasp::scene_grasps::SCORE_RESOLUTION;
    use nalgebra::Rotation3;

    /// Points and exact outward normals on all six faces of a box.
    fn box_cloud(b: &OrientedBox3, per_edge: usize) -> (Vec<Point3<f64>>, Vec<Vector3<f64>>) {
        let h = b.size / 2.0;
        let (mut points, mut normals) = (Vec::new(), Vec::new());
        for axis in 0..3 {
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            for side in [-1.0, 1.0] {
                for i in 0..per_edge {
                    for j in 0..per_edge {
                        let mut p = Vector3::zeros();
                        p[axis] = side * h[axis];
                        p[u] = -h[u] + 2.0 * h[u] * (i as f64 + 0.5) / per_edge as f64;
                        p[v] = -h[v] + 2.0 * h[v] * (j as f64 + 0.5) / per_edge as f64;
                        let mut n = Vector3::zeros();
                        n[axis] = side;
                        points.push(b.center + b.rotation * p);
                        normals.push(b.rotation * n);
                    }
                }
            }
        }
        (points, normals)
    }

    fn medicine_box() -> OrientedBox3 {
        OrientedBox3 {
            center: Point3::new(0.0, 0.475, 0.8),
            size: Vector3::new(0.06, 0.05, 0.04),
            rotation: Rotation3::identity(),
        }
    }

    #[test]
    fn antipodal_pairs_close_across_opposite_faces() {
        let b = medicine_box();
        let (points, normals) = box_cloud(&b, 8);
        let grasps = antipodal_candidates(&points, &normals, 0.085, 0.01, &AntipodalConfig::default());
        assert!(!grasps.is_empty());
        for g in &grasps {
            let y = g.closing();
            let axis = y.iamax();
            // Exact normals and mu = 0.5: the closing line is within atan(0.5) of a face normal.
            assert!(y[axis].abs() >= 0.5f64.atan().cos() - 1e-9);
            assert!(g.width <= 0.085 && g.width > 0.03);
            let m = g.rotation.matrix();
            assert!((m.determinant() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn the_baseline_goes_through_the_same_filters() {
        let b = medicine_box();
        let (points, normals) = box_cloud(&b, 8);
        let objects = vec![SceneObject::new("anything", 0.9, b).with_points(points)];
        let context = SceneContext::level_camera();
        let config = GoalGraspConfig::default();
        let result = antipodal_object_grasps(
            &objects,
            0,
            Some(&normals),
            &context,
            &config,
            &AntipodalConfig::default(),
            &AnyPoseReachable,
        )
        .expect("a free box has antipodal grasps");
        assert!(result.family.is_none());
        for g in &result.grasps {
            assert!(g.approach().y > -0.05, "never from below");
            assert!(g.score <= 0.9 + 1e-12);
        }
        assert!(result.grasps.windows(2).all(|w| w[0].score >= w[1].score - SCORE_RESOLUTION));
        // Without points there is no baseline.
        let bare = vec![SceneObject::new("anything", 0.9, b)];
        let err =
            antipodal_object_grasps(&bare, 0, None, &context, &config, &AntipodalConfig::default(), &AnyPoseReachable)
                .expect_err("no points");
        assert!(matches!(err.reason, InfeasibleReason::NotEnoughPoints { given: 0, .. }));
    }
}

//! The gripper's real geometry against the scene, at the grasp and along the
//! approach (beyond the thesis: 6.5.4 names collisions during grasping as the
//! main cause of failed grasps, which the point test of Eq. 6.4 cannot see).
//!
//! # Model
//!
//! The gripper is [`GripperGeometry`] (by default [`XARM_GRIPPER`]) in the
//! tool (TCP) frame: z the approach, y the closing direction, x = y x z; the
//! same dimensions and frame as the simulator's xArm Gripper. Its three parts
//! are cuboids: two fingers (palm face to fingertip, at ±opening/2 along y)
//! and the palm behind them. The fingers open to the grasp's width plus
//! [`CollisionConfig::opening_margin_m`], at most the stroke.
//!
//! Each part is checked as the box it sweeps while the gripper comes straight
//! in along X from the pre-grasp pose ([`CollisionConfig::approach_distance_m`]
//! back) to the grasp: a cuboid translated along one of its own axes sweeps a
//! longer cuboid, so one exact test covers the whole path, the grasp pose
//! included. Parts are shrunk by [`CollisionConfig::tolerance_m`] on every
//! side, so touching is not a collision.
//!
//! Obstacles: the table (a half-space below its plane: exact, by the part's
//! lowest corner), every other object's box (parry's cuboid-cuboid test), and
//! the target itself where its family has a convex primitive that the
//! gripper must straddle ([`TargetShape`]: the box for boxes, the inscribed
//! ball for spheres, the inscribed cylinder for cylinders and tools).
//! Containers, rings and curved objects are not convex: their fingers go
//! inside the box by design, so the target is not an obstacle for them.
//!
//! Boxes stand in for what the detector found. The camera's own points stand
//! for everything it saw **(decision, beyond the thesis)**: a world built
//! [`CollisionWorld::with_seen_surface`] also rejects a part whose swept box
//! holds at least [`MIN_SEEN_POINTS_IN_PART`] of the points seen around the
//! target, less the target's own. Neighbour boxes come from one view and can
//! be narrower than the object (a bottle half hidden behind another), and an
//! object the detector missed has no box at all; on the simulated trials the
//! fingers hit a neighbour on the way down in 11 of 1,395 held-out grasps
//! that the boxes had cleared. The points sit in cubic cells
//! ([`SEEN_CELL_M`]) and a part reads only the cells its swept box's bounds
//! overlap; that is still dearer than the box tests, so
//! [`CollisionWorld::check_seen_surface`] is meant for the few grasps that
//! pass everything else.
//!
//! Queries run in single precision (parry3d's `f32` build), relative to the
//! scene frame; at tabletop distances that is well under a micrometre.
//! Bounding spheres skip obstacles far from a part before the exact test.

use std::collections::HashMap;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Isometry3, Point3, Unit, Vector3};
use parry3d::shape::{Ball, Cuboid, Cylinder, Shape};

use crate::oriented_box::OrientedBox3;
use crate::shape_family::ShapeFamily;

use super::{Grasp, ObjectFrame};

pub use crate::gripper_geometry::{GripperGeometry, XARM_GRIPPER};

/// The table's top plane: a point on it and its upward normal (against
/// gravity), in the scene frame. Everything below it is solid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TablePlane {
    /// A point of the table top.
    pub point: Point3<f64>,
    /// Unit normal pointing up, away from the table.
    pub up: Unit<Vector3<f64>>,
}

impl TablePlane {
    /// Signed height of `p` above the plane, metres.
    pub fn height(&self, p: &Point3<f64>) -> f64 {
        (p - self.point).dot(&self.up)
    }

    /// Height above the plane of the lowest point of the box with half extents
    /// `half` at `pose` (negative when the box reaches below the plane).
    pub fn lowest_height_of_box(&self, pose: &Isometry3<f64>, half: &Vector3<f64>) -> f64 {
        let reach: f64 = (0..3).map(|i| half[i] * (pose.rotation * Vector3::ith(i, 1.0)).dot(&self.up).abs()).sum();
        self.height(&Point3::from(pose.translation.vector)) - reach
    }

    /// The plane perpendicular to gravity under the lowest corner of `boxes`
    /// (all objects resting on one table), or `None` without boxes.
    pub fn under_boxes<'a>(
        boxes: impl IntoIterator<Item = &'a OrientedBox3>,
        gravity: &Unit<Vector3<f64>>,
    ) -> Option<TablePlane> {
        let lowest = boxes
            .into_iter()
            .flat_map(|b| b.corners())
            .max_by(|a, b| a.coords.dot(gravity).total_cmp(&b.coords.dot(gravity)))?;
        Some(TablePlane { point: lowest, up: -*gravity })
    }
}

/// Gripper collision settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CollisionConfig {
    /// The gripper.
    pub gripper: GripperGeometry,
    /// The fingers open this much wider than the grasp's width (at most the
    /// stroke), metres.
    pub opening_margin_m: f64,
    /// How far back along -X the pre-grasp pose is, metres (0: no sweep).
    pub approach_distance_m: f64,
    /// Parts may touch obstacles by this much, metres.
    pub tolerance_m: f64,
    /// The palm keeps this far from the target's primitive, metres
    /// **(decision)**: the palm never has to touch the target, and a box a few
    /// millimetres off (or a grasp tilted about its closing axis, which turns
    /// the 4 cm wide palm's edge towards the surface) would otherwise put the
    /// palm into it. The fingers get no such margin: they must straddle
    /// objects nearly as wide as the stroke.
    pub palm_target_margin_m: f64,
}

impl Default for CollisionConfig {
    /// The xArm Gripper, 1 cm opening margin, 10 cm approach (as the
    /// simulator's grasp rule), 0.5 mm tolerance, 5 mm palm margin to the target.
    fn default() -> Self {
        CollisionConfig {
            gripper: XARM_GRIPPER,
            opening_margin_m: 0.01,
            approach_distance_m: 0.10,
            tolerance_m: 0.0005,
            palm_target_margin_m: 0.005,
        }
    }
}

impl CollisionConfig {
    /// The opening the fingers take for `grasp`: its width plus its own
    /// opening margin where it has one ([`Grasp::opening_margin_m`]), else
    /// plus [`Self::opening_margin_m`], at most the stroke.
    pub fn opening_of(&self, grasp: &Grasp) -> f64 {
        (grasp.width + grasp.opening_margin_m.unwrap_or(self.opening_margin_m)).min(self.gripper.stroke_m)
    }
}

/// A part of the gripper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum GripperPart {
    /// The finger on the tool's -y side.
    NegativeFinger,
    /// The finger on the tool's +y side.
    PositiveFinger,
    /// The palm.
    Palm,
}

/// What a gripper part ran into.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Obstacle {
    /// The table.
    Table,
    /// Another object, by its index among the detections.
    Object(usize),
    /// The object being grasped (its family's primitive).
    Target,
    /// Points the camera saw that are not the target's
    /// ([`CollisionWorld::with_seen_surface`]): a neighbour's surface outside
    /// its box, or one no detection found.
    SeenSurface,
}

/// A collision found by [`CollisionWorld::check`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Collision {
    /// The part.
    pub part: GripperPart,
    /// What it hits.
    pub obstacle: Obstacle,
}

/// The target's own convex shape, where its family has one the gripper must
/// not enter (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TargetShape {
    /// The target is not an obstacle.
    None,
    /// A cuboid with these half extents at this pose (scene frame).
    Cuboid {
        /// Scene from the cuboid's frame.
        pose: Isometry3<f64>,
        /// Half extents, metres.
        half_extents: Vector3<f64>,
    },
    /// A ball.
    Ball {
        /// Centre.
        center: Point3<f64>,
        /// Radius, metres.
        radius: f64,
    },
    /// A cylinder along its frame's y axis.
    Cylinder {
        /// Scene from the cylinder's frame (y the axis).
        pose: Isometry3<f64>,
        /// Half the height, metres.
        half_height: f64,
        /// Radius, metres.
        radius: f64,
    },
}

impl TargetShape {
    /// The primitive of an aligned object (the box for boxes, the inscribed
    /// ball for spheres, the inscribed cylinder along y for cylinders and
    /// tools, none otherwise).
    pub fn for_frame(frame: &ObjectFrame) -> TargetShape {
        let h = frame.half_extents;
        match frame.family {
            ShapeFamily::Box => TargetShape::Cuboid { pose: frame.scene_from_object, half_extents: h },
            ShapeFamily::Sphere => {
                TargetShape::Ball { center: Point3::from(frame.scene_from_object.translation.vector), radius: h.min() }
            }
            ShapeFamily::Cylinder | ShapeFamily::Tool => {
                TargetShape::Cylinder { pose: frame.scene_from_object, half_height: h.y, radius: h.x.min(h.z) }
            }
            ShapeFamily::Curved | ShapeFamily::Container | ShapeFamily::Ring => TargetShape::None,
        }
    }

    /// How deep past its grasp point T `grasp`'s fingertips must go for flat
    /// pads closing along its closing direction to meet this round shape
    /// within `max_contact_angle` (radians) of that direction, metres
    /// **(decision, beyond the thesis)**. Pads whose tips stop short of a
    /// ball's centre, or of a cylinder's axis across it, first touch it at
    /// their tips, where its surface faces them at asin(offset / r) for tips
    /// `offset` short: the tips must come within r sin(angle) of it. `None`
    /// for a cuboid or no shape (flat faces meet the pads flush at any
    /// depth), and for a cylinder approached more along its axis than across
    /// it (the pads close on its straight side).
    pub fn least_depth_within_contact_angle(&self, grasp: &Grasp, max_contact_angle: f64) -> Option<f64> {
        let approach = grasp.approach();
        let allowed = max_contact_angle.sin();
        match *self {
            TargetShape::Ball { center, radius } => Some((center - grasp.translation).dot(&approach) - radius * allowed),
            TargetShape::Cylinder { pose, radius, .. } => {
                let axis = pose.rotation * Vector3::y();
                let across = approach - axis * approach.dot(&axis);
                let n = across.norm();
                if n < MIN_ACROSS_AXIS_FOR_CONTACT_DEPTH {
                    return None;
                }
                // Depth along the approach at which its line comes nearest the axis, and the tips' allowance there.
                let to_axis = (Point3::from(pose.translation.vector) - grasp.translation).dot(&across) / (n * n);
                Some(to_axis - radius * allowed / n)
            }
            TargetShape::Cuboid { .. } | TargetShape::None => None,
        }
    }
}

/// A cylinder's grasp whose approach has less than this share across the
/// axis (more than 60 degrees from square to it) closes on the straight side
/// ([`TargetShape::least_depth_within_contact_angle`]).
pub const MIN_ACROSS_AXIS_FOR_CONTACT_DEPTH: f64 = 0.5;

#[derive(Debug, Clone)]
enum Primitive {
    Cuboid(Cuboid),
    Ball(Ball),
    Cylinder(Cylinder),
}

impl Primitive {
    fn shape(&self) -> &dyn Shape {
        match self {
            Primitive::Cuboid(s) => s,
            Primitive::Ball(s) => s,
            Primitive::Cylinder(s) => s,
        }
    }
}

#[derive(Debug, Clone)]
struct ObstacleShape {
    obstacle: Obstacle,
    scene_from_shape: Isometry3<f32>,
    primitive: Primitive,
    center: Point3<f64>,
    radius: f64,
    /// Only the palm is checked against it (the target grown by the palm margin).
    palm_only: bool,
}

/// The obstacles around one target, ready for many grasp checks.
#[derive(Debug, Clone)]
pub struct CollisionWorld {
    config: CollisionConfig,
    table: Option<TablePlane>,
    obstacles: Vec<ObstacleShape>,
    /// Seen points that are not the target's, scene frame, in cells of [`SEEN_CELL_M`].
    seen_surface: PointCells,
}

/// A gripper part whose swept box holds at least this many seen points hits
/// the seen surface **(decision)**: one stray reading is not an obstacle.
pub const MIN_SEEN_POINTS_IN_PART: usize = 3;
/// Seen points within this much of the target's box (grown on every side)
/// are taken as the target's own, metres **(decision)**: the segmentation's
/// mask stops short of the object's outline, and the fingers, opened
/// [`CollisionConfig::opening_margin_m`] wider than the grasp, stay further out.
pub const SEEN_TARGET_MARGIN_M: f64 = 0.01;
/// Seen points within this distance of one of the target's own segmented
/// points are the target's too, metres: the target's parts outside its box
/// (a pen's tip past a box cut short) are not obstacles to its own grasps.
pub const SEEN_TARGET_POINT_RADIUS_M: f64 = 0.004;
/// The gripper never reaches further than this from the target's box centre
/// (its half diagonal added), metres: the approach distance plus the
/// gripper's length from fingertip to flange and some. Seen points further
/// away are not kept.
pub const SEEN_SURFACE_REACH_M: f64 = 0.35;
/// The seen points are kept in cubic cells this wide, metres: a part's test
/// reads only the cells its swept box's bounds overlap.
pub const SEEN_CELL_M: f64 = 0.02;

impl CollisionWorld {
    /// The world for grasping one object: the table (if known), the other
    /// objects' boxes with their indices, and the target's own shape.
    pub fn new<'a>(
        config: CollisionConfig,
        table: Option<TablePlane>,
        others: impl IntoIterator<Item = (usize, &'a OrientedBox3)>,
        target: TargetShape,
    ) -> CollisionWorld {
        let mut obstacles = Vec::new();
        let m = config.palm_target_margin_m.max(0.0);
        for (grow, palm_only) in [(0.0, false), (m, true)] {
            if palm_only && grow <= 0.0 {
                continue;
            }
            let shape = match target {
                TargetShape::None => None,
                TargetShape::Cuboid { pose, half_extents } => {
                    Some(cuboid_obstacle(Obstacle::Target, &pose, &half_extents.add_scalar(grow)))
                }
                TargetShape::Ball { center, radius } => Some(ObstacleShape {
                    obstacle: Obstacle::Target,
                    scene_from_shape: Isometry3::translation(center.x, center.y, center.z).cast::<f32>(),
                    primitive: Primitive::Ball(Ball::new((radius + grow) as f32)),
                    center,
                    radius: radius + grow,
                    palm_only: false,
                }),
                TargetShape::Cylinder { pose, half_height, radius } => Some(ObstacleShape {
                    obstacle: Obstacle::Target,
                    scene_from_shape: pose.cast::<f32>(),
                    primitive: Primitive::Cylinder(Cylinder::new((half_height + grow) as f32, (radius + grow) as f32)),
                    center: Point3::from(pose.translation.vector),
                    radius: (half_height + grow).hypot(radius + grow),
                    palm_only: false,
                }),
            };
            obstacles.extend(shape.map(|o| ObstacleShape { palm_only, ..o }));
        }
        for (index, other) in others {
            obstacles.push(cuboid_obstacle(Obstacle::Object(index), &other.pose(), &(other.size / 2.0)));
        }
        CollisionWorld { config, table, obstacles, seen_surface: PointCells::new(&[], SEEN_CELL_M) }
    }

    /// The same world with the points the camera saw (scene frame) as
    /// obstacles too, but for the target's own: those within
    /// [`SEEN_TARGET_MARGIN_M`] of the target's box `target_box` or within
    /// [`SEEN_TARGET_POINT_RADIUS_M`] of one of its segmented `target_points`.
    /// Points beyond the gripper's reach from the target
    /// ([`SEEN_SURFACE_REACH_M`]) are dropped. Checked by
    /// [`CollisionWorld::check_seen_surface`].
    pub fn with_seen_surface(
        mut self,
        seen: &[Point3<f64>],
        target_box: &OrientedBox3,
        target_points: &[Point3<f64>],
    ) -> CollisionWorld {
        let grown = target_box.grown(SEEN_TARGET_MARGIN_M);
        let reach = target_box.size.norm() / 2.0 + SEEN_SURFACE_REACH_M;
        let coordinates: Vec<[f64; 3]> = target_points.iter().map(|p| [p.x, p.y, p.z]).collect();
        let own: Option<ImmutableKdTree<f64, 3>> = (!coordinates.is_empty()).then(|| ImmutableKdTree::new_from_slice(&coordinates));
        let radius_squared = SEEN_TARGET_POINT_RADIUS_M * SEEN_TARGET_POINT_RADIUS_M;
        let near_own = |p: &Point3<f64>| own.as_ref().is_some_and(|tree| tree.nearest_one::<SquaredEuclidean>(&[p.x, p.y, p.z]).distance <= radius_squared);
        let kept: Vec<Point3<f64>> =
            seen.iter().filter(|p| (*p - target_box.center).norm() <= reach && !grown.contains(p) && !near_own(p)).copied().collect();
        self.seen_surface = PointCells::new(&kept, SEEN_CELL_M);
        self
    }

    /// How many seen points the world holds (after the target's own and the
    /// far ones were left out).
    pub fn seen_surface_len(&self) -> usize {
        self.seen_surface.len()
    }

    /// Checks a grasp against the seen surface: each part's swept box from
    /// the pre-grasp to the grasp pose (as [`CollisionWorld::check`]) must
    /// hold fewer than [`MIN_SEEN_POINTS_IN_PART`] of the seen points.
    pub fn check_seen_surface(&self, grasp: &Grasp) -> Result<(), Collision> {
        if self.seen_surface.is_empty() {
            return Ok(());
        }
        for (part, scene_from_part, half) in self.swept_parts(grasp) {
            if self.meets_seen_surface(&scene_from_part, &half) {
                return Err(Collision { part, obstacle: Obstacle::SeenSurface });
            }
        }
        Ok(())
    }

    /// Whether the box `half` at `scene_from_part` holds at least [`MIN_SEEN_POINTS_IN_PART`] seen points.
    fn meets_seen_surface(&self, scene_from_part: &Isometry3<f64>, half: &Vector3<f64>) -> bool {
        self.seen_surface.count_in_box(scene_from_part, half, MIN_SEEN_POINTS_IN_PART) >= MIN_SEEN_POINTS_IN_PART
    }

    /// Whether every part of `grasp`, grown by `margin_m` on every side over
    /// its whole sweep, stays clear of the other objects' boxes and of the
    /// seen surface (fewer than [`MIN_SEEN_POINTS_IN_PART`] of its points).
    /// The table and the target are not asked: a grasp that passes
    /// [`CollisionWorld::check`] already clears them, and its fingers must
    /// come close to the target.
    pub fn clears_neighbours_by(&self, grasp: &Grasp, margin_m: f64) -> bool {
        self.swept_parts(grasp).iter().all(|(_, scene_from_part, half)| {
            let half = half.add_scalar(margin_m.max(0.0));
            let part = PartBox::new(scene_from_part, &half);
            let hits_a_box = self.obstacles.iter().filter(|o| matches!(o.obstacle, Obstacle::Object(_))).any(|o| part.meets(o));
            !hits_a_box && !self.meets_seen_surface(scene_from_part, &half)
        })
    }

    /// The settings the world checks with.
    pub fn config(&self) -> &CollisionConfig {
        &self.config
    }

    /// Checks a grasp (scene frame): each part's swept box from the pre-grasp
    /// to the grasp pose against the table, the target and the other objects,
    /// in that order; the first collision found is returned.
    pub fn check(&self, grasp: &Grasp) -> Result<(), Collision> {
        for (part, scene_from_part, half) in self.swept_parts(grasp) {
            if let Some(obstacle) = self.first_hit(&scene_from_part, &half, part == GripperPart::Palm) {
                return Err(Collision { part, obstacle });
            }
        }
        Ok(())
    }

    /// Each part with the box it sweeps for `grasp` (scene frame, half extents).
    fn swept_parts(&self, grasp: &Grasp) -> [(GripperPart, Isometry3<f64>, Vector3<f64>); 3] {
        let gripper = &self.config.gripper;
        let scene_from_tool = grasp.tool_pose(gripper);
        let [neg, pos] = gripper.finger_boxes_in_tool(self.config.opening_of(grasp));
        [
            (GripperPart::NegativeFinger, neg),
            (GripperPart::PositiveFinger, pos),
            (GripperPart::Palm, gripper.palm_box_in_tool()),
        ]
        .map(|(part, (tool_from_part, half))| {
            let (scene_from_part, half) = self.swept(&scene_from_tool, &tool_from_part, &half);
            (part, scene_from_part, half)
        })
    }

    /// The box a part sweeps along tool z over the approach, shrunk by the tolerance.
    fn swept(
        &self,
        scene_from_tool: &Isometry3<f64>,
        tool_from_part: &Isometry3<f64>,
        half: &Vector3<f64>,
    ) -> (Isometry3<f64>, Vector3<f64>) {
        let back = self.config.approach_distance_m.max(0.0);
        let mut half = *half;
        half.z += back / 2.0;
        let half = half.map(|h| (h - self.config.tolerance_m).max(1e-6));
        let shift = Isometry3::translation(0.0, 0.0, -back / 2.0);
        (scene_from_tool * shift * tool_from_part, half)
    }

    fn first_hit(&self, scene_from_part: &Isometry3<f64>, half: &Vector3<f64>, palm: bool) -> Option<Obstacle> {
        if self.table.as_ref().is_some_and(|table| table.lowest_height_of_box(scene_from_part, half) < 0.0) {
            return Some(Obstacle::Table);
        }
        let part = PartBox::new(scene_from_part, half);
        self.obstacles.iter().filter(|o| palm || !o.palm_only).find(|o| part.meets(o)).map(|o| o.obstacle)
    }
}

/// A gripper part's (swept) box, ready for the obstacle tests.
struct PartBox {
    center: Point3<f64>,
    radius: f64,
    shape: Cuboid,
    pose: Isometry3<f32>,
}

impl PartBox {
    fn new(scene_from_part: &Isometry3<f64>, half: &Vector3<f64>) -> PartBox {
        PartBox {
            center: Point3::from(scene_from_part.translation.vector),
            radius: half.norm(),
            shape: Cuboid::new(half.cast::<f32>()),
            pose: scene_from_part.cast::<f32>(),
        }
    }

    /// Whether the box meets `obstacle`: their bounding spheres first, then parry's exact test.
    fn meets(&self, obstacle: &ObstacleShape) -> bool {
        (obstacle.center - self.center).norm() <= obstacle.radius + self.radius
            && parry3d::query::intersection_test(&self.pose, &self.shape, &obstacle.scene_from_shape, obstacle.primitive.shape())
                .unwrap_or(true)
    }
}

/// Points hashed into cubic cells `cell` wide, for "how many lie in this
/// oriented box" (a range query `kiddo`'s trees do not offer).
#[derive(Debug, Clone)]
struct PointCells {
    cell: f64,
    cells: HashMap<(i64, i64, i64), Vec<Point3<f64>>>,
    len: usize,
    /// The points' bounding box grown by a cell: a box outside it holds none.
    lower: Point3<f64>,
    upper: Point3<f64>,
}

impl PointCells {
    fn new(points: &[Point3<f64>], cell: f64) -> PointCells {
        let start = (Point3::from(Vector3::repeat(f64::INFINITY)), Point3::from(Vector3::repeat(f64::NEG_INFINITY)));
        let (lower, upper) = points.iter().fold(start, |(lo, hi), p| (lo.inf(p), hi.sup(p)));
        let grow = Vector3::repeat(cell);
        let mut cells = PointCells { cell, cells: HashMap::new(), len: points.len(), lower: lower - grow, upper: upper + grow };
        for p in points {
            let key = cells.key(p);
            cells.cells.entry(key).or_default().push(*p);
        }
        cells
    }

    fn len(&self) -> usize {
        self.len
    }

    fn is_empty(&self) -> bool {
        self.len == 0
    }

    fn key(&self, p: &Point3<f64>) -> (i64, i64, i64) {
        let k = |v: f64| (v / self.cell).floor() as i64;
        (k(p.x), k(p.y), k(p.z))
    }

    /// How many points lie inside the box with half extents `half` at
    /// `pose`, counting up to `limit`.
    fn count_in_box(&self, pose: &Isometry3<f64>, half: &Vector3<f64>, limit: usize) -> usize {
        let m = pose.rotation.to_rotation_matrix();
        let reach = Vector3::from_fn(|i, _| (0..3).map(|j| m[(i, j)].abs() * half[j]).sum::<f64>());
        let center = Point3::from(pose.translation.vector);
        let (lo, hi) = ((center - reach).sup(&self.lower), (center + reach).inf(&self.upper));
        if (0..3).any(|i| lo[i] > hi[i]) {
            return 0;
        }
        let inverse = pose.inverse();
        let (a, b) = (self.key(&lo), self.key(&hi));
        let mut count = 0;
        for x in a.0..=b.0 {
            for y in a.1..=b.1 {
                for z in a.2..=b.2 {
                    for p in self.cells.get(&(x, y, z)).map_or(&[][..], Vec::as_slice) {
                        let q = inverse * p;
                        if q.x.abs() < half.x && q.y.abs() < half.y && q.z.abs() < half.z {
                            count += 1;
                            if count >= limit {
                                return count;
                            }
                        }
                    }
                }
            }
        }
        count
    }
}

fn cuboid_obstacle(obstacle: Obstacle, pose: &Isometry3<f64>, half: &Vector3<f64>) -> ObstacleShape {
    ObstacleShape {
        obstacle,
        scene_from_shape: pose.cast::<f32>(),
        primitive: Primitive::Cuboid(Cuboid::new(half.cast::<f32>())),
        center: Point3::from(pose.translation.vector),
        radius: half.norm(),
        palm_only: false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, UnitQuaternion};
    use std::f64::consts::FRAC_PI_2;

    /// The atan(0.5) friction cone of rubber pads.
    fn cone() -> f64 {
        0.5f64.atan()
    }

    #[test]
    fn pads_must_reach_within_r_sin_of_the_cone_of_a_balls_centre() {
        // A 3 cm ball at the origin, grasped from straight above (y down) at its top, closing along x.
        let ball = TargetShape::Ball { center: Point3::origin(), radius: 0.03 };
        let g = Grasp::from_axes(&Vector3::y(), &Vector3::x(), Point3::new(0.0, -0.03, 0.0), 0.06, 0.034).expect("valid");
        let least = ball.least_depth_within_contact_angle(&g, cone()).expect("a ball has one");
        // sin(atan 0.5) = 1 / sqrt(5): 30 mm - 13.42 mm.
        assert!((least - (0.03 - 0.03 / 5f64.sqrt())).abs() < 1e-12, "{least}");
        // Second method: tips at that depth are h above the centre; a pad stopping there first touches
        // the ball at its tips, where the outward normal's share along the closing is sqrt(r^2 - h^2) / r.
        let h = 0.03 - least;
        let facing = ((0.03f64 * 0.03 - h * h).sqrt() / 0.03).acos();
        assert!((facing - cone()).abs() < 1e-9, "{}", facing.to_degrees());
        // A grasp point 5 mm nearer the centre needs 5 mm less.
        let nearer = Grasp { translation: Point3::new(0.0, -0.025, 0.0), ..g };
        assert!((ball.least_depth_within_contact_angle(&nearer, cone()).expect("some") - (least - 0.005)).abs() < 1e-12);
    }

    #[test]
    fn pads_must_reach_across_a_cylinders_axis_only_where_they_come_in_across_it() {
        // A bottle lying along x (its frame's y turned onto x), 33 mm in radius, its axis through the origin.
        let lying = Isometry3::from_parts(Vector3::zeros().into(), UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -FRAC_PI_2));
        assert!((lying.rotation * Vector3::y() - Vector3::x()).norm() < 1e-12);
        let bottle = TargetShape::Cylinder { pose: lying, half_height: 0.11, radius: 0.033 };
        let allowance = 0.033 / 5f64.sqrt();
        // From straight above its flank, anywhere along it: as for a ball.
        let above = Grasp::from_axes(&Vector3::y(), &Vector3::z(), Point3::new(0.04, -0.033, 0.0), 0.066, 0.034).expect("valid");
        let least = bottle.least_depth_within_contact_angle(&above, cone()).expect("across the axis");
        assert!((least - (0.033 - allowance)).abs() < 1e-12, "{least}");
        // Leaning 30 degrees along the axis, aimed at it: the approach meets the axis 33 / cos 30 mm in,
        // and the tips' allowance grows by the same factor.
        let lean = 30f64.to_radians();
        let approach = Vector3::new(lean.sin(), lean.cos(), 0.0);
        let to_axis = 0.033 / lean.cos();
        let leaning = Grasp::from_axes(&approach, &Vector3::z(), Point3::from(-approach * to_axis), 0.066, 0.034).expect("valid");
        let least = bottle.least_depth_within_contact_angle(&leaning, cone()).expect("across the axis");
        assert!((least - (to_axis - allowance / lean.cos())).abs() < 1e-12, "{least}");
        // Second method: the tips at that depth are r sin(cone) from the axis, measured across it.
        let tips = leaning.translation + approach * least;
        assert!(((tips.y * tips.y + tips.z * tips.z).sqrt() - allowance).abs() < 1e-12);
        // Along the axis (more than 60 degrees from square to it) the pads close on the straight side; a cuboid's faces meet them flush.
        let steep = Vector3::new(70f64.to_radians().sin(), 70f64.to_radians().cos(), 0.0);
        let along = Grasp::from_axes(&steep, &Vector3::z(), Point3::new(-0.11, -0.01, 0.0), 0.066, 0.034).expect("valid");
        assert_eq!(bottle.least_depth_within_contact_angle(&along, cone()), None);
        let cuboid = TargetShape::Cuboid { pose: Isometry3::identity(), half_extents: Vector3::repeat(0.03) };
        assert_eq!(cuboid.least_depth_within_contact_angle(&above, cone()), None);
        assert_eq!(TargetShape::None.least_depth_within_contact_angle(&above, cone()), None);
    }

    fn down() -> Unit<Vector3<f64>> {
        Vector3::y_axis()
    }

    /// A 6 cm cube on a table at y = 0.5 (camera frame, y down).
    fn cube(x: f64) -> OrientedBox3 {
        OrientedBox3 {
            center: Point3::new(x, 0.47, 0.8),
            size: Vector3::new(0.06, 0.06, 0.06),
            rotation: Rotation3::identity(),
        }
    }

    fn table() -> TablePlane {
        TablePlane { point: Point3::new(0.0, 0.5, 0.0), up: -down() }
    }

    fn target_shape() -> TargetShape {
        TargetShape::Cuboid { pose: Isometry3::translation(0.0, 0.47, 0.8), half_extents: Vector3::repeat(0.03) }
    }

    /// From the -x side, horizontal, closing along z, through the cube's middle.
    fn side_grasp(height_y: f64) -> Grasp {
        Grasp::from_axes(&Vector3::x(), &Vector3::z(), Point3::new(-0.03, height_y, 0.8), 0.06, 0.03).expect("valid")
    }

    #[test]
    fn a_clear_side_grasp_passes() {
        let world = CollisionWorld::new(CollisionConfig::default(), Some(table()), [], target_shape());
        assert_eq!(world.check(&side_grasp(0.47)), Ok(()));
        // From above, closing along x: also free.
        let top =
            Grasp::from_axes(&Vector3::y(), &Vector3::x(), Point3::new(0.0, 0.44, 0.8), 0.06, 0.03).expect("valid");
        assert_eq!(world.check(&top), Ok(()));
    }

    #[test]
    fn fingers_low_on_the_table_collide() {
        let world = CollisionWorld::new(CollisionConfig::default(), Some(table()), [], target_shape());
        // Closing vertically, so one finger sits under the cube's bottom.
        let g =
            Grasp::from_axes(&Vector3::x(), &Vector3::y(), Point3::new(-0.03, 0.47, 0.8), 0.06, 0.03).expect("valid");
        let hit = world.check(&g).expect_err("finger below the table top");
        assert_eq!(hit.obstacle, Obstacle::Table);
        assert_eq!(hit.part, GripperPart::PositiveFinger);
    }

    #[test]
    fn a_neighbour_on_the_approach_path_collides_even_if_clear_at_the_grasp() {
        // A box 7-11 cm behind T, beyond the palm at the grasp pose, blocks only the approach.
        let behind = OrientedBox3 { center: Point3::new(-0.12, 0.47, 0.8), size: Vector3::repeat(0.04), ..cube(0.0) };
        let with_sweep = CollisionWorld::new(CollisionConfig::default(), Some(table()), [(2, &behind)], target_shape());
        let hit = with_sweep.check(&side_grasp(0.47)).expect_err("approach blocked");
        assert_eq!(hit.obstacle, Obstacle::Object(2));
        let no_sweep = CollisionConfig { approach_distance_m: 0.0, ..CollisionConfig::default() };
        let at_grasp_only = CollisionWorld::new(no_sweep, Some(table()), [(2, &behind)], target_shape());
        assert_eq!(at_grasp_only.check(&side_grasp(0.47)), Ok(()));
    }

    #[test]
    fn the_palm_keeps_its_margin_from_the_target() {
        // A 3 cm ball at the origin, approached along +x at its surface with
        // depth 3.7 cm: the palm face (4 cm behind the tips) stops 3 mm short of
        // the surface, inside the 5 mm margin; the fingers straddle the ball.
        let ball = TargetShape::Ball { center: Point3::origin(), radius: 0.03 };
        let g = Grasp::from_axes(&Vector3::x(), &Vector3::y(), Point3::new(-0.03, 0.0, 0.0), 0.06, 0.037).expect("valid");
        let no_sweep = CollisionConfig { approach_distance_m: 0.0, ..CollisionConfig::default() };
        let hit = CollisionWorld::new(no_sweep, None, [], ball).check(&g).expect_err("palm within the margin");
        assert_eq!((hit.part, hit.obstacle), (GripperPart::Palm, Obstacle::Target));
        let no_margin = CollisionConfig { palm_target_margin_m: 0.0, ..no_sweep };
        assert_eq!(CollisionWorld::new(no_margin, None, [], ball).check(&g), Ok(()));
        // 1 cm short of the surface clears the margin.
        let shallow = Grasp { depth: 0.03, ..g };
        assert_eq!(CollisionWorld::new(no_sweep, None, [], ball).check(&shallow), Ok(()));
    }

    #[test]
    fn a_finger_inside_the_target_collides() {
        let world = CollisionWorld::new(CollisionConfig::default(), Some(table()), [], target_shape());
        // Claiming 2 cm width across a 6 cm cube puts both fingers into it.
        let mut g = side_grasp(0.47);
        g.width = 0.02;
        let hit = world.check(&g).expect_err("fingers inside");
        assert_eq!(hit.obstacle, Obstacle::Target);
    }

    /// From above (camera +y), closing along x, over the cube's middle: the
    /// fingers, opened to 7 cm, come down at x in [0.035, 0.045] and z in [0.79, 0.81].
    fn top_grasp() -> Grasp {
        Grasp::from_axes(&Vector3::y(), &Vector3::x(), Point3::new(0.0, 0.44, 0.8), 0.06, 0.03).expect("valid")
    }

    /// Points of a 4 cm tall neighbour's top (y = 0.46, over the fingertips at 0.47) from x = 0.041 on, every 4 mm, no box given.
    fn neighbour_top() -> Vec<Point3<f64>> {
        (0..10).flat_map(|i| (0..10).map(move |j| Point3::new(0.041 + 0.004 * f64::from(i), 0.46, 0.78 + 0.004 * f64::from(j)))).collect()
    }

    #[test]
    fn seen_points_no_box_holds_block_the_fingers() {
        let boxes_only = CollisionWorld::new(CollisionConfig::default(), Some(table()), [], target_shape());
        assert_eq!(boxes_only.check(&top_grasp()), Ok(()));
        assert_eq!(boxes_only.check_seen_surface(&top_grasp()), Ok(()), "no points: nothing to hit");
        let seeing = boxes_only.clone().with_seen_surface(&neighbour_top(), &cube(0.0), &[]);
        assert_eq!(seeing.seen_surface_len(), 100);
        assert_eq!(seeing.check(&top_grasp()), Ok(()), "the boxes alone do not see it");
        let hit = seeing.check_seen_surface(&top_grasp()).expect_err("the +x finger comes down through the neighbour");
        assert_eq!(hit.obstacle, Obstacle::SeenSurface);
        // Closing along z instead, the fingers come down in front of and behind the cube, clear of it.
        let across = Grasp::from_axes(&Vector3::y(), &Vector3::z(), Point3::new(0.0, 0.44, 0.8), 0.06, 0.03).expect("valid");
        assert_eq!(seeing.check_seen_surface(&across), Ok(()));
    }

    #[test]
    fn stray_readings_and_the_targets_own_points_do_not_block() {
        // The points in the +x finger's path (x = 0.041, z from 0.792 to 0.808).
        let in_path: Vec<Point3<f64>> = neighbour_top().into_iter().filter(|p| p.x < 0.042 && (p.z - 0.8).abs() < 0.0095).collect();
        assert_eq!(in_path.len(), 5);
        let world = || CollisionWorld::new(CollisionConfig::default(), Some(table()), [], target_shape());
        let few = world().with_seen_surface(&in_path[..MIN_SEEN_POINTS_IN_PART - 1], &cube(0.0), &[]);
        assert_eq!(few.check_seen_surface(&top_grasp()), Ok(()), "fewer than {MIN_SEEN_POINTS_IN_PART} points");
        let enough = world().with_seen_surface(&in_path[..MIN_SEEN_POINTS_IN_PART], &cube(0.0), &[]);
        assert!(enough.check_seen_surface(&top_grasp()).is_err());
        // The same points as the target's own segmented points: the target's, not an obstacle.
        let own = world().with_seen_surface(&in_path, &cube(0.0), &in_path);
        assert_eq!(own.seen_surface_len(), 0);
        // Within SEEN_TARGET_MARGIN_M of the target's box (x up to 0.04): the target's too.
        let hugging: Vec<Point3<f64>> = in_path.iter().map(|p| Point3::new(0.039, p.y, p.z)).collect();
        assert_eq!(world().with_seen_surface(&hugging, &cube(0.0), &[]).seen_surface_len(), 0);
        // Out of the gripper's reach: dropped.
        let far: Vec<Point3<f64>> = in_path.iter().map(|p| p + Vector3::new(0.5, 0.0, 0.0)).collect();
        assert_eq!(world().with_seen_surface(&far, &cube(0.0), &[]).seen_surface_len(), 0);
    }

    #[test]
    fn clearance_from_neighbours_counts_their_boxes_and_seen_points_with_the_grasps_own_opening() {
        // The top grasp's +x finger, opened to 7 cm, comes down over x in [0.035, 0.045]
        // (shrunk by the 0.5 mm tolerance); a neighbour's box starts at x = 0.052.
        let neighbour = OrientedBox3 { center: Point3::new(0.072, 0.47, 0.8), size: Vector3::new(0.04, 0.06, 0.06), ..cube(0.0) };
        let world = CollisionWorld::new(CollisionConfig::default(), Some(table()), [(1, &neighbour)], target_shape());
        assert_eq!(world.check(&top_grasp()), Ok(()), "clear by 7.5 mm");
        assert!(world.clears_neighbours_by(&top_grasp(), 0.004));
        assert!(!world.clears_neighbours_by(&top_grasp(), 0.01));
        // Opened only its width (no margin) the finger's outer face is at 0.0395: 12.5 mm clear.
        let narrow = Grasp { opening_margin_m: Some(0.0), ..top_grasp() };
        assert!((world.config().opening_of(&narrow) - 0.06).abs() < 1e-12);
        assert!(world.clears_neighbours_by(&narrow, 0.01));
        // The same with the neighbour as seen points and no box: its near face, every 2 mm.
        let face: Vec<Point3<f64>> =
            (0..10).flat_map(|i| (0..10).map(move |j| Point3::new(0.052, 0.44 + 0.003 * f64::from(i), 0.785 + 0.003 * f64::from(j)))).collect();
        let seeing = CollisionWorld::new(CollisionConfig::default(), Some(table()), [], target_shape()).with_seen_surface(&face, &cube(0.0), &[]);
        assert_eq!(seeing.check_seen_surface(&top_grasp()), Ok(()));
        assert!(seeing.clears_neighbours_by(&top_grasp(), 0.004));
        assert!(!seeing.clears_neighbours_by(&top_grasp(), 0.01));
        assert!(seeing.clears_neighbours_by(&narrow, 0.01));
        // The table and the target are not neighbours: the finger over the table's edge still clears them.
        let alone = CollisionWorld::new(CollisionConfig::default(), Some(table()), [], target_shape());
        assert!(alone.clears_neighbours_by(&top_grasp(), 0.05));
    }

    #[test]
    fn counting_points_by_cells_matches_testing_every_point() {
        // A deterministic scatter over 30 cm and boxes of many poses and sizes.
        let unit = |i: u32, k: u32| f64::from((i.wrapping_mul(2_654_435_761).wrapping_add(k.wrapping_mul(40_503))) % 1000) / 1000.0;
        let points: Vec<Point3<f64>> = (0..3000).map(|i| Point3::new(0.3 * unit(i, 1), 0.3 * unit(i, 2), 0.3 * unit(i, 3))).collect();
        let cells = PointCells::new(&points, SEEN_CELL_M);
        let mut inside_some = 0;
        for b in 0..40 {
            let rotation = nalgebra::UnitQuaternion::from_euler_angles(3.0 * unit(b, 4), 3.0 * unit(b, 5), 3.0 * unit(b, 6));
            let pose = Isometry3::from_parts(nalgebra::Translation3::new(0.3 * unit(b, 7), 0.3 * unit(b, 8), 0.3 * unit(b, 9)), rotation);
            let half = Vector3::new(0.005 + 0.05 * unit(b, 10), 0.005 + 0.02 * unit(b, 11), 0.01 + 0.07 * unit(b, 12));
            let every = points
                .iter()
                .filter(|p| {
                    let q = pose.inverse_transform_point(p);
                    q.x.abs() < half.x && q.y.abs() < half.y && q.z.abs() < half.z
                })
                .count();
            assert_eq!(cells.count_in_box(&pose, &half, usize::MAX), every, "box {b}");
            assert_eq!(cells.count_in_box(&pose, &half, 2), every.min(2));
            inside_some += usize::from(every > 0);
        }
        assert!(inside_some > 20, "most boxes hold points: {inside_some}");
    }

    #[test]
    fn table_under_boxes_is_the_lowest_corner_plane() {
        let t = TablePlane::under_boxes([&cube(0.0), &cube(0.2)], &down()).expect("boxes");
        assert!((t.height(&Point3::new(5.0, 0.5, -3.0))).abs() < 1e-12);
        assert!(t.height(&Point3::new(0.0, 0.4, 0.0)) > 0.0);
    }
}

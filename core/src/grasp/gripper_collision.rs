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
//! Queries run in single precision (parry3d's `f32` build), relative to the
//! scene frame; at tabletop distances that is well under a micrometre.
//! Bounding spheres skip obstacles far from a part before the exact test.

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
    /// The opening the fingers take for a grasp of width `width_m`.
    pub fn opening_for(&self, width_m: f64) -> f64 {
        (width_m + self.opening_margin_m).min(self.gripper.stroke_m)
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
}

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
}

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
        CollisionWorld { config, table, obstacles }
    }

    /// The settings the world checks with.
    pub fn config(&self) -> &CollisionConfig {
        &self.config
    }

    /// Checks a grasp (scene frame): each part's swept box from the pre-grasp
    /// to the grasp pose against the table, the target and the other objects,
    /// in that order; the first collision found is returned.
    pub fn check(&self, grasp: &Grasp) -> Result<(), Collision> {
        let gripper = &self.config.gripper;
        let scene_from_tool = grasp.tool_pose(gripper);
        let [neg, pos] = gripper.finger_boxes_in_tool(self.config.opening_for(grasp.width));
        let parts = [
            (GripperPart::NegativeFinger, neg),
            (GripperPart::PositiveFinger, pos),
            (GripperPart::Palm, gripper.palm_box_in_tool()),
        ];
        for (part, (tool_from_part, half)) in parts {
            let (scene_from_part, half) = self.swept(&scene_from_tool, &tool_from_part, &half);
            if let Some(obstacle) = self.first_hit(&scene_from_part, &half, part == GripperPart::Palm) {
                return Err(Collision { part, obstacle });
            }
        }
        Ok(())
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
        let center = Point3::from(scene_from_part.translation.vector);
        if self.table.as_ref().is_some_and(|table| table.lowest_height_of_box(scene_from_part, half) < 0.0) {
            return Some(Obstacle::Table);
        }
        let radius = half.norm();
        let part = Cuboid::new(half.cast::<f32>());
        let pose = scene_from_part.cast::<f32>();
        self.obstacles
            .iter()
            .filter(|o| palm || !o.palm_only)
            .filter(|o| (o.center - center).norm() <= o.radius + radius)
            .find(|o| {
                parry3d::query::intersection_test(&pose, &part, &o.scene_from_shape, o.primitive.shape())
                    .unwrap_or(true)
            })
            .map(|o| o.obstacle)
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
    use nalgebra::Rotation3;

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

    #[test]
    fn table_under_boxes_is_the_lowest_corner_plane() {
        let t = TablePlane::under_boxes([&cube(0.0), &cube(0.2)], &down()).expect("boxes");
        assert!((t.height(&Point3::new(5.0, 0.5, -3.0))).abs() < 1e-12);
        assert!(t.height(&Point3::new(0.0, 0.4, 0.0)) > 0.0);
    }
}

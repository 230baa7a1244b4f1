//! The simulated objects: the thesis' 15 tabletop classes (6.5) and the everyday
//! items patients asked for in Study 5 (8.3), each with its shape family
//! (thesis Table 6.1), realistic size ranges, colours, the ways it rests stably
//! on a table, and a mesh whose geometry matches its family.
//!
//! Natural frame of every object: origin at the centre of its bounding box, z up
//! when it rests in its first stable pose. Solids of revolution (bottles, jars,
//! cups, tape) have their axis along z; elongated objects lying on the table
//! (tools, bananas, cucumbers, lemons) have their long axis along x.

use super::mesh::{self, ProfilePoint, Rgb, TriMesh};
use handover_core::ShapeFamily;
use nalgebra::{Point3, Rotation3, Vector3};
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_PI_2, PI};

/// Every object class the simulator can make.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[allow(missing_docs)] // the names say it
pub enum ObjectClass {
    LargeBox,
    SmallBox,
    LargeCylinder,
    SmallCylinder,
    Bowl,
    Cucumber,
    Banana,
    Tape,
    Screwdriver,
    Apple,
    Lemon,
    Grapefruit,
    Pen,
    Jar,
    Mug,
    WaterBottle,
    PillBottle,
    MedicineBox,
    Phone,
    RemoteControl,
    Cup,
    Book,
}

/// How an object can rest on a table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Resting {
    /// In its natural frame: z up.
    Upright,
    /// On its side: the natural frame turned a quarter about x.
    LyingOnSide,
    /// On its end: the natural frame turned a quarter about y.
    LyingOnEnd,
}

impl Resting {
    /// Rotation from the natural frame to the resting frame (before any yaw).
    pub fn rotation(self) -> Rotation3<f64> {
        match self {
            Resting::Upright => Rotation3::identity(),
            Resting::LyingOnSide => Rotation3::from_axis_angle(&Vector3::x_axis(), FRAC_PI_2),
            Resting::LyingOnEnd => Rotation3::from_axis_angle(&Vector3::y_axis(), FRAC_PI_2),
        }
    }
}

impl ObjectClass {
    /// All classes: the 15 tabletop classes of the thesis, then the Study 5 items.
    pub const ALL: [ObjectClass; 22] = [
        ObjectClass::LargeBox,
        ObjectClass::SmallBox,
        ObjectClass::LargeCylinder,
        ObjectClass::SmallCylinder,
        ObjectClass::Bowl,
        ObjectClass::Cucumber,
        ObjectClass::Banana,
        ObjectClass::Tape,
        ObjectClass::Screwdriver,
        ObjectClass::Apple,
        ObjectClass::Lemon,
        ObjectClass::Grapefruit,
        ObjectClass::Pen,
        ObjectClass::Jar,
        ObjectClass::Mug,
        ObjectClass::WaterBottle,
        ObjectClass::PillBottle,
        ObjectClass::MedicineBox,
        ObjectClass::Phone,
        ObjectClass::RemoteControl,
        ObjectClass::Cup,
        ObjectClass::Book,
    ];

    /// The class name used in files and by detectors (`"water_bottle"`).
    pub fn name(self) -> &'static str {
        handover_core::shape_family::KNOWN_CLASSES[self as usize].0
    }

    /// Looks a class up by its name.
    pub fn from_name(name: &str) -> Option<ObjectClass> {
        ObjectClass::ALL.iter().copied().find(|c| c.name() == name)
    }

    /// The class's shape family (thesis Table 6.1).
    pub fn family(self) -> ShapeFamily {
        handover_core::shape_family::KNOWN_CLASSES[self as usize].1
    }

    /// Smallest and largest bounding-box size in the natural frame, metres.
    ///
    /// Everyday sizes, kept to what the thesis' xArm Gripper (85 mm stroke)
    /// grasped in its experiments (6.5): a "large box" has one side under
    /// 7.5 cm (a cereal or tea box), a "grapefruit" is a small one (7.6-8.2 cm),
    /// jars are at most 7.5 cm across. Bowls and books are grasped by their rim
    /// or edge, not across.
    pub fn size_range(self) -> (Vector3<f64>, Vector3<f64>) {
        let v = Vector3::new;
        match self {
            ObjectClass::LargeBox => (v(0.15, 0.055, 0.10), v(0.24, 0.075, 0.16)),
            ObjectClass::SmallBox => (v(0.06, 0.04, 0.03), v(0.10, 0.07, 0.06)),
            ObjectClass::LargeCylinder => (v(0.07, 0.07, 0.15), v(0.09, 0.09, 0.22)),
            ObjectClass::SmallCylinder => (v(0.05, 0.05, 0.08), v(0.065, 0.065, 0.12)),
            ObjectClass::Bowl => (v(0.12, 0.12, 0.05), v(0.18, 0.18, 0.08)),
            ObjectClass::Cucumber => (v(0.18, 0.045, 0.04), v(0.25, 0.06, 0.05)),
            ObjectClass::Banana => (v(0.16, 0.06, 0.035), v(0.21, 0.08, 0.04)),
            ObjectClass::Tape => (v(0.09, 0.09, 0.045), v(0.11, 0.11, 0.05)),
            ObjectClass::Screwdriver => (v(0.18, 0.03, 0.03), v(0.25, 0.036, 0.036)),
            ObjectClass::Apple => (v(0.065, 0.065, 0.06), v(0.078, 0.078, 0.074)),
            ObjectClass::Lemon => (v(0.07, 0.05, 0.05), v(0.085, 0.06, 0.06)),
            ObjectClass::Grapefruit => (v(0.076, 0.076, 0.072), v(0.082, 0.082, 0.08)),
            ObjectClass::Pen => (v(0.13, 0.009, 0.009), v(0.15, 0.012, 0.012)),
            ObjectClass::Jar => (v(0.06, 0.06, 0.08), v(0.075, 0.075, 0.13)),
            ObjectClass::Mug => (v(0.105, 0.075, 0.09), v(0.125, 0.09, 0.11)),
            ObjectClass::WaterBottle => (v(0.06, 0.06, 0.20), v(0.075, 0.075, 0.25)),
            ObjectClass::PillBottle => (v(0.035, 0.035, 0.06), v(0.05, 0.05, 0.09)),
            ObjectClass::MedicineBox => (v(0.09, 0.04, 0.02), v(0.12, 0.06, 0.03)),
            ObjectClass::Phone => (v(0.14, 0.07, 0.008), v(0.16, 0.078, 0.01)),
            ObjectClass::RemoteControl => (v(0.15, 0.04, 0.02), v(0.20, 0.05, 0.025)),
            ObjectClass::Cup => (v(0.065, 0.065, 0.08), v(0.08, 0.08, 0.10)),
            ObjectClass::Book => (v(0.18, 0.12, 0.015), v(0.24, 0.17, 0.04)),
        }
    }

    /// Draws a size within [`ObjectClass::size_range`]; round objects keep x = y.
    pub fn sample_size(self, rng: &mut impl Rng) -> Vector3<f64> {
        let (min, max) = self.size_range();
        let t: [f64; 3] = [rng.random(), rng.random(), rng.random()];
        let mut size = Vector3::from_fn(|i, _| min[i] + (max[i] - min[i]) * t[i]);
        if self.is_round_about_z() {
            size.y = min.y + (max.y - min.y) * t[0];
        }
        if matches!(self.family(), ShapeFamily::Sphere) && self != ObjectClass::Lemon {
            size.z = size.z.min(size.x);
        }
        size
    }

    /// Whether the mesh is open and hollow (containers with a rim, rings), so
    /// that a finger can go inside and the gripper hold the wall, however wide
    /// the object is.
    pub fn is_hollow(self) -> bool {
        matches!(self, ObjectClass::Bowl | ObjectClass::Mug | ObjectClass::Cup | ObjectClass::Tape)
    }

    fn is_round_about_z(self) -> bool {
        matches!(
            self,
            ObjectClass::LargeCylinder
                | ObjectClass::SmallCylinder
                | ObjectClass::Bowl
                | ObjectClass::Tape
                | ObjectClass::Apple
                | ObjectClass::Grapefruit
                | ObjectClass::Jar
                | ObjectClass::WaterBottle
                | ObjectClass::PillBottle
                | ObjectClass::Cup
        )
    }

    /// The colours such objects come in; a scene picks one.
    pub fn palette(self) -> &'static [Rgb] {
        match self {
            ObjectClass::LargeBox => &[[176, 132, 84], [200, 60, 50], [60, 110, 170]],
            ObjectClass::SmallBox => &[[230, 200, 60], [90, 160, 90], [210, 120, 40]],
            ObjectClass::LargeCylinder => &[[200, 40, 40], [40, 120, 200], [230, 230, 230]],
            ObjectClass::SmallCylinder => &[[220, 180, 30], [150, 60, 160], [60, 170, 120]],
            ObjectClass::Bowl => &[[240, 240, 235], [70, 130, 190], [200, 90, 70]],
            ObjectClass::Cucumber => &[[50, 110, 40], [70, 130, 50]],
            ObjectClass::Banana => &[[235, 205, 60], [220, 200, 80]],
            ObjectClass::Tape => &[[170, 140, 100], [220, 220, 210], [60, 60, 200]],
            ObjectClass::Screwdriver => &[[220, 50, 40], [240, 200, 30], [40, 90, 200]],
            ObjectClass::Apple => &[[190, 30, 40], [120, 180, 50], [210, 70, 40]],
            ObjectClass::Lemon => &[[245, 220, 50]],
            ObjectClass::Grapefruit => &[[240, 150, 70], [245, 190, 80]],
            ObjectClass::Pen => &[[30, 60, 160], [20, 20, 20], [200, 30, 30]],
            ObjectClass::Jar => &[[180, 110, 50], [220, 160, 60], [150, 40, 50]],
            ObjectClass::Mug => &[[245, 245, 240], [40, 80, 150], [30, 30, 30], [200, 60, 60]],
            ObjectClass::WaterBottle => &[[120, 180, 230], [90, 150, 210]],
            ObjectClass::PillBottle => &[[230, 130, 30], [245, 245, 245]],
            ObjectClass::MedicineBox => &[[245, 245, 245], [230, 240, 250], [250, 235, 220]],
            ObjectClass::Phone => &[[25, 25, 30], [200, 200, 205], [60, 60, 70]],
            ObjectClass::RemoteControl => &[[35, 35, 40], [90, 90, 95]],
            ObjectClass::Cup => &[[250, 250, 250], [230, 210, 170], [200, 40, 40]],
            ObjectClass::Book => &[[150, 30, 40], [30, 70, 120], [40, 110, 60], [220, 180, 60]],
        }
    }

    /// The stable resting poses of this class, most common first.
    pub fn stable_rests(self) -> &'static [Resting] {
        match self {
            ObjectClass::LargeBox | ObjectClass::SmallBox => {
                &[Resting::Upright, Resting::LyingOnSide, Resting::LyingOnEnd]
            }
            ObjectClass::MedicineBox => &[Resting::Upright, Resting::LyingOnSide],
            ObjectClass::LargeCylinder
            | ObjectClass::SmallCylinder
            | ObjectClass::WaterBottle
            | ObjectClass::PillBottle => &[Resting::Upright, Resting::LyingOnSide],
            _ => &[Resting::Upright],
        }
    }

    /// The class's mesh with bounding box exactly `size` in the natural frame,
    /// centred at the origin, in colour `color` (secondary parts such as caps,
    /// labels and tool shafts get their own colours).
    pub fn mesh(self, size: &Vector3<f64>, color: Rgb) -> TriMesh {
        let mut mesh = match self {
            ObjectClass::LargeBox | ObjectClass::SmallBox => mesh::cuboid(size, shaded_faces(color)),
            ObjectClass::MedicineBox => {
                let mut faces = shaded_faces(color);
                faces[5] = [200, 40, 50]; // printed label on top
                mesh::cuboid(size, faces)
            }
            ObjectClass::Phone => {
                let mut faces = shaded_faces(color);
                faces[5] = [15, 20, 35]; // screen
                mesh::cuboid(size, faces)
            }
            ObjectClass::RemoteControl => {
                let mut faces = shaded_faces(color);
                faces[5] = [70, 70, 80]; // buttons
                mesh::cuboid(size, faces)
            }
            ObjectClass::Book => {
                let pages = [240, 235, 220];
                mesh::cuboid(size, [color, pages, pages, pages, color, color])
            }
            ObjectClass::LargeCylinder | ObjectClass::SmallCylinder => {
                let (r, h) = (size.x / 2.0, size.z);
                let label = darker(color, 0.75);
                mesh::revolve(
                    &[
                        point(0.0, 0.0, color),
                        point(r, 0.0, color),
                        point(r, 0.3 * h, color),
                        point(r, 0.7 * h, label),
                        point(r, h, color),
                        point(0.0, h, color),
                    ],
                    40,
                )
            }
            ObjectClass::Jar => {
                let (r, h) = (size.x / 2.0, size.z);
                let lid = [200, 200, 200];
                mesh::revolve(
                    &[
                        point(0.0, 0.0, color),
                        point(0.95 * r, 0.0, color),
                        point(r, 0.05 * h, color),
                        point(r, 0.8 * h, color),
                        point(0.9 * r, 0.84 * h, color),
                        point(0.92 * r, 0.85 * h, lid),
                        point(0.92 * r, h, lid),
                        point(0.0, h, lid),
                    ],
                    40,
                )
            }
            ObjectClass::WaterBottle => {
                let (r, h) = (size.x / 2.0, size.z);
                let cap = [30, 90, 200];
                mesh::revolve(
                    &[
                        point(0.0, 0.0, color),
                        point(r, 0.0, color),
                        point(r, 0.68 * h, color),
                        point(0.45 * r, 0.85 * h, color),
                        point(0.4 * r, 0.9 * h, color),
                        point(0.42 * r, 0.9 * h, cap),
                        point(0.42 * r, h, cap),
                        point(0.0, h, cap),
                    ],
                    32,
                )
            }
            ObjectClass::PillBottle => {
                let (r, h) = (size.x / 2.0, size.z);
                let cap = [245, 245, 245];
                mesh::revolve(
                    &[
                        point(0.0, 0.0, color),
                        point(0.95 * r, 0.0, color),
                        point(0.95 * r, 0.78 * h, color),
                        point(r, 0.78 * h, cap),
                        point(r, h, cap),
                        point(0.0, h, cap),
                    ],
                    32,
                )
            }
            ObjectClass::Bowl => {
                let (r, h) = (size.x / 2.0, size.z);
                let wall = 0.006;
                // Outer wall curving up from a foot, rim, inner wall back down: hollow.
                let mut points = vec![point(0.0, 0.0, color), point(0.45 * r, 0.0, color)];
                for i in 1..=8 {
                    let a = FRAC_PI_2 * i as f64 / 8.0;
                    points.push(point(0.45 * r + 0.55 * r * a.sin(), h * (1.0 - a.cos()), color));
                }
                for i in (0..=8).rev() {
                    let a = FRAC_PI_2 * i as f64 / 8.0;
                    let radius = (0.45 * r - wall + 0.55 * r * a.sin()).max(0.0);
                    points.push(point(radius, wall + (h - wall) * (1.0 - a.cos()), darker(color, 0.9)));
                }
                points.push(point(0.0, wall, darker(color, 0.9)));
                mesh::revolve(&points, 48)
            }
            ObjectClass::Cup => {
                let (r, h) = (size.x / 2.0, size.z);
                let wall = 0.003;
                let base_r = 0.75 * r;
                let inside = darker(color, 0.85);
                mesh::revolve(
                    &[
                        point(0.0, 0.0, color),
                        point(base_r, 0.0, color),
                        point(r, h, color),
                        point(r - wall, h, inside),
                        point(base_r - wall, 0.01, inside),
                        point(0.0, 0.01, inside),
                    ],
                    40,
                )
            }
            ObjectClass::Mug => {
                // Body diameter is the y extent; the handle sticks out along +x.
                let (r, h) = (size.y / 2.0, size.z);
                let wall = 0.005;
                let inside = darker(color, 0.85);
                let mut body = mesh::revolve(
                    &[
                        point(0.0, 0.0, color),
                        point(r, 0.0, color),
                        point(r, h, color),
                        point(r - wall, h, inside),
                        point(r - wall, 0.008, inside),
                        point(0.0, 0.008, inside),
                    ],
                    40,
                );
                // The handle's outer side reaches the box's +x face at any height the handle is
                // given, so the box is filled without stretching the body: a round handle capped at
                // 0.35 h fell short of it, and fitting the mesh to its size made the body up to 14%
                // wider along the handle than across.
                let handle_reach = (size.x - 2.0 * r).max(0.015);
                let (minor, attached_inside) = (0.006, 0.003);
                let across = handle_reach + attached_inside - minor;
                let handle = mesh::elliptical_tube_arc(
                    &Point3::new(r - attached_inside, 0.0, h / 2.0),
                    across,
                    across.min(0.35 * h),
                    minor,
                    -FRAC_PI_2,
                    FRAC_PI_2,
                    color,
                );
                body.append(&handle);
                body
            }
            ObjectClass::Apple | ObjectClass::Grapefruit => {
                let mut m = mesh::revolve_solid(
                    1.0,
                    |t| {
                        // A slightly flattened sphere with a dimple at the stem.
                        let polar = PI * t;
                        let dimple = if t > 0.9 { 1.0 - 0.6 * (t - 0.9) / 0.1 } else { 1.0 };
                        0.5 * polar.sin() * dimple.max(0.4)
                    },
                    24,
                    40,
                    color,
                );
                m.fit_to_size(size);
                m
            }
            ObjectClass::Lemon => {
                let mut m = mesh::revolve_solid(
                    1.0,
                    |t| {
                        let body = (PI * t).sin();
                        0.5 * body.powf(0.8)
                    },
                    24,
                    32,
                    color,
                );
                m.transform(&nalgebra::Isometry3::rotation(Vector3::y() * FRAC_PI_2));
                m.fit_to_size(size);
                m
            }
            ObjectClass::Tape => {
                let (r, h) = (size.x / 2.0, size.z);
                let inner = 0.7 * r;
                let core = [150, 120, 80];
                mesh::revolve(
                    &[
                        point(inner, 0.0, color),
                        point(r, 0.0, color),
                        point(r, h, color),
                        point(inner, h, color),
                        point(inner, 0.0, core),
                    ],
                    48,
                )
            }
            ObjectClass::Banana | ObjectClass::Cucumber => {
                // Centreline: an arc in the x-y plane (lying on the table), thickness tapering.
                let bend = if self == ObjectClass::Banana { 0.9 } else { 0.3 };
                let centreline: Vec<Point3<f64>> = (0..=24)
                    .map(|i| {
                        let t = i as f64 / 24.0 - 0.5;
                        Point3::new(t, bend * 0.25 * (1.0 - (2.0 * t).powi(2)), 0.0)
                    })
                    .collect();
                let tip = if self == ObjectClass::Banana { [110, 80, 30] } else { color };
                let mut m = mesh::swept_tube(
                    &centreline,
                    |t| 0.08 * (PI * t).sin().powf(0.35),
                    20,
                    color,
                );
                // Darker ends: recolour triangles near the tips.
                for (i, tri) in m.triangles.iter().enumerate() {
                    let x = tri.iter().map(|&v| m.positions[v as usize].x.abs()).fold(0.0, f64::max);
                    if x > 0.46 {
                        m.colors[i] = tip;
                    }
                }
                m.fit_to_size(size);
                m
            }
            ObjectClass::Screwdriver | ObjectClass::Pen => {
                // Along x: a thick handle and a thin shaft (tool family, thesis Alg. 8).
                let length = size.x;
                let r = size.y.min(size.z) / 2.0;
                let (handle_fraction, shaft_r, shaft_color) = if self == ObjectClass::Screwdriver {
                    (0.45, 0.25 * r, [180, 180, 185])
                } else {
                    (0.75, 0.6 * r, darker(color, 0.6))
                };
                let handle_len = handle_fraction * length;
                let profile = [
                    point(0.0, 0.0, color),
                    point(0.9 * r, 0.0, color),
                    point(r, 0.05 * length, color),
                    point(r, handle_len, color),
                    point(shaft_r, handle_len, shaft_color),
                    point(shaft_r, 0.97 * length, shaft_color),
                    point(0.3 * shaft_r, length, shaft_color),
                    point(0.0, length, shaft_color),
                ];
                let mut m = mesh::revolve(&profile, 24);
                m.transform(&nalgebra::Isometry3::rotation(Vector3::y() * FRAC_PI_2));
                m.fit_to_size(size);
                m
            }
        };
        mesh.fit_to_size(size);
        mesh
    }
}

fn point(radius: f64, z: f64, color: Rgb) -> ProfilePoint {
    ProfilePoint { radius, z, color }
}

fn darker(color: Rgb, factor: f64) -> Rgb {
    color.map(|c| (f64::from(c) * factor).round().clamp(0.0, 255.0) as u8)
}

/// Slightly different tones per face, as printed cardboard has.
fn shaded_faces(color: Rgb) -> [Rgb; 6] {
    [0.92, 0.96, 0.9, 0.98, 0.85, 1.0].map(|f| darker(color, f))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn every_class_round_trips_its_name_and_family() {
        for class in ObjectClass::ALL {
            assert_eq!(ObjectClass::from_name(class.name()), Some(class));
            assert_eq!(ShapeFamily::of_class(class.name()), Some(class.family()));
        }
    }

    #[test]
    fn every_mesh_fills_its_sampled_size_and_is_closed() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for class in ObjectClass::ALL {
            let size = class.sample_size(&mut rng);
            let (min_size, max_size) = class.size_range();
            for i in 0..3 {
                assert!(size[i] >= min_size[i] - 1e-12 && size[i] <= max_size[i] + 1e-12, "{class:?}");
            }
            let m = class.mesh(&size, class.palette()[0]);
            let (lo, hi) = m.aabb();
            assert!(((hi - lo) - size).norm() < 1e-9, "{class:?}: {:?} vs {size:?}", hi - lo);
            assert!(m.volume() > 0.0, "{class:?} must enclose a positive volume");
            assert_eq!(m.colors.len(), m.triangles.len());
        }
    }

    #[test]
    fn containers_and_rings_are_hollow() {
        // A hollow shape encloses far less than its bounding cylinder.
        for class in ObjectClass::ALL.iter().copied().filter(|c| c.is_hollow()) {
            let (min, _) = class.size_range();
            let m = class.mesh(&min, [200, 200, 200]);
            let full = PI * (min.y / 2.0).powi(2) * min.z;
            assert!(m.volume() < 0.6 * full, "{class:?}: {} vs {full}", m.volume());
        }
    }

    #[test]
    fn a_mugs_body_is_round_however_far_its_handle_reaches() {
        let (min, max) = ObjectClass::Mug.size_range();
        // The longest reach on the shortest mug, and the shortest on the tallest.
        for size in [Vector3::new(max.x, min.y, min.z), Vector3::new(min.x, max.y, max.z)] {
            let m = ObjectClass::Mug.mesh(&size, [200, 200, 200]);
            let (lo, hi) = m.aabb();
            assert!(((hi - lo) - size).norm() < 1e-9);
            // Above the handle only the body: as wide along the handle as across it.
            let top = hi.z - 0.05 * size.z;
            let upper: Vec<&Point3<f64>> = m.positions.iter().filter(|p| p.z > top).collect();
            let extent = |i: usize| {
                let values = upper.iter().map(|p| p[i]);
                values.clone().fold(f64::NEG_INFINITY, f64::max) - values.fold(f64::INFINITY, f64::min)
            };
            assert!((extent(0) - size.y).abs() < 1e-6 && (extent(1) - size.y).abs() < 1e-6, "{size:?}: {} x {}", extent(0), extent(1));
        }
    }

    #[test]
    fn banana_is_curved() {
        let size = Vector3::new(0.2, 0.07, 0.04);
        let m = ObjectClass::Banana.mesh(&size, [235, 205, 60]);
        // The middle of the banana sits off the chord between its ends.
        let middle_y: Vec<f64> = m.positions.iter().filter(|p| p.x.abs() < 0.01).map(|p| p.y).collect();
        let ends_y: Vec<f64> = m.positions.iter().filter(|p| p.x.abs() > 0.095).map(|p| p.y).collect();
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        assert!(mean(&middle_y) - mean(&ends_y) > 0.02);
    }
}

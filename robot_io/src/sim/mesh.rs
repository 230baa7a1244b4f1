//! Triangle meshes of simulated objects and the builders that make them:
//! cuboids, solids of revolution (bottles, hollow bowls and mugs, rings),
//! tubes swept along a curve (bananas, cucumbers) and capsules (fingers).
//!
//! Every mesh lives in its object's own frame; [`TriMesh::recenter`] puts the
//! origin at the centre of the axis-aligned bounding box so that the object's
//! pose is also its ground-truth box pose.

use nalgebra::{Isometry3, Point3, Rotation3, Unit, Vector3};
use std::f64::consts::{PI, TAU};

/// An 8-bit RGB colour.
pub type Rgb = [u8; 3];

/// A triangle mesh with one colour per triangle. Triangles wind
/// counter-clockwise seen from outside.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions, metres, in the object frame.
    pub positions: Vec<Point3<f64>>,
    /// Vertex indices of each triangle.
    pub triangles: Vec<[u32; 3]>,
    /// Colour of each triangle.
    pub colors: Vec<Rgb>,
}

impl TriMesh {
    /// Appends `other`, keeping its vertices and colours.
    pub fn append(&mut self, other: &TriMesh) {
        let offset = self.positions.len() as u32;
        self.positions.extend_from_slice(&other.positions);
        self.triangles
            .extend(other.triangles.iter().map(|t| [t[0] + offset, t[1] + offset, t[2] + offset]));
        self.colors.extend_from_slice(&other.colors);
    }

    /// Applies a rigid transform to every vertex.
    pub fn transform(&mut self, transform: &Isometry3<f64>) {
        for p in &mut self.positions {
            *p = transform * *p;
        }
    }

    /// Returns a transformed copy.
    pub fn transformed(&self, transform: &Isometry3<f64>) -> TriMesh {
        let mut copy = self.clone();
        copy.transform(transform);
        copy
    }

    /// The axis-aligned bounding box `(min, max)` of the vertices.
    pub fn aabb(&self) -> (Point3<f64>, Point3<f64>) {
        let mut min = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
        let mut max = Point3::new(f64::NEG_INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        for p in &self.positions {
            for i in 0..3 {
                min[i] = min[i].min(p[i]);
                max[i] = max[i].max(p[i]);
            }
        }
        (min, max)
    }

    /// Moves the mesh so the centre of its bounding box is the origin.
    pub fn recenter(&mut self) {
        let (min, max) = self.aabb();
        let centre = nalgebra::center(&min, &max);
        for p in &mut self.positions {
            *p -= centre.coords;
        }
    }

    /// Scales each axis so the bounding box has exactly `size` (metres).
    pub fn fit_to_size(&mut self, size: &Vector3<f64>) {
        self.recenter();
        let (min, max) = self.aabb();
        let extent = max - min;
        for p in &mut self.positions {
            for i in 0..3 {
                if extent[i] > 0.0 {
                    p[i] *= size[i] / extent[i];
                }
            }
        }
    }

    /// Outward unit normal of triangle `index` (zero for a degenerate triangle).
    pub fn triangle_normal(&self, index: usize) -> Vector3<f64> {
        let [a, b, c] = self.triangles[index].map(|i| self.positions[i as usize]);
        (b - a).cross(&(c - a)).try_normalize(1e-18).unwrap_or_else(Vector3::zeros)
    }

    /// Enclosed volume by the divergence theorem (meaningful for closed meshes).
    pub fn volume(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.positions[i as usize].coords);
                a.dot(&b.cross(&c)) / 6.0
            })
            .sum()
    }

    /// Vertices and indices in the form `parry3d` takes.
    pub fn to_parry_parts(&self) -> (Vec<Point3<f32>>, Vec<[u32; 3]>) {
        let vertices = self.positions.iter().map(|p| p.cast::<f32>()).collect();
        (vertices, self.triangles.clone())
    }
}

/// A cuboid centred at the origin with edge lengths `size`, and a colour for
/// each face in the order -x, +x, -y, +y, -z, +z.
pub fn cuboid(size: &Vector3<f64>, face_colors: [Rgb; 6]) -> TriMesh {
    let h = size / 2.0;
    let mut mesh = TriMesh::default();
    // Each face: its outward axis and sign, two in-plane axes forming a right-handed frame.
    for (face, color) in face_colors.iter().enumerate() {
        let axis = face / 2;
        let sign = if face % 2 == 0 { -1.0 } else { 1.0 };
        let (u_axis, v_axis) = ((axis + 1) % 3, (axis + 2) % 3);
        let corner = |su: f64, sv: f64| {
            let mut p = Vector3::zeros();
            p[axis] = sign * h[axis];
            p[u_axis] = su * h[u_axis];
            p[v_axis] = sv * h[v_axis];
            Point3::from(p)
        };
        let base = mesh.positions.len() as u32;
        mesh.positions.extend([corner(-1.0, -1.0), corner(1.0, -1.0), corner(1.0, 1.0), corner(-1.0, 1.0)]);
        // u x v = +axis, so counter-clockwise order faces +axis; flip for the negative face.
        let (a, b, c, d) = (base, base + 1, base + 2, base + 3);
        if sign > 0.0 {
            mesh.triangles.extend([[a, b, c], [a, c, d]]);
        } else {
            mesh.triangles.extend([[a, c, b], [a, d, c]]);
        }
        mesh.colors.extend([*color, *color]);
    }
    mesh
}

/// A point of a revolution profile: radius from the z axis and height, metres,
/// with the colour of the band that ends at this point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProfilePoint {
    /// Distance from the axis, metres (0 closes the surface on the axis).
    pub radius: f64,
    /// Height along z, metres.
    pub z: f64,
    /// Colour of the band from the previous point to this one.
    pub color: Rgb,
}

/// Builds a profile from `(radius, z)` pairs in one colour.
pub fn profile(points: &[(f64, f64)], color: Rgb) -> Vec<ProfilePoint> {
    points.iter().map(|&(radius, z)| ProfilePoint { radius, z, color }).collect()
}

/// A surface of revolution about the z axis. The profile is walked so that the
/// surface's outside lies to the right of the direction of travel in the
/// (radius, z) half-plane: bottom centre, out to the rim, up and back in for a
/// solid; continue down the inside for a hollow container.
pub fn revolve(profile: &[ProfilePoint], segments: usize) -> TriMesh {
    let segments = segments.max(3);
    let mut mesh = TriMesh::default();
    let ring = |mesh: &mut TriMesh, point: &ProfilePoint| -> u32 {
        let start = mesh.positions.len() as u32;
        for s in 0..segments {
            let angle = TAU * s as f64 / segments as f64;
            mesh.positions.push(Point3::new(point.radius * angle.cos(), point.radius * angle.sin(), point.z));
        }
        start
    };
    let mut previous: Option<(u32, f64)> = None;
    for point in profile {
        let current = ring(&mut mesh, point);
        if let Some((prev, prev_radius)) = previous {
            for s in 0..segments as u32 {
                let next = (s + 1) % segments as u32;
                let (a, b) = (prev + s, prev + next);
                let (c, d) = (current + next, current + s);
                // A ring on the axis collapses one triangle of each quad: leave it out.
                if prev_radius > 0.0 {
                    mesh.triangles.push([a, b, c]);
                    mesh.colors.push(point.color);
                }
                if point.radius > 0.0 {
                    mesh.triangles.push([a, c, d]);
                    mesh.colors.push(point.color);
                }
            }
        }
        previous = Some((current, point.radius));
    }
    mesh
}

/// A closed solid of revolution from a radius function of height: `radius_at(t)`
/// for `t` in 0..=1 from bottom to top, scaled to `height`. The ends close on the axis.
pub fn revolve_solid(height: f64, radius_at: impl Fn(f64) -> f64, rings: usize, segments: usize, color: Rgb) -> TriMesh {
    let rings = rings.max(2);
    let mut points = vec![ProfilePoint { radius: 0.0, z: 0.0, color }];
    for i in 0..=rings {
        let t = i as f64 / rings as f64;
        points.push(ProfilePoint { radius: radius_at(t).max(0.0), z: t * height, color });
    }
    points.push(ProfilePoint { radius: 0.0, z: height, color });
    revolve(&points, segments)
}

/// A UV sphere of `radius` centred at the origin.
pub fn sphere(radius: f64, rings: usize, segments: usize, color: Rgb) -> TriMesh {
    let rings = rings.max(3);
    let points: Vec<ProfilePoint> = (0..=rings)
        .map(|i| {
            let polar = PI * (1.0 - i as f64 / rings as f64);
            ProfilePoint { radius: radius * polar.sin(), z: radius * polar.cos(), color }
        })
        .collect();
    revolve(&points, segments)
}

/// A tube of circular cross-section swept along `centreline` (at least two
/// points), with radius `radius_at(t)` for `t` in 0..=1 along it; the ends are
/// closed by cones to the centreline's end points.
pub fn swept_tube(centreline: &[Point3<f64>], radius_at: impl Fn(f64) -> f64, segments: usize, color: Rgb) -> TriMesh {
    let segments = segments.max(3);
    let n = centreline.len();
    let mut mesh = TriMesh::default();
    if n < 2 {
        return mesh;
    }
    // A rotation-minimising frame: carry a normal along by projecting out the tangent.
    let tangent = |i: usize| -> Vector3<f64> {
        let (a, b) = (centreline[i.saturating_sub(1)], centreline[(i + 1).min(n - 1)]);
        (b - a).normalize()
    };
    let first = tangent(0);
    let helper = if first.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    let mut normal = first.cross(&helper).normalize();
    let mut rings = Vec::with_capacity(n);
    for (i, centre) in centreline.iter().enumerate() {
        let t_axis = tangent(i);
        normal = (normal - t_axis * normal.dot(&t_axis)).normalize();
        let binormal = t_axis.cross(&normal);
        let radius = radius_at(i as f64 / (n - 1) as f64).max(0.0);
        let start = mesh.positions.len() as u32;
        for s in 0..segments {
            let angle = TAU * s as f64 / segments as f64;
            let offset = (normal * angle.cos() + binormal * angle.sin()) * radius;
            mesh.positions.push(centre + offset);
        }
        rings.push(start);
    }
    let seg = segments as u32;
    for w in rings.windows(2) {
        for s in 0..seg {
            let next = (s + 1) % seg;
            let (a, b, c, d) = (w[0] + s, w[0] + next, w[1] + next, w[1] + s);
            mesh.triangles.push([a, b, c]);
            mesh.triangles.push([a, c, d]);
            mesh.colors.extend([color, color]);
        }
    }
    // End caps: fans to the end points.
    let tip_start = mesh.positions.len() as u32;
    mesh.positions.push(centreline[0]);
    mesh.positions.push(centreline[n - 1]);
    let (first_ring, last_ring) = (rings[0], rings[n - 1]);
    for s in 0..seg {
        let next = (s + 1) % seg;
        mesh.triangles.push([tip_start, first_ring + next, first_ring + s]);
        mesh.triangles.push([tip_start + 1, last_ring + s, last_ring + next]);
        mesh.colors.extend([color, color]);
    }
    mesh
}

/// A capsule (cylinder with hemispherical ends) from `start` to `end`.
pub fn capsule(start: &Point3<f64>, end: &Point3<f64>, radius: f64, color: Rgb) -> TriMesh {
    let axis = end - start;
    let length = axis.norm();
    let rings_per_cap = 6;
    let mut points = Vec::new();
    for i in 0..=rings_per_cap {
        let a = PI / 2.0 * (1.0 - i as f64 / rings_per_cap as f64);
        points.push(ProfilePoint { radius: radius * a.cos(), z: -radius * a.sin(), color });
    }
    for i in 0..=rings_per_cap {
        let a = PI / 2.0 * i as f64 / rings_per_cap as f64;
        points.push(ProfilePoint { radius: radius * a.cos(), z: length + radius * a.sin(), color });
    }
    let mut mesh = revolve(&points, 12);
    let rotation = Rotation3::rotation_between(&Vector3::z(), &axis)
        .unwrap_or_else(|| Rotation3::from_axis_angle(&Vector3::x_axis(), PI));
    mesh.transform(&Isometry3::from_parts(start.coords.into(), rotation.into()));
    mesh
}

/// A tube of radius `minor` along an elliptical arc in the x-z plane around
/// the point `centre`: semi-axes `along_x` and `along_z`, from angle `start`
/// to `end` (radians, measured from +x towards +z). Used for mug handles.
pub fn elliptical_tube_arc(centre: &Point3<f64>, along_x: f64, along_z: f64, minor: f64, start: f64, end: f64, color: Rgb) -> TriMesh {
    let steps = 16;
    let centreline: Vec<Point3<f64>> = (0..=steps)
        .map(|i| {
            let a = start + (end - start) * i as f64 / steps as f64;
            centre + Vector3::new(along_x * a.cos(), 0.0, along_z * a.sin())
        })
        .collect();
    swept_tube(&centreline, |_| minor, 10, color)
}

/// Rotation that takes the z axis (the revolution axis of [`revolve`]) to `axis`.
pub fn z_to(axis: &Unit<Vector3<f64>>) -> Rotation3<f64> {
    Rotation3::rotation_between(&Vector3::z(), axis)
        .unwrap_or_else(|| Rotation3::from_axis_angle(&Vector3::x_axis(), PI))
}

#[cfg(test)]
mod tests {
    use super::*;

    const GREY: Rgb = [128, 128, 128];

    #[test]
    fn cuboid_volume_and_box_match_its_size() {
        let size = Vector3::new(0.1, 0.2, 0.3);
        let mesh = cuboid(&size, [GREY; 6]);
        assert!((mesh.volume() - 0.006).abs() < 1e-12, "outward winding gives a positive volume");
        let (min, max) = mesh.aabb();
        assert!(((max - min) - size).norm() < 1e-12);
    }

    #[test]
    fn revolved_cylinder_volume_approaches_pi_r2_h() {
        let mesh = revolve(&profile(&[(0.0, 0.0), (0.05, 0.0), (0.05, 0.2), (0.0, 0.2)], GREY), 256);
        let exact = PI * 0.05 * 0.05 * 0.2;
        assert!((mesh.volume() - exact).abs() / exact < 1e-3, "{} vs {exact}", mesh.volume());
    }

    #[test]
    fn sphere_volume_approaches_four_thirds_pi_r3() {
        let mesh = sphere(0.04, 64, 128, GREY);
        let exact = 4.0 / 3.0 * PI * 0.04f64.powi(3);
        assert!((mesh.volume() - exact).abs() / exact < 2e-3);
    }

    #[test]
    fn swept_tube_is_closed_with_positive_volume() {
        let line: Vec<Point3<f64>> = (0..20).map(|i| Point3::new(i as f64 * 0.01, 0.0, 0.0)).collect();
        let mesh = swept_tube(&line, |_| 0.01, 64, GREY);
        let exact = PI * 0.01 * 0.01 * 0.19;
        // The end cones add nothing; the cylinder between the end rings dominates.
        assert!((mesh.volume().abs() - exact).abs() / exact < 0.02, "{}", mesh.volume());
    }

    #[test]
    fn fit_to_size_sets_the_bounding_box() {
        let mut mesh = sphere(1.0, 8, 16, GREY);
        let size = Vector3::new(0.07, 0.08, 0.06);
        mesh.fit_to_size(&size);
        let (min, max) = mesh.aabb();
        assert!(((max - min) - size).norm() < 1e-12);
        assert!((nalgebra::center(&min, &max).coords).norm() < 1e-12);
    }
}
